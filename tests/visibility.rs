//! §2.3 and §2.4: coverage and visibility, checked against closed forms and dense sampling.

use glam::Vec3;
use igloo::{
    visibility_brute_force, CoverageRule, Layout, LayoutParams, Model, Options, PointKind, Segment,
    ShadingPoint, Triangle, Workspace,
};

struct Rng(u64);
impl Rng {
    fn f(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f32) / (1u64 << 24) as f32
    }
    fn unit(&mut self) -> Vec3 {
        let z = 1.0 - 2.0 * self.f();
        let p = std::f32::consts::TAU * self.f();
        let r = (1.0 - z * z).max(0.0).sqrt();
        Vec3::new(r * p.cos(), r * p.sin(), z)
    }
}

fn layout(f: u32) -> Layout {
    Layout::new(LayoutParams::new(f)).unwrap()
}

fn vis(l: &Layout, p: ShadingPoint, segs: &[Segment], tris: &[Triangle], o: &Options) -> Vec<f32> {
    let mut out = vec![0.0; l.face_count() * p.hemispheres()];
    visibility_brute_force(
        l,
        p,
        segs,
        None,
        tris,
        o,
        &mut Workspace::default(),
        &mut out,
    )
    .unwrap();
    out
}

/// Visibility from segments that are interior pieces of one strand, so that no strand end
/// (and no end cap) is among them: the band alone, which the closed form describes. Two
/// far-away pieces, a million units off, carry the strand's ends.
fn vis_band(l: &Layout, p: ShadingPoint, segs: &[Segment], o: &Options) -> Vec<f32> {
    let far = Segment {
        p0: Vec3::splat(1e6),
        p1: Vec3::new(1e6 + 1.0, 1e6, 1e6),
        width: 1e-6,
        opacity: 1.0,
    };
    let mut all = vec![far];
    all.extend_from_slice(segs);
    all.push(far);
    let ids = vec![0u32; all.len()];
    let mut out = vec![0.0; l.face_count() * p.hemispheres()];
    visibility_brute_force(
        l,
        p,
        &all,
        Some(&ids),
        &[],
        o,
        &mut Workspace::default(),
        &mut out,
    )
    .unwrap();
    out
}

/// Solid angle removed: Σ (1 - V_i) ω_i.
fn removed(l: &Layout, v: &[f32]) -> f64 {
    let f = l.face_count();
    v.iter()
        .enumerate()
        .map(|(i, v)| (1.0 - *v as f64) * l.faces()[i % f].solid_angle as f64)
        .sum()
}

/// Closed form for a thin cylinder: w (sin ψ2 - sin ψ1) / h.
fn closed_form(a: Vec3, b: Vec3, w: f32) -> f64 {
    let (a, b) = (a.as_dvec3(), b.as_dvec3());
    let d = (b - a).normalize();
    let h = (a - d * a.dot(d)).length();
    let s = |p: glam::DVec3| p.dot(d) / p.length();
    w as f64 * (s(b) - s(a)) / h
}

#[test]
fn lone_segment_removes_its_subtended_solid_angle() {
    let mut rng = Rng(7);
    let l = layout(256);
    for coverage in [CoverageRule::Exact, CoverageRule::Even] {
        let opts = Options {
            coverage,
            ..Default::default()
        };
        let mut worst = 0.0f64;
        for i in 0..300 {
            let w = 0.002;
            let center = rng.unit() * (0.5 + 2.0 * rng.f());
            let dir = rng.unit();
            let len = 0.1 + 1.5 * rng.f();
            let (a, b) = (center - dir * len * 0.5, center + dir * len * 0.5);
            let seg = Segment {
                p0: a,
                p1: b,
                width: w,
                opacity: 1.0,
            };
            let n = rng.unit();
            let strand = i % 2 == 0;
            let p = if strand {
                ShadingPoint::strand(Vec3::ZERO, n, None)
            } else {
                ShadingPoint::surface(Vec3::ZERO, n)
            };
            // For a surface point only the part above the horizon counts.
            let want = if strand {
                closed_form(a, b, w)
            } else {
                let (ha, hb) = (a.dot(n), b.dot(n));
                if ha <= 0.0 && hb <= 0.0 {
                    0.0
                } else if ha >= 0.0 && hb >= 0.0 {
                    closed_form(a, b, w)
                } else {
                    let x = a + (b - a) * (ha / (ha - hb));
                    if ha > 0.0 {
                        closed_form(a, x, w)
                    } else {
                        closed_form(x, b, w)
                    }
                }
            };
            let h = {
                let d = (b - a).normalize();
                (a - d * a.dot(d)).length()
            };
            if h < 0.05 || want < 1e-6 {
                continue; // end-on or below: nothing to compare
            }
            let got = removed(&l, &vis_band(&l, p, &[seg], &opts));
            let rel = (got - want).abs() / want;
            worst = worst.max(rel);
            assert!(
                rel < 0.005,
                "{coverage:?} case {i}: got {got}, closed form {want}"
            );
        }
        eprintln!("{coverage:?}: worst relative error {worst:.2e}");
    }
}

