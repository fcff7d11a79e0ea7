//! `IglooLighting`: the light of a scene (an environment, area lights, distant lights), built
//! call by call and then shared, read-only, by every `igloo_shade`.

use crate::boundary::{array, boundary, guard, object, out_ptr, Failure, IglooStatus};
use crate::layout::IGLOO_MAX_FACES;
use crate::visibility::IglooVec3;
use glam::{Mat3, Vec3};
use igloo_core::{AreaLight, DistantLight, Emitter, Environment, EnvironmentMap, Lighting};

/// The most lights (area and distant together) one lighting holds. Every area light is
/// projected onto the igloo at every shaded point, so the cost of `igloo_shade` grows with it.
pub const IGLOO_MAX_LIGHTS: usize = 65536;

/// The most texels (`width * height`) of an environment map: a 16384 x 8192 lat-long map.
pub const IGLOO_MAX_ENVIRONMENT_TEXELS: usize = 134217728;

/// The light arriving at shading points: one environment (light from infinitely far away in
/// every direction: black, constant, a sky gradient or a lat-long map) plus any number of area
/// lights (rectangles, disks, spheres) and distant lights (suns). `igloo_shade` integrates it
/// over each igloo face exactly (area lights are clipped to the faces like occluding polygons)
/// or, for a map, prefiltered to the faces' size; visibility comes from the caller's
/// `igloo_visibility` / `igloo_scene_visibility` values, so lights cast no shadows of their own
/// and need no shadow rays.
///
/// Radiance units are the caller's: a result of `igloo_shade` is in the units of the radiance
/// given here (a distant light's `intensity` is irradiance, radiance times steradians). Colours
/// are linear RGB.
///
/// Each area light replaces the environment behind it, face by face. Area lights do not hide
/// one another: where two overlap as seen from a shaded point, both add their light, and the
/// environment behind a face is taken away at most once (never below zero).
///
/// Opaque. Create with `igloo_lighting_new`, fill with `igloo_lighting_set_*` and
/// `igloo_lighting_add_*`, release with `igloo_lighting_free`. The setters take a non-const
/// pointer: build the lighting on one thread, then share it. Once any thread shades with it
/// (a `const IglooLighting *`), it is immutable: changing it while another thread uses it is
/// the caller's bug (a data race).
pub struct IglooLighting {
    pub(crate) inner: Lighting,
    /// What the hair passes on forward to surfaces (`igloo_lighting_set_hair_forward`).
    pub(crate) hair_forward: Vec3,
}

/// The most a coordinate or size of a light may be in magnitude: squared distances must stay
/// finite in single precision.
const MAX_COORDINATE: f32 = 1e9;

/// Creates an empty lighting: a black environment and no lights (`igloo_shade` then returns
/// black). On `IGLOO_OK`, `*out_lighting` receives a new lighting that the caller owns and
/// releases with `igloo_lighting_free`; on failure it is left untouched.
///
/// Returns `IGLOO_ERROR_NULL_POINTER` if `out_lighting` is NULL, `IGLOO_ERROR_PANIC` on an
/// internal bug. Thread-safe.
///
/// # Safety
/// `out_lighting` must be NULL or point to writable storage for one pointer.
#[no_mangle]
pub unsafe extern "C" fn igloo_lighting_new(out_lighting: *mut *mut IglooLighting) -> IglooStatus {
    boundary(|| {
        let out = out_ptr(out_lighting, "out_lighting")?;
        let lighting = Box::new(IglooLighting {
            inner: Lighting::default(),
            hair_forward: Vec3::ZERO,
        });
        // SAFETY: `out` was checked non-NULL and aligned; the caller promises it is writable.
        unsafe { out.write(Box::into_raw(lighting)) };
        Ok(())
    })
}

