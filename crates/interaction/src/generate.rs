//! Scene-graph generation: the models write the initial scene graph, as in the paper's Exps. I-A,
//! I-B and II-A.
//!
//! 1. From the overview (top) vantage point the VLM is asked to list the objects it sees and
//!    where they are. The VLM then outlines the objects listed (the scan's box query); an
//!    outline lying within a much larger one is passed on as a hint that the object is inside
//!    or on top of the other.
//! 2. The LLM writes the graph in the paper's JSON format (`workspace` → `table` → objects, with
//!    `affordance`, `contains`, `position_in_cartesian_space`, `things_to_know`, `coordinates`),
//!    under a JSON-schema response format whose keys are the names seen, in snake_case, and in
//!    which an object's `contains` may name only objects at least half within its outline.
//! 3. The answer is validated by the scene-graph crate plus the format's own rules (snake_case
//!    names, everything under the table); an invalid answer goes back to the model with its
//!    problems, a bounded number of times. When the repairs are spent and the only problem left
//!    is objects in no container, those are placed where the top view shows them, or else on
//!    the table (the scene graph's default container), and reported.
//! 4. Every object node is localised by the same scan as `scan_and_update_coordinates_in_scene_graph`
//!    and its coordinates are written through the scene graph's edit API. A node the scan cannot
//!    find keeps `[]` and is reported: coordinates are never invented, nor taken from the LLM.

use graspgraph_perception::geometry::{box_area, box_overlap};
use graspgraph_perception::parse::parse_boxes;
use graspgraph_perception::scan::{self, PerceptionOptions};
use graspgraph_perception::{PerceptionError, ScanReport, Viewpoints, Vlm, VlmError, VlmQuery};
use graspgraph_providers::{ChatModel, ChatRequest, Message, ProviderError, ResponseFormat};
use graspgraph_scene_graph::{
    DEFAULT_CONTAINER as TABLE, ROOT, SceneGraph, SceneGraphError, ValidationError,
};
use serde_json::{Value, json};

/// The question that asks the VLM for an inventory of the top view.
pub const LIST_QUESTION: &str = "List every separate object you can see on the table, one per line, \
     as `name: where it is` (on the table, inside another object, or on top of another object). \
     Use short common names such as `apple` or `small box`. Do not list the table itself.";

/// How a scene graph is generated.
#[derive(Debug, Clone)]
pub struct GenerateOptions {
    /// Settings of the scan that localises the objects (annotated images folder).
    pub perception: PerceptionOptions,
    /// How many times an invalid graph is sent back to the model with its problems.
    pub max_repairs: usize,
    /// Sampling temperature for the model (`None`: the provider's default).
    pub temperature: Option<f32>,
}

impl Default for GenerateOptions {
    /// One repair, the provider's temperature.
    fn default() -> Self {
        Self {
            perception: PerceptionOptions::default(),
            max_repairs: 1,
            temperature: None,
        }
    }
}

/// A generated scene graph and how it came about.
#[derive(Debug, Clone)]
pub struct GeneratedGraph {
    /// The graph, valid, with the coordinates the scan measured.
    pub graph: SceneGraph,
    /// Node names of the objects the camera saw, in the order found.
    pub seen: Vec<String>,
    /// The VLM's answer to [`LIST_QUESTION`].
    pub vlm_answer: String,
    /// `(object, other)`: in the top view the object's outline lies within the other's (inside
    /// it or on top of it), as the model was told.
    pub within: Vec<(String, String)>,
    /// Objects the camera saw that the model wrote no node for.
    pub left_out: Vec<String>,
    /// Answers the model gave (1 when the first was valid).
    pub attempts: usize,
    /// `(node, container)` for the nodes the model's last answer put in no container, placed
    /// once the repairs were spent: where the top view shows them ([`GeneratedGraph::within`])
    /// or else on the table, the scene graph's default container.
    pub placed_by_default: Vec<(String, String)>,
    /// The scan of every object node: `located` with centroids (base frame, metres), the nodes
    /// it did not find, views, notes and timings.
    pub scan: ScanReport,
}

impl GeneratedGraph {
    /// Object nodes the scan did not find (absent, hidden, or not separable in 3D); their
    /// coordinates are `[]`.
    pub fn not_localised(&self) -> Vec<&str> {
        self.scan
            .not_seen
            .iter()
            .chain(&self.scan.unlocated)
            .map(String::as_str)
            .collect()
    }
}

/// One problem of a model's scene graph, written for the model that has to fix it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Defect {
    /// The answer holds no JSON object.
    #[error(
        "the answer holds no JSON object: write the whole scene graph as one JSON object whose keys are node names"
    )]
    NoJson,
    /// The JSON text is malformed.
    #[error("the JSON is malformed at line {line}, column {column}: {message}; write valid JSON")]
    Json {
        /// Line of the error (1-based).
        line: usize,
        /// Column of the error (1-based).
        column: usize,
        /// The parser's message.
        message: String,
    },
    /// The scene-graph crate refused the text for another reason.
    #[error("the scene graph was refused: {message}")]
    Rejected {
        /// The scene-graph crate's message.
        message: String,
    },
    /// The scene-graph crate rejected the graph (names the node and the field).
    #[error("{0}")]
    Invalid(ValidationError),
    /// A node name is not snake_case.
    #[error(
        "{node}: node names are snake_case (lower-case words joined by `_`); call it `{suggestion}`"
    )]
    NotSnakeCase {
        /// The node.
        node: String,
        /// The same name in snake_case.
        suggestion: String,
    },
    /// There is no `table` node.
    #[error(
        "table: the graph has no `table` node; `workspace` contains `table`, and the table contains the objects on it"
    )]
    MissingTable,
    /// A node other than the table sits directly in the workspace.
    #[error(
        "{node}: is listed in `workspace`'s contains; the workspace contains only `table`, so list `{node}` in the contains of the table (or of the object it is in or on)"
    )]
    OutsideTable {
        /// The node.
        node: String,
    },
}

