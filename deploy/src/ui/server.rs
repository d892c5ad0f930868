//! The view's web server: `GET /` is the page (built into the binary),
//! `GET /view.json` the run so far. Plain HTTP/1.1 on a loopback socket, one
//! request per connection: the page polls, nothing else talks to it.

use super::view::View;
use std::io::{BufRead, BufReader, Write};
use std::net::{TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// The page: plain HTML and JavaScript, no build step.
pub const PAGE: &str = include_str!("page.html");

/// Serves `view` until `stop` is set (checked at each connection and every
/// 100 ms while idle).
pub fn serve(listener: TcpListener, view: Arc<Mutex<View>>, stop: Arc<AtomicBool>) {
    let _ = listener.set_nonblocking(true);
    while !stop.load(Ordering::SeqCst) {
        match listener.accept() {
            Ok((conn, _)) => {
                let _ = conn.set_nonblocking(false);
                let _ = handle(conn, &view);
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(100))
            }
            Err(_) => std::thread::sleep(Duration::from_millis(100)),
        }
    }
}

fn handle(conn: TcpStream, view: &Mutex<View>) -> std::io::Result<()> {
    conn.set_read_timeout(Some(Duration::from_secs(5)))?;
    let mut reader = BufReader::new(conn.try_clone()?);
    let mut line = String::new();
    reader.read_line(&mut line)?;
    // Drain the headers.
    loop {
        let mut h = String::new();
        if reader.read_line(&mut h)? == 0 || h == "\r\n" {
            break;
        }
    }
    let path = line.split_whitespace().nth(1).unwrap_or("/");
    let path = path.split('?').next().unwrap_or("/");
    let (status, kind, body) = match path {
        "/" | "/index.html" => ("200 OK", "text/html; charset=utf-8", PAGE.to_string()),
        "/view.json" => {
            let v = view.lock().expect("view lock");
            (
                "200 OK",
                "application/json",
                serde_json::to_string(&*v).unwrap_or_default(),
            )
        }
        _ => ("404 Not Found", "text/plain", "not found".to_string()),
    };
    let mut conn = conn;
    write!(
        conn,
        "HTTP/1.1 {status}\r\nContent-Type: {kind}\r\nContent-Length: {}\r\nCache-Control: no-store\r\nConnection: close\r\n\r\n{body}",
        body.len()
    )?;
    conn.flush()
}
