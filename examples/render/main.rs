//! Render host: the built-in hair ball under ambient occlusion, shaded with igloo visibility.
//!
//! Primary rays are traced with the pure-Rust BVH ray tracer in [`trace`]; every surface or
//! strand point they reach is shaded from igloo's per-face visibility (no shadow rays, so no
//! noise). Semi-transparent strands are composited front to back.
//!
//! ```text
//! cargo run --release --example render -- [--width W] [--height H] [--spp N] [--faces F]
//!     [--far-field K|off] [--threads N] [--out PATH.png]
//! ```

mod trace;

use glam::Vec3;
use igloo::{
    BuiltinParams, BuiltinScene, Layout, LayoutParams, Options, Scene, ShadingPoint, Workspace,
};
use rayon::prelude::*;
use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};
use trace::{Hit, RtScene, RtSegment, RtTriangle};

const USAGE: &str = "\
usage: render [--width W] [--height H] [--spp N] [--faces F] [--density R|off]
              [--far-field K|off] [--threads N] [--out PATH.png]

  --width W        image width in pixels (default 720)
  --height H       image height in pixels (default 486)
  --spp N          primary samples per pixel, stratified (default 1: the pixel centre)
  --faces F        igloo faces per hemisphere (default 256)
  --density R      far field from a density grid beyond distance R (scene units);
                   `off` projects every segment (default 0.1)
  --far-field K    far field from BVH clusters smaller than K faces, used when --density
                   is off; `off` disables it (default off)
  --threads N      worker threads (default: all cores)
  --out PATH       output image; only .png is supported (default igloo.png)";

/// Largest accepted image side; keeps pixel indices in `u32` and memory bounded.
const MAX_SIDE: u32 = 16_384;
/// Largest accepted sample count per pixel.
const MAX_SPP: u32 = 4_096;
/// Most strands composited along one primary ray before it looks only for what is behind.
const MAX_LAYERS: usize = 8;
/// Transmittance below which compositing stops.
const MIN_TRANSMITTANCE: f32 = 0.01;
/// Voxels along the longest side of the density grid (128: ~18 MB for the built-in scene).
const DENSITY_RESOLUTION: u32 = 128;
/// Seed of the per-pixel sample pattern.
const PIXEL_SEED: u32 = 0x1e1_0000;

/// Command-line settings.
#[derive(Clone, Debug, PartialEq)]
struct Args {
    width: u32,
    height: u32,
    spp: u32,
    faces: u32,
    far_field: Option<f32>,
    density: Option<f32>,
    threads: Option<usize>,
    out: PathBuf,
}

impl Default for Args {
    fn default() -> Self {
        Args {
            width: 720,
            height: 486,
            spp: 1,
            faces: 256,
            far_field: None,
            density: Some(0.1),
            threads: None,
            out: PathBuf::from("igloo.png"),
        }
    }
}

/// What the command line asks for.
enum Command {
    Render(Args),
    Help,
}

/// Parse the arguments after the program name. Accepts `--flag value` and `--flag=value`;
/// a repeated flag takes its last value.
fn parse_args(args: impl IntoIterator<Item = String>) -> Result<Command, String> {
    let mut a = Args::default();
    let mut it = args.into_iter();
    while let Some(arg) = it.next() {
        if arg == "-h" || arg == "--help" {
            return Ok(Command::Help);
        }
        let (flag, inline) = match arg.split_once('=') {
            Some((f, v)) if f.starts_with("--") => (f.to_string(), Some(v.to_string())),
            _ => (arg, None),
        };
        let known = [
            "--width",
            "--height",
            "--spp",
            "--faces",
            "--far-field",
            "--density",
            "--threads",
            "--out",
        ];
        if !known.contains(&flag.as_str()) {
            return Err(format!("unknown argument `{flag}`"));
        }
        let value = match inline {
            Some(v) => v,
            None => it.next().ok_or_else(|| format!("`{flag}` needs a value"))?,
        };
        match flag.as_str() {
            "--width" => a.width = parse_count(&flag, &value, 1, MAX_SIDE)?,
            "--height" => a.height = parse_count(&flag, &value, 1, MAX_SIDE)?,
            "--spp" => a.spp = parse_count(&flag, &value, 1, MAX_SPP)?,
            "--faces" => a.faces = parse_count(&flag, &value, 1, igloo::MAX_FACES)?,
            "--threads" => a.threads = Some(parse_count(&flag, &value, 1, 4_096)? as usize),
            "--far-field" => a.far_field = parse_optional(&flag, &value)?,
            "--density" => a.density = parse_optional(&flag, &value)?,
            "--out" => a.out = parse_out(&value)?,
            _ => unreachable!("flag checked against the known list"),
        }
    }
    Ok(Command::Render(a))
}

