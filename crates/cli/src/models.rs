//! Model flags shared by `run`, `chat` and `bench paper`, and the models they configure.
//!
//! With no flag, the interaction and planner layers use the embedded local model and the VLM is
//! the simulator's stand-in, so everything runs offline. API keys are read from environment
//! variables only: `--llm-url https://api.openai.com/v1` reads `OPENAI_API_KEY`, a Gemini
//! endpoint `GEMINI_API_KEY`, OpenRouter `OPENROUTER_API_KEY`; a `--config` file names the
//! variable itself (`api_key_env`).

use crate::robot::RobotConfig;
use crate::route::RouteConfig;
use anyhow::{Context, bail};
use graspgraph_cognitive::goal::{ChatAnswerer, LikelihoodAnswerer, QuestionAnswerer};
use graspgraph_cognitive::{Planner, PlannerConfig};
use graspgraph_interaction::{NoProgress, Progress, ReportedModel, TaskPlanner};
use graspgraph_perception::endpoint::EndpointVlm;
use graspgraph_perception::{ModelProfile, Vlm};
use graspgraph_providers::{
    ChatModel, EndpointConfig, LocalModel, LocalModelConfig, ModelConfig, Recorded, Stop,
    TranscriptWriter, UsageTotals,
};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// Which models serve the layers (recorded in a run's `run.json`: names and URLs, never keys).
#[derive(Debug, Clone, Default, clap::Args, Serialize, Deserialize)]
pub struct ModelArgs {
    /// OpenAI-compatible base URL for both the interaction and the planner model.
    #[arg(long, value_name = "URL")]
    llm_url: Option<String>,
    /// Model name at --llm-url (e.g. gpt-4.1).
    #[arg(long, value_name = "NAME")]
    llm_model: Option<String>,
    /// Base URL of the interaction model (overrides --llm-url).
    #[arg(long, value_name = "URL")]
    interaction_url: Option<String>,
    /// Interaction model name (overrides --llm-model).
    #[arg(long, value_name = "NAME")]
    interaction_model: Option<String>,
    /// Base URL of the planner (reasoning) model (overrides --llm-url).
    #[arg(long, value_name = "URL")]
    planner_url: Option<String>,
    /// Planner model name (overrides --llm-model), e.g. gemini-2.5-pro.
    #[arg(long, value_name = "NAME")]
    planner_model: Option<String>,
    /// Base URL of a vision-language model; without it the simulator's stand-in VLM answers.
    #[arg(long, value_name = "URL")]
    vlm_url: Option<String>,
    /// VLM name, e.g. qwen/qwen2.5-vl-72b-instruct.
    #[arg(long, value_name = "NAME")]
    vlm_model: Option<String>,
    /// How the VLM writes coordinates.
    #[arg(long, value_enum, default_value_t = VlmProfile::Qwen25)]
    vlm_profile: VlmProfile,
    /// Use the in-process local model for interaction and planner (optionally a GGUF path).
    #[arg(long, value_name = "GGUF", num_args = 0..=1)]
    // Absent: not given; null: given without a path.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "given"
    )]
    local: Option<Option<PathBuf>>,
    /// A TOML file with `[interaction]`, `[planner]`, `[vlm]`, `[route]` and `[robot]` tables
    /// (flags override it).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
}

/// A field that is present (its value may be null).
fn given<'de, D, T>(deserializer: D) -> Result<Option<T>, D::Error>
where
    D: serde::Deserializer<'de>,
    T: Deserialize<'de>,
{
    T::deserialize(deserializer).map(Some)
}

/// Coordinate conventions of VLM families.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum, Serialize, Deserialize)]
pub enum VlmProfile {
    /// Qwen2.5-VL: absolute pixels of the resized image.
    #[default]
    #[value(name = "qwen2.5-vl")]
    #[serde(rename = "qwen2.5-vl")]
    Qwen25,
    /// Qwen2-VL: 0–1000 normalised.
    #[value(name = "qwen2-vl")]
    #[serde(rename = "qwen2-vl")]
    Qwen2,
    /// Qwen3-VL: 0–1000 normalised.
    #[value(name = "qwen3-vl")]
    #[serde(rename = "qwen3-vl")]
    Qwen3,
}

