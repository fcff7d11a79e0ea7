//! `IglooCache`: lit visibility computed once at records along each strand (or on a lattice
//! among them) and on each triangle, and read by every sample near them (many samples per pixel at about the cost of
//! one).

use crate::boundary::{
    array, boundary, guard, object, out_ptr, read_sized, with_local, Failure, IglooStatus,
};
use crate::layout::IglooLayout;
use crate::lighting::{unit, IglooLighting};
use crate::options::{self, IglooVisibilityOptions};
use crate::scene::IglooScene;
use crate::shade::{finite_radiance, read_material, with_material, IglooMaterial};
use crate::visibility::IglooVec3;
use glam::Vec3;
use igloo_core::{Cache, CacheOptions, CacheScratch, StrandSample, SurfaceSample};
use std::cell::RefCell;
use std::mem::size_of;

/// How a cache places and keeps its records. Fill with `igloo_cache_options_default`, then
/// change what you need.
///
/// `size` must be `sizeof(IglooCacheOptions)` as your header declares it: later versions of
/// the library append fields, and read an older struct with the defaults for the fields it
/// lacks.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IglooCacheOptions {
    /// `sizeof(IglooCacheOptions)`.
    pub size: u32,
    /// At most this many bins per ring of faces in a strand record (1 or more; default 8):
    /// what a strand sample's material is evaluated over, each bin as one direction. A
    /// record's rings lie about the tangent of its own strand point, not the sample's, so
    /// every lobe wants more than 1.
    pub azimuth_bins: u32,
    /// Halvings of the spacing a surface sample may refine to (0 to 8; default 2): where the
    /// three records around it differ by more than `contrast`, it reads a lattice of half the
    /// spacing, and so on. A strand sample refines likewise only in its strand's last
    /// interval, before the tip, where the two records around it differ by more than
    /// `contrast`.
    pub refine: u32,
    /// The records' memory budget in bytes (default 1 GiB). Past it, records are computed
    /// for the sample that needs them and not kept: slower, and the same results.
    pub max_bytes: u64,
    /// The difference between a surface sample's records, as a fraction of the brightest, past
    /// which it refines (0 or more; default 0.2).
    pub contrast: f32,
    /// The difference between the 8 lattice records around a strand sample, as a fraction of
    /// the brightest, past which it reads records along its own strand instead (0 or more;
    /// default 0: always along the strand, never the lattice; infinity: always the lattice).
    /// The lattice's records are shared by every strand near them (several times faster on
    /// fur and sparse hair a few pixels a strand), but at the surface of dense hair the light
    /// falls off within a few strands' widths and a neighbour's record is not the sample's.
    pub strand_contrast: f32,
    /// Surface records are computed on an igloo of this many times the layout's faces (1 to
    /// 16, the product at most 65,536; default 4). A query per sample's discretization changes
    /// from one sample to the next and averages out over a pixel's samples; a record's is
    /// shared by every sample that reads it, so a finer igloo there takes the ground's error
    /// down to a query per sample's, or below, for little time (a surface record is cheap and
    /// serves many samples). 1: the layout's own faces. Absent from a struct of the older
    /// size (32 bytes, before this field): the default.
    pub surface_face_factor: u32,
}

/// What a cache holds and how often it was asked (`igloo_cache_stats`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct IglooCacheStats {
    /// Records kept.
    pub records: u64,
    /// Their memory in bytes.
    pub bytes: u64,
    /// Record reads by samples (a strand sample reads 1, or 9 with a finite `strand_contrast`
    /// above 0; a surface sample 3, and 3 more per refinement).
    pub lookups: u64,
    /// Records computed, kept or (past the budget) not.
    pub computed: u64,
    /// Records computed past the budget and not kept.
    pub dropped: u64,
}

