//! §2.1 and §2.2: the igloo layout and the tangent-plane face lookup.

use glam::Vec3;
use igloo::igloo::paper_iteration;
use igloo::{Construction, Layout, LayoutParams};
use std::f64::consts::{PI, TAU};

fn exact(f: u32) -> Layout {
    Layout::new(LayoutParams::new(f)).unwrap()
}

#[test]
fn exact_faces_have_equal_solid_angle() {
    for f in [1, 2, 7, 64, 100, 256, 1000, 1024, 4096] {
        let l = exact(f);
        assert_eq!(l.face_count(), f as usize);
        let want = TAU / f as f64;
        for r in l.rings() {
            let got = r.face_solid_angle();
            assert!(((got - want) / want).abs() < 1e-6, "F={f}: {got} vs {want}");
        }
        assert_eq!(
            l.rings().last().unwrap().cos_outer,
            0.0,
            "last ring ends at the horizon"
        );
        // The per-face integrals: Σ∫cos = π, Σ∫sin = π²/2, Σ solid angle = 2π.
        let s: f64 = l.faces().iter().map(|f| f.solid_angle as f64).sum();
        let c: f64 = l.faces().iter().map(|f| f.vector_integral.z as f64).sum();
        let sn: f64 = l.faces().iter().map(|f| f.sine_integral as f64).sum();
        assert!((s - TAU).abs() < 1e-4, "F={f}: Σω = {s}");
        assert!((c - PI).abs() < 1e-4, "F={f}: Σ∫cos = {c}");
        assert!((sn - PI * PI / 2.0).abs() < 1e-4, "F={f}: Σ∫sin = {sn}");
    }
}

#[test]
fn automatic_ring_count_gives_nearly_square_faces() {
    for f in [64, 256, 1024, 4096] {
        let l = exact(f);
        for r in &l.rings()[1..] {
            let (t0, t1) = (r.cos_inner.acos(), r.cos_outer.acos());
            let aspect = (t1 - t0) / (TAU * ((t0 + t1) / 2.0).sin() / r.faces as f64);
            assert!((0.5..2.0).contains(&aspect), "F={f}: aspect {aspect}");
        }
    }
}

/// The paper's iteration, done by hand for C = 2π/64 and N = 4:
/// θ0 = sqrt(C/π) = sqrt(1/32) = 0.176777, Δθ = (π/2 - θ0)/4 = 0.348505.
/// n=1: A1 = π (sin 0.525282 + sin 0.176777) Δθ = π (0.501457 + 0.175857) 0.348505 = 0.741564,
///      A1/C = 7.5535 -> k1 = 8, θ1 = θ0 + 8C / (π·0.677314) = 0.176777 + 0.369105 = 0.545882.
/// n=2: A2 = π (sin 0.894387 + sin 0.545882) Δθ = π (0.779825 + 0.519172) 0.348505 = 1.422221,
///      A2/C = 14.487 -> k2 = 14.
#[test]
fn paper_iteration_matches_hand_computation() {
    let c = TAU / 64.0;
    let (ks, th) = paper_iteration(c, 4);
    assert_eq!(ks[0], 1);
    assert_eq!(ks[1], 8);
    assert!((th[1] - 0.545882).abs() < 1e-5, "θ1 = {}", th[1]);
    assert_eq!(ks[2], 14);
    assert_eq!(th[4], PI / 2.0, "last ring pinned at the horizon");
    // The whole sequence, and for (2π/256, 9), from the same iteration in double precision.
    assert_eq!(ks, vec![1, 8, 14, 19, 21]);
    let (ks, _) = paper_iteration(TAU / 256.0, 9);
    assert_eq!(ks, vec![1, 7, 14, 20, 26, 31, 35, 38, 41, 42]);
}

