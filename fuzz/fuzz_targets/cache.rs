//! `igloo_cache_*` with arguments decoded from arbitrary bytes: a small scene of strands and
//! one triangle, a lighting, any visibility and cache options (azimuth bins of 0, 1 or many,
//! any refinement and contrast, a memory budget of nothing, a little or plenty), then strand samples with any segment index,
//! `u`, spacing, material and view, and surface samples with any triangle id, corners, point,
//! normal and spacing.
//!
//! Checked: the status and message contract of every call; nothing written on failure; a
//! successful sample gives finite, non-negative radiance or irradiance, and a strand sample's
//! light bins are finite and non-negative; the same sample gives
//! the same bits from a second cache with no memory (whose records are computed afresh every
//! time), asked in another order; the statistics add up (kept records within the budget).
#![no_main]

use igloo_fuzz::igloo_ffi::*;
use igloo_fuzz::*;
use libfuzzer_sys::fuzz_target;

struct Owned<T>(*mut T, unsafe extern "C" fn(*mut T));

impl<T> Drop for Owned<T> {
    fn drop(&mut self) {
        // SAFETY: from its constructor, freed once.
        unsafe { (self.1)(self.0) }
    }
}

/// A sample decoded from the input.
#[derive(Debug)]
enum Sample {
    Strand {
        segment: u32,
        u: f32,
        spacing: f32,
        material: IglooMaterial,
        view: IglooVec3,
    },
    Surface {
        triangle: u64,
        corners: [IglooVec3; 3],
        point: IglooVec3,
        normal: IglooVec3,
        spacing: f32,
    },
}

fn spacing(input: &mut Input) -> f32 {
    match input.u8() % 16 {
        0 => input.float(),
        1 => 0.0,
        2 => -1.0,
        _ => input.float_in(1e-3, 2.0),
    }
}

fn sample(input: &mut Input, segments: u32) -> Sample {
    if input.bool() {
        let kind = 1 + input.below(3);
        let mut material = blank_material();
        // SAFETY: `material` is writable.
        let status = unsafe { igloo_material_default(kind, &mut material) };
        assert!(check_status(status, "igloo_material_default"));
        if input.u8() % 16 == 0 {
            material.color = input.vec3();
        }
        Sample::Strand {
            segment: match input.u8() % 16 {
                0 => input.u32(),
                1 => segments,
                _ => input.below(segments.max(1)),
            },
            u: match input.u8() % 8 {
                0 => input.float(),
                _ => input.float_in(0.0, 1.0),
            },
            spacing: spacing(input),
            material,
            view: input.unit(),
        }
    } else {
        let ground = [
            IglooVec3 {
                x: -2.0,
                y: -2.0,
                z: 0.0,
            },
            IglooVec3 {
                x: 2.0,
                y: -2.0,
                z: 0.0,
            },
            IglooVec3 {
                x: 0.0,
                y: 2.0,
                z: 0.0,
            },
        ];
        let corners = match input.u8() % 8 {
            0 => [input.point(), input.point(), input.point()],
            1 => [ground[0], ground[0], ground[1]],
            _ => ground,
        };
        // The contract: one id, one triangle. The id is the corners' bits, hashed.
        let triangle = corners
            .iter()
            .flat_map(|c| [c.x, c.y, c.z])
            .fold(0xcbf2_9ce4_8422_2325u64, |h, v| {
                (h ^ u64::from(v.to_bits())).wrapping_mul(0x0100_0000_01b3)
            });
        Sample::Surface {
            triangle,
            corners,
            point: input.point(),
            normal: match input.u8() % 8 {
                0 => input.unit(),
                1 => input.vec3(),
                _ => IglooVec3 {
                    x: 0.0,
                    y: 0.0,
                    z: if input.bool() { 1.0 } else { -1.0 },
                },
            },
            spacing: spacing(input),
        }
    }
}

