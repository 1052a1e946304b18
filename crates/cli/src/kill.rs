//! `graspgraph bench kill`: seeded kill trials. Each trial starts `graspgraph run` on the
//! simulator, waits until the run has recorded itself (`run.json`), then a seeded random delay
//! within the length of an uninterrupted run, and sends SIGKILL or SIGTERM (alternately). It then
//! checks every file left in the out folder — each JSON file parses, each JSON Lines file holds
//! whole entries (a torn last line is counted, not an error), each PNG decodes, the scene graphs
//! pass `graph validate` and the journal replays onto the initial graph — checks that a SIGTERM
//! ended the run `interrupted` with exit status 143, and continues the run with
//! `graspgraph run --resume`, which must meet the goal on the simulator's ground truth.

use crate::models::ModelArgs;
use anyhow::{Context, bail};
use graspgraph_scene_graph::SceneGraph;
use graspgraph_scene_graph::journal::{read_journal, replay};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

/// Arguments of `graspgraph bench kill`.
#[derive(Debug, clap::Args)]
pub struct KillArgs {
    /// Kill trials (SIGKILL for even trials, SIGTERM for odd ones).
    #[arg(long, default_value_t = 100)]
    trials: usize,
    /// Seed of the kill delays.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The request each run executes.
    #[arg(long, default_value = "Move the orange between the apple and yarn")]
    request: String,
    /// The scenario it runs on (its given initial graph: generation is not what is tested).
    #[arg(long, default_value = "exp1a")]
    scenario: String,
    /// Output folder: one sub-folder per trial, `reference-N` for the uninterrupted runs.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Print one JSON object with the figures and every trial.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    models: ModelArgs,
}

/// One trial's outcome.
#[derive(Debug, Serialize)]
struct Trial {
    trial: usize,
    signal: &'static str,
    delay_ms: u64,
    /// The run's exit status, `None` when SIGKILL ended it.
    exit: Option<i32>,
    /// Whether the run had ended by itself before the signal came.
    finished_first: bool,
    /// Whether the run completed by itself (a report with another ending than `interrupted`):
    /// the signal came too late to matter.
    ended_by_itself: bool,
    /// The ending report.json gave after the signal, if it was written.
    ending: Option<String>,
    files_checked: usize,
    /// Files that are not whole and valid, with why.
    invalid: Vec<String>,
    /// JSON Lines files whose last line the kill cut off.
    torn_lines: usize,
    /// Temporaries of whole-file writes left behind (each checked like the file it stands for).
    temporaries: usize,
    /// Whether `--resume` ran (not needed when the run had ended by itself).
    resumed: bool,
    /// Completed picks and places the resume did again on the fresh simulated world.
    motions_redone: usize,
    /// Whether the goal holds on ground truth at the end (after the resume, if one ran).
    goal_met: bool,
    /// What went wrong with the trial, if anything.
    problem: Option<String>,
    seconds: f64,
}

/// The figures of all trials.
#[derive(Debug, Serialize)]
struct Figures {
    trials: usize,
    sigkill: usize,
    sigterm: usize,
    /// Runs that ended by themselves before their signal.
    finished_before_signal: usize,
    /// SIGTERM runs the signal reached while they still worked.
    sigterm_in_flight: usize,
    /// Of those, the runs that ended `interrupted` with exit status 143.
    sigterm_interrupted: usize,
    invalid_files: usize,
    torn_lines: usize,
    temporaries: usize,
    resumed: usize,
    /// Resumes that began by redoing completed picks and places (the kill came after one).
    resumed_after_motions: usize,
    /// Trials whose task was complete at the end (after a resume where one was needed).
    completed: usize,
    /// Trials with any problem (an invalid file, a wrong ending or status, a failed resume).
    failed: usize,
    reference_run_s: f64,
    seconds_per_trial: f64,
    wall_s: f64,
    runs: Vec<Trial>,
}

/// What [`check_files`] found in an out folder.
#[derive(Debug, Default)]
struct FileCheck {
    checked: usize,
    invalid: Vec<String>,
    torn_lines: usize,
    temporaries: usize,
}

/// Uninterrupted runs that measure the kill window.
const REFERENCE_RUNS: usize = 5;

/// The longest a run or a resume may take before the trial gives up on it.
const RUN_LIMIT: Duration = Duration::from_secs(120);

