//! §2.3 Which igloo faces a projected segment or polygon covers, and how much of each.
//!
//! A segment on the tangent plane is walked through the rings with the paper's closest-point
//! parametrisation: `v0` is the point of the segment's line nearest the origin, the line is
//! `v0 + n0 t`, and it meets the circle of radius `r` at `t = ±sqrt(r² - v0·v0)`. Between two
//! consecutive circle crossings the segment stays in one ring, and its angle about the origin
//! changes monotonically, so the sector lines it crosses are the integers between the sector
//! coordinates of the piece's two ends.
//!
//! A convex polygon (a clipped, projected triangle) is integrated per face in polar coordinates:
//! on the tangent plane `dΩ = r dr dφ / (1 + r²)^{3/2} = d g(r) dφ` with
//! `g(r) = 1 - 1 / sqrt(1 + r²)` (that is, `1 - cos θ`), so a face's covered solid angle is the
//! integral over its azimuth range of `g(r_far) - g(r_near)`, the ray-polygon interval clamped to
//! the ring. Along an edge's line `r = d / cos(φ - α)` that integral has a closed form, so a
//! face's coverage is exact up to rounding.
//!
//! Occluding meshes go through [`EdgeCoverage`] instead: the same closed form applied edge by
//! edge (Green's theorem), so the edges two adjacent triangles share cancel and only a mesh's
//! outline as seen from the point is integrated. [`polygon_coverage`] stays for single polygons
//! (area lights) and as the test's independent reference.

use crate::igloo::Layout;
use crate::math::wrap;
use crate::projection::clip_above_triangle;
use glam::Vec2;

/// Walk the tangent-plane segment `p`-`q` through the layout and call
/// `visit(face, a, b)` for every piece `a`-`b` of it that lies inside one face.
/// Pieces come in order along the segment starting from whichever end is nearer the origin.
pub fn walk_segment(layout: &Layout, p: Vec2, q: Vec2, visit: &mut impl FnMut(usize, Vec2, Vec2)) {
    // The paper orders the endpoints so that |v1| <= |v2|.
    let (v1, v2) = if p.length_squared() <= q.length_squared() {
        (p, q)
    } else {
        (q, p)
    };
    let d = v2 - v1;
    let len2 = d.length_squared();
    if len2 <= 1e-24 * v2.length_squared().max(1e-30) {
        visit(layout.face_at_plane(v1.x, v1.y), v1, v2);
        return;
    }
    let n0 = d / len2.sqrt();
    let t1 = v1.dot(n0);
    let t2 = v2.dot(n0);
    let v0 = v1 - n0 * t1;
    let h2 = v0.length_squared();
    let radii = layout.radii_sq();
    let ring_v2 = layout.ring_at(v2.length_squared());
    let mut ring = layout.ring_at(v1.length_squared());
    let mut t = t1;
    if t1 < 0.0 {
        // Case 1: the nearest point v0 lies inside the segment; walk inward to v0's ring first.
        let ring_v0 = layout.ring_at(h2);
        while ring > ring_v0 {
            let tn = (-(radii[ring - 1] - h2).max(0.0).sqrt()).clamp(t, t2);
            ring_piece(layout, ring, v0, n0, t, tn, visit);
            t = tn;
            ring -= 1;
        }
    }
    // Case 2 (and the second half of case 1): outward, one circle at a time.
    while ring < ring_v2 {
        let tn = (radii[ring] - h2).max(0.0).sqrt().clamp(t, t2);
        ring_piece(layout, ring, v0, n0, t, tn, visit);
        t = tn;
        ring += 1;
    }
    ring_piece(layout, ring, v0, n0, t, t2, visit);
}

/// The part `t0..t1` of the line `v0 + n0 t`, known to lie in `ring`, cut by sector lines.
#[inline]
fn ring_piece(
    layout: &Layout,
    ring: usize,
    v0: Vec2,
    n0: Vec2,
    t0: f32,
    t1: f32,
    visit: &mut impl FnMut(usize, Vec2, Vec2),
) {
    if t1 <= t0 {
        return;
    }
    let a = v0 + n0 * t0;
    let b = v0 + n0 * t1;
    let r = &layout.rings()[ring];
    if r.faces == 1 {
        visit(r.first_face as usize, a, b);
        return;
    }
    let k = r.faces as i64;
    let sector = r.sector_angle() as f32;
    let ua = layout.sector_coordinate(ring, crate::math::atan2(a.y, a.x));
    // The swept angle from a to b, signed; the line's angle about the origin is monotonic and
    // sweeps less than half a turn, so this is the true sweep.
    let sweep = crate::math::atan2(a.perp_dot(b), a.dot(b));
    let ub = ua + sweep / sector;
    let (ja, jb) = (
        crate::math::floor_f32_i64(ua),
        crate::math::floor_f32_i64(ub),
    );
    let face = |j: i64| (r.first_face as i64 + wrap(j, k)) as usize;
    if ja == jb {
        visit(face(ja), a, b);
        return;
    }
    let step = if jb > ja { 1 } else { -1 };
    let mut start = a;
    let mut tcur = t0;
    let mut j = ja;
    while j != jb {
        // Boundary between sector j and j + step.
        let boundary = if step > 0 { j + 1 } else { j };
        let dir = layout.sector_boundary(ring, wrap(boundary, k) as usize);
        let denom = dir.perp_dot(n0);
        let tc = if denom.abs() > 1e-30 {
            (-dir.perp_dot(v0) / denom).clamp(tcur, t1)
        } else {
            tcur
        };
        let end = v0 + n0 * tc;
        visit(face(j), start, end);
        start = end;
        tcur = tc;
        j += step;
    }
    visit(face(jb), start, b);
}

