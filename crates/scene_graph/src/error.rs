//! Typed errors of the scene graph.
//!
//! [`ValidationError`] is one thing wrong with a graph document or a graph state; it always names
//! the node (and the field, where one is at fault). Loading reports every problem found at once in
//! [`SceneGraphError::Invalid`]. The edit errors are read by models, so their messages say what was
//! wrong and what to do instead.

use std::fmt;
use std::path::PathBuf;

/// One problem with a scene graph's content or structure.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ValidationError {
    /// The document's top level is not a JSON object of nodes.
    #[error("the scene graph must be a JSON object whose keys are node names, found {found}")]
    NotAnObject {
        /// JSON type found instead.
        found: &'static str,
    },
    /// A key appears twice in one JSON object; JSON parsers would silently keep only one.
    #[error("{}", duplicate_key_message(.node.as_deref(), .path, .key))]
    DuplicateKey {
        /// Node the duplicated key belongs to (the key itself when a node name is duplicated).
        node: Option<String>,
        /// Dotted path of the object that holds the key (`""` for the top level).
        path: String,
        /// The duplicated key.
        key: String,
    },
    /// A node name is empty or only whitespace.
    #[error("a node has an empty name; give every node a non-empty name")]
    EmptyName,
    /// A node name has characters that do not print as themselves, or is too long.
    #[error("node \"{node}\": the name {reason}")]
    InvalidName {
        /// The name, with control characters escaped.
        node: String,
        /// What is wrong.
        reason: String,
    },
    /// A node's value is not a JSON object of attributes.
    #[error("{node}: a node must be a JSON object of attributes, found {found}")]
    NodeNotAnObject {
        /// The node.
        node: String,
        /// JSON type found instead.
        found: &'static str,
    },
    /// An attribute has the wrong JSON type.
    #[error("{node}: field `{field}` must be {expected}, found {found}")]
    WrongType {
        /// The node.
        node: String,
        /// The attribute.
        field: String,
        /// What the attribute must be.
        expected: &'static str,
        /// What was found (JSON type, or the offending element).
        found: String,
    },
    /// `coordinates` is neither empty nor three finite numbers.
    #[error(
        "{node}: field `coordinates` must be [] or [x, y, z] (three finite numbers in metres), {reason}"
    )]
    InvalidCoordinates {
        /// The node.
        node: String,
        /// What is wrong.
        reason: String,
    },
    /// A `contains` entry names no node of the graph.
    #[error("{container}: field `contains` names `{missing}`, which is not a node of the graph{}", did_you_mean(.suggestions))]
    UnknownContained {
        /// The container whose `contains` is wrong.
        container: String,
        /// The name that is not a node.
        missing: String,
        /// Existing names close to `missing`.
        suggestions: Vec<String>,
    },
    /// The same entry appears twice in one `contains` list.
    #[error("{container}: field `contains` lists `{entry}` more than once")]
    DuplicateContainsEntry {
        /// The container.
        container: String,
        /// The repeated entry.
        entry: String,
    },
    /// A node is listed in the `contains` of more than one container.
    #[error("{node}: is inside more than one container ({}); a node has at most one container", .containers.join(", "))]
    MultipleContainers {
        /// The node.
        node: String,
        /// Every container that lists it.
        containers: Vec<String>,
    },
    /// Containment goes round in a circle.
    #[error("{}: containment cycle {}", .cycle.first().map(String::as_str).unwrap_or(""), cycle_text(.cycle))]
    ContainmentCycle {
        /// Nodes on the cycle, each containing the next (and the last the first).
        cycle: Vec<String>,
    },
    /// There is no `workspace` node, the root of every scene graph.
    #[error(
        "workspace: the graph has no `workspace` node; every scene graph is rooted at `workspace`"
    )]
    MissingRoot,
    /// `workspace` is listed inside another node.
    #[error(
        "workspace: is listed in the `contains` of `{container}`, but `workspace` is the root and is inside nothing"
    )]
    RootContained {
        /// The container listing `workspace`.
        container: String,
    },
    /// A node other than `workspace` is inside no container, so the graph would have a second root.
    #[error(
        "{node}: is inside no container; every node except `workspace` must be in exactly one `contains` list"
    )]
    Uncontained {
        /// The node.
        node: String,
    },
}

