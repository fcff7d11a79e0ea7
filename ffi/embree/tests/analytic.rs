//! Cases with known answers: strand crossings, joints, caps, `ignore_strand`, triangles, and
//! ambient occlusion of geometry with a closed-form solid angle.

use glam::Vec3;
use igloo_embree::{Crossing, EmbreeScene, Ray, StrandInput};

const INF: f32 = f32::INFINITY;

/// Scene from strands given as `(points, widths, opacity)` plus triangles.
fn scene(strands: &[(&[Vec3], &[f32], f32)], triangles: &[[Vec3; 3]]) -> EmbreeScene {
    let points: Vec<Vec3> = strands.iter().flat_map(|s| s.0.iter().copied()).collect();
    let widths: Vec<f32> = strands.iter().flat_map(|s| s.1.iter().copied()).collect();
    let counts: Vec<u32> = strands.iter().map(|s| s.0.len() as u32).collect();
    let opacities: Vec<f32> = strands.iter().map(|s| s.2).collect();
    EmbreeScene::new(
        &StrandInput {
            points: &points,
            counts: &counts,
            widths: &widths,
            opacities: &opacities,
        },
        triangles,
    )
    .unwrap()
}

fn v(x: f32, y: f32, z: f32) -> Vec3 {
    Vec3::new(x, y, z)
}

/// Transmittance of the vertical ray through `(x, *, z)` from below.
fn vertical(s: &EmbreeScene, x: f32, z: f32, ignore: Option<u32>) -> f32 {
    s.transmittance(v(x, -2.0, z), Vec3::Y, 0.0, INF, ignore)
}

#[test]
fn single_strand_of_opacity_half() {
    let s = scene(
        &[(&[v(-1.0, 0.0, 0.0), v(1.0, 0.0, 0.0)], &[0.1, 0.1], 0.5)],
        &[],
    );
    assert_eq!(vertical(&s, 0.3, 0.0, None), 0.5);
    assert_eq!(vertical(&s, 0.3, 0.049, None), 0.5);
    assert_eq!(vertical(&s, 0.3, 0.051, None), 1.0);
    // Oblique and nearly along the axis (inside the tube all the way): still one strand.
    let d = v(0.3, 1.0, 0.2).normalize();
    assert_eq!(
        s.transmittance(v(0.0, 0.0, 0.0) - 2.0 * d, d, 0.0, INF, None),
        0.5
    );
    let d = v(1.0, 0.005, 0.0).normalize();
    assert_eq!(s.transmittance(v(-3.0, 0.0, 0.0), d, 0.0, INF, None), 0.5);
    assert_eq!(s.segment_count(), 1);
    assert_eq!(s.strand_count(), 1);
}

#[test]
fn joint_of_one_strand_is_counted_once() {
    let pts = [v(-1.0, 0.0, 0.0), v(0.0, 0.0, 0.0), v(1.0, 0.3, 0.0)];
    let s = scene(&[(&pts, &[0.1, 0.1, 0.1], 0.5)], &[]);
    // Straight through the joint, and lengthwise through both segments.
    assert_eq!(
        s.transmittance(v(0.0, 0.0, -2.0), Vec3::Z, 0.0, INF, None),
        0.5
    );
    assert_eq!(vertical(&s, 0.0, 0.0, None), 0.5);
    assert_eq!(vertical(&s, 0.01, 0.02, None), 0.5);
    let d = (pts[2] - pts[0]).normalize();
    assert_eq!(s.transmittance(pts[0] - d, d, 0.0, INF, None), 0.5);
}

#[test]
fn root_and_tip_caps_are_round() {
    // Capsule from x = 0 to x = 1, radius 0.1: its caps reach x = -0.1 and x = 1.1.
    let s = scene(
        &[(&[v(0.0, 0.0, 0.0), v(1.0, 0.0, 0.0)], &[0.2, 0.2], 0.5)],
        &[],
    );
    assert_eq!(vertical(&s, -0.05, 0.0, None), 0.5);
    assert_eq!(vertical(&s, -0.05, 0.08, None), 0.5);
    assert_eq!(vertical(&s, -0.05, 0.09, None), 1.0); // corner outside the hemisphere
    assert_eq!(vertical(&s, 1.05, 0.08, None), 0.5);
    assert_eq!(vertical(&s, -0.11, 0.0, None), 1.0);
    assert_eq!(vertical(&s, 1.11, 0.0, None), 1.0);
}

