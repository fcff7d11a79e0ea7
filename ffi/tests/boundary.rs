//! Source-level guarantees of the boundary that no runtime test can see whole: every exported
//! function's body runs inside the one boundary helper, and nothing builds the library with
//! `panic = "abort"` (which would turn a caught panic into a killed host process). That the
//! helper itself catches panics is tested in `src/boundary.rs`.

use std::path::Path;

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()))
}

#[test]
fn every_exported_body_runs_inside_the_boundary_helper() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let header = read(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../include/igloo.h"));
    let mut exported = 0;
    for entry in std::fs::read_dir(&src).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "rs") {
            continue;
        }
        let text = read(&path);
        let mut rest = text.as_str();
        while let Some(at) = rest.find("extern \"C\" fn ") {
            let after = &rest[at..];
            let name: String = after["extern \"C\" fn ".len()..]
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            // Signatures hold no braces, so the body opens at the first `{`.
            let open = after.find('{').expect("a function body");
            let body = after[open + 1..].trim_start();
            assert!(
                body.starts_with("boundary(")
                    || body.starts_with("guard(")
                    || body.starts_with("boundary::guard("),
                "{}: `{name}` must run its whole body inside boundary(..) or guard(..)",
                path.display()
            );
            assert!(
                name.starts_with("igloo_"),
                "{}: exported `{name}` lacks the igloo_ prefix",
                path.display()
            );
            assert!(
                header.contains(&format!(" {name}(")) || header.contains(&format!("*{name}(")),
                "`{name}` is not declared in include/igloo.h"
            );
            exported += 1;
            rest = &after[open..];
        }
    }
    assert!(exported >= 12, "found only {exported} exported functions");
}

#[test]
fn no_profile_aborts_on_panic() {
    let ffi = Path::new(env!("CARGO_MANIFEST_DIR"));
    for manifest in [ffi.join("Cargo.toml"), ffi.join("../Cargo.toml")] {
        let text = read(&manifest);
        let squeezed: String = text.chars().filter(|c| !c.is_whitespace()).collect();
        assert!(
            !squeezed.contains("panic=\"abort\""),
            "{} sets panic = \"abort\": a panic must become IGLOO_ERROR_PANIC, not kill the host",
            manifest.display()
        );
    }
}
