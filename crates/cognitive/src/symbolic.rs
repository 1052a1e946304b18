//! The symbolic tool model: what each tool needs and what it changes, over the scene graph,
//! without a robot, a camera or numbers.
//!
//! A [`SymbolicState`] is a scene graph plus what the tools' rules depend on: the object in the
//! gripper, where every body physically rests, which nodes have up-to-date coordinates, which
//! objects were put at which point, and the result of every step so far (for `{{step_N}}`
//! placeholders). [`SymbolicState::apply`] checks one tool call's preconditions and, when they
//! hold, applies its effects; [`crate::verify()`] runs a whole plan.
//!
//! # Conventions
//! - **Bodies and knowledge.** Where each body physically rests is kept apart from the scene
//!   graph's `contains`: only pick and place move bodies, so an `edit_scenegraph` cannot "move" an
//!   object. Pick and place also update the graph's containment (as the interaction layer does
//!   after a real move); `add_object_to_scenegraph` and `edit_scenegraph` change the graph with
//!   the scene graph's own edit semantics. Names, affordances and coordinates are read from the
//!   graph; "covered" and "closed" from the bodies.
//! - **Fresh coordinates.** Coordinates in the initial graph are fresh. A scan makes its targets
//!   fresh; so does writing a point query's or an AprilTag reading's result (a `{{step_N}}`
//!   placeholder) or literal numbers into a node's coordinates. Picking an object makes its
//!   coordinates stale: it moves. A pick needs its object fresh, and a place needs its target
//!   fresh (a stack's top that was moved must be localised again before something goes on it).
//! - **Lids.** A lid is a node with the word `lid` in its name (`toolbox_lid`) or an affordance
//!   mentioning `lid`. A container is closed while a lid rests in or on it (the container's
//!   `contains` lists the lid); a lid lying on the table closes nothing. Whatever else is inside
//!   a closed container is hidden: it cannot be picked, scanned or placed onto, and nothing can be
//!   placed into the container.
//! - **Containers and supports.** A container is a node whose name or affordance has one of the
//!   words box, bowl, basket, bin, container, tray, crate, drawer, cup, jar, pot (or whose name
//!   ends in `box`, as `toolbox`); it holds any number of things. Any other support (a base, a
//!   block, a disc) carries one thing: placing onto a support that already carries something is
//!   refused, naming the top of its stack, which is where the object should go.
//! - **Points.** A location point is a node that marks a place rather than a body: not pickable,
//!   nothing resting on it, and either an affordance word location, point, spot or waypoint, or
//!   added by `add_object_to_scenegraph` during the plan (as a point query's spot usually is).
//!   Placing at a point puts the object on whatever the point lies on (the table), so the object
//!   becomes a child of the point's container, never of the point. Only one object may be put at
//!   a point. The table and the workspace have no coordinates: placing onto them is refused with
//!   the advice to get a point.
//! - **Camera.** `ask_vqa_vlm`, the scan, the point query and the AprilTag reading all take a
//!   photo with the wrist camera, so none may run while an object is held. AprilTags are seen on
//!   bodies with nothing on top and not inside a closed container.

use std::collections::{BTreeMap, BTreeSet};

use graspgraph_scene_graph::{DEFAULT_CONTAINER, Node, ROOT, SceneGraph, coerce};
use serde_json::{Map, Value, json};

use crate::plan::{Step, placeholder_spans, step_references};
use crate::tools::ToolName;
use crate::violation::Violation;

/// Where a node's current coordinates came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CoordinateSource {
    /// The initial scene graph.
    Given,
    /// A scan at this step.
    Scan {
        /// 1-based step.
        step: usize,
    },
    /// A point query at this step, written into the node.
    PointQuery {
        /// 1-based step of the point query.
        step: usize,
    },
    /// An AprilTag reading at this step, written into the node.
    AprilTags {
        /// 1-based step of the reading.
        step: usize,
    },
    /// Literal numbers written by add_object_to_scenegraph or edit_scenegraph at this step.
    Written {
        /// 1-based step of the edit.
        step: usize,
    },
}

/// Whether a node's coordinates can be trusted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Localisation {
    /// The node has no coordinates.
    Unknown,
    /// The coordinates are up to date.
    Fresh(CoordinateSource),
    /// The node moved after it was last localised.
    Stale {
        /// The step that moved it (0: before the plan).
        moved_at_step: usize,
    },
}

/// The result of a step, as far as the symbolic model knows it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StepValue {
    /// Nothing a later step can use (movements, edits, refused steps).
    Nothing,
    /// Text: a VQA answer or a plan.
    Text,
    /// A point `[x, y, z]` from a point query.
    Point,
    /// AprilTag positions; the nodes whose tags were visible then.
    TagPositions {
        /// Nodes whose tags the camera saw.
        visible: BTreeSet<String>,
    },
    /// A scan wrote coordinates of these nodes into the scene graph.
    Localised {
        /// The nodes localised.
        targets: Vec<String>,
    },
}

/// What a step did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Effects {
    /// The step's result, for later placeholders.
    pub value: StepValue,
    /// One line on what changed, e.g. "placed `orange` in `large_box`".
    pub summary: String,
}

