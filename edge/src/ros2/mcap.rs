//! [`CameraSource`] over a rosbag2 MCAP recording (`edge.camera = "mcap"`):
//! the colour, aligned depth and CameraInfo topics of `[ros2]` (and
//! `/tf_static`, and the simulator's instance buffer when
//! `ros2.sim_truth_topic` is set), `ros2msg` schemas and `cdr` messages,
//! replayed at the recorded pace or as fast as they are read. The file is
//! streamed record by record (chunked and zstd/lz4-compressed recordings
//! too), never loaded whole. A recording that does not hold what the camera
//! needs is an error that names the file and the topic.

use std::collections::{HashMap, VecDeque};
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader};
use proact_model::camera::Camera;
use proact_ros2::msg::{
    CameraInfo, Image, Payload, StringMsg, TfMessage, TransformStamped, decode,
};

use super::camera::{camera_of, convert_instance, convert_pair, parse_labels};
use crate::camera::{CameraSource, Capture, Frame};
use crate::config::Ros2Raw;
use crate::driver::{DriverError, GripStatus, JointState, MotionStatus, RobotDriver};
use crate::motion::{Grip, JointPath};
use crate::perception::segment::{FrameView, SimTruth};
use crate::runner::{Clock, SystemClock};

/// How fast a recording is replayed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Pace {
    /// At the pace it was recorded (log times against the wall clock).
    #[default]
    Recorded,
    /// Every frame, as fast as the reader asks for them.
    Fastest,
}

/// Which of the camera's topics a channel carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Topic {
    Colour,
    Depth,
    Info,
    Tf,
    Instance,
    Labels,
}

impl Topic {
    fn schema(self) -> &'static str {
        match self {
            Topic::Colour | Topic::Depth | Topic::Instance => "sensor_msgs/msg/Image",
            Topic::Info => "sensor_msgs/msg/CameraInfo",
            Topic::Tf => "tf2_msgs/msg/TFMessage",
            Topic::Labels => "std_msgs/msg/String",
        }
    }
}

/// An image with its header stamp (ns) and its log time (ns).
#[derive(Debug)]
struct Stamped {
    ns: i64,
    log: u64,
    image: Image,
}

const KEEP: usize = 4;

