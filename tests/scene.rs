//! The prepared scene: equal to brute force without aggregation, bounded error with each
//! speed-up, monotone, and deterministic across thread counts.

use glam::Vec3;
use igloo::{
    ambient_occlusion, visibility_brute_force, HairBallParams, Layout, LayoutParams, Options,
    PointKind, Quality, Scene, Segment, ShadingPoint, Strands, Triangle, Workspace,
    PRESET_DENSITY_BEYOND, PRESET_NEAR_SEGMENTS,
};
use proptest::prelude::*;

fn hair(strands: u32) -> Strands {
    Strands::random_hair_ball(&HairBallParams {
        strands,
        segments: 16,
        ..Default::default()
    })
}

fn ground() -> Vec<Triangle> {
    let y = -1.6;
    let c = [
        Vec3::new(-5.0, y, -5.0),
        Vec3::new(5.0, y, -5.0),
        Vec3::new(5.0, y, 5.0),
        Vec3::new(-5.0, y, 5.0),
    ];
    vec![
        Triangle {
            v: [c[0], c[2], c[1]],
            two_sided: false,
        },
        Triangle {
            v: [c[0], c[3], c[2]],
            two_sided: false,
        },
    ]
}

/// Shading points: on the ground under the ball, and on strands (at segment midpoints).
fn points(strands: &Strands, n: usize) -> (Vec<ShadingPoint>, Vec<ShadingPoint>) {
    let mut surface = Vec::new();
    for i in 0..n {
        let a = i as f32 * 2.399_963;
        let r = 1.8 * ((i as f32 + 0.5) / n as f32).sqrt();
        surface.push(ShadingPoint::surface(
            Vec3::new(r * a.cos(), -1.6, r * a.sin()),
            Vec3::Y,
        ));
    }
    let segs: Vec<(u32, Segment)> = strands.segments().collect();
    let strand = (0..n)
        .map(|i| {
            let (s, seg) = segs[(i * 7919) % segs.len()];
            let t = (seg.p1 - seg.p0).normalize();
            ShadingPoint::strand((seg.p0 + seg.p1) * 0.5, t, Some(s))
        })
        .collect();
    (surface, strand)
}

fn ao_all(scene: &Scene, l: &Layout, pts: &[ShadingPoint], o: &Options) -> Vec<f32> {
    let mut ws = Workspace::default();
    let mut v = vec![0.0; 2 * l.face_count()];
    pts.iter()
        .map(|p| {
            scene.visibility(l, *p, o, &mut ws, &mut v).unwrap();
            ambient_occlusion(l, *p, &v)
        })
        .collect()
}

fn mean_abs(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum::<f32>() / a.len() as f32
}

#[test]
fn scene_without_aggregation_equals_brute_force() {
    let strands = hair(300);
    let segs: Vec<(u32, Segment)> = strands.segments().collect();
    let ids: Vec<u32> = segs.iter().map(|s| s.0).collect();
    let segs: Vec<Segment> = segs.iter().map(|s| s.1).collect();
    let tris = ground();
    let scene = Scene::new(strands.clone(), tris.clone()).unwrap();
    let l = Layout::new(LayoutParams::new(256)).unwrap();
    let (surf, mut strand) = points(&strands, 40);
    // Points inside another strand's capsule: on a segment's axis, taken as on the next strand.
    strand.extend(strand.clone().iter().take(10).map(|p| match p.kind {
        PointKind::Strand { strand: s } => {
            ShadingPoint::strand(p.position, p.axis, s.map(|s| s + 1))
        }
        PointKind::Surface => *p,
    }));
    let mut ws = Workspace::default();
    let (mut a, mut b) = (vec![0.0; 512], vec![0.0; 512]);
    for opts in [
        Options::default(),
        Options {
            max_distance: 0.7,
            ..Default::default()
        },
        Options {
            subdivision: 2,
            ..Default::default()
        },
    ] {
        for p in surf.iter().chain(&strand) {
            scene.visibility(&l, *p, &opts, &mut ws, &mut a).unwrap();
            visibility_brute_force(&l, *p, &segs, Some(&ids), &tris, &opts, &mut ws, &mut b)
                .unwrap();
            for (x, y) in a.iter().zip(&b) {
                assert!((x - y).abs() < 1e-5, "{x} vs {y}");
            }
        }
    }
}

