//! The cyHair loader against the real `straight.hair` and against small files written here,
//! valid and broken.
#![cfg(feature = "hair")]

use glam::Vec3;
use igloo::io::{hair, LoadLimits};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

fn data(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data")
        .join(rel)
}

fn temp_file(name: &str, bytes: &[u8]) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("io_hair");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    path
}

/// A cyHair file to write: header fields and whichever arrays are `Some`.
#[derive(Clone)]
struct HairFile {
    hair_count: u32,
    point_count: u32,
    /// Extra flag bits beyond those the arrays imply.
    extra_flags: u32,
    d_segments: u32,
    d_thickness: f32,
    d_transparency: f32,
    d_color: [f32; 3],
    segments: Option<Vec<u16>>,
    points: Option<Vec<[f32; 3]>>,
    thickness: Option<Vec<f32>>,
    transparency: Option<Vec<f32>>,
    colors: Option<Vec<[f32; 3]>>,
}

impl HairFile {
    /// Two strands (2 and 3 segments) with every array present.
    fn full() -> HairFile {
        HairFile {
            hair_count: 2,
            point_count: 7,
            extra_flags: 0,
            d_segments: 0,
            d_thickness: 1.0,
            d_transparency: 0.0,
            d_color: [1.0; 3],
            segments: Some(vec![2, 3]),
            points: Some(
                (0..7)
                    .map(|i| [i as f32, 10.0 + i as f32, 20.0 + i as f32])
                    .collect(),
            ),
            thickness: Some(vec![0.5, 0.4, 0.3, 0.2, 0.2, 0.1, 0.1]),
            transparency: Some(vec![0.0, 0.5, 1.0, 0.25, 0.25, 0.25, 0.25]),
            colors: Some((0..7).map(|i| [0.1 * i as f32, 0.5, 1.0]).collect()),
        }
    }

    /// Three strands of 1 segment, only the points array, header defaults for the rest.
    fn points_only() -> HairFile {
        HairFile {
            hair_count: 3,
            point_count: 6,
            d_segments: 1,
            d_thickness: 0.25,
            segments: None,
            points: Some((0..6).map(|i| [i as f32, 0.0, 0.0]).collect()),
            thickness: None,
            transparency: None,
            colors: None,
            ..HairFile::full()
        }
    }

    fn bytes(&self) -> Vec<u8> {
        let mut flags = self.extra_flags;
        let arrays = [
            self.segments.is_some(),
            self.points.is_some(),
            self.thickness.is_some(),
            self.transparency.is_some(),
            self.colors.is_some(),
        ];
        for (bit, present) in arrays.into_iter().enumerate() {
            flags |= (present as u32) << bit;
        }
        let mut b = b"HAIR".to_vec();
        for v in [self.hair_count, self.point_count, flags, self.d_segments] {
            b.extend(v.to_le_bytes());
        }
        for v in [self.d_thickness, self.d_transparency]
            .into_iter()
            .chain(self.d_color)
        {
            b.extend(v.to_le_bytes());
        }
        let mut info = b"written by igloo's tests".to_vec();
        info.resize(88, 0);
        b.extend(info);
        assert_eq!(b.len(), 128);
        for s in self.segments.iter().flatten() {
            b.extend(s.to_le_bytes());
        }
        let f32s = |b: &mut Vec<u8>, v: &mut dyn Iterator<Item = f32>| {
            for x in v {
                b.extend(x.to_le_bytes());
            }
        };
        f32s(&mut b, &mut self.points.iter().flatten().flatten().copied());
        f32s(&mut b, &mut self.thickness.iter().flatten().copied());
        f32s(&mut b, &mut self.transparency.iter().flatten().copied());
        f32s(&mut b, &mut self.colors.iter().flatten().flatten().copied());
        b
    }
}

fn parse(file: &HairFile) -> Result<igloo::io::SceneDescription, igloo::io::Error> {
    hair::parse(
        &file.bytes(),
        Path::new("test.hair"),
        &LoadLimits::default(),
    )
}

/// An error's text names the file and contains `what`.
#[track_caller]
fn assert_error(err: igloo::io::Error, file: &str, what: &str) -> igloo::io::Error {
    let text = err.to_string();
    assert!(text.contains(file), "error does not name {file}: {text}");
    assert!(text.contains(what), "error lacks '{what}': {text}");
    err
}

