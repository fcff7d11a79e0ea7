//! The far field as a density: a mip pyramid of the strands' optical density on a regular grid,
//! traced per igloo face as a cone.
//!
//! Many thin segments, randomly placed, block a ray passing through a volume `V` that holds them
//! with probability density `Σ α w L sin γ / V` per unit length: the expected projected area
//! of their tubes, seen from the ray's direction, per unit volume. Level 0 holds `σ0 = Σ α w L / V`
//! per voxel; each level above halves the resolution by averaging. Every level also holds the
//! `α w L`-weighted mean of `d dᵀ` over segment directions, so that `σ(v) = σ0 sqrt(1 - vᵀ T v)`
//! estimates the density seen along a direction `v`. A face of angular size `a` is traced as a
//! cone: at distance `t` it is `t a` across, and samples the level whose voxels are that big,
//! so each step averages the density over the face's cross-section.
//!
//! Beer-Lambert's `exp(-σ t)` is the limit of strands much thinner than the face. Near the
//! point a strand covers a fair part of a face (a `0.012` strand fills three quarters of an
//! `F = 256` face at distance `0.1`), and what it leaves is `1 - α f`, as the near field
//! counts it, not `exp(-α f)`: each step's depth is scaled to match (see
//! `finite_width_factor`; with the strands' mean opacity and width, against a cone at least
//! as wide as a face of [`CALIBRATION_FACES`]). Without it the far field was too bright
//! against Embree by 0.001 to 0.003 AO.
//!
//! A face's visibility is the mean of `exp(-τ)` over the rays inside its cone, and `exp` is
//! convex: where the hair is clumped, or the cone straddles the edge of a lock, the rays that
//! pass between the clumps keep more light than `exp(-mean τ)` gives, and that far field
//! was too dark (on the ground under straight.hair's 10,000 clumped strands by 0.016 AO). So
//! every voxel above level 0 also holds how much the density around it varies across a
//! line through it ([`spread`]), beyond the variation that strands placed independently give
//! (they overlap as a product of layers, which is what the mean already gives). Along a cone
//! the steps' variances add up to a variance `v` of `τ`, and the face's depth is that of a
//! gamma-distributed `τ` of mean `m`: `(m² / v) ln(1 + v / m)` ([`effective_depth`]). On the
//! ground under straight.hair this took the bias from -0.013 to 0.000
//! (`tests/reference_clumped.rs`).

use crate::math::{outer, Tensor};
use crate::primitives::Segment;
use glam::{Mat4, UVec3, Vec3, Vec4};

/// The density pyramid of a set of strands. Level 0 holds densities alone; every level above
/// holds each voxel's density and tensor together ([`Voxel`]), one record per cone step and
/// lane. The records of all levels lie in one array, which a cone's steps index as they
/// change level.
#[derive(Clone, Debug)]
pub struct DensityGrid {
    origin: Vec3,
    /// Size of a level-0 voxel (level `i`'s are `2^i` times as large).
    voxel: f32,
    levels: Vec<LevelIndex>,
    /// Level 0's densities.
    sigma: Vec<f32>,
    /// Levels 1 and up.
    voxels: Vec<Voxel>,
    /// The `α w L`-weighted mean opacity and width of the strands, for
    /// [`finite_width_factor`].
    mean_opacity: f32,
    mean_width: f32,
}

/// One voxel above level 0: `(σ, xx, yy, zz)` and `(xy, xz, yz, W)`, its density, the mean
/// direction tensor of what it holds and its spread `W` ([`spread`]), as two aligned four-lane
/// loads.
#[derive(Clone, Copy, Debug)]
struct Voxel {
    a: Vec4,
    b: Vec4,
}

/// Where one level lies in [`DensityGrid`]'s arrays.
#[derive(Clone, Copy, Debug)]
struct LevelIndex {
    dims: UVec3,
    /// Level-0 voxel coordinates to this level's.
    scale: f32,
    /// Strides of y and z in this level's voxels.
    sy: u32,
    sz: u32,
    /// The records read at this level, in [`DensityGrid::voxels`]: its own, except that level
    /// 0 reads level 1's tensors, at coordinates halved (`record_scale` 1/2).
    record: u32,
    ry: u32,
    rz: u32,
    record_scale: f32,
}

/// Most voxels along the longest side of level 0.
pub const MAX_RESOLUTION: u32 = 512;

/// The igloo resolution at which `finite_width_factor` was calibrated against ray tracing:
/// a cone narrower than a face of this many faces per hemisphere counts its strands' widths as
/// if it were that wide. The far field estimates the hair's transmittance along a direction,
/// a property of the hair, so its answer must not depend on how finely the igloo around the
/// point is cut: counted against the cone's own width, the correction grew without bound as
/// cones narrowed (at 1,024 faces, or a cone per sub-face), and opaque hair came out far too
/// dark (mean AO error 0.016 against 0.004 at 256 faces, on strand points of a curly ball).
pub const CALIBRATION_FACES: u32 = 256;

