//! A software rasterizer for the simulated RGB-D camera: z-buffered
//! triangles producing an RGB8 image, a depth image (f32 metres along the
//! optical axis, 0 where nothing is) and an instance buffer saying which
//! object, container, arm link, gripper or the table each pixel shows.
//!
//! Lambert shading (one light from above, plus ambient) keeps colours
//! recognisable. The arm and gripper are drawn, so they occlude objects as a
//! real arm does. An optional seeded depth-noise model perturbs depth.

use std::collections::HashMap;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use crate::world::World;
use proact_model::arm::{self, DOF};
use proact_model::camera::Camera;
use proact_model::mesh::{self, Mesh};

/// What a pixel shows, as stored in the instance buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Instance {
    Nothing,
    Table,
    /// Container number `i` of the scenario.
    Container(usize),
    /// Arm link 0 (base) to 7.
    ArmLink(u8),
    Gripper,
    /// A simulated object, by its ground-truth uid.
    Object(u32),
}

/// Pixels showing simulated object `uid` hold `OBJECT_BASE + uid`.
pub const OBJECT_BASE: u32 = 0x1_0000;
const CONTAINER_BASE: u32 = 0x1000;
const ARM_BASE: u32 = 0x2000;
const GRIPPER: u32 = 0x3000;
const TABLE: u32 = 1;

impl Instance {
    pub fn encode(self) -> u32 {
        match self {
            Instance::Nothing => 0,
            Instance::Table => TABLE,
            Instance::Container(i) => CONTAINER_BASE + u32::try_from(i).unwrap_or(0xfff).min(0xfff),
            Instance::ArmLink(l) => ARM_BASE + u32::from(l),
            Instance::Gripper => GRIPPER,
            Instance::Object(uid) => OBJECT_BASE + uid,
        }
    }

    /// The object uid an encoded pixel shows, if it shows an object (the
    /// per-pixel fast path of `decode`).
    #[inline]
    pub fn object_uid(v: u32) -> Option<u32> {
        v.checked_sub(OBJECT_BASE)
    }

    pub fn decode(v: u32) -> Self {
        match v {
            0 => Instance::Nothing,
            TABLE => Instance::Table,
            v if v >= OBJECT_BASE => Instance::Object(v - OBJECT_BASE),
            GRIPPER => Instance::Gripper,
            v if v >= ARM_BASE => Instance::ArmLink(u8::try_from(v - ARM_BASE).unwrap_or(0)),
            v if v >= CONTAINER_BASE => Instance::Container((v - CONTAINER_BASE) as usize),
            _ => Instance::Nothing,
        }
    }
}

/// One rendered frame.
#[derive(Debug, Clone)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    /// Row-major RGB8.
    pub rgb: Vec<u8>,
    /// Row-major metres along the optical axis; 0 where nothing is.
    pub depth: Vec<f32>,
    /// Row-major `Instance::encode` values.
    pub instance: Vec<u32>,
    /// Which renderer's fixed layer this frame was last drawn over, and the
    /// pixel rectangle drawn on top of it then: the next render restores
    /// only that rectangle.
    drawn_over: Option<(u64, Rect)>,
}

/// A pixel rectangle, inclusive bounds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Rect {
    x0: usize,
    y0: usize,
    x1: usize,
    y1: usize,
}

impl Rect {
    fn union(a: Option<Rect>, b: Rect) -> Rect {
        match a {
            None => b,
            Some(a) => Rect {
                x0: a.x0.min(b.x0),
                y0: a.y0.min(b.y0),
                x1: a.x1.max(b.x1),
                y1: a.y1.max(b.y1),
            },
        }
    }
}

/// Frames are equal when their pixels are (how they were drawn aside).
impl PartialEq for Frame {
    fn eq(&self, other: &Self) -> bool {
        (self.width, self.height) == (other.width, other.height)
            && self.rgb == other.rgb
            && self.depth == other.depth
            && self.instance == other.instance
    }
}

impl Frame {
    pub fn new(width: u32, height: u32) -> Self {
        let n = (width * height) as usize;
        Self {
            width,
            height,
            rgb: vec![0; 3 * n],
            depth: vec![0.0; n],
            instance: vec![0; n],
            drawn_over: None,
        }
    }

