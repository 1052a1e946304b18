//! The in-process local model: llama.cpp through `llama-cpp-2` (feature `local`).
//!
//! Any GGUF file loads; the default is Gemma 3 270M, a base model without a chat template, so
//! the prompt is built here in Gemma's turn format (`<start_of_turn>user … <end_of_turn>`,
//! `<start_of_turn>model …`), with the system prompt and the tool list at the top of the first
//! user turn. Few-shot examples are simply earlier messages of the request.
//!
//! Answers are shaped by constrained decoding with llguidance:
//! - with tools (and `tool_choice` not `None`), the model writes one JSON object
//!   `{"name": <a tool's name>, "arguments": <that tool's parameter schema>}` (with `Auto` it may
//!   instead write `{"message": <text>}`); the callers put `enum`s of the scene graph's node names
//!   into parameter schemas, so only existing names can come out;
//! - with a `response_format`, the text follows its JSON schema;
//! - otherwise the text is free and ends at the end of the model's turn.
//!
//! Sampling is greedy unless the request sets a temperature above zero (then seeded), so the
//! same request gives the same answer. In the prompt, assistant turns are written the way the
//! model is asked to answer (JSON objects when tools are on), so few-shot examples teach it.

use std::num::NonZeroU32;
use std::path::Path;
use std::sync::{Arc, Mutex, OnceLock, PoisonError};
use std::time::Instant;

use llama_cpp_2::context::LlamaContext;
use llama_cpp_2::context::params::LlamaContextParams;
use llama_cpp_2::llama_backend::LlamaBackend;
use llama_cpp_2::llama_batch::LlamaBatch;
use llama_cpp_2::model::LlamaModel;
use llama_cpp_2::model::params::LlamaModelParams;
use llama_cpp_2::sampling::LlamaSampler;
use llama_cpp_2::token::LlamaToken;
use serde_json::{Value, json};

use crate::chat::{
    ChatRequest, ChatResponse, ContentPart, Message, Role, ToolCallRequest, ToolChoice, Usage,
};
use crate::config::LocalModelConfig;
use crate::error::ProviderError;
use crate::{ChatModel, OptionScorer};

/// llama.cpp's process-wide backend, initialised once.
fn backend() -> Result<&'static LlamaBackend, String> {
    static BACKEND: OnceLock<Result<LlamaBackend, String>> = OnceLock::new();
    BACKEND
        .get_or_init(|| {
            // llama.cpp logs to stderr by default; route it to tracing instead.
            llama_cpp_2::send_logs_to_tracing(llama_cpp_2::LogOptions::default());
            LlamaBackend::init().map_err(|error| error.to_string())
        })
        .as_ref()
        .map_err(Clone::clone)
}

/// A loaded model, shared by the clones of a [`LocalModel`].
struct Loaded {
    model: LlamaModel,
    /// The llguidance parser factory, built on first use (it walks the whole vocabulary).
    factory: OnceLock<Result<Arc<llguidance::ParserFactory>, String>>,
    /// Held while creating a context: llama.cpp may write to the model then, so two contexts
    /// must not be created at once (llama-cpp-2 documents this on `new_context`).
    context_creation: Mutex<()>,
}

/// The in-process model; clones share the loaded weights (one load serves every layer).
#[derive(Clone)]
pub struct LocalModel {
    loaded: Arc<Loaded>,
    config: LocalModelConfig,
    name: String,
    next_call_id: u64,
    /// The run's stop request: generation and scoring give up between two tokens when raised.
    stop: Option<crate::Stop>,
}

impl std::fmt::Debug for LocalModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LocalModel")
            .field("config", &self.config)
            .finish_non_exhaustive()
    }
}

/// What the answer must look like.
enum Shape {
    /// Free text.
    Text,
    /// JSON following this schema, returned as text.
    Json(Value),
    /// A tool call (or, with `Auto`, a message) following this schema.
    ToolCall(Value),
}

