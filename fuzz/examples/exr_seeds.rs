//! Writes the `exr` target's seeds: small RGB(A) images in every compression OpenEXR has (the
//! `exr` crate writes them all, DWAA and DWAB included), scan lines and tiles, f16, f32 and u32
//! samples, a mip-mapped file and a file with two layers. Deterministic.
//!
//! `cargo run --manifest-path fuzz/Cargo.toml --example exr_seeds` (no fuzz flags needed);
//! writes fuzz/corpus/exr/.

use exr::prelude::*;
use std::path::PathBuf;

fn out_dir() -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("corpus/exr");
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A smooth gradient with a hot spot (a sun), so that every compression has something to do
/// and the lossy ones stay close.
fn pixel(x: usize, y: usize) -> (f32, f32, f32) {
    let hot = if (x, y) == (5, 3) { 400.0 } else { 0.0 };
    (
        0.1 + x as f32 / 32.0 + hot,
        0.2 + y as f32 / 16.0,
        0.5 - 0.01 * (x + y) as f32,
    )
}

fn main() {
    let dir = out_dir();
    let size = (32, 16);
    let compressions = [
        ("none", Compression::Uncompressed),
        ("rle", Compression::RLE),
        ("zips", Compression::ZIP1),
        ("zip", Compression::ZIP16),
        ("piz", Compression::PIZ),
        ("pxr24", Compression::PXR24),
        ("b44", Compression::B44),
        ("b44a", Compression::B44A),
        ("dwaa", Compression::DWAA(None)),
        ("dwab", Compression::DWAB(None)),
    ];
    for (name, compression) in compressions {
        // f16 RGB in scan lines.
        let encoding = Encoding {
            compression,
            blocks: Blocks::ScanLines,
            line_order: LineOrder::Increasing,
        };
        let layer = Layer::new(
            size,
            LayerAttributes::named("rgb"),
            encoding,
            SpecificChannels::rgb(|p: Vec2<usize>| {
                let (r, g, b) = pixel(p.x(), p.y());
                (f16::from_f32(r), f16::from_f32(g), f16::from_f32(b))
            }),
        );
        Image::from_layer(layer)
            .write()
            .non_parallel()
            .to_file(dir.join(format!("{name}_half.exr")))
            .unwrap();
    }

    // f32 RGBA in 16x16 tiles, ZIP.
    let layer = Layer::new(
        size,
        LayerAttributes::named("rgba"),
        Encoding {
            compression: Compression::ZIP16,
            blocks: Blocks::Tiles(Vec2(16, 16)),
            line_order: LineOrder::Decreasing,
        },
        SpecificChannels::rgba(|p: Vec2<usize>| {
            let (r, g, b) = pixel(p.x(), p.y());
            (r, g, b, 1.0f32)
        }),
    );
    Image::from_layer(layer)
        .write()
        .non_parallel()
        .to_file(dir.join("tiles_rgba_float.exr"))
        .unwrap();

    // u32 samples and channels in an unusual order (B, G, R, Z), uncompressed, 8x4.
    let (w, h) = (8usize, 4usize);
    let n = w * h;
    let channels = AnyChannels::sort(smallvec::smallvec![
        AnyChannel::new("R", FlatSamples::U32((0..n as u32).collect())),
        AnyChannel::new("G", FlatSamples::F16(vec![f16::from_f32(0.25); n])),
        AnyChannel::new(
            "B",
            FlatSamples::F32((0..n).map(|i| i as f32 * 0.1).collect())
        ),
        AnyChannel::new("Z", FlatSamples::F32(vec![-1.0; n])),
    ]);
    let layer = Layer::new(
        (w, h),
        LayerAttributes::named("mixed"),
        Encoding::UNCOMPRESSED,
        channels,
    );
    Image::from_layer(layer)
        .write()
        .non_parallel()
        .to_file(dir.join("mixed_types.exr"))
        .unwrap();

    // Two layers: one without R, G, B first (the loader must find the second).
    let depth = Layer::new(
        (w, h),
        LayerAttributes::named("depth"),
        Encoding::UNCOMPRESSED,
        AnyChannels::sort(smallvec::smallvec![AnyChannel::new(
            "Z",
            FlatSamples::F32(vec![2.0; n])
        )]),
    );
    let color = Layer::new(
        (w, h),
        LayerAttributes::named("color"),
        Encoding::FAST_LOSSLESS,
        AnyChannels::sort(smallvec::smallvec![
            AnyChannel::new("R", FlatSamples::F32(vec![0.5; n])),
            AnyChannel::new("G", FlatSamples::F32(vec![f32::NAN; n])),
            AnyChannel::new("B", FlatSamples::F32(vec![-3.0; n])),
        ]),
    );
    Image::from_layers(
        ImageAttributes::new(IntegerBounds::from_dimensions((w, h))),
        smallvec::smallvec![depth, color],
    )
    .write()
    .non_parallel()
    .to_file(dir.join("two_layers.exr"))
    .unwrap();

    // Mip maps, tiled (the loader reads the largest level).
    let levels = |v: f32| {
        let sizes: Vec<_> =
            exr::meta::mip_map_levels(exr::math::RoundingMode::Down, Vec2(8, 8)).collect();
        Levels::Mip {
            level_data: sizes
                .iter()
                .map(|(_, s)| FlatSamples::F32(vec![v; s.area()]))
                .collect(),
            rounding_mode: exr::math::RoundingMode::Down,
        }
    };
    let layer = Layer::new(
        (8, 8),
        LayerAttributes::named("mips"),
        Encoding {
            compression: Compression::RLE,
            blocks: Blocks::Tiles(Vec2(4, 4)),
            line_order: LineOrder::Increasing,
        },
        AnyChannels::sort(smallvec::smallvec![
            AnyChannel::new("R", levels(0.1)),
            AnyChannel::new("G", levels(0.6)),
            AnyChannel::new("B", levels(1.0)),
        ]),
    );
    Image::from_layer(layer)
        .write()
        .non_parallel()
        .to_file(dir.join("mips_tiled.exr"))
        .unwrap();
    println!("wrote {}", dir.display());
}
