//! The journal: every edit of a scene graph, on disk, as it happens.
//!
//! A [`JournaledGraph`] keeps a graph file (the initial state, written once) and beside it a JSON
//! Lines journal (`scene.json` → `scene.journal.jsonl`). Each edit appends one
//! [`JournalEntry`] (time, [`Origin`], the [`Edit`] asked for, and the [`Patch`] with every changed
//! node before and after) in one write call and syncs it to disk before the edit takes effect, so
//! a crash loses nothing. Several edits that belong together (what one robot motion changed) are
//! one entry ([`JournaledGraph::batch`]): an interruption leaves all of them or none. Opening the
//! pair replays the journal onto the initial state; replay applies the recorded patches, not the
//! edit logic, so it rebuilds the graph exactly even if that logic changes. A last line cut off
//! by an interruption is dropped and reported ([`JournaledGraph::torn_tail`]), not fatal; a bad
//! line before it is. Undo is itself a journaled edit, so the journal stays append-only.
//! [`JournaledGraph::in_memory`] keeps the same record without a file, for tests and simulated
//! runs.

use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use graspgraph_files::{AppendFile, TornLine};
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::edit::{NodeChange, Patch};
use crate::error::SceneGraphError;
use crate::graph::SceneGraph;
use crate::node::Node;

/// Who asked for an edit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum Origin {
    /// A model through a scene-graph tool.
    Tool,
    /// A person, by hand.
    User,
    /// The perception layer (scans, AprilTags).
    Perception,
    /// The execution layer (a completed pick or place).
    Execution,
    /// The simulator (ground truth).
    Simulator,
}

/// The edit that was asked for, as it was asked.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "op", rename_all = "snake_case")]
#[non_exhaustive]
pub enum Edit {
    /// [`SceneGraph::add_object`] with the tool's JSON arguments.
    AddObject {
        /// The arguments as received.
        arguments: Value,
    },
    /// [`SceneGraph::add_node`].
    AddNode {
        /// The new node's name.
        node: String,
        /// Where it went.
        container: String,
    },
    /// [`SceneGraph::edit`].
    Edit {
        /// The node.
        node_name: String,
        /// The attribute.
        attribute_name: String,
        /// The value as received.
        value: Value,
    },
    /// [`SceneGraph::move_node`].
    Move {
        /// The node.
        node: String,
        /// Its new container.
        new_container: String,
    },
    /// [`SceneGraph::set_coordinates`].
    SetCoordinates {
        /// The node.
        node: String,
        /// The new coordinates in metres, base frame; `None` when forgotten.
        coordinates: Option<[f64; 3]>,
    },
    /// [`JournaledGraph::undo`] of the last `count` edits.
    Undo {
        /// Edits undone.
        count: usize,
    },
    /// [`JournaledGraph::batch`]: edits made as one.
    Batch {
        /// What made them, as the caller described it (for a robot motion: the motion).
        cause: Value,
        /// The edits, in order.
        edits: Vec<Edit>,
    },
}

/// One line of the journal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JournalEntry {
    /// Position in the journal, from 0.
    pub seq: usize,
    /// Wall-clock time of the edit, milliseconds since the Unix epoch.
    pub time_unix_ms: u64,
    /// Who asked for it.
    pub origin: Origin,
    /// What was asked.
    pub edit: Edit,
    /// What changed: every changed node before and after.
    #[serde(with = "patch_json")]
    pub patch: Patch,
}

/// A scene graph whose every edit is journaled to disk.
#[derive(Debug)]
pub struct JournaledGraph {
    graph: SceneGraph,
    initial: SceneGraph,
    entries: Vec<JournalEntry>,
    /// Entries that undo can still revert, oldest first.
    undoable: Vec<usize>,
    /// The journal file and its path; `None` for an in-memory journal.
    file: Option<(PathBuf, AppendFile)>,
    /// The journal's last line as opened, when an interruption had cut it off (it was dropped).
    torn_tail: Option<TornLine>,
}

