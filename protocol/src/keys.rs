//! The Zenoh key space (`../shared/CONTRACT.md` §2), built and parsed in one
//! place. Nothing else in ProAct formats a key expression by hand.
//!
//! ```text
//! {prefix}/robots/{robot}/state|image|events|plan|goal|alive
//! {prefix}/planner/{robot}/plan          queryable, declared on {prefix}/planner/*/plan
//! {prefix}/planner/alive/{instance}      liveliness token
//! {prefix}/planner/stats                 queryable
//! ```
//!
//! A robot may be called `alive`: `{prefix}/planner/alive/plan` is then both
//! its plan key and the liveliness key of an instance called `plan`, but
//! queries and liveliness tokens never meet, so the two cannot be confused.

use std::fmt;

use crate::ids::{InstanceId, RobotId};

/// The default key-space prefix.
pub const DEFAULT_PREFIX: &str = "proact";

/// What a robot publishes or listens to under `{prefix}/robots/{robot}/`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RobotTopic {
    /// `EnvState` JSON, ≥ 10 Hz while running and on every change.
    State,
    /// The augmented image (JPEG or PNG bytes).
    Image,
    /// `Event` JSON.
    Events,
    /// The adopted `Plan` JSON.
    Plan,
    /// `Goal` JSON; the edge subscribes.
    Goal,
    /// The edge's liveliness token.
    Alive,
}

impl RobotTopic {
    pub const ALL: [RobotTopic; 6] = [
        RobotTopic::State,
        RobotTopic::Image,
        RobotTopic::Events,
        RobotTopic::Plan,
        RobotTopic::Goal,
        RobotTopic::Alive,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            RobotTopic::State => "state",
            RobotTopic::Image => "image",
            RobotTopic::Events => "events",
            RobotTopic::Plan => "plan",
            RobotTopic::Goal => "goal",
            RobotTopic::Alive => "alive",
        }
    }

    fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.as_str() == s)
    }
}

/// A key of the ProAct key space, parsed.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Key {
    Robot {
        robot: RobotId,
        topic: RobotTopic,
    },
    PlannerPlan {
        robot: RobotId,
    },
    /// A plan query addressed to one instance of a planner pool.
    PlannerPlanAt {
        robot: RobotId,
        instance: InstanceId,
    },
    PlannerAlive {
        instance: InstanceId,
    },
    /// A pool instance's liveliness token saying it serves this robot.
    PlannerOwner {
        robot: RobotId,
        instance: InstanceId,
    },
    PlannerStats,
}

/// Why a prefix is not usable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid key prefix {prefix:?}: {reason}")]
pub struct PrefixError {
    pub prefix: String,
    pub reason: &'static str,
}

/// The key space under one prefix.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct KeySpace {
    prefix: String,
}

impl Default for KeySpace {
    fn default() -> Self {
        Self {
            prefix: DEFAULT_PREFIX.to_owned(),
        }
    }
}

impl fmt::Display for KeySpace {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.prefix)
    }
}

impl KeySpace {
    /// A key space under `prefix`: one or more `/`-separated chunks, none
    /// empty, without wildcards (`*`), verbatim chunks (`$`) or the
    /// characters Zenoh reserves (`#`, `?`).
    pub fn new(prefix: impl Into<String>) -> Result<Self, PrefixError> {
        let prefix = prefix.into();
        let reason = if prefix.is_empty() {
            Some("is empty")
        } else if prefix.starts_with('/') || prefix.ends_with('/') {
            Some("must not start or end with '/'")
        } else if prefix.split('/').any(str::is_empty) {
            Some("has an empty chunk ('//')")
        } else if prefix.contains(['*', '$', '#', '?']) {
            Some("must not contain '*', '$', '#' or '?'")
        } else if prefix.chars().any(|c| c.is_whitespace() || c.is_control()) {
            Some("must not contain whitespace")
        } else {
            None
        };
        match reason {
            Some(reason) => Err(PrefixError { prefix, reason }),
            None => Ok(Self { prefix }),
        }
    }

    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// `{prefix}/robots/{robot}/{topic}`
    pub fn robot(&self, robot: &RobotId, topic: RobotTopic) -> String {
        format!("{}/robots/{robot}/{}", self.prefix, topic.as_str())
    }

    /// `{prefix}/robots/*/{topic}`: the topic of every robot.
    pub fn all_robots(&self, topic: RobotTopic) -> String {
        format!("{}/robots/*/{}", self.prefix, topic.as_str())
    }

    pub fn state(&self, robot: &RobotId) -> String {
        self.robot(robot, RobotTopic::State)
    }

    pub fn image(&self, robot: &RobotId) -> String {
        self.robot(robot, RobotTopic::Image)
    }

