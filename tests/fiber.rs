//! The fiber's colour under a white furnace against an independent numerical integration of
//! the same scattering function, written here from its formulas (d'Eon et al. 2011's `M_p`,
//! Chiang et al. 2016's `A_p` and `N_p`, as pbrt-v4's `HairBxDF` writes them) and integrated by
//! brute force: no table of igloo's is reused.

use glam::Vec3;
use igloo::shading::{sigma_a_from_melanin, Fiber};
use std::f64::consts::PI;

/// The fiber's parameters, in double precision.
#[derive(Clone, Copy)]
struct Params {
    sigma_a: [f64; 3],
    beta_m: f64,
    beta_n: f64,
    alpha: f64,
    eta: f64,
}

/// `ln I_0(x)` by its power series, summed until the terms no longer count.
fn ln_i0(x: f64) -> f64 {
    // I_0(x) = Σ (x²/4)^k / (k!)², scaled by e^-x so that large x does not overflow.
    let q = 0.25 * x * x;
    let (mut sum, mut term) = (0.0f64, (-x).exp());
    let mut k = 0.0f64;
    loop {
        sum += term;
        k += 1.0;
        term *= q / (k * k);
        if term < 1e-17 * sum && k > x {
            break;
        }
    }
    sum.ln() + x
}

/// d'Eon et al.'s longitudinal scattering of variance `v`.
fn m_p(sin_i: f64, cos_i: f64, sin_o: f64, cos_o: f64, v: f64) -> f64 {
    // 1 / (2 v sinh(1/v)) = e^(-1/v) / (v (1 - e^(-2/v))).
    let ln_norm = -1.0 / v - v.ln() - (-(-2.0 / v).exp()).ln_1p();
    (ln_i0(cos_i * cos_o / v) - sin_i * sin_o / v + ln_norm).exp()
}

/// Unpolarised Fresnel reflectance of a dielectric of index `eta` seen from outside.
fn fresnel(cos_i: f64, eta: f64) -> f64 {
    let cos_i = cos_i.clamp(0.0, 1.0);
    let sin_t2 = (1.0 - cos_i * cos_i) / (eta * eta);
    if sin_t2 >= 1.0 {
        return 1.0;
    }
    let cos_t = (1.0 - sin_t2).sqrt();
    let rs = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    let rp = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    0.5 * (rs * rs + rp * rp)
}

/// The logistic of scale `s` trimmed to `[-π, π]`, at `x` wrapped into that range.
fn trimmed_logistic(x: f64, s: f64) -> f64 {
    let x = (x + PI).rem_euclid(2.0 * PI) - PI;
    let density = |x: f64| {
        let e = (-x.abs() / s).exp();
        e / (s * (1.0 + e) * (1.0 + e))
    };
    let cdf = |x: f64| 1.0 / (1.0 + (-x / s).exp());
    density(x) / (cdf(PI) - cdf(-PI))
}

