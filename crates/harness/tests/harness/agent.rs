//! End-to-end tests of the agent: the real interaction loop and the real cognitive planner talk
//! through `OpenAiClient` over HTTP to a loopback OpenAI-compatible server that plays a
//! competent model, and the robot works on the simulator.
//!
//! As planner, the test model answers with the scenario's reference plan as JSON. As
//! interaction model it does what a capable tool-calling model does: it asks the planner, shows
//! the plan and asks to go ahead, then walks the plan as the conversation shows it — it reads the
//! plan from the planner's tool result and each step's outcome from the tool results, fills
//! `{{step_N}}` placeholders with values parsed from those results, and after a refusal acts on
//! what the refusal says. Tests make it err on purpose (broken JSON, a wrong tool or node name,
//! rule violations) or make the server fail (HTTP 500, a reply past the client's timeout), and
//! judge the episode on the simulator's ground truth.

use graspgraph_cognitive::{Planner, PlannerConfig, parse_plan, resolve_placeholders};
use graspgraph_harness::episode::{
    Driver, EpisodeReport, EpisodeSpec, reference_plan, run_episode,
};
use graspgraph_interaction::ToolCallRecord;
use graspgraph_providers::testing::{ReceivedRequest, Reply, TestServer};
use graspgraph_providers::{
    ChatRequest, EndpointConfig, Message, OpenAiClient, Recorded, Role, ToolCallRequest,
    TranscriptWriter, UsageTotals, read_transcript,
};
use graspgraph_sim::scenario::{InitialGraph, Scenario, Trial};
use serde_json::{Map, Value, json};
use std::collections::{BTreeMap, VecDeque};
use std::path::Path;
use std::sync::{Arc, Mutex, PoisonError};

const SEED: u64 = 1;
/// Model names the server tells the two layers apart by.
const INTERACTION_MODEL: &str = "test-interaction-model";
const PLANNER_MODEL: &str = "test-planner-model";
const PLAN_TOOL: &str = "plan_using_advanced_llm";

/// A scenario laid out as the episode will lay it out (same configuration and seed).
struct Task {
    scenario: Scenario,
    trial: Trial,
    request: String,
}

/// The embedded scenario `id` as it ships (the episode offers the planner besides its tools).
fn task(id: &str) -> Task {
    task_of(Scenario::embedded(id).expect("embedded scenario"))
}

fn task_of(scenario: Scenario) -> Task {
    let trial = scenario.trial(0, SEED).expect("the scenario lays out");
    let request = trial.requests[0].clone();
    Task {
        scenario,
        trial,
        request,
    }
}

