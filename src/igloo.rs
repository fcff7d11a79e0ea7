//! §2.1 The igloo: a hemisphere cut into rings of faces of (nearly) equal solid angle.
//!
//! A layout is built once and shared by every shading point. Ring 0 is the top cap (one face);
//! ring `n` spans polar angles `(theta_{n-1}, theta_n]` and is cut into `k_n` sectors starting at
//! its own angle `phi_n`. The last ring always ends at the horizon (`theta = pi/2`).
//!
//! Two constructions:
//! - [`Construction::Paper`]: the paper's iteration verbatim. Its faces deviate from the requested
//!   area by a few tenths of a percent up to a few percent, and the face count is whatever the
//!   iteration produces.
//! - [`Construction::Exact`]: the paper's ring face counts, rescaled so they sum to the requested
//!   `F`, then every ring boundary placed at `cos theta_n = 1 - (faces so far) / F`, which makes
//!   each face's solid angle exactly `2 pi / F` (the area of a spherical zone is linear in
//!   `cos theta`).

use crate::hash::{hash2, unit_float};
use crate::Error;
use glam::Vec3;
use std::f64::consts::{FRAC_PI_2, PI, TAU};

/// The largest face count per hemisphere a layout accepts. Beyond this the per-point buffers
/// (a few floats per face) stop being cheap and the faces are smaller than any strand's shadow.
pub const MAX_FACES: u32 = 1 << 16;

/// Bins of the ring lookup table per face: with equal-area faces every ring spans at least
/// this many bins, so a bin straddles at most one boundary.
const RING_BINS_PER_FACE: usize = 2;

/// How ring boundaries are placed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Construction {
    /// Every face has solid angle exactly `2 pi / F` (the default).
    #[default]
    Exact,
    /// The paper's iterative procedure exactly as written (§2.1); faces are only nearly equal.
    Paper,
}

/// One ring of faces. Angles are polar angles from the top of the hemisphere.
#[derive(Clone, Debug, PartialEq)]
pub struct Ring {
    /// Number of faces (sectors) in this ring, `k_n`.
    pub faces: u32,
    /// Index of this ring's first face within the hemisphere.
    pub first_face: u32,
    /// `cos` of the inner boundary's polar angle (1 for the cap).
    pub cos_inner: f64,
    /// `cos` of the outer boundary's polar angle (0 for the last ring).
    pub cos_outer: f64,
    /// Start angle `phi_n` of sector 0, in `[0, 2 pi / k_n)`.
    pub phi0: f64,
    /// `phi0` and `k_n / 2 pi` in single precision, for the per-piece sector lookups.
    phi0_f32: f32,
    inv_sector_f32: f32,
    /// `2 pi / k_n` and its reciprocal, kept: the per-edge integrals divide by it otherwise.
    sector: f64,
    inv_sector: f64,
}

impl Ring {
    /// Solid angle of each face of this ring, in steradians.
    pub fn face_solid_angle(&self) -> f64 {
        TAU * (self.cos_inner - self.cos_outer) / self.faces as f64
    }
    /// Azimuthal width of a sector, `2 pi / k_n`.
    pub fn sector_angle(&self) -> f64 {
        self.sector
    }
    /// Sectors per radian, `k_n / 2 pi`.
    pub fn sectors_per_radian(&self) -> f64 {
        self.inv_sector
    }
}

/// Per-face quantities a shader needs, in the hemisphere's local frame (z = the top).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FaceGeometry {
    /// Unit direction of the face's centre: the azimuth midpoint, at the polar angle that halves
    /// the face's solid angle.
    pub direction: Vec3,
    /// Solid angle in steradians.
    pub solid_angle: f32,
    /// `∫ ω dω` over the face. Its z component is the face's cosine-weighted solid angle
    /// (`∫ cos θ dω`), exact for a Lambert surface whose normal is the igloo's top; for any other
    /// unit vector `n`, `n · mean_vector` is `∫ n·ω dω` (exact where `n·ω` keeps one sign).
    pub vector_integral: Vec3,
    /// `∫ sin θ dω` over the face: the Kajiya-Kay diffuse weight for a strand whose tangent is the
    /// igloo's top.
    pub sine_integral: f32,
    /// Polar angle range `[theta_inner, theta_outer]` in radians.
    pub theta: [f32; 2],
    /// Azimuth range `[phi_start, phi_end]` in radians (`phi_end > phi_start`, may exceed 2 pi).
    pub phi: [f32; 2],
}