#[test]
fn half_transparent_segment_removes_half() {
    let l = layout(256);
    let p = ShadingPoint::surface(Vec3::ZERO, Vec3::Z);
    let seg = |opacity| Segment {
        p0: Vec3::new(-1.0, 0.2, 1.0),
        p1: Vec3::new(1.0, 0.3, 1.0),
        width: 0.002,
        opacity,
    };
    let o = Options::default();
    let full = removed(&l, &vis_band(&l, p, &[seg(1.0)], &o));
    let half = removed(&l, &vis_band(&l, p, &[seg(0.5)], &o));
    assert!((half / full - 0.5).abs() < 1e-4, "{half} vs {full}");
}

/// The exact rule puts each face's share where the segment really is: compare face by face
/// against the segment's subtended solid angle integrated by dense sampling along its line,
/// each sample assigned to a face by its 3D angles.
#[test]
fn exact_coverage_matches_dense_sampling_face_by_face() {
    let mut rng = Rng(99);
    let l = layout(1024);
    let opts = Options {
        rotate_frame: false,
        ..Default::default()
    };
    for case in 0..50 {
        let w = 1e-4;
        let a = rng.unit() * (0.3 + rng.f());
        let b = rng.unit() * (0.3 + rng.f());
        let (a, b) = (
            Vec3::new(a.x, a.y, a.z.abs() + 0.05),
            Vec3::new(b.x, b.y, b.z.abs() + 0.05),
        );
        let p = ShadingPoint::surface(Vec3::ZERO, Vec3::Z);
        let v = vis_band(
            &l,
            p,
            &[Segment {
                p0: a,
                p1: b,
                width: w,
                opacity: 1.0,
            }],
            &opts,
        );
        let mut want = vec![0.0f64; l.face_count()];
        let n = 200_000;
        let d = (b - a).as_dvec3();
        let dir = d.normalize();
        let h = (a.as_dvec3() - dir * a.as_dvec3().dot(dir)).length();
        let sinpsi = |t: f64| {
            let x = a.as_dvec3() + d * t;
            x.dot(dir) / x.length()
        };
        // Solid angle seen within 1e-5 rad of a face boundary may land on either side (the
        // tangent-plane walk works in single precision); it widens the tolerance.
        let mut ambiguous = 0.0f64;
        for k in 0..n {
            let (t0, t1) = (k as f64 / n as f64, (k + 1) as f64 / n as f64);
            let mid = a.as_dvec3() + d * ((t0 + t1) * 0.5);
            let face = l.face_of_direction(mid.as_vec3());
            let omega = w as f64 / h * (sinpsi(t1) - sinpsi(t0));
            want[face] += omega;
            let ring = &l.rings()[l.ring_of_face(face)];
            let m = mid.normalize();
            let theta = m.z.acos();
            let dt = (theta - ring.cos_inner.acos())
                .abs()
                .min((theta - ring.cos_outer.acos()).abs());
            let u = (m.y.atan2(m.x) - ring.phi0) / ring.sector_angle();
            let dp = if ring.faces > 1 {
                (u - u.round()).abs() * ring.sector_angle() * theta.sin()
            } else {
                1.0
            };
            if dt.min(dp) < 1e-5 {
                ambiguous += omega.abs();
            }
        }
        let total: f64 = want.iter().sum();
        for (i, &wv) in want.iter().enumerate() {
            let got = (1.0 - v[i] as f64) * l.faces()[i].solid_angle as f64;
            assert!(
                (got - wv).abs() < 2e-3 * total + ambiguous + 1e-9,
                "case {case} face {i}: got {got:e}, want {wv:e} (total {total:e})"
            );
        }
    }
}

