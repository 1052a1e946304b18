//! `place_object`: an object in the gripper, a target with fresh coordinates that is not the
//! held object, the table (which needs a point) or shut in a closed container; a support carries
//! one thing, a point one object; afterwards the object rests where it was put (or where the
//! robot saw it come to rest) and its coordinates are stale.

use serde_json::{Map, Value};

use graspgraph_scene_graph::DEFAULT_CONTAINER;
use graspgraph_types::ToolName;

use super::args;
use super::state::{
    Effects, Localisation, Observed, StepValue, SymbolicState, effects, is_container, is_surface,
};
use crate::violation::Violation;

impl SymbolicState {
    pub(super) fn place(
        &mut self,
        args: &Map<String, Value>,
        at_step: usize,
        observed: &Observed,
        found: &mut Vec<Violation>,
    ) -> Result<Effects, Violation> {
        let tool = ToolName::PlaceObject;
        let target = args::name(tool, args, "place_position_name")?;
        self.require_node(&target)?;
        let Some(held) = self.hand.clone() else {
            return Err(Violation::HandEmpty);
        };
        if target == held {
            return Err(Violation::PlaceOntoHeld { node: target });
        }
        let location = self.is_location(&target);
        let rests_on = if is_surface(&target) {
            found.push(Violation::NeedsPoint {
                node: target.clone(),
            });
            target.clone()
        } else if location {
            if let Some((by, _)) = self.placed_at.iter().find(|(_, point)| **point == target) {
                found.push(Violation::PointOccupied {
                    point: target.clone(),
                    by: by.clone(),
                });
            }
            self.resting_on(&target)
                .unwrap_or(DEFAULT_CONTAINER)
                .to_owned()
        } else {
            target.clone()
        };
        if !is_surface(&target) {
            if let Some(lid) = self.closing_lid(&target) {
                found.push(Violation::ContainerClosed {
                    container: target.clone(),
                    lid: lid.to_owned(),
                });
            }
            if let Some((container, lid)) = self.enclosing_closed(&target) {
                found.push(Violation::InsideClosedContainer {
                    node: target.clone(),
                    container,
                    lid,
                });
            }
            let is_container = self.graph.node(&target).is_some_and(is_container);
            if !location && !is_container && !self.bodies_on(&target).is_empty() {
                found.push(Violation::SupportOccupied {
                    support: target.clone(),
                    top: self.stack_top(&target),
                });
            }
            found.extend(self.freshness(&target, tool));
        }
        // Where it really came to rest, when the robot said so (it may roll off or topple).
        let intended = rests_on.clone();
        let rests_on = match observed {
            Observed::CameToRest { on } => on.clone(),
            _ => rests_on,
        };
        let location = location && rests_on == intended;
        self.hand = None;
        self.resting_on.insert(held.clone(), rests_on.clone());
        self.localisation.insert(
            held.clone(),
            Localisation::Stale {
                moved_at_step: at_step,
            },
        );
        if location {
            self.placed_at.insert(held.clone(), target.clone());
        }
        // Mirrors the interaction layer, which records a completed place in the graph.
        if self.graph.contains_node(&rests_on)
            && let Err(error) = self.graph.move_node(&held, &rests_on)
        {
            found.push(Violation::EditRejected {
                tool,
                message: error.to_string(),
            });
        }
        let summary = if location {
            format!("placed `{held}` at `{target}` on `{rests_on}`")
        } else {
            format!("placed `{held}` on/in `{target}`")
        };
        Ok(effects(StepValue::Nothing, summary))
    }
}
