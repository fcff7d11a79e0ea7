//! igloo against the Embree reference: ambient occlusion at surface points (the
//! ground under a hair ball, the head it grows from) and at strand points, and per-face
//! visibility binned into igloo's own faces, compared with converged Monte Carlo estimates
//! traced by Embree 3 (`igloo-embree`: strands as round linear curves of the same widths,
//! semi-transparent strands through an occlusion filter, the point's own strand ignored).
//!
//! The scene is the hair ball of `tests/reference.rs` (2,000 strands x 16 segments, root width
//! 0.012, opacity 0.35, on a sphere over a ground): small enough for CI, dense enough that
//! most points are well shadowed. 96 points per class; the reference traces 16,384 rays per
//! point, from sample sequences of their own (an estimate is never scored against its rays).
//!
//! # Bounds
//!
//! Each bound is the measured error times 1.25 plus 0.0005 (AO) or 0.001 (per face), rounded
//! up: just above what igloo does today, and checked to lie within each setting's error limit
//! (`Row::limit`), the accuracy the setting is meant to give on any scene. The measured numbers are beside each bound in [`ROWS`] and
//! [`FACE_ROWS`].
//!
//! The reference's own noise: two references from independent samples differ by a mean
//! |d| of 0.0009 (ground), 0.0007 (head), 0.0009 (strand), so one is within about 0.0006 of
//! converged, 5x better than the Monte Carlo sigma bound `sqrt(AO (1 - AO) / n)` of 0.0033
//! (Sobol sampling); the binned reference (4,096 rays per face) is within 0.001 per face.
//!
//! # Per face
//!
//! The AO is a cosine-weighted sum over the faces, blind to coverage that moves between
//! faces of one ring; the per-face rows ([`FACE_ROWS`]) are not. At F = 64 and F = 256 with
//! every segment projected they hold the near field; at the host default they hold the
//! density far field to the hair's own scatter about its mean. Checked by hand: a wide
//! segment's sub-lines one face apart instead of half (`SUBLINE_SPACING`, a change the AO
//! could not see) fails `F=256 exact` (strand clear faces 0.0096 -> 0.0174, bound 0.013); the
//! density cones turned 0.3 rad about the normal fail `F=256 host default` in every class
//! (ground clear faces 0.0358 -> 0.0625, bound 0.0458), where the AO bounds fail by 8% (ground
//! 0.0070, bound 0.0065); cones of a strand point's second hemisphere traced in its first
//! fail it at strand points (clear faces 0.169, bound 0.087).
//!
//! # The bounds bite
//!
//! [`wrong_calibration_fails_the_bounds`] checks that igloo with strands 10% too wide or 10%
//! too narrow (relative to Embree's) fails the AO bounds of every row and the per-face bounds
//! of the exact rows, and that the paper's `δV = s / d` model fails the F = 256 bounds at the strengths
//! that fit each class best (16, 32, 64: swept from 0.5 to 256 in factors of 2, it never
//! comes within 0.025 at strand points). At the host-default row a 10% wider strand still
//! improves the ground (the F = 256 faces err bright there, bias +0.0045) but fails at the
//! head. Every per-face row fails with each face given its neighbour's visibility.

#![cfg(feature = "embree")]

use glam::Vec3;
use igloo::projection::flip;
use igloo::{
    ambient_occlusion, BuiltinParams, BuiltinScene, Frame, HairBallParams, Layout, LayoutParams,
    Model, Options, PointKind, Scene, ShadingPoint, Strands, Workspace,
};
use igloo_embree::{EmbreeScene, StrandInput};
use rayon::prelude::*;
use std::sync::OnceLock;
use std::time::Instant;

/// Reference rays per point for ambient occlusion.
const REFERENCE_RAYS: u32 = 16_384;
/// Shading points per class for ambient occlusion.
const POINTS: usize = 96;
/// Voxels of the density grid along the scene's longest side (the render host's).
const DENSITY_RESOLUTION: u32 = 128;
/// The render host's density far field: beyond this distance.
const DENSITY_BEYOND: f32 = 0.1;
/// The render host's `--near`.
const NEAR_SEGMENTS: u32 = 64;
/// Point `i` of class `c` uses the sample sequence of index `REFERENCE_SEED + c * 2^20 + i`.
const REFERENCE_SEED: u32 = 0x4000_0000;
/// The wrong calibrations: igloo's strand widths times these.
const WRONG_WIDTHS: [f32; 2] = [0.9, 1.1];
/// The paper model's strengths checked to fail (the best fits of ground, strand and head).
const PAPER_STRENGTHS: [f32; 3] = [16.0, 32.0, 64.0];

