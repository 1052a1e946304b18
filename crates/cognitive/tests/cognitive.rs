//! The cognitive layer end to end with a scripted reasoning model: plans requested, read, checked
//! against the symbolic tool model and repaired within the bound.

use std::collections::VecDeque;

use graspgraph_cognitive::{
    AttemptOutcome, Plan, PlanRequest, Planner, PlannerConfig, PlannerError, SymbolicState,
    ToolName, ToolSet, Violation, parse_plan, verify,
};
use graspgraph_providers::{
    ChatModel, ChatRequest, ChatResponse, Message, ProviderError, Role, Usage,
};
use graspgraph_scene_graph::SceneGraph;
use graspgraph_types::{Predicate, ToolCall};
use serde_json::json;

/// A chat model that answers with canned texts in order and records every request.
struct ScriptedModel {
    answers: VecDeque<Result<String, ProviderError>>,
    requests: Vec<ChatRequest>,
}

impl ScriptedModel {
    fn new(answers: impl IntoIterator<Item = &'static str>) -> Self {
        Self {
            answers: answers.into_iter().map(|a| Ok(a.to_owned())).collect(),
            requests: Vec::new(),
        }
    }
}

impl ChatModel for ScriptedModel {
    fn complete(&mut self, request: &ChatRequest) -> Result<ChatResponse, ProviderError> {
        self.requests.push(request.clone());
        let answer = self.answers.pop_front().unwrap_or_else(|| {
            Err(ProviderError::Replay {
                path: "script".into(),
                index: self.requests.len() - 1,
                message: "the script has no more answers".into(),
            })
        })?;
        Ok(ChatResponse {
            message: Message::assistant(answer),
            usage: Usage::default(),
            latency_s: 0.0,
            model: "scripted".into(),
        })
    }

    fn name(&self) -> String {
        "scripted".into()
    }
}

fn exp3a() -> SymbolicState {
    let graph = SceneGraph::from_json_str(include_str!("fixtures/exp3a_initial.json"))
        .expect("the paper's III-A graph is valid");
    SymbolicState::new(graph)
}

/// Skips the scan, so the pick has no coordinates.
const FLAWED: &str = r#"Here is my plan:
```json
{"steps": [
  {"tool": "pick_object", "arguments": {"object_name": "orange"}, "why": "fruit goes to the large box"},
  {"tool": "place_object", "arguments": {"place_position_name": "large_box"}, "why": "more fruits than vegetables"}
]}
```"#;

const REPAIRED: &str = r#"{"steps": [
  {"tool": "scan_and_update_coordinates_in_scene_graph", "arguments": {"targets_to_scan": ["orange"]}, "why": "localise first"},
  {"tool": "pick_object", "arguments": {"object_name": "orange"}, "why": "fruit"},
  {"tool": "place_object", "arguments": {"place_position_name": "large_box"}, "why": "fruits go in the large box"},
  {"tool": "edit_scenegraph", "arguments": {"node_name": "large_box", "attribute_name": "contains", "value": ["orange"]}, "why": "record it"}
]}"#;

/// Two violations: no scan, and a point query while holding.
const WORSE: &str = "1. pick_object(object_name=\"orange\")\n2. get_a_specific_coordinate_point_using_vlm(\"a free spot\")\n3. place_object(\"large_box\")";

fn request<'a>(state: &'a SymbolicState, tools: &'a ToolSet) -> PlanRequest<'a> {
    PlanRequest {
        request: "Put the orange in the large box",
        state,
        tools,
        context: None,
    }
}

#[test]
fn a_flawed_plan_is_sent_back_and_the_repair_is_taken() {
    let state = exp3a();
    let tools = ToolSet::vlm();
    let mut planner = Planner::new(
        ScriptedModel::new([FLAWED, REPAIRED]),
        PlannerConfig::default(),
    );
    let outcome = planner
        .plan(&request(&state, &tools))
        .expect("the repair is readable");
    assert!(outcome.report.is_feasible());
    assert_eq!(outcome.plan.steps.len(), 4);
    assert_eq!(
        outcome.plan.steps[0].tool,
        ToolName::ScanAndUpdateCoordinatesInSceneGraph
    );
    assert_eq!(outcome.attempts.len(), 2);
    assert_eq!(
        outcome.attempts[0].outcome,
        AttemptOutcome::Checked { violations: 1 }
    );
    let requests = &planner.model().requests;
    assert_eq!(requests.len(), 2);
    // The first request: system rules, worked examples, then the user request with tools and
    // graph, and the plan schema.
    let first = &requests[0].messages;
    let asked = first.len();
    assert_eq!(first[0].role, Role::System);
    assert!(first[asked - 1].text_content().contains("\"large_box\": {"));
    assert!(requests[0].response_format.is_some());
    // The repair request carries the model's answer and the violation, written for it.
    let repair = &requests[1].messages;
    assert_eq!(repair.len(), asked + 2);
    assert_eq!(repair[asked].role, Role::Assistant);
    assert_eq!(repair[asked].text_content(), FLAWED);
    let feedback = repair[asked + 1].text_content();
    assert!(feedback.contains("step 1: `orange` has no coordinates yet"));
    assert!(feedback.contains("send the whole corrected plan"));
}

