//! What the C-side tests share (`c_harness.rs`, `sanitizers.rs`, `stress.rs`, `valgrind.rs`,
//! `packaging.rs`):
//! the nested build of `libigloo.a`, compiling C programs against it, running them.
//!
//! The library is built by a nested `cargo build --release -p igloo-ffi` into its own target
//! directory, `<target>/c-harness` next to the outer build's `<target>/release` (the outer
//! `cargo test` holds the lock on that), where `<target>` is the target directory this test
//! binary was built in (so `CARGO_TARGET_DIR` is honoured). The C programs link its
//! `libigloo.a` statically, with `-lpthread -lm -ldl`.
#![allow(dead_code)] // each test binary uses its own part

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

pub const C_FLAGS: &[&str] = &["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"];
pub const LINK_FLAGS: &[&str] = &["-lpthread", "-lm", "-ldl"];

/// AddressSanitizer (with LeakSanitizer) and UndefinedBehaviorSanitizer, every report fatal.
/// The runtimes are linked statically, so that the binary itself defines `__asan_init` (the
/// proof that it is instrumented) and no `LD_PRELOAD` is needed.
pub const ASAN_UBSAN: &[&str] = &[
    "-O1",
    "-g",
    "-fsanitize=address,undefined",
    "-fno-sanitize-recover=all",
    "-fno-omit-frame-pointer",
    "-static-libasan",
    "-static-libubsan",
];
/// `ASAN_OPTIONS` for the runs: leaks are errors, so is a use of a returned frame's stack.
pub const ASAN_OPTIONS: &str = "detect_leaks=1:abort_on_error=0:detect_stack_use_after_return=1";
pub const UBSAN_OPTIONS: &str = "print_stacktrace=1:halt_on_error=1";

/// ThreadSanitizer, runtime linked statically.
pub const TSAN: &[&str] = &["-O1", "-g", "-fsanitize=thread", "-static-libtsan"];
/// `TSAN_OPTIONS` for the runs, before `suppressions=` (`ffi/tests/tsan.supp`: the cache's
/// record store, whose copies are ordered by a lock TSan does not see).
pub const TSAN_OPTIONS: &str = "halt_on_error=1:second_deadlock_stack=1";

/// What a sanitizer's report begins with, and LeakSanitizer's own failure to run.
pub const REPORTS: &[&str] = &[
    "ERROR: AddressSanitizer",
    "ERROR: LeakSanitizer",
    "runtime error:",
    "WARNING: ThreadSanitizer",
    "ThreadSanitizer: reported",
];
/// A C program with a seeded data race (two threads incrementing one counter), which
/// ThreadSanitizer and DRD must both report.
pub const SEEDED_RACE_C: &str = "#include <pthread.h>\n#include <stdio.h>\n\
     static int counter;\n\
     static void *bump(void *arg) {\n    (void)arg;\n    counter++;\n    return NULL;\n}\n\
     int main(void) {\n    pthread_t a, b;\n\
         pthread_create(&a, NULL, bump, NULL);\n    pthread_create(&b, NULL, bump, NULL);\n\
         pthread_join(a, NULL);\n    pthread_join(b, NULL);\n\
         printf(\"%d\\n\", counter);\n    return 0;\n}\n";

pub const LSAN_CANNOT_RUN: &str = "LeakSanitizer has encountered a fatal error";

pub fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("ffi/ lies inside the workspace")
        .to_path_buf()
}

/// `<target>/c-harness`: `<target>` is where this test binary lies (`<target>/release/deps/`),
/// `target/` of the workspace when that cannot be told.
pub fn target_dir() -> PathBuf {
    let from_exe = std::env::current_exe().ok().and_then(|exe| {
        let deps = exe.parent()?;
        let profile = deps.parent()?;
        (deps.file_name()? == "deps").then(|| profile.parent().map(Path::to_path_buf))?
    });
    from_exe
        .unwrap_or_else(|| workspace().join("target"))
        .join("c-harness")
}

/// Where the C programs and their outputs go.
pub fn out_dir() -> PathBuf {
    let d = target_dir().join("out");
    std::fs::create_dir_all(&d).expect("create <target>/c-harness/out");
    d
}

