//! A loopback OpenAI-compatible server for tests (feature `testing`).
//!
//! [`TestServer`] listens on `127.0.0.1` at a free port and answers
//! `POST /v1/chat/completions` from a script: a queue of [`Reply`]s, or a handler that looks at
//! each [`ReceivedRequest`] (parsed back into a [`ChatRequest`]) and decides, so a test can play a
//! competent model, a broken one (malformed tool-call JSON, HTTP 500 or 429, 401) or a slow one
//! (a delay past the client's timeout). It records every request it received, headers included,
//! so tests can check what was sent.
//!
//! ```
//! use graspgraph_providers::testing::{Reply, TestServer};
//! use graspgraph_providers::{ChatModel, ChatRequest, Message, OpenAiClient};
//! let server = TestServer::scripted([Reply::tool_call("pick_object", r#"{"object_name":"orange"}"#)]);
//! let mut client = OpenAiClient::new(server.endpoint("test-model")).expect("no key needed");
//! let response = client.complete(&ChatRequest::new(vec![Message::user("pick the orange")])).expect("answers");
//! assert_eq!(response.message.tool_calls[0].name, "pick_object");
//! assert_eq!(server.received()[0].chat.as_ref().expect("parsed").messages[0].text_content(), "pick the orange");
//! ```

use std::collections::VecDeque;
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::Duration;

use crate::chat::{ChatRequest, Message, ToolCallRequest, Usage};
use crate::openai::EndpointConfig;
use crate::wire;

/// What the server answers to one request.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Reply {
    /// HTTP 200 with this assistant message (ids of tool calls left empty are filled in).
    Message(Message),
    /// An HTTP error status with a body and an optional `Retry-After` header (seconds).
    Status {
        /// The status code, e.g. 500, 429 or 401.
        status: u16,
        /// The response body.
        body: String,
        /// The `Retry-After` header's value in seconds.
        retry_after_secs: Option<u32>,
    },
    /// HTTP 200 with this raw body (e.g. something that is not a chat completion).
    RawBody(String),
    /// The inner reply after a delay (to make a client time out).
    Delayed {
        /// Seconds to wait before answering.
        delay_secs: f64,
        /// What to answer then.
        reply: Box<Reply>,
    },
}

impl Reply {
    /// An assistant message of text.
    pub fn text(text: impl Into<String>) -> Self {
        Self::Message(Message::assistant(text))
    }

    /// One tool call with these raw argument text (sent as is, even if not valid JSON).
    pub fn tool_call(name: impl Into<String>, arguments: impl Into<String>) -> Self {
        Self::Message(Message::assistant_tool_calls(vec![ToolCallRequest {
            id: String::new(),
            name: name.into(),
            arguments: arguments.into(),
        }]))
    }

    /// An HTTP error status with a body.
    pub fn status(status: u16, body: impl Into<String>) -> Self {
        Self::Status {
            status,
            body: body.into(),
            retry_after_secs: None,
        }
    }

    /// This reply after `delay_secs`.
    #[must_use]
    pub fn delayed(self, delay_secs: f64) -> Self {
        Self::Delayed {
            delay_secs,
            reply: Box::new(self),
        }
    }
}

/// One request the server received.
#[derive(Debug, Clone)]
pub struct ReceivedRequest {
    /// The request path, e.g. `/v1/chat/completions`.
    pub path: String,
    /// All headers as (name, value) pairs, names lower-cased.
    pub headers: Vec<(String, String)>,
    /// The raw body.
    pub body: String,
    /// The model name the request asked for (when the body parsed).
    pub model: Option<String>,
    /// The body parsed back into a request (None when it is not a chat-completions body).
    pub chat: Option<ChatRequest>,
}

impl ReceivedRequest {
    /// The value of header `name` (case-insensitive).
    pub fn header(&self, name: &str) -> Option<&str> {
        let name = name.to_lowercase();
        self.headers
            .iter()
            .find(|(key, _)| *key == name)
            .map(|(_, value)| value.as_str())
    }
}

type Handler = Box<dyn FnMut(&ReceivedRequest) -> Reply + Send>;

/// A loopback OpenAI-compatible chat-completions server; stops when dropped.
pub struct TestServer {
    base_url: String,
    received: Arc<Mutex<Vec<ReceivedRequest>>>,
    server: Arc<tiny_http::Server>,
    thread: Option<JoinHandle<()>>,
}

impl std::fmt::Debug for TestServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TestServer")
            .field("base_url", &self.base_url)
            .finish_non_exhaustive()
    }
}