/// The fiber's white-furnace response toward an eye at `theta_o` from the tangent's normal
/// plane: `∫ f(ω_o, ω_i) dω_i` over the sphere, where `f` carries its cosine (pbrt's
/// `f |cos θ_i|`). `f` is evaluated on an `n_theta x n_phi` grid of directions, each value
/// averaged over the fiber's width by `n_h` offsets.
fn furnace_reference(
    p: &Params,
    theta_o: f64,
    n_theta: usize,
    n_phi: usize,
    n_h: usize,
) -> [f64; 3] {
    let (sin_o, cos_o) = theta_o.sin_cos();
    let v0 = (0.726 * p.beta_m + 0.812 * p.beta_m.powi(2) + 3.7 * p.beta_m.powi(20)).powi(2);
    let v = [v0, 0.25 * v0, 4.0 * v0, 4.0 * v0];
    let s = (PI / 8.0).sqrt()
        * (0.265 * p.beta_n + 1.194 * p.beta_n.powi(2) + 5.372 * p.beta_n.powi(22));
    // The eye direction tilted by the scales: R by -2α, TT by α, TRT by 4α.
    let tilted = |k: f64| {
        let a = k * p.alpha;
        ((theta_o + a).sin(), (theta_o + a).cos().abs())
    };
    let o = [tilted(-2.0), tilted(1.0), tilted(4.0), (sin_o, cos_o)];
    // Refraction of the eye ray's longitudinal and azimuthal angles.
    let sin_t = sin_o / p.eta;
    let cos_t = (1.0 - sin_t * sin_t).sqrt();
    let eta_p = (p.eta * p.eta - sin_o * sin_o).sqrt() / cos_o;
    // Per offset h = sin γ_o (substituted, so the quadrature follows the fiber's edge): the
    // attenuations A_p and the lobe centres Φ_p, with weight dh / 2.
    struct Offset {
        weight: f64,
        a: [[f64; 3]; 4],
        centre: [f64; 3],
    }
    let offsets: Vec<Offset> = (0..n_h)
        .map(|k| {
            let gamma_o = -0.5 * PI + PI * (k as f64 + 0.5) / n_h as f64;
            let h = gamma_o.sin();
            let weight = 0.5 * gamma_o.cos() * PI / n_h as f64;
            let gamma_t = (h / eta_p).asin();
            let f = fresnel(cos_o * gamma_o.cos(), p.eta);
            // Transmittance across the fiber, per colour channel.
            let t = p
                .sigma_a
                .map(|sigma| (-sigma * 2.0 * gamma_t.cos() / cos_t).exp());
            let tt = t.map(|t| (1.0 - f) * (1.0 - f) * t);
            let trt: [f64; 3] = std::array::from_fn(|c| tt[c] * t[c] * f);
            let rest: [f64; 3] = std::array::from_fn(|c| trt[c] * t[c] * f / (1.0 - t[c] * f));
            let a = [[f; 3], tt, trt, rest];
            let centre = [0.0, 1.0, 2.0].map(|q| 2.0 * q * gamma_t - 2.0 * gamma_o + q * PI);
            Offset { weight, a, centre }
        })
        .collect();
    // The azimuthal terms at each φ: Σ_h A_p(h) N_p(φ; h) dh/2 for R, TT, TRT, and the residual's
    // ∫ A_3 dh/2 / 2π.
    let d_phi = 2.0 * PI / n_phi as f64;
    let azimuthal: Vec<[[f64; 3]; 3]> = (0..n_phi)
        .map(|j| {
            let phi = -PI + d_phi * (j as f64 + 0.5);
            let mut n = [[0.0; 3]; 3];
            for off in &offsets {
                for (lobe, n) in n.iter_mut().enumerate() {
                    let w = off.weight * trimmed_logistic(phi - off.centre[lobe], s);
                    for (n, a) in n.iter_mut().zip(off.a[lobe]) {
                        *n += a * w;
                    }
                }
            }
            n
        })
        .collect();
    let mut residual = [0.0; 3];
    for off in &offsets {
        for (r, a) in residual.iter_mut().zip(off.a[3]) {
            *r += a * off.weight / (2.0 * PI);
        }
    }
    let d_theta = PI / n_theta as f64;
    let mut sum = [0.0; 3];
    for i in 0..n_theta {
        let theta_i = -0.5 * PI + d_theta * (i as f64 + 0.5);
        let (sin_i, cos_i) = theta_i.sin_cos();
        let m: [f64; 4] = std::array::from_fn(|q| m_p(sin_i, cos_i, o[q].0, o[q].1, v[q]));
        // dω = cos θ_i dθ_i dφ.
        let w = cos_i * d_theta * d_phi;
        for n in &azimuthal {
            for c in 0..3 {
                let f = m[0] * n[0][c] + m[1] * n[1][c] + m[2] * n[2][c] + m[3] * residual[c];
                sum[c] += f * w;
            }
        }
    }
    sum
}

/// igloo's fiber under the same furnace, integrated over the same kind of grid: the light it
/// sends to both sides ([`split_igloo`]).
fn furnace_igloo(fiber: &Fiber, theta_o: f64, n_theta: usize, n_phi: usize) -> [f64; 3] {
    let (forward, backward) = split_igloo(fiber, theta_o, n_theta, n_phi);
    std::array::from_fn(|c| forward[c] + backward[c])
}

fn params(fiber: &Fiber) -> Params {
    Params {
        sigma_a: fiber.sigma_a.to_array().map(f64::from),
        beta_m: fiber.beta_m.into(),
        beta_n: fiber.beta_n.into(),
        alpha: fiber.alpha.into(),
        eta: fiber.eta.into(),
    }
}

/// Brown, light brown and near-black hair: igloo's fiber reflects the colour that the formulas
/// give, channel by channel, within 1%, for eyes across the hair and along it.
#[test]
fn fiber_colour_matches_an_independent_integration() {
    for eumelanin in [0.3f32, 1.3, 8.0] {
        let fiber = Fiber::from_melanin(eumelanin, 0.0).unwrap();
        assert_eq!(fiber.sigma_a, sigma_a_from_melanin(eumelanin, 0.0));
        for theta_o in [0.0f64, 0.5, -1.0] {
            let want = furnace_reference(&params(&fiber), theta_o, 720, 720, 400);
            let got = furnace_igloo(&fiber, theta_o, 720, 720);
            eprintln!(
                "eumelanin {eumelanin} theta_o {theta_o}: igloo {got:.5?} reference {want:.5?}"
            );
            // Measured: within 2e-4 of each other (relative) in every case.
            for c in 0..3 {
                let err = (got[c] - want[c]).abs() / want[c];
                assert!(
                    err < 0.01,
                    "eumelanin {eumelanin}, theta_o {theta_o}, channel {c}: {} vs {}",
                    got[c],
                    want[c]
                );
            }
        }
    }
}

