//! Results are reproducible: across scene rebuilds and for any number of threads.

mod common;

use common::{HairBall, GROUND_Y};
use glam::Vec3;
use igloo_embree::{EmbreeScene, Ray};
use rayon::prelude::*;

/// Surface AO at ground points and strand AO at strand points, in parallel.
fn estimates(scene: &EmbreeScene, ball: &HairBall) -> Vec<f32> {
    (0..400u32)
        .into_par_iter()
        .map(|i| {
            if i % 2 == 0 {
                let x = (i as f32 * 0.618).fract() * 3.0 - 1.5;
                let z = (i as f32 * 0.414).fract() * 3.0 - 1.5;
                scene.surface_ao(Vec3::new(x, GROUND_Y, z), Vec3::Y, 128, i)
            } else {
                let (p, t, s) = ball.strand_point(i as usize * 7);
                scene.strand_ao(p, t, 128, i, Some(s))
            }
        })
        .collect()
}

fn batch(scene: &EmbreeScene) -> Vec<f32> {
    let rays: Vec<Ray> = (0..20_000)
        .map(|i| {
            let a = i as f32 * 2.399_963;
            let z = 1.0 - 2.0 * (i as f32 + 0.5) / 20_000.0;
            let r = (1.0 - z * z).sqrt();
            Ray {
                origin: Vec3::new(0.0, 0.2, 0.0),
                dir: Vec3::new(r * a.cos(), z, r * a.sin()),
                t_min: 0.0,
                t_max: f32::INFINITY,
                ignore_strand: None,
            }
        })
        .collect();
    let mut out = vec![0.0; rays.len()];
    scene.transmittance_batch(&rays, &mut out);
    out
}

fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}

#[test]
fn same_results_twice_and_for_any_thread_count() {
    let ball = HairBall::new(300, 8, 11);
    let a = EmbreeScene::new(&ball.input(), &ball.triangles).unwrap();
    let b = EmbreeScene::new(&ball.input(), &ball.triangles).unwrap();

    let one = in_pool(1, || (estimates(&a, &ball), batch(&a)));
    let four = in_pool(4, || (estimates(&a, &ball), batch(&a)));
    let rebuilt = in_pool(4, || (estimates(&b, &ball), batch(&b)));
    let again = in_pool(4, || (estimates(&a, &ball), batch(&a)));
    // Bit-for-bit (NaN-free, so plain equality).
    assert_eq!(one, four);
    assert_eq!(one, rebuilt);
    assert_eq!(one, again);
    assert!(one.0.iter().any(|&v| v > 0.0 && v < 1.0));
    assert!(one.1.iter().any(|&v| v > 0.0 && v < 1.0));
}

#[test]
fn scene_is_send_and_sync() {
    fn check<T: Send + Sync>() {}
    check::<EmbreeScene>();
}

#[test]
fn queries_leave_the_callers_float_mode_alone() {
    // Embree wants FTZ/DAZ; the crate restores the caller's MXCSR after each call, so
    // subnormals survive outside it.
    let ball = HairBall::new(20, 4, 5);
    let scene = EmbreeScene::new(&ball.input(), &ball.triangles).unwrap();
    let tiny = std::hint::black_box(f32::MIN_POSITIVE);
    let before = std::hint::black_box(tiny) / 4.0;
    assert!(before > 0.0);
    scene.surface_ao(Vec3::ZERO, Vec3::Y, 16, 0);
    scene.transmittance(Vec3::ZERO, Vec3::X, 0.0, 1.0, None);
    let after = std::hint::black_box(tiny) / 4.0;
    assert_eq!(before, after);
}
