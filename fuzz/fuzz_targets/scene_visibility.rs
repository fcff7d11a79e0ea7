//! `igloo_scene_new`, `igloo_scene_add_density` and `igloo_scene_visibility` with arguments
//! decoded from arbitrary bytes: strands whose vertex counts are 0, 1, many or do not add up,
//! per-vertex widths and per-strand opacities or their defaults (any floats), meshes with
//! out-of-range indices, index counts that are not multiples of 3 and unknown flags, counts that
//! lie (above every limit, or with a NULL pointer), then queries with any point, normal,
//! `strand_id` and options.
//!
//! Checked: the status and message contract of every call; the scene's segment and triangle
//! counts; nothing written on failure, only the `need` values on success (visibility in
//! [0, 1], unit directions); the same query gives the same bits twice; and with the far field
//! off the scene agrees with the core's reference path, `igloo::visibility_brute_force`, over
//! the same segments (with their strand ids) and triangles (the header: "With `far_field = 0`
//! the result equals the brute force").
#![no_main]

use igloo_fuzz::igloo_ffi::*;
use igloo_fuzz::*;
use libfuzzer_sys::fuzz_target;

/// The strands' arrays, owned, and how `IglooStrands` points at them.
#[derive(Debug)]
struct StrandData {
    points: Vec<IglooVec3>,
    counts: Vec<u32>,
    widths: Option<Vec<f32>>,
    opacities: Option<Vec<f32>>,
    width: f32,
    opacity: f32,
    /// Replace one count by an impossible one (above the limit), with a short array.
    lie: Option<(u8, usize)>,
}

impl StrandData {
    fn decode(input: &mut Input) -> StrandData {
        let strands = input.below(12) as usize;
        let counts: Vec<u32> = (0..strands)
            .map(|_| match input.u8() % 32 {
                0 => [0, 1, u32::MAX, 1 << 28][input.below(4) as usize],
                _ => 2 + input.below(6),
            })
            .collect();
        let total: u64 = counts.iter().map(|&c| u64::from(c)).sum();
        let mut points = if total <= 128 { total as usize } else { 8 };
        // Now and then a point count that does not match the vertex counts.
        if input.u8() % 16 == 0 {
            points = input.below(16) as usize;
        }
        // Strands in a small box (the scene is small; queries look into it).
        let points: Vec<IglooVec3> = (0..points).map(|_| input.point()).collect();
        let widths = (input.u8() % 4 == 0).then(|| {
            (0..points.len())
                .map(|_| input.float_in(1e-4, 0.2))
                .collect()
        });
        let opacities = (input.u8() % 4 == 0).then(|| {
            (0..counts.len())
                .map(|_| input.float_in(0.0, 1.0))
                .collect()
        });
        let width = input.float_in(1e-4, 0.2);
        let opacity = input.float_in(0.0, 1.0);
        let lie = (input.u8() % 32 == 0).then(|| (input.u8() % 4, input.huge_count()));
        StrandData {
            points,
            counts,
            widths,
            opacities,
            width,
            opacity,
            lie,
        }
    }

    /// The view, and whether it lies.
    fn view(&self) -> (IglooStrands, bool) {
        fn ptr<T>(v: &[T]) -> *const T {
            if v.is_empty() {
                std::ptr::null()
            } else {
                v.as_ptr()
            }
        }
        let mut s = IglooStrands {
            points: ptr(&self.points),
            point_count: self.points.len(),
            vertex_counts: ptr(&self.counts),
            strand_count: self.counts.len(),
            widths: self.widths.as_deref().map_or(std::ptr::null(), ptr),
            width: self.width,
            opacities: self.opacities.as_deref().map_or(std::ptr::null(), ptr),
            opacity: self.opacity,
        };
        let lies = match self.lie {
            // A count above the limit: refused before the (short or NULL) array is read.
            Some((0, n)) => {
                s.point_count = n;
                true
            }
            Some((1, n)) => {
                s.strand_count = n;
                true
            }
            // A NULL array with a count.
            Some((2, _)) if s.point_count > 0 => {
                s.points = std::ptr::null();
                true
            }
            Some((_, _)) if s.strand_count > 0 => {
                s.vertex_counts = std::ptr::null();
                true
            }
            _ => false,
        };
        (s, lies)
    }
}

#[derive(Debug)]
struct MeshData {
    vertices: Vec<IglooVec3>,
    indices: Vec<u32>,
    flags: u32,
    lie: Option<(u8, usize)>,
}

