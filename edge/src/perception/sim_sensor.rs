//! The simulated RGB-D camera as a sensor: renders the world into a frame
//! and hands perception a [`FrameView`] of it, with the instance buffer the
//! sim segmenter reads (and nothing else of the simulator's truth).

use std::collections::HashMap;

use proact_sim::camera::Camera;
use proact_sim::render::{Frame, Renderer};
use proact_sim::world::World;

use crate::perception::segment::{FrameView, SimTruth};

/// Renderer + frame buffer + the label of each simulated object.
#[derive(Debug)]
pub struct SimSensor {
    renderer: Renderer,
    pub frame: Frame,
    labels: HashMap<u32, &'static str>,
}

impl SimSensor {
    pub fn new(camera: Camera, depth_noise_m: f64, seed: u64) -> Self {
        Self {
            renderer: Renderer::new(camera, depth_noise_m, seed),
            frame: Frame::new(camera.width, camera.height),
            labels: HashMap::new(),
        }
    }

    pub fn camera(&self) -> &Camera {
        &self.renderer.camera
    }

    /// Captures the world as it is now.
    pub fn capture(&mut self, world: &World) {
        self.renderer.render(world, &mut self.frame);
        self.labels.clear();
        self.labels
            .extend(world.objects.iter().map(|o| (o.uid, o.kind.label)));
    }

    /// The latest capture.
    pub fn view(&self) -> FrameView<'_> {
        FrameView {
            width: self.frame.width,
            height: self.frame.height,
            rgb: &self.frame.rgb,
            depth: &self.frame.depth,
            sim: Some(SimTruth {
                instance: &self.frame.instance,
                labels: &self.labels,
                region: self.frame.moving_region(),
            }),
        }
    }
}