/// Why no scene graph could be generated.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum GenerateError {
    /// The overview frame could not be taken (the camera is blocked while holding, no vantage
    /// point, a failed capture).
    #[error("the overview could not be captured: {0}")]
    Overview(#[source] PerceptionError),
    /// The VLM failed.
    #[error(transparent)]
    Vlm(#[from] VlmError),
    /// The VLM listed nothing.
    #[error(
        "the VLM listed no object in the overview (it answered {answer:?}); there is nothing to write a scene graph about"
    )]
    NothingSeen {
        /// The VLM's answer to the listing question.
        answer: String,
    },
    /// The scene-graph model failed.
    #[error("the scene-graph model failed: {0}")]
    Model(#[from] ProviderError),
    /// The model's graph was still invalid after every repair.
    #[error("the model's scene graph is still invalid after {attempts} answer(s): {}", defect_list(.defects))]
    Invalid {
        /// Answers the model gave.
        attempts: usize,
        /// The problems of the last answer.
        defects: Vec<Defect>,
        /// The last answer.
        answer: String,
    },
    /// The scan failed.
    #[error("the scan failed: {0}")]
    Scan(#[from] PerceptionError),
    /// Writing the measured coordinates failed.
    #[error("writing coordinates into the scene graph failed: {0}")]
    SceneGraph(#[from] SceneGraphError),
}

fn defect_list(defects: &[Defect]) -> String {
    defects
        .iter()
        .map(Defect::to_string)
        .collect::<Vec<_>>()
        .join("; ")
}

/// Generates the initial scene graph of the workspace the camera sees: the VLM lists the
/// objects, `model` writes the graph, a scan measures the coordinates (see the module doc).
///
/// # Errors
/// [`GenerateError`]: camera blocked or not movable, VLM or model failure, nothing seen, a graph
/// still invalid after `options.max_repairs` repairs, a failed scan.
pub fn generate_scene_graph(
    cell: &mut (impl Viewpoints + ?Sized),
    vlm: &mut (impl Vlm + ?Sized),
    model: &mut (impl ChatModel + ?Sized),
    options: &GenerateOptions,
) -> Result<GeneratedGraph, GenerateError> {
    let view = see_objects(cell, vlm)?;
    let within = nested_outlines(&view.outlines);
    let (seen, vlm_answer) = (view.seen, view.answer);
    let Written {
        mut graph,
        attempts,
        placed_by_default,
    } = write_graph(model, &seen, &vlm_answer, &view.outlines, &within, options)?;
    let left_out: Vec<String> = seen
        .iter()
        .filter(|name| !graph.contains_node(name))
        .cloned()
        .collect();
    let objects: Vec<String> = graph.object_names().map(str::to_string).collect();
    // Coordinates come from the scan only: whatever the model wrote is dropped.
    for name in &objects {
        graph.set_coordinates(name, None)?;
    }
    let report = scan::scan(cell, vlm, &objects, &[], &options.perception)?;
    for located in &report.located {
        graph.set_coordinates(&located.name, Some(located.position))?;
    }
    Ok(GeneratedGraph {
        graph,
        seen,
        vlm_answer,
        within,
        left_out,
        attempts,
        placed_by_default,
        scan: report,
    })
}

/// What the overview showed.
struct Overview {
    /// Snake_case names of the objects seen.
    seen: Vec<String>,
    /// The VLM's answer to the listing question.
    answer: String,
    /// The top-view outline (pixel box) of each object seen that the VLM outlined.
    outlines: Outlines,
}

/// Object names with their top-view boxes, `[x_min, y_min, x_max, y_max]` in pixels.
type Outlines = Vec<(String, [f64; 4])>;

/// Captures the overview, asks the VLM for its inventory and outlines the objects seen.
fn see_objects(
    cell: &mut (impl Viewpoints + ?Sized),
    vlm: &mut (impl Vlm + ?Sized),
) -> Result<Overview, GenerateError> {
    let frame = graspgraph_perception::capture_top(cell).map_err(GenerateError::Overview)?;
    let answer = vlm.ask(
        &VlmQuery::Vqa {
            question: LIST_QUESTION.to_string(),
        },
        &frame,
    )?;
    let mut seen: Vec<String> = Vec::new();
    for name in parse_object_list(&answer) {
        let name = snake_case(&name);
        if !seen.contains(&name) {
            seen.push(name);
        }
    }
    if seen.is_empty() {
        return Err(GenerateError::NothingSeen { answer });
    }
    let outlines = vlm.ask(
        &VlmQuery::Boxes {
            objects: seen.clone(),
        },
        &frame,
    )?;
    // Unreadable outlines only cost the hints; the scan asks for boxes again in every view.
    let boxes = parse_boxes(
        &outlines,
        vlm.profile(),
        frame.depth.width,
        frame.depth.height,
    )
    .unwrap_or_default();
    let outlines = seen
        .iter()
        .filter_map(|name| {
            boxes
                .iter()
                .find(|b| snake_case(&b.label) == *name)
                .map(|b| (name.clone(), b.bbox_px))
        })
        .collect();
    Ok(Overview {
        seen,
        answer,
        outlines,
    })
}

/// The fraction of box `a`'s area that lies inside box `b`.
fn share_inside(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    box_overlap(a, b) / box_area(a).max(f64::MIN_POSITIVE)
}

/// Whether the top view allows `outer` to hold `inner` (inside or on top): at least half of
/// `inner`'s outline lies within `outer`'s. Without an outline of either, nothing is ruled out.
fn may_hold(outlines: &Outlines, outer: &str, inner: &str) -> bool {
    let find = |name: &str| outlines.iter().find(|(n, _)| n == name).map(|(_, b)| b);
    match (find(outer), find(inner)) {
        (Some(b), Some(a)) => outer != inner && share_inside(a, b) >= 0.5,
        _ => outer != inner,
    }
}

/// `(object, other)` for each object whose outline lies within a larger object's: at least 90 %
/// of its box inside the other box, which is at least twice its area. The smallest such other.
fn nested_outlines(outlines: &Outlines) -> Vec<(String, String)> {
    let mut within = Vec::new();
    for (inner, a) in outlines {
        let holder = outlines
            .iter()
            .filter(|(other, b)| {
                other != inner && box_area(b) >= 2.0 * box_area(a) && share_inside(a, b) >= 0.9
            })
            .min_by(|(_, b), (_, c)| box_area(b).total_cmp(&box_area(c)));
        if let Some((other, _)) = holder {
            within.push((inner.clone(), other.clone()));
        }
    }
    within
}

/// A valid graph from the model.
struct Written {
    graph: SceneGraph,
    /// Answers read.
    attempts: usize,
    /// `(node, container)` placed by [`place_uncontained`].
    placed_by_default: Vec<(String, String)>,
}

/// Asks the model for the graph and validates it, repairing within the budget.
fn write_graph(
    model: &mut (impl ChatModel + ?Sized),
    seen: &[String],
    vlm_answer: &str,
    outlines: &Outlines,
    within: &[(String, String)],
    options: &GenerateOptions,
) -> Result<Written, GenerateError> {
    let mut messages = vec![Message::system(SYSTEM_PROMPT)];
    for example in EXAMPLES {
        let objects: Vec<String> = example.objects.iter().map(|o| (*o).to_string()).collect();
        let within: Vec<(String, String)> = example
            .within
            .iter()
            .map(|(a, b)| ((*a).to_string(), (*b).to_string()))
            .collect();
        messages.push(Message::user(request_text(
            &objects,
            example.listing,
            &within,
        )));
        messages.push(Message::assistant(example.graph));
    }
    messages.push(Message::user(request_text(
        seen,
        listing_for_model(vlm_answer),
        within,
    )));
    let format = response_format(seen, outlines);
    // About 100 tokens per node of JSON, plus room; a token budget keeps a looping model short.
    let max_tokens = u32::try_from(120 * (seen.len() + 2) + 100).unwrap_or(u32::MAX);
    let mut attempts = 0;
    loop {
        let request = ChatRequest {
            messages: messages.clone(),
            response_format: Some(format.clone()),
            temperature: options.temperature,
            max_tokens: Some(max_tokens.min(4096)),
            ..ChatRequest::default()
        };
        let answer = model.complete(&request)?.message.text_content();
        attempts += 1;
        match check_graph(&answer) {
            Ok(graph) => {
                return Ok(Written {
                    graph,
                    attempts,
                    placed_by_default: Vec::new(),
                });
            }
            Err(defects) if attempts > options.max_repairs => {
                return match place_uncontained(&answer, &defects, within) {
                    Some((graph, placed_by_default)) => Ok(Written {
                        graph,
                        attempts,
                        placed_by_default,
                    }),
                    None => Err(GenerateError::Invalid {
                        attempts,
                        defects,
                        answer,
                    }),
                };
            }
            Err(defects) => {
                let lines: Vec<String> = defects.iter().map(|d| format!("- {d}")).collect();
                messages.push(Message::assistant(answer));
                messages.push(Message::user(format!(
                    "This scene graph is not valid:\n{}\nSend the whole scene graph again as one JSON object, with these problems fixed.",
                    lines.join("\n")
                )));
            }
        }
    }
}

/// When the only problems of the last answer are nodes in no container, places each where the
/// top view shows it (within another object's outline, see [`nested_outlines`]) or else on the
/// table, the scene graph's default container (as `add_object_to_scenegraph` does for an object
/// given none). Returns the graph and `(node, container)` for each node placed, or `None` when
/// other problems remain.
fn place_uncontained(
    answer: &str,
    defects: &[Defect],
    within: &[(String, String)],
) -> Option<(SceneGraph, Vec<(String, String)>)> {
    let nodes: Vec<String> = defects
        .iter()
        .map(|d| match d {
            Defect::Invalid(ValidationError::Uncontained { node }) => Some(node.clone()),
            _ => None,
        })
        .collect::<Option<_>>()?;
    let mut value: Value = serde_json::from_str(json_object_text(answer)?).ok()?;
    let mut placed = Vec::new();
    for node in nodes {
        let container = within
            .iter()
            .find(|(inner, _)| *inner == node)
            .map(|(_, outer)| outer.as_str())
            .filter(|outer| value.get(*outer).is_some())
            .unwrap_or(TABLE);
        value
            .get_mut(container)?
            .get_mut("contains")?
            .as_array_mut()?
            .push(Value::String(node.clone()));
        placed.push((node, container.to_string()));
    }
    let graph = check_graph(&value.to_string()).ok()?;
    Some((graph, placed))
}

/// The VLM's answer as the model is shown it, when it said something usable.
fn listing_for_model(answer: &str) -> Option<&str> {
    let answer = answer.trim();
    (!parse_object_list(answer).is_empty()).then_some(answer)
}

/// Reads a model's answer as a scene graph in the paper's format and checks the format's rules.
///
/// # Errors
/// Every problem found, each naming the node (and field) at fault.
pub fn check_graph(answer: &str) -> Result<SceneGraph, Vec<Defect>> {
    let Some(text) = json_object_text(answer) else {
        return Err(vec![Defect::NoJson]);
    };
    let mut defects = Vec::new();
    let graph = match SceneGraph::from_json_str(text) {
        Ok(graph) => {
            if !graph.contains_node(TABLE) {
                defects.push(Defect::MissingTable);
            }
            for child in graph.children(ROOT) {
                if child != TABLE {
                    defects.push(Defect::OutsideTable {
                        node: child.to_string(),
                    });
                }
            }
            Some(graph)
        }
        Err(SceneGraphError::Json {
            line,
            column,
            message,
        }) => {
            defects.push(Defect::Json {
                line,
                column,
                message,
            });
            None
        }
        Err(SceneGraphError::Invalid(errors)) => {
            defects.extend(errors.0.into_iter().map(Defect::Invalid));
            None
        }
        Err(other) => {
            defects.push(Defect::Rejected {
                message: other.to_string(),
            });
            None
        }
    };
    // Names are checked on the plain JSON, so that they are reported with the other problems.
    if let Ok(Value::Object(nodes)) = serde_json::from_str::<Value>(text) {
        for name in nodes.keys() {
            let suggestion = snake_case(name);
            if suggestion != *name {
                defects.push(Defect::NotSnakeCase {
                    node: name.clone(),
                    suggestion,
                });
            }
        }
    }
    match graph {
        Some(graph) if defects.is_empty() => Ok(graph),
        _ => Err(defects),
    }
}

/// The answer from its first `{` to its last `}` (models wrap JSON in fences and prose).
fn json_object_text(answer: &str) -> Option<&str> {
    let start = answer.find('{')?;
    let end = answer.rfind('}')?;
    answer.get(start..=end)
}

/// Reads the object names out of a VLM's inventory answer: a JSON list of names (or of objects
/// with a `name` or `label`), or lines / comma-separated items such as `- an apple: on the table`.
/// Descriptions after the name, articles, bullets and numbering are dropped; a refusal ("I cannot
/// tell.") gives no names.
pub fn parse_object_list(answer: &str) -> Vec<String> {
    let items = json_list(answer).unwrap_or_else(|| {
        let lines: Vec<&str> = answer
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty() && !l.starts_with("```"))
            .collect();
        match lines.as_slice() {
            [single] => single
                .split([',', ';'])
                .flat_map(|part| part.split(" and "))
                .map(str::to_string)
                .collect(),
            _ => lines.into_iter().map(str::to_string).collect(),
        }
    });
    // A set beside the list: an answer of many lines is read in linear time.
    let mut seen = std::collections::HashSet::new();
    let mut names = Vec::new();
    for item in items {
        if let Some(name) = clean_item(&item)
            && seen.insert(name.clone())
        {
            names.push(name);
        }
    }
    names
}

/// The answer's JSON list of names, if it holds one.
fn json_list(answer: &str) -> Option<Vec<String>> {
    let start = answer.find('[')?;
    let end = answer.rfind(']')?;
    let Ok(Value::Array(items)) = serde_json::from_str::<Value>(answer.get(start..=end)?) else {
        return None;
    };
    Some(
        items
            .iter()
            .filter_map(|item| match item {
                Value::String(s) => Some(s.clone()),
                Value::Object(o) => ["name", "label", "object"]
                    .iter()
                    .find_map(|k| o.get(*k).and_then(Value::as_str))
                    .map(str::to_string),
                _ => None,
            })
            .collect(),
    )
}

/// One inventory item reduced to the object's name, or `None` when it names no object.
fn clean_item(item: &str) -> Option<String> {
    // Bullets and numbering ("- ", "2. ", "3) ") go first, so that `.` can end the name.
    let lower = item
        .trim_start_matches(|c: char| {
            c.is_ascii_digit() || c.is_whitespace() || matches!(c, '-' | '*' | '•' | '.' | ')')
        })
        .to_lowercase();
    // The name ends where its description starts.
    let mut name = lower
        .split([':', '(', '.', '—'])
        .next()
        .unwrap_or_default()
        .to_string();
    for cut in [
        " - ",
        " on ",
        " inside ",
        " in ",
        " next to ",
        " near ",
        " at ",
    ] {
        if let Some(i) = name.find(cut) {
            name.truncate(i);
        }
    }
    let words: Vec<&str> = name
        .split(|c: char| !(c.is_alphanumeric() || c == '_' || c == '-'))
        .filter(|w| !w.is_empty())
        .collect();
    // Numbering ("1"), lead-ins ("i see", "there is") and articles: skipped at once, so that a
    // line of thousands of them costs one pass.
    let lead = |word: &str| {
        word.chars().all(|c| c.is_ascii_digit())
            || matches!(
                word,
                "a" | "an" | "the" | "one" | "some" | "i" | "see" | "can" | "there" | "is" | "are"
            )
    };
    let words = &words[words.iter().take_while(|w| lead(w)).count()..];
    let refusal = words.iter().any(|w| {
        matches!(
            *w,
            "cannot" | "can't" | "not" | "no" | "nothing" | "sorry" | "unable" | "none" | "yes"
        )
    });
    let name = words.join(" ");
    let is_table = matches!(name.as_str(), "table" | "tabletop" | "workspace");
    (!name.is_empty() && words.len() <= 4 && !refusal && !is_table).then_some(name)
}

/// `"Red Onion"` → `"red_onion"`: lower case, every run of other characters one `_`.
pub fn snake_case(name: &str) -> String {
    name.to_lowercase()
        .split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty())
        .collect::<Vec<_>>()
        .join("_")
}

