//! Wavefront OBJ meshes, read with the `tobj` crate.
//!
//! # What the loader makes of a file
//! - Every object or group (and every change of material within one) becomes a [`Mesh`] named
//!   after it. Polygons are fan-triangulated (by `tobj`); point and line elements are skipped
//!   (`l` polylines with a warning).
//! - Normals: the file's `vn` where every face corner of the file names one, else
//!   [`Mesh::smooth_normals`]. A file that gives normals to some corners but not others gets
//!   smooth normals everywhere, with a warning; an authored normal of zero length is replaced by
//!   the smooth one at that corner.
//! - Colour: the material's diffuse `Kd` where a `.mtl` library resolves it, else 0.8 grey. A
//!   missing or unreadable `.mtl` is a warning, not an error.
//! - OBJ is Y-up by convention and has no unit; nothing is converted. OBJ says nothing about
//!   sidedness; meshes are one-sided ([`Mesh::double_sided`] false), right for the closed
//!   meshes OBJ files mostly hold.
//!
//! # Checks
//! Before `tobj` parses anything, one pass over the text checks it is UTF-8, that every vertex
//! position is three finite numbers, that every face index (1-based or negative relative)
//! names a `v`, `vt` or `vn` defined above it, and counts the triangles the faces will make
//! against [`LoadLimits::max_triangles`]. Those errors name the line; the few `tobj` can still
//! report (a malformed `vt` line, say) name only the file, as `tobj` gives no line.

use super::{Error, LoadLimits, Mesh, SceneDescription};
use glam::Vec3;
use std::borrow::Cow;
use std::cell::RefCell;
use std::io::Cursor;
use std::path::{Path, PathBuf};

/// The colour of a mesh without a material.
pub const DEFAULT_COLOR: Vec3 = Vec3::splat(0.8);

/// Load an `.obj` file and the `.mtl` libraries it names (resolved against its folder).
pub fn load(path: &Path, limits: &LoadLimits) -> Result<SceneDescription, Error> {
    let bytes =
        std::fs::read(path).map_err(|e| Error::new(path, format!("cannot read the file: {e}")))?;
    let folder = path.parent().unwrap_or(Path::new(""));
    parse_with(&bytes, path, limits, Some(folder))
}

/// Parse OBJ text held in memory; `path` names it in errors and warnings. Material libraries
/// are not read (each `mtllib` gives a warning) and meshes get [`DEFAULT_COLOR`].
pub fn parse(
    text_bytes: &[u8],
    path: &Path,
    limits: &LoadLimits,
) -> Result<SceneDescription, Error> {
    parse_with(text_bytes, path, limits, None)
}

fn parse_with(
    bytes: &[u8],
    path: &Path,
    limits: &LoadLimits,
    mtl_folder: Option<&Path>,
) -> Result<SceneDescription, Error> {
    let text = std::str::from_utf8(bytes).map_err(|e| {
        let line = 1 + bytes[..e.valid_up_to()]
            .iter()
            .filter(|&&b| b == b'\n')
            .count();
        Error::at(path, format!("line {line}"), "not UTF-8 text")
    })?;
    let scan = scan(text, path, limits)?;
    let mut out = SceneDescription::default();
    let warn = |out: &mut SceneDescription, msg: String| {
        out.warnings.push(format!("{}: {msg}", path.display()));
    };
    let text = if scan.polylines > 0 {
        warn(
            &mut out,
            format!("{} polyline (`l`) element(s) ignored", scan.polylines),
        );
        Cow::Owned(
            text.lines()
                .filter(|l| l.split_whitespace().next() != Some("l"))
                .collect::<Vec<_>>()
                .join("\n"),
        )
    } else {
        Cow::Borrowed(text)
    };
    if scan.mixed_normals {
        warn(
            &mut out,
            "some face corners have normals and some do not; all meshes get smooth normals"
                .to_string(),
        );
    }

    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ignore_points: true,
        ignore_lines: true,
    };
    let mtl_warnings = RefCell::new(Vec::new());
    let load_mtl = |name: &Path| load_mtl(name, mtl_folder, &mtl_warnings);
    let (models, materials) =
        tobj::load_obj_buf(&mut Cursor::new(text.as_bytes()), &options, load_mtl)
            .map_err(|e| Error::new(path, format!("cannot parse: {e}")))?;
    for w in mtl_warnings.into_inner() {
        warn(&mut out, w);
    }
    // tobj reports a library's failure here only when no library loaded; each was warned about.
    let materials = materials.unwrap_or_default();

    for model in models {
        if let Some(mesh) = convert(model, &materials, scan.mixed_normals, path, &mut out)? {
            out.meshes.push(mesh);
        }
    }
    Ok(out)
}

