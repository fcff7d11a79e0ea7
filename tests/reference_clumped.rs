//! igloo's density far field against Embree on the ground under hair whose structure one wide
//! cone cannot see, at the default preset (`Quality::Default`, `Options::preset`), the render
//! host's default setting. A ground point sees the hair from afar, through the far field alone:
//! every face is a cone through the density grid.
//!
//! - Cem Yuksel's `straight.hair` (10,000 strands hanging in locks): light passes between the
//!   locks, so a cone's mean transmittance is well above `exp(-mean depth)`, and a far field
//!   that takes each cone's density as even across it was too dark (bias -0.0128, mean error
//!   0.0129 on these points). The grid's spread of density around each voxel brought that to
//!   +0.0001 and 0.0092; splitting the cones that bend against their neighbours' to +0.0017
//!   and 0.0031. Bounds: bias within 0.003, mean error 0.006.
//! - Fur (100,000 short strands on a ball): seen from the ground, the coat's rim is nearly
//!   opaque and the sky just beyond it clear, both inside the faces of one ring around the
//!   ball's silhouette. One cone per face gave those faces the rim's darkness (bias -0.0123,
//!   mean error 0.0123); split cones resolve the rim (-0.0019 and 0.0020). Bounds: bias
//!   within 0.003, mean error 0.004.
//!
//! The reference traces 4,096 rays per point (its own noise: about 0.006 per point, 0.0005 on
//! the mean of 192 points).

#![cfg(all(feature = "embree", feature = "hair"))]

use glam::Vec3;
use igloo::io::{hair, LoadLimits};
use igloo::{
    ambient_occlusion, BuiltinParams, BuiltinScene, Layout, LayoutParams, Options, Quality, Scene,
    ShadingPoint, Strands, Triangle, PRESET_DENSITY_RESOLUTION,
};
use igloo_embree::{EmbreeScene, StrandInput};
use rayon::prelude::*;
use std::path::Path;

/// Ground points.
const POINTS: usize = 192;
/// Reference rays per point.
const REFERENCE_RAYS: u32 = 4096;

/// The ground's AO error at `POINTS` points on a Fibonacci spiral of radius `reach` around
/// `centre`, 1e-4 of the hair's radius above the ground at height `y`: its bias and mean
/// absolute error against Embree, and the reference's mean.
fn ground_error(
    strands: Strands,
    triangles: &[[Vec3; 3]],
    centre: Vec3,
    y: f32,
    reach: f32,
    opts: impl Fn(f32) -> Options,
) -> (f32, f32, f32) {
    let embree = EmbreeScene::new(
        &StrandInput {
            points: &strands.points,
            counts: &strands.counts,
            widths: &strands.widths,
            opacities: &strands.opacities,
        },
        triangles,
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
    let radius = scene.hair_radius();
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
    let opts = opts(radius);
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
    (bias, mean_abs, reference.iter().sum::<f32>() / n)
}

/// Check `ground_error` at the preset against the bounds, naming the scene.
fn check(name: &str, error: (f32, f32, f32), max_bias: f32, max_mean_abs: f32) {
    let (bias, mean_abs, mean_ao) = error;
    eprintln!(
        "ground under {name}, {POINTS} points (reference mean AO {mean_ao:.4}): bias \
         {bias:+.4} (bound {max_bias}), mean abs {mean_abs:.4} (bound {max_mean_abs})"
    );
    assert!(bias.abs() <= max_bias, "{name}: bias {bias:+.4}");
    assert!(mean_abs <= max_mean_abs, "{name}: mean abs {mean_abs:.4}");
}

#[test]
fn ground_under_locks_matches_embree() {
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

    let reach = 0.6 * (hi - lo).x.max((hi - lo).z);
    let error = ground_error(strands, &triangles, centre, y, reach, Options::preset);
    check("straight.hair", error, 0.003, 0.006);
}

#[test]
fn ground_under_a_dense_coat_matches_embree() {
    let params = BuiltinParams::fur();
    let built = BuiltinScene::new(&params);
    let triangles: Vec<[Vec3; 3]> = built.triangles.iter().map(|t| t.v).collect();
    let y = params.ground.expect("the fur scene has a ground");
    // Under the ball and out to where it stands 25 degrees above the horizon.
    let reach = 4.0 * params.hair.radius;
    let error = ground_error(
        built.strands,
        &triangles,
        params.hair.center,
        y,
        reach,
        Options::preset,
    );
    check("fur", error, 0.003, 0.004);
}