/// A deliberate error of the interaction model, made once instead of a plan step.
#[derive(Debug, Clone)]
enum Mistake {
    /// The step's call with its argument JSON cut short (the closing brace missing).
    TruncatedJson,
    /// The step's argument values as a JSON array instead of an object of named parameters.
    ArgumentsNotAnObject,
    /// The step's arguments under a tool name that does not exist.
    WrongToolName(&'static str),
    /// The step with one node-name argument misspelt.
    MisspeltNode {
        parameter: &'static str,
        name: &'static str,
    },
    /// Some other call instead of the step (a rule violation).
    Call(&'static str, Value),
    /// The step and the plan's next step together in one turn.
    WithNextStep,
}

/// One tool call of the conversation and the result the loop sent back for it.
#[derive(Debug)]
struct Exchange {
    id: String,
    name: String,
    arguments: String,
    result: Option<String>,
}

impl Exchange {
    fn ok(&self) -> bool {
        self.result
            .as_deref()
            .is_some_and(|r| !r.starts_with("FAILED:"))
    }
}

/// The tool calls of a conversation in order, each with its result.
fn exchanges(messages: &[Message]) -> Vec<Exchange> {
    let mut out: Vec<Exchange> = Vec::new();
    for message in messages {
        match message.role {
            Role::Assistant => out.extend(message.tool_calls.iter().map(|c| Exchange {
                id: c.id.clone(),
                name: c.name.clone(),
                arguments: c.arguments.clone(),
                result: None,
            })),
            Role::Tool => {
                if let Some(exchange) = out
                    .iter_mut()
                    .find(|e| Some(&e.id) == message.tool_call_id.as_ref())
                {
                    exchange.result = Some(message.text_content());
                }
            }
            Role::System | Role::User => {}
        }
    }
    out
}

/// What a tool result gives a later step: the `[x, y, z]` a point query starts with, the
/// `name at [x, y, z]` positions of a scan, the `tag N: [x, y, z]` positions of AprilTags, or
/// else the text.
fn result_value(text: &str) -> Value {
    if text.starts_with('[')
        && let Some(end) = text.find(']')
        && let Ok(point) = serde_json::from_str::<Value>(&text[..=end])
    {
        return point;
    }
    // `name at [x, y, z]` (a scan) or `tag N: [x, y, z]` (AprilTags, read as `tag_N`).
    let located: Map<String, Value> = text
        .split("; ")
        .filter_map(|part| {
            let (name, rest) = part.split_once(" at [").or_else(|| {
                let (head, rest) = part.split_once(": [")?;
                let id = head.rsplit_once("tag ")?.1;
                Some((id, rest)).filter(|(id, _)| id.chars().all(|c| c.is_ascii_digit()))
            })?;
            let name = if part.contains(" at [") {
                name.trim().to_owned()
            } else {
                format!("tag_{name}")
            };
            let (numbers, _) = rest.split_once(']')?;
            let point = serde_json::from_str(&format!("[{numbers}]")).ok()?;
            Some((name, point))
        })
        .collect();
    if located.is_empty() {
        Value::String(text.to_owned())
    } else {
        Value::Object(located)
    }
}

/// A refusal "there is no node `X` ... (did you mean `A` or `B`?)" read as (X, A).
fn suggested_name(refusal: &str) -> Option<(String, String)> {
    let (_, after) = refusal.split_once("there is no node `")?;
    let (wrong, _) = after.split_once('`')?;
    let (_, names) = refusal.split_once("did you mean `")?;
    let (first, _) = names.split_once('`')?;
    (!first.is_empty()).then(|| (wrong.to_owned(), first.to_owned()))
}

fn tool_call(name: &str, arguments: impl Into<String>) -> ToolCallRequest {
    ToolCallRequest {
        id: String::new(),
        name: name.to_owned(),
        arguments: arguments.into(),
    }
}

fn call(name: &str, arguments: impl Into<String>) -> Reply {
    Reply::Message(Message::assistant_tool_calls(vec![tool_call(
        name, arguments,
    )]))
}

/// The competent model behind both endpoints.
struct Competent {
    request: String,
    /// The planner's answer: the reference plan as JSON.
    plan_json: String,
    /// Mistakes to make, by the 1-based plan step they replace (in order, once each).
    mistakes: BTreeMap<usize, VecDeque<Mistake>>,
    /// The last interaction answer and the conversation length it answered: a client's retry
    /// of the same conversation gets the same answer, as from a deterministic model.
    answered: Option<(usize, Reply)>,
}

impl Competent {
    fn new(task: &Task) -> Self {
        let plan = reference_plan(&task.trial);
        Self {
            request: task.request.clone(),
            plan_json: plan.to_json_pretty(),
            mistakes: BTreeMap::new(),
            answered: None,
        }
    }

    fn with_mistakes(mut self, step: usize, mistakes: impl IntoIterator<Item = Mistake>) -> Self {
        self.mistakes.entry(step).or_default().extend(mistakes);
        self
    }

    fn answer(&mut self, received: &ReceivedRequest) -> Reply {
        let Some(chat) = &received.chat else {
            return Reply::status(400, "the test model got no chat-completions body");
        };
        match received.model.as_deref() {
            Some(PLANNER_MODEL) => self.plan(chat),
            // The initial scene graph of a scenario that has the models write it.
            Some(INTERACTION_MODEL)
                if chat
                    .response_format
                    .as_ref()
                    .is_some_and(|f| f.name == "scene_graph") =>
            {
                write_graph(chat).unwrap_or_else(|lost| {
                    Reply::status(400, format!("the test model is lost: {lost}"))
                })
            }
            Some(INTERACTION_MODEL) => {
                let length = chat.messages.len();
                if let Some((answered, reply)) = &self.answered
                    && *answered == length
                {
                    return reply.clone();
                }
                let reply = self.next_move(chat).unwrap_or_else(|lost| {
                    Reply::status(400, format!("the test model is lost: {lost}"))
                });
                self.answered = Some((length, reply.clone()));
                reply
            }
            other => Reply::status(404, format!("the test server has no model {other:?}")),
        }
    }

    /// The planner: checks it was asked for this request in the structured format, and answers
    /// with the plan.
    fn plan(&self, chat: &ChatRequest) -> Reply {
        let asked = chat
            .messages
            .iter()
            .any(|m| m.text_content().contains(&self.request));
        if !asked || chat.response_format.is_none() || !chat.tools.is_empty() {
            return Reply::status(
                400,
                "the planner request lacks the user's request or the plan format, or offers tools",
            );
        }
        Reply::text(self.plan_json.clone())
    }

    fn next_move(&mut self, chat: &ChatRequest) -> Result<Reply, String> {
        if !chat.tools.iter().any(|t| t.name == PLAN_TOOL) {
            return Err(format!("{PLAN_TOOL} is not among the offered tools"));
        }
        let calls = exchanges(&chat.messages);
        let Some(plan_at) = calls.iter().rposition(|c| c.name == PLAN_TOOL && c.ok()) else {
            return Ok(call(
                PLAN_TOOL,
                json!({"request_from_user": self.request}).to_string(),
            ));
        };
        let plan_text = calls[plan_at].result.as_deref().unwrap_or_default();
        let plan = parse_plan(plan_text).map_err(|e| format!("unreadable plan: {e}"))?;
        let just_planned = calls.len() == plan_at + 1
            && chat.messages.last().is_some_and(|m| m.role == Role::Tool);
        if just_planned {
            return Ok(Reply::text(format!(
                "Here is the plan:\n{}Shall I go ahead?",
                plan.to_lines()
            )));
        }
        let done: Vec<&Exchange> = calls[plan_at + 1..].iter().filter(|c| c.ok()).collect();
        let values: Vec<Value> = done
            .iter()
            .map(|c| result_value(c.result.as_deref().unwrap_or_default()))
            .collect();
        let resolve = |index: usize| -> Result<Option<(&'static str, Value)>, String> {
            plan.steps
                .get(index)
                .map(|step| {
                    resolve_placeholders(&Value::Object(step.arguments.clone()), &values)
                        .map(|arguments| (step.tool.as_str(), arguments))
                        .map_err(|e| e.to_string())
                })
                .transpose()
        };
        let Some((tool, arguments)) = resolve(done.len())? else {
            let last = done
                .last()
                .and_then(|c| c.result.clone())
                .unwrap_or_default();
            return Ok(Reply::text(format!(
                "Done: all {} steps of the plan ran. The last result: {last}",
                plan.steps.len()
            )));
        };
        let step = done.len() + 1;
        if let Some(mistake) = self.mistakes.get_mut(&step).and_then(VecDeque::pop_front) {
            let text = arguments.to_string();
            return Ok(match mistake {
                Mistake::TruncatedJson => call(tool, &text[..text.len() - 1]),
                Mistake::ArgumentsNotAnObject => {
                    let values: Vec<Value> = arguments
                        .as_object()
                        .map(|a| a.values().cloned().collect())
                        .unwrap_or_default();
                    call(tool, Value::Array(values).to_string())
                }
                Mistake::WrongToolName(name) => call(name, text),
                Mistake::MisspeltNode { parameter, name } => {
                    let mut arguments = arguments.clone();
                    arguments[parameter] = json!(name);
                    call(tool, arguments.to_string())
                }
                Mistake::Call(name, arguments) => call(name, arguments.to_string()),
                Mistake::WithNextStep => {
                    let (next_tool, next_arguments) =
                        resolve(step)?.ok_or("no step after this one")?;
                    Reply::Message(Message::assistant_tool_calls(vec![
                        tool_call(tool, text),
                        tool_call(next_tool, next_arguments.to_string()),
                    ]))
                }
            });
        }
        // A refusal that names the closest node: repeat the refused call with that name.
        if let Some(last) = calls.last()
            && !last.ok()
            && let Some((wrong, right)) = last.result.as_deref().and_then(suggested_name)
        {
            let mut arguments: Value = serde_json::from_str(&last.arguments)
                .map_err(|e| format!("own call unreadable: {e}"))?;
            if let Some(map) = arguments.as_object_mut() {
                for value in map.values_mut() {
                    if value.as_str() == Some(wrong.as_str()) {
                        *value = json!(right);
                    }
                }
            }
            return Ok(call(&last.name, arguments.to_string()));
        }
        Ok(call(tool, arguments.to_string()))
    }
}

/// The scene-graph writer: a node for every object the request says the camera saw, each in
/// what the vision model's description puts it in (`X: inside the Y`, `X: on top of the Y`),
/// else on the table; whatever holds something is a container, and everything is pickable but
/// fixtures, which it tells by their names as a language model would (a base, a stand).
fn write_graph(chat: &ChatRequest) -> Result<Reply, String> {
    let asked = chat
        .messages
        .last()
        .map(Message::text_content)
        .ok_or("no request")?;
    let (_, after) = asked
        .split_once(" saw: ")
        .ok_or("no list of what was seen")?;
    let (list, _) = after.split_once('.').ok_or("the list does not end")?;
    let names: Vec<String> = list.split(", ").map(str::to_owned).collect();
    let snake = |s: &str| {
        s.to_lowercase()
            .split(|c: char| !c.is_alphanumeric())
            .filter(|w| !w.is_empty())
            .collect::<Vec<_>>()
            .join("_")
    };
    let mut parent: BTreeMap<String, String> = names
        .iter()
        .map(|n| (n.clone(), "table".to_owned()))
        .collect();
    for line in asked.lines() {
        let Some((object, place)) = line.split_once(": ") else {
            continue;
        };
        let Some(holder) = place
            .strip_prefix("inside the ")
            .or_else(|| place.strip_prefix("on top of the "))
        else {
            continue;
        };
        let (object, holder) = (snake(object), snake(holder));
        if parent.contains_key(&object) && parent.contains_key(&holder) {
            parent.insert(object, holder);
        }
    }
    let children = |of: &str| -> Vec<&str> {
        parent
            .iter()
            .filter(|(_, p)| *p == of)
            .map(|(c, _)| c.as_str())
            .collect()
    };
    let mut graph = Map::new();
    graph.insert(
        "workspace".into(),
        json!({"affordance": ["None"], "contains": ["table"], "position_in_cartesian_space": "irrelevant", "things_to_know": "None", "coordinates": []}),
    );
    graph.insert(
        "table".into(),
        json!({"affordance": ["fixed in space"], "contains": children("table"), "position_in_cartesian_space": "irrelevant", "things_to_know": "None", "coordinates": []}),
    );
    for name in &names {
        let held = children(name);
        let fixture = ["base", "stand"]
            .iter()
            .any(|w| name.split('_').any(|p| p == *w));
        let mut affordance = vec![if fixture {
            "fixed in space"
        } else {
            "pickable"
        }];
        if !held.is_empty() {
            affordance.push("container");
        }
        graph.insert(
            name.clone(),
            json!({"affordance": affordance, "contains": held, "position_in_cartesian_space": "centroid_can_be_obtained", "things_to_know": "Seen by the camera.", "coordinates": []}),
        );
    }
    Ok(Reply::text(Value::Object(graph).to_string()))
}

/// A client for `endpoint` with no key.
fn client(endpoint: EndpointConfig) -> OpenAiClient {
    OpenAiClient::new(endpoint).expect("an endpoint without a key variable needs no key")
}

fn driver(interaction: OpenAiClient, planner: OpenAiClient) -> Driver {
    Driver::model(
        Box::new(interaction),
        Box::new(Planner::new(planner, PlannerConfig::default())),
    )
}

fn run(task: Task, driver: Driver, out_dir: Option<&Path>) -> EpisodeReport {
    let mut spec = EpisodeSpec::new(task.scenario, SEED);
    spec.request = Some(task.request);
    spec.out_dir = out_dir.map(Path::to_path_buf);
    run_episode(spec, driver).expect("the episode runs")
}

/// A server playing `model`, and an episode of `task` against it with the test server's
/// default endpoints.
fn run_competent(task: Task, model: Competent) -> (EpisodeReport, TestServer) {
    let mut model = model;
    let server = TestServer::with_handler(move |request| model.answer(request));
    let driver = driver(
        client(server.endpoint(INTERACTION_MODEL)),
        client(server.endpoint(PLANNER_MODEL)),
    );
    (run(task, driver, None), server)
}

fn describe(report: &EpisodeReport) -> String {
    let calls: Vec<String> = report
        .tool_calls
        .iter()
        .map(|c| {
            format!(
                "  turn {} {}({}) ok={}: {}",
                c.turn, c.name, c.arguments, c.ok, c.result
            )
        })
        .collect();
    format!(
        "ending={} final={:?}\nunmet={:?}\nscene graph errors={:?}\ncalls:\n{}",
        report.ending,
        report.final_message,
        report.unmet,
        report.scene_graph_errors,
        calls.join("\n")
    )
}

fn assert_completed(report: &EpisodeReport) {
    assert_eq!(report.ending, "finished", "{}", describe(report));
    assert_eq!(report.completed, Some(true), "{}", describe(report));
    assert!(report.goal_met, "{}", describe(report));
    assert!(report.scene_graph_correct, "{}", describe(report));
}

/// The successful calls' names, in order.
fn ok_names(report: &EpisodeReport) -> Vec<&str> {
    report
        .tool_calls
        .iter()
        .filter(|c| c.ok)
        .map(|c| c.name.as_str())
        .collect()
}

/// The plan call followed by the reference plan's tools: what a faultless run calls.
fn expected_names(trial: &Trial) -> Vec<String> {
    std::iter::once(PLAN_TOOL.to_owned())
        .chain(
            trial
                .reference_plan
                .iter()
                .map(|c| c.tool.as_str().to_owned()),
        )
        .collect()
}

fn refused<'r>(report: &'r EpisodeReport, name: &str) -> Vec<&'r ToolCallRecord> {
    report
        .tool_calls
        .iter()
        .filter(|c| !c.ok && c.name == name)
        .collect()
}