/// A convex polygon on the tangent plane, as at most [`Polygon::MAX`] corners and the
/// half-planes `n·x <= c` bounding it.
///
/// The half-planes come from the 3D corners, not from their projections: the projected line of
/// the 3D edge `P Q` is `m.x x + m.y y + m.z = 0` with `m = P × Q`. A corner just above the
/// horizon projects very far out (radius up to ~1e5), and a line through two projected points
/// would lose most of its offset's digits to cancellation.
#[derive(Clone, Copy, Debug, Default)]
pub struct Polygon {
    corners: [Vec2; Polygon::MAX],
    planes: [(glam::DVec2, f64); Polygon::MAX],
    /// Per edge: the angle `α` of its normal and `sqrt(1 + d²)`, for the closed-form integral
    /// of [`polygon_coverage`] (filled by it: an occluder's outline does not need them).
    edges: [(f64, f64); Polygon::MAX],
    count: usize,
}

impl Polygon {
    /// A triangle clipped by one plane has at most four corners.
    pub const MAX: usize = 4;

    /// A convex polygon from local 3D corners with `z > 0` (either winding), seen from the
    /// origin; `None` for fewer than three corners or no area.
    pub fn from_local(corners: &[glam::Vec3]) -> Option<Polygon> {
        let n = corners.len();
        if !(3..=Self::MAX).contains(&n) || corners.iter().any(|c| !(c.z > 0.0)) {
            return None;
        }
        let mut poly = Polygon {
            count: n,
            ..Default::default()
        };
        let mut inside = glam::DVec3::ZERO;
        for (i, c) in corners.iter().enumerate() {
            poly.corners[i] = Vec2::new(c.x / c.z, c.y / c.z);
            inside += c.as_dvec3() / c.z as f64;
        }
        // A point strictly inside: the mean of the projected corners.
        let inside = glam::DVec2::new(inside.x, inside.y) / n as f64;
        for i in 0..n {
            let j = if i + 1 == n { 0 } else { i + 1 };
            let (a, b) = (corners[i].as_dvec3(), corners[j].as_dvec3());
            let m = a.cross(b);
            let (mut normal, mut c) = (glam::DVec2::new(m.x, m.y), -m.z);
            if normal.dot(inside) > c {
                (normal, c) = (-normal, -c);
            }
            let len = normal.length();
            if !(len > 0.0) || !c.is_finite() {
                return None;
            }
            let (n, d) = (normal / len, c / len);
            poly.planes[i] = (n, d);
        }
        // Degenerate (no area): the inside point lies on an edge line.
        if poly.planes[..n]
            .iter()
            .any(|&(nn, c)| c - nn.dot(inside) <= 1e-12 * (1.0 + inside.length()))
        {
            return None;
        }
        Some(poly)
    }

    /// Fill in the edges' normal angles and `sqrt(1 + d²)`.
    fn with_edge_angles(mut self) -> Polygon {
        for i in 0..self.count {
            let (n, d) = self.planes[i];
            self.edges[i] = (n.y.atan2(n.x), (1.0 + d * d).sqrt());
        }
        self
    }

    /// The projected corners.
    pub fn corners(&self) -> &[Vec2] {
        &self.corners[..self.count]
    }

    /// Whether a tangent-plane point lies inside (boundary included).
    #[inline]
    pub fn contains(&self, p: Vec2) -> bool {
        let p = p.as_dvec2();
        self.planes[..self.count]
            .iter()
            .all(|&(n, c)| n.dot(p) <= c)
    }

    /// The interval of distances `[near, far]` along the unit ray `u` from the origin that lies
    /// inside the polygon, with the edges that bound it (`None` for the near end: the origin is
    /// inside), or `None` if the ray misses.
    #[inline]
    fn ray_interval(&self, u: glam::DVec2) -> Option<(f64, Option<usize>, f64, usize)> {
        let (mut near, mut near_edge, mut far, mut far_edge) = (0.0f64, None, f64::INFINITY, 0);
        for (i, &(n, c)) in self.planes[..self.count].iter().enumerate() {
            let nu = n.dot(u);
            if nu > 0.0 {
                if c / nu < far {
                    far = c / nu;
                    far_edge = i;
                }
            } else if nu < 0.0 {
                if c / nu > near {
                    near = c / nu;
                    near_edge = Some(i);
                }
            } else if c < 0.0 {
                return None;
            }
        }
        (far > near && far.is_finite()).then_some((near, near_edge, far, far_edge))
    }