/// A strand seen end-on is its round end cap: a sphere of diameter w seen from distance ρ
/// subtends 2π (1 - sqrt(1 - (w/2ρ)²)).
#[test]
fn strand_seen_end_on_shows_its_end_cap() {
    let l = layout(1024);
    let p = ShadingPoint::surface(Vec3::ZERO, Vec3::Z);
    for (rho, w) in [(1.0f32, 0.05f32), (0.2, 0.02), (0.05, 0.02)] {
        let seg = Segment {
            p0: Vec3::new(0.0, 0.0, rho),
            p1: Vec3::new(0.0, 0.0, rho + 1.0),
            width: w,
            opacity: 1.0,
        };
        let got = removed(&l, &vis(&l, p, &[seg], &[], &Options::default()));
        let s = (w / (2.0 * rho)) as f64;
        let want = std::f64::consts::TAU * (1.0 - (1.0 - s * s).sqrt());
        assert!(
            (got - want).abs() < 0.05 * want,
            "ρ={rho} w={w}: {got} vs {want}"
        );
    }
}

#[test]
fn empty_scene_is_fully_visible() {
    let l = layout(256);
    for p in [
        ShadingPoint::surface(Vec3::ONE, Vec3::Y),
        ShadingPoint::strand(Vec3::ONE, Vec3::X, Some(3)),
    ] {
        let v = vis(&l, p, &[], &[], &Options::default());
        assert!(v.iter().all(|&x| x == 1.0));
        assert!((igloo::ambient_occlusion(&l, p, &v) - 1.0).abs() < 1e-5);
    }
}

#[test]
fn dense_opaque_shell_blocks_everything() {
    let mut rng = Rng(3);
    let mut segs = Vec::new();
    for _ in 0..20_000 {
        let c = rng.unit() * (1.0 + rng.f());
        let d = rng.unit() * 0.15;
        segs.push(Segment {
            p0: c - d,
            p1: c + d,
            width: 0.1,
            opacity: 1.0,
        });
    }
    let l = layout(256);
    for p in [
        ShadingPoint::surface(Vec3::ZERO, Vec3::Y),
        ShadingPoint::strand(Vec3::ZERO, Vec3::X, None),
    ] {
        let v = vis(&l, p, &segs, &[], &Options::default());
        let mean = v.iter().sum::<f32>() / v.len() as f32;
        assert!(mean < 0.01, "mean visibility {mean}");
    }
}

fn cube(half: f32, two_sided: bool) -> Vec<Triangle> {
    let c = |x: f32, y: f32, z: f32| Vec3::new(x, y, z) * half;
    let quads = [
        [
            c(-1., -1., -1.),
            c(-1., 1., -1.),
            c(1., 1., -1.),
            c(1., -1., -1.),
        ],
        [
            c(-1., -1., 1.),
            c(1., -1., 1.),
            c(1., 1., 1.),
            c(-1., 1., 1.),
        ],
        [
            c(-1., -1., -1.),
            c(1., -1., -1.),
            c(1., -1., 1.),
            c(-1., -1., 1.),
        ],
        [
            c(-1., 1., -1.),
            c(-1., 1., 1.),
            c(1., 1., 1.),
            c(1., 1., -1.),
        ],
        [
            c(-1., -1., -1.),
            c(-1., -1., 1.),
            c(-1., 1., 1.),
            c(-1., 1., -1.),
        ],
        [
            c(1., -1., -1.),
            c(1., 1., -1.),
            c(1., 1., 1.),
            c(1., -1., 1.),
        ],
    ];
    quads
        .iter()
        .flat_map(|q| {
            [
                Triangle {
                    v: [q[0], q[1], q[2]],
                    two_sided,
                },
                Triangle {
                    v: [q[0], q[2], q[3]],
                    two_sided,
                },
            ]
        })
        .collect()
}

