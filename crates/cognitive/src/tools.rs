//! The paper's nine tools: their names, descriptions for the models, argument schemas, and the
//! selection a scenario offers.
//!
//! Names and parameter names are exactly the paper's, so its prompts and plans carry over. The
//! descriptions are ours and carry the paper's rules (no camera between pick and place, names as the
//! scene graph spells them, top-view camera, scan many objects at once). [`ToolSet::tool_specs`]
//! turns a selection into the [`ToolSpec`]s a provider sends; wherever a parameter names a node,
//! its schema lists the current scene graph's node names as an `enum`, so that a constrained
//! decoder cannot invent a name.

use std::collections::BTreeSet;
use std::fmt;
use std::str::FromStr;

use graspgraph_providers::ToolSpec;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

/// One of the paper's tools.
///
/// The declaration order is the paper's order; tool lists are shown in it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ToolName {
    /// `pick_object(object_name)`: grasp a named object.
    PickObject,
    /// `place_object(place_position_name)`: put the held object at a named place.
    PlaceObject,
    /// `ask_vqa_vlm(query_to_vlm)`: one question to the VLM about a top-view photo.
    AskVqaVlm,
    /// `scan_and_update_coordinates_in_scene_graph(targets_to_scan)`: localise named objects.
    ScanAndUpdateCoordinatesInSceneGraph,
    /// `get_a_specific_coordinate_point_using_vlm(prompt_to_vlm)`: a point the VLM points at.
    GetASpecificCoordinatePointUsingVlm,
    /// `get_current_position_of_visible_apriltags(trigger)`: positions of the visible tags.
    GetCurrentPositionOfVisibleApriltags,
    /// `add_object_to_scenegraph(object_name, affordance, position_in_cartesian_space,
    /// things_to_know, coordinates, contains)`: a new node.
    AddObjectToScenegraph,
    /// `edit_scenegraph(node_name, attribute_name, value)`: change one attribute of a node.
    EditScenegraph,
    /// `plan_using_advanced_llm(request_from_user)`: ask the cognitive layer for a plan.
    PlanUsingAdvancedLlm,
}

impl ToolName {
    /// Every tool, in the paper's order.
    pub const ALL: [ToolName; 9] = [
        ToolName::PickObject,
        ToolName::PlaceObject,
        ToolName::AskVqaVlm,
        ToolName::ScanAndUpdateCoordinatesInSceneGraph,
        ToolName::GetASpecificCoordinatePointUsingVlm,
        ToolName::GetCurrentPositionOfVisibleApriltags,
        ToolName::AddObjectToScenegraph,
        ToolName::EditScenegraph,
        ToolName::PlanUsingAdvancedLlm,
    ];

    /// The name as the models write it, e.g. `pick_object`.
    pub fn as_str(self) -> &'static str {
        match self {
            ToolName::PickObject => "pick_object",
            ToolName::PlaceObject => "place_object",
            ToolName::AskVqaVlm => "ask_vqa_vlm",
            ToolName::ScanAndUpdateCoordinatesInSceneGraph => {
                "scan_and_update_coordinates_in_scene_graph"
            }
            ToolName::GetASpecificCoordinatePointUsingVlm => {
                "get_a_specific_coordinate_point_using_vlm"
            }
            ToolName::GetCurrentPositionOfVisibleApriltags => {
                "get_current_position_of_visible_apriltags"
            }
            ToolName::AddObjectToScenegraph => "add_object_to_scenegraph",
            ToolName::EditScenegraph => "edit_scenegraph",
            ToolName::PlanUsingAdvancedLlm => "plan_using_advanced_llm",
        }
    }

    /// The parameter names, in the paper's order.
    pub fn parameters(self) -> &'static [&'static str] {
        match self {
            ToolName::PickObject => &["object_name"],
            ToolName::PlaceObject => &["place_position_name"],
            ToolName::AskVqaVlm => &["query_to_vlm"],
            ToolName::ScanAndUpdateCoordinatesInSceneGraph => &["targets_to_scan"],
            ToolName::GetASpecificCoordinatePointUsingVlm => &["prompt_to_vlm"],
            ToolName::GetCurrentPositionOfVisibleApriltags => &["trigger"],
            ToolName::AddObjectToScenegraph => &[
                "object_name",
                "affordance",
                "position_in_cartesian_space",
                "things_to_know",
                "coordinates",
                "contains",
            ],
            ToolName::EditScenegraph => &["node_name", "attribute_name", "value"],
            ToolName::PlanUsingAdvancedLlm => &["request_from_user"],
        }
    }

    /// Whether the tool takes a photo with the wrist camera, which a held object blocks.
    ///
    /// The VQA tool counts: it looks at a fresh photo as the other perception tools do.
    pub fn uses_camera(self) -> bool {
        matches!(
            self,
            ToolName::AskVqaVlm
                | ToolName::ScanAndUpdateCoordinatesInSceneGraph
                | ToolName::GetASpecificCoordinatePointUsingVlm
                | ToolName::GetCurrentPositionOfVisibleApriltags
        )
    }

    /// Whether the tool moves the robot with an object (pick or place).
    pub fn is_movement(self) -> bool {
        matches!(self, ToolName::PickObject | ToolName::PlaceObject)
    }

    /// The description the models read, in our words with the paper's rules.
    pub fn description(self) -> &'static str {
        match self {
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
    pub fn parameters_schema(self, node_names: &[&str]) -> Value {
        let node = |what: &str| {
            let mut schema = json!({"type": "string", "description": what});
            if !node_names.is_empty() {
                schema["enum"] = json!(node_names);
            }
            schema
        };
        let text = |what: &str| json!({"type": "string", "description": what});
        let properties = match self {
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
            "required": self.parameters(),
            "additionalProperties": false
        })
    }

    /// The [`ToolSpec`] a provider sends, with node-name enums from `node_names`.
    pub fn spec(self, node_names: &[&str]) -> ToolSpec {
        ToolSpec {
            name: self.as_str().to_owned(),
            description: self.description().to_owned(),
            parameters: self.parameters_schema(node_names),
        }
    }
}