/// An equal-area subdivision of the hemisphere (the "igloo"), shared read-only by all threads.
#[derive(Clone, Debug)]
pub struct Layout {
    construction: Construction,
    rings: Vec<Ring>,
    /// Squared tangent-plane radii of the ring boundaries, `tan^2 theta_n`, for every ring but
    /// the last (whose boundary, the horizon, projects to infinity).
    radii_sq: Vec<f32>,
    /// The same radii in double precision, per ring, with infinity for the last: what the
    /// edge integrals of `coverage::EdgeCoverage` clamp to.
    radius_outer: Vec<f64>,
    faces: Vec<FaceGeometry>,
    face_ring: Vec<u32>,
    /// Ring lookup table over `u = 1 - cos θ` in `RING_BINS_PER_FACE * F` bins: the ring at
    /// each bin's lower edge (a bin holds at most one boundary, so one correction step suffices).
    ring_table: Vec<u32>,
    /// Unit tangent-plane direction of each ring's sector boundary `j` (at `phi0 + j * 2pi/k`),
    /// indexed by the ring's first face plus `j`.
    boundaries: Vec<glam::Vec2>,
    /// The nested finer layouts, made on first use: entry `n - 2` cuts every face `n x n`.
    subdivisions: [std::sync::OnceLock<Box<Subdivision>>; MAX_SUBDIVISION as usize - 1],
    /// Each face's neighbours ([`Layout::neighbours`]), made on first use.
    neighbours: std::sync::OnceLock<Vec<[u32; 4]>>,
}

/// The finest cut [`Layout::subdivision`] makes: each face into `4 x 4` sub-faces.
pub const MAX_SUBDIVISION: u32 = 4;

/// A layout nested in another: every face of the coarse layout cut into `n²` sub-faces of
/// exactly equal solid angle, which lie inside it and tile it. A visibility query can measure
/// coverage on the sub-faces and hand back the coarse faces' means
/// ([`crate::Options::subdivision`]).
#[derive(Clone, Debug)]
pub struct Subdivision {
    /// Sub-faces per face along each side, `n`.
    pub n: u32,
    /// The fine layout (`n²·F` faces).
    pub layout: Layout,
    /// The fine faces of coarse face `c`: `children[c * n² .. (c + 1) * n²]`.
    pub children: Vec<u32>,
    /// The coarse face each fine face lies in.
    pub parent: Vec<u32>,
}

impl Subdivision {
    /// The fine faces of coarse face `face`.
    #[inline]
    pub fn children_of(&self, face: usize) -> &[u32] {
        let per = (self.n * self.n) as usize;
        &self.children[face * per..(face + 1) * per]
    }
}

/// Parameters of a layout.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LayoutParams {
    /// Faces per hemisphere `F` (for [`Construction::Paper`] this sets the target area `C = 2 pi / F`
    /// and the result has about `F` faces).
    pub faces: u32,
    /// Rings after the top cap (`N`); `None` picks the count that makes faces closest to square.
    pub rings: Option<u32>,
    /// Ring boundary placement.
    pub construction: Construction,
    /// Seed for the per-ring start angles `phi_n`.
    pub seed: u32,
}

impl LayoutParams {
    /// An exact layout with `faces` faces per hemisphere and automatic ring count.
    pub fn new(faces: u32) -> Self {
        LayoutParams {
            faces,
            rings: None,
            construction: Construction::Exact,
            seed: 0,
        }
    }
}

