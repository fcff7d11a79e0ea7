//! The figures measured in other processes: the render host (figure 1) and the accuracy
//! harness (figure 2), built once with `cargo build --release --features embree`, run as
//! subprocesses, their one-line summaries parsed.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

/// The repository root and the profile directory the examples are built into.
pub struct Tools {
    pub root: PathBuf,
    pub profile_dir: PathBuf,
}

impl Tools {
    /// The profile directory is the one this bench binary runs from (`<target>/release/deps`):
    /// `cargo bench` and `cargo build --release` share it.
    pub fn locate() -> Result<Tools, String> {
        let exe = std::env::current_exe().map_err(|e| format!("cannot find this binary: {e}"))?;
        let profile_dir = exe
            .parent()
            .and_then(Path::parent)
            .ok_or_else(|| format!("unexpected bench path `{}`", exe.display()))?
            .to_path_buf();
        Ok(Tools {
            root: PathBuf::from(env!("CARGO_MANIFEST_DIR")),
            profile_dir,
        })
    }

    /// `cargo build --release --features embree --example render --example accuracy`, into
    /// the target directory this bench was built in.
    pub fn build_examples(&self) -> Result<(), String> {
        let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
        let target_dir = self
            .profile_dir
            .parent()
            .ok_or("the profile directory has no parent")?;
        eprintln!("headline: building the render and accuracy examples (release, embree)");
        let status = Command::new(cargo)
            .current_dir(&self.root)
            .env("CARGO_TARGET_DIR", target_dir)
            .args(["build", "--release", "--features", "embree"])
            .args(["--example", "render", "--example", "accuracy"])
            .status()
            .map_err(|e| format!("cannot run cargo: {e}"))?;
        if status.success() {
            Ok(())
        } else {
            Err(format!("cargo build of the examples failed ({status})"))
        }
    }

    pub fn example(&self, name: &str) -> PathBuf {
        self.profile_dir.join("examples").join(name)
    }

    /// A scratch directory under the target directory.
    pub fn scratch(&self, name: &str) -> PathBuf {
        self.profile_dir.join("headline").join(name)
    }
}

/// CPU seconds (user + system) of this process's waited-for children, from `/proc/self/stat`
/// (`cutime`, `cstime`, in USER_HZ = 100 ticks a second).
fn children_cpu_s() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the command name's closing parenthesis start at field 3 (state).
    let rest = &stat[stat.rfind(')')? + 1..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i)?.parse::<f64>().ok();
    Some((ticks(16 - 3)? + ticks(17 - 3)?) / 100.0)
}

