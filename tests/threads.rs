//! Results do not depend on the number of threads: per-face visibility on the built-in scene
//! (10,000 strands of 32 segments on a sphere, the sphere and the ground), computed in rayon
//! pools of 1, 2 and 8 threads, equals bit for bit a plain sequential loop (one workspace,
//! reused, points in reverse order), for strand and surface points, exactly, with far-field
//! clusters and with the density far field; so do the ambient occlusion values and the counts
//! of what each point examined. Whole images are the render host's
//! (`examples/render/main.rs`, `images_do_not_depend_on_threads`: 1, 2 and 8 threads, the
//! pixels and the PNG and EXR files).

use glam::Vec3;
use igloo::{
    ambient_occlusion, BuiltinParams, BuiltinScene, Layout, LayoutParams, Options, Scene,
    ShadingPoint, Stats, Workspace,
};
use rayon::prelude::*;
use std::sync::OnceLock;

struct Fixture {
    scene: Scene,
    layout: Layout,
    strand_points: Vec<ShadingPoint>,
    surface_points: Vec<ShadingPoint>,
}

/// The scene with its density grid (as the benchmark and the render host build it), 256
/// faces, and shading points spread over the ball: segment midpoints on strands, points on
/// the sphere under them, points on the ground.
fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let built = BuiltinScene::new(&BuiltinParams::default());
        let segs: Vec<_> = built.strands.segments().collect();
        let scene = Scene::new(built.strands.clone(), built.triangles.clone())
            .unwrap()
            .with_density(128);
        let layout = Layout::new(LayoutParams::new(256)).unwrap();
        let mut strand_points = Vec::new();
        let mut surface_points = Vec::new();
        for i in 0..240 {
            let (s, seg) = segs[(i * 7919 + 13) % segs.len()];
            match i % 4 {
                0 => {
                    let n = seg.p0.normalize();
                    surface_points.push(ShadingPoint::surface(n * 0.98, n));
                }
                1 => {
                    // On the ground (y = -1.9, facing up), under and around the ball.
                    let (x, z) = (seg.p1.x * 1.5, seg.p1.z * 1.5);
                    surface_points.push(ShadingPoint::surface(Vec3::new(x, -1.9, z), Vec3::Y));
                }
                _ => {
                    let t = (seg.p1 - seg.p0).normalize();
                    strand_points.push(ShadingPoint::strand((seg.p0 + seg.p1) * 0.5, t, Some(s)));
                }
            }
        }
        Fixture {
            scene,
            layout,
            strand_points,
            surface_points,
        }
    })
}

/// One query's result: the visibility's bits, the AO's bits, what it examined.
#[derive(Debug, PartialEq, Eq)]
struct Query {
    visibility: Vec<u32>,
    ao: u32,
    stats: Stats,
}

fn result(out: &[f32], ao: f32, s: Stats) -> Query {
    Query {
        visibility: out.iter().map(|v| v.to_bits()).collect(),
        ao: ao.to_bits(),
        stats: s,
    }
}

/// The reference: no rayon at all, one workspace reused, points last to first.
fn sequential(points: &[ShadingPoint], opts: &Options) -> Vec<Query> {
    let f = fixture();
    let mut ws = Workspace::default();
    let mut out = vec![0.0; 2 * f.layout.face_count()];
    let mut r: Vec<Query> = points
        .iter()
        .rev()
        .map(|p| {
            let n = f.layout.face_count() * p.hemispheres();
            let s = f
                .scene
                .visibility(&f.layout, *p, opts, &mut ws, &mut out[..n])
                .unwrap();
            result(&out[..n], ambient_occlusion(&f.layout, *p, &out[..n]), s)
        })
        .collect();
    r.reverse();
    r
}

