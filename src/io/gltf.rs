//! glTF 2.0 (`.gltf` with external or embedded buffers, and binary `.glb`), read with the
//! `gltf` crate.
//!
//! # What the loader makes of a file
//! The default scene (else the first; a file with no scene at all gets every node that is no
//! node's child, with a warning) is walked through its whole node hierarchy, each node's
//! transform applied to what it holds. glTF is Y-up and in metres, so nothing is converted and
//! [`SceneDescription::meters_per_unit`] is 1.
//!
//! - **Strands** from `LINES`, `LINE_STRIP` and `LINE_LOOP` primitives, indexed or not. In
//!   `LINES`, consecutive segments that share a vertex index, `(a, b), (b, c)`, are chained into
//!   one strand; any other pair starts a new strand (so non-indexed `LINES` give two-point
//!   strands). Custom vertex attributes:
//!   - `_WIDTH` (scalar float): the diameter at each vertex, scaled with the node (by the cube
//!     root of its transform's determinant). Without it, a strand gets 0.001 × the diagonal of
//!     the bounding box of all of the file's strand points ([`DEFAULT_WIDTH_FRACTION`]; that
//!     fraction itself where the box is a point), with a warning: about the diameter of a human
//!     hair on a head-sized model.
//!   - `_OPACITY` (scalar float in `[0, 1]`): a strand's opacity is the mean over its vertices.
//!     Without it opacity is 1 and [`SceneDescription::strand_opacity_authored`] stays false.
//!   - `COLOR_0` (RGB or RGBA; float, or normalized u8/u16): the strand vertex colours.
//! - **Meshes** from `TRIANGLES`, `TRIANGLE_STRIP` and `TRIANGLE_FAN` primitives, with their
//!   `NORMAL`s (transformed by the inverse transpose, and replaced by smooth normals where zero)
//!   or else [`Mesh::smooth_normals`]; the material's `baseColorFactor` (RGB) as colour and its
//!   `doubleSided`. A node whose transform mirrors (negative determinant) has its triangles'
//!   winding reversed, as glTF prescribes.
//! - **Cameras**: perspective ones, with `yfov` as [`Camera::vertical_fov`] and, where
//!   `aspectRatio` is given, the horizontal field of view it implies. Orthographic cameras (and
//!   any without usable perspective properties) are skipped with a warning.
//! - **Lights** (`KHR_lights_punctual`): directional lights become [`LightShape::Distant`] with
//!   angle 0; point and spot lights become a [`LightShape::Sphere`] of radius 0, a point light
//!   (a spot light's cone is dropped, with a warning). Radiance is `color × intensity`, in the
//!   extension's units (lux for directional lights, candela for the others).
//! - `POINTS` primitives, textures, skins and morph targets are ignored.
//!
//! # Checks
//! Every index the loader follows (scenes' nodes, nodes' children, meshes, cameras and lights,
//! primitives' accessors and materials, accessors' buffer views, buffer views' buffers) is
//! checked against the array it names before the `gltf` crate follows it (its own validation
//! indexes the accessors with a primitive's POSITION unchecked), then the whole document is
//! validated by the `gltf` crate. Buffers are resolved by this module (data URIs, the GLB binary chunk, files relative to the
//! `.gltf`); a missing file is an error naming it. Every accessor read is checked first: its
//! type, that it is not sparse (not supported), and that it lies within its buffer view and
//! buffer. Counts are checked against [`LoadLimits`] before reading, summed over the instances
//! of a mesh that several nodes use; indices must name a vertex, positions must be finite, and
//! the node hierarchy must be a tree (a cycle is an error). Errors name the file and the node,
//! mesh, primitive or accessor.

use super::{Camera, Error, Light, LightShape, LoadLimits, Mesh, SceneDescription};
use glam::{Mat3, Mat4, Vec3};
use gltf::accessor::{DataType, Dimensions};
use gltf::json::camera::Type as CameraType;
use gltf::json::validation::Checked;
use gltf::mesh::Mode;
use gltf::{Accessor, Semantic};
use std::io::Read;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// Default strand width, as a fraction of the diagonal of the strands' bounding box.
pub const DEFAULT_WIDTH_FRACTION: f32 = 0.001;

