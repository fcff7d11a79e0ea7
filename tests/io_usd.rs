//! The USD loader (`igloo::io::usd`) on the real files in `shared/data/usd/` and on small
//! `.usda` files written for each convention. Numbers marked "facts.py" were computed
//! independently with OpenUSD and a separate Python curve evaluation:
//! `.venv/bin/python tests/usd/facts.py`.
#![cfg(feature = "usd")]

use glam::{Mat4, Vec3};
use igloo::io::usd::{load, load_with, UsdOptions, DEFAULT_MESH_COLOR};
use igloo::io::{Error, LightShape, LoadLimits, SceneDescription};
use std::f32::consts::PI;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

fn data(name: &str) -> PathBuf {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/usd")).join(name)
}

/// A fresh folder under the system temp dir, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new(tag: &str) -> TempDir {
        static N: AtomicUsize = AtomicUsize::new(0);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos());
        let dir = std::env::temp_dir().join(format!(
            "igloo-usd-{tag}-{}-{}-{nanos}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }

    fn write(&self, name: &str, contents: impl AsRef<[u8]>) -> PathBuf {
        let path = self.0.join(name);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).unwrap();
        }
        std::fs::write(&path, contents).unwrap();
        path
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Load `#usda 1.0` + `body` from a temp file.
fn load_usda(body: &str) -> Result<SceneDescription, Error> {
    load_usda_with(body, &LoadLimits::default(), &UsdOptions::default())
}

fn load_usda_with(
    body: &str,
    limits: &LoadLimits,
    options: &UsdOptions,
) -> Result<SceneDescription, Error> {
    let dir = TempDir::new("scene");
    let path = dir.write("scene.usda", format!("#usda 1.0\n{body}\n"));
    load_with(&path, limits, options)
}

fn close(a: f32, b: f32, tol: f32) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

fn assert_close(a: f32, b: f32, tol: f32) {
    assert!(close(a, b, tol), "{a} != {b}");
}

fn assert_vec(a: Vec3, b: Vec3, tol: f32) {
    assert!(
        (0..3).all(|i| close(a[i], b[i], tol)),
        "{a} != {b} (tolerance {tol})"
    );
}

fn assert_widths(got: &[f32], want: &[f32]) {
    assert_eq!(got.len(), want.len(), "{got:?} vs {want:?}");
    for (g, w) in got.iter().zip(want) {
        let w = w.max(f32::MIN_POSITIVE);
        assert!(close(*g, w, 1e-5), "{got:?} vs {want:?}");
    }
}

/// Strand `i`'s slice of a per-vertex array.
fn strand<'a, T>(scene: &SceneDescription, values: &'a [T], i: usize) -> &'a [T] {
    let first: usize = scene.strands.counts[..i].iter().map(|&c| c as usize).sum();
    &values[first..first + scene.strands.counts[i] as usize]
}

fn warned(scene: &SceneDescription, needle: &str) -> bool {
    scene.warnings.iter().any(|w| w.contains(needle))
}

// ------------------------------------------------------------------------------------------
// The real files.

#[test]
fn env_points_the_embedded_python_at_the_venv() {
    // `.cargo/config.toml`'s [env] hands IGLOO_USD_VENV (absolute) to test binaries.
    let venv = std::env::var("IGLOO_USD_VENV").expect("IGLOO_USD_VENV is not set for tests");
    assert!(Path::new(&venv).is_absolute(), "{venv}");
    assert!(Path::new(&venv).join("bin").is_dir(), "{venv}");
}

#[test]
fn tree_twigs_cubic_bezier() {
    let scene = load(
        &data("pixar_tree_twigs_BasisCurves3.usda"),
        &LoadLimits::default(),
    )
    .unwrap();
    // facts.py: 4,051 curves of 7 CVs (2 bezier spans each, USD ComputeSegmentCounts sums to
    // 8,102), 28,357 vertex widths in 1.0 ..= 4.2812; 4 segments per span gives 9 points per
    // curve, 36,459 in all.
    assert_eq!(scene.strands.len(), 4051);
    assert!(scene.strands.counts.iter().all(|&c| c == 9));
    assert_eq!(scene.strands.points.len(), 36_459);
    assert_eq!(scene.strands.segment_count(), 4051 * 8);
    scene.strands.validate().unwrap();
    let (lo, hi) = scene
        .strands
        .widths
        .iter()
        .fold((f32::MAX, f32::MIN), |(lo, hi), &w| (lo.min(w), hi.max(w)));
    // Bezier weights are a partition of unity and non-negative: interpolated widths stay in
    // the authored range, and reach its ends at the curve ends.
    assert!(lo >= 1.0 - 1e-5 && hi <= 4.281_226, "{lo} .. {hi}");
    assert_close(lo, 1.0, 1e-4);
    // facts.py: world bounds of the tessellated points (de Casteljau in Python).
    let (blo, bhi) = scene.bounds().unwrap();
    assert_vec(blo, Vec3::new(-757.876, -620.348, 179.269), 1e-5);
    assert_vec(bhi, Vec3::new(670.704, 681.716, 1_811.84), 1e-5);
    // Constant displayColor (0.25, 0.25, 1) on every vertex; no opacity; no stage metadata.
    assert_eq!(scene.strand_colors.len(), 36_459);
    assert!(scene
        .strand_colors
        .iter()
        .all(|&c| c == Vec3::new(0.25, 0.25, 1.0)));
    assert!(!scene.strand_opacity_authored);
    assert!(scene.strands.opacities.iter().all(|&a| a == 1.0));
    assert_eq!(scene.meters_per_unit, None);
    assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
}

#[test]
fn usd_geom_examples_width_interpolations() {
    let scene = load(
        &data("pixar_usdGeomExamples_basisCurves.usda"),
        &LoadLimits::default(),
    )
    .unwrap();
    // facts.py: 10 prims of one 7-point curve; linear ones keep 7 points, cubic bezier ones
    // (2 spans) get 9: 4 * 7 + 6 * 9 = 82.
    assert_eq!(scene.strands.len(), 10);
    assert_eq!(scene.strands.points.len(), 82);
    let w = &scene.strands.widths;
    // /Linear/Tubes/ConstantWidth: 0.5 everywhere.
    assert_widths(strand(&scene, w, 0), &[0.5; 7]);
    // /Linear/Tubes/VaryingWidth: varying = vertex on linear curves; zero ends are raised to
    // the smallest positive width.
    assert_widths(strand(&scene, w, 1), &[0.0, 0.5, 0.5, 0.8, 0.5, 0.5, 0.0]);
    // /Cubic/Tubes/VaryingWidth [0, .8, 0]: one value per span end, linear along each span.
    assert_widths(
        strand(&scene, w, 5),
        &[0.0, 0.2, 0.4, 0.6, 0.8, 0.6, 0.4, 0.2, 0.0],
    );
    // /Cubic/Tubes/VertexWidth [0 .5 .5 .8 .5 .5 0]: bezier-interpolated like the points; at
    // t = 1/2 of span 0: (0 + 3 * .5 + 3 * .5 + .8) / 8 = 0.475.
    let v = strand(&scene, w, 6);
    assert_widths(
        &[v[0], v[2], v[4], v[6], v[8]],
        &[0.0, 0.475, 0.8, 0.475, 0.0],
    );
    // Colours follow each prim's constant displayColor.
    assert_eq!(
        strand(&scene, &scene.strand_colors, 0)[0],
        Vec3::new(1.0, 0.0, 0.0)
    );
    assert_eq!(
        strand(&scene, &scene.strand_colors, 6)[3],
        Vec3::new(1.0, 0.0, 1.0)
    );
    // facts.py: world bounds (every prim only translated).
    let (lo, hi) = scene.bounds().unwrap();
    assert_vec(lo, Vec3::new(2.0, 0.0, 0.0), 1e-6);
    assert_vec(hi, Vec3::new(18.75, 15.0, 0.0), 1e-6);
}

