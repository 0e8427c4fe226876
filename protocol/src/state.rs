//! `EnvState`: the paper's s(t), as the edge publishes it.

use std::borrow::Cow;
use std::collections::HashSet;
use std::fmt;

use schemars::{JsonSchema, Schema, SchemaGenerator, json_schema};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::geometry::Pose;
use crate::ids::{ContainerId, ObjectId, RobotId};
use crate::validate::{Invalid, Path, Validate, all_finite, text};
use crate::version::V1;

/// The longest label accepted (`"mustard_bottle"` is 14).
pub const MAX_LABEL_LEN: usize = 64;

/// Where an object is: on the table, in the gripper, or inside a container.
/// On the wire it is one string: `"table"`, `"gripper"` or a container ID.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Location {
    Table,
    Gripper,
    Container(ContainerId),
}

impl Location {
    pub fn as_str(&self) -> &str {
        match self {
            Location::Table => "table",
            Location::Gripper => "gripper",
            Location::Container(c) => c.as_str(),
        }
    }

    pub fn container(&self) -> Option<&ContainerId> {
        match self {
            Location::Container(c) => Some(c),
            _ => None,
        }
    }
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl Serialize for Location {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

impl<'de> Deserialize<'de> for Location {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = Cow::<'de, str>::deserialize(d)?;
        match &*s {
            "table" => Ok(Location::Table),
            "gripper" => Ok(Location::Gripper),
            other => ContainerId::new(other)
                .map(Location::Container)
                .map_err(|e| {
                    serde::de::Error::custom(format_args!(
                        "invalid location: expected \"table\", \"gripper\" or a container ID; {e}"
                    ))
                }),
        }
    }
}

impl JsonSchema for Location {
    fn schema_name() -> Cow<'static, str> {
        Cow::Borrowed("Location")
    }

    fn json_schema(_: &mut SchemaGenerator) -> Schema {
        json_schema!({
            "description": "\"table\", \"gripper\" or the ID of a container in the same state.",
            "type": "string",
            "pattern": "^[A-Za-z0-9_-]{1,64}$",
        })
    }
}

/// One tracked object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Object {
    /// Persistent ID from the tracker.
    pub id: ObjectId,
    /// Class label, e.g. `"tennis_ball"`.
    #[schemars(length(min = 1, max = 64))]
    pub label: String,
    pub pose: Pose,
    pub location: Location,
    /// Detection confidence in `[0, 1]`.
    #[schemars(range(min = 0.0, max = 1.0))]
    pub confidence: f32,
    /// The label's category in the edge's object library (`"food"`), what
    /// goals' `assign` keys name; absent: the catalog's (contract §4).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(length(min = 1, max = 64))]
    pub category: Option<String>,
}

impl Object {
    /// The category the edge reported, if any.
    pub fn category(&self) -> Option<&str> {
        self.category.as_deref()
    }
}

/// A container with its axis-aligned bounds in the robot base frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Container {
    pub id: ContainerId,
    #[schemars(length(min = 1, max = 64))]
    pub label: String,
    /// Lower corner `[x, y, z]`, metres.
    pub min: [f64; 3],
    /// Upper corner `[x, y, z]`, metres; every component above `min`'s.
    pub max: [f64; 3],
}

impl Container {
    /// Whether `p` lies within the bounds (inclusive).
    pub fn contains(&self, p: [f64; 3]) -> bool {
        (0..3).all(|i| self.min[i] <= p[i] && p[i] <= self.max[i])
    }
}

/// What the gripper holds.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Gripper {
    pub holding: Option<ObjectId>,
}

/// The environment state s(t).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct EnvState {
    pub v: V1,
    pub robot: RobotId,
    /// Increases with every state the edge publishes.
    pub seq: u64,
    /// Milliseconds on the edge's clock (simulation time in the simulator).
    pub stamp_ms: u64,
    pub objects: Vec<Object>,
    pub containers: Vec<Container>,
    pub gripper: Gripper,
}

impl EnvState {
    pub fn object(&self, id: ObjectId) -> Option<&Object> {
        self.objects.iter().find(|o| o.id == id)
    }

    pub fn container(&self, id: &str) -> Option<&Container> {
        self.containers.iter().find(|c| c.id == id)
    }
}

pub(crate) fn label(at: Path<'_>, s: &str) -> Result<(), Invalid> {
    text(at, s, MAX_LABEL_LEN, false)
}

impl Validate for Object {
    fn validate_at(&self, at: Path<'_>) -> Result<(), Invalid> {
        label(at.field("label"), &self.label)?;
        if let Some(c) = &self.category {
            label(at.field("category"), c)?;
        }
        self.pose.validate_at(at.field("pose"))?;
        let c = f64::from(self.confidence);
        if !(0.0..=1.0).contains(&c) {
            return Err(at
                .field("confidence")
                .invalid(format_args!("{c} is outside [0, 1]")));
        }
        Ok(())
    }
}

impl Validate for Container {
    fn validate_at(&self, at: Path<'_>) -> Result<(), Invalid> {
        label(at.field("label"), &self.label)?;
        all_finite(at.field("min"), &self.min)?;
        all_finite(at.field("max"), &self.max)?;
        if let Some(axis) = (0..3).find(|&i| self.min[i] >= self.max[i]) {
            let name = ["x", "y", "z"][axis];
            return Err(at.field("max").invalid(format_args!(
                "{name} bound {} is not above min {}",
                self.max[axis], self.min[axis]
            )));
        }
        Ok(())
    }
}

impl Validate for EnvState {
    fn validate_at(&self, at: Path<'_>) -> Result<(), Invalid> {
        let containers = at.field("containers");
        let mut container_ids = HashSet::with_capacity(self.containers.len());
        for (i, c) in self.containers.iter().enumerate() {
            let here = containers.index(i);
            c.validate_at(here)?;
            if !container_ids.insert(c.id.as_str()) {
                return Err(here
                    .field("id")
                    .invalid(format_args!("container {:?} appears twice", c.id.as_str())));
            }
        }
        let objects = at.field("objects");
        let mut object_ids = HashSet::with_capacity(self.objects.len());
        let mut in_gripper = None;
        for (i, o) in self.objects.iter().enumerate() {
            let here = objects.index(i);
            o.validate_at(here)?;
            if !object_ids.insert(o.id) {
                return Err(here
                    .field("id")
                    .invalid(format_args!("object {} appears twice", o.id)));
            }
            match &o.location {
                Location::Container(c) if !container_ids.contains(c.as_str()) => {
                    return Err(here.field("location").invalid(format_args!(
                        "names container {:?}, which is not in containers",
                        c.as_str()
                    )));
                }
                Location::Gripper => {
                    if let Some(other) = in_gripper.replace(o.id) {
                        return Err(here.field("location").invalid(format_args!(
                            "objects {other} and {} are both in the gripper",
                            o.id
                        )));
                    }
                }
                _ => {}
            }
        }
        let holding = at.field("gripper");
        let holding = holding.field("holding");
        if self.gripper.holding != in_gripper {
            return Err(match (self.gripper.holding, in_gripper) {
                (Some(h), _) if !object_ids.contains(&h) => {
                    holding.invalid(format_args!("names object {h}, which is not in objects"))
                }
                (Some(h), _) => holding.invalid(format_args!(
                    "says {h}, but object {h}'s location is not \"gripper\""
                )),
                (None, Some(g)) => holding.invalid(format_args!(
                    "is null, but object {g}'s location is \"gripper\""
                )),
                (None, None) => unreachable!("equal options"),
            });
        }
        Ok(())
    }
}