/// A prepared scene integrates only the outline of a mesh (edges two triangles of a query
/// share cancel); the brute force integrates every edge. Both must agree face by face: on a
/// closed sphere seen from outside, near and far, on and off strands, and on an open two-sided
/// sheet whose triangles are wound both ways.
#[test]
fn mesh_outlines_equal_every_edge() {
    let mut tris = igloo::builtin::uv_sphere(Vec3::new(0.2, -0.1, 0.3), 0.9, 12);
    // A folded, two-sided sheet: every other triangle wound the other way.
    let (n, y) = (6, 1.3);
    let at = |i: u32, j: u32| {
        let (u, v) = (
            i as f32 / n as f32 * 3.0 - 1.5,
            j as f32 / n as f32 * 3.0 - 1.5,
        );
        Vec3::new(u, y + 0.3 * (2.0 * u).sin() * v.cos(), v)
    };
    for i in 0..n {
        for j in 0..n {
            let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            let flip = (i + j) % 2 == 1;
            tris.push(Triangle {
                v: if flip { [a, c, b] } else { [a, b, c] },
                two_sided: true,
            });
            tris.push(Triangle {
                v: [a, c, d],
                two_sided: true,
            });
        }
    }
    let strands = hair(60);
    let segs: Vec<(u32, Segment)> = strands.segments().collect();
    let ids: Vec<u32> = segs.iter().map(|s| s.0).collect();
    let segs: Vec<Segment> = segs.iter().map(|s| s.1).collect();
    let scene = Scene::new(strands.clone(), tris.clone()).unwrap();
    let mut ws = Workspace::default();
    let mut points = Vec::new();
    for i in 0..24 {
        let a = i as f32 * 2.399_963;
        let d = Vec3::new(a.cos(), ((i as f32 + 0.5) / 12.0) - 1.0, a.sin()).normalize();
        // On the sphere, just off it, well away, and inside the sheet's fold.
        points.push(ShadingPoint::surface(
            Vec3::new(0.2, -0.1, 0.3) + d * 0.9,
            d,
        ));
        points.push(ShadingPoint::strand(
            Vec3::new(0.2, -0.1, 0.3) + d * (1.0 + 0.05 * i as f32),
            d.cross(Vec3::Y).normalize(),
            None,
        ));
        points.push(ShadingPoint::surface(d * 4.0, -d));
    }
    points.push(ShadingPoint::strand(
        Vec3::new(0.1, 1.35, 0.2),
        Vec3::X,
        None,
    ));
    for f in [64, 256] {
        let l = Layout::new(LayoutParams::new(f)).unwrap();
        let (mut a, mut b) = (vec![0.0; 2 * f as usize], vec![0.0; 2 * f as usize]);
        for opts in [
            Options::default(),
            Options {
                max_distance: 0.8,
                ..Default::default()
            },
        ] {
            for p in &points {
                scene.visibility(&l, *p, &opts, &mut ws, &mut a).unwrap();
                visibility_brute_force(&l, *p, &segs, Some(&ids), &tris, &opts, &mut ws, &mut b)
                    .unwrap();
                for (i, (x, y)) in a.iter().zip(&b).enumerate() {
                    assert!((x - y).abs() < 2e-5, "F={f} {p:?} face {i}: {x} vs {y}");
                }
            }
        }
    }
}

