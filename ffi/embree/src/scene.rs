//! [`EmbreeScene`]: geometry conversion, the transmittance rule and the estimators.

use glam::{DVec3, Vec3};
use rayon::prelude::*;

use crate::sampling::{
    cosine_hemisphere_local, point_epsilon, sample_2d, sample_strand_lobe,
    uniform_hemisphere_local, uniform_sphere_local, SEED_BINNED, SEED_STRAND_AO, SEED_SURFACE_AO,
};
use crate::sys::{FlushDenormals, Hit, Scene, SceneBuilder};
use crate::Error;

/// Strands as plain arrays (igloo's `Strands` layout): strand `s` is the polyline of the
/// next `counts[s]` entries of `points`.
#[derive(Clone, Copy, Debug, Default)]
pub struct StrandInput<'a> {
    /// Vertices of all strands, strand after strand.
    pub points: &'a [Vec3],
    /// Vertices per strand (each at least 2).
    pub counts: &'a [u32],
    /// Diameter at each vertex (finite, `>= 0`); a segment's width is the mean of its two
    /// vertices' widths.
    pub widths: &'a [f32],
    /// Opacity of each strand, in `[0, 1]`: the fraction of light one crossing removes.
    pub opacities: &'a [f32],
}

/// One ray of a batch ([`EmbreeScene::transmittance_batch`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    /// Origin.
    pub origin: Vec3,
    /// Direction (any length but zero; `t` is measured in its units).
    pub dir: Vec3,
    /// Start of the traced interval (clamped to `>= 0`).
    pub t_min: f32,
    /// End of the traced interval (may be infinite).
    pub t_max: f32,
    /// Strand whose segments are ignored (the shading point's own strand).
    pub ignore_strand: Option<u32>,
}

/// Segments shorter than this fraction of their radius are represented by a sphere (Embree's
/// round-curve intersector reports no hits on a zero-length segment).
const DEGENERATE_LENGTH: f32 = 1e-6;

/// Rays per rayon task in [`EmbreeScene::transmittance_batch`].
const BATCH_CHUNK: usize = 512;

/// Strand and triangle scene in Embree, answering transmittance queries and the reference
/// estimators. Immutable and `Sync`: share it across threads by reference.
pub struct EmbreeScene {
    scene: Scene,
    /// Geometry id of the round linear curves (`u32::MAX` if none).
    tube_geom: u32,
    /// Geometry id of the spheres standing for zero-length segments (`u32::MAX` if none).
    ball_geom: u32,
    /// Strand of each curve primitive.
    tube_strand: Vec<u32>,
    /// Segment of each curve primitive (its index among all strands' segments, strand by
    /// strand) and its unit direction.
    tube_segment: Vec<(u32, Vec3)>,
    /// Strand of each sphere.
    ball_strand: Vec<u32>,
    /// Segment of each sphere.
    ball_segment: Vec<u32>,
    /// Opacity of each strand.
    opacity: Vec<f32>,
    segment_count: usize,
    triangle_count: usize,
}

impl std::fmt::Debug for EmbreeScene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EmbreeScene")
            .field("strands", &self.opacity.len())
            .field("segments", &self.segment_count)
            .field("curve_primitives", &self.tube_strand.len())
            .field("spheres", &self.ball_strand.len())
            .field("triangles", &self.triangle_count)
            .finish()
    }
}

fn invalid(message: String) -> Error {
    Error::InvalidInput(message)
}

