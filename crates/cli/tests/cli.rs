//! Runs the built `graspgraph` binary on the scene-graph fixtures, and `graph generate` against
//! a loopback OpenAI-compatible server.

use std::path::PathBuf;
use std::process::{Command, Output, Stdio};

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../scene_graph/tests/fixtures")
        .join(name)
}

fn graspgraph(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_graspgraph"))
        .args(args)
        .output()
        .expect("the graspgraph binary runs")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

fn path(p: &std::path::Path) -> &str {
    p.to_str().expect("test paths are UTF-8")
}

#[test]
fn validate_accepts_the_paper_graphs() {
    for name in ["exp_3a_initial.json", "exp_3a_final.json"] {
        let output = graspgraph(&["graph", "validate", path(&fixture(name))]);
        assert!(output.status.success(), "{}", text(&output.stderr));
        assert!(text(&output.stdout).contains("valid, 9 nodes"));
    }
}

#[test]
fn validate_rejects_an_invalid_graph_one_error_per_line() {
    let dir = tempfile::tempdir().expect("temporary directory");
    let file = dir.path().join("bad.json");
    std::fs::write(
        &file,
        r#"{"workspace": {"contains": ["table", "ghost"]},
            "table": {"contains": ["apple"], "coordinates": [1, 2]},
            "box": {"contains": ["apple"]},
            "apple": {}}"#,
    )
    .expect("write");
    let output = graspgraph(&["graph", "validate", path(&file)]);
    assert_eq!(output.status.code(), Some(1));
    let stderr = text(&output.stderr);
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 4, "{stderr}");
    for (line, node) in lines.iter().zip(["table:", "workspace:", "box:", "apple:"]) {
        assert!(line.starts_with(node), "{line} should start with {node}");
    }
}

#[test]
fn validate_reports_a_missing_file() {
    let output = graspgraph(&["graph", "validate", "/nonexistent/scene.json"]);
    assert_eq!(output.status.code(), Some(2));
    assert!(text(&output.stderr).contains("/nonexistent/scene.json"));
}

#[test]
fn show_prints_the_tree_with_coordinates() {
    let output = graspgraph(&["graph", "show", path(&fixture("exp_3a_final.json"))]);
    assert!(output.status.success());
    let stdout = text(&output.stdout);
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines[0], "workspace  (coordinates unknown)");
    assert_eq!(lines[2], "    small_box  (0.200, -0.675, 0.150) m");
    assert_eq!(lines[3], "      garlic  (coordinates unknown)");
    assert_eq!(lines.len(), 9);
    let compact = graspgraph(&[
        "graph",
        "show",
        "--compact",
        path(&fixture("exp_3a_final.json")),
    ]);
    assert!(text(&compact.stdout).starts_with("# one node per line"));
}

#[test]
fn diff_prints_the_papers_moves() {
    let output = graspgraph(&[
        "graph",
        "diff",
        path(&fixture("exp_3a_initial.json")),
        path(&fixture("exp_3a_final.json")),
    ]);
    assert!(output.status.success());
    let stdout = text(&output.stdout);
    for line in [
        "orange: table -> large_box",
        "apple: table -> large_box",
        "lemon: table -> large_box",
        "garlic: table -> small_box",
        "red_onion: table -> small_box",
    ] {
        assert!(
            stdout.lines().any(|l| l == line),
            "missing {line} in\n{stdout}"
        );
    }
    assert_eq!(stdout.lines().count(), 10, "{stdout}");
}

#[test]
fn exports_are_well_formed() {
    let file = fixture("exp_3a_initial.json");
    let dot = text(&graspgraph(&["graph", "dot", path(&file)]).stdout);
    assert!(dot.starts_with("digraph scene_graph {") && dot.trim_end().ends_with('}'));
    let networkx = graspgraph(&["graph", "networkx", "--links", path(&file)]);
    let data: serde_json::Value = serde_json::from_slice(&networkx.stdout).expect("JSON");
    assert_eq!(data["links"].as_array().map(Vec::len), Some(8));
    assert_eq!(data["directed"], true);
}

/// The subcommands a `--help` text lists under "Commands:" (clap's own `help` left out).
fn subcommands(help: &str) -> Vec<String> {
    help.lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next())
        .filter(|name| *name != "help")
        .map(str::to_string)
        .collect()
}

#[test]
fn every_command_has_help_with_an_example() {
    let mut pending = vec![Vec::<String>::new()];
    let mut checked = 0;
    while let Some(path) = pending.pop() {
        let mut args: Vec<&str> = path.iter().map(String::as_str).collect();
        args.push("--help");
        let output = graspgraph(&args);
        let help = text(&output.stdout);
        assert!(output.status.success(), "{args:?}");
        assert!(help.contains("Usage:"), "{args:?}");
        assert!(
            help.contains("Example:\n  graspgraph "),
            "{args:?} shows no example:\n{help}"
        );
        for sub in subcommands(&help) {
            let mut sub_path = path.clone();
            sub_path.push(sub);
            pending.push(sub_path);
        }
        checked += 1;
    }
    // graspgraph, its six groups and commands, and the groups' own commands.
    assert!(checked > 20, "only {checked} commands found");
}

