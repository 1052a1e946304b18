//! The paper's benchmark: a small oracle suite writes every output with the expected schema,
//! gives the same results whatever the number of jobs, and the metrics add up.

use graspgraph_bench::paper::{
    CSV_HEADER, PaperError, Planning, SuiteResults, SuiteSettings, TrialResult, rate, run_suite,
    summarise, summary_json, table_markdown, trial_seed, write_outputs,
};
use std::collections::BTreeMap;

fn small(jobs: usize) -> SuiteSettings {
    SuiteSettings {
        experiments: vec!["exp1a".into(), "exp2a".into()],
        trials: Some(2),
        seed: 7,
        jobs,
        ..SuiteSettings::paper()
    }
}

/// The results without the wall-clock figures and the job count, which may differ.
fn timeless(mut r: SuiteResults) -> SuiteResults {
    r.wall_s = 0.0;
    r.jobs = 0;
    for e in &mut r.experiments {
        for t in &mut e.results {
            t.seconds = 0.0;
        }
    }
    r
}

#[test]
fn small_oracle_suite_is_reproducible_and_writes_every_output() {
    let one = run_suite(&small(1), &Planning::Oracle).expect("suite runs");
    let two = run_suite(&small(2), &Planning::Oracle).expect("suite runs");
    assert_eq!(timeless(one.clone()), timeless(two));

    assert_eq!(one.planner, "oracle");
    let ids: Vec<&str> = one.experiments.iter().map(|e| e.id.as_str()).collect();
    assert_eq!(ids, ["exp1a", "exp2a"]);
    for e in &one.experiments {
        assert_eq!(e.trials, 2);
        let indices: Vec<usize> = e.results.iter().map(|r| r.index).collect();
        assert_eq!(indices, [0, 1]);
        assert_eq!(e.tcr, rate(e.results.iter().map(|r| r.tcr)));
        // The reference plan is the plan verified for the oracle: it must be feasible.
        assert_eq!(e.pf, 1.0, "{:?}", e.results);
        for r in &e.results {
            assert_eq!(r.seed, trial_seed(7, &e.id, r.index));
            assert_eq!(r.failure.is_none(), r.pf && r.tcr && r.sgh, "{r:?}");
            assert!(r.tool_calls > 0);
        }
    }

    let dir = tempfile::tempdir().expect("temp dir");
    write_outputs(&one, dir.path()).expect("outputs written");
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("results.json")).expect("results.json"),
    )
    .expect("valid JSON");
    let trial = &json["experiments"][0]["results"][1];
    for field in [
        "pf",
        "tcr",
        "sgh",
        "failure",
        "tool_calls",
        "usage",
        "seconds",
    ] {
        assert!(
            trial.get(field).is_some(),
            "results.json trial lacks {field}"
        );
    }
    assert_eq!(json["experiments"][1]["paper"]["label"], "II-A");

    let csv = std::fs::read_to_string(dir.path().join("results.csv")).expect("results.csv");
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines[0], CSV_HEADER);
    assert_eq!(lines.len(), 5);
    assert!(lines[1].starts_with("exp1a,0,"));
    assert!(lines[4].starts_with("exp2a,1,"));

    let table = std::fs::read_to_string(dir.path().join("table.md")).expect("table.md");
    assert!(table.contains("| Exp. | PF (%) | TCR (%) | SGH (%) | Exp. |"));
    assert!(table.contains("| I-A | 100 (100) |"), "{table}");
    assert!(table.contains("| I-B1 | – (100) | – (20) |"), "{table}");

    let png = image::open(dir.path().join("table.png")).expect("a readable PNG");
    assert_eq!((png.width(), png.height()), (1200, 960));
    let rgb = png.to_rgb8();
    let ours_bar = rgb.pixels().filter(|p| p.0 == [31, 119, 180]).count();
    assert!(
        ours_bar > 1000,
        "the chart has bars of ours ({ours_bar} px)"
    );

    let summary = summary_json(&one);
    assert_eq!(summary["experiments"]["exp2a"]["trials"], 2);
    assert!(summary["wall_s"].as_f64().is_some_and(|w| w > 0.0));
}

fn trial(pf: bool, tcr: bool, sgh: bool) -> TrialResult {
    TrialResult {
        experiment: "exp3b".into(),
        index: 0,
        seed: 1,
        configuration: "default".into(),
        request: "Organize the table".into(),
        pf,
        tcr,
        sgh,
        generated_graph: None,
        ending: "finished".into(),
        failure: (!(pf && tcr && sgh)).then(|| "tcr: a \"quoted\" reason".into()),
        tool_calls: 3,
        tool_calls_failed: 0,
        collisions: 0,
        usage: BTreeMap::new(),
        seconds: 1.0,
    }
}

