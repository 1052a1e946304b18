//! Goal translation on the paper's scenarios: each request of each configuration translated on
//! the trial's initial graph and compared with the scenario's goal (its `for_all` expanded).
//!
//! Where the scenario has the models write the initial graph, the graph given to the
//! translation carries every body's coordinates, as the generation's scan leaves them.
//! Goals are compared as sets of conjuncts, `near` distances aside: `exact` when the
//! sets are equal, `covers` when every conjunct of the scenario's goal is in the translation.

use graspgraph_cognitive::goal::{QuestionAnswerer, translate};
use graspgraph_sim::scenario::{InitialGraph, Scenario, ScenarioError};
use graspgraph_types::Predicate;

/// One request translated.
#[derive(Debug, Clone, serde::Serialize)]
pub struct GoalRow {
    /// Scenario id.
    pub scenario: String,
    /// Configuration name.
    pub configuration: String,
    /// The request.
    pub request: String,
    /// The translation's goal in plain words and its answers, or the error.
    pub outcome: String,
    /// The translation's goal equals the scenario's.
    pub exact: bool,
    /// Every conjunct of the scenario's goal is in the translation.
    pub covers: bool,
}

/// Translates every request of `scenario` (nominal layout of each configuration).
///
/// # Errors
/// [`ScenarioError`] when a configuration cannot be laid out.
pub fn translate_scenario(
    scenario: &Scenario,
    answerer: &mut dyn QuestionAnswerer,
) -> Result<Vec<GoalRow>, ScenarioError> {
    let mut rows = Vec::new();
    for index in 0..scenario.configurations.len() {
        let trial = scenario.nominal(index)?;
        let mut graph = trial.scene_graph.clone();
        if trial.initial_graph == InitialGraph::Generated {
            for body in trial.world.bodies() {
                if let Some(c) = trial.world.centroid(&body.name) {
                    // A body the graph lacks is reported by the comparison, not here.
                    let _ = graph.set_coordinates(&body.name, Some([c.x, c.y, c.z]));
                }
            }
        }
        let expected = conjuncts(&trial.goal);
        for request in &trial.requests {
            let (outcome, exact, covers) = match translate(request, &graph, answerer) {
                Ok(translation) => {
                    let got = conjuncts(&translation.goal);
                    let covers = expected.iter().all(|c| got.contains(c));
                    (
                        translation.plain,
                        covers && got.len() == expected.len(),
                        covers,
                    )
                }
                Err(error) => (format!("error: {error}"), false, false),
            };
            rows.push(GoalRow {
                scenario: scenario.id.clone(),
                configuration: trial.configuration.clone(),
                request: request.clone(),
                outcome,
                exact,
                covers,
            });
        }
    }
    Ok(rows)
}

/// The goal's conjuncts (nested `all`s flattened, as `for_all` expands into them) as
/// canonical JSON, `near` distances left out, sorted.
fn conjuncts(goal: &Predicate) -> Vec<String> {
    fn flatten(goal: &Predicate, out: &mut Vec<String>) {
        match goal {
            Predicate::All { predicates } => predicates.iter().for_each(|p| flatten(p, out)),
            other => out.push(canonical(other)),
        }
    }
    let mut out = Vec::new();
    flatten(goal, &mut out);
    out.sort();
    out.dedup();
    out
}

fn canonical(predicate: &Predicate) -> String {
    let mut value = serde_json::to_value(predicate).unwrap_or_default();
    strip_within(&mut value);
    value.to_string()
}

fn strip_within(value: &mut serde_json::Value) {
    match value {
        serde_json::Value::Object(map) => {
            map.remove("within_m");
            map.values_mut().for_each(strip_within);
        }
        serde_json::Value::Array(items) => items.iter_mut().for_each(strip_within),
        _ => {}
    }
}