impl DensityGrid {
    /// Build the pyramid with `resolution` voxels along the longest side of the segments'
    /// bounds. Each segment deposits its `α w L` along its length, in steps of half a voxel.
    pub fn new(segments: &[Segment], resolution: u32) -> DensityGrid {
        let resolution = resolution.clamp(2, MAX_RESOLUTION);
        let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        for s in segments {
            lo = lo.min(s.p0).min(s.p1);
            hi = hi.max(s.p0).max(s.p1);
        }
        if segments.is_empty() {
            (lo, hi) = (Vec3::ZERO, Vec3::ONE);
        }
        let extent = (hi - lo).max_element().max(1e-6);
        let voxel = extent / resolution as f32;
        // One voxel of margin on every side keeps trilinear lookups inside.
        let origin = lo - Vec3::splat(voxel);
        let dims = (((hi - lo) / voxel).ceil().as_uvec3() + UVec3::splat(2)).max(UVec3::ONE);
        // Every level's size, halving to a single voxel, and where it lies in the two arrays
        // (level 0 has no tensors: level 1's serve it). The arrays are allocated once and each
        // level is built in place from the one below it.
        let mut levels = Vec::new();
        // Where each level's densities and tensors lie while the pyramid is built: all
        // densities in one array, the tensors of levels 1 and up in another.
        let mut offsets = Vec::new();
        let (mut at, mut at_tensor, mut d) = (0u32, 0u32, dims);
        loop {
            let i = levels.len();
            let n = d.x * d.y * d.z;
            levels.push(LevelIndex {
                dims: d,
                scale: 1.0 / (1u32 << i) as f32,
                sy: d.x,
                sz: d.x * d.y,
                record: at_tensor,
                ry: d.x,
                rz: d.x * d.y,
                record_scale: 1.0,
            });
            offsets.push((at, at_tensor));
            at += n;
            if i > 0 {
                at_tensor += n;
            }
            // At least two levels: level 0 borrows level 1's tensors.
            if i > 0 && d.max_element() <= 1 {
                break;
            }
            d = (d + UVec3::ONE) / 2;
        }
        let one = levels[1];
        (
            levels[0].record,
            levels[0].ry,
            levels[0].rz,
            levels[0].record_scale,
        ) = (one.record, one.ry, one.rz, 0.5);
        let mut sigma = vec![0.0f32; at as usize];
        let mut tensor = vec![[0.0f32; 6]; at_tensor as usize];
        // Level 0 keeps no tensor, so the directions are summed straight into level 1's
        // voxels, with the mass they carry: a level-0 tensor table would be six times the
        // densities, and most of a prepared scene's peak memory.
        let dims1 = one.dims;
        let mut mass1 = vec![0.0f32; (dims1.x * dims1.y * dims1.z) as usize];
        let (mut m_sum, mut m_alpha, mut m_width) = (0.0f64, 0.0f64, 0.0f64);
        {
            let sigma0 = &mut sigma[..(dims.x * dims.y * dims.z) as usize];
            let tensor1 = &mut tensor[..mass1.len()];
            let idx = |c: UVec3| ((c.z * dims.y + c.y) * dims.x + c.x) as usize;
            let idx1 = |c: UVec3| ((c.z * dims1.y + c.y) * dims1.x + c.x) as usize;
            for seg in segments {
                let d = seg.p1 - seg.p0;
                let len = d.length();
                // A finite segment can still be too long for f32 (its length overflows): it has
                // no meaningful density, and its step count would never end.
                if !(len > 0.0 && len.is_finite()) {
                    continue;
                }
                let t = outer(d / len);
                let m = (seg.opacity * seg.width * len) as f64;
                m_sum += m;
                m_alpha += m * seg.opacity as f64;
                m_width += m * seg.width as f64;
                let max_steps = 2 * (dims.x + dims.y + dims.z) as usize;
                let steps = ((2.0 * len / voxel).ceil() as usize).clamp(1, max_steps);
                let mass = seg.opacity * seg.width * len / steps as f32;
                for k in 0..steps {
                    let p = seg.p0 + d * ((k as f32 + 0.5) / steps as f32);
                    let c = ((p - origin) / voxel).as_uvec3().min(dims - UVec3::ONE);
                    sigma0[idx(c)] += mass;
                    let j = idx1(c / 2);
                    mass1[j] += mass;
                    for (a, b) in tensor1[j].iter_mut().zip(&t) {
                        *a += mass * b;
                    }
                }
            }
            let volume = voxel * voxel * voxel;
            for s in sigma0.iter_mut() {
                *s /= volume;
            }
            for (m, t) in mass1.iter().zip(tensor1.iter_mut()) {
                if *m > 0.0 {
                    for x in t.iter_mut() {
                        *x /= *m;
                    }
                }
            }
        }
        drop(mass1);
        for i in 1..levels.len() {
            let (from, to) = (levels[i - 1], levels[i]);
            let (from_at, to_at) = (offsets[i - 1], offsets[i]);
            let (below, here) = sigma.split_at_mut(to_at.0 as usize);
            let below = &below[from_at.0 as usize..];
            let here = &mut here[..(to.dims.x * to.dims.y * to.dims.z) as usize];
            if i == 1 {
                // Level 1's tensors came from the deposit above.
                downsample(from.dims, below, None, to.dims, here, None);
            } else {
                let (tb, th) = tensor.split_at_mut(to_at.1 as usize);
                downsample(
                    from.dims,
                    below,
                    Some(&tb[from_at.1 as usize..]),
                    to.dims,
                    here,
                    Some(&mut th[..here.len()]),
                );
            }
        }
        let (mean_opacity, mean_width) = if m_sum > 0.0 {
            ((m_alpha / m_sum) as f32, (m_width / m_sum) as f32)
        } else {
            (0.0, 0.0)
        };
        let spread = spread(&levels, &offsets, &sigma, voxel, mean_opacity * mean_width);
        // Pack levels 1 and up: tensor `j` belongs with density `n0 + j`.
        let n0 = offsets[1].0 as usize;
        let voxels = tensor
            .iter()
            .zip(&sigma[n0..])
            .zip(&spread)
            .map(|((t, &s), &w)| Voxel {
                a: Vec4::new(s, t[0], t[1], t[2]),
                b: Vec4::new(t[3], t[4], t[5], w),
            })
            .collect();
        drop(spread);
        drop(tensor);
        sigma.truncate(n0);
        sigma.shrink_to_fit();
        DensityGrid {
            origin,
            voxel,
            levels,
            sigma,
            voxels,
            mean_opacity,
            mean_width,
        }
    }

    /// Size of a level-0 voxel.
    pub fn voxel(&self) -> f32 {
        self.voxel
    }