impl LocalModel {
    /// Loads the GGUF file `config.path`.
    ///
    /// # Errors
    /// [`ProviderError::ModelFileMissing`] when the file does not exist, [`ProviderError::Local`]
    /// when llama.cpp cannot load it.
    pub fn load(config: LocalModelConfig) -> Result<Self, ProviderError> {
        let name = config.path.file_name().map_or_else(
            || config.path.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        if !config.path.is_file() {
            return Err(ProviderError::ModelFileMissing {
                path: config.path.display().to_string(),
            });
        }
        let local_error = |message: String| ProviderError::Local {
            model: name.clone(),
            message,
        };
        let backend = backend().map_err(local_error)?;
        let model = LlamaModel::load_from_file(backend, &config.path, &LlamaModelParams::default())
            .map_err(|error| {
                local_error(format!("cannot load {}: {error}", config.path.display()))
            })?;
        Ok(Self {
            loaded: Arc::new(Loaded {
                model,
                factory: OnceLock::new(),
                context_creation: Mutex::new(()),
            }),
            config,
            name,
            next_call_id: 0,
            stop: None,
        })
    }

    /// The same model, giving a call up (with [`ProviderError::Interrupted`]) between two
    /// tokens once `stop` is raised.
    #[must_use]
    pub fn with_stop(mut self, stop: Option<crate::Stop>) -> Self {
        self.stop = stop;
        self
    }

    /// [`ProviderError::Interrupted`] when the run's stop request was raised.
    fn check_stop(&self, started: Instant) -> Result<(), ProviderError> {
        match &self.stop {
            Some(stop) if stop.is_raised() => Err(ProviderError::Interrupted {
                model: format!("{} (local llama.cpp)", self.name),
                elapsed_secs: started.elapsed().as_secs_f64(),
            }),
            _ => Ok(()),
        }
    }

    /// The file the model was loaded from.
    pub fn path(&self) -> &Path {
        &self.config.path
    }

    fn error(&self, message: impl Into<String>) -> ProviderError {
        ProviderError::Local {
            model: self.name.clone(),
            message: message.into(),
        }
    }

    fn factory(&self) -> Result<Arc<llguidance::ParserFactory>, ProviderError> {
        self.loaded
            .factory
            .get_or_init(|| {
                let env = LlamaSampler::llguidance_tok_env(&self.loaded.model);
                let mut factory = llguidance::ParserFactory::new_simple(&env)
                    .map_err(|error| format!("llguidance setup failed: {error}"))?;
                factory.quiet();
                Ok(Arc::new(factory))
            })
            .clone()
            .map_err(|message| self.error(message))
    }

    fn constraint_sampler(&self, schema: &Value) -> Result<LlamaSampler, ProviderError> {
        let mut schema = schema.clone();
        if let Value::Object(object) = &mut schema {
            // Compact JSON: a small model left free with whitespace spends tokens on it.
            object.insert(
                "x-guidance".into(),
                json!({"whitespace_flexible": false, "key_separator": ": ", "item_separator": ", ", "lenient": true}),
            );
        }
        let grammar = llguidance::api::TopLevelGrammar::from_json_schema(schema);
        let parser = self.factory()?.create_parser(grammar).map_err(|error| {
            self.error(format!(
                "the JSON schema cannot be used for decoding: {error}"
            ))
        })?;
        Ok(LlamaSampler::from(llguidance::Matcher::new(Ok(parser))))
    }

    /// Generates after `prompt`; returns the text and the token counts.
    fn generate(
        &self,
        prompt: &str,
        constraint: Option<&Value>,
        temperature: Option<f32>,
        max_tokens: u32,
    ) -> Result<(String, Usage), ProviderError> {
        let started = Instant::now();
        self.check_stop(started)?;
        let model = &self.loaded.model;
        let vocab = model.vocab();
        // Gemma gives garbage without its BOS token; add it explicitly, once.
        let mut tokens = vec![vocab.bos()];
        tokens.extend(vocab.tokenize(prompt.as_bytes(), false, true));
        let prompt_tokens = tokens.len();
        let context_tokens = self.config.context_tokens.max(64);
        let room = usize::try_from(context_tokens)
            .unwrap_or(usize::MAX)
            .saturating_sub(prompt_tokens);
        if room < 8 {
            return Err(self.error(format!(
                "the prompt has {prompt_tokens} tokens, more than the context window of {context_tokens} allows: shorten the conversation or raise context_tokens"
            )));
        }
        let max_tokens = usize::try_from(max_tokens).unwrap_or(usize::MAX).min(room);
        let mut context = self.new_context()?;

        let to_position = |index: usize| i32::try_from(index).unwrap_or(i32::MAX);
        let mut batch = self.feed(&mut context, &tokens, 0, false)?;

        let mut samplers = Vec::new();
        if let Some(schema) = constraint {
            samplers.push(self.constraint_sampler(schema)?);
        }
        match temperature {
            Some(t) if t > 0.0 => {
                samplers.push(LlamaSampler::temp(t));
                samplers.push(LlamaSampler::dist(self.config.seed));
            }
            _ => samplers.push(LlamaSampler::greedy()),
        }
        let mut sampler = LlamaSampler::chain_simple(samplers);

        let mut bytes = Vec::new();
        let mut completion_tokens = 0_u64;
        let mut answer: Vec<i32> = Vec::new();
        for position in (to_position(prompt_tokens)..).take(max_tokens) {
            self.check_stop(started)?;
            // `sample` also accepts the token into the chain (grammar included): no `accept`.
            let token = sampler.sample(&context, batch.n_tokens() - 1);
            if vocab.is_eog(token) {
                break;
            }
            completion_tokens += 1;
            bytes.extend(vocab.token_to_piece(token, false, None));
            answer.push(token.0);
            if answer.len().is_multiple_of(LOOP_CHECK_EVERY) && looping(&answer) {
                // Greedy decoding has fallen into a cycle that only the token budget would end.
                break;
            }
            batch.clear();
            batch
                .add(token, position, &[0], true)
                .map_err(|error| self.error(format!("batch: {error}")))?;
            context
                .decode(&mut batch)
                .map_err(|error| self.error(format!("decoding failed: {error}")))?;
        }
        let usage = Usage {
            prompt_tokens: u64::try_from(prompt_tokens).unwrap_or(u64::MAX),
            completion_tokens,
        };
        Ok((String::from_utf8_lossy(&bytes).into_owned(), usage))
    }

    /// A fresh llama.cpp context over the loaded model, sized by the configuration.
    fn new_context(&self) -> Result<LlamaContext<'_>, ProviderError> {
        let backend = backend().map_err(|message| self.error(message))?;
        let threads = self.config.threads.map_or_else(
            || std::thread::available_parallelism().map_or(2, std::num::NonZero::get),
            |threads| usize::try_from(threads).unwrap_or(1),
        );
        let threads = i32::try_from(threads.max(1)).unwrap_or(1);
        let params = LlamaContextParams::default()
            .with_n_ctx(NonZeroU32::new(self.config.context_tokens.max(64)))
            .with_n_batch(u32::try_from(BATCH_TOKENS).unwrap_or(512))
            .with_n_threads(threads)
            .with_n_threads_batch(threads);
        let _creating = self
            .loaded
            .context_creation
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        self.loaded
            .model
            .new_context(backend, params)
            .map_err(|error| self.error(format!("cannot create a context: {error}")))
    }

