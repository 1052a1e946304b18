//! The symbolic planner: from a [`SymbolicState`] and a goal [`Predicate`], the exhaustive tool
//! sequence that reaches the goal, proved by [`verify()`] before it is returned.
//!
//! It plans in two levels. First a best-first (A*) search over where the bodies rest finds the
//! fewest *moves* ("move the orange to a free spot between the apple and the yarn", "move the
//! lid into the toolbox"): each move picks one clear, visible, pickable body and puts it into an
//! open container, onto a clear support (a base, a block, a disc; never a larger disc on a
//! smaller one where the goal has a Tower-of-Hanoi rule), or at a new point on the table, made
//! for the goal's `between` and `near` literals or free for anything that must only be out of
//! the way (a lid taken off, an object taken out of a box). A lid goes back only into the
//! container it belongs to. Then every move is expanded into tool calls, on a copy of the state
//! that checks each call as it is written: localisation of whatever is picked or placed onto and
//! is not fresh (one scan for every object the plan still needs that the camera can see now; a
//! point query at the knob of a lid; an AprilTag reading with an
//! `edit_scenegraph` of `{{step_N.tag_K}}` per node where that is the offered way; a point query
//! on the object where only points are offered), a point query and `add_object_to_scenegraph` for
//! each new spot, then the pick and the place. The whole plan is finally run through
//! [`verify()`] with the goal; a plan that fails it is never returned.
//!
//! What the planner cannot do it says ([`SearchError`]): a goal naming a missing node or still
//! holding a `for_all`, a goal that contradicts itself, a body that must move but is not
//! pickable or is shut in with a lid that cannot be taken off, a node that the offered tools
//! cannot localise, or a search budget spent.
//!
//! ```
//! use graspgraph_cognitive::{SymbolicState, ToolSet, plan_to_goal, verify};
//! use graspgraph_scene_graph::SceneGraph;
//! use graspgraph_types::Predicate;
//!
//! let graph = SceneGraph::from_json_str(r#"{
//!   "workspace": {"affordance": ["None"], "contains": ["table"], "position_in_cartesian_space": "irrelevant", "things_to_know": "None", "coordinates": []},
//!   "table": {"affordance": ["fixed in space"], "contains": ["box", "apple"], "position_in_cartesian_space": "irrelevant", "things_to_know": "None", "coordinates": []},
//!   "box": {"affordance": ["pickable"], "contains": [], "position_in_cartesian_space": "Position is explicitly defined", "things_to_know": "None", "coordinates": [0.2, -0.6, 0.15]},
//!   "apple": {"affordance": ["pickable", "edible"], "contains": [], "position_in_cartesian_space": "centroid_can_be_obtained", "things_to_know": "A red apple.", "coordinates": []}
//! }"#).expect("a valid graph");
//! let state = SymbolicState::new(graph);
//! let goal = Predicate::Inside { object: "apple".into(), container: "box".into() };
//! let found = plan_to_goal(&state, &goal, &ToolSet::vlm())?;
//! assert_eq!(found.motions(), 1);
//! // A scan before the pick: the apple has no coordinates yet.
//! assert_eq!(found.plan.steps[0].tool.as_str(), "scan_and_update_coordinates_in_scene_graph");
//! assert!(verify(&found.plan, &state, &ToolSet::vlm(), Some(&goal)).planning_feasible());
//! # Ok::<(), graspgraph_cognitive::SearchError>(())
//! ```

use std::cmp::Reverse;
use std::collections::{BTreeSet, BinaryHeap, HashMap};
use std::fmt;

use graspgraph_scene_graph::{DEFAULT_CONTAINER, Node, ROOT};
use graspgraph_types::Predicate;
use serde_json::json;

use crate::plan::{Plan, Step};
use crate::rules::{Localisation, SymbolicState, is_container, is_lid, is_pickable};
use crate::verify::verify;
use graspgraph_types::{ToolName, ToolSet};

/// Limits of the search.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SearchOptions {
    /// Most arrangements taken off the frontier before giving up.
    pub max_expansions: usize,
}

impl Default for SearchOptions {
    fn default() -> Self {
        Self {
            max_expansions: 200_000,
        }
    }
}

/// Where a move puts its object.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Destination {
    /// Into a container (a lid: onto the container it closes).
    Into(String),
    /// Onto a support: a base, a block, a disc.
    Onto(String),
    /// At a new point on the table, got by a point query with this prompt.
    Spot {
        /// The node added for the point.
        node: String,
        /// What the VLM is asked for.
        prompt: String,
    },
}

/// One motion of the plan: an object picked and put somewhere.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Move {
    /// The object moved.
    pub object: String,
    /// Where it goes.
    pub to: Destination,
}

impl fmt::Display for Move {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.to {
            Destination::Into(c) => write!(f, "move `{}` into `{c}`", self.object),
            Destination::Onto(s) => write!(f, "move `{}` onto `{s}`", self.object),
            Destination::Spot { prompt, .. } => write!(f, "move `{}` to {prompt}", self.object),
        }
    }
}

/// A plan the symbolic planner found, proved by [`verify()`].
#[derive(Debug, Clone)]
pub struct GoalPlan {
    /// The exhaustive tool calls; empty when the goal already holds.
    pub plan: Plan,
    /// The moves the plan makes, in order.
    pub moves: Vec<Move>,
    /// Arrangements the search took off its frontier.
    pub expansions: usize,
}

impl GoalPlan {
    /// How many objects the plan moves (one pick and one place each).
    pub fn motions(&self) -> usize {
        self.moves.len()
    }

    /// Whether the goal held already, so that nothing needs to move.
    pub fn already_reached(&self) -> bool {
        self.plan.steps.is_empty()
    }

    /// The moves as numbered lines, for people.
    pub fn summary(&self) -> String {
        if self.already_reached() {
            return "The goal already holds: nothing needs to move.".to_owned();
        }
        self.moves
            .iter()
            .enumerate()
            .map(|(i, m)| format!("{}. {m}", i + 1))
            .collect::<Vec<_>>()
            .join("\n")
    }
}

/// Why the symbolic planner found no plan.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SearchError {
    /// The goal names a node the scene graph does not have.
    #[error("the goal names `{name}`, which is no node of the scene graph{}", did_you_mean(.closest))]
    UnknownNode {
        /// The name in the goal.
        name: String,
        /// The closest node names.
        closest: Vec<String>,
    },
    /// The goal still has a `for_all`, which must be expanded over the scene's objects first.
    #[error("the goal still has a for_all over `{category}`: expand it over the objects first")]
    Unexpanded {
        /// Its category.
        category: String,
    },
    /// The goal asks for two things that cannot both hold.
    #[error("the goal contradicts itself: {detail}")]
    Contradictory {
        /// Which parts clash.
        detail: String,
    },
    /// A body must move for the goal but cannot be picked.
    #[error("`{object}` must move for the goal, but {reason}")]
    CannotMove {
        /// The body.
        object: String,
        /// Why it cannot be moved.
        reason: String,
    },
    /// The search ran out of arrangements without reaching the goal.
    #[error("no sequence of moves reaches the goal: {reason}")]
    Unreachable {
        /// What stands in the way, as far as it is known.
        reason: String,
    },
    /// The search budget was spent.
    #[error(
        "the search budget of {expansions} arrangements was spent before a plan was found; simplify the goal or raise the budget"
    )]
    BudgetSpent {
        /// Arrangements expanded.
        expansions: usize,
    },
    /// A node the plan needs cannot be localised with the offered tools.
    #[error("`{node}` cannot be localised with the offered tools: {reason}")]
    CannotLocalise {
        /// The node.
        node: String,
        /// Why not.
        reason: String,
    },
    /// The plan written failed the symbolic check (a fault of the planner, never shown as a plan).
    #[error("the planner's plan fails the symbolic check at step {step}: {detail}")]
    Unverified {
        /// 1-based step.
        step: usize,
        /// The violation, or that the goal is not reached.
        detail: String,
    },
}

fn did_you_mean(closest: &[String]) -> String {
    match closest.first() {
        Some(name) => format!(" (did you mean `{name}`?)"),
        None => String::new(),
    }
}

/// Plans `goal` from `state` with the offered `tools` and the default [`SearchOptions`].
///
/// # Errors
/// [`SearchError`] saying why no plan exists or none was found.
pub fn plan_to_goal(
    state: &SymbolicState,
    goal: &Predicate,
    tools: &ToolSet,
) -> Result<GoalPlan, SearchError> {
    plan_to_goal_with(state, goal, tools, &SearchOptions::default())
}

