//! Mutation fuzzing on stable Rust for every parser of outside text.
//!
//! A [`Target`] is one parser: a name, the crate it lives in, valid seed inputs (real answers,
//! files, bodies) and a closure that parses one input and checks what must hold of the result.
//! [`Target::run`] first replays every input saved in the target's regression folder
//! (`crates/<crate>/tests/fuzz-regressions/<target>/`), then feeds it seeded inputs drawn by
//! proptest's runner:
//! - **mutated seeds**: bit flips, byte changes, deletions, truncations, insertions of extreme
//!   numbers (`NaN`, `1e309`, `-0`, 2^64), huge strings, deep nesting, control characters,
//!   invalid UTF-8 and the target's own words, numbers replaced, spans and whole lines repeated
//!   (duplicate keys; many entries from a few, which exposes quadratic work), splices of seeds;
//! - **generated inputs**: random bytes, soups of tokens, and structured inputs a target adds
//!   ([`Target::generate`], e.g. valid documents for a round trip).
//!
//! Every input is bounded in size ([`Target::max_len`]), so a parser that is linear in its
//! input cannot take long on any of them and no timer is asserted. A panic in the parser (an
//! `assert!` of a property included) is caught, the input shrunk to a small one that still
//! fails, saved to the regression folder and reported; the test then fails, and from then on
//! every `cargo test` replays the saved input.
//!
//! The same targets are the soak: `./dev fuzz` runs them with `GRASPGRAPH_FUZZ_CASES` inputs
//! each (10^6 by default), a seed (`GRASPGRAPH_FUZZ_SEED`) and a watchdog
//! (`GRASPGRAPH_FUZZ_HANG_SECS`, in the parsing thread's CPU time on Linux) that saves an input
//! taking longer than that as a regression and stops the process, and each target prints one
//! line with its figures:
//! `fuzz: <crate>::<target>: <n> inputs in <s> s (<rate>/s) ...`.
//!
//! ```
//! use graspgraph_fuzz::Target;
//!
//! Target::new("whole_number", env!("CARGO_MANIFEST_DIR"))
//!     .seeds(["12", "-3", "65535"])
//!     .cases(64)
//!     .run(|input| {
//!         // Ends in a value or an error, never a panic; a value writes out and reads back.
//!         if let Ok(number) = graspgraph_fuzz::text(input).trim().parse::<u16>() {
//!             assert_eq!(number.to_string().parse::<u16>(), Ok(number));
//!         }
//!     });
//! ```

use std::borrow::Cow;
use std::cell::{Cell, RefCell};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use proptest::prelude::*;
use proptest::strategy::BoxedStrategy;
use proptest::test_runner::{Config, RngAlgorithm, TestError, TestRng, TestRunner};

/// Inputs per target when `GRASPGRAPH_FUZZ_CASES` says how many (the soak).
pub const CASES_ENV: &str = "GRASPGRAPH_FUZZ_CASES";
/// The soak's seed (an integer); every target derives its own stream from it and its name.
pub const SEED_ENV: &str = "GRASPGRAPH_FUZZ_SEED";
/// Seconds one input may take before the soak's watchdog saves it as a hang and stops.
pub const HANG_ENV: &str = "GRASPGRAPH_FUZZ_HANG_SECS";

/// The byte that separates the parts of a multi-part input ([`join`], [`split`]).
pub const SEPARATOR: u8 = 0x1e;

/// Inputs are drawn in chunks, each from its own seeded runner, so that the soak goes on after a
/// failure and reports every one it finds.
const CHUNK: u64 = 50_000;
/// The soak stops a target after this many failures.
const MAX_FAILURES: usize = 10;

/// One parser of outside text, with its seeds, as a fuzz target.
pub struct Target {
    name: &'static str,
    crate_name: String,
    regressions: PathBuf,
    seeds: Vec<Vec<u8>>,
    words: Vec<Vec<u8>>,
    generators: Vec<BoxedStrategy<Vec<u8>>>,
    cases: u64,
    max_len: usize,
}

impl Target {
    /// A target named `name` (its regression folder's name) of the crate at `manifest_dir`
    /// (`env!("CARGO_MANIFEST_DIR")`): 512 inputs in `cargo test`, inputs up to 64 KiB.
    pub fn new(name: &'static str, manifest_dir: &str) -> Self {
        let manifest_dir = Path::new(manifest_dir);
        Self {
            name,
            crate_name: manifest_dir
                .file_name()
                .map_or_else(String::new, |n| n.to_string_lossy().into_owned()),
            regressions: manifest_dir
                .join("tests")
                .join("fuzz-regressions")
                .join(name),
            seeds: Vec::new(),
            words: Vec::new(),
            generators: Vec::new(),
            cases: 512,
            max_len: 64 * 1024,
        }
    }

