//! The `hbt` command's library: the built-in files, the in-process driver and
//! the run's printed report. The binary (`main.rs`) parses arguments and calls
//! into here; the end-to-end tests call the same functions.

pub mod bench;
pub mod builtin;
pub mod coherent;
pub mod in_process;
pub mod log;
pub mod mission;
pub mod net;
pub mod record;
pub mod report;
pub mod timing;
pub mod ui;
