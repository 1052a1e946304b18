//! The scene graph: nodes in document order plus their containment forest.
//!
//! A [`SceneGraph`] is always valid: every constructor and every edit validates, so code holding
//! one can rely on a single root `workspace`, every other node inside exactly one container, and
//! no cycles. The containment structure is a petgraph [`Graph`] whose node indices are the
//! document positions of the nodes; it is rebuilt from the `contains` lists whenever they change
//! (graphs have tens of nodes, so rebuilding costs microseconds and keeps one source of truth).

use std::path::Path;

use indexmap::IndexMap;
use petgraph::graph::{Graph, NodeIndex};
use serde_json::{Map, Value};

use crate::error::{SceneGraphError, ValidationError, ValidationErrors};
use crate::node::{Node, json_type};
use crate::strict_json;

/// Name of the root node of every scene graph.
pub const ROOT: &str = "workspace";

/// A valid scene graph.
#[derive(Debug, Clone)]
pub struct SceneGraph {
    nodes: IndexMap<String, Node>,
    /// Edges container -> contained; node index `i` is `nodes[i]`.
    forest: Graph<(), ()>,
    /// Container of each node by document position; `None` only for the root.
    parent: Vec<Option<usize>>,
}

impl PartialEq for SceneGraph {
    /// Equal when the nodes are equal and in the same document order.
    fn eq(&self, other: &Self) -> bool {
        self.nodes.len() == other.nodes.len() && self.nodes.values().eq(other.nodes.values())
    }
}

impl Default for SceneGraph {
    /// A graph holding only the root `workspace`, with the attributes the paper gives it.
    fn default() -> Self {
        let mut root = Node::new(ROOT);
        root.affordance = vec!["None".to_owned()];
        root.position_in_cartesian_space = "irrelevant".to_owned();
        root.things_to_know = "None".to_owned();
        let mut nodes = IndexMap::new();
        nodes.insert(ROOT.to_owned(), root);
        // One root and nothing else is valid by the rules `from_node_map` checks.
        Self::from_node_map(nodes).expect("a lone workspace is a valid graph")
    }
}

impl SceneGraph {
    /// Parses the paper's JSON format, reporting every duplicate key, wrong type and structural
    /// problem found (not only the first).
    ///
    /// # Errors
    /// [`SceneGraphError::Json`] when the text is not JSON; [`SceneGraphError::Invalid`] otherwise.
    pub fn from_json_str(text: &str) -> Result<Self, SceneGraphError> {
        let (value, duplicates) = strict_json::parse(text).map_err(|e| SceneGraphError::Json {
            line: e.line(),
            column: e.column(),
            message: e.to_string(),
        })?;
        let mut errors: Vec<ValidationError> = duplicates
            .into_iter()
            .map(|d| {
                let node = if d.path.is_empty() {
                    Some(d.key.clone())
                } else {
                    d.path.split('.').next().map(str::to_owned)
                };
                ValidationError::DuplicateKey {
                    node,
                    path: d.path,
                    key: d.key,
                }
            })
            .collect();
        match Self::from_value_collecting(&value, &mut errors) {
            Some(graph) if errors.is_empty() => Ok(graph),
            _ => Err(SceneGraphError::Invalid(ValidationErrors(errors))),
        }
    }

    /// Builds a graph from an already parsed JSON value in the paper's format. Duplicate keys
    /// cannot be detected here (the value has already merged them); use
    /// [`SceneGraph::from_json_str`] for text.
    ///
    /// # Errors
    /// [`SceneGraphError::Invalid`] with every problem found.
    pub fn from_json_value(value: &Value) -> Result<Self, SceneGraphError> {
        let mut errors = Vec::new();
        match Self::from_value_collecting(value, &mut errors) {
            Some(graph) if errors.is_empty() => Ok(graph),
            _ => Err(SceneGraphError::Invalid(ValidationErrors(errors))),
        }
    }

    fn from_value_collecting(value: &Value, errors: &mut Vec<ValidationError>) -> Option<Self> {
        let Value::Object(object) = value else {
            errors.push(ValidationError::NotAnObject {
                found: json_type(value),
            });
            return None;
        };
        let mut nodes = IndexMap::with_capacity(object.len());
        for (name, attributes) in object {
            let (node, node_errors) = Node::from_json(name, attributes);
            errors.extend(node_errors);
            nodes.insert(name.clone(), node);
        }
        match Self::from_node_map(nodes) {
            Ok(graph) => Some(graph),
            Err(structural) => {
                errors.extend(structural.0);
                None
            }
        }
    }