#[test]
fn far_field_aggregation_is_close_and_examines_fewer_segments() {
    let strands = hair(3000);
    let scene = Scene::new(strands.clone(), ground()).unwrap();
    let l = Layout::new(LayoutParams::new(256)).unwrap();
    let (surf, strand) = points(&strands, 60);
    let full = Options::default();
    for (name, pts) in [("surface", &surf), ("strand", &strand)] {
        let want = ao_all(&scene, &l, pts, &full);
        for k in [0.5f32, 1.0, 2.0, 3.0] {
            let o = Options {
                far_field: Some(k),
                ..full
            };
            let got = ao_all(&scene, &l, pts, &o);
            let err = mean_abs(&got, &want);
            let mut ws = Workspace::default();
            let mut v = vec![0.0; 512];
            let s_full = scene
                .visibility(&l, pts[0], &full, &mut ws, &mut v)
                .unwrap();
            let s_far = scene.visibility(&l, pts[0], &o, &mut ws, &mut v).unwrap();
            eprintln!(
                "{name} far_field {k}: mean |ΔAO| {err:.5}, segments {} -> {} + {} clusters",
                s_full.segments, s_far.segments, s_far.clusters
            );
            // Measured: 0.0016 / 0.0027 (surface), 0.0006 / 0.0009 (strand) for k = 0.5 / 1.
            assert!(err < 0.006, "{name} far_field {k}: mean |ΔAO| {err}");
            assert!(s_far.segments < s_full.segments);
        }
    }
}

#[test]
fn paper_speedups_have_bounded_error() {
    let strands = hair(3000);
    let l = Layout::new(LayoutParams::new(256)).unwrap();
    let scene = Scene::new(strands.clone(), ground()).unwrap();
    let (surf, strand) = points(&strands, 60);
    let full = Options::default();
    let coarse = Scene::new(strands.resampled(4), ground()).unwrap();
    for (name, pts) in [("surface", &surf), ("strand", &strand)] {
        let want = ao_all(&scene, &l, pts, &full);
        let sub = ao_all(
            &scene,
            &l,
            pts,
            &Options {
                strand_fraction: 0.25,
                ..full
            },
        );
        let dist = ao_all(
            &scene,
            &l,
            pts,
            &Options {
                distance_selection: Some(0.5),
                ..full
            },
        );
        let coarse = ao_all(&coarse, &l, pts, &full);
        let (e_sub, e_dist, e_coarse) = (
            mean_abs(&sub, &want),
            mean_abs(&dist, &want),
            mean_abs(&coarse, &want),
        );
        eprintln!("{name}: subsample 25% {e_sub:.5}, distance selection {e_dist:.5}, coarse 16->4 {e_coarse:.5}");
        // Measured: 0.0052 / 0.0100, 0.0003 / 0.0002, 0.0014 / 0.0012 (surface / strand).
        assert!(e_sub < 0.02, "{name} subsampling error {e_sub}");
        assert!(e_dist < 0.002, "{name} distance selection error {e_dist}");
        assert!(e_coarse < 0.004, "{name} coarse strands error {e_coarse}");
        // Unbiased on average: the mean AO moves much less than the per-point error.
        let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len() as f32;
        assert!(
            (mean(&sub) - mean(&want)).abs() < 0.5 * e_sub + 0.002,
            "{name}: subsampling bias"
        );
    }
}

#[test]
fn results_are_bit_identical_across_thread_counts() {
    let strands = hair(500);
    let scene = Scene::new(strands.clone(), ground()).unwrap();
    let l = Layout::new(LayoutParams::new(256)).unwrap();
    let (_, strand) = points(&strands, 64);
    let o = Options {
        far_field: Some(0.5),
        ..Default::default()
    };
    let run = |threads| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut out = vec![0.0; strand.len() * 512];
        pool.install(|| scene.visibility_batch(&l, &strand, &o, &mut out))
            .unwrap();
        out
    };
    let one = run(1);
    for t in [2, 8] {
        let other = run(t);
        assert!(
            one.iter()
                .zip(&other)
                .all(|(a, b)| a.to_bits() == b.to_bits()),
            "{t} threads differ"
        );
    }
}

#[test]
fn scene_rejects_bad_strands() {
    let mut s = hair(3);
    s.widths[4] = -1.0;
    assert!(Scene::new(s, vec![]).is_err());
    let mut s = hair(3);
    s.counts[1] = 1;
    assert!(Scene::new(s, vec![]).is_err());
    let mut s = hair(3);
    s.opacities[0] = 2.0;
    assert!(Scene::new(s, vec![]).is_err());
    let mut s = hair(3);
    s.points[7].x = f32::NAN;
    assert!(Scene::new(s, vec![]).is_err());
    let s = hair(3);
    let limits = igloo::Limits {
        max_points: 10,
        ..Default::default()
    };
    assert!(Scene::with_limits(s, vec![], limits).is_err());
}

