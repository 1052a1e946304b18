//! Confirmation that binds: no motion of any kind before the user confirmed a plan, and after it
//! only that plan's motions.
//!
//! A plan is proposed (the planner's answer, or a plan the code runs); the first call that moves
//! the robot — a pick, a place, or a camera tool that takes the arm to its vantage points — shows
//! it to the user. Once confirmed, each motion must be the plan's next pending motion step: the
//! same tool, the same object and place (names as the rules resolve them), a scan of targets the
//! step names. Values that earlier steps produce (`{{step_N}}` in the plan) are free. A failed
//! step may be tried again; anything else needs a new plan, which is confirmed again. Without a
//! plan, the call itself is what the user is asked to confirm.

use graspgraph_cognitive::{Plan, Step, SymbolicState, ToolName, step_references};
use serde_json::Value;

use crate::toolbox::Confirmer;

/// What the user agreed to and how far the run is through it.
#[derive(Debug, Default)]
pub(crate) struct Consent {
    /// The plan last proposed, with the text the user is shown.
    proposed: Option<(String, Plan)>,
    /// Whether the user confirmed the proposed plan.
    confirmed: bool,
    /// Index of the first step not yet done.
    next: usize,
    /// The step the admitted motion is.
    admitted: Option<usize>,
    declined: bool,
}

impl Consent {
    /// A new plan to confirm before its first motion; it replaces the one before.
    pub(crate) fn propose(&mut self, text: String, plan: Plan) {
        self.proposed = Some((text, plan));
        self.confirmed = false;
        self.next = 0;
    }

    /// Whether the user declined the last plan they were asked about.
    pub(crate) fn declined(&self) -> bool {
        self.declined
    }

    /// Admits the motion `step` (names resolved), asking the user first when the plan is not
    /// confirmed yet.
    ///
    /// # Errors
    /// What the model is told when the user declines or the call is no step of the confirmed
    /// plan; nothing moves.
    pub(crate) fn admit(
        &mut self,
        step: &Step,
        rules: &SymbolicState,
        confirmer: &mut dyn Confirmer,
    ) -> Result<(), String> {
        let planned_motion = self
            .proposed
            .as_ref()
            .and_then(|(_, plan)| pending_motion(plan, self.next, rules));
        if planned_motion.is_none() {
            // Nothing (more) was planned: the call itself is the plan the user confirms.
            let plan = Plan::new(vec![step.clone()]);
            self.propose(plan.to_lines(), plan);
        }
        let Some((text, plan)) = &self.proposed else {
            return Err("no plan to confirm".into());
        };
        if !self.confirmed {
            if !confirmer.confirm(text) {
                self.declined = true;
                return Err(
                    "the user did not confirm the plan, so the robot must not move. Ask the user what to change"
                        .into(),
                );
            }
            self.declined = false;
            self.confirmed = true;
        }
        match pending_motion(plan, self.next, rules) {
            Some((index, expected)) if matches(step, &expected) => {
                self.admitted = Some(index);
                Ok(())
            }
            Some((index, expected)) => Err(format!(
                "{} is not what the user confirmed: the next motion of the confirmed plan is step {} ({}). Carry on with it, or ask for a new plan (plan_using_advanced_llm) for anything else; the user will be asked to confirm it",
                describe(step),
                index + 1,
                describe(&expected)
            )),
            None => Err(format!("{} is in no plan to confirm", describe(step))),
        }
    }

    /// Records that the motion admitted last ran: the plan goes on after it.
    pub(crate) fn done(&mut self) {
        if let Some(index) = self.admitted.take() {
            self.next = index + 1;
        }
    }
}

/// The plan's first motion step from `from` on, with its names resolved.
fn pending_motion(plan: &Plan, from: usize, rules: &SymbolicState) -> Option<(usize, Step)> {
    plan.steps
        .iter()
        .enumerate()
        .skip(from)
        .find(|(_, step)| step.tool.moves_robot())
        .map(|(index, step)| (index, rules.resolve_names(step)))
}

/// Whether the call is the confirmed step: same tool, same names, a scan of no other targets.
/// Arguments the plan leaves to earlier results, and the camera's prompts, are free.
fn matches(call: &Step, planned: &Step) -> bool {
    if call.tool != planned.tool {
        return false;
    }
    let bound = |key: &str| {
        planned
            .arguments
            .get(key)
            .filter(|value| step_references(value).is_empty())
    };
    match call.tool {
        ToolName::PickObject | ToolName::PlaceObject => {
            let key = call.tool.parameters()[0];
            bound(key).is_none_or(|value| call.arguments.get(key) == Some(value))
        }
        ToolName::ScanAndUpdateCoordinatesInSceneGraph => {
            let names = |value: Option<&Value>| -> Vec<String> {
                value
                    .map(graspgraph_scene_graph::coerce::string_list)
                    .and_then(Result::ok)
                    .unwrap_or_default()
            };
            match bound("targets_to_scan") {
                None => true,
                Some(planned) => {
                    let allowed = names(Some(planned));
                    names(call.arguments.get("targets_to_scan"))
                        .iter()
                        .all(|target| allowed.contains(target))
                }
            }
        }
        _ => true,
    }
}

/// A call as one line, e.g. `pick_object(object_name="apple")`.
fn describe(step: &Step) -> String {
    Plan::new(vec![step.clone()])
        .to_lines()
        .trim_start_matches("1. ")
        .trim_end()
        .to_owned()
}
