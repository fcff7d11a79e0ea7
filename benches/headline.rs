//! The headline figures, igloo and Embree side by side, measured in one run, printed
//! as one table:
//!
//! 1. the render host on the built-in scene (10,000 strands x 32 segments) under one white
//!    area light, whole process, at 1 and 16 samples per pixel (16 through igloo's cache, with
//!    its time as a multiple of 1 spp's); the same with `--estimator embree` at the ray count
//!    that matches igloo's AO error in figure 2, spread over the samples;
//! 2. the equal-error speed-up over Embree (the accuracy harness's comparison, run as a
//!    subprocess) on the built-in scene, `straight.hair` over a ground plane, the curly ball
//!    and the fur;
//! 3. cost per shading point as the hair grows from 1,000 to 100,000 strands (fixed points),
//!    and points per second with 1 and 2 worker threads;
//! 4. peak resident memory of a prepared 100,000-strand scene against its raw segment data;
//! 5. whole 16-spp images (320x240) of the built-in ball (AO, area light, an HDR map), the
//!    curly ball and straight.hair against converged Embree images with the same primary
//!    samples: igloo through its cache and with a query per sample, and the Embree estimator
//!    at 4, 16, 64 and 256 rays a sample (and 1,024 under an area light, where the cache's
//!    error is below Embree's at 256), with Embree's time at the cache's error. The converged
//!    images (four times the top rung: 1,024 or 4,096 rays a sample) are kept under the target
//!    directory and rendered again only when their command changes (the first run renders
//!    them: 1 to 13 minutes each at 120x90 on 2 cores, about 18 for the built-in ball under
//!    the area light, about seven times that at 320x240).
//!
//! Run: `cargo bench --bench headline --features embree` (the paper's 720x486 and 2,000
//! accuracy points; about two hours on a busy 2-core machine, and the references) or add
//! `-- --quick` (180x122, extrapolated to 720x486; 300 points; images at 120x90; 10 to 16
//! minutes there, and the references). `--only render,equal,scaling,memory,images` runs some
//! of the figures. The bench builds the render and
//! accuracy examples itself (`cargo build --release --features embree`) into its own target
//! directory; `--no-build` skips that.

#[path = "headline/images.rs"]
mod images;
#[path = "headline/memory.rs"]
mod memory;
#[path = "headline/process.rs"]
mod process;
#[path = "headline/report.rs"]
mod report;
#[path = "headline/scaling.rs"]
mod scaling;

use process::{EqualError, RenderSpec, RenderTiming, Tools};
use report::{megabytes, micros, Row};
use std::path::PathBuf;
use std::process::ExitCode;

/// The paper's image size.
const PAPER_SIZE: (u32, u32) = (720, 486);
/// Embree's fixed ray count for the scaling and thread figures; also the render host's
/// `--rays` default, used for the Embree render if the equal-error run gives no count.
const EMBREE_RAYS: u32 = 256;
/// The hair sizes of figure 3 and the size of figure 4.
const STRAND_COUNTS: [u32; 3] = [1_000, 10_000, 100_000];
const MEMORY_STRANDS: u32 = 100_000;
const FIGURES: [&str; 5] = ["render", "equal", "scaling", "memory", "images"];
/// Figure 5's image size, and with `--quick`.
const IMAGE_SIZE: (u32, u32) = (320, 240);
const QUICK_IMAGE_SIZE: (u32, u32) = (120, 90);

struct Settings {
    quick: bool,
    size: (u32, u32),
    /// Accuracy-harness points (figure 2) and fixed points (figure 3).
    accuracy_points: usize,
    scaling_points: usize,
    only: Vec<String>,
    build: bool,
    /// The arguments as given, less cargo's `--bench`.
    given: Vec<String>,
}

