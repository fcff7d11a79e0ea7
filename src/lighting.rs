//! Lighting: the radiance arriving in each igloo face.
//!
//! The igloo turns a shading point's incoming light into one number per face: the mean radiance
//! over the face's solid angle, `L_f = (1/Ω_f) ∫_f L(ω) dω`. A shader then weights it by the
//! face's visibility and its BSDF integral ([`crate::shading`]). Each source is integrated over
//! the faces as exactly as is cheap:
//!
//! - **Area lights** (rectangles, disks, spheres) are polygons: their triangles are projected and
//!   clipped like occluding triangles and cover each face by an exact solid angle
//!   ([`crate::coverage::polygon_coverage`]). A disk is a 12-gon of the disk's area; a sphere is
//!   the disk of its silhouette, which subtends the same cap.
//! - **Distant lights** (a sun of small angular size) put their irradiance in the face that
//!   contains their direction.
//! - **A constant environment** is exact; **a sky gradient** linear in `ω · up` is exact too,
//!   through each face's `∫ ω dω`.
//! - **An environment map** (lat-long, OpenEXR's convention, which UsdLux's DomeLight follows:
//!   +Y up at the top row; longitude 0 toward +Z at the centre column, +π/2 toward +X, `u = 0`
//!   at longitude +π) is split in two when it is prepared. Its hottest texels (a sun: up to
//!   33,664 in the shared sunrise map against a mean of 0.47) become a few hundred directional
//!   deltas of their exact power, which land in whichever face contains them; what remains is
//!   smooth and is convolved once with a cone of one face's solid angle, so one lookup at a
//!   face's centre gives the mean over a face-sized region. A single texel lookup per face would
//!   alias: a face at `F = 256` spans about 9°, dozens of texels of a 1k map.
//!
//! Radiance units are the caller's; for a UsdLux scene they are the lights' `intensity ×
//! 2^exposure × color` (see `io::Light`).

use crate::coverage::polygon_coverage;
use crate::igloo::Layout;
use crate::projection::{flip, Frame};
use crate::visibility::{clip_polygon_above, Options, PointKind, ShadingPoint};
use crate::Error;
use glam::{Mat3, Vec3};
use std::f32::consts::{PI, TAU};

/// The shape of an area light, in world space. Rectangles and disks emit from one side only,
/// toward `normal`; spheres emit outward everywhere.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Emitter {
    /// A parallelogram `center ± half_u ± half_v` (a rectangle when they are orthogonal);
    /// `normal` is perpendicular to both.
    Rect {
        /// Centre.
        center: Vec3,
        /// Half of the first edge.
        half_u: Vec3,
        /// Half of the second edge.
        half_v: Vec3,
        /// Unit direction it emits toward.
        normal: Vec3,
    },
    /// A disk.
    Disk {
        /// Centre.
        center: Vec3,
        /// Unit direction it emits toward (the disk's plane is perpendicular to it).
        normal: Vec3,
        /// Radius.
        radius: f32,
    },
    /// A sphere.
    Sphere {
        /// Centre.
        center: Vec3,
        /// Radius.
        radius: f32,
    },
}

/// An area light of uniform radiance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AreaLight {
    /// Where it is.
    pub emitter: Emitter,
    /// Emitted radiance, linear RGB.
    pub radiance: Vec3,
}

/// A light at infinity of small angular size (a sun).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DistantLight {
    /// Unit direction toward the light.
    pub direction: Vec3,
    /// Irradiance on a plane facing it, linear RGB.
    pub irradiance: Vec3,
}

/// Light arriving from infinitely far away in every direction.
#[derive(Clone, Debug, Default)]
pub enum Environment {
    /// None.
    #[default]
    Black,
    /// The same radiance from every direction (ambient occlusion when it is 1).
    Constant(Vec3),
    /// A gradient linear in `ω · up`: `top` straight up, `bottom` straight down.
    Sky {
        /// Radiance toward `up`.
        top: Vec3,
        /// Radiance toward `-up`.
        bottom: Vec3,
        /// Unit up direction.
        up: Vec3,
    },
    /// A prepared lat-long environment map.
    Map(Box<EnvironmentMap>),
}

/// All the light of a scene.
#[derive(Clone, Debug, Default)]
pub struct Lighting {
    /// Area lights.
    pub area: Vec<AreaLight>,
    /// Distant lights.
    pub distant: Vec<DistantLight>,
    /// The environment.
    pub environment: Environment,
}

/// Sides of the polygon that stands in for a disk.
const DISK_SIDES: usize = 12;
/// A face whose open fraction (the part no area light covers) is below this is taken as
/// covered whole, as the triangle pass snaps its coverage: summed in single precision, a
/// light's coverage of a face it covers whole falls short of 1 by a few ulps.
const OPEN_SNAP: f32 = 1e-6;

impl Lighting {
    /// Ambient occlusion lighting: a constant white environment of radiance 1.
    pub fn ambient() -> Lighting {
        Lighting {
            environment: Environment::Constant(Vec3::ONE),
            ..Default::default()
        }
    }

