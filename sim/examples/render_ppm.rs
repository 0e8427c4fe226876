//! Renders a scenario's first frame to a PPM file (colour) for a quick look:
//!   cargo run -p proact-sim --example render_ppm -- config/scenarios/S7.toml out.ppm
#![allow(clippy::print_stdout)]

use std::io::Write;
use std::path::Path;

use proact_model::camera::Camera;
use proact_sim::render::{Frame, Renderer};
use proact_sim::scenario::Scenario;
use proact_sim::world::World;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let (Some(scenario), Some(out)) = (args.get(1), args.get(2)) else {
        return Err("usage: render_ppm SCENARIO.toml OUT.ppm".into());
    };
    let s = Scenario::load(Path::new(scenario))?;
    let w = World::new(&s, 30.0);
    let cam = Camera::default_tabletop();
    let mut r = Renderer::new(cam, 0.0, 0);
    let mut f = Frame::new(cam.width, cam.height);
    r.render(&w, &mut f);
    let mut file = std::fs::File::create(out)?;
    write!(file, "P6\n{} {}\n255\n", f.width, f.height)?;
    file.write_all(&f.rgb)?;
    println!("wrote {out}");
    Ok(())
}