/// The scene graph plus the state the tools' rules depend on.
#[derive(Debug, Clone)]
pub struct SymbolicState {
    graph: SceneGraph,
    hand: Option<String>,
    /// What each body rests on or in; the held object has no entry.
    resting_on: BTreeMap<String, String>,
    localisation: BTreeMap<String, Localisation>,
    /// Objects put at a location point, and the point.
    placed_at: BTreeMap<String, String>,
    /// Nodes added during the plan.
    added: BTreeSet<String>,
    /// Each step's tool and result; step N is `results[N - 1]`.
    results: Vec<(ToolName, StepValue)>,
}

/// Words that make a node a container (see the module's conventions).
const CONTAINER_WORDS: [&str; 11] = [
    "box",
    "bowl",
    "basket",
    "bin",
    "container",
    "tray",
    "crate",
    "drawer",
    "cup",
    "jar",
    "pot",
];
/// Affordance words that make a node a location point.
const LOCATION_WORDS: [&str; 4] = ["location", "point", "spot", "waypoint"];
/// Stand-in coordinates written into the graph for a value the symbolic model does not know.
const SYMBOLIC_POINT: [f64; 3] = [0.0, 0.0, 0.0];

fn words(text: &str) -> impl Iterator<Item = String> + '_ {
    text.split(|c: char| !c.is_ascii_alphanumeric())
        .filter(|word| !word.is_empty())
        .map(str::to_ascii_lowercase)
}

fn has_word(node: &Node, vocabulary: &[&str], in_name: bool) -> bool {
    let affordance = node.affordance.iter().flat_map(|a| words(a));
    let name = words(if in_name { &node.name } else { "" });
    affordance
        .chain(name)
        .any(|word| vocabulary.contains(&word.as_str()))
}

/// Whether the node is a lid (see the module's conventions).
pub fn is_lid(node: &Node) -> bool {
    has_word(node, &["lid"], true)
}

/// Whether the node is a container that holds any number of things.
pub fn is_container(node: &Node) -> bool {
    has_word(node, &CONTAINER_WORDS, true) || node.name.to_ascii_lowercase().ends_with("box")
}

/// Whether the node has the `pickable` affordance.
pub fn is_pickable(node: &Node) -> bool {
    node.affordance
        .iter()
        .any(|a| a.trim().eq_ignore_ascii_case("pickable"))
}

/// Whether the name is the table or the workspace, which have no coordinates of their own.
fn is_surface(name: &str) -> bool {
    name == DEFAULT_CONTAINER || name == ROOT
}

impl SymbolicState {
    /// The state at the start of a plan: bodies where the graph says, the gripper empty, nodes
    /// with coordinates fresh and the others unknown.
    pub fn new(graph: SceneGraph) -> Self {
        let resting_on = graph
            .names()
            .filter_map(|name| Some((name.to_owned(), graph.parent(name)?.to_owned())))
            .collect();
        let localisation = graph
            .nodes()
            .map(|node| {
                let state = match node.coordinates {
                    Some(_) => Localisation::Fresh(CoordinateSource::Given),
                    None => Localisation::Unknown,
                };
                (node.name.clone(), state)
            })
            .collect();
        Self {
            graph,
            hand: None,
            resting_on,
            localisation,
            placed_at: BTreeMap::new(),
            added: BTreeSet::new(),
            results: Vec::new(),
        }
    }

