//! `pick_object`: the gripper empty, the object pickable, nothing on it, not shut in a closed
//! container, and its coordinates fresh; afterwards it is in the gripper and its coordinates are
//! stale (it moves).

use serde_json::{Map, Value};

use graspgraph_types::ToolName;

use super::args;
use super::state::{Effects, Localisation, StepValue, SymbolicState, effects, is_pickable};
use crate::violation::Violation;

impl SymbolicState {
    pub(super) fn pick(
        &mut self,
        args: &Map<String, Value>,
        at_step: usize,
        found: &mut Vec<Violation>,
    ) -> Result<Effects, Violation> {
        let tool = ToolName::PickObject;
        let name = args::name(tool, args, "object_name")?;
        let node = self.require_node(&name)?;
        if let Some(holding) = &self.hand {
            return Err(Violation::HandFull {
                holding: holding.clone(),
            });
        }
        if !is_pickable(node) {
            found.push(Violation::NotPickable {
                node: name.clone(),
                affordance: node.affordance.clone(),
            });
        }
        let on_top: Vec<String> = self
            .bodies_on(&name)
            .into_iter()
            .map(str::to_owned)
            .collect();
        if !on_top.is_empty() {
            found.push(Violation::Covered {
                node: name.clone(),
                on_top,
            });
        }
        if let Some((container, lid)) = self.enclosing_closed(&name) {
            found.push(Violation::InsideClosedContainer {
                node: name.clone(),
                container,
                lid,
            });
        }
        found.extend(self.freshness(&name, tool));
        self.resting_on.remove(&name);
        self.placed_at.remove(&name);
        self.localisation.insert(
            name.clone(),
            Localisation::Stale {
                moved_at_step: at_step,
            },
        );
        let summary = format!("picked `{name}`");
        self.hand = Some(name);
        Ok(effects(StepValue::Nothing, summary))
    }
}
