//! Accuracy harness: how close igloo's noise-free visibility comes to ray tracing,
//! in numbers, against a converged Embree reference on the same shading points.
//!
//! ```text
//! cargo run --release --features embree --example accuracy -- [--scene builtin|builtin-small|PATH]
//!     [--points N] [--reference-rays N] [--faces LIST] [--variants LIST] [--out DIR]
//! ```
//!
//! 1. **Points.** `--points N` shading points sampled deterministically on the scene: half on
//!    strands (a random point of a random segment's axis, its own strand ignored), half on the
//!    surfaces near the hair (area-weighted). A file without meshes gets a ground plane below
//!    its strands, so it has surface points too.
//! 2. **Reference.** Embree's ambient occlusion at every point with `--reference-rays` rays
//!    (surface: cosine-weighted visibility over the hemisphere; strand: visibility weighted by
//!    the hair diffuse lobe `sin(ω, tangent)` over the sphere), cached on disk under
//!    `--cache DIR` by a hash of the scene, the points, the ray count and the seed.
//! 3. **Table.** For each igloo setting (F = 64 ... 1024; the calibrated model with exact
//!    coverage, the paper's method, and each speed-up: far-field clusters, the density grid,
//!    §3's strand subsampling and distance selection), mean absolute error, RMSE, 99th
//!    percentile and bias of the AO, separately at surface and strand points, and igloo's time
//!    per point. The settings that project every segment (exact, paper, §3) cost tens to
//!    hundreds of milliseconds a point on a large scene, so they are measured on
//!    `--full-points` of the points (every k-th, which keeps the classes' shares); the table
//!    says on how many. The paper model's strength is fitted to the reference (on at most 48
//!    of those points), the most favourable choice for it.
//! 4. **Equal error.** For the render host's default setting (F = 256, density grid beyond 0.1,
//!    at most 64 near segments),
//!    Embree's own error and time at 16, 32, ..., 4096 rays per point, measured on the same
//!    points against the reference, which uses independent samples (another sample-sequence
//!    index), so that an estimate is never scored against its own rays; then the ray count at
//!    which Embree's mean error first falls to igloo's, the time each took and the ratio. Then
//!    the same over all points for every setting measured on all of them, so that settings
//!    can be chosen by their equal-error speed-up.
//! 5. **Images.** A low-resolution view (the scene's camera, else one framing the hair) whose
//!    primary hits, found by the pure-Rust tracer, are shaded by igloo (default setting) and by
//!    the reference: `igloo.png`, `reference.png`, `difference.png` (igloo - reference, blue
//!    darker, red brighter, full colour at ±0.05) and the three side by side in
//!    `side_by_side.png`, under `--out DIR`.
//!
//! Times are CPU time per point: the CPU time rayon's worker threads spend on a batch of
//! points (from `/proc/thread-self/schedstat`; where that is missing, each point's wall time
//! on its thread), divided by the point count. So other processes on a busy machine and the
//! thread count change them little; the first line says what machine measured them.

#[path = "../common/mod.rs"]
mod common;
#[path = "../render/trace.rs"]
mod trace;

mod cache;
mod image;
mod points;

use common::args::{self, Command, Error, Flag, Group, HELP, VERSION};
use common::camera::Camera;
use common::scene::SceneChoice;
use common::{DENSITY_BEYOND, DENSITY_RESOLUTION, FACES as DEFAULT_FACES, NEAR_SEGMENTS};
use igloo::{
    ambient_occlusion, Construction, CoverageRule, Layout, LayoutParams, Model, Options, PointKind,
    Scene, ShadingPoint, Workspace,
};
use igloo_embree::EmbreeScene;
use points::Subject;
use rayon::prelude::*;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

/// What `--help` says before the options.
const ABOUT: &str = "\
accuracy: how close igloo's noise-free visibility comes to ray tracing, against a converged
Embree reference on the same shading points

usage: accuracy [OPTIONS]
   or: cargo run --release --features embree --example accuracy -- [OPTIONS]

An option takes its value as `--flag VALUE` or `--flag=VALUE`; given twice, the last one
counts. A LIST is comma-separated. Exit status: 0 done, 1 an input that cannot be used, 2 a
command line that cannot be run.
";

