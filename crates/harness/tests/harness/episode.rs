//! Episodes on the simulator: every scenario's reference plan, run through the interaction
//! layer's toolbox, completes its goal and leaves a correct scene graph.

use graspgraph_harness::episode::{Driver, EpisodeReport, EpisodeSpec, run_episode};
use graspgraph_sim::scenario::{InitialGraph, Scenario};

/// An embedded scenario with its own initial graph given, whatever the file asks.
fn given(id: &str) -> Scenario {
    let mut scenario = Scenario::embedded(id).expect("embedded scenario");
    scenario.initial_graph = InitialGraph::Given;
    scenario
}

fn reference_run(id: &str, seed: u64) -> graspgraph_harness::episode::EpisodeReport {
    let scenario = Scenario::embedded(id).expect("embedded scenario");
    run_episode(EpisodeSpec::new(scenario, seed), Driver::reference_plan()).expect("episode runs")
}

fn reference_run_on(
    id: &str,
    seed: u64,
    obstacles: graspgraph_interaction::Obstacles,
) -> EpisodeReport {
    let scenario = Scenario::embedded(id).expect("embedded scenario");
    let mut spec = EpisodeSpec::new(scenario, seed);
    spec.obstacles = obstacles;
    run_episode(spec, Driver::reference_plan()).expect("episode runs")
}

/// What went wrong with a reference run, if it did not complete with a right scene graph and
/// without touching anything.
fn reference_fault(id: &str, r: &EpisodeReport) -> Option<String> {
    (r.completed != Some(true) || !r.scene_graph_correct || !r.collisions.is_empty()).then(|| {
        format!(
            "{id}: completed={:?} ending={} msg={} unmet={:?} sg={:?} collisions={:?}",
            r.completed, r.ending, r.final_message, r.unmet, r.scene_graph_errors, r.collisions
        )
    })
}

/// On the simulator's ground truth every reference plan completes without the arm, the gripper
/// or the held body touching anything on the way.
#[test]
fn reference_plans_complete_with_a_correct_scene_graph_and_no_collision() {
    let failures: Vec<String> = graspgraph_sim::scenario::EMBEDDED_IDS
        .iter()
        .filter_map(|id| {
            let r = reference_run(id, 1);
            reference_fault(id, &r)
        })
        .collect();
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Scenarios whose reference plan does not yet complete on perceived obstacles (seed 1): exp3a
/// packs three fruits into a round box more tightly than the perceived walls and fruit boxes
/// allow; in exp3c the toolbox lid comes to rest off the box. Unfinished: see ARCHITECTURE.md.
const NOT_YET_ON_PERCEIVED: [&str; 2] = ["exp3a", "exp3c"];

/// On what the camera saw, the reference plans complete and nothing is touched.
#[test]
fn on_perceived_obstacles_reference_plans_complete_without_a_collision() {
    let failures: Vec<String> = graspgraph_sim::scenario::EMBEDDED_IDS
        .iter()
        .filter(|id| !NOT_YET_ON_PERCEIVED.contains(id))
        .filter_map(|id| {
            let perceived = graspgraph_interaction::Obstacles::Perceived(
                graspgraph_perception::ObstacleConfig::default(),
            );
            reference_fault(id, &reference_run_on(id, 1, perceived))
        })
        .collect();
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
        _state: &graspgraph_cognitive::SymbolicState,
        _tools: &graspgraph_cognitive::ToolSet,
    ) -> Result<graspgraph_interaction::PlannedTask, String> {
        Err("no planner in this test".into())
    }
}

