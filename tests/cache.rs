//! The lit-visibility cache: records equal the per-sample answer where a sample lies on one,
//! the image does not depend on the order or the threads that fill it, the memory budget holds,
//! and bad samples are errors.

use glam::Vec3;
use igloo::lighting::{AreaLight, Emitter};
use igloo::{
    face_directions, BuiltinParams, BuiltinScene, Cache, CacheOptions, CacheScratch,
    HairBallParams, KajiyaKay, Layout, LayoutParams, Lighting, Material, Options, Scene,
    ShadingPoint, StrandSample, SurfaceSample, Workspace,
};
use rayon::prelude::*;
use std::sync::Arc;

struct Setup {
    scene: Arc<Scene>,
    strands: Vec<(u32, igloo::Segment)>,
    triangles: Vec<igloo::Triangle>,
    layout: Layout,
    lighting: Lighting,
}

fn setup() -> Setup {
    let built = BuiltinScene::new(&BuiltinParams {
        hair: HairBallParams {
            strands: 600,
            segments: 12,
            width: 0.012,
            opacity: 0.5,
            ..Default::default()
        },
        sphere_rings: 12,
        ground: Some(-1.9),
    });
    let strands = built.strands.segments().collect();
    let triangles = built.triangles.clone();
    let scene = Arc::new(Scene::new(built.strands, built.triangles).unwrap());
    let lighting = Lighting {
        area: vec![AreaLight {
            emitter: Emitter::Rect {
                center: Vec3::new(1.0, 4.0, 2.0),
                half_u: Vec3::new(1.0, 0.0, 0.0),
                half_v: Vec3::new(0.0, 0.0, 1.0),
                normal: Vec3::NEG_Y,
            },
            radiance: Vec3::new(3.0, 2.5, 2.0),
        }],
        ..Lighting::ambient()
    };
    Setup {
        scene,
        strands,
        triangles,
        layout: Layout::new(LayoutParams::new(64)).unwrap(),
        lighting,
    }
}

fn opts() -> Options {
    Options::default()
}

fn cache(s: &Setup, config: CacheOptions) -> Cache {
    Cache::new(
        s.scene.clone(),
        s.layout.clone(),
        s.lighting.clone(),
        opts(),
        config,
    )
    .unwrap()
}

/// The per-sample answer: the igloo query, the light and the material at `point`.
fn per_sample(s: &Setup, point: ShadingPoint, material: &Material, wo: Vec3) -> Vec3 {
    per_sample_with(s, &opts(), point, material, wo)
}

fn per_sample_with(
    s: &Setup,
    opts: &Options,
    point: ShadingPoint,
    material: &Material,
    wo: Vec3,
) -> Vec3 {
    let n = s.layout.face_count() * point.hemispheres();
    let (mut vis, mut inc) = (vec![0.0; n], vec![Vec3::ZERO; n]);
    let mut ws = Workspace::default();
    s.scene
        .visibility(&s.layout, point, opts, &mut ws, &mut vis)
        .unwrap();
    s.lighting
        .incident(&s.layout, point, opts, &mut inc)
        .unwrap();
    let faces = face_directions(&s.layout, point, opts);
    material.shade(point.axis, wo, &faces, &vis, &inc)
}

fn fiber() -> Material {
    Material::Fiber(igloo::Fiber::from_melanin(1.3, 0.0).unwrap())
}

/// [`fiber`] scattering the light once.
fn once() -> Material {
    let Material::Fiber(mut f) = fiber() else {
        unreachable!()
    };
    f.multiple_scattering = false;
    Material::Fiber(f)
}

fn kajiya_kay() -> Material {
    Material::KajiyaKay(KajiyaKay::new(Vec3::new(0.6, 0.4, 0.3), Vec3::splat(0.3), 40.0).unwrap())
}

fn close(a: Vec3, b: Vec3, rel: f32) -> bool {
    (a - b).abs().max_element() <= rel * b.abs().max_element().max(1e-3)
}

/// A tuft whose vertices lie on the lattice of spacing 1/8 (exact in binary), each strand's
/// root on a vertex no other strand passes through, over [`setup`]'s ground and lights.
fn lattice_setup() -> Setup {
    let base = setup();
    let eighth = 0.125;
    let mut points = Vec::new();
    let mut counts = Vec::new();
    for i in 0..6 {
        for j in 0..6 {
            let mut p = Vec3::new(i as f32 - 2.5, 0.0, j as f32 - 2.5) * (4.0 * eighth);
            for k in 0..6u32 {
                points.push(p);
                // A lean that turns from strand to strand and along each.
                let lean = match (i + j + k) % 4 {
                    0 => Vec3::new(1.0, 0.0, 0.0),
                    1 => Vec3::new(0.0, 0.0, 1.0),
                    2 => Vec3::new(-1.0, 0.0, 0.0),
                    _ => Vec3::ZERO,
                };
                p += (Vec3::new(0.0, 2.0, 0.0) + lean) * eighth;
            }
            counts.push(6);
        }
    }
    let strands = igloo::Strands {
        widths: vec![0.01; points.len()],
        opacities: vec![0.6; counts.len()],
        points,
        counts,
    };
    let segments = strands.segments().collect();
    let triangles = base.triangles.clone();
    Setup {
        scene: Arc::new(Scene::new(strands, triangles.clone()).unwrap()),
        strands: segments,
        triangles,
        ..base
    }
}