/// The options, by topic, as `--help` lists them; `parse_args` knows no others.
const GROUPS: &[Group] = &[
    Group {
        title: "Scene",
        flags: &[
            Flag::new(
                "--scene",
                "S",
                "builtin (the render host's hair ball, 10,000 strands x 32 segments on a \
                 sphere over a ground), builtin-small (the tests' ball, 2,000 x 16), curly \
                 (3,000 opaque coiled strands x 16), fur (100,000 x 4), or a scene file (.hair, \
                 .usda, ...; a ground plane is added below a file without meshes)",
            )
            .default("builtin"),
            Flag::new(
                "--hair-opacity",
                "A",
                "strand opacity from 0 to 1 where the scene gives none",
            )
            .default_is("the scene's; the built-in ball's 0.35"),
        ],
    },
    Group {
        title: "Points & reference",
        flags: &[
            Flag::new(
                "--points",
                "N",
                "shading points, half on strands, half on surfaces, 2 to 4194304",
            )
            .default("2000"),
            Flag::new(
                "--reference-rays",
                "N",
                "Embree rays per point of the converged reference, 16 to 4194304",
            )
            .default("4096"),
            Flag::new("--cache", "DIR", "where the reference is cached, or off")
                .default("target/accuracy-cache"),
        ],
    },
    Group {
        title: "igloo settings",
        flags: &[
            Flag::new(
                "--faces",
                "LIST",
                "igloo faces per hemisphere, each 1 to 65536",
            )
            .default("64,128,256,512,1024"),
            Flag::new(
                "--variants",
                "LIST",
                "igloo settings measured at each F, of: exact, paper, far-field, density, \
                 subsample, distance",
            )
            .default("exact,paper,far-field,density,subsample,distance"),
            Flag::new(
                "--full-points",
                "N",
                "the settings that project every segment (exact, paper, subsample, distance) \
                 are measured on N of the points, 2 to 4194304, evenly spread over them (the \
                 table says how many)",
            )
            .default("400"),
            Flag::new(
                "--subdivision",
                "N",
                "measure coverage on every face cut N x N, 1 to 4 (1: off)",
            )
            .default("1"),
            Flag::new(
                "--fine-cones",
                "on|off",
                "with --subdivision 2 or more: trace the far field per sub-face too",
            )
            .default("off"),
            Flag::new(
                "--cone-split",
                "GAP|off",
                "trace a far-field cone that may hide an edge again as narrower cones: one \
                 whose spread of depths raises its transmittance by more than GAP (0 to 1), or \
                 that bends against its neighbours' by 60 times that",
            )
            .default("0.01"),
            Flag::new(
                "--near",
                "N",
                "the density setting projects at most N segments one by one per point, 1 to \
                 1048576; in denser hair its far field starts nearer",
            )
            .default("64"),
        ],
    },
    Group {
        title: "Equal error",
        flags: &[Flag::new(
            "--embree-rays",
            "LIST",
            "Embree's ray counts per point, each 1 to 4194304, measured against igloo's \
             default setting",
        )
        .default("16,32,64,128,256,512,1024,2048,4096")],
    },
    Group {
        title: "Image",
        flags: &[
            Flag::new(
                "--image",
                "WxH",
                "size of the image comparison, each side 1 to 4096, or off",
            )
            .default("160x108"),
            Flag::new(
                "--image-rays",
                "N",
                "Embree rays per pixel of the image's reference, 1 to 4194304",
            )
            .default("1024"),
        ],
    },
    Group {
        title: "Output",
        flags: &[Flag::new("--out", "DIR", "where the images go").default("target/accuracy")],
    },
    Group {
        title: "Other",
        flags: &[
            Flag::new("--threads", "N", "worker threads, 1 to 1024").default_is("all cores"),
            HELP,
            VERSION,
        ],
    },
];

/// The whole of `--help`.
fn help() -> String {
    format!("{ABOUT}\n{}", args::help_text(GROUPS))
}

/// Largest accepted point count.
const MAX_POINTS: usize = 1 << 22;
/// Largest accepted ray count per point.
const MAX_RAYS: u32 = 1 << 22;
/// Largest accepted image side.
const MAX_SIDE: u32 = 4096;
/// Largest accepted thread count.
const MAX_THREADS: usize = 1024;
/// Sample-sequence index of the reference's point `i` is `REFERENCE_SEED + i`; the measured
/// Embree estimates use `i` itself, the image's reference `IMAGE_SEED + pixel`.
const REFERENCE_SEED: u32 = 0x4000_0000;
const IMAGE_SEED: u32 = 0x6000_0000;
/// Far-field clusters: aggregated when smaller than this many face sizes (in angle).
const FAR_FIELD: f32 = 1.0;
/// §3: the fraction of strands kept, and the distance selection's radius.
const STRAND_FRACTION: f32 = 0.5;
const DISTANCE_SELECTION: f32 = 0.5;
/// The paper model's strength is fitted on at most this many of the points, with this many
/// golden-section steps after a linear guess.
const FIT_POINTS: usize = 48;
const FIT_STEPS: usize = 4;
/// Full scale of the difference images.
const DIFFERENCE_SCALE: f32 = 0.05;
const FINE_DIFFERENCE_SCALE: f32 = 0.01;

/// One igloo setting at a face count.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Variant {
    /// Calibrated model, exact coverage, exact layout, every segment projected.
    Exact,
    /// The 2005 method as published: `δV = s / d` (strength fitted to the reference), even
    /// coverage, the paper's layout construction.
    Paper,
    /// `Exact` with far-field clusters.
    FarField,
    /// `Exact` with the density-grid far field (the render host's default at F = 256).
    Density,
    /// `Exact` with §3 strand subsampling.
    Subsample,
    /// `Exact` with §3 distance-based selection.
    Distance,
}

const VARIANTS: [(&str, Variant); 6] = [
    ("exact", Variant::Exact),
    ("paper", Variant::Paper),
    ("far-field", Variant::FarField),
    ("density", Variant::Density),
    ("subsample", Variant::Subsample),
    ("distance", Variant::Distance),
];

impl Variant {
    fn label(self, unit: f32, strength: Option<f32>, near: u32) -> String {
        match self {
            Variant::Exact => "exact".to_string(),
            Variant::Paper => format!(
                "paper (s/d, s={:.3}, even, paper layout)",
                strength.unwrap_or(f32::NAN)
            ),
            Variant::FarField => format!("far-field clusters K={FAR_FIELD}"),
            Variant::Density => format!(
                "density grid beyond {:.3}, <= {near} near segments",
                DENSITY_BEYOND * unit
            ),
            Variant::Subsample => format!("§3 subsample {:.0}% strands", 100.0 * STRAND_FRACTION),
            Variant::Distance => {
                format!("§3 distance selection r={:.3}", DISTANCE_SELECTION * unit)
            }
        }
    }

    /// Whether the setting projects every segment (and so is measured on fewer points).
    fn costly(self) -> bool {
        matches!(
            self,
            Variant::Exact | Variant::Paper | Variant::Subsample | Variant::Distance
        )
    }

    fn options(self, unit: f32, near: u32) -> Options {
        let base = Options::default();
        match self {
            Variant::Exact | Variant::Paper => base,
            Variant::FarField => Options {
                far_field: Some(FAR_FIELD),
                ..base
            },
            Variant::Density => Options {
                density_beyond: Some(DENSITY_BEYOND * unit),
                near_segments: Some(near),
                ..base
            },
            Variant::Subsample => Options {
                strand_fraction: STRAND_FRACTION,
                ..base
            },
            Variant::Distance => Options {
                distance_selection: Some(DISTANCE_SELECTION * unit),
                ..base
            },
        }
    }

