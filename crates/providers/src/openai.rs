//! The OpenAI-compatible chat-completions client.
//!
//! One client serves OpenAI (GPT-4.1), Gemini's OpenAI-compatible endpoint, OpenRouter, vLLM,
//! Ollama and llama.cpp's server: they differ only in base URL, model name and key. The API key is
//! read from the environment variable the configuration names, sent as a Bearer header, and kept
//! out of `Debug` output, logs, errors and transcripts.
//!
//! Every call has deadlines, all in the configuration and validated: connecting, the first byte
//! of the answer, the whole answer of one attempt, the whole call (attempts and waits together),
//! and the run's own deadline when one is given ([`OpenAiClient::with_run_deadline`]); a run's stop
//! request ([`OpenAiClient::with_stop`]) gives a call up within [`crate::STOP_POLL`]. 429, 5xx,
//! timeouts and connection errors are retried a bounded number of times with exponential backoff
//! and jitter, waiting what a `Retry-After` header asks for up to the maximum backoff (a longer
//! request stops the call). An answer larger than the configured cap, or not UTF-8, is a protocol
//! error and is not retried.
//!
//! Logging: this module logs URL, model and attempt only. ureq logs through the `log` crate and
//! dumps raw wire bytes, headers included, at TRACE: keep `ureq` at DEBUG or below in any log
//! filter that forwards `log` records.

use std::sync::Arc;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use crate::chat::{ChatRequest, ChatResponse};
use crate::error::ProviderError;
use crate::{ChatModel, STOP_POLL, Stop, wire};

/// Where and how to reach one OpenAI-compatible endpoint (one per layer).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EndpointConfig {
    /// Base URL up to and without `/chat/completions`, e.g. `https://api.openai.com/v1`.
    pub base_url: String,
    /// Model name, e.g. `gpt-4.1`.
    pub model: String,
    /// Name of the environment variable holding the API key (None: send no key, as local
    /// servers need). The key itself is never part of a configuration.
    #[serde(default)]
    pub api_key_env: Option<String>,
    /// Per-attempt timeout in seconds for the whole answer (connection, request and response
    /// body together).
    #[serde(default = "default_timeout_secs")]
    pub timeout_secs: f64,
    /// Per-attempt limit in seconds on setting up the connection (DNS, TCP, TLS).
    #[serde(default = "default_connect_timeout_secs")]
    pub connect_timeout_secs: f64,
    /// Per-attempt limit in seconds from sending the request to the answer's headers.
    #[serde(default = "default_first_byte_timeout_secs")]
    pub first_byte_timeout_secs: f64,
    /// Limit in seconds on one call: every attempt and every wait between attempts together.
    #[serde(default = "default_call_deadline_secs")]
    pub call_deadline_secs: f64,
    /// The largest answer body in bytes; a larger one is a protocol error (not retried).
    #[serde(default = "default_max_answer_bytes")]
    pub max_answer_bytes: u64,
    /// Retries after the first attempt on 429, 5xx, timeouts and connection errors.
    #[serde(default = "default_max_retries")]
    pub max_retries: u32,
    /// Backoff before the first retry in seconds; it doubles per retry, with jitter.
    #[serde(default = "default_initial_backoff_secs")]
    pub initial_backoff_secs: f64,
    /// Upper bound of one backoff in seconds; a `Retry-After` asking for more stops the call.
    #[serde(default = "default_max_backoff_secs")]
    pub max_backoff_secs: f64,
}

fn default_timeout_secs() -> f64 {
    120.0
}
fn default_connect_timeout_secs() -> f64 {
    10.0
}
fn default_first_byte_timeout_secs() -> f64 {
    120.0
}
fn default_call_deadline_secs() -> f64 {
    300.0
}
fn default_max_answer_bytes() -> u64 {
    8 * 1024 * 1024
}
fn default_max_retries() -> u32 {
    4
}
fn default_initial_backoff_secs() -> f64 {
    1.0
}
fn default_max_backoff_secs() -> f64 {
    30.0
}

