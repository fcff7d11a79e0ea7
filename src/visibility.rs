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

use crate::coverage::{walk_segment, EdgeCoverage, Polygon};
use crate::density::LANES;
use crate::hash::{hash2, unit_float};
use crate::igloo::{Layout, Subdivision};
use crate::occluders::{ray_triangle, Occluders};
use crate::projection::{clip_above, flip, project, Frame};
use crate::Error;
use glam::{DVec3, Vec2, Vec3, Vec3A};

/// A straight piece of a strand: a thin cylinder from `p0` to `p1`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    /// First endpoint (world space).
    pub p0: Vec3,
    /// Second endpoint (world space).
    pub p1: Vec3,
    /// Diameter, in world units; `> 0`.
    pub width: f32,
    /// Opacity in `[0, 1]`: the fraction of light one crossing blocks.
    pub opacity: f32,
}

impl Segment {
    /// Check that the segment is finite with a positive width and an opacity in `[0, 1]`.
    pub fn validate(&self) -> Result<(), Error> {
        if !(self.p0.is_finite() && self.p1.is_finite()) {
            return Err(Error::invalid("segment endpoint is NaN or infinite"));
        }
        if !(self.width > 0.0 && self.width.is_finite()) {
            return Err(Error::invalid(format!(
                "segment width must be finite and > 0, got {}",
                self.width
            )));
        }
        if !(0.0..=1.0).contains(&self.opacity) {
            return Err(Error::invalid(format!(
                "segment opacity must be in [0, 1], got {}",
                self.opacity
            )));
        }
        Ok(())
    }
}

/// An opaque triangle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Triangle {
    /// Corners (world space). Counter-clockwise seen from the front.
    pub v: [Vec3; 3],
    /// Whether the back side occludes too. Closed meshes leave this off: their back faces lie
    /// behind front faces and would count twice.
    pub two_sided: bool,
}

impl Triangle {
    /// Check that the corners are finite.
    pub fn validate(&self) -> Result<(), Error> {
        if self.v.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(Error::invalid("triangle corner is NaN or infinite"))
        }
    }
}

/// What kind of point is being shaded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PointKind {
    /// A point on a surface: one hemisphere around the normal.
    Surface,
    /// A point on a strand: two hemispheres around the axis (any axis works; the strand tangent
    /// makes the faces line up with the hair lobes). `strand` names the strand the point lies on,
    /// whose segments are then ignored.
    Strand {
        /// The strand's id, if the point lies on one of the scene's strands.
        strand: Option<u32>,
    },
}

/// A shading point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShadingPoint {
    /// Position (world space).
    pub position: Vec3,
    /// Unit surface normal, or strand axis.
    pub axis: Vec3,
    /// Surface or strand.
    pub kind: PointKind,
}

impl ShadingPoint {
    /// A surface point.
    pub fn surface(position: Vec3, normal: Vec3) -> Self {
        ShadingPoint {
            position,
            axis: normal,
            kind: PointKind::Surface,
        }
    }
    /// A point on a strand (`strand` = the id of the strand it lies on, if any).
    pub fn strand(position: Vec3, tangent: Vec3, strand: Option<u32>) -> Self {
        ShadingPoint {
            position,
            axis: tangent,
            kind: PointKind::Strand { strand },
        }
    }
    /// Hemispheres this point sees: 1 for a surface point, 2 for a strand point.
    pub fn hemispheres(&self) -> usize {
        match self.kind {
            PointKind::Surface => 1,
            PointKind::Strand { .. } => 2,
        }
    }
    /// Check the position is finite and the axis is unit length (within 1e-3).
    pub fn validate(&self) -> Result<(), Error> {
        if !self.position.is_finite() {
            return Err(Error::invalid("shading point position is NaN or infinite"));
        }
        let l = self.axis.length();
        if !l.is_finite() || (l - 1.0).abs() > 1e-3 {
            return Err(Error::invalid(format!(
                "shading point normal/axis must be unit length, got length {l}"
            )));
        }
        Ok(())
    }
}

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
    /// a segment wholly below its horizon. Ignored by [`visibility_brute_force`]. `None` (the
    /// default) keeps `density_beyond` everywhere; otherwise at least 1.
    pub near_segments: Option<u32>,
    /// Seed of the frame rotation and the hashed selections.
    pub seed: u32,
    /// Turn each point's frame about its axis by a hashed angle (the paper's anti-aliasing).
    pub rotate_frame: bool,
    /// Do not count strand coverage behind an opaque triangle in the same face.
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
        }
    }
}

impl Options {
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

/// Reusable per-thread buffers for visibility queries; make one per thread and reuse it, so a
/// query allocates nothing once the buffers have grown.
#[derive(Default, Debug, Clone)]
pub struct Workspace {
    vis: Vec<f32>,
    cov: Vec<f32>,
    touched: Vec<u32>,
    tri_cov: Vec<f32>,
    tau: Vec<f32>,
    /// The triangles this query counts.
    counted: Vec<Counted>,
    edge_cov: EdgeCoverage,
    /// Per scene triangle id this query counts: its index in `counted` (for the shared-edge
    /// test).
    mesh_slot: IdMap,
    pub(crate) stack: Vec<u32>,
    /// The ray casts' stack (the walks' may be in use).
    ray_stack: Vec<(u32, f32)>,
    /// [`Options::near_segments`]: the nearest segments so far, as (squared distance's bits,
    /// order found, segment), farthest on top.
    pub(crate) near: std::collections::BinaryHeap<(u32, u32, u32)>,
    /// The density far field's cone steps for the current point.
    cone: crate::density::ConeSchedule,
    /// Strands whose capsule holds the point (see [`Query::enclosing`]).
    enclosing: Vec<u32>,
}

/// A triangle the query counts, in the point's local frame.
#[derive(Clone, Copy, Debug)]
struct Counted {
    corners: [Vec3; 3],
    /// Its corners run counter-clockwise on the tangent plane (in either hemisphere: the flip
    /// between them is a half turn, which keeps orientations).
    ccw: bool,
    /// Per edge: `neighbour << 1 | reversed`, or `NONE`.
    neighbours: [u32; 3],
}

/// A small map from triangle ids to their index among the counted triangles, for one query:
/// open addressing over a power-of-two table that grows with the triangles the query sees (a
/// table indexed by id would grow with the scene, per thread).
#[derive(Clone, Debug, Default)]
struct IdMap {
    keys: Vec<u32>,
    values: Vec<u32>,
    len: usize,
}

impl IdMap {
    fn clear(&mut self) {
        self.keys.fill(NONE);
        self.len = 0;
    }

