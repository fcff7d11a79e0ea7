//! The triangle pass of a query: the triangles it counts (culled, in the point's frame), the
//! integral of their outline that starts each face's visibility, and the rays that ask how far
//! along a direction the nearest counted triangle lies (strands behind triangles, where a
//! density cone stops). Above `state`; `caps`, `segments` and `cones` ask its rays.

use super::state::{split_face, Query};
use super::workspace::{Counted, NONE};
use crate::primitives::{ray_triangle, triangle_distance, Triangle};
use crate::projection::{clip_above_triangle, flip, CLIP_EDGE};
use glam::{Vec2, Vec3, Vec3A};

/// Covered fractions within this of 0 or 1 are taken as exactly 0 or 1.
const COVER_SNAP: f64 = 1e-6;

/// Rays for the strands-behind test and the cones' ends test up to this many counted
/// triangles one by one, more through the hierarchy (callgrind over the mixed bench points:
/// 102.98 M instructions at 8 or 16, 102.70 M at 32, 104.08 M at 64, 104.88 M always through
/// the hierarchy).
const DIRECT_RAYS: usize = 32;

impl Query<'_> {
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
    /// hierarchy ([`Occluders::first_hit`](crate::occluders::Occluders::first_hit)).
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

    /// Whether an opaque triangle lies along the direction of tangent-plane point `m` in
    /// `face`, in front of strand coverage there or behind it (asked only where the triangles
    /// cover the face in part): that direction is blocked either way.
    pub(super) fn over_triangle(&mut self, face: usize, m: Vec2) -> bool {
        self.blocked(split_face(face, self.faces).0, m)
    }

    /// Whether the direction of tangent-plane point `m` in hemisphere `hemi` meets a counted
    /// triangle.
    pub(super) fn blocked(&mut self, hemi: usize, m: Vec2) -> bool {
        self.first_hit(hemi, m, f32::INFINITY, true) < f32::INFINITY
    }

    /// Distance along the direction of tangent-plane point `m` in hemisphere `hemi` to the
    /// nearest counted triangle (infinity if none).
    pub(super) fn occluder_distance(&mut self, hemi: usize, m: Vec2) -> f32 {
        self.first_hit(hemi, m, f32::INFINITY, false) * Vec3::new(m.x, m.y, 1.0).length()
    }
}