/// [`plan_to_goal`] with explicit search limits.
///
/// # Errors
/// [`SearchError`] saying why no plan exists or none was found.
pub fn plan_to_goal_with(
    state: &SymbolicState,
    goal: &Predicate,
    tools: &ToolSet,
    options: &SearchOptions,
) -> Result<GoalPlan, SearchError> {
    check_names(goal, state)?;
    let domain = Domain::new(state, goal, tools)?;
    check_contradictions(&domain)?;
    let start = domain.initial(state);
    let (moves, expansions) = domain.search(&start, options)?;
    let moves: Vec<(usize, Dest)> = moves;
    let mut writer = Writer::new(&domain, state.clone(), tools);
    let mut named = Vec::with_capacity(moves.len());
    for (index, (object, dest)) in moves.iter().enumerate() {
        named.push(writer.write_move(*object, dest, &moves[index + 1..])?);
    }
    let plan = Plan::new(writer.steps);
    let report = verify(&plan, state, tools, Some(goal));
    if let Some((step, violation)) = report.violations.first() {
        return Err(SearchError::Unverified {
            step: *step,
            detail: violation.to_string(),
        });
    }
    if report.goal_reached_symbolically != Some(true) {
        return Err(SearchError::Unverified {
            step: plan.steps.len(),
            detail: "the goal does not hold after the last step".to_owned(),
        });
    }
    Ok(GoalPlan {
        plan,
        moves: named,
        expansions,
    })
}

/// Every name in the goal must be a node, and no `for_all` may be left.
fn check_names(goal: &Predicate, state: &SymbolicState) -> Result<(), SearchError> {
    if let Some(category) = unexpanded(goal) {
        return Err(SearchError::Unexpanded { category });
    }
    for name in goal.bodies() {
        if !state.graph().contains_node(name) {
            return Err(SearchError::UnknownNode {
                name: name.to_owned(),
                closest: state
                    .graph()
                    .closest_names(name, 3)
                    .into_iter()
                    .map(str::to_owned)
                    .collect(),
            });
        }
    }
    Ok(())
}

fn unexpanded(goal: &Predicate) -> Option<String> {
    match goal {
        Predicate::ForAll { category, .. } => Some(category.clone()),
        Predicate::Not { predicate } => unexpanded(predicate),
        Predicate::All { predicates } => predicates.iter().find_map(unexpanded),
        _ => None,
    }
}

/// The search cost of one motion; the small extras of [`Domain::cost`] stay below it for plans
/// of fewer than this many motions, so fewer motions always win.
const MOTION_COST: usize = 100;

/// Index of the hand in an arrangement: the held object rests on it.
const HAND: u16 = u16::MAX;

/// Where every body rests, and at which spot the bodies put at a point lie.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
struct Arrangement {
    /// `on[i]`: the index of what body `i` rests on ([`HAND`] when held; the root rests on itself).
    on: Vec<u16>,
    /// `spot[i]`: 0 when body `i` lies at no point, else 1 + an index of [`Domain::spots`].
    spot: Vec<u8>,
}

/// What a spot is for.
#[derive(Debug, Clone, PartialEq, Eq)]
enum SpotKind {
    /// Anywhere free on the table.
    Free,
    /// Between two bodies.
    Between(usize, usize),
    /// Next to every one of these bodies.
    Near(Vec<usize>),
}

/// A spot kind and the object it is made for (`None`: any object).
#[derive(Debug, Clone)]
struct SpotDef {
    kind: SpotKind,
    object: Option<usize>,
}

/// A move's destination, by index.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Dest {
    /// Into or onto a body.
    Body(usize),
    /// At a new point of this spot index.
    Spot(usize),
}

/// The goal over node indices.
#[derive(Debug, Clone)]
enum Goal {
    Inside(usize, usize),
    On(usize, usize),
    OnTable(usize),
    Between(usize, usize, usize),
    Near(usize, usize),
    Closed(usize),
    Not(Box<Goal>),
    All(Vec<Goal>),
    /// Enforced on every move, so it holds in every arrangement searched.
    Rule,
}

/// The static facts of the search: nodes, what each can do, the goal, the spots.
struct Domain {
    names: Vec<String>,
    index: HashMap<String, usize>,
    table: usize,
    root: usize,
    pickable: Vec<bool>,
    container: Vec<bool>,
    lid: Vec<bool>,
    support: Vec<bool>,
    /// For a lid: the container it belongs to, when that is known.
    lid_owner: Vec<Option<usize>>,
    /// Tower-of-Hanoi size rank (0 smallest) of a disc under a Hanoi rule.
    rank: Vec<Option<usize>>,
    /// Whether the node's coordinates are fresh in the starting state: an object held at the
    /// start can only go where the camera need not look first.
    fresh_at_start: Vec<bool>,
    goal: Goal,
    /// Bodies the goal names: putting something into or onto another body costs a little more,
    /// so that of equally short plans the one that leaves the rest of the scene alone wins.
    mentioned: Vec<bool>,
    /// The goal's top-level conjuncts, for the heuristic.
    conjuncts: Vec<Goal>,
    /// Containers the goal's conjuncts want closed.
    closed_goal: BTreeSet<usize>,
    spots: Vec<SpotDef>,
    point_tool: bool,
}

impl Domain {
    fn new(state: &SymbolicState, goal: &Predicate, tools: &ToolSet) -> Result<Self, SearchError> {
        let graph = state.graph();
        let names: Vec<String> = graph.names().map(str::to_owned).collect();
        let index: HashMap<String, usize> = names
            .iter()
            .enumerate()
            .map(|(i, n)| (n.clone(), i))
            .collect();
        let node = |i: usize| graph.node(&names[i]);
        let lid: Vec<bool> = (0..names.len())
            .map(|i| node(i).is_some_and(is_lid))
            .collect();
        let container: Vec<bool> = (0..names.len())
            .map(|i| !lid[i] && node(i).is_some_and(is_container))
            .collect();
        let surface = |i: usize| names[i] == DEFAULT_CONTAINER || names[i] == ROOT;
        let goal_supports: BTreeSet<String> = on_supports(goal);
        // A graph that marks nothing as carrying things (a model-written one often says only
        // "pickable") lets every pickable body carry one, as the rules of place do.
        let marked = (0..names.len()).any(|i| node(i).is_some_and(carries_things));
        let support: Vec<bool> = (0..names.len())
            .map(|i| {
                !surface(i)
                    && !lid[i]
                    && !container[i]
                    && !state.is_location(&names[i])
                    && (node(i).is_some_and(carries_things)
                        || goal_supports.contains(&names[i])
                        || (!marked && node(i).is_some_and(is_pickable)))
            })
            .collect();
        let pickable = (0..names.len())
            .map(|i| !surface(i) && node(i).is_some_and(is_pickable))
            .collect();
        let lid_owner = (0..names.len())
            .map(|i| {
                lid[i]
                    .then(|| lid_owner(&names, &container, i, graph))
                    .flatten()
            })
            .collect();
        let mut rank = vec![None; names.len()];
        for discs in hanoi_discs(goal) {
            for (size, disc) in discs.iter().enumerate() {
                if let Some(&i) = index.get(disc) {
                    rank[i] = Some(size);
                }
            }
        }
        let named: BTreeSet<&str> = goal.bodies().into_iter().collect();
        let mentioned = names.iter().map(|n| named.contains(n.as_str())).collect();
        let fresh_at_start = names
            .iter()
            .map(|n| matches!(state.localisation(n), Some(Localisation::Fresh(_))))
            .collect();
        let table = index.get(DEFAULT_CONTAINER).copied().unwrap_or(0);
        let root = index.get(ROOT).copied().unwrap_or(0);
        let mut domain = Self {
            names,
            index,
            table,
            root,
            pickable,
            container,
            lid,
            support,
            lid_owner,
            rank,
            fresh_at_start,
            goal: Goal::Rule,
            mentioned,
            conjuncts: Vec::new(),
            closed_goal: BTreeSet::new(),
            spots: vec![SpotDef {
                kind: SpotKind::Free,
                object: None,
            }],
            point_tool: tools.contains(ToolName::GetASpecificCoordinatePointUsingVlm),
        };
        domain.register_spots(goal);
        domain.goal = domain.compile(goal);
        domain.conjuncts = match &domain.goal {
            Goal::All(parts) => flatten(parts),
            other => vec![other.clone()],
        };
        domain.closed_goal = domain
            .conjuncts
            .iter()
            .filter_map(|p| match p {
                Goal::Closed(c) => Some(*c),
                _ => None,
            })
            .collect();
        Ok(domain)
    }

