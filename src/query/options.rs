//! What a query is asked to do ([`Options`], with its [`Model`] and [`CoverageRule`]) and what
//! it counted doing it ([`Stats`]). The bottom of the query: it imports nothing of the method
//! beyond the layout's limit on subdivision.

use crate::Error;

/// How a segment's shadow lowers a face's visibility.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum Model {
    /// Transmittance through thin cylinders; agrees with a ray tracer (the default).
    #[default]
    Calibrated,
    /// The paper's `δV = s / d`, added and clamped.
    Paper {
        /// `s = strength · α · w · length`; units of 1/length.
        strength: f32,
    },
}

/// How a segment's shadow is shared among the faces it crosses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum CoverageRule {
    /// By the solid angle that falls in each face (the default).
    #[default]
    Exact,
    /// Evenly among the faces crossed (§3).
    Even,
}

/// A named operating point: how finely the igloo is cut, with the far field of
/// [`Options::preset`]. Measured against Embree on the test suite (docs/accuracy.md).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum Quality {
    /// 64 faces per hemisphere: a third to two thirds of `Default`'s time per point, at up to
    /// 2.4 times its error (about twice, on most scenes of the suite).
    Preview,
    /// 256 faces: the best equal-error speed-up over ray tracing on the test suite.
    #[default]
    Default,
    /// 1,024 faces: 0.45 to 0.95 of `Default`'s error (about two thirds), at two to four
    /// and a half times its time.
    Final,
}

impl Quality {
    /// Faces per hemisphere ([`LayoutParams::new`](crate::LayoutParams::new)).
    pub const fn faces(self) -> u32 {
        match self {
            Quality::Preview => 64,
            Quality::Default => 256,
            Quality::Final => 1024,
        }
    }
}

/// The presets' density grid ([`crate::Scene::with_density`]): voxels along the longest side
/// of the strands' bounds (about 18 MB for 10,000 strands of 32 segments).
pub const PRESET_DENSITY_RESOLUTION: u32 = 128;
/// The presets' [`Options::near_segments`]: 64 leaves the built-in ball's error as it is (mean
/// AO difference from every segment projected 0.0022 either way) and keeps the cost per point
/// nearly flat as hair grows denser.
pub const PRESET_NEAR_SEGMENTS: u32 = 64;
/// The presets' [`Options::density_beyond`], per unit of the hair's radius (half the diagonal
/// of its bounding box): the density far field from `0.1 / 1.8` of it on, 0.1 for hair of
/// radius 1.8 (the built-in ball, as the render host counts it).
pub const PRESET_DENSITY_BEYOND: f32 = 0.1 / 1.8;

/// [`Options::cone_split`]'s default: cones whose spread of depths raises their
/// transmittance by more than 0.01, or that bend against their neighbours' by 0.6, are split.
pub const PRESET_CONE_SPLIT: f32 = 0.01;

/// Options of a visibility query. `Default` gives the calibrated, exact, full computation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Options {
    /// Visibility model.
    pub model: Model,
    /// Coverage rule.
    pub coverage: CoverageRule,
    /// §3 strand subsampling: keep this fraction `p` of strands (chosen by hashed strand id),
    /// each weighted `1 / p`. `1` keeps all.
    pub strand_fraction: f32,
    /// §3 distance-based selection: a segment at distance `d` is kept with probability
    /// `min(1, r / d)` (hashed by segment id) and weighted by its inverse. `None` keeps all.
    pub distance_selection: Option<f32>,
    /// Occluders farther than this are ignored (an ambient-occlusion radius). Segments are
    /// clipped to the sphere; triangles count whole if any part is within it.
    pub max_distance: f32,
    /// Far-field aggregation in a prepared scene: a cluster of segments whose bounding sphere's
    /// angular radius is below this fraction of a face's angular size is projected as one
    /// density. `None` turns it off (the result then equals the brute-force path).
    pub far_field: Option<f32>,
    /// Far field from the prepared scene's density grid ([`crate::Scene::with_density`]):
    /// segments farther than this distance are not projected one by one; instead each face is
    /// traced as a cone through the grid from this distance on, and multiplied by `exp(-τ)`.
    /// `None` (the default) projects every segment. Replaces `far_field` when both are set.
    pub density_beyond: Option<f32>,
    /// With `density_beyond`, in a prepared scene: project at most this many segments one by
    /// one. Where more lie within `density_beyond` (dense hair), the density far field starts
    /// nearer, at the distance of the nearest segment left out, so that the cost per point
    /// stays about the same as the hair grows denser while the far field, denser too, grows
    /// more accurate. The shading point's own strand does not count, nor, at a surface point,
    /// a segment wholly below its horizon. Ignored by
    /// [`visibility_brute_force`](super::visibility_brute_force). `None` (the
    /// default) keeps `density_beyond` everywhere; otherwise at least 1.
    pub near_segments: Option<u32>,
    /// Seed of the frame rotation and the hashed selections.
    pub seed: u32,
    /// Turn each point's frame about its axis by a hashed angle (the paper's anti-aliasing).
    pub rotate_frame: bool,
    /// In a face the triangles cover in part, count strand coverage only along directions no
    /// opaque triangle blocks (in front of the strand or behind it), against the part of the
    /// face they leave open. Off: every strand counts against the whole face, on top of the
    /// triangles.
    pub occluders_hide_strands: bool,
    /// Measure coverage on each face cut into `n x n` sub-faces
    /// ([`Layout::subdivision`](crate::Layout::subdivision)) and return each face's mean over
    /// them: segments, caps and triangles are projected onto the fine faces, where strands that
    /// overlap in a face are resolved rather than taken as independent layers, while the far
    /// field's cones, the lighting and the shading stay at the layout's own face count. `1`
    /// (the default) is off; at most [`MAX_SUBDIVISION`](crate::igloo::MAX_SUBDIVISION). The
    /// paper model ignores it (its `δV` is a decrease per face of the layout).
    pub subdivision: u32,
    /// With `subdivision`, trace the density far field's cones per sub-face too, each as wide
    /// as a sub-face, and average their transmittance: a wide cone's `exp(-mean depth)` is
    /// darker than the mean of `exp(-depth)` over clumped hair with gaps, and narrower cones
    /// close most of that gap, at about `n²` times the far field's cost.
    pub fine_cones: bool,
    /// With `density_beyond`: a face's cone that may hide an edge is traced again as the four
    /// cones of its 2 x 2 sub-faces, and those again where they differ among themselves by
    /// 60 times this (to 4 x 4 pieces), and the face gets their mean transmittance. A cone may
    /// hide an edge where its depth varies so much across it that the variation raises its
    /// transmittance by more than this (its gamma of depths against `exp(-mean depth)`),
    /// where its transmittance bends against its neighbours' by 60 times this, or where
    /// triangles cover it in part and it stopped at one; each weighed by the face's
    /// near-field visibility. Such variation has a shape (the edge of a lock, the rim of a
    /// dense coat against the sky) that a distribution of depths without order misses, and
    /// narrower cones resolve it. `None` is off. Default [`PRESET_CONE_SPLIT`].
    pub cone_split: Option<f32>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            model: Model::Calibrated,
            coverage: CoverageRule::Exact,
            strand_fraction: 1.0,
            distance_selection: None,
            max_distance: f32::INFINITY,
            far_field: None,
            density_beyond: None,
            near_segments: None,
            seed: 0,
            rotate_frame: true,
            occluders_hide_strands: true,
            subdivision: 1,
            fine_cones: false,
            cone_split: Some(PRESET_CONE_SPLIT),
        }
    }
}