impl VlmProfile {
    fn profile(self) -> ModelProfile {
        match self {
            VlmProfile::Qwen25 => ModelProfile::qwen2_5_vl(),
            VlmProfile::Qwen2 => ModelProfile::qwen2_vl(),
            VlmProfile::Qwen3 => ModelProfile::qwen3_vl(),
        }
    }
}

/// The `--config` file.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct ConfigFile {
    interaction: Option<ModelConfig>,
    planner: Option<ModelConfig>,
    vlm: Option<VlmConfig>,
    route: Option<RouteConfig>,
    robot: Option<RobotConfig>,
}

/// The `[vlm]` table: `profile` and a `[vlm.model]` table.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct VlmConfig {
    #[serde(default)]
    profile: VlmProfile,
    model: ModelConfig,
}

/// The resolved model configuration of a run.
#[derive(Debug, Clone)]
pub struct ModelSetup {
    /// The interaction layer's model.
    pub interaction: ModelConfig,
    /// The cognitive layer's model.
    pub planner: ModelConfig,
    /// The VLM with its coordinate profile; `None`: the simulator VLM.
    pub vlm: Option<(ModelConfig, ModelProfile)>,
    /// Who plans and who runs the plan, as the config file says (flags override it).
    pub route: RouteConfig,
    /// Which robot, as the config file says (`--robot` overrides it).
    pub robot: RobotConfig,
}

impl ModelArgs {
    /// The same flags with the files they name (the config, a GGUF) as absolute paths, so that
    /// they still name them from another folder.
    pub fn with_absolute_paths(&self) -> Self {
        let absolute = |path: &PathBuf| std::path::absolute(path).unwrap_or_else(|_| path.clone());
        Self {
            config: self.config.as_ref().map(absolute),
            local: self.local.as_ref().map(|p| p.as_ref().map(absolute)),
            ..self.clone()
        }
    }

    /// The command-line flags that give these settings (for a run this process starts).
    pub fn to_flags(&self) -> Vec<String> {
        let mut flags = Vec::new();
        let mut pair = |flag: &str, value: &Option<String>| {
            if let Some(value) = value {
                flags.push(format!("--{flag}"));
                flags.push(value.clone());
            }
        };
        pair("llm-url", &self.llm_url);
        pair("llm-model", &self.llm_model);
        pair("interaction-url", &self.interaction_url);
        pair("interaction-model", &self.interaction_model);
        pair("planner-url", &self.planner_url);
        pair("planner-model", &self.planner_model);
        pair("vlm-url", &self.vlm_url);
        pair("vlm-model", &self.vlm_model);
        let path = |p: &Option<PathBuf>| p.as_ref().map(|p| p.display().to_string());
        pair("config", &path(&self.config));
        if self.vlm_profile != VlmProfile::default()
            && let Some(value) = clap::ValueEnum::to_possible_value(&self.vlm_profile)
        {
            flags.push("--vlm-profile".into());
            flags.push(value.get_name().to_owned());
        }
        match &self.local {
            Some(Some(gguf)) => {
                flags.push("--local".into());
                flags.push(gguf.display().to_string());
            }
            Some(None) => flags.push("--local".into()),
            None => {}
        }
        flags
    }

