//! Render host: a hair scene (built-in or loaded) under indirect light, shaded with igloo.
//!
//! Primary rays are traced with the pure-Rust BVH ray tracer in [`trace`]; every surface or
//! strand point they reach gets igloo's per-face visibility, the light arriving in each face,
//! and its material's response: no shadow rays, so no sampling noise. Semi-transparent strands
//! are composited front to back. `--estimator embree` replaces igloo by Monte Carlo rays traced
//! with Embree at the same primary hits (the reference; needs the `embree` feature).
//!
//! ```text
//! cargo run --release --example render -- [--scene PATH] [--lighting ao|sky|area|...]
//!     [--width W] [--height H] [--spp N] [--out PATH.png|.exr]...
//! ```
//!
//! `render --help` lists the options by topic. A command line it cannot run stops it with one
//! line on stderr and exit status 2; an input it cannot use (a missing or corrupt file, a
//! format or estimator this build was compiled without), with one line and status 1.

#[path = "../common/mod.rs"]
mod common;
mod output;
mod setup;
mod trace;

use common::args::{self, input, usage, Command, Error, Flag, Group, HELP, VERSION};
use common::camera::Camera;
use common::scene::SceneChoice;
use common::{DENSITY_BEYOND, DENSITY_RESOLUTION, FACES, NEAR_SEGMENTS};
use glam::Vec3;
use igloo::io::SceneDescription;
use igloo::lighting::Lighting;
use igloo::shading::{light_through_hair, Fiber, KajiyaKay, Material};
use igloo::{
    Cache, CacheOptions, CacheScratch, CacheStats, Layout, LayoutParams, Options, PointKind,
    Quality, Scene, ShadingPoint, StrandSample, SurfaceSample, Workspace, WorldFace,
};
use rayon::prelude::*;
use setup::{LightingChoice, ShadingData};
use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use trace::{Hit, RtScene, RtSegment};

/// What `--help` says before the options.
const ABOUT: &str = "\
render: a hair scene under indirect light, shaded with igloo's noise-free visibility

usage: render [OPTIONS]
   or: cargo run --release [--features usd,embree] --example render -- [OPTIONS]

An option takes its value as `--flag VALUE` or `--flag=VALUE`; given twice, the last one
counts, except --out, which adds an image. Exit status: 0 done, 1 an input that cannot be used
(a file, a feature this build lacks), 2 a command line that cannot be run.
";

/// The options, by topic, as `--help` lists them; `parse_args` knows no others.
const GROUPS: &[Group] = &[
    Group {
        title: "Scene",
        flags: &[Flag::new(
            "--scene",
            "S",
            "a scene file: .hair, .obj, .gltf, .glb, .usd, .usda, .usdc or .usdz (USD with \
             --features usd); or a built-in scene: builtin (10,000 strands x 32 segments on a \
             sphere over a ground), builtin-small (2,000 x 16), curly (3,000 coiled opaque \
             strands x 16) or fur (100,000 x 4)",
        )
        .default("builtin")],
    },
    Group {
        title: "Camera & image",
        flags: &[
            Flag::new("--camera", "NAME", "the scene file's camera of this name")
                .default_is("the file's first, else one framing the hair"),
            Flag::new("--width", "W", "image width in pixels, 1 to 16384").default("720"),
            Flag::new("--height", "H", "image height in pixels, 1 to 16384").default("486"),
            Flag::new(
                "--spp",
                "N",
                "primary samples per pixel, 1 to 4096, stratified (1: the pixel centre)",
            )
            .default("1"),
            Flag::new(
                "--cache",
                "on|off",
                "share lit visibility between samples: records a few pixels apart along \
                 each strand and on each surface, computed once and read by every sample \
                 near them (off: every sample runs its own igloo query)",
            )
            .default_is("on with --spp above 1"),
            Flag::new(
                "--cache-strands",
                "S",
                "where strand samples read records: along (records along each strand), lattice \
                 (a world-space lattice shared by every strand near it: several times faster on \
                 fur and sparse hair at a few pixels a strand, wrong at the surface of dense \
                 hair) or mixed (the lattice, and along the strand where the lattice's records \
                 around a sample differ by more than 0.3)",
            )
            .default("along"),
            Flag::new(
                "--cache-memory",
                "MIB",
                "the cache's memory budget in MiB, 1 to 1048576: past it, records are \
                 computed for the sample that needs them and not kept (slower, the same image)",
            )
            .default("1024"),
        ],
    },
    Group {
        title: "Lighting",
        flags: &[Flag::new(
            "--lighting",
            "L",
            "ao (a white environment of radiance 1, white surfaces and hair), sky (a gradient, \
             brightest straight up), area (one white rectangle light), rgb-area (a red, a green \
             and a blue one), env=PATH (a lat-long .exr or .hdr map) or scene (the scene file's \
             own lights)",
        )
        .default("ao")],
    },
    Group {
        title: "Materials",
        flags: &[
            Flag::new("--hair-model", "M", "fiber (d'Eon/Chiang) or kajiya-kay").default("fiber"),
            Flag::new(
                "--multiple-scattering",
                "on|off",
                "the fiber receives the light other fibers scatter to it (dual scattering)",
            )
            .default("on"),
            Flag::new(
                "--hair-opacity",
                "A",
                "strand opacity from 0 to 1 where the scene gives none",
            )
            .default_is("the scene's; the built-in ball's 0.35"),
            Flag::new(
                "--hair-melanin",
                "E[,P]",
                "the fiber's pigment where the scene gives the hair no colour: eumelanin and \
                 pheomelanin concentrations, 0 to 50 (pbrt-v4's; eumelanin 0.3 is blond, 1.3 \
                 dark brown, 8 black; pheomelanin reddens)",
            )
            .default("0.5,0"),
        ],
    },
    Group {
        title: "Visibility / quality",
        flags: &[
            Flag::new(
                "--quality",
                "Q",
                "preview (64 faces: about half the time, about twice the error), default (256: \
                 the best speed-up over Monte Carlo at equal error) or final (1,024: less \
                 error, about 3x the time); sets --faces",
            )
            .default("default"),
            Flag::new("--faces", "F", "igloo faces per hemisphere, 1 to 65536").default("256"),
            Flag::new(
                "--density",
                "R",
                "far field from a density grid beyond distance R, or off to project every \
                 segment; R is in the built-in ball's units (another scene is scaled as if its \
                 hair had the ball's radius, 1.8)",
            )
            .default("0.1"),
            Flag::new(
                "--near",
                "N",
                "with --density: at most N segments projected one by one per point, 1 to \
                 1048576, or off; in denser hair the density far field starts nearer",
            )
            .default("64"),
            Flag::new(
                "--far-field",
                "K",
                "with --density off: far field from BVH clusters smaller than K faces, or off",
            )
            .default("off"),
            Flag::new(
                "--subdivision",
                "N",
                "measure coverage on every face cut N x N, 1 to 4 (1: off): finer strand \
                 coverage at the lighting and shading cost of --faces",
            )
            .default("1"),
            Flag::new(
                "--fine-cones",
                "on|off",
                "with --subdivision 2 or more and --density: one far-field cone per sub-face \
                 (helps clumped hair over a ground, at several times the far field's cost)",
            )
            .default("off"),
            Flag::new(
                "--cone-split",
                "GAP|off",
                "with --density: trace a far-field cone that may hide an edge (a lock's, a \
                 coat's silhouette) again as narrower cones, where its spread of depths raises \
                 its transmittance by more than GAP (0 to 1) or it bends against its \
                 neighbours' by 60 times that",
            )
            .default("0.01"),
        ],
    },
    Group {
        title: "Estimator & reference",
        flags: &[
            Flag::new(
                "--estimator",
                "E",
                "igloo, or embree: a Monte Carlo reference traced with Embree at the same \
                 primary hits (needs --features embree)",
            )
            .default("igloo"),
            Flag::new(
                "--rays",
                "N",
                "with --estimator embree: rays per shading point, 1 to 1048576",
            )
            .default("256"),
            Flag::new(
                "--rays-seed",
                "N",
                "with --estimator embree: which of its independent sequences of rays to \
                 trace, 0 to 4294967295 (images with other seeds have independent noise)",
            )
            .default("0"),
            Flag::new(
                "--bounces",
                "N",
                "with --estimator embree: each ray a path that scatters off strands and \
                 surfaces up to N times (0: light scattered once, as igloo computes it), \
                 0 to 64",
            )
            .default("0"),
        ],
    },
    Group {
        title: "Output",
        flags: &[Flag::new(
            "--out",
            "PATH",
            "an image to write: .png (sRGB, 8 bit) or .exr (linear float RGBA); give it again \
             for more",
        )
        .default("igloo.png")],
    },
    Group {
        title: "Other",
        flags: &[
            Flag::new("--threads", "N", "worker threads, 1 to 4096").default_is("all cores"),
            HELP,
            VERSION,
        ],
    },
];

