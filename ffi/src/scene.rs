//! `IglooScene`: strands and opaque triangle meshes prepared once (with hierarchies) for many
//! visibility queries.

use crate::boundary::{array, boundary, guard, object, out_ptr, Failure, IglooStatus};
use crate::layout::IglooLayout;
use crate::options::{self, IglooVisibilityOptions};
use crate::visibility::{shading_point, with_workspace, IglooVec3, Outputs};
use glam::Vec3;
use igloo_core::{Limits, Scene, Strands, Triangle};
use std::sync::Arc;

/// The most strand vertices a scene holds (all strands together).
pub const IGLOO_MAX_POINTS: usize = 268435456;
/// The most triangles a scene holds (all meshes together).
pub const IGLOO_MAX_TRIANGLES: usize = 67108864;

/// The value of `strand_id` that names no strand.
pub const IGLOO_NO_STRAND: u32 = u32::MAX;

/// Strands as flat arrays: strand `i` is the polyline through the next `vertex_counts[i]`
/// points of `points` (strands are laid end to end, in order; strand ids are these indices).
/// A view: the library copies what it needs during `igloo_scene_new` and keeps no pointer.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct IglooStrands {
    /// `point_count` vertex positions, world space, finite. At most `IGLOO_MAX_POINTS`.
    pub points: *const IglooVec3,
    /// Number of vertices, the sum of `vertex_counts`.
    pub point_count: usize,
    /// `strand_count` vertex counts, each at least 2.
    pub vertex_counts: *const u32,
    /// Number of strands.
    pub strand_count: usize,
    /// `point_count` diameters (not radii), one per vertex, world units, finite and > 0; a
    /// segment's width is the mean of its two ends. NULL: every vertex has diameter `width`.
    pub widths: *const f32,
    /// The diameter of every vertex when `widths` is NULL (finite and > 0); ignored otherwise.
    pub width: f32,
    /// `strand_count` opacities in [0, 1], one per strand: the fraction of light one crossing
    /// blocks. NULL: every strand has opacity `opacity`.
    pub opacities: *const f32,
    /// The opacity of every strand when `opacities` is NULL (in [0, 1]); ignored otherwise.
    pub opacity: f32,
}

/// An opaque triangle mesh: `index_count / 3` triangles, corners counter-clockwise seen from
/// the front. A view, copied during `igloo_scene_new`.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct IglooMesh {
    /// `vertex_count` vertex positions, world space, finite.
    pub vertices: *const IglooVec3,
    /// Number of vertices, at most `3 * IGLOO_MAX_TRIANGLES`.
    pub vertex_count: usize,
    /// `index_count` indices into `vertices`, three per triangle.
    pub indices: *const u32,
    /// Number of indices, a multiple of 3.
    pub index_count: usize,
    /// Bitwise OR of `IGLOO_MESH_*` flags (0 for none); unknown bits are invalid.
    pub flags: u32,
}

/// Mesh flag: back faces occlude too. Leave it off for closed meshes, whose back faces lie
/// behind their front faces and would count twice; set it for open sheets seen from both
/// sides. A point inside a closed one-sided mesh (every edge shared by two oppositely wound
/// triangles) sees its back faces instead, and is dark. (A flag word rather than a `bool`:
/// any bits a C caller leaves there are checked.)
pub const IGLOO_MESH_TWO_SIDED: u32 = 1;

/// A prepared scene: strands and opaque triangles held once, with bounding volume hierarchies
/// and far-field clusters, answering per-point queries with `igloo_scene_visibility`.
///
/// Opaque. Create with `igloo_scene_new`, release with `igloo_scene_free`. Immutable once
/// built: a `const IglooScene *` may be used by any number of threads at once.
pub struct IglooScene {
    /// Shared with the caches built on it (`igloo_cache_new`).
    pub(crate) inner: Arc<Scene>,
    pub(crate) strand_count: usize,
}

fn limits() -> Limits {
    Limits::default()
}

