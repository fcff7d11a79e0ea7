//! §2.4 Per-face visibility at a shading point: how much of each igloo face's solid angle is
//! left unblocked by strand segments and opaque triangles.
//!
//! # Models
//! - [`Model::Calibrated`] (default): a strand segment is a thin cylinder of diameter `w` and
//!   opacity `α`. It subtends, over the part of its line between angles `ψ1` and `ψ2` from the
//!   perpendicular foot at distance `h`, the solid angle `W (sin ψ2 - sin ψ1)` with angular width
//!   `W = 2 asin(min(1, w / 2h))` (`≈ w / h`, the thin-cylinder closed form). If it covers the
//!   fraction `f` of a face, the face's visibility is multiplied by `1 - α min(1, f)`. A lone
//!   opaque segment so removes exactly the solid angle it subtends, which is what a ray tracer
//!   accumulating transmittance through strands measures.
//! - [`Model::Paper`]: the paper's `δV = s / d` (with `s = strength · α · w · length` and `d` the
//!   distance to the segment's midpoint), distributed over faces by coverage share and
//!   subtracted; face visibility is clamped at zero.
//!
//! # Coverage
//! - [`CoverageRule::Exact`] (default): each face receives the share of the segment's subtended
//!   solid angle that falls inside it. A segment wider (in angle) than half a face is spread
//!   over parallel sub-lines across its width, so near strands shadow every face they cover.
//! - [`CoverageRule::Even`]: the paper's first simplifying assumption (§3): the segment's shadow
//!   is split evenly among the faces it crosses.
//!
//! # Rules at the shading point
//! - A point on a strand ignores every segment of its own strand ([`PointKind::Strand`]).
//!   Other segments never produce a singularity: the angular width `W` saturates at π when the
//!   point touches or is inside a segment's tube.
//! - A surface point sees only its upper hemisphere: segment parts below the horizon are
//!   dropped. A strand point sees both hemispheres around its axis.
//! - Opaque triangles cover faces by the exact solid angle of their overlap; triangles facing
//!   away are culled unless two-sided (a closed mesh's back faces hide behind its front faces).
//!   A point behind a closed mesh (inside one wound outward: a root curled back into the head)
//!   takes that mesh's back faces instead, and so is dark, as a ray tracer finds it
//!   (`enclosure`). Strand coverage that lies behind a triangle covering part of the
//!   same face is not counted.
//!
//! # Where it lives
//! This module is the query's public face. The primitives ([`Segment`], [`Triangle`],
//! [`ShadingPoint`]) live at the bottom of the method's layering, with nothing of the method
//! below them; the query itself ([`Options`], [`Workspace`], [`visibility_brute_force`]) lives
//! above the layout, the projection, the coverage, the occluders and the far fields, split by
//! concept into options, workspace, the query's state, triangles, caps, segments, clusters,
//! cones and the brute force; the prepared [`crate::Scene`] sits on top.

pub(crate) use crate::coverage::clip_polygon_above;
pub use crate::primitives::{PointKind, Segment, ShadingPoint, Triangle};
pub use crate::query::{
    visibility_brute_force, CoverageRule, Model, Options, Quality, Stats, Workspace,
    PRESET_CONE_SPLIT, PRESET_DENSITY_BEYOND, PRESET_DENSITY_RESOLUTION, PRESET_NEAR_SEGMENTS,
};