    fn slot(&self, id: u32) -> usize {
        let bits = self.keys.len().trailing_zeros();
        (id.wrapping_mul(0x9e37_79b1) >> (32 - bits)) as usize
    }

    /// The entry of `id` (ids are never `NONE`), made `NONE` if new.
    fn entry(&mut self, id: u32) -> &mut u32 {
        if 2 * (self.len + 1) > self.keys.len() {
            let old: Vec<(u32, u32)> = self
                .keys
                .iter()
                .zip(&self.values)
                .filter(|(k, _)| **k != NONE)
                .map(|(k, v)| (*k, *v))
                .collect();
            let size = (2 * self.keys.len()).max(64);
            self.keys = vec![NONE; size];
            self.values = vec![NONE; size];
            self.len = 0;
            for (k, v) in old {
                *self.entry(k) = v;
            }
        }
        let mask = self.keys.len() - 1;
        let mut i = self.slot(id);
        while self.keys[i] != id {
            if self.keys[i] == NONE {
                self.keys[i] = id;
                self.values[i] = NONE;
                self.len += 1;
                break;
            }
            i = (i + 1) & mask;
        }
        &mut self.values[i]
    }

    fn get(&self, id: u32) -> Option<u32> {
        if self.keys.is_empty() {
            return None;
        }
        let mask = self.keys.len() - 1;
        let mut i = self.slot(id);
        loop {
            match self.keys[i] {
                k if k == id => return Some(self.values[i]),
                NONE => return None,
                _ => i = (i + 1) & mask,
            }
        }
    }
}

/// Covered fractions within this of 0 or 1 are taken as exactly 0 or 1.
const COVER_SNAP: f64 = 1e-6;

const NONE: u32 = u32::MAX;
/// A segment's `p0` is the first point of its strand.
pub(crate) const END_P0: u8 = 1;
/// A segment's `p1` is the last point of its strand.
pub(crate) const END_P1: u8 = 2;

/// Which ends of segment `i` are strand ends, from the strand ids of a strand-ordered list.
pub(crate) fn end_flags(strands: &[u32], i: usize) -> u8 {
    let s = strands[i];
    let first = i == 0 || strands[i - 1] != s;
    let last = i + 1 == strands.len() || strands[i + 1] != s;
    (if first { END_P0 } else { 0 }) | (if last { END_P1 } else { 0 })
}
const SALT_SUBSAMPLE: u32 = 0x5eed_0001;
const SALT_DISTANCE: u32 = 0x5eed_0002;
const SALT_CONE: u32 = 0x5eed_0003;
/// Where a splatted disc's solid angle goes.
#[derive(Clone, Copy)]
enum Splat {
    /// Into the current segment's per-face coverage.
    Segment,
    /// Into the far field's optical depth.
    Density,
    /// Subtracted directly (the paper model), this much visibility in all.
    Paper(f32),
}
/// Density far field: each step along a face's cone is this many times the cone's width.
/// Longer steps skip voxels, and the noisier depth comes out bright on average (`exp` is
/// convex): against Embree the host row's head and strand errors were 0.0037 and 0.0039 at
/// 1.5, 0.0032 and 0.0031 at 1.0, for 10% more instructions per point.
const CONE_STEP: f32 = 1.0;
/// Density far field: faces whose visibility the near field leaves below this are not traced.
const CONE_SKIP: f32 = 1e-3;
/// Rays for the strands-behind test and the cones' ends test up to this many counted
/// triangles one by one, more through the hierarchy (callgrind over the mixed bench points:
/// 102.98 M instructions at 8 or 16, 102.70 M at 32, 104.08 M at 64, 104.88 M always through
/// the hierarchy).
const DIRECT_RAYS: usize = 32;
/// Most parallel sub-lines a wide (near) segment is spread over.
const MAX_SUBLINES: usize = 16;
/// A wide segment's sub-lines lie this many face widths apart (see `Query::segment`).
const SUBLINE_SPACING: f32 = 0.5;

/// One visibility query in progress: feed it triangles first, then segments and clusters.
pub(crate) struct Query<'a> {
    /// The layout coverage is measured on: the caller's, or its subdivision.
    layout: &'a Layout,
    /// The caller's layout, whose faces the far field traces and [`Query::finish`] returns.
    out_layout: &'a Layout,
    /// With [`Options::subdivision`]: the fine faces of each of `out_layout`'s.
    sub: Option<&'a Subdivision>,
    opts: &'a Options,
    point: ShadingPoint,
    pub(crate) frame: Frame,
    occluders: Occluders<'a>,
    ws: &'a mut Workspace,
    /// Faces per hemisphere of `layout` and of `out_layout`.
    faces: usize,
    out_faces: usize,
    /// Angular size of a face of `layout` (square root of its solid angle), in radians.
    face_angle: f32,
    /// The same for `out_layout`.
    out_face_angle: f32,
    /// The far field's cones are traced per fine face (else per face of `out_layout`).
    fine_cones: bool,
    /// The transmittance every direction has through the strands whose capsule holds the
    /// point.
    enclosure: f32,
    /// Segments are clipped to this distance: the AO radius, or where the density far field
    /// takes over.
    clip_radius: f32,
    pub(crate) stats: Stats,
}

impl<'a> Query<'a> {
    /// A query on `layout`, measured on `sub`'s fine faces if given (as [`check_query`]
    /// returns it).
    pub(crate) fn new(
        layout: &'a Layout,
        sub: Option<&'a Subdivision>,
        point: ShadingPoint,
        opts: &'a Options,
        occluders: Occluders<'a>,
        ws: &'a mut Workspace,
    ) -> Self {
        let out_layout = layout;
        let layout = sub.map_or(layout, |s| &s.layout);
        let (faces, out_faces) = (layout.face_count(), out_layout.face_count());
        let n = faces * point.hemispheres();
        let frame = Frame::new(point.position, point.axis, opts.seed, opts.rotate_frame);
        for buf in [&mut ws.vis, &mut ws.cov, &mut ws.tri_cov] {
            buf.clear();
            buf.resize(n, 0.0);
        }
        let fine_cones = sub.is_some() && opts.fine_cones;
        ws.tau.clear();
        ws.tau.resize(
            if fine_cones { faces } else { out_faces } * point.hemispheres(),
            0.0,
        );
        ws.counted.clear();
        ws.mesh_slot.clear();
        ws.touched.clear();
        ws.enclosing.clear();
        let angle = |f: usize| (std::f32::consts::TAU / f as f32).sqrt();
        Query {
            layout,
            out_layout,
            sub,
            opts,
            point,
            frame,
            occluders,
            ws,
            faces,
            out_faces,
            face_angle: angle(faces),
            out_face_angle: angle(out_faces),
            fine_cones,
            enclosure: 1.0,
            clip_radius: opts
                .max_distance
                .min(opts.density_beyond.unwrap_or(f32::INFINITY)),
            stats: Stats::default(),
        }
    }

