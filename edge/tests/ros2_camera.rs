//! `Ros2Camera` against a realsense2_camera-style publisher made here on a
//! second Zenoh session over loopback: a good pair becomes a frame with the
//! right pixels and metres; bad input (a wrong encoding, colour and depth of
//! different sizes, no CameraInfo, truncated CDR) is refused with a reason
//! that names the topic, counted, and the camera keeps going — the next good
//! pair is handed out.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use proact_edge::camera::{CameraSource, Capture};
use proact_edge::config::Ros2Raw;
use proact_edge::ros2::{Ros2Camera, camera_from_info};
use proact_edge::runner::SystemClock;
use proact_model::camera::Camera;
use proact_ros2::keys::Qos;
use proact_ros2::msg::{CameraInfo, Header, Image, Time};
use proact_ros2::node::{Node, Publisher};

#[allow(dead_code)]
mod common;
use common::{free_port, peer_config};

const W: u32 = 8;
const H: u32 = 6;

fn session(endpoint: &str, listen: bool) -> zenoh::Session {
    use zenoh::Wait;
    zenoh::open(peer_config(endpoint, listen))
        .wait()
        .expect("session")
}

struct Realsense {
    colour: Publisher<Image>,
    depth: Publisher<Image>,
    info: Publisher<CameraInfo>,
    raw_colour: Publisher<Image>,
    _node: Arc<Node>,
}

fn header(ns: i64) -> Header {
    Header {
        stamp: Time {
            sec: (ns / 1_000_000_000) as i32,
            nanosec: (ns % 1_000_000_000) as u32,
        },
        frame_id: "camera_color_optical_frame".into(),
    }
}

fn colour(ns: i64, encoding: &str, w: u32) -> Image {
    Image {
        header: header(ns),
        height: H,
        width: w,
        encoding: encoding.into(),
        is_bigendian: 0,
        step: w * 3,
        // Pixel k is (k, 2k, 3k) in RGB.
        data: (0..w * H)
            .flat_map(|k| {
                let k = k as u8;
                [k, k.wrapping_mul(2), k.wrapping_mul(3)]
            })
            .collect(),
    }
}

fn depth(ns: i64, mm: u16) -> Image {
    Image {
        header: header(ns),
        height: H,
        width: W,
        encoding: "16UC1".into(),
        is_bigendian: 0,
        step: W * 2,
        data: (0..W * H).flat_map(|_| mm.to_le_bytes()).collect(),
    }
}

fn info(ns: i64) -> CameraInfo {
    CameraInfo {
        header: header(ns),
        height: H,
        width: W,
        distortion_model: "plumb_bob".into(),
        d: vec![0.0; 5],
        k: [10.0, 0.0, 4.0, 0.0, 10.0, 3.0, 0.0, 0.0, 1.0],
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: [0.0; 12],
        ..Default::default()
    }
}

