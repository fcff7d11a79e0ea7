//! `igloo_shade`: per-face visibility, lighting and a material to the radiance toward the eye;
//! and `IglooMaterial`, the material as a plain struct versioned by its `size`.

use crate::boundary::{
    array, boundary, object, out_ptr, read_sized, with_local, Failure, IglooStatus,
};
use crate::layout::IglooLayout;
use crate::lighting::{unit, IglooLighting};
use crate::options::{self, IglooVisibilityOptions};
use crate::visibility::{shading_point, IglooVec3};
use glam::Vec3;
use igloo_core::shading::light_through_hair;
use igloo_core::{face_directions_into, Fiber, KajiyaKay, Material, WorldFace};
use std::cell::RefCell;
use std::mem::size_of;

/// Material kind: a Lambert (perfectly diffuse) surface of albedo `color`, for surface points.
pub const IGLOO_MATERIAL_LAMBERT: u32 = 1;
/// Material kind: Kajiya-Kay hair (Kajiya & Kay 1989), for strand points: a diffuse term
/// `color * sin(w_i, tangent) / pi^2` (white hair under a white environment of radiance 1 is
/// exactly 1) plus a specular lobe `specular * cos^exponent` around the mirror cone,
/// normalised to integrate to `specular` at normal incidence.
pub const IGLOO_MATERIAL_KAJIYA_KAY: u32 = 2;
/// Material kind: the physically based hair fiber (d'Eon et al. 2011, Chiang et al. 2016, as
/// pbrt-v4's HairBxDF), for strand points: lobes R, TT, TRT and the residual, with the fiber's
/// absorption fitted to the reflectance `color`, longitudinal roughness `beta_m`, azimuthal
/// roughness `beta_n`, scale tilt `alpha` and index of refraction `eta`; averaged over the
/// fiber's width. Energy-conserving: without absorption it scatters all the light it receives.
/// With `multiple_scattering` (the default) it also receives the light other fibers scatter
/// to it, from the face visibility it is given: the dual-scattering approximation, where light
/// through the hair keeps each fiber's forward scattering and the hair behind the point
/// scatters some back, so that its colour after many bounces is about `color`.
pub const IGLOO_MATERIAL_FIBER: u32 = 3;

/// What a shaded point is made of. Fill one with `igloo_material_default`, then change the
/// fields you need.
///
/// `size` must be `sizeof(IglooMaterial)` as your header declares it: later versions add
/// fields only at the end, and a library reading an older, smaller struct uses defaults for
/// the fields the caller does not have. A `size` this library does not know is
/// `IGLOO_ERROR_INVALID_ARGUMENT`.
///
/// Every field is checked, whether or not `kind` uses it (the defaults are valid for every
/// kind): NaN or a value out of range anywhere is `IGLOO_ERROR_INVALID_ARGUMENT`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IglooMaterial {
    /// `sizeof(IglooMaterial)`.
    pub size: u32,
    /// `IGLOO_MATERIAL_LAMBERT`, `IGLOO_MATERIAL_KAJIYA_KAY` or `IGLOO_MATERIAL_FIBER`.
    pub kind: u32,
    /// Linear RGB, finite and >= 0: the Lambert albedo, the Kajiya-Kay diffuse colour, or the
    /// fiber's reflectance (in [0, 1]; clamped to [1e-4, 0.9999] and turned into an absorption
    /// coefficient by Chiang et al.'s fit). Default {1, 1, 1}.
    pub color: IglooVec3,
    /// Kajiya-Kay specular colour, linear RGB, finite and >= 0. Default {0, 0, 0} (no
    /// highlight).
    pub specular: IglooVec3,
    /// Kajiya-Kay specular exponent, in [0, 10000]. Default 40.
    pub exponent: f32,
    /// Fiber longitudinal roughness, in (0, 1]. Default 0.3.
    pub beta_m: f32,
    /// Fiber azimuthal roughness, in (0, 1]. Default 0.3.
    pub beta_n: f32,
    /// Fiber scale tilt, radians, |alpha| < 0.5. Default 0.0349066 (2 degrees, human hair).
    pub alpha: f32,
    /// Fiber index of refraction, in (1, 4). Default 1.55 (keratin).
    pub eta: f32,
    /// Fiber: 1 to add the light other fibers scatter to it, 0 for the fiber's own scattering
    /// alone (see `IGLOO_MATERIAL_FIBER`). Default 1. Added after `eta`: a struct without it
    /// (an older header's) gets 1.
    pub multiple_scattering: u32,
}