    fn layout(self, faces: u32) -> Result<Layout, String> {
        let construction = if self == Variant::Paper {
            Construction::Paper
        } else {
            Construction::Exact
        };
        Layout::new(LayoutParams {
            construction,
            ..LayoutParams::new(faces)
        })
        .map_err(|e| format!("F = {faces}: {e}"))
    }
}

/// Command-line settings.
#[derive(Clone, Debug, PartialEq)]
struct Args {
    scene: SceneChoice,
    points: usize,
    reference_rays: u32,
    faces: Vec<u32>,
    variants: Vec<Variant>,
    full_points: usize,
    embree_rays: Vec<u32>,
    image: Option<(u32, u32)>,
    image_rays: u32,
    hair_opacity: Option<f32>,
    subdivision: u32,
    fine_cones: bool,
    cone_split: Option<f32>,
    near: u32,
    out: PathBuf,
    cache: Option<PathBuf>,
    threads: Option<usize>,
}

impl Default for Args {
    fn default() -> Self {
        Args {
            scene: SceneChoice::Builtin,
            points: 2000,
            reference_rays: 4096,
            faces: vec![64, 128, 256, 512, 1024],
            variants: VARIANTS.iter().map(|v| v.1).collect(),
            full_points: 400,
            embree_rays: (4..=12).map(|k| 1u32 << k).collect(),
            image: Some((160, 108)),
            image_rays: 1024,
            hair_opacity: None,
            subdivision: 1,
            fine_cones: false,
            cone_split: igloo::Options::default().cone_split,
            near: NEAR_SEGMENTS,
            out: PathBuf::from("target/accuracy"),
            cache: Some(PathBuf::from("target/accuracy-cache")),
            threads: None,
        }
    }
}

/// Parse the arguments after the program name (`args::split`: `--flag value` or
/// `--flag=value`). Refused with a usage error: a bad value, or an option the others leave
/// without effect (`--fine-cones on` without `--subdivision`, `--image-rays` with
/// `--image off`).
fn parse_args(arguments: impl IntoIterator<Item = String>) -> Result<Command<Box<Args>>, Error> {
    let options = match args::split("accuracy", GROUPS, arguments)? {
        Command::Run(options) => options,
        Command::Help => return Ok(Command::Help),
        Command::Version => return Ok(Command::Version),
    };
    let mut a = Args::default();
    let mut given = Vec::new();
    for (flag, value) in options {
        let v = value.as_str();
        let rays = |s: &str| args::whole(flag, s, 1, MAX_RAYS);
        match flag {
            "--scene" => a.scene = SceneChoice::parse(flag, v)?,
            "--points" => a.points = args::whole(flag, v, 2, MAX_POINTS)?,
            "--reference-rays" => a.reference_rays = args::whole(flag, v, 16, MAX_RAYS)?,
            "--full-points" => a.full_points = args::whole(flag, v, 2, MAX_POINTS)?,
            "--image-rays" => a.image_rays = rays(v)?,
            "--faces" => a.faces = args::list(v, |s| args::whole(flag, s, 1, igloo::MAX_FACES))?,
            "--variants" => a.variants = args::list(v, |s| args::one_of(flag, s, &VARIANTS))?,
            "--embree-rays" => {
                a.embree_rays = args::list(v, rays)?;
                a.embree_rays.sort_unstable();
                a.embree_rays.dedup();
            }
            "--image" => a.image = args::size_or_off(flag, v, MAX_SIDE)?,
            "--hair-opacity" => a.hair_opacity = Some(args::number(flag, v, 0.0, 1.0)?),
            "--subdivision" => a.subdivision = args::whole(flag, v, 1, igloo::MAX_SUBDIVISION)?,
            "--cone-split" => a.cone_split = args::number_or_off(flag, v, 0.0, 1.0)?,
            "--near" => a.near = args::whole(flag, v, 1, common::MAX_NEAR_SEGMENTS)?,
            "--fine-cones" => a.fine_cones = args::on_off(flag, v)?,
            "--out" => a.out = PathBuf::from(v),
            "--cache" => a.cache = (!args::is_off(v)).then(|| PathBuf::from(v)),
            "--threads" => a.threads = Some(args::whole(flag, v, 1, MAX_THREADS)?),
            _ => unreachable!("{flag} is in GROUPS but not parsed"),
        }
        given.push(flag);
    }
    if a.fine_cones && a.subdivision == 1 {
        return Err(args::usage(
            "--fine-cones on: applies only with --subdivision 2 or more",
        ));
    }
    if given.contains(&"--image-rays") && a.image.is_none() {
        return Err(args::usage(
            "--image-rays: applies only to the image comparison, which --image off turns off",
        ));
    }
    Ok(Command::Run(Box::new(a)))
}

/// One line about the machine: logical CPUs, the CPU model, the thread count.
fn machine() -> String {
    let cpus = std::thread::available_parallelism().map_or(0, |n| n.get());
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, m)| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".to_string());
    format!(
        "machine: {cpus} logical CPUs (nproc), {model}; {} worker threads",
        rayon::current_num_threads()
    )
}

/// Error statistics of one class of points.
#[derive(Clone, Copy, Debug, Default)]
struct Errors {
    count: usize,
    mean_abs: f32,
    rmse: f32,
    p99: f32,
    bias: f32,
}

fn errors(got: &[f32], want: &[f32]) -> Errors {
    let d: Vec<f64> = got
        .iter()
        .zip(want)
        .map(|(&a, &b)| a as f64 - b as f64)
        .collect();
    if d.is_empty() {
        return Errors::default();
    }
    let n = d.len() as f64;
    let mut abs: Vec<f64> = d.iter().map(|x| x.abs()).collect();
    abs.sort_by(f64::total_cmp);
    Errors {
        count: d.len(),
        mean_abs: (abs.iter().sum::<f64>() / n) as f32,
        rmse: (d.iter().map(|x| x * x).sum::<f64>() / n).sqrt() as f32,
        p99: abs[((n * 0.99).ceil() as usize).clamp(1, d.len()) - 1] as f32,
        bias: (d.iter().sum::<f64>() / n) as f32,
    }
}

