//! Shading: per-face visibility × per-face light × the BSDF, summed over the igloo.
//!
//! The light leaving a shading point toward the eye `ω_o` is
//! `L_o = Σ_f V_f L_f ∫_f S(ω_o, ω) dω`, with `V_f` the face's visibility ([`crate::scene`]),
//! `L_f` its mean incident radiance ([`crate::lighting`]) and `S` the scattering function with
//! its cosine. The face integral is exact where it is cheap (a Lambert surface's
//! `∫ cos = n · ∫ ω dω`, the Kajiya-Kay diffuse `∫ sin`), else `S` at the face's centre direction
//! times its solid angle. The per-face directions are what give a strand its specular highlights
//! (the paper's §1: the igloo keeps directional information).
//!
//! Materials:
//! - [`Material::Lambert`] for surfaces.
//! - [`Material::KajiyaKay`]: Kajiya & Kay 1989, diffuse `K_d sin θ_i / π²` (a white strand under
//!   a white environment is 1, the strand AO of [`crate::scene::ambient_occlusion`]) and a
//!   specular lobe `K_s cos^p(θ_i + θ_o)` normalised to integrate to `K_s` at normal incidence.
//! - [`Material::Fiber`]: the physically based fiber of d'Eon et al. 2011 and Chiang et al. 2016
//!   as pbrt-v4 writes it (lobes R, TT, TRT and a residual, longitudinal roughness `β_m`,
//!   azimuthal `β_n`, scale tilt `α`, index `η`, absorption `σ_a`), integrated over the fiber's
//!   width: the igloo gives no ray offset `h`, so the azimuthal terms are averaged over
//!   `h ∈ [-1, 1]` once per shading point into a table over `|φ|` (the far-field fiber of
//!   d'Eon et al.). With `σ_a = 0` it conserves energy (tested: the white furnace, to 1e-5).
//!   Its colour comes from its pigment: [`Fiber::from_melanin`] takes pbrt's eumelanin and
//!   pheomelanin concentrations (eumelanin 1.3 is brown), and one fiber under white light
//!   reflects the colour an independent integration of the same formulas gives, to 1e-4
//!   (`tests/fiber.rs`). [`Fiber::from_color`] instead aims at the colour of a whole head of
//!   hair after many bounces between fibers (Chiang et al.'s fit): its absorption is far
//!   lower, and a single fiber of it is nearly white. By default it also receives the light
//!   other fibers scatter to it ([`Fiber::multiple_scattering`]): Zinke et al. 2008's dual
//!   scattering on the faces, from their visibility alone (see `MultipleScattering`).
//!
//! A strand's opacity, the fraction of a pixel or a face its width covers, is no part of the
//! material: the visibility and the host's compositing weight the strand by it, and
//! [`Material::shade`] gives the radiance of the fiber itself.

use crate::scene::WorldFace;
use crate::Error;
use glam::Vec3;
use std::f32::consts::{PI, TAU};

/// What a shading point is made of.
#[derive(Clone, Debug, PartialEq)]
pub enum Material {
    /// A Lambert surface of this albedo.
    Lambert {
        /// Diffuse albedo.
        albedo: Vec3,
    },
    /// Kajiya-Kay hair.
    KajiyaKay(KajiyaKay),
    /// The physically based fiber model.
    Fiber(Fiber),
}

impl Material {
    /// Outgoing radiance toward `wo` (unit, pointing away from the point) at a point whose igloo
    /// axis is `axis` (a surface's unit normal; a strand's unit tangent), from the faces and
    /// their visibility and incident light (the same order, `F` values per hemisphere).
    /// `faces` are [`crate::face_directions`]' for the point: what depends on the angle from
    /// the axis alone is evaluated once per run of faces of one [`WorldFace::ring`].
    pub fn shade(
        &self,
        axis: Vec3,
        wo: Vec3,
        faces: &[WorldFace],
        visibility: &[f32],
        incident: &[Vec3],
    ) -> Vec3 {
        self.shade_spread(axis, wo, faces, visibility, None, incident)
    }

    /// [`Material::shade`] over faces that each stand for several (a cache record's bins),
    /// where `visibility` is each one's mean `V` and `root`, if given, its mean `√V`: what the
    /// fiber's light between fibers needs of the spread of `V` within each (a mean of `V^e`
    /// is not the mean's `e`-th power).
    pub(crate) fn shade_spread(
        &self,
        axis: Vec3,
        wo: Vec3,
        faces: &[WorldFace],
        visibility: &[f32],
        root: Option<&[f32]>,
        incident: &[Vec3],
    ) -> Vec3 {
        let lit = faces.iter().zip(visibility).zip(incident);
        match self {
            Material::Lambert { albedo } => {
                let e: Vec3 = lit
                    .map(|((g, &v), &l)| l * (v * axis.dot(g.vector_integral).max(0.0)))
                    .sum();
                *albedo * e / PI
            }
            Material::KajiyaKay(kk) => {
                let t_o = axis.dot(wo).clamp(-1.0, 1.0);
                let cos_o = (1.0 - t_o * t_o).max(0.0).sqrt();
                let mut lobe = PerRing::default();
                lit.map(|((g, &v), &l)| {
                    let lobe = lobe.get(g, || {
                        let t_i = axis.dot(g.direction).clamp(-1.0, 1.0);
                        let cos_i = (1.0 - t_i * t_i).max(0.0).sqrt();
                        // cos(θ_i + θ_o), θ the angle from the normal plane: the mirror cone.
                        let c = (cos_i * cos_o - t_i * t_o).max(0.0);
                        kk.norm * c.powf(kk.exponent)
                    });
                    let spec = kk.specular * (lobe * g.solid_angle);
                    l * v * (kk.diffuse * (g.sine_integral / (PI * PI)) + spec)
                })
                .sum()
            }
            Material::Fiber(fiber) => {
                let table = fiber.prepare(axis, wo);
                let mut m = PerRing::default();
                if !fiber.multiple_scattering {
                    return lit
                        .map(|((g, &v), &l)| {
                            let m = m.get(g, || table.longitudinal(table.sin_theta(g.direction)));
                            l * (v * g.solid_angle) * table.eval_with(g.direction, &m)
                        })
                        .sum();
                }
                let ms = MultipleScattering::new(fiber, faces, visibility);
                let mut terms = PerRing::default();
                // The light passed forward, the light scattered back, and what the point
                // would receive with nothing in the way.
                let (mut forward, mut back, mut open) = (Vec3::ZERO, Vec3::ZERO, Vec3::ZERO);
                for (i, ((g, &v), &l)) in lit.enumerate() {
                    let (m, through) = terms.get(g, || {
                        let sin = table.sin_theta(g.direction);
                        (table.longitudinal(sin), ms.through(sin))
                    });
                    let passed = match root {
                        None => transmitted(v, through),
                        Some(root) => transmitted_spread(v, root[i], through),
                    } * (l * g.solid_angle);
                    let once = table.eval_with(g.direction, &m);
                    forward += passed * once;
                    back += passed * (ms.back * (m[3] * table.back_side(g.direction)));
                    open += l * g.solid_angle * once;
                }
                // The hair behind gives back at most what the hair around took from the light
                // passed forward. Zinke's series assumes a slab of hair around the point;
                // without the bound, light hair gained light by being covered (white hair,
                // half covered, under an even sky: 8% above the open sky's answer).
                forward + back.min((open - forward).max(Vec3::ZERO))
            }
        }
    }
}