/// Copies the strands' arrays into the core's form, checking counts before any allocation.
///
/// # Safety
/// The pointers in `s` must be NULL or valid for their counts.
unsafe fn read_strands(s: &IglooStrands) -> Result<Strands, Failure> {
    let max = limits().max_points;
    // SAFETY (these four): the caller's promise; each count is checked first.
    let points = unsafe { array(s.points, s.point_count, "strands->points", max) }?;
    let counts = unsafe {
        array(
            s.vertex_counts,
            s.strand_count,
            "strands->vertex_counts",
            max,
        )
    }?;
    let widths = if s.widths.is_null() {
        vec![s.width; points.len()]
    } else {
        unsafe { array(s.widths, s.point_count, "strands->widths", max) }?.to_vec()
    };
    let opacities = if s.opacities.is_null() {
        vec![s.opacity; counts.len()]
    } else {
        unsafe { array(s.opacities, s.strand_count, "strands->opacities", max) }?.to_vec()
    };
    let strands = Strands {
        points: points.iter().map(|&p| Vec3::from(p)).collect(),
        counts: counts.to_vec(),
        widths,
        opacities,
    };
    strands.validate()?;
    Ok(strands)
}

/// Copies the meshes into triangles, checking every count before allocating.
///
/// # Safety
/// `meshes` and the pointers inside each mesh must be NULL or valid for their counts.
unsafe fn read_meshes(
    meshes: *const IglooMesh,
    mesh_count: usize,
) -> Result<Vec<Triangle>, Failure> {
    let max_tris = limits().max_triangles;
    // SAFETY: the caller's promise; the count is checked first.
    let meshes = unsafe { array(meshes, mesh_count, "meshes", max_tris) }?;
    let mut total = 0usize;
    for (m, mesh) in meshes.iter().enumerate() {
        if mesh.flags & !IGLOO_MESH_TWO_SIDED != 0 {
            return Err(Failure::invalid(format!(
                "meshes[{m}].flags has unknown bits 0x{:x}",
                mesh.flags & !IGLOO_MESH_TWO_SIDED
            )));
        }
        if mesh.index_count % 3 != 0 {
            return Err(Failure::invalid(format!(
                "meshes[{m}].index_count {} is not a multiple of 3",
                mesh.index_count
            )));
        }
        total = total.saturating_add(mesh.index_count / 3);
        if total > max_tris {
            return Err(Failure::invalid(format!(
                "the meshes hold more than the limit of {max_tris} triangles"
            )));
        }
    }
    let mut triangles = Vec::with_capacity(total);
    for (m, mesh) in meshes.iter().enumerate() {
        // SAFETY (both): the caller's promise; counts are checked first.
        let vertices = unsafe {
            array(
                mesh.vertices,
                mesh.vertex_count,
                &format!("meshes[{m}].vertices"),
                3 * max_tris,
            )
        }?;
        let indices = unsafe {
            array(
                mesh.indices,
                mesh.index_count,
                &format!("meshes[{m}].indices"),
                3 * max_tris,
            )
        }?;
        for (t, tri) in indices.chunks_exact(3).enumerate() {
            let mut v = [Vec3::ZERO; 3];
            for (corner, &i) in v.iter_mut().zip(tri) {
                *corner = match vertices.get(i as usize) {
                    Some(&p) => p.into(),
                    None => {
                        return Err(Failure::invalid(format!(
                            "meshes[{m}] triangle {t}: index {i} is out of range for {} vertices",
                            vertices.len()
                        )))
                    }
                };
            }
            triangles.push(Triangle {
                v,
                two_sided: mesh.flags & IGLOO_MESH_TWO_SIDED != 0,
            });
        }
    }
    Ok(triangles)
}