/// The point classes.
const CLASSES: [&str; 3] = ["ground", "head", "strand"];

/// The hair ball in both libraries, the points and their reference ambient occlusion.
struct Fixture {
    built: BuiltinScene,
    igloo: Scene,
    embree: EmbreeScene,
    points: [Vec<ShadingPoint>; 3],
    reference: [Vec<f32>; 3],
}

fn hair_ball() -> BuiltinScene {
    BuiltinScene::new(&BuiltinParams {
        hair: HairBallParams {
            strands: 2000,
            segments: 16,
            width: 0.012,
            opacity: 0.35,
            ..Default::default()
        },
        sphere_rings: 24,
        ground: Some(-1.9),
    })
}

/// igloo's scene of `built` with the strand widths times `width_scale` (1: the true scene).
fn igloo_scene(built: &BuiltinScene, width_scale: f32) -> Scene {
    let mut strands = built.strands.clone();
    strands.widths.iter_mut().for_each(|w| *w *= width_scale);
    Scene::new(strands, built.triangles.clone())
        .unwrap()
        .with_density(DENSITY_RESOLUTION)
}

/// Ground points on a disk under the ball, head points over the sphere (both Fibonacci
/// spirals, 1e-4 above the surface), strand points at segment midpoints spread over the hair.
fn shading_points(strands: &Strands, n: usize) -> [Vec<ShadingPoint>; 3] {
    let golden = 2.399_963f32;
    let ground = (0..n)
        .map(|i| {
            let r = 2.2 * ((i as f32 + 0.5) / n as f32).sqrt();
            let a = i as f32 * golden;
            ShadingPoint::surface(Vec3::new(r * a.cos(), -1.9 + 1e-4, r * a.sin()), Vec3::Y)
        })
        .collect();
    let head = (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
            let a = i as f32 * golden;
            let r = (1.0 - z * z).sqrt();
            let normal = Vec3::new(r * a.cos(), z, r * a.sin());
            ShadingPoint::surface(normal * (0.98 + 1e-4), normal)
        })
        .collect();
    let segs: Vec<_> = strands.segments().collect();
    let strand = (0..n)
        .map(|i| {
            let (s, g) = segs[(i * 7919 + 11) % segs.len()];
            ShadingPoint::strand((g.p0 + g.p1) * 0.5, (g.p1 - g.p0).normalize(), Some(s))
        })
        .collect();
    [ground, head, strand]
}

fn embree_scene(built: &BuiltinScene) -> EmbreeScene {
    let s = &built.strands;
    let triangles: Vec<[Vec3; 3]> = built.triangles.iter().map(|t| t.v).collect();
    EmbreeScene::new(
        &StrandInput {
            points: &s.points,
            counts: &s.counts,
            widths: &s.widths,
            opacities: &s.opacities,
        },
        &triangles,
    )
    .expect("Embree scene")
}

/// The sample-sequence index of point `i` of class `class`.
fn sample_index(class: usize, i: usize) -> u32 {
    REFERENCE_SEED + ((class as u32) << 20) + i as u32
}

/// The own strand of a point, which does not shadow it.
fn own_strand(p: &ShadingPoint) -> Option<u32> {
    match p.kind {
        PointKind::Strand { strand } => strand,
        PointKind::Surface => None,
    }
}

fn fixture() -> &'static Fixture {
    static FIXTURE: OnceLock<Fixture> = OnceLock::new();
    FIXTURE.get_or_init(|| {
        let t = Instant::now();
        let built = hair_ball();
        let embree = embree_scene(&built);
        let points = shading_points(&built.strands, POINTS);
        let reference = [0, 1, 2].map(|c| {
            points[c]
                .par_iter()
                .enumerate()
                .map(|(i, p)| match p.kind {
                    PointKind::Surface => {
                        embree.surface_ao(p.position, p.axis, REFERENCE_RAYS, sample_index(c, i))
                    }
                    PointKind::Strand { strand } => embree.strand_ao(
                        p.position,
                        p.axis,
                        REFERENCE_RAYS,
                        sample_index(c, i),
                        strand,
                    ),
                })
                .collect::<Vec<f32>>()
        });
        eprintln!(
            "reference: {} points x {REFERENCE_RAYS} rays in {:.1} s",
            3 * POINTS,
            t.elapsed().as_secs_f32()
        );
        Fixture {
            igloo: igloo_scene(&built, 1.0),
            built,
            embree,
            points,
            reference,
        }
    })
}

