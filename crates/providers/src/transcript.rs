//! Transcripts, replay and usage totals.
//!
//! [`Recorded`] wraps any [`ChatModel`] and appends every exchange to a `transcript.jsonl`
//! (one [`TranscriptEntry`] per line, one write call per line, flushed; several layers may share
//! one [`TranscriptWriter`]) and adds it to the [`UsageTotals`] of its layer. A last line cut off
//! by an interruption is reported, not fatal: [`read_transcript`] leaves it out and says so, and
//! [`TranscriptWriter::append`] drops it before appending (a resumed run's lines start clean). A line stores only the
//! messages its request adds to the layer's previous request (`reused_messages` counts the
//! leading messages taken from it), so a conversation's transcript grows linearly, not
//! quadratically; [`read_transcript`] puts whole requests back together. Every line passes the
//! secrets scrubber ([`crate::scrub_secrets`]). [`ReplayModel`] serves
//! a transcript's answers back in order for a deterministic re-run, and fails when this run's
//! request differs from the recorded one or the transcript runs out.
//!
//! Requests are stored as [`ChatRequest`]s (our types, images as base64): API keys are never part
//! of them, as they live only inside the HTTP client.

use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};

use graspgraph_files::{AppendFile, TornLine};

use crate::ChatModel;
use crate::chat::{ChatRequest, ChatResponse, Message, Usage};
use crate::error::ProviderError;

/// One model exchange as stored in `transcript.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TranscriptEntry {
    /// The layer that asked: `interaction`, `planner`, `vlm`, ...
    pub layer: String,
    /// The provider's name ([`ChatModel::name`]).
    pub provider: String,
    /// When the exchange started, seconds since the Unix epoch.
    pub started_unix_s: f64,
    /// Wall time of the exchange in seconds.
    pub latency_s: f64,
    /// Token counts (zero when it failed).
    pub usage: Usage,
    /// What was asked.
    pub request: ChatRequest,
    /// The answer, when there was one.
    pub response: Option<ChatResponse>,
    /// The error's message, when it failed.
    pub error: Option<String>,
    /// In the file: how many leading messages of `request` are those of the same layer's
    /// previous request, left out of this line. Zero in entries [`read_transcript`] returns.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub reused_messages: usize,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// The writer's file and each layer's last request messages, for the next line's delta.
#[derive(Debug)]
struct WriterState {
    file: AppendFile,
    last_messages: BTreeMap<String, Vec<Message>>,
}

/// An append-only `transcript.jsonl`, shareable between layers (clones write to the same file).
#[derive(Debug, Clone)]
pub struct TranscriptWriter {
    path: PathBuf,
    torn_tail: Option<TornLine>,
    state: Arc<Mutex<WriterState>>,
}

impl TranscriptWriter {
    /// Opens `path` for appending, creating it (not its folder) when missing. A last line an
    /// interruption cut off is dropped first (see [`TranscriptWriter::torn_tail`]).
    ///
    /// # Errors
    /// [`ProviderError::Transcript`] when the file cannot be opened.
    pub fn append(path: impl Into<PathBuf>) -> Result<Self, ProviderError> {
        let path = path.into();
        let (file, torn_tail) =
            AppendFile::open(&path).map_err(|source| ProviderError::Transcript {
                path: path.display().to_string(),
                source,
            })?;
        Ok(Self {
            path,
            torn_tail,
            state: Arc::new(Mutex::new(WriterState {
                file,
                last_messages: BTreeMap::new(),
            })),
        })
    }

    /// The file's last line as opened, when an interruption had cut it off (it was dropped).
    pub fn torn_tail(&self) -> Option<TornLine> {
        self.torn_tail
    }