impl EndpointConfig {
    /// An endpoint with default timeout and retries and no API key.
    pub fn new(base_url: impl Into<String>, model: impl Into<String>) -> Self {
        Self {
            base_url: base_url.into(),
            model: model.into(),
            api_key_env: None,
            timeout_secs: default_timeout_secs(),
            connect_timeout_secs: default_connect_timeout_secs(),
            first_byte_timeout_secs: default_first_byte_timeout_secs(),
            call_deadline_secs: default_call_deadline_secs(),
            max_answer_bytes: default_max_answer_bytes(),
            max_retries: default_max_retries(),
            initial_backoff_secs: default_initial_backoff_secs(),
            max_backoff_secs: default_max_backoff_secs(),
        }
    }

    /// The same endpoint with the key read from environment variable `env_var`.
    #[must_use]
    pub fn with_api_key_env(mut self, env_var: impl Into<String>) -> Self {
        self.api_key_env = Some(env_var.into());
        self
    }

    /// OpenAI (e.g. `gpt-4.1`), key in `OPENAI_API_KEY`.
    pub fn openai(model: impl Into<String>) -> Self {
        Self::new("https://api.openai.com/v1", model).with_api_key_env("OPENAI_API_KEY")
    }

    /// Gemini's OpenAI-compatible endpoint (e.g. `gemini-2.5-pro`), key in `GEMINI_API_KEY`.
    pub fn gemini(model: impl Into<String>) -> Self {
        Self::new(
            "https://generativelanguage.googleapis.com/v1beta/openai",
            model,
        )
        .with_api_key_env("GEMINI_API_KEY")
    }

    /// OpenRouter (e.g. `qwen/qwen2.5-vl-72b-instruct`), key in `OPENROUTER_API_KEY`.
    pub fn openrouter(model: impl Into<String>) -> Self {
        Self::new("https://openrouter.ai/api/v1", model).with_api_key_env("OPENROUTER_API_KEY")
    }

    /// A local Ollama server (no key).
    pub fn ollama(model: impl Into<String>) -> Self {
        Self::new("http://localhost:11434/v1", model)
    }

    /// Checks the limits: every duration finite, positive and at most a day, the answer cap
    /// between 1 KiB and 1 GiB, at most 20 retries.
    ///
    /// # Errors
    /// [`ProviderError::InvalidConfig`] naming the field and the range it must lie in.
    pub fn validate(&self) -> Result<(), ProviderError> {
        let invalid = |field: &str, message: String| ProviderError::InvalidConfig {
            url: self.base_url.clone(),
            field: field.to_owned(),
            message,
        };
        let durations = [
            ("timeout_secs", self.timeout_secs),
            ("connect_timeout_secs", self.connect_timeout_secs),
            ("first_byte_timeout_secs", self.first_byte_timeout_secs),
            ("call_deadline_secs", self.call_deadline_secs),
            ("initial_backoff_secs", self.initial_backoff_secs),
            ("max_backoff_secs", self.max_backoff_secs),
        ];
        for (field, secs) in durations {
            if !(secs.is_finite() && secs > 0.0 && secs <= MAX_LIMIT_SECS) {
                return Err(invalid(
                    field,
                    format!(
                        "{secs} is not a duration: give seconds above 0 and at most {MAX_LIMIT_SECS}"
                    ),
                ));
            }
        }
        if self.initial_backoff_secs > self.max_backoff_secs {
            return Err(invalid(
                "initial_backoff_secs",
                format!(
                    "{} s is more than max_backoff_secs ({} s)",
                    self.initial_backoff_secs, self.max_backoff_secs
                ),
            ));
        }
        if !(1024..=1024 * 1024 * 1024).contains(&self.max_answer_bytes) {
            return Err(invalid(
                "max_answer_bytes",
                format!(
                    "{} is out of range: give 1024 to 1073741824 bytes",
                    self.max_answer_bytes
                ),
            ));
        }
        if self.max_retries > MAX_RETRIES {
            return Err(invalid(
                "max_retries",
                format!("{} retries; give at most {MAX_RETRIES}", self.max_retries),
            ));
        }
        Ok(())
    }

