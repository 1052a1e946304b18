//! Scenarios: the paper's experiments as files, and trials built from them.
//!
//! # File format (TOML, `version = 1`)
//!
//! Unknown fields are errors everywhere. Lengths in metres, angles in radians, colours sRGB.
//!
//! ```toml
//! version = 1
//! id = "exp1a"                          # unique id
//! title = "Orange between apple and yarn"
//! description = "..."                   # optional
//! tools = ["pick_object", "place_object", ...]   # the paper's tool names the agent is offered
//! requests = ["Move the orange between the apple and yarn", ...]  # the paper's phrasing first
//! scene_graph = '''{ ... }'''           # optional: the initial scene graph (paper JSON);
//!                                       # generated from the world when absent
//! initial_graph = "given"               # optional: "generated" when the models write the
//!                                       # initial graph from the camera (Exps. I-A, I-B, II-A)
//! goal = { op = "between", object = "orange", a = "apple", b = "yarn" }  # graspgraph_types::Predicate
//!
//! [table]                               # optional, these are the defaults
//! height_m = 0.0
//! centre_xy = [0.0, -0.65]
//! size_m = [1.4, 0.9]
//!
//! [[bodies]]
//! name = "orange"                       # snake_case; the scene-graph node name
//! shape = { type = "sphere", radius_m = 0.037 }   # box | cylinder | sphere | container | lid
//! colour = [255, 130, 0]
//! category = "fruit"
//! mass_kg = 0.15
//! aliases = ["orange fruit"]            # optional; names the simulator VLM also answers to
//! apriltag = { id = 3, size_m = 0.04 }  # optional; tag36h11 on the top face
//! fixed = false                         # optional; fixed to the table
//! at = [0.3, -0.5]                      # exactly one of: at (table xy), on = "body", inside = "container"
//! offset_xy = [0.0, 0.0]                # optional, with on / inside
//! yaw_rad = 0.0                         # optional
//! jitter_m = 0.04                       # optional; per-trial uniform ± offset in x and y
//! node = { affordance = ["pickable", "edible"], things_to_know = "...",
//!          position_in_cartesian_space = "centroid_can_be_obtained", coordinates_known = false }
//!
//! [[reference_plan]]                    # optional; the tool calls a correct agent makes
//! name = "get_a_specific_coordinate_point_using_vlm"
//! arguments = { prompt_to_vlm = "free spot between the apple and the yarn" }
//!
//! [reference_answers]                   # optional; what a correct VLM answers, by 1-based step
//! 1 = [0.0, -0.7, 0.0]
//!
//! [[vantage_points]]                    # optional; defaults: top, left, right, front
//! name = "top"
//! camera_position = [0.0, -0.65, 0.9]
//! look_at = [0.0, -0.65, 0.0]
//!
//! [[configurations]]                    # optional start/end variants (Tower of Hanoi)
//! name = "base_1_to_base_3"
//! placements = [{ body = "disc_3", on = "base_1" }]   # override where bodies start
//! requests = ["..."]                    # optional overrides of the top-level fields
//! goal = { ... }
//! reference_plan = [{ name = "...", arguments = { ... } }]
//! ```
//!
//! A string argument of a reference-plan step may stand for an earlier step's result with
//! `{{step_N}}` (N is the 1-based step index), or for one member of an object result with
//! `{{step_N.KEY}}` (e.g. `{{step_3.tag_4}}`: tag 4 of an AprilTag query).
//!
//! The tools and a reference plan's tool names are the paper's (read as the shared types'
//! [`ToolSet`] and [`ToolCall`]). Whether a reference plan obeys the rules of the tools is the
//! cognitive layer's verifier's to say; the simulator knows the world, not the rules.

use crate::body::{AprilTag, Body, BodyShape};
use crate::goal::{self, GoalError};
use crate::robot::SimRobot;
use crate::world::{Placement, Table, World, WorldError};
use graspgraph_scene_graph::{DEFAULT_CONTAINER as TABLE, Node, ROOT, SceneGraph};
use graspgraph_types::{Predicate, Support, ToolCall, ToolSet, VantagePoint};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Deserialize;
use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::Path;

/// The scenario file format version this crate reads.
pub const FORMAT_VERSION: u32 = 1;

/// Ids of the embedded scenarios: the paper's ten experiments.
pub const EMBEDDED_IDS: [&str; 10] = [
    "exp1a", "exp1b1", "exp1b2", "exp1c", "exp1d", "exp2a", "exp2b", "exp3a", "exp3b", "exp3c",
];