    fn hemispheres(&self) -> usize {
        self.point.hemispheres()
    }

    fn solid_angle(&self, face: usize) -> f32 {
        self.layout.faces()[split_face(face, self.faces).1].solid_angle
    }

    /// Local coordinates of a world point, relative to the shading point.
    #[inline]
    pub(crate) fn local(&self, p: Vec3) -> Vec3 {
        self.frame.to_local(p - self.point.position)
    }

    /// Whether the point is a surface point (one hemisphere; what lies below is dropped).
    pub(crate) fn is_surface(&self) -> bool {
        self.point.kind == PointKind::Surface
    }

    /// Clip segments to this distance from now on (where the far field takes over).
    pub(crate) fn set_clip_radius(&mut self, r: f32) {
        self.clip_radius = r;
    }

    /// The strand the point lies on.
    pub(crate) fn own_strand(&self) -> Option<u32> {
        match self.point.kind {
            PointKind::Strand { strand } => strand,
            PointKind::Surface => None,
        }
    }

    /// Add an opaque triangle. `mesh` names it within its scene, with its neighbours across
    /// its three edges ([`crate::Scene`]'s adjacency): edges it shares with another triangle of
    /// this query then cancel and are not integrated. Without it every edge is integrated.
    /// `back`: the point lies behind the closed mesh the triangle belongs to
    /// ([`crate::enclosure`]), whose back faces then count instead of its front faces.
    pub(crate) fn triangle(&mut self, tri: &Triangle, mesh: Option<(u32, &[u32; 3])>, back: bool) {
        // Culled in world space first: most triangles of a closed mesh face away.
        let [wa, wb, wc] = tri.v.map(|v| v - self.point.position);
        let n = (wb - wa).cross(wc - wa);
        // A triangle without area hides nothing (and its closest point would be 0 / 0).
        if !(n.length_squared() > 0.0) {
            return;
        }
        let facing = n.dot(wa);
        if !tri.two_sided && (if back { facing <= 0.0 } else { facing >= 0.0 }) {
            return; // the point sees the side that does not count
        }
        if self.opts.max_distance.is_finite()
            && !(triangle_distance(wa, wb, wc) <= self.opts.max_distance)
        {
            return;
        }
        self.stats.triangles += 1;
        let (id, neighbours) = mesh.map_or((NONE, [NONE; 3]), |(id, nb)| (id, *nb));
        if id != NONE {
            *self.ws.mesh_slot.entry(id) = self.ws.counted.len() as u32;
        }
        self.ws.counted.push(Counted {
            corners: [wa, wb, wc].map(|v| self.frame.to_local(v)),
            // `facing` is the triple product `a · (b × c)` of the corners seen from the point,
            // which a rotation keeps: positive exactly when they run counter-clockwise.
            ccw: facing > 0.0,
            neighbours,
        });
    }

    /// Whether edge `k` of counted triangle `t` cancels against the same edge of a
    /// neighbouring triangle this query counts: both traverse it in opposite directions on the
    /// tangent plane. Both clip the edge at the horizon alike, so it cancels in every
    /// hemisphere. The test is symmetric, so each of the two skips the edge or neither does.
    fn cancels(&self, t: &Counted, k: usize) -> bool {
        let nb = t.neighbours[k];
        if nb == NONE {
            return false;
        }
        let (other, reversed) = (nb >> 1, nb & 1 == 1);
        let Some(j) = self.ws.mesh_slot.get(other) else {
            return false;
        };
        // The edge runs the opposite way in the neighbour's corner order exactly when the
        // mesh's winding is consistent across it; turned once more by each one's orientation.
        (self.ws.counted[j as usize].ccw == t.ccw) == reversed
    }

    /// Close the triangle pass: integrate the outline of the counted triangles (each edge that
    /// does not cancel, clipped at the horizon in each hemisphere, and the horizon cuts) and
    /// start each face with the visibility they leave it.
    pub(crate) fn begin_strands(&mut self) {
        if self.ws.counted.is_empty() {
            self.ws.vis.fill(1.0);
            return;
        }
        let layout = self.layout;
        let mut cov = std::mem::take(&mut self.ws.edge_cov);
        cov.reset(layout, self.hemispheres());
        for i in 0..self.ws.counted.len() {
            let t = self.ws.counted[i];
            let sign = if t.ccw { 1.0 } else { -1.0 };
            let skip: [bool; 3] = std::array::from_fn(|k| self.cancels(&t, k));
            // Inside the outline (every edge cancels) and well clear of the horizon: nothing
            // to integrate, as the clip would find (twice its margin, so rounding cannot
            // matter).
            let clear = |v: Vec3| v.z > 0.0 && v.z * v.z > 4e-10 * v.length_squared();
            if skip == [true; 3] && t.corners.iter().all(|&v| clear(v)) {
                continue;
            }
            for hemi in 0..self.hemispheres() {
                let corners = if hemi == 0 {
                    t.corners
                } else {
                    t.corners.map(flip)
                };
                let c = clip_above_triangle(corners);
                for e in 0..c.count {
                    let k = c.edge_of[e];
                    if k != CLIP_EDGE && skip[k as usize] {
                        continue;
                    }
                    let next = if e + 1 == c.count { 0 } else { e + 1 };
                    cov.edge(layout, hemi, c.corners[e], c.corners[next], sign);
                }
            }
        }
        let faces = layout.faces();
        let per = self.faces;
        let tri_cov = &mut self.ws.tri_cov;
        cov.finish(layout, &mut |f, omega| {
            let t = omega / faces[split_face(f, per).1].solid_angle as f64;
            // Rounding leaves a face the outline misses, or fills, a few ulps off 0 or 1.
            tri_cov[f] = if t < COVER_SNAP {
                0.0
            } else if t > 1.0 - COVER_SNAP && t < 1.0 {
                1.0
            } else {
                t as f32
            };
        });
        self.ws.edge_cov = cov;
        for (v, &t) in self.ws.vis.iter_mut().zip(&self.ws.tri_cov) {
            *v = (1.0 - t).max(0.0);
        }
    }