    /// The chat-completions URL.
    pub fn chat_completions_url(&self) -> String {
        format!("{}/chat/completions", self.base_url.trim_end_matches('/'))
    }
}

/// The longest any configured duration may be, seconds (a day).
const MAX_LIMIT_SECS: f64 = 86_400.0;
/// The most retries a configuration may ask for.
const MAX_RETRIES: u32 = 20;

/// An API key; its `Debug` output is redacted.
#[derive(Clone)]
struct ApiKey {
    env_var: String,
    key: String,
}

impl std::fmt::Debug for ApiKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "ApiKey(from ${}, redacted)", self.env_var)
    }
}

/// A blocking OpenAI-compatible chat-completions client.
#[derive(Debug, Clone)]
pub struct OpenAiClient {
    config: EndpointConfig,
    url: String,
    api_key: Option<ApiKey>,
    agent: AgentHandle,
    /// The run's deadline: no call goes on past it.
    run_deadline: Option<Instant>,
    /// The run's stop request: a call in flight is given up when it is raised.
    stop: Option<Stop>,
}

/// `ureq::Agent` with a short `Debug`.
#[derive(Clone)]
struct AgentHandle(ureq::Agent);

impl std::fmt::Debug for AgentHandle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("ureq::Agent")
    }
}

/// Why one attempt failed.
enum Failure {
    Status {
        status: u16,
        body: String,
        retry_after_secs: Option<f64>,
    },
    /// The whole answer took longer than `timeout_secs`.
    Timeout,
    /// Another limit stopped the attempt: its configuration name and seconds.
    Limit {
        limit: &'static str,
        limit_secs: f64,
    },
    Connection(String),
    /// The answer broke the protocol (too large, not UTF-8): retrying would not help.
    Protocol(String),
}

impl Failure {
    fn retryable(&self) -> bool {
        match self {
            Self::Status { status, .. } => matches!(status, 408 | 409 | 425 | 429 | 500..=599),
            Self::Timeout | Self::Limit { .. } | Self::Connection(_) => true,
            Self::Protocol(_) => false,
        }
    }
}

/// Which limit ends a call first.
#[derive(Clone, Copy)]
struct Deadline {
    at: Instant,
    limit: &'static str,
    limit_secs: f64,
}

impl OpenAiClient {
    /// A client for `config`, reading the API key from the environment variable it names.
    ///
    /// # Errors
    /// [`ProviderError::InvalidConfig`] when a limit is out of range;
    /// [`ProviderError::MissingApiKey`] when the named variable is unset or empty.
    pub fn new(config: EndpointConfig) -> Result<Self, ProviderError> {
        Self::with_env(config, |name| std::env::var(name).ok())
    }

    /// The same client, with no call going on past `deadline` (the run's wall-clock limit,
    /// `--max-wall-s`): a call in flight then stops with [`ProviderError::Deadline`].
    #[must_use]
    pub fn with_run_deadline(mut self, deadline: Option<Instant>) -> Self {
        self.run_deadline = deadline;
        self
    }

    /// The same client, giving a call up (with [`ProviderError::Interrupted`]) within
    /// [`STOP_POLL`] of `stop` being raised, even in the middle of an answer: the attempt runs on
    /// a thread of its own, left to end at its own timeout.
    #[must_use]
    pub fn with_stop(mut self, stop: Option<Stop>) -> Self {
        self.stop = stop;
        self
    }

