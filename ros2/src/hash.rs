//! RIHS01 type hashes (REP 2011), computed here from the message
//! definitions: the type's description and every type it references
//! (sorted by name), fields with `type_id`, `capacity`, `string_capacity`
//! and `nested_type_name`, default values left out, serialised as JSON with
//! `", "` and `": "` separators, then SHA-256. Services get their
//! `_Request`, `_Response` and `_Event` types, actions their `_Goal`,
//! `_Result`, `_Feedback`, `_SendGoal`, `_GetResult` and
//! `_FeedbackMessage` types, as rosidl generates them.
//!
//! The tests check the result against hashes published by ROS 2 Jazzy.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::sync::OnceLock;

use sha2::{Digest, Sha256};

/// A field's value type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ty {
    Bool,
    Byte,
    U8,
    I8,
    U16,
    I16,
    U32,
    I32,
    U64,
    I64,
    F32,
    F64,
    Str,
    /// Another type, by its full name (`pkg/msg/Name`).
    Nested(&'static str),
}

/// Single value, fixed array, bounded or unbounded sequence.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shape {
    One,
    Array(u32),
    Bounded(u32),
    Seq,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Field {
    pub name: String,
    pub ty: Ty,
    pub shape: Shape,
}

/// `name: ty` as a single value.
fn f(name: &str, ty: Ty) -> Field {
    Field {
        name: name.into(),
        ty,
        shape: Shape::One,
    }
}
fn seq(name: &str, ty: Ty) -> Field {
    Field {
        name: name.into(),
        ty,
        shape: Shape::Seq,
    }
}
fn arr(name: &str, ty: Ty, n: u32) -> Field {
    Field {
        name: name.into(),
        ty,
        shape: Shape::Array(n),
    }
}

impl Ty {
    fn id(self) -> u32 {
        match self {
            Ty::Nested(_) => 1,
            Ty::I8 => 2,
            Ty::U8 => 3,
            Ty::I16 => 4,
            Ty::U16 => 5,
            Ty::I32 => 6,
            Ty::U32 => 7,
            Ty::I64 => 8,
            Ty::U64 => 9,
            Ty::F32 => 10,
            Ty::F64 => 11,
            Ty::Bool => 15,
            Ty::Byte => 16,
            Ty::Str => 17,
        }
    }
}

impl Field {
    fn type_id(&self) -> u32 {
        self.ty.id()
            + match self.shape {
                Shape::One => 0,
                Shape::Array(_) => 48,
                Shape::Bounded(_) => 96,
                Shape::Seq => 144,
            }
    }
    fn capacity(&self) -> u32 {
        match self.shape {
            Shape::Array(n) | Shape::Bounded(n) => n,
            _ => 0,
        }
    }
    fn nested(&self) -> &str {
        match self.ty {
            Ty::Nested(n) => n,
            _ => "",
        }
    }
}

/// Every type ProAct speaks, by full name.
pub fn registry() -> &'static BTreeMap<String, Vec<Field>> {
    static R: OnceLock<BTreeMap<String, Vec<Field>>> = OnceLock::new();
    R.get_or_init(build)
}

const TIME: Ty = Ty::Nested("builtin_interfaces/msg/Time");
const DURATION: Ty = Ty::Nested("builtin_interfaces/msg/Duration");
const HEADER: Ty = Ty::Nested("std_msgs/msg/Header");
const UUID: Ty = Ty::Nested("unique_identifier_msgs/msg/UUID");