fn embedded_text(id: &str) -> Option<&'static str> {
    Some(match id {
        "exp1a" => include_str!("../scenarios/exp1a.toml"),
        "exp1b1" => include_str!("../scenarios/exp1b1.toml"),
        "exp1b2" => include_str!("../scenarios/exp1b2.toml"),
        "exp1c" => include_str!("../scenarios/exp1c.toml"),
        "exp1d" => include_str!("../scenarios/exp1d.toml"),
        "exp2a" => include_str!("../scenarios/exp2a.toml"),
        "exp2b" => include_str!("../scenarios/exp2b.toml"),
        "exp3a" => include_str!("../scenarios/exp3a.toml"),
        "exp3b" => include_str!("../scenarios/exp3b.toml"),
        "exp3c" => include_str!("../scenarios/exp3c.toml"),
        _ => return None,
    })
}

/// Why a scenario could not be read or does not hold together. Each names the file, the field
/// and (where there is one) the body.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("cannot read scenario file '{file}': {message}")]
    Read {
        /// The file.
        file: String,
        /// The system's message.
        message: String,
    },
    /// Not valid TOML, an unknown field, or a value of the wrong type.
    #[error("scenario '{file}': {message}")]
    Parse {
        /// The file.
        file: String,
        /// What the parser said, with the line and the field.
        message: String,
    },
    /// The content does not hold together.
    #[error("scenario '{file}', field `{field}`: {message}")]
    Invalid {
        /// The file.
        file: String,
        /// The field, e.g. `bodies[3].on`.
        field: String,
        /// What is wrong, naming the body.
        message: String,
    },
    /// No embedded scenario has this id and no file has this path.
    #[error("no scenario '{0}': give one of {ids} or a path to a .toml file", ids = EMBEDDED_IDS.join(", "))]
    Unknown(String),
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct TableSpec {
    #[serde(default)]
    height_m: f64,
    #[serde(default = "default_table_centre")]
    centre_xy: [f64; 2],
    #[serde(default = "default_table_size")]
    size_m: [f64; 2],
    #[serde(default = "default_table_colour")]
    colour: [u8; 3],
}

fn default_table_centre() -> [f64; 2] {
    [0.0, -0.65]
}
fn default_table_size() -> [f64; 2] {
    [1.4, 0.9]
}
fn default_table_colour() -> [u8; 3] {
    [196, 170, 132]
}

impl Default for TableSpec {
    fn default() -> Self {
        Self {
            height_m: 0.0,
            centre_xy: default_table_centre(),
            size_m: default_table_size(),
            colour: default_table_colour(),
        }
    }
}

/// The scene-graph attributes of a body's node.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NodeSpec {
    /// Affordances, e.g. `["pickable", "edible"]`.
    pub affordance: Vec<String>,
    /// Notes for the models.
    pub things_to_know: String,
    /// Where it is, as text (`centroid_can_be_obtained`, `Position is explicitly defined`).
    pub position_in_cartesian_space: String,
    /// Whether the initial graph states its coordinates (its centroid); otherwise `[]`.
    #[serde(default)]
    pub coordinates_known: bool,
}

/// A body as the scenario file describes it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodySpec {
    /// Name (scene-graph node name).
    pub name: String,
    /// Shape.
    pub shape: BodyShape,
    /// Colour, sRGB.
    pub colour: [u8; 3],
    /// Semantic category.
    pub category: String,
    /// Mass, kilograms.
    pub mass_kg: f64,
    /// Other names.
    #[serde(default)]
    pub aliases: Vec<String>,
    /// AprilTag on the top face.
    #[serde(default)]
    pub apriltag: Option<AprilTag>,
    /// Fixed to the table.
    #[serde(default)]
    pub fixed: bool,
    /// Centre on the table.
    #[serde(default)]
    pub at: Option<[f64; 2]>,
    /// The body it stands on.
    #[serde(default)]
    pub on: Option<String>,
    /// The container it is in.
    #[serde(default)]
    pub inside: Option<String>,
    /// Offset from the centre of `on` / `inside`.
    #[serde(default)]
    pub offset_xy: [f64; 2],
    /// Rotation about z.
    #[serde(default)]
    pub yaw_rad: f64,
    /// Per-trial uniform random offset in x and y, ± metres.
    #[serde(default)]
    pub jitter_m: f64,
    /// Scene-graph attributes.
    pub node: NodeSpec,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct PlacementSpec {
    body: String,
    #[serde(default)]
    at: Option<[f64; 2]>,
    #[serde(default)]
    on: Option<String>,
    #[serde(default)]
    inside: Option<String>,
    #[serde(default)]
    offset_xy: [f64; 2],
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct ConfigurationSpec {
    name: String,
    #[serde(default)]
    placements: Vec<PlacementSpec>,
    #[serde(default)]
    requests: Option<Vec<String>>,
    #[serde(default)]
    goal: Option<Predicate>,
    #[serde(default)]
    reference_plan: Option<Vec<ToolCall>>,
    #[serde(default)]
    reference_answers: Option<BTreeMap<String, serde_json::Value>>,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    version: u32,
    id: String,
    title: String,
    #[serde(default)]
    description: String,
    #[serde(default)]
    table: TableSpec,
    tools: ToolSet,
    requests: Vec<String>,
    #[serde(default)]
    scene_graph: Option<String>,
    #[serde(default)]
    initial_graph: InitialGraph,
    goal: Predicate,
    bodies: Vec<BodySpec>,
    #[serde(default)]
    reference_plan: Vec<ToolCall>,
    #[serde(default)]
    reference_answers: BTreeMap<String, serde_json::Value>,
    #[serde(default)]
    vantage_points: Vec<VantagePoint>,
    #[serde(default)]
    configurations: Vec<ConfigurationSpec>,
}

/// One start/end variant of a scenario, with everything that may differ between variants.
#[derive(Debug, Clone, PartialEq)]
pub struct Configuration {
    /// Name (`default` when the file has no configurations).
    pub name: String,
    /// Bodies in placement order, with this configuration's placements applied.
    pub bodies: Vec<BodySpec>,
    /// Request phrasings, the paper's own first.
    pub requests: Vec<String>,
    /// Goal, as written (with `for_all`).
    pub goal: Predicate,
    /// Reference plan.
    pub reference_plan: Vec<ToolCall>,
    /// What a correct VLM answers at some steps of the reference plan, by 1-based step index.
    pub reference_answers: BTreeMap<usize, serde_json::Value>,
}

/// A loaded scenario: the file's content, checked for syntax; [`Scenario::validate`] checks the rest.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Where it came from (a path, or `embedded:ID`).
    pub source: String,
    /// Id.
    pub id: String,
    /// One-line title.
    pub title: String,
    /// Longer description.
    pub description: String,
    /// The table.
    pub table: Table,
    /// The tools offered to the agent.
    pub tools: ToolSet,
    /// Named camera viewpoints for scanning.
    pub vantage_points: Vec<VantagePoint>,
    /// Start/end variants; at least one.
    pub configurations: Vec<Configuration>,
    /// Whether the agent is given the initial scene graph or the models write it.
    pub initial_graph: InitialGraph,
    scene_graph: Option<String>,
}

