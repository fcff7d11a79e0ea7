//! The C side of the ABI, built and run from `cargo test`: the header compiles alone as C99
//! and C++11 and survives double inclusion; `tests/c/harness.c` passes, plainly and under
//! AddressSanitizer + UndefinedBehaviorSanitizer (LeakSanitizer included); the README's quick
//! start, the AO host and the shading host in `examples/c_host/` build and run.
//!
//! The library is built by a nested `cargo build --release -p igloo-ffi` into its own target
//! directory, `target/c-harness` (the outer `cargo test` holds the lock on `target/release`),
//! and the C programs link its `libigloo.a` with `-lpthread -lm -ldl`. Needs `gcc`, `g++` and
//! `nm` (binutils); `.ci/run` installs them.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

const C_FLAGS: &[&str] = &["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"];
const LINK_FLAGS: &[&str] = &["-lpthread", "-lm", "-ldl"];

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("ffi/ lies inside the workspace")
        .to_path_buf()
}

fn target_dir() -> PathBuf {
    workspace().join("target").join("c-harness")
}

/// Where the C programs and their outputs go.
fn out_dir() -> PathBuf {
    let d = target_dir().join("out");
    std::fs::create_dir_all(&d).expect("create target/c-harness/out");
    d
}

fn include_dir() -> PathBuf {
    workspace().join("include")
}

fn describe(cmd: &Command) -> String {
    let mut s = cmd.get_program().to_string_lossy().into_owned();
    for a in cmd.get_args() {
        s.push(' ');
        s.push_str(&a.to_string_lossy());
    }
    s
}

/// Runs `cmd`, panicking with its output unless it exits 0.
fn run(cmd: &mut Command) -> Output {
    let what = describe(cmd);
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("could not start `{what}`: {e} (is it installed?)"));
    if !out.status.success() {
        panic!(
            "`{what}` failed ({})\n--- stdout\n{}\n--- stderr\n{}",
            out.status,
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    out
}

/// `libigloo.a`, built once per test run by a nested cargo.
fn static_lib() -> &'static Path {
    static LIB: OnceLock<PathBuf> = OnceLock::new();
    LIB.get_or_init(|| {
        let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
        run(Command::new(cargo)
            .args(["build", "--release", "-p", "igloo-ffi"])
            .current_dir(workspace())
            .env("CARGO_TARGET_DIR", target_dir()));
        let lib = target_dir().join("release").join("libigloo.a");
        assert!(lib.is_file(), "{} was not built", lib.display());
        lib
    })
}

/// Compiles C `sources` with the strict flags plus `extra`, linked against `libigloo.a`.
fn build_c(sources: &[PathBuf], exe: &str, extra: &[&str]) -> PathBuf {
    let exe = out_dir().join(exe);
    run(Command::new("gcc")
        .args(C_FLAGS)
        .args(extra)
        .arg("-I")
        .arg(include_dir())
        .args(sources)
        .arg(static_lib())
        .arg("-pthread")
        .args(LINK_FLAGS)
        .arg("-o")
        .arg(&exe));
    exe
}

/// The closing line `N passed, M failed` of a harness run, as (N, M).
fn counts(stdout: &str) -> (u32, u32) {
    let line = stdout
        .lines()
        .rev()
        .find(|l| l.ends_with(" failed") && l.contains(" passed, "))
        .unwrap_or_else(|| panic!("no `N passed, M failed` line in\n{stdout}"));
    let nums: Vec<u32> = line
        .split(|c: char| !c.is_ascii_digit())
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().unwrap())
        .collect();
    (nums[0], nums[1])
}

#[test]
fn header_compiles_alone_as_c99_and_cxx11_twice_included() {
    let src = workspace().join("tests/c/header_check.c");
    run(Command::new("gcc")
        .args(C_FLAGS)
        .arg("-fsyntax-only")
        .arg("-I")
        .arg(include_dir())
        .arg(&src));
    run(Command::new("g++")
        .args([
            "-x",
            "c++",
            "-std=c++11",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-pedantic",
        ])
        .arg("-fsyntax-only")
        .arg("-I")
        .arg(include_dir())
        .arg(&src));
}

#[test]
fn c_harness_passes() {
    let exe = build_c(
        &[workspace().join("tests/c/harness.c")],
        "harness",
        &["-O1"],
    );
    let out = run(&mut Command::new(&exe));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let (passed, failed) = counts(&stdout);
    eprintln!("C harness: {passed} passed, {failed} failed");
    assert_eq!(failed, 0);
    assert!(passed > 1000, "the harness ran only {passed} checks");
}

