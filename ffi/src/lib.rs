//! The C ABI of igloo: `libigloo.a` / `libigloo.so` and `include/igloo.h`.
//!
//! This crate converts, checks and forwards; the algorithms live in the core crate. It is the
//! only crate of the project with `unsafe`. Every exported body runs inside one boundary helper
//! ([`boundary`] for fallible functions, `guard` underneath it for all), which catches panics
//! and records a thread-local message; pointers and counts become references and slices only
//! through the checks in the same module, each count against its limit before any pointer is
//! read or any memory allocated.
//!
//! One module per C object: [`layout`] (`IglooLayout`), [`lighting`] (`IglooLighting`),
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
pub mod layout;
pub mod lighting;
pub mod options;
pub mod scene;
pub mod shade;
pub mod visibility;

pub use boundary::{igloo_last_error_message, IglooStatus};
pub use layout::{
    igloo_layout_face_count, igloo_layout_free, igloo_layout_new, IglooLayout, IGLOO_MAX_FACES,
};
pub use lighting::{
    igloo_lighting_add_disk, igloo_lighting_add_distant, igloo_lighting_add_rect,
    igloo_lighting_add_sphere, igloo_lighting_free, igloo_lighting_light_count, igloo_lighting_new,
    igloo_lighting_set_constant, igloo_lighting_set_environment_map, igloo_lighting_set_sky,
    IglooLighting, IGLOO_MAX_ENVIRONMENT_TEXELS, IGLOO_MAX_LIGHTS,
};
pub use options::{
    igloo_visibility_options_default, IglooVisibilityOptions, IGLOO_COUNT_HIDDEN_STRANDS,
    IGLOO_COVERAGE_EVEN, IGLOO_FIXED_FRAME, IGLOO_MODEL_PAPER, IGLOO_STRAND_POINT,
};
pub use scene::{
    igloo_scene_free, igloo_scene_new, igloo_scene_segment_count, igloo_scene_triangle_count,
    igloo_scene_visibility, IglooMesh, IglooScene, IglooStrands, IGLOO_MAX_POINTS,
    IGLOO_MAX_TRIANGLES, IGLOO_MESH_TWO_SIDED, IGLOO_NO_STRAND,
};
pub use shade::{
    igloo_material_default, igloo_shade, IglooMaterial, IGLOO_MATERIAL_FIBER,
    IGLOO_MATERIAL_KAJIYA_KAY, IGLOO_MATERIAL_LAMBERT,
};
pub use visibility::{igloo_visibility, IglooSegment, IglooVec3};

use std::ffi::c_char;

/// The version string, NUL-terminated for C.
const VERSION: &str = concat!(env!("CARGO_PKG_VERSION"), "\0");

/// The library's version, `"MAJOR.MINOR.PATCH"`, as a static NUL-terminated string (never
/// NULL; do not free). Thread-safe.
#[no_mangle]
pub extern "C" fn igloo_version() -> *const c_char {
    boundary::guard(VERSION.as_ptr().cast(), || VERSION.as_ptr().cast())
}