fn requests_for<'r>(server_log: &'r [ReceivedRequest], model: &str) -> Vec<&'r ReceivedRequest> {
    server_log
        .iter()
        .filter(|r| r.model.as_deref() == Some(model))
        .collect()
}

/// How many requests were sent twice in a row with the same body (client retries).
fn repeated_bodies(requests: &[&ReceivedRequest]) -> usize {
    requests
        .windows(2)
        .filter(|w| w[0].body == w[1].body)
        .count()
}

fn point_of(value: &Value) -> [f64; 3] {
    serde_json::from_value(value.clone()).expect("a point [x, y, z]")
}

#[test]
fn a_competent_model_completes_exp1a_over_http() {
    let task = task("exp1a");
    let expected = expected_names(&task.trial);
    let model = Competent::new(&task);
    let (report, server) = run_competent(task, model);
    assert_completed(&report);
    assert_eq!(ok_names(&report), expected, "{}", describe(&report));
    assert!(
        report.tool_calls.iter().all(|c| c.ok),
        "{}",
        describe(&report)
    );

    // The point the VLM gave reached the scene graph through the model's own substitution.
    let point_result = &report.tool_calls[1].result;
    let point = point_of(&result_value(point_result));
    let added = &report.tool_calls[2];
    assert_eq!(added.name, "add_object_to_scenegraph");
    assert_eq!(point_of(&added.arguments["coordinates"]), point);
    let spot = report
        .final_graph
        .node("spot_between_apple_and_yarn")
        .expect("the spot was added");
    assert_eq!(spot.coordinates, Some(point));
    assert!(report.tool_calls[5].result.contains("placed 'orange'"));
    let orange = report.final_graph.node("orange").expect("orange node");
    assert_eq!(orange.coordinates, Some(point));

    // The models wrote the initial graph (exp1a asks for it), right against ground truth.
    assert_eq!(report.initial_graph, InitialGraph::Generated);
    let generation = report.graph_generation.as_ref().expect("generated");
    let score = generation.score.as_ref().expect("a graph");
    assert!(score.correct(), "{score:?}");
    assert_eq!(score.matched.len(), 3);
    assert_eq!(report.start_graph.parent("yarn"), Some("table"));

    // The reference plan passed the symbolic check at once: one planner exchange.
    let log = server.received();
    assert_eq!(requests_for(&log, PLANNER_MODEL).len(), 1);
    assert_eq!(report.plans.len(), 1);
    // One request wrote the graph; every other interaction request offered the scenario's
    // tools and was answered once.
    let (graph_requests, interaction): (Vec<_>, Vec<_>) = requests_for(&log, INTERACTION_MODEL)
        .into_iter()
        .partition(|r| r.chat.as_ref().is_some_and(|c| c.tools.is_empty()));
    assert_eq!(graph_requests.len(), 1);
    assert_eq!(repeated_bodies(&interaction), 0);
    for request in &interaction {
        let chat = request.chat.as_ref().expect("a chat request");
        let offered: Vec<&str> = chat.tools.iter().map(|t| t.name.as_str()).collect();
        assert!(offered.contains(&"pick_object") && offered.contains(&PLAN_TOOL));
    }
}