fn arb_vec() -> impl Strategy<Value = Vec3> {
    (-2.0f32..2.0, -2.0f32..2.0, -2.0f32..2.0).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

fn arb_segment() -> impl Strategy<Value = Segment> {
    (arb_vec(), arb_vec(), 0.001f32..0.2, 0.0f32..=1.0).prop_map(|(p0, p1, width, opacity)| {
        Segment {
            p0,
            p1,
            width,
            opacity,
        }
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]
    /// Adding a segment never raises any face's visibility (calibrated model, exact and even).
    #[test]
    fn adding_a_segment_never_raises_visibility(
        segs in proptest::collection::vec(arb_segment(), 0..20),
        extra in arb_segment(),
        n in arb_vec(),
        strand_point in any::<bool>(),
        even in any::<bool>(),
    ) {
        prop_assume!(n.length() > 0.1);
        let n = n.normalize();
        let l = Layout::new(LayoutParams::new(64)).unwrap();
        let p = if strand_point { ShadingPoint::strand(Vec3::ZERO, n, None) } else { ShadingPoint::surface(Vec3::ZERO, n) };
        let o = Options { coverage: if even { igloo::CoverageRule::Even } else { igloo::CoverageRule::Exact }, ..Default::default() };
        let mut ws = Workspace::default();
        let (mut a, mut b) = (vec![0.0; 128], vec![0.0; 128]);
        visibility_brute_force(&l, p, &segs, None, &[], &o, &mut ws, &mut a).unwrap();
        let mut more = segs.clone();
        more.push(extra);
        visibility_brute_force(&l, p, &more, None, &[], &o, &mut ws, &mut b).unwrap();
        for (x, y) in a.iter().zip(&b) {
            prop_assert!(y <= x, "{} -> {}", x, y);
            prop_assert!((0.0..=1.0).contains(y));
        }
    }
}

fn extreme_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        -2.0f32..2.0,
        Just(0.0f32),
        Just(-0.0f32),
        Just(1e-30f32),
        Just(-1e-30f32),
        Just(1e20f32),
        Just(-1e20f32),
        Just(1e-7f32),
        Just(f32::MIN_POSITIVE),
    ]
}

fn extreme_vec() -> impl Strategy<Value = Vec3> {
    (extreme_f32(), extreme_f32(), extreme_f32()).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]
    /// Degenerate and extreme but valid input (zero-length segments, points on segments, huge
    /// and tiny coordinates, degenerate triangles) never panics and gives visibility in [0, 1].
    #[test]
    fn extreme_valid_input_gives_bounded_visibility(
        segs in proptest::collection::vec((extreme_vec(), extreme_vec(), prop_oneof![Just(1e-30f32), 0.001f32..0.5, Just(1e20f32)], 0.0f32..=1.0), 0..12),
        tris in proptest::collection::vec((extreme_vec(), extreme_vec(), extreme_vec(), any::<bool>()), 0..4),
        on_segment in any::<bool>(),
        axis in (-1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0),
        strand_point in any::<bool>(),
        far in any::<bool>(),
    ) {
        let axis = Vec3::new(axis.0, axis.1, axis.2);
        prop_assume!(axis.length() > 0.1);
        let axis = axis.normalize();
        let segs: Vec<Segment> = segs.into_iter().map(|(p0, p1, width, opacity)| Segment { p0, p1, width, opacity }).collect();
        let tris: Vec<Triangle> = tris.into_iter().map(|(a, b, c, two_sided)| Triangle { v: [a, b, c], two_sided }).collect();
        let position = if on_segment && !segs.is_empty() { segs[0].p0.lerp(segs[0].p1, 0.5) } else { Vec3::ZERO };
        prop_assume!(position.is_finite());
        let p = if strand_point { ShadingPoint::strand(position, axis, None) } else { ShadingPoint::surface(position, axis) };
        let l = Layout::new(LayoutParams::new(64)).unwrap();
        let o = Options { far_field: far.then_some(1.0), ..Default::default() };
        let mut ws = Workspace::default();
        let mut out = vec![0.0; 128];
        visibility_brute_force(&l, p, &segs, None, &tris, &o, &mut ws, &mut out).unwrap();
        prop_assert!(out.iter().all(|v| (0.0..=1.0).contains(v)), "{:?}", out);
        // The prepared scene: each segment as a two-point strand.
        let strands = Strands {
            points: segs.iter().flat_map(|s| [s.p0, s.p1]).collect(),
            counts: vec![2; segs.len()],
            widths: segs.iter().flat_map(|s| [s.width, s.width]).collect(),
            opacities: segs.iter().map(|s| s.opacity).collect(),
        };
        let scene = Scene::new(strands, tris).unwrap();
        scene.visibility(&l, p, &o, &mut ws, &mut out).unwrap();
        prop_assert!(out.iter().all(|v| (0.0..=1.0).contains(v)), "{:?}", out);
    }
}

