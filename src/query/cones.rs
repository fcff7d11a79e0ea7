//! The density grid's far field in a query: every face the near field leaves visible, traced as
//! a cone through [`DensityGrid`] from where the near field stops to the AO radius or the first
//! triangle along it, four faces at a time in SIMD lanes ([`LANES`]); then the faces whose
//! cone may hide an edge traced again as narrower cones ([`Options::cone_split`](super::Options::cone_split)). Above
//! `triangles`, whose rays say where a cone stops.

use super::state::{split_face, Query};
use crate::density::{effective_depth, ConeSchedule, DensityGrid, LANES};
use crate::hash::hash2;
use crate::igloo::Layout;
use crate::projection::project;
use glam::Vec3;

const SALT_CONE: u32 = 0x5eed_0003;
const SALT_SPLIT: u32 = 0x5eed_0004;

/// Density far field: each step along a face's cone is this many times the cone's width.
/// Longer steps skip voxels, and the noisier depth comes out bright on average (`exp` is
/// convex): against Embree the host row's head and strand errors were 0.0037 and 0.0039 at
/// 1.5, 0.0032 and 0.0031 at 1.0, for 10% more instructions per point.
const CONE_STEP: f32 = 1.0;
/// Density far field: faces whose visibility the near field leaves below this are not traced.
const CONE_SKIP: f32 = 1e-3;

/// [`Options::cone_split`](super::Options::cone_split): how many times a face's cone is
/// halved at most, into 2 x 2 and then 4 x 4 pieces.
const SPLIT_LEVELS: u32 = 2;

/// [`Options::cone_split`](super::Options::cone_split): a face whose transmittance bends
/// against its neighbours' (the second difference across it, in either direction) by more
/// than this many times the gap is split, as are a face's pieces that differ among
/// themselves by as much. At 30 the built-in ball's ground came out as even as the
/// reference's own noise (8x8 tiles 0.0003), but sparse, thick, opaque twigs (Pixar's) came
/// out brighter than the reference (their surfaces' bias -0.0006 -> +0.0033); at 60 the
/// twigs' bias is +0.0013 and the hair scenes keep most of the gain.
const SPLIT_CONTRAST: f32 = 60.0;

