//! The HTTP/1.1 server: `GET` and `HEAD` of `/` (the status page) and `/metrics`, nothing
//! else. Every connection is bounded (headers within a time and a size, the whole
//! connection within a time) and so is their number; a slow or hostile client costs a
//! task for a few seconds, never the observations.

use std::convert::Infallible;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use bytes::Bytes;
use http_body_util::Full;
use hyper::body::{Body, Incoming};
use hyper::header::{self, HeaderValue};
use hyper::server::conn::http1;
use hyper::service::service_fn;
use hyper::{Method, Request, Response, StatusCode};
use hyper_util::rt::{TokioIo, TokioTimer};
use tokio::net::TcpListener;
use tokio::sync::Semaphore;
use tokio::task::JoinHandle;

use crate::status::Monitor;
use crate::{WebError, metrics, page};

/// The limits of every connection.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Time a client has to send a request's headers.
    pub header_timeout: Duration,
    /// Time a connection may stay open, however busy.
    pub connection_timeout: Duration,
    /// Connections served at once; more wait in the system's queue.
    pub connections: usize,
    /// Bytes of a request's line and headers (at least 8192, hyper's smallest buffer).
    pub header_bytes: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            header_timeout: Duration::from_secs(5),
            connection_timeout: Duration::from_secs(30),
            connections: 16,
            header_bytes: 16 * 1024,
        }
    }
}

/// The content security policy of the page: nothing runs, nothing loads, nothing posts.
const PAGE_POLICY: &str =
    "default-src 'none'; style-src 'unsafe-inline'; form-action 'none'; frame-ancestors 'none'";

/// A server bound to its address, not yet serving.
#[derive(Debug)]
pub struct Server {
    listener: TcpListener,
    limits: Limits,
}

impl Server {
    /// Binds `address`; the error (the port in use, an address not of this machine) is the
    /// caller's to report.
    pub async fn bind(address: SocketAddr, limits: Limits) -> std::io::Result<Server> {
        let listener = TcpListener::bind(address).await?;
        Ok(Server { listener, limits })
    }

    /// Returns the address bound (the port chosen when the configuration gave port 0).
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.listener.local_addr()
    }

    /// Serves `monitor` on the current runtime until the returned task is aborted.
    pub fn spawn(self, monitor: Arc<Monitor>) -> JoinHandle<()> {
        tokio::spawn(self.serve(monitor))
    }

    async fn serve(self, monitor: Arc<Monitor>) {
        let limits = self.limits;
        let slots = Arc::new(Semaphore::new(limits.connections.max(1)));
        loop {
            let Ok(slot) = slots.clone().acquire_owned().await else {
                return;
            };
            let stream = match self.listener.accept().await {
                Ok((stream, _)) => stream,
                Err(e) => {
                    // Out of file descriptors, mostly: wait rather than spin.
                    tracing::warn!(error = %e, "status page: accepting a connection failed");
                    tokio::time::sleep(Duration::from_millis(500)).await;
                    continue;
                }
            };
            let monitor = monitor.clone();
            tokio::spawn(async move {
                let service = service_fn(move |request| {
                    let monitor = monitor.clone();
                    async move { Ok::<_, Infallible>(respond(&monitor, &request).await) }
                });
                let connection = http1::Builder::new()
                    .timer(TokioTimer::new())
                    .header_read_timeout(limits.header_timeout)
                    .max_buf_size(limits.header_bytes.max(8192))
                    .serve_connection(TokioIo::new(stream), service);
                // A connection past its time is dropped, whatever it was doing.
                let _ = tokio::time::timeout(limits.connection_timeout, connection).await;
                drop(slot);
            });
        }
    }
}

/// Answers one request.
async fn respond(monitor: &Monitor, request: &Request<Incoming>) -> Response<Full<Bytes>> {
    if !matches!(*request.method(), Method::GET | Method::HEAD) {
        let mut response = plain(
            StatusCode::METHOD_NOT_ALLOWED,
            "This page is read-only: only GET and HEAD are answered.\n",
        );
        response
            .headers_mut()
            .insert(header::ALLOW, HeaderValue::from_static("GET, HEAD"));
        return response;
    }
    if request.body().size_hint().exact() != Some(0) {
        return plain(
            StatusCode::PAYLOAD_TOO_LARGE,
            "A GET or HEAD request has no body here.\n",
        );
    }
    let path = request.uri().path();
    let render: fn(&crate::Status) -> String = match path {
        "/" => page::render,
        "/metrics" => metrics::render,
        _ => return plain(StatusCode::NOT_FOUND, "Not found: try / or /metrics.\n"),
    };
    match monitor.status().await {
        Ok(status) => {
            let mut response = Response::new(Full::new(Bytes::from(render(&status))));
            let headers = response.headers_mut();
            if path == "/" {
                headers.insert(
                    header::CONTENT_TYPE,
                    HeaderValue::from_static("text/html; charset=utf-8"),
                );
                headers.insert(
                    header::CONTENT_SECURITY_POLICY,
                    HeaderValue::from_static(PAGE_POLICY),
                );
            } else {
                headers.insert(
                    header::CONTENT_TYPE,
                    HeaderValue::from_static(metrics::CONTENT_TYPE),
                );
            }
            common_headers(&mut response);
            response
        }
        Err(e) => failed(&e),
    }
}

