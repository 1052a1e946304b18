//! Structural difference between two scene graphs.
//!
//! [`diff`] lists what changed from one graph to another in terms of the scene: nodes that appeared
//! or vanished, nodes that moved to another container, attributes that changed, and coordinates
//! that moved by more than a tolerance. Changes to `contains` lists are reported as the moves they
//! cause (reordering a `contains` list is no change). The benchmark's Scene Graph Handling metric
//! compares the graph a run ends with against the expected one with it.

use std::fmt;

use serde_json::Value;

use crate::graph::SceneGraph;
use crate::node::{AFFORDANCE, COORDINATES, Node, POSITION_IN_CARTESIAN_SPACE, THINGS_TO_KNOW};

/// One difference between two graphs.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Change {
    /// A node only in the second graph.
    Added {
        /// The node.
        node: String,
        /// Its container in the second graph.
        container: Option<String>,
    },
    /// A node only in the first graph.
    Removed {
        /// The node.
        node: String,
        /// Its container in the first graph.
        container: Option<String>,
    },
    /// A node in another container.
    Moved {
        /// The node.
        node: String,
        /// Its container in the first graph.
        from: String,
        /// Its container in the second graph.
        to: String,
    },
    /// An attribute other than `contains` and `coordinates` changed; `None` where absent.
    AttributeChanged {
        /// The node.
        node: String,
        /// The attribute.
        attribute: String,
        /// Value in the first graph.
        before: Option<Value>,
        /// Value in the second graph.
        after: Option<Value>,
    },
    /// Coordinates appeared, vanished, or moved by more than the tolerance.
    CoordinatesChanged {
        /// The node.
        node: String,
        /// Coordinates in the first graph (metres, base frame).
        before: Option<[f64; 3]>,
        /// Coordinates in the second graph.
        after: Option<[f64; 3]>,
    },
}

impl Change {
    /// The node the change is about.
    pub fn node(&self) -> &str {
        match self {
            Change::Added { node, .. }
            | Change::Removed { node, .. }
            | Change::Moved { node, .. }
            | Change::AttributeChanged { node, .. }
            | Change::CoordinatesChanged { node, .. } => node,
        }
    }

    /// Distance the coordinates moved, in metres, when both are known.
    pub fn displacement_m(&self) -> Option<f64> {
        match self {
            Change::CoordinatesChanged {
                before: Some(a),
                after: Some(b),
                ..
            } => Some(distance_m(a, b)),
            _ => None,
        }
    }
}

impl fmt::Display for Change {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Change::Added { node, container } => match container {
                Some(container) => write!(f, "{node}: added in {container}"),
                None => write!(f, "{node}: added"),
            },
            Change::Removed { node, container } => match container {
                Some(container) => write!(f, "{node}: removed from {container}"),
                None => write!(f, "{node}: removed"),
            },
            Change::Moved { node, from, to } => write!(f, "{node}: {from} -> {to}"),
            Change::AttributeChanged {
                node,
                attribute,
                before,
                after,
            } => {
                let show = |v: &Option<Value>| {
                    v.as_ref()
                        .map_or_else(|| "(absent)".to_owned(), Value::to_string)
                };
                write!(f, "{node}.{attribute}: {} -> {}", show(before), show(after))
            }
            Change::CoordinatesChanged {
                node,
                before,
                after,
            } => {
                write!(
                    f,
                    "{node}.{COORDINATES}: {} -> {}",
                    coordinates_text(before),
                    coordinates_text(after)
                )?;
                if let Some(moved) = self.displacement_m() {
                    write!(f, " ({moved:.4} m)")?;
                }
                Ok(())
            }
        }
    }
}

fn coordinates_text(coordinates: &Option<[f64; 3]>) -> String {
    coordinates.map_or_else(
        || "[]".to_owned(),
        |[x, y, z]| format!("[{x:.4}, {y:.4}, {z:.4}]"),
    )
}

fn distance_m(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p - q) * (p - q))
        .sum::<f64>()
        .sqrt()
}