    /// Bytes held.
    pub fn memory(&self) -> usize {
        self.sigma.len() * 4 + self.voxels.len() * std::mem::size_of::<Voxel>()
    }

    /// The steps of a cone of angular diameter `cone` from `x`, from distance `t0` (or where
    /// the grid's box begins, if farther) out to `t_max`: each step is
    /// `step` times the cone's width there (at least half a level-0 voxel) and samples the
    /// level whose voxels are about that wide, so that a voxel already averages the density
    /// over the cone's cross-section. Each step also carries `finite_width_factor` for the
    /// strands' mean opacity and width against the cone's width there, or against a face of
    /// [`CALIBRATION_FACES`] where the cone is narrower. The steps depend on
    /// the distance alone, not on the direction, so one schedule serves every face of a
    /// shading point.
    pub fn cone_schedule(
        &self,
        x: Vec3,
        t0: f32,
        t_max: f32,
        cone: f32,
        step: f32,
        out: &mut ConeSchedule,
    ) {
        out.steps.clear();
        out.runs.clear();
        if !(t0 >= 0.0 && cone > 0.0 && step > 0.0) {
            return;
        }
        let v0 = self.voxel;
        let half = 0.5 * v0;
        let top = self.levels.len() - 1;
        // `max` keeps the cone's own angle at and above the calibration's (bit for bit).
        let width_cone = cone.max((std::f32::consts::TAU / CALIBRATION_FACES as f32).sqrt());
        // No direction meets the box nearer than its distance from `x`. From there on steps are
        // at least half a voxel times `step` long, and a ray crosses the box within its
        // diagonal: that bounds their count.
        let (lo, hi) = self.bounds();
        let mut t = t0.max((lo - x).max(x - hi).max(Vec3::ZERO).length());
        let max_steps = ((self.levels[0].dims.as_vec3().length() + 2.0) / (0.5 * step)).ceil();
        let max_steps = max_steps.min((1 << 16) as f32) as usize;
        while t < t_max && out.steps.len() < max_steps {
            let tw = t * cone;
            let width = if tw > half { tw } else { half };
            // floor(log2(width / v0)) from the float's exponent, 0 below 2.
            let ratio = width / v0;
            let level = if ratio < 2.0 {
                0
            } else {
                (((ratio.to_bits() >> 23) as usize).saturating_sub(127)).min(top)
            };
            if out.runs.last().map_or(true, |r| r.level != level) {
                out.runs.push(Run {
                    level,
                    end: out.steps.len(),
                });
            }
            let dt = width * step;
            let c = finite_width_factor(
                self.mean_opacity,
                self.mean_width / ((t + 0.5 * dt) * width_cone),
            );
            out.steps.push((t, dt, c));
            out.runs.last_mut().expect("pushed above").end = out.steps.len();
            t += dt;
        }
    }

    /// The farthest a ray from `x` can travel inside the grid's box.
    pub fn max_extent_from(&self, x: Vec3) -> f32 {
        let (lo, hi) = self.bounds();
        (x - lo).abs().max((hi - x).abs()).length()
    }

    fn bounds(&self) -> (Vec3, Vec3) {
        (
            self.origin,
            self.origin + self.levels[0].dims.as_vec3() * self.voxel,
        )
    }

    /// Optical depth `∫ σ(x + t v, v) dt` along unit direction `v` from `x`, from the start of
    /// `schedule` to `t1`, through the schedule's steps (the cone it was made for), each
    /// sampling the voxel at its middle and scaled by its finite-width factor: the depth whose
    /// `exp(-τ)` is the cone's mean transmittance, with the spread of the depths of the rays
    /// inside it ([`effective_depth`]). A schedule that ends before `t1` ends the integral.
    /// One lane of [`DensityGrid::optical_depths`].
    pub fn optical_depth(&self, x: Vec3, v: Vec3, t1: f32, schedule: &ConeSchedule) -> f32 {
        let mut t = [0.0; LANES];
        t[0] = t1;
        self.optical_depths(x, [v; LANES], t, [0.5; LANES], schedule)[0]
    }

    /// [`DensityGrid::optical_depth`] along `LANES` directions from the same point at once,
    /// each to its own `t1`: the faces of one shading point share the schedule, so each step
    /// is taken for four of them in SIMD lanes, and each lane's result is bit for bit what it
    /// would be alone (a step outside a lane's range adds exactly zero to it). A lane with
    /// `t1 <= 0` is padding: it adds nothing and costs nothing more.
    ///
    /// Lane `i` samples each step at the fraction `at[i]` of its length (`0.5`: its middle, as
    /// [`DensityGrid::optical_depth`] does). Steps are about a voxel long and read one voxel
    /// each, so the depth of one cone wavers with where its samples fall among the voxels; a
    /// sampling position of its own per face keeps those wavers apart, where one shared by
    /// every cone of a point adds them up, and they show as bands on a ground.
    pub fn optical_depths(
        &self,
        x: Vec3,
        v: [Vec3; LANES],
        t1: [f32; LANES],
        at: [f32; LANES],
        schedule: &ConeSchedule,
    ) -> [f32; LANES] {
        let (tau, var) = self.depth_moments(x, v, t1, at, schedule);
        std::array::from_fn(|i| effective_depth(tau[i], var[i]))
    }

