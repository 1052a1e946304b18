//! The paper's tools, executed for real behind a thin gate over the rules.
//!
//! Every call goes through [`Toolbox::call`]: parse the model's raw argument text → resolve node
//! names → check the call with the cognitive layer's rules ([`graspgraph_cognitive::rules`], the
//! same code that verifies plans) → bind it to the plan the user confirmed, asking before the
//! first motion of any kind ([`crate::consent`]) → execute → record what the robot and the camera
//! actually reported, in the scene graph and in the live rules state. A refused call changes
//! nothing and moves nothing; its answer names the rule and what to do instead.

use crate::cell::RobotCell;
use crate::consent::Consent;
use crate::motions::CompletedMotion;
use graspgraph_cognitive::rules::{self, Observed, SymbolicState};
use graspgraph_cognitive::{Plan, Step, ToolName, ToolSet, Violation};
use graspgraph_perception::PerceptionError;
use graspgraph_perception::scan::{self, PerceptionOptions, ScanReport};
use graspgraph_perception::{KnownBody, Vlm, apriltags};
use graspgraph_providers::Stop;
use graspgraph_scene_graph::journal::Batch;
use graspgraph_scene_graph::{JournaledGraph, Origin, SceneGraph, SceneGraphError};
use graspgraph_types::{ReleaseReport, Support};
use serde::Serialize;
use serde_json::{Map, Value, json};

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
    /// The rule the call broke, when the rules refused it (nothing ran).
    #[serde(skip)]
    pub violation: Option<Violation>,
}

impl ToolOutcome {
    fn ok(text: impl Into<String>, value: Value) -> Self {
        Self {
            ok: true,
            text: text.into(),
            value,
            violation: None,
        }
    }

    fn refused(text: impl Into<String>) -> Self {
        Self {
            ok: false,
            text: text.into(),
            value: Value::Null,
            violation: None,
        }
    }

