//! Independent Monte Carlo ray-traced reference for hair visibility.
//!
//! This module deliberately uses nothing from the `igloo` crate: it is the
//! ground truth the projection-based visibility method is checked against.
//! Only `glam` and `std` are used.
//!
//! Geometry contract:
//! * [`RtSegment`] is a capsule: every point within `width / 2` of the line
//!   segment `p0..p1` (a cylinder with hemispherical end caps, like Embree's
//!   ROUND linear curves). Its `opacity` is the fraction of light it removes.
//! * [`RtTriangle`] is opaque and two-sided.
//!
//! Ray/primitive tests are done in `f64` relative to the primitive, so thin
//! capsules (width ~1e-3 of the distances involved) are intersected
//! accurately. The BVH (binned SAH, leaves of at most 4 primitives, collapsed
//! to 4-wide nodes with 8-bit quantized child boxes) is traversed in `f32`
//! with outward-padded boxes and a relative slack on the slab distances, so
//! it never culls a primitive the exact test would accept (checked against
//! the `*_brute_force` methods in the self-tests).
//!
//! Sampling is deterministic: an Owen-scrambled 2D Sobol sequence with a
//! per-point hashed scramble seed (no RNG state, no `rand`).
#![allow(dead_code)]

use glam::{DVec3, Vec3};
use std::f64::consts::PI as PI64;

/// Capsule primitive (cylinder with hemispherical end caps).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RtSegment {
    pub p0: Vec3,
    pub p1: Vec3,
    /// Diameter of the capsule.
    pub width: f32,
    /// Opacity in `[0, 1]`.
    pub opacity: f32,
    pub strand: u32,
}

/// Opaque two-sided triangle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RtTriangle {
    pub v: [Vec3; 3],
}

/// Closest-hit result.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Hit {
    /// `u` is the parameter along `p0 -> p1` (in `[0, 1]`) of the axis point
    /// closest to the hit point.
    Segment {
        index: usize,
        u: f32,
    },
    Triangle {
        index: usize,
    },
}

/// Build-time binary BVH child: a leaf (`count > 0`, primitives
/// `prims[start..start + count]`) or an interior node (`count == 0`, node
/// pair `pairs[start]`).
#[derive(Clone, Copy, Debug, Default)]
struct ChildRef {
    start: u32,
    count: u32,
}

/// Build-time binary BVH node: both children with their boxes.
#[derive(Clone, Copy, Debug)]
struct NodePair {
    bmin: [Vec3; 2],
    bmax: [Vec3; 2],
    child: [ChildRef; 2],
}

/// Packed child reference of a [`QNode`]: `LEAF_BIT | start << 3 | (count -
/// 1)` for a leaf of `count <= 8` primitives, the node index otherwise.
const LEAF_BIT: u32 = 1 << 31;
/// Unused child slot.
const EMPTY_CHILD: u32 = u32::MAX;
/// Leaf starts must fit in 28 bits.
pub const MAX_REFS: usize = 1 << 28;

/// Traversal node: 4-wide BVH node whose child boxes are quantized to 8
/// bits per plane relative to the node box (one cache line). A decoded
/// plane is `origin + q as f32 * scale`, computed identically at build and
/// traversal time, and the build guarantees the decoded box contains the
/// child's exact box.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
struct QNode {
    origin: [f32; 3],
    scale: [f32; 3],
    /// `qlo[axis][child]`, `qhi[axis][child]`.
    qlo: [[u8; 4]; 3],
    qhi: [[u8; 4]; 3],
    child: [u32; 4],
}

#[derive(Clone, Copy, Debug)]
enum Prim {
    Seg { index: u32, seg: RtSegment },
    Tri { index: u32, tri: RtTriangle },
}

/// Scene with a BVH over capsules and triangles.
#[derive(Clone, Debug)]
pub struct RtScene {
    pub segments: Vec<RtSegment>,
    pub triangles: Vec<RtTriangle>,
    root_min: Vec3,
    root_max: Vec3,
    /// Packed root reference (see [`LEAF_BIT`]).
    root: u32,
    nodes: Vec<QNode>,
    /// Primitives in BVH leaf order.
    prims: Vec<Prim>,
}

/// Maximum primitives in a leaf chosen by the SAH (larger leaves are split).
const MAX_LEAF: usize = 4;
/// Number of SAH bins per axis.
const SAH_BINS: usize = 16;
/// SAH cost of traversing one node relative to one primitive test.
const SAH_TRAVERSAL_COST: f32 = 0.5;
/// Past this depth the builder uses object-median splits (bounds the depth).
const SAH_MAX_DEPTH: u32 = 40;
/// Traversal stack size: the binary depth is at most `SAH_MAX_DEPTH +
/// log2(n) + 1` and each 4-wide node pushes at most 3 entries.
const STACK_SIZE: usize = 256;
/// Barycentric tolerance making adjacent triangles watertight.
const TRI_EDGE_EPS: f64 = 1e-9;
/// `t_min` used by [`RtScene::transmittance`].
pub const T_MIN: f32 = 1e-4;

/// Seeds used by the estimators (so different estimators decorrelate).
const SEED_SURFACE_AO: u32 = 0x5eed_0001;
const SEED_STRAND_AO: u32 = 0x5eed_0002;
const SEED_BINNED: u32 = 0x5eed_0003;

