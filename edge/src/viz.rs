//! What an episode looks like, for Foxglove: one `foxglove::Context` whose
//! channels go to every sink attached to it — an MCAP file (`--record`),
//! the live WebSocket server (`--foxglove`), or both.
//!
//! Channels (contract §6), for robot `r`:
//! - `/robots/r/state`, `/robots/r/events`, `/robots/r/plan`,
//!   `/planner/requests`, `/planner/replies`: the protocol's JSON messages
//!   with their JSON Schemas (docs/schemas);
//! - `/robots/r/camera/image` (`foxglove.CompressedImage`, the raw camera
//!   frame as JPEG) and `/robots/r/camera/annotations`
//!   (`foxglove.ImageAnnotations`: each tracked object's box and ID);
//! - `/robots/r/scene` (`foxglove.SceneUpdate`: table, containers, the
//!   perceived objects with IDs and labels, the arm);
//! - `/tf` (`foxglove.FrameTransforms`: `base` → `camera`, `base` → `tcp`).
//!
//! Messages are stamped with the episode's simulated clock, offset to the
//! wall-clock time the episode started, so playback runs at simulated speed.

use std::sync::Arc;

use foxglove::messages::{
    Color, CompressedImage, CubePrimitive, FrameTransform, FrameTransforms, ImageAnnotations,
    LinePrimitive, Point2, Point3, PointsAnnotation, Pose, Quaternion, SceneEntity, SceneUpdate,
    TextAnnotation, TextPrimitive, Timestamp, TriangleListPrimitive, Vector3,
};
use foxglove::{Channel, Context, FoxgloveError, PartialMetadata, RawChannel, Schema};
use nalgebra::Isometry3;
use proact_model::arm;
use proact_model::objects;
use proact_protocol::{EnvState, Event, Plan, PlanReply, PlanRequest, RobotId};

use crate::agent::Agent;
use crate::perception::augment::{self, Encoding};

/// How often the camera and the scene are logged (per simulated second).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VizRates {
    pub state_hz: f64,
    pub image_hz: f64,
    pub scene_hz: f64,
}

impl Default for VizRates {
    fn default() -> Self {
        Self {
            state_hz: 10.0,
            image_hz: 5.0,
            scene_hz: 10.0,
        }
    }
}

/// One robot's channels on a Foxglove context.
#[derive(Debug)]
pub struct Viz {
    start_ns: u64,
    rates: VizRates,
    state: Arc<RawChannel>,
    events: Arc<RawChannel>,
    plan: Arc<RawChannel>,
    requests: Arc<RawChannel>,
    replies: Arc<RawChannel>,
    image: Channel<CompressedImage>,
    annotations: Channel<ImageAnnotations>,
    scene: Channel<SceneUpdate>,
    tf: Channel<FrameTransforms>,
    last: [Option<f64>; 3],
}

fn json_channel(
    ctx: &Arc<Context>,
    topic: &str,
    message: &str,
) -> Result<Arc<RawChannel>, FoxgloveError> {
    let schema = proact_protocol::schema::all()
        .into_iter()
        .find(|(n, _)| *n == message)
        .map(|(_, s)| s)
        .unwrap_or_else(|| "{}".into());
    ctx.channel_builder(topic)
        .message_encoding("json")
        .schema(Schema::new(
            format!("proact.{message}"),
            "jsonschema",
            schema.into_bytes(),
        ))
        .build_raw()
}