    pub fn events(&self, robot: &RobotId) -> String {
        self.robot(robot, RobotTopic::Events)
    }

    pub fn plan(&self, robot: &RobotId) -> String {
        self.robot(robot, RobotTopic::Plan)
    }

    pub fn goal(&self, robot: &RobotId) -> String {
        self.robot(robot, RobotTopic::Goal)
    }

    pub fn alive(&self, robot: &RobotId) -> String {
        self.robot(robot, RobotTopic::Alive)
    }

    /// `{prefix}/planner/{robot}/plan`: where an edge sends its plan query.
    pub fn planner_plan(&self, robot: &RobotId) -> String {
        format!("{}/planner/{robot}/plan", self.prefix)
    }

    /// `{prefix}/planner/*/plan`: what the planner declares its queryable on.
    pub fn planner_plan_queryable(&self) -> String {
        format!("{}/planner/*/plan", self.prefix)
    }

    /// `{prefix}/planner/{robot}/plan/{instance}`: a plan query addressed to
    /// one instance of a planner pool (the one whose owner token names it).
    pub fn planner_plan_at(&self, robot: &RobotId, instance: &InstanceId) -> String {
        format!("{}/planner/{robot}/plan/{instance}", self.prefix)
    }

    /// `{prefix}/planner/*/plan/{instance}`: what an instance declares its
    /// addressed queryable on.
    pub fn planner_plan_at_queryable(&self, instance: &InstanceId) -> String {
        format!("{}/planner/*/plan/{instance}", self.prefix)
    }

    /// `{prefix}/planner/{robot}/plan/*`: the robot's queries addressed to
    /// any instance (ACLs).
    pub fn planner_plan_at_any(&self, robot: &RobotId) -> String {
        format!("{}/planner/{robot}/plan/*", self.prefix)
    }

    /// `{prefix}/planner/owner/{robot}/{instance}`: the liveliness token by
    /// which a pool instance says it serves `robot`.
    pub fn planner_owner(&self, robot: &RobotId, instance: &InstanceId) -> String {
        format!("{}/planner/owner/{robot}/{instance}", self.prefix)
    }

    /// `{prefix}/planner/owner/{robot}/*`: the instances serving `robot`.
    pub fn planner_owner_any(&self, robot: &RobotId) -> String {
        format!("{}/planner/owner/{robot}/*", self.prefix)
    }

    /// `{prefix}/planner/alive/{instance}`: a planner's liveliness token.
    pub fn planner_alive(&self, instance: &InstanceId) -> String {
        format!("{}/planner/alive/{instance}", self.prefix)
    }

    /// `{prefix}/planner/alive/*`: every planner's liveliness token.
    pub fn planner_alive_any(&self) -> String {
        format!("{}/planner/alive/*", self.prefix)
    }

    /// `{prefix}/planner/stats`
    pub fn planner_stats(&self) -> String {
        format!("{}/planner/stats", self.prefix)
    }

    /// Parses a concrete key of this key space; `None` for keys outside it,
    /// wildcards, or chunks that are not valid IDs.
    pub fn parse(&self, key: &str) -> Option<Key> {
        let rest = key.strip_prefix(self.prefix.as_str())?.strip_prefix('/')?;
        let chunks: Vec<&str> = rest.split('/').collect();
        match chunks.as_slice() {
            ["robots", robot, topic] => Some(Key::Robot {
                robot: RobotId::new(*robot).ok()?,
                topic: RobotTopic::parse(topic)?,
            }),
            ["planner", "stats"] => Some(Key::PlannerStats),
            ["planner", "alive", instance] => Some(Key::PlannerAlive {
                instance: InstanceId::new(*instance).ok()?,
            }),
            ["planner", robot, "plan"] => Some(Key::PlannerPlan {
                robot: RobotId::new(*robot).ok()?,
            }),
            ["planner", "owner", robot, instance] => Some(Key::PlannerOwner {
                robot: RobotId::new(*robot).ok()?,
                instance: InstanceId::new(*instance).ok()?,
            }),
            ["planner", robot, "plan", instance] => Some(Key::PlannerPlanAt {
                robot: RobotId::new(*robot).ok()?,
                instance: InstanceId::new(*instance).ok()?,
            }),
            _ => None,
        }
    }