/// igloo's ambient occlusion at every point.
fn igloo_ao(scene: &Scene, l: &Layout, pts: &[ShadingPoint], o: &Options) -> Vec<f32> {
    pts.par_iter()
        .map_init(
            || (Workspace::default(), vec![0.0; 2 * l.face_count()]),
            |(ws, v), p| {
                scene.visibility(l, *p, o, ws, v).unwrap();
                ambient_occlusion(l, *p, v)
            },
        )
        .collect()
}

/// Error statistics of `got` against `want`.
#[derive(Clone, Copy, Debug)]
struct Errors {
    mean_abs: f32,
    bias: f32,
    rmse: f32,
    p99: f32,
}

fn errors(got: &[f32], want: &[f32]) -> Errors {
    let d: Vec<f32> = got.iter().zip(want).map(|(a, b)| a - b).collect();
    let n = d.len() as f32;
    let mut abs: Vec<f32> = d.iter().map(|x| x.abs()).collect();
    abs.sort_by(f32::total_cmp);
    Errors {
        mean_abs: abs.iter().sum::<f32>() / n,
        bias: d.iter().sum::<f32>() / n,
        rmse: (d.iter().map(|x| x * x).sum::<f32>() / n).sqrt(),
        p99: abs[((n * 0.99).ceil() as usize).clamp(1, abs.len()) - 1],
    }
}

/// Every segment projected (`density: false`), or the render host's density far field.
fn options(density: bool) -> Options {
    Options {
        density_beyond: density.then_some(DENSITY_BEYOND),
        near_segments: density.then_some(NEAR_SEGMENTS),
        ..Default::default()
    }
}

fn layout(faces: u32) -> Layout {
    Layout::new(LayoutParams::new(faces)).unwrap()
}

/// An igloo setting held to bounds on the mean absolute AO error.
struct Row {
    name: &'static str,
    faces: u32,
    density: bool,
    /// The error limit: surface, strand.
    limit: [f32; 2],
    /// Bounds: ground, head, strand.
    bound: [f32; 3],
}

const ROWS: [Row; 3] = [
    Row {
        name: "F=1024 exact",
        faces: 1024,
        density: false,
        limit: [0.004, 0.01],
        // Measured 0.00256, 0.00131, 0.00214 (bias +0.0026, +0.0012, +0.0021).
        bound: [0.0037, 0.0022, 0.0032],
    },
    Row {
        name: "F=256 exact",
        faces: 256,
        density: false,
        limit: [0.01, 0.02],
        // Measured 0.00442, 0.00119, 0.00222 (bias +0.0044, +0.0004, +0.0021).
        bound: [0.0061, 0.0020, 0.0033],
    },
    Row {
        name: "F=256 host default (density grid beyond 0.1, <= 64 near segments)",
        faces: 256,
        density: true,
        limit: [0.01, 0.02],
        // Measured 0.00487, 0.00311, 0.00246 (bias +0.0048, -0.0002, +0.0019) with the far
        // field's spread of density across a cone (density::spread); 0.00481, 0.00311,
        // 0.00246 without (this sparse ball has little spread). Earlier, 0.00475, 0.00319,
        // 0.00314 once the cone steps count strands of finite width
        // (density::finite_width_factor) and are one cone width long, not 1.5; before both
        // 0.00519, 0.00492, 0.00516 (bias +0.0051, +0.0042, +0.0050). The ground is about the F=256 exact row's own bias; the far field's
        // sampling phase (the steps of a point outside the grid's box start at the box, for
        // every face) moves it by about 0.001.
        bound: [0.0065, 0.0045, 0.0045],
    },
];

impl Row {
    fn options(&self) -> Options {
        options(self.density)
    }

    fn layout(&self) -> Layout {
        layout(self.faces)
    }

    /// The AO errors of each class with `scene` and `opts`.
    fn errors(&self, f: &Fixture, scene: &Scene, opts: &Options) -> [Errors; 3] {
        let l = self.layout();
        [0, 1, 2].map(|c| errors(&igloo_ao(scene, &l, &f.points[c], opts), &f.reference[c]))
    }

