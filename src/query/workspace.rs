//! The buffers a query reuses from point to point ([`Workspace`]), and what they hold of the
//! triangle pass: the counted triangles in the point's frame and the map from their scene ids.
//! Above `options`; below every part of the query that fills them.

use crate::coverage::EdgeCoverage;
use glam::Vec3;

/// Reusable per-thread buffers for visibility queries; make one per thread and reuse it, so a
/// query allocates nothing once the buffers have grown.
#[derive(Default, Debug, Clone)]
pub struct Workspace {
    pub(super) vis: Vec<f32>,
    pub(super) cov: Vec<f32>,
    pub(super) touched: Vec<u32>,
    pub(super) tri_cov: Vec<f32>,
    pub(super) tau: Vec<f32>,
    /// The triangles this query counts.
    pub(super) counted: Vec<Counted>,
    pub(super) edge_cov: EdgeCoverage,
    /// Per scene triangle id this query counts: its index in `counted` (for the shared-edge
    /// test).
    pub(super) mesh_slot: IdMap,
    pub(crate) stack: Vec<u32>,
    /// The ray casts' stack (the walks' may be in use).
    pub(super) ray_stack: Vec<(u32, f32)>,
    /// [`Options::near_segments`](super::Options::near_segments): the nearest segments so far, as (squared distance's bits,
    /// order found, segment), farthest on top.
    pub(crate) near: std::collections::BinaryHeap<(u32, u32, u32)>,
    /// The density far field's cone steps for the current point.
    pub(super) cone: crate::density::ConeSchedule,
    /// Each face's far field before any is split.
    pub(super) cone_depth: Vec<super::cones::FaceDepth>,
    /// [`Options::cone_split`](super::Options::cone_split): the cones of a level left to
    /// split, those of the next, the narrower cones' steps, each split face's transmittance
    /// summed over its open pieces with their share of it, and the faces split.
    pub(super) split: Vec<super::cones::Cone>,
    pub(super) split_next: Vec<super::cones::Cone>,
    pub(super) cone_split: crate::density::ConeSchedule,
    pub(super) split_through: Vec<[f32; 2]>,
    pub(super) split_faces: Vec<u32>,
    /// Strands whose capsule holds the point (see [`Query::enclosing`](super::Query::enclosing)).
    pub(super) enclosing: Vec<u32>,
}

/// A triangle the query counts, in the point's local frame.
#[derive(Clone, Copy, Debug)]
pub(super) struct Counted {
    pub(super) corners: [Vec3; 3],
    /// Its corners run counter-clockwise on the tangent plane (in either hemisphere: the flip
    /// between them is a half turn, which keeps orientations).
    pub(super) ccw: bool,
    /// Per edge: `neighbour << 1 | reversed`, or `NONE`.
    pub(super) neighbours: [u32; 3],
}

/// A small map from triangle ids to their index among the counted triangles, for one query:
/// open addressing over a power-of-two table that grows with the triangles the query sees (a
/// table indexed by id would grow with the scene, per thread).
#[derive(Clone, Debug, Default)]
pub(super) struct IdMap {
    keys: Vec<u32>,
    values: Vec<u32>,
    len: usize,
}

impl IdMap {
    pub(super) fn clear(&mut self) {
        self.keys.fill(NONE);
        self.len = 0;
    }

    fn slot(&self, id: u32) -> usize {
        let bits = self.keys.len().trailing_zeros();
        (id.wrapping_mul(0x9e37_79b1) >> (32 - bits)) as usize
    }

    /// The entry of `id` (ids are never `NONE`), made `NONE` if new.
    pub(super) fn entry(&mut self, id: u32) -> &mut u32 {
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

    pub(super) fn get(&self, id: u32) -> Option<u32> {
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

/// No triangle (an id or index that is not there).
pub(super) const NONE: u32 = u32::MAX;
