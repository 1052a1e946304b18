//! The planner prompt: what the reasoning model is told, in our words with the paper's rules.
//!
//! The paper sends the reasoning model one prompt with its role, numbered rules, the user's
//! request, the available tools and the scene graph, in two variants: the default one and one for
//! the AprilTag experiment (Exp. II-B). [`PlannerPrompt`] renders both as a system message (role,
//! rules, answer format) and a user message (request, tools, scene graph), and adds what our plan
//! format needs: the JSON answer shape and the `{{step_N}}` placeholders.

use graspgraph_providers::Message;
use graspgraph_scene_graph::SceneGraph;

use crate::tools::description;
use graspgraph_types::{ToolName, ToolSet};

/// Which of the paper's two planner prompts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PromptVariant {
    /// The prompt of every experiment but II-B: VLM perception.
    Default,
    /// The prompt of Exp. II-B: localisation by AprilTags.
    AprilTag,
}

impl PromptVariant {
    /// The variant that fits the offered tools: AprilTag when the AprilTag tool is offered without
    /// the VLM's localisation tools, else the default.
    pub fn for_tools(tools: &ToolSet) -> Self {
        let vlm_localisation = tools.contains(ToolName::ScanAndUpdateCoordinatesInSceneGraph)
            || tools.contains(ToolName::GetASpecificCoordinatePointUsingVlm);
        if tools.contains(ToolName::GetCurrentPositionOfVisibleApriltags) && !vlm_localisation {
            PromptVariant::AprilTag
        } else {
            PromptVariant::Default
        }
    }
}

/// How the scene graph is shown to the model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GraphRendering {
    /// The paper's pretty JSON.
    #[default]
    Json,
    /// The scene graph crate's compact text (about half the tokens).
    Compact,
}

/// Everything the planner prompt is made of.
#[derive(Debug, Clone, Copy)]
pub struct PlannerPrompt<'a> {
    /// The user's request, as the user said it.
    pub request: &'a str,
    /// The tools the executor may call.
    pub tools: &'a ToolSet,
    /// The current scene graph.
    pub graph: &'a SceneGraph,
    /// Which variant of the rules.
    pub variant: PromptVariant,
    /// How the scene graph is shown.
    pub rendering: GraphRendering,
}

const ROLE: &str = "You are the planner of a robotic arm (a UR10e with a two-finger gripper and a \
camera on its wrist) working on a table. Write the complete sequence of tool calls that achieves \
the user's request. Another model will execute your plan step by step exactly as written, so \
leave nothing out and do not stop before the request is fulfilled.";

/// The default rules; a rule about a tool is left out when the tool is not offered.
const DEFAULT_RULES: [(Option<ToolName>, &str); 9] = [
    (
        None,
        "Moving an object (pick or place) leaves its coordinates in the scene graph out of date. Before you pick it again, or place anything onto it, update its coordinates; otherwise the robot goes to where the object used to be.",
    ),
    (
        Some(ToolName::ScanAndUpdateCoordinatesInSceneGraph),
        "Scanning is slow. Localise a moved object again only if you will handle it again (or put something on it).",
    ),
    (
        None,
        "Keep the scene graph up to date as you go (for example, edit a container's contains after putting something in it), but do not spend scans on new positions of objects you will not touch again.",
    ),
    (
        None,
        "STRICT: never use a camera tool ({camera_tools}) between pick_object and place_object. The object in the gripper blocks the camera; place it first.",
    ),
    (
        None,
        "When an argument depends on the result of an earlier step, write the placeholder {{step_N}}, where N is that step's number counting from 1: for example \"coordinates\": \"{{step_3}}\" after a point query at step 3. {{step_N.field}} takes one field of a result.",
    ),
    (
        None,
        "You reason far better than the vision-language model. Use it only as your eyes, to see what is there and where; never ask it to decide, plan, reason or recall knowledge.",
    ),
    (
        Some(ToolName::ScanAndUpdateCoordinatesInSceneGraph),
        "When you scan, name every visible object you will need in a single call: each scan moves the camera to several vantage points.",
    ),
    (
        None,
        "Use node names exactly as the scene graph spells them. To put something on the table, first get a free point with get_a_specific_coordinate_point_using_vlm, add it with add_object_to_scenegraph (affordance [\"location\"], coordinates \"{{step_N}}\"), then place at that node.",
    ),
    (
        None,
        "A container whose contains lists a lid is closed: what is inside cannot be seen, picked or scanned, and nothing can go in. Open it by moving the lid to a free point first, and close it again by placing the lid on it when asked.",
    ),
];