/// Which class a point belongs to: 0 surface, 1 strand.
fn class(p: &ShadingPoint) -> usize {
    match p.kind {
        PointKind::Surface => 0,
        PointKind::Strand { .. } => 1,
    }
}

/// Per-class errors (surface, strand) and the errors over all points.
fn class_errors(points: &[ShadingPoint], got: &[f32], want: &[f32]) -> [Errors; 3] {
    if std::env::var_os("DUMP").is_some() {
        for (p, (g, w)) in points.iter().zip(got.iter().zip(want)) {
            eprintln!(
                "DUMP {} {} {} {} {} {} {} {}",
                class(p),
                p.position.x,
                p.position.y,
                p.position.z,
                p.axis.y,
                g,
                w,
                g - w
            );
        }
    }
    let split = |c: Option<usize>| {
        let (g, w): (Vec<f32>, Vec<f32>) = points
            .iter()
            .zip(got.iter().zip(want))
            .filter(|(p, _)| c.is_none() || c == Some(class(p)))
            .map(|(_, (g, w))| (*g, *w))
            .unzip();
        errors(&g, &w)
    };
    [split(Some(0)), split(Some(1)), split(None)]
}

/// Values and per-class mean CPU time per point, in microseconds (surface, strand, all).
struct Timed {
    values: Vec<f32>,
    micros: [f64; 3],
}

/// CPU time the calling thread has run, in nanoseconds (Linux: `/proc/thread-self/schedstat`).
fn thread_cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

/// CPU time all of rayon's worker threads have run, in nanoseconds.
fn pool_cpu_ns() -> Option<u64> {
    rayon::broadcast(|_| thread_cpu_ns()).into_iter().sum()
}

/// Evaluate `f` at every point in parallel (point `i` gets its index in `points`), one class
/// after the other, each timed by the CPU time rayon's threads spend on it, so that other
/// processes on a busy machine do not count. Where the kernel gives no thread CPU times, each
/// point's wall time on its thread is used instead.
fn timed<S: Send>(
    points: &[ShadingPoint],
    init: impl Fn() -> S + Sync + Send,
    f: impl Fn(&mut S, usize, &ShadingPoint) -> Result<f32, String> + Sync + Send,
) -> Result<Timed, String> {
    let mut values = vec![f32::NAN; points.len()];
    let mut ns = [0u64; 3];
    let mut count = [0usize; 3];
    for c in 0..2 {
        let idx: Vec<usize> = (0..points.len())
            .filter(|&i| class(&points[i]) == c)
            .collect();
        if idx.is_empty() {
            continue;
        }
        let before = pool_cpu_ns();
        let out: Vec<(f32, u64)> = idx
            .par_iter()
            .map_init(&init, |st, &i| {
                let t = Instant::now();
                let v = f(st, i, &points[i])?;
                Ok((v, t.elapsed().as_nanos() as u64))
            })
            .collect::<Result<_, String>>()?;
        let cpu = match (before, pool_cpu_ns()) {
            (Some(a), Some(b)) if b > a => b - a,
            _ => out.iter().map(|o| o.1).sum(),
        };
        for (&i, o) in idx.iter().zip(&out) {
            values[i] = o.0;
        }
        ns[c] = cpu;
        count[c] = idx.len();
    }
    ns[2] = ns[0] + ns[1];
    count[2] = count[0] + count[1];
    Ok(Timed {
        values,
        micros: [0, 1, 2].map(|c| {
            if count[c] == 0 {
                f64::NAN
            } else {
                ns[c] as f64 / count[c] as f64 * 1e-3
            }
        }),
    })
}

/// igloo's ambient occlusion at every point.
fn igloo_ao(
    scene: &Scene,
    layout: &Layout,
    points: &[ShadingPoint],
    opts: &Options,
) -> Result<Timed, String> {
    timed(
        points,
        || (Workspace::default(), vec![0.0; 2 * layout.face_count()]),
        |(ws, vis), _, p| {
            scene
                .visibility(layout, *p, opts, ws, vis)
                .map_err(|e| format!("igloo: {e}"))?;
            Ok(ambient_occlusion(layout, *p, vis))
        },
    )
}

/// Embree's ambient occlusion at every point with `rays` rays, point `i` using the sample
/// sequence of index `seed + i`.
fn embree_ao(e: &EmbreeScene, points: &[ShadingPoint], rays: u32, seed: u32) -> Timed {
    timed(
        points,
        || (),
        |_, i, p| {
            let index = seed.wrapping_add(i as u32);
            Ok(match p.kind {
                PointKind::Surface => e.surface_ao(p.position, p.axis, rays, index),
                PointKind::Strand { strand } => {
                    e.strand_ao(p.position, p.axis, rays, index, strand)
                }
            })
        },
    )
    .expect("Embree's estimators do not fail")
}

/// The reference at `points` (from the cache when it has them).
fn reference(
    args: &Args,
    embree: &EmbreeScene,
    scene_key: cache::Key,
    points: &[ShadingPoint],
    rays: u32,
    seed: u32,
    what: &str,
) -> Vec<f32> {
    let mut key = scene_key;
    key.points(points.iter().map(Some));
    key.u32(rays);
    key.u32(seed);
    if let Some(dir) = &args.cache {
        if let Some(v) = cache::read(dir, key, points.len()) {
            eprintln!(
                "accuracy: {what}: reference read from {}",
                key.path(dir).display()
            );
            return v;
        }
    }
    let t = Instant::now();
    let v = embree_ao(embree, points, rays, seed).values;
    eprintln!(
        "accuracy: {what}: reference of {} points x {rays} rays in {:.1} s",
        points.len(),
        t.elapsed().as_secs_f32()
    );
    if let Some(dir) = &args.cache {
        match cache::write(dir, key, &v) {
            Ok(()) => eprintln!("accuracy: {what}: cached in {}", key.path(dir).display()),
            Err(e) => eprintln!("accuracy: warning: {}", args::one_line(&e)),
        }
    }
    v
}

