//! `proact render --scenario FILE --out DIR [--at-time T]`: what the
//! simulated camera sees, as `rgb.png`, `depth.png` (colour-mapped) and
//! `ids.png` (one colour per instance), for a person to look at, and
//! `depth_mm.png` (16-bit, mm, as `proact dataset` writes depth) for tools.

use std::path::Path;

use anyhow::Context;
use proact_edge::config::{CameraRaw, SimRaw};
use proact_model::camera::Camera;
use proact_sim::render::{Frame, Instance, Renderer};
use proact_sim::scenario::Scenario;
use proact_sim::world::World;

/// The simulated camera `[sim.camera]` describes.
pub fn camera(c: &CameraRaw) -> Camera {
    c.camera()
}

/// Renders `scenario` at `at_time` seconds into `out`.
pub fn run(scenario: &Scenario, out: &Path, at_time: f64, sim: &SimRaw) -> anyhow::Result<Frame> {
    let mut world = World::new(scenario, sim.tick_hz);
    while world.time + 1e-9 < at_time {
        world.tick();
    }
    let camera = camera(&sim.camera);
    let mut renderer = Renderer::new(camera, sim.depth_noise_m, sim.seed);
    let mut frame = Frame::new(camera.width, camera.height);
    renderer.render(&world, &mut frame);
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let (w, h) = (frame.width, frame.height);
    save(out, "rgb.png", w, h, frame.rgb.clone())?;
    save(out, "depth.png", w, h, colour_depth(&frame))?;
    save(out, "ids.png", w, h, colour_ids(&frame))?;
    crate::dataset::save_depth_mm(&out.join("depth_mm.png"), w, h, &frame.depth)?;
    Ok(frame)
}

fn save(dir: &Path, name: &str, w: u32, h: u32, rgb: Vec<u8>) -> anyhow::Result<()> {
    let path = dir.join(name);
    let img = image::RgbImage::from_raw(w, h, rgb).context("image buffer of the wrong size")?;
    img.save(&path)
        .with_context(|| format!("cannot write {}", path.display()))
}

/// Depth through a perceptual colour map (near: warm, far: cool), black
/// where nothing is.
fn colour_depth(f: &Frame) -> Vec<u8> {
    let valid = f.depth.iter().copied().filter(|d| *d > 0.0);
    let (lo, hi) = valid.fold((f32::INFINITY, 0.0f32), |(lo, hi), d| {
        (lo.min(d), hi.max(d))
    });
    let span = (hi - lo).max(1e-6);
    f.depth
        .iter()
        .flat_map(|&d| {
            if d <= 0.0 {
                [0, 0, 0]
            } else {
                turbo(1.0 - f64::from((d - lo) / span))
            }
        })
        .collect()
}

/// A compact approximation of the Turbo colour map, t in 0..1.
fn turbo(t: f64) -> [u8; 3] {
    let t = t.clamp(0.0, 1.0);
    let r = 34.61 + t * (1172.33 - t * (10793.56 - t * (33300.12 - t * (38394.49 - t * 14825.05))));
    let g = 23.31 + t * (557.33 + t * (1225.33 - t * (3574.96 - t * (1073.77 + t * 707.56))));
    let b = 27.2 + t * (3211.1 - t * (15327.97 - t * (27814.0 - t * (22569.18 - t * 6838.66))));
    [r, g, b].map(|c| c.clamp(0.0, 255.0) as u8)
}

/// One stable colour per instance; the table grey, nothing black.
fn colour_ids(f: &Frame) -> Vec<u8> {
    f.instance
        .iter()
        .flat_map(|&v| match Instance::decode(v) {
            Instance::Nothing => [0, 0, 0],
            Instance::Table => [90, 90, 90],
            _ => {
                let mut h = v.wrapping_mul(0x9e37_79b1);
                h ^= h >> 15;
                [
                    (h & 0xff) as u8 | 0x40,
                    ((h >> 8) & 0xff) as u8 | 0x40,
                    ((h >> 16) & 0xff) as u8 | 0x40,
                ]
            }
        })
        .collect()
}

/// `--scenario FILE --out DIR [--at-time T]`, shared with the other
/// simulated-camera command.
pub type Args = crate::SceneAt;

/// Runs the command; its exit code.
pub fn command(config: &crate::config::ProactConfig, args: Args) -> std::process::ExitCode {
    let scenario = match args.load() {
        Ok(s) => s,
        Err(e) => return crate::fail(crate::BAD_INPUT, &e),
    };
    let Args { out, at_time, .. } = args;
    match run(&scenario, &out, at_time, &config.edge.sim) {
        Ok(_) => {
            println!(
                "wrote {}/rgb.png, depth.png, ids.png, depth_mm.png ({} at t = {at_time} s)",
                out.display(),
                scenario.name
            );
            std::process::ExitCode::SUCCESS
        }
        Err(e) => crate::fail(1, &e),
    }
}