/// The AprilTag rules (Exp. II-B).
const APRILTAG_RULES: [(Option<ToolName>, &str); 6] = [
    (
        None,
        "Moving an object (pick or place) leaves its coordinates in the scene graph out of date. Before you pick it again, or place anything onto it, update its coordinates; otherwise the robot goes to where the object used to be.",
    ),
    (
        None,
        "STRICT: never call get_current_position_of_visible_apriltags between pick_object and place_object. The object in the gripper blocks the camera's view; call it only with an empty gripper.",
    ),
    (
        None,
        "get_current_position_of_visible_apriltags gives the latest positions of the visible tags. Write the positions you need into the nodes' coordinates with edit_scenegraph, so that pick and place use them; the tag of tag ID k is the field tag_k of the result, as in \"value\": \"{{step_N.tag_k}}\".",
    ),
    (
        None,
        "When an argument depends on the result of an earlier step, write the placeholder {{step_N}}, where N is that step's number counting from 1; {{step_N.field}} takes one field of a result.",
    ),
    (
        None,
        "The camera sees the table from the top, so a tag is seen only when nothing covers it. Do not try to localise an object that something rests on.",
    ),
    (
        None,
        "When you place, name the object that will be underneath the held one (the top of the stack you are placing onto), not a base such as base_1, base_2 or base_3, unless you are placing directly on an empty base.",
    ),
];

const ANSWER_FORMAT: &str = "Answer with the plan as JSON and nothing else:\n\
{\"steps\": [{\"tool\": \"<tool name>\", \"arguments\": {<every argument of the tool>}, \"why\": \"<one short reason>\"}, ...]}\n\
Each step is one call of one of the tools listed below. Do not call plan_using_advanced_llm.";

/// A worked example: a request on [`EXAMPLE_GRAPH`] and a good plan for it.
struct Example {
    request: &'static str,
    plan: &'static str,
}

/// The small scene of the worked examples (not one of the scenarios).
const EXAMPLE_GRAPH: &str = r#"{"workspace": {"affordance": ["None"], "contains": ["table"], "position_in_cartesian_space": "irrelevant", "things_to_know": "None", "coordinates": []}, "table": {"affordance": ["fixed in space"], "contains": ["banana", "mug", "bowl"], "position_in_cartesian_space": "irrelevant", "things_to_know": "None", "coordinates": []}, "banana": {"affordance": ["pickable", "edible"], "contains": [], "position_in_cartesian_space": "centroid_can_be_obtained", "things_to_know": "A yellow banana.", "coordinates": []}, "mug": {"affordance": ["pickable"], "contains": [], "position_in_cartesian_space": "centroid_can_be_obtained", "things_to_know": "A white mug.", "coordinates": []}, "bowl": {"affordance": ["pickable", "container"], "contains": [], "position_in_cartesian_space": "centroid_can_be_obtained", "things_to_know": "A wide blue bowl.", "coordinates": []}}"#;

/// Two patterns of the default variant: a place found by a point query, and a container.
const DEFAULT_EXAMPLES: [Example; 2] = [
    Example {
        request: "Move the banana next to the mug",
        plan: r#"{"steps": [{"tool": "get_a_specific_coordinate_point_using_vlm", "arguments": {"prompt_to_vlm": "a free spot on the table next to the mug"}, "why": "find where the banana goes"}, {"tool": "add_object_to_scenegraph", "arguments": {"object_name": "spot_next_to_mug", "affordance": ["location"], "position_in_cartesian_space": "Position is explicitly defined", "things_to_know": "A free spot next to the mug.", "coordinates": "{{step_1}}", "contains": []}, "why": "a node to place at"}, {"tool": "scan_and_update_coordinates_in_scene_graph", "arguments": {"targets_to_scan": ["banana"]}, "why": "the banana has no coordinates"}, {"tool": "pick_object", "arguments": {"object_name": "banana"}, "why": "take the banana"}, {"tool": "place_object", "arguments": {"place_position_name": "spot_next_to_mug"}, "why": "put it next to the mug"}, {"tool": "edit_scenegraph", "arguments": {"node_name": "banana", "attribute_name": "coordinates", "value": "{{step_1}}"}, "why": "record where the banana is now"}]}"#,
    },
    Example {
        request: "Put the banana in the bowl",
        plan: r#"{"steps": [{"tool": "scan_and_update_coordinates_in_scene_graph", "arguments": {"targets_to_scan": ["banana", "bowl"]}, "why": "both need coordinates"}, {"tool": "pick_object", "arguments": {"object_name": "banana"}, "why": "take the banana"}, {"tool": "place_object", "arguments": {"place_position_name": "bowl"}, "why": "put it into the bowl"}, {"tool": "edit_scenegraph", "arguments": {"node_name": "bowl", "attribute_name": "contains", "value": ["banana"]}, "why": "the bowl now holds the banana"}]}"#,
    },
];