/// The whole of `--help`.
fn help() -> String {
    format!("{ABOUT}\n{}", args::help_text(GROUPS))
}

/// Largest accepted image side; keeps pixel indices in `u32` and memory bounded.
const MAX_SIDE: u32 = 16_384;
/// Largest accepted sample count per pixel.
const MAX_SPP: u32 = 4_096;
/// Largest accepted Monte Carlo ray count per shading point.
const MAX_RAYS: u32 = 1 << 20;
/// Largest accepted thread count.
const MAX_THREADS: usize = 4_096;
/// Most strands composited along one primary ray before it looks only for what is behind.
const MAX_LAYERS: usize = 8;
/// Transmittance below which compositing stops.
const MIN_TRANSMITTANCE: f32 = 0.01;
/// Seed of the per-pixel sample pattern.
const PIXEL_SEED: u32 = 0x1e1_0000;

/// Which estimator shades the points.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Estimator {
    Igloo,
    Embree,
}

/// Command-line settings.
#[derive(Clone, Debug, PartialEq)]
struct Args {
    scene: SceneChoice,
    camera: Option<String>,
    width: u32,
    height: u32,
    spp: u32,
    cache: Option<bool>,
    cache_strands: f32,
    cache_memory: u32,
    lighting: LightingChoice,
    hair_opacity: Option<f32>,
    hair_melanin: (f32, f32),
    kajiya_kay: bool,
    multiple_scattering: bool,
    estimator: Estimator,
    rays: u32,
    rays_seed: u32,
    bounces: u32,
    faces: u32,
    far_field: Option<f32>,
    density: Option<f32>,
    near: Option<u32>,
    subdivision: u32,
    fine_cones: bool,
    cone_split: Option<f32>,
    threads: Option<usize>,
    outs: Vec<PathBuf>,
}

impl Default for Args {
    fn default() -> Self {
        Args {
            scene: SceneChoice::Builtin,
            camera: None,
            width: 720,
            height: 486,
            spp: 1,
            cache: None,
            cache_strands: 0.0,
            cache_memory: 1024,
            lighting: LightingChoice::Ao,
            hair_opacity: None,
            hair_melanin: (setup::HAIR_EUMELANIN, 0.0),
            kajiya_kay: false,
            multiple_scattering: true,
            estimator: Estimator::Igloo,
            rays: 256,
            rays_seed: 0,
            bounces: 0,
            faces: FACES,
            far_field: None,
            density: Some(DENSITY_BEYOND),
            near: Some(NEAR_SEGMENTS),
            subdivision: 1,
            fine_cones: false,
            cone_split: Options::default().cone_split,
            threads: None,
            outs: Vec::new(),
        }
    }
}

/// `--hair-melanin`: `E` or `E,P`, each from 0 to 50.
fn melanin(flag: &str, value: &str) -> Result<(f32, f32), Error> {
    let bad = || args::bad_value(flag, "E or E,P, each from 0 to 50", value);
    let concentration = |v: &str| args::number(flag, v, 0.0, 50.0).map_err(|_| bad());
    match args::list(value, concentration)?[..] {
        [e] => Ok((e, 0.0)),
        [e, p] => Ok((e, p)),
        _ => Err(bad()),
    }
}

/// The fiber of hair of colour `color`: of pigment `melanin` (eumelanin, pheomelanin) where
/// the scene gives the hair no colour ([`setup::HAIR_COLOR`]), else of that colour.
fn hair_fiber(color: Vec3, (eumelanin, pheomelanin): (f32, f32)) -> Result<Fiber, igloo::Error> {
    if color == setup::HAIR_COLOR {
        Fiber::from_melanin(eumelanin, pheomelanin)
    } else {
        Fiber::from_color(color)
    }
}