/// With no absorption the fiber scatters all it receives, up to the model's approximations
/// (the longitudinal lobes' tilt and their normalisation): both integrations say so.
#[test]
fn fiber_without_absorption_conserves_energy() {
    let fiber = Fiber::new(Vec3::ZERO, 0.3, 0.3, 2f32.to_radians(), 1.55).unwrap();
    for theta_o in [0.0f64, 0.5, -1.0] {
        let want = furnace_reference(&params(&fiber), theta_o, 720, 720, 400);
        let got = furnace_igloo(&fiber, theta_o, 720, 720);
        eprintln!("sigma_a 0 theta_o {theta_o}: igloo {got:.6?} reference {want:.6?}");
        // Measured: both 1 within 3e-6 (d'Eon's M_p and the trimmed logistic are normalised,
        // and the A_p sum to 1).
        for c in 0..3 {
            assert!(
                (want[c] - 1.0).abs() < 1e-4,
                "theta_o {theta_o}: {}",
                want[c]
            );
            assert!((got[c] - 1.0).abs() < 1e-3, "theta_o {theta_o}: {}", got[c]);
        }
    }
}

/// A fiber seen exactly along its tangent reflects everything at its grazing edge; without
/// absorption the residual lobe's series is then `0 / 0`. Every direction gives finite,
/// non-negative values, for every colour, white included.
#[test]
fn fiber_seen_along_its_tangent_is_finite() {
    for (t, color) in [Vec3::X, Vec3::new(1.0, 1.0, 1.0).normalize()]
        .into_iter()
        .flat_map(|t| [Vec3::ONE, Vec3::new(0.5, 0.3, 0.1), Vec3::splat(0.01)].map(|c| (t, c)))
    {
        let fiber = Fiber::from_color(color).unwrap();
        for wo in [t, -t] {
            let table = fiber.prepare(t, wo);
            for wi in [t, -t, Vec3::X, Vec3::new(0.3, -0.8, 0.5).normalize()] {
                let f = table.eval(wi);
                assert!(
                    f.is_finite() && f.min_element() >= 0.0,
                    "colour {color}, wo {wo}, wi {wi}: {f}"
                );
            }
        }
    }
}

/// igloo's fiber under a white furnace toward `theta` (by reciprocity, lit from `theta`),
/// `∫ f dω` over an `n_theta x n_phi` grid, split by where the light goes: onto the far side
/// of the fiber from the light (`|φ| > π/2`, forward) and back.
fn split_igloo(fiber: &Fiber, theta: f64, n_theta: usize, n_phi: usize) -> ([f64; 3], [f64; 3]) {
    let t = Vec3::Z;
    // By reciprocity the light's direction plays the eye's part.
    let wl = Vec3::new(theta.cos() as f32, 0.0, theta.sin() as f32);
    let table = fiber.prepare(t, wl);
    let (d_theta, d_phi) = (PI / n_theta as f64, 2.0 * PI / n_phi as f64);
    let (mut forward, mut backward) = ([0.0; 3], [0.0; 3]);
    for i in 0..n_theta {
        let theta_i = -0.5 * PI + d_theta * (i as f64 + 0.5);
        let (sin_i, cos_i) = theta_i.sin_cos();
        for j in 0..n_phi {
            let phi = -PI + d_phi * (j as f64 + 0.5);
            let w = Vec3::new(
                (cos_i * phi.cos()) as f32,
                (cos_i * phi.sin()) as f32,
                sin_i as f32,
            );
            let f = table.eval(w);
            let side = if phi.abs() > 0.5 * PI {
                &mut forward
            } else {
                &mut backward
            };
            for c in 0..3 {
                side[c] += f64::from(f[c]) * cos_i * d_theta * d_phi;
            }
        }
    }
    (forward, backward)
}

/// The fiber's forward and backward albedos, which its multiple scattering is made of, are
/// what its scattering function sends to each side, for blond, brown and near-black hair and
/// without absorption, for light across the fiber and along it.
#[test]
fn fiber_albedos_split_its_scattering_by_side() {
    let fibers = [0.3f32, 1.3, 8.0]
        .map(|e| Fiber::from_melanin(e, 0.0).unwrap())
        .into_iter()
        .chain([Fiber::new(Vec3::ZERO, 0.3, 0.3, 2f32.to_radians(), 1.55).unwrap()]);
    for fiber in fibers {
        for theta in [0.0f64, 0.5, -1.0, 1.3] {
            let (want_f, want_b) = split_igloo(&fiber, theta, 360, 720);
            let (got_f, got_b) = fiber.albedos(theta.sin() as f32);
            eprintln!(
                "sigma_a {} theta {theta}: forward {got_f} vs {want_f:.5?}, backward {got_b} vs {want_b:.5?}",
                fiber.sigma_a
            );
            for (got, want) in [(got_f, want_f), (got_b, want_b)] {
                for c in 0..3 {
                    let err = (f64::from(got[c]) - want[c]).abs();
                    assert!(
                        err < 0.01 * want[c] + 2e-4,
                        "sigma_a {}, theta {theta}, channel {c}: {} vs {}",
                        fiber.sigma_a,
                        got[c],
                        want[c]
                    );
                }
            }
        }
    }
}