/// Where the agent's initial scene graph comes from. The paper let the models write it in
/// Exps. I-A, I-B and II-A and gave it in the others.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum InitialGraph {
    /// The scenario's graph ([`Trial::scene_graph`]) is given to the agent.
    #[default]
    Given,
    /// The models write it from the camera's view; [`Trial::scene_graph`] is then the
    /// reference it is scored against.
    Generated,
}

/// One trial of a scenario: a world laid out for a seed, and what the agent gets and is judged on.
#[derive(Debug, Clone)]
pub struct Trial {
    /// Scenario id.
    pub scenario: String,
    /// Configuration name.
    pub configuration: String,
    /// The seed it was laid out with.
    pub seed: u64,
    /// The world.
    pub world: World,
    /// The initial scene graph given to the agent (the reference, when it is generated).
    pub scene_graph: SceneGraph,
    /// Whether the agent is given [`Trial::scene_graph`] or the models write the graph.
    pub initial_graph: InitialGraph,
    /// Request phrasings, the paper's own first.
    pub requests: Vec<String>,
    /// The goal with `for_all` expanded over this world's bodies.
    pub goal: Predicate,
    /// The tools offered.
    pub tools: ToolSet,
    /// Vantage points for scanning.
    pub vantage_points: Vec<VantagePoint>,
    /// The reference plan.
    pub reference_plan: Vec<ToolCall>,
    /// What a correct VLM answers at some reference-plan steps (1-based).
    pub reference_answers: BTreeMap<usize, serde_json::Value>,
}

impl Trial {
    /// The simulated robot over this trial's world, noise and slips seeded by `seed`.
    pub fn robot(&self, seed: u64) -> SimRobot {
        SimRobot::new(self.world.clone(), seed)
    }

    /// Whether the goal holds in `world` (the Hanoi rule over its whole episode log).
    pub fn goal_met(&self, world: &World) -> Result<bool, GoalError> {
        goal::evaluate(world, &self.goal)
    }
}

impl Scenario {
    /// The embedded scenario with this id (one of [`EMBEDDED_IDS`]).
    pub fn embedded(id: &str) -> Result<Self, ScenarioError> {
        let text = embedded_text(id).ok_or_else(|| ScenarioError::Unknown(id.to_string()))?;
        Self::from_toml_str(text, &format!("embedded:{id}"))
    }

    /// All ten embedded scenarios, in the paper's order.
    pub fn all_embedded() -> Result<Vec<Self>, ScenarioError> {
        EMBEDDED_IDS.iter().map(|id| Self::embedded(id)).collect()
    }

    /// An embedded id, or else a path to a scenario file.
    pub fn resolve(id_or_path: &str) -> Result<Self, ScenarioError> {
        if embedded_text(id_or_path).is_some() {
            return Self::embedded(id_or_path);
        }
        let path = Path::new(id_or_path);
        if path.exists() {
            return Self::load(path);
        }
        Err(ScenarioError::Unknown(id_or_path.to_string()))
    }