#[test]
fn enclosing_two_sided_box_blocks_everything() {
    let tris = cube(1.0, true);
    for f in [64, 256, 1024] {
        let l = layout(f);
        for p in [
            ShadingPoint::surface(
                Vec3::new(0.1, 0.2, -0.3),
                Vec3::new(0.3, 0.4, 0.5).normalize(),
            ),
            ShadingPoint::strand(Vec3::new(0.1, 0.2, -0.3), Vec3::X, None),
        ] {
            let v = vis(&l, p, &[], &tris, &Options::default());
            let worst = v.iter().cloned().fold(0.0, f32::max);
            assert!(worst < 1e-3, "F={f}: a face keeps visibility {worst}");
        }
    }
}

/// Van Oosterom & Strackee: the solid angle of a triangle seen from the origin.
fn triangle_solid_angle(a: Vec3, b: Vec3, c: Vec3) -> f64 {
    let (a, b, c) = (a.as_dvec3(), b.as_dvec3(), c.as_dvec3());
    let (la, lb, lc) = (a.length(), b.length(), c.length());
    let num = a.dot(b.cross(c)).abs();
    let den = la * lb * lc + a.dot(b) * lc + a.dot(c) * lb + b.dot(c) * la;
    2.0 * num.atan2(den)
}

#[test]
fn triangle_covers_its_exact_solid_angle() {
    let mut rng = Rng(11);
    for f in [64, 1024] {
        let l = layout(f);
        for case in 0..200 {
            let c = rng.unit() * 2.0;
            let c = Vec3::new(c.x, c.y, c.z.abs() + 0.3);
            let tri = [
                c + rng.unit() * rng.f(),
                c + rng.unit() * rng.f(),
                c + rng.unit() * rng.f(),
            ];
            let p = ShadingPoint::surface(Vec3::ZERO, Vec3::Z);
            // Two-sided: the orientation does not matter here; the part above the horizon counts.
            if tri.iter().any(|v| v.z <= 0.0) {
                continue;
            }
            let v = vis(
                &l,
                p,
                &[],
                &[Triangle {
                    v: tri,
                    two_sided: true,
                }],
                &Options::default(),
            );
            let got = removed(&l, &v);
            let want = triangle_solid_angle(tri[0], tri[1], tri[2]);
            assert!(
                (got - want).abs() < 1e-5 * want + 1e-7,
                "F={f} case {case}: {got} vs {want}"
            );
        }
    }
}

#[test]
fn strand_point_ignores_its_own_strand() {
    let l = layout(256);
    let segs = [Segment {
        p0: Vec3::new(0.0, -1.0, 0.0),
        p1: Vec3::new(0.0, 1.0, 0.0),
        width: 0.01,
        opacity: 1.0,
    }];
    let mut out = vec![0.0; 512];
    let mut ws = Workspace::default();
    let p = ShadingPoint::strand(Vec3::new(0.0, 0.0, 0.0), Vec3::Y, Some(5));
    visibility_brute_force(
        &l,
        p,
        &segs,
        Some(&[5]),
        &[],
        &Options::default(),
        &mut ws,
        &mut out,
    )
    .unwrap();
    assert!(out.iter().all(|&v| v == 1.0));
    // Another strand right through the point: bounded, no NaN, no singularity.
    let p = ShadingPoint::strand(Vec3::new(0.001, 0.0, 0.0), Vec3::X, Some(6));
    visibility_brute_force(
        &l,
        p,
        &segs,
        Some(&[5]),
        &[],
        &Options::default(),
        &mut ws,
        &mut out,
    )
    .unwrap();
    assert!(out.iter().all(|v| v.is_finite() && (0.0..=1.0).contains(v)));
    assert!(out.iter().any(|&v| v < 1.0));
}

