//! The spatial hierarchy of a prepared scene: a bounding volume hierarchy over segments (and
//! one over triangles), whose nodes also carry far-field statistics so that a distant cluster
//! of thin segments can be projected as one density instead of segment by segment.

use glam::Vec3;

/// A BVH node. An inner node's children are nodes `first` and `first + 1`; a leaf holds
/// primitives `first .. first + count` of the reordered primitive array.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Node {
    /// Box minimum corner.
    pub min: Vec3,
    /// Box maximum corner.
    pub max: Vec3,
    /// First child (inner) or first primitive (leaf).
    pub first: u32,
    /// Primitive count; 0 for an inner node.
    pub count: u32,
}

impl Node {
    /// Whether this node is a leaf.
    #[inline]
    pub fn is_leaf(&self) -> bool {
        self.count > 0
    }
    /// Squared distance from `p` to the box (0 inside).
    #[inline]
    pub fn distance_sq(&self, p: Vec3) -> f32 {
        let d = (self.min - p).max(p - self.max).max(Vec3::ZERO);
        d.length_squared()
    }
    /// The largest value of `axis · (x - p)` over the box.
    #[inline]
    pub fn max_height(&self, p: Vec3, axis: Vec3) -> f32 {
        // The farthest corner directly: centre plus extent cancels catastrophically for a box
        // far wider than the distances that matter (a vertex 1e9 away culled everything).
        let corner = Vec3::select(axis.cmpgt(Vec3::ZERO), self.max, self.min);
        axis.dot(corner - p)
    }
    /// Whether the ray from `o` along the direction whose reciprocal is `inv` meets the box
    /// between distances 0 and `t_max` (slab test).
    #[inline]
    pub fn ray_enters(&self, o: Vec3, inv: Vec3, t_max: f32) -> bool {
        let (a, b) = ((self.min - o) * inv, (self.max - o) * inv);
        let near = a.min(b).max_element().max(0.0);
        let far = a.max(b).min_element().min(t_max);
        near <= far
    }
}

/// Depth-first walk from the root: `visit(index, node)` handles a node (a leaf's primitives
/// included) and returns whether to descend into its children (ignored for leaves).
pub fn walk(nodes: &[Node], stack: &mut Vec<u32>, mut visit: impl FnMut(usize, &Node) -> bool) {
    stack.clear();
    if !nodes.is_empty() {
        stack.push(0);
    }
    while let Some(i) = stack.pop() {
        let n = &nodes[i as usize];
        if visit(i as usize, n) && !n.is_leaf() {
            stack.push(n.first + 1);
            stack.push(n.first);
        }
    }
}

/// Primitives per leaf at most. Eight rather than four halves the nodes and their cluster
/// statistics (0.35 instead of 0.69 nodes per segment: a 100,000-strand scene retains 240 MB
/// instead of 320 MB) at no cost per query (callgrind: -0.4% on the built-in scene).
const LEAF_SIZE: usize = 8;