    /// Reads a scenario file.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError::Read {
            file: file.clone(),
            message: e.to_string(),
        })?;
        Self::from_toml_str(&text, &file)
    }

    /// Parses scenario text; `source` names it in errors.
    pub fn from_toml_str(text: &str, source: &str) -> Result<Self, ScenarioError> {
        let parse = |message: String| ScenarioError::Parse {
            file: source.to_string(),
            message,
        };
        let file: ScenarioFile = toml::from_str(text).map_err(|e| parse(e.to_string()))?;
        let invalid = |field: &str, message: String| ScenarioError::Invalid {
            file: source.to_string(),
            field: field.to_string(),
            message,
        };
        if file.version != FORMAT_VERSION {
            return Err(invalid(
                "version",
                format!(
                    "version {} is not supported; this build reads version {FORMAT_VERSION}",
                    file.version
                ),
            ));
        }
        check_numbers(&file).map_err(|(field, message)| invalid(&field, message))?;
        let table = Table {
            height_m: file.table.height_m,
            centre_xy: file.table.centre_xy,
            size_m: file.table.size_m,
            colour: file.table.colour,
        };
        let vantage_points = if file.vantage_points.is_empty() {
            default_vantage_points(&table)
        } else {
            file.vantage_points.clone()
        };
        let answers = |map: &BTreeMap<String, serde_json::Value>, field: &str| {
            map.iter()
                .map(|(k, v)| {
                    k.parse::<usize>().map(|n| (n, v.clone())).map_err(|_| {
                        invalid(
                            field,
                            format!("key '{k}' is not a step number (1-based integer)"),
                        )
                    })
                })
                .collect::<Result<BTreeMap<_, _>, _>>()
        };
        let default_answers = answers(&file.reference_answers, "reference_answers")?;
        let mut configurations = Vec::new();
        if file.configurations.is_empty() {
            configurations.push(Configuration {
                name: "default".to_string(),
                bodies: file.bodies.clone(),
                requests: file.requests.clone(),
                goal: file.goal.clone(),
                reference_plan: file.reference_plan.clone(),
                reference_answers: default_answers.clone(),
            });
        }
        for (k, c) in file.configurations.iter().enumerate() {
            let mut bodies = file.bodies.clone();
            for (p_index, p) in c.placements.iter().enumerate() {
                let field = format!("configurations[{k}].placements[{p_index}]");
                let Some(body) = bodies.iter_mut().find(|b| b.name == p.body) else {
                    return Err(invalid(
                        &field,
                        format!("body '{}' is not defined in `bodies`", p.body),
                    ));
                };
                body.at = p.at;
                body.on = p.on.clone();
                body.inside = p.inside.clone();
                body.offset_xy = p.offset_xy;
            }
            configurations.push(Configuration {
                name: c.name.clone(),
                bodies: placement_order(bodies),
                requests: c.requests.clone().unwrap_or_else(|| file.requests.clone()),
                goal: c.goal.clone().unwrap_or_else(|| file.goal.clone()),
                reference_plan: c
                    .reference_plan
                    .clone()
                    .unwrap_or_else(|| file.reference_plan.clone()),
                reference_answers: match &c.reference_answers {
                    Some(map) => answers(map, &format!("configurations[{k}].reference_answers"))?,
                    None => default_answers.clone(),
                },
            });
        }
        Ok(Self {
            source: source.to_string(),
            id: file.id,
            title: file.title,
            description: file.description,
            table,
            tools: file.tools,
            vantage_points,
            configurations,
            initial_graph: file.initial_graph,
            scene_graph: file.scene_graph,
        })
    }

    /// The trial of configuration `configuration` (index) laid out with `seed`: each body's
    /// position is jittered within its `jitter_m`; layouts that would overlap are redrawn.
    pub fn trial(&self, configuration: usize, seed: u64) -> Result<Trial, ScenarioError> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut last = None;
        for _draw in 0..64 {
            match self.build(configuration, Some(&mut rng)) {
                Ok(mut trial) => {
                    trial.seed = seed;
                    return Ok(trial);
                }
                Err(e) => last = Some(e),
            }
        }
        Err(last.unwrap_or_else(|| self.invalid("bodies", "no layout fits".to_string())))
    }

    /// The trial of configuration `configuration` exactly as the file lays it out (no jitter).
    pub fn nominal(&self, configuration: usize) -> Result<Trial, ScenarioError> {
        self.build(configuration, None)
    }

    fn invalid(&self, field: &str, message: String) -> ScenarioError {
        ScenarioError::Invalid {
            file: self.source.clone(),
            field: field.to_string(),
            message,
        }
    }

    fn build(
        &self,
        configuration: usize,
        mut rng: Option<&mut ChaCha8Rng>,
    ) -> Result<Trial, ScenarioError> {
        let config = self.configurations.get(configuration).ok_or_else(|| {
            self.invalid(
                "configurations",
                format!(
                    "configuration {configuration} does not exist; there are {}",
                    self.configurations.len()
                ),
            )
        })?;
        let mut world = World::new(self.table);
        for (k, spec) in config.bodies.iter().enumerate() {
            let field = format!("bodies[{k}]");
            if !(spec.jitter_m.is_finite() && spec.jitter_m >= 0.0) {
                return Err(self.invalid(
                    &format!("{field}.jitter_m"),
                    format!("body '{}' needs a finite jitter of 0 m or more", spec.name),
                ));
            }
            let mut jitter = [0.0, 0.0];
            if let Some(rng) = rng.as_deref_mut()
                && spec.jitter_m > 0.0
            {
                jitter = [
                    rng.random_range(-spec.jitter_m..=spec.jitter_m),
                    rng.random_range(-spec.jitter_m..=spec.jitter_m),
                ];
            }
            let placement = match (&spec.at, &spec.on, &spec.inside) {
                (Some(xy), None, None) => Placement::Table {
                    xy: [xy[0] + jitter[0], xy[1] + jitter[1]],
                    yaw: spec.yaw_rad,
                },
                (None, Some(support), None) => Placement::On {
                    support: support.clone(),
                    offset_xy: [spec.offset_xy[0] + jitter[0], spec.offset_xy[1] + jitter[1]],
                    yaw: spec.yaw_rad,
                },
                (None, None, Some(container)) => Placement::Inside {
                    container: container.clone(),
                    offset_xy: [spec.offset_xy[0] + jitter[0], spec.offset_xy[1] + jitter[1]],
                    yaw: spec.yaw_rad,
                },
                _ => {
                    return Err(self.invalid(
                        &field,
                        format!(
                            "body '{}' needs exactly one of `at`, `on` and `inside`",
                            spec.name
                        ),
                    ));
                }
            };
            let body = Body {
                name: spec.name.clone(),
                shape: spec.shape,
                colour: spec.colour,
                category: spec.category.clone(),
                mass_kg: spec.mass_kg,
                aliases: spec.aliases.clone(),
                apriltag: spec.apriltag,
                fixed: spec.fixed,
            };
            if !(spec.mass_kg.is_finite() && spec.mass_kg > 0.0) {
                return Err(self.invalid(
                    &format!("{field}.mass_kg"),
                    format!("body '{}' needs a positive mass", spec.name),
                ));
            }
            world.add_body(body, placement).map_err(|e| {
                let sub = match e {
                    WorldError::UnknownReference { .. } => {
                        if spec.on.is_some() {
                            ".on"
                        } else {
                            ".inside"
                        }
                    }
                    WorldError::InvalidShape(_) => ".shape",
                    _ => "",
                };
                self.invalid(&format!("{field}{sub}"), e.to_string())
            })?;
        }
        let scene_graph = match &self.scene_graph {
            Some(text) => {
                let graph = SceneGraph::from_json_str(text)
                    .map_err(|e| self.invalid("scene_graph", e.to_string()))?;
                check_graph_against_world(&graph, &world)
                    .map_err(|m| self.invalid("scene_graph", m))?;
                graph
            }
            None => generate_scene_graph(&world, &config.bodies)
                .map_err(|m| self.invalid("bodies", m))?,
        };
        for name in config.goal.bodies() {
            if world.body(name).is_none() {
                return Err(self.invalid(
                    "goal",
                    format!("the goal names '{name}', which is not a body of the scenario"),
                ));
            }
        }
        let goal = goal::expand_for_all(&config.goal, &world);
        Ok(Trial {
            scenario: self.id.clone(),
            configuration: config.name.clone(),
            seed: 0,
            world,
            scene_graph,
            initial_graph: self.initial_graph,
            requests: config.requests.clone(),
            goal,
            tools: self.tools.clone(),
            vantage_points: self.vantage_points.clone(),
            reference_plan: config.reference_plan.clone(),
            reference_answers: config.reference_answers.clone(),
        })
    }

    /// Checks everything: every configuration lays out (nominally and for a few seeds) without
    /// overlaps, the scene graph agrees with the world, the goal names only bodies and `for_all`
    /// categories that exist.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        if self.configurations.iter().any(|c| c.requests.is_empty()) {
            return Err(self.invalid("requests", "give at least one request".to_string()));
        }
        for (k, config) in self.configurations.iter().enumerate() {
            let trial = self.nominal(k)?;
            check_categories(&config.goal, &trial.world).map_err(|m| self.invalid("goal", m))?;
            for seed in 1..4 {
                self.trial(k, seed)?;
            }
        }
        Ok(())
    }
}

