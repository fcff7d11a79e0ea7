//! §2.4 The per-point query: one query in progress at a shading point, fed the triangles first,
//! then the strands' segments and far-field clusters or density cones, and finished into
//! per-face visibility. Its public types are those of `visibility`, which re-exports them;
//! above it only the prepared scene (`scene`) drives it.
//!
//! Its files, bottom up; each imports only files before it:
//! - `options`: what a query is asked ([`Options`], [`Model`], [`CoverageRule`]) and what it
//!   counted ([`Stats`]);
//! - `workspace`: the buffers reused from point to point ([`Workspace`]);
//! - `state`: one query in progress ([`Query`]): set-up, checks ([`check_query`]), finish;
//! - `triangles`: the triangle pass, its outline integral, and rays into what it counted;
//! - `caps`: discs spread over the faces (a strand end's round cap, a cluster's spread);
//! - `segments`: the projection loop over strand segments, and strands that hold the point;
//! - `clusters`: the hierarchy's far field, a cluster of segments as one density;
//! - `cones`: the density grid's far field, faces traced as cones in SIMD lanes;
//! - `brute_force`: every segment and triangle without a hierarchy ([`visibility_brute_force`]).

mod brute_force;
mod caps;
mod clusters;
mod cones;
mod options;
mod segments;
mod state;
mod triangles;
mod workspace;

pub use brute_force::visibility_brute_force;
pub use options::{
    CoverageRule, Model, Options, Quality, Stats, PRESET_CONE_SPLIT, PRESET_DENSITY_BEYOND,
    PRESET_DENSITY_RESOLUTION, PRESET_NEAR_SEGMENTS,
};
pub(crate) use state::{check_query, Query};
pub use workspace::Workspace;
