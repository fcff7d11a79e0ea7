//! `IglooVisibilityOptions`: how a visibility query is computed, versioned by its `size`.

use crate::boundary::{guard, read_sized, Failure};
use igloo_core::{CoverageRule, Model, Options, Quality};
use std::mem::size_of;

/// Flag: the shading point lies on a strand. Its igloo is two hemispheres, around `+normal`
/// and then `-normal` (pass the strand tangent, or any axis), so a query returns
/// `2 * face_count` values. Without it the point is a surface point: one hemisphere around the
/// normal, and occluders below the surface are ignored.
pub const IGLOO_STRAND_POINT: u32 = 1;
/// Flag: the paper's visibility model, `dV = s / d` with `s = paper_strength * opacity * width *
/// length` and `d` the distance to the segment, subtracted per face and clamped at 0. Without
/// it: the calibrated model, transmittance through thin cylinders, which agrees with a ray
/// tracer.
pub const IGLOO_MODEL_PAPER: u32 = 2;
/// Flag: share each segment's shadow evenly among the faces it crosses (the paper's §3
/// simplification). Without it each face gets the solid angle that falls inside it.
pub const IGLOO_COVERAGE_EVEN: u32 = 4;
/// Flag: keep each point's local frame in its canonical orientation about the normal. Without
/// it the frame is turned by an angle hashed from the point's position and `seed` (the paper's
/// anti-aliasing), so face edges do not line up from pixel to pixel.
pub const IGLOO_FIXED_FRAME: u32 = 8;
/// Flag: count strand coverage that lies along an opaque triangle in the same face (in front
/// of it or behind it), against the whole face. Without it (the default) such strands do not
/// darken that face twice, and the others count against the part the triangles leave open.
pub const IGLOO_COUNT_HIDDEN_STRANDS: u32 = 16;
/// Flag: with `subdivision` above 1 and `density_beyond` on, trace the density far field's
/// cones per sub-face too (narrower cones, about `subdivision²` times the far field's cost).
/// Closes most of the far field's darkening over clumped hair with gaps seen from a surface.
/// Without it the cones follow the layout's faces.
pub const IGLOO_FINE_CONES: u32 = 32;

/// `igloo_visibility_options_preset`'s quality: 64 faces per hemisphere, a third to two thirds
/// of the default's time per point at up to 2.4 times its error.
pub const IGLOO_QUALITY_PREVIEW: u32 = 0;
/// `igloo_visibility_options_preset`'s quality: 256 faces, the best equal-error speed-up over
/// ray tracing on igloo's test suite.
pub const IGLOO_QUALITY_DEFAULT: u32 = 1;
/// `igloo_visibility_options_preset`'s quality: 1,024 faces, 0.45 to 0.95 of the default's
/// error at two to four and a half times its time.
pub const IGLOO_QUALITY_FINAL: u32 = 2;
/// The density grid the presets expect: pass it to `igloo_scene_add_density`.
pub const IGLOO_PRESET_DENSITY_RESOLUTION: u32 = 128;

const KNOWN_FLAGS: u32 = IGLOO_STRAND_POINT
    | IGLOO_MODEL_PAPER
    | IGLOO_COVERAGE_EVEN
    | IGLOO_FIXED_FRAME
    | IGLOO_COUNT_HIDDEN_STRANDS
    | IGLOO_FINE_CONES;

