//! The OBJ loader against the real meshes in shared/data and against small files written here.
#![cfg(feature = "obj")]

use glam::Vec3;
use igloo::io::{obj, LoadLimits, Mesh, SceneDescription};
use std::path::{Path, PathBuf};

fn data(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data")
        .join(rel)
}

/// A fresh folder for one test's files.
fn temp_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("io_obj")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn parse(text: &str) -> Result<SceneDescription, igloo::io::Error> {
    obj::parse(
        text.as_bytes(),
        Path::new("mem.obj"),
        &LoadLimits::default(),
    )
}

#[track_caller]
fn assert_error(err: igloo::io::Error, file: &str, what: &str) -> igloo::io::Error {
    let text = err.to_string();
    assert!(text.contains(file), "error does not name {file}: {text}");
    assert!(text.contains(what), "error lacks '{what}': {text}");
    err
}

fn area(mesh: &Mesh) -> f64 {
    mesh.triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| mesh.positions[i as usize].as_dvec3());
            0.5 * (b - a).cross(c - a).length()
        })
        .sum()
}

fn bounds(mesh: &Mesh) -> (Vec3, Vec3) {
    mesh.positions
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), &p| {
            (lo.min(p), hi.max(p))
        })
}

fn assert_unit_normals(mesh: &Mesh) {
    assert_eq!(mesh.normals.len(), 3 * mesh.triangles.len());
    assert!(mesh.normals.iter().all(|n| (n.length() - 1.0).abs() < 1e-5));
}

// Counts, bounds and areas below were computed independently: `awk` over the `v` and `f`
// lines for the counts and bounds, a short Python script for the total triangle area (in
// doubles) and the enclosed volume (positive: the triangles wind outward).

#[test]
fn demosthenes() {
    let path = data("mesh/demosthenes-low-res.obj");
    let scene = obj::load(&path, &LoadLimits::default()).unwrap();
    assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
    assert!(scene.strands.is_empty());
    assert_eq!(scene.meshes.len(), 1);
    let mesh = &scene.meshes[0];
    assert_eq!(mesh.positions.len(), 8394, "every vertex is used by a face");
    assert_eq!(mesh.triangles.len(), 16_719);
    let (lo, hi) = bounds(mesh);
    assert_eq!(lo, Vec3::new(-0.747_315, -0.492_157, -0.580_621));
    assert_eq!(hi, Vec3::new(1.003_46, 2.201_46, 0.954_775));
    assert!((area(mesh) - 11.597_212).abs() < 1e-4, "{}", area(mesh));
    assert!(!mesh.normals_authored, "the file has no vn");
    assert_unit_normals(mesh);
    assert_eq!(mesh.color, obj::DEFAULT_COLOR);
    assert!(!mesh.double_sided);
    // Through the dispatcher too.
    let via_load = igloo::io::load(&path, &LoadLimits::default()).unwrap();
    assert_eq!(via_load.meshes, scene.meshes);
}

#[test]
fn sphere_has_outward_smooth_normals() {
    let scene = obj::load(&data("mesh/sphere_642v.obj"), &LoadLimits::default()).unwrap();
    assert_eq!(scene.meshes.len(), 1);
    let mesh = &scene.meshes[0];
    assert_eq!(mesh.positions.len(), 642);
    assert_eq!(mesh.triangles.len(), 1280);
    assert_eq!(bounds(mesh), (Vec3::splat(-1.0), Vec3::splat(1.0)));
    assert!((area(mesh) - 12.506_176).abs() < 1e-4, "{}", area(mesh));
    assert!(!mesh.normals_authored);
    assert_unit_normals(mesh);
    // On a unit sphere the smooth normal at a corner is close to the corner's position.
    for (k, n) in mesh.normals.iter().enumerate() {
        let p = mesh.positions[mesh.triangles[k / 3][k % 3] as usize];
        assert!(
            n.dot(p.normalize()) > 0.99,
            "corner {k}: normal {n}, position {p}"
        );
    }
}

const QUADS: &str = "# two quads and a pentagon
mtllib quads.mtl
o first
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 2 0 0
v 2 1 0
vn 0 0 2
usemtl red
f 1//1 2//1 3//1 4//1
f 2//1 5//1 6//1 3//1
o second
v 0 0 1
v 1 0 1
v 1.5 0.5 1
v 1 1 1
v 0 1 1
usemtl blue
f -5//1 -4//1 -3//1 -2//1 -1//1
";

