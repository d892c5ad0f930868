//! A run's record read back as it was written, and a record that is not
//! one refused with the file and the line.

use hbt_deploy::mission::{MissionOptions, run_in_process};
use hbt_deploy::record::{RecordError, RecordHeader, read, write};
use std::sync::Arc;

fn cafe_record(dir: &std::path::Path) -> (hbt_deploy::mission::MissionResult, std::path::PathBuf) {
    let scn = Arc::new(hbt_deploy::builtin::load("cafe").unwrap());
    let opts = MissionOptions {
        record: true,
        ..Default::default()
    };
    let result = run_in_process(scn, &opts, &mut |_| {}).unwrap();
    let header = RecordHeader {
        scenario: "cafe".into(),
        seed: 0,
    };
    let file = write(dir, &header, &result).unwrap();
    (result, file)
}

#[test]
fn a_record_reads_back_as_written() {
    let dir = tempfile::tempdir().unwrap();
    let (result, file) = cafe_record(dir.path());
    let back = read(&file).unwrap();
    assert_eq!(back.header.scenario, "cafe");
    assert_eq!(back.entries.len(), result.record.len());
    let r = back.result.expect("the result line");
    assert_eq!(
        (r.success, r.ticks, r.actions),
        (true, result.ticks, result.actions)
    );
    assert_eq!(r.reason, result.reason);
}

#[test]
fn a_bad_record_names_its_line() {
    let dir = tempfile::tempdir().unwrap();
    let (_, file) = cafe_record(dir.path());
    let text = std::fs::read_to_string(&file).unwrap();
    let bad_line = |text: String| {
        std::fs::write(&file, text).unwrap();
        match read(&file) {
            Err(RecordError::Bad { line, message, .. }) => (line, message),
            other => panic!("not refused: {other:?}"),
        }
    };
    let (line, message) = bad_line(text.replacen("\"scenario\"", "\"scene\"", 1));
    assert!(
        line == 1 && message.starts_with("not a record header"),
        "{message}"
    );
    let (line, message) = bad_line(format!("{text}{{\"tick\": 1}}\n"));
    assert_eq!(
        (line, message.as_str()),
        (text.lines().count() + 1, "a line after the result")
    );
    let cut: Vec<&str> = text.lines().take(3).collect();
    let (line, message) = bad_line(cut.join("\n") + "\n{\"tick\": 1}\n");
    assert!(
        line == 4 && message.starts_with("not a record entry"),
        "{message}"
    );
}
