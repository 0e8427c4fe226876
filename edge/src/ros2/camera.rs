//! [`CameraSource`] over ROS 2: a colour image (`rgb8`/`bgr8`), the depth
//! image aligned to it (`16UC1` millimetres or `32FC1` metres) and the
//! colour CameraInfo, paired by stamp within `ros2.sync_tolerance_ms`.
//! Messages arrive on Zenoh threads into a small inbox; `next` takes the
//! newest pair and never waits. A colour frame superseded before it was
//! handed out is counted as dropped. The camera's pose in the base frame
//! comes from `/tf_static` (the chain from the base frame to the
//! CameraInfo's frame) when published, else from the workcell.
//!
//! Against `proact sim-robot`, `ros2.sim_truth_topic` names the simulator's
//! instance buffer (`32SC1`, same stamp as the colour frame) and its labels
//! (`{topic}/labels`, std_msgs/String JSON `{"object_base": N, "labels":
//! {"uid": "label"}}`): the sim segmenter then reads them, exactly as it
//! reads the in-process simulated camera. A real camera has neither.

use std::collections::{HashMap, VecDeque};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use proact_model::camera::Camera;
use proact_ros2::keys::Qos;
use proact_ros2::msg::{CameraInfo, Image, StringMsg, TfMessage, TransformStamped};
use proact_ros2::node::{Node, Subscription};

use crate::camera::{CameraSource, Capture, Frame};
use crate::config::Ros2Raw;
use crate::perception::segment::{FrameView, SimTruth};
use crate::runner::{Clock, SystemClock};

/// Counters of what the camera received and what it could not use.
#[derive(Debug, Default)]
pub struct CameraStats {
    pub colour_in: AtomicU64,
    pub depth_in: AtomicU64,
    pub handed_out: AtomicU64,
    /// Colour frames superseded before they were handed out.
    pub dropped: AtomicU64,
    /// Messages refused (bad encoding, sizes, truncated CDR).
    pub refused: AtomicU64,
}

/// A received image with its stamp in nanoseconds and on the agent clock.
#[derive(Debug)]
struct Stamped {
    ns: i64,
    agent_s: f64,
    image: Image,
}

#[derive(Debug, Default)]
struct Inbox {
    colour: VecDeque<Stamped>,
    depth: VecDeque<Stamped>,
    /// The simulator's instance buffers (with `ros2.sim_truth_topic`).
    instance: VecDeque<Stamped>,
    /// Object uid → label, as the simulator announced them.
    labels: HashMap<u32, &'static str>,
    object_base: u32,
    info: Option<CameraInfo>,
    /// child frame → its transform from the parent.
    tf: HashMap<String, TransformStamped>,
    /// The latest reason a message was refused.
    error: Option<String>,
}

const KEEP: usize = 4;

fn stamp_ns(i: &Image) -> i64 {
    i64::from(i.header.stamp.sec) * 1_000_000_000 + i64::from(i.header.stamp.nanosec)
}

/// The camera model of `info` at `base_from_camera`.
pub fn camera_from_info(info: &CameraInfo, base_from_camera: Isometry3<f64>) -> Camera {
    Camera {
        width: info.width,
        height: info.height,
        fx: info.k[0],
        fy: info.k[4],
        cx: info.k[2],
        cy: info.k[5],
        base_from_camera,
    }
}

fn iso(t: &TransformStamped) -> Isometry3<f64> {
    let [x, y, z] = t.translation;
    let [qx, qy, qz, qw] = t.rotation;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_quaternion(Quaternion::new(qw, qx, qy, qz)),
    )
}

/// The pose of `frame` in `base` through the `/tf_static` transforms
/// (child frame → transform from its parent), if they chain there.
pub fn pose_in(
    tf: &HashMap<String, TransformStamped>,
    frame: &str,
    base: &str,
) -> Option<Isometry3<f64>> {
    let mut frame = frame.trim_start_matches('/').to_string();
    let mut pose = Isometry3::identity();
    for _ in 0..32 {
        if frame == base {
            return Some(pose);
        }
        let t = tf.get(&frame)?;
        pose = iso(t) * pose;
        frame = t.header.frame_id.trim_start_matches('/').to_string();
    }
    None
}