/// The paper model's strength that minimises the mean absolute AO error on (a subset of) the
/// points: a linear guess from two strengths, then a golden-section search around it.
fn fit_paper_strength(
    scene: &Scene,
    layout: &Layout,
    points: &[ShadingPoint],
    want: &[f32],
    unit: f32,
) -> Result<f32, String> {
    let step = points.len().div_ceil(FIT_POINTS).max(1);
    let pts: Vec<ShadingPoint> = points.iter().step_by(step).copied().collect();
    let want: Vec<f32> = want.iter().step_by(step).copied().collect();
    let opts = |strength: f32| Options {
        model: Model::Paper { strength },
        coverage: CoverageRule::Even,
        ..Options::default()
    };
    let ao = |s: f32| igloo_ao(scene, layout, &pts, &opts(s)).map(|t| t.values);
    let cost = |s: f32| -> Result<f64, String> {
        let v = ao(s)?;
        Ok(v.iter()
            .zip(&want)
            .map(|(a, b)| (a - b).abs() as f64)
            .sum::<f64>())
    };
    // δV = s/d against the solid angle w L / d² of a thin cylinder, over a face of 2π/F: about
    // s = F / (2π d); start at the unit distance.
    let s0 = layout.face_count() as f32 / (std::f32::consts::TAU * unit);
    let (a0, a1) = (ao(s0)?, ao(2.0 * s0)?);
    let (mut num, mut den) = (0.0f64, 0.0f64);
    for ((&x0, &x1), &w) in a0.iter().zip(&a1).zip(&want) {
        let b = (x1 - x0) as f64 / s0 as f64; // slope
        let a = x0 as f64 - b * s0 as f64; // intercept
        num += b * (w as f64 - a);
        den += b * b;
    }
    let guess = if den > 0.0 && num > 0.0 {
        ((num / den) as f32).clamp(s0 / 1e3, s0 * 1e3)
    } else {
        s0
    };
    // Golden section over log s in [guess / 3, 3 guess].
    let g = 0.618_034f32;
    let (mut lo, mut hi) = ((guess / 3.0).ln(), (guess * 3.0).ln());
    let mut x1 = hi - g * (hi - lo);
    let mut x2 = lo + g * (hi - lo);
    let (mut f1, mut f2) = (cost(x1.exp())?, cost(x2.exp())?);
    for _ in 0..FIT_STEPS {
        if f1 <= f2 {
            hi = x2;
            (x2, f2) = (x1, f1);
            x1 = hi - g * (hi - lo);
            f1 = cost(x1.exp())?;
        } else {
            lo = x1;
            (x1, f1) = (x2, f2);
            x2 = lo + g * (hi - lo);
            f2 = cost(x2.exp())?;
        }
    }
    Ok(if f1 <= f2 { x1.exp() } else { x2.exp() })
}

/// A measured igloo setting.
struct Measured {
    label: String,
    faces: usize,
    points: usize,
    errors: [Errors; 3],
    micros: [f64; 3],
}

fn fmt_micros(us: f64) -> String {
    if !us.is_finite() {
        "-".to_string()
    } else if us >= 1e4 {
        format!("{:.1} ms", us * 1e-3)
    } else {
        format!("{us:.0} us")
    }
}

fn print_table(rows: &[Measured]) {
    println!(
        "| setting | F | points | surface mean abs | RMSE | p99 | bias | strand mean abs | RMSE | p99 | bias | time/point surface | strand |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for r in rows {
        let e = |x: &Errors| {
            if x.count == 0 {
                "- | - | - | -".to_string()
            } else {
                format!(
                    "{:.4} | {:.4} | {:.4} | {:+.4}",
                    x.mean_abs, x.rmse, x.p99, x.bias
                )
            }
        };
        println!(
            "| {} | {} | {} | {} | {} | {} | {} |",
            r.label,
            r.faces,
            r.points,
            e(&r.errors[0]),
            e(&r.errors[1]),
            fmt_micros(r.micros[0]),
            fmt_micros(r.micros[1])
        );
    }
}

/// The ray count where Embree's error crosses `target`, by log-log interpolation between the
/// measured counts (`None` if it never gets there).
fn crossing(rays: &[u32], err: &[f32], target: f32) -> Option<(usize, f64)> {
    let first = err.iter().position(|&e| e <= target)?;
    if first == 0 {
        return Some((0, rays[0] as f64));
    }
    let (r0, r1) = ((rays[first - 1] as f64).ln(), (rays[first] as f64).ln());
    let (e0, e1) = ((err[first - 1] as f64).ln(), (err[first] as f64).ln());
    let t = if e0 > e1 {
        ((e0 - (target as f64).ln()) / (e0 - e1)).clamp(0.0, 1.0)
    } else {
        1.0
    };
    Some((first, (r0 + t * (r1 - r0)).exp()))
}

/// Where Embree's error on class `c` (0 surface, 1 strand, 2 all) first reaches `target`:
/// the index of the first measured count that does, the log-log interpolated count, and
/// Embree's time per point scaled to it (its time is close to linear in the ray count).
fn embree_crossing(
    rays: &[u32],
    embree: &[([Errors; 3], [f64; 3])],
    c: usize,
    target: f32,
) -> Option<(usize, f64, f64)> {
    let errs: Vec<f32> = embree.iter().map(|r| r.0[c].mean_abs).collect();
    let (k, interpolated) = crossing(rays, &errs, target)?;
    Some((
        k,
        interpolated,
        embree[k].1[c] * interpolated / rays[k] as f64,
    ))
}

