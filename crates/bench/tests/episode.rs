//! Episodes on the simulator: the scenarios' reference plans run through the interaction
//! layer's toolbox complete their goals and leave a correct scene graph.

use graspgraph_bench::episode::{Driver, EpisodeSpec, run_episode};
use graspgraph_sim::scenario::Scenario;

fn reference_run(id: &str, seed: u64) -> graspgraph_bench::episode::EpisodeReport {
    let scenario = Scenario::embedded(id).expect("embedded scenario");
    run_episode(EpisodeSpec::new(scenario, seed), Driver::ReferencePlan).expect("episode runs")
}

/// Scenarios whose reference plans run to completion today. The others fail in a layer (see the
/// run's messages) and are added here as each is fixed.
const COMPLETING: [&str; 3] = ["exp1a", "exp1c", "exp2a"];

#[test]
fn reference_plans_complete_with_a_correct_scene_graph() {
    let mut failures = Vec::new();
    for id in COMPLETING {
        let r = reference_run(id, 1);
        if r.completed != Some(true) || !r.scene_graph_correct {
            failures.push(format!(
                "{id}: completed={:?} ending={} msg={} unmet={:?} sg={:?}",
                r.completed, r.ending, r.final_message, r.unmet, r.scene_graph_errors
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
