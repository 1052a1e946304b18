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

/// Goals from requests: an endpoint over the loopback server, and the embedded model for real.
mod goal {
    use std::sync::OnceLock;

    use graspgraph_cognitive::goal::{
        AnswerError, ChatAnswerer, GoalError, LikelihoodAnswerer, QuestionAnswerer, kind_question,
        kinds, member_question, translate,
    };
    use graspgraph_providers::testing::{Reply, TestServer};
    use graspgraph_providers::{LocalModel, LocalModelConfig, OpenAiClient, default_model_path};
    use graspgraph_scene_graph::SceneGraph;
    use graspgraph_types::Predicate;
    use serde_json::{Value, json};

    /// A desk: a pencil box and a lunch box, a ruler, a sandwich and an eraser (no affordance or
    /// note says which belongs where).
    fn desk() -> SceneGraph {
        let node = |affordance: &[&str], notes: &str, contains: &[&str]| json!({"affordance": affordance, "contains": contains, "position_in_cartesian_space": "centroid_can_be_obtained", "things_to_know": notes, "coordinates": []});
        SceneGraph::from_json_value(&json!({
            "workspace": {"affordance": ["None"], "contains": ["table"], "position_in_cartesian_space": "irrelevant", "things_to_know": "None", "coordinates": []},
            "table": {"affordance": ["fixed in space"], "contains": ["pencil_box", "lunchbox", "ruler", "sandwich", "eraser"], "position_in_cartesian_space": "irrelevant", "things_to_know": "None", "coordinates": []},
            "pencil_box": node(&["pickable"], "A zipped case for pens.", &[]),
            "lunchbox": node(&["pickable"], "A plastic box for lunch.", &[]),
            "ruler": node(&["pickable"], "A wooden ruler.", &[]),
            "sandwich": node(&["pickable"], "A cheese sandwich.", &[]),
            "eraser": node(&["pickable"], "A rubber eraser.", &[]),
        }))
        .expect("a valid graph")
    }

    /// The answer a request of the endpoint asks for: the schema's enum, and the question.
    fn asked(request: &graspgraph_providers::testing::ReceivedRequest) -> (Vec<String>, String) {
        let chat = request.chat.as_ref().expect("a chat request");
        let format = chat.response_format.as_ref().expect("a response_format");
        let options = format.schema["properties"]["answer"]["enum"]
            .as_array()
            .expect("an enum of options")
            .iter()
            .filter_map(Value::as_str)
            .map(str::to_owned)
            .collect();
        let question = chat
            .messages
            .last()
            .map(|m| m.text_content())
            .unwrap_or_default();
        (options, question)
    }

    #[test]
    fn an_endpoint_answers_under_an_enum_schema_and_gets_one_repair_round() {
        // The ruler and the eraser are not stated: the endpoint is asked where each belongs;
        // its first answer for the eraser is no option and is repaired.
        let server = TestServer::with_handler(move |request| {
            let (options, question) = asked(request);
            assert_eq!(options, ["pencil box", "lunchbox"]);
            let answer = if question.contains("is not one of the options") {
                "pencil box"
            } else if question.contains("eraser") {
                "the drawer"
            } else if question.contains("sandwich") {
                "lunchbox"
            } else {
                "pencil box"
            };
            Reply::text(json!({ "answer": answer }).to_string())
        });
        let client = OpenAiClient::new(server.endpoint("test-model")).expect("no key needed");
        let mut answerer = ChatAnswerer::new(client);
        let translation = translate("Tidy the desk", &desk(), &mut answerer).expect("a goal");
        let inside = |o: &str, c: &str| Predicate::Inside {
            object: o.into(),
            container: c.into(),
        };
        assert_eq!(
            translation.goal,
            Predicate::All {
                predicates: vec![
                    inside("ruler", "pencil_box"),
                    inside("sandwich", "lunchbox"),
                    inside("eraser", "pencil_box"),
                ]
            }
        );
        // Three questions, the eraser's twice.
        assert_eq!(server.received().len(), 4);
        assert!(
            translation
                .plain
                .contains("): ruler pencil box, sandwich lunchbox, eraser pencil box"),
            "{}",
            translation.plain
        );
    }