impl PlannerPrompt<'_> {
    /// The role, the rules of the variant and the answer format.
    pub fn system(&self) -> String {
        let camera_tools: Vec<&str> = self
            .tools
            .iter()
            .filter(|tool| tool.uses_camera())
            .map(ToolName::as_str)
            .collect();
        let rules: &[(Option<ToolName>, &str)] = match self.variant {
            PromptVariant::Default => &DEFAULT_RULES,
            PromptVariant::AprilTag => &APRILTAG_RULES,
        };
        let mut out = format!("{ROLE}\n\nRules:\n");
        let offered = rules
            .iter()
            .filter(|(needs, _)| needs.is_none_or(|tool| self.tools.contains(tool)));
        for (index, (_, rule)) in offered.enumerate() {
            let rule = rule.replace("{camera_tools}", &camera_tools.join(", "));
            out.push_str(&format!("{}. {rule}\n", index + 1));
        }
        out.push('\n');
        out.push_str(ANSWER_FORMAT);
        out.push('\n');
        out
    }

    /// The request, the tools with their descriptions, and the scene graph.
    pub fn user(&self) -> String {
        let mut out = format!("User request: {}\n\nTools:\n", self.request.trim());
        for tool in self
            .tools
            .iter()
            .filter(|tool| *tool != ToolName::PlanUsingAdvancedLlm)
        {
            out.push_str(&format!(
                "- {tool}({}): {}\n",
                tool.parameters().join(", "),
                description(tool)
            ));
        }
        out.push_str("\nThe scene graph as it is now:\n");
        match self.rendering {
            GraphRendering::Json => out.push_str(&self.graph.to_json_pretty()),
            GraphRendering::Compact => out.push_str(&self.graph.to_compact_text()),
        }
        if !out.ends_with('\n') {
            out.push('\n');
        }
        out
    }

    /// The system message, the worked examples of the variant (a request on a small scene of
    /// its own and a good plan for it, as earlier turns) and the user message.
    pub fn messages(&self) -> Vec<Message> {
        let mut messages = vec![Message::system(self.system())];
        if self.variant == PromptVariant::Default {
            for example in DEFAULT_EXAMPLES {
                messages.push(Message::user(format!(
                    "User request: {}\n\nThe scene graph as it is now:\n{}\n",
                    example.request, EXAMPLE_GRAPH
                )));
                messages.push(Message::assistant(example.plan));
            }
        }
        messages.push(Message::user(self.user()));
        messages
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::{exp3a, hanoi};

    #[test]
    fn the_variant_follows_the_tools() {
        assert_eq!(
            PromptVariant::for_tools(&ToolSet::apriltag()),
            PromptVariant::AprilTag
        );
        assert_eq!(
            PromptVariant::for_tools(&ToolSet::vlm()),
            PromptVariant::Default
        );
        assert_eq!(
            PromptVariant::for_tools(&ToolSet::all()),
            PromptVariant::Default
        );
    }

    #[test]
    fn default_prompt_snapshot() {
        let state = exp3a();
        let prompt = PlannerPrompt {
            request: "Put the objects into boxes in an organized manner.",
            tools: &ToolSet::vlm(),
            graph: state.graph(),
            variant: PromptVariant::Default,
            rendering: GraphRendering::Compact,
        };
        insta::assert_snapshot!("default_system", prompt.system());
        // The scene graph's own rendering is the scene graph crate's to snapshot.
        let user = prompt.user();
        let (head, graph) = user
            .split_once("\nThe scene graph as it is now:\n")
            .expect("the user message shows the graph last");
        insta::assert_snapshot!("default_user", head);
        assert_eq!(graph, state.graph().to_compact_text());
    }

    #[test]
    fn apriltag_prompt_snapshot() {
        let state = hanoi();
        let prompt = PlannerPrompt {
            request: "Solve the Tower of Hanoi: move all the discs from base_1 to base_3",
            tools: &ToolSet::apriltag(),
            graph: state.graph(),
            variant: PromptVariant::AprilTag,
            rendering: GraphRendering::Json,
        };
        insta::assert_snapshot!("apriltag_system", prompt.system());
        let user = prompt.user();
        assert!(user.contains("- get_current_position_of_visible_apriltags(trigger): "));
        assert!(!user.contains("plan_using_advanced_llm("));
        assert!(!user.contains("scan_and_update_coordinates_in_scene_graph("));
        assert!(user.contains("\"disc_1\": {"));
    }

    #[test]
    fn the_camera_rule_lists_the_offered_camera_tools() {
        let state = exp3a();
        let prompt = PlannerPrompt {
            request: "Stack the blocks",
            tools: &ToolSet::points_only(),
            graph: state.graph(),
            variant: PromptVariant::Default,
            rendering: GraphRendering::Json,
        };
        let system = prompt.system();
        assert!(system.contains(
            "never use a camera tool (ask_vqa_vlm, get_a_specific_coordinate_point_using_vlm)"
        ));
        assert!(!system.contains("When you scan"));
        let messages = prompt.messages();
        assert_eq!(messages.len(), 2 + 2 * DEFAULT_EXAMPLES.len());
        assert!(
            messages
                .last()
                .expect("the request")
                .text_content()
                .starts_with("User request: Stack the blocks")
        );
    }
}