    /// The least local depth below `z_max` at which the direction of tangent-plane point `m`
    /// in hemisphere `hemi` meets a counted triangle, or `z_max` if none does; with `any`, 0
    /// for any hit. A few counted triangles are tested directly, more through the scene's
    /// hierarchy ([`Occluders::first_hit`]).
    fn first_hit(&mut self, hemi: usize, m: Vec2, z_max: f32, any: bool) -> f32 {
        let d = Vec3::new(m.x, m.y, 1.0);
        if self.ws.counted.len() > DIRECT_RAYS {
            let d = self.frame.to_world(d, hemi);
            let mut stack = std::mem::take(&mut self.ws.ray_stack);
            let t = self
                .occluders
                .first_hit(self.point.position, d, z_max, any, &mut stack);
            self.ws.ray_stack = stack;
            return t;
        }
        let d = if hemi == 0 { d } else { flip(d) };
        let mut best = z_max;
        for t in &self.ws.counted {
            match ray_triangle(Vec3A::ZERO, d.into(), t.corners.map(Vec3A::from)) {
                Some((z, _)) if z > 0.0 && z < best => {
                    if any {
                        return 0.0;
                    }
                    best = z;
                }
                _ => {}
            }
        }
        best
    }

    /// Whether strand coverage at tangent-plane point `m`, depth `z`, in `face` lies behind an
    /// opaque triangle (asked only where the triangles cover the face in part).
    fn hidden(&mut self, face: usize, m: Vec2, z: f32) -> bool {
        self.first_hit(split_face(face, self.faces).0, m, z, true) < z
    }

    /// §3's strand subsampling: the weight of a kept strand, or `None` if it is left out.
    fn strand_weight(&self, strand: u32) -> Option<f32> {
        let p = self.opts.strand_fraction;
        if p >= 1.0 {
            Some(1.0)
        } else {
            (unit_float(hash2(self.opts.seed ^ SALT_SUBSAMPLE, strand)) < p).then(|| 1.0 / p)
        }
    }

    /// Offer a segment that may hold the point inside its capsule, before any segment is
    /// added. A point inside another strand (strands of real hair cross and clump) sees that
    /// strand's wall in every direction, once, as a ray leaving it does: every face is dimmed
    /// by its opacity, and the strand's segments are not projected (from inside, the nearby
    /// tube would fill about half the sphere, and only as far as the faces resolve it). The
    /// calibrated model only. (The far fields, made once per scene, still hold the strand's
    /// distant part.)
    pub(crate) fn enclosing(&mut self, seg: &Segment, strand: u32) {
        if self.opts.model != Model::Calibrated
            || self.own_strand() == Some(strand)
            || !(distance_sq_to_segment(self.point.position, seg.p0, seg.p1)
                < 0.25 * seg.width * seg.width)
            || self.ws.enclosing.contains(&strand)
        {
            return;
        }
        if let Some(weight) = self.strand_weight(strand) {
            self.ws.enclosing.push(strand);
            self.enclosure *= (1.0 - seg.opacity).max(0.0).powf(weight);
        }
    }

    /// Add one strand segment. `strand` is its strand id, `id` a stable id of the segment
    /// itself (for the hashed selections), `ends` says which of its ends are strand ends
    /// ([`END_P0`], [`END_P1`]), whose round caps are seen too.
    pub(crate) fn segment(&mut self, seg: &Segment, strand: u32, id: u32, ends: u8) {
        if self.own_strand() == Some(strand) || self.ws.enclosing.contains(&strand) {
            return;
        }
        let opts = self.opts;
        let Some(mut weight) = self.strand_weight(strand) else {
            return;
        };
        let (mut a, mut b) = (self.local(seg.p0), self.local(seg.p1));
        let (end0, end1) = (a, b);
        if self.clip_radius.is_finite() {
            match clip_to_sphere(a, b, self.clip_radius) {
                Some((ca, cb)) => (a, b) = (ca, cb),
                None => return,
            }
        }
        if let Some(r) = opts.distance_selection {
            let d = ((a + b) * 0.5).length();
            let keep = (r / d).min(1.0);
            if keep < 1.0 {
                if unit_float(hash2(opts.seed ^ SALT_DISTANCE, id)) >= keep {
                    return;
                }
                weight /= keep;
            }
        }
        let axis = b - a;
        let len = axis.length();
        // A segment whose length overflows f32 (coordinates beyond ~1e19) has no direction to
        // project; it is skipped, as the density grid skips it.
        if !(len > 0.0 && len.is_finite()) {
            return;
        }
        if self.is_surface() && a.z <= 0.0 && b.z <= 0.0 {
            return;
        }
        self.stats.segments += 1;
        let dir = axis / len;
        let foot = a - dir * a.dot(dir);
        let h = foot.length();
        // Angular width of the tube: w/h for a thin one, saturating at π when the point touches it.
        let width = if h > 0.0 {
            2.0 * (seg.width / (2.0 * h)).min(1.0).asin()
        } else {
            std::f32::consts::PI
        };
        // One sub-line per half face of width (a quarter gave the same errors against Embree
        // to 0.0001, at 10% more instructions per point). One per face left the AO against
        // Embree as it was (600 points, F = 256, built-in and straight.hair) for 10% fewer
        // instructions, but moved coverage between neighbouring faces: the per-face error on
        // strand points' clear faces at F = 64 rose from 0.0068 to 0.0082
        // (`tests/reference_embree.rs`, bound 0.008), and the same at three quarters; at
        // F = 256 from 0.0096 to 0.0174 (bound 0.013).
        let sublines = if opts.coverage == CoverageRule::Exact && opts.model == Model::Calibrated {
            ((width / (SUBLINE_SPACING * self.face_angle)).ceil() as usize).clamp(1, MAX_SUBLINES)
        } else {
            1
        };
        let mut omega_all = 0.0;
        if sublines == 1 {
            omega_all += self.line(a, b, dir, width);
        } else {
            let side = if h > 0.0 {
                dir.cross(foot) / h
            } else {
                dir.any_orthonormal_vector()
            };
            let w = width / sublines as f32;
            for j in 0..sublines {
                let angle = width * ((j as f32 + 0.5) / sublines as f32 - 0.5);
                let offset = side * (h * angle.tan());
                omega_all += self.line(a + offset, b + offset, dir, w);
            }
        }
        for (flag, e, out) in [(END_P0, end0, -dir), (END_P1, end1, dir)] {
            if ends & flag != 0 && e.length() <= self.clip_radius {
                omega_all += self.cap(e, out, seg.width);
            }
        }
        self.apply_segment(seg, len, (a + b).length() * 0.5, omega_all, weight);
    }