impl MeshData {
    fn decode(input: &mut Input) -> MeshData {
        let vertices: Vec<IglooVec3> = (0..input.below(10)).map(|_| input.point()).collect();
        let mut index_count = 3 * input.below(6) as usize;
        if input.u8() % 16 == 0 {
            index_count += 1 + input.below(2) as usize;
        }
        let indices = (0..index_count)
            .map(|_| match input.u8() % 32 {
                0 => input.u32(),
                _ => input.below(vertices.len().max(1) as u32),
            })
            .collect();
        let flags = match input.u8() % 16 {
            0 => input.u32(),
            _ => u32::from(input.bool()),
        };
        let lie = (input.u8() % 32 == 0).then(|| (input.u8() % 3, input.huge_count()));
        MeshData {
            vertices,
            indices,
            flags,
            lie,
        }
    }

    /// The view, and whether it lies.
    fn view(&self) -> (IglooMesh, bool) {
        let mut m = IglooMesh {
            vertices: if self.vertices.is_empty() {
                std::ptr::null()
            } else {
                self.vertices.as_ptr()
            },
            vertex_count: self.vertices.len(),
            indices: if self.indices.is_empty() {
                std::ptr::null()
            } else {
                self.indices.as_ptr()
            },
            index_count: self.indices.len(),
            flags: self.flags,
        };
        let lies = match self.lie {
            Some((0, n)) => {
                m.vertex_count = n;
                true
            }
            // A multiple of 3, so that it is the count check that refuses it.
            Some((1, n)) => {
                m.index_count = n / 3 * 3;
                true
            }
            Some((_, _)) if m.index_count > 0 => {
                m.indices = std::ptr::null();
                true
            }
            _ => false,
        };
        (m, lies)
    }
}

/// The core's brute force for what the scene was built from (valid, since it built).
#[allow(clippy::too_many_arguments)]
fn reference(
    strands: &Option<StrandData>,
    meshes: &[MeshData],
    &(faces, rings): &(u32, u32),
    point: IglooVec3,
    normal: IglooVec3,
    strand_id: u32,
    o: &IglooVisibilityOptions,
    need: usize,
) -> Vec<f32> {
    use igloo::{CoverageRule, Model};
    let v = |p: IglooVec3| glam::Vec3::new(p.x, p.y, p.z);
    let mut segments = Vec::new();
    let mut ids = Vec::new();
    if let Some(s) = strands {
        let mut first = 0usize;
        for (i, &c) in s.counts.iter().enumerate() {
            let c = c as usize;
            let opacity = s.opacities.as_ref().map_or(s.opacity, |o| o[i]);
            let w = |j: usize| s.widths.as_ref().map_or(s.width, |w| w[j]);
            for k in first..first + c - 1 {
                segments.push(igloo::Segment {
                    p0: v(s.points[k]),
                    p1: v(s.points[k + 1]),
                    width: igloo::strands::mean_width(w(k), w(k + 1)),
                    opacity,
                });
                ids.push(i as u32);
            }
            first += c;
        }
    }
    let triangles: Vec<igloo::Triangle> = meshes
        .iter()
        .flat_map(|m| {
            m.indices.chunks_exact(3).map(|t| igloo::Triangle {
                v: [0, 1, 2].map(|k| v(m.vertices[t[k] as usize])),
                two_sided: m.flags & IGLOO_MESH_TWO_SIDED != 0,
            })
        })
        .collect();
    let layout = igloo::Layout::new(igloo::LayoutParams {
        rings: (rings != 0).then_some(rings),
        ..igloo::LayoutParams::new(faces)
    })
    .expect("the core refused a layout the C ABI built");
    let p = if o.flags & IGLOO_STRAND_POINT != 0 {
        let own = (strand_id != IGLOO_NO_STRAND).then_some(strand_id);
        igloo::ShadingPoint::strand(v(point), v(normal), own)
    } else {
        igloo::ShadingPoint::surface(v(point), v(normal))
    };
    let off_or = |x: f32| (x != 0.0).then_some(x);
    let opts = igloo::Options {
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
        far_field: None,
        density_beyond: None,
        near_segments: None,
        seed: o.seed,
        rotate_frame: o.flags & IGLOO_FIXED_FRAME == 0,
        occluders_hide_strands: o.flags & IGLOO_COUNT_HIDDEN_STRANDS == 0,
        // The caller's struct holds `subdivision` only at the sizes since it was added.
        subdivision: if o.size as usize > std::mem::offset_of!(IglooVisibilityOptions, subdivision)
        {
            o.subdivision.max(1)
        } else {
            1
        },
        fine_cones: o.flags & IGLOO_FINE_CONES != 0,
        // The density far field is off here.
        cone_split: None,
    };
    let mut out = vec![SENTINEL_F32; need];
    let mut ws = igloo::Workspace::default();
    igloo::visibility_brute_force(
        &layout,
        p,
        &segments,
        Some(&ids),
        &triangles,
        &opts,
        &mut ws,
        &mut out,
    )
    .expect("the brute force refused a query the scene answered");
    out
}