    /// Decodes `tokens` at positions `start..` of sequence 0, in batches; returns the last batch.
    /// Logits are kept for the last token only, or for every token when `all_logits`.
    fn feed(
        &self,
        context: &mut LlamaContext<'_>,
        tokens: &[LlamaToken],
        start: usize,
        all_logits: bool,
    ) -> Result<LlamaBatch<'static>, ProviderError> {
        let mut batch = LlamaBatch::new(BATCH_TOKENS, 1);
        for (chunk_index, chunk) in tokens.chunks(BATCH_TOKENS).enumerate() {
            batch.clear();
            for (offset, token) in chunk.iter().enumerate() {
                let index = chunk_index * BATCH_TOKENS + offset;
                let logits = all_logits || index + 1 == tokens.len();
                let position = i32::try_from(start + index).unwrap_or(i32::MAX);
                batch
                    .add(*token, position, &[0], logits)
                    .map_err(|error| self.error(format!("batch: {error}")))?;
            }
            context
                .decode(&mut batch)
                .map_err(|error| self.error(format!("decoding the prompt failed: {error}")))?;
        }
        Ok(batch)
    }

    fn answer_message(&mut self, shape: &Shape, text: String) -> Message {
        let Shape::ToolCall(_) = shape else {
            return Message::assistant(text.trim());
        };
        let parsed: Option<Value> = serde_json::from_str(&text).ok();
        match parsed {
            Some(Value::Object(object)) if object.contains_key("name") => {
                self.next_call_id += 1;
                let name = object
                    .get("name")
                    .and_then(Value::as_str)
                    .unwrap_or_default()
                    .to_owned();
                let arguments = object
                    .get("arguments")
                    .map_or_else(String::new, Value::to_string);
                Message::assistant_tool_calls(vec![ToolCallRequest {
                    id: format!("call_{}", self.next_call_id),
                    name,
                    arguments,
                }])
            }
            Some(Value::Object(object)) if object.contains_key("message") => Message::assistant(
                object
                    .get("message")
                    .and_then(Value::as_str)
                    .unwrap_or_default(),
            ),
            // Cut off by the token limit: hand the raw text back for the caller to answer.
            _ => Message::assistant(text),
        }
    }
}