    /// Project one line of angular width `width` into every hemisphere the point sees,
    /// accumulating each face's covered solid angle in `cov`. Returns the solid angle it
    /// subtends above the horizon(s), hidden parts included.
    fn line(&mut self, a: Vec3, b: Vec3, dir: Vec3, width: f32) -> f32 {
        let mut total = 0.0;
        for hemi in 0..self.hemispheres() {
            let (a, b, dir) = if hemi == 0 {
                (a, b, dir)
            } else {
                (flip(a), flip(b), flip(dir))
            };
            let Some((ca, cb)) = clip_above(a, b) else {
                continue;
            };
            let (pa, pb) = (project(ca), project(cb));
            let base = hemi * self.faces;
            let hide = self.opts.occluders_hide_strands && !self.ws.counted.is_empty();
            let e = pb - pa;
            let e2 = e.length_squared();
            let (iza, izb) = (1.0 / ca.z, 1.0 / cb.z);
            let layout = self.layout;
            let dir64 = dir.as_dvec3();
            // sin ψ = (direction to the point) · (segment direction), in double precision: for a
            // segment seen nearly end-on, sin ψ is close to ±1 along its whole length and the
            // pieces' differences would lose most of their digits in single precision.
            let sin_psi = |q: Vec2| {
                let q = glam::DVec3::new(q.x as f64, q.y as f64, 1.0);
                q.dot(dir64) / q.length()
            };
            walk_segment(layout, pa, pb, &mut |face, x, y| {
                let omega = width * (sin_psi(y) - sin_psi(x)).abs() as f32;
                total += omega;
                let f = base + face;
                // Faces the triangles block need nothing more. (The triangles' coverage, not the
                // running visibility: that also holds earlier segments, and testing it would
                // make even coverage depend on the order the segments come in.)
                if self.ws.tri_cov[f] >= 1.0 {
                    return;
                }
                if hide && self.ws.tri_cov[f] > 0.0 {
                    let m = (x + y) * 0.5;
                    let s = if e2 > 0.0 { (m - pa).dot(e) / e2 } else { 0.0 };
                    let z = 1.0 / (iza + (izb - iza) * s.clamp(0.0, 1.0));
                    if self.hidden(f, m, z) {
                        return;
                    }
                }
                if self.ws.cov[f] == 0.0 {
                    self.ws.touched.push(f as u32);
                }
                self.ws.cov[f] += omega;
            });
        }
        total
    }

    /// The round cap at a strand end `e` (local), whose outward axis is `out` (unit). A strand
    /// is a chain of capsules, like Embree's round linear curves: its outline is the
    /// thin-cylinder band plus the end caps, each a hemisphere of diameter `w`. A cap seen from
    /// the side shows the half of its disc that sticks out of the band; seen end-on from
    /// outside it shows its whole disc (a strand seen end-on is nothing else: the band's `sin ψ`
    /// term vanishes), and from inside the strand nothing. So a cap adds the sphere's solid
    /// angle `2π (1 - sqrt(1 - (w / 2ρ)²))` times `(1 + cos)/2` of the angle between its outward
    /// axis and the direction to the point, in the face containing it.
    fn cap(&mut self, e: Vec3, out: Vec3, width: f32) -> f32 {
        let rho = e.length();
        let s = (0.5 * width / rho).min(1.0);
        let sphere = std::f32::consts::TAU * s * s / (1.0 + (1.0 - s * s).sqrt());
        let omega = sphere * 0.5 * (1.0 - out.dot(e) / rho);
        self.splat(e, s.asin(), omega, Splat::Segment);
        omega
    }

    /// Spread the solid angle `omega` of a disc of angular radius `radius` centred on local
    /// direction `center` over the faces under it: one sample when the disc is much smaller
    /// than a face, else a sunflower pattern of samples across it, each carrying an equal share
    /// (a segment's per-face `min(1, f)` then sees how much of each face it fills).
    fn splat(&mut self, center: Vec3, radius: f32, omega: f32, into: Splat) {
        let dist = center.length();
        let dir = center / dist;
        // One sample for a disc well inside a face. Otherwise, for a segment's cap, about eight
        // samples per face it covers, so that the per-face `min(1, f)` does not clip a lumpy
        // sampling; a density adds without clipping and needs only its spread, two per face.
        let area = std::f32::consts::PI * radius * radius / (self.face_angle * self.face_angle);
        let per_face = if matches!(into, Splat::Segment) {
            8.0
        } else {
            2.0
        };
        let n = if area < 0.25 {
            1
        } else {
            ((per_face * area).ceil() as usize).clamp(2, 256)
        };
        let (u, w) = if n > 1 {
            let u = dir.any_orthonormal_vector();
            (u, dir.cross(u))
        } else {
            (Vec3::ZERO, Vec3::ZERO)
        };
        let share = omega / n as f32;
        let spread = radius.min(1.5).tan();
        // Sunflower: sample k at radius sqrt((k + 1/2) / n), turned by the golden angle each
        // step (kept as a rotating unit vector rather than a sincos per sample).
        let (gs, gc) = 2.399_963f32.sin_cos();
        let (mut cs, mut sn) = (1.0f32, 0.0f32);
        for k in 0..n {
            let s = if n == 1 {
                dir
            } else {
                let r = spread * ((k as f32 + 0.5) / n as f32).sqrt();
                let v = (dir + (u * cs + w * sn) * r).normalize();
                (cs, sn) = (cs * gc - sn * gs, cs * gs + sn * gc);
                v
            };
            let (s, hemi) = if s.z > 0.0 {
                (s, 0)
            } else if !self.is_surface() && s.z < 0.0 {
                (flip(s), 1)
            } else {
                continue;
            };
            let m = project(s);
            let f = hemi * self.faces + self.layout.face_at_plane(m.x, m.y);
            // Faces the triangles block need nothing more (as in `line`).
            if self.ws.tri_cov[f] >= 1.0 {
                continue;
            }
            if self.opts.occluders_hide_strands
                && self.ws.tri_cov[f] > 0.0
                && self.hidden(f, m, dist * s.z)
            {
                continue;
            }
            match into {
                Splat::Segment => {
                    if self.ws.cov[f] == 0.0 {
                        self.ws.touched.push(f as u32);
                    }
                    self.ws.cov[f] += share;
                }
                Splat::Density => {
                    let (hemi, i) = split_face(f, self.faces);
                    match self.sub.filter(|_| !self.fine_cones) {
                        None => self.ws.tau[f] += share / self.solid_angle(f),
                        Some(sub) => {
                            let c = sub.parent[i] as usize;
                            let omega = self.out_layout.faces()[c].solid_angle;
                            self.ws.tau[hemi * self.out_faces + c] += share / omega;
                        }
                    }
                }
                Splat::Paper(dv) => self.ws.vis[f] -= dv / n as f32,
            }
        }
    }

