//! Reading a plan from what a model sends.
//!
//! Models asked for `{"steps": [...]}` also answer with code fences, prose around the JSON, a bare
//! array of steps, JSON with trailing commas or single quotes, OpenAI-style
//! `{"function": {"name", "arguments": "<json text>"}}` steps, or a numbered list of
//! `tool_name(arg=value, ...)` lines. [`parse_plan`] accepts all of these and otherwise says, in
//! an error written for the model, what it could not read.
//!
//! JSON with trailing commas, single quotes and Python literals is read by a small lenient reader
//! of our own: serde_json is strict by design and the relaxed-JSON crates do not read Python-style
//! call arguments, which the line format needs anyway.

use graspgraph_types::ToolCall;
use serde_json::{Map, Value};

use crate::plan::{Plan, Step};
use graspgraph_types::{ToolName, UnknownTool};

/// Why no plan could be read from a model's answer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PlanParseError {
    /// The answer has no text.
    #[error(
        "the answer is empty; send the whole plan as JSON: {{\"steps\": [{{\"tool\": ..., \"arguments\": {{...}}, \"why\": ...}}]}}"
    )]
    Empty,
    /// Neither JSON steps nor `tool(...)` lines were found.
    #[error(
        "no plan found in the answer (it begins: {excerpt:?}); send the whole plan as JSON: {{\"steps\": [{{\"tool\": ..., \"arguments\": {{...}}, \"why\": ...}}]}}"
    )]
    NoPlan {
        /// The answer's first characters.
        excerpt: String,
    },
    /// A plan was found but it has no steps.
    #[error("the plan has no steps; list every tool call needed, in order")]
    NoSteps,
    /// A step names no tool of the paper.
    #[error("step {step}: {source}")]
    UnknownTool {
        /// 1-based step index.
        step: usize,
        /// The unknown name and the closest tools.
        #[source]
        source: UnknownTool,
    },
    /// A step cannot be read as a tool call.
    #[error("step {step}: {reason}")]
    BadStep {
        /// 1-based step index.
        step: usize,
        /// What is wrong and what to write instead.
        reason: String,
    },
}

/// Keys under which a plan object keeps its steps.
const STEPS_KEYS: [&str; 5] = ["steps", "plan", "tool_calls", "actions", "sequence"];
/// Keys under which a step names its tool.
const TOOL_KEYS: [&str; 5] = ["tool", "name", "tool_name", "function", "action"];
/// Keys under which a step keeps its arguments.
const ARGUMENT_KEYS: [&str; 5] = ["arguments", "args", "parameters", "params", "input"];
/// Keys under which a step gives its reason.
const WHY_KEYS: [&str; 5] = ["why", "reason", "rationale", "thought", "explanation"];

/// Reads a plan from a model's answer (see the module documentation for the formats accepted).
///
/// # Errors
/// A [`PlanParseError`] written for the model: what could not be read and what to send instead.
pub fn parse_plan(text: &str) -> Result<Plan, PlanParseError> {
    let text = text.trim();
    if text.is_empty() {
        return Err(PlanParseError::Empty);
    }
    // The most specific error from a candidate that looked like a plan, if none parses.
    let mut best_error: Option<PlanParseError> = None;
    for candidate in json_candidates(text) {
        match plan_from_value(&candidate) {
            Some(Ok(plan)) => return Ok(plan),
            Some(Err(error)) => {
                best_error.get_or_insert(error);
            }
            None => {}
        }
    }
    match parse_call_lines(text) {
        Some(Ok(plan)) => Ok(plan),
        Some(Err(error)) => Err(best_error.unwrap_or(error)),
        None => Err(best_error.unwrap_or_else(|| PlanParseError::NoPlan {
            excerpt: text.chars().take(80).collect(),
        })),
    }
}

impl Plan {
    /// A plan of these tool calls, e.g. a scenario's reference plan.
    pub fn from_tool_calls(calls: &[ToolCall]) -> Plan {
        Plan::new(
            calls
                .iter()
                .map(|call| Step::new(call.tool, Value::Object(call.arguments.clone())))
                .collect(),
        )
    }
}

