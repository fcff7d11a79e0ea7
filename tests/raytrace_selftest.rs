//! Self-tests of the independent ray-traced reference in
//! `tests/support/raytrace.rs` against closed forms.

#[path = "../examples/render/trace.rs"]
mod raytrace;

use glam::Vec3;
use raytrace::*;
use std::f64::consts::PI;
use std::time::Instant;

const INF: f32 = f32::INFINITY;

/// Axis-aligned square in the plane `z = height`, as two triangles sharing a
/// diagonal.
fn square_z(half: f32, height: f32) -> Vec<RtTriangle> {
    let a = Vec3::new(-half, -half, height);
    let b = Vec3::new(half, -half, height);
    let c = Vec3::new(half, half, height);
    let d = Vec3::new(-half, half, height);
    vec![RtTriangle { v: [a, b, c] }, RtTriangle { v: [a, c, d] }]
}

/// UV sphere mesh (polar axis +z) with vertices on the sphere.
fn uv_sphere(center: Vec3, radius: f32, n_phi: u32, n_theta: u32) -> Vec<RtTriangle> {
    let vert = |i: u32, j: u32| {
        let theta = std::f32::consts::PI * j as f32 / n_theta as f32;
        let phi = std::f32::consts::TAU * (i % n_phi) as f32 / n_phi as f32;
        center
            + radius
                * Vec3::new(
                    theta.sin() * phi.cos(),
                    theta.sin() * phi.sin(),
                    theta.cos(),
                )
    };
    let mut tris = Vec::new();
    for j in 0..n_theta {
        for i in 0..n_phi {
            let (a, b, c, d) = (
                vert(i, j),
                vert(i + 1, j),
                vert(i + 1, j + 1),
                vert(i, j + 1),
            );
            if j != 0 {
                tris.push(RtTriangle { v: [a, b, c] });
            }
            if j != n_theta - 1 {
                tris.push(RtTriangle { v: [a, c, d] });
            }
        }
    }
    tris
}

fn seg(p0: Vec3, p1: Vec3, width: f32, opacity: f32, strand: u32) -> RtSegment {
    RtSegment {
        p0,
        p1,
        width,
        opacity,
        strand,
    }
}

/// Deterministic uniform value in [0, 1) from two integers.
fn hash01(a: u32, b: u32) -> f32 {
    (hash_u32(a ^ hash_u32(b.wrapping_mul(0x9e37_79b9))) >> 8) as f32 / 16_777_216.0
}

#[test]
fn empty_scene_is_fully_visible() {
    let scene = RtScene::new(vec![], vec![]);
    assert_eq!(scene.surface_ao(Vec3::ZERO, Vec3::Z, 256, 0, INF), 1.0);
    assert_eq!(scene.strand_ao(Vec3::ONE, Vec3::X, 256, 3, INF, None), 1.0);
    assert_eq!(scene.transmittance(Vec3::ZERO, Vec3::Y, INF, None), 1.0);
    assert!(scene.closest_hit(Vec3::ZERO, Vec3::Y, INF).is_none());
    let bins = scene.binned_visibility(
        Vec3::ZERO,
        Vec3::Z,
        true,
        512,
        0,
        INF,
        None,
        &|d: Vec3| usize::from(d.z < 0.0),
        3,
    );
    assert_eq!(bins[0], 1.0);
    assert_eq!(bins[1], 1.0);
    assert!(bins[2].is_nan());
}

#[test]
fn huge_plane_blocks_whole_hemisphere() {
    let scene = RtScene::new(vec![], square_z(5e3, 1.0));
    // Every upward ray hits the plane: exactly 0.
    assert_eq!(scene.surface_ao(Vec3::ZERO, Vec3::Z, 4096, 7, INF), 0.0);
    // Facing away: nothing is hit.
    assert_eq!(scene.surface_ao(Vec3::ZERO, -Vec3::Z, 4096, 7, INF), 1.0);
    // t_max shorter than the plane distance.
    assert_eq!(scene.surface_ao(Vec3::ZERO, Vec3::Z, 1024, 7, 0.99), 1.0);
    // A ray exactly through the shared diagonal is still blocked.
    assert_eq!(
        scene.transmittance(Vec3::ZERO, Vec3::new(1.0, 1.0, 1.0).normalize(), INF, None),
        0.0
    );
    // Strand AO next to one infinite plane: half the (symmetric) lobe.
    let ao = scene.strand_ao(Vec3::ZERO, Vec3::X, 1 << 14, 1, INF, None);
    assert!((ao - 0.5).abs() < 2e-3, "strand ao {ao}");
    let ao = scene.strand_ao(Vec3::ZERO, Vec3::Z, 1 << 14, 2, INF, None);
    assert!((ao - 0.5).abs() < 2e-3, "strand ao {ao}");
}