/// Parse the arguments after the program name (`args::split`: `--flag value` or
/// `--flag=value`). A repeated option takes its last value, except `--out`, which adds an
/// output. Refused with a usage error: a bad value, or an option that the others leave
/// without effect (`--rays` without `--estimator embree`, `--far-field` while the density far
/// field replaces it, `--near`, `--cone-split` or `--fine-cones on` without it, `--fine-cones
/// on` without `--subdivision`).
fn parse_args(arguments: impl IntoIterator<Item = String>) -> Result<Command<Box<Args>>, Error> {
    let options = match args::split("render", GROUPS, arguments)? {
        Command::Run(options) => options,
        Command::Help => return Ok(Command::Help),
        Command::Version => return Ok(Command::Version),
    };
    let mut a = Args::default();
    let mut given = Vec::new();
    for (flag, value) in options {
        let v = value.as_str();
        match flag {
            "--scene" => a.scene = SceneChoice::parse(flag, v)?,
            "--camera" if v.is_empty() => return Err(args::bad_value(flag, "a camera's name", v)),
            "--camera" => a.camera = Some(value),
            "--width" => a.width = args::whole(flag, v, 1, MAX_SIDE)?,
            "--height" => a.height = args::whole(flag, v, 1, MAX_SIDE)?,
            "--spp" => a.spp = args::whole(flag, v, 1, MAX_SPP)?,
            "--cache" => a.cache = Some(args::on_off(flag, v)?),
            "--cache-memory" => a.cache_memory = args::whole(flag, v, 1, 1 << 20)?,
            "--cache-strands" => {
                a.cache_strands = args::one_of(
                    flag,
                    v,
                    &[("along", 0.0), ("lattice", f32::INFINITY), ("mixed", 0.3)],
                )?
            }
            "--lighting" => a.lighting = LightingChoice::parse(flag, v)?,
            "--hair-opacity" => a.hair_opacity = Some(args::number(flag, v, 0.0, 1.0)?),
            "--hair-melanin" => a.hair_melanin = melanin(flag, v)?,
            "--multiple-scattering" => a.multiple_scattering = args::on_off(flag, v)?,
            "--hair-model" => {
                a.kajiya_kay = args::one_of(
                    flag,
                    v,
                    &[("fiber", false), ("kajiya-kay", true), ("kk", true)],
                )?
            }
            "--estimator" => {
                a.estimator = args::one_of(
                    flag,
                    v,
                    &[("igloo", Estimator::Igloo), ("embree", Estimator::Embree)],
                )?
            }
            "--rays" => a.rays = args::whole(flag, v, 1, MAX_RAYS)?,
            "--rays-seed" => a.rays_seed = args::whole(flag, v, 0, u32::MAX)?,
            "--bounces" => a.bounces = args::whole(flag, v, 0, 64)?,
            "--quality" => {
                a.faces = args::one_of(
                    flag,
                    v,
                    &[
                        ("preview", Quality::Preview.faces()),
                        ("default", Quality::Default.faces()),
                        ("final", Quality::Final.faces()),
                    ],
                )?
            }
            "--faces" => a.faces = args::whole(flag, v, 1, igloo::MAX_FACES)?,
            "--density" => a.density = args::positive_or_off(flag, v)?,
            "--near" => a.near = args::whole_or_off(flag, v, 1, common::MAX_NEAR_SEGMENTS)?,
            "--far-field" => a.far_field = args::positive_or_off(flag, v)?,
            "--subdivision" => a.subdivision = args::whole(flag, v, 1, igloo::MAX_SUBDIVISION)?,
            "--fine-cones" => a.fine_cones = args::on_off(flag, v)?,
            "--cone-split" => a.cone_split = args::number_or_off(flag, v, 0.0, 1.0)?,
            "--threads" => a.threads = Some(args::whole(flag, v, 1, MAX_THREADS)?),
            "--out" => a.outs.push(output::parse_out(flag, v)?),
            _ => unreachable!("{flag} is in GROUPS but not parsed"),
        }
        given.push(flag);
    }
    if a.outs.is_empty() {
        a.outs.push(PathBuf::from("igloo.png"));
    }
    if given.contains(&"--quality") && given.contains(&"--faces") {
        return Err(usage(
            "--quality: sets --faces, which is given too; give one of them",
        ));
    }
    let density_off = "applies only to the density far field, which --density off turns off";
    if given.contains(&"--rays") && a.estimator != Estimator::Embree {
        return Err(usage("--rays: applies only with --estimator embree"));
    }
    if given.contains(&"--rays-seed") && a.estimator != Estimator::Embree {
        return Err(usage("--rays-seed: applies only with --estimator embree"));
    }
    if given.contains(&"--bounces") && a.estimator != Estimator::Embree {
        return Err(usage("--bounces: applies only with --estimator embree"));
    }
    if a.bounces > 0 && a.lighting == LightingChoice::Ao {
        return Err(usage(
            "--bounces: ambient occlusion has no scattering; light the scene otherwise",
        ));
    }
    if a.far_field.is_some() && a.density.is_some() {
        return Err(usage(
            "--far-field: applies only with --density off (the density far field replaces it)",
        ));
    }
    if given.contains(&"--near") && a.near.is_some() && a.density.is_none() {
        return Err(usage(format!("--near: {density_off}")));
    }
    if given.contains(&"--cone-split") && a.cone_split.is_some() && a.density.is_none() {
        return Err(usage(format!("--cone-split: {density_off}")));
    }
    if a.cache == Some(true) && a.estimator == Estimator::Embree {
        return Err(usage(
            "--cache on: applies only with --estimator igloo (Embree traces every sample)",
        ));
    }
    let cached = a.estimator == Estimator::Igloo && a.cache.unwrap_or(a.spp > 1);
    for flag in ["--cache-memory", "--cache-strands"] {
        if given.contains(&flag) && !cached {
            return Err(usage(format!(
                "{flag}: applies only with the cache (--spp above 1 or --cache on, and \
                 --estimator igloo)"
            )));
        }
    }
    if a.fine_cones && a.subdivision == 1 {
        return Err(usage(
            "--fine-cones on: applies only with --subdivision 2 or more",
        ));
    }
    if a.fine_cones && a.density.is_none() {
        return Err(usage(format!("--fine-cones on: {density_off}")));
    }
    Ok(Command::Run(Box::new(a)))
}

/// Cache records lie this many pixel footprints apart (at most; the cache rounds the spacing
/// down to a power of two), along strands and on surfaces. On the built-in scene at 180x122
/// and 16 spp, against converged Embree images: under AO mean error 0.0015 per pixel in 8.8 s,
/// against 0.0012 for a query per sample in 48 s; under the area light 0.0055 in 13.1 s
/// against 0.0052 in 55 s. On the strand lattice 2 footprints gave 0.0015 in 2.3x the time of
/// 4, 6 the error of 4; 8 footprints on surfaces gave 0.0018. At 120x90, 16 spp, along the
/// strands and blending where records differ: 2 footprints gave the built-in ball under AO
/// 0.0014 against 0.0015 at 4 (a query per sample 0.00125), in 1.4 times the time under the
/// area light and, at 720x486, 1.8 times the memory.
const CACHE_SPACING_PIXELS: f32 = 4.0;

/// Under AO and Kajiya-Kay hair a strand sample blends the two records it lies between where
/// they differ by more than this ([`CacheOptions::strand_blend`]), and reads records of half
/// the spacing where they differ by more than `STRAND_REFINE`
/// ([`CacheOptions::strand_refine`]).
const STRAND_BLEND: f32 = 0.05;
const STRAND_REFINE: f32 = 0.4;

/// Everything a render thread reads.
struct Renderer {
    rt: RtScene,
    scene: Arc<Scene>,
    layout: Layout,
    opts: Options,
    lighting: Lighting,
    shading: ShadingData,
    camera: Camera,
    ao: bool,
    /// Whether rays that leave the scene see the environment (environment maps) rather than
    /// a transparent background.
    background: bool,
    kajiya_kay: bool,
    multiple_scattering: bool,
    /// The fiber's eumelanin and pheomelanin where the scene gives the hair no colour.
    hair_melanin: (f32, f32),
    /// What the hair's fibers pass on forward to the surfaces under them, with
    /// `multiple_scattering` ([`Fiber::mean_albedos`]); none under AO or Kajiya-Kay hair.
    hair_forward: Option<Vec3>,
    #[cfg(feature = "embree")]
    embree: Option<reference::Reference>,
    width: u32,
    height: u32,
    spp: u32,
    /// With these options, samples read a [`Cache`] rather than query the igloo each.
    cache: Option<CacheOptions>,
    /// The angle a pixel subtends at the eye: a cache record's spacing is the pixel's
    /// footprint at the record's distance.
    pixel_angle: f32,
}

/// Thread time spent in visibility, in shading and in cache lookups (which include the
/// records' visibility and light), summed over threads.
#[derive(Default)]
struct Counters {
    visibility_ns: AtomicU64,
    shading_ns: AtomicU64,
    cache_ns: AtomicU64,
}

/// A rendered image: premultiplied linear RGBA, row 0 at the top; the number of points shaded;
/// with the cache, what it held at the end.
struct Rendered {
    rgba: Vec<[f32; 4]>,
    shaded: u64,
    cache: Option<CacheStats>,
}

/// Per-thread scratch: igloo's workspace and per-face buffers, and the time spent.
struct ThreadState {
    ws: Workspace,
    vis: Vec<f32>,
    faces: Vec<WorldFace>,
    incident: Vec<Vec3>,
    cache: CacheScratch,
    visibility_ns: u64,
    shading_ns: u64,
    cache_ns: u64,
}