/// 3,000 strands over the ground, prepared with a density grid of 96 voxels, and F = 256.
fn density_fixture() -> (Strands, Scene, Layout) {
    let strands = hair(3000);
    let scene = Scene::new(strands.clone(), ground())
        .unwrap()
        .with_density(96);
    (strands, scene, Layout::new(LayoutParams::new(256)).unwrap())
}

/// The density far field: close to the full computation, and far fewer segments per point.
#[test]
fn density_far_field_is_close_to_full() {
    let (strands, scene, l) = density_fixture();
    let (surf, strand) = points(&strands, 60);
    let full = Options::default();
    for (name, pts) in [("surface", &surf), ("strand", &strand)] {
        let want = ao_all(&scene, &l, pts, &full);
        for r in [0.15f32, 0.3] {
            let o = Options {
                density_beyond: Some(r),
                ..full
            };
            let got = ao_all(&scene, &l, pts, &o);
            let err = mean_abs(&got, &want);
            let bias = got.iter().zip(&want).map(|(a, b)| a - b).sum::<f32>() / got.len() as f32;
            let mut ws = Workspace::default();
            let mut v = vec![0.0; 512];
            let s = scene.visibility(&l, pts[0], &o, &mut ws, &mut v).unwrap();
            eprintln!("{name} density beyond {r}: mean |ΔAO| {err:.5}, bias {bias:+.5}, {} segments, {} cones", s.segments, s.cones);
            assert!(err < 0.02, "{name} density beyond {r}: mean |ΔAO| {err}");
        }
    }
    // Without a grid, asking for it is an error.
    let plain = Scene::new(strands, vec![]).unwrap();
    let o = Options {
        density_beyond: Some(0.2),
        ..Default::default()
    };
    assert!(plain
        .visibility(
            &l,
            surf[0],
            &o,
            &mut Workspace::default(),
            &mut vec![0.0; 256]
        )
        .is_err());
}

/// Split cones (`Options::cone_split`): faces the far field splits are counted as extra cones;
/// off, none is; and with layouts too fine to cut again (`F · 4` or `F · 16` above the layouts'
/// limit) the query still answers, close to the same far field unsplit.
#[test]
fn split_cones_are_bounded_by_the_layouts_limit() {
    let (strands, scene, l) = density_fixture();
    let (surf, strand) = points(&strands, 40);
    let on = Options {
        density_beyond: Some(0.15),
        ..Options::default()
    };
    let off = Options {
        cone_split: None,
        ..on
    };
    let mut ws = Workspace::default();
    let mut v = vec![0.0; 2 * 32768];
    let cones = |o: &Options, l: &Layout, ws: &mut Workspace, v: &mut [f32]| -> u64 {
        surf.iter()
            .chain(&strand)
            .map(|p| scene.visibility(l, *p, o, ws, v).unwrap().cones as u64)
            .sum()
    };
    assert!(cones(&on, &l, &mut ws, &mut v) > cones(&off, &l, &mut ws, &mut v));
    for faces in [8192, 32768] {
        let fine = Layout::new(LayoutParams::new(faces)).unwrap();
        for p in surf.iter().chain(&strand).step_by(8) {
            let n = fine.face_count() * p.hemispheres();
            scene.visibility(&fine, *p, &on, &mut ws, &mut v).unwrap();
            let split: Vec<f32> = v[..n].to_vec();
            scene.visibility(&fine, *p, &off, &mut ws, &mut v).unwrap();
            assert!(split.iter().all(|x| (0.0..=1.0).contains(x)), "F = {faces}");
            let (a, b) = (
                ambient_occlusion(&fine, *p, &split),
                ambient_occlusion(&fine, *p, &v[..n]),
            );
            assert!((a - b).abs() < 0.05, "F = {faces}: AO {a} split, {b} not");
        }
    }
}