impl TestServer {
    /// A server answering requests with `replies` in order, then HTTP 500 "script exhausted".
    pub fn scripted(replies: impl IntoIterator<Item = Reply>) -> Self {
        let mut queue: VecDeque<Reply> = replies.into_iter().collect();
        Self::with_handler(move |_| {
            queue.pop_front().unwrap_or_else(|| {
                Reply::status(
                    500,
                    "test server script exhausted: no reply left for this request",
                )
            })
        })
    }

    /// A server answering each request with what `handler` returns for it (called in order).
    ///
    /// # Panics
    /// When no loopback port can be bound (a broken test machine).
    pub fn with_handler(handler: impl FnMut(&ReceivedRequest) -> Reply + Send + 'static) -> Self {
        #[expect(
            clippy::expect_used,
            reason = "test utility: without a loopback socket no test can run"
        )]
        let server = Arc::new(tiny_http::Server::http("127.0.0.1:0").expect("bind 127.0.0.1:0"));
        let port = server
            .server_addr()
            .to_ip()
            .map_or(0, |address| address.port());
        let received = Arc::new(Mutex::new(Vec::new()));
        let thread = {
            let server = Arc::clone(&server);
            let received = Arc::clone(&received);
            let handler: Handler = Box::new(handler);
            std::thread::spawn(move || serve(&server, &received, handler))
        };
        Self {
            base_url: format!("http://127.0.0.1:{port}/v1"),
            received,
            server,
            thread: Some(thread),
        }
    }

    /// The base URL to configure a client with, `http://127.0.0.1:PORT/v1`.
    pub fn base_url(&self) -> &str {
        &self.base_url
    }

    /// An endpoint for this server and `model`, with no key, a 5 s timeout and fast retries
    /// (10 ms initial backoff) so tests stay quick.
    pub fn endpoint(&self, model: &str) -> EndpointConfig {
        EndpointConfig {
            timeout_secs: 5.0,
            initial_backoff_secs: 0.01,
            max_backoff_secs: 0.05,
            ..EndpointConfig::new(self.base_url.clone(), model)
        }
    }

    /// The requests received so far, in order.
    pub fn received(&self) -> Vec<ReceivedRequest> {
        self.received
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
    }
}

impl Drop for TestServer {
    fn drop(&mut self) {
        self.server.unblock();
        if let Some(thread) = self.thread.take() {
            // A panic in the handler already failed the test that caused it.
            let _ = thread.join();
        }
    }
}

fn serve(server: &tiny_http::Server, received: &Mutex<Vec<ReceivedRequest>>, mut handler: Handler) {
    let mut next_call_id = 0_usize;
    for mut request in server.incoming_requests() {
        let mut body = String::new();
        if request.as_reader().read_to_string(&mut body).is_err() {
            body.clear();
        }
        let parsed = serde_json::from_str(&body)
            .ok()
            .and_then(|json| wire::parse_request(&json).ok());
        let record = ReceivedRequest {
            path: request.url().to_owned(),
            headers: request
                .headers()
                .iter()
                .map(|header| {
                    (
                        header.field.as_str().as_str().to_lowercase(),
                        header.value.as_str().to_owned(),
                    )
                })
                .collect(),
            body,
            model: parsed.as_ref().map(|(model, _)| model.clone()),
            chat: parsed.map(|(_, chat)| chat),
        };
        received
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .push(record.clone());
        let reply = if record.path.trim_end_matches('/') == "/v1/chat/completions" {
            handler(&record)
        } else {
            Reply::status(404, format!("no route {}", record.path))
        };
        let model = record.model.unwrap_or_default();
        let prompt_tokens = u64::try_from(record.body.len() / 4).unwrap_or(u64::MAX);
        let (delay_secs, response) = render(reply, &model, prompt_tokens, &mut next_call_id);
        // Answer on a thread of its own so a delayed reply does not hold up the next request.
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_secs_f64(delay_secs));
            // The client may have given up (timeout); nothing to do then.
            let _ = request.respond(response);
        });
    }
}