impl Renderer {
    /// Build both scenes (igloo's for visibility, the ray tracer's for primary rays) from the
    /// same strands and triangles.
    fn new(
        args: &Args,
        desc: SceneDescription,
        layout: Layout,
        lighting: Lighting,
    ) -> Result<Renderer, String> {
        let aspect = args.width as f32 / args.height as f32;
        let camera = Camera::choose(&desc, args.camera.as_deref(), aspect)?;
        let pixel_angle = camera.pixel_angle(args.width);
        let shading = ShadingData::new(&desc);
        let rt = common::scene::rt_scene(&desc)?;
        let triangles = desc.triangles();
        // Density grid distances scale with the hair: the built-in ball has radius ~1.8.
        let (_, radius) = common::scene::subject_bounds(&desc);
        let unit = if args.scene != SceneChoice::Builtin {
            radius / 1.8
        } else {
            1.0
        };
        #[cfg(feature = "embree")]
        let embree = match args.estimator {
            Estimator::Embree => Some(reference::Reference::new(
                &desc,
                args.rays,
                args.rays_seed,
                args.bounces,
            )?),
            Estimator::Igloo => None,
        };
        let mut scene = Scene::new(desc.strands, triangles).map_err(|e| e.to_string())?;
        if args.density.is_some() {
            scene = scene.with_density(DENSITY_RESOLUTION);
        }
        // Under AO and Kajiya-Kay hair the cache's error is mostly its records' spacing along
        // strands, and shading a sample is cheap: there strand samples blend their two records
        // and refine where records differ. The fiber gained nothing from either (under the
        // area light its error is the igloo's own), and blending, which shades a sample twice,
        // took 720x486 at 16 spp from 68 s to 97 s.
        let spacing_bound = args.lighting == LightingChoice::Ao || args.kajiya_kay;
        // The hair's fiber for the light it passes on to surfaces: that of its mean colour.
        let hair_forward = (args.multiple_scattering
            && !args.kajiya_kay
            && args.lighting != LightingChoice::Ao
            && !shading.seg_colors.is_empty())
        .then(|| {
            let color = if shading.seg_colors.iter().all(|&c| c == setup::HAIR_COLOR) {
                setup::HAIR_COLOR
            } else {
                let sum: Vec3 = shading.seg_colors.iter().sum();
                sum / shading.seg_colors.len() as f32
            };
            hair_fiber(color, args.hair_melanin).map_or(Vec3::ZERO, |f| f.mean_albedos().0)
        });
        let opts = Options {
            far_field: args.far_field,
            density_beyond: args.density.map(|d| d * unit),
            near_segments: args.near.filter(|_| args.density.is_some()),
            subdivision: args.subdivision,
            fine_cones: args.fine_cones,
            cone_split: args.cone_split,
            ..Default::default()
        };
        Ok(Renderer {
            rt,
            scene: Arc::new(scene),
            layout,
            opts,
            lighting,
            shading,
            camera,
            ao: args.lighting == LightingChoice::Ao,
            background: matches!(args.lighting, LightingChoice::Env(_)),
            kajiya_kay: args.kajiya_kay,
            multiple_scattering: args.multiple_scattering,
            hair_melanin: args.hair_melanin,
            hair_forward,
            #[cfg(feature = "embree")]
            embree,
            width: args.width,
            height: args.height,
            spp: args.spp,
            cache: (args.estimator == Estimator::Igloo && args.cache.unwrap_or(args.spp > 1))
                .then_some(CacheOptions {
                    max_bytes: (args.cache_memory as usize) << 20,
                    strand_contrast: args.cache_strands,
                    hair_forward: hair_forward.unwrap_or(Vec3::ZERO),
                    // Only a fiber's light between fibers needs the visibility apart.
                    keep_visibility: hair_forward.is_some(),
                    strand_blend: if spacing_bound {
                        STRAND_BLEND
                    } else {
                        f32::INFINITY
                    },
                    strand_refine: if spacing_bound {
                        STRAND_REFINE
                    } else {
                        f32::INFINITY
                    },
                    ..CacheOptions::default()
                }),
            pixel_angle,
        })
    }

    fn thread_state(&self) -> ThreadState {
        let n = 2 * self.layout.face_count();
        ThreadState {
            ws: Workspace::default(),
            vis: vec![0.0; n],
            faces: Vec::with_capacity(n),
            incident: vec![Vec3::ZERO; n],
            cache: CacheScratch::default(),
            visibility_ns: 0,
            shading_ns: 0,
            cache_ns: 0,
        }
    }

    /// The hair material of a segment of colour `color`.
    fn hair_material(&self, color: Vec3) -> Material {
        if self.ao {
            Material::KajiyaKay(
                KajiyaKay::new(Vec3::ONE, Vec3::ZERO, 1.0).expect("valid constants"),
            )
        } else if self.kajiya_kay {
            Material::KajiyaKay(
                KajiyaKay::new(color, Vec3::splat(0.25), 60.0).expect("valid constants"),
            )
        } else {
            let mut fiber =
                hair_fiber(color, self.hair_melanin).expect("finite colours, melanin parsed");
            fiber.multiple_scattering = self.multiple_scattering;
            Material::Fiber(fiber)
        }
    }

    /// Radiance toward `wo` from one point.
    fn shade(
        &self,
        point: ShadingPoint,
        wo: Vec3,
        material: &Material,
        st: &mut ThreadState,
    ) -> Result<Vec3, String> {
        #[cfg(feature = "embree")]
        if let Some(reference) = &self.embree {
            let colors = &self.shading;
            let hair = |s: u32| {
                let color = colors.seg_colors.get(s as usize);
                self.hair_material(color.copied().unwrap_or(setup::HAIR_COLOR))
            };
            let albedo = |t: u32| {
                colors
                    .tri_colors
                    .get(t as usize)
                    .copied()
                    .unwrap_or(Vec3::ONE)
            };
            let scatterers = reference::Scatterers {
                hair: &hair,
                albedo: &albedo,
            };
            return Ok(reference.shade(point, wo, material, &self.lighting, &scatterers));
        }
        let t0 = Instant::now();
        self.scene
            .visibility(&self.layout, point, &self.opts, &mut st.ws, &mut st.vis)
            .map_err(|e| e.to_string())?;
        let t1 = Instant::now();
        igloo::face_directions_into(&self.layout, point, &self.opts, &mut st.faces);
        self.lighting
            .incident(&self.layout, point, &self.opts, &mut st.incident)
            .map_err(|e| e.to_string())?;
        let n = st.faces.len();
        if let (Some(forward), PointKind::Surface) = (self.hair_forward, point.kind) {
            light_through_hair(&mut st.vis[..n], &mut st.incident[..n], forward);
        }
        let l = material.shade(point.axis, wo, &st.faces, &st.vis[..n], &st.incident[..n]);
        st.visibility_ns += (t1 - t0).as_nanos() as u64;
        st.shading_ns += t1.elapsed().as_nanos() as u64;
        Ok(l)
    }