pub fn include_dir() -> PathBuf {
    workspace().join("include")
}

pub fn describe(cmd: &Command) -> String {
    let mut s = String::new();
    for (k, v) in cmd.get_envs() {
        if let Some(v) = v {
            s.push_str(&format!("{}={} ", k.to_string_lossy(), v.to_string_lossy()));
        }
    }
    s.push_str(&cmd.get_program().to_string_lossy());
    for a in cmd.get_args() {
        s.push(' ');
        s.push_str(&a.to_string_lossy());
    }
    s
}

/// Runs `cmd` to the end, whatever its status.
pub fn output(cmd: &mut Command) -> Output {
    let what = describe(cmd);
    cmd.output()
        .unwrap_or_else(|e| panic!("could not start `{what}`: {e} (is it installed?)"))
}

/// Runs `cmd`, panicking with its output unless it exits 0.
pub fn run(cmd: &mut Command) -> Output {
    let what = describe(cmd);
    let out = output(cmd);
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

/// The cargo that runs these tests (`$CARGO`), else `cargo` on the PATH.
pub fn cargo() -> OsString {
    std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into())
}

/// `cmd` set up for a nested cargo build of the C library, run from the workspace: `CARGO` the
/// cargo that runs these tests and `CARGO_TARGET_DIR` [`target_dir`] (the outer `cargo test`
/// holds the lock on its own), so that every test binary that builds the library (this module's
/// [`static_lib`], `packaging.rs` through `ffi/install.sh`) shares one build.
pub fn nested_cargo(cmd: &mut Command) -> &mut Command {
    cmd.current_dir(workspace())
        .env("CARGO", cargo())
        .env("CARGO_TARGET_DIR", target_dir())
}

/// `libigloo.a`, built once per test binary by a nested cargo (a no-op once built).
pub fn static_lib() -> &'static Path {
    static LIB: OnceLock<PathBuf> = OnceLock::new();
    LIB.get_or_init(|| {
        run(nested_cargo(&mut Command::new(cargo())).args([
            "build",
            "--release",
            "-p",
            "igloo-ffi",
        ]));
        let lib = target_dir().join("release").join("libigloo.a");
        assert!(lib.is_file(), "{} was not built", lib.display());
        lib
    })
}

/// Compiles C `sources` with the strict flags plus `extra`, linked against `libigloo.a`.
pub fn build_c(sources: &[PathBuf], exe: &str, extra: &[&str]) -> PathBuf {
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

/// Writes `source` to `<out>/<name>.c` and builds it as [`build_c`] does.
pub fn build_c_source(name: &str, source: &str, extra: &[&str]) -> PathBuf {
    let path = out_dir().join(format!("{name}.c"));
    std::fs::write(&path, source).expect("write a C source");
    build_c(&[path], name, extra)
}

/// The symbols `exe` itself defines (`nm --defined-only`), one `ADDRESS TYPE NAME` a line.
pub fn defined_symbols(exe: &Path) -> String {
    String::from_utf8_lossy(&run(Command::new("nm").arg("--defined-only").arg(exe)).stdout)
        .into_owned()
}

/// The `nm` line defining `name` in `symbols` (text or data), if any.
pub fn symbol_line<'a>(symbols: &'a str, name: &str) -> Option<&'a str> {
    symbols
        .lines()
        .find(|l| l.split_whitespace().nth(2) == Some(name))
}

