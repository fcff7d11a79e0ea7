//! The C ABI of igloo: `libigloo.a` / `libigloo.so` and `include/igloo.h`.
//!
//! This crate converts, checks and forwards; the algorithms live in the core crate. It is the
//! only crate of the project with `unsafe`. Every exported body runs inside one boundary helper
//! ([`boundary`] for fallible functions, `guard` underneath it for all), which catches panics
//! and records a thread-local message; pointers and counts become references and slices only
//! through the checks in the same module, each count against its limit before any pointer is
//! read or any memory allocated.
//!
//! One module per C object: [`cache`] (`IglooCache`), [`layout`] (`IglooLayout`), [`lighting`] (`IglooLighting`),
//! [`options`] (`IglooVisibilityOptions`), [`scene`] (`IglooScene`), [`shade`] (`igloo_shade`,
//! `IglooMaterial`), [`visibility`] (`igloo_visibility`, `IglooVec3`, `IglooSegment`). The
//! header is generated from these files by cbindgen (`ffi/cbindgen.toml`) and checked for
//! drift by `tests/header.rs`.
#![deny(missing_docs)]
#![deny(unsafe_op_in_unsafe_fn)]
// Input checks are written `!(x > 0.0)` on purpose: unlike `x <= 0.0` they also reject NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

// The header follows this order (rustfmt keeps it alphabetical), each module's items as written.
pub mod boundary;
pub mod cache;
pub mod layout;
pub mod lighting;
pub mod options;
pub mod scene;
pub mod shade;
pub mod visibility;

pub use boundary::{igloo_last_error_message, IglooStatus};
pub use cache::{
    igloo_cache_free, igloo_cache_irradiance, igloo_cache_new, igloo_cache_options_default,
    igloo_cache_shade_strand, igloo_cache_stats, igloo_cache_strand_light,
    igloo_cache_strand_light_len, IglooCache, IglooCacheOptions, IglooCacheStats, IglooLightBin,
};
pub use layout::{
    igloo_layout_face_count, igloo_layout_free, igloo_layout_new, IglooLayout, IGLOO_MAX_FACES,
};
pub use lighting::{
    igloo_lighting_add_disk, igloo_lighting_add_distant, igloo_lighting_add_rect,
    igloo_lighting_add_sphere, igloo_lighting_free, igloo_lighting_light_count, igloo_lighting_new,
    igloo_lighting_set_constant, igloo_lighting_set_environment_map,
    igloo_lighting_set_hair_forward, igloo_lighting_set_sky, IglooLighting,
    IGLOO_MAX_ENVIRONMENT_TEXELS, IGLOO_MAX_LIGHTS,
};
pub use options::{
    igloo_visibility_options_default, IglooVisibilityOptions, IGLOO_COUNT_HIDDEN_STRANDS,
    IGLOO_COVERAGE_EVEN, IGLOO_FINE_CONES, IGLOO_FIXED_FRAME, IGLOO_MODEL_PAPER,
    IGLOO_PRESET_DENSITY_RESOLUTION, IGLOO_QUALITY_DEFAULT, IGLOO_QUALITY_FINAL,
    IGLOO_QUALITY_PREVIEW, IGLOO_STRAND_POINT,
};
pub use scene::{
    igloo_scene_add_density, igloo_scene_free, igloo_scene_new, igloo_scene_segment_count,
    igloo_scene_triangle_count, igloo_scene_visibility, igloo_visibility_options_preset, IglooMesh,
    IglooScene, IglooStrands, IGLOO_MAX_POINTS, IGLOO_MAX_TRIANGLES, IGLOO_MESH_TWO_SIDED,
    IGLOO_NO_STRAND,
};
pub use shade::{
    igloo_fiber_albedos, igloo_material_default, igloo_shade, IglooMaterial, IGLOO_MATERIAL_FIBER,
    IGLOO_MATERIAL_KAJIYA_KAY, IGLOO_MATERIAL_LAMBERT,
};
pub use visibility::{igloo_visibility, IglooSegment, IglooVec3};

use std::ffi::c_char;

// The version macros. cbindgen copies only literals into the header, so the three fields are
// written out here and checked against ffi/Cargo.toml's version at compile time (below): a
// version bump that forgets them does not build. The packed number is an expression of the
// three macros in the header too, so it cannot disagree with them.