#[test]
fn repairs_stop_at_the_bound_and_the_best_plan_is_returned() {
    let state = exp3a();
    let tools = ToolSet::vlm();
    let config = PlannerConfig {
        max_repairs: 2,
        ..PlannerConfig::default()
    };
    // Two violations, then one, then two again: the middle plan is the best.
    let mut planner = Planner::new(ScriptedModel::new([WORSE, FLAWED, WORSE, REPAIRED]), config);
    let outcome = planner
        .plan(&request(&state, &tools))
        .expect("plans were readable");
    assert_eq!(planner.model().requests.len(), 3, "1 answer + 2 repairs");
    assert_eq!(
        planner.model().answers.len(),
        1,
        "the 4th answer is never asked for"
    );
    assert_eq!(outcome.attempts.len(), 3);
    assert_eq!(outcome.plan, parse_plan(FLAWED).expect("readable"));
    assert_eq!(outcome.report.violations.len(), 1);
    assert!(!outcome.report.is_feasible());
    // No repair message follows the last answer.
    let asked = planner.model().requests[0].messages.len();
    assert_eq!(planner.model().requests[2].messages.len(), asked + 4);
}

#[test]
fn no_repairs_means_one_call() {
    let state = exp3a();
    let tools = ToolSet::vlm();
    let config = PlannerConfig {
        max_repairs: 0,
        ..PlannerConfig::default()
    };
    let mut planner = Planner::new(ScriptedModel::new([FLAWED, REPAIRED]), config);
    let outcome = planner.plan(&request(&state, &tools)).expect("readable");
    assert_eq!(planner.model().requests.len(), 1);
    assert_eq!(outcome.report.violations.len(), 1);
}

#[test]
fn unreadable_answers_are_answered_then_given_up_on() {
    let state = exp3a();
    let tools = ToolSet::vlm();
    let mut planner = Planner::new(
        ScriptedModel::new(["I would pick the orange.", "", "Let me think."]),
        PlannerConfig::default(),
    );
    match planner.plan(&request(&state, &tools)) {
        Err(PlannerError::NoPlan { attempts, .. }) => assert_eq!(attempts, 3),
        other => panic!("expected NoPlan, got {other:?}"),
    }
    let asked = planner.model().requests[0].messages.len();
    let second = &planner.model().requests[1].messages;
    assert!(
        second[asked + 1]
            .text_content()
            .starts_with("Your answer could not be read as a plan: no plan found")
    );
}

#[test]
fn a_model_failure_is_returned() {
    let state = exp3a();
    let tools = ToolSet::vlm();
    let mut model = ScriptedModel::new([]);
    model.answers.push_back(Err(ProviderError::Timeout {
        url: "http://127.0.0.1:1".into(),
        model: "planner".into(),
        timeout_secs: 1.0,
        attempts: 1,
    }));
    let mut planner = Planner::new(model, PlannerConfig::default());
    assert!(matches!(
        planner.plan(&request(&state, &tools)),
        Err(PlannerError::Model(ProviderError::Timeout { .. }))
    ));
}

#[test]
fn a_replan_shows_what_happened_and_starts_from_the_real_state() {
    let state = exp3a().with_stale(["small_box"]).with_holding("orange");
    let tools = ToolSet::vlm();
    let context = "pick_object(orange) succeeded; place_object(small_box) failed: no path";
    let replan = PlanRequest {
        context: Some(context),
        ..request(&state, &tools)
    };
    let mut planner = Planner::new(
        ScriptedModel::new([
            r#"[{"tool": "place_object", "arguments": {"place_position_name": "large_box"}}]"#,
        ]),
        PlannerConfig::default(),
    );
    let outcome = planner.plan(&replan).expect("readable");
    assert!(
        outcome.report.is_feasible(),
        "{}",
        outcome.report.feedback()
    );
    let messages = &planner.model().requests[0].messages;
    let situation = messages.last().expect("the situation").text_content();
    assert!(situation.contains(context));
    assert!(situation.contains("The gripper holds `orange` now."));
    assert!(situation.contains("coordinates are out of date: small_box."));
    // Placing onto the moved box would have needed it localised again.
    let stale = verify(
        &Plan::from_tool_calls(&[ToolCall::new(
            ToolName::PlaceObject,
            json!({"place_position_name": "small_box"}),
        )]),
        &state,
        &tools,
        None,
    );
    assert!(matches!(
        &stale.violations[0].1,
        Violation::StaleCoordinates {
            moved_at_step: 0,
            ..
        }
    ));
    assert!(stale.feedback().contains("was moved before this plan"));
}

