//! The scenario and workcell file parsers on arbitrary text: a file a user
//! wrote may be refused with a message, never panic.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let path = Path::new("fuzz.toml");
    if let Err(e) = proact_sim::scenario::Scenario::parse(&text, path) {
        assert!(!e.to_string().is_empty());
    }
    if let Err(e) = proact_model::Workcell::parse(&text, path) {
        assert!(!e.to_string().is_empty());
    }
});