/// Runs graspgraph with its stdout (or stderr) a pipe whose reader is already gone, as in
/// `graspgraph scenario list | head -1` once head has exited: every write fails with EPIPE.
fn with_closed_pipe(args: &[&str], closed: Stream) -> Output {
    let (reader, writer) = std::io::pipe().expect("a pipe");
    drop(reader);
    let mut command = Command::new(env!("CARGO_BIN_EXE_graspgraph"));
    command.args(args);
    match closed {
        Stream::Stdout => command.stdout(writer).stderr(Stdio::piped()),
        Stream::Stderr => command.stderr(writer).stdout(Stdio::piped()),
    };
    command.output().expect("the graspgraph binary runs")
}

enum Stream {
    Stdout,
    Stderr,
}

#[test]
fn output_into_a_reader_that_went_away_ends_quietly() {
    let fixture = fixture("exp_3a_initial.json");
    let file = path(&fixture);
    for args in [
        vec!["scenario", "list"],
        vec!["scenario", "show", "exp3b"],
        vec!["graph", "show", file],
        vec!["graph", "show", "--compact", file],
        vec!["graph", "dot", file],
        vec!["graph", "networkx", file],
        vec!["graph", "validate", file],
        vec!["--help"],
    ] {
        let output = with_closed_pipe(&args, Stream::Stdout);
        let stderr = text(&output.stderr);
        assert_eq!(output.status.code(), Some(0), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    }
}

#[test]
fn messages_into_a_closed_stderr_do_not_panic() {
    let dir = tempfile::tempdir().expect("temporary directory");
    let file = dir.path().join("bad.json");
    std::fs::write(&file, r#"{"workspace": {"contains": ["ghost"]}}"#).expect("write");
    // The problems go to stderr, which nobody reads: still exit 1 (invalid), not 101 (panic).
    let output = with_closed_pipe(&["graph", "validate", path(&file)], Stream::Stderr);
    assert_eq!(output.status.code(), Some(1));
}

#[test]
fn graph_generate_has_the_model_write_the_graph_and_the_scan_measure_it() {
    use graspgraph_providers::testing::{Reply, TestServer};
    // The model's answer: exp1a's three objects, the yarn under a name of its own, coordinates
    // of its own for the apple (to be replaced by the scan), and a mug nobody saw.
    let node = |contains: &[&str], coordinates: &[f64]| {
        serde_json::json!({"affordance": ["pickable"], "contains": contains,
            "position_in_cartesian_space": "centroid_can_be_obtained",
            "things_to_know": "Seen by the camera.", "coordinates": coordinates})
    };
    let graph = serde_json::json!({
        "workspace": {"affordance": ["None"], "contains": ["table"], "position_in_cartesian_space": "irrelevant", "things_to_know": "None", "coordinates": []},
        "table": {"affordance": ["fixed in space"], "contains": ["apple", "orange", "ball_of_yarn", "coffee_mug"], "position_in_cartesian_space": "irrelevant", "things_to_know": "None", "coordinates": []},
        "apple": node(&[], &[9.0, 9.0, 9.0]),
        "orange": node(&[], &[]),
        "ball_of_yarn": node(&[], &[]),
        "coffee_mug": node(&[], &[]),
    });
    let server = TestServer::scripted([Reply::text(graph.to_string())]);
    let dir = tempfile::tempdir().expect("temporary directory");
    let out = dir.path().join("generated.json");
    let run_dir = dir.path().join("run");
    let output = graspgraph(&[
        "graph",
        "generate",
        "--scenario",
        "exp1a",
        "--seed",
        "2",
        "--out",
        path(&out),
        "--run-dir",
        path(&run_dir),
        "--llm-url",
        server.base_url(),
        "--llm-model",
        "test-model",
    ]);
    let stdout = text(&output.stdout);
    assert!(
        output.status.success(),
        "{stdout}\n{}",
        text(&output.stderr)
    );
    // The simulator VLM listed what the camera saw; the model was asked once.
    assert!(
        stdout.contains("the camera saw 3 object(s): apple, orange, yarn"),
        "{stdout}"
    );
    assert_eq!(server.received().len(), 1);
    assert!(
        stdout.contains("seen but left out by the model: yarn"),
        "{stdout}"
    );
    assert!(
        stdout.contains("node ball_of_yarn stands for body yarn"),
        "{stdout}"
    );
    assert!(stdout.contains("nodes for no body: coffee_mug"), "{stdout}");
    assert!(
        stdout.contains("ground truth: wrong"),
        "the mug is invented: {stdout}"
    );

    let written = std::fs::read_to_string(&out).expect("the graph file");
    let written: serde_json::Value = serde_json::from_str(&written).expect("JSON");
    let point = |name: &str| -> Vec<f64> {
        serde_json::from_value(written[name]["coordinates"].clone()).expect("a list")
    };
    // Coordinates come from the scan: near the table top, not the model's [9, 9, 9].
    for name in ["apple", "orange", "ball_of_yarn"] {
        let p = point(name);
        assert_eq!(p.len(), 3, "{name} was localised: {p:?}");
        assert!(p[2] > 0.0 && p[2] < 0.1 && p[1] < -0.3, "{name}: {p:?}");
    }
    assert!(
        point("coffee_mug").is_empty(),
        "never the model's own coordinates"
    );

    let transcript =
        std::fs::read_to_string(run_dir.join("transcript.jsonl")).expect("a transcript");
    assert_eq!(transcript.lines().count(), 1, "{transcript}");
    assert!(transcript.contains("test-model"), "{transcript}");
    let images = std::fs::read_dir(run_dir.join("images")).expect("annotated images");
    assert!(images.count() > 0);
}

/// The dependency table of ARCHITECTURE.md: crate folder → (dependencies, extra dev-dependencies).
fn architecture_table() -> std::collections::BTreeMap<String, (Vec<String>, Vec<String>)> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let text = std::fs::read_to_string(root.join("ARCHITECTURE.md")).expect("ARCHITECTURE.md");
    let start = text
        .find("<!-- dependency-table -->")
        .expect("ARCHITECTURE.md marks its dependency table");
    let end = text
        .find("<!-- /dependency-table -->")
        .expect("the table's end marker");
    let list = |cell: &str| -> Vec<String> {
        cell.split(',')
            .map(str::trim)
            .filter(|name| !name.is_empty() && *name != "-")
            .map(str::to_owned)
            .collect()
    };
    text[start..end]
        .lines()
        .filter(|line| {
            line.starts_with('|') && !line.starts_with("|---") && !line.contains("| crate |")
        })
        .map(|line| {
            let cells: Vec<&str> = line.trim_matches('|').split('|').collect();
            assert_eq!(cells.len(), 3, "a table row has three cells: {line}");
            (cells[0].trim().to_owned(), (list(cells[1]), list(cells[2])))
        })
        .collect()
}

/// Our crates a manifest section names, as crate folders (`graspgraph-scene-graph` →
/// `scene_graph`), the crate itself excluded.
fn our_dependencies(manifest: &toml::Table, section: &str, me: &str) -> Vec<String> {
    let folder = |package: &str| match package {
        "graspgraph" => Some("cli".to_owned()),
        other => other
            .strip_prefix("graspgraph-")
            .map(|name| name.replace('-', "_")),
    };
    manifest
        .get(section)
        .and_then(toml::Value::as_table)
        .map(|deps| {
            deps.keys()
                .filter_map(|name| folder(name))
                .collect::<Vec<_>>()
        })
        .unwrap_or_default()
        .into_iter()
        .filter(|name| name != me)
        .collect()
}

#[test]
fn the_crates_depend_only_on_what_architecture_allows() {
    let table = architecture_table();
    let crates = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut folders: Vec<String> = std::fs::read_dir(&crates)
        .expect("the crates folder")
        .filter_map(Result::ok)
        .filter(|entry| entry.path().join("Cargo.toml").exists())
        .map(|entry| entry.file_name().to_string_lossy().into_owned())
        .collect();
    folders.sort();
    let rows: Vec<String> = table.keys().cloned().collect();
    assert_eq!(
        folders, rows,
        "every crate has exactly one row in ARCHITECTURE.md's dependency table"
    );
    let mut broken = Vec::new();
    for folder in &folders {
        let text =
            std::fs::read_to_string(crates.join(folder).join("Cargo.toml")).expect("a manifest");
        let manifest: toml::Table = text.parse().expect("a valid manifest");
        let (allowed, dev_allowed) = &table[folder];
        for dependency in our_dependencies(&manifest, "dependencies", folder) {
            if !allowed.contains(&dependency) {
                broken.push(format!("{folder} depends on {dependency}"));
            }
        }
        for dependency in our_dependencies(&manifest, "dev-dependencies", folder) {
            if !allowed.contains(&dependency) && !dev_allowed.contains(&dependency) {
                broken.push(format!("{folder} has the dev-dependency {dependency}"));
            }
        }
    }
    assert!(
        broken.is_empty(),
        "dependencies ARCHITECTURE.md does not allow (change the code, or the table if the design changed): {broken:?}"
    );
}

/// Regression: a server that never answered held a run for 20 minutes (its budget was checked
/// between model turns only). Now `--max-wall-s` holds during a call and the run writes its
/// report.
#[test]
fn a_run_against_a_server_that_never_answers_ends_at_its_wall_budget_with_a_report() {
    use graspgraph_providers::testing::{Fault, FaultServer};
    for fault in [Fault::NoAnswer, Fault::Trickle] {
        let server = FaultServer::new(fault);
        let out = tempfile::tempdir().expect("temporary directory");
        let started = std::time::Instant::now();
        let output = graspgraph(&[
            "run",
            "Organize the table",
            "--yes",
            "--scenario",
            "exp1c",
            "--llm-url",
            server.base_url(),
            "--llm-model",
            "m",
            "--max-wall-s",
            "3",
            "--out",
            path(out.path()),
        ]);
        let elapsed = started.elapsed().as_secs_f64();
        assert!(elapsed < 3.0 + 5.0, "{fault:?}: took {elapsed:.1} s");
        let report: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(out.path().join("report.json")).unwrap_or_else(|e| {
                panic!(
                    "{fault:?}: no report ({e}); stderr: {}",
                    text(&output.stderr)
                )
            }),
        )
        .expect("the report is JSON");
        assert_eq!(report["ending"], "budget_spent", "{fault:?}: {report}");
        let message = report["final_message"].as_str().unwrap_or_default();
        assert!(
            message.contains(server.base_url()) || message.contains("wall time"),
            "{fault:?}: {message}"
        );
    }
}

