//! The rules state, the node classes, and one step checked and applied.

use std::collections::{BTreeMap, BTreeSet};

use graspgraph_scene_graph::{DEFAULT_CONTAINER, Node, ROOT, SceneGraph};
use graspgraph_types::{ToolName, ToolSet};

use crate::plan::{Step, step_references};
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
    pub(super) graph: SceneGraph,
    pub(super) hand: Option<String>,
    /// What each body rests on or in; the held object has no entry.
    pub(super) resting_on: BTreeMap<String, String>,
    pub(super) localisation: BTreeMap<String, Localisation>,
    /// Objects put at a location point, and the point.
    pub(super) placed_at: BTreeMap<String, String>,
    /// Nodes added during the plan.
    pub(super) added: BTreeSet<String>,
    /// Each step's tool and result; step N is `results[N - 1]`.
    pub(super) results: Vec<(ToolName, StepValue)>,
    /// Whether this is the toolbox's state of a real run, whose calls carry values rather than
    /// placeholders.
    pub(super) live: bool,
    /// Whether a pick or place was already called in this model turn.
    pub(super) moved_this_turn: bool,
}

/// What the robot and the camera reported of a step that ran; the verifier and the planner
/// predict [`Observed::AsAsked`].
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum Observed {
    /// The step did what it was asked.
    #[default]
    AsAsked,
    /// A place: the released object came to rest on or in this node (the table's name when it
    /// lies on the table).
    CameToRest {
        /// The node under or around it.
        on: String,
    },
    /// A scan: these targets were located; the others were not seen and keep what they had.
    Located {
        /// The located targets' node names.
        targets: Vec<String>,
    },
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
pub(super) const LOCATION_WORDS: [&str; 4] = ["location", "point", "spot", "waypoint"];
/// Stand-in coordinates written into the graph for a value the symbolic model does not know.
pub(super) const SYMBOLIC_POINT: [f64; 3] = [0.0, 0.0, 0.0];

fn words(text: &str) -> impl Iterator<Item = String> + '_ {
    text.split(|c: char| !c.is_ascii_alphanumeric())
        .filter(|word| !word.is_empty())
        .map(str::to_ascii_lowercase)
}