fn run(args: &Args) -> Result<(), String> {
    let start = Instant::now();
    println!("{}", machine());
    let subject: Subject = points::load(&args.scene, args.hair_opacity)?;
    let desc = &subject.desc;
    println!(
        "scene: {}: {} strands, {} segments, {} triangles{}",
        subject.name,
        desc.strands.len(),
        desc.strands.segment_count(),
        desc.triangles().len(),
        if subject.added_ground {
            " (with a ground plane added below the strands)"
        } else {
            ""
        }
    );
    for w in &desc.warnings {
        eprintln!("accuracy: warning: {}", args::one_line(w));
    }
    let layouts: Vec<(u32, Variant, Layout)> = args
        .faces
        .iter()
        .flat_map(|&f| args.variants.iter().map(move |&v| (f, v)))
        .map(|(f, v)| v.layout(f).map(|l| (f, v, l)))
        .collect::<Result<_, _>>()?;
    std::fs::create_dir_all(&args.out)
        .map_err(|e| format!("{}: cannot create the folder: {e}", args.out.display()))?;

    // Both scenes from the same strands and triangles.
    let triangles = desc.triangles();
    let embree = common::scene::embree_scene(desc)?;
    let t = Instant::now();
    let igloo = Scene::new(desc.strands.clone(), triangles.clone())
        .map_err(|e| format!("igloo: {e}"))?
        .with_density(DENSITY_RESOLUTION);
    eprintln!(
        "accuracy: igloo scene prepared in {:.2} s",
        t.elapsed().as_secs_f32()
    );
    let mut scene_key = cache::Key::new();
    scene_key.scene(desc);

    let pts = points::sample(&subject, args.points);
    let n_surface = pts.iter().filter(|p| class(p) == 0).count();
    println!(
        "points: {} ({n_surface} surface, {} strand); reference: Embree, {} rays per point, independent samples",
        pts.len(),
        pts.len() - n_surface,
        args.reference_rays
    );
    if pts.len() < args.points {
        eprintln!(
            "accuracy: warning: only {} of {} points found (few triangles near the hair)",
            pts.len(),
            args.points
        );
    }
    let want = reference(
        args,
        &embree,
        scene_key,
        &pts,
        args.reference_rays,
        REFERENCE_SEED,
        "points",
    );
    for (c, name) in [(0, "surface"), (1, "strand")] {
        let v: Vec<f32> = pts
            .iter()
            .zip(&want)
            .filter(|(p, _)| class(p) == c)
            .map(|(_, &w)| w)
            .collect();
        if !v.is_empty() {
            let mean = v.iter().sum::<f32>() / v.len() as f32;
            let sigma = v
                .iter()
                .map(|a| (a * (1.0 - a) / args.reference_rays as f32).sqrt())
                .sum::<f32>()
                / v.len() as f32;
            println!(
                "reference {name} points: mean AO {mean:.4}; its own noise is at most {sigma:.4} per point (Monte Carlo sigma; Sobol sampling does better)"
            );
        }
    }

    // The table.
    let mut rows = Vec::new();
    let mut default_row = None;
    // The points of the costly settings: every `stride`-th, which keeps the classes' shares.
    let stride = pts.len().div_ceil(args.full_points).max(1);
    let (sub_pts, sub_want): (Vec<ShadingPoint>, Vec<f32>) = pts
        .iter()
        .zip(&want)
        .step_by(stride)
        .map(|(p, w)| (*p, *w))
        .unzip();
    for (f, v, layout) in &layouts {
        let t = Instant::now();
        let (pts, want) = if v.costly() {
            (&sub_pts[..], &sub_want[..])
        } else {
            (&pts[..], &want[..])
        };
        let mut opts = Options {
            subdivision: args.subdivision,
            fine_cones: args.fine_cones,
            cone_split: args.cone_split,
            ..v.options(subject.unit, args.near)
        };
        let mut strength = None;
        if *v == Variant::Paper {
            let s = fit_paper_strength(&igloo, layout, pts, want, subject.unit)?;
            opts = Options {
                model: Model::Paper { strength: s },
                coverage: CoverageRule::Even,
                ..opts
            };
            strength = Some(s);
        }
        let got = igloo_ao(&igloo, layout, pts, &opts)?;
        let row = Measured {
            label: {
                let mut label = v.label(subject.unit, strength, args.near);
                if args.subdivision > 1 {
                    let n = args.subdivision;
                    label += &format!(", coverage on {n}x{n} sub-faces");
                    if args.fine_cones {
                        label += ", cones too";
                    }
                }
                if *v == Variant::Density && args.cone_split != Options::default().cone_split {
                    label += &match args.cone_split {
                        None => ", cones not split".to_string(),
                        Some(g) => format!(", cones split beyond {g}"),
                    };
                }
                label
            },
            faces: layout.face_count(),
            points: pts.len(),
            errors: class_errors(pts, &got.values, want),
            micros: got.micros,
        };
        eprintln!(
            "accuracy: F={f} {}: {:.1} s",
            row.label,
            t.elapsed().as_secs_f32()
        );
        if *f == DEFAULT_FACES && *v == Variant::Density {
            default_row = Some(rows.len());
        }
        rows.push(row);
    }
    println!();
    println!(
        "AO error against the reference ({} rays), and CPU time per point:",
        args.reference_rays
    );
    print_table(&rows);

    // Equal error.
    let default_opts = Options {
        subdivision: args.subdivision,
        fine_cones: args.fine_cones,
        cone_split: args.cone_split,
        ..Variant::Density.options(subject.unit, args.near)
    };
    let default_layout = Variant::Density.layout(DEFAULT_FACES)?;
    let default = match default_row {
        Some(i) => (rows[i].errors, rows[i].micros),
        None => {
            let got = igloo_ao(&igloo, &default_layout, &pts, &default_opts)?;
            (class_errors(&pts, &got.values, &want), got.micros)
        }
    };
    println!();
    println!(
        "equal error: Embree at increasing ray counts (samples independent of the reference's) against igloo's default (F = {DEFAULT_FACES}, {}):",
        Variant::Density.label(subject.unit, None, args.near)
    );
    println!("| estimator | surface mean abs | strand mean abs | all mean abs | time/point surface | strand | all |");
    println!("|---|---:|---:|---:|---:|---:|---:|");
    let line = |name: String, e: &[Errors; 3], us: &[f64; 3]| {
        let m = |x: &Errors| {
            if x.count == 0 {
                "-".to_string()
            } else {
                format!("{:.4}", x.mean_abs)
            }
        };
        println!(
            "| {name} | {} | {} | {} | {} | {} | {} |",
            m(&e[0]),
            m(&e[1]),
            m(&e[2]),
            fmt_micros(us[0]),
            fmt_micros(us[1]),
            fmt_micros(us[2])
        );
    };
    line("igloo default".to_string(), &default.0, &default.1);
    let mut embree_rows = Vec::new();
    for &rays in &args.embree_rays {
        let got = embree_ao(&embree, &pts, rays, 0);
        let e = class_errors(&pts, &got.values, &want);
        line(format!("Embree {rays} rays"), &e, &got.micros);
        embree_rows.push((e, got.micros));
    }
    println!();
    for (c, name) in [(0, "surface"), (1, "strand"), (2, "all")] {
        if default.0[c].count == 0 {
            continue;
        }
        let target = default.0[c].mean_abs;
        let igloo_us = default.1[c];
        match embree_crossing(&args.embree_rays, &embree_rows, c, target) {
            Some((k, interpolated, scaled)) => {
                let (error, embree_us) = (embree_rows[k].0[c].mean_abs, embree_rows[k].1[c]);
                println!(
                    "equal error, {name} points: igloo {target:.4} in {}; Embree first reaches it at {} rays ({:.4}, {}): {:.1}x igloo's time (log-log interpolated: {:.0} rays, about {}, {:.1}x)",
                    fmt_micros(igloo_us),
                    args.embree_rays[k],
                    error,
                    fmt_micros(embree_us),
                    embree_us / igloo_us,
                    interpolated,
                    fmt_micros(scaled),
                    scaled / igloo_us
                );
            }
            None => println!(
                "equal error, {name} points: igloo {target:.4} in {}; Embree does not reach it by {} rays ({:.4}, {})",
                fmt_micros(igloo_us),
                args.embree_rays.last().unwrap(),
                embree_rows.last().unwrap().0[c].mean_abs,
                fmt_micros(embree_rows.last().unwrap().1[c]),
            ),
        }
    }

    // Every setting's equal error, all points together: which setting leads Embree the most
    // (settings measured on fewer points than Embree are left out).
    println!();
    println!("equal error of every setting, all points (Embree's ray count log-log interpolated, its time scaled to it):");
    println!("| setting | F | error | time/point | Embree rays | Embree time/point | speed-up |");
    println!("|---|---:|---:|---:|---:|---:|---:|");
    for r in rows.iter().filter(|r| r.points == pts.len()) {
        let (e, us) = (r.errors[2].mean_abs, r.micros[2]);
        let (rays, embree_us, speedup) =
            match embree_crossing(&args.embree_rays, &embree_rows, 2, e) {
                Some((_, interpolated, scaled)) => (
                    format!("{interpolated:.0}"),
                    fmt_micros(scaled),
                    format!("{:.1}x", scaled / us),
                ),
                None => (
                    format!("> {}", args.embree_rays.last().unwrap()),
                    "-".to_string(),
                    "-".to_string(),
                ),
            };
        println!(
            "| {} | {} | {e:.4} | {} | {rays} | {embree_us} | {speedup} |",
            r.label,
            r.faces,
            fmt_micros(us)
        );
    }

    // The images.
    if let Some((w, h)) = args.image {
        println!();
        let rt = common::scene::rt_scene(desc)?;
        let camera = Camera::framing(desc, w as f32 / h as f32);
        let pixels = image::primary_points(&rt, &camera, w, h);
        let hit: Vec<ShadingPoint> = pixels.iter().flatten().copied().collect();
        let want = reference(
            args,
            &embree,
            scene_key,
            &hit,
            args.image_rays,
            IMAGE_SEED,
            "image",
        );
        let got = igloo_ao(&igloo, &default_layout, &hit, &default_opts)?;
        let e = class_errors(&hit, &got.values, &want);
        let spread = |v: &[f32]| {
            let mut it = v.iter();
            pixels
                .iter()
                .map(|p| p.map(|_| *it.next().unwrap()))
                .collect::<Vec<Option<f32>>>()
        };
        let (a, b) = (spread(&got.values), spread(&want));
        let (pa, pb) = (image::ao_panel(&a), image::ao_panel(&b));
        let pd = image::difference_panel(&a, &b, DIFFERENCE_SCALE);
        image::write_png(&args.out.join("igloo.png"), w, h, &pa)?;
        image::write_png(&args.out.join("reference.png"), w, h, &pb)?;
        image::write_png(&args.out.join("difference.png"), w, h, &pd)?;
        // Structure that a mean hides: the surfaces' bias, the error of 8x8 tiles (where the
        // reference's noise averages away) and a heatmap at a finer scale.
        let surface: Vec<bool> = pixels
            .iter()
            .map(|p| p.is_some_and(|p| p.kind == PointKind::Surface))
            .collect();
        let blocks = image::block_error(w, h, 8, &a, &b, &surface, args.image_rays);
        let fine = image::difference_panel(&a, &b, FINE_DIFFERENCE_SCALE);
        image::write_png(&args.out.join("difference_fine.png"), w, h, &fine)?;
        println!(
            "image surfaces: bias {:+.4}; 8x8 tiles ({}): mean |tile error| {:.4}, the reference's noise alone {:.4}; difference_fine.png at ±{FINE_DIFFERENCE_SCALE}",
            e[0].bias, blocks.tiles, blocks.error, blocks.noise
        );
        let (tw, all) = image::side_by_side(w, h, &[&pa, &pb, &pd]);
        image::write_png(&args.out.join("side_by_side.png"), tw, h, &all)?;
        println!(
            "image {w}x{h} ({} surface, {} strand pixels), igloo default vs reference: surface mean abs {:.4} (p99 {:.4}), strand {:.4} (p99 {:.4}); written to {}/{{igloo,reference,difference,side_by_side}}.png (difference: igloo - reference, full scale ±{DIFFERENCE_SCALE})",
            e[0].count,
            e[1].count,
            e[0].mean_abs,
            e[0].p99,
            e[1].mean_abs,
            e[1].p99,
            args.out.display()
        );
    }
    eprintln!("accuracy: done in {:.1} s", start.elapsed().as_secs_f32());
    Ok(())
}