    /// The same state with these nodes' coordinates out of date, as after moves before the plan
    /// (for a re-plan in the middle of a task). Unknown names are ignored.
    pub fn with_stale<'a>(mut self, names: impl IntoIterator<Item = &'a str>) -> Self {
        for name in names {
            if let Some(localisation) = self.localisation.get_mut(name) {
                *localisation = Localisation::Stale { moved_at_step: 0 };
            }
        }
        self
    }

    /// The same state with `object` in the gripper (for a re-plan while holding it). An unknown
    /// name leaves the state as it is.
    pub fn with_holding(mut self, object: &str) -> Self {
        if self.graph.contains_node(object) {
            self.resting_on.remove(object);
            self.hand = Some(object.to_owned());
        }
        self
    }

    /// The scene graph as the tools have left it.
    pub fn graph(&self) -> &SceneGraph {
        &self.graph
    }

    /// The object in the gripper.
    pub fn holding(&self) -> Option<&str> {
        self.hand.as_deref()
    }

    /// Whether the node's coordinates are unknown, fresh or stale; `None` for unknown names.
    pub fn localisation(&self, name: &str) -> Option<Localisation> {
        self.localisation.get(name).copied()
    }

    /// The nodes whose coordinates are out of date, in document order.
    pub fn stale_nodes(&self) -> Vec<&str> {
        self.graph
            .names()
            .filter(|name| matches!(self.localisation(name), Some(Localisation::Stale { .. })))
            .collect()
    }

    /// What the body physically rests on or in; `None` for the held object, the root and
    /// unknown names.
    pub fn resting_on(&self, name: &str) -> Option<&str> {
        self.resting_on.get(name).map(String::as_str)
    }

    /// Whether `inner` physically rests (transitively) in or on `outer`.
    pub fn is_physically_inside(&self, inner: &str, outer: &str) -> bool {
        let mut current = inner;
        while let Some(parent) = self.resting_on(current) {
            if parent == outer {
                return true;
            }
            current = parent;
        }
        false
    }

    /// The lid closing `container`, if one rests in or on it (a lid lying on the table closes
    /// nothing).
    pub fn closing_lid(&self, container: &str) -> Option<&str> {
        if is_surface(container) {
            return None;
        }
        self.bodies_on(container)
            .into_iter()
            .find(|child| self.graph.node(child).is_some_and(is_lid))
    }

    /// The location point the object was put at (and has stayed at since).
    pub fn placed_at(&self, object: &str) -> Option<&str> {
        self.placed_at.get(object).map(String::as_str)
    }

    /// How many steps have been applied.
    pub fn steps_applied(&self) -> usize {
        self.results.len()
    }

    /// The tool and result of step `step` (1-based).
    pub fn result(&self, step: usize) -> Option<&(ToolName, StepValue)> {
        step.checked_sub(1)
            .and_then(|index| self.results.get(index))
    }

    /// Whether the node is a location point (see the module's conventions).
    pub fn is_location(&self, name: &str) -> bool {
        let Some(node) = self.graph.node(name) else {
            return false;
        };
        !is_pickable(node)
            && self.bodies_on(name).is_empty()
            && (has_word(node, &LOCATION_WORDS, false) || self.added.contains(name))
    }

    /// The bodies resting directly on or in `name`, in document order.
    pub fn bodies_on(&self, name: &str) -> Vec<&str> {
        self.graph
            .names()
            .filter(|child| self.resting_on(child) == Some(name))
            .collect()
    }

    /// The closed container hiding `name` and its lid, if any (the lid itself is not hidden).
    fn enclosing_closed(&self, name: &str) -> Option<(String, String)> {
        let mut current = name;
        while let Some(parent) = self.resting_on(current) {
            if let Some(lid) = self.closing_lid(parent)
                && lid != current
            {
                return Some((parent.to_owned(), lid.to_owned()));
            }
            current = parent;
        }
        None
    }

    /// The top of the stack on `name`.
    fn stack_top(&self, name: &str) -> String {
        let mut top = name;
        while let Some(next) = self.bodies_on(top).first().copied() {
            top = next;
        }
        top.to_owned()
    }

    /// Nodes whose AprilTag the camera would see now.
    fn tag_visible(&self) -> BTreeSet<String> {
        self.graph
            .names()
            .filter(|name| {
                !is_surface(name)
                    && self.hand.as_deref() != Some(*name)
                    && self.bodies_on(name).is_empty()
                    && self.enclosing_closed(name).is_none()
                    && !self.is_location(name)
            })
            .map(str::to_owned)
            .collect()
    }

    fn current_step(&self) -> usize {
        self.results.len() + 1
    }

    /// Checks one tool call's preconditions and, when all hold, applies its effects. A refused
    /// call leaves the state unchanged.
    ///
    /// # Errors
    /// The first [`Violation`] found.
    pub fn apply(&mut self, step: &Step) -> Result<Effects, Violation> {
        let mut next = self.clone();
        let mut found = Vec::new();
        let effects = next.run(step, &mut found);
        match found.into_iter().next() {
            Some(violation) => Err(violation),
            None => {
                *self = next;
                Ok(effects)
            }
        }
    }

    /// Runs one step, collecting every violation in `found`, and applies its effects as if it
    /// had worked wherever they are defined (so that later steps are judged on the intended
    /// state rather than on a cascade of follow-on errors). The step always gets a result slot.
    pub(crate) fn run(&mut self, step: &Step, found: &mut Vec<Violation>) -> Effects {
        let at_step = self.current_step();
        for (key, value) in &step.arguments {
            let accepted = step.tool.parameters().contains(&key.as_str())
                || (step.tool == ToolName::AddObjectToScenegraph && key == "container");
            if !accepted {
                found.push(Violation::UnexpectedArgument {
                    tool: step.tool,
                    argument: key.clone(),
                });
            }
            for referenced in step_references(value) {
                if referenced == 0 || referenced >= at_step {
                    found.push(Violation::PlaceholderNotEarlier {
                        referenced,
                        at_step,
                    });
                }
            }
        }
        let effects = match self.run_tool(step, at_step, found) {
            Ok(effects) => effects,
            Err(violation) => {
                found.push(violation);
                Effects {
                    value: StepValue::Nothing,
                    summary: "refused".to_owned(),
                }
            }
        };
        self.results.push((step.tool, effects.value.clone()));
        effects
    }

    fn run_tool(
        &mut self,
        step: &Step,
        at_step: usize,
        found: &mut Vec<Violation>,
    ) -> Result<Effects, Violation> {
        let tool = step.tool;
        let args = &step.arguments;
        if tool.uses_camera()
            && let Some(holding) = &self.hand
        {
            found.push(Violation::CameraWhileHolding {
                tool,
                holding: holding.clone(),
            });
        }
        match tool {
            ToolName::PickObject => self.pick(args, at_step, found),
            ToolName::PlaceObject => self.place(args, at_step, found),
            ToolName::AskVqaVlm => {
                text_argument(tool, args, "query_to_vlm", found);
                Ok(effects(StepValue::Text, "an answer from the VLM"))
            }
            ToolName::ScanAndUpdateCoordinatesInSceneGraph => self.scan(args, at_step, found),
            ToolName::GetASpecificCoordinatePointUsingVlm => {
                text_argument(tool, args, "prompt_to_vlm", found);
                Ok(effects(StepValue::Point, "a point [x, y, z] from the VLM"))
            }
            ToolName::GetCurrentPositionOfVisibleApriltags => {
                let visible = self.tag_visible();
                let summary = format!(
                    "positions of the visible tags: {}",
                    visible.iter().cloned().collect::<Vec<_>>().join(", ")
                );
                Ok(effects(StepValue::TagPositions { visible }, summary))
            }
            ToolName::AddObjectToScenegraph => self.add_object(args, at_step),
            ToolName::EditScenegraph => self.edit(args, at_step),
            ToolName::PlanUsingAdvancedLlm => {
                text_argument(tool, args, "request_from_user", found);
                Ok(effects(StepValue::Text, "a plan"))
            }
        }
    }

    fn require_node(&self, name: &str) -> Result<&Node, Violation> {
        self.graph.node(name).ok_or_else(|| Violation::UnknownNode {
            name: name.to_owned(),
            closest: self
                .graph
                .closest_names(name, 3)
                .into_iter()
                .map(str::to_owned)
                .collect(),
        })
    }

    fn freshness(&self, name: &str, tool: ToolName) -> Option<Violation> {
        match self.localisation(name) {
            Some(Localisation::Fresh(_)) => None,
            Some(Localisation::Stale { moved_at_step }) => Some(Violation::StaleCoordinates {
                node: name.to_owned(),
                moved_at_step,
                tool,
            }),
            _ => Some(Violation::NotLocalised {
                node: name.to_owned(),
                tool,
            }),
        }
    }

    fn pick(
        &mut self,
        args: &Map<String, Value>,
        at_step: usize,
        found: &mut Vec<Violation>,
    ) -> Result<Effects, Violation> {
        let tool = ToolName::PickObject;
        let name = name_argument(tool, args, "object_name")?;
        let node = self.require_node(&name)?;
        if let Some(holding) = &self.hand {
            return Err(Violation::HandFull {
                holding: holding.clone(),
            });
        }
        if !is_pickable(node) {
            found.push(Violation::NotPickable {
                node: name.clone(),
                affordance: node.affordance.clone(),
            });
        }
        let on_top: Vec<String> = self
            .bodies_on(&name)
            .into_iter()
            .map(str::to_owned)
            .collect();
        if !on_top.is_empty() {
            found.push(Violation::Covered {
                node: name.clone(),
                on_top,
            });
        }
        if let Some((container, lid)) = self.enclosing_closed(&name) {
            found.push(Violation::InsideClosedContainer {
                node: name.clone(),
                container,
                lid,
            });
        }
        found.extend(self.freshness(&name, tool));
        self.resting_on.remove(&name);
        self.placed_at.remove(&name);
        self.localisation.insert(
            name.clone(),
            Localisation::Stale {
                moved_at_step: at_step,
            },
        );
        let summary = format!("picked `{name}`");
        self.hand = Some(name);
        Ok(effects(StepValue::Nothing, summary))
    }

    fn place(
        &mut self,
        args: &Map<String, Value>,
        at_step: usize,
        found: &mut Vec<Violation>,
    ) -> Result<Effects, Violation> {
        let tool = ToolName::PlaceObject;
        let target = name_argument(tool, args, "place_position_name")?;
        self.require_node(&target)?;
        let Some(held) = self.hand.clone() else {
            return Err(Violation::HandEmpty);
        };
        if target == held {
            return Err(Violation::PlaceOntoHeld { node: target });
        }
        let location = self.is_location(&target);
        let rests_on = if is_surface(&target) {
            found.push(Violation::NeedsPoint {
                node: target.clone(),
            });
            target.clone()
        } else if location {
            if let Some((by, _)) = self.placed_at.iter().find(|(_, point)| **point == target) {
                found.push(Violation::PointOccupied {
                    point: target.clone(),
                    by: by.clone(),
                });
            }
            self.resting_on(&target)
                .unwrap_or(DEFAULT_CONTAINER)
                .to_owned()
        } else {
            target.clone()
        };
        if !is_surface(&target) {
            if let Some(lid) = self.closing_lid(&target) {
                found.push(Violation::ContainerClosed {
                    container: target.clone(),
                    lid: lid.to_owned(),
                });
            }
            if let Some((container, lid)) = self.enclosing_closed(&target) {
                found.push(Violation::InsideClosedContainer {
                    node: target.clone(),
                    container,
                    lid,
                });
            }
            let is_container = self.graph.node(&target).is_some_and(is_container);
            if !location && !is_container && !self.bodies_on(&target).is_empty() {
                found.push(Violation::SupportOccupied {
                    support: target.clone(),
                    top: self.stack_top(&target),
                });
            }
            found.extend(self.freshness(&target, tool));
        }
        self.hand = None;
        self.resting_on.insert(held.clone(), rests_on.clone());
        self.localisation.insert(
            held.clone(),
            Localisation::Stale {
                moved_at_step: at_step,
            },
        );
        if location {
            self.placed_at.insert(held.clone(), target.clone());
        }
        // Mirrors the interaction layer, which records a completed place in the graph.
        if self.graph.contains_node(&rests_on)
            && let Err(error) = self.graph.move_node(&held, &rests_on)
        {
            found.push(Violation::EditRejected {
                tool,
                message: error.to_string(),
            });
        }
        let summary = if location {
            format!("placed `{held}` at `{target}` on `{rests_on}`")
        } else {
            format!("placed `{held}` on/in `{target}`")
        };
        Ok(effects(StepValue::Nothing, summary))
    }

    fn scan(
        &mut self,
        args: &Map<String, Value>,
        at_step: usize,
        found: &mut Vec<Violation>,
    ) -> Result<Effects, Violation> {
        let tool = ToolName::ScanAndUpdateCoordinatesInSceneGraph;
        let value = args
            .get("targets_to_scan")
            .ok_or(Violation::MissingArgument {
                tool,
                argument: "targets_to_scan",
            })?;
        let bad = || Violation::BadArgument {
            tool,
            argument: "targets_to_scan",
            expected: "a non-empty list of node names",
            got: value.to_string(),
        };
        let targets = coerce::string_list(value).map_err(|_| bad())?;
        if targets.is_empty() {
            return Err(bad());
        }
        let mut localised = Vec::new();
        for target in targets {
            if !placeholder_spans(&target).is_empty() {
                found.push(Violation::PlaceholderAsName {
                    tool,
                    argument: "targets_to_scan",
                    value: target,
                });
                continue;
            }
            if let Err(violation) = self.require_node(&target) {
                found.push(violation);
                continue;
            }
            let refusal = if is_surface(&target) {
                Some(
                    "it is not a distinct object; to place something on it, get a point with get_a_specific_coordinate_point_using_vlm",
                )
            } else if self.is_location(&target) {
                Some(
                    "it is a point, not an object; points come from get_a_specific_coordinate_point_using_vlm",
                )
            } else if self.hand.as_deref() == Some(target.as_str()) {
                Some("it is in the gripper")
            } else {
                None
            };
            if let Some(reason) = refusal {
                found.push(Violation::NotScannable {
                    node: target,
                    reason,
                });
                continue;
            }
            if let Some((container, lid)) = self.enclosing_closed(&target) {
                found.push(Violation::HiddenFromCamera {
                    node: target,
                    container,
                    lid,
                });
                continue;
            }
            self.localisation.insert(
                target.clone(),
                Localisation::Fresh(CoordinateSource::Scan { step: at_step }),
            );
            localised.push(target);
        }
        let summary = format!("localised {}", localised.join(", "));
        Ok(effects(
            StepValue::Localised { targets: localised },
            summary,
        ))
    }

    fn add_object(
        &mut self,
        args: &Map<String, Value>,
        at_step: usize,
    ) -> Result<Effects, Violation> {
        let tool = ToolName::AddObjectToScenegraph;
        let name = name_argument(tool, args, "object_name")?;
        let mut resolved = symbolic_arguments(args, self);
        // Unexpected arguments were reported by `run`; the graph gets the ones it takes.
        resolved
            .retain(|key, _| graspgraph_scene_graph::ADD_OBJECT_ARGUMENTS.contains(&key.as_str()));
        let localisation = match args.get("coordinates") {
            Some(value) => {
                let (graph_value, localisation) =
                    self.coordinate_update(tool, value, &name, false, at_step)?;
                resolved.insert("coordinates".to_owned(), graph_value);
                localisation
            }
            None => Localisation::Unknown,
        };
        self.graph
            .add_object(&Value::Object(resolved))
            .map_err(|error| Violation::EditRejected {
                tool,
                message: error.to_string(),
            })?;
        if let Some(parent) = self.graph.parent(&name) {
            self.resting_on.insert(name.clone(), parent.to_owned());
        }
        self.localisation.insert(name.clone(), localisation);
        let summary = format!("added node `{name}`");
        self.added.insert(name);
        Ok(effects(StepValue::Nothing, summary))
    }

    fn edit(&mut self, args: &Map<String, Value>, at_step: usize) -> Result<Effects, Violation> {
        let tool = ToolName::EditScenegraph;
        let name = name_argument(tool, args, "node_name")?;
        self.require_node(&name)?;
        let attribute = match args.get("attribute_name") {
            Some(Value::String(attribute)) => attribute.trim().to_owned(),
            Some(other) => {
                return Err(Violation::BadArgument {
                    tool,
                    argument: "attribute_name",
                    expected: "the attribute's name as a string",
                    got: other.to_string(),
                });
            }
            None => {
                return Err(Violation::MissingArgument {
                    tool,
                    argument: "attribute_name",
                });
            }
        };
        let value = args.get("value").ok_or(Violation::MissingArgument {
            tool,
            argument: "value",
        })?;
        let coordinates = attribute.eq_ignore_ascii_case("coordinates");
        let (graph_value, localisation) = if coordinates {
            let (graph_value, localisation) =
                self.coordinate_update(tool, value, &name, true, at_step)?;
            (graph_value, Some(localisation))
        } else {
            (symbolic_value(value, self), None)
        };
        self.graph
            .edit(&name, &attribute, &graph_value)
            .map_err(|error| Violation::EditRejected {
                tool,
                message: error.to_string(),
            })?;
        if let Some(localisation) = localisation {
            self.localisation.insert(name.clone(), localisation);
        }
        Ok(effects(
            StepValue::Nothing,
            format!("set `{attribute}` of `{name}`"),
        ))
    }

    /// What writing `value` into the coordinates of `node` means: the value the graph gets and
    /// the node's localisation after. `existing` is whether the node was there before the step
    /// (an AprilTag reading cannot have seen a node that did not exist).
    fn coordinate_update(
        &self,
        tool: ToolName,
        value: &Value,
        node: &str,
        existing: bool,
        at_step: usize,
    ) -> Result<(Value, Localisation), Violation> {
        let stand_in = json!(SYMBOLIC_POINT);
        if let Some(&referenced) = step_references(value).first() {
            // A reference to this or a later step was already reported by `run`.
            let Some((source_tool, result)) =
                self.result(referenced).filter(|_| referenced < at_step)
            else {
                return Ok((stand_in, Localisation::Unknown));
            };
            let source = match result {
                StepValue::Point => CoordinateSource::PointQuery { step: referenced },
                StepValue::TagPositions { visible } => {
                    if existing && !visible.contains(node) {
                        return Err(Violation::NotVisibleToTags {
                            node: node.to_owned(),
                            referenced,
                        });
                    }
                    CoordinateSource::AprilTags { step: referenced }
                }
                _ => {
                    return Err(Violation::PlaceholderNotAPoint {
                        referenced,
                        tool: *source_tool,
                    });
                }
            };
            return Ok((stand_in, Localisation::Fresh(source)));
        }
        match coerce::coordinates(value) {
            Ok(Some(_)) => Ok((
                value.clone(),
                Localisation::Fresh(CoordinateSource::Written { step: at_step }),
            )),
            Ok(None) => Ok((value.clone(), Localisation::Unknown)),
            Err(expected) => Err(Violation::BadArgument {
                tool,
                argument: if tool == ToolName::EditScenegraph {
                    "value"
                } else {
                    "coordinates"
                },
                expected,
                got: value.to_string(),
            }),
        }
    }
}