#[test]
fn a_sample_on_a_record_shades_as_the_per_sample_query() {
    let s = lattice_setup();
    let wo = Vec3::new(0.3, 0.2, 1.0).normalize();
    let mut scratch = CacheScratch::default();
    // Along the strands (the default) a root is its strand's first record; on the lattice
    // (here of spacing 1/8) a root lies on a vertex and is the strand point nearest it, so the
    // vertex's record is the root's answer; either way the sample (its fraction 0) reads it.
    for strand_contrast in [0.0, f32::INFINITY] {
        // Every face its own bin: the fiber scattering once sees the faces themselves (their
        // light kept in 8 bits, each rounded up or down at random by up to a step, 1.2% near
        // the brightest: its lobes' sums within 1%); with the light between fibers, which
        // reads the visibility of each two adjacent bins, near them.
        let fine = cache(
            &s,
            CacheOptions {
                azimuth_bins: 1 << 16,
                strand_contrast,
                ..Default::default()
            },
        );
        // One bin a ring: exact for Kajiya-Kay at a sample whose tangent is its record's, for
        // its lobes depend on the angle from the strand alone, but for the light's rounding
        // (within 1% over a specular lobe of a few rings).
        let coarse = cache(
            &s,
            CacheOptions {
                azimuth_bins: 1,
                strand_contrast,
                ..Default::default()
            },
        );
        let mut checked = 0;
        for (i, (strand, seg)) in s.strands.iter().enumerate().step_by(5) {
            let sample = StrandSample {
                segment: i as u32,
                u: 0.0,
                spacing: 0.125,
            };
            let point = ShadingPoint::strand(seg.p0, (seg.p1 - seg.p0).normalize(), Some(*strand));
            for (fiber, within) in [(once(), 1e-2), (fiber(), 2e-2)] {
                let want = per_sample(&s, point, &fiber, wo);
                let got = fine
                    .shade_strand(&sample, &fiber, wo, &mut scratch)
                    .unwrap();
                assert!(
                    close(got, want, within),
                    "{fiber:?} at strand {strand} ({strand_contrast}): {got} vs {want}"
                );
            }
            let want = per_sample(&s, point, &kajiya_kay(), wo);
            let got = coarse
                .shade_strand(&sample, &kajiya_kay(), wo, &mut scratch)
                .unwrap();
            assert!(
                close(got, want, 1e-2),
                "Kajiya-Kay at strand {strand} ({strand_contrast}): {got} vs {want}"
            );
            checked += 1;
        }
        assert_eq!(checked, 36);
    }
    // A triangle's first corner is its lattice's first record: on the layout's own faces, the
    // per-sample answer there; on four times as many, the per-sample answer on those.
    let s = setup();
    for factor in [1, 4] {
        let config = CacheOptions {
            surface_face_factor: factor,
            ..Default::default()
        };
        let faces = s.layout.face_count() as u32 * factor;
        let fine = Setup {
            scene: s.scene.clone(),
            strands: Vec::new(),
            triangles: s.triangles.clone(),
            layout: Layout::new(LayoutParams::new(faces)).unwrap(),
            lighting: s.lighting.clone(),
        };
        surface_corners_are_the_per_sample_answers(&cache(&s, config), &fine);
    }
}

/// At every 53rd triangle's first corner `cache` answers as a query per sample on `s`.
fn surface_corners_are_the_per_sample_answers(cache: &Cache, s: &Setup) {
    let wo = Vec3::new(0.3, 0.2, 1.0).normalize();
    let mut scratch = CacheScratch::default();
    let albedo = Vec3::new(0.8, 0.7, 0.6);
    for (i, t) in s.triangles.iter().enumerate().step_by(53) {
        let [a, b, c] = t.v;
        let n = (b - a).cross(c - a).normalize();
        let sample = SurfaceSample {
            triangle: i as u64,
            corners: t.v,
            point: a,
            normal: n,
            spacing: 0.05,
        };
        let e = cache.irradiance(&sample, &mut scratch).unwrap();
        let point = ShadingPoint::surface(a + n * (1e-4 * (1.0 + a.length())), n);
        let want = per_sample(s, point, &Material::Lambert { albedo }, wo);
        let got = albedo * e / std::f32::consts::PI;
        assert!(close(got, want, 1e-4), "triangle {i}: {got} vs {want}");
    }
}