    fn broke(violation: Violation) -> Self {
        Self {
            violation: Some(violation.clone()),
            ..Self::refused(violation.to_string())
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
    /// Whether the rules refused the call (nothing ran), rather than the tool failing.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub refused_by_rules: bool,
    /// Robot motions the call began: picks, places, moves to vantage points (none for a call
    /// the gate refused).
    #[serde(skip_serializing_if = "is_zero")]
    pub motions: usize,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// What a tool call is told once the run was interrupted.
pub const INTERRUPTED: &str = "the run was interrupted (Ctrl-C or SIGTERM): no tool runs and the robot does not move any more";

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
    /// Plans `request` from `state` with the offered tools: the run's rules state as it is
    /// now ([`SymbolicState::plan_start`]): the scene graph, the object in the gripper (a
    /// re-plan after a failure can start with one in hand) and which coordinates are out of
    /// date.
    ///
    /// # Errors
    /// A message for the interaction model when no plan could be made.
    fn plan(
        &mut self,
        request: &str,
        state: &SymbolicState,
        tools: &ToolSet,
    ) -> Result<PlannedTask, String>;
}

/// Where the scan tool's positions come from.
pub trait Localiser: Send {
    /// Localises the scene-graph nodes `names` from the robot cell; `neighbours`, bodies known
    /// to lie near them, may be looked for too to tell them apart, but are not reported.
    ///
    /// # Errors
    /// [`PerceptionError`] when the scan cannot run (the camera is blocked while holding,
    /// capture or VLM failures).
    fn localise(
        &mut self,
        cell: &mut RobotCell,
        vlm: &mut (dyn Vlm + Send),
        names: &[String],
        neighbours: &[String],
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
        neighbours: &[String],
        options: &PerceptionOptions,
    ) -> Result<ScanReport, PerceptionError> {
        scan::scan(cell, vlm, names, neighbours, options)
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
    /// The rules state of this run, in step with what the robot and the camera reported.
    rules: SymbolicState,
    /// The plan the user was shown, whether they confirmed it, and how far the run is.
    consent: Consent,
    /// The run's stop request (Ctrl-C, SIGTERM).
    stop: Stop,
    turn: usize,
    plans: Vec<Plan>,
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

/// The bodies `graph` knows and where: its objects with coordinates, not the table nor the
/// points added as places (`rules` tells which those are), each with what holds it. See
/// [`RobotCell::know`].
pub fn known_bodies(graph: &SceneGraph, rules: &SymbolicState) -> Vec<KnownBody> {
    let table = graph.default_container();
    graph
        .object_names()
        .filter(|n| *n != table && !rules.is_location(n))
        .filter_map(|n| {
            let inside = graph
                .parent(n)
                .filter(|p| *p != table && graph.parent(p).is_some());
            let at = graph.node(n)?.coordinates?;
            Some(KnownBody::new(n, at, inside))
        })
        .collect()
}

/// A body whose coordinates lie within this of a scan target's, horizontally, is its
/// neighbour, metres: half the longest object on a table top (a 0.3 m tool) and the radius of
/// a fruit at its end, with room to spare for coordinates that have aged.
const NEIGHBOUR_M: f64 = 0.25;

/// What a scan of `targets` looks for too, so that a target touching one of them is told apart
/// from it: the bodies of `graph` (not the table, nor points added as places) that may lie
/// against a target. Those within [`NEIGHBOUR_M`] of a target's coordinates come first, nearest
/// first; then those whose coordinates are not known, or all of them when no target's are.
fn scan_neighbours(graph: &SceneGraph, rules: &SymbolicState, targets: &[String]) -> Vec<String> {
    let table = graph.default_container();
    let coordinates = |name: &str| graph.node(name).and_then(|n| n.coordinates);
    let at: Vec<[f64; 3]> = targets.iter().filter_map(|t| coordinates(t)).collect();
    let mut near: Vec<(f64, &str)> = graph
        .object_names()
        .filter(|n| *n != table && !rules.is_location(n) && !targets.iter().any(|t| t == n))
        .filter_map(|n| {
            let distance_m = match coordinates(n) {
                Some(c) if !at.is_empty() => at
                    .iter()
                    .map(|a| (c[0] - a[0]).hypot(c[1] - a[1]))
                    .fold(f64::INFINITY, f64::min),
                _ => NEIGHBOUR_M,
            };
            (distance_m <= NEIGHBOUR_M).then_some((distance_m, n))
        })
        .collect();
    near.sort_by(|a, b| a.0.total_cmp(&b.0));
    near.into_iter().map(|(_, name)| name.to_string()).collect()
}

impl Toolbox {
    /// Assembles a toolbox. Nodes that already have coordinates count as freshly localised; an
    /// object the robot already holds (a resumed run) is in the hand.
    pub fn new(parts: ToolboxParts) -> Self {
        let mut rules = SymbolicState::live(parts.graph.graph().clone());
        if let Some(held) = parts.cell.robot().held_object() {
            rules = rules.with_holding(&held);
        }
        let mut toolbox = Self {
            graph: parts.graph,
            cell: parts.cell,
            vlm: parts.vlm,
            localiser: parts.localiser,
            planner: parts.planner,
            confirmer: parts.confirmer,
            tools: parts.tools,
            perception: parts.perception,
            budgets: parts.budgets,
            rules,
            consent: Consent::default(),
            stop: Stop::new(),
            turn: 0,
            plans: Vec::new(),
            records: Vec::new(),
        };
        toolbox.tell_cell_the_bodies();
        toolbox
    }

    /// Tells the robot cell which bodies the scene graph knows and where (objects with
    /// coordinates, not the table nor the points added as places), so that the depth the camera
    /// saw there is named after them.
    fn tell_cell_the_bodies(&mut self) {
        let known = known_bodies(self.graph.graph(), &self.rules);
        self.cell.know(known);
    }

    /// Checks `stop` before every tool call and every motion: once it is raised, calls are
    /// refused ([`INTERRUPTED`]) and the robot does not move again.
    #[must_use]
    pub fn with_stop(mut self, stop: Stop) -> Self {
        self.cell.set_stop(stop.clone());
        self.stop = stop;
        self
    }

    /// Whether the run was interrupted (its stop request raised).
    pub fn interrupted(&self) -> bool {
        self.stop.is_raised()
    }

    /// The live rules state: where bodies rest, what is held, whose coordinates are fresh.
    pub fn rules(&self) -> &SymbolicState {
        &self.rules
    }

    /// Proposes `plan` for confirmation, as a plan the code (not a model) will run: the user is
    /// asked before its first motion, and only its steps are admitted after.
    pub fn propose(&mut self, plan: Plan) {
        // The planner tool's answer is proposed already, with the text the user reads.
        if self.plans.last() != Some(&plan) {
            self.consent.propose(plan.to_lines(), plan.clone());
            self.plans.push(plan);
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
        self.consent.declined()
    }

    /// Starts a new model turn: one movement tool is allowed again.
    pub fn begin_turn(&mut self) {
        self.turn += 1;
        self.rules.begin_turn();
    }

    /// Calls tool `name` with the model's raw argument text, records the call and returns the
    /// outcome. Never panics; a malformed or refused call changes nothing.
    pub fn call(&mut self, name: &str, raw_arguments: &str) -> ToolOutcome {
        let parsed = parse_arguments(raw_arguments);
        let recorded_args = parsed
            .clone()
            .unwrap_or_else(|_| Value::String(raw_arguments.into()));
        let motions_before = self.cell.motions();
        let outcome = match parsed {
            _ if self.stop.is_raised() => ToolOutcome::refused(INTERRUPTED),
            Err(e) => ToolOutcome::refused(e),
            Ok(Value::Object(args)) => self.dispatch(name, args),
            Ok(_) => ToolOutcome::refused("the arguments must be a JSON object"),
        };
        tracing::debug!(tool = name, ok = outcome.ok, "{}", outcome.text);
        self.records.push(ToolCallRecord {
            turn: self.turn,
            name: name.to_string(),
            arguments: recorded_args,
            ok: outcome.ok,
            result: outcome.text.clone(),
            refused_by_rules: outcome.violation.is_some(),
            motions: self.cell.motions() - motions_before,
        });
        outcome
    }

    fn dispatch(&mut self, name: &str, args: Map<String, Value>) -> ToolOutcome {
        if self.records.len() >= self.budgets.max_tool_calls {
            return ToolOutcome::refused(format!(
                "the run's budget of {} tool calls is spent. Stop and report to the user what was done and what was not",
                self.budgets.max_tool_calls
            ));
        }
        let tool = match name.parse::<ToolName>() {
            Ok(tool) => tool,
            Err(unknown) => return ToolOutcome::refused(unknown.to_string()),
        };
        let step = self
            .rules
            .resolve_names(&Step::new(tool, Value::Object(args)));
        if let Err(violation) =
            rules::offered(tool, &self.tools).and_then(|()| self.rules.check(&step))
        {
            return ToolOutcome::broke(violation);
        }
        if tool.moves_robot()
            && let Err(refusal) = self
                .consent
                .admit(&step, &self.rules, self.confirmer.as_mut())
        {
            return ToolOutcome::refused(refusal);
        }
        let args = &step.arguments;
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
        match result {
            Ok((outcome, observed)) => {
                if tool.moves_robot() {
                    self.consent.done();
                }
                self.rules.observe(&step, &observed);
                self.rules.know(self.graph.graph().clone());
                self.tell_cell_the_bodies();
                outcome
            }
            Err(text) => {
                self.rules.failed(&step);
                ToolOutcome::refused(text)
            }
        }
    }

    fn pick(&mut self, args: &Map<String, Value>) -> Executed {
        let name = rules::args::name(ToolName::PickObject, args, "object_name")
            .map_err(|v| v.to_string())?;
        // The rules admitted the pick, so the node has fresh coordinates.
        let Some(base_from_object_m) = self.graph.graph().node(&name).and_then(|n| n.coordinates)
        else {
            return Err(format!(
                "'{name}' has no coordinates in the scene graph. Localise it first"
            ));
        };
        match self.cell.pick(&name, base_from_object_m) {
            Ok(report) => {
                let held = json!("in the gripper");
                let motion = CompletedMotion::PickObject {
                    object: name.clone(),
                    point_m: base_from_object_m,
                };
                // The motion and what it changed, in one journal line.
                self.graph
                    .batch(Origin::Execution, motion.to_cause(), |batch| {
                        batch.edit(&report.object, "position_in_cartesian_space", &held)?;
                        batch.set_coordinates(&report.object, None)
                    })
                    .map_err(|e| {
                        format!("picked '{name}', but the scene graph could not be updated: {e}")
                    })?;
                Ok((
                    ToolOutcome::ok(
                        format!(
                            "picked '{}': it is in the gripper now. Scene graph updated: its coordinates are cleared until it is placed and localised again. The camera is blocked until it is placed",
                            report.object
                        ),
                        Value::Null,
                    ),
                    Observed::AsAsked,
                ))
            }
            Err(e) => Err(format!("pick of '{name}' failed: {e}")),
        }
    }

    fn place(&mut self, args: &Map<String, Value>) -> Executed {
        let target = rules::args::name(ToolName::PlaceObject, args, "place_position_name")
            .map_err(|v| v.to_string())?;
        let held = self.cell.robot().held_object().unwrap_or_default();
        // The rules admitted the place, so the target has fresh coordinates.
        let Some(base_from_place_m) = self.graph.graph().node(&target).and_then(|n| n.coordinates)
        else {
            return Err(format!(
                "'{target}' has no coordinates in the scene graph. Get a point for it first"
            ));
        };
        let is_body = self
            .cell
            .planning_scene()
            .is_some_and(|scene| scene.obstacles.iter().any(|o| o.name == target));
        let onto = is_body.then(|| target.clone());
        let report = self
            .cell
            .place(base_from_place_m, onto.clone())
            .map_err(|e| format!("place of '{held}' on '{target}' failed: {e}"))?;
        let report = if self.cell.robot().observes_release() {
            report
        } else {
            as_intended(self.graph.graph(), report, &target, onto.is_some())
        };
        let motion = CompletedMotion::PlaceObject {
            target: target.clone(),
            point_m: base_from_place_m,
            onto,
        };
        // The motion and what it changed, in one journal line.
        let mut recorded = None;
        self.graph
            .batch(Origin::Execution, motion.to_cause(), |batch| {
                recorded = Some(record_release(batch, &report)?);
                Ok(())
            })
            .map_err(|e| {
                format!("'{held}' was released, but the scene graph could not be updated: {e}")
            })?;
        let Some((change, rests_on)) = recorded else {
            return Err(format!(
                "'{held}' was released, but the scene graph could not be updated"
            ));
        };
        // Where the point was blocked the place found room nearby: say how far.
        let [dx, dy] = [0, 1].map(|i| report.position[i] - base_from_place_m[i]);
        let moved = if !is_body && dx.hypot(dy) > MOVED_M {
            format!(
                " It rests {:.0} cm from the point, the nearest spot with room.",
                100.0 * dx.hypot(dy)
            )
        } else {
            String::new()
        };
        // Let go over a body, it may still roll or topple off it: then the place did not do
        // what was asked (the scene graph says where the object is).
        let outcome = if is_body && rests_on != target {
            ToolOutcome {
                ok: false,
                text: format!(
                    "'{held}' was let go over '{target}' but came to rest elsewhere. Scene graph updated: {change}. Localise it and place it again"
                ),
                value: Value::Null,
                violation: None,
            }
        } else {
            ToolOutcome::ok(
                format!("placed '{held}' at '{target}'.{moved} Scene graph updated: {change}"),
                Value::Null,
            )
        };
        Ok((outcome, Observed::CameToRest { on: rests_on }))
    }

    fn scan(&mut self, args: &Map<String, Value>) -> Executed {
        let names = args
            .get("targets_to_scan")
            .map(graspgraph_scene_graph::coerce::string_list)
            .and_then(Result::ok)
            .unwrap_or_default();
        let neighbours = scan_neighbours(self.graph.graph(), &self.rules, &names);
        let report = self
            .localiser
            .localise(
                &mut self.cell,
                self.vlm.as_mut(),
                &names,
                &neighbours,
                &self.perception,
            )
            .map_err(|e| format!("scan failed: {e}"))?;
        self.cell.observe(&report);
        for located in &report.located {
            self.graph
                .set_coordinates(Origin::Perception, &located.name, Some(located.position))
                .map_err(|e| {
                    format!(
                        "scan located '{}' but the scene graph refused it: {e}",
                        located.name
                    )
                })?;
        }
        let value = json!(
            report
                .located
                .iter()
                .map(|l| (l.name.clone(), json!(l.position)))
                .collect::<Map<_, _>>()
        );
        let observed = Observed::Located {
            targets: report.located.iter().map(|l| l.name.clone()).collect(),
        };
        Ok((
            ToolOutcome {
                ok: !report.located.is_empty(),
                text: report.summary(),
                value,
                violation: None,
            },
            observed,
        ))
    }

    fn point(&mut self, args: &Map<String, Value>) -> Executed {
        let prompt = text_argument(
            ToolName::GetASpecificCoordinatePointUsingVlm,
            args,
            "prompt_to_vlm",
        );
        let answer = scan::point(&mut self.cell, &mut self.vlm, &prompt, &self.perception)
            .map_err(|e| format!("point query failed: {e}"))?;
        let [x, y, z] = answer.position;
        Ok((
            ToolOutcome::ok(
                format!(
                    "[{x:.4}, {y:.4}, {z:.4}] (metres, base frame). Add or update a scene-graph node with these coordinates to use it as a place"
                ),
                json!([x, y, z]),
            ),
            Observed::AsAsked,
        ))
    }

    fn vqa(&mut self, args: &Map<String, Value>) -> Executed {
        let question = text_argument(ToolName::AskVqaVlm, args, "query_to_vlm");
        let answer = scan::vqa(&mut self.cell, &mut self.vlm, &question, &self.perception)
            .map_err(|e| format!("VQA failed: {e}"))?;
        Ok((
            ToolOutcome::ok(answer.clone(), Value::String(answer)),
            Observed::AsAsked,
        ))
    }

    fn apriltags(&mut self) -> Executed {
        let tags = apriltags::visible_apriltags(&mut self.cell)
            .map_err(|e| format!("AprilTag detection failed: {e}"))?;
        if tags.is_empty() {
            return Ok((
                ToolOutcome::ok("no AprilTag is visible", json!([])),
                Observed::AsAsked,
            ));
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
                .collect::<Map<_, _>>()
        );
        Ok((
            ToolOutcome::ok(
                format!(
                    "visible AprilTags (metres, base frame): {}. Write them into the scene graph (edit_scenegraph coordinates) to pick or place there",
                    lines.join("; ")
                ),
                value,
            ),
            Observed::AsAsked,
        ))
    }

    fn add_object(&mut self, args: &Map<String, Value>) -> Executed {
        let name = text_argument(ToolName::AddObjectToScenegraph, args, "object_name");
        self.graph
            .add_object(Origin::Tool, &Value::Object(args.clone()))
            .map_err(|e| e.to_string())?;
        Ok((
            ToolOutcome::ok(format!("added '{name}' to the scene graph"), Value::Null),
            Observed::AsAsked,
        ))
    }

    fn edit(&mut self, args: &Map<String, Value>) -> Executed {
        let node = text_argument(ToolName::EditScenegraph, args, "node_name");
        let attribute = text_argument(ToolName::EditScenegraph, args, "attribute_name");
        let value = args.get("value").cloned().unwrap_or(Value::Null);
        self.graph
            .edit(Origin::Tool, &node, &attribute, &value)
            .map_err(|e| e.to_string())?;
        Ok((
            ToolOutcome::ok(format!("set '{attribute}' of '{node}'"), Value::Null),
            Observed::AsAsked,
        ))
    }

    fn plan(&mut self, args: &Map<String, Value>) -> Executed {
        let request = text_argument(ToolName::PlanUsingAdvancedLlm, args, "request_from_user");
        // Nothing happened since the planner answered the same request (refused planner calls
        // change nothing): it would plan the same.
        let planner = ToolName::PlanUsingAdvancedLlm.as_str();
        let arguments = Value::Object(args.clone());
        if let Some(last) = self
            .records
            .iter()
            .rev()
            .find(|r| r.ok || r.name != planner)
            && last.ok
            && last.name == planner
            && last.arguments == arguments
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
        let planned = self
            .planner
            .plan(&request, &self.rules.plan_start(), &self.tools)?;
        self.consent
            .propose(planned.text.clone(), planned.plan.clone());
        self.plans.push(planned.plan);
        Ok((
            ToolOutcome::ok(planned.text, Value::Null),
            Observed::AsAsked,
        ))
    }
}

/// How far from a place point an object may come to rest before the result says so, metres.
const MOVED_M: f64 = 0.015;

/// A release as the place meant it, for a robot that cannot see what a body came to rest on:
/// inside the target when the graph calls it a container, on it when it is another body, else
/// on the table (a free spot).
fn as_intended(
    graph: &SceneGraph,
    report: ReleaseReport,
    target: &str,
    onto_body: bool,
) -> ReleaseReport {
    let container = graph.node(target).is_some_and(rules::is_container);
    let support = match (container, onto_body) {
        (true, _) => Support::Container(target.to_string()),
        (false, true) => Support::Body(target.to_string()),
        (false, false) => Support::Table,
    };
    ReleaseReport {
        support,
        inside: container.then(|| target.to_string()),
        ..report
    }
}

/// Writes where a released object came to rest into the scene graph (within the place's journal
/// batch); returns the change and the node it rests on or in.
fn record_release(
    batch: &mut Batch<'_>,
    report: &ReleaseReport,
) -> Result<(String, String), SceneGraphError> {
    let object = &report.object;
    let graph = batch.graph();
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
        batch.move_node(object, &parent)?;
    }
    let mut text = relation.clone();
    if report.toppled {
        text.push_str(" (it toppled where it was put)");
    }
    batch.edit(object, "position_in_cartesian_space", &json!(text))?;
    batch.set_coordinates(object, None)?;
    let change = format!(
        "{object}: {} -> {parent} ({text}); its coordinates are cleared until it is localised again",
        old_parent.unwrap_or_else(|| "?".into())
    );
    Ok((change, parent))
}

/// What a tool that ran returns: the answer and what the rules state should record, or what
/// went wrong (nothing recorded).
type Executed = Result<(ToolOutcome, Observed), String>;

/// A text argument the rules already checked is present and a string.
fn text_argument(tool: ToolName, args: &Map<String, Value>, argument: &'static str) -> String {
    rules::args::name(tool, args, argument).unwrap_or_default()
}

#[cfg(test)]
mod tests;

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
