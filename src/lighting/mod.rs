//! Lighting: the radiance arriving in each igloo face.
//!
//! The igloo turns a shading point's incoming light into one number per face: the mean radiance
//! over the face's solid angle, `L_f = (1/Ω_f) ∫_f L(ω) dω`. A shader then weights it by the
//! face's visibility and its BSDF integral; lighting itself knows nothing of materials. Each
//! source is integrated over the faces as exactly as is cheap:
//!
//! - **Area lights** (rectangles, disks, spheres; [`Emitter`]) cover each face by an exact solid
//!   angle, and **distant lights** (a sun of small angular size) put their irradiance in the
//!   face that contains their direction.
//! - **A constant environment** is exact; **a sky gradient** linear in `ω · up` is exact too,
//!   through each face's `∫ ω dω`.
//! - **An environment map** ([`EnvironmentMap`], lat-long) is split once into directional
//!   deltas for its hottest texels and a smooth part prefiltered to a face's size, so that one
//!   lookup per face gives its mean.
//!
//! Rays see the same light through [`Lighting::radiance`]: the area lights' radiance, and the
//! environment as it is, a map at its full resolution, filtered bilinearly (the background
//! behind a render).
//!
//! Radiance units are the caller's; for a UsdLux scene they are the lights' `intensity ×
//! 2^exposure × color` (see `io::Light`).

mod area;
mod environment;

pub use area::{AreaLight, DistantLight, Emitter};
pub use environment::{lat_long_direction, lat_long_uv, luminance, EnvironmentMap};

use crate::coverage::{polygon_coverage, projected_solid_angle};
use crate::igloo::{FaceGeometry, Layout};
use crate::projection::{flip, Frame};
use crate::visibility::{clip_polygon_above, Options, PointKind, ShadingPoint};
use crate::Error;
use area::{emitter_triangles, hit_emitter};
use glam::Vec3;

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

/// A face whose open fraction (the part no area light covers) is below this is taken as
/// covered whole, as the triangle pass snaps its coverage: summed in single precision, a
/// light's coverage of a face it covers whole falls short of 1 by a few ulps.
const OPEN_SNAP: f32 = 1e-6;

/// Whether a light's coverage `c` of a face is the whole face (up to [`OPEN_SNAP`]): the
/// faces Lambert's correction leaves as they are.
fn covered_whole(c: f32) -> bool {
    c >= 1.0 - OPEN_SNAP
}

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
        // Per face, the fraction the light at hand covers (see below).
        let (environment, mut open, mut covered): (Vec<Vec3>, Vec<f32>, Vec<f32>) =
            if self.area.is_empty() {
                (Vec::new(), Vec::new(), Vec::new())
            } else {
                let environment = out.to_vec();
                out.fill(Vec3::ZERO);
                (environment, vec![1.0; n], vec![0.0; n])
            };
        // At a surface point a light's part of a face enters its radiance in proportion to its
        // solid angle, which gives a Lambertian surface the face's mean cosine over that part
        // instead of the part's own: far off for a small light low over the surface (a light
        // of 1.4 degrees at 10 degrees up, inside one face of 256, lit it by a third too
        // much). So the faces a light covers in part are scaled together until the light
        // gives exactly its `∫ cos θ dω` (Lambert's formula, over its triangles); the faces it
        // covers whole are exact as they are.
        let mut touched = Vec::new();
        let surface = matches!(point.kind, PointKind::Surface);
        for light in &self.area {
            let mut lambert = 0.0f64;
            emitter_triangles(&light.emitter, point.position, &mut |tri| {
                let local = tri.map(|v| frame.to_local(v - point.position));
                for h in 0..hemispheres {
                    let t = if h == 0 { local } else { local.map(flip) };
                    let Some(poly) = clip_polygon_above(t) else {
                        continue;
                    };
                    if surface {
                        lambert += projected_solid_angle(&poly);
                    }
                    polygon_coverage(layout, &poly, &mut |face, omega| {
                        let i = h * f + face;
                        if covered[i] == 0.0 {
                            touched.push(i);
                        }
                        covered[i] += omega / faces[face].solid_angle;
                    });
                }
            });
            let partial = match surface {
                true => partial_scale(&touched, &covered, faces, lambert),
                false => 1.0,
            };
            for &i in &touched {
                let c = std::mem::take(&mut covered[i]);
                open[i] -= c.min(open[i]);
                let c = if covered_whole(c) { c } else { c * partial };
                out[i] += light.radiance * c;
            }
            touched.clear();
        }
        for ((o, e), &open) in out.iter_mut().zip(&environment).zip(&open) {
            // A face the lights cover whole keeps a few ulps of open fraction from the rounding
            // of its coverage, which would show a sliver of a bright environment through them.
            if open > OPEN_SNAP {
                *o += *e * open;
            }
        }
        for light in &self.distant {
            add_delta(
                layout,
                &frame,
                point.kind,
                light.direction,
                light.irradiance,
                out,
            );
        }
        Ok(())
    }

    /// The radiance a ray from `origin` toward unit `dir` meets first among the area lights
    /// (from their emitting side), else the environment's as it is (a map at its full
    /// resolution, bilinear: [`EnvironmentMap::radiance`]): what a ray tracer sees, the
    /// background behind a render (distant lights, being deltas, are not seen by rays).
    /// Occluders are the caller's.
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
            Environment::Map(map) => map.faces_into(layout, frame, hemispheres, out),
        }
    }
}