#[test]
fn more_curves_bases_and_instances() {
    let scene = load(
        &data("pixar_testUsdImagingGLCurves_moreCurves.usda"),
        &LoadLimits::default(),
    )
    .unwrap();
    // facts.py (TraverseInstanceProxies): 19 prims + 2 instances of each of the 4 groups = 57
    // curves; 441 points tessellated at 4 per span.
    assert_eq!(scene.strands.len(), 57);
    assert_eq!(scene.strands.points.len(), 441);
    // The reference Sphere and Cylinder become meshes.
    assert_eq!(scene.meshes.len(), 2);
    // facts.py: bounds (+Y up, after the Z-up turn).
    let (lo, hi) = scene.bounds().unwrap();
    let (clo, chi) = curve_bounds(&scene);
    assert_vec(clo, Vec3::new(-10.0, -54.0, -2.0), 1e-5);
    assert_vec(chi, Vec3::new(170.0, -1.0, 0.0), 1e-5);
    assert!(lo.cmple(clo).all() && hi.cmpge(chi).all());
    // /World/BezierInstancedScaled/Bezier_Tube_vertex: local (0, 1, 0), translate (25, 0, 0),
    // scale 2, translate (0, 40, 0), rotateX -90 -> Z-up (50, 0, -42) -> +Y up (50, -42, 0);
    // its first vertex width 0.1 doubles with the instance's scale.
    let i = (0..scene.strands.len())
        .find(|&i| {
            strand(&scene, &scene.strands.points, i)[0].distance(Vec3::new(50.0, -42.0, 0.0)) < 1e-4
        })
        .expect("the scaled instance of Bezier_Tube_vertex is missing");
    assert_close(strand(&scene, &scene.strands.widths, i)[0], 0.2, 1e-5);
    // The unscaled instance of it: (25, -21, 0), width 0.1.
    let j = (0..scene.strands.len())
        .find(|&i| {
            strand(&scene, &scene.strands.points, i)[0].distance(Vec3::new(25.0, -21.0, 0.0)) < 1e-4
        })
        .expect("the instance of Bezier_Tube_vertex is missing");
    assert_close(strand(&scene, &scene.strands.widths, j)[0], 0.1, 1e-5);
    // Catmull-Rom interpolates its inner control points: CatmullRom_Wire's (0,1,0) .. (0,7,0)
    // under translate (65, 0, 0) and the turn: first point (65, -1, 0), last (65, -7, 0).
    let k = (0..scene.strands.len())
        .find(|&i| {
            strand(&scene, &scene.strands.points, i)[0].distance(Vec3::new(65.0, -1.0, 0.0)) < 1e-4
        })
        .expect("CatmullRom_Wire is missing");
    assert_vec(
        *strand(&scene, &scene.strands.points, k).last().unwrap(),
        Vec3::new(65.0, -7.0, 0.0),
        1e-5,
    );
    // Wires without widths get the default width, 1.
    assert_close(strand(&scene, &scene.strands.widths, k)[0], 1.0, 1e-6);
}

fn curve_bounds(scene: &SceneDescription) -> (Vec3, Vec3) {
    scene.strands.points.iter().fold(
        (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)),
        |(lo, hi), &p| (lo.min(p), hi.max(p)),
    )
}

#[test]
fn shaderball_camera() {
    let scene = load(
        &data("usdwg_shaderball_camera.usda"),
        &LoadLimits::default(),
    )
    .unwrap();
    assert_eq!(scene.cameras.len(), 1);
    let cam = &scene.cameras[0];
    assert_eq!(cam.name, "/standard_shader_ball_scene/camera");
    // facts.py: Gf.Camera.GetFieldOfView gives 23.670166 degrees both ways (apertures equal).
    assert_close(
        cam.horizontal_fov.unwrap(),
        23.670_166_f32.to_radians(),
        1e-6,
    );
    assert_close(cam.vertical_fov.unwrap(), 23.670_166_f32.to_radians(), 1e-6);
    // facts.py: the world matrix (rows = glam columns), origin and viewing direction.
    let rows = [
        [0.939_692_6, 0.0, -0.342_020_14, 0.0],
        [-0.220_303_25, 0.764_921_4, -0.605_278_2, 0.0],
        [0.261_618_53, 0.644_123_6, 0.718_791, 0.0],
        [6.531_54, 19.5, 17.9485, 1.0],
    ];
    let want = Mat4::from_cols_array_2d(&rows);
    assert!(cam.to_world.abs_diff_eq(want, 1e-5), "{}", cam.to_world);
    assert_vec(
        cam.to_world.transform_point3(Vec3::ZERO),
        Vec3::new(6.531_54, 19.5, 17.9485),
        1e-6,
    );
    assert_vec(
        cam.to_world.transform_vector3(Vec3::NEG_Z),
        Vec3::new(-0.261_618_53, -0.644_123_6, -0.718_791),
        1e-5,
    );
    assert_eq!(scene.meters_per_unit, Some(0.01));
}

#[test]
fn shaderball_environment_rect_lights() {
    let scene = load(
        &data("usdwg_shaderball_environment_rectlights.usda"),
        &LoadLimits::default(),
    )
    .unwrap();
    // facts.py: 5 RectLights, 8 meshes with 16 fan triangles.
    assert_eq!(scene.lights.len(), 5);
    assert_eq!(scene.meshes.len(), 8);
    assert_eq!(
        scene
            .meshes
            .iter()
            .map(|m| m.triangles.len())
            .sum::<usize>(),
        16
    );
    let left = &scene.lights[0];
    assert_eq!(
        left.name,
        "/standard_shader_ball_scene/lights/emitterLeft/light"
    );
    match left.shape {
        LightShape::Rect { width, height } => {
            assert_close(width, 14.96, 1e-6);
            assert_close(height, 14.96, 1e-6);
        }
        ref other => panic!("{other:?}"),
    }
    // intensity 9, no normalize: radiance 9; facts.py: centre and emission direction (+X).
    assert_vec(left.radiance, Vec3::splat(9.0), 1e-6);
    assert_vec(
        left.to_world.transform_point3(Vec3::ZERO),
        Vec3::new(-41.3667, 19.882, 20.3048),
        1e-5,
    );
    assert_vec(left.to_world.transform_vector3(Vec3::NEG_Z), Vec3::X, 1e-6);
    for top in &scene.lights[1..] {
        assert_vec(top.radiance, Vec3::splat(6.0), 1e-6);
        assert_vec(
            top.to_world.transform_vector3(Vec3::NEG_Z),
            Vec3::NEG_Y,
            1e-6,
        );
    }
    assert_eq!(scene.meters_per_unit, Some(0.01));
}