    /// Shade the triangle hit at distance `t` along `dir`.
    fn shade_triangle(
        &self,
        index: usize,
        t: f32,
        dir: Vec3,
        st: &mut ThreadState,
        cache: Option<&Cache>,
    ) -> Result<Vec3, String> {
        let v = self.rt.triangles[index].v;
        let p = self.camera.eye + dir * t;
        // Barycentric shading normal, on the side the ray sees.
        let geometric = (v[1] - v[0]).cross(v[2] - v[0]);
        let area2 = geometric.length_squared().max(1e-30);
        let b1 = (p - v[0]).cross(v[2] - v[0]).dot(geometric) / area2;
        let b2 = (v[1] - v[0]).cross(p - v[0]).dot(geometric) / area2;
        let [n0, n1, n2] = self.shading.tri_normals[index];
        let mut n =
            (n0 * (1.0 - b1 - b2) + n1 * b1 + n2 * b2).normalize_or(geometric.normalize_or(-dir));
        let mut g = geometric.normalize_or(-dir);
        if g.dot(dir) > 0.0 {
            g = -g;
        }
        if n.dot(g) < 0.0 {
            n = -n;
        }
        let p = p + g * (1e-4 * (1.0 + p.length()));
        let albedo = if self.ao {
            Vec3::ONE
        } else {
            self.shading.tri_colors[index]
        };
        if let Some(cache) = cache {
            let t0 = Instant::now();
            let sample = SurfaceSample {
                triangle: index as u64,
                corners: v,
                point: p,
                normal: n,
                spacing: t * self.pixel_angle * CACHE_SPACING_PIXELS,
            };
            let e = cache
                .irradiance(&sample, &mut st.cache)
                .map_err(|e| e.to_string())?;
            st.cache_ns += t0.elapsed().as_nanos() as u64;
            return Ok(albedo * e / std::f32::consts::PI);
        }
        self.shade(
            ShadingPoint::surface(p, n),
            -dir,
            &Material::Lambert { albedo },
            st,
        )
    }

    /// Premultiplied colour and coverage seen along `dir`, with the number of points shaded.
    ///
    /// Strands are composited front to back: a strand of opacity `a` adds `T a L` and leaves
    /// `T (1 - a)`. Each strand counts once per ray (as in the ray tracer's transmittance), so
    /// the ray continues past it ignoring that strand's other segments. After `MAX_LAYERS`
    /// strands, or once `T < MIN_TRANSMITTANCE`, it only asks what is behind: an opaque
    /// triangle (coverage 1) or the background (colour 0, coverage `1 - T`).
    fn trace(
        &self,
        dir: Vec3,
        st: &mut ThreadState,
        cache: Option<&Cache>,
    ) -> Result<(Vec3, f32, u64), String> {
        let eye = self.camera.eye;
        let mut value = Vec3::ZERO;
        let mut transmittance = 1.0f32;
        let mut shaded = 0u64;
        let mut passed = [0u32; MAX_LAYERS];
        let mut layers = 0;
        let mut last_strand = Vec3::ZERO;
        let mut t_min = trace::T_MIN;
        while layers < MAX_LAYERS && transmittance >= MIN_TRANSMITTANCE {
            let hit =
                self.rt
                    .closest_hit_filtered(eye, dir, t_min, f32::INFINITY, |s: &RtSegment| {
                        !passed[..layers].contains(&s.strand)
                    });
            match hit {
                None if self.background => {
                    let env = self.lighting.radiance(eye, dir);
                    return Ok((value + transmittance * env, 1.0, shaded));
                }
                None => return Ok((value, 1.0 - transmittance, shaded)),
                Some((t, Hit::Triangle { index })) => {
                    value += transmittance * self.shade_triangle(index, t, dir, st, cache)?;
                    return Ok((value, 1.0, shaded + 1));
                }
                Some((t, Hit::Segment { index, u })) => {
                    let seg = self.rt.segments[index];
                    passed[layers] = seg.strand;
                    layers += 1;
                    t_min = t;
                    if seg.opacity <= 0.0 {
                        continue;
                    }
                    let material = self.hair_material(self.shading.seg_colors[index]);
                    last_strand = match cache {
                        Some(cache) => {
                            let t0 = Instant::now();
                            let sample = StrandSample {
                                segment: index as u32,
                                u,
                                spacing: t * self.pixel_angle * CACHE_SPACING_PIXELS,
                            };
                            let l = cache
                                .shade_strand(&sample, &material, -dir, &mut st.cache)
                                .map_err(|e| e.to_string())?;
                            st.cache_ns += t0.elapsed().as_nanos() as u64;
                            l
                        }
                        None => {
                            let axis = seg.p1 - seg.p0;
                            let point = ShadingPoint::strand(
                                seg.p0 + axis * u,
                                axis.normalize_or(Vec3::Y),
                                Some(seg.strand),
                            );
                            self.shade(point, -dir, &material, st)?
                        }
                    };
                    shaded += 1;
                    value += transmittance * seg.opacity * last_strand;
                    transmittance *= 1.0 - seg.opacity;
                }
            }
        }
        if transmittance <= 0.0 {
            return Ok((value, 1.0, shaded));
        }
        // Past the layer limit: only an opaque surface behind matters.
        match self
            .rt
            .closest_hit_filtered(eye, dir, t_min, f32::INFINITY, |_| false)
        {
            Some((t, Hit::Triangle { index })) => {
                // A residual under 1% is not worth a visibility query: give it the last strand's
                // shade.
                let behind = if transmittance >= MIN_TRANSMITTANCE {
                    shaded += 1;
                    self.shade_triangle(index, t, dir, st, cache)?
                } else {
                    last_strand
                };
                Ok((value + transmittance * behind, 1.0, shaded))
            }
            // Nothing (segments are filtered out): the background shows through.
            _ if self.background => Ok((
                value + transmittance * self.lighting.radiance(eye, dir),
                1.0,
                shaded,
            )),
            _ => Ok((value, 1.0 - transmittance, shaded)),
        }
    }

    /// The cache the samples read, if this render takes one.
    fn new_cache(&self) -> Result<Option<Cache>, String> {
        self.cache
            .map(|config| {
                Cache::new(
                    self.scene.clone(),
                    self.layout.clone(),
                    self.lighting.clone(),
                    self.opts,
                    config,
                )
            })
            .transpose()
            .map_err(|e| e.to_string())
    }

    /// Render the image on the current rayon pool. Rows are the unit of
    /// work: about as long as each other once rayon steals, and each thread keeps its own
    /// workspace across the rows it takes. The result does not depend on the number of threads
    /// (nor, with the cache, on which thread fills a record first: a record depends only on
    /// where it lies).
    fn render(
        &self,
        cache: Option<&Cache>,
        rows_done: &AtomicUsize,
        counters: &Counters,
    ) -> Result<Rendered, String> {
        let w = self.width as usize;
        let mut rgba = vec![[0f32; 4]; w * self.height as usize];
        let shaded = rgba
            .par_chunks_mut(w)
            .enumerate()
            .map_init(
                || self.thread_state(),
                |st, (y, row)| {
                    let (v0, s0, c0) = (st.visibility_ns, st.shading_ns, st.cache_ns);
                    let n = self.render_row(y as u32, row, st, cache);
                    counters
                        .visibility_ns
                        .fetch_add(st.visibility_ns - v0, Ordering::Relaxed);
                    counters
                        .shading_ns
                        .fetch_add(st.shading_ns - s0, Ordering::Relaxed);
                    counters
                        .cache_ns
                        .fetch_add(st.cache_ns - c0, Ordering::Relaxed);
                    rows_done.fetch_add(1, Ordering::Relaxed);
                    n
                },
            )
            .try_reduce(|| 0, |a, b| Ok(a + b))?;
        Ok(Rendered {
            rgba,
            shaded,
            cache: cache.map(Cache::stats),
        })
    }