/// The answer's shape for `request`.
fn shape(request: &ChatRequest) -> Shape {
    let tools: Vec<_> = match &request.tool_choice {
        ToolChoice::None => Vec::new(),
        ToolChoice::Tool(name) => request.tools.iter().filter(|t| &t.name == name).collect(),
        ToolChoice::Auto | ToolChoice::Required => request.tools.iter().collect(),
    };
    if !tools.is_empty() {
        let mut branches: Vec<Value> = tools
            .iter()
            .map(|tool| {
                let mut parameters = tool.parameters.clone();
                close_objects(&mut parameters);
                json!({
                    "type": "object",
                    "properties": {"name": {"const": tool.name}, "arguments": parameters},
                    "required": ["name", "arguments"],
                    "additionalProperties": false,
                })
            })
            .collect();
        if request.tool_choice == ToolChoice::Auto {
            branches.push(json!({
                "type": "object",
                "properties": {"message": {"type": "string"}},
                "required": ["message"],
                "additionalProperties": false,
            }));
        }
        let schema = if branches.len() == 1 {
            branches.remove(0)
        } else {
            json!({"anyOf": branches})
        };
        return Shape::ToolCall(schema);
    }
    match &request.response_format {
        Some(format) => {
            let mut schema = format.schema.clone();
            if format.strict {
                close_objects(&mut schema);
            }
            Shape::Json(schema)
        }
        None => Shape::Text,
    }
}

/// Gives every object schema with `properties` and no `additionalProperties` the value `false`,
/// as OpenAI's strict mode requires: left open, a small model invents extra keys.
fn close_objects(schema: &mut Value) {
    match schema {
        Value::Object(object) => {
            if object.contains_key("properties") && !object.contains_key("additionalProperties") {
                object.insert("additionalProperties".into(), json!(false));
            }
            object.values_mut().for_each(close_objects);
        }
        Value::Array(items) => items.iter_mut().for_each(close_objects),
        _ => {}
    }
}