/// What the pre-pass found.
struct Scan {
    /// `l` elements (dropped before `tobj`, which would read a 3-point polyline as a face).
    polylines: usize,
    /// Whether some face corners name a normal and others do not.
    mixed_normals: bool,
}

/// The pre-pass: vertex positions finite, face indices in range, triangle count in limits.
fn scan(text: &str, path: &Path, limits: &LoadLimits) -> Result<Scan, Error> {
    let (mut v, mut vt, mut vn) = (0usize, 0usize, 0usize);
    let mut triangles = 0usize;
    let mut polylines = 0usize;
    let (mut with_normal, mut without_normal) = (false, false);
    for (i, line) in text.lines().enumerate() {
        let at = || format!("line {}", i + 1);
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => {
                let xyz: Vec<Option<f32>> = words.take(3).map(|w| w.parse().ok()).collect();
                if xyz.len() != 3 || !xyz.iter().all(|c| c.is_some_and(f32::is_finite)) {
                    return Err(Error::at(
                        path,
                        at(),
                        "a vertex position needs three finite numbers",
                    ));
                }
                v += 1;
            }
            Some("vt") => vt += 1,
            Some("vn") => vn += 1,
            Some("l") => polylines += 1,
            Some("f") => {
                let mut corners = 0usize;
                for corner in words {
                    corners += 1;
                    if corner.split('/').count() > 3 {
                        return Err(Error::at(
                            path,
                            at(),
                            format!("face corner '{corner}' has more than three indices"),
                        ));
                    }
                    let counts = [("vertex", v), ("texture coordinate", vt), ("normal", vn)];
                    for (k, (index, (what, count))) in corner.split('/').zip(counts).enumerate() {
                        // `v//vn` and `v/vt` leave out an index; the vertex one is required.
                        if k == 0 || !index.is_empty() {
                            check_index(index, count, what, path, &at)?;
                        }
                    }
                    let has_normal = corner.split('/').nth(2).is_some_and(|n| !n.is_empty());
                    with_normal |= has_normal;
                    without_normal |= !has_normal;
                }
                triangles += corners.saturating_sub(2);
                if triangles > limits.max_triangles {
                    return Err(Error::at(
                        path,
                        at(),
                        format!("more than the limit of {} triangles", limits.max_triangles),
                    ));
                }
            }
            _ => {}
        }
    }
    if u32::try_from(v).is_err() {
        return Err(Error::new(
            path,
            format!("{v} vertices: more than u32 indices can name"),
        ));
    }
    Ok(Scan {
        polylines,
        mixed_normals: with_normal && without_normal,
    })
}

/// A face index: 1-based, or negative counting back from the last of the `count` defined so far.
fn check_index(
    index: &str,
    count: usize,
    what: &str,
    path: &Path,
    at: &dyn Fn() -> String,
) -> Result<(), Error> {
    let ok = match index.parse::<i64>() {
        Ok(i) if i > 0 => i.unsigned_abs() <= count as u64,
        Ok(i) if i < 0 => i.unsigned_abs() <= count as u64,
        _ => false,
    };
    if ok {
        Ok(())
    } else {
        Err(Error::at(
            path,
            at(),
            format!("face index '{index}' names no {what} (there are {count} above this line)"),
        ))
    }
}