fn duplicate_key_message(node: Option<&str>, path: &str, key: &str) -> String {
    match (node, path.is_empty()) {
        (_, true) => {
            format!("{key}: node appears twice in the document; node names must be unique")
        }
        (Some(node), false) => {
            format!("{node}: key `{key}` appears twice in `{path}`; keep one of them")
        }
        (None, false) => format!("key `{key}` appears twice in `{path}`; keep one of them"),
    }
}

fn cycle_text(cycle: &[String]) -> String {
    let mut text = cycle.join(" contains ");
    if let Some(first) = cycle.first() {
        text.push_str(" contains ");
        text.push_str(first);
    }
    text
}

/// `"node: "`, or nothing for an empty node name.
fn node_prefix(node: &str) -> String {
    if node.is_empty() {
        String::new()
    } else {
        format!("{node}: ")
    }
}

/// `" (did you mean `a` or `b`?)"`, or nothing when there are no suggestions.
pub(crate) fn did_you_mean(suggestions: &[String]) -> String {
    if suggestions.is_empty() {
        return String::new();
    }
    let quoted: Vec<String> = suggestions.iter().map(|s| format!("`{s}`")).collect();
    format!(" (did you mean {}?)", quoted.join(" or "))
}

/// Every problem found in one graph, in document order.
#[derive(Debug, Clone, PartialEq)]
pub struct ValidationErrors(pub Vec<ValidationError>);

impl fmt::Display for ValidationErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, error) in self.0.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{error}")?;
        }
        Ok(())
    }
}

/// Errors of loading, saving and editing a scene graph.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SceneGraphError {
    /// The text is not JSON.
    #[error("the scene graph is not valid JSON at line {line}, column {column}: {message}")]
    Json {
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// The parser's message.
        message: String,
    },
    /// The graph (as loaded, or as an edit would leave it) is invalid; one line per problem.
    #[error("{0}")]
    Invalid(ValidationErrors),
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// A journal line could not be read back.
    #[error("{path}: journal line {line} is unreadable: {message}")]
    Journal {
        /// The journal file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// An edit names a node that does not exist.
    #[error("there is no node `{name}` in the scene graph{}; use a node name exactly as the scene graph spells it", did_you_mean(.suggestions))]
    UnknownNode {
        /// The name given.
        name: String,
        /// Existing names close to it.
        suggestions: Vec<String>,
    },
    /// `add_object` names a node that already exists.
    #[error(
        "a node `{name}` already exists; use edit_scenegraph to change it, or choose another name"
    )]
    NodeExists {
        /// The name.
        name: String,
    },
    /// An edit names an attribute the node does not have.
    #[error("node `{node}` has no attribute `{attribute}`{}; its attributes are: {}. To note a new fact, edit `things_to_know`", did_you_mean(.suggestions), .available.join(", "))]
    UnknownAttribute {
        /// The node.
        node: String,
        /// The attribute given.
        attribute: String,
        /// Attributes close to it.
        suggestions: Vec<String>,
        /// Every attribute the node has.
        available: Vec<String>,
    },
    /// A tool call carries an argument the tool does not take.
    #[error("{tool} takes no argument `{argument}`; its arguments are: {accepted}")]
    UnknownArgument {
        /// The tool.
        tool: &'static str,
        /// The argument given.
        argument: String,
        /// The arguments it takes.
        accepted: String,
    },
    /// An edit argument has a form that cannot be read.
    #[error("{}value for `{field}` is not usable: expected {expected}, got {got}", node_prefix(.node))]
    BadValue {
        /// The node (empty when the node itself is what is missing).
        node: String,
        /// The attribute or argument.
        field: String,
        /// What would have been accepted.
        expected: &'static str,
        /// The value received, as JSON.
        got: String,
    },
    /// An edit is not allowed by the rules of the scene graph.
    #[error("{node}: {reason}")]
    Forbidden {
        /// The node.
        node: String,
        /// Why, and what to do instead.
        reason: String,
    },
    /// `undo` was asked for more edits than there are.
    #[error("cannot undo {requested} edits: only {available} can be undone")]
    NothingToUndo {
        /// Edits asked for.
        requested: usize,
        /// Edits that can be undone.
        available: usize,
    },
}

impl SceneGraphError {
    /// The validation problems, when this error is [`SceneGraphError::Invalid`].
    pub fn validation_errors(&self) -> &[ValidationError] {
        match self {
            Self::Invalid(errors) => &errors.0,
            _ => &[],
        }
    }
}