#[test]
fn joint_where_the_width_grows_is_round() {
    // Segment widths 0.1 then 0.3 (means of the vertex widths): the second segment's start
    // hemisphere (radius 0.15 around the origin) sticks out of the first's end sphere.
    let pts = [v(-1.0, 0.0, 0.0), v(0.0, 0.0, 0.0), v(1.0, 0.0, 0.0)];
    let s = scene(&[(&pts, &[0.1, 0.1, 0.5], 0.5)], &[]);
    assert_eq!(vertical(&s, -0.1, 0.08, None), 0.5);
    assert_eq!(vertical(&s, -0.1, 0.12, None), 1.0);
    assert_eq!(vertical(&s, -0.5, 0.06, None), 1.0);
    assert_eq!(vertical(&s, -0.5, 0.04, None), 0.5);
}

#[test]
fn zero_length_segment_is_a_ball() {
    let p = v(0.5, 0.0, 0.0);
    let s = scene(&[(&[p, p], &[0.2, 0.2], 0.5)], &[]);
    assert_eq!(vertical(&s, 0.5, 0.09, None), 0.5);
    assert_eq!(vertical(&s, 0.5, 0.11, None), 1.0);
}

#[test]
fn two_strands_multiply() {
    let a: &[Vec3] = &[v(-1.0, 0.0, 0.0), v(1.0, 0.0, 0.0)];
    let b: &[Vec3] = &[v(0.0, 0.5, -1.0), v(0.0, 0.5, 1.0)];
    let w: &[f32] = &[0.1, 0.1];
    let s = scene(&[(a, w, 0.5), (b, w, 0.5)], &[]);
    assert_eq!(vertical(&s, 0.0, 0.0, None), 0.25);
    assert_eq!(vertical(&s, 0.0, 0.0, Some(0)), 0.5);
    assert_eq!(vertical(&s, 0.0, 0.0, Some(1)), 0.5);
    assert_eq!(vertical(&s, 0.0, 0.0, Some(7)), 0.25);
    assert_eq!(vertical(&s, 0.5, 0.0, None), 0.5);
    // Only the part of the ray inside (t_min, t_max) counts.
    assert_eq!(
        s.transmittance(v(0.0, -2.0, 0.0), Vec3::Y, 0.0, 2.2, None),
        0.5
    );
    assert_eq!(
        s.transmittance(v(0.0, -2.0, 0.0), Vec3::Y, 2.2, INF, None),
        0.5
    );
    assert_eq!(
        s.transmittance(v(0.0, -2.0, 0.0), Vec3::Y, 0.0, 1.5, None),
        1.0
    );
}

#[test]
fn many_strands_on_one_ray() {
    // 100 distinct strands (past the 64 kept inline per ray), each crossed once.
    let strands: Vec<[Vec3; 2]> = (0..100)
        .map(|i| {
            let y = i as f32 * 0.05;
            [v(-1.0, y, 0.0), v(1.0, y, 0.0)]
        })
        .collect();
    let w = [0.02, 0.02];
    let list: Vec<(&[Vec3], &[f32], f32)> =
        strands.iter().map(|s| (&s[..], &w[..], 0.01)).collect();
    let s = scene(&list, &[]);
    let want = (1.0 - 0.01f32 as f64).powi(100) as f32;
    assert_eq!(vertical(&s, 0.0, 0.0, None), want);
    let want = (1.0 - 0.01f32 as f64).powi(99) as f32;
    assert_eq!(vertical(&s, 0.0, 0.0, Some(70)), want);
}

#[test]
fn ignore_strand_skips_the_own_strand() {
    let a: &[Vec3] = &[v(-1.0, 0.0, 0.0), v(1.0, 0.0, 0.0)];
    let s = scene(&[(a, &[0.1, 0.1], 1.0)], &[]);
    assert_eq!(vertical(&s, 0.0, 0.0, None), 0.0);
    assert_eq!(vertical(&s, 0.0, 0.0, Some(0)), 1.0);
    // A point on the strand's axis sees through its own strand.
    let p = v(0.2, 0.0, 0.0);
    assert_eq!(s.strand_ao(p, Vec3::X, 256, 3, Some(0)), 1.0);
    assert_eq!(s.strand_ao(p, Vec3::X, 256, 3, None), 0.0);
    // Without ignoring it, a ray from inside the capsule is blocked by it.
    assert_eq!(s.transmittance(p, Vec3::Y, 1e-3, INF, None), 0.0);
}