    /// Check every light: finite values, unit-length normals and directions (within 1e-3), a
    /// rectangle's normal perpendicular to its edges, positive sizes, non-negative radiance.
    pub fn validate(&self) -> Result<(), Error> {
        let color_ok = |c: Vec3| c.is_finite() && c.min_element() >= 0.0;
        let unit = |v: Vec3| v.is_finite() && (v.length() - 1.0).abs() < 1e-3;
        for (i, l) in self.area.iter().enumerate() {
            let ok = color_ok(l.radiance)
                && match l.emitter {
                    Emitter::Rect {
                        center,
                        half_u,
                        half_v,
                        normal,
                    } => {
                        center.is_finite()
                            && half_u.is_finite()
                            && half_v.is_finite()
                            && unit(normal)
                            && half_u
                                .cross(half_v)
                                .try_normalize()
                                .is_some_and(|n| n.dot(normal).abs() > 0.999)
                    }
                    Emitter::Disk {
                        center,
                        normal,
                        radius,
                    } => center.is_finite() && unit(normal) && radius > 0.0 && radius.is_finite(),
                    Emitter::Sphere { center, radius } => {
                        center.is_finite() && radius > 0.0 && radius.is_finite()
                    }
                };
            if !ok {
                return Err(Error::invalid(format!(
                    "area light {i}: non-finite or negative values, a zero size or a normal that is not unit length"
                )));
            }
        }
        for (i, l) in self.distant.iter().enumerate() {
            if !(unit(l.direction) && color_ok(l.irradiance)) {
                return Err(Error::invalid(format!(
                    "distant light {i}: direction must be unit length and irradiance finite and non-negative"
                )));
            }
        }
        let env_ok = match &self.environment {
            Environment::Black | Environment::Map(_) => true,
            Environment::Constant(c) => color_ok(*c),
            Environment::Sky { top, bottom, up } => {
                color_ok(*top) && color_ok(*bottom) && unit(*up)
            }
        };
        if !env_ok {
            return Err(Error::invalid(
                "environment: radiance must be finite and non-negative, up unit length",
            ));
        }
        Ok(())
    }

    /// The mean radiance arriving in each face at `point`: `out` gets `F` values per hemisphere
    /// (the order of the visibility values), for the frame that `opts` fixes (its seed and frame
    /// rotation, as in the visibility query). Light from below a surface point's horizon is
    /// dropped; a point on the emitting side of no light gets only the environment.
    pub fn incident(
        &self,
        layout: &Layout,
        point: ShadingPoint,
        opts: &Options,
        out: &mut [Vec3],
    ) -> Result<(), Error> {
        let f = layout.face_count();
        let hemispheres = point.hemispheres();
        let n = f * hemispheres;
        if !(point.position.is_finite() && point.axis.is_finite() && point.axis.length() > 0.0) {
            return Err(Error::invalid(
                "shading point: non-finite position or zero axis",
            ));
        }
        if out.len() < n {
            return Err(Error::BufferTooSmall {
                need: n,
                got: out.len(),
            });
        }
        let out = &mut out[..n];
        let point = ShadingPoint {
            axis: point.axis.normalize(),
            ..point
        };
        let frame = Frame::new(point.position, point.axis, opts.seed, opts.rotate_frame);
        let faces = layout.faces();
        self.environment_into(layout, &frame, hemispheres, out);
        // An area light hides the environment behind it: each face's covered fraction trades
        // the face's mean environment radiance for the light's, until none is left (lights in
        // front of each other both add; a face's environment is hidden at most once). The
        // lights are summed apart and the environment's open fraction added at the end: taking
        // the hidden part off a bright environment as each light comes left rounding errors
        // of that environment's size, and a negative radiance where a light covers the face.
        let (environment, mut open): (Vec<Vec3>, Vec<f32>) = if self.area.is_empty() {
            (Vec::new(), Vec::new())
        } else {
            let environment = out.to_vec();
            out.fill(Vec3::ZERO);
            (environment, vec![1.0; n])
        };
        for light in &self.area {
            emitter_triangles(&light.emitter, point.position, &mut |tri| {
                let local = tri.map(|v| frame.to_local(v - point.position));
                for h in 0..hemispheres {
                    let t = if h == 0 { local } else { local.map(flip) };
                    if let Some(poly) = clip_polygon_above(t) {
                        polygon_coverage(layout, &poly, &mut |face, omega| {
                            let i = h * f + face;
                            let c = omega / faces[face].solid_angle;
                            open[i] -= c.min(open[i]);
                            out[i] += light.radiance * c;
                        });
                    }
                }
            });
        }
        for ((o, e), &open) in out.iter_mut().zip(&environment).zip(&open) {
            // A face the lights cover whole keeps a few ulps of open fraction from the rounding
            // of its coverage, which would show a sliver of a bright environment through them.
            if open > OPEN_SNAP {
                *o += *e * open;
            }
        }
        for light in &self.distant {
            if let Some(i) = face_of_world(layout, &frame, point.kind, light.direction) {
                out[i] += light.irradiance / faces[i % f].solid_angle;
            }
        }
        Ok(())
    }

    /// The radiance a ray from `origin` toward unit `dir` meets first among the area lights
    /// (from their emitting side), else the environment's, unfiltered: what a ray tracer sees
    /// (distant lights, being deltas, are not seen by rays). Occluders are the caller's.
    pub fn radiance(&self, origin: Vec3, dir: Vec3) -> Vec3 {
        let mut best = (f32::INFINITY, None);
        for light in &self.area {
            if let Some(t) = hit_emitter(&light.emitter, origin, dir) {
                if t < best.0 {
                    best = (t, Some(light.radiance));
                }
            }
        }
        if let (_, Some(l)) = best {
            return l;
        }
        match &self.environment {
            Environment::Black => Vec3::ZERO,
            Environment::Constant(c) => *c,
            Environment::Sky { top, bottom, up } => {
                (*top + *bottom) * 0.5 + (*top - *bottom) * (0.5 * dir.dot(*up))
            }
            Environment::Map(map) => map.radiance(dir),
        }
    }