/// The edits of one [`JournaledGraph::batch`], made on the graph as they are asked for.
#[derive(Debug)]
pub struct Batch<'g> {
    graph: &'g mut SceneGraph,
    edits: Vec<Edit>,
}

impl Batch<'_> {
    /// The graph with the batch's edits so far.
    pub fn graph(&self) -> &SceneGraph {
        self.graph
    }

    /// [`SceneGraph::edit`] within the batch.
    ///
    /// # Errors
    /// The edit's errors (the whole batch is then dropped).
    pub fn edit(
        &mut self,
        node_name: &str,
        attribute_name: &str,
        value: &Value,
    ) -> Result<(), SceneGraphError> {
        self.graph.edit(node_name, attribute_name, value)?;
        self.edits.push(Edit::Edit {
            node_name: node_name.to_owned(),
            attribute_name: attribute_name.to_owned(),
            value: value.clone(),
        });
        Ok(())
    }

    /// [`SceneGraph::move_node`] within the batch.
    ///
    /// # Errors
    /// As [`Batch::edit`].
    pub fn move_node(&mut self, name: &str, new_container: &str) -> Result<(), SceneGraphError> {
        self.graph.move_node(name, new_container)?;
        self.edits.push(Edit::Move {
            node: name.to_owned(),
            new_container: new_container.to_owned(),
        });
        Ok(())
    }

    /// [`SceneGraph::set_coordinates`] within the batch.
    ///
    /// # Errors
    /// As [`Batch::edit`].
    pub fn set_coordinates(
        &mut self,
        name: &str,
        coordinates: Option<[f64; 3]>,
    ) -> Result<(), SceneGraphError> {
        self.graph.set_coordinates(name, coordinates)?;
        self.edits.push(Edit::SetCoordinates {
            node: name.to_owned(),
            coordinates,
        });
        Ok(())
    }
}

/// The journal file that belongs to a graph file: `scene.json` → `scene.journal.jsonl`.
pub fn journal_path_for(graph_path: &Path) -> PathBuf {
    let stem = graph_path
        .file_stem()
        .map_or_else(|| "scene".into(), |s| s.to_string_lossy().into_owned());
    graph_path.with_file_name(format!("{stem}.journal.jsonl"))
}

/// Rebuilds a graph from its initial state and journal entries by applying the recorded patches.
///
/// # Errors
/// [`SceneGraphError::Forbidden`] when an entry's "before" does not match the graph at that point
/// (the journal belongs to another graph), [`SceneGraphError::Invalid`] when a patch would leave
/// an invalid graph.
pub fn replay(
    initial: &SceneGraph,
    entries: &[JournalEntry],
) -> Result<SceneGraph, SceneGraphError> {
    let mut graph = initial.clone();
    for entry in entries {
        graph.apply_patch(&entry.patch)?;
    }
    Ok(graph)
}

impl JournaledGraph {
    /// Starts a journaled graph: writes `initial` to `graph_path` and an empty journal beside it
    /// (replacing both if present).
    ///
    /// # Errors
    /// [`SceneGraphError::Io`] when either file cannot be written.
    pub fn create(
        graph_path: impl AsRef<Path>,
        initial: SceneGraph,
    ) -> Result<Self, SceneGraphError> {
        let graph_path = graph_path.as_ref();
        initial.save(graph_path)?;
        let journal_path = journal_path_for(graph_path);
        let journal = AppendFile::create(&journal_path).map_err(|source| SceneGraphError::Io {
            path: journal_path.clone(),
            source,
        })?;
        Ok(Self {
            file: Some((journal_path, journal)),
            ..Self::in_memory(initial)
        })
    }