impl fmt::Display for ToolName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A name that is none of the paper's tools.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("there is no tool `{name}`{}; the tools are: {}", did_you_mean(.closest), ToolName::ALL.map(ToolName::as_str).join(", "))]
pub struct UnknownTool {
    /// The name given.
    pub name: String,
    /// Tool names close to it, closest first.
    pub closest: Vec<&'static str>,
}

fn did_you_mean(closest: &[&str]) -> String {
    match closest {
        [] => String::new(),
        names => format!(" (did you mean `{}`?)", names.join("` or `")),
    }
}

impl FromStr for ToolName {
    type Err = UnknownTool;

    /// Parses a tool name; surrounding whitespace and backticks are ignored; case matters.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let name = s.trim().trim_matches('`');
        ToolName::ALL
            .into_iter()
            .find(|tool| tool.as_str() == name)
            .ok_or_else(|| UnknownTool {
                name: name.to_owned(),
                closest: closest_tools(name),
            })
    }
}

/// Tool names within a normalised edit similarity of 0.6 of `name`, closest first (at most two).
fn closest_tools(name: &str) -> Vec<&'static str> {
    let lowered = name.to_lowercase();
    let mut scored: Vec<(f64, &'static str)> = ToolName::ALL
        .into_iter()
        .map(|tool| {
            let score = strsim::normalized_levenshtein(&lowered, tool.as_str());
            (score, tool.as_str())
        })
        .filter(|(score, _)| *score >= 0.6)
        .collect();
    scored.sort_by(|a, b| b.0.total_cmp(&a.0));
    scored.into_iter().take(2).map(|(_, name)| name).collect()
}

/// The tools a scenario offers the models; serialised as a list of tool names.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct ToolSet(BTreeSet<ToolName>);

impl ToolSet {
    /// The paper's default selection: everything but the AprilTag tool.
    pub fn vlm() -> Self {
        Self::all().without(ToolName::GetCurrentPositionOfVisibleApriltags)
    }

    /// Exp. II-A's selection: VLM point queries but no scan (points serve for picking too).
    pub fn points_only() -> Self {
        Self::vlm().without(ToolName::ScanAndUpdateCoordinatesInSceneGraph)
    }

    /// Exp. II-B's selection: the AprilTag tool instead of the VLM tools.
    pub fn apriltag() -> Self {
        Self::all()
            .without(ToolName::AskVqaVlm)
            .without(ToolName::ScanAndUpdateCoordinatesInSceneGraph)
            .without(ToolName::GetASpecificCoordinatePointUsingVlm)
    }

    /// All nine tools.
    pub fn all() -> Self {
        Self(ToolName::ALL.into_iter().collect())
    }

    /// Exactly these tools.
    pub fn of(tools: impl IntoIterator<Item = ToolName>) -> Self {
        Self(tools.into_iter().collect())
    }

    /// The tools named, as a scenario file lists them.
    ///
    /// # Errors
    /// [`UnknownTool`] for the first name that is no tool.
    pub fn from_names<S: AsRef<str>>(
        names: impl IntoIterator<Item = S>,
    ) -> Result<Self, UnknownTool> {
        names
            .into_iter()
            .map(|name| name.as_ref().parse())
            .collect::<Result<_, _>>()
            .map(Self)
    }

