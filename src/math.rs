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

/// `floor(x)` as an integer, by truncation: `f64::floor` is a libcall on baseline x86-64
/// (no SSE4.1), and these run per face and per piece. For `|x| < 2^53`.
#[inline]
pub fn floor_i64(x: f64) -> i64 {
    let t = x as i64;
    if (t as f64) > x {
        t - 1
    } else {
        t
    }
}

/// [`floor_i64`] for `f32` (`|x| < 2^24`).
#[inline]
pub fn floor_f32_i64(x: f32) -> i64 {
    let t = x as i64;
    if (t as f32) > x {
        t - 1
    } else {
        t
    }
}

/// `j.rem_euclid(k)` for `k > 0`, without the division where `j` is within one turn of
/// `0..k` (a sector index found from an angle nearly always is; a 64-bit `idiv` costs tens of
/// cycles).
#[inline]
pub fn wrap(j: i64, k: i64) -> i64 {
    if (0..k).contains(&j) {
        j
    } else if (-k..0).contains(&j) {
        j + k
    } else if (k..2 * k).contains(&j) {
        j - k
    } else {
        j.rem_euclid(k)
    }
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

/// `ln Γ(x)` for `x > 0` (Lanczos, g = 7, nine terms; relative error ~1e-15).
pub fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection: Γ(x) Γ(1 - x) = π / sin(π x).
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let t = x + G + 0.5;
    let sum = C[1..]
        .iter()
        .enumerate()
        .fold(C[0], |acc, (i, c)| acc + c / (x + i as f64 + 1.0));
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + sum.ln()
}

#[cfg(test)]
mod tests {
    #[test]
    fn wrap_is_rem_euclid() {
        for k in [1i64, 2, 7, 64] {
            for j in -3 * k - 2..3 * k + 2 {
                assert_eq!(super::wrap(j, k), j.rem_euclid(k), "{j} mod {k}");
            }
        }
        assert_eq!(super::wrap(i64::MIN, 5), i64::MIN.rem_euclid(5));
        assert_eq!(super::wrap(i64::MAX, 5), i64::MAX.rem_euclid(5));
    }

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

    #[test]
    fn ln_gamma_matches_known_values() {
        let pi = std::f64::consts::PI;
        for (x, want) in [
            (5.0, 24f64.ln()),
            (0.5, pi.sqrt().ln()),
            (1.0, 0.0),
            (0.1, 9.513_507_698_668_732f64.ln()),
            (100.5, 361.435_540_467_777_5),
        ] {
            let got = super::ln_gamma(x);
            assert!(
                (got - want).abs() < 1e-10 * (1.0 + want.abs()),
                "ln Γ({x}) = {got}, want {want}"
            );
        }
    }
}