impl Options {
    /// The presets' options, for every [`Quality`], for hair of radius `hair_radius` (half
    /// the diagonal of its bounding box, [`crate::Scene::hair_radius`]): the density far field
    /// from [`PRESET_DENSITY_BEYOND`]` * hair_radius` on, at most [`PRESET_NEAR_SEGMENTS`]
    /// segments projected one by one, the rest as [`Default`]. The scene needs a density grid
    /// ([`PRESET_DENSITY_RESOLUTION`]). Without hair (a radius that is not finite and above 0)
    /// every segment is projected: there is none to aggregate.
    pub fn preset(hair_radius: f32) -> Options {
        let beyond = PRESET_DENSITY_BEYOND * hair_radius;
        if !(beyond > 0.0 && beyond.is_finite()) {
            return Options::default();
        }
        Options {
            density_beyond: Some(beyond),
            near_segments: Some(PRESET_NEAR_SEGMENTS),
            ..Options::default()
        }
    }

    /// Check the numeric options.
    pub fn validate(&self) -> Result<(), Error> {
        if !(self.strand_fraction > 0.0 && self.strand_fraction <= 1.0) {
            return Err(Error::invalid(format!(
                "strand_fraction must be in (0, 1], got {}",
                self.strand_fraction
            )));
        }
        if let Some(r) = self.distance_selection {
            if !(r > 0.0 && r.is_finite()) {
                return Err(Error::invalid("distance_selection must be finite and > 0"));
            }
        }
        if !(self.max_distance > 0.0) {
            return Err(Error::invalid("max_distance must be > 0"));
        }
        if let Some(k) = self.far_field {
            if !(k > 0.0 && k.is_finite()) {
                return Err(Error::invalid("far_field must be finite and > 0"));
            }
        }
        if let Some(r) = self.density_beyond {
            if !(r > 0.0 && r.is_finite()) {
                return Err(Error::invalid("density_beyond must be finite and > 0"));
            }
        }
        match (self.near_segments, self.density_beyond) {
            (Some(0), _) => return Err(Error::invalid("near_segments must be >= 1")),
            (Some(_), None) => return Err(Error::invalid("near_segments needs density_beyond")),
            _ => {}
        }
        if let Model::Paper { strength } = self.model {
            if !(strength >= 0.0 && strength.is_finite()) {
                return Err(Error::invalid("paper strength must be finite and >= 0"));
            }
        }
        if let Some(g) = self.cone_split {
            if !(g >= 0.0 && g.is_finite()) {
                return Err(Error::invalid("cone_split must be finite and >= 0"));
            }
        }
        if !(1..=crate::igloo::MAX_SUBDIVISION).contains(&self.subdivision) {
            return Err(Error::invalid(format!(
                "subdivision must be in 1..={}, got {}",
                crate::igloo::MAX_SUBDIVISION,
                self.subdivision
            )));
        }
        Ok(())
    }
}

/// Counters of one query, for benchmarks and tuning.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Stats {
    /// Segments projected one by one.
    pub segments: u32,
    /// Far-field clusters projected as densities.
    pub clusters: u32,
    /// Triangles counted: facing the point (or two-sided) and within the AO radius; only their
    /// outline is projected.
    pub triangles: u32,
    /// Faces traced through the density far field.
    pub cones: u32,
}