    /// Builds a graph from nodes in document order.
    ///
    /// # Errors
    /// [`SceneGraphError::Invalid`] when two nodes share a name or the structure is invalid.
    pub fn from_nodes(nodes: impl IntoIterator<Item = Node>) -> Result<Self, SceneGraphError> {
        let mut map = IndexMap::new();
        let mut errors = Vec::new();
        for node in nodes {
            if map.contains_key(&node.name) {
                errors.push(ValidationError::DuplicateKey {
                    node: Some(node.name.clone()),
                    path: String::new(),
                    key: node.name,
                });
            } else {
                map.insert(node.name.clone(), node);
            }
        }
        match Self::from_node_map(map) {
            Ok(graph) if errors.is_empty() => Ok(graph),
            Ok(_) => Err(SceneGraphError::Invalid(ValidationErrors(errors))),
            Err(structural) => {
                errors.extend(structural.0);
                Err(SceneGraphError::Invalid(ValidationErrors(errors)))
            }
        }
    }

    /// Validates the structure of `nodes` and builds the graph.
    pub(crate) fn from_node_map(nodes: IndexMap<String, Node>) -> Result<Self, ValidationErrors> {
        let mut errors = Vec::new();
        if nodes.keys().any(|name| name.trim().is_empty()) {
            errors.push(ValidationError::EmptyName);
        }
        for (name, node) in &nodes {
            if let Err(reason) = check_name(name) {
                errors.push(ValidationError::InvalidName {
                    node: name.escape_debug().to_string(),
                    reason,
                });
            }
            if let Some(xyz) = node.coordinates
                && xyz.iter().any(|v| !v.is_finite())
            {
                errors.push(ValidationError::InvalidCoordinates {
                    node: name.escape_debug().to_string(),
                    reason: format!("found {xyz:?}"),
                });
            }
        }
        // "Did you mean" costs a pass over every name: offered for the first few unknown
        // entries only, so a graph with thousands of them is still refused in linear time.
        let mut suggestions_left = MAX_SUGGESTED_ENTRIES;
        let mut forest = Graph::<(), ()>::with_capacity(nodes.len(), nodes.len());
        for _ in 0..nodes.len() {
            forest.add_node(());
        }
        // containers[i]: positions of the nodes listing node i in their `contains`.
        let mut containers: Vec<Vec<usize>> = vec![Vec::new(); nodes.len()];
        for (container_index, container) in nodes.values().enumerate() {
            let mut seen = std::collections::HashSet::with_capacity(container.contains.len());
            // Edges are added last child first: petgraph iterates neighbours newest first, so
            // `neighbors` then yields children in `contains` order.
            let mut edges = Vec::new();
            for entry in &container.contains {
                if !seen.insert(entry) {
                    errors.push(ValidationError::DuplicateContainsEntry {
                        container: container.name.clone(),
                        entry: entry.clone(),
                    });
                    continue;
                }
                match nodes.get_index_of(entry) {
                    Some(child) => {
                        containers[child].push(container_index);
                        edges.push(child);
                    }
                    None => {
                        let suggestions = if suggestions_left > 0 {
                            suggestions_left -= 1;
                            closest(nodes.keys().map(String::as_str), entry, 2)
                                .into_iter()
                                .map(str::to_owned)
                                .collect()
                        } else {
                            Vec::new()
                        };
                        errors.push(ValidationError::UnknownContained {
                            container: container.name.clone(),
                            missing: entry.escape_debug().to_string(),
                            suggestions,
                        });
                    }
                }
            }
            for child in edges.into_iter().rev() {
                forest.add_edge(NodeIndex::new(container_index), NodeIndex::new(child), ());
            }
        }
        let names: Vec<&String> = nodes.keys().collect();
        match nodes.get_index_of(ROOT) {
            None => errors.push(ValidationError::MissingRoot),
            Some(root) => {
                for &container in &containers[root] {
                    errors.push(ValidationError::RootContained {
                        container: names[container].clone(),
                    });
                }
            }
        }
        for (index, list) in containers.iter().enumerate() {
            let name = names[index];
            if list.len() > 1 {
                errors.push(ValidationError::MultipleContainers {
                    node: name.clone(),
                    containers: list.iter().map(|&c| names[c].clone()).collect(),
                });
            } else if list.is_empty() && name != ROOT {
                errors.push(ValidationError::Uncontained { node: name.clone() });
            }
        }
        // Kosaraju's search is iterative; petgraph's Tarjan recurses once per level and
        // overflows the stack on a chain some ten thousand nodes deep.
        let mut cycles: Vec<Vec<String>> = petgraph::algo::kosaraju_scc(&forest)
            .into_iter()
            .filter(|scc| scc.len() > 1 || forest.contains_edge(scc[0], scc[0]))
            .map(|scc| cycle_through(&scc, &containers, &names))
            .collect();
        cycles.sort();
        errors.extend(
            cycles
                .into_iter()
                .map(|cycle| ValidationError::ContainmentCycle { cycle }),
        );
        if !errors.is_empty() {
            return Err(ValidationErrors(errors));
        }
        let parent = containers
            .iter()
            .map(|list| list.first().copied())
            .collect();
        Ok(Self {
            nodes,
            forest,
            parent,
        })
    }