/// Blocked solid angle (weighted by opacity) of a capsule parallel to the x
/// axis at `(x, 0, h)`, seen from the origin, by stratified sampling of the
/// band of directions around the capsule: directions
/// `(cos a, sin a cos b, sin a sin b)` with `|b - pi/2| <= delta`, where
/// the capsule (radius r) lies entirely inside `delta = 3 r / h`.
fn band_blocked_solid_angle(scene: &RtScene, r: f32, h: f32) -> f64 {
    let delta = 3.0 * r as f64 / h as f64;
    let (na, nb) = (4096u32, 32u32);
    let mut blocked = 0.0f64;
    for i in 0..na {
        for j in 0..nb {
            let ca = -1.0 + 2.0 * (i as f64 + hash01(i, j) as f64) / na as f64;
            let b =
                PI / 2.0 - delta + 2.0 * delta * (j as f64 + hash01(j, i + 77) as f64) / nb as f64;
            let sa = (1.0 - ca * ca).max(0.0).sqrt();
            let d = glam::DVec3::new(ca, sa * b.cos(), sa * b.sin()).as_vec3();
            blocked += 1.0 - scene.transmittance(Vec3::ZERO, d, INF, None) as f64;
        }
    }
    // Band solid angle: (2 delta) * integral of sin a da = 4 delta.
    4.0 * delta * blocked / (na as f64 * nb as f64)
}

#[test]
fn thin_capsule_matches_closed_form_solid_angle() {
    let (w, h) = (0.002f32, 1.0f32);
    for &(x1, x2) in &[(-1.0f32, 1.0f32), (0.3, 2.0), (-3.0, -0.5)] {
        let make = |opacity| {
            RtScene::new(
                vec![seg(
                    Vec3::new(x1, 0.0, h),
                    Vec3::new(x2, 0.0, h),
                    w,
                    opacity,
                    0,
                )],
                vec![],
            )
        };
        let sin_psi = |x: f32| x as f64 / ((x * x + h * h) as f64).sqrt();
        let expected = w as f64 * (sin_psi(x2) - sin_psi(x1)) / h as f64;
        let opaque = band_blocked_solid_angle(&make(1.0), 0.5 * w, h);
        let rel = (opaque - expected).abs() / expected;
        println!("[{x1},{x2}] band omega {opaque:.6e} closed form {expected:.6e} rel {rel:.2e}");
        assert!(
            rel < 3e-3,
            "[{x1},{x2}] omega {opaque} vs {expected} (rel {rel})"
        );
        let half = band_blocked_solid_angle(&make(0.5), 0.5 * w, h);
        assert!(
            (half - 0.5 * opaque).abs() < 1e-6 * opaque,
            "half-transparent {half} vs {opaque}"
        );
    }

    // Plain uniform-sphere estimate over the full sphere (binned into one
    // bin): blocked fraction * 4 pi, within Monte Carlo error.
    let scene = RtScene::new(
        vec![seg(
            Vec3::new(-1.0, 0.0, h),
            Vec3::new(1.0, 0.0, h),
            w,
            1.0,
            0,
        )],
        vec![],
    );
    let expected = w as f64 * 2.0 * std::f64::consts::FRAC_1_SQRT_2 / h as f64;
    let rays = 1u32 << 21;
    let vis = scene.binned_visibility(Vec3::ZERO, Vec3::Z, true, rays, 5, INF, None, &|_| 0, 1);
    let omega = (1.0 - vis[0] as f64) * 4.0 * PI;
    // ~470 expected hits: 1 sigma of a plain random estimate is ~4.6%.
    let rel = (omega - expected).abs() / expected;
    println!("uniform sphere omega {omega:.6e} closed form {expected:.6e} rel {rel:.2e}");
    assert!(rel < 0.1, "uniform sphere omega {omega} vs {expected}");
}

