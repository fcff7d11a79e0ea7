//! A prepared scene: strands and triangles held once, with hierarchies, answering per-point
//! visibility queries; and what a shader needs from the faces.

use crate::accel::{self, Cluster, Node};
use crate::density::DensityGrid;
use crate::enclosure::{self, adjacency};
use crate::igloo::Layout;
use crate::occluders::Occluders;
use crate::primitives::{
    distance_sq_to_segment, end_flags, PointKind, Segment, ShadingPoint, Triangle,
};
use crate::projection::Frame;
use crate::query::{check_query, Options, Query, Stats, Workspace};
use crate::strands::Strands;
use crate::Error;
use glam::Vec3;
use rayon::prelude::*;

/// Size limits checked before anything is allocated for a scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Limits {
    /// Most strand vertices.
    pub max_points: usize,
    /// Most triangles.
    pub max_triangles: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_points: 1 << 28,
            max_triangles: 1 << 26,
        }
    }
}

/// Strands and opaque triangles prepared for visibility queries. Immutable once built, so one
/// scene may serve any number of threads.
#[derive(Clone, Debug)]
pub struct Scene {
    segments: Vec<Segment>,
    segment_strand: Vec<u32>,
    segment_id: Vec<u32>,
    segment_ends: Vec<u8>,
    segment_nodes: Vec<Node>,
    clusters: Vec<Cluster>,
    triangles: Vec<Triangle>,
    /// Per triangle and edge (corner `k` to `k + 1`): the triangle across it, as
    /// `index << 1 | reversed`, or `u32::MAX` (a border, or an edge of more than two).
    triangle_neighbours: Vec<[u32; 3]>,
    /// Per triangle: the closed mesh it belongs to, or `enclosure::NONE`; empty if none is.
    triangle_mesh: Vec<u32>,
    triangle_nodes: Vec<Node>,
    /// Per triangle node: a cone bounding its triangles' normals, to cull whole nodes that
    /// face away from the point.
    triangle_cones: Vec<Option<accel::NormalCone>>,
    density: Option<DensityGrid>,
}

impl Scene {
    /// Prepare a scene. Strands are validated ([`Strands::validate`]) and cut into segments;
    /// segment ids are their order in `strands` (strand by strand).
    pub fn new(strands: Strands, triangles: Vec<Triangle>) -> Result<Scene, Error> {
        Self::with_limits(strands, triangles, Limits::default())
    }

    /// [`Scene::new`] with explicit size limits.
    pub fn with_limits(
        strands: Strands,
        triangles: Vec<Triangle>,
        limits: Limits,
    ) -> Result<Scene, Error> {
        if strands.points.len() > limits.max_points {
            return Err(Error::invalid(format!(
                "{} strand points exceed the limit of {}",
                strands.points.len(),
                limits.max_points
            )));
        }
        if triangles.len() > limits.max_triangles {
            return Err(Error::invalid(format!(
                "{} triangles exceed the limit of {}",
                triangles.len(),
                limits.max_triangles
            )));
        }
        strands.validate()?;
        triangles.iter().try_for_each(Triangle::validate)?;
        // Built for a small peak: the strands are dropped once their segments are out, boxes
        // and cluster inputs are computed on demand, and the arrays go into leaf order in place.
        let (mut segment_strand, mut segments): (Vec<u32>, Vec<Segment>) =
            strands.segments().unzip();
        drop(strands);
        let mut segment_ends: Vec<u8> = (0..segments.len())
            .map(|i| end_flags(&segment_strand, i))
            .collect();
        let (segment_nodes, order) = accel::build(segments.len(), |i| {
            let s = &segments[i];
            let r = Vec3::splat(s.width * 0.5);
            (s.p0.min(s.p1) - r, s.p0.max(s.p1) + r)
        });
        let mut done = Vec::new();
        permute(&mut segments, &order, &mut done);
        permute(&mut segment_strand, &order, &mut done);
        permute(&mut segment_ends, &order, &mut done);
        drop(done);
        let clusters = accel::clusters(&segment_nodes, |i| {
            let s = &segments[i];
            let d = s.p1 - s.p0;
            let l = d.length();
            let dir = if l > 0.0 { d / l } else { Vec3::X };
            ((s.p0 + s.p1) * 0.5, s.opacity * s.width * l, dir)
        });
        let (triangle_nodes, torder) = accel::build(triangles.len(), |i| {
            let v = &triangles[i].v;
            (v[0].min(v[1]).min(v[2]), v[0].max(v[1]).max(v[2]))
        });
        let triangles: Vec<Triangle> = torder.iter().map(|&i| triangles[i as usize]).collect();
        let triangle_neighbours = adjacency(&triangles);
        let triangle_mesh = enclosure::closed_meshes(&triangles, &triangle_neighbours);
        let triangle_cones = accel::normal_cones(&triangle_nodes, |i| {
            let [a, b, c] = triangles[i].v;
            (!triangles[i].two_sided).then(|| (b - a).cross(c - a))
        });
        Ok(Scene {
            segments,
            segment_strand,
            segment_id: order,
            segment_ends,
            segment_nodes,
            clusters,
            triangles,
            triangle_neighbours,
            triangle_mesh,
            triangle_nodes,
            triangle_cones,
            density: None,
        })
    }