/// The paper's iteration (§2.1) for target area `c` and `n` rings after the cap.
/// Returns the face count `k` of each ring (cap first) and each ring's outer polar angle.
/// The last ring is pinned at the horizon: its `k` rounds the remaining zone's area over `c`
/// with the paper's own area formula, taking the step to the horizon as its `Δθ`.
pub fn paper_iteration(c: f64, n: u32) -> (Vec<u32>, Vec<f64>) {
    let theta0 = (c / PI).sqrt();
    let mut ks = vec![1u32];
    let mut thetas = vec![theta0.min(FRAC_PI_2)];
    if n == 0 {
        thetas[0] = FRAC_PI_2;
        return (ks, thetas);
    }
    let dtheta = (FRAC_PI_2 - theta0) / n as f64;
    let mut theta = theta0;
    for i in 1..=n {
        let last = i == n;
        let step = if last { FRAC_PI_2 - theta } else { dtheta };
        let band = PI * ((theta + step).sin() + theta.sin());
        let area = band * step;
        let k = ((area / c + 0.5).floor() as i64).max(1) as u32;
        theta = if last {
            FRAC_PI_2
        } else {
            (theta + k as f64 * c / band).min(FRAC_PI_2)
        };
        ks.push(k);
        thetas.push(theta);
    }
    (ks, thetas)
}

/// Rescale ring face counts (cap excluded) to sum to `total - 1`, each at least 1, by largest
/// remainder so the shape of the distribution (and so the squareness of faces) is kept.
fn rescale_counts(ks: &[u32], total: u32) -> Vec<u32> {
    let rings = &ks[1..];
    let target = total as i64 - 1;
    let have: i64 = rings.iter().map(|&k| k as i64).sum();
    if rings.is_empty() {
        return vec![1];
    }
    let scale = target as f64 / have as f64;
    let exact: Vec<f64> = rings.iter().map(|&k| k as f64 * scale).collect();
    let mut out: Vec<i64> = exact.iter().map(|x| (x.floor() as i64).max(1)).collect();
    let mut sum: i64 = out.iter().sum();
    // Hand out (or take back) the remainder by fractional part, largest first.
    let mut order: Vec<usize> = (0..out.len()).collect();
    order.sort_by(|&a, &b| {
        let fa = exact[a] - exact[a].floor();
        let fb = exact[b] - exact[b].floor();
        fb.partial_cmp(&fa).unwrap().then(a.cmp(&b))
    });
    let mut i = 0;
    while sum < target {
        out[order[i % order.len()]] += 1;
        sum += 1;
        i += 1;
    }
    let mut i = order.len();
    while sum > target {
        i = if i == 0 { order.len() - 1 } else { i - 1 };
        let j = order[i];
        if out[j] > 1 {
            out[j] -= 1;
            sum -= 1;
        }
    }
    let mut ks_out = vec![1u32];
    ks_out.extend(out.iter().map(|&k| k as u32));
    ks_out
}

/// Mean squared log aspect ratio of the faces of a ring layout given by face counts and outer
/// cosines; 0 means every face is as tall (in θ) as it is wide (in φ at its mid latitude).
fn squareness_cost(ks: &[u32], cos_outer: &[f64]) -> f64 {
    let mut cost = 0.0;
    let mut cos_in = 1.0f64;
    for (&k, &c) in ks.iter().zip(cos_outer).skip(1) {
        let (t0, t1) = (cos_in.acos(), c.acos());
        let height = t1 - t0;
        let width = TAU * ((t0 + t1) * 0.5).sin() / k as f64;
        cost += k as f64 * (height / width).ln().powi(2);
        cos_in = c;
    }
    cost / ks.iter().sum::<u32>() as f64
}

fn exact_counts(faces: u32, rings: u32) -> (Vec<u32>, Vec<f64>) {
    let c = TAU / faces as f64;
    let (ks, _) = paper_iteration(c, rings);
    let ks = rescale_counts(&ks, faces);
    let mut cum = 0u32;
    let cos: Vec<f64> = ks
        .iter()
        .map(|&k| {
            cum += k;
            if cum == faces {
                0.0
            } else {
                1.0 - cum as f64 / faces as f64
            }
        })
        .collect();
    (ks, cos)
}

