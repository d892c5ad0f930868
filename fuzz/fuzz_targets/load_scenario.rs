//! Any text as a scenario file (with the shipped robot kinds): a scenario
//! or an error that names the file.
#![no_main]

use hbt_protocol::load::{LoadOptions, load_scenario_text};
use libfuzzer_sys::fuzz_target;

const KINDS: &[(&str, &str)] = &[
    ("arm", include_str!("../../deploy/robots/arm.toml")),
    ("quadruped", include_str!("../../deploy/robots/quadruped.toml")),
    ("drone", include_str!("../../deploy/robots/drone.toml")),
];

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let opts = LoadOptions {
        builtin_kinds: KINDS,
        ..Default::default()
    };
    if let Err(e) = load_scenario_text("fuzz.toml".into(), text.to_string(), opts) {
        assert!(e.to_string().contains("fuzz.toml"), "{e}");
    }
});