/// The `size` values this library accepts, oldest first. A new field appends a new entry.
const KNOWN_SIZES: [usize; 2] = [
    std::mem::offset_of!(IglooMaterial, multiple_scattering),
    size_of::<IglooMaterial>(),
];

const KINDS: [u32; 3] = [
    IGLOO_MATERIAL_LAMBERT,
    IGLOO_MATERIAL_KAJIYA_KAY,
    IGLOO_MATERIAL_FIBER,
];

impl IglooMaterial {
    fn defaults(kind: u32) -> IglooMaterial {
        IglooMaterial {
            size: size_of::<IglooMaterial>() as u32,
            kind,
            color: IglooVec3 {
                x: 1.0,
                y: 1.0,
                z: 1.0,
            },
            specular: IglooVec3::default(),
            exponent: 40.0,
            beta_m: 0.3,
            beta_n: 0.3,
            alpha: 2f32.to_radians(),
            eta: 1.55,
            multiple_scattering: 1,
        }
    }

    /// The fields' bits: equal keys build equal materials, so a key may stand for a material.
    fn key(&self) -> Key {
        let v = |v: IglooVec3| [v.x.to_bits(), v.y.to_bits(), v.z.to_bits()];
        let (c, s) = (v(self.color), v(self.specular));
        [
            self.size,
            self.kind,
            c[0],
            c[1],
            c[2],
            s[0],
            s[1],
            s[2],
            self.exponent.to_bits(),
            self.beta_m.to_bits(),
            self.beta_n.to_bits(),
            self.alpha.to_bits(),
            self.eta.to_bits(),
            self.multiple_scattering,
        ]
    }
}

/// An `IglooMaterial` as bits, one `u32` per field.
type Key = [u32; size_of::<IglooMaterial>() / 4];

/// Writes the defaults of material `kind` to `*out`: `size = sizeof(IglooMaterial)`, `kind`,
/// and the same values for every kind, white and energy-neutral: `color = {1, 1, 1}`,
/// `specular = {0, 0, 0}`, `exponent = 40`, `beta_m = 0.3`, `beta_n = 0.3`, `alpha = 2
/// degrees` (0.0349 rad), `eta = 1.55`. Under constant radiance 1 with nothing in the way a
/// default Lambert or Kajiya-Kay material shades to exactly 1 (ambient occlusion) and a default
/// fiber to about 1. Set `color` (and for Kajiya-Kay `specular`) for a look.
///
/// Returns `IGLOO_ERROR_NULL_POINTER` if `out` is NULL, `IGLOO_ERROR_INVALID_ARGUMENT` for an
/// unknown `kind` (`*out` is then untouched), `IGLOO_ERROR_PANIC`. Thread-safe.
///
/// # Safety
/// `out` must be NULL or point to writable storage for one `IglooMaterial`.
#[no_mangle]
pub unsafe extern "C" fn igloo_material_default(kind: u32, out: *mut IglooMaterial) -> IglooStatus {
    boundary(|| {
        let out = out_ptr(out, "out")?;
        check_kind(kind)?;
        // SAFETY: checked non-NULL and aligned; the caller promises it is writable.
        unsafe { out.write(IglooMaterial::defaults(kind)) };
        Ok(())
    })
}