const SYSTEM_PROMPT: &str = "You write the initial scene graph of a robot arm's tabletop workspace. \
The scene graph is one JSON object. Each key is a node name; each value has exactly these fields:
- \"affordance\": a list of what the robot can do with it: \"pickable\" for things the two-finger gripper can lift, \"edible\" for food, \"container\" for boxes and bowls things can be put into, \"fixed in space\" for the table; [\"None\"] for the workspace.
- \"contains\": the names of the nodes directly inside it or standing on it.
- \"position_in_cartesian_space\": \"irrelevant\" for the workspace and the table, \"centroid_can_be_obtained\" for every object.
- \"things_to_know\": one short sentence on what it is (colour, shape, size, use), or \"None\".
- \"coordinates\": always [] (the camera measures them afterwards).
Rules:
1. The root node is \"workspace\" and it contains only \"table\". The table contains every object standing on it.
2. An object inside or on top of another object is in that object's \"contains\", not in the table's. Every node except the workspace is in exactly one \"contains\" list.
3. Name the objects exactly as given (snake_case). Add no object that was not seen.
4. Answer with the JSON object only.";

/// A few-shot example: what the model is told, and a good answer.
struct Example {
    objects: &'static [&'static str],
    listing: Option<&'static str>,
    within: &'static [(&'static str, &'static str)],
    graph: &'static str,
}