fn effects(value: StepValue, summary: impl Into<String>) -> Effects {
    Effects {
        value,
        summary: summary.into(),
    }
}

/// A node-name argument: present, a string, and written out rather than a placeholder.
fn name_argument(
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
fn text_argument(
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
fn symbolic_value(value: &Value, state: &SymbolicState) -> Value {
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

fn symbolic_arguments(args: &Map<String, Value>, state: &SymbolicState) -> Map<String, Value> {
    args.iter()
        .map(|(k, v)| (k.clone(), symbolic_value(v, state)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::*;

    /// Applies every step, panicking with the step and violation when one is refused.
    fn run_all(state: &mut SymbolicState, steps: &[Step]) {
        for (index, step) in steps.iter().enumerate() {
            if let Err(violation) = state.apply(step) {
                panic!("step {} ({}) refused: {violation}", index + 1, step.tool);
            }
        }
    }

    #[test]
    fn pick_needs_a_known_name_and_suggests_the_closest() {
        let mut state = exp3a();
        let violation = state.apply(&pick("oragne")).expect_err("no such node");
        match violation {
            Violation::UnknownNode { name, closest } => {
                assert_eq!(name, "oragne");
                assert_eq!(closest.first().map(String::as_str), Some("orange"));
            }
            other => panic!("expected UnknownNode, got {other:?}"),
        }
        assert!(
            state
                .apply(&pick("oragne"))
                .expect_err("still refused")
                .to_string()
                .contains("did you mean `orange`")
        );
    }

    #[test]
    fn pick_needs_coordinates_then_holds_and_a_refused_call_changes_nothing() {
        let mut state = exp3a();
        assert!(matches!(
            state.apply(&pick("orange")),
            Err(Violation::NotLocalised { ref node, tool: ToolName::PickObject }) if node == "orange"
        ));
        assert_eq!(state.steps_applied(), 0);
        assert_eq!(state.resting_on("orange"), Some("table"));
        run_all(&mut state, &[scan(&["orange", "apple"]), pick("orange")]);
        assert_eq!(state.holding(), Some("orange"));
        assert_eq!(state.resting_on("orange"), None);
        assert_eq!(
            state.localisation("apple"),
            Some(Localisation::Fresh(CoordinateSource::Scan { step: 1 }))
        );
        assert_eq!(
            state.apply(&pick("apple")),
            Err(Violation::HandFull {
                holding: "orange".into()
            })
        );
    }

    #[test]
    fn pick_refuses_what_is_not_pickable() {
        let mut state = hanoi();
        let violation = state.apply(&pick("base_2")).expect_err("bases are fixed");
        assert_eq!(
            violation,
            Violation::NotPickable {
                node: "base_2".into(),
                affordance: vec!["fixed in space".into(), "placeable".into()],
            }
        );
    }

    #[test]
    fn pick_refuses_an_object_with_something_on_it() {
        let mut state = hanoi();
        assert_eq!(
            state.apply(&pick("disc_2")),
            Err(Violation::Covered {
                node: "disc_2".into(),
                on_top: vec!["disc_1".into()],
            })
        );
        run_all(
            &mut state,
            &[pick("disc_1"), place("base_3"), pick("disc_2")],
        );
        assert_eq!(state.holding(), Some("disc_2"));
    }

    #[test]
    fn a_lid_closes_its_box_and_hides_what_is_inside() {
        let mut state = closed_toolbox();
        assert_eq!(state.closing_lid("toolbox"), Some("toolbox_lid"));
        assert_eq!(state.closing_lid("food_items_box"), None);
        let hidden = Violation::InsideClosedContainer {
            node: "lemon".into(),
            container: "toolbox".into(),
            lid: "toolbox_lid".into(),
        };
        assert_eq!(state.apply(&pick("lemon")), Err(hidden));
        assert_eq!(
            state.apply(&scan(&["lemon", "wrench"])),
            Err(Violation::HiddenFromCamera {
                node: "lemon".into(),
                container: "toolbox".into(),
                lid: "toolbox_lid".into(),
            })
        );
        // Open it: localise the lid by a point query, put the lid at a free spot.
        run_all(
            &mut state,
            &[
                point("the knob of the grey lid"),
                edit("toolbox_lid", "coordinates", json!("{{step_1}}")),
                point("a free spot on the table for a lid"),
                add_point("lid_spot", json!("{{step_3}}")),
                scan(&["wrench"]),
                pick("wrench"),
            ],
        );
        // Nothing goes into a closed box.
        assert_eq!(
            state.apply(&place("toolbox")),
            Err(Violation::ContainerClosed {
                container: "toolbox".into(),
                lid: "toolbox_lid".into(),
            })
        );
        run_all(
            &mut state,
            &[
                place("food_items_box"),
                pick("toolbox_lid"),
                place("lid_spot"),
            ],
        );
        assert_eq!(state.closing_lid("toolbox"), None);
        assert_eq!(state.resting_on("toolbox_lid"), Some("table"));
        assert_eq!(state.graph().parent("toolbox_lid"), Some("table"));
        assert_eq!(state.placed_at("toolbox_lid"), Some("lid_spot"));
        run_all(
            &mut state,
            &[scan(&["lemon"]), pick("lemon"), place("food_items_box")],
        );
        assert!(state.is_physically_inside("lemon", "food_items_box"));
    }

    #[test]
    fn place_needs_an_object_in_hand_and_a_point_on_the_table() {
        let mut state = exp3a();
        assert_eq!(state.apply(&place("large_box")), Err(Violation::HandEmpty));
        run_all(&mut state, &[scan(&["orange"]), pick("orange")]);
        assert_eq!(
            state.apply(&place("table")),
            Err(Violation::NeedsPoint {
                node: "table".into()
            })
        );
        assert_eq!(
            state.apply(&place("orange")),
            Err(Violation::PlaceOntoHeld {
                node: "orange".into()
            })
        );
        run_all(&mut state, &[place("large_box")]);
        assert_eq!(state.resting_on("orange"), Some("large_box"));
        assert_eq!(state.graph().parent("orange"), Some("large_box"));
        assert_eq!(state.holding(), None);
    }

    #[test]
    fn place_onto_a_support_that_carries_something_names_the_top() {
        let mut state = hanoi();
        run_all(
            &mut state,
            &[pick("disc_1"), place("base_3"), pick("disc_2")],
        );
        // base_1 still carries disc_3: the disc must go onto disc_3, not base_1.
        assert_eq!(
            state.apply(&place("base_1")),
            Err(Violation::SupportOccupied {
                support: "base_1".into(),
                top: "disc_3".into(),
            })
        );
        run_all(&mut state, &[place("disc_3")]);
        assert_eq!(state.resting_on("disc_2"), Some("disc_3"));
    }

    #[test]
    fn a_moved_object_is_stale_as_a_pick_and_as_a_place_target() {
        let mut state = hanoi();
        run_all(&mut state, &[pick("disc_1"), place("base_3")]);
        assert_eq!(
            state.localisation("disc_1"),
            Some(Localisation::Stale { moved_at_step: 2 })
        );
        assert_eq!(
            state.apply(&pick("disc_1")),
            Err(Violation::StaleCoordinates {
                node: "disc_1".into(),
                moved_at_step: 2,
                tool: ToolName::PickObject,
            })
        );
        run_all(
            &mut state,
            &[pick("disc_2"), place("base_2"), pick("disc_3")],
        );
        // base_3 did not move, but disc_2 did: placing onto it needs it localised again.
        assert_eq!(
            state.apply(&place("disc_2")),
            Err(Violation::StaleCoordinates {
                node: "disc_2".into(),
                moved_at_step: 4,
                tool: ToolName::PlaceObject,
            })
        );
    }

    #[test]
    fn apriltag_readings_refresh_only_visible_nodes() {
        let mut state = hanoi();
        run_all(&mut state, &[pick("disc_1"), place("base_3"), tags()]);
        match state.result(3) {
            Some((_, StepValue::TagPositions { visible })) => {
                assert!(visible.contains("disc_1") && visible.contains("disc_2"));
                assert!(visible.contains("base_2"));
                assert!(!visible.contains("disc_3") && !visible.contains("base_1"));
            }
            other => panic!("expected tag positions, got {other:?}"),
        }
        run_all(
            &mut state,
            &[edit("disc_1", "coordinates", json!("{{step_3.tag_3}}"))],
        );
        assert_eq!(
            state.localisation("disc_1"),
            Some(Localisation::Fresh(CoordinateSource::AprilTags { step: 3 }))
        );
        assert_eq!(
            state.apply(&edit("base_3", "coordinates", json!("{{step_3}}"))),
            Err(Violation::NotVisibleToTags {
                node: "base_3".into(),
                referenced: 3
            })
        );
    }

    #[test]
    fn no_camera_between_pick_and_place() {
        let mut state = hanoi();
        run_all(&mut state, &[pick("disc_1")]);
        for camera in [tags(), point("a free spot"), vqa("what is there?")] {
            let tool = camera.tool;
            assert_eq!(
                state.apply(&camera),
                Err(Violation::CameraWhileHolding {
                    tool,
                    holding: "disc_1".into()
                })
            );
        }
        // Scene-graph edits are not camera tools.
        run_all(
            &mut state,
            &[edit("disc_1", "things_to_know", json!("held"))],
        );
    }

    #[test]
    fn placeholders_must_name_an_earlier_step_with_a_point() {
        let mut state = exp3a();
        run_all(&mut state, &[vqa("is there a lemon?")]);
        assert_eq!(
            state.apply(&add_point("spot", json!("{{step_1}}"))),
            Err(Violation::PlaceholderNotAPoint {
                referenced: 1,
                tool: ToolName::AskVqaVlm
            })
        );
        assert_eq!(
            state.apply(&add_point("spot", json!("{{step_2}}"))),
            Err(Violation::PlaceholderNotEarlier {
                referenced: 2,
                at_step: 2
            })
        );
        assert!(matches!(
            state.apply(&pick("{{step_1}}")),
            Err(Violation::PlaceholderAsName {
                argument: "object_name",
                ..
            })
        ));
        // Text may mention any earlier result.
        run_all(
            &mut state,
            &[edit(
                "lemon",
                "things_to_know",
                json!("VLM said: {{step_1}}"),
            )],
        );
        let lemon = state.graph().node("lemon").expect("lemon is a node");
        assert_eq!(
            lemon.things_to_know,
            "VLM said: <result of step 1 (ask_vqa_vlm)>"
        );
        // Literal coordinates written by the planner count as localised.
        run_all(
            &mut state,
            &[edit("lemon", "coordinates", json!([0.1, -0.6, 0.03]))],
        );
        assert_eq!(
            state.localisation("lemon"),
            Some(Localisation::Fresh(CoordinateSource::Written { step: 3 }))
        );
    }

    #[test]
    fn points_hold_one_object_each_on_the_table() {
        let mut state = exp3a();
        run_all(
            &mut state,
            &[
                scan(&["orange", "apple"]),
                point("a free spot left of the small box"),
                add_point("spot", json!("{{step_2}}")),
                pick("orange"),
                place("spot"),
                pick("apple"),
            ],
        );
        assert!(state.is_location("spot"));
        assert_eq!(state.resting_on("orange"), Some("table"));
        assert_eq!(state.placed_at("orange"), Some("spot"));
        assert_eq!(
            state.apply(&place("spot")),
            Err(Violation::PointOccupied {
                point: "spot".into(),
                by: "orange".into()
            })
        );
    }

    #[test]
    fn arguments_are_checked() {
        let mut state = exp3a();
        assert_eq!(
            state.apply(&Step::new(ToolName::PickObject, json!({}))),
            Err(Violation::MissingArgument {
                tool: ToolName::PickObject,
                argument: "object_name"
            })
        );
        assert_eq!(
            state.apply(&Step::new(
                ToolName::AskVqaVlm,
                json!({"query_to_vlm": "what?", "image": 1})
            )),
            Err(Violation::UnexpectedArgument {
                tool: ToolName::AskVqaVlm,
                argument: "image".into()
            })
        );
        assert!(matches!(
            state.apply(&Step::new(
                ToolName::PlaceObject,
                json!({"place_position_name": 3})
            )),
            Err(Violation::BadArgument {
                argument: "place_position_name",
                ..
            })
        ));
        assert!(matches!(
            state.apply(&Step::new(
                ToolName::ScanAndUpdateCoordinatesInSceneGraph,
                json!({"targets_to_scan": []})
            )),
            Err(Violation::BadArgument {
                argument: "targets_to_scan",
                ..
            })
        ));
        assert!(matches!(
            state.apply(&edit("lemon", "coordinates", json!("somewhere"))),
            Err(Violation::BadArgument {
                argument: "value",
                ..
            })
        ));
    }

    #[test]
    fn scene_graph_edits_use_its_semantics_and_its_refusals() {
        let mut state = exp3a();
        assert!(matches!(
            state.apply(&edit("lemon", "colour", json!("yellow"))),
            Err(Violation::EditRejected { tool: ToolName::EditScenegraph, ref message }) if message.contains("colour")
        ));
        assert!(matches!(
            state.apply(&add_point("apple", json!([]))),
            Err(Violation::EditRejected {
                tool: ToolName::AddObjectToScenegraph,
                ..
            })
        ));
        // Knowledge edits do not move bodies.
        run_all(
            &mut state,
            &[edit("large_box", "contains", json!(["lemon"]))],
        );
        assert_eq!(state.graph().parent("lemon"), Some("large_box"));
        assert_eq!(state.resting_on("lemon"), Some("table"));
    }

    #[test]
    fn scans_refuse_what_is_no_object() {
        let mut state = exp3a();
        run_all(
            &mut state,
            &[point("a free spot"), add_point("spot", json!("{{step_1}}"))],
        );
        assert!(matches!(
            state.apply(&scan(&["table"])),
            Err(Violation::NotScannable { ref node, .. }) if node == "table"
        ));
        assert!(matches!(
            state.apply(&scan(&["spot"])),
            Err(Violation::NotScannable { ref node, .. }) if node == "spot"
        ));
    }
}