/// A model that only ever picks the orange, with a planner that refuses.
fn picks_the_orange_without_a_planner() -> Driver {
    Driver::model(
        Box::new(Repeating {
            name: "pick_object",
            arguments: r#"{"object_name": "orange"}"#,
        }),
        Box::new(NoPlanner),
    )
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
        _state: &graspgraph_cognitive::SymbolicState,
        _tools: &graspgraph_cognitive::ToolSet,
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
        plan: graspgraph_harness::episode::reference_plan(&trial),
        calls: calls.clone(),
    };
    let arguments = serde_json::json!({ "request_from_user": request }).to_string();
    let driver = Driver::model(
        Box::new(Repeating {
            name: "plan_using_advanced_llm",
            arguments: Box::leak(arguments.into_boxed_str()),
        }),
        Box::new(planner),
    );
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

/// exp3c with the oracle's ground-truth scan, a model repeating one scan of `targets`.
fn oracle_scan_of(targets: &str) -> EpisodeReport {
    let scenario = Scenario::embedded("exp3c").expect("embedded scenario");
    let driver = Driver::model(
        Box::new(Repeating {
            name: "scan_and_update_coordinates_in_scene_graph",
            arguments: Box::leak(format!(r#"{{"targets_to_scan": {targets}}}"#).into_boxed_str()),
        }),
        Box::new(NoPlanner),
    );
    let mut spec = EpisodeSpec::new(scenario, 1);
    spec.perception = graspgraph_harness::episode::PerceptionMode::Oracle;
    run_episode(spec, driver).expect("episode runs")
}

#[test]
fn a_scan_of_what_a_closed_box_hides_is_refused_naming_the_lid() {
    let r = oracle_scan_of(r#"["lemon", "apple"]"#);
    let scan = r
        .tool_calls
        .iter()
        .find(|c| c.name == "scan_and_update_coordinates_in_scene_graph")
        .expect("the model scanned");
    // The lemon lies in the closed toolbox: the rules refuse before the camera moves.
    assert!(!scan.ok, "{scan:?}");
    assert!(
        scan.result.contains("lemon") && scan.result.contains("toolbox_lid"),
        "{scan:?}"
    );
    assert_eq!(
        r.final_graph.node("apple").map(|n| n.coordinates),
        Some(None),
        "the refused scan wrote nothing"
    );
}

#[test]
fn the_oracle_scan_reports_ground_truth() {
    let r = oracle_scan_of(r#"["apple"]"#);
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
    let driver = Driver::model(
        Box::new(Repeating {
            name: "pick_object",
            arguments: r#"{"object_name": "red_block"}"#,
        }),
        Box::new(NoPlanner),
    );
    let mut spec = EpisodeSpec::new(scenario, 1);
    spec.confirmer = Box::new(Declines);
    let r = run_episode(spec, driver).expect("episode runs");
    assert_eq!(r.ending, "declined", "{}", r.final_message);
    assert!(r.graph_generation.is_none(), "nothing was generated");
    assert!(r.tool_calls.is_empty() && r.plans.is_empty());
    assert!(!r.goal_met);
}

#[test]
fn every_embedded_reference_plan_passes_the_cognitive_verifier() {
    for scenario in Scenario::all_embedded().expect("embedded scenarios") {
        graspgraph_harness::episode::check_reference_plans(&scenario)
            .unwrap_or_else(|e| panic!("{e}"));
    }
}

#[test]
fn a_reference_plan_breaking_the_rules_is_refused_naming_the_step() {
    // exp1c's plan without its scan: the screwdriver is picked without coordinates.
    let text = include_str!("../../../sim/scenarios/exp1c.toml").replacen(
        "name = \"scan_and_update_coordinates_in_scene_graph\"\narguments = { targets_to_scan = [\"screwdriver\"] }",
        "name = \"ask_vqa_vlm\"\narguments = { query_to_vlm = \"Is there a screwdriver?\" }",
        1,
    );
    let scenario = Scenario::from_toml_str(&text, "plan.toml").expect("parses");
    scenario.validate().expect("the world is fine");
    let error = graspgraph_harness::episode::check_reference_plans(&scenario)
        .expect_err("a pick without coordinates");
    assert!(
        error.contains("reference_plan[1]") && error.contains("screwdriver"),
        "{error}"
    );
}

/// A model that sends the given tool calls one per turn, then says it is done.
struct Sequence(std::collections::VecDeque<(String, String)>);

impl graspgraph_providers::ChatModel for Sequence {
    fn complete(
        &mut self,
        _request: &graspgraph_providers::ChatRequest,
    ) -> Result<graspgraph_providers::ChatResponse, graspgraph_providers::ProviderError> {
        let message = match self.0.pop_front() {
            Some((name, arguments)) => graspgraph_providers::Message::assistant_tool_calls(vec![
                graspgraph_providers::ToolCallRequest {
                    id: "call".into(),
                    name,
                    arguments,
                },
            ]),
            None => graspgraph_providers::Message::assistant("Done."),
        };
        Ok(graspgraph_providers::ChatResponse {
            message,
            usage: graspgraph_providers::Usage::default(),
            latency_s: 0.0,
            model: "sequence".into(),
        })
    }

    fn name(&self) -> String {
        "sequence".into()
    }
}

/// Where a place's answer says the object came to rest: "... updated: X: old -> PARENT (...".
fn came_to_rest(answer: &str) -> Option<(String, String)> {
    let (_, change) = answer.split_once("Scene graph updated: ")?;
    let (object, rest) = change.split_once(": ")?;
    let (_, rest) = rest.split_once(" -> ")?;
    let (parent, _) = rest.split_once(" (")?;
    Some((object.to_owned(), parent.to_owned()))
}

/// A seeded random call over a scene: mostly picks, places and scans of the graph's nodes (and
/// a name that is none), sometimes an edit, a point added with literal coordinates, a question.
fn random_step(
    rng: &mut impl rand::Rng,
    names: &[String],
    tools: &graspgraph_cognitive::ToolSet,
) -> graspgraph_cognitive::Step {
    use graspgraph_cognitive::{Step, ToolName};
    use serde_json::json;
    fn name(rng: &mut impl rand::Rng, names: &[String]) -> String {
        if rng.random_bool(0.05) {
            "no_such_thing".to_owned()
        } else {
            names[rng.random_range(0..names.len())].clone()
        }
    }
    loop {
        let step = match rng.random_range(0..20) {
            0..=5 => Step::new(
                ToolName::PickObject,
                json!({"object_name": name(rng, names)}),
            ),
            6..=10 => Step::new(
                ToolName::PlaceObject,
                json!({"place_position_name": name(rng, names)}),
            ),
            11..=13 => Step::new(
                ToolName::ScanAndUpdateCoordinatesInSceneGraph,
                json!({"targets_to_scan": [name(rng, names), name(rng, names)]}),
            ),
            14 => Step::new(
                ToolName::GetCurrentPositionOfVisibleApriltags,
                json!({"trigger": true}),
            ),
            15 => Step::new(
                ToolName::AskVqaVlm,
                json!({"query_to_vlm": "How many objects are on the table?"}),
            ),
            16 => {
                let x = rng.random_range(-0.3..0.3);
                Step::new(
                    ToolName::AddObjectToScenegraph,
                    json!({"object_name": format!("spot_{}", rng.random_range(0..3)),
                           "affordance": ["location"], "position_in_cartesian_space": "on the table",
                           "things_to_know": "a free spot", "coordinates": [x, -0.55, 0.0], "contains": []}),
                )
            }
            17 => Step::new(
                ToolName::EditScenegraph,
                json!({"node_name": name(rng, names), "attribute_name": "things_to_know", "value": "seen"}),
            ),
            18 => Step::new(ToolName::PickObject, json!({"object_name": "{{step_1}}"})),
            _ => Step::new(ToolName::PlaceObject, json!({"place_position_name": 3})),
        };
        if tools.contains(step.tool) {
            return step;
        }
    }
}

#[test]
fn the_gate_on_the_simulator_refuses_exactly_what_the_verifier_refuses() {
    use graspgraph_cognitive::SymbolicState;
    use rand::SeedableRng;
    let mut compared = 0;
    let mut refusals = 0;
    for id in ["exp1c", "exp2b", "exp3a", "exp3c"] {
        let scenario = given(id);
        for seed in 0..4_u64 {
            let trial = scenario.trial(0, seed).expect("lays out");
            let tools = graspgraph_harness::episode::offered_tools(&trial);
            let names: Vec<String> = trial.scene_graph.names().map(str::to_owned).collect();
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed * 7 + 1);
            let mut steps: Vec<graspgraph_cognitive::Step> = Vec::new();
            while steps.len() < 30 {
                let step = random_step(&mut rng, &names, &tools);
                // A repeated failing call would end the run as stuck.
                if steps.last() != Some(&step) {
                    steps.push(step);
                }
            }
            let calls = steps
                .iter()
                .map(|s| {
                    let arguments = serde_json::Value::Object(s.arguments.clone()).to_string();
                    (s.tool.as_str().to_owned(), arguments)
                })
                .collect();
            let driver = Driver::model(Box::new(Sequence(calls)), Box::new(NoPlanner));
            let mut spec = EpisodeSpec::new(scenario.clone(), seed);
            spec.perception = graspgraph_harness::episode::PerceptionMode::Oracle;
            let report = run_episode(spec, driver).expect("episode runs");
            // The opening plan call (this planner refuses) comes first.
            let records = &report.tool_calls[1..];
            let mut verifier = SymbolicState::new(trial.scene_graph.clone());
            for (k, (step, record)) in steps.iter().zip(records).enumerate() {
                let at = format!("{id} seed {seed} step {}: {}", k + 1, record.name);
                match verifier.apply(step) {
                    Err(violation) => {
                        assert!(
                            !record.ok && record.refused_by_rules,
                            "{at}: the verifier refuses ({violation}), the gate said: {}",
                            record.result
                        );
                        assert_eq!(record.result, violation.to_string(), "{at}");
                        refusals += 1;
                    }
                    Ok(_) => {
                        assert!(
                            !record.refused_by_rules,
                            "{at}: the verifier admits it, the gate refused: {}",
                            record.result
                        );
                        // The robot did otherwise than planned (a failed grasp, a roll):
                        // the two states part here.
                        let rolled = came_to_rest(&record.result)
                            .is_some_and(|(object, on)| verifier.resting_on(&object) != Some(&on));
                        if !record.ok || rolled {
                            break;
                        }
                    }
                }
                compared += 1;
            }
        }
    }
    assert!(compared >= 100, "only {compared} steps compared");
    assert!(refusals >= 40, "only {refusals} refusals compared");
}

#[test]
fn the_symbolic_planner_plans_every_paper_scene_with_a_verified_plan() {
    use graspgraph_cognitive::{SymbolicState, plan_to_goal, verify};
    let mut failures = Vec::new();
    for id in graspgraph_sim::scenario::EMBEDDED_IDS {
        let scenario = Scenario::embedded(id).expect("embedded scenario");
        for configuration in 0..scenario.configurations.len().max(1) {
            let trial = scenario.trial(configuration, 3).expect("lays out");
            let tools = graspgraph_harness::episode::offered_tools(&trial);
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
    goal: graspgraph_harness::episode::GoalSource,
) -> graspgraph_harness::episode::EpisodeReport {
    let scenario = Scenario::embedded(id).expect("embedded scenario");
    run_episode(EpisodeSpec::new(scenario, seed), Driver::symbolic(goal)).expect("episode runs")
}

#[test]
fn the_symbolic_driver_with_the_oracle_goal_sorts_and_closes_exp3b() {
    let r = symbolic_run("exp3b", 1, graspgraph_harness::episode::GoalSource::Oracle);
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
fn the_symbolic_driver_opens_sorts_and_closes_exp3c_with_the_lid_put_aside() {
    // Layouts in which the lid's spot once lay over the apple (it toppled there) or beside the
    // robot's base (the lid then hit the shoulder when carried): the spot must have room for the
    // whole lid, away from the other objects and the robot.
    for seed in [
        8_203_526_170_400_874_635,
        8_446_390_002_926_340_665,
        17_832_004_024_220_337_107,
    ] {
        let r = symbolic_run(
            "exp3c",
            seed,
            graspgraph_harness::episode::GoalSource::Oracle,
        );
        assert_eq!(
            r.completed,
            Some(true),
            "seed {seed}: ending {} ({}); unmet {:?}",
            r.ending,
            r.final_message,
            r.unmet
        );
        assert!(
            r.scene_graph_correct,
            "seed {seed}: {:?}",
            r.scene_graph_errors
        );
        let failed: Vec<&str> = r
            .tool_calls
            .iter()
            .filter(|c| !c.ok)
            .map(|c| c.name.as_str())
            .collect();
        assert!(failed.is_empty(), "seed {seed}: failed calls {failed:?}");
    }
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
        graspgraph_harness::episode::GoalSource::Given(goal),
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
        graspgraph_harness::episode::GoalSource::Given(goal),
    );
    assert_eq!(r.ending, "goal_already_met");
    assert!(
        r.final_message.contains("already holds"),
        "{}",
        r.final_message
    );
    assert_eq!(r.tool_calls.len(), 1, "only the planner was called");
}

/// Answers no question: every request below states everything by itself.
struct NoQuestions;

impl graspgraph_cognitive::goal::QuestionAnswerer for NoQuestions {
    fn answer(
        &mut self,
        question: &graspgraph_cognitive::goal::Question,
    ) -> Result<String, graspgraph_cognitive::goal::AnswerError> {
        panic!("asked {}", question.text)
    }

    fn name(&self) -> String {
        "no questions".into()
    }
}

fn request_run(id: &str, request: &str) -> EpisodeReport {
    let mut spec = EpisodeSpec::new(given(id), 2);
    spec.request = Some(request.into());
    let driver = Driver::symbolic(graspgraph_harness::episode::GoalSource::Request(Box::new(
        NoQuestions,
    )));
    run_episode(spec, driver).expect("episode runs")
}

#[test]
fn a_request_read_as_a_goal_is_planned_and_run_by_code() {
    // A phrasing of our own: the goal route reads it, plans it and runs it.
    let r = request_run(
        "exp1a",
        "Could you set the orange down between the yarn and the apple?",
    );
    assert!(
        r.goal_met,
        "{} ({}); unmet {:?}",
        r.ending, r.final_message, r.unmet
    );
    assert_eq!(r.ending, "plan_done", "{}", r.final_message);
    let words = r.goal.expect("the goal in words");
    assert!(words.contains("orange between"), "{words}");
    assert!(r.scene_graph_correct, "{:?}", r.scene_graph_errors);
}

#[test]
fn a_request_naming_nothing_in_the_scene_moves_nothing() {
    let r = request_run("exp1c", "Put the unicorn into the container");
    assert_eq!(r.ending, "goal_failed", "{}", r.final_message);
    assert!(
        r.final_message.contains("Nothing was moved"),
        "{}",
        r.final_message
    );
    assert!(r.tool_calls.is_empty(), "{:?}", r.tool_calls);
}

/// Knows which objects are fruit and cannot see.
struct KnowsFruit;

impl graspgraph_cognitive::goal::QuestionAnswerer for KnowsFruit {
    fn answer(
        &mut self,
        question: &graspgraph_cognitive::goal::Question,
    ) -> Result<String, graspgraph_cognitive::goal::AnswerError> {
        if question.visual {
            return Err(graspgraph_cognitive::goal::AnswerError::CannotSee {
                answerer: self.name(),
                question: question.text.clone(),
            });
        }
        let fruit = ["apple", "orange", "peach", "lemon"].contains(&question.subject.as_str());
        // A kind ("fruit" / "vegetable" / ...) or a yes / no on membership.
        let answer = match (fruit, question.options.iter().any(|o| o == "fruit")) {
            (true, true) => "fruit",
            (false, true) => "vegetable",
            (true, false) => "yes",
            (false, false) => "no",
        };
        assert!(question.options.iter().any(|o| o == answer), "{question:?}");
        Ok(answer.to_owned())
    }

    fn name(&self) -> String {
        "the script".into()
    }
}

#[test]
fn which_member_lies_apart_is_asked_of_the_vlm_when_the_graph_has_no_coordinates() {
    // exp1b2's graph gives no coordinates: only the camera can tell which fruit lies apart.
    let mut spec = EpisodeSpec::new(given("exp1b2"), 3);
    spec.request =
        Some("One of the fruits sits off on its own: put it with the other fruits".into());
    let driver = Driver::symbolic(graspgraph_harness::episode::GoalSource::Request(Box::new(
        KnowsFruit,
    )));
    let r = run_episode(spec, driver).expect("episode runs");
    let words = r.goal.clone().expect("the goal in words");
    assert!(words.contains("asked the VLM): lemon"), "{words}");
    assert!(
        r.goal_met,
        "{} ({}); unmet {:?}",
        r.ending, r.final_message, r.unmet
    );
    assert!(r.scene_graph_correct, "{:?}", r.scene_graph_errors);
}

/// Raises the run's stop request once a given tool has reported (an interruption at a known
/// moment).
struct StopAfter {
    tool: &'static str,
    stop: graspgraph_providers::Stop,
}

impl graspgraph_interaction::Progress for StopAfter {
    fn report(&self, event: &graspgraph_interaction::Event<'_>) {
        if let graspgraph_interaction::Event::ToolFinished { name, ok: true, .. } = event
            && *name == self.tool
        {
            self.stop.raise();
        }
    }
}

/// An episode interrupted with the orange in the gripper is continued from its out folder: the
/// pick is redone on a fresh simulator, the orange put back where it was picked, the table
/// scanned again, and the goal planned and met.
#[test]
fn an_episode_interrupted_while_holding_is_resumed_to_the_goal() {
    use graspgraph_harness::episode::GoalSource;
    let out = tempfile::tempdir().expect("temporary directory");
    let stop = graspgraph_providers::Stop::new();
    let mut spec = EpisodeSpec::new(given("exp1a"), 1);
    spec.out_dir = Some(out.path().to_owned());
    spec.stop = stop.clone();
    spec.progress = std::sync::Arc::new(StopAfter {
        tool: "pick_object",
        stop,
    });
    let first = run_episode(spec, Driver::symbolic(GoalSource::Oracle)).expect("episode runs");
    assert_eq!(first.ending, "interrupted", "{}", first.final_message);
    assert!(!first.goal_met);
    let last = first.tool_calls.last().expect("calls");
    assert_eq!(last.name, "pick_object", "nothing ran after the stop");

    let mut spec = EpisodeSpec::new(given("exp1a"), 1);
    spec.out_dir = Some(out.path().to_owned());
    spec.resume = true;
    let resumed = run_episode(spec, Driver::symbolic(GoalSource::Oracle)).expect("episode resumes");
    assert!(resumed.goal_met, "{}: {:?}", resumed.ending, resumed.unmet);
    let report = resumed.resumed.as_ref().expect("a resumed episode");
    assert_eq!(
        report.motions_redone,
        vec!["pick_object(orange)".to_string()]
    );
    let names: Vec<&str> = resumed.tool_calls.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(
        &names[..3],
        &[
            "add_object_to_scenegraph",
            "place_object",
            "scan_and_update_coordinates_in_scene_graph"
        ],
        "put back, then look again: {names:?}"
    );
    assert!(
        resumed.scene_graph_correct,
        "{:?}",
        resumed.scene_graph_errors
    );
}
