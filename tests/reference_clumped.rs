//! igloo's density far field against Embree under real, clumped hair: Cem Yuksel's
//! `straight.hair` (10,000 strands hanging in locks) over a ground, the ground's ambient
//! occlusion at the default preset (`Quality::Default`, `Options::preset`), the render
//! host's default setting.
//!
//! A ground point sees this hair from afar, through the far field alone: every face is a cone
//! through the density grid, many locks wide. Light passes between the locks, so a cone's
//! mean transmittance is well above `exp(-mean depth)`, and a far field that takes the cone's
//! mean density as even across it is too dark: on these points, bias -0.0128 and mean error
//! 0.0129. The grid's spread of density around each voxel brings that to +0.0001 and 0.0092.
//! The bounds (bias within 0.002, mean error 0.012) fail the even far field on both.
//!
//! The reference traces 4,096 rays per point (its own noise: about 0.006 per point, 0.0005 on
//! the mean of 192 points).

#![cfg(all(feature = "embree", feature = "hair"))]

use glam::Vec3;
use igloo::io::{hair, LoadLimits};
use igloo::{
    ambient_occlusion, Layout, LayoutParams, Options, Quality, Scene, ShadingPoint, Triangle,
    PRESET_DENSITY_RESOLUTION,
};
use igloo_embree::{EmbreeScene, StrandInput};
use rayon::prelude::*;
use std::path::Path;

/// Ground points.
const POINTS: usize = 192;
/// Reference rays per point.
const REFERENCE_RAYS: u32 = 4096;
/// The bounds on the ground's AO error (see the module's doc).
const MAX_BIAS: f32 = 0.002;
const MAX_MEAN_ABS: f32 = 0.012;

#[test]
fn ground_under_clumped_hair_matches_embree() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/hair/straight.hair");
    let strands = hair::load(&path, &LoadLimits::default())
        .expect("straight.hair (../shared/data)")
        .strands;
    // A ground 2% of the hair's diameter below its lowest point, three footprints wide.
    let (lo, hi) = strands.points.iter().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(lo, hi), &p| (lo.min(p), hi.max(p)),
    );
    let (centre, radius) = ((lo + hi) * 0.5, (hi - lo).length() * 0.5);
    let y = lo.y - 0.04 * radius;
    let s = 1.5 * (hi - lo).max_element();
    let corner = |dx: f32, dz: f32| Vec3::new(centre.x + dx * s, y, centre.z + dz * s);
    let quad = [
        corner(-1.0, -1.0),
        corner(1.0, -1.0),
        corner(1.0, 1.0),
        corner(-1.0, 1.0),
    ];
    let triangles = [[quad[0], quad[2], quad[1]], [quad[0], quad[3], quad[2]]];

    let embree = EmbreeScene::new(
        &StrandInput {
            points: &strands.points,
            counts: &strands.counts,
            widths: &strands.widths,
            opacities: &strands.opacities,
        },
        &triangles,
    )
    .expect("Embree scene");
    let scene = Scene::new(
        strands,
        triangles
            .iter()
            .map(|&v| Triangle {
                v,
                two_sided: false,
            })
            .collect(),
    )
    .unwrap()
    .with_density(PRESET_DENSITY_RESOLUTION);

    // A Fibonacci spiral over the hair's footprint and a little beyond, 1e-4 above the ground:
    // points in the locks' shadow and points that see them low over the horizon.
    let reach = 0.6 * (hi - lo).x.max((hi - lo).z);
    let points: Vec<ShadingPoint> = (0..POINTS)
        .map(|i| {
            let r = reach * ((i as f32 + 0.5) / POINTS as f32).sqrt();
            let a = i as f32 * 2.399_963;
            let p = Vec3::new(
                centre.x + r * a.cos(),
                y + 1e-4 * radius,
                centre.z + r * a.sin(),
            );
            ShadingPoint::surface(p, Vec3::Y)
        })
        .collect();
    let reference: Vec<f32> = points
        .par_iter()
        .enumerate()
        .map(|(i, p)| embree.surface_ao(p.position, p.axis, REFERENCE_RAYS, 0x5000_0000 + i as u32))
        .collect();

    let layout = Layout::new(LayoutParams::new(Quality::Default.faces())).unwrap();
    assert_eq!(scene.hair_radius(), radius);
    let opts = Options::preset(radius);
    let got: Vec<f32> = points
        .par_iter()
        .map_init(
            || (igloo::Workspace::default(), vec![0.0; layout.face_count()]),
            |(ws, v), p| {
                scene.visibility(&layout, *p, &opts, ws, v).unwrap();
                ambient_occlusion(&layout, *p, v)
            },
        )
        .collect();

    let n = POINTS as f32;
    let bias = got.iter().zip(&reference).map(|(a, b)| a - b).sum::<f32>() / n;
    let mean_abs = got
        .iter()
        .zip(&reference)
        .map(|(a, b)| (a - b).abs())
        .sum::<f32>()
        / n;
    let mean_ao = reference.iter().sum::<f32>() / n;
    eprintln!(
        "ground under straight.hair, {POINTS} points (reference mean AO {mean_ao:.4}): \
         bias {bias:+.4} (bound {MAX_BIAS}), mean abs {mean_abs:.4} (bound {MAX_MEAN_ABS})"
    );
    assert!(bias.abs() <= MAX_BIAS, "bias {bias:+.4}");
    assert!(mean_abs <= MAX_MEAN_ABS, "mean abs {mean_abs:.4}");
}
