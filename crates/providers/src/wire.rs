//! The OpenAI chat-completions JSON format, both ways.
//!
//! The client turns a [`ChatRequest`] into a request body and a response body into a
//! [`ChatResponse`]'s message and usage; the loopback test server does the reverse. Servers
//! differ in small ways (content as a string or a list of parts, tool-call arguments as a string
//! or an object, missing ids); parsing accepts all of these.

use base64::Engine as _;
use base64::engine::general_purpose::STANDARD;
use serde_json::{Value, json};

use crate::chat::{ChatRequest, ContentPart, Message, Role, ToolCallRequest, ToolChoice, Usage};
// Only the loopback test server reads requests back.
#[cfg(any(test, feature = "testing"))]
use crate::chat::{ResponseFormat, ToolSpec};

const PNG_DATA_URL_PREFIX: &str = "data:image/png;base64,";

/// The request body for `model`.
pub(crate) fn request_body(model: &str, request: &ChatRequest) -> Value {
    let mut body = json!({
        "model": model,
        "messages": request.messages.iter().map(message_to_wire).collect::<Vec<_>>(),
    });
    if !request.tools.is_empty() {
        body["tools"] = request
            .tools
            .iter()
            .map(|tool| {
                json!({"type": "function", "function": {
                    "name": tool.name, "description": tool.description, "parameters": tool.parameters,
                }})
            })
            .collect();
        body["tool_choice"] = match &request.tool_choice {
            ToolChoice::Auto => json!("auto"),
            ToolChoice::None => json!("none"),
            ToolChoice::Required => json!("required"),
            ToolChoice::Tool(name) => json!({"type": "function", "function": {"name": name}}),
        };
    }
    if let Some(format) = &request.response_format {
        body["response_format"] = json!({"type": "json_schema", "json_schema": {
            "name": format.name, "schema": format.schema, "strict": format.strict,
        }});
    }
    if let Some(temperature) = request.temperature {
        body["temperature"] = json!(temperature);
    }
    if let Some(max_tokens) = request.max_tokens {
        body["max_tokens"] = json!(max_tokens);
    }
    body
}

fn role_name(role: Role) -> &'static str {
    match role {
        Role::System => "system",
        Role::User => "user",
        Role::Assistant => "assistant",
        Role::Tool => "tool",
    }
}

fn message_to_wire(message: &Message) -> Value {
    let has_image = message
        .content
        .iter()
        .any(|part| matches!(part, ContentPart::ImagePng(_)));
    // Text-only content goes as a plain string: every server accepts that, not all accept parts.
    let content = if has_image {
        message
            .content
            .iter()
            .map(|part| match part {
                ContentPart::Text(text) => json!({"type": "text", "text": text}),
                ContentPart::ImagePng(png) => json!({"type": "image_url", "image_url": {
                    "url": format!("{PNG_DATA_URL_PREFIX}{}", STANDARD.encode(png)),
                }}),
            })
            .collect()
    } else if message.content.is_empty() && !message.tool_calls.is_empty() {
        Value::Null
    } else {
        json!(message.text_content())
    };
    let mut wire = json!({"role": role_name(message.role), "content": content});
    if !message.tool_calls.is_empty() {
        wire["tool_calls"] = message
            .tool_calls
            .iter()
            .map(|call| {
                json!({"id": call.id, "type": "function", "function": {
                    "name": call.name, "arguments": call.arguments,
                }})
            })
            .collect();
    }
    if let Some(id) = &message.tool_call_id {
        wire["tool_call_id"] = json!(id);
    }
    wire
}

/// The parts of a parsed chat-completion response body.
pub(crate) struct WireResponse {
    pub(crate) message: Message,
    pub(crate) usage: Usage,
    pub(crate) model: Option<String>,
}

/// Parses a response body; the error says what is missing, quoting at most 500 characters of
/// the body (an error is written to transcripts and reports: a huge answer must not make a huge
/// error).
pub(crate) fn parse_response(body: &str) -> Result<WireResponse, String> {
    let value: Value = serde_json::from_str(body)
        .map_err(|error| format!("not JSON ({error}): {}", clip(body)))?;
    let message = value
        .pointer("/choices/0/message")
        .ok_or_else(|| format!("no choices[0].message in {}", clip(body)))?;
    // The answer is the assistant's whatever role the body claims: a server's text must not
    // enter the conversation as a system or user message.
    let message = Message {
        role: Role::Assistant,
        ..message_from_wire(message, Role::Assistant)?
    };
    let usage = Usage {
        prompt_tokens: value
            .pointer("/usage/prompt_tokens")
            .and_then(Value::as_u64)
            .unwrap_or(0),
        completion_tokens: value
            .pointer("/usage/completion_tokens")
            .and_then(Value::as_u64)
            .unwrap_or(0),
    };
    let model = value
        .get("model")
        .and_then(Value::as_str)
        .map(str::to_owned);
    Ok(WireResponse {
        message,
        usage,
        model,
    })
}

