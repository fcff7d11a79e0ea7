//! `--estimator embree`: the Monte Carlo reference at the same primary hits. Each shading point
//! traces `--rays` rays with Embree (strands as round linear curves, semi-transparent strands by
//! an occlusion filter, the point's own strand ignored), sampled from the material's diffuse
//! lobe (cosine for surfaces, `sin` to the tangent for strands), each weighted by the material's
//! scattering over the sample's density times the radiance the ray meets
//! ([`Lighting::radiance`]); distant lights get one shadow ray each. Deterministic: the sample
//! sequence is seeded by the point's position bits and `--rays-seed`.
//!
//! With `--bounces N` above 0 each ray is a path instead: where it would be dimmed by strands
//! or stopped by a surface, it also scatters there (a strand of opacity `a` with probability
//! `a`, by its fiber; a surface by its Lambert albedo), up to `N` times, with one shadow ray
//! per distant light at every vertex. This is the light between fibers that igloo's
//! multiple-scattering approximation stands for.

use glam::Vec3;
use igloo::io::SceneDescription;
use igloo::lighting::Lighting;
use igloo::shading::Material;
use igloo::{PointKind, ShadingPoint};
use igloo_embree::sampling::{
    cosine_hemisphere_local, hash_u32, point_epsilon, sample_2d, sample_strand_lobe,
};
use igloo_embree::{Crossing, EmbreeScene};

/// Seed of the reference's shading samples (not the AO estimators' seeds); a path's vertex
/// `k` samples with `SEED_SHADE + k`.
const SEED_SHADE: u32 = 0x5eed_0101;

/// The Embree scene, the ray count, the sequence of rays and the scattering events a path may
/// have.
pub struct Reference {
    scene: EmbreeScene,
    rays: u32,
    /// Mixed into every point's sample sequence (0: the point's own).
    seed: u32,
    bounces: u32,
}

/// What a path scatters off: the material of each segment and the albedo of each triangle,
/// in the description's order.
pub struct Scatterers<'a> {
    pub hair: &'a (dyn Fn(u32) -> Material + Sync),
    pub albedo: &'a (dyn Fn(u32) -> Vec3 + Sync),
}

/// One direction sampled from a material's diffuse lobe about `axis` at a point of the given
/// kind, with its density; `None` where the density is 0.
fn sample_lobe(axis: Vec3, surface: bool, u: (f32, f32)) -> Option<(Vec3, f32)> {
    let pi = std::f32::consts::PI;
    let (dir, pdf) = if surface {
        let (b1, b2) = axis.any_orthonormal_pair();
        let d = cosine_hemisphere_local(u);
        ((b1 * d.x + b2 * d.y + axis * d.z).normalize(), d.z / pi)
    } else {
        let d = sample_strand_lobe(axis, u);
        let sin = (1.0 - axis.dot(d).powi(2)).max(0.0).sqrt();
        (d, sin / (pi * pi))
    };
    (pdf > 0.0).then_some((dir, pdf))
}

/// A uniform in `[0, 1)` from three indices.
fn uniform(a: u32, b: u32, c: u32) -> f32 {
    let h = hash_u32(a ^ hash_u32(b ^ hash_u32(c)));
    (h >> 8) as f32 * (1.0 / 16_777_216.0)
}

impl Reference {
    /// Build Embree's scene from the same strands and triangles igloo gets; `seed` picks one
    /// of the independent sequences of rays (0: the default).
    pub fn new(
        desc: &SceneDescription,
        rays: u32,
        seed: u32,
        bounces: u32,
    ) -> Result<Reference, String> {
        let scene = crate::common::scene::embree_scene(desc)?;
        Ok(Reference {
            scene,
            rays,
            seed,
            bounces,
        })
    }