fn failed(e: &WebError) -> Response<Full<Bytes>> {
    tracing::warn!(error = %e, "status page: cannot read the station's state");
    plain(
        StatusCode::INTERNAL_SERVER_ERROR,
        &format!("Cannot read the station's state: {e}\n"),
    )
}

fn plain(status: StatusCode, text: &str) -> Response<Full<Bytes>> {
    let mut response = Response::new(Full::new(Bytes::from(text.to_string())));
    *response.status_mut() = status;
    response.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("text/plain; charset=utf-8"),
    );
    common_headers(&mut response);
    response
}

fn common_headers(response: &mut Response<Full<Bytes>>) {
    let headers = response.headers_mut();
    headers.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    headers.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::status::{DeviceLink, StationInfo, SyncBacklog};
    use diflux_store::Store;
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    use tokio::net::TcpStream;

    async fn started(limits: Limits) -> (SocketAddr, JoinHandle<()>, tempfile::TempDir) {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(&dir.path().join("station.sqlite"))
            .await
            .unwrap();
        let monitor = Monitor::new(
            store,
            StationInfo {
                code: "TST".into(),
                name: "Test <Station>".into(),
                version: "0.0.0".into(),
            },
            vec![DeviceLink {
                name: "fluxgate".into(),
                link: "/dev/ttyTEST".into(),
            }],
            SyncBacklog::default(),
        );
        let server = Server::bind("127.0.0.1:0".parse().unwrap(), limits)
            .await
            .unwrap();
        let address = server.local_addr().unwrap();
        (address, server.spawn(Arc::new(monitor)), dir)
    }

    /// Sends `request` as is and returns everything the server answers before it closes.
    async fn exchange(address: SocketAddr, request: &str) -> String {
        let mut stream = TcpStream::connect(address).await.unwrap();
        // The server may answer and close before an oversized request is all written.
        let _ = stream.write_all(request.as_bytes()).await;
        let mut answer = Vec::new();
        let mut chunk = [0u8; 4096];
        while let Ok(n @ 1..) = stream.read(&mut chunk).await {
            answer.extend_from_slice(&chunk[..n]);
        }
        String::from_utf8_lossy(&answer).into_owned()
    }

    fn get(method: &str, path: &str) -> String {
        format!("{method} {path} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
    }

    #[tokio::test]
    async fn only_get_and_head_of_the_two_paths_are_answered() {
        let (address, server, _dir) = started(Limits::default()).await;
        let page = exchange(address, &get("GET", "/")).await;
        assert!(page.starts_with("HTTP/1.1 200 OK\r\n"), "{page}");
        assert!(
            page.contains("content-type: text/html; charset=utf-8"),
            "{page}"
        );
        assert!(page.contains("form-action 'none'"), "{page}");
        assert!(page.contains("Test &lt;Station&gt; (TST)"), "{page}");
        assert!(page.contains("No observation stored yet."), "{page}");
        assert!(
            !page.contains("<form") && !page.contains("<script"),
            "{page}"
        );

        let metrics = exchange(address, &get("GET", "/metrics?x=1")).await;
        assert!(metrics.contains(metrics::CONTENT_TYPE), "{metrics}");
        assert!(
            metrics.contains("diflux_device_errors_total{station=\"TST\",device=\"fluxgate\""),
            "{metrics}"
        );

        let head = exchange(address, &get("HEAD", "/metrics")).await;
        assert!(head.starts_with("HTTP/1.1 200 OK\r\n"), "{head}");
        assert!(
            head.ends_with("\r\n\r\n"),
            "a HEAD answer has no body: {head}"
        );

        for method in ["POST", "PUT", "DELETE", "PATCH", "OPTIONS"] {
            let answer = exchange(address, &get(method, "/")).await;
            assert!(answer.starts_with("HTTP/1.1 405"), "{method}: {answer}");
            assert!(answer.contains("allow: GET, HEAD"), "{method}: {answer}");
        }
        let body = "GET / HTTP/1.1\r\nHost: x\r\nContent-Length: 3\r\nConnection: close\r\n\r\nabc";
        assert!(exchange(address, body).await.starts_with("HTTP/1.1 413"));
        assert!(
            exchange(address, &get("GET", "/admin"))
                .await
                .starts_with("HTTP/1.1 404")
        );
        server.abort();
    }

    #[tokio::test]
    async fn slow_and_oversized_requests_are_cut_off() {
        let limits = Limits {
            header_timeout: Duration::from_millis(300),
            connection_timeout: Duration::from_secs(5),
            connections: 2,
            header_bytes: 8192,
        };
        let (address, server, _dir) = started(limits).await;
        // Half a request line, then silence: closed after the header timeout.
        let t0 = std::time::Instant::now();
        let answer = exchange(address, "GET / HT").await;
        assert!(t0.elapsed() < Duration::from_secs(3), "{:?}", t0.elapsed());
        assert!(!answer.contains("200 OK"), "{answer}");
        // Headers beyond the buffer are refused.
        let huge = format!(
            "GET / HTTP/1.1\r\nHost: x\r\nX-Big: {}\r\n\r\n",
            "a".repeat(64 * 1024)
        );
        let answer = exchange(address, &huge).await;
        assert!(answer.starts_with("HTTP/1.1 431"), "{answer}");
        // The server still answers afterwards.
        assert!(
            exchange(address, &get("GET", "/metrics"))
                .await
                .starts_with("HTTP/1.1 200")
        );
        server.abort();
    }
}