    /// Reads a graph file in the paper's JSON format.
    ///
    /// # Errors
    /// [`SceneGraphError::Io`] when the file cannot be read, else as [`SceneGraph::from_json_str`].
    pub fn load(path: impl AsRef<Path>) -> Result<Self, SceneGraphError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| SceneGraphError::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::from_json_str(&text)
    }

    /// Writes the graph in the paper's JSON format, replacing the file atomically (a crash leaves
    /// either the old or the new file, never half of one; see [`graspgraph_files`]).
    ///
    /// # Errors
    /// [`SceneGraphError::Io`] when the file cannot be written.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), SceneGraphError> {
        let path = path.as_ref();
        let mut text = self.to_json_pretty();
        text.push('\n');
        graspgraph_files::write_atomically(path, text.as_bytes()).map_err(|source| {
            SceneGraphError::Io {
                path: path.to_owned(),
                source,
            }
        })
    }

    /// The graph as a JSON value in the paper's format (node order kept).
    pub fn to_json_value(&self) -> Value {
        Value::Object(
            self.nodes
                .iter()
                .map(|(name, node)| (name.clone(), node.to_json()))
                .collect::<Map<String, Value>>(),
        )
    }

    /// The paper's pretty JSON (two-space indent), the form the paper's models read.
    pub fn to_json_pretty(&self) -> String {
        // Serialising a `Value` to a string cannot fail: its keys are strings and its numbers finite.
        serde_json::to_string_pretty(&self.to_json_value())
            .expect("a serde_json::Value always serialises")
    }

    /// The node called `name`.
    pub fn node(&self, name: &str) -> Option<&Node> {
        self.nodes.get(name)
    }

    /// Every node, in document order.
    pub fn nodes(&self) -> impl ExactSizeIterator<Item = &Node> + '_ {
        self.nodes.values()
    }

    /// Every node name, in document order.
    pub fn names(&self) -> impl ExactSizeIterator<Item = &str> + '_ {
        self.nodes.keys().map(String::as_str)
    }

    /// The names of the objects: every node but the workspace and the table (the default
    /// container), in document order.
    pub fn object_names(&self) -> impl Iterator<Item = &str> + '_ {
        let table = self.default_container();
        self.names().filter(move |n| *n != ROOT && *n != table)
    }

    /// Number of nodes (at least one: the root).
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// Whether a node called `name` exists.
    pub fn contains_node(&self, name: &str) -> bool {
        self.nodes.contains_key(name)
    }

    /// The root node, `workspace`.
    pub fn root(&self) -> &Node {
        // A SceneGraph is valid by construction, and a valid graph has the root.
        self.nodes
            .get(ROOT)
            .expect("a valid scene graph has a root")
    }

    /// The container directly holding `name`; `None` for the root and for unknown names.
    pub fn parent(&self, name: &str) -> Option<&str> {
        let index = self.nodes.get_index_of(name)?;
        self.parent[index].map(|p| self.name_at(p))
    }

    /// The nodes directly inside `name`, in `contains` order; empty for unknown names.
    pub fn children(&self, name: &str) -> Vec<&str> {
        self.nodes
            .get_index_of(name)
            .map_or_else(Vec::new, |index| {
                self.forest
                    .neighbors(NodeIndex::new(index))
                    .map(|child| self.name_at(child.index()))
                    .collect()
            })
    }

    /// The containers of `name` from its parent up to `workspace`; empty for the root and for
    /// unknown names.
    pub fn ancestors(&self, name: &str) -> Vec<&str> {
        let mut path = self.path_to_root(name);
        if !path.is_empty() {
            path.remove(0);
        }
        path
    }

    /// `name` followed by its ancestors up to `workspace`; empty for unknown names.
    pub fn path_to_root(&self, name: &str) -> Vec<&str> {
        let mut path = Vec::new();
        let mut current = self.nodes.get_index_of(name);
        while let Some(index) = current {
            path.push(self.name_at(index));
            current = self.parent[index];
        }
        path
    }

    /// Every node (transitively) inside `name`, depth first in `contains` order; empty for
    /// unknown names.
    pub fn descendants(&self, name: &str) -> Vec<&str> {
        let mut out = Vec::new();
        let Some(start) = self.nodes.get_index_of(name) else {
            return out;
        };
        let mut stack: Vec<NodeIndex> = self.forest.neighbors(NodeIndex::new(start)).collect();
        stack.reverse();
        while let Some(index) = stack.pop() {
            out.push(self.name_at(index.index()));
            let first_child_at = stack.len();
            stack.extend(self.forest.neighbors(index));
            stack[first_child_at..].reverse();
        }
        out
    }

    /// Whether `inner` is (transitively) inside `outer`. A node is not inside itself.
    pub fn is_inside(&self, inner: &str, outer: &str) -> bool {
        self.ancestors(inner).contains(&outer)
    }

    /// Depth of `name` below the root (the root is 0); `None` for unknown names.
    pub fn depth(&self, name: &str) -> Option<usize> {
        self.path_to_root(name).len().checked_sub(1)
    }

    /// Up to `n` existing node names closest to `query` (case, spaces and dashes ignored;
    /// edit distance with transpositions), best first, for "did you mean" answers. Names too far from the
    /// query to be a plausible misspelling are left out.
    pub fn closest_names(&self, query: &str, n: usize) -> Vec<&str> {
        closest(self.names(), query, n)
    }

    pub(crate) fn node_map(&self) -> &IndexMap<String, Node> {
        &self.nodes
    }

    fn name_at(&self, index: usize) -> &str {
        // Indices come from the forest, which has exactly one vertex per node.
        self.nodes
            .get_index(index)
            .map(|(name, _)| name.as_str())
            .expect("forest indices are node positions")
    }
}