    /// The mean and variance of the optical depth across each lane's cone, of which
    /// [`DensityGrid::optical_depths`] gives the effective depth.
    pub(crate) fn depth_moments(
        &self,
        x: Vec3,
        v: [Vec3; LANES],
        t1: [f32; LANES],
        at: [f32; LANES],
        schedule: &ConeSchedule,
    ) -> ([f32; LANES], [f32; LANES]) {
        let at = Vec4::from_array(at).clamp(Vec4::ZERO, Vec4::ONE);
        // Clip each lane to the grid's box first. Inside it every level's voxel coordinates
        // are in range (each level covers at least level 0's box), up to rounding, which the
        // clamp absorbs.
        let (lo, hi) = self.bounds();
        let (mut enter, mut exit) = ([0.0; LANES], [0.0; LANES]);
        // Level-0 voxel coordinates along each ray, and each direction's weights for the
        // tensor's quadratic form `vᵀ T v` (xx, yy, zz, 2xy, 2xz, 2yz), lane by lane.
        let v0 = self.voxel;
        let g0 = (x - self.origin) / v0;
        let (mut gx, mut gy, mut gz) = ([0.0; LANES], [0.0; LANES], [0.0; LANES]);
        let mut w = [[0.0; LANES]; 6];
        for (i, v) in v.iter().enumerate() {
            let inv = v.recip();
            let (a, b) = ((lo - x) * inv, (hi - x) * inv);
            enter[i] = a.min(b).max_element();
            exit[i] = t1[i].min(a.max(b).min_element());
            let gv = *v / v0;
            (gx[i], gy[i], gz[i]) = (gv.x, gv.y, gv.z);
            let q = [
                v.x * v.x,
                v.y * v.y,
                v.z * v.z,
                2.0 * v.x * v.y,
                2.0 * v.x * v.z,
                2.0 * v.y * v.z,
            ];
            for (w, q) in w.iter_mut().zip(q) {
                w[i] = q;
            }
        }
        let (enter, exit) = (Vec4::from_array(enter), Vec4::from_array(exit));
        let (gx, gy, gz) = (
            Vec4::from_array(gx),
            Vec4::from_array(gy),
            Vec4::from_array(gz),
        );
        let w = w.map(Vec4::from_array);
        // The mean depth, and its variance across the cone: the steps', as independent.
        let (mut tau, mut var) = (Vec4::ZERO, Vec4::ZERO);
        // The steps that begin before the farthest `t1`, from the one the nearest ray enters
        // the box in (a ray from outside: rare, shading points lie among the strands). Every
        // step is clamped to each lane's range, so only a lane's first can begin before its
        // box and only its last end past its `t1`; steps outside the range add zero.
        let steps = &schedule.steps;
        let end = steps.partition_point(|&(t, _, _)| t < exit.max_element());
        let near = enter.min_element();
        let mut first = 0;
        if steps.first().is_some_and(|&(t, _, _)| near > t) {
            first = steps[..end].partition_point(|&(t, dt, _)| t + dt <= near);
        }
        for run in &schedule.runs {
            let stop = run.end.min(end);
            if stop <= first {
                continue;
            }
            let l = self.levels[run.level];
            let o = g0 * l.scale;
            let (dx, dy, dz) = (gx * l.scale, gy * l.scale, gz * l.scale);
            let max = (l.dims - UVec3::ONE).as_vec3();
            let records = &self.voxels[l.record as usize..];
            for &(t, full, corr) in &steps[first..stop] {
                let a = enter.max(Vec4::splat(t));
                let b = exit.min(Vec4::splat(t + full)).max(a);
                let mid = a + (b - a) * at;
                let cx = voxel_of(o.x + dx * mid, max.x);
                let cy = voxel_of(o.y + dy * mid, max.y);
                let cz = voxel_of(o.z + dz * mid, max.z);
                // Each lane's density and tensor, lane by lane across `s` and `k`.
                let (s, [k0, k1]) = if run.level == 0 {
                    let at = flat_index(cx, cy, cz, l.sy, l.sz);
                    let s = Vec4::from_array(at.map(|i| self.sigma[i as usize]));
                    if s == Vec4::ZERO {
                        continue;
                    }
                    // Level 1's tensors: `c` scaled to their level and floored (a quarter
                    // voxel up, so that no coordinate sits on a tie).
                    let (rs, up) = (Vec4::splat(l.record_scale), Vec4::splat(0.25));
                    let at = flat_index(
                        floor(cx * rs + up).max(Vec4::ZERO),
                        floor(cy * rs + up).max(Vec4::ZERO),
                        floor(cz * rs + up).max(Vec4::ZERO),
                        l.ry,
                        l.rz,
                    );
                    (s, gather(records, at))
                } else {
                    let k = gather(records, flat_index(cx, cy, cz, l.ry, l.rz));
                    if k[0].x_axis == Vec4::ZERO {
                        continue;
                    }
                    (k[0].x_axis, k)
                };
                let k = [
                    k0.y_axis, k0.z_axis, k0.w_axis, k1.x_axis, k1.y_axis, k1.z_axis,
                ];
                let q = k[0] * w[0]
                    + k[1] * w[1]
                    + k[2] * w[2]
                    + k[3] * w[3]
                    + k[4] * w[4]
                    + k[5] * w[5];
                let across = (Vec4::ONE - q).max(Vec4::ZERO);
                let len = (b - a) * corr;
                tau += s * across.sqrt() * len;
                // Level 0 reads level 1's records for its tensor, and has no spread of its own.
                if run.level > 0 {
                    var += k1.w_axis * across * len * len;
                }
            }
            first = stop;
        }
        (tau.to_array(), var.to_array())
    }
}

/// `-ln E[exp(-τ)]` for an optical depth `τ` of mean `m` and variance `v`, taken as gamma
/// distributed: `(m² / v) ln(1 + v / m)`. It is `m` as `v -> 0` and below `m` above; a
/// gamma keeps `τ >= 0` and has this closed form (Vicini et al. 2021 survey such
/// non-exponential transmittances of correlated media).
#[inline]
pub(crate) fn effective_depth(m: f32, v: f32) -> f32 {
    // Below this relative variance the correction is under 1e-6 of the depth.
    if !(m > 0.0 && v > 2e-6 * m * m) {
        return m;
    }
    // A variance that overflows (densities near f32's range) gives NaN: keep the mean's depth.
    let d = m * m / v * (v / m).ln_1p();
    if d.is_finite() {
        d
    } else {
        m
    }
}