    /// Turn the coverage accumulated for one segment into visibility, and reset it.
    fn apply_segment(&mut self, seg: &Segment, len: f32, dist: f32, omega_all: f32, weight: f32) {
        let n = self.ws.touched.len();
        if n == 0 {
            return;
        }
        let even = self.opts.coverage == CoverageRule::Even;
        let visible: f32 = if even {
            self.ws
                .touched
                .iter()
                .map(|&f| self.ws.cov[f as usize])
                .sum()
        } else {
            0.0
        };
        // The paper's `s / d` for the whole segment, in f64 and capped: for a long segment seen
        // from close by it may pass f32's range, and an infinite `dv` times a zero share is NaN.
        let dv = match self.opts.model {
            Model::Paper { strength } => {
                (strength as f64 * seg.opacity as f64 * seg.width as f64 * len as f64
                    / dist.max(1e-30) as f64)
                    .min(f32::MAX as f64) as f32
            }
            Model::Calibrated => 0.0,
        };
        for i in 0..n {
            let f = self.ws.touched[i] as usize;
            let cov = if even {
                visible / n as f32
            } else {
                self.ws.cov[f]
            };
            self.ws.cov[f] = 0.0;
            match self.opts.model {
                Model::Calibrated => {
                    let frac = cov * weight / self.solid_angle(f);
                    self.ws.vis[f] *= 1.0 - seg.opacity * frac.min(1.0);
                }
                Model::Paper { .. } => {
                    if omega_all > 0.0 {
                        let share = cov / omega_all;
                        self.ws.vis[f] -= dv * share * weight;
                    }
                }
            }
        }
        self.ws.touched.clear();
    }

    /// Add a far-field cluster: `sigma = Σ α w L` of its segments, `tensor` the `sigma`-weighted
    /// mean of `d dᵀ` over their unit directions (xx, yy, zz, xy, xz, yz), seen at its centre
    /// with bounding radius `radius`.
    pub(crate) fn cluster(&mut self, center: Vec3, radius: f32, sigma: f32, tensor: &[f32; 6]) {
        let c = self.local(center);
        let dist = c.length();
        if !(dist > 0.0) {
            return;
        }
        self.stats.clusters += 1;
        let v = (center - self.point.position) / dist;
        let sin_gamma = crate::math::mean_sin(tensor, v);
        let omega = sigma * sin_gamma / (dist * dist);
        // Spread over the cluster's disc (0.6 of its bounding radius: most of its mass).
        let into = match self.opts.model {
            Model::Calibrated => Splat::Density,
            Model::Paper { strength } => Splat::Paper(strength * sigma / dist),
        };
        self.splat(c, (0.6 * radius / dist).atan(), omega, into);
    }

    /// The far field from a density grid: every face not yet blocked is traced as a cone from
    /// distance `from` to the AO radius (or to the first triangle along its centre), and its
    /// optical depth added.
    pub(crate) fn density(&mut self, grid: &crate::density::DensityGrid, from: f32) {
        let x = self.point.position;
        let reach = self.opts.max_distance.min(grid.max_extent_from(x));
        let mut schedule = std::mem::take(&mut self.ws.cone);
        let (cone_layout, cone_sub, angle) = if self.fine_cones {
            (self.layout, None, self.face_angle)
        } else {
            (self.out_layout, self.sub, self.out_face_angle)
        };
        grid.cone_schedule(x, from, reach, angle, CONE_STEP, &mut schedule);
        // Faces are traced `LANES` at a time (see `optical_depths`); a last group short of
        // that is padded with lanes that add nothing.
        let mut lanes = Lanes::default();
        let per_hemi = cone_layout.face_count();
        for hemi in 0..self.hemispheres() {
            for (i, face) in cone_layout.faces().iter().enumerate() {
                let f = hemi * per_hemi + i;
                // The face's near-field visibility and triangle coverage: its sub-faces' means.
                let (vis, tri_cov) = match cone_sub {
                    None => (self.ws.vis[f], self.ws.tri_cov[f]),
                    Some(sub) => {
                        let base = hemi * self.faces;
                        let kids = sub.children_of(i);
                        let (mut v, mut t) = (0.0, 0.0);
                        for &c in kids {
                            v += self.ws.vis[base + c as usize];
                            t += self.ws.tri_cov[base + c as usize];
                        }
                        (v / kids.len() as f32, t)
                    }
                };
                // A face the near field leaves almost dark has little left to lose: at most
                // CONE_SKIP of its solid angle (a tenth of the cones of the built-in scene).
                if vis < CONE_SKIP {
                    continue;
                }
                let mut to = self.opts.max_distance;
                if tri_cov > 0.0 {
                    let m = project(face.direction);
                    to = to.min(self.occluder_distance(hemi, m));
                }
                let v = self.frame.to_world(face.direction, hemi);
                // Each face samples its steps in a quarter of their length of its own, hashed
                // from its index (the frame's hashed turn already varies which direction a
                // face index takes), so that the cones' voxel aliasing does not add up.
                let at = ((hash2(self.opts.seed ^ SALT_CONE, f as u32) & 3) as f32 + 0.5) * 0.25;
                lanes.push(f, v, to, at);
                self.stats.cones += 1;
                if lanes.n == LANES {
                    lanes.trace(grid, x, &schedule, &mut self.ws.tau);
                }
            }
        }
        if lanes.n > 0 {
            lanes.trace(grid, x, &schedule, &mut self.ws.tau);
        }
        self.ws.cone = schedule;
    }

