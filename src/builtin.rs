//! The built-in scene: the paper's random hair on a sphere (10,000 strands of 32 segments),
//! the sphere itself as an opaque mesh, and a ground plane.

use crate::io::{Camera, Mesh, SceneDescription};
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

impl BuiltinParams {
    /// [`HairBallParams::fur`] on the sphere, over the default ground.
    pub fn fur() -> Self {
        BuiltinParams {
            hair: HairBallParams::fur(),
            ..Default::default()
        }
    }

    /// [`HairBallParams::curly`]'s hair on the sphere, over a ground below its lowest tips.
    pub fn curly() -> Self {
        BuiltinParams {
            hair: HairBallParams::curly(),
            ground: Some(-2.3),
            ..Default::default()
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

impl BuiltinParams {
    /// The built-in scene as a loader would describe it: the hair (no colour or opacity
    /// authored beyond the defaults), the sphere with smooth normals (its own radial
    /// directions), the ground facing up, and the camera that frames them (40° vertical field
    /// of view, looking slightly down at the ball).
    pub fn description(&self) -> SceneDescription {
        let scene = BuiltinScene::new(self);
        let h = &self.hair;
        let sphere_count = scene.triangles.len() - if self.ground.is_some() { 2 } else { 0 };
        let mesh = |name: &str, tris: &[Triangle], normal: &dyn Fn(Vec3) -> Vec3| {
            let positions: Vec<Vec3> = tris.iter().flat_map(|t| t.v).collect();
            Mesh {
                name: name.to_string(),
                triangles: (0..tris.len() as u32)
                    .map(|i| [3 * i, 3 * i + 1, 3 * i + 2])
                    .collect(),
                normals: positions.iter().map(|&p| normal(p)).collect(),
                positions,
                normals_authored: true,
                color: Vec3::splat(0.8),
                double_sided: false,
            }
        };
        let mut meshes = vec![mesh("sphere", &scene.triangles[..sphere_count], &|p| {
            (p - h.center).normalize_or(Vec3::Y)
        })];
        if self.ground.is_some() {
            meshes.push(mesh("ground", &scene.triangles[sphere_count..], &|_| {
                Vec3::Y
            }));
        }
        let eye = h.center + h.radius * Vec3::new(0.0, 0.8, 6.0);
        let target = h.center + h.radius * Vec3::new(0.0, -0.1, 0.0);
        SceneDescription {
            strands: scene.strands,
            meshes,
            cameras: vec![Camera {
                name: "builtin".to_string(),
                to_world: look_at(eye, target, Vec3::Y),
                horizontal_fov: None,
                vertical_fov: Some(40f32.to_radians()),
            }],
            ..Default::default()
        }
    }
}

/// Camera to world for a camera at `eye` looking at `target` (camera space looks down -Z with
/// +Y up).
pub fn look_at(eye: Vec3, target: Vec3, up: Vec3) -> glam::Mat4 {
    let back = (eye - target).normalize();
    let right = up.cross(back).normalize();
    let up = back.cross(right);
    glam::Mat4::from_cols(
        right.extend(0.0),
        up.extend(0.0),
        back.extend(0.0),
        eye.extend(1.0),
    )
}

/// A closed latitude-longitude sphere, counter-clockwise seen from outside.
pub fn uv_sphere(center: Vec3, radius: f32, rings: u32) -> Vec<Triangle> {
    let rings = rings.max(2);
    let sectors = 2 * rings;
    // Exactly shared corners (the seam's last column is its first, each pole one point), so
    // that the sphere is closed edge for edge.
    let vertex = |i: u32, j: u32| {
        if i == 0 || i == rings {
            return center + Vec3::new(0.0, if i == 0 { radius } else { -radius }, 0.0);
        }
        let theta = std::f32::consts::PI * i as f32 / rings as f32;
        let phi = std::f32::consts::TAU * (j % sectors) as f32 / sectors as f32;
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