/// The Gemma-format prompt for `request`, ending where the model's turn begins.
pub(crate) fn render_prompt(request: &ChatRequest) -> String {
    let tool_mode = matches!(shape(request), Shape::ToolCall(_));
    let mut preamble = Vec::new();
    for message in request.messages.iter().filter(|m| m.role == Role::System) {
        preamble.push(message.text_content());
    }
    if tool_mode {
        let mut lines = vec!["Tools you can call:".to_owned()];
        for tool in &request.tools {
            lines.push(format!(
                "- {}: {} Arguments (JSON schema): {}",
                tool.name, tool.description, tool.parameters
            ));
        }
        let mut instruction = "Answer with one JSON object {\"name\": <tool name>, \"arguments\": {...}} to call a tool".to_owned();
        if request.tool_choice == ToolChoice::Auto {
            instruction.push_str(", or {\"message\": <text>} to answer in words");
        }
        instruction.push('.');
        lines.push(instruction);
        preamble.push(lines.join("\n"));
    } else if let Some(format) = &request.response_format {
        preamble.push(format!(
            "Answer with JSON following this schema: {}",
            format.schema
        ));
    }

    // (is the model's turn, text) in order; consecutive turns of one side are merged.
    let mut turns: Vec<(bool, String)> = Vec::new();
    let mut push = |model_turn: bool, text: String| match turns.last_mut() {
        Some((last_side, last_text)) if *last_side == model_turn => {
            last_text.push_str("\n\n");
            last_text.push_str(&text);
        }
        _ => turns.push((model_turn, text)),
    };
    let mut preamble = Some(preamble.join("\n\n")).filter(|text| !text.is_empty());
    for (index, message) in request.messages.iter().enumerate() {
        match message.role {
            Role::System => {}
            Role::User => {
                let text = message.text_content();
                push(
                    false,
                    match preamble.take() {
                        Some(pre) => format!("{pre}\n\n{text}"),
                        None => text,
                    },
                );
            }
            Role::Tool => {
                let tool_name = message.tool_call_id.as_ref().and_then(|id| {
                    request.messages[..index]
                        .iter()
                        .flat_map(|earlier| &earlier.tool_calls)
                        .find(|call| &call.id == id)
                        .map(|call| call.name.clone())
                });
                let text = match tool_name {
                    Some(name) => format!("Result of {name}: {}", message.text_content()),
                    None => format!("Tool result: {}", message.text_content()),
                };
                push(false, text);
            }
            Role::Assistant => {
                let mut parts = Vec::new();
                let text = message.text_content();
                if !text.is_empty() {
                    parts.push(if tool_mode {
                        json!({"message": text}).to_string()
                    } else {
                        text
                    });
                }
                for call in &message.tool_calls {
                    let arguments = serde_json::from_str::<Value>(&call.arguments)
                        .unwrap_or_else(|_| Value::String(call.arguments.clone()));
                    parts.push(json!({"name": call.name, "arguments": arguments}).to_string());
                }
                push(true, parts.join("\n"));
            }
        }
    }
    if let Some(pre) = preamble {
        // No user message at all: the preamble is the user turn.
        push(false, pre);
    }
    let mut prompt = String::new();
    for (model_turn, text) in &turns {
        let side = if *model_turn { "model" } else { "user" };
        prompt.push_str(&format!("<start_of_turn>{side}\n{text}<end_of_turn>\n"));
    }
    prompt.push_str("<start_of_turn>model\n");
    prompt
}

/// Tokens per llama.cpp batch.
const BATCH_TOKENS: usize = 512;

/// A cycle is looked for every this many answer tokens.
const LOOP_CHECK_EVERY: usize = 16;
/// The shortest cycle length looked for, in tokens (a shorter cycle repeats at a multiple of it).
const LOOP_MIN_PERIOD: usize = 16;
/// The longest cycle length looked for, in tokens (about two steps of a plan).
const LOOP_MAX_PERIOD: usize = 256;
/// How many times a cycle must repeat exactly, back to back, at the end of the answer.
const LOOP_REPEATS: usize = 3;

/// Whether the end of `answer` is one stretch of tokens repeated [`LOOP_REPEATS`] times back to
/// back, for a period between [`LOOP_MIN_PERIOD`] and [`LOOP_MAX_PERIOD`]: the degenerate loop a
/// small model falls into under greedy decoding (the same plan steps over and over). Legitimate
/// answers repeat structure, not long identical token runs (names and values differ). Costs
/// O(periods × period × repeats) comparisons, run every [`LOOP_CHECK_EVERY`] tokens.
fn looping(answer: &[i32]) -> bool {
    (LOOP_MIN_PERIOD..=LOOP_MAX_PERIOD).any(|period| {
        let span = period * LOOP_REPEATS;
        answer.len() >= span && {
            let tail = &answer[answer.len() - span..];
            tail[period..]
                .iter()
                .zip(tail)
                .all(|(later, earlier)| later == earlier)
        }
    })
}

