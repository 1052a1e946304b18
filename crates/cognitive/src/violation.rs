//! What the symbolic tool model refuses: one [`Violation`] per broken precondition, written for
//! the model that made the call (what was wrong, and what to do instead).

use std::fmt;

use graspgraph_types::ToolName;

/// A broken precondition of a tool call, or a broken rule of the task.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Violation {
    /// The tool is not offered in this task.
    #[error("{tool} is not available in this task; use only these tools: {}", list(.offered))]
    ToolNotOffered {
        /// The tool called.
        tool: ToolName,
        /// The tools offered.
        offered: Vec<ToolName>,
    },
    /// A live call carries a `{{step_N}}` placeholder, which only plans may hold.
    #[error(
        "the argument `{argument}` of {tool} holds a {{{{step_N}}}} placeholder; in a call, write the value itself (the coordinates or name an earlier result gave)"
    )]
    PlaceholderInCall {
        /// The tool.
        tool: ToolName,
        /// The argument holding it.
        argument: String,
    },
    /// A second pick or place in one model turn.
    #[error(
        "{tool} was not executed: only one movement (pick_object or place_object) per turn, and one was already called in this turn. Read its result, then call {tool} again in your next turn"
    )]
    SecondMovementInTurn {
        /// The movement refused.
        tool: ToolName,
    },
    /// A plan step calls the planner itself.
    #[error(
        "a plan cannot call plan_using_advanced_llm; write out the tool calls it would make instead"
    )]
    PlannerInPlan,
    /// A required argument is missing.
    #[error("{tool} needs the argument `{argument}`; its arguments are: {}", .tool.parameters().join(", "))]
    MissingArgument {
        /// The tool.
        tool: ToolName,
        /// The missing parameter.
        argument: &'static str,
    },
    /// An argument the tool does not take.
    #[error("{tool} has no argument `{argument}`; its arguments are: {}", .tool.parameters().join(", "))]
    UnexpectedArgument {
        /// The tool.
        tool: ToolName,
        /// The argument given.
        argument: String,
    },
    /// An argument of the wrong form.
    #[error("the argument `{argument}` of {tool} must be {expected}, got {got}")]
    BadArgument {
        /// The tool.
        tool: ToolName,
        /// The parameter.
        argument: &'static str,
        /// What is accepted.
        expected: &'static str,
        /// What was sent, as JSON.
        got: String,
    },
    /// A node name given as a placeholder, which the symbolic model (and the executor) cannot
    /// check.
    #[error(
        "the argument `{argument}` of {tool} is the placeholder {value:?}, but node names must be written out; decide the name from the scene graph (use the VLM only to look)"
    )]
    PlaceholderAsName {
        /// The tool.
        tool: ToolName,
        /// The parameter.
        argument: &'static str,
        /// The value given.
        value: String,
    },
    /// A placeholder names this step, a later one, or step 0.
    #[error(
        "the placeholder {{{{step_{referenced}}}}} at step {at_step} does not refer to an earlier step; a placeholder may only name a step before it"
    )]
    PlaceholderNotEarlier {
        /// The step named.
        referenced: usize,
        /// The step holding the placeholder.
        at_step: usize,
    },
    /// Coordinates taken from a step whose result is not a point.
    #[error(
        "step {referenced} ({tool}) returns no [x, y, z]; coordinates come from get_a_specific_coordinate_point_using_vlm or get_current_position_of_visible_apriltags (a scan writes coordinates into the scene graph by itself)"
    )]
    PlaceholderNotAPoint {
        /// The step named.
        referenced: usize,
        /// Its tool.
        tool: ToolName,
    },
    /// Coordinates taken from an AprilTag detection in which the node's tag was covered.
    #[error(
        "`{node}` was covered or hidden when the AprilTags were read at step {referenced}, so its tag was not seen; read the tags again once nothing lies on it"
    )]
    NotVisibleToTags {
        /// The node.
        node: String,
        /// The AprilTag step.
        referenced: usize,
    },
    /// A name that is no node of the scene graph.
    #[error("there is no node `{name}` in the scene graph{}; use a node name exactly as the scene graph spells it, or add the node first", did_you_mean(.closest))]
    UnknownNode {
        /// The name given.
        name: String,
        /// Existing names close to it.
        closest: Vec<String>,
    },
    /// Pick while already holding something.
    #[error("the gripper already holds `{holding}`; place it before picking anything else")]
    HandFull {
        /// The held object.
        holding: String,
    },
    /// Place with an empty gripper.
    #[error("the gripper is empty, so there is nothing to place; pick an object first")]
    HandEmpty,
    /// Pick of a node without the `pickable` affordance.
    #[error("`{node}` cannot be picked: its affordance is [{}], without \"pickable\"", .affordance.join(", "))]
    NotPickable {
        /// The node.
        node: String,
        /// Its affordances.
        affordance: Vec<String>,
    },
    /// Pick of an object that has something resting on or in it.
    #[error("`{node}` cannot be picked while {} {} on or in it; move {} first", names(.on_top), rest_verb(.on_top), names(.on_top))]
    Covered {
        /// The node.
        node: String,
        /// What rests on or in it.
        on_top: Vec<String>,
    },
    /// Pick of (or place onto) something inside a closed container.
    #[error(
        "`{node}` is inside `{container}`, which `{lid}` closes; take the lid off (pick `{lid}` and place it somewhere else) first"
    )]
    InsideClosedContainer {
        /// The node.
        node: String,
        /// The closed container.
        container: String,
        /// Its lid.
        lid: String,
    },
    /// A node without coordinates used where coordinates are needed.
    #[error(
        "`{node}` has no coordinates yet, so {tool} cannot reach it; localise it first (scan it, or write a point query's or the AprilTags' result into its coordinates)"
    )]
    NotLocalised {
        /// The node.
        node: String,
        /// The tool that needed them.
        tool: ToolName,
    },
    /// A node that moved since it was last localised.
    #[error(
        "`{node}` was moved {} and not localised since, so its coordinates are out of date and {tool} would go to where it was; update its coordinates (scan it, or write a new point query's or AprilTag result into them) first",
        moved_when(*.moved_at_step)
    )]
    StaleCoordinates {
        /// The node.
        node: String,
        /// The step that moved it (0: before the plan).
        moved_at_step: usize,
        /// The tool that needed them.
        tool: ToolName,
    },
    /// Place onto the held object itself.
    #[error("`{node}` is the object in the gripper; it cannot be placed onto itself")]
    PlaceOntoHeld {
        /// The node.
        node: String,
    },
    /// Place onto the table or workspace as a whole.
    #[error(
        "`{node}` has no coordinates of its own; to put something on it, get a free point with get_a_specific_coordinate_point_using_vlm, add it as a node with add_object_to_scenegraph, and place at that node"
    )]
    NeedsPoint {
        /// The table or workspace.
        node: String,
    },
    /// Place into a closed container.
    #[error("`{container}` is closed by `{lid}`; take the lid off before putting anything in it")]
    ContainerClosed {
        /// The container.
        container: String,
        /// Its lid.
        lid: String,
    },
    /// Place onto a support (not a container) that already carries something.
    #[error(
        "`{support}` already has `{top}` on top; place onto the object that will be underneath (`{top}`), not onto `{support}`"
    )]
    SupportOccupied {
        /// The support named.
        support: String,
        /// The top of the stack on it.
        top: String,
    },
    /// Place at a point where an earlier place left an object.
    #[error("`{point}` is taken: `{by}` was put there; get another free point for this object")]
    PointOccupied {
        /// The point node.
        point: String,
        /// What lies there.
        by: String,
    },
    /// A camera tool while holding an object.
    #[error(
        "{tool} uses the wrist camera, which `{holding}` in the gripper blocks; never use the camera between pick_object and place_object: place `{holding}` first"
    )]
    CameraWhileHolding {
        /// The camera tool.
        tool: ToolName,
        /// The held object.
        holding: String,
    },
    /// Scan of an object the camera cannot see.
    #[error(
        "`{node}` is inside `{container}`, closed by `{lid}`, where the camera cannot see it; take the lid off before scanning it"
    )]
    HiddenFromCamera {
        /// The node.
        node: String,
        /// The closed container.
        container: String,
        /// Its lid.
        lid: String,
    },
    /// Scan of something that is no distinct object.
    #[error("`{node}` cannot be scanned: {reason}")]
    NotScannable {
        /// The node.
        node: String,
        /// Why, and what to do instead.
        reason: &'static str,
    },
    /// The scene graph refused an edit.
    #[error("{tool} was refused: {message}")]
    EditRejected {
        /// The tool.
        tool: ToolName,
        /// The scene graph's answer.
        message: String,
    },
    /// A disc put onto a smaller disc.
    #[error(
        "this puts `{disc}` onto the smaller `{onto}`, which the Tower of Hanoi forbids; a disc may only rest on a base or a larger disc"
    )]
    HanoiRuleBroken {
        /// The disc placed.
        disc: String,
        /// The smaller disc under it.
        onto: String,
    },
    /// The plan ends with an object still in the gripper.
    #[error("the plan ends with `{holding}` still in the gripper; place it")]
    EndsHolding {
        /// The held object.
        holding: String,
    },
}

fn moved_when(step: usize) -> String {
    match step {
        0 => "before this plan".to_owned(),
        step => format!("at step {step}"),
    }
}

fn list(tools: &[ToolName]) -> String {
    tools
        .iter()
        .map(|tool| tool.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

fn did_you_mean(closest: &[String]) -> String {
    match closest {
        [] => String::new(),
        names => format!(" (did you mean `{}`?)", names.join("` or `")),
    }
}

fn names(names: &[String]) -> String {
    names
        .iter()
        .map(|name| format!("`{name}`"))
        .collect::<Vec<_>>()
        .join(", ")
}

fn rest_verb(names: &[String]) -> &'static str {
    if names.len() == 1 { "rests" } else { "rest" }
}

/// The violations of a plan, one per line as `step N: ...`, for a repair prompt.
pub struct ViolationList<'a>(pub &'a [(usize, Violation)]);

impl fmt::Display for ViolationList<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (step, violation) in self.0 {
            writeln!(f, "step {step}: {violation}")?;
        }
        Ok(())
    }
}