    pub fn index(&self, u: u32, v: u32) -> usize {
        (v * self.width + u) as usize
    }

    /// How many pixels of each object (by uid) this frame shows.
    pub fn object_pixels(&self) -> HashMap<u32, usize> {
        let mut pixels = HashMap::new();
        for &v in &self.instance {
            if let Some(uid) = Instance::object_uid(v) {
                *pixels.entry(uid).or_default() += 1;
            }
        }
        pixels
    }

    /// The pixel rectangle `[x0, y0, x1, y1]` (inclusive) that holds every
    /// object, arm and gripper pixel of this frame; outside it only the
    /// table, containers and background show. `None` when unknown.
    pub fn moving_region(&self) -> Option<[u32; 4]> {
        self.drawn_over
            .map(|(_, r)| [r.x0, r.y0, r.x1, r.y1].map(|c| u32::try_from(c).unwrap_or(u32::MAX)))
    }

    pub fn instance_at(&self, u: u32, v: u32) -> Instance {
        Instance::decode(self.instance[self.index(u, v)])
    }
}

/// Background colour where nothing is.
const BACKGROUND: [u8; 3] = [55, 58, 66];
const TABLE_COLOR: [u8; 3] = [150, 120, 92];
const ARM_COLOR: [u8; 3] = [236, 236, 236];
const JOINT_COLOR: [u8; 3] = [70, 70, 74];
const NEAR: f64 = 0.05;
const AMBIENT: f64 = 0.35;

/// Renders worlds through one camera. Meshes are built once and reused.
#[derive(Debug)]
pub struct Renderer {
    pub camera: Camera,
    /// Standard deviation of the depth noise, metres (0: none).
    pub depth_noise: f64,
    seed: u64,
    container_meshes: Vec<Mesh>,
    table: Mesh,
    link: Mesh,
    hand: Mesh,
    finger: Mesh,
    /// Scratch: vertices in the camera frame.
    scratch: Vec<Point3<f64>>,
    /// Light direction in the camera frame.
    light: Vector3<f64>,
    /// The table and containers drawn, for the containers as they were.
    fixed: Option<Layer>,
    /// What this frame's moving things covered so far.
    dirty: Option<Rect>,
}

/// Layer versions, unique in the process.
static LAYERS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);

/// A cached drawing of what does not move.
#[derive(Debug, Clone)]
struct Layer {
    version: u64,
    key: Vec<[f64; 8]>,
    rgb: Vec<u8>,
    instance: Vec<u32>,
    /// Depth, 0 where nothing is (the z-buffer as drawing starts).
    depth: Vec<f32>,
}

impl Renderer {
    pub fn new(camera: Camera, depth_noise: f64, seed: u64) -> Self {
        let light_base = Vector3::new(0.3, 0.2, 1.0).normalize();
        let light = camera
            .base_from_camera
            .inverse_transform_vector(&light_base);
        Self {
            camera,
            depth_noise,
            seed,
            container_meshes: Vec::new(),
            // The table top: 1.4 × 1.8 m, top face at z = 0.
            table: mesh::cuboid([1.4, 1.8, 0.04]).translated(Vector3::new(0.55, 0.0, -0.02)),
            link: mesh::cylinder(0.055, 1.0, 16),
            hand: mesh::cuboid([0.06, 0.20, 0.06]),
            finger: mesh::cuboid([0.018, 0.012, 0.05]),
            scratch: Vec::new(),
            light,
            fixed: None,
            dirty: None,
        }
    }