/// A cache of lit visibility over one scene, layout, lighting and set of visibility options.
///
/// Strand records lie along each strand, spaced evenly by arc length; a strand sample reads
/// one of the two around it, picked with its weight by a hash of the sample (`segment`, `u`),
/// so that a pixel's samples blend them. With `strand_contrast` above 0 they lie first on a
/// world-space lattice, each at the strand point nearest its vertex, and a sample reads one
/// corner of its lattice cell, picked by the corner's trilinear weight, unless the cell's 8
/// records differ by more than `strand_contrast`. Either way it evaluates its material toward
/// the eye, about its own tangent, over the record's bins of faces. Surface records lie on each triangle's barycentric lattice; a
/// surface sample interpolates the three records of its lattice cell. The spacing is the
/// caller's, per sample (typically a few times the pixel's footprint at the sample's
/// distance), rounded down to a power of two. A record depends only on where it lies, never
/// on which sample asked first, so results are the same for any thread count and call order,
/// bit for bit.
///
/// Opaque. Create with `igloo_cache_new`, release with `igloo_cache_free`. Thread-safe: any
/// number of threads may query one cache at once (records are filled as they are first
/// needed, under a lock per shard of the map).
pub struct IglooCache {
    inner: Cache,
}

/// The `size` values this library accepts, oldest first. A new field appends a new entry.
const KNOWN_SIZES: [usize; 2] = [
    std::mem::offset_of!(IglooCacheOptions, surface_face_factor),
    size_of::<IglooCacheOptions>(),
];

impl Default for IglooCacheOptions {
    fn default() -> Self {
        let d = CacheOptions::default();
        IglooCacheOptions {
            size: size_of::<IglooCacheOptions>() as u32,
            azimuth_bins: d.azimuth_bins,
            refine: d.refine,
            max_bytes: d.max_bytes as u64,
            contrast: d.contrast,
            strand_contrast: d.strand_contrast,
            surface_face_factor: d.surface_face_factor,
        }
    }
}

/// Writes the default cache options to `*out`, `size = sizeof(IglooCacheOptions)` (nothing
/// for NULL).
///
/// # Safety
/// `out` must be NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn igloo_cache_options_default(out: *mut IglooCacheOptions) {
    guard((), || {
        if let Ok(out) = out_ptr(out, "out") {
            // SAFETY: non-NULL and aligned; the caller promises it is writable.
            unsafe { out.write(IglooCacheOptions::default()) };
        }
    })
}

/// Builds a cache over `scene`, lit by `lighting`, with the layout and visibility `options`
/// (NULL: the defaults) of the per-sample queries it replaces, and `cache_options` (NULL: the
/// defaults). The cache shares the scene (which then takes no more density grids; it lives on
/// until the cache is freed, even if `igloo_scene_free` comes first) and copies the layout and
/// the lighting: they may be changed or freed afterwards without changing the cache.
///
/// On `IGLOO_OK`, `*out_cache` receives a new cache that the caller owns and releases with
/// `igloo_cache_free`; on failure it is left untouched.
///
/// Returns `IGLOO_ERROR_NULL_POINTER` for a NULL `scene`, `layout`, `lighting` or
/// `out_cache`; `IGLOO_ERROR_INVALID_ARGUMENT` for bad options (`IGLOO_STRAND_POINT` set:
/// the cache knows which samples are strands), a `cache_options->size` this library does not
/// know, `azimuth_bins` 0, `refine` above 8, a negative or NaN `contrast` or
/// `strand_contrast`, a `surface_face_factor` of 0, above 16 or whose product with the
/// layout's faces is above 65,536, or a `density_beyond` on a scene without a density grid;
/// `IGLOO_ERROR_PANIC` on an internal bug. Thread-safe.
///
/// # Safety
/// `scene`, `layout` and `lighting` must be NULL or live; `options` NULL or a readable options
/// struct of its `size`; `cache_options` NULL or a readable cache options struct of its `size`;
/// `out_cache` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn igloo_cache_new(
    scene: *const IglooScene,
    layout: *const IglooLayout,
    lighting: *const IglooLighting,
    options: *const IglooVisibilityOptions,
    cache_options: *const IglooCacheOptions,
    out_cache: *mut *mut IglooCache,
) -> IglooStatus {
    boundary(|| {
        // SAFETY (these five): the caller's promises above.
        let scene = unsafe { object(scene, "scene") }?;
        let layout = &unsafe { object(layout, "layout") }?.inner;
        let c_lighting = unsafe { object(lighting, "lighting") }?;
        let lighting = &c_lighting.inner;
        let query = unsafe { options::read(options) }?;
        let mut config = if cache_options.is_null() {
            CacheOptions::default()
        } else {
            // SAFETY: a `repr(C)` struct of plain numbers that begins with its size.
            let c = unsafe {
                read_sized(
                    cache_options,
                    "cache_options",
                    &KNOWN_SIZES,
                    "set it to sizeof(IglooCacheOptions), or fill the struct with \
                     igloo_cache_options_default",
                    IglooCacheOptions::default(),
                )
            }?;
            CacheOptions {
                azimuth_bins: c.azimuth_bins,
                max_bytes: usize::try_from(c.max_bytes).unwrap_or(usize::MAX),
                contrast: c.contrast,
                refine: c.refine,
                strand_contrast: c.strand_contrast,
                surface_face_factor: c.surface_face_factor,
                ..CacheOptions::default()
            }
        };
        config.hair_forward = c_lighting.hair_forward;
        let out = out_ptr(out_cache, "out_cache")?;
        if query.strand_point {
            return Err(Failure::invalid(
                "options->flags has IGLOO_STRAND_POINT: a cache takes strand and surface \
                 samples through their own calls; leave the flag off",
            ));
        }
        if query.options.density_beyond.is_some() && scene.inner.density().is_none() {
            return Err(Failure::invalid(
                "options->density_beyond needs a scene with a density grid \
                 (igloo_scene_add_density)",
            ));
        }
        let inner = Cache::new(
            scene.inner.clone(),
            layout.clone(),
            lighting.clone(),
            query.options,
            config,
        )?;
        let cache = Box::new(IglooCache { inner });
        // SAFETY: checked non-NULL and aligned; the caller promises it is writable.
        unsafe { out.write(Box::into_raw(cache)) };
        Ok(())
    })
}

