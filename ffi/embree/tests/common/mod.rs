//! Shared test fixtures: a deterministic hair ball with a ground plane.
#![allow(dead_code)]

use glam::Vec3;
use igloo_embree::StrandInput;

/// PCG32 (O'Neill), enough for reproducible fixtures.
pub struct Pcg(u64);

impl Pcg {
    pub fn new(seed: u64) -> Pcg {
        let mut p = Pcg(seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407));
        p.next_u32();
        p
    }

    pub fn next_u32(&mut self) -> u32 {
        let old = self.0;
        self.0 = old
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        xorshifted.rotate_right((old >> 59) as u32)
    }

    /// Uniform in `[0, 1)`.
    pub fn f32(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * (1.0 / 16_777_216.0)
    }

    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.f32()
    }

    /// Uniform direction.
    pub fn dir(&mut self) -> Vec3 {
        let z = self.range(-1.0, 1.0);
        let phi = self.range(0.0, std::f32::consts::TAU);
        let r = (1.0 - z * z).max(0.0).sqrt();
        Vec3::new(r * phi.cos(), r * phi.sin(), z)
    }
}

/// Height of the ground plane.
pub const GROUND_Y: f32 = -1.2;

/// Strands rooted on the unit sphere, growing outwards with random bends; widths vary per
/// vertex in `[0.01, 0.03]`; a quarter of the strands is opaque, the rest has opacity 0.35.
pub struct HairBall {
    pub points: Vec<Vec3>,
    pub counts: Vec<u32>,
    pub widths: Vec<f32>,
    pub opacities: Vec<f32>,
    pub triangles: Vec<[Vec3; 3]>,
}

impl HairBall {
    pub fn new(strands: usize, segments: usize, seed: u64) -> HairBall {
        let mut rng = Pcg::new(seed);
        let mut ball = HairBall {
            points: Vec::new(),
            counts: Vec::new(),
            widths: Vec::new(),
            opacities: Vec::new(),
            triangles: ground(),
        };
        let step = 0.64 / segments as f32;
        for _ in 0..strands {
            let root = rng.dir();
            let mut p = root;
            let mut d = root;
            for _ in 0..=segments {
                ball.points.push(p);
                ball.widths.push(rng.range(0.01, 0.03));
                d = (d + 0.45 * rng.dir()).normalize();
                p += step * d;
            }
            ball.counts.push(segments as u32 + 1);
            ball.opacities
                .push(if rng.f32() < 0.25 { 1.0 } else { 0.35 });
        }
        ball
    }

    pub fn input(&self) -> StrandInput<'_> {
        StrandInput {
            points: &self.points,
            counts: &self.counts,
            widths: &self.widths,
            opacities: &self.opacities,
        }
    }

    /// `(strand, p0, p1, width, opacity)` of every segment, width = mean of the vertices'.
    pub fn segments(&self) -> Vec<(u32, Vec3, Vec3, f32, f32)> {
        let mut out = Vec::new();
        let mut first = 0usize;
        for (s, &c) in self.counts.iter().enumerate() {
            for i in first..first + c as usize - 1 {
                out.push((
                    s as u32,
                    self.points[i],
                    self.points[i + 1],
                    0.5 * (self.widths[i] + self.widths[i + 1]),
                    self.opacities[s],
                ));
            }
            first += c as usize;
        }
        out
    }

    /// Midpoint and unit tangent of segment `k` of the strand list, with its strand.
    pub fn strand_point(&self, k: usize) -> (Vec3, Vec3, u32) {
        let segs = self.segments();
        let (s, p0, p1, _, _) = segs[k % segs.len()];
        ((p0 + p1) * 0.5, (p1 - p0).normalize(), s)
    }
}

/// Two triangles: the square `[-6, 6]^2` at `y = GROUND_Y`.
pub fn ground() -> Vec<[Vec3; 3]> {
    let y = GROUND_Y;
    let a = Vec3::new(-6.0, y, -6.0);
    let b = Vec3::new(6.0, y, -6.0);
    let c = Vec3::new(6.0, y, 6.0);
    let d = Vec3::new(-6.0, y, 6.0);
    vec![[a, b, c], [a, c, d]]
}