/// JSON values that may hold the plan, most likely first: the whole text, else each fenced
/// block, else the first value starting at each `{` or `[` that is not inside an earlier value.
fn json_candidates(text: &str) -> Vec<Value> {
    if let Some(value) = read_json(text) {
        return vec![value];
    }
    let fenced: Vec<Value> = fenced_blocks(text)
        .into_iter()
        .filter_map(|block| read_json(block.trim()))
        .collect();
    if !fenced.is_empty() {
        return fenced;
    }
    // At most this many openings are tried, so a long prose answer costs little.
    const MAX_OPENINGS: usize = 64;
    let mut out = Vec::new();
    let mut covered_until = 0;
    for (index, _) in text
        .char_indices()
        .filter(|(_, c)| *c == '{' || *c == '[')
        .take(MAX_OPENINGS)
    {
        if index < covered_until {
            continue;
        }
        if let Some((value, len)) = first_json_value(&text[index..]) {
            out.push(value);
            covered_until = index + len;
        }
    }
    out
}

/// The contents of every ``` fenced block (the language tag dropped).
fn fenced_blocks(text: &str) -> Vec<&str> {
    let mut blocks = Vec::new();
    let mut rest = text;
    while let Some(open) = rest.find("```") {
        let after = &rest[open + 3..];
        let body_start = after.find('\n').map_or(after.len(), |n| n + 1);
        let body = &after[body_start..];
        let Some(close) = body.find("```") else {
            blocks.push(body);
            break;
        };
        blocks.push(&body[..close]);
        rest = &body[close + 3..];
    }
    blocks
}

/// The whole text as JSON, strict or lenient.
fn read_json(text: &str) -> Option<Value> {
    let text = text.trim();
    if !(text.starts_with('{') || text.starts_with('[')) {
        return None;
    }
    serde_json::from_str(text).ok().or_else(|| {
        let mut reader = Lenient::new(text);
        let value = reader.value().ok()?;
        reader.skip_space();
        reader.at_end().then_some(value)
    })
}

/// The first JSON value at the start of `text` and its length in bytes, ignoring what follows.
fn first_json_value(text: &str) -> Option<(Value, usize)> {
    let mut stream = serde_json::Deserializer::from_str(text).into_iter::<Value>();
    match stream.next() {
        Some(Ok(value)) => Some((value, stream.byte_offset())),
        _ => {
            let mut reader = Lenient::new(text);
            let value = reader.value().ok()?;
            Some((value, reader.at))
        }
    }
}

/// Reads a plan from a JSON value; `None` when the value does not look like a plan at all.
fn plan_from_value(value: &Value) -> Option<Result<Plan, PlanParseError>> {
    match value {
        Value::Array(items) => Some(steps_from_values(items)),
        Value::Object(map) => {
            for key in STEPS_KEYS {
                match map.get(key) {
                    Some(Value::Array(items)) => return Some(steps_from_values(items)),
                    Some(inner @ Value::Object(_)) => return plan_from_value(inner),
                    _ => {}
                }
            }
            // A single step on its own.
            step_tool_name(map).map(|_| steps_from_values(std::slice::from_ref(value)))
        }
        _ => None,
    }
}

fn steps_from_values(items: &[Value]) -> Result<Plan, PlanParseError> {
    if items.is_empty() {
        return Err(PlanParseError::NoSteps);
    }
    let steps = items
        .iter()
        .enumerate()
        .map(|(index, item)| step_from_value(index + 1, item))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Plan::new(steps))
}

/// The tool name of a step object, looking into an OpenAI-style `function` object.
fn step_tool_name(map: &Map<String, Value>) -> Option<&str> {
    TOOL_KEYS.iter().find_map(|key| match map.get(*key) {
        Some(Value::String(name)) => Some(name.as_str()),
        Some(Value::Object(function)) => step_tool_name(function),
        _ => None,
    })
}

fn first_of<'a>(map: &'a Map<String, Value>, keys: &[&str]) -> Option<&'a Value> {
    keys.iter().find_map(|key| map.get(*key))
}