fn build() -> BTreeMap<String, Vec<Field>> {
    let mut r = BTreeMap::new();
    let mut msg = |name: &str, fields: Vec<Field>| {
        r.insert(name.to_string(), fields);
    };
    msg(
        "builtin_interfaces/msg/Time",
        vec![f("sec", Ty::I32), f("nanosec", Ty::U32)],
    );
    msg(
        "builtin_interfaces/msg/Duration",
        vec![f("sec", Ty::I32), f("nanosec", Ty::U32)],
    );
    msg("std_msgs/msg/String", vec![f("data", Ty::Str)]);
    msg(
        "std_msgs/msg/Header",
        vec![f("stamp", TIME), f("frame_id", Ty::Str)],
    );
    msg(
        "sensor_msgs/msg/Image",
        vec![
            f("header", HEADER),
            f("height", Ty::U32),
            f("width", Ty::U32),
            f("encoding", Ty::Str),
            f("is_bigendian", Ty::U8),
            f("step", Ty::U32),
            seq("data", Ty::U8),
        ],
    );
    msg(
        "sensor_msgs/msg/RegionOfInterest",
        vec![
            f("x_offset", Ty::U32),
            f("y_offset", Ty::U32),
            f("height", Ty::U32),
            f("width", Ty::U32),
            f("do_rectify", Ty::Bool),
        ],
    );
    msg(
        "sensor_msgs/msg/CameraInfo",
        vec![
            f("header", HEADER),
            f("height", Ty::U32),
            f("width", Ty::U32),
            f("distortion_model", Ty::Str),
            seq("d", Ty::F64),
            arr("k", Ty::F64, 9),
            arr("r", Ty::F64, 9),
            arr("p", Ty::F64, 12),
            f("binning_x", Ty::U32),
            f("binning_y", Ty::U32),
            f("roi", Ty::Nested("sensor_msgs/msg/RegionOfInterest")),
        ],
    );
    msg(
        "sensor_msgs/msg/JointState",
        vec![
            f("header", HEADER),
            seq("name", Ty::Str),
            seq("position", Ty::F64),
            seq("velocity", Ty::F64),
            seq("effort", Ty::F64),
        ],
    );
    let xyz = || vec![f("x", Ty::F64), f("y", Ty::F64), f("z", Ty::F64)];
    msg("geometry_msgs/msg/Vector3", xyz());
    msg("geometry_msgs/msg/Point", xyz());
    msg(
        "geometry_msgs/msg/Quaternion",
        vec![
            f("x", Ty::F64),
            f("y", Ty::F64),
            f("z", Ty::F64),
            f("w", Ty::F64),
        ],
    );
    msg(
        "geometry_msgs/msg/Transform",
        vec![
            f("translation", Ty::Nested("geometry_msgs/msg/Vector3")),
            f("rotation", Ty::Nested("geometry_msgs/msg/Quaternion")),
        ],
    );
    msg(
        "geometry_msgs/msg/Twist",
        vec![
            f("linear", Ty::Nested("geometry_msgs/msg/Vector3")),
            f("angular", Ty::Nested("geometry_msgs/msg/Vector3")),
        ],
    );
    msg(
        "geometry_msgs/msg/TransformStamped",
        vec![
            f("header", HEADER),
            f("child_frame_id", Ty::Str),
            f("transform", Ty::Nested("geometry_msgs/msg/Transform")),
        ],
    );
    msg(
        "tf2_msgs/msg/TFMessage",
        vec![seq(
            "transforms",
            Ty::Nested("geometry_msgs/msg/TransformStamped"),
        )],
    );
    msg(
        "unique_identifier_msgs/msg/UUID",
        vec![arr("uuid", Ty::U8, 16)],
    );
    msg(
        "service_msgs/msg/ServiceEventInfo",
        vec![
            f("event_type", Ty::U8),
            f("stamp", TIME),
            arr("client_gid", Ty::U8, 16),
            f("sequence_number", Ty::I64),
        ],
    );
    msg(
        "action_msgs/msg/GoalInfo",
        vec![f("goal_id", UUID), f("stamp", TIME)],
    );
    msg(
        "action_msgs/msg/GoalStatus",
        vec![
            f("goal_info", Ty::Nested("action_msgs/msg/GoalInfo")),
            f("status", Ty::I8),
        ],
    );
    msg(
        "action_msgs/msg/GoalStatusArray",
        vec![seq("status_list", Ty::Nested("action_msgs/msg/GoalStatus"))],
    );
    msg(
        "trajectory_msgs/msg/JointTrajectoryPoint",
        vec![
            seq("positions", Ty::F64),
            seq("velocities", Ty::F64),
            seq("accelerations", Ty::F64),
            seq("effort", Ty::F64),
            f("time_from_start", DURATION),
        ],
    );
    msg(
        "trajectory_msgs/msg/JointTrajectory",
        vec![
            f("header", HEADER),
            seq("joint_names", Ty::Str),
            seq(
                "points",
                Ty::Nested("trajectory_msgs/msg/JointTrajectoryPoint"),
            ),
        ],
    );
    msg(
        "trajectory_msgs/msg/MultiDOFJointTrajectoryPoint",
        vec![
            seq("transforms", Ty::Nested("geometry_msgs/msg/Transform")),
            seq("velocities", Ty::Nested("geometry_msgs/msg/Twist")),
            seq("accelerations", Ty::Nested("geometry_msgs/msg/Twist")),
            f("time_from_start", DURATION),
        ],
    );
    msg(
        "trajectory_msgs/msg/MultiDOFJointTrajectory",
        vec![
            f("header", HEADER),
            seq("joint_names", Ty::Str),
            seq(
                "points",
                Ty::Nested("trajectory_msgs/msg/MultiDOFJointTrajectoryPoint"),
            ),
        ],
    );
    msg(
        "control_msgs/msg/JointTolerance",
        vec![
            f("name", Ty::Str),
            f("position", Ty::F64),
            f("velocity", Ty::F64),
            f("acceleration", Ty::F64),
        ],
    );
    msg(
        "control_msgs/msg/JointComponentTolerance",
        vec![
            f("joint_name", Ty::Str),
            f("component", Ty::U16),
            f("position", Ty::F64),
            f("velocity", Ty::F64),
            f("acceleration", Ty::F64),
        ],
    );
    msg(
        "franka_msgs/msg/GraspEpsilon",
        vec![f("inner", Ty::F64), f("outer", Ty::F64)],
    );
    service(
        &mut r,
        "action_msgs/srv/CancelGoal",
        vec![f("goal_info", Ty::Nested("action_msgs/msg/GoalInfo"))],
        vec![
            f("return_code", Ty::I8),
            seq("goals_canceling", Ty::Nested("action_msgs/msg/GoalInfo")),
        ],
    );
    let jtp = || Ty::Nested("trajectory_msgs/msg/JointTrajectoryPoint");
    let mdjtp = || Ty::Nested("trajectory_msgs/msg/MultiDOFJointTrajectoryPoint");
    action(
        &mut r,
        "control_msgs/action/FollowJointTrajectory",
        vec![
            f(
                "trajectory",
                Ty::Nested("trajectory_msgs/msg/JointTrajectory"),
            ),
            f(
                "multi_dof_trajectory",
                Ty::Nested("trajectory_msgs/msg/MultiDOFJointTrajectory"),
            ),
            seq(
                "path_tolerance",
                Ty::Nested("control_msgs/msg/JointTolerance"),
            ),
            seq(
                "component_path_tolerance",
                Ty::Nested("control_msgs/msg/JointComponentTolerance"),
            ),
            seq(
                "goal_tolerance",
                Ty::Nested("control_msgs/msg/JointTolerance"),
            ),
            seq(
                "component_goal_tolerance",
                Ty::Nested("control_msgs/msg/JointComponentTolerance"),
            ),
            f("goal_time_tolerance", DURATION),
        ],
        vec![f("error_code", Ty::I32), f("error_string", Ty::Str)],
        // control_msgs 5.x (Jazzy); 6.x (Kilted) adds `index` and
        // `multi_dof_index`. ProAct neither sends nor reads this feedback.
        vec![
            f("header", HEADER),
            seq("joint_names", Ty::Str),
            f("desired", jtp()),
            f("actual", jtp()),
            f("error", jtp()),
            seq("multi_dof_joint_names", Ty::Str),
            f("multi_dof_desired", mdjtp()),
            f("multi_dof_actual", mdjtp()),
            f("multi_dof_error", mdjtp()),
        ],
    );
    let result = || vec![f("success", Ty::Bool), f("error", Ty::Str)];
    let feedback = || vec![f("current_width", Ty::F64)];
    action(
        &mut r,
        "franka_msgs/action/Grasp",
        vec![
            f("width", Ty::F64),
            f("epsilon", Ty::Nested("franka_msgs/msg/GraspEpsilon")),
            f("speed", Ty::F64),
            f("force", Ty::F64),
        ],
        result(),
        feedback(),
    );
    action(
        &mut r,
        "franka_msgs/action/Move",
        vec![f("width", Ty::F64), f("speed", Ty::F64)],
        result(),
        feedback(),
    );
    r
}