#[test]
fn paper_layout_faces_deviate_by_a_few_percent() {
    for (f, n) in [(64, 4), (256, 9), (1024, 19)] {
        let l = Layout::new(LayoutParams {
            faces: f,
            rings: Some(n),
            construction: Construction::Paper,
            seed: 0,
        })
        .unwrap();
        let c = TAU / f as f64;
        let worst = l
            .rings()
            .iter()
            .map(|r| (r.face_solid_angle() / c - 1.0).abs())
            .fold(0.0, f64::max);
        assert!(
            worst > 0.001 && worst < 0.05,
            "F={f}: worst deviation {worst}"
        );
        // Not exactly F faces, but close.
        assert!((l.face_count() as i64 - f as i64).abs() <= 2);
    }
}

#[test]
fn ring_start_angles_are_seeded() {
    let a = Layout::new(LayoutParams {
        seed: 1,
        ..LayoutParams::new(256)
    })
    .unwrap();
    let b = Layout::new(LayoutParams {
        seed: 2,
        ..LayoutParams::new(256)
    })
    .unwrap();
    let c = Layout::new(LayoutParams {
        seed: 1,
        ..LayoutParams::new(256)
    })
    .unwrap();
    assert_ne!(a.rings()[3].phi0, b.rings()[3].phi0);
    assert_eq!(a.rings()[3].phi0, c.rings()[3].phi0);
}

#[test]
fn bad_layout_parameters_are_errors() {
    assert!(Layout::new(LayoutParams::new(0)).is_err());
    assert!(Layout::new(LayoutParams::new(u32::MAX)).is_err());
    assert!(Layout::new(LayoutParams {
        rings: Some(300),
        ..LayoutParams::new(256)
    })
    .is_err());
    assert!(Layout::new(LayoutParams {
        rings: Some(0),
        ..LayoutParams::new(256)
    })
    .is_err());
}

/// §2.2: the face found on the tangent plane is the face found by 3D angles.
#[test]
fn tangent_plane_lookup_matches_spherical_angles() {
    for f in [64, 1024] {
        let l = exact(f);
        let mut mismatches = 0;
        let mut near_boundary = 0;
        let mut state = 12345u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as f64) / (1u64 << 53) as f64
        };
        for _ in 0..100_000 {
            let z = next();
            let phi = TAU * next();
            let r = (1.0 - z * z).sqrt();
            let d = Vec3::new((r * phi.cos()) as f32, (r * phi.sin()) as f32, z as f32);
            if d.z < 1e-4 {
                continue;
            }
            let a = l.face_at_plane(d.x / d.z, d.y / d.z);
            let b = l.face_of_direction(d);
            if a != b {
                // Allowed only within 1e-5 rad of a ring or sector boundary.
                let ring = &l.rings()[l.ring_of_face(b)];
                let theta = z.acos();
                let dt = (theta - ring.cos_inner.acos())
                    .abs()
                    .min((theta - ring.cos_outer.acos()).abs());
                let u = (phi - ring.phi0) / ring.sector_angle();
                let dp = (u - u.round()).abs() * ring.sector_angle() * r;
                if dt.min(dp) < 1e-5 {
                    near_boundary += 1;
                } else {
                    mismatches += 1;
                }
            }
        }
        assert_eq!(mismatches, 0, "F={f} ({near_boundary} near boundaries)");
    }
}

/// Both constructions at a range of face counts, with the count asked for.
fn both_constructions() -> impl Iterator<Item = (u32, Layout)> {
    [1, 2, 7, 64, 256, 1024].into_iter().flat_map(|f| {
        [Construction::Exact, Construction::Paper].map(move |construction| {
            let params = LayoutParams {
                construction,
                ..LayoutParams::new(f)
            };
            (f, Layout::new(params).unwrap())
        })
    })
}