fn render(
    reply: Reply,
    model: &str,
    prompt_tokens: u64,
    next_call_id: &mut usize,
) -> (f64, tiny_http::Response<std::io::Cursor<Vec<u8>>>) {
    let json_header = tiny_http::Header::from_bytes("Content-Type", "application/json")
        .unwrap_or_else(|()| unreachable!("a constant, valid header"));
    match reply {
        Reply::Message(mut message) => {
            for call in &mut message.tool_calls {
                if call.id.is_empty() {
                    *next_call_id += 1;
                    call.id = format!("call_{next_call_id}");
                }
            }
            let completion_chars: usize = message.text_content().len()
                + message
                    .tool_calls
                    .iter()
                    .map(|call| call.name.len() + call.arguments.len())
                    .sum::<usize>();
            let usage = Usage {
                prompt_tokens,
                completion_tokens: u64::try_from(completion_chars / 4 + 1).unwrap_or(u64::MAX),
            };
            let body = wire::response_body(model, &message, usage).to_string();
            (
                0.0,
                tiny_http::Response::from_string(body).with_header(json_header),
            )
        }
        Reply::Status {
            status,
            body,
            retry_after_secs,
        } => {
            let mut response = tiny_http::Response::from_string(body).with_status_code(status);
            if let Some(secs) = retry_after_secs
                && let Ok(header) = tiny_http::Header::from_bytes("Retry-After", secs.to_string())
            {
                response.add_header(header);
            }
            (0.0, response)
        }
        Reply::RawBody(body) => (
            0.0,
            tiny_http::Response::from_string(body).with_header(json_header),
        ),
        Reply::Delayed { delay_secs, reply } => {
            let (inner_delay, response) = render(*reply, model, prompt_tokens, next_call_id);
            (delay_secs + inner_delay, response)
        }
    }
}

/// A way for a server to misbehave, for [`FaultServer`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Fault {
    /// Read the request and never answer (the connection stays open).
    NoAnswer,
    /// Send 200 and headers promising a body, then nothing.
    HangAfterHeaders,
    /// Send 200 and headers, then one byte of the body every 100 ms, forever.
    Trickle,
    /// Send 200 and a chunked body that never ends, as fast as the client reads.
    EndlessStream,
    /// Send 200 with a `Content-Length` of 1 GiB and stream it.
    HugeBody,
    /// Answer 429 with `Retry-After: 999999`.
    HugeRetryAfter,
    /// Read part of the request and close the connection (a reset, the request unread).
    Reset,
    /// Answer 200 with an HTML page (a proxy's error page).
    Html,
    /// Answer 200 with a body that is not UTF-8.
    InvalidUtf8,
}

impl Fault {
    /// Every fault, for a test that tries them all.
    pub const ALL: [Fault; 9] = [
        Fault::NoAnswer,
        Fault::HangAfterHeaders,
        Fault::Trickle,
        Fault::EndlessStream,
        Fault::HugeBody,
        Fault::HugeRetryAfter,
        Fault::Reset,
        Fault::Html,
        Fault::InvalidUtf8,
    ];
}

/// A loopback server on raw TCP that misbehaves on every connection as its [`Fault`] says
/// (tiny_http cannot send broken answers); stops accepting when dropped.
pub struct FaultServer {
    base_url: String,
    connections: Arc<Mutex<usize>>,
    stop: Arc<std::sync::atomic::AtomicBool>,
    address: std::net::SocketAddr,
    thread: Option<JoinHandle<()>>,
}

impl std::fmt::Debug for FaultServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FaultServer")
            .field("base_url", &self.base_url)
            .finish_non_exhaustive()
    }
}

impl FaultServer {
    /// A server answering every request with `fault`.
    ///
    /// # Panics
    /// When no loopback port can be bound (a broken test machine).
    pub fn new(fault: Fault) -> Self {
        #[expect(
            clippy::expect_used,
            reason = "test utility: without a loopback socket no test can run"
        )]
        let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind 127.0.0.1:0");
        #[expect(clippy::expect_used, reason = "a bound socket has an address")]
        let address = listener.local_addr().expect("bound address");
        let connections = Arc::new(Mutex::new(0));
        let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let thread = {
            let connections = Arc::clone(&connections);
            let stop = Arc::clone(&stop);
            std::thread::spawn(move || {
                for stream in listener.incoming() {
                    if stop.load(std::sync::atomic::Ordering::SeqCst) {
                        break;
                    }
                    let Ok(stream) = stream else { continue };
                    *connections.lock().unwrap_or_else(PoisonError::into_inner) += 1;
                    std::thread::spawn(move || misbehave(stream, fault));
                }
            })
        };
        Self {
            base_url: format!("http://{address}/v1"),
            connections,
            stop,
            address,
            thread: Some(thread),
        }
    }

    /// The base URL to configure a client with.
    pub fn base_url(&self) -> &str {
        &self.base_url
    }

    /// How many connections it accepted (one per attempt).
    pub fn connections(&self) -> usize {
        *self
            .connections
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
    }
}