fn leak(s: String) -> &'static str {
    Box::leak(s.into_boxed_str())
}

/// A service `name` (`pkg/srv/Name`): its request, response, event and
/// service types.
fn service(
    r: &mut BTreeMap<String, Vec<Field>>,
    name: &str,
    request: Vec<Field>,
    response: Vec<Field>,
) {
    let req = leak(format!("{name}_Request"));
    let resp = leak(format!("{name}_Response"));
    let event = leak(format!("{name}_Event"));
    r.insert(req.into(), request);
    r.insert(resp.into(), response);
    r.insert(
        event.into(),
        vec![
            f("info", Ty::Nested("service_msgs/msg/ServiceEventInfo")),
            Field {
                name: "request".into(),
                ty: Ty::Nested(req),
                shape: Shape::Bounded(1),
            },
            Field {
                name: "response".into(),
                ty: Ty::Nested(resp),
                shape: Shape::Bounded(1),
            },
        ],
    );
    r.insert(
        name.into(),
        vec![
            f("request_message", Ty::Nested(req)),
            f("response_message", Ty::Nested(resp)),
            f("event_message", Ty::Nested(event)),
        ],
    );
}

/// An action `name` (`pkg/action/Name`) and the types rosidl derives.
fn action(
    r: &mut BTreeMap<String, Vec<Field>>,
    name: &str,
    goal: Vec<Field>,
    result: Vec<Field>,
    feedback: Vec<Field>,
) {
    let g = leak(format!("{name}_Goal"));
    let res = leak(format!("{name}_Result"));
    let fb = leak(format!("{name}_Feedback"));
    r.insert(g.into(), goal);
    r.insert(res.into(), result);
    r.insert(fb.into(), feedback);
    service(
        r,
        &format!("{name}_SendGoal"),
        vec![f("goal_id", UUID), f("goal", Ty::Nested(g))],
        vec![f("accepted", Ty::Bool), f("stamp", TIME)],
    );
    service(
        r,
        &format!("{name}_GetResult"),
        vec![f("goal_id", UUID)],
        vec![f("status", Ty::I8), f("result", Ty::Nested(res))],
    );
    r.insert(
        format!("{name}_FeedbackMessage"),
        vec![f("goal_id", UUID), f("feedback", Ty::Nested(fb))],
    );
}