#[test]
fn opaque_strands_and_opacity_zero() {
    let a: &[Vec3] = &[v(-1.0, 0.0, 0.0), v(1.0, 0.0, 0.0)];
    let b: &[Vec3] = &[v(-1.0, 0.5, 0.0), v(1.0, 0.5, 0.0)];
    let c: &[Vec3] = &[v(-1.0, 1.0, 0.0), v(1.0, 1.0, 0.0)];
    let w: &[f32] = &[0.1, 0.1];
    let s = scene(&[(a, w, 0.5), (b, w, 1.0), (c, w, 0.0)], &[]);
    assert_eq!(vertical(&s, 0.0, 0.0, None), 0.0);
    assert_eq!(vertical(&s, 0.0, 0.0, Some(1)), 0.5);
    assert_eq!(
        s.transmittance(v(0.0, 0.75, 0.0), Vec3::Y, 0.0, INF, None),
        1.0
    );
}

#[test]
fn triangles_block_from_both_sides() {
    let tri = [v(-1.0, 1.0, -1.0), v(1.0, 1.0, -1.0), v(0.0, 1.0, 1.0)];
    let s = scene(&[], &[tri]);
    assert_eq!(s.transmittance(Vec3::ZERO, Vec3::Y, 0.0, INF, None), 0.0);
    assert_eq!(
        s.transmittance(v(0.0, 2.0, 0.0), -Vec3::Y, 0.0, INF, None),
        0.0
    );
    assert_eq!(s.transmittance(Vec3::ZERO, Vec3::Y, 0.0, 0.99, None), 1.0);
    assert_eq!(s.transmittance(Vec3::ZERO, Vec3::Y, 1.01, INF, None), 1.0);
    assert_eq!(s.transmittance(Vec3::ZERO, -Vec3::Y, 0.0, INF, None), 1.0);
    // ignore_strand never applies to triangles.
    assert_eq!(s.transmittance(Vec3::ZERO, Vec3::Y, 0.0, INF, Some(0)), 0.0);
    assert_eq!(s.triangle_count(), 1);
}

#[test]
fn degenerate_rays() {
    let s = scene(&[], &[]);
    assert!(s
        .transmittance(Vec3::ZERO, Vec3::ZERO, 0.0, INF, None)
        .is_nan());
    assert!(s.transmittance(Vec3::NAN, Vec3::X, 0.0, INF, None).is_nan());
    assert!(s
        .transmittance(Vec3::ZERO, Vec3::X, f32::NAN, INF, None)
        .is_nan());
    assert_eq!(s.transmittance(Vec3::ZERO, Vec3::X, 1.0, 0.5, None), 1.0);
    assert_eq!(s.transmittance(Vec3::ZERO, Vec3::X, -1.0, INF, None), 1.0);
    assert!(s.surface_ao(Vec3::ZERO, Vec3::Z, 0, 0).is_nan());
    assert!(s.strand_ao(Vec3::ZERO, Vec3::Z, 0, 0, None).is_nan());
    assert!(s
        .mean_transmittance_weighted(Vec3::ZERO, 0.0, INF, None, 0, |_| (Vec3::X, Vec3::ONE))
        .is_nan());
    // A ray that is not traced, or an empty interval, crosses nothing, even where it would
    // meet a strand and a plane.
    let s = scene(
        &[(&[v(-1.0, 0.0, 0.0), v(1.0, 0.0, 0.0)], &[0.1, 0.1], 0.5)],
        &plane(1.0),
    );
    let mut out = vec![Crossing::Triangle {
        t: 0.0,
        index: 0,
        normal: Vec3::Y,
    }];
    let origin = v(0.3, -2.0, 0.0);
    for (o, d, t0, t1) in [
        (origin, Vec3::ZERO, 0.0, INF),
        (Vec3::NAN, Vec3::Y, 0.0, INF),
        (origin, Vec3::Y, f32::NAN, INF),
        (origin, Vec3::Y, 0.0, f32::NAN),
        (origin, Vec3::Y, 5.0, 1.0),
    ] {
        s.crossings(o, d, t0, t1, None, &mut out);
        assert!(out.is_empty(), "{o} {d} {t0} {t1}: {out:?}");
    }
}

