//! Edits with the semantics of the paper's scene-graph tools, and the patches they produce.
//!
//! `add_object_to_scenegraph` and `edit_scenegraph` receive JSON from a model; [`SceneGraph::add_object`]
//! and [`SceneGraph::edit`] read it with [`crate::coerce`] and answer in words a model can act on.
//! The typed edits [`SceneGraph::add_node`], [`SceneGraph::move_node`] and
//! [`SceneGraph::set_coordinates`] serve perception and execution.
//!
//! Every edit is atomic: it builds the next state on a copy, validates it, and only then replaces
//! the graph; a rejected edit leaves the graph unchanged. Each returns a [`Patch`]: the state of
//! every node it changed, before and after, which is what the journal stores and replays.

use indexmap::IndexMap;
use serde_json::Value;

use crate::coerce;
use crate::error::SceneGraphError;
use crate::graph::{ROOT, SceneGraph};
use crate::node::{
    AFFORDANCE, CONTAINS, COORDINATES, Node, POSITION_IN_CARTESIAN_SPACE, STANDARD_ATTRIBUTES,
    THINGS_TO_KNOW,
};

/// Name of the default container of new objects, when the graph has it.
pub const DEFAULT_CONTAINER: &str = "table";

/// Arguments `add_object` accepts, besides the optional `container`.
pub const ADD_OBJECT_ARGUMENTS: [&str; 7] = [
    "object_name",
    AFFORDANCE,
    POSITION_IN_CARTESIAN_SPACE,
    THINGS_TO_KNOW,
    COORDINATES,
    CONTAINS,
    "container",
];

/// One node's state before and after an edit; `None` where the node did not (or no longer) exist.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeChange {
    /// The node.
    pub name: String,
    /// Its state before the edit.
    pub before: Option<Node>,
    /// Its state after the edit.
    pub after: Option<Node>,
}

/// The nodes an edit changed, with their states before and after. Nodes that appear are appended
/// at the end of the document, so applying a patch reproduces the document order exactly.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Patch {
    /// Changed nodes, in document order of the state after the edit.
    pub changes: Vec<NodeChange>,
}

impl Patch {
    /// Whether the edit changed nothing.
    pub fn is_empty(&self) -> bool {
        self.changes.is_empty()
    }

    /// The patch that undoes this one.
    pub fn inverse(&self) -> Patch {
        Patch {
            changes: self
                .changes
                .iter()
                .rev()
                .map(|change| NodeChange {
                    name: change.name.clone(),
                    before: change.after.clone(),
                    after: change.before.clone(),
                })
                .collect(),
        }
    }

    /// The patch that turns `before` into `after`.
    pub(crate) fn between_graphs(before: &SceneGraph, after: &SceneGraph) -> Patch {
        Self::between(before.node_map(), after.node_map())
    }

    /// The difference between two node maps, in the order of `after`, then removed nodes.
    fn between(before: &IndexMap<String, Node>, after: &IndexMap<String, Node>) -> Patch {
        let mut changes: Vec<NodeChange> = after
            .iter()
            .filter(|(name, node)| before.get(*name) != Some(node))
            .map(|(name, node)| NodeChange {
                name: name.clone(),
                before: before.get(name).cloned(),
                after: Some(node.clone()),
            })
            .collect();
        changes.extend(
            before
                .iter()
                .filter(|(name, _)| !after.contains_key(*name))
                .map(|(name, node)| NodeChange {
                    name: name.clone(),
                    before: Some(node.clone()),
                    after: None,
                }),
        );
        Patch { changes }
    }
}