/// A subdivision tiles each face with `n²` sub-faces of exactly a `1/n²` share of its solid
/// angle, each inside it: every direction's sub-face has that direction's face as its parent.
#[test]
fn subdivision_nests_equal_sub_faces_in_each_face() {
    for (f, l) in both_constructions() {
        for n in 2..=igloo::MAX_SUBDIVISION {
            if l.face_count() * (n * n) as usize > igloo::MAX_FACES as usize {
                assert!(l.subdivision(n).is_err());
                continue;
            }
            let sub = l.subdivision(n).unwrap();
            let per = (n * n) as usize;
            assert_eq!(sub.layout.face_count(), l.face_count() * per);
            let mut seen = vec![0u32; sub.layout.face_count()];
            for (c, face) in l.faces().iter().enumerate() {
                let kids = sub.children_of(c);
                let sum: f64 = kids
                    .iter()
                    .map(|&k| sub.layout.faces()[k as usize].solid_angle as f64)
                    .sum();
                let want = face.solid_angle as f64;
                assert!(((sum - want) / want).abs() < 1e-5, "F={f} n={n} face {c}");
                for &k in kids {
                    seen[k as usize] += 1;
                    assert_eq!(sub.parent[k as usize] as usize, c);
                    let got = sub.layout.faces()[k as usize].solid_angle as f64;
                    assert!(((got * per as f64 - want) / want).abs() < 1e-5);
                }
            }
            assert!(seen.iter().all(|&s| s == 1), "F={f} n={n}: not a partition");
            // Directions spread over the hemisphere: the parent of the sub-face holding
            // each is the face holding it (the sub-faces lie inside their faces).
            for i in 0..4000u32 {
                let z = 1.0 - (i as f32 + 0.5) / 4000.0;
                let a = i as f32 * 2.399_963;
                let r = (1.0 - z * z).sqrt();
                let d = Vec3::new(r * a.cos(), r * a.sin(), z);
                let fine = sub.layout.face_of_direction(d);
                assert_eq!(
                    sub.parent[fine] as usize,
                    l.face_of_direction(d),
                    "F={f} n={n} direction {d}"
                );
            }
        }
        assert!(l.subdivision(1).is_err() && l.subdivision(5).is_err());
    }
}

#[test]
fn neighbours_lie_beside_each_face() {
    for (f, l) in both_constructions() {
        let rings = l.rings().len();
        for face in 0..l.face_count() {
            let n = l.neighbours(face).map(|n| n as usize);
            assert!(n.iter().all(|&g| g < l.face_count()), "F={f} face {face}");
            let ring = l.ring_of_face(face);
            let k = l.rings()[ring].faces as usize;
            let first = l.rings()[ring].first_face as usize;
            let d = l.faces()[face].direction;
            if k == 1 {
                // The cap's: the next ring's faces a quarter turn apart (itself alone).
                for &g in &n {
                    assert!(g == face || l.ring_of_face(g) == ring + 1, "F={f} cap {g}");
                }
                continue;
            }
            // Beside it in its ring, one sector either way.
            let j = face - first;
            assert_eq!(n[0], first + (j + k - 1) % k, "F={f} face {face}");
            assert_eq!(n[1], first + (j + 1) % k, "F={f} face {face}");
            // Inside and outside: the faces of the rings around it at its centre's azimuth.
            let at = |g: usize, r: usize| {
                let lifted = Vec3::new(d.x, d.y, 0.0).normalize();
                let c = 0.5 * (l.rings()[r].cos_inner + l.rings()[r].cos_outer);
                let s = (1.0 - c * c).sqrt() as f32;
                let probe = Vec3::new(lifted.x * s, lifted.y * s, c as f32);
                assert_eq!(g, l.face_of_direction(probe), "F={f} face {face} ring {r}");
            };
            if ring == 0 {
                assert_eq!(n[2], face, "F={f}: the first ring has none inside");
            } else {
                at(n[2], ring - 1);
            }
            if ring + 1 < rings {
                at(n[3], ring + 1);
            } else {
                assert_eq!(n[3], face, "F={f}: the horizon's ring has none outside");
            }
        }
    }
}