impl Viz {
    /// Declares robot `robot`'s channels on `ctx`; `start_ns` is the wall
    /// time (ns since the epoch) that simulated time 0 maps to.
    pub fn new(
        ctx: &Arc<Context>,
        robot: &RobotId,
        start_ns: u64,
        rates: VizRates,
    ) -> Result<Self, FoxgloveError> {
        let r = robot.as_str();
        Ok(Self {
            start_ns,
            rates,
            state: json_channel(ctx, &format!("/robots/{r}/state"), "EnvState")?,
            events: json_channel(ctx, &format!("/robots/{r}/events"), "Event")?,
            plan: json_channel(ctx, &format!("/robots/{r}/plan"), "Plan")?,
            requests: json_channel(ctx, "/planner/requests", "PlanRequest")?,
            replies: json_channel(ctx, "/planner/replies", "PlanReply")?,
            image: ctx
                .channel_builder(format!("/robots/{r}/camera/image"))
                .build(),
            annotations: ctx
                .channel_builder(format!("/robots/{r}/camera/annotations"))
                .build(),
            scene: ctx.channel_builder(format!("/robots/{r}/scene")).build(),
            tf: ctx.channel_builder("/tf").build(),
            last: [None; 3],
        })
    }

    fn ns(&self, sim_s: f64) -> u64 {
        self.start_ns + (sim_s.max(0.0) * 1e9) as u64
    }

    fn stamp(&self, sim_s: f64) -> Timestamp {
        let ns = self.ns(sim_s);
        Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
    }

    fn put_json<T: serde::Serialize>(&self, ch: &RawChannel, sim_s: f64, msg: &T) {
        match serde_json::to_vec(msg) {
            Ok(bytes) => ch.log_with_meta(
                &bytes,
                PartialMetadata {
                    log_time: Some(self.ns(sim_s)),
                },
            ),
            Err(e) => tracing::warn!("recording {}: {e}", ch.topic()),
        }
    }

    pub fn event(&self, e: &Event) {
        self.put_json(&self.events, e.stamp_ms as f64 / 1e3, e);
    }

    pub fn plan(&self, p: &Plan, sim_s: f64) {
        self.put_json(&self.plan, sim_s, p);
    }

    pub fn request(&self, r: &PlanRequest, sim_s: f64) {
        self.put_json(&self.requests, sim_s, r);
    }

    pub fn reply(&self, r: &PlanReply, sim_s: f64) {
        self.put_json(&self.replies, sim_s, r);
    }

    fn due(&mut self, k: usize, hz: f64, t: f64) -> bool {
        let due = self.last[k].is_none_or(|l| t - l >= 1.0 / hz.max(1e-3) - 1e-9);
        if due {
            self.last[k] = Some(t);
        }
        due
    }

    /// After each agent step: the state, camera and scene when due.
    pub fn tick(&mut self, agent: &Agent) {
        let t = agent.now();
        let Some(state) = agent.latest_state() else {
            return;
        };
        if self.due(0, self.rates.state_hz, t) {
            self.put_json(&self.state, t, state);
        }
        if self.due(1, self.rates.image_hz, t) {
            self.camera(agent, t);
        }
        if self.due(2, self.rates.scene_hz, t) {
            self.scene(agent, state, t);
        }
    }

    fn camera(&self, agent: &Agent, t: f64) {
        let cam = agent.camera();
        let meta = PartialMetadata {
            log_time: Some(self.ns(t)),
        };
        match augment::encode(
            agent.camera_rgb(),
            cam.width,
            cam.height,
            Encoding::Jpeg { quality: 80 },
        ) {
            Ok(jpeg) => self.image.log_with_meta(
                &CompressedImage {
                    timestamp: Some(self.stamp(t)),
                    frame_id: "camera".into(),
                    data: jpeg.into(),
                    format: "jpeg".into(),
                },
                meta,
            ),
            Err(e) => tracing::warn!("recording the camera: {e}"),
        }
        let mut points = Vec::new();
        let mut texts = Vec::new();
        for tr in agent.tracks() {
            let Some((u0, v0, u1, v1)) = tr.mask.bbox() else {
                continue;
            };
            let (u0, v0, u1, v1) = (
                f64::from(u0),
                f64::from(v0),
                f64::from(u1) + 1.0,
                f64::from(v1) + 1.0,
            );
            points.push(PointsAnnotation {
                timestamp: Some(self.stamp(t)),
                r#type: 2, // LINE_LOOP
                points: [(u0, v0), (u1, v0), (u1, v1), (u0, v1)]
                    .into_iter()
                    .map(|(x, y)| Point2 { x, y })
                    .collect(),
                outline_color: Some(rgba(255, 220, 0, 1.0)),
                thickness: 2.0,
                ..PointsAnnotation::default()
            });
            texts.push(TextAnnotation {
                timestamp: Some(self.stamp(t)),
                position: Some(Point2 { x: u0, y: v0 - 2.0 }),
                text: format!("{} {}", tr.id, tr.label()),
                font_size: 14.0,
                text_color: Some(rgba(0, 0, 0, 1.0)),
                background_color: Some(rgba(255, 220, 0, 0.8)),
                ..TextAnnotation::default()
            });
        }
        self.annotations.log_with_meta(
            &ImageAnnotations {
                timestamp: Some(self.stamp(t)),
                points,
                texts,
                ..ImageAnnotations::default()
            },
            meta,
        );
    }

