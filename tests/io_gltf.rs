//! The glTF loader against small files written here: no glTF file is in shared/data. Buffers
//! go in as data URIs, as external `.bin` files and as the binary chunk of a `.glb`.
#![cfg(feature = "gltf")]

use glam::{Mat4, Quat, Vec3};
use igloo::io::{gltf, LightShape, LoadLimits, SceneDescription};
use std::path::{Path, PathBuf};

/// A fresh folder for one test's files.
fn temp_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("io_gltf")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[track_caller]
fn assert_error(err: igloo::io::Error, file: &str, what: &str) -> igloo::io::Error {
    let text = err.to_string();
    assert!(text.contains(file), "error does not name {file}: {text}");
    assert!(text.contains(what), "error lacks '{what}': {text}");
    err
}

#[track_caller]
fn assert_close(a: Vec3, b: Vec3) {
    assert!((a - b).length() < 1e-5, "{a} != {b}");
}

fn base64(data: &[u8]) -> String {
    const T: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::new();
    for c in data.chunks(3) {
        let b = [
            c[0],
            c.get(1).copied().unwrap_or(0),
            c.get(2).copied().unwrap_or(0),
        ];
        let n = (b[0] as u32) << 16 | (b[1] as u32) << 8 | b[2] as u32;
        for k in 0..4 {
            if k <= c.len() {
                s.push(T[(n >> (18 - 6 * k)) as usize & 63] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

/// Where the builder puts the binary data.
enum Buffer<'a> {
    DataUri,
    File(&'a str),
    Glb,
}

/// Accessors (each with its own buffer view) over one buffer, and the JSON around them.
#[derive(Default)]
struct Builder {
    bin: Vec<u8>,
    views: Vec<String>,
    accessors: Vec<String>,
}

impl Builder {
    fn push(&mut self, bytes: &[u8], accessor: String) -> usize {
        let offset = self.bin.len();
        self.bin.extend_from_slice(bytes);
        while self.bin.len() % 4 != 0 {
            self.bin.push(0);
        }
        self.views.push(format!(
            r#"{{"buffer":0,"byteOffset":{offset},"byteLength":{}}}"#,
            bytes.len()
        ));
        let view = self.views.len() - 1;
        self.accessors
            .push(format!(r#"{{"bufferView":{view},{accessor}}}"#));
        self.accessors.len() - 1
    }

    /// Float `VEC3`s (with the `min`/`max` a POSITION needs).
    fn vec3(&mut self, values: &[[f32; 3]]) -> usize {
        let bytes: Vec<u8> = values
            .iter()
            .flatten()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let (mut lo, mut hi) = ([f32::MAX; 3], [f32::MIN; 3]);
        for v in values {
            for k in 0..3 {
                if v[k].is_finite() {
                    lo[k] = lo[k].min(v[k]);
                    hi[k] = hi[k].max(v[k]);
                }
            }
        }
        let json = format!(
            r#""componentType":5126,"count":{},"type":"VEC3","min":{lo:?},"max":{hi:?}"#,
            values.len()
        );
        self.push(&bytes, json)
    }

    fn scalars(&mut self, values: &[f32]) -> usize {
        let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        let json = format!(
            r#""componentType":5126,"count":{},"type":"SCALAR""#,
            values.len()
        );
        self.push(&bytes, json)
    }

    fn indices(&mut self, values: &[u16]) -> usize {
        let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        let json = format!(
            r#""componentType":5123,"count":{},"type":"SCALAR""#,
            values.len()
        );
        self.push(&bytes, json)
    }

    /// Normalized u8 `VEC4` colours.
    fn rgba8(&mut self, values: &[[u8; 4]]) -> usize {
        let json = format!(
            r#""componentType":5121,"normalized":true,"count":{},"type":"VEC4""#,
            values.len()
        );
        self.push(values.as_flattened(), json)
    }

    /// The whole document; `rest` holds its other top-level members (meshes, nodes, …).
    fn json(&self, buffer: &Buffer, rest: &str) -> String {
        let uri = match buffer {
            Buffer::DataUri => format!(
                r#""uri":"data:application/octet-stream;base64,{}","#,
                base64(&self.bin)
            ),
            Buffer::File(name) => format!(r#""uri":"{name}","#),
            Buffer::Glb => String::new(),
        };
        format!(
            r#"{{"asset":{{"version":"2.0"}},"buffers":[{{{uri}"byteLength":{}}}],"bufferViews":[{}],"accessors":[{}],{rest}}}"#,
            self.bin.len(),
            self.views.join(","),
            self.accessors.join(",")
        )
    }

    fn glb(&self, rest: &str) -> Vec<u8> {
        let mut json = self.json(&Buffer::Glb, rest).into_bytes();
        while json.len() % 4 != 0 {
            json.push(b' ');
        }
        let total = 12 + 8 + json.len() + 8 + self.bin.len();
        let mut out = b"glTF".to_vec();
        for v in [2, total, json.len()] {
            out.extend((v as u32).to_le_bytes());
        }
        out.extend(b"JSON");
        out.extend(&json);
        out.extend((self.bin.len() as u32).to_le_bytes());
        out.extend(b"BIN\0");
        out.extend(&self.bin);
        out
    }
}

fn parse(json: &str) -> Result<SceneDescription, igloo::io::Error> {
    gltf::parse(
        json.as_bytes(),
        Path::new("mem.gltf"),
        &LoadLimits::default(),
    )
}

/// Six strand primitives' worth of data under a two-level node hierarchy.
fn strands_file() -> (Builder, String) {
    let mut b = Builder::default();
    // Primitive 0: indexed LINES (0,1)(1,2)(2,3) then (4,5): strands [0 1 2 3] and [4 5].
    let p0 = b.vec3(&(0..6).map(|i| [i as f32, 0.0, 0.0]).collect::<Vec<_>>());
    let i0 = b.indices(&[0, 1, 1, 2, 2, 3, 4, 5]);
    let w0 = b.scalars(&[0.1, 0.2, 0.3, 0.4, 0.5, 0.6]);
    let o0 = b.scalars(&[0.2, 0.4, 0.6, 0.8, 1.0, 0.5]);
    let c0 = b.vec3(
        &(0..6)
            .map(|i| [i as f32 / 10.0, 0.5, 1.0])
            .collect::<Vec<_>>(),
    );
    // Primitive 1: LINES without indices: strands [0 1] and [2 3].
    let p1 = b.vec3(&(0..4).map(|i| [0.0, i as f32, 1.0]).collect::<Vec<_>>());
    // Primitive 2: a LINE_STRIP with u8 RGBA colours.
    let p2 = b.vec3(&[[0.0, 0.0, 3.0], [1.0, 0.0, 3.0], [2.0, 0.0, 3.0]]);
    let c2 = b.rgba8(&[[255, 0, 0, 255], [0, 255, 0, 255], [0, 0, 255, 128]]);
    // Primitive 3: a LINE_LOOP, closed back to its first vertex.
    let p3 = b.vec3(&[[0.0, 0.0, 4.0], [1.0, 0.0, 4.0], [1.0, 1.0, 4.0]]);
    let rest = format!(
        r#""scene":0,"scenes":[{{"nodes":[0]}}],
        "nodes":[{{"name":"root","translation":[10,0,0],"scale":[2,2,2],"children":[1]}},
                 {{"name":"hair","rotation":[0,0,0.70710677,0.70710677],"mesh":0}}],
        "meshes":[{{"name":"strands","primitives":[
            {{"mode":1,"indices":{i0},"attributes":{{"POSITION":{p0},"_WIDTH":{w0},"_OPACITY":{o0},"COLOR_0":{c0}}}}},
            {{"mode":1,"attributes":{{"POSITION":{p1}}}}},
            {{"mode":3,"attributes":{{"POSITION":{p2},"COLOR_0":{c2}}}}},
            {{"mode":2,"attributes":{{"POSITION":{p3}}}}}]}}]"#
    );
    (b, rest)
}

#[test]
fn strands_lines_strips_loops_and_attributes() {
    let (b, rest) = strands_file();
    let scene = parse(&b.json(&Buffer::DataUri, &rest)).unwrap();
    let s = &scene.strands;
    assert_eq!(s.counts, vec![4, 2, 2, 2, 3, 4]);

    // World = translate(10, 0, 0) · scale(2) · rotate 90° about +Z.
    let world = Mat4::from_scale_rotation_translation(
        Vec3::splat(2.0),
        Quat::from_rotation_z(std::f32::consts::FRAC_PI_2),
        Vec3::new(10.0, 0.0, 0.0),
    );
    let local: Vec<Vec3> = [0, 1, 2, 3, 4, 5]
        .map(|i| Vec3::new(i as f32, 0.0, 0.0))
        .into_iter()
        .chain((0..4).map(|i| Vec3::new(0.0, i as f32, 1.0)))
        .chain([0.0, 1.0, 2.0].map(|x| Vec3::new(x, 0.0, 3.0)))
        .chain([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 0.0]].map(|[x, y]| Vec3::new(x, y, 4.0)))
        .collect();
    assert_eq!(s.points.len(), local.len());
    for (p, l) in s.points.iter().zip(&local) {
        assert_close(*p, world.transform_point3(*l));
    }
    // By hand: (1, 0, 0) -> (0, 1, 0) -> (0, 2, 0) -> (10, 2, 0).
    assert_close(s.points[1], Vec3::new(10.0, 2.0, 0.0));

    // _WIDTH scaled by the node's scale; the rest get 0.001 × the strands' bounding diagonal.
    for (k, w) in [0.2f32, 0.4, 0.6, 0.8, 1.0, 1.2].iter().enumerate() {
        assert!((s.widths[k] - w).abs() < 1e-6, "width {k}: {}", s.widths[k]);
    }
    let (lo, hi) = local.iter().fold((Vec3::MAX, Vec3::MIN), |(lo, hi), l| {
        let p = world.transform_point3(*l);
        (lo.min(p), hi.max(p))
    });
    let default = 0.001 * (hi - lo).length();
    assert!(s.widths[6..].iter().all(|w| (w - default).abs() < 1e-6));
    assert!(
        scene.warnings.iter().any(|w| w.contains("_WIDTH")),
        "{:?}",
        scene.warnings
    );

    // Opacity: the mean of _OPACITY over each strand; 1 elsewhere.
    let expected = [0.5, 0.75, 1.0, 1.0, 1.0, 1.0];
    for (a, e) in s.opacities.iter().zip(expected) {
        assert!((a - e).abs() < 1e-6, "{:?}", s.opacities);
    }
    assert!(scene.strand_opacity_authored);

    // Colours per vertex: float RGB, white where a primitive has none, normalized u8 RGBA.
    let c = &scene.strand_colors;
    assert_eq!(c.len(), 17);
    assert_close(c[2], Vec3::new(0.2, 0.5, 1.0));
    assert_close(c[5], Vec3::new(0.5, 0.5, 1.0));
    assert!(c[6..10].iter().all(|&c| c == Vec3::ONE));
    assert_eq!(&c[10..13], &[Vec3::X, Vec3::Y, Vec3::Z]);
    assert!(c[13..].iter().all(|&c| c == Vec3::ONE));
    assert_eq!(scene.meters_per_unit, Some(1.0));
    assert!(scene.meshes.is_empty());
}

#[test]
fn without_opacity_it_is_not_authored() {
    let mut b = Builder::default();
    let p = b.vec3(&[[0.0; 3], [1.0, 0.0, 0.0]]);
    let w = b.scalars(&[0.5, 0.5]);
    let rest = format!(
        r#""scenes":[{{"nodes":[0]}}],"nodes":[{{"mesh":0}}],
        "meshes":[{{"primitives":[{{"mode":3,"attributes":{{"POSITION":{p},"_WIDTH":{w}}}}}]}}]"#
    );
    let scene = parse(&b.json(&Buffer::DataUri, &rest)).unwrap();
    assert_eq!(scene.strands.opacities, vec![1.0]);
    assert!(!scene.strand_opacity_authored);
    assert!(scene.strand_colors.is_empty());
    assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
}

/// Triangles of every mode, with and without normals, two instances (one mirrored), cameras
/// and lights.
fn mesh_file() -> (Builder, String) {
    let mut b = Builder::default();
    let square = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
    ];
    let p0 = b.vec3(&square);
    let n0 = b.vec3(&[[0.0, 0.0, 1.0]; 4]);
    let i0 = b.indices(&[0, 1, 2, 0, 2, 3]);
    let p1 = b.vec3(&[[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [0.0, 1.0, 1.0]]);
    let p2 = b.vec3(&[
        [0.0, 0.0, 2.0],
        [1.0, 0.0, 2.0],
        [0.0, 1.0, 2.0],
        [1.0, 1.0, 2.0],
    ]);
    let p3 = b.vec3(&[
        [0.0, 0.0, 3.0],
        [1.0, 0.0, 3.0],
        [0.0, 1.0, 3.0],
        [-1.0, 0.0, 3.0],
        [0.0, -1.0, 3.0],
    ]);
    let rest = format!(
        r#""scene":0,"scenes":[{{"nodes":[0,1,2,3,4,5,6]}}],
        "extensionsUsed":["KHR_lights_punctual"],
        "extensions":{{"KHR_lights_punctual":{{"lights":[
            {{"name":"sun","type":"directional","color":[1,0.5,0.25],"intensity":3}},
            {{"type":"point","intensity":2}},
            {{"type":"spot","spot":{{"innerConeAngle":0.1,"outerConeAngle":0.5}}}}]}}}},
        "materials":[{{"pbrMetallicRoughness":{{"baseColorFactor":[0.2,0.4,0.6,1]}},"doubleSided":true}}],
        "cameras":[{{"type":"perspective","perspective":{{"yfov":0.8,"aspectRatio":1.5,"znear":0.1}}}},
                   {{"type":"orthographic","orthographic":{{"xmag":1,"ymag":1,"znear":0.1,"zfar":10}}}}],
        "nodes":[{{"name":"plain","mesh":0}},
                 {{"name":"mirrored","mesh":0,"scale":[1,1,-1]}},
                 {{"name":"eye","camera":0,"translation":[0,1,5]}},
                 {{"camera":1}},
                 {{"extensions":{{"KHR_lights_punctual":{{"light":0}}}},"rotation":[-0.38268343,0,0,0.9238795]}},
                 {{"extensions":{{"KHR_lights_punctual":{{"light":1}}}},"translation":[0,3,0]}},
                 {{"extensions":{{"KHR_lights_punctual":{{"light":2}}}}}}],
        "meshes":[{{"name":"shapes","primitives":[
            {{"indices":{i0},"material":0,"attributes":{{"POSITION":{p0},"NORMAL":{n0}}}}},
            {{"attributes":{{"POSITION":{p1}}}}},
            {{"mode":5,"attributes":{{"POSITION":{p2}}}}},
            {{"mode":6,"attributes":{{"POSITION":{p3}}}}}]}}]"#
    );
    (b, rest)
}

#[test]
fn meshes_of_every_mode_with_instances_cameras_and_lights() {
    let (b, rest) = mesh_file();
    let scene = parse(&b.json(&Buffer::DataUri, &rest)).unwrap();
    assert!(scene.strands.is_empty());
    assert_eq!(scene.meshes.len(), 8, "4 primitives × 2 instances");
    let triangle_counts: Vec<usize> = scene.meshes.iter().map(|m| m.triangles.len()).collect();
    assert_eq!(triangle_counts, vec![2, 1, 2, 3, 2, 1, 2, 3]);
    let [plain, unlit, strip, fan] = [0, 1, 2, 3].map(|k| &scene.meshes[k]);
    assert_eq!(plain.name, "plain");
    assert!(plain.normals_authored && !unlit.normals_authored);
    assert_eq!(plain.color, Vec3::new(0.2, 0.4, 0.6));
    assert!(plain.double_sided);
    assert_eq!(unlit.color, Vec3::ONE, "the default material");
    assert!(!unlit.double_sided);
    // TRIANGLE_STRIP: (0 1 2) then (1 3 2); TRIANGLE_FAN: (1 2 0) (2 3 0) (3 4 0).
    assert_eq!(strip.triangles, vec![[0, 1, 2], [1, 3, 2]]);
    assert_eq!(fan.triangles, vec![[1, 2, 0], [2, 3, 0], [3, 4, 0]]);

    for mesh in &scene.meshes {
        assert_eq!(mesh.normals.len(), 3 * mesh.triangles.len());
        // Each corner's normal agrees with its triangle's winding, mirrored instance included.
        for (t, tri) in mesh.triangles.iter().enumerate() {
            let [a, b, c] = tri.map(|i| mesh.positions[i as usize]);
            let face = (b - a).cross(c - a).normalize();
            for k in 0..3 {
                assert!(
                    mesh.normals[3 * t + k].dot(face) > 0.999,
                    "{} triangle {t}: normal {} face {face}",
                    mesh.name,
                    mesh.normals[3 * t + k]
                );
            }
        }
    }
    // The mirrored instance: z negated, normals -Z.
    let mirrored = &scene.meshes[4];
    assert_eq!(mirrored.name, "mirrored");
    assert_eq!(scene.meshes[5].positions[0], Vec3::new(0.0, 0.0, -1.0));
    assert!(mirrored.normals.iter().all(|&n| n == Vec3::NEG_Z));

    // One perspective camera (the orthographic one is skipped with a warning).
    assert_eq!(scene.cameras.len(), 1);
    let cam = &scene.cameras[0];
    assert_eq!(cam.name, "eye");
    assert_eq!(
        cam.to_world,
        Mat4::from_translation(Vec3::new(0.0, 1.0, 5.0))
    );
    assert_eq!(cam.vertical_fov, Some(0.8));
    let h = 2.0 * (0.4f32.tan() * 1.5).atan();
    assert!((cam.horizontal_fov.unwrap() - h).abs() < 1e-6);
    assert!(scene.warnings.iter().any(|w| w.contains("orthographic")));

    // Lights: directional -> Distant, point and spot -> radius-0 spheres.
    assert_eq!(scene.lights.len(), 3);
    let sun = &scene.lights[0];
    assert_eq!(sun.name, "sun");
    assert_eq!(sun.shape, LightShape::Distant { angle: 0.0 });
    assert_eq!(sun.radiance, Vec3::new(3.0, 1.5, 0.75));
    // Rotated -45° about X: it shines along (0, -sin 45°, -cos 45°).
    let dir = sun.to_world.transform_vector3(Vec3::NEG_Z);
    assert_close(dir, Vec3::new(0.0, -1.0, -1.0).normalize());
    assert_eq!(scene.lights[1].shape, LightShape::Sphere { radius: 0.0 });
    assert_eq!(scene.lights[1].radiance, Vec3::splat(2.0));
    assert_eq!(
        scene.lights[1].to_world.w_axis.truncate(),
        Vec3::new(0.0, 3.0, 0.0)
    );
    assert_eq!(scene.lights[2].shape, LightShape::Sphere { radius: 0.0 });
    assert!(scene.warnings.iter().any(|w| w.contains("spot")));
    assert!(scene.warnings.iter().all(|w| w.contains("mem.gltf")));
}

#[test]
fn glb_and_external_buffers_give_the_same_scene() {
    let (b, rest) = mesh_file();
    let reference = parse(&b.json(&Buffer::DataUri, &rest)).unwrap();

    let dir = temp_dir("forms");
    let glb = b.glb(&rest);
    std::fs::write(dir.join("scene.glb"), &glb).unwrap();
    let from_glb = gltf::load(&dir.join("scene.glb"), &LoadLimits::default()).unwrap();
    assert_eq!(from_glb.meshes, reference.meshes);
    assert_eq!(from_glb.cameras, reference.cameras);
    assert_eq!(from_glb.lights, reference.lights);
    let parsed = gltf::parse(&glb, Path::new("scene.glb"), &LoadLimits::default()).unwrap();
    assert_eq!(parsed.meshes, reference.meshes);

    // External buffer, with a space in its (percent-encoded) name; and through `io::load`.
    std::fs::write(dir.join("my data.bin"), &b.bin).unwrap();
    let json = b.json(&Buffer::File("my%20data.bin"), &rest);
    std::fs::write(dir.join("scene.gltf"), &json).unwrap();
    let external = igloo::io::load(&dir.join("scene.gltf"), &LoadLimits::default()).unwrap();
    assert_eq!(external.meshes, reference.meshes);

    // An external buffer cannot be read when parsing from memory.
    let err = gltf::parse(
        json.as_bytes(),
        Path::new("scene.gltf"),
        &LoadLimits::default(),
    )
    .unwrap_err();
    assert_error(err, "scene.gltf", "my%20data.bin");
}

#[test]
fn a_missing_buffer_file_is_an_error_naming_it() {
    let (b, rest) = mesh_file();
    let dir = temp_dir("missing");
    std::fs::write(
        dir.join("scene.gltf"),
        b.json(&Buffer::File("absent.bin"), &rest),
    )
    .unwrap();
    let err = gltf::load(&dir.join("scene.gltf"), &LoadLimits::default()).unwrap_err();
    assert_eq!(err.location.as_deref(), Some("buffer 0"));
    assert_error(err, "scene.gltf", "absent.bin");

    // A short one.
    std::fs::write(dir.join("short.bin"), &b.bin[..10]).unwrap();
    std::fs::write(
        dir.join("short.gltf"),
        b.json(&Buffer::File("short.bin"), &rest),
    )
    .unwrap();
    let err = gltf::load(&dir.join("short.gltf"), &LoadLimits::default()).unwrap_err();
    assert_error(err, "short.gltf", "byteLength");

    // A URI that decodes to bad UTF-8, and one of an unsupported scheme.
    for uri in ["%FF%FE.bin", "https://example.com/x.bin"] {
        std::fs::write(dir.join("odd.gltf"), b.json(&Buffer::File(uri), &rest)).unwrap();
        let err = gltf::load(&dir.join("odd.gltf"), &LoadLimits::default()).unwrap_err();
        assert_error(err, "odd.gltf", "unsupported buffer URI");
    }
    let err = gltf::load(Path::new("/nonexistent/none.glb"), &LoadLimits::default()).unwrap_err();
    assert_error(err, "none.glb", "cannot read");
}

#[test]
fn every_prefix_of_a_glb_fails_cleanly() {
    let (b, rest) = mesh_file();
    let glb = b.glb(&rest);
    for len in 0..glb.len() {
        let err = gltf::parse(&glb[..len], Path::new("cut.glb"), &LoadLimits::default())
            .expect_err(&format!("a {len}-byte prefix loaded"));
        assert_error(err, "cut.glb", "");
    }
    assert!(gltf::parse(&glb, Path::new("cut.glb"), &LoadLimits::default()).is_ok());
}

/// One LINE_STRIP primitive over `positions`, with `attributes` extra JSON.
fn one_strip(b: &mut Builder, positions: &[[f32; 3]], attributes: &str) -> String {
    let p = b.vec3(positions);
    format!(
        r#""scenes":[{{"nodes":[0]}}],"nodes":[{{"mesh":0}}],
        "meshes":[{{"primitives":[{{"mode":3,"attributes":{{"POSITION":{p}{attributes}}}}}]}}]"#
    )
}

#[test]
fn bad_values_are_errors() {
    let line = [[0.0; 3], [1.0, 0.0, 0.0]];
    let mut b = Builder::default();
    let w = b.scalars(&[0.1, -0.1]);
    let rest = one_strip(&mut b, &line, &format!(r#","_WIDTH":{w}"#));
    assert_error(
        parse(&b.json(&Buffer::DataUri, &rest)).unwrap_err(),
        "mem.gltf",
        "_WIDTH 1",
    );

    let mut b = Builder::default();
    let o = b.scalars(&[0.5, 1.5]);
    let rest = one_strip(&mut b, &line, &format!(r#","_OPACITY":{o}"#));
    assert_error(
        parse(&b.json(&Buffer::DataUri, &rest)).unwrap_err(),
        "mem.gltf",
        "_OPACITY 1",
    );

    let mut b = Builder::default();
    let rest = one_strip(&mut b, &[[0.0; 3], [f32::NAN, 0.0, 0.0]], "");
    assert_error(
        parse(&b.json(&Buffer::DataUri, &rest)).unwrap_err(),
        "mem.gltf",
        "not finite",
    );

    // A width attribute with the wrong count.
    let mut b = Builder::default();
    let w = b.scalars(&[0.1, 0.1, 0.1]);
    let rest = one_strip(&mut b, &line, &format!(r#","_WIDTH":{w}"#));
    assert_error(
        parse(&b.json(&Buffer::DataUri, &rest)).unwrap_err(),
        "mem.gltf",
        "3 values for 2",
    );

    // An index naming no vertex.
    let mut b = Builder::default();
    let p = b.vec3(&line);
    let i = b.indices(&[0, 1, 1, 7]);
    let rest = format!(
        r#""scenes":[{{"nodes":[0]}}],"nodes":[{{"mesh":0}}],
        "meshes":[{{"primitives":[{{"mode":1,"indices":{i},"attributes":{{"POSITION":{p}}}}}]}}]"#
    );
    assert_error(
        parse(&b.json(&Buffer::DataUri, &rest)).unwrap_err(),
        "mem.gltf",
        "index 7",
    );
}

#[test]
fn hostile_accessors_are_errors_not_panics() {
    let line = [[0.0; 3], [1.0, 0.0, 0.0]];
    let cases = [
        // More elements than the view holds.
        (
            r#""count":2,"type":"VEC3""#,
            r#""count":50,"type":"VEC3""#,
            "runs past",
        ),
        // A type the reader would not expect.
        (
            r#""count":2,"type":"VEC3""#,
            r#""count":2,"type":"VEC2""#,
            "expected one of",
        ),
        // Count 0.
        (
            r#""count":2,"type":"VEC3""#,
            r#""count":0,"type":"VEC3""#,
            "count 0",
        ),
        // An offset past the end.
        (
            r#""bufferView":0,"#,
            r#""bufferView":0,"byteOffset":400,"#,
            "runs past",
        ),
        // A view past its buffer.
        (
            r#""byteOffset":0,"byteLength":24"#,
            r#""byteOffset":4000,"byteLength":24"#,
            "buffer view 0",
        ),
        // A stride shorter than an element.
        (
            r#""byteOffset":0,"byteLength":24}"#,
            r#""byteOffset":0,"byteLength":24,"byteStride":4}"#,
            "byteStride",
        ),
        // Sparse storage.
        (
            r#""count":2,"type":"VEC3""#,
            r#""count":2,"type":"VEC3","sparse":{"count":1,"indices":{"bufferView":0,"componentType":5121},"values":{"bufferView":0}}"#,
            "sparse",
        ),
    ];
    for (from, to, what) in cases {
        let mut b = Builder::default();
        let rest = one_strip(&mut b, &line, "");
        let json = b.json(&Buffer::DataUri, &rest);
        assert!(json.contains(from), "{json}");
        let json = json.replacen(from, to, 1);
        let err = parse(&json).expect_err(to);
        assert_error(err, "mem.gltf", what);
    }
}

#[test]
fn hostile_documents_are_errors_not_panics() {
    let line = [[0.0; 3], [1.0, 0.0, 0.0]];
    let mut b = Builder::default();
    let rest = one_strip(&mut b, &line, "");
    let json = b.json(&Buffer::DataUri, &rest);
    let edits = [
        // A cycle in the node hierarchy.
        (
            r#""nodes":[{"mesh":0}]"#,
            r#""nodes":[{"mesh":0,"children":[1]},{"children":[0]}]"#,
        ),
        // A child shared by two parents.
        (
            r#""nodes":[{"mesh":0}]"#,
            r#""nodes":[{"children":[1,2]},{"children":[2]},{"mesh":0}]"#,
        ),
        // Node indices out of range.
        (r#""nodes":[{"mesh":0}]"#, r#""nodes":[{"mesh":5}]"#),
        (r#""scenes":[{"nodes":[0]}]"#, r#""scenes":[{"nodes":[9]}]"#),
        // A light reference with no lights.
        (
            r#""nodes":[{"mesh":0}]"#,
            r#""nodes":[{"mesh":0,"extensions":{"KHR_lights_punctual":{"light":0}}}]"#,
        ),
        // Not JSON at all.
        (r#""asset""#, r#"asset"#),
    ];
    for (from, to) in edits {
        assert!(json.contains(from));
        let edited = json.replacen(from, to, 1);
        let err = parse(&edited).expect_err(to);
        assert_error(err, "mem.gltf", "");
    }
    // The cycle is found by the loader (glTF's validation lets it through).
    let cycle = json.replacen(
        r#""nodes":[{"mesh":0}]"#,
        r#""nodes":[{"mesh":0,"children":[1]},{"children":[0]}]"#,
        1,
    );
    assert_error(parse(&cycle).unwrap_err(), "mem.gltf", "cycle");
}

/// fuzz/regressions/gltf/position_names_no_accessor.gltf: gltf-json 1.4.1's validation indexed
/// the accessors with a POSITION unchecked and panicked.
#[test]
fn a_position_naming_no_accessor_is_an_error_not_a_panic() {
    let mut b = Builder::default();
    let rest = one_strip(&mut b, &[[0.0; 3], [1.0, 0.0, 0.0]], "");
    assert_eq!(b.accessors.len(), 1);
    let json = b
        .json(&Buffer::DataUri, &rest)
        .replacen(r#""POSITION":0"#, r#""POSITION":99"#, 1);
    assert!(json.contains(r#""POSITION":99"#));
    let err = parse(&json).unwrap_err();
    assert_eq!(
        err.location.as_deref(),
        Some("mesh 0 primitive 0: POSITION")
    );
    assert_error(
        err,
        "mem.gltf",
        "names accessor 99, but the file has 1 accessor",
    );

    // Through `load` too, and in a GLB.
    let dir = temp_dir("position_names_no_accessor");
    let file = dir.join("bad.gltf");
    std::fs::write(&file, &json).unwrap();
    let err = gltf::load(&file, &LoadLimits::default()).unwrap_err();
    assert_error(err, "bad.gltf", "accessor 99");
    let glb = b.glb(&rest.replacen(r#""POSITION":0"#, r#""POSITION":99"#, 1));
    let err = gltf::parse(&glb, Path::new("bad.glb"), &LoadLimits::default()).unwrap_err();
    assert_error(err, "bad.glb", "accessor 99");

    // The fuzzer's input: no accessors at all.
    let minimal =
        r#"{"asset":{"version":"2.0"},"meshes":[{"primitives":[{"attributes":{"POSITION":0}}]}]}"#;
    assert_error(
        parse(minimal).unwrap_err(),
        "mem.gltf",
        "names accessor 0, but the file has 0 accessors",
    );
}

/// Every index the loader follows is checked against its array, with an error that says which.
#[test]
fn out_of_range_indices_are_named() {
    let line = [[0.0; 3], [1.0, 0.0, 0.0]];
    let mut b = Builder::default();
    let rest = one_strip(&mut b, &line, "");
    let json = b.json(&Buffer::DataUri, &rest);
    let cases = [
        (
            r#""POSITION":0"#,
            r#""POSITION":0,"NORMAL":3"#,
            "mesh 0 primitive 0: NORMAL",
            "accessor 3",
        ),
        (
            r#""mode":3,"#,
            r#""mode":3,"indices":7,"#,
            "mesh 0 primitive 0: indices",
            "accessor 7",
        ),
        (
            r#""mode":3,"#,
            r#""mode":3,"material":2,"#,
            "mesh 0 primitive 0: material",
            "material 2, but the file has 0 materials",
        ),
        (
            r#""mode":3,"#,
            r#""mode":3,"targets":[{"POSITION":5}],"#,
            "mesh 0 primitive 0: morph target 0 POSITION",
            "accessor 5",
        ),
        (
            r#"{"bufferView":0,"#,
            r#"{"bufferView":4,"#,
            "accessor 0",
            "buffer view 4, but the file has 1 buffer view",
        ),
        (
            r#"{"buffer":0,"#,
            r#"{"buffer":1,"#,
            "buffer view 0",
            "buffer 1, but the file has 1 buffer",
        ),
        (
            r#""nodes":[{"mesh":0}]"#,
            r#""nodes":[{"mesh":2}]"#,
            "node 0",
            "mesh 2, but the file has 1 mesh",
        ),
        (
            r#""nodes":[{"mesh":0}]"#,
            r#""nodes":[{"name":"n","mesh":0,"camera":0}]"#,
            "node 0 'n'",
            "camera 0, but the file has 0 cameras",
        ),
        (
            r#""nodes":[{"mesh":0}]"#,
            r#""nodes":[{"mesh":0,"children":[1]}]"#,
            "node 0: children",
            "node 1, but the file has 1 node",
        ),
        (
            r#""nodes":[{"mesh":0}]"#,
            r#""nodes":[{"mesh":0,"extensions":{"KHR_lights_punctual":{"light":0}}}]"#,
            "node 0: KHR_lights_punctual",
            "light 0",
        ),
        (
            r#""scenes":[{"nodes":[0]}]"#,
            r#""scenes":[{"nodes":[0,3]}]"#,
            "scene 0",
            "node 3",
        ),
        (
            r#""scenes":[{"nodes":[0]}]"#,
            r#""scene":1,"scenes":[{"nodes":[0]}]"#,
            "scene",
            "scene 1, but the file has 1 scene",
        ),
    ];
    for (from, to, at, what) in cases {
        assert!(json.contains(from), "{from} not in {json}");
        let err = parse(&json.replacen(from, to, 1)).expect_err(to);
        assert_eq!(err.location.as_deref(), Some(at), "{to}: {err}");
        assert_error(err, "mem.gltf", what);
    }
}

#[test]
fn limits_count_every_instance() {
    let (b, rest) = mesh_file();
    let json = b.json(&Buffer::DataUri, &rest);
    // Two instances of 8 triangles each.
    for (max_triangles, ok) in [(16, true), (15, false)] {
        let limits = LoadLimits {
            max_triangles,
            ..LoadLimits::default()
        };
        let result = gltf::parse(json.as_bytes(), Path::new("lim.gltf"), &limits);
        match (result, ok) {
            (Ok(_), true) => {}
            (Err(e), false) => {
                assert_error(e, "lim.gltf", "limit");
            }
            (r, _) => panic!("max_triangles {max_triangles}: {r:?}"),
        }
    }
    let (b, rest) = strands_file();
    let json = b.json(&Buffer::DataUri, &rest);
    let limits = LoadLimits {
        max_points: 8,
        ..LoadLimits::default()
    };
    let err = gltf::parse(json.as_bytes(), Path::new("lim.gltf"), &limits).unwrap_err();
    assert_error(err, "lim.gltf", "limit");
}

#[test]
fn a_file_without_scenes_loads_its_root_nodes() {
    let mut b = Builder::default();
    let rest = one_strip(&mut b, &[[0.0; 3], [1.0, 0.0, 0.0]], "");
    let json = b
        .json(&Buffer::DataUri, &rest)
        .replacen(r#""scenes":[{"nodes":[0]}],"#, "", 1);
    let scene = parse(&json).unwrap();
    assert_eq!(scene.strands.counts, vec![2]);
    assert!(scene.warnings.iter().any(|w| w.contains("no scene")));
}

#[test]
fn inconsistent_cameras_and_glb_headers_do_not_panic() {
    // A camera typed perspective with only orthographic properties: glTF's validation passes
    // it and `gltf::Camera::projection` would panic.
    let (b, rest) = mesh_file();
    let json = b.json(&Buffer::DataUri, &rest);
    let from = r#"{"type":"orthographic","orthographic""#;
    assert!(json.contains(from));
    let scene = parse(&json.replacen(from, r#"{"type":"perspective","orthographic""#, 1)).unwrap();
    assert_eq!(scene.cameras.len(), 1);
    assert!(scene
        .warnings
        .iter()
        .any(|w| w.contains("without perspective properties")));

    // A GLB whose length field is shorter than its own header.
    let mut glb = b.glb(&rest);
    glb[8..12].copy_from_slice(&5u32.to_le_bytes());
    let err = gltf::parse(&glb, Path::new("short.glb"), &LoadLimits::default()).unwrap_err();
    assert_eq!(err.location.as_deref(), Some("byte 8"));
    assert_error(err, "short.glb", "length 5");
}
