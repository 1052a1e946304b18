//! The plan format: an ordered list of tool calls, each with its arguments and a reason, where a
//! string argument may stand for an earlier step's result.
//!
//! In JSON a plan is `{"steps": [{"tool": "pick_object", "arguments": {"object_name": "orange"},
//! "why": "..."}]}`. A placeholder `{{step_N}}` (N is the 1-based index of an earlier step) inside
//! a string argument stands for that step's result: the argument `"{{step_2}}"` alone becomes the
//! result itself (e.g. the `[x, y, z]` of a point query), and a placeholder inside longer text is
//! replaced by the result's text. The planner writes plans in this format, scenarios write their
//! reference plans in it, and [`crate::parse_plan`] reads it from what models send.

use std::collections::HashSet;

use graspgraph_providers::ResponseFormat;
use graspgraph_types::ToolCall;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value, json};

use crate::tools::parameters_schema;
use graspgraph_types::{ToolName, ToolSet};

/// An exhaustive plan: the tool calls to make, in order.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Plan {
    /// The steps, in order; step N of the text is `steps[N - 1]`.
    pub steps: Vec<Step>,
}

/// One step of a plan: a tool call with its arguments.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Step {
    /// The tool to call.
    pub tool: ToolName,
    /// Its arguments by parameter name; strings may hold `{{step_N}}` placeholders.
    pub arguments: Map<String, Value>,
    /// Why the planner takes this step (for people and for the executing model).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub why: Option<String>,
}

impl Step {
    /// A step of `tool` with `arguments`; anything but a JSON object gives no arguments.
    pub fn new(tool: ToolName, arguments: Value) -> Self {
        let arguments = match arguments {
            Value::Object(map) => map,
            _ => Map::new(),
        };
        Self {
            tool,
            arguments,
            why: None,
        }
    }

    /// The same step with a reason.
    pub fn because(mut self, why: impl Into<String>) -> Self {
        self.why = Some(why.into());
        self
    }

    /// The step as a tool call (placeholders left as they are).
    pub fn to_tool_call(&self) -> ToolCall {
        ToolCall::new(self.tool, Value::Object(self.arguments.clone()))
    }

    /// The earlier steps (1-based) this step's arguments refer to, in order of first mention.
    pub fn step_references(&self) -> Vec<usize> {
        let (mut seen, mut out) = (HashSet::new(), Vec::new());
        for value in self.arguments.values() {
            collect_references(value, &mut seen, &mut out);
        }
        out
    }
}

impl Plan {
    /// A plan of these steps.
    pub fn new(steps: Vec<Step>) -> Self {
        Self { steps }
    }