/// `|sin θ|` nodes, evenly spaced on `[0, 1]`, of a fiber's albedos in [`MultipleScattering`].
const ALBEDO_NODES: usize = 5;
/// The share of the light scattered back by the hair around a fiber that reaches it: Zinke et
/// al.'s density factor `d_b`.
const BACK_DENSITY: f32 = 0.7;

/// The light a fiber receives from the hair around it after more than one scattering event,
/// as the dual-scattering approximation of Zinke, Yuksel, Weber and Keyser (2008) puts it on
/// the igloo's faces.
///
/// - **Forward:** light that reaches the fiber through other fibers keeps, at each one it
///   meets, the part that fiber scatters forward (`a_f`, mostly the TT lobe) and keeps its
///   direction. A face of visibility `V` has optical depth `-ln V` through the hair; each
///   unit of it removes `1 - a_f` of the light instead of all of it, so the face passes
///   `V^(1 - a_f)` (per colour channel), which is `V` where nothing covers it and 0 where an
///   opaque surface does.
/// - **Backward:** light that passes the fiber and is scattered back by the hair behind it, a
///   lobe of energy `A_b` (Zinke et al.'s series over one and three backward events, from the
///   fiber's mean albedos), spread evenly in azimuth over the light's side and by the
///   fiber's residual longitudinal lobe, weighted by how much of the point's sphere is
///   covered (the hair around it, not assumed), and at most what the forward term lost
///   against the open sky (so that covering light hair never adds light).
struct MultipleScattering {
    /// `1 - a_f` at the nodes of `|sin θ|`.
    through: [Vec3; ALBEDO_NODES],
    /// The backward lobe's weight: `d_b A_b` times the covered share of the sphere.
    back: Vec3,
}

impl MultipleScattering {
    fn new(fiber: &Fiber, faces: &[WorldFace], visibility: &[f32]) -> MultipleScattering {
        let albedos = fiber.albedo_nodes();
        let (a_f, a_b) = mean_albedos(&albedos);
        let d = (Vec3::ONE - a_f * a_f).max(Vec3::splat(1e-3));
        let a_back = a_b * a_f * a_f / d + a_b * a_b * a_b * a_f * a_f / (d * d * d);
        let (open, all) = faces
            .iter()
            .zip(visibility)
            .fold((0.0, 0.0), |(o, a), (g, &v)| {
                (o + v * g.solid_angle, a + g.solid_angle)
            });
        let covered = if all > 0.0 {
            (1.0 - open / all).clamp(0.0, 1.0)
        } else {
            0.0
        };
        MultipleScattering {
            through: albedos.map(|a| Vec3::ONE - a.0),
            back: a_back * (BACK_DENSITY * covered),
        }
    }

    /// `1 - a_f` for light arriving at `sin θ` `sin` from the tangent, interpolated.
    fn through(&self, sin: f32) -> Vec3 {
        let x = sin.abs().min(1.0) * (ALBEDO_NODES - 1) as f32;
        let k = (x as usize).min(ALBEDO_NODES - 2);
        let f = x - k as f32;
        self.through[k] * (1.0 - f) + self.through[k + 1] * f
    }
}

/// [`Fiber::albedos`] at `|sin θ|` evenly spaced on `[0, 1]`.
type AlbedoNodes = [(Vec3, Vec3); ALBEDO_NODES];

/// The means over the sphere of albedo nodes, uniform in `sin θ`: the trapezoid rule.
fn mean_albedos(albedos: &AlbedoNodes) -> (Vec3, Vec3) {
    let last = (ALBEDO_NODES - 1) as f32;
    let mean = |pick: fn(&(Vec3, Vec3)) -> Vec3| {
        let sum: Vec3 = albedos.iter().map(pick).sum();
        (sum - 0.5 * (pick(&albedos[0]) + pick(&albedos[ALBEDO_NODES - 1]))) / last
    };
    (mean(|a| a.0), mean(|a| a.1))
}

/// Folds into each face's incident light what it passes through hair whose fibers pass on
/// `forward` of the light they meet ([`Fiber::mean_albedos`]), and sets the face's visibility
/// to 1: a face of visibility `V` passes `V^(1 - forward)` (per colour channel; `V` itself
/// where `forward` is 0, 0 where `V` is). For points that scatter the light once, the ground
/// or a head under hair: [`Material::shade`] over the result is their light with the hair's
/// forward scattering, where the visibility alone dims the light as grey occluders would.
/// A fiber with [`Fiber::multiple_scattering`] does this itself.
pub fn light_through_hair(visibility: &mut [f32], incident: &mut [Vec3], forward: Vec3) {
    let through = Vec3::ONE - forward.clamp(Vec3::ZERO, Vec3::ONE);
    for (v, l) in visibility.iter_mut().zip(incident) {
        *l *= transmitted(*v, through);
        *v = 1.0;
    }
}

/// The mean of [`transmitted`] over faces of mean visibility `mean` and mean `√V` `root`:
/// `mean (root / mean)^(2 (1 - e))` for exponent `e`, which is exact where the faces' `V` are
/// all one value, and where each is either 0 or one value (a bin at the edge of an opaque
/// surface), and interpolates `ln` of the mean of `V^e` linearly in `e` between them.
fn transmitted_spread(mean: f32, root: f32, through: Vec3) -> Vec3 {
    if mean <= 0.0 || root <= 0.0 {
        return Vec3::ZERO;
    }
    // √V >= V on [0, 1], so the ratio is at least 1 but for rounding.
    let spread = (root / mean).max(1.0).ln();
    let e = |t: f32| (mean * (spread * 2.0 * (1.0 - t)).exp()).min(1.0);
    Vec3::new(e(through.x), e(through.y), e(through.z))
}

/// What a face of visibility `v` passes when each unit of its optical depth removes `through`
/// of the light (per channel): `v^through`.
fn transmitted(v: f32, through: Vec3) -> Vec3 {
    if v <= 0.0 {
        Vec3::ZERO
    } else if v >= 1.0 {
        Vec3::ONE
    } else {
        let depth = v.ln();
        Vec3::new(
            (depth * through.x).exp(),
            (depth * through.y).exp(),
            (depth * through.z).exp(),
        )
    }
}

/// A term that depends on a face's angle from the axis alone (a hair material's mirror cone
/// or longitudinal lobes): computed at the first face of each run of faces of one ring
/// ([`WorldFace::ring`]), whose faces all lie at that angle, and reused for the rest.
#[derive(Default)]
struct PerRing<T> {
    ring: Option<u32>,
    value: T,
}

impl<T: Copy> PerRing<T> {
    fn get(&mut self, face: &WorldFace, term: impl FnOnce() -> T) -> T {
        if self.ring != Some(face.ring) {
            (self.ring, self.value) = (Some(face.ring), term());
        }
        self.value
    }
}

/// A material prepared for one shading point and eye direction, for evaluating the scattering
/// function direction by direction (a Monte Carlo reference's needs; igloo itself uses
/// [`Material::shade`]).
#[derive(Clone, Debug)]
pub enum Prepared<'a> {
    /// Lambert or Kajiya-Kay: evaluated directly.
    Direct(&'a Material, Vec3, Vec3),
    /// The fiber's per-point table.
    Fiber(Box<FiberTable>),
}