    /// `∫ g(r_e(φ)) dφ` over `[a, b]` for edge `e`'s line `r_e(φ) = c / (n·u(φ))`, in closed form:
    /// with `x = φ - α` (α the normal's angle) and `d` the line's distance from the origin,
    /// `g = 1 - |cos x| / sqrt(cos² x + d²)`, whose integral is `Δφ ∓ Δ asin(sin x / sqrt(1 + d²))`.
    /// `sign` is that of `cos(φ - α)` over the interval: +1 for the far edge, -1 for the near.
    /// The antiderivative's values are cached per edge: consecutive intervals share ends.
    fn edge_integral(&self, e: usize, a: f64, b: f64, sign: f64, cache: &mut EdgeCache) -> f64 {
        let (alpha, k) = self.edges[e];
        let mut f = |phi: f64| {
            let slot = &mut cache.0[e];
            if slot.0 == phi {
                return slot.1;
            }
            let v = ((phi - alpha).sin() / k).clamp(-1.0, 1.0).asin();
            *slot = (phi, v);
            v
        };
        let fa = f(a);
        (b - a) - sign * (f(b) - fa)
    }

    /// Azimuths in `[a, b]` where edge `e`'s line crosses the circle of radius `r`. A crossing
    /// within rounding of either end is kept, clamped to it: an edge that runs (nearly) through
    /// the origin crosses every circle at the azimuth of its corners, which bound the range, and
    /// the corners' azimuths come from their f32 projections (good to about 1e-7).
    fn circle_crossings(&self, e: usize, r: f64, a: f64, b: f64, out: &mut Cuts) {
        const TOLERANCE: f64 = 1e-6;
        let c = self.planes[e].1;
        let d = c.abs();
        if d >= r || r.is_infinite() {
            return;
        }
        let alpha = self.edges[e].0 + if c < 0.0 { std::f64::consts::PI } else { 0.0 };
        let h = (d / r).acos();
        for base in [alpha - h, alpha + h] {
            // Bring into [a, a + 2π) and keep if inside [a, b].
            let t = a + wrap_tau(base - a);
            if t <= b + TOLERANCE {
                out.push(t.min(b));
            } else if t >= a + std::f64::consts::TAU - TOLERANCE {
                out.push(a);
            }
        }
    }

    /// A lower bound of the squared distance from the origin to the polygon: the distance to
    /// the farthest edge line that has the origin outside.
    fn distance_sq_lower_bound(&self) -> f32 {
        let d = self.planes[..self.count]
            .iter()
            .map(|&(_, c)| -c)
            .fold(0.0f64, f64::max);
        (d * d) as f32
    }

    /// The face and solid angle of a polygon that lies inside one face (the usual case for a
    /// distant triangle): all corners in the face, and no edge dipping inside the ring's inner
    /// circle. Its covered solid angle is then its own, in closed form.
    pub fn single_face(&self, layout: &Layout) -> Option<(usize, f64)> {
        self.single_face_in(layout, self.ring_range(layout))
    }

    /// [`Polygon::single_face`] given the polygon's [`Polygon::ring_range`].
    fn single_face_in(
        &self,
        layout: &Layout,
        (ring, ring_hi): (usize, usize),
    ) -> Option<(usize, f64)> {
        // The rings first, the azimuths only if they agree.
        if ring != ring_hi {
            return None;
        }
        let corners = self.corners();
        let face_of = |c: &Vec2| layout.face_in_ring(ring, crate::math::atan2(c.y, c.x));
        let face0 = face_of(&corners[0]);
        let inside = corners[1..].iter().all(|c| face_of(c) == face0);
        inside.then(|| {
            let dir = |c: Vec2| glam::DVec3::new(c.x as f64, c.y as f64, 1.0);
            let omega = (1..corners.len() - 1)
                .map(|i| {
                    triangle_solid_angle(dir(corners[0]), dir(corners[i]), dir(corners[i + 1]))
                })
                .sum();
            (face0, omega)
        })
    }

    /// The azimuth range `[lo, hi]` the polygon spans, unwrapped around its first corner's
    /// angle (`[0, 2π]` if it holds the origin), with each corner's azimuth in that unwrapping
    /// written to `kinks`.
    fn azimuth_range(&self, kinks: &mut [f64; Polygon::MAX]) -> (f64, f64) {
        use std::f64::consts::{PI, TAU};
        let corners = self.corners();
        let angle = |c: Vec2| (c.y as f64).atan2(c.x as f64);
        let phi_ref = angle(corners[0]);
        let (mut lo, mut hi) = (0.0f64, 0.0f64);
        for (k, &c) in kinks.iter_mut().zip(corners) {
            let a = angle(c) - phi_ref;
            let a = a - TAU * ((a + PI) / TAU).floor();
            *k = phi_ref + a;
            lo = lo.min(a);
            hi = hi.max(a);
        }
        if self.contains(Vec2::ZERO) {
            (0.0, TAU)
        } else {
            (phi_ref + lo, phi_ref + hi)
        }
    }

