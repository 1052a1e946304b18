//! What the models read of the paper's nine tools: our descriptions, carrying the paper's rules,
//! and the argument schemas.
//!
//! The tools themselves ([`ToolName`], [`ToolSet`]) are the shared types' one table. The
//! descriptions carry the paper's rules (no camera between pick and place, names as the scene graph
//! spells them, top-view camera, scan many objects at once); the rules themselves are code, in
//! [`crate::rules`]. [`tool_specs`] turns a selection into the [`ToolSpec`]s a provider sends;
//! wherever a parameter names a node, its schema lists the current scene graph's node names as an
//! `enum`, so that a constrained decoder cannot invent a name.

use graspgraph_providers::ToolSpec;
use graspgraph_types::{ToolName, ToolSet};
use serde_json::{Value, json};

/// The description the models read, in our words with the paper's rules.
pub fn description(tool: ToolName) -> &'static str {
    match tool {
        ToolName::PickObject => {
            "Moves the arm to an object and grasps it. `object_name` must be exactly the name \
             of a node in the scene graph, and that node must have up-to-date coordinates: an \
             object that was moved since it was last localised must be localised again first. \
             The gripper must be empty, nothing may rest on the object, and it must not be \
             inside a closed container (take the lid off first)."
        }
        ToolName::PlaceObject => {
            "Puts the object held in the gripper down at a named place: into a container, onto \
             the top object of a stack, onto a base, or at a point on the table that has its own \
             node. `place_position_name` must be exactly the name of a scene-graph node with \
             up-to-date coordinates. The table itself has no coordinates: to put something on \
             the table, get a free point with get_a_specific_coordinate_point_using_vlm, add it \
             to the scene graph as a node, and place there. Only possible while holding an \
             object."
        }
        ToolName::AskVqaVlm => {
            "Asks the vision-language model one question about a new top-view photo of the \
             workspace and returns its answer as text. It keeps no memory between questions, so \
             make every question self-contained. Use it to look, not to reason. The camera is on \
             the wrist: never call this between pick_object and place_object."
        }
        ToolName::ScanAndUpdateCoordinatesInSceneGraph => {
            "Localises the named objects with the wrist camera from several vantage points and \
             writes their centroid coordinates into their scene-graph nodes by itself. Each call \
             visits several vantage points and takes time, so name every visible object you \
             will need in one call. It finds distinct, visible objects only: not points on the \
             table, and not objects hidden inside a closed container. The camera needs a clear \
             view: never call this between pick_object and place_object."
        }
        ToolName::GetASpecificCoordinatePointUsingVlm => {
            "Takes a top-view photo of the workspace and has the vision-language model point at \
             what you describe, e.g. a free spot on the table between two objects. Returns the \
             point as [x, y, z] in metres in the robot's base frame. It does not change the \
             scene graph: add or update a node with the point yourself. Keep the prompt short \
             and describe only the place; do not ask for coordinates or a format. Never call \
             this between pick_object and place_object: the held object blocks the camera."
        }
        ToolName::GetCurrentPositionOfVisibleApriltags => {
            "Takes a top-down photo and returns the tag ID and [x, y, z] position in metres of \
             every AprilTag the camera can see. A tag under another object is not seen, so do \
             not expect positions of covered objects. It does not change the scene graph: write \
             the positions you need into the nodes yourself. Never call this between \
             pick_object and place_object."
        }
        ToolName::AddObjectToScenegraph => {
            "Adds a new node to the scene graph, e.g. a point on the table returned by \
             get_a_specific_coordinate_point_using_vlm, so that place_object can use it by \
             name. `coordinates` is [x, y, z] in metres, or [] when unknown; `contains` lists \
             existing nodes inside it (usually []). A node that marks a place rather than an \
             object gets the affordance [\"location\"]."
        }
        ToolName::EditScenegraph => {
            "Changes one attribute of a node that is already in the scene graph: \
             `attribute_name` is affordance, contains, position_in_cartesian_space, \
             things_to_know or coordinates, and `value` is its new value (a list of node names \
             for contains, [x, y, z] or [] for coordinates, text for the text attributes). Use \
             it to record where things went and coordinates a perception tool returned."
        }
        ToolName::PlanUsingAdvancedLlm => {
            "Sends the user's request to the planning model, which sees the scene graph and \
             these tools and returns a complete, ordered plan of tool calls. Pass the request as \
             the user said it, then follow the plan step by step."
        }
    }
}