/// Load a `.gltf` or `.glb` file; external buffers are resolved against its folder.
pub fn load(path: &Path, limits: &LoadLimits) -> Result<SceneDescription, Error> {
    let bytes =
        std::fs::read(path).map_err(|e| Error::new(path, format!("cannot read the file: {e}")))?;
    let folder = path.parent().unwrap_or(Path::new(""));
    build(&bytes, path, limits, Some(folder))
}

/// Parse a `.glb`, or a `.gltf` whose buffers are all data URIs, held in memory; `path` names
/// it in errors. A buffer in an external file is an error here.
pub fn parse(bytes: &[u8], path: &Path, limits: &LoadLimits) -> Result<SceneDescription, Error> {
    build(bytes, path, limits, None)
}

fn build(
    bytes: &[u8],
    path: &Path,
    limits: &LoadLimits,
    folder: Option<&Path>,
) -> Result<SceneDescription, Error> {
    // gltf 1.4 subtracts the 12-byte header from a GLB's length field without a check.
    if let Some(&[b'g', b'l', b'T', b'F', _, _, _, _, a, b, c, d]) = bytes.get(..12) {
        let length = u32::from_le_bytes([a, b, c, d]);
        if length < 12 {
            return Err(Error::at(
                path,
                "byte 8",
                format!("the GLB header's length {length} is less than the header itself"),
            ));
        }
    }
    // Parsed without gltf's validation, whose primitive hook indexes the accessors with each
    // POSITION unchecked (gltf-json 1.4.1, src/mesh.rs:151) and panics on one that names none;
    // the indices are checked here first, then the document is validated.
    let invalid = |e: gltf::Error| Error::new(path, format!("not a valid glTF file: {e}"));
    let gltf::Gltf { document, blob } =
        gltf::Gltf::from_slice_without_validation(bytes).map_err(invalid)?;
    let json = document.into_json();
    check_indices(&json, path)?;
    let document = gltf::Document::from_json(json).map_err(invalid)?;
    let buffers = read_buffers(&document, blob, path, folder)?;
    let mut loader = Loader {
        path,
        document: &document,
        limits,
        buffers: &buffers,
        out: SceneDescription {
            meters_per_unit: Some(1.0),
            ..Default::default()
        },
        unwidthed: Vec::new(),
        strand_points: 0,
        triangles: 0,
        mesh_vertices: 0,
    };

    let roots: Vec<gltf::Node> = match document
        .default_scene()
        .or_else(|| document.scenes().next())
    {
        Some(scene) => scene.nodes().collect(),
        None => {
            let mut is_child = vec![false; document.nodes().len()];
            for child in document.nodes().flat_map(|n| n.children()) {
                if let Some(c) = is_child.get_mut(child.index()) {
                    *c = true;
                }
            }
            loader.warn(
                "the file has no scene; loading every node that is no node's child".to_string(),
            );
            document
                .nodes()
                .filter(|n| !is_child.get(n.index()).copied().unwrap_or(true))
                .collect()
        }
    };

    // Depth first with an explicit stack (a deep hierarchy cannot overflow the call stack).
    let mut visited = vec![false; document.nodes().len()];
    let mut stack: Vec<(gltf::Node, Mat4)> = roots
        .into_iter()
        .rev()
        .map(|n| (n, Mat4::IDENTITY))
        .collect();
    while let Some((node, parent)) = stack.pop() {
        let at = node_label(&node);
        match visited.get_mut(node.index()) {
            Some(seen) if !*seen => *seen = true,
            _ => {
                return Err(Error::at(
                    path,
                    at,
                    "reached twice: the node hierarchy has a cycle or a shared child",
                ))
            }
        }
        let world = parent * Mat4::from_cols_array_2d(&node.transform().matrix());
        if !world.is_finite() {
            return Err(Error::at(path, at, "the transform is not finite"));
        }
        if let Some(mesh) = node.mesh() {
            loader.mesh(&mesh, &node, world)?;
        }
        if let Some(camera) = node.camera() {
            loader.camera(&camera, &node, world);
        }
        if let Some(light) = node.light() {
            loader.light(&light, &node, world);
        }
        let children: Vec<gltf::Node> = node.children().collect();
        stack.extend(children.into_iter().rev().map(|c| (c, world)));
    }
    loader.finish()
}

/// `node 3 'name'`.
fn node_label(node: &gltf::Node) -> String {
    json_node_label(node.index(), node.name())
}

fn json_node_label(index: usize, name: Option<&str>) -> String {
    match name {
        Some(name) => format!("node {index} '{name}'"),
        None => format!("node {index}"),
    }
}

