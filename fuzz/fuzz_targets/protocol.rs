//! Every decoder on arbitrary bytes: it may refuse them, it must not panic,
//! and whatever it accepts must encode and decode to the same value.
#![no_main]

use libfuzzer_sys::fuzz_target;
use proact_protocol::{
    EnvState, Event, Goal, Message, Plan, PlanReply, PlanRequest, Stats, decode, encode,
};

fn check<M: Message + PartialEq + std::fmt::Debug>(data: &[u8]) {
    if let Ok(msg) = decode::<M>(data) {
        let bytes = encode(&msg).expect("a decoded message re-encodes");
        assert_eq!(decode::<M>(&bytes).expect("and re-decodes"), msg);
    }
}

fuzz_target!(|data: &[u8]| {
    check::<EnvState>(data);
    check::<Goal>(data);
    check::<Plan>(data);
    check::<PlanRequest>(data);
    check::<PlanReply>(data);
    check::<Event>(data);
    check::<Stats>(data);
});