#[test]
fn straight_hair_matches_independently_checked_facts() {
    // The numbers below come from a short Python `struct` script run over the file (header
    // fields, every point, every colour), and agree with shared/data/SOURCES.md.
    let path = data("hair/straight.hair");
    let scene = hair::load(&path, &LoadLimits::default()).unwrap();
    let s = &scene.strands;
    assert_eq!(s.len(), 10_000);
    assert_eq!(s.points.len(), 160_000);
    assert!(s.counts.iter().all(|&c| c == 16), "15 segments per strand");
    assert!(s.widths.iter().all(|&w| w == 0.1f32), "d_thickness 0.1");
    let opacity = 1.0 - 0.355_777_4_f32; // d_transparency 0.35577741 as f32
    assert!(s.opacities.iter().all(|&a| (a - opacity).abs() < 1e-7));
    assert!(scene.strand_opacity_authored, "d_transparency is not 0");
    assert_eq!(scene.strand_colors.len(), 160_000);
    let blonde = Vec3::new(1.0, 0.925_490_26, 0.568_627_5);
    assert!(scene.strand_colors.iter().all(|&c| c == blonde));
    assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
    assert!(scene.meshes.is_empty() && scene.cameras.is_empty() && scene.lights.is_empty());

    // Z-up (x, y, z) -> Y-up (x, z, -y). Source bounds: x [-32.4956, 30.8987],
    // y [-33.9009, 24.0740], z [-22.7086, 63.6780]; the f32 values are exact.
    let (lo, hi) = scene.bounds().unwrap();
    assert_eq!(lo, Vec3::new(-32.495_605, -22.708_553, -24.073_988));
    assert_eq!(hi, Vec3::new(30.898_7, 63.677_96, 33.900_89));
    // First point of the file (-0.57030517, -1.6930314, 59.633011), and strand 1's root
    // (point 16) (5.4573822, -20.272669, 40.699463), turned.
    assert_eq!(
        s.points[0],
        Vec3::new(-0.570_305_17, 59.633_01, 1.693_031_4)
    );
    assert_eq!(s.points[16], Vec3::new(5.457_382, 40.699_463, 20.272_669));
    // Roots are the highest points (z 35.5..60.2 in the source): +Y up after the turn.
    assert!(s.points[0].y > s.points[15].y);

    // `io::load` dispatches on the extension to the same loader.
    let via_load = igloo::io::load(&path, &LoadLimits::default()).unwrap();
    assert_eq!(via_load.strands, scene.strands);
}

#[test]
fn every_array_is_read() {
    let scene = parse(&HairFile::full()).unwrap();
    let s = &scene.strands;
    assert_eq!(s.counts, vec![3, 4]);
    // (i, 10 + i, 20 + i) -> (i, 20 + i, -(10 + i))
    for (i, p) in s.points.iter().enumerate() {
        let i = i as f32;
        assert_eq!(*p, Vec3::new(i, 20.0 + i, -10.0 - i));
    }
    assert_eq!(s.widths, vec![0.5, 0.4, 0.3, 0.2, 0.2, 0.1, 0.1]);
    // Mean of 1 - t per strand: (1 + 0.5 + 0) / 3 and 0.75.
    assert!((s.opacities[0] - 0.5).abs() < 1e-6, "{}", s.opacities[0]);
    assert!((s.opacities[1] - 0.75).abs() < 1e-6, "{}", s.opacities[1]);
    assert!(scene.strand_opacity_authored);
    assert_eq!(scene.strand_colors.len(), 7);
    assert_eq!(scene.strand_colors[3], Vec3::new(0.3, 0.5, 1.0));
    assert!(scene.warnings.is_empty());
}

#[test]
fn header_defaults_fill_missing_arrays() {
    let scene = parse(&HairFile::points_only()).unwrap();
    let s = &scene.strands;
    assert_eq!(s.counts, vec![2, 2, 2], "d_segments 1 for every strand");
    assert!(s.widths.iter().all(|&w| w == 0.25));
    assert_eq!(s.opacities, vec![1.0; 3]);
    assert!(
        !scene.strand_opacity_authored,
        "no array and d_transparency 0"
    );
    assert!(
        scene.strand_colors.is_empty(),
        "no array and the default white"
    );

    let tinted = HairFile {
        d_transparency: 0.75,
        d_color: [0.5, 0.25, 0.125],
        ..HairFile::points_only()
    };
    let scene = parse(&tinted).unwrap();
    assert_eq!(scene.strands.opacities, vec![0.25; 3]);
    assert!(scene.strand_opacity_authored);
    assert_eq!(scene.strand_colors, vec![Vec3::new(0.5, 0.25, 0.125); 6]);
}

