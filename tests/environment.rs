//! What a ray that escapes to an environment map sees (the background of a render): the map as
//! given, at its full resolution, filtered bilinearly, against a bilinear lookup written here in
//! double precision from the lat-long convention (OpenEXR's: +Y at the top row, longitude 0
//! toward +Z at the centre column, +π/2 toward +X at a quarter of the width).

use glam::{Mat3, Vec3};
use igloo::lighting::{AreaLight, Emitter, Environment, EnvironmentMap, Lighting};
use std::f64::consts::PI;

/// A map of `width x height` texels that differ from their neighbours everywhere: a hash per
/// texel and channel, in `[0, 4)`.
fn noise_map(width: usize, height: usize) -> Vec<[f32; 3]> {
    (0..width * height)
        .map(|i| {
            std::array::from_fn(|c| {
                let mut x = (i as u64 * 3 + c as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15);
                x ^= x >> 31;
                x = x.wrapping_mul(0xbf58_476d_1ce4_e5b9);
                x ^= x >> 29;
                (x >> 40) as f32 / (1u64 << 24) as f32 * 4.0
            })
        })
        .collect()
}

/// Map-space direction of lat-long `(u, v)`.
fn direction(u: f64, v: f64) -> Vec3 {
    let longitude = PI - 2.0 * PI * u;
    let latitude = 0.5 * PI - PI * v;
    Vec3::new(
        (latitude.cos() * longitude.sin()) as f32,
        latitude.sin() as f32,
        (latitude.cos() * longitude.cos()) as f32,
    )
}

/// The image's bilinear value toward map-space direction `d` (as given, in single precision),
/// between texel centres: wrapping in longitude, clamped in latitude.
fn bilinear(texels: &[[f32; 3]], width: usize, height: usize, d: Vec3) -> [f64; 3] {
    let (x, y, z) = (f64::from(d.x), f64::from(d.y), f64::from(d.z));
    let u = 0.5 - x.atan2(z) / (2.0 * PI);
    let v = 0.5 - y.atan2(x.hypot(z)) / PI;
    let fx = u * width as f64 - 0.5;
    let fy = (v * height as f64 - 0.5).clamp(0.0, (height - 1) as f64);
    let (x0, y0) = (fx.floor(), fy.floor());
    let (ax, ay) = (fx - x0, fy - y0);
    let column = |k: f64| (x0 + k).rem_euclid(width as f64) as usize;
    let row = |k: f64| ((y0 + k) as usize).min(height - 1);
    let at = |col: usize, row: usize, c: usize| f64::from(texels[row * width + col][c]);
    std::array::from_fn(|c| {
        let top = at(column(0.0), row(0.0), c) * (1.0 - ax) + at(column(1.0), row(0.0), c) * ax;
        let bottom = at(column(0.0), row(1.0), c) * (1.0 - ax) + at(column(1.0), row(1.0), c) * ax;
        top * (1.0 - ay) + bottom * ay
    })
}

fn to_vec3(texels: &[[f32; 3]]) -> Vec<Vec3> {
    texels.iter().map(|&t| Vec3::from_array(t)).collect()
}

/// A rectangle light that faces away from the rays' origins (at `z` below 3): they pass
/// through its back, as through every one-sided light's.
fn with_a_light(map: EnvironmentMap) -> Lighting {
    Lighting {
        area: vec![AreaLight {
            emitter: Emitter::Rect {
                center: Vec3::new(0.0, 0.0, 3.0),
                half_u: Vec3::new(2.0, 0.0, 0.0),
                half_v: Vec3::new(0.0, 2.0, 0.0),
                normal: Vec3::Z,
            },
            radiance: Vec3::splat(100.0),
        }],
        environment: Environment::Map(Box::new(map)),
        ..Default::default()
    }
}

/// Directions over the whole sphere (a spiral), and on the seam between the last column and
/// the first, and at the poles.
fn directions(n: usize) -> Vec<Vec3> {
    let golden = (5f64.sqrt() - 1.0) * 0.5;
    let mut dirs: Vec<Vec3> = (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let phi = 2.0 * PI * (i as f64 * golden).fract();
            let r = (1.0 - z * z).sqrt();
            Vec3::new((r * phi.cos()) as f32, (r * phi.sin()) as f32, z as f32)
        })
        .collect();
    for k in 0..64 {
        let v = (k as f64 + 0.5) / 64.0;
        dirs.extend([direction(0.0, v), direction(1.0, v), direction(1e-4, v)]);
    }
    dirs.extend([Vec3::Y, Vec3::NEG_Y, Vec3::NEG_Z]);
    dirs
}