/// A two-sided square of half-side `h` at height `z`, facing the origin, as two triangles.
fn square(h: f32, z: f32) -> [Triangle; 2] {
    let q = [
        Vec3::new(-h, -h, z),
        Vec3::new(h, -h, z),
        Vec3::new(h, h, z),
        Vec3::new(-h, h, z),
    ];
    [[q[0], q[2], q[1]], [q[0], q[3], q[2]]].map(|v| Triangle { v, two_sided: true })
}

#[test]
fn opaque_triangle_hides_strands_behind_it() {
    let l = layout(256);
    let p = ShadingPoint::surface(Vec3::ZERO, Vec3::Z);
    // A small square at height 1 partly covering a few faces, and a strand behind it at height 2.
    let tris = square(0.05, 1.0);
    let seg = Segment {
        p0: Vec3::new(-0.04, 0.0, 2.0),
        p1: Vec3::new(0.04, 0.01, 2.0),
        width: 0.01,
        opacity: 1.0,
    };
    let only_tri = vis(&l, p, &[], &tris, &Options::default());
    let both = vis(&l, p, &[seg], &tris, &Options::default());
    assert_eq!(
        only_tri, both,
        "a strand entirely behind the square changes nothing"
    );
    let off = Options {
        occluders_hide_strands: false,
        ..Default::default()
    };
    assert_ne!(only_tri, vis(&l, p, &[seg], &tris, &off));
}

#[test]
fn a_strand_in_front_of_a_triangle_darkens_only_what_the_triangle_leaves_open() {
    let l = layout(256);
    let p = ShadingPoint::surface(Vec3::ZERO, Vec3::Z);
    // A square at height 2 covering a few faces in part, and a strand in front of it at
    // height 1 that reaches past its edge on one side.
    let tris = square(0.1, 2.0);
    let inside = Segment {
        p0: Vec3::new(-0.04, 0.0, 1.0),
        p1: Vec3::new(0.04, 0.01, 1.0),
        width: 0.005,
        opacity: 1.0,
    };
    let only_tri = vis(&l, p, &[], &tris, &Options::default());
    assert!(
        only_tri.iter().any(|&v| v > 0.0 && v < 1.0),
        "the square covers faces in part"
    );
    // Every ray the strand blocks meets the square too: nothing more is blocked.
    assert_eq!(only_tri, vis(&l, p, &[inside], &tris, &Options::default()));
    // Past the square's edge the strand blocks what the square leaves open: each face it
    // crosses there loses the strand's share of the face, not of what is left of it.
    let past = Segment {
        p0: Vec3::new(0.06, -0.02, 1.0),
        p1: Vec3::new(0.3, -0.02, 1.0),
        ..inside
    };
    let alone = vis(&l, p, &[past], &[], &Options::default());
    let both = vis(&l, p, &[past], &tris, &Options::default());
    let (mut checked, mut more) = (0, 0);
    for f in 0..l.face_count() {
        let (t, s) = (only_tri[f], 1.0 - alone[f]);
        if t > 0.05 && t < 0.95 && both[f] < t {
            // At most all of what the strand covers in the face; more than the product of
            // independent layers, `t s`, where the strand lies over the open part alone.
            let lost = t - both[f];
            assert!(lost <= s + 1e-5, "face {f}: {lost} lost of {t}, strand {s}");
            checked += 1;
            more += usize::from(lost > t * s * 1.05);
        }
    }
    assert!(
        checked > 0,
        "the strand crosses a face the square covers in part"
    );
    assert!(
        more > 0,
        "the open part's strand counts against the open part"
    );
}