fn parse_role(name: &str) -> Result<Role, String> {
    match name {
        "system" | "developer" => Ok(Role::System),
        "user" => Ok(Role::User),
        "assistant" => Ok(Role::Assistant),
        "tool" => Ok(Role::Tool),
        other => Err(format!("unknown role {}", clip(&format!("{other:?}")))),
    }
}

/// One message from its wire form; `default_role` applies when it names none.
fn message_from_wire(wire: &Value, default_role: Role) -> Result<Message, String> {
    let role = match wire.get("role").and_then(Value::as_str) {
        Some(name) => parse_role(name)?,
        None => default_role,
    };
    let content = match wire.get("content") {
        None | Some(Value::Null) => Vec::new(),
        Some(Value::String(text)) if text.is_empty() => Vec::new(),
        Some(Value::String(text)) => vec![ContentPart::Text(text.clone())],
        Some(Value::Array(parts)) => parts.iter().map(part_from_wire).collect::<Result<_, _>>()?,
        Some(other) => {
            return Err(format!(
                "content is neither text nor a list of parts: {}",
                clip(&other.to_string())
            ));
        }
    };
    let tool_calls = match wire.get("tool_calls") {
        Some(Value::Array(calls)) => calls
            .iter()
            .enumerate()
            .map(|(index, call)| tool_call_from_wire(index, call))
            .collect::<Result<_, _>>()?,
        _ => Vec::new(),
    };
    let tool_call_id = wire
        .get("tool_call_id")
        .and_then(Value::as_str)
        .map(str::to_owned);
    Ok(Message {
        role,
        content,
        tool_calls,
        tool_call_id,
    })
}

fn part_from_wire(part: &Value) -> Result<ContentPart, String> {
    match part.get("type").and_then(Value::as_str) {
        Some("text") => Ok(ContentPart::Text(
            part.get("text")
                .and_then(Value::as_str)
                .unwrap_or_default()
                .to_owned(),
        )),
        Some("image_url") => {
            let url = part
                .pointer("/image_url/url")
                .and_then(Value::as_str)
                .ok_or("image_url part without image_url.url")?;
            let data = url
                .strip_prefix(PNG_DATA_URL_PREFIX)
                .ok_or("only PNG data URLs are understood")?;
            STANDARD
                .decode(data)
                .map(ContentPart::ImagePng)
                .map_err(|error| format!("image data URL is not base64: {error}"))
        }
        other => Err(format!(
            "unknown content part type {}",
            clip(&format!("{other:?}"))
        )),
    }
}

fn tool_call_from_wire(index: usize, call: &Value) -> Result<ToolCallRequest, String> {
    let function = call
        .get("function")
        .ok_or_else(|| format!("tool call {index} has no function"))?;
    let name = function
        .get("name")
        .and_then(Value::as_str)
        .unwrap_or_default()
        .to_owned();
    // Arguments are a JSON text by the spec; some servers send the object itself.
    let arguments = match function.get("arguments") {
        Some(Value::String(text)) => text.clone(),
        None | Some(Value::Null) => String::new(),
        Some(other) => other.to_string(),
    };
    let id = call
        .get("id")
        .and_then(Value::as_str)
        .map_or_else(|| format!("call_{index}"), str::to_owned);
    Ok(ToolCallRequest {
        id,
        name,
        arguments,
    })
}

/// Parses a request body back into the model name and a [`ChatRequest`] (for test servers).
#[cfg(any(test, feature = "testing"))]
pub(crate) fn parse_request(body: &Value) -> Result<(String, ChatRequest), String> {
    let model = body
        .get("model")
        .and_then(Value::as_str)
        .unwrap_or_default()
        .to_owned();
    let messages = body
        .get("messages")
        .and_then(Value::as_array)
        .ok_or("request has no messages array")?
        .iter()
        .map(|message| message_from_wire(message, Role::User))
        .collect::<Result<_, _>>()?;
    let tools = body
        .get("tools")
        .and_then(Value::as_array)
        .map(|tools| {
            tools
                .iter()
                .map(|tool| ToolSpec {
                    name: text_at(tool, "/function/name"),
                    description: text_at(tool, "/function/description"),
                    parameters: tool
                        .pointer("/function/parameters")
                        .cloned()
                        .unwrap_or(Value::Null),
                })
                .collect()
        })
        .unwrap_or_default();
    let tool_choice = match body.get("tool_choice") {
        Some(Value::String(choice)) if choice == "none" => ToolChoice::None,
        Some(Value::String(choice)) if choice == "required" => ToolChoice::Required,
        Some(object @ Value::Object(_)) => ToolChoice::Tool(text_at(object, "/function/name")),
        _ => ToolChoice::Auto,
    };
    let response_format =
        body.pointer("/response_format/json_schema")
            .map(|format| ResponseFormat {
                name: text_at(format, "/name"),
                schema: format.get("schema").cloned().unwrap_or(Value::Null),
                strict: format
                    .get("strict")
                    .and_then(Value::as_bool)
                    .unwrap_or(false),
            });
    #[expect(
        clippy::cast_possible_truncation,
        reason = "a temperature is a small number; f32 is what requests carry"
    )]
    let temperature = body
        .get("temperature")
        .and_then(Value::as_f64)
        .map(|t| t as f32);
    let max_tokens = body
        .get("max_tokens")
        .and_then(Value::as_u64)
        .and_then(|n| u32::try_from(n).ok());
    Ok((
        model,
        ChatRequest {
            messages,
            tools,
            tool_choice,
            response_format,
            temperature,
            max_tokens,
        },
    ))
}