fn write_fields(out: &mut String, fields: &[Field]) {
    out.push('[');
    for (i, fl) in fields.iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        let _ = write!(
            out,
            "{{\"name\": \"{}\", \"type\": {{\"type_id\": {}, \"capacity\": {}, \"string_capacity\": 0, \"nested_type_name\": \"{}\"}}}}",
            fl.name,
            fl.type_id(),
            fl.capacity(),
            fl.nested()
        );
    }
    out.push(']');
}

/// The JSON that RIHS01 hashes, for `name` in `reg`; `None` for a type
/// (or a type it references) not in `reg`.
pub fn hashable_json_in(reg: &BTreeMap<String, Vec<Field>>, name: &str) -> Option<String> {
    let top = reg.get(name)?;
    let mut refs = BTreeSet::new();
    let mut queue: Vec<&str> = top
        .iter()
        .map(Field::nested)
        .filter(|n| !n.is_empty())
        .collect();
    while let Some(t) = queue.pop() {
        if refs.insert(t.to_string()) {
            queue.extend(
                reg.get(t)?
                    .iter()
                    .map(Field::nested)
                    .filter(|n| !n.is_empty()),
            );
        }
    }
    let mut out = String::with_capacity(1024);
    let _ = write!(
        out,
        "{{\"type_description\": {{\"type_name\": \"{name}\", \"fields\": "
    );
    write_fields(&mut out, top);
    out.push_str("}, \"referenced_type_descriptions\": [");
    for (i, t) in refs.iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        let _ = write!(out, "{{\"type_name\": \"{t}\", \"fields\": ");
        write_fields(&mut out, reg.get(t.as_str())?);
        out.push('}');
    }
    out.push_str("]}");
    Some(out)
}

/// `RIHS01_<sha256 hex>` of `name` in `reg`.
pub fn rihs01_in(reg: &BTreeMap<String, Vec<Field>>, name: &str) -> Option<String> {
    let json = hashable_json_in(reg, name)?;
    let digest = Sha256::digest(json.as_bytes());
    let mut h = String::from("RIHS01_");
    for b in digest {
        let _ = write!(h, "{b:02x}");
    }
    Some(h)
}

