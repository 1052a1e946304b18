//! Reading a call's arguments and resolving its node names: one reading for the verifier, the
//! planner and the toolbox.

use graspgraph_scene_graph::Node;
use serde_json::{Map, Value};

use crate::plan::{Step, placeholder_spans};
use crate::violation::Violation;
use graspgraph_types::ToolName;

use super::state::SymbolicState;

/// The arguments that name an existing node, by tool (a scan's list item by item); the name a
/// node is added under is new, so it is not resolved.
const NODE_ARGUMENTS: [(ToolName, &str); 4] = [
    (ToolName::PickObject, "object_name"),
    (ToolName::PlaceObject, "place_position_name"),
    (
        ToolName::ScanAndUpdateCoordinatesInSceneGraph,
        "targets_to_scan",
    ),
    (ToolName::EditScenegraph, "node_name"),
];

/// Whether `argument` of `tool` names an existing node.
pub(super) fn names_a_node(tool: ToolName, argument: &str) -> bool {
    NODE_ARGUMENTS.contains(&(tool, argument))
}

/// A name evened out for matching: trimmed, lower case, spaces and hyphens as underscores.
fn normalised(name: &str) -> String {
    name.trim()
        .to_lowercase()
        .chars()
        .map(|c| if c == ' ' || c == '-' { '_' } else { c })
        .collect()
}

impl SymbolicState {
    /// The node `name` stands for: exactly its name, or the same once case, surrounding space
    /// and separators are evened out.
    pub fn resolve(&self, name: &str) -> Option<&Node> {
        let graph = self.graph();
        graph.node(name.trim()).or_else(|| {
            let wanted = normalised(name);
            graph.nodes().find(|node| normalised(&node.name) == wanted)
        })
    }

    /// `step` with every argument that names an existing node written as the node's own name;
    /// names that match no node are left for the check to report.
    pub fn resolve_names(&self, step: &Step) -> Step {
        let mut resolved = step.clone();
        for (_, argument) in NODE_ARGUMENTS.iter().filter(|(tool, _)| *tool == step.tool) {
            if let Some(value) = resolved.arguments.get_mut(*argument) {
                self.resolve_value(value);
            }
        }
        resolved
    }

    fn resolve_value(&self, value: &mut Value) {
        match value {
            Value::String(name) if placeholder_spans(name).is_empty() => {
                if let Some(node) = self.resolve(name) {
                    *name = node.name.clone();
                }
            }
            Value::Array(items) => items.iter_mut().for_each(|item| self.resolve_value(item)),
            _ => {}
        }
    }
}

/// A node-name argument: present, a string, and written out rather than a placeholder.
pub fn name(
    tool: ToolName,
    args: &Map<String, Value>,
    argument: &'static str,
) -> Result<String, Violation> {
    match args.get(argument) {
        None => Err(Violation::MissingArgument { tool, argument }),
        Some(Value::String(name)) if !placeholder_spans(name).is_empty() => {
            Err(Violation::PlaceholderAsName {
                tool,
                argument,
                value: name.clone(),
            })
        }
        Some(Value::String(name)) if !name.trim().is_empty() => Ok(name.trim().to_owned()),
        Some(other) => Err(Violation::BadArgument {
            tool,
            argument,
            expected: "a node name as a non-empty string",
            got: other.to_string(),
        }),
    }
}

/// A free-text argument: present and a non-empty string.
pub fn text(
    tool: ToolName,
    args: &Map<String, Value>,
    argument: &'static str,
    found: &mut Vec<Violation>,
) {
    match args.get(argument) {
        None => found.push(Violation::MissingArgument { tool, argument }),
        Some(Value::String(text)) if !text.trim().is_empty() => {}
        Some(other) => found.push(Violation::BadArgument {
            tool,
            argument,
            expected: "a non-empty string",
            got: other.to_string(),
        }),
    }
}

/// `value` with every placeholder replaced by a description of the step's result, so the scene
/// graph can store what the executor would write.
pub(super) fn symbolic_value(value: &Value, state: &SymbolicState) -> Value {
    match value {
        Value::String(text) => {
            let spans = placeholder_spans(text);
            if spans.is_empty() {
                return value.clone();
            }
            let mut out = String::new();
            let mut from = 0;
            for span in &spans {
                out.push_str(&text[from..span.start]);
                let tool = state
                    .result(span.step)
                    .map_or("a later step", |(tool, _)| tool.as_str());
                out.push_str(&format!("<result of step {} ({tool})>", span.step));
                from = span.end;
            }
            out.push_str(&text[from..]);
            Value::String(out)
        }
        Value::Array(items) => items.iter().map(|v| symbolic_value(v, state)).collect(),
        Value::Object(map) => Value::Object(
            map.iter()
                .map(|(k, v)| (k.clone(), symbolic_value(v, state)))
                .collect(),
        ),
        other => other.clone(),
    }
}

pub(super) fn symbolic_arguments(
    args: &Map<String, Value>,
    state: &SymbolicState,
) -> Map<String, Value> {
    args.iter()
        .map(|(k, v)| (k.clone(), symbolic_value(v, state)))
        .collect()
}
