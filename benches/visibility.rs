//! Visibility per shading point on the paper's scene size: 10,000 strands x 32 segments of
//! random hair on a sphere (plus the sphere and a ground plane as opaque triangles).
//! Prints shading points per second (all cores, rayon) and what each point examined, for the
//! brute-force path and the prepared scene, exact and with each far field (clusters of the
//! BVH, or cones through the density grid; `far/pt` counts either), and the mean AO error
//! of each against the exact scene.
//!
//! Run: `cargo bench --bench visibility` (add `-- --quick` for a shorter run).

use glam::Vec3;
use igloo::{
    ambient_occlusion, visibility_brute_force, BuiltinParams, BuiltinScene, Layout, LayoutParams,
    Options, Scene, Segment, ShadingPoint, Workspace,
};
use rayon::prelude::*;
use std::time::Instant;

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let t0 = Instant::now();
    let built = BuiltinScene::new(&BuiltinParams::default());
    let segs: Vec<(u32, Segment)> = built.strands.segments().collect();
    let scene = Scene::new(built.strands.clone(), built.triangles.clone())
        .unwrap()
        .with_density(128);
    println!(
        "scene: {} strands, {} segments, {} triangles; prepared in {:.1} ms (density grid {:.1} MB)",
        built.strands.len(),
        scene.segment_count(),
        scene.triangle_count(),
        t0.elapsed().as_secs_f64() * 1e3,
        scene.density().map_or(0, |d| d.memory()) as f64 / 1e6
    );
    println!("threads: {}", rayon::current_num_threads());

    // Shading points: 80% on strands (segment midpoints), 20% on the sphere's surface.
    let n_points = if quick { 250 } else { 1000 };
    let mut strand_pts = Vec::new();
    let mut surface_pts = Vec::new();
    for i in 0..n_points {
        let k = (i * 7919 + 13) % segs.len();
        let (s, seg) = segs[k];
        if i % 5 == 4 {
            let n = (seg.p0 - Vec3::ZERO).normalize();
            surface_pts.push(ShadingPoint::surface(n * 0.98, n));
        } else {
            let t = (seg.p1 - seg.p0).normalize();
            strand_pts.push(ShadingPoint::strand((seg.p0 + seg.p1) * 0.5, t, Some(s)));
        }
    }

    let ids: Vec<u32> = segs.iter().map(|s| s.0).collect();
    let flat: Vec<Segment> = segs.iter().map(|s| s.1).collect();
    println!();
    println!(
        "{:<6} {:<28} {:>12} {:>10} {:>10} {:>10} {:>12}",
        "F", "method", "points/s", "segs/pt", "far/pt", "tris/pt", "mean |ΔAO|"
    );
    for f in [256u32, 1024] {
        let layout = Layout::new(LayoutParams::new(f)).unwrap();
        let exact = Options::default();
        let reference = ao(&scene, &layout, &strand_pts, &surface_pts, &exact);
        // Brute force on a subset (it examines every segment).
        let sub = if quick { 25 } else { 100 };
        let (bs, bt) = (&strand_pts[..sub * 4 / 5], &surface_pts[..sub / 5]);
        let t = Instant::now();
        let stats: (u64, u64) = bs
            .par_iter()
            .chain(bt.par_iter())
            .map_init(
                || (Workspace::default(), vec![0.0; 2 * f as usize]),
                |(ws, out), p| {
                    let s = visibility_brute_force(
                        &layout,
                        *p,
                        &flat,
                        Some(&ids),
                        &built.triangles,
                        &exact,
                        ws,
                        out,
                    )
                    .unwrap();
                    (s.segments as u64, s.triangles as u64)
                },
            )
            .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
        let dt = t.elapsed().as_secs_f64();
        let n = (bs.len() + bt.len()) as f64;
        println!(
            "{:<6} {:<28} {:>12.0} {:>10.0} {:>10.0} {:>10.0} {:>12}",
            f,
            "brute force",
            n / dt,
            stats.0 as f64 / n,
            0.0,
            stats.1 as f64 / n,
            "0 (ref)"
        );
        for (name, opts) in [
            ("scene", exact),
            (
                "scene + far field 0.5",
                Options {
                    far_field: Some(0.5),
                    ..exact
                },
            ),
            (
                "scene + far field 1.0",
                Options {
                    far_field: Some(1.0),
                    ..exact
                },
            ),
            (
                "scene + far field 2.0",
                Options {
                    far_field: Some(2.0),
                    ..exact
                },
            ),
            (
                "scene + density beyond 0.2",
                Options {
                    density_beyond: Some(0.2),
                    ..exact
                },
            ),
            (
                "scene + density beyond 0.1",
                Options {
                    density_beyond: Some(0.1),
                    ..exact
                },
            ),
            (
                "  ... and <= 64 near segments",
                Options {
                    density_beyond: Some(0.1),
                    near_segments: Some(64),
                    ..exact
                },
            ),
        ] {
            let t = Instant::now();
            let (got, st) = ao_stats(&scene, &layout, &strand_pts, &surface_pts, &opts);
            let dt = t.elapsed().as_secs_f64();
            let n = got.len() as f64;
            let err = got
                .iter()
                .zip(&reference)
                .map(|(a, b)| (a - b).abs() as f64)
                .sum::<f64>()
                / n;
            println!(
                "{:<6} {:<28} {:>12.0} {:>10.0} {:>10.1} {:>10.1} {:>12.5}",
                f,
                name,
                n / dt,
                st.0 as f64 / n,
                st.1 as f64 / n,
                st.2 as f64 / n,
                err
            );
        }
    }
}

fn ao(scene: &Scene, l: &Layout, a: &[ShadingPoint], b: &[ShadingPoint], o: &Options) -> Vec<f32> {
    ao_stats(scene, l, a, b, o).0
}

fn ao_stats(
    scene: &Scene,
    l: &Layout,
    a: &[ShadingPoint],
    b: &[ShadingPoint],
    o: &Options,
) -> (Vec<f32>, (u64, u64, u64)) {
    let r: Vec<(f32, (u64, u64, u64))> = a
        .par_iter()
        .chain(b.par_iter())
        .map_init(
            || (Workspace::default(), vec![0.0; 2 * l.face_count()]),
            |(ws, out), p| {
                let s = scene.visibility(l, *p, o, ws, out).unwrap();
                (
                    ambient_occlusion(l, *p, out),
                    (
                        s.segments as u64,
                        s.clusters as u64 + s.cones as u64,
                        s.triangles as u64,
                    ),
                )
            },
        )
        .collect();
    let st = r.iter().fold((0, 0, 0), |acc, x| {
        (acc.0 + x.1 .0, acc.1 + x.1 .1, acc.2 + x.1 .2)
    });
    (r.into_iter().map(|x| x.0).collect(), st)
}