    /// Distance along the direction of tangent-plane point `m` in hemisphere `hemi` to the
    /// nearest counted triangle (infinity if none).
    fn occluder_distance(&mut self, hemi: usize, m: Vec2) -> f32 {
        self.first_hit(hemi, m, f32::INFINITY, false) * Vec3::new(m.x, m.y, 1.0).length()
    }

    /// Finish: write the per-face visibility into `out` (`F` values per hemisphere).
    /// With a subdivision, each face's value is the mean of its sub-faces' near-field
    /// visibility, times the far field's transmittance.
    pub(crate) fn finish(self, out: &mut [f32]) -> Stats {
        let ws = &*self.ws;
        let through = |v: f32, t: f32| if t > 0.0 { v * (-t).exp() } else { v };
        let value = |f: usize| -> f32 {
            let Some(sub) = self.sub else {
                return through(ws.vis[f], ws.tau[f]);
            };
            let (hemi, i) = split_face(f, self.out_faces);
            let kids = sub.children_of(i);
            let fine = kids.iter().map(|&c| hemi * self.faces + c as usize);
            let mean = |sum: f32| sum / kids.len() as f32;
            if self.fine_cones {
                mean(
                    fine.map(|c| through(ws.vis[c].clamp(0.0, 1.0), ws.tau[c]))
                        .sum(),
                )
            } else {
                through(
                    mean(fine.map(|c| ws.vis[c].clamp(0.0, 1.0)).sum()),
                    ws.tau[f],
                )
            }
        };
        for (f, o) in out.iter_mut().enumerate() {
            let v = value(f) * self.enclosure;
            debug_assert!(!v.is_nan(), "NaN visibility");
            // A NaN (which no input should produce) comes out 0, never NaN.
            *o = if v.is_nan() { 0.0 } else { v.clamp(0.0, 1.0) };
        }
        self.stats
    }
}

/// The hemisphere and the face within it of index `f` (`per` faces a hemisphere, at most two
/// hemispheres), without the integer division of `f / per` and `f % per`.
#[inline]
fn split_face(f: usize, per: usize) -> (usize, usize) {
    debug_assert!(f < 2 * per);
    if f >= per {
        (1, f - per)
    } else {
        (0, f)
    }
}

/// Faces waiting to be traced together through the density grid.
#[derive(Default)]
struct Lanes {
    face: [usize; LANES],
    dir: [Vec3; LANES],
    to: [f32; LANES],
    /// Where in each step the lane samples (see `DensityGrid::optical_depths`).
    at: [f32; LANES],
    n: usize,
}

impl Lanes {
    fn push(&mut self, face: usize, dir: Vec3, to: f32, at: f32) {
        let n = self.n;
        (self.face[n], self.dir[n], self.to[n], self.at[n]) = (face, dir, to, at);
        self.n += 1;
    }

    /// Trace the faces held (padding the lanes past `n` with copies of the first that stop at
    /// 0) and add their optical depths to `tau`.
    fn trace(
        &mut self,
        grid: &crate::density::DensityGrid,
        x: Vec3,
        schedule: &crate::density::ConeSchedule,
        tau: &mut [f32],
    ) {
        for i in self.n..LANES {
            (self.dir[i], self.to[i]) = (self.dir[0], 0.0);
        }
        let depth = grid.optical_depths(x, self.dir, self.to, self.at, schedule);
        for (&f, d) in self.face.iter().zip(depth).take(self.n) {
            tau[f] += d;
        }
        self.n = 0;
    }
}

/// A local triangle clipped to just above the horizon: at most four corners, and for each edge
/// (corner `i` to `i + 1`) the triangle edge it lies on (`0..3`, edge `k` running from corner
/// `k` to `k + 1`), or [`CLIP_EDGE`] for the cut along the horizon.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Clipped {
    pub corners: [Vec3; Polygon::MAX],
    pub edge_of: [u8; Polygon::MAX],
    pub count: usize,
}

/// [`Clipped::edge_of`] for the edge along the horizon.
pub(crate) const CLIP_EDGE: u8 = 3;

/// Clip a local triangle to the directions at least `HORIZON_EPSILON` (in elevation, roughly)
/// above the horizon. Whether a corner is kept depends on that corner alone, and where an edge
/// is cut on that edge's two corners alone (interpolated from the kept one), so two triangles
/// sharing an edge clip it identically: their contributions along it cancel exactly.
pub(crate) fn clip_above_triangle(tri: [Vec3; 3]) -> Clipped {
    let eps = crate::projection::HORIZON_EPSILON;
    let above = tri.map(|v| v.z - eps * v.length());
    let mut out = Clipped::default();
    for i in 0..3 {
        let j = (i + 1) % 3;
        let (p, q, dp, dq) = (tri[i], tri[j], above[i], above[j]);
        if dp >= 0.0 {
            out.corners[out.count] = p;
            out.edge_of[out.count] = i as u8;
            out.count += 1;
            if dq < 0.0 {
                out.corners[out.count] = p + (q - p) * (dp / (dp - dq));
                out.edge_of[out.count] = CLIP_EDGE;
                out.count += 1;
            }
        } else if dq >= 0.0 {
            out.corners[out.count] = q + (p - q) * (dq / (dq - dp));
            out.edge_of[out.count] = i as u8;
            out.count += 1;
        }
    }
    out
}

/// Clip a local triangle to just above the horizon, as a tangent-plane polygon.
pub(crate) fn clip_polygon_above(tri: [Vec3; 3]) -> Option<Polygon> {
    let c = clip_above_triangle(tri);
    Polygon::from_local(&c.corners[..c.count])
}