impl Settings {
    fn parse(args: &[String]) -> Result<Settings, String> {
        let quick = args.iter().any(|a| a == "--quick");
        let mut s = Settings {
            quick,
            size: if quick { (180, 122) } else { PAPER_SIZE },
            accuracy_points: if quick { 300 } else { 2000 },
            scaling_points: if quick { 200 } else { 1000 },
            only: FIGURES.map(String::from).to_vec(),
            build: true,
            given: args.iter().filter(|a| *a != "--bench").cloned().collect(),
        };
        let mut it = args.iter();
        while let Some(a) = it.next() {
            match a.as_str() {
                // `cargo bench` passes `--bench`.
                "--quick" | "--bench" => {}
                "--no-build" => s.build = false,
                "--only" => {
                    let list = it.next().ok_or("`--only` needs a list")?;
                    s.only = list.split(',').map(String::from).collect();
                    if let Some(bad) = s.only.iter().find(|f| !FIGURES.contains(&f.as_str())) {
                        return Err(format!("`--only`: unknown figure `{bad}`"));
                    }
                }
                _ => return Err(format!("unknown argument `{a}`")),
            }
        }
        Ok(s)
    }

    fn runs(&self, figure: &str) -> bool {
        self.only.iter().any(|f| f == figure)
    }
}

/// A row saying why a figure has no value.
fn failed(figure: &str, e: &str) -> Row {
    Row {
        figure: figure.to_string(),
        igloo: format!("not measured: {e}"),
        embree: "-".to_string(),
        compare: "-".to_string(),
    }
}

/// `straight.hair` in the shared data, where it is.
fn straight_hair(tools: &Tools) -> Option<PathBuf> {
    [
        "../shared/data/hair/straight.hair",
        "../shared/data/straight.hair",
    ]
    .iter()
    .map(|p| tools.root.join(p))
    .find(|p| p.exists())
}

/// Figure 2, on each scene; returns the rows and the built-in scene's result.
fn equal_error_rows(tools: &Tools, s: &Settings) -> (Vec<Row>, Option<EqualError>) {
    let mut rows = Vec::new();
    let mut builtin = None;
    let straight = straight_hair(tools);
    let scenes = [
        (
            "built-in scene (10,000 strands x 32 segments)".to_string(),
            Some("builtin".to_string()),
        ),
        (
            "straight.hair over a ground plane (as the accuracy harness adds it)".to_string(),
            straight.map(|p| p.to_string_lossy().into_owned()),
        ),
        (
            "curly ball (3,000 opaque coiled strands x 16 segments)".to_string(),
            Some("curly".to_string()),
        ),
        (
            "fur (100,000 strands x 4 segments)".to_string(),
            Some("fur".to_string()),
        ),
    ];
    for (i, (name, scene)) in scenes.into_iter().enumerate() {
        let figure = format!(
            "2. Equal-error speed-up over Embree, {name}; {} points, mean AO error, CPU time per point",
            s.accuracy_points
        );
        let Some(scene) = scene else {
            rows.push(failed(&figure, "straight.hair not found in ../shared/data"));
            continue;
        };
        match process::equal_error(tools, &scene, s.accuracy_points) {
            Ok(e) => {
                rows.push(equal_error_row(figure, &e));
                if i == 0 {
                    builtin = Some(e);
                }
            }
            Err(e) => rows.push(failed(&figure, &e)),
        }
    }
    (rows, builtin)
}

fn equal_error_row(figure: String, e: &EqualError) -> Row {
    let igloo = format!(
        "error {:.4} in {} per point (F = 256, density grid beyond 0.1, <= 64 near segments)",
        e.igloo_error,
        micros(e.igloo_us)
    );
    let (embree, verdict) = match (e.reached, e.speedups()) {
        (Some(r), Some((first, interp))) => (
            format!(
                "first reaches it at {:.0} rays ({:.4}) in {}; log-log interpolated {:.0} rays, {}",
                r.rays,
                r.error,
                micros(r.us),
                r.interpolated_rays,
                micros(r.interpolated_us)
            ),
            format!(
                "igloo {first:.1}x faster at the first-reached count, {interp:.1}x interpolated"
            ),
        ),
        _ => (
            format!("does not reach it by {:.0} rays", e.max_rays),
            "see the harness's line: Embree never reaches igloo's error".to_string(),
        ),
    };
    Row {
        figure,
        igloo,
        embree,
        compare: verdict,
    }
}

