//! The rmw_zenoh mapping (ROS 2 Jazzy/Kilted): data key expressions
//! `{domain}/{name}/{dds type}/{type hash}`, liveliness tokens
//! `@ros2_lv/{domain}/{zid}/{node id}/{entity id}/{kind}/{enclave}/{namespace}/{node}[/{name}/{type}/{hash}/{qos}]`
//! with `/` mangled to `%`, the QoS string, and the 33-byte attachment
//! every sample, query and reply carries.

use crate::hash;

/// What the type-hash part of a key holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum HashMode {
    /// `RIHS01_…` (Jazzy and later).
    #[default]
    Rihs01,
    /// `TypeHashNotSupported` (Humble-era peers).
    None,
}

/// How topics map onto Zenoh keys.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Mapping {
    /// rmw_zenoh: typed keys, liveliness tokens, attachments.
    #[default]
    RmwZenoh,
    /// zenoh-bridge-ros2dds: the topic name as the key, no tokens.
    Bridge,
}

/// `pkg/msg/Name` → `pkg::msg::dds_::Name_`.
pub fn dds_name(ros_name: &str) -> String {
    let mut parts: Vec<&str> = ros_name.split('/').collect();
    let last = parts.pop().unwrap_or_default();
    let mut s = parts.join("::");
    if !s.is_empty() {
        s.push_str("::dds_::");
    }
    s.push_str(last);
    s.push('_');
    s
}

/// The type hash as keys spell it.
pub fn hash_str(ros_name: &str, mode: HashMode) -> String {
    match mode {
        HashMode::Rihs01 => hash::rihs01(ros_name).unwrap_or_else(|| "TypeHashNotSupported".into()),
        HashMode::None => "TypeHashNotSupported".into(),
    }
}

/// A topic or service name without its leading and trailing `/`.
pub fn strip(name: &str) -> &str {
    name.trim_matches('/')
}

/// The data key of topic (or service) `name` of type `ros_type`.
pub fn data_key(
    domain: u32,
    name: &str,
    ros_type: &str,
    mode: HashMode,
    mapping: Mapping,
) -> String {
    match mapping {
        Mapping::RmwZenoh => format!(
            "{domain}/{}/{}/{}",
            strip(name),
            dds_name(ros_type),
            hash_str(ros_type, mode)
        ),
        Mapping::Bridge => strip(name).to_string(),
    }
}

/// `/` → `%` (an empty name is `%`).
pub fn mangle(s: &str) -> String {
    if s.is_empty() {
        return "%".into();
    }
    s.replace('/', "%")
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reliability {
    Reliable,
    BestEffort,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Durability {
    Volatile,
    TransientLocal,
}

/// The QoS parts ProAct sets (history KEEP_LAST, no deadline, lifespan or
/// manual liveliness).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    pub reliability: Reliability,
    pub durability: Durability,
    pub depth: u32,
}

impl Qos {
    /// rmw's default profile (reliable, volatile, keep last 10).
    pub const DEFAULT: Qos = Qos {
        reliability: Reliability::Reliable,
        durability: Durability::Volatile,
        depth: 10,
    };
    /// The sensor-data profile (best effort, keep last 5).
    pub const SENSOR: Qos = Qos {
        reliability: Reliability::BestEffort,
        durability: Durability::Volatile,
        depth: 5,
    };
    /// `/tf_static`'s (reliable, transient local, keep last 1).
    pub const LATCHED: Qos = Qos {
        reliability: Reliability::Reliable,
        durability: Durability::TransientLocal,
        depth: 1,
    };

    /// rmw_zenoh's QoS string: each field left empty where it equals the
    /// default profile (`reliability:durability:history,depth:deadline
    /// s,ns:lifespan s,ns:liveliness,lease s,ns`).
    pub fn to_keyexpr(&self) -> String {
        let rel = match self.reliability {
            Reliability::Reliable => "",
            Reliability::BestEffort => "2",
        };
        let dur = match self.durability {
            Durability::Volatile => "",
            Durability::TransientLocal => "1",
        };
        let depth = if self.depth == 10 {
            String::new()
        } else {
            self.depth.to_string()
        };
        format!("{rel}:{dur}:,{depth}:,:,:,,")
    }
}

/// The kind of a graph entity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EntityKind {
    Node,
    Publisher,
    Subscription,
    ServiceServer,
    ServiceClient,
}

impl EntityKind {
    pub fn code(self) -> &'static str {
        match self {
            EntityKind::Node => "NN",
            EntityKind::Publisher => "MP",
            EntityKind::Subscription => "MS",
            EntityKind::ServiceServer => "SS",
            EntityKind::ServiceClient => "SC",
        }
    }
}

/// Who owns an entity: the node and its session.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeName {
    pub domain: u32,
    /// The Zenoh session ID as rmw_zenoh prints it.
    pub zid: String,
    pub node_id: u32,
    /// `/` for the root namespace.
    pub namespace: String,
    pub name: String,
    /// `/` by default.
    pub enclave: String,
}

/// What a non-node entity adds to its token.
#[derive(Debug, Clone, Copy)]
pub struct TopicPart<'a> {
    pub name: &'a str,
    pub ros_type: &'a str,
    pub hash: HashMode,
    pub qos: Qos,
}

/// The liveliness token of entity `id` of `kind` on `node`.
pub fn liveliness(
    node: &NodeName,
    id: u32,
    kind: EntityKind,
    topic: Option<TopicPart<'_>>,
) -> String {
    let mut s = format!(
        "@ros2_lv/{}/{}/{}/{}/{}/{}/{}/{}",
        node.domain,
        node.zid,
        node.node_id,
        id,
        kind.code(),
        mangle(&node.enclave),
        mangle(&node.namespace),
        mangle(&node.name),
    );
    if let Some(t) = topic {
        s.push_str(&format!(
            "/{}/{}/{}/{}",
            mangle(t.name),
            dds_name(t.ros_type),
            hash_str(t.ros_type, t.hash),
            t.qos.to_keyexpr()
        ));
    }
    s
}