/// Run `bin args`, returning its stdout, the wall time of the whole process and its CPU time
/// (user + system, all threads; `None` where the kernel does not say).
pub fn run(bin: &Path, args: &[String]) -> Result<(String, f64, Option<f64>), String> {
    eprintln!(
        "headline: running {} {}",
        bin.file_name().unwrap_or_default().to_string_lossy(),
        args.join(" ")
    );
    let cpu0 = children_cpu_s();
    let t = Instant::now();
    let out = Command::new(bin)
        .args(args)
        .output()
        .map_err(|e| format!("cannot run `{}`: {e}", bin.display()))?;
    let wall = t.elapsed().as_secs_f64();
    let cpu = cpu0.zip(children_cpu_s()).map(|(a, b)| b - a);
    if !out.status.success() {
        return Err(format!(
            "`{}` failed ({}): {}",
            bin.display(),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    Ok((String::from_utf8_lossy(&out.stdout).into_owned(), wall, cpu))
}

/// The first number that follows `key ` somewhere in `line` (`key` may occur before other
/// words too: "shading 1.2 s" and "shading points").
fn number_after(line: &str, key: &str) -> Option<f64> {
    let pat = format!("{key} ");
    line.match_indices(&pat).find_map(|(i, _)| {
        line[i + pat.len()..]
            .split_whitespace()
            .next()?
            .trim_end_matches([',', ';', ')'])
            .parse()
            .ok()
    })
}

/// The render host's timing line, each field `None` where the line lacks it.
#[derive(Clone, Debug, Default)]
pub struct RenderTiming {
    /// Wall time of the whole subprocess, and its CPU time (user + system, all threads),
    /// measured here.
    pub wall: f64,
    pub cpu: Option<f64>,
    /// The host's own parts (seconds; visibility and shading are thread time summed over the
    /// worker threads).
    pub load: Option<f64>,
    pub prepare: Option<f64>,
    pub render: Option<f64>,
    pub visibility: Option<f64>,
    pub shading: Option<f64>,
    pub write: Option<f64>,
    pub points: Option<f64>,
    /// With the cache (above 1 spp): the host's words on it (thread time, records, memory,
    /// reuse).
    pub cache: Option<String>,
}

impl RenderTiming {
    pub fn parse(stdout: &str, wall: f64, cpu: Option<f64>) -> Result<RenderTiming, String> {
        let line = stdout
            .lines()
            .find(|l| l.starts_with("rendered "))
            .ok_or_else(|| format!("no timing line in the render's output: {stdout}"))?;
        Ok(RenderTiming {
            wall,
            cpu,
            load: number_after(line, "load"),
            prepare: number_after(line, "prepare"),
            render: number_after(line, "render"),
            visibility: number_after(line, "visibility"),
            shading: number_after(line, "shading"),
            write: number_after(line, "write"),
            cache: line
                .split_once("[cache ")
                .and_then(|(_, rest)| Some(rest.split_once(']')?.0.to_string())),
            points: line
                .split_once("; ")
                .and_then(|(_, rest)| rest.split_whitespace().next()?.parse().ok()),
        })
    }

    /// `12.3 s (prepare 1.0, render 11.0 [visibility 20.1, shading 1.2 thread-s], I/O 0.1;
    /// 31,000 points)`, with whichever parts the host gave.
    pub fn describe(&self) -> String {
        let s = |x: Option<f64>| x.map(|v| format!("{v:.2}"));
        let mut parts = Vec::new();
        if let Some(p) = s(self.prepare) {
            parts.push(format!("prepare {p}"));
        }
        if let Some(r) = s(self.render) {
            let inner: Vec<String> = [("visibility", self.visibility), ("shading", self.shading)]
                .iter()
                .filter_map(|(k, v)| v.filter(|&v| v > 0.0).map(|v| format!("{k} {v:.1}")))
                .collect();
            if let Some(c) = &self.cache {
                parts.push(format!("render {r} [cache {c}]"));
            } else if inner.is_empty() {
                parts.push(format!("render {r}"));
            } else {
                parts.push(format!("render {r} [{} thread-s]", inner.join(", ")));
            }
        }
        match (self.load, self.write) {
            (Some(l), Some(w)) => {
                parts.push(format!("I/O {:.2} (load {l:.2}, write {w:.2})", l + w))
            }
            (Some(l), None) => parts.push(format!("load {l:.2}")),
            (None, Some(w)) => parts.push(format!("write {w:.2}")),
            (None, None) => {}
        }
        if let Some(n) = self.points {
            parts.push(format!("{} points", thousands(n)));
        }
        if let Some(c) = self.cpu {
            parts.push(format!("process CPU {c:.1} s"));
        }
        format!("{:.1} s ({})", self.wall, parts.join(", "))
    }

    /// The wall time this render would take at `factor` times the pixels: the per-pixel
    /// part (the host's render time) scaled, the rest (start, load, prepare, write) kept.
    pub fn extrapolated(&self, factor: f64) -> Option<f64> {
        Some(self.wall + self.render? * (factor - 1.0))
    }

    /// What the same render would take on an idle machine with `cores` cores, at `factor`
    /// times the pixels: the host's serial parts (load, prepare, write) as measured, the rest
    /// of the process's CPU time scaled by `factor` and spread evenly over the cores.
    pub fn idle_estimate(&self, factor: f64, cores: f64) -> Option<f64> {
        let serial = self.load? + self.prepare? + self.write?;
        Some(serial + (self.cpu? - serial).max(0.0) * factor / cores)
    }
}

/// A render of the built-in scene under the white area light.
pub struct RenderSpec {
    pub width: u32,
    pub height: u32,
    pub spp: u32,
    /// `None`: igloo; `Some(rays)`: `--estimator embree --rays rays`.
    pub embree_rays: Option<u32>,
}

pub fn render(tools: &Tools, spec: &RenderSpec) -> Result<RenderTiming, String> {
    let out = tools.scratch("render");
    std::fs::create_dir_all(&out).map_err(|e| format!("cannot create `{}`: {e}", out.display()))?;
    let name = match spec.embree_rays {
        None => format!("igloo-{}spp.png", spec.spp),
        Some(r) => format!("embree{r}-{}spp.png", spec.spp),
    };
    let mut args: Vec<String> = [
        "--lighting",
        "area",
        "--width",
        &spec.width.to_string(),
        "--height",
        &spec.height.to_string(),
        "--spp",
        &spec.spp.to_string(),
        "--out",
        &out.join(name).to_string_lossy(),
    ]
    .map(String::from)
    .to_vec();
    if let Some(rays) = spec.embree_rays {
        args.extend(["--estimator", "embree", "--rays", &rays.to_string()].map(String::from));
    }
    let (stdout, wall, cpu) = run(&tools.example("render"), &args)?;
    RenderTiming::parse(&stdout, wall, cpu)
}

/// The accuracy harness's equal-error line for all points.
#[derive(Clone, Debug, Default)]
pub struct EqualError {
    /// igloo's mean error and CPU time per point (µs).
    pub igloo_error: f64,
    pub igloo_us: f64,
    /// Where Embree first reaches igloo's error: rays, its error, its time per point (µs);
    /// then the log-log interpolated ray count and time. `None` if it never does.
    pub reached: Option<Reached>,
    /// The ray count Embree's ladder ended at.
    pub max_rays: f64,
}

#[derive(Clone, Copy, Debug, Default)]
pub struct Reached {
    pub rays: f64,
    pub error: f64,
    pub us: f64,
    pub interpolated_rays: f64,
    pub interpolated_us: f64,
}

impl EqualError {
    /// Embree's time over igloo's at the first ray count reaching igloo's error, and at the
    /// interpolated one.
    pub fn speedups(&self) -> Option<(f64, f64)> {
        let r = self.reached?;
        Some((r.us / self.igloo_us, r.interpolated_us / self.igloo_us))
    }

    /// Parse `equal error, all points: igloo 0.0039 in 996 us; Embree first reaches it at
    /// 1024 rays (0.0033, 2295 us): ... (log-log interpolated: 750 rays, about 1.7 ms, 1.7x)`
    /// or `...; Embree does not reach it by 4096 rays (0.0050, 9.1 ms)`.
    fn parse(stdout: &str) -> Result<EqualError, String> {
        let line = stdout
            .lines()
            .find(|l| l.starts_with("equal error, all points:"))
            .ok_or_else(|| format!("no equal-error line in the harness's output: {stdout}"))?;
        let v = quantities(line);
        let bad = || format!("cannot read the equal-error line `{line}`");
        let at = |i: usize| v.get(i).copied().ok_or_else(bad);
        let mut e = EqualError {
            igloo_error: at(0)?,
            igloo_us: at(1)?,
            ..Default::default()
        };
        if line.contains("first reaches it") {
            // igloo error, time; rays, error, time, ratio; rays, time, ratio.
            e.reached = Some(Reached {
                rays: at(2)?,
                error: at(3)?,
                us: at(4)?,
                interpolated_rays: at(6)?,
                interpolated_us: at(7)?,
            });
            e.max_rays = at(2)?;
        } else {
            e.max_rays = at(2)?;
        }
        Ok(e)
    }
}

/// The numbers of a line in order, times (`N us`, `N ms`) in microseconds, ratios (`2.3x`)
/// without their `x`.
fn quantities(line: &str) -> Vec<f64> {
    let words: Vec<&str> = line
        .split(|c: char| c.is_whitespace() || "(),;:".contains(c))
        .filter(|w| !w.is_empty())
        .collect();
    let mut out = Vec::new();
    for (i, w) in words.iter().enumerate() {
        let Ok(x) = w.trim_end_matches('x').parse::<f64>() else {
            continue;
        };
        out.push(match words.get(i + 1) {
            Some(&"ms") => x * 1e3,
            Some(&"s") => x * 1e6,
            _ => x,
        });
    }
    out
}

/// The accuracy harness on `scene` (`builtin` or a path) with `points` points, igloo at its
/// default setting only.
pub fn equal_error(tools: &Tools, scene: &str, points: usize) -> Result<EqualError, String> {
    let args: Vec<String> = [
        "--scene",
        scene,
        "--points",
        &points.to_string(),
        "--faces",
        "256",
        "--variants",
        "density",
        "--image",
        "off",
        "--cache",
        &tools.scratch("accuracy-cache").to_string_lossy(),
        "--out",
        &tools.scratch("accuracy").to_string_lossy(),
    ]
    .map(String::from)
    .to_vec();
    let (stdout, _, _) = run(&tools.example("accuracy"), &args)?;
    EqualError::parse(&stdout)
}

/// `1234567` as `1,234,567`.
pub fn thousands(x: f64) -> String {
    let s = format!("{:.0}", x.round());
    let (sign, digits) = s.split_at(if s.starts_with('-') { 1 } else { 0 });
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i) % 3 == 0 {
            out.push(',');
        }
        out.push(c);
    }
    format!("{sign}{out}")
}