    fn at(&self, name: &str) -> usize {
        // Names were checked against the graph before the domain was built.
        self.index.get(name).copied().unwrap_or(self.root)
    }

    /// One spot per object for its positive `between` literals (per pair) and one for all its
    /// positive `near` literals together.
    fn register_spots(&mut self, goal: &Predicate) {
        let mut near: Vec<(usize, Vec<usize>)> = Vec::new();
        let mut stack = vec![goal];
        while let Some(p) = stack.pop() {
            match p {
                Predicate::All { predicates } => stack.extend(predicates.iter().rev()),
                Predicate::Between { object, a, b } => {
                    let kind = between_kind(self.at(a), self.at(b));
                    let object = self.at(object);
                    if self.spot_of(object, &kind).is_none() {
                        self.spots.push(SpotDef {
                            kind,
                            object: Some(object),
                        });
                    }
                }
                Predicate::Near { object, target, .. } => {
                    let (object, target) = (self.at(object), self.at(target));
                    match near.iter_mut().find(|(o, _)| *o == object) {
                        Some((_, targets)) if !targets.contains(&target) => targets.push(target),
                        Some(_) => {}
                        None => near.push((object, vec![target])),
                    }
                }
                _ => {}
            }
        }
        for (object, targets) in near {
            self.spots.push(SpotDef {
                kind: SpotKind::Near(targets),
                object: Some(object),
            });
        }
    }

    fn spot_of(&self, object: usize, kind: &SpotKind) -> Option<usize> {
        self.spots
            .iter()
            .position(|s| s.object == Some(object) && s.kind == *kind)
    }

    fn compile(&self, goal: &Predicate) -> Goal {
        match goal {
            Predicate::Inside { object, container } => {
                Goal::Inside(self.at(object), self.at(container))
            }
            Predicate::On { object, support } => Goal::On(self.at(object), self.at(support)),
            Predicate::OnTable { object } => Goal::OnTable(self.at(object)),
            Predicate::Between { object, a, b } => {
                Goal::Between(self.at(object), self.at(a), self.at(b))
            }
            Predicate::Near { object, target, .. } => Goal::Near(self.at(object), self.at(target)),
            Predicate::Closed { container } => Goal::Closed(self.at(container)),
            Predicate::Not { predicate } => Goal::Not(Box::new(self.compile(predicate))),
            Predicate::All { predicates } => {
                Goal::All(predicates.iter().map(|p| self.compile(p)).collect())
            }
            // `for_all` was refused before; the Hanoi rule is enforced on every move.
            Predicate::ForAll { .. } | Predicate::HanoiRule { .. } => Goal::Rule,
        }
    }

    fn initial(&self, state: &SymbolicState) -> Arrangement {
        let on = self
            .names
            .iter()
            .enumerate()
            .map(|(i, name)| {
                if state.holding() == Some(name.as_str()) {
                    return HAND;
                }
                match state.resting_on(name) {
                    Some(parent) => self.at(parent) as u16,
                    None => i as u16,
                }
            })
            .collect();
        let spot = self
            .names
            .iter()
            .map(|name| u8::from(state.placed_at(name).is_some()))
            .collect();
        Arrangement { on, spot }
    }

    fn holds(&self, goal: &Goal, a: &Arrangement) -> bool {
        match goal {
            Goal::Inside(o, c) => self.inside(a, *o, *c),
            Goal::On(o, s) => a.on[*o] as usize == *s,
            Goal::OnTable(o) => a.on[*o] as usize == self.table,
            Goal::Between(o, x, y) => self
                .spot_at(a, *o)
                .is_some_and(|s| s.kind == between_kind(*x, *y)),
            Goal::Near(o, t) => {
                self.inside(a, *o, *t)
                    || self
                        .spot_at(a, *o)
                        .is_some_and(|s| matches!(&s.kind, SpotKind::Near(ts) if ts.contains(t)))
            }
            Goal::Closed(c) => self.closing_lid(a, *c).is_some(),
            Goal::Not(inner) => !self.holds(inner, a),
            Goal::All(parts) => parts.iter().all(|p| self.holds(p, a)),
            Goal::Rule => true,
        }
    }

    fn is_goal(&self, a: &Arrangement) -> bool {
        !a.on.contains(&HAND) && self.holds(&self.goal, a)
    }

    /// A lower bound on the moves left: the distinct objects that must still move for an unmet
    /// conjunct (an unmet conjunct with no single object, e.g. "not all of these on the table",
    /// counts one), plus a lid move for every closed container that something must go into or
    /// come out of, and one more to put the lid back where the goal wants it closed.
    fn heuristic(&self, a: &Arrangement) -> usize {
        let mut subjects: BTreeSet<usize> = BTreeSet::new();
        let mut to_open: BTreeSet<usize> = BTreeSet::new();
        let mut other = false;
        for part in self.conjuncts.iter().filter(|p| !self.holds(p, a)) {
            match subject(part) {
                Some(s) => {
                    subjects.insert(s);
                }
                None => other = true,
            }
            if let Goal::Inside(_, c) | Goal::On(_, c) = part
                && self.closing_lid(a, *c).is_some()
            {
                to_open.insert(*c);
            }
            if let Some(o) = subject(part).filter(|&o| o < self.names.len())
                && let Some((c, _)) = self.shut_in(a, o)
            {
                to_open.insert(c);
            }
        }
        let lid_moves: usize = to_open
            .iter()
            .map(|c| 1 + usize::from(self.closed_goal.contains(c)))
            .sum();
        subjects.len() + lid_moves + usize::from(other && subjects.is_empty())
    }

    fn spot_at(&self, a: &Arrangement, object: usize) -> Option<&SpotDef> {
        let s = usize::from(a.spot[object]);
        (s > 0).then(|| &self.spots[s - 1])
    }

    fn inside(&self, a: &Arrangement, inner: usize, outer: usize) -> bool {
        let mut current = inner;
        for _ in 0..self.names.len() {
            let parent = a.on[current];
            if parent == HAND || parent as usize == current {
                return false;
            }
            if parent as usize == outer {
                return true;
            }
            current = parent as usize;
        }
        false
    }