    /// The rings the polygon may reach: from the ring of its distance lower bound to the ring of
    /// its farthest corner.
    fn ring_range(&self, layout: &Layout) -> (usize, usize) {
        let r_max_sq = self
            .corners()
            .iter()
            .map(|c| c.length_squared())
            .fold(0.0, f32::max);
        (
            layout.ring_at(self.distance_sq_lower_bound()),
            layout.ring_at(r_max_sq),
        )
    }
}

/// `1 - cos θ` for the polar angle of tangent-plane radius `r`.
#[inline]
fn g(r: f64) -> f64 {
    if r.is_infinite() {
        1.0
    } else {
        let r2 = r * r;
        // 1 - 1/sqrt(1+r²), rearranged to avoid cancellation at small r.
        r2 / ((1.0 + r2).sqrt() * (1.0 + (1.0 + r2).sqrt()))
    }
}

/// The last azimuth each edge's antiderivative was evaluated at, and its value.
struct EdgeCache([(f64, f64); Polygon::MAX]);

impl EdgeCache {
    fn new() -> Self {
        EdgeCache([(f64::NAN, 0.0); Polygon::MAX])
    }
}

/// The covered solid angle of the polygon within azimuths `[a, b]` and radii `[r_in, r_out]`,
/// given every azimuth in `(a, b)` where the bounding edges or the clamping change (corner
/// azimuths, edge-circle crossings), sorted. Each piece between them integrates in closed form.
fn sector_integral(
    poly: &Polygon,
    cuts: &[f64],
    r_in: f64,
    r_out: f64,
    a: f64,
    b: f64,
    cache: &mut EdgeCache,
) -> f64 {
    let (g_in, g_out) = (g(r_in), g(r_out));
    let mut total = 0.0;
    let mut s = a;
    for &t in cuts.iter().chain(std::iter::once(&b)) {
        if t <= s {
            continue;
        }
        let mid = 0.5 * (s + t);
        let u = glam::DVec2::new(mid.cos(), mid.sin());
        if let Some((near, near_edge, far, far_edge)) = poly.ray_interval(u) {
            if far.min(r_out) > near.max(r_in) {
                let outer = if far >= r_out {
                    g_out * (t - s)
                } else {
                    poly.edge_integral(far_edge, s, t, 1.0, cache)
                };
                let inner = match near_edge {
                    Some(e) if near > r_in => poly.edge_integral(e, s, t, -1.0, cache),
                    _ => g_in * (t - s),
                };
                total += outer - inner;
            }
        }
        s = t;
    }
    total.max(0.0)
}

/// Van Oosterom & Strackee: the solid angle of the triangle of directions `a b c`.
fn triangle_solid_angle(a: glam::DVec3, b: glam::DVec3, c: glam::DVec3) -> f64 {
    let (la, lb, lc) = (a.length(), b.length(), c.length());
    let num = a.dot(b.cross(c)).abs();
    let den = la * lb * lc + a.dot(b) * lc + a.dot(c) * lb + b.dot(c) * la;
    2.0 * num.atan2(den)
}

/// `x` brought into `[0, 2π)`. `rem_euclid` would call `fmod` and `floor` is a libcall on
/// baseline x86-64; truncation to an integer is one instruction.
#[inline]
fn wrap_tau(x: f64) -> f64 {
    use std::f64::consts::TAU;
    let mut t = x - TAU * ((x / TAU) as i64 as f64);
    if t < 0.0 {
        t += TAU;
    }
    if t >= TAU {
        t -= TAU;
    }
    t
}

/// The azimuths where a polygon's integrand changes form within one ring: its corners (at most
/// [`Polygon::MAX`]) and each edge line's crossings of the ring's two circles (two per circle),
/// on the stack (this runs once per ring per polygon per shading point).
#[derive(Clone, Copy)]
struct Cuts {
    values: [f64; Polygon::MAX * 5],
    len: usize,
}

impl Default for Cuts {
    fn default() -> Cuts {
        Cuts {
            values: [0.0; Polygon::MAX * 5],
            len: 0,
        }
    }
}

impl Cuts {
    fn clear(&mut self) {
        self.len = 0;
    }
    fn push(&mut self, x: f64) {
        // The counts above bound len; a slot beyond them would be a bug, kept harmless.
        if let Some(slot) = self.values.get_mut(self.len) {
            *slot = x;
            self.len += 1;
        }
    }
    fn sort(&mut self) {
        self.values[..self.len].sort_unstable_by(|x, y| x.total_cmp(y));
    }
    fn as_slice(&self) -> &[f64] {
        &self.values[..self.len]
    }
}

