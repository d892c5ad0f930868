//! The live web view (`hbt run --in-process --ui`, `hbt replay DIR --ui`): each
//! robot's tree at any tick of the run, new nodes highlighted, local and
//! delegated expansions marked, the events (failure nodes, extensions, Alex's
//! decisions and reasons) up to that tick, and a timeline to scrub. Served
//! from the binary on 127.0.0.1.

pub mod server;
pub mod view;

pub use view::View;

use std::net::TcpListener;
use std::sync::{Arc, Mutex};

/// A running view server; dropping it stops the server.
pub struct Ui {
    pub view: Arc<Mutex<View>>,
    pub url: String,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Ui {
    /// Serves `view` on 127.0.0.1:`port` (0: any free port).
    pub fn start(view: View, port: u16) -> std::io::Result<Ui> {
        let listener = TcpListener::bind(("127.0.0.1", port))?;
        let url = format!("http://{}/", listener.local_addr()?);
        let view = Arc::new(Mutex::new(view));
        let (stop, stopped) = tokio::sync::oneshot::channel();
        let v = view.clone();
        let thread = std::thread::Builder::new().name("hbt-ui".into()).spawn(move || {
            if let Err(e) = server::serve(listener, v, stopped) {
                tracing::warn!(target: "hbt::note", kind = "ui_stopped", "the view's server stopped: {e}");
            }
        })?;
        Ok(Ui {
            view,
            url,
            stop: Some(stop),
            thread: Some(thread),
        })
    }
}

impl Drop for Ui {
    fn drop(&mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