impl Query<'_> {
    /// The far field from a density grid: every face not yet blocked is traced as a cone from
    /// distance `from` to the AO radius (or to the first triangle along its centre), and its
    /// optical depth added; with [`Options::cone_split`](super::Options::cone_split), the faces whose cone may hide an
    /// edge are traced again in pieces ([`Query::split_cones`]).
    pub(crate) fn density(&mut self, grid: &DensityGrid, from: f32) {
        let x = self.point.position;
        let reach = self.opts.max_distance.min(grid.max_extent_from(x));
        let mut schedule = std::mem::take(&mut self.ws.cone);
        let (cone_layout, cone_sub, angle) = if self.fine_cones {
            (self.layout, None, self.face_angle)
        } else {
            (self.out_layout, self.sub, self.out_face_angle)
        };
        grid.cone_schedule(x, from, reach, angle, CONE_STEP, &mut schedule);
        let split = self.opts.cone_split;
        let per_hemi = cone_layout.face_count();
        let mut depth = std::mem::take(&mut self.ws.cone_depth);
        depth.clear();
        depth.resize(per_hemi * self.hemispheres(), FaceDepth::NONE);
        // Faces are traced `LANES` at a time (see `optical_depths`); a last group short of
        // that is padded with lanes that add nothing.
        let mut lanes = Lanes::default();
        let keep = |lanes: &mut Lanes, depth: &mut [FaceDepth]| {
            for (c, mean, d) in lanes.trace(grid, x, &schedule) {
                let face = &mut depth[c.face as usize];
                (face.depth, face.mean, face.through) = (d, mean, (-d).exp());
            }
        };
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
                        let n = kids.len() as f32;
                        (v / n, t / n)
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
                depth[f] = FaceDepth {
                    open: vis,
                    occluded: tri_cov > 0.0,
                    stopped: tri_cov > 0.0 && tri_cov < 1.0 && to < self.opts.max_distance,
                    ..FaceDepth::NONE
                };
                let v = self.frame.to_world(face.direction, hemi);
                // Each face samples its steps in a quarter of their length of its own, hashed
                // from its index (the frame's hashed turn already varies which direction a
                // face index takes), so that the cones' voxel aliasing does not add up.
                let at = ((hash2(self.opts.seed ^ SALT_CONE, f as u32) & 3) as f32 + 0.5) * 0.25;
                let cone = Cone {
                    face: f as u32,
                    node: i as u32,
                    hemi: hemi as u8,
                    occluded: tri_cov > 0.0,
                    weight: 1.0,
                    through: 1.0,
                };
                lanes.push(cone, v, to, at);
                self.stats.cones += 1;
                if lanes.n == LANES {
                    keep(&mut lanes, &mut depth);
                }
            }
        }
        keep(&mut lanes, &mut depth);

        let mut pending = std::mem::take(&mut self.ws.split);
        pending.clear();
        for f in 0..depth.len() {
            let d = depth[f];
            if d.depth.is_nan() {
                continue;
            }
            let (hemi, i) = split_face(f, per_hemi);
            if split.is_some_and(|gap| d.uneven(gap, &depth, hemi * per_hemi, cone_layout, i)) {
                pending.push(Cone {
                    face: f as u32,
                    node: i as u32,
                    hemi: hemi as u8,
                    occluded: d.occluded,
                    weight: 1.0,
                    through: d.through,
                });
            } else {
                self.ws.tau[f] += d.depth;
            }
        }
        self.ws.cone = schedule;
        if !pending.is_empty() {
            self.split_cones(grid, from, reach, cone_layout, angle, &mut pending, &depth);
        }
        self.ws.split = pending;
        self.ws.cone_depth = depth;
    }

    /// Trace the faces of `pending` again, each as the four narrower cones of its 2 x 2
    /// sub-faces, and a face's pieces again where they still differ among themselves (down to
    /// [`SPLIT_LEVELS`] halvings), and give each face the depth of its pieces' mean
    /// transmittance.
    ///
    /// The coarse cone's gamma of depths ([`effective_depth`]) takes the depth to vary across
    /// it without order; where the variation has a shape (the edge of a lock, the silhouette
    /// of a dense coat against the sky) a face's rays are nearly clear on one side and nearly
    /// blocked on the other, and the pieces resolve that. A piece whose centre meets a
    /// triangle lies in the part of the face the near field already counts as blocked, and
    /// is left out.
    #[allow(clippy::too_many_arguments)]
    fn split_cones(
        &mut self,
        grid: &DensityGrid,
        from: f32,
        reach: f32,
        coarse: &Layout,
        angle: f32,
        pending: &mut Vec<Cone>,
        depth: &[FaceDepth],
    ) {
        let x = self.point.position;
        let split = self.opts.cone_split;
        // Each face's transmittance summed over its open pieces, and their share of it.
        let mut through = std::mem::take(&mut self.ws.split_through);
        let mut next = std::mem::take(&mut self.ws.split_next);
        let mut schedule = std::mem::take(&mut self.ws.cone_split);
        let mut faces = std::mem::take(&mut self.ws.split_faces);
        through.clear();
        through.resize(depth.len(), [0.0; 2]);
        faces.clear();
        faces.extend(pending.iter().map(|c| c.face));
        let mut layout = coarse;
        let mut level = 0;
        while !pending.is_empty() {
            level += 1;
            let Ok(sub) = layout.subdivision(2) else {
                // The layouts' limit of faces: the cones left keep their own transmittance.
                for c in pending.iter() {
                    c.settle(&mut through, c.through);
                }
                break;
            };
            let piece_angle = angle / (1u32 << level) as f32;
            grid.cone_schedule(x, from, reach, piece_angle, CONE_STEP, &mut schedule);
            let deeper = split.filter(|_| level < SPLIT_LEVELS);
            next.clear();
            let mut lanes = Lanes::default();
            for c in pending.iter() {
                let hemi = c.hemi as usize;
                for &k in sub.children_of(c.node as usize) {
                    let dir = sub.layout.faces()[k as usize].direction;
                    if c.occluded && self.blocked(hemi, project(dir)) {
                        continue;
                    }
                    let key = level << 28 | (hemi as u32) << 27 | k;
                    let at = ((hash2(self.opts.seed ^ SALT_SPLIT, key) & 3) as f32 + 0.5) * 0.25;
                    let piece = Cone {
                        node: k,
                        weight: 0.25 * c.weight,
                        ..*c
                    };
                    let to = self.opts.max_distance;
                    lanes.push(piece, self.frame.to_world(dir, hemi), to, at);
                    self.stats.cones += 1;
                }
                // A face's pieces (its 2 x 2, at most `LANES`) are traced and judged together.
                let mut traced = [None; LANES];
                for (t, (p, mean, d)) in traced.iter_mut().zip(lanes.trace(grid, x, &schedule)) {
                    *t = Some((p, mean, (-d).exp()));
                }
                let (lo, hi) = traced
                    .iter()
                    .flatten()
                    .fold((1.0f32, 0.0f32), |(lo, hi), r| (lo.min(r.2), hi.max(r.2)));
                for &(p, mean, t) in traced.iter().flatten() {
                    let again = deeper.is_some_and(|gap| {
                        hi - lo > SPLIT_CONTRAST * gap || t - (-mean).exp() > gap
                    });
                    if again {
                        next.push(Cone { through: t, ..p });
                    } else {
                        p.settle(&mut through, t);
                    }
                }
            }
            std::mem::swap(pending, &mut next);
            layout = &sub.layout;
        }
        // A face whose every piece met a triangle keeps its own depth.
        for &f in &faces {
            let f = f as usize;
            let [t, open] = through[f];
            self.ws.tau[f] += if open > 0.0 {
                -(t / open).max(f32::MIN_POSITIVE).ln()
            } else {
                depth[f].depth
            };
        }
        pending.clear();
        (self.ws.split_next, self.ws.split_faces) = (next, faces);
        (self.ws.split_through, self.ws.cone_split) = (through, schedule);
    }
}

