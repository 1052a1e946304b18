//! Symbolic planner benchmark: the symbolic planner ([`graspgraph_cognitive::plan_to_goal`]) on
//! every configuration of the paper's ten scenes, from the trial's initial scene graph with the
//! scenario's goal and tools, and on a generated sort-into-boxes scene of
//! [`SORT_OBJECTS`] objects; plan length, motions and planning time per scene, on one thread.
//!
//! Every plan is proved by the verifier before the planner returns it; a scene it cannot plan is
//! reported with the planner's reason.

use graspgraph_cognitive::{SymbolicState, ToolSet, plan_to_goal};
use graspgraph_harness::episode::{EpisodeError, offered_tools};
use graspgraph_scene_graph::{SceneGraph, SceneGraphError};
use graspgraph_sim::scenario::{EMBEDDED_IDS, Scenario, ScenarioError};
use graspgraph_types::Predicate;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use serde_json::{Map, Value, json};
use std::time::Instant;

/// Objects in the generated sort-into-boxes scene.
pub const SORT_OBJECTS: usize = 15;
/// Times each scene is planned; the figure is the median.
pub const REPEATS: usize = 5;

/// One scene's plan.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SceneFigures {
    /// Scenario id and configuration (`exp2b/base_1_to_base_3`), or the generated scene's name.
    pub scene: String,
    /// Whether a verified plan was found.
    pub planned: bool,
    /// Tool calls in the plan.
    pub steps: usize,
    /// Objects moved (one pick and one place each).
    pub motions: usize,
    /// Arrangements the search expanded.
    pub expansions: usize,
    /// Median planning time, milliseconds (search, writing the calls, verification).
    pub ms: f64,
    /// The planner's reason when it found no plan.
    pub error: Option<String>,
}

/// What the benchmark measured.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlannerFigures {
    /// Every scene, paper scenes first.
    pub scenes: Vec<SceneFigures>,
    /// The slowest paper scene, milliseconds.
    pub paper_max_ms: f64,
    /// The generated scene, milliseconds.
    pub sort_ms: f64,
}