/// Check every index the loader follows, and every one that gltf's validation follows
/// unchecked, against the array it names: the default scene, the scenes' nodes, each node's
/// children, mesh, camera and `KHR_lights_punctual` light, each primitive's attribute, index,
/// morph-target accessors and material, each accessor's buffer views (its own and its sparse
/// ones) and each buffer view's buffer. An error names the file, the object holding the index
/// and what it names. gltf's validation checks the rest (textures, skins, animations, ...)
/// without indexing unchecked, and the `gltf` wrappers index only what it has passed. Cycles
/// in the node hierarchy are found by the walk in [`build`].
fn check_indices(root: &gltf::json::Root, path: &Path) -> Result<(), Error> {
    use gltf::json::extensions::scene::khr_lights_punctual::Light as JsonLight;
    type Noun = (&'static str, &'static str);
    const SCENE: Noun = ("scene", "scenes");
    const NODE: Noun = ("node", "nodes");
    const MESH: Noun = ("mesh", "meshes");
    const CAMERA: Noun = ("camera", "cameras");
    const LIGHT: Noun = ("light", "lights");
    const ACCESSOR: Noun = ("accessor", "accessors");
    const MATERIAL: Noun = ("material", "materials");
    const VIEW: Noun = ("buffer view", "buffer views");
    const BUFFER: Noun = ("buffer", "buffers");
    let lights = AsRef::<[JsonLight]>::as_ref(root).len();
    // The location is formatted only for an error.
    let check = |index: usize, len: usize, (one, many): Noun, at: &dyn Fn() -> String| {
        if index < len {
            return Ok(());
        }
        let noun = if len == 1 { one } else { many };
        Err(Error::at(
            path,
            at(),
            format!("names {one} {index}, but the file has {len} {noun}"),
        ))
    };

    if let Some(scene) = root.scene {
        check(scene.value(), root.scenes.len(), SCENE, &|| "scene".into())?;
    }
    for (s, scene) in root.scenes.iter().enumerate() {
        for node in &scene.nodes {
            check(node.value(), root.nodes.len(), NODE, &|| {
                format!("scene {s}")
            })?;
        }
    }
    for (n, node) in root.nodes.iter().enumerate() {
        let at = || json_node_label(n, node.name.as_deref());
        for child in node.children.iter().flatten() {
            check(child.value(), root.nodes.len(), NODE, &|| {
                format!("{}: children", at())
            })?;
        }
        if let Some(mesh) = node.mesh {
            check(mesh.value(), root.meshes.len(), MESH, &at)?;
        }
        if let Some(camera) = node.camera {
            check(camera.value(), root.cameras.len(), CAMERA, &at)?;
        }
        let light = node.extensions.as_ref();
        if let Some(light) = light.and_then(|e| e.khr_lights_punctual.as_ref()) {
            check(light.light.value(), lights, LIGHT, &|| {
                format!("{}: KHR_lights_punctual", at())
            })?;
        }
    }
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            let at = |what: &str| format!("mesh {m} primitive {p}: {what}");
            for (semantic, accessor) in &prim.attributes {
                check(accessor.value(), root.accessors.len(), ACCESSOR, &|| {
                    at(&semantic.to_string())
                })?;
            }
            if let Some(indices) = prim.indices {
                check(indices.value(), root.accessors.len(), ACCESSOR, &|| {
                    at("indices")
                })?;
            }
            if let Some(material) = prim.material {
                check(material.value(), root.materials.len(), MATERIAL, &|| {
                    at("material")
                })?;
            }
            for (t, target) in prim.targets.iter().flatten().enumerate() {
                let attributes = [
                    ("POSITION", target.positions),
                    ("NORMAL", target.normals),
                    ("TANGENT", target.tangents),
                ];
                for (what, accessor) in attributes {
                    if let Some(accessor) = accessor {
                        check(accessor.value(), root.accessors.len(), ACCESSOR, &|| {
                            at(&format!("morph target {t} {what}"))
                        })?;
                    }
                }
            }
        }
    }
    for (a, accessor) in root.accessors.iter().enumerate() {
        let views = [
            ("", accessor.buffer_view),
            (
                ": sparse indices",
                accessor.sparse.as_ref().map(|s| s.indices.buffer_view),
            ),
            (
                ": sparse values",
                accessor.sparse.as_ref().map(|s| s.values.buffer_view),
            ),
        ];
        for (what, view) in views {
            if let Some(view) = view {
                check(view.value(), root.buffer_views.len(), VIEW, &|| {
                    format!("accessor {a}{what}")
                })?;
            }
        }
    }
    for (v, view) in root.buffer_views.iter().enumerate() {
        check(view.buffer.value(), root.buffers.len(), BUFFER, &|| {
            format!("buffer view {v}")
        })?;
    }
    Ok(())
}

