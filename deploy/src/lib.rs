//! A mission's processes: the built-in files, the in-process and Zenoh
//! drivers (`in_process`, `net`: the role pumps and the launcher), the run's
//! records, log, report and web view. The `hbt` command (`cli/`) and the
//! benchmarks (`bench/`) call into here; so do the end-to-end tests.

pub mod builtin;
pub mod in_process;
pub mod log;
pub mod mission;
pub mod net;
pub mod record;
pub mod report;
pub mod timing;
pub mod ui;