#[test]
fn same_strand_is_counted_once() {
    // Two collinear segments of one strand meeting at the origin of the ray.
    let a = 0.4f32;
    let joint = Vec3::new(0.0, 0.0, 1.0);
    let scene = RtScene::new(
        vec![
            seg(Vec3::new(-1.0, 0.0, 1.0), joint, 0.01, a, 3),
            seg(joint, Vec3::new(1.0, 0.0, 1.0), 0.01, a, 3),
        ],
        vec![],
    );
    let t = scene.transmittance(Vec3::ZERO, Vec3::Z, INF, None);
    assert!((t - (1.0 - a)).abs() < 1e-6, "{t}");
    // Along the strand axis through both segments.
    let t = scene.transmittance(Vec3::new(-2.0, 0.0, 1.0), Vec3::X, INF, None);
    assert!((t - (1.0 - a)).abs() < 1e-6, "{t}");

    // Different opacities within a strand: the maximum is used.
    let scene = RtScene::new(
        vec![
            seg(Vec3::new(-1.0, 0.0, 1.0), joint, 0.01, 0.3, 3),
            seg(joint, Vec3::new(1.0, 0.0, 1.0), 0.01, 0.6, 3),
        ],
        vec![],
    );
    let t = scene.transmittance(Vec3::ZERO, Vec3::Z, INF, None);
    assert!((t - 0.4).abs() < 1e-6, "{t}");

    // Two different strands stacked along the ray: (1-a)(1-b).
    let b = 0.7f32;
    let scene = RtScene::new(
        vec![
            seg(
                Vec3::new(-1.0, 0.0, 1.0),
                Vec3::new(1.0, 0.0, 1.0),
                0.01,
                a,
                1,
            ),
            seg(
                Vec3::new(0.0, -1.0, 2.0),
                Vec3::new(0.0, 1.0, 2.0),
                0.01,
                b,
                2,
            ),
        ],
        vec![],
    );
    let t = scene.transmittance(Vec3::ZERO, Vec3::Z, INF, None);
    assert!((t - (1.0 - a) * (1.0 - b)).abs() < 1e-6, "{t}");
    // t_max between the two strands only sees the first.
    let t = scene.transmittance(Vec3::ZERO, Vec3::Z, 1.5, None);
    assert!((t - (1.0 - a)).abs() < 1e-6, "{t}");
    // Rays that miss laterally.
    assert_eq!(
        scene.transmittance(Vec3::new(0.1, 0.1, 0.0), Vec3::Z, INF, None),
        1.0
    );
}

#[test]
fn many_strands_overflow_the_fixed_list() {
    // 100 distinct strands crossing the ray: exceeds the 64-entry list; the
    // duplicated second segment of each strand must still be counted once.
    let mut segs = Vec::new();
    for s in 0..100u32 {
        let z = 1.0 + s as f32 * 0.1;
        segs.push(seg(
            Vec3::new(-1.0, 0.0, z),
            Vec3::new(1.0, 0.0, z),
            0.02,
            0.05,
            s,
        ));
        segs.push(seg(
            Vec3::new(0.0, -1.0, z),
            Vec3::new(0.0, 1.0, z),
            0.02,
            0.02,
            s,
        ));
    }
    let scene = RtScene::new(segs, vec![]);
    let t = scene.transmittance(Vec3::ZERO, Vec3::Z, INF, None);
    let expected = 0.95f64.powi(100) as f32;
    assert!((t - expected).abs() < 1e-6, "{t} vs {expected}");
}

#[test]
fn ignore_strand_skips_its_segments() {
    let scene = RtScene::new(
        vec![
            seg(
                Vec3::new(-1.0, 0.0, 1.0),
                Vec3::new(1.0, 0.0, 1.0),
                0.01,
                1.0,
                5,
            ),
            seg(
                Vec3::new(0.0, -1.0, 2.0),
                Vec3::new(0.0, 1.0, 2.0),
                0.01,
                0.25,
                6,
            ),
        ],
        vec![],
    );
    assert_eq!(scene.transmittance(Vec3::ZERO, Vec3::Z, INF, None), 0.0);
    let t = scene.transmittance(Vec3::ZERO, Vec3::Z, INF, Some(5));
    assert!((t - 0.75).abs() < 1e-6, "{t}");
    assert_eq!(scene.transmittance(Vec3::ZERO, Vec3::Z, INF, Some(6)), 0.0);
    // strand_ao from a point on the axis of (opaque) strand 5: the point is
    // inside its capsule, so everything is blocked unless it is ignored.
    let scene = RtScene::new(
        vec![
            seg(
                Vec3::new(-1.0, 0.0, 1.0),
                Vec3::new(1.0, 0.0, 1.0),
                0.01,
                1.0,
                5,
            ),
            seg(
                Vec3::new(0.0, -1.0, 2.0),
                Vec3::new(0.0, 1.0, 2.0),
                0.5,
                1.0,
                6,
            ),
        ],
        vec![],
    );
    let p = Vec3::new(0.5, 0.0, 1.0);
    assert_eq!(scene.strand_ao(p, Vec3::X, 256, 0, INF, None), 0.0);
    let only6 = scene.strand_ao(p, Vec3::X, 256, 0, INF, Some(5));
    assert!(only6 > 0.5 && only6 < 0.99, "{only6}");
    let none = scene.strand_ao(p, Vec3::X, 256, 0, 0.5, Some(5));
    assert_eq!(none, 1.0);
}