    /// Adds valid inputs to mutate.
    #[must_use]
    pub fn seeds<T: AsRef<[u8]>>(mut self, seeds: impl IntoIterator<Item = T>) -> Self {
        self.seeds
            .extend(seeds.into_iter().map(|s| s.as_ref().to_vec()));
        self
    }

    /// Adds words of the format (keys, names, keywords) that mutations insert and token soups
    /// are made of, beside the built-in tokens.
    #[must_use]
    pub fn words<T: AsRef<[u8]>>(mut self, words: impl IntoIterator<Item = T>) -> Self {
        self.words
            .extend(words.into_iter().map(|s| s.as_ref().to_vec()));
        self
    }

    /// Adds a generator of structured inputs (valid documents, for a round trip).
    #[must_use]
    pub fn generate(mut self, strategy: impl Strategy<Value = Vec<u8>> + 'static) -> Self {
        self.generators.push(strategy.boxed());
        self
    }

    /// Inputs per `cargo test` run (the soak sets its own count).
    #[must_use]
    pub fn cases(mut self, cases: u64) -> Self {
        self.cases = cases;
        self
    }

    /// The longest input, in bytes; longer ones are cut.
    #[must_use]
    pub fn max_len(mut self, max_len: usize) -> Self {
        self.max_len = max_len;
        self
    }

    /// Replays the saved regressions, then runs the target on generated and mutated inputs.
    ///
    /// # Panics
    /// When `parse` panics on a saved regression or on a new input (the new input is saved to
    /// the regression folder first), so that the test fails naming the files.
    pub fn run(self, parse: impl Fn(&[u8])) {
        let replayed = self.replay(&parse);
        let settings = Settings::from_env();
        let cases = settings.cases.unwrap_or(self.cases);
        let strategy = self.strategy();
        let watchdog = settings.hang_secs.map(|secs| {
            Watchdog::start(
                Duration::from_secs_f64(secs),
                self.regressions.clone(),
                self.label(),
            )
        });
        let started = Instant::now();
        let mut slowest = (Duration::ZERO, 0usize);
        let mut largest = 0usize;
        let mut failures = Vec::new();
        let mut done = 0u64;
        let mut chunk = 0u64;
        while done < cases && failures.len() < MAX_FAILURES {
            let count = CHUNK.min(cases - done);
            let config = Config {
                cases: u32::try_from(count).unwrap_or(u32::MAX),
                failure_persistence: None,
                max_shrink_iters: 4096,
                max_shrink_time: 60_000,
                ..Config::default()
            };
            let rng = TestRng::from_seed(
                RngAlgorithm::ChaCha,
                &seed_bytes(settings.seed, self.name, chunk),
            );
            let mut runner = TestRunner::new_with_rng(config, rng);
            let timings = Mutex::new((slowest, largest));
            let result = quietly(|| {
                runner.run(&strategy, |input| {
                    let began = Instant::now();
                    match &watchdog {
                        Some(watchdog) => watchdog.watch(input.clone(), || parse(&input)),
                        None => parse(&input),
                    }
                    let took = began.elapsed();
                    if let Ok(mut timings) = timings.lock() {
                        if took > timings.0.0 {
                            timings.0 = (took, input.len());
                        }
                        timings.1 = timings.1.max(input.len());
                    }
                    Ok(())
                })
            });
            (slowest, largest) = timings.into_inner().unwrap_or((slowest, largest));
            match result {
                (Ok(()), _) => {}
                (Err(TestError::Fail(reason, input)), location) => {
                    let path = self.save(&input, "");
                    failures.push(format!(
                        "{}: {} (input of {} bytes saved as {})",
                        location.unwrap_or_else(|| "a panic".to_owned()),
                        clip(&reason.to_string()),
                        input.len(),
                        path.display()
                    ));
                }
                (Err(TestError::Abort(reason)), _) => {
                    panic!("fuzz target {}: {reason}", self.label())
                }
            }
            done += count;
            chunk += 1;
        }
        if let Some(watchdog) = watchdog {
            watchdog.stop();
        }
        let secs = started.elapsed().as_secs_f64();
        eprintln!(
            "fuzz: {}: {done} inputs in {secs:.1} s ({:.0}/s); {replayed} regression file(s) replayed; slowest input {:.1} ms ({} bytes); largest {} bytes; seed {}; {} failure(s)",
            self.label(),
            done as f64 / secs.max(1e-9),
            slowest.0.as_secs_f64() * 1e3,
            slowest.1,
            largest,
            settings.seed,
            failures.len(),
        );
        assert!(
            failures.is_empty(),
            "fuzz target {} failed on {} input(s); each is saved and every `cargo test` replays it from now on (fix the parser, keep the file):\n{}",
            self.label(),
            failures.len(),
            failures.join("\n")
        );
    }