    /// Render row `y` into `out` (premultiplied linear RGBA); returns the points shaded.
    fn render_row(
        &self,
        y: u32,
        out: &mut [[f32; 4]],
        st: &mut ThreadState,
        cache: Option<&Cache>,
    ) -> Result<u64, String> {
        let (w, h) = (self.width as f32, self.height as f32);
        let mut shaded = 0;
        for (x, px) in out.iter_mut().enumerate() {
            let pixel = y * self.width + x as u32;
            let (mut value, mut alpha) = (Vec3::ZERO, 0.0);
            for s in 0..self.spp {
                // One sample sits at the pixel centre; more are an Owen-scrambled Sobol set,
                // stratified within the pixel and fixed by the pixel index.
                let (jx, jy) = if self.spp == 1 {
                    (0.5, 0.5)
                } else {
                    trace::sample_2d(pixel, s, PIXEL_SEED)
                };
                let dir = self.camera.ray((x as f32 + jx) / w, (y as f32 + jy) / h);
                let (v, a, n) = self.trace(dir, st, cache)?;
                value += v;
                alpha += a;
                shaded += n;
            }
            let inv = 1.0 / self.spp as f32;
            *px = (value * inv).extend(alpha * inv).to_array();
        }
        Ok(shaded)
    }
}

#[cfg(feature = "embree")]
mod reference;

/// Redraw `rows done / total` with an ETA on stderr every so often until `finished` is set.
fn show_progress(
    rows: &AtomicUsize,
    total: usize,
    finished: &AtomicBool,
    start: Instant,
    cache: Option<&Cache>,
) {
    const WIDTH: usize = 30;
    let mut err = std::io::stderr();
    while !finished.load(Ordering::Relaxed) {
        let done = rows.load(Ordering::Relaxed);
        let elapsed = start.elapsed().as_secs_f64();
        let eta = if done > 0 {
            format!("{:.0} s", elapsed * (total - done) as f64 / done as f64)
        } else {
            "?".to_string()
        };
        let filled = WIDTH * done / total.max(1);
        let records = cache.map_or(String::new(), |c| {
            let s = c.stats();
            let mib = s.bytes as f64 / (1 << 20) as f64;
            format!(", cache {} records, {mib:.0} MiB", s.records)
        });
        // Progress is best effort: a failed write to stderr is not worth stopping for.
        let _ = write!(
            err,
            "\rrendering [{}{}] {done}/{total} rows{records}, ETA {eta}   ",
            "#".repeat(filled),
            ".".repeat(WIDTH - filled)
        );
        let _ = err.flush();
        std::thread::park_timeout(Duration::from_millis(250));
    }
    let _ = write!(err, "\r{:100}\r", "");
    let _ = err.flush();
}

fn run(args: &Args) -> Result<(), Error> {
    let start = Instant::now();
    // The options that need the layout, what this build lacks and the outputs fail before the
    // (long) preparation.
    let layout = Layout::new(LayoutParams::new(args.faces))
        .map_err(|e| usage(format!("--faces {}: {e}", args.faces)))?;
    let n = args.subdivision;
    if n > 1 && layout.subdivision(n).is_err() {
        return Err(usage(format!(
            "--subdivision {n}: {} faces cut {n} x {n} make more than {} sub-faces; lower \
             --faces or --subdivision",
            layout.face_count(),
            igloo::MAX_FACES
        )));
    }
    if args.estimator == Estimator::Embree && !cfg!(feature = "embree") {
        return Err(input(
            "--estimator embree: Embree support is not compiled in; rebuild with --features \
             embree (which needs libembree-dev)",
        ));
    }
    for out in &args.outs {
        output::check_writable(out).map_err(input)?;
    }
    let desc = args.scene.load(args.hair_opacity).map_err(input)?;
    let mut warnings = desc.warnings.clone();
    let lighting =
        setup::lighting(&args.lighting, &desc, args.faces, &mut warnings).map_err(input)?;
    for w in &warnings {
        eprintln!("render: warning: {}", args::one_line(w));
    }
    let loaded = start.elapsed();

    let renderer = Renderer::new(args, desc, layout, lighting).map_err(input)?;
    let prepared = start.elapsed();

    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(n) = args.threads {
        builder = builder.num_threads(n);
    }
    let pool = builder
        .build()
        .map_err(|e| input(format!("cannot start the worker threads: {e}")))?;

    let cache = renderer
        .new_cache()
        .map_err(|e| input(format!("cannot make the cache: {e}")))?;
    let rows_done = AtomicUsize::new(0);
    let finished = AtomicBool::new(false);
    let counters = Counters::default();
    let render_start = Instant::now();
    let h = args.height as usize;
    let Rendered {
        rgba,
        shaded,
        cache,
    } = std::thread::scope(|s| {
        let progress = std::io::stderr().is_terminal().then(|| {
            s.spawn(|| show_progress(&rows_done, h, &finished, render_start, cache.as_ref()))
        });
        let result = pool.install(|| renderer.render(cache.as_ref(), &rows_done, &counters));
        finished.store(true, Ordering::Relaxed);
        if let Some(p) = progress {
            p.thread().unpark();
            let _ = p.join();
        }
        result
    })
    .map_err(|e| input(format!("shading failed: {e}")))?;
    let Counters {
        visibility_ns,
        shading_ns,
        cache_ns,
    } = counters;
    let render_time = render_start.elapsed();

    let write_start = Instant::now();
    for out in &args.outs {
        output::write(out, args.width, args.height, &rgba)
            .map_err(|e| input(format!("{}: cannot write the file: {e}", out.display())))?;
    }
    let write_time = write_start.elapsed();

    let secs = render_time.as_secs_f64();
    let cpu = |ns: &AtomicU64| ns.load(Ordering::Relaxed) as f64 * 1e-9;
    let threads = match cache {
        Some(c) => format!(
            "cache {:.2} s of thread time: {} records, {:.1} MiB, {:.1}% of samples read a kept \
             record{}",
            cpu(&cache_ns),
            c.records,
            c.bytes as f64 / (1 << 20) as f64,
            100.0 * (1.0 - c.computed as f64 / c.lookups.max(1) as f64),
            match c.dropped {
                0 => String::new(),
                d => format!(", {d} computed past its memory budget and not kept"),
            }
        ),
        None => format!(
            "visibility {:.2} s, shading {:.2} s of thread time",
            cpu(&visibility_ns),
            cpu(&shading_ns)
        ),
    };
    // A closed stdout (`render | head -c0`) is no reason to fail a finished render.
    let _ = writeln!(
        std::io::stdout(),
        "rendered {}x{} at {} spp in {:.2} s (load {:.2} s, prepare {:.2} s, render {:.2} s [{threads}], write {:.2} s; {} shading points, {:.0} points/s)",
        args.width,
        args.height,
        args.spp,
        start.elapsed().as_secs_f64(),
        loaded.as_secs_f64(),
        (prepared - loaded).as_secs_f64(),
        secs,
        write_time.as_secs_f64(),
        shaded,
        shaded as f64 / secs.max(1e-9),
    );
    Ok(())
}

/// Everything `main` does, with the program's output written to `out` and its error line to
/// `err`; returns the exit status: 0 done, 1 an input error, 2 a usage error.
fn main_with(arguments: Vec<String>, out: &mut dyn Write, err: &mut dyn Write) -> u8 {
    let command = parse_args(arguments);
    args::main_with("render", command, help, |a| run(&a), out, err)
}