    /// Resolves flags over the config file over the defaults.
    ///
    /// # Errors
    /// An unreadable config file, or a URL given without a model name.
    pub fn resolve(&self) -> anyhow::Result<ModelSetup> {
        let file = match &self.config {
            Some(path) => read_config(path)?,
            None => ConfigFile::default(),
        };
        let local = match &self.local {
            Some(Some(path)) => Some(ModelConfig::Local(LocalModelConfig::new(path))),
            Some(None) => Some(ModelConfig::default()),
            None => None,
        };
        let layer = |url: &Option<String>,
                     model: &Option<String>,
                     from_file: Option<ModelConfig>,
                     flag: &str| {
            let url = url.as_ref().or(self.llm_url.as_ref());
            let model = model.as_ref().or(self.llm_model.as_ref());
            endpoint(url, model, flag)
                .map(|e| e.or(local.clone()).or(from_file).unwrap_or_default())
        };
        let interaction = layer(
            &self.interaction_url,
            &self.interaction_model,
            file.interaction,
            "interaction",
        )?;
        let planner = layer(
            &self.planner_url,
            &self.planner_model,
            file.planner,
            "planner",
        )?;
        let vlm = match endpoint(self.vlm_url.as_ref(), self.vlm_model.as_ref(), "vlm")? {
            Some(e) => Some((e, self.vlm_profile.profile())),
            None => file.vlm.map(|v| (v.model, v.profile.profile())),
        };
        Ok(ModelSetup {
            interaction,
            planner,
            vlm,
            route: file.route.unwrap_or_default(),
            robot: file.robot.unwrap_or_default(),
        })
    }
}

/// The `[robot]` table of the config file at `path` (the defaults without a file or table).
///
/// # Errors
/// An unreadable or invalid config file.
pub fn robot_config(path: Option<&Path>) -> anyhow::Result<RobotConfig> {
    Ok(match path {
        Some(path) => read_config(path)?.robot.unwrap_or_default(),
        None => RobotConfig::default(),
    })
}

fn read_config(path: &Path) -> anyhow::Result<ConfigFile> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read config file {}", path.display()))?;
    parse_config(&text).with_context(|| format!("config file {}", path.display()))
}

/// The `--config` file's tables; an endpoint's limits are checked when it connects
/// ([`EndpointConfig::validate`]).
fn parse_config(text: &str) -> Result<ConfigFile, toml::de::Error> {
    toml::from_str(text)
}

/// An endpoint from a URL and model flag pair; the key variable inferred from the host.
fn endpoint(
    url: Option<&String>,
    model: Option<&String>,
    flag: &str,
) -> anyhow::Result<Option<ModelConfig>> {
    match (url, model) {
        (None, None) => Ok(None),
        (Some(_), None) => bail!(
            "--{flag}-url (or --llm-url) needs a model name: add --{flag}-model NAME (or --llm-model)"
        ),
        (None, Some(_)) => bail!(
            "--{flag}-model (or --llm-model) needs an endpoint: add --{flag}-url URL (or --llm-url)"
        ),
        (Some(url), Some(model)) => {
            let mut config = EndpointConfig::new(url.clone(), model.clone());
            if let Some(var) = key_variable(url) {
                config = config.with_api_key_env(var);
            }
            Ok(Some(ModelConfig::Endpoint(config)))
        }
    }
}

/// The conventional API-key variable of well-known hosts.
fn key_variable(url: &str) -> Option<&'static str> {
    [
        ("openai.com", "OPENAI_API_KEY"),
        ("googleapis.com", "GEMINI_API_KEY"),
        ("openrouter.ai", "OPENROUTER_API_KEY"),
    ]
    .into_iter()
    .find(|(host, _)| url.contains(host))
    .map(|(_, var)| var)
}

/// Where a run's model exchanges go.
#[derive(Clone)]
pub struct Recording {
    /// The transcript file, when the run has an out folder.
    pub transcript: Option<TranscriptWriter>,
    /// Usage totals per layer.
    pub usage: UsageTotals,
    /// No model call goes on past it (the run's wall-clock budget).
    pub deadline: Option<Instant>,
    /// Every model call is given up when it is raised (Ctrl-C, SIGTERM).
    stop: Option<Stop>,
    /// Who is told of each model call as it starts and ends.
    progress: Arc<dyn Progress>,
}