/// The most bodies a scenario may have: layout is quadratic in the count (each body lands on
/// the highest of those under it), and a tabletop scene of pick-and-place has a few dozen.
pub const MAX_BODIES: usize = 256;
/// The most configurations a scenario may have: each is a copy of the bodies with its own
/// placements and is laid out several times by [`Scenario::validate`]; the paper's scenarios
/// have at most three.
pub const MAX_CONFIGURATIONS: usize = 64;
/// The most vantage points a scenario may list (a scan visits every one).
pub const MAX_VANTAGE_POINTS: usize = 64;
/// The horizontal reach of the UR10e from its base axis (rated 1300 mm): a body placed farther
/// from the base than this could never be picked.
pub const REACH_M: f64 = 1.3;
/// The largest table side, metres (the reach bounds a useful table well below it).
const MAX_TABLE_SIDE_M: f64 = 2.0 * REACH_M;
/// The largest extent of one body along any axis, metres.
const MAX_BODY_SIZE_M: f64 = 2.0;
/// The heaviest body, kilograms (fixed furniture included; the gripper lifts 6 kg).
const MAX_MASS_KG: f64 = 1000.0;
/// The largest per-trial jitter, metres.
const MAX_JITTER_M: f64 = 0.25;
/// The largest printed AprilTag side, metres.
const MAX_TAG_SIZE_M: f64 = 0.5;

