//! Figure 4: resident memory of a prepared scene, each measured in a fresh child process (this
//! binary run again with [`CHILD_FLAG`]), so that nothing else this bench allocated counts.
//!
//! In the child: `base` is the resident set before anything is built; the built-in scene's
//! hair is generated (the input, as a host would hold it), the peak counter is reset
//! (`/proc/self/clear_refs`), the scene is built, and `peak` is the high-water mark then, less
//! `base`. The strands are moved into igloo's scene, which frees them once it has their
//! segments, so its peak includes them until then; Embree copies the geometry into its own buffers, so its input is
//! dropped before `retained` is read, and its peak includes the input held during the build.

use crate::scaling;
use std::process::Command;

pub const CHILD_FLAG: &str = "--memory-child";

/// Bytes per raw segment: two endpoints (3 f32 each), a width and an opacity (f32).
pub const RAW_SEGMENT_BYTES: usize = (2 * 3 + 2) * 4;

/// One scene's memory, in bytes.
#[derive(Clone, Copy, Debug, Default)]
pub struct Measured {
    pub segments: usize,
    /// Resident input (the generated strands) before the build.
    pub input: u64,
    /// High-water mark during the build, over the process's start.
    pub peak: u64,
    /// Resident after the build, over the process's start.
    pub retained: u64,
    /// igloo's density grid, as the scene reports it (0 for Embree).
    pub density: u64,
    /// Whether the peak counter could be reset after the input was built (else the input's
    /// own generation may set the peak).
    pub peak_reset: bool,
}

impl Measured {
    pub fn raw(&self) -> u64 {
        (self.segments * RAW_SEGMENT_BYTES) as u64
    }
}

/// `VmRSS` and `VmHWM` of this process, in bytes.
fn rss_hwm() -> (u64, u64) {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let field = |name: &str| {
        status
            .lines()
            .find(|l| l.starts_with(name))
            .and_then(|l| l.split_whitespace().nth(1)?.parse::<u64>().ok())
            .map_or(0, |kb| kb * 1024)
    };
    (field("VmRSS:"), field("VmHWM:"))
}

/// The child's work: `args` are `igloo|embree STRANDS`. Prints one line of `key=value`.
pub fn child(args: &[String]) -> Result<(), String> {
    let [kind, strands] = args else {
        return Err(format!("{CHILD_FLAG} takes igloo|embree STRANDS"));
    };
    let strands: u32 = strands
        .parse()
        .map_err(|_| format!("bad strand count `{strands}`"))?;
    let (base, _) = rss_hwm();
    let b = scaling::builtin(strands);
    let segments = b.strands.segment_count();
    let peak_reset = std::fs::write("/proc/self/clear_refs", "5").is_ok();
    let (input, _) = rss_hwm();
    let (peak, retained, density) = match kind.as_str() {
        "igloo" => {
            let scene = scaling::igloo_scene(b);
            let (rss, hwm) = rss_hwm();
            let density = scene.density().map_or(0, |d| d.memory()) as u64;
            std::hint::black_box(&scene);
            (hwm, rss, density)
        }
        "embree" => {
            let scene = scaling::embree_scene(&b);
            let (_, hwm) = rss_hwm();
            drop(b);
            let (rss, _) = rss_hwm();
            std::hint::black_box(&scene);
            (hwm, rss, 0)
        }
        _ => return Err(format!("unknown scene kind `{kind}`")),
    };
    println!(
        "segments={segments} input={} peak={} retained={} density={density} peak_reset={}",
        input.saturating_sub(base),
        peak.saturating_sub(base),
        retained.saturating_sub(base),
        peak_reset as u8
    );
    Ok(())
}

/// Run the child for `kind` (`igloo` or `embree`) at `strands` strands.
pub fn measure(kind: &str, strands: u32) -> Result<Measured, String> {
    eprintln!("headline: memory: {kind}, {strands} strands");
    let exe = std::env::current_exe().map_err(|e| format!("cannot find this binary: {e}"))?;
    let out = Command::new(exe)
        .args([CHILD_FLAG, kind, &strands.to_string()])
        .output()
        .map_err(|e| format!("cannot run the memory child: {e}"))?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    if !out.status.success() {
        return Err(format!(
            "the memory child failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    let field = |key: &str| -> Result<u64, String> {
        stdout
            .split_whitespace()
            .find_map(|kv| kv.strip_prefix(key)?.strip_prefix('=')?.parse().ok())
            .ok_or_else(|| format!("no `{key}` in the memory child's output: {stdout}"))
    };
    Ok(Measured {
        segments: field("segments")? as usize,
        input: field("input")?,
        peak: field("peak")?,
        retained: field("retained")?,
        density: field("density")?,
        peak_reset: field("peak_reset")? == 1,
    })
}