/// An Exp. III-C-like episode in the scenario format (tool calls with placeholders): open the
/// closed toolbox via a point for its lid, sort, close both boxes.
#[test]
fn a_reference_plan_in_tool_calls_reaches_its_goal() {
    let graph = SceneGraph::from_json_str(include_str!("fixtures/closed_toolbox.json"))
        .expect("valid graph");
    let state = SymbolicState::new(graph);
    let call = |name: &str, arguments: serde_json::Value| {
        ToolCall::new(name.parse().expect("a tool of the paper"), arguments)
    };
    let edit = |node: &str, value: serde_json::Value| {
        call(
            "edit_scenegraph",
            json!({"node_name": node, "attribute_name": "contains", "value": value}),
        )
    };
    let calls = vec![
        call(
            "get_a_specific_coordinate_point_using_vlm",
            json!({"prompt_to_vlm": "the knob on the grey lid"}),
        ),
        call(
            "edit_scenegraph",
            json!({"node_name": "toolbox_lid", "attribute_name": "coordinates", "value": "{{step_1}}"}),
        ),
        call(
            "get_a_specific_coordinate_point_using_vlm",
            json!({"prompt_to_vlm": "a free spot for a lid"}),
        ),
        call(
            "add_object_to_scenegraph",
            json!({"object_name": "temporary_lid_spot", "affordance": ["placeable"], "position_in_cartesian_space": "Position is explicitly defined", "things_to_know": "Where the toolbox lid lies for now.", "coordinates": "{{step_3}}", "contains": []}),
        ),
        call("pick_object", json!({"object_name": "toolbox_lid"})),
        call(
            "place_object",
            json!({"place_position_name": "temporary_lid_spot"}),
        ),
        call(
            "edit_scenegraph",
            json!({"node_name": "toolbox_lid", "attribute_name": "coordinates", "value": "{{step_3}}"}),
        ),
        edit("toolbox", json!(["lemon"])),
        call(
            "scan_and_update_coordinates_in_scene_graph",
            json!({"targets_to_scan": ["lemon", "wrench", "apple"]}),
        ),
        call("pick_object", json!({"object_name": "lemon"})),
        call(
            "place_object",
            json!({"place_position_name": "food_items_box"}),
        ),
        call("pick_object", json!({"object_name": "apple"})),
        call(
            "place_object",
            json!({"place_position_name": "food_items_box"}),
        ),
        call("pick_object", json!({"object_name": "wrench"})),
        call("place_object", json!({"place_position_name": "toolbox"})),
        edit("food_items_box", json!(["lemon", "apple"])),
        edit("toolbox", json!(["wrench"])),
        call("pick_object", json!({"object_name": "toolbox_lid"})),
        call("place_object", json!({"place_position_name": "toolbox"})),
        call(
            "get_a_specific_coordinate_point_using_vlm",
            json!({"prompt_to_vlm": "the knob on the blue lid"}),
        ),
        call(
            "edit_scenegraph",
            json!({"node_name": "food_items_box_lid", "attribute_name": "coordinates", "value": "{{step_20}}"}),
        ),
        call("pick_object", json!({"object_name": "food_items_box_lid"})),
        call(
            "place_object",
            json!({"place_position_name": "food_items_box"}),
        ),
    ];
    let plan = Plan::from_tool_calls(&calls);
    let inside = |object: &str, container: &str| Predicate::Inside {
        object: object.into(),
        container: container.into(),
    };
    let closed = |container: &str| Predicate::Closed {
        container: container.into(),
    };
    let goal = Predicate::All {
        predicates: vec![
            inside("lemon", "food_items_box"),
            inside("apple", "food_items_box"),
            inside("wrench", "toolbox"),
            closed("toolbox"),
            closed("food_items_box"),
        ],
    };
    let report = verify(&plan, &state, &ToolSet::vlm(), Some(&goal));
    assert!(report.is_feasible(), "{}", report.feedback());
    assert_eq!(report.goal_reached_symbolically, Some(true));
    // Without opening the box first, the lemon is out of reach.
    let hasty = Plan::from_tool_calls(&calls[8..]);
    let report = verify(&hasty, &state, &ToolSet::vlm(), Some(&goal));
    assert!(matches!(
        &report.violations[0],
        (1, Violation::HiddenFromCamera { node, .. }) if node == "lemon"
    ));
    // Judged as if the refused steps had worked, the goal holds; the plan is still infeasible.
    assert_eq!(report.goal_reached_symbolically, Some(true));
    assert!(!report.planning_feasible());
}
