//! From the command line to what the renderer reads: the lighting (a preset, a map or the
//! scene's own lights) and the per-primitive shading data in the ray tracer's order. The scene
//! and its camera come from `common::scene` and `common::camera`.

use crate::common::args::{self, Error};
use crate::common::scene::subject_bounds;
use glam::{Mat3, Vec3};
use igloo::io::{LightShape, SceneDescription};
use igloo::lighting::{AreaLight, DistantLight, Emitter, Environment, EnvironmentMap, Lighting};
use std::path::{Path, PathBuf};

/// Which light the image is lit by.
#[derive(Clone, Debug, PartialEq)]
pub enum LightingChoice {
    /// Constant white environment of radiance 1, white surfaces, white diffuse hair.
    Ao,
    /// A sky gradient, brightest straight up (the paper's Fig. 12).
    Sky,
    /// One white rectangular area light (Figs. 8-9).
    Area,
    /// Three coloured area lights, red, green and blue (Figs. 5, 10).
    RgbArea,
    /// A lat-long HDR environment map, `.exr` or `.hdr` (Figs. 6-7, 13-18).
    Env(PathBuf),
    /// The scene file's own lights (UsdLux, glTF punctual).
    Scene,
}

impl LightingChoice {
    /// Parse `ao|sky|area|rgb-area|env=PATH|scene`.
    pub fn parse(flag: &str, value: &str) -> Result<LightingChoice, Error> {
        Ok(match value {
            "ao" => LightingChoice::Ao,
            "sky" => LightingChoice::Sky,
            "area" => LightingChoice::Area,
            "rgb-area" => LightingChoice::RgbArea,
            "scene" => LightingChoice::Scene,
            v if v.starts_with("env=") && v.len() > 4 => {
                LightingChoice::Env(PathBuf::from(&v[4..]))
            }
            _ => {
                return Err(args::bad_value(
                    flag,
                    "ao, sky, area, rgb-area, env=PATH or scene",
                    value,
                ))
            }
        })
    }
}

/// A rectangle light of side `size` at `pos`, facing `target`, giving irradiance `irradiance`
/// (per colour channel) on a surface at `target` facing it.
fn rect_facing(pos: Vec3, target: Vec3, size: f32, irradiance: Vec3) -> AreaLight {
    let normal = (target - pos).normalize();
    let (u, v) = normal.any_orthonormal_pair();
    let d2 = (target - pos).length_squared();
    AreaLight {
        emitter: Emitter::Rect {
            center: pos,
            half_u: u * (0.5 * size),
            half_v: v * (0.5 * size),
            normal,
        },
        // E ≈ L A / d² for a small light facing the point.
        radiance: irradiance * (d2 / (size * size)),
    }
}

/// The lighting for a choice. `faces` is the igloo resolution an environment map is
/// prepared for.
pub fn lighting(
    choice: &LightingChoice,
    desc: &SceneDescription,
    faces: u32,
    warnings: &mut Vec<String>,
) -> Result<Lighting, String> {
    let (c, r) = subject_bounds(desc);
    let pi = std::f32::consts::PI;
    let lighting = match choice {
        LightingChoice::Ao => Lighting::ambient(),
        LightingChoice::Sky => Lighting {
            environment: Environment::Sky {
                top: Vec3::splat(1.0),
                bottom: Vec3::splat(0.05),
                up: Vec3::Y,
            },
            ..Default::default()
        },
        LightingChoice::Area => Lighting {
            area: vec![rect_facing(
                // Above the subject and a little behind it: the fringe is lit from behind,
                // where a fiber passes most of its colour on (its forward lobe), as a key and
                // rim light in one.
                c + r * Vec3::new(1.5, 3.0, -0.5),
                c,
                1.5 * r,
                Vec3::splat(pi),
            )],
            environment: Environment::Constant(Vec3::splat(0.03)),
            ..Default::default()
        },
        LightingChoice::RgbArea => Lighting {
            area: vec![
                rect_facing(
                    c + r * Vec3::new(-2.5, 1.5, 1.0),
                    c,
                    r,
                    Vec3::new(2.0, 0.1, 0.1),
                ),
                rect_facing(
                    c + r * Vec3::new(0.0, 3.0, 0.5),
                    c,
                    r,
                    Vec3::new(0.1, 2.0, 0.1),
                ),
                rect_facing(
                    c + r * Vec3::new(2.5, 1.5, 1.0),
                    c,
                    r,
                    Vec3::new(0.1, 0.1, 2.0),
                ),
            ],
            environment: Environment::Constant(Vec3::splat(0.02)),
            ..Default::default()
        },
        LightingChoice::Env(path) => Lighting {
            environment: Environment::Map(Box::new(environment_map(path, Mat3::IDENTITY, faces)?)),
            ..Default::default()
        },
        LightingChoice::Scene => scene_lights(desc, faces, warnings)?,
    };
    lighting.validate().map_err(|e| format!("lighting: {e}"))?;
    Ok(lighting)
}