/// Build a BVH over primitives with the given boxes. Returns the nodes (root first) and the
/// primitive order (`order[i]` = original index of the i-th primitive in leaf order).
/// Splits the longest axis of the centroids' bounds at its middle (the object median when
/// that leaves a side empty): hair segments are small and evenly sized, where such a split is
/// as good as SAH, and a two-pointer partition builds in linear-log time with no sort.
///
/// `bounds(i)` gives primitive `i`'s box, computed on demand: a table of boxes for millions of
/// segments would be most of a build's peak memory.
pub fn build(count: usize, bounds: impl Fn(usize) -> (Vec3, Vec3)) -> (Vec<Node>, Vec<u32>) {
    let mut order: Vec<u32> = (0..count as u32).collect();
    let centroids: Vec<Vec3> = (0..count)
        .map(|i| {
            let (a, b) = bounds(i);
            (a + b) * 0.5
        })
        .collect();
    let mut nodes = Vec::with_capacity(2 * count / LEAF_SIZE + 1);
    nodes.push(Node {
        min: Vec3::ZERO,
        max: Vec3::ZERO,
        first: 0,
        count: 0,
    });
    if count == 0 {
        return (Vec::new(), order);
    }
    // Iterative build: (node index, start, end).
    let mut work = vec![(0usize, 0usize, count)];
    while let Some((ni, start, end)) = work.pop() {
        let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        let (mut clo, mut chi) = (lo, hi);
        for &i in &order[start..end] {
            let (a, b) = bounds(i as usize);
            lo = lo.min(a);
            hi = hi.max(b);
            let c = centroids[i as usize];
            clo = clo.min(c);
            chi = chi.max(c);
        }
        nodes[ni].min = lo;
        nodes[ni].max = hi;
        let n = end - start;
        let ext = chi - clo;
        if n <= LEAF_SIZE || ext.max_element() <= 0.0 {
            nodes[ni].first = start as u32;
            nodes[ni].count = n as u32;
            continue;
        }
        let axis = if ext.x >= ext.y && ext.x >= ext.z {
            0
        } else if ext.y >= ext.z {
            1
        } else {
            2
        };
        let key = |i: u32| centroids[i as usize][axis];
        let split = 0.5 * (clo[axis] + chi[axis]);
        // Two-pointer partition: keys below the split to the front.
        let (mut i, mut j) = (start, end);
        while i < j {
            if key(order[i]) < split {
                i += 1;
            } else {
                j -= 1;
                order.swap(i, j);
            }
        }
        let mut mid = i;
        if mid == start || mid == end {
            mid = start + n / 2;
            order[start..end]
                .select_nth_unstable_by(mid - start, |x, y| key(*x).total_cmp(&key(*y)));
        }
        let left = nodes.len();
        nodes[ni].first = left as u32;
        nodes[ni].count = 0;
        for _ in 0..2 {
            nodes.push(Node {
                min: Vec3::ZERO,
                max: Vec3::ZERO,
                first: 0,
                count: 0,
            });
        }
        work.push((left + 1, mid, end));
        work.push((left, start, mid));
    }
    (nodes, order)
}

/// Far-field statistics of a node's segments.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Cluster {
    /// `Σ α w L`: opacity times projected area of the segments, seen broadside.
    pub sigma: f32,
    /// Centre: the `α w L`-weighted mean of the segment midpoints.
    pub center: Vec3,
    /// Radius of a sphere about `center` that holds the node's box.
    pub radius: f32,
    /// `α w L`-weighted mean of `d dᵀ` over unit segment directions: xx, yy, zz, xy, xz, yz.
    /// For a view direction `v`, `sqrt(1 - vᵀ T v)` estimates the mean `sin` between the
    /// segments and `v`, which scales their apparent area.
    pub tensor: [f32; 6],
}

/// Compute every node's cluster statistics bottom-up from per-primitive `(midpoint, sigma,
/// unit direction)`, `prim(i)` for the `i`-th primitive in leaf order.
pub fn clusters(nodes: &[Node], prim: impl Fn(usize) -> (Vec3, f32, Vec3)) -> Vec<Cluster> {
    let mut out = vec![Cluster::default(); nodes.len()];
    // Children always come after their parent, so a reverse sweep is bottom-up.
    for ni in (0..nodes.len()).rev() {
        let n = nodes[ni];
        let (mut sigma, mut center, mut t) = (0.0f32, Vec3::ZERO, [0.0f32; 6]);
        let mut add = |s: f32, c: Vec3, tt: [f32; 6]| {
            sigma += s;
            center += c * s;
            for k in 0..6 {
                t[k] += tt[k] * s;
            }
        };
        if n.is_leaf() {
            for i in n.first as usize..(n.first + n.count) as usize {
                let (m, s, d) = prim(i);
                add(s, m, crate::math::outer(d));
            }
        } else {
            for c in [n.first as usize, n.first as usize + 1] {
                let cl = out[c];
                add(cl.sigma, cl.center, cl.tensor);
            }
        }
        let center = if sigma > 0.0 {
            center / sigma
        } else {
            (n.min + n.max) * 0.5
        };
        let corner = (center - n.min).abs().max((n.max - center).abs());
        out[ni] = Cluster {
            sigma,
            center,
            radius: corner.length(),
            tensor: if sigma > 0.0 { t.map(|x| x / sigma) } else { t },
        };
    }
    out
}