fn step_from_value(step: usize, value: &Value) -> Result<Step, PlanParseError> {
    let bad = |reason: String| PlanParseError::BadStep { step, reason };
    let map = match value {
        Value::Object(map) => map,
        Value::String(line) => {
            let line = strip_list_marker(line.trim());
            return match parse_call(step, line) {
                Some(result) => result,
                None => Err(bad(format!(
                    "{line:?} is not a tool call; write each step as {{\"tool\": ..., \"arguments\": {{...}}}}"
                ))),
            };
        }
        other => {
            return Err(bad(format!(
                "a step must be an object {{\"tool\": ..., \"arguments\": {{...}}, \"why\": ...}}, found {other}"
            )));
        }
    };
    // OpenAI-style steps keep name and arguments in a `function` object.
    let inner = match map.get("function") {
        Some(Value::Object(function)) => function,
        _ => map,
    };
    let (tool, arguments) = match step_tool_name(inner) {
        Some(name) => (name, first_of(inner, &ARGUMENT_KEYS)),
        None => match single_key_call(map) {
            Some(call) => call,
            None => {
                return Err(bad(
                    "the step names no tool; give it a \"tool\" field with the tool's name"
                        .to_owned(),
                ));
            }
        },
    };
    let tool: ToolName = tool
        .parse()
        .map_err(|source| PlanParseError::UnknownTool { step, source })?;
    let arguments = match arguments {
        None | Some(Value::Null) => Map::new(),
        Some(Value::Object(arguments)) => arguments.clone(),
        Some(Value::String(text)) => match read_json(text.trim()) {
            Some(Value::Object(arguments)) => arguments,
            _ => {
                return Err(bad(format!(
                    "the arguments of {tool} must be a JSON object of parameter names, found the text {text:?}"
                )));
            }
        },
        Some(other) => {
            return Err(bad(format!(
                "the arguments of {tool} must be a JSON object like {{\"{}\": ...}}, found {other}",
                tool.parameters().first().copied().unwrap_or("trigger")
            )));
        }
    };
    let why = first_of(map, &WHY_KEYS)
        .and_then(Value::as_str)
        .map(str::to_owned);
    Ok(Step {
        tool,
        arguments,
        why,
    })
}

/// A step written as `{"pick_object": {"object_name": "orange"}}`.
fn single_key_call(map: &Map<String, Value>) -> Option<(&str, Option<&Value>)> {
    let mut entries = map
        .iter()
        .filter(|(key, _)| !WHY_KEYS.contains(&key.as_str()));
    let (name, arguments) = entries.next()?;
    if entries.next().is_some() || name.parse::<ToolName>().is_err() {
        return None;
    }
    Some((name.as_str(), Some(arguments)))
}

/// Reads a numbered list of `tool_name(arg=value, ...)` lines; `None` when there is no such line.
fn parse_call_lines(text: &str) -> Option<Result<Plan, PlanParseError>> {
    let mut steps = Vec::new();
    for line in text.lines() {
        let line = strip_list_marker(line.trim());
        match parse_call(steps.len() + 1, line) {
            Some(Ok(step)) => steps.push(step),
            Some(Err(error)) => return Some(Err(error)),
            None => {}
        }
    }
    (!steps.is_empty()).then(|| Ok(Plan::new(steps)))
}

/// Drops list numbering and markdown around a line: `1.`, `2)`, `Step 3:`, `-`, `*`, `**`, backticks.
fn strip_list_marker(line: &str) -> &str {
    let mut line = line.trim_start_matches(['-', '*', '•', '#', ' ', '`']);
    let lowered = line.to_ascii_lowercase();
    if lowered.starts_with("step") {
        line = line[4..].trim_start();
    }
    let digits = line.bytes().take_while(u8::is_ascii_digit).count();
    if digits > 0 {
        let rest = &line[digits..];
        if let Some(rest) = rest.strip_prefix(['.', ')', ':']) {
            line = rest;
        }
    }
    line.trim_start_matches(['*', '`', ' ', ':'])
}

/// Reads `tool_name(arguments) trailing reason` at the start of `line`; `None` when the line does
/// not start with a snake_case identifier and `(`.
fn parse_call(step: usize, line: &str) -> Option<Result<Step, PlanParseError>> {
    let ident_len = line
        .bytes()
        .take_while(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || *b == b'_')
        .count();
    let ident = &line[..ident_len];
    let after = line[ident_len..].trim_start();
    if ident.is_empty() || !after.starts_with('(') {
        return None;
    }
    let tool = match ident.parse::<ToolName>() {
        Ok(tool) => tool,
        // Prose rarely has snake_case words before a parenthesis; a tool-like one is a typo.
        Err(source) if ident.contains('_') => {
            return Some(Err(PlanParseError::UnknownTool { step, source }));
        }
        Err(_) => return None,
    };
    let mut reader = Lenient::new(&after[1..]);
    Some(
        read_call_arguments(tool, &mut reader)
            .map(|arguments| {
                let why = reader
                    .rest()
                    .trim()
                    .trim_start_matches(['-', '—', '–', ':', '#', '/', '*', '`', ' '])
                    .trim();
                Step {
                    tool,
                    arguments,
                    why: (!why.is_empty()).then(|| why.to_owned()),
                }
            })
            .map_err(|reason| PlanParseError::BadStep {
                step,
                reason: format!("cannot read the arguments of {tool}(...): {reason}"),
            }),
    )
}

