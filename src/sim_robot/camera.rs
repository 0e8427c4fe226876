//! The simulated RealSense: a thread that renders each world snapshot and
//! publishes it as realsense2_camera does — `rgb8` colour, `16UC1` depth
//! aligned to it, CameraInfo — with the snapshot's stamp, and (unless
//! `--no-truth`) the renderer's instance buffer with its labels.

use std::collections::BTreeMap;
use std::sync::{Arc, mpsc};

use proact_edge::config::Ros2Raw;
use proact_model::camera::Camera;
use proact_ros2::keys::Qos;
use proact_ros2::msg::{CameraInfo, Header, Image, StringMsg, Time};
use proact_ros2::node::Node;
use proact_sim::render::{Frame, OBJECT_BASE, Renderer};
use proact_sim::world::World;

use super::OPTICAL_FRAME;

/// The camera publishers on a thread of their own: each world snapshot
/// is rendered and published as colour, depth, CameraInfo (and the
/// instance buffer with its labels), all with the snapshot's stamp.
pub(super) fn spawn_camera(
    node: &Arc<Node>,
    ros: &Ros2Raw,
    camera: Camera,
    truth: Option<String>,
    depth_noise: f64,
    seed: u64,
    rx: mpsc::Receiver<(World, Time)>,
) -> Result<std::thread::JoinHandle<()>, String> {
    let e = |what: &str, e: proact_ros2::node::Ros2Error| format!("{what}: {e}");
    let colour = node
        .publisher::<Image>(&ros.color_topic, Qos::SENSOR)
        .map_err(|x| e(&ros.color_topic, x))?;
    let depth = node
        .publisher::<Image>(&ros.depth_topic, Qos::SENSOR)
        .map_err(|x| e(&ros.depth_topic, x))?;
    let info = node
        .publisher::<CameraInfo>(&ros.camera_info_topic, Qos::SENSOR)
        .map_err(|x| e(&ros.camera_info_topic, x))?;
    let truth = match truth {
        Some(topic) => {
            let labels = format!("{topic}/labels");
            Some((
                node.publisher::<Image>(&topic, Qos::SENSOR)
                    .map_err(|x| e(&topic, x))?,
                node.publisher::<StringMsg>(&labels, Qos::DEFAULT)
                    .map_err(|x| e(&labels, x))?,
            ))
        }
        None => None,
    };
    std::thread::Builder::new()
        .name("sim-camera".into())
        .spawn(move || {
            let mut renderer = Renderer::new(camera, depth_noise, seed);
            let mut frame = Frame::new(camera.width, camera.height);
            let info_msg = camera_info(&camera);
            for (world, stamp) in rx {
                renderer.render(&world, &mut frame);
                let header = Header {
                    stamp,
                    frame_id: OPTICAL_FRAME.into(),
                };
                let mut info_msg = info_msg.clone();
                info_msg.header = header.clone();
                let msgs = images(&frame, &header);
                let mut failed = colour.put(&msgs.0).err();
                failed = failed.or(depth.put(&msgs.1).err());
                failed = failed.or(info.put(&info_msg).err());
                if let Some((instance, labels)) = &truth {
                    let map: BTreeMap<String, &str> = world
                        .objects
                        .iter()
                        .map(|o| (o.uid.to_string(), o.kind.label))
                        .collect();
                    let json = serde_json::json!({"object_base": OBJECT_BASE, "labels": map});
                    failed = failed.or(labels
                        .put(&StringMsg {
                            data: json.to_string(),
                        })
                        .err());
                    failed = failed.or(instance.put(&instance_image(&frame, &header)).err());
                }
                if let Some(e) = failed {
                    tracing::warn!("cannot publish a camera frame: {e}");
                }
            }
        })
        .map_err(|e| format!("cannot start the camera thread: {e}"))
}

/// CameraInfo of the pinhole `camera` (no distortion).
pub fn camera_info(c: &Camera) -> CameraInfo {
    CameraInfo {
        header: Header::default(),
        height: c.height,
        width: c.width,
        distortion_model: "plumb_bob".into(),
        d: vec![0.0; 5],
        k: [c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0],
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: [
            c.fx, 0.0, c.cx, 0.0, 0.0, c.fy, c.cy, 0.0, 0.0, 0.0, 1.0, 0.0,
        ],
        ..Default::default()
    }
}

/// The frame as realsense2_camera publishes it: `rgb8` colour and `16UC1`
/// depth in millimetres aligned to it.
pub fn images(f: &Frame, header: &Header) -> (Image, Image) {
    let colour = Image {
        header: header.clone(),
        height: f.height,
        width: f.width,
        encoding: "rgb8".into(),
        is_bigendian: 0,
        step: f.width * 3,
        data: f.rgb.clone(),
    };
    let mut data = Vec::with_capacity(f.depth.len() * 2);
    for d in &f.depth {
        let mm = if d.is_finite() && *d > 0.0 {
            (d * 1000.0).round().min(f32::from(u16::MAX)) as u16
        } else {
            0
        };
        data.extend_from_slice(&mm.to_le_bytes());
    }
    let depth = Image {
        header: header.clone(),
        height: f.height,
        width: f.width,
        encoding: "16UC1".into(),
        is_bigendian: 0,
        step: f.width * 2,
        data,
    };
    (colour, depth)
}

pub fn instance_image(f: &Frame, header: &Header) -> Image {
    let mut data = Vec::with_capacity(f.instance.len() * 4);
    for v in &f.instance {
        data.extend_from_slice(&(i32::try_from(*v).unwrap_or(0)).to_le_bytes());
    }
    Image {
        header: header.clone(),
        height: f.height,
        width: f.width,
        encoding: "32SC1".into(),
        is_bigendian: 0,
        step: f.width * 4,
        data,
    }
}