/// Releases a lighting. NULL is a no-op. No other thread may be using it, and it must not be
/// used again.
///
/// # Safety
/// `lighting` must be NULL or a lighting from `igloo_lighting_new` not yet freed.
#[no_mangle]
pub unsafe extern "C" fn igloo_lighting_free(lighting: *mut IglooLighting) {
    guard((), || {
        if !lighting.is_null() {
            // SAFETY: the caller promises this is a live lighting from `Box::into_raw`.
            drop(unsafe { Box::from_raw(lighting) });
        }
    })
}

/// Number of lights in `lighting`: area lights plus distant lights (the environment is not
/// counted); 0 when `lighting` is NULL. Thread-safe.
///
/// # Safety
/// `lighting` must be NULL or live.
#[no_mangle]
pub unsafe extern "C" fn igloo_lighting_light_count(lighting: *const IglooLighting) -> usize {
    guard(0, || {
        // SAFETY: the caller promises `lighting` is NULL or live.
        unsafe { object(lighting, "lighting") }
            .map_or(0, |l| l.inner.area.len() + l.inner.distant.len())
    })
}

/// The lighting behind a setter's pointer, checked.
///
/// # Safety
/// `lighting` must be NULL or a live lighting that no other thread is using.
unsafe fn lighting_mut<'a>(lighting: *mut IglooLighting) -> Result<&'a mut Lighting, Failure> {
    // SAFETY: the caller's promise, passed on.
    Ok(&mut unsafe { c_lighting_mut(lighting) }?.inner)
}

/// The C lighting itself, as [`lighting_mut`] checks it.
///
/// # Safety
/// As [`lighting_mut`].
unsafe fn c_lighting_mut<'a>(
    lighting: *mut IglooLighting,
) -> Result<&'a mut IglooLighting, Failure> {
    if lighting.is_null() {
        return Err(Failure::null("lighting is NULL"));
    }
    if !lighting.is_aligned() {
        return Err(Failure::invalid("lighting is not aligned"));
    }
    // SAFETY: non-NULL and aligned; the caller promises a live lighting no other thread uses.
    Ok(unsafe { &mut *lighting })
}

/// A position or extent: finite and at most `MAX_COORDINATE` in magnitude in each coordinate.
fn coordinates(name: &str, v: IglooVec3) -> Result<Vec3, Failure> {
    let v = Vec3::from(v);
    if !(v.is_finite() && v.abs().max_element() <= MAX_COORDINATE) {
        return Err(Failure::invalid(format!(
            "{name} must be finite and at most {MAX_COORDINATE:e} in magnitude, got {v}"
        )));
    }
    Ok(v)
}

/// A unit direction, within 1e-3 of length 1 like every normal of the API; not normalised
/// here, so that a wrong vector is reported rather than silently changed.
pub(crate) fn unit(name: &str, v: IglooVec3) -> Result<Vec3, Failure> {
    let v = Vec3::from(v);
    let l = v.length();
    if !(l.is_finite() && (l - 1.0).abs() <= 1e-3) {
        return Err(Failure::invalid(format!(
            "{name} must be a unit vector (length within 1e-3 of 1), got {v} of length {l}"
        )));
    }
    Ok(v)
}

/// A size: finite, > 0 and at most `MAX_COORDINATE`.
fn size(name: &str, x: f32) -> Result<f32, Failure> {
    if !(x > 0.0 && x <= MAX_COORDINATE) {
        return Err(Failure::invalid(format!(
            "{name} must be > 0 and at most {MAX_COORDINATE:e}, got {x}"
        )));
    }
    Ok(x)
}

/// A colour: every channel finite and >= 0.
fn color(name: &str, c: IglooVec3) -> Result<Vec3, Failure> {
    let c = Vec3::from(c);
    if !(c.is_finite() && c.min_element() >= 0.0) {
        return Err(Failure::invalid(format!(
            "{name} must be finite and >= 0 in every channel, got {c}"
        )));
    }
    Ok(c)
}