/// The camera of `info`, posed by `/tf_static` when it chains to `base`
/// (`true`), else at `fallback`.
pub fn camera_of(
    info: &CameraInfo,
    tf: &HashMap<String, TransformStamped>,
    base: &str,
    fallback: Isometry3<f64>,
) -> (Camera, bool) {
    match pose_in(tf, &info.header.frame_id, base) {
        Some(p) => (camera_from_info(info, p), true),
        None => (camera_from_info(info, fallback), false),
    }
}

/// The RealSense-style camera on the ROS 2 graph.
pub struct Ros2Camera {
    cfg: Ros2Raw,
    inbox: Arc<Mutex<Inbox>>,
    pub stats: Arc<CameraStats>,
    _subs: Vec<Subscription>,
    /// The camera the agent works with (intrinsics checked against each
    /// CameraInfo).
    camera: Camera,
    rgb: Vec<u8>,
    depth: Vec<f32>,
    /// With `ros2.sim_truth_topic`: the instance buffer and labels.
    truth: Option<(Vec<u32>, HashMap<u32, &'static str>, u32)>,
    /// The stamp of the last frame handed out (an older one arriving late
    /// is not handed out).
    last_ns: i64,
    reported: Option<String>,
}

impl std::fmt::Debug for Ros2Camera {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ros2Camera")
            .field("colour", &self.cfg.color_topic)
            .finish_non_exhaustive()
    }
}

impl Ros2Camera {
    /// Subscribes to the colour, depth, CameraInfo and `/tf_static`
    /// topics on `node`; `camera` is the workcell's until CameraInfo and
    /// `/tf_static` say otherwise ([`Ros2Camera::camera`]).
    pub fn new(
        node: &Node,
        cfg: &Ros2Raw,
        camera: Camera,
        clock: SystemClock,
    ) -> Result<Self, String> {
        let inbox = Arc::new(Mutex::new(Inbox::default()));
        let stats = Arc::new(CameraStats::default());
        let mut subs = Vec::new();
        let err = |e: proact_ros2::node::Ros2Error| e.to_string();
        for (topic, colour) in [(&cfg.color_topic, true), (&cfg.depth_topic, false)] {
            let (inbox, stats, name) = (inbox.clone(), stats.clone(), topic.clone());
            subs.push(
                node.subscribe::<Image>(topic, Qos::SENSOR, move |m| {
                    let Ok(mut ib) = inbox.lock() else { return };
                    match m {
                        Ok(image) => {
                            let ns = stamp_ns(&image);
                            let age = (proact_ros2::keys::now_ns() - ns) as f64 * 1e-9;
                            let age = if (0.0..5.0).contains(&age) { age } else { 0.0 };
                            let s = Stamped {
                                ns,
                                agent_s: clock.now() - age,
                                image,
                            };
                            let q = if colour {
                                stats.colour_in.fetch_add(1, Ordering::Relaxed);
                                &mut ib.colour
                            } else {
                                stats.depth_in.fetch_add(1, Ordering::Relaxed);
                                &mut ib.depth
                            };
                            q.push_back(s);
                            while q.len() > KEEP {
                                q.pop_front();
                                if colour {
                                    stats.dropped.fetch_add(1, Ordering::Relaxed);
                                }
                            }
                        }
                        Err(e) => {
                            stats.refused.fetch_add(1, Ordering::Relaxed);
                            ib.error = Some(format!("{name}: {e}"));
                        }
                    }
                })
                .map_err(err)?,
            );
        }
        if !cfg.sim_truth_topic.is_empty() {
            let (ib, st, name) = (inbox.clone(), stats.clone(), cfg.sim_truth_topic.clone());
            subs.push(
                node.subscribe::<Image>(&cfg.sim_truth_topic, Qos::SENSOR, move |m| {
                    let Ok(mut ib) = ib.lock() else { return };
                    match m {
                        Ok(image) => {
                            ib.instance.push_back(Stamped {
                                ns: stamp_ns(&image),
                                agent_s: 0.0,
                                image,
                            });
                            while ib.instance.len() > KEEP {
                                ib.instance.pop_front();
                            }
                        }
                        Err(e) => {
                            st.refused.fetch_add(1, Ordering::Relaxed);
                            ib.error = Some(format!("{name}: {e}"));
                        }
                    }
                })
                .map_err(err)?,
            );
            let (ib, st) = (inbox.clone(), stats.clone());
            let name = format!("{}/labels", cfg.sim_truth_topic);
            subs.push(
                node.subscribe::<StringMsg>(&name.clone(), Qos::DEFAULT, move |m| {
                    let Ok(mut ib) = ib.lock() else { return };
                    match m
                        .map_err(|e| e.to_string())
                        .and_then(|m| parse_labels(&m.data))
                    {
                        Ok((base, labels)) => {
                            ib.object_base = base;
                            ib.labels.extend(labels);
                        }
                        Err(e) => {
                            st.refused.fetch_add(1, Ordering::Relaxed);
                            ib.error = Some(format!("{name}: {e}"));
                        }
                    }
                })
                .map_err(err)?,
            );
        }
        let (ib, st, name) = (inbox.clone(), stats.clone(), cfg.camera_info_topic.clone());
        subs.push(
            node.subscribe::<CameraInfo>(&cfg.camera_info_topic, Qos::SENSOR, move |m| {
                let Ok(mut ib) = ib.lock() else { return };
                match m {
                    Ok(info) => ib.info = Some(info),
                    Err(e) => {
                        st.refused.fetch_add(1, Ordering::Relaxed);
                        ib.error = Some(format!("{name}: {e}"));
                    }
                }
            })
            .map_err(err)?,
        );
        let (ib, st) = (inbox.clone(), stats.clone());
        subs.push(
            node.subscribe::<TfMessage>("/tf_static", Qos::LATCHED, move |m| {
                let Ok(mut ib) = ib.lock() else { return };
                match m {
                    Ok(tf) => {
                        for t in tf.transforms {
                            ib.tf.insert(t.child_frame_id.clone(), t);
                        }
                    }
                    Err(e) => {
                        st.refused.fetch_add(1, Ordering::Relaxed);
                        ib.error = Some(format!("/tf_static: {e}"));
                    }
                }
            })
            .map_err(err)?,
        );
        Ok(Self {
            cfg: cfg.clone(),
            inbox,
            stats,
            _subs: subs,
            camera,
            rgb: Vec::new(),
            depth: Vec::new(),
            truth: (!cfg.sim_truth_topic.is_empty()).then(|| (Vec::new(), HashMap::new(), 0)),
            last_ns: i64::MIN,
            reported: None,
        })
    }