/// Everything `main` does, with the program's output written to `out` (the report itself
/// goes to stdout) and its error line to `err`; returns the exit status: 0 done, 1 an input
/// error, 2 a usage error.
fn main_with(arguments: Vec<String>, out: &mut dyn Write, err: &mut dyn Write) -> u8 {
    let command = parse_args(arguments);
    args::main_with("accuracy", command, help, run_with_threads, out, err)
}

/// The worker threads `--threads` asks for, then [`run`].
fn run_with_threads(a: Box<Args>) -> Result<(), Error> {
    if let Some(n) = a.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .map_err(|e| args::input(format!("cannot start the worker threads: {e}")))?;
    }
    run(&a).map_err(args::input)
}

fn main() -> ExitCode {
    args::main("accuracy", main_with)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(args: &[&str]) -> Result<Command<Box<Args>>, Error> {
        parse_args(args.iter().map(|s| s.to_string()))
    }

    #[test]
    fn parses_flags_and_rejects_bad_values() {
        let Ok(Command::Run(a)) = parse(&[
            "--points=100",
            "--faces",
            "64,256",
            "--image",
            "off",
            "--near",
            "256",
        ]) else {
            panic!("should parse");
        };
        assert_eq!(
            (a.points, a.faces.clone(), a.image, a.near),
            (100, vec![64, 256], None, 256)
        );
        for bad in [
            &["--points", "0"][..],
            &["--points", "x"],
            &["--reference-rays", "-1"],
            &["--faces", "64,,256"],
            &["--faces", "70000"],
            &["--variants", "fast"],
            &["--image", "160"],
            &["--image", "0x10"],
            &["--hair-opacity", "2"],
            &["--threads", "0"],
            &["--near", "0"],
            &["--points"],
            &["--bogus"],
            &["--scene", ""],
            &["--fine-cones", "on"],
            &["--image", "off", "--image-rays", "64"],
        ] {
            match parse(bad) {
                Err(e) => assert_eq!(e.status(), 2, "{bad:?}: {e:?}"),
                Ok(c) => panic!("{bad:?} must be refused, got {c:?}"),
            }
        }
    }

    /// The render host's conventions: one line, `accuracy: SUBJECT: what is wrong`, status 2
    /// for the command line, 1 for an input; `--help` and `--version` exit 0.
    #[test]
    fn errors_are_one_line_with_the_status_of_their_kind() {
        let run = |args: &[&str]| {
            let (mut out, mut err) = (Vec::new(), Vec::new());
            let status = main_with(
                args.iter().map(|s| s.to_string()).collect(),
                &mut out,
                &mut err,
            );
            let text = |b: Vec<u8>| String::from_utf8(b).unwrap();
            (status, text(out), text(err))
        };
        let missing =
            std::env::temp_dir().join(format!("igloo-missing-{}.hair", std::process::id()));
        let missing = missing.display().to_string();
        for (args, status, want) in [
            (
                vec!["--faces", "64,x"],
                2,
                "accuracy: --faces: expected a whole number from 1 to 65536, got \"x\"\n"
                    .to_string(),
            ),
            (
                vec!["--variants", "fast"],
                2,
                "accuracy: --variants: expected exact, paper, far-field, density, subsample or \
                 distance, got \"fast\"\n"
                    .to_string(),
            ),
            (
                vec!["--image", "160"],
                2,
                "accuracy: --image: expected WIDTHxHEIGHT (160x108, say), each side 1 to 4096, \
                 or off, got \"160\"\n"
                    .to_string(),
            ),
            (
                vec!["--point", "9"],
                2,
                "accuracy: --point: unknown option; did you mean --points?\n".to_string(),
            ),
            (
                vec!["--scene", &missing, "--image", "off", "--cache", "off"],
                1,
                format!(
                    "accuracy: {missing}: No such file or directory (--scene takes a scene file \
                     or builtin, builtin-small, curly or fur)\n"
                ),
            ),
        ] {
            let (got, _, stderr) = run(&args);
            assert_eq!((got, stderr.as_str()), (status, want.as_str()), "{args:?}");
        }
        let version = format!("accuracy (igloo {})\n", env!("CARGO_PKG_VERSION"));
        assert_eq!(run(&["-V"]), (0, version, String::new()));
        assert_eq!(run(&["--help"]), (0, help(), String::new()));
    }

    #[test]
    fn help_shows_the_defaults_and_ranges_the_parser_has() {
        args::check_help(
            GROUPS,
            &help(),
            parse,
            |_| vec![],
            |flag| match flag {
                "--hair-opacity" => "0.5",
                "--threads" => "2",
                other => panic!("{other}: no sample value"),
            },
        );
    }

    #[test]
    fn crossing_interpolates_in_log_log() {
        let rays = [16, 32, 64];
        let err = [0.04, 0.02, 0.01];
        assert_eq!(crossing(&rays, &err, 0.05), Some((0, 16.0)));
        let (k, r) = crossing(&rays, &err, 0.02 * 0.5f32.sqrt()).unwrap();
        assert_eq!(k, 2);
        assert!((r - 32.0 * 2f64.sqrt()).abs() < 0.5, "{r}");
        assert_eq!(crossing(&rays, &err, 0.001), None);
    }
}
