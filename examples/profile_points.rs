//! A fixed, single-threaded visibility workload for instruction counts: the built-in scene
//! (10,000 strands x 32 segments on a sphere over a ground), `N` shading points taken the
//! visibility bench's way (every fifth on the sphere, the rest at segment midpoints; or, with
//! `ground`, on the ground plane within three ball radii of the ball, where the render host's
//! ground points see the whole sphere), the
//! render host's defaults (density grid beyond 0.1, at most 64 near segments). It prints the
//! time per point, what each point examined, and a checksum of every face's visibility, which
//! stays the same as long as the results do.
//!
//! ```text
//! cargo build --release --example profile_points
//! valgrind --tool=callgrind --toggle-collect='igloo::scene::Scene::visibility*' \
//!     target/release/examples/profile_points [N [F [all|strand|surface|ground]]]
//! ```
//!
//! (defaults: 200 points, F = 256, all). callgrind then counts the instructions inside
//! `Scene::visibility` alone, not the scene's preparation. `IGLOO_SUBDIVISION=n` measures
//! coverage on each face cut `n x n` (`Options::subdivision`); `IGLOO_CONE_SPLIT=gap|off`
//! sets `Options::cone_split`.

use glam::Vec3;
use igloo::{
    BuiltinParams, BuiltinScene, Layout, LayoutParams, Options, Scene, Segment, ShadingPoint,
    Workspace,
};
use std::process::ExitCode;
use std::time::Instant;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let parse = |i: usize, default: u32| args.get(i).map_or(Ok(default), |s| s.parse::<u32>());
    let (Ok(n), Ok(faces)) = (parse(0, 200), parse(1, 256)) else {
        eprintln!("usage: profile_points [N [F [all|strand|surface|ground]]]");
        return ExitCode::FAILURE;
    };
    let mode = args.get(2).map_or("all", String::as_str);
    if !matches!(mode, "all" | "strand" | "surface" | "ground") {
        eprintln!(
            "profile_points: the third argument is all, strand, surface or ground, not `{mode}`"
        );
        return ExitCode::FAILURE;
    }
    let params = BuiltinParams::default();
    let built = BuiltinScene::new(&params);
    let segs: Vec<(u32, Segment)> = built.strands.segments().collect();
    let scene = Scene::new(built.strands.clone(), built.triangles.clone())
        .expect("the built-in scene is valid")
        .with_density(128);
    let ground = |i: usize| {
        // A sunflower over the disc of three ball radii around the ball's foot.
        let (h, y) = (&params.hair, params.ground.unwrap_or(0.0));
        let r = 3.0 * h.radius * ((i as f32 + 0.5) / n as f32).sqrt();
        let a = 2.399_963 * i as f32;
        let p = Vec3::new(h.center.x + r * a.cos(), y + 1e-4, h.center.z + r * a.sin());
        ShadingPoint::surface(p, Vec3::Y)
    };
    let points: Vec<ShadingPoint> = (0..n as usize)
        .filter_map(|i| {
            if mode == "ground" {
                return Some(ground(i));
            }
            let (strand, seg) = segs[(i * 7919 + 13) % segs.len()];
            if i % 5 == 4 {
                let normal = seg.p0.normalize();
                (mode != "strand").then(|| ShadingPoint::surface(normal * 0.98, normal))
            } else {
                let tangent = (seg.p1 - seg.p0).normalize();
                (mode != "surface")
                    .then(|| ShadingPoint::strand((seg.p0 + seg.p1) * 0.5, tangent, Some(strand)))
            }
        })
        .collect();
    let layout = match Layout::new(LayoutParams::new(faces)) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("profile_points: {e}");
            return ExitCode::FAILURE;
        }
    };
    let subdivision = match std::env::var("IGLOO_SUBDIVISION").map(|s| s.parse::<u32>()) {
        Err(_) => 1,
        Ok(Ok(n)) => n,
        Ok(Err(e)) => {
            eprintln!("profile_points: IGLOO_SUBDIVISION: {e}");
            return ExitCode::FAILURE;
        }
    };
    let cone_split = match std::env::var("IGLOO_CONE_SPLIT").as_deref() {
        Err(_) => Options::default().cone_split,
        Ok("off") => None,
        Ok(s) => match s.parse::<f32>() {
            Ok(g) => Some(g),
            Err(e) => {
                eprintln!("profile_points: IGLOO_CONE_SPLIT: {e}");
                return ExitCode::FAILURE;
            }
        },
    };
    let opts = Options {
        density_beyond: Some(0.1),
        near_segments: Some(64),
        subdivision,
        cone_split,
        ..Options::default()
    };
    let (mut ws, mut out) = (Workspace::default(), vec![0.0; 2 * faces as usize]);
    let (mut checksum, mut segments, mut triangles, mut cones) = (0.0f64, 0u64, 0u64, 0u64);
    let t = Instant::now();
    for p in &points {
        let st = scene
            .visibility(&layout, *p, &opts, &mut ws, &mut out)
            .expect("valid query");
        segments += st.segments as u64;
        triangles += st.triangles as u64;
        cones += st.cones as u64;
        checksum += out[..layout.face_count() * p.hemispheres()]
            .iter()
            .map(|&v| v as f64)
            .sum::<f64>();
    }
    let per = |x: u64| x as f64 / points.len().max(1) as f64;
    println!(
        "{} points ({mode}), F = {faces}: {:.1} µs per point on one thread; per point {:.0} segments, {:.0} triangles, {:.0} cones; checksum {checksum:.6}",
        points.len(),
        t.elapsed().as_secs_f64() * 1e6 / points.len().max(1) as f64,
        per(segments),
        per(triangles),
        per(cones),
    );
    ExitCode::SUCCESS
}