#[test]
fn a_competent_model_completes_exp1c_over_http() {
    let task = task("exp1c");
    let expected = expected_names(&task.trial);
    let model = Competent::new(&task);
    let (report, _server) = run_competent(task, model);
    assert_completed(&report);
    assert_eq!(ok_names(&report), expected, "{}", describe(&report));
    assert_eq!(
        report.final_graph.parent("screwdriver"),
        Some("container"),
        "{}",
        describe(&report)
    );
}

#[test]
fn a_competent_model_stacks_the_blocks_of_exp2a_over_http() {
    let task = task("exp2a");
    let expected = expected_names(&task.trial);
    let model = Competent::new(&task);
    let (report, _server) = run_competent(task, model);
    assert_completed(&report);
    assert_eq!(ok_names(&report), expected, "{}", describe(&report));
    let tower = [
        "white_block",
        "red_block",
        "blue_block",
        "green_block",
        "yellow_block",
    ];
    for pair in tower.windows(2) {
        assert_eq!(
            report.final_graph.parent(pair[1]),
            Some(pair[0]),
            "{}",
            describe(&report)
        );
    }
}

#[test]
fn malformed_tool_arguments_are_answered_with_the_problem_and_the_model_recovers() {
    let task = task("exp1a");
    let expected = expected_names(&task.trial);
    let model = Competent::new(&task)
        .with_mistakes(2, [Mistake::TruncatedJson])
        .with_mistakes(4, [Mistake::ArgumentsNotAnObject]);
    let (report, _server) = run_competent(task, model);
    assert_completed(&report);
    assert_eq!(ok_names(&report), expected, "{}", describe(&report));

    let broken = refused(&report, "add_object_to_scenegraph");
    assert_eq!(broken.len(), 1, "{}", describe(&report));
    assert!(
        broken[0].result.contains("not valid JSON"),
        "{}",
        broken[0].result
    );
    // The raw text is kept in the record when it does not parse.
    assert!(broken[0].arguments.is_string(), "{:?}", broken[0].arguments);
    let array = refused(&report, "pick_object");
    assert_eq!(array.len(), 1, "{}", describe(&report));
    assert!(
        array[0].result.contains("must be a JSON object"),
        "{}",
        array[0].result
    );
    // Each refusal is followed directly by the same tool called correctly.
    for (i, c) in report.tool_calls.iter().enumerate().filter(|(_, c)| !c.ok) {
        let next = &report.tool_calls[i + 1];
        assert!(next.ok && next.name == c.name, "{}", describe(&report));
    }
    // The refused add changed nothing: the correct one could add the node (no duplicate).
    assert!(
        report
            .final_graph
            .node("spot_between_apple_and_yarn")
            .is_some()
    );
}

