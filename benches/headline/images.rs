//! Figure 5: whole images at 16 samples per pixel, igloo through its cache and a query per
//! sample, and the Embree estimator at a ladder of ray counts, each against a converged Embree
//! image with the same primary samples (four times the ladder's top rung: 1,024 rays a sample,
//! 16,384 a pixel, or 4,096 under an area light; a sequence of rays independent of the
//! ladder's). The reference is rendered once and kept under the bench's scratch directory,
//! with the command that made it; a different command (scene, size, the host's sample count,
//! rays) renders it again.

use crate::process::{self, RenderTiming, Tools};
use crate::report::Row;
use igloo::io::Image;
use std::path::{Path, PathBuf};

/// Samples per pixel of every image.
const SPP: u32 = 16;
/// The Embree estimator's ladder in one case, rays per sample. Every rung's error, like
/// igloo's, is measured against the same reference and so holds the reference's own noise.
#[derive(Clone, Copy)]
pub struct Ladder(&'static [u32]);

impl Ladder {
    /// Rays per sample of the reference: four times the top rung, so that its own noise is
    /// half of that rung's, and the ladder's errors and igloo's stand clear of it.
    fn reference(self) -> u32 {
        4 * self.0.last().copied().unwrap_or(1)
    }
}

/// Under AO and a map with a sun: the ladder crosses the cache's error (AO), or no affordable
/// rung would (the sun's noise).
const LADDER: Ladder = Ladder(&[4, 16, 64, 256]);
/// Under an area light the cache's error lies below Embree's at 256 rays a sample: one rung
/// more.
const LIT_LADDER: Ladder = Ladder(&[4, 16, 64, 256, 1024]);
/// The reference's sequence of rays (`--rays-seed`), independent of the ladder's (0).
const REFERENCE_SEED: u32 = 1;

/// The render host's switch for the light between fibers.
const ONCE: &str = "--multiple-scattering";

/// A scene and lighting, as render-host arguments.
pub struct Case {
    pub name: String,
    pub args: Vec<String>,
    pub ladder: Ladder,
}

/// The cases that can run here: the built-in ball under AO, the area light and an HDR map,
/// the curly ball under the area light, straight.hair over a ground under AO. Lit cases
/// render the fiber scattering once (`--multiple-scattering off`), as the Embree estimator
/// does, so that the errors compare visibility and lighting, not the light between fibers.
pub fn cases(straight: Option<PathBuf>, environment: Option<PathBuf>) -> Vec<Case> {
    let case = |name: &str, args: &[&str], ladder: Ladder| Case {
        name: name.to_string(),
        args: args.iter().map(|a| a.to_string()).collect(),
        ladder,
    };
    let mut cases = vec![
        case("built-in ball, AO", &["--lighting", "ao"], LADDER),
        case(
            "built-in ball, area light",
            &["--lighting", "area", ONCE, "off"],
            LIT_LADDER,
        ),
        case(
            "curly ball, area light",
            &["--scene", "curly", "--lighting", "area", ONCE, "off"],
            LIT_LADDER,
        ),
    ];
    if let Some(env) = environment {
        let arg = format!("env={}", env.display());
        cases.push(case(
            "built-in ball, StinsonBeach.hdr",
            &["--lighting", &arg, ONCE, "off"],
            LADDER,
        ));
    }
    if let Some(hair) = straight {
        let scene = hair.display().to_string();
        cases.push(case(
            "straight.hair, AO",
            &["--scene", &scene, "--lighting", "ao"],
            LADDER,
        ));
    }
    cases
}

/// One render: its timing and where its image is.
struct Rendered {
    timing: RenderTiming,
    image: PathBuf,
}

fn render(tools: &Tools, base: &[String], extra: &[&str], out: &Path) -> Result<Rendered, String> {
    let mut args = base.to_vec();
    args.extend(extra.iter().map(|a| a.to_string()));
    args.extend(["--out".to_string(), out.display().to_string()]);
    let (stdout, wall, cpu) = process::run(&tools.example("render"), &args)?;
    Ok(Rendered {
        timing: RenderTiming::parse(&stdout, wall, cpu)?,
        image: out.to_path_buf(),
    })
}

fn load(path: &Path) -> Result<Image, String> {
    igloo::io::image::load_exr(path, &igloo::io::LoadLimits::default())
        .map_err(|e| format!("cannot read `{}`: {e}", path.display()))
}

/// Mean absolute difference per pixel (of the RGB mean) from `r` and the same over 8x8-pixel
/// blocks.
fn errors(image: &Path, r: &Image) -> Result<(f64, f64), String> {
    let a = load(image)?;
    if (a.width, a.height) != (r.width, r.height) {
        return Err("the image and its reference differ in size".to_string());
    }
    let (w, h) = (a.width as usize, a.height as usize);
    let d: Vec<f64> = a
        .pixels
        .iter()
        .zip(&r.pixels)
        .map(|(p, q)| (0..3).map(|c| (p[c] - q[c]) as f64).sum::<f64>() / 3.0)
        .collect();
    let pixel = d.iter().map(|x| x.abs()).sum::<f64>() / d.len() as f64;
    let (bw, bh) = (w / 8, h / 8);
    let mut block = 0.0;
    for by in 0..bh {
        for bx in 0..bw {
            let sum: f64 = (0..8)
                .flat_map(|y| (0..8).map(move |x| (by * 8 + y) * w + bx * 8 + x))
                .map(|i| d[i])
                .sum();
            block += (sum / 64.0).abs();
        }
    }
    Ok((pixel, block / (bw * bh).max(1) as f64))
}

/// The reference of `base`, rendered unless a kept one was made by the same command.
fn reference(
    tools: &Tools,
    base: &[String],
    rays: u32,
    dir: &Path,
    key: &str,
) -> Result<PathBuf, String> {
    let image = dir.join(format!("{key}-reference.exr"));
    let stamp = dir.join(format!("{key}-reference.txt"));
    let mut args = base.to_vec();
    args.extend(
        [
            "--estimator",
            "embree",
            "--rays",
            &rays.to_string(),
            "--rays-seed",
            &REFERENCE_SEED.to_string(),
        ]
        .map(String::from),
    );
    let command = args.join(" ");
    if image.exists() && std::fs::read_to_string(&stamp).ok().as_deref() == Some(&command) {
        eprintln!("headline: reusing the reference `{}`", image.display());
        return Ok(image);
    }
    render(tools, &args, &[], &image)?;
    std::fs::write(&stamp, &command)
        .map_err(|e| format!("cannot write `{}`: {e}", stamp.display()))?;
    Ok(image)
}

/// The rows of one case at `size`.
pub fn rows(tools: &Tools, case: &Case, (w, h): (u32, u32)) -> Vec<Row> {
    let figure = format!(
        "5. {SPP}-spp image, {}, {w}x{h}: mean abs error per pixel (over 8x8 blocks) against Embree at {} rays a sample with the same primary samples; whole process, wall",
        case.name,
        case.ladder.reference()
    );
    match measure(tools, case, (w, h)) {
        Ok(row) => vec![Row { figure, ..row }],
        Err(e) => vec![Row {
            figure,
            igloo: format!("not measured: {e}"),
            embree: "-".to_string(),
            compare: "-".to_string(),
        }],
    }
}

fn measure(tools: &Tools, case: &Case, (w, h): (u32, u32)) -> Result<Row, String> {
    let dir = tools.scratch("images");
    std::fs::create_dir_all(&dir).map_err(|e| format!("cannot create `{}`: {e}", dir.display()))?;
    let key: String = case
        .name
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
        .collect();
    let mut base = case.args.clone();
    base.extend(
        [
            "--width",
            &w.to_string(),
            "--height",
            &h.to_string(),
            "--spp",
            &SPP.to_string(),
        ]
        .map(String::from),
    );
    let rays = case.ladder.reference();
    let reference = load(&reference(tools, &base, rays, &dir, &key)?)?;
    let cached = render(
        tools,
        &base,
        &["--cache", "on"],
        &dir.join(format!("{key}-cache.exr")),
    )?;
    let per_sample = render(
        tools,
        &base,
        &["--cache", "off"],
        &dir.join(format!("{key}-per-sample.exr")),
    )?;
    let (e_cache, b_cache) = errors(&cached.image, &reference)?;
    let (e_per, b_per) = errors(&per_sample.image, &reference)?;
    let mut ladder = Vec::new();
    for &rays in case.ladder.0 {
        let r = render(
            tools,
            &base,
            &["--estimator", "embree", "--rays", &rays.to_string()],
            &dir.join(format!("{key}-embree{rays}.exr")),
        )?;
        let (e, b) = errors(&r.image, &reference)?;
        ladder.push((rays, e, b, r.timing.wall));
    }
    let igloo = format!(
        "cache: {e_cache:.4} ({b_cache:.4}) in {:.1} s [{}]; a query per sample: {e_per:.4} ({b_per:.4}) in {:.1} s",
        cached.timing.wall,
        cached.timing.cache.as_deref().unwrap_or("-"),
        per_sample.timing.wall
    );
    let embree = ladder
        .iter()
        .map(|(r, e, b, t)| format!("{r} rays a sample: {e:.4} ({b:.4}) in {t:.1} s"))
        .collect::<Vec<_>>()
        .join("; ");
    let mut compare = format!(
        "the cache's error is {:.2}x the per-sample query's, in {:.2}x its time",
        e_cache / e_per,
        cached.timing.wall / per_sample.timing.wall
    );
    compare += &match equal_error_time(&ladder, e_cache) {
        Some(t) => format!(
            "; Embree at the cache's error (log-log interpolated): {t:.1} s, {:.1}x the cache's time",
            t / cached.timing.wall
        ),
        None => match ladder.last() {
            Some(&(rays, _, _, t)) => format!(
                "; Embree does not reach the cache's error by {rays} rays a sample, which took \
                 {:.1}x the cache's time",
                t / cached.timing.wall
            ),
            None => String::new(),
        },
    };
    Ok(Row {
        figure: String::new(),
        igloo,
        embree,
        compare,
    })
}

/// Embree's time at `error`, interpolated in log error against log time between the two
/// ladder steps around it; `None` if the ladder never reaches it.
fn equal_error_time(ladder: &[(u32, f64, f64, f64)], error: f64) -> Option<f64> {
    let i = ladder.iter().position(|s| s.1 <= error)?;
    if i == 0 {
        return Some(ladder[0].3);
    }
    let (a, b) = (ladder[i - 1], ladder[i]);
    let f = (error.ln() - a.1.ln()) / (b.1.ln() - a.1.ln());
    Some((a.3.ln() + f * (b.3.ln() - a.3.ln())).exp())
}