/// `color * intensity`, each checked, and the product finite.
fn radiance(c: IglooVec3, intensity: f32) -> Result<Vec3, Failure> {
    let c = color("color", c)?;
    if !(intensity >= 0.0 && intensity.is_finite()) {
        return Err(Failure::invalid(format!(
            "intensity must be finite and >= 0, got {intensity}"
        )));
    }
    let r = c * intensity;
    if !r.is_finite() {
        return Err(Failure::invalid(format!(
            "color * intensity overflows: {c} * {intensity}"
        )));
    }
    Ok(r)
}

/// Replaces the environment, having checked it with the core's rules too.
fn set_environment(lighting: &mut Lighting, environment: Environment) -> Result<(), Failure> {
    Lighting {
        environment: environment.clone(),
        ..Default::default()
    }
    .validate()?;
    lighting.environment = environment;
    Ok(())
}

/// Adds an area light, checked by the core's rules too, within the light limit.
fn add_area(lighting: &mut Lighting, light: AreaLight) -> Result<(), Failure> {
    room_for_one(lighting)?;
    Lighting {
        area: vec![light],
        ..Default::default()
    }
    .validate()?;
    lighting.area.push(light);
    Ok(())
}

fn room_for_one(lighting: &Lighting) -> Result<(), Failure> {
    let n = lighting.area.len() + lighting.distant.len();
    if n >= IGLOO_MAX_LIGHTS {
        return Err(Failure::invalid(format!(
            "the lighting already holds {n} lights, the limit (IGLOO_MAX_LIGHTS)"
        )));
    }
    Ok(())
}

/// Sets the environment to the same `radiance` from every direction (linear RGB, each channel
/// finite and >= 0), replacing any environment set before. Radiance 1 with a white Lambert
/// material is ambient occlusion. Area and distant lights are kept.
///
/// Returns `IGLOO_ERROR_NULL_POINTER` (`lighting`), `IGLOO_ERROR_INVALID_ARGUMENT` (a NaN,
/// infinite or negative channel; the lighting is then unchanged), `IGLOO_ERROR_PANIC`.
/// Not thread-safe: no other thread may use `lighting` during the call.
///
/// # Safety
/// `lighting` must be NULL or a live lighting that no other thread is using.
#[no_mangle]
pub unsafe extern "C" fn igloo_lighting_set_constant(
    lighting: *mut IglooLighting,
    radiance: IglooVec3,
) -> IglooStatus {
    boundary(|| {
        // SAFETY: the caller's promise above.
        let l = unsafe { lighting_mut(lighting) }?;
        let c = color("radiance", radiance)?;
        set_environment(l, Environment::Constant(c))
    })
}

/// Sets what the hair passes on forward, per colour channel, of the light it meets on its
/// way to a surface (the ground, a head): `igloo_fiber_albedos`' `forward` for the hair's
/// fiber. A surface point shaded with this lighting (`igloo_shade` without
/// `IGLOO_STRAND_POINT`, and a cache's surface records) then receives through a face of
/// visibility `V` the light times `V^(1 - forward)` instead of `V`: brighter, coloured shadows
/// under light hair. Default {0, 0, 0}: the hair dims the light to surfaces as grey occluders.
/// Strand points are not changed (a fiber's `multiple_scattering` is its own).
///
/// Returns `IGLOO_ERROR_NULL_POINTER` (`lighting`), `IGLOO_ERROR_INVALID_ARGUMENT` (a channel
/// NaN or outside [0, 1]; the lighting is then unchanged), `IGLOO_ERROR_PANIC`. Not
/// thread-safe: no other thread may use `lighting` during the call.
///
/// # Safety
/// `lighting` must be NULL or a live lighting that no other thread is using.
#[no_mangle]
pub unsafe extern "C" fn igloo_lighting_set_hair_forward(
    lighting: *mut IglooLighting,
    forward: IglooVec3,
) -> IglooStatus {
    boundary(|| {
        // SAFETY: the caller's promise above.
        let l = unsafe { c_lighting_mut(lighting) }?;
        let f = color("forward", forward)?;
        if f.max_element() > 1.0 {
            return Err(Failure::invalid(format!(
                "forward must be in [0, 1] in every channel, got {f}"
            )));
        }
        l.hair_forward = f;
        Ok(())
    })
}

