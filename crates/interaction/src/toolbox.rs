//! The paper's tools, executed for real, with the rules enforced in code.
//!
//! Every call goes through [`Toolbox::call`], which parses the model's raw argument text, checks
//! the rules (names exist, one movement per turn, confirmation before motion, fresh coordinates
//! before a pick, an object in hand before a place; the camera rule is enforced by the
//! perception layer), runs the tool, updates the scene graph from what the robot and the camera
//! report, and answers with a text the model can act on. A refused call changes nothing.

use crate::cell::RobotCell;
use graspgraph_cognitive::{Plan, ToolName, ToolSet};
use graspgraph_perception::scan::{self, PerceptionError, PerceptionOptions, ScanReport};
use graspgraph_perception::{Vlm, apriltags};
use graspgraph_scene_graph::{JournaledGraph, Origin, SceneGraph, SceneGraphError};
use graspgraph_types::{ReleaseReport, Support};
use serde::Serialize;
use serde_json::{Value, json};
use std::collections::BTreeSet;

/// What a tool call returned.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ToolOutcome {
    /// Whether the tool did what was asked.
    pub ok: bool,
    /// The answer for the model.
    pub text: String,
    /// The step's value for `{{step_N}}` placeholders: `[x, y, z]` for a point query, the text
    /// of a VQA answer, the located positions of a scan; `null` otherwise.
    pub value: Value,
}

impl ToolOutcome {
    fn ok(text: impl Into<String>, value: Value) -> Self {
        Self {
            ok: true,
            text: text.into(),
            value,
        }
    }

    fn refused(text: impl Into<String>) -> Self {
        Self {
            ok: false,
            text: text.into(),
            value: Value::Null,
        }
    }
}

/// One executed (or refused) tool call, for the run report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ToolCallRecord {
    /// The model turn it came in (1-based).
    pub turn: usize,
    /// Tool name as the model wrote it.
    pub name: String,
    /// Arguments as parsed, or the raw text when it was not valid JSON.
    pub arguments: Value,
    /// Whether it succeeded.
    pub ok: bool,
    /// What the model was told.
    pub result: String,
}

/// Asks the user to confirm the plan before the robot first moves.
pub trait Confirmer: Send {
    /// Shows `plan` and returns whether the user confirmed it.
    fn confirm(&mut self, plan: &str) -> bool;
}

/// Confirms every plan: the `--yes` flag.
#[derive(Debug, Clone, Copy, Default)]
pub struct AlwaysConfirm;

impl Confirmer for AlwaysConfirm {
    fn confirm(&mut self, _plan: &str) -> bool {
        true
    }
}

/// A plan from the cognitive layer, with the text the interaction model is shown.
#[derive(Debug, Clone)]
pub struct PlannedTask {
    /// The plan.
    pub plan: Plan,
    /// The plan as shown to the interaction model (steps and verification notes).
    pub text: String,
}

/// The cognitive layer as the interaction layer calls it (`plan_using_advanced_llm`).
pub trait TaskPlanner: Send {
    /// Plans `request` on the current scene graph with the offered tools, the gripper holding
    /// `holding` (a re-plan after a failure can start with an object in hand).
    ///
    /// # Errors
    /// A message for the interaction model when no plan could be made.
    fn plan(
        &mut self,
        request: &str,
        graph: &SceneGraph,
        tools: &ToolSet,
        holding: Option<&str>,
    ) -> Result<PlannedTask, String>;
}

/// Where the scan tool's positions come from.
pub trait Localiser: Send {
    /// Localises the scene-graph nodes `names` from the robot cell.
    ///
    /// # Errors
    /// [`PerceptionError`] when the scan cannot run (the camera is blocked while holding,
    /// capture or VLM failures).
    fn localise(
        &mut self,
        cell: &mut RobotCell,
        vlm: &mut (dyn Vlm + Send),
        names: &[String],
        options: &PerceptionOptions,
    ) -> Result<ScanReport, PerceptionError>;
}

/// The perception layer's scan: the VLM's boxes in every view, lifted into a fused point cloud.
#[derive(Debug, Clone, Copy, Default)]
pub struct PerceptionScan;