/// The changes that turn `a` into `b`: per node of `a` in document order its removal, move,
/// attribute changes and coordinate change (when the coordinates moved more than
/// `coord_tolerance_m` metres, or became known or unknown), then the nodes only in `b`.
pub fn diff(a: &SceneGraph, b: &SceneGraph, coord_tolerance_m: f64) -> Vec<Change> {
    let mut changes = Vec::new();
    for before in a.nodes() {
        let name = &before.name;
        let Some(after) = b.node(name) else {
            changes.push(Change::Removed {
                node: name.clone(),
                container: a.parent(name).map(str::to_owned),
            });
            continue;
        };
        if let (Some(from), Some(to)) = (a.parent(name), b.parent(name))
            && from != to
        {
            changes.push(Change::Moved {
                node: name.clone(),
                from: from.to_owned(),
                to: to.to_owned(),
            });
        }
        attribute_changes(before, after, &mut changes);
        let moved = match (before.coordinates, after.coordinates) {
            (Some(p), Some(q)) => distance_m(&p, &q) > coord_tolerance_m,
            (None, None) => false,
            _ => true,
        };
        if moved {
            changes.push(Change::CoordinatesChanged {
                node: name.clone(),
                before: before.coordinates,
                after: after.coordinates,
            });
        }
    }
    changes.extend(
        b.nodes()
            .filter(|node| !a.contains_node(&node.name))
            .map(|node| Change::Added {
                node: node.name.clone(),
                container: b.parent(&node.name).map(str::to_owned),
            }),
    );
    changes
}

fn attribute_changes(before: &Node, after: &Node, changes: &mut Vec<Change>) {
    let mut compare = |attribute: &str, old: Option<Value>, new: Option<Value>| {
        if old != new {
            changes.push(Change::AttributeChanged {
                node: before.name.clone(),
                attribute: attribute.to_owned(),
                before: old,
                after: new,
            });
        }
    };
    compare(
        AFFORDANCE,
        Some(Value::from(before.affordance.clone())),
        Some(Value::from(after.affordance.clone())),
    );
    compare(
        POSITION_IN_CARTESIAN_SPACE,
        Some(Value::from(before.position_in_cartesian_space.clone())),
        Some(Value::from(after.position_in_cartesian_space.clone())),
    );
    compare(
        THINGS_TO_KNOW,
        Some(Value::from(before.things_to_know.clone())),
        Some(Value::from(after.things_to_know.clone())),
    );
    for (key, value) in &before.extra {
        compare(key, Some(value.clone()), after.extra.get(key).cloned());
    }
    for (key, value) in &after.extra {
        if !before.extra.contains_key(key) {
            compare(key, None, Some(value.clone()));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn graph(value: serde_json::Value) -> SceneGraph {
        SceneGraph::from_json_value(&value).expect("test graph is valid")
    }

    #[test]
    fn coordinates_within_tolerance_are_no_change() {
        let a = graph(
            json!({"workspace": {"contains": ["cup"]}, "cup": {"coordinates": [0.5, 0.0, 0.1]}}),
        );
        let b = graph(
            json!({"workspace": {"contains": ["cup"]}, "cup": {"coordinates": [0.503, 0.0, 0.1]}}),
        );
        assert!(diff(&a, &b, 0.005).is_empty());
        let changes = diff(&a, &b, 0.001);
        assert_eq!(changes.len(), 1);
        assert!((changes[0].displacement_m().expect("both known") - 0.003).abs() < 1e-9);
        assert_eq!(
            changes[0].to_string(),
            "cup.coordinates: [0.5000, 0.0000, 0.1000] -> [0.5030, 0.0000, 0.1000] (0.0030 m)"
        );
        let unknown =
            graph(json!({"workspace": {"contains": ["cup"]}, "cup": {"coordinates": []}}));
        assert_eq!(
            diff(&a, &unknown, 10.0).len(),
            1,
            "becoming unknown is a change"
        );
    }

    #[test]
    fn added_removed_and_extra_attributes() {
        let a = graph(json!({"workspace": {"contains": ["cup"]}, "cup": {"colour": "red"}}));
        let b = graph(json!({"workspace": {"contains": ["mug"]}, "mug": {}}));
        let lines: Vec<String> = diff(&a, &b, 0.0).iter().map(ToString::to_string).collect();
        assert_eq!(
            lines,
            vec!["cup: removed from workspace", "mug: added in workspace"]
        );
        let c = graph(json!({"workspace": {"contains": ["cup"]}, "cup": {"weight_kg": 0.2}}));
        let lines: Vec<String> = diff(&a, &c, 0.0).iter().map(ToString::to_string).collect();
        assert_eq!(
            lines,
            vec![
                "cup.colour: \"red\" -> (absent)",
                "cup.weight_kg: (absent) -> 0.2"
            ]
        );
    }

    #[test]
    fn reordering_contains_is_no_change() {
        let a = graph(json!({"workspace": {"contains": ["x", "y"]}, "x": {}, "y": {}}));
        let b = graph(json!({"workspace": {"contains": ["y", "x"]}, "x": {}, "y": {}}));
        assert!(diff(&a, &b, 0.0).is_empty());
    }
}