    /// The classes whose bound `e` exceeds.
    fn failures(&self, e: &[Errors; 3]) -> Vec<&'static str> {
        (0..3)
            .filter(|&c| e[c].mean_abs > self.bound[c])
            .map(|c| CLASSES[c])
            .collect()
    }
}

#[test]
fn bounds_are_within_the_limits() {
    for row in &ROWS {
        assert!(row.bound[0] <= row.limit[0] && row.bound[1] <= row.limit[0]);
        assert!(row.bound[2] <= row.limit[1]);
    }
}

#[test]
fn ambient_occlusion_matches_embree() {
    let f = fixture();
    for (name, r) in CLASSES.iter().zip(&f.reference) {
        let sigma = r
            .iter()
            .map(|a| (a * (1.0 - a) / REFERENCE_RAYS as f32).sqrt())
            .sum::<f32>()
            / r.len() as f32;
        eprintln!(
            "{name:>6}: mean reference AO {:.3}, Monte Carlo sigma bound {sigma:.4}",
            r.iter().sum::<f32>() / r.len() as f32,
        );
    }
    for row in &ROWS {
        let e = row.errors(f, &f.igloo, &row.options());
        for c in 0..3 {
            eprintln!(
                "{}: {:>6}: mean |err| {:.5} (bound {}), bias {:+.5}, rmse {:.5}, p99 {:.5}",
                row.name, CLASSES[c], e[c].mean_abs, row.bound[c], e[c].bias, e[c].rmse, e[c].p99
            );
        }
        assert!(
            row.failures(&e).is_empty(),
            "{}: mean |err| {:?} exceeds the bounds {:?}",
            row.name,
            e.map(|x| x.mean_abs),
            row.bound
        );
    }
}

/// Shading points per class for the per-face comparisons.
const FACE_POINTS: usize = 8;

/// A setting held to per-face bounds, against Embree's binned reference at its face count
/// ([`face_fixture`]) over [`FACE_POINTS`] points per class.
struct FaceRow {
    name: &'static str,
    faces: u32,
    density: bool,
    /// Bounds per class (ground, head, strand) on the RMS error over all faces of its points,
    /// on the RMS over the faces no triangle covers any part of, and on the worst face.
    all: [f32; 3],
    clear: [f32; 3],
    worst: [f32; 3],
}

const FACE_ROWS: [FaceRow; 3] = [
    // Measured (RMS all, RMS clear, worst face): ground 0.0194, 0.0035, 0.088; head 0.0136,
    // 0.0139, 0.117; strand 0.0154, 0.0068, 0.090 (the bounds were set when the head gave
    // 0.0128, 0.0129 and strands 0.0152, 0.0056). Faces partly covered by a triangle carry
    // most of the error at ground and strand points (RMS 0.046 and 0.026 there, igloo
    // brighter by 0.035 and 0.010 on average).
    FaceRow {
        name: "F=64 exact",
        faces: 64,
        density: false,
        all: [0.0253, 0.0170, 0.0200],
        clear: [0.0054, 0.0172, 0.0080],
        worst: [0.15; 3],
    },
    // The near field at the render host's face count. Measured: ground 0.0149, 0.0032, 0.095;
    // head 0.0161, 0.0164, 0.160; strand 0.0123, 0.0096, 0.127.
    FaceRow {
        name: "F=256 exact",
        faces: 256,
        density: false,
        all: [0.0197, 0.0212, 0.0164],
        clear: [0.0050, 0.0215, 0.0130],
        worst: [0.120, 0.202, 0.160],
    },
    // The render host's setting. The density far field gives each face the local mean of the
    // strands beyond 0.1, not the strands themselves: its per-face error is the scatter of
    // sparse hair about that mean (these 2,000 strands, 0.08 apart at the roots, put a few
    // strands in each face). Against `F=256 exact`, on eight head points: RMS 0.077 per face,
    // and 0.026 with ten times the strands at a tenth of the width (the same density), as
    // 1 / sqrt(10) predicts; the AO, a sum over faces, is within the bounds of [`ROWS`].
    // These bounds catch a far field that sends depth to the wrong faces, which the AO
    // cannot see. Measured: ground 0.0395, 0.0358, 0.231; head 0.0802, 0.0834, 0.412; strand
    // 0.0470, 0.0689, 0.335.
    FaceRow {
        name: "F=256 host default",
        faces: 256,
        density: true,
        all: [0.0504, 0.1013, 0.0598],
        clear: [0.0458, 0.1053, 0.0872],
        worst: [0.290, 0.516, 0.420],
    },
];