    fn bodies_on(&self, a: &Arrangement, below: usize) -> impl Iterator<Item = usize> + '_ {
        let on = a.on.clone();
        (0..self.names.len()).filter(move |&i| i != below && on[i] as usize == below)
    }

    fn closing_lid(&self, a: &Arrangement, container: usize) -> Option<usize> {
        if container == self.table || container == self.root {
            return None;
        }
        self.bodies_on(a, container).find(|&i| self.lid[i])
    }

    /// The closed container and its lid that shut `i` in, if any (a lid is not shut in by the
    /// container it closes).
    fn shut_in(&self, a: &Arrangement, i: usize) -> Option<(usize, usize)> {
        let mut current = i;
        for _ in 0..self.names.len() {
            let parent = a.on[current];
            if parent == HAND || parent as usize == current {
                return None;
            }
            let parent = parent as usize;
            if let Some(lid) = self.closing_lid(a, parent)
                && lid != current
            {
                return Some((parent, lid));
            }
            current = parent;
        }
        None
    }

    /// Every move possible in `a`: the held object's first when there is one.
    fn moves(&self, a: &Arrangement) -> Vec<(usize, Dest)> {
        let held = a.on.iter().position(|&p| p == HAND);
        let mut objects: Vec<usize> = match held {
            Some(h) => vec![h],
            None => (0..self.names.len())
                .filter(|&x| {
                    self.pickable[x]
                        && self.bodies_on(a, x).next().is_none()
                        && self.shut_in(a, x).is_none()
                })
                .collect(),
        };
        // Moving a container moves what it holds: try its contents first.
        objects.sort_by_key(|&x| self.container[x]);
        let mut out = Vec::new();
        for x in objects {
            let from = a.on[x];
            let in_hand = from == HAND;
            for d in 0..self.names.len() {
                if d == x || from as usize == d || self.inside(a, d, x) {
                    continue;
                }
                if in_hand && !self.fresh_at_start[d] {
                    continue;
                }
                if self.shut_in(a, d).is_some() {
                    continue;
                }
                let allowed = if self.container[d] {
                    self.closing_lid(a, d).is_none()
                        && (!self.lid[x] || self.lid_owner[x].is_none_or(|owner| owner == d))
                } else if self.support[d] {
                    !self.lid[x] && self.bodies_on(a, d).next().is_none() && self.hanoi_ok(x, d)
                } else {
                    false
                };
                if allowed {
                    out.push((x, Dest::Body(d)));
                }
            }
            // A new spot needs the camera, which a held object blocks.
            if !self.point_tool || in_hand {
                continue;
            }
            for (s, spot) in self.spots.iter().enumerate() {
                let mine = match spot.object {
                    Some(o) => o == x,
                    // A free spot only for what is not on the table already.
                    None => from as usize != self.table,
                };
                if mine && usize::from(a.spot[x]) != s + 1 {
                    out.push((x, Dest::Spot(s)));
                }
            }
        }
        out
    }

    fn hanoi_ok(&self, x: usize, onto: usize) -> bool {
        match (self.rank[x], self.rank[onto]) {
            (Some(upper), Some(lower)) => upper < lower,
            _ => true,
        }
    }

    fn apply(&self, a: &Arrangement, (x, dest): (usize, Dest)) -> Arrangement {
        let mut next = a.clone();
        match dest {
            Dest::Body(d) => {
                next.on[x] = d as u16;
                next.spot[x] = 0;
            }
            Dest::Spot(s) => {
                next.on[x] = self.table as u16;
                // At most 255 spots: one per goal literal, and goals are short.
                next.spot[x] = u8::try_from(s + 1).unwrap_or(u8::MAX);
            }
        }
        next
    }

    /// The cost of a move: [`MOTION_COST`], plus one for a body the goal does not name.
    fn cost(&self, (_, dest): (usize, Dest)) -> usize {
        match dest {
            Dest::Body(d) => MOTION_COST + usize::from(!self.mentioned[d]),
            Dest::Spot(_) => MOTION_COST,
        }
    }

    /// A* over arrangements, a move costing [`Domain::cost`] and the heuristic counting
    /// [`MOTION_COST`] per object still to move; ties go to the arrangement closer to the goal,
    /// then to the earlier one.
    fn search(
        &self,
        start: &Arrangement,
        options: &SearchOptions,
    ) -> Result<(Vec<(usize, Dest)>, usize), SearchError> {
        struct Entry {
            arrangement: Arrangement,
            parent: Option<(usize, (usize, Dest))>,
            cost: usize,
        }
        let mut entries = vec![Entry {
            arrangement: start.clone(),
            parent: None,
            cost: 0,
        }];
        let mut best: HashMap<Arrangement, usize> = HashMap::from([(start.clone(), 0)]);
        let mut frontier = BinaryHeap::new();
        let h = self.heuristic(start);
        frontier.push(Reverse((h * MOTION_COST, h, 0usize)));
        let mut expansions = 0;
        while let Some(Reverse((_, _, id))) = frontier.pop() {
            let (arrangement, cost) = (entries[id].arrangement.clone(), entries[id].cost);
            if best.get(&arrangement).is_some_and(|&c| c < cost) {
                continue;
            }
            if self.is_goal(&arrangement) {
                let mut moves = Vec::new();
                let mut at = id;
                while let Some((parent, step)) = entries[at].parent {
                    moves.push(step);
                    at = parent;
                }
                moves.reverse();
                return Ok((moves, expansions));
            }
            expansions += 1;
            if expansions > options.max_expansions {
                return Err(SearchError::BudgetSpent {
                    expansions: options.max_expansions,
                });
            }
            for step in self.moves(&arrangement) {
                let next = self.apply(&arrangement, step);
                let next_cost = cost + self.cost(step);
                if best.get(&next).is_some_and(|&c| c <= next_cost) {
                    continue;
                }
                best.insert(next.clone(), next_cost);
                let h = self.heuristic(&next);
                frontier.push(Reverse((next_cost + h * MOTION_COST, h, entries.len())));
                entries.push(Entry {
                    arrangement: next,
                    parent: Some((id, step)),
                    cost: next_cost,
                });
            }
        }
        Err(self.why_unreachable(start))
    }

    /// What stands in the way once every arrangement reachable from `start` was tried.
    fn why_unreachable(&self, start: &Arrangement) -> SearchError {
        if let Some(held) = start.on.iter().position(|&p| p == HAND)
            && self.moves(start).is_empty()
        {
            return SearchError::CannotMove {
                object: self.names[held].clone(),
                reason: "it is held, and no place with up-to-date coordinates can take it (the \
                         camera cannot look while it is held)"
                    .to_owned(),
            };
        }
        for part in self.conjuncts.iter().filter(|p| !self.holds(p, start)) {
            let Some(object) = subject(part) else {
                continue;
            };
            let name = self.names[object].clone();
            if matches!(part, Goal::Closed(_)) {
                return SearchError::Unreachable {
                    reason: format!("no pickable lid can close `{name}`"),
                };
            }
            if !self.pickable[object] {
                return SearchError::CannotMove {
                    object: name,
                    reason: "it is not pickable".to_owned(),
                };
            }
            if let Some((container, lid)) = self.shut_in(start, object)
                && !self.pickable[lid]
            {
                return SearchError::CannotMove {
                    object: name,
                    reason: format!(
                        "it is shut in `{}` by `{}`, which is not pickable",
                        self.names[container], self.names[lid]
                    ),
                };
            }
            if matches!(part, Goal::Between(..) | Goal::Near(..)) && !self.point_tool {
                return SearchError::Unreachable {
                    reason: format!(
                        "a spot for `{name}` on the table needs {}, which is not offered",
                        ToolName::GetASpecificCoordinatePointUsingVlm
                    ),
                };
            }
        }
        SearchError::Unreachable {
            reason: "no arrangement of the bodies satisfies it under the rules (one thing on each \
                     support, nothing into a closed container, lids only onto their own \
                     container, the Tower-of-Hanoi order)"
                .to_owned(),
        }
    }
}

/// The top-level conjuncts, nested `all`s flattened.
fn flatten(parts: &[Goal]) -> Vec<Goal> {
    parts
        .iter()
        .flat_map(|p| match p {
            Goal::All(inner) => flatten(inner),
            other => vec![other.clone()],
        })
        .collect()
}

/// The one object that must move for a literal to change.
fn subject(goal: &Goal) -> Option<usize> {
    match goal {
        Goal::Inside(o, _)
        | Goal::On(o, _)
        | Goal::OnTable(o)
        | Goal::Between(o, _, _)
        | Goal::Near(o, _) => Some(*o),
        // A different marker per container: a lid must move.
        Goal::Closed(c) => Some(usize::MAX - *c),
        Goal::Not(inner) => match inner.as_ref() {
            Goal::Inside(o, _)
            | Goal::On(o, _)
            | Goal::OnTable(o)
            | Goal::Between(o, _, _)
            | Goal::Near(o, _) => Some(*o),
            _ => None,
        },
        Goal::All(_) | Goal::Rule => None,
    }
}

fn between_kind(a: usize, b: usize) -> SpotKind {
    SpotKind::Between(a.min(b), a.max(b))
}

/// Supports named by the goal's `on` literals.
fn on_supports(goal: &Predicate) -> BTreeSet<String> {
    match goal {
        Predicate::On { support, .. } => BTreeSet::from([support.clone()]),
        Predicate::Not { predicate } => on_supports(predicate),
        Predicate::All { predicates } => predicates.iter().flat_map(on_supports).collect(),
        _ => BTreeSet::new(),
    }
}

fn hanoi_discs(goal: &Predicate) -> Vec<&[String]> {
    match goal {
        Predicate::HanoiRule { discs } => vec![discs.as_slice()],
        Predicate::All { predicates } => predicates.iter().flat_map(hanoi_discs).collect(),
        _ => Vec::new(),
    }
}

/// Whether other things may be put on the node: its affordance says it is stackable or
/// placeable, or that it is a base or a support.
fn carries_things(node: &Node) -> bool {
    node.affordance.iter().any(|a| {
        let a = a.to_ascii_lowercase();
        ["stackable", "placeable", "support", "base"]
            .iter()
            .any(|w| a.contains(w))
    })
}

/// The container lid `i` belongs to: the longest container name its own name starts with
/// (`toolbox_lid` → `toolbox`), else a container whose description names the lid or that the
/// lid's description names.
fn lid_owner(
    names: &[String],
    container: &[bool],
    i: usize,
    graph: &graspgraph_scene_graph::SceneGraph,
) -> Option<usize> {
    let lid = &names[i];
    let containers = || (0..names.len()).filter(|&c| container[c]);
    if let Some(c) = containers()
        .filter(|&c| lid.starts_with(&format!("{}_", names[c])))
        .max_by_key(|&c| names[c].len())
    {
        return Some(c);
    }
    let mentions = |text: &str, name: &str| {
        let text = text.to_ascii_lowercase();
        text.contains(&name.to_ascii_lowercase()) || text.contains(&spoken(name))
    };
    let lid_text = graph.node(lid).map_or("", |n| n.things_to_know.as_str());
    containers().find(|&c| {
        graph
            .node(&names[c])
            .is_some_and(|n| mentions(&n.things_to_know, lid))
            || mentions(lid_text, &names[c])
    })
}