thread_local! {
    static SCRATCH: RefCell<CacheScratch> = RefCell::new(CacheScratch::default());
}

/// Runs `f` with this thread's cache scratch.
fn with_scratch<T>(f: impl FnOnce(&mut CacheScratch) -> T) -> T {
    with_local(&SCRATCH, f)
}

/// The radiance a strand sample sends toward the eye, from the cache: from one of the two
/// records along its strand that it lies between, picked by a hash of the sample with the
/// weight of where it lies (over a pixel's samples the two blend).
///
/// - `segment`: the segment the sample lies on, numbered across the scene's strands in the
///   order given to `igloo_scene_new` (strand 0's segments root to tip, then strand 1's; a
///   strand of `n` vertices has `n - 1`). Below `igloo_scene_segment_count`.
/// - `u`: where along it, from 0 at its first vertex to 1 at its second (clamped to [0, 1]).
/// - `spacing`: the record spacing wanted here, world units, finite and > 0 (rounded down to a
///   power of two); for a camera, a few times the pixel's footprint at the sample's distance.
/// - `material`: the strand's material (the fiber or Kajiya-Kay, see `IglooMaterial`).
/// - `view`: world-space unit vector from the sample toward the eye.
/// - `*out_radiance`: on `IGLOO_OK`, the outgoing radiance, linear RGB.
///
/// Returns `IGLOO_ERROR_NULL_POINTER` for a NULL `cache`, `material` or `out_radiance`;
/// `IGLOO_ERROR_INVALID_ARGUMENT` for a segment out of range, a NaN `u`, a bad spacing, a bad
/// material, a non-unit view, or a result that is not finite (radiance so large that the sum
/// overflows); `IGLOO_ERROR_PANIC` on an internal bug.
///
/// Thread-safe; the result depends only on the arguments and the cache's inputs, bit for bit.
///
/// # Safety
/// `cache` must be NULL or live; `material` NULL or a readable `IglooMaterial` of its `size`;
/// `out_radiance` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn igloo_cache_shade_strand(
    cache: *const IglooCache,
    segment: u32,
    u: f32,
    spacing: f32,
    material: *const IglooMaterial,
    view: IglooVec3,
    out_radiance: *mut IglooVec3,
) -> IglooStatus {
    boundary(|| {
        // SAFETY (both): the caller's promises above.
        let cache = &unsafe { object(cache, "cache") }?.inner;
        let material = unsafe { read_material(material) }?;
        let out = out_ptr(out_radiance, "out_radiance")?;
        let view = unit("view", view)?;
        let sample = StrandSample {
            segment,
            u,
            spacing,
        };
        let radiance = with_material(&material, |m| {
            with_scratch(|s| cache.shade_strand(&sample, m, view, s))
        })??;
        let radiance = finite_radiance(radiance)?;
        // SAFETY: checked non-NULL and aligned; the caller promises it is writable.
        unsafe { out.write(radiance.into()) };
        Ok(())
    })
}