/// `near_segments`: a cap above every point's count changes nothing, bit for bit; a small cap
/// projects at most that many segments, moves the far field nearer, and stays close to the
/// full computation; without `density_beyond` it is an error.
#[test]
fn near_segment_cap_moves_the_far_field_nearer() {
    let (strands, scene, l) = density_fixture();
    let (surf, strand) = points(&strands, 60);
    let density = Options {
        density_beyond: Some(0.3),
        ..Options::default()
    };
    let mut ws = Workspace::default();
    let mut a = vec![0.0; 512];
    let mut b = vec![0.0; 512];
    for (name, pts) in [("surface", &surf), ("strand", &strand)] {
        let want = ao_all(&scene, &l, pts, &Options::default());
        let mut most = 0;
        for p in pts.iter() {
            let s = scene.visibility(&l, *p, &density, &mut ws, &mut a).unwrap();
            most = most.max(s.segments);
            let o = Options {
                near_segments: Some(s.segments + 1000),
                ..density
            };
            scene.visibility(&l, *p, &o, &mut ws, &mut b).unwrap();
            assert_eq!(a, b, "{name}: a cap above the count changed the result");
        }
        let cap = (most / 4).max(1);
        let o = Options {
            near_segments: Some(cap),
            ..density
        };
        for p in pts.iter() {
            let s = scene.visibility(&l, *p, &o, &mut ws, &mut b).unwrap();
            assert!(
                s.segments <= cap,
                "{name}: {} segments > cap {cap}",
                s.segments
            );
        }
        // The same as the far field starting at the nearest segment left out (counting, as the
        // cap does, neither the own strand nor, at a surface, segments below the horizon).
        let segs: Vec<(u32, Segment)> = strands.segments().collect();
        for p in pts.iter().take(20) {
            let own = match p.kind {
                PointKind::Strand { strand } => strand,
                PointKind::Surface => None,
            };
            let mut d: Vec<f32> = segs
                .iter()
                .filter(|(s, _)| Some(*s) != own)
                .filter(|(_, g)| {
                    let below = |v: Vec3| (v - p.position).dot(p.axis) <= 0.0;
                    own.is_some() || !(below(g.p0) && below(g.p1))
                })
                .map(|(_, g)| {
                    let (ab, ap) = (g.p1 - g.p0, p.position - g.p0);
                    let t = (ap.dot(ab) / ab.length_squared()).clamp(0.0, 1.0);
                    (ap - ab * t).length_squared()
                })
                .filter(|&d| d < 0.3 * 0.3)
                .collect();
            if d.len() <= cap as usize {
                continue;
            }
            d.sort_by(f32::total_cmp);
            // Just inside the radius: the segment left out touches it, and would show its cap.
            let at = Options {
                density_beyond: Some(d[cap as usize].sqrt() * (1.0 - 1e-6)),
                ..density
            };
            // Per face they may differ where a cone's sample lands on a voxel boundary (the
            // cones start a hair apart); the ambient occlusion may not.
            scene.visibility(&l, *p, &o, &mut ws, &mut a).unwrap();
            scene.visibility(&l, *p, &at, &mut ws, &mut b).unwrap();
            let (ao_a, ao_b) = (ambient_occlusion(&l, *p, &a), ambient_occlusion(&l, *p, &b));
            assert!(
                (ao_a - ao_b).abs() < 1e-4,
                "{name}: capped vs far field at the cap's radius: AO {ao_a} vs {ao_b}"
            );
        }
        let err = mean_abs(&ao_all(&scene, &l, pts, &o), &want);
        let base = mean_abs(&ao_all(&scene, &l, pts, &density), &want);
        eprintln!("{name}: cap {cap} of up to {most}: mean |ΔAO| {err:.5} (uncapped {base:.5})");
        assert!(
            err < base + 0.001,
            "{name}: cap {cap}: mean |ΔAO| {err} (uncapped {base})"
        );
    }
    let bad = Options {
        near_segments: Some(10),
        ..Options::default()
    };
    assert!(scene
        .visibility(&l, surf[0], &bad, &mut ws, &mut a)
        .is_err());
    let zero = Options {
        near_segments: Some(0),
        ..density
    };
    assert!(scene
        .visibility(&l, surf[0], &zero, &mut ws, &mut a)
        .is_err());
}