/// Sets the environment to a sky gradient linear in `cos` of the angle from `up`: radiance
/// `top` straight up, `bottom` straight down, their mean at the horizon (`L(w) = (top + bottom)
/// / 2 + (top - bottom) / 2 * dot(w, up)`), integrated over each face exactly. Replaces any
/// environment set before; area and distant lights are kept.
///
/// - `top`, `bottom`: linear RGB radiance, finite, >= 0.
/// - `up`: world-space unit vector (length within 1e-3 of 1; it is not normalised for you).
///
/// Returns `IGLOO_ERROR_NULL_POINTER` (`lighting`), `IGLOO_ERROR_INVALID_ARGUMENT` (NaN,
/// infinite or negative radiance, a non-unit `up`; the lighting is then unchanged),
/// `IGLOO_ERROR_PANIC`. Not thread-safe: no other thread may use `lighting` during the call.
///
/// # Safety
/// `lighting` must be NULL or a live lighting that no other thread is using.
#[no_mangle]
pub unsafe extern "C" fn igloo_lighting_set_sky(
    lighting: *mut IglooLighting,
    top: IglooVec3,
    bottom: IglooVec3,
    up: IglooVec3,
) -> IglooStatus {
    boundary(|| {
        // SAFETY: the caller's promise above.
        let l = unsafe { lighting_mut(lighting) }?;
        let environment = Environment::Sky {
            top: color("top", top)?,
            bottom: color("bottom", bottom)?,
            up: unit("up", up)?,
        };
        set_environment(l, environment)
    })
}