    /// A client for `config` whose key variable is looked up with `env` instead of the process
    /// environment (tests, and hosts that keep their own environment map).
    ///
    /// # Errors
    /// [`ProviderError::InvalidConfig`] when a limit is out of range;
    /// [`ProviderError::MissingApiKey`] when `env` has no non-empty value for the named variable.
    pub fn with_env(
        config: EndpointConfig,
        env: impl Fn(&str) -> Option<String>,
    ) -> Result<Self, ProviderError> {
        config.validate()?;
        let api_key = match &config.api_key_env {
            None => None,
            Some(env_var) => match env(env_var) {
                Some(key) if !key.trim().is_empty() => {
                    crate::register_secret(&key);
                    Some(ApiKey {
                        env_var: env_var.clone(),
                        key: key.trim().to_owned(),
                    })
                }
                _ => {
                    return Err(ProviderError::MissingApiKey {
                        env_var: env_var.clone(),
                        url: config.base_url.clone(),
                    });
                }
            },
        };
        // ring builds with a C compiler alone (aws-lc-rs, rustls' default, is a much heavier
        // build); rustls deprecates it only for lacking post-quantum key exchange.
        #[expect(
            deprecated,
            reason = "classical TLS 1.2/1.3 key exchange suffices for API calls"
        )]
        let crypto = Arc::new(rustls::crypto::ring::default_provider());
        let tls = ureq::tls::TlsConfig::builder()
            .provider(ureq::tls::TlsProvider::Rustls)
            .root_certs(ureq::tls::RootCerts::WebPki)
            .unversioned_rustls_crypto_provider(crypto)
            .build();
        let agent = ureq::Agent::config_builder()
            .http_status_as_error(false)
            .timeout_connect(Some(Duration::from_secs_f64(config.connect_timeout_secs)))
            .timeout_recv_response(Some(Duration::from_secs_f64(
                config.first_byte_timeout_secs,
            )))
            .tls_config(tls)
            .build()
            .new_agent();
        Ok(Self {
            url: config.chat_completions_url(),
            config,
            api_key,
            agent: AgentHandle(agent),
            run_deadline: None,
            stop: None,
        })
    }

    /// The configuration this client was made from.
    pub fn config(&self) -> &EndpointConfig {
        &self.config
    }

    /// `text` with every registered secret (this client's key among them) masked: a server
    /// may echo a key in an error body or in an answer.
    fn scrub(&self, text: &str) -> String {
        crate::scrub_secrets(text).into_owned()
    }

    /// [`OpenAiClient::attempt`], given up when the run's stop request is raised: `Err(())` then.
    fn attempt_unless_stopped(
        &self,
        body: &str,
        budget_secs: f64,
    ) -> Result<Result<String, Failure>, ()> {
        let Some(stop) = &self.stop else {
            return Ok(self.attempt(body, budget_secs));
        };
        if stop.is_raised() {
            return Err(());
        }
        // The attempt runs on its own thread, so that a stop need not wait for a slow answer;
        // a given-up attempt ends at its own timeout and its answer is dropped.
        let worker = self.clone();
        let owned_body = body.to_owned();
        let (answer, answered) = std::sync::mpsc::channel();
        let spawned = std::thread::Builder::new()
            .name("endpoint-call".into())
            .spawn(move || {
                let _ = answer.send(worker.attempt(&owned_body, budget_secs));
            });
        if spawned.is_err() {
            return Ok(self.attempt(body, budget_secs));
        }
        loop {
            match answered.recv_timeout(STOP_POLL) {
                Ok(result) => return Ok(result),
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) if stop.is_raised() => {
                    return Err(());
                }
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                    return Ok(Err(Failure::Connection(
                        "the call ended without an answer".into(),
                    )));
                }
            }
        }
    }

    fn interrupted(&self, started: Instant) -> ProviderError {
        ProviderError::Interrupted {
            model: self.name(),
            elapsed_secs: started.elapsed().as_secs_f64(),
        }
    }

    /// One attempt, given at most `budget_secs` for the whole answer.
    fn attempt(&self, body: &str, budget_secs: f64) -> Result<String, Failure> {
        let mut request = self
            .agent
            .0
            .post(&self.url)
            .config()
            .timeout_global(Some(Duration::from_secs_f64(budget_secs)))
            .build()
            .header("Content-Type", "application/json");
        if let Some(api_key) = &self.api_key {
            request = request.header("Authorization", format!("Bearer {}", api_key.key));
        }
        let mut response = request.send(body).map_err(|error| self.failure(error))?;
        let status = response.status().as_u16();
        let retry_after_secs = response
            .headers()
            .get("retry-after")
            .and_then(|value| value.to_str().ok())
            .and_then(|value| value.trim().parse::<f64>().ok())
            .filter(|secs| secs.is_finite() && *secs >= 0.0);
        let bytes = response
            .body_mut()
            .with_config()
            .limit(self.config.max_answer_bytes)
            .read_to_vec()
            .map_err(|error| match error {
                ureq::Error::BodyExceedsLimit(_) => Failure::Protocol(format!(
                    "the answer is larger than max_answer_bytes = {} bytes",
                    self.config.max_answer_bytes
                )),
                other => self.failure(other),
            })?;
        let text = String::from_utf8(bytes).map_err(|error| {
            Failure::Protocol(format!(
                "the answer is not UTF-8 (invalid byte at offset {})",
                error.utf8_error().valid_up_to()
            ))
        })?;
        if (200..300).contains(&status) {
            Ok(text)
        } else {
            Err(Failure::Status {
                status,
                body: wire::clip(&self.scrub(&text)),
                retry_after_secs,
            })
        }
    }

    fn failure(&self, error: ureq::Error) -> Failure {
        match error {
            ureq::Error::Timeout(ureq::Timeout::Connect | ureq::Timeout::Resolve) => {
                Failure::Limit {
                    limit: "connect_timeout_secs",
                    limit_secs: self.config.connect_timeout_secs,
                }
            }
            ureq::Error::Timeout(ureq::Timeout::RecvResponse) => Failure::Limit {
                limit: "first_byte_timeout_secs",
                limit_secs: self.config.first_byte_timeout_secs,
            },
            ureq::Error::Timeout(_) => Failure::Timeout,
            ureq::Error::Io(io) if io.kind() == std::io::ErrorKind::TimedOut => Failure::Timeout,
            other => Failure::Connection(self.scrub(&other.to_string())),
        }
    }

    fn error(&self, failure: Failure, attempts: u32, started: Instant) -> ProviderError {
        let url = self.url.clone();
        let model = self.config.model.clone();
        match failure {
            Failure::Limit { limit, limit_secs } => ProviderError::Deadline {
                url,
                model,
                what: "no answer in time".to_owned(),
                limit: limit.to_owned(),
                limit_secs,
                elapsed_secs: started.elapsed().as_secs_f64(),
                attempts,
            },
            Failure::Protocol(message) => ProviderError::InvalidResponse {
                url,
                model,
                message,
            },
            Failure::Timeout => ProviderError::Timeout {
                url,
                model,
                timeout_secs: self.config.timeout_secs,
                attempts,
            },
            Failure::Connection(message) => ProviderError::Connection {
                url,
                model,
                attempts,
                message,
            },
            Failure::Status { status, body, .. } => match status {
                401 | 403 => ProviderError::Unauthorized {
                    url,
                    model,
                    status,
                    key_hint: self.config.api_key_env.as_ref().map_or_else(
                        || "no API key configured (set api_key_env)".to_owned(),
                        |env_var| format!("${env_var}"),
                    ),
                    body,
                },
                404 => ProviderError::NotFound {
                    url,
                    model,
                    status,
                    body,
                },
                400 if names_unknown_model(&body) => ProviderError::NotFound {
                    url,
                    model,
                    status,
                    body,
                },
                _ => ProviderError::Http {
                    url,
                    model,
                    status,
                    attempts,
                    body,
                },
            },
        }
    }
}

