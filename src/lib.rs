//! igloo: noise-free visibility for hair and other thin strands under indirect illumination.
//!
//! An implementation of, and extension to, Yuksel & Akleman, *Rendering Hair-Like Objects with
//! Indirect Illumination* (2005). Around each shading point the hemisphere (two opposite
//! hemispheres for a point on a strand) is cut into faces of equal solid angle, the igloo
//! ([`igloo`], §2.1); the igloo is projected onto the plane tangent to its top ([`projection`],
//! §2.2); every strand segment and triangle is projected onto that plane and intersected with
//! its circles and sector lines ([`coverage`], §2.3) and lowers the visibility of the faces it
//! covers ([`visibility`], §2.4). A prepared [`Scene`] holds strands and meshes once with a
//! hierarchy ([`accel`]) so a shading point touches far fewer than all segments.
//!
//! ```
//! use igloo::{Layout, LayoutParams, Options, Scene, ShadingPoint, Strands, Workspace};
//! use glam::Vec3;
//!
//! let layout = Layout::new(LayoutParams::new(256)).unwrap();
//! let hair = Strands::random_hair_ball(&igloo::HairBallParams { strands: 200, ..Default::default() });
//! let scene = Scene::new(hair, Vec::new()).unwrap();
//! let point = ShadingPoint::surface(Vec3::new(0.0, -1.5, 0.0), Vec3::NEG_Y);
//! let mut ws = Workspace::default();
//! let mut vis = vec![0.0; layout.face_count()];
//! scene.visibility(&layout, point, &Options::default(), &mut ws, &mut vis).unwrap();
//! let ao = igloo::ambient_occlusion(&layout, point, &vis);
//! assert!(ao > 0.0 && ao <= 1.0);
//! ```
#![deny(missing_docs)]
#![forbid(unsafe_code)]
// Input checks are written `!(x > 0.0)` on purpose: unlike `x <= 0.0` they also reject NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod accel;
pub mod builtin;
mod builtin_description;
pub mod cache;
pub mod coverage;
pub mod density;
mod enclosure;
mod hash;
pub mod igloo;
pub mod io;
pub mod lighting;
mod math;
mod occluders;
mod primitives;
pub mod projection;
mod query;
pub mod scene;
pub mod shading;
pub mod strands;
pub mod visibility;

pub use crate::igloo::{
    Construction, FaceGeometry, Layout, LayoutParams, Ring, Subdivision, MAX_FACES, MAX_SUBDIVISION,
};
pub use builtin::{BuiltinParams, BuiltinScene};
pub use cache::{Cache, CacheOptions, CacheScratch, CacheStats, StrandSample, SurfaceSample};
pub use lighting::{AreaLight, DistantLight, Emitter, Environment, EnvironmentMap, Lighting};
pub use projection::Frame;
pub use scene::{
    ambient_occlusion, face_directions, face_directions_into, Limits, Scene, WorldFace,
};
pub use shading::{Fiber, KajiyaKay, Material};
pub use strands::{HairBallParams, Strands};
pub use visibility::{
    visibility_brute_force, CoverageRule, Model, Options, PointKind, Quality, Segment,
    ShadingPoint, Stats, Triangle, Workspace, PRESET_CONE_SPLIT, PRESET_DENSITY_BEYOND,
    PRESET_DENSITY_RESOLUTION, PRESET_NEAR_SEGMENTS,
};

/// Why a call failed. igloo never panics on bad input; it returns one of these.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Error {
    /// An argument is out of range: NaN or infinite coordinates, a zero-length normal, a
    /// non-positive width, an opacity outside `[0, 1]`, a count beyond a limit.
    InvalidArgument(String),
    /// An output buffer is shorter than the result.
    BufferTooSmall {
        /// Elements needed.
        need: usize,
        /// Elements given.
        got: usize,
    },
}

impl Error {
    pub(crate) fn invalid(msg: impl Into<String>) -> Error {
        Error::InvalidArgument(msg.into())
    }
}

impl std::fmt::Display for Error {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Error::InvalidArgument(m) => write!(f, "invalid argument: {m}"),
            Error::BufferTooSmall { need, got } => {
                write!(
                    f,
                    "output buffer too small: need {need} elements, got {got}"
                )
            }
        }
    }
}

impl std::error::Error for Error {}