/// Two valid widths near `f32::MAX` have a mean that their sum would overflow: the segment's
/// width must stay finite, so the scene and the brute force both take the strand.
#[test]
fn widths_near_the_float_limit_average_without_overflow() {
    let strands = Strands {
        points: vec![Vec3::new(0.0, 1.0, -1.0), Vec3::new(0.0, 1.0, 1.0)],
        counts: vec![2],
        widths: vec![1.7e38, f32::MAX],
        opacities: vec![1.0],
    };
    let segs: Vec<Segment> = strands.segments().map(|s| s.1).collect();
    assert!(segs[0].width.is_finite(), "width {}", segs[0].width);
    // And at the other end: the smallest subnormal widths must not round to zero.
    let tiny = Strands {
        widths: vec![1e-45, 1e-45],
        ..strands.clone()
    };
    let w = tiny.segments().next().unwrap().1.width;
    assert!(w > 0.0, "width {w}");
    let scene = Scene::new(strands, Vec::new()).unwrap();
    let l = Layout::new(LayoutParams::new(64)).unwrap();
    let p = ShadingPoint::surface(Vec3::ZERO, Vec3::Y);
    let (mut a, mut b) = (vec![0.0; 64], vec![0.0; 64]);
    let mut ws = Workspace::default();
    scene
        .visibility(&l, p, &Options::default(), &mut ws, &mut a)
        .unwrap();
    visibility_brute_force(
        &l,
        p,
        &segs,
        None,
        &[],
        &Options::default(),
        &mut ws,
        &mut b,
    )
    .unwrap();
    assert_eq!(a, b);
}

/// A triangle with a corner 1e9 away whose nearest point is 2.5 from the shading point lies
/// outside an AO radius of 1.25. The closest-point formula cancelled on it (in single
/// precision) and put it within reach, so the brute force projected it while the scene's
/// hierarchy culled its box; both must cull it.
#[test]
fn far_cornered_triangle_is_culled_by_distance_in_both_paths() {
    let tri = Triangle {
        v: [
            Vec3::new(40.027344, 40.027344, -1e9),
            Vec3::new(5.1601563, 3.7717285, 3.7646484),
            Vec3::new(0.19726563, 2.501709, 0.43823242),
        ],
        two_sided: false,
    };
    let strands = hair(10);
    let segs: Vec<(u32, Segment)> = strands.segments().collect();
    let ids: Vec<u32> = segs.iter().map(|s| s.0).collect();
    let segs: Vec<Segment> = segs.iter().map(|s| s.1).collect();
    let scene = Scene::new(strands, vec![tri]).unwrap();
    let l = Layout::new(LayoutParams::new(200)).unwrap();
    let opts = Options {
        max_distance: 1.2508736,
        ..Default::default()
    };
    let p = ShadingPoint::strand(
        Vec3::new(2.501709, 0.0007324219, 0.44091797),
        Vec3::new(0.0736765, 0.17191184, 0.9823533).normalize(),
        None,
    );
    let (mut a, mut b) = (vec![0.0; 400], vec![0.0; 400]);
    let mut ws = Workspace::default();
    let sa = scene.visibility(&l, p, &opts, &mut ws, &mut a).unwrap();
    let sb =
        visibility_brute_force(&l, p, &segs, Some(&ids), &[tri], &opts, &mut ws, &mut b).unwrap();
    assert_eq!((sa.triangles, sb.triangles), (0, 0));
    assert_eq!(a, b);
}