/// The records at `at` in `records`, transposed: the first matrix's columns are the lanes'
/// `σ`, `xx`, `yy` and `zz`, the second's their `xy`, `xz`, `yz` and 0.
#[inline]
fn gather(records: &[Voxel], at: [u32; LANES]) -> [Mat4; 2] {
    let r = at.map(|i| records[i as usize]);
    [
        Mat4::from_cols(r[0].a, r[1].a, r[2].a, r[3].a).transpose(),
        Mat4::from_cols(r[0].b, r[1].b, r[2].b, r[3].b).transpose(),
    ]
}

/// Faces traced together by [`DensityGrid::optical_depths`].
pub const LANES: usize = 4;

/// The steps of one cone ([`DensityGrid::cone_schedule`]), shared by every face of a shading
/// point: `(start, length, finite-width factor)` per step, grouped in runs that sample one
/// level.
#[derive(Clone, Debug, Default)]
pub struct ConeSchedule {
    steps: Vec<(f32, f32, f32)>,
    runs: Vec<Run>,
}

#[derive(Clone, Copy, Debug)]
struct Run {
    level: usize,
    /// One past this run's last step.
    end: usize,
}

const MAGIC: f32 = 8_388_608.0;
const MAGIC_BITS: u32 = 0x4b00_0000;

/// `floor` in four lanes by the float's own rounding: adding 2^23 - 1/2 leaves
/// `round(x - 1/2)` in the low mantissa bits, for `1/2 <= x < 2^22`, which vectorises where
/// `floor` does not (SSE2 has no rounding instruction). An exact integer may land on the one
/// below. Below 1/2 the result is 0 or -1/2 (the sum falls under 2^23, where floats lie half
/// a unit apart), so callers clamp at 0.
#[inline]
fn floor(p: Vec4) -> Vec4 {
    // Exact: the sum lies in [2^23, 2^24) wherever `1/2 <= p < 2^22`.
    (p + Vec4::splat(MAGIC - 0.5)) - Vec4::splat(MAGIC)
}

/// The voxel holding level coordinates `p` along one axis, in four lanes, as an integral
/// float clamped to `0..=max` (NaN to 0).
#[inline]
fn voxel_of(p: Vec4, max: f32) -> Vec4 {
    // `max` first, so that NaN (which `max` turns into its other operand) lands at 0.
    floor(p).max(Vec4::ZERO).min(Vec4::splat(max))
}

/// The flat indices `x + y sy + z sz` of four voxels given by integral, non-negative float
/// coordinates with `x + y sy < 2^23` and `z < 2^23`: the first part in floats (exact
/// there), read out of the mantissa as an integer, the second in integers.
#[inline]
fn flat_index(x: Vec4, y: Vec4, z: Vec4, sy: u32, sz: u32) -> [u32; LANES] {
    let xy = (x + y * sy as f32 + Vec4::splat(MAGIC)).to_array();
    let z = (z + Vec4::splat(MAGIC)).to_array();
    let mut at = [0; LANES];
    for i in 0..LANES {
        at[i] = (xy[i].to_bits() - MAGIC_BITS) + (z[i].to_bits() - MAGIC_BITS) * sz;
    }
    at
}

/// How much more optical depth strands of finite width give a face than Beer-Lambert's
/// `α f` each: a strand of opacity `alpha` that covers the fraction `f` of a face's
/// cross-section leaves `1 - α min(1, f)` of it (the product the near field takes per
/// segment), which is `exp(-α f c)` for this `c`. It is 1 in the limit of thin strands
/// (`f -> 0`), above 1 for strands a fair part of the face's width, and below 1 once a strand
/// is wider than the face (Beer-Lambert would let it block more than the whole face).
pub(crate) fn finite_width_factor(alpha: f32, f: f32) -> f32 {
    let x = alpha * f.min(1.0);
    if !(x > 1e-4 && f.is_finite()) {
        return 1.0;
    }
    // An opaque strand over the whole face would need an infinite depth: 1e-3 transmittance.
    -(1.0 - x.min(0.999)).ln() / (alpha * f)
}

/// The share of a voxel's spread that strands placed independently of each other give, and
/// which [`spread`] leaves out: pieces of strand of mass `m = α w ℓ` scattered at random make
/// a density of variance `σ E[m²] / (E[m] s³) = κ σ α w / s²` in a cube of side `s`, where
/// `E[ℓ²] = κ s E[ℓ]` for the lengths `ℓ` of strand inside it. Straight chords of a cube give
/// `κ` about 1; strands that bend or cross a voxel more than once leave longer pieces. 2 is
/// measured against Embree: on the ground under straight.hair (`tests/reference_clumped.rs`)
/// 1 gave a bias of +0.0014 and 2 +0.0001, and on the test suite's images both the same
/// within 0.0001; 0 (all of the variance counted) made the curly ball's ground 0.006 too
/// bright.
const SHOT_CHORD: f32 = 2.0;