#[test]
fn a_strand_without_segments_is_dropped_with_a_warning() {
    let file = HairFile {
        hair_count: 3,
        point_count: 5,
        segments: Some(vec![1, 0, 1]),
        points: Some((0..5).map(|i| [i as f32, 0.0, 0.0]).collect()),
        thickness: None,
        transparency: None,
        colors: None,
        ..HairFile::full()
    };
    let scene = parse(&file).unwrap();
    assert_eq!(scene.strands.counts, vec![2, 2]);
    let xs: Vec<f32> = scene.strands.points.iter().map(|p| p.x).collect();
    assert_eq!(
        xs,
        vec![0.0, 1.0, 3.0, 4.0],
        "point 2 (the lone one) is gone"
    );
    assert_eq!(scene.warnings.len(), 1);
    assert!(
        scene.warnings[0].contains("test.hair"),
        "{:?}",
        scene.warnings
    );
}

#[test]
fn every_truncation_is_an_error_naming_the_file() {
    let bytes = HairFile::full().bytes();
    let path = Path::new("cut.hair");
    for len in 0..bytes.len() {
        let err = hair::parse(&bytes[..len], path, &LoadLimits::default())
            .expect_err(&format!("a {len}-byte prefix loaded"));
        assert_error(err, "cut.hair", "truncated");
    }
    assert!(hair::parse(&bytes, path, &LoadLimits::default()).is_ok());
    // The same through the file loader, which checks the length before reading.
    for len in [0, 3, 100, 127, 128, 131, bytes.len() - 1] {
        let file = temp_file(&format!("cut_{len}.hair"), &bytes[..len]);
        let err = hair::load(&file, &LoadLimits::default()).unwrap_err();
        assert_error(err, &format!("cut_{len}.hair"), "truncated");
    }
}

#[test]
fn trailing_bytes_are_an_error() {
    let mut bytes = HairFile::full().bytes();
    let len = bytes.len();
    bytes.push(0);
    let err = hair::parse(&bytes, Path::new("long.hair"), &LoadLimits::default()).unwrap_err();
    assert_eq!(
        err.location.as_deref(),
        Some(format!("byte {len}").as_str())
    );
    assert_error(err, "long.hair", "trailing");
}

#[test]
fn bad_signature() {
    let mut bytes = HairFile::full().bytes();
    bytes[..4].copy_from_slice(b"HAIX");
    let err = hair::parse(&bytes, Path::new("sig.hair"), &LoadLimits::default()).unwrap_err();
    assert_eq!(err.location.as_deref(), Some("byte 0"));
    assert_error(err, "sig.hair", "signature");
    let file = temp_file("sig.hair", &bytes);
    assert_error(
        hair::load(&file, &LoadLimits::default()).unwrap_err(),
        "sig.hair",
        "signature",
    );
}

#[test]
fn hostile_counts_fail_fast_before_allocating() {
    // A bare header claiming 2^32 - 1 strands of 2^32 - 1 points.
    let file = HairFile {
        hair_count: u32::MAX,
        point_count: u32::MAX,
        ..HairFile::points_only()
    };
    let header = file.bytes()[..128].to_vec();
    let path = temp_file("huge.hair", &header);
    let start = Instant::now();
    let err = hair::load(&path, &LoadLimits::default()).unwrap_err();
    // The limit check on the header's count, not a later failure.
    assert_eq!(err.location.as_deref(), Some("byte 4"));
    assert_error(err, "huge.hair", "4294967295 strands");
    let err = hair::parse(&header, Path::new("huge.hair"), &LoadLimits::default()).unwrap_err();
    assert_error(err, "huge.hair", "limit");

    // With no limits at all, the length the counts imply does not match the file's.
    let unlimited = LoadLimits {
        max_strands: usize::MAX,
        max_points: usize::MAX,
        max_triangles: usize::MAX,
        max_pixels: usize::MAX,
        allow_dwa: false,
    };
    let err = hair::load(&path, &unlimited).unwrap_err();
    assert_error(err, "huge.hair", "truncated");
    let err = hair::parse(&header, Path::new("huge.hair"), &unlimited).unwrap_err();
    assert_error(err, "huge.hair", "truncated");
    assert!(
        start.elapsed() < Duration::from_secs(2),
        "{:?}",
        start.elapsed()
    );

    // Points beyond a (small) limit.
    let small = LoadLimits {
        max_points: 5,
        ..LoadLimits::default()
    };
    let err = hair::parse(&HairFile::full().bytes(), Path::new("p.hair"), &small).unwrap_err();
    assert_eq!(err.location.as_deref(), Some("byte 8"));
    assert_error(err, "p.hair", "7 points");
}