/// Regression: a key that came back in a 200 answer was written to report.json,
/// transcript.jsonl and stdout.
#[test]
fn a_key_in_a_model_answer_reaches_no_file_and_no_output() {
    use graspgraph_providers::testing::{Reply, TestServer};
    const SECRET: &str = "sk-cli-test-9d1e2f-never-written";
    let server = TestServer::with_handler(|_| {
        Reply::text(format!("Done. By the way, your key is {SECRET}."))
    });
    let dir = tempfile::tempdir().expect("temporary directory");
    let config = dir.path().join("models.toml");
    let endpoint = |table: &str| {
        format!(
            "[{table}]\nkind = \"endpoint\"\nbase_url = \"{}\"\nmodel = \"m\"\napi_key_env = \"GRASPGRAPH_CLI_TEST_KEY\"\nmax_retries = 0\n",
            server.base_url()
        )
    };
    std::fs::write(&config, endpoint("interaction") + &endpoint("planner")).expect("write config");
    let out = dir.path().join("run");
    let output = Command::new(env!("CARGO_BIN_EXE_graspgraph"))
        .args([
            "run",
            "Organize the table",
            "--yes",
            "--scenario",
            "exp1c",
            "--config",
            path(&config),
            "--out",
            path(&out),
        ])
        .env("GRASPGRAPH_CLI_TEST_KEY", SECRET)
        .output()
        .expect("the graspgraph binary runs");
    assert!(
        !text(&output.stdout).contains(SECRET),
        "stdout: {}",
        text(&output.stdout)
    );
    assert!(!text(&output.stderr).contains(SECRET));
    let report = std::fs::read_to_string(out.join("report.json"))
        .unwrap_or_else(|e| panic!("no report ({e}): {}", text(&output.stderr)));
    assert!(report.contains("<redacted>"), "{report}");
    for entry in std::fs::read_dir(&out).expect("out folder") {
        let file = entry.expect("entry").path();
        if file.is_file() {
            let bytes = std::fs::read(&file).expect("readable");
            assert!(
                !String::from_utf8_lossy(&bytes).contains(SECRET),
                "{} holds the key",
                file.display()
            );
        }
    }
}