/// The spread `W` each voxel of levels 1 and up holds (in the tensors' order): the variance,
/// across a cone that reads that level, of the mean density along a line through one voxel,
/// beyond what strands placed independently give. A cone adds its steps' variances as
/// independent: a step is one cone width long, about the size of the locks and gaps that make
/// the spread. (Taken instead as the same deviation all along the cone, as under a sheet, the
/// ground under straight.hair came out 0.019 too bright.) With `Var₈` the variance of a voxel's
/// eight children's densities, less their independent strands' share
/// (`SHOT_CHORD σ α w / s²`, `s` a child's side), a voxel's own spread is
/// `S_i = (Var₈ + mean₈ S_{i-1}) / 2` with `S_0 = 0`: a line crosses two children, each
/// of whose variations it averages with the other's, and so on down the levels. A cone that
/// reads level `i` is one to two of its voxels wide, so it spans the variation between them
/// too: a voxel holds its parent's `S_{i+1}` (the top level, a single voxel, its own).
fn spread(
    levels: &[LevelIndex],
    offsets: &[(u32, u32)],
    sigma: &[f32],
    voxel: f32,
    alpha_width: f32,
) -> Vec<f32> {
    let size = |l: &LevelIndex| (l.dims.x * l.dims.y * l.dims.z) as usize;
    let total = offsets.last().map_or(0, |o| o.1 as usize) + levels.last().map_or(0, size);
    let mut own = vec![0.0f32; total];
    let mut squares = Vec::new();
    // `for_children(i, f)` calls `f(child, parent)` for every voxel of level `i - 1` and the
    // voxel of level `i` that holds it, each index flat within its own level.
    let for_children = |i: usize, f: &mut dyn FnMut(usize, usize)| {
        let (from, to) = (levels[i - 1], levels[i]);
        for z in 0..from.dims.z {
            for y in 0..from.dims.y {
                for x in 0..from.dims.x {
                    let k = ((z * from.dims.y + y) * from.dims.x + x) as usize;
                    let j = (((z / 2) * to.dims.y + y / 2) * to.dims.x + x / 2) as usize;
                    f(k, j);
                }
            }
        }
    };
    for i in 1..levels.len() {
        let below = &sigma[offsets[i - 1].0 as usize..];
        let here = &sigma[offsets[i].0 as usize..];
        let n = size(&levels[i]);
        let (own_below, own_here) = own.split_at_mut(offsets[i].1 as usize);
        // Level 0 has no spread; level 1's starts at 0 in `own`.
        let own_below = (i > 1).then(|| &own_below[offsets[i - 1].1 as usize..]);
        let own_here = &mut own_here[..n];
        squares.clear();
        squares.resize(n, 0.0f32);
        for_children(i, &mut |k, j| {
            squares[j] += below[k] * below[k];
            if let Some(b) = own_below {
                own_here[j] += b[k];
            }
        });
        let child = voxel * (1u32 << (i - 1)) as f32;
        let shot = SHOT_CHORD * alpha_width / (child * child);
        for j in 0..n {
            let mean = here[j];
            let var = (squares[j] / 8.0 - mean * mean - shot * mean).max(0.0);
            own_here[j] = 0.5 * (var + own_here[j] / 8.0);
        }
    }
    // Each voxel takes its parent's.
    let mut w = own.clone();
    for i in 1..levels.len() - 1 {
        let (at, up) = (offsets[i].1 as usize, offsets[i + 1].1 as usize);
        for_children(i + 1, &mut |k, j| w[at + k] = own[up + j]);
    }
    w
}

