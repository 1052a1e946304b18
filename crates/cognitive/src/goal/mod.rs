//! Goals from requests: a user's request translated into a goal [`Predicate`] over the scene
//! graph's node names, for a symbolic planner to plan to.
//!
//! The translation reads what the request states by code first ([`read`]: node mentions by
//! name and by words of the name, in order of mention; relation words; the graph's own
//! knowledge: affordances, notes, containers, lids, what is inside what). Only where the goal
//! needs knowledge the graph does not state does it ask small questions with enumerated answers
//! ([`Question`]; which objects are fruit, where a thing belongs, whether something is an
//! ingredient), one per object, answered by a [`QuestionAnswerer`]: a base model comparing the
//! options' calibrated likelihoods ([`LikelihoodAnswerer`]), a chat endpoint under a JSON schema
//! ([`ChatAnswerer`]), or a VLM for visual questions. Where the graph's notes state the answer,
//! the graph's word is taken and the model is not asked.
//!
//! The goal is then checked ([`validate`]): names exist, roles fit, satisfiable at face value.
//! A request that cannot be formed into a goal ends in a [`GoalError`] naming what was missing;
//! nothing is guessed. [`GoalTranslation::plain`] is the goal and each answer it rests on in
//! plain words, for the user to confirm.
//!
//! ```
//! use graspgraph_cognitive::goal::{translate, Question, QuestionAnswerer, AnswerError};
//! use graspgraph_scene_graph::SceneGraph;
//! use graspgraph_types::Predicate;
//!
//! let graph = SceneGraph::from_json_str(r#"{
//!   "workspace": {"affordance": ["None"], "contains": ["table"], "position_in_cartesian_space": "irrelevant", "things_to_know": "None", "coordinates": []},
//!   "table": {"affordance": ["fixed in space"], "contains": ["mug", "spoon", "fork"], "position_in_cartesian_space": "irrelevant", "things_to_know": "None", "coordinates": []},
//!   "mug": {"affordance": ["pickable"], "contains": [], "position_in_cartesian_space": "centroid_can_be_obtained", "things_to_know": "A white mug.", "coordinates": []},
//!   "spoon": {"affordance": ["pickable"], "contains": [], "position_in_cartesian_space": "centroid_can_be_obtained", "things_to_know": "A steel spoon.", "coordinates": []},
//!   "fork": {"affordance": ["pickable"], "contains": [], "position_in_cartesian_space": "centroid_can_be_obtained", "things_to_know": "A steel fork.", "coordinates": []}
//! }"#).expect("a valid graph");
//!
//! /// Nothing here needs a model: the request says everything.
//! struct NoModel;
//! impl QuestionAnswerer for NoModel {
//!     fn answer(&mut self, question: &Question) -> Result<String, AnswerError> {
//!         unreachable!("no question for {}", question.text)
//!     }
//!     fn name(&self) -> String { "no model".into() }
//! }
//!
//! let translation = translate("Set the mug down between the spoon and the fork", &graph, &mut NoModel)?;
//! assert_eq!(translation.goal, Predicate::Between { object: "mug".into(), a: "spoon".into(), b: "fork".into() });
//! assert_eq!(translation.plain, "mug between spoon and fork");
//! # Ok::<(), graspgraph_cognitive::goal::GoalError>(())
//! ```

mod ask;
mod families;
mod plain;
pub mod read;
mod validate;

use graspgraph_scene_graph::SceneGraph;
use graspgraph_types::Predicate;

pub use ask::{AnswerError, ChatAnswerer, LikelihoodAnswerer, Question, QuestionAnswerer};
pub use families::{kind_question, kinds, member_question};
pub use plain::{describe, describe_answers};
pub use validate::{GoalInvalid, validate};

/// Where an answer came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Source {
    /// The scene graph states it (a node's notes or affordances).
    Graph,
    /// A model or VLM answered; its name.
    Model(String),
    /// Worked out from the nodes' coordinates.
    Geometry,
}

/// One answer the goal rests on.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Answered {
    /// The question.
    pub question: Question,
    /// The option taken.
    pub answer: String,
    /// Who answered.
    pub source: Source,
}

/// A request translated into a goal.
#[derive(Debug, Clone, PartialEq)]
pub struct GoalTranslation {
    /// The goal over the scene graph's node names (no `for_all`: categories are resolved).
    pub goal: Predicate,
    /// The answers it rests on, in the order they were found.
    pub answers: Vec<Answered>,
    /// The goal, then each group of answers, in plain words (one line each).
    pub plain: String,
}

impl std::fmt::Display for GoalTranslation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.plain)
    }
}

/// Why a request could not be made into a goal; nothing should move.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum GoalError {
    /// The request names something the scene graph does not have.
    #[error("the request mentions \"{phrase}\", but the scene graph has no such node{}", or_closest(.closest))]
    UnknownObject {
        /// The words of the request.
        phrase: String,
        /// The closest node names.
        closest: Vec<String>,
    },
    /// A mention fits several nodes and nothing in the request tells them apart.
    #[error("\"{phrase}\" could be any of {}: say which", .candidates.join(", "))]
    Ambiguous {
        /// The words of the request.
        phrase: String,
        /// The nodes it may mean.
        candidates: Vec<String>,
    },
    /// A part the goal needs is not in the request (what to move, where to).
    #[error("cannot form a goal from \"{request}\": {missing}")]
    Missing {
        /// The request.
        request: String,
        /// What is missing, in words.
        missing: String,
    },
    /// A question the goal rests on got no answer.
    #[error("cannot form the goal without knowing {topic}: {source}")]
    Unanswered {
        /// What the question was about.
        topic: String,
        /// Why there is no answer.
        #[source]
        source: AnswerError,
    },
    /// The answerer returned something that is not one of the options.
    #[error("{answerer} answered {answer:?} to \"{question}\", which is none of {options:?}")]
    OutsideOptions {
        /// Who answered.
        answerer: String,
        /// The question.
        question: String,
        /// The answer.
        answer: String,
        /// The options.
        options: Vec<String>,
    },
    /// The goal formed is not valid over the graph.
    #[error("the goal read from the request is not valid: {0}")]
    Invalid(#[from] GoalInvalid),
}

fn or_closest(closest: &[String]) -> String {
    if closest.is_empty() {
        String::new()
    } else {
        format!(" (closest: {})", closest.join(", "))
    }
}

/// Translates `request` into a goal over `graph`'s node names, asking `answerer` where the
/// graph does not state what the goal needs.
///
/// # Errors
/// [`GoalError`] naming what was missing, ambiguous or unanswered, or why the goal is invalid.
pub fn translate(
    request: &str,
    graph: &SceneGraph,
    answerer: &mut dyn QuestionAnswerer,
) -> Result<GoalTranslation, GoalError> {
    let mut reader = families::Reader::new(request, graph, answerer);
    let goal = reader.goal()?;
    validate(&goal, graph)?;
    let answers = reader.into_answers();
    let mut lines = vec![describe(&goal)];
    lines.extend(describe_answers(&answers));
    Ok(GoalTranslation {
        plain: lines.join("\n"),
        goal,
        answers,
    })
}

#[cfg(test)]
mod tests;