/// The factor on the coverage of the faces a light covers in part (`touched`, the faces it
/// meets at a surface point, and `covered`, the fraction of each it covers) that makes them
/// give its own `∫ cos θ dω` (`lambert`): what is left of it past the faces covered whole, over
/// what the partly covered ones give at their mean cosine. 1 where none is covered in part.
fn partial_scale(touched: &[usize], covered: &[f32], faces: &[FaceGeometry], lambert: f64) -> f32 {
    let (mut whole, mut part) = (0.0f64, 0.0f64);
    for &i in touched {
        let c = covered[i];
        let cosine = f64::from(c * faces[i].vector_integral.z);
        if covered_whole(c) {
            whole += cosine;
        } else {
            part += cosine;
        }
    }
    let rest = lambert - whole;
    if part > 0.0 && rest > 0.0 {
        (rest / part) as f32
    } else {
        1.0
    }
}

/// Adds a delta of `power` (`∫ L dω`, a distant light's irradiance or a map's hot texels)
/// arriving from world direction `d` to the face that holds it, as that face's mean radiance;
/// nothing below a surface point's horizon.
///
/// At a surface point the mean is weighted by the cosine to the normal (the frame's axis):
/// `power cos θ_d / ∫ cos θ dω` over the face, so that a Lambertian surface receives the
/// delta's own `power cos θ_d`. The plain mean `power / Ω` (right for light spread evenly over
/// the face) would give it the face's mean cosine instead, wherever in the face the delta lies:
/// for a sun 5° up in a ring from 5° to 10°, half as much again. Along a strand the plain mean
/// is kept: a fiber's response is not a cosine about its axis.
fn add_delta(
    layout: &Layout,
    frame: &Frame,
    kind: PointKind,
    d: Vec3,
    power: Vec3,
    out: &mut [Vec3],
) {
    let local = frame.to_local(d);
    let faces = layout.faces();
    let f = faces.len();
    let i = if local.z >= 0.0 {
        layout.face_of_direction(local)
    } else if matches!(kind, PointKind::Strand { .. }) {
        f + layout.face_of_direction(flip(local))
    } else {
        return;
    };
    let face = &faces[i % f];
    let weight = match kind {
        PointKind::Surface if face.vector_integral.z > 0.0 => {
            local.z / d.length() / face.vector_integral.z
        }
        _ => 1.0 / face.solid_angle,
    };
    out[i] += power * weight;
}