    fn environment_into(
        &self,
        layout: &Layout,
        frame: &Frame,
        hemispheres: usize,
        out: &mut [Vec3],
    ) {
        let faces = layout.faces();
        let f = faces.len();
        match &self.environment {
            Environment::Black => out.fill(Vec3::ZERO),
            Environment::Constant(c) => out.fill(*c),
            Environment::Sky { top, bottom, up } => {
                let (mid, half) = ((*top + *bottom) * 0.5, (*top - *bottom) * 0.5);
                for h in 0..hemispheres {
                    for (o, g) in out[h * f..(h + 1) * f].iter_mut().zip(faces) {
                        let mean_up = frame.to_world(g.vector_integral, h).dot(*up) / g.solid_angle;
                        *o = mid + half * mean_up;
                    }
                }
            }
            Environment::Map(map) => {
                for h in 0..hemispheres {
                    for (o, g) in out[h * f..(h + 1) * f].iter_mut().zip(faces) {
                        *o = map.smooth(frame.to_world(g.direction, h));
                    }
                }
                let kind = if hemispheres == 2 {
                    PointKind::Strand { strand: None }
                } else {
                    PointKind::Surface
                };
                for &(dir, power) in &map.hot {
                    if let Some(i) = face_of_world(layout, frame, kind, map.to_world * dir) {
                        out[i] += power / faces[i % f].solid_angle;
                    }
                }
            }
        }
    }
}

/// The face (index into the visibility values) that holds world direction `d`, or `None` below
/// a surface point's horizon.
fn face_of_world(layout: &Layout, frame: &Frame, kind: PointKind, d: Vec3) -> Option<usize> {
    let local = frame.to_local(d);
    if local.z >= 0.0 {
        Some(layout.face_of_direction(local))
    } else if matches!(kind, PointKind::Strand { .. }) {
        Some(layout.face_count() + layout.face_of_direction(flip(local)))
    } else {
        None
    }
}

/// Call `visit` with world-space triangles that together cover what `point` sees of the
/// emitter, nothing when `point` is behind it (or inside a sphere light).
fn emitter_triangles(e: &Emitter, point: Vec3, visit: &mut impl FnMut([Vec3; 3])) {
    let fan = |center: Vec3, u: Vec3, v: Vec3, radius: f32, visit: &mut dyn FnMut([Vec3; 3])| {
        // A regular polygon of the disk's area.
        let n = DISK_SIDES as f32;
        let r = radius * (TAU / (n * (TAU / n).sin())).sqrt();
        let corner = |k: usize| {
            let a = TAU * k as f32 / n;
            center + (u * a.cos() + v * a.sin()) * r
        };
        for k in 0..DISK_SIDES {
            visit([center, corner(k), corner(k + 1)]);
        }
    };
    match *e {
        Emitter::Rect {
            center,
            half_u,
            half_v,
            normal,
        } => {
            if (point - center).dot(normal) <= 0.0 {
                return;
            }
            let [a, b, c, d] = [
                center - half_u - half_v,
                center + half_u - half_v,
                center + half_u + half_v,
                center - half_u + half_v,
            ];
            visit([a, b, c]);
            visit([a, c, d]);
        }
        Emitter::Disk {
            center,
            normal,
            radius,
        } => {
            if (point - center).dot(normal) <= 0.0 {
                return;
            }
            let (u, v) = normal.any_orthonormal_pair();
            fan(center, u, v, radius, visit);
        }
        Emitter::Sphere { center, radius } => {
            let to_point = point - center;
            let d = to_point.length();
            if d <= radius * 1.000_001 {
                return;
            }
            // The silhouette is a cap of half-angle asin(r/d); a disk through the centre,
            // facing the point, of radius r d / sqrt(d² - r²) subtends the same cap.
            let w = to_point / d;
            let (u, v) = w.any_orthonormal_pair();
            let r = radius * d / (d * d - radius * radius).sqrt();
            fan(center, u, v, r, visit);
        }
    }
}

/// Distance along the ray to the emitter's emitting side, if it is hit there. A disk is the
/// true disk here (igloo uses a 12-gon of equal area).
fn hit_emitter(e: &Emitter, o: Vec3, d: Vec3) -> Option<f32> {
    let plane = |center: Vec3, normal: Vec3| {
        let denom = d.dot(normal);
        // Seen from the emitting side: the ray travels against the normal.
        if !(denom < 0.0) {
            return None;
        }
        let t = (center - o).dot(normal) / denom;
        (t > 0.0).then_some(t)
    };
    match *e {
        Emitter::Rect {
            center,
            half_u,
            half_v,
            normal,
        } => {
            let t = plane(center, normal)?;
            let q = o + d * t - center;
            // For a parallelogram, coordinates along non-orthogonal edges need the dual basis.
            let n = half_u.cross(half_v);
            let a = q.cross(half_v).dot(n) / n.length_squared();
            let b = half_u.cross(q).dot(n) / n.length_squared();
            (a.abs() <= 1.0 && b.abs() <= 1.0).then_some(t)
        }
        Emitter::Disk {
            center,
            normal,
            radius,
        } => {
            let t = plane(center, normal)?;
            ((o + d * t - center).length_squared() <= radius * radius).then_some(t)
        }
        Emitter::Sphere { center, radius } => {
            let oc = o - center;
            let b = oc.dot(d);
            let c = oc.length_squared() - radius * radius;
            let disc = b * b - c;
            if c <= 0.0 || disc < 0.0 {
                return None;
            }
            let t = -b - disc.sqrt();
            (t > 0.0).then_some(t)
        }
    }
}

/// A lat-long environment map prepared for one igloo resolution: hot texels as directional
/// deltas, the rest convolved with a cone of one face's solid angle.
#[derive(Clone, Debug)]
pub struct EnvironmentMap {
    width: usize,
    height: usize,
    /// The smooth part, convolved, row 0 at the top.
    texels: Vec<Vec3>,
    /// Map-space direction and power (`∫ L dω` over the texels it stands for).
    hot: Vec<(Vec3, Vec3)>,
    /// Map space to world space (a rotation).
    to_world: Mat3,
    /// World space to map space.
    to_map: Mat3,
    /// Total power `∫ L dω` over the sphere, for tests and statistics.
    power: Vec3,
    /// The map at the working resolution before the split, for [`EnvironmentMap::radiance`].
    raw: LatLong,
}