    /// Monte Carlo radiance toward `wo`.
    pub fn shade(
        &self,
        point: ShadingPoint,
        wo: Vec3,
        material: &Material,
        lighting: &Lighting,
        scatterers: &Scatterers,
    ) -> Vec3 {
        let p = point.position;
        let axis = point.axis.normalize();
        let prepared = material.prepare(axis, wo);
        let (own, surface) = match point.kind {
            PointKind::Surface => (None, true),
            PointKind::Strand { strand } => (strand, false),
        };
        let index = p.x.to_bits()
            ^ p.y.to_bits().rotate_left(11)
            ^ p.z.to_bits().rotate_left(22)
            ^ self.seed.wrapping_mul(0x9e37_79b9);
        let eps = point_epsilon(p);
        if self.bounces > 0 {
            let mut crossings = Vec::new();
            let mut sum = Vec3::ZERO;
            for i in 0..self.rays {
                let Some((dir, pdf)) = sample_lobe(axis, surface, sample_2d(index, i, SEED_SHADE))
                else {
                    continue;
                };
                let weight = prepared.eval(dir) / pdf;
                if weight != Vec3::ZERO {
                    let path = Path {
                        reference: self,
                        lighting,
                        scatterers,
                        index,
                        sample: i,
                    };
                    sum += weight * path.incoming(p, dir, own, 1, &mut crossings);
                }
            }
            return sum / self.rays as f32
                + self.direct_distant(p, own, surface, axis, &prepared, lighting);
        }
        let l =
            self.scene
                .mean_transmittance_weighted(p, eps, f32::INFINITY, own, self.rays, |i| {
                    match sample_lobe(axis, surface, sample_2d(index, i, SEED_SHADE)) {
                        Some((dir, pdf)) => {
                            (dir, prepared.eval(dir) * lighting.radiance(p, dir) / pdf)
                        }
                        None => (Vec3::Y, Vec3::ZERO),
                    }
                });
        l + self.direct_distant(p, own, surface, axis, &prepared, lighting)
    }

    /// The distant lights at a point, one shadow ray each.
    fn direct_distant(
        &self,
        p: Vec3,
        own: Option<u32>,
        surface: bool,
        axis: Vec3,
        prepared: &igloo::shading::Prepared,
        lighting: &Lighting,
    ) -> Vec3 {
        let eps = point_epsilon(p);
        let mut l = Vec3::ZERO;
        for sun in &lighting.distant {
            let d = sun.direction;
            if surface && d.dot(axis) <= 0.0 {
                continue;
            }
            let t = self.scene.transmittance(p, d, eps, f32::INFINITY, own);
            l += prepared.eval(d) * sun.irradiance * t;
        }
        l
    }
}

/// One path of [`Reference::shade`] with bounces.
struct Path<'a> {
    reference: &'a Reference,
    lighting: &'a Lighting,
    scatterers: &'a Scatterers<'a>,
    index: u32,
    sample: u32,
}