/// The sample's answer from `cache`, or `None` (and nothing written) on failure.
fn ask(cache: *const IglooCache, s: &Sample) -> Option<[f32; 3]> {
    let mut out = SENTINEL_VEC3;
    // SAFETY: a live cache; every pointer is to a whole local value.
    let status = unsafe {
        match s {
            Sample::Strand {
                segment,
                u,
                spacing,
                material,
                view,
            } => igloo_cache_shade_strand(cache, *segment, *u, *spacing, material, *view, &mut out),
            Sample::Surface {
                triangle,
                corners,
                point,
                normal,
                spacing,
            } => igloo_cache_irradiance(
                cache,
                *triangle,
                corners.as_ptr(),
                *point,
                *normal,
                *spacing,
                &mut out,
            ),
        }
    };
    if !check_status(status, "igloo_cache_*") {
        assert_eq!(out, SENTINEL_VEC3, "a failed cache query wrote its output");
        return None;
    }
    let r = [out.x, out.y, out.z];
    assert!(
        r.iter().all(|c| c.is_finite() && *c >= 0.0),
        "a cache query gave {r:?} for {s:?}"
    );
    if let Sample::Strand {
        segment,
        u,
        spacing,
        ..
    } = s
    {
        strand_light(cache, *segment, *u, *spacing);
    }
    Some(r)
}

/// `igloo_cache_strand_light` at a strand sample that shaded: it succeeds, with finite,
/// non-negative light through bins of positive solid angle, and refuses a buffer one short.
fn strand_light(cache: *const IglooCache, segment: u32, u: f32, spacing: f32) {
    let mut n = 0usize;
    // SAFETY: a live cache; `n` is writable.
    let status = unsafe { igloo_cache_strand_light_len(cache, &mut n) };
    assert!(check_status(status, "igloo_cache_strand_light_len") && n > 0);
    let mut bins = vec![IglooLightBin::default(); n];
    // SAFETY: a live cache; `bins` holds `n` writable bins.
    let short =
        unsafe { igloo_cache_strand_light(cache, segment, u, spacing, bins.as_mut_ptr(), n - 1) };
    assert!(
        !check_status(short, "igloo_cache_strand_light"),
        "a short buffer was taken"
    );
    assert!(
        bins.iter().all(|b| *b == IglooLightBin::default()),
        "a failed call wrote bins"
    );
    // SAFETY: as above, the whole buffer.
    let status =
        unsafe { igloo_cache_strand_light(cache, segment, u, spacing, bins.as_mut_ptr(), n) };
    assert!(
        check_status(status, "igloo_cache_strand_light"),
        "{}",
        last_error()
    );
    for b in &bins {
        let l = [b.radiance.x, b.radiance.y, b.radiance.z];
        assert!(
            b.solid_angle > 0.0 && l.iter().all(|c| c.is_finite() && *c >= 0.0),
            "a strand light bin {b:?}"
        );
    }
}