    /// The plan as pretty JSON in the format the planner is asked for.
    pub fn to_json_pretty(&self) -> String {
        // A plan is maps, strings and JSON values only, which always serialise.
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// The plan as a numbered list of `tool(arg=value, ...)` lines, for people and prompts.
    pub fn to_lines(&self) -> String {
        let mut out = String::new();
        for (index, step) in self.steps.iter().enumerate() {
            let arguments: Vec<String> = step
                .arguments
                .iter()
                .map(|(key, value)| format!("{key}={value}"))
                .collect();
            out.push_str(&format!(
                "{}. {}({})",
                index + 1,
                step.tool,
                arguments.join(", ")
            ));
            if let Some(why) = &step.why {
                out.push_str(&format!("  # {why}"));
            }
            out.push('\n');
        }
        out
    }

    /// The JSON schema response format a planner is asked to answer in: an object with `steps`,
    /// each step one of the offered tools with that tool's arguments. What is picked or scanned
    /// must be one of `objects` (the graph's nodes; when non-empty) — a plan adds places, not
    /// things to pick —, while places and edited nodes are free strings, because a plan may name
    /// nodes that an earlier step adds. A constrained decoder (the local model) cannot write a
    /// name that is no node; an endpoint takes the schema as a hint.
    pub fn response_format(tools: &ToolSet, objects: &[&str]) -> ResponseFormat {
        let variants: Vec<Value> = tools
            .iter()
            // A plan never asks for another plan (the prompt leaves the planner out too).
            .filter(|tool| *tool != ToolName::PlanUsingAdvancedLlm)
            .map(|tool| {
                let mut arguments = parameters_schema(tool, &[]);
                if !objects.is_empty() {
                    match tool {
                        ToolName::PickObject => {
                            arguments["properties"]["object_name"]["enum"] = json!(objects);
                        }
                        ToolName::ScanAndUpdateCoordinatesInSceneGraph => {
                            let targets = &mut arguments["properties"]["targets_to_scan"];
                            targets["items"]["enum"] = json!(objects);
                            targets["maxItems"] = json!(objects.len());
                        }
                        _ => {}
                    }
                }
                if tool == ToolName::AddObjectToScenegraph {
                    // In a plan the coordinates usually come from an earlier step.
                    arguments["properties"]["coordinates"] = json!({
                        "anyOf": [
                            {"type": "array", "items": {"type": "number"}},
                            {"type": "string", "description": "A placeholder such as {{step_2}}."}
                        ]
                    });
                }
                json!({
                    "type": "object",
                    "properties": {
                        "tool": {"type": "string", "enum": [tool.as_str()]},
                        "arguments": arguments,
                        "why": {"type": "string"}
                    },
                    "required": ["tool", "arguments", "why"],
                    "additionalProperties": false
                })
            })
            .collect();
        ResponseFormat {
            name: "plan".to_owned(),
            schema: json!({
                "type": "object",
                "properties": {
                    "steps": {"type": "array", "items": {"anyOf": variants}, "minItems": 1}
                },
                "required": ["steps"],
                "additionalProperties": false
            }),
            strict: false,
        }
    }
}

/// A placeholder found in a string: where it is, which step it names, and the field path after
/// the step (`tag_3` in `{{step_7.tag_3}}`; empty for the whole result).
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct PlaceholderSpan {
    pub(crate) start: usize,
    pub(crate) end: usize,
    pub(crate) step: usize,
    pub(crate) path: Vec<String>,
}

/// Finds `{{step_N}}` and `{{step_N.field}}` placeholders in `text`. Tolerated spellings:
/// `{{ step_2 }}`, `{{step 2}}`, `{{step-2}}`, `{{step2}}`, any case. Step 0 is kept (and refused
/// later as out of range).
pub(crate) fn placeholder_spans(text: &str) -> Vec<PlaceholderSpan> {
    let mut spans = Vec::new();
    let mut from = 0;
    // The first `}}` after the last opening tried: every later opening before it closes there
    // too, so the text is searched once, not once per opening (linear on `{{{{...}}`).
    let mut next_close: Option<usize> = None;
    while let Some(offset) = text[from..].find("{{") {
        let start = from + offset;
        let close = match next_close {
            Some(close) if close >= start + 2 => close,
            _ => match text[start + 2..].find("}}") {
                Some(close) => start + 2 + close,
                None => break,
            },
        };
        next_close = Some(close);
        let end = close + 2;
        if close - (start + 2) > MAX_PLACEHOLDER_BYTES {
            from = start + 2;
            continue;
        }
        match parse_placeholder(&text[start + 2..close]) {
            Some((step, path)) => {
                spans.push(PlaceholderSpan {
                    start,
                    end,
                    step,
                    path,
                });
                from = end;
            }
            None => from = start + 2,
        }
    }
    spans
}

/// The longest text between `{{` and `}}` read as a placeholder (`step_12.tag_3.position` is
/// 22 bytes): longer text is prose or data, and is not parsed for each opening inside it.
const MAX_PLACEHOLDER_BYTES: usize = 128;

/// `step_7.tag_3` → `(7, ["tag_3"])`.
fn parse_placeholder(inner: &str) -> Option<(usize, Vec<String>)> {
    let inner = inner.trim();
    let rest = inner
        .get(..4)
        .filter(|head| head.eq_ignore_ascii_case("step"))
        .map(|_| inner[4..].trim_start_matches(['_', '-', ' ']))?;
    let digits = rest.bytes().take_while(u8::is_ascii_digit).count();
    let step = rest[..digits].parse::<usize>().ok()?;
    let path = &rest[digits..];
    if path.is_empty() {
        return Some((step, Vec::new()));
    }
    let fields: Vec<String> = path
        .strip_prefix('.')?
        .split('.')
        .map(str::to_owned)
        .collect();
    let valid = |field: &String| {
        !field.is_empty()
            && field
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
    };
    fields.iter().all(valid).then_some((step, fields))
}

fn collect_references(value: &Value, seen: &mut HashSet<usize>, out: &mut Vec<usize>) {
    match value {
        Value::String(text) => {
            for span in placeholder_spans(text) {
                if seen.insert(span.step) {
                    out.push(span.step);
                }
            }
        }
        Value::Array(items) => items.iter().for_each(|v| collect_references(v, seen, out)),
        Value::Object(map) => map.values().for_each(|v| collect_references(v, seen, out)),
        _ => {}
    }
}

/// The steps (1-based) that placeholders anywhere in `value` refer to, in order of first mention.
pub fn step_references(value: &Value) -> Vec<usize> {
    let mut out = Vec::new();
    collect_references(value, &mut HashSet::new(), &mut out);
    out
}

/// A placeholder that cannot be filled in.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum PlaceholderError {
    /// The placeholder names a step that has no result yet (itself, a later step, or step 0).
    #[error(
        "`{{{{step_{step}}}}}` refers to step {step}, but only steps 1 to {available} have results so far; a placeholder may only name an earlier step"
    )]
    NotYetAvailable {
        /// The step named.
        step: usize,
        /// How many steps have results.
        available: usize,
    },
    /// The placeholder names a field the step's result does not have.
    #[error(
        "`{placeholder}` asks for the field `{field}`, which the result of step {step} does not have; its result is {result}"
    )]
    NoSuchField {
        /// The placeholder as written.
        placeholder: String,
        /// The step named.
        step: usize,
        /// The missing field.
        field: String,
        /// The step's result, as compact JSON.
        result: String,
    },
}

