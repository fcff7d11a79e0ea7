//! The built-in scene: the paper's random hair on a sphere (10,000 strands of 32 segments),
//! the sphere itself as an opaque mesh, and a ground plane.

use crate::strands::{HairBallParams, Strands};
use crate::visibility::Triangle;
use glam::Vec3;

/// A scene to render or benchmark without any file.
#[derive(Clone, Debug)]
pub struct BuiltinScene {
    /// The hair.
    pub strands: Strands,
    /// Opaque triangles: the sphere the hair grows from, and the ground.
    pub triangles: Vec<Triangle>,
}

/// Parameters of the built-in scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BuiltinParams {
    /// The hair.
    pub hair: HairBallParams,
    /// Sphere tessellation: rings of latitude (longitude uses twice as many).
    pub sphere_rings: u32,
    /// Height of the ground plane (`y`), or `None` for no ground.
    pub ground: Option<f32>,
}

impl Default for BuiltinParams {
    fn default() -> Self {
        BuiltinParams {
            hair: HairBallParams::default(),
            sphere_rings: 16,
            ground: Some(-1.9),
        }
    }
}

impl BuiltinScene {
    /// Build the scene.
    pub fn new(params: &BuiltinParams) -> BuiltinScene {
        let h = &params.hair;
        // The sphere sits just inside the roots so that roots do not start inside it.
        let mut triangles = uv_sphere(h.center, h.radius * 0.98, params.sphere_rings);
        if let Some(y) = params.ground {
            let s = 20.0 * h.radius;
            let c = [
                Vec3::new(-s, y, -s),
                Vec3::new(s, y, -s),
                Vec3::new(s, y, s),
                Vec3::new(-s, y, s),
            ];
            triangles.push(Triangle {
                v: [c[0], c[2], c[1]],
                two_sided: false,
            });
            triangles.push(Triangle {
                v: [c[0], c[3], c[2]],
                two_sided: false,
            });
        }
        BuiltinScene {
            strands: Strands::random_hair_ball(h),
            triangles,
        }
    }
}

/// A closed latitude-longitude sphere, counter-clockwise seen from outside.
pub fn uv_sphere(center: Vec3, radius: f32, rings: u32) -> Vec<Triangle> {
    let rings = rings.max(2);
    let sectors = 2 * rings;
    let vertex = |i: u32, j: u32| {
        let theta = std::f32::consts::PI * i as f32 / rings as f32;
        let phi = std::f32::consts::TAU * j as f32 / sectors as f32;
        center
            + radius
                * Vec3::new(
                    theta.sin() * phi.cos(),
                    theta.cos(),
                    -theta.sin() * phi.sin(),
                )
    };
    let mut tris = Vec::new();
    for i in 0..rings {
        for j in 0..sectors {
            let (a, b, c, d) = (
                vertex(i, j),
                vertex(i + 1, j),
                vertex(i + 1, j + 1),
                vertex(i, j + 1),
            );
            if i != 0 {
                tris.push(Triangle {
                    v: [a, b, d],
                    two_sided: false,
                });
            }
            if i != rings - 1 {
                tris.push(Triangle {
                    v: [b, c, d],
                    two_sided: false,
                });
            }
        }
    }
    tris
}