impl Drop for FaultServer {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::SeqCst);
        // Wake the accepting thread so it sees the flag.
        let _ = std::net::TcpStream::connect(self.address);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// Reads a request's head and body (by `Content-Length`); false when the client went away.
fn read_request(stream: &mut std::net::TcpStream) -> bool {
    use std::io::Read;
    let mut data = Vec::new();
    let mut buf = [0_u8; 4096];
    let head_end = loop {
        if let Some(i) = data.windows(4).position(|w| w == b"\r\n\r\n") {
            break i + 4;
        }
        match stream.read(&mut buf) {
            Ok(0) | Err(_) => return false,
            Ok(n) => data.extend_from_slice(&buf[..n]),
        }
    };
    let head = String::from_utf8_lossy(&data[..head_end]).to_lowercase();
    let length: usize = head
        .lines()
        .find_map(|l| l.strip_prefix("content-length:"))
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or(0);
    while data.len() < head_end + length {
        match stream.read(&mut buf) {
            Ok(0) | Err(_) => return false,
            Ok(n) => data.extend_from_slice(&buf[..n]),
        }
    }
    true
}

/// Waits until the client closes the connection.
fn hold(stream: &mut std::net::TcpStream) {
    use std::io::Read;
    let mut buf = [0_u8; 1024];
    while matches!(stream.read(&mut buf), Ok(n) if n > 0) {}
}

fn misbehave(mut stream: std::net::TcpStream, fault: Fault) {
    use std::io::{Read, Write};
    if fault == Fault::Reset {
        // Closing with the request unread makes the kernel answer with a reset.
        let mut first = [0_u8; 16];
        let _ = stream.read(&mut first);
        return;
    }
    if !read_request(&mut stream) {
        return;
    }
    let simple = |status: &str, content_type: &str, extra: &str, body: &[u8]| {
        let mut out = format!(
            "HTTP/1.1 {status}\r\nContent-Type: {content_type}\r\nContent-Length: {}\r\n{extra}Connection: close\r\n\r\n",
            body.len()
        )
        .into_bytes();
        out.extend_from_slice(body);
        out
    };
    let _ = match fault {
        Fault::NoAnswer => {
            hold(&mut stream);
            Ok(())
        }
        Fault::HangAfterHeaders => stream
            .write_all(b"HTTP/1.1 200 OK\r\nContent-Type: application/json\r\nContent-Length: 1000\r\n\r\n{\"id\"")
            .map(|()| hold(&mut stream)),
        Fault::Trickle => stream
            .write_all(b"HTTP/1.1 200 OK\r\nContent-Type: application/json\r\nContent-Length: 100000\r\n\r\n")
            .and_then(|()| loop {
                stream.write_all(b" ")?;
                std::thread::sleep(Duration::from_millis(100));
            }),
        Fault::EndlessStream => stream
            .write_all(b"HTTP/1.1 200 OK\r\nContent-Type: text/event-stream\r\nTransfer-Encoding: chunked\r\n\r\n")
            .and_then(|()| {
                let data = "data: {\"choices\":[{\"delta\":{\"content\":\"more \"}}]}\n\n".repeat(200);
                let chunk = format!("{:x}\r\n{data}\r\n", data.len());
                loop {
                    stream.write_all(chunk.as_bytes())?;
                }
            }),
        Fault::HugeBody => stream
            .write_all(b"HTTP/1.1 200 OK\r\nContent-Type: application/json\r\nContent-Length: 1073741824\r\n\r\n")
            .and_then(|()| {
                let block = vec![b' '; 64 * 1024];
                loop {
                    stream.write_all(&block)?;
                }
            }),
        Fault::HugeRetryAfter => stream.write_all(&simple(
            "429 Too Many Requests",
            "application/json",
            "Retry-After: 999999\r\n",
            br#"{"error":{"message":"rate limited"}}"#,
        )),
        Fault::Html => stream.write_all(&simple(
            "200 OK",
            "text/html",
            "",
            b"<html><body><h1>502 Bad Gateway</h1></body></html>",
        )),
        Fault::InvalidUtf8 => stream.write_all(&simple(
            "200 OK",
            "application/json",
            "",
            b"{\"choices\":[{\"message\":{\"role\":\"assistant\",\"content\":\"\xff\xfe\xc3\"}}]}",
        )),
        Fault::Reset => Ok(()),
    };
}