    /// Add a density grid of the strands for the far field ([`Options::density_beyond`]), with
    /// `resolution` voxels (at most [`crate::density::MAX_RESOLUTION`]) along the longest side
    /// of the strands' bounds.
    pub fn with_density(mut self, resolution: u32) -> Scene {
        self.build_density(resolution);
        self
    }

    /// [`Scene::with_density`] in place (replacing any grid the scene had).
    pub fn build_density(&mut self, resolution: u32) {
        self.density = Some(DensityGrid::new(&self.segments, resolution));
    }

    /// The density grid, if the scene has one.
    pub fn density(&self) -> Option<&DensityGrid> {
        self.density.as_ref()
    }

    /// Half the diagonal of the strands' bounding box (their segments' end points), the
    /// length [`Options::preset`] scales its distances by; 0 without strands.
    pub fn hair_radius(&self) -> f32 {
        let (lo, hi) = self.segments.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), s| (lo.min(s.p0).min(s.p1), hi.max(s.p0).max(s.p1)),
        );
        if self.segments.is_empty() {
            0.0
        } else {
            0.5 * (hi - lo).length()
        }
    }

    /// Number of segments.
    pub fn segment_count(&self) -> usize {
        self.segments.len()
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    /// The segments in the order they were given (strand by strand, root to tip), each with
    /// its strand's index.
    pub(crate) fn segments_in_input_order(&self) -> Vec<(u32, Segment)> {
        let mut out: Vec<(u32, u32, Segment)> = (self.segment_id.iter())
            .zip(&self.segment_strand)
            .zip(&self.segments)
            .map(|((&id, &strand), &segment)| (id, strand, segment))
            .collect();
        out.sort_unstable_by_key(|e| e.0);
        out.into_iter().map(|(_, strand, s)| (strand, s)).collect()
    }

    /// The point nearest `p` on a segment's centreline within `radius` of it: the segment's
    /// input-order index (ties to the lowest) and where along it, `0..=1`. `stack` is scratch.
    pub(crate) fn nearest_segment_point(
        &self,
        p: Vec3,
        radius: f32,
        stack: &mut Vec<u32>,
    ) -> Option<(u32, f32)> {
        let mut best: Option<(f32, u32, f32)> = None;
        let mut reach = radius * radius;
        accel::walk(&self.segment_nodes, stack, |_, n| {
            // Not `>=`: a segment as near as the best so far may still win on its index.
            if n.distance_sq(p) > reach {
                return false;
            }
            if n.is_leaf() {
                for i in n.first as usize..(n.first + n.count) as usize {
                    let s = &self.segments[i];
                    let d = s.p1 - s.p0;
                    // Coordinates near f32's range overflow here (an infinite length, a NaN
                    // fraction): such a segment is at its first point, infinitely far.
                    let u = match d.length_squared() {
                        l if l > 0.0 => ((p - s.p0).dot(d) / l).clamp(0.0, 1.0),
                        _ => 0.0,
                    };
                    let u = if u.is_nan() { 0.0 } else { u };
                    let d2 = (s.p0 + d * u - p).length_squared();
                    let d2 = if d2.is_nan() { f32::INFINITY } else { d2 };
                    let id = self.segment_id[i];
                    let better = match best {
                        None => d2 <= reach,
                        Some((b, bid, _)) => d2 < b || (d2 == b && id < bid),
                    };
                    if better {
                        best = Some((d2, id, u));
                        reach = d2;
                    }
                }
            }
            true
        });
        best.map(|(_, id, u)| (id, u))
    }

    /// Per-face visibility at one point, written to `out` (`F` values per hemisphere; the point's
    /// frame is [`Frame::new`]`(position, axis, opts.seed, opts.rotate_frame)`).
    pub fn visibility(
        &self,
        layout: &Layout,
        point: ShadingPoint,
        opts: &Options,
        ws: &mut Workspace,
        out: &mut [f32],
    ) -> Result<Stats, Error> {
        let (need, sub) = check_query(layout, &point, opts, out.len())?;
        let density = match (opts.density_beyond, &self.density) {
            (None, _) => None,
            (Some(r), Some(grid)) => Some((grid, r)),
            (Some(_), None) => {
                return Err(Error::invalid(
                    "density_beyond needs a scene built with Scene::with_density",
                ))
            }
        };
        let mut stack = std::mem::take(&mut ws.stack);
        let mut near = std::mem::take(&mut ws.near);
        let p = point.position;
        let surface = point.kind == PointKind::Surface;
        // Triangles count out to the AO radius; segments only to where the density takes over.
        let reach = opts
            .max_distance
            .min(density.map_or(f32::INFINITY, |d| d.1));
        let culled = |n: &Node, r_sq: f32| {
            (surface && n.max_height(p, point.axis) <= 0.0) || n.distance_sq(p) > r_sq
        };

        // A closed mesh the point lies behind (inside, for one wound outward) shows its back.
        let behind = enclosure::behind(
            p,
            &self.triangles,
            &self.triangle_mesh,
            &self.triangle_nodes,
            &mut stack,
        );
        let occluders = Occluders {
            triangles: &self.triangles,
            nodes: &self.triangle_nodes,
            mesh: &self.triangle_mesh,
            behind,
            max_distance: opts.max_distance,
        };
        let mut q = Query::new(layout, sub, point, opts, occluders, ws);
        // Whole nodes facing away are culled, as each of their triangles would be (unless the
        // point is behind a closed mesh, whose back faces then count).
        let away = |ni: usize, n: &Node| {
            behind == enclosure::NONE && self.triangle_cones[ni].is_some_and(|c| c.faces_away(n, p))
        };
        accel::walk(&self.triangle_nodes, &mut stack, |ni, n| {
            if culled(n, opts.max_distance * opts.max_distance) || away(ni, n) {
                return false;
            }
            if n.is_leaf() {
                for i in n.first..n.first + n.count {
                    let i = i as usize;
                    q.triangle(
                        &self.triangles[i],
                        Some((i as u32, &self.triangle_neighbours[i])),
                        behind != enclosure::NONE && self.triangle_mesh[i] == behind,
                    );
                }
            }
            true
        });
        q.begin_strands();
        // The strands whose capsule holds the point, before any segment is projected: the
        // nodes' boxes hold their segments' capsules, so only those holding the point matter.
        accel::walk(&self.segment_nodes, &mut stack, |_, n| {
            if n.distance_sq(p) > 0.0 {
                return false;
            }
            if n.is_leaf() {
                for i in n.first as usize..(n.first + n.count) as usize {
                    q.enclosing(&self.segments[i], self.segment_strand[i]);
                }
            }
            true
        });

        let far = opts
            .far_field
            .filter(|_| density.is_none())
            .map(|k| k * (std::f32::consts::TAU / layout.face_count() as f32).sqrt());
        // With a cap of `k` near segments, the walk is a search for the `k + 1` nearest (in a
        // max-heap of squared distances, as bits: non-negative floats order as their bits),
        // which narrows as it fills: the far field starts at the farthest of them, and the `k`
        // nearer ones are projected.
        let cap = opts.near_segments.filter(|_| density.is_some());
        let own = q.own_strand();
        near.clear();
        let mut seq = 0u32;
        let mut reach2 = reach * reach;
        accel::walk(&self.segment_nodes, &mut stack, |ni, n| {
            if culled(n, reach2) {
                return false;
            }
            if let Some(limit) = far {
                let c = &self.clusters[ni];
                let d = (c.center - p).length();
                if c.radius < limit * d && n.distance_sq(p) > 0.0 {
                    q.cluster(c.center, c.radius, c.sigma, &c.tensor);
                    return false;
                }
            }
            if !n.is_leaf() {
                return true;
            }
            for i in n.first as usize..(n.first + n.count) as usize {
                let Some(k) = cap else {
                    q.segment(
                        &self.segments[i],
                        self.segment_strand[i],
                        self.segment_id[i],
                        self.segment_ends[i],
                    );
                    continue;
                };
                // Segments that cannot show count for nothing: the point's own strand, and for
                // a surface point those wholly below its horizon.
                let seg = &self.segments[i];
                let below = |v: Vec3| (v - p).dot(point.axis) <= 0.0;
                if own == Some(self.segment_strand[i])
                    || (surface && below(seg.p0) && below(seg.p1))
                {
                    continue;
                }
                let d2 = distance_sq_to_segment(p, seg.p0, seg.p1);
                if !(d2 < reach2) {
                    continue;
                }
                near.push((d2.to_bits(), seq, i as u32));
                seq += 1;
                if near.len() > k as usize + 1 {
                    near.pop();
                }
                if near.len() == k as usize + 1 {
                    reach2 = f32::from_bits(near.peek().expect("full").0);
                }
            }
            true
        });
        let mut from = density.map(|d| d.1);
        if let Some(k) = cap {
            let top = near.peek().map(|n| n.0);
            let mut kept = std::mem::take(&mut near).into_vec();
            if let Some(r2) = top.filter(|_| kept.len() > k as usize) {
                // The (k + 1)-th nearest is the heap's top: the far field starts there, and
                // the segments nearer than it (all of them if it ties with others) are kept.
                kept.retain(|n| n.0 < r2);
                let r = f32::from_bits(r2).sqrt();
                q.set_clip_radius(r);
                from = Some(r);
            }
            // In the walk's order, as without the cap.
            kept.sort_unstable_by_key(|n| n.1);
            for &(_, _, i) in &kept {
                let i = i as usize;
                q.segment(
                    &self.segments[i],
                    self.segment_strand[i],
                    self.segment_id[i],
                    self.segment_ends[i],
                );
            }
            kept.clear();
            near = std::collections::BinaryHeap::from(kept);
        }
        if let (Some((grid, _)), Some(from)) = (density, from) {
            q.density(grid, from);
        }
        let stats = q.finish(&mut out[..need]);
        (ws.stack, ws.near) = (stack, near);
        Ok(stats)
    }

    /// Visibility at many points in parallel (rayon), `F * hemispheres` values per point laid
    /// end to end in `out` (every point must have the same kind). Bit-identical for any thread
    /// count: each point is computed alone, in a fixed order.
    pub fn visibility_batch(
        &self,
        layout: &Layout,
        points: &[ShadingPoint],
        opts: &Options,
        out: &mut [f32],
    ) -> Result<Stats, Error> {
        let Some(first) = points.first() else {
            return Ok(Stats::default());
        };
        let per = layout.face_count() * first.hemispheres();
        if points
            .iter()
            .any(|p| p.hemispheres() != first.hemispheres())
        {
            return Err(Error::invalid("a batch must hold points of one kind"));
        }
        if out.len() < per * points.len() {
            return Err(Error::BufferTooSmall {
                need: per * points.len(),
                got: out.len(),
            });
        }
        out[..per * points.len()]
            .par_chunks_mut(per)
            .zip(points.par_iter())
            .map_init(Workspace::default, |ws, (o, p)| {
                self.visibility(layout, *p, opts, ws, o)
            })
            .try_reduce(Stats::default, |a, b| {
                Ok(Stats {
                    segments: a.segments + b.segments,
                    clusters: a.clusters + b.clusters,
                    triangles: a.triangles + b.triangles,
                    cones: a.cones + b.cones,
                })
            })
    }
}

