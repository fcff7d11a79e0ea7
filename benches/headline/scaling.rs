//! Figure 3, measured in this process: cost per shading point as the hair grows, igloo at the
//! render host's default (F = 256, density grid of 128 voxels, far field beyond 0.1 or beyond
//! the 64 nearest segments) and Embree
//! at a fixed ray count; and both with 1 and 2 worker threads.

use glam::Vec3;
use igloo::{
    ambient_occlusion, BuiltinParams, BuiltinScene, HairBallParams, Layout, LayoutParams, Options,
    PointKind, Scene, ShadingPoint, Workspace,
};
use igloo_embree::{EmbreeScene, StrandInput};
use rayon::prelude::*;
use std::time::Instant;

/// The render host's defaults (examples/render: `DENSITY_RESOLUTION`, `--faces`, `--density`).
pub const DENSITY_RESOLUTION: u32 = 128;
pub const FACES: u32 = 256;
pub const DENSITY_BEYOND: f32 = 0.1;
/// The render host's `--near`: at most this many segments projected one by one per point.
pub const NEAR_SEGMENTS: u32 = 64;

/// The built-in scene with `strands` strands of 32 segments (the sphere and ground as always).
pub fn builtin(strands: u32) -> BuiltinScene {
    BuiltinScene::new(&BuiltinParams {
        hair: HairBallParams {
            strands,
            ..Default::default()
        },
        ..Default::default()
    })
}

/// igloo's prepared scene as the render host builds it (the strands are moved in).
pub fn igloo_scene(b: BuiltinScene) -> Scene {
    Scene::new(b.strands, b.triangles)
        .expect("the built-in scene is valid")
        .with_density(DENSITY_RESOLUTION)
}

pub fn embree_scene(b: &BuiltinScene) -> EmbreeScene {
    let s = &b.strands;
    let tris: Vec<[Vec3; 3]> = b.triangles.iter().map(|t| t.v).collect();
    EmbreeScene::new(
        &StrandInput {
            points: &s.points,
            counts: &s.counts,
            widths: &s.widths,
            opacities: &s.opacities,
        },
        &tris,
    )
    .expect("Embree builds the built-in scene")
}

/// lowbias32, and a uniform float in `[0, 1)` from `(i, k)`.
fn hash(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^ (x >> 16)
}

fn rand(i: u32, k: u32) -> f32 {
    (hash(hash(i ^ 0x4ead_0000).wrapping_add(k.wrapping_mul(0x9e37_79b9))) >> 8) as f32
        / 16_777_216.0
}

/// `n` shading points that are the same in every size of the built-in scene: half on the
/// first 1,000 strands (the hair ball's strand `s` does not depend on the strand count), a
/// quarter on the sphere, a quarter on the ground below the ball.
pub fn fixed_points(n: usize) -> Vec<ShadingPoint> {
    let small = builtin(1000);
    let segs: Vec<(u32, igloo::Segment)> = small.strands.segments().collect();
    let ground = BuiltinParams::default()
        .ground
        .expect("the built-in scene has a ground");
    (0..n as u32)
        .map(|i| match i % 4 {
            0 | 2 => {
                let (s, seg) = segs[hash(i) as usize % segs.len()];
                let d = seg.p1 - seg.p0;
                ShadingPoint::strand(seg.p0 + d * rand(i, 1), d.normalize(), Some(s))
            }
            1 => {
                let z = 1.0 - 2.0 * rand(i, 2);
                let phi = std::f32::consts::TAU * rand(i, 3);
                let r = (1.0 - z * z).max(0.0).sqrt();
                let n = Vec3::new(r * phi.cos(), r * phi.sin(), z);
                ShadingPoint::surface(n * 0.98, n)
            }
            _ => {
                let (x, z) = (3.0 * rand(i, 4) - 1.5, 3.0 * rand(i, 5) - 1.5);
                ShadingPoint::surface(Vec3::new(x, ground + 1e-3, z), Vec3::Y)
            }
        })
        .collect()
}

/// CPU time the calling thread has run, in nanoseconds (Linux `/proc/thread-self/schedstat`).
fn thread_cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

/// One estimator at a set of points on the current rayon pool.
#[derive(Clone, Copy, Debug)]
pub struct Timing {
    /// Wall seconds for all points.
    pub wall: f64,
    /// CPU time of the pool's threads per point, in µs (other processes on a busy machine do
    /// not count); wall time x threads per point where the kernel gives no thread times.
    pub cpu_us: f64,
    /// Mean AO over the points (a check that the estimators agree).
    pub mean_ao: f64,
}