#[test]
fn origin_inside_capsule_counts_as_hit() {
    let scene = RtScene::new(
        vec![seg(
            Vec3::new(-1.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            0.1,
            0.5,
            0,
        )],
        vec![],
    );
    for d in [Vec3::X, Vec3::Y, Vec3::Z, -Vec3::Z] {
        let t = scene.transmittance(Vec3::new(0.3, 0.01, 0.0), d, INF, None);
        assert!((t - 0.5).abs() < 1e-6, "{d}: {t}");
    }
    // Inside an end cap.
    let t = scene.transmittance(Vec3::new(1.03, 0.0, 0.0), Vec3::Y, INF, None);
    assert!((t - 0.5).abs() < 1e-6, "{t}");
}

#[test]
fn capsule_end_caps_and_thin_grazing() {
    let w = 1e-3f32;
    let scene = RtScene::new(
        vec![seg(
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(1.0, 0.0, 1.0),
            w,
            1.0,
            0,
        )],
        vec![],
    );
    let r = 0.5 * w;
    // Just inside / outside the hemispherical cap beyond p0 (x < 0).
    let hit = |x: f32, y: f32| scene.transmittance(Vec3::new(x, y, 0.0), Vec3::Z, INF, None) == 0.0;
    assert!(hit(-0.99 * r, 0.0));
    assert!(!hit(-1.01 * r, 0.0));
    let c = std::f32::consts::FRAC_1_SQRT_2 * r;
    assert!(hit(-0.99 * c, 0.99 * c));
    assert!(!hit(-1.01 * c, 1.01 * c));
    // Cylinder side, far from the ends.
    assert!(hit(0.5, 0.999 * r));
    assert!(!hit(0.5, 1.001 * r));
    // Long-distance grazing ray: the closest_hit distance is accurate.
    let o = Vec3::new(0.5, -100.0, 1.0 - 0.5 * r);
    let (t, h) = scene.closest_hit(o, Vec3::Y, INF).unwrap();
    let expected = 100.0 - (r * r - 0.25 * r * r).sqrt();
    assert!((t - expected).abs() < 1e-4, "{t} vs {expected}");
    match h {
        Hit::Segment { index, u } => {
            assert_eq!(index, 0);
            assert!((u - 0.5).abs() < 1e-4);
        }
        _ => panic!("wrong hit {h:?}"),
    }
}

#[test]
fn closest_hit_reports_nearest_primitive() {
    let mut tris = square_z(10.0, 3.0);
    tris.extend(square_z(10.0, 5.0));
    let scene = RtScene::new(
        vec![
            seg(
                Vec3::new(-1.0, 0.0, 2.0),
                Vec3::new(3.0, 0.0, 2.0),
                0.2,
                0.1,
                0,
            ),
            seg(
                Vec3::new(-1.0, 0.0, 4.0),
                Vec3::new(3.0, 0.0, 4.0),
                0.2,
                0.1,
                1,
            ),
        ],
        tris,
    );
    let (t, h) = scene.closest_hit(Vec3::ZERO, Vec3::Z, INF).unwrap();
    assert!((t - 1.9).abs() < 1e-5, "{t}");
    assert_eq!(h, Hit::Segment { index: 0, u: 0.25 });
    let (t, h) = scene
        .closest_hit(Vec3::new(0.0, 0.5, 0.0), Vec3::Z, INF)
        .unwrap();
    assert!((t - 3.0).abs() < 1e-5, "{t}");
    assert!(matches!(h, Hit::Triangle { index: 0 | 1 }));
    assert!(scene
        .closest_hit(Vec3::new(0.0, 0.5, 0.0), Vec3::Z, 2.9)
        .is_none());
    let (t, h) = scene
        .closest_hit(Vec3::new(0.0, 0.5, 6.0), -Vec3::Z, INF)
        .unwrap();
    assert!((t - 1.0).abs() < 1e-5, "{t}");
    assert!(matches!(h, Hit::Triangle { index: 2 | 3 }));
    // Triangles block transmittance; t_max before the plane does not.
    assert_eq!(
        scene.transmittance(Vec3::new(0.0, 0.5, 0.0), Vec3::Z, INF, None),
        0.0
    );
    assert_eq!(
        scene.transmittance(Vec3::new(0.0, 0.5, 0.0), Vec3::Z, 2.99, None),
        1.0
    );
}

#[test]
fn sphere_mesh_surface_ao_matches_closed_form() {
    let (r, d) = (1.0f32, 2.0f32);
    let scene = RtScene::new(vec![], uv_sphere(Vec3::new(0.0, 0.0, d), r, 256, 128));
    // Cosine-weighted blocked fraction of a cap of half-angle alpha around
    // the normal is sin^2(alpha) = (R/D)^2.
    let blocked_expected = (r / d) as f64 * (r / d) as f64;
    let rays = 1u32 << 16;
    let mut sum = 0.0f64;
    for point in 0..4 {
        sum += scene.surface_ao(Vec3::ZERO, Vec3::Z, rays, point, INF) as f64;
    }
    let blocked = 1.0 - sum / 4.0;
    let rel = (blocked - blocked_expected).abs() / blocked_expected;
    println!(
        "sphere on axis: blocked {blocked:.6} closed form {blocked_expected:.6} rel {rel:.2e}"
    );
    assert!(
        rel < 0.01,
        "blocked {blocked} vs {blocked_expected} (rel {rel})"
    );

    // Off-axis sphere: the cosine-weighted blocked fraction of a cap of
    // half-angle alpha whose centre is at angle beta from the normal (cap
    // fully in the hemisphere) is sin^2(alpha) cos(beta).
    let beta = 0.6f32;
    let c = d * Vec3::new(beta.sin(), 0.0, beta.cos());
    let scene = RtScene::new(vec![], uv_sphere(c, r, 256, 128));
    let ao = scene.surface_ao(Vec3::ZERO, Vec3::Z, 1 << 18, 9, INF) as f64;
    let expected = blocked_expected * (beta as f64).cos();
    let rel = ((1.0 - ao) - expected).abs() / expected;
    println!(
        "sphere off axis: blocked {:.6} closed form {expected:.6} rel {rel:.2e}",
        1.0 - ao
    );
    assert!(rel < 0.01, "off-axis blocked {} vs {expected}", 1.0 - ao);
}

#[test]
fn strand_ao_uses_sine_weighted_lobe() {
    // Sphere on the tangent axis: blocks directions within alpha of the
    // tangent; sin-weighted blocked fraction is (2 alpha - sin 2 alpha) / (2 pi).
    // (A uniform weighting would give (1 - cos alpha) / 2 instead.)
    let (r, d) = (1.8f32, 2.0f32);
    let scene = RtScene::new(vec![], uv_sphere(Vec3::new(0.0, 0.0, d), r, 256, 128));
    let alpha = ((r / d) as f64).asin();
    let expected = (2.0 * alpha - (2.0 * alpha).sin()) / (2.0 * PI);
    let ao = scene.strand_ao(Vec3::ZERO, Vec3::Z, 1 << 18, 4, INF, None) as f64;
    let rel = ((1.0 - ao) - expected).abs() / expected;
    println!(
        "strand lobe cap: blocked {:.6} closed form {expected:.6} rel {rel:.2e}",
        1.0 - ao
    );
    assert!(rel < 0.01, "blocked {} vs {expected}", 1.0 - ao);
    // Tangent sign does not matter beyond symmetry: -Z sees the same sphere.
    let ao2 = scene.strand_ao(Vec3::ZERO, -Vec3::Z, 1 << 18, 4, INF, None) as f64;
    let rel = ((1.0 - ao2) - expected).abs() / expected;
    assert!(rel < 0.01, "blocked {} vs {expected}", 1.0 - ao2);
}

#[test]
fn strand_lobe_sampling_is_exact() {
    for k in 0..=1000 {
        let u = k as f64 / 1000.0;
        let th = strand_lobe_theta(u);
        let cdf = (2.0 * th - (2.0 * th).sin()) / (2.0 * PI);
        assert!((cdf - u).abs() < 1e-12, "u {u} theta {th} cdf {cdf}");
        assert!((0.0..=PI).contains(&th));
    }
    // E[sin theta] = 8 / (3 pi); E[|cos theta|] = 4 / (3 pi).
    let n = 1u32 << 16;
    let (mut es, mut ec) = (0.0f64, 0.0f64);
    let t = Vec3::new(0.3, -0.5, 0.8).normalize();
    for i in 0..n {
        let d = sample_strand_lobe(t, sample_2d(0, i, 11));
        assert!((d.length() - 1.0).abs() < 1e-5);
        let c = d.dot(t) as f64;
        ec += c.abs();
        es += (1.0 - c * c).max(0.0).sqrt();
    }
    es /= n as f64;
    ec /= n as f64;
    assert!((es - 8.0 / (3.0 * PI)).abs() < 1e-3, "{es}");
    assert!((ec - 4.0 / (3.0 * PI)).abs() < 1e-3, "{ec}");
}

#[test]
fn sample_2d_is_a_scrambled_net() {
    // The first 2^m samples of every point form a (0, m, 2)-net: each
    // elementary interval of area 2^-m contains exactly one point.
    for point in [0u32, 1, 12345] {
        for m in [4u32, 8, 10] {
            let n = 1u32 << m;
            for k in 0..=m {
                let (bx, by) = (1u32 << k, 1u32 << (m - k));
                let mut seen = vec![false; n as usize];
                for i in 0..n {
                    let (x, y) = sample_2d(point, i, 3);
                    assert!((0.0..1.0).contains(&x) && (0.0..1.0).contains(&y));
                    let cell = (x * bx as f32) as u32 * by + (y * by as f32) as u32;
                    assert!(!seen[cell as usize], "point {point} m {m} k {k}");
                    seen[cell as usize] = true;
                }
            }
        }
    }
    // Different points and seeds are decorrelated.
    assert_ne!(sample_2d(0, 1, 0), sample_2d(1, 1, 0));
    assert_ne!(sample_2d(0, 1, 0), sample_2d(0, 1, 1));
    assert_ne!(hash_u32(0), hash_u32(1));
}

#[test]
fn binned_visibility_bins_directions() {
    let scene = RtScene::new(vec![], square_z(1e3, 1.0));
    // Rays with d.z > 0.01 hit the (finite) plane.
    let face_of = |d: Vec3| -> usize {
        if d.z > 0.01 {
            0
        } else if d.z < 0.0 {
            1
        } else {
            2
        }
    };
    let v = scene.binned_visibility(Vec3::ZERO, Vec3::Z, true, 4096, 0, INF, None, &face_of, 3);
    assert_eq!(v[0], 0.0);
    assert_eq!(v[1], 1.0);
    assert!(v[2] > 0.0 && v[2] < 1.0, "{}", v[2]);
    // Hemisphere around +x: every sample has d.x >= 0.
    let v = scene.binned_visibility(
        Vec3::ZERO,
        Vec3::X,
        false,
        4096,
        0,
        INF,
        None,
        &|d: Vec3| {
            if d.x < 0.0 {
                1
            } else if d.z > 0.01 {
                2
            } else if d.z < 0.0 {
                0
            } else {
                3
            }
        },
        4,
    );
    assert_eq!(v[0], 1.0);
    assert!(v[1].is_nan());
    assert_eq!(v[2], 0.0);
    assert!(v[3] > 0.0 && v[3] < 1.0, "{}", v[3]);
}

fn random_scene(n_seg: u32, n_tri: u32) -> RtScene {
    let p = |i: u32, k: u32| {
        Vec3::new(hash01(i, k), hash01(i, k + 1), hash01(i, k + 2)) * 2.0 - Vec3::ONE
    };
    let segs = (0..n_seg)
        .map(|i| {
            let a = p(i, 0);
            RtSegment {
                p0: a,
                p1: a + 0.2 * (p(i, 3)),
                width: 0.002 + 0.02 * hash01(i, 6),
                opacity: if i % 17 == 0 { 1.0 } else { hash01(i, 7) },
                strand: i / 4,
            }
        })
        .collect();
    let tris = (0..n_tri)
        .map(|i| {
            let a = p(i, 100) * 1.5;
            RtTriangle {
                v: [a, a + 0.1 * p(i, 103), a + 0.1 * p(i, 106)],
            }
        })
        .collect();
    RtScene::new(segs, tris)
}

#[test]
fn bvh_matches_brute_force() {
    let scene = random_scene(2000, 200);
    let mut partial = 0;
    for i in 0..6_000u32 {
        let o = Vec3::new(hash01(i, 50), hash01(i, 51), hash01(i, 52)) * 3.0 - Vec3::splat(1.5);
        let d = uniform_sphere_local(sample_2d(0, i, 99));
        let t_max = if i % 3 == 0 { INF } else { 2.0 * hash01(i, 53) };
        let ignore = if i % 5 == 0 { Some(i % 750) } else { None };
        let a = scene.transmittance_range(o, d, T_MIN, t_max, ignore);
        let b = scene.transmittance_brute_force(o, d, T_MIN, t_max, ignore);
        assert!((a - b).abs() <= 1e-6, "ray {i}: bvh {a} brute {b}");
        if a > 0.0 && a < 1.0 {
            partial += 1;
        }
        // Closest hit vs brute force over all primitives.
        let got = scene.closest_hit(o, d, t_max);
        let want = scene.closest_hit_brute_force(o, d, T_MIN, t_max);
        assert_eq!(got, want, "ray {i}");
    }
    assert!(partial > 500, "scene too sparse: {partial}");
}

#[test]
fn bvh_matches_brute_force_for_grazing_rays_at_thin_capsules() {
    // Thin capsules at a range of scales and offsets; rays aimed just inside
    // and just outside their surface from far away.
    for &(scale, offset) in &[(1.0f32, 0.0f32), (100.0, 0.0), (1.0, 500.0), (0.01, 3.0)] {
        let mut segs = Vec::new();
        for i in 0..1000u32 {
            let c = Vec3::new(hash01(i, 0), hash01(i, 1), hash01(i, 2)) * 2.0 - Vec3::ONE;
            let dir = uniform_sphere_local(sample_2d(1, i, 2));
            let p0 = (c - 0.05 * dir) * scale + Vec3::splat(offset);
            let p1 = (c + 0.05 * dir) * scale + Vec3::splat(offset);
            segs.push(seg(p0, p1, 1e-3 * scale, 0.5, i));
        }
        let scene = RtScene::new(segs, vec![]);
        let mut hits = 0;
        for i in 0..8_000u32 {
            let s = scene.segments[(hash_u32(i) % 1000) as usize];
            let u = hash01(i, 3);
            let axis = (s.p1 - s.p0).normalize();
            let (b1, b2) = axis.any_orthonormal_pair();
            let phi = std::f32::consts::TAU * hash01(i, 4);
            let side = b1 * phi.cos() + b2 * phi.sin();
            // Radial offset in [0.98, 1.02] * r.
            let r = 0.5 * s.width * (0.98 + 0.04 * hash01(i, 5));
            let target = s.p0.lerp(s.p1, u) + side * r;
            let far = uniform_sphere_local(sample_2d(2, i, 6));
            // Direction perpendicular-ish to the axis, tangent to the surface
            // at the target for half of the rays.
            let d = if i % 2 == 0 {
                axis.cross(side).normalize()
            } else {
                (far - far.dot(side) * side).normalize()
            };
            let o = target - d * (10.0 * scale * (0.5 + hash01(i, 7)));
            let a = scene.transmittance(o, d, INF, None);
            let b = scene.transmittance_brute_force(o, d, T_MIN, INF, None);
            assert!(
                (a - b).abs() <= 1e-6,
                "scale {scale} ray {i}: bvh {a} brute {b}"
            );
            if b < 1.0 {
                hits += 1;
            }
            assert_eq!(
                scene.closest_hit(o, d, INF),
                scene.closest_hit_brute_force(o, d, T_MIN, INF),
                "scale {scale} ray {i}"
            );
        }
        assert!(hits > 2000, "scale {scale}: only {hits} grazing hits");
    }
}

#[test]
fn bvh_handles_degenerate_layouts() {
    // Many identical segments of distinct strands (no SAH split possible).
    let segs: Vec<_> = (0..1000)
        .map(|s| {
            seg(
                Vec3::new(-1.0, 0.0, 1.0),
                Vec3::new(1.0, 0.0, 1.0),
                0.01,
                0.01,
                s,
            )
        })
        .collect();
    let scene = RtScene::new(segs, vec![]);
    let t = scene.transmittance(Vec3::ZERO, Vec3::Z, INF, None) as f64;
    assert!((t - 0.99f64.powi(1000)).abs() < 1e-6, "{t}");
    // Geometrically clustered positions (very unbalanced SAH tree).
    let mut segs = Vec::new();
    let mut tris = Vec::new();
    for k in 0..400u32 {
        let x = 1.0 - 0.93f32.powi(k as i32);
        segs.push(seg(
            Vec3::new(x, -1.0, 1.0),
            Vec3::new(x, 1.0, 1.0),
            1e-4,
            0.1,
            k,
        ));
        let y = 2.0 - 0.9f32.powi(k as i32);
        let v = Vec3::new(0.0, y, 3.0);
        tris.push(RtTriangle {
            v: [
                v,
                v + Vec3::new(1e-3, 0.0, 0.0),
                v + Vec3::new(0.0, 1e-3, 1e-3),
            ],
        });
    }
    let scene = RtScene::new(segs, tris);
    for i in 0..20_000u32 {
        let o = Vec3::new(hash01(i, 0) * 2.5 - 0.5, hash01(i, 1) * 3.0 - 0.5, 0.0);
        let d = (Vec3::new(hash01(i, 2) - 0.5, hash01(i, 3) - 0.5, 1.0)).normalize();
        let a = scene.transmittance(o, d, INF, None);
        let b = scene.transmittance_brute_force(o, d, T_MIN, INF, None);
        assert!((a - b).abs() <= 1e-6, "ray {i}: {a} vs {b}");
        assert_eq!(
            scene.closest_hit(o, d, INF),
            scene.closest_hit_brute_force(o, d, T_MIN, INF)
        );
    }
    // Single primitive scene (root is a leaf).
    let scene = RtScene::new(vec![], square_z(1.0, 1.0)[..1].to_vec());
    assert_eq!(scene.node_count(), 0);
    assert_eq!(
        scene.transmittance(Vec3::new(0.5, -0.5, 0.0), Vec3::Z, INF, None),
        0.0
    );
}

#[test]
fn estimates_are_deterministic() {
    let scene = random_scene(2000, 100);
    let p = Vec3::new(0.1, 0.2, 0.3);
    let a = scene.surface_ao(p, Vec3::Y, 512, 42, INF);
    let b = scene.surface_ao(p, Vec3::Y, 512, 42, INF);
    assert_eq!(a.to_bits(), b.to_bits());
    let a = scene.strand_ao(p, Vec3::X, 512, 42, INF, Some(3));
    let b = scene.strand_ao(p, Vec3::X, 512, 42, INF, Some(3));
    assert_eq!(a.to_bits(), b.to_bits());
    let f = |d: Vec3| usize::from(d.x > 0.0);
    let a = scene.binned_visibility(p, Vec3::Z, true, 512, 42, INF, None, &f, 2);
    let b = scene.binned_visibility(p, Vec3::Z, true, 512, 42, INF, None, &f, 2);
    assert_eq!(
        a.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
        b.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
    );
    // A rebuilt scene gives the same answers too.
    let scene2 = random_scene(2000, 100);
    let c = scene2.surface_ao(p, Vec3::Y, 512, 42, INF);
    assert_eq!(
        scene.surface_ao(p, Vec3::Y, 512, 42, INF).to_bits(),
        c.to_bits()
    );
}

/// Hair-like scene: `strands` strands of `per` segments rooted on the upper
/// half of a unit sphere.
fn hair_scene(strands: u32, per: u32, with_head: bool) -> (RtScene, Vec<(Vec3, Vec3, u32)>) {
    let mut segs = Vec::new();
    let mut probes = Vec::new();
    for s in 0..strands {
        let (u, v) = sample_2d(0, s, 1234);
        let root = uniform_hemisphere_local((u, v));
        let mut dir =
            (root + 0.5 * (Vec3::new(hash01(s, 1), hash01(s, 2), hash01(s, 3)) - 0.5)).normalize();
        let mut p = root;
        for k in 0..per {
            let bend = Vec3::new(hash01(s, 10 + k), hash01(s, 40 + k), hash01(s, 70 + k)) - 0.5;
            dir = (dir + 0.3 * bend - 0.1 * Vec3::Z).normalize();
            let q = p + 0.04 * dir;
            segs.push(seg(p, q, 0.002, 0.3, s));
            if k == per / 2 {
                probes.push((0.5 * (p + q), dir, s));
            }
            p = q;
        }
    }
    let tris = if with_head {
        uv_sphere(Vec3::ZERO, 0.999, 64, 32)
    } else {
        vec![]
    };
    (RtScene::new(segs, tris), probes)
}

#[test]
fn throughput_50k_segments() {
    for with_head in [false, true] {
        let t0 = Instant::now();
        let (scene, probes) = hair_scene(5000, 10, with_head);
        let build = t0.elapsed();
        let rays = 200_000u32;
        let t0 = Instant::now();
        let mut sum = 0.0f64;
        for i in 0..rays {
            let (p, _, s) = probes[(i % probes.len() as u32) as usize];
            let d = uniform_sphere_local(sample_2d(i / probes.len() as u32, i, 5));
            sum += scene.transmittance(p, d, INF, Some(s)) as f64;
        }
        let dt = t0.elapsed().as_secs_f64();
        let rate = rays as f64 / dt;
        println!(
            "hair 50k segments (head: {with_head}): {} nodes, build {:.1} ms, {:.2} M transmittance rays/s, mean T {:.3}",
            scene.node_count(),
            build.as_secs_f64() * 1e3,
            rate * 1e-6,
            sum / rays as f64
        );
        assert!(sum > 0.0 && sum < rays as f64);

        // Camera-like closest-hit queries from outside the hair.
        let t0 = Instant::now();
        let mut n_hit = 0u32;
        for i in 0..rays {
            let o = 4.0 * uniform_sphere_local(sample_2d(0, i, 6));
            let aim = 0.8 * uniform_sphere_local(sample_2d(1, i, 7));
            if scene.closest_hit(o, (aim - o).normalize(), INF).is_some() {
                n_hit += 1;
            }
        }
        let rate_ch = rays as f64 / t0.elapsed().as_secs_f64();
        println!(
            "hair 50k segments (head: {with_head}): {:.2} M closest_hit rays/s ({:.0}% hit)",
            rate_ch * 1e-6,
            100.0 * n_hit as f64 / rays as f64
        );
        // Very loose (tests run in parallel on shared machines).
        assert!(rate > 2e4, "too slow: {rate} rays/s");
    }
}