/// Samples spread over the strands and triangles, with the same spacing for all.
fn samples(s: &Setup) -> (Vec<StrandSample>, Vec<SurfaceSample>) {
    let strands = (0..1500u32)
        .map(|k| StrandSample {
            segment: k.wrapping_mul(2_654_435_761) % s.strands.len() as u32,
            u: (k as f32 * 0.618034).fract(),
            spacing: 0.04,
        })
        .collect();
    let surfaces = (0..1500u32)
        .map(|k| {
            let i = k as usize * 7919 % s.triangles.len();
            let [a, b, c] = s.triangles[i].v;
            let (x, y) = ((k as f32 * 0.618034).fract(), (k as f32 * 0.414214).fract());
            let (x, y) = if x + y > 1.0 {
                (1.0 - x, 1.0 - y)
            } else {
                (x, y)
            };
            SurfaceSample {
                triangle: i as u64,
                corners: [a, b, c],
                point: a + (b - a) * x + (c - a) * y,
                normal: (b - a).cross(c - a).normalize(),
                spacing: 0.04,
            }
        })
        .collect();
    (strands, surfaces)
}

fn answers(cache: &Cache, strands: &[StrandSample], surfaces: &[SurfaceSample]) -> Vec<Vec3> {
    let wo = Vec3::new(-0.2, 0.4, 1.0).normalize();
    let mut out: Vec<Vec3> = strands
        .par_iter()
        .map_init(CacheScratch::default, |sc, x| {
            cache.shade_strand(x, &fiber(), wo, sc).unwrap()
        })
        .collect();
    out.par_extend(
        surfaces
            .par_iter()
            .map_init(CacheScratch::default, |sc, x| {
                cache.irradiance(x, sc).unwrap()
            }),
    );
    out
}

#[test]
fn answers_do_not_depend_on_order_threads_or_the_budget() {
    let s = setup();
    let (strands, surfaces) = samples(&s);
    let run = |threads: usize, reversed: bool, max_bytes: usize| {
        let cache = cache(
            &s,
            CacheOptions {
                max_bytes,
                ..Default::default()
            },
        );
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let out = pool.install(|| {
            if reversed {
                let (mut a, mut b) = (strands.clone(), surfaces.clone());
                a.reverse();
                b.reverse();
                let mut out = answers(&cache, &a, &b);
                let (head, tail) = out.split_at_mut(a.len());
                head.reverse();
                tail.reverse();
                out
            } else {
                answers(&cache, &strands, &surfaces)
            }
        });
        (out, cache.stats())
    };
    let (one, full) = run(1, false, usize::MAX);
    assert!(full.records > 0 && full.dropped == 0);
    assert!(
        full.lookups > full.computed,
        "no record was reused: {full:?}"
    );
    let (four, _) = run(4, true, usize::MAX);
    assert!(one == four, "order or threads changed an answer");
    // No memory: every record is computed for its sample and dropped; the same answers.
    let (none, stats) = run(3, false, 0);
    assert_eq!((stats.records, stats.bytes), (0, 0));
    assert_eq!(stats.dropped, stats.computed);
    assert!(one == none, "the budget changed an answer");
    // A budget of a tenth: it holds.
    let (some, stats) = run(2, false, full.bytes / 10);
    assert!(stats.bytes <= full.bytes / 10 && stats.records > 0 && stats.dropped > 0);
    assert!(one == some);
}