/// One example with an outline hint and no VLM description, one the other way round.
const EXAMPLES: [Example; 2] = [
    Example {
        objects: &["banana", "blue_bowl", "mug"],
        listing: None,
        within: &[("banana", "blue_bowl")],
        graph: r#"{"workspace": {"affordance": ["None"], "contains": ["table"], "position_in_cartesian_space": "irrelevant", "things_to_know": "None", "coordinates": []}, "table": {"affordance": ["fixed in space"], "contains": ["blue_bowl", "mug"], "position_in_cartesian_space": "irrelevant", "things_to_know": "None", "coordinates": []}, "blue_bowl": {"affordance": ["pickable", "container"], "contains": ["banana"], "position_in_cartesian_space": "centroid_can_be_obtained", "things_to_know": "A wide blue plastic bowl.", "coordinates": []}, "banana": {"affordance": ["pickable", "edible"], "contains": [], "position_in_cartesian_space": "centroid_can_be_obtained", "things_to_know": "A curved yellow fruit, lying in the blue bowl.", "coordinates": []}, "mug": {"affordance": ["pickable", "container"], "contains": [], "position_in_cartesian_space": "centroid_can_be_obtained", "things_to_know": "A white ceramic mug with a handle.", "coordinates": []}}"#,
    },
    Example {
        objects: &["red_cup", "spoon", "tennis_ball"],
        listing: Some("red cup: on the table\nspoon: on the table\ntennis ball: on the table"),
        within: &[],
        graph: r#"{"workspace": {"affordance": ["None"], "contains": ["table"], "position_in_cartesian_space": "irrelevant", "things_to_know": "None", "coordinates": []}, "table": {"affordance": ["fixed in space"], "contains": ["red_cup", "spoon", "tennis_ball"], "position_in_cartesian_space": "irrelevant", "things_to_know": "None", "coordinates": []}, "red_cup": {"affordance": ["pickable", "container"], "contains": [], "position_in_cartesian_space": "centroid_can_be_obtained", "things_to_know": "A small red plastic cup.", "coordinates": []}, "spoon": {"affordance": ["pickable"], "contains": [], "position_in_cartesian_space": "centroid_can_be_obtained", "things_to_know": "A thin metal spoon.", "coordinates": []}, "tennis_ball": {"affordance": ["pickable"], "contains": [], "position_in_cartesian_space": "centroid_can_be_obtained", "things_to_know": "A fuzzy yellow-green ball.", "coordinates": []}}"#,
    },
];