fn validate(strands: &StrandInput, triangles: &[[Vec3; 3]]) -> Result<(), Error> {
    let StrandInput {
        points,
        counts,
        widths,
        opacities,
    } = *strands;
    if u32::try_from(counts.len()).is_err() {
        return Err(invalid(format!(
            "{} strands: ids must fit in u32",
            counts.len()
        )));
    }
    if opacities.len() != counts.len() {
        return Err(invalid(format!(
            "{} opacities for {} strands",
            opacities.len(),
            counts.len()
        )));
    }
    if widths.len() != points.len() {
        return Err(invalid(format!(
            "{} widths for {} points",
            widths.len(),
            points.len()
        )));
    }
    if let Some(s) = counts.iter().position(|&c| c < 2) {
        return Err(invalid(format!(
            "strand {s} has {} vertices (at least 2 needed)",
            counts[s]
        )));
    }
    let total: u64 = counts.iter().map(|&c| c as u64).sum();
    if total != points.len() as u64 {
        return Err(invalid(format!(
            "strand vertex counts sum to {total}, but {} points were given",
            points.len()
        )));
    }
    if let Some(i) = points.iter().position(|p| !p.is_finite()) {
        return Err(invalid(format!("point {i} is not finite: {}", points[i])));
    }
    if let Some(i) = widths.iter().position(|w| !(w.is_finite() && *w >= 0.0)) {
        return Err(invalid(format!(
            "width {i} is {} (must be finite and >= 0)",
            widths[i]
        )));
    }
    if let Some(s) = opacities.iter().position(|o| !(0.0..=1.0).contains(o)) {
        return Err(invalid(format!(
            "opacity of strand {s} is {} (must be in [0, 1])",
            opacities[s]
        )));
    }
    if let Some(i) = triangles
        .iter()
        .position(|t| !t.iter().all(|v| v.is_finite()))
    {
        return Err(invalid(format!(
            "triangle {i} is not finite: {:?}",
            triangles[i]
        )));
    }
    Ok(())
}

/// What a ray crosses ([`EmbreeScene::crossings`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Crossing {
    /// A strand, where the ray first meets one of its capsules.
    Strand {
        /// Distance along the ray, in units of its direction.
        t: f32,
        /// The strand's index.
        strand: u32,
        /// The segment met, as an index among all strands' segments (strand by strand).
        segment: u32,
        /// The segment's unit direction (`+Y` for a zero-length segment).
        tangent: Vec3,
        /// The strand's opacity.
        opacity: f32,
    },
    /// A triangle.
    Triangle {
        /// Distance along the ray.
        t: f32,
        /// The triangle's index in the order given to [`EmbreeScene::new`].
        index: u32,
        /// Its unit geometric normal, facing the ray's origin.
        normal: Vec3,
    },
}

impl Crossing {
    /// Distance along the ray.
    pub fn t(&self) -> f32 {
        match *self {
            Crossing::Strand { t, .. } | Crossing::Triangle { t, .. } => t,
        }
    }

    /// Whether nothing passes it: a triangle or a strand of opacity 1.
    pub fn opaque(&self) -> bool {
        match *self {
            Crossing::Strand { opacity, .. } => opacity >= 1.0,
            Crossing::Triangle { .. } => true,
        }
    }
}

/// Per-ray set of distinct strand ids: 64 inline, the rest on the heap.
struct StrandSet {
    inline: [u32; 64],
    len: usize,
    overflow: Vec<u32>,
}

impl StrandSet {
    fn new() -> Self {
        StrandSet {
            inline: [0; 64],
            len: 0,
            overflow: Vec::new(),
        }
    }

    /// Adds `id`; `true` if it was not there yet.
    fn insert(&mut self, id: u32) -> bool {
        if self.inline[..self.len].contains(&id) || self.overflow.contains(&id) {
            return false;
        }
        if self.len < self.inline.len() {
            self.inline[self.len] = id;
            self.len += 1;
        } else {
            self.overflow.push(id);
        }
        true
    }
}