/// Reads `key=value, key: value, positional` up to and including the closing `)`.
fn read_call_arguments(
    tool: ToolName,
    reader: &mut Lenient<'_>,
) -> Result<Map<String, Value>, String> {
    let mut arguments = Map::new();
    let mut positional = 0;
    loop {
        reader.skip_space();
        if reader.eat(')') {
            return Ok(arguments);
        }
        let key = reader.keyword();
        let key = match key {
            Some(key) if reader.eat_after_space('=') || reader.eat_after_space(':') => key,
            Some(word) => {
                // A bare word is a positional value, not a key.
                reader.rewind(word.len());
                positional_name(tool, &mut positional)?
            }
            None => positional_name(tool, &mut positional)?,
        };
        let value = reader.value()?;
        arguments.insert(key, value);
        reader.skip_space();
        if !reader.eat(',') {
            reader.skip_space();
            if reader.eat(')') {
                return Ok(arguments);
            }
            return Err("expected `,` or `)` after an argument".to_owned());
        }
    }
}

fn positional_name(tool: ToolName, positional: &mut usize) -> Result<String, String> {
    let name = tool.parameters().get(*positional).ok_or_else(|| {
        format!(
            "{tool} takes {} argument(s): {}",
            tool.parameters().len(),
            tool.parameters().join(", ")
        )
    })?;
    *positional += 1;
    Ok((*name).to_owned())
}

/// A forgiving reader of JSON-like values: JSON plus single-quoted strings, trailing commas,
/// unquoted object keys, Python's `True`/`False`/`None`, and bare words as strings.
struct Lenient<'a> {
    text: &'a str,
    at: usize,
}

/// How deep arrays and objects may nest before the reader gives up (no stack overflow).
const MAX_DEPTH: usize = 32;

impl<'a> Lenient<'a> {
    fn new(text: &'a str) -> Self {
        Self { text, at: 0 }
    }