/// The background equals the bilinear map everywhere, at its full resolution: a 1024 x 512
/// map prepared for 256 faces is worked at 284 x 142, whose nearest texel is off by the map's
/// whole contrast almost everywhere.
#[test]
fn background_is_the_full_map_bilinear() {
    let (w, h) = (1024, 512);
    let texels = noise_map(w, h);
    let map = EnvironmentMap::new(w, h, &to_vec3(&texels), Mat3::IDENTITY, 256).unwrap();
    let lighting = with_a_light(map);
    let eye = Vec3::new(0.3, 1.2, 2.5);
    let mut worst = 0.0f64;
    for d in directions(40_000) {
        let got = lighting.radiance(eye, d);
        let want = bilinear(&texels, w, h, d);
        for c in 0..3 {
            worst = worst.max((f64::from(got[c]) - want[c]).abs());
        }
    }
    eprintln!("worst difference from the bilinear map: {worst:.2e}");
    // Measured: 6e-7, in the texels' range of 4 (single-precision weights).
    assert!(worst < 1e-4, "worst difference {worst}");
}

/// At a texel's centre the background is that texel, for every texel of a map (up to the
/// rounding of a single-precision direction, which near the poles moves the longitude by more
/// than within a texel's width).
#[test]
fn texel_centres_give_the_texels() {
    let (w, h) = (720, 360);
    let texels = noise_map(w, h);
    let map = EnvironmentMap::new(w, h, &to_vec3(&texels), Mat3::IDENTITY, 64).unwrap();
    let lighting = with_a_light(map);
    let (mut worst, mut worst_mid) = (0.0f64, 0.0f64);
    for y in 0..h {
        let v = (y as f64 + 0.5) / h as f64;
        let latitude = 0.5 * PI - PI * v;
        for x in 0..w {
            let d = direction((x as f64 + 0.5) / w as f64, v);
            let got = lighting.radiance(Vec3::ZERO, d);
            let want = texels[y * w + x];
            // A direction rounded to single precision lies up to 6e-8 / cos(latitude) radians
            // off in longitude, 6e-8 in latitude: that fraction of a texel of each neighbour
            // can mix in (their difference at most 4).
            let off = 6e-8 * (w as f64 / (2.0 * PI) / latitude.cos() + h as f64 / PI);
            let tol = 4.0 * 2.0 * off + 1e-6;
            for c in 0..3 {
                let err = (f64::from(got[c]) - f64::from(want[c])).abs();
                assert!(
                    err <= tol,
                    "texel ({x}, {y}) channel {c}: {} vs {}",
                    got[c],
                    want[c]
                );
                worst = worst.max(err / tol);
                if latitude.abs() < 1.0 {
                    worst_mid = worst_mid.max(err);
                }
            }
        }
    }
    // Measured: 0.21 of the tolerance; within a radian of the equator, 3e-5 (of values to 4).
    eprintln!("at texel centres: {worst:.3} of the tolerance, {worst_mid:.1e} within a radian of the equator");
}

/// A rotated map: the world direction `to_world · d` sees the map at `d`.
#[test]
fn rotated_map_is_seen_through_its_rotation() {
    let (w, h) = (256, 128);
    let texels = noise_map(w, h);
    let to_world = Mat3::from_axis_angle(Vec3::new(0.3, 1.0, -0.2).normalize(), 1.1);
    let map = EnvironmentMap::new(w, h, &to_vec3(&texels), to_world, 64).unwrap();
    // At the poles a map's longitude is undefined, and a rotation's rounding picks one.
    for d in directions(5_000).into_iter().filter(|d| d.y.abs() < 0.9999) {
        let got = map.radiance(to_world * d);
        let want = bilinear(&texels, w, h, d);
        for c in 0..3 {
            // The rotation in single precision moves the direction by about 1e-7.
            assert!(
                (f64::from(got[c]) - want[c]).abs() < 1e-3,
                "{d}: {got} vs {want:?}"
            );
        }
    }
}