/// The material loader handed to `tobj`: reads the library next to the OBJ file, warning
/// (and giving `tobj` an error, so its meshes keep the default colour) where it cannot.
fn load_mtl(
    name: &Path,
    folder: Option<&Path>,
    warnings: &RefCell<Vec<String>>,
) -> tobj::MTLLoadResult {
    let warn = |msg: String| warnings.borrow_mut().push(msg);
    let Some(folder) = folder else {
        warn(format!(
            "material library {} not read (parsing from memory); meshes get the default colour",
            name.display()
        ));
        return Err(tobj::LoadError::OpenFileFailed);
    };
    let file: PathBuf = folder.join(name);
    let text = match std::fs::read_to_string(&file) {
        Ok(text) => text,
        Err(e) => {
            warn(format!(
                "material library {} not loaded ({e}); meshes get the default colour",
                file.display()
            ));
            return Err(tobj::LoadError::OpenFileFailed);
        }
    };
    // tobj 4 panics on a colour statement with fewer than three numbers; refuse those first.
    for (i, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        if matches!(words.next(), Some("Ka" | "Kd" | "Ks" | "Ke")) && words.count() < 3 {
            warn(format!(
                "material library {}: line {}: a colour needs three numbers; library ignored",
                file.display(),
                i + 1
            ));
            return Err(tobj::LoadError::MaterialParseError);
        }
    }
    tobj::load_mtl_buf(&mut Cursor::new(text.as_bytes())).inspect_err(|e| {
        warn(format!(
            "material library {} not loaded ({e}); meshes get the default colour",
            file.display()
        ))
    })
}

/// One `tobj` model as a [`Mesh`] (`None` when it has no triangles).
fn convert(
    model: tobj::Model,
    materials: &[tobj::Material],
    mixed_normals: bool,
    path: &Path,
    out: &mut SceneDescription,
) -> Result<Option<Mesh>, Error> {
    let m = model.mesh;
    if m.indices.is_empty() {
        return Ok(None);
    }
    let err = |msg: String| Error::at(path, format!("object '{}'", model.name), msg);
    let positions: Vec<Vec3> = m
        .positions
        .chunks_exact(3)
        .map(|c| Vec3::new(c[0], c[1], c[2]))
        .collect();
    if let Some(p) = positions.iter().find(|p| !p.is_finite()) {
        return Err(err(format!(
            "vertex position {p} is not finite (after its w)"
        )));
    }
    let triangles: Vec<[u32; 3]> = m
        .indices
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    if triangles
        .iter()
        .flatten()
        .any(|&i| i as usize >= positions.len())
    {
        return Err(err("face index out of range".to_string()));
    }

    let authored =
        !mixed_normals && !m.normals.is_empty() && m.normal_indices.len() == m.indices.len();
    let smooth = Mesh::smooth_normals(&positions, &triangles);
    let normals = if authored {
        let mut zero = 0usize;
        let normals = m
            .normal_indices
            .iter()
            .zip(&smooth)
            .map(|(&k, &fallback)| {
                let k = 3 * k as usize;
                let n = m.normals.get(k..k + 3).map(|n| Vec3::new(n[0], n[1], n[2]));
                n.and_then(Vec3::try_normalize).unwrap_or_else(|| {
                    zero += 1;
                    fallback
                })
            })
            .collect();
        if zero > 0 {
            out.warnings.push(format!(
                "{}: object '{}': {zero} zero-length or non-finite normal(s) replaced by smooth ones",
                path.display(),
                model.name
            ));
        }
        normals
    } else {
        smooth
    };

    let diffuse = m
        .material_id
        .and_then(|id| materials.get(id))
        .and_then(|mat| mat.diffuse)
        .map(Vec3::from);
    let color = match diffuse {
        Some(c) if c.is_finite() => c,
        Some(c) => {
            out.warnings.push(format!(
                "{}: object '{}': diffuse colour {c} is not finite; using the default",
                path.display(),
                model.name
            ));
            DEFAULT_COLOR
        }
        None => DEFAULT_COLOR,
    };
    Ok(Some(Mesh {
        name: model.name,
        positions,
        triangles,
        normals,
        normals_authored: authored,
        color,
        double_sided: false,
    }))
}