/// The total power `Σ_f L_f Ω_f` that `lighting` puts in the faces at `point`.
#[cfg(test)]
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::igloo::LayoutParams;
    use glam::Mat3;
    use std::f32::consts::{PI, TAU};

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

    /// A distant light lights a surface by its own cosine, wherever it falls in its face and
    /// however low it stands (a face's mean cosine, near the horizon, is not the light's).
    #[test]
    fn distant_light_lights_a_surface_by_its_own_cosine() {
        let layout = Layout::new(LayoutParams::new(256)).unwrap();
        let opts = Options::default();
        let mut out = vec![Vec3::ZERO; 256];
        let mut faces = Vec::new();
        for degrees in [1.0f32, 4.0, 9.0, 30.0, 75.0] {
            let e = degrees.to_radians();
            let light = DistantLight {
                direction: Vec3::new(e.cos() * 0.6, e.sin(), e.cos() * 0.8),
                irradiance: Vec3::new(2.0, 1.0, 0.5),
            };
            let want = light.irradiance * e.sin();
            let lighting = Lighting {
                distant: vec![light],
                ..Default::default()
            };
            for i in 0..50 {
                let point = ShadingPoint::surface(Vec3::new(i as f32 * 0.3, 0.0, 0.0), Vec3::Y);
                lighting.incident(&layout, point, &opts, &mut out).unwrap();
                crate::scene::face_directions_into(&layout, point, &opts, &mut faces);
                let got: Vec3 = (faces.iter().zip(&out))
                    .map(|(f, l)| *l * f.vector_integral.y)
                    .sum();
                let err = ((got - want) / want).abs().max_element();
                assert!(err < 1e-3, "{degrees}° at point {i}: {got} vs {want}");
            }
        }
    }

    /// A small rectangle light low over a surface lights it by its own `∫ cos θ dω`
    /// (Lambert's formula over its corners, in double precision), not by the mean cosine of
    /// the faces it falls in; a larger one too, across many faces.
    #[test]
    fn area_light_lights_a_surface_by_its_own_cosine() {
        let opts = Options::default();
        let mut faces = Vec::new();
        for f in [64, 256] {
            let layout = Layout::new(LayoutParams::new(f)).unwrap();
            let mut out = vec![Vec3::ZERO; f as usize];
            for (degrees, size) in [
                (3.0f32, 0.1f32),
                (10.0, 0.1),
                (20.0, 0.1),
                (45.0, 0.1),
                (10.0, 1.0),
            ] {
                let e = degrees.to_radians();
                let centre = Vec3::new(e.cos() * 0.6, e.sin(), e.cos() * 0.8) * 4.0;
                let normal = -centre.normalize();
                let half_u = normal.cross(Vec3::Y).normalize() * (0.5 * size);
                let half_v = normal.cross(half_u).normalize() * (0.5 * size);
                let lighting = Lighting {
                    area: vec![AreaLight {
                        emitter: Emitter::Rect {
                            center: centre,
                            half_u,
                            half_v,
                            normal,
                        },
                        radiance: Vec3::new(3.0, 2.0, 1.0),
                    }],
                    ..Default::default()
                };
                let corners = [-1.0, 1.0, 1.0, -1.0]
                    .into_iter()
                    .zip([-1.0, -1.0, 1.0, 1.0])
                    .map(|(a, b)| (centre + half_u * a + half_v * b).as_dvec3().normalize())
                    .collect::<Vec<_>>();
                let mut lambert = 0.0;
                for i in 0..4 {
                    let (a, b) = (corners[i], corners[(i + 1) % 4]);
                    lambert += a.dot(b).acos() * a.cross(b).normalize().y;
                }
                let want = 3.0 * (0.5 * lambert).abs();
                for i in 0..20 {
                    let point =
                        ShadingPoint::surface(Vec3::new(i as f32 * 1e-6, 0.0, 0.0), Vec3::Y);
                    lighting.incident(&layout, point, &opts, &mut out).unwrap();
                    crate::scene::face_directions_into(&layout, point, &opts, &mut faces);
                    let got: f32 = (faces.iter().zip(&out))
                        .map(|(g, l)| l.x * g.vector_integral.y)
                        .sum();
                    let err = (f64::from(got) / want - 1.0).abs();
                    assert!(
                        err < 2e-3,
                        "F = {f}, {degrees}°, size {size}: {got} vs {want}"
                    );
                }
            }
        }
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