impl Path<'_> {
    /// Radiance arriving at `origin` from `dir` after vertex `depth - 1` of the path: the
    /// light that passes everything the ray crosses, plus, with the probability that the ray
    /// is stopped, what scatters at one of its crossings (picked by that probability).
    fn incoming(
        &self,
        origin: Vec3,
        dir: Vec3,
        ignore: Option<u32>,
        depth: u32,
        crossings: &mut Vec<Crossing>,
    ) -> Vec3 {
        let r = self.reference;
        let eps = point_epsilon(origin);
        r.scene
            .crossings(origin, dir, eps, f32::INFINITY, ignore, crossings);
        // Probability that the ray passes all of them, and that it stops at each.
        let mut pass = 1.0f32;
        let mut stop = Vec::with_capacity(crossings.len());
        for c in crossings.iter() {
            let a = match *c {
                Crossing::Strand { opacity, .. } => opacity.min(1.0),
                Crossing::Triangle { .. } => 1.0,
            };
            stop.push(pass * a);
            pass *= 1.0 - a;
        }
        let mut l = self.lighting.radiance(origin, dir) * pass;
        let stopped = 1.0 - pass;
        if depth > r.bounces || stopped <= 0.0 {
            return l;
        }
        // Pick the crossing that stops the ray.
        let mut u = uniform(self.index, self.sample, depth) * stopped;
        let mut chosen = crossings.len() - 1;
        for (k, &s) in stop.iter().enumerate() {
            if u < s {
                chosen = k;
                break;
            }
            u -= s;
        }
        let c = crossings[chosen];
        let x = origin + dir * c.t();
        let u2 = sample_2d(self.index, self.sample, SEED_SHADE + depth);
        let (material, axis, own, surface) = match c {
            Crossing::Strand {
                strand,
                segment,
                tangent,
                ..
            } => (
                (self.scatterers.hair)(segment),
                tangent,
                Some(strand),
                false,
            ),
            Crossing::Triangle { index, normal, .. } => (
                Material::Lambert {
                    albedo: (self.scatterers.albedo)(index),
                },
                normal,
                None,
                true,
            ),
        };
        // Off the surface, on the side the ray came from.
        let x = if surface {
            x + axis * (1e-4 * (1.0 + x.length()))
        } else {
            x
        };
        let prepared = material.prepare(axis, -dir);
        let mut scattered = r.direct_distant(x, own, surface, axis, &prepared, self.lighting);
        if let Some((next, pdf)) = sample_lobe(axis, surface, u2) {
            let weight = prepared.eval(next) / pdf;
            if weight.max_element() > 0.0 {
                let crossings_next = &mut Vec::new();
                scattered += weight * self.incoming(x, next, own, depth + 1, crossings_next);
            }
        }
        l += scattered * stopped;
        l
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::common::scene::SceneChoice;
    use crate::setup::{self, LightingChoice};
    use crate::{Args, Renderer};
    use igloo::{Layout, LayoutParams};

    /// The fiber's multiple scattering against a path tracer. Strand points near the tips of
    /// the built-in hair, under the sky, seen from the camera: their radiance path-traced
    /// through the hair (8 bounces between fibers, surfaces black, so that only the light
    /// between fibers is counted, which is what igloo's approximation stands for), against
    /// igloo's with and without it, for the render host's default hair (eumelanin 0.5) and a
    /// dark brown one (1.3). Measured, 97 points at 1,024 paths each, red / green / blue: with
    /// the light between fibers the mean differs from the paths' by +10.9%, +6.5%, +2.7%
    /// (0.5) and +3.7%, +1.7%, +1.1% (1.3), without it by -15.8%, -12.2%, -7.1% and -8.8%,
    /// -5.3%, -2.6%. The ground under the hair, 48 points, with the light the fibers pass on
    /// to it: +2.4%, +2.1%, +1.5% and +1.7%, +1.3%, +1.1%; as grey occluders: -13.1%, -9.5%,
    /// -4.9% and -6.3%, -3.3%, -1.2%. Lighter hair passes more light between fibers, and
    /// igloo's overshoots more there: at 0.5 the forward part alone is +4.4% in red, the
    /// backward lobe adds the rest.
    #[test]
    fn multiple_scattering_matches_paths_between_fibers() {
        let _pools = crate::tests::THREAD_POOLS
            .lock()
            .unwrap_or_else(|e| e.into_inner());
        // (eumelanin, bound on the strand points' error with the light between fibers)
        for (eumelanin, bound) in [(setup::HAIR_EUMELANIN, 0.12), (1.3, 0.08)] {
            multiple_scattering_matches_paths_for(eumelanin, bound);
        }
    }

    fn multiple_scattering_matches_paths_for(eumelanin: f32, bound: f32) {
        let args = Args {
            lighting: LightingChoice::Sky,
            hair_melanin: (eumelanin, 0.0),
            ..Args::default()
        };
        let desc = SceneChoice::Builtin.load(None).unwrap();
        let mut warnings = Vec::new();
        let lighting = setup::lighting(&args.lighting, &desc, args.faces, &mut warnings).unwrap();
        let layout = Layout::new(LayoutParams::new(args.faces)).unwrap();
        let reference = Reference::new(&desc, 1024, 0, 8).unwrap();
        let strands = desc.strands.clone();
        let r = Renderer::new(&args, desc, layout, lighting).unwrap();
        let hair = |_: u32| r.hair_material(setup::HAIR_COLOR);
        let black = |_: u32| Vec3::ZERO;
        let scatterers = Scatterers {
            hair: &hair,
            albedo: &black,
        };
        let Material::Fiber(many) = r.hair_material(setup::HAIR_COLOR) else {
            panic!("the built-in hair is a fiber");
        };
        let mut once = many.clone();
        once.multiple_scattering = false;
        let mut st = r.thread_state();
        let (mut paths, mut with, mut without) = (Vec3::ZERO, Vec3::ZERO, Vec3::ZERO);
        let segments: Vec<_> = strands.segments().collect();
        let per_strand = segments.len() / strands.counts.len();
        let mut points = 0;
        for s in (0..strands.counts.len()).step_by(strands.counts.len() / 96) {
            // Three quarters of the way to the tip.
            let (strand, seg) = segments[s * per_strand + per_strand * 3 / 4];
            let axis = (seg.p1 - seg.p0).normalize();
            let point = ShadingPoint::strand((seg.p0 + seg.p1) * 0.5, axis, Some(strand));
            let wo = (r.camera.eye - point.position).normalize();
            paths += reference.shade(
                point,
                wo,
                &Material::Fiber(many.clone()),
                &r.lighting,
                &scatterers,
            );
            with += r
                .shade(point, wo, &Material::Fiber(many.clone()), &mut st)
                .unwrap();
            without += r
                .shade(point, wo, &Material::Fiber(once.clone()), &mut st)
                .unwrap();
            points += 1;
        }
        let (with, without) = (with / paths - 1.0, without / paths - 1.0);
        eprintln!(
            "eumelanin {eumelanin}, {points} points: paths {}, igloo {with} / {without} \
             (relative)",
            paths / points as f32
        );
        assert!(
            with.abs().max_element() < bound,
            "with multiple scattering: {with}"
        );
        assert!(without.x < -0.06, "without: {without}");

        // The ground under the hair (y = -1.9) receives the light the fibers pass on forward.
        let grey = Renderer::new(
            &Args {
                multiple_scattering: false,
                ..args
            },
            SceneChoice::Builtin.load(None).unwrap(),
            Layout::new(LayoutParams::new(256)).unwrap(),
            r.lighting.clone(),
        )
        .unwrap();
        let ground = Material::Lambert {
            albedo: Vec3::splat(0.8),
        };
        let (mut paths, mut with, mut without) = (Vec3::ZERO, Vec3::ZERO, Vec3::ZERO);
        for i in 0..48 {
            // Rings of radius 0.3 to 1.7 about the point under the ball's centre.
            let (radius, angle) = (0.3 + 1.4 * (i % 6) as f32 / 5.0, 0.8 * i as f32);
            let p = Vec3::new(radius * angle.cos(), -1.9 + 1e-4, radius * angle.sin());
            let point = ShadingPoint::surface(p, Vec3::Y);
            let wo = (r.camera.eye - p).normalize();
            paths += reference.shade(point, wo, &ground, &r.lighting, &scatterers);
            with += r.shade(point, wo, &ground, &mut st).unwrap();
            without += grey.shade(point, wo, &ground, &mut st).unwrap();
        }
        let (with, without) = (with / paths - 1.0, without / paths - 1.0);
        eprintln!("eumelanin {eumelanin}, ground: igloo {with} / {without} (relative)");
        assert!(with.abs().max_element() < 0.04, "ground, with: {with}");
        assert!(without.x < -0.04, "ground, without: {without}");
    }
}