    fn label(&self) -> String {
        format!("{}::{}", self.crate_name, self.name)
    }

    /// Runs `parse` on every saved regression input; returns how many there were.
    fn replay(&self, parse: &impl Fn(&[u8])) -> usize {
        let mut files: Vec<PathBuf> = std::fs::read_dir(&self.regressions)
            .map(|entries| {
                entries
                    .filter_map(Result::ok)
                    .map(|entry| entry.path())
                    .filter(|path| path.is_file())
                    .collect()
            })
            .unwrap_or_default();
        files.sort();
        let failed: Vec<String> = files
            .iter()
            .filter_map(|path| {
                let input = match std::fs::read(path) {
                    Ok(input) => input,
                    Err(error) => return Some(format!("{}: unreadable ({error})", path.display())),
                };
                let (result, location) = quietly(|| {
                    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| parse(&input)))
                });
                result.err().map(|panic| {
                    format!(
                        "{}: {}: {}",
                        path.display(),
                        location.unwrap_or_default(),
                        clip(&panic_message(&*panic))
                    )
                })
            })
            .collect();
        assert!(
            failed.is_empty(),
            "fuzz target {}: saved regression input(s) fail again:\n{}",
            self.label(),
            failed.join("\n")
        );
        files.len()
    }

    /// Saves `input` in the regression folder under its hash; returns the path.
    fn save(&self, input: &[u8], prefix: &str) -> PathBuf {
        save_regression(&self.regressions, input, prefix)
    }

    fn strategy(&self) -> BoxedStrategy<Vec<u8>> {
        let tokens: Arc<Vec<Vec<u8>>> = Arc::new(
            builtin_tokens()
                .into_iter()
                .chain(self.words.iter().cloned())
                .collect(),
        );
        let seeds = Arc::new(self.seeds.clone());
        let max_len = self.max_len;
        let mut branches: Vec<(u32, BoxedStrategy<Vec<u8>>)> = Vec::new();
        if !seeds.is_empty() {
            let (tokens, seeds_for_map) = (Arc::clone(&tokens), Arc::clone(&seeds));
            branches.push((
                12,
                (0..seeds.len(), proptest::collection::vec(edit(), 1..=8))
                    .prop_map(move |(seed, edits)| {
                        mutate(
                            &seeds_for_map[seed],
                            &edits,
                            &tokens,
                            &seeds_for_map,
                            max_len,
                        )
                    })
                    .boxed(),
            ));
            // A seed as it is: the properties of valid input are checked on it too.
            let seeds_for_map = Arc::clone(&seeds);
            branches.push((
                1,
                (0..seeds.len())
                    .prop_map(move |seed| seeds_for_map[seed].clone())
                    .boxed(),
            ));
        }
        let soup_tokens = Arc::clone(&tokens);
        branches.push((
            3,
            proptest::collection::vec((any::<usize>(), 0u8..4), 0..48)
                .prop_map(move |parts| {
                    let mut out = Vec::new();
                    for (token, separator) in parts {
                        let token = &soup_tokens[token % soup_tokens.len()];
                        if token.len() <= 64 {
                            out.extend_from_slice(token);
                        }
                        out.extend_from_slice(
                            [&b""[..], b" ", b",", b"\n"][usize::from(separator)],
                        );
                    }
                    out
                })
                .boxed(),
        ));
        branches.push((1, proptest::collection::vec(any::<u8>(), 0..256).boxed()));
        for generator in &self.generators {
            branches.push((
                4,
                generator
                    .clone()
                    .prop_map(move |mut input| {
                        input.truncate(max_len);
                        input
                    })
                    .boxed(),
            ));
        }
        proptest::strategy::Union::new_weighted(branches).boxed()
    }
}