/// Checks every number of the file where it enters: finite, and in the range it can mean
/// anything in (on the table, in reach, positive sizes and masses, tag ids of tag36h11).
/// Returns the field and what is wrong.
fn check_numbers(file: &ScenarioFile) -> Result<(), (String, String)> {
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    let t = &file.table;
    if !(t.height_m.is_finite() && t.height_m.abs() <= REACH_M) {
        return Err((
            "table.height_m".into(),
            format!(
                "{} is not a table height: give a finite height within ±{REACH_M} m of the robot's base",
                t.height_m
            ),
        ));
    }
    if !finite(&t.centre_xy) || t.centre_xy[0].hypot(t.centre_xy[1]) > REACH_M {
        return Err((
            "table.centre_xy".into(),
            format!(
                "{:?} is not a table centre: give finite coordinates within {REACH_M} m of the robot's base",
                t.centre_xy
            ),
        ));
    }
    if !t
        .size_m
        .iter()
        .all(|&v| v.is_finite() && v > 0.0 && v <= MAX_TABLE_SIDE_M)
    {
        return Err((
            "table.size_m".into(),
            format!(
                "{:?} is not a table size: give two positive sides of at most {MAX_TABLE_SIDE_M} m",
                t.size_m
            ),
        ));
    }
    if file.bodies.len() > MAX_BODIES {
        return Err((
            "bodies".into(),
            format!(
                "{} bodies; a scenario has at most {MAX_BODIES}",
                file.bodies.len()
            ),
        ));
    }
    if file.configurations.len() > MAX_CONFIGURATIONS {
        return Err((
            "configurations".into(),
            format!(
                "{} configurations; a scenario has at most {MAX_CONFIGURATIONS}",
                file.configurations.len()
            ),
        ));
    }
    if let Some((k, c)) = file
        .configurations
        .iter()
        .enumerate()
        .find(|(_, c)| c.placements.len() > MAX_BODIES)
    {
        return Err((
            format!("configurations[{k}].placements"),
            format!(
                "{} placements; a configuration places each of at most {MAX_BODIES} bodies once",
                c.placements.len()
            ),
        ));
    }
    if file.vantage_points.len() > MAX_VANTAGE_POINTS {
        return Err((
            "vantage_points".into(),
            format!(
                "{} vantage points; a scenario has at most {MAX_VANTAGE_POINTS}",
                file.vantage_points.len()
            ),
        ));
    }
    let on_table = |xy: [f64; 2]| {
        (xy[0] - t.centre_xy[0]).abs() <= t.size_m[0] / 2.0
            && (xy[1] - t.centre_xy[1]).abs() <= t.size_m[1] / 2.0
    };
    let check_at = |field: &str, name: &str, at: Option<[f64; 2]>| match at {
        Some(xy) if !finite(&xy) => Err((
            format!("{field}.at"),
            format!("body '{name}': {xy:?} is not a position; give finite coordinates"),
        )),
        Some(xy) if !on_table(xy) => Err((
            format!("{field}.at"),
            format!(
                "body '{name}' at {xy:?} is off the table (centre {:?}, size {:?}); put it on the table",
                t.centre_xy, t.size_m
            ),
        )),
        Some(xy) if xy[0].hypot(xy[1]) > REACH_M => Err((
            format!("{field}.at"),
            format!(
                "body '{name}' at {xy:?} is {:.2} m from the robot's base, beyond its reach of {REACH_M} m",
                xy[0].hypot(xy[1])
            ),
        )),
        _ => Ok(()),
    };
    let check_offset = |field: &str, name: &str, offset: [f64; 2]| {
        if finite(&offset) && offset.iter().all(|v| v.abs() <= MAX_TABLE_SIDE_M) {
            Ok(())
        } else {
            Err((
                format!("{field}.offset_xy"),
                format!(
                    "body '{name}': {offset:?} is not an offset; give finite values of at most {MAX_TABLE_SIDE_M} m"
                ),
            ))
        }
    };
    for (k, b) in file.bodies.iter().enumerate() {
        let field = format!("bodies[{k}]");
        let name = &b.name;
        let size = b.shape.footprint_half_m();
        let extent = b.shape.height_m().max(2.0 * size[0]).max(2.0 * size[1]);
        if b.shape.check().is_err() || extent > MAX_BODY_SIZE_M {
            return Err((
                format!("{field}.shape"),
                format!(
                    "body '{name}': every size must be positive, finite and at most {MAX_BODY_SIZE_M} m (walls thinner than the body)"
                ),
            ));
        }
        if !(b.mass_kg.is_finite() && b.mass_kg > 0.0 && b.mass_kg <= MAX_MASS_KG) {
            return Err((
                format!("{field}.mass_kg"),
                format!(
                    "body '{name}': {} is not a mass; give a positive mass of at most {MAX_MASS_KG} kg",
                    b.mass_kg
                ),
            ));
        }
        check_at(&field, name, b.at)?;
        check_offset(&field, name, b.offset_xy)?;
        if !b.yaw_rad.is_finite() {
            return Err((
                format!("{field}.yaw_rad"),
                format!(
                    "body '{name}': {} is not an angle; give a finite yaw",
                    b.yaw_rad
                ),
            ));
        }
        if !(b.jitter_m.is_finite() && (0.0..=MAX_JITTER_M).contains(&b.jitter_m)) {
            return Err((
                format!("{field}.jitter_m"),
                format!(
                    "body '{name}': {} is not a jitter; give a value from 0 to {MAX_JITTER_M} m",
                    b.jitter_m
                ),
            ));
        }
        if let Some(tag) = b.apriltag {
            if usize::from(tag.id) >= crate::tag36h11::CODE_COUNT {
                return Err((
                    format!("{field}.apriltag.id"),
                    format!(
                        "body '{name}': tag36h11 has ids 0 to {}, not {}",
                        crate::tag36h11::CODE_COUNT - 1,
                        tag.id
                    ),
                ));
            }
            if !(tag.size_m.is_finite() && tag.size_m > 0.0 && tag.size_m <= MAX_TAG_SIZE_M) {
                return Err((
                    format!("{field}.apriltag.size_m"),
                    format!(
                        "body '{name}': {} is not a tag size; give a positive size of at most {MAX_TAG_SIZE_M} m",
                        tag.size_m
                    ),
                ));
            }
        }
    }
    for (k, c) in file.configurations.iter().enumerate() {
        for (p_index, p) in c.placements.iter().enumerate() {
            let field = format!("configurations[{k}].placements[{p_index}]");
            check_at(&field, &p.body, p.at)?;
            check_offset(&field, &p.body, p.offset_xy)?;
        }
    }
    for (k, v) in file.vantage_points.iter().enumerate() {
        if !finite(&v.camera_position) || !finite(&v.look_at) {
            return Err((
                format!("vantage_points[{k}]"),
                format!(
                    "vantage point '{}' needs finite `camera_position` and `look_at`",
                    v.name
                ),
            ));
        }
    }
    Ok(())
}