/// Options of a visibility query. Fill one with `igloo_visibility_options_default`, then change
/// the fields you need; passing NULL instead means the defaults.
///
/// `size` must be `sizeof(IglooVisibilityOptions)` as your header declares it: later versions
/// add fields only at the end, and a library reading an older, smaller struct uses defaults for
/// the fields the caller does not have. A `size` this library does not know (too small, or from
/// a newer header than the library) is `IGLOO_ERROR_INVALID_ARGUMENT`.
///
/// Every float is checked, whether or not its feature is on: NaN anywhere is
/// `IGLOO_ERROR_INVALID_ARGUMENT`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IglooVisibilityOptions {
    /// `sizeof(IglooVisibilityOptions)`.
    pub size: u32,
    /// Bitwise OR of `IGLOO_STRAND_POINT`, `IGLOO_MODEL_PAPER`, `IGLOO_COVERAGE_EVEN`,
    /// `IGLOO_FIXED_FRAME`, `IGLOO_COUNT_HIDDEN_STRANDS`, `IGLOO_FINE_CONES`; unknown bits are
    /// invalid. Default 0.
    pub flags: u32,
    /// The paper model's strength `s` per unit opacity, width and length (used with
    /// `IGLOO_MODEL_PAPER`); finite and >= 0. Default 1.
    pub paper_strength: f32,
    /// §3 strand subsampling: keep this fraction of strands (chosen by hashing the strand id),
    /// each weighted by its inverse. In (0, 1]; default 1 (all strands). With
    /// `igloo_visibility` each segment counts as its own strand.
    pub strand_fraction: f32,
    /// §3 distance-based selection radius `r`, world units: a segment at distance `d` is kept
    /// with probability `min(1, r / d)` (hashed by segment) and weighted by its inverse. 0 = off
    /// (the default); otherwise finite and > 0.
    pub distance_selection: f32,
    /// Occluders farther than this from the point are ignored (an ambient-occlusion radius),
    /// world units; > 0. Segments are clipped to the sphere; triangles count whole if any part
    /// is within it. Default `INFINITY` (no limit), the one infinity accepted anywhere.
    pub max_distance: f32,
    /// Far-field aggregation in a prepared scene (`igloo_scene_visibility`; ignored by
    /// `igloo_visibility`): a cluster of segments whose bounding sphere is smaller in angle than
    /// this fraction of a face's angular size is projected as one density. Faster, approximate;
    /// 1 to 2 is a good range. 0 = off (the default; the result then equals the brute force);
    /// otherwise finite and > 0.
    pub far_field: f32,
    /// Seed of the frame rotation and of the hashed §3 selections. Results are deterministic
    /// in (point, seed, inputs), whatever thread computes them. Default 0.
    pub seed: u32,
    /// Density far field in a prepared scene (`igloo_scene_visibility`; ignored by
    /// `igloo_visibility`), world units: segments farther than this from the point are not
    /// projected one by one; each face is instead traced as a cone through the scene's density
    /// grid (`igloo_scene_add_density`) from this distance on. Much faster in dense hair,
    /// approximate; a few strand spacings is a good value. Takes precedence over `far_field`.
    /// 0 = off (the default); otherwise finite and > 0, and the scene must have a grid.
    pub density_beyond: f32,
    /// With `density_beyond` (`igloo_scene_visibility`; ignored by `igloo_visibility`): project
    /// at most this many segments one by one. Where more lie within `density_beyond` (dense
    /// hair), the density far field starts nearer, at the distance of the nearest segment left
    /// out, so that the cost per point stays about the same as hair grows denser. The point's
    /// own strand, and for a surface point segments wholly below its horizon, do not count.
    /// 0 = off (the default); otherwise `density_beyond` must be on.
    pub near_segments: u32,
    /// Measure coverage on each face cut into `subdivision x subdivision` sub-faces of equal
    /// solid angle, and return each face's mean over them: strands that overlap inside a face
    /// are resolved instead of being taken as independent layers, while the output, the
    /// lighting and the shading keep the layout's face count. 1 to 4; 0 or 1 is off (the
    /// default 1). `face_count * subdivision²` must not pass the layouts' limit of 65,536
    /// faces. The paper model ignores it.
    pub subdivision: u32,
    /// With `density_beyond`: a face's far-field cone that may hide an edge (its depths spread
    /// so widely that the spread raises its transmittance by more than this, its transmittance
    /// bends sharply against its neighbours', or triangles cover it in part) is traced again
    /// as the cones of its 2 x 2 sub-faces, and those again where they differ, and the face
    /// gets their mean transmittance. It resolves the edges of locks and the silhouettes of
    /// dense coats that one wide cone blurs, at about twice the far field's cost. 0 = off;
    /// otherwise finite and > 0. Default `IGLOO_DEFAULT_CONE_SPLIT`; a struct of an older
    /// size reads as the default.
    pub cone_split: f32,
}