#[test]
fn wrong_tool_and_node_names_are_answered_with_the_closest_names_and_corrected() {
    let task = task("exp1a");
    let expected = expected_names(&task.trial);
    let model = Competent::new(&task).with_mistakes(
        4,
        [
            Mistake::WrongToolName("pick_up_object"),
            Mistake::MisspeltNode {
                parameter: "object_name",
                name: "oragne",
            },
        ],
    );
    let (report, _server) = run_competent(task, model);
    assert_completed(&report);
    assert_eq!(ok_names(&report), expected, "{}", describe(&report));

    let no_tool = refused(&report, "pick_up_object");
    assert_eq!(no_tool.len(), 1, "{}", describe(&report));
    let text = &no_tool[0].result;
    assert!(
        text.contains("no tool `pick_up_object`") && text.contains("did you mean `pick_object`"),
        "{text}"
    );
    let misspelt = refused(&report, "pick_object");
    assert_eq!(misspelt.len(), 1, "{}", describe(&report));
    assert_eq!(misspelt[0].arguments["object_name"], "oragne");
    let (wrong, suggestion) =
        suggested_name(&misspelt[0].result).expect("the refusal offers close names");
    assert_eq!((wrong.as_str(), suggestion.as_str()), ("oragne", "orange"));
    // The model took the name from the refusal, and the pick went through.
    let pick = report
        .tool_calls
        .iter()
        .find(|c| c.ok && c.name == "pick_object")
        .expect("a successful pick");
    assert_eq!(pick.arguments["object_name"], "orange");
}