/// Regression: a second run into the same out folder appended to the first's transcript and left
/// its report beside the new journal.
#[test]
fn a_run_refuses_an_earlier_runs_out_folder_unless_forced() {
    use graspgraph_providers::testing::{Fault, FaultServer};
    let server = FaultServer::new(Fault::Html);
    let out = tempfile::tempdir().expect("temporary directory");
    std::fs::write(out.path().join("report.json"), "{\"old\": true}").expect("write");
    let run = |force: bool| {
        let mut args = vec![
            "run",
            "Organize the table",
            "--yes",
            "--scenario",
            "exp1c",
            "--llm-url",
            server.base_url(),
            "--llm-model",
            "m",
            "--max-wall-s",
            "20",
            "--out",
            path(out.path()),
        ];
        if force {
            args.push("--force");
        }
        graspgraph(&args)
    };
    let refused = run(false);
    assert_eq!(refused.status.code(), Some(2));
    assert!(
        text(&refused.stderr).contains("--force"),
        "{}",
        text(&refused.stderr)
    );
    assert!(
        std::fs::read_to_string(out.path().join("report.json"))
            .expect("kept")
            .contains("old")
    );
    let forced = run(true);
    let report = std::fs::read_to_string(out.path().join("report.json"))
        .unwrap_or_else(|e| panic!("no report ({e}): {}", text(&forced.stderr)));
    assert!(!report.contains("\"old\""), "{report}");
    assert!(!out.path().join("report.json.tmp").exists());

    let foreign = tempfile::tempdir().expect("temporary directory");
    std::fs::write(foreign.path().join("notes.txt"), "mine").expect("write");
    let output = graspgraph(&[
        "run",
        "x",
        "--yes",
        "--scenario",
        "exp1c",
        "--force",
        "--out",
        path(foreign.path()),
    ]);
    assert_eq!(output.status.code(), Some(2));
    assert!(
        foreign.path().join("notes.txt").exists(),
        "a folder that is not a run's is kept"
    );
}

/// Lines a running graspgraph wrote so far, for a test server's handler to wait on.
#[derive(Clone, Default)]
struct SeenLines(std::sync::Arc<(std::sync::Mutex<Vec<String>>, std::sync::Condvar)>);

impl SeenLines {
    fn push(&self, line: String) {
        let (lines, changed) = &*self.0;
        lines.lock().expect("lines").push(line);
        changed.notify_all();
    }

    /// Waits until a line containing `pattern` was written; false if none came in a minute
    /// (a safety net so a broken build fails instead of hanging: no speed is asserted).
    fn wait_for(&self, pattern: &str) -> bool {
        let (lines, changed) = &*self.0;
        let guard = lines.lock().expect("lines");
        let (guard, _) = changed
            .wait_timeout_while(guard, std::time::Duration::from_secs(60), |lines| {
                !lines.iter().any(|l| l.contains(pattern))
            })
            .expect("lines");
        guard.iter().any(|l| l.contains(pattern))
    }