impl Material {
    /// Prepare [`Prepared::eval`] for a point of igloo axis `axis` seen from `wo`.
    pub fn prepare(&self, axis: Vec3, wo: Vec3) -> Prepared<'_> {
        match self {
            Material::Fiber(f) => Prepared::Fiber(Box::new(f.prepare(axis, wo))),
            m => Prepared::Direct(m, axis, wo),
        }
    }
}

impl Prepared<'_> {
    /// The scattering function with its cosine, per unit solid angle, from unit direction
    /// `wi`: what [`Material::shade`] integrates over each face. Lambert is 0 below the
    /// surface.
    pub fn eval(&self, wi: Vec3) -> Vec3 {
        match self {
            Prepared::Fiber(t) => t.eval(wi),
            Prepared::Direct(Material::Lambert { albedo }, n, _) => {
                *albedo * (n.dot(wi).max(0.0) / PI)
            }
            Prepared::Direct(Material::KajiyaKay(kk), t, wo) => {
                let (t_i, t_o) = (t.dot(wi).clamp(-1.0, 1.0), t.dot(*wo).clamp(-1.0, 1.0));
                let (cos_i, cos_o) = (
                    (1.0 - t_i * t_i).max(0.0).sqrt(),
                    (1.0 - t_o * t_o).max(0.0).sqrt(),
                );
                let c = (cos_i * cos_o - t_i * t_o).max(0.0);
                kk.diffuse * (cos_i / (PI * PI)) + kk.specular * (kk.norm * c.powf(kk.exponent))
            }
            Prepared::Direct(Material::Fiber(f), t, wo) => f.prepare(*t, *wo).eval(wi),
        }
    }
}

/// Kajiya-Kay hair: a diffuse and a specular term.
#[derive(Clone, Debug, PartialEq)]
pub struct KajiyaKay {
    /// Diffuse colour `K_d`.
    pub diffuse: Vec3,
    /// Specular colour `K_s`.
    pub specular: Vec3,
    /// Specular exponent `p`.
    pub exponent: f32,
    /// `1 / (2π ∫ cos^(p+1) θ dθ)`: the lobe integrates to 1 at normal incidence.
    norm: f32,
}

impl KajiyaKay {
    /// A Kajiya-Kay material; the exponent must be finite and in `[0, 10000]`, colours finite
    /// and non-negative.
    pub fn new(diffuse: Vec3, specular: Vec3, exponent: f32) -> Result<KajiyaKay, Error> {
        let ok = |c: Vec3| c.is_finite() && c.min_element() >= 0.0;
        if !(ok(diffuse) && ok(specular) && (0.0..=10000.0).contains(&exponent)) {
            return Err(Error::invalid(
                "Kajiya-Kay: colours must be finite and non-negative, the exponent in [0, 10000]",
            ));
        }
        // ∫_{-π/2}^{π/2} cos^n θ dθ = √π Γ((n+1)/2) / Γ(n/2 + 1), n = p + 1.
        let n = exponent as f64 + 1.0;
        let integral = (std::f64::consts::PI.sqrt().ln() + crate::math::ln_gamma(0.5 * (n + 1.0))
            - crate::math::ln_gamma(0.5 * n + 1.0))
        .exp();
        Ok(KajiyaKay {
            diffuse,
            specular,
            exponent,
            norm: (1.0 / (std::f64::consts::TAU * integral)) as f32,
        })
    }
}

/// The physically based hair fiber (d'Eon 2011, Chiang 2016; pbrt-v4's `HairBxDF`), averaged
/// over the fiber's width.
#[derive(Clone, Debug, PartialEq)]
pub struct Fiber {
    /// Absorption coefficient per unit fiber radius (pbrt's `σ_a`).
    pub sigma_a: Vec3,
    /// Longitudinal roughness `β_m` in `(0, 1]`.
    pub beta_m: f32,
    /// Azimuthal roughness `β_n` in `(0, 1]`.
    pub beta_n: f32,
    /// Scale tilt `α` in radians (about 2° for human hair).
    pub alpha: f32,
    /// Index of refraction (1.55 for keratin).
    pub eta: f32,
    /// Whether [`Material::shade`] adds the light other fibers scatter to it (forward through
    /// the hair, and back from the hair behind it: see the module). On by default; off, a
    /// fiber receives only the light that passes the hair unscattered.
    pub multiple_scattering: bool,
}

/// Absorption of eumelanin per unit concentration, linear RGB, per unit fiber radius (pbrt-v4's
/// constants, after Donner & Jensen's spectra).
const EUMELANIN_SIGMA_A: Vec3 = Vec3::new(0.419, 0.697, 1.37);
/// Absorption of pheomelanin per unit concentration, as [`EUMELANIN_SIGMA_A`].
const PHEOMELANIN_SIGMA_A: Vec3 = Vec3::new(0.187, 0.4, 1.05);

/// The fiber's absorption [`Fiber::sigma_a`] from the concentrations of its two pigments, as
/// pbrt-v4's `SigmaAFromConcentration`: `eumelanin` (brown-black; about 0.3 blond, 1.3 brown,
/// 8 black) and `pheomelanin` (red-yellow). Unlike a colour, which [`Fiber::from_color`] turns
/// into the absorption that gives it after many bounces among many fibers, this is the
/// pigment itself: one fiber under white light reflects its single-scattering colour.
pub fn sigma_a_from_melanin(eumelanin: f32, pheomelanin: f32) -> Vec3 {
    EUMELANIN_SIGMA_A * eumelanin + PHEOMELANIN_SIGMA_A * pheomelanin
}

/// Azimuthal table resolution over `|φ| ∈ [0, π]`.
const PHI_BINS: usize = 48;
/// The fiber's width is averaged over per shading point at these offsets `h = sin γ` (`γ` the
/// angle of the surface normal from the eye, mirrored to `-h`): Gauss-Legendre nodes in `γ` on
/// `[0, π/2]` with weights `w_k cos γ_k` (as `dh = cos γ dγ`), normalised to sum to 1. In `h`
/// the attenuations rise steeply at the fiber's edge, where Fresnel reflection goes to 1; in
/// `γ` they are smooth: six nodes average them to 1e-4, where four Gauss-Legendre nodes in `h`
/// lost 8% of the surface reflection `R`.
const GAUSS_GAMMA: [(f32, f32); 6] = [
    (0.053_038_32, 0.134_368_73),
    (0.266_085_53, 0.273_370_02),
    (0.597_987_1, 0.303_726_88),
    (0.972_809_2, 0.206_894_45),
    (1.304_710_8, 0.074_506_55),
    (1.517_758, 0.007_133_382),
];

impl Fiber {
    /// A fiber of the given parameters (see the fields); errors on values out of range.
    pub fn new(
        sigma_a: Vec3,
        beta_m: f32,
        beta_n: f32,
        alpha: f32,
        eta: f32,
    ) -> Result<Fiber, Error> {
        let in01 = |x: f32| x > 0.0 && x <= 1.0;
        if !(sigma_a.is_finite()
            && sigma_a.min_element() >= 0.0
            && in01(beta_m)
            && in01(beta_n)
            && alpha.is_finite()
            && alpha.abs() < 0.5
            && eta > 1.0
            && eta < 4.0)
        {
            return Err(Error::invalid(
                "fiber: need finite non-negative sigma_a, beta_m and beta_n in (0, 1], |alpha| < 0.5 rad, eta in (1, 4)",
            ));
        }
        Ok(Fiber {
            sigma_a,
            beta_m,
            beta_n,
            alpha,
            eta,
            multiple_scattering: true,
        })
    }