/// Why the benchmark could not run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlannerBenchError {
    /// A scenario could not be laid out.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// A scenario's tools are not the paper's.
    #[error(transparent)]
    Episode(#[from] EpisodeError),
    /// The generated scene is no valid graph (a fault of the generator).
    #[error("the generated scene is no valid scene graph: {0}")]
    Generated(#[from] SceneGraphError),
}

/// Plans `goal` from `state` [`REPEATS`] times and reports the median time.
pub fn measure_scene(
    scene: String,
    state: &SymbolicState,
    goal: &Predicate,
    tools: &ToolSet,
) -> SceneFigures {
    let mut times = Vec::with_capacity(REPEATS);
    let mut outcome = None;
    for _ in 0..REPEATS {
        let started = Instant::now();
        let result = plan_to_goal(state, goal, tools);
        times.push(started.elapsed().as_secs_f64() * 1000.0);
        outcome = Some(result);
    }
    times.sort_by(f64::total_cmp);
    let ms = times[times.len() / 2];
    match outcome {
        Some(Ok(found)) => SceneFigures {
            scene,
            planned: true,
            steps: found.plan.steps.len(),
            motions: found.motions(),
            expansions: found.expansions,
            ms,
            error: None,
        },
        Some(Err(e)) => SceneFigures {
            scene,
            planned: false,
            steps: 0,
            motions: 0,
            expansions: 0,
            ms,
            error: Some(e.to_string()),
        },
        None => unreachable!("REPEATS is at least one"),
    }
}

/// Runs the benchmark.
///
/// # Errors
/// [`PlannerBenchError`] when a scenario cannot be laid out.
pub fn measure() -> Result<PlannerFigures, PlannerBenchError> {
    let mut scenes = Vec::new();
    for id in EMBEDDED_IDS {
        let scenario = Scenario::embedded(id)?;
        for configuration in 0..scenario.configurations.len().max(1) {
            let trial = scenario.trial(configuration, 0)?;
            let tools = offered_tools(&trial);
            let state = SymbolicState::new(trial.scene_graph.clone());
            let scene = if scenario.configurations.len() > 1 {
                format!("{id}/{}", trial.configuration)
            } else {
                id.to_string()
            };
            scenes.push(measure_scene(scene, &state, &trial.goal, &tools));
        }
    }
    let paper_max_ms = scenes.iter().map(|s| s.ms).fold(0.0, f64::max);
    let (graph, goal) = sort_scene(SORT_OBJECTS, 7)?;
    let sort = measure_scene(
        format!("sort_{SORT_OBJECTS}_objects"),
        &SymbolicState::new(graph),
        &goal,
        &ToolSet::vlm(),
    );
    let sort_ms = sort.ms;
    scenes.push(sort);
    Ok(PlannerFigures {
        scenes,
        paper_max_ms,
        sort_ms,
    })
}

/// One line per scene and the two budgets, for people.
pub fn summary(figures: &PlannerFigures) -> Vec<String> {
    let mut lines: Vec<String> = figures
        .scenes
        .iter()
        .map(|s| match &s.error {
            None => format!(
                "{:<28} {:>3} steps {:>3} motions {:>7} expansions {:>9.2} ms",
                s.scene, s.steps, s.motions, s.expansions, s.ms
            ),
            Some(e) => format!("{:<28} no plan ({:.2} ms): {e}", s.scene, s.ms),
        })
        .collect();
    lines.push(format!(
        "slowest paper scene {:.2} ms (budget 100 ms); {SORT_OBJECTS}-object sort {:.2} ms (budget 1000 ms)",
        figures.paper_max_ms, figures.sort_ms
    ));
    lines
}

/// A sort-into-boxes scene: three boxes (the last one closed by its lid), `objects` objects of
/// three kinds, a few of them in a wrong box (one in the closed box), the rest on the table
/// without coordinates; the goal puts every object into the box of its kind and closes the
/// closed box again.
pub fn sort_scene(objects: usize, seed: u64) -> Result<(SceneGraph, Predicate), SceneGraphError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let kinds = ["fruit", "tool", "toy"];
    let boxes: Vec<String> = kinds.iter().map(|k| format!("{k}_box")).collect();
    let lid = format!("{}_lid", boxes[2]);
    let mut items: Vec<(String, usize)> = (0..objects)
        .map(|i| (format!("item_{i:02}"), rng.random_range(0..kinds.len())))
        .collect();
    items.shuffle(&mut rng);
    let mut contents: Vec<Vec<String>> = vec![Vec::new(); boxes.len()];
    let mut on_table: Vec<String> = boxes.clone();
    for (i, (name, kind)) in items.iter().enumerate() {
        // The first few start in a wrong box, the very first in the closed one.
        let wrong = (kind + 1 + usize::from(i == 0)) % boxes.len();
        match i {
            0 => contents[2].push(name.clone()),
            1..=3 => contents[wrong].push(name.clone()),
            _ => on_table.push(name.clone()),
        }
    }
    contents[2].push(lid.clone());
    let node = |affordance: Vec<&str>, contains: &[String], about: String, at: Value| json!({"affordance": affordance, "contains": contains, "position_in_cartesian_space": "Position is explicitly defined", "things_to_know": about, "coordinates": at});
    let mut graph = Map::new();
    graph.insert(
        "workspace".into(),
        node(
            vec!["None"],
            &["table".to_string()],
            "None".into(),
            json!([]),
        ),
    );
    graph.insert(
        "table".into(),
        node(vec!["fixed in space"], &on_table, "None".into(), json!([])),
    );
    for (b, name) in boxes.iter().enumerate() {
        let x = -0.3 + 0.3 * b as f64;
        graph.insert(
            name.clone(),
            node(
                vec!["pickable"],
                &contents[b],
                format!("The box for every {}.", kinds[b]),
                json!([x, -0.8, 0.06]),
            ),
        );
    }
    graph.insert(
        lid.clone(),
        node(
            vec!["pickable"],
            &[],
            format!("The lid of the {}; grasp it by its knob.", boxes[2]),
            json!([]),
        ),
    );
    for (name, kind) in &items {
        graph.insert(
            name.clone(),
            node(
                vec!["pickable"],
                &[],
                format!("A small {}.", kinds[*kind]),
                json!([]),
            ),
        );
    }
    let graph = SceneGraph::from_json_value(&Value::Object(graph))?;
    let mut predicates: Vec<Predicate> = items
        .iter()
        .map(|(name, kind)| Predicate::Inside {
            object: name.clone(),
            container: boxes[*kind].clone(),
        })
        .collect();
    predicates.push(Predicate::Closed {
        container: boxes[2].clone(),
    });
    Ok((graph, Predicate::All { predicates }))
}