// ------------------------------------------------------------------------------------------
// Curves: interpolation, bases, wraps.

const LINEAR_TWO: &str = r#"
def BasisCurves "c" {
    uniform token type = "linear"
    int[] curveVertexCounts = [3, 2]
    point3f[] points = [(0,0,0), (1,0,0), (2,0,0), (0,1,0), (1,1,0)]
    WIDTHS
}"#;

const BSPLINE_TWO: &str = r#"
def BasisCurves "c" {
    uniform token type = "cubic"
    uniform token basis = "bspline"
    int[] curveVertexCounts = [5, 4]
    point3f[] points = [(0,0,0), (1,0,0), (2,0,0), (3,0,0), (4,0,0), (0,1,0), (1,1,0), (2,1,0), (3,1,0)]
    WIDTHS
}"#;

fn widths_of(template: &str, widths: &str) -> Vec<f32> {
    let scene = load_usda(&template.replace("WIDTHS", widths)).unwrap();
    scene.strands.validate().unwrap();
    scene.strands.widths
}

#[test]
fn linear_widths_each_interpolation() {
    let w = |s: &str| widths_of(LINEAR_TWO, s);
    assert_widths(&w(""), &[1.0; 5]); // none authored: 1.0
    assert_widths(
        &w(r#"float[] widths = [0.5] (interpolation = "constant")"#),
        &[0.5; 5],
    );
    assert_widths(
        &w(r#"float[] widths = [0.2, 0.4] (interpolation = "uniform")"#),
        &[0.2, 0.2, 0.2, 0.4, 0.4],
    );
    assert_widths(
        &w(r#"float[] widths = [1, 2, 3, 4, 5] (interpolation = "varying")"#),
        &[1.0, 2.0, 3.0, 4.0, 5.0],
    );
    assert_widths(
        &w(r#"float[] widths = [1, 2, 3, 4, 5] (interpolation = "vertex")"#),
        &[1.0, 2.0, 3.0, 4.0, 5.0],
    );
    // primvars:widths wins over widths.
    assert_widths(
        &w(r#"float[] widths = [9] (interpolation = "constant")
              float[] primvars:widths = [0.25] (interpolation = "constant")"#),
        &[0.25; 5],
    );
}

#[test]
fn cubic_widths_each_interpolation() {
    let w = |s: &str| widths_of(BSPLINE_TWO, s);
    // Curve 0: 5 CVs, 2 spans, 9 points; curve 1: 4 CVs, 1 span, 5 points.
    assert_widths(
        &w(r#"float[] widths = [0.5] (interpolation = "constant")"#),
        &[0.5; 14],
    );
    let mut uniform = vec![0.2; 9];
    uniform.extend([0.4; 5]);
    assert_widths(
        &w(r#"float[] widths = [0.2, 0.4] (interpolation = "uniform")"#),
        &uniform,
    );
    // Varying: spans + 1 values per curve (3 + 2), linear along each span.
    assert_widths(
        &w(r#"float[] widths = [1, 2, 3, 4, 5] (interpolation = "varying")"#),
        &[
            1.0, 1.25, 1.5, 1.75, 2.0, 2.25, 2.5, 2.75, 3.0, 4.0, 4.25, 4.5, 4.75, 5.0,
        ],
    );
    // Vertex: the B-spline basis reproduces linear data, v_i = i + 1 gives j + 2 + t on span j.
    assert_widths(
        &w(r#"float[] widths = [1, 2, 3, 4, 5, 1, 1, 1, 1] (interpolation = "vertex")"#),
        &[
            2.0, 2.25, 2.5, 2.75, 3.0, 3.25, 3.5, 3.75, 4.0, 1.0, 1.0, 1.0, 1.0, 1.0,
        ],
    );
}

#[test]
fn widths_of_the_wrong_size() {
    // 2 values declared vertex fit uniform: read as uniform, with a warning.
    let scene = load_usda(&BSPLINE_TWO.replace(
        "WIDTHS",
        r#"float[] widths = [0.2, 0.4] (interpolation = "vertex")"#,
    ))
    .unwrap();
    assert_eq!(scene.strands.widths[0], 0.2);
    assert!(warned(&scene, "read as uniform"), "{:?}", scene.warnings);
    // 7 values fit nothing: an error naming the prim.
    let err = load_usda(&BSPLINE_TWO.replace(
        "WIDTHS",
        r#"float[] widths = [1, 1, 1, 1, 1, 1, 1] (interpolation = "vertex")"#,
    ))
    .unwrap_err();
    assert_eq!(err.location.as_deref(), Some("/c"), "{err}");
    assert!(err.message.contains("widths"), "{err}");
}

#[test]
fn widths_scale_with_the_world_transform_and_inherit() {
    let scene = load_usda(
        r#"
def Xform "x" {
    double3 xformOp:scale = (3, 3, 3)
    uniform token[] xformOpOrder = ["xformOp:scale"]
    float[] primvars:widths = [0.5] (interpolation = "constant")
    def BasisCurves "c" {
        uniform token type = "linear"
        int[] curveVertexCounts = [2]
        point3f[] points = [(0,0,0), (1,0,0)]
    }
}"#,
    )
    .unwrap();
    // A constant primvar on an ancestor is inherited; a uniform scale of 3 triples the width.
    assert_widths(&scene.strands.widths, &[1.5, 1.5]);
    assert_vec(scene.strands.points[1], Vec3::new(3.0, 0.0, 0.0), 1e-6);
}

fn curve_points(body: &str, segments: u32) -> SceneDescription {
    let options = UsdOptions {
        segments_per_span: segments,
        ..Default::default()
    };
    let scene = load_usda_with(body, &LoadLimits::default(), &options).unwrap();
    scene.strands.validate().unwrap();
    scene
}

#[test]
fn periodic_curves_close() {
    // Periodic bspline square: 4 spans of 4 segments, 17 points, first == last; varying
    // widths have 4 values (one per span start), the last span runs back to the first.
    let scene = curve_points(
        r#"
def BasisCurves "c" {
    uniform token type = "cubic"
    uniform token basis = "bspline"
    uniform token wrap = "periodic"
    int[] curveVertexCounts = [4]
    point3f[] points = [(0,0,0), (1,0,0), (1,1,0), (0,1,0)]
    float[] widths = [1, 2, 3, 4] (interpolation = "varying")
}"#,
        4,
    );
    let p = &scene.strands.points;
    assert_eq!(p.len(), 17);
    assert_vec(p[0], p[16], 1e-6);
    // Span 0 is P0 P1 P2 P3 (periodic repeats 4 - vstep = 3 initial points): it starts at
    // (P0 + 4 P1 + P2) / 6.
    assert_vec(p[0], Vec3::new(5.0 / 6.0, 1.0 / 6.0, 0.0), 1e-6);
    assert_widths(&scene.strands.widths[12..], &[4.0, 3.25, 2.5, 1.75, 1.0]);

    // Periodic linear triangle: 3 spans, 4 points, closed.
    let scene = curve_points(
        r#"
def BasisCurves "c" {
    uniform token type = "linear"
    uniform token wrap = "periodic"
    int[] curveVertexCounts = [3]
    point3f[] points = [(0,0,0), (1,0,0), (0,1,0)]
}"#,
        4,
    );
    assert_eq!(scene.strands.points.len(), 4);
    assert_eq!(scene.strands.points[3], Vec3::ZERO);

    // Periodic bezier, 6 CVs: 2 spans (P0..P3, P3 P4 P5 P0), 2 varying values.
    let scene = curve_points(
        r#"
def BasisCurves "c" {
    uniform token type = "cubic"
    uniform token basis = "bezier"
    uniform token wrap = "periodic"
    int[] curveVertexCounts = [6]
    point3f[] points = [(0,0,0), (1,0,0), (2,0,0), (3,0,0), (2,1,0), (1,1,0)]
    float[] widths = [1, 3] (interpolation = "varying")
}"#,
        2,
    );
    let p = &scene.strands.points;
    assert_eq!(p.len(), 5);
    assert_vec(p[2], Vec3::new(3.0, 0.0, 0.0), 1e-6);
    assert_vec(p[4], Vec3::ZERO, 1e-6);
    assert_widths(&scene.strands.widths, &[1.0, 2.0, 3.0, 2.0, 1.0]);
}

#[test]
fn pinned_and_catmull_rom_curves_hit_their_control_points() {
    for basis in ["bspline", "catmullRom"] {
        // Pinned: phantom points make the curve start at P0 and end at P[n-1]; 3 CVs give 2
        // spans.
        let scene = curve_points(
            &format!(
                r#"
def BasisCurves "c" {{
    uniform token type = "cubic"
    uniform token basis = "{basis}"
    uniform token wrap = "pinned"
    int[] curveVertexCounts = [3]
    point3f[] points = [(0,0,0), (1,2,0), (3,0,0)]
    float[] widths = [1, 2, 5] (interpolation = "vertex")
}}"#
            ),
            4,
        );
        let p = &scene.strands.points;
        assert_eq!(p.len(), 9, "{basis}");
        assert_vec(p[0], Vec3::ZERO, 1e-6);
        assert_vec(p[8], Vec3::new(3.0, 0.0, 0.0), 1e-6);
        // Vertex widths use the same phantom points.
        assert_close(scene.strands.widths[0], 1.0, 1e-6);
        assert_close(scene.strands.widths[8], 5.0, 1e-6);
    }
    // Nonperiodic Catmull-Rom passes through P1 .. P[n-2] at span ends.
    let scene = curve_points(
        r#"
def BasisCurves "c" {
    uniform token type = "cubic"
    uniform token basis = "catmullRom"
    int[] curveVertexCounts = [5]
    point3f[] points = [(0,0,0), (1,0,0), (2,1,0), (3,0,0), (4,0,0)]
}"#,
        3,
    );
    let p = &scene.strands.points;
    assert_eq!(p.len(), 7);
    assert_vec(p[0], Vec3::new(1.0, 0.0, 0.0), 1e-6);
    assert_vec(p[3], Vec3::new(2.0, 1.0, 0.0), 1e-6);
    assert_vec(p[6], Vec3::new(3.0, 0.0, 0.0), 1e-6);
}

#[test]
fn display_opacity_and_color() {
    let scene = load_usda(
        r#"
def BasisCurves "a" {
    uniform token type = "linear"
    int[] curveVertexCounts = [2, 2]
    point3f[] points = [(0,0,0), (1,0,0), (0,1,0), (1,1,0)]
    float[] primvars:displayOpacity = [0.2, 0.4, 0.6, 1.0] (interpolation = "vertex")
    color3f[] primvars:displayColor = [(1,0,0), (0,1,0)] (interpolation = "uniform")
}
def BasisCurves "b" {
    uniform token type = "linear"
    int[] curveVertexCounts = [2]
    point3f[] points = [(0,0,1), (1,0,1)]
}"#,
    )
    .unwrap();
    assert!(scene.strand_opacity_authored);
    // Per-strand mean of vertex opacities; an unauthored prim gets 1.
    assert_widths(&scene.strands.opacities, &[0.3, 0.8, 1.0]);
    // Colours per vertex; the prim without colour gets white.
    assert_eq!(
        scene.strand_colors,
        vec![Vec3::X, Vec3::X, Vec3::Y, Vec3::Y, Vec3::ONE, Vec3::ONE]
    );
}

// ------------------------------------------------------------------------------------------
// Meshes.

fn quad_and_pentagon(extra: &str) -> String {
    format!(
        r#"
def Mesh "m" {{
    int[] faceVertexCounts = [4, 5]
    int[] faceVertexIndices = [0, 1, 2, 3, 1, 4, 5, 6, 2]
    point3f[] points = [(0,0,0), (1,0,0), (1,1,0), (0,1,0), (2,0,0), (2.5,0.5,0), (2,1,0)]
    {extra}
}}"#
    )
}

#[test]
fn mesh_fan_triangulation_and_computed_normals() {
    let scene = load_usda(&quad_and_pentagon("")).unwrap();
    let m = &scene.meshes[0];
    assert_eq!(m.name, "/m");
    assert_eq!(
        m.triangles,
        vec![[0, 1, 2], [0, 2, 3], [1, 4, 5], [1, 5, 6], [1, 6, 2]]
    );
    assert!(!m.normals_authored);
    assert_eq!(m.normals.len(), 15);
    assert!(m.normals.iter().all(|n| n.distance(Vec3::Z) < 1e-6));
    assert!(!m.double_sided);
    assert_eq!(m.color, DEFAULT_MESH_COLOR);
}

#[test]
fn mesh_face_varying_and_indexed_normals() {
    // Nine distinct faceVarying normals, one per face-vertex slot.
    let fv: Vec<Vec3> = (0..9)
        .map(|i| Vec3::new(0.1 * i as f32, 0.0, 1.0).normalize())
        .collect();
    let list = fv
        .iter()
        .map(|n| format!("({}, {}, {})", n.x, n.y, n.z))
        .collect::<Vec<_>>()
        .join(", ");
    let scene = load_usda(&quad_and_pentagon(&format!(
        r#"normal3f[] normals = [{list}] (interpolation = "faceVarying")"#
    )))
    .unwrap();
    let m = &scene.meshes[0];
    assert!(m.normals_authored);
    // Triangles' slots: (0 1 2) (0 2 3) (4 5 6) (4 6 7) (4 7 8).
    let slots = [0, 1, 2, 0, 2, 3, 4, 5, 6, 4, 6, 7, 4, 7, 8];
    for (corner, &slot) in slots.iter().enumerate() {
        assert_vec(m.normals[corner], fv[slot], 1e-5);
    }
    // Indexed uniform primvars:normals: face 0 gets value 1, face 1 value 0.
    let scene = load_usda(&quad_and_pentagon(
        r#"normal3f[] primvars:normals = [(0, 0, 1), (0, 1, 0)] (interpolation = "uniform")
           int[] primvars:normals:indices = [1, 0]"#,
    ))
    .unwrap();
    let m = &scene.meshes[0];
    assert!(m.normals[..6].iter().all(|&n| n == Vec3::Y));
    assert!(m.normals[6..].iter().all(|&n| n == Vec3::Z));
}

#[test]
fn mesh_orientation_double_sided_and_color() {
    let scene = load_usda(&quad_and_pentagon(
        r#"uniform token orientation = "leftHanded"
           uniform bool doubleSided = true
           color3f[] primvars:displayColor = [(1, 0, 0), (0, 0, 1)] (interpolation = "uniform")"#,
    ))
    .unwrap();
    let m = &scene.meshes[0];
    // Winding reversed: the front (b - a) x (c - a) is now -Z, and so are smooth normals.
    assert_eq!(m.triangles[0], [0, 2, 1]);
    for t in &m.triangles {
        let [a, b, c] = t.map(|i| m.positions[i as usize]);
        assert!((b - a).cross(c - a).z < 0.0);
    }
    assert!(m.normals.iter().all(|n| n.distance(Vec3::NEG_Z) < 1e-6));
    assert!(m.double_sided);
    assert_vec(m.color, Vec3::new(0.5, 0.0, 0.5), 1e-6);

    // A mirroring transform also reverses the winding (right-handed mesh, scale x by -1).
    let scene = load_usda(&format!(
        r#"def Xform "x" {{
    double3 xformOp:scale = (-1, 1, 1)
    uniform token[] xformOpOrder = ["xformOp:scale"]
    {}
}}"#,
        quad_and_pentagon("")
    ))
    .unwrap();
    let m = &scene.meshes[0];
    assert_eq!(m.triangles[0], [0, 2, 1]);
    assert!(m.normals.iter().all(|n| n.distance(Vec3::Z) < 1e-6));
}

#[test]
fn mesh_holes_and_sloppy_primvars() {
    // Face 1 (the pentagon) is a hole; a non-array displayColor is ignored with a warning.
    let scene = load_usda(&quad_and_pentagon(
        r#"int[] holeIndices = [1]
           color3f primvars:displayColor = (1, 0, 0)"#,
    ))
    .unwrap();
    let m = &scene.meshes[0];
    assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    assert_eq!(m.color, DEFAULT_MESH_COLOR);
    assert!(warned(&scene, "displayColor"), "{:?}", scene.warnings);
}

#[test]
fn implicit_shapes_are_tessellated_outward() {
    let scene = load_usda(
        r#"
def Sphere "s" {
    double radius = 2
}
def Cube "c" {
    double size = 4
}
def Cylinder "y" {
    double radius = 1
    double height = 3
    uniform token axis = "X"
}"#,
    )
    .unwrap();
    assert_eq!(scene.meshes.len(), 3);
    for m in &scene.meshes {
        for (t, tri) in m.triangles.iter().enumerate() {
            let [a, b, c] = tri.map(|i| m.positions[i as usize]);
            let centre = (a + b + c) / 3.0;
            assert!(
                (b - a).cross(c - a).dot(centre) > 0.0,
                "{} triangle {t}",
                m.name
            );
        }
    }
    let (lo, hi) = scene.meshes[0]
        .positions
        .iter()
        .fold((Vec3::MAX, Vec3::MIN), |(lo, hi), &p| {
            (lo.min(p), hi.max(p))
        });
    assert_vec(lo, Vec3::splat(-2.0), 1e-5);
    assert_vec(hi, Vec3::splat(2.0), 1e-5);
    let (lo, hi) = scene.meshes[2]
        .positions
        .iter()
        .fold((Vec3::MAX, Vec3::MIN), |(lo, hi), &p| {
            (lo.min(p), hi.max(p))
        });
    assert_vec(lo, Vec3::new(-1.5, -1.0, -1.0), 1e-5);
    assert_vec(hi, Vec3::new(1.5, 1.0, 1.0), 1e-5);
    assert_eq!(scene.meshes[1].triangles.len(), 12);
}

// ------------------------------------------------------------------------------------------
// Transforms and stage metadata.

const NESTED: &str = r#"
def Xform "A" {
    double3 xformOp:translate = (1, 2, 3)
    float xformOp:rotateZ = 90
    double3 xformOp:scale = (2, 2, 2)
    uniform token[] xformOpOrder = ["xformOp:translate", "xformOp:rotateZ", "xformOp:scale"]
    def Xform "B" {
        double3 xformOp:translate = (0, 0, 1)
        uniform token[] xformOpOrder = ["xformOp:translate"]
        def BasisCurves "c" {
            uniform token type = "linear"
            int[] curveVertexCounts = [2]
            point3f[] points = [(1, 0, 0), (1, 1, 0)]
            float[] widths = [0.1] (interpolation = "constant")
        }
    }
}"#;

#[test]
fn nested_transforms_by_hand() {
    let scene = load_usda(NESTED).unwrap();
    // By hand: (1,0,0) + B (0,0,1) = (1,0,1); scale 2 -> (2,0,2); rotateZ 90 (x,y) -> (-y,x)
    // -> (0,2,2); translate -> (1,4,5). (1,1,0) -> (1,1,1) -> (2,2,2) -> (-2,2,2) -> (-1,4,5).
    assert_vec(scene.strands.points[0], Vec3::new(1.0, 4.0, 5.0), 1e-6);
    assert_vec(scene.strands.points[1], Vec3::new(-1.0, 4.0, 5.0), 1e-6);
    assert_widths(&scene.strands.widths, &[0.2, 0.2]);
}

#[test]
fn z_up_stages_turn_to_y_up() {
    let scene = load_usda(&format!(
        r#"(
    upAxis = "Z"
    metersPerUnit = 1
)
{NESTED}
def Camera "cam" {{
    double3 xformOp:translate = (0, -5, 0)
    float xformOp:rotateX = 90
    uniform token[] xformOpOrder = ["xformOp:translate", "xformOp:rotateX"]
}}"#
    ))
    .unwrap();
    // (x, y, z) -> (x, z, -y).
    assert_vec(scene.strands.points[0], Vec3::new(1.0, 5.0, -4.0), 1e-6);
    assert_vec(scene.strands.points[1], Vec3::new(-1.0, 5.0, -4.0), 1e-6);
    assert_eq!(scene.meters_per_unit, Some(1.0));
    // A Z-up camera at y = -5 turned to look along +Y (rotateX 90) with +Z up: in +Y-up world
    // it sits at z = +5, looks along -Z, with +Y up.
    let cam = &scene.cameras[0];
    assert_vec(
        cam.to_world.transform_point3(Vec3::ZERO),
        Vec3::new(0.0, 0.0, 5.0),
        1e-6,
    );
    assert_vec(
        cam.to_world.transform_vector3(Vec3::NEG_Z),
        Vec3::NEG_Z,
        1e-6,
    );
    assert_vec(cam.to_world.transform_vector3(Vec3::Y), Vec3::Y, 1e-6);
}

#[test]
fn dome_light_1_follows_the_stage_up_axis() {
    // poleAxis "scene" on a Z-up stage: the pole is file +Z, which is world +Y after the turn.
    let scene = load_usda(
        r#"(
    upAxis = "Z"
)
def DomeLight_1 "dome" {}
def DomeLight "legacy" {}"#,
    )
    .unwrap();
    assert_vec(
        scene.lights[0].to_world.transform_vector3(Vec3::Y),
        Vec3::Y,
        1e-6,
    );
    // The legacy DomeLight's pole is its own +Y, file +Y, which is world -Z.
    assert_vec(
        scene.lights[1].to_world.transform_vector3(Vec3::Y),
        Vec3::NEG_Z,
        1e-6,
    );
}

#[test]
fn invisible_and_guide_prims_are_skipped() {
    let scene = load_usda(
        r#"
def Xform "hidden" {
    token visibility = "invisible"
    def BasisCurves "c" {
        uniform token type = "linear"
        int[] curveVertexCounts = [2]
        point3f[] points = [(0,0,0), (1,0,0)]
    }
}
def BasisCurves "guide" {
    uniform token purpose = "guide"
    uniform token type = "linear"
    int[] curveVertexCounts = [2]
    point3f[] points = [(0,0,0), (1,0,0)]
}
def BasisCurves "shown" {
    uniform token type = "linear"
    int[] curveVertexCounts = [2]
    point3f[] points = [(0,0,0), (1,0,0)]
}
def NurbsCurves "n" {
    int[] curveVertexCounts = [4]
    point3f[] points = [(0,0,0), (1,0,0), (2,0,0), (3,0,0)]
}"#,
    )
    .unwrap();
    assert_eq!(scene.strands.len(), 1);
    assert!(warned(&scene, "NurbsCurves"), "{:?}", scene.warnings);
}

// ------------------------------------------------------------------------------------------
// Cameras and lights.

#[test]
fn camera_field_of_view() {
    let scene = load_usda(
        r#"
def Camera "cam" {
    float focalLength = 35
    float horizontalAperture = 36
    float verticalAperture = 24
}"#,
    )
    .unwrap();
    let cam = &scene.cameras[0];
    assert_close(
        cam.horizontal_fov.unwrap(),
        2.0 * (36.0f32 / 70.0).atan(),
        1e-6,
    );
    assert_close(
        cam.vertical_fov.unwrap(),
        2.0 * (24.0f32 / 70.0).atan(),
        1e-6,
    );
    assert_eq!(cam.to_world, Mat4::IDENTITY);
}

fn one_light(body: &str) -> igloo::io::Light {
    let scene = load_usda(body).unwrap();
    assert_eq!(scene.lights.len(), 1, "{:?}", scene.warnings);
    scene.lights.into_iter().next().unwrap()
}

#[test]
fn light_radiance_with_and_without_normalize() {
    let rect = |normalize: bool, scale: f32| {
        one_light(&format!(
            r#"
def RectLight "l" {{
    float inputs:width = 2
    float inputs:height = 3
    float inputs:intensity = 10
    float inputs:exposure = 1
    color3f inputs:color = (1, 0.5, 0.25)
    bool inputs:normalize = {normalize}
    double3 xformOp:scale = ({scale}, {scale}, {scale})
    uniform token[] xformOpOrder = ["xformOp:scale"]
}}"#
        ))
    };
    // intensity 10 * 2^1 * colour.
    let base = Vec3::new(20.0, 10.0, 5.0);
    assert_vec(rect(false, 1.0).radiance, base, 1e-6);
    assert_vec(rect(true, 1.0).radiance, base / 6.0, 1e-6);
    // World-space area: 2 * 3 * 2^2.
    let l = rect(true, 2.0);
    assert_vec(l.radiance, base / 24.0, 1e-6);
    assert_eq!(
        l.shape,
        LightShape::Rect {
            width: 2.0,
            height: 3.0
        }
    );

    let disk = one_light(
        r#"def DiskLight "l" {
    float inputs:radius = 0.5
    float inputs:intensity = 4
    bool inputs:normalize = true
}"#,
    );
    assert_vec(disk.radiance, Vec3::splat(16.0 / PI), 1e-6);
    assert_eq!(disk.shape, LightShape::Disk { radius: 0.5 });

    let sphere = |normalize: bool| {
        one_light(&format!(
            r#"def SphereLight "l" {{
    float inputs:radius = 2
    float inputs:intensity = 8
    bool inputs:normalize = {normalize}
}}"#
        ))
    };
    assert_vec(sphere(false).radiance, Vec3::splat(8.0), 1e-6);
    assert_vec(sphere(true).radiance, Vec3::splat(8.0 / (16.0 * PI)), 1e-6);

    // DistantLight: sizeFactor pi sin^2(angle / 2) up to a half angle of 90 degrees, then
    // pi (2 - sin^2); angle in degrees becomes radians.
    let distant = |angle: f32, normalize: bool| {
        one_light(&format!(
            r#"def DistantLight "l" {{
    float inputs:angle = {angle}
    float inputs:intensity = 3
    bool inputs:normalize = {normalize}
}}"#
        ))
    };
    let l = distant(60.0, true);
    assert_vec(l.radiance, Vec3::splat(3.0 / (PI * 0.25)), 1e-6);
    assert_eq!(
        l.shape,
        LightShape::Distant {
            angle: 60f32.to_radians()
        }
    );
    assert_vec(distant(60.0, false).radiance, Vec3::splat(3.0), 1e-6);
    assert_vec(distant(0.0, true).radiance, Vec3::splat(3.0), 1e-6);
    assert_vec(
        distant(270.0, true).radiance,
        Vec3::splat(3.0 / (1.5 * PI)),
        1e-5,
    );

    // DomeLight ignores normalize.
    let dome = one_light(
        r#"def DomeLight "l" {
    float inputs:intensity = 2
    bool inputs:normalize = true
}"#,
    );
    assert_vec(dome.radiance, Vec3::splat(2.0), 1e-6);
    assert_eq!(dome.shape, LightShape::Dome { texture: None });
}

