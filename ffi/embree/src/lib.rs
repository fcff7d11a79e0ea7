//! Embree 3 reference estimators for igloo: ray-traced visibility of hair (capsule strands
//! with per-strand opacity) and opaque triangles, used as ground truth for igloo's noise-free
//! visibility (Yuksel & Akleman 2005) by the render host's `--estimator embree` and the
//! accuracy harness.
//!
//! The crate does not depend on `igloo` (igloo depends on it, optionally): it takes plain
//! data ([`StrandInput`], triangle vertex arrays, closures).
//!
//! # Transmittance rule
//!
//! [`EmbreeScene::transmittance`] of a ray `origin + t dir`, `t_min < t < t_max`, is the
//! definition shared with igloo and the pure-Rust tracer `examples/render/trace.rs`:
//!
//! * 0 if the interval meets a triangle (opaque, both sides) or a strand of opacity `>= 1`;
//! * otherwise the product of `1 - opacity` over the **distinct strands** whose capsules the
//!   interval meets, each strand counted once however many of its segments (a joint) or
//!   surface crossings (entry and exit) the ray has;
//! * segments of `ignore_strand` are skipped: a strand point is not shadowed by its own
//!   strand.
//!
//! Segment `i..i+1` of a strand is a capsule (cylinder with hemispherical caps) of diameter
//! `(widths[i] + widths[i+1]) / 2`, igloo's `Segment::width`.
//!
//! # Sampling
//!
//! The estimators ([`EmbreeScene::surface_ao`], [`EmbreeScene::strand_ao`],
//! [`EmbreeScene::binned_visibility`]) use exactly the pure-Rust tracer's sample sequence
//! ([`sampling`]: Owen-scrambled Sobol, scramble seeded by the point index and a per-estimator
//! seed) and its self-intersection rule (rays start at the point, `t > point_epsilon(p)`), so
//! the two references trace the same rays and agree ray for ray. Everything is deterministic:
//! no RNG state, results do not depend on thread count or evaluation order.
//! [`EmbreeScene::mean_transmittance_weighted`] is the general hook for full shading (the
//! caller supplies directions and weights); [`EmbreeScene::crossings`] lists what a ray
//! meets, nearest first, for a path tracer that scatters there.
//!
//! # Design
//!
//! * Bindings: hand-written `extern "C"` declarations for the 16 functions used, in the
//!   private `sys` module, the crate's only `unsafe` code, wrapped in a small safe API.
//!   `embree` 0.3.8 (cgmath types, older API) or `embree3` 0.4.1 would also do; 16
//!   declarations were preferred to another dependency tree because the layouts that matter
//!   (the aligned `RTCRay`, the intersection context) are then spelled out and checked in one
//!   auditable place. `embree3-sys` was ruled out: it skips linking when `CI` is set.
//!   `build.rs` links `libembree3` (`EMBREE_LIB_DIR` adds a search path).
//! * Geometry: every segment is an Embree `ROUND_LINEAR_CURVE` primitive with its own two
//!   vertices `(x, y, z, radius)` and no neighbour flags, which Embree renders as a cylinder
//!   with a sphere at both ends: the capsule itself (vertices shared along a strand would give
//!   cones between unequal vertex widths, and a segment with a left neighbour loses its begin
//!   sphere). Zero-length segments, which the curve intersector never reports, become
//!   `SPHERE_POINT` primitives. Triangles are one `TRIANGLE` geometry. The scene is built
//!   with `RTC_SCENE_FLAG_ROBUST` and high build quality.
//! * Queries: `rtcOccluded1` with a per-call filter closure installed as the intersection
//!   context's filter (`RTC_SCENE_FLAG_CONTEXT_FILTER_FUNCTION`), reached through a struct
//!   that begins with the `RTCIntersectContext`. The filter accepts (ends the query on) a
//!   triangle or an opaque strand, and otherwise multiplies in a strand's `1 - opacity` the
//!   first time it sees the strand (a 64-entry inline set, then a `Vec`) and rejects the hit
//!   so traversal continues.
//! * Threads: [`EmbreeScene`] is `Send + Sync`; queries run on the caller's threads
//!   (default device configuration: Embree's threads only build the BVH). Parallelise over
//!   points with rayon, or use [`EmbreeScene::transmittance_batch`].
//!
//! # Pitfalls handled
//!
//! * `RTCRay` is `#[repr(C, align(16))]` (`rtcOccluded1` uses aligned loads and crashes on an
//!   unaligned ray).
//! * `rtcInitIntersectContext` is an inline header function, not a library symbol: the
//!   context is initialised field by field (incoherent flag, filter, `instID[0] =
//!   RTC_INVALID_GEOMETRY_ID`).
//! * Round curves report a strand at entry and exit, the two segments at a joint each report
//!   their own crossings, and with high build quality (spatial splits) the filter may see the
//!   same primitive hit more than once: strands are deduplicated per ray.
//! * FTZ/DAZ (MXCSR bits 15 and 6) are set for the duration of every public query call and
//!   the caller's MXCSR is restored afterwards, so the host's own floating point is not
//!   changed.
//! * A panic inside the filter closure never unwinds through Embree: it is caught, ends the
//!   query, and is resumed after `rtcOccluded1` returns.
//! * Device errors (error callback and `rtcGetDeviceError`) become [`Error::Embree`]; a
//!   library built without filter functions, curves, points or with back-face culling is
//!   refused ([`Error::Unsupported`]).
//!
//! # Limits
//!
//! * `t_min` is clamped to `>= 0` (Embree's ray interval).
//! * A strand is detected through its surface: an interval lying entirely inside a capsule
//!   (finite `t_max` from a point inside a strand) does not count it, where the pure-Rust
//!   tracer would. The estimators trace to infinity and are unaffected.
//! * Embree intersects in `f32` (the pure-Rust tracer in `f64`): rays grazing a capsule or a
//!   triangle edge within rounding can disagree (1 ray in 4 million in the cross-check).
//!   Embree's cone test also skips rays exactly parallel to a segment's axis.
#![deny(missing_docs)]
// All `unsafe` lives in `sys`, which opts back in.
#![deny(unsafe_code)]