impl Layout {
    /// Build a layout. Errors on `faces == 0`, `faces > MAX_FACES`, or a ring count that cannot
    /// give every ring at least one face.
    pub fn new(params: LayoutParams) -> Result<Layout, Error> {
        let f = params.faces;
        if f == 0 || f > MAX_FACES {
            return Err(Error::invalid(format!(
                "faces per hemisphere must be in 1..={MAX_FACES}, got {f}"
            )));
        }
        let max_rings = f.saturating_sub(1);
        let rings = match params.rings {
            Some(n) if n > max_rings || (f > 1 && n == 0) => {
                return Err(Error::invalid(format!(
                    "ring count must be in 1..={max_rings} for {f} faces, got {n}"
                )))
            }
            Some(n) => n,
            None => Self::auto_rings(f),
        };
        let (ks, cos_outer) = match params.construction {
            Construction::Exact => exact_counts(f, rings),
            Construction::Paper => {
                let (ks, th) = paper_iteration(TAU / f as f64, rings);
                let mut cos: Vec<f64> = th.iter().map(|t| t.cos()).collect();
                *cos.last_mut().unwrap() = 0.0;
                (ks, cos)
            }
        };
        Ok(Self::from_rings(params, &ks, &cos_outer))
    }

    /// The ring count (after the cap) whose exact layout has the squarest faces.
    fn auto_rings(faces: u32) -> u32 {
        if faces == 1 {
            return 0;
        }
        let c = TAU / faces as f64;
        let guess = ((FRAC_PI_2 - (c / PI).sqrt()) / c.sqrt()).round().max(1.0) as u32;
        let lo = (guess / 2).max(1);
        let hi = (guess * 2 + 2).min(faces - 1);
        (lo..=hi)
            .map(|n| {
                let (ks, cos) = exact_counts(faces, n);
                (squareness_cost(&ks, &cos), n)
            })
            .min_by(|a, b| a.0.partial_cmp(&b.0).unwrap().then(a.1.cmp(&b.1)))
            .map(|(_, n)| n)
            .unwrap_or(1)
    }

    fn from_rings(params: LayoutParams, ks: &[u32], cos_outer: &[f64]) -> Layout {
        let phi0: Vec<f64> = ks
            .iter()
            .enumerate()
            .map(|(i, &k)| {
                let jitter = unit_float(hash2(params.seed, i as u32)) as f64;
                if k == 1 {
                    0.0
                } else {
                    jitter * TAU / k as f64
                }
            })
            .collect();
        Self::from_ring_spec(params.construction, ks, cos_outer, &phi0)
    }