/// Every buffer's bytes, at least `byteLength` of them.
fn read_buffers(
    document: &gltf::Document,
    mut blob: Option<Vec<u8>>,
    path: &Path,
    folder: Option<&Path>,
) -> Result<Vec<Vec<u8>>, Error> {
    let mut out = Vec::new();
    for buffer in document.buffers() {
        let at = match buffer.name() {
            Some(name) => format!("buffer {} '{name}'", buffer.index()),
            None => format!("buffer {}", buffer.index()),
        };
        let err = |msg: String| Error::at(path, at.clone(), msg);
        let data = match buffer.source() {
            gltf::buffer::Source::Bin => blob
                .take()
                .ok_or_else(|| err("refers to the GLB binary chunk, which is missing".into()))?,
            gltf::buffer::Source::Uri(uri) if uri.starts_with("data:") => {
                gltf::buffer::Data::from_source(buffer.source(), None)
                    .map_err(|e| err(format!("bad data URI: {e}")))?
                    .0
            }
            gltf::buffer::Source::Uri(uri) => {
                let Some(folder) = folder else {
                    return Err(err(format!(
                        "external buffer '{uri}' cannot be read when parsing from memory"
                    )));
                };
                let file = relative_file(folder, uri)
                    .ok_or_else(|| err(format!("unsupported buffer URI '{uri}'")))?;
                let io_err = |e: std::io::Error| {
                    err(format!("cannot read buffer file {}: {e}", file.display()))
                };
                let mut data = Vec::new();
                std::fs::File::open(&file)
                    .map_err(io_err)?
                    .take(buffer.length() as u64)
                    .read_to_end(&mut data)
                    .map_err(io_err)?;
                data
            }
        };
        if data.len() < buffer.length() {
            return Err(err(format!(
                "has {} bytes, its byteLength says {}",
                data.len(),
                buffer.length()
            )));
        }
        out.push(data);
    }
    Ok(out)
}

/// The file a relative URI names (percent-decoded); `None` for another scheme or bad UTF-8.
fn relative_file(folder: &Path, uri: &str) -> Option<PathBuf> {
    if uri.contains(':') {
        return None;
    }
    let bytes = uri.as_bytes();
    let mut decoded = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        let hex = || std::str::from_utf8(bytes.get(i + 1..i + 3)?).ok();
        match (bytes[i], hex().and_then(|h| u8::from_str_radix(h, 16).ok())) {
            (b'%', Some(b)) => {
                decoded.push(b);
                i += 3;
            }
            (b, _) => {
                decoded.push(b);
                i += 1;
            }
        }
    }
    Some(folder.join(String::from_utf8(decoded).ok()?))
}

struct Loader<'a> {
    path: &'a Path,
    document: &'a gltf::Document,
    limits: &'a LoadLimits,
    buffers: &'a [Vec<u8>],
    out: SceneDescription,
    /// Point ranges of strands without `_WIDTH`.
    unwidthed: Vec<Range<usize>>,
    /// Totals counted against the limits.
    strand_points: usize,
    triangles: usize,
    mesh_vertices: usize,
}

impl<'a> Loader<'a> {
    fn warn(&mut self, msg: String) {
        self.out
            .warnings
            .push(format!("{}: {msg}", self.path.display()));
    }

    fn error(&self, at: &str, msg: impl Into<String>) -> Error {
        Error::at(self.path, at, msg)
    }