/// `RIHS01_<sha256 hex>` of `name` (`pkg/msg/Name`, `pkg/srv/Name`,
/// `pkg/action/Name_SendGoal`, …); `None` for a type not in the registry.
pub fn rihs01(name: &str) -> Option<String> {
    static CACHE: OnceLock<std::sync::Mutex<BTreeMap<String, String>>> = OnceLock::new();
    let cache = CACHE.get_or_init(Default::default);
    if let Ok(c) = cache.lock()
        && let Some(h) = c.get(name)
    {
        return Some(h.clone());
    }
    let h = rihs01_in(registry(), name)?;
    if let Ok(mut c) = cache.lock() {
        c.insert(name.to_string(), h.clone());
    }
    Some(h)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Published by ROS 2 Jazzy (generated `*__description.c` files and
    /// rmw_zenoh key expressions seen on live systems).
    const PUBLISHED: &[(&str, &str)] = &[
        (
            "builtin_interfaces/msg/Time",
            "b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197",
        ),
        (
            "std_msgs/msg/Header",
            "f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01",
        ),
        (
            "geometry_msgs/msg/Point",
            "6963084842a9b04494d6b2941d11444708d892da2f4b09843b9c43f42a7f6881",
        ),
        (
            "sensor_msgs/msg/Image",
            "d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47",
        ),
        (
            "sensor_msgs/msg/CameraInfo",
            "b3dfd68ff46c9d56c80fd3bd4ed22c7a4ddce8c8348f2f59c299e73118e7e275",
        ),
        (
            "sensor_msgs/msg/JointState",
            "a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e",
        ),
        (
            "std_msgs/msg/String",
            "df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
        ),
        (
            "tf2_msgs/msg/TFMessage",
            "e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
        ),
        (
            "unique_identifier_msgs/msg/UUID",
            "1b8e8aca958cbea28fe6ef60bf6c19b683c97a9ef60bb34752067d0f2f7ab437",
        ),
        (
            "service_msgs/msg/ServiceEventInfo",
            "41bcbbe07a75c9b52bc96bfd5c24d7f0fc0a08c0cb7921b3373c5732345a6f45",
        ),
        (
            "action_msgs/msg/GoalInfo",
            "6398fe763154554353930716b225947f93b672f0fb2e49fdd01bb7a7e37933e9",
        ),
        (
            "action_msgs/srv/CancelGoal",
            "573d8b0a534451d7bc2ac8c5ffde8ac14b8593b7001175d0cd6516dcbeb8689a",
        ),
        (
            "action_msgs/srv/CancelGoal_Request",
            "3d3c84653c1f96918086887e1dcb236faec88b81a5b14fd4cf4840065bcdf8af",
        ),
        (
            "action_msgs/srv/CancelGoal_Event",
            "178f81615ce6be41ad328211d7a56b08b00e73f41f0b8aec256b2f3ff97a5e7e",
        ),
    ];

    #[test]
    fn hashes_match_the_published_values() {
        for (name, hex) in PUBLISHED {
            let want = format!("RIHS01_{hex}");
            assert_eq!(rihs01(name).as_deref(), Some(want.as_str()), "{name}");
        }
    }

    #[test]
    fn the_service_machinery_matches_a_published_service() {
        // turtlesim/srv/Spawn: float32 x, y, theta; string name --- string name.
        let mut r = BTreeMap::new();
        service(
            &mut r,
            "turtlesim/srv/Spawn",
            vec![
                f("x", Ty::F32),
                f("y", Ty::F32),
                f("theta", Ty::F32),
                f("name", Ty::Str),
            ],
            vec![f("name", Ty::Str)],
        );
        let event = &r["turtlesim/srv/Spawn_Event"];
        assert_eq!(event[1].type_id(), 97);
        assert_eq!(event[1].capacity(), 1);
        // The registry is fixed; hash the Spawn types with it extended.
        let extended: BTreeMap<String, Vec<Field>> =
            registry().clone().into_iter().chain(r).collect();
        let hash = |name: &str| rihs01_in(&extended, name).unwrap_or_default();
        assert_eq!(
            hash("turtlesim/srv/Spawn"),
            "RIHS01_a71be24836f772debd6187dc8618cc47700d2602c7a3e2228bad67a8f5fd27b4"
        );
        assert_eq!(
            hash("turtlesim/srv/Spawn_Request"),
            "RIHS01_1e6ade2639543952ce3471ce7df5a75ec62040cebe60fca7c49be96cab87e47c"
        );
    }
}