    /// A layout of rings with `ks[i]` faces each, outer boundary `cos_outer[i]` and start angle
    /// `phi0[i]` (in `[0, 2π / ks[i])`).
    fn from_ring_spec(
        construction: Construction,
        ks: &[u32],
        cos_outer: &[f64],
        phi0: &[f64],
    ) -> Layout {
        let mut rings = Vec::with_capacity(ks.len());
        let mut first = 0u32;
        let mut cos_in = 1.0;
        for ((&k, &c), &phi0) in ks.iter().zip(cos_outer).zip(phi0) {
            rings.push(Ring {
                faces: k,
                first_face: first,
                cos_inner: cos_in,
                cos_outer: c,
                phi0,
                phi0_f32: phi0 as f32,
                inv_sector_f32: (k as f64 / TAU) as f32,
                sector: TAU / k as f64,
                inv_sector: k as f64 / TAU,
            });
            first += k;
            cos_in = c;
        }
        let radii_sq = rings[..rings.len() - 1]
            .iter()
            .map(|r| {
                let c = r.cos_outer;
                ((1.0 - c * c) / (c * c)) as f32
            })
            .collect();
        let radius_outer = rings
            .iter()
            .map(|r| {
                let c = r.cos_outer;
                if c > 0.0 {
                    (1.0 - c * c).max(0.0).sqrt() / c
                } else {
                    f64::INFINITY
                }
            })
            .collect();
        let mut boundaries = Vec::with_capacity(first as usize);
        let mut faces = Vec::with_capacity(first as usize);
        let mut face_ring = Vec::with_capacity(first as usize);
        for (ri, ring) in rings.iter().enumerate() {
            let (ta, tb) = (ring.cos_inner.acos(), ring.cos_outer.acos());
            let dphi = ring.sector_angle();
            // ∫ sin²θ dθ and ∫ sinθ cosθ dθ over the ring.
            let sin2 = |t: f64| t * 0.5 - (2.0 * t).sin() * 0.25;
            let int_sin2 = sin2(tb) - sin2(ta);
            let int_sc = 0.5 * (tb.sin().powi(2) - ta.sin().powi(2));
            let cos_mid = 0.5 * (ring.cos_inner + ring.cos_outer);
            let sin_mid = (1.0 - cos_mid * cos_mid).max(0.0).sqrt();
            for s in 0..ring.faces {
                let (pa, pb) = (
                    ring.phi0 + s as f64 * dphi,
                    ring.phi0 + (s + 1) as f64 * dphi,
                );
                let pm = 0.5 * (pa + pb);
                boundaries.push(glam::Vec2::new(pa.cos() as f32, pa.sin() as f32));
                let direction = if ring.faces == 1 && ri == 0 {
                    Vec3::Z
                } else {
                    Vec3::new(
                        (sin_mid * pm.cos()) as f32,
                        (sin_mid * pm.sin()) as f32,
                        cos_mid as f32,
                    )
                };
                let vector_integral = Vec3::new(
                    ((pb.sin() - pa.sin()) * int_sin2) as f32,
                    ((pa.cos() - pb.cos()) * int_sin2) as f32,
                    (dphi * int_sc) as f32,
                );
                faces.push(FaceGeometry {
                    direction,
                    solid_angle: ring.face_solid_angle() as f32,
                    vector_integral,
                    sine_integral: (dphi * int_sin2) as f32,
                    theta: [ta as f32, tb as f32],
                    phi: [pa as f32, pb as f32],
                });
                face_ring.push(ri as u32);
            }
        }
        // Per bin of `u = 1 - cos θ`, how many inner ring boundaries have `1 - cos θ <= u`: one
        // sweep over the sorted boundaries (counting per bin took bins x rings steps, seconds
        // for 65,536 faces in many rings).
        let bins = RING_BINS_PER_FACE * first as usize;
        let mut bounds: Vec<f64> = rings[..rings.len() - 1]
            .iter()
            .map(|r| 1.0 - r.cos_outer)
            .collect();
        bounds.sort_unstable_by(f64::total_cmp);
        let mut below = 0usize;
        let ring_table = (0..bins)
            .map(|b| {
                let u = b as f64 / bins as f64;
                while below < bounds.len() && bounds[below] <= u {
                    below += 1;
                }
                below as u32
            })
            .collect();
        Layout {
            ring_table,
            construction,
            rings,
            radii_sq,
            radius_outer,
            faces,
            face_ring,
            boundaries,
            subdivisions: Default::default(),
            neighbours: Default::default(),
        }
    }

    /// The four faces around `face`, made once and kept: the two beside it in its ring and
    /// the faces of the rings inside and outside it at its centre's azimuth (the cap's: four
    /// faces of the first ring, a quarter turn apart). Where there is no ring outside (the
    /// horizon's), or a ring has one face, an entry is `face` itself.
    pub fn neighbours(&self, face: usize) -> [u32; 4] {
        self.neighbours.get_or_init(|| self.make_neighbours())[face]
    }