/// An integer in `lo..=hi`.
fn parse_count(flag: &str, value: &str, lo: u32, hi: u32) -> Result<u32, String> {
    match value.parse::<u32>() {
        Ok(n) if (lo..=hi).contains(&n) => Ok(n),
        _ => Err(format!(
            "`{flag}` must be an integer in {lo}..={hi}, got `{value}`"
        )),
    }
}

/// A finite positive number, or `off` / `none`.
fn parse_optional(flag: &str, value: &str) -> Result<Option<f32>, String> {
    if value.eq_ignore_ascii_case("off") || value.eq_ignore_ascii_case("none") {
        return Ok(None);
    }
    match value.parse::<f32>() {
        Ok(k) if k > 0.0 && k.is_finite() => Ok(Some(k)),
        _ => Err(format!(
            "`{flag}` must be a finite number > 0 or `off`, got `{value}`"
        )),
    }
}

/// An output path ending in `.png` (the only format for now).
fn parse_out(value: &str) -> Result<PathBuf, String> {
    let path = PathBuf::from(value);
    let is_png = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("png"));
    if !is_png {
        return Err(format!(
            "`--out` must name a .png file (the only supported format), got `{value}`"
        ));
    }
    Ok(path)
}

/// Pinhole camera.
struct Camera {
    eye: Vec3,
    forward: Vec3,
    right: Vec3,
    up: Vec3,
    /// `tan(fov_y / 2)`.
    tan_half: f32,
    aspect: f32,
}

impl Camera {
    fn look_at(eye: Vec3, target: Vec3, up: Vec3, fov_y_degrees: f32, aspect: f32) -> Camera {
        let forward = (target - eye).normalize();
        let right = forward.cross(up).normalize();
        Camera {
            eye,
            forward,
            right,
            up: right.cross(forward),
            tan_half: (0.5 * fov_y_degrees.to_radians()).tan(),
            aspect,
        }
    }

    /// Unit direction through the image point `(sx, sy)` in `[0, 1]^2`, `(0, 0)` the top left.
    fn ray(&self, sx: f32, sy: f32) -> Vec3 {
        let x = (2.0 * sx - 1.0) * self.tan_half * self.aspect;
        let y = (1.0 - 2.0 * sy) * self.tan_half;
        (self.forward + self.right * x + self.up * y).normalize()
    }
}

/// Everything a render thread reads.
struct Renderer {
    rt: RtScene,
    scene: Scene,
    layout: Layout,
    opts: Options,
    camera: Camera,
    width: u32,
    height: u32,
    spp: u32,
}

/// Per-thread scratch: igloo's workspace and a visibility buffer.
struct ThreadState {
    ws: Workspace,
    vis: Vec<f32>,
}

impl Renderer {
    /// Build both scenes (igloo's for visibility, the ray tracer's for primary rays) from the
    /// same strands and triangles.
    fn new(args: &Args, layout: Layout) -> Result<Renderer, igloo::Error> {
        let built = BuiltinScene::new(&BuiltinParams::default());
        let segments: Vec<RtSegment> = built
            .strands
            .segments()
            .map(|(strand, s)| RtSegment {
                p0: s.p0,
                p1: s.p1,
                width: s.width,
                opacity: s.opacity,
                strand,
            })
            .collect();
        let triangles: Vec<RtTriangle> = built
            .triangles
            .iter()
            .map(|t| RtTriangle { v: t.v })
            .collect();
        let rt = RtScene::new(segments, triangles);
        let mut scene = Scene::new(built.strands, built.triangles)?;
        if args.density.is_some() {
            scene = scene.with_density(DENSITY_RESOLUTION);
        }
        let opts = Options {
            far_field: args.far_field,
            density_beyond: args.density,
            ..Default::default()
        };
        let camera = Camera::look_at(
            Vec3::new(0.0, 0.8, 6.0),
            Vec3::new(0.0, -0.1, 0.0),
            Vec3::Y,
            40.0,
            args.width as f32 / args.height as f32,
        );
        Ok(Renderer {
            rt,
            scene,
            layout,
            opts,
            camera,
            width: args.width,
            height: args.height,
            spp: args.spp,
        })
    }