/// Prepares a scene from strands and opaque triangle meshes, for many queries with
/// `igloo_scene_visibility`. Building takes time roughly linear in the number of segments and
/// triangles; do it once per frame (or once), not per point.
///
/// `strands` may be NULL (no strands); `meshes` is `mesh_count` meshes (NULL with 0 is none).
/// Everything is copied: the caller may free its arrays once this returns. On `IGLOO_OK`,
/// `*out_scene` receives a new scene that the caller owns and releases with `igloo_scene_free`;
/// on failure it is left untouched.
///
/// Returns `IGLOO_ERROR_NULL_POINTER` for a NULL `out_scene` or a NULL array with a count
/// above 0; `IGLOO_ERROR_INVALID_ARGUMENT` for NaN or infinite coordinates, widths not > 0,
/// opacities outside [0, 1], a strand of fewer than 2 vertices, vertex counts that do not sum
/// to `point_count`, an index out of range, an `index_count` not a multiple of 3, unknown mesh
/// flags, or a count
/// above its limit (`SIZE_MAX` included); `IGLOO_ERROR_PANIC` on an internal bug.
/// Thread-safe.
///
/// # Safety
/// `strands` must be NULL or point to an `IglooStrands` whose arrays are valid for their
/// counts; likewise `meshes` for `mesh_count` meshes; `out_scene` must be NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn igloo_scene_new(
    strands: *const IglooStrands,
    meshes: *const IglooMesh,
    mesh_count: usize,
    out_scene: *mut *mut IglooScene,
) -> IglooStatus {
    boundary(|| {
        let out = out_ptr(out_scene, "out_scene")?;
        let strands = if strands.is_null() {
            Strands::default()
        } else {
            // SAFETY (both): the caller's promises above.
            unsafe { read_strands(object(strands, "strands")?) }?
        };
        let triangles = unsafe { read_meshes(meshes, mesh_count) }?;
        let strand_count = strands.len();
        let scene = Box::new(IglooScene {
            inner: Arc::new(Scene::with_limits(strands, triangles, limits())?),
            strand_count,
        });
        // SAFETY: checked non-NULL and aligned; the caller promises it is writable.
        unsafe { out.write(Box::into_raw(scene)) };
        Ok(())
    })
}

/// Per-face visibility at one shading point in a prepared scene: as `igloo_visibility`, but
/// from the scene's strands and triangles, through its hierarchies (and, with
/// `options->far_field > 0`, far-field clusters). With `far_field = 0` the result equals the
/// brute force over the same segments and triangles.
///
/// - `point`, `normal`, `options`, `out_visibility`, `out_directions`, `out_len`: as for
///   `igloo_visibility` (the same frames, units, order and rules).
/// - `strand_id`: with `IGLOO_STRAND_POINT`, the index of the strand the point lies on (its
///   own segments are then ignored), or `IGLOO_NO_STRAND` (`UINT32_MAX`, `(uint32_t)-1`) for a
///   point on no scene strand. A surface point must pass `IGLOO_NO_STRAND`.
///
/// Returns `IGLOO_ERROR_NULL_POINTER` for a NULL `scene` or `layout`, or a NULL
/// `out_visibility` with `out_len` above 0; `IGLOO_ERROR_INVALID_ARGUMENT` for NaN or infinite
/// coordinates, a non-unit normal, bad options, a `strand_id` out of range (or given for a
/// surface point), or `out_len` above its limit; `IGLOO_ERROR_BUFFER_TOO_SMALL` when
/// `out_len < face_count * hemispheres`; `IGLOO_ERROR_PANIC` on an internal bug. Outputs are
/// written only on `IGLOO_OK`.
///
/// Thread-safe: any number of threads may query one scene and one layout at once; results do
/// not depend on the thread or on earlier calls.
///
/// # Safety
/// `scene` and `layout` must be NULL or live; `options` NULL or a readable options struct of
/// its `size`; `out_visibility` and `out_directions` NULL or `out_len` writable elements.
#[no_mangle]
pub unsafe extern "C" fn igloo_scene_visibility(
    scene: *const IglooScene,
    layout: *const IglooLayout,
    point: IglooVec3,
    normal: IglooVec3,
    strand_id: u32,
    options: *const IglooVisibilityOptions,
    out_visibility: *mut f32,
    out_directions: *mut IglooVec3,
    out_len: usize,
) -> IglooStatus {
    boundary(|| {
        // SAFETY (these three): the caller's promises above.
        let scene = unsafe { object(scene, "scene") }?;
        let layout = &unsafe { object(layout, "layout") }?.inner;
        let query = unsafe { options::read(options) }?;
        let strand = match strand_id {
            IGLOO_NO_STRAND => None,
            _ if !query.strand_point => {
                return Err(Failure::invalid(format!(
                    "strand_id {strand_id} given for a surface point (pass IGLOO_NO_STRAND, or \
                     set IGLOO_STRAND_POINT)"
                )))
            }
            s if s as usize >= scene.strand_count => {
                return Err(Failure::invalid(format!(
                    "strand_id {s} is out of range: the scene has {} strands",
                    scene.strand_count
                )))
            }
            s => Some(s),
        };
        let p = shading_point(point, normal, query.strand_point, strand)?;
        let need = layout.face_count() * p.hemispheres();
        let out = Outputs::check(out_visibility, out_directions, out_len, need)?;
        let mut values = vec![0.0f32; need];
        with_workspace(|ws| {
            scene
                .inner
                .visibility(layout, p, &query.options, ws, &mut values)
        })?;
        // SAFETY: the caller promises `out_len >= need` writable elements in each buffer.
        unsafe { out.write(&values, layout, p, &query.options) };
        Ok(())
    })
}

