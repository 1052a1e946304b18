//! The kinds of request and the goal each makes, read by code, with the questions each needs.
//!
//! In order of precedence: a Tower of Hanoi; a stack or tower of blocks (on a named or central
//! base, or any order); the odd one out moved somewhere; a lone member of a group moved near
//! the others; sorting things into containers (closing those with lids); else each clause's
//! relation between the things it mentions (between, in, on, near, out of, close, open), where
//! what is moved may be a description ("the ingredients for pancakes") decided per object.

use graspgraph_scene_graph::{DEFAULT_CONTAINER, Node, SceneGraph};
use graspgraph_types::Predicate;

use super::ask::{Question, QuestionAnswerer};
use super::read::{
    Mention, Word, contains_run, is_edible, is_movable, is_said_inedible, lid_of, mentions,
    name_stems, note_stems, spoken, stem, words,
};
use super::{Answered, GoalError, Source};
use crate::rules::{is_container, is_lid};

/// Coarse categories a thing may be sorted into, each with a few well-known members for the
/// base model's few-shot lines.
const CATEGORIES: [(&str, &[&str]); 8] = [
    ("fruit", &["banana", "grape"]),
    ("vegetable", &["carrot", "broccoli"]),
    ("food", &["bread", "cheese"]),
    ("tool", &["hammer", "pliers"]),
    ("toy", &["teddy bear", "toy car"]),
    ("clothing", &["sock", "scarf"]),
    ("stationery", &["pencil", "eraser"]),
    ("kitchenware", &["frying pan", "ladle"]),
];
/// The categories of edible things.
const FOOD_CATEGORIES: [&str; 3] = ["fruit", "vegetable", "food"];
/// Words of a container's name or notes saying it holds food.
const FOOD_WORDS: [&str; 10] = [
    "food",
    "fruit",
    "vegetable",
    "ingredient",
    "snack",
    "kitchen",
    "pantry",
    "grocery",
    "lunch",
    "produce",
];
/// Words of a container's name that say nothing of what it is for.
const GENERIC_CONTAINER_WORDS: [&str; 22] = [
    "box",
    "bin",
    "container",
    "basket",
    "bowl",
    "tray",
    "crate",
    "case",
    "small",
    "large",
    "big",
    "little",
    "item",
    "thing",
    "object",
    "left",
    "right",
    "open",
    "storage",
    "red",
    "blue",
    "green",
];
/// Words of sizes, for ranking containers.
const LARGER: [&str; 5] = ["large", "larger", "largest", "big", "bigger"];
const SMALLER: [&str; 5] = ["small", "smaller", "smallest", "little", "tiny"];
/// Verbs that start a new clause after "and".
const VERBS: [&str; 14] = [
    "put", "move", "place", "set", "bring", "take", "transfer", "carry", "drop", "stack", "close",
    "open", "lay", "get",
];
/// Words a disc of a tower is named by.
const DISC_WORDS: [&str; 3] = ["disc", "disk", "ring"];
/// Words for a tower as a whole.
const TOWER_WORDS: [&str; 4] = ["tower", "stack", "pile", "puzzle"];
/// Words naming the centre of the table.
const CENTRE_WORDS: [&str; 4] = ["center", "centre", "middle", "central"];

pub(crate) struct Reader<'a> {
    request: String,
    graph: &'a SceneGraph,
    words: Vec<Word>,
    /// Word index at which each sentence after the first starts.
    sentence_starts: Vec<usize>,
    mentions: Vec<Mention>,
    answerer: &'a mut dyn QuestionAnswerer,
    answers: Vec<Answered>,
}

impl<'a> Reader<'a> {
    pub(crate) fn new(
        request: &str,
        graph: &'a SceneGraph,
        answerer: &'a mut dyn QuestionAnswerer,
    ) -> Self {
        let words = words(request);
        let mentions = mentions(&words, graph);
        let sentence_starts = sentence_starts(request);
        Self {
            request: request.trim().to_owned(),
            graph,
            words,
            sentence_starts,
            mentions,
            answerer,
            answers: Vec::new(),
        }
    }

    pub(crate) fn into_answers(self) -> Vec<Answered> {
        self.answers
    }

    pub(crate) fn goal(&mut self) -> Result<Predicate, GoalError> {
        if self.has_prefix(&["hanoi"]) || self.is_tower_transfer() {
            return self.hanoi();
        }
        if self.is_stacking() {
            return self.stack();
        }
        if self.is_outlier() {
            return self.outlier();
        }
        if self.isolation_word().is_some() {
            return self.lone_member();
        }
        if self.is_sorting() {
            return self.sort();
        }
        self.clauses()
    }

    // ---- reading helpers ----

