//! Rays per second per thread at about 5k and 100k segments (a report, no timing
//! assertions):
//!
//! ```text
//! cargo test --release -p igloo-embree --test throughput -- --ignored --nocapture
//! ```
//!
//! "trace" times `transmittance` alone (occlusion query plus filter) on pre-sampled strand-AO
//! directions from strand points; "strand AO" and "ground AO" time the whole estimators,
//! sampling included. Best of three runs, on the calling thread only.

mod common;

use common::{HairBall, GROUND_Y};
use glam::Vec3;
use igloo_embree::{point_epsilon, sampling, EmbreeScene};
use std::time::Instant;

const POINTS: u32 = 400;
const RAYS: u32 = 256;

/// Best-of-three rays per second of `f`, which traces `POINTS * RAYS` rays.
fn rate(mut f: impl FnMut() -> f32) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..3 {
        let start = Instant::now();
        std::hint::black_box(f());
        best = best.min(start.elapsed().as_secs_f64());
    }
    (POINTS * RAYS) as f64 / best
}

fn measure(strands: usize) {
    let ball = HairBall::new(strands, 8, 21);
    let start = Instant::now();
    let scene = EmbreeScene::new(&ball.input(), &ball.triangles).unwrap();
    let build = start.elapsed().as_secs_f64();

    let points: Vec<(Vec3, Vec3, u32)> = (0..POINTS)
        .map(|i| ball.strand_point(i as usize * 13))
        .collect();
    let dirs: Vec<Vec<Vec3>> = (0..POINTS)
        .map(|i| {
            let t = points[i as usize].1;
            (0..RAYS)
                .map(|k| {
                    let u = sampling::sample_2d(i, k, sampling::SEED_STRAND_AO);
                    sampling::sample_strand_lobe(t, u)
                })
                .collect()
        })
        .collect();

    let trace = rate(|| {
        let mut sum = 0.0;
        for (&(p, _, s), dirs) in points.iter().zip(&dirs) {
            for &d in dirs {
                sum += scene.transmittance(p, d, point_epsilon(p), f32::INFINITY, Some(s));
            }
        }
        sum
    });
    let strand_ao = rate(|| {
        let mut sum = 0.0;
        for (i, &(p, t, s)) in points.iter().enumerate() {
            sum += scene.strand_ao(p, t, RAYS, i as u32, Some(s));
        }
        sum
    });
    let ground_ao = rate(|| {
        let mut sum = 0.0;
        for i in 0..POINTS {
            let x = (i as f32 * 0.618).fract() * 2.0 - 1.0;
            let z = (i as f32 * 0.414).fract() * 2.0 - 1.0;
            sum += scene.surface_ao(Vec3::new(x, GROUND_Y, z), Vec3::Y, RAYS, i);
        }
        sum
    });
    println!(
        "{:>6} segments: build {:.3} s; Mrays/s/thread: trace {:.2}, strand AO {:.2}, \
         ground AO {:.2}",
        scene.segment_count(),
        build,
        trace * 1e-6,
        strand_ao * 1e-6,
        ground_ao * 1e-6,
    );
}

#[test]
#[ignore = "timing report, run with --ignored --nocapture"]
fn rays_per_second_per_thread() {
    measure(625); // 5 000 segments
    measure(12_500); // 100 000 segments
}