    /// The camera as the graph describes it: CameraInfo's intrinsics and
    /// the `/tf_static` chain from the base frame to its frame (else the
    /// workcell's pose); `None` before the first CameraInfo.
    pub fn camera(&self) -> Option<(Camera, bool)> {
        let ib = self.inbox.lock().ok()?;
        let info = ib.info.as_ref()?;
        Some(camera_of(
            info,
            &ib.tf,
            &self.cfg.base_frame(),
            self.camera.base_from_camera,
        ))
    }

    /// Uses `camera` from now on (frames must match its size).
    pub fn set_camera(&mut self, camera: Camera) {
        self.camera = camera;
    }

    /// The latest reason a message could not be used.
    pub fn last_error(&self) -> Option<String> {
        self.inbox.lock().ok().and_then(|ib| ib.error.clone())
    }

    fn report(&mut self, why: String) {
        self.stats.refused.fetch_add(1, Ordering::Relaxed);
        if self.reported.as_ref() != Some(&why) {
            tracing::warn!("camera: {why}; holding on the last good frame");
            self.reported = Some(why.clone());
        }
        if let Ok(mut ib) = self.inbox.lock() {
            ib.error = Some(why);
        }
    }

    fn convert(&mut self, colour: &Image, depth: &Image) -> Result<(), String> {
        let size = (self.camera.width, self.camera.height);
        convert_pair(
            &self.cfg,
            size,
            colour,
            depth,
            &mut self.rgb,
            &mut self.depth,
        )
    }

    fn convert_instance(&mut self, i: &Image) -> Result<(), String> {
        let size = (self.camera.width, self.camera.height);
        match &mut self.truth {
            Some((buf, _, _)) => convert_instance(&self.cfg.sim_truth_topic, size, i, buf),
            None => Ok(()),
        }
    }
}

