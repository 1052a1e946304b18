//! Integration tests of the providers crate: the OpenAI-compatible client against the loopback
//! test server (real HTTP), transcripts of real exchanges, and the embedded local model.

use graspgraph_providers::testing::{Fault, FaultServer, Reply, TestServer};
use graspgraph_providers::{
    ChatModel, ChatRequest, EndpointConfig, Message, OpenAiClient, ProviderError, Recorded,
    ReplayModel, ToolChoice, ToolSpec, TranscriptWriter, UsageTotals,
};
use serde_json::json;
use std::time::{Duration, Instant};

const SECRET: &str = "sk-test-5f1b2c9e-this-must-never-leak";
const KEY_VAR: &str = "GRASPGRAPH_TEST_API_KEY";

/// A client for `endpoint` whose key variable holds [`SECRET`] (tests cannot set process
/// environment variables safely while other tests run).
fn client_with_key(endpoint: EndpointConfig) -> OpenAiClient {
    OpenAiClient::with_env(endpoint.with_api_key_env(KEY_VAR), |name| {
        (name == KEY_VAR).then(|| SECRET.to_owned())
    })
    .expect("the key variable is set")
}

fn pick_tool() -> ToolSpec {
    ToolSpec {
        name: "pick_object".into(),
        description: "Pick up the named object.".into(),
        parameters: json!({
            "type": "object",
            "properties": {"object_name": {"type": "string", "enum": ["orange", "cup"]}},
            "required": ["object_name"],
        }),
    }
}

fn pick_request() -> ChatRequest {
    ChatRequest {
        tools: vec![pick_tool()],
        tool_choice: ToolChoice::Required,
        ..ChatRequest::new(vec![
            Message::system("You control a robot arm."),
            Message::user("Pick up the orange."),
        ])
    }
}

#[test]
fn tool_call_round_trip_sends_bearer_key_tools_and_messages() {
    let server = TestServer::scripted([Reply::tool_call(
        "pick_object",
        r#"{"object_name":"orange"}"#,
    )]);
    let mut client = client_with_key(server.endpoint("gpt-4.1"));
    let response = client
        .complete(&pick_request())
        .expect("the server answers");
    let call = &response.message.tool_calls[0];
    assert_eq!(call.name, "pick_object");
    assert_eq!(
        call.parse_arguments().expect("valid JSON")["object_name"],
        "orange"
    );
    assert!(!call.id.is_empty());
    assert!(response.usage.prompt_tokens > 0);
    assert_eq!(response.model, "gpt-4.1");

    let received = server.received();
    assert_eq!(received.len(), 1);
    assert_eq!(received[0].path, "/v1/chat/completions");
    assert_eq!(
        received[0].header("authorization"),
        Some(format!("Bearer {SECRET}").as_str())
    );
    let sent = received[0].chat.as_ref().expect("a chat request");
    assert_eq!(sent, &pick_request());
    assert_eq!(received[0].model.as_deref(), Some("gpt-4.1"));
}

#[test]
fn malformed_tool_arguments_reach_the_caller_verbatim() {
    let broken = r#"{"object_name": "orange""#;
    let server = TestServer::scripted([Reply::tool_call("pick_object", broken)]);
    let mut client = OpenAiClient::new(server.endpoint("m")).expect("no key needed");
    let response = client.complete(&pick_request()).expect("HTTP succeeded");
    assert_eq!(response.message.tool_calls[0].arguments, broken);
    assert!(response.message.tool_calls[0].parse_arguments().is_err());
}

#[test]
fn server_errors_and_rate_limits_are_retried_then_succeed() {
    let server = TestServer::scripted([
        Reply::status(500, "internal error"),
        Reply::Status {
            status: 429,
            body: "slow down".into(),
            retry_after_secs: Some(0),
        },
        Reply::status(503, "overloaded"),
        Reply::text("done"),
    ]);
    let mut client = OpenAiClient::new(server.endpoint("m")).expect("no key needed");
    let response = client
        .complete(&ChatRequest::new(vec![Message::user("hi")]))
        .expect("fourth attempt succeeds");
    assert_eq!(response.message.text_content(), "done");
    assert_eq!(server.received().len(), 4);
}