    /// A journaled graph whose journal lives only in memory (for tests and simulated runs):
    /// entries, replay and undo work as with a file.
    pub fn in_memory(initial: SceneGraph) -> Self {
        Self {
            graph: initial.clone(),
            initial,
            entries: Vec::new(),
            undoable: Vec::new(),
            file: None,
            torn_tail: None,
        }
    }

    /// Opens a journaled graph: loads the initial state from `graph_path`, replays the journal
    /// beside it (none is an empty journal) and appends further edits to it. A last line cut off
    /// by an interruption is dropped from the file and reported by [`JournaledGraph::torn_tail`].
    ///
    /// # Errors
    /// The graph file's errors, [`SceneGraphError::Journal`] for an unreadable whole line, and
    /// [`replay`]'s errors.
    pub fn open(graph_path: impl AsRef<Path>) -> Result<Self, SceneGraphError> {
        let graph_path = graph_path.as_ref();
        let initial = SceneGraph::load(graph_path)?;
        let journal_path = journal_path_for(graph_path);
        let io = |source| SceneGraphError::Io {
            path: journal_path.clone(),
            source,
        };
        let entries = if journal_path.exists() {
            read_journal(&journal_path)?.0
        } else {
            Vec::new()
        };
        let (journal, torn_tail) = AppendFile::open(&journal_path).map_err(io)?;
        let graph = replay(&initial, &entries)?;
        let mut undoable = Vec::new();
        for (index, entry) in entries.iter().enumerate() {
            match entry.edit {
                Edit::Undo { count } => undoable.truncate(undoable.len().saturating_sub(count)),
                _ => undoable.push(index),
            }
        }
        Ok(Self {
            graph,
            initial,
            entries,
            undoable,
            file: Some((journal_path, journal)),
            torn_tail,
        })
    }

    /// The journal's last line when it was opened, if an interruption had cut it off: that edit
    /// never took effect, and the line was dropped.
    pub fn torn_tail(&self) -> Option<TornLine> {
        self.torn_tail
    }

    /// The current graph.
    pub fn graph(&self) -> &SceneGraph {
        &self.graph
    }

    /// The initial state the journal starts from.
    pub fn initial(&self) -> &SceneGraph {
        &self.initial
    }

    /// Every journal entry, oldest first.
    pub fn entries(&self) -> &[JournalEntry] {
        &self.entries
    }

    /// The journal file; `None` for an in-memory journal.
    pub fn journal_path(&self) -> Option<&Path> {
        self.file.as_ref().map(|(path, _)| path.as_path())
    }

    /// How many edits [`JournaledGraph::undo`] can still revert.
    pub fn undoable(&self) -> usize {
        self.undoable.len()
    }

    /// [`SceneGraph::add_object`], journaled.
    ///
    /// # Errors
    /// The edit's errors (nothing is journaled), or [`SceneGraphError::Io`] when the journal cannot
    /// be written (the graph is then unchanged).
    pub fn add_object(
        &mut self,
        origin: Origin,
        arguments: &Value,
    ) -> Result<Patch, SceneGraphError> {
        self.record(
            origin,
            Edit::AddObject {
                arguments: arguments.clone(),
            },
            |g| g.add_object(arguments),
        )
    }

    /// [`SceneGraph::add_node`], journaled.
    ///
    /// # Errors
    /// As [`JournaledGraph::add_object`].
    pub fn add_node(
        &mut self,
        origin: Origin,
        node: Node,
        container: &str,
    ) -> Result<Patch, SceneGraphError> {
        let edit = Edit::AddNode {
            node: node.name.clone(),
            container: container.to_owned(),
        };
        self.record(origin, edit, |g| g.add_node(node, container))
    }

    /// [`SceneGraph::edit`], journaled.
    ///
    /// # Errors
    /// As [`JournaledGraph::add_object`].
    pub fn edit(
        &mut self,
        origin: Origin,
        node_name: &str,
        attribute_name: &str,
        value: &Value,
    ) -> Result<Patch, SceneGraphError> {
        let edit = Edit::Edit {
            node_name: node_name.to_owned(),
            attribute_name: attribute_name.to_owned(),
            value: value.clone(),
        };
        self.record(origin, edit, |g| g.edit(node_name, attribute_name, value))
    }