impl ChatModel for LocalModel {
    fn complete(&mut self, request: &ChatRequest) -> Result<ChatResponse, ProviderError> {
        if request
            .messages
            .iter()
            .flat_map(|m| &m.content)
            .any(|part| matches!(part, ContentPart::ImagePng(_)))
        {
            return Err(ProviderError::Unsupported {
                provider: self.name(),
                message: "the local model reads text only: send images to a vision model endpoint, or use the simulator VLM".into(),
            });
        }
        let started = Instant::now();
        let shape = shape(request);
        let constraint = match &shape {
            Shape::Text => None,
            Shape::Json(schema) | Shape::ToolCall(schema) => Some(schema),
        };
        let prompt = render_prompt(request);
        let (text, usage) = self.generate(
            &prompt,
            constraint,
            request.temperature,
            request.max_tokens.unwrap_or(self.config.max_tokens),
        )?;
        let message = self.answer_message(&shape, text);
        Ok(ChatResponse {
            message,
            usage,
            latency_s: started.elapsed().as_secs_f64(),
            model: self.name.clone(),
        })
    }

    fn name(&self) -> String {
        format!("{} (local llama.cpp)", self.name)
    }
}

impl OptionScorer for LocalModel {
    /// Decodes BOS and the prompt once, then each option after it (its tokens removed from the
    /// cache again before the next), summing the log-softmax of each option token.
    fn score_options(
        &mut self,
        prompt: &str,
        options: &[String],
    ) -> Result<Vec<f64>, ProviderError> {
        let vocab = self.loaded.model.vocab();
        // Gemma gives garbage without its BOS token; add it explicitly, once.
        let mut tokens = vec![vocab.bos()];
        tokens.extend(vocab.tokenize(prompt.as_bytes(), false, false));
        let encoded: Vec<Vec<LlamaToken>> = options
            .iter()
            .map(|option| vocab.tokenize(option.as_bytes(), false, false))
            .collect();
        if let Some(empty) = options.iter().zip(&encoded).find(|(_, t)| t.is_empty()) {
            return Err(self.error(format!("option {:?} has no tokens", empty.0)));
        }
        let longest = encoded.iter().map(Vec::len).max().unwrap_or(0);
        let context_tokens = usize::try_from(self.config.context_tokens.max(64)).unwrap_or(64);
        if tokens.len() + longest > context_tokens {
            return Err(self.error(format!(
                "the prompt and an option have {} tokens, more than the context window of {context_tokens} allows: shorten the prompt or raise context_tokens",
                tokens.len() + longest
            )));
        }
        let mut context = self.new_context()?;
        let batch = self.feed(&mut context, &tokens, 0, false)?;
        // Copied: decoding an option replaces the context's logits.
        let after_prompt = context.get_logits_ith(batch.n_tokens() - 1).to_vec();
        let cache_end = u32::try_from(tokens.len()).unwrap_or(u32::MAX);
        let mut scores = Vec::with_capacity(options.len());
        let started = Instant::now();
        for option in &encoded {
            self.check_stop(started)?;
            let mut score = log_probability(&after_prompt, option[0]);
            if option.len() > 1 {
                // Logits of every option token but the last predict the next one.
                let batch = self.feed(
                    &mut context,
                    &option[..option.len() - 1],
                    tokens.len(),
                    true,
                )?;
                for (index, next) in option[1..].iter().enumerate() {
                    let row = i32::try_from(index).unwrap_or(i32::MAX);
                    score += log_probability(context.get_logits_ith(row), *next);
                }
                drop(batch);
                context
                    .clear_kv_cache_seq(Some(0), Some(cache_end), None)
                    .map_err(|error| self.error(format!("cannot clear the cache: {error}")))?;
            }
            scores.push(score);
        }
        Ok(scores)
    }

    fn scorer_name(&self) -> String {
        self.name()
    }
}