/// Sets the environment to a lat-long (equirectangular) map, replacing any environment set
/// before; area and distant lights are kept. The map is copied and prepared here, once: its
/// hottest texels (a sun) become directional lights of their exact power, and the rest is
/// prefiltered with a cone of one face's solid angle for a layout of `faces_per_hemisphere`
/// faces, so that `igloo_shade` reads one mean per face without aliasing. Preparing takes time
/// (up to a second for a 4096 x 2048 map): do it once, not per frame. A map larger than the
/// faces need is first box-filtered down to that resolution (any size works).
///
/// - `width`, `height`: texels, each >= 1, `width * height` at most
///   `IGLOO_MAX_ENVIRONMENT_TEXELS`. A lat-long map is usually `width = 2 * height`.
/// - `rgb`: `rgb_len = width * height * 3` floats, linear RGB radiance, row by row from the top
///   row (row 0) down, each row from `u = 0` to `u = 1`: texel `(x, y)` is
///   `rgb[3 * (y * width + x) + channel]`. Every value finite and >= 0.
/// - The convention (OpenEXR's lat-long, which UsdLux's DomeLight follows), in map space: the
///   top row looks toward +Y and the bottom row toward -Y; the centre column (`u = 0.5`) is
///   longitude 0, toward +Z; `u = 0.25` is toward +X, `u = 0.75` toward -X, and the left and
///   right edges toward -Z. Texel centres are at `u = (x + 0.5) / width`,
///   `v = (y + 0.5) / height`.
/// - `to_world`: 9 floats, a 3x3 rotation in column-major order (the columns are the world
///   directions of map space's +X, +Y and +Z), taking map-space directions to world space;
///   NULL is the identity (map +Y is world +Y). For a Z-up world whose map should have its top
///   row toward +Z: `{1,0,0, 0,0,1, 0,-1,0}`. It must be orthonormal (within 1e-3) with
///   determinant +1: no scale, shear or mirror.
/// - `faces_per_hemisphere`: the face count of the layout you will shade with (1 to
///   `IGLOO_MAX_FACES`). Another layout still works, but is filtered for this face count:
///   too blurry for a finer layout, aliased for a coarser one.
///
/// Returns `IGLOO_ERROR_NULL_POINTER` for a NULL `lighting`, or a NULL `rgb` with `rgb_len`
/// above 0; `IGLOO_ERROR_INVALID_ARGUMENT` for a zero or too large size, `rgb_len` other than
/// `width * height * 3` (`SIZE_MAX` included), a NaN, infinite or negative texel, a
/// `to_world` that is not a rotation, or `faces_per_hemisphere` out of range (the lighting is
/// then unchanged); `IGLOO_ERROR_PANIC`. Not thread-safe: no other thread may use `lighting`
/// during the call.
///
/// # Safety
/// `lighting` must be NULL or a live lighting that no other thread is using; `rgb` NULL or
/// `rgb_len` readable floats; `to_world` NULL or 9 readable floats.
#[no_mangle]
pub unsafe extern "C" fn igloo_lighting_set_environment_map(
    lighting: *mut IglooLighting,
    width: u32,
    height: u32,
    rgb: *const f32,
    rgb_len: usize,
    to_world: *const f32,
    faces_per_hemisphere: u32,
) -> IglooStatus {
    boundary(|| {
        // SAFETY: the caller's promise above.
        let l = unsafe { lighting_mut(lighting) }?;
        let (w, h) = (width as usize, height as usize);
        let texels = w.saturating_mul(h);
        if w == 0 || h == 0 || texels > IGLOO_MAX_ENVIRONMENT_TEXELS {
            return Err(Failure::invalid(format!(
                "environment map: {width} x {height} texels; need width and height >= 1 and at \
                 most {IGLOO_MAX_ENVIRONMENT_TEXELS} texels (IGLOO_MAX_ENVIRONMENT_TEXELS)"
            )));
        }
        if !(1..=IGLOO_MAX_FACES).contains(&faces_per_hemisphere) {
            return Err(Failure::invalid(format!(
                "faces_per_hemisphere must be from 1 to {IGLOO_MAX_FACES}, got \
                 {faces_per_hemisphere}"
            )));
        }
        if rgb_len != 3 * texels {
            return Err(Failure::invalid(format!(
                "rgb_len is {rgb_len}; a {width} x {height} map needs exactly {} floats \
                 (width * height * 3)",
                3 * texels
            )));
        }
        // SAFETY (both): the caller's promises; counts are checked first.
        let rgb = unsafe { array(rgb, rgb_len, "rgb", 3 * IGLOO_MAX_ENVIRONMENT_TEXELS) }?;
        let rotation = if to_world.is_null() {
            Mat3::IDENTITY
        } else {
            let m = unsafe { array(to_world, 9, "to_world", 9) }?;
            rotation(m)?
        };
        if let Some(i) = rgb.iter().position(|&x| !(x >= 0.0 && x.is_finite())) {
            let t = i / 3;
            return Err(Failure::invalid(format!(
                "environment map: texel ({}, {}) channel {} is {}; texels must be finite and \
                 >= 0",
                t % w,
                t / w,
                i % 3,
                rgb[i]
            )));
        }
        // SAFETY: `Vec3` is three `f32`s, `repr(C)`, without padding (asserted below), so
        // `3 * texels` floats are `texels` of them: no copy of what may be a gigabyte.
        let texels: &[Vec3] = unsafe { std::slice::from_raw_parts(rgb.as_ptr().cast(), texels) };
        let map = EnvironmentMap::new(w, h, texels, rotation, faces_per_hemisphere as usize)?;
        set_environment(l, Environment::Map(Box::new(map)))
    })
}

const _: () = assert!(
    std::mem::size_of::<Vec3>() == 3 * std::mem::size_of::<f32>()
        && std::mem::align_of::<Vec3>() == std::mem::align_of::<f32>()
);