    /// [`SceneGraph::move_node`], journaled.
    ///
    /// # Errors
    /// As [`JournaledGraph::add_object`].
    pub fn move_node(
        &mut self,
        origin: Origin,
        name: &str,
        new_container: &str,
    ) -> Result<Patch, SceneGraphError> {
        let edit = Edit::Move {
            node: name.to_owned(),
            new_container: new_container.to_owned(),
        };
        self.record(origin, edit, |g| g.move_node(name, new_container))
    }

    /// [`SceneGraph::set_coordinates`], journaled.
    ///
    /// # Errors
    /// As [`JournaledGraph::add_object`].
    pub fn set_coordinates(
        &mut self,
        origin: Origin,
        name: &str,
        coordinates: Option<[f64; 3]>,
    ) -> Result<Patch, SceneGraphError> {
        let edit = Edit::SetCoordinates {
            node: name.to_owned(),
            coordinates,
        };
        self.record(origin, edit, |g| g.set_coordinates(name, coordinates))
    }

    /// Reverts the last `count` edits (undos themselves are not undone), as one journaled edit.
    ///
    /// # Errors
    /// [`SceneGraphError::NothingToUndo`] when fewer than `count` edits can be undone; else as
    /// [`JournaledGraph::add_object`].
    pub fn undo(&mut self, origin: Origin, count: usize) -> Result<Patch, SceneGraphError> {
        if count > self.undoable.len() {
            return Err(SceneGraphError::NothingToUndo {
                requested: count,
                available: self.undoable.len(),
            });
        }
        let reverted: Vec<usize> = self.undoable[self.undoable.len() - count..].to_vec();
        let inverses: Vec<Patch> = reverted
            .iter()
            .rev()
            .map(|&index| self.entries[index].patch.inverse())
            .collect();
        self.record(origin, Edit::Undo { count }, |g| {
            let before = g.clone();
            for inverse in &inverses {
                g.apply_patch(inverse)?;
            }
            Ok(Patch::between_graphs(&before, g))
        })?;
        self.undoable.truncate(self.undoable.len() - count);
        Ok(self.entries[self.entries.len() - 1].patch.clone())
    }

