//! Runs the built `graspgraph` binary on the scene-graph fixtures, and `graph generate` against
//! a loopback OpenAI-compatible server.

use std::path::PathBuf;
use std::process::{Command, Output};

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

#[test]
fn every_command_has_help() {
    for args in [
        vec!["--help"],
        vec!["graph", "--help"],
        vec!["graph", "validate", "--help"],
        vec!["graph", "show", "--help"],
        vec!["graph", "diff", "--help"],
        vec!["graph", "dot", "--help"],
        vec!["graph", "networkx", "--help"],
    ] {
        let output = graspgraph(&args);
        assert!(output.status.success(), "{args:?}");
        assert!(text(&output.stdout).contains("Usage:"), "{args:?}");
    }
}

#[test]
fn output_into_a_reader_that_stops_early_ends_quietly() {
    use std::io::Read;
    let mut child = Command::new(env!("CARGO_BIN_EXE_graspgraph"))
        .args(["scenario", "show", "exp3b"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("the graspgraph binary runs");
    let mut first = [0u8; 16];
    child
        .stdout
        .take()
        .expect("piped")
        .read_exact(&mut first)
        .expect("some output");
    // The reader is gone (dropped above), as with `| head -c 16`.
    let output = child.wait_with_output().expect("it ends");
    assert!(output.status.success(), "{}", text(&output.stderr));
    assert!(!text(&output.stderr).contains("panicked"));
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