    fn rest(&self) -> &'a str {
        &self.text[self.at..]
    }

    fn at_end(&self) -> bool {
        self.at >= self.text.len()
    }

    fn peek(&self) -> Option<char> {
        self.rest().chars().next()
    }

    fn skip_space(&mut self) {
        let trimmed = self.rest().trim_start();
        self.at = self.text.len() - trimmed.len();
    }

    fn eat(&mut self, c: char) -> bool {
        if self.peek() == Some(c) {
            self.at += c.len_utf8();
            true
        } else {
            false
        }
    }

    fn eat_after_space(&mut self, c: char) -> bool {
        let before = self.at;
        self.skip_space();
        if self.eat(c) {
            true
        } else {
            self.at = before;
            false
        }
    }

    fn rewind(&mut self, bytes: usize) {
        self.at -= bytes;
    }

    /// An identifier (letters, digits, `_`), if one starts here.
    fn keyword(&mut self) -> Option<String> {
        let len = self
            .rest()
            .bytes()
            .take_while(|b| b.is_ascii_alphanumeric() || *b == b'_')
            .count();
        if len == 0 || self.rest().as_bytes()[0].is_ascii_digit() {
            return None;
        }
        let word = self.rest()[..len].to_owned();
        self.at += len;
        Some(word)
    }

    fn value(&mut self) -> Result<Value, String> {
        self.value_at(0)
    }

    fn value_at(&mut self, depth: usize) -> Result<Value, String> {
        if depth > MAX_DEPTH {
            return Err("values nest too deeply".to_owned());
        }
        self.skip_space();
        match self.peek() {
            None => Err("the text ends where a value was expected".to_owned()),
            Some('"') | Some('\'') => self.string().map(Value::String),
            Some('[') => {
                self.at += 1;
                let mut items = Vec::new();
                loop {
                    self.skip_space();
                    if self.eat(']') {
                        return Ok(Value::Array(items));
                    }
                    items.push(self.value_at(depth + 1)?);
                    self.skip_space();
                    if !self.eat(',') {
                        self.skip_space();
                        if self.eat(']') {
                            return Ok(Value::Array(items));
                        }
                        return Err("expected `,` or `]` in a list".to_owned());
                    }
                }
            }
            Some('{') => {
                self.at += 1;
                let mut map = Map::new();
                loop {
                    self.skip_space();
                    if self.eat('}') {
                        return Ok(Value::Object(map));
                    }
                    let key = match self.peek() {
                        Some('"') | Some('\'') => self.string()?,
                        _ => self
                            .keyword()
                            .ok_or_else(|| "expected a key in an object".to_owned())?,
                    };
                    if !(self.eat_after_space(':') || self.eat_after_space('=')) {
                        return Err(format!("expected `:` after the key {key:?}"));
                    }
                    let value = self.value_at(depth + 1)?;
                    map.insert(key, value);
                    self.skip_space();
                    if !self.eat(',') {
                        self.skip_space();
                        if self.eat('}') {
                            return Ok(Value::Object(map));
                        }
                        return Err("expected `,` or `}` in an object".to_owned());
                    }
                }
            }
            Some(_) => Ok(self.bare()),
        }
    }

    /// A double- or single-quoted string with JSON escapes.
    fn string(&mut self) -> Result<String, String> {
        let quote = self.peek().unwrap_or('"');
        self.at += 1;
        let mut out = String::new();
        let mut chars = self.rest().char_indices();
        while let Some((offset, c)) = chars.next() {
            match c {
                c if c == quote => {
                    self.at += offset + 1;
                    return Ok(out);
                }
                '\\' => match chars.next() {
                    Some((_, 'n')) => out.push('\n'),
                    Some((_, 't')) => out.push('\t'),
                    Some((_, 'r')) => out.push('\r'),
                    Some((_, 'u')) => {
                        let hex: String = chars.by_ref().take(4).map(|(_, c)| c).collect();
                        let code = u32::from_str_radix(&hex, 16)
                            .ok()
                            .and_then(char::from_u32)
                            .unwrap_or('\u{fffd}');
                        out.push(code);
                    }
                    Some((_, other)) => out.push(other),
                    None => break,
                },
                c => out.push(c),
            }
        }
        Err("a string is not closed".to_owned())
    }

    /// A number, a literal, or a bare word up to the next `,`, `)`, `]` or `}`.
    fn bare(&mut self) -> Value {
        let len = self
            .rest()
            .find([',', ')', ']', '}', '\n'])
            .unwrap_or(self.rest().len());
        let word = self.rest()[..len].trim();
        self.at += len;
        match word {
            "true" | "True" => Value::Bool(true),
            "false" | "False" => Value::Bool(false),
            "null" | "None" => Value::Null,
            _ => serde_json::from_str::<serde_json::Number>(word)
                .map(Value::Number)
                .unwrap_or_else(|_| Value::String(word.to_owned())),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn two_steps() -> Plan {
        Plan::new(vec![
            Step::new(
                ToolName::ScanAndUpdateCoordinatesInSceneGraph,
                json!({"targets_to_scan": ["orange", "apple"]}),
            ),
            Step::new(ToolName::PickObject, json!({"object_name": "orange"})),
        ])
    }

    #[test]
    fn reads_the_requested_json() {
        let text = r#"{"steps": [
            {"tool": "scan_and_update_coordinates_in_scene_graph", "arguments": {"targets_to_scan": ["orange", "apple"]}, "why": "localise"},
            {"tool": "pick_object", "arguments": {"object_name": "orange"}}]}"#;
        let plan = parse_plan(text).expect("valid plan");
        assert_eq!(plan.steps.len(), 2);
        assert_eq!(plan.steps[0].why.as_deref(), Some("localise"));
        assert_eq!(plan.steps[1], two_steps().steps[1]);
    }

    #[test]
    fn reads_json_in_fences_with_prose_around() {
        let text = "Here is the plan:\n```json\n[\n {\"tool\": \"scan_and_update_coordinates_in_scene_graph\", \"arguments\": {\"targets_to_scan\": [\"orange\", \"apple\"]}},\n {\"tool\": \"pick_object\", \"arguments\": {\"object_name\": \"orange\"}}\n]\n```\nGood luck!";
        assert_eq!(parse_plan(text), Ok(two_steps()));
    }

    #[test]
    fn reads_json_embedded_in_prose_without_fences() {
        let text = "Sure. {\"plan\": [{\"name\": \"scan_and_update_coordinates_in_scene_graph\", \"args\": {\"targets_to_scan\": [\"orange\", \"apple\"]}}, {\"name\": \"pick_object\", \"args\": {\"object_name\": \"orange\"}}]} That is all.";
        assert_eq!(parse_plan(text), Ok(two_steps()));
    }

    #[test]
    fn reads_lenient_json_and_openai_style_steps() {
        let text = "```\n{'steps': [\n  {'function': {'name': 'scan_and_update_coordinates_in_scene_graph', 'arguments': '{\"targets_to_scan\": [\"orange\", \"apple\"]}'}},\n  {pick_object: {object_name: 'orange'}},\n]}\n```";
        assert_eq!(parse_plan(text), Ok(two_steps()));
    }

    #[test]
    fn reads_numbered_call_lines() {
        let text = "Plan:\n1. scan_and_update_coordinates_in_scene_graph(targets_to_scan=[\"orange\", 'apple']) - localise both\n2) `pick_object(object_name=\"orange\")`\nStep 3: get_a_specific_coordinate_point_using_vlm(\"free spot left of the apple\")\n4. add_object_to_scenegraph(object_name: spot, affordance=['location'], position_in_cartesian_space=\"on the table\", things_to_know=\"\", coordinates=\"{{step_3}}\", contains=[])\nThat finishes it.";
        let plan = parse_plan(text).expect("call lines");
        assert_eq!(plan.steps.len(), 4);
        assert_eq!(plan.steps[0].arguments, two_steps().steps[0].arguments);
        assert_eq!(plan.steps[0].why.as_deref(), Some("localise both"));
        assert_eq!(plan.steps[1], two_steps().steps[1]);
        assert_eq!(
            plan.steps[2].arguments["prompt_to_vlm"],
            "free spot left of the apple"
        );
        assert_eq!(plan.steps[3].arguments["object_name"], "spot");
        assert_eq!(plan.steps[3].arguments["coordinates"], "{{step_3}}");
        assert_eq!(plan.steps[3].step_references(), vec![3]);
    }

    #[test]
    fn unknown_tools_are_named_with_suggestions() {
        let error = parse_plan(
            r#"{"steps": [{"tool": "pick_object"}, {"tool": "place_objects", "arguments": {}}]}"#,
        )
        .expect_err("no such tool");
        match &error {
            PlanParseError::UnknownTool { step, source } => {
                assert_eq!(*step, 2);
                assert_eq!(source.closest.first(), Some(&"place_object"));
            }
            other => panic!("expected an unknown tool, got {other:?}"),
        }
        let lines = parse_plan("1. pick_objekt(orange)").expect_err("typo in a line");
        assert!(matches!(lines, PlanParseError::UnknownTool { step: 1, .. }));
    }

    #[test]
    fn typed_errors_for_what_is_not_a_plan() {
        assert_eq!(parse_plan("   "), Err(PlanParseError::Empty));
        assert!(matches!(
            parse_plan("I cannot help with that."),
            Err(PlanParseError::NoPlan { .. })
        ));
        assert_eq!(parse_plan(r#"{"steps": []}"#), Err(PlanParseError::NoSteps));
        assert!(matches!(
            parse_plan(r#"{"steps": [{"tool": "pick_object", "arguments": 5}]}"#),
            Err(PlanParseError::BadStep { step: 1, .. })
        ));
        assert!(matches!(
            parse_plan(r#"[{"why": "no tool here"}]"#),
            Err(PlanParseError::BadStep { step: 1, .. })
        ));
        // Unexpected argument names are the symbolic model's to report, not the parser's.
        let extra = parse_plan("1. pick_object(object_name=\"orange\", extra=1)").expect("reads");
        assert_eq!(extra.steps[0].arguments["extra"], 1);
        assert!(matches!(
            parse_plan("1. pick_object(\"orange\", \"apple\")"),
            Err(PlanParseError::BadStep { step: 1, .. })
        ));
    }

    #[test]
    fn deep_nesting_is_refused_without_overflow() {
        let deep = format!(
            "1. pick_object({}{})",
            "[".repeat(10_000),
            "]".repeat(10_000)
        );
        assert!(matches!(
            parse_plan(&deep),
            Err(PlanParseError::BadStep { .. })
        ));
    }

    #[test]
    fn reference_plans_come_as_tool_calls() {
        let calls = vec![
            ToolCall::new(ToolName::PickObject, json!({"object_name": "disc_1"})),
            ToolCall::new(
                ToolName::PlaceObject,
                json!({"place_position_name": "base_3"}),
            ),
        ];
        let plan = Plan::from_tool_calls(&calls);
        assert_eq!(plan.steps[1].tool, ToolName::PlaceObject);
        assert_eq!(plan.steps[0].to_tool_call(), calls[0]);
    }

    #[test]
    fn a_plan_round_trips_through_its_json() {
        let plan = two_steps();
        assert_eq!(parse_plan(&plan.to_json_pretty()), Ok(plan));
    }
}