    /// The file written to.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends one entry as a line and flushes it.
    ///
    /// # Errors
    /// [`ProviderError::Transcript`] when writing fails.
    pub fn write(&self, entry: &TranscriptEntry) -> Result<(), ProviderError> {
        let mut state = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        let messages = &entry.request.messages;
        let reused = state.last_messages.get(&entry.layer).map_or(0, |last| {
            last.iter()
                .zip(messages)
                .take_while(|(a, b)| a == b)
                .count()
        });
        let stored = TranscriptEntry {
            request: ChatRequest {
                messages: messages[reused..].to_vec(),
                ..entry.request.clone()
            },
            reused_messages: reused,
            ..entry.clone()
        };
        let mut line =
            serde_json::to_string(&stored).map_err(|error| ProviderError::Transcript {
                path: self.path.display().to_string(),
                source: error.into(),
            })?;
        line = crate::scrub_secrets(&line).into_owned();
        // One write call per line keeps lines whole even with several writers.
        state
            .file
            .append_line(&line)
            .map_err(|source| ProviderError::Transcript {
                path: self.path.display().to_string(),
                source,
            })?;
        state
            .last_messages
            .insert(entry.layer.clone(), messages.clone());
        Ok(())
    }
}

/// The most messages [`read_transcript`] copies from earlier lines to rebuild whole requests.
/// A run's transcript needs a few hundred thousand at most (150 turns of some hundred messages
/// per layer); a line may reuse every message before it, so a made-up file of a few megabytes
/// would otherwise rebuild to billions of messages (quadratic in its lines).
const MAX_REBUILT_MESSAGES: usize = 2_000_000;

/// A transcript as read back: its entries, and its last line if an interruption cut it off.
#[derive(Debug, Clone, PartialEq)]
pub struct Transcript {
    /// Every whole exchange, requests put back together.
    pub entries: Vec<TranscriptEntry>,
    /// The last line, left out: it was never completely written.
    pub torn_tail: Option<TornLine>,
}

/// Reads every entry of a transcript file; a last line cut off by an interruption is left out and
/// reported in [`Transcript::torn_tail`].
///
/// # Errors
/// [`ProviderError::Transcript`] naming the file (and line) that cannot be read or parsed.
pub fn read_transcript(path: &Path) -> Result<Transcript, ProviderError> {
    let transcript_error = |source: std::io::Error| ProviderError::Transcript {
        path: path.display().to_string(),
        source,
    };
    let lines = graspgraph_files::read_lines(path).map_err(transcript_error)?;
    let invalid = |line: usize, message: String| {
        transcript_error(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("line {line}: {message}"),
        ))
    };
    let mut entries = Vec::new();
    let mut last_messages: BTreeMap<String, Vec<Message>> = BTreeMap::new();
    let mut rebuilt = 0usize;
    for (line, text) in &lines.lines {
        let mut entry: TranscriptEntry =
            serde_json::from_str(text).map_err(|error| invalid(*line, error.to_string()))?;
        if entry.reused_messages > 0 {
            let previous = last_messages
                .get(&entry.layer)
                .map_or(&[][..], Vec::as_slice);
            let Some(reused) = previous.get(..entry.reused_messages) else {
                return Err(invalid(
                    *line,
                    format!(
                        "reuses {} messages of layer '{}', whose previous request had {}",
                        entry.reused_messages,
                        entry.layer,
                        previous.len()
                    ),
                ));
            };
            rebuilt += reused.len();
            if rebuilt > MAX_REBUILT_MESSAGES {
                return Err(invalid(
                    *line,
                    format!(
                        "its whole requests would hold more than {MAX_REBUILT_MESSAGES} messages; a run writes far fewer (is the file made up?)"
                    ),
                ));
            }
            let mut messages = reused.to_vec();
            messages.append(&mut entry.request.messages);
            entry.request.messages = messages;
            entry.reused_messages = 0;
        }
        last_messages.insert(entry.layer.clone(), entry.request.messages.clone());
        entries.push(entry);
    }
    Ok(Transcript {
        entries,
        torn_tail: lines.torn,
    })
}

/// Totals of one layer's exchanges.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct LayerUsage {
    /// Exchanges made (failed ones included).
    pub calls: u64,
    /// Exchanges that failed.
    pub errors: u64,
    /// Prompt tokens.
    pub prompt_tokens: u64,
    /// Completion tokens.
    pub completion_tokens: u64,
    /// Wall time spent waiting for the model, in seconds.
    pub seconds: f64,
}

