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

use crate::math::{mean_sin, outer, Tensor};
use crate::visibility::Segment;
use glam::{UVec3, Vec3};

/// One level of the pyramid.
#[derive(Clone, Debug)]
struct Level {
    dims: UVec3,
    voxel: f32,
    /// `σ0` per voxel (1 / length).
    sigma: Vec<f32>,
    /// Per voxel: xx, yy, zz, xy, xz, yz of the mean direction tensor. Level 0 keeps none (it
    /// would be six times the size of its densities) and borrows level 1's.
    tensor: Vec<Tensor>,
}

/// The density pyramid of a set of strands.
#[derive(Clone, Debug)]
pub struct DensityGrid {
    origin: Vec3,
    levels: Vec<Level>,
}

/// Most voxels along the longest side of level 0.
pub const MAX_RESOLUTION: u32 = 512;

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
        let n = (dims.x * dims.y * dims.z) as usize;
        let mut sigma = vec![0.0f32; n];
        // Level 0 keeps no tensor (level 1's serves it), so the directions are summed straight
        // into level 1's voxels, with the mass they carry: a level-0 tensor table would be six
        // times the densities, and most of a prepared scene's peak memory.
        let dims1 = (dims + UVec3::ONE) / 2;
        let n1 = (dims1.x * dims1.y * dims1.z) as usize;
        let (mut mass1, mut tensor1) = (vec![0.0f32; n1], vec![[0.0f32; 6]; n1]);
        let idx = |c: UVec3| ((c.z * dims.y + c.y) * dims.x + c.x) as usize;
        let idx1 = |c: UVec3| ((c.z * dims1.y + c.y) * dims1.x + c.x) as usize;
        for seg in segments {
            let d = seg.p1 - seg.p0;
            let len = d.length();
            // A finite segment can still be too long for f32 (its length overflows): it has no
            // meaningful density, and its step count would never end.
            if !(len > 0.0 && len.is_finite()) {
                continue;
            }
            let t = outer(d / len);
            let max_steps = 2 * (dims.x + dims.y + dims.z) as usize;
            let steps = ((2.0 * len / voxel).ceil() as usize).clamp(1, max_steps);
            let mass = seg.opacity * seg.width * len / steps as f32;
            for k in 0..steps {
                let p = seg.p0 + d * ((k as f32 + 0.5) / steps as f32);
                let c = ((p - origin) / voxel).as_uvec3().min(dims - UVec3::ONE);
                sigma[idx(c)] += mass;
                let j = idx1(c / 2);
                mass1[j] += mass;
                for (a, b) in tensor1[j].iter_mut().zip(&t) {
                    *a += mass * b;
                }
            }
        }
        let volume = voxel * voxel * voxel;
        for s in sigma.iter_mut() {
            *s /= volume;
        }
        for (m, t) in mass1.iter().zip(tensor1.iter_mut()) {
            if *m > 0.0 {
                for x in t.iter_mut() {
                    *x /= *m;
                }
            }
        }
        let mut levels = vec![Level {
            dims,
            voxel,
            sigma,
            tensor: Vec::new(),
        }];
        let mut level1 = downsample(&levels[0]);
        level1.tensor = tensor1;
        levels.push(level1);
        while levels.last().unwrap().dims.max_element() > 1 {
            let prev = levels.last().unwrap();
            levels.push(downsample(prev));
        }
        DensityGrid { origin, levels }
    }

    /// Size of a level-0 voxel.
    pub fn voxel(&self) -> f32 {
        self.levels[0].voxel
    }

    /// Bytes held.
    pub fn memory(&self) -> usize {
        self.levels
            .iter()
            .map(|l| l.sigma.len() * 4 + l.tensor.len() * 24)
            .sum()
    }

    /// Optical depth `∫ σ(x + t v, v) dt` for `t` in `[t0, t1]` along unit direction `v` from
    /// `x`, traced as a cone of angular diameter `cone`: each step is `step` times the cone's
    /// width (at least half a level-0 voxel) and samples the level that wide.
    pub fn optical_depth(&self, x: Vec3, v: Vec3, t0: f32, t1: f32, cone: f32, step: f32) -> f32 {
        let v0 = self.levels[0].voxel;
        let top = self.levels.len() - 1;
        let mut tau = 0.0;
        let mut t = t0;
        // Leave the grid's box: clip [t0, t1] to it first.
        let (lo, hi) = (
            self.origin,
            self.origin + self.levels[0].dims.as_vec3() * v0,
        );
        let inv = v.recip();
        let (a, b) = ((lo - x) * inv, (hi - x) * inv);
        let (enter, exit) = (a.min(b).max_element(), a.max(b).min_element());
        t = t.max(enter);
        let t1 = t1.min(exit);
        while t < t1 {
            let width = (t * cone).max(0.5 * v0);
            let dt = (width * step).min(t1 - t);
            let mid = t + 0.5 * dt;
            // floor(log2(width / v0)) from the float's exponent.
            let ratio = width / v0;
            let level = if ratio < 2.0 {
                0
            } else {
                (((ratio.to_bits() >> 23) as usize).saturating_sub(127)).min(top)
            };
            tau += self.sample(level, x + v * mid, v) * dt;
            t += dt;
        }
        tau
    }

    /// `σ(p, v)` at a level: the voxel containing `p` (the cone's step already averages over
    /// its width by the level it picks).
    fn sample(&self, level: usize, p: Vec3, v: Vec3) -> f32 {
        let l = &self.levels[level];
        let g = (p - self.origin) / l.voxel;
        if g.cmplt(Vec3::ZERO).any() || g.cmpge(l.dims.as_vec3()).any() {
            return 0.0;
        }
        // Non-negative, so truncation is the floor.
        let c = g.as_uvec3();
        let s = l.sigma[((c.z * l.dims.y + c.y) * l.dims.x + c.x) as usize];
        if s == 0.0 {
            return 0.0;
        }
        let t = if level == 0 {
            let up = &self.levels[1];
            let c = c / 2;
            &up.tensor[((c.z * up.dims.y + c.y) * up.dims.x + c.x) as usize]
        } else {
            &l.tensor[((c.z * l.dims.y + c.y) * l.dims.x + c.x) as usize]
        };
        s * mean_sin(t, v)
    }
}

/// Halve a level's resolution by averaging 2x2x2 blocks (σ by volume, the tensor by mass).
fn downsample(l: &Level) -> Level {
    let dims = (l.dims + UVec3::ONE) / 2;
    let n = (dims.x * dims.y * dims.z) as usize;
    let mut sigma = vec![0.0f32; n];
    let mut tensor = vec![[0.0f32; 6]; n];
    for z in 0..l.dims.z {
        for y in 0..l.dims.y {
            for x in 0..l.dims.x {
                let i = ((z * l.dims.y + y) * l.dims.x + x) as usize;
                let s = l.sigma[i];
                if s == 0.0 {
                    continue;
                }
                let j = (((z / 2) * dims.y + y / 2) * dims.x + x / 2) as usize;
                sigma[j] += s;
                if let Some(t) = l.tensor.get(i) {
                    for (a, b) in tensor[j].iter_mut().zip(t) {
                        *a += s * b;
                    }
                }
            }
        }
    }
    for (s, t) in sigma.iter_mut().zip(tensor.iter_mut()) {
        if *s > 0.0 {
            for x in t.iter_mut() {
                *x /= *s;
            }
        }
        *s /= 8.0;
    }
    Level {
        dims,
        voxel: l.voxel * 2.0,
        sigma,
        tensor,
    }
}