/// Halve a level's resolution by averaging 2x2x2 blocks (σ by volume, the tensor by mass):
/// from `sigma` (and `tensor`, if the level below has its own) of size `dims` into `out` (and
/// `out_tensor`) of size `out_dims`, both zeroed.
fn downsample(
    dims: UVec3,
    sigma: &[f32],
    tensor: Option<&[Tensor]>,
    out_dims: UVec3,
    out: &mut [f32],
    mut out_tensor: Option<&mut [Tensor]>,
) {
    for z in 0..dims.z {
        for y in 0..dims.y {
            for x in 0..dims.x {
                let i = ((z * dims.y + y) * dims.x + x) as usize;
                let s = sigma[i];
                if s == 0.0 {
                    continue;
                }
                let j = (((z / 2) * out_dims.y + y / 2) * out_dims.x + x / 2) as usize;
                out[j] += s;
                if let (Some(t), Some(ot)) = (tensor, out_tensor.as_deref_mut()) {
                    for (a, b) in ot[j].iter_mut().zip(&t[i]) {
                        *a += s * b;
                    }
                }
            }
        }
    }
    if let Some(ot) = out_tensor {
        for (s, t) in out.iter().zip(ot.iter_mut()) {
            if *s > 0.0 {
                for x in t.iter_mut() {
                    *x /= *s;
                }
            }
        }
    }
    for s in out.iter_mut() {
        *s /= 8.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Voxels along the test slab's side.
    const N: usize = 32;

    /// A unit cube filled evenly with segments along x, one row through the middle of each
    /// (y, z) column of an `N`-voxel grid (two rows along its edges fix the grid's bounds at
    /// the cube), so the density seen across them is `N^2 w alpha` per unit volume.
    fn slab() -> (Vec<Segment>, f32) {
        let (w, alpha) = (1e-5, 0.5);
        let row = |y: f32, z: f32| {
            (0..8).map(move |i| Segment {
                p0: Vec3::new(i as f32 / 8.0, y, z),
                p1: Vec3::new((i + 1) as f32 / 8.0, y, z),
                width: w,
                opacity: alpha,
            })
        };
        let mut segs: Vec<Segment> = row(0.0, 0.0).chain(row(1.0, 1.0)).collect();
        for j in 0..N {
            for k in 0..N {
                let c = |j: usize| (j as f32 + 0.5) / N as f32;
                segs.extend(row(c(j), c(k)));
            }
        }
        (segs, (N * N) as f32 * w * alpha)
    }

    fn depth(grid: &DensityGrid, x: Vec3, v: Vec3, t0: f32, t1: f32, cone: f32) -> f32 {
        let mut s = ConeSchedule::default();
        grid.cone_schedule(x, t0, grid.max_extent_from(x), cone, 1.5, &mut s);
        grid.optical_depth(x, v, t1, &s)
    }

    /// Across the segments the optical depth is the density times the length inside the
    /// slab, at every cone width (coarser levels as it widens) and from inside or outside the
    /// grid; along them it is zero.
    #[test]
    fn optical_depth_of_an_even_slab() {
        let (segs, sigma) = slab();
        let grid = DensityGrid::new(&segs, N as u32);
        let x = Vec3::new(0.5, 0.3, 0.5);
        for cone in [0.02, 0.1, 0.3] {
            // From inside, across (y): from t = 0.05 to the slab's side at y = 1.
            let got = depth(&grid, x, Vec3::Y, 0.05, f32::INFINITY, cone);
            let want = sigma * (0.7 - 0.05);
            assert!(
                (got / want - 1.0).abs() < 0.08,
                "cone {cone}: {got} vs {want}"
            );
            // Cut short at t1.
            let got = depth(&grid, x, Vec3::Y, 0.05, 0.4, cone);
            let want = sigma * (0.4 - 0.05);
            assert!(
                (got / want - 1.0).abs() < 0.08,
                "cone {cone} to 0.4: {got} vs {want}"
            );
            // Along the segments nothing is seen.
            let along = depth(&grid, x, Vec3::X, 0.05, f32::INFINITY, cone);
            assert!(along < 1e-3 * want, "cone {cone}: along {along}");
        }
        // From outside the grid the ray starts where it enters, and crosses the whole slab.
        let got = depth(
            &grid,
            Vec3::new(0.5, -2.0, 0.5),
            Vec3::Y,
            0.05,
            f32::INFINITY,
            0.01,
        );
        assert!(
            (got / sigma - 1.0).abs() < 0.08,
            "from outside: {got} vs {sigma}"
        );
        // A ray that misses the grid sees nothing.
        let miss = depth(
            &grid,
            Vec3::new(5.0, 5.0, 5.0),
            Vec3::X,
            0.0,
            f32::INFINITY,
            0.1,
        );
        assert_eq!(miss, 0.0);
    }

    /// A strand of opacity `α` over the fraction `f` of a face leaves `1 - α min(1, f)`.
    #[test]
    fn finite_width_factor_matches_the_per_segment_product() {
        for alpha in [0.1f32, 0.35, 1.0] {
            for f in [0.01f32, 0.1, 0.5, 0.9, 1.0, 3.0] {
                let c = finite_width_factor(alpha, f);
                let want = (1.0 - alpha * f.min(1.0)).max(1e-3);
                let got = (-alpha * f * c).exp();
                assert!(
                    (got - want).abs() < 1e-4,
                    "α {alpha} f {f}: {got} vs {want}"
                );
            }
        }
        // Thin strands are Beer-Lambert; degenerate inputs change nothing.
        assert!((finite_width_factor(0.35, 1e-5) - 1.0).abs() < 1e-4);
        for (alpha, f) in [
            (0.0, 0.5),
            (0.5, f32::INFINITY),
            (0.5, f32::NAN),
            (0.5, 0.0),
        ] {
            assert_eq!(finite_width_factor(alpha, f), 1.0);
        }
    }

    /// The wider the strands against the cone, the deeper the same slab looks than its
    /// density times its length, by the factors of the steps: above 1, largest nearest. A
    /// cone narrower than a face of `CALIBRATION_FACES` sees the same depth as that face.
    #[test]
    fn wide_strands_deepen_the_cone() {
        let (thin, _) = slab();
        let k = 300.0;
        let wide: Vec<Segment> = thin
            .iter()
            .map(|s| Segment {
                width: s.width * k,
                ..*s
            })
            .collect();
        let x = Vec3::new(0.5, 0.3, 0.5);
        let (thin, wide) = (
            DensityGrid::new(&thin, N as u32),
            DensityGrid::new(&wide, N as u32),
        );
        let calibration = (std::f32::consts::TAU / CALIBRATION_FACES as f32).sqrt();
        let (t0, t1) = (0.05, 0.4);
        let ratio = |cone: f32| {
            depth(&wide, x, Vec3::Y, t0, t1, cone) / (k * depth(&thin, x, Vec3::Y, t0, t1, cone))
        };
        let mut s = ConeSchedule::default();
        wide.cone_schedule(x, t0, t1, calibration, 1.5, &mut s);
        let (near, far) = (s.steps[0].2, s.steps.last().unwrap().2);
        assert!(far > 1.0 && near > far, "{near} {far}");
        let at = ratio(calibration);
        assert!(at > 1.01 && at < near, "{at} (steps {near} to {far})");
        let narrow = ratio(0.1 * calibration);
        eprintln!("calibration {at}, narrow {narrow}");
        assert!((narrow / at - 1.0).abs() < 0.02, "narrow {narrow} vs {at}");
    }

    #[test]
    fn voxel_of_floors_and_clamps() {
        let v = |p: [f32; 4], max: f32| voxel_of(Vec4::from_array(p), max).to_array();
        assert_eq!(v([0.0, 0.3, 0.999, 3.25], 9.0), [0.0, 0.0, 0.0, 3.0]);
        assert_eq!(
            v([7.75, 299.5, 299.99, 1.5], 300.0),
            [7.0, 299.0, 299.0, 1.0]
        );
        let out = [-1e-6, -5.0, f32::NEG_INFINITY, f32::NAN];
        assert_eq!(v(out, 9.0), [0.0; 4]);
        assert_eq!(v([9.5, 1e9, f32::INFINITY, 10.0], 9.0), [9.0; 4]);
        // An exact integer lands in its own voxel or the one below.
        let c = v([4.0; 4], 9.0)[0];
        assert!(c == 4.0 || c == 3.0, "{c}");
    }

    /// Flat indices are exact up to the largest grid (`MAX_RESOLUTION` + 2 a side).
    #[test]
    fn flat_index_is_exact_on_the_largest_grid() {
        let n = MAX_RESOLUTION + 2;
        let (sy, sz) = (n, n * n);
        let c = [
            [0, 0, 0],
            [n - 1, n - 1, n - 1],
            [1, n - 2, 7],
            [n - 1, 0, n - 2],
        ];
        let lane = |k: usize| Vec4::from_array(c.map(|c| c[k] as f32));
        let got = flat_index(lane(0), lane(1), lane(2), sy, sz);
        for (c, got) in c.iter().zip(got) {
            assert_eq!(got, c[0] + c[1] * sy + c[2] * sz, "{c:?}");
        }
    }

    /// Each lane of `optical_depths` is bit for bit the same direction traced alone, whatever
    /// the other lanes' directions and ranges (padding included).
    #[test]
    fn lanes_do_not_interact() {
        let (segs, _) = slab();
        let grid = DensityGrid::new(&segs, N as u32);
        let x = Vec3::new(0.45, 0.3, 0.55);
        let mut s = ConeSchedule::default();
        grid.cone_schedule(x, 0.02, grid.max_extent_from(x), 0.05, 1.0, &mut s);
        let mut h = 1u32;
        let mut next = || {
            h = crate::hash::hash2(h, 7);
            crate::hash::unit_float(h)
        };
        for _ in 0..200 {
            let v: [Vec3; LANES] = std::array::from_fn(|_| {
                let (z, phi) = (2.0 * next() - 1.0, std::f32::consts::TAU * next());
                let r = (1.0 - z * z).max(0.0).sqrt();
                Vec3::new(r * phi.cos(), r * phi.sin(), z)
            });
            let t1: [f32; LANES] = std::array::from_fn(|_| match (next() * 4.0) as u32 {
                0 => 0.0,
                1 => f32::INFINITY,
                _ => 1.5 * next(),
            });
            let together = grid.optical_depths(x, v, t1, [0.5; LANES], &s);
            for i in 0..LANES {
                let alone = grid.optical_depth(x, v[i], t1[i], &s);
                assert_eq!(together[i].to_bits(), alone.to_bits(), "{:?} {:?}", v, t1);
                if t1[i] <= 0.0 {
                    assert_eq!(alone, 0.0);
                }
            }
        }
    }

    /// `grid` with every voxel's spread set to 0: the far field that takes each cone's
    /// density as even across it.
    fn without_spread(grid: &DensityGrid) -> DensityGrid {
        let mut even = grid.clone();
        even.voxels.iter_mut().for_each(|v| v.b.w = 0.0);
        even
    }

    /// Short segments in random places and directions across the unit cube, `width` wide.
    fn random_segments(n: usize, width: f32, opacity: f32) -> Vec<Segment> {
        let mut h = 3u32;
        let mut next = || {
            h = crate::hash::hash2(h, 11);
            crate::hash::unit_float(h)
        };
        (0..n)
            .map(|_| {
                let p0 = Vec3::new(next(), next(), next());
                let d = Vec3::new(next() - 0.5, next() - 0.5, next() - 0.5).normalize_or(Vec3::X);
                Segment {
                    p0,
                    p1: p0 + d * 0.04,
                    width,
                    opacity,
                }
            })
            .collect()
    }

    /// Strands placed independently of each other overlap as a product of layers, which the
    /// mean depth already gives: the spread that their chance placement leaves in the voxels
    /// is not counted, and wide cones keep (nearly) the even depth.
    #[test]
    fn independent_strands_keep_their_mean_depth() {
        let segs = random_segments(40_000, 2e-3, 0.5);
        let grid = DensityGrid::new(&segs, 64);
        let even = without_spread(&grid);
        let x = Vec3::new(0.5, 0.5, 0.5);
        for (cone, v) in [
            (0.1, Vec3::X),
            (0.3, Vec3::Y),
            (0.6, Vec3::new(1.0, 1.0, 1.0).normalize()),
        ] {
            let got = depth(&grid, x, v, 0.02, f32::INFINITY, cone);
            let want = depth(&even, x, v, 0.02, f32::INFINITY, cone);
            assert!(want > 0.3, "the test needs a dense medium: depth {want}");
            assert!(
                got <= want && got > 0.97 * want,
                "cone {cone}: {got} vs even {want}"
            );
        }
    }

    /// Locks with gaps between them, the size of a cone's width: the cone's rays that pass
    /// between the locks keep their light, and the cone transmits more than its mean depth
    /// gives.
    #[test]
    fn light_passes_between_locks() {
        // Strands along x, packed into bands of z a quarter of the cube thick, one band in
        // two: rays along y through a band meet the whole density, those between none.
        let (w, alpha) = (1e-3, 0.5);
        let mut segs = Vec::new();
        for j in 0..64 {
            for k in 0..64 {
                let (y, z) = ((j as f32 + 0.5) / 64.0, (k as f32 + 0.5) / 64.0);
                if (z * 4.0) as u32 % 2 == 1 {
                    continue;
                }
                segs.extend((0..8).map(|i| Segment {
                    p0: Vec3::new(i as f32 / 8.0, y, z),
                    p1: Vec3::new((i + 1) as f32 / 8.0, y, z),
                    width: w,
                    opacity: alpha,
                }));
            }
        }
        // Fix the grid's bounds at the unit cube.
        segs.extend([Vec3::ZERO, Vec3::ONE].map(|p| Segment {
            p0: p,
            p1: p + Vec3::X * 1e-3,
            width: w,
            opacity: alpha,
        }));
        let grid = DensityGrid::new(&segs, 32);
        let even = without_spread(&grid);
        // From below the cube, up through it: the cone is three to five bands wide in the cube.
        let x = Vec3::new(0.5, -2.0, 0.5);
        let got = depth(&grid, x, Vec3::Y, 0.0, f32::INFINITY, 0.4);
        let want = depth(&even, x, Vec3::Y, 0.0, f32::INFINITY, 0.4);
        // Through a band the depth is 64² w α = 2 (the sheets of this test keep a ray in its
        // band or gap all the way, where locks of real hair are tubes that a ray leaves), so
        // the cone's true transmittance is about (1 + e⁻²) / 2: the spread recovers part of
        // that, 6% of the depth here.
        assert!(want > 0.8, "the test needs a dense medium: depth {want}");
        assert!(got < 0.95 * want, "{got} vs even {want}");
    }
}