/// Usage totals per layer, shared by clones (one per task, handed to every layer's model).
#[derive(Debug, Clone, Default)]
pub struct UsageTotals(Arc<Mutex<BTreeMap<String, LayerUsage>>>);

impl UsageTotals {
    /// Empty totals.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds one exchange of `layer`.
    pub fn add(&self, layer: &str, usage: Usage, seconds: f64, failed: bool) {
        let mut totals = self.0.lock().unwrap_or_else(PoisonError::into_inner);
        let layer = totals.entry(layer.to_owned()).or_default();
        layer.calls += 1;
        layer.errors += u64::from(failed);
        layer.prompt_tokens += usage.prompt_tokens;
        layer.completion_tokens += usage.completion_tokens;
        layer.seconds += seconds;
    }

    /// The totals so far, by layer name.
    pub fn snapshot(&self) -> BTreeMap<String, LayerUsage> {
        self.0
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
    }
}

/// A model whose exchanges are written to a transcript and totalled per layer.
#[derive(Debug)]
pub struct Recorded<M> {
    inner: M,
    layer: String,
    transcript: Option<TranscriptWriter>,
    usage: UsageTotals,
}

impl<M: ChatModel> Recorded<M> {
    /// Wraps `inner` as layer `layer`; `transcript` None totals usage without writing a file.
    pub fn new(
        inner: M,
        layer: impl Into<String>,
        transcript: Option<TranscriptWriter>,
        usage: UsageTotals,
    ) -> Self {
        Self {
            inner,
            layer: layer.into(),
            transcript,
            usage,
        }
    }

    /// The wrapped model.
    pub fn inner(&self) -> &M {
        &self.inner
    }
}

impl<M: ChatModel> ChatModel for Recorded<M> {
    /// Completes through the wrapped model; a failed transcript write is returned as the error
    /// (a run whose transcript is incomplete cannot be replayed).
    fn complete(&mut self, request: &ChatRequest) -> Result<ChatResponse, ProviderError> {
        let started_unix_s = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0.0, |since| since.as_secs_f64());
        let started = Instant::now();
        let result = self.inner.complete(request);
        let latency_s = started.elapsed().as_secs_f64();
        let usage = result
            .as_ref()
            .map_or_else(|_| Usage::default(), |r| r.usage);
        self.usage
            .add(&self.layer, usage, latency_s, result.is_err());
        if let Some(transcript) = &self.transcript {
            transcript.write(&TranscriptEntry {
                layer: self.layer.clone(),
                provider: self.inner.name(),
                started_unix_s,
                latency_s,
                usage,
                request: request.clone(),
                response: result.as_ref().ok().cloned(),
                error: result.as_ref().err().map(ToString::to_string),
                reused_messages: 0,
            })?;
        }
        result
    }

    fn name(&self) -> String {
        self.inner.name()
    }
}

/// Serves a transcript's answers back in order.
#[derive(Debug)]
pub struct ReplayModel {
    path: String,
    entries: VecDeque<TranscriptEntry>,
    next_index: usize,
}

impl ReplayModel {
    /// Replays the exchanges of `layer` in the transcript at `path` (all layers when None).
    ///
    /// # Errors
    /// [`ProviderError::Transcript`] when the file cannot be read.
    pub fn open(path: &Path, layer: Option<&str>) -> Result<Self, ProviderError> {
        let entries = read_transcript(path)?
            .entries
            .into_iter()
            .filter(|entry| layer.is_none_or(|layer| entry.layer == layer))
            .collect();
        Ok(Self::from_entries(path.display().to_string(), entries))
    }

    /// Replays these entries; `source` names them in errors.
    pub fn from_entries(source: impl Into<String>, entries: Vec<TranscriptEntry>) -> Self {
        Self {
            path: source.into(),
            entries: entries.into(),
            next_index: 0,
        }
    }

    /// Exchanges not yet replayed.
    pub fn remaining(&self) -> usize {
        self.entries.len()
    }
}