/// How many hot directions a map keeps at most.
const MAX_HOT: usize = 512;
/// A texel is hot when its luminance exceeds this many times the map's mean.
const HOT_FACTOR: f32 = 24.0;
/// The resolution the smooth part is convolved at: the cone spans about this many texels.
const TEXELS_PER_CONE_RADIUS: f32 = 4.0;

impl EnvironmentMap {
    /// Prepare a lat-long map of `width x height` linear RGB texels (row 0 at the top; OpenEXR's
    /// and UsdLux's convention, see the module docs) for layouts of `faces_per_hemisphere`
    /// faces. `to_world` turns map directions into world directions (a rotation; identity when
    /// the map's +Y is the world's up). Negative and non-finite texels count as 0.
    pub fn new(
        width: usize,
        height: usize,
        texels: &[Vec3],
        to_world: Mat3,
        faces_per_hemisphere: usize,
    ) -> Result<EnvironmentMap, Error> {
        if width == 0 || height == 0 || width.checked_mul(height) != Some(texels.len()) {
            return Err(Error::invalid(format!(
                "environment map: {} texels for {width} x {height}",
                texels.len()
            )));
        }
        if faces_per_hemisphere == 0 {
            return Err(Error::invalid("environment map: zero faces per hemisphere"));
        }
        let gram = to_world.transpose() * to_world;
        let orthonormal = (gram - Mat3::IDENTITY)
            .to_cols_array()
            .iter()
            .all(|e| e.abs() < 1e-3);
        if !(to_world.is_finite() && orthonormal && to_world.determinant() > 0.0) {
            return Err(Error::invalid(
                "environment map: to_world must be a rotation",
            ));
        }
        let clean = |c: Vec3| {
            if c.is_finite() {
                c.max(Vec3::ZERO)
            } else {
                Vec3::ZERO
            }
        };
        let mut base = LatLong {
            width,
            height,
            texels: texels.iter().map(|&c| clean(c)).collect(),
        };
        // Cone of one face's solid angle: 2π (1 - cos α) = 2π / F.
        let cos_alpha = 1.0 - 1.0 / faces_per_hemisphere as f32;
        let alpha = cos_alpha.acos();
        // Working resolution: no finer than the cone needs (and no finer than given).
        let want_width = ((TAU / alpha) * TEXELS_PER_CONE_RADIUS) as usize;
        let want_width = want_width.max(16);
        if base.width > 2 * want_width {
            base = base.resampled(want_width, (want_width / 2).max(1));
        }
        let power = base.power();
        let raw = base.clone();
        let mean_lum = luminance(power) / (4.0 * PI);
        // Hot texels become deltas, merged per coarse cell of about 0.6 of the cone's radius.
        // Only the brightest MAX_HOT cells are split off; the others stay in the smooth part.
        let mut hot = Vec::new();
        if mean_lum > 0.0 {
            let cell = (alpha * 0.6).max(TAU / base.width as f32);
            let cells_x = ((TAU / cell) as usize).max(1);
            let cells_y = ((PI / cell) as usize).max(1);
            let mut cells: std::collections::BTreeMap<usize, (Vec3, Vec3)> = Default::default();
            let mut hot_texels = Vec::new();
            for y in 0..base.height {
                let omega = base.row_solid_angle(y);
                for x in 0..base.width {
                    let c = base.texels[y * base.width + x];
                    if luminance(c) > HOT_FACTOR * mean_lum {
                        let p = c * omega;
                        let key = (y * cells_y / base.height) * cells_x + x * cells_x / base.width;
                        let e = cells.entry(key).or_insert((Vec3::ZERO, Vec3::ZERO));
                        e.0 += base.direction(x, y) * luminance(p);
                        e.1 += p;
                        hot_texels.push((key, y * base.width + x));
                    }
                }
            }
            let mut ranked: Vec<(usize, (Vec3, Vec3))> = cells.into_iter().collect();
            ranked.sort_by(|a, b| {
                luminance(b.1 .1)
                    .total_cmp(&luminance(a.1 .1))
                    .then(a.0.cmp(&b.0))
            });
            ranked.truncate(MAX_HOT);
            let kept: std::collections::BTreeSet<usize> = ranked.iter().map(|r| r.0).collect();
            for (key, i) in hot_texels {
                if kept.contains(&key) {
                    base.texels[i] = Vec3::ZERO;
                }
            }
            hot = ranked
                .into_iter()
                .map(|(_, (d, p))| (d.try_normalize().unwrap_or(Vec3::Y), p))
                .collect();
        }
        let smooth = base.cone_filtered(cos_alpha);
        Ok(EnvironmentMap {
            width: smooth.width,
            height: smooth.height,
            texels: smooth.texels,
            hot,
            to_world,
            to_map: to_world.transpose(),
            power,
            raw,
        })
    }

    /// The smooth part's mean radiance over a face-sized cone around world direction `d`.
    pub fn smooth(&self, d: Vec3) -> Vec3 {
        let m = self.to_map * d;
        let (u, v) = lat_long_uv(m);
        // Bilinear, wrapping in u, clamped in v, at texel centres.
        let x = u * self.width as f32 - 0.5;
        let y = (v * self.height as f32 - 0.5).clamp(0.0, (self.height - 1) as f32);
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let w = self.width as i64;
        let xi = |k: i64| ((x0 as i64 + k).rem_euclid(w)) as usize;
        let y1 = (y0 as usize + 1).min(self.height - 1);
        let y0 = y0 as usize;
        let t = |x: usize, y: usize| self.texels[y * self.width + x];
        let top = t(xi(0), y0) * (1.0 - fx) + t(xi(1), y0) * fx;
        let bottom = t(xi(0), y1) * (1.0 - fx) + t(xi(1), y1) * fx;
        top * (1.0 - fy) + bottom * fy
    }