struct Scene(*mut IglooScene);

impl Drop for Scene {
    fn drop(&mut self) {
        // SAFETY: from igloo_scene_new, freed once.
        unsafe { igloo_scene_free(self.0) }
    }
}

fuzz_target!(|data: &[u8]| {
    let mut input = Input::new(data);
    let strands = (input.u8() % 8 != 0).then(|| StrandData::decode(&mut input));
    let meshes: Vec<MeshData> = (0..input.below(3))
        .map(|_| MeshData::decode(&mut input))
        .collect();
    let strand_view = strands.as_ref().map(StrandData::view);
    let mut lied = strand_view.is_some_and(|(_, lies)| lies);
    let strand_view = strand_view.map(|(view, _)| view);
    let mut mesh_views = Vec::new();
    for m in &meshes {
        let (view, lies) = m.view();
        mesh_views.push(view);
        lied |= lies;
    }
    let (mesh_ptr, mesh_count) = match input.u8() % 32 {
        0 => (std::ptr::null(), 1 + input.below(3) as usize),
        1 => (mesh_views.as_ptr(), input.huge_count()),
        _ if mesh_views.is_empty() => (std::ptr::null(), 0),
        _ => (mesh_views.as_ptr(), mesh_views.len()),
    };

    if verbose() {
        eprintln!("strands: {strands:?}\nmeshes: {meshes:?}\nmesh_count: {mesh_count}");
    }
    let mut out: *mut IglooScene = std::ptr::null_mut();
    // SAFETY: every pointer is NULL or valid for its count, except counts above the limits,
    // which are refused before their pointers are read.
    let status = unsafe { igloo_scene_new(ptr_of(&strand_view), mesh_ptr, mesh_count, &mut out) };
    if !check_status(status, "igloo_scene_new") {
        assert!(out.is_null(), "igloo_scene_new wrote its output on failure");
        return;
    }
    assert!(!out.is_null());
    let scene = Scene(out);
    lied |= mesh_count != mesh_views.len();
    assert!(
        !lied,
        "igloo_scene_new accepted a lying count or a NULL array"
    );

    // The scene holds what it was given.
    let segments: usize = strands
        .as_ref()
        .map_or(0, |s| s.counts.iter().map(|&c| c as usize - 1).sum());
    let triangles: usize = meshes.iter().map(|m| m.indices.len() / 3).sum();
    // SAFETY: a live scene.
    unsafe {
        assert_eq!(igloo_scene_segment_count(scene.0), segments);
        assert_eq!(igloo_scene_triangle_count(scene.0), triangles);
    }

    // A density grid now and then. (Resolutions above 32 are valid but slow and large for a
    // fuzz iteration: up to 512^3 voxels; see fuzz/README.md.)
    let mut has_grid = false;
    if input.u8() % 4 == 0 {
        let resolution = match input.u8() % 8 {
            0 => [0, 1, 513, u32::MAX][input.below(4) as usize],
            _ => 2 + input.below(31),
        };
        if verbose() {
            eprintln!("igloo_scene_add_density({resolution})");
        }
        // SAFETY: a live scene, used by this thread only.
        let status =
            unsafe { igloo_fuzz::igloo_ffi::scene::igloo_scene_add_density(scene.0, resolution) };
        has_grid = check_status(status, "igloo_scene_add_density");
        assert_eq!(
            has_grid,
            (2..=512).contains(&resolution),
            "igloo_scene_add_density({resolution}) returned {status:?}"
        );
    }

    let layout_params = (input.face_count().min(512), input.rings());
    let layout = Layout::new(layout_params.0, layout_params.1);
    let Some(layout) = layout else { return };
    let strand_count = strands.as_ref().map_or(0, |s| s.counts.len()) as u32;
    for _ in 0..1 + input.below(3) {
        let point = input.point();
        let normal = input.unit();
        let options = input.options();
        let strand_id = match input.u8() % 4 {
            0 => input.u32(),
            1 => input.below(strand_count.max(1)),
            _ => IGLOO_NO_STRAND,
        };
        let need = layout.face_count() * hemispheres(&options);
        let out = OutLen::decode(&mut input, need);
        let want_directions = input.bool();
        if verbose() {
            eprintln!(
                "query: {} faces, point {point:?}, normal {normal:?}, strand {strand_id}, \
                 options {options:?}, out {out:?}, directions {want_directions}, grid {has_grid}",
                layout.face_count()
            );
        }
        let query = || {
            let mut vis = OutBuf::new(out, SENTINEL_F32);
            let mut dirs = if want_directions {
                OutBuf::new(out, SENTINEL_VEC3)
            } else {
                OutBuf::null(SENTINEL_VEC3)
            };
            // SAFETY: live scene and layout; buffers valid for `out.len()` or refused first.
            let status = unsafe {
                igloo_scene_visibility(
                    scene.0,
                    layout.0,
                    point,
                    normal,
                    strand_id,
                    ptr_of(&options),
                    vis.ptr(),
                    dirs.ptr(),
                    out.len(),
                )
            };
            if !check_status(status, "igloo_scene_visibility") {
                vis.written(0, "igloo_scene_visibility failed but wrote visibility");
                dirs.written(0, "igloo_scene_visibility failed but wrote directions");
                return None;
            }
            assert!(
                matches!(out, OutLen::Real(n) if n >= need),
                "igloo_scene_visibility succeeded with out_len {out:?} for {need} values"
            );
            let v = vis.written(need, "igloo_scene_visibility").to_vec();
            let d = dirs
                .written(need, "igloo_scene_visibility directions")
                .to_vec();
            check_visibility(&v, &d, "igloo_scene_visibility");
            Some(v)
        };
        let Some(values) = query() else { continue };
        let again = query().expect("igloo_scene_visibility failed the second time");
        assert!(
            same_bits(&values, &again),
            "igloo_scene_visibility is not deterministic"
        );
        let o = options.unwrap_or_default();
        if o.flags & IGLOO_STRAND_POINT != 0 {
            assert!(
                strand_id == IGLOO_NO_STRAND || strand_id < strand_count,
                "igloo_scene_visibility accepted strand_id {strand_id} of {strand_count}"
            );
        } else {
            assert_eq!(
                strand_id, IGLOO_NO_STRAND,
                "a surface point took a strand id"
            );
        }
        // `density_beyond` counts when the caller's struct holds it (both newer sizes do).
        let has_density = o.density_beyond != 0.0
            && o.size as usize > std::mem::offset_of!(IglooVisibilityOptions, density_beyond);
        if has_density {
            assert!(has_grid, "density_beyond without a grid was accepted");
        }
        if o.near_segments != 0
            && o.size as usize > std::mem::offset_of!(IglooVisibilityOptions, near_segments)
        {
            assert!(
                has_density,
                "near_segments without density_beyond was accepted"
            );
        }

        // Far field off: the reference path, `igloo::visibility_brute_force` over the same
        // segments (with their strand ids, so caps and skipped strands match) and triangles.
        if o.far_field != 0.0 || has_density {
            continue;
        }
        // Known open (fuzz/open/scene_visibility/strand_end_at_1e15_dims_every_face): with a
        // strand vertex near 1e15 below a surface point's horizon, the brute force dimmed every
        // face by the strand's opacity, where the scene's hierarchy culls the strand (rightly:
        // it lies wholly below the horizon). Skipped unless IGLOO_FUZZ_STRICT is set.
        let far = |v: &IglooVec3| v.x.abs().max(v.y.abs()).max(v.z.abs()) > 1e9;
        if !strict() && strands.as_ref().is_some_and(|s| s.points.iter().any(far)) {
            continue;
        }
        let reference = reference(
            &strands,
            &meshes,
            &layout_params,
            point,
            normal,
            strand_id,
            &o,
            need,
        );
        if verbose() {
            eprintln!("scene:       {values:?}\nbrute force: {reference:?}");
        }
        for (f, (&s, &b)) in values.iter().zip(&reference).enumerate() {
            assert!(
                (s - b).abs() <= 1e-4,
                "face {f}: the scene says {s}, the brute force {b}"
            );
        }
    }
});