#[test]
fn strand_light_is_what_shade_strand_shades() {
    // The bins a host shading strands itself receives: the material over them is
    // shade_strand's answer, and at a record's own point their light sums to the per-face
    // light (merging faces into bins keeps the total).
    let s = lattice_setup();
    let mut scratch = CacheScratch::default();
    let wo = Vec3::new(0.3, 0.2, 1.0).normalize();
    for (i, (strand, seg)) in s.strands.iter().enumerate().step_by(5) {
        let cache = cache(
            &s,
            CacheOptions {
                strand_contrast: [0.0, f32::INFINITY][i % 2],
                ..Default::default()
            },
        );
        let sample = StrandSample {
            segment: i as u32,
            u: 0.0,
            spacing: 0.125,
        };
        let axis = (seg.p1 - seg.p0).normalize();
        // The light with the visibility folded in: a material that scatters once (the fiber
        // without its light between fibers, which needs the visibility apart) shades it with
        // a visibility of 1 as shade_strand does.
        let Material::Fiber(mut once) = fiber() else {
            unreachable!()
        };
        once.multiple_scattering = false;
        let once = Material::Fiber(once);
        let shaded = cache
            .shade_strand(&sample, &once, wo, &mut scratch)
            .unwrap();
        let (faces, light) = cache.strand_light(&sample, &mut scratch).unwrap();
        let (faces, light) = (faces.to_vec(), light.to_vec());
        assert_eq!(faces.len(), cache.strand_light_len());
        let ones = vec![1.0; faces.len()];
        let folded = once.shade(axis, wo, &faces, &ones, &light);
        assert!(close(folded, shaded, 1e-5), "{folded} vs {shaded}");
        let total: Vec3 = faces
            .iter()
            .zip(&light)
            .map(|(f, &l)| l * f.solid_angle)
            .sum();
        let point = ShadingPoint::strand(seg.p0, axis, Some(*strand));
        let n = 2 * s.layout.face_count();
        let (mut vis, mut inc) = (vec![0.0; n], vec![Vec3::ZERO; n]);
        s.scene
            .visibility(
                &s.layout,
                point,
                &opts(),
                &mut Workspace::default(),
                &mut vis,
            )
            .unwrap();
        s.lighting
            .incident(&s.layout, point, &opts(), &mut inc)
            .unwrap();
        let want: Vec3 = face_directions(&s.layout, point, &opts())
            .iter()
            .zip(vis.iter().zip(&inc))
            .map(|(f, (&v, &l))| l * (v * f.solid_angle))
            .sum();
        // Within the light's rounding: over the 158 bins, 0.5%.
        assert!(
            close(total, want, 5e-3),
            "strand {strand}: {total} vs {want}"
        );
    }
}

#[test]
fn bright_light_gives_a_bright_answer() {
    // Records keep light relative to their brightest bin: a light a million times brighter
    // gives a million times the answer (the same codes).
    let mut s = lattice_setup();
    s.lighting.environment = igloo::lighting::Environment::Constant(Vec3::new(0.2, 0.3, 0.4));
    let dim = cache(&s, CacheOptions::default());
    for light in &mut s.lighting.area {
        light.radiance *= 1e6;
    }
    s.lighting.environment = igloo::lighting::Environment::Constant(Vec3::new(2e5, 3e5, 4e5));
    let bright = cache(&s, CacheOptions::default());
    let mut scratch = CacheScratch::default();
    let wo = Vec3::new(0.3, 0.2, 1.0).normalize();
    for i in (0..s.strands.len()).step_by(7) {
        let sample = StrandSample {
            segment: i as u32,
            u: 0.5,
            spacing: 0.125,
        };
        let a = dim
            .shade_strand(&sample, &fiber(), wo, &mut scratch)
            .unwrap();
        let b = bright
            .shade_strand(&sample, &fiber(), wo, &mut scratch)
            .unwrap();
        assert!(
            b.is_finite() && close(b, a * 1e6, 2e-3),
            "segment {i}: {b} vs {a} x 1e6"
        );
    }
}

#[test]
fn cached_answers_are_near_the_per_sample_ones() {
    // Between records the cache blends; the difference from the per-sample query shrinks
    // with the spacing.
    let s = setup();
    let error = |spacing: f32| strand_difference(&s, &cache(&s, CacheOptions::default()), spacing);
    let (near, far) = (error(0.02), error(0.5));
    eprintln!("mean abs difference: spacing 0.02 {near:.5}, 0.5 {far:.5}");
    assert!(near < 0.6 * far, "spacing 0.02: {near}, 0.5: {far}");
    assert!(near < 0.01, "spacing 0.02: {near}");
}

/// Checks that refining (`fine`, against `coarse`: each a mean difference from the per-sample
/// query and a record count) took the difference below `ratio` of the unrefined one, with
/// more records.
fn assert_refined((coarse, few): (f32, usize), (fine, many): (f32, usize), ratio: f32) {
    eprintln!(
        "mean abs difference: {coarse:.5} unrefined ({few} records), {fine:.5} refined ({many})"
    );
    assert!(fine < ratio * coarse, "refined {fine}, unrefined {coarse}");
    assert!(many > few);
}