/// A cycle inside a strongly connected component, in containment order (each contains the next).
fn cycle_through(scc: &[NodeIndex], containers: &[Vec<usize>], names: &[&String]) -> Vec<String> {
    let members: std::collections::HashSet<usize> = scc.iter().map(|i| i.index()).collect();
    // Walk container links inside the component from its first node until one repeats; every
    // member has a container inside the component, so the walk closes a cycle.
    let mut walk = vec![members.iter().copied().min().unwrap_or(0)];
    let mut position_in_walk = std::collections::HashMap::from([(walk[0], 0)]);
    loop {
        let current = walk[walk.len() - 1];
        let Some(&up) = containers[current].iter().find(|c| members.contains(c)) else {
            break;
        };
        if let Some(&at) = position_in_walk.get(&up) {
            walk.drain(..at);
            break;
        }
        position_in_walk.insert(up, walk.len());
        walk.push(up);
    }
    walk.reverse();
    // Start the cycle at its first node in document order, for stable messages.
    let start = walk
        .iter()
        .enumerate()
        .min_by_key(|(_, index)| **index)
        .map_or(0, |(at, _)| at);
    walk.rotate_left(start);
    walk.into_iter().map(|i| names[i].clone()).collect()
}

/// How many unknown `contains` entries get "did you mean" suggestions.
const MAX_SUGGESTED_ENTRIES: usize = 8;

/// The longest node name, in characters.
pub const MAX_NAME_CHARS: usize = 200;

/// Checks that a node name can be printed on one line as it is: no control characters (NUL,
/// line breaks, escapes) and no invisible formatting or direction marks, which would make a
/// name read differently from what it is; at most [`MAX_NAME_CHARS`] characters.
///
/// # Errors
/// What is wrong with the name, for [`ValidationError::InvalidName`].
pub fn check_name(name: &str) -> Result<(), String> {
    if name.chars().count() > MAX_NAME_CHARS {
        return Err(format!("longer than {MAX_NAME_CHARS} characters"));
    }
    match name
        .chars()
        .find(|&c| c.is_control() || is_invisible_format(c))
    {
        Some(c) => Err(format!(
            "contains the control or formatting character U+{:04X}; use printable characters only",
            u32::from(c)
        )),
        None => Ok(()),
    }
}

/// Zero-width characters, direction marks and embeddings, the byte-order mark.
fn is_invisible_format(c: char) -> bool {
    matches!(c, '\u{061C}' | '\u{200B}'..='\u{200F}' | '\u{202A}'..='\u{202E}' | '\u{2060}'..='\u{2069}' | '\u{FEFF}')
}

