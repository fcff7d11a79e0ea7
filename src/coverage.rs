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

use crate::igloo::Layout;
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
    let (ja, jb) = (ua.floor() as i64, ub.floor() as i64);
    let face = |j: i64| (r.first_face as i64 + j.rem_euclid(k)) as usize;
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
        let dir = layout.sector_boundary(ring, boundary.rem_euclid(k) as usize);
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
    /// Per edge: the angle `α` of its normal and `sqrt(1 + d²)`, for the closed-form integral.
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
            let (a, b) = (corners[i].as_dvec3(), corners[(i + 1) % n].as_dvec3());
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
            poly.edges[i] = (n.y.atan2(n.x), (1.0 + d * d).sqrt());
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
    use std::f64::consts::{PI, TAU};
    let corners = poly.corners();
    // A polygon inside one face (the usual case for a distant triangle) covers its own solid
    // angle there: all corners in the face, and no edge dipping inside the ring's inner circle.
    let face0 = layout.face_at_plane(corners[0].x, corners[0].y);
    if corners[1..]
        .iter()
        .all(|c| layout.face_at_plane(c.x, c.y) == face0)
        && layout.ring_at(poly.distance_sq_lower_bound()) == layout.ring_of_face(face0)
    {
        let dir = |c: Vec2| glam::DVec3::new(c.x as f64, c.y as f64, 1.0);
        let omega: f64 = (1..corners.len() - 1)
            .map(|i| triangle_solid_angle(dir(corners[0]), dir(corners[i]), dir(corners[i + 1])))
            .sum();
        visit(face0, omega as f32);
        return;
    }
    let contains_origin = poly.contains(Vec2::ZERO);
    // Azimuth range [phi_lo, phi_hi], unwrapped around the first corner's angle.
    let angle = |c: Vec2| (c.y as f64).atan2(c.x as f64);
    let phi_ref = angle(corners[0]);
    let mut kinks = [0.0f64; Polygon::MAX];
    let (mut lo, mut hi) = (0.0f64, 0.0f64);
    for (k, &c) in kinks.iter_mut().zip(corners) {
        let a = angle(c) - phi_ref;
        let a = a - TAU * ((a + PI) / TAU).floor();
        *k = phi_ref + a;
        lo = lo.min(a);
        hi = hi.max(a);
    }
    let kinks = &kinks[..corners.len()];
    let (phi_lo, phi_hi) = if contains_origin {
        (0.0, TAU)
    } else {
        (phi_ref + lo, phi_ref + hi)
    };
    let r_max_sq = corners
        .iter()
        .map(|c| c.length_squared())
        .fold(0.0, f32::max);
    let ring_lo = layout.ring_at(poly.distance_sq_lower_bound());
    let ring_hi = layout.ring_at(r_max_sq);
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
                    (r.first_face as i64 + j.rem_euclid(r.faces as i64)) as usize,
                    omega as f32,
                );
            }
        }
    }
}