/// One face's far field after the first pass.
#[derive(Clone, Copy, Debug)]
pub(super) struct FaceDepth {
    /// Its effective depth (NaN: not traced).
    depth: f32,
    /// Its mean depth (of which `depth` is the gamma's, [`effective_depth`]).
    mean: f32,
    /// Its transmittance, `exp(-depth)` (NaN: not traced), which its neighbours read too.
    through: f32,
    /// Its near-field visibility: at most what the far field can change.
    open: f32,
    /// Triangles cover it in part, and its cone stopped at one.
    stopped: bool,
    /// Triangles cover it, at least in part.
    occluded: bool,
}

impl FaceDepth {
    const NONE: FaceDepth = FaceDepth {
        depth: f32::NAN,
        mean: 0.0,
        through: f32::NAN,
        open: 0.0,
        stopped: false,
        occluded: false,
    };

    /// Whether the face's cone may hide an edge, with
    /// [`Options::cone_split`](super::Options::cone_split)'s `gap`: its depths spread so
    /// widely that the spread raises its transmittance by more than `gap`;
    /// or its transmittance bends against its neighbours' (in `depth` from `base`) by more
    /// than [`SPLIT_CONTRAST`] times that, in its ring or across the rings (a straight ramp
    /// does not, and its mean is right); or triangles cover it in part and its cone loses
    /// more than `gap` (the centre's cone says little of the part they leave open).
    fn uneven(
        &self,
        gap: f32,
        depth: &[FaceDepth],
        base: usize,
        layout: &Layout,
        face: usize,
    ) -> bool {
        let t = self.through;
        if self.open * (t - (-self.mean).exp()) > gap
            || (self.stopped && self.open * (1.0 - t) > gap)
        {
            return true;
        }
        let n = layout.neighbours(face).map(|n| {
            let other = depth[base + n as usize].through;
            if other.is_nan() {
                t
            } else {
                other
            }
        });
        let bend = (n[0] + n[1] - 2.0 * t)
            .abs()
            .max((n[2] + n[3] - 2.0 * t).abs());
        self.open * bend > SPLIT_CONTRAST * gap
    }
}

/// A cone waiting to be traced: a face of the query's cone layout, or a piece of one.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Cone {
    /// The face (index into the query's depths) the cone belongs to.
    face: u32,
    /// Its face in the layout of its level (the cone layout, or a subdivision of it).
    node: u32,
    hemi: u8,
    /// Its face has triangles in it: a piece whose centre meets one is left out.
    occluded: bool,
    /// A piece's share of its face's solid angle.
    weight: f32,
    /// Its transmittance, once traced.
    through: f32,
}

impl Cone {
    /// A piece done, of transmittance `t`: it adds its share to its face's sums in `through`
    /// (transmittance, weight).
    fn settle(&self, through: &mut [[f32; 2]], t: f32) {
        let s = &mut through[self.face as usize];
        s[0] += self.weight * t;
        s[1] += self.weight;
    }
}

/// Cones waiting to be traced together.
#[derive(Default)]
struct Lanes {
    cone: [Cone; LANES],
    dir: [Vec3; LANES],
    to: [f32; LANES],
    /// Where in each step the lane samples (see `DensityGrid::optical_depths`).
    at: [f32; LANES],
    n: usize,
}

impl Lanes {
    fn push(&mut self, cone: Cone, dir: Vec3, to: f32, at: f32) {
        let n = self.n;
        (self.cone[n], self.dir[n], self.to[n], self.at[n]) = (cone, dir, to, at);
        self.n += 1;
    }

    /// Trace the cones held (padding the lanes past `n` with copies of the first that stop at
    /// 0), and empty the lanes: each cone's mean and effective depth.
    fn trace(
        &mut self,
        grid: &DensityGrid,
        x: Vec3,
        schedule: &ConeSchedule,
    ) -> impl Iterator<Item = (Cone, f32, f32)> {
        let n = std::mem::take(&mut self.n);
        let cones = self.cone;
        let (m, v) = if n == 0 {
            ([0.0; LANES], [0.0; LANES])
        } else {
            for i in n..LANES {
                (self.dir[i], self.to[i]) = (self.dir[0], 0.0);
            }
            grid.depth_moments(x, self.dir, self.to, self.at, schedule)
        };
        (0..n).map(move |i| (cones[i], m[i], effective_depth(m[i], v[i])))
    }
}
