//! The opaque triangles one query counts, as a ray from the shading point meets them: for the
//! strands-behind test (strand coverage in a face the triangles cover in part counts only
//! where no counted triangle lies nearer along its direction) and for where a face's density
//! cone stops. The triangle pass itself integrates only the outline of what the point sees
//! (`visibility`); the rays answer the depth questions that the outline cannot.
//!
//! A triangle counts as the triangle pass counts it: a two-sided one from either side, any
//! other from its front, or from its back if the point lies behind the closed mesh it belongs
//! to ([`crate::enclosure`]); and only within the query's AO radius.

use crate::accel::Node;
use crate::enclosure::NONE;
use crate::visibility::{triangle_distance, Triangle};
use glam::Vec3;

/// The triangles of one query, with their hierarchy.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Occluders<'a> {
    pub triangles: &'a [Triangle],
    /// A hierarchy over `triangles` (leaves index them directly).
    pub nodes: &'a [Node],
    /// Per triangle: its closed mesh ([`crate::enclosure::closed_meshes`]; may be empty).
    pub mesh: &'a [u32],
    /// The closed mesh the point lies behind, or [`NONE`].
    pub behind: u32,
    /// Triangles farther than this from the point do not count.
    pub max_distance: f32,
}

impl Occluders<'_> {
    /// Whether triangle `i` counts from its back (the point lies behind its closed mesh).
    #[inline]
    pub fn back(&self, i: usize) -> bool {
        self.behind != NONE && self.mesh.get(i) == Some(&self.behind)
    }

    /// The least `t` in `(0, t_max)` at which the ray `o + t d` meets a counted triangle, or
    /// `t_max` if none does; with `any`, 0 as soon as one is found (enough to say whether one
    /// exists). `d` need not be unit. Nearer children first, so that a closest hit found early
    /// prunes the rest.
    pub fn first_hit(
        &self,
        o: Vec3,
        d: Vec3,
        t_max: f32,
        any: bool,
        stack: &mut Vec<(u32, f32)>,
    ) -> f32 {
        let inv = d.recip();
        let mut best = t_max;
        stack.clear();
        match self.nodes.first().and_then(|n| entry(n, o, inv, best)) {
            Some(t) => stack.push((0, t)),
            None => return best,
        }
        while let Some((ni, t_in)) = stack.pop() {
            if t_in > best {
                continue;
            }
            let n = &self.nodes[ni as usize];
            if !n.is_leaf() {
                let (a, b) = (n.first, n.first + 1);
                let ta = entry(&self.nodes[a as usize], o, inv, best);
                let tb = entry(&self.nodes[b as usize], o, inv, best);
                match (ta, tb) {
                    (Some(ta), Some(tb)) if ta <= tb => stack.extend([(b, tb), (a, ta)]),
                    (Some(ta), Some(tb)) => stack.extend([(a, ta), (b, tb)]),
                    (Some(ta), None) => stack.push((a, ta)),
                    (None, Some(tb)) => stack.push((b, tb)),
                    (None, None) => {}
                }
                continue;
            }
            for i in n.first as usize..(n.first + n.count) as usize {
                let tri = &self.triangles[i];
                let Some((t, det)) = ray_triangle(o, d, tri.v) else {
                    continue;
                };
                // `det > 0`: the ray meets the front (the side the counter-clockwise normal
                // faces), where the point sees a front face.
                if !(t > 0.0 && t < best) || !(tri.two_sided || (det > 0.0) != self.back(i)) {
                    continue;
                }
                if t * d.length() > self.max_distance
                    && !(triangle_distance(tri.v[0] - o, tri.v[1] - o, tri.v[2] - o)
                        <= self.max_distance)
                {
                    continue;
                }
                if any {
                    return 0.0;
                }
                best = t;
            }
        }
        best
    }
}

/// Where the ray from `o` along the direction whose reciprocal is `inv` enters the box of
/// `node`, if it does before `t_max` (slab test).
#[inline]
fn entry(node: &Node, o: Vec3, inv: Vec3, t_max: f32) -> Option<f32> {
    let (a, b) = ((node.min - o) * inv, (node.max - o) * inv);
    let near = a.min(b).max_element().max(0.0);
    let far = a.max(b).min_element().min(t_max);
    (near <= far).then_some(near)
}

/// Where the ray `o + t d` meets the triangle `[a, b, c]` (Möller-Trumbore), with the
/// determinant, positive when the ray meets the side its counter-clockwise normal faces.
#[inline]
pub(crate) fn ray_triangle(o: Vec3, d: Vec3, [a, b, c]: [Vec3; 3]) -> Option<(f32, f32)> {
    let (e1, e2) = (b - a, c - a);
    let pv = d.cross(e2);
    let det = e1.dot(pv);
    if !(det != 0.0) {
        return None;
    }
    let inv = 1.0 / det;
    let tv = o - a;
    let u = tv.dot(pv) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let qv = tv.cross(e1);
    let v = d.dot(qv) * inv;
    if !(v >= 0.0 && u + v <= 1.0) {
        return None;
    }
    Some((e2.dot(qv) * inv, det))
}
