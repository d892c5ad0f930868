//! The view's web server: `GET /` is the page (built into the binary),
//! `GET /view.json` the run so far. axum on a runtime of its own thread, so
//! that the view serves any number of connections at once (the page polls;
//! a second tab or a script may too) whatever the command's own runtime is
//! doing.

use super::view::View;
use axum::Router;
use axum::extract::State;
use axum::http::header;
use axum::response::{Html, IntoResponse};
use axum::routing::get;
use std::sync::{Arc, Mutex};

/// The page: plain HTML and JavaScript, no build step.
pub const PAGE: &str = include_str!("page.html");

/// The view's routes; anything else is a 404.
pub fn router(view: Arc<Mutex<View>>) -> Router {
    Router::new()
        .route("/", get(page))
        .route("/index.html", get(page))
        .route("/view.json", get(view_json))
        .with_state(view)
}

/// The page, with the run as it is now inside it: the page draws it at
/// once instead of after its first poll.
async fn page(State(view): State<Arc<Mutex<View>>>) -> impl IntoResponse {
    let json = {
        let v = view.lock().unwrap_or_else(|e| e.into_inner());
        serde_json::to_string(&*v).unwrap_or_else(|_| "null".into())
    };
    // Inside <script>, a "</" would end it.
    let page = PAGE.replacen("/*VIEW*/", &json.replace("</", "<\\/"), 1);
    ([(header::CACHE_CONTROL, "no-store")], Html(page))
}

async fn view_json(State(view): State<Arc<Mutex<View>>>) -> impl IntoResponse {
    // A writer that panicked left a view that is still worth showing.
    let v = view.lock().unwrap_or_else(|e| e.into_inner());
    let body = serde_json::to_string(&*v).unwrap_or_default();
    (
        [
            (header::CONTENT_TYPE, "application/json"),
            (header::CACHE_CONTROL, "no-store"),
        ],
        body,
    )
}

/// Serves `view` on `listener` until `stop` fires (or its sender is
/// dropped); then open connections are dropped with the runtime.
pub fn serve(
    listener: std::net::TcpListener,
    view: Arc<Mutex<View>>,
    stop: tokio::sync::oneshot::Receiver<()>,
) -> std::io::Result<()> {
    listener.set_nonblocking(true)?;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    rt.block_on(async move {
        let listener = tokio::net::TcpListener::from_std(listener)?;
        tokio::select! {
            served = axum::serve(listener, router(view)).into_future() => served,
            _ = stop => Ok(()),
        }
    })
}