/// Where two requests first differ, in words.
fn first_difference(recorded: &ChatRequest, now: &ChatRequest) -> String {
    if let Some(index) = recorded
        .messages
        .iter()
        .zip(&now.messages)
        .position(|(a, b)| a != b)
    {
        return format!(
            "message {index} differs: recorded {:?}, now {:?}",
            crate::wire::clip(&recorded.messages[index].text_content()),
            crate::wire::clip(&now.messages[index].text_content())
        );
    }
    if recorded.messages.len() != now.messages.len() {
        return format!(
            "recorded {} messages, now {}",
            recorded.messages.len(),
            now.messages.len()
        );
    }
    if recorded.tools != now.tools {
        return "the tools offered differ".to_owned();
    }
    "the settings differ (tool_choice, response_format, temperature or max_tokens)".to_owned()
}

impl ChatModel for ReplayModel {
    fn complete(&mut self, request: &ChatRequest) -> Result<ChatResponse, ProviderError> {
        let index = self.next_index;
        let replay_error = |message: String| ProviderError::Replay {
            path: self.path.clone(),
            index,
            message,
        };
        let entry = self.entries.pop_front().ok_or_else(|| {
            replay_error(
                "the transcript has no more exchanges: this run asks more than the recorded one"
                    .to_owned(),
            )
        })?;
        self.next_index += 1;
        if entry.request != *request {
            return Err(replay_error(format!(
                "this run's request diverges from the recorded one: {}",
                first_difference(&entry.request, request)
            )));
        }
        match (entry.response, entry.error) {
            (Some(response), _) => Ok(response),
            (None, error) => Err(replay_error(format!(
                "the recorded exchange failed: {}",
                error.unwrap_or_else(|| "no response and no error recorded".to_owned())
            ))),
        }
    }

