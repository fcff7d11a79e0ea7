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
//! [`finite_width_factor`]; with the strands' mean opacity and width). Without it the far
//! field was too bright against Embree by 0.001 to 0.003 AO.

use crate::math::{outer, Tensor};
use crate::visibility::Segment;
use glam::{IVec3, UVec3, Vec3};

/// The density pyramid of a set of strands. Every level's densities lie in one array and
/// every level's tensors in another, so that a cone's steps, which change level as they go,
/// index one array each.
#[derive(Clone, Debug)]
pub struct DensityGrid {
    origin: Vec3,
    /// Size of a level-0 voxel (level `i`'s are `2^i` times as large).
    voxel: f32,
    levels: Vec<LevelIndex>,
    sigma: Vec<f32>,
    tensor: Vec<Tensor>,
    /// The `α w L`-weighted mean opacity and width of the strands, for
    /// [`finite_width_factor`].
    mean_opacity: f32,
    mean_width: f32,
}

/// Where one level lies in [`DensityGrid`]'s arrays.
#[derive(Clone, Copy, Debug)]
struct LevelIndex {
    dims: UVec3,
    /// Level-0 voxel coordinates to this level's.
    scale: f32,
    sigma: u32,
    /// Strides of y and z in the densities.
    sy: u32,
    sz: u32,
    /// The tensors read at this level: level 0 borrows level 1's, at coordinates halved
    /// (`shift` 1).
    tensor: u32,
    ty: u32,
    tz: u32,
    shift: u32,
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
        // Every level's size, halving to a single voxel, and where it lies in the two arrays
        // (level 0 has no tensors: level 1's serve it). The arrays are allocated once and each
        // level is built in place from the one below it.
        let mut levels = Vec::new();
        let (mut at, mut at_tensor, mut d) = (0u32, 0u32, dims);
        loop {
            let i = levels.len();
            let n = d.x * d.y * d.z;
            levels.push(LevelIndex {
                dims: d,
                scale: 1.0 / (1u32 << i) as f32,
                sigma: at,
                sy: d.x,
                sz: d.x * d.y,
                tensor: at_tensor,
                ty: d.x,
                tz: d.x * d.y,
                shift: 0,
            });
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
            levels[0].tensor,
            levels[0].ty,
            levels[0].tz,
            levels[0].shift,
        ) = (one.tensor, one.ty, one.tz, 1);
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
            let (below, here) = sigma.split_at_mut(to.sigma as usize);
            let below = &below[from.sigma as usize..];
            let here = &mut here[..(to.dims.x * to.dims.y * to.dims.z) as usize];
            if i == 1 {
                // Level 1's tensors came from the deposit above.
                downsample(from.dims, below, None, to.dims, here, None);
            } else {
                let (tb, th) = tensor.split_at_mut(to.tensor as usize);
                downsample(
                    from.dims,
                    below,
                    Some(&tb[from.tensor as usize..]),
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
        DensityGrid {
            origin,
            voxel,
            levels,
            sigma,
            tensor,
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
        self.sigma.len() * 4 + self.tensor.len() * 24
    }

    /// The steps of a cone of angular diameter `cone` from `x`, from distance `t0` (or where
    /// the grid's box begins, if farther) out to `t_max`: each step is
    /// `step` times the cone's width there (at least half a level-0 voxel) and samples the
    /// level whose voxels are about that wide, so that a voxel already averages the density
    /// over the cone's cross-section. Each step also carries [`finite_width_factor`] for the
    /// strands' mean opacity and width against the cone's width there. The steps depend on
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
            let c =
                finite_width_factor(self.mean_opacity, self.mean_width / ((t + 0.5 * dt) * cone));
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
    /// sampling the voxel at its middle and scaled by its finite-width factor. A schedule
    /// that ends before `t1` ends the integral.
    pub fn optical_depth(&self, x: Vec3, v: Vec3, t1: f32, schedule: &ConeSchedule) -> f32 {
        // Clip to the grid's box first. Inside it every level's voxel coordinates are in range
        // (each level covers at least level 0's box), up to rounding, which the clamp absorbs.
        let (lo, hi) = self.bounds();
        let inv = v.recip();
        let (a, b) = ((lo - x) * inv, (hi - x) * inv);
        let enter = a.min(b).max_element();
        let t1 = t1.min(a.max(b).min_element());
        // Level-0 voxel coordinates along the ray, and the direction's weights for the tensor's
        // quadratic form `vᵀ T v` (xx, yy, zz, 2xy, 2xz, 2yz).
        let v0 = self.voxel;
        let (g0, gv) = ((x - self.origin) / v0, v / v0);
        let w = [
            v.x * v.x,
            v.y * v.y,
            v.z * v.z,
            2.0 * v.x * v.y,
            2.0 * v.x * v.z,
            2.0 * v.y * v.z,
        ];
        let mut tau = 0.0;
        // The steps that begin before `t1`, from the one the ray enters the box in (a ray from
        // outside: rare, shading points lie among the strands). Only the first can begin
        // before the box and only the last end past `t1`: each step is clamped to both.
        let steps = &schedule.steps;
        let end = steps.partition_point(|&(t, _, _)| t < t1);
        let mut first = 0;
        if steps.first().is_some_and(|&(t, _, _)| enter > t) {
            first = steps[..end].partition_point(|&(t, dt, _)| t + dt <= enter);
        }
        for run in &schedule.runs {
            let stop = run.end.min(end);
            if stop <= first {
                continue;
            }
            let l = self.levels[run.level];
            let (o, d) = (g0 * l.scale, gv * l.scale);
            let max = l.dims - UVec3::ONE;
            let sigma = &self.sigma[l.sigma as usize..];
            let tensor = &self.tensor[l.tensor as usize..];
            for &(t, full, corr) in &steps[first..stop] {
                // Plain comparisons: `f32::max` and `min` also order NaN, at several times the
                // instructions.
                let a = if t > enter { t } else { enter };
                let b = if t + full < t1 { t + full } else { t1 };
                let c = voxel_of(o + d * (0.5 * (a + b)), max);
                let s = sigma[(c.x + c.y * l.sy + c.z * l.sz) as usize];
                if s != 0.0 {
                    let c = c >> l.shift;
                    let [xx, yy, zz, xy, xz, yz] = tensor[(c.x + c.y * l.ty + c.z * l.tz) as usize];
                    let q = xx * w[0] + yy * w[1] + zz * w[2] + xy * w[3] + xz * w[4] + yz * w[5];
                    let m = 1.0 - q;
                    tau += s * (if m > 0.0 { m } else { 0.0 }).sqrt() * (b - a) * corr;
                }
            }
            first = stop;
        }
        tau
    }
}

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

/// The voxel holding level coordinates `p`, clamped to `0..=max`: `floor` by the float's own
/// rounding (adding 2^23 leaves `round(x - 1/2)` in the low mantissa bits, for `|x| < 2^22`),
/// which vectorises where `as u32`'s saturating conversion does not. An exact integer may land
/// in the voxel below it; NaN and coordinates out of range clamp to the grid.
#[inline]
fn voxel_of(p: Vec3, max: UVec3) -> UVec3 {
    const MAGIC: f32 = 8_388_608.0;
    const MAGIC_BITS: i32 = 0x4b00_0000;
    let r = p + Vec3::splat(MAGIC - 0.5);
    let bits = IVec3::new(
        r.x.to_bits() as i32,
        r.y.to_bits() as i32,
        r.z.to_bits() as i32,
    );
    (bits - IVec3::splat(MAGIC_BITS))
        .max(IVec3::ZERO)
        .as_uvec3()
        .min(max)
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
    /// density times its length, by the factors of the steps: above 1, largest nearest.
    #[test]
    fn wide_strands_deepen_the_cone() {
        let (thin, _) = slab();
        let k = 30.0;
        let wide: Vec<Segment> = thin
            .iter()
            .map(|s| Segment {
                width: s.width * k,
                ..*s
            })
            .collect();
        let x = Vec3::new(0.5, 0.3, 0.5);
        let (t0, t1, cone) = (0.05, 0.4, 0.02);
        let (thin, wide) = (
            DensityGrid::new(&thin, N as u32),
            DensityGrid::new(&wide, N as u32),
        );
        let ratio =
            depth(&wide, x, Vec3::Y, t0, t1, cone) / (k * depth(&thin, x, Vec3::Y, t0, t1, cone));
        let mut s = ConeSchedule::default();
        wide.cone_schedule(x, t0, t1, cone, 1.5, &mut s);
        let (near, far) = (s.steps[0].2, s.steps.last().unwrap().2);
        assert!(far > 1.0 && near > far, "{near} {far}");
        assert!(
            ratio > 1.01 && ratio < near,
            "{ratio} (steps {near} to {far})"
        );
    }

    #[test]
    fn voxel_of_floors_and_clamps() {
        let max = UVec3::new(9, 9, 300);
        let v = |x: f32, y: f32, z: f32| voxel_of(Vec3::new(x, y, z), max);
        assert_eq!(v(0.0, 0.3, 0.999), UVec3::new(0, 0, 0));
        assert_eq!(v(3.25, 7.75, 299.5), UVec3::new(3, 7, 299));
        assert_eq!(v(-1e-6, -5.0, f32::NEG_INFINITY), UVec3::ZERO);
        assert_eq!(v(9.5, 1e9, f32::INFINITY), UVec3::new(9, 9, 300));
        assert!(v(f32::NAN, 2.0, 2.0).x <= 9);
        // An exact integer lands in its own voxel or the one below.
        let c = v(4.0, 4.0, 4.0);
        assert!(c.x == 4 || c.x == 3, "{c}");
    }
}