/// What hair of fiber `material` passes on of the light it meets, averaged over the light's
/// directions, per colour channel: `*out_forward` the share scattered on forward (onto the far
/// side of a fiber from the light), `*out_backward` the share scattered back; their sum is the
/// fiber's albedo (about 1 without absorption). `forward` is what
/// `igloo_lighting_set_hair_forward` takes for surfaces under this hair. Either output may be
/// NULL; the others are written only on success.
///
/// Returns `IGLOO_ERROR_NULL_POINTER` (`material`), `IGLOO_ERROR_INVALID_ARGUMENT` (a material
/// `igloo_shade` would refuse, or one not of kind `IGLOO_MATERIAL_FIBER`), `IGLOO_ERROR_PANIC`.
/// Thread-safe.
///
/// # Safety
/// `material` must be NULL or point to a readable `IglooMaterial` of its `size`; each output
/// NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn igloo_fiber_albedos(
    material: *const IglooMaterial,
    out_forward: *mut IglooVec3,
    out_backward: *mut IglooVec3,
) -> IglooStatus {
    boundary(|| {
        // SAFETY: the caller's promise above.
        let m = unsafe { read_material(material) }?;
        let Material::Fiber(fiber) = to_core(&m)? else {
            return Err(Failure::invalid(format!(
                "material->kind is {}; albedos are a fiber's (IGLOO_MATERIAL_FIBER = 3)",
                m.kind
            )));
        };
        let (forward, backward) = fiber.mean_albedos();
        // Both outputs checked before either is written.
        let optional = |out: *mut IglooVec3, name| match out.is_null() {
            true => Ok(None),
            false => out_ptr(out, name).map(Some),
        };
        let outs = [
            (optional(out_forward, "out_forward")?, forward),
            (optional(out_backward, "out_backward")?, backward),
        ];
        for (out, v) in outs {
            if let Some(out) = out {
                // SAFETY: checked non-NULL and aligned; the caller promises it is writable.
                unsafe { out.write(v.into()) };
            }
        }
        Ok(())
    })
}

fn check_kind(kind: u32) -> Result<(), Failure> {
    if !KINDS.contains(&kind) {
        return Err(Failure::invalid(format!(
            "unknown material kind {kind} (IGLOO_MATERIAL_LAMBERT = 1, IGLOO_MATERIAL_KAJIYA_KAY \
             = 2, IGLOO_MATERIAL_FIBER = 3)"
        )));
    }
    Ok(())
}

/// Reads the caller's material, honouring `size`, and checks every field.
///
/// # Safety
/// `ptr` must be NULL or point to at least `ptr->size` readable bytes whose first field is the
/// `size`.
pub(crate) unsafe fn read_material(ptr: *const IglooMaterial) -> Result<IglooMaterial, Failure> {
    // SAFETY: a `repr(C)` struct of u32s and f32s that begins with its size; the rest is the
    // caller's promise above.
    let m = unsafe {
        read_sized(
            ptr,
            "material",
            &KNOWN_SIZES,
            "set it to sizeof(IglooMaterial), or fill the struct with igloo_material_default",
            IglooMaterial::defaults(0),
        )
    }?;
    let kind = m.kind;
    check_kind(kind)?;
    let rgb = |name: &str, c: IglooVec3, max: f32| {
        let c = Vec3::from(c);
        if c.is_finite() && c.min_element() >= 0.0 && c.max_element() <= max {
            Ok(c)
        } else {
            Err(Failure::invalid(format!(
                "material->{name} must be finite and in [0, {max}] in every channel, got {c}"
            )))
        }
    };
    let in_range = |name: &str, x: f32, ok: bool, range: &str| {
        if ok {
            Ok(())
        } else {
            Err(Failure::invalid(format!(
                "material->{name} must be in {range}, got {x}"
            )))
        }
    };
    // A fiber's colour is a reflectance; the others' are unbounded scales.
    let color_max = if kind == IGLOO_MATERIAL_FIBER {
        1.0
    } else {
        f32::MAX
    };
    rgb("color", m.color, color_max)?;
    rgb("specular", m.specular, f32::MAX)?;
    let e = m.exponent;
    in_range("exponent", e, (0.0..=10000.0).contains(&e), "[0, 10000]")?;
    let b = m.beta_m;
    in_range("beta_m", b, b > 0.0 && b <= 1.0, "(0, 1]")?;
    let b = m.beta_n;
    in_range("beta_n", b, b > 0.0 && b <= 1.0, "(0, 1]")?;
    let a = m.alpha;
    in_range("alpha", a, a.abs() < 0.5, "(-0.5, 0.5) radians")?;
    let eta = m.eta;
    in_range("eta", eta, eta > 1.0 && eta < 4.0, "(1, 4)")?;
    if m.multiple_scattering > 1 {
        return Err(Failure::invalid(format!(
            "material->multiple_scattering must be 0 or 1, got {}",
            m.multiple_scattering
        )));
    }
    Ok(m)
}

