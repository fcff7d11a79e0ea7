//! Area lights and distant lights: the lights a scene places, by shape.
//!
//! Area lights (rectangles, disks, spheres) are polygons: their triangles are projected and
//! clipped like occluding triangles and cover each face by an exact solid angle
//! ([`crate::coverage::polygon_coverage`]). A disk is a 12-gon of the disk's area; a sphere is
//! the disk of its silhouette, which subtends the same cap. Distant lights (a sun of small
//! angular size) put their irradiance in the face that contains their direction. Rays meet the
//! true shapes (a disk is round for them).

use glam::Vec3;
use std::f32::consts::TAU;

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

/// Sides of the polygon that stands in for a disk.
const DISK_SIDES: usize = 12;

/// Call `visit` with world-space triangles that together cover what `point` sees of the
/// emitter, nothing when `point` is behind it (or inside a sphere light).
pub(super) fn emitter_triangles(e: &Emitter, point: Vec3, visit: &mut impl FnMut([Vec3; 3])) {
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
pub(super) fn hit_emitter(e: &Emitter, o: Vec3, d: Vec3) -> Option<f32> {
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
            // The squared half-chord from the ray's nearest approach, `r² - |oc - b d|²`, not
            // `b² - c`: for a sphere far away that difference of two huge squares lost the
            // radius (a unit sphere a million units off was hit by rays passing hundreds of
            // units beside it).
            let disc = radius * radius - (oc - d * b).length_squared();
            if c <= 0.0 || disc < 0.0 {
                return None;
            }
            let t = -b - disc.sqrt();
            (t > 0.0).then_some(t)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::{total_power, Environment, Lighting};
    use super::*;
    use crate::igloo::{Layout, LayoutParams};
    use crate::visibility::{Options, ShadingPoint};
    use std::f32::consts::TAU;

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
        // Along a strand the faces hold its solid angle (a surface's faces hold its cosine's
        // integral: `lighting::tests::area_light_lights_a_surface_by_its_own_cosine`).
        let p = ShadingPoint::strand(Vec3::ZERO, Vec3::Y, None);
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

    /// Rays meet a small sphere far away where it is, and miss it beside it.
    #[test]
    fn far_sphere_is_hit_where_it_is() {
        let sphere = Emitter::Sphere {
            center: Vec3::new(0.0, 0.0, -1e6),
            radius: 1.0,
        };
        let toward = |lateral: f32| Vec3::new(lateral, 0.0, -1e6).normalize();
        let origin = Vec3::new(0.3, 1.2, 2.5);
        for (lateral, hit) in [
            (0.0, true),
            (-0.5, true),
            (1.5, false),
            (3.0, false),
            (200.0, false),
        ] {
            let d = toward(lateral) - origin / 1e6;
            let got = hit_emitter(&sphere, origin, d.normalize());
            assert_eq!(got.is_some(), hit, "{lateral}: {got:?}");
        }
        assert_eq!(hit_emitter(&sphere, origin, Vec3::NEG_Z), None);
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
        // Along a strand the face holds its power (at a surface, the power its cosine weighs:
        // `lighting::tests::distant_light_lights_a_surface_by_its_own_cosine`).
        let p = ShadingPoint::strand(Vec3::ZERO, Vec3::Y, None);
        assert!((total_power(&layout, p, &sun).x - 5.0).abs() < 1e-4);
        let below = ShadingPoint::surface(Vec3::ZERO, Vec3::NEG_Y);
        assert_eq!(total_power(&layout, below, &sun), Vec3::ZERO);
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
}