/// The natural-log probability of `token` under the softmax of `logits`.
fn log_probability(logits: &[f32], token: LlamaToken) -> f64 {
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let sum: f64 = logits.iter().map(|l| f64::from(l - max).exp()).sum();
    let logit = usize::try_from(token.0)
        .ok()
        .and_then(|index| logits.get(index))
        .copied()
        .unwrap_or(f32::NEG_INFINITY);
    f64::from(logit - max) - sum.ln()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::chat::ToolSpec;

    fn request() -> ChatRequest {
        ChatRequest {
            tools: vec![ToolSpec {
                name: "pick_object".into(),
                description: "Pick up an object.".into(),
                parameters: json!({"type": "object", "properties": {"object_name": {"enum": ["orange", "cup"]}}, "required": ["object_name"]}),
            }],
            tool_choice: ToolChoice::Required,
            ..ChatRequest::new(vec![
                Message::system("You control a robot arm."),
                Message::user("Pick up the cup."),
                Message::assistant_tool_calls(vec![ToolCallRequest {
                    id: "call_1".into(),
                    name: "pick_object".into(),
                    arguments: r#"{"object_name":"cup"}"#.into(),
                }]),
                Message::tool_result("call_1", "picked cup"),
                Message::user("Now the orange."),
            ])
        }
    }

    #[test]
    fn prompt_uses_gemma_turns_with_system_and_tools_in_the_first_user_turn() {
        let prompt = render_prompt(&request());
        assert!(prompt.starts_with("<start_of_turn>user\nYou control a robot arm.\n\nTools you can call:\n- pick_object: Pick up an object."));
        assert!(prompt.contains("Pick up the cup.<end_of_turn>\n<start_of_turn>model\n{\"name\":\"pick_object\",\"arguments\":{\"object_name\":\"cup\"}}<end_of_turn>\n"));
        assert!(prompt.contains("<start_of_turn>user\nResult of pick_object: picked cup\n\nNow the orange.<end_of_turn>\n"));
        assert!(prompt.ends_with("<start_of_turn>model\n"));
        assert!(
            !prompt.contains("<bos>"),
            "BOS is added as a token, not text"
        );
    }

    #[test]
    fn tool_schema_restricts_names_and_closes_argument_objects() {
        let Shape::ToolCall(schema) = shape(&request()) else {
            panic!("tools give a tool-call shape");
        };
        assert_eq!(schema["properties"]["name"]["const"], "pick_object");
        assert_eq!(
            schema["properties"]["arguments"]["additionalProperties"],
            false
        );
        let auto = ChatRequest {
            tool_choice: ToolChoice::Auto,
            ..request()
        };
        let Shape::ToolCall(schema) = shape(&auto) else {
            panic!("tools give a tool-call shape");
        };
        assert_eq!(schema["anyOf"].as_array().map(Vec::len), Some(2));
        let none = ChatRequest {
            tool_choice: ToolChoice::None,
            ..request()
        };
        assert!(matches!(shape(&none), Shape::Text));
    }

    #[test]
    fn a_cycle_repeated_three_times_is_a_loop_and_varied_repetition_is_not() {
        let step: Vec<i32> = (0..40).collect();
        let looped: Vec<i32> = (0..7)
            .chain(step.iter().copied().cycle().take(120))
            .collect();
        assert!(looping(&looped));
        // Twice is not yet a loop.
        let twice: Vec<i32> = (0..7)
            .chain(step.iter().copied().cycle().take(80))
            .collect();
        assert!(!looping(&twice));
        // A two-token cycle repeats at every multiple of its period, the shortest looked for too.
        let short: Vec<i32> = [5, 6].iter().copied().cycle().take(48).collect();
        assert!(looping(&short));
        // The same structure with a different name in each repeat (a plan's steps) is no loop.
        let varied: Vec<i32> = (0..3)
            .flat_map(|k| {
                step.iter()
                    .map(move |&t| if t == 20 { 1000 + k } else { t })
            })
            .collect();
        assert!(!looping(&varied));
    }
}