/// Adds to `scene` a density grid of its strands, for the far field of
/// `IglooVisibilityOptions::density_beyond`: `resolution` voxels along the longest side of the
/// strands' bounds (2 to 512; 128 takes about 18 MB for 10,000 strands of 32 segments), with a
/// coarser copy at every halving. Replaces any grid the scene had.
///
/// Not thread-safe: call it before the scene is shared, as it changes the scene; and before any
/// cache is built on it (the caches keep the scene as it was).
///
/// Returns `IGLOO_OK`, `IGLOO_ERROR_NULL_POINTER` (`scene`), or `IGLOO_ERROR_INVALID_ARGUMENT`
/// (`resolution` out of range, or a cache built on the scene still alive).
///
/// # Safety
/// `scene` must be NULL or a live scene that no other thread is using.
#[no_mangle]
pub unsafe extern "C" fn igloo_scene_add_density(
    scene: *mut IglooScene,
    resolution: u32,
) -> IglooStatus {
    boundary(|| {
        if scene.is_null() {
            return Err(Failure::null("scene is NULL"));
        }
        if !(2..=igloo_core::density::MAX_RESOLUTION).contains(&resolution) {
            return Err(Failure::invalid(format!(
                "resolution must be in 2..={}, got {resolution}",
                igloo_core::density::MAX_RESOLUTION
            )));
        }
        if !scene.is_aligned() {
            return Err(Failure::invalid("scene is not aligned"));
        }
        // SAFETY: non-NULL and aligned; the caller promises a live scene used by no other thread.
        let scene = unsafe { &mut *scene };
        Arc::get_mut(&mut scene.inner)
            .ok_or_else(|| {
                Failure::invalid(
                    "the scene is in use by a cache: add the density before igloo_cache_new",
                )
            })?
            .build_density(resolution);
        Ok(())
    })
}