/// Contradictions between the goal's top-level literals that need no search to see.
fn check_contradictions(domain: &Domain) -> Result<(), SearchError> {
    let name = |i: usize| domain.names[i].as_str();
    let parts = &domain.conjuncts;
    for (i, p) in parts.iter().enumerate() {
        for q in &parts[i + 1..] {
            let clash = match (p, q) {
                (Goal::On(o, s), Goal::On(o2, s2)) if o == o2 && s != s2 => Some(format!(
                    "`{}` cannot rest directly on both `{}` and `{}`",
                    name(*o),
                    name(*s),
                    name(*s2)
                )),
                (Goal::On(o, s), Goal::OnTable(o2)) | (Goal::OnTable(o2), Goal::On(o, s))
                    if o == o2 =>
                {
                    Some(format!(
                        "`{}` cannot rest both on `{}` and on the table",
                        name(*o),
                        name(*s)
                    ))
                }
                (Goal::Inside(o, c), Goal::OnTable(o2))
                | (Goal::OnTable(o2), Goal::Inside(o, c))
                    if o == o2 =>
                {
                    Some(format!(
                        "`{}` cannot be inside `{}` and rest on the table",
                        name(*o),
                        name(*c)
                    ))
                }
                (Goal::Between(o, a, b), Goal::Between(o2, a2, b2))
                    if o == o2 && between_kind(*a, *b) != between_kind(*a2, *b2) =>
                {
                    Some(format!(
                        "`{}` cannot lie at two different spots between two objects",
                        name(*o)
                    ))
                }
                (Goal::Between(o, ..), Goal::Inside(o2, c) | Goal::On(o2, c))
                | (Goal::Inside(o2, c) | Goal::On(o2, c), Goal::Between(o, ..))
                    if o == o2 =>
                {
                    Some(format!(
                        "`{}` cannot lie on the table between two objects and also in or on `{}`",
                        name(*o),
                        name(*c)
                    ))
                }
                (Goal::Not(inner), other) | (other, Goal::Not(inner))
                    if same_literal(inner, other) =>
                {
                    Some(format!(
                        "it asks for something and for its negation ({})",
                        describe(other, domain)
                    ))
                }
                _ => None,
            };
            if let Some(detail) = clash {
                return Err(SearchError::Contradictory { detail });
            }
        }
        if let Goal::Inside(o, c) | Goal::On(o, c) = p
            && o == c
        {
            return Err(SearchError::Contradictory {
                detail: format!("`{}` cannot be in or on itself", name(*o)),
            });
        }
    }
    Ok(())
}

fn same_literal(a: &Goal, b: &Goal) -> bool {
    match (a, b) {
        (Goal::Inside(o, c), Goal::Inside(o2, c2)) | (Goal::On(o, c), Goal::On(o2, c2)) => {
            o == o2 && c == c2
        }
        (Goal::OnTable(o), Goal::OnTable(o2)) | (Goal::Closed(o), Goal::Closed(o2)) => o == o2,
        _ => false,
    }
}

fn describe(goal: &Goal, domain: &Domain) -> String {
    let name = |i: &usize| domain.names[*i].as_str();
    match goal {
        Goal::Inside(o, c) => format!("`{}` inside `{}`", name(o), name(c)),
        Goal::On(o, s) => format!("`{}` on `{}`", name(o), name(s)),
        Goal::OnTable(o) => format!("`{}` on the table", name(o)),
        Goal::Closed(c) => format!("`{}` closed", name(c)),
        _ => "a literal".to_owned(),
    }
}

/// A node name as words (`red_onion` → `red onion`).
fn spoken(name: &str) -> String {
    name.replace('_', " ")
}

/// "the apple, the orange and the peach".
fn spoken_list(names: &[&str]) -> String {
    let items: Vec<String> = names.iter().map(|n| format!("the {}", spoken(n))).collect();
    match items.split_last() {
        Some((last, rest)) if !rest.is_empty() => format!("{} and {last}", rest.join(", ")),
        _ => items.join(""),
    }
}

/// The AprilTag id a node's description or affordance states ("with AprilTag id 5 on top").
pub fn apriltag_id(node: &Node) -> Option<u32> {
    let text = std::iter::once(node.things_to_know.as_str())
        .chain(node.affordance.iter().map(String::as_str))
        .collect::<Vec<_>>()
        .join(" ")
        .to_ascii_lowercase();
    let words: Vec<&str> = text
        .split(|c: char| !c.is_ascii_alphanumeric())
        .filter(|w| !w.is_empty())
        .collect();
    for (i, word) in words.iter().enumerate() {
        if !(*word == "tag" || word.ends_with("apriltag") || *word == "apriltags") {
            continue;
        }
        for next in words.iter().skip(i + 1).take(3) {
            if let Ok(id) = next.parse::<u32>() {
                return Some(id);
            }
            if !matches!(*next, "id" | "number" | "no" | "with" | "of") {
                break;
            }
        }
    }
    None
}

/// How a node gets fresh coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Localise {
    Scan,
    Tag(u32),
    /// A point query at the knob (a lid) or on top of the object.
    Point {
        knob: bool,
    },
}

/// Writes the tool calls of the moves, checking each on a copy of the state.
struct Writer<'a> {
    domain: &'a Domain,
    state: SymbolicState,
    tools: &'a ToolSet,
    steps: Vec<Step>,
}

impl<'a> Writer<'a> {
    fn new(domain: &'a Domain, state: SymbolicState, tools: &'a ToolSet) -> Self {
        Self {
            domain,
            state,
            tools,
            steps: Vec::new(),
        }
    }

    /// Checks and appends a step; returns its number as placeholders name it (counting the
    /// steps the state had applied before the plan).
    fn push(&mut self, step: Step) -> Result<usize, SearchError> {
        let number = self.state.steps_applied() + 1;
        self.state
            .apply(&step)
            .map_err(|violation| SearchError::Unverified {
                step: self.steps.len() + 1,
                detail: violation.to_string(),
            })?;
        self.steps.push(step);
        Ok(number)
    }

    fn fresh(&self, name: &str) -> bool {
        matches!(self.state.localisation(name), Some(Localisation::Fresh(_)))
    }

    /// Whether the camera can see the node now (not shut in a closed container, not held).
    fn visible(&self, name: &str) -> bool {
        if self.state.holding() == Some(name) {
            return false;
        }
        let mut current = name;
        while let Some(parent) = self.state.resting_on(current) {
            if let Some(lid) = self.state.closing_lid(parent)
                && lid != current
            {
                return false;
            }
            current = parent;
        }
        true
    }

    fn method(&self, name: &str) -> Result<Localise, SearchError> {
        let scan = self
            .tools
            .contains(ToolName::ScanAndUpdateCoordinatesInSceneGraph);
        let point = self
            .tools
            .contains(ToolName::GetASpecificCoordinatePointUsingVlm);
        let tags = self
            .tools
            .contains(ToolName::GetCurrentPositionOfVisibleApriltags);
        // A lid is grasped by its knob, and on its box it shows as part of the box: point at
        // the knob instead of scanning the lid's centroid.
        let knob = self.domain.lid[self.domain.at(name)];
        if knob && point {
            return Ok(Localise::Point { knob: true });
        }
        if scan {
            return Ok(Localise::Scan);
        }
        let tag = self.state.graph().node(name).and_then(apriltag_id);
        if let (true, Some(id)) = (tags, tag) {
            return Ok(Localise::Tag(id));
        }
        if point {
            return Ok(Localise::Point { knob });
        }
        let reason = if tags {
            "no AprilTag id is stated for it (its things_to_know should say e.g. \"AprilTag id 3\")"
        } else {
            "no scan, point query or AprilTag tool is offered"
        };
        Err(SearchError::CannotLocalise {
            node: name.to_owned(),
            reason: reason.to_owned(),
        })
    }