    /// Renders `world` into `frame` (resized to the camera if needed).
    pub fn render(&mut self, world: &World, frame: &mut Frame) {
        let (w, h) = (self.camera.width, self.camera.height);
        if frame.width != w || frame.height != h {
            *frame = Frame::new(w, h);
        }
        // The table and the containers do not move: drawn once into a
        // cached layer, copied at the start of every frame.
        let key: Vec<[f64; 8]> = world
            .containers
            .iter()
            .zip(&world.present)
            .map(|(c, &here)| {
                let [r, g, b] = c.color.map(f64::from);
                [
                    c.center[0],
                    c.center[1],
                    c.size[0] + c.size[1] * 10.0 + c.size[2] * 100.0,
                    r,
                    g,
                    b,
                    if here { 1.0 } else { 0.0 },
                    c.kind.wall,
                ]
            })
            .collect();
        let cached = self
            .fixed
            .as_ref()
            .is_some_and(|l| l.key == key && l.depth.len() == (w * h) as usize);
        if cached {
            if let Some(l) = &self.fixed {
                match frame.drawn_over {
                    // Only what moved last time needs restoring.
                    Some((v, r)) if v == l.version => {
                        let w = w as usize;
                        for y in r.y0..=r.y1 {
                            let (a, b) = (y * w + r.x0, y * w + r.x1 + 1);
                            frame.rgb[3 * a..3 * b].copy_from_slice(&l.rgb[3 * a..3 * b]);
                            frame.instance[a..b].copy_from_slice(&l.instance[a..b]);
                            frame.depth[a..b].copy_from_slice(&l.depth[a..b]);
                        }
                    }
                    _ => {
                        frame.rgb.copy_from_slice(&l.rgb);
                        frame.instance.copy_from_slice(&l.instance);
                        frame.depth.copy_from_slice(&l.depth);
                    }
                }
            }
        } else {
            self.draw_fixed(world, frame);
            self.fixed = Some(Layer {
                version: LAYERS.fetch_add(1, std::sync::atomic::Ordering::Relaxed),
                key,
                rgb: frame.rgb.clone(),
                instance: frame.instance.clone(),
                depth: frame.depth.clone(),
            });
        }
        self.dirty = None;

        for o in &world.objects {
            self.draw(
                o.kind.mesh(),
                &o.pose,
                o.kind.color,
                Instance::Object(o.uid),
                frame,
            );
        }

        self.draw_arm(world, frame);

        frame.drawn_over = match (&self.fixed, self.dirty) {
            (Some(l), Some(r)) => Some((l.version, r)),
            (Some(l), None) => Some((
                l.version,
                Rect {
                    x0: 0,
                    y0: 0,
                    x1: 0,
                    y1: 0,
                },
            )),
            _ => None,
        };
        if self.depth_noise > 0.0 {
            self.add_depth_noise(world.tick, frame);
            // Noise touches every pixel: restore all of it next time.
            frame.drawn_over = None;
        }
    }

    /// The background, the table and the containers still present.
    fn draw_fixed(&mut self, world: &World, frame: &mut Frame) {
        let (w, h) = (self.camera.width, self.camera.height);
        for px in frame.rgb.chunks_exact_mut(3) {
            px.copy_from_slice(&BACKGROUND);
        }
        frame.instance.fill(0);
        frame.depth.clear();
        frame.depth.resize((w * h) as usize, 0.0);

        let table = std::mem::replace(&mut self.table, Mesh::empty());
        self.draw(
            &table,
            &Isometry3::identity(),
            TABLE_COLOR,
            Instance::Table,
            frame,
        );
        self.table = table;

        if self.container_meshes.len() != world.containers.len() {
            self.container_meshes = world
                .containers
                .iter()
                .map(|c| c.kind.mesh(c.size))
                .collect();
        }
        let containers = std::mem::take(&mut self.container_meshes);
        for (i, (c, m)) in world.containers.iter().zip(&containers).enumerate() {
            if !world.present[i] {
                continue;
            }
            let pose = Isometry3::translation(c.center[0], c.center[1], 0.0);
            self.draw(m, &pose, c.color, Instance::Container(i), frame);
        }
        self.container_meshes = containers;
    }