/// Major version of the header: a new major may change or remove functions, types and
/// constants (recompile, and perhaps change code). A library is compatible with a host built
/// against this header only if its major version is the same.
pub const IGLOO_VERSION_MAJOR: u32 = 0;
/// Minor version of the header: a new minor only adds (functions, constants, flags, fields at
/// the end of a sized struct); a host built against an older minor of the same major runs
/// unchanged with this library. Below 256.
pub const IGLOO_VERSION_MINOR: u32 = 1;
/// Patch version of the header: fixes only, no change to the interface. Below 256.
pub const IGLOO_VERSION_PATCH: u32 = 0;
/// The header's version as one number, `(MAJOR << 16) | (MINOR << 8) | PATCH` (0.1.0 is
/// 0x000100), for compile-time checks such as `#if IGLOO_VERSION >= 0x000200`. Compare it with
/// `igloo_version_number()` to check the library a host runs with.
pub const IGLOO_VERSION: u32 =
    (IGLOO_VERSION_MAJOR << 16) | (IGLOO_VERSION_MINOR << 8) | IGLOO_VERSION_PATCH;

/// A decimal version field (`CARGO_PKG_VERSION_*`) as a number, at compile time.
const fn version_field(digits: &str) -> u32 {
    let digits = digits.as_bytes();
    assert!(!digits.is_empty(), "an empty version field");
    let mut value = 0u32;
    let mut i = 0;
    while i < digits.len() {
        assert!(
            digits[i].is_ascii_digit(),
            "a version field that is not a number"
        );
        value = value * 10 + (digits[i] - b'0') as u32;
        i += 1;
    }
    value
}

const _: () = {
    assert!(
        IGLOO_VERSION_MAJOR == version_field(env!("CARGO_PKG_VERSION_MAJOR"))
            && IGLOO_VERSION_MINOR == version_field(env!("CARGO_PKG_VERSION_MINOR"))
            && IGLOO_VERSION_PATCH == version_field(env!("CARGO_PKG_VERSION_PATCH")),
        "IGLOO_VERSION_MAJOR/MINOR/PATCH in ffi/src/lib.rs differ from the version in \
         ffi/Cargo.toml: update them, then regenerate include/igloo.h"
    );
    // Each field has its byte in the packed number (the major its two).
    assert!(
        IGLOO_VERSION_MAJOR < 1 << 16 && IGLOO_VERSION_MINOR < 256 && IGLOO_VERSION_PATCH < 256
    );
};

/// The version string, NUL-terminated for C.
const VERSION: &str = concat!(env!("CARGO_PKG_VERSION"), "\0");

/// The library's version, `"MAJOR.MINOR.PATCH"`, as a static NUL-terminated string (never
/// NULL; do not free). Thread-safe.
#[no_mangle]
pub extern "C" fn igloo_version() -> *const c_char {
    boundary::guard(VERSION.as_ptr().cast(), || VERSION.as_ptr().cast())
}

/// The library's version packed as `IGLOO_VERSION` packs the header's: `(MAJOR << 16) |
/// (MINOR << 8) | PATCH`. A host checks at run time that the library it loaded serves the
/// header it was built with, which needs the same major and at least the header's minor:
/// `igloo_version_number() >> 16 == IGLOO_VERSION_MAJOR && igloo_version_number() >> 8 >=
/// IGLOO_VERSION >> 8`. Thread-safe.
#[no_mangle]
pub extern "C" fn igloo_version_number() -> u32 {
    boundary::guard(IGLOO_VERSION, || IGLOO_VERSION)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::ffi::CStr;

    /// The crate's version fields, parsed here at run time (not by `version_field`).
    fn crate_version() -> (u32, u32, u32) {
        let fields: Vec<u32> = env!("CARGO_PKG_VERSION")
            .split('.')
            .map(|f| f.parse().expect("a numeric version field"))
            .collect();
        assert_eq!(fields.len(), 3, "MAJOR.MINOR.PATCH");
        (fields[0], fields[1], fields[2])
    }

    #[test]
    fn version_constants_are_the_crate_version() {
        let (major, minor, patch) = crate_version();
        assert_eq!(
            (
                IGLOO_VERSION_MAJOR,
                IGLOO_VERSION_MINOR,
                IGLOO_VERSION_PATCH
            ),
            (major, minor, patch)
        );
        // Packed independently of the constant's expression, and decoded back.
        assert_eq!(IGLOO_VERSION, major * 65536 + minor * 256 + patch);
        assert_eq!(
            (
                IGLOO_VERSION >> 16,
                (IGLOO_VERSION >> 8) & 0xff,
                IGLOO_VERSION & 0xff
            ),
            (major, minor, patch)
        );
    }

    #[test]
    fn exported_versions_agree() {
        let text = unsafe { CStr::from_ptr(igloo_version()) };
        assert_eq!(text.to_str().unwrap(), env!("CARGO_PKG_VERSION"));
        assert_eq!(igloo_version_number(), IGLOO_VERSION);
    }

    #[test]
    fn version_field_reads_decimal_numbers() {
        assert_eq!(version_field("0"), 0);
        assert_eq!(version_field("7"), 7);
        assert_eq!(version_field("255"), 255);
        assert_eq!(version_field("4096"), 4096);
    }
}