/// The core's material for a checked `IglooMaterial`.
fn to_core(m: &IglooMaterial) -> Result<Material, Failure> {
    let (color, specular) = (Vec3::from(m.color), Vec3::from(m.specular));
    Ok(match m.kind {
        IGLOO_MATERIAL_LAMBERT => Material::Lambert { albedo: color },
        IGLOO_MATERIAL_KAJIYA_KAY => {
            Material::KajiyaKay(KajiyaKay::new(color, specular, m.exponent)?)
        }
        _ => {
            let mut fiber = Fiber::with_color(color, m.beta_m, m.beta_n, m.alpha, m.eta)?;
            fiber.multiple_scattering = m.multiple_scattering == 1;
            Material::Fiber(fiber)
        }
    })
}

/// Materials a thread keeps ready: building one can cost more than a shading point
/// (Kajiya-Kay's normalisation is a 2048-step integral), and a renderer alternates between a
/// few (hair, skin, floor).
const MATERIAL_CACHE: usize = 8;

/// One thread's most recently used materials, most recent first.
#[derive(Default)]
struct Materials(Vec<(Key, Material)>);

impl Materials {
    /// The core material for `m`, built once per thread and kept among the most recent few.
    /// The result depends only on `m`: a cached material is the one `to_core` would build.
    fn get(&mut self, m: &IglooMaterial) -> Result<&Material, Failure> {
        let key = m.key();
        match self.0.iter().position(|(k, _)| *k == key) {
            Some(i) => self.0[..=i].rotate_right(1),
            None => {
                let built = to_core(m)?;
                self.0.truncate(MATERIAL_CACHE - 1);
                self.0.insert(0, (key, built));
            }
        }
        Ok(&self.0[0].1)
    }
}

/// One thread's buffers for `igloo_shade`, so that a call allocates little once they have
/// grown, and its materials.
#[derive(Default)]
struct Scratch {
    faces: Vec<WorldFace>,
    incident: Vec<Vec3>,
    /// The caller's visibility, for `light_through_hair` to fold into `incident`.
    passed: Vec<f32>,
    materials: Materials,
}

thread_local! {
    static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
}

/// `v`, a shading result, if it is finite: a lighting's radiance can be so large that the sum
/// over the faces overflows.
pub(crate) fn finite_radiance(v: Vec3) -> Result<Vec3, Failure> {
    if !v.is_finite() {
        return Err(Failure::invalid(format!(
            "the result {v} is not finite: the lighting's radiance is too large"
        )));
    }
    Ok(v)
}

/// Runs `f` with the core material for `m`, from this thread's recently used ones.
pub(crate) fn with_material<T>(
    m: &IglooMaterial,
    f: impl FnOnce(&Material) -> T,
) -> Result<T, Failure> {
    with_scratch(|s| s.materials.get(m).map(f))
}

/// Runs `f` with this thread's scratch.
fn with_scratch<T>(f: impl FnOnce(&mut Scratch) -> T) -> T {
    with_local(&SCRATCH, f)
}