/// Call `visit(face, solid_angle)` for every face the polygon covers, with the solid angle of
/// the part of the face it covers.
pub fn polygon_coverage(layout: &Layout, poly: &Polygon, visit: &mut impl FnMut(usize, f32)) {
    let (ring_lo, ring_hi) = poly.ring_range(layout);
    if let Some((face, omega)) = poly.single_face_in(layout, (ring_lo, ring_hi)) {
        visit(face, omega as f32);
        return;
    }
    let poly = &poly.with_edge_angles();
    let corners = poly.corners();
    let contains_origin = poly.contains(Vec2::ZERO);
    let mut kinks = [0.0f64; Polygon::MAX];
    let (phi_lo, phi_hi) = poly.azimuth_range(&mut kinks);
    let kinks = &kinks[..corners.len()];
    let radii = layout.radii_sq();
    let mut cuts = Cuts::default();
    for ring in ring_lo..=ring_hi {
        let r_in = if ring == 0 {
            0.0
        } else {
            (radii[ring - 1] as f64).sqrt()
        };
        let r_out = radii
            .get(ring)
            .map_or(f64::INFINITY, |r| (*r as f64).sqrt());
        let r = &layout.rings()[ring];
        // Every azimuth in the range where the integrand changes form, once for the ring.
        cuts.clear();
        for e in 0..poly.count {
            poly.circle_crossings(e, r_in, phi_lo, phi_hi, &mut cuts);
            poly.circle_crossings(e, r_out, phi_lo, phi_hi, &mut cuts);
        }
        // The polygon's azimuth extent inside this ring's annulus: it is attained at a corner
        // inside the annulus or where an edge crosses one of its circles (edge pieces and arcs
        // are monotonic in azimuth), unless the polygon holds the origin. Faces outside it are
        // not integrated: at a wide polygon's outer rings most of its range is empty.
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for &t in cuts.as_slice() {
            (lo, hi) = (lo.min(t), hi.max(t));
        }
        let (rin2, rout2) = (r_in * r_in * (1.0 - 1e-9), r_out * r_out * (1.0 + 1e-9));
        for (&k, c) in kinks.iter().zip(corners) {
            let t = phi_lo + wrap_tau(k - phi_lo);
            if t > phi_lo && t < phi_hi {
                cuts.push(t);
            }
            let r2 = c.length_squared() as f64;
            if r2 >= rin2 && r2 <= rout2 {
                (lo, hi) = (lo.min(t), hi.max(t));
            }
        }
        let (phi_lo, phi_hi) = if contains_origin {
            (phi_lo, phi_hi)
        } else if lo < hi {
            (lo.max(phi_lo), hi.min(phi_hi))
        } else {
            continue;
        };
        cuts.sort();
        let cuts = cuts.as_slice();
        let mut cache = EdgeCache::new();
        if r.faces == 1 {
            let (i0, i1) = (
                cuts.partition_point(|&c| c <= phi_lo),
                cuts.partition_point(|&c| c < phi_hi),
            );
            let omega =
                sector_integral(poly, &cuts[i0..i1], r_in, r_out, phi_lo, phi_hi, &mut cache);
            if omega > 0.0 {
                visit(r.first_face as usize, omega as f32);
            }
            continue;
        }
        let sector = r.sector_angle();
        let ua = (phi_lo - r.phi0) / sector;
        let ub = ua + (phi_hi - phi_lo) / sector;
        let (ja, jb) = (
            ua.floor() as i64,
            (ub.ceil() as i64 - 1).max(ua.floor() as i64),
        );
        for j in ja..=jb {
            let s0 = (phi_lo + (j as f64 - ua) * sector).max(phi_lo);
            let s1 = (phi_lo + (j as f64 + 1.0 - ua) * sector).min(phi_hi);
            if s1 <= s0 {
                continue;
            }
            let (i0, i1) = (
                cuts.partition_point(|&c| c <= s0),
                cuts.partition_point(|&c| c < s1),
            );
            let omega = sector_integral(poly, &cuts[i0..i1], r_in, r_out, s0, s1, &mut cache);
            if omega > 0.0 {
                visit(
                    (r.first_face as i64 + wrap(j, r.faces as i64)) as usize,
                    omega as f32,
                );
            }
        }
    }
}

/// The solid angle a set of polygons covers in each face, integrated edge by edge.
///
/// In one ring, with radii `r_in..r_out`, the solid angle a region covers over the azimuths
/// of a sector is, by Green's theorem, the integral along the region's boundary (counter-
/// clockwise) of `F(r) dφ` with `F(r) = g(clamp(r, r_in, r_out)) - g(r_in)`: `dF ∧ dφ` is the
/// solid angle element on the annulus and zero off it, and `F` vanishes near the origin, so the
/// origin needs no special case. Each edge's integral splits, per ring, into azimuths where the
/// edge runs inside the inner circle (nothing), inside the annulus (the closed form of
/// [`Polygon`]'s edge integral), and outside the outer circle (the constant `g_out - g_in`).
/// Constant parts go whole sectors at a time into a difference array, so an edge far out costs
/// a few operations per ring, not per face.
///
/// The sum is linear in the boundary, so an edge that two polygons traverse in opposite
/// directions cancels: of a mesh only the outline needs integrating (the caller skips the
/// shared edges of two triangles that both take part).
#[derive(Clone, Debug, Default)]
pub struct EdgeCoverage {
    /// Covered solid angle per face, `F` per hemisphere.
    acc: Vec<f64>,
    /// Per face: the difference array of per-radian constants over whole sectors.
    diff: Vec<f64>,
    /// Per hemisphere and ring: whether `diff` holds anything there.
    dirty: Vec<bool>,
}