#[test]
fn rates_are_fractions_of_trials_and_tables_show_ours_beside_the_paper() {
    assert_eq!(rate([true, false, true, true]), 0.75);
    assert_eq!(rate([]), 0.0);
    let e = summarise(
        "exp3b",
        vec![
            TrialResult {
                generated_graph: Some(true),
                ..trial(true, true, true)
            },
            TrialResult {
                generated_graph: Some(false),
                ..trial(true, false, true)
            },
            trial(false, false, true),
            trial(true, true, false),
        ],
    );
    assert_eq!((e.trials, e.pf, e.tcr, e.sgh), (4, 0.75, 0.5, 0.75));
    assert_eq!(
        e.generated_graphs,
        Some(0.5),
        "of the two trials that generated"
    );
    assert_eq!(e.label, "III-B");
    let results = SuiteResults {
        planner: "llm".into(),
        goal: None,
        executor: "model".into(),
        robot: "sim".into(),
        obstacles: "static".into(),
        perception: "vlm".into(),
        initial_graph: "scenario".into(),
        seed: 0,
        jobs: 1,
        experiments: vec![e],
        wall_s: 2.0,
    };
    let table = table_markdown(&results);
    assert!(
        table.contains("| III-B | 75 (95) | 50 (75) | 75 (100) |"),
        "{table}"
    );
    assert!(table.contains("## Failed trials"));
    assert!(table.contains("Planner llm, executor model,"), "{table}");
    assert!(
        table.contains("right against ground truth: III-B 50 % of 2."),
        "{table}"
    );
    let csv = graspgraph_bench::paper::csv(&results);
    assert!(csv.contains(",\"tcr: a \"\"quoted\"\" reason\"\n"), "{csv}");
}

#[test]
fn an_oracle_perception_suite_completes() {
    let settings = SuiteSettings {
        experiments: vec!["exp1a".into(), "exp3c".into()],
        trials: Some(1),
        perception: graspgraph_harness::episode::PerceptionMode::Oracle,
        // Perceived obstacles do not yet complete exp3c (see ARCHITECTURE.md); this measures
        // perception alone.
        obstacles: graspgraph_interaction::Obstacles::GroundTruth,
        ..SuiteSettings::paper()
    };
    let results = run_suite(&settings, &Planning::Oracle).expect("suite runs");
    assert_eq!(results.perception, "oracle");
    for e in &results.experiments {
        assert_eq!((e.tcr, e.sgh), (1.0, 1.0), "{:?}", e.results);
    }
}

#[test]
fn the_oracle_planner_is_always_given_the_scenarios_graph() {
    let settings = SuiteSettings {
        experiments: vec!["exp1a".into()],
        trials: Some(1),
        initial_graph: Some(graspgraph_sim::scenario::InitialGraph::Generated),
        ..SuiteSettings::paper()
    };
    let results = run_suite(&settings, &Planning::Oracle).expect("suite runs");
    assert_eq!(results.initial_graph, "generated");
    let e = &results.experiments[0];
    assert_eq!(
        e.generated_graphs, None,
        "its plan names the scenario's nodes"
    );
    assert_eq!((e.pf, e.tcr, e.sgh), (1.0, 1.0, 1.0), "{:?}", e.results);
}

#[test]
fn trial_seeds_depend_on_suite_seed_experiment_and_index_only() {
    let a = trial_seed(0, "exp1a", 0);
    assert_eq!(a, trial_seed(0, "exp1a", 0));
    assert_ne!(a, trial_seed(0, "exp1a", 1));
    assert_ne!(a, trial_seed(0, "exp1b1", 0));
    assert_ne!(a, trial_seed(1, "exp1a", 0));
}

#[test]
fn unknown_and_repeated_experiments_are_refused() {
    let mut settings = small(1);
    settings.experiments = vec!["exp9".into()];
    let err = run_suite(&settings, &Planning::Oracle).expect_err("unknown id");
    assert!(matches!(err, PaperError::UnknownExperiment { .. }));
    assert!(err.to_string().contains("exp3c"));
    settings.experiments = vec!["exp1a".into(), "exp1a".into()];
    let err = run_suite(&settings, &Planning::Oracle).expect_err("repeated id");
    assert!(matches!(err, PaperError::Duplicate(_)));
}

#[test]
fn default_trial_counts_are_the_papers() {
    let settings = SuiteSettings::paper();
    assert_eq!(settings.experiments.len(), 10);
    assert_eq!(settings.trials_of("exp1a"), 10);
    assert_eq!(settings.trials_of("exp3b"), 20);
    assert_eq!(settings.trials_of("exp2b"), 5);
}