impl Localiser for PerceptionScan {
    fn localise(
        &mut self,
        cell: &mut RobotCell,
        vlm: &mut (dyn Vlm + Send),
        names: &[String],
        options: &PerceptionOptions,
    ) -> Result<ScanReport, PerceptionError> {
        scan::scan(cell, vlm, names, options)
    }
}

/// Limits that end a run cleanly.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Budgets {
    /// Most tool calls in a run.
    pub max_tool_calls: usize,
    /// Most calls of the planner (the first plan and the re-plans).
    pub max_plans: usize,
    /// Most model turns.
    pub max_turns: usize,
    /// Wall-clock limit, seconds.
    pub max_wall_s: f64,
}

impl Default for Budgets {
    fn default() -> Self {
        Self {
            max_tool_calls: 120,
            max_plans: 4,
            max_turns: 150,
            max_wall_s: 900.0,
        }
    }
}

/// The tools of one run: the scene graph, the robot cell, the VLM and the planner.
pub struct Toolbox {
    graph: JournaledGraph,
    cell: RobotCell,
    vlm: Box<dyn Vlm + Send>,
    localiser: Box<dyn Localiser>,
    planner: Box<dyn TaskPlanner>,
    confirmer: Box<dyn Confirmer>,
    tools: ToolSet,
    perception: PerceptionOptions,
    budgets: Budgets,
    /// Nodes whose coordinates were measured (or given) since the robot last moved them.
    fresh: BTreeSet<String>,
    turn: usize,
    movement_this_turn: bool,
    confirmed: bool,
    declined: bool,
    plans: Vec<Plan>,
    last_plan_text: Option<String>,
    records: Vec<ToolCallRecord>,
}

/// Everything a [`Toolbox`] is made of.
pub struct ToolboxParts {
    /// The scene graph with its journal.
    pub graph: JournaledGraph,
    /// The robot cell.
    pub cell: RobotCell,
    /// The VLM (the simulator's stand-in or a real model).
    pub vlm: Box<dyn Vlm + Send>,
    /// What the scan tool localises with ([`PerceptionScan`], or ground truth in a benchmark).
    pub localiser: Box<dyn Localiser>,
    /// The cognitive layer.
    pub planner: Box<dyn TaskPlanner>,
    /// Who confirms plans.
    pub confirmer: Box<dyn Confirmer>,
    /// The tools the scenario offers.
    pub tools: ToolSet,
    /// Perception settings (annotated images folder).
    pub perception: PerceptionOptions,
    /// Budgets.
    pub budgets: Budgets,
}

impl Toolbox {
    /// Assembles a toolbox. Nodes that already have coordinates count as freshly localised.
    pub fn new(parts: ToolboxParts) -> Self {
        let fresh = parts
            .graph
            .graph()
            .nodes()
            .filter(|n| n.coordinates.is_some())
            .map(|n| n.name.clone())
            .collect();
        Self {
            graph: parts.graph,
            cell: parts.cell,
            vlm: parts.vlm,
            localiser: parts.localiser,
            planner: parts.planner,
            confirmer: parts.confirmer,
            tools: parts.tools,
            perception: parts.perception,
            budgets: parts.budgets,
            fresh,
            turn: 0,
            movement_this_turn: false,
            confirmed: false,
            declined: false,
            plans: Vec::new(),
            last_plan_text: None,
            records: Vec::new(),
        }
    }

    /// The scene graph now.
    pub fn graph(&self) -> &SceneGraph {
        self.graph.graph()
    }

    /// The journaled scene graph (for saving it and its journal).
    pub fn journaled_graph(&self) -> &JournaledGraph {
        &self.graph
    }

    /// The robot cell.
    pub fn cell(&self) -> &RobotCell {
        &self.cell
    }

    /// The tools offered.
    pub fn tools(&self) -> &ToolSet {
        &self.tools
    }

    /// Every call so far.
    pub fn records(&self) -> &[ToolCallRecord] {
        &self.records
    }

    /// Every plan the planner made, in order.
    pub fn plans(&self) -> &[Plan] {
        &self.plans
    }

    /// The budgets.
    pub fn budgets(&self) -> Budgets {
        self.budgets
    }