    /// This selection plus `tool`.
    pub fn with(mut self, tool: ToolName) -> Self {
        self.0.insert(tool);
        self
    }

    /// This selection less `tool`.
    pub fn without(mut self, tool: ToolName) -> Self {
        self.0.remove(&tool);
        self
    }

    /// Whether `tool` is offered.
    pub fn contains(&self, tool: ToolName) -> bool {
        self.0.contains(&tool)
    }

    /// The offered tools, in the paper's order.
    pub fn iter(&self) -> impl Iterator<Item = ToolName> + '_ {
        self.0.iter().copied()
    }

    /// The tool specifications for a provider, in the paper's order, with the node names of the
    /// current scene graph as the `enum` of every parameter that names a node.
    pub fn tool_specs(&self, node_names: &[&str]) -> Vec<ToolSpec> {
        self.iter().map(|tool| tool.spec(node_names)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_parameters_are_the_papers() {
        for tool in ToolName::ALL {
            assert_eq!(tool.as_str().parse::<ToolName>(), Ok(tool));
            assert_eq!(tool.to_string(), tool.as_str());
            let json = serde_json::to_value(tool).expect("a tool name serialises");
            assert_eq!(json, tool.as_str());
        }
        assert_eq!(
            ToolName::AddObjectToScenegraph.parameters(),
            &[
                "object_name",
                "affordance",
                "position_in_cartesian_space",
                "things_to_know",
                "coordinates",
                "contains"
            ]
        );
        assert_eq!(
            ToolName::EditScenegraph.parameters(),
            &["node_name", "attribute_name", "value"]
        );
    }

    #[test]
    fn unknown_tool_suggests_the_closest() {
        let error = "pick_objects".parse::<ToolName>().expect_err("not a tool");
        assert_eq!(error.closest.first(), Some(&"pick_object"));
        assert!(error.to_string().contains("did you mean `pick_object`"));
        let far = "fly_away".parse::<ToolName>().expect_err("not a tool");
        assert!(far.closest.is_empty());
    }

    #[test]
    fn node_parameters_list_the_graphs_names() {
        let names = ["table", "orange", "large_box"];
        let pick = ToolName::PickObject.parameters_schema(&names);
        assert_eq!(
            pick["properties"]["object_name"]["enum"],
            json!(["table", "orange", "large_box"])
        );
        assert_eq!(pick["required"], json!(["object_name"]));
        let scan = ToolName::ScanAndUpdateCoordinatesInSceneGraph.parameters_schema(&names);
        assert_eq!(
            scan["properties"]["targets_to_scan"]["items"]["enum"],
            json!(names)
        );
        let edit = ToolName::EditScenegraph.parameters_schema(&names);
        assert_eq!(edit["properties"]["node_name"]["enum"], json!(names));
        // A query is free text, never restricted to names.
        let vqa = ToolName::AskVqaVlm.parameters_schema(&names);
        assert!(vqa["properties"]["query_to_vlm"].get("enum").is_none());
        // Without names, node parameters are plain strings.
        let open = ToolName::PlaceObject.parameters_schema(&[]);
        assert!(
            open["properties"]["place_position_name"]
                .get("enum")
                .is_none()
        );
    }

    #[test]
    fn scenario_selections() {
        let apriltag = ToolSet::apriltag();
        assert!(apriltag.contains(ToolName::GetCurrentPositionOfVisibleApriltags));
        assert!(!apriltag.contains(ToolName::GetASpecificCoordinatePointUsingVlm));
        assert!(!apriltag.contains(ToolName::ScanAndUpdateCoordinatesInSceneGraph));
        assert!(!apriltag.contains(ToolName::AskVqaVlm));
        let points = ToolSet::points_only();
        assert!(points.contains(ToolName::GetASpecificCoordinatePointUsingVlm));
        assert!(!points.contains(ToolName::ScanAndUpdateCoordinatesInSceneGraph));
        let vlm = ToolSet::vlm();
        assert_eq!(vlm.iter().count(), 8);
        let specs = vlm.tool_specs(&["orange"]);
        assert_eq!(specs.len(), 8);
        assert_eq!(specs[0].name, "pick_object");
        assert_eq!(specs[7].name, "plan_using_advanced_llm");
        let json = serde_json::to_value(&apriltag).expect("serialises");
        assert_eq!(json[0], "pick_object");
        let back: ToolSet = serde_json::from_value(json).expect("deserialises");
        assert_eq!(back, apriltag);
        let named = ToolSet::from_names(["pick_object", "place_object"]).expect("known");
        assert_eq!(
            named,
            ToolSet::of([ToolName::PickObject, ToolName::PlaceObject])
        );
        assert!(ToolSet::from_names(["pick_object", "teleport"]).is_err());
    }
}