struct BuildPrim {
    bmin: Vec3,
    bmax: Vec3,
    centroid: Vec3,
    /// `< n_seg`: segment index; otherwise triangle index + `n_seg`.
    id: u32,
}

fn half_area(bmin: Vec3, bmax: Vec3) -> f32 {
    let e = (bmax - bmin).max(Vec3::ZERO);
    e.x * e.y + e.y * e.z + e.z * e.x
}

fn axis_of(v: Vec3, axis: usize) -> f32 {
    match axis {
        0 => v.x,
        1 => v.y,
        _ => v.z,
    }
}

/// Relative slack on the far slab distance making f32 box tests conservative
/// against rounding (Ize 2013: a few ulps suffice).
const BOX_T_SLACK: f32 = 1.0 + 1e-6;

#[inline(always)]
fn fmin(a: f32, b: f32) -> f32 {
    if a < b {
        a
    } else {
        b
    }
}

#[inline(always)]
fn fmax(a: f32, b: f32) -> f32 {
    if a > b {
        a
    } else {
        b
    }
}

#[inline]
fn safe_inv(x: f32) -> f32 {
    if x.abs() < 1e-30 {
        1e30
    } else {
        1.0 / x
    }
}

/// Slab test. Returns the entry distance if the box overlaps `[0, t_max]`.
#[inline]
fn box_hit(bmin: Vec3, bmax: Vec3, o: Vec3, inv: Vec3, t_max: f32) -> Option<f32> {
    let t1 = (bmin - o) * inv;
    let t2 = (bmax - o) * inv;
    let tn = t1.min(t2).max_element().max(0.0);
    let tf = t1.max(t2).min_element().min(t_max) * BOX_T_SLACK;
    if tn <= tf {
        Some(tn)
    } else {
        None
    }
}

/// Interval of `t` (unbounded line `o + t d`) where the point lies in the
/// ball of radius `r` around the origin of `oc`'s frame (`oc = o - c`).
#[inline]
fn sphere_interval(oc: DVec3, d: DVec3, r: f64) -> Option<(f64, f64)> {
    let a = d.length_squared();
    if a <= 0.0 {
        return None;
    }
    // Lagrange identity avoids cancellation: b^2 - a c = a r^2 - |oc x d|^2.
    let disc = a * r * r - oc.cross(d).length_squared();
    if disc < 0.0 {
        return None;
    }
    let tc = -oc.dot(d) / a;
    let hw = disc.sqrt() / a;
    Some((tc - hw, tc + hw))
}

/// Interval of `t` where `o + t d` lies inside the capsule (convex, so the
/// set is one interval: the union of the cylinder-slab and two ball
/// intervals).
fn capsule_interval(o: DVec3, d: DVec3, p0: DVec3, p1: DVec3, r: f64) -> Option<(f64, f64)> {
    if r.is_nan() || r < 0.0 {
        return None;
    }
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    let o0 = o - p0;
    if let Some((a, b)) = sphere_interval(o0, d, r) {
        lo = lo.min(a);
        hi = hi.max(b);
    }
    if let Some((a, b)) = sphere_interval(o - p1, d, r) {
        lo = lo.min(a);
        hi = hi.max(b);
    }
    let axis = p1 - p0;
    let len2 = axis.length_squared();
    if len2 > 0.0 {
        let len = len2.sqrt();
        let ax = axis / len;
        let s0 = o0.dot(ax);
        let ds = d.dot(ax);
        let op = o0 - ax * s0;
        let dp = d - ax * ds;
        let a = dp.length_squared();
        // Infinite cylinder.
        let cyl = if a < 1e-24 * d.length_squared() {
            if op.length_squared() <= r * r {
                Some((f64::NEG_INFINITY, f64::INFINITY))
            } else {
                None
            }
        } else {
            let disc = a * r * r - op.cross(dp).length_squared();
            if disc < 0.0 {
                None
            } else {
                let tc = -op.dot(dp) / a;
                let hw = disc.sqrt() / a;
                Some((tc - hw, tc + hw))
            }
        };
        // Restrict to the slab 0 <= s <= len.
        let slab = if ds == 0.0 {
            if (0.0..=len).contains(&s0) {
                Some((f64::NEG_INFINITY, f64::INFINITY))
            } else {
                None
            }
        } else {
            let ta = -s0 / ds;
            let tb = (len - s0) / ds;
            Some((ta.min(tb), ta.max(tb)))
        };
        if let (Some((c0, c1)), Some((s0, s1))) = (cyl, slab) {
            let a = c0.max(s0);
            let b = c1.min(s1);
            if a <= b {
                lo = lo.min(a);
                hi = hi.max(b);
            }
        }
    }
    if lo <= hi {
        Some((lo, hi))
    } else {
        None
    }
}

fn seg_interval(seg: &RtSegment, o: Vec3, d: Vec3) -> Option<(f64, f64)> {
    capsule_interval(
        o.as_dvec3(),
        d.as_dvec3(),
        seg.p0.as_dvec3(),
        seg.p1.as_dvec3(),
        0.5 * seg.width as f64,
    )
}