/// Converts a colour + depth pair of a `size` camera into RGB8 and metres
/// (`cfg` names the topics in errors).
pub fn convert_pair(
    cfg: &Ros2Raw,
    size: (u32, u32),
    colour: &Image,
    depth: &Image,
    rgb_out: &mut Vec<u8>,
    depth_out: &mut Vec<f32>,
) -> Result<(), String> {
    let (w, h) = size;
    for (what, i) in [("colour", colour), ("depth", depth)] {
        if (i.width, i.height) != (w, h) {
            return Err(format!(
                "{what} image is {}×{}, the camera is {w}×{h} (is depth aligned to colour?)",
                i.width, i.height
            ));
        }
        if i.is_bigendian != 0 {
            return Err(format!("{what} image is big-endian"));
        }
    }
    let n = (w * h) as usize;
    let bgr = match colour.encoding.as_str() {
        "rgb8" => false,
        "bgr8" => true,
        e => {
            return Err(format!(
                "{}: encoding {e:?} is not rgb8 or bgr8",
                cfg.color_topic
            ));
        }
    };
    let row = w as usize * 3;
    let step = colour.step as usize;
    if step < row || colour.data.len() < step * h as usize {
        return Err(format!(
            "{}: {} bytes with step {step} do not hold {w}×{h} rgb8",
            cfg.color_topic,
            colour.data.len()
        ));
    }
    rgb_out.resize(n * 3, 0);
    for y in 0..h as usize {
        let src = &colour.data[y * step..y * step + row];
        let dst = &mut rgb_out[y * row..(y + 1) * row];
        if bgr {
            for (d, s) in dst.chunks_exact_mut(3).zip(src.chunks_exact(3)) {
                d.copy_from_slice(&[s[2], s[1], s[0]]);
            }
        } else {
            dst.copy_from_slice(src);
        }
    }
    let (bpp, mm) = match depth.encoding.as_str() {
        "16UC1" | "mono16" => (2, true),
        "32FC1" => (4, false),
        e => {
            return Err(format!(
                "{}: encoding {e:?} is not 16UC1 (mm) or 32FC1 (m)",
                cfg.depth_topic
            ));
        }
    };
    let row = w as usize * bpp;
    let step = depth.step as usize;
    if step < row || depth.data.len() < step * h as usize {
        return Err(format!(
            "{}: {} bytes with step {step} do not hold {w}×{h} {}",
            cfg.depth_topic,
            depth.data.len(),
            depth.encoding
        ));
    }
    depth_out.resize(n, 0.0);
    for y in 0..h as usize {
        let src = &depth.data[y * step..y * step + row];
        let dst = &mut depth_out[y * w as usize..(y + 1) * w as usize];
        if mm {
            for (d, s) in dst.iter_mut().zip(src.chunks_exact(2)) {
                *d = f32::from(u16::from_le_bytes([s[0], s[1]])) * 1e-3;
            }
        } else {
            for (d, s) in dst.iter_mut().zip(src.chunks_exact(4)) {
                let v = f32::from_le_bytes([s[0], s[1], s[2], s[3]]);
                *d = if v.is_finite() && v > 0.0 { v } else { 0.0 };
            }
        }
    }
    Ok(())
}

/// The simulator's instance buffer (`32SC1` on `topic`) into `buf`.
pub fn convert_instance(
    topic: &str,
    size: (u32, u32),
    i: &Image,
    buf: &mut Vec<u32>,
) -> Result<(), String> {
    let (w, h) = size;
    if (i.width, i.height) != (w, h) {
        return Err(format!(
            "{topic}: the instance buffer is {}×{}, the camera is {w}×{h}",
            i.width, i.height
        ));
    }
    if i.encoding != "32SC1" || i.is_bigendian != 0 {
        return Err(format!(
            "{topic}: encoding {:?} is not little-endian 32SC1",
            i.encoding
        ));
    }
    let (row, step) = (w as usize * 4, i.step as usize);
    if step < row || i.data.len() < step * h as usize {
        return Err(format!(
            "{topic}: {} bytes with step {step} do not hold {w}×{h} 32SC1",
            i.data.len()
        ));
    }
    buf.resize((w * h) as usize, 0);
    for y in 0..h as usize {
        let src = &i.data[y * step..y * step + row];
        let dst = &mut buf[y * w as usize..(y + 1) * w as usize];
        for (d, s) in dst.iter_mut().zip(src.chunks_exact(4)) {
            *d = u32::try_from(i32::from_le_bytes([s[0], s[1], s[2], s[3]])).unwrap_or(0);
        }
    }
    Ok(())
}