    fn node(&self, name: &str) -> Option<&'a Node> {
        self.graph.node(name)
    }

    fn has_prefix(&self, prefixes: &[&str]) -> bool {
        self.words
            .iter()
            .any(|w| prefixes.iter().any(|p| w.text.starts_with(p)))
    }

    fn position_of(&self, stems: &[&str]) -> Option<usize> {
        self.words
            .iter()
            .position(|w| stems.contains(&w.stem.as_str()))
    }

    fn has_phrase(&self, phrase: &str) -> bool {
        let run: Vec<String> = words(phrase).into_iter().map(|w| w.stem).collect();
        let all: Vec<String> = self.words.iter().map(|w| w.stem.clone()).collect();
        contains_run(&all, &run)
    }

    fn missing(&self, missing: impl Into<String>) -> GoalError {
        GoalError::Missing {
            request: self.request.clone(),
            missing: missing.into(),
        }
    }

    /// The movable objects of the graph, in document order.
    fn movable_objects(&self) -> Vec<&'a str> {
        self.graph
            .object_names()
            .filter(|name| self.node(name).is_some_and(is_movable))
            .collect()
    }

    fn containers(&self) -> Vec<&'a str> {
        self.graph
            .object_names()
            .filter(|name| {
                self.node(name)
                    .is_some_and(|n| is_container(n) && !is_lid(n))
            })
            .collect()
    }

    /// The one node a specific mention names, or an ambiguity error.
    fn single(mention: &Mention) -> Result<String, GoalError> {
        match mention.nodes.as_slice() {
            [only] => Ok(only.clone()),
            candidates => Err(GoalError::Ambiguous {
                phrase: mention.text.clone(),
                candidates: candidates.to_vec(),
            }),
        }
    }

    /// Specific or class mentions of containers after word index `from`.
    fn container_after(&self, from: usize) -> Option<&Mention> {
        self.mentions.iter().find(|m| {
            m.start >= from
                && m.nodes
                    .iter()
                    .all(|n| self.node(n).is_some_and(|n| is_container(n) && !is_lid(n)))
        })
    }

    // ---- questions ----

    /// Asks `question`, checks the answer is an option and records it.
    fn ask(&mut self, question: Question) -> Result<String, GoalError> {
        let answer = self
            .answerer
            .answer(&question)
            .map_err(|source| GoalError::Unanswered {
                topic: question.topic.clone(),
                source,
            })?;
        if !question.options.contains(&answer) {
            return Err(GoalError::OutsideOptions {
                answerer: self.answerer.name(),
                question: question.text.clone(),
                answer,
                options: question.options.clone(),
            });
        }
        self.answers.push(Answered {
            question,
            answer: answer.clone(),
            source: Source::Model(self.answerer.name()),
        });
        Ok(answer)
    }

    fn record(&mut self, question: Question, answer: &str, source: Source) {
        self.answers.push(Answered {
            question,
            answer: answer.to_owned(),
            source,
        });
    }

    /// The category of `object` among `CATEGORIES`, the graph's notes first, the choice
    /// narrowed by what the graph says of its edibility.
    fn category(&mut self, object: &str) -> Result<String, GoalError> {
        let node = self.node(object);
        let notes = node.map(note_stems).unwrap_or_default();
        let edible = node.is_some_and(is_edible);
        let inedible = node.is_some_and(is_said_inedible);
        let options: Vec<String> = CATEGORIES
            .iter()
            .map(|(c, _)| (*c).to_owned())
            .filter(|c| {
                let food = FOOD_CATEGORIES.contains(&c.as_str());
                (!edible || food) && (!inedible || !food)
            })
            .collect();
        let question = kind_question(object, options.clone());
        let stated: Vec<&String> = options.iter().filter(|o| notes.contains(o)).collect();
        if let [only] = stated.as_slice() {
            let answer = (*only).clone();
            self.record(question, &answer, Source::Graph);
            return Ok(answer);
        }
        self.ask(question)
    }

    /// Whether `object` is one of `what` (a plural description such as "fruits" or
    /// "ingredients for fried rice"): the graph's notes and edibility first, else the model.
    fn is_member(&mut self, object: &str, what: &str) -> Result<bool, GoalError> {
        let node = self.node(object);
        let what_stems: Vec<String> = words(what).into_iter().map(|w| w.stem).collect();
        let about_food = what_stems.iter().any(|w| {
            FOOD_WORDS.contains(&w.as_str())
                || FOOD_CATEGORIES.contains(&w.as_str())
                || ["edible", "dish", "meal", "cook", "eat", "recipe"].contains(&w.as_str())
        });
        let question = member_question(object, what);
        if about_food
            && node.is_some_and(|n| {
                is_said_inedible(n)
                    || !n
                        .affordance
                        .iter()
                        .any(|a| a.eq_ignore_ascii_case("edible"))
            })
            && self.graph_marks_edibility()
        {
            self.record(question, "no", Source::Graph);
            return Ok(false);
        }
        // The notes name the category itself ("a vegetable", "a citrus fruit").
        let category = what_stems.last().cloned().unwrap_or_default();
        let notes = node.map(note_stems).unwrap_or_default();
        if what_stems.len() == 1 && CATEGORIES.iter().any(|(c, _)| *c == category) {
            if notes.contains(&category) {
                self.record(question, "yes", Source::Graph);
                return Ok(true);
            }
            let other_stated = CATEGORIES
                .iter()
                .any(|(c, _)| *c != category && notes.iter().any(|n| n == c));
            if other_stated {
                self.record(question, "no", Source::Graph);
                return Ok(false);
            }
        }
        if what_stems.len() == 1 && CATEGORIES.iter().any(|(c, _)| *c == category) {
            // A category of our own: the choice among all kinds discriminates better than yes/no.
            return Ok(self.category(object)? == category);
        }
        Ok(self.ask(question)? == "yes")
    }

    /// Whether the graph marks edibility at all (some node is `edible`), so that a node
    /// without the affordance is not food.
    fn graph_marks_edibility(&self) -> bool {
        self.graph.nodes().any(|n| {
            n.affordance
                .iter()
                .any(|a| a.trim().eq_ignore_ascii_case("edible"))
        })
    }

    /// Which of `candidates` stands in the centre of the table (or of the candidates):
    /// from coordinates when all have them, else a visual question.
    fn central(&mut self, candidates: &[String]) -> Result<String, GoalError> {
        let question = Question {
            topic: "in the centre".into(),
            subject: String::new(),
            text: format!(
                "Which of these stands in the centre: {}?",
                candidates
                    .iter()
                    .map(|c| spoken(c))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            options: candidates.to_vec(),
            examples: Vec::new(),
            prompt_line: String::new(),
            neutral_line: String::new(),
            visual: true,
        };
        if let Some(points) = self.coordinates(candidates) {
            let n = points.len() as f64;
            let centre = points
                .iter()
                .fold([0.0, 0.0], |acc, p| [acc[0] + p[0] / n, acc[1] + p[1] / n]);
            let best = nearest(&points, centre);
            let answer = candidates[best].clone();
            self.record(question, &answer, Source::Geometry);
            return Ok(answer);
        }
        self.ask(question)
    }

    /// Which of `members` lies apart from the others: from coordinates (the one whose nearest
    /// other member is farthest), else a visual question.
    fn lone(&mut self, members: &[String], group: &str) -> Result<String, GoalError> {
        let question = Question {
            topic: format!("lying apart from the other {group}"),
            subject: String::new(),
            text: format!(
                "Which of these lies apart from the others: {}?",
                members
                    .iter()
                    .map(|c| spoken(c))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            options: members.to_vec(),
            examples: Vec::new(),
            prompt_line: String::new(),
            neutral_line: String::new(),
            visual: true,
        };
        if let Some(points) = self.coordinates(members) {
            let isolation = |i: usize| {
                points
                    .iter()
                    .enumerate()
                    .filter(|(j, _)| *j != i)
                    .map(|(_, p)| distance(*p, points[i]))
                    .fold(f64::INFINITY, f64::min)
            };
            let best = (0..points.len())
                .max_by(|a, b| isolation(*a).total_cmp(&isolation(*b)))
                .unwrap_or(0);
            let answer = members[best].clone();
            self.record(question, &answer, Source::Geometry);
            return Ok(answer);
        }
        self.ask(question)
    }

    fn coordinates(&self, names: &[String]) -> Option<Vec<[f64; 2]>> {
        names
            .iter()
            .map(|n| {
                self.node(n)
                    .and_then(|n| n.coordinates)
                    .map(|c| [c[0], c[1]])
            })
            .collect()
    }

    // ---- families ----

    /// The graph's discs: movable nodes named disc, disk or ring.
    fn discs(&self) -> Vec<String> {
        self.graph
            .object_names()
            .filter(|name| {
                let head = name_stems(name);
                DISC_WORDS.iter().any(|d| head.iter().any(|w| w == d))
                    && self.node(name).is_some_and(is_movable)
            })
            .map(str::to_owned)
            .collect()
    }

    /// A request to move a tower of discs from one support to another without naming the
    /// puzzle ("transfer the stack of discs from base 1 onto base 3"): the graph stacks a disc
    /// on a disc, the request speaks of the discs or their stack, and it names where from.
    fn is_tower_transfer(&self) -> bool {
        let discs = self.discs();
        let stacked = discs.iter().any(|d| {
            self.graph
                .parent(d)
                .is_some_and(|p| discs.iter().any(|o| o == p))
        });
        // "the discs", "the stack", "the tower": not one disc of it.
        let speaks_of_tower = self.words.iter().any(|w| {
            TOWER_WORDS.contains(&w.stem.as_str())
                || (DISC_WORDS.contains(&w.stem.as_str()) && w.is_plural())
        });
        let from_a_support = self.mentions.iter().any(|m| {
            m.start > 0
                && self.words[m.start - 1].text == "from"
                && !m.nodes.iter().any(|n| discs.contains(n))
        });
        stacked && speaks_of_tower && from_a_support
    }

    /// Whether the request asks for the puzzle's rule: it names the puzzle, or says that a
    /// larger disc may not go on a smaller one.
    fn states_size_rule(&self) -> bool {
        self.has_prefix(&["hanoi"])
            || self.has_phrase("rules")
            || (self.words.iter().any(|w| LARGER.contains(&w.text.as_str()))
                && self
                    .words
                    .iter()
                    .any(|w| SMALLER.contains(&w.text.as_str())))
    }

    fn hanoi(&mut self) -> Result<Predicate, GoalError> {
        let mut discs = self.discs();
        if discs.is_empty() {
            return Err(
                self.missing("the scene graph has no discs (nodes named disc, disk or ring)")
            );
        }
        // The target: the last mention of a non-disc just after a "to" / "onto" word.
        let target = self
            .mentions
            .iter()
            .rev()
            .find(|m| {
                let before = &self.words[m.start.saturating_sub(2)..m.start];
                !m.nodes.iter().any(|n| discs.contains(n))
                    && before
                        .iter()
                        .any(|w| ["to", "onto", "on", "into"].contains(&w.text.as_str()))
            })
            .ok_or_else(|| self.missing("where the tower should end up (\"to base 3\")"))?;
        let target = Self::single(target)?;
        discs.sort_by(|a, b| {
            disc_size(self.node(a))
                .total_cmp(&disc_size(self.node(b)))
                .then(a.cmp(b))
        });
        let mut predicates = Vec::new();
        let mut support = target;
        for disc in discs.iter().rev() {
            predicates.push(Predicate::On {
                object: disc.clone(),
                support: support.clone(),
            });
            support = disc.clone();
        }
        if self.states_size_rule() {
            predicates.push(Predicate::HanoiRule { discs });
        }
        Ok(Predicate::All { predicates })
    }

    fn is_stacking(&self) -> bool {
        let stack_word = self.has_prefix(&["stack", "tower", "tall", "pile"])
            || self.has_phrase("on top of one another")
            || self.has_phrase("on top of another")
            || self.has_phrase("on top of each other");
        // "stack the red block on the blue block" is one relation, not a tower.
        let specific = self.mentions.iter().filter(|m| !m.plural).count();
        let class = self.mentions.iter().any(|m| m.plural)
            || self.has_prefix(&["all", "every", "other", "these", "tall"]);
        stack_word && (class || specific == 0)
    }

    fn stack(&mut self) -> Result<Predicate, GoalError> {
        let mut members: Vec<String> = self
            .mentions
            .iter()
            .filter(|m| m.plural)
            .flat_map(|m| m.nodes.clone())
            .filter(|n| self.node(n).is_some_and(is_movable))
            .collect();
        if members.is_empty() {
            let movable = self.movable_objects();
            let stackable: Vec<&str> = movable
                .iter()
                .copied()
                .filter(|n| {
                    self.node(n).is_some_and(|n| {
                        n.affordance
                            .iter()
                            .any(|a| a.eq_ignore_ascii_case("stackable"))
                    })
                })
                .collect();
            members = if stackable.is_empty() {
                movable
            } else {
                stackable
            }
            .into_iter()
            .map(str::to_owned)
            .collect();
        }
        // A named base: a specific mention (not of the class) among the members.
        let named: Vec<&Mention> = self.mentions.iter().filter(|m| !m.plural).collect();
        let base = match named.as_slice() {
            [] if CENTRE_WORDS
                .iter()
                .any(|w| self.position_of(&[w]).is_some()) =>
            {
                Some(self.central(&members)?)
            }
            [] => None,
            [one] => Some(Self::single(one)?),
            many => Some(Self::single(many[many.len() - 1])?),
        };
        if let Some(base) = &base
            && !members.contains(base)
        {
            members.push(base.clone());
        }
        if members.len() < 2 {
            return Err(self.missing("at least two things to stack"));
        }
        let predicates = match base {
            Some(base) => std::iter::once(Predicate::OnTable {
                object: base.clone(),
            })
            .chain(
                members
                    .iter()
                    .filter(|m| **m != base)
                    .map(|m| Predicate::Not {
                        predicate: Box::new(Predicate::OnTable { object: m.clone() }),
                    }),
            )
            .collect(),
            // One stack in any order: no two of them both on the table.
            None => members
                .iter()
                .enumerate()
                .flat_map(|(i, a)| {
                    members[i + 1..].iter().map(move |b| Predicate::Not {
                        predicate: Box::new(Predicate::All {
                            predicates: vec![
                                Predicate::OnTable { object: a.clone() },
                                Predicate::OnTable { object: b.clone() },
                            ],
                        }),
                    })
                })
                .collect(),
        };
        Ok(Predicate::All { predicates })
    }

    fn is_outlier(&self) -> bool {
        let not_belong = self.words.windows(3).any(|w| {
            w.iter()
                .any(|x| ["not", "doesnt", "dont", "nt"].contains(&x.text.as_str()))
                && w.iter()
                    .any(|x| x.stem.starts_with("belong") || x.stem == "fit" || x.stem == "match")
        });
        not_belong
            || self.has_prefix(&["odd", "mismatch", "outlier", "misfit", "intruder"])
            || self.has_phrase("out of place")
            || self.has_phrase("stands out")
            || self.has_phrase("different from the others")
    }

    fn outlier(&mut self) -> Result<Predicate, GoalError> {
        let destination = self
            .container_after(0)
            .ok_or_else(|| self.missing("where the odd one out should go (a container)"))?;
        let destination = Self::single(destination)?;
        let candidates: Vec<String> = self
            .movable_objects()
            .into_iter()
            .filter(|o| !self.graph.is_inside(o, &destination))
            .map(str::to_owned)
            .collect();
        if candidates.len() < 3 {
            return Err(self.missing("at least three things to find the odd one out among"));
        }
        // The graph's edibility splits one off from the rest.
        let edible: Vec<bool> = candidates
            .iter()
            .map(|c| self.node(c).is_some_and(is_edible))
            .collect();
        let odd = match single_out(&edible) {
            Some(index) if self.graph_marks_edibility() => {
                let answer = if edible[index] {
                    "edible"
                } else {
                    "not edible"
                };
                for (candidate, is_edible) in candidates.iter().zip(&edible) {
                    let question = edibility_question(candidate);
                    self.record(
                        question,
                        if *is_edible { "edible" } else { "not edible" },
                        Source::Graph,
                    );
                }
                let _ = answer;
                candidates[index].clone()
            }
            _ => {
                let mut kinds = Vec::new();
                for candidate in &candidates {
                    kinds.push(self.category(candidate)?);
                }
                let coarse: Vec<bool> = kinds
                    .iter()
                    .map(|k| FOOD_CATEGORIES.contains(&k.as_str()))
                    .collect();
                match single_out(&coarse).or_else(|| single_out_by(&kinds)) {
                    Some(index) => candidates[index].clone(),
                    None => {
                        return Err(self.missing(format!(
                            "no single odd one out: the kinds are {}",
                            candidates
                                .iter()
                                .zip(&kinds)
                                .map(|(c, k)| format!("{} {k}", spoken(c)))
                                .collect::<Vec<_>>()
                                .join(", ")
                        )));
                    }
                }
            }
        };
        let mut predicates = vec![Predicate::Inside {
            object: odd.clone(),
            container: destination.clone(),
        }];
        predicates.extend(
            candidates
                .iter()
                .filter(|c| **c != odd)
                .map(|c| Predicate::Not {
                    predicate: Box::new(Predicate::Inside {
                        object: c.clone(),
                        container: destination.clone(),
                    }),
                }),
        );
        Ok(Predicate::All { predicates })
    }

    /// The index of a word saying something lies apart from its group ("away" only as "away
    /// from": "tidy the items away" puts things away, it singles nothing out).
    fn isolation_word(&self) -> Option<usize> {
        let single = [
            "isolated",
            "lone",
            "lonely",
            "alone",
            "apart",
            "itself",
            "stray",
            "separated",
        ];
        self.words
            .iter()
            .position(|w| single.contains(&w.text.as_str()))
            .or_else(|| {
                self.words.windows(2).position(|w| {
                    (w[0].text == "its" && w[1].text == "own")
                        || (w[0].text == "away" && w[1].text == "from")
                })
            })
    }

    fn lone_member(&mut self) -> Result<Predicate, GoalError> {
        let at = self.isolation_word().unwrap_or(0);
        // The group: the category word nearest the isolation word.
        let group = self
            .words
            .iter()
            .enumerate()
            .filter(|(_, w)| CATEGORIES.iter().any(|(c, _)| *c == w.stem))
            .min_by_key(|(i, _)| i.abs_diff(at))
            .map(|(_, w)| w.stem.clone())
            .ok_or_else(|| self.missing("which kind of thing lies apart (\"the lone fruit\")"))?;
        let plural = format!("{group}s");
        let mut members = Vec::new();
        for object in self.movable_objects() {
            if self.is_member(object, &plural)? {
                members.push(object.to_owned());
            }
        }
        if members.len() < 2 {
            return Err(self.missing(format!(
                "a group of {plural}: found {}",
                if members.is_empty() {
                    "none".to_owned()
                } else {
                    members.join(", ")
                }
            )));
        }
        let lone = self.lone(&members, &plural)?;
        let others: Vec<&String> = members.iter().filter(|m| **m != lone).collect();
        // Near every other member: within the group's own spread, when it is known.
        let others_owned: Vec<String> = others.iter().map(|s| (*s).clone()).collect();
        let within_m = self.coordinates(&others_owned).map(|points| {
            let n = points.len() as f64;
            let centre = points
                .iter()
                .fold([0.0, 0.0], |acc, p| [acc[0] + p[0] / n, acc[1] + p[1] / n]);
            let spread = points
                .iter()
                .map(|p| distance(*p, centre))
                .fold(0.0, f64::max);
            ((spread + 0.1) * 100.0).round() / 100.0
        });
        Ok(Predicate::All {
            predicates: others
                .into_iter()
                .map(|target| Predicate::Near {
                    object: lone.clone(),
                    target: target.clone(),
                    within_m,
                })
                .collect(),
        })
    }

    fn is_sorting(&self) -> bool {
        self.has_prefix(&[
            "sort",
            "organi",
            "organis",
            "tidy",
            "tidi",
            "arrang",
            "declutter",
            "clean",
        ]) || self.has_phrase("where it belongs")
            || self.has_phrase("where they belong")
            || self.has_phrase("put away")
            || self.has_phrase("similar things together")
            || self.has_phrase("in order")
    }

    fn sort(&mut self) -> Result<Predicate, GoalError> {
        let containers: Vec<String> = self.containers().into_iter().map(str::to_owned).collect();
        if containers.is_empty() {
            return Err(self.missing("a container to sort things into"));
        }
        let objects: Vec<String> = self
            .movable_objects()
            .into_iter()
            .map(str::to_owned)
            .collect();
        if objects.is_empty() {
            return Err(self.missing("anything to sort (no pickable object)"));
        }
        let purposes: Vec<Vec<String>> = containers.iter().map(|c| self.purpose(c)).collect();
        let mut predicates = Vec::new();
        if purposes.iter().all(|p| !p.is_empty()) {
            for object in &objects {
                let container = self.belongs_in(object, &containers, &purposes)?;
                predicates.push(Predicate::Inside {
                    object: object.clone(),
                    container,
                });
            }
        } else {
            predicates.extend(self.sort_by_kind(&objects, &containers)?);
        }
        for container in &containers {
            if lid_of(self.graph, container).is_some() {
                predicates.push(Predicate::Closed {
                    container: container.clone(),
                });
            }
        }
        Ok(Predicate::All { predicates })
    }

    /// What a container's name and notes say it is for (`toolbox` → tool; `food_items_box`
    /// → food), without generic words.
    fn purpose(&self, container: &str) -> Vec<String> {
        let mut out = Vec::new();
        for word in name_stems(container) {
            let word = ["box", "bin", "basket"]
                .iter()
                .find_map(|h| {
                    word.strip_suffix(h)
                        .filter(|w| w.len() >= 3)
                        .map(str::to_owned)
                })
                .unwrap_or(word);
            if !GENERIC_CONTAINER_WORDS.contains(&word.as_str())
                && word.len() > 1
                && word.parse::<f64>().is_err()
            {
                out.push(stem(&word));
            }
        }
        out
    }

    /// Which container `object` belongs in: the graph's word when the object's notes or
    /// edibility match one container's purpose, else the model among the fitting ones.
    fn belongs_in(
        &mut self,
        object: &str,
        containers: &[String],
        purposes: &[Vec<String>],
    ) -> Result<String, GoalError> {
        let node = self.node(object);
        let notes = node.map(note_stems).unwrap_or_default();
        let food = |p: &Vec<String>| p.iter().any(|w| FOOD_WORDS.contains(&w.as_str()));
        let edible = node.is_some_and(is_edible);
        let inedible =
            node.is_some_and(is_said_inedible) || (self.graph_marks_edibility() && !edible);
        let stated: Vec<usize> = (0..containers.len())
            .filter(|i| purposes[*i].iter().any(|w| notes.contains(w)))
            .collect();
        let fitting: Vec<usize> = (0..containers.len())
            .filter(|i| (!edible || food(&purposes[*i])) && (!inedible || !food(&purposes[*i])))
            .collect();
        let spoken_containers: Vec<String> = containers.iter().map(|c| spoken(c)).collect();
        let question = |options: Vec<String>| Question {
            topic: "belongs in".into(),
            subject: object.to_owned(),
            text: format!("Where does the {} belong?", spoken(object)),
            options,
            examples: vec![
                "Places: sewing box, fruit bowl, shoe rack.".into(),
                "needle goes in the sewing box".into(),
                "banana goes in the fruit bowl".into(),
                "boot goes in the shoe rack".into(),
                format!("Places: {}.", spoken_containers.join(", ")),
            ],
            prompt_line: format!("{} goes in the", spoken(object)),
            neutral_line: "N/A goes in the".into(),
            visual: false,
        };
        let from_graph = match (stated.as_slice(), fitting.as_slice()) {
            ([only], _) => Some(*only),
            (_, [only]) => Some(*only),
            _ => None,
        };
        if let Some(index) = from_graph {
            let q = question(spoken_containers.clone());
            self.record(q, &spoken_containers[index], Source::Graph);
            return Ok(containers[index].clone());
        }
        let choices: Vec<usize> = if fitting.is_empty() {
            (0..containers.len()).collect()
        } else {
            fitting
        };
        let options: Vec<String> = choices
            .iter()
            .map(|i| spoken_containers[*i].clone())
            .collect();
        let answer = self.ask(question(options.clone()))?;
        let index = options.iter().position(|o| *o == answer).unwrap_or(0);
        Ok(containers[choices[index]].clone())
    }

    /// Sorting into containers that say nothing of their purpose: each object's kind, the
    /// kinds by how many things they have, the containers by size (the biggest group into the
    /// biggest container).
    fn sort_by_kind(
        &mut self,
        objects: &[String],
        containers: &[String],
    ) -> Result<Vec<Predicate>, GoalError> {
        let mut groups: Vec<(String, Vec<String>)> = Vec::new();
        for object in objects {
            let kind = self.category(object)?;
            match groups.iter_mut().find(|(k, _)| *k == kind) {
                Some((_, members)) => members.push(object.clone()),
                None => groups.push((kind, vec![object.clone()])),
            }
        }
        if groups.len() > containers.len() {
            return Err(self.missing(format!(
                "room for {} kinds of thing ({}) in {} containers",
                groups.len(),
                groups
                    .iter()
                    .map(|(k, _)| k.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
                containers.len()
            )));
        }
        let size = |c: &String| {
            let node = self.node(c);
            let stems: Vec<String> = name_stems(c)
                .into_iter()
                .chain(
                    node.map(|n| {
                        words(&n.things_to_know)
                            .into_iter()
                            .map(|w| w.text)
                            .collect::<Vec<_>>()
                    })
                    .unwrap_or_default(),
                )
                .collect();
            let larger = stems
                .iter()
                .filter(|w| LARGER.contains(&w.as_str()))
                .count() as i64;
            let smaller = stems
                .iter()
                .filter(|w| SMALLER.contains(&w.as_str()))
                .count() as i64;
            larger - smaller
        };
        let mut ranked: Vec<&String> = containers.iter().collect();
        ranked.sort_by_key(|c| std::cmp::Reverse(size(c)));
        groups.sort_by_key(|(_, members)| std::cmp::Reverse(members.len()));
        if groups.len() > 1 {
            let sizes: Vec<i64> = ranked.iter().take(groups.len()).map(|c| size(c)).collect();
            let counts: Vec<usize> = groups.iter().map(|(_, m)| m.len()).collect();
            let tied_sizes = sizes.windows(2).any(|w| w[0] == w[1]);
            let tied_counts = counts.windows(2).any(|w| w[0] == w[1]);
            if tied_sizes || tied_counts {
                return Err(self.missing(format!(
                    "which container takes which kind ({}): the containers do not differ in size, or the kinds in number",
                    groups.iter().map(|(k, _)| k.as_str()).collect::<Vec<_>>().join(", ")
                )));
            }
        }
        Ok(groups
            .iter()
            .zip(ranked)
            .flat_map(|((_, members), container)| {
                members.iter().map(move |m| Predicate::Inside {
                    object: m.clone(),
                    container: container.clone(),
                })
            })
            .collect())
    }

    /// Each clause's relation between the things it mentions.
    fn clauses(&mut self) -> Result<Predicate, GoalError> {
        let spans = self.clause_spans();
        // A sentence with no verb of moving is context ("I want to cook fried noodles."),
        // where another sentence has one.
        let has_verb = |(from, to): &(usize, usize)| {
            self.words[*from..*to]
                .iter()
                .any(|w| VERBS.contains(&w.text.as_str()))
        };
        let instructed = spans.iter().any(has_verb);
        let spans: Vec<(usize, usize)> = spans
            .iter()
            .filter(|span| !instructed || has_verb(span))
            .copied()
            .collect();
        let mut predicates = Vec::new();
        // Read once for the whole request, not once per `from` of each clause.
        let removing = self.has_prefix(&["remov", "take"]);
        for (from, to) in spans {
            predicates.extend(self.clause(from, to, removing)?);
        }
        match predicates.len() {
            0 => Err(self
                .missing("what to move and where (no relation such as in, on, between or near)")),
            1 => Ok(predicates.remove(0)),
            _ => Ok(Predicate::All { predicates }),
        }
    }

    /// Word spans of the clauses: split at sentence ends, at "then" and at "and" before a verb.
    fn clause_spans(&self) -> Vec<(usize, usize)> {
        let mut spans = Vec::new();
        let mut start = 0;
        for (i, w) in self.words.iter().enumerate() {
            if self.sentence_starts.contains(&i) && i > start {
                spans.push((start, i));
                start = i;
            }
            let next_is_verb = self
                .words
                .get(i + 1)
                .is_some_and(|n| VERBS.contains(&n.text.as_str()));
            if w.text == "then" || (w.text == "and" && next_is_verb) {
                if i > start {
                    spans.push((start, i));
                }
                start = i + 1;
            }
        }
        if start < self.words.len() {
            spans.push((start, self.words.len()));
        }
        spans
    }

    fn clause(
        &mut self,
        from: usize,
        to: usize,
        removing: bool,
    ) -> Result<Vec<Predicate>, GoalError> {
        // Mentions come in order and do not overlap: a clause's mentions are one run of them,
        // found by a binary search, and the one a word may lie in is the next not yet passed
        // (a long request is read in linear time, not words × mentions).
        let first = self.mentions.partition_point(|m| m.start < from);
        let clause: Vec<Mention> = self.mentions[first..]
            .iter()
            .take_while(|m| m.end <= to)
            .cloned()
            .collect();
        let text = |i: usize| self.words.get(i).map_or("", |w| w.text.as_str());
        // The relation word: the first one after the first word, "between" first.
        let mut relation = None;
        let mut next = 0;
        for i in from..to {
            while clause.get(next).is_some_and(|m| m.end <= i) {
                next += 1;
            }
            let inside_mention = clause.get(next).is_some_and(|m| m.start <= i);
            if inside_mention {
                continue;
            }
            let kind = match text(i) {
                "between" => Some(Relation::Between),
                "into" | "inside" | "in" => Some(Relation::Inside),
                "onto" | "on" | "upon" | "atop" => Some(Relation::On),
                "near" | "beside" | "alongside" | "nearby" | "by" => Some(Relation::Near),
                "next" if text(i + 1) == "to" => Some(Relation::Near),
                "close" if text(i + 1) == "to" => Some(Relation::Near),
                "out" if text(i + 1) == "of" => Some(Relation::OutOf),
                "from" if removing => Some(Relation::OutOf),
                "to" => Some(Relation::To),
                _ => None,
            };
            if let Some(kind) = kind {
                if kind == Relation::Between || relation.is_none() {
                    relation = Some((i, kind));
                }
                if kind == Relation::Between {
                    break;
                }
            }
        }
        let verb = text(from);
        if relation.is_none() && (verb == "close" || verb == "open") {
            let mut out = Vec::new();
            for mention in &clause {
                for container in &mention.nodes {
                    let closed = Predicate::Closed {
                        container: container.clone(),
                    };
                    out.push(if verb == "close" {
                        closed
                    } else {
                        Predicate::Not {
                            predicate: Box::new(closed),
                        }
                    });
                }
            }
            if out.is_empty() {
                return Err(self.missing(format!("which container to {verb}")));
            }
            return Ok(out);
        }
        let Some((at, kind)) = relation else {
            return Ok(Vec::new());
        };
        // Where a thing comes from is no thing to move ("the disc from base 1 onto base 3").
        let origin = |m: &Mention| {
            let mut i = m.start;
            while i > from && ["the", "a", "an", "my", "your"].contains(&text(i - 1)) {
                i -= 1;
            }
            i > from && text(i - 1) == "from"
        };
        let before: Vec<&Mention> = clause
            .iter()
            .filter(|m| m.end <= at && !(kind != Relation::OutOf && origin(m)))
            .collect();
        let after: Vec<&Mention> = clause.iter().filter(|m| m.start > at).collect();
        let objects = if before.is_empty() {
            self.selected(from, at)?
        } else {
            let mut objects = Vec::new();
            for mention in &before {
                if mention.plural {
                    objects.extend(mention.nodes.iter().cloned());
                } else {
                    objects.push(Self::single(mention)?);
                }
            }
            objects
        };
        let Some(first_target) = after.first() else {
            return Err(
                self.missing("where to put it (the request names no node after the relation word)")
            );
        };
        let target = Self::single(first_target)?;
        let mut out = Vec::new();
        let moved: Vec<String> = objects.iter().filter(|o| **o != target).cloned().collect();
        let selected_by_description = before.is_empty();
        for object in &moved {
            let predicate = match kind {
                Relation::Between => {
                    let [_, second, ..] = after.as_slice() else {
                        return Err(self.missing("the two things to put it between"));
                    };
                    Predicate::Between {
                        object: object.clone(),
                        a: target.clone(),
                        b: Self::single(second)?,
                    }
                }
                Relation::Inside => Predicate::Inside {
                    object: object.clone(),
                    container: target.clone(),
                },
                Relation::On | Relation::To => self.onto(object, &target),
                Relation::Near => Predicate::Near {
                    object: object.clone(),
                    target: target.clone(),
                    within_m: None,
                },
                Relation::OutOf => Predicate::Not {
                    predicate: Box::new(Predicate::Inside {
                        object: object.clone(),
                        container: target.clone(),
                    }),
                },
            };
            out.push(predicate);
        }
        if selected_by_description && kind == Relation::Inside {
            // What the description leaves out stays out.
            let left: Vec<String> = self
                .movable_objects()
                .into_iter()
                .filter(|o| !objects.iter().any(|m| m == o))
                .map(str::to_owned)
                .collect();
            out.extend(left.into_iter().map(|o| Predicate::Not {
                predicate: Box::new(Predicate::Inside {
                    object: o,
                    container: target.clone(),
                }),
            }));
        }
        Ok(out)
    }

    /// "onto"/"to" a target: the table, a container (a lid closes it), or a support.
    fn onto(&self, object: &str, target: &str) -> Predicate {
        let target_node = self.node(target);
        let object_is_lid = self.node(object).is_some_and(is_lid);
        if target == DEFAULT_CONTAINER {
            Predicate::OnTable {
                object: object.to_owned(),
            }
        } else if target_node.is_some_and(is_container) {
            if object_is_lid && lid_of(self.graph, target) == Some(object) {
                Predicate::Closed {
                    container: target.to_owned(),
                }
            } else {
                Predicate::Inside {
                    object: object.to_owned(),
                    container: target.to_owned(),
                }
            }
        } else {
            Predicate::On {
                object: object.to_owned(),
                support: target.to_owned(),
            }
        }
    }

    /// The objects a description between the verb and the relation word selects ("the
    /// available ingredients for fried noodles"), asked per object. A singular noun that is no
    /// node is an unknown object instead.
    fn selected(&mut self, from: usize, at: usize) -> Result<Vec<String>, GoalError> {
        let filler = [
            "the",
            "a",
            "an",
            "all",
            "any",
            "every",
            "each",
            "some",
            "available",
            "of",
            "my",
            "your",
            "that",
            "which",
            "are",
            "is",
            "there",
            // A phrasal verb's particle ("put the toys away into ...", "pick the fruit up").
            "away",
            "back",
            "up",
            "down",
            "now",
        ];
        let phrase: Vec<Word> = self.words[from..at]
            .iter()
            .skip_while(|w| VERBS.contains(&w.text.as_str()) || w.text == "please")
            .filter(|w| !filler.contains(&w.text.as_str()))
            .cloned()
            .collect();
        let Some(head) = phrase
            .iter()
            .find(|w| w.is_plural() || ["everything", "stuff"].contains(&w.text.as_str()))
            .or(phrase.first())
        else {
            return Err(self.missing("what to move"));
        };
        if !head.is_plural() && !["everything", "stuff"].contains(&head.text.as_str()) {
            return Err(GoalError::UnknownObject {
                phrase: phrase
                    .iter()
                    .map(|w| w.text.as_str())
                    .collect::<Vec<_>>()
                    .join(" "),
                closest: self
                    .graph
                    .closest_names(&head.text, 2)
                    .into_iter()
                    .map(str::to_owned)
                    .collect(),
            });
        }
        let what = phrase
            .iter()
            .map(|w| w.text.as_str())
            .collect::<Vec<_>>()
            .join(" ");
        let generic = ["thing", "item", "object", "everything", "stuff"];
        let mut out = Vec::new();
        for object in self.movable_objects() {
            if phrase.len() == 1 && generic.contains(&head.stem.as_str())
                || self.is_member(object, &what)?
            {
                out.push(object.to_owned());
            }
        }
        if out.is_empty() {
            return Err(self.missing(format!("anything that is one of the {what}")));
        }
        Ok(out)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Relation {
    Between,
    Inside,
    On,
    To,
    Near,
    OutOf,
}

fn distance(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

fn nearest(points: &[[f64; 2]], to: [f64; 2]) -> usize {
    (0..points.len())
        .min_by(|a, b| distance(points[*a], to).total_cmp(&distance(points[*b], to)))
        .unwrap_or(0)
}

/// The index of the one item that differs when all others agree.
fn single_out(flags: &[bool]) -> Option<usize> {
    let trues = flags.iter().filter(|f| **f).count();
    match (trues, flags.len() - trues) {
        (1, rest) if rest >= 2 => flags.iter().position(|f| *f),
        (rest, 1) if rest >= 2 => flags.iter().position(|f| !*f),
        _ => None,
    }
}

/// The index of the one kind that differs when all others share one kind.
fn single_out_by(kinds: &[String]) -> Option<usize> {
    let first = kinds.first()?;
    let flags: Vec<bool> = kinds.iter().map(|k| k == first).collect();
    let others_agree = |odd: usize| {
        let mut rest = kinds
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != odd)
            .map(|(_, k)| k);
        rest.next().is_some_and(|k0| rest.all(|k| k == k0))
    };
    single_out(&flags).filter(|i| others_agree(*i))
}

/// The word index at which each sentence after the first starts: after a full stop, question
/// mark, exclamation mark or semicolon followed by a space (so "0.5 m" stays one sentence).
pub(crate) fn sentence_starts(request: &str) -> Vec<usize> {
    let mut starts = Vec::new();
    let mut words_before = 0;
    let mut cut = 0;
    let mut chars = request.char_indices().peekable();
    while let Some((i, c)) = chars.next() {
        let ends = matches!(c, '.' | '!' | '?' | ';')
            && chars.peek().is_some_and(|(_, next)| next.is_whitespace());
        if ends {
            // A cut falls between words: the words of the pieces add up to the whole's.
            words_before += words(&request[cut..=i]).len();
            cut = i + 1;
            starts.push(words_before);
        }
    }
    starts
}

/// "What kind of thing is the X?" among `options` (a subset of the coarse categories), with
/// few-shot lines naming well-known members of every category, one of each in turn.
pub fn kind_question(object: &str, options: Vec<String>) -> Question {
    Question {
        topic: "kind".into(),
        subject: object.to_owned(),
        text: format!("What kind of thing is the {}?", spoken(object)),
        options,
        // Round robin over the categories: a base model leans to the answer of the last lines,
        // so no category may hold them all.
        examples: (0..2)
            .flat_map(|round| {
                CATEGORIES.iter().filter_map(move |(c, members)| {
                    members.get(round).map(|m| format!("{m} is a kind of {c}"))
                })
            })
            .collect(),
        prompt_line: format!("{} is a kind of", spoken(object)),
        neutral_line: "N/A is a kind of".into(),
        visual: false,
    }
}

/// The coarse categories a thing may be sorted into.
pub fn kinds() -> Vec<String> {
    CATEGORIES.iter().map(|(c, _)| (*c).to_owned()).collect()
}

/// "Is the X one of the `what`?" (yes / no), `what` a plural description such as "fruits" or
/// "ingredients for fried rice".
pub fn member_question(object: &str, what: &str) -> Question {
    Question {
        topic: format!("{what}?"),
        subject: object.to_owned(),
        text: format!("Is the {} one of the {what}?", spoken(object)),
        options: vec!["yes".into(), "no".into()],
        examples: vec![
            "fruits: banana? yes".into(),
            "fruits: carrot? no".into(),
            "tools: pliers? yes".into(),
            "tools: sock? no".into(),
            "ingredients for pancakes: flour? yes".into(),
            "ingredients for pancakes: hammer? no".into(),
            "vegetables: broccoli? yes".into(),
            "vegetables: grape? no".into(),
        ],
        prompt_line: format!("{what}: {}?", spoken(object)),
        neutral_line: format!("{what}: N/A?"),
        visual: false,
    }
}

fn edibility_question(object: &str) -> Question {
    Question {
        topic: "edible?".into(),
        subject: object.to_owned(),
        text: format!("Is the {} edible?", spoken(object)),
        options: vec!["edible".into(), "not edible".into()],
        examples: Vec::new(),
        prompt_line: String::new(),
        neutral_line: String::new(),
        visual: false,
    }
}

/// A disc's size for ordering, smallest first: a measure in its notes ("13 cm across"), else
/// a size word (smallest, middle, largest), else the number in its name.
fn disc_size(node: Option<&Node>) -> f64 {
    let Some(node) = node else { return 0.0 };
    let notes = words(&node.things_to_know);
    for pair in notes.windows(2) {
        if let Ok(value) = pair[0].text.parse::<f64>() {
            match pair[1].text.as_str() {
                "cm" => return value * 10.0,
                "mm" => return value,
                _ => {}
            }
        }
    }
    let texts: Vec<&str> = notes.iter().map(|w| w.text.as_str()).collect();
    if texts
        .iter()
        .any(|w| ["smallest", "small", "little", "tiny"].contains(w))
    {
        return -3.0;
    }
    if texts
        .iter()
        .any(|w| ["middle", "medium"].contains(w) || w.starts_with("middle"))
    {
        return -2.0;
    }
    if texts
        .iter()
        .any(|w| ["largest", "large", "biggest", "big"].contains(w))
    {
        return -1.0;
    }
    words(&node.name)
        .iter()
        .find_map(|w| w.text.parse::<f64>().ok())
        .map_or(0.0, |n| n - 1000.0)
}