    fn write_move(
        &mut self,
        object: usize,
        dest: &Dest,
        later: &[(usize, Dest)],
    ) -> Result<Move, SearchError> {
        let domain = self.domain;
        let names = &domain.names;
        let object_name = names[object].clone();
        let held = self.state.holding() == Some(object_name.as_str());
        let mut new_spot = None;
        let to = match dest {
            Dest::Body(d) if domain.container[*d] => Destination::Into(names[*d].clone()),
            Dest::Body(d) => Destination::Onto(names[*d].clone()),
            Dest::Spot(s) => {
                let (node, prompt, about) = self.spot_text(*s, &object_name);
                new_spot = Some((node.clone(), prompt.clone(), about));
                Destination::Spot { node, prompt }
            }
        };
        // Localise what is picked and what it goes onto, with everything else still needed
        // that the same scan can see now.
        let mut needed: Vec<String> = Vec::new();
        if !held && !self.fresh(&object_name) {
            needed.push(object_name.clone());
        }
        if let Dest::Body(d) = dest
            && !self.fresh(&names[*d])
        {
            needed.push(names[*d].clone());
        }
        if held && !needed.is_empty() {
            return Err(SearchError::CannotLocalise {
                node: needed[0].clone(),
                reason: format!(
                    "the camera is blocked while `{object_name}` is held; place it somewhere localised first"
                ),
            });
        }
        let mut scans = Vec::new();
        let mut tags = Vec::new();
        let mut points = Vec::new();
        for name in &needed {
            match self.method(name)? {
                Localise::Scan => scans.push(name.clone()),
                Localise::Tag(id) => tags.push((name.clone(), id)),
                Localise::Point { knob } => points.push((name.clone(), knob)),
            }
        }
        if !scans.is_empty() {
            for (x, d) in later {
                let mut candidates = vec![*x];
                if let Dest::Body(d) = d {
                    candidates.push(*d);
                }
                for c in candidates {
                    let name = &names[c];
                    if !scans.contains(name)
                        && !self.fresh(name)
                        && self.visible(name)
                        && self.state.bodies_on(name).is_empty()
                        && self.method(name).ok() == Some(Localise::Scan)
                    {
                        scans.push(name.clone());
                    }
                }
            }
        }
        // A new spot first, as a person would point before fetching the object.
        let place_target = match (&to, new_spot) {
            (_, Some((node, prompt, about))) => {
                self.write_spot(&node, &prompt, about, &object_name)?;
                node
            }
            (
                Destination::Into(n) | Destination::Onto(n) | Destination::Spot { node: n, .. },
                None,
            ) => n.clone(),
        };
        if !scans.is_empty() {
            let why = format!("localise {} before moving them", scans.join(", "));
            self.push(
                Step::new(
                    ToolName::ScanAndUpdateCoordinatesInSceneGraph,
                    json!({ "targets_to_scan": scans }),
                )
                .because(why),
            )?;
        }
        if !tags.is_empty() {
            let reading = self.push(
                Step::new(
                    ToolName::GetCurrentPositionOfVisibleApriltags,
                    json!({"trigger": true}),
                )
                .because("read the AprilTags of what moved"),
            )?;
            for (name, id) in &tags {
                if let Some(visible) = self.tag_blocked(name) {
                    return Err(SearchError::CannotLocalise {
                        node: name.clone(),
                        reason: visible,
                    });
                }
                self.push(
                    Step::new(
                        ToolName::EditScenegraph,
                        json!({"node_name": name, "attribute_name": "coordinates", "value": format!("{{{{step_{reading}.tag_{id}}}}}")}),
                    )
                    .because(format!("its AprilTag {id} gives where `{name}` is now")),
                )?;
            }
        }
        for (name, knob) in &points {
            let prompt = if *knob {
                format!("the knob of the {}", spoken(name))
            } else {
                format!("the point on top of the {}", spoken(name))
            };
            let query = self.push(
                Step::new(
                    ToolName::GetASpecificCoordinatePointUsingVlm,
                    json!({ "prompt_to_vlm": prompt }),
                )
                .because(format!("where to grasp `{name}`")),
            )?;
            self.push(Step::new(
                ToolName::EditScenegraph,
                json!({"node_name": name, "attribute_name": "coordinates", "value": format!("{{{{step_{query}}}}}")}),
            ))?;
        }
        if !held {
            self.push(
                Step::new(ToolName::PickObject, json!({ "object_name": object_name })).because(
                    Move {
                        object: object_name.clone(),
                        to: to.clone(),
                    }
                    .to_string(),
                ),
            )?;
        }
        self.push(Step::new(
            ToolName::PlaceObject,
            json!({ "place_position_name": place_target }),
        ))?;
        Ok(Move {
            object: object_name,
            to,
        })
    }

    /// Why the node's AprilTag cannot be read now, if it cannot.
    fn tag_blocked(&self, name: &str) -> Option<String> {
        let on_top = self.state.bodies_on(name);
        if !on_top.is_empty() {
            return Some(format!("its tag is covered by {}", on_top.join(", ")));
        }
        (!self.visible(name)).then(|| "it is shut in a closed container".to_owned())
    }

    /// The node name, point prompt and description of a new spot for `object`.
    fn spot_text(&self, s: usize, object: &str) -> (String, String, String) {
        let names = &self.domain.names;
        let graph = self.state.graph();
        let (stem, prompt, about) = match &self.domain.spots[s].kind {
            SpotKind::Free => (
                format!("free_spot_for_{object}"),
                // The size matters: a lid laid over another object topples.
                format!(
                    "a free spot with room for the {}, on the table away from the other objects and the robot",
                    spoken(object)
                ),
                format!("a free spot on the table for the {}", spoken(object)),
            ),
            SpotKind::Between(a, b) => {
                let (a, b) = (&names[*a], &names[*b]);
                (
                    format!("spot_between_{a}_and_{b}"),
                    format!(
                        "the free spot on the table between the {} and the {}, with room for the {}",
                        spoken(a),
                        spoken(b),
                        spoken(object)
                    ),
                    format!(
                        "a free spot on the table between the {} and the {}",
                        spoken(a),
                        spoken(b)
                    ),
                )
            }
            SpotKind::Near(targets) => {
                let targets: Vec<&str> = targets.iter().map(|t| names[*t].as_str()).collect();
                (
                    format!("spot_next_to_{}", targets.join("_")),
                    format!(
                        "a free spot on the table right next to {}, with room for the {}",
                        spoken_list(&targets),
                        spoken(object)
                    ),
                    format!("a free spot on the table next to {}", spoken_list(&targets)),
                )
            }
        };
        let mut node = stem.clone();
        let mut n = 2;
        while graph.contains_node(&node) {
            node = format!("{stem}_{n}");
            n += 1;
        }
        (node, prompt, about)
    }