impl EdgeCoverage {
    /// Start over for `hemispheres` hemispheres of `layout`.
    pub fn reset(&mut self, layout: &Layout, hemispheres: usize) {
        let n = layout.face_count() * hemispheres;
        for buf in [&mut self.acc, &mut self.diff] {
            buf.clear();
            buf.resize(n, 0.0);
        }
        self.dirty.clear();
        self.dirty.resize(layout.rings().len() * hemispheres, false);
    }

    /// Add `omega` to face `face` of hemisphere `hemi` directly (a polygon inside one face).
    pub fn add(&mut self, layout: &Layout, hemi: usize, face: usize, omega: f64) {
        self.acc[hemi * layout.face_count() + face] += omega;
    }

    /// Add the boundary integral along the edge from local direction `p` to `q` (both with
    /// `z > 0`; any length), times `sign`: +1 for an edge of a polygon whose corners run
    /// counter-clockwise on the tangent plane, -1 for clockwise.
    pub fn edge(&mut self, layout: &Layout, hemi: usize, p: glam::Vec3, q: glam::Vec3, sign: f64) {
        use std::f64::consts::{FRAC_PI_2, PI};
        let (p3, q3) = (p.as_dvec3(), q.as_dvec3());
        let (pp, qq) = (
            glam::DVec2::new(p3.x / p3.z, p3.y / p3.z),
            glam::DVec2::new(q3.x / q3.z, q3.y / q3.z),
        );
        // The signed azimuth the edge sweeps (less than half a turn for an edge not through
        // the origin).
        let delta = pp.perp_dot(qq).atan2(pp.dot(qq));
        if !(delta != 0.0) || !pp.is_finite() || !qq.is_finite() {
            return;
        }
        // The edge's line `n·x = d` (n unit, d >= 0), from the 3D corners for precision (as in
        // `Polygon::from_local`).
        let m = p3.cross(q3);
        let len = glam::DVec2::new(m.x, m.y).length();
        if !(len > 0.0) {
            return;
        }
        let (mut n, mut d) = (glam::DVec2::new(m.x, m.y) / len, -m.z / len);
        if d < 0.0 {
            (n, d) = (-n, -d);
        }
        let alpha = n.y.atan2(n.x);
        let k = (1.0 + d * d).sqrt();
        // Integrate over increasing azimuth: from p's azimuth forward, or from q's with the sign
        // turned.
        let (from, span, sign) = if delta > 0.0 {
            (pp, delta, sign)
        } else {
            (qq, -delta, -sign)
        };
        // `x = φ - α` along the edge lies within (-π/2, π/2), where `r(x) = d / cos x`.
        let mut x_lo = from.y.atan2(from.x) - alpha;
        if x_lo > PI {
            x_lo -= std::f64::consts::TAU;
        } else if x_lo <= -PI {
            x_lo += std::f64::consts::TAU;
        }
        let x_lo = x_lo.clamp(-FRAC_PI_2, FRAC_PI_2);
        let x_hi = (x_lo + span).min(FRAC_PI_2);
        let (rp, rq) = (pp.length(), qq.length());
        let r_max = rp.max(rq);
        let r_min = if x_lo <= 0.0 && x_hi >= 0.0 {
            d
        } else {
            rp.min(rq)
        };
        let base = hemi * layout.face_count();
        let radii = layout.ring_radii();
        // acos(d / r) for a circle the line reaches inside of; -1 where it does not.
        let h = |r: f64| {
            if r.is_infinite() {
                FRAC_PI_2
            } else if d < r {
                (d / r).acos()
            } else {
                -1.0
            }
        };
        for (i, ring) in layout.rings().iter().enumerate() {
            let (r_lo, r_out) = (if i == 0 { 0.0 } else { radii[i - 1] }, radii[i]);
            if r_lo >= r_max {
                break; // the edge runs inside this ring's inner circle, and every one after
            }
            let g_in = 1.0 - ring.cos_inner;
            let c = (1.0 - ring.cos_outer) - g_in;
            let dirty = hemi * layout.rings().len() + i;
            if r_out <= r_min || d >= r_out {
                // Beyond the outer circle all along.
                self.constant(base, ring, dirty, alpha + x_lo, alpha + x_hi, sign * c);
                continue;
            }
            let (h_lo, h_out) = (if i == 0 { -1.0 } else { h(r_lo) }, h(r_out));
            // Beyond the outer circle where |x| > h_out; in the annulus where h_lo <= |x| <= h_out.
            self.constant(
                base,
                ring,
                dirty,
                alpha + x_lo,
                alpha + x_hi.min(-h_out),
                sign * c,
            );
            self.constant(
                base,
                ring,
                dirty,
                alpha + x_lo.max(h_out),
                alpha + x_hi,
                sign * c,
            );
            if h_lo < 0.0 {
                self.curved(
                    base,
                    ring,
                    alpha,
                    x_lo.max(-h_out),
                    x_hi.min(h_out),
                    g_in,
                    k,
                    sign,
                );
            } else {
                self.curved(
                    base,
                    ring,
                    alpha,
                    x_lo.max(-h_out),
                    x_hi.min(-h_lo),
                    g_in,
                    k,
                    sign,
                );
                self.curved(
                    base,
                    ring,
                    alpha,
                    x_lo.max(h_lo),
                    x_hi.min(h_out),
                    g_in,
                    k,
                    sign,
                );
            }
        }
    }