/// The radiance leaving a shading point toward the eye, from its per-face visibility, the
/// lighting and a material: `L_o = sum over faces f of V_f * L_f * (integral over f of the
/// material's scattering function times its cosine)`, with `V_f` the caller's visibility,
/// `L_f` the mean radiance the lighting sends through face `f`, and the face integral exact
/// where it is cheap (Lambert's cosine, Kajiya-Kay's diffuse sine) and taken at the face's
/// centre direction otherwise. No rays are traced: shadows are what `visibility` says.
///
/// - `layout`: the layout the visibility was computed with.
/// - `point`, `axis`, `options`: exactly the values given to the `igloo_visibility` or
///   `igloo_scene_visibility` call that produced `visibility`. `axis` is the unit surface
///   normal, or with `IGLOO_STRAND_POINT` in `options->flags` the unit strand tangent (length
///   within 1e-3 of 1). The flag fixes the number of faces; `options->seed` and
///   `IGLOO_FIXED_FRAME` fix the point's frame (by default turned about `axis` by an angle
///   hashed from `point` and the seed), so that face `i` here is face `i` of the visibility
///   call. Other options do not matter here. NULL options are the defaults.
/// - `visibility`: `visibility_len` values in [0, 1], in layout order, exactly
///   `face_count` for a surface point or `2 * face_count` for a strand point.
/// - `material`: what the point is made of (see `IglooMaterial`). Lambert is meant for surface
///   points, Kajiya-Kay and the fiber for strand points; other pairings are computed as
///   written (the axis standing for the normal or the tangent) but rarely mean anything.
/// - `view`: world-space unit vector from the point toward the eye (the reverse of the camera
///   ray), length within 1e-3 of 1. Checked for every material, though Lambert ignores it.
/// - `*out_radiance`: on `IGLOO_OK`, the outgoing radiance, linear RGB, in the units of the
///   lighting's radiance; finite. Written only on success.
///
/// Lights: a surface point receives nothing from below its horizon; a rectangle or disk only
/// lights points on its emitting side; an area light replaces the environment behind it.
///
/// Returns `IGLOO_ERROR_NULL_POINTER` for a NULL `layout`, `lighting`, `material` or
/// `out_radiance`, or a NULL `visibility` with `visibility_len` above 0;
/// `IGLOO_ERROR_INVALID_ARGUMENT` for NaN or infinite coordinates, a non-unit `axis` or
/// `view`, bad options, a bad material, a `visibility_len` other than the point's face count
/// (`SIZE_MAX` included), a visibility outside [0, 1], or a result that is not finite (radiance
/// so large that the sum overflows); `IGLOO_ERROR_PANIC` on an internal bug.
///
/// Thread-safe: any number of threads may shade at once with the same layout and lighting
/// (which must not change meanwhile). The result depends only on the arguments, bit for bit,
/// not on the thread or on earlier calls. Each thread keeps a few recently used materials
/// prepared and its buffers allocated between calls.
///
/// # Safety
/// `layout` and `lighting` must be NULL or live; `options` NULL or a readable options struct
/// of its `size`; `visibility` NULL or `visibility_len` readable floats; `material` NULL or a
/// readable `IglooMaterial` of its `size`; `out_radiance` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn igloo_shade(
    layout: *const IglooLayout,
    lighting: *const IglooLighting,
    point: IglooVec3,
    axis: IglooVec3,
    options: *const IglooVisibilityOptions,
    visibility: *const f32,
    visibility_len: usize,
    material: *const IglooMaterial,
    view: IglooVec3,
    out_radiance: *mut IglooVec3,
) -> IglooStatus {
    boundary(|| {
        // SAFETY (these four, and `array` below): the caller's promises above.
        let layout = &unsafe { object(layout, "layout") }?.inner;
        let c_lighting = unsafe { object(lighting, "lighting") }?;
        let (lighting, hair_forward) = (&c_lighting.inner, c_lighting.hair_forward);
        let out = out_ptr(out_radiance, "out_radiance")?;
        let query = unsafe { options::read(options) }?;
        let material = unsafe { read_material(material) }?;
        let p = shading_point(point, axis, query.strand_point, None)?;
        let need = layout.face_count() * p.hemispheres();
        let visibility = unsafe { array(visibility, visibility_len, "visibility", usize::MAX) }?;
        if visibility.len() != need {
            return Err(Failure::invalid(format!(
                "visibility_len is {visibility_len}; this point needs exactly {need} values \
                 ({} faces x {} hemispheres{})",
                layout.face_count(),
                p.hemispheres(),
                if query.strand_point {
                    ", a strand point"
                } else {
                    ", a surface point: set IGLOO_STRAND_POINT for a strand point"
                }
            )));
        }
        if let Some(i) = visibility.iter().position(|v| !(0.0..=1.0).contains(v)) {
            return Err(Failure::invalid(format!(
                "visibility[{i}] is {}; visibility values must be in [0, 1]",
                visibility[i]
            )));
        }
        let view = unit("view", view)?;
        let radiance = with_scratch(|s| -> Result<Vec3, Failure> {
            let Scratch {
                faces,
                incident,
                passed,
                materials,
            } = s;
            face_directions_into(layout, p, &query.options, faces);
            incident.clear();
            incident.resize(need, Vec3::ZERO);
            lighting.incident(layout, p, &query.options, incident)?;
            let material = materials.get(&material)?;
            if hair_forward != Vec3::ZERO && !query.strand_point {
                passed.clear();
                passed.extend_from_slice(visibility);
                light_through_hair(passed, incident, hair_forward);
                return Ok(material.shade(p.axis, view, faces, passed, incident));
            }
            Ok(material.shade(p.axis, view, faces, visibility, incident))
        })?;
        let radiance = finite_radiance(radiance)?;
        // SAFETY: checked non-NULL and aligned; the caller promises it is writable.
        unsafe { out.write(radiance.into()) };
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_for_every_kind() {
        for kind in KINDS {
            let m = IglooMaterial::defaults(kind);
            // SAFETY: a local struct is readable in full.
            let read = unsafe { read_material(&m) }.unwrap();
            assert_eq!(read, m);
            assert!(to_core(&m).is_ok());
        }
    }

    #[test]
    fn the_cache_gives_the_material_to_core_builds() {
        let mut s = Materials::default();
        let mats: Vec<IglooMaterial> = (0..12)
            .map(|i| IglooMaterial {
                exponent: 10.0 + i as f32,
                specular: IglooVec3 {
                    x: 0.5,
                    y: 0.5,
                    z: 0.5,
                },
                ..IglooMaterial::defaults(IGLOO_MATERIAL_KAJIYA_KAY)
            })
            .collect();
        // Round after round, more materials than the cache holds, in changing orders.
        for round in 0..3 {
            for k in 0..mats.len() {
                let m = &mats[(k * (round + 1)) % mats.len()];
                assert_eq!(s.get(m).unwrap(), &to_core(m).unwrap());
                assert!(s.0.len() <= MATERIAL_CACHE);
            }
        }
        // -0.0 and 0.0 are different keys (a cached +0 colour must not stand in for -0).
        let a = IglooMaterial::defaults(IGLOO_MATERIAL_LAMBERT);
        let mut b = a;
        b.color.x = -0.0;
        assert_ne!(a.key(), b.key());
    }

    /// The C entry point forwards: its result is the core's, bit for bit, for every material
    /// and both kinds of point, whatever the thread's material cache holds.
    #[test]
    fn igloo_shade_is_the_core_shade() {
        use igloo_core::{face_directions, Layout, LayoutParams, Lighting, Options, ShadingPoint};
        let core_layout = Layout::new(LayoutParams::new(64)).unwrap();
        let layout = IglooLayout {
            inner: core_layout.clone(),
        };
        let mut lighting = Lighting::ambient();
        lighting.area.push(igloo_core::AreaLight {
            emitter: igloo_core::Emitter::Sphere {
                center: Vec3::new(0.5, 1.0, 2.0),
                radius: 0.3,
            },
            radiance: Vec3::new(4.0, 3.0, 2.0),
        });
        let c_lighting = IglooLighting {
            inner: lighting.clone(),
            hair_forward: Vec3::ZERO,
        };
        let (point, axis, view) = (
            Vec3::new(0.1, 0.2, 0.3),
            Vec3::new(0.0, 0.6, 0.8),
            Vec3::new(1.0, 0.0, 0.0),
        );
        for round in 0..2 {
            for kind in KINDS {
                let strand = kind != IGLOO_MATERIAL_LAMBERT;
                let mut m = IglooMaterial::defaults(kind);
                m.color = IglooVec3 {
                    x: 0.7,
                    y: 0.5,
                    z: 0.3,
                };
                m.specular = IglooVec3 {
                    x: 0.2,
                    y: 0.2,
                    z: 0.2,
                };
                let opts = IglooVisibilityOptions {
                    flags: if strand {
                        options::IGLOO_STRAND_POINT
                    } else {
                        0
                    },
                    seed: 3,
                    ..Default::default()
                };
                let core_opts = Options {
                    seed: 3,
                    ..Default::default()
                };
                let p = if strand {
                    ShadingPoint::strand(point, axis, None)
                } else {
                    ShadingPoint::surface(point, axis)
                };
                let n = 64 * p.hemispheres();
                let vis: Vec<f32> = (0..n).map(|i| (i % 7) as f32 / 6.0).collect();
                let faces = face_directions(&core_layout, p, &core_opts);
                let mut incident = vec![Vec3::ZERO; n];
                lighting
                    .incident(&core_layout, p, &core_opts, &mut incident)
                    .unwrap();
                let want = to_core(&m)
                    .unwrap()
                    .shade(axis, view, &faces, &vis, &incident);
                let mut got = IglooVec3::default();
                // SAFETY: every pointer is to a live local of the right size.
                let status = unsafe {
                    igloo_shade(
                        &layout,
                        &c_lighting,
                        point.into(),
                        axis.into(),
                        &opts,
                        vis.as_ptr(),
                        n,
                        &m,
                        view.into(),
                        &mut got,
                    )
                };
                assert_eq!(status, IglooStatus::IglooOk, "round {round} kind {kind}");
                assert_eq!(
                    Vec3::from(got).to_array().map(f32::to_bits),
                    want.to_array().map(f32::to_bits)
                );
            }
        }
    }

    #[test]
    fn sizes_and_kinds_are_checked() {
        for size in [0u32, 4, 51, 53, 60, u32::MAX] {
            let m = IglooMaterial {
                size,
                ..IglooMaterial::defaults(IGLOO_MATERIAL_LAMBERT)
            };
            // SAFETY: `read_material` rejects the size before reading past the first field.
            assert!(unsafe { read_material(&m) }.is_err(), "size {size}");
        }
        for kind in [0u32, 4, u32::MAX] {
            let m = IglooMaterial {
                kind,
                ..IglooMaterial::defaults(IGLOO_MATERIAL_LAMBERT)
            };
            assert!(unsafe { read_material(&m) }.is_err(), "kind {kind}");
        }
        let m = IglooMaterial {
            multiple_scattering: 2,
            ..IglooMaterial::defaults(IGLOO_MATERIAL_FIBER)
        };
        assert!(unsafe { read_material(&m) }.is_err());
    }

    /// A struct of the size before `multiple_scattering` was added reads as the default, 1;
    /// the field reaches the core's fiber.
    #[test]
    fn an_older_material_gets_multiple_scattering() {
        let old = IglooMaterial {
            size: KNOWN_SIZES[0] as u32,
            multiple_scattering: 0,
            ..IglooMaterial::defaults(IGLOO_MATERIAL_FIBER)
        };
        // SAFETY: a whole struct, of which the older size is a prefix.
        let read = unsafe { read_material(&old) }.unwrap();
        assert_eq!(read.multiple_scattering, 1);
        for flag in [0, 1] {
            let m = IglooMaterial {
                multiple_scattering: flag,
                ..IglooMaterial::defaults(IGLOO_MATERIAL_FIBER)
            };
            let Material::Fiber(f) = to_core(&m).unwrap() else {
                panic!("a fiber");
            };
            assert_eq!(f.multiple_scattering, flag == 1);
        }
    }
}
