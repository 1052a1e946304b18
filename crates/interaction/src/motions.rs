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

use crate::cell::RobotCell;
use graspgraph_execution::MotionError;
use graspgraph_scene_graph::{Edit, JournalEntry};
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
    /// the state a journal records).
    ///
    /// # Errors
    /// The motion's [`MotionError`]; a pick that grasps another body than the one recorded is
    /// [`MotionError::InvalidInput`].
    pub fn redo(&mut self, motion: &CompletedMotion) -> Result<(), MotionError> {
        match motion {
            CompletedMotion::PickObject { object, point_m } => {
                let report = self.pick(object, *point_m)?;
                if &report.object != object {
                    return Err(MotionError::InvalidInput {
                        what: format!(
                            "the pick of '{object}' grasped '{}' this time",
                            report.object
                        ),
                    });
                }
                Ok(())
            }
            CompletedMotion::PlaceObject { point_m, onto, .. } => {
                self.place(*point_m, onto.clone()).map(|_| ())
            }
        }
    }
}