#[test]
fn rule_violations_are_refused_with_a_reason_and_move_nothing() {
    // Given the scenario's graph, in which nothing has coordinates yet (a generated graph
    // comes with every object localised).
    let mut scenario = Scenario::embedded("exp1a").expect("embedded scenario");
    scenario.initial_graph = InitialGraph::Given;
    let task = task_of(scenario);
    let expected = expected_names(&task.trial);
    let orange_at_start = task.trial.world.centroid("orange").expect("an orange");
    assert!(
        task.trial
            .scene_graph
            .node("apple")
            .is_some_and(|n| n.coordinates.is_none())
    );
    let model = Competent::new(&task)
        // Step 3 scans the orange: picking it first is picking it unlocalised.
        .with_mistakes(
            3,
            [Mistake::Call(
                "pick_object",
                json!({"object_name": "orange"}),
            )],
        )
        // Step 4 picks it: the place is sent in the same turn.
        .with_mistakes(4, [Mistake::WithNextStep])
        // Step 5 places it: a scan while it is in the gripper.
        .with_mistakes(
            5,
            [Mistake::Call(
                "scan_and_update_coordinates_in_scene_graph",
                json!({"targets_to_scan": ["apple"]}),
            )],
        );
    let (report, _server) = run_competent(task, model);
    assert_completed(&report);
    assert_eq!(ok_names(&report), expected, "{}", describe(&report));

    let picks = refused(&report, "pick_object");
    assert_eq!(picks.len(), 1, "{}", describe(&report));
    assert!(
        picks[0].result.contains("no coordinates") && picks[0].result.contains("localise it"),
        "{}",
        picks[0].result
    );
    // The scan after the refused pick sees the orange where the trial laid it out.
    let scan = report
        .tool_calls
        .iter()
        .find(|c| c.ok && c.name == "scan_and_update_coordinates_in_scene_graph")
        .expect("a scan");
    let seen = point_of(&result_value(&scan.result)["orange"]);
    let moved_m = (seen[0] - orange_at_start.x).hypot(seen[1] - orange_at_start.y);
    assert!(
        moved_m < 0.02,
        "the orange moved {moved_m} m: {}",
        scan.result
    );

    let places = refused(&report, "place_object");
    assert_eq!(places.len(), 1, "{}", describe(&report));
    assert!(
        places[0].result.contains("only one movement"),
        "{}",
        places[0].result
    );
    let pick = report
        .tool_calls
        .iter()
        .find(|c| c.ok && c.name == "pick_object")
        .expect("a pick");
    assert_eq!(pick.turn, places[0].turn, "pick and place came in one turn");

    let scans = refused(&report, "scan_and_update_coordinates_in_scene_graph");
    assert_eq!(scans.len(), 1, "{}", describe(&report));
    assert!(
        scans[0].result.contains("wrist camera") && scans[0].result.contains("`orange`"),
        "{}",
        scans[0].result
    );
    // The refused scan wrote nothing: the apple still has no coordinates.
    assert_eq!(
        report.final_graph.node("apple").map(|n| n.coordinates),
        Some(None)
    );
}