/// Fills in every `{{step_N}}` placeholder of `value` from `results`, where `results[i]` is the
/// result of step `i + 1`. A string that is only a placeholder becomes the result itself; a
/// placeholder inside longer text is replaced by the result's text (a string as it is, anything
/// else as compact JSON). `{{step_N.field}}` takes a field of an object result, an element of a
/// list by index, or, in a list of AprilTag readings `[{"id": 3, "position": [x, y, z]}, ...]`,
/// the position of the tag named `tag_3`.
///
/// # Errors
/// [`PlaceholderError::NotYetAvailable`] when a placeholder names a step without a result.
pub fn resolve_placeholders(value: &Value, results: &[Value]) -> Result<Value, PlaceholderError> {
    match value {
        Value::String(text) => resolve_text(text, results),
        Value::Array(items) => items
            .iter()
            .map(|item| resolve_placeholders(item, results))
            .collect::<Result<Vec<_>, _>>()
            .map(Value::Array),
        Value::Object(map) => map
            .iter()
            .map(|(key, item)| Ok((key.clone(), resolve_placeholders(item, results)?)))
            .collect::<Result<Map<_, _>, _>>()
            .map(Value::Object),
        other => Ok(other.clone()),
    }
}

/// In a list of AprilTag readings `[{"id": 3, "position": [x, y, z]}, ...]`, the field `tag_3`
/// is the position of tag 3 (the reading itself when it has no `position`).
fn tag_reading<'a>(items: &'a [Value], field: &str) -> Option<&'a Value> {
    let id: u64 = field
        .strip_prefix("tag")?
        .trim_start_matches('_')
        .parse()
        .ok()?;
    let reading = items
        .iter()
        .find(|item| item.get("id").and_then(Value::as_u64) == Some(id))?;
    Some(reading.get("position").unwrap_or(reading))
}

