//! The C harness (`tests/c/harness.c`) under AddressSanitizer + UndefinedBehaviorSanitizer
//! (LeakSanitizer included), and proof that the sanitizers are there and see what they must.
//!
//! The Rust library inside `libigloo.a` is not instrumented; what the sanitizers check is the
//! C side: every access of the harness to its own buffers, including those the library has
//! written into, every `memcpy`/`memmove` (intercepted, so the library's copies into the
//! caller's buffers are checked too: `asan_sees_the_library_overrun_a_short_buffer`), every
//! allocation of the process (the library's included: a layout the caller never frees is a
//! leak, `lsan_sees_a_leaked_library_object`), and undefined behaviour in C. The seeded-bug
//! tests prove, on this machine and with these exact flags, that each sanitizer reports; the
//! others prove (`nm`) that the binaries they pass on define the sanitizers' runtimes.
//! `tests/c/stress.c` runs under them too (`stress.rs`); valgrind, which does see the Rust
//! code's own accesses, runs the C hosts and the harness (`valgrind.rs`).
//!
//! Needs gcc with libasan, libubsan and libtsan (Debian 12's gcc-12 has them) and binutils.

mod common;

use common::*;

/// A seeded bug must end its program with a non-zero status and `report` on stderr.
fn assert_reports(what: &str, run: &Sanitized, report: &str) {
    assert!(
        !run.out.status.success() && run.stderr.contains(report),
        "{what}: expected a failing run reporting `{report}`, got {}\n--- stdout\n{}\n\
         --- stderr\n{}",
        run.out.status,
        run.stdout,
        run.stderr
    );
}

#[test]
fn c_harness_is_clean_under_address_and_undefined_behaviour_sanitizers() {
    let exe = build_c(
        &[workspace().join("tests/c/harness.c")],
        "harness-asan",
        ASAN_UBSAN,
    );
    for line in assert_asan_ubsan_linked(&exe) {
        eprintln!("nm {}: {line}", exe.display());
    }
    let run = run_asan(&exe, &[]);
    run.assert_clean("the C harness under ASan+UBSan");
    let (passed, failed) = counts(&run.stdout);
    eprintln!(
        "C harness under ASan+UBSan{}: {passed} passed, {failed} failed",
        if run.leaks_checked { "+LSan" } else { "" }
    );
    assert_eq!(failed, 0);
    assert!(passed > 1000, "the harness ran only {passed} checks");
}

#[test]
fn asan_sees_a_heap_overflow_in_c() {
    let exe = build_c_source(
        "seeded-heap-overflow",
        "#include <stdio.h>\n#include <stdlib.h>\n\
         int main(int argc, char **argv) {\n    (void)argv;\n\
             /* Through a volatile pointer: UBSan's object-size check cannot see the size, so\n\
             the report is ASan's. */\n\
             int *volatile p = malloc(4 * sizeof *p);\n    p[3 + argc] = 1; /* p[4] */\n\
             printf(\"%d\\n\", p[0]);\n    free(p);\n    return 0;\n}\n",
        ASAN_UBSAN,
    );
    assert_asan_ubsan_linked(&exe);
    assert_reports(
        "a heap overflow",
        &run_asan(&exe, &[]),
        "ERROR: AddressSanitizer: heap-buffer-overflow",
    );
}

/// A caller's bug: a buffer of 16 floats passed with `out_len = 64`. The library copies its
/// result with `memcpy`, which AddressSanitizer intercepts: the overrun is caught inside
/// `igloo_visibility` although the Rust code is not instrumented.
#[test]
fn asan_sees_the_library_overrun_a_short_buffer() {
    let exe = build_c_source(
        "seeded-short-buffer",
        "#include <igloo.h>\n#include <stdio.h>\n#include <stdlib.h>\n\
         int main(void) {\n    IglooLayout *layout = NULL;\n\
             IglooVec3 p = {0, 0, 0}, n = {0, 0, 1};\n\
             float *vis = malloc(16 * sizeof *vis);\n\
             if (igloo_layout_new(64, 0, &layout) != IGLOO_OK) return 2;\n\
             IglooStatus s = igloo_visibility(layout, p, n, NULL, 0, NULL, vis, NULL, 64);\n\
             printf(\"%d %f\\n\", (int)s, vis[0]);\n\
             free(vis);\n    igloo_layout_free(layout);\n    return 0;\n}\n",
        ASAN_UBSAN,
    );
    let run = run_asan(&exe, &[]);
    assert_reports(
        "the library writing 64 floats into 16",
        &run,
        "ERROR: AddressSanitizer: heap-buffer-overflow",
    );
    assert!(
        run.stderr.contains("in igloo_visibility") || run.stderr.contains("in igloo::"),
        "the overrun must be reported inside the library:\n{}",
        run.stderr
    );
}

#[test]
fn ubsan_sees_signed_overflow_in_c() {
    let exe = build_c_source(
        "seeded-signed-overflow",
        "#include <limits.h>\n#include <stdio.h>\n\
         int main(int argc, char **argv) {\n    volatile int big = INT_MAX;\n    (void)argv;\n\
             printf(\"%d\\n\", big + argc);\n    return 0;\n}\n",
        ASAN_UBSAN,
    );
    assert_reports(
        "a signed overflow",
        &run_asan(&exe, &[]),
        "runtime error: signed integer overflow",
    );
}

/// A layout the caller never frees: the library's allocation (Rust's, through the C
/// allocator that LeakSanitizer replaces) is reported as leaked.
#[test]
fn lsan_sees_a_leaked_library_object() {
    let exe = build_c_source(
        "seeded-leak",
        "#include <igloo.h>\n#include <stdio.h>\n\
         static IglooLayout *layout;\n\
         int main(void) {\n\
             if (igloo_layout_new(64, 0, &layout) != IGLOO_OK) return 2;\n\
             printf(\"%u faces\\n\", igloo_layout_face_count(layout));\n\
             layout = NULL; /* lost */\n    return 0;\n}\n",
        ASAN_UBSAN,
    );
    let run = run_asan(&exe, &[]);
    if !run.leaks_checked {
        eprintln!("note: LeakSanitizer cannot run on this machine; its seeded leak is not checked");
        return;
    }
    assert_reports(
        "a leaked layout",
        &run,
        "ERROR: LeakSanitizer: detected memory leaks",
    );
    // Rust's frames have no frame pointers, so ASan's fast unwinder stops at the first one;
    // that frame is the library's.
    assert!(
        run.stderr.contains("in igloo::"),
        "the leak must be traced into the library:\n{}",
        run.stderr
    );
}

#[test]
fn tsan_sees_a_data_race_in_c() {
    let exe = build_c_source("seeded-race", SEEDED_RACE_C, TSAN);
    assert_tsan_linked(&exe);
    assert_reports(
        "a data race",
        &run_tsan(&exe, &[]),
        "WARNING: ThreadSanitizer: data race",
    );
}
