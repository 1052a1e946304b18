//! The scene graph: graspgraph's central knowledge base.
//!
//! In the paper the scene graph holds every object, container and place of the workspace, what
//! can be done with each (`affordance`), what is inside what (`contains`), free-text notes for
//! the models, and centroid coordinates in the robot's base frame. The models read it as JSON and
//! change it through two tools; perception and execution update coordinates and containment.
//!
//! This crate keeps that graph as a validated containment forest rooted at `workspace`:
//! - [`SceneGraph`] reads and writes the paper's JSON format (node order and users' extra
//!   attributes kept), answers containment queries, and is valid by construction;
//! - [`ValidationError`] names the node and field of every problem of a document;
//! - edits with the paper's tool semantics ([`SceneGraph::add_object`], [`SceneGraph::edit`])
//!   accept the JSON forms models send (see [`coerce`]) and are atomic; typed edits
//!   ([`SceneGraph::move_node`], [`SceneGraph::set_coordinates`]) serve perception and execution;
//! - [`JournaledGraph`] records every edit to a JSON Lines file as it happens, rebuilds a graph
//!   by replay and undoes edits ([`journal`]);
//! - [`diff`] lists the changes between two graphs (moves such as `orange: table -> large_box`);
//! - renderings: the paper's pretty JSON, a compact text form for models
//!   ([`SceneGraph::to_compact_text`], about a third of the tokens), a tree for people;
//! - exports: Graphviz DOT and NetworkX node-link JSON.
//!
//! ```
//! use graspgraph_scene_graph::SceneGraph;
//! use serde_json::json;
//!
//! let mut graph = SceneGraph::from_json_str(r#"{
//!   "workspace": {"affordance": ["None"], "contains": ["table"], "position_in_cartesian_space": "irrelevant", "things_to_know": "None", "coordinates": []},
//!   "table": {"affordance": ["fixed in space"], "contains": ["box", "apple"], "position_in_cartesian_space": "irrelevant", "things_to_know": "None", "coordinates": []},
//!   "box": {"affordance": ["pickable"], "contains": [], "position_in_cartesian_space": "Position is explicitly defined", "things_to_know": "None", "coordinates": [0.2, -0.6, 0.15]},
//!   "apple": {"affordance": ["pickable", "edible"], "contains": [], "position_in_cartesian_space": "centroid_can_be_obtained", "things_to_know": "A red apple.", "coordinates": []}
//! }"#)?;
//! assert!(graph.is_inside("apple", "workspace"));
//!
//! // What a model sends to edit_scenegraph: the box now holds the apple.
//! graph.edit("box", "contains", &json!(["apple"]))?;
//! assert_eq!(graph.parent("apple"), Some("box"));
//! assert_eq!(graph.children("table"), vec!["box"]);
//!
//! // A misspelt name is rejected with a suggestion, and the graph is unchanged.
//! let error = graph.edit("aple", "coordinates", &json!("[0.1, 0.2, 0.3]")).expect_err("no node aple");
//! assert!(error.to_string().contains("did you mean `apple`"));
//! # Ok::<(), graspgraph_scene_graph::SceneGraphError>(())
//! ```

pub mod coerce;
mod diff;
mod edit;
mod error;
mod export;
mod graph;
pub mod journal;
mod node;
mod render;
mod strict_json;

pub use diff::{Change, diff};
pub use export::{EdgesKey, NETWORKX_ID_ATTRIBUTE};
pub use journal::{Edit, JournalEntry, JournaledGraph, Origin};
pub use render::COMPACT_LEGEND;

pub use edit::{ADD_OBJECT_ARGUMENTS, DEFAULT_CONTAINER, NodeChange, Patch};
pub use error::{SceneGraphError, ValidationError, ValidationErrors};
pub use graph::{MAX_NAME_CHARS, ROOT, SceneGraph, check_name};
pub use node::{
    AFFORDANCE, CONTAINS, COORDINATES, Node, POSITION_IN_CARTESIAN_SPACE, STANDARD_ATTRIBUTES,
    THINGS_TO_KNOW,
};