/// A point inside a closed mesh (a strand point under the scalp) is dark, as a ray tracer
/// finds it, in the prepared scene and the brute force alike; a strand point just outside
/// still sees the half of the sphere of directions that the mesh leaves it. Opened (one triangle taken out) or two-sided, the mesh is not
/// closed, and the inside sees through its back faces as before.
#[test]
fn a_point_inside_a_closed_mesh_is_dark() {
    let l = Layout::new(LayoutParams::new(256)).unwrap();
    let o = Options::default();
    let sphere = igloo::builtin::uv_sphere(Vec3::new(0.2, 0.1, -0.3), 1.0, 16);
    let c = Vec3::new(0.2, 0.1, -0.3);
    let ao = |tris: &[Triangle], p: ShadingPoint| {
        let scene = Scene::new(Strands::default(), tris.to_vec()).unwrap();
        let (mut ws, mut v, mut b) = (Workspace::default(), vec![0.0; 512], vec![0.0; 512]);
        scene.visibility(&l, p, &o, &mut ws, &mut v).unwrap();
        visibility_brute_force(&l, p, &[], None, tris, &o, &mut ws, &mut b).unwrap();
        assert_eq!(v, b, "scene and brute force differ at {:?}", p.position);
        ambient_occlusion(&l, p, &v)
    };
    for p in [
        ShadingPoint::strand(c + Vec3::new(0.3, 0.5, 0.1), Vec3::X, Some(0)),
        ShadingPoint::strand(c, Vec3::Y, None),
        ShadingPoint::surface(c + Vec3::new(0.0, -0.9, 0.0), Vec3::Y),
    ] {
        let a = ao(&sphere, p);
        assert!(a < 1e-4, "{:?}: {a}", p.position);
    }
    let outside = ShadingPoint::strand(c + Vec3::new(0.0, 1.05, 0.0), Vec3::X, None);
    let a = ao(&sphere, outside);
    assert!(a > 0.4 && a < 0.8, "{a}");
    let inside = ShadingPoint::strand(c, Vec3::Y, None);
    let mut open = sphere.clone();
    open.swap_remove(40);
    let two_sided: Vec<Triangle> = sphere
        .iter()
        .map(|t| Triangle {
            two_sided: true,
            ..*t
        })
        .collect();
    assert!(ao(&open, inside) > 0.99);
    assert!(ao(&two_sided, inside) < 1e-4);
}

/// The presets' distances scale with the hair, half its bounding box's diagonal: the built-in
/// ball counted at radius 1.8 gets the render host's 0.1; without hair, the exact defaults.
#[test]
fn presets_scale_with_the_hair() {
    let strands = Strands {
        points: vec![Vec3::new(-1.0, 0.0, 3.0), Vec3::new(1.0, 2.0, 4.0)],
        counts: vec![2],
        widths: vec![0.01; 2],
        opacities: vec![1.0],
    };
    let scene = Scene::new(strands, Vec::new()).unwrap();
    assert_eq!(scene.hair_radius(), 1.5);
    let o = Options::preset(scene.hair_radius());
    assert_eq!(o.density_beyond, Some(1.5 * PRESET_DENSITY_BEYOND));
    assert_eq!(o.near_segments, Some(PRESET_NEAR_SEGMENTS));
    assert_eq!(
        Options {
            density_beyond: None,
            near_segments: None,
            ..o
        },
        Options::default()
    );
    assert_eq!(Options::preset(1.8).density_beyond, Some(0.1));
    let empty = Scene::new(Strands::default(), Vec::new()).unwrap();
    assert_eq!(empty.hair_radius(), 0.0);
    for r in [0.0, -1.0, f32::NAN, f32::INFINITY] {
        assert_eq!(Options::preset(r), Options::default(), "radius {r}");
    }
    assert_eq!(
        [Quality::Preview, Quality::Default, Quality::Final].map(Quality::faces),
        [64, 256, 1024]
    );
    assert_eq!(Quality::default(), Quality::Default);
}