impl Recording {
    /// Records into `out/transcript.jsonl` when `out` is given.
    ///
    /// # Errors
    /// When the transcript file cannot be opened.
    pub fn new(out: Option<&Path>) -> anyhow::Result<Self> {
        let transcript = out
            .map(|dir| {
                std::fs::create_dir_all(dir)?;
                TranscriptWriter::append(dir.join("transcript.jsonl")).map_err(anyhow::Error::from)
            })
            .transpose()
            .context("cannot open the transcript")?;
        Ok(Self {
            transcript,
            usage: UsageTotals::new(),
            deadline: None,
            stop: None,
            progress: Arc::new(NoProgress),
        })
    }

    /// The same recording, with every model call given up when `stop` is raised.
    #[must_use]
    pub fn with_stop(mut self, stop: Stop) -> Self {
        self.stop = Some(stop);
        self
    }

    /// The same recording, with no model call going on past `deadline`.
    #[must_use]
    pub fn with_deadline(mut self, deadline: Instant) -> Self {
        self.deadline = Some(deadline);
        self
    }

    /// Reports every model call to `progress` as well.
    #[must_use]
    pub fn reporting_to(self, progress: Arc<dyn Progress>) -> Self {
        Self { progress, ..self }
    }

    fn connect(
        &self,
        config: &ModelConfig,
        layer: &str,
    ) -> anyhow::Result<ReportedModel<Recorded<Box<dyn ChatModel>>>> {
        let model = config
            .connect_until(self.deadline, self.stop.as_ref())
            .with_context(|| format!("cannot start the {layer} model"))?;
        Ok(ReportedModel::new(
            Recorded::new(model, layer, self.transcript.clone(), self.usage.clone()),
            layer,
            Arc::clone(&self.progress),
        ))
    }
}

/// The answer budget of a local planner model, in tokens: about 30 steps of a plan.
const LOCAL_PLAN_TOKENS: u32 = 2048;

impl ModelSetup {
    /// The interaction model, recorded.
    ///
    /// # Errors
    /// When it cannot be started (missing key variable, missing model file).
    pub fn interaction(&self, recording: &Recording) -> anyhow::Result<Box<dyn ChatModel>> {
        Ok(Box::new(
            recording.connect(&self.interaction, "interaction")?,
        ))
    }

    /// The cognitive layer over the planner model, recorded.
    ///
    /// # Errors
    /// As [`ModelSetup::interaction`].
    pub fn planner(&self, recording: &Recording) -> anyhow::Result<Box<dyn TaskPlanner>> {
        let model = recording.connect(&self.planner, "planner")?;
        let config = PlannerConfig {
            // A local model's default answer (256 tokens) suits one tool call, not a plan of
            // dozens of steps; an endpoint keeps its own limit (a reasoning model's thinking
            // counts against it).
            max_tokens: matches!(self.planner, ModelConfig::Local(_)).then_some(LOCAL_PLAN_TOKENS),
            ..PlannerConfig::default()
        };
        Ok(Box::new(Planner::new(model, config)))
    }

    /// Whether the planner layer is the in-process local model.
    pub fn planner_is_local(&self) -> bool {
        matches!(self.planner, ModelConfig::Local(_))
    }

    /// Who answers the goal translation's small questions: the planner's model. The local model
    /// compares the options' calibrated likelihoods (its greedy answers do not discriminate); an
    /// endpoint answers under a JSON schema listing the options, recorded like every call.
    ///
    /// # Errors
    /// As [`ModelSetup::interaction`].
    pub fn answerer(&self, recording: &Recording) -> anyhow::Result<Box<dyn QuestionAnswerer>> {
        Ok(match &self.planner {
            ModelConfig::Local(local) => Box::new(LikelihoodAnswerer::new(
                LocalModel::load(local.clone())
                    .context("cannot start the planner model")?
                    .with_stop(recording.stop.clone()),
            )),
            endpoint => Box::new(ChatAnswerer::new(recording.connect(endpoint, "planner")?)),
        })
    }