pub mod sampling;
mod scene;
mod sys;

pub use sampling::point_epsilon;
pub use scene::{Crossing, EmbreeScene, Ray, StrandInput};

/// Embree's error codes (`enum RTCError`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ErrorCode {
    /// `RTC_ERROR_UNKNOWN`.
    Unknown,
    /// `RTC_ERROR_INVALID_ARGUMENT`.
    InvalidArgument,
    /// `RTC_ERROR_INVALID_OPERATION`.
    InvalidOperation,
    /// `RTC_ERROR_OUT_OF_MEMORY`.
    OutOfMemory,
    /// `RTC_ERROR_UNSUPPORTED_CPU`.
    UnsupportedCpu,
    /// `RTC_ERROR_CANCELLED`.
    Cancelled,
    /// A code this crate does not know.
    Other(i32),
}

/// Why a scene could not be built.
#[derive(Clone, Debug, PartialEq)]
pub enum Error {
    /// The input arrays are inconsistent or hold invalid values.
    InvalidInput(String),
    /// Embree reported an error.
    Embree {
        /// Embree's error code.
        code: ErrorCode,
        /// The failing step and Embree's message.
        message: String,
    },
    /// The linked Embree library lacks a feature the estimators rely on.
    Unsupported(String),
}

impl std::fmt::Display for Error {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Error::InvalidInput(m) => write!(f, "invalid input: {m}"),
            Error::Embree { code, message } => write!(f, "Embree error {code:?}: {message}"),
            Error::Unsupported(m) => write!(f, "unsupported Embree library: {m}"),
        }
    }
}

impl std::error::Error for Error {}