/// Nine column-major floats as a rotation: finite, orthonormal within 1e-3, determinant +1.
fn rotation(m: &[f32]) -> Result<Mat3, Failure> {
    let mut a = [0.0f32; 9];
    a.copy_from_slice(m);
    let r = Mat3::from_cols_array(&a);
    let off = (r.transpose() * r - Mat3::IDENTITY)
        .to_cols_array()
        .iter()
        .fold(0.0f32, |e, x| e.max(x.abs()));
    // `!(off <= ..)` also rejects NaN.
    if !(r.is_finite() && off <= 1e-3 && r.determinant() > 0.0) {
        return Err(Failure::invalid(format!(
            "to_world must be a rotation (finite, orthonormal within 1e-3, determinant +1), got \
             columns {}, {}, {}",
            r.x_axis, r.y_axis, r.z_axis
        )));
    }
    Ok(r)
}

/// Adds a rectangle (more generally a parallelogram) light: the area `center ± half_u ±
/// half_v`, emitting uniform radiance `color * intensity` from its front side only, toward
/// `normal`; a point behind its plane gets nothing from it. It also hides the environment
/// behind it.
///
/// - `center`: world space. `half_u`, `half_v`: half of each edge (a 1 x 1 square has
///   `|half_u| = |half_v| = 0.5`), world units, not parallel; a rectangle when perpendicular.
///   Coordinates finite and at most 1e9 in magnitude.
/// - `normal`: unit (length within 1e-3 of 1; not normalised for you) and perpendicular to the
///   light's plane (`|dot(normal, normalize(cross(half_u, half_v)))| > 0.999`); its sign picks
///   the emitting side.
/// - `color`: linear RGB, finite, >= 0. `intensity`: finite, >= 0, a scale on `color`; the
///   product is radiance, in the caller's units, and must be finite.
///
/// Returns `IGLOO_ERROR_NULL_POINTER` (`lighting`), `IGLOO_ERROR_INVALID_ARGUMENT` (NaN or
/// infinite values, parallel or zero edges, a normal not unit or not perpendicular, negative
/// colour or intensity, or `IGLOO_MAX_LIGHTS` lights already; the lighting is then unchanged),
/// `IGLOO_ERROR_PANIC`. Not thread-safe: no other thread may use `lighting` during the call.
///
/// # Safety
/// `lighting` must be NULL or a live lighting that no other thread is using.
#[no_mangle]
pub unsafe extern "C" fn igloo_lighting_add_rect(
    lighting: *mut IglooLighting,
    center: IglooVec3,
    half_u: IglooVec3,
    half_v: IglooVec3,
    normal: IglooVec3,
    color: IglooVec3,
    intensity: f32,
) -> IglooStatus {
    boundary(|| {
        // SAFETY: the caller's promise above.
        let l = unsafe { lighting_mut(lighting) }?;
        let center = coordinates("center", center)?;
        let half_u = coordinates("half_u", half_u)?;
        let half_v = coordinates("half_v", half_v)?;
        let normal = unit("normal", normal)?;
        // Normalised before the cross product, so that long edges cannot overflow it.
        let plane = half_u
            .try_normalize()
            .zip(half_v.try_normalize())
            .and_then(|(u, v)| u.cross(v).try_normalize());
        let Some(plane) = plane else {
            return Err(Failure::invalid(format!(
                "half_u {half_u} and half_v {half_v} are zero or parallel: the light has no area"
            )));
        };
        let cos = plane.dot(normal).abs();
        if !(cos > 0.999) {
            return Err(Failure::invalid(format!(
                "normal {normal} is not perpendicular to the light's plane (|cos| {cos} to \
                 cross(half_u, half_v), need > 0.999)"
            )));
        }
        let light = AreaLight {
            emitter: Emitter::Rect {
                center,
                half_u,
                half_v,
                normal,
            },
            radiance: radiance(color, intensity)?,
        };
        add_area(l, light)
    })
}