/// The JSON schema of the tool's arguments object. `node_names` fills the `enum` of every
/// parameter that names an existing node; when it is empty, those parameters are plain strings.
pub fn parameters_schema(tool: ToolName, node_names: &[&str]) -> Value {
    let node = |what: &str| {
        let mut schema = json!({"type": "string", "description": what});
        if !node_names.is_empty() {
            schema["enum"] = json!(node_names);
        }
        schema
    };
    let text = |what: &str| json!({"type": "string", "description": what});
    let properties = match tool {
        ToolName::PickObject => json!({
            "object_name": node("Name of the object to pick, exactly as in the scene graph.")
        }),
        ToolName::PlaceObject => json!({
            "place_position_name": node(
                "Name of the node to place the held object at, exactly as in the scene graph."
            )
        }),
        ToolName::AskVqaVlm => json!({
            "query_to_vlm": text("One self-contained question about what the camera sees.")
        }),
        ToolName::ScanAndUpdateCoordinatesInSceneGraph => json!({
            "targets_to_scan": {
                "type": "array",
                "description": "Names of the visible objects to localise, all at once.",
                "items": node("An object's node name."),
                "minItems": 1
            }
        }),
        ToolName::GetASpecificCoordinatePointUsingVlm => json!({
            "prompt_to_vlm": text("A short description of the point, e.g. `free spot between the apple and the yarn`.")
        }),
        ToolName::GetCurrentPositionOfVisibleApriltags => json!({
            "trigger": {"type": "boolean", "description": "Always true."}
        }),
        ToolName::AddObjectToScenegraph => json!({
            "object_name": text("Name of the new node, unique in the scene graph."),
            "affordance": {
                "type": "array",
                "items": {"type": "string"},
                "description": "What can be done with it, e.g. [\"pickable\"], or [\"location\"] for a point."
            },
            "position_in_cartesian_space": text("Where it is, in words."),
            "things_to_know": text("Anything the models should know about it."),
            "coordinates": {
                "type": "array",
                "items": {"type": "number"},
                "description": "[x, y, z] in metres in the robot's base frame, or [] when unknown."
            },
            "contains": {
                "type": "array",
                "items": {"type": "string"},
                "description": "Names of existing nodes inside it (usually [])."
            }
        }),
        ToolName::EditScenegraph => json!({
            "node_name": node("Name of the node to change, exactly as in the scene graph."),
            "attribute_name": {
                "type": "string",
                "enum": ["affordance", "contains", "position_in_cartesian_space", "things_to_know", "coordinates"],
                "description": "The attribute to change."
            },
            "value": {"description": "The attribute's new value."}
        }),
        ToolName::PlanUsingAdvancedLlm => json!({
            "request_from_user": text("The user's request, as the user said it.")
        }),
    };
    json!({
        "type": "object",
        "properties": properties,
        "required": tool.parameters(),
        "additionalProperties": false
    })
}

/// The [`ToolSpec`] a provider sends, with node-name enums from `node_names`.
pub fn spec(tool: ToolName, node_names: &[&str]) -> ToolSpec {
    ToolSpec {
        name: tool.as_str().to_owned(),
        description: description(tool).to_owned(),
        parameters: parameters_schema(tool, node_names),
    }
}

/// The tool specifications for a provider, in the paper's order, with the node names of the
/// current scene graph as the `enum` of every parameter that names a node.
pub fn tool_specs(tools: &ToolSet, node_names: &[&str]) -> Vec<ToolSpec> {
    tools.iter().map(|tool| spec(tool, node_names)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn node_parameters_list_the_graphs_names() {
        let names = ["table", "orange", "large_box"];
        let pick = parameters_schema(ToolName::PickObject, &names);
        assert_eq!(
            pick["properties"]["object_name"]["enum"],
            json!(["table", "orange", "large_box"])
        );
        assert_eq!(pick["required"], json!(["object_name"]));
        let scan = parameters_schema(ToolName::ScanAndUpdateCoordinatesInSceneGraph, &names);
        assert_eq!(
            scan["properties"]["targets_to_scan"]["items"]["enum"],
            json!(names)
        );
        let edit = parameters_schema(ToolName::EditScenegraph, &names);
        assert_eq!(edit["properties"]["node_name"]["enum"], json!(names));
        // A query is free text, never restricted to names.
        let vqa = parameters_schema(ToolName::AskVqaVlm, &names);
        assert!(vqa["properties"]["query_to_vlm"].get("enum").is_none());
        // Without names, node parameters are plain strings.
        let open = parameters_schema(ToolName::PlaceObject, &[]);
        assert!(
            open["properties"]["place_position_name"]
                .get("enum")
                .is_none()
        );
    }

    #[test]
    fn specs_follow_the_selection_in_the_papers_order() {
        let specs = tool_specs(&ToolSet::vlm(), &["orange"]);
        assert_eq!(specs.len(), 8);
        assert_eq!(specs[0].name, "pick_object");
        assert_eq!(specs[7].name, "plan_using_advanced_llm");
    }
}
