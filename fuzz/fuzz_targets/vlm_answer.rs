//! The VLM answer parser on arbitrary text: a model may answer anything;
//! the parser finds a plan or says what is wrong, never panics.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    match proact_cloud::parse::parse_answer(&text) {
        Ok(steps) => assert!(steps.len() <= text.len()),
        Err(e) => assert!(!e.message.is_empty()),
    }
    for line in text.lines().take(8) {
        let _ = proact_cloud::parse::parse_call(line);
    }
});