    /// Human hair of the given colour (linear RGB reflectance in `(0, 1)`) with `β_m = 0.3`,
    /// `β_n = 0.3`, `α = 2°`, `η = 1.55`.
    pub fn from_color(color: Vec3) -> Result<Fiber, Error> {
        Fiber::with_color(color, 0.3, 0.3, 2f32.to_radians(), 1.55)
    }

    /// A fiber whose `σ_a` gives about the colour `color` (linear RGB reflectance, clamped to
    /// `[1e-4, 0.9999]`) at azimuthal roughness `β_n`: Chiang et al. 2016's fit, as pbrt-v4's
    /// `SigmaAFromReflectance`.
    pub fn with_color(
        color: Vec3,
        beta_m: f32,
        beta_n: f32,
        alpha: f32,
        eta: f32,
    ) -> Result<Fiber, Error> {
        if !color.is_finite() {
            return Err(Error::invalid("fiber: colour must be finite"));
        }
        let c = color.clamp(Vec3::splat(1e-4), Vec3::splat(0.9999));
        let b = beta_n;
        let d = 5.969 - 0.215 * b + 2.532 * b.powi(2) - 10.73 * b.powi(3)
            + 5.574 * b.powi(4)
            + 0.245 * b.powi(5);
        let sigma = |x: f32| (x.ln() / d).powi(2);
        Fiber::new(
            Vec3::new(sigma(c.x), sigma(c.y), sigma(c.z)),
            beta_m,
            beta_n,
            alpha,
            eta,
        )
    }

    /// Human hair of the given melanin concentrations (see [`sigma_a_from_melanin`]) with
    /// `β_m = 0.3`, `β_n = 0.3`, `α = 2°`, `η = 1.55`: eumelanin 0.3 is blond, 1.3 brown, 8
    /// near black; pheomelanin adds red.
    pub fn from_melanin(eumelanin: f32, pheomelanin: f32) -> Result<Fiber, Error> {
        Fiber::with_melanin(eumelanin, pheomelanin, 0.3, 0.3, 2f32.to_radians(), 1.55)
    }

    /// A fiber of the given melanin concentrations (see [`sigma_a_from_melanin`]) and the
    /// other parameters as [`Fiber::new`] takes them.
    pub fn with_melanin(
        eumelanin: f32,
        pheomelanin: f32,
        beta_m: f32,
        beta_n: f32,
        alpha: f32,
        eta: f32,
    ) -> Result<Fiber, Error> {
        if !(eumelanin >= 0.0 && pheomelanin >= 0.0) {
            return Err(Error::invalid(
                "fiber: melanin concentrations must be non-negative",
            ));
        }
        Fiber::new(
            sigma_a_from_melanin(eumelanin, pheomelanin),
            beta_m,
            beta_n,
            alpha,
            eta,
        )
    }

    /// Longitudinal variances `v_p` of lobes R, TT, TRT and the residual.
    fn variances(&self) -> [f32; 4] {
        let b = self.beta_m;
        let v0 = (0.726 * b + 0.812 * b * b + 3.7 * b.powi(20)).powi(2);
        [v0, 0.25 * v0, 4.0 * v0, 4.0 * v0]
    }

    /// Logistic scale `s` of the azimuthal lobes.
    fn scale(&self) -> f32 {
        let b = self.beta_n;
        (PI / 8.0).sqrt() * (0.265 * b + 1.194 * b * b + 5.372 * b.powi(22))
    }

    /// The per-point evaluator for tangent `t` and outgoing direction `wo`.
    pub fn prepare(&self, t: Vec3, wo: Vec3) -> FiberTable {
        let sin_o = t.dot(wo).clamp(-1.0, 1.0);
        let cos_o = (1.0 - sin_o * sin_o).max(0.0).sqrt();
        let s = self.scale();
        let sin_t = sin_o / self.eta;
        let cos_t = (1.0 - sin_t * sin_t).max(1e-6).sqrt();
        let etap = (self.eta * self.eta - sin_o * sin_o).sqrt() / cos_o.max(1e-6);
        let mut az = [[Vec3::ZERO; PHI_BINS + 1]; 3];
        // The logistic trimmed to [-π, π]: its normalisation, once.
        let cdf = |x: f32| 1.0 / (1.0 + (-x / s).exp());
        let norm = 1.0 / (cdf(PI) - cdf(-PI));
        let mut residual = Vec3::ZERO;
        for &(gamma, w) in &GAUSS_GAMMA {
            let (x, cos_gamma_o) = gamma.sin_cos();
            for (h, gamma_o) in [(-x, -gamma), (x, gamma)] {
                let w = 0.5 * w;
                let sin_gt = (h / etap).clamp(-1.0, 1.0);
                let cos_gt = (1.0 - sin_gt * sin_gt).sqrt();
                let gamma_t = sin_gt.asin();
                let tr = (-self.sigma_a * (2.0 * cos_gt / cos_t)).exp();
                let a = attenuations(cos_o * cos_gamma_o, self.eta, tr);
                for (p, lobe) in az.iter_mut().enumerate() {
                    let phi_p = 2.0 * p as f32 * gamma_t - 2.0 * gamma_o + p as f32 * PI;
                    add_logistic(lobe, phi_p, s, a[p] * (w * norm));
                }
                residual += a[3] * w;
            }
        }
        // The h-average is symmetric in φ (h -> -h mirrors each lobe), so |φ| suffices; the
        // table above sampled only one sign of φ per h, and the mirrored h covers the other.
        let (sa, ca) = self.alpha.sin_cos();
        let (s2a, c2a) = (2.0 * self.alpha).sin_cos();
        let (s4a, c4a) = (4.0 * self.alpha).sin_cos();
        // Lobe-shifted outgoing angles: R by -2α, TT by +α, TRT by +4α (pbrt-v4).
        let tilt = |c: f32, s: f32, sign: f32| {
            (
                sin_o * c + sign * cos_o * s,
                (cos_o * c - sign * sin_o * s).abs(),
            )
        };
        FiberTable {
            t,
            wo_perp: (wo - t * sin_o).normalize_or_zero(),
            shifted: [
                tilt(c2a, s2a, -1.0),
                tilt(ca, sa, 1.0),
                tilt(c4a, s4a, 1.0),
                (sin_o, cos_o),
            ],
            m: self.variances().map(Longitudinal::new),
            az,
            residual: residual / TAU,
        }
    }
}

