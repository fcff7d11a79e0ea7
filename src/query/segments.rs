//! The projection loop of a query: each strand segment clipped, projected onto the tangent
//! plane, walked through the faces it crosses (with its end caps) and turned into their
//! visibility; §3's subsampling and distance selection; and the strands whose capsule holds
//! the point. Above `caps` and `triangles`.

use super::options::{CoverageRule, Model};
use super::state::Query;
use crate::coverage::walk_segment;
use crate::hash::{hash2, unit_float};
use crate::primitives::{clip_to_sphere, distance_sq_to_segment, Segment, END_P0, END_P1};
use crate::projection::{clip_above, flip, project};
use glam::{Vec2, Vec3};

const SALT_SUBSAMPLE: u32 = 0x5eed_0001;
const SALT_DISTANCE: u32 = 0x5eed_0002;

/// Most parallel sub-lines a wide (near) segment is spread over.
const MAX_SUBLINES: usize = 16;
/// A wide segment's sub-lines lie this many face widths apart (see `Query::segment`).
const SUBLINE_SPACING: f32 = 0.5;

impl Query<'_> {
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
                if hide && self.ws.tri_cov[f] > 0.0 && self.over_triangle(f, (x + y) * 0.5) {
                    return;
                }
                if self.ws.cov[f] == 0.0 {
                    self.ws.touched.push(f as u32);
                }
                self.ws.cov[f] += omega;
            });
        }
        total
    }

    /// Turn the coverage accumulated for one segment into visibility, and reset it.
    fn apply_segment(&mut self, seg: &Segment, len: f32, dist: f32, omega_all: f32, weight: f32) {
        let n = self.ws.touched.len();
        if n == 0 {
            return;
        }
        let even = self.opts.coverage == CoverageRule::Even;
        let hide = self.opts.occluders_hide_strands;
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
                    // What the triangles leave open of the face is all a strand there can
                    // cover (`line` and `caps` drop coverage along a triangle).
                    let open = if hide { 1.0 - self.ws.tri_cov[f] } else { 1.0 };
                    let frac = cov * weight / (self.solid_angle(f) * open);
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
}
