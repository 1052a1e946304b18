//! Scene graphs against the simulator's ground truth: which node stands for which body, whether
//! the graph agrees with the world (the paper's Scene Graph Handling), and how a generated
//! initial graph scores.
//!
//! A node stands for a body when it has the body's name or, failing that, one of the body's
//! aliases in snake_case (`ball_of_yarn` for `yarn`): a graph the models wrote names objects as
//! the VLM called them.

use graspgraph_cognitive::rules::is_pickable;
use graspgraph_scene_graph::SceneGraph;
use graspgraph_sim::world::World;
use graspgraph_types::Support;
use serde::Serialize;
use std::collections::BTreeMap;

/// Claimed coordinates count as correct when they lie within this horizontal distance of the
/// body's centroid and within its vertical extent (give or take the same distance): a point
/// query returns a point on the object's surface, not its centroid.
pub const SGH_TOLERANCE_M: f64 = 0.03;

/// Which scene-graph node stands for which body.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct NodeMatch {
    node_of_body: BTreeMap<String, String>,
    body_of_node: BTreeMap<String, String>,
}

impl NodeMatch {
    /// Matches the object nodes of `graph` (not the workspace, not the table) to `world`'s
    /// bodies: same names first, then aliases, each body to one node at most.
    pub fn new(graph: &SceneGraph, world: &World) -> Self {
        let mut matched = Self::default();
        let objects: Vec<&str> = graph.object_names().collect();
        for node in &objects {
            if world.body(node).is_some() {
                matched.pair(node, node);
            }
        }
        for node in &objects {
            if let Some(body) = world.body_named(node)
                && !matched.body_of_node.contains_key(*node)
                && !matched.node_of_body.contains_key(&body.name)
            {
                matched.pair(node, &body.name);
            }
        }
        matched
    }

    fn pair(&mut self, node: &str, body: &str) {
        self.node_of_body.insert(body.to_string(), node.to_string());
        self.body_of_node.insert(node.to_string(), body.to_string());
    }

    /// The node standing for `body`.
    pub fn node_of(&self, body: &str) -> Option<&str> {
        self.node_of_body.get(body).map(String::as_str)
    }

    /// The body `node` stands for.
    pub fn body_of(&self, node: &str) -> Option<&str> {
        self.body_of_node.get(node).map(String::as_str)
    }

    /// `(node, body)` pairs, by node name.
    pub fn pairs(&self) -> impl Iterator<Item = (&str, &str)> {
        self.body_of_node
            .iter()
            .map(|(n, b)| (n.as_str(), b.as_str()))
    }
}

/// Where `graph` disagrees with `world`, one line each: every node that stands for a body must
/// sit in the node of the container the body is in (or of the body it rests on, or in the
/// table), and coordinates it claims must be within [`SGH_TOLERANCE_M`] of the body's centroid.
/// Bodies no node stands for are not judged here (see [`score_generated`]).
pub fn scene_graph_errors(graph: &SceneGraph, world: &World) -> Vec<String> {
    errors_as_matched(graph, world, &NodeMatch::new(graph, world), true)
}

/// Where the graph's containment disagrees with the world's (coordinates not judged), one line
/// each.
pub fn containment_errors(graph: &SceneGraph, world: &World) -> Vec<String> {
    errors_as_matched(graph, world, &NodeMatch::new(graph, world), false)
}