    fn make_neighbours(&self) -> Vec<[u32; 4]> {
        let rings = self.rings.len();
        (0..self.faces.len())
            .map(|f| {
                let ring = self.ring_of_face(f);
                let r = &self.rings[ring];
                let d = self.faces[f].direction;
                let phi = crate::math::atan2(d.y, d.x);
                let other = |ring: Option<usize>, phi: f32| -> u32 {
                    ring.filter(|&q| q < rings)
                        .map_or(f as u32, |q| self.face_in_ring(q, phi) as u32)
                };
                if r.faces == 1 {
                    let next = (ring + 1 < rings).then_some(ring + 1);
                    use std::f32::consts::{FRAC_PI_2, PI};
                    return [0.0, FRAC_PI_2, -FRAC_PI_2, PI].map(|a| other(next, a));
                }
                let (first, k, j) = (r.first_face, r.faces, f as u32 - r.first_face);
                [
                    first + (j + k - 1) % k,
                    first + (j + 1) % k,
                    other(ring.checked_sub(1), phi),
                    other(Some(ring + 1), phi),
                ]
            })
            .collect()
    }

    /// This layout with every face cut into `n x n` sub-faces (`n` in `2..=MAX_SUBDIVISION`),
    /// made once and kept. A ring of `k` faces becomes `n` rings of `n·k` faces, split at equal
    /// steps of `cos θ` and at its own sector lines and their `n`-ths, so each sub-face keeps
    /// its face's shape; the one-face cap becomes a cap and `n - 1` rings of `3, 5, ...` faces
    /// (ring `j` spans `j²/n²` to `(j+1)²/n²` of the cap's area). Every sub-face has solid
    /// angle exactly `1/n²` of its face's.
    pub fn subdivision(&self, n: u32) -> Result<&Subdivision, Error> {
        if !(2..=MAX_SUBDIVISION).contains(&n) {
            return Err(Error::invalid(format!(
                "subdivision must be in 2..={MAX_SUBDIVISION}, got {n}"
            )));
        }
        if self.face_count() as u64 * (n * n) as u64 > MAX_FACES as u64 {
            return Err(Error::invalid(format!(
                "{} faces cut {n} x {n} make more than {MAX_FACES} sub-faces",
                self.face_count()
            )));
        }
        Ok(self.subdivisions[n as usize - 2].get_or_init(|| Box::new(self.subdivide(n))))
    }

    fn subdivide(&self, n: u32) -> Subdivision {
        let (mut ks, mut cos_outer, mut phi0) = (Vec::new(), Vec::new(), Vec::new());
        for ring in &self.rings {
            let (ci, co) = (ring.cos_inner, ring.cos_outer);
            for j in 0..n {
                let (k, c) = if ring.faces == 1 {
                    // Ring j of a one-face ring: 2j + 1 sub-faces between the (j/n)² and
                    // ((j+1)/n)² fractions of its area.
                    let t = ((j + 1) * (j + 1)) as f64 / (n * n) as f64;
                    (2 * j + 1, ci - (ci - co) * t)
                } else {
                    (ring.faces * n, ci - (ci - co) * (j + 1) as f64 / n as f64)
                };
                ks.push(k);
                // The last sub-ring ends exactly where its ring does (the horizon's 0 too).
                cos_outer.push(if j + 1 == n { co } else { c });
                let sector = TAU / k as f64;
                phi0.push(if k == 1 {
                    0.0
                } else {
                    ring.phi0.rem_euclid(sector)
                });
            }
        }
        let layout = Self::from_ring_spec(self.construction, &ks, &cos_outer, &phi0);
        // Each sub-face lies inside one face: the one its centre falls in.
        let per = (n * n) as usize;
        let mut children = vec![0u32; self.face_count() * per];
        let mut filled = vec![0usize; self.face_count()];
        let parent: Vec<u32> = layout
            .faces()
            .iter()
            .map(|face| self.face_of_direction(face.direction) as u32)
            .collect();
        for (i, &p) in parent.iter().enumerate() {
            let p = p as usize;
            children[p * per + filled[p]] = i as u32;
            filled[p] += 1;
        }
        debug_assert!(filled.iter().all(|&c| c == per), "unequal subdivision");
        Subdivision {
            n,
            layout,
            children,
            parent,
        }
    }

    /// Unit tangent-plane direction of sector boundary `j` (`0 <= j < k`) of `ring`.
    #[inline]
    pub fn sector_boundary(&self, ring: usize, j: usize) -> glam::Vec2 {
        self.boundaries[self.rings[ring].first_face as usize + j]
    }