/// Figure 1: igloo and Embree renders at 1 and 16 spp (igloo through its cache above 1 spp).
fn render_rows(tools: &Tools, s: &Settings, embree_rays: u32, rays_note: &str) -> Vec<Row> {
    let (w, h) = s.size;
    let pixels = (PAPER_SIZE.0 * PAPER_SIZE.1) as f64 / (w * h) as f64;
    let size = if s.quick {
        format!(
            "{w}x{h} (--quick; the paper's size is {}x{})",
            PAPER_SIZE.0, PAPER_SIZE.1
        )
    } else {
        format!("{w}x{h} (the paper's size)")
    };
    let mut rows = Vec::new();
    let mut one_spp = None;
    for spp in [1, 16] {
        let cached = if spp > 1 {
            ", igloo through its cache"
        } else {
            ""
        };
        let figure = format!(
            "1. Headline render: built-in scene, one white area light, {spp} spp{cached}, {size}; whole process, wall (the host's breakdown; thread-s: time inside the calls summed over threads, which an oversubscribed machine inflates)"
        );
        let run = |embree_rays| {
            process::render(
                tools,
                &RenderSpec {
                    width: w,
                    height: h,
                    spp,
                    embree_rays,
                },
            )
        };
        let igloo = match run(None) {
            Ok(t) => t,
            Err(e) => {
                rows.push(failed(&figure, &e));
                continue;
            }
        };
        // The same rays per pixel at every spp: `embree_rays / spp` per shading point.
        let rays = (embree_rays / spp).max(1);
        let (cell, wall) = render_cell(&igloo, s.quick, pixels);
        let (embree, embree_wall) = match run(Some(rays)) {
            Ok(t) => {
                let (c, w) = render_cell(&t, s.quick, pixels);
                let what = if spp == 1 {
                    format!("{rays} rays ({rays_note})")
                } else {
                    format!("{rays} rays per point ({embree_rays} per pixel, as at 1 spp)")
                };
                (format!("{what}: {c}"), w)
            }
            Err(e) => (format!("not measured: {e}"), None),
        };
        let mut compare = match (wall, embree_wall) {
            (Some(i), Some(e)) => format!("Embree takes {:.1}x igloo's wall time", e / i),
            _ => "-".to_string(),
        };
        match (spp, one_spp, wall) {
            (1, _, _) => one_spp = wall,
            (_, Some(one), Some(this)) => {
                compare += &format!(
                    "; igloo at {spp} spp takes {:.1}x its 1 spp time",
                    this / one
                )
            }
            _ => {}
        }
        rows.push(Row {
            figure,
            igloo: cell,
            embree,
            compare,
        });
    }
    rows
}

/// A render's cell (with the time an idle machine would take, from the process's CPU time) and
/// its wall time at the paper's size (measured, or in quick mode extrapolated from the render
/// time).
fn render_cell(t: &RenderTiming, quick: bool, pixels: f64) -> (String, Option<f64>) {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get()) as f64;
    let factor = if quick { pixels } else { 1.0 };
    let idle = t.idle_estimate(factor, cores);
    let idle_note = idle.map_or(String::new(), |s| {
        format!("; CPU-time bound on {cores:.0} idle cores: about {s:.0} s")
    });
    if !quick {
        return (format!("{}{idle_note}", t.describe()), Some(t.wall));
    }
    let wall = t.extrapolated(pixels);
    let cell = match wall {
        Some(w) => format!(
            "{}; at {}x{} about {w:.0} s (render time x {pixels:.1}, the pixel ratio){idle_note}",
            t.describe(),
            PAPER_SIZE.0,
            PAPER_SIZE.1
        ),
        None => t.describe(),
    };
    (cell, wall)
}