/// [`scene_graph_errors`] with the nodes already matched to the bodies; coordinates judged when
/// `coordinates`.
fn errors_as_matched(
    graph: &SceneGraph,
    world: &World,
    matched: &NodeMatch,
    coordinates: bool,
) -> Vec<String> {
    let mut errors = Vec::new();
    for body in world.bodies() {
        let Some(name) = matched.node_of(&body.name) else {
            continue;
        };
        let Some(node) = graph.node(name) else {
            continue;
        };
        let label = if name == body.name {
            name.to_string()
        } else {
            format!("{name} (body {})", body.name)
        };
        let expected = ground_truth_parent(world, &body.name, matched, graph);
        let actual = graph.parent(name).unwrap_or("(none)");
        if actual != expected {
            errors.push(format!(
                "{label}: scene graph says in '{actual}', world says '{expected}'"
            ));
        }
        if !coordinates {
            continue;
        }
        if let (Some(c), Some(truth), Some(pose)) = (
            node.coordinates,
            world.centroid(&body.name),
            world.pose(&body.name),
        ) {
            let horizontal = (c[0] - truth.x).hypot(c[1] - truth.y);
            let bottom = pose.translation.z;
            let top = bottom + body.shape.height_m();
            let vertical_ok = c[2] >= bottom - SGH_TOLERANCE_M && c[2] <= top + SGH_TOLERANCE_M;
            if horizontal > SGH_TOLERANCE_M || !vertical_ok {
                errors.push(format!(
                    "{label}: coordinates [{:.3}, {:.3}, {:.3}] are {horizontal:.3} m across from the body's centroid (z span {bottom:.3}..{top:.3})",
                    c[0], c[1], c[2]
                ));
            }
        }
    }
    errors
}

/// The node a body's node should sit in: the node of the innermost container the body is
/// inside, else of the body it rests on, else the table (the graph's default container).
fn ground_truth_parent<'g>(
    world: &World,
    body: &str,
    matched: &'g NodeMatch,
    graph: &'g SceneGraph,
) -> &'g str {
    if let Some(node) = world.inside(body).and_then(|c| matched.node_of(c)) {
        return node;
    }
    if let Some(Support::Body(b)) = world.support(body)
        && let Some(node) = matched.node_of(b)
    {
        return node;
    }
    graph.default_container()
}

/// How a generated initial scene graph compares with the world it was generated from.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GraphScore {
    /// `(node, body)` for every node that stands for a body.
    pub matched: Vec<(String, String)>,
    /// Bodies the camera could see (not shut in a closed container) that no node stands for.
    pub missed: Vec<String>,
    /// Object nodes that stand for no body.
    pub invented: Vec<String>,
    /// Matched nodes with coordinates `[]` (the scan did not find them).
    pub unlocated: Vec<String>,
    /// Containment and coordinates that disagree with the world ([`scene_graph_errors`]), and
    /// nodes whose `pickable` affordance differs from the scenario's graph (the tools and the
    /// planner pick only what is marked pickable).
    pub errors: Vec<String>,
}

impl GraphScore {
    /// The fraction of the visible bodies the graph has a node for (1 when there are none).
    pub fn recall(&self) -> f64 {
        fraction(self.matched.len(), self.matched.len() + self.missed.len())
    }

    /// The fraction of the object nodes that stand for a body (1 when there are none).
    pub fn precision(&self) -> f64 {
        fraction(self.matched.len(), self.matched.len() + self.invented.len())
    }

    /// Every visible body has a node with the right container and coordinates, and no node is
    /// invented.
    pub fn correct(&self) -> bool {
        self.missed.is_empty()
            && self.invented.is_empty()
            && self.unlocated.is_empty()
            && self.errors.is_empty()
    }
}

fn fraction(part: usize, whole: usize) -> f64 {
    if whole == 0 {
        1.0
    } else {
        part as f64 / whole as f64
    }
}

