//! `tests/c/stress.c`: 16 threads query one shared scene, layout and lighting at once
//! (`igloo_scene_visibility` and `igloo_shade`, six option sets, surface and strand points,
//! three materials), and every result must equal the single-threaded one bit for bit. Run
//! plainly (optimised, more points and rounds), under AddressSanitizer +
//! UndefinedBehaviorSanitizer (LeakSanitizer included) and under ThreadSanitizer.
//!
//! ThreadSanitizer sees only the C side and the calls it intercepts (pthread, malloc/free,
//! memcpy): the Rust library is not instrumented, so a race inside it would go unseen here
//! (the bit-identical results are one check on that; valgrind's DRD, which does see the
//! library's accesses, runs the same program in `valgrind.rs`). What TSan checks is that the host's
//! pattern is race-free as far as C can see: the threads' writes into their own output
//! buffers against the main thread's reads after `pthread_join`, the buffers' reuse between
//! calls, and the library's allocations and frees on 16 threads. The library's internal
//! synchronisation is invisible to it: the cache's record store, which copies bytes into and
//! out of its arenas (intercepted memcpy) and grows its tables (malloc and free) under a Rust
//! lock, would read as racing, and is suppressed by name (`ffi/tests/tsan.supp`, nothing
//! else); its seeded race (`sanitizers.rs`) shows it reports a real one.

mod common;

use common::*;
use std::path::PathBuf;
use std::process::Command;

fn source() -> PathBuf {
    workspace().join("tests/c/stress.c")
}

/// Checks the program's closing line: 16 threads, `points` x `rounds`, the scene as built,
/// no mismatch, no bad status.
fn check_summary(what: &str, stdout: &str, points: u32, rounds: u32) {
    let line = stdout
        .lines()
        .find(|l| l.starts_with("stress: "))
        .unwrap_or_else(|| panic!("{what}: no summary line in\n{stdout}"));
    eprintln!("{what}: {line}");
    assert!(
        line.starts_with(&format!(
            "stress: 16 threads x {points} points x {rounds} rounds (3000 segments, 212 triangles"
        )),
        "{what}: unexpected summary: {line}"
    );
    assert!(
        line.ends_with(" 0 mismatches, 0 bad statuses"),
        "{what}: {line}"
    );
}

#[test]
fn sixteen_threads_get_the_single_threaded_results_bit_for_bit() {
    let exe = build_c(&[source()], "stress", &["-O2"]);
    let (points, rounds) = (96, 2);
    let out = run(Command::new(&exe).args([points.to_string(), rounds.to_string()]));
    check_summary(
        "stress",
        &String::from_utf8_lossy(&out.stdout),
        points,
        rounds,
    );
}

#[test]
fn stress_is_clean_under_address_and_undefined_behaviour_sanitizers() {
    let exe = build_c(&[source()], "stress-asan", ASAN_UBSAN);
    for line in assert_asan_ubsan_linked(&exe) {
        eprintln!("nm {}: {line}", exe.display());
    }
    let run = run_asan(&exe, &["48", "1"]);
    run.assert_clean("stress under ASan+UBSan");
    check_summary("stress under ASan+UBSan", &run.stdout, 48, 1);
}

#[test]
fn stress_is_clean_under_thread_sanitizer() {
    let exe = build_c(&[source()], "stress-tsan", TSAN);
    eprintln!("nm {}: {}", exe.display(), assert_tsan_linked(&exe));
    let run = run_tsan(&exe, &["48", "1"]);
    run.assert_clean("stress under TSan");
    check_summary("stress under TSan", &run.stdout, 48, 1);
}

/// The comparison catches a difference: with one thread's seeds changed (its frames turn
/// differently), the program reports that thread's mismatches and fails.
#[test]
fn stress_catches_a_thread_whose_results_differ() {
    let exe = build_c(&[source()], "stress-seeded", &["-O2"]);
    let out = output(Command::new(&exe).args(["24", "1", "7"]));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stdout}\n{stderr}");
    assert!(stderr.contains("thread 7: "), "{stderr}");
    assert!(
        !stderr.contains("thread 6: ") && !stderr.contains("thread 8: "),
        "only thread 7 differs:\n{stderr}"
    );
    assert!(!stdout.contains(" 0 mismatches"), "{stdout}");
}