impl SceneGraph {
    /// Applies a patch's "after" states (changed nodes replaced in place, new nodes appended,
    /// vanished nodes removed), atomically.
    ///
    /// # Errors
    /// [`SceneGraphError::Forbidden`] when a "before" state does not match the graph (the patch
    /// belongs to another graph), [`SceneGraphError::Invalid`] when the result would be invalid.
    pub fn apply_patch(&mut self, patch: &Patch) -> Result<(), SceneGraphError> {
        let mut nodes = self.node_map().clone();
        for change in &patch.changes {
            if nodes.get(&change.name) != change.before.as_ref() {
                return Err(SceneGraphError::Forbidden {
                    node: change.name.clone(),
                    reason: "the patch does not fit this graph: the node's current state differs from the patch's 'before' state".to_owned(),
                });
            }
            match &change.after {
                Some(node) => {
                    nodes.insert(change.name.clone(), node.clone());
                }
                None => {
                    nodes.shift_remove(&change.name);
                }
            }
        }
        self.commit(nodes).map(|_| ())
    }

    /// Validates `nodes` as the next state; replaces the graph and returns the patch when valid.
    fn commit(&mut self, nodes: IndexMap<String, Node>) -> Result<Patch, SceneGraphError> {
        let patch = Patch::between(self.node_map(), &nodes);
        if !patch.is_empty() {
            *self = SceneGraph::from_node_map(nodes).map_err(SceneGraphError::Invalid)?;
        }
        Ok(patch)
    }