#[test]
fn paper_model_subtracts_and_clamps() {
    let l = layout(64);
    let p = ShadingPoint::surface(Vec3::ZERO, Vec3::Z);
    let seg = Segment {
        p0: Vec3::new(-0.1, 0.0, 1.0),
        p1: Vec3::new(0.1, 0.0, 1.0),
        width: 0.01,
        opacity: 1.0,
    };
    let opts = |strength| Options {
        model: Model::Paper { strength },
        ..Default::default()
    };
    let a = vis(&l, p, &[seg], &[], &opts(1.0));
    let dv: f64 = removed(&l, &a) / l.faces()[0].solid_angle as f64;
    // δV = s/d = 1 · 1 · 0.01 · 0.2 / 1, spread over the faces crossed.
    assert!((dv - 0.002).abs() < 1e-5, "total δV {dv}");
    let big = vis(&l, p, &[seg], &[], &opts(1e6));
    assert!(big.iter().all(|&v| v >= 0.0) && big.contains(&0.0));
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let l = layout(64);
    let mut ws = Workspace::default();
    let mut out = vec![0.0; 128];
    let good = Segment {
        p0: Vec3::ZERO,
        p1: Vec3::X,
        width: 0.01,
        opacity: 0.5,
    };
    let p = ShadingPoint::surface(Vec3::new(0.0, 0.0, -1.0), Vec3::Z);
    let o = Options::default();
    let mut run = |p: ShadingPoint, s: Segment, o: Options, out: &mut [f32]| {
        visibility_brute_force(&l, p, &[s], None, &[], &o, &mut ws, out)
    };
    assert!(run(p, good, o, &mut out).is_ok());
    for bad in [
        Segment {
            p0: Vec3::NAN,
            ..good
        },
        Segment {
            p1: Vec3::INFINITY,
            ..good
        },
        Segment { width: 0.0, ..good },
        Segment {
            width: -1.0,
            ..good
        },
        Segment {
            width: f32::NAN,
            ..good
        },
        Segment {
            opacity: 1.5,
            ..good
        },
        Segment {
            opacity: -0.1,
            ..good
        },
        Segment {
            opacity: f32::NAN,
            ..good
        },
    ] {
        assert!(run(p, bad, o, &mut out).is_err(), "{bad:?}");
    }
    for bad in [
        ShadingPoint::surface(Vec3::NAN, Vec3::Z),
        ShadingPoint::surface(Vec3::ZERO, Vec3::ZERO),
        ShadingPoint::surface(Vec3::ZERO, Vec3::new(0.0, 0.0, 2.0)),
        ShadingPoint::surface(Vec3::ZERO, Vec3::new(f32::INFINITY, 0.0, 0.0)),
        ShadingPoint {
            kind: PointKind::Strand { strand: None },
            ..ShadingPoint::surface(Vec3::ZERO, Vec3::NAN)
        },
    ] {
        assert!(run(bad, good, o, &mut out).is_err(), "{bad:?}");
    }
    for bad in [
        Options {
            strand_fraction: 0.0,
            ..o
        },
        Options {
            strand_fraction: f32::NAN,
            ..o
        },
        Options {
            max_distance: -1.0,
            ..o
        },
        Options {
            far_field: Some(f32::NAN),
            ..o
        },
        Options {
            distance_selection: Some(0.0),
            ..o
        },
        Options {
            model: Model::Paper {
                strength: f32::INFINITY,
            },
            ..o
        },
    ] {
        assert!(run(p, good, bad, &mut out).is_err(), "{bad:?}");
    }
    assert!(run(p, good, o, &mut out[..10]).is_err(), "buffer too small");
    let tri = Triangle {
        v: [Vec3::ZERO, Vec3::X, Vec3::new(f32::NAN, 0.0, 0.0)],
        two_sided: false,
    };
    assert!(visibility_brute_force(&l, p, &[], None, &[tri], &o, &mut ws, &mut out).is_err());
}

