//! Any text as the quadruped's robot file, under the shipped café: the
//! scenario or an error that names the robot file.
#![no_main]

use hbt_protocol::load::{LoadOptions, load_scenario_text};
use libfuzzer_sys::fuzz_target;

const CAFE: &str = include_str!("../../deploy/scenarios/cafe.toml");
const ARM: &str = include_str!("../../deploy/robots/arm.toml");

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let kinds = [("arm", ARM), ("quadruped", text)];
    let opts = LoadOptions {
        builtin_kinds: &kinds,
        ..Default::default()
    };
    if let Err(e) = load_scenario_text("/nonexistent/cafe.toml".into(), CAFE.to_string(), opts) {
        let m = e.to_string();
        assert!(m.contains("quadruped") || m.contains("cafe.toml"), "{m}");
    }
});
