//! Plan replies, built in one place: the service answers with these, and so
//! do in-process planners (evaluation) and the tests' fake links.

use proact_protocol::{
    Action, ErrorCode, PlanReply, PlanRequest, ReplyError, ReplyStatus, RobotId, V1,
};

/// Who answered: the backend's name and model.
#[derive(Debug, Clone, Copy)]
pub struct Answerer<'a> {
    pub backend: &'a str,
    pub model: Option<&'a str>,
}

impl<'a> Answerer<'a> {
    /// The builtin planner.
    pub const BUILTIN: Answerer<'static> = Answerer {
        backend: "builtin",
        model: None,
    };

    /// The backend of `planner`.
    pub fn of(planner: &'a crate::planner::Planner) -> Self {
        let b = planner.backend();
        Self {
            backend: b.name(),
            model: b.model(),
        }
    }
}

/// The reply skeleton for (`robot`, `request_id`, `seq`): status ok, no plan,
/// no attempts yet.
pub fn to(
    robot: RobotId,
    request_id: &str,
    seq: u64,
    by: Answerer<'_>,
    latency_ms: f64,
) -> PlanReply {
    PlanReply {
        v: V1,
        robot,
        request_id: request_id.to_owned(),
        seq,
        status: ReplyStatus::Ok,
        plan: Vec::new(),
        backend: by.backend.to_owned(),
        model: by.model.map(str::to_owned),
        latency_ms,
        attempts: 0,
        usage: None,
        error: None,
    }
}

/// The reply to `req` once planned: the plan, or the error it came to.
pub fn planned(
    req: &PlanRequest,
    by: Answerer<'_>,
    latency_ms: f64,
    attempts: u32,
    result: Result<Vec<Action>, (ErrorCode, String)>,
) -> PlanReply {
    let mut reply = to(req.robot.clone(), &req.request_id, req.seq, by, latency_ms);
    reply.attempts = attempts;
    match result {
        Ok(plan) => reply.plan = plan,
        Err((code, message)) => {
            reply.status = ReplyStatus::Error;
            reply.error = Some(ReplyError {
                code,
                message,
                retry_after_ms: None,
            });
        }
    }
    reply
}

/// An error reply to (`robot`, `request_id`, `seq`) without planning (a
/// refused request, a deadline, a shutdown).
pub fn refused(
    robot: RobotId,
    request_id: &str,
    seq: u64,
    by: Answerer<'_>,
    latency_ms: f64,
    code: ErrorCode,
    message: String,
) -> PlanReply {
    PlanReply {
        status: ReplyStatus::Error,
        error: Some(ReplyError {
            code,
            message,
            retry_after_ms: None,
        }),
        ..to(robot, request_id, seq, by, latency_ms)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replies_echo_the_request_and_name_who_answered() {
        let req: PlanRequest = proact_protocol::decode(
            br#"{"v":1,"robot":"r1","request_id":"r1-3","seq":3,"reason":"initial","disturbances":[],
                "goal":{"v":1,"text":"sort"},"state":{"v":1,"robot":"r1","seq":1,"stamp_ms":0,
                "objects":[],"containers":[],"gripper":{"holding":null}},"done":[]}"#,
        )
        .expect("request");
        let ok = planned(&req, Answerer::BUILTIN, 1.5, 1, Ok(vec![]));
        assert_eq!((ok.seq, ok.request_id.as_str()), (3, "r1-3"));
        assert_eq!(ok.status, ReplyStatus::Ok);
        assert_eq!(ok.backend, "builtin");
        let bad = planned(
            &req,
            Answerer {
                backend: "openai",
                model: Some("gpt-4o"),
            },
            2.0,
            2,
            Err((ErrorCode::InvalidPlan, "no".into())),
        );
        assert_eq!(bad.status, ReplyStatus::Error);
        assert_eq!(bad.model.as_deref(), Some("gpt-4o"));
        assert_eq!(bad.error.map(|e| e.code), Some(ErrorCode::InvalidPlan));
        proact_protocol::encode(&ok).expect("a valid reply");
    }
}