    fn thread_state(&self) -> ThreadState {
        ThreadState {
            ws: Workspace::default(),
            vis: vec![0.0; 2 * self.layout.face_count()],
        }
    }

    /// Ambient occlusion at one point: igloo visibility weighted by the point's lobe.
    fn shade(&self, point: ShadingPoint, st: &mut ThreadState) -> Result<f32, igloo::Error> {
        self.scene
            .visibility(&self.layout, point, &self.opts, &mut st.ws, &mut st.vis)?;
        Ok(igloo::ambient_occlusion(&self.layout, point, &st.vis))
    }

    /// Shade the triangle hit at distance `t` along `dir`.
    fn shade_triangle(
        &self,
        index: usize,
        t: f32,
        dir: Vec3,
        st: &mut ThreadState,
    ) -> Result<f32, igloo::Error> {
        let v = self.rt.triangles[index].v;
        // The geometric normal, turned towards the viewer: the side the ray sees is the one
        // to shade, whatever the winding.
        let mut n = (v[1] - v[0]).cross(v[2] - v[0]).normalize_or(-dir);
        if n.dot(dir) > 0.0 {
            n = -n;
        }
        let p = self.camera.eye + dir * t;
        let p = p + n * (1e-4 * (1.0 + p.length()));
        self.shade(ShadingPoint::surface(p, n), st)
    }

    /// Premultiplied value and coverage seen along `dir`, with the number of points shaded.
    ///
    /// Strands are composited front to back: a strand of opacity `a` adds `T a AO` and leaves
    /// `T (1 - a)`. Each strand counts once per ray (as in the ray tracer's transmittance), so
    /// the ray continues past it ignoring that strand's other segments. After `MAX_LAYERS`
    /// strands, or once `T < MIN_TRANSMITTANCE`, it only asks what is behind: an opaque
    /// triangle (coverage 1) or the background (colour 0, coverage `1 - T`).
    fn trace(&self, dir: Vec3, st: &mut ThreadState) -> Result<(f32, f32, u64), igloo::Error> {
        let eye = self.camera.eye;
        let mut value = 0.0;
        let mut transmittance = 1.0f32;
        let mut shaded = 0u64;
        let mut passed = [0u32; MAX_LAYERS];
        let mut layers = 0;
        let mut last_strand_ao = 0.0;
        let mut t_min = trace::T_MIN;
        while layers < MAX_LAYERS && transmittance >= MIN_TRANSMITTANCE {
            let hit =
                self.rt
                    .closest_hit_filtered(eye, dir, t_min, f32::INFINITY, |s: &RtSegment| {
                        !passed[..layers].contains(&s.strand)
                    });
            match hit {
                None => return Ok((value, 1.0 - transmittance, shaded)),
                Some((t, Hit::Triangle { index })) => {
                    value += transmittance * self.shade_triangle(index, t, dir, st)?;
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
                    let axis = seg.p1 - seg.p0;
                    let point = ShadingPoint::strand(
                        seg.p0 + axis * u,
                        axis.normalize_or(Vec3::Y),
                        Some(seg.strand),
                    );
                    last_strand_ao = self.shade(point, st)?;
                    shaded += 1;
                    value += transmittance * seg.opacity * last_strand_ao;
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
                    self.shade_triangle(index, t, dir, st)?
                } else {
                    last_strand_ao
                };
                Ok((value + transmittance * behind, 1.0, shaded))
            }
            // Nothing (segments are filtered out): the background shows through.
            _ => Ok((value, 1.0 - transmittance, shaded)),
        }
    }

