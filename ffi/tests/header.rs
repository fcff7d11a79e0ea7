//! `include/igloo.h` is cbindgen's output for this crate, byte for byte. The test regenerates it
//! in memory with the pinned cbindgen and fails on any difference; after a deliberate change to
//! the C API, rewrite the committed header with
//!
//! ```sh
//! IGLOO_BLESS=1 cargo test --release -p igloo-ffi --test header
//! ```

use std::path::Path;

#[test]
fn committed_header_matches_cbindgen() {
    let crate_dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = cbindgen::Config::from_file(crate_dir.join("cbindgen.toml"))
        .expect("ffi/cbindgen.toml must parse");
    let bindings = cbindgen::Builder::new()
        .with_config(config)
        .with_src(crate_dir.join("src/lib.rs"))
        .generate()
        .expect("cbindgen failed on ffi/src");
    let mut fresh = Vec::new();
    bindings.write(&mut fresh);
    let fresh = String::from_utf8(fresh).expect("the header is UTF-8");

    let path = crate_dir.join("../include/igloo.h");
    if std::env::var_os("IGLOO_BLESS").is_some_and(|v| v == "1") {
        std::fs::write(&path, &fresh).expect("write include/igloo.h");
        eprintln!("wrote {}", path.display());
        return;
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    if committed != fresh {
        let line = committed
            .lines()
            .zip(fresh.lines())
            .position(|(a, b)| a != b)
            .map_or_else(
                || committed.lines().count().min(fresh.lines().count()) + 1,
                |i| i + 1,
            );
        panic!(
            "include/igloo.h differs from cbindgen's output for ffi/src (first difference at \
             line {line}). Never edit the header by hand; regenerate it with\n    \
             IGLOO_BLESS=1 cargo test --release -p igloo-ffi --test header"
        );
    }
}