/// A triangle without area (two corners equal) hides nothing and is not even counted, with or
/// without an AO radius: its closest point used to come out 0 / 0, which no distance test
/// rejects, and the brute force then projected it while the scene's hierarchy culled it
/// (fuzz/regressions/scene_visibility/degenerate_triangle_nan_distance).
#[test]
fn triangles_without_area_hide_nothing() {
    let l = layout(133);
    let p = ShadingPoint::strand(
        Vec3::new(-3.556_396_5, -0.008_056_641, 0.687_255_86),
        Vec3::new(0.358_554_24, 0.681_253_1, -0.638_226_6).normalize(),
        None,
    );
    let (v0, v3) = (
        Vec3::splat(-0.000_244_140_63),
        Vec3::new(0.0, -38_337.508, -40.152_344),
    );
    let tris = [
        Triangle {
            v: [v0, v0, v3],
            two_sided: true,
        },
        Triangle {
            v: [v3, v0, v3],
            two_sided: false,
        },
    ];
    for max_distance in [0.938_124_66, 10.0, f32::INFINITY] {
        let o = Options {
            max_distance,
            ..Options::default()
        };
        let mut out = vec![0.0; l.face_count() * p.hemispheres()];
        let stats = visibility_brute_force(
            &l,
            p,
            &[],
            None,
            &tris,
            &o,
            &mut Workspace::default(),
            &mut out,
        )
        .unwrap();
        assert_eq!(stats.triangles, 0, "max_distance {max_distance}");
        assert!(out.iter().all(|&v| v == 1.0), "max_distance {max_distance}");
    }
}

/// A point inside another strand's capsule sees that strand's wall once in every direction,
/// as a ray leaving it does: every face is dimmed by the strand's opacity, once for the whole
/// strand however many of its segments hold the point or lie elsewhere, and other strands
/// still count on top.
#[test]
fn point_inside_another_strand_sees_its_wall_everywhere() {
    let l = layout(256);
    let p = ShadingPoint::strand(Vec3::ZERO, Vec3::X, Some(7));
    let (w, alpha) = (0.02, 0.4);
    // Strand 0 runs through the point (two segments meeting at it, both holding it) and then
    // far off to the side, where it would cover faces if it were projected.
    let through = [
        Segment {
            p0: Vec3::new(0.0, -0.5, 0.003),
            p1: Vec3::new(0.0, 0.0, 0.003),
            width: w,
            opacity: alpha,
        },
        Segment {
            p0: Vec3::new(0.0, 0.0, 0.003),
            p1: Vec3::new(0.0, 0.5, 0.003),
            width: w,
            opacity: alpha,
        },
        Segment {
            p0: Vec3::new(0.0, 0.5, 0.003),
            p1: Vec3::new(0.3, 0.5, 0.3),
            width: w,
            opacity: alpha,
        },
    ];
    let ids = [0u32, 0, 0];
    let run = |segs: &[Segment], ids: &[u32], o: &Options| {
        let mut out = vec![0.0; 2 * l.face_count()];
        visibility_brute_force(
            &l,
            p,
            segs,
            Some(ids),
            &[],
            o,
            &mut Workspace::default(),
            &mut out,
        )
        .unwrap();
        out
    };
    for o in [
        Options::default(),
        Options {
            subdivision: 2,
            ..Default::default()
        },
    ] {
        let v = run(&through, &ids, &o);
        for (f, &x) in v.iter().enumerate() {
            assert!((x - (1.0 - alpha)).abs() < 1e-6, "face {f}: {x}");
        }
        // Another strand nearby darkens the faces it covers below that.
        let mut segs = through.to_vec();
        segs.push(Segment {
            p0: Vec3::new(0.05, -0.2, 0.1),
            p1: Vec3::new(0.05, 0.2, 0.1),
            width: w,
            opacity: 1.0,
        });
        let v = run(&segs, &[0, 0, 0, 1], &o);
        assert!(v.iter().all(|&x| x <= 1.0 - alpha + 1e-6));
        assert!(
            v.iter().any(|&x| x < 0.5 * (1.0 - alpha)),
            "the other strand shows"
        );
    }
    // Its own strand never counts, however close.
    let own = ShadingPoint::strand(Vec3::ZERO, Vec3::Y, Some(0));
    let mut out = vec![0.0; 2 * l.face_count()];
    visibility_brute_force(
        &l,
        own,
        &through,
        Some(&ids),
        &[],
        &Options::default(),
        &mut Workspace::default(),
        &mut out,
    )
    .unwrap();
    assert!(out.iter().all(|&x| x == 1.0));
}