/// The simulator's labels message: the instance base and uid → label.
pub type SimLabels = (u32, Vec<(u32, &'static str)>);

/// `{"object_base": N, "labels": {"uid": "label", ...}}`; labels are the
/// object library's (unknown ones are refused).
pub fn parse_labels(json: &str) -> Result<SimLabels, String> {
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Labels {
        object_base: u32,
        labels: std::collections::BTreeMap<u32, String>,
    }
    let l: Labels = serde_json::from_str(json).map_err(|e| format!("labels JSON: {e}"))?;
    let mut out = Vec::with_capacity(l.labels.len());
    for (uid, label) in l.labels {
        let kind = proact_model::objects::object(&label)
            .ok_or_else(|| format!("labels JSON: object {uid} has unknown label {label:?}"))?;
        out.push((uid, kind.label));
    }
    Ok((l.object_base, out))
}

impl CameraSource for Ros2Camera {
    fn next(&mut self) -> Option<Capture<'_>> {
        let tol = self.cfg.sync_tolerance_ms as i64 * 1_000_000;
        let truthful = self.truth.is_some();
        let (colour, depth, instance, info_size) = {
            let mut ib = self.inbox.lock().ok()?;
            let info_size = ib.info.as_ref().map(|i| (i.width, i.height))?;
            // The newest colour frame with a depth frame within tolerance.
            // (With the simulator's truth: and its instance buffer.)
            let nearest = |q: &VecDeque<Stamped>, ns: i64| {
                q.iter()
                    .enumerate()
                    .filter(|(_, d)| (d.ns - ns).abs() <= tol)
                    .min_by_key(|(_, d)| (d.ns - ns).abs())
                    .map(|(i, _)| i)
            };
            let pick = ib.colour.iter().enumerate().rev().find_map(|(ci, c)| {
                let di = nearest(&ib.depth, c.ns)?;
                let ii = if truthful {
                    Some(nearest(&ib.instance, c.ns)?)
                } else {
                    None
                };
                Some((ci, di, ii))
            })?;
            let (ci, di, ii) = pick;
            if ib.colour[ci].ns <= self.last_ns {
                return None;
            }
            let dropped = ci as u64;
            let colour = ib.colour.drain(..=ci).next_back()?;
            let depth = ib.depth.drain(..=di).next_back()?;
            let instance = ii.and_then(|ii| ib.instance.drain(..=ii).next_back());
            if let Some((_, labels, base)) = &mut self.truth {
                labels.extend(ib.labels.iter().map(|(k, v)| (*k, *v)));
                *base = ib.object_base;
            }
            self.stats.dropped.fetch_add(dropped, Ordering::Relaxed);
            (colour, depth, instance, info_size)
        };
        if info_size != (self.camera.width, self.camera.height) {
            self.report(format!(
                "{} says {}×{}, the camera is {}×{}",
                self.cfg.camera_info_topic,
                info_size.0,
                info_size.1,
                self.camera.width,
                self.camera.height
            ));
            return None;
        }
        if let Err(why) = self.convert(&colour.image, &depth.image) {
            self.report(why);
            return None;
        }
        if let Some(instance) = &instance
            && let Err(why) = self.convert_instance(&instance.image)
        {
            self.report(why);
            return None;
        }
        self.reported = None;
        self.last_ns = colour.ns;
        self.stats.handed_out.fetch_add(1, Ordering::Relaxed);
        Some(Capture::Frame(Frame {
            stamp_s: colour.agent_s,
            camera: &self.camera,
            view: FrameView {
                width: self.camera.width,
                height: self.camera.height,
                rgb: &self.rgb,
                depth: &self.depth,
                sim: self
                    .truth
                    .as_ref()
                    .map(|(instance, labels, object_base)| SimTruth {
                        instance,
                        labels,
                        region: None,
                        object_base: *object_base,
                    }),
            },
        }))
    }
}