/// The input as text: invalid UTF-8 replaced by U+FFFD, so that byte mutations still reach a
/// parser of `&str`.
pub fn text(input: &[u8]) -> Cow<'_, str> {
    String::from_utf8_lossy(input)
}

/// Parts joined into one input by [`SEPARATOR`], for a target that parses several texts
/// (a graph and its journal, a tool's name and its arguments).
pub fn join<T: AsRef<[u8]>>(parts: impl IntoIterator<Item = T>) -> Vec<u8> {
    let mut out = Vec::new();
    for (index, part) in parts.into_iter().enumerate() {
        if index > 0 {
            out.push(SEPARATOR);
        }
        out.extend_from_slice(part.as_ref());
    }
    out
}

/// The parts of an input made by [`join`]; exactly `n` (missing parts are empty, the last part
/// keeps any further separators).
pub fn split(input: &[u8], n: usize) -> Vec<&[u8]> {
    let mut parts: Vec<&[u8]> = input.splitn(n.max(1), |b| *b == SEPARATOR).collect();
    parts.resize(n.max(1), &[]);
    parts
}

/// The soak's settings, from the environment.
struct Settings {
    cases: Option<u64>,
    seed: u64,
    hang_secs: Option<f64>,
}

impl Settings {
    fn from_env() -> Self {
        let var = |name: &str| std::env::var(name).ok().filter(|v| !v.trim().is_empty());
        let number = |name: &str| {
            var(name).map(|value| {
                value.trim().replace('_', "").parse::<u64>().unwrap_or_else(|_| {
                    panic!("{name}={value:?} is not a whole number: set it to a count such as 1000000")
                })
            })
        };
        Self {
            cases: number(CASES_ENV),
            seed: number(SEED_ENV).unwrap_or(0),
            hang_secs: var(HANG_ENV).map(|value| {
                value
                    .trim()
                    .parse::<f64>()
                    .ok()
                    .filter(|secs| secs.is_finite() && *secs > 0.0)
                    .unwrap_or_else(|| {
                        panic!("{HANG_ENV}={value:?} is not a number of seconds above 0")
                    })
            }),
        }
    }
}

/// Stops the soak when one input takes longer than the limit, saving the input first: a hang
/// is found, not waited out. "Longer" is in the parsing thread's own CPU time where Linux tells
/// it (`/proc/self/task/<tid>/stat`), so that a soak starved by other work on a busy machine is
/// not taken for a hang; elsewhere in wall time.
struct Watchdog {
    current: Current,
    /// The number the next input gets.
    next: AtomicU64,
    stop: Arc<AtomicBool>,
    thread: std::thread::JoinHandle<()>,
}

/// The input being parsed: since when, by which thread, and a number telling inputs apart.
struct Watched {
    began: Instant,
    input: Arc<Vec<u8>>,
    tid: Option<u32>,
    number: u64,
}

type Current = Arc<Mutex<Option<Watched>>>;

thread_local! {
    /// This thread's Linux thread id (`/proc/thread-self` links to `<pid>/task/<tid>`).
    static TID: Option<u32> = std::fs::read_link("/proc/thread-self")
        .ok()
        .and_then(|link| link.file_name()?.to_str()?.parse().ok());
}

/// CPU seconds (user + system) thread `tid` of this process has used, from `/proc`.
fn thread_cpu_s(tid: u32) -> Option<f64> {
    let stat = std::fs::read_to_string(format!("/proc/self/task/{tid}/stat")).ok()?;
    // After the command name in parentheses: state is field 3, utime 14 and stime 15, in
    // clock ticks of USER_HZ, which Linux fixes at 100 for /proc.
    let fields: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
    let ticks = |i: usize| fields.get(i)?.parse::<f64>().ok();
    Some((ticks(11)? + ticks(12)?) / 100.0)
}

