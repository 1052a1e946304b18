//! The camera tools: none runs while an object is held (checked for every step in
//! [`SymbolicState::check`]). A scan localises distinct, visible objects (not the table, a point,
//! the held object or anything shut in a closed container); a point query and a VQA question take
//! a prompt; an AprilTag reading sees the tags of bodies with nothing on them, outside closed
//! containers.

use std::collections::BTreeSet;

use serde_json::{Map, Value};

use graspgraph_scene_graph::coerce;
use graspgraph_types::ToolName;

use super::state::{
    CoordinateSource, Effects, Localisation, Observed, StepValue, SymbolicState, effects,
    is_surface,
};
use crate::plan::placeholder_spans;
use crate::violation::Violation;

impl SymbolicState {
    pub(super) fn scan(
        &mut self,
        args: &Map<String, Value>,
        at_step: usize,
        observed: &Observed,
        found: &mut Vec<Violation>,
    ) -> Result<Effects, Violation> {
        let tool = ToolName::ScanAndUpdateCoordinatesInSceneGraph;
        let value = args
            .get("targets_to_scan")
            .ok_or(Violation::MissingArgument {
                tool,
                argument: "targets_to_scan",
            })?;
        let bad = || Violation::BadArgument {
            tool,
            argument: "targets_to_scan",
            expected: "a non-empty list of node names",
            got: value.to_string(),
        };
        let targets = coerce::string_list(value).map_err(|_| bad())?;
        if targets.is_empty() {
            return Err(bad());
        }
        let mut localised = Vec::new();
        for target in targets {
            if !placeholder_spans(&target).is_empty() {
                found.push(Violation::PlaceholderAsName {
                    tool,
                    argument: "targets_to_scan",
                    value: target,
                });
                continue;
            }
            if let Err(violation) = self.require_node(&target) {
                found.push(violation);
                continue;
            }
            let refusal = if is_surface(&target) {
                Some(
                    "it is not a distinct object; to place something on it, get a point with get_a_specific_coordinate_point_using_vlm",
                )
            } else if self.is_location(&target) {
                Some(
                    "it is a point, not an object; points come from get_a_specific_coordinate_point_using_vlm",
                )
            } else if self.hand.as_deref() == Some(target.as_str()) {
                Some("it is in the gripper")
            } else {
                None
            };
            if let Some(reason) = refusal {
                found.push(Violation::NotScannable {
                    node: target,
                    reason,
                });
                continue;
            }
            if let Some((container, lid)) = self.enclosing_closed(&target) {
                found.push(Violation::HiddenFromCamera {
                    node: target,
                    container,
                    lid,
                });
                continue;
            }
            if let Observed::Located { targets } = observed
                && !targets.contains(&target)
            {
                continue;
            }
            self.localisation.insert(
                target.clone(),
                Localisation::Fresh(CoordinateSource::Scan { step: at_step }),
            );
            localised.push(target);
        }
        let summary = format!("localised {}", localised.join(", "));
        Ok(effects(
            StepValue::Localised { targets: localised },
            summary,
        ))
    }

    /// An AprilTag reading: the positions of the tags the camera sees now.
    pub(super) fn read_tags(&self) -> Effects {
        let visible = self.tag_visible();
        let summary = format!(
            "positions of the visible tags: {}",
            visible.iter().cloned().collect::<Vec<_>>().join(", ")
        );
        effects(StepValue::TagPositions { visible }, summary)
    }

    /// Nodes whose AprilTag the camera would see now.
    pub(super) fn tag_visible(&self) -> BTreeSet<String> {
        self.graph
            .names()
            .filter(|name| {
                !is_surface(name)
                    && self.hand.as_deref() != Some(*name)
                    && self.bodies_on(name).is_empty()
                    && self.enclosing_closed(name).is_none()
                    && !self.is_location(name)
            })
            .map(str::to_owned)
            .collect()
    }
}