/// Clip a segment to the ball of radius `r` around the origin.
///
/// In f64, and from the endpoint nearer the origin: the closest point of the line is found as
/// `near + e s` with `e` the unit direction, which stays exact to a few ulps of `near` however
/// long the segment is. (The textbook discriminant `(a·d)² - |d|² (|a|² - r²)` cancels
/// catastrophically once the far end is many orders of magnitude beyond `r`, even in f64, and
/// overflows f32 past ~1.8e19.)
fn clip_to_sphere(a: Vec3, b: Vec3, r: f32) -> Option<(Vec3, Vec3)> {
    let (a64, b64) = (a.as_dvec3(), b.as_dvec3());
    let rr = r as f64 * r as f64;
    let a_nearer = a64.length_squared() <= b64.length_squared();
    let (near, far) = if a_nearer { (a64, b64) } else { (b64, a64) };
    let len = (far - near).length();
    if !(len > 0.0) {
        return (near.length_squared() <= rr).then_some((a, b));
    }
    if !len.is_finite() {
        return None;
    }
    let e = (far - near) / len;
    let s = -near.dot(e);
    let h2 = (near + e * s).length_squared();
    if !(h2 < rr) {
        return None;
    }
    let w = (rr - h2).sqrt();
    let (s0, s1) = ((s - w).max(0.0), (s + w).min(len));
    if !(s1 > s0) {
        return None;
    }
    let (p0, p1) = ((near + e * s0).as_vec3(), (near + e * s1).as_vec3());
    Some(if a_nearer { (p0, p1) } else { (p1, p0) })
}

/// The distance from the origin to triangle `abc`: the closest point's (in double precision),
/// and never less than the distance to the triangle's bounding box. With a corner far away
/// (1e9 against a triangle 3 units off) the closest point's region tests cancel even in double
/// precision and can pick a point much too near; the box bound keeps the result honest, and
/// keeps the brute force's cull the same as the prepared scene's, whose hierarchy culls by
/// boxes.
pub(crate) fn triangle_distance(a: Vec3, b: Vec3, c: Vec3) -> f32 {
    let (lo, hi) = (a.min(b).min(c), a.max(b).max(c));
    let to_box = (lo.max(Vec3::ZERO) - hi.min(Vec3::ZERO))
        .as_dvec3()
        .length();
    let closest = closest_on_triangle(a.as_dvec3(), b.as_dvec3(), c.as_dvec3()).length();
    closest.max(to_box) as f32
}

/// The point of triangle `abc` closest to the origin (Ericson, Real-Time Collision Detection 5.1.5).
fn closest_on_triangle(a: DVec3, b: DVec3, c: DVec3) -> DVec3 {
    let p = DVec3::ZERO;
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    a + ab * (vb * denom) + ac * (vc * denom)
}

/// Squared distance from `p` to the segment `ab`.
pub(crate) fn distance_sq_to_segment(p: Vec3, a: Vec3, b: Vec3) -> f32 {
    let (ab, ap) = (b - a, p - a);
    let l2 = ab.length_squared();
    let t = if l2 > 0.0 {
        (ap.dot(ab) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (ap - ab * t).length_squared()
}

/// Checks a query's point and options and that an output of `out_len` values holds its
/// result; returns the number of values (`F` per hemisphere), and the subdivision its coverage
/// is measured on ([`Options::subdivision`]).
pub(crate) fn check_query<'l>(
    layout: &'l Layout,
    point: &ShadingPoint,
    opts: &Options,
    out_len: usize,
) -> Result<(usize, Option<&'l Subdivision>), Error> {
    point.validate()?;
    opts.validate()?;
    let need = layout.face_count() * point.hemispheres();
    if out_len < need {
        return Err(Error::BufferTooSmall { need, got: out_len });
    }
    // The paper model's `δV` is a decrease per face of the layout: it is not subdivided.
    let sub = match (opts.subdivision, opts.model) {
        (1, _) | (_, Model::Paper { .. }) => None,
        (n, Model::Calibrated) => Some(layout.subdivision(n)?),
    };
    Ok((need, sub))
}

/// Per-face visibility at one point from the given segments and triangles, examining all of
/// them (no hierarchy): the reference path that a prepared [`crate::Scene`] must match.
///
/// `strands[i]` is segment `i`'s strand id (`None`: each segment is its own strand). A strand's
/// segments must be consecutive and in order: its first and last segments carry its end caps.
/// `out` receives `F` values per hemisphere (hemisphere 0 around `+axis` first).
#[allow(clippy::too_many_arguments)] // the C ABI's igloo_visibility has the same shape
pub fn visibility_brute_force(
    layout: &Layout,
    point: ShadingPoint,
    segments: &[Segment],
    strands: Option<&[u32]>,
    triangles: &[Triangle],
    opts: &Options,
    ws: &mut Workspace,
    out: &mut [f32],
) -> Result<Stats, Error> {
    let (need, sub) = check_query(layout, &point, opts, out.len())?;
    if let Some(s) = strands {
        if s.len() != segments.len() {
            return Err(Error::invalid("strand id count differs from segment count"));
        }
    }
    segments.iter().try_for_each(Segment::validate)?;
    triangles.iter().try_for_each(Triangle::validate)?;
    // As a prepared scene does: the closed mesh the point lies behind shows its back.
    let mesh = crate::enclosure::closed_meshes(triangles, &crate::scene::adjacency(triangles));
    let all = [crate::accel::Node {
        min: Vec3::splat(f32::NEG_INFINITY),
        max: Vec3::splat(f32::INFINITY),
        first: 0,
        count: triangles.len() as u32,
    }];
    let behind = crate::enclosure::behind(point.position, triangles, &mesh, &all, &mut ws.stack);
    let occluders = Occluders {
        triangles,
        nodes: &all,
        mesh: &mesh,
        behind,
        max_distance: opts.max_distance,
    };
    let mut q = Query::new(layout, sub, point, opts, occluders, ws);
    for (i, t) in triangles.iter().enumerate() {
        q.triangle(
            t,
            None,
            behind != crate::enclosure::NONE && mesh[i] == behind,
        );
    }
    q.begin_strands();
    let strand_of = |i: usize| strands.map_or(i as u32, |ids| ids[i]);
    for (i, s) in segments.iter().enumerate() {
        q.enclosing(s, strand_of(i));
    }
    for (i, s) in segments.iter().enumerate() {
        let ends = strands.map_or(END_P0 | END_P1, |ids| end_flags(ids, i));
        q.segment(s, strand_of(i), i as u32, ends);
    }
    Ok(q.finish(&mut out[..need]))
}