const QUADS_MTL: &str = "newmtl red\nKd 1 0 0\nnewmtl blue\nKd 0 0 1\n";

#[test]
fn polygons_materials_and_authored_normals() {
    let dir = temp_dir("quads");
    std::fs::write(dir.join("quads.obj"), QUADS).unwrap();
    std::fs::write(dir.join("quads.mtl"), QUADS_MTL).unwrap();
    let scene = obj::load(&dir.join("quads.obj"), &LoadLimits::default()).unwrap();
    assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
    assert_eq!(scene.meshes.len(), 2);
    let (first, second) = (&scene.meshes[0], &scene.meshes[1]);
    assert_eq!(first.name, "first");
    assert_eq!(first.triangles.len(), 4, "2 triangles per quad");
    assert_eq!(first.positions.len(), 6);
    assert!((area(first) - 2.0).abs() < 1e-6);
    assert_eq!(first.color, Vec3::new(1.0, 0.0, 0.0));
    assert_eq!(second.name, "second");
    assert_eq!(second.triangles.len(), 3, "a pentagon is 3 triangles");
    // The pentagon: the unit square plus the triangle (1,0) (1.5,0.5) (1,1), of area 0.25.
    assert!((area(second) - 1.25).abs() < 1e-6);
    assert_eq!(second.color, Vec3::new(0.0, 0.0, 1.0));
    for mesh in [first, second] {
        assert!(mesh.normals_authored);
        assert!(
            mesh.normals.iter().all(|&n| n == Vec3::Z),
            "vn 0 0 2, normalized"
        );
    }
}

#[test]
fn a_missing_mtl_is_a_warning() {
    let dir = temp_dir("no_mtl");
    std::fs::write(dir.join("lonely.obj"), QUADS).unwrap();
    let scene = obj::load(&dir.join("lonely.obj"), &LoadLimits::default()).unwrap();
    assert_eq!(scene.meshes.len(), 2);
    assert!(scene.meshes.iter().all(|m| m.color == obj::DEFAULT_COLOR));
    assert_eq!(scene.warnings.len(), 1, "{:?}", scene.warnings);
    assert!(
        scene.warnings[0].contains("lonely.obj"),
        "{:?}",
        scene.warnings
    );
    assert!(
        scene.warnings[0].contains("quads.mtl"),
        "{:?}",
        scene.warnings
    );

    // From memory, libraries are not read: a warning too.
    let scene = parse(QUADS).unwrap();
    assert_eq!(scene.meshes.len(), 2);
    assert!(scene.warnings[0].contains("mem.obj") && scene.warnings[0].contains("quads.mtl"));
}

#[test]
fn a_broken_mtl_is_a_warning_not_a_panic() {
    let dir = temp_dir("bad_mtl");
    std::fs::write(dir.join("quads.obj"), QUADS).unwrap();
    // `tobj` 4 itself panics on a two-number colour.
    std::fs::write(dir.join("quads.mtl"), "newmtl red\nKd 1 0\n").unwrap();
    let scene = obj::load(&dir.join("quads.obj"), &LoadLimits::default()).unwrap();
    assert!(scene.meshes.iter().all(|m| m.color == obj::DEFAULT_COLOR));
    assert_eq!(scene.warnings.len(), 1, "{:?}", scene.warnings);
    assert!(scene.warnings[0].contains("line 2"), "{:?}", scene.warnings);
}

#[test]
fn bad_indices_name_the_line() {
    let cases = [
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\n\nf 1 2 4\n", "line 5"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "line 4"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf -1 -2 -4\n", "line 4"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/1 2/1 3/1\n", "line 4"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1//2 2//2 3//2\n", "line 4"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n", "line 4"),
        (
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9223372036854775807\n",
            "line 4",
        ),
        (
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -9223372036854775808\n",
            "line 4",
        ),
        // A face may not name a vertex defined after it.
        ("v 0 0 0\nv 1 0 0\nf 1 2 3\nv 0 1 0\n", "line 3"),
    ];
    for (text, line) in cases {
        let err = parse(text).unwrap_err();
        assert_eq!(err.location.as_deref(), Some(line), "{text}");
        assert_error(err, "mem.obj", "names no");
    }
    let err = parse("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/1/1/1 2 3\n").unwrap_err();
    assert_eq!(err.location.as_deref(), Some("line 4"));
    assert_error(err, "mem.obj", "more than three indices");
}