    #[test]
    fn an_endpoint_answering_outside_the_options_twice_forms_no_goal() {
        let server = TestServer::with_handler(|_| Reply::text(r#"{"answer": "the shelf"}"#));
        let client = OpenAiClient::new(server.endpoint("test-model")).expect("no key needed");
        let mut answerer = ChatAnswerer::new(client);
        let error = translate("Tidy the desk", &desk(), &mut answerer).expect_err("no option");
        assert!(
            matches!(
                error,
                GoalError::Unanswered {
                    source: AnswerError::OutsideOptions { .. },
                    ..
                }
            ),
            "{error}"
        );
        assert!(error.to_string().contains("the shelf"), "{error}");
        assert_eq!(server.received().len(), 2, "one question, one repair round");
    }

    /// The embedded model, loaded once; None (with a message) when the file is absent.
    fn model() -> Option<LocalModel> {
        static MODEL: OnceLock<Option<LocalModel>> = OnceLock::new();
        MODEL
            .get_or_init(|| {
                let path = default_model_path();
                if !path.is_file() {
                    eprintln!(
                        "SKIPPED: no local model at {}: run scripts/setup-local-model.sh (./dev test does)",
                        path.display()
                    );
                    return None;
                }
                let config = LocalModelConfig {
                    context_tokens: 1024,
                    ..LocalModelConfig::new(path)
                };
                Some(LocalModel::load(config).expect("the model file loads"))
            })
            .clone()
    }

    /// Objects of our own choosing with their kind, none of them a few-shot example.
    const KINDS: [(&str, &str); 24] = [
        ("mango", "fruit"),
        ("pear", "fruit"),
        ("cherry", "fruit"),
        ("pineapple", "fruit"),
        ("cabbage", "vegetable"),
        ("cucumber", "vegetable"),
        ("spinach", "vegetable"),
        ("lettuce", "vegetable"),
        ("saw", "tool"),
        ("drill", "tool"),
        ("chisel", "tool"),
        ("screwdriver", "tool"),
        ("doll", "toy"),
        ("kite", "toy"),
        ("rubber duck", "toy"),
        ("glove", "clothing"),
        ("shirt", "clothing"),
        ("hat", "clothing"),
        ("stapler", "stationery"),
        ("notebook", "stationery"),
        ("ruler", "stationery"),
        ("whisk", "kitchenware"),
        ("spatula", "kitchenware"),
        ("saucepan", "kitchenware"),
    ];

    #[test]
    fn the_embedded_models_calibrated_choice_of_kind_is_mostly_right() {
        let Some(model) = model() else { return };
        let mut kind_rates = Vec::new();
        let (mut right, mut wrong) = (0, Vec::new());
        for weight in [0.0, 0.5, 1.0] {
            let mut answerer = LikelihoodAnswerer::with_calibration(model.clone(), weight);
            let (mut weight_right, mut weight_wrong) = (0, Vec::new());
            for (object, kind) in KINDS {
                let answer = answerer
                    .answer(&kind_question(object, kinds()))
                    .expect("the model answers");
                if answer == kind {
                    weight_right += 1;
                } else {
                    weight_wrong.push(format!("{object}: {answer} (is {kind})"));
                }
            }
            kind_rates.push(format!("weight {weight}: {weight_right}/{}", KINDS.len()));
            if weight == LikelihoodAnswerer::<LocalModel>::DEFAULT_CALIBRATION {
                (right, wrong) = (weight_right, weight_wrong);
            }
        }
        eprintln!("kinds by calibration weight: {}", kind_rates.join(", "));
        let mut answerer = LikelihoodAnswerer::new(model);
        let kind_rate = f64::from(right) / KINDS.len() as f64;
        // Membership: every object asked whether it is one of the fruits and one of the tools.
        let mut member_right = 0;
        let mut member_total = 0;
        for (object, kind) in KINDS {
            for group in ["fruit", "tool"] {
                let answer = answerer
                    .answer(&member_question(object, &format!("{group}s")))
                    .expect("the model answers");
                member_total += 1;
                if (answer == "yes") == (kind == group) {
                    member_right += 1;
                }
            }
        }
        let member_rate = f64::from(member_right) / f64::from(member_total);
        eprintln!(
            "embedded model, calibrated likelihoods: kind right for {right}/{} ({kind_rate:.2}; chance 0.125), wrong: {}; fruit/tool membership right for {member_right}/{member_total} ({member_rate:.2})",
            KINDS.len(),
            wrong.join(", ")
        );
        // Measured 21 of 24 with full calibration; the yes/no membership figure is reported
        // only (it was below chance: for a category of its own the translation asks the kind).
        assert!(kind_rate > 0.6, "kinds: {kind_rate}");
    }

    #[test]
    fn the_embedded_model_sorts_a_desk_it_is_asked_about() {
        let Some(model) = model() else { return };
        let mut answerer = LikelihoodAnswerer::new(model);
        let translation = translate("Please put the desk in order", &desk(), &mut answerer)
            .expect("the model's answers are options and the goal is valid");
        let Predicate::All { predicates } = &translation.goal else {
            panic!("{:?}", translation.goal)
        };
        assert_eq!(
            predicates.len(),
            3,
            "one place for each of the three objects"
        );
        eprintln!("{}", translation.plain);
    }
}

/// The cognitive layer's parsers of model text, fuzzed (`graspgraph_fuzz`): plans, tool
/// arguments as the rules read them, goals as JSON, requests read as goals. `./dev fuzz` runs
/// each a million times.
mod fuzz {
    use super::*;
    use graspgraph_cognitive::goal::{
        AnswerError, ChatAnswerer, Question, QuestionAnswerer, describe, translate, validate,
    };
    use graspgraph_cognitive::{SearchOptions, Step, plan_to_goal_with, resolve_placeholders};
    use graspgraph_fuzz::{Target, join, split, text};

    fn fixtures() -> [SymbolicState; 3] {
        let state = |json: &str| {
            SymbolicState::new(SceneGraph::from_json_str(json).expect("a valid fixture"))
        };
        [
            exp3a(),
            state(include_str!("fixtures/hanoi.json")),
            state(include_str!("fixtures/closed_toolbox.json")),
        ]
    }

    /// Results earlier steps may have produced, for `{{step_N}}` placeholders.
    fn results() -> Vec<serde_json::Value> {
        vec![
            json!([0.1, -0.6, 0.1]),
            json!("a free spot"),
            json!({"orange": [0.2, -0.7, 0.05], "apple": null}),
            json!([{"id": 586, "position": [0.1, -0.5, 0.0]}]),
        ]
    }

    const TOOLS: [&str; 9] = [
        "pick_object",
        "place_object",
        "ask_vqa_vlm",
        "scan_and_update_coordinates_in_scene_graph",
        "get_a_specific_coordinate_point_using_vlm",
        "get_current_position_of_visible_apriltags",
        "add_object_to_scenegraph",
        "edit_scenegraph",
        "plan_using_advanced_llm",
    ];

    /// A plan as models write it: read whole or refused with a reason for the model; a plan
    /// read writes out and reads back as itself, and the rules check every step of it on each
    /// fixture without a panic.
    #[test]
    fn plan_text() {
        let states = fixtures();
        let tools = ToolSet::all();
        Target::new("plan_text", env!("CARGO_MANIFEST_DIR"))
            .seeds([
                FLAWED,
                REPAIRED,
                WORSE,
                "```json\n[{'tool': 'scan_and_update_coordinates_in_scene_graph', 'args': {'targets_to_scan': ['orange',],},},]\n```",
                r#"{"plan": {"steps": [{"function": {"name": "pick_object", "arguments": "{\"object_name\": \"orange\"}"}, "why": "first"}]}}"#,
                "Step 1: get_a_specific_coordinate_point_using_vlm(prompt_to_vlm='a free spot', ) -- find room\nStep 2: add_object_to_scenegraph(object_name=spot, coordinates={{step_1}}, affordance=[placeable], contains=[])\n3) place_object(place_position_name: \"spot\")",
                r#"[{"pick_object": {"object_name": "orange"}}, {"place_object": ["large_box"]}, "ask_vqa_vlm(question=None)"]"#,
                r#"{"steps": [{"tool": "edit_scenegraph", "arguments": {"node_name": "{{step_2.orange}}", "attribute_name": "coordinates", "value": "{{step_1}}"}}]}"#,
            ])
            .words(TOOLS.iter().copied().chain([
                "\"steps\"",
                "\"tool\"",
                "\"arguments\"",
                "{{step_",
                "}}",
                "True",
                "None",
                "object_name=",
            ]))
            .cases(800)
            .run(|input| {
                let Ok(plan) = parse_plan(&text(input)) else {
                    return;
                };
                assert!(!plan.steps.is_empty());
                assert_eq!(parse_plan(&plan.to_json_pretty()).as_ref(), Ok(&plan));
                let _ = plan.to_lines();
                for state in &states {
                    let report = verify(&plan, state, &tools, None);
                    assert!(report.violations.iter().all(|(_, v)| !v.to_string().is_empty()));
                }
                let results = results();
                for step in &plan.steps {
                    let arguments = serde_json::Value::Object(step.arguments.clone());
                    let _ = resolve_placeholders(&arguments, &results);
                    let _ = step.step_references();
                }
            });
    }

    /// A tool call's name and argument text (joined by the separator), as the rules read it
    /// for the toolbox and the verifier: resolved and checked without a panic; a refusal names
    /// the rule in words.
    #[test]
    fn tool_arguments() {
        let states = fixtures();
        let tools = ToolSet::all();
        Target::new("tool_arguments", env!("CARGO_MANIFEST_DIR"))
            .seeds([
                join(["pick_object", r#"{"object_name": "Orange "}"#]),
                join(["place_object", r#"{"place_position_name": "large box"}"#]),
                join(["scan_and_update_coordinates_in_scene_graph", r#"{"targets_to_scan": ["orange", "apple", "orange", "{{step_1}}"]}"#]),
                join(["get_a_specific_coordinate_point_using_vlm", r#"{"prompt_to_vlm": "a free spot between the apple and the lemon"}"#]),
                join(["add_object_to_scenegraph", r#"{"object_name": "spot", "coordinates": "{{step_1}}", "contains": [], "affordance": ["placeable"]}"#]),
                join(["edit_scenegraph", r#"{"node_name": "small_box", "attribute_name": "contains", "value": ["garlic"]}"#]),
                join(["ask_vqa_vlm", r#"{"question": "How many fruits?"}"#]),
                join(["get_current_position_of_visible_apriltags", "{}"]),
                join(["plan_using_advanced_llm", r#"{"prompt_to_llm": "Organize the table"}"#]),
            ])
            .words(TOOLS)
            .cases(1500)
            .run(|input| {
                let [name, arguments] = split(input, 2)[..] else {
                    unreachable!("split gives two parts")
                };
                let Ok(tool) = text(name).trim().parse::<ToolName>() else {
                    return;
                };
                let arguments = match serde_json::from_str(&text(arguments)) {
                    Ok(serde_json::Value::Object(arguments)) => arguments,
                    _ => return,
                };
                let step = Step::new(tool, serde_json::Value::Object(arguments));
                for state in &states {
                    let resolved = state.resolve_names(&step);
                    if let Err(violation) = state.check(&resolved) {
                        assert!(!violation.to_string().is_empty());
                    }
                    let report = verify(&Plan::new(vec![resolved]), state, &tools, None);
                    assert!(report.violations.iter().all(|(_, v)| !v.to_string().is_empty()));
                }
            });
    }

    /// A goal predicate as JSON (how a model or a file writes one): it deserialises and
    /// serialises back as itself, validates over each fixture or is refused with a reason, and
    /// a valid goal is planned for (a small search) with a plan the verifier proves.
    #[test]
    fn goal_json() {
        let states = fixtures();
        let tools = ToolSet::all();
        let options = SearchOptions {
            max_expansions: 300,
        };
        Target::new("goal_json", env!("CARGO_MANIFEST_DIR"))
            .seeds([
                r#"{"op": "all", "predicates": [{"op": "inside", "object": "orange", "container": "large_box"}, {"op": "not", "predicate": {"op": "on_table", "object": "_"}}]}"#,
                r#"{"op": "between", "object": "orange", "a": "apple", "b": "lemon"}"#,
                r#"{"op": "near", "object": "garlic", "target": "red_onion", "within_m": 0.1}"#,
                r#"{"op": "on", "object": "disc_1", "support": "base_3"}"#,
                r#"{"op": "hanoi_rule", "discs": ["disc_1", "disc_2", "disc_3"]}"#,
                r#"{"op": "closed", "container": "food_box"}"#,
                r#"{"op": "for_all", "category": "fruit", "predicate": {"op": "inside", "object": "_", "container": "large_box"}}"#,
                r#"{"op": "all", "predicates": [{"op": "on", "object": "disc_1", "support": "disc_2"}, {"op": "on", "object": "disc_2", "support": "disc_3"}, {"op": "on", "object": "disc_3", "support": "disc_1"}]}"#,
            ])
            .words([
                "{\"op\": \"on\", \"object\": \"disc_1\", \"support\": \"disc_2\"}, ",
                "{\"op\": \"not\", \"predicate\": ",
                "\"op\"",
                "\"all\"",
                "\"predicates\"",
                "\"within_m\": ",
                "\"orange\"",
                "\"large_box\"",
                "\"_\"",
            ])
            .cases(500)
            .run(|input| {
                let Ok(goal) = serde_json::from_str::<Predicate>(&text(input)) else {
                    return;
                };
                let written = serde_json::to_string(&goal).expect("a goal serialises");
                assert_eq!(serde_json::from_str::<Predicate>(&written).ok().as_ref(), Some(&goal));
                let _ = describe(&goal);
                for state in &states {
                    match validate(&goal, state.graph()) {
                        Ok(()) => {
                            if let Ok(found) = plan_to_goal_with(state, &goal, &tools, &options) {
                                let report = verify(&found.plan, state, &tools, Some(&goal));
                                assert!(report.is_feasible(), "{:?}", report.violations);
                            }
                        }
                        Err(invalid) => assert!(!invalid.to_string().is_empty()),
                    }
                }
            });
    }

    /// Answers every question with the fuzzed text (an endpoint under the schema, or not).
    struct Answers(String);

    impl ChatModel for Answers {
        fn complete(&mut self, _: &ChatRequest) -> Result<ChatResponse, ProviderError> {
            Ok(ChatResponse {
                message: Message::assistant(self.0.clone()),
                usage: Usage::default(),
                latency_s: 0.0,
                model: "fuzzed".into(),
            })
        }

        fn name(&self) -> String {
            "fuzzed".into()
        }
    }

    /// Answers with the first option, so that the translation gets past its questions.
    struct FirstOption;

    impl QuestionAnswerer for FirstOption {
        fn answer(&mut self, question: &Question) -> Result<String, AnswerError> {
            Ok(question.options.first().cloned().unwrap_or_default())
        }

        fn name(&self) -> String {
            "first option".into()
        }
    }

    /// A user's request and a model's answer to the questions (joined by the separator): the
    /// translation ends in a goal or an error, and a goal it forms is valid over the graph.
    #[test]
    fn goal_request() {
        let states = fixtures();
        Target::new("goal_request", env!("CARGO_MANIFEST_DIR"))
            .seeds([
                join([
                    "Move the orange between the apple and the lemon",
                    "{\"answer\": \"fruit\"}",
                ]),
                join(["Organize the table", "{\"answer\": \"large_box\"}"]),
                join([
                    "Put all the fruits into the large box and close the small box",
                    "vegetable",
                ]),
                join([
                    "Move the lone isolated fruit near the other fruits",
                    "{\"answer\": 7}",
                ]),
                join([
                    "Stack the discs on base 3, never a larger one on a smaller one",
                    "",
                ]),
                join(["Put the lemon in the toolbox", "{\"answer\": \"yes\"}"]),
                join([
                    "Transfer the mismatched item from the table to the container",
                    "no",
                ]),
            ])
            .words([
                "the ",
                " and ",
                "between ",
                "into ",
                "next to ",
                "all ",
                "fruits",
                "orange",
                "large box",
            ])
            .max_len(8192)
            .cases(300)
            .run(|input| {
                let [request, answer] = split(input, 2)[..] else {
                    unreachable!("split gives two parts")
                };
                let request = text(request);
                for state in &states {
                    let graph = state.graph();
                    let mut model = ChatAnswerer::new(Answers(text(answer).into_owned()));
                    let mut first = FirstOption;
                    for answerer in [&mut model as &mut dyn QuestionAnswerer, &mut first] {
                        if let Ok(translation) = translate(&request, graph, answerer) {
                            assert_eq!(validate(&translation.goal, graph), Ok(()));
                            assert!(!translation.plain.is_empty());
                        }
                    }
                }
            });
    }
}