fn resolve_text(text: &str, results: &[Value]) -> Result<Value, PlaceholderError> {
    let spans = placeholder_spans(text);
    let lookup = |span: &PlaceholderSpan| -> Result<Value, PlaceholderError> {
        let mut value = span
            .step
            .checked_sub(1)
            .and_then(|index| results.get(index))
            .ok_or(PlaceholderError::NotYetAvailable {
                step: span.step,
                available: results.len(),
            })?;
        for field in &span.path {
            let next = match value {
                Value::Object(map) => map.get(field),
                Value::Array(items) => field
                    .parse::<usize>()
                    .ok()
                    .and_then(|i| items.get(i))
                    .or_else(|| tag_reading(items, field)),
                _ => None,
            };
            value = next.ok_or_else(|| PlaceholderError::NoSuchField {
                placeholder: text[span.start..span.end].to_owned(),
                step: span.step,
                field: field.clone(),
                result: value.to_string(),
            })?;
        }
        Ok(value.clone())
    };
    if let [only] = spans.as_slice()
        && text[..only.start].trim().is_empty()
        && text[only.end..].trim().is_empty()
    {
        return lookup(only);
    }
    let mut out = String::with_capacity(text.len());
    let mut from = 0;
    for span in &spans {
        out.push_str(&text[from..span.start]);
        match lookup(span)? {
            Value::String(s) => out.push_str(&s),
            other => out.push_str(&other.to_string()),
        }
        from = span.end;
    }
    out.push_str(&text[from..]);
    Ok(Value::String(out))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Regression (fuzzing): every `{{` searched the rest of the text for its `}}`, and every
    /// step a value named was looked up in a list: quadratic, 10^12 bytes scanned for a model's
    /// argument of a million openings before one close, 2·10^10 comparisons for 200,000
    /// placeholders. Both are one pass now.
    #[test]
    fn many_openings_and_many_placeholders_are_read_in_one_pass() {
        let openings = format!("{}step_1}}}}", "{{".repeat(1_000_000));
        let spans = placeholder_spans(&openings);
        assert_eq!(spans.len(), 1);
        assert_eq!((spans[0].step, spans[0].end), (1, openings.len()));
        let fields = format!("{}}}}}", "{{step_1.a".repeat(200_000));
        assert_eq!(placeholder_spans(&fields).len(), 1);
        let many: String = (1..=200_000).map(|n| format!("{{{{step_{n}}}}}")).collect();
        assert_eq!(step_references(&json!([many])).len(), 200_000);
    }

    #[test]
    fn a_lone_placeholder_becomes_the_result_itself() {
        let results = vec![json!("picked"), json!([0.1, -0.5, 0.02])];
        let resolved = resolve_placeholders(&json!({"coordinates": "{{step_2}}"}), &results)
            .expect("step 2 has a result");
        assert_eq!(resolved, json!({"coordinates": [0.1, -0.5, 0.02]}));
        let spaced = resolve_placeholders(&json!(" {{ Step 2 }} "), &results).expect("resolves");
        assert_eq!(spaced, json!([0.1, -0.5, 0.02]));
    }

    #[test]
    fn placeholders_inside_text_are_replaced_by_text() {
        let results = vec![json!("a red apple"), json!([1.0, 2.0, 3.0])];
        let resolved = resolve_placeholders(
            &json!({"things_to_know": "near {{step_1}} at {{step_2}}", "n": 3, "list": ["{{step2}}"]}),
            &results,
        )
        .expect("resolves");
        assert_eq!(
            resolved,
            json!({"things_to_know": "near a red apple at [1.0,2.0,3.0]", "n": 3, "list": [[1.0, 2.0, 3.0]]})
        );
    }

    #[test]
    fn a_placeholder_for_a_step_without_result_is_refused() {
        let results = vec![json!("ok")];
        let error = resolve_placeholders(&json!("{{step_2}}"), &results).expect_err("no step 2");
        assert_eq!(
            error,
            PlaceholderError::NotYetAvailable {
                step: 2,
                available: 1
            }
        );
        assert!(error.to_string().contains("{{step_2}}"));
        let zero = resolve_placeholders(&json!("x {{step_0}}"), &results).expect_err("no step 0");
        assert!(matches!(
            zero,
            PlaceholderError::NotYetAvailable { step: 0, .. }
        ));
    }

    #[test]
    fn a_placeholder_may_pick_a_field_of_the_result() {
        let tags = json!({"tag_3": [0.1, 0.2, 0.03], "tag_4": [0.3, 0.2, 0.03]});
        let results = vec![json!("ok"), tags];
        assert_eq!(
            resolve_placeholders(&json!("{{step_2.tag_4}}"), &results),
            Ok(json!([0.3, 0.2, 0.03]))
        );
        assert_eq!(
            resolve_placeholders(&json!("{{step_2.tag_4.1}}"), &results),
            Ok(json!(0.2))
        );
        let missing =
            resolve_placeholders(&json!("{{step_2.tag_9}}"), &results).expect_err("no tag 9");
        assert!(
            matches!(missing, PlaceholderError::NoSuchField { step: 2, ref field, .. } if field == "tag_9")
        );
        assert!(missing.to_string().contains("tag_3"));
        assert_eq!(step_references(&json!("{{step_7.tag_3}}")), vec![7]);
        let readings = vec![json!([
            {"id": 3, "position": [0.1, 0.2, 0.03]},
            {"id": 4, "position": [0.3, 0.2, 0.03]}
        ])];
        assert_eq!(
            resolve_placeholders(&json!("{{step_1.tag_4}}"), &readings),
            Ok(json!([0.3, 0.2, 0.03]))
        );
        assert_eq!(
            resolve_placeholders(&json!("{{step_1.1}}"), &readings),
            Ok(json!({"id": 4, "position": [0.3, 0.2, 0.03]}))
        );
        assert!(resolve_placeholders(&json!("{{step_1.tag_5}}"), &readings).is_err());
    }

    #[test]
    fn text_that_only_looks_like_a_placeholder_is_left_alone() {
        let results = vec![json!(1)];
        let value = json!("{{not a step}} and {{stepx}} {{step_1.}} {{");
        assert_eq!(resolve_placeholders(&value, &results), Ok(value.clone()));
        assert!(step_references(&value).is_empty());
    }

    #[test]
    fn step_references_are_listed_once_in_order() {
        let step = Step::new(
            ToolName::AddObjectToScenegraph,
            json!({"coordinates": "{{step_3}}", "things_to_know": "from {{step_1}} and {{step_3}}"}),
        );
        assert_eq!(step.step_references(), vec![3, 1]);
    }

    #[test]
    fn response_format_offers_only_the_selected_tools_and_names_what_is_picked() {
        let format = Plan::response_format(&ToolSet::apriltag(), &["orange", "large_box"]);
        let variants = format.schema["properties"]["steps"]["items"]["anyOf"]
            .as_array()
            .expect("one variant per tool")
            .clone();
        let tools: Vec<&str> = variants
            .iter()
            .filter_map(|v| v["properties"]["tool"]["enum"][0].as_str())
            .collect();
        assert!(tools.contains(&"get_current_position_of_visible_apriltags"));
        assert!(!tools.contains(&"scan_and_update_coordinates_in_scene_graph"));
        assert!(
            !tools.contains(&"plan_using_advanced_llm"),
            "a plan asks for no plan"
        );
        assert_eq!(tools.len(), ToolSet::apriltag().iter().count() - 1);
        let arguments = |tool: &str| {
            variants
                .iter()
                .find(|v| v["properties"]["tool"]["enum"][0] == tool)
                .map(|v| v["properties"]["arguments"]["properties"].clone())
                .expect("offered")
        };
        assert_eq!(
            arguments("pick_object")["object_name"]["enum"],
            json!(["orange", "large_box"])
        );
        // A place may be a node an earlier step adds.
        assert!(arguments("place_object")["place_position_name"]["enum"].is_null());
        let scan = Plan::response_format(&ToolSet::vlm(), &["orange"]);
        let targets = scan.schema["properties"]["steps"]["items"]["anyOf"]
            .as_array()
            .and_then(|v| {
                v.iter().find(|v| {
                    v["properties"]["tool"]["enum"][0]
                        == "scan_and_update_coordinates_in_scene_graph"
                })
            })
            .map(|v| v["properties"]["arguments"]["properties"]["targets_to_scan"].clone())
            .expect("the scan is offered");
        assert_eq!(targets["items"]["enum"], json!(["orange"]));
        assert_eq!(targets["maxItems"], 1);
    }

    #[test]
    fn plans_print_as_numbered_calls() {
        let plan = Plan::new(vec![
            Step::new(ToolName::PickObject, json!({"object_name": "orange"})).because("fruit"),
            Step::new(
                ToolName::PlaceObject,
                json!({"place_position_name": "large_box"}),
            ),
        ]);
        assert_eq!(
            plan.to_lines(),
            "1. pick_object(object_name=\"orange\")  # fruit\n2. place_object(place_position_name=\"large_box\")\n"
        );
    }
}