/// Scores a generated graph against the world and the scenario's own graph `reference` (whose
/// nodes carry the bodies' names).
pub fn score_generated(graph: &SceneGraph, world: &World, reference: &SceneGraph) -> GraphScore {
    let matched = NodeMatch::new(graph, world);
    let pickable = |g: &SceneGraph, node: &str| g.node(node).is_some_and(is_pickable);
    let mut errors = errors_as_matched(graph, world, &matched, true);
    for (node, body) in matched.pairs() {
        if reference.contains_node(body) && pickable(graph, node) != pickable(reference, body) {
            errors.push(format!(
                "{node}: the affordance says {}pickable, the body is {}",
                if pickable(graph, node) { "" } else { "not " },
                if pickable(reference, body) {
                    "pickable"
                } else {
                    "not pickable"
                }
            ));
        }
    }
    let missed = world
        .bodies()
        .iter()
        .map(|b| b.name.as_str())
        .filter(|b| matched.node_of(b).is_none() && world.shut_in_by(b).is_none())
        .map(str::to_string)
        .collect();
    let invented = graph
        .object_names()
        .filter(|n| matched.body_of(n).is_none())
        .map(str::to_string)
        .collect();
    let unlocated = matched
        .pairs()
        .filter(|(node, _)| graph.node(node).is_some_and(|n| n.coordinates.is_none()))
        .map(|(node, _)| node.to_string())
        .collect();
    GraphScore {
        matched: matched
            .pairs()
            .map(|(n, b)| (n.to_string(), b.to_string()))
            .collect(),
        missed,
        invented,
        unlocated,
        errors,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use graspgraph_sim::scenario::Scenario;

    fn trial(id: &str) -> graspgraph_sim::scenario::Trial {
        Scenario::embedded(id)
            .expect("embedded scenario")
            .trial(0, 5)
            .expect("lays out")
    }

    /// The trial's reference graph with `from` renamed to `to` (containment lists too).
    fn renamed(graph: &SceneGraph, from: &str, to: &str) -> SceneGraph {
        let text = graph
            .to_json_pretty()
            .replace(&format!("\"{from}\""), &format!("\"{to}\""));
        SceneGraph::from_json_str(&text).expect("still a graph")
    }

    #[test]
    fn nodes_named_by_alias_stand_for_their_bodies() {
        let trial = trial("exp1a");
        let graph = renamed(&trial.scene_graph, "yarn", "ball_of_yarn");
        let matched = NodeMatch::new(&graph, &trial.world);
        assert_eq!(matched.node_of("yarn"), Some("ball_of_yarn"));
        assert_eq!(matched.body_of("apple"), Some("apple"));
        assert_eq!(matched.body_of("table"), None);
        let score = score_generated(&graph, &trial.world, &trial.scene_graph);
        assert!(
            score.missed.is_empty() && score.invented.is_empty(),
            "{score:?}"
        );
        assert_eq!(score.recall(), 1.0);
    }

    #[test]
    fn a_generated_graph_is_scored_on_nodes_containment_and_coordinates() {
        let trial = trial("exp3b");
        let world = &trial.world;
        // The reference graph, with a node nobody saw, the lemon out of its box, the orange
        // gone and the apple's coordinates 10 cm off.
        let mut value = trial.scene_graph.to_json_value();
        value
            .as_object_mut()
            .expect("an object")
            .remove("orange")
            .expect("orange is a node");
        for node in value.as_object_mut().expect("an object").values_mut() {
            if let Some(contains) = node["contains"].as_array_mut() {
                contains.retain(|c| c != "orange");
            }
        }
        let mut graph = SceneGraph::from_json_value(&value).expect("still a graph");
        let apple = world.centroid("apple").expect("an apple");
        graph
            .set_coordinates("apple", Some([apple.x + 0.1, apple.y, apple.z]))
            .expect("apple is a node");
        let container = graph.parent("lemon").expect("in something").to_string();
        let table = graph.default_container().to_string();
        graph.move_node("lemon", &table).expect("moves");
        graph
            .add_node(graspgraph_scene_graph::Node::new("coffee_mug"), &table)
            .expect("added");
        graph
            .edit("wrench", "affordance", &serde_json::json!(["tool"]))
            .expect("the wrench is a node");
        let score = score_generated(&graph, world, &trial.scene_graph);
        assert_eq!(score.missed, ["orange"]);
        assert_eq!(score.invented, ["coffee_mug"]);
        let has_error = |wanted: &dyn Fn(&str) -> bool| score.errors.iter().any(|e| wanted(e));
        assert!(
            has_error(&|e| e.starts_with("lemon:") && e.contains(&container)),
            "{:?}",
            score.errors
        );
        assert!(
            has_error(&|e| e.starts_with("apple: coordinates")),
            "{:?}",
            score.errors
        );
        assert!(
            has_error(&|e| e == "wrench: the affordance says not pickable, the body is pickable"),
            "{:?}",
            score.errors
        );
        assert!(!score.correct());
        assert!(score.recall() < 1.0 && score.precision() < 1.0);
        // The reference itself scores full marks where every visible body has coordinates.
        let reference = score_generated(&trial.scene_graph, world, &trial.scene_graph);
        assert!(reference.missed.is_empty() && reference.invented.is_empty());
        assert!(reference.errors.is_empty(), "{:?}", reference.errors);
    }
}