#[test]
fn light_defaults_old_names_and_temperature() {
    // Schema fallbacks: DistantLight intensity 50000, angle 0.53 degrees.
    let l = one_light(r#"def DistantLight "l" {}"#);
    assert_vec(l.radiance, Vec3::splat(50_000.0), 1e-6);
    assert_eq!(
        l.shape,
        LightShape::Distant {
            angle: 0.53f32.to_radians()
        }
    );
    // Pre-21.05 unprefixed names.
    let l = one_light(
        r#"def RectLight "l" {
    float intensity = 5
    float width = 4
}"#,
    );
    assert_vec(l.radiance, Vec3::splat(5.0), 1e-6);
    assert_eq!(
        l.shape,
        LightShape::Rect {
            width: 4.0,
            height: 1.0
        }
    );
    // Colour temperature 3000 K: pxr's UsdLux.BlackbodyTemperatureAsRgb(3000) =
    // (1.7710284, 0.84429353, 0.27203175).
    let l = one_light(
        r#"def SphereLight "l" {
    bool inputs:enableColorTemperature = true
    float inputs:colorTemperature = 3000
}"#,
    );
    assert_vec(
        l.radiance,
        Vec3::new(1.771_028_4, 0.844_293_53, 0.272_031_75),
        1e-6,
    );
    // A rect light turned by rotateX 90 emits toward its local -Z: world +Y.
    let l = one_light(
        r#"def RectLight "l" {
    float xformOp:rotateX = 90
    uniform token[] xformOpOrder = ["xformOp:rotateX"]
}"#,
    );
    assert_vec(l.to_world.transform_vector3(Vec3::NEG_Z), Vec3::Y, 1e-6);
}

