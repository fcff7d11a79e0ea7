//! Small numeric helpers for the hot paths.

/// `atan2(y, x)` in `[-π, π]` with an absolute error below 1e-6 rad (2.5e-7 from the fit, the rest f32
/// rounding near π): a degree-13 odd
/// polynomial for `atan` on `[0, 1]` (fitted by iterated weighted least squares) and the usual
/// octant folding. About four times faster than libm's, and exact enough that face lookups
/// agree with libm except within 1e-6 rad of a sector line.
#[inline]
pub fn atan2(y: f32, x: f32) -> f32 {
    use std::f32::consts::{FRAC_PI_2, PI};
    let (ax, ay) = (x.abs(), y.abs());
    let (num, den) = if ay > ax { (ax, ay) } else { (ay, ax) };
    if den == 0.0 {
        return if x.is_sign_negative() {
            PI.copysign(y)
        } else {
            0.0f32.copysign(y)
        };
    }
    let t = num / den;
    let t2 = t * t;
    let mut a: f32 = 0.006_811_76;
    a = a * t2 - 0.033_604_13;
    a = a * t2 + 0.079_623_57;
    a = a * t2 - 0.132_333_37;
    a = a * t2 + 0.198_078_15;
    a = a * t2 - 0.333_173_7;
    a = a * t2 + 0.999_996_1;
    let mut r = a * t;
    if ay > ax {
        r = FRAC_PI_2 - r;
    }
    if x < 0.0 {
        r = PI - r;
    }
    r.copysign(y)
}

/// A symmetric 3x3 direction tensor `d dᵀ` (or a weighted mean of them) as xx, yy, zz, xy, xz,
/// yz: the far fields keep one per cluster or voxel to know how segments are oriented.
pub type Tensor = [f32; 6];

/// `d dᵀ` of a unit direction.
#[inline]
pub fn outer(d: glam::Vec3) -> Tensor {
    [
        d.x * d.x,
        d.y * d.y,
        d.z * d.z,
        d.x * d.y,
        d.x * d.z,
        d.y * d.z,
    ]
}

/// The mean `sin` of the angle between unit direction `v` and segments whose mean `d dᵀ` is
/// `t`, estimated as `sqrt(1 - vᵀ t v)` (the root of the mean `sin²`): it scales their
/// apparent area seen from `v`.
#[inline]
pub fn mean_sin(t: &Tensor, v: glam::Vec3) -> f32 {
    let [xx, yy, zz, xy, xz, yz] = *t;
    let q = xx * v.x * v.x
        + yy * v.y * v.y
        + zz * v.z * v.z
        + 2.0 * (xy * v.x * v.y + xz * v.x * v.z + yz * v.y * v.z);
    (1.0 - q).max(0.0).sqrt()
}

#[cfg(test)]
mod tests {
    #[test]
    fn fast_atan2_is_accurate() {
        let mut worst = 0.0f64;
        for i in 0..200_000 {
            let a = i as f64 * 0.000_031_4 - std::f64::consts::PI;
            for r in [1e-3f64, 1.0, 1e4] {
                let (y, x) = ((a.sin() * r) as f32, (a.cos() * r) as f32);
                let want = (y as f64).atan2(x as f64);
                worst = worst.max((super::atan2(y, x) as f64 - want).abs());
            }
        }
        assert!(worst < 1e-6, "worst error {worst}");
        assert_eq!(super::atan2(0.0, -1.0), std::f32::consts::PI);
        assert_eq!(super::atan2(0.0, 0.0), 0.0);
    }
}
