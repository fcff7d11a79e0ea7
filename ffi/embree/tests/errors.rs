//! Invalid input is rejected with an error, never a panic.

use glam::Vec3;
use igloo_embree::{EmbreeScene, Error, StrandInput};

fn build(
    points: &[Vec3],
    counts: &[u32],
    widths: &[f32],
    opacities: &[f32],
    triangles: &[[Vec3; 3]],
) -> Result<EmbreeScene, Error> {
    EmbreeScene::new(
        &StrandInput {
            points,
            counts,
            widths,
            opacities,
        },
        triangles,
    )
}

fn assert_invalid(result: Result<EmbreeScene, Error>, needle: &str) {
    match result {
        Err(e @ Error::InvalidInput(_)) => {
            let text = e.to_string();
            assert!(text.contains(needle), "{text:?} should mention {needle:?}");
        }
        other => panic!("expected InvalidInput mentioning {needle:?}, got {other:?}"),
    }
}

const P: [Vec3; 3] = [Vec3::ZERO, Vec3::X, Vec3::Y];
const W: [f32; 3] = [0.01; 3];

#[test]
fn inconsistent_lengths() {
    assert_invalid(build(&P, &[2], &W, &[0.5], &[]), "sum to 2");
    assert_invalid(build(&P, &[4], &W, &[0.5], &[]), "sum to 4");
    assert_invalid(
        build(&P, &[3], &W[..2], &[0.5], &[]),
        "2 widths for 3 points",
    );
    assert_invalid(build(&P, &[3], &W, &[], &[]), "0 opacities for 1 strands");
    assert_invalid(build(&P, &[3], &W, &[0.5, 0.5], &[]), "2 opacities");
}

#[test]
fn strands_need_two_vertices() {
    assert_invalid(
        build(&P, &[2, 1], &W, &[0.5, 0.5], &[]),
        "strand 1 has 1 vertices",
    );
    assert_invalid(
        build(&P, &[0, 3], &W, &[0.5, 0.5], &[]),
        "strand 0 has 0 vertices",
    );
}

#[test]
fn non_finite_or_out_of_range_values() {
    let mut p = P;
    p[1].y = f32::NAN;
    assert_invalid(build(&p, &[3], &W, &[0.5], &[]), "point 1");
    p[1].y = f32::INFINITY;
    assert_invalid(build(&p, &[3], &W, &[0.5], &[]), "point 1");
    for bad in [-0.01, f32::NAN, f32::INFINITY] {
        assert_invalid(build(&P, &[3], &[0.01, 0.01, bad], &[0.5], &[]), "width 2");
    }
    for bad in [-0.1, 1.5, f32::NAN] {
        assert_invalid(build(&P, &[3], &W, &[bad], &[]), "opacity of strand 0");
    }
    let tri = [Vec3::ZERO, Vec3::X, Vec3::new(0.0, f32::NEG_INFINITY, 0.0)];
    assert_invalid(build(&[], &[], &[], &[], &[tri, tri]), "triangle 0");
}

#[test]
fn valid_edge_cases_are_accepted() {
    // Empty scene, zero widths, opacity 0 and 1, repeated points, only triangles.
    assert!(build(&[], &[], &[], &[], &[]).is_ok());
    assert!(build(&P, &[3], &[0.0; 3], &[0.5], &[]).is_ok());
    assert!(build(&P, &[3], &W, &[0.0], &[]).is_ok());
    assert!(build(&P, &[3], &W, &[1.0], &[]).is_ok());
    assert!(build(&[Vec3::ONE; 2], &[2], &W[..2], &[0.5], &[]).is_ok());
    assert!(build(&[], &[], &[], &[], &[[Vec3::ZERO; 3]]).is_ok());
}

#[test]
fn errors_are_std_errors() {
    let e: Box<dyn std::error::Error> = Box::new(Error::InvalidInput("x".into()));
    assert_eq!(e.to_string(), "invalid input: x");
}