#[test]
fn dome_texture_resolves_against_its_layer() {
    let dir = TempDir::new("dome");
    dir.write("sub/env.hdr", b"#?RADIANCE\n");
    dir.write(
        "sub/lights.usda",
        r#"#usda 1.0
def DomeLight "found" {
    asset inputs:texture:file = @env.hdr@
}
def DomeLight "missing" {
    asset inputs:texture:file = @missing.exr@
}
def DomeLight_1 "poleZ" {
    uniform token poleAxis = "Z"
}
"#,
    );
    let root = dir.write(
        "scene.usda",
        "#usda 1.0\n(\n    subLayers = [@sub/lights.usda@]\n)\n",
    );
    let scene = load(&root, &LoadLimits::default()).unwrap();
    assert_eq!(scene.lights.len(), 3);
    let found = dir.0.join("sub/env.hdr").canonicalize().unwrap();
    match &scene.lights[0].shape {
        LightShape::Dome { texture: Some(t) } => assert_eq!(t.canonicalize().unwrap(), found),
        other => panic!("{other:?}"),
    }
    assert_eq!(scene.lights[1].shape, LightShape::Dome { texture: None });
    assert!(warned(&scene, "missing.exr"), "{:?}", scene.warnings);
    // DomeLight_1 with poleAxis Z: the texture's top (light-space +Y) is world +Z.
    assert_vec(
        scene.lights[2].to_world.transform_vector3(Vec3::Y),
        Vec3::Z,
        1e-6,
    );
}