#[test]
fn retries_are_bounded_and_the_error_names_status_attempts_and_url() {
    let server = TestServer::scripted(std::iter::repeat_n(Reply::status(502, "bad gateway"), 10));
    let endpoint = EndpointConfig {
        max_retries: 2,
        ..server.endpoint("m")
    };
    let mut client = OpenAiClient::new(endpoint).expect("no key needed");
    let error = client
        .complete(&ChatRequest::new(vec![Message::user("hi")]))
        .expect_err("every attempt fails");
    assert!(
        matches!(
            error,
            ProviderError::Http {
                status: 502,
                attempts: 3,
                ..
            }
        ),
        "{error:?}"
    );
    assert!(error.to_string().contains(server.base_url()), "{error}");
    assert_eq!(server.received().len(), 3);
}

#[test]
fn a_slow_server_times_out_and_is_retried_within_bounds() {
    let server =
        TestServer::scripted([Reply::text("too late").delayed(2.0), Reply::text("in time")]);
    let endpoint = EndpointConfig {
        timeout_secs: 0.3,
        max_retries: 1,
        ..server.endpoint("m")
    };
    let mut client = OpenAiClient::new(endpoint.clone()).expect("no key needed");
    let response = client
        .complete(&ChatRequest::new(vec![Message::user("hi")]))
        .expect("the retry is answered in time");
    assert_eq!(response.message.text_content(), "in time");

    let server = TestServer::scripted([
        Reply::text("late").delayed(2.0),
        Reply::text("late").delayed(2.0),
    ]);
    let mut client = OpenAiClient::new(EndpointConfig {
        base_url: server.base_url().to_owned(),
        ..endpoint
    })
    .expect("no key needed");
    let error = client
        .complete(&ChatRequest::new(vec![Message::user("hi")]))
        .expect_err("both attempts time out");
    assert!(
        matches!(error, ProviderError::Timeout { attempts: 2, .. }),
        "{error:?}"
    );
}

#[test]
fn unauthorized_names_url_model_and_variable_but_never_the_key() {
    // The server echoes the key back, as some real servers do in part.
    let server = TestServer::with_handler(|request| {
        Reply::status(
            401,
            format!(
                "invalid key {}",
                request.header("authorization").unwrap_or_default()
            ),
        )
    });
    let mut client = client_with_key(server.endpoint("gpt-4.1"));
    let error = client
        .complete(&pick_request())
        .expect_err("the key is refused");
    let message = error.to_string();
    assert!(matches!(
        error,
        ProviderError::Unauthorized { status: 401, .. }
    ));
    assert!(message.contains(server.base_url()), "{message}");
    assert!(message.contains("gpt-4.1"), "{message}");
    assert!(message.contains(KEY_VAR), "{message}");
    assert!(!message.contains(SECRET), "{message}");
    assert!(!format!("{error:?}").contains(SECRET));
    assert!(!format!("{client:?}").contains(SECRET));
    assert_eq!(server.received().len(), 1, "401 is not retried");
}

#[test]
fn unknown_model_is_reported_as_not_found() {
    let server = TestServer::scripted([
        Reply::status(
            404,
            r#"{"error":{"message":"The model `gpt-9` does not exist"}}"#,
        ),
        Reply::status(
            400,
            r#"{"error":"model 'gpt-9' not found, try pulling it first"}"#,
        ),
    ]);
    let mut client = OpenAiClient::new(server.endpoint("gpt-9")).expect("no key needed");
    let request = ChatRequest::new(vec![Message::user("hi")]);
    for _ in 0..2 {
        let error = client.complete(&request).expect_err("unknown model");
        assert!(matches!(error, ProviderError::NotFound { .. }), "{error:?}");
        assert!(error.to_string().contains("gpt-9"), "{error}");
    }
}