#[cfg(any(test, feature = "testing"))]
fn text_at(value: &Value, pointer: &str) -> String {
    value
        .pointer(pointer)
        .and_then(Value::as_str)
        .unwrap_or_default()
        .to_owned()
}

/// A response body carrying `message` (for test servers).
#[cfg(feature = "testing")]
pub(crate) fn response_body(model: &str, message: &Message, usage: Usage) -> Value {
    let finish_reason = if message.tool_calls.is_empty() {
        "stop"
    } else {
        "tool_calls"
    };
    json!({
        "id": "chatcmpl-test",
        "object": "chat.completion",
        "model": model,
        "choices": [{"index": 0, "message": message_to_wire(message), "finish_reason": finish_reason}],
        "usage": {
            "prompt_tokens": usage.prompt_tokens,
            "completion_tokens": usage.completion_tokens,
            "total_tokens": usage.prompt_tokens + usage.completion_tokens,
        },
    })
}

/// At most 500 characters of `text`, for error messages.
pub(crate) fn clip(text: &str) -> String {
    const LIMIT: usize = 500;
    match text.char_indices().nth(LIMIT) {
        Some((end, _)) => format!("{}…", &text[..end]),
        None => text.to_owned(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn example_request() -> ChatRequest {
        ChatRequest {
            messages: vec![
                Message::system("You control a robot arm."),
                Message::user_with_image("What is on the table?", vec![1, 2, 3]),
                Message::assistant_tool_calls(vec![ToolCallRequest {
                    id: "call_7".into(),
                    name: "pick_object".into(),
                    arguments: "{\"object_name\": \"orange\"".into(),
                }]),
                Message::tool_result("call_7", "arguments are not valid JSON"),
            ],
            tools: vec![ToolSpec {
                name: "pick_object".into(),
                description: "Pick an object.".into(),
                parameters: json!({"type": "object", "properties": {"object_name": {"type": "string"}}}),
            }],
            tool_choice: ToolChoice::Tool("pick_object".into()),
            response_format: Some(ResponseFormat {
                name: "plan".into(),
                schema: json!({"type": "object"}),
                strict: true,
            }),
            temperature: Some(0.5),
            max_tokens: Some(64),
        }
    }

    #[test]
    fn request_body_follows_the_openai_format() {
        let body = request_body("gpt-4.1", &example_request());
        assert_eq!(body["model"], "gpt-4.1");
        assert_eq!(body["messages"][0]["content"], "You control a robot arm.");
        assert_eq!(
            body["messages"][1]["content"][1]["image_url"]["url"],
            "data:image/png;base64,AQID"
        );
        assert_eq!(body["messages"][2]["content"], Value::Null);
        assert_eq!(
            body["messages"][2]["tool_calls"][0]["function"]["arguments"],
            "{\"object_name\": \"orange\""
        );
        assert_eq!(body["messages"][3]["tool_call_id"], "call_7");
        assert_eq!(body["tools"][0]["function"]["name"], "pick_object");
        assert_eq!(body["tool_choice"]["function"]["name"], "pick_object");
        assert_eq!(body["response_format"]["type"], "json_schema");
        assert_eq!(body["max_tokens"], 64);
    }

    #[test]
    fn request_round_trips_through_the_wire_format() {
        let request = example_request();
        let (model, back) = parse_request(&request_body("m", &request)).expect("parses");
        assert_eq!(model, "m");
        assert_eq!(back, request);
    }

    #[test]
    fn response_parsing_accepts_object_arguments_and_missing_ids() {
        let body = r#"{"model":"llama","choices":[{"message":{"role":"assistant","content":null,
            "tool_calls":[{"function":{"name":"pick_object","arguments":{"object_name":"cup"}}}]}}],
            "usage":{"prompt_tokens":12,"completion_tokens":5}}"#;
        let parsed = parse_response(body).expect("parses");
        assert_eq!(parsed.message.tool_calls[0].id, "call_0");
        assert_eq!(
            parsed.message.tool_calls[0].arguments,
            "{\"object_name\":\"cup\"}"
        );
        assert_eq!(parsed.usage.prompt_tokens, 12);
        assert_eq!(parsed.model.as_deref(), Some("llama"));
    }

    #[test]
    fn response_without_choices_is_an_error_naming_the_body() {
        let error = parse_response(r#"{"error":"overloaded"}"#)
            .err()
            .expect("no choices");
        assert!(error.contains("overloaded"), "{error}");
    }

    /// Answer bodies (the HTTP body of a 200, as the client hands it over), fuzzed
    /// (`graspgraph_fuzz`): generated bodies of every message shape the server side writes
    /// parse back to their message, mutations of real bodies and of SSE streams (the client asks
    /// for no stream, but a server may send one) end in a message or an error quoting the body
    /// shortened. A message read is the assistant's, whatever role the body claims.
    /// `./dev fuzz` runs it a million times.
    #[test]
    fn fuzz_response_body() {
        use graspgraph_fuzz::{Target, text};
        use proptest::prelude::*;
        let message = prop_oneof![
            "\\PC{0,40}".prop_map(Message::assistant),
            (
                "[a-z_]{0,20}",
                "\\PC{0,60}",
                proptest::option::of("[a-z0-9_]{1,8}")
            )
                .prop_map(|(name, arguments, id)| Message::assistant_tool_calls(vec![
                    ToolCallRequest {
                        id: id.unwrap_or_else(|| "call_0".into()),
                        name,
                        arguments,
                    }
                ])),
        ];
        let generated = message.prop_map(|message| {
            response_body("m", &message, Usage::default())
                .to_string()
                .into_bytes()
        });
        let body = |message: &Message| {
            response_body(
                "gpt-4.1",
                message,
                Usage {
                    prompt_tokens: 12,
                    completion_tokens: 5,
                },
            )
            .to_string()
        };
        Target::new("response_body", env!("CARGO_MANIFEST_DIR"))
            .seeds([
                body(&Message::assistant("Here is the plan: 1. pick_object(object_name=\"orange\")")),
                body(&Message::assistant_tool_calls(vec![ToolCallRequest {
                    id: "call_7".into(),
                    name: "pick_object".into(),
                    arguments: "{\"object_name\": \"orange\"}".into(),
                }])),
                r#"{"model":"llama","choices":[{"message":{"role":"assistant","content":null,
            "tool_calls":[{"function":{"name":"pick_object","arguments":{"object_name":"cup"}}}]}}],
            "usage":{"prompt_tokens":12,"completion_tokens":5}}"#.to_owned(),
                r#"{"choices":[{"message":{"content":[{"type":"text","text":"a"},{"type":"image_url","image_url":{"url":"data:image/png;base64,AQID"}}]}}]}"#.to_owned(),
                r#"{"error":{"message":"overloaded","type":"server_error"}}"#.to_owned(),
                "data: {\"choices\":[{\"delta\":{\"content\":\"more \"}}]}\n\ndata: {\"choices\":[{\"delta\":{\"content\":\"text\"}}]}\n\ndata: [DONE]\n\n".to_owned(),
                "<html><body>502 Bad Gateway</body></html>".to_owned(),
            ])
            .words([
                "\"choices\"",
                "\"message\"",
                "\"role\": \"system\"",
                "\"role\": \"tool\"",
                "\"content\"",
                "\"tool_calls\"",
                "\"function\"",
                "\"arguments\"",
                "\"usage\"",
                "data:image/png;base64,",
            ])
            .generate(generated)
            .cases(2000)
            .run(|input| {
                let body = text(input);
                match parse_response(&body) {
                    Ok(parsed) => {
                        assert_eq!(parsed.message.role, Role::Assistant, "{body}");
                        // Our own bodies parse back to the message they carry.
                        if let Ok(value) = serde_json::from_str::<Value>(&body)
                            && value.get("id") == Some(&json!("chatcmpl-test"))
                        {
                            let again = response_body("m", &parsed.message, Usage::default());
                            let back = parse_response(&again.to_string()).expect("our own bodies parse");
                            assert_eq!(back.message.text_content(), parsed.message.text_content());
                            assert_eq!(back.message.tool_calls, parsed.message.tool_calls);
                        }
                    }
                    Err(message) => assert!(message.chars().count() <= 1200, "{message}"),
                }
            });
    }
}