/// Writes a quality preset's options for `scene` to `*out_options`, and its faces per
/// hemisphere (for `igloo_layout_new`) to `*out_faces` unless that is NULL. `quality` is
/// `IGLOO_QUALITY_PREVIEW` (64 faces), `IGLOO_QUALITY_DEFAULT` (256) or `IGLOO_QUALITY_FINAL`
/// (1,024); all three use the density far field from 0.1 / 1.8 of the hair's radius (half the
/// diagonal of its bounding box) on, with at most 64 segments projected one by one per point.
/// These are the render host's defaults and `--quality` presets, measured against Embree in
/// docs/accuracy.md. The scene must have a density grid (`igloo_scene_add_density`, with
/// `IGLOO_PRESET_DENSITY_RESOLUTION`); a scene without strands gets the exact options of
/// `igloo_visibility_options_default`, as it has nothing to aggregate. Change any field
/// afterwards (flags such as `IGLOO_STRAND_POINT` are per point).
///
/// Returns `IGLOO_OK`; `IGLOO_ERROR_NULL_POINTER` (`scene` or `out_options`);
/// `IGLOO_ERROR_INVALID_ARGUMENT` for an unknown `quality`, or a scene with strands but no
/// density grid. Outputs are written only on `IGLOO_OK`. Thread-safe.
///
/// # Safety
/// `scene` must be NULL or live; `out_options` NULL or writable storage for one
/// `IglooVisibilityOptions`; `out_faces` NULL or writable storage for one `uint32_t`.
#[no_mangle]
pub unsafe extern "C" fn igloo_visibility_options_preset(
    scene: *const IglooScene,
    quality: u32,
    out_options: *mut IglooVisibilityOptions,
    out_faces: *mut u32,
) -> IglooStatus {
    boundary(|| {
        // SAFETY: the caller promises `scene` is NULL or live.
        let scene = unsafe { object(scene, "scene") }?;
        let out = out_ptr(out_options, "out_options")?;
        if !out_faces.is_null() && !out_faces.is_aligned() {
            return Err(Failure::invalid("out_faces is not aligned"));
        }
        let quality = options::quality(quality)?;
        let radius = scene.inner.hair_radius();
        let preset = options::preset(radius);
        if preset.density_beyond > 0.0 && scene.inner.density().is_none() {
            return Err(Failure::invalid(
                "the presets use a density grid: call igloo_scene_add_density(scene, \
                 IGLOO_PRESET_DENSITY_RESOLUTION) first",
            ));
        }
        // SAFETY: both checked non-NULL (or skipped) and aligned; the caller promises they are
        // writable.
        unsafe {
            out.write(preset);
            if !out_faces.is_null() {
                out_faces.write(quality.faces());
            }
        }
        Ok(())
    })
}

/// Number of strand segments in `scene` (0 for NULL). Thread-safe.
///
/// # Safety
/// `scene` must be NULL or live.
#[no_mangle]
pub unsafe extern "C" fn igloo_scene_segment_count(scene: *const IglooScene) -> usize {
    guard(0, || {
        // SAFETY: the caller promises `scene` is NULL or live.
        unsafe { object(scene, "scene") }.map_or(0, |s| s.inner.segment_count())
    })
}

/// Number of triangles in `scene` (0 for NULL). Thread-safe.
///
/// # Safety
/// `scene` must be NULL or live.
#[no_mangle]
pub unsafe extern "C" fn igloo_scene_triangle_count(scene: *const IglooScene) -> usize {
    guard(0, || {
        // SAFETY: the caller promises `scene` is NULL or live.
        unsafe { object(scene, "scene") }.map_or(0, |s| s.inner.triangle_count())
    })
}

/// Releases a scene. NULL is a no-op. The scene must not be in use by another thread, and must
/// not be used again.
///
/// # Safety
/// `scene` must be NULL or a scene from `igloo_scene_new` not yet freed.
#[no_mangle]
pub unsafe extern "C" fn igloo_scene_free(scene: *mut IglooScene) {
    guard((), || {
        if !scene.is_null() {
            // SAFETY: the caller promises this is a live scene from `Box::into_raw`.
            drop(unsafe { Box::from_raw(scene) });
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_limits_are_the_core_limits() {
        assert_eq!(IGLOO_MAX_POINTS, Limits::default().max_points);
        assert_eq!(IGLOO_MAX_TRIANGLES, Limits::default().max_triangles);
        assert_eq!(IGLOO_NO_STRAND, u32::MAX);
    }
}