    /// Faces per hemisphere.
    pub fn face_count(&self) -> usize {
        self.faces.len()
    }
    /// The rings, cap first.
    pub fn rings(&self) -> &[Ring] {
        &self.rings
    }
    /// How the layout was built.
    pub fn construction(&self) -> Construction {
        self.construction
    }
    /// Per-face geometry in the local frame, indexed by face.
    pub fn faces(&self) -> &[FaceGeometry] {
        &self.faces
    }
    /// The ring a face belongs to.
    pub fn ring_of_face(&self, face: usize) -> usize {
        self.face_ring[face] as usize
    }
    /// Squared radii of the ring boundaries on the tangent plane (all but the horizon).
    pub fn radii_sq(&self) -> &[f32] {
        &self.radii_sq
    }

    /// Tangent-plane radius of each ring's outer boundary in double precision (infinity for the
    /// last ring, whose outer boundary is the horizon).
    pub fn ring_radii(&self) -> &[f64] {
        &self.radius_outer
    }

    /// §2.2: the ring containing a tangent-plane point at squared distance `r_sq` from the
    /// origin (the number of boundary circles strictly inside it).
    #[inline]
    pub fn ring_at(&self, r_sq: f32) -> usize {
        let last = self.radii_sq.len();
        if !(r_sq < 1e30) {
            return last;
        }
        // 1 - cos θ = 1 - 1/sqrt(1 + r²), without cancellation.
        let s = (1.0 + r_sq).sqrt();
        let u = r_sq / (s * (1.0 + s));
        let bins = self.ring_table.len();
        let mut ring = self.ring_table[((u * bins as f32) as usize).min(bins - 1)] as usize;
        // The table is exact in double precision; settle rounding against the radii themselves.
        while ring < last && self.radii_sq[ring] <= r_sq {
            ring += 1;
        }
        while ring > 0 && self.radii_sq[ring - 1] > r_sq {
            ring -= 1;
        }
        ring
    }

    /// The continuous sector coordinate of azimuth `phi` in `ring` (integer part = sector,
    /// before wrapping).
    /// `phi` must lie in `[-π, π]` (as `atan2` gives it).
    #[inline]
    pub fn sector_coordinate(&self, ring: usize, phi: f32) -> f32 {
        let r = &self.rings[ring];
        let k = r.faces as f32;
        let u = (phi - r.phi0_f32) * r.inv_sector_f32;
        // phi0 < 2π/k and |phi| <= π put u in [-k/2 - 1, k/2]: one wrap suffices.
        let u = if u < 0.0 { u + k } else { u };
        if u >= k {
            u - k
        } else {
            u
        }
    }

    /// The face at a tangent-plane point (§2.2).
    pub fn face_at_plane(&self, x: f32, y: f32) -> usize {
        let ring = self.ring_at(x * x + y * y);
        self.face_in_ring(ring, crate::math::atan2(y, x))
    }

    /// The face of `ring` at azimuth `phi`.
    #[inline]
    pub fn face_in_ring(&self, ring: usize, phi: f32) -> usize {
        let r = &self.rings[ring];
        if r.faces == 1 {
            return r.first_face as usize;
        }
        let s = (self.sector_coordinate(ring, phi) as u32).min(r.faces - 1);
        (r.first_face + s) as usize
    }

    /// The face containing a local direction with `z >= 0`, found by its 3D angles
    /// (θ, φ); the reference for the tangent-plane lookup.
    pub fn face_of_direction(&self, d: Vec3) -> usize {
        let d = d.as_dvec3().normalize();
        let ring = self
            .rings
            .iter()
            .position(|r| d.z > r.cos_outer)
            .unwrap_or(self.rings.len() - 1);
        let r = &self.rings[ring];
        if r.faces == 1 {
            return r.first_face as usize;
        }
        let phi = d.y.atan2(d.x);
        let u = ((phi - r.phi0) / r.sector_angle()).rem_euclid(r.faces as f64);
        (r.first_face + (u as u32).min(r.faces - 1)) as usize
    }
}
