//! The goal route end to end over HTTP: the request is read as a goal, the small questions the
//! graph does not answer go to an endpoint model on a loopback OpenAI-compatible server (under
//! the answer's JSON schema), the symbolic planner plans, and code runs the plan on the
//! simulator. The server plays a model that knows what things are, or one that breaks the
//! schema; the robot's grasps slip where a test asks.

use graspgraph_cognitive::goal::ChatAnswerer;
use graspgraph_harness::episode::{Driver, EpisodeReport, EpisodeSpec, GoalSource, run_episode};
use graspgraph_providers::OpenAiClient;
use graspgraph_providers::testing::{ReceivedRequest, Reply, TestServer};
use graspgraph_sim::scenario::{InitialGraph, Scenario};
use graspgraph_types::ToolName;
use serde_json::json;

/// What the test model knows: the kind of each thing the scenarios hold.
const KINDS: [(&str, &str); 14] = [
    ("apple", "fruit"),
    ("orange", "fruit"),
    ("lemon", "fruit"),
    ("peach", "fruit"),
    ("banana", "fruit"),
    ("garlic", "vegetable"),
    ("red onion", "vegetable"),
    ("carrot", "vegetable"),
    ("potato", "vegetable"),
    ("screwdriver", "tool"),
    ("wrench", "tool"),
    ("hammer", "tool"),
    ("yarn", "clothing"),
    ("noodles", "food"),
];

/// The kind of the thing a question names ("the red onion" → vegetable).
fn kind_named_in(text: &str) -> Option<&'static str> {
    let lower = text.to_lowercase();
    KINDS
        .iter()
        // Longest names first, so "red onion" wins over "onion".
        .filter(|(thing, _)| lower.contains(&format!("the {thing}")))
        .max_by_key(|(thing, _)| thing.len())
        .map(|(_, kind)| *kind)
}

/// A model that answers the goal translation's questions as a capable one would: the option
/// that fits what the thing is, as `{"answer": ...}` under the request's schema.
fn knowing(received: &ReceivedRequest) -> Reply {
    let Some(chat) = &received.chat else {
        return Reply::status(400, "no chat-completions body");
    };
    let Some(format) = &chat.response_format else {
        return Reply::status(400, "the test model answers only questions with a schema");
    };
    let options: Vec<String> = format.schema["properties"]["answer"]["enum"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|v| v.as_str().map(str::to_owned))
                .collect()
        })
        .unwrap_or_default();
    let question = chat
        .messages
        .iter()
        .rev()
        .map(|m| m.text_content())
        .find(|t| t.contains('?'))
        .unwrap_or_default();
    let kind = kind_named_in(&question);
    let fits = |option: &str| {
        let option = option.to_lowercase();
        match kind {
            Some(kind) => {
                option.contains(kind)
                    || (kind == "tool" && option.contains("tool"))
                    || (matches!(kind, "fruit" | "vegetable" | "food") && option.contains("food"))
                    || (option == "edible" && matches!(kind, "fruit" | "vegetable" | "food"))
            }
            None => false,
        }
    };
    // "Is the X one of the fruits?" is a yes/no question: yes when its kind is named.
    let answer = if options == ["yes", "no"] {
        let asked = question.to_lowercase();
        let yes = kind.is_some_and(|k| asked.contains(&format!("{k}s")) || asked.contains(k));
        if yes { "yes" } else { "no" }.to_owned()
    } else {
        options
            .iter()
            .find(|o| fits(o))
            .or(options.last())
            .cloned()
            .unwrap_or_default()
    };
    Reply::text(json!({ "answer": answer }).to_string())
}

fn client(server: &TestServer) -> OpenAiClient {
    OpenAiClient::new(server.endpoint("test-answerer")).expect("no key needed")
}

/// An episode of `id` with its own graph given, `request`, the questions answered by the
/// server, and grasps slipping with `slip_probability`.
fn goal_run(
    id: &str,
    seed: u64,
    request: &str,
    server: &TestServer,
    slip_probability: f64,
) -> EpisodeReport {
    let mut scenario = Scenario::embedded(id).expect("embedded scenario");
    scenario.initial_graph = InitialGraph::Given;
    let mut spec = EpisodeSpec::new(scenario, seed);
    spec.request = Some(request.into());
    spec.slip_probability = slip_probability;
    let driver = Driver::symbolic(GoalSource::Request(Box::new(ChatAnswerer::new(client(
        server,
    )))));
    run_episode(spec, driver).expect("the episode runs")
}