    /// Add `value` per radian over azimuths `[a, b]` of `ring`.
    fn constant(
        &mut self,
        base: usize,
        ring: &crate::igloo::Ring,
        dirty: usize,
        a: f64,
        b: f64,
        value: f64,
    ) {
        if !(b > a) {
            return;
        }
        let first = base + ring.first_face as usize;
        if ring.faces == 1 {
            self.acc[first] += value * (b - a);
            return;
        }
        let k = ring.faces as i64;
        let sector = ring.sector_angle();
        let inv = ring.sectors_per_radian();
        let (ua, ub) = ((a - ring.phi0) * inv, (b - ring.phi0) * inv);
        let (ja, jb) = (crate::math::floor_i64(ua), crate::math::floor_i64(ub));
        let face = |j: i64| first + wrap(j, k) as usize;
        if ja >= jb {
            self.acc[face(ja)] += value * (b - a);
            return;
        }
        self.acc[face(ja)] += value * sector * ((ja + 1) as f64 - ua);
        self.acc[face(jb)] += value * sector * (ub - jb as f64);
        // Whole sectors ja + 1 ..= jb - 1, wrapped: +value at the first, -value after the last.
        let (mut start, mut count) = (wrap(ja + 1, k), jb - ja - 1);
        while count > 0 {
            let run = count.min(k - start);
            self.diff[first + start as usize] += value;
            if start + run < k {
                self.diff[first + (start + run) as usize] -= value;
            }
            count -= run;
            start = 0;
        }
        self.dirty[dirty] = true;
    }

    /// Add `sign ∫ (g(r(x)) - g_in) dx` over `x` in `[a, b]` for the line `r(x) = d / cos x`
    /// at normal angle `alpha` (`k = sqrt(1 + d²)`), split at `ring`'s sector lines.
    #[allow(clippy::too_many_arguments)]
    fn curved(
        &mut self,
        base: usize,
        ring: &crate::igloo::Ring,
        alpha: f64,
        a: f64,
        b: f64,
        g_in: f64,
        k: f64,
        sign: f64,
    ) {
        if !(b > a) {
            return;
        }
        // ∫ g(d / cos x) dx = x - asin(sin x / k).
        let anti = |x: f64| x * (1.0 - g_in) - (x.sin() / k).clamp(-1.0, 1.0).asin();
        let first = base + ring.first_face as usize;
        if ring.faces == 1 {
            self.acc[first] += sign * (anti(b) - anti(a));
            return;
        }
        let faces = ring.faces as i64;
        let sector = ring.sector_angle();
        let mut j = crate::math::floor_i64((alpha + a - ring.phi0) * ring.sectors_per_radian());
        let mut f0 = anti(a);
        loop {
            let x1 = (ring.phi0 + (j + 1) as f64 * sector - alpha).min(b);
            let f1 = anti(x1);
            self.acc[first + wrap(j, faces) as usize] += sign * (f1 - f0);
            if x1 >= b {
                break;
            }
            (f0, j) = (f1, j + 1);
        }
    }

    /// Finish: settle the whole-sector constants and call `visit(index, omega)` for every face
    /// (`F` per hemisphere, hemisphere 0 first) with the solid angle covered there.
    pub fn finish(&mut self, layout: &Layout, visit: &mut impl FnMut(usize, f64)) {
        let (faces, rings) = (layout.face_count(), layout.rings().len());
        for (slot, dirty) in self.dirty.iter_mut().enumerate() {
            if !*dirty {
                continue;
            }
            *dirty = false;
            let ring = &layout.rings()[slot % rings];
            let first = (slot / rings) * faces + ring.first_face as usize;
            let sector = ring.sector_angle();
            let mut run = 0.0;
            for i in first..first + ring.faces as usize {
                run += std::mem::take(&mut self.diff[i]);
                self.acc[i] += run * sector;
            }
        }
        for (i, omega) in self.acc.iter_mut().enumerate() {
            visit(i, std::mem::take(omega));
        }
    }
}

/// `∫ cos θ dω` over a tangent-plane polygon (its corners' directions `(x, y, 1)` joined by
/// great arcs), by Lambert's formula: half the sum over the edges of the arc's angle times the
/// `z` of its plane's unit normal. What a Lambertian surface facing `+z` receives from a
/// polygon of unit radiance.
pub(crate) fn projected_solid_angle(poly: &Polygon) -> f64 {
    let corners = poly.corners();
    let dir = |c: Vec2| glam::DVec3::new(c.x as f64, c.y as f64, 1.0).normalize();
    let mut sum = 0.0;
    for (i, &c) in corners.iter().enumerate() {
        let (a, b) = (dir(c), dir(corners[(i + 1) % corners.len()]));
        let normal = a.cross(b);
        let length = normal.length();
        if length > 0.0 {
            sum += a.dot(b).clamp(-1.0, 1.0).acos() * normal.z / length;
        }
    }
    (0.5 * sum).abs()
}