    fn name(&self) -> String {
        format!("replay of {}", self.path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::chat::Message;

    /// Answers every request with its last message's text reversed.
    struct Echo;

    impl ChatModel for Echo {
        fn complete(&mut self, request: &ChatRequest) -> Result<ChatResponse, ProviderError> {
            let last = request
                .messages
                .last()
                .map(Message::text_content)
                .unwrap_or_default();
            Ok(ChatResponse {
                message: Message::assistant(last.chars().rev().collect::<String>()),
                usage: Usage {
                    prompt_tokens: 10,
                    completion_tokens: 3,
                },
                latency_s: 0.0,
                model: "echo".into(),
            })
        }

        fn name(&self) -> String {
            "echo".into()
        }
    }

    /// A fresh folder under the system's temporary folder, removed when dropped.
    struct TempFolder(std::path::PathBuf);

    impl TempFolder {
        fn new(name: &str) -> Self {
            let path = std::env::temp_dir().join(format!(
                "graspgraph-providers-{name}-{}",
                std::process::id()
            ));
            // A leftover from an earlier run of this process id would hold stale lines.
            let _ = std::fs::remove_dir_all(&path);
            std::fs::create_dir_all(&path).expect("the temporary folder is writable");
            Self(path)
        }
    }

    impl Drop for TempFolder {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    fn ask(text: &str) -> ChatRequest {
        ChatRequest::new(vec![Message::user(text)])
    }

    #[test]
    fn recorded_exchanges_replay_in_order_per_layer() {
        let folder = TempFolder::new("replay");
        let path = folder.0.join("transcript.jsonl");
        let writer = TranscriptWriter::append(&path).expect("creates");
        let usage = UsageTotals::new();
        let mut planner = Recorded::new(Echo, "planner", Some(writer.clone()), usage.clone());
        let mut interaction = Recorded::new(Echo, "interaction", Some(writer), usage.clone());
        planner.complete(&ask("abc")).expect("echo answers");
        interaction.complete(&ask("xyz")).expect("echo answers");
        planner.complete(&ask("def")).expect("echo answers");

        let totals = usage.snapshot();
        assert_eq!(totals["planner"].calls, 2);
        assert_eq!(totals["planner"].prompt_tokens, 20);
        assert_eq!(totals["interaction"].completion_tokens, 3);

        let mut replay = ReplayModel::open(&path, Some("planner")).expect("reads");
        assert_eq!(replay.remaining(), 2);
        let first = replay.complete(&ask("abc")).expect("recorded");
        assert_eq!(first.message.text_content(), "cba");
        let diverged = replay.complete(&ask("zzz")).expect_err("differs");
        assert!(diverged.to_string().contains("diverges"), "{diverged}");
        let exhausted = replay.complete(&ask("def")).expect_err("ran out");
        assert!(
            exhausted.to_string().contains("no more exchanges"),
            "{exhausted}"
        );
    }

    /// A transcript in a fresh folder, written by an echoing interaction model and planner.
    fn two_layers(
        tag: &str,
    ) -> (
        TempFolder,
        std::path::PathBuf,
        Recorded<Echo>,
        Recorded<Echo>,
    ) {
        let folder = TempFolder::new(tag);
        let path = folder.0.join("transcript.jsonl");
        let writer = TranscriptWriter::append(&path).expect("creates");
        let interaction = Recorded::new(
            Echo,
            "interaction",
            Some(writer.clone()),
            UsageTotals::new(),
        );
        let planner = Recorded::new(Echo, "planner", Some(writer), UsageTotals::new());
        (folder, path, interaction, planner)
    }

    /// Regression: each line stored the whole conversation again, so a run with 2 MB answers
    /// wrote 5.8 GB of transcript in 73 turns.
    #[test]
    fn a_conversation_is_stored_once_and_read_back_whole() {
        let (_folder, path, mut model, mut other) = two_layers("delta");
        let big = "x".repeat(10_000);
        let mut messages = vec![Message::system("be brief")];
        let mut asked = Vec::new();
        for turn in 0..30 {
            messages.push(Message::user(format!("{turn} {big}")));
            let request = ChatRequest::new(messages.clone());
            let answer = model.complete(&request).expect("echo answers");
            other.complete(&ask("plan")).expect("echo answers");
            asked.push(request);
            messages.push(answer.message);
        }
        let bytes = std::fs::metadata(&path).expect("written").len();
        // Each turn adds a question and an answer of 10 kB: about 20 kB a turn, 600 kB in all
        // (the whole history every time would be 9 MB).
        assert!(bytes < 1_000_000, "{bytes} bytes");
        let entries = read_transcript(&path).expect("reads").entries;
        let read: Vec<&ChatRequest> = entries
            .iter()
            .filter(|e| e.layer == "interaction")
            .map(|e| &e.request)
            .collect();
        assert_eq!(read.len(), asked.len());
        for (read, asked) in read.iter().zip(&asked) {
            assert_eq!(*read, asked);
        }
        assert!(entries.iter().all(|e| e.reused_messages == 0));
        let mut replay = ReplayModel::open(&path, Some("interaction")).expect("reads");
        for request in &asked {
            replay.complete(request).expect("replays whole requests");
        }
    }

    #[test]
    fn transcript_lines_are_whole_json_objects() {
        let folder = TempFolder::new("lines");
        let path = folder.0.join("transcript.jsonl");
        let writer = TranscriptWriter::append(&path).expect("creates");
        let mut model = Recorded::new(Echo, "vlm", Some(writer), UsageTotals::new());
        model.complete(&ask("one")).expect("echo answers");
        model.complete(&ask("two")).expect("echo answers");
        let text = std::fs::read_to_string(&path).expect("written");
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 2);
        let entry: TranscriptEntry = serde_json::from_str(lines[1]).expect("a whole entry");
        assert_eq!(entry.layer, "vlm");
        assert_eq!(entry.request.messages[0].text_content(), "two");
    }

    /// Regression: a transcript whose last line a kill or a full disk cut off could not be read
    /// back, and a resumed run appended its lines after the torn one.
    #[test]
    fn a_torn_last_line_is_reported_on_reading_and_dropped_before_appending() {
        let folder = TempFolder::new("torn");
        let path = folder.0.join("transcript.jsonl");
        let writer = TranscriptWriter::append(&path).expect("creates");
        let mut model = Recorded::new(Echo, "vlm", Some(writer), UsageTotals::new());
        model.complete(&ask("one")).expect("echo answers");
        drop(model);
        let mut text = std::fs::read_to_string(&path).expect("written");
        text.push_str("{\"layer\": \"vl");
        std::fs::write(&path, &text).expect("write");
        let read = read_transcript(&path).expect("a torn tail is not fatal");
        assert_eq!(read.entries.len(), 1);
        assert_eq!(read.torn_tail.map(|t| t.line), Some(2));
        let writer = TranscriptWriter::append(&path).expect("opens");
        assert_eq!(writer.torn_tail().map(|t| t.line), Some(2));
        let mut model = Recorded::new(Echo, "vlm", Some(writer), UsageTotals::new());
        model.complete(&ask("two")).expect("echo answers");
        let read = read_transcript(&path).expect("reads");
        assert_eq!(read.torn_tail, None);
        assert_eq!(read.entries.len(), 2);
        assert_eq!(read.entries[1].request.messages[0].text_content(), "two");
    }

    /// Regression: each line may reuse all the messages of the line before, and reading puts
    /// whole requests back together: 20,000 lines of one new message each (4 MB) rebuilt to 200
    /// million messages, tens of gigabytes. Reading stops at a bound far above any run's, naming
    /// the line.
    #[test]
    fn a_transcript_reusing_ever_more_messages_is_refused_past_a_bound() {
        let folder = TempFolder::new("reuse");
        let path = folder.0.join("transcript.jsonl");
        let line = |reused: usize| {
            let entry = TranscriptEntry {
                layer: "interaction".into(),
                provider: "p".into(),
                started_unix_s: 0.0,
                latency_s: 0.0,
                usage: Usage::default(),
                request: ask("one more"),
                response: None,
                error: Some("e".into()),
                reused_messages: reused,
            };
            serde_json::to_string(&entry).expect("serialises") + "\n"
        };
        let text: String = (0..20_000).map(line).collect();
        std::fs::write(&path, text).expect("written");
        let error = read_transcript(&path).expect_err("refused");
        assert!(
            error.to_string().contains("more than 2000000 messages"),
            "{error}"
        );
        assert!(error.to_string().contains("line 2001:"), "{error}");
    }

    /// A transcript file as a run writes it, fuzzed (`graspgraph_fuzz`): reading ends in
    /// whole entries (none reusing messages) or an error naming the line; what was read
    /// replays. `./dev fuzz` runs it a million times.
    #[test]
    fn fuzz_transcript_lines() {
        use graspgraph_fuzz::Target;
        let (folder, path, mut model, mut planner) = two_layers("fuzz-seed");
        let mut messages = vec![Message::system("be brief")];
        for turn in 0..4 {
            messages.push(Message::user(format!("turn {turn}")));
            let answer = model
                .complete(&ChatRequest::new(messages.clone()))
                .expect("echo answers");
            planner.complete(&ask("plan")).expect("echo answers");
            messages.push(answer.message);
        }
        let seed = std::fs::read_to_string(&path).expect("written");
        // Written in memory where the system has a tmpfs: one file per input.
        let scratch = if std::path::Path::new("/dev/shm").is_dir() {
            std::path::PathBuf::from(format!(
                "/dev/shm/graspgraph-transcript-fuzz-{}",
                std::process::id()
            ))
        } else {
            folder.0.join("fuzzed.jsonl")
        };
        Target::new("transcript_lines", env!("CARGO_MANIFEST_DIR"))
            .seeds([seed])
            .words([
                "\"reused_messages\": ",
                "\"layer\": \"interaction\"",
                "\"messages\": []",
                "\"response\": null",
            ])
            .cases(400)
            .run(|input| {
                std::fs::write(&scratch, input).expect("the scratch file is writable");
                match read_transcript(&scratch) {
                    Ok(Transcript { entries, .. }) => {
                        assert!(entries.iter().all(|e| e.reused_messages == 0));
                        let mut replay = ReplayModel::from_entries("fuzzed", entries.clone());
                        for entry in &entries {
                            let replayed = replay.complete(&entry.request);
                            assert_eq!(replayed.is_ok(), entry.response.is_some(), "{replayed:?}");
                        }
                    }
                    Err(error) => assert!(
                        error.to_string().contains("graspgraph-transcript-fuzz")
                            || error.to_string().contains("fuzzed.jsonl"),
                        "{error}"
                    ),
                }
            });
        let _ = std::fs::remove_file(&scratch);
    }
}