impl Timing {
    pub fn points_per_s(&self, n: usize) -> f64 {
        n as f64 / self.wall
    }
}

/// Evaluate `ao` at every point in parallel on the current pool and time it.
fn timed<S: Send>(
    points: &[ShadingPoint],
    init: impl Fn() -> S + Sync + Send,
    ao: impl Fn(&mut S, usize, ShadingPoint) -> f32 + Sync + Send,
) -> Timing {
    let cpu = || -> Option<u64> { rayon::broadcast(|_| thread_cpu_ns()).into_iter().sum() };
    let before = cpu();
    let t = Instant::now();
    let sum: f64 = points
        .par_iter()
        .enumerate()
        .map_init(&init, |st, (i, p)| ao(st, i, *p) as f64)
        .sum();
    let wall = t.elapsed().as_secs_f64();
    let n = points.len() as f64;
    let cpu_ns = match (before, cpu()) {
        (Some(a), Some(b)) if b > a => (b - a) as f64,
        _ => wall * 1e9 * rayon::current_num_threads() as f64,
    };
    Timing {
        wall,
        cpu_us: cpu_ns / n * 1e-3,
        mean_ao: sum / n,
    }
}

pub fn igloo_ao(scene: &Scene, points: &[ShadingPoint]) -> Timing {
    let layout = Layout::new(LayoutParams::new(FACES)).expect("F = 256 is valid");
    let opts = Options {
        density_beyond: Some(DENSITY_BEYOND),
        near_segments: Some(NEAR_SEGMENTS),
        ..Default::default()
    };
    timed(
        points,
        || (Workspace::default(), vec![0.0; 2 * layout.face_count()]),
        |(ws, vis), _, p| {
            scene
                .visibility(&layout, p, &opts, ws, vis)
                .expect("valid points");
            ambient_occlusion(&layout, p, vis)
        },
    )
}

pub fn embree_ao(scene: &EmbreeScene, points: &[ShadingPoint], rays: u32) -> Timing {
    timed(
        points,
        || (),
        |_, i, p| match p.kind {
            PointKind::Surface => scene.surface_ao(p.position, p.axis, rays, i as u32),
            PointKind::Strand { strand } => {
                scene.strand_ao(p.position, p.axis, rays, i as u32, strand)
            }
        },
    )
}

/// One hair size.
pub struct SizeRow {
    pub strands: u32,
    pub igloo_prepare_s: f64,
    pub igloo: Timing,
    pub embree_build_s: f64,
    pub embree: Timing,
}

/// Both estimators at each strand count, on the same points, on the global pool.
pub fn sizes(counts: &[u32], points: &[ShadingPoint], rays: u32) -> Vec<SizeRow> {
    counts
        .iter()
        .map(|&strands| {
            eprintln!("headline: scaling: {strands} strands");
            let b = builtin(strands);
            let copy = b.clone();
            let t = Instant::now();
            let scene = igloo_scene(copy);
            let igloo_prepare_s = t.elapsed().as_secs_f64();
            let igloo = igloo_ao(&scene, points);
            drop(scene);
            let t = Instant::now();
            let embree = embree_scene(&b);
            let embree_build_s = t.elapsed().as_secs_f64();
            let embree_t = embree_ao(&embree, points, rays);
            SizeRow {
                strands,
                igloo_prepare_s,
                igloo,
                embree_build_s,
                embree: embree_t,
            }
        })
        .collect()
}

/// igloo and Embree (`rays` rays) with 1 and 2 worker threads, on the built-in scene.
pub struct Threads {
    pub igloo: [Timing; 2],
    pub embree: [Timing; 2],
}

pub fn threads(points: &[ShadingPoint], rays: u32) -> Threads {
    eprintln!("headline: threads: 1 and 2");
    let b = builtin(HairBallParams::default().strands);
    let (scene, embree) = (igloo_scene(b.clone()), embree_scene(&b));
    let on = |n: usize, f: &(dyn Fn() -> Timing + Sync)| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .expect("a thread pool")
            .install(f)
    };
    Threads {
        igloo: [1, 2].map(|n| on(n, &|| igloo_ao(&scene, points))),
        embree: [1, 2].map(|n| on(n, &|| embree_ao(&embree, points, rays))),
    }
}