#[test]
fn a_body_that_is_not_a_completion_is_an_invalid_response() {
    let server = TestServer::scripted([Reply::RawBody("<html>proxy error</html>".into())]);
    let mut client = OpenAiClient::new(server.endpoint("m")).expect("no key needed");
    let error = client
        .complete(&ChatRequest::new(vec![Message::user("hi")]))
        .expect_err("not JSON");
    assert!(
        matches!(error, ProviderError::InvalidResponse { .. }),
        "{error:?}"
    );
    assert!(error.to_string().contains("proxy error"), "{error}");
}

#[test]
fn a_refused_connection_is_retried_then_reported() {
    // Bind a port, then free it: nothing listens there.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|listener| listener.local_addr())
        .expect("a free port")
        .port();
    let endpoint = EndpointConfig {
        timeout_secs: 2.0,
        max_retries: 1,
        initial_backoff_secs: 0.01,
        ..EndpointConfig::new(format!("http://127.0.0.1:{port}/v1"), "m")
    };
    let mut client = OpenAiClient::new(endpoint).expect("no key needed");
    let error = client
        .complete(&ChatRequest::new(vec![Message::user("hi")]))
        .expect_err("nobody listens");
    assert!(
        matches!(error, ProviderError::Connection { attempts: 2, .. }),
        "{error:?}"
    );
}

#[test]
fn images_travel_as_png_data_urls() {
    let server = TestServer::scripted([Reply::text("a red cube")]);
    let mut client = OpenAiClient::new(server.endpoint("qwen2.5-vl")).expect("no key needed");
    let png = vec![0x89, b'P', b'N', b'G', 13, 10];
    client
        .complete(&ChatRequest::new(vec![Message::user_with_image(
            "What is this?",
            png.clone(),
        )]))
        .expect("answers");
    let received = &server.received()[0];
    assert!(received.body.contains("data:image/png;base64,iVBORw0K"));
    let sent = received.chat.as_ref().expect("parsed");
    assert_eq!(
        sent.messages[0].content[1],
        graspgraph_providers::ContentPart::ImagePng(png)
    );
}