/// Runs exp1a against a server that answers the interaction request number `at` (1-based)
/// with `fault(reply)` instead of `reply`, through an interaction endpoint `tune` adjusts.
fn run_with_fault(
    at: usize,
    fault: impl Fn(Reply) -> Reply + Send + 'static,
    tune: impl FnOnce(EndpointConfig) -> EndpointConfig,
) -> (EpisodeReport, TestServer, Vec<String>) {
    let task = task("exp1a");
    let expected = expected_names(&task.trial);
    let mut model = Competent::new(&task);
    let mut seen = 0;
    let server = TestServer::with_handler(move |request| {
        let reply = model.answer(request);
        if request.model.as_deref() != Some(INTERACTION_MODEL) {
            return reply;
        }
        seen += 1;
        if seen == at { fault(reply) } else { reply }
    });
    let driver = driver(
        client(tune(server.endpoint(INTERACTION_MODEL))),
        client(server.endpoint(PLANNER_MODEL)),
    );
    (run(task, driver, None), server, expected)
}

#[test]
fn a_server_error_mid_run_is_retried_and_the_task_completes() {
    // Interaction request 5 of 10 asks for the scan (plan, confirmation, point and add before).
    let (report, server, expected) =
        run_with_fault(5, |_| Reply::status(500, "upstream overloaded"), |e| e);
    assert_completed(&report);
    // The retry did not run any tool twice.
    let names: Vec<&str> = report.tool_calls.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, expected, "{}", describe(&report));
    let log = server.received();
    assert_eq!(repeated_bodies(&requests_for(&log, INTERACTION_MODEL)), 1);
}

#[test]
fn a_reply_past_the_timeout_is_retried_and_the_task_completes() {
    let (report, server, expected) = run_with_fault(
        5,
        |reply| reply.delayed(2.0),
        |endpoint| EndpointConfig {
            timeout_secs: 0.5,
            max_retries: 3,
            ..endpoint
        },
    );
    assert_completed(&report);
    let names: Vec<&str> = report.tool_calls.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, expected, "{}", describe(&report));
    let log = server.received();
    assert!(repeated_bodies(&requests_for(&log, INTERACTION_MODEL)) >= 1);
}

const SECRET: &str = "sk-agent-e2e-7d41c0a9-must-never-appear";
const KEY_VAR: &str = "GRASPGRAPH_AGENT_TEST_KEY";

/// A writer into a shared buffer, for the tracing output.
#[derive(Clone, Default)]
struct Captured(Arc<Mutex<Vec<u8>>>);

impl std::io::Write for Captured {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .extend_from_slice(buf);
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Captured {
    fn text(&self) -> String {
        String::from_utf8_lossy(&self.0.lock().unwrap_or_else(PoisonError::into_inner)).into_owned()
    }
}

/// Every file under `dir`, recursively.
fn files_under(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).expect("readable folder").flatten() {
        let path = entry.path();
        if path.is_dir() {
            out.extend(files_under(&path));
        } else {
            out.push(path);
        }
    }
    out
}