/// Whether a 400 body says the model is unknown (servers word it differently).
fn names_unknown_model(body: &str) -> bool {
    let body = body.to_lowercase();
    body.contains("model")
        && [
            "not found",
            "does not exist",
            "unknown",
            "invalid model",
            "not supported",
        ]
        .iter()
        .any(|phrase| body.contains(phrase))
}

/// Seconds to wait before retry number `retry` (1-based): exponential from `initial_secs`, capped
/// at `max_secs`, scaled by `jitter` in [0, 1) into its upper half; a server's `Retry-After`
/// replaces it (capped too).
fn backoff_secs(
    retry: u32,
    initial_secs: f64,
    max_secs: f64,
    retry_after_secs: Option<f64>,
    jitter: f64,
) -> f64 {
    if let Some(asked) = retry_after_secs {
        return asked.min(max_secs);
    }
    let exponential =
        initial_secs * 2f64.powi(i32::try_from(retry.saturating_sub(1)).unwrap_or(30));
    exponential.min(max_secs) * (0.5 + 0.5 * jitter)
}

impl OpenAiClient {
    /// The first of the call's deadline and the run's.
    fn deadline(&self, started: Instant) -> Deadline {
        let call = Deadline {
            at: started + Duration::from_secs_f64(self.config.call_deadline_secs),
            limit: "call_deadline_secs",
            limit_secs: self.config.call_deadline_secs,
        };
        match self.run_deadline {
            Some(run) if run < call.at => Deadline {
                at: run,
                limit: crate::error::RUN_DEADLINE,
                limit_secs: run.saturating_duration_since(started).as_secs_f64(),
            },
            _ => call,
        }
    }