/// Figure 3: sizes and threads.
fn scaling_rows(s: &Settings) -> Vec<Row> {
    let points = scaling::fixed_points(s.scaling_points);
    let sizes = scaling::sizes(&STRAND_COUNTS, &points, EMBREE_RAYS);
    let per_point = |f: &dyn Fn(&scaling::SizeRow) -> f64| {
        let values: Vec<String> = sizes
            .iter()
            .map(|r| format!("{}k {}", r.strands / 1000, micros(f(r))))
            .collect();
        let ratios: Vec<f64> = sizes.windows(2).map(|w| f(&w[1]) / f(&w[0])).collect();
        let named: Vec<String> = sizes
            .windows(2)
            .zip(&ratios)
            .map(|(w, r)| format!("{}k/{}k {r:.2}x", w[1].strands / 1000, w[0].strands / 1000))
            .collect();
        (
            format!("{}; {}", values.join(", "), named.join(", ")),
            ratios,
        )
    };
    let (igloo, ratios) = per_point(&|r| r.igloo.cpu_us);
    let (embree, _) = per_point(&|r| r.embree.cpu_us);
    let prepare: Vec<String> = sizes
        .iter()
        .map(|r| format!("{:.1}", r.igloo_prepare_s))
        .collect();
    let build: Vec<String> = sizes
        .iter()
        .map(|r| format!("{:.1}", r.embree_build_s))
        .collect();
    let ao: Vec<String> = sizes
        .iter()
        .map(|r| format!("{:.3}/{:.3}", r.igloo.mean_ao, r.embree.mean_ao))
        .collect();
    let worst = ratios.iter().copied().fold(0.0, f64::max);
    let threads = scaling::threads(&points, EMBREE_RAYS);
    let pps = |t: [scaling::Timing; 2]| {
        let v = t.map(|t| t.points_per_s(points.len()));
        format!(
            "1 thread {:.0} points/s, 2 threads {:.0} points/s: {:.2}x (CPU time per point {} and {})",
            v[0],
            v[1],
            v[1] / v[0],
            micros(t[0].cpu_us),
            micros(t[1].cpu_us)
        )
    };
    vec![
        Row {
            figure: format!(
                "3. Scaling: CPU time per shading point, hair of 1,000 / 10,000 / 100,000 strands x 32 segments, the same {} points (half on the first 1,000 strands, half on the sphere and ground); mean AO igloo/Embree {}",
                points.len(),
                ao.join(", ")
            ),
            igloo: format!(
                "{igloo} (F = 256, density grid beyond 0.1, <= 64 near segments; prepare {} s)",
                prepare.join(" / ")
            ),
            embree: format!("{embree} ({EMBREE_RAYS} rays; build {} s)", build.join(" / ")),
            compare: format!("igloo's worst tenfold step {worst:.2}x"),
        },
        Row {
            figure: format!(
                "3. Threads: built-in scene, the same {} points, wall time",
                points.len()
            ),
            igloo: pps(threads.igloo),
            embree: format!("{} ({EMBREE_RAYS} rays)", pps(threads.embree)),
            compare: "- (2 cores: at most 2x)".to_string(),
        },
    ]
}