/// `IglooVisibilityOptions::cone_split`'s default: a cone whose spread of depths raises its
/// transmittance by more than 0.01, or that bends against its neighbours' by 0.6, is split.
pub const IGLOO_DEFAULT_CONE_SPLIT: f32 = 0.01;

/// The `size` values this library accepts, oldest first. A new field appends a new entry.
const KNOWN_SIZES: [usize; 5] = [
    // Before `density_beyond`.
    std::mem::offset_of!(IglooVisibilityOptions, density_beyond),
    // Before `near_segments`.
    std::mem::offset_of!(IglooVisibilityOptions, near_segments),
    // Before `subdivision`.
    std::mem::offset_of!(IglooVisibilityOptions, subdivision),
    // Before `cone_split`.
    std::mem::offset_of!(IglooVisibilityOptions, cone_split),
    size_of::<IglooVisibilityOptions>(),
];

impl Default for IglooVisibilityOptions {
    fn default() -> Self {
        IglooVisibilityOptions {
            size: size_of::<IglooVisibilityOptions>() as u32,
            flags: 0,
            paper_strength: 1.0,
            strand_fraction: 1.0,
            distance_selection: 0.0,
            max_distance: f32::INFINITY,
            far_field: 0.0,
            seed: 0,
            density_beyond: 0.0,
            near_segments: 0,
            subdivision: 1,
            cone_split: IGLOO_DEFAULT_CONE_SPLIT,
        }
    }
}

/// Writes the default options to `*out`: `size = sizeof(IglooVisibilityOptions)`, no flags
/// (calibrated model, exact coverage, surface point, rotated frame), `paper_strength = 1`,
/// `strand_fraction = 1`, `distance_selection = 0` (off), `max_distance = INFINITY`,
/// `far_field = 0` (off), `seed = 0`, `density_beyond = 0` (off), `near_segments = 0` (off),
/// `subdivision = 1` (off), `cone_split = IGLOO_DEFAULT_CONE_SPLIT`.
/// NULL is a no-op. Thread-safe.
///
/// # Safety
/// `out` must be NULL or point to writable storage for one `IglooVisibilityOptions`.
#[no_mangle]
pub unsafe extern "C" fn igloo_visibility_options_default(out: *mut IglooVisibilityOptions) {
    guard((), || {
        if !out.is_null() && out.is_aligned() {
            // SAFETY: non-NULL and aligned; the caller promises it is writable.
            unsafe { out.write(IglooVisibilityOptions::default()) };
        }
    })
}

/// The core's quality for a C `quality` value.
pub(crate) fn quality(quality: u32) -> Result<Quality, Failure> {
    match quality {
        IGLOO_QUALITY_PREVIEW => Ok(Quality::Preview),
        IGLOO_QUALITY_DEFAULT => Ok(Quality::Default),
        IGLOO_QUALITY_FINAL => Ok(Quality::Final),
        _ => Err(Failure::invalid(format!(
            "quality must be IGLOO_QUALITY_PREVIEW (0), IGLOO_QUALITY_DEFAULT (1) or \
             IGLOO_QUALITY_FINAL (2), got {quality}"
        ))),
    }
}

/// The presets' options ([`Options::preset`]) for hair of radius `hair_radius`, in C's terms.
pub(crate) fn preset(hair_radius: f32) -> IglooVisibilityOptions {
    let core = Options::preset(hair_radius);
    IglooVisibilityOptions {
        density_beyond: core.density_beyond.unwrap_or(0.0),
        near_segments: core.near_segments.unwrap_or(0),
        ..IglooVisibilityOptions::default()
    }
}

/// A query's options in the core's terms, and whether the point is a strand point.
pub(crate) struct Query {
    pub(crate) options: Options,
    pub(crate) strand_point: bool,
}