#[test]
fn bad_positions_and_text() {
    for (text, line) in [
        ("v 0 0 0\nv nan 0 0\n", "line 2"),
        ("v 0 0 0\nv 1 inf 0\n", "line 2"),
        ("v 0 0\n", "line 1"),
        ("# comment\nv 0 zero 0\n", "line 2"),
    ] {
        let err = parse(text).unwrap_err();
        assert_eq!(err.location.as_deref(), Some(line), "{text}");
        assert_error(err, "mem.obj", "three finite numbers");
    }
    let err = obj::parse(
        b"v 0 0 0\nv \xff 0 0\n",
        Path::new("bin.obj"),
        &LoadLimits::default(),
    )
    .unwrap_err();
    assert_eq!(err.location.as_deref(), Some("line 2"));
    assert_error(err, "bin.obj", "UTF-8");
    // A w so small the position overflows: tobj divides by it.
    let err = parse("v 1e30 0 0 1e-30\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap_err();
    assert_error(err, "mem.obj", "not finite");
    // A missing file.
    let err = obj::load(Path::new("/nonexistent/gone.obj"), &LoadLimits::default()).unwrap_err();
    assert_error(err, "gone.obj", "cannot read");
}

#[test]
fn triangle_limit_is_checked_before_parsing() {
    let limits = LoadLimits {
        max_triangles: 3,
        ..LoadLimits::default()
    };
    // Two quads are 4 triangles; the error is at the face that passes the limit, the second.
    let err = obj::parse(QUADS.as_bytes(), Path::new("big.obj"), &limits).unwrap_err();
    assert_eq!(err.location.as_deref(), Some("line 13"));
    assert_error(err, "big.obj", "limit of 3 triangles");
}

#[test]
fn mixed_and_zero_normals_fall_back_to_smooth() {
    let mixed = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nvn 1 0 0\nf 1//1 2//1 3//1\nf 2 4 3\n";
    let scene = parse(mixed).unwrap();
    assert_eq!(scene.warnings.len(), 1, "{:?}", scene.warnings);
    let mesh = &scene.meshes[0];
    assert!(!mesh.normals_authored);
    assert!(mesh.normals.iter().all(|&n| (n - Vec3::Z).length() < 1e-6));

    let zero = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 0\nvn 0 1 0\nf 1//1 2//2 3//2\n";
    let scene = parse(zero).unwrap();
    let mesh = &scene.meshes[0];
    assert!(mesh.normals_authored);
    assert_eq!(mesh.normals, vec![Vec3::Z, Vec3::Y, Vec3::Y]);
    assert_eq!(scene.warnings.len(), 1, "{:?}", scene.warnings);
    assert!(scene.warnings[0].contains("mem.obj"));
}

#[test]
fn polylines_points_and_empty_files() {
    // `l` is not a face (tobj alone would make a triangle of a 3-point polyline).
    let scene = parse("v 0 0 0\nv 1 0 0\nv 0 1 0\nl 1 2 3\np 1\n").unwrap();
    assert!(scene.meshes.is_empty());
    assert_eq!(scene.warnings.len(), 1, "{:?}", scene.warnings);
    let scene = parse("").unwrap();
    assert!(scene.meshes.is_empty() && scene.warnings.is_empty());
    // A two-corner "face" makes no triangle.
    let scene = parse("v 0 0 0\nv 1 0 0\nf 1 2\n").unwrap();
    assert!(scene.meshes.is_empty());
}

#[test]
fn every_prefix_loads_or_fails_cleanly() {
    for len in 0..=QUADS.len() {
        match obj::parse(
            &QUADS.as_bytes()[..len],
            Path::new("cut.obj"),
            &LoadLimits::default(),
        ) {
            Ok(scene) => {
                for mesh in &scene.meshes {
                    assert_unit_normals(mesh);
                    assert!(mesh
                        .triangles
                        .iter()
                        .flatten()
                        .all(|&i| (i as usize) < mesh.positions.len()));
                }
            }
            Err(err) => {
                assert_error(err, "cut.obj", "");
            }
        }
    }
}
