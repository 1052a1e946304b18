//! The rules of the tools, in one place: what each tool needs and what it changes, over the scene
//! graph, without a robot, a camera or numbers.
//!
//! This is the only code that states a tool's preconditions and effects. It answers two
//! questions for one step on one state: *may it run, and if not, why*
//! ([`SymbolicState::check`], a [`Violation`] written for the model), and *what is true
//! afterwards* ([`SymbolicState::observe`], given what the robot and the camera reported, or
//! [`SymbolicState::apply`], predicting that the step did what it was asked). The plan verifier
//! ([`crate::verify()`]) and the symbolic planner run plans through it; the interaction layer's
//! toolbox keeps a live state in step with reality and refuses every call it refuses, before
//! anything moves.
//!
//! - [`state`]: the state, the node classes (lid, container, pickable, location point), one step
//!   checked and applied, and the turn rule (one pick or place per model turn);
//! - [`args`]: reading arguments and resolving node names, the same for every caller;
//! - [`pick`], [`place`]: the movements;
//! - [`perceive`]: the camera tools (scan, point query, VQA, AprilTags);
//! - [`edit`]: the scene-graph tools and what writing coordinates means.
//!
//! A [`SymbolicState`] is a scene graph plus what the tools' rules depend on: the object in the
//! gripper, where every body physically rests, which nodes have up-to-date coordinates, which
//! objects were put at which point, and the result of every step so far (for `{{step_N}}`
//! placeholders). [`SymbolicState::apply`] checks one tool call's preconditions and, when they
//! hold, applies its effects.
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
//! - **Names.** A node name in an argument is the node's name exactly, or the same after case,
//!   surrounding space and the separators ` `/`-`/`_` are evened out (`Red Onion` is `red_onion`);
//!   anything else is an unknown node, answered with the closest names.
//! - **Live calls.** In a live state ([`SymbolicState::live`], the toolbox's) a call's arguments
//!   are values: a `{{step_N}}` placeholder, which only plans may hold, is refused.
//! - **Turns.** One pick or place per model turn, so that its result is read before the next; a
//!   plan step is a turn of its own.

pub mod args;
pub mod edit;
pub mod perceive;
pub mod pick;
pub mod place;
pub mod state;
#[cfg(test)]
mod tests;

pub use state::{
    CoordinateSource, Effects, Localisation, Observed, StepValue, SymbolicState, is_container,
    is_lid, is_pickable, offered,
};