/// Panics unless `exe` defines `__asan_init` and UndefinedBehaviorSanitizer's handlers;
/// returns the proof lines (`nm` output) to print.
pub fn assert_asan_ubsan_linked(exe: &Path) -> Vec<String> {
    let syms = defined_symbols(exe);
    let asan = symbol_line(&syms, "__asan_init").unwrap_or_else(|| {
        panic!(
            "{} defines no __asan_init: it was not linked with AddressSanitizer",
            exe.display()
        )
    });
    let ubsan = syms
        .lines()
        .find(|l| {
            l.split_whitespace()
                .nth(2)
                .is_some_and(|n| n.starts_with("__ubsan_handle_") && n.ends_with("_abort"))
        })
        .unwrap_or_else(|| {
            panic!(
                "{} defines no __ubsan_handle_*_abort: it was not linked with \
                 UndefinedBehaviorSanitizer (with -fno-sanitize-recover)",
                exe.display()
            )
        });
    let lsan = symbol_line(&syms, "__lsan_do_leak_check").unwrap_or_else(|| {
        panic!(
            "{} defines no __lsan_do_leak_check: no LeakSanitizer",
            exe.display()
        )
    });
    vec![asan.to_string(), ubsan.to_string(), lsan.to_string()]
}

/// Panics unless `exe` defines `__tsan_init`; returns the proof line.
pub fn assert_tsan_linked(exe: &Path) -> String {
    let syms = defined_symbols(exe);
    symbol_line(&syms, "__tsan_init")
        .unwrap_or_else(|| {
            panic!(
                "{} defines no __tsan_init: it was not linked with ThreadSanitizer",
                exe.display()
            )
        })
        .to_string()
}

/// A sanitized run: its output, and whether leak checking was on.
pub struct Sanitized {
    pub out: Output,
    pub stdout: String,
    pub stderr: String,
    pub leaks_checked: bool,
}

/// Runs an ASan+UBSan binary with `args`, leak checking on. LeakSanitizer stops the world
/// with ptrace, which some sandboxes forbid (`/proc/sys/kernel/yama/ptrace_scope` 3, or a
/// seccomp profile without ptrace); it then reports a fatal error of its own rather than a
/// leak. Only then is the run repeated with `detect_leaks=0`, with a note saying why.
pub fn run_asan(exe: &Path, args: &[&str]) -> Sanitized {
    let go = |leaks: bool| {
        let opts = if leaks {
            ASAN_OPTIONS.to_string()
        } else {
            ASAN_OPTIONS.replace("detect_leaks=1", "detect_leaks=0")
        };
        output(
            Command::new(exe)
                .args(args)
                .env("ASAN_OPTIONS", opts)
                .env("UBSAN_OPTIONS", UBSAN_OPTIONS),
        )
    };
    let mut out = go(true);
    let mut leaks_checked = true;
    if String::from_utf8_lossy(&out.stderr).contains(LSAN_CANNOT_RUN) {
        let scope = std::fs::read_to_string("/proc/sys/kernel/yama/ptrace_scope")
            .map(|s| s.trim().to_string())
            .unwrap_or_else(|_| "?".into());
        eprintln!(
            "note: LeakSanitizer cannot run here (it needs ptrace; kernel.yama.ptrace_scope = \
             {scope}); rerunning {} with detect_leaks=0",
            exe.display()
        );
        out = go(false);
        leaks_checked = false;
    }
    Sanitized {
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        out,
        leaks_checked,
    }
}

/// [`TSAN_OPTIONS`] with the suppressions file.
pub fn tsan_options() -> String {
    let supp = workspace().join("ffi/tests/tsan.supp");
    format!("{TSAN_OPTIONS}:suppressions={}", supp.display())
}

/// Runs a TSan binary with `args`.
pub fn run_tsan(exe: &Path, args: &[&str]) -> Sanitized {
    let out = output(
        Command::new(exe)
            .args(args)
            .env("TSAN_OPTIONS", tsan_options()),
    );
    Sanitized {
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        out,
        leaks_checked: false,
    }
}

impl Sanitized {
    /// Panics on any sanitizer report or a non-zero exit.
    pub fn assert_clean(&self, what: &str) {
        for bad in REPORTS {
            assert!(
                !self.stderr.contains(bad),
                "{what}: sanitizer report ({bad}):\n{}",
                self.stderr
            );
        }
        assert!(
            self.out.status.success(),
            "{what} failed ({})\n--- stdout\n{}\n--- stderr\n{}",
            self.out.status,
            self.stdout,
            self.stderr
        );
    }
}

/// The closing line `N passed, M failed` of a harness run, as (N, M).
pub fn counts(stdout: &str) -> (u32, u32) {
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