// ------------------------------------------------------------------------------------------
// Hostile and broken input.

fn error_of(body: &str) -> Error {
    load_usda(body).unwrap_err()
}

#[test]
fn nan_points_negative_widths_and_bad_counts_are_errors() {
    let curve = |counts: &str, points: &str, widths: &str| {
        format!(
            r#"def BasisCurves "c" {{
    uniform token type = "linear"
    int[] curveVertexCounts = [{counts}]
    point3f[] points = [{points}]
    {widths}
}}"#
        )
    };
    let e = error_of(&curve("2", "(0,0,0), (nan,0,0)", ""));
    assert_eq!(e.location.as_deref(), Some("/c"));
    assert!(e.message.contains("NaN"), "{e}");
    assert!(e.path.ends_with("scene.usda"));

    let e = error_of(&curve(
        "2",
        "(0,0,0), (1,0,0)",
        "float[] widths = [0.1, -0.1]",
    ));
    assert_eq!(e.location.as_deref(), Some("/c"));
    assert!(e.message.contains("-0.1"), "{e}");

    let e = error_of(&curve("3", "(0,0,0), (1,0,0)", ""));
    assert!(e.message.contains("sum to 3"), "{e}");

    let e = error_of(&curve("-1, 3", "(0,0,0), (1,0,0)", ""));
    assert!(e.message.contains("negative"), "{e}");

    // 5 CVs are no valid bezier curve.
    let e = error_of(
        r#"def BasisCurves "c" {
    int[] curveVertexCounts = [5]
    point3f[] points = [(0,0,0), (1,0,0), (2,0,0), (3,0,0), (4,0,0)]
}"#,
    );
    assert!(e.message.contains("4, 7, 10"), "{e}");

    // Mesh indices out of range.
    let e = error_of(
        r#"def Mesh "m" {
    int[] faceVertexCounts = [3]
    int[] faceVertexIndices = [0, 1, 7]
    point3f[] points = [(0,0,0), (1,0,0), (0,1,0)]
}"#,
    );
    assert_eq!(e.location.as_deref(), Some("/m"));
    assert!(e.message.contains("out of range"), "{e}");

    // A NaN transform.
    let e = error_of(
        r#"def Xform "x" {
    double3 xformOp:translate = (nan, 0, 0)
    uniform token[] xformOpOrder = ["xformOp:translate"]
    def Mesh "m" {
        int[] faceVertexCounts = [3]
        int[] faceVertexIndices = [0, 1, 2]
        point3f[] points = [(0,0,0), (1,0,0), (0,1,0)]
    }
}"#,
    );
    assert_eq!(e.location.as_deref(), Some("/x/m"));
}