/// Reads the caller's options (NULL = defaults), honouring `size`, and checks every field.
///
/// # Safety
/// `ptr` must be NULL or point to at least `ptr->size` readable bytes whose first field is the
/// `size`.
pub(crate) unsafe fn read(ptr: *const IglooVisibilityOptions) -> Result<Query, Failure> {
    let o = if ptr.is_null() {
        IglooVisibilityOptions::default()
    } else {
        // SAFETY: a `repr(C)` struct of u32s and f32s that begins with its size; the rest is
        // the caller's promise above.
        unsafe {
            read_sized(
                ptr,
                "options",
                &KNOWN_SIZES,
                "set it to sizeof(IglooVisibilityOptions)",
                IglooVisibilityOptions::default(),
            )
        }?
    };
    if o.flags & !KNOWN_FLAGS != 0 {
        return Err(Failure::invalid(format!(
            "options->flags has unknown bits 0x{:x}",
            o.flags & !KNOWN_FLAGS
        )));
    }
    if !(o.paper_strength >= 0.0 && o.paper_strength.is_finite()) {
        return Err(Failure::invalid(format!(
            "options->paper_strength must be finite and >= 0, got {}",
            o.paper_strength
        )));
    }
    let off_or = |x: f32| (x != 0.0).then_some(x);
    let options = Options {
        model: if o.flags & IGLOO_MODEL_PAPER != 0 {
            Model::Paper {
                strength: o.paper_strength,
            }
        } else {
            Model::Calibrated
        },
        coverage: if o.flags & IGLOO_COVERAGE_EVEN != 0 {
            CoverageRule::Even
        } else {
            CoverageRule::Exact
        },
        strand_fraction: o.strand_fraction,
        distance_selection: off_or(o.distance_selection),
        max_distance: o.max_distance,
        far_field: off_or(o.far_field),
        density_beyond: off_or(o.density_beyond),
        near_segments: (o.near_segments != 0).then_some(o.near_segments),
        seed: o.seed,
        rotate_frame: o.flags & IGLOO_FIXED_FRAME == 0,
        occluders_hide_strands: o.flags & IGLOO_COUNT_HIDDEN_STRANDS == 0,
        subdivision: o.subdivision.max(1),
        fine_cones: o.flags & IGLOO_FINE_CONES != 0,
        cone_split: off_or(o.cone_split),
    };
    options.validate()?;
    Ok(Query {
        options,
        strand_point: o.flags & IGLOO_STRAND_POINT != 0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_are_the_core_presets() {
        assert_eq!(
            IGLOO_PRESET_DENSITY_RESOLUTION,
            igloo_core::PRESET_DENSITY_RESOLUTION
        );
        assert_eq!(IGLOO_DEFAULT_CONE_SPLIT, igloo_core::PRESET_CONE_SPLIT);
        for (c, q) in [
            (IGLOO_QUALITY_PREVIEW, Quality::Preview),
            (IGLOO_QUALITY_DEFAULT, Quality::Default),
            (IGLOO_QUALITY_FINAL, Quality::Final),
        ] {
            assert_eq!(quality(c).unwrap(), q);
        }
        assert!(quality(3).is_err());
        // What the C options read back as is the core's preset, for hair and for none.
        for radius in [1.8, 40.0, 0.0, f32::INFINITY] {
            let c = preset(radius);
            // SAFETY: a local struct is readable.
            let read_back = unsafe { read(&c) }.unwrap().options;
            assert_eq!(read_back, Options::preset(radius), "radius {radius}");
        }
    }

    #[test]
    fn defaults_are_the_core_defaults() {
        // SAFETY: NULL means the defaults; a local struct is readable.
        let from_null = unsafe { read(std::ptr::null()) }.unwrap();
        let d = IglooVisibilityOptions::default();
        let from_default = unsafe { read(&d) }.unwrap();
        assert_eq!(from_null.options, Options::default());
        assert_eq!(from_default.options, Options::default());
        assert!(!from_null.strand_point);
    }

    #[test]
    fn sizes_and_flags_are_checked() {
        for size in [0u32, 4, 31, 33, 50, 56, 1 << 20] {
            let o = IglooVisibilityOptions {
                size,
                ..Default::default()
            };
            // SAFETY: `read` rejects the size before reading past the first field.
            assert!(unsafe { read(&o) }.is_err(), "size {size}");
        }
        for (flags, subdivision) in [(1 << 6, 1), (0, 5), (0, u32::MAX)] {
            let o = IglooVisibilityOptions {
                flags,
                subdivision,
                ..Default::default()
            };
            // SAFETY: `o` is readable in full.
            assert!(
                unsafe { read(&o) }.is_err(),
                "flags {flags:#x} subdivision {subdivision}"
            );
        }
        // 0 and 1 are both off; the flag and a subdivision reach the core.
        let o = IglooVisibilityOptions {
            flags: IGLOO_FINE_CONES,
            subdivision: 0,
            ..Default::default()
        };
        // SAFETY: `o` is readable in full.
        assert_eq!(unsafe { read(&o) }.unwrap().options.subdivision, 1);
        let o = IglooVisibilityOptions {
            flags: IGLOO_FINE_CONES,
            subdivision: 3,
            ..Default::default()
        };
        // SAFETY: `o` is readable in full.
        let q = unsafe { read(&o) }.unwrap().options;
        assert_eq!((q.subdivision, q.fine_cones), (3, true));
        // The cone split: 0 is off, a gap reaches the core, the rest is refused.
        for (cone_split, want) in [
            (0.0, Some(None)),
            (0.05, Some(Some(0.05))),
            (
                IGLOO_DEFAULT_CONE_SPLIT,
                Some(Options::default().cone_split),
            ),
            (-0.01, None),
            (f32::NAN, None),
            (f32::INFINITY, None),
        ] {
            let o = IglooVisibilityOptions {
                cone_split,
                ..Default::default()
            };
            // SAFETY: `o` is readable in full.
            let got = unsafe { read(&o) }.ok().map(|q| q.options.cone_split);
            assert_eq!(got, want, "cone_split {cone_split}");
        }
    }

    #[test]
    fn an_older_smaller_struct_gets_defaults_for_the_new_fields() {
        let o = IglooVisibilityOptions {
            size: std::mem::offset_of!(IglooVisibilityOptions, density_beyond) as u32,
            density_beyond: f32::NAN, // beyond the caller's size: never read
            ..Default::default()
        };
        // SAFETY: `o` is readable in full.
        let q = unsafe { read(&o) }.unwrap();
        assert_eq!(q.options.density_beyond, None);
        let o = IglooVisibilityOptions {
            size: std::mem::offset_of!(IglooVisibilityOptions, near_segments) as u32,
            density_beyond: 0.5,
            near_segments: 7, // beyond the caller's size: never read
            ..Default::default()
        };
        // SAFETY: `o` is readable in full.
        let q = unsafe { read(&o) }.unwrap();
        assert_eq!(q.options.density_beyond, Some(0.5));
        assert_eq!(q.options.near_segments, None);
        let o = IglooVisibilityOptions {
            size: std::mem::offset_of!(IglooVisibilityOptions, subdivision) as u32,
            near_segments: 7,
            density_beyond: 0.5,
            subdivision: 99, // beyond the caller's size: never read
            ..Default::default()
        };
        // SAFETY: `o` is readable in full.
        let q = unsafe { read(&o) }.unwrap();
        assert_eq!(q.options.near_segments, Some(7));
        assert_eq!(q.options.subdivision, 1);
        let o = IglooVisibilityOptions {
            size: std::mem::offset_of!(IglooVisibilityOptions, cone_split) as u32,
            subdivision: 2,
            cone_split: f32::NAN, // beyond the caller's size: never read
            ..Default::default()
        };
        // SAFETY: `o` is readable in full.
        let q = unsafe { read(&o) }.unwrap();
        assert_eq!(q.options.subdivision, 2);
        assert_eq!(q.options.cone_split, Options::default().cone_split);
    }
}