    /// Render row `y` into `out` (RGBA8); returns the number of points shaded.
    fn render_row(
        &self,
        y: u32,
        out: &mut [u8],
        st: &mut ThreadState,
    ) -> Result<u64, igloo::Error> {
        let (w, h) = (self.width as f32, self.height as f32);
        let mut shaded = 0;
        for (x, px) in out.chunks_exact_mut(4).enumerate() {
            let pixel = y * self.width + x as u32;
            let (mut value, mut alpha) = (0.0, 0.0);
            for s in 0..self.spp {
                // One sample sits at the pixel centre; more are an Owen-scrambled Sobol set,
                // stratified within the pixel and fixed by the pixel index.
                let (jx, jy) = if self.spp == 1 {
                    (0.5, 0.5)
                } else {
                    trace::sample_2d(pixel, s, PIXEL_SEED)
                };
                let dir = self.camera.ray((x as f32 + jx) / w, (y as f32 + jy) / h);
                let (v, a, n) = self.trace(dir, st)?;
                value += v;
                alpha += a;
                shaded += n;
            }
            let (value, alpha) = (value / self.spp as f32, alpha / self.spp as f32);
            // PNG stores straight (not premultiplied) colour.
            let grey = if alpha > 0.0 { value / alpha } else { 0.0 };
            let c = to_u8(linear_to_srgb(grey));
            px.copy_from_slice(&[c, c, c, to_u8(alpha)]);
        }
        Ok(shaded)
    }
}

/// The sRGB transfer function.
fn linear_to_srgb(c: f32) -> f32 {
    let c = c.clamp(0.0, 1.0);
    if c <= 0.003_130_8 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

fn to_u8(c: f32) -> u8 {
    (c.clamp(0.0, 1.0) * 255.0).round() as u8
}

/// Write RGBA8 pixels as an sRGB PNG.
fn write_png(file: std::fs::File, width: u32, height: u32, rgba: &[u8]) -> Result<(), String> {
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), width, height);
    enc.set_color(png::ColorType::Rgba);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
    let mut writer = enc.write_header().map_err(|e| e.to_string())?;
    writer.write_image_data(rgba).map_err(|e| e.to_string())?;
    writer.finish().map_err(|e| e.to_string())
}

/// Redraw `rows done / total` with an ETA on stderr every so often until `finished` is set.
fn show_progress(rows: &AtomicUsize, total: usize, finished: &AtomicBool, start: Instant) {
    let mut err = std::io::stderr();
    while !finished.load(Ordering::Relaxed) {
        let done = rows.load(Ordering::Relaxed);
        let elapsed = start.elapsed().as_secs_f64();
        let eta = if done > 0 {
            format!("{:.0} s", elapsed * (total - done) as f64 / done as f64)
        } else {
            "?".to_string()
        };
        // Progress is best effort: a failed write to stderr is not worth stopping for.
        let _ = write!(err, "\rrendering: {done}/{total} rows, ETA {eta}   ");
        let _ = err.flush();
        std::thread::park_timeout(Duration::from_millis(250));
    }
    let _ = write!(err, "\r{:60}\r", "");
    let _ = err.flush();
}

/// Why a render did not complete.
enum Failure {
    /// The command line asks for something impossible (exit code 2).
    BadArgument(String),
    /// Something went wrong on the way (exit code 1).
    Failed(String),
}

