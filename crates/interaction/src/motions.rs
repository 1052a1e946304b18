//! The completed robot motions a run's journal records, and doing them again.
//!
//! Each completed pick and place changes the scene graph in one journal entry
//! ([`graspgraph_scene_graph::JournaledGraph::batch`]) whose cause is a [`CompletedMotion`]: the
//! motion as the arm was commanded (object or target, the point in the base frame). The journal
//! is thus the record of what the arm did as well as of what the graph says, written in the same
//! line, so an interruption can never leave one without the other.
//!
//! A real arm's world outlives an interrupted run; a simulated one does not. To continue an
//! interrupted run on the simulator, the harness lays the trial out again and has the arm do the
//! journal's completed motions once more ([`RobotCell::redo`]), in order, before anything else.

use crate::cell::{CellError, RobotCell};
use graspgraph_execution::MotionError;
use graspgraph_scene_graph::{Edit, JournalEntry};
use graspgraph_types::Support;
use serde::{Deserialize, Serialize};
use serde_json::Value;

/// A completed pick or place, as its journal entry names it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "motion", rename_all = "snake_case")]
pub enum CompletedMotion {
    /// `pick_object`: the object grasped, at the centroid the scene graph gave.
    PickObject {
        /// The object's node name.
        object: String,
        /// Where the arm went for it, metres, base frame.
        point_m: [f64; 3],
    },
    /// `place_object`: the held object put down at the target's point.
    PlaceObject {
        /// The target node's name.
        target: String,
        /// The point it was put at, metres, base frame.
        point_m: [f64; 3],
        /// The body it was put on or into, when the target is one.
        onto: Option<String>,
    },
}

impl CompletedMotion {
    /// The journal entry's cause for this motion.
    pub fn to_cause(&self) -> Value {
        // Plain strings and numbers: serialising cannot fail.
        serde_json::to_value(self).unwrap_or(Value::Null)
    }

    /// The completed motions of a journal, in order.
    pub fn in_journal(entries: &[JournalEntry]) -> Vec<CompletedMotion> {
        entries
            .iter()
            .filter_map(|entry| match &entry.edit {
                Edit::Batch { cause, .. } => serde_json::from_value(cause.clone()).ok(),
                _ => None,
            })
            .collect()
    }
}

impl std::fmt::Display for CompletedMotion {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::PickObject { object, .. } => write!(f, "pick_object({object})"),
            Self::PlaceObject { target, .. } => write!(f, "place_object({target})"),
        }
    }
}

impl RobotCell {
    /// Does a completed motion again, as it was commanded (to bring a fresh simulated world to
    /// the state a journal records). The picked body is known where the arm went for it and,
    /// once placed, where it came to rest, so that perceived obstacles name it (the caller tells
    /// the cell the other bodies first, [`RobotCell::know`]).
    ///
    /// # Errors
    /// The motion's [`CellError`]; a pick that grasps another body than the one recorded is
    /// [`MotionError::InvalidInput`].
    pub fn redo(&mut self, motion: &CompletedMotion) -> Result<(), CellError> {
        match motion {
            CompletedMotion::PickObject { object, point_m } => {
                // The body lies where the arm went for it (in what the graph said it was in).
                let inside = self.known_inside(object);
                self.know_at(object, *point_m, inside.as_deref());
                let report = self.pick(object, *point_m)?;
                if &report.object != object {
                    return Err(MotionError::InvalidInput {
                        what: format!(
                            "the pick of '{object}' grasped '{}' this time",
                            report.object
                        ),
                    }
                    .into());
                }
                Ok(())
            }
            CompletedMotion::PlaceObject { point_m, onto, .. } => {
                let report = self.place(*point_m, onto.clone())?;
                let on = match &report.support {
                    Support::Table => None,
                    Support::Body(name) | Support::Container(name) => Some(name.as_str()),
                };
                self.know_at(&report.object, report.position, on);
                Ok(())
            }
        }
    }
}