    /// Makes several edits as one journal entry (what one robot motion changed), so that an
    /// interruption leaves all of them or none; `cause` is kept in the entry as given.
    ///
    /// # Errors
    /// The first failing edit's error (nothing is journaled and the graph is unchanged), or
    /// [`SceneGraphError::Io`] as for [`JournaledGraph::add_object`].
    pub fn batch(
        &mut self,
        origin: Origin,
        cause: Value,
        edits: impl FnOnce(&mut Batch<'_>) -> Result<(), SceneGraphError>,
    ) -> Result<Patch, SceneGraphError> {
        self.record_with(origin, |graph| {
            let before = graph.clone();
            let mut batch = Batch {
                graph,
                edits: Vec::new(),
            };
            edits(&mut batch)?;
            let edit = Edit::Batch {
                cause,
                edits: batch.edits,
            };
            Ok((edit, Patch::between_graphs(&before, graph)))
        })
    }

    /// Writes the current graph to `path` in the paper's format (the initial file is left as is).
    ///
    /// # Errors
    /// [`SceneGraphError::Io`].
    pub fn save_current(&self, path: impl AsRef<Path>) -> Result<(), SceneGraphError> {
        self.graph.save(path)
    }

    /// Runs `apply` on a copy of the graph; when it succeeds, appends and syncs the journal
    /// entry, then makes the copy current.
    fn record(
        &mut self,
        origin: Origin,
        edit: Edit,
        apply: impl FnOnce(&mut SceneGraph) -> Result<Patch, SceneGraphError>,
    ) -> Result<Patch, SceneGraphError> {
        self.record_with(origin, |graph| Ok((edit, apply(graph)?)))
    }

    /// [`JournaledGraph::record`] for an edit that `apply` describes as it makes it.
    fn record_with(
        &mut self,
        origin: Origin,
        apply: impl FnOnce(&mut SceneGraph) -> Result<(Edit, Patch), SceneGraphError>,
    ) -> Result<Patch, SceneGraphError> {
        let mut next = self.graph.clone();
        let (edit, patch) = apply(&mut next)?;
        let entry = JournalEntry {
            seq: self.entries.len(),
            time_unix_ms: SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map_or(0, |d| u64::try_from(d.as_millis()).unwrap_or(u64::MAX)),
            origin,
            edit,
            patch: patch.clone(),
        };
        if let Some((path, file)) = &mut self.file {
            // A journal entry is plain data (strings, numbers, JSON values): serialising cannot fail.
            let line = serde_json::to_string(&entry).expect("journal entries always serialise");
            let io = |source| SceneGraphError::Io {
                path: path.clone(),
                source,
            };
            file.append_line(&line).map_err(io)?;
            file.sync_data().map_err(io)?;
        }
        if !matches!(entry.edit, Edit::Undo { .. }) {
            self.undoable.push(entry.seq);
        }
        self.entries.push(entry);
        self.graph = next;
        Ok(patch)
    }
}

/// Reads a journal file: its entries, and its last line if an interruption cut it off (left
/// out, not an error).
///
/// # Errors
/// [`SceneGraphError::Io`] when it cannot be read, [`SceneGraphError::Journal`] naming the first
/// whole line that is not an entry.
pub fn read_journal(path: &Path) -> Result<(Vec<JournalEntry>, Option<TornLine>), SceneGraphError> {
    let lines = graspgraph_files::read_lines(path).map_err(|source| SceneGraphError::Io {
        path: path.to_owned(),
        source,
    })?;
    let mut entries = Vec::with_capacity(lines.lines.len());
    for (line, text) in &lines.lines {
        let entry: JournalEntry =
            serde_json::from_str(text).map_err(|e| SceneGraphError::Journal {
                path: path.to_owned(),
                line: *line,
                message: e.to_string(),
            })?;
        entries.push(entry);
    }
    Ok((entries, lines.torn))
}

/// Patches in the journal: `[{"node": name, "before": attributes | null, "after": ...}]`, the
/// attributes in the paper's format.
mod patch_json {
    use super::*;
    use serde::de::Error as _;
    use serde::{Deserializer, Serializer};

    #[derive(Serialize, Deserialize)]
    struct Line {
        node: String,
        before: Option<Value>,
        after: Option<Value>,
    }

    pub fn serialize<S: Serializer>(patch: &Patch, serializer: S) -> Result<S::Ok, S::Error> {
        let lines: Vec<Line> = patch
            .changes
            .iter()
            .map(|change| Line {
                node: change.name.clone(),
                before: change.before.as_ref().map(Node::to_json),
                after: change.after.as_ref().map(Node::to_json),
            })
            .collect();
        lines.serialize(serializer)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Patch, D::Error> {
        let lines = Vec::<Line>::deserialize(deserializer)?;
        let read = |name: &str, value: Option<Value>| -> Result<Option<Node>, D::Error> {
            value
                .map(|value| {
                    let (node, errors) = Node::from_json(name, &value);
                    match errors.first() {
                        Some(error) => Err(D::Error::custom(error)),
                        None => Ok(node),
                    }
                })
                .transpose()
        };
        let mut changes = Vec::with_capacity(lines.len());
        for line in lines {
            changes.push(NodeChange {
                before: read(&line.node, line.before)?,
                after: read(&line.node, line.after)?,
                name: line.node,
            });
        }
        Ok(Patch { changes })
    }
}