impl Fiber {
    /// How light arriving at `sin θ` `sin_i` from the tangent leaves the fiber, averaged over
    /// its width, per colour channel: the fraction scattered forward (onto the far side of the
    /// fiber, `|φ| > π/2`) and backward. Their sum is the fiber's albedo (1 without
    /// absorption). It depends on `|sin θ|` alone: the tilt `α` moves the lobes, not their
    /// energy.
    pub fn albedos(&self, sin_i: f32) -> (Vec3, Vec3) {
        let sin_i = sin_i.clamp(-1.0, 1.0);
        let cos_i = (1.0 - sin_i * sin_i).max(0.0).sqrt();
        let s = self.scale();
        let sin_t = sin_i / self.eta;
        let cos_t = (1.0 - sin_t * sin_t).max(1e-6).sqrt();
        let etap = (self.eta * self.eta - sin_i * sin_i).sqrt() / cos_i.max(1e-6);
        let cdf = |x: f32| 1.0 / (1.0 + (-x / s).exp());
        let norm = 1.0 / (cdf(PI) - cdf(-PI));
        // The trimmed logistic's mass on [a, b] ∩ [-π, π].
        let mass = |a: f32, b: f32| {
            let (a, b) = (a.max(-PI), b.min(PI));
            if b > a {
                (cdf(b) - cdf(a)) * norm
            } else {
                0.0
            }
        };
        let (mut forward, mut backward) = (Vec3::ZERO, Vec3::ZERO);
        for &(gamma, w) in &GAUSS_GAMMA {
            let (x, cos_gamma) = gamma.sin_cos();
            for (h, gamma_i) in [(-x, -gamma), (x, gamma)] {
                let w = 0.5 * w;
                let sin_gt = (h / etap).clamp(-1.0, 1.0);
                let cos_gt = (1.0 - sin_gt * sin_gt).sqrt();
                let tr = (-self.sigma_a * (2.0 * cos_gt / cos_t)).exp();
                let a = attenuations(cos_i * cos_gamma, self.eta, tr);
                for (p, a) in a.iter().take(3).enumerate() {
                    let centre =
                        wrap_pi(2.0 * p as f32 * sin_gt.asin() - 2.0 * gamma_i + p as f32 * PI);
                    // Offsets from the centre that land at |φ| > π/2.
                    let f = mass(0.5 * PI - centre, 1.5 * PI - centre)
                        + mass(-1.5 * PI - centre, -0.5 * PI - centre);
                    forward += *a * (w * f);
                    backward += *a * (w * (1.0 - f));
                }
                // The residual is spread evenly in φ.
                forward += a[3] * (0.5 * w);
                backward += a[3] * (0.5 * w);
            }
        }
        (forward, backward)
    }

    /// [`Fiber::albedos`] averaged over all directions of the light: what hair of this fiber
    /// passes on forward and back where the strands' directions are not known (light through
    /// the hair onto a surface, [`light_through_hair`]).
    pub fn mean_albedos(&self) -> (Vec3, Vec3) {
        mean_albedos(&self.albedo_nodes())
    }

    /// [`Fiber::albedos`] at the nodes. Every fiber shaded with its light between fibers needs
    /// them (each a quadrature over the fiber's width, about 5 µs together), and a host
    /// shades the same fiber point after point: the last fiber's nodes are kept per thread,
    /// by the parameters they depend on.
    fn albedo_nodes(&self) -> AlbedoNodes {
        type Key = [u32; 5];
        thread_local! {
            static LAST: std::cell::Cell<Option<(Key, AlbedoNodes)>> =
                const { std::cell::Cell::new(None) };
        }
        let key = [
            self.sigma_a.x.to_bits(),
            self.sigma_a.y.to_bits(),
            self.sigma_a.z.to_bits(),
            self.beta_n.to_bits(),
            self.eta.to_bits(),
        ];
        if let Some((k, nodes)) = LAST.get() {
            if k == key {
                return nodes;
            }
        }
        let last = (ALBEDO_NODES - 1) as f32;
        let nodes = std::array::from_fn(|k| self.albedos(k as f32 / last));
        LAST.set(Some((key, nodes)));
        nodes
    }
}

/// A fiber prepared for one shading point and eye direction: `eval(ω_i)` is `S(ω_o, ω_i)`.
#[derive(Clone, Debug)]
pub struct FiberTable {
    t: Vec3,
    wo_perp: Vec3,
    /// `(sin θ_o, cos θ_o)` shifted for each lobe (R, TT, TRT, residual).
    shifted: [(f32, f32); 4],
    m: [Longitudinal; 4],
    /// `Σ_h w_h A_p(h) N_p(φ; h)` at `|φ| = π k / PHI_BINS`, lobes R, TT, TRT.
    az: [[Vec3; PHI_BINS + 1]; 3],
    /// `Σ_h w_h A_3(h) / 2π`.
    residual: Vec3,
}

impl FiberTable {
    /// The scattering function toward the prepared `ω_o` from unit direction `wi` (per unit
    /// solid angle; its cosine is included, as in pbrt's `f · |cos θ|`).
    pub fn eval(&self, wi: Vec3) -> Vec3 {
        self.eval_with(wi, &self.longitudinal(self.sin_theta(wi)))
    }

    /// `sin θ` of unit direction `wi`: its cosine with the tangent.
    fn sin_theta(&self, wi: Vec3) -> f32 {
        self.t.dot(wi).clamp(-1.0, 1.0)
    }

    /// The longitudinal terms `M_p` of lobes R, TT, TRT and the residual from a direction of
    /// `sin θ_i` `sin_i`.
    fn longitudinal(&self, sin_i: f32) -> [f32; 4] {
        let cos_i = (1.0 - sin_i * sin_i).max(0.0).sqrt();
        std::array::from_fn(|p| {
            let (so, co) = self.shifted[p];
            self.m[p].eval(cos_i, co, sin_i, so)
        })
    }

    /// `1 / π` where `wi` lies on the eye's side of the fiber (`|φ| < π/2`), else 0: the
    /// azimuthal spread of light scattered back toward its source by the hair around.
    fn back_side(&self, wi: Vec3) -> f32 {
        let wi_perp = wi - self.t * self.sin_theta(wi);
        if wi_perp.dot(self.wo_perp) > 0.0 {
            1.0 / PI
        } else {
            0.0
        }
    }

    /// [`FiberTable::eval`] with the longitudinal terms `m` given.
    fn eval_with(&self, wi: Vec3, m: &[f32; 4]) -> Vec3 {
        let sin_i = self.sin_theta(wi);
        let wi_perp = (wi - self.t * sin_i).normalize_or_zero();
        let cos_phi = wi_perp.dot(self.wo_perp).clamp(-1.0, 1.0);
        let phi = if wi_perp == Vec3::ZERO || self.wo_perp == Vec3::ZERO {
            0.5 * PI
        } else {
            cos_phi.acos()
        };
        let x = phi / PI * PHI_BINS as f32;
        let k = (x as usize).min(PHI_BINS - 1);
        let f = x - k as f32;
        let mut out = Vec3::ZERO;
        for (az, m) in self.az.iter().zip(m) {
            out += (az[k] * (1.0 - f) + az[k + 1] * f) * *m;
        }
        out + self.residual * m[3]
    }
}

/// Attenuations `A_p` of lobes R, TT, TRT and the residual where the eye ray meets the fiber
/// at incident cosine `cos_i` (`cos θ_o cos γ_o`) and is transmitted by `tr` on each pass.
fn attenuations(cos_i: f32, eta: f32, tr: Vec3) -> [Vec3; 4] {
    let f = fresnel_dielectric(cos_i, eta);
    let a0 = Vec3::splat(f);
    let a1 = tr * (1.0 - f) * (1.0 - f);
    let a2 = a1 * tr * f;
    // At grazing incidence without absorption `tr f = 1`, where `a2` is 0: the floor keeps
    // the residual at 0 there instead of 0 / 0.
    let a3 = a2 * tr * f / (Vec3::ONE - tr * f).max(Vec3::splat(1e-6));
    [a0, a1, a2, a3]
}

