//! The paper's nine tools: one table of their names, parameters and what each one does to the
//! robot, read by every layer (the models' descriptions live in the cognitive layer); the
//! selection a scenario offers ([`ToolSet`]); and a typed call of one ([`ToolCall`]).

use std::collections::BTreeSet;
use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

/// One of the paper's tools.
///
/// Names and parameter names are exactly the paper's, so its prompts and plans carry over. The
/// declaration order is the paper's order; tool lists are shown in it.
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

    /// Whether the tool moves an object: pick or place (one such movement per model turn).
    pub fn moves_object(self) -> bool {
        matches!(self, ToolName::PickObject | ToolName::PlaceObject)
    }

    /// Whether the tool moves the arm at all: a pick or place, or the camera taken to its
    /// vantage points. Nothing of the kind runs before the user confirmed a plan.
    pub fn moves_robot(self) -> bool {
        self.moves_object() || self.uses_camera()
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

    /// The offered tools' names, comma-separated, in the paper's order.
    pub fn names(&self) -> String {
        self.iter()
            .map(ToolName::as_str)
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// One call of a tool with its arguments by parameter name, as a reference plan or a model
/// writes it. In files the tool is the field `name`: `{"name": "pick_object", "arguments":
/// {"object_name": "orange"}}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ToolCall {
    /// The tool.
    #[serde(rename = "name")]
    pub tool: ToolName,
    /// Its arguments; a string may hold `{{step_N}}` placeholders for earlier results.
    #[serde(default)]
    pub arguments: Map<String, Value>,
}

impl ToolCall {
    /// A call of `tool`; anything but a JSON object gives no arguments.
    pub fn new(tool: ToolName, arguments: Value) -> Self {
        let arguments = match arguments {
            Value::Object(map) => map,
            _ => Map::new(),
        };
        Self { tool, arguments }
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
            ToolName::EditScenegraph.parameters(),
            &["node_name", "attribute_name", "value"]
        );
        assert!(ToolName::AskVqaVlm.moves_robot() && !ToolName::AskVqaVlm.moves_object());
        assert!(!ToolName::EditScenegraph.moves_robot());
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
    fn scenario_selections() {
        let apriltag = ToolSet::apriltag();
        assert!(apriltag.contains(ToolName::GetCurrentPositionOfVisibleApriltags));
        assert!(!apriltag.contains(ToolName::GetASpecificCoordinatePointUsingVlm));
        assert!(!apriltag.contains(ToolName::ScanAndUpdateCoordinatesInSceneGraph));
        assert!(!apriltag.contains(ToolName::AskVqaVlm));
        let points = ToolSet::points_only();
        assert!(points.contains(ToolName::GetASpecificCoordinatePointUsingVlm));
        assert!(!points.contains(ToolName::ScanAndUpdateCoordinatesInSceneGraph));
        assert_eq!(ToolSet::vlm().iter().count(), 8);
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

    #[test]
    fn a_call_reads_as_files_write_it() {
        let call: ToolCall = serde_json::from_str(
            r#"{"name": "pick_object", "arguments": {"object_name": "orange"}}"#,
        )
        .expect("a valid call");
        assert_eq!(call.tool, ToolName::PickObject);
        assert_eq!(call.arguments["object_name"], "orange");
        let unknown =
            serde_json::from_str::<ToolCall>(r#"{"name": "teleport"}"#).expect_err("no such tool");
        assert!(unknown.to_string().contains("teleport"), "{unknown}");
    }
}