/// Figure 4.
fn memory_row() -> Row {
    let figure = format!(
        "4. Memory: prepared scene of {} strands x 32 segments (with the sphere and ground), resident peak over the process start (child process, VmHWM)",
        process::thousands(MEMORY_STRANDS as f64)
    );
    let (igloo, embree) = match (
        memory::measure("igloo", MEMORY_STRANDS),
        memory::measure("embree", MEMORY_STRANDS),
    ) {
        (Ok(i), Ok(e)) => (i, e),
        (Err(e), _) | (_, Err(e)) => return failed(&figure, &e),
    };
    let raw = igloo.raw();
    let x = |b: u64| b as f64 / raw as f64;
    let note = |m: &memory::Measured| {
        if m.peak_reset {
            String::new()
        } else {
            " (peak counter not reset: includes generating the input)".to_string()
        }
    };
    Row {
        figure,
        igloo: format!(
            "peak {} = {:.2}x raw; retained {} = {:.2}x (the strands, input {}, are moved in and freed during the build; density grid {}){}",
            megabytes(igloo.peak),
            x(igloo.peak),
            megabytes(igloo.retained),
            x(igloo.retained),
            megabytes(igloo.input),
            megabytes(igloo.density),
            note(&igloo)
        ),
        embree: format!(
            "peak {} = {:.2}x raw (includes the input held during the build, {}); retained after the input is freed {} = {:.2}x{}",
            megabytes(embree.peak),
            x(embree.peak),
            megabytes(embree.input),
            megabytes(embree.retained),
            x(embree.retained),
            note(&embree)
        ),
        compare: format!(
            "igloo's peak {:.2}x raw, Embree's {:.2}x; raw = {} segments x {} B (2 endpoints x 3 f32, width, opacity) = {}",
            x(igloo.peak),
            x(embree.peak),
            process::thousands(igloo.segments as f64),
            memory::RAW_SEGMENT_BYTES,
            megabytes(raw)
        ),
    }
}

fn run(s: &Settings) -> Result<(), String> {
    let started = report::now_utc();
    let load_start = report::load_average();
    let tools = Tools::locate()?;
    if s.build && (s.runs("render") || s.runs("equal") || s.runs("images")) {
        tools.build_examples()?;
    }
    let mut rows = Vec::new();
    // Figure 2 first: it gives the Embree render its ray count.
    let mut builtin_equal = None;
    if s.runs("equal") {
        let (r, b) = equal_error_rows(&tools, s);
        rows.extend(r);
        builtin_equal = b;
    }
    if s.runs("render") {
        let (rays, note) = match builtin_equal.as_ref().and_then(|e| e.reached) {
            Some(r) => (
                r.rays as u32,
                "the first count reaching igloo's mean AO error in figure 2".to_string(),
            ),
            None => (EMBREE_RAYS, "the render host's default".to_string()),
        };
        let mut r = render_rows(&tools, s, rays, &note);
        r.extend(rows);
        rows = r;
    }
    if s.runs("scaling") {
        rows.extend(scaling_rows(s));
    }
    if s.runs("memory") {
        rows.push(memory_row());
    }
    if s.runs("images") {
        let size = if s.quick {
            QUICK_IMAGE_SIZE
        } else {
            IMAGE_SIZE
        };
        let env = tools.root.join("../shared/data/hdri/StinsonBeach.hdr");
        for case in images::cases(straight_hair(&tools), env.exists().then_some(env)) {
            rows.extend(images::rows(&tools, &case, size));
        }
    }
    let load_end = report::load_average();
    println!();
    println!("headline benchmark, started {started}");
    println!("machine: {}", report::machine());
    println!(
        "revision: {}; worker threads: {}",
        report::revision(&tools.root),
        rayon::current_num_threads()
    );
    println!(
        "command: cargo bench --bench headline --features embree{}",
        if s.given.is_empty() {
            String::new()
        } else {
            format!(" -- {}", s.given.join(" "))
        }
    );
    println!("load average (1, 5, 15 min): {load_start} at the start, {load_end} at the end");
    println!();
    report::print_table(&rows);
    Ok(())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = if args.first().map(String::as_str) == Some(memory::CHILD_FLAG) {
        memory::child(&args[1..])
    } else {
        Settings::parse(&args).and_then(|s| run(&s))
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("headline: {e}");
            ExitCode::FAILURE
        }
    }
}