    fn deadline_error(
        &self,
        deadline: Deadline,
        what: String,
        attempts: u32,
        started: Instant,
    ) -> ProviderError {
        ProviderError::Deadline {
            url: self.url.clone(),
            model: self.config.model.clone(),
            what,
            limit: deadline.limit.to_owned(),
            limit_secs: deadline.limit_secs,
            elapsed_secs: started.elapsed().as_secs_f64(),
            attempts,
        }
    }
}

impl ChatModel for OpenAiClient {
    fn complete(&mut self, request: &ChatRequest) -> Result<ChatResponse, ProviderError> {
        let body = wire::request_body(&self.config.model, request).to_string();
        let started = Instant::now();
        let deadline = self.deadline(started);
        let mut attempts = 0;
        let text = loop {
            let left_secs = deadline
                .at
                .saturating_duration_since(Instant::now())
                .as_secs_f64();
            if left_secs <= 0.0 {
                return Err(self.deadline_error(
                    deadline,
                    "no answer in time".to_owned(),
                    attempts,
                    started,
                ));
            }
            attempts += 1;
            tracing::debug!(url = %self.url, model = %self.config.model, attempts, "chat completion");
            let budget_secs = self.config.timeout_secs.min(left_secs);
            let Ok(attempted) = self.attempt_unless_stopped(&body, budget_secs) else {
                return Err(self.interrupted(started));
            };
            match attempted {
                Ok(text) => break text,
                // The attempt was cut short by the call's or the run's deadline, not its own.
                Err(Failure::Timeout) if budget_secs < self.config.timeout_secs => {
                    return Err(self.deadline_error(
                        deadline,
                        "no answer in time".to_owned(),
                        attempts,
                        started,
                    ));
                }
                Err(failure) if failure.retryable() && attempts <= self.config.max_retries => {
                    let retry_after = match &failure {
                        Failure::Status {
                            retry_after_secs, ..
                        } => *retry_after_secs,
                        _ => None,
                    };
                    // A server asking for a longer pause than we allow is not retried early
                    // against its word: the call stops, naming what it asked.
                    if let Some(asked) = retry_after
                        && asked > self.config.max_backoff_secs
                    {
                        return Err(ProviderError::Deadline {
                            url: self.url.clone(),
                            model: self.config.model.clone(),
                            what: format!("the server asked to retry after {asked} s"),
                            limit: "max_backoff_secs".to_owned(),
                            limit_secs: self.config.max_backoff_secs,
                            elapsed_secs: started.elapsed().as_secs_f64(),
                            attempts,
                        });
                    }
                    let wait_secs = backoff_secs(
                        attempts,
                        self.config.initial_backoff_secs,
                        self.config.max_backoff_secs,
                        retry_after,
                        rand::random::<f64>(),
                    );
                    let wait = Duration::from_secs_f64(wait_secs);
                    if Instant::now() + wait >= deadline.at {
                        let last = self.error(failure, attempts, started);
                        return Err(self.deadline_error(
                            deadline,
                            format!("no retry fits before the deadline; last attempt: {last}"),
                            attempts,
                            started,
                        ));
                    }
                    tracing::warn!(url = %self.url, model = %self.config.model, attempts, wait_secs, "retrying chat completion");
                    if self.stop.as_ref().map_or_else(
                        || {
                            std::thread::sleep(wait);
                            false
                        },
                        |stop| stop.sleep(wait),
                    ) {
                        return Err(self.interrupted(started));
                    }
                }
                Err(failure) => return Err(self.error(failure, attempts, started)),
            }
        };
        // Scrubbed before anything reads it: a key in an answer would otherwise reach the
        // transcript, the scene graph, the report and the terminal.
        let text = self.scrub(&text);
        let parsed =
            wire::parse_response(&text).map_err(|message| ProviderError::InvalidResponse {
                url: self.url.clone(),
                model: self.config.model.clone(),
                message: self.scrub(&message),
            })?;
        Ok(ChatResponse {
            message: parsed.message,
            usage: parsed.usage,
            latency_s: started.elapsed().as_secs_f64(),
            model: parsed.model.unwrap_or_else(|| self.config.model.clone()),
        })
    }

