//! The error every provider returns.
//!
//! Messages name the URL, the model and the environment variable that should hold a key, never
//! the key itself, and say what to do instead.

/// What went wrong talking to a model.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ProviderError {
    /// The environment variable named in the configuration for the API key is not set.
    #[error(
        "the API key for {url} is read from the environment variable {env_var}, which is not set or not unicode: export it, or configure another variable"
    )]
    MissingApiKey {
        /// The variable's name.
        env_var: String,
        /// The endpoint's base URL.
        url: String,
    },
    /// The server refused the credentials (HTTP 401 or 403).
    #[error(
        "{url} refused the credentials for model {model} (HTTP {status}): check the API key in {key_hint} and that it may use this model; server said: {body}"
    )]
    Unauthorized {
        /// The request URL.
        url: String,
        /// The model asked for.
        model: String,
        /// 401 or 403.
        status: u16,
        /// Where the key came from (an environment variable's name, or "no key configured").
        key_hint: String,
        /// The server's answer, shortened.
        body: String,
    },
    /// The endpoint or the model does not exist (HTTP 404, or the server says the model is unknown).
    #[error(
        "{url} does not know model {model} or the endpoint does not exist (HTTP {status}): check the base URL (it should end before /chat/completions, e.g. https://api.openai.com/v1) and the model name; server said: {body}"
    )]
    NotFound {
        /// The request URL.
        url: String,
        /// The model asked for.
        model: String,
        /// The HTTP status.
        status: u16,
        /// The server's answer, shortened.
        body: String,
    },
    /// Any other HTTP error status, after the retries allowed for it.
    #[error("{url} answered HTTP {status} for model {model} after {attempts} attempt(s): {body}")]
    Http {
        /// The request URL.
        url: String,
        /// The model asked for.
        model: String,
        /// The last HTTP status.
        status: u16,
        /// How many attempts were made.
        attempts: u32,
        /// The server's answer, shortened.
        body: String,
    },
    /// No answer within the timeout, after the retries allowed.
    #[error(
        "{url} gave no answer for model {model} within timeout_secs = {timeout_secs} s ({attempts} attempt(s))"
    )]
    Timeout {
        /// The request URL.
        url: String,
        /// The model asked for.
        model: String,
        /// The per-attempt timeout in seconds.
        timeout_secs: f64,
        /// How many attempts were made.
        attempts: u32,
    },
    /// A limit of the configuration or the run stopped the call: connecting or the first byte
    /// took too long, the call's or the run's deadline passed, or the server asked to wait
    /// longer than allowed.
    #[error(
        "{url} (model {model}): {what}; stopped by {limit} = {limit_secs:.1} s after {elapsed_secs:.1} s and {attempts} attempt(s)"
    )]
    Deadline {
        /// The request URL.
        url: String,
        /// The model asked for.
        model: String,
        /// What happened.
        what: String,
        /// The limit: its configuration field, or the run's `--max-wall-s`.
        limit: String,
        /// The limit's value in seconds.
        limit_secs: f64,
        /// Seconds the call ran.
        elapsed_secs: f64,
        /// How many attempts were made.
        attempts: u32,
    },
    /// The run was interrupted (Ctrl-C or SIGTERM) while the call was in flight: it was given
    /// up without waiting for the answer.
    #[error(
        "the call to {model} was given up after {elapsed_secs:.1} s: the run was interrupted (Ctrl-C or SIGTERM)"
    )]
    Interrupted {
        /// The model and where it runs.
        model: String,
        /// Seconds the call ran.
        elapsed_secs: f64,
    },
    /// A configuration value is out of range.
    #[error("configuration of {url}, field `{field}`: {message}")]
    InvalidConfig {
        /// The endpoint's base URL.
        url: String,
        /// The field.
        field: String,
        /// What is wrong and what range it must lie in.
        message: String,
    },
    /// The connection failed (refused, DNS, TLS), after the retries allowed.
    #[error("cannot reach {url} for model {model} ({attempts} attempt(s)): {message}")]
    Connection {
        /// The request URL.
        url: String,
        /// The model asked for.
        model: String,
        /// How many attempts were made.
        attempts: u32,
        /// What the transport said.
        message: String,
    },
    /// The server answered 200 with a body that is not a chat completion.
    #[error("{url} answered model {model} with a body that is not a chat completion: {message}")]
    InvalidResponse {
        /// The request URL.
        url: String,
        /// The model asked for.
        model: String,
        /// What was wrong.
        message: String,
    },
    /// The local model file does not exist.
    #[error(
        "no local model file at {path}: run scripts/setup-local-model.sh, or set GRASPGRAPH_MODEL to a GGUF file"
    )]
    ModelFileMissing {
        /// The path looked at.
        path: String,
    },
    /// The in-process model failed (loading, tokenising, decoding, grammar).
    #[error("local model {model}: {message}")]
    Local {
        /// The model file's name.
        model: String,
        /// What failed.
        message: String,
    },
    /// The request asks for something this provider cannot do.
    #[error("{provider} cannot serve this request: {message}")]
    Unsupported {
        /// The provider's name.
        provider: String,
        /// What is not supported and what to do instead.
        message: String,
    },
    /// A replayed transcript does not match this run.
    #[error("replay of {path}, exchange {index}: {message}")]
    Replay {
        /// The transcript file.
        path: String,
        /// The exchange's index (0-based).
        index: usize,
        /// What diverged or ran out.
        message: String,
    },
    /// Reading or writing a transcript failed.
    #[error("transcript {path}: {source}")]
    Transcript {
        /// The transcript file.
        path: String,
        /// The I/O or JSON error.
        #[source]
        source: std::io::Error,
    },
}

impl ProviderError {
    /// Whether the run's own deadline (`--max-wall-s`) stopped the call: the run's budget is
    /// spent, the model did not fail.
    pub fn is_run_deadline(&self) -> bool {
        matches!(self, Self::Deadline { limit, .. } if limit == RUN_DEADLINE)
    }
}

impl ProviderError {
    /// Whether the run's stop request (Ctrl-C, SIGTERM) ended the call.
    pub fn is_interrupted(&self) -> bool {
        matches!(self, Self::Interrupted { .. })
    }
}

/// The name [`ProviderError::Deadline`] gives the run's deadline.
pub(crate) const RUN_DEADLINE: &str = "the run's --max-wall-s";