#[test]
fn counts_beyond_the_limits_are_errors() {
    let body = r#"def BasisCurves "c" {
    uniform token type = "cubic"
    uniform token basis = "bspline"
    int[] curveVertexCounts = [4, 4]
    point3f[] points = [(0,0,0), (1,0,0), (2,0,0), (3,0,0), (0,0,0), (1,0,0), (2,0,0), (3,0,0)]
}"#;
    let limits = LoadLimits {
        max_points: 6,
        ..Default::default()
    };
    let e = load_usda_with(body, &limits, &UsdOptions::default()).unwrap_err();
    assert!(e.message.contains("limit"), "{e}");
    assert_eq!(e.location.as_deref(), Some("/c"));
    // The control points fit, the 2 * 5 tessellated ones do not.
    let limits = LoadLimits {
        max_points: 9,
        ..Default::default()
    };
    let e = load_usda_with(body, &limits, &UsdOptions::default()).unwrap_err();
    assert!(e.message.contains("tessellated"), "{e}");
    // A huge segments_per_span is caught by the same check.
    let options = UsdOptions {
        segments_per_span: u32::MAX,
        ..Default::default()
    };
    let e = load_usda_with(body, &LoadLimits::default(), &options).unwrap_err();
    assert!(e.message.contains("limit"), "{e}");
    // A huge vertex count is checked against the points before anything is allocated.
    let e = error_of(
        r#"def BasisCurves "c" {
    uniform token type = "linear"
    int[] curveVertexCounts = [2147483647]
    point3f[] points = [(0,0,0), (1,0,0)]
}"#,
    );
    assert!(e.message.contains("2147483647"), "{e}");
    let limits = LoadLimits {
        max_strands: 1,
        ..Default::default()
    };
    assert!(load_usda_with(body, &limits, &UsdOptions::default()).is_err());
    let limits = LoadLimits {
        max_triangles: 4,
        ..Default::default()
    };
    let e = load_usda_with(&quad_and_pentagon(""), &limits, &UsdOptions::default()).unwrap_err();
    assert!(e.message.contains("limit"), "{e}");
}