/// A lat-long map from an `.exr` or `.hdr` file, prepared for `faces` faces. A format this
/// build lacks is said so, with the feature that adds it.
fn environment_map(path: &Path, to_world: Mat3, faces: u32) -> Result<EnvironmentMap, String> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or_default();
    let ext = ext.to_ascii_lowercase();
    for (e, name, compiled) in [
        ("exr", "OpenEXR", cfg!(feature = "exr")),
        ("hdr", "Radiance HDR", cfg!(feature = "hdr")),
    ] {
        if ext == e && !compiled {
            return Err(format!(
                "{}: {name} support is not compiled in; rebuild with --features {e}",
                path.display()
            ));
        }
    }
    load_environment_map(path, to_world, faces)
}

#[cfg(any(feature = "exr", feature = "hdr"))]
fn load_environment_map(path: &Path, to_world: Mat3, faces: u32) -> Result<EnvironmentMap, String> {
    use igloo::io::{self, LoadLimits};
    let image = io::image::load(path, &LoadLimits::default()).map_err(|e| e.to_string())?;
    let texels: Vec<Vec3> = image.pixels.iter().map(|&p| Vec3::from_array(p)).collect();
    EnvironmentMap::new(
        image.width as usize,
        image.height as usize,
        &texels,
        to_world,
        faces as usize,
    )
    .map_err(|e| format!("{}: {e}", path.display()))
}

#[cfg(not(any(feature = "exr", feature = "hdr")))]
fn load_environment_map(path: &Path, _: Mat3, _: u32) -> Result<EnvironmentMap, String> {
    Err(format!(
        "{}: unknown image format (expected .exr or .hdr)",
        path.display()
    ))
}

