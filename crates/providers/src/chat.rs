//! Chat message types shared by every provider: requests, messages, tool specifications,
//! tool-call requests and responses.
//!
//! These are our own types, not any server's wire format: the HTTP client maps them to the
//! OpenAI chat-completions JSON, the local model renders them into a Gemma prompt, and the
//! transcript stores them as they are (serde). Tool-call arguments are kept as the raw text the
//! model sent, so a caller can see malformed JSON and answer it.

use serde::{Deserialize, Serialize};

/// Who wrote a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// Instructions for the model (the system prompt).
    System,
    /// The user, or the program speaking for the user.
    User,
    /// The model.
    Assistant,
    /// The result of a tool call, answering an assistant's [`ToolCallRequest`].
    Tool,
}

/// One part of a message's content.
#[derive(Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ContentPart {
    /// Plain text.
    Text(String),
    /// A PNG image, as its encoded bytes (stored as base64 in transcripts).
    ImagePng(#[serde(with = "base64_bytes")] Vec<u8>),
}

impl std::fmt::Debug for ContentPart {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Text(text) => f.debug_tuple("Text").field(text).finish(),
            // Image bytes would flood logs; their size says enough.
            Self::ImagePng(png) => write!(f, "ImagePng({} bytes)", png.len()),
        }
    }
}

/// A tool call the model asked for.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ToolCallRequest {
    /// The call's id; the tool result message answers it with the same id.
    pub id: String,
    /// The tool's name as the model wrote it (it may name no tool).
    pub name: String,
    /// The arguments as the raw JSON text the model sent (it may be malformed).
    pub arguments: String,
}

impl ToolCallRequest {
    /// Parses the raw argument text as JSON.
    ///
    /// # Errors
    /// The JSON error when the model's text is not valid JSON.
    pub fn parse_arguments(&self) -> Result<serde_json::Value, serde_json::Error> {
        serde_json::from_str(&self.arguments)
    }
}

/// One message of a conversation.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Message {
    /// Who wrote it.
    pub role: Role,
    /// Its text and image parts (may be empty for an assistant message with only tool calls).
    #[serde(default)]
    pub content: Vec<ContentPart>,
    /// Tool calls the assistant asked for (assistant messages only).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub tool_calls: Vec<ToolCallRequest>,
    /// Which tool call this message answers (tool messages only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tool_call_id: Option<String>,
}

impl Message {
    /// A message of one text part.
    pub fn text(role: Role, text: impl Into<String>) -> Self {
        Self {
            role,
            content: vec![ContentPart::Text(text.into())],
            tool_calls: Vec::new(),
            tool_call_id: None,
        }
    }

    /// A system message.
    pub fn system(text: impl Into<String>) -> Self {
        Self::text(Role::System, text)
    }

    /// A user message.
    pub fn user(text: impl Into<String>) -> Self {
        Self::text(Role::User, text)
    }

    /// A user message with a text and a PNG image.
    pub fn user_with_image(text: impl Into<String>, png: Vec<u8>) -> Self {
        let mut message = Self::user(text);
        message.content.push(ContentPart::ImagePng(png));
        message
    }

    /// An assistant message of text.
    pub fn assistant(text: impl Into<String>) -> Self {
        Self::text(Role::Assistant, text)
    }

    /// An assistant message asking for tool calls (no text).
    pub fn assistant_tool_calls(tool_calls: Vec<ToolCallRequest>) -> Self {
        Self {
            role: Role::Assistant,
            content: Vec::new(),
            tool_calls,
            tool_call_id: None,
        }
    }

    /// A tool result answering the tool call with id `tool_call_id`.
    pub fn tool_result(tool_call_id: impl Into<String>, text: impl Into<String>) -> Self {
        Self {
            tool_call_id: Some(tool_call_id.into()),
            ..Self::text(Role::Tool, text)
        }
    }

    /// The message's text parts joined by newlines (images left out).
    pub fn text_content(&self) -> String {
        let texts: Vec<&str> = self
            .content
            .iter()
            .filter_map(|part| match part {
                ContentPart::Text(text) => Some(text.as_str()),
                ContentPart::ImagePng(_) => None,
            })
            .collect();
        texts.join("\n")
    }
}