/// Adds a disk light of `radius` around `center`, in the plane perpendicular to `normal`,
/// emitting uniform radiance `color * intensity` from its front side only, toward `normal`.
/// (igloo projects it as a regular 12-gon of the disk's area: the solid angle it covers is
/// within about 0.5% of the disk's.)
///
/// - `center`: world space, finite, at most 1e9 in magnitude. `radius`: world units, > 0,
///   at most 1e9.
/// - `normal`: unit (length within 1e-3 of 1; not normalised for you).
/// - `color`, `intensity`: as for `igloo_lighting_add_rect`.
///
/// Returns `IGLOO_ERROR_NULL_POINTER` (`lighting`), `IGLOO_ERROR_INVALID_ARGUMENT` (NaN or
/// infinite values, a radius not > 0, a non-unit normal, negative colour or intensity, or
/// `IGLOO_MAX_LIGHTS` lights already; the lighting is then unchanged), `IGLOO_ERROR_PANIC`.
/// Not thread-safe: no other thread may use `lighting` during the call.
///
/// # Safety
/// `lighting` must be NULL or a live lighting that no other thread is using.
#[no_mangle]
pub unsafe extern "C" fn igloo_lighting_add_disk(
    lighting: *mut IglooLighting,
    center: IglooVec3,
    normal: IglooVec3,
    radius: f32,
    color: IglooVec3,
    intensity: f32,
) -> IglooStatus {
    boundary(|| {
        // SAFETY: the caller's promise above.
        let l = unsafe { lighting_mut(lighting) }?;
        let light = AreaLight {
            emitter: Emitter::Disk {
                center: coordinates("center", center)?,
                normal: unit("normal", normal)?,
                radius: size("radius", radius)?,
            },
            radiance: radiance(color, intensity)?,
        };
        add_area(l, light)
    })
}

/// Adds a sphere light of `radius` around `center`, emitting uniform radiance `color *
/// intensity` outward everywhere. A point inside the sphere gets nothing from it.
///
/// - `center`: world space, finite, at most 1e9 in magnitude. `radius`: world units, > 0,
///   at most 1e9.
/// - `color`, `intensity`: as for `igloo_lighting_add_rect`.
///
/// Returns `IGLOO_ERROR_NULL_POINTER` (`lighting`), `IGLOO_ERROR_INVALID_ARGUMENT` (NaN or
/// infinite values, a radius not > 0, negative colour or intensity, or `IGLOO_MAX_LIGHTS`
/// lights already; the lighting is then unchanged), `IGLOO_ERROR_PANIC`. Not thread-safe: no
/// other thread may use `lighting` during the call.
///
/// # Safety
/// `lighting` must be NULL or a live lighting that no other thread is using.
#[no_mangle]
pub unsafe extern "C" fn igloo_lighting_add_sphere(
    lighting: *mut IglooLighting,
    center: IglooVec3,
    radius: f32,
    color: IglooVec3,
    intensity: f32,
) -> IglooStatus {
    boundary(|| {
        // SAFETY: the caller's promise above.
        let l = unsafe { lighting_mut(lighting) }?;
        let light = AreaLight {
            emitter: Emitter::Sphere {
                center: coordinates("center", center)?,
                radius: size("radius", radius)?,
            },
            radiance: radiance(color, intensity)?,
        };
        add_area(l, light)
    })
}