impl Watchdog {
    fn start(limit: Duration, regressions: PathBuf, label: String) -> Self {
        let current: Current = Arc::new(Mutex::new(None));
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let (current, stop) = (Arc::clone(&current), Arc::clone(&stop));
            std::thread::spawn(move || {
                // The input last seen, and its thread's CPU time then.
                let mut seen: Option<(u64, Option<f64>)> = None;
                while !stop.load(Ordering::Relaxed) {
                    std::thread::sleep(Duration::from_millis(100));
                    let stuck = current.lock().ok().and_then(|slot| {
                        let watched = slot.as_ref()?;
                        let cpu_now = watched.tid.and_then(thread_cpu_s);
                        let base = match seen {
                            Some((number, base)) if number == watched.number => base,
                            _ => {
                                seen = Some((watched.number, cpu_now));
                                cpu_now
                            }
                        };
                        let used = match (cpu_now, base) {
                            (Some(now), Some(base)) => Duration::from_secs_f64(now - base),
                            _ => watched.began.elapsed(),
                        };
                        (watched.began.elapsed() > limit && used > limit)
                            .then(|| Arc::clone(&watched.input))
                    });
                    if let Some(input) = stuck {
                        let path = save_regression(&regressions, &input, "hang-");
                        eprintln!(
                            "fuzz: {label}: one input ran longer than {:.0} s of CPU time (a hang or a blow-up); saved as {}; every `cargo test` replays it from now on",
                            limit.as_secs_f64(),
                            path.display()
                        );
                        std::process::exit(3);
                    }
                }
            })
        };
        Self {
            current,
            next: AtomicU64::new(0),
            stop,
            thread,
        }
    }

    fn watch(&self, input: Vec<u8>, parse: impl FnOnce()) {
        if let Ok(mut slot) = self.current.lock() {
            *slot = Some(Watched {
                began: Instant::now(),
                input: Arc::new(input),
                tid: TID.with(|tid| *tid),
                number: self.next.fetch_add(1, Ordering::Relaxed),
            });
        }
        parse();
        if let Ok(mut slot) = self.current.lock() {
            *slot = None;
        }
    }

    fn stop(self) {
        self.stop.store(true, Ordering::Relaxed);
        let _ = self.thread.join();
    }
}

fn save_regression(folder: &Path, input: &[u8], prefix: &str) -> PathBuf {
    let path = folder.join(format!("{prefix}{:016x}", fnv1a(input)));
    if let Err(error) = std::fs::create_dir_all(folder).and_then(|()| std::fs::write(&path, input))
    {
        eprintln!("fuzz: could not save {}: {error}", path.display());
    }
    path
}

/// FNV-1a, 64 bits: a stable file name for an input.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |hash, b| {
        (hash ^ u64::from(*b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// 32 seed bytes for chunk `chunk` of target `name` under the soak seed `seed` (SplitMix64).
fn seed_bytes(seed: u64, name: &str, chunk: u64) -> [u8; 32] {
    let mut state = seed ^ fnv1a(name.as_bytes()) ^ chunk.wrapping_mul(0x9e37_79b9_7f4a_7c15);
    let mut out = [0u8; 32];
    for word in out.chunks_mut(8) {
        state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        word.copy_from_slice(&(z ^ (z >> 31)).to_le_bytes());
    }
    out
}

thread_local! {
    /// Whether this thread's panics are being caught by a fuzz run (and so not printed).
    static QUIET: Cell<bool> = const { Cell::new(false) };
    /// Where this thread's last caught panic happened.
    static LAST_PANIC: RefCell<Option<String>> = const { RefCell::new(None) };
}

/// Runs `f` with this thread's panics kept quiet (a shrinking run panics hundreds of times;
/// printing each with its backtrace would bury the report); returns what `f` returned and where
/// the last panic happened. Panics on other threads print as usual.
fn quietly<T>(f: impl FnOnce() -> T) -> (T, Option<String>) {
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if QUIET.with(Cell::get) {
                let location = info
                    .location()
                    .map(|l| format!("panicked at {}:{}:{}", l.file(), l.line(), l.column()));
                LAST_PANIC.with(|last| *last.borrow_mut() = location);
            } else {
                previous(info);
            }
        }));
    });
    let was = QUIET.with(|quiet| quiet.replace(true));
    LAST_PANIC.with(|last| last.borrow_mut().take());
    let out = f();
    QUIET.with(|quiet| quiet.set(was));
    (out, LAST_PANIC.with(|last| last.borrow_mut().take()))
}

/// At most 300 characters of `text`, for a report line.
fn clip(text: &str) -> String {
    match text.char_indices().nth(300) {
        Some((end, _)) => format!("{}…", &text[..end]),
        None => text.to_owned(),
    }
}

fn panic_message(panic: &(dyn std::any::Any + Send)) -> String {
    panic
        .downcast_ref::<&str>()
        .map(|s| (*s).to_owned())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic".to_owned())
}

