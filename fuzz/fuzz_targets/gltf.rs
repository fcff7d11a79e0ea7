//! `igloo::io::gltf::parse` on arbitrary bytes: an `Ok` or an `Err`, never a panic, a hang or a large
//! allocation; on `Ok`, a description whose strands validate and whose numbers are finite.
#![no_main]

use igloo_fuzz::{check_scene, load_limits, verbose};
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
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