/// Each rayon worker with its own workspace, reused across the points it happens to take.
fn parallel(points: &[ShadingPoint], opts: &Options) -> Vec<Query> {
    let f = fixture();
    points
        .par_iter()
        .map_init(
            || (Workspace::default(), vec![0.0; 2 * f.layout.face_count()]),
            |(ws, out), p| {
                let n = f.layout.face_count() * p.hemispheres();
                let s = f
                    .scene
                    .visibility(&f.layout, *p, opts, ws, &mut out[..n])
                    .unwrap();
                result(&out[..n], ambient_occlusion(&f.layout, *p, &out[..n]), s)
            },
        )
        .collect()
}

/// `Scene::visibility_batch`: the visibility's bits.
fn batch(points: &[ShadingPoint], opts: &Options) -> Vec<u32> {
    let f = fixture();
    let per = f.layout.face_count() * points[0].hemispheres();
    let mut out = vec![0.0; per * points.len()];
    f.scene
        .visibility_batch(&f.layout, points, opts, &mut out)
        .unwrap();
    out.iter().map(|v| v.to_bits()).collect()
}

fn in_pool<T: Send>(threads: usize, job: impl FnOnce() -> T + Send) -> T {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    assert_eq!(pool.current_num_threads(), threads);
    pool.install(job)
}

/// For each option set and point kind, the sequential result, then 1, 2 and 8 threads.
fn check(name: &str, opts: Options, strand_points: usize, surface_points: usize) {
    let f = fixture();
    for (kind, points) in [
        ("strand", &f.strand_points[..strand_points]),
        ("surface", &f.surface_points[..surface_points]),
    ] {
        let reference = sequential(points, &opts);
        let flat: Vec<u32> = reference
            .iter()
            .flat_map(|r| r.visibility.iter().copied())
            .collect();
        // Not trivially equal: faces blocked and faces open, AO varying from point to point.
        let blocked = flat.iter().filter(|&&b| f32::from_bits(b) < 1.0).count();
        let open = flat.iter().filter(|&&b| f32::from_bits(b) == 1.0).count();
        assert!(
            blocked > flat.len() / 20 && open > 0,
            "{name}, {kind} points: {blocked} blocked and {open} open faces of {}",
            flat.len()
        );
        let mut aos: Vec<u32> = reference.iter().map(|r| r.ao).collect();
        aos.sort_unstable();
        aos.dedup();
        assert!(
            aos.len() > points.len() / 2,
            "{name}, {kind}: only {} distinct AO values",
            aos.len()
        );
        for threads in [1, 2, 8] {
            let (got, got_batch) =
                in_pool(threads, || (parallel(points, &opts), batch(points, &opts)));
            for (i, (a, b)) in got.iter().zip(&reference).enumerate() {
                assert!(
                    a == b,
                    "{name}, {kind} point {i} ({:?}): {threads} threads differ from the \
                     sequential loop",
                    points[i]
                );
            }
            assert_eq!(got.len(), reference.len());
            assert!(
                got_batch == flat,
                "{name}, {kind}: visibility_batch on {threads} threads differs from the \
                 sequential loop"
            );
        }
    }
}

#[test]
fn density_far_field_does_not_depend_on_threads() {
    let opts = Options {
        density_beyond: Some(0.1),
        ..Options::default()
    };
    check("density beyond 0.1", opts, 120, 60);
    let capped = Options {
        near_segments: Some(16),
        ..opts
    };
    check("density beyond 0.1, 16 near segments", capped, 120, 60);
}

#[test]
fn cluster_far_field_does_not_depend_on_threads() {
    let opts = Options {
        far_field: Some(1.0),
        seed: 3,
        ..Options::default()
    };
    check("far field 1.0", opts, 24, 12);
}

/// Every segment projected (about 0.15 s a point): a few points.
#[test]
fn exact_visibility_does_not_depend_on_threads() {
    check("exact", Options::default(), 4, 4);
}

/// The §3 selections are hashed, not drawn: the same on every thread.
#[test]
fn subsampled_visibility_does_not_depend_on_threads() {
    let opts = Options {
        strand_fraction: 0.5,
        distance_selection: Some(0.3),
        density_beyond: Some(0.2),
        seed: 11,
        ..Options::default()
    };
    check("subsampled", opts, 40, 20);
}