/// Adds a distant light (a sun: a light at infinity of negligible angular size). Its whole
/// irradiance lands in the one igloo face that contains `direction_toward_light`, so it is lit
/// or shadowed by that face's visibility; a surface point whose horizon it is below gets
/// nothing from it.
///
/// - `direction_toward_light`: world-space unit vector from the scene toward the light (length
///   within 1e-3 of 1; not normalised for you).
/// - `color`: linear RGB, finite, >= 0. `intensity`: finite, >= 0. The product is the
///   irradiance on a plane facing the light (radiance times steradians), in the caller's
///   units, and must be finite.
///
/// Returns `IGLOO_ERROR_NULL_POINTER` (`lighting`), `IGLOO_ERROR_INVALID_ARGUMENT` (NaN or
/// infinite values, a non-unit direction, negative colour or intensity, or `IGLOO_MAX_LIGHTS`
/// lights already; the lighting is then unchanged), `IGLOO_ERROR_PANIC`. Not thread-safe: no
/// other thread may use `lighting` during the call.
///
/// # Safety
/// `lighting` must be NULL or a live lighting that no other thread is using.
#[no_mangle]
pub unsafe extern "C" fn igloo_lighting_add_distant(
    lighting: *mut IglooLighting,
    direction_toward_light: IglooVec3,
    color: IglooVec3,
    intensity: f32,
) -> IglooStatus {
    boundary(|| {
        // SAFETY: the caller's promise above.
        let l = unsafe { lighting_mut(lighting) }?;
        let light = DistantLight {
            direction: unit("direction_toward_light", direction_toward_light)?,
            irradiance: radiance(color, intensity)?,
        };
        room_for_one(l)?;
        Lighting {
            distant: vec![light],
            ..Default::default()
        }
        .validate()?;
        l.distant.push(light);
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotations_are_checked() {
        assert!(rotation(&Mat3::IDENTITY.to_cols_array()).is_ok());
        let z_up = [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0];
        assert!(rotation(&z_up).is_ok());
        // det = +1 but sheared: the core alone would accept it.
        let shear = [1.0, 0.0, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0, 1.0];
        assert_eq!(Mat3::from_cols_array(&shear).determinant(), 1.0);
        assert!(rotation(&shear).is_err());
        let mirror = [-1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        assert!(rotation(&mirror).is_err());
        let mut nan = Mat3::IDENTITY.to_cols_array();
        nan[4] = f32::NAN;
        assert!(rotation(&nan).is_err());
    }

    /// The texels are read in place as `Vec3`s: the map is the one the core builds from a copy.
    #[test]
    fn environment_texels_are_read_in_place() {
        let (w, h) = (16usize, 8usize);
        let rgb: Vec<f32> = (0..w * h * 3).map(|i| (i % 11) as f32 * 0.1).collect();
        let mut l = IglooLighting {
            inner: Lighting::default(),
            hair_forward: Vec3::ZERO,
        };
        let to_world = [0.0, 0.0, -1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0];
        // SAFETY: `l` is a live local; `rgb` and `to_world` hold the counts given.
        let status = unsafe {
            igloo_lighting_set_environment_map(
                &mut l,
                w as u32,
                h as u32,
                rgb.as_ptr(),
                rgb.len(),
                to_world.as_ptr(),
                64,
            )
        };
        assert_eq!(status, IglooStatus::IglooOk);
        let copied: Vec<Vec3> = rgb.chunks_exact(3).map(Vec3::from_slice).collect();
        let rotation = Mat3::from_cols_array(&to_world);
        let want = EnvironmentMap::new(w, h, &copied, rotation, 64).unwrap();
        let Environment::Map(got) = &l.inner.environment else {
            panic!("not a map")
        };
        assert_eq!(got.power(), want.power());
        for d in [Vec3::X, Vec3::Y, Vec3::new(0.3, -0.4, 0.866)] {
            assert_eq!(got.smooth(d), want.smooth(d));
        }
    }

    #[test]
    fn the_light_limit_is_kept() {
        let mut l = Lighting::default();
        let sun = DistantLight {
            direction: Vec3::Y,
            irradiance: Vec3::ONE,
        };
        l.distant = vec![sun; IGLOO_MAX_LIGHTS - 1];
        assert!(room_for_one(&l).is_ok());
        l.distant.push(sun);
        assert!(room_for_one(&l).is_err());
    }
}