    /// The unfiltered radiance from world direction `d` (nearest texel at the working
    /// resolution): what a ray tracer sees.
    pub fn radiance(&self, d: Vec3) -> Vec3 {
        let (u, v) = lat_long_uv(self.to_map * d);
        let x = ((u * self.raw.width as f32) as usize).min(self.raw.width - 1);
        let y = ((v * self.raw.height as f32) as usize).min(self.raw.height - 1);
        self.raw.texels[y * self.raw.width + x]
    }

    /// Multiply every texel by `factor` (a UsdLux dome's intensity × colour).
    pub fn scale(&mut self, factor: Vec3) {
        let factor = factor.max(Vec3::ZERO);
        self.texels.iter_mut().for_each(|t| *t *= factor);
        self.raw.texels.iter_mut().for_each(|t| *t *= factor);
        self.hot.iter_mut().for_each(|h| h.1 *= factor);
        self.power *= factor;
    }

    /// The map's total power `∫ L dω` over the sphere.
    pub fn power(&self) -> Vec3 {
        self.power
    }

    /// How many hot texel groups were split off as directional deltas.
    pub fn hot_count(&self) -> usize {
        self.hot.len()
    }
}

/// Rec. 709 luminance.
pub fn luminance(c: Vec3) -> f32 {
    c.dot(Vec3::new(0.2126, 0.7152, 0.0722))
}

/// Map-space direction to lat-long `(u, v)` in `[0, 1]²` (OpenEXR's convention).
pub fn lat_long_uv(d: Vec3) -> (f32, f32) {
    let d = d.normalize_or(Vec3::Y);
    let longitude = d.x.atan2(d.z);
    let latitude = d.y.clamp(-1.0, 1.0).asin();
    ((PI - longitude) / TAU, (0.5 * PI - latitude) / PI)
}

/// Lat-long `(u, v)` to a map-space unit direction (OpenEXR's convention).
pub fn lat_long_direction(u: f32, v: f32) -> Vec3 {
    let longitude = PI - TAU * u;
    let latitude = 0.5 * PI - PI * v;
    let (sl, cl) = latitude.sin_cos();
    let (sp, cp) = longitude.sin_cos();
    Vec3::new(cl * sp, sl, cl * cp)
}

#[derive(Clone, Debug)]
struct LatLong {
    width: usize,
    height: usize,
    texels: Vec<Vec3>,
}

impl LatLong {
    fn direction(&self, x: usize, y: usize) -> Vec3 {
        lat_long_direction(
            (x as f32 + 0.5) / self.width as f32,
            (y as f32 + 0.5) / self.height as f32,
        )
    }

    /// Solid angle of one texel of row `y`.
    fn row_solid_angle(&self, y: usize) -> f32 {
        let lat = |y: f32| 0.5 * PI - PI * y / self.height as f32;
        (lat(y as f32).sin() - lat(y as f32 + 1.0).sin()) * TAU / self.width as f32
    }

    fn power(&self) -> Vec3 {
        (0..self.height)
            .map(|y| {
                self.texels[y * self.width..(y + 1) * self.width]
                    .iter()
                    .sum::<Vec3>()
                    * self.row_solid_angle(y)
            })
            .sum()
    }

    /// A coarser map of `width x height`: each texel the solid-angle-weighted mean of the
    /// texels whose centres fall in it (any sizes; a box filter).
    fn resampled(&self, width: usize, height: usize) -> LatLong {
        let mut sum = vec![Vec3::ZERO; width * height];
        let mut weight = vec![0f32; width * height];
        for y in 0..self.height {
            let omega = self.row_solid_angle(y);
            let ty = y * height / self.height;
            for x in 0..self.width {
                let i = ty * width + x * width / self.width;
                sum[i] += self.texels[y * self.width + x] * omega;
                weight[i] += omega;
            }
        }
        LatLong {
            width,
            height,
            texels: sum
                .iter()
                .zip(&weight)
                .map(|(&s, &w)| if w > 0.0 { s / w } else { Vec3::ZERO })
                .collect(),
        }
    }