    /// Whether the user declined the plan when the robot was first to move.
    pub fn declined(&self) -> bool {
        self.declined
    }

    /// Starts a new model turn: one movement tool is allowed again.
    pub fn begin_turn(&mut self) {
        self.turn += 1;
        self.movement_this_turn = false;
    }

    /// Calls tool `name` with the model's raw argument text, records the call and returns the
    /// outcome. Never panics; a malformed or refused call changes nothing.
    pub fn call(&mut self, name: &str, raw_arguments: &str) -> ToolOutcome {
        let parsed = parse_arguments(raw_arguments);
        let recorded_args = parsed
            .clone()
            .unwrap_or_else(|_| Value::String(raw_arguments.into()));
        let outcome = match parsed {
            Err(e) => ToolOutcome::refused(e),
            Ok(args) => self.dispatch(name, &args),
        };
        tracing::debug!(tool = name, ok = outcome.ok, "{}", outcome.text);
        self.records.push(ToolCallRecord {
            turn: self.turn,
            name: name.to_string(),
            arguments: recorded_args,
            ok: outcome.ok,
            result: outcome.text.clone(),
        });
        outcome
    }

    fn dispatch(&mut self, name: &str, args: &Value) -> ToolOutcome {
        if self.records.len() >= self.budgets.max_tool_calls {
            return ToolOutcome::refused(format!(
                "the run's budget of {} tool calls is spent. Stop and report to the user what was done and what was not",
                self.budgets.max_tool_calls
            ));
        }
        let tool = match name.parse::<ToolName>() {
            Ok(t) if self.tools.contains(t) => t,
            Ok(t) => {
                return ToolOutcome::refused(format!(
                    "the tool '{}' is not available in this task. Available tools: {}",
                    t.as_str(),
                    self.tool_list()
                ));
            }
            Err(_) => {
                return ToolOutcome::refused(format!(
                    "there is no tool named '{name}'. Available tools: {}",
                    self.tool_list()
                ));
            }
        };
        let result = match tool {
            ToolName::PickObject => self.pick(args),
            ToolName::PlaceObject => self.place(args),
            ToolName::AskVqaVlm => self.vqa(args),
            ToolName::ScanAndUpdateCoordinatesInSceneGraph => self.scan(args),
            ToolName::GetASpecificCoordinatePointUsingVlm => self.point(args),
            ToolName::GetCurrentPositionOfVisibleApriltags => self.apriltags(),
            ToolName::AddObjectToScenegraph => self.add_object(args),
            ToolName::EditScenegraph => self.edit(args),
            ToolName::PlanUsingAdvancedLlm => self.plan(args),
        };
        result.unwrap_or_else(ToolOutcome::refused)
    }