    /// The robot a plan query is for, from the query's key (general or
    /// addressed to an instance).
    pub fn parse_planner_plan(&self, key: &str) -> Option<RobotId> {
        match self.parse(key)? {
            Key::PlannerPlan { robot } | Key::PlannerPlanAt { robot, .. } => Some(robot),
            // `{prefix}/planner/owner/plan/{i}` also parses as the owner
            // token of robot "plan"; as a query key it is robot "owner".
            Key::PlannerOwner { robot, .. } if robot.as_str() == "plan" => {
                RobotId::new("owner").ok()
            }
            // `{prefix}/planner/alive/plan` also parses as the liveliness key
            // of an instance called "plan"; as a query key it is robot "alive".
            Key::PlannerAlive { .. } if key.ends_with("/alive/plan") => RobotId::new("alive").ok(),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn r(s: &str) -> RobotId {
        RobotId::new(s).expect("valid robot id")
    }

    #[test]
    fn builds_the_contract_keys() {
        let k = KeySpace::default();
        let r1 = r("r1");
        assert_eq!(k.state(&r1), "proact/robots/r1/state");
        assert_eq!(k.image(&r1), "proact/robots/r1/image");
        assert_eq!(k.events(&r1), "proact/robots/r1/events");
        assert_eq!(k.plan(&r1), "proact/robots/r1/plan");
        assert_eq!(k.goal(&r1), "proact/robots/r1/goal");
        assert_eq!(k.alive(&r1), "proact/robots/r1/alive");
        assert_eq!(k.planner_plan(&r1), "proact/planner/r1/plan");
        assert_eq!(k.planner_plan_queryable(), "proact/planner/*/plan");
        let i = InstanceId::new("p0").expect("valid");
        assert_eq!(k.planner_alive(&i), "proact/planner/alive/p0");
        assert_eq!(k.planner_alive_any(), "proact/planner/alive/*");
        assert_eq!(k.planner_stats(), "proact/planner/stats");
        assert_eq!(k.planner_plan_at(&r1, &i), "proact/planner/r1/plan/p0");
        assert_eq!(k.planner_plan_at_queryable(&i), "proact/planner/*/plan/p0");
        assert_eq!(k.planner_owner(&r1, &i), "proact/planner/owner/r1/p0");
        assert_eq!(k.planner_owner_any(&r1), "proact/planner/owner/r1/*");
        assert_eq!(k.all_robots(RobotTopic::Alive), "proact/robots/*/alive");
    }

    #[test]
    fn parse_inverts_build() {
        let k = KeySpace::new("site/a").expect("valid");
        let r1 = r("r-1");
        for topic in RobotTopic::ALL {
            assert_eq!(
                k.parse(&k.robot(&r1, topic)),
                Some(Key::Robot {
                    robot: r1.clone(),
                    topic
                })
            );
        }
        assert_eq!(
            k.parse(&k.planner_plan(&r1)),
            Some(Key::PlannerPlan { robot: r1.clone() })
        );
        assert_eq!(k.parse(&k.planner_stats()), Some(Key::PlannerStats));
        assert_eq!(k.parse_planner_plan(&k.planner_plan(&r1)), Some(r1.clone()));
        assert_eq!(
            k.parse_planner_plan("site/a/planner/alive/plan"),
            Some(r("alive"))
        );
        let i = InstanceId::new("cloud-2").expect("valid");
        assert_eq!(
            k.parse(&k.planner_plan_at(&r1, &i)),
            Some(Key::PlannerPlanAt {
                robot: r1.clone(),
                instance: i.clone()
            })
        );
        assert_eq!(
            k.parse_planner_plan(&k.planner_plan_at(&r1, &i)),
            Some(r1.clone())
        );
        assert_eq!(
            k.parse(&k.planner_owner(&r1, &i)),
            Some(Key::PlannerOwner {
                robot: r1.clone(),
                instance: i.clone()
            })
        );
        // An owner token is not a plan query, except the one spelling that
        // is both (robot "owner" asking instance `i`).
        assert_eq!(k.parse_planner_plan(&k.planner_owner(&r1, &i)), None);
        assert_eq!(
            k.parse_planner_plan(&k.planner_plan_at(&r("owner"), &i)),
            Some(r("owner"))
        );
    }

    #[test]
    fn parse_rejects_foreign_and_malformed_keys() {
        let k = KeySpace::default();
        for bad in [
            "other/robots/r1/state",
            "proactx/robots/r1/state",
            "proact/robots/r1/unknown",
            "proact/robots/*/state",
            "proact/robots/r1/state/extra",
            "proact/planner/r1",
            "proact/planner/r$1/plan",
            "proact",
            "",
        ] {
            assert_eq!(k.parse(bad), None, "{bad}");
        }
        assert_eq!(k.parse_planner_plan("proact/robots/r1/plan"), None);
    }

    #[test]
    fn prefix_validation() {
        assert!(KeySpace::new("proact").is_ok());
        assert!(KeySpace::new("lab/cell-3").is_ok());
        for bad in ["", "/a", "a/", "a//b", "a/*", "a/**", "$*", "a b", "a#"] {
            assert!(KeySpace::new(bad).is_err(), "{bad}");
        }
    }
}
