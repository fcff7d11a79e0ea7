//! Discs on the sphere: the round cap at a strand end, and the splat that spreads a disc's
//! solid angle over the faces under it, into a segment's coverage (a cap), the far field's
//! optical depth or the paper model's decrease (a cluster). Above `triangles`, whose rays
//! say what lies behind a triangle.

use super::state::{split_face, Query};
use crate::projection::{flip, project};
use glam::Vec3;

/// Where a splatted disc's solid angle goes.
#[derive(Clone, Copy)]
pub(super) enum Splat {
    /// Into the current segment's per-face coverage.
    Segment,
    /// Into the far field's optical depth.
    Density,
    /// Subtracted directly (the paper model), this much visibility in all.
    Paper(f32),
}

impl Query<'_> {
    /// The round cap at a strand end `e` (local), whose outward axis is `out` (unit). A strand
    /// is a chain of capsules, like Embree's round linear curves: its outline is the
    /// thin-cylinder band plus the end caps, each a hemisphere of diameter `w`. A cap seen from
    /// the side shows the half of its disc that sticks out of the band; seen end-on from
    /// outside it shows its whole disc (a strand seen end-on is nothing else: the band's `sin ψ`
    /// term vanishes), and from inside the strand nothing. So a cap adds the sphere's solid
    /// angle `2π (1 - sqrt(1 - (w / 2ρ)²))` times `(1 + cos)/2` of the angle between its outward
    /// axis and the direction to the point, in the face containing it.
    pub(super) fn cap(&mut self, e: Vec3, out: Vec3, width: f32) -> f32 {
        let rho = e.length();
        let s = (0.5 * width / rho).min(1.0);
        let sphere = std::f32::consts::TAU * s * s / (1.0 + (1.0 - s * s).sqrt());
        let omega = sphere * 0.5 * (1.0 - out.dot(e) / rho);
        self.splat(e, s.asin(), omega, Splat::Segment);
        omega
    }

    /// Spread the solid angle `omega` of a disc of angular radius `radius` centred on local
    /// direction `center` over the faces under it: one sample when the disc is much smaller
    /// than a face, else a sunflower pattern of samples across it, each carrying an equal share
    /// (a segment's per-face `min(1, f)` then sees how much of each face it fills).
    pub(super) fn splat(&mut self, center: Vec3, radius: f32, omega: f32, into: Splat) {
        let dist = center.length();
        let dir = center / dist;
        // One sample for a disc well inside a face. Otherwise, for a segment's cap, about eight
        // samples per face it covers, so that the per-face `min(1, f)` does not clip a lumpy
        // sampling; a density adds without clipping and needs only its spread, two per face.
        let area = std::f32::consts::PI * radius * radius / (self.face_angle * self.face_angle);
        let per_face = if matches!(into, Splat::Segment) {
            8.0
        } else {
            2.0
        };
        let n = if area < 0.25 {
            1
        } else {
            ((per_face * area).ceil() as usize).clamp(2, 256)
        };
        let (u, w) = if n > 1 {
            let u = dir.any_orthonormal_vector();
            (u, dir.cross(u))
        } else {
            (Vec3::ZERO, Vec3::ZERO)
        };
        let share = omega / n as f32;
        let spread = radius.min(1.5).tan();
        // Sunflower: sample k at radius sqrt((k + 1/2) / n), turned by the golden angle each
        // step (kept as a rotating unit vector rather than a sincos per sample).
        let (gs, gc) = 2.399_963f32.sin_cos();
        let (mut cs, mut sn) = (1.0f32, 0.0f32);
        for k in 0..n {
            let s = if n == 1 {
                dir
            } else {
                let r = spread * ((k as f32 + 0.5) / n as f32).sqrt();
                let v = (dir + (u * cs + w * sn) * r).normalize();
                (cs, sn) = (cs * gc - sn * gs, cs * gs + sn * gc);
                v
            };
            let (s, hemi) = if s.z > 0.0 {
                (s, 0)
            } else if !self.is_surface() && s.z < 0.0 {
                (flip(s), 1)
            } else {
                continue;
            };
            let m = project(s);
            let f = hemi * self.faces + self.layout.face_at_plane(m.x, m.y);
            // Faces the triangles block need nothing more (as in `line`).
            if self.ws.tri_cov[f] >= 1.0 {
                continue;
            }
            if self.opts.occluders_hide_strands
                && self.ws.tri_cov[f] > 0.0
                && self.over_triangle(f, m)
            {
                continue;
            }
            match into {
                Splat::Segment => {
                    if self.ws.cov[f] == 0.0 {
                        self.ws.touched.push(f as u32);
                    }
                    self.ws.cov[f] += share;
                }
                Splat::Density => {
                    let (hemi, i) = split_face(f, self.faces);
                    match self.sub.filter(|_| !self.fine_cones) {
                        None => self.ws.tau[f] += share / self.solid_angle(f),
                        Some(sub) => {
                            let c = sub.parent[i] as usize;
                            let omega = self.out_layout.faces()[c].solid_angle;
                            self.ws.tau[hemi * self.out_faces + c] += share / omega;
                        }
                    }
                }
                Splat::Paper(dv) => self.ws.vis[f] -= dv / n as f32,
            }
        }
    }
}