fuzz_target!(|data: &[u8]| {
    let mut input = Input::new(data);
    // Strands: up to 6 of 2 to 6 vertices over the ground, widths and opacities in range.
    let strands = 1 + input.below(6);
    let mut points = Vec::new();
    let mut counts = Vec::new();
    for _ in 0..strands {
        let n = 2 + input.below(5);
        let mut p = input.point();
        p.z = p.z.abs() * 0.25 + 0.05;
        for _ in 0..n {
            points.push(p);
            let d = input.unit();
            p = IglooVec3 {
                x: p.x + 0.2 * d.x,
                y: p.y + 0.2 * d.y,
                z: p.z + 0.2 * d.z.abs(),
            };
        }
        counts.push(n);
    }
    let view = IglooStrands {
        points: points.as_ptr(),
        point_count: points.len(),
        vertex_counts: counts.as_ptr(),
        strand_count: counts.len(),
        widths: std::ptr::null(),
        width: input.float_in(1e-3, 0.1),
        opacities: std::ptr::null(),
        opacity: input.float_in(0.0, 1.0),
    };
    let mut scene = std::ptr::null_mut();
    // SAFETY: the arrays are valid for their counts; `scene` is writable.
    let status = unsafe { igloo_scene_new(&view, std::ptr::null(), 0, &mut scene) };
    if !check_status(status, "igloo_scene_new") {
        return;
    }
    let scene = Owned(scene, igloo_scene_free);
    if input.u8() % 4 == 0 {
        // SAFETY: a live scene no other thread uses.
        let status = unsafe { igloo_scene_add_density(scene.0, 2 + input.below(32)) };
        assert!(check_status(status, "igloo_scene_add_density"));
    }
    let segments = (points.len() - counts.len()) as u32;
    let mut lighting = std::ptr::null_mut();
    // SAFETY: `lighting` is writable; then a live lighting.
    unsafe {
        assert!(check_status(
            igloo_lighting_new(&mut lighting),
            "igloo_lighting_new"
        ));
        let status = igloo_lighting_set_constant(lighting, input.color());
        check_status(status, "igloo_lighting_set_constant");
        if input.bool() {
            let status = igloo_lighting_add_distant(
                lighting,
                input.unit(),
                input.color(),
                input.float_in(0.0, 4.0),
            );
            check_status(status, "igloo_lighting_add_distant");
        }
    }
    let lighting = Owned(lighting, igloo_lighting_free);
    let Some(layout) = Layout::new(input.face_count().min(256), input.rings()) else {
        return;
    };
    let options = input.options();
    let mut config = IglooCacheOptions {
        size: 0,
        azimuth_bins: 0,
        refine: 0,
        max_bytes: 0,
        contrast: 0.0,
        strand_contrast: 0.0,
        surface_face_factor: 0,
    };
    // SAFETY: `config` is writable.
    unsafe { igloo_cache_options_default(&mut config) };
    config.azimuth_bins = match input.u8() % 8 {
        0 => 0,
        1 => input.u32(),
        _ => 1 + input.below(16),
    };
    config.refine = match input.u8() % 8 {
        0 => input.u32(),
        1 => 0,
        _ => input.below(4),
    };
    config.contrast = match input.u8() % 8 {
        0 => input.float(),
        _ => input.float_in(0.0, 1.0),
    };
    config.max_bytes = match input.u8() % 4 {
        0 => 0,
        1 => u64::from(input.u16()) * 64,
        _ => u64::MAX,
    };
    // From what is decoded already (kept inputs decode as they did): never, always, or
    // anything `contrast` is, NaN and negative included.
    config.strand_contrast = match config.refine % 4 {
        0 => f32::INFINITY,
        1 => 0.0,
        _ => config.contrast,
    };
    // From what is decoded already: 0 (refused), 1 to 4, or 17 (refused).
    config.surface_face_factor = match config.azimuth_bins % 8 {
        0 => 0,
        7 => 17,
        b => 1 + b % 4,
    };
    // One input in 16 declares a size this library does not know (3, 19, 35 or 51), again
    // from what is decoded already.
    if config.contrast.to_bits() % 16 == 3 {
        config.size = config.contrast.to_bits() % 64;
    }
    let new_cache = |config: &IglooCacheOptions| {
        let mut cache = std::ptr::null_mut();
        // SAFETY: live scene, layout and lighting; options and config whole structs.
        let status = unsafe {
            igloo_cache_new(
                scene.0,
                layout.0,
                lighting.0,
                ptr_of(&options),
                config,
                &mut cache,
            )
        };
        if !check_status(status, "igloo_cache_new") {
            assert!(
                cache.is_null(),
                "igloo_cache_new wrote its output on failure"
            );
            return None;
        }
        Some(Owned(cache, igloo_cache_free))
    };
    let Some(cache) = new_cache(&config) else {
        return;
    };
    let Some(fresh) = new_cache(&IglooCacheOptions {
        max_bytes: 0,
        ..config
    }) else {
        panic!("a cache with no memory was refused: {}", last_error());
    };
    let samples: Vec<Sample> = (0..1 + input.below(12))
        .map(|_| sample(&mut input, segments))
        .collect();
    let answers: Vec<_> = samples.iter().map(|s| ask(cache.0, s)).collect();
    for (s, a) in samples.iter().zip(&answers).rev() {
        let b = ask(fresh.0, s);
        assert_eq!(
            a.is_some(),
            b.is_some(),
            "one cache answered, the other not"
        );
        if let (Some(a), Some(b)) = (a, b) {
            assert!(
                same_bits(a, &b),
                "the budget changed an answer: {a:?} {b:?}"
            );
        }
    }
    let mut stats = IglooCacheStats::default();
    // SAFETY: a live cache; `stats` is writable.
    assert!(check_status(
        unsafe { igloo_cache_stats(cache.0, &mut stats) },
        "igloo_cache_stats"
    ));
    assert!(
        stats.bytes <= config.max_bytes,
        "{stats:?} over {}",
        config.max_bytes
    );
    assert!(stats.computed >= stats.records && stats.computed >= stats.dropped);
    assert!(stats.lookups >= stats.computed, "{stats:?}");
});
