//! Exports for other tools: Graphviz DOT and NetworkX node-link JSON.
//!
//! The paper's implementation keeps its scene graph in NetworkX; [`SceneGraph::to_networkx_json`]
//! writes what `networkx.node_link_data` writes for a `DiGraph` with one edge per containment
//! (container → contained) and every node attribute of the paper's format, so that
//! `networkx.node_link_graph(data)` reads it back. NetworkX renamed the list of edges: releases
//! up to 3.5 write and read `"links"` by default, 3.6 and later `"edges"`. [`EdgesKey::Edges`]
//! (the default) suits current NetworkX; [`EdgesKey::Links`] suits older releases, or pass
//! `edges="links"` to `node_link_graph`.
//!
//! The DOT text is written by hand rather than with `petgraph::dot`, which names vertices by
//! index; here vertices are named by node name, which is what a reader of the picture needs.

use std::fmt::Write as _;

use serde_json::{Map, Value, json};

use crate::graph::SceneGraph;

/// The key under which the node-link JSON lists the edges.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum EdgesKey {
    /// `"edges"`: the default of `node_link_data`/`node_link_graph` from NetworkX 3.6.
    #[default]
    Edges,
    /// `"links"`: the default of NetworkX 2.x up to 3.5.
    Links,
}

impl EdgesKey {
    /// The JSON key.
    pub fn key(self) -> &'static str {
        match self {
            EdgesKey::Edges => "edges",
            EdgesKey::Links => "links",
        }
    }
}

impl SceneGraph {
    /// Graphviz DOT: one box per node (name and known coordinates), an arrow from each container
    /// to each node inside it.
    pub fn to_dot(&self) -> String {
        let mut out = String::from("digraph scene_graph {\n  rankdir=TB;\n  node [shape=box];\n");
        for node in self.nodes() {
            let mut label = node.name.clone();
            if let Some([x, y, z]) = node.coordinates {
                let _ = write!(label, "\n({x:.3}, {y:.3}, {z:.3}) m");
            }
            let _ = writeln!(out, "  {} [label={}];", quoted(&node.name), quoted(&label));
        }
        for node in self.nodes() {
            for child in self.children(&node.name) {
                let _ = writeln!(out, "  {} -> {};", quoted(&node.name), quoted(child));
            }
        }
        out.push_str("}\n");
        out
    }

    /// NetworkX node-link data of a `DiGraph`: `{"directed": true, "multigraph": false,
    /// "graph": {}, "nodes": [{"id": name, attributes...}], <edges key>: [{"source": container,
    /// "target": contained}]}`. A node attribute called `id` is written as
    /// [`NETWORKX_ID_ATTRIBUTE`], so that `id` is always the node's name.
    pub fn to_networkx_json(&self, edges_key: EdgesKey) -> Value {
        let nodes: Vec<Value> = self
            .nodes()
            .map(|node| {
                let mut object = Map::new();
                object.insert("id".into(), Value::from(node.name.clone()));
                if let Value::Object(attributes) = node.to_json() {
                    for (key, value) in attributes {
                        // NetworkX's node key is `id`: an attribute of that name would replace
                        // the node's name, so it travels as `_id`.
                        let key = if key == "id" {
                            NETWORKX_ID_ATTRIBUTE.to_owned()
                        } else {
                            key
                        };
                        object.insert(key, value);
                    }
                }
                Value::Object(object)
            })
            .collect();
        let edges: Vec<Value> = self
            .nodes()
            .flat_map(|node| {
                self.children(&node.name)
                    .into_iter()
                    .map(|child| json!({"source": node.name, "target": child}))
            })
            .collect();
        let mut data = Map::new();
        data.insert("directed".into(), Value::Bool(true));
        data.insert("multigraph".into(), Value::Bool(false));
        data.insert("graph".into(), Value::Object(Map::new()));
        data.insert("nodes".into(), Value::Array(nodes));
        data.insert(edges_key.key().into(), Value::Array(edges));
        Value::Object(data)
    }
}

/// The name a node attribute called `id` is exported under in NetworkX node-link data.
pub const NETWORKX_ID_ATTRIBUTE: &str = "_id";

/// A DOT double-quoted string.
fn quoted(text: &str) -> String {
    let mut out = String::with_capacity(text.len() + 2);
    out.push('"');
    for c in text.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn graph() -> SceneGraph {
        SceneGraph::from_json_str(include_str!("../tests/fixtures/exp_3a_final.json"))
            .expect("valid")
    }

    #[test]
    fn dot_has_every_node_and_containment_edge() {
        let dot = graph().to_dot();
        assert!(dot.starts_with("digraph scene_graph {"));
        assert!(dot.contains("\"large_box\" -> \"orange\";"));
        assert!(dot.contains("\"small_box\" [label=\"small_box\\n(0.200, -0.675, 0.150) m\"];"));
        assert_eq!(dot.matches(" -> ").count(), 8);
        assert_eq!(quoted("a \"b\"\\"), "\"a \\\"b\\\"\\\\\"");
    }

    #[test]
    fn networkx_data_has_the_node_link_layout() {
        let graph = graph();
        let data = graph.to_networkx_json(EdgesKey::default());
        assert_eq!(
            data.as_object()
                .map(|o| o.keys().cloned().collect::<Vec<_>>()),
            Some(
                vec!["directed", "multigraph", "graph", "nodes", "edges"]
                    .into_iter()
                    .map(String::from)
                    .collect()
            )
        );
        assert_eq!(data["nodes"][2]["id"], "orange");
        assert_eq!(
            data["nodes"][2]["affordance"],
            json!(["pickable", "edible"])
        );
        assert_eq!(
            data["nodes"].as_array().map(Vec::len),
            Some(graph.node_count())
        );
        assert!(data["edges"].as_array().is_some_and(|edges| {
            edges.contains(&json!({"source": "small_box", "target": "garlic"}))
        }));
        assert!(graph.to_networkx_json(EdgesKey::Links)["links"].is_array());
    }

    /// Regression: an attribute named `id` replaced the node's id in the export.
    #[test]
    fn an_attribute_named_id_does_not_replace_the_node_id() {
        let mut nodes: Vec<_> = graph().nodes().cloned().collect();
        nodes[2].extra.insert("id".into(), json!("workspace"));
        let graph = SceneGraph::from_nodes(nodes).expect("valid");
        let data = graph.to_networkx_json(EdgesKey::default());
        assert_eq!(data["nodes"][2]["id"], "orange");
        assert_eq!(data["nodes"][2][NETWORKX_ID_ATTRIBUTE], "workspace");
    }
}
