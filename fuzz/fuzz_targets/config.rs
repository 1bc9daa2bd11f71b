//! Arbitrary UTF-8 into the configuration parser: it may refuse the text (that is its job), but
//! it must never panic, and whatever it accepts must validate.
#![no_main]

use aeroscrew_sim::SimConfig;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match SimConfig::from_toml(text, "fuzz.toml") {
        Ok(cfg) => assert!(cfg.validate().is_ok(), "accepted an invalid config"),
        Err(e) => {
            // The error must format (it is what the user sees).
            let _ = e.to_string();
        }
    }
});