/// The `.mcap` file of `path`: the file itself, or the one in a rosbag2
/// bag folder (the first by name when a split bag has several).
pub fn mcap_file(path: &Path) -> Result<PathBuf, String> {
    if !path.is_dir() {
        return Ok(path.to_path_buf());
    }
    let mut found: Vec<PathBuf> = std::fs::read_dir(path)
        .map_err(|e| format!("{}: {e}", path.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    found.sort();
    match found.first() {
        None => Err(format!(
            "{}: no .mcap file in the bag folder",
            path.display()
        )),
        Some(first) => {
            if found.len() > 1 {
                tracing::warn!(
                    "{}: {} .mcap files (a split bag); replaying {}",
                    path.display(),
                    found.len(),
                    first.display()
                );
            }
            Ok(first.clone())
        }
    }
}

/// A rosbag2 MCAP recording as a camera.
pub struct McapCamera {
    cfg: Ros2Raw,
    path: PathBuf,
    file: File,
    reader: LinearReader,
    /// Schema id → (name, encoding).
    schemas: HashMap<u16, (String, String)>,
    /// Channel id → what it carries (channels we do not read are absent).
    channels: HashMap<u16, Topic>,
    /// Every topic in the file so far, for errors.
    seen_topics: Vec<String>,
    colour: VecDeque<Stamped>,
    depth: VecDeque<Stamped>,
    instance: VecDeque<Stamped>,
    info: Option<CameraInfo>,
    tf: HashMap<String, TransformStamped>,
    labels: HashMap<u32, &'static str>,
    object_base: u32,
    /// The first message's log time, and when the replay began (clock).
    t0_log: Option<u64>,
    t0_wall: Option<f64>,
    clock: SystemClock,
    pace: Pace,
    /// The end of the file was reached.
    ended: bool,
    /// Why the recording cannot be replayed further.
    failed: Option<String>,
    camera: Camera,
    rgb: Vec<u8>,
    depth_m: Vec<f32>,
    truth: Option<Vec<u32>>,
    last_ns: i64,
    /// Frames handed out, colour frames passed over (recorded pace), and
    /// messages refused.
    pub handed_out: u64,
    pub dropped: u64,
    pub refused: u64,
    /// The latest reason a frame was refused.
    pub last_error: Option<String>,
}

impl std::fmt::Debug for McapCamera {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("McapCamera")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

impl McapCamera {
    /// Opens `path`; `camera` is the workcell's until the recording's
    /// CameraInfo and `/tf_static` say otherwise ([`McapCamera::camera`]).
    pub fn open(
        path: &Path,
        cfg: &Ros2Raw,
        camera: Camera,
        pace: Pace,
        clock: SystemClock,
    ) -> Result<Self, String> {
        let path = &mcap_file(path)?;
        let file = File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
        Ok(Self {
            cfg: cfg.clone(),
            path: path.to_path_buf(),
            file,
            reader: LinearReader::new(),
            schemas: HashMap::new(),
            channels: HashMap::new(),
            seen_topics: Vec::new(),
            colour: VecDeque::new(),
            depth: VecDeque::new(),
            instance: VecDeque::new(),
            info: None,
            tf: HashMap::new(),
            labels: HashMap::new(),
            object_base: 0,
            t0_log: None,
            t0_wall: None,
            clock,
            pace,
            ended: false,
            failed: None,
            camera,
            rgb: Vec::new(),
            depth_m: Vec::new(),
            truth: (!cfg.sim_truth_topic.is_empty()).then(Vec::new),
            last_ns: i64::MIN,
            handed_out: 0,
            dropped: 0,
            refused: 0,
            last_error: None,
        })
    }

    /// The camera as the recording describes it (CameraInfo, `/tf_static`
    /// else the workcell's pose), reading ahead until its first CameraInfo;
    /// an error if the recording has none.
    pub fn camera(&mut self) -> Result<(Camera, bool), String> {
        while self.info.is_none() {
            self.failed()?;
            if self.ended {
                return Err(format!(
                    "{}: no CameraInfo on {} (the recording has {})",
                    self.path.display(),
                    self.cfg.camera_info_topic,
                    self.topics()
                ));
            }
            self.read_one();
        }
        let info = self.info.as_ref().ok_or("no CameraInfo")?;
        Ok(camera_of(
            info,
            &self.tf,
            &self.cfg.base_frame(),
            self.camera.base_from_camera,
        ))
    }

    /// Uses `camera` from now on (frames must match its size).
    pub fn set_camera(&mut self, camera: Camera) {
        self.camera = camera;
    }

    /// The recording ended (every frame in it was read).
    pub fn ended(&self) -> bool {
        self.ended
    }

    /// Why the recording cannot be replayed further.
    pub fn failed(&self) -> Result<(), String> {
        match &self.failed {
            Some(e) => Err(e.clone()),
            None => Ok(()),
        }
    }

    /// Seconds of recording from its first message to `log` (ns).
    fn rel_s(&self, log: u64) -> f64 {
        log.saturating_sub(self.t0_log.unwrap_or(log)) as f64 * 1e-9
    }

    fn topics(&self) -> String {
        if self.seen_topics.is_empty() {
            "no topics".into()
        } else {
            self.seen_topics.join(", ")
        }
    }

    fn topic_of(&self, name: &str) -> Option<Topic> {
        let c = &self.cfg;
        let truth = !c.sim_truth_topic.is_empty();
        let labels = format!("{}/labels", c.sim_truth_topic);
        if name == c.color_topic {
            Some(Topic::Colour)
        } else if name == c.depth_topic {
            Some(Topic::Depth)
        } else if name == c.camera_info_topic {
            Some(Topic::Info)
        } else if name == "/tf_static" {
            Some(Topic::Tf)
        } else if truth && name == c.sim_truth_topic {
            Some(Topic::Instance)
        } else if truth && name == labels {
            Some(Topic::Labels)
        } else {
            None
        }
    }

    fn fail(&mut self, why: String) {
        if self.failed.is_none() {
            tracing::error!("camera: {why}");
            self.failed = Some(why);
        }
    }

    /// Reads the next record (more bytes from the file when the reader
    /// asks); returns the log time of a message it took, if it was one.
    fn read_one(&mut self) -> Option<u64> {
        if self.ended || self.failed.is_some() {
            return None;
        }
        // The record borrows the reader's buffer while the camera takes it.
        let mut reader = std::mem::replace(&mut self.reader, LinearReader::new());
        let out = self.read_with(&mut reader);
        self.reader = reader;
        out
    }

    fn read_with(&mut self, reader: &mut LinearReader) -> Option<u64> {
        loop {
            match reader.next_event() {
                None => {
                    self.ended = true;
                    return None;
                }
                Some(Err(e)) => {
                    self.fail(format!(
                        "{}: not a readable MCAP file: {e}",
                        self.path.display()
                    ));
                    return None;
                }
                Some(Ok(LinearReadEvent::ReadRequest(n))) => {
                    let buf = reader.insert(n);
                    match self.file.read(buf) {
                        Ok(read) => reader.notify_read(read),
                        Err(e) => {
                            self.fail(format!("{}: {e}", self.path.display()));
                            return None;
                        }
                    }
                }
                Some(Ok(LinearReadEvent::Record { data, opcode })) => {
                    let record = match mcap::parse_record(opcode, data) {
                        Ok(r) => r,
                        Err(e) => {
                            let why = format!("{}: a bad record: {e}", self.path.display());
                            self.fail(why);
                            return None;
                        }
                    };
                    return self.take(record);
                }
            }
        }
    }

    fn take(&mut self, record: Record<'_>) -> Option<u64> {
        match record {
            Record::Schema { header, .. } => {
                self.schemas
                    .insert(header.id, (header.name, header.encoding));
                None
            }
            Record::Channel(ch) => {
                self.seen_topics.push(ch.topic.clone());
                let topic = self.topic_of(&ch.topic)?;
                let schema = self.schemas.get(&ch.schema_id).cloned();
                let why = match &schema {
                    _ if ch.message_encoding != "cdr" => {
                        Some(format!("messages are {:?}, not cdr", ch.message_encoding))
                    }
                    None => Some(format!("schema {} is not in the file", ch.schema_id)),
                    Some((name, enc)) if name != topic.schema() || enc != "ros2msg" => {
                        Some(format!(
                            "its schema is {name} ({enc}); expected {} (ros2msg)",
                            topic.schema()
                        ))
                    }
                    Some(_) => None,
                };
                match why {
                    Some(why) => {
                        let msg = format!("{}: topic {}: {why}", self.path.display(), ch.topic);
                        self.fail(msg);
                    }
                    None => {
                        self.channels.insert(ch.id, topic);
                    }
                }
                None
            }
            Record::Message { header, data } => {
                let log = header.log_time;
                self.t0_log.get_or_insert(log);
                let topic = *self.channels.get(&header.channel_id)?;
                self.message(topic, log, &data);
                Some(log)
            }
            _ => None,
        }
    }

    fn message(&mut self, topic: Topic, log: u64, data: &[u8]) {
        fn dec<P: Payload>(d: &[u8]) -> Result<P, String> {
            decode::<P>(d).map_err(|e| e.to_string())
        }
        let r: Result<(), String> = (|| {
            match topic {
                Topic::Colour | Topic::Depth | Topic::Instance => {
                    let image: Image = dec(data)?;
                    let ns = i64::from(image.header.stamp.sec) * 1_000_000_000
                        + i64::from(image.header.stamp.nanosec);
                    let q = match topic {
                        Topic::Colour => &mut self.colour,
                        Topic::Depth => &mut self.depth,
                        _ => &mut self.instance,
                    };
                    q.push_back(Stamped { ns, log, image });
                    while q.len() > KEEP {
                        q.pop_front();
                        if topic == Topic::Colour {
                            self.dropped += 1;
                        }
                    }
                }
                Topic::Info => self.info = Some(dec(data)?),
                Topic::Tf => {
                    let tf: TfMessage = dec(data)?;
                    for t in tf.transforms {
                        self.tf.insert(t.child_frame_id.clone(), t);
                    }
                }
                Topic::Labels => {
                    let m: StringMsg = dec(data)?;
                    let (base, labels) = parse_labels(&m.data)?;
                    self.object_base = base;
                    self.labels.extend(labels);
                }
            }
            Ok(())
        })();
        if let Err(e) = r {
            self.refused += 1;
            let topic = match topic {
                Topic::Colour => &self.cfg.color_topic,
                Topic::Depth => &self.cfg.depth_topic,
                Topic::Info => &self.cfg.camera_info_topic,
                Topic::Instance | Topic::Labels => &self.cfg.sim_truth_topic,
                Topic::Tf => "/tf_static",
            };
            let why = format!("{topic}: {e}");
            tracing::warn!("camera: {why}");
            self.last_error = Some(why);
        }
    }

    /// The newest colour frame (after the last one handed out) with depth
    /// (and instance buffer) within the sync tolerance: queue indices.
    fn pair(&self) -> Option<(usize, usize, Option<usize>)> {
        let tol = self.cfg.sync_tolerance_ms as i64 * 1_000_000;
        let nearest = |q: &VecDeque<Stamped>, ns: i64| {
            q.iter()
                .enumerate()
                .filter(|(_, d)| (d.ns - ns).abs() <= tol)
                .min_by_key(|(_, d)| (d.ns - ns).abs())
                .map(|(i, _)| i)
        };
        self.colour
            .iter()
            .enumerate()
            .rev()
            .filter(|(_, c)| c.ns > self.last_ns)
            .find_map(|(ci, c)| {
                let di = nearest(&self.depth, c.ns)?;
                let ii = match self.truth {
                    Some(_) => Some(nearest(&self.instance, c.ns)?),
                    None => None,
                };
                Some((ci, di, ii))
            })
    }
}

impl CameraSource for McapCamera {
    fn exhausted(&self) -> bool {
        (self.ended || self.failed.is_some()) && self.pair().is_none()
    }

    fn next(&mut self) -> Option<Capture<'_>> {
        let now = self.clock.now();
        let t0_wall = *self.t0_wall.get_or_insert(now);
        match self.pace {
            Pace::Fastest => {
                // Read until a pair is complete (or the file ends).
                while self.pair().is_none() && !self.ended && self.failed.is_none() {
                    self.read_one();
                }
            }
            Pace::Recorded => {
                // Read what was recorded up to now on the replay's clock.
                let due = now - t0_wall;
                loop {
                    if self.ended || self.failed.is_some() {
                        break;
                    }
                    match self.read_one() {
                        Some(log) if self.rel_s(log) > due => break,
                        _ => {}
                    }
                }
            }
        }
        let (ci, di, ii) = self.pair()?;
        let dropped = self
            .colour
            .iter()
            .take(ci)
            .filter(|c| c.ns > self.last_ns)
            .count();
        self.dropped += dropped as u64;
        let colour = self.colour.drain(..=ci).next_back()?;
        let depth = self.depth.drain(..=di).next_back()?;
        let instance = ii.and_then(|ii| self.instance.drain(..=ii).next_back());
        self.last_ns = colour.ns;
        let size = (self.camera.width, self.camera.height);
        if let Some(info) = &self.info
            && (info.width, info.height) != size
        {
            let why = format!(
                "{} says {}×{}, the camera is {}×{}",
                self.cfg.camera_info_topic, info.width, info.height, size.0, size.1
            );
            self.refused += 1;
            self.last_error = Some(why);
            return None;
        }
        let mut r = convert_pair(
            &self.cfg,
            size,
            &colour.image,
            &depth.image,
            &mut self.rgb,
            &mut self.depth_m,
        );
        if r.is_ok()
            && let (Some(buf), Some(i)) = (&mut self.truth, &instance)
        {
            r = convert_instance(&self.cfg.sim_truth_topic, size, &i.image, buf);
        }
        if let Err(why) = r {
            tracing::warn!("camera: {why}");
            self.refused += 1;
            self.last_error = Some(why);
            return None;
        }
        self.handed_out += 1;
        let stamp_s = match self.pace {
            Pace::Fastest => self.rel_s(colour.log),
            Pace::Recorded => t0_wall + self.rel_s(colour.log),
        };
        Some(Capture::Frame(Frame {
            stamp_s,
            camera: &self.camera,
            view: FrameView {
                width: self.camera.width,
                height: self.camera.height,
                rgb: &self.rgb,
                depth: &self.depth_m,
                sim: self.truth.as_ref().map(|instance| SimTruth {
                    instance,
                    labels: &self.labels,
                    region: None,
                    object_base: self.object_base,
                }),
            },
        }))
    }
}

/// The arm of a replayed recording: there is none to command. The joint
/// state is a fault, so the agent holds (`robot_holding`) while perception,
/// the monitor and the state/image/event publications run on the recorded
/// frames; every command is refused.
#[derive(Debug, Clone)]
pub struct NoArm {
    why: String,
}

impl NoArm {
    /// The arm of the recording at `path`.
    pub fn new(path: &Path) -> Self {
        Self {
            why: format!("replaying {}: there is no arm to command", path.display()),
        }
    }
}

impl RobotDriver for NoArm {
    fn joint_state(&self) -> Result<JointState, DriverError> {
        Err(DriverError::Fault(self.why.clone()))
    }
    fn follow(&mut self, _path: std::sync::Arc<JointPath>) -> Result<(), DriverError> {
        Err(DriverError::Rejected(self.why.clone()))
    }
    fn motion_status(&mut self) -> Result<MotionStatus, DriverError> {
        Ok(MotionStatus::Idle)
    }
    fn grip(&mut self, _g: Grip) -> Result<(), DriverError> {
        Err(DriverError::Rejected(self.why.clone()))
    }
    fn grip_status(&mut self) -> Result<GripStatus, DriverError> {
        Ok(GripStatus::Idle)
    }
    fn grasped(&self) -> bool {
        false
    }
}