/// A tool the model may call.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ToolSpec {
    /// The tool's name, e.g. `pick_object`.
    pub name: String,
    /// What the tool does and when to use it, for the model.
    pub description: String,
    /// The JSON schema of the tool's arguments object.
    pub parameters: serde_json::Value,
}

/// Whether and which tool the model must call.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ToolChoice {
    /// The model decides between text and tool calls.
    #[default]
    Auto,
    /// The model must answer with text.
    None,
    /// The model must call some tool.
    Required,
    /// The model must call the named tool.
    Tool(String),
}

/// A JSON schema the answer's text must follow (OpenAI's `response_format: json_schema`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResponseFormat {
    /// The schema's name (letters, digits, `_` and `-`).
    pub name: String,
    /// The JSON schema.
    pub schema: serde_json::Value,
    /// Whether the server must follow the schema strictly.
    pub strict: bool,
}

/// A chat completion request.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ChatRequest {
    /// The conversation so far.
    pub messages: Vec<Message>,
    /// The tools offered (empty: none).
    #[serde(default)]
    pub tools: Vec<ToolSpec>,
    /// Whether and which tool the model must call (ignored without tools).
    #[serde(default)]
    pub tool_choice: ToolChoice,
    /// A JSON schema the answer's text must follow.
    #[serde(default)]
    pub response_format: Option<ResponseFormat>,
    /// Sampling temperature (None: the provider's default; the local model then decodes greedily).
    #[serde(default)]
    pub temperature: Option<f32>,
    /// Upper bound on generated tokens (None: the provider's default).
    #[serde(default)]
    pub max_tokens: Option<u32>,
}

impl ChatRequest {
    /// A request of these messages with no tools and default settings.
    pub fn new(messages: Vec<Message>) -> Self {
        Self {
            messages,
            ..Self::default()
        }
    }
}

/// Token counts of one exchange.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Usage {
    /// Tokens of the prompt.
    pub prompt_tokens: u64,
    /// Tokens generated.
    pub completion_tokens: u64,
}

/// A chat completion answer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChatResponse {
    /// The assistant's message: text and/or tool calls.
    pub message: Message,
    /// Token counts.
    pub usage: Usage,
    /// Wall time of the exchange in seconds (retries included).
    pub latency_s: f64,
    /// The model that answered, as the provider names it.
    pub model: String,
}

/// Serde helpers storing bytes as a base64 string.
mod base64_bytes {
    use base64::Engine as _;
    use base64::engine::general_purpose::STANDARD;
    use serde::{Deserialize, Deserializer, Serializer};

    pub(super) fn serialize<S: Serializer>(bytes: &[u8], serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(&STANDARD.encode(bytes))
    }

    pub(super) fn deserialize<'de, D: Deserializer<'de>>(
        deserializer: D,
    ) -> Result<Vec<u8>, D::Error> {
        let text = String::deserialize(deserializer)?;
        STANDARD.decode(text).map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn message_round_trips_through_json_with_image_as_base64() {
        let message = Message::user_with_image("what is this?", vec![0x89, b'P', b'N', b'G']);
        let json = serde_json::to_value(&message).expect("messages serialise");
        assert_eq!(json["content"][1]["image_png"], "iVBORw==");
        let back: Message = serde_json::from_value(json).expect("and deserialise");
        assert_eq!(back, message);
    }

    #[test]
    fn debug_output_shows_image_size_not_bytes() {
        let part = ContentPart::ImagePng(vec![7; 1000]);
        assert_eq!(format!("{part:?}"), "ImagePng(1000 bytes)");
    }

    #[test]
    fn raw_arguments_survive_even_when_malformed() {
        let call = ToolCallRequest {
            id: "call_1".into(),
            name: "pick_object".into(),
            arguments: "{\"object_name\": \"orange\"".into(),
        };
        assert!(call.parse_arguments().is_err());
        let json = serde_json::to_string(&call).expect("serialises");
        let back: ToolCallRequest = serde_json::from_str(&json).expect("deserialises");
        assert_eq!(back.arguments, call.arguments);
    }

    #[test]
    fn text_content_joins_text_parts_only() {
        let mut message = Message::user_with_image("a", vec![1]);
        message.content.push(ContentPart::Text("b".into()));
        assert_eq!(message.text_content(), "a\nb");
    }
}