/// One bin of a strand sample's light (`igloo_cache_strand_light`): a run of adjacent faces
/// of one ring, as one direction.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct IglooLightBin {
    /// World-space unit direction from the sample towards the light, the bin's centre.
    pub direction: IglooVec3,
    /// The bin's solid angle, steradians.
    pub solid_angle: f32,
    /// The mean radiance arriving through the bin, its visibility folded in, linear RGB.
    pub radiance: IglooVec3,
}

/// The number of bins `igloo_cache_strand_light` writes (the same for every sample), into
/// `*out_len`.
///
/// Returns `IGLOO_ERROR_NULL_POINTER` for a NULL `cache` or `out_len`. Thread-safe.
///
/// # Safety
/// `cache` must be NULL or live; `out_len` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn igloo_cache_strand_light_len(
    cache: *const IglooCache,
    out_len: *mut usize,
) -> IglooStatus {
    boundary(|| {
        // SAFETY: the caller's promise above.
        let cache = &unsafe { object(cache, "cache") }?.inner;
        let out = out_ptr(out_len, "out_len")?;
        // SAFETY: checked non-NULL and aligned; the caller promises it is writable.
        unsafe { out.write(cache.strand_light_len()) };
        Ok(())
    })
}

/// The light arriving at a strand sample, from the cache, for hosts that shade strands with
/// their own BSDF: the bins of the record the sample reads (as `igloo_cache_shade_strand`
/// would), each a direction, a solid angle and the mean radiance through it. A host's
/// outgoing radiance is the sum over bins of `f(direction, view) * radiance * solid_angle`,
/// with `f` its scattering function and cosine term; `igloo_cache_shade_strand` is that sum
/// for the fiber and Kajiya-Kay.
///
/// - `segment`, `u`, `spacing`: as for `igloo_cache_shade_strand`.
/// - `out_bins`, `out_len`: an array of `out_len` bins; `igloo_cache_strand_light_len` says how
///   many are written (`out_len` may be more).
///
/// Returns `IGLOO_ERROR_NULL_POINTER` for a NULL `cache`, or a NULL `out_bins` with `out_len`
/// above 0; `IGLOO_ERROR_BUFFER_TOO_SMALL` for an `out_len` below the bin count;
/// `IGLOO_ERROR_INVALID_ARGUMENT` for a segment out of range, a NaN `u`, a bad spacing, a
/// misaligned `out_bins` or light that is not finite; `IGLOO_ERROR_PANIC` on an internal bug.
/// The bins are written only on `IGLOO_OK`.
///
/// Thread-safe; the result depends only on the arguments and the cache's inputs, bit for bit.
///
/// # Safety
/// `cache` must be NULL or live; `out_bins` NULL or `out_len` writable bins.
#[no_mangle]
pub unsafe extern "C" fn igloo_cache_strand_light(
    cache: *const IglooCache,
    segment: u32,
    u: f32,
    spacing: f32,
    out_bins: *mut IglooLightBin,
    out_len: usize,
) -> IglooStatus {
    boundary(|| {
        // SAFETY: the caller's promise above.
        let cache = &unsafe { object(cache, "cache") }?.inner;
        let need = cache.strand_light_len();
        if out_len > 0 && out_bins.is_null() {
            return Err(Failure::null(format!(
                "out_bins is NULL but out_len is {out_len}"
            )));
        }
        if out_len < need {
            return Err(Failure::buffer_too_small(need, out_len));
        }
        let out = out_ptr(out_bins, "out_bins")?;
        let sample = StrandSample {
            segment,
            u,
            spacing,
        };
        with_scratch(|s| {
            let (faces, light) = cache.strand_light(&sample, s)?;
            let bins: Vec<IglooLightBin> = faces
                .iter()
                .zip(light)
                .map(|(f, &l)| {
                    Ok(IglooLightBin {
                        direction: f.direction.into(),
                        solid_angle: f.solid_angle,
                        radiance: finite_radiance(l)?.into(),
                    })
                })
                .collect::<Result<_, Failure>>()?;
            // SAFETY: checked non-NULL and aligned, at least `need` long by the caller's
            // promise; `bins` holds `need` values and does not overlap it.
            unsafe { std::ptr::copy_nonoverlapping(bins.as_ptr(), out, bins.len()) };
            Ok(())
        })
    })
}