impl FaceRow {
    fn options(&self) -> Options {
        options(self.density)
    }

    fn layout(&self) -> Layout {
        layout(self.faces)
    }

    /// Per class: (RMS over all faces, RMS over clear faces, worst face) of `scene` with
    /// `opts` against this row's binned reference, each hemisphere's values first moved
    /// `turn` faces along (0: as computed; 1: every face gets its successor's, the next in
    /// its ring).
    fn errors(&self, scene: &Scene, opts: &Options, turn: usize) -> [(f32, f32, f32); 3] {
        let f = fixture();
        let ff = face_fixture(self.faces);
        let l = self.layout();
        [0, 1, 2].map(|c| {
            let (mut all, mut n_all, mut clear, mut n_clear, mut worst) =
                (0.0f64, 0, 0.0f64, 0, 0.0f32);
            for (i, p) in f.points[c][..FACE_POINTS].iter().enumerate() {
                let mut v = vec![0.0; p.hemispheres() * self.faces as usize];
                scene
                    .visibility(&l, *p, opts, &mut Workspace::default(), &mut v)
                    .unwrap();
                for hemisphere in v.chunks_mut(self.faces as usize) {
                    hemisphere.rotate_left(turn);
                }
                for ((a, b), &is_clear) in v.iter().zip(&ff.reference[c][i]).zip(&ff.clear[c][i]) {
                    let d = (a - b) as f64;
                    all += d * d;
                    n_all += 1;
                    if is_clear {
                        clear += d * d;
                        n_clear += 1;
                    }
                    worst = worst.max(d.abs() as f32);
                }
            }
            (
                (all / n_all as f64).sqrt() as f32,
                (clear / n_clear.max(1) as f64).sqrt() as f32,
                worst,
            )
        })
    }

    /// The classes whose bounds `e` exceeds.
    fn failures(&self, e: &[(f32, f32, f32); 3]) -> Vec<&'static str> {
        (0..3)
            .filter(|&c| e[c].0 > self.all[c] || e[c].1 > self.clear[c] || e[c].2 > self.worst[c])
            .map(|c| CLASSES[c])
            .collect()
    }
}

/// The binned reference at each face point, and which faces triangles leave clear.
struct FaceFixture {
    reference: [Vec<Vec<f32>>; 3],
    clear: [Vec<Vec<bool>>; 3],
}

/// Embree's per-face reference at `faces` (64 or 256) per hemisphere: `4,096 x faces` uniform
/// rays per point (over the hemisphere at surface points, 4,096 per face; over the sphere at
/// strand points, 2,048 per face), binned into igloo's faces through the same frame; and which
/// faces no triangle covers any part of. Traced once per face count.
fn face_fixture(faces: u32) -> &'static FaceFixture {
    static FIXTURES: [(u32, OnceLock<FaceFixture>); 2] =
        [(64, OnceLock::new()), (256, OnceLock::new())];
    let (_, cell) = FIXTURES
        .iter()
        .find(|(f, _)| *f == faces)
        .expect("a binned reference at this face count");
    cell.get_or_init(|| {
        let f = fixture();
        let t = Instant::now();
        let rays = 4096 * faces;
        let l = layout(faces);
        let o = Options::default();
        let faces = faces as usize;
        let triangles_only = Scene::new(Strands::default(), f.built.triangles.clone()).unwrap();
        let mut reference: [Vec<Vec<f32>>; 3] = Default::default();
        let mut clear: [Vec<Vec<bool>>; 3] = Default::default();
        for c in 0..3 {
            (reference[c], clear[c]) = f.points[c][..FACE_POINTS]
                .par_iter()
                .enumerate()
                .map(|(i, p)| {
                    let h = p.hemispheres();
                    let n = h * faces;
                    let frame = Frame::new(p.position, p.axis, o.seed, o.rotate_frame);
                    let face_of = |d: Vec3| {
                        let loc = frame.to_local(d);
                        if loc.z >= 0.0 {
                            l.face_of_direction(loc)
                        } else {
                            faces + l.face_of_direction(flip(loc))
                        }
                    };
                    let want = f.embree.binned_visibility(
                        p.position,
                        p.axis,
                        h == 2,
                        rays,
                        sample_index(c, i),
                        own_strand(p),
                        &face_of,
                        n,
                    );
                    let mut tri = vec![0.0; n];
                    triangles_only
                        .visibility(&l, *p, &o, &mut Workspace::default(), &mut tri)
                        .unwrap();
                    (want, tri.iter().map(|&v| v >= 1.0).collect())
                })
                .unzip();
        }
        eprintln!(
            "F={faces}: binned reference: {} points x {rays} rays in {:.1} s",
            3 * FACE_POINTS,
            t.elapsed().as_secs_f32()
        );
        FaceFixture { reference, clear }
    })
}

