//! The one paced runner. A [`Cell`] is an agent with the ports it runs on
//! (the simulated rig, or [`HardwareCell`]: a real driver, camera and
//! clock); [`run`] steps it — as fast as it goes, waiting politely for a
//! planner that answers in wall-clock time, or in real time — until the
//! episode ends or a stop flag is raised, and after the episode keeps it
//! idle (perceiving, publishing, taking new goals) when asked to.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use proact_protocol::RobotId;

use crate::agent::{Agent, Io, Outcome, PlanLink};
use crate::camera::CameraSource;
use crate::driver::RobotDriver;

/// An agent with the ports it runs on.
pub trait Cell {
    /// Starts the episode.
    fn start(&mut self, link: &mut dyn PlanLink);
    /// One tick of the episode.
    fn step(&mut self, link: &mut dyn PlanLink);
    /// One tick after the episode: perception and the goal key go on.
    fn idle(&mut self, link: &mut dyn PlanLink);
    fn agent(&self) -> &Agent;
    /// Seconds per tick.
    fn tick_s(&self) -> f64;
    fn robot(&self) -> &RobotId;
    /// What the episode came to (a simulated cell scores it on the truth).
    fn outcome(&self) -> Outcome {
        self.agent().outcome().clone()
    }
    /// Nothing more will come from the cell's camera (a recording ended):
    /// the runner returns.
    fn exhausted(&self) -> bool {
        false
    }
}

/// How the runner spends the time between ticks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pacing {
    /// No waiting: the planner answers in process.
    Fastest,
    /// As fast as it goes, but a waiting agent sleeps 2 ms a tick so that
    /// its clock does not race ahead of a planner that answers in
    /// wall-clock time (over Zenoh).
    Simulated,
    /// One tick per tick period of wall-clock time.
    Realtime,
}

/// When the runner returns.
#[derive(Debug, Clone)]
pub enum Until {
    /// When the episode has finished.
    EpisodeEnd,
    /// When the flag is raised; after the episode the cell idles (new goals
    /// on the goal key start planning again) in real time.
    Stopped(Arc<AtomicBool>),
    /// The episode's end or the flag, whichever comes first. An agent
    /// with no goal yet idles until one arrives on the goal key and its
    /// episode ends.
    EpisodeEndOr(Arc<AtomicBool>),
}

/// Starts the episode and steps `cell` until `until`; `each` runs after
/// every tick (progress bars, live views).
pub fn run<C: Cell + ?Sized, L: PlanLink>(
    cell: &mut C,
    link: &mut L,
    pacing: Pacing,
    until: &Until,
    mut each: impl FnMut(&C, &mut L),
) {
    let tick = Duration::from_secs_f64(cell.tick_s().max(1e-4));
    cell.start(link);
    each(cell, link);
    loop {
        let stopped = match until {
            Until::EpisodeEnd => false,
            Until::Stopped(f) | Until::EpisodeEndOr(f) => f.load(Ordering::SeqCst),
        };
        let idle = cell.agent().finished();
        let done = match until {
            Until::EpisodeEnd => idle,
            Until::EpisodeEndOr(_) => cell.agent().episode_over(),
            Until::Stopped(_) => false,
        };
        if stopped || done || cell.exhausted() {
            break;
        }
        let t0 = Instant::now();
        if idle {
            cell.idle(link);
        } else {
            cell.step(link);
        }
        each(cell, link);
        if pacing == Pacing::Realtime || idle {
            if let Some(rest) = tick.checked_sub(t0.elapsed()) {
                std::thread::sleep(rest);
            }
        } else if pacing == Pacing::Simulated && cell.agent().waiting() {
            std::thread::sleep(Duration::from_millis(2));
        }
    }
}

/// A clock in seconds.
pub trait Clock {
    fn now(&self) -> f64;
}

/// Wall-clock seconds since the clock was made.
#[derive(Debug, Clone, Copy)]
pub struct SystemClock(Instant);

impl Default for SystemClock {
    fn default() -> Self {
        Self(Instant::now())
    }
}

impl Clock for SystemClock {
    fn now(&self) -> f64 {
        self.0.elapsed().as_secs_f64()
    }
}

/// An agent on real (or any outside) ports: a robot driver, a camera and a
/// clock owned here.
pub struct HardwareCell {
    pub agent: Agent,
    pub driver: Box<dyn RobotDriver + Send>,
    pub camera: Box<dyn CameraSource + Send>,
    pub clock: Box<dyn Clock + Send>,
}

impl std::fmt::Debug for HardwareCell {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HardwareCell")
            .field("agent", &self.agent)
            .finish_non_exhaustive()
    }
}

impl HardwareCell {
    fn io<'a>(
        driver: &'a mut (dyn RobotDriver + Send),
        camera: &'a mut (dyn CameraSource + Send),
        link: &'a mut dyn PlanLink,
    ) -> Io<'a> {
        Io {
            driver,
            camera,
            link,
        }
    }
}

impl Cell for HardwareCell {
    fn start(&mut self, link: &mut dyn PlanLink) {
        let now = self.clock.now();
        let mut io = Self::io(self.driver.as_mut(), self.camera.as_mut(), link);
        self.agent.start(now, &mut io);
    }

    fn step(&mut self, link: &mut dyn PlanLink) {
        let now = self.clock.now();
        let mut io = Self::io(self.driver.as_mut(), self.camera.as_mut(), link);
        self.agent.step(now, &mut io);
    }

    fn idle(&mut self, link: &mut dyn PlanLink) {
        let now = self.clock.now();
        let mut io = Self::io(self.driver.as_mut(), self.camera.as_mut(), link);
        self.agent.idle(now, &mut io);
    }

    fn agent(&self) -> &Agent {
        &self.agent
    }

    fn tick_s(&self) -> f64 {
        1.0 / self.agent.config().tick_hz
    }

    fn robot(&self) -> &RobotId {
        &self.agent.config().robot
    }

    fn exhausted(&self) -> bool {
        self.camera.exhausted()
    }
}