#[test]
fn crossings_list_each_strand_once_nearest_first_to_the_first_opaque() {
    let s = scene(
        &[
            (&[v(-1.0, 0.0, 0.0), v(1.0, 0.0, 0.0)], &[0.1, 0.1], 0.5),
            (&[v(-1.0, 0.5, 0.0), v(1.0, 0.5, 0.0)], &[0.1, 0.1], 0.25),
        ],
        &plane(1.0),
    );
    let mut out = Vec::new();
    let origin = v(0.3, -2.0, 0.0);
    s.crossings(origin, Vec3::Y, 0.0, INF, None, &mut out);
    let strands: Vec<u32> = out
        .iter()
        .filter_map(|c| match *c {
            Crossing::Strand { strand, .. } => Some(strand),
            Crossing::Triangle { .. } => None,
        })
        .collect();
    assert_eq!(strands, [0, 1], "{out:?}");
    assert!(out.windows(2).all(|w| w[0].t() <= w[1].t()), "{out:?}");
    let last = out.last().unwrap();
    assert!(
        matches!(last, Crossing::Triangle { .. }) && last.opaque(),
        "{out:?}"
    );
    assert!((last.t() - 3.0).abs() < 1e-4, "{out:?}");
    // The product over them is the transmittance: 0 with the plane, (1 - 0.5)(1 - 0.25)
    // below it.
    s.crossings(origin, Vec3::Y, 0.0, 2.9, Some(1), &mut out);
    assert_eq!(out.len(), 1, "{out:?}");
    assert_eq!(s.transmittance(origin, Vec3::Y, 0.0, 2.9, None), 0.375);
}

#[test]
fn empty_scene_is_fully_visible() {
    let s = scene(&[], &[]);
    assert_eq!(s.surface_ao(Vec3::ZERO, Vec3::Z, 256, 0), 1.0);
    assert_eq!(s.strand_ao(Vec3::ONE, Vec3::X, 256, 3, None), 1.0);
    let bins = s.binned_visibility(Vec3::ZERO, Vec3::Z, false, 64, 1, None, &|_| 0, 3);
    assert_eq!(bins[0], 1.0);
    assert!(bins[1].is_nan() && bins[2].is_nan());
}

/// Two triangles covering `|x|, |z| <= 1e4` at height `y`.
fn plane(y: f32) -> [[Vec3; 3]; 2] {
    let e = 1e4;
    let (a, b, c, d) = (v(-e, y, -e), v(e, y, -e), v(e, y, e), v(-e, y, e));
    [[a, b, c], [a, c, d]]
}

#[test]
fn point_under_a_plane_is_occluded() {
    let s = scene(&[], &plane(1.0));
    assert_eq!(s.surface_ao(Vec3::ZERO, Vec3::Y, 4096, 7), 0.0);
    assert_eq!(s.surface_ao(Vec3::ZERO, -Vec3::Y, 4096, 7), 1.0);
    // A point on the plane itself is not occluded by it (self-intersection epsilon).
    assert_eq!(s.surface_ao(v(0.3, 1.0, 0.2), Vec3::Y, 4096, 7), 1.0);
    // The upper half of the sphere of directions is blocked (but for directions within 1e-4
    // of the horizon, which pass beyond the plane's edge).
    let face_of = |d: Vec3| match d.y {
        y if y > 1e-3 => 1,
        y if y < -1e-3 => 0,
        _ => 2,
    };
    let vis = s.binned_visibility(Vec3::ZERO, Vec3::Y, true, 1 << 12, 9, None, &face_of, 3);
    assert_eq!(vis[..2], [1.0, 0.0]);
}

/// Solid angle of triangle `v` seen from the origin (Van Oosterom & Strackee).
fn solid_angle(v: [Vec3; 3]) -> f64 {
    let [a, b, c] = v.map(|p| p.as_dvec3());
    let (la, lb, lc) = (a.length(), b.length(), c.length());
    let num = a.dot(b.cross(c)).abs();
    let den = la * lb * lc + a.dot(b) * lc + a.dot(c) * lb + b.dot(c) * la;
    2.0 * num.atan2(den)
}

/// Cosine-weighted (projected) solid angle of triangle `v` above the plane of `n`, seen from
/// the origin (Lambert's edge formula).
fn projected_solid_angle(v: [Vec3; 3], n: Vec3) -> f64 {
    let u = v.map(|p| p.as_dvec3().normalize());
    let n = n.as_dvec3();
    let mut sum = 0.0;
    for i in 0..3 {
        let (a, b) = (u[i], u[(i + 1) % 3]);
        sum += a.dot(b).clamp(-1.0, 1.0).acos() * n.dot(a.cross(b).normalize());
    }
    0.5 * sum.abs()
}