/// Fresnel reflectance of a dielectric interface for an incident cosine (unpolarised).
fn fresnel_dielectric(cos_i: f32, eta: f32) -> f32 {
    let cos_i = cos_i.clamp(0.0, 1.0);
    let sin2_t = (1.0 - cos_i * cos_i) / (eta * eta);
    if sin2_t >= 1.0 {
        return 1.0;
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    let r_parl = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    let r_perp = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    0.5 * (r_parl * r_parl + r_perp * r_perp)
}

/// The longitudinal scattering `M_p` (d'Eon et al. 2011) of variance `v`, its constants
/// computed once; the log form for small `v`.
#[derive(Clone, Copy, Debug)]
struct Longitudinal {
    inv_v: f32,
    /// `-1/v + ln 2 + ln(1/(2v))` (log form) or `1 / (2 v sinh(1/v))`.
    constant: f32,
}

impl Longitudinal {
    fn new(v: f32) -> Longitudinal {
        let constant = if v <= 0.1 {
            -1.0 / v + std::f32::consts::LN_2 + (1.0 / (2.0 * v)).ln()
        } else {
            1.0 / ((1.0 / v).sinh() * 2.0 * v)
        };
        Longitudinal {
            inv_v: 1.0 / v,
            constant,
        }
    }

    fn eval(&self, cos_i: f32, cos_o: f32, sin_i: f32, sin_o: f32) -> f32 {
        let a = cos_i * cos_o * self.inv_v;
        let b = sin_i * sin_o * self.inv_v;
        if self.inv_v >= 10.0 {
            (log_i0(a) - b + self.constant).exp()
        } else {
            (-b).exp() * i0(a) * self.constant
        }
    }
}

/// The modified Bessel function `I_0`, by Abramowitz & Stegun's polynomials 9.8.1 and 9.8.2
/// (relative error below 1e-6; ten terms of its series, pbrt's, lost 2% toward `x = 12`, at
/// the peak of the surface reflection's longitudinal lobe).
fn i0(x: f32) -> f32 {
    let x = x.abs();
    if x < 3.75 {
        let t = (x / 3.75) * (x / 3.75);
        1.0 + t
            * (3.515_622_9
                + t * (3.089_942_4
                    + t * (1.206_749_2 + t * (0.265_973_2 + t * (0.036_076_8 + t * 0.004_581_3)))))
    } else {
        x.exp() * i0_scaled_tail(x)
    }
}

/// `√x e^-x I_0(x)` for `x >= 3.75` (Abramowitz & Stegun 9.8.2), divided by `√x`.
fn i0_scaled_tail(x: f32) -> f32 {
    let t = 3.75 / x;
    let p = 0.398_942_3
        + t * (0.013_285_92
            + t * (0.002_253_19
                + t * (-0.001_575_65
                    + t * (0.009_162_81
                        + t * (-0.020_577_06
                            + t * (0.026_355_37 + t * (-0.016_476_33 + t * 0.003_923_77)))))));
    p / x.sqrt()
}

/// `ln I_0(x)`, without overflow for large `x`.
fn log_i0(x: f32) -> f32 {
    let x = x.abs();
    if x < 3.75 {
        i0(x).ln()
    } else {
        x + i0_scaled_tail(x).ln()
    }
}

/// The logistic density of scale `s` (trimmed to `[-π, π]` by the caller's normalisation).
#[cfg(test)]
fn logistic(x: f32, s: f32) -> f32 {
    let e = (-x.abs() / s).exp();
    e / (s * (1.0 + e) * (1.0 + e))
}

/// Add `weight` times the logistic density of scale `s` centred on `centre` to each bin of
/// `lobe`, at `φ_k = π k / PHI_BINS` with `φ_k - centre` wrapped into `[-π, π]`. The
/// exponential `e^(-|x|/s)` steps by a constant factor from bin to bin, so it is taken by that
/// factor along each run of bins on one side of the centre, with an `exp` only where a run
/// starts (or where it has underflowed): three or four per lobe instead of one per bin.
fn add_logistic(lobe: &mut [Vec3; PHI_BINS + 1], centre: f32, s: f32, weight: Vec3) {
    let step = PI / PHI_BINS as f32;
    let toward = (step / s).exp();
    let away = 1.0 / toward;
    let weight = weight / s;
    let x0 = wrap_pi(-centre);
    let (mut before, mut e) = (0.0f32, 0.0f32);
    for (k, slot) in lobe.iter_mut().enumerate() {
        let x = x0 + step * k as f32;
        // At most one wrap: φ_k - centre spans π from x0 in [-π, π].
        let x = if x > PI { x - TAU } else { x };
        // A run starts at the first bin, at the centre and at the wrap (a change of sign).
        let starts = k == 0 || (x < 0.0) != (before < 0.0);
        e = if starts || (x < 0.0 && e < 1e-30) {
            (-x.abs() / s).exp()
        } else if x < 0.0 {
            e * toward
        } else {
            e * away
        };
        before = x;
        *slot += weight * (e / ((1.0 + e) * (1.0 + e)));
    }
}

/// An angle wrapped into `[-π, π]`.
fn wrap_pi(x: f32) -> f32 {
    // By `floor`, not `rem_euclid` (a call to `fmodf`, a third of the fiber's preparation).
    let y = x - TAU * ((x + PI) / TAU).floor();
    y.clamp(-PI, PI)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::igloo::{Layout, LayoutParams};
    use crate::scene::face_directions;
    use crate::visibility::{Options, ShadingPoint};

    /// Uniform directions on the sphere from a fixed low-discrepancy sequence.
    fn sphere_points(n: usize) -> impl Iterator<Item = Vec3> {
        let golden = (5f32.sqrt() - 1.0) * 0.5;
        (0..n).map(move |i| {
            let z = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
            let phi = TAU * (i as f32 * golden).fract();
            let r = (1.0 - z * z).sqrt();
            Vec3::new(r * phi.cos(), r * phi.sin(), z)
        })
    }

    /// White furnace: with no absorption the fiber scatters all light it receives, for any
    /// outgoing direction, whatever the roughness.
    #[test]
    fn fiber_white_furnace() {
        let t = Vec3::Z;
        for (beta_m, beta_n) in [(0.3, 0.3), (0.6, 0.8), (0.2, 0.2)] {
            let fiber = Fiber::new(Vec3::ZERO, beta_m, beta_n, 2f32.to_radians(), 1.55).unwrap();
            for theta_o in [-1.2f32, -0.5, 0.0, 0.4, 1.0] {
                let wo = Vec3::new(theta_o.cos(), 0.0, theta_o.sin());
                let table = fiber.prepare(t, wo);
                let n = 400_000;
                let e: Vec3 =
                    sphere_points(n).map(|wi| table.eval(wi)).sum::<Vec3>() * (4.0 * PI / n as f32);
                // Measured: 0.9962 to 1.0006, the error of the directions' sampling of the narrow
                // lobes (integrated on a fine grid the fiber is 1 to 1e-5: tests/fiber.rs).
                assert!(
                    (e.x - 1.0).abs() < 0.01,
                    "beta_m {beta_m} beta_n {beta_n} theta_o {theta_o}: {e}"
                );
            }
        }
    }

    /// Absorption only removes light; coloured hair reflects less in each channel, and the
    /// darker the colour the less.
    #[test]
    fn fiber_absorption_darkens_in_order() {
        let fiber = Fiber::from_color(Vec3::new(0.8, 0.5, 0.2)).unwrap();
        let table = fiber.prepare(Vec3::Z, Vec3::X);
        let n = 100_000;
        let e: Vec3 =
            sphere_points(n).map(|wi| table.eval(wi)).sum::<Vec3>() * (4.0 * PI / n as f32);
        assert!(e.x < 1.0 && e.x > e.y && e.y > e.z && e.z > 0.0, "{e}");
    }

    /// The igloo's face sum approximates the integral: under a white environment with full
    /// visibility, the face sum of a furnace fiber is close to 1 at F = 1024.
    #[test]
    fn igloo_face_sum_approaches_the_integral() {
        let layout = Layout::new(LayoutParams::new(1024)).unwrap();
        let t = Vec3::new(0.2, 0.9, 0.1).normalize();
        let p = ShadingPoint::strand(Vec3::ZERO, t, None);
        let faces = face_directions(&layout, p, &Options::default());
        let vis = vec![1.0; faces.len()];
        let light = vec![Vec3::ONE; faces.len()];
        let fiber = Material::Fiber(Fiber::new(Vec3::ZERO, 0.3, 0.3, 0.035, 1.55).unwrap());
        for wo in [Vec3::X, Vec3::new(0.3, -0.5, 0.8).normalize()] {
            let l = fiber.shade(t, wo, &faces, &vis, &light);
            assert!((l.x - 1.0).abs() < 0.03, "{wo}: {l}");
        }
        // Kajiya-Kay diffuse of white hair under a white environment is exactly 1.
        let kk = Material::KajiyaKay(KajiyaKay::new(Vec3::ONE, Vec3::ZERO, 40.0).unwrap());
        let l = kk.shade(t, Vec3::X, &faces, &vis, &light);
        assert!((l.x - 1.0).abs() < 1e-3, "{l}");
        // Lambert: a white surface under a white sky is 1.
        let n = Vec3::Y;
        let sp = ShadingPoint::surface(Vec3::ZERO, n);
        let faces = face_directions(&layout, sp, &Options::default());
        let lam = Material::Lambert { albedo: Vec3::ONE };
        let l = lam.shade(n, n, &faces, &vis[..1024], &light[..1024]);
        assert!((l.x - 1.0).abs() < 1e-3, "{l}");
    }

    /// The Kajiya-Kay specular lobe integrates to K_s at normal incidence and peaks on the
    /// mirror cone.
    #[test]
    fn kajiya_kay_specular_normalised() {
        let kk = KajiyaKay::new(Vec3::ZERO, Vec3::ONE, 60.0).unwrap();
        let mat = Material::KajiyaKay(kk);
        let layout = Layout::new(LayoutParams::new(1024)).unwrap();
        let t = Vec3::Z;
        let p = ShadingPoint::strand(Vec3::ZERO, t, None);
        let faces = face_directions(&layout, p, &Options::default());
        let vis = vec![1.0; faces.len()];
        let light = vec![Vec3::ONE; faces.len()];
        let l = mat.shade(t, Vec3::X, &faces, &vis, &light);
        assert!((l.x - 1.0).abs() < 0.03, "{l}");
    }

    /// `Prepared::eval` integrated over the sphere gives what `shade` gives under a constant
    /// white light with full visibility: the Monte Carlo references and igloo share one BSDF.
    #[test]
    fn eval_agrees_with_shade() {
        let layout = Layout::new(LayoutParams::new(1024)).unwrap();
        let t = Vec3::new(0.1, 0.3, 0.9).normalize();
        let wo = Vec3::new(0.8, 0.1, -0.2).normalize();
        let materials = [
            Material::Lambert {
                albedo: Vec3::new(0.7, 0.5, 0.2),
            },
            Material::KajiyaKay(
                KajiyaKay::new(Vec3::new(0.4, 0.3, 0.2), Vec3::splat(0.3), 30.0).unwrap(),
            ),
            Material::Fiber(Fiber::from_color(Vec3::new(0.6, 0.4, 0.2)).unwrap()),
        ];
        for m in &materials {
            let strand = !matches!(m, Material::Lambert { .. });
            let p = if strand {
                ShadingPoint::strand(Vec3::ZERO, t, None)
            } else {
                ShadingPoint::surface(Vec3::ZERO, t)
            };
            let faces = face_directions(&layout, p, &Options::default());
            let ones = vec![1.0; faces.len()];
            let light = vec![Vec3::ONE; faces.len()];
            let by_faces = m.shade(t, wo, &faces, &ones, &light);
            let prepared = m.prepare(t, wo);
            let n = 200_000;
            let mc: Vec3 =
                sphere_points(n).map(|wi| prepared.eval(wi)).sum::<Vec3>() * (4.0 * PI / n as f32);
            assert!(
                ((by_faces - mc) / mc).abs().max_element() < 0.02,
                "{m:?}: {by_faces} vs {mc}"
            );
        }
    }

    /// The hair materials' shade, which takes what depends on the angle from the tangent once
    /// per ring, is the sum of their per-direction evaluation over the faces, under light and
    /// visibility that vary face by face, in both hemispheres.
    #[test]
    fn hair_shade_is_the_sum_over_faces() {
        let layout = Layout::new(LayoutParams::new(256)).unwrap();
        let t = Vec3::new(0.3, -0.5, 0.8).normalize();
        let wo = Vec3::new(-0.2, 0.9, 0.3).normalize();
        let p = ShadingPoint::strand(Vec3::ZERO, t, None);
        let faces = face_directions(&layout, p, &Options::default());
        assert_eq!(faces.len(), 2 * layout.face_count());
        let vis: Vec<f32> = (0..faces.len())
            .map(|i| ((i * 37) % 11) as f32 / 10.0)
            .collect();
        let light: Vec<Vec3> = faces
            .iter()
            .map(|g| {
                let d = g.direction;
                Vec3::new(1.0 + d.x, 2.0 - d.y, 0.5 + d.z.abs())
            })
            .collect();
        // Kajiya-Kay's diffuse term weights a face by its sine integral, not by its centre's
        // sine, so the comparison takes its specular term alone. The fiber scatters once
        // here (its multiple scattering is tested below).
        let mut once = Fiber::from_color(Vec3::new(0.5, 0.3, 0.1)).unwrap();
        once.multiple_scattering = false;
        for m in [
            Material::KajiyaKay(KajiyaKay::new(Vec3::ZERO, Vec3::splat(0.3), 30.0).unwrap()),
            Material::Fiber(once),
        ] {
            let got = m.shade(t, wo, &faces, &vis, &light);
            let prepared = m.prepare(t, wo);
            let want: Vec3 = faces
                .iter()
                .zip(&vis)
                .zip(&light)
                .map(|((g, &v), &l)| l * (v * g.solid_angle) * prepared.eval(g.direction))
                .sum();
            assert!(
                ((got - want) / want).abs().max_element() < 1e-4,
                "{m:?}: {got} vs {want}"
            );
        }
    }

    /// The fiber's multiple scattering adds light only where hair covers the point's faces:
    /// nothing under an open sky or where every face is blocked; where faces are partly
    /// covered, more light, and more of it in the channels the fiber absorbs least (a brown
    /// fiber's red).
    #[test]
    fn multiple_scattering_adds_light_only_where_hair_covers() {
        let layout = Layout::new(LayoutParams::new(256)).unwrap();
        let t = Vec3::new(0.3, -0.5, 0.8).normalize();
        let wo = Vec3::new(-0.2, 0.9, 0.3).normalize();
        let p = ShadingPoint::strand(Vec3::ZERO, t, None);
        let faces = face_directions(&layout, p, &Options::default());
        let light = vec![Vec3::ONE; faces.len()];
        let many = Fiber::from_melanin(1.3, 0.0).unwrap();
        let mut once = many.clone();
        once.multiple_scattering = false;
        let shade =
            |f: &Fiber, vis: &[f32]| Material::Fiber(f.clone()).shade(t, wo, &faces, vis, &light);
        for v in [0.0, 1.0] {
            let vis = vec![v; faces.len()];
            assert_eq!(shade(&many, &vis), shade(&once, &vis), "visibility {v}");
        }
        let vis: Vec<f32> = (0..faces.len())
            .map(|i| ((i * 37) % 11) as f32 / 10.0)
            .collect();
        let (m, o) = (shade(&many, &vis), shade(&once, &vis));
        let gain = m / o;
        assert!(gain.min_element() > 1.0, "{m} vs {o}");
        assert!(gain.x > gain.y && gain.y > gain.z, "red gains most: {gain}");
        // Covered hair never receives more than with nothing in the way; hair that absorbs
        // nothing, under an even sky, receives all of that (every fiber around passes on all
        // the light it takes).
        let white = Fiber::new(Vec3::ZERO, 0.3, 0.3, 2f32.to_radians(), 1.55).unwrap();
        let open = shade(&white, &vec![1.0; faces.len()]);
        for v in [0.1, 0.5, 0.9] {
            let covered = shade(&white, &vec![v; faces.len()]);
            assert!(
                covered.cmple(open).all(),
                "visibility {v}: {covered} vs {open}"
            );
            assert!(
                covered.cmpgt(open * 0.97).all(),
                "visibility {v}: {covered} vs {open}"
            );
        }
        assert!(shade(&many, &vis)
            .cmple(shade(&many, &vec![1.0; faces.len()]))
            .all());
    }

    /// Light through hair onto a surface: unchanged where nothing covers a face or the hair
    /// passes nothing on, none where a face is blocked, `V^(1 - forward)` between.
    #[test]
    fn light_through_hair_passes_what_fibers_pass_forward() {
        let forward = Vec3::new(0.3, 0.2, 0.1);
        let mut vis = [0.0, 1.0, 0.5, 0.5];
        let mut light = [Vec3::splat(2.0); 4];
        light_through_hair(&mut vis[..3], &mut light[..3], forward);
        light_through_hair(&mut vis[3..], &mut light[3..], Vec3::ZERO);
        assert_eq!(vis, [1.0; 4]);
        assert_eq!(light[0], Vec3::ZERO);
        assert_eq!(light[1], Vec3::splat(2.0));
        let want = Vec3::new(0.5f32.powf(0.7), 0.5f32.powf(0.8), 0.5f32.powf(0.9)) * 2.0;
        assert!((light[2] - want).abs().max_element() < 1e-6, "{}", light[2]);
        assert!(
            (light[3] - Vec3::ONE).abs().max_element() < 1e-6,
            "{}",
            light[3]
        );
        // A brown fiber passes on more red than blue, and less than all.
        let (f, b) = Fiber::from_melanin(1.3, 0.0).unwrap().mean_albedos();
        assert!(
            f.x > f.y && f.y > f.z && (f + b).max_element() < 1.0,
            "{f} {b}"
        );
    }

    #[test]
    fn fresnel_and_bessel() {
        assert!((fresnel_dielectric(1.0, 1.5) - 0.04).abs() < 1e-4);
        assert_eq!(fresnel_dielectric(0.0, 1.5), 1.0);
        // I_0(1) = 1.2660658..., I_0(5) = 27.239872...
        assert!((i0(1.0) - 1.266_066).abs() < 1e-5);
        assert!((i0(5.0) - 27.239_872).abs() < 1e-3);
        // ln I_0(20) = ln 4.355828e7 = 17.5896.
        assert!((log_i0(20.0) - 17.5896).abs() < 5e-3);
        // Across the switch between the two polynomials and where ten terms of the series fell
        // 2% short (I_0(11.8) = 15648.02): within 1e-6 relative (values from the series summed
        // to convergence in double precision).
        for (x, want) in [
            (3.7f32, 8.738_617_524_f64),
            (3.8, 9.516_888_026),
            (10.0, 2_815.716_628_466),
            (11.8, 15_648.022_659_534),
            (47.0, 1.506_154_051_104e19),
        ] {
            let got = f64::from(i0(x));
            assert!(
                ((got - want) / want).abs() < 1e-6,
                "I_0({x}) = {got}, not {want}"
            );
            let ln = f64::from(log_i0(x));
            assert!(
                (ln - want.ln()).abs() < 1e-6 * want.ln(),
                "ln I_0({x}) = {ln}"
            );
        }
        assert!(wrap_pi(3.0 * PI).abs() - PI < 1e-5);
    }

    /// The logistic added by recurrence is the logistic, for wide and narrow lobes, centres on
    /// either side and across the wrap.
    #[test]
    fn logistic_by_recurrence() {
        for s in [0.002f32, 0.05, 0.12, 0.6, 2.0] {
            for centre in [-7.0f32, -3.1, -1.0, 0.0, 0.013, 1.7, 3.13, 4.0, 9.5] {
                let mut lobe = [Vec3::ZERO; PHI_BINS + 1];
                add_logistic(&mut lobe, centre, s, Vec3::ONE);
                for (k, got) in lobe.iter().enumerate() {
                    let phi = PI * k as f32 / PHI_BINS as f32;
                    let want = logistic(wrap_pi(phi - centre), s);
                    // Relative to f32 rounding of the argument, 1e-7 of π, which moves a
                    // narrow lobe's value by 1e-7 π / s.
                    let tol = want * (1e-5 + 1e-6 / s) + 1e-20;
                    assert!(
                        (got.x - want).abs() <= tol,
                        "s {s} centre {centre} bin {k}: {} vs {want}",
                        got.x
                    );
                }
            }
        }
    }

    #[test]
    fn bad_materials_are_errors() {
        assert!(Fiber::new(Vec3::ZERO, 0.0, 0.3, 0.0, 1.55).is_err());
        assert!(Fiber::new(Vec3::splat(f32::NAN), 0.3, 0.3, 0.0, 1.55).is_err());
        assert!(KajiyaKay::new(Vec3::ONE, Vec3::ONE, -1.0).is_err());
        assert!(Fiber::from_color(Vec3::new(0.5, 0.4, 0.3)).is_ok());
        assert!(Fiber::from_melanin(-0.1, 0.0).is_err());
        assert!(Fiber::from_melanin(1.3, f32::NAN).is_err());
        assert!(Fiber::from_melanin(f32::INFINITY, 0.0).is_err());
        let brown = Fiber::from_melanin(1.3, 0.2).unwrap();
        assert_eq!(brown.sigma_a, sigma_a_from_melanin(1.3, 0.2));
        // Eumelanin absorbs blue most: brown.
        assert!(brown.sigma_a.x < brown.sigma_a.y && brown.sigma_a.y < brown.sigma_a.z);
    }
}