#[test]
fn face_visibility_matches_embree() {
    let f = fixture();
    let mut failed = Vec::new();
    for r in &FACE_ROWS {
        let e = r.errors(&f.igloo, &r.options(), 0);
        for c in 0..3 {
            eprintln!(
                "{} {:>6}: per-face rms {:.4} (bound {}), clear faces {:.4} ({}), worst face {:.4} ({})",
                r.name, CLASSES[c], e[c].0, r.all[c], e[c].1, r.clear[c], e[c].2, r.worst[c]
            );
        }
        if !r.failures(&e).is_empty() {
            failed.push((r.name, e));
        }
    }
    assert!(
        failed.is_empty(),
        "per-face errors exceed the bounds: {failed:?}"
    );
}

#[test]
fn wrong_calibration_fails_the_bounds() {
    let f = fixture();
    for scale in WRONG_WIDTHS {
        let wrong = igloo_scene(&f.built, scale);
        for row in &ROWS {
            let e = row.errors(f, &wrong, &row.options());
            let failed = row.failures(&e);
            eprintln!(
                "widths x{scale}, {}: mean |err| {:.5} {:.5} {:.5}, bias {:+.5} {:+.5} {:+.5}: fails {failed:?}",
                row.name, e[0].mean_abs, e[1].mean_abs, e[2].mean_abs, e[0].bias, e[1].bias, e[2].bias
            );
            assert!(
                !failed.is_empty(),
                "{}: strand widths x{scale} pass the bounds: {:?}",
                row.name,
                e.map(|x| x.mean_abs)
            );
        }
        // The far field's per-face error is the hair's own scatter (see `FACE_ROWS`), which
        // 10% in the widths hardly moves: its row is held to the AO bounds for widths.
        for r in FACE_ROWS.iter().filter(|r| !r.density) {
            let e = r.errors(&wrong, &r.options(), 0);
            let failed = r.failures(&e);
            eprintln!(
                "widths x{scale}, {} per face: {e:?}: fails {failed:?}",
                r.name
            );
            assert!(
                !failed.is_empty(),
                "{}: strand widths x{scale} pass the per-face bounds: {e:?}",
                r.name
            );
        }
    }
    let row = &ROWS[1];
    for strength in PAPER_STRENGTHS {
        let o = Options {
            model: Model::Paper { strength },
            ..row.options()
        };
        let e = row.errors(f, &f.igloo, &o);
        let failed = row.failures(&e);
        eprintln!(
            "paper model s={strength}, {}: mean |err| {:.5} {:.5} {:.5}: fails {failed:?}",
            row.name, e[0].mean_abs, e[1].mean_abs, e[2].mean_abs
        );
        assert!(
            !failed.is_empty(),
            "the paper model at strength {strength} passes the {} bounds",
            row.name
        );
        // At the exact row's F = 64 (the paper model has no density far field).
        let r = &FACE_ROWS[0];
        let e = r.errors(&f.igloo, &o, 0);
        assert!(
            !r.failures(&e).is_empty(),
            "the paper model at strength {strength} passes the {} per-face bounds: {e:?}",
            r.name
        );
    }
    // Every row fails with each face given its neighbour's visibility.
    for r in &FACE_ROWS {
        let e = r.errors(&f.igloo, &r.options(), 1);
        let failed = r.failures(&e);
        eprintln!("{} turned by a face: {e:?}: fails {failed:?}", r.name);
        assert!(
            !failed.is_empty(),
            "{}: faces turned by one pass the per-face bounds: {e:?}",
            r.name
        );
    }
}