    fn draw_arm(&mut self, world: &World, frame: &mut Frame) {
        let frames = arm::link_frames(&world.q);
        let link = std::mem::replace(&mut self.link, Mesh::empty());
        // The base column, then one cylinder between consecutive joint origins.
        let mut prev = Point3::origin();
        let base_top = Point3::new(0.0, 0.0, 0.333);
        self.draw_segment(
            &link,
            prev,
            base_top,
            JOINT_COLOR,
            Instance::ArmLink(0),
            frame,
        );
        prev = base_top;
        for (i, f) in frames.iter().enumerate().take(DOF + 1).skip(1) {
            let p = Point3::from(f.translation.vector);
            if (p - prev).norm() > 0.02 {
                let color = if i % 2 == 0 { JOINT_COLOR } else { ARM_COLOR };
                self.draw_segment(
                    &link,
                    prev,
                    p,
                    color,
                    Instance::ArmLink(u8::try_from(i).unwrap_or(7)),
                    frame,
                );
            }
            prev = p;
        }
        self.link = link;
        // The hand and two fingers, in the TCP frame.
        let tcp = arm::tcp(&world.q);
        let hand = std::mem::replace(&mut self.hand, Mesh::empty());
        let finger = std::mem::replace(&mut self.finger, Mesh::empty());
        let hand_pose = tcp * Isometry3::translation(0.0, 0.0, -0.075);
        self.draw(&hand, &hand_pose, ARM_COLOR, Instance::Gripper, frame);
        let half = (world.gripper_width / 2.0).clamp(0.0, arm::finger_max()) + 0.006;
        for s in [-1.0, 1.0] {
            let pose = tcp * Isometry3::translation(0.0, s * half, -0.02);
            self.draw(&finger, &pose, JOINT_COLOR, Instance::Gripper, frame);
        }
        self.hand = hand;
        self.finger = finger;
    }

    /// Draws the unit cylinder (radius fixed, height 1 along z) stretched
    /// from `a` to `b`.
    fn draw_segment(
        &mut self,
        unit: &Mesh,
        a: Point3<f64>,
        b: Point3<f64>,
        color: [u8; 3],
        id: Instance,
        frame: &mut Frame,
    ) {
        let d = b - a;
        let len = d.norm();
        let rot = UnitQuaternion::rotation_between(&Vector3::z(), &d).unwrap_or_else(|| {
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
        });
        let mid = a + d / 2.0;
        // Scale the unit cylinder's length by transforming its vertices.
        self.scratch.clear();
        let pose = Isometry3::from_parts(Translation3::from(mid.coords), rot);
        let cam = self.camera.base_from_camera.inverse() * pose;
        for v in &unit.vertices {
            let stretched = Point3::new(v.x, v.y, v.z * len);
            self.scratch.push(cam * stretched);
        }
        self.raster(&unit.triangles, color, id, frame);
    }

    /// Draws `mesh` at `pose` (object frame → base frame).
    fn draw(
        &mut self,
        mesh: &Mesh,
        pose: &Isometry3<f64>,
        color: [u8; 3],
        id: Instance,
        frame: &mut Frame,
    ) {
        let cam = self.camera.base_from_camera.inverse() * pose;
        self.scratch.clear();
        self.scratch.extend(mesh.vertices.iter().map(|v| cam * v));
        self.raster(&mesh.triangles, color, id, frame);
    }

