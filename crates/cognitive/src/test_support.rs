//! Fixture graphs and step builders shared by the unit tests.

use graspgraph_scene_graph::SceneGraph;
use serde_json::{Value, json};

use crate::plan::Step;
use crate::rules::SymbolicState;
use graspgraph_types::ToolName;

/// The paper's initial scene graph of Exp. III-A.
pub(crate) fn exp3a() -> SymbolicState {
    state(include_str!("../tests/fixtures/exp3a_initial.json"))
}

/// Three discs on base_1 of three bases, every coordinate known.
pub(crate) fn hanoi() -> SymbolicState {
    state(include_str!("../tests/fixtures/hanoi.json"))
}

/// A closed toolbox with a lemon inside, an open food box with its lid beside it, a wrench and
/// an apple on the table.
pub(crate) fn closed_toolbox() -> SymbolicState {
    state(include_str!("../tests/fixtures/closed_toolbox.json"))
}

fn state(json: &str) -> SymbolicState {
    SymbolicState::new(SceneGraph::from_json_str(json).expect("test fixtures are valid graphs"))
}

pub(crate) fn pick(object: &str) -> Step {
    Step::new(ToolName::PickObject, json!({"object_name": object}))
}

pub(crate) fn place(target: &str) -> Step {
    Step::new(
        ToolName::PlaceObject,
        json!({"place_position_name": target}),
    )
}

pub(crate) fn scan(targets: &[&str]) -> Step {
    Step::new(
        ToolName::ScanAndUpdateCoordinatesInSceneGraph,
        json!({"targets_to_scan": targets}),
    )
}

pub(crate) fn point(prompt: &str) -> Step {
    Step::new(
        ToolName::GetASpecificCoordinatePointUsingVlm,
        json!({"prompt_to_vlm": prompt}),
    )
}

pub(crate) fn vqa(query: &str) -> Step {
    Step::new(ToolName::AskVqaVlm, json!({"query_to_vlm": query}))
}

pub(crate) fn tags() -> Step {
    Step::new(
        ToolName::GetCurrentPositionOfVisibleApriltags,
        json!({"trigger": true}),
    )
}

pub(crate) fn edit(node: &str, attribute: &str, value: Value) -> Step {
    Step::new(
        ToolName::EditScenegraph,
        json!({"node_name": node, "attribute_name": attribute, "value": value}),
    )
}

/// `add_object_to_scenegraph` of a location point with these coordinates.
pub(crate) fn add_point(name: &str, coordinates: Value) -> Step {
    Step::new(
        ToolName::AddObjectToScenegraph,
        json!({
            "object_name": name,
            "affordance": ["location"],
            "position_in_cartesian_space": "on the table",
            "things_to_know": "A free spot on the table.",
            "coordinates": coordinates,
            "contains": []
        }),
    )
}