    fn name(&self) -> String {
        format!("{} at {}", self.config.model, self.config.base_url)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backoff_doubles_up_to_the_cap_with_jitter_in_the_upper_half() {
        assert!((backoff_secs(1, 1.0, 30.0, None, 0.0) - 0.5).abs() < 1e-12);
        assert!((backoff_secs(3, 1.0, 30.0, None, 1.0) - 4.0).abs() < 1e-12);
        assert!((backoff_secs(10, 1.0, 30.0, None, 1.0) - 30.0).abs() < 1e-12);
        assert!(backoff_secs(200, 1.0, 30.0, None, 0.5) <= 30.0);
    }

    #[test]
    fn retry_after_replaces_backoff_but_stays_capped() {
        assert!((backoff_secs(1, 1.0, 30.0, Some(7.0), 0.3) - 7.0).abs() < 1e-12);
        assert!((backoff_secs(1, 1.0, 30.0, Some(600.0), 0.3) - 30.0).abs() < 1e-12);
    }

    #[test]
    fn unknown_model_wording_is_recognised() {
        assert!(names_unknown_model("The model `foo` does not exist."));
        assert!(names_unknown_model("{\"error\":\"model 'x' not found\"}"));
        assert!(!names_unknown_model("messages must alternate"));
    }

    #[test]
    fn chat_completions_url_tolerates_a_trailing_slash() {
        let config = EndpointConfig::gemini("gemini-2.5-pro");
        assert_eq!(
            config.chat_completions_url(),
            "https://generativelanguage.googleapis.com/v1beta/openai/chat/completions"
        );
        let config = EndpointConfig::new("http://127.0.0.1:8080/v1/", "m");
        assert_eq!(
            config.chat_completions_url(),
            "http://127.0.0.1:8080/v1/chat/completions"
        );
    }

    #[test]
    fn missing_key_variable_is_named_in_the_error() {
        let config = EndpointConfig::new("http://127.0.0.1:1/v1", "m")
            .with_api_key_env("GRASPGRAPH_TEST_SURELY_UNSET_KEY");
        let error = OpenAiClient::new(config).expect_err("variable is unset");
        assert!(
            error
                .to_string()
                .contains("GRASPGRAPH_TEST_SURELY_UNSET_KEY"),
            "{error}"
        );
    }
}
