//! Model providers for graspgraph: the only crate that talks to models and the network.
//!
//! Every layer (interaction, planner, VLM) talks to a model through the [`ChatModel`] trait with
//! the message types of [`chat`]. Providers:
//! - an OpenAI-compatible chat-completions client (OpenAI, Gemini's OpenAI endpoint, OpenRouter,
//!   vLLM, Ollama, llama.cpp's server);
//! - the in-process llama.cpp model (any GGUF; Gemma 3 270M by default), tool calls and JSON
//!   answers by constrained decoding;
//! - transcripts: a recording wrapper and a replay model, with usage totals per layer.
//!
//! ```
//! use graspgraph_providers::{ChatRequest, Message, Role};
//! let request = ChatRequest::new(vec![Message::system("Be brief."), Message::user("Hello")]);
//! assert_eq!(request.messages[1].role, Role::User);
//! assert_eq!(request.messages[1].text_content(), "Hello");
//! ```

pub mod chat;
mod config;
mod error;
#[cfg(feature = "local")]
mod local;
mod model_path;
mod openai;
mod secrets;
mod stop;
#[cfg(feature = "testing")]
pub mod testing;
mod transcript;
mod wire;

pub use chat::{
    ChatRequest, ChatResponse, ContentPart, Message, ResponseFormat, Role, ToolCallRequest,
    ToolChoice, ToolSpec, Usage,
};
pub use config::{LocalModelConfig, ModelConfig};
pub use error::ProviderError;
#[cfg(feature = "local")]
pub use local::LocalModel;
pub use model_path::{
    DEFAULT_MODEL_BYTES, DEFAULT_MODEL_RELATIVE_PATH, MODEL_ENV_VAR, default_model_path,
};
pub use openai::{EndpointConfig, OpenAiClient};
pub use secrets::{REDACTED, register_secret, scrub_secrets};
pub use stop::{STOP_POLL, Stop};
pub use transcript::{
    LayerUsage, Recorded, ReplayModel, Transcript, TranscriptEntry, TranscriptWriter, UsageTotals,
    read_transcript,
};

/// A chat model: answers a request with one assistant message.
///
/// Blocking: the agent loop is sequential and benchmark trials run on threads.
pub trait ChatModel: Send {
    /// Sends the request and returns the model's answer.
    ///
    /// # Errors
    /// A [`ProviderError`] saying what failed (transport, HTTP status, model, replay).
    fn complete(&mut self, request: &ChatRequest) -> Result<ChatResponse, ProviderError>;

    /// A short name of the model and where it runs, for logs and reports (never a key).
    fn name(&self) -> String;
}

/// A model that scores given continuations of a plain-text prompt by their likelihood: how a
/// small base model answers a multiple-choice question (compare the options' scores, calibrate
/// them against a neutral prompt) where greedy decoding would not discriminate.
pub trait OptionScorer: Send {
    /// The log-likelihood (natural log, summed over the option's tokens) of each option as the
    /// text that follows `prompt`, in the order given. The prompt is raw text, not a chat turn;
    /// options usually start with a space (`" fruit"`).
    ///
    /// # Errors
    /// A [`ProviderError`] when the model cannot run, or an option has no tokens.
    fn score_options(
        &mut self,
        prompt: &str,
        options: &[String],
    ) -> Result<Vec<f64>, ProviderError>;

    /// A short name of the model and where it runs, for logs and reports.
    fn scorer_name(&self) -> String;
}

impl<M: ChatModel + ?Sized> ChatModel for Box<M> {
    fn complete(&mut self, request: &ChatRequest) -> Result<ChatResponse, ProviderError> {
        (**self).complete(request)
    }

    fn name(&self) -> String {
        (**self).name()
    }
}