    /// The paper's `add_object_to_scenegraph`, from the tool call's JSON arguments:
    /// `object_name` (required), `affordance`, `position_in_cartesian_space`, `things_to_know`,
    /// `coordinates`, `contains` (each optional, in any form [`crate::coerce`] reads), and
    /// `container`, the node the new object goes in (default `table` when the graph has one,
    /// else `workspace`). Nodes named in `contains` move into the new node.
    ///
    /// # Errors
    /// Unknown or unreadable arguments, an existing name, unknown nodes, or a result that would not
    /// validate; the message says what to send instead.
    pub fn add_object(&mut self, arguments: &Value) -> Result<Patch, SceneGraphError> {
        let Value::Object(arguments) = arguments else {
            return Err(SceneGraphError::BadValue {
                node: String::new(),
                field: "arguments".into(),
                expected: "a JSON object with object_name, affordance, position_in_cartesian_space, things_to_know, coordinates, contains",
                got: truncated(arguments),
            });
        };
        if let Some(unknown) = arguments
            .keys()
            .find(|key| !ADD_OBJECT_ARGUMENTS.contains(&key.as_str()))
        {
            return Err(SceneGraphError::UnknownArgument {
                tool: "add_object_to_scenegraph",
                argument: unknown.clone(),
                accepted: ADD_OBJECT_ARGUMENTS.join(", "),
            });
        }
        let name = match arguments.get("object_name") {
            Some(Value::String(name)) if !name.trim().is_empty() => name.trim().to_owned(),
            other => {
                return Err(SceneGraphError::BadValue {
                    node: String::new(),
                    field: "object_name".into(),
                    expected: "a non-empty string naming the new object",
                    got: other.map_or_else(|| "nothing".to_owned(), truncated),
                });
            }
        };
        let null = Value::Null;
        let get = |key: &str| arguments.get(key).unwrap_or(&null);
        let bad = |field: &str, expected: &'static str| SceneGraphError::BadValue {
            node: name.clone(),
            field: field.to_owned(),
            expected,
            got: truncated(get(field)),
        };
        let mut node = Node::new(name.clone());
        node.affordance = coerce::string_list(get(AFFORDANCE)).map_err(|e| bad(AFFORDANCE, e))?;
        node.contains = coerce::string_list(get(CONTAINS)).map_err(|e| bad(CONTAINS, e))?;
        node.position_in_cartesian_space = coerce::text(get(POSITION_IN_CARTESIAN_SPACE))
            .map_err(|e| bad(POSITION_IN_CARTESIAN_SPACE, e))?;
        node.things_to_know =
            coerce::text(get(THINGS_TO_KNOW)).map_err(|e| bad(THINGS_TO_KNOW, e))?;
        node.coordinates =
            coerce::coordinates(get(COORDINATES)).map_err(|e| bad(COORDINATES, e))?;
        let container = match get("container") {
            Value::Null => self.default_container().to_owned(),
            Value::String(container) if container.trim().is_empty() => {
                self.default_container().to_owned()
            }
            Value::String(container) => container.trim().to_owned(),
            _ => {
                return Err(bad(
                    "container",
                    "the name of an existing node, as a string",
                ));
            }
        };
        self.add_node(node, &container)
    }

    /// The container new objects go in when none is named: `table` when present, else `workspace`.
    pub fn default_container(&self) -> &str {
        if self.contains_node(DEFAULT_CONTAINER) {
            DEFAULT_CONTAINER
        } else {
            ROOT
        }
    }

    /// Adds `node` inside `container`; the nodes in `node.contains` move out of their containers
    /// into it.
    ///
    /// # Errors
    /// An existing or empty name, an unknown container or contained node, or a containment cycle.
    pub fn add_node(&mut self, mut node: Node, container: &str) -> Result<Patch, SceneGraphError> {
        node.name = node.name.trim().to_owned();
        if node.name.is_empty() {
            return Err(SceneGraphError::BadValue {
                node: String::new(),
                field: "object_name".into(),
                expected: "a non-empty string naming the new object",
                got: "\"\"".into(),
            });
        }
        if self.contains_node(&node.name) {
            return Err(SceneGraphError::NodeExists { name: node.name });
        }
        self.require(container)?;
        let entries = std::mem::take(&mut node.contains);
        let name = node.name.clone();
        let mut nodes = self.node_map().clone();
        nodes.insert(name.clone(), node);
        node_mut(&mut nodes, container)?.contains.push(name.clone());
        for entry in &entries {
            if entry == container || self.is_inside(container, entry) {
                let reason = if entry == container {
                    format!(
                        "cannot contain `{entry}`, where the new node goes; name another container or other contents"
                    )
                } else {
                    format!(
                        "cannot contain `{entry}`, because `{entry}` holds `{container}`, where the new node goes; name another container or other contents"
                    )
                };
                return Err(SceneGraphError::Forbidden { node: name, reason });
            }
        }
        self.set_contains_in(&mut nodes, &name, entries)?;
        self.commit(nodes)
    }

    /// The paper's `edit_scenegraph(node_name, attribute_name, value)`: sets one attribute of an
    /// existing node from the JSON a model sent. `contains` is the full new list: nodes added to
    /// it move out of their old containers, and nodes dropped from it move up to this node's own
    /// container (an object taken out of a box is where the box is). Extra attributes a node
    /// already has take any JSON value.
    ///
    /// # Errors
    /// Unknown node or attribute (with suggestions), an unreadable value (saying what was
    /// expected), or a result that would not validate.
    pub fn edit(
        &mut self,
        node_name: &str,
        attribute_name: &str,
        value: &Value,
    ) -> Result<Patch, SceneGraphError> {
        let node_name = node_name.trim();
        let current = self.require(node_name)?;
        // `Things to know` and `CONTAINS` mean the standard attributes; extra ones match exactly.
        let folded = crate::graph::fold(attribute_name);
        let attribute = STANDARD_ATTRIBUTES
            .into_iter()
            .find(|standard| *standard == folded)
            .unwrap_or_else(|| attribute_name.trim());
        let bad = |expected: &'static str| SceneGraphError::BadValue {
            node: node_name.to_owned(),
            field: attribute.to_owned(),
            expected,
            got: truncated(value),
        };
        let mut nodes = self.node_map().clone();
        match attribute {
            CONTAINS => {
                let entries = coerce::string_list(value).map_err(bad)?;
                self.set_contains_in(&mut nodes, node_name, entries)?;
            }
            AFFORDANCE => {
                node_mut(&mut nodes, node_name)?.affordance =
                    coerce::string_list(value).map_err(bad)?;
            }
            POSITION_IN_CARTESIAN_SPACE => {
                node_mut(&mut nodes, node_name)?.position_in_cartesian_space =
                    coerce::text(value).map_err(bad)?;
            }
            THINGS_TO_KNOW => {
                node_mut(&mut nodes, node_name)?.things_to_know =
                    coerce::text(value).map_err(bad)?;
            }
            COORDINATES => {
                node_mut(&mut nodes, node_name)?.coordinates =
                    coerce::coordinates(value).map_err(bad)?;
            }
            "name" | "object_name" | "node_name" => {
                return Err(SceneGraphError::Forbidden {
                    node: node_name.to_owned(),
                    reason: "nodes cannot be renamed; add a new node with add_object_to_scenegraph and move the contents there instead".to_owned(),
                });
            }
            extra if current.extra.contains_key(extra) => {
                node_mut(&mut nodes, node_name)?
                    .extra
                    .insert(extra.to_owned(), value.clone());
            }
            unknown => {
                let available = current.attribute_names();
                return Err(SceneGraphError::UnknownAttribute {
                    node: node_name.to_owned(),
                    attribute: unknown.to_owned(),
                    suggestions: crate::graph::closest(
                        available.iter().map(String::as_str),
                        unknown,
                        1,
                    )
                    .into_iter()
                    .map(str::to_owned)
                    .collect(),
                    available,
                });
            }
        }
        self.commit(nodes)
    }

    /// [`SceneGraph::edit`] from the tool call's JSON arguments
    /// `{"node_name": .., "attribute_name": .., "value": ..}`.
    ///
    /// # Errors
    /// A missing or non-string `node_name`/`attribute_name`, else as [`SceneGraph::edit`].
    pub fn edit_from_arguments(&mut self, arguments: &Value) -> Result<Patch, SceneGraphError> {
        let field = |key: &str| match arguments.get(key) {
            Some(Value::String(text)) => Ok(text.as_str()),
            other => Err(SceneGraphError::BadValue {
                node: String::new(),
                field: key.to_owned(),
                expected: "a string",
                got: other.map_or_else(|| "nothing".to_owned(), truncated),
            }),
        };
        let node_name = field("node_name")?;
        let attribute_name = field("attribute_name")?;
        self.edit(
            node_name,
            attribute_name,
            arguments.get("value").unwrap_or(&Value::Null),
        )
    }

    /// Moves `name` into `new_container`, removing it from its old container's `contains`.
    /// Moving a node where it already is changes nothing.
    ///
    /// # Errors
    /// Unknown nodes, moving `workspace`, or moving a node into itself or into something it holds.
    pub fn move_node(&mut self, name: &str, new_container: &str) -> Result<Patch, SceneGraphError> {
        self.require(name)?;
        self.require(new_container)?;
        if name == ROOT {
            return Err(SceneGraphError::Forbidden {
                node: ROOT.into(),
                reason: "the workspace is the root and cannot be moved".into(),
            });
        }
        if name == new_container || self.is_inside(new_container, name) {
            return Err(SceneGraphError::Forbidden {
                node: name.to_owned(),
                reason: if name == new_container {
                    "cannot be moved into itself; name another container".to_owned()
                } else {
                    format!(
                        "cannot move into `{new_container}`, because `{new_container}` is inside `{name}`; a node cannot go inside what it holds"
                    )
                },
            });
        }
        if self.parent(name) == Some(new_container) {
            return Ok(Patch::default());
        }
        let mut nodes = self.node_map().clone();
        if let Some(old) = self.parent(name) {
            node_mut(&mut nodes, old)?
                .contains
                .retain(|entry| entry != name);
        }
        node_mut(&mut nodes, new_container)?
            .contains
            .push(name.to_owned());
        self.commit(nodes)
    }

    /// Sets (or, with `None`, forgets) the coordinates of `name`, in metres in the base frame.
    ///
    /// # Errors
    /// An unknown node or a non-finite coordinate.
    pub fn set_coordinates(
        &mut self,
        name: &str,
        coordinates: Option<[f64; 3]>,
    ) -> Result<Patch, SceneGraphError> {
        self.require(name)?;
        if let Some(xyz) = coordinates.filter(|xyz| xyz.iter().any(|x| !x.is_finite())) {
            return Err(SceneGraphError::BadValue {
                node: name.to_owned(),
                field: COORDINATES.into(),
                expected: coerce::EXPECTED_COORDINATES,
                got: format!("{xyz:?}"),
            });
        }
        let mut nodes = self.node_map().clone();
        node_mut(&mut nodes, name)?.coordinates = coordinates;
        self.commit(nodes)
    }

    /// Sets `container`'s `contains` to `entries` in `nodes` (a copy of this graph's nodes plus,
    /// possibly, `container` itself as a new node): entries move out of their old containers;
    /// dropped entries move up to `container`'s own container.
    fn set_contains_in(
        &self,
        nodes: &mut IndexMap<String, Node>,
        container: &str,
        entries: Vec<String>,
    ) -> Result<(), SceneGraphError> {
        let mut unique: Vec<String> = Vec::with_capacity(entries.len());
        for entry in entries {
            if !unique.contains(&entry) {
                unique.push(entry);
            }
        }
        for entry in &unique {
            self.require(entry)?;
            if entry == ROOT {
                return Err(SceneGraphError::Forbidden {
                    node: container.to_owned(),
                    reason: "cannot contain `workspace`, the root of the scene graph".into(),
                });
            }
            if entry == container || self.is_inside(container, entry) {
                return Err(SceneGraphError::Forbidden {
                    node: container.to_owned(),
                    reason: if entry == container {
                        "cannot contain itself; list other nodes in `contains`".to_owned()
                    } else {
                        format!(
                            "cannot contain `{entry}`, because `{container}` is inside `{entry}`; a node cannot hold what holds it"
                        )
                    },
                });
            }
        }
        let old = nodes
            .get(container)
            .map(|node| node.contains.clone())
            .unwrap_or_default();
        for entry in &unique {
            if let Some(previous) = self.parent(entry).filter(|p| *p != container) {
                node_mut(nodes, previous)?.contains.retain(|e| e != entry);
            }
        }
        let dropped: Vec<String> = old.into_iter().filter(|e| !unique.contains(e)).collect();
        if !dropped.is_empty() {
            let Some(up) = self.parent(container) else {
                return Err(SceneGraphError::Forbidden {
                    node: container.to_owned(),
                    reason: format!(
                        "cannot drop {} from the workspace, which holds everything; put them into another container instead",
                        dropped.join(", ")
                    ),
                });
            };
            node_mut(nodes, up)?.contains.extend(dropped);
        }
        node_mut(nodes, container)?.contains = unique;
        Ok(())
    }

    /// The node called `name`, or an error with "did you mean" suggestions.
    fn require(&self, name: &str) -> Result<&Node, SceneGraphError> {
        self.node(name).ok_or_else(|| SceneGraphError::UnknownNode {
            name: name.to_owned(),
            suggestions: self
                .closest_names(name, 3)
                .into_iter()
                .map(str::to_owned)
                .collect(),
        })
    }
}

/// A value as compact JSON, cut to a length a message can carry.
fn truncated(value: &Value) -> String {
    const LIMIT: usize = 200;
    let text = value.to_string();
    match text.char_indices().nth(LIMIT) {
        Some((cut, _)) => format!("{}...", &text[..cut]),
        None => text,
    }
}

/// The node `name` in a working copy; every caller has checked that it exists.
fn node_mut<'a>(
    nodes: &'a mut IndexMap<String, Node>,
    name: &str,
) -> Result<&'a mut Node, SceneGraphError> {
    nodes
        .get_mut(name)
        .ok_or_else(|| SceneGraphError::UnknownNode {
            name: name.to_owned(),
            suggestions: Vec::new(),
        })
}