/// First capsule surface point with `t > t_min` (the entry point, or the
/// exit point when the origin is inside) and the axis parameter `u` of the
/// closest axis point to it.
fn seg_closest(seg: &RtSegment, o: Vec3, d: Vec3, t_min: f64) -> Option<(f64, f32)> {
    let (a, b) = seg_interval(seg, o, d)?;
    let t = if a > t_min { a } else { b };
    if t <= t_min {
        return None;
    }
    let p0 = seg.p0.as_dvec3();
    let axis = seg.p1.as_dvec3() - p0;
    let hit = o.as_dvec3() + d.as_dvec3() * t;
    let len2 = axis.length_squared();
    let u = if len2 > 0.0 {
        ((hit - p0).dot(axis) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    Some((t, u as f32))
}

/// Two-sided Moller-Trumbore in f64; returns `t` on the unbounded line.
fn tri_hit(tri: &RtTriangle, o: Vec3, d: Vec3) -> Option<f64> {
    let v0 = tri.v[0].as_dvec3();
    let e1 = tri.v[1].as_dvec3() - v0;
    let e2 = tri.v[2].as_dvec3() - v0;
    let d = d.as_dvec3();
    let pv = d.cross(e2);
    let det = e1.dot(pv);
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let inv = 1.0 / det;
    let tv = o.as_dvec3() - v0;
    let u = tv.dot(pv) * inv;
    if !(-TRI_EDGE_EPS..=1.0 + TRI_EDGE_EPS).contains(&u) {
        return None;
    }
    let qv = tv.cross(e1);
    let v = d.dot(qv) * inv;
    if v < -TRI_EDGE_EPS || u + v > 1.0 + TRI_EDGE_EPS {
        return None;
    }
    Some(e2.dot(qv) * inv)
}

/// Running closest hit; ties in `t` go to the smaller (kind, index) so the
/// result does not depend on traversal order.
struct ClosestHit {
    t: f64,
    hit: Option<Hit>,
}

impl ClosestHit {
    fn new(t_max: f32) -> Self {
        ClosestHit {
            t: t_max as f64,
            hit: None,
        }
    }

    fn key(h: &Hit) -> (u8, usize) {
        match *h {
            Hit::Segment { index, .. } => (0, index),
            Hit::Triangle { index } => (1, index),
        }
    }

    fn offer(&mut self, t: f64, hit: Hit) {
        let better = match &self.hit {
            None => t < self.t,
            Some(h) => t < self.t || (t == self.t && Self::key(&hit) < Self::key(h)),
        };
        if better {
            self.t = t;
            self.hit = Some(hit);
        }
    }

    fn segment(&mut self, seg: &RtSegment, index: usize, o: Vec3, d: Vec3, t_min: f64) {
        if let Some((t, u)) = seg_closest(seg, o, d, t_min) {
            self.offer(t, Hit::Segment { index, u });
        }
    }

    fn triangle(&mut self, tri: &RtTriangle, index: usize, o: Vec3, d: Vec3, t_min: f64) {
        if let Some(t) = tri_hit(tri, o, d) {
            if t > t_min {
                self.offer(t, Hit::Triangle { index });
            }
        }
    }

    fn result(&self) -> Option<(f32, Hit)> {
        self.hit.map(|h| (self.t as f32, h))
    }
}

/// Per-ray strand dedupe list: max opacity per distinct strand id.
struct StrandAccum {
    ids: [u32; 64],
    opacity: [f32; 64],
    len: usize,
    overflow: Vec<(u32, f32)>,
}

impl StrandAccum {
    fn new() -> Self {
        StrandAccum {
            ids: [0; 64],
            opacity: [0.0; 64],
            len: 0,
            overflow: Vec::new(),
        }
    }

    fn add(&mut self, strand: u32, opacity: f32) {
        for i in 0..self.len {
            if self.ids[i] == strand {
                self.opacity[i] = self.opacity[i].max(opacity);
                return;
            }
        }
        for e in self.overflow.iter_mut() {
            if e.0 == strand {
                e.1 = e.1.max(opacity);
                return;
            }
        }
        if self.len < self.ids.len() {
            self.ids[self.len] = strand;
            self.opacity[self.len] = opacity;
            self.len += 1;
        } else {
            self.overflow.push((strand, opacity));
        }
    }

    fn transmittance(&self) -> f32 {
        // Accumulate in f64 so the result is independent of small rounding.
        let mut t = 1.0f64;
        for &o in &self.opacity[..self.len] {
            t *= 1.0 - o as f64;
        }
        for &(_, o) in &self.overflow {
            t *= 1.0 - o as f64;
        }
        t as f32
    }
}

impl RtScene {
    /// Builds a binned-SAH BVH over all capsules and triangles.
    ///
    /// Panics if any coordinate or width is not finite.
    pub fn new(segments: Vec<RtSegment>, triangles: Vec<RtTriangle>) -> RtScene {
        let n_seg = segments.len();
        let n = n_seg + triangles.len();
        assert!(n < MAX_REFS, "too many primitives");

        let mut build: Vec<BuildPrim> = Vec::with_capacity(n);
        let mut push = |a: DVec3, b: DVec3, id: u32| {
            // Outward padding covering f32 rounding of the bounds.
            let pad = 1e-6 * a.abs().max(b.abs()).max_element() + 1e-30;
            build.push(BuildPrim {
                bmin: (a - DVec3::splat(pad)).as_vec3(),
                bmax: (b + DVec3::splat(pad)).as_vec3(),
                centroid: (0.5 * (a + b)).as_vec3(),
                id,
            });
        };
        for (i, s) in segments.iter().enumerate() {
            assert!(
                s.p0.is_finite() && s.p1.is_finite() && s.width.is_finite(),
                "segment {i} is not finite: {s:?}"
            );
            let r = DVec3::splat(0.5 * (s.width as f64).abs());
            let (p0, p1) = (s.p0.as_dvec3(), s.p1.as_dvec3());
            push(p0.min(p1) - r, p0.max(p1) + r, i as u32);
        }
        for (i, t) in triangles.iter().enumerate() {
            assert!(
                t.v.iter().all(|v| v.is_finite()),
                "triangle {i} is not finite: {t:?}"
            );
            let v = t.v.map(|v| v.as_dvec3());
            push(
                v[0].min(v[1]).min(v[2]),
                v[0].max(v[1]).max(v[2]),
                (n_seg + i) as u32,
            );
        }

        let mut pairs = Vec::with_capacity(build.len());
        let mut nodes = Vec::new();
        let (root_min, root_max, root) = if build.is_empty() {
            (Vec3::ZERO, Vec3::ZERO, EMPTY_CHILD)
        } else {
            let (bmin, bmax, root) = build_node(&mut pairs, &mut build, 0, 0);
            let packed = if root.count > 0 {
                pack_leaf(root)
            } else {
                collapse(&pairs, root.start, bmin, bmax, &mut nodes)
            };
            (bmin, bmax, packed)
        };
        let prims = build
            .iter()
            .map(|b| {
                let id = b.id as usize;
                if id < n_seg {
                    Prim::Seg {
                        index: id as u32,
                        seg: segments[id],
                    }
                } else {
                    Prim::Tri {
                        index: (id - n_seg) as u32,
                        tri: triangles[id - n_seg],
                    }
                }
            })
            .collect();
        RtScene {
            segments,
            triangles,
            root_min,
            root_max,
            root,
            nodes,
            prims,
        }
    }

    /// Number of 4-wide BVH nodes (diagnostics).
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// Front-to-back BVH traversal. `visit` may shrink `t_max`; it returns
    /// `true` to stop the traversal.
    #[inline]
    fn traverse(
        &self,
        o: Vec3,
        d: Vec3,
        t_max: f32,
        mut visit: impl FnMut(&Prim, &mut f32) -> bool,
    ) {
        if self.prims.is_empty() {
            return;
        }
        let inv = Vec3::new(safe_inv(d.x), safe_inv(d.y), safe_inv(d.z));
        let mut t_max = t_max;
        if box_hit(self.root_min, self.root_max, o, inv, t_max).is_none() {
            return;
        }
        let (oa, ia) = (o.to_array(), inv.to_array());
        let mut stack = [(0u32, 0f32); STACK_SIZE];
        let mut sp = 0usize;
        let mut cur = self.root;
        loop {
            if cur & LEAF_BIT != 0 {
                let start = ((cur & !LEAF_BIT) >> 3) as usize;
                let count = (cur & 7) as usize + 1;
                for prim in &self.prims[start..start + count] {
                    if visit(prim, &mut t_max) {
                        return;
                    }
                }
            } else {
                let node = &self.nodes[cur as usize];
                let mut tn = [0f32; 4];
                let mut tf = [t_max; 4];
                for axis in 0..3 {
                    let (org, sc) = (node.origin[axis], node.scale[axis]);
                    for i in 0..4 {
                        let lo = org + node.qlo[axis][i] as f32 * sc;
                        let hi = org + node.qhi[axis][i] as f32 * sc;
                        let t1 = (lo - oa[axis]) * ia[axis];
                        let t2 = (hi - oa[axis]) * ia[axis];
                        tn[i] = fmax(tn[i], fmin(t1, t2));
                        tf[i] = fmin(tf[i], fmax(t1, t2));
                    }
                }
                // Hit children sorted by entry distance (insertion sort).
                let mut hits = [(0u32, 0f32); 4];
                let mut nh = 0;
                for i in 0..4 {
                    if node.child[i] != EMPTY_CHILD && tn[i] <= tf[i] * BOX_T_SLACK {
                        let mut k = nh;
                        while k > 0 && hits[k - 1].1 > tn[i] {
                            hits[k] = hits[k - 1];
                            k -= 1;
                        }
                        hits[k] = (node.child[i], tn[i]);
                        nh += 1;
                    }
                }
                if nh > 0 {
                    for k in (1..nh).rev() {
                        stack[sp] = hits[k];
                        sp += 1;
                    }
                    cur = hits[0].0;
                    continue;
                }
            }
            loop {
                if sp == 0 {
                    return;
                }
                sp -= 1;
                let (nx, t_near) = stack[sp];
                if t_near <= t_max * BOX_T_SLACK {
                    cur = nx;
                    break;
                }
            }
        }
    }

    /// Transmittance along `origin + t dir`, `T_MIN < t < t_max`.
    ///
    /// Product over distinct strand ids hit of `(1 - opacity)` (max opacity
    /// among that strand's hit segments); 0 if any triangle is hit. Segments
    /// of `ignore_strand` are skipped. A ray starting inside a capsule hits it.
    pub fn transmittance(
        &self,
        origin: Vec3,
        dir: Vec3,
        t_max: f32,
        ignore_strand: Option<u32>,
    ) -> f32 {
        self.transmittance_range(origin, dir, T_MIN, t_max, ignore_strand)
    }

    /// As [`RtScene::transmittance`] with an explicit `t_min`.
    pub fn transmittance_range(
        &self,
        origin: Vec3,
        dir: Vec3,
        t_min: f32,
        t_max: f32,
        ignore_strand: Option<u32>,
    ) -> f32 {
        let mut acc = StrandAccum::new();
        let mut blocked = false;
        let (tmin, tmax) = (t_min as f64, t_max as f64);
        self.traverse(origin, dir, t_max, |prim, _| match prim {
            Prim::Seg { seg, .. } => {
                if Some(seg.strand) == ignore_strand || seg.opacity <= 0.0 {
                    return false;
                }
                if let Some((a, b)) = seg_interval(seg, origin, dir) {
                    if a < tmax && b > tmin {
                        if seg.opacity >= 1.0 {
                            blocked = true;
                            return true;
                        }
                        acc.add(seg.strand, seg.opacity);
                    }
                }
                false
            }
            Prim::Tri { tri, .. } => {
                if let Some(t) = tri_hit(tri, origin, dir) {
                    if t > tmin && t < tmax {
                        blocked = true;
                        return true;
                    }
                }
                false
            }
        });
        if blocked {
            0.0
        } else {
            acc.transmittance()
        }
    }

    /// Same result as [`RtScene::transmittance_range`] by testing every
    /// primitive (no BVH); used to validate the BVH.
    pub fn transmittance_brute_force(
        &self,
        origin: Vec3,
        dir: Vec3,
        t_min: f32,
        t_max: f32,
        ignore_strand: Option<u32>,
    ) -> f32 {
        let (tmin, tmax) = (t_min as f64, t_max as f64);
        for tri in &self.triangles {
            if let Some(t) = tri_hit(tri, origin, dir) {
                if t > tmin && t < tmax {
                    return 0.0;
                }
            }
        }
        let mut acc = StrandAccum::new();
        for seg in &self.segments {
            if Some(seg.strand) == ignore_strand || seg.opacity <= 0.0 {
                continue;
            }
            if let Some((a, b)) = seg_interval(seg, origin, dir) {
                if a < tmax && b > tmin {
                    if seg.opacity >= 1.0 {
                        return 0.0;
                    }
                    acc.add(seg.strand, seg.opacity);
                }
            }
        }
        acc.transmittance()
    }

    /// Same result as [`RtScene::closest_hit_range`] by testing every
    /// primitive (no BVH); used to validate the BVH.
    pub fn closest_hit_brute_force(
        &self,
        origin: Vec3,
        dir: Vec3,
        t_min: f32,
        t_max: f32,
    ) -> Option<(f32, Hit)> {
        let mut best = ClosestHit::new(t_max);
        for (index, seg) in self.segments.iter().enumerate() {
            best.segment(seg, index, origin, dir, t_min as f64);
        }
        for (index, tri) in self.triangles.iter().enumerate() {
            best.triangle(tri, index, origin, dir, t_min as f64);
        }
        best.result()
    }

    /// Nearest capsule surface or triangle with `T_MIN < t < t_max`.
    ///
    /// For a capsule the hit is its entry point; if the origin is inside the
    /// capsule, the exit point is reported instead.
    pub fn closest_hit(&self, origin: Vec3, dir: Vec3, t_max: f32) -> Option<(f32, Hit)> {
        self.closest_hit_range(origin, dir, T_MIN, t_max)
    }

    /// As [`RtScene::closest_hit`] with an explicit `t_min`.
    pub fn closest_hit_range(
        &self,
        origin: Vec3,
        dir: Vec3,
        t_min: f32,
        t_max: f32,
    ) -> Option<(f32, Hit)> {
        let tmin = t_min as f64;
        let mut best = ClosestHit::new(t_max);
        self.traverse(origin, dir, t_max, |prim, tm| {
            match prim {
                Prim::Seg { index, seg } => best.segment(seg, *index as usize, origin, dir, tmin),
                Prim::Tri { index, tri } => best.triangle(tri, *index as usize, origin, dir, tmin),
            }
            // Conservative f32 bound for culling boxes.
            *tm = tm.min((best.t * (1.0 + 1e-6)) as f32);
            false
        });
        best.result()
    }

    /// As [`RtScene::closest_hit_range`], but only segments for which
    /// `keep_segment` returns `true` can be hit (triangles always can). Used
    /// by the render host to look past strands it has already composited.
    pub fn closest_hit_filtered(
        &self,
        origin: Vec3,
        dir: Vec3,
        t_min: f32,
        t_max: f32,
        keep_segment: impl Fn(&RtSegment) -> bool,
    ) -> Option<(f32, Hit)> {
        let tmin = t_min as f64;
        let mut best = ClosestHit::new(t_max);
        self.traverse(origin, dir, t_max, |prim, tm| {
            match prim {
                Prim::Seg { index, seg } => {
                    if keep_segment(seg) {
                        best.segment(seg, *index as usize, origin, dir, tmin);
                    }
                }
                Prim::Tri { index, tri } => best.triangle(tri, *index as usize, origin, dir, tmin),
            }
            *tm = tm.min((best.t * (1.0 + 1e-6)) as f32);
            false
        });
        best.result()
    }

    /// Cosine-weighted hemisphere ambient occlusion at `p` with unit normal
    /// `n`: estimates `(1/pi) * integral V(w) cos(w, n) dw` with `rays`
    /// samples. No origin offset: rays start at `p`, with
    /// `t > 1e-4 * (1 + |p|)`.
    pub fn surface_ao(&self, p: Vec3, n: Vec3, rays: u32, point_index: u32, t_max: f32) -> f32 {
        if rays == 0 {
            return f32::NAN;
        }
        let n = n.normalize();
        let (b1, b2) = n.any_orthonormal_pair();
        let t_min = point_epsilon(p);
        let mut sum = 0.0f64;
        for i in 0..rays {
            let u = sample_2d(point_index, i, SEED_SURFACE_AO);
            let l = cosine_hemisphere_local(u);
            let d = (b1 * l.x + b2 * l.y + n * l.z).normalize();
            sum += self.transmittance_range(p, d, t_min, t_max, None) as f64;
        }
        (sum / rays as f64) as f32
    }

    /// Strand ambient occlusion at `p` with unit `tangent`: visibility over
    /// the full sphere weighted by `sin(angle(w, tangent))`, normalised by
    /// `integral sin dw = pi^2`. Directions are importance-sampled exactly
    /// from that lobe, so this is the plain mean transmittance.
    pub fn strand_ao(
        &self,
        p: Vec3,
        tangent: Vec3,
        rays: u32,
        point_index: u32,
        t_max: f32,
        ignore_strand: Option<u32>,
    ) -> f32 {
        if rays == 0 {
            return f32::NAN;
        }
        let t_min = point_epsilon(p);
        let mut sum = 0.0f64;
        for i in 0..rays {
            let u = sample_2d(point_index, i, SEED_STRAND_AO);
            let d = sample_strand_lobe(tangent, u);
            sum += self.transmittance_range(p, d, t_min, t_max, ignore_strand) as f64;
        }
        (sum / rays as f64) as f32
    }

    /// Uniformly samples the hemisphere around `axis` (or the full sphere
    /// when `both_hemispheres`), bins each direction with `face_of`, and
    /// returns the per-bin mean transmittance (`NaN` for empty bins).
    #[allow(clippy::too_many_arguments)]
    pub fn binned_visibility(
        &self,
        p: Vec3,
        axis: Vec3,
        both_hemispheres: bool,
        rays: u32,
        point_index: u32,
        t_max: f32,
        ignore_strand: Option<u32>,
        face_of: &dyn Fn(Vec3) -> usize,
        face_count: usize,
    ) -> Vec<f32> {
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
            sum[face] += self.transmittance_range(p, d, t_min, t_max, ignore_strand) as f64;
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
}

/// Self-intersection epsilon for rays starting exactly at `p`.
fn point_epsilon(p: Vec3) -> f32 {
    1e-4 * (1.0 + p.length())
}

/// Builds the subtree over `prims` (which start at `offset` in the final
/// primitive order); returns its bounds and reference.
fn build_node(
    pairs: &mut Vec<NodePair>,
    prims: &mut [BuildPrim],
    offset: usize,
    depth: u32,
) -> (Vec3, Vec3, ChildRef) {
    let mut bmin = Vec3::splat(f32::INFINITY);
    let mut bmax = Vec3::splat(f32::NEG_INFINITY);
    let mut cmin = Vec3::splat(f32::INFINITY);
    let mut cmax = Vec3::splat(f32::NEG_INFINITY);
    for p in prims.iter() {
        bmin = bmin.min(p.bmin);
        bmax = bmax.max(p.bmax);
        cmin = cmin.min(p.centroid);
        cmax = cmax.max(p.centroid);
    }
    let n = prims.len();
    let leaf = (
        bmin,
        bmax,
        ChildRef {
            start: offset as u32,
            count: n as u32,
        },
    );
    if n <= 1 {
        return leaf;
    }

    // Binned SAH over all three axes.
    let mut best: Option<(f32, usize, usize)> = None; // (cost, axis, split bin)
    if depth < SAH_MAX_DEPTH {
        for axis in 0..3 {
            let lo = axis_of(cmin, axis);
            let ext = axis_of(cmax, axis) - lo;
            if ext <= 0.0 || !ext.is_finite() {
                continue;
            }
            let scale = SAH_BINS as f32 / ext;
            let mut counts = [0usize; SAH_BINS];
            let mut bb = [(Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)); SAH_BINS];
            for p in prims.iter() {
                let b = (((axis_of(p.centroid, axis) - lo) * scale) as usize).min(SAH_BINS - 1);
                counts[b] += 1;
                bb[b].0 = bb[b].0.min(p.bmin);
                bb[b].1 = bb[b].1.max(p.bmax);
            }
            // Right-to-left sweep.
            let mut right_cost = [0.0f32; SAH_BINS];
            let mut rmin = Vec3::splat(f32::INFINITY);
            let mut rmax = Vec3::splat(f32::NEG_INFINITY);
            let mut rc = 0usize;
            for b in (1..SAH_BINS).rev() {
                rmin = rmin.min(bb[b].0);
                rmax = rmax.max(bb[b].1);
                rc += counts[b];
                right_cost[b] = if rc > 0 {
                    half_area(rmin, rmax) * rc as f32
                } else {
                    0.0
                };
            }
            let mut lmin = Vec3::splat(f32::INFINITY);
            let mut lmax = Vec3::splat(f32::NEG_INFINITY);
            let mut lc = 0usize;
            for b in 0..SAH_BINS - 1 {
                lmin = lmin.min(bb[b].0);
                lmax = lmax.max(bb[b].1);
                lc += counts[b];
                if lc == 0 || lc == n {
                    continue;
                }
                let cost = half_area(lmin, lmax) * lc as f32 + right_cost[b + 1];
                let better = match best {
                    Some((c, _, _)) => cost < c,
                    None => true,
                };
                if better {
                    best = Some((cost, axis, b + 1));
                }
            }
        }
    }

    let mid = match best {
        Some((cost, axis, split)) => {
            let area = half_area(bmin, bmax).max(f32::MIN_POSITIVE);
            let split_cost = SAH_TRAVERSAL_COST + cost / area;
            if n <= MAX_LEAF && n as f32 <= split_cost {
                return leaf;
            }
            let lo = axis_of(cmin, axis);
            let scale = SAH_BINS as f32 / (axis_of(cmax, axis) - lo);
            let mut i = 0;
            let mut j = n;
            while i < j {
                let b =
                    (((axis_of(prims[i].centroid, axis) - lo) * scale) as usize).min(SAH_BINS - 1);
                if b < split {
                    i += 1;
                } else {
                    j -= 1;
                    prims.swap(i, j);
                }
            }
            if i == 0 || i == n {
                median_split(prims, cmin, cmax)
            } else {
                i
            }
        }
        None => {
            if n <= MAX_LEAF {
                return leaf;
            }
            median_split(prims, cmin, cmax)
        }
    };

    let index = pairs.len();
    pairs.push(NodePair {
        bmin: [Vec3::ZERO; 2],
        bmax: [Vec3::ZERO; 2],
        child: [ChildRef::default(); 2],
    });
    let (a, b) = prims.split_at_mut(mid);
    let l = build_node(pairs, a, offset, depth + 1);
    let r = build_node(pairs, b, offset + mid, depth + 1);
    pairs[index] = NodePair {
        bmin: [l.0, r.0],
        bmax: [l.1, r.1],
        child: [l.2, r.2],
    };
    (
        bmin,
        bmax,
        ChildRef {
            start: index as u32,
            count: 0,
        },
    )
}

fn pack_leaf(r: ChildRef) -> u32 {
    debug_assert!((1..=8).contains(&r.count) && (r.start as usize) < MAX_REFS);
    LEAF_BIT | (r.start << 3) | (r.count - 1)
}

/// Collapses the binary subtree rooted at `pairs[pair]` (bounds
/// `bmin..bmax`) into 4-wide quantized nodes; returns the node index.
fn collapse(pairs: &[NodePair], pair: u32, bmin: Vec3, bmax: Vec3, out: &mut Vec<QNode>) -> u32 {
    let p = &pairs[pair as usize];
    let mut kids = [(Vec3::ZERO, Vec3::ZERO, ChildRef::default()); 4];
    kids[0] = (p.bmin[0], p.bmax[0], p.child[0]);
    kids[1] = (p.bmin[1], p.bmax[1], p.child[1]);
    let mut len = 2;
    // Open the interior child with the largest surface area until 4 kids.
    while len < 4 {
        let mut best: Option<(usize, f32)> = None;
        for (k, kid) in kids[..len].iter().enumerate() {
            if kid.2.count == 0 {
                let a = half_area(kid.0, kid.1);
                if best.map_or(true, |(_, ba)| a > ba) {
                    best = Some((k, a));
                }
            }
        }
        let Some((k, _)) = best else { break };
        let q = &pairs[kids[k].2.start as usize];
        kids[k] = (q.bmin[0], q.bmax[0], q.child[0]);
        kids[len] = (q.bmin[1], q.bmax[1], q.child[1]);
        len += 1;
    }
    let index = out.len();
    out.push(QNode {
        origin: [0.0; 3],
        scale: [0.0; 3],
        qlo: [[255; 4]; 3],
        qhi: [[0; 4]; 3],
        child: [EMPTY_CHILD; 4],
    });
    let mut node = QNode {
        origin: bmin.to_array(),
        scale: [0.0; 3],
        qlo: [[255; 4]; 3],
        qhi: [[0; 4]; 3],
        child: [EMPTY_CHILD; 4],
    };
    for axis in 0..3 {
        let org = axis_of(bmin, axis);
        let top = axis_of(bmax, axis);
        let mut sc = ((top - org) / 255.0).max(f32::MIN_POSITIVE);
        while org + 255.0 * sc < top {
            sc = f32::from_bits(sc.to_bits() + 1);
        }
        node.scale[axis] = sc;
        for (k, kid) in kids[..len].iter().enumerate() {
            let (lo, hi) = (axis_of(kid.0, axis), axis_of(kid.1, axis));
            let mut ql = ((lo - org) / sc).floor().clamp(0.0, 255.0) as u8;
            while ql > 0 && org + ql as f32 * sc > lo {
                ql -= 1;
            }
            let mut qh = ((hi - org) / sc).ceil().clamp(0.0, 255.0) as u8;
            while qh < 255 && org + qh as f32 * sc < hi {
                qh += 1;
            }
            node.qlo[axis][k] = ql;
            node.qhi[axis][k] = qh;
        }
    }
    for (k, kid) in kids[..len].iter().enumerate() {
        node.child[k] = if kid.2.count > 0 {
            pack_leaf(kid.2)
        } else {
            collapse(pairs, kid.2.start, kid.0, kid.1, out)
        };
    }
    out[index] = node;
    index as u32
}

/// Object-median split along the largest centroid extent.
fn median_split(prims: &mut [BuildPrim], cmin: Vec3, cmax: Vec3) -> usize {
    let e = cmax - cmin;
    let axis = if e.x >= e.y && e.x >= e.z {
        0
    } else if e.y >= e.z {
        1
    } else {
        2
    };
    let mid = prims.len() / 2;
    prims.select_nth_unstable_by(mid, |a, b| {
        axis_of(a.centroid, axis).total_cmp(&axis_of(b.centroid, axis))
    });
    mid
}

// ---------------------------------------------------------------------------
// Deterministic sampling.
// ---------------------------------------------------------------------------

/// lowbias32 integer hash (Chris Wellons).
pub fn hash_u32(x: u32) -> u32 {
    let mut x = x;
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^= x >> 16;
    x
}

/// Second Sobol dimension (generator: upper-triangular Pascal matrix mod 2).
fn sobol_dim1(i: u32) -> u32 {
    let mut v = 1u32 << 31;
    let mut r = 0u32;
    let mut i = i;
    while i != 0 {
        if i & 1 != 0 {
            r ^= v;
        }
        i >>= 1;
        v ^= v >> 1;
    }
    r
}

/// Hash-based nested uniform (Owen) scramble of a 32-bit fixed-point value
/// (Laine-Karras style permutation on the bit-reversed value, constants by
/// Vegdahl). Preserves the (t, m, s)-net property.
fn owen_scramble(x: u32, seed: u32) -> u32 {
    let mut x = x.reverse_bits();
    x ^= x.wrapping_mul(0x3d20_adea);
    x = x.wrapping_add(seed);
    x = x.wrapping_mul((seed >> 16) | 1);
    x ^= x.wrapping_mul(0x0552_6c56);
    x ^= x.wrapping_mul(0x53a2_2864);
    x.reverse_bits()
}

fn unit_f32(x: u32) -> f32 {
    (x >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// 2D sample `sample_index` for point `point_index`: Owen-scrambled Sobol
/// (dimensions 0 and 1) with a scramble seed hashed from the point and
/// `seed`. Each point's first `2^k` samples form a (0, k, 2)-net. In `[0, 1)^2`.
pub fn sample_2d(point_index: u32, sample_index: u32, seed: u32) -> (f32, f32) {
    let s = hash_u32(point_index ^ hash_u32(seed.wrapping_add(0x9e37_79b9)));
    let s0 = hash_u32(s ^ 0xa511_e9b3);
    let s1 = hash_u32(s.wrapping_add(0x63d8_3595));
    let x = owen_scramble(sample_index.reverse_bits(), s0);
    let y = owen_scramble(sobol_dim1(sample_index), s1);
    (unit_f32(x), unit_f32(y))
}

/// Cosine-weighted hemisphere direction around +z.
pub fn cosine_hemisphere_local(u: (f32, f32)) -> Vec3 {
    let r = u.0.sqrt();
    let phi = std::f32::consts::TAU * u.1;
    Vec3::new(r * phi.cos(), r * phi.sin(), (1.0 - u.0).max(0.0).sqrt())
}

/// Uniform hemisphere direction around +z (z in (0, 1]).
pub fn uniform_hemisphere_local(u: (f32, f32)) -> Vec3 {
    let z = 1.0 - u.0;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = std::f32::consts::TAU * u.1;
    Vec3::new(r * phi.cos(), r * phi.sin(), z)
}

/// Uniform sphere direction (z in (-1, 1]).
pub fn uniform_sphere_local(u: (f32, f32)) -> Vec3 {
    let z = 1.0 - 2.0 * u.0;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = std::f32::consts::TAU * u.1;
    Vec3::new(r * phi.cos(), r * phi.sin(), z)
}

/// Inverse CDF of the polar angle for the solid-angle density
/// `sin(theta) / pi^2`: theta has pdf `(2/pi) sin^2(theta)` on `[0, pi]`,
/// CDF `(2 theta - sin(2 theta)) / (2 pi)`. Safeguarded Newton in f64.
pub fn strand_lobe_theta(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    let (uu, flip) = if u > 0.5 { (1.0 - u, true) } else { (u, false) };
    // Solve g(x) = x - sin x = c for x = 2 theta in [0, pi].
    let c = 2.0 * PI64 * uu;
    let (mut lo, mut hi) = (0.0f64, PI64);
    let mut x = (6.0 * c).cbrt().min(PI64);
    for _ in 0..100 {
        let f = x - x.sin() - c;
        if f > 0.0 {
            hi = x;
        } else {
            lo = x;
        }
        let df = 1.0 - x.cos();
        let mut xn = if df > 0.0 {
            x - f / df
        } else {
            0.5 * (lo + hi)
        };
        if !(xn > lo && xn < hi) {
            xn = 0.5 * (lo + hi);
        }
        let done = (xn - x).abs() <= 1e-15 * (1.0 + x) || hi - lo <= 1e-15;
        x = xn;
        if done {
            break;
        }
    }
    let theta = 0.5 * x;
    if flip {
        PI64 - theta
    } else {
        theta
    }
}

/// Direction drawn from the density `sin(angle(w, tangent)) / pi^2`.
pub fn sample_strand_lobe(tangent: Vec3, u: (f32, f32)) -> Vec3 {
    let t = tangent.normalize();
    let (b1, b2) = t.any_orthonormal_pair();
    let theta = strand_lobe_theta(u.0 as f64);
    let phi = std::f64::consts::TAU * u.1 as f64;
    let (st, ct) = theta.sin_cos();
    let (sp, cp) = phi.sin_cos();
    let d = t.as_dvec3() * ct + (b1.as_dvec3() * cp + b2.as_dvec3() * sp) * st;
    d.normalize().as_vec3()
}