/// The user turn asking for a graph of `objects`, with the VLM's own words when it gave some
/// and the outlines that nest.
fn request_text(objects: &[String], listing: Option<&str>, within: &[(String, String)]) -> String {
    let names = objects.join(", ");
    let mut text = format!("The camera looked at the table from above and saw: {names}.");
    if let Some(listing) = listing {
        text.push_str(&format!(
            "\nThe vision model described the view like this:\n{listing}"
        ));
    }
    for (object, other) in within {
        text.push_str(&format!(
            "\nSeen from above, {object} lies within the outline of {other} (inside it or on top of it)."
        ));
    }
    text.push_str(&format!(
        "\nWrite the scene graph with the nodes workspace, table, {names}."
    ));
    text
}

/// The response format: one key per node (the workspace, the table and the objects seen), each
/// node with the paper's five fields. `contains` may name only nodes of the graph: the
/// workspace holds the table, the table any object, and an object only what the top view
/// allows it to hold ([`may_hold`]).
fn response_format(seen: &[String], outlines: &Outlines) -> ResponseFormat {
    let node = |holds: Vec<String>| {
        let contains = if holds.is_empty() {
            json!({"type": "array", "maxItems": 0})
        } else {
            json!({"type": "array", "items": {"enum": holds}, "maxItems": holds.len()})
        };
        json!({
            "type": "object",
            "properties": {
                "affordance": {"type": "array", "items": {"type": "string"}, "minItems": 1, "maxItems": 4},
                "contains": contains,
                "position_in_cartesian_space": {"type": "string"},
                "things_to_know": {"type": "string"},
                "coordinates": {"type": "array", "items": {"type": "number"}, "maxItems": 0}
            },
            "required": ["affordance", "contains", "position_in_cartesian_space", "things_to_know", "coordinates"],
            "additionalProperties": false
        })
    };
    let mut properties = serde_json::Map::new();
    properties.insert(ROOT.to_string(), node(vec![TABLE.to_string()]));
    properties.insert(TABLE.to_string(), node(seen.to_vec()));
    for outer in seen {
        let holds = seen
            .iter()
            .filter(|inner| may_hold(outlines, outer, inner))
            .cloned()
            .collect();
        properties.insert(outer.clone(), node(holds));
    }
    let keys: Vec<String> = properties.keys().cloned().collect();
    ResponseFormat {
        name: "scene_graph".to_string(),
        schema: json!({
            "type": "object",
            "properties": properties,
            "required": keys,
            "additionalProperties": false
        }),
        // Item limits go beyond what some servers accept in strict mode: a hint for
        // them, a hard constraint for the local model's constrained decoding. Strings carry no
        // `maxLength`: it slowed the local model's decoding by about 40 % (155 s against 108 s
        // for exp1a under load); the token budget bounds the answer instead.
        strict: false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Obstacles, RobotCell};
    use graspgraph_execution::{Executor, RobotModel};
    use graspgraph_perception::SimulatorVlm;
    use graspgraph_perception::parse::BoxDetection;
    use graspgraph_providers::{ChatResponse, Usage};
    use graspgraph_sim::scenario::{Scenario, Trial};
    use std::collections::VecDeque;

    /// A model that answers with scripted texts, in order, and keeps the requests.
    struct Scripted {
        answers: VecDeque<String>,
        requests: Vec<ChatRequest>,
    }

    impl Scripted {
        fn new(answers: &[String]) -> Self {
            Self {
                answers: answers.iter().cloned().collect(),
                requests: Vec::new(),
            }
        }
    }

    impl ChatModel for Scripted {
        fn complete(&mut self, request: &ChatRequest) -> Result<ChatResponse, ProviderError> {
            self.requests.push(request.clone());
            let text = self.answers.pop_front().ok_or(ProviderError::Unsupported {
                provider: self.name(),
                message: "the script has no more answers".into(),
            })?;
            Ok(ChatResponse {
                message: Message::assistant(text),
                usage: Usage::default(),
                latency_s: 0.0,
                model: self.name(),
            })
        }

        fn name(&self) -> String {
            "scripted".into()
        }
    }

    /// A scenario's trial with the robot cell (small camera) and the simulator VLM over it.
    fn trial(id: &str) -> (Trial, RobotCell, SimulatorVlm) {
        let trial = Scenario::embedded(id)
            .expect("embedded scenario")
            .trial(0, 3)
            .expect("the scenario lays out");
        let cell = RobotCell::new(
            Box::new(trial.robot(3)),
            Executor::new(RobotModel::ur10e()),
            trial.vantage_points.clone(),
            Obstacles::GroundTruth,
        );
        let vlm = SimulatorVlm::new(trial.world.aliases());
        (trial, cell, vlm)
    }

    fn object(affordance: &[&str], contains: &[&str], things_to_know: &str) -> Value {
        json!({
            "affordance": affordance,
            "contains": contains,
            "position_in_cartesian_space": "centroid_can_be_obtained",
            "things_to_know": things_to_know,
            "coordinates": []
        })
    }

    /// A model's answer: the workspace and the table holding `on_table`, then `objects`.
    fn answer(on_table: &[&str], objects: &[(&str, Value)]) -> String {
        let mut graph = serde_json::Map::new();
        graph.insert(
            "workspace".into(),
            json!({"affordance": ["None"], "contains": ["table"], "position_in_cartesian_space": "irrelevant", "things_to_know": "None", "coordinates": []}),
        );
        graph.insert(
            "table".into(),
            json!({"affordance": ["fixed in space"], "contains": on_table, "position_in_cartesian_space": "irrelevant", "things_to_know": "None", "coordinates": []}),
        );
        for (name, node) in objects {
            graph.insert((*name).to_string(), node.clone());
        }
        format!(
            "```json\n{}\n```",
            serde_json::to_string_pretty(&Value::Object(graph)).expect("serialises")
        )
    }

    fn words(list: &[&str]) -> Vec<String> {
        list.iter().map(|s| (*s).to_string()).collect()
    }

    fn exp1a_objects() -> Vec<(&'static str, Value)> {
        vec![
            (
                "apple",
                object(&["pickable", "edible"], &[], "A round red apple."),
            ),
            ("yarn", object(&["pickable"], &[], "A purple ball of yarn.")),
            (
                "orange",
                object(&["pickable", "edible"], &[], "A round orange fruit."),
            ),
        ]
    }

    #[test]
    fn generates_a_valid_graph_with_measured_coordinates_and_invents_nothing() {
        let (trial, mut cell, mut vlm) = trial("exp1a");
        let mut objects = exp1a_objects();
        // The model adds a mug nobody saw, with coordinates of its own.
        let mut mug = object(&["pickable"], &[], "A mug.");
        mug["coordinates"] = json!([0.1, -0.6, 0.8]);
        objects.push(("coffee_mug", mug));
        let script = [answer(&["apple", "yarn", "orange", "coffee_mug"], &objects)];
        let mut model = Scripted::new(&script);
        let options = GenerateOptions::default();
        let generated =
            generate_scene_graph(&mut cell, &mut vlm, &mut model, &options).expect("generated");

        assert_eq!(
            generated.vlm_answer,
            "apple: on the table\norange: on the table\nyarn: on the table"
        );
        assert_eq!(generated.seen, words(&["apple", "orange", "yarn"]));
        assert_eq!(generated.attempts, 1);
        assert!(generated.left_out.is_empty());
        assert!(generated.within.is_empty(), "apart on the table");
        let request = &model.requests[0];
        let asked = request.messages.last().expect("a request").text_content();
        assert!(asked.contains("saw: apple, orange, yarn."), "{asked}");
        let format = request.response_format.as_ref().expect("JSON schema");
        assert_eq!(
            format.schema["required"],
            json!(["workspace", "table", "apple", "orange", "yarn"])
        );
        let contains = |node: &str| &format.schema["properties"][node]["properties"]["contains"];
        assert_eq!(
            contains("table")["items"]["enum"],
            json!(["apple", "orange", "yarn"])
        );
        assert_eq!(
            contains("apple")["maxItems"],
            0,
            "apart on the table: holds nothing"
        );

        let graph = &generated.graph;
        SceneGraph::from_json_str(&graph.to_json_pretty()).expect("the output validates");
        for body in ["apple", "yarn", "orange"] {
            assert_eq!(graph.parent(body), Some("table"));
            let measured = graph.node(body).and_then(|n| n.coordinates).expect(body);
            let truth = trial.world.centroid(body).expect("a body");
            let error = (graspgraph_types::Point3::from(measured) - truth).norm();
            assert!(error < 0.01, "{body}: {:.1} mm off", error * 1e3);
        }
        assert_eq!(generated.not_localised(), ["coffee_mug"]);
        let mug = graph.node("coffee_mug").expect("the model's node is kept");
        assert_eq!(mug.coordinates, None, "never the model's own coordinates");
        assert_eq!(generated.scan.located.len(), 3);
    }

    #[test]
    fn an_invalid_graph_is_sent_back_once_with_its_problems() {
        let (trial, mut cell, mut vlm) = trial("exp3b");
        let lemon = (
            "lemon",
            object(&["pickable", "edible"], &[], "A yellow lemon."),
        );
        let boxes = |toolbox: &[&str]| {
            vec![
                (
                    "toolbox",
                    object(&["container"], toolbox, "A grey box for tools."),
                ),
                (
                    "food_items_box",
                    object(&["container"], &[], "A blue box for food."),
                ),
            ]
        };
        // First answer: the lemon is in no container and the orange's name has a space.
        let mut first = boxes(&[]);
        first.push(lemon.clone());
        first.push(("Orange Fruit", object(&["pickable"], &[], "An orange.")));
        let on_table = ["toolbox", "food_items_box", "Orange Fruit"];
        let mut second = boxes(&["lemon"]);
        second.push(lemon);
        second.push(("orange", object(&["pickable"], &[], "An orange.")));
        let script = [
            answer(&on_table, &first),
            answer(&["toolbox", "food_items_box", "orange"], &second),
        ];
        let mut model = Scripted::new(&script);
        let options = GenerateOptions::default();
        let generated =
            generate_scene_graph(&mut cell, &mut vlm, &mut model, &options).expect("repaired");
        assert_eq!(generated.attempts, 2);
        let feedback = model.requests[1]
            .messages
            .last()
            .expect("feedback")
            .text_content();
        assert!(
            feedback.contains("lemon: is inside no container"),
            "{feedback}"
        );
        assert!(feedback.contains("call it `orange_fruit`"), "{feedback}");
        let asked = model.requests[0].messages[5].text_content();
        assert!(
            asked.contains("lemon lies within the outline of toolbox"),
            "{asked}"
        );
        assert_eq!(
            generated.within,
            vec![("lemon".to_string(), "toolbox".to_string())]
        );
        let format = model.requests[0].response_format.as_ref().expect("schema");
        let contains = |node: &str| &format.schema["properties"][node]["properties"]["contains"];
        assert_eq!(contains("toolbox")["items"]["enum"], json!(["lemon"]));
        assert_eq!(contains("lemon")["maxItems"], 0);

        // The lemon sits in the toolbox, as in the world, and is measured there.
        let graph = &generated.graph;
        assert_eq!(graph.parent("lemon"), Some("toolbox"));
        assert!(matches!(
            trial.world.support("lemon"),
            Some(graspgraph_types::Support::Container(c)) if c == "toolbox"
        ));
        let measured = graph
            .node("lemon")
            .and_then(|n| n.coordinates)
            .expect("lemon");
        let truth = trial.world.centroid("lemon").expect("a body");
        let error = (graspgraph_types::Point3::from(measured) - truth).norm();
        assert!(error < 0.01, "lemon: {:.1} mm off", error * 1e3);
    }

    #[test]
    fn a_graph_still_invalid_after_the_repair_is_an_error_naming_the_node() {
        let (_, mut cell, mut vlm) = trial("exp1a");
        // The orange is both on the table and inside the apple.
        let mut objects = exp1a_objects();
        objects[0].1["contains"] = json!(["orange"]);
        let bad = answer(&["apple", "yarn", "orange"], &objects);
        let mut model = Scripted::new(&[bad.clone(), bad]);
        let options = GenerateOptions::default();
        let error = generate_scene_graph(&mut cell, &mut vlm, &mut model, &options)
            .expect_err("still invalid");
        let GenerateError::Invalid {
            attempts, defects, ..
        } = &error
        else {
            panic!("{error}");
        };
        assert_eq!(*attempts, 2);
        assert_eq!(model.requests.len(), 2, "one repair, no more");
        assert!(defects.iter().any(|d| matches!(
            d,
            Defect::Invalid(ValidationError::MultipleContainers { node, .. }) if node == "orange"
        )));
        assert!(
            error
                .to_string()
                .contains("orange: is inside more than one container")
        );
    }

    #[test]
    fn objects_left_in_no_container_go_on_the_table_once_the_repair_is_spent() {
        let (trial, mut cell, mut vlm) = trial("exp1a");
        let bad = answer(&["apple", "yarn"], &exp1a_objects());
        let mut model = Scripted::new(&[bad.clone(), bad]);
        let options = GenerateOptions::default();
        let generated =
            generate_scene_graph(&mut cell, &mut vlm, &mut model, &options).expect("salvaged");
        assert_eq!(generated.attempts, 2);
        assert_eq!(
            generated.placed_by_default,
            vec![("orange".to_string(), "table".to_string())]
        );
        assert_eq!(generated.graph.parent("orange"), Some("table"));
        let measured = generated.graph.node("orange").and_then(|n| n.coordinates);
        let truth = trial.world.centroid("orange").expect("a body");
        let error = (graspgraph_types::Point3::from(measured.expect("orange")) - truth).norm();
        assert!(error < 0.01, "orange: {:.1} mm off", error * 1e3);
    }

    #[test]
    fn nothing_seen_is_an_error_not_an_empty_graph() {
        /// A VLM that sees nothing, whatever it is shown.
        struct Blind(graspgraph_perception::ModelProfile);
        impl Vlm for Blind {
            fn profile(&self) -> &graspgraph_perception::ModelProfile {
                &self.0
            }
            fn ask(
                &mut self,
                _: &VlmQuery,
                _: &graspgraph_types::Frame,
            ) -> Result<String, VlmError> {
                Ok("I see no objects on the table.".into())
            }
        }
        let (_, mut cell, _) = trial("exp1a");
        let mut vlm = Blind(graspgraph_perception::ModelProfile::qwen2_5_vl());
        let mut model = Scripted::new(&[]);
        let options = GenerateOptions::default();
        let error = generate_scene_graph(&mut cell, &mut vlm, &mut model, &options)
            .expect_err("nothing seen");
        assert!(
            matches!(error, GenerateError::NothingSeen { .. }),
            "{error}"
        );
        assert!(model.requests.is_empty(), "the model is not asked");
    }

    #[test]
    fn inventory_answers_are_read_robustly() {
        let cases: [(&str, &[&str]); 7] = [
            (
                "```json\n[\"apple\", \"ball of yarn\", \"Orange\"]\n```",
                &["apple", "ball of yarn", "orange"],
            ),
            (
                "1. An apple: on the table\n2. A ball of yarn (purple)\n3) orange - on the table",
                &["apple", "ball of yarn", "orange"],
            ),
            (
                "I can see an apple, a lemon and a red onion.",
                &["apple", "lemon", "red onion"],
            ),
            (
                "- lemon: inside the grey box\n- grey box: on the table",
                &["lemon", "grey box"],
            ),
            (
                r#"[{"bbox_2d": [1, 2, 3, 4], "label": "red onion"}, {"name": "garlic"}]"#,
                &["red onion", "garlic"],
            ),
            ("I cannot tell.", &[]),
            ("The table.\nNothing else.", &[]),
        ];
        for (answer, expected) in cases {
            assert_eq!(parse_object_list(answer), words(expected), "{answer}");
        }
        assert_eq!(snake_case("Red Onion"), "red_onion");
        assert_eq!(snake_case("ball-of yarn!"), "ball_of_yarn");
    }

    #[test]
    fn an_object_left_in_no_container_goes_where_the_top_view_shows_it() {
        let (_, mut cell, mut vlm) = trial("exp3b");
        let objects = [
            (
                "toolbox",
                object(&["container"], &[], "A grey box for tools."),
            ),
            (
                "lemon",
                object(&["pickable", "edible"], &[], "A yellow lemon."),
            ),
        ];
        let bad = answer(&["toolbox"], &objects);
        let mut model = Scripted::new(&[bad.clone(), bad]);
        let options = GenerateOptions::default();
        let generated =
            generate_scene_graph(&mut cell, &mut vlm, &mut model, &options).expect("placed");
        assert_eq!(
            generated.placed_by_default,
            vec![("lemon".to_string(), "toolbox".to_string())]
        );
        assert_eq!(generated.graph.parent("lemon"), Some("toolbox"));
    }

    #[test]
    fn only_an_outline_well_within_a_much_larger_one_nests() {
        let b = |label: &str, bbox_px: [f64; 4]| BoxDetection {
            label: label.into(),
            bbox_px,
        };
        let boxes = [
            b("toolbox", [100.0, 100.0, 200.0, 180.0]),
            b("lemon", [150.0, 120.0, 170.0, 140.0]),
            // Overlaps the toolbox's edge by half: beside it, not in it.
            b("apple", [190.0, 120.0, 210.0, 140.0]),
            // As large as the block under it: no hint either way.
            b("red_block", [300.0, 300.0, 330.0, 330.0]),
            b("blue_block", [302.0, 301.0, 331.0, 329.0]),
        ];
        let outlines: Outlines = boxes.iter().map(|b| (b.label.clone(), b.bbox_px)).collect();
        assert_eq!(
            nested_outlines(&outlines),
            vec![("lemon".to_string(), "toolbox".to_string())]
        );
        // The looser rule of the schema: half inside is enough, both ways for equal blocks.
        assert!(may_hold(&outlines, "toolbox", "apple"));
        assert!(may_hold(&outlines, "red_block", "blue_block"));
        assert!(may_hold(&outlines, "blue_block", "red_block"));
        assert!(!may_hold(&outlines, "lemon", "toolbox"));
        assert!(!may_hold(&outlines, "toolbox", "toolbox"));
        assert!(may_hold(&outlines, "toolbox", "unoutlined_thing"));
    }

    #[test]
    fn the_format_rules_are_checked_with_the_node_named() {
        assert_eq!(
            check_graph("no graph here").err(),
            Some(vec![Defect::NoJson])
        );
        assert!(matches!(
            check_graph("{\"workspace\": {").err().as_deref(),
            Some([Defect::NoJson | Defect::Json { .. }])
        ));
        let outside =
            r#"{"workspace": {"contains": ["table", "Apple"]}, "table": {}, "Apple": {}}"#;
        let defects = check_graph(outside).expect_err("two rule breaks");
        assert_eq!(
            defects,
            vec![
                Defect::OutsideTable {
                    node: "Apple".into()
                },
                Defect::NotSnakeCase {
                    node: "Apple".into(),
                    suggestion: "apple".into()
                },
            ]
        );
        assert!(
            defects[0]
                .to_string()
                .contains("list `Apple` in the contains of the table")
        );
        let no_table = r#"{"workspace": {"contains": ["lemon"]}, "lemon": {}}"#;
        assert!(
            check_graph(no_table)
                .expect_err("no table")
                .contains(&Defect::MissingTable)
        );
    }

    /// Regression (fuzzing): each name read was looked up in the list of names so far, and
    /// each leading number or article was removed from the front of the word list one at a
    /// time: quadratic, some 2·10^10 steps for an inventory of 200,000 lines or one line of
    /// 200,000 articles. Both are one pass now.
    #[test]
    fn a_long_inventory_is_read_in_one_pass() {
        let lines: String = (0..200_000).map(|i| format!("- object {i}x\n")).collect();
        assert_eq!(parse_object_list(&lines).len(), 200_000);
        let numbered = format!("{}lemon", "the ".repeat(200_000));
        assert_eq!(parse_object_list(&numbered), words(&["lemon"]));
    }

    /// The readers of model answers in graph generation, fuzzed (`graspgraph_fuzz`); `./dev
    /// fuzz` runs each a million times.
    mod fuzz {
        use super::*;
        use graspgraph_fuzz::{Target, text};

        /// A VLM's inventory answer: the names read are distinct, non-empty, short and no
        /// refusal or table; their snake_case forms are node names.
        #[test]
        fn object_list() {
            Target::new("object_list", env!("CARGO_MANIFEST_DIR"))
                .seeds([
                    "```json\n[\"apple\", \"ball of yarn\", \"Orange\"]\n```",
                    "1. An apple: on the table\n2. A ball of yarn (purple)\n3) orange - on the table",
                    "I can see an apple, a lemon and a red onion.",
                    "- lemon: inside the grey box\n- grey box: on the table",
                    r#"[{"bbox_2d": [1, 2, 3, 4], "label": "red onion"}, {"name": "garlic"}, {"object": 7}]"#,
                    "I cannot tell.",
                    "The table.\nNothing else.",
                    "apple: on top of the large box\nlarge box: on the table\nsmall box: inside the large box",
                ])
                .words(["apple", "- ", "1. ", ": on the table", " and ", "[\"", "\"]", "the table"])
                .cases(1500)
                .run(|input| {
                    let names = parse_object_list(&text(input));
                    let mut seen = std::collections::HashSet::new();
                    for name in &names {
                        assert!(!name.is_empty() && name.trim() == name, "{name:?}");
                        assert!(name.split(' ').count() <= 4, "{name:?}");
                        assert!(!matches!(name.as_str(), "table" | "tabletop" | "workspace"));
                        assert!(seen.insert(name), "{name:?} twice");
                        let node = snake_case(name);
                        assert_eq!(snake_case(&node), node);
                    }
                });
        }

        /// A model's scene graph: read as a graph that keeps the format's rules (a table under
        /// the workspace holding everything else, snake_case names), or refused with every
        /// defect named.
        #[test]
        fn model_graph() {
            Target::new("model_graph", env!("CARGO_MANIFEST_DIR"))
                .seeds(EXAMPLES.iter().map(|e| e.graph).chain([
                    "Here is the graph:\n```json\n{\"workspace\": {\"affordance\": [\"None\"], \"contains\": [\"table\", \"Red Cup\"], \"position_in_cartesian_space\": \"irrelevant\", \"things_to_know\": \"None\", \"coordinates\": []}}\n```",
                ]))
                .words(["\"table\"", "\"workspace\"", "\"contains\": []", "\"Red Cup\""])
                .cases(800)
                .run(|input| match check_graph(&text(input)) {
                    Ok(graph) => {
                        assert_eq!(graph.children(ROOT), vec![TABLE]);
                        for name in graph.names() {
                            assert_eq!(snake_case(name), name);
                        }
                        let again = SceneGraph::from_json_str(&graph.to_json_pretty());
                        assert_eq!(again.ok().as_ref(), Some(&graph));
                    }
                    Err(defects) => {
                        assert!(!defects.is_empty());
                        assert!(defects.iter().all(|d| !d.to_string().is_empty()));
                    }
                });
        }
    }
}