fn run(args: &Args) -> Result<(), Failure> {
    use Failure::{BadArgument, Failed};
    let start = Instant::now();
    // Open the output and check the options before the (long) preparation, so that a bad
    // argument fails at once.
    let file = std::fs::File::create(&args.out)
        .map_err(|e| BadArgument(format!("cannot create `{}`: {e}", args.out.display())))?;
    let layout = Layout::new(LayoutParams::new(args.faces))
        .map_err(|e| BadArgument(format!("`--faces {}`: {e}", args.faces)))?;

    let renderer = Renderer::new(args, layout)
        .map_err(|e| Failed(format!("cannot prepare the scene: {e}")))?;
    let prepared = start.elapsed();

    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(n) = args.threads {
        builder = builder.num_threads(n);
    }
    let pool = builder
        .build()
        .map_err(|e| Failed(format!("cannot start the worker threads: {e}")))?;

    let (w, h) = (args.width as usize, args.height as usize);
    let mut rgba = vec![0u8; 4 * w * h];
    let rows_done = AtomicUsize::new(0);
    let finished = AtomicBool::new(false);
    let render_start = Instant::now();
    let shaded = std::thread::scope(|s| {
        let progress = std::io::stderr()
            .is_terminal()
            .then(|| s.spawn(|| show_progress(&rows_done, h, &finished, render_start)));
        // Rows are the unit of work: about as long as each other once rayon steals, and
        // each thread keeps its own workspace across the rows it takes.
        let result = pool.install(|| {
            rgba.par_chunks_mut(4 * w)
                .enumerate()
                .map_init(
                    || renderer.thread_state(),
                    |st, (y, row)| {
                        let n = renderer.render_row(y as u32, row, st);
                        rows_done.fetch_add(1, Ordering::Relaxed);
                        n
                    },
                )
                .try_reduce(|| 0, |a, b| Ok(a + b))
        });
        finished.store(true, Ordering::Relaxed);
        if let Some(p) = progress {
            p.thread().unpark();
            let _ = p.join();
        }
        result
    })
    .map_err(|e| Failed(format!("visibility query failed: {e}")))?;
    let render_time = render_start.elapsed();

    write_png(file, args.width, args.height, &rgba)
        .map_err(|e| Failed(format!("cannot write `{}`: {e}", args.out.display())))?;

    let secs = render_time.as_secs_f64();
    println!(
        "rendered {}x{} at {} spp in {:.2} s (prepare {:.2} s, render {:.2} s; {} shading points, {:.0} points/s)",
        args.width,
        args.height,
        args.spp,
        start.elapsed().as_secs_f64(),
        prepared.as_secs_f64(),
        secs,
        shaded,
        shaded as f64 / secs.max(1e-9),
    );
    Ok(())
}

fn main() -> ExitCode {
    match parse_args(std::env::args().skip(1)) {
        Ok(Command::Help) => {
            println!("{USAGE}");
            ExitCode::SUCCESS
        }
        Ok(Command::Render(args)) => match run(&args) {
            Ok(()) => ExitCode::SUCCESS,
            Err(Failure::BadArgument(e)) => {
                eprintln!("render: {e}");
                ExitCode::from(2)
            }
            Err(Failure::Failed(e)) => {
                eprintln!("render: {e}");
                ExitCode::FAILURE
            }
        },
        Err(e) => {
            eprintln!("render: {e}\n\n{USAGE}");
            ExitCode::from(2)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn parse(args: &[&str]) -> Result<Command, String> {
        parse_args(args.iter().map(|s| s.to_string()))
    }

    #[test]
    fn defaults_and_flags() {
        let Ok(Command::Render(a)) = parse(&[]) else {
            panic!("no arguments must parse")
        };
        assert_eq!(a, Args::default());
        let Ok(Command::Render(a)) = parse(&[
            "--width=96",
            "--height",
            "64",
            "--far-field",
            "off",
            "--out",
            "x.PNG",
        ]) else {
            panic!("valid arguments must parse")
        };
        assert_eq!((a.width, a.height, a.far_field), (96, 64, None));
        assert_eq!(a.out, Path::new("x.PNG"));
    }

    #[test]
    fn bad_arguments_are_errors() {
        for bad in [
            &["--width"][..],
            &["--width", "0"],
            &["--width", "-3"],
            &["--spp", "1.5"],
            &["--faces", "0"],
            &["--far-field", "nan"],
            &["--far-field", "-1"],
            &["--density", "0"],
            &["--density", "inf"],
            &["--threads", "0"],
            &["--out", "a.pfm"],
            &["--out", "png"],
            &["--bogus"],
            &["extra"],
        ] {
            assert!(parse(bad).is_err(), "{bad:?} must be rejected");
        }
    }

    #[test]
    fn srgb_endpoints() {
        assert_eq!(to_u8(linear_to_srgb(0.0)), 0);
        assert_eq!(to_u8(linear_to_srgb(1.0)), 255);
        // The two pieces of the curve meet at the knee, and mid grey is 188 (0.7354 * 255).
        let knee = 0.003_130_8f32;
        assert!((12.92 * knee - (1.055 * knee.powf(1.0 / 2.4) - 0.055)).abs() < 1e-6);
        assert_eq!(to_u8(linear_to_srgb(0.5)), 188);
    }
}