#[test]
fn c_harness_is_clean_under_address_and_undefined_behaviour_sanitizers() {
    let exe = build_c(
        &[workspace().join("tests/c/harness.c")],
        "harness-asan",
        &[
            "-O1",
            "-g",
            "-fsanitize=address,undefined",
            "-fno-sanitize-recover=all",
            "-fno-omit-frame-pointer",
        ],
    );
    let nm = run(Command::new("nm").arg(&exe));
    assert!(
        String::from_utf8_lossy(&nm.stdout).contains("__asan_init"),
        "the sanitized harness has no __asan_init: it was not built with ASan"
    );
    let sanitized = |leaks: bool| {
        Command::new(&exe)
            .env(
                "ASAN_OPTIONS",
                format!("detect_leaks={}:abort_on_error=0", u8::from(leaks)),
            )
            .env("UBSAN_OPTIONS", "print_stacktrace=1:halt_on_error=1")
            .output()
            .expect("run the sanitized harness")
    };
    let mut out = sanitized(true);
    let mut stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    // LeakSanitizer stops the world with ptrace, which some sandboxes forbid; then it reports
    // a fatal error of its own. Run again without leak checking rather than fail on that.
    if stderr.contains("LeakSanitizer has encountered a fatal error") {
        eprintln!("note: LeakSanitizer cannot run here (ptrace); rerunning with detect_leaks=0");
        out = sanitized(false);
        stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    }
    let stdout = String::from_utf8_lossy(&out.stdout);
    for bad in [
        "ERROR: AddressSanitizer",
        "ERROR: LeakSanitizer",
        "runtime error:",
    ] {
        assert!(!stderr.contains(bad), "sanitizer report ({bad}):\n{stderr}");
    }
    assert!(
        out.status.success(),
        "sanitized harness failed ({})\n{stdout}\n{stderr}",
        out.status
    );
    let (passed, failed) = counts(&stdout);
    eprintln!("C harness under ASan+UBSan: {passed} passed, {failed} failed");
    assert_eq!(failed, 0);
}

/// The quick start in README.md is `examples/c_host/quickstart.c` (after its opening comment),
/// word for word, and it builds and runs.
#[test]
fn readme_quick_start_builds_runs_and_matches_the_readme() {
    let path = workspace().join("examples/c_host/quickstart.c");
    let source = std::fs::read_to_string(&path).expect("read quickstart.c");
    let body = &source[source
        .find("#include")
        .expect("quickstart.c includes igloo.h")..];
    let readme = std::fs::read_to_string(workspace().join("README.md")).expect("read README.md");
    assert!(
        readme.contains(&format!("```c\n{body}```")),
        "README.md's C quick start differs from examples/c_host/quickstart.c; copy the file's \
         code (from its first #include) into the README's ```c block"
    );
    let exe = build_c(&[path], "quickstart", &["-O1"]);
    let out = run(&mut Command::new(&exe));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("ambient occlusion"), "{stdout}");
    let ao: f32 = stdout
        .trim()
        .rsplit(' ')
        .next()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no AO value in {stdout}"));
    assert!(
        ao > 0.9 && ao < 1.0,
        "one thin hair leaves AO a little below 1, got {ao}"
    );
}

#[test]
fn c_host_renders_an_ao_image() {
    let exe = build_c(&[workspace().join("examples/c_host/ao.c")], "ao", &["-O2"]);
    let ppm = out_dir().join("ao.ppm");
    let _ = std::fs::remove_file(&ppm);
    let (w, h) = (40usize, 30usize);
    run(Command::new(&exe)
        .args([&w.to_string(), &h.to_string()])
        .arg(&ppm));
    let bytes = std::fs::read(&ppm).expect("ao wrote no PPM");
    let header = format!("P6\n{w} {h}\n255\n");
    assert!(bytes.starts_with(header.as_bytes()), "bad PPM header");
    let pixels = &bytes[header.len()..];
    assert_eq!(pixels.len(), w * h * 3, "PPM size");
    // Not blank: sky, lit ground, and occluded pixels all appear.
    let grey: Vec<u32> = pixels
        .chunks(3)
        .map(|p| p.iter().map(|&c| c as u32).sum())
        .collect();
    let (lo, hi) = (grey.iter().min().unwrap(), grey.iter().max().unwrap());
    assert!(hi - lo > 150, "the image has no contrast ({lo}..{hi})");
}

/// `examples/c_host/shade.c`: the same hair ball lit by a sky and a rectangular softbox through
/// `igloo_scene_visibility` + `igloo_shade`, with the fiber and with Kajiya-Kay hair.
#[test]
fn c_host_renders_a_shaded_image() {
    let exe = build_c(
        &[workspace().join("examples/c_host/shade.c")],
        "shade",
        &["-O2"],
    );
    let (w, h) = (40usize, 30usize);
    for hair in ["fiber", "kajiya-kay"] {
        let ppm = out_dir().join(format!("shade-{hair}.ppm"));
        let _ = std::fs::remove_file(&ppm);
        let out = run(Command::new(&exe)
            .args([&w.to_string(), &h.to_string()])
            .arg(&ppm)
            .arg(hair));
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(stdout.contains("igloo_shade calls"), "{stdout}");
        let bytes = std::fs::read(&ppm).expect("shade wrote no PPM");
        let header = format!("P6\n{w} {h}\n255\n");
        assert!(bytes.starts_with(header.as_bytes()), "bad PPM header");
        let pixels = &bytes[header.len()..];
        assert_eq!(pixels.len(), w * h * 3, "PPM size");
        // Not one value, nor a few: backdrop, lit and shadowed ground, skin and hair.
        let grey: Vec<u32> = pixels
            .chunks(3)
            .map(|p| p.iter().map(|&c| c as u32).sum())
            .collect();
        let (lo, hi) = (grey.iter().min().unwrap(), grey.iter().max().unwrap());
        assert!(
            hi - lo > 150,
            "{hair}: the image has no contrast ({lo}..{hi})"
        );
        let mut distinct = grey.clone();
        distinct.sort_unstable();
        distinct.dedup();
        assert!(
            distinct.len() > 50,
            "{hair}: only {} grey levels",
            distinct.len()
        );
        // Colour comes through: the warm skin and hair are redder than they are blue somewhere.
        assert!(
            pixels.chunks(3).any(|p| p[0] as i32 > p[2] as i32 + 20),
            "{hair}: no warm pixel"
        );
    }
}
