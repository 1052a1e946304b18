//! Episodes on the simulator: every scenario's reference plan, run through the interaction
//! layer's toolbox, completes its goal and leaves a correct scene graph.

use graspgraph_bench::episode::{Driver, EpisodeSpec, run_episode};
use graspgraph_sim::scenario::{InitialGraph, Scenario};

/// An embedded scenario with its own initial graph given, whatever the file asks.
fn given(id: &str) -> Scenario {
    let mut scenario = Scenario::embedded(id).expect("embedded scenario");
    scenario.initial_graph = InitialGraph::Given;
    scenario
}

fn reference_run(id: &str, seed: u64) -> graspgraph_bench::episode::EpisodeReport {
    let scenario = Scenario::embedded(id).expect("embedded scenario");
    run_episode(EpisodeSpec::new(scenario, seed), Driver::ReferencePlan).expect("episode runs")
}

#[test]
fn reference_plans_complete_with_a_correct_scene_graph() {
    let mut failures = Vec::new();
    for id in graspgraph_sim::scenario::EMBEDDED_IDS {
        let r = reference_run(id, 1);
        if r.completed != Some(true) || !r.scene_graph_correct {
            failures.push(format!(
                "{id}: completed={:?} ending={} msg={} unmet={:?} sg={:?}",
                r.completed, r.ending, r.final_message, r.unmet, r.scene_graph_errors
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// A model that always asks for the same tool call.
struct Repeating {
    name: &'static str,
    arguments: &'static str,
}

impl graspgraph_providers::ChatModel for Repeating {
    fn complete(
        &mut self,
        _request: &graspgraph_providers::ChatRequest,
    ) -> Result<graspgraph_providers::ChatResponse, graspgraph_providers::ProviderError> {
        let call = graspgraph_providers::ToolCallRequest {
            id: "call_1".into(),
            name: self.name.into(),
            arguments: self.arguments.into(),
        };
        Ok(graspgraph_providers::ChatResponse {
            message: graspgraph_providers::Message::assistant_tool_calls(vec![call]),
            usage: graspgraph_providers::Usage::default(),
            latency_s: 0.0,
            model: "repeating".into(),
        })
    }

    fn name(&self) -> String {
        "repeating".into()
    }
}

/// A planner that refuses every request.
struct NoPlanner;

impl graspgraph_interaction::TaskPlanner for NoPlanner {
    fn plan(
        &mut self,
        _request: &str,
        _graph: &graspgraph_scene_graph::SceneGraph,
        _tools: &graspgraph_cognitive::ToolSet,
        _holding: Option<&str>,
    ) -> Result<graspgraph_interaction::PlannedTask, String> {
        Err("no planner in this test".into())
    }
}

/// A model that only ever picks the orange, with a planner that refuses.
fn picks_the_orange_without_a_planner() -> Driver {
    Driver::Model {
        interaction: Box::new(Repeating {
            name: "pick_object",
            arguments: r#"{"object_name": "orange"}"#,
        }),
        planner: Box::new(NoPlanner),
    }
}

#[test]
fn a_model_repeating_a_refused_call_is_stopped_and_nothing_moves() {
    let scenario = given("exp1a");
    let driver = picks_the_orange_without_a_planner();
    let r = run_episode(EpisodeSpec::new(scenario, 1), driver).expect("episode runs");
    assert_eq!(r.ending, "stuck", "{}", r.final_message);
    // The loop's own planner call opens the run (this planner refuses), then the model's picks.
    let (plan, picks) = r.tool_calls.split_first().expect("calls were made");
    assert_eq!(plan.name, "plan_using_advanced_llm");
    assert!(!plan.ok && plan.result.contains("no planner"), "{plan:?}");
    assert_eq!(picks.len(), graspgraph_interaction::REPEATED_FAILURES);
    // The orange has no coordinates in exp1a's initial graph: every pick was refused.
    assert!(
        picks
            .iter()
            .all(|c| c.name == "pick_object" && !c.ok && c.result.contains("no coordinates")),
        "{picks:?}"
    );
    assert!(!r.goal_met);
    assert!(r.scene_graph_correct, "{:?}", r.scene_graph_errors);
}

/// A planner that answers every request with the scenario's reference plan and counts calls.
struct CountingPlanner {
    plan: graspgraph_cognitive::Plan,
    calls: std::sync::Arc<std::sync::atomic::AtomicUsize>,
}

impl graspgraph_interaction::TaskPlanner for CountingPlanner {
    fn plan(
        &mut self,
        _request: &str,
        _graph: &graspgraph_scene_graph::SceneGraph,
        _tools: &graspgraph_cognitive::ToolSet,
        _holding: Option<&str>,
    ) -> Result<graspgraph_interaction::PlannedTask, String> {
        self.calls.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        Ok(graspgraph_interaction::PlannedTask {
            plan: self.plan.clone(),
            text: self.plan.to_lines(),
        })
    }
}

#[test]
fn asking_the_planner_again_with_nothing_changed_is_refused_and_the_planner_is_asked_once() {
    let scenario = given("exp1a");
    let trial = scenario.trial(0, 1).expect("lays out");
    let request = trial.requests[1 % trial.requests.len()].clone();
    let calls = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let planner = CountingPlanner {
        plan: graspgraph_bench::episode::reference_plan(&trial).expect("a reference plan"),
        calls: calls.clone(),
    };
    let arguments = serde_json::json!({ "request_from_user": request }).to_string();
    let driver = Driver::Model {
        interaction: Box::new(Repeating {
            name: "plan_using_advanced_llm",
            arguments: Box::leak(arguments.into_boxed_str()),
        }),
        planner: Box::new(planner),
    };
    let mut spec = EpisodeSpec::new(scenario, 1);
    spec.request = Some(request);
    let r = run_episode(spec, driver).expect("episode runs");
    assert_eq!(r.ending, "stuck", "{}", r.final_message);
    assert_eq!(calls.load(std::sync::atomic::Ordering::SeqCst), 1);
    let (opening, again) = r.tool_calls.split_first().expect("calls were made");
    assert!(opening.ok, "{opening:?}");
    assert!(
        again
            .iter()
            .all(|c| !c.ok && c.result.contains("nothing changed")),
        "{again:?}"
    );
}

#[test]
fn oracle_perception_does_not_see_into_a_closed_box() {
    let scenario = Scenario::embedded("exp3c").expect("embedded scenario");
    let driver = Driver::Model {
        interaction: Box::new(Repeating {
            name: "scan_and_update_coordinates_in_scene_graph",
            arguments: r#"{"targets_to_scan": ["lemon", "apple"]}"#,
        }),
        planner: Box::new(NoPlanner),
    };
    let mut spec = EpisodeSpec::new(scenario, 1);
    spec.perception = graspgraph_bench::episode::PerceptionMode::Oracle;
    let r = run_episode(spec, driver).expect("episode runs");
    let scan = r
        .tool_calls
        .iter()
        .find(|c| c.name == "scan_and_update_coordinates_in_scene_graph")
        .expect("the model scanned");
    // The lemon lies in the closed toolbox; the apple on the table, where the world has it.
    assert!(scan.ok, "{scan:?}");
    assert!(
        scan.result
            .contains("not seen (hidden or absent, coordinates unchanged): lemon"),
        "{scan:?}"
    );
    let apple = r
        .final_graph
        .node("apple")
        .and_then(|n| n.coordinates)
        .expect("the apple was localised");
    let truth = Scenario::embedded("exp3c")
        .and_then(|s| s.trial(0, 1))
        .expect("lays out")
        .world
        .centroid("apple")
        .expect("an apple");
    assert!(
        (truth.coords - graspgraph_types::Point3::from(apple).coords).norm() < 1e-9,
        "{apple:?} vs {truth}"
    );
}

#[test]
fn a_model_that_writes_no_scene_graph_ends_the_episode_before_any_plan() {
    // exp1a has the models write its initial graph; this model only ever calls a tool.
    let scenario = Scenario::embedded("exp1a").expect("embedded scenario");
    assert_eq!(scenario.initial_graph, InitialGraph::Generated);
    let driver = picks_the_orange_without_a_planner();
    let r = run_episode(EpisodeSpec::new(scenario, 1), driver).expect("episode runs");
    assert_eq!(r.ending, "graph_generation_failed", "{}", r.final_message);
    assert!(
        r.final_message.contains("no JSON object"),
        "{}",
        r.final_message
    );
    let generation = r.graph_generation.as_ref().expect("generation was tried");
    assert!(!generation.ok && generation.score.is_none());
    assert!(r.tool_calls.is_empty() && r.plans.is_empty());
    assert!(!r.scene_graph_correct, "no graph is no correct graph");
    assert!(!r.goal_met);
}

/// A user who declines whatever is proposed.
struct Declines;

impl graspgraph_interaction::Confirmer for Declines {
    fn confirm(&mut self, _plan: &str) -> bool {
        false
    }
}

#[test]
fn declining_the_look_around_the_table_ends_the_episode_with_nothing_done() {
    let scenario = Scenario::embedded("exp2a").expect("embedded scenario");
    let driver = Driver::Model {
        interaction: Box::new(Repeating {
            name: "pick_object",
            arguments: r#"{"object_name": "red_block"}"#,
        }),
        planner: Box::new(NoPlanner),
    };
    let mut spec = EpisodeSpec::new(scenario, 1);
    spec.confirmer = Box::new(Declines);
    let r = run_episode(spec, driver).expect("episode runs");
    assert_eq!(r.ending, "declined", "{}", r.final_message);
    assert!(r.graph_generation.is_none(), "nothing was generated");
    assert!(r.tool_calls.is_empty() && r.plans.is_empty());
    assert!(!r.goal_met);
}

#[test]
fn the_symbolic_planner_plans_every_paper_scene_with_a_verified_plan() {
    use graspgraph_cognitive::{SymbolicState, plan_to_goal, verify};
    let mut failures = Vec::new();
    for id in graspgraph_sim::scenario::EMBEDDED_IDS {
        let scenario = Scenario::embedded(id).expect("embedded scenario");
        for configuration in 0..scenario.configurations.len().max(1) {
            let trial = scenario.trial(configuration, 3).expect("lays out");
            let tools = graspgraph_bench::episode::offered_tools(&trial).expect("paper tools");
            let state = SymbolicState::new(trial.scene_graph.clone());
            match plan_to_goal(&state, &trial.goal, &tools) {
                Ok(found) => {
                    let report = verify(&found.plan, &state, &tools, Some(&trial.goal));
                    if !report.planning_feasible() || found.motions() == 0 {
                        failures.push(format!(
                            "{id}/{}: {}",
                            trial.configuration,
                            report.feedback()
                        ));
                    }
                }
                Err(e) => failures.push(format!("{id}/{}: {e}", trial.configuration)),
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

fn symbolic_run(
    id: &str,
    seed: u64,
    goal: graspgraph_bench::episode::GoalSource,
) -> graspgraph_bench::episode::EpisodeReport {
    let scenario = Scenario::embedded(id).expect("embedded scenario");
    run_episode(EpisodeSpec::new(scenario, seed), Driver::Symbolic { goal }).expect("episode runs")
}

#[test]
fn the_symbolic_driver_with_the_oracle_goal_sorts_and_closes_exp3b() {
    let r = symbolic_run("exp3b", 1, graspgraph_bench::episode::GoalSource::Oracle);
    for c in &r.tool_calls {
        eprintln!(
            "DEBUG {} {} {} -> {}",
            c.name,
            c.arguments,
            c.ok,
            c.result.chars().take(200).collect::<String>()
        );
    }
    assert_eq!(
        r.completed,
        Some(true),
        "ending {} ({}); unmet {:?}",
        r.ending,
        r.final_message,
        r.unmet
    );
    assert!(r.scene_graph_correct, "{:?}", r.scene_graph_errors);
    assert_eq!(r.ending, "plan_done");
    assert!(!r.plans.is_empty());
    // No model chose a call: the first call is the planner, then the plan's own steps.
    assert_eq!(r.tool_calls[0].name, "plan_using_advanced_llm");
    let picks = r
        .tool_calls
        .iter()
        .filter(|c| c.name == "pick_object" && c.ok)
        .count();
    assert_eq!(picks, 7, "five objects, two lids");
}

#[test]
fn a_goal_naming_a_missing_node_ends_without_a_motion() {
    let goal = graspgraph_types::Predicate::Inside {
        object: "unicorn".into(),
        container: "container".into(),
    };
    let r = symbolic_run(
        "exp1c",
        1,
        graspgraph_bench::episode::GoalSource::Given(goal),
    );
    assert_eq!(r.ending, "no_plan");
    assert!(r.final_message.contains("`unicorn`"), "{}", r.final_message);
    assert!(r.tool_calls.iter().all(|c| c.name != "pick_object"));
}

#[test]
fn a_goal_already_met_moves_nothing_and_says_so() {
    let goal = graspgraph_types::Predicate::Not {
        predicate: Box::new(graspgraph_types::Predicate::Inside {
            object: "apple".into(),
            container: "container".into(),
        }),
    };
    let r = symbolic_run(
        "exp1c",
        1,
        graspgraph_bench::episode::GoalSource::Given(goal),
    );
    assert_eq!(r.ending, "goal_already_met");
    assert!(
        r.final_message.contains("already holds"),
        "{}",
        r.final_message
    );
    assert_eq!(r.tool_calls.len(), 1, "only the planner was called");
}