#[test]
fn the_api_key_is_sent_as_bearer_and_appears_in_no_report_transcript_file_or_log() {
    // Everything traced in this process, from every thread, the `log` records of the HTTP
    // library included at the level the providers crate documents as safe (debug).
    let captured = Captured::default();
    let writer = captured.clone();
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::new("trace,ureq=debug"))
        .with_writer(move || writer.clone())
        .with_ansi(false)
        .try_init()
        .expect("no other test installs a subscriber");

    let task = task("exp1a");
    let mut model = Competent::new(&task);
    let bearer = format!("Bearer {SECRET}");
    let mut planner_requests = 0;
    let server = TestServer::with_handler(move |request| {
        let authorization = request.header("authorization").unwrap_or_default();
        if authorization != bearer {
            return Reply::status(401, "wrong or missing key");
        }
        if request.model.as_deref() == Some(PLANNER_MODEL) {
            planner_requests += 1;
            // The first planner call fails on both attempts with a body echoing the header.
            if planner_requests <= 2 {
                return Reply::status(500, format!("backend saw {authorization}"));
            }
        }
        model.answer(request)
    });
    let keyed = |endpoint: EndpointConfig| {
        OpenAiClient::with_env(endpoint.with_api_key_env(KEY_VAR), |name| {
            (name == KEY_VAR).then(|| SECRET.to_owned())
        })
        .expect("the key variable is set")
    };
    let interaction = keyed(server.endpoint(INTERACTION_MODEL));
    let planner = keyed(EndpointConfig {
        max_retries: 1,
        ..server.endpoint(PLANNER_MODEL)
    });
    assert!(!format!("{interaction:?}{planner:?}").contains(SECRET));

    let out = tempfile::tempdir().expect("a temporary folder");
    let transcript =
        TranscriptWriter::append(out.path().join("transcript.jsonl")).expect("transcript opens");
    let usage = UsageTotals::new();
    let recorded = |client: OpenAiClient, layer: &str| {
        Recorded::new(client, layer, Some(transcript.clone()), usage.clone())
    };
    let driver = Driver::model(
        Box::new(recorded(interaction, "interaction")),
        Box::new(Planner::new(
            recorded(planner, "planner"),
            PlannerConfig::default(),
        )),
    );
    let report = run(task, driver, Some(out.path()));
    assert_completed(&report);

    let log = server.received();
    assert!(
        log.iter()
            .all(|r| r.header("authorization") == Some(format!("Bearer {SECRET}").as_str()))
    );
    // The failed plan call reached the model with the echoed key scrubbed.
    let failed_plan = refused(&report, PLAN_TOOL);
    assert_eq!(failed_plan.len(), 1, "{}", describe(&report));
    assert!(
        failed_plan[0].result.contains("HTTP 500") && failed_plan[0].result.contains("<redacted>"),
        "{}",
        failed_plan[0].result
    );

    let report_json = serde_json::to_string(&report).expect("the report serialises");
    assert!(!report_json.contains(SECRET));
    assert!(!format!("{report:?}").contains(SECRET));

    let entries = read_transcript(&out.path().join("transcript.jsonl"))
        .expect("transcript reads")
        .entries;
    assert!(
        entries
            .iter()
            .any(|e| e.layer == "planner" && e.error.is_some())
    );
    assert!(entries.iter().any(|e| e.layer == "interaction"));
    let files = files_under(out.path());
    assert!(files.len() >= 3, "{files:?}");
    for file in &files {
        let bytes = std::fs::read(file).expect("readable file");
        assert!(
            !bytes.windows(SECRET.len()).any(|w| w == SECRET.as_bytes()),
            "{} holds the key",
            file.display()
        );
    }

    let traced = captured.text();
    assert!(
        traced.contains(server.base_url()) && traced.contains("retrying chat completion"),
        "the client's events were captured: {traced}"
    );
    assert!(!traced.contains(SECRET), "the key was logged");
}

#[test]
fn a_generated_graph_of_a_stacked_tower_holds_its_stacking_and_the_puzzle_is_solved() {
    // Exp. II-B is given its graph in the paper; here the models write it: the discs stand on
    // each other on a base, which the VLM's listing says and the graph must keep, and the scan
    // must tell the stacked discs apart.
    let mut scenario = Scenario::embedded("exp2b").expect("embedded scenario");
    scenario.initial_graph = InitialGraph::Generated;
    let task = task_of(scenario);
    let reference = task.trial.scene_graph.clone();
    let model = Competent::new(&task);
    let (report, _server) = run_competent(task, model);
    let score = report
        .graph_generation
        .as_ref()
        .and_then(|g| g.score.as_ref())
        .expect("a generated graph");
    assert!(score.correct(), "{score:?}");
    for disc in ["disc_1", "disc_2", "disc_3"] {
        assert_eq!(
            report.start_graph.parent(disc),
            reference.parent(disc),
            "{disc}"
        );
    }
    assert_completed(&report);
}