    fn scene(&self, agent: &Agent, state: &EnvState, t: f64) {
        let stamp = Some(self.stamp(t));
        let entity = |id: String| SceneEntity {
            timestamp: stamp,
            frame_id: "base".into(),
            id,
            frame_locked: false,
            ..SceneEntity::default()
        };
        let mut entities = Vec::new();

        let mut table = entity("table".into());
        table.cubes.push(CubePrimitive {
            pose: Some(pose(&Isometry3::translation(0.55, 0.0, -0.02))),
            size: Some(v3(1.4, 1.8, 0.04)),
            color: Some(rgba(150, 120, 92, 1.0)),
        });
        entities.push(table);

        for c in &state.containers {
            let color = agent
                .workcell()
                .containers
                .iter()
                .find(|s| s.id == c.id)
                .map_or([200, 200, 200], |s| s.color);
            let col = Some(rgba(color[0], color[1], color[2], 0.9));
            let (lo, hi) = (c.min, c.max);
            let w = 0.008;
            let (cx, cy) = ((lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0);
            let (sx, sy, sz) = (hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]);
            let mut e = entity(format!("container/{}", c.id));
            let mut cube = |x: f64, y: f64, z: f64, size: Vector3| {
                e.cubes.push(CubePrimitive {
                    pose: Some(pose(&Isometry3::translation(x, y, z))),
                    size: Some(size),
                    color: col,
                });
            };
            cube(cx, cy, lo[2] + w / 2.0, v3(sx, sy, w));
            cube(lo[0] + w / 2.0, cy, lo[2] + sz / 2.0, v3(w, sy, sz));
            cube(hi[0] - w / 2.0, cy, lo[2] + sz / 2.0, v3(w, sy, sz));
            cube(cx, lo[1] + w / 2.0, lo[2] + sz / 2.0, v3(sx, w, sz));
            cube(cx, hi[1] - w / 2.0, lo[2] + sz / 2.0, v3(sx, w, sz));
            e.texts.push(label_at(
                c.id.as_str(),
                [cx, cy, hi[2] + 0.04],
                rgba(255, 255, 255, 1.0),
            ));
            entities.push(e);
        }

        for o in &state.objects {
            let iso = crate::isometry(&o.pose);
            let kind = objects::object(&o.label);
            let color = kind.map_or([180, 180, 180], |k| k.color);
            let col = Some(rgba(color[0], color[1], color[2], 1.0));
            let mut e = entity(format!("object/{}", o.id));
            let size = kind.map_or([0.05; 3], |k| k.size());
            match kind {
                // The library's mesh, as the camera sees it.
                Some(k) => e.triangles.push(TriangleListPrimitive {
                    pose: Some(pose(&iso)),
                    points: k
                        .mesh()
                        .vertices
                        .iter()
                        .map(|v| Point3 {
                            x: v.x,
                            y: v.y,
                            z: v.z,
                        })
                        .collect(),
                    color: col,
                    colors: Vec::new(),
                    indices: k.mesh().triangles.iter().flatten().copied().collect(),
                }),
                None => e.cubes.push(CubePrimitive {
                    pose: Some(pose(&iso)),
                    size: Some(v3(size[0], size[1], size[2])),
                    color: col,
                }),
            }
            let p = o.pose.p;
            e.texts.push(label_at(
                &format!("{} {}", o.id, o.label),
                [p[0], p[1], p[2] + size[2] / 2.0 + 0.03],
                rgba(255, 220, 0, 1.0),
            ));
            entities.push(e);
        }

        let q = *agent.joints();
        let frames = arm::link_frames(&q);
        let tcp = arm::tcp(&q);
        let mut arm = entity("arm".into());
        let mut pts = vec![Point3 {
            x: 0.0,
            y: 0.0,
            z: 0.0,
        }];
        pts.extend(frames.iter().map(|f| {
            let p = f.translation.vector;
            Point3 {
                x: p.x,
                y: p.y,
                z: p.z,
            }
        }));
        let p = tcp.translation.vector;
        pts.push(Point3 {
            x: p.x,
            y: p.y,
            z: p.z,
        });
        arm.lines.push(LinePrimitive {
            r#type: 0, // LINE_STRIP
            pose: Some(pose(&Isometry3::identity())),
            thickness: 0.09,
            scale_invariant: false,
            points: pts,
            color: Some(rgba(236, 236, 236, 1.0)),
            ..LinePrimitive::default()
        });
        arm.cubes.push(CubePrimitive {
            pose: Some(pose(&(tcp * Isometry3::translation(0.0, 0.0, -0.075)))),
            size: Some(v3(0.06, 0.20, 0.06)),
            color: Some(rgba(70, 70, 74, 1.0)),
        });
        entities.push(arm);

        let meta = PartialMetadata {
            log_time: Some(self.ns(t)),
        };
        self.scene.log_with_meta(
            &SceneUpdate {
                deletions: Vec::new(),
                entities,
            },
            meta,
        );
        let cam = agent.camera().base_from_camera;
        let transform = |child: &str, iso: &Isometry3<f64>| {
            let p = iso.translation.vector;
            let r = iso.rotation;
            FrameTransform {
                timestamp: stamp,
                parent_frame_id: "base".into(),
                child_frame_id: child.into(),
                translation: Some(v3(p.x, p.y, p.z)),
                rotation: Some(Quaternion {
                    x: r.i,
                    y: r.j,
                    z: r.k,
                    w: r.w,
                }),
            }
        };
        self.tf.log_with_meta(
            &FrameTransforms {
                transforms: vec![transform("camera", &cam), transform("tcp", &tcp)],
            },
            meta,
        );
    }
}

fn rgba(r: u8, g: u8, b: u8, a: f64) -> Color {
    Color {
        r: f64::from(r) / 255.0,
        g: f64::from(g) / 255.0,
        b: f64::from(b) / 255.0,
        a,
    }
}

fn v3(x: f64, y: f64, z: f64) -> Vector3 {
    Vector3 { x, y, z }
}

fn pose(iso: &Isometry3<f64>) -> Pose {
    let p = iso.translation.vector;
    let r = iso.rotation;
    Pose {
        position: Some(v3(p.x, p.y, p.z)),
        orientation: Some(Quaternion {
            x: r.i,
            y: r.j,
            z: r.k,
            w: r.w,
        }),
    }
}

fn label_at(text: &str, p: [f64; 3], color: Color) -> TextPrimitive {
    TextPrimitive {
        pose: Some(pose(&Isometry3::translation(p[0], p[1], p[2]))),
        billboard: true,
        font_size: 14.0,
        scale_invariant: true,
        color: Some(color),
        text: text.to_owned(),
    }
}