/// Folds case, spaces and dashes so that `Red Onion` matches `red_onion`.
pub(crate) fn fold(name: &str) -> String {
    name.trim()
        .chars()
        .map(|c| match c {
            ' ' | '-' => '_',
            c => c.to_ascii_lowercase(),
        })
        .collect()
}

pub(crate) fn closest<'a>(
    candidates: impl Iterator<Item = &'a str>,
    query: &str,
    n: usize,
) -> Vec<&'a str> {
    let query = fold(query);
    let mut scored: Vec<(usize, &str)> = candidates
        .filter_map(|candidate| {
            let folded = fold(candidate);
            // Optimal string alignment: a swapped pair of letters (`tabel`) costs one edit.
            let distance = strsim::osa_distance(&query, &folded);
            let longest = query.chars().count().max(folded.chars().count());
            let substring =
                !query.is_empty() && (folded.contains(&query) || query.contains(&folded));
            // A plausible misspelling changes at most about a third of the name.
            (substring || distance * 3 <= longest).then_some((distance, candidate))
        })
        .collect();
    scored.sort();
    scored.into_iter().take(n).map(|(_, name)| name).collect()
}

impl serde::Serialize for SceneGraph {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        self.to_json_value().serialize(serializer)
    }
}

impl<'de> serde::Deserialize<'de> for SceneGraph {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let value = Value::deserialize(deserializer)?;
        Self::from_json_value(&value).map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn graph(text: &str) -> SceneGraph {
        SceneGraph::from_json_str(text).expect("test graph is valid")
    }

    const NESTED: &str = r#"{
        "workspace": {"contains": ["table"]},
        "table": {"contains": ["box", "pear"]},
        "box": {"contains": ["tray"]},
        "tray": {"contains": ["fig", "plum"]},
        "fig": {}, "plum": {}, "pear": {}
    }"#;

    #[test]
    fn containment_queries() {
        let g = graph(NESTED);
        assert_eq!(g.parent("fig"), Some("tray"));
        assert_eq!(g.parent("workspace"), None);
        assert_eq!(g.parent("nothing"), None);
        assert_eq!(g.children("table"), vec!["box", "pear"]);
        assert_eq!(g.children("tray"), vec!["fig", "plum"]);
        assert_eq!(
            g.ancestors("fig"),
            vec!["tray", "box", "table", "workspace"]
        );
        assert_eq!(
            g.path_to_root("fig"),
            vec!["fig", "tray", "box", "table", "workspace"]
        );
        assert_eq!(
            g.descendants("table"),
            vec!["box", "tray", "fig", "plum", "pear"]
        );
        assert!(g.is_inside("fig", "box"));
        assert!(g.is_inside("fig", "workspace"));
        assert!(!g.is_inside("box", "fig"));
        assert!(!g.is_inside("fig", "fig"));
        assert!(!g.is_inside("pear", "box"));
        assert_eq!(g.depth("plum"), Some(4));
        assert_eq!(g.depth("workspace"), Some(0));
        assert_eq!(g.root().name, "workspace");
        assert_eq!(
            g.names().collect::<Vec<_>>(),
            vec!["workspace", "table", "box", "tray", "fig", "plum", "pear"]
        );
    }

    #[test]
    fn closest_names_tolerate_case_spaces_and_typos() {
        let g = graph(
            r#"{"workspace": {"contains": ["red_onion", "large_box", "lemon"]},
                "red_onion": {}, "large_box": {}, "lemon": {}}"#,
        );
        assert_eq!(g.closest_names("Red Onion", 1), vec!["red_onion"]);
        assert_eq!(g.closest_names("lemmon", 2), vec!["lemon"]);
        assert_eq!(g.closest_names("lmeon", 2), vec!["lemon"]);
        assert_eq!(g.closest_names("box", 3), vec!["large_box"]);
        assert!(g.closest_names("giraffe", 3).is_empty());
    }

    #[test]
    fn equality_is_order_sensitive() {
        let a = graph(r#"{"workspace": {"contains": ["a", "b"]}, "a": {}, "b": {}}"#);
        let b = graph(r#"{"workspace": {"contains": ["a", "b"]}, "b": {}, "a": {}}"#);
        assert_ne!(a, b);
        assert_eq!(a, a.clone());
    }

    #[test]
    fn default_is_a_lone_workspace() {
        let g = SceneGraph::default();
        assert_eq!(g.names().collect::<Vec<_>>(), vec!["workspace"]);
        assert_eq!(g.default_container(), "workspace");
        assert_eq!(SceneGraph::from_json_str(&g.to_json_pretty()).ok(), Some(g));
    }
}