fn describe(report: &EpisodeReport) -> String {
    let calls: Vec<String> = report
        .tool_calls
        .iter()
        .map(|c| format!("  {}({}) ok={}: {}", c.name, c.arguments, c.ok, c.result))
        .collect();
    format!(
        "ending={} final={:?} goal={:?}\nunmet={:?}\ncalls:\n{}",
        report.ending,
        report.final_message,
        report.goal,
        report.unmet,
        calls.join("\n")
    )
}

/// Whether any call moved the arm (vantage moves of a scan included).
fn moved(report: &EpisodeReport) -> bool {
    report.tool_calls.iter().any(|c| {
        c.name
            .parse::<ToolName>()
            .is_ok_and(|t| t.moves_robot() || t.uses_camera())
    })
}

#[test]
fn a_sort_read_with_an_endpoints_answers_replans_each_slipped_grasp_and_completes() {
    let server = TestServer::with_handler(knowing);
    // A slip chance of 0.2: with this seed some grasps slip (checked below), and fewer than
    // the run's budget of plans.
    let report = goal_run(
        "exp3a",
        3,
        "Sort the things on the table into the two boxes sensibly",
        &server,
        0.2,
    );
    let slipped = report
        .tool_calls
        .iter()
        .filter(|c| c.name == "pick_object" && !c.ok && c.result.contains("slipped"))
        .count();
    assert!(slipped >= 1, "no grasp slipped: {}", describe(&report));
    assert!(
        report.plans.len() > slipped,
        "each slip is planned again: {} plans for {slipped} slips\n{}",
        report.plans.len(),
        describe(&report)
    );
    assert!(report.goal_met, "{}", describe(&report));
    assert_eq!(report.completed, Some(true), "{}", describe(&report));
    assert!(report.scene_graph_correct, "{}", describe(&report));
    let goal = report.goal.as_deref().unwrap_or_default();
    assert!(
        goal.contains("large box") || goal.contains("large_box"),
        "{goal}"
    );
    // Every question went to the endpoint under the answer's schema.
    let asked = server.received();
    assert!(!asked.is_empty());
    assert!(asked.iter().all(|r| {
        r.chat
            .as_ref()
            .and_then(|c| c.response_format.as_ref())
            .is_some_and(|f| f.name == "answer")
    }));
}

#[test]
fn answers_outside_the_schema_end_the_run_with_the_question_named_and_nothing_moved() {
    let server =
        TestServer::with_handler(|_| Reply::text("Sure! I think it is a fruit, probably."));
    let report = goal_run(
        "exp3a",
        1,
        "Sort the things on the table into the two boxes sensibly",
        &server,
        0.0,
    );
    assert_eq!(report.ending, "goal_failed", "{}", describe(&report));
    assert!(
        report.final_message.contains("none of"),
        "the message names the options: {}",
        report.final_message
    );
    // One repair round per question: the answer was asked again once, then given up.
    assert!(server.received().len() >= 2);
    assert!(!moved(&report), "{}", describe(&report));
    assert!(report.plans.is_empty());
}

#[test]
fn a_request_naming_a_thing_the_scene_lacks_says_so_and_moves_nothing() {
    let server = TestServer::with_handler(knowing);
    let report = goal_run(
        "exp3a",
        1,
        "Put the banana into the large box",
        &server,
        0.0,
    );
    assert_eq!(report.ending, "goal_failed", "{}", describe(&report));
    assert!(
        report.final_message.contains("banana"),
        "{}",
        report.final_message
    );
    assert!(!moved(&report), "{}", describe(&report));
}

#[test]
fn an_unsatisfiable_goal_is_refused_with_the_reason_and_nothing_moved() {
    let server = TestServer::with_handler(knowing);
    // A box is fixed in the scene: it cannot be put into the other one.
    let report = goal_run(
        "exp3a",
        1,
        "Put the large box into the small box",
        &server,
        0.0,
    );
    assert!(
        matches!(report.ending.as_str(), "goal_failed" | "no_plan"),
        "{}",
        describe(&report)
    );
    assert!(
        report.final_message.contains("large_box") || report.final_message.contains("large box"),
        "{}",
        report.final_message
    );
    assert!(!moved(&report), "{}", describe(&report));
}