/// Clip a local triangle to just above the horizon, as a tangent-plane polygon.
pub(crate) fn clip_polygon_above(tri: [glam::Vec3; 3]) -> Option<Polygon> {
    let c = clip_above_triangle(tri);
    Polygon::from_local(&c.corners[..c.count])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::igloo::LayoutParams;
    use glam::Vec3;

    /// Lambert's formula against the cosine summed over a fine subdivision of the triangle, in
    /// double precision: small and large triangles, near the top and low over the horizon.
    #[test]
    fn projected_solid_angle_is_the_cosine_integral() {
        use glam::DVec3;
        let brute = |t: [DVec3; 3]| {
            let n = 400;
            let mut sum = 0.0;
            // n² small triangles of the barycentric grid: each its solid angle (Van Oosterom
            // and Strackee) times the cosine at its centroid.
            let at = |i: usize, j: usize| {
                t[0] + (t[1] - t[0]) * (i as f64 / n as f64) + (t[2] - t[0]) * (j as f64 / n as f64)
            };
            let omega = |a: DVec3, b: DVec3, c: DVec3| {
                let (a, b, c) = (a.normalize(), b.normalize(), c.normalize());
                let num = a.dot(b.cross(c)).abs();
                let den = 1.0 + a.dot(b) + b.dot(c) + c.dot(a);
                2.0 * num.atan2(den)
            };
            for i in 0..n {
                for j in 0..n - i {
                    let (a, b, c) = (at(i, j), at(i + 1, j), at(i, j + 1));
                    sum += omega(a, b, c) * ((a + b + c) / 3.0).normalize().z;
                    if i + j + 1 < n {
                        let d = at(i + 1, j + 1);
                        sum += omega(b, d, c) * ((b + d + c) / 3.0).normalize().z;
                    }
                }
            }
            sum
        };
        for (centre, size) in [
            (Vec3::new(0.3, -0.2, 1.0), 0.8),
            (Vec3::new(3.9, 0.5, 0.7), 0.1),
            (Vec3::new(-2.0, 3.0, 0.4), 1.5),
            (Vec3::new(0.1, 0.1, 4.0), 0.05),
        ] {
            let tri = [
                centre + Vec3::new(size, 0.0, 0.1 * size),
                centre + Vec3::new(-0.5 * size, 0.8 * size, 0.0),
                centre + Vec3::new(-0.3 * size, -0.9 * size, -0.1 * size),
            ];
            let poly = clip_polygon_above(tri).unwrap();
            let got = projected_solid_angle(&poly);
            let want = brute(tri.map(|v| v.as_dvec3()));
            assert!(
                (got / want - 1.0).abs() < 1e-4,
                "{centre} {size}: {got} vs {want}"
            );
        }
    }

    /// Per face, the outline integral of a clipped triangle equals the face-by-face integral of
    /// [`polygon_coverage`]: triangles near and far, crossing the horizon, holding the top,
    /// wound either way.
    #[test]
    fn edge_integrals_match_face_integrals() {
        let mut state = 0x9e37_79b9u32;
        let mut rnd = move || {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            state as f32 / u32::MAX as f32
        };
        for f in [1u32, 16, 64, 256, 1024] {
            let layout = Layout::new(LayoutParams::new(f)).unwrap();
            let n = layout.face_count();
            let mut cov = EdgeCoverage::default();
            let (mut want, mut got) = (vec![0.0f64; n], vec![0.0f64; n]);
            let mut checked = 0;
            for case in 0..400 {
                let centre = Vec3::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.2) * 3.0;
                let size = [0.01, 0.3, 2.0][case % 3];
                let tri = [0; 3]
                    .map(|_| centre + Vec3::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.5) * size);
                let clipped = clip_above_triangle(tri);
                let Some(poly) = Polygon::from_local(&clipped.corners[..clipped.count]) else {
                    continue;
                };
                want.fill(0.0);
                polygon_coverage(&layout, &poly, &mut |face, omega| {
                    want[face] += omega as f64
                });
                cov.reset(&layout, 1);
                let [a, b, c] = tri.map(|v| v.as_dvec3());
                let sign = if a.dot(b.cross(c)) > 0.0 { 1.0 } else { -1.0 };
                let k = clipped.count;
                for e in 0..k {
                    cov.edge(
                        &layout,
                        0,
                        clipped.corners[e],
                        clipped.corners[(e + 1) % k],
                        sign,
                    );
                }
                cov.finish(&layout, &mut |face, omega| got[face] = omega);
                for face in 0..n {
                    let omega = layout.faces()[face].solid_angle as f64;
                    assert!(
                        (got[face] - want[face]).abs() < 2e-6 * omega,
                        "F={f} case {case} face {face}: {} vs {} (of {omega})",
                        got[face],
                        want[face]
                    );
                }
                checked += 1;
            }
            assert!(
                checked > 250,
                "F={f}: only {checked} triangles above the horizon"
            );
        }
    }
}