/// Runs the trials and prints the figures; exit status 1 when any trial failed.
///
/// # Errors
/// When the binary cannot be started or the out folder written.
pub fn run(args: &KillArgs) -> anyhow::Result<ExitCode> {
    let started = Instant::now();
    let exe = std::env::current_exe().context("cannot find the graspgraph binary")?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    // The kill window: how long an uninterrupted run goes on once it has recorded itself (the
    // median of a few).
    let mut reference_runs_s = Vec::with_capacity(REFERENCE_RUNS);
    for attempt in 1..=REFERENCE_RUNS {
        let reference = args.out.join(format!("reference-{attempt}"));
        if reference.exists() {
            std::fs::remove_dir_all(&reference)
                .with_context(|| format!("cannot clear {}", reference.display()))?;
        }
        let mut child = start_run(&exe, args, &reference)?;
        let recorded = wait_for_record(&mut child, &reference)?;
        let status = run_to_end(&mut child)?;
        reference_runs_s.push(recorded.elapsed().as_secs_f64());
        if status != Some(0) || !read_report(&reference).is_some_and(|r| r["goal_met"] == true) {
            bail!(
                "the uninterrupted run in {} did not meet the goal (exit status {status:?}): kill trials need a run that does",
                reference.display()
            );
        }
    }
    reference_runs_s.sort_by(f64::total_cmp);
    let reference_run_s = reference_runs_s[REFERENCE_RUNS / 2];
    let mut runs = Vec::with_capacity(args.trials);
    for trial in 0..args.trials {
        let result = one_trial(&exe, args, trial, reference_run_s)?;
        if !args.json {
            note!(
                "trial {trial}: {} after {} ms: {}",
                result.signal,
                result.delay_ms,
                result.problem.as_deref().unwrap_or("ok")
            );
        }
        runs.push(result);
    }
    let count = |f: &dyn Fn(&Trial) -> bool| runs.iter().filter(|t| f(t)).count();
    let figures = Figures {
        trials: runs.len(),
        sigkill: count(&|t| t.signal == "SIGKILL"),
        sigterm: count(&|t| t.signal == "SIGTERM"),
        finished_before_signal: count(&|t| t.finished_first),
        sigterm_in_flight: count(&|t| t.signal == "SIGTERM" && !t.ended_by_itself),
        sigterm_interrupted: count(&|t| {
            t.signal == "SIGTERM"
                && t.ending.as_deref() == Some("interrupted")
                && t.exit == Some(143)
        }),
        invalid_files: runs.iter().map(|t| t.invalid.len()).sum(),
        torn_lines: runs.iter().map(|t| t.torn_lines).sum(),
        temporaries: runs.iter().map(|t| t.temporaries).sum(),
        resumed: count(&|t| t.resumed),
        resumed_after_motions: count(&|t| t.motions_redone > 0),
        completed: count(&|t| t.goal_met),
        failed: count(&|t| t.problem.is_some()),
        reference_run_s,
        seconds_per_trial: runs.iter().map(|t| t.seconds).sum::<f64>() / runs.len().max(1) as f64,
        wall_s: started.elapsed().as_secs_f64(),
        runs,
    };
    if args.json {
        out!("{}", serde_json::to_string(&figures)?)?;
    } else {
        out!(
            "{} kill trials ({} SIGKILL, {} SIGTERM; {} ended before their signal): {} invalid files, {} torn JSON Lines tails, {} temporaries left; {} of the {} SIGTERM runs still working ended interrupted with status 143; {} resumed ({} of them redoing completed motions first), {} complete at the end; {} failed; {:.2} s per trial (an uninterrupted run {:.2} s)",
            figures.trials,
            figures.sigkill,
            figures.sigterm,
            figures.finished_before_signal,
            figures.invalid_files,
            figures.torn_lines,
            figures.temporaries,
            figures.sigterm_interrupted,
            figures.sigterm_in_flight,
            figures.resumed,
            figures.resumed_after_motions,
            figures.completed,
            figures.failed,
            figures.seconds_per_trial,
            figures.reference_run_s,
        )?;
    }
    Ok(if figures.failed == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

/// One kill trial in `out/trial-NNN`.
fn one_trial(exe: &Path, args: &KillArgs, trial: usize, window_s: f64) -> anyhow::Result<Trial> {
    let started = Instant::now();
    let dir = args.out.join(format!("trial-{trial:03}"));
    if dir.exists() {
        std::fs::remove_dir_all(&dir).with_context(|| format!("cannot clear {}", dir.display()))?;
    }
    let mut rng =
        ChaCha8Rng::seed_from_u64(args.seed ^ (trial as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
    let delay = Duration::from_secs_f64(rng.random_range(0.0..window_s.max(0.01)));
    let sigkill = trial.is_multiple_of(2);
    let signal = if sigkill { "SIGKILL" } else { "SIGTERM" };
    let mut child = start_run(exe, args, &dir)?;
    // The run has started once it recorded itself; the delay counts from then.
    wait_for_record(&mut child, &dir)?;
    std::thread::sleep(delay);
    let finished_first = child.try_wait()?.is_some();
    if !finished_first {
        let pid = rustix::process::Pid::from_child(&child);
        let sent = if sigkill {
            rustix::process::Signal::KILL
        } else {
            rustix::process::Signal::TERM
        };
        // The run may end by itself in between: then there is no process to signal.
        let _ = rustix::process::kill_process(pid, sent);
    }
    let exit = run_to_end(&mut child)?;
    let files = check_files(&dir);
    let ending = read_report(&dir).and_then(|r| r["ending"].as_str().map(str::to_owned));
    let mut problems: Vec<String> = files.invalid.clone();
    let ended_by_itself = matches!(ending.as_deref(), Some(e) if e != "interrupted");
    if !sigkill && !finished_first && !ended_by_itself {
        if ending.as_deref() != Some("interrupted") {
            problems.push(format!(
                "SIGTERM left no report ending interrupted (ending {ending:?})"
            ));
        }
        if exit != Some(143) {
            problems.push(format!(
                "SIGTERM ended the run with status {exit:?}, not 143"
            ));
        }
    }
    let mut motions_redone = 0;
    let goal_met = if ended_by_itself {
        read_report(&dir).is_some_and(|r| r["goal_met"] == true)
    } else {
        let status = run_to_end(&mut start_resume(exe, &dir)?)?;
        let resumed = read_report(&dir);
        motions_redone = resumed
            .as_ref()
            .and_then(|r| r["resumed"]["motions_redone"].as_array().map(Vec::len))
            .unwrap_or(0);
        let met = status == Some(0) && resumed.is_some_and(|r| r["goal_met"] == true);
        if !met {
            problems.push(format!(
                "--resume did not complete the task (exit status {status:?}; see {})",
                dir.join("resume.log").display()
            ));
        }
        // The resumed run's files must be whole too, and no temporary left.
        let after = check_files(&dir);
        problems.extend(after.invalid);
        if after.temporaries > 0 {
            problems.push("--resume left temporaries behind".into());
        }
        met
    };
    let mut result = Trial {
        trial,
        signal,
        delay_ms: u64::try_from(delay.as_millis()).unwrap_or(u64::MAX),
        exit,
        finished_first,
        ended_by_itself,
        ending,
        files_checked: files.checked,
        invalid: files.invalid,
        torn_lines: files.torn_lines,
        temporaries: files.temporaries,
        resumed: !ended_by_itself,
        motions_redone,
        goal_met,
        problem: None,
        seconds: 0.0,
    };
    if !goal_met && ended_by_itself {
        problems.push("the run ended by itself without meeting the goal".into());
    }
    result.problem = (!problems.is_empty()).then(|| problems.join("; "));
    result.seconds = started.elapsed().as_secs_f64();
    Ok(result)
}

/// Waits until the run in `dir` has written its `run.json` (or ended); when that was.
fn wait_for_record(child: &mut Child, dir: &Path) -> anyhow::Result<Instant> {
    let recorded = dir.join("run.json");
    let waited = Instant::now();
    while !recorded.exists() && child.try_wait()?.is_none() && waited.elapsed() < RUN_LIMIT {
        std::thread::sleep(Duration::from_millis(1));
    }
    Ok(Instant::now())
}

/// `graspgraph run` of the trial's request into `dir`, its output to `dir/../<dir>.log`.
fn start_run(exe: &Path, args: &KillArgs, dir: &Path) -> anyhow::Result<Child> {
    let mut command = Command::new(exe);
    command
        .args(["run", &args.request, "--scenario", &args.scenario])
        .args(["--initial-graph", "given", "--planner", "symbolic", "--yes"])
        .arg("--out")
        .arg(dir)
        .args(args.models.to_flags());
    spawn(command, &log_beside(dir, "run"))
}

/// `graspgraph run --resume dir --yes`, its output to `dir/resume.log`.
fn start_resume(exe: &Path, dir: &Path) -> anyhow::Result<Child> {
    let mut command = Command::new(exe);
    command.args(["run", "--yes", "--resume"]).arg(dir);
    spawn(command, &dir.join("resume.log"))
}

/// The log of a trial's first run: beside its folder, so that the folder holds the run's files
/// only.
fn log_beside(dir: &Path, what: &str) -> PathBuf {
    let name = dir
        .file_name()
        .map_or_else(|| "run".into(), |n| n.to_string_lossy().into_owned());
    dir.with_file_name(format!("{name}.{what}.log"))
}

fn spawn(mut command: Command, log: &Path) -> anyhow::Result<Child> {
    let file =
        std::fs::File::create(log).with_context(|| format!("cannot write {}", log.display()))?;
    let err = file.try_clone()?;
    command
        .stdin(Stdio::null())
        .stdout(file)
        .stderr(err)
        .spawn()
        .context("cannot start graspgraph")
}

/// Waits for the process (killing it past [`RUN_LIMIT`]); its exit status, `None` for a signal.
fn run_to_end(child: &mut Child) -> anyhow::Result<Option<i32>> {
    let started = Instant::now();
    loop {
        if let Some(status) = child.try_wait()? {
            return Ok(status.code());
        }
        if started.elapsed() > RUN_LIMIT {
            let _ = child.kill();
            let _ = child.wait();
            bail!("a run took more than {} s", RUN_LIMIT.as_secs());
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn read_report(dir: &Path) -> Option<serde_json::Value> {
    let text = std::fs::read_to_string(dir.join("report.json")).ok()?;
    serde_json::from_str(&text).ok()
}

/// Checks every file under `dir` (see the module docs).
fn check_files(dir: &Path) -> FileCheck {
    let mut found = FileCheck::default();
    let mut files = Vec::new();
    let mut folders = vec![dir.to_owned()];
    while let Some(folder) = folders.pop() {
        let Ok(entries) = std::fs::read_dir(&folder) else {
            continue;
        };
        for entry in entries.flatten() {
            let path = entry.path();
            if path.is_dir() {
                folders.push(path);
            } else {
                files.push(path);
            }
        }
    }
    for path in files {
        let name = path.to_string_lossy().into_owned();
        if name.ends_with(".log") {
            continue;
        }
        found.checked += 1;
        // A temporary is checked as the file it stands for: it is whole, by construction.
        let checked = match name.strip_suffix(graspgraph_files::TEMPORARY_SUFFIX) {
            Some(stands_for) => {
                found.temporaries += 1;
                stands_for.to_owned()
            }
            None => name.clone(),
        };
        match check_file(&path, &checked) {
            Ok(torn) => found.torn_lines += usize::from(torn),
            Err(why) => found.invalid.push(format!("{name}: {why}")),
        }
    }
    // The graph files and the journal agree: the journal replays onto the initial graph.
    let initial = dir.join("initial_scene_graph.json");
    let journal = dir.join("initial_scene_graph.journal.jsonl");
    if let (Ok(graph), true) = (SceneGraph::load(&initial), journal.exists()) {
        match read_journal(&journal).map(|(entries, _)| replay(&graph, &entries)) {
            Ok(Ok(_)) => {}
            Ok(Err(e)) | Err(e) => found
                .invalid
                .push(format!("{}: does not replay: {e}", journal.display())),
        }
    }
    found
}

/// Checks one file by the kind `name` says it is; whether it is JSON Lines with a torn tail.
fn check_file(path: &Path, name: &str) -> Result<bool, String> {
    let bytes = std::fs::read(path).map_err(|e| e.to_string())?;
    if name.ends_with(".jsonl") {
        let lines = graspgraph_files::read_lines(path).map_err(|e| e.to_string())?;
        for (line, text) in &lines.lines {
            serde_json::from_str::<serde_json::Value>(text)
                .map_err(|e| format!("line {line} is not JSON: {e}"))?;
        }
        return Ok(lines.torn.is_some());
    }
    if name.ends_with("scene_graph.json") {
        // What `graph validate` checks.
        let text = String::from_utf8(bytes).map_err(|e| e.to_string())?;
        return SceneGraph::from_json_str(&text)
            .map(|_| false)
            .map_err(|e| format!("graph validate refuses it: {e}"));
    }
    if name.ends_with(".json") {
        return serde_json::from_slice::<serde_json::Value>(&bytes)
            .map(|_| false)
            .map_err(|e| format!("not JSON: {e}"));
    }
    if name.ends_with(".png") {
        return image::load_from_memory_with_format(&bytes, image::ImageFormat::Png)
            .map(|_| false)
            .map_err(|e| format!("not a whole PNG: {e}"));
    }
    Err("a file no run writes".into())
}