    fn tool_list(&self) -> String {
        self.tools
            .iter()
            .map(ToolName::as_str)
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// The node a model meant by `name`: exact, or after normalising case and separators.
    fn resolve(&self, name: &str) -> Result<String, String> {
        let graph = self.graph.graph();
        if graph.contains_node(name) {
            return Ok(name.to_string());
        }
        let normal = normalise(name);
        if let Some(n) = graph.names().find(|n| normalise(n) == normal) {
            return Ok(n.to_string());
        }
        let close = graph.closest_names(name, 3);
        Err(format!(
            "there is no node named '{name}' in the scene graph. Closest names: {}. Use a name exactly as the scene graph writes it",
            close.join(", ")
        ))
    }

    fn start_movement(&mut self, what: &str) -> Result<(), String> {
        if self.movement_this_turn {
            return Err(format!(
                "refused: only one movement (pick_object or place_object) per turn, and one was already called in this turn. {what} was not executed: read the previous result, then call it again in your next turn"
            ));
        }
        if !self.confirmed {
            let plan = self.last_plan_text.clone().unwrap_or_else(|| {
                "(no plan was made; the robot is asked to move directly)".into()
            });
            if !self.confirmer.confirm(&plan) {
                self.declined = true;
                return Err(
                    "the user did not confirm the plan, so the robot must not move. Ask the user what to change"
                        .into(),
                );
            }
            self.confirmed = true;
        }
        self.movement_this_turn = true;
        Ok(())
    }

    fn pick(&mut self, args: &Value) -> Result<ToolOutcome, String> {
        let name = self.resolve(&string_arg(args, "object_name")?)?;
        let node = self
            .graph
            .graph()
            .node(&name)
            .cloned()
            .ok_or("node vanished")?;
        if !node
            .affordance
            .iter()
            .any(|a| a.eq_ignore_ascii_case("pickable"))
        {
            return Err(format!(
                "'{name}' is not pickable (its affordance is {:?}). Pick an object whose affordance includes 'pickable'",
                node.affordance
            ));
        }
        if let Some(held) = self.cell.robot().held_object() {
            return Err(format!(
                "the gripper already holds '{held}'. Place it first (place_object)"
            ));
        }
        let Some(coordinates) = node.coordinates else {
            return Err(format!(
                "'{name}' has no coordinates in the scene graph. Localise it first (scan_and_update_coordinates_in_scene_graph, or AprilTags and edit_scenegraph)"
            ));
        };
        if !self.fresh.contains(&name) {
            return Err(format!(
                "the coordinates of '{name}' are stale: it moved since it was last localised. Localise it again before picking it"
            ));
        }
        self.start_movement("pick_object")?;
        match self.cell.pick(&name, coordinates) {
            Ok(report) => {
                self.fresh.remove(&report.object);
                let held = json!("in the gripper");
                self.graph
                    .edit(
                        Origin::Execution,
                        &report.object,
                        "position_in_cartesian_space",
                        &held,
                    )
                    .and_then(|_| {
                        self.graph
                            .set_coordinates(Origin::Execution, &report.object, None)
                    })
                    .map_err(|e| {
                        format!("picked '{name}', but the scene graph could not be updated: {e}")
                    })?;
                Ok(ToolOutcome::ok(
                    format!(
                        "picked '{}': it is in the gripper now. Scene graph updated: its coordinates are cleared until it is placed and localised again. The camera is blocked until it is placed",
                        report.object
                    ),
                    Value::Null,
                ))
            }
            Err(e) => Err(format!("pick of '{name}' failed: {e}")),
        }
    }

    fn place(&mut self, args: &Value) -> Result<ToolOutcome, String> {
        let target = self.resolve(&string_arg(args, "place_position_name")?)?;
        let Some(held) = self.cell.robot().held_object() else {
            return Err(
                "the gripper holds nothing to place. Pick an object first (pick_object)".into(),
            );
        };
        if target == held {
            return Err(format!(
                "'{held}' cannot be placed on itself. Name another place"
            ));
        }
        let Some(point) = self.graph.graph().node(&target).and_then(|n| n.coordinates) else {
            return Err(format!(
                "'{target}' has no coordinates in the scene graph. Get a point for it first (get_a_specific_coordinate_point_using_vlm, then add_object_to_scenegraph or edit_scenegraph), or localise it"
            ));
        };
        let is_body = self
            .cell
            .robot()
            .planning_scene()
            .obstacles
            .iter()
            .any(|o| o.name == target);
        self.start_movement("place_object")?;
        let report = self
            .cell
            .place(point, is_body.then(|| target.clone()))
            .map_err(|e| format!("place of '{held}' on '{target}' failed: {e}"))?;
        let change = self.record_release(&report).map_err(|e| {
            format!("'{held}' was released, but the scene graph could not be updated: {e}")
        })?;
        Ok(ToolOutcome::ok(
            format!("placed '{held}' at '{target}'. Scene graph updated: {change}"),
            Value::Null,
        ))
    }

    /// Writes where a released object came to rest into the scene graph; returns the change.
    fn record_release(&mut self, report: &ReleaseReport) -> Result<String, SceneGraphError> {
        let object = &report.object;
        let graph = self.graph.graph();
        let known = |n: &str| graph.contains_node(n).then(|| n.to_string());
        let (parent, relation) = match (&report.inside, &report.support) {
            (Some(c), _) if known(c).is_some() => (c.clone(), format!("inside {c}")),
            (_, Support::Container(c)) if known(c).is_some() => (c.clone(), format!("inside {c}")),
            (_, Support::Body(b)) if known(b).is_some() => (b.clone(), format!("on top of {b}")),
            _ => (
                graph.default_container().to_string(),
                "on the table".to_string(),
            ),
        };
        let old_parent = graph.parent(object).map(str::to_string);
        if old_parent.as_deref() != Some(parent.as_str()) {
            self.graph.move_node(Origin::Execution, object, &parent)?;
        }
        let mut text = relation.clone();
        if report.toppled {
            text.push_str(" (it toppled where it was put)");
        }
        self.graph.edit(
            Origin::Execution,
            object,
            "position_in_cartesian_space",
            &json!(text),
        )?;
        self.graph
            .set_coordinates(Origin::Execution, object, None)?;
        self.fresh.remove(object);
        Ok(format!(
            "{object}: {} -> {parent} ({text}); its coordinates are cleared until it is localised again",
            old_parent.unwrap_or_else(|| "?".into())
        ))
    }

    fn scan(&mut self, args: &Value) -> Result<ToolOutcome, String> {
        let raw = args.get("targets_to_scan").ok_or(
            "missing argument 'targets_to_scan': give a list of scene-graph node names to localise",
        )?;
        let names = graspgraph_scene_graph::coerce::string_list(raw)
            .map_err(|expected| format!("targets_to_scan: expected {expected}"))?;
        let names: Vec<String> = names
            .iter()
            .map(|n| self.resolve(n))
            .collect::<Result<_, _>>()?;
        let report = self
            .localiser
            .localise(&mut self.cell, self.vlm.as_mut(), &names, &self.perception)
            .map_err(|e| format!("scan failed: {e}"))?;
        for located in &report.located {
            self.graph
                .set_coordinates(Origin::Perception, &located.name, Some(located.position))
                .map_err(|e| {
                    format!(
                        "scan located '{}' but the scene graph refused it: {e}",
                        located.name
                    )
                })?;
            self.fresh.insert(located.name.clone());
        }
        let value = json!(
            report
                .located
                .iter()
                .map(|l| (l.name.clone(), json!(l.position)))
                .collect::<serde_json::Map<_, _>>()
        );
        Ok(ToolOutcome {
            ok: !report.located.is_empty(),
            text: report.summary(),
            value,
        })
    }

    fn point(&mut self, args: &Value) -> Result<ToolOutcome, String> {
        let prompt = string_arg(args, "prompt_to_vlm")?;
        let answer = scan::point(&mut self.cell, &mut self.vlm, &prompt, &self.perception)
            .map_err(|e| format!("point query failed: {e}"))?;
        let [x, y, z] = answer.position;
        Ok(ToolOutcome::ok(
            format!(
                "[{x:.4}, {y:.4}, {z:.4}] (metres, base frame). Add or update a scene-graph node with these coordinates to use it as a place"
            ),
            json!([x, y, z]),
        ))
    }

    fn vqa(&mut self, args: &Value) -> Result<ToolOutcome, String> {
        let question = string_arg(args, "query_to_vlm")?;
        let answer = scan::vqa(&mut self.cell, &mut self.vlm, &question, &self.perception)
            .map_err(|e| format!("VQA failed: {e}"))?;
        Ok(ToolOutcome::ok(answer.clone(), Value::String(answer)))
    }

    fn apriltags(&mut self) -> Result<ToolOutcome, String> {
        let tags = apriltags::visible_apriltags(&mut self.cell)
            .map_err(|e| format!("AprilTag detection failed: {e}"))?;
        if tags.is_empty() {
            return Ok(ToolOutcome::ok("no AprilTag is visible", json!([])));
        }
        let lines: Vec<String> = tags
            .iter()
            .map(|t| {
                let [x, y, z] = t.position;
                format!("tag {}: [{x:.4}, {y:.4}, {z:.4}]", t.id)
            })
            .collect();
        // Keyed `tag_<id>` so a plan can say `{{step_N.tag_3}}`.
        let value = json!(
            tags.iter()
                .map(|t| (format!("tag_{}", t.id), json!(t.position)))
                .collect::<serde_json::Map<_, _>>()
        );
        Ok(ToolOutcome::ok(
            format!(
                "visible AprilTags (metres, base frame): {}. Write them into the scene graph (edit_scenegraph coordinates) to pick or place there",
                lines.join("; ")
            ),
            value,
        ))
    }

    fn add_object(&mut self, args: &Value) -> Result<ToolOutcome, String> {
        let name = string_arg(args, "object_name")?;
        self.graph
            .add_object(Origin::Tool, args)
            .map_err(|e| e.to_string())?;
        let has_coordinates = self
            .graph
            .graph()
            .node(&name)
            .is_some_and(|n| n.coordinates.is_some());
        if has_coordinates {
            self.fresh.insert(name.clone());
        }
        Ok(ToolOutcome::ok(
            format!("added '{name}' to the scene graph"),
            Value::Null,
        ))
    }

    fn edit(&mut self, args: &Value) -> Result<ToolOutcome, String> {
        let node = self.resolve(&string_arg(args, "node_name")?)?;
        let attribute = string_arg(args, "attribute_name")?;
        let value = args.get("value").cloned().unwrap_or(Value::Null);
        self.graph
            .edit(Origin::Tool, &node, &attribute, &value)
            .map_err(|e| e.to_string())?;
        if attribute.eq_ignore_ascii_case("coordinates") {
            match self.graph.graph().node(&node).and_then(|n| n.coordinates) {
                Some(_) => self.fresh.insert(node.clone()),
                None => self.fresh.remove(&node),
            };
        }
        Ok(ToolOutcome::ok(
            format!("set '{attribute}' of '{node}'"),
            Value::Null,
        ))
    }

    fn plan(&mut self, args: &Value) -> Result<ToolOutcome, String> {
        let request = string_arg(args, "request_from_user")?;
        // Nothing happened since the planner answered the same request (refused planner calls
        // change nothing): it would plan the same.
        let planner = ToolName::PlanUsingAdvancedLlm.as_str();
        if let Some(last) = self
            .records
            .iter()
            .rev()
            .find(|r| r.ok || r.name != planner)
            && last.ok
            && last.name == planner
            && last.arguments == *args
        {
            return Err(
                "the planner has just answered this request and nothing changed since: carry out its plan from the first step (or re-plan with the failure after a step fails)"
                    .to_string(),
            );
        }
        if self.plans.len() >= self.budgets.max_plans {
            return Err(format!(
                "the planner was already called {} times, the most this run allows. Stop, tell the user what failed, and suggest skipping the object or repositioning it",
                self.plans.len()
            ));
        }
        let holding = self.cell.robot().held_object();
        let planned = self.planner.plan(
            &request,
            self.graph.graph(),
            &self.tools,
            holding.as_deref(),
        )?;
        self.plans.push(planned.plan);
        self.last_plan_text = Some(planned.text.clone());
        Ok(ToolOutcome::ok(planned.text, Value::Null))
    }
}

/// Parses the model's argument text: a JSON object (an empty text is `{}`).
fn parse_arguments(raw: &str) -> Result<Value, String> {
    let raw = raw.trim();
    if raw.is_empty() {
        return Ok(json!({}));
    }
    match serde_json::from_str::<Value>(raw) {
        Ok(v @ Value::Object(_)) => Ok(v),
        Ok(other) => Err(format!(
            "the arguments must be a JSON object of named parameters, not {other}. Call the tool again with an object"
        )),
        Err(e) => Err(format!(
            "the arguments are not valid JSON ({e}). Call the tool again with a JSON object of its parameters"
        )),
    }
}

fn string_arg(args: &Value, name: &str) -> Result<String, String> {
    match args.get(name) {
        Some(Value::String(s)) if !s.trim().is_empty() => Ok(s.trim().to_string()),
        Some(Value::Number(n)) => Ok(n.to_string()),
        Some(other) => Err(format!(
            "argument '{name}' must be a non-empty string, not {other}"
        )),
        None => Err(format!("missing argument '{name}'")),
    }
}

fn normalise(name: &str) -> String {
    name.trim()
        .to_lowercase()
        .chars()
        .map(|c| if c == ' ' || c == '-' { '_' } else { c })
        .collect()
}