/// What mutations insert: extreme and malformed numbers, control and invisible characters,
/// invalid UTF-8, syntax of the formats read (JSON, TOML, SSE, markdown, placeholders), huge
/// strings and deep nesting.
fn builtin_tokens() -> Vec<Vec<u8>> {
    let small: &[&[u8]] = &[
        b"NaN",
        b"nan",
        b"inf",
        b"-inf",
        b"Infinity",
        b"-Infinity",
        b"1e308",
        b"-1e308",
        b"1e309",
        b"-1e309",
        b"1e-400",
        b"4.9e-324",
        b"1.7976931348623157e308",
        b"-0",
        b"-0.0",
        b"0",
        b"-1",
        b"1",
        b"255",
        b"256",
        b"65535",
        b"65536",
        b"4294967295",
        b"4294967296",
        b"9223372036854775807",
        b"-9223372036854775808",
        b"18446744073709551615",
        b"18446744073709551616",
        b"123456789012345678901234567890",
        b"0.1",
        b"1e2",
        b"0x10",
        b"\0",
        b"\x01",
        b"\x07",
        b"\x1b[2J",
        b"\x7f",
        b"\r",
        b"\r\n",
        b"\n",
        b"\t",
        b" ",
        "\u{202e}".as_bytes(),
        "\u{200b}".as_bytes(),
        "\u{feff}".as_bytes(),
        "\u{2028}".as_bytes(),
        "é".as_bytes(),
        "🍋".as_bytes(),
        b"\xff",
        b"\xc0\x80",
        b"\xed\xa0\x80",
        b"\xf4\x90\x80\x80",
        b"\\u0000",
        b"\\ud800",
        b"\\",
        b"\"",
        b"'",
        b"{",
        b"}",
        b"[",
        b"]",
        b"(",
        b")",
        b"<",
        b">",
        b",",
        b":",
        b"=",
        b"null",
        b"true",
        b"false",
        b"None",
        b"[]",
        b"{}",
        b"\"\"",
        b"```",
        b"```json\n",
        b"[[",
        b"]]",
        b"#",
        b"data: ",
        b"data: [DONE]\n\n",
        b"{{step_1}}",
        b"{{step_0}}",
        b"{{step_18446744073709551616}}",
        b"{{step_1.position}}",
        b"_",
    ];
    let mut tokens: Vec<Vec<u8>> = small.iter().map(|t| t.to_vec()).collect();
    tokens.push(vec![b'a'; 70_000]);
    tokens.push(b"[".repeat(20_000));
    tokens.push(b"{\"a\":".repeat(5_000));
    tokens.push(b"{".repeat(20_000));
    tokens.push(b"9".repeat(5_000));
    tokens.push("\u{202e}".repeat(2_000).into_bytes());
    tokens
}

/// One change to an input; positions are taken modulo the input's length, so that shrinking
/// (toward zero) keeps them meaningful.
#[derive(Debug, Clone)]
enum Edit {
    FlipBit {
        at: usize,
        bit: u8,
    },
    SetByte {
        at: usize,
        byte: u8,
    },
    Delete {
        at: usize,
        len: usize,
    },
    Truncate {
        at: usize,
    },
    Insert {
        at: usize,
        token: usize,
    },
    ReplaceNumber {
        at: usize,
        token: usize,
    },
    Repeat {
        at: usize,
        len: usize,
        times: usize,
    },
    RepeatLine {
        at: usize,
        times: usize,
    },
    Splice {
        at: usize,
        seed: usize,
        from: usize,
        len: usize,
    },
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        2 => (any::<usize>(), 0u8..8).prop_map(|(at, bit)| Edit::FlipBit { at, bit }),
        1 => (any::<usize>(), any::<u8>()).prop_map(|(at, byte)| Edit::SetByte { at, byte }),
        2 => (any::<usize>(), 1usize..16).prop_map(|(at, len)| Edit::Delete { at, len }),
        1 => any::<usize>().prop_map(|at| Edit::Truncate { at }),
        4 => (any::<usize>(), any::<usize>()).prop_map(|(at, token)| Edit::Insert { at, token }),
        3 => (any::<usize>(), any::<usize>())
            .prop_map(|(at, token)| Edit::ReplaceNumber { at, token }),
        1 => (any::<usize>(), 1usize..64, prop_oneof![2usize..4, 4usize..64, 64usize..2000])
            .prop_map(|(at, len, times)| Edit::Repeat { at, len, times }),
        2 => (any::<usize>(), prop_oneof![1usize..3, 3usize..500])
            .prop_map(|(at, times)| Edit::RepeatLine { at, times }),
        1 => (any::<usize>(), any::<usize>(), any::<usize>(), 1usize..256)
            .prop_map(|(at, seed, from, len)| Edit::Splice { at, seed, from, len }),
    ]
}