/// The file's lights as igloo lights. A dome whose texture is missing or unreadable lights
/// with its colour alone (a warning says so); a file without lights gets the sky.
fn scene_lights(
    desc: &SceneDescription,
    faces: u32,
    warnings: &mut Vec<String>,
) -> Result<Lighting, String> {
    let mut lighting = Lighting::default();
    for light in &desc.lights {
        let m = light.to_world;
        let origin = m.transform_point3(Vec3::ZERO);
        let axis = |v: Vec3| m.transform_vector3(v);
        let scale = (axis(Vec3::X).length() * axis(Vec3::Y).length()).sqrt();
        match &light.shape {
            LightShape::Rect { width, height } => lighting.area.push(AreaLight {
                emitter: Emitter::Rect {
                    center: origin,
                    half_u: axis(Vec3::X) * (0.5 * width),
                    half_v: axis(Vec3::Y) * (0.5 * height),
                    normal: axis(Vec3::NEG_Z).normalize(),
                },
                radiance: light.radiance,
            }),
            LightShape::Disk { radius } => lighting.area.push(AreaLight {
                emitter: Emitter::Disk {
                    center: origin,
                    normal: axis(Vec3::NEG_Z).normalize(),
                    radius: radius * scale,
                },
                radiance: light.radiance,
            }),
            LightShape::Sphere { radius } if *radius > 0.0 => lighting.area.push(AreaLight {
                emitter: Emitter::Sphere {
                    center: origin,
                    radius: radius * scale,
                },
                radiance: light.radiance,
            }),
            LightShape::Sphere { .. } => warnings.push(format!(
                "{}: a point light has no area; skipped",
                light.name
            )),
            LightShape::Distant { angle } => {
                // The cap of the sun's angular diameter times its radiance is its irradiance.
                let half = 0.5 * angle.max(1e-4);
                let cap = std::f32::consts::TAU * (1.0 - half.cos());
                lighting.distant.push(DistantLight {
                    direction: axis(Vec3::Z).normalize(),
                    irradiance: light.radiance * cap,
                });
            }
            LightShape::Dome { texture } => {
                let rotation = Mat3::from_mat4(m).mul_scalar(1.0 / scale.max(1e-12));
                lighting.environment = match texture {
                    Some(path) => match environment_map(path, rotation, faces) {
                        Ok(mut map) => {
                            map.scale(light.radiance);
                            Environment::Map(Box::new(map))
                        }
                        Err(e) => {
                            warnings.push(format!("{}: {e}; lit by its colour alone", light.name));
                            Environment::Constant(light.radiance)
                        }
                    },
                    None => Environment::Constant(light.radiance),
                };
            }
        }
    }
    if desc.lights.is_empty() {
        warnings.push("the scene has no lights; lit by the sky instead".to_string());
        return lighting_sky();
    }
    Ok(lighting)
}

fn lighting_sky() -> Result<Lighting, String> {
    Ok(Lighting {
        environment: Environment::Sky {
            top: Vec3::splat(1.0),
            bottom: Vec3::splat(0.05),
            up: Vec3::Y,
        },
        ..Default::default()
    })
}

/// Per-primitive shading data in the ray tracer's order.
pub struct ShadingData {
    /// Shading normals at each triangle's corners.
    pub tri_normals: Vec<[Vec3; 3]>,
    /// Each triangle's albedo.
    pub tri_colors: Vec<Vec3>,
    /// Each segment's colour (the mean of its two vertices').
    pub seg_colors: Vec<Vec3>,
}

/// The default hair colour where a file authors none: a light brown. Hair of this colour is
/// shaded as a fiber of the pigment `--hair-melanin` gives, [`HAIR_EUMELANIN`] by default.
pub const HAIR_COLOR: Vec3 = Vec3::new(0.55, 0.38, 0.22);

/// The pigment of the default hair (pbrt-v4's eumelanin concentration; about 0.3 is blond,
/// 1.3 dark brown, 8 black): a light brown. Its colour is in the light a fiber passes on
/// forward and in the light passed from fiber to fiber; what it reflects straight back is
/// nearly white, so darker hair reads grey where it is lit from the front.
pub const HAIR_EUMELANIN: f32 = 0.5;

impl ShadingData {
    /// Gather them from a description, in the order of `desc.triangles()` and
    /// `desc.strands.segments()`.
    pub fn new(desc: &SceneDescription) -> ShadingData {
        let mut tri_normals = Vec::new();
        let mut tri_colors = Vec::new();
        for m in &desc.meshes {
            for (t, _) in m.triangles.iter().enumerate() {
                let n = |k: usize| m.normals.get(3 * t + k).copied().unwrap_or(Vec3::Y);
                tri_normals.push([n(0), n(1), n(2)]);
                tri_colors.push(m.color);
            }
        }
        let mut seg_colors = Vec::with_capacity(desc.strands.segment_count());
        let mut first = 0usize;
        for &count in &desc.strands.counts {
            for k in 0..count.saturating_sub(1) as usize {
                let c = |i: usize| desc.strand_colors.get(i).copied().unwrap_or(HAIR_COLOR);
                seg_colors.push((c(first + k) + c(first + k + 1)) * 0.5);
            }
            first += count as usize;
        }
        ShadingData {
            tri_normals,
            tri_colors,
            seg_colors,
        }
    }
}