    /// The mean over a cone of `cos α` around each texel centre, by solid angle, at this
    /// resolution.
    fn cone_filtered(&self, cos_alpha: f32) -> LatLong {
        let alpha = cos_alpha.acos();
        let dirs: Vec<Vec3> = (0..self.height)
            .flat_map(|y| (0..self.width).map(move |x| (x, y)))
            .map(|(x, y)| self.direction(x, y))
            .collect();
        let omegas: Vec<f32> = (0..self.height).map(|y| self.row_solid_angle(y)).collect();
        let row_lat = |y: usize| 0.5 * PI - PI * (y as f32 + 0.5) / self.height as f32;
        let texel_lat = PI / self.height as f32;
        let mut out = Vec::with_capacity(self.texels.len());
        for yc in 0..self.height {
            let lat_c = row_lat(yc);
            for xc in 0..self.width {
                let c = dirs[yc * self.width + xc];
                let (mut sum, mut weight) = (Vec3::ZERO, 0.0f32);
                let reach = (alpha / texel_lat) as usize + 2;
                for y in yc.saturating_sub(reach)..(yc + reach + 1).min(self.height) {
                    let lat = row_lat(y);
                    // Longitude window of the cone at this latitude (the whole row near a pole).
                    let denom = lat.cos() * lat_c.cos();
                    let cos_dphi = if denom > 1e-6 {
                        (cos_alpha - lat.sin() * lat_c.sin()) / denom
                    } else {
                        -1.0
                    };
                    let half = if cos_dphi <= -1.0 {
                        self.width
                    } else if cos_dphi >= 1.0 {
                        1
                    } else {
                        ((cos_dphi.acos() / TAU) * self.width as f32) as usize + 2
                    };
                    let row = &self.texels[y * self.width..(y + 1) * self.width];
                    let drow = &dirs[y * self.width..(y + 1) * self.width];
                    let mut visit = |x: usize| {
                        if drow[x].dot(c) >= cos_alpha {
                            sum += row[x] * omegas[y];
                            weight += omegas[y];
                        }
                    };
                    if 2 * half + 1 >= self.width {
                        (0..self.width).for_each(&mut visit);
                    } else {
                        let w = self.width as i64;
                        for k in -(half as i64)..=half as i64 {
                            visit((xc as i64 + k).rem_euclid(w) as usize);
                        }
                    }
                }
                out.push(if weight > 0.0 {
                    sum / weight
                } else {
                    self.texels[yc * self.width + xc]
                });
            }
        }
        LatLong {
            width: self.width,
            height: self.height,
            texels: out,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::igloo::LayoutParams;

    fn total_power(layout: &Layout, point: ShadingPoint, lighting: &Lighting) -> Vec3 {
        let f = layout.face_count();
        let mut out = vec![Vec3::ZERO; f * point.hemispheres()];
        lighting
            .incident(layout, point, &Options::default(), &mut out)
            .unwrap();
        out.iter()
            .enumerate()
            .map(|(i, l)| *l * layout.faces()[i % f].solid_angle)
            .sum()
    }

    #[test]
    fn lat_long_convention_follows_openexr() {
        // Longitude 0 (+Z) at the centre column, +π/2 (+X) at u = 0.25, top row +Y.
        let close = |a: Vec3, b: Vec3| (a - b).length() < 1e-5;
        assert!(close(lat_long_direction(0.5, 0.5), Vec3::Z));
        assert!(close(lat_long_direction(0.25, 0.5), Vec3::X));
        assert!(close(lat_long_direction(0.75, 0.5), Vec3::NEG_X));
        assert!(close(lat_long_direction(0.3, 0.0), Vec3::Y));
        for &(u, v) in &[(0.1f32, 0.3f32), (0.7, 0.8), (0.45, 0.55)] {
            let (u2, v2) = lat_long_uv(lat_long_direction(u, v));
            assert!((u - u2).abs() < 1e-5 && (v - v2).abs() < 1e-5);
        }
    }

    #[test]
    fn rect_light_covers_its_solid_angle() {
        // A unit square at distance 1 above a surface point, facing it: solid angle
        // 4 asin(1/ (sqrt(1+1/4)^2 ... )) = 4 atan(0.25 / sqrt(1.5)) for a 1x1 square at h=1.
        let layout = Layout::new(LayoutParams::new(256)).unwrap();
        let light = Lighting {
            area: vec![AreaLight {
                emitter: Emitter::Rect {
                    center: Vec3::new(0.0, 1.0, 0.0),
                    half_u: Vec3::new(0.5, 0.0, 0.0),
                    half_v: Vec3::new(0.0, 0.0, 0.5),
                    normal: Vec3::NEG_Y,
                },
                radiance: Vec3::splat(2.0),
            }],
            ..Default::default()
        };
        let p = ShadingPoint::surface(Vec3::ZERO, Vec3::Y);
        let expect = 4.0 * (0.25f32 / 1.5f32.sqrt()).atan();
        let got = total_power(&layout, p, &light);
        assert!(
            (got.x - 2.0 * expect).abs() < 1e-4 * expect,
            "{got} vs {}",
            2.0 * expect
        );
        // Behind the light: nothing.
        let behind = ShadingPoint::surface(Vec3::new(0.0, 2.0, 0.0), Vec3::Y);
        assert_eq!(total_power(&layout, behind, &light), Vec3::ZERO);
        // A strand point sees it through the other hemisphere too.
        let s = ShadingPoint::strand(Vec3::ZERO, Vec3::NEG_Y, None);
        let got = total_power(&layout, s, &light);
        assert!((got.x - 2.0 * expect).abs() < 1e-4 * expect);
    }

    #[test]
    fn sphere_and_disk_lights_subtend_their_caps() {
        let layout = Layout::new(LayoutParams::new(1024)).unwrap();
        let p = ShadingPoint::strand(Vec3::ZERO, Vec3::X, None);
        let (d, r) = (3.0f32, 1.0f32);
        let cap = TAU * (1.0 - (1.0 - (r / d).powi(2)).sqrt());
        let sphere = Lighting {
            area: vec![AreaLight {
                emitter: Emitter::Sphere {
                    center: Vec3::new(0.3, d, 0.2).normalize() * d,
                    radius: r,
                },
                radiance: Vec3::ONE,
            }],
            ..Default::default()
        };
        let got = total_power(&layout, p, &sphere).x;
        assert!((got - cap).abs() < 1e-4, "{got} vs {cap}");
        // A disk facing the point: the same cap as a sphere of the same silhouette radius.
        let h = 2.0f32;
        let disk = Lighting {
            area: vec![AreaLight {
                emitter: Emitter::Disk {
                    center: Vec3::new(0.0, 0.0, h),
                    normal: Vec3::NEG_Z,
                    radius: 1.0,
                },
                radiance: Vec3::ONE,
            }],
            ..Default::default()
        };
        let cap = TAU * (1.0 - h / (h * h + 1.0).sqrt());
        let got = total_power(&layout, p, &disk).x;
        // The 12-gon of equal area subtends slightly less than the disk: within 0.5%.
        assert!((got - cap).abs() < 5e-3 * cap, "{got} vs {cap}");
    }

    #[test]
    fn constant_and_sky_environments_integrate_exactly() {
        let layout = Layout::new(LayoutParams::new(256)).unwrap();
        let s = ShadingPoint::strand(Vec3::ZERO, Vec3::new(0.3, 0.8, 0.1).normalize(), None);
        let got = total_power(&layout, s, &Lighting::ambient());
        assert!((got.x - 4.0 * PI).abs() < 1e-3);
        // Sky: top 3, bottom 1 -> ∫ = 4π · 2 over the sphere; 2π (2 + 1/2) over the upper half.
        let sky = Lighting {
            environment: Environment::Sky {
                top: Vec3::splat(3.0),
                bottom: Vec3::ONE,
                up: Vec3::Y,
            },
            ..Default::default()
        };
        let got = total_power(&layout, s, &sky);
        assert!((got.x - 8.0 * PI).abs() < 2e-3, "{got}");
        let up = ShadingPoint::surface(Vec3::ZERO, Vec3::Y);
        let got = total_power(&layout, up, &sky);
        assert!((got.x - 5.0 * PI).abs() < 2e-3, "{got}");
    }

    #[test]
    fn distant_light_lands_in_its_face() {
        let layout = Layout::new(LayoutParams::new(64)).unwrap();
        let dir = Vec3::new(0.2, 1.0, 0.1).normalize();
        let sun = Lighting {
            distant: vec![DistantLight {
                direction: dir,
                irradiance: Vec3::splat(5.0),
            }],
            ..Default::default()
        };
        let p = ShadingPoint::surface(Vec3::ZERO, Vec3::Y);
        assert!((total_power(&layout, p, &sun).x - 5.0).abs() < 1e-4);
        let below = ShadingPoint::surface(Vec3::ZERO, Vec3::NEG_Y);
        assert_eq!(total_power(&layout, below, &sun), Vec3::ZERO);
    }

    /// A map with a smooth gradient and a tiny very bright spot: the power per hemisphere is
    /// kept, the spot becomes a delta, and the smooth part is close to the gradient.
    #[test]
    fn environment_map_keeps_power_and_splits_hot_texels() {
        let (w, h) = (256usize, 128usize);
        let sun = Vec3::new(0.5, 0.6, -0.3).normalize();
        let mut texels = Vec::with_capacity(w * h);
        for y in 0..h {
            for x in 0..w {
                let d =
                    lat_long_direction((x as f32 + 0.5) / w as f32, (y as f32 + 0.5) / h as f32);
                let mut c = Vec3::splat(1.0 + d.y);
                if d.dot(sun) > 0.9995 {
                    c += Vec3::new(5000.0, 4000.0, 3000.0);
                }
                texels.push(c);
            }
        }
        let map = EnvironmentMap::new(w, h, &texels, Mat3::IDENTITY, 256).unwrap();
        assert!(
            map.hot_count() >= 1 && map.hot_count() <= 8,
            "{}",
            map.hot_count()
        );
        let lighting = Lighting {
            environment: Environment::Map(Box::new(map.clone())),
            ..Default::default()
        };
        let layout = Layout::new(LayoutParams::new(256)).unwrap();
        let s = ShadingPoint::strand(Vec3::ZERO, Vec3::new(0.1, 0.2, 0.9).normalize(), None);
        let got = total_power(&layout, s, &lighting);
        let want = map.power();
        assert!(
            ((got - want) / want).abs().max_element() < 0.01,
            "{got} vs {want}"
        );
        // The smooth part alone (away from the sun) follows the gradient.
        for d in [
            Vec3::Y,
            Vec3::NEG_Y,
            Vec3::X,
            Vec3::new(0.0, 0.5, -0.8).normalize(),
        ] {
            let l = map.smooth(d).x;
            assert!((l - (1.0 + d.y)).abs() < 0.02, "{d}: {l}");
        }
        // The sun's face holds its power.
        let up = ShadingPoint::surface(Vec3::ZERO, sun);
        let mut out = vec![Vec3::ZERO; 256];
        lighting
            .incident(&layout, up, &Options::default(), &mut out)
            .unwrap();
        let brightest = out.iter().map(|c| c.x).fold(0.0, f32::max);
        assert!(brightest > 20.0, "{brightest}");
    }

    /// Integrating `radiance` over the sphere by brute force gives each light's power as
    /// `incident` does (area lights and the environment).
    #[test]
    fn ray_radiance_agrees_with_face_integrals() {
        let layout = Layout::new(LayoutParams::new(256)).unwrap();
        let lighting = Lighting {
            area: vec![
                AreaLight {
                    emitter: Emitter::Rect {
                        center: Vec3::new(0.3, 1.5, 0.2),
                        half_u: Vec3::new(0.4, 0.0, 0.1),
                        half_v: Vec3::new(0.0, 0.2, 0.5),
                        normal: Vec3::new(0.4, 0.0, 0.1)
                            .cross(Vec3::new(0.0, 0.2, 0.5))
                            .normalize(),
                    },
                    radiance: Vec3::new(3.0, 2.0, 1.0),
                },
                AreaLight {
                    emitter: Emitter::Sphere {
                        center: Vec3::new(-2.0, 0.5, 0.0),
                        radius: 0.5,
                    },
                    radiance: Vec3::new(1.0, 4.0, 1.0),
                },
            ],
            environment: Environment::Sky {
                top: Vec3::ONE,
                bottom: Vec3::splat(0.2),
                up: Vec3::Y,
            },
            ..Default::default()
        };
        let p = ShadingPoint::strand(Vec3::ZERO, Vec3::Z, None);
        let by_faces = total_power(&layout, p, &lighting);
        let (nu, nv) = (1000, 500);
        let mut mc = Vec3::ZERO;
        for j in 0..nv {
            for i in 0..nu {
                let (u, v) = ((i as f32 + 0.5) / nu as f32, (j as f32 + 0.5) / nv as f32);
                let d = lat_long_direction(u, v);
                let omega = (TAU / nu as f32) * (PI / nv as f32) * (0.5 * PI - PI * v).cos();
                mc += lighting.radiance(Vec3::ZERO, d) * omega;
            }
        }
        assert!(
            ((by_faces - mc) / mc).abs().max_element() < 0.01,
            "{by_faces} vs {mc}"
        );
    }

    /// A 4 x 4 rectangle light of `radiance` half a unit above the origin, facing down: from a
    /// surface point at the origin (normal +Y) it covers the faces up to 76° from the normal
    /// whole.
    fn light_above(radiance: Vec3) -> AreaLight {
        AreaLight {
            emitter: Emitter::Rect {
                center: Vec3::new(0.0, 0.5, 0.0),
                half_u: Vec3::new(2.0, 0.0, 0.0),
                half_v: Vec3::new(0.0, 0.0, 2.0),
                normal: Vec3::NEG_Y,
            },
            radiance,
        }
    }

    /// Lights in front of each other: the environment behind them is hidden once, never
    /// driven negative.
    #[test]
    fn overlapping_lights_hide_the_environment_once() {
        let layout = Layout::new(LayoutParams::new(256)).unwrap();
        let black = light_above(Vec3::ZERO);
        let p = ShadingPoint::surface(Vec3::ZERO, Vec3::Y);
        let mut out = vec![Vec3::ZERO; 256];
        let one = Lighting {
            area: vec![black],
            environment: Environment::Constant(Vec3::ONE),
            ..Default::default()
        };
        one.incident(&layout, p, &Options::default(), &mut out)
            .unwrap();
        let single = out.clone();
        let three = Lighting {
            area: vec![black; 3],
            ..one
        };
        three
            .incident(&layout, p, &Options::default(), &mut out)
            .unwrap();
        // Which parts of a face overlapping lights share is not known, so partly covered
        // faces may lose more; but no face goes negative, and faces the lights cover
        // entirely or not at all agree.
        assert!(out.iter().all(|c| c.min_element() >= 0.0));
        for (a, b) in out.iter().zip(&single) {
            if b.x < 1e-6 || b.x == 1.0 {
                assert!((a.x - b.x).abs() < 1e-6, "{a} vs {b}");
            } else {
                assert!(a.x <= b.x);
            }
        }
    }

    /// Dim lights in front of a very bright environment: no face goes negative (taking the
    /// hidden environment off as each light came left rounding errors of the environment's
    /// size, below zero where a light covers a face), and a face they cover entirely shows
    /// their radiance up to the rounding of its coverage.
    #[test]
    fn dim_lights_before_a_bright_environment_stay_non_negative() {
        let layout = Layout::new(LayoutParams::new(256)).unwrap();
        let dim = light_above(Vec3::splat(0.25));
        let p = ShadingPoint::surface(Vec3::ZERO, Vec3::Y);
        let mut out = vec![Vec3::ZERO; 256];
        let bright = 3e11;
        for lights in [1, 3] {
            let lighting = Lighting {
                area: vec![dim; lights],
                environment: Environment::Constant(Vec3::splat(bright)),
                ..Default::default()
            };
            lighting
                .incident(&layout, p, &Options::default(), &mut out)
                .unwrap();
            let low = out
                .iter()
                .map(|c| c.min_element())
                .fold(f32::INFINITY, f32::min);
            assert!(low >= 0.0, "{lights} lights: {low}");
            // The rectangle covers the faces up to 76° from the normal whole: they get the
            // lights alone, with no sliver of the bright environment through the rounding of
            // their coverage (the top face showed 8,941 instead of 0.25).
            let covered = (0..256).filter(|&i| layout.faces()[i].theta[1] < 1.2);
            let mut n = 0;
            for i in covered {
                let want = 0.25 * lights as f32;
                let err = (out[i].x - want).abs();
                assert!(err < 1e-5, "face {i}: {} vs {want}", out[i]);
                n += 1;
            }
            assert!(n > 100, "{n} faces covered");
        }
    }

    /// Odd-sized maps are resampled, not filtered at full size (which took seconds).
    #[test]
    fn odd_sized_maps_prepare_quickly() {
        let (w, h) = (1001usize, 500usize);
        let texels: Vec<Vec3> = (0..w * h)
            .map(|i| Vec3::splat(1.0 + (i % 7) as f32 * 0.01))
            .collect();
        let t = std::time::Instant::now();
        let map = EnvironmentMap::new(w, h, &texels, Mat3::IDENTITY, 16).unwrap();
        assert!(t.elapsed().as_secs_f32() < 5.0, "{:?}", t.elapsed());
        let mean = map.power().x / (4.0 * PI);
        assert!((mean - 1.03).abs() < 0.01, "{mean}");
        // A shear is not a rotation.
        let shear = Mat3::from_cols(Vec3::X, Vec3::new(0.5, 1.0, 0.0), Vec3::Z);
        assert!(EnvironmentMap::new(4, 2, &[Vec3::ONE; 8], shear, 16).is_err());
    }

    #[test]
    fn bad_lights_are_errors() {
        let bad = Lighting {
            area: vec![AreaLight {
                emitter: Emitter::Disk {
                    center: Vec3::ZERO,
                    normal: Vec3::new(0.0, 2.0, 0.0),
                    radius: 1.0,
                },
                radiance: Vec3::ONE,
            }],
            ..Default::default()
        };
        assert!(bad.validate().is_err());
        let nan = Lighting {
            environment: Environment::Constant(Vec3::new(f32::NAN, 0.0, 0.0)),
            ..Default::default()
        };
        assert!(nan.validate().is_err());
        assert!(EnvironmentMap::new(4, 2, &[Vec3::ONE; 7], Mat3::IDENTITY, 64).is_err());
        assert!(Lighting::ambient().validate().is_ok());
    }
}