    fn get_buffer(&self) -> impl Clone + Fn(gltf::Buffer<'_>) -> Option<&'a [u8]> {
        let buffers = self.buffers;
        move |b| buffers.get(b.index()).map(Vec::as_slice)
    }

    /// Check that an accessor has one of the `kinds` and lies within its buffer view and
    /// buffer, so that the `gltf` crate's readers cannot fail on it; its element count.
    fn check(
        &self,
        acc: &Accessor,
        kinds: &[(DataType, Dimensions)],
        what: &str,
        at: &str,
    ) -> Result<usize, Error> {
        let err =
            |msg: String| self.error(&format!("{at}: {what} (accessor {})", acc.index()), msg);
        let kind = (acc.data_type(), acc.dimensions());
        if !kinds.contains(&kind) {
            return Err(err(format!(
                "is {:?} {:?}, expected one of {kinds:?}",
                kind.0, kind.1
            )));
        }
        if acc.sparse().is_some() {
            return Err(err("is sparse, which is not supported".into()));
        }
        let view = acc.view().ok_or_else(|| err("has no buffer view".into()))?;
        let count = acc.count();
        if count == 0 {
            return Err(err("has count 0".into()));
        }
        let size = acc.size();
        let stride = view.stride().unwrap_or(size);
        if stride < size {
            return Err(err(format!(
                "byteStride {stride} is less than its element size {size}"
            )));
        }
        let end = (count - 1)
            .checked_mul(stride)
            .and_then(|n| n.checked_add(size))
            .and_then(|n| n.checked_add(acc.offset()));
        if !matches!(end, Some(end) if end <= view.length()) {
            return Err(err(format!(
                "runs past the end of buffer view {}",
                view.index()
            )));
        }
        let buffer_len = self.buffers.get(view.buffer().index()).map_or(0, Vec::len);
        let view_end = view.offset().checked_add(view.length());
        if !matches!(view_end, Some(end) if end <= buffer_len) {
            return Err(err(format!(
                "buffer view {} runs past the end of its buffer",
                view.index()
            )));
        }
        Ok(count)
    }

    /// A checked scalar float attribute (`_WIDTH`, `_OPACITY`), `count` values.
    fn scalars(
        &self,
        prim: &gltf::Primitive,
        name: &str,
        count: usize,
        at: &str,
    ) -> Result<Option<Vec<f32>>, Error> {
        let Some(acc) = prim.get(&Semantic::Extras(name.into())) else {
            return Ok(None);
        };
        let what = format!("_{name}");
        self.same_count(
            self.check(&acc, &[(DataType::F32, Dimensions::Scalar)], &what, at)?,
            count,
            &what,
            at,
        )?;
        let values: Vec<f32> = gltf::accessor::Iter::<f32>::new(acc, self.get_buffer())
            .ok_or_else(|| self.error(at, format!("{what} cannot be read")))?
            .collect();
        self.same_count(values.len(), count, &what, at)?;
        Ok(Some(values))
    }

    fn same_count(&self, n: usize, count: usize, what: &str, at: &str) -> Result<(), Error> {
        if n == count {
            Ok(())
        } else {
            Err(self.error(at, format!("{what} has {n} values for {count} vertices")))
        }
    }

    /// Positions (finite, in world space) and the vertex sequence (indices, checked, or
    /// `0..n`). The counts are checked against the limits before anything is read.
    fn geometry(
        &mut self,
        prim: &gltf::Primitive,
        world: Mat4,
        at: &str,
    ) -> Result<(Vec<Vec3>, Vec<u32>), Error> {
        let acc = prim
            .get(&Semantic::Positions)
            .ok_or_else(|| self.error(at, "has no POSITION"))?;
        let count = self.check(&acc, &[(DataType::F32, Dimensions::Vec3)], "POSITION", at)?;
        let index_count = match prim.indices() {
            Some(acc) => {
                let kinds =
                    [DataType::U8, DataType::U16, DataType::U32].map(|t| (t, Dimensions::Scalar));
                self.check(&acc, &kinds, "indices", at)?
            }
            None => count,
        };
        self.reserve(prim.mode(), count, index_count, at)?;

        let reader = prim.reader(self.get_buffer());
        let positions: Vec<Vec3> = reader
            .read_positions()
            .ok_or_else(|| self.error(at, "POSITION cannot be read"))?
            .map(|p| world.transform_point3(Vec3::from(p)))
            .collect();
        if positions.len() != count {
            return Err(self.error(at, "POSITION cannot be read"));
        }
        if let Some(i) = positions.iter().position(|p| !p.is_finite()) {
            return Err(self.error(at, format!("position {i} is not finite")));
        }
        let indices: Vec<u32> = match reader.read_indices() {
            Some(indices) => indices.into_u32().collect(),
            None if prim.indices().is_some() => {
                return Err(self.error(at, "indices cannot be read"))
            }
            None => (0..count as u32).collect(),
        };
        if indices.len() != index_count {
            return Err(self.error(at, "indices cannot be read"));
        }
        if let Some(&i) = indices.iter().find(|&&i| i as usize >= count) {
            return Err(self.error(at, format!("index {i} names no vertex (there are {count})")));
        }
        Ok((positions, indices))
    }

    /// Count a primitive against the limits, summed over the file: strand points (at most one
    /// per index, plus the closing one of a loop), or triangles and mesh vertices (at most 3
    /// per triangle of the limit).
    fn reserve(
        &mut self,
        mode: Mode,
        vertices: usize,
        indices: usize,
        at: &str,
    ) -> Result<(), Error> {
        let limits = self.limits;
        let within = match mode {
            Mode::Lines | Mode::LineStrip | Mode::LineLoop => {
                self.strand_points = self.strand_points.saturating_add(indices.saturating_add(1));
                self.strand_points <= limits.max_points
            }
            _ => {
                let triangles = match mode {
                    Mode::Triangles => indices / 3,
                    _ => indices.saturating_sub(2),
                };
                self.triangles = self.triangles.saturating_add(triangles);
                self.mesh_vertices = self.mesh_vertices.saturating_add(vertices);
                self.triangles <= limits.max_triangles
                    && self.mesh_vertices <= limits.max_triangles.saturating_mul(3)
            }
        };
        if within {
            Ok(())
        } else {
            Err(self.error(
                at,
                format!(
                    "the file needs more than the limits allow ({} strand points, {} triangles, 3 mesh vertices per triangle)",
                    limits.max_points, limits.max_triangles
                ),
            ))
        }
    }

    fn mesh(&mut self, mesh: &gltf::Mesh, node: &gltf::Node, world: Mat4) -> Result<(), Error> {
        let name = node
            .name()
            .or(mesh.name())
            .map_or_else(|| format!("node {}", node.index()), str::to_string);
        for prim in mesh.primitives() {
            let at = format!(
                "{}: mesh {} primitive {}",
                node_label(node),
                mesh.index(),
                prim.index()
            );
            match prim.mode() {
                Mode::Lines | Mode::LineStrip | Mode::LineLoop => {
                    self.strands(&prim, world, &at)?
                }
                Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan => {
                    self.triangles(&prim, &name, world, &at)?
                }
                Mode::Points => self.warn(format!("{at}: POINTS primitive ignored")),
            }
        }
        Ok(())
    }

    fn strands(&mut self, prim: &gltf::Primitive, world: Mat4, at: &str) -> Result<(), Error> {
        let (positions, indices) = self.geometry(prim, world, at)?;
        let count = positions.len();
        let widths = self.scalars(prim, "WIDTH", count, at)?;
        let opacities = self.scalars(prim, "OPACITY", count, at)?;
        let reader = prim.reader(self.get_buffer());
        let colors: Option<Vec<Vec3>> = match prim.get(&Semantic::Colors(0)) {
            Some(acc) => {
                let kinds = [DataType::F32, DataType::U8, DataType::U16]
                    .into_iter()
                    .flat_map(|t| [(t, Dimensions::Vec3), (t, Dimensions::Vec4)])
                    .collect::<Vec<_>>();
                self.same_count(
                    self.check(&acc, &kinds, "COLOR_0", at)?,
                    count,
                    "COLOR_0",
                    at,
                )?;
                let colors = reader
                    .read_colors(0)
                    .ok_or_else(|| self.error(at, "COLOR_0 cannot be read"))?;
                let colors: Vec<Vec3> = colors.into_rgb_f32().map(Vec3::from).collect();
                self.same_count(colors.len(), count, "COLOR_0", at)?;
                Some(colors)
            }
            None => None,
        };
        if let Some(w) = &widths {
            if let Some(i) = w.iter().position(|w| !(*w > 0.0 && w.is_finite())) {
                return Err(self.error(
                    at,
                    format!("_WIDTH {i} must be finite and > 0, got {}", w[i]),
                ));
            }
        }
        if let Some(o) = &opacities {
            if let Some(i) = o.iter().position(|o| !(0.0..=1.0).contains(o)) {
                return Err(self.error(at, format!("_OPACITY {i} must be in [0, 1], got {}", o[i])));
            }
        }
        if let Some(c) = &colors {
            if let Some(i) = c.iter().position(|c| !c.is_finite()) {
                return Err(self.error(at, format!("COLOR_0 {i} is not finite")));
            }
        }

        // Vertex sequences, one per strand.
        let mut runs: Vec<Vec<u32>> = Vec::new();
        match prim.mode() {
            Mode::Lines => {
                if indices.len() % 2 != 0 {
                    self.warn(format!(
                        "{at}: an odd number of LINES vertices; the last ignored"
                    ));
                }
                for pair in indices.chunks_exact(2) {
                    match runs.last_mut() {
                        Some(run) if run.last() == Some(&pair[0]) => run.push(pair[1]),
                        _ => runs.push(pair.to_vec()),
                    }
                }
            }
            Mode::LineLoop => runs.push(indices.iter().chain(indices.first()).copied().collect()),
            _ => runs.push(indices),
        }
        runs.retain(|r| r.len() >= 2);
        if self.out.strands.len().saturating_add(runs.len()) > self.limits.max_strands {
            return Err(self.error(
                at,
                format!("more than the limit of {} strands", self.limits.max_strands),
            ));
        }

        let scale = Mat3::from_mat4(world).determinant().abs().cbrt();
        let s = &mut self.out.strands;
        if colors.is_some() && self.out.strand_colors.len() < s.points.len() {
            self.out.strand_colors.resize(s.points.len(), Vec3::ONE);
        }
        self.out.strand_opacity_authored |= opacities.is_some();
        for run in runs {
            let start = s.points.len();
            for &v in &run {
                let v = v as usize;
                s.points.push(positions[v]);
                s.widths.push(widths.as_ref().map_or(0.0, |w| w[v] * scale));
                if let Some(c) = &colors {
                    self.out.strand_colors.push(c[v]);
                }
            }
            if widths.is_none() {
                self.unwidthed.push(start..s.points.len());
            }
            let opacity = opacities.as_ref().map_or(1.0, |o| {
                run.iter().map(|&v| f64::from(o[v as usize])).sum::<f64>() / run.len() as f64
            });
            s.counts.push(run.len() as u32);
            s.opacities.push(opacity as f32);
        }
        if !self.out.strand_colors.is_empty() && self.out.strand_colors.len() < s.points.len() {
            self.out.strand_colors.resize(s.points.len(), Vec3::ONE);
        }
        Ok(())
    }

    fn triangles(
        &mut self,
        prim: &gltf::Primitive,
        name: &str,
        world: Mat4,
        at: &str,
    ) -> Result<(), Error> {
        let (positions, indices) = self.geometry(prim, world, at)?;
        let n = indices.len();
        let triangle_count = match prim.mode() {
            Mode::Triangles => n / 3,
            _ => n.saturating_sub(2),
        };
        let corner = |i: usize| indices[i];
        let mut triangles: Vec<[u32; 3]> = (0..triangle_count)
            .map(|t| match prim.mode() {
                Mode::Triangles => [corner(3 * t), corner(3 * t + 1), corner(3 * t + 2)],
                Mode::TriangleStrip if t % 2 == 0 => [corner(t), corner(t + 1), corner(t + 2)],
                Mode::TriangleStrip => [corner(t), corner(t + 2), corner(t + 1)],
                _ => [corner(t + 1), corner(t + 2), corner(0)],
            })
            .collect();
        let linear = Mat3::from_mat4(world);
        if linear.determinant() < 0.0 {
            triangles.iter_mut().for_each(|t| t.swap(1, 2));
        }

        let smooth = Mesh::smooth_normals(&positions, &triangles);
        let (normals, authored) = match prim.get(&Semantic::Normals) {
            Some(acc) => {
                let count = positions.len();
                let n = self.check(&acc, &[(DataType::F32, Dimensions::Vec3)], "NORMAL", at)?;
                self.same_count(n, count, "NORMAL", at)?;
                let normal_matrix = linear.inverse().transpose();
                let vertex_normals: Vec<Vec3> = prim
                    .reader(self.get_buffer())
                    .read_normals()
                    .ok_or_else(|| self.error(at, "NORMAL cannot be read"))?
                    .map(|n| normal_matrix * Vec3::from(n))
                    .collect();
                let corners = triangles
                    .iter()
                    .flatten()
                    .zip(&smooth)
                    .map(|(&v, &fallback)| {
                        vertex_normals
                            .get(v as usize)
                            .and_then(|n| n.try_normalize())
                            .unwrap_or(fallback)
                    })
                    .collect();
                (corners, true)
            }
            None => (smooth, false),
        };

        let material = prim.material();
        let [r, g, b, _] = material.pbr_metallic_roughness().base_color_factor();
        self.out.meshes.push(Mesh {
            name: name.to_string(),
            positions,
            triangles,
            normals,
            normals_authored: authored,
            color: Vec3::new(r, g, b),
            double_sided: material.double_sided(),
        });
        Ok(())
    }

    fn camera(&mut self, camera: &gltf::Camera, node: &gltf::Node, world: Mat4) {
        let name = node
            .name()
            .or(camera.name())
            .map_or_else(|| format!("camera {}", camera.index()), str::to_string);
        // The JSON, not `Camera::projection`, which panics on a perspective camera without
        // perspective properties (glTF's validation lets that through).
        let json = self.document.as_json().cameras.get(camera.index());
        let perspective = match json.map(|c| (&c.type_, &c.perspective)) {
            Some((Checked::Valid(CameraType::Perspective), Some(p))) => p,
            Some((Checked::Valid(CameraType::Perspective), None)) => {
                self.warn(format!(
                    "{}: camera {}: a perspective camera without perspective properties; skipped",
                    node_label(node),
                    camera.index()
                ));
                return;
            }
            _ => {
                self.warn(format!(
                    "{}: camera {}: orthographic cameras are not supported; skipped",
                    node_label(node),
                    camera.index()
                ));
                return;
            }
        };
        let yfov = perspective.yfov;
        if !(yfov > 0.0 && yfov < std::f32::consts::PI) {
            self.warn(format!(
                "{}: camera {}: yfov {yfov} is not in (0, π); camera skipped",
                node_label(node),
                camera.index()
            ));
            return;
        }
        let horizontal = perspective
            .aspect_ratio
            .filter(|a| *a > 0.0 && a.is_finite())
            .map(|a| 2.0 * ((0.5 * yfov).tan() * a).atan());
        self.out.cameras.push(Camera {
            name,
            to_world: world,
            horizontal_fov: horizontal,
            vertical_fov: Some(yfov),
        });
    }

    fn light(&mut self, light: &gltf::khr_lights_punctual::Light, node: &gltf::Node, world: Mat4) {
        use gltf::khr_lights_punctual::Kind;
        let name = node
            .name()
            .or(light.name())
            .map_or_else(|| format!("light {}", light.index()), str::to_string);
        let shape = match light.kind() {
            Kind::Directional => LightShape::Distant { angle: 0.0 },
            Kind::Point => LightShape::Sphere { radius: 0.0 },
            Kind::Spot { .. } => {
                self.warn(format!(
                    "{}: spot light {}: its cone is not supported; loaded as a point light",
                    node_label(node),
                    light.index()
                ));
                LightShape::Sphere { radius: 0.0 }
            }
        };
        let radiance = Vec3::from(light.color()) * light.intensity();
        if !radiance.is_finite() {
            self.warn(format!(
                "{}: light {}: colour × intensity is not finite; light skipped",
                node_label(node),
                light.index()
            ));
            return;
        }
        self.out.lights.push(Light {
            name,
            to_world: world,
            shape,
            radiance,
        });
    }

    /// Default widths, then the strands' own check.
    fn finish(mut self) -> Result<SceneDescription, Error> {
        if !self.unwidthed.is_empty() {
            let points = &self.out.strands.points;
            let bounds = points.iter().fold(None, |acc: Option<(Vec3, Vec3)>, &p| {
                Some(acc.map_or((p, p), |(lo, hi)| (lo.min(p), hi.max(p))))
            });
            let diagonal = bounds.map_or(0.0, |(lo, hi)| (hi - lo).length());
            let width = if diagonal > 0.0 && diagonal.is_finite() {
                DEFAULT_WIDTH_FRACTION * diagonal
            } else {
                DEFAULT_WIDTH_FRACTION
            };
            let strands = self.unwidthed.len();
            for range in std::mem::take(&mut self.unwidthed) {
                if let Some(w) = self.out.strands.widths.get_mut(range) {
                    w.fill(width);
                }
            }
            self.warn(format!(
                "{strands} strand(s) have no _WIDTH; given width {width} ({DEFAULT_WIDTH_FRACTION} × the strands' bounding-box diagonal)"
            ));
        }
        self.out
            .strands
            .validate()
            .map_err(|e| Error::new(self.path, e.to_string()))?;
        Ok(self.out)
    }
}