/// The mean absolute difference of `cache`'s Kajiya-Kay answers from the per-sample query's
/// at [`samples`]' first 600 strand samples, each asking for records `spacing` apart.
fn strand_difference(s: &Setup, cache: &Cache, spacing: f32) -> f32 {
    let wo = Vec3::new(0.1, 0.3, 1.0).normalize();
    let (strands, _) = samples(s);
    let (sum, count) = strands[..600]
        .par_iter()
        .map_init(CacheScratch::default, |sc, x| {
            let (strand, seg) = s.strands[x.segment as usize];
            let point = ShadingPoint::strand(
                seg.p0 + (seg.p1 - seg.p0) * x.u,
                (seg.p1 - seg.p0).normalize(),
                Some(strand),
            );
            let want = per_sample(s, point, &kajiya_kay(), wo);
            let sample = StrandSample { spacing, ..*x };
            let got = cache.shade_strand(&sample, &kajiya_kay(), wo, sc).unwrap();
            ((got - want).abs().element_sum() / 3.0, 1)
        })
        .reduce(|| (0.0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
    sum / count as f32
}

/// A square bundle of `side` x `side` vertical strands `pitch` apart (width 0.012, opacity
/// `opacity`), each of `vertices` points from height `start` in steps of `step`, under a white
/// sky with nothing else in the scene.
fn bundle(side: usize, pitch: f32, vertices: usize, start: f32, step: f32, opacity: f32) -> Setup {
    let mut points = Vec::new();
    let mut counts = Vec::new();
    let centre = (side as f32 - 1.0) * 0.5;
    for i in 0..side {
        for j in 0..side {
            let (x, z) = ((i as f32 - centre) * pitch, (j as f32 - centre) * pitch);
            for k in 0..vertices {
                points.push(Vec3::new(x, start + k as f32 * step, z));
            }
            counts.push(vertices as u32);
        }
    }
    let strands = igloo::Strands {
        widths: vec![0.012; points.len()],
        opacities: vec![opacity; counts.len()],
        points,
        counts,
    };
    let segments: Vec<_> = strands.segments().collect();
    Setup {
        scene: Arc::new(Scene::new(strands, Vec::new()).unwrap()),
        strands: segments,
        triangles: Vec::new(),
        lighting: Lighting::ambient(),
        ..setup()
    }
}

#[test]
fn dense_hair_reads_its_own_strand() {
    // A bundle of opaque strands a width apart: light falls off within a few strands of its
    // surface, so a lattice record (another strand's point near a vertex) is not a surface
    // sample's. Along the strands (the default), and mixed (the lattice, but the sample's own
    // strand where the lattice's records differ), the cache comes far nearer the per-sample
    // query there than the lattice alone.
    let s = bundle(20, 0.012, 8, 0.0, 0.1, 1.0);
    let wo = Vec3::new(0.0, 0.3, 1.0).normalize();
    let error = |strand_contrast: f32| {
        let cache = cache(
            &s,
            CacheOptions {
                strand_contrast,
                ..Default::default()
            },
        );
        let mut scratch = CacheScratch::default();
        let (mut sum, mut n) = (0.0, 0);
        // The samples on the bundle's outer strands, facing the eye.
        for (i, (strand, seg)) in s.strands.iter().enumerate() {
            if strand % 20 != 19 {
                continue;
            }
            for u in [0.2, 0.5, 0.8] {
                let point =
                    ShadingPoint::strand(seg.p0 + (seg.p1 - seg.p0) * u, Vec3::Y, Some(*strand));
                let want = per_sample(&s, point, &kajiya_kay(), wo);
                let sample = StrandSample {
                    segment: i as u32,
                    u,
                    spacing: 0.1,
                };
                let got = cache
                    .shade_strand(&sample, &kajiya_kay(), wo, &mut scratch)
                    .unwrap();
                sum += (got - want).abs().element_sum() / 3.0;
                n += 1;
            }
        }
        sum / n as f32
    };
    let lattice = error(f32::INFINITY);
    let (along, mixed) = (error(0.0), error(0.3));
    eprintln!("mean abs difference: lattice {lattice:.5}, along {along:.5}, mixed {mixed:.5}");
    assert!(
        along < 0.5 * lattice,
        "lattice {lattice}, along the strands {along}"
    );
    assert!(mixed < 0.5 * lattice, "lattice {lattice}, mixed {mixed}");
}

#[test]
fn samples_before_a_tip_read_finer_records() {
    // A bundle of strands of opacity 0.5 that all end at one height, under a white sky: near
    // the tips the light rises steeply (the open sky below the bundle), faster than linearly,
    // so that from the two records around it a sample there comes out too bright. Refined
    // where the two differ (the default) it comes out near the per-sample query.
    let s = bundle(16, 0.02, 9, 0.8, -0.1, 0.5);
    let wo = Vec3::new(0.0, 0.3, 1.0).normalize();
    let difference = |refine: u32| {
        let cache = cache(
            &s,
            CacheOptions {
                refine,
                ..Default::default()
            },
        );
        let mut scratch = CacheScratch::default();
        let (mut signed, mut abs, mut n) = (0.0, 0.0, 0);
        // Samples along each strand's last segment (its last record interval).
        for (i, (strand, seg)) in s.strands.iter().enumerate() {
            if (i + 1) % 8 != 0 {
                continue;
            }
            for k in 0..8 {
                let u = (k as f32 + 0.5) / 8.0;
                let point = ShadingPoint::strand(
                    seg.p0 + (seg.p1 - seg.p0) * u,
                    Vec3::NEG_Y,
                    Some(*strand),
                );
                let want = per_sample(&s, point, &kajiya_kay(), wo).element_sum() / 3.0;
                let sample = StrandSample {
                    segment: i as u32,
                    u,
                    spacing: 0.1,
                };
                let got = cache
                    .shade_strand(&sample, &kajiya_kay(), wo, &mut scratch)
                    .unwrap()
                    .element_sum()
                    / 3.0;
                signed += got - want;
                abs += (got - want).abs();
                n += 1;
            }
        }
        (signed / n as f32, abs / n as f32)
    };
    let (coarse, refined) = (difference(0), difference(CacheOptions::default().refine));
    eprintln!(
        "before the tips, mean and mean abs difference: refine 0 {coarse:?}, default {refined:?}"
    );
    assert!(coarse.0 > 0.0, "unrefined: {coarse:?}");
    assert!(
        refined.1 < 0.6 * coarse.1,
        "refine 0 {coarse:?}, default {refined:?}"
    );
}

#[test]
fn bad_samples_are_errors() {
    let s = setup();
    let cache = cache(&s, CacheOptions::default());
    let mut sc = CacheScratch::default();
    let good = StrandSample {
        segment: 0,
        u: 0.5,
        spacing: 0.1,
    };
    let wo = Vec3::Z;
    assert!(cache.shade_strand(&good, &fiber(), wo, &mut sc).is_ok());
    for bad in [
        StrandSample {
            segment: s.strands.len() as u32,
            ..good
        },
        StrandSample {
            u: f32::NAN,
            ..good
        },
        StrandSample {
            spacing: 0.0,
            ..good
        },
        StrandSample {
            spacing: f32::INFINITY,
            ..good
        },
    ] {
        assert!(
            cache.shade_strand(&bad, &fiber(), wo, &mut sc).is_err(),
            "{bad:?}"
        );
    }
    let t = s.triangles[0].v;
    let good = SurfaceSample {
        triangle: 0,
        corners: t,
        point: (t[0] + t[1] + t[2]) / 3.0,
        normal: (t[1] - t[0]).cross(t[2] - t[0]).normalize(),
        spacing: 0.1,
    };
    assert!(cache.irradiance(&good, &mut sc).is_ok());
    for bad in [
        SurfaceSample {
            corners: [t[0], t[0], t[1]],
            ..good
        },
        SurfaceSample {
            point: Vec3::NAN,
            ..good
        },
        SurfaceSample {
            spacing: -1.0,
            ..good
        },
    ] {
        assert!(cache.irradiance(&bad, &mut sc).is_err(), "{bad:?}");
    }
    // No bins; a surface igloo of no faces, of more than 16 times the layout's, or of more
    // than the most faces a layout may have (65,536; here 16 x 8,192).
    let bad = [(0, 1, 64), (8, 0, 64), (8, 17, 64), (8, 16, 8192)];
    for (azimuth_bins, surface_face_factor, faces) in bad {
        let config = CacheOptions {
            azimuth_bins,
            surface_face_factor,
            ..Default::default()
        };
        let layout = Layout::new(LayoutParams::new(faces)).unwrap();
        let made = Cache::new(s.scene.clone(), layout, s.lighting.clone(), opts(), config);
        assert!(made.is_err(), "{config:?}");
    }
}

#[test]
fn surface_samples_refine_where_the_records_differ() {
    // Under a sun, the strands' shadows on the ground are sharper than a coarse lattice: with
    // refinement the cache comes nearer the per-sample answer there, at a cost in records.
    // Every frame unturned, so that the sun lands in the same face everywhere and only the
    // shadows differ from point to point.
    let fixed = Options {
        rotate_frame: false,
        ..opts()
    };
    let mut s = setup();
    s.lighting = Lighting {
        distant: vec![igloo::DistantLight {
            direction: Vec3::new(0.3, 1.0, 0.2).normalize(),
            irradiance: Vec3::splat(3.0),
        }],
        ..Lighting::ambient()
    };
    // The ground triangle under `p` (x, z), by the signs of its edge functions.
    let ground = |p: Vec3| {
        s.triangles
            .iter()
            .enumerate()
            .filter(|(_, t)| t.v.iter().all(|v| (v.y + 1.9).abs() < 1e-4))
            .find(|(_, t)| {
                let e = |a: Vec3, b: Vec3| (b.x - a.x) * (p.z - a.z) - (b.z - a.z) * (p.x - a.x);
                let [a, b, c] = t.v;
                let w = [e(a, b), e(b, c), e(c, a)];
                w.iter().all(|&w| w >= 0.0) || w.iter().all(|&w| w <= 0.0)
            })
            .map(|(i, t)| (i, t.v))
            .expect("the ground holds every point under the ball")
    };
    let n = Vec3::Y;
    let error = |refine: u32| {
        // At F = 64 a face is wide and the sun's shadows soft: a low contrast to refine at.
        let config = CacheOptions {
            refine,
            contrast: 0.02,
            surface_face_factor: 1,
            ..Default::default()
        };
        let cache = Cache::new(
            s.scene.clone(),
            s.layout.clone(),
            s.lighting.clone(),
            fixed,
            config,
        )
        .unwrap();
        let mut sc = CacheScratch::default();
        let mut sum = 0.0;
        let mut count = 0;
        for k in 0..400u32 {
            let p = Vec3::new(
                2.4 * (k as f32 * 0.618034).fract() - 1.2,
                -1.9,
                2.4 * (k as f32 * 0.414214).fract() - 1.2,
            );
            let (triangle, corners) = ground(p);
            let sample = SurfaceSample {
                triangle: triangle as u64,
                corners,
                point: p,
                normal: n,
                spacing: 0.1,
            };
            let got = cache.irradiance(&sample, &mut sc).unwrap();
            let point = ShadingPoint::surface(p + n * (1e-4 * (1.0 + p.length())), n);
            let lambert = Material::Lambert { albedo: Vec3::ONE };
            let want = per_sample_with(&s, &fixed, point, &lambert, n) * std::f32::consts::PI;
            sum += (got - want).abs().element_sum() / 3.0;
            count += 1;
        }
        (sum / count as f32, cache.stats().records)
    };
    assert_refined(error(0), error(2), 0.75);
}

#[test]
fn records_without_the_visibility_apart_are_smaller_and_shade_the_same() {
    // A Kajiya-Kay strand scatters the light once: records that keep only `V · L` shade it as
    // records with the visibility apart do, in about half the memory under white light. A
    // fiber's light between fibers needs the visibility: without it the fiber receives only
    // the light that passes the hair, as if it scattered once.
    let mut s = setup();
    s.lighting = Lighting::ambient();
    let wo = Vec3::new(0.1, 0.3, 1.0).normalize();
    let (strands, _) = samples(&s);
    let kept = cache(&s, CacheOptions::default());
    let folded = cache(
        &s,
        CacheOptions {
            keep_visibility: false,
            ..Default::default()
        },
    );
    let once = once();
    let mut scratch = CacheScratch::default();
    for x in &strands {
        for m in [kajiya_kay(), once.clone()] {
            let a = kept.shade_strand(x, &m, wo, &mut scratch).unwrap();
            let b = folded.shade_strand(x, &m, wo, &mut scratch).unwrap();
            assert!(close(a, b, 2e-3), "{m:?}: {a} vs {b}");
        }
        let many = folded.shade_strand(x, &fiber(), wo, &mut scratch).unwrap();
        let single = folded.shade_strand(x, &once, wo, &mut scratch).unwrap();
        assert_eq!(many, single);
    }
    let (k, f) = (kept.stats(), folded.stats());
    assert_eq!(k.records, f.records);
    eprintln!("bytes: {} kept apart, {} folded", k.bytes, f.bytes);
    assert!(f.bytes < k.bytes * 3 / 4, "{} vs {}", f.bytes, k.bytes);
}

#[test]
fn surface_records_receive_what_the_hair_passes_forward() {
    // With the hair's forward albedo the ground under it is lit more, and more in the channel
    // the hair passes most; a surface point the hair does not cover is unchanged.
    let s = setup();
    let (_, surfaces) = samples(&s);
    let grey = cache(&s, CacheOptions::default());
    let forward = Vec3::new(0.35, 0.2, 0.07);
    let through = cache(
        &s,
        CacheOptions {
            hair_forward: forward,
            ..Default::default()
        },
    );
    let mut scratch = CacheScratch::default();
    let (mut a, mut b) = (Vec3::ZERO, Vec3::ZERO);
    for x in &surfaces {
        let g = grey.irradiance(x, &mut scratch).unwrap();
        let t = through.irradiance(x, &mut scratch).unwrap();
        assert!(t.cmpge(g * (1.0 - 1e-5)).all(), "{t} vs {g}");
        (a, b) = (a + g, b + t);
    }
    let gain = b / a;
    assert!(
        gain.x > gain.y && gain.y > gain.z && gain.z >= 1.0,
        "{gain}"
    );
    assert!(gain.x > 1.01, "{gain}");
    let bad = Cache::new(
        s.scene.clone(),
        s.layout.clone(),
        s.lighting.clone(),
        opts(),
        CacheOptions {
            hair_forward: Vec3::new(1.5, 0.0, 0.0),
            ..Default::default()
        },
    );
    assert!(bad.is_err());
}

#[test]
fn samples_between_records_that_differ_blend_them() {
    // Along a strand a sample reads one of the two records it lies between, picked by its
    // weight: over many samples, the blend of the two, but the answer jumps from sample to
    // sample. With `strand_blend` 0 it shades both and blends them: the same mean along the
    // strand, without the jumps.
    let s = setup();
    let wo = Vec3::new(0.1, 0.3, 1.0).normalize();
    let pick = cache(&s, CacheOptions::default());
    let blend = cache(
        &s,
        CacheOptions {
            strand_blend: 0.0,
            ..Default::default()
        },
    );
    let mut scratch = CacheScratch::default();
    let material = kajiya_kay();
    let (mut jumps, mut mean) = ([0.0f32; 2], [0.0f32; 2]);
    let n = 400;
    for segment in (0..s.strands.len() as u32).step_by(97) {
        for (k, cache) in [&pick, &blend].into_iter().enumerate() {
            let mut last: Option<f32> = None;
            for i in 0..n {
                let sample = StrandSample {
                    segment,
                    u: (i as f32 + 0.5) / n as f32,
                    spacing: 0.02,
                };
                let l = cache
                    .shade_strand(&sample, &material, wo, &mut scratch)
                    .unwrap()
                    .element_sum();
                if let Some(last) = last {
                    jumps[k] += (l - last).abs();
                }
                mean[k] += l / n as f32;
                last = Some(l);
            }
        }
    }
    eprintln!(
        "picked: jumps {} mean {}; blended: {} {}",
        jumps[0], mean[0], jumps[1], mean[1]
    );
    assert!(jumps[1] < 0.2 * jumps[0], "{jumps:?}");
    assert!((mean[1] - mean[0]).abs() <= 0.01 * mean[0], "{mean:?}");
}

#[test]
fn strands_refine_where_their_records_differ() {
    // With `strand_refine`, a sample in any interval whose two records differ reads records
    // of a finer spacing there, as before a strand's tip: nearer the per-sample query, from
    // more records.
    let s = setup();
    let error = |strand_refine: f32| {
        let cache = cache(
            &s,
            CacheOptions {
                strand_refine,
                strand_blend: 0.0,
                ..Default::default()
            },
        );
        (strand_difference(&s, &cache, 0.4), cache.stats().records)
    };
    assert_refined(error(f32::INFINITY), error(0.05), 0.7);
}

#[test]
fn a_small_light_lights_a_bin_from_its_own_direction() {
    // A sun lights one face of a bin of many: the record keeps where in the bin its light
    // arrives, so that the fiber's narrow lobes see it from there and not from the bin's
    // centre. At a record's own point (a strand's root) the cache then shades the once-
    // scattering fiber as the per-sample query does, with two bins a ring (faces of up to
    // 180 degrees) as with a bin a face.
    let mut s = lattice_setup();
    s.lighting = Lighting {
        distant: vec![igloo::DistantLight {
            direction: Vec3::new(0.2, 0.4, 1.0).normalize(),
            irradiance: Vec3::splat(3.0),
        }],
        ..Default::default()
    };
    let wo = Vec3::new(0.3, 0.2, 1.0).normalize();
    let coarse = cache(
        &s,
        CacheOptions {
            azimuth_bins: 2,
            ..Default::default()
        },
    );
    let mut scratch = CacheScratch::default();
    let (mut worst, mut lit) = (0.0f32, 0);
    for (i, (strand, seg)) in s.strands.iter().enumerate().step_by(5) {
        let sample = StrandSample {
            segment: i as u32,
            u: 0.0,
            spacing: 0.125,
        };
        let point = ShadingPoint::strand(seg.p0, (seg.p1 - seg.p0).normalize(), Some(*strand));
        let want = per_sample(&s, point, &once(), wo);
        let got = coarse
            .shade_strand(&sample, &once(), wo, &mut scratch)
            .unwrap();
        if want.max_element() > 1e-3 {
            lit += 1;
            worst = worst.max((got - want).abs().max_element() / want.max_element());
        }
    }
    eprintln!("{lit} lit roots, worst relative difference {worst:.4}");
    assert!(lit >= 10, "{lit}");
    assert!(worst < 2e-3, "{worst}");
}
