//! Model configuration per layer, and connecting to the configured model.
//!
//! A [`ModelConfig`] is what a TOML or JSON configuration file holds for one layer
//! (interaction, planner, VLM): an OpenAI-compatible endpoint or the in-process local model.
//!
//! ```
//! use graspgraph_providers::ModelConfig;
//! let planner: ModelConfig = serde_json::from_str(
//!     r#"{"kind": "endpoint", "base_url": "https://api.openai.com/v1", "model": "gpt-4.1", "api_key_env": "OPENAI_API_KEY"}"#,
//! ).expect("valid");
//! assert!(matches!(planner, ModelConfig::Endpoint(_)));
//! ```

use std::path::PathBuf;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::error::ProviderError;
use crate::openai::{EndpointConfig, OpenAiClient};
use crate::{ChatModel, Stop, default_model_path};

/// How to run the local model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LocalModelConfig {
    /// The GGUF file.
    pub path: PathBuf,
    /// Context window in tokens (prompt and answer together).
    #[serde(default = "default_context_tokens")]
    pub context_tokens: u32,
    /// Threads for decoding (None: all available cores).
    #[serde(default)]
    pub threads: Option<u32>,
    /// Seed for sampling when a request sets a temperature above zero.
    #[serde(default)]
    pub seed: u32,
    /// Token limit of an answer when the request sets none.
    #[serde(default = "default_max_tokens")]
    pub max_tokens: u32,
}

fn default_context_tokens() -> u32 {
    8192
}
fn default_max_tokens() -> u32 {
    256
}

impl LocalModelConfig {
    /// Defaults for the model at `path`.
    pub fn new(path: impl Into<PathBuf>) -> Self {
        Self {
            path: path.into(),
            context_tokens: default_context_tokens(),
            threads: None,
            seed: 0,
            max_tokens: default_max_tokens(),
        }
    }

    /// Defaults for [`default_model_path`].
    pub fn default_model() -> Self {
        Self::new(default_model_path())
    }
}

/// Which model serves a layer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ModelConfig {
    /// An OpenAI-compatible HTTP endpoint.
    Endpoint(EndpointConfig),
    /// The in-process llama.cpp model.
    Local(LocalModelConfig),
}

impl Default for ModelConfig {
    /// The local default model, so that nothing needs a network.
    fn default() -> Self {
        Self::Local(LocalModelConfig::default_model())
    }
}

impl ModelConfig {
    /// Connects to (or loads) the configured model.
    ///
    /// # Errors
    /// [`ProviderError::InvalidConfig`] for an endpoint limit out of range;
    /// [`ProviderError::MissingApiKey`] for an endpoint whose key variable is unset;
    /// [`ProviderError::ModelFileMissing`] or [`ProviderError::Local`] when the local model cannot
    /// be loaded; [`ProviderError::Unsupported`] for a local model in a build without the `local`
    /// feature.
    pub fn connect(&self) -> Result<Box<dyn ChatModel>, ProviderError> {
        self.connect_until(None, None)
    }

    /// As [`ModelConfig::connect`], with no endpoint call going on past `run_deadline` (the
    /// local model stops between calls only), and every call given up when `stop` is raised
    /// (an endpoint's within [`crate::STOP_POLL`], the local model's between two tokens).
    ///
    /// # Errors
    /// As [`ModelConfig::connect`], and [`ProviderError::InvalidConfig`] for a limit out of range.
    pub fn connect_until(
        &self,
        run_deadline: Option<Instant>,
        stop: Option<&Stop>,
    ) -> Result<Box<dyn ChatModel>, ProviderError> {
        match self {
            Self::Endpoint(endpoint) => Ok(Box::new(
                OpenAiClient::new(endpoint.clone())?
                    .with_run_deadline(run_deadline)
                    .with_stop(stop.cloned()),
            )),
            #[cfg(feature = "local")]
            Self::Local(local) => Ok(Box::new(
                crate::LocalModel::load(local.clone())?.with_stop(stop.cloned()),
            )),
            #[cfg(not(feature = "local"))]
            Self::Local(local) => Err(ProviderError::Unsupported {
                provider: format!("local model {}", local.path.display()),
                message: "this build has no in-process model: build graspgraph-providers with the `local` feature, or configure an endpoint".into(),
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn local_config_fills_defaults() {
        let config: ModelConfig =
            serde_json::from_str(r#"{"kind": "local", "path": "/models/x.gguf"}"#).expect("valid");
        let ModelConfig::Local(local) = config else {
            panic!("a local config");
        };
        assert_eq!(local, LocalModelConfig::new("/models/x.gguf"));
    }

    #[test]
    fn unknown_fields_are_rejected() {
        let error = serde_json::from_str::<ModelConfig>(
            r#"{"kind": "endpoint", "base_url": "u", "model": "m", "api_key": "sk-1"}"#,
        )
        .expect_err("keys do not belong in configurations");
        assert!(error.to_string().contains("api_key"), "{error}");
    }
}