fn until<T>(what: &str, mut f: impl FnMut() -> Option<T>) -> T {
    let t0 = Instant::now();
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(t0.elapsed() < Duration::from_secs(10), "timed out: {what}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// What the camera handed out next: (RGB of pixel 1, depth of pixel 0).
fn frame(cam: &mut Ros2Camera) -> Option<([u8; 3], f32)> {
    match cam.next()? {
        Capture::Frame(f) => Some((
            [f.view.rgb[3], f.view.rgb[4], f.view.rgb[5]],
            f.view.depth[0],
        )),
        Capture::State(_) => None,
    }
}

#[test]
fn bad_camera_input_is_refused_by_name_and_the_camera_keeps_going() {
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let s1 = session(&ep, true);
    let s2 = session(&ep, false);
    let cfg = Ros2Raw::default();
    let edge = Node::new(&s1, cfg.node("edge")).expect("edge node");
    let fallback = camera_from_info(&info(0), Camera::default_tabletop().base_from_camera);
    let mut cam = Ros2Camera::new(&edge, &cfg, fallback, SystemClock::default()).expect("camera");
    let node = Node::new(&s2, cfg.node("realsense")).expect("realsense node");
    let rs = Realsense {
        colour: node.publisher(&cfg.color_topic, Qos::SENSOR).expect("pub"),
        depth: node.publisher(&cfg.depth_topic, Qos::SENSOR).expect("pub"),
        info: node
            .publisher(&cfg.camera_info_topic, Qos::SENSOR)
            .expect("pub"),
        raw_colour: node.publisher(&cfg.color_topic, Qos::SENSOR).expect("pub"),
        _node: node,
    };
    std::thread::sleep(Duration::from_millis(500));
    let mut ns = 1_700_000_000_000_000_000i64;
    let mut next = || {
        ns += 33_000_000;
        ns
    };

    // No CameraInfo yet: a pair is not a frame, and the camera says so by
    // having no camera model.
    let t = next();
    rs.colour.put(&colour(t, "rgb8", W)).expect("put");
    rs.depth.put(&depth(t, 500)).expect("put");
    std::thread::sleep(Duration::from_millis(200));
    assert!(cam.camera().is_none(), "no CameraInfo: no camera");
    assert!(frame(&mut cam).is_none(), "no frame without CameraInfo");

    // A good pair with CameraInfo: the pixels and metres come through.
    rs.info.put(&info(t)).expect("put");
    until("CameraInfo", || cam.camera());
    let t = next();
    rs.colour.put(&colour(t, "bgr8", W)).expect("put");
    rs.depth.put(&depth(t, 1250)).expect("put");
    std::thread::sleep(Duration::from_millis(300));
    // The newest pair; the one before it, never handed out, is dropped.
    let (rgb, d) = until("a good frame", || frame(&mut cam));
    assert_eq!(rgb, [3, 2, 1], "bgr8 swapped to RGB");
    assert!(cam.stats.dropped.load(Ordering::Relaxed) >= 1);
    assert!((d - 1.25).abs() < 1e-6, "16UC1 millimetres to metres: {d}");

    // A wrong encoding: refused, named.
    let refused = cam.stats.refused.load(Ordering::Relaxed);
    let t = next();
    rs.colour.put(&colour(t, "yuv422", W)).expect("put");
    rs.depth.put(&depth(t, 500)).expect("put");
    until("the yuv422 frame refused", || {
        let _ = frame(&mut cam);
        (cam.stats.refused.load(Ordering::Relaxed) > refused).then_some(())
    });
    let why = cam.last_error().expect("a reason");
    assert!(
        why.contains(&cfg.color_topic) && why.contains("yuv422"),
        "{why}"
    );

    // Colour and depth of different sizes (depth not aligned to colour).
    let refused = cam.stats.refused.load(Ordering::Relaxed);
    let t = next();
    rs.colour.put(&colour(t, "rgb8", W * 2)).expect("put");
    rs.depth.put(&depth(t, 500)).expect("put");
    until("the size mismatch refused", || {
        let _ = frame(&mut cam);
        (cam.stats.refused.load(Ordering::Relaxed) > refused).then_some(())
    });
    let why = cam.last_error().expect("a reason");
    assert!(why.contains("aligned"), "{why}");

    // Truncated CDR on the colour topic: refused by the decoder, named.
    let refused = cam.stats.refused.load(Ordering::Relaxed);
    let mut bytes = proact_ros2::msg::encode(&colour(next(), "rgb8", W));
    bytes.truncate(bytes.len() / 2);
    rs.raw_colour.put_bytes(bytes).expect("put");
    until("the truncated message refused", || {
        (cam.stats.refused.load(Ordering::Relaxed) > refused).then_some(())
    });
    let why = cam.last_error().expect("a reason");
    assert!(
        why.contains(&cfg.color_topic) && why.contains("truncated"),
        "{why}"
    );

    // And the camera keeps going: the next good pair is a frame.
    let t = next();
    rs.colour.put(&colour(t, "rgb8", W)).expect("put");
    rs.depth.put(&depth(t, 800)).expect("put");
    let (rgb, d) = until("a good frame after the bad ones", || frame(&mut cam));
    assert_eq!(rgb, [1, 2, 3]);
    assert!((d - 0.8).abs() < 1e-6);
    drop(cam);
    drop(edge);
}