/// The interval of `origin + t dir` a ray is traced over: `t_min` clamped to `>= 0`, and
/// `t_max` (the interval may be empty); `None` for a ray that cannot be traced (a non-finite
/// or zero `dir`, a non-finite `origin`, a NaN bound).
fn traced_interval(origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> Option<(f32, f32)> {
    let traceable = origin.is_finite() && dir.is_finite() && dir != Vec3::ZERO;
    (traceable && !t_min.is_nan() && !t_max.is_nan()).then(|| (t_min.max(0.0), t_max))
}

impl EmbreeScene {
    /// Builds the Embree scene (BVH build on Embree's threads).
    ///
    /// Each segment `i..i+1` of a strand becomes a capsule of diameter
    /// `(widths[i] + widths[i+1]) / 2`, as in igloo and the pure-Rust tracer; triangles are
    /// opaque and block from both sides. Strands of opacity 0 and segments of width 0 are
    /// left out (they never attenuate).
    ///
    /// # Errors
    /// [`Error::InvalidInput`] for inconsistent lengths, a strand with fewer than 2 vertices,
    /// non-finite coordinates, negative or non-finite widths, or opacities outside `[0, 1]`;
    /// [`Error::Embree`] / [`Error::Unsupported`] if the library fails or lacks a feature.
    pub fn new(strands: &StrandInput, triangles: &[[Vec3; 3]]) -> Result<EmbreeScene, Error> {
        validate(strands, triangles)?;
        let mut tubes: Vec<[[f32; 4]; 2]> = Vec::new();
        let mut tube_strand = Vec::new();
        let mut balls: Vec<[f32; 4]> = Vec::new();
        let mut ball_strand = Vec::new();
        let (mut tube_segment, mut ball_segment) = (Vec::new(), Vec::new());
        let mut first = 0usize;
        for (s, (&count, &opacity)) in strands.counts.iter().zip(strands.opacities).enumerate() {
            let range = first..first + count as usize;
            first = range.end;
            if opacity <= 0.0 {
                continue;
            }
            let points = &strands.points[range.clone()];
            let widths = &strands.widths[range];
            // Every segment is a curve primitive of its own (two vertices, constant radius,
            // no neighbour flags), which Embree renders as a cylinder with a sphere at both
            // ends: exactly the capsule. Sharing vertices would give cones between differing
            // vertex widths, and neighbour flags drop a segment's begin sphere.
            for k in 0..points.len() - 1 {
                // igloo's `strands::mean_width` (this crate stays independent of igloo).
                let sum = widths[k] + widths[k + 1];
                let width = if sum.is_finite() {
                    0.5 * sum
                } else {
                    0.5 * widths[k] + 0.5 * widths[k + 1]
                };
                let r = 0.5 * width;
                if r <= 0.0 {
                    continue;
                }
                let (p0, p1) = (points[k], points[k + 1]);
                let segment = (first - points.len() + k - s) as u32;
                if p0.distance(p1) <= DEGENERATE_LENGTH * r {
                    balls.push([p0.x, p0.y, p0.z, r]);
                    ball_strand.push(s as u32);
                    ball_segment.push(segment);
                } else {
                    tubes.push([[p0.x, p0.y, p0.z, r], [p1.x, p1.y, p1.z, r]]);
                    tube_strand.push(s as u32);
                    tube_segment.push((segment, (p1 - p0).normalize_or(Vec3::Y)));
                }
            }
        }

        let mut builder = SceneBuilder::new()?;
        let mut tube_geom = u32::MAX;
        let mut ball_geom = u32::MAX;
        if !tubes.is_empty() {
            tube_geom = builder.add_round_segments(&tubes)?;
        }
        if !balls.is_empty() {
            ball_geom = builder.add_spheres(&balls)?;
        }
        if !triangles.is_empty() {
            let tris: Vec<[[f32; 3]; 3]> = triangles.iter().map(|t| t.map(|v| v.into())).collect();
            builder.add_triangles(&tris)?;
        }
        let scene = builder.commit()?;
        Ok(EmbreeScene {
            scene,
            tube_geom,
            ball_geom,
            tube_strand,
            ball_strand,
            tube_segment,
            ball_segment,
            opacity: strands.opacities.to_vec(),
            segment_count: strands.counts.iter().map(|&c| c as usize - 1).sum(),
            triangle_count: triangles.len(),
        })
    }

    /// Number of strands given to [`EmbreeScene::new`].
    pub fn strand_count(&self) -> usize {
        self.opacity.len()
    }

    /// Number of strand segments given to [`EmbreeScene::new`].
    pub fn segment_count(&self) -> usize {
        self.segment_count
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.triangle_count
    }

    /// Transmittance without the FTZ/DAZ guard (callers hold one).
    fn trace(&self, origin: Vec3, dir: Vec3, t_min: f32, t_max: f32, ignore: Option<u32>) -> f32 {
        let Some((t_min, t_max)) = traced_interval(origin, dir, t_min, t_max) else {
            return f32::NAN;
        };
        if t_max <= t_min {
            return 1.0;
        }
        let mut seen = StrandSet::new();
        let mut transmittance = 1.0f64;
        let mut filter = |hit: Hit| -> bool {
            let strand = if hit.geom_id == self.tube_geom {
                self.tube_strand[hit.prim_id as usize]
            } else if hit.geom_id == self.ball_geom {
                self.ball_strand[hit.prim_id as usize]
            } else {
                return true; // a triangle: opaque
            };
            if Some(strand) == ignore {
                return false;
            }
            let opacity = self.opacity[strand as usize];
            if opacity >= 1.0 {
                return true;
            }
            // Each crossing is reported up to twice per primitive (entry and exit) and a
            // strand by several primitives at joints: count every strand once.
            if seen.insert(strand) {
                transmittance *= 1.0 - opacity as f64;
            }
            false
        };
        let occluded = self
            .scene
            .occluded(origin.into(), dir.into(), t_min, t_max, &mut filter);
        if occluded {
            0.0
        } else {
            transmittance as f32
        }
    }

    /// Transmittance along `origin + t dir` for `t_min < t < t_max`: 0 if a triangle or an
    /// opaque strand is hit, otherwise the product of `1 - opacity` over the distinct strands
    /// hit, skipping `ignore_strand`. A strand is hit when the interval crosses the surface
    /// of one of its capsules, so a ray starting inside a capsule counts it if it leaves
    /// before `t_max`.
    ///
    /// `t_min` is clamped to `>= 0`; an empty interval gives 1; a non-finite or zero `dir`,
    /// a non-finite `origin` or a NaN bound gives NaN.
    pub fn transmittance(
        &self,
        origin: Vec3,
        dir: Vec3,
        t_min: f32,
        t_max: f32,
        ignore_strand: Option<u32>,
    ) -> f32 {
        let _ftz = FlushDenormals::new();
        self.trace(origin, dir, t_min, t_max, ignore_strand)
    }

    /// [`EmbreeScene::transmittance`] of every ray, in parallel on the current rayon pool;
    /// `out[i]` is ray `i`'s.
    ///
    /// # Panics
    /// If `out.len() != rays.len()`.
    pub fn transmittance_batch(&self, rays: &[Ray], out: &mut [f32]) {
        assert_eq!(rays.len(), out.len(), "one output per ray");
        rays.par_chunks(BATCH_CHUNK)
            .zip(out.par_chunks_mut(BATCH_CHUNK))
            .for_each(|(rays, out)| {
                let _ftz = FlushDenormals::new();
                for (ray, t) in rays.iter().zip(out) {
                    *t = self.trace(ray.origin, ray.dir, ray.t_min, ray.t_max, ray.ignore_strand);
                }
            });
    }

    // The estimators below repeat the pure-Rust tracer's (`examples/render/trace.rs`) on
    // purpose, as `sampling` repeats its samplers: the two references share no code.

    /// Cosine-weighted ambient occlusion at a surface point `p` with normal `n`: estimates
    /// `(1/pi) * integral V(w) cos(w, n) dw` with `rays` cosine-distributed rays, `V` the
    /// transmittance to infinity from `t > point_epsilon(p)`. Same rays as the pure-Rust
    /// tracer's `surface_ao` with `t_max = inf`. NaN if `rays == 0`.
    pub fn surface_ao(&self, p: Vec3, n: Vec3, rays: u32, point_index: u32) -> f32 {
        if rays == 0 {
            return f32::NAN;
        }
        let _ftz = FlushDenormals::new();
        let n = n.normalize();
        let (b1, b2) = n.any_orthonormal_pair();
        let t_min = point_epsilon(p);
        let mut sum = 0.0f64;
        for i in 0..rays {
            let l = cosine_hemisphere_local(sample_2d(point_index, i, SEED_SURFACE_AO));
            let d = (b1 * l.x + b2 * l.y + n * l.z).normalize();
            sum += self.trace(p, d, t_min, f32::INFINITY, None) as f64;
        }
        (sum / rays as f64) as f32
    }

    /// Ambient occlusion at a strand point `p` with tangent `tangent`:
    /// `(1/pi^2) * integral V(w) sin(w, tangent) dw` over the full sphere, with directions
    /// drawn exactly from the `sin` lobe, so it is the mean transmittance. The point's own
    /// strand (`ignore_strand`) does not shadow it. Same rays as the pure-Rust tracer's
    /// `strand_ao` with `t_max = inf`. NaN if `rays == 0`.
    pub fn strand_ao(
        &self,
        p: Vec3,
        tangent: Vec3,
        rays: u32,
        point_index: u32,
        ignore_strand: Option<u32>,
    ) -> f32 {
        if rays == 0 {
            return f32::NAN;
        }
        let _ftz = FlushDenormals::new();
        let t_min = point_epsilon(p);
        let mut sum = 0.0f64;
        for i in 0..rays {
            let d = sample_strand_lobe(tangent, sample_2d(point_index, i, SEED_STRAND_AO));
            sum += self.trace(p, d, t_min, f32::INFINITY, ignore_strand) as f64;
        }
        (sum / rays as f64) as f32
    }

    /// Per-bin mean transmittance: `rays` uniform directions over the hemisphere around
    /// `axis` (the full sphere if `both_hemispheres`), each binned by `face_of`; `NaN` for a
    /// bin no direction fell in. Same rays as the pure-Rust tracer's `binned_visibility`
    /// with `t_max = inf`.
    ///
    /// # Panics
    /// If `face_of` returns an index `>= face_count`.
    #[allow(clippy::too_many_arguments)]
    pub fn binned_visibility(
        &self,
        p: Vec3,
        axis: Vec3,
        both_hemispheres: bool,
        rays: u32,
        point_index: u32,
        ignore_strand: Option<u32>,
        face_of: &dyn Fn(Vec3) -> usize,
        face_count: usize,
    ) -> Vec<f32> {
        let _ftz = FlushDenormals::new();
        let axis = axis.normalize();
        let (b1, b2) = axis.any_orthonormal_pair();
        let t_min = point_epsilon(p);
        let mut sum = vec![0.0f64; face_count];
        let mut count = vec![0u32; face_count];
        for i in 0..rays {
            let u = sample_2d(point_index, i, SEED_BINNED);
            let l = if both_hemispheres {
                uniform_sphere_local(u)
            } else {
                uniform_hemisphere_local(u)
            };
            let d = (b1 * l.x + b2 * l.y + axis * l.z).normalize();
            let face = face_of(d);
            assert!(
                face < face_count,
                "face_of returned {face}, face_count is {face_count}"
            );
            sum[face] += self.trace(p, d, t_min, f32::INFINITY, ignore_strand) as f64;
            count[face] += 1;
        }
        sum.iter()
            .zip(&count)
            .map(|(&s, &c)| {
                if c == 0 {
                    f32::NAN
                } else {
                    (s / c as f64) as f32
                }
            })
            .collect()
    }

    /// What `origin + t dir` crosses for `t_min < t < t_max`, nearest first, into `out`
    /// (cleared): each distinct strand once, where the ray first meets it, skipping
    /// `ignore_strand`, up to and including the first opaque crossing
    /// ([`Crossing::opaque`]). A path tracer walks them, interacting with each strand with
    /// the probability of its opacity; the product of `1 - opacity` over them (0 with an
    /// opaque one) is [`EmbreeScene::transmittance`]. A ray that is not traced (as
    /// `transmittance` gives NaN for) crosses nothing.
    pub fn crossings(
        &self,
        origin: Vec3,
        dir: Vec3,
        t_min: f32,
        t_max: f32,
        ignore_strand: Option<u32>,
        out: &mut Vec<Crossing>,
    ) {
        out.clear();
        let Some((t_min, t_max)) = traced_interval(origin, dir, t_min, t_max) else {
            return;
        };
        if t_max <= t_min {
            return;
        }
        let _ftz = FlushDenormals::new();
        let unit_dir = dir.normalize_or_zero();
        let mut filter = |hit: Hit| -> bool {
            let (strand, segment, tangent) = if hit.geom_id == self.tube_geom {
                let (segment, tangent) = self.tube_segment[hit.prim_id as usize];
                (self.tube_strand[hit.prim_id as usize], segment, tangent)
            } else if hit.geom_id == self.ball_geom {
                let i = hit.prim_id as usize;
                (self.ball_strand[i], self.ball_segment[i], Vec3::Y)
            } else {
                let n = Vec3::from(hit.normal).normalize_or(-unit_dir);
                out.push(Crossing::Triangle {
                    t: hit.t,
                    index: hit.prim_id,
                    normal: if n.dot(unit_dir) > 0.0 { -n } else { n },
                });
                return false;
            };
            if Some(strand) != ignore_strand {
                out.push(Crossing::Strand {
                    t: hit.t,
                    strand,
                    segment,
                    tangent,
                    opacity: self.opacity[strand as usize],
                });
            }
            false
        };
        self.scene
            .occluded(origin.into(), dir.into(), t_min, t_max, &mut filter);
        out.sort_by(|a, b| a.t().total_cmp(&b.t()));
        // Keep each strand's nearest crossing (entry and exit, and joints, report it again).
        let mut seen = StrandSet::new();
        out.retain(|c| match *c {
            Crossing::Strand { strand, .. } => seen.insert(strand),
            Crossing::Triangle { .. } => true,
        });
        if let Some(end) = out.iter().position(Crossing::opaque) {
            out.truncate(end + 1);
        }
    }

    /// General estimator hook: `f(i)` gives ray `i`'s direction and weight (e.g. light
    /// radiance over pdf times BSDF and cosine); returns `sum_i weight_i * T_i / rays`, with
    /// `T_i` the transmittance from `p` along the direction over `(t_min, t_max)`. Rays with
    /// zero weight are not traced. NaN if `rays == 0`.
    ///
    /// `f` runs with FTZ/DAZ set (restored on return).
    pub fn mean_transmittance_weighted(
        &self,
        p: Vec3,
        t_min: f32,
        t_max: f32,
        ignore_strand: Option<u32>,
        rays: u32,
        mut f: impl FnMut(u32) -> (Vec3, Vec3),
    ) -> Vec3 {
        if rays == 0 {
            return Vec3::NAN;
        }
        let _ftz = FlushDenormals::new();
        let mut sum = DVec3::ZERO;
        for i in 0..rays {
            let (dir, weight) = f(i);
            if weight == Vec3::ZERO {
                continue;
            }
            let t = self.trace(p, dir, t_min, t_max, ignore_strand) as f64;
            sum += weight.as_dvec3() * t;
        }
        (sum / rays as f64).as_vec3()
    }
}