/// Orders bodies so every body comes after the body it stands on or in (a configuration may put
/// a body on one defined later in the file).
fn placement_order(mut bodies: Vec<BodySpec>) -> Vec<BodySpec> {
    // How many bodies of each name are still to be placed, and the names placed: each check is
    // a lookup, so ordering is quadratic in the count, not cubic.
    let mut left: HashMap<String, usize> = HashMap::new();
    for body in &bodies {
        *left.entry(body.name.clone()).or_default() += 1;
    }
    let mut placed: HashSet<String> = HashSet::new();
    let mut out: Vec<BodySpec> = Vec::with_capacity(bodies.len());
    while !bodies.is_empty() {
        let ready = bodies.iter().position(|b| {
            let under = b.on.as_ref().or(b.inside.as_ref());
            under.is_none_or(|u| placed.contains(u) || left.get(u).is_none_or(|n| *n == 0))
        });
        match ready {
            Some(i) => {
                let body = bodies.remove(i);
                if let Some(n) = left.get_mut(&body.name) {
                    *n -= 1;
                }
                placed.insert(body.name.clone());
                out.push(body);
            }
            // A cycle: keep the file's order and let placement report the missing reference.
            None => out.append(&mut bodies),
        }
    }
    out
}

/// The default vantage points over a table: a top view and three oblique views.
pub fn default_vantage_points(table: &Table) -> Vec<VantagePoint> {
    let [cx, cy] = table.centre_xy;
    let z = table.height_m;
    let view = |name: &str, p: [f64; 3]| VantagePoint {
        name: name.to_string(),
        camera_position: p,
        look_at: [cx, cy, z],
    };
    vec![
        view("top", [cx, cy, z + 0.9]),
        view("left", [cx - 0.4, cy + 0.1, z + 0.55]),
        view("right", [cx + 0.4, cy + 0.1, z + 0.55]),
        view("front", [cx, cy + 0.35, z + 0.6]),
    ]
}