#[test]
fn recorded_http_exchanges_keep_the_key_out_and_replay_identically() {
    let server = TestServer::scripted([
        Reply::tool_call("pick_object", r#"{"object_name":"cup"}"#),
        Reply::status(401, format!("bad key {SECRET}")),
    ]);
    let folder =
        std::env::temp_dir().join(format!("graspgraph-providers-http-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&folder);
    std::fs::create_dir_all(&folder).expect("the temporary folder is writable");
    let path = folder.join("transcript.jsonl");
    let usage = UsageTotals::new();
    let writer = TranscriptWriter::append(&path).expect("creates");
    let mut model = Recorded::new(
        client_with_key(server.endpoint("gpt-4.1")),
        "interaction",
        Some(writer),
        usage.clone(),
    );
    let first = model.complete(&pick_request()).expect("answers");
    model
        .complete(&pick_request())
        .expect_err("the second exchange is refused");

    let text = std::fs::read_to_string(&path).expect("written");
    assert_eq!(text.lines().count(), 2);
    assert!(!text.contains(SECRET), "the key leaked into the transcript");
    assert!(text.contains("HTTP 401"));
    let totals = usage.snapshot();
    assert_eq!(totals["interaction"].calls, 2);
    assert_eq!(totals["interaction"].errors, 1);

    let mut replay = ReplayModel::open(&path, Some("interaction")).expect("reads");
    assert_eq!(replay.complete(&pick_request()).expect("recorded"), first);
    let error = replay
        .complete(&pick_request())
        .expect_err("the recorded error");
    assert!(error.to_string().contains("HTTP 401"), "{error}");
    let _ = std::fs::remove_dir_all(&folder);
}

/// A tracing subscriber that writes every event's fields into a shared string (hand-written:
/// tracing-subscriber as a dev-dependency would rebuild llama.cpp, see Cargo.toml).
struct CaptureLogs(std::sync::Arc<std::sync::Mutex<String>>);

struct AppendFields<'a>(&'a mut String);

impl tracing::field::Visit for AppendFields<'_> {
    fn record_debug(&mut self, field: &tracing::field::Field, value: &dyn std::fmt::Debug) {
        self.0.push_str(&format!("{}={value:?} ", field.name()));
    }
}

impl tracing::Subscriber for CaptureLogs {
    fn enabled(&self, _: &tracing::Metadata<'_>) -> bool {
        true
    }
    fn new_span(&self, span: &tracing::span::Attributes<'_>) -> tracing::span::Id {
        span.record(&mut AppendFields(&mut self.0.lock().expect("not poisoned")));
        tracing::span::Id::from_u64(1)
    }
    fn record(&self, _: &tracing::span::Id, values: &tracing::span::Record<'_>) {
        values.record(&mut AppendFields(&mut self.0.lock().expect("not poisoned")));
    }
    fn record_follows_from(&self, _: &tracing::span::Id, _: &tracing::span::Id) {}
    fn event(&self, event: &tracing::Event<'_>) {
        let mut logs = self.0.lock().expect("not poisoned");
        event.record(&mut AppendFields(&mut logs));
        logs.push('\n');
    }
    fn enter(&self, _: &tracing::span::Id) {}
    fn exit(&self, _: &tracing::span::Id) {}
}

#[test]
fn logs_at_trace_level_never_contain_the_key() {
    let logs = std::sync::Arc::new(std::sync::Mutex::new(String::new()));
    let server = TestServer::scripted([Reply::status(500, "boom"), Reply::text("ok")]);
    tracing::subscriber::with_default(CaptureLogs(logs.clone()), || {
        let mut client = client_with_key(server.endpoint("m"));
        client
            .complete(&ChatRequest::new(vec![Message::user("hi")]))
            .expect("answers after a retry");
    });
    let logged = logs.lock().expect("not poisoned").clone();
    assert!(logged.contains("retrying"), "the retry is logged: {logged}");
    assert!(!logged.contains(SECRET), "{logged}");
}

/// The embedded model, run for real (feature `local`).
#[cfg(feature = "local")]
mod local {
    use std::sync::OnceLock;

    use graspgraph_providers::{
        ChatModel, ChatRequest, LocalModel, LocalModelConfig, Message, ProviderError,
        ResponseFormat, ToolCallRequest, ToolChoice, ToolSpec, default_model_path,
    };
    use serde_json::{Value, json};

    const OBJECTS: [&str; 4] = ["orange", "apple", "yarn", "blue_box"];

    /// The model, loaded once for all tests; None (with a message) when the file is absent.
    fn model() -> Option<LocalModel> {
        static MODEL: OnceLock<Option<LocalModel>> = OnceLock::new();
        MODEL
            .get_or_init(|| {
                let path = default_model_path();
                if !path.is_file() {
                    eprintln!(
                        "SKIPPED: no local model at {}: run scripts/setup-local-model.sh (./dev test does)",
                        path.display()
                    );
                    return None;
                }
                let config = LocalModelConfig {
                    context_tokens: 2048,
                    ..LocalModelConfig::new(path)
                };
                Some(LocalModel::load(config).expect("the model file loads"))
            })
            .clone()
    }

    fn tools() -> Vec<ToolSpec> {
        vec![
            ToolSpec {
                name: "pick_object".into(),
                description: "Pick up the named object with the gripper.".into(),
                parameters: json!({"type": "object",
                    "properties": {"object_name": {"type": "string", "enum": OBJECTS}},
                    "required": ["object_name"]}),
            },
            ToolSpec {
                name: "place_object".into(),
                description: "Place the held object at the named place.".into(),
                parameters: json!({"type": "object",
                    "properties": {"place_position_name": {"type": "string", "enum": ["table", "blue_box"]}},
                    "required": ["place_position_name"]}),
            },
        ]
    }

    fn call(id: &str, name: &str, arguments: Value) -> Message {
        Message::assistant_tool_calls(vec![ToolCallRequest {
            id: id.into(),
            name: name.into(),
            arguments: arguments.to_string(),
        }])
    }

    fn few_shot_request() -> ChatRequest {
        ChatRequest {
            tools: tools(),
            tool_choice: ToolChoice::Required,
            max_tokens: Some(48),
            ..ChatRequest::new(vec![
                Message::system("You control a robot arm over a table. Call one tool per turn."),
                Message::user("Pick up the apple."),
                call("call_1", "pick_object", json!({"object_name": "apple"})),
                Message::tool_result("call_1", "picked apple"),
                Message::user("Put it in the blue box."),
                call(
                    "call_2",
                    "place_object",
                    json!({"place_position_name": "blue_box"}),
                ),
                Message::tool_result("call_2", "placed apple in blue_box"),
                Message::user("Pick up the yarn."),
            ])
        }
    }

    #[test]
    fn the_embedded_model_makes_a_schema_valid_tool_call_naming_a_scene_node() {
        let Some(mut model) = model() else { return };
        let response = model.complete(&few_shot_request()).expect("generates");
        let [call] = response.message.tool_calls.as_slice() else {
            panic!("one tool call expected, got {:?}", response.message);
        };
        let arguments = call
            .parse_arguments()
            .expect("constrained output is valid JSON");
        match call.name.as_str() {
            "pick_object" => assert!(
                OBJECTS.contains(&arguments["object_name"].as_str().unwrap_or_default()),
                "{arguments}"
            ),
            "place_object" => assert!(
                ["table", "blue_box"].contains(
                    &arguments["place_position_name"]
                        .as_str()
                        .unwrap_or_default()
                ),
                "{arguments}"
            ),
            other => panic!("the schema allows no tool named {other:?}"),
        }
        assert!(response.usage.prompt_tokens > 50);
        assert!(response.usage.completion_tokens > 0);
        eprintln!(
            "local tool call {} {} in {:.2} s ({} prompt, {} completion tokens)",
            call.name,
            call.arguments,
            response.latency_s,
            response.usage.prompt_tokens,
            response.usage.completion_tokens
        );

        let again = model.complete(&few_shot_request()).expect("generates");
        assert_eq!(
            again.message.tool_calls[0].name, call.name,
            "greedy decoding is deterministic"
        );
        assert_eq!(again.message.tool_calls[0].arguments, call.arguments);
    }

    #[test]
    fn the_embedded_model_follows_a_json_response_format() {
        let Some(mut model) = model() else { return };
        let schema = json!({"type": "object",
            "properties": {"objects": {"type": "array", "items": {"enum": OBJECTS}, "minItems": 1, "maxItems": 3}},
            "required": ["objects"]});
        let request = ChatRequest {
            response_format: Some(ResponseFormat {
                name: "objects".into(),
                schema,
                strict: true,
            }),
            max_tokens: Some(40),
            ..ChatRequest::new(vec![Message::user(
                "List the fruits on the table: an orange, an apple, a ball of yarn.",
            )])
        };
        let response = model.complete(&request).expect("generates");
        let text = response.message.text_content();
        let answer: Value = serde_json::from_str(&text)
            .unwrap_or_else(|error| panic!("constrained output is not JSON ({error}): {text}"));
        let objects = answer["objects"].as_array().expect("an array of objects");
        assert!((1..=3).contains(&objects.len()), "{text}");
        assert!(
            objects
                .iter()
                .all(|o| OBJECTS.contains(&o.as_str().unwrap_or_default())),
            "{text}"
        );
    }

    #[test]
    fn images_are_refused_with_a_pointer_to_a_vision_model() {
        let Some(mut model) = model() else { return };
        let error = model
            .complete(&ChatRequest::new(vec![Message::user_with_image(
                "What is this?",
                vec![1, 2],
            )]))
            .expect_err("text only");
        assert!(
            matches!(error, ProviderError::Unsupported { .. }),
            "{error:?}"
        );
    }

    #[test]
    fn a_missing_model_file_names_the_setup_script() {
        let error = LocalModel::load(LocalModelConfig::new("/nonexistent/model.gguf"))
            .expect_err("no such file");
        assert!(
            error.to_string().contains("setup-local-model.sh"),
            "{error}"
        );
    }
}

/// Limits small enough for tests: 1 s per attempt, a 3 s call, 64 KiB answers.
fn fault_endpoint(base_url: &str) -> EndpointConfig {
    EndpointConfig {
        timeout_secs: 1.0,
        connect_timeout_secs: 1.0,
        first_byte_timeout_secs: 1.0,
        call_deadline_secs: 3.0,
        max_answer_bytes: 64 * 1024,
        max_retries: 2,
        initial_backoff_secs: 0.01,
        max_backoff_secs: 0.05,
        ..EndpointConfig::new(base_url, "m")
    }
}

/// Regression: a server that never finished answering held a run for 20 minutes (one call could
/// take 5 x 120 s), a non-UTF-8 body was retried as a connection error, and `Retry-After: 999999`
/// held a call for minutes.
#[test]
fn every_server_fault_ends_within_its_deadline_with_a_clear_error() {
    for fault in Fault::ALL {
        let server = FaultServer::new(fault);
        let endpoint = fault_endpoint(server.base_url());
        let deadline_secs = endpoint.call_deadline_secs;
        let mut client = OpenAiClient::new(endpoint).expect("no key needed");
        let started = Instant::now();
        let error = client
            .complete(&ChatRequest::new(vec![Message::user("hi")]))
            .expect_err("a broken server gives no answer");
        let elapsed = started.elapsed().as_secs_f64();
        assert!(
            elapsed < deadline_secs + 5.0,
            "{fault:?} took {elapsed:.1} s: {error}"
        );
        let message = error.to_string();
        assert!(message.contains(server.base_url()), "{fault:?}: {message}");
        let expected = match fault {
            Fault::NoAnswer => matches!(&error, ProviderError::Deadline { limit, .. }
                if limit == "first_byte_timeout_secs" || limit == "call_deadline_secs"),
            Fault::HangAfterHeaders | Fault::Trickle | Fault::Reset => matches!(
                &error,
                ProviderError::Timeout { .. }
                    | ProviderError::Deadline { .. }
                    | ProviderError::Connection { .. }
            ),
            Fault::EndlessStream | Fault::HugeBody => {
                matches!(&error, ProviderError::InvalidResponse { message, .. } if message.contains("max_answer_bytes"))
            }
            Fault::HugeRetryAfter => matches!(&error, ProviderError::Deadline { limit, what, .. }
                if limit == "max_backoff_secs" && what.contains("999999")),
            Fault::Html => matches!(&error, ProviderError::InvalidResponse { .. }),
            Fault::InvalidUtf8 => {
                matches!(&error, ProviderError::InvalidResponse { message, .. } if message.contains("UTF-8"))
            }
            _ => false,
        };
        assert!(expected, "{fault:?}: {error:?}");
        if matches!(
            fault,
            Fault::EndlessStream
                | Fault::HugeBody
                | Fault::HugeRetryAfter
                | Fault::Html
                | Fault::InvalidUtf8
        ) {
            assert_eq!(server.connections(), 1, "{fault:?} is not retried");
        }
    }
}

#[test]
fn the_run_deadline_stops_a_call_in_flight() {
    let server = FaultServer::new(Fault::NoAnswer);
    let endpoint = EndpointConfig {
        first_byte_timeout_secs: 60.0,
        timeout_secs: 60.0,
        call_deadline_secs: 600.0,
        ..fault_endpoint(server.base_url())
    };
    let started = Instant::now();
    let mut client = OpenAiClient::new(endpoint)
        .expect("no key needed")
        .with_run_deadline(Some(started + Duration::from_secs(1)));
    let error = client
        .complete(&ChatRequest::new(vec![Message::user("hi")]))
        .expect_err("nothing answers");
    assert!(error.is_run_deadline(), "{error:?}");
    assert!(error.to_string().contains("--max-wall-s"), "{error}");
    assert!(started.elapsed() < Duration::from_secs(6));
}

/// Regression: `timeout_secs = inf` or a negative backoff panicked (`Duration::from_secs_f64`)
/// and `nan` silently became 1 ms.
#[test]
fn limits_out_of_range_are_refused_with_the_field_named() {
    let base = EndpointConfig::new("http://127.0.0.1:1/v1", "m");
    let cases = [
        (
            EndpointConfig {
                timeout_secs: f64::INFINITY,
                ..base.clone()
            },
            "timeout_secs",
        ),
        (
            EndpointConfig {
                timeout_secs: 1e20,
                ..base.clone()
            },
            "timeout_secs",
        ),
        (
            EndpointConfig {
                timeout_secs: f64::NAN,
                ..base.clone()
            },
            "timeout_secs",
        ),
        (
            EndpointConfig {
                connect_timeout_secs: 0.0,
                ..base.clone()
            },
            "connect_timeout_secs",
        ),
        (
            EndpointConfig {
                first_byte_timeout_secs: -1.0,
                ..base.clone()
            },
            "first_byte_timeout_secs",
        ),
        (
            EndpointConfig {
                call_deadline_secs: f64::NAN,
                ..base.clone()
            },
            "call_deadline_secs",
        ),
        (
            EndpointConfig {
                initial_backoff_secs: -1.0,
                ..base.clone()
            },
            "initial_backoff_secs",
        ),
        (
            EndpointConfig {
                max_backoff_secs: f64::INFINITY,
                ..base.clone()
            },
            "max_backoff_secs",
        ),
        (
            EndpointConfig {
                max_answer_bytes: 0,
                ..base.clone()
            },
            "max_answer_bytes",
        ),
        (
            EndpointConfig {
                max_retries: 1000,
                ..base.clone()
            },
            "max_retries",
        ),
    ];
    for (config, field) in cases {
        let error = OpenAiClient::new(config).expect_err(field);
        assert!(
            matches!(&error, ProviderError::InvalidConfig { field: f, .. } if f == field),
            "{field}: {error:?}"
        );
    }
    // From a configuration file, too.
    let config: graspgraph_providers::ModelConfig = serde_json::from_str(
        r#"{"kind": "endpoint", "base_url": "http://127.0.0.1:1/v1", "model": "m", "timeout_secs": 1e20}"#,
    )
    .expect("parses");
    let error = config.connect().err().expect("refused");
    assert!(error.to_string().contains("timeout_secs"), "{error}");
}

/// Regression: a key coming back in a 200 answer was written to the transcript, the report and
/// stdout (only error bodies were scrubbed).
#[test]
fn a_key_echoed_in_a_200_answer_is_masked_before_anything_reads_it() {
    let server =
        TestServer::with_handler(|_| Reply::text(format!("your key is {SECRET}, keep it")));
    let folder = std::env::temp_dir().join(format!("graspgraph-secret-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&folder);
    std::fs::create_dir_all(&folder).expect("temporary folder");
    let path = folder.join("transcript.jsonl");
    let writer = TranscriptWriter::append(&path).expect("opens");
    let mut model = Recorded::new(
        client_with_key(server.endpoint("m")),
        "interaction",
        Some(writer),
        UsageTotals::new(),
    );
    let answer = model
        .complete(&ChatRequest::new(vec![Message::user("hi")]))
        .expect("answers");
    let text = answer.message.text_content();
    assert!(!text.contains(SECRET), "{text}");
    assert!(text.contains(graspgraph_providers::REDACTED), "{text}");
    let transcript = std::fs::read_to_string(&path).expect("written");
    assert!(!transcript.contains(SECRET));
    let _ = std::fs::remove_dir_all(&folder);
}