/// What travels with every sample, query and reply: the writer's
/// sequence number, its source timestamp and its GID (for a reply, the
/// request's sequence number and the client's GID).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Attachment {
    pub sequence: i64,
    /// Nanoseconds since the Unix epoch.
    pub stamp_ns: i64,
    pub gid: [u8; 16],
}

/// Why an attachment is not rmw_zenoh's.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "attachment of {len} bytes is not rmw_zenoh's 33 (i64 sequence, i64 timestamp, 0x10, 16-byte GID)"
)]
pub struct AttachmentError {
    pub len: usize,
}

impl Attachment {
    pub const LEN: usize = 33;

    pub fn encode(&self) -> [u8; 33] {
        let mut b = [0u8; 33];
        b[0..8].copy_from_slice(&self.sequence.to_le_bytes());
        b[8..16].copy_from_slice(&self.stamp_ns.to_le_bytes());
        b[16] = 16;
        b[17..33].copy_from_slice(&self.gid);
        b
    }

    pub fn decode(b: &[u8]) -> Result<Self, AttachmentError> {
        if b.len() != 33 || b[16] != 16 {
            return Err(AttachmentError { len: b.len() });
        }
        let mut seq = [0u8; 8];
        seq.copy_from_slice(&b[0..8]);
        let mut ts = [0u8; 8];
        ts.copy_from_slice(&b[8..16]);
        let mut gid = [0u8; 16];
        gid.copy_from_slice(&b[17..33]);
        Ok(Self {
            sequence: i64::from_le_bytes(seq),
            stamp_ns: i64::from_le_bytes(ts),
            gid,
        })
    }
}

/// The system clock in nanoseconds since the Unix epoch.
pub fn now_ns() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as i64)
        .unwrap_or(0)
}

/// A GID for an entity: the first 16 bytes of SHA-256 of its token.
pub fn gid_of(token: &str) -> [u8; 16] {
    use sha2::Digest;
    let d = sha2::Sha256::digest(token.as_bytes());
    let mut g = [0u8; 16];
    g.copy_from_slice(&d[..16]);
    g
}

#[cfg(test)]
mod tests {
    use super::*;

    fn node() -> NodeName {
        NodeName {
            domain: 0,
            zid: "5a4b3c2d1e0f".into(),
            node_id: 0,
            namespace: "/".into(),
            name: "proact_edge".into(),
            enclave: "/".into(),
        }
    }

    #[test]
    fn keys_are_rmw_zenohs() {
        assert_eq!(
            dds_name("sensor_msgs/msg/JointState"),
            "sensor_msgs::msg::dds_::JointState_"
        );
        assert_eq!(
            data_key(
                0,
                "/joint_states",
                "sensor_msgs/msg/JointState",
                HashMode::Rihs01,
                Mapping::RmwZenoh
            ),
            "0/joint_states/sensor_msgs::msg::dds_::JointState_/RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e"
        );
        assert_eq!(
            data_key(
                7,
                "/fr3_arm_controller/follow_joint_trajectory/_action/send_goal",
                "control_msgs/action/FollowJointTrajectory_SendGoal",
                HashMode::None,
                Mapping::RmwZenoh
            ),
            "7/fr3_arm_controller/follow_joint_trajectory/_action/send_goal/control_msgs::action::dds_::FollowJointTrajectory_SendGoal_/TypeHashNotSupported"
        );
        assert_eq!(
            data_key(
                0,
                "/camera/camera/color/image_raw",
                "sensor_msgs/msg/Image",
                HashMode::Rihs01,
                Mapping::Bridge
            ),
            "camera/camera/color/image_raw"
        );
    }

    #[test]
    fn liveliness_tokens_are_rmw_zenohs() {
        assert_eq!(
            liveliness(&node(), 0, EntityKind::Node, None),
            "@ros2_lv/0/5a4b3c2d1e0f/0/0/NN/%/%/proact_edge"
        );
        assert_eq!(
            liveliness(
                &node(),
                11,
                EntityKind::Subscription,
                Some(TopicPart {
                    name: "/joint_states",
                    ros_type: "sensor_msgs/msg/JointState",
                    hash: HashMode::None,
                    qos: Qos::SENSOR,
                })
            ),
            "@ros2_lv/0/5a4b3c2d1e0f/0/11/MS/%/%/proact_edge/%joint_states/sensor_msgs::msg::dds_::JointState_/TypeHashNotSupported/2::,5:,:,:,,"
        );
        assert_eq!(Qos::DEFAULT.to_keyexpr(), "::,:,:,:,,");
        assert_eq!(Qos::LATCHED.to_keyexpr(), ":1:,1:,:,:,,");
    }

    #[test]
    fn the_attachment_is_33_bytes() {
        let a = Attachment {
            sequence: 3,
            stamp_ns: 0x0102_0304_0506_0708,
            gid: [0xab; 16],
        };
        let b = a.encode();
        let mut want = vec![3, 0, 0, 0, 0, 0, 0, 0, 8, 7, 6, 5, 4, 3, 2, 1, 0x10];
        want.extend([0xab; 16]);
        assert_eq!(b.to_vec(), want);
        assert_eq!(Attachment::decode(&b), Ok(a));
        assert_eq!(
            Attachment::decode(&b[..32]),
            Err(AttachmentError { len: 32 })
        );
    }
}
