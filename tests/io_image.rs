//! The environment-map loaders against the real maps in shared/data and small files written
//! here.
#![cfg(any(feature = "exr", feature = "hdr"))]

use igloo::io::{image, Image, LoadLimits};
use std::path::{Path, PathBuf};

#[allow(dead_code)]
fn data(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data")
        .join(rel)
}

#[allow(dead_code)]
fn temp_path(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("io_image");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[allow(dead_code)]
#[track_caller]
fn assert_error(err: igloo::io::Error, file: &str, what: &str) {
    let text = err.to_string();
    assert!(text.contains(file), "error does not name {file}: {text}");
    assert!(text.contains(what), "error lacks '{what}': {text}");
}

/// What the independent decoder said about a map.
#[allow(dead_code)]
struct Facts {
    file: &'static str,
    width: u32,
    height: u32,
    max: f32,
    /// Per-channel means (R, G, B), printed to 6 decimals.
    mean: [f64; 3],
    /// (x, y, RGB) of a few pixels, exact.
    pixels: [(usize, usize, [f32; 3]); 3],
}

#[allow(dead_code)]
fn check(image: &Image, facts: &Facts) {
    assert_eq!(
        (image.width, image.height),
        (facts.width, facts.height),
        "{}",
        facts.file
    );
    assert_eq!(image.pixels.len(), (facts.width * facts.height) as usize);
    let max = image.pixels.iter().flatten().fold(0.0f32, |m, &v| m.max(v));
    assert_eq!(max, facts.max, "{}", facts.file);
    for c in 0..3 {
        let mean =
            image.pixels.iter().map(|p| f64::from(p[c])).sum::<f64>() / image.pixels.len() as f64;
        // The reference sums the same exactly decoded values in doubles; it was printed to 6
        // decimals, so the two agree to 5e-7 plus rounding.
        assert!(
            (mean - facts.mean[c]).abs() < 1e-6,
            "{} channel {c}: mean {mean}, expected {}",
            facts.file,
            facts.mean[c]
        );
    }
    for (x, y, rgb) in facts.pixels {
        assert_eq!(
            image.pixels[y * facts.width as usize + x],
            rgb,
            "{} ({x}, {y})",
            facts.file
        );
    }
    assert!(image
        .pixels
        .iter()
        .flatten()
        .all(|v| v.is_finite() && *v >= 0.0));
}

// The numbers below come from independent pure-Python decoders (struct + zlib, written for
// this test: EXR ZIP with its predictor and byte interleave and f16 via struct's 'e'; Radiance
// new-style RLE with value = m × 2^(e − 136)), and agree with shared/data/SOURCES.md (studio
// max 118.4 mean 0.256, sunrise max 33,664 mean 0.469, forest max 1,010.5 mean 0.562,
// StinsonBeach max ≈ 29,568).
#[allow(dead_code)]
const BLENDER: [Facts; 3] = [
    Facts {
        file: "studio",
        width: 1024,
        height: 512,
        max: 118.375,
        mean: [0.229647, 0.259988, 0.278698],
        pixels: [
            (0, 0, [0.002_182_006_8, 0.002_695_083_6, 0.003_286_361_7]),
            (709, 234, [111.0, 110.5, 114.875]),
            (1023, 511, [0.200_317_38, 0.246_215_82, 0.259_277_34]),
        ],
    },
    Facts {
        file: "sunrise",
        width: 1024,
        height: 512,
        max: 33664.0,
        mean: [0.475865, 0.494100, 0.436577],
        pixels: [
            (0, 0, [0.062_805_176, 0.120_605_47, 0.243_164_06]),
            (613, 233, [30896.0, 30368.0, 30624.0]),
            (1023, 511, [0.059_753_418, 0.060_913_086, 0.000_668_048_86]),
        ],
    },
    Facts {
        file: "forest",
        width: 1024,
        height: 512,
        max: 1010.5,
        mean: [0.510292, 0.546371, 0.627810],
        pixels: [
            (0, 0, [1.336_914_1, 1.577_148_4, 2.291_015_6]),
            (613, 199, [1010.5, 943.0, 895.5]),
            (1023, 511, [0.072_265_625, 0.041_809_082, 0.023_529_053]),
        ],
    },
];

#[cfg(feature = "exr")]
mod exr_files {
    use super::*;

    #[test]
    fn blender_zip_half_maps() {
        for facts in &BLENDER {
            let path = data(&format!("hdri/blender_{}_1k_zip_half.exr", facts.file));
            let img = image::load_exr(&path, &LoadLimits::default()).unwrap();
            check(&img, facts);
            // `load` dispatches on the extension; `parse_exr` reads the same bytes.
            assert_eq!(image::load(&path, &LoadLimits::default()).unwrap(), img);
            let bytes = std::fs::read(&path).unwrap();
            assert_eq!(
                image::parse_exr(&bytes, &path, &LoadLimits::default()).unwrap(),
                img
            );
        }
    }

    #[test]
    fn dwab_originals_match_the_zip_copies() {
        // The ZIP copies are OpenEXR's decoding of the originals with negatives clamped to 0,
        // which the loader does too. The `exr` crate's DWAB decoder (1.74.3) does not match
        // OpenEXR's bit for bit: measured, about 380 of the 1.57 M samples of each map differ,
        // by at most 0.5 % (studio 375 samples, max 0.46 %; sunrise 378, 0.32 %; forest 392,
        // 0.48 %), and the means agree to 1e-6. The bounds below leave a margin of 2 to 4.
        for facts in &BLENDER {
            let dwab = image::load_exr(
                &data(&format!("hdri/original_dwab/{}.exr", facts.file)),
                &LoadLimits {
                    allow_dwa: true,
                    ..LoadLimits::default()
                },
            )
            .unwrap();
            // Refused by default, with the reason.
            let err = image::load_exr(
                &data(&format!("hdri/original_dwab/{}.exr", facts.file)),
                &LoadLimits::default(),
            )
            .unwrap_err();
            assert!(
                err.message.contains("DWAB") && err.message.contains("allow_dwa"),
                "{err}"
            );
            let zip = image::load_exr(
                &data(&format!("hdri/blender_{}_1k_zip_half.exr", facts.file)),
                &LoadLimits::default(),
            )
            .unwrap();
            assert_eq!((dwab.width, dwab.height), (facts.width, facts.height));
            let samples = || {
                dwab.pixels
                    .iter()
                    .flatten()
                    .zip(zip.pixels.iter().flatten())
            };
            let differ = samples().filter(|(a, b)| a != b).count();
            assert!(differ < 1000, "{}: {differ} samples differ", facts.file);
            for (a, b) in samples() {
                assert!(
                    (a - b).abs() <= 0.01 * b.abs().max(1e-6),
                    "{}: {a} against {b}",
                    facts.file
                );
            }
            for c in 0..3 {
                let mean = dwab.pixels.iter().map(|p| f64::from(p[c])).sum::<f64>()
                    / dwab.pixels.len() as f64;
                assert!(
                    (mean - facts.mean[c]).abs() < 3e-6,
                    "{}: mean {mean}",
                    facts.file
                );
            }
        }
    }

    #[test]
    fn pixel_limit_is_checked_from_the_header() {
        let path = data("hdri/blender_studio_1k_zip_half.exr");
        let limits = LoadLimits {
            max_pixels: 1024 * 512 - 1,
            ..LoadLimits::default()
        };
        assert_error(
            image::load_exr(&path, &limits).unwrap_err(),
            "blender_studio_1k_zip_half.exr",
            "limit",
        );
    }

    #[test]
    fn orientation_sample_types_and_bad_values() {
        use exr::prelude::{f16, write_rgb_file};
        let path = temp_path("mixed.exr");
        // R as f16, G as f32, B as u32; row 0 is the top; some values to clean up.
        write_rgb_file(&path, 3, 2, |x, y| {
            let v = (10 * y + x) as f32;
            let g = match (x, y) {
                (1, 0) => f32::NAN,
                (2, 0) => -1.0,
                (0, 1) => f32::INFINITY,
                _ => v + 0.5,
            };
            (f16::from_f32(v), g, (x + y) as u32)
        })
        .unwrap();
        let img = image::load_exr(&path, &LoadLimits::default()).unwrap();
        assert_eq!((img.width, img.height), (3, 2));
        assert_eq!(
            img.pixels,
            vec![
                [0.0, 0.5, 0.0],
                [1.0, 0.0, 1.0],
                [2.0, 0.0, 2.0],
                [10.0, 0.0, 1.0],
                [11.0, 11.5, 2.0],
                [12.0, 12.5, 3.0],
            ]
        );
    }

    #[test]
    fn missing_channels_are_a_clear_error() {
        use exr::prelude::{Image as ExrImage, SpecificChannels, WritableImage};
        let path = temp_path("luminance.exr");
        let channels = SpecificChannels::build()
            .with_channel("Y")
            .with_pixel_fn(|_| (0.5f32,));
        ExrImage::from_channels((4, 2), channels)
            .write()
            .to_file(&path)
            .unwrap();
        let err = image::load_exr(&path, &LoadLimits::default()).unwrap_err();
        assert_error(
            err,
            "luminance.exr",
            "no layer has R, G and B channels (channels: Y)",
        );
    }

    #[test]
    fn truncated_and_foreign_files_are_errors() {
        let path = data("hdri/blender_studio_1k_zip_half.exr");
        let bytes = std::fs::read(&path).unwrap();
        for len in [0, 3, 4, 100, 300, bytes.len() / 2, bytes.len() - 1] {
            let err = image::parse_exr(&bytes[..len], Path::new("cut.exr"), &LoadLimits::default())
                .expect_err(&format!("a {len}-byte prefix decoded"));
            assert_error(err, "cut.exr", "");
        }
        let hdr = std::fs::read(data("hdri/StinsonBeach.hdr")).unwrap();
        let err = image::parse_exr(&hdr, Path::new("not.exr"), &LoadLimits::default()).unwrap_err();
        assert_error(err, "not.exr", "OpenEXR");
        let err = image::load_exr(Path::new("/nonexistent/none.exr"), &LoadLimits::default())
            .unwrap_err();
        assert_error(err, "none.exr", "cannot read");
    }
}

#[cfg(feature = "hdr")]
mod hdr_files {
    use super::*;

    #[test]
    fn stinson_beach() {
        let path = data("hdri/StinsonBeach.hdr");
        let img = image::load_hdr(&path, &LoadLimits::default()).unwrap();
        // Resolution line `-Y 512 +X 1024`.
        check(
            &img,
            &Facts {
                file: "StinsonBeach",
                width: 1024,
                height: 512,
                max: 29568.0,
                mean: [0.255317, 0.270537, 0.303034],
                pixels: [
                    (0, 0, [0.022_949_219, 0.041_503_906, 0.084_960_94]),
                    (373, 109, [27776.0, 29184.0, 29568.0]),
                    (1023, 511, [0.010_742_187_5, 0.011_230_469, 0.019_042_969]),
                ],
            },
        );
        assert_eq!(image::load(&path, &LoadLimits::default()).unwrap(), img);
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(
            image::parse_hdr(&bytes, &path, &LoadLimits::default()).unwrap(),
            img
        );
    }

    /// A flat (not run-length encoded) Radiance file: rows top first.
    fn tiny_hdr(width: usize, height: usize, rgbe: &[[u8; 4]]) -> Vec<u8> {
        let mut b =
            format!("#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y {height} +X {width}\n").into_bytes();
        b.extend(rgbe.iter().flatten());
        b
    }

    #[test]
    fn orientation_and_values() {
        // m × 2^(e − 136): e = 136 gives the mantissas themselves, e = 0 is black.
        let rgbe = [
            [1, 2, 3, 136],
            [4, 5, 6, 137],
            [0, 0, 0, 0],
            [128, 64, 32, 129],
        ];
        let img = image::parse_hdr(
            &tiny_hdr(2, 2, &rgbe),
            Path::new("t.hdr"),
            &LoadLimits::default(),
        )
        .unwrap();
        assert_eq!((img.width, img.height), (2, 2));
        assert_eq!(
            img.pixels,
            vec![
                [1.0, 2.0, 3.0],
                [8.0, 10.0, 12.0],
                [0.0; 3],
                [1.0, 0.5, 0.25]
            ]
        );
    }

    #[test]
    fn limits_truncation_and_foreign_files() {
        let limits = LoadLimits {
            max_pixels: 1000,
            ..LoadLimits::default()
        };
        let path = data("hdri/StinsonBeach.hdr");
        assert_error(
            image::load_hdr(&path, &limits).unwrap_err(),
            "StinsonBeach.hdr",
            "limit",
        );
        // A header claiming a huge image is refused before decoding.
        let huge = tiny_hdr(100_000, 100_000, &[]);
        let err =
            image::parse_hdr(&huge, Path::new("huge.hdr"), &LoadLimits::default()).unwrap_err();
        assert_error(err, "huge.hdr", "limit");

        let bytes = std::fs::read(&path).unwrap();
        for len in [0, 5, 40, 80, bytes.len() / 2, bytes.len() - 1] {
            let err = image::parse_hdr(&bytes[..len], Path::new("cut.hdr"), &LoadLimits::default())
                .expect_err(&format!("a {len}-byte prefix decoded"));
            assert_error(err, "cut.hdr", "");
        }
        let err = image::parse_hdr(
            b"P6\n1 1\n255\n\0\0\0",
            Path::new("ppm.hdr"),
            &LoadLimits::default(),
        )
        .unwrap_err();
        assert_error(err, "ppm.hdr", "Radiance");
        let err = image::load(Path::new("map.png"), &LoadLimits::default()).unwrap_err();
        assert_error(err, "map.png", "unknown image format");
    }
}
