//! The ROS 2 camera path (issue 15's targets, docs/ros2.md):
//! - `cdr/decode_640x480_pair`: CDR decode of a 640×480 `rgb8` image and
//!   its `16UC1` depth (target ≤ 1 ms);
//! - `camera/pair_to_perception_input`: decode + conversion into the
//!   perception buffers (RGB8 and metres), what a ROS camera frame costs
//!   over the in-process simulated camera (target ≤ 2 ms);
//! - `camera/loopback_topic_to_frame`: a pair published on one Zenoh
//!   session until `Ros2Camera::next` hands it out on another, over TCP on
//!   loopback — the end-to-end latency a frame adds — with shared memory
//!   (ProAct's default between peers on one host) and without (`_no_shm`).

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use proact_edge::camera::{CameraSource, Capture};
use proact_edge::config::Ros2Raw;
use proact_edge::ros2::{Ros2Camera, camera_from_info};
use proact_edge::runner::SystemClock;
use proact_model::camera::Camera;
use proact_ros2::keys::Qos;
use proact_ros2::msg::{CameraInfo, Header, Image, Time, decode, encode};
use proact_ros2::node::Node;

const W: u32 = 640;
const H: u32 = 480;

fn header(ns: i64) -> Header {
    Header {
        stamp: Time {
            sec: (ns / 1_000_000_000) as i32,
            nanosec: (ns % 1_000_000_000) as u32,
        },
        frame_id: "camera_color_optical_frame".into(),
    }
}

fn pair(ns: i64) -> (Image, Image) {
    let colour = Image {
        header: header(ns),
        height: H,
        width: W,
        encoding: "bgr8".into(),
        is_bigendian: 0,
        step: W * 3,
        data: (0..W * H * 3).map(|i| (i % 251) as u8).collect(),
    };
    let depth = Image {
        header: header(ns),
        height: H,
        width: W,
        encoding: "16UC1".into(),
        is_bigendian: 0,
        step: W * 2,
        data: (0..W * H)
            .flat_map(|i| ((600 + i % 900) as u16).to_le_bytes())
            .collect(),
    };
    (colour, depth)
}

fn info(ns: i64) -> CameraInfo {
    CameraInfo {
        header: header(ns),
        height: H,
        width: W,
        distortion_model: "plumb_bob".into(),
        d: vec![0.0; 5],
        k: [615.0, 0.0, 320.0, 0.0, 615.0, 240.0, 0.0, 0.0, 1.0],
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: [0.0; 12],
        ..Default::default()
    }
}

fn bench(c: &mut Criterion) {
    let (colour, depth) = pair(1);
    let (cb, db) = (encode(&colour), encode(&depth));
    c.bench_function("cdr/decode_640x480_pair", |b| {
        b.iter(|| {
            let c: Image = decode(black_box(&cb)).expect("colour");
            let d: Image = decode(black_box(&db)).expect("depth");
            black_box((c, d));
        })
    });
    let cfg = Ros2Raw::default();
    let (mut rgb, mut metres) = (Vec::new(), Vec::new());
    c.bench_function("camera/pair_to_perception_input", |b| {
        b.iter(|| {
            let c: Image = decode(black_box(&cb)).expect("colour");
            let d: Image = decode(black_box(&db)).expect("depth");
            proact_edge::ros2::convert_pair(&cfg, (W, H), &c, &d, &mut rgb, &mut metres)
                .expect("converts");
            black_box((&rgb, &metres));
        })
    });

    loopback(c, &cfg, &colour, &depth, true);
    loopback(c, &cfg, &colour, &depth, false);
}

/// A pair published on one Zenoh session until `Ros2Camera::next` hands it
/// out on another, over TCP on loopback; with shared memory (ProAct's
/// default) or without.
fn loopback(c: &mut Criterion, cfg: &Ros2Raw, colour: &Image, depth: &Image, shm: bool) {
    let name = if shm {
        "camera/loopback_topic_to_frame"
    } else {
        "camera/loopback_topic_to_frame_no_shm"
    };
    // Two sessions over loopback TCP.
    use zenoh::Wait;
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("port");
    let ep = format!("tcp/127.0.0.1:{port}");
    let conf = |listen: bool| {
        let mut z = zenoh::Config::default();
        z.insert_json5("mode", "\"peer\"").expect("mode");
        let (k, o) = if listen {
            ("listen/endpoints", "connect/endpoints")
        } else {
            ("connect/endpoints", "listen/endpoints")
        };
        z.insert_json5(k, &format!("[\"{ep}\"]")).expect("ep");
        z.insert_json5(o, "[]").expect("none");
        z.insert_json5("scouting/multicast/enabled", "false")
            .expect("scouting");
        // ProAct's default (runtime's [zenoh] shared_memory): publications
        // through /dev/shm between peers on one host.
        z.insert_json5(
            "transport/shared_memory/enabled",
            if shm { "true" } else { "false" },
        )
        .expect("shm");
        z.insert_json5(
            "transport/shared_memory/transport_optimization/messages",
            "[\"put\"]",
        )
        .expect("shm messages");
        z
    };
    let s1 = zenoh::open(conf(true)).wait().expect("session");
    let s2 = zenoh::open(conf(false)).wait().expect("session");
    let edge = Node::new(&s1, cfg.node("edge")).expect("node");
    let cam_model = camera_from_info(&info(0), Camera::default_tabletop().base_from_camera);
    let mut cam = Ros2Camera::new(&edge, cfg, cam_model, SystemClock::default()).expect("camera");
    let rs = Node::new(&s2, cfg.node("realsense")).expect("node");
    let pc = rs
        .publisher::<Image>(&cfg.color_topic, Qos::SENSOR)
        .expect("pub");
    let pd = rs
        .publisher::<Image>(&cfg.depth_topic, Qos::SENSOR)
        .expect("pub");
    let pi = rs
        .publisher::<CameraInfo>(&cfg.camera_info_topic, Qos::SENSOR)
        .expect("pub");
    std::thread::sleep(Duration::from_millis(500));
    pi.put(&info(0)).expect("info");
    let mut ns = 1_700_000_000_000_000_000i64;
    // Sensor-data QoS drops under congestion, as on a robot: a pair that
    // does not arrive within 500 ms is sent again (counted, not timed).
    let mut lost = 0u64;
    c.bench_function(name, |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                'send: loop {
                    ns += 1_000_000;
                    let (mut colour, mut depth) = (colour.clone(), depth.clone());
                    colour.header = header(ns);
                    depth.header = header(ns);
                    let t0 = Instant::now();
                    pc.put(&colour).expect("colour");
                    pd.put(&depth).expect("depth");
                    while t0.elapsed() < Duration::from_millis(500) {
                        if let Some(Capture::Frame(f)) = cam.next() {
                            black_box(f.view.depth[0]);
                            total += t0.elapsed();
                            break 'send;
                        }
                        std::hint::spin_loop();
                    }
                    lost += 1;
                }
            }
            total
        })
    });
    eprintln!("{name}: {lost} pairs lost and sent again");
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(Duration::from_secs(4));
    targets = bench
}
criterion_main!(benches);