pub(super) fn has_word(node: &Node, vocabulary: &[&str], in_name: bool) -> bool {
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
pub(super) fn is_surface(name: &str) -> bool {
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
            live: false,
            moved_this_turn: false,
        }
    }

    /// The state of a real run (the interaction layer's toolbox): as [`SymbolicState::new`], but
    /// its calls must carry values, never `{{step_N}}` placeholders.
    pub fn live(graph: SceneGraph) -> Self {
        Self {
            live: true,
            ..Self::new(graph)
        }
    }

    /// The same state knowing the scene graph as it now is (a live run writes perception's
    /// coordinates and the robot's reports into the graph it journals). Where bodies rest and
    /// whose coordinates are fresh stay as the steps left them.
    pub fn know(&mut self, graph: SceneGraph) {
        self.graph = graph;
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

    /// The state a new plan starts from, predicted rather than live: the bodies, the hand, what
    /// is localised or out of date and the points added so far, with no step results (the new
    /// plan's placeholders count its own steps) and a new turn.
    pub fn plan_start(&self) -> SymbolicState {
        SymbolicState {
            results: Vec::new(),
            live: false,
            moved_this_turn: false,
            ..self.clone()
        }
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
    pub(super) fn enclosing_closed(&self, name: &str) -> Option<(String, String)> {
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
    pub(super) fn stack_top(&self, name: &str) -> String {
        let mut top = name;
        while let Some(next) = self.bodies_on(top).first().copied() {
            top = next;
        }
        top.to_owned()
    }

    pub(super) fn current_step(&self) -> usize {
        self.results.len() + 1
    }

    /// Starts a new model turn: one pick or place may be called again.
    pub fn begin_turn(&mut self) {
        self.moved_this_turn = false;
    }

    /// Whether `step` may run now, in the current turn; the first [`Violation`] if not. Changes
    /// nothing.
    ///
    /// # Errors
    /// The first [`Violation`] found.
    pub fn check(&self, step: &Step) -> Result<(), Violation> {
        let mut found = Vec::new();
        self.clone().run(step, &Observed::AsAsked, &mut found);
        found.into_iter().next().map_or(Ok(()), Err)
    }

    /// Records what is true after `step` ran and the robot and camera reported `observed`
    /// (the call passed [`SymbolicState::check`] before it ran).
    pub fn observe(&mut self, step: &Step, observed: &Observed) -> Effects {
        self.run(step, observed, &mut Vec::new())
    }

    /// Records that `step` was tried and failed: a pick or place still counts as this turn's
    /// movement (its failure must be read first), and the object of a failed pick is where it
    /// was but no longer localised (a grasp that slipped or brushed it may have moved it), so
    /// it is scanned again before the next pick.
    pub fn failed(&mut self, step: &Step) {
        if step.tool.moves_object() {
            self.moved_this_turn = true;
        }
        if step.tool == ToolName::PickObject
            && let Ok(name) = super::args::name(step.tool, &step.arguments, "object_name")
            && let Some(localisation) = self.localisation.get_mut(&name)
        {
            *localisation = Localisation::Stale {
                moved_at_step: self.results.len(),
            };
        }
    }

    /// Checks one plan step's preconditions as a turn of its own and, when all hold, applies its
    /// effects as if it did what it was asked. A refused step leaves the state unchanged.
    ///
    /// # Errors
    /// The first [`Violation`] found.
    pub fn apply(&mut self, step: &Step) -> Result<Effects, Violation> {
        let mut next = self.clone();
        next.begin_turn();
        let mut found = Vec::new();
        let effects = next.run(step, &Observed::AsAsked, &mut found);
        match found.into_iter().next() {
            Some(violation) => Err(violation),
            None => {
                *self = next;
                Ok(effects)
            }
        }
    }

    /// Runs one step, collecting every violation in `found`, and applies its effects — those
    /// `observed`, or as if it had worked wherever they are defined (so that a plan's later steps
    /// are judged on the intended state rather than on a cascade of follow-on errors). The step
    /// always gets a result slot.
    pub(crate) fn run(
        &mut self,
        step: &Step,
        observed: &Observed,
        found: &mut Vec<Violation>,
    ) -> Effects {
        let step = &self.resolve_names(step);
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
            let references = step_references(value);
            // A placeholder naming a node is refused as any plan's would be (names are written
            // out); any other is a value a live call must carry itself.
            if self.live && !references.is_empty() && !super::args::names_a_node(step.tool, key) {
                found.push(Violation::PlaceholderInCall {
                    tool: step.tool,
                    argument: key.clone(),
                });
                continue;
            }
            for referenced in references {
                if referenced == 0 || referenced >= at_step {
                    found.push(Violation::PlaceholderNotEarlier {
                        referenced,
                        at_step,
                    });
                }
            }
        }
        if step.tool.moves_object() {
            if self.moved_this_turn {
                found.push(Violation::SecondMovementInTurn { tool: step.tool });
            }
            self.moved_this_turn = true;
        }
        let effects = match self.run_tool(step, at_step, observed, found) {
            Ok(effects) => effects,
            Err(violation) => {
                found.push(violation);
                effects(StepValue::Nothing, "refused")
            }
        };
        self.results.push((step.tool, effects.value.clone()));
        effects
    }

    fn run_tool(
        &mut self,
        step: &Step,
        at_step: usize,
        observed: &Observed,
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
            ToolName::PlaceObject => self.place(args, at_step, observed, found),
            ToolName::AskVqaVlm => {
                super::args::text(tool, args, "query_to_vlm", found);
                Ok(effects(StepValue::Text, "an answer from the VLM"))
            }
            ToolName::ScanAndUpdateCoordinatesInSceneGraph => {
                self.scan(args, at_step, observed, found)
            }
            ToolName::GetASpecificCoordinatePointUsingVlm => {
                super::args::text(tool, args, "prompt_to_vlm", found);
                Ok(effects(StepValue::Point, "a point [x, y, z] from the VLM"))
            }
            ToolName::GetCurrentPositionOfVisibleApriltags => Ok(self.read_tags()),
            ToolName::AddObjectToScenegraph => self.add_object(args, at_step),
            ToolName::EditScenegraph => self.edit(args, at_step),
            ToolName::PlanUsingAdvancedLlm => {
                super::args::text(tool, args, "request_from_user", found);
                Ok(effects(StepValue::Text, "a plan"))
            }
        }
    }

    /// The node `name` stands for (see the module's naming rule), or the unknown-node violation
    /// with the closest names.
    pub(super) fn require_node(&self, name: &str) -> Result<&Node, Violation> {
        self.resolve(name).ok_or_else(|| Violation::UnknownNode {
            name: name.to_owned(),
            closest: self
                .graph
                .closest_names(name, 3)
                .into_iter()
                .map(str::to_owned)
                .collect(),
        })
    }

    pub(super) fn freshness(&self, name: &str, tool: ToolName) -> Option<Violation> {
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
}

pub(super) fn effects(value: StepValue, summary: impl Into<String>) -> Effects {
    Effects {
        value,
        summary: summary.into(),
    }
}

/// Whether `tool` is offered in this task, as the task's [`ToolSet`] says.
///
/// # Errors
/// [`Violation::ToolNotOffered`] with the offered tools.
pub fn offered(tool: ToolName, tools: &ToolSet) -> Result<(), Violation> {
    if tools.contains(tool) {
        Ok(())
    } else {
        Err(Violation::ToolNotOffered {
            tool,
            offered: tools.iter().collect(),
        })
    }
}