    /// A point query and the node `node` for its answer.
    fn write_spot(
        &mut self,
        node: &str,
        prompt: &str,
        about: String,
        object: &str,
    ) -> Result<(), SearchError> {
        let query = self.push(
            Step::new(
                ToolName::GetASpecificCoordinatePointUsingVlm,
                json!({ "prompt_to_vlm": prompt }),
            )
            .because(format!("where to put the {}", spoken(object))),
        )?;
        let mut about = about;
        if let Some(first) = about.get(..1) {
            about = format!("{}{}.", first.to_ascii_uppercase(), &about[1..]);
        }
        self.push(Step::new(
            ToolName::AddObjectToScenegraph,
            json!({
                "object_name": node,
                "affordance": ["location"],
                "position_in_cartesian_space": "Position is explicitly defined",
                "things_to_know": about,
                "coordinates": format!("{{{{step_{query}}}}}"),
                "contains": []
            }),
        ))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::*;
    use graspgraph_scene_graph::SceneGraph;
    use serde_json::Value;

    fn inside(object: &str, container: &str) -> Predicate {
        Predicate::Inside {
            object: object.into(),
            container: container.into(),
        }
    }

    fn on(object: &str, support: &str) -> Predicate {
        Predicate::On {
            object: object.into(),
            support: support.into(),
        }
    }

    fn not(predicate: Predicate) -> Predicate {
        Predicate::Not {
            predicate: Box::new(predicate),
        }
    }

    fn all(predicates: Vec<Predicate>) -> Predicate {
        Predicate::All { predicates }
    }

    fn closed(container: &str) -> Predicate {
        Predicate::Closed {
            container: container.into(),
        }
    }

    fn near(object: &str, target: &str) -> Predicate {
        Predicate::Near {
            object: object.into(),
            target: target.into(),
            within_m: None,
        }
    }

    fn tower(discs: &[&str], base: &str) -> Predicate {
        let mut parts = vec![on(discs[discs.len() - 1], base)];
        for pair in discs.windows(2) {
            parts.push(on(pair[0], pair[1]));
        }
        parts.push(Predicate::HanoiRule {
            discs: discs.iter().map(|d| (*d).to_owned()).collect(),
        });
        all(parts)
    }

    /// Plans, checks the plan with the verifier independently and returns it.
    fn solve(state: &SymbolicState, goal: &Predicate, tools: &ToolSet) -> GoalPlan {
        let found = match plan_to_goal(state, goal, tools) {
            Ok(found) => found,
            Err(e) => panic!("no plan: {e}"),
        };
        let report = verify(&found.plan, state, tools, Some(goal));
        assert!(
            report.planning_feasible(),
            "{}\n{}",
            report.feedback(),
            found.plan.to_lines()
        );
        found
    }

    fn tools_of(plan: &Plan) -> Vec<ToolName> {
        plan.steps.iter().map(|s| s.tool).collect()
    }

    fn final_state(state: &SymbolicState, plan: &Plan, tools: &ToolSet) -> SymbolicState {
        verify(plan, state, tools, None).final_state
    }

    fn text(step: &Step, argument: &str) -> String {
        step.arguments
            .get(argument)
            .and_then(Value::as_str)
            .unwrap_or_default()
            .to_owned()
    }

    fn blocks() -> SymbolicState {
        let block = |name: &str| {
            format!(
                r#""{name}": {{"affordance": ["pickable", "stackable"], "contains": [], "position_in_cartesian_space": "centroid_can_be_obtained", "things_to_know": "A wooden block.", "coordinates": []}}"#
            )
        };
        let json = format!(
            r#"{{
  "workspace": {{"affordance": ["None"], "contains": ["table"], "position_in_cartesian_space": "irrelevant", "things_to_know": "None", "coordinates": []}},
  "table": {{"affordance": ["fixed in space"], "contains": ["white", "red", "blue", "green"], "position_in_cartesian_space": "irrelevant", "things_to_know": "None", "coordinates": []}},
  {}, {}, {}, {}
}}"#,
            block("white"),
            block("red"),
            block("blue"),
            block("green")
        );
        SymbolicState::new(SceneGraph::from_json_str(&json).expect("a valid graph"))
    }

    #[test]
    fn between_gets_a_spot_from_the_vlm_and_scans_the_object() {
        let state = exp3a();
        let goal = Predicate::Between {
            object: "orange".into(),
            a: "apple".into(),
            b: "lemon".into(),
        };
        let found = solve(&state, &goal, &ToolSet::vlm());
        assert_eq!(found.motions(), 1);
        assert_eq!(
            tools_of(&found.plan),
            vec![
                ToolName::GetASpecificCoordinatePointUsingVlm,
                ToolName::AddObjectToScenegraph,
                ToolName::ScanAndUpdateCoordinatesInSceneGraph,
                ToolName::PickObject,
                ToolName::PlaceObject,
            ]
        );
        assert_eq!(
            text(&found.plan.steps[0], "prompt_to_vlm"),
            "the free spot on the table between the apple and the lemon, with room for the orange"
        );
        assert_eq!(
            found.plan.steps[1].arguments["coordinates"],
            json!("{{step_1}}")
        );
        // Only the orange needs coordinates: the boxes are not used.
        assert_eq!(
            found.plan.steps[2].arguments["targets_to_scan"],
            json!(["orange"])
        );
    }

    #[test]
    fn near_several_targets_shares_one_spot_named_after_all_of_them() {
        let state = exp3a();
        let goal = all(vec![
            near("lemon", "apple"),
            near("lemon", "orange"),
            near("lemon", "garlic"),
        ]);
        let found = solve(&state, &goal, &ToolSet::vlm());
        assert_eq!(found.motions(), 1);
        let queries: Vec<String> = found
            .plan
            .steps
            .iter()
            .filter(|s| s.tool == ToolName::GetASpecificCoordinatePointUsingVlm)
            .map(|s| text(s, "prompt_to_vlm"))
            .collect();
        assert_eq!(
            queries,
            vec![
                "a free spot on the table right next to the apple, the orange and the garlic, with room for the lemon"
            ]
        );
    }

    #[test]
    fn inside_a_closed_box_takes_the_lid_off_and_puts_it_back() {
        let state = closed_toolbox();
        let goal = all(vec![inside("lemon", "food_items_box"), closed("toolbox")]);
        let found = solve(&state, &goal, &ToolSet::vlm());
        let moves: Vec<String> = found.moves.iter().map(|m| m.object.clone()).collect();
        assert_eq!(moves, vec!["toolbox_lid", "lemon", "toolbox_lid"]);
        assert!(matches!(found.moves[0].to, Destination::Spot { .. }));
        assert_eq!(found.moves[2].to, Destination::Into("toolbox".into()));
        // The lid on its box is found by its knob; the lemon is scanned once it can be seen.
        let knob = found
            .plan
            .steps
            .iter()
            .position(|s| text(s, "prompt_to_vlm") == "the knob of the toolbox lid")
            .expect("a point at the knob");
        let first_pick = tools_of(&found.plan)
            .iter()
            .position(|t| *t == ToolName::PickObject)
            .expect("a pick");
        assert!(knob < first_pick);
        let lemon_scan = found
            .plan
            .steps
            .iter()
            .position(|s| {
                s.tool == ToolName::ScanAndUpdateCoordinatesInSceneGraph
                    && s.arguments["targets_to_scan"]
                        .as_array()
                        .is_some_and(|t| t.contains(&json!("lemon")))
            })
            .expect("the lemon is scanned");
        let lid_off = found
            .plan
            .steps
            .iter()
            .position(|s| s.tool == ToolName::PlaceObject)
            .expect("a place");
        assert!(lemon_scan > lid_off);
        let end = final_state(&state, &found.plan, &ToolSet::vlm());
        assert_eq!(end.closing_lid("toolbox"), Some("toolbox_lid"));
    }

    #[test]
    fn closed_puts_each_lid_on_its_own_box_after_filling_it() {
        let state = closed_toolbox();
        let goal = all(vec![
            inside("wrench", "toolbox"),
            inside("apple", "food_items_box"),
            closed("toolbox"),
            closed("food_items_box"),
        ]);
        let found = solve(&state, &goal, &ToolSet::vlm());
        assert_eq!(found.motions(), 5);
        let end = final_state(&state, &found.plan, &ToolSet::vlm());
        assert_eq!(end.closing_lid("toolbox"), Some("toolbox_lid"));
        assert_eq!(
            end.closing_lid("food_items_box"),
            Some("food_items_box_lid")
        );
        assert!(end.is_physically_inside("wrench", "toolbox"));
        // One scan of everything visible at the start, not one per object.
        let scans = tools_of(&found.plan)
            .into_iter()
            .filter(|t| *t == ToolName::ScanAndUpdateCoordinatesInSceneGraph)
            .count();
        assert!(scans <= 2, "{}", found.plan.to_lines());
    }

    #[test]
    fn a_stack_is_built_bottom_up_and_each_new_top_is_localised_again() {
        let state = blocks();
        let goal = all(vec![
            on("red", "white"),
            on("blue", "red"),
            on("green", "blue"),
        ]);
        let found = solve(&state, &goal, &ToolSet::vlm());
        let order: Vec<&str> = found.moves.iter().map(|m| m.object.as_str()).collect();
        assert_eq!(order, vec!["red", "blue", "green"]);
        // The first scan takes all four; red and blue are scanned again after they moved.
        let scans: Vec<&Value> = found
            .plan
            .steps
            .iter()
            .filter(|s| s.tool == ToolName::ScanAndUpdateCoordinatesInSceneGraph)
            .map(|s| &s.arguments["targets_to_scan"])
            .collect();
        assert_eq!(
            scans,
            vec![
                &json!(["red", "white", "blue", "green"]),
                &json!(["red"]),
                &json!(["blue"])
            ]
        );
    }

    #[test]
    fn a_graph_marking_no_support_lets_pickable_bodies_carry_a_tower() {
        // A model-written graph calls the blocks only "pickable".
        let json = blocks()
            .graph()
            .to_json_pretty()
            .replace(r#""stackable""#, r#""wooden""#);
        let state = SymbolicState::new(SceneGraph::from_json_str(&json).expect("a valid graph"));
        let off = |name: &str| {
            not(Predicate::OnTable {
                object: name.into(),
            })
        };
        let goal = all(vec![
            Predicate::OnTable {
                object: "white".into(),
            },
            off("red"),
            off("blue"),
            off("green"),
        ]);
        let found = solve(&state, &goal, &ToolSet::vlm());
        assert_eq!(found.motions(), 3);
        let end = final_state(&state, &found.plan, &ToolSet::vlm());
        assert_eq!(end.resting_on("white"), Some("table"));
        for block in ["red", "blue", "green"] {
            assert_ne!(end.resting_on(block), Some("table"), "{block}");
        }
    }

    #[test]
    fn not_on_the_table_for_all_but_one_builds_a_single_tower() {
        let state = blocks();
        let names = ["white", "red", "blue", "green"];
        let mut parts = Vec::new();
        for (i, a) in names.iter().enumerate() {
            for b in &names[i + 1..] {
                parts.push(not(all(vec![
                    Predicate::OnTable {
                        object: (*a).into(),
                    },
                    Predicate::OnTable {
                        object: (*b).into(),
                    },
                ])));
            }
        }
        let goal = all(parts);
        let found = solve(&state, &goal, &ToolSet::vlm());
        assert_eq!(found.motions(), 3);
        let end = final_state(&state, &found.plan, &ToolSet::vlm());
        let on_table = names
            .iter()
            .filter(|n| end.resting_on(n) == Some("table"))
            .count();
        assert_eq!(on_table, 1);
    }

    #[test]
    fn hanoi_takes_seven_moves_by_apriltags_and_never_puts_a_disc_on_a_smaller_one() {
        let state = hanoi();
        let discs = ["disc_1", "disc_2", "disc_3"];
        for base in ["base_3", "base_2"] {
            let goal = tower(&discs, base);
            let found = solve(&state, &goal, &ToolSet::apriltag());
            assert_eq!(found.motions(), 7, "to {base}");
            let edits: Vec<&Step> = found
                .plan
                .steps
                .iter()
                .filter(|s| s.tool == ToolName::EditScenegraph)
                .collect();
            assert!(!edits.is_empty());
            for edit in edits {
                let node = text(edit, "node_name");
                let id = apriltag_id(state.graph().node(&node).expect("a node")).expect("an id");
                assert!(
                    text(edit, "value").ends_with(&format!(".tag_{id}}}}}")),
                    "{node}: {}",
                    text(edit, "value")
                );
            }
        }
    }

    #[test]
    fn hanoi_from_a_half_moved_start_finishes_the_tower() {
        let mut state = hanoi();
        for step in [
            pick("disc_1"),
            place("base_3"),
            pick("disc_2"),
            place("base_2"),
        ] {
            state.apply(&step).expect("legal start moves");
        }
        let goal = tower(&["disc_1", "disc_2", "disc_3"], "base_3");
        let found = solve(&state, &goal, &ToolSet::apriltag());
        // disc_1 onto disc_2, disc_3 to base_3, then the two small ones back on top.
        assert_eq!(found.motions(), 5);
        // The moved discs are stale: the plan starts with a tag reading.
        assert_eq!(
            found.plan.steps[0].tool,
            ToolName::GetCurrentPositionOfVisibleApriltags
        );
        // To base_2, disc_2 must leave it first, and only disc_3 may carry it: seven again.
        let other = tower(&["disc_1", "disc_2", "disc_3"], "base_2");
        let found = solve(&state, &other, &ToolSet::apriltag());
        assert_eq!(found.motions(), 7);
    }

    #[test]
    fn not_inside_takes_the_object_out_to_a_free_spot() {
        let mut state = exp3a();
        for step in [scan(&["apple"]), pick("apple"), place("large_box")] {
            state.apply(&step).expect("legal start moves");
        }
        let goal = all(vec![
            not(inside("apple", "large_box")),
            inside("garlic", "large_box"),
        ]);
        let found = solve(&state, &goal, &ToolSet::vlm());
        assert_eq!(found.motions(), 2);
        let apple = found
            .moves
            .iter()
            .find(|m| m.object == "apple")
            .expect("the apple moves");
        assert!(matches!(apple.to, Destination::Spot { .. }));
    }

    #[test]
    fn a_goal_already_true_moves_nothing() {
        let state = exp3a();
        let goal = all(vec![
            Predicate::OnTable {
                object: "orange".into(),
            },
            not(inside("apple", "small_box")),
        ]);
        let found = solve(&state, &goal, &ToolSet::vlm());
        assert!(found.already_reached());
        assert_eq!(found.motions(), 0);
        assert!(found.summary().contains("already holds"));
    }

    #[test]
    fn an_object_held_at_the_start_is_placed_first_without_the_camera() {
        let state = exp3a().with_holding("orange");
        let found = solve(&state, &inside("orange", "large_box"), &ToolSet::vlm());
        assert_eq!(tools_of(&found.plan), vec![ToolName::PlaceObject]);
        // A spot needs the camera, which the held orange blocks: it is put down first.
        let between = Predicate::Between {
            object: "orange".into(),
            a: "apple".into(),
            b: "lemon".into(),
        };
        let found = solve(&state, &between, &ToolSet::vlm());
        assert_eq!(found.motions(), 2);
        assert_eq!(found.plan.steps[0].tool, ToolName::PlaceObject);
    }

    #[test]
    fn without_a_scan_tool_points_localise_the_objects() {
        let state = exp3a();
        let found = solve(
            &state,
            &inside("orange", "large_box"),
            &ToolSet::points_only(),
        );
        assert_eq!(
            tools_of(&found.plan),
            vec![
                ToolName::GetASpecificCoordinatePointUsingVlm,
                ToolName::EditScenegraph,
                ToolName::PickObject,
                ToolName::PlaceObject,
            ]
        );
        assert_eq!(
            text(&found.plan.steps[0], "prompt_to_vlm"),
            "the point on top of the orange"
        );
    }

    #[test]
    fn unsatisfiable_goals_say_why() {
        let base = plan_to_goal(&hanoi(), &on("base_2", "disc_1"), &ToolSet::apriltag())
            .expect_err("a base cannot move");
        assert_eq!(
            base,
            SearchError::CannotMove {
                object: "base_2".into(),
                reason: "it is not pickable".into()
            }
        );
        let both = all(vec![
            inside("orange", "large_box"),
            not(inside("orange", "large_box")),
        ]);
        let error = plan_to_goal(&exp3a(), &both, &ToolSet::vlm()).expect_err("contradiction");
        assert!(
            matches!(error, SearchError::Contradictory { .. }),
            "{error}"
        );
        assert!(error.to_string().contains("`orange` inside `large_box`"));
        let between = Predicate::Between {
            object: "disc_1".into(),
            a: "base_2".into(),
            b: "base_3".into(),
        };
        let error =
            plan_to_goal(&hanoi(), &between, &ToolSet::apriltag()).expect_err("no point tool");
        assert!(
            error
                .to_string()
                .contains("get_a_specific_coordinate_point_using_vlm"),
            "{error}"
        );
        let two_stacks = all(vec![on("red", "white"), on("blue", "white")]);
        let error = plan_to_goal(&blocks(), &two_stacks, &ToolSet::vlm()).expect_err("one top");
        assert!(matches!(error, SearchError::Unreachable { .. }), "{error}");
    }

    #[test]
    fn a_goal_naming_a_missing_node_suggests_the_closest() {
        let error = plan_to_goal(&exp3a(), &inside("oragne", "large_box"), &ToolSet::vlm())
            .expect_err("no such node");
        assert!(
            matches!(&error, SearchError::UnknownNode { name, closest } if name == "oragne" && closest[0] == "orange")
        );
        assert!(error.to_string().contains("did you mean `orange`"));
        let unexpanded = Predicate::ForAll {
            category: "fruit".into(),
            predicate: Box::new(inside("_", "large_box")),
        };
        assert!(matches!(
            plan_to_goal(&exp3a(), &unexpanded, &ToolSet::vlm()),
            Err(SearchError::Unexpanded { .. })
        ));
    }

    #[test]
    fn a_small_budget_is_reported_as_spent() {
        let goal = tower(&["disc_1", "disc_2", "disc_3"], "base_3");
        let error = plan_to_goal_with(
            &hanoi(),
            &goal,
            &ToolSet::apriltag(),
            &SearchOptions { max_expansions: 3 },
        )
        .expect_err("too small");
        assert_eq!(error, SearchError::BudgetSpent { expansions: 3 });
    }

    #[test]
    fn apriltag_ids_are_read_from_the_description() {
        let mut node = Node::new("disc");
        node.things_to_know = "The largest disc (13 cm) with AprilTag id 5 on top.".into();
        assert_eq!(apriltag_id(&node), Some(5));
        node.things_to_know = "tag36h11 tag 12".into();
        assert_eq!(apriltag_id(&node), Some(12));
        node.things_to_know = "A red disc.".into();
        assert_eq!(apriltag_id(&node), None);
    }
}
