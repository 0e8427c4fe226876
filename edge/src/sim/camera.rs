//! The simulated RGB-D camera behind the [`CameraSource`] port: renders the
//! world into a frame when one is due and hands perception a view of it,
//! with the instance buffer the sim segmenter reads (and nothing else of
//! the simulator's truth). As a perfect observer it hands over the ground
//! truth instead.

use std::collections::HashMap;

use proact_model::camera::Camera;
use proact_protocol::{EnvState, RobotId};
use proact_sim::render::{Frame, OBJECT_BASE, Renderer};
use proact_sim::world::World;

use crate::camera::{CameraSource, Capture, Frame as CameraFrame};
use crate::perception::segment::{FrameView, SimTruth};

/// Renderer + frame buffer + the label of each simulated object.
#[derive(Debug)]
pub struct SimCamera {
    renderer: Renderer,
    frame: Frame,
    labels: HashMap<u32, &'static str>,
    stamp_s: f64,
    /// A capture not yet handed out.
    fresh: bool,
    /// A perfect observer: the truth instead of pixels.
    truth: Option<EnvState>,
}

impl SimCamera {
    pub fn new(camera: Camera, depth_noise_m: f64, seed: u64) -> Self {
        Self {
            renderer: Renderer::new(camera, depth_noise_m, seed),
            frame: Frame::new(camera.width, camera.height),
            labels: HashMap::new(),
            stamp_s: 0.0,
            fresh: false,
            truth: None,
        }
    }

    pub fn camera(&self) -> &Camera {
        &self.renderer.camera
    }

    /// The latest rendered frame.
    pub fn frame(&self) -> &Frame {
        &self.frame
    }

    /// Renders the world as it is now.
    pub fn capture(&mut self, world: &World) {
        self.renderer.render(world, &mut self.frame);
        self.labels.clear();
        self.labels
            .extend(world.objects.iter().map(|o| (o.uid, o.kind.label)));
        self.stamp_s = world.time;
        self.fresh = true;
    }

    /// Hands over the world's ground truth as the next capture.
    pub fn observe_truth(&mut self, world: &World, robot: &RobotId) {
        self.truth = Some(world.truth(robot, world.tick));
    }

    /// The latest capture as perception sees it.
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
                object_base: OBJECT_BASE,
            }),
        }
    }
}

impl CameraSource for SimCamera {
    fn next(&mut self) -> Option<Capture<'_>> {
        if let Some(s) = self.truth.take() {
            return Some(Capture::State(s));
        }
        if !self.fresh {
            return None;
        }
        self.fresh = false;
        Some(Capture::Frame(CameraFrame {
            stamp_s: self.stamp_s,
            camera: &self.renderer.camera,
            view: self.view(),
        }))
    }
}