#[test]
fn triangle_blocks_its_solid_angle() {
    let tri = [v(-0.7, 1.0, -0.4), v(0.9, 1.3, -0.2), v(0.1, 0.8, 1.1)];
    let s = scene(&[], &[tri]);
    let rays = 1 << 16;
    let mut uniform = 0.0;
    let mut cosine = 0.0;
    let points = 8;
    for i in 0..points {
        uniform +=
            s.binned_visibility(Vec3::ZERO, Vec3::Y, true, rays, i, None, &|_| 0, 1)[0] as f64;
        cosine += s.surface_ao(Vec3::ZERO, Vec3::Y, rays, i) as f64;
    }
    let (uniform, cosine) = (uniform / points as f64, cosine / points as f64);
    let want_uniform = 1.0 - solid_angle(tri) / (4.0 * std::f64::consts::PI);
    let want_cosine = 1.0 - projected_solid_angle(tri, Vec3::Y) / std::f64::consts::PI;
    assert!(
        (uniform - want_uniform).abs() < 5e-4,
        "{uniform} vs {want_uniform}"
    );
    assert!(
        (cosine - want_cosine).abs() < 5e-4,
        "{cosine} vs {want_cosine}"
    );
}

#[test]
fn weighted_estimator_sums_weight_times_transmittance() {
    let a: &[Vec3] = &[v(-1.0, 1.0, 0.0), v(1.0, 1.0, 0.0)];
    let s = scene(&[(a, &[0.1, 0.1], 0.5)], &[]);
    // Ray 0 crosses the strand, ray 1 escapes, ray 2 has zero weight, ray 3 escapes.
    let dirs = [Vec3::Y, -Vec3::Y, Vec3::Y, Vec3::X];
    let weights = [
        v(1.0, 2.0, 4.0),
        v(1.0, 0.0, 0.0),
        Vec3::ZERO,
        v(0.0, 0.0, 1.0),
    ];
    let got = s.mean_transmittance_weighted(Vec3::ZERO, 1e-4, INF, None, 4, |i| {
        (dirs[i as usize], weights[i as usize])
    });
    assert_eq!(got, v(0.5 + 1.0, 1.0, 2.0 + 1.0) / 4.0);
}

#[test]
fn batch_matches_single_rays() {
    let a: &[Vec3] = &[v(-1.0, 0.0, 0.0), v(1.0, 0.0, 0.0)];
    let b: &[Vec3] = &[v(0.0, 0.5, -1.0), v(0.0, 0.5, 1.0)];
    let w: &[f32] = &[0.1, 0.1];
    let s = scene(&[(a, w, 0.5), (b, w, 0.3)], &plane(2.0));
    // Vertical rays over |x| <= 1.5, |z| <= 0.1; most stop below the plane.
    let rays: Vec<Ray> = (0..3000)
        .map(|i| Ray {
            origin: v(
                i as f32 * 0.001 - 1.5,
                -1.0,
                ((i * 37) % 101) as f32 * 0.002 - 0.1,
            ),
            dir: Vec3::Y,
            t_min: 0.0,
            t_max: if i % 4 == 0 { INF } else { 2.5 },
            ignore_strand: if i % 5 == 0 { Some(1) } else { None },
        })
        .collect();
    let mut out = vec![f32::NAN; rays.len()];
    s.transmittance_batch(&rays, &mut out);
    for (r, t) in rays.iter().zip(&out) {
        assert_eq!(
            *t,
            s.transmittance(r.origin, r.dir, r.t_min, r.t_max, r.ignore_strand)
        );
    }
    let mut seen: Vec<f32> = out.clone();
    seen.sort_by(f32::total_cmp);
    seen.dedup();
    assert_eq!(seen, vec![0.0, 0.35, 0.5, 0.7, 1.0]);
}

#[test]
fn known_limits_are_as_documented() {
    let s = scene(
        &[(&[v(-1.0, 0.0, 0.0), v(1.0, 0.0, 0.0)], &[0.1, 0.1], 0.5)],
        &[],
    );
    // An interval entirely inside a capsule crosses no surface: not counted.
    assert_eq!(s.transmittance(Vec3::ZERO, Vec3::Y, 0.0, 0.01, None), 1.0);
    assert_eq!(s.transmittance(Vec3::ZERO, Vec3::Y, 0.0, 0.1, None), 0.5);
    // A ray exactly along a segment's axis is missed by Embree's cone test.
    assert_eq!(
        s.transmittance(v(-3.0, 0.0, 0.0), Vec3::X, 0.0, INF, None),
        1.0
    );
}
