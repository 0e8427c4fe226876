//! What an episode came to.

/// The counts of one episode. The agent fills in what it can know; a
/// simulated rig adds what only the simulator's truth can tell (success on
/// the true scene, wasted actions, detection latencies).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Outcome {
    /// The goal was reached (as perceived by the agent; on the
    /// simulator's truth once a rig has scored it).
    pub success: bool,
    /// Actions executed to the end.
    pub steps: u32,
    pub replans: u32,
    pub planner_calls: u32,
    /// Actions a perfect observer would not have started (scored by a rig).
    pub wasted_actions: u32,
    /// Each of them: the true object's uid (`None`: no true object) and
    /// whether it was a pick. An evaluation excuses those its perfect
    /// observer took too (a blocker moved aside out of its target).
    pub wasted_by: Vec<(Option<u32>, bool)>,
    pub aborted_actions: u32,
    pub failed_actions: u32,
    /// Seconds from each disturbance happening to Φ reporting it (scored by
    /// a rig, which knows when it happened).
    pub detection_latency_s: Vec<f64>,
    /// The same, with the kind of each disturbance.
    pub detection_latency_by_kind: Vec<(proact_protocol::DisturbanceKind, f64)>,
    /// Disturbances that fired and that Φ never reported (scored by a rig).
    pub missed_detections: u32,
    /// Φ reports that concern nothing that happened (scored by a rig).
    pub false_detections: u32,
    /// Seconds the episode took on the agent's clock.
    pub time_s: f64,
    /// Seconds spent in actions (started to finished, stopped or failed).
    pub action_s: f64,
    /// The longest single action, seconds.
    pub longest_action_s: f64,
    /// The plan ran out on a goal that assigns nothing (text only): not
    /// a success, since it cannot be checked (`plan_completed`).
    pub plan_completed: bool,
    /// Replans the relevance filter saved.
    pub filtered: u32,
    /// Contacts of the robot with the world that began (scored by a rig's
    /// contact judge, contract §12); any fails the episode.
    pub contacts: u32,
    /// The same by `robot part/world part`.
    pub contact_pairs: std::collections::BTreeMap<String, u32>,
    /// The plan length of the first adopted plan.
    pub first_plan_len: u32,
}