/// A real map: the background of the shared sunrise map is its file's pixels, bilinear, at the
/// file's resolution (1024 x 512), not the 284 x 142 the faces use.
#[cfg(feature = "exr")]
#[test]
fn background_of_a_real_map_is_its_file() {
    use igloo::io::{image, LoadLimits};
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data/hdri/blender_sunrise_1k_zip_half.exr");
    let img = image::load(&path, &LoadLimits::default()).unwrap();
    let (w, h) = (img.width as usize, img.height as usize);
    let texels: Vec<[f32; 3]> = img.pixels.clone();
    let map = EnvironmentMap::new(w, h, &to_vec3(&texels), Mat3::IDENTITY, 256).unwrap();
    let lighting = Lighting {
        environment: Environment::Map(Box::new(map)),
        ..Default::default()
    };
    for d in directions(20_000) {
        let got = lighting.radiance(Vec3::ZERO, d);
        let want = bilinear(&texels, w, h, d);
        for c in 0..3 {
            // The sun's texels reach 33,664: relative to the value, and absolute near 0.
            let tol = 1e-5 * want[c].abs() + 1e-6;
            assert!(
                (f64::from(got[c]) - want[c]).abs() <= tol,
                "{d}: {got} vs {want:?}"
            );
        }
    }
}

/// The irradiance the faces give an open surface of normal `n`, `Σ L_f ∫_f cos`, averaged over
/// `points` frames (each point's hashed azimuth), and the map's own `∫ L cos` over its texels
/// in double precision.
fn face_irradiance(
    texels: &[[f32; 3]],
    (w, h): (usize, usize),
    faces: u32,
    n: Vec3,
    points: usize,
) -> (f64, f64) {
    use igloo::scene::face_directions_into;
    use igloo::{Layout, LayoutParams, Options, ShadingPoint};
    let mut exact = 0.0f64;
    for y in 0..h {
        let theta = PI * (y as f64 + 0.5) / h as f64;
        let omega = 2.0 * PI / w as f64 * PI / h as f64 * theta.sin();
        for x in 0..w {
            let d = direction((x as f64 + 0.5) / w as f64, (y as f64 + 0.5) / h as f64);
            let cos = f64::from(d.dot(n));
            if cos > 0.0 {
                let c = texels[y * w + x];
                exact += f64::from(c[0] + c[1] + c[2]) / 3.0 * cos * omega;
            }
        }
    }
    let map = EnvironmentMap::new(w, h, &to_vec3(texels), Mat3::IDENTITY, faces as usize).unwrap();
    let lighting = Lighting {
        environment: Environment::Map(Box::new(map)),
        ..Default::default()
    };
    let layout = Layout::new(LayoutParams::new(faces)).unwrap();
    let opts = Options::default();
    let (mut incident, mut world) = (vec![Vec3::ZERO; faces as usize], Vec::new());
    let mut sum = 0.0f64;
    for i in 0..points {
        let p = Vec3::new(0.37 * i as f32, 0.0, 0.11 * (i % 17) as f32);
        let point = ShadingPoint::surface(p, n);
        lighting
            .incident(&layout, point, &opts, &mut incident)
            .unwrap();
        face_directions_into(&layout, point, &opts, &mut world);
        let e: Vec3 = world
            .iter()
            .zip(&incident)
            .map(|(f, l)| *l * f.vector_integral.dot(n))
            .sum();
        sum += f64::from(e.element_sum()) / 3.0;
    }
    (sum / points as f64, exact)
}

/// Real maps light an open surface as their texels do, at every face count, the sun's in
/// them included: the sunrise map's sun lies a few degrees above the horizon, where a delta
/// moved to a coarser texel's centre, or spread as its face's mean cosine, was off by a
/// quarter of the ground's light.
#[cfg(all(feature = "exr", feature = "hdr"))]
#[test]
fn real_maps_light_an_open_surface_as_their_texels_do() {
    use igloo::io::{image, LoadLimits};
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/hdri");
    for name in [
        "blender_sunrise_1k_zip_half.exr",
        "blender_studio_1k_zip_half.exr",
        "blender_forest_1k_zip_half.exr",
        "StinsonBeach.hdr",
    ] {
        let img = image::load(&dir.join(name), &LoadLimits::default()).unwrap();
        let size = (img.width as usize, img.height as usize);
        for n in [Vec3::Y, Vec3::new(0.6, 0.3, -0.74).normalize()] {
            for (faces, tol) in [(64, 0.03), (256, 0.012), (1024, 0.006)] {
                let (got, want) = face_irradiance(&img.pixels, size, faces, n, 64);
                assert!(
                    (got / want - 1.0).abs() < tol,
                    "{name}, normal {n}, {faces} faces: {got} against {want}"
                );
            }
        }
    }
}
