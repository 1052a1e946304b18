//! The OpenAI-compatible chat-completions client.
//!
//! One client serves OpenAI (GPT-4.1), Gemini's OpenAI-compatible endpoint, OpenRouter, vLLM,
//! Ollama and llama.cpp's server: they differ only in base URL, model name and key. The API key is
//! read from the environment variable the configuration names, sent as a Bearer header, and kept
//! out of `Debug` output, logs, errors and transcripts. Requests time out; 429, 5xx, timeouts and
//! connection errors are retried a bounded number of times with exponential backoff and jitter,
//! waiting what a `Retry-After` header asks for (capped at the configured maximum backoff).
//!
//! Logging: this module logs URL, model and attempt only. ureq logs through the `log` crate and
//! dumps raw wire bytes, headers included, at TRACE: keep `ureq` at DEBUG or below in any log
//! filter that forwards `log` records.

use std::sync::Arc;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use crate::chat::{ChatRequest, ChatResponse};
use crate::error::ProviderError;
use crate::{ChatModel, wire};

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
    /// Per-attempt timeout in seconds (connection, request and response together).
    #[serde(default = "default_timeout_secs")]
    pub timeout_secs: f64,
    /// Retries after the first attempt on 429, 5xx, timeouts and connection errors.
    #[serde(default = "default_max_retries")]
    pub max_retries: u32,
    /// Backoff before the first retry in seconds; it doubles per retry, with jitter.
    #[serde(default = "default_initial_backoff_secs")]
    pub initial_backoff_secs: f64,
    /// Upper bound of one backoff in seconds (also caps `Retry-After`).
    #[serde(default = "default_max_backoff_secs")]
    pub max_backoff_secs: f64,
}

fn default_timeout_secs() -> f64 {
    120.0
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

    /// The chat-completions URL.
    pub fn chat_completions_url(&self) -> String {
        format!("{}/chat/completions", self.base_url.trim_end_matches('/'))
    }
}

/// An API key; its `Debug` output is redacted.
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
#[derive(Debug)]
pub struct OpenAiClient {
    config: EndpointConfig,
    url: String,
    api_key: Option<ApiKey>,
    agent: AgentHandle,
}

/// `ureq::Agent` with a short `Debug`.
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
    Timeout,
    Connection(String),
}

impl Failure {
    fn retryable(&self) -> bool {
        match self {
            Self::Status { status, .. } => matches!(status, 408 | 409 | 425 | 429 | 500..=599),
            Self::Timeout | Self::Connection(_) => true,
        }
    }
}

impl OpenAiClient {
    /// A client for `config`, reading the API key from the environment variable it names.
    ///
    /// # Errors
    /// [`ProviderError::MissingApiKey`] when the named variable is unset or empty.
    pub fn new(config: EndpointConfig) -> Result<Self, ProviderError> {
        Self::with_env(config, |name| std::env::var(name).ok())
    }

    /// A client for `config` whose key variable is looked up with `env` instead of the process
    /// environment (tests, and hosts that keep their own environment map).
    ///
    /// # Errors
    /// [`ProviderError::MissingApiKey`] when `env` has no non-empty value for the named variable.
    pub fn with_env(
        config: EndpointConfig,
        env: impl Fn(&str) -> Option<String>,
    ) -> Result<Self, ProviderError> {
        let api_key = match &config.api_key_env {
            None => None,
            Some(env_var) => match env(env_var) {
                Some(key) if !key.trim().is_empty() => Some(ApiKey {
                    env_var: env_var.clone(),
                    key: key.trim().to_owned(),
                }),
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
            .timeout_global(Some(Duration::from_secs_f64(
                config.timeout_secs.max(0.001),
            )))
            .tls_config(tls)
            .build()
            .new_agent();
        Ok(Self {
            url: config.chat_completions_url(),
            config,
            api_key,
            agent: AgentHandle(agent),
        })
    }

    /// The configuration this client was made from.
    pub fn config(&self) -> &EndpointConfig {
        &self.config
    }

    /// `text` with the API key replaced (a server may echo it in an error body).
    fn scrub(&self, text: &str) -> String {
        match &self.api_key {
            Some(api_key) => text.replace(&api_key.key, "<redacted>"),
            None => text.to_owned(),
        }
    }

    fn attempt(&self, body: &str) -> Result<String, Failure> {
        let mut request = self
            .agent
            .0
            .post(&self.url)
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
        let text = response
            .body_mut()
            .with_config()
            .limit(64 * 1024 * 1024)
            .read_to_string()
            .map_err(|error| self.failure(error))?;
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
            ureq::Error::Timeout(_) => Failure::Timeout,
            ureq::Error::Io(io) if io.kind() == std::io::ErrorKind::TimedOut => Failure::Timeout,
            other => Failure::Connection(self.scrub(&other.to_string())),
        }
    }

    fn error(&self, failure: Failure, attempts: u32) -> ProviderError {
        let url = self.url.clone();
        let model = self.config.model.clone();
        match failure {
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

impl ChatModel for OpenAiClient {
    fn complete(&mut self, request: &ChatRequest) -> Result<ChatResponse, ProviderError> {
        let body = wire::request_body(&self.config.model, request).to_string();
        let started = Instant::now();
        let mut attempts = 0;
        let text = loop {
            attempts += 1;
            tracing::debug!(url = %self.url, model = %self.config.model, attempts, "chat completion");
            match self.attempt(&body) {
                Ok(text) => break text,
                Err(failure) if failure.retryable() && attempts <= self.config.max_retries => {
                    let retry_after = match &failure {
                        Failure::Status {
                            retry_after_secs, ..
                        } => *retry_after_secs,
                        Failure::Timeout | Failure::Connection(_) => None,
                    };
                    let wait_secs = backoff_secs(
                        attempts,
                        self.config.initial_backoff_secs,
                        self.config.max_backoff_secs,
                        retry_after,
                        rand::random::<f64>(),
                    );
                    tracing::warn!(url = %self.url, model = %self.config.model, attempts, wait_secs, "retrying chat completion");
                    std::thread::sleep(Duration::from_secs_f64(wait_secs));
                }
                Err(failure) => return Err(self.error(failure, attempts)),
            }
        };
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