/// The irradiance at a surface sample, from the cache: per colour channel, the cosine-weighted
/// light its shading normal receives through the visible faces (a Lambert surface of albedo
/// `a` sends `a * E / pi`).
///
/// - `triangle`: the caller's id of the triangle the sample lies on; samples with the same id
///   must give the same corners.
/// - `corners`: its three corners, world space (a readable array of 3).
/// - `point`: the sample, on the triangle (it is projected onto it).
/// - `normal`: its unit shading normal, on the side being shaded (which side of the triangle
///   that is comes from its sign against the triangle's winding).
/// - `spacing`: as for `igloo_cache_shade_strand` (for a camera, the pixel's footprint or a few).
/// - `*out_irradiance`: on `IGLOO_OK`, the irradiance, linear RGB.
///
/// Returns `IGLOO_ERROR_NULL_POINTER` for a NULL `cache`, `corners` or `out_irradiance`;
/// `IGLOO_ERROR_INVALID_ARGUMENT` for NaN or infinite coordinates, a degenerate triangle, a
/// non-unit normal, a bad spacing or a result that is not finite; `IGLOO_ERROR_PANIC` on an
/// internal bug.
///
/// Thread-safe; the result depends only on the arguments and the cache's inputs, bit for bit.
///
/// # Safety
/// `cache` must be NULL or live; `corners` NULL or 3 readable vectors; `out_irradiance` NULL
/// or writable.
#[no_mangle]
pub unsafe extern "C" fn igloo_cache_irradiance(
    cache: *const IglooCache,
    triangle: u64,
    corners: *const IglooVec3,
    point: IglooVec3,
    normal: IglooVec3,
    spacing: f32,
    out_irradiance: *mut IglooVec3,
) -> IglooStatus {
    boundary(|| {
        // SAFETY (both): the caller's promises above.
        let cache = &unsafe { object(cache, "cache") }?.inner;
        let corners = unsafe { array(corners, 3, "corners", 3) }?;
        let out = out_ptr(out_irradiance, "out_irradiance")?;
        let corners = [corners[0], corners[1], corners[2]].map(Vec3::from);
        if !corners.iter().all(|c| c.is_finite()) {
            return Err(Failure::invalid("corners: NaN or infinite coordinates"));
        }
        let sample = SurfaceSample {
            triangle,
            corners,
            point: Vec3::from(point),
            normal: unit("normal", normal)?,
            spacing,
        };
        let e = finite_radiance(with_scratch(|s| cache.irradiance(&sample, s))?)?;
        // SAFETY: checked non-NULL and aligned; the caller promises it is writable.
        unsafe { out.write(e.into()) };
        Ok(())
    })
}

/// What `cache` holds now and how often it was asked, into `*out_stats`.
///
/// Returns `IGLOO_ERROR_NULL_POINTER` for a NULL `cache` or `out_stats`. Thread-safe (counts
/// taken while other threads query are each a recent value).
///
/// # Safety
/// `cache` must be NULL or live; `out_stats` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn igloo_cache_stats(
    cache: *const IglooCache,
    out_stats: *mut IglooCacheStats,
) -> IglooStatus {
    boundary(|| {
        // SAFETY: the caller's promise above.
        let cache = &unsafe { object(cache, "cache") }?.inner;
        let out = out_ptr(out_stats, "out_stats")?;
        let s = cache.stats();
        let stats = IglooCacheStats {
            records: s.records as u64,
            bytes: s.bytes as u64,
            lookups: s.lookups,
            computed: s.computed,
            dropped: s.dropped,
        };
        // SAFETY: checked non-NULL and aligned; the caller promises it is writable.
        unsafe { out.write(stats) };
        Ok(())
    })
}

/// Releases a cache (NULL is a no-op). The scene it shared stays the caller's.
///
/// # Safety
/// `cache` must be NULL or a cache from `igloo_cache_new` not yet freed, that no other thread
/// is using.
#[no_mangle]
pub unsafe extern "C" fn igloo_cache_free(cache: *mut IglooCache) {
    guard((), || {
        if !cache.is_null() {
            // SAFETY: the caller promises it came from `igloo_cache_new` and is not in use.
            drop(unsafe { Box::from_raw(cache) });
        }
    })
}