#[test]
fn missing_sublayer_and_reference_are_warnings() {
    let scene = load_usda(
        r#"(
    subLayers = [@no_such_sublayer.usda@]
)
def Xform "x" (references = @no_such_reference.usda@) {}
def BasisCurves "c" {
    uniform token type = "linear"
    int[] curveVertexCounts = [2]
    point3f[] points = [(0,0,0), (1,0,0)]
}"#,
    )
    .unwrap();
    assert_eq!(scene.strands.len(), 1);
    assert!(
        warned(&scene, "no_such_sublayer.usda"),
        "{:?}",
        scene.warnings
    );
    assert!(
        warned(&scene, "no_such_reference.usda"),
        "{:?}",
        scene.warnings
    );
}

#[test]
fn layers_outside_the_scene_folder_are_reported() {
    let outer = TempDir::new("outside");
    outer.write("shared.usda", "#usda 1.0\n");
    let inner = outer.write(
        "scene/scene.usda",
        "#usda 1.0\n(\n    subLayers = [@../shared.usda@]\n)\n",
    );
    let scene = load(&inner, &LoadLimits::default()).unwrap();
    assert!(
        warned(&scene, "outside the scene's folder"),
        "{:?}",
        scene.warnings
    );
}

#[test]
fn corrupt_truncated_and_missing_files_are_errors() {
    let dir = TempDir::new("corrupt");
    let garbage: Vec<u8> = (0..4096u32)
        .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
        .collect();
    let usdc = dir.write("garbage.usdc", &garbage);
    let e = load(&usdc, &LoadLimits::default()).unwrap_err();
    assert_eq!(e.path, usdc);
    assert!(e.message.contains("USD"), "{e}");
    assert!(e.to_string().contains("garbage.usdc"), "{e}");

    let full = r#"#usda 1.0
def BasisCurves "c" {
    uniform token type = "linear"
    int[] curveVertexCounts = [2]
    point3f[] points = [(0,0,0), (1,0,0)]
}
"#;
    let truncated = dir.write("truncated.usda", &full[..full.len() / 2]);
    let e = load(&truncated, &LoadLimits::default()).unwrap_err();
    assert_eq!(e.path, truncated);

    let missing = dir.0.join("missing.usda");
    let e = load(&missing, &LoadLimits::default()).unwrap_err();
    assert_eq!(e.path, missing);
}

#[test]
fn a_missing_pxr_is_a_clear_error() {
    // The embedded interpreter is process-wide; run the check in a child without the venv.
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .args(["--ignored", "--exact", "pxr_missing_child", "--nocapture"])
        .env_remove("IGLOO_USD_VENV")
        .env_remove("VIRTUAL_ENV")
        .env_remove("PYTHONPATH")
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    if text.contains("pxr is installed system-wide") {
        return; // nothing to check on this machine
    }
    assert!(text.contains("pip install usd-core"), "{text}");
}

#[test]
#[ignore = "run by a_missing_pxr_is_a_clear_error in a child process"]
fn pxr_missing_child() {
    let Err(e) = load(
        &data("usdwg_shaderball_camera.usda"),
        &LoadLimits::default(),
    ) else {
        println!("pxr is installed system-wide");
        return;
    };
    println!("{e}");
    assert!(e.message.contains("IGLOO_USD_VENV"), "{e}");
}

#[test]
fn time_samples_need_a_time() {
    let body = r#"def BasisCurves "c" {
    uniform token type = "linear"
    int[] curveVertexCounts = [2]
    point3f[] points.timeSamples = {
        1: [(0,0,0), (1,0,0)],
        2: [(0,0,0), (2,0,0)],
    }
}"#;
    // At the default time USD ignores samples: nothing loads, and a warning says why.
    let scene = load_usda(body).unwrap();
    assert!(scene.strands.is_empty());
    assert!(warned(&scene, "UsdOptions::time"), "{:?}", scene.warnings);
    let options = UsdOptions {
        time: Some(2.0),
        ..Default::default()
    };
    let scene = load_usda_with(body, &LoadLimits::default(), &options).unwrap();
    assert_eq!(scene.strands.points[1], Vec3::new(2.0, 0.0, 0.0));
}

// ------------------------------------------------------------------------------------------
// Speed (not asserted).

/// Write `curves.usdc` with 10,000 cubic bspline curves of 32 points and vertex widths: in
/// one BasisCurves prim (`one_prim`) or one prim per curve.
fn write_timing_file(dir: &TempDir, one_prim: bool) -> PathBuf {
    let path = dir.0.join(if one_prim { "one.usdc" } else { "many.usdc" });
    let venv = std::env::var("IGLOO_USD_VENV").expect("IGLOO_USD_VENV");
    let script = r#"
import sys
from pxr import Gf, Usd, UsdGeom, Vt
n, k = 10000, 32
stage = Usd.Stage.CreateNew(sys.argv[1])
def curves(path, first, count):
    c = UsdGeom.BasisCurves.Define(stage, path)
    c.CreateTypeAttr("cubic"); c.CreateBasisAttr("bspline")
    c.CreateCurveVertexCountsAttr(Vt.IntArray([k] * count))
    c.CreatePointsAttr(Vt.Vec3fArray([Gf.Vec3f(i % 100, j, i // 100)
                                      for i in range(first, first + count) for j in range(k)]))
    c.CreateWidthsAttr(Vt.FloatArray([0.01] * (count * k))); c.SetWidthsInterpolation("vertex")
if sys.argv[2] == "one":
    curves("/hair", 0, n)
else:
    for i in range(n):
        curves("/hair/c%d" % i, i, 1)
stage.Save()
"#;
    let mode = if one_prim { "one" } else { "many" };
    let status = std::process::Command::new(Path::new(&venv).join("bin/python"))
        .args(["-c", script, path.to_str().unwrap(), mode])
        .status()
        .unwrap();
    assert!(status.success());
    path
}

#[test]
#[ignore = "timing; run with --ignored --nocapture"]
fn load_time_10k_curves_of_32_points() {
    let dir = TempDir::new("timing");
    for one_prim in [true, false] {
        let path = write_timing_file(&dir, one_prim);
        let bytes = std::fs::metadata(&path).unwrap().len();
        for round in 0..3 {
            let start = std::time::Instant::now();
            let scene = load(&path, &LoadLimits::default()).unwrap();
            let took = start.elapsed();
            println!(
                "{}, round {round}: {} curves, {} points after tessellation, from {bytes} bytes \
                 of usdc: {:.3} s",
                if one_prim { "1 prim" } else { "10,000 prims" },
                scene.strands.len(),
                scene.strands.points.len(),
                took.as_secs_f64()
            );
        }
    }
}