/// A face as a shader sees it, in world space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WorldFace {
    /// Unit centre direction.
    pub direction: Vec3,
    /// Solid angle, steradians.
    pub solid_angle: f32,
    /// `∫ ω dω` over the face (world space): `n · vector_integral` is the face's cosine-weighted
    /// solid angle for a unit normal `n` the face lies above.
    pub vector_integral: Vec3,
    /// `∫ sin(ω, axis) dω` over the face: the hair diffuse weight for a strand along the axis.
    pub sine_integral: f32,
    /// The face's ring, hemisphere 1's counted after hemisphere 0's. The faces of one ring lie
    /// at one angle from the axis: [`crate::Material::shade`] evaluates what depends on that
    /// angle alone once per run of faces of one ring.
    pub ring: u32,
}

/// The faces at a point in world space, in the order of the visibility values (hemisphere 0,
/// then hemisphere 1 for a strand point). `opts` must be those of the visibility query (its
/// seed and frame rotation fix the frame).
pub fn face_directions(layout: &Layout, point: ShadingPoint, opts: &Options) -> Vec<WorldFace> {
    let mut out = Vec::new();
    face_directions_into(layout, point, opts, &mut out);
    out
}

/// [`face_directions`] into a reused buffer (cleared first).
pub fn face_directions_into(
    layout: &Layout,
    point: ShadingPoint,
    opts: &Options,
    out: &mut Vec<WorldFace>,
) {
    let frame = Frame::new(point.position, point.axis, opts.seed, opts.rotate_frame);
    out.clear();
    let rings = layout.rings().len() as u32;
    for h in 0..point.hemispheres() {
        out.extend(layout.faces().iter().enumerate().map(|(i, f)| WorldFace {
            direction: frame.to_world(f.direction, h),
            solid_angle: f.solid_angle,
            vector_integral: frame.to_world(f.vector_integral, h),
            sine_integral: f.sine_integral,
            ring: h as u32 * rings + layout.ring_of_face(i) as u32,
        }));
    }
}