    /// The VLM, recorded; `None` means the simulator's stand-in.
    ///
    /// # Errors
    /// As [`ModelSetup::interaction`].
    pub fn vlm(&self, recording: &Recording) -> anyhow::Result<Option<Box<dyn Vlm + Send>>> {
        self.vlm
            .as_ref()
            .map(|(config, profile)| {
                let model = recording.connect(config, "vlm")?;
                Ok(Box::new(EndpointVlm::new(model, profile.clone())) as Box<dyn Vlm + Send>)
            })
            .transpose()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use graspgraph_providers::OpenAiClient;

    const README_CONFIG: &str = r#"
[interaction]
kind = "endpoint"
base_url = "https://api.openai.com/v1"
model = "gpt-4.1"
api_key_env = "OPENAI_API_KEY"

[planner]
kind = "local"
path = ".cache/models/gemma-3-270m-q4_k_m.gguf"

[vlm]
profile = "qwen2.5-vl"
[vlm.model]
kind = "endpoint"
base_url = "http://localhost:8000/v1"   # vLLM, Ollama, llama.cpp server ...
model = "Qwen/Qwen2.5-VL-7B-Instruct"
"#;

    /// The `--config` file, fuzzed (`graspgraph_fuzz`): it is read or refused, never a panic;
    /// an endpoint's limits are accepted only when a client can be built with them (finite,
    /// positive, bounded durations), a refusal names the field, and an accepted endpoint writes
    /// out and reads back as itself. `./dev fuzz` runs it a million times.
    #[test]
    fn fuzz_config_toml() {
        use graspgraph_fuzz::{Target, text};
        let limits = r#"
[interaction]
kind = "endpoint"
base_url = "http://127.0.0.1:8080/v1"
model = "m"
timeout_secs = 120.0
connect_timeout_secs = 10
first_byte_timeout_secs = 1e-3
call_deadline_secs = 86400
max_answer_bytes = 8388608
max_retries = 20
initial_backoff_secs = 0.5
max_backoff_secs = 30.0

[planner]
kind = "local"
path = "/models/x.gguf"
context_tokens = 4096
threads = 2
seed = 7
max_tokens = 2048

[route]
planner = "symbolic"
executor = "code"
"#;
        let fields = [
            "timeout_secs",
            "connect_timeout_secs",
            "first_byte_timeout_secs",
            "call_deadline_secs",
            "max_answer_bytes",
            "max_retries",
            "initial_backoff_secs",
            "max_backoff_secs",
        ];
        Target::new("config_toml", env!("CARGO_MANIFEST_DIR"))
            .seeds([README_CONFIG, limits])
            .words(
                fields.iter().map(|f| format!("{f} = ")).chain(
                    [
                        "nan",
                        "inf",
                        "-inf",
                        "1e20",
                        "[vlm]\n",
                        "kind = \"endpoint\"\n",
                        "profile = \"qwen3-vl\"\n",
                    ]
                    .map(str::to_owned),
                ),
            )
            .cases(1000)
            .run(|input| {
                let Ok(file) = parse_config(&text(input)) else {
                    return;
                };
                let models = [file.interaction, file.planner, file.vlm.map(|v| v.model)];
                for model in models.into_iter().flatten() {
                    let ModelConfig::Endpoint(endpoint) = &model else {
                        continue;
                    };
                    match endpoint.validate() {
                        Ok(()) => {
                            let client = OpenAiClient::with_env(endpoint.clone(), |_| {
                                Some("fuzz-key-0123456789".into())
                            });
                            assert!(client.is_ok(), "{client:?}");
                            let written =
                                toml::to_string(&model).expect("a valid config writes out");
                            assert_eq!(
                                toml::from_str::<ModelConfig>(&written).ok().as_ref(),
                                Some(&model)
                            );
                        }
                        Err(error) => {
                            let message = error.to_string();
                            assert!(fields.iter().any(|f| message.contains(f)), "{message}");
                        }
                    }
                }
            });
    }
}