/// The scene-graph parent of a body in the world: its container, the body it stands on, or the table.
fn world_parent(world: &World, name: &str) -> String {
    match world.support(name) {
        Some(Support::Table) | None => TABLE.to_string(),
        Some(Support::Body(b) | Support::Container(b)) => b.clone(),
    }
}

/// The initial scene graph in the paper's format, generated from the world and the bodies' node
/// attributes: `workspace` holds `table`, which holds what stands on it.
pub fn generate_scene_graph(world: &World, bodies: &[BodySpec]) -> Result<SceneGraph, String> {
    let mut workspace = Node::new(ROOT);
    workspace.affordance = vec!["None".to_string()];
    workspace.contains = vec![TABLE.to_string()];
    workspace.position_in_cartesian_space = "irrelevant".to_string();
    workspace.things_to_know = "None".to_string();
    let mut table = Node::new(TABLE);
    table.affordance = vec!["fixed in space".to_string()];
    table.position_in_cartesian_space = "irrelevant: the table is the whole reachable workspace and has no single coordinate. To put something on the table, get a specific free point on it first.".to_string();
    table.things_to_know = "None".to_string();
    let mut nodes = Vec::new();
    for spec in bodies {
        let mut node = Node::new(spec.name.clone());
        node.affordance = spec.node.affordance.clone();
        node.things_to_know = spec.node.things_to_know.clone();
        node.position_in_cartesian_space = spec.node.position_in_cartesian_space.clone();
        if spec.node.coordinates_known {
            let c = world
                .centroid(&spec.name)
                .ok_or_else(|| format!("body '{}' is missing from the world", spec.name))?;
            node.coordinates = Some([round_mm(c.x), round_mm(c.y), round_mm(c.z)]);
        }
        node.contains = bodies
            .iter()
            .filter(|b| world_parent(world, &b.name) == spec.name)
            .map(|b| b.name.clone())
            .collect();
        nodes.push(node);
    }
    table.contains = bodies
        .iter()
        .filter(|b| world_parent(world, &b.name) == TABLE)
        .map(|b| b.name.clone())
        .collect();
    SceneGraph::from_nodes([workspace, table].into_iter().chain(nodes)).map_err(|e| e.to_string())
}

fn round_mm(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

/// Checks that a given scene graph agrees with the world: every body has a node, every node but
/// `workspace` and `table` is a body, and each body's parent is where it rests (its container
/// when it is inside one, else its support or something under it).
pub fn check_graph_against_world(graph: &SceneGraph, world: &World) -> Result<(), String> {
    for body in world.bodies() {
        if !graph.contains_node(&body.name) {
            return Err(format!(
                "body '{}' has no node in the scene graph",
                body.name
            ));
        }
    }
    for name in graph.names() {
        if name != ROOT && name != TABLE && world.body(name).is_none() {
            return Err(format!("node '{name}' is not a body of the world"));
        }
    }
    for body in world.bodies() {
        let name = body.name.as_str();
        let parent = graph.parent(name).unwrap_or(ROOT);
        // What the body rests on, down to the table.
        let mut chain = Vec::new();
        let mut current = name.to_string();
        while chain.len() <= world.bodies().len() {
            let under = world_parent(world, &current);
            chain.push(under.clone());
            if under == TABLE {
                break;
            }
            current = under;
        }
        let in_chain = chain.iter().any(|c| c == parent);
        let container_ok = match world.inside(name) {
            Some(c) => parent == c || graph.is_inside(parent, c),
            None => true,
        };
        if !in_chain || !container_ok {
            let truth = match world.inside(name) {
                Some(c) => format!("inside '{c}'"),
                None => format!("on '{}'", chain.first().map_or(TABLE, String::as_str)),
            };
            return Err(format!(
                "the scene graph puts body '{name}' in '{parent}', but in the world it is {truth}"
            ));
        }
    }
    Ok(())
}

fn check_categories(predicate: &Predicate, world: &World) -> Result<(), String> {
    match predicate {
        Predicate::ForAll {
            category,
            predicate,
        } => {
            if !world.bodies().iter().any(|b| &b.category == category) {
                return Err(format!(
                    "for_all names category '{category}', which no body has"
                ));
            }
            check_categories(predicate, world)
        }
        Predicate::Not { predicate } => check_categories(predicate, world),
        Predicate::All { predicates } => predicates
            .iter()
            .try_for_each(|p| check_categories(p, world)),
        _ => Ok(()),
    }
}
