//! `igloo::io::gltf::parse` on arbitrary bytes: an `Ok` or an `Err`, never a panic, a hang or a large
//! allocation; on `Ok`, a description whose strands validate and whose numbers are finite.
#![no_main]

use igloo_fuzz::{check_scene, load_limits, strict, verbose};
use libfuzzer_sys::fuzz_target;
use std::path::Path;

/// Whether a primitive's POSITION names no accessor: gltf-json 1.4.1's validation indexes the
/// accessors with it unchecked and panics (fuzz/open/gltf/). Skipped unless `strict()`.
fn known_open_position_index(data: &[u8]) -> bool {
    // gltf 1.4's GLB reader subtracts 12 from the header's length unchecked; igloo checks that
    // first (src/io/gltf.rs), so must this.
    if let Some(&[b'g', b'l', b'T', b'F', _, _, _, _, a, b, c, d]) = data.get(..12) {
        if u32::from_le_bytes([a, b, c, d]) < 12 {
            return false;
        }
    }
    let Ok(g) = gltf::Gltf::from_slice_without_validation(data) else {
        return false;
    };
    let root = g.document.as_json();
    let position = gltf::json::validation::Checked::Valid(gltf::Semantic::Positions);
    root.meshes
        .iter()
        .flat_map(|m| &m.primitives)
        .filter_map(|p| p.attributes.get(&position))
        .any(|index| index.value() >= root.accessors.len())
}

fuzz_target!(|data: &[u8]| {
    if !strict() && known_open_position_index(data) {
        return;
    }
    let limits = load_limits();
    let path = Path::new("fuzz.glb");
    match igloo::io::gltf::parse(data, path, &limits) {
        Ok(description) => {
            if verbose() {
                eprintln!(
                    "ok: {} strands, {} points, {} meshes, {} cameras, {} lights, {} warnings",
                    description.strands.counts.len(),
                    description.strands.points.len(),
                    description.meshes.len(),
                    description.cameras.len(),
                    description.lights.len(),
                    description.warnings.len()
                );
            }
            check_scene(&description, &limits, "gltf")
        }
        Err(e) => {
            if verbose() {
                eprintln!("error: {e}");
            }
            assert!(!e.message.is_empty(), "an error without a message");
            assert_eq!(e.path, path, "the error names another file");
        }
    }
});