/// Ambient occlusion from per-face visibility: for a surface point the cosine-weighted mean
/// visibility over its hemisphere (`(1/π) ∫ V cos θ dω`); for a strand point the mean weighted
/// by the hair diffuse lobe `sin(ω, tangent)` over the sphere (`(1/π²) ∫ V sin dω`).
pub fn ambient_occlusion(layout: &Layout, point: ShadingPoint, visibility: &[f32]) -> f32 {
    let faces = layout.faces();
    let f = faces.len();
    match point.kind {
        PointKind::Surface => {
            visibility[..f]
                .iter()
                .zip(faces)
                .map(|(v, g)| v * g.vector_integral.z)
                .sum::<f32>()
                / std::f32::consts::PI
        }
        PointKind::Strand { .. } => {
            visibility[..2 * f]
                .iter()
                .zip(faces.iter().chain(faces))
                .map(|(v, g)| v * g.sine_integral)
                .sum::<f32>()
                / (std::f32::consts::PI * std::f32::consts::PI)
        }
    }
}

/// Reorder `v` in place so that `v[i]` becomes the old `v[order[i]]` (`order` a permutation),
/// following its cycles; `done` is scratch.
fn permute<T: Copy>(v: &mut [T], order: &[u32], done: &mut Vec<bool>) {
    done.clear();
    done.resize(v.len(), false);
    for start in 0..v.len() {
        if done[start] {
            continue;
        }
        let first = v[start];
        let mut j = start;
        loop {
            done[j] = true;
            let k = order[j] as usize;
            if k == start {
                v[j] = first;
                break;
            }
            v[j] = v[k];
            j = k;
        }
    }
}