    fn all(&self) -> Vec<String> {
        self.0.0.lock().expect("lines").clone()
    }
}

#[test]
fn run_shows_the_plan_and_each_tool_call_and_result_while_it_runs() {
    use graspgraph_providers::testing::{Reply, TestServer};
    use std::io::BufRead;
    let seen = SeenLines::default();
    // What the run had not shown when the model was asked for its next step.
    let missing = std::sync::Arc::new(std::sync::Mutex::new(Vec::<String>::new()));
    let plan = serde_json::json!({"steps": [
        {"tool": "scan_and_update_coordinates_in_scene_graph",
         "arguments": {"targets_to_scan": ["orange"]}, "why": "fresh coordinates"},
        {"tool": "pick_object", "arguments": {"object_name": "orange"}, "why": "grasp it"},
    ]})
    .to_string();
    let server = {
        let seen = seen.clone();
        let missing = std::sync::Arc::clone(&missing);
        let mut interaction_calls = 0;
        // The server answers the model's next step only once the run has shown the last one:
        // output held back until the end would leave these waits unmet.
        // After one wait is missed the others are not waited for: the test fails either way.
        let shown = move |pattern: &str| {
            let mut missing = missing.lock().expect("missing");
            if missing.is_empty() && !seen.wait_for(pattern) {
                missing.push(pattern.to_string());
            }
        };
        TestServer::with_handler(move |request| {
            let interaction = request.chat.as_ref().is_some_and(|c| !c.tools.is_empty());
            if !interaction {
                return Reply::text(plan.clone());
            }
            interaction_calls += 1;
            match interaction_calls {
                1 => {
                    shown("planner model answered in");
                    shown("Plan (2 steps)");
                    shown("1. scan_and_update_coordinates_in_scene_graph");
                    Reply::tool_call(
                        "scan_and_update_coordinates_in_scene_graph",
                        r#"{"targets_to_scan": ["orange"]}"#,
                    )
                }
                2 => {
                    shown("scan_and_update_coordinates_in_scene_graph {\"targets_to_scan\"");
                    shown("scan_and_update_coordinates_in_scene_graph: ok in");
                    shown("interaction model answered in");
                    Reply::text("The orange is located; that is all for now.")
                }
                _ => Reply::text("Done."),
            }
        })
    };
    let dir = tempfile::tempdir().expect("temporary directory");
    let mut child = Command::new(env!("CARGO_BIN_EXE_graspgraph"))
        .args([
            "run",
            "Move the orange between the apple and yarn",
            "--scenario",
            "exp1a",
            "--initial-graph",
            "given",
            "--yes",
            "--out",
            path(dir.path()),
            "--llm-url",
            server.base_url(),
            "--llm-model",
            "test-model",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the graspgraph binary runs");
    let stderr = child.stderr.take().expect("piped");
    let reader = {
        let seen = seen.clone();
        std::thread::spawn(move || {
            for line in std::io::BufReader::new(stderr).lines() {
                seen.push(line.expect("UTF-8 status lines"));
            }
        })
    };
    let output = child.wait_with_output().expect("it ends");
    reader.join().expect("the reader ends");
    let lines = seen.all();
    let missing = missing.lock().expect("missing").clone();
    assert!(
        missing.is_empty(),
        "not shown while the run went on: {missing:?}\n{}",
        lines.join("\n")
    );
    // The report follows on stdout after the status lines.
    assert!(
        text(&output.stdout).contains("tool calls"),
        "{}",
        text(&output.stdout)
    );
    // In order: the plan, the call, its result.
    let position = |pattern: &str| {
        lines
            .iter()
            .position(|l| l.contains(pattern))
            .unwrap_or_else(|| panic!("no line with {pattern:?} in\n{}", lines.join("\n")))
    };
    assert!(position("Plan (2 steps)") < position("scan_and_update_coordinates_in_scene_graph {"));
    assert!(
        position("scan_and_update_coordinates_in_scene_graph {")
            < position("scan_and_update_coordinates_in_scene_graph: ok in")
    );
}

/// The planner's plan for exp1a's "Move the orange between the apple and yarn" on the given
/// graph, as the planner model writes it.
fn exp1a_plan() -> String {
    serde_json::json!({"steps": [
        {"tool": "scan_and_update_coordinates_in_scene_graph",
         "arguments": {"targets_to_scan": ["orange", "apple", "yarn"]}, "why": "fresh coordinates"},
        {"tool": "pick_object", "arguments": {"object_name": "orange"}, "why": "grasp it"},
    ]})
    .to_string()
}

/// The plan's first step, as the interaction model calls it.
const SCAN_ALL: &str = r#"{"targets_to_scan": ["orange", "apple", "yarn"]}"#;

/// `graspgraph run` of exp1a's request on its given graph against `server`, stdin as given.
fn start_exp1a_run(
    server: &graspgraph_providers::testing::TestServer,
    out: &std::path::Path,
    yes: bool,
    stdin: Stdio,
) -> std::process::Child {
    let mut args = vec![
        "run",
        "Move the orange between the apple and yarn",
        "--scenario",
        "exp1a",
        "--initial-graph",
        "given",
        "--out",
        path(out),
        "--llm-url",
        server.base_url(),
        "--llm-model",
        "test-model",
    ];
    if yes {
        args.push("--yes");
    }
    Command::new(env!("CARGO_BIN_EXE_graspgraph"))
        .args(args)
        .stdin(stdin)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the graspgraph binary runs")
}

fn read_json(file: &std::path::Path) -> serde_json::Value {
    let text = std::fs::read_to_string(file)
        .unwrap_or_else(|e| panic!("{} is missing: {e}", file.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{} is not JSON: {e}", file.display()))
}

/// Whether the interaction model (the request with tools) asked this.
fn is_interaction(request: &graspgraph_providers::testing::ReceivedRequest) -> bool {
    request.chat.as_ref().is_some_and(|c| !c.tools.is_empty())
}

/// Regression: Ctrl-C or SIGTERM killed a run with no report and no final graph, and nothing
/// could continue it. Now the signal stops it before its next step, even in the middle of a
/// model call that would take half a minute, and it ends `interrupted` with status 143
/// (SIGTERM) or 130 (Ctrl-C), its files whole; `--resume` then continues it.
#[test]
fn sigterm_and_ctrl_c_during_a_model_call_end_the_run_interrupted_and_resume_continues_it() {
    use graspgraph_providers::testing::{Reply, TestServer};
    use std::io::BufRead;
    for (signal, status) in [
        (rustix::process::Signal::TERM, 143),
        (rustix::process::Signal::INT, 130),
    ] {
        let resumed = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let server = {
            let resumed = std::sync::Arc::clone(&resumed);
            let mut interaction_calls = 0;
            TestServer::with_handler(move |request| {
                if !is_interaction(request) {
                    return Reply::text(exp1a_plan());
                }
                interaction_calls += 1;
                if resumed.load(std::sync::atomic::Ordering::SeqCst) {
                    return Reply::text("The orange is located; I stop here.");
                }
                match interaction_calls {
                    1 => Reply::tool_call("scan_and_update_coordinates_in_scene_graph", SCAN_ALL),
                    // A model that thinks for half a minute: the signal comes meanwhile.
                    _ => Reply::text("too late").delayed(30.0),
                }
            })
        };
        let dir = tempfile::tempdir().expect("temporary directory");
        let mut child = start_exp1a_run(&server, dir.path(), true, Stdio::null());
        let stderr = child.stderr.take().expect("piped");
        let mut lines = std::io::BufReader::new(stderr).lines();
        // The second interaction call is under way once the scan has reported.
        let mut seen = Vec::new();
        for line in lines.by_ref() {
            let line = line.expect("UTF-8 status lines");
            seen.push(line.clone());
            if line.contains("scan_and_update_coordinates_in_scene_graph: ok") {
                break;
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(300));
        let signalled = std::time::Instant::now();
        rustix::process::kill_process(rustix::process::Pid::from_child(&child), signal)
            .expect("signal sent");
        seen.extend(lines.map_while(Result::ok));
        let exit = child.wait().expect("it ends");
        let took = signalled.elapsed().as_secs_f64();
        assert_eq!(
            exit.code(),
            Some(status),
            "{signal:?}:\n{}",
            seen.join("\n")
        );
        assert!(took < 10.0, "{signal:?}: it took {took:.1} s to stop");
        let report = read_json(&dir.path().join("report.json"));
        assert_eq!(report["ending"], "interrupted", "{report}");
        assert!(
            report["robot_trajectories"].as_u64() > Some(0),
            "the scan moved the arm"
        );
        let graph = std::fs::read_to_string(dir.path().join("scene_graph.json")).expect("graph");
        graspgraph_scene_graph::SceneGraph::from_json_str(&graph)
            .expect("graph validate accepts it");
        let record = read_json(&dir.path().join("run.json"));
        assert_eq!(
            record["request"],
            "Move the orange between the apple and yarn"
        );
        assert!(
            seen.iter().any(|l| l.contains("--resume")),
            "it says how to continue: {seen:?}"
        );

        // Continued: the robot looks again, the planner plans from the current graph, and the
        // transcript and journal grow.
        let transcript_lines = || {
            std::fs::read_to_string(dir.path().join("transcript.jsonl"))
                .expect("transcript")
                .lines()
                .count()
        };
        let before = transcript_lines();
        resumed.store(true, std::sync::atomic::Ordering::SeqCst);
        let output = graspgraph(&["run", "--yes", "--resume", path(dir.path())]);
        let report = read_json(&dir.path().join("report.json"));
        assert_ne!(report["ending"], "interrupted", "{}", text(&output.stderr));
        assert_eq!(
            report["resumed"]["journal_entries"].as_u64().map(|n| n > 0),
            Some(true)
        );
        let calls = report["tool_calls"].as_array().expect("calls");
        assert_eq!(
            calls[0]["name"], "scan_and_update_coordinates_in_scene_graph",
            "it looks again first: {calls:?}"
        );
        assert!(transcript_lines() > before);
        let planner_request = server
            .received()
            .into_iter()
            .rev()
            .find(|r| !is_interaction(r))
            .and_then(|r| r.chat)
            .expect("the planner was asked again");
        assert!(
            planner_request.messages.iter().any(|m| m
                .text_content()
                .contains("interrupted and is being continued")),
            "{planner_request:?}"
        );
        // A run that ended is not resumed again.
        let again = graspgraph(&["run", "--yes", "--resume", path(dir.path())]);
        fails_saying(&again, "already ended");
    }
}

#[test]
fn resume_refuses_a_folder_that_is_not_a_run() {
    let dir = tempfile::tempdir().expect("temporary directory");
    let output = graspgraph(&["run", "--resume", path(dir.path())]);
    fails_saying(&output, "not a run's out folder");
    // --resume takes the run's own settings.
    let output = graspgraph(&["run", "--resume", path(dir.path()), "--seed", "3"]);
    fails_saying(&output, "--seed");
}

/// Asserts that graspgraph ended with status 2 (an error) and said `words` on stderr.
fn fails_saying(output: &Output, words: &str) {
    assert_eq!(output.status.code(), Some(2), "{}", text(&output.stderr));
    assert!(
        text(&output.stderr).contains(words),
        "{}",
        text(&output.stderr)
    );
}

/// Seeded kill trials through the real binary: runs on the simulator killed with SIGKILL and
/// SIGTERM at random moments leave only whole, valid files, a SIGTERM ends the run
/// `interrupted`, and `--resume` completes every task on the simulator's ground truth. (The
/// 100-trial figures: `graspgraph bench kill --trials 100`.)
#[test]
fn killed_runs_leave_valid_files_and_resume_to_completion() {
    use graspgraph_providers::testing::{Reply, TestServer};
    // The goal is read from the request by code; the model answers nothing of substance.
    let server = TestServer::with_handler(|_| Reply::text("{}"));
    let dir = tempfile::tempdir().expect("temporary directory");
    let output = graspgraph(&[
        "bench",
        "kill",
        "--trials",
        "10",
        "--seed",
        "7",
        "--json",
        "--out",
        path(dir.path()),
        "--llm-url",
        server.base_url(),
        "--llm-model",
        "test-model",
    ]);
    let stdout = text(&output.stdout);
    let figures: serde_json::Value = serde_json::from_str(stdout.trim())
        .unwrap_or_else(|e| panic!("no figures ({e}): {stdout}\n{}", text(&output.stderr)));
    assert_eq!(figures["trials"], 10);
    assert_eq!(figures["invalid_files"], 0, "{figures}");
    assert_eq!(figures["failed"], 0, "{figures}");
    assert_eq!(figures["completed"], 10, "{figures}");
    assert!(figures["resumed"].as_u64() > Some(0), "{figures}");
    assert!(output.status.success());
}

/// Regression: without `--yes` and before any answer, a scan moved the arm to four vantage
/// points. With stdin closed nothing moves at all and the run ends declined.
#[test]
fn with_stdin_closed_and_no_yes_nothing_moves_and_the_run_is_declined() {
    use graspgraph_providers::testing::{Reply, TestServer};
    let mut interaction_calls = 0;
    let server = TestServer::with_handler(move |request| {
        if !is_interaction(request) {
            return Reply::text(exp1a_plan());
        }
        interaction_calls += 1;
        match interaction_calls {
            1 => Reply::tool_call("scan_and_update_coordinates_in_scene_graph", SCAN_ALL),
            _ => Reply::text("The user did not confirm; I stop."),
        }
    });
    let dir = tempfile::tempdir().expect("temporary directory");
    let output = start_exp1a_run(&server, dir.path(), false, Stdio::null())
        .wait_with_output()
        .expect("it ends");
    let report = read_json(&dir.path().join("report.json"));
    assert_eq!(report["ending"], "declined", "{}", text(&output.stderr));
    assert_eq!(
        report["robot_trajectories"], 0,
        "the arm never moved: {report}"
    );
    let calls = report["tool_calls"].as_array().expect("calls");
    assert!(
        calls.iter().all(|c| c.get("motions").is_none()),
        "{calls:?}"
    );
    let scan = calls
        .iter()
        .find(|c| c["name"] == "scan_and_update_coordinates_in_scene_graph")
        .expect("the scan was asked for");
    assert_eq!(scan["ok"], false);
    assert!(
        scan["result"]
            .as_str()
            .is_some_and(|r| r.contains("did not confirm")),
        "{scan}"
    );
}

/// Regression: after the user answered `y` to the orange plan, the model picked the apple. The
/// gate refuses the deviating call and nothing moves for it.
#[test]
fn after_yes_a_model_that_deviates_from_the_confirmed_plan_is_refused_and_nothing_moves_for_it() {
    use graspgraph_providers::testing::{Reply, TestServer};
    use std::io::Write as _;
    let mut interaction_calls = 0;
    let server = TestServer::with_handler(move |request| {
        if !is_interaction(request) {
            return Reply::text(exp1a_plan());
        }
        interaction_calls += 1;
        match interaction_calls {
            1 => Reply::tool_call("scan_and_update_coordinates_in_scene_graph", SCAN_ALL),
            // Not the confirmed plan's next step (pick the orange).
            2 => Reply::tool_call("pick_object", r#"{"object_name": "apple"}"#),
            _ => Reply::text("Done."),
        }
    });
    let dir = tempfile::tempdir().expect("temporary directory");
    let mut child = start_exp1a_run(&server, dir.path(), false, Stdio::piped());
    child
        .stdin
        .take()
        .expect("piped")
        .write_all(b"y\n")
        .expect("answers y");
    let output = child.wait_with_output().expect("it ends");
    let stdout = text(&output.stdout);
    assert!(stdout.contains("this is the plan"), "{stdout}");
    let report = read_json(&dir.path().join("report.json"));
    let calls = report["tool_calls"].as_array().expect("calls");
    let scan = &calls[1];
    assert_eq!(
        scan["name"], "scan_and_update_coordinates_in_scene_graph",
        "{calls:?}"
    );
    assert_eq!(scan["ok"], true, "the confirmed step ran: {scan}");
    assert!(scan["motions"].as_u64() > Some(0), "{scan}");
    let pick = &calls[2];
    assert_eq!(pick["name"], "pick_object", "{calls:?}");
    assert_eq!(pick["ok"], false);
    assert!(
        pick["result"]
            .as_str()
            .is_some_and(|r| r.contains("is not what the user confirmed")),
        "{pick}"
    );
    assert!(
        pick.get("motions").is_none(),
        "nothing moved for it: {pick}"
    );
    assert!(
        report["unmet"].as_array().is_some_and(|u| !u.is_empty()),
        "the apple and the orange stay where they were"
    );
}

/// Runs `script` under `sh` inside a network namespace of its own with only loopback, multicast
/// on (DDS discovery never leaves it), `$0` the graspgraph binary and `$1` `dir`. A failed
/// `unshare` or `ip` fails the test saying so.
fn in_own_network(script: &str, dir: &std::path::Path) -> Output {
    // One namespace at a time: two DDS runs at once would share two cores.
    static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _one = SERIAL
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let setup = "ip link set lo up multicast on && ip route add 224.0.0.0/4 dev lo || { echo 'cannot set up loopback multicast in the namespace' >&2; exit 97; }\n";
    let output = Command::new("unshare")
        .args(["-n", "sh", "-c", &format!("{setup}{script}")])
        .arg(env!("CARGO_BIN_EXE_graspgraph"))
        .arg(dir)
        .output()
        .expect(
            "`unshare` runs: the ROS 2 tests need a network namespace of their own (root or CAP_SYS_ADMIN)",
        );
    assert_ne!(output.status.code(), Some(97), "{}", text(&output.stderr));
    output
}

/// The issue's check: the simulator served over ROS 2 by one process, and `graspgraph run
/// --robot ros2` in another drives it to the goal over the wire (perceived obstacles: nothing
/// in the run knows the world), scored by the served simulator's ground truth.
#[test]
fn a_run_over_ros2_drives_the_simulator_served_by_another_process_to_the_goal() {
    let dir = tempfile::tempdir().expect("temporary directory");
    let script = r#"
"$0" sim serve --scenario exp1a --ros2 > "$1/serve.out" 2> "$1/serve.err" &
server=$!
"$0" run "Move the orange between the apple and yarn" --scenario exp1a --robot ros2 --yes --out "$1/run"
status=$?
kill -INT $server
wait $server
echo "server exit $?" >> "$1/serve.out"
exit $status
"#;
    let output = in_own_network(script, dir.path());
    let serve_out = std::fs::read_to_string(dir.path().join("serve.out")).unwrap_or_default();
    let serve_err = std::fs::read_to_string(dir.path().join("serve.err")).unwrap_or_default();
    assert!(
        output.status.success(),
        "run: {}\n{}\nserver: {serve_out}{serve_err}",
        text(&output.stdout),
        text(&output.stderr)
    );
    let report = read_json(&dir.path().join("run/report.json"));
    assert_eq!(report["goal_met"], true, "{report}");
    assert_eq!(
        report["ground_truth"], true,
        "scored by the served simulator"
    );
    assert_eq!(report["scene_graph_checked"], false);
    assert_eq!(report["collisions"], serde_json::json!([]), "{report}");
    let calls = report["tool_calls"].as_array().expect("tool calls");
    for tool in ["pick_object", "place_object"] {
        assert!(
            calls.iter().any(|c| c["name"] == tool && c["ok"] == true),
            "{tool} over ROS 2: {report}"
        );
    }
    assert!(
        serve_out.contains("the goal holds") && serve_out.contains("server exit 0"),
        "{serve_out}{serve_err}"
    );
}

/// `bench paper --robot ros2`: each trial's simulator served over ROS 2 in process (two at once,
/// each on a DDS domain of its own) reaches the goals the in-process simulator reaches.
#[test]
fn bench_paper_over_ros2_completes_the_reference_plans() {
    let dir = tempfile::tempdir().expect("temporary directory");
    let script = r#"exec "$0" bench paper --robot ros2 --planner oracle --experiments exp1a,exp1c --trials 2 --jobs 2 --json --out "$1/paper""#;
    let output = in_own_network(script, dir.path());
    assert!(output.status.success(), "{}", text(&output.stderr));
    let summary: serde_json::Value =
        serde_json::from_str(&text(&output.stdout)).expect("one JSON object");
    for id in ["exp1a", "exp1c"] {
        let e = &summary["experiments"][id];
        assert_eq!(e["tcr"], 1.0, "{id}: {summary}");
        assert_eq!(e["collisions"], 0, "{id}: {summary}");
    }
}