fn main() -> ExitCode {
    args::main("render", main_with)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Held by the tests that load USD or build an Embree scene: usd-core and Embree each run
    /// their own TBB, and the two deadlock when both work at once in one process.
    pub(crate) static THREAD_POOLS: std::sync::Mutex<()> = std::sync::Mutex::new(());

    fn parse(args: &[&str]) -> Result<Command<Box<Args>>, Error> {
        parse_args(args.iter().map(|s| s.to_string()))
    }

    /// `main` on `args`: the exit status, stdout and stderr.
    fn main_on(args: &[&str]) -> (u8, String, String) {
        let (mut out, mut err) = (Vec::new(), Vec::new());
        let status = main_with(
            args.iter().map(|s| s.to_string()).collect(),
            &mut out,
            &mut err,
        );
        let text = |b: Vec<u8>| String::from_utf8(b).unwrap();
        (status, text(out), text(err))
    }

    #[test]
    fn defaults_and_flags() {
        let Ok(Command::Run(a)) = parse(&[]) else {
            panic!("no arguments must parse")
        };
        assert_eq!(a.outs, vec![PathBuf::from("igloo.png")]);
        assert_eq!((a.width, a.height, a.spp, a.faces), (720, 486, 1, 256));
        assert_eq!(a.lighting, LightingChoice::Ao);
        assert_eq!((a.density, a.near), (Some(0.1), Some(NEAR_SEGMENTS)));
        let Ok(Command::Run(a)) = parse(&["--near", "off"]) else {
            panic!("--near off must parse")
        };
        assert_eq!(a.near, None);
        for (q, faces) in [("preview", 64), ("default", 256), ("final", 1024)] {
            let Ok(Command::Run(a)) = parse(&["--quality", q]) else {
                panic!("--quality {q} must parse")
            };
            assert_eq!(a.faces, faces, "--quality {q}");
        }
        for (m, melanin) in [
            ("0.3", (0.3, 0.0)),
            ("1.3, 0.4", (1.3, 0.4)),
            ("0,0", (0.0, 0.0)),
        ] {
            let Ok(Command::Run(a)) = parse(&["--hair-melanin", m]) else {
                panic!("--hair-melanin {m} must parse")
            };
            assert_eq!(a.hair_melanin, melanin, "--hair-melanin {m}");
        }
        let Ok(Command::Run(a)) = parse(&[
            "--width=96",
            "--height",
            "64",
            "--far-field",
            "off",
            "--lighting",
            "env=sky.exr",
            "--hair-model=kajiya-kay",
            "--out",
            "x.PNG",
            "--out=y.exr",
        ]) else {
            panic!("valid arguments must parse")
        };
        assert_eq!((a.width, a.height, a.far_field), (96, 64, None));
        assert_eq!(a.lighting, LightingChoice::Env(PathBuf::from("sky.exr")));
        assert!(a.kajiya_kay);
        assert_eq!(a.outs, vec![PathBuf::from("x.PNG"), PathBuf::from("y.exr")]);
    }

    /// Images are bit-identical for 1, 2 and 8 threads, and from run to run: the pixels, and
    /// the PNG and EXR files written from them, byte for byte; with one sample a pixel and
    /// with several through the cache (whose records any thread may fill first).
    #[test]
    fn images_do_not_depend_on_threads() {
        images_do_not_depend_on_threads_with(1);
        images_do_not_depend_on_threads_with(3);
    }

    fn images_do_not_depend_on_threads_with(spp: u32) {
        let args = Args {
            width: 40,
            height: 27,
            spp,
            lighting: LightingChoice::Area,
            ..Args::default()
        };
        let desc = SceneChoice::Builtin.load(None).unwrap();
        let mut warnings = Vec::new();
        let lighting = setup::lighting(&args.lighting, &desc, args.faces, &mut warnings).unwrap();
        let layout = Layout::new(LayoutParams::new(args.faces)).unwrap();
        let r = Renderer::new(&args, desc, layout, lighting).unwrap();
        let render = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            assert_eq!(pool.current_num_threads(), threads);
            // A fresh cache each time: filled by this many threads.
            let cache = r.new_cache().unwrap();
            pool.install(|| r.render(cache.as_ref(), &AtomicUsize::new(0), &Counters::default()))
                .unwrap()
        };
        let bits = |img: &[[f32; 4]]| {
            img.iter()
                .flatten()
                .map(|v| v.to_bits())
                .collect::<Vec<_>>()
        };
        let dir = std::env::temp_dir().join(format!("igloo-threads-{}-{spp}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // The files each image is written to, as `--out` writes them.
        let files = |img: &[[f32; 4]], threads: usize, run: usize| {
            let mut exts = vec!["png"];
            if cfg!(feature = "exr") {
                exts.push("exr");
            }
            exts.iter()
                .map(|ext| {
                    let path = dir.join(format!("t{threads}-{run}.{ext}"));
                    output::write(&path, args.width, args.height, img).unwrap();
                    let bytes = std::fs::read(&path).unwrap();
                    assert!(bytes.len() > 100, "{} is nearly empty", path.display());
                    bytes
                })
                .collect::<Vec<_>>()
        };
        let Rendered {
            rgba: one,
            shaded: n1,
            cache,
        } = render(1);
        assert_eq!(cache.is_some(), spp > 1);
        let reference = (bits(&one), files(&one, 1, 0));
        for (threads, run) in [(2, 0), (8, 0), (8, 1)] {
            let Rendered {
                rgba: img,
                shaded: n,
                ..
            } = render(threads);
            assert_eq!(n, n1, "{threads} threads shaded another number of points");
            assert!(
                bits(&img) == reference.0,
                "{threads} threads (run {run}): the pixels differ from 1 thread's"
            );
            assert!(
                files(&img, threads, run) == reference.1,
                "{threads} threads (run {run}): the files differ from 1 thread's"
            );
        }
        let _ = std::fs::remove_dir_all(&dir);
        assert!(n1 > 100, "the image must shade something: {n1} points");
        // Not a blank image: lit and shadowed pixels differ.
        let lum: Vec<f32> = one.iter().map(|p| p[0] + p[1] + p[2]).collect();
        let (lo, hi) = lum
            .iter()
            .fold((f32::MAX, 0f32), |(a, b), &v| (a.min(v), b.max(v)));
        assert!(hi > 2.0 * lo + 0.05, "{lo} .. {hi}");
    }

    #[test]
    fn bad_arguments_are_usage_errors() {
        for bad in [
            &["--width"][..],
            &["--quality", "best"],
            &["--quality", "final", "--faces", "512"],
            &["--width", "0"],
            &["--width", "-3"],
            &["--width", "--height", "5"],
            &["--spp", "1.5"],
            &["--faces", "0"],
            &["--far-field", "nan"],
            &["--far-field", "-1"],
            &["--density", "0"],
            &["--density", "inf"],
            &["--near", "0"],
            &["--near", "-1"],
            &["--subdivision", "0"],
            &["--subdivision", "5"],
            &["--fine-cones", "yes"],
            &["--cone-split", "2"],
            &["--cone-split", "nan"],
            &["--cache", "maybe"],
            &["--spp", "4", "--cache-memory", "0"],
            &["--spp", "4", "--cache-strands", "grid"],
            &["--threads", "0"],
            &["--out", "a.pfm"],
            &["--out", "png"],
            &["--lighting", "moon"],
            &["--lighting", "env="],
            &["--hair-opacity", "1.5"],
            &["--hair-melanin", "1,2,3"],
            &["--hair-melanin", "brown"],
            &["--hair-melanin", "0.5,-1"],
            &["--hair-melanin", "51"],
            &["--hair-model", "fur"],
            &["--estimator", "mitsuba"],
            &["--rays", "0"],
            &["--scene", ""],
            &["--camera="],
            &["--bogus"],
            &["extra"],
            // Options the others leave without effect.
            &["--rays", "64"],
            &["--rays-seed", "1"],
            &["--estimator", "embree", "--rays-seed", "-1"],
            &["--cache-memory", "512"],
            &["--spp", "4", "--cache", "off", "--cache-memory", "512"],
            &["--cache-strands", "lattice"],
            &["--estimator", "embree", "--cache", "on"],
            &["--far-field", "1"],
            &["--density", "off", "--near", "8"],
            &["--density", "off", "--cone-split", "0.02"],
            &["--fine-cones", "on"],
            &[
                "--subdivision",
                "2",
                "--fine-cones",
                "on",
                "--density",
                "off",
            ],
        ] {
            match parse(bad) {
                Err(e) => assert_eq!(e.status(), 2, "{bad:?}: {e:?}"),
                Ok(c) => panic!("{bad:?} must be refused, got {c:?}"),
            }
        }
        for good in [
            &["--rays", "64", "--estimator", "embree"][..],
            &["--rays-seed", "4294967295", "--estimator", "embree"],
            &["--density", "off", "--far-field", "1"],
            &["--density", "off", "--near", "off"],
            &["--density", "off", "--cone-split", "off"],
            &["--cone-split", "0"],
            &["--subdivision", "2", "--fine-cones", "on"],
            &["--camera=--odd"],
        ] {
            assert!(parse(good).is_ok(), "{good:?} must parse");
        }
    }

    /// Each error is one line, `render: SUBJECT: what is wrong`, with status 2 for the command
    /// line and 1 for an input; `--help` and `--version` print and exit 0.
    #[test]
    fn errors_are_one_line_with_the_status_of_their_kind() {
        let _pools = THREAD_POOLS.lock().unwrap_or_else(|e| e.into_inner());
        let dir = std::env::temp_dir().join(format!("igloo-render-cli-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = |name: &str, bytes: &[u8]| {
            let path = dir.join(name);
            std::fs::write(&path, bytes).unwrap();
            path.display().to_string()
        };
        let out = dir.join("out.png").display().to_string();
        let missing = dir.join("missing.hair").display().to_string();
        let folder = dir.display().to_string();
        let bad_hair = file("bad.hair", b"garbage");
        let bad_usda = file("bad.usda", b"#usda 1.0\n(((");
        let missing_exr = dir.join("missing.exr").display().to_string();
        let env = format!("env={missing_exr}");
        let no_dir = dir.join("no/such/dir/x.png").display().to_string();
        let usd = if cfg!(feature = "usd") {
            format!("render: {bad_usda}: ")
        } else {
            format!(
                "render: {bad_usda}: USD support is not compiled in; rebuild with --features usd"
            )
        };
        let cases: Vec<(Vec<&str>, u8, String)> =
            vec![
            (
                vec!["--faces", "abc"],
                2,
                "render: --faces: expected a whole number from 1 to 65536, got \"abc\"".into(),
            ),
            (
                vec!["--widht", "96"],
                2,
                "render: --widht: unknown option; did you mean --width?".into(),
            ),
            (
                vec!["--spp"],
                2,
                "render: --spp: missing its value (--spp N)".into(),
            ),
            (
                vec!["--rays", "64"],
                2,
                "render: --rays: applies only with --estimator embree".into(),
            ),
            (
                vec!["--out", &out, "--scene", &missing],
                1,
                format!(
                    "render: {missing}: No such file or directory (--scene takes a scene file \
                     or builtin, builtin-small, curly or fur)"
                ),
            ),
            (
                vec!["--out", &out, "--scene", &folder],
                1,
                format!("render: {folder}: a folder, not a scene file"),
            ),
            (
                vec!["--out", &out, "--scene", &bad_hair],
                1,
                format!("render: {bad_hair}: byte 7: truncated"),
            ),
            (vec!["--out", &out, "--scene", &bad_usda], 1, usd),
            (
                vec!["--out", &out, "--scene", "builtin-small", "--lighting", &env],
                1,
                format!("render: {missing_exr}: cannot read the file: No such file or directory"),
            ),
            (
                vec!["--out", &out, "--scene", "builtin-small", "--camera", "nope"],
                1,
                "render: --camera: the scene has no camera \"nope\" (it has builtin)".into(),
            ),
            (
                vec!["--out", &no_dir],
                1,
                format!("render: {no_dir}: cannot create the file: No such file or directory"),
            ),
            (
                vec!["--faces", "8192", "--subdivision", "4"],
                2,
                "render: --subdivision 4: 8192 faces cut 4 x 4 make more than 65536 sub-faces; \
                 lower --faces or --subdivision"
                    .into(),
            ),
        ];
        for (args, status, want) in cases {
            let (got_status, stdout, stderr) = main_on(&args);
            assert_eq!(got_status, status, "{args:?}: {stderr}");
            assert!(stdout.is_empty(), "{args:?} printed {stdout:?}");
            assert!(
                stderr.ends_with('\n') && stderr.lines().count() == 1,
                "{args:?}: not one line: {stderr:?}"
            );
            assert!(
                stderr.starts_with(&want),
                "{args:?}:\n got {stderr:?}\nwant {want:?}"
            );
        }
        let _ = std::fs::remove_dir_all(&dir);
        #[cfg(not(feature = "embree"))]
        assert_eq!(
            main_on(&["--estimator", "embree"]),
            (
                1,
                String::new(),
                "render: --estimator embree: Embree support is not compiled in; rebuild with \
                 --features embree (which needs libembree-dev)\n"
                    .into()
            )
        );
        let version = format!("render (igloo {})\n", env!("CARGO_PKG_VERSION"));
        assert_eq!(main_on(&["--version"]), (0, version.clone(), String::new()));
        assert_eq!(
            main_on(&["--width", "9", "-V"]),
            (0, version, String::new())
        );
        assert_eq!(main_on(&["-h"]), (0, help(), String::new()));
        assert_eq!(main_on(&["--bogus", "--help"]), (0, help(), String::new()));
    }

    /// `--help`: the topics in order, every option with its default, aligned, in 100
    /// columns; a default it shows as a value changes nothing when given; the ranges it states
    /// are the ranges the parser takes.
    #[test]
    fn help_shows_the_defaults_and_ranges_the_parser_has() {
        let titles: Vec<&str> = GROUPS.iter().map(|g| g.title).collect();
        assert_eq!(
            titles,
            [
                "Scene",
                "Camera & image",
                "Lighting",
                "Materials",
                "Visibility / quality",
                "Estimator & reference",
                "Output",
                "Other"
            ]
        );
        args::check_help(
            GROUPS,
            &help(),
            parse,
            |flag| match flag {
                "--rays" | "--rays-seed" => vec!["--estimator", "embree"],
                "--bounces" => vec!["--estimator", "embree", "--lighting", "sky"],
                "--far-field" => vec!["--density", "off"],
                "--cache-memory" | "--cache-strands" => vec!["--spp", "2"],
                _ => vec![],
            },
            |flag| match flag {
                "--camera" => "main",
                "--hair-opacity" => "0.5",
                "--threads" => "2",
                "--cache" => "on",
                other => panic!("{other}: no sample value"),
            },
        );
    }
}