#[test]
fn counts_that_do_not_add_up() {
    // The segments say 2 + 3 segments (7 points) but the header says 8 points (and the file
    // is sized for 8, so only the sum can catch it).
    let mut file = HairFile::full();
    file.point_count = 8;
    for array in [&mut file.thickness, &mut file.transparency] {
        array.as_mut().unwrap().push(0.5);
    }
    file.points.as_mut().unwrap().push([0.0; 3]);
    file.colors.as_mut().unwrap().push([0.0; 3]);
    assert_error(parse(&file).unwrap_err(), "test.hair", "imply 7 points");

    // Without a segments array: 3 strands × (1 + 1) != 5.
    let mut file = HairFile::points_only();
    file.point_count = 5;
    file.points.as_mut().unwrap().pop();
    assert_error(parse(&file).unwrap_err(), "test.hair", "imply 6 points");
}

#[test]
fn no_points_array_and_unknown_flags() {
    let file = HairFile {
        points: None,
        ..HairFile::points_only()
    };
    assert_error(parse(&file).unwrap_err(), "test.hair", "no points array");
    let file = HairFile {
        extra_flags: 1 << 5,
        ..HairFile::points_only()
    };
    assert_error(
        parse(&file).unwrap_err(),
        "test.hair",
        "unknown array flags",
    );
}

#[test]
fn non_finite_points_are_errors_at_their_offset() {
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        let mut file = HairFile::full();
        file.points.as_mut().unwrap()[4][1] = bad;
        let err = parse(&file).unwrap_err();
        // Header 128, segments 2 × 2, then 12 bytes per point.
        assert_eq!(err.location.as_deref(), Some("byte 180"));
        assert_error(err, "test.hair", "point 4 is not finite");
    }
}

#[test]
fn bad_thickness_transparency_and_colour() {
    for bad in [-0.1, 0.0, f32::NAN, f32::INFINITY] {
        let mut file = HairFile::full();
        file.thickness.as_mut().unwrap()[2] = bad;
        let err = parse(&file).unwrap_err();
        // 128 + 4 + 7 × 12, then 4 per point.
        assert_eq!(err.location.as_deref(), Some("byte 224"), "{bad}");
        assert_error(err, "test.hair", "thickness");

        let file = HairFile {
            d_thickness: bad,
            ..HairFile::points_only()
        };
        let err = parse(&file).unwrap_err();
        assert_eq!(err.location.as_deref(), Some("byte 20"));
        assert_error(err, "test.hair", "thickness");
    }
    // A bad default thickness is fine where the thickness array overrides it.
    let file = HairFile {
        d_thickness: f32::NAN,
        ..HairFile::full()
    };
    assert!(parse(&file).is_ok());

    for bad in [-0.5, 1.5, f32::NAN] {
        let mut file = HairFile::full();
        file.transparency.as_mut().unwrap()[6] = bad;
        assert_error(parse(&file).unwrap_err(), "test.hair", "transparency");
        let file = HairFile {
            d_transparency: bad,
            ..HairFile::points_only()
        };
        assert_error(parse(&file).unwrap_err(), "test.hair", "transparency");
    }

    let mut file = HairFile::full();
    file.colors.as_mut().unwrap()[0][2] = f32::NAN;
    assert_error(parse(&file).unwrap_err(), "test.hair", "colour");
}

#[test]
fn an_empty_file_of_no_strands_loads() {
    let file = HairFile {
        hair_count: 0,
        point_count: 0,
        points: Some(Vec::new()),
        ..HairFile::points_only()
    };
    let scene = parse(&file).unwrap();
    assert!(scene.strands.is_empty());
}

#[test]
fn a_missing_file_is_an_error_naming_it() {
    let err = hair::load(Path::new("/nonexistent/none.hair"), &LoadLimits::default()).unwrap_err();
    assert_error(err, "none.hair", "cannot read");
}