/// `out` with `range` replaced by `piece`, at most `max_len` bytes long (copied in blocks: a
/// huge token costs one copy, not a loop over its bytes).
fn insert(out: &mut Vec<u8>, range: std::ops::Range<usize>, piece: &[u8], max_len: usize) {
    let piece = &piece[..piece.len().min(max_len.saturating_sub(range.start))];
    let mut new = Vec::with_capacity((out.len() - range.len() + piece.len()).min(max_len));
    new.extend_from_slice(&out[..range.start]);
    new.extend_from_slice(piece);
    let room = max_len.saturating_sub(new.len());
    new.extend_from_slice(&out[range.end..][..room.min(out.len() - range.end)]);
    *out = new;
}

fn is_number_byte(b: u8) -> bool {
    b.is_ascii_digit() || matches!(b, b'.' | b'-' | b'+' | b'e' | b'E')
}

/// `seed` with `edits` applied in order, cut to `max_len` bytes after each.
fn mutate(
    seed: &[u8],
    edits: &[Edit],
    tokens: &[Vec<u8>],
    seeds: &[Vec<u8>],
    max_len: usize,
) -> Vec<u8> {
    let mut out = seed.to_vec();
    for edit in edits {
        let len = out.len();
        let pos = |at: usize| at % (len + 1);
        match *edit {
            Edit::FlipBit { at, bit } if len > 0 => out[at % len] ^= 1 << bit,
            Edit::SetByte { at, byte } if len > 0 => out[at % len] = byte,
            Edit::Delete { at, len: n } => {
                let start = pos(at);
                out.drain(start..(start + n).min(len));
            }
            Edit::Truncate { at } => out.truncate(pos(at)),
            Edit::Insert { at, token } => {
                insert(
                    &mut out,
                    pos(at)..pos(at),
                    &tokens[token % tokens.len()],
                    max_len,
                );
            }
            Edit::ReplaceNumber { at, token } => {
                // The run of number characters at or after `at` (the whole rest when none).
                let start = (pos(at)..len)
                    .find(|&i| out[i].is_ascii_digit())
                    .unwrap_or(len);
                let start = (0..start)
                    .rev()
                    .take_while(|&i| is_number_byte(out[i]))
                    .last()
                    .unwrap_or(start);
                let end = (start..len)
                    .find(|&i| !is_number_byte(out[i]))
                    .unwrap_or(len);
                insert(&mut out, start..end, &tokens[token % tokens.len()], max_len);
            }
            Edit::Repeat { at, len: n, times } => {
                let start = pos(at);
                let span = out[start..(start + n).min(len)].to_vec();
                let copies = span.repeat(times.min(max_len / span.len().max(1) + 1));
                insert(&mut out, start..start, &copies, max_len);
            }
            Edit::RepeatLine { at, times } => {
                let at = pos(at).min(len.saturating_sub(1));
                let start = out[..at]
                    .iter()
                    .rposition(|b| *b == b'\n')
                    .map_or(0, |i| i + 1);
                let end = out[at..]
                    .iter()
                    .position(|b| *b == b'\n')
                    .map_or(len, |i| at + i + 1);
                let mut line = out[start..end].to_vec();
                if line.last() != Some(&b'\n') {
                    line.push(b'\n');
                }
                let copies = line.repeat(times.min(max_len / line.len().max(1) + 1));
                insert(&mut out, start..start, &copies, max_len);
            }
            Edit::Splice {
                at,
                seed,
                from,
                len: n,
            } => {
                let other = &seeds[seed % seeds.len()];
                let from = from % (other.len() + 1);
                let piece = &other[from..(from + n).min(other.len())];
                insert(&mut out, pos(at)..pos(at), piece, max_len);
            }
            Edit::FlipBit { .. } | Edit::SetByte { .. } => {}
        }
        out.truncate(max_len);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parts_join_and_split_back() {
        let joined = join(["name", "{\"a\": 1}"]);
        assert_eq!(split(&joined, 2), vec![&b"name"[..], &b"{\"a\": 1}"[..]]);
        assert_eq!(split(b"only", 3), vec![&b"only"[..], &b""[..], &b""[..]]);
    }

    #[test]
    fn every_edit_keeps_the_input_within_its_bound() {
        let tokens = builtin_tokens();
        let seeds = vec![
            b"{\"a\": [1, 2.5, -3e2]}\n[b]\nc = 4\n".to_vec(),
            Vec::new(),
        ];
        let edits = [
            Edit::FlipBit { at: 3, bit: 7 },
            Edit::SetByte { at: 99, byte: 0 },
            Edit::Delete { at: 1000, len: 15 },
            Edit::Truncate { at: 5 },
            Edit::Insert { at: 2, token: 0 },
            Edit::ReplaceNumber { at: 0, token: 1 },
            Edit::Repeat {
                at: 1,
                len: 63,
                times: 1999,
            },
            Edit::RepeatLine { at: 7, times: 499 },
            Edit::Splice {
                at: 4,
                seed: 1,
                from: 3,
                len: 255,
            },
        ];
        for seed in &seeds {
            for (index, edit) in edits.iter().enumerate() {
                for max_len in [0, 16, 4096] {
                    let out = mutate(seed, std::slice::from_ref(edit), &tokens, &seeds, max_len);
                    assert!(
                        out.len() <= max_len,
                        "edit {index} ({edit:?}): {}",
                        out.len()
                    );
                }
            }
        }
    }

    #[test]
    fn a_number_is_replaced_whole() {
        let tokens = vec![b"NaN".to_vec()];
        let out = mutate(
            b"x = -12.5e3, y",
            &[Edit::ReplaceNumber { at: 6, token: 0 }],
            &tokens,
            &[],
            100,
        );
        assert_eq!(out, b"x = NaN, y");
    }

    #[test]
    fn the_same_seed_draws_the_same_inputs() {
        let target = Target::new("determinism", env!("CARGO_MANIFEST_DIR")).seeds(["[1, 2]"]);
        let draw = || {
            let strategy = target.strategy();
            let mut runner = TestRunner::new_with_rng(
                Config::default(),
                TestRng::from_seed(RngAlgorithm::ChaCha, &seed_bytes(7, "determinism", 0)),
            );
            (0..50)
                .map(|_| {
                    strategy
                        .new_tree(&mut runner)
                        .map(|tree| tree.current())
                        .unwrap_or_default()
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(draw(), draw());
    }

    #[test]
    fn a_failing_input_is_saved_shrunk_and_replayed() {
        let dir = std::env::temp_dir().join(format!("graspgraph-fuzz-test-{}", std::process::id()));
        let manifest = dir.join("crate");
        let manifest = manifest.to_string_lossy().into_owned();
        let run = || {
            std::panic::catch_unwind(|| {
                Target::new("finds_a_brace", &manifest)
                    .seeds(["abc"])
                    .words(["}"])
                    .cases(4000)
                    .run(|input| assert!(!input.contains(&b'}'), "a brace"));
            })
        };
        assert!(run().is_err(), "the brace is found");
        let folder = dir.join("crate/tests/fuzz-regressions/finds_a_brace");
        let saved: Vec<PathBuf> = std::fs::read_dir(&folder)
            .expect("the regression folder")
            .filter_map(Result::ok)
            .map(|entry| entry.path())
            .collect();
        assert!(!saved.is_empty());
        for path in &saved {
            let input = std::fs::read(path).expect("saved input");
            assert!(
                input.contains(&b'}') && input.len() <= 4,
                "shrunk: {input:?}"
            );
        }
        // The saved input fails every later run before any new input is drawn.
        let replay = std::panic::catch_unwind(|| {
            Target::new("finds_a_brace", &manifest)
                .cases(0)
                .run(|input| assert!(!input.contains(&b'}'), "a brace"));
        });
        assert!(replay.is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    #[cfg(target_os = "linux")]
    fn the_watchdog_counts_a_threads_cpu_time_not_its_waiting() {
        let tid = super::TID.with(|tid| *tid).expect("a thread id on Linux");
        let cpu = || super::thread_cpu_s(tid).expect("the thread's CPU time");
        let before = cpu();
        std::thread::sleep(std::time::Duration::from_millis(300));
        let waited = cpu() - before;
        assert!(waited < 0.1, "asleep, yet {waited} s of CPU");
        // Busy until the clock shows 0.2 s (however long that takes on a shared machine).
        let start = cpu();
        let mut spins = 0u64;
        while cpu() - start < 0.2 {
            spins = std::hint::black_box(spins + 1);
        }
        assert!(cpu() - start >= 0.2);
        // Another thread's clock is not this one's.
        let other = std::thread::spawn(|| super::TID.with(|tid| *tid))
            .join()
            .expect("the thread ran");
        assert_ne!(other, Some(tid));
    }
}