    /// Rasterizes triangles whose camera-frame vertices are in `scratch`.
    fn raster(&mut self, triangles: &[[u32; 3]], color: [u8; 3], id: Instance, frame: &mut Frame) {
        let cam = self.camera;
        let (w, h) = (cam.width as i64, cam.height as i64);
        let code = id.encode();
        let albedo = color.map(f64::from);
        for t in triangles {
            let [a, b, c] = t.map(|i| self.scratch[i as usize]);
            if a.z < NEAR || b.z < NEAR || c.z < NEAR {
                continue;
            }
            let n = (b - a).cross(&(c - a));
            // Back faces (seen from the camera at the origin) are skipped.
            if n.dot(&a.coords) >= 0.0 {
                continue;
            }
            let n = n.normalize();
            let shade = AMBIENT + (1.0 - AMBIENT) * n.dot(&self.light).max(0.0);
            let rgb = albedo.map(|c| (c * shade).round().clamp(0.0, 255.0) as u8);
            let p = |q: Point3<f64>| (cam.fx * q.x / q.z + cam.cx, cam.fy * q.y / q.z + cam.cy);
            let (pa, pb, pc) = (p(a), p(b), p(c));
            let area = edge(pa, pb, pc);
            if area.abs() < 1e-12 {
                continue;
            }
            let x0 = pa.0.min(pb.0).min(pc.0).floor().max(0.0) as i64;
            let x1 = (pa.0.max(pb.0).max(pc.0).ceil() as i64).min(w - 1);
            let y0 = pa.1.min(pb.1).min(pc.1).floor().max(0.0) as i64;
            let y1 = (pa.1.max(pb.1).max(pc.1).ceil() as i64).min(h - 1);
            if x0 > x1 || y0 > y1 {
                continue;
            }
            let (iza, izb, izc) = (1.0 / a.z, 1.0 / b.z, 1.0 / c.z);
            // Barycentrics are affine in the pixel position: w = A·x + B·y + C,
            // stepped along each row instead of recomputed.
            let inv = 1.0 / area;
            let affine = |p: (f64, f64), q: (f64, f64)| {
                let (ax, by) = (-(q.1 - p.1) * inv, (q.0 - p.0) * inv);
                (ax, by, -(ax * p.0 + by * p.1))
            };
            let (a0, b0, c0) = affine(pb, pc);
            let (a1, b1, c1) = affine(pc, pa);
            // 1/z is affine in screen space too (perspective-correct depth).
            let (az, bz, cz) = (
                a0 * iza + a1 * izb - (a0 + a1) * izc,
                b0 * iza + b1 * izb - (b0 + b1) * izc,
                c0 * iza + c1 * izb + (1.0 - c0 - c1) * izc,
            );
            if id != Instance::Table && !matches!(id, Instance::Container(_)) {
                self.dirty = Some(Rect::union(
                    self.dirty,
                    Rect {
                        x0: x0 as usize,
                        y0: y0 as usize,
                        x1: x1 as usize,
                        y1: y1 as usize,
                    },
                ));
            }
            for y in y0..=y1 {
                let py = y as f64 + 0.5;
                // The span of this row inside all three edges, from each
                // edge's value at the row start and its slope (one pixel of
                // slack each side; the exact test below decides).
                let start = x0 as f64 + 0.5;
                let v = [
                    a0 * start + b0 * py + c0,
                    a1 * start + b1 * py + c1,
                    1.0 - (a0 + a1) * start - (b0 + b1) * py - c0 - c1,
                ];
                let slope = [a0, a1, -(a0 + a1)];
                let (mut lo, mut hi) = (0.0f64, (x1 - x0) as f64);
                for k in 0..3 {
                    if slope[k] > 0.0 {
                        lo = lo.max(-v[k] / slope[k]);
                    } else if slope[k] < 0.0 {
                        hi = hi.min(v[k] / -slope[k]);
                    } else if v[k] < 0.0 {
                        hi = -1.0;
                    }
                }
                if hi < lo - 1.0 {
                    continue;
                }
                let xa = x0 + (lo.floor() as i64 - 1).max(0);
                let xb = x0 + (hi.ceil() as i64 + 1).min(x1 - x0);
                let px = xa as f64 + 0.5;
                let mut w0 = a0 * px + b0 * py + c0;
                let mut w1 = a1 * px + b1 * py + c1;
                let mut iz = az * px + bz * py + cz;
                let row = (y * w) as usize;
                for x in xa..=xb {
                    if w0 >= 0.0 && w1 >= 0.0 && 1.0 - w0 - w1 >= 0.0 {
                        let z = (1.0 / iz) as f32;
                        let i = row + x as usize;
                        let d = frame.depth[i];
                        if d == 0.0 || z < d {
                            frame.depth[i] = z;
                            frame.instance[i] = code;
                            frame.rgb[3 * i..3 * i + 3].copy_from_slice(&rgb);
                        }
                    }
                    w0 += a0;
                    w1 += a1;
                    iz += az;
                }
            }
        }
    }

    fn add_depth_noise(&self, tick: u64, frame: &mut Frame) {
        let mut state =
            self.seed ^ tick.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ 0xd1b5_4a32_d192_ed03;
        for d in frame.depth.iter_mut().filter(|d| **d > 0.0) {
            // Box–Muller on a splitmix64 stream; noise grows with distance²
            // as a stereo camera's does (σ is the value at 1 m).
            let (u1, u2) = (unit(&mut state), unit(&mut state));
            let g = (-2.0 * u1.max(1e-12).ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
            let z = f64::from(*d);
            *d = (z + g * self.depth_noise * z * z).max(0.0) as f32;
        }
    }
}

fn unit(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

fn edge(a: (f64, f64), b: (f64, f64), p: (f64, f64)) -> f64 {
    (b.0 - a.0) * (p.1 - a.1) - (b.1 - a.1) * (p.0 - a.0)
}
