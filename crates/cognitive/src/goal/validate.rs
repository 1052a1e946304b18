//! Checks a goal against the scene graph before anyone plans for it: every name is a node, each
//! role is taken by the right kind of node, and the goal is satisfiable at face value.

use std::collections::{BTreeMap, HashMap};

use graspgraph_scene_graph::{DEFAULT_CONTAINER, SceneGraph};
use graspgraph_types::Predicate;

use super::read::{is_movable, lid_of};
use crate::rules::{is_container, is_pickable};

/// What is wrong with a goal, written for the user (and for a model asked to repair it).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum GoalInvalid {
    /// A name is no node of the scene graph.
    #[error("the goal names {name:?}, which is not in the scene graph{}", suggestion(.closest))]
    UnknownNode {
        /// The name.
        name: String,
        /// The closest node names.
        closest: Vec<String>,
    },
    /// A node plays a role it cannot play.
    #[error("{name} cannot be {role} in `{predicate}`: {why}")]
    WrongKind {
        /// The node.
        name: String,
        /// The role (`the container`, `moved`).
        role: String,
        /// The predicate, as plain words.
        predicate: String,
        /// Why not.
        why: String,
    },
    /// Two parts of the goal cannot both hold.
    #[error("the goal cannot hold: {first} and {second} contradict each other")]
    Contradiction {
        /// One part, as plain words.
        first: String,
        /// The other part, as plain words.
        second: String,
    },
    /// `on` relations form a cycle.
    #[error("the goal cannot hold: {cycle} stand on each other in a cycle")]
    Cycle {
        /// The nodes of the cycle, in words.
        cycle: String,
    },
    /// The goal has no part at all.
    #[error("the goal is empty")]
    Empty,
}

fn suggestion(closest: &[String]) -> String {
    if closest.is_empty() {
        String::new()
    } else {
        format!(" (did you mean {}?)", closest.join(" or "))
    }
}

/// Checks `goal` over `graph`; the first problem found is returned.
///
/// # Errors
/// [`GoalInvalid`] naming the node, the role or the contradicting parts.
pub fn validate(goal: &Predicate, graph: &SceneGraph) -> Result<(), GoalInvalid> {
    for name in goal.bodies() {
        if !graph.contains_node(name) {
            return Err(GoalInvalid::UnknownNode {
                name: name.to_owned(),
                closest: graph
                    .closest_names(name, 2)
                    .into_iter()
                    .map(str::to_owned)
                    .collect(),
            });
        }
    }
    let mut literals = Vec::new();
    flatten(goal, true, &mut literals);
    if literals.is_empty() {
        return Err(GoalInvalid::Empty);
    }
    for (predicate, _) in &literals {
        check_kinds(predicate, graph)?;
    }
    check_consistency(&literals, graph)
}

/// The goal's conjuncts with their sign (`Not` of a conjunct is a negative literal).
fn flatten<'p>(goal: &'p Predicate, positive: bool, out: &mut Vec<(&'p Predicate, bool)>) {
    match goal {
        Predicate::All { predicates } if positive => {
            predicates.iter().for_each(|p| flatten(p, true, out));
        }
        Predicate::Not { predicate } if !matches!(**predicate, Predicate::All { .. }) => {
            flatten(predicate, !positive, out);
        }
        Predicate::ForAll { predicate, .. } => flatten(predicate, positive, out),
        other => out.push((other, positive)),
    }
}

fn check_kinds(predicate: &Predicate, graph: &SceneGraph) -> Result<(), GoalInvalid> {
    let wrong = |name: &str, role: &str, why: &str| GoalInvalid::WrongKind {
        name: name.to_owned(),
        role: role.to_owned(),
        predicate: super::plain::describe(predicate),
        why: why.to_owned(),
    };
    let movable = |name: &str| -> Result<(), GoalInvalid> {
        if name == "_" {
            return Ok(());
        }
        match graph.node(name) {
            Some(node) if is_movable(node) => Ok(()),
            Some(node) if is_pickable(node) && !is_container(node) => Ok(()),
            Some(_) => Err(wrong(
                name,
                "moved",
                "the scene graph does not list it as pickable (or it is a container or fixed)",
            )),
            None => Ok(()),
        }
    };
    let distinct = |names: &[&String]| -> Result<(), GoalInvalid> {
        for (index, name) in names.iter().enumerate() {
            if names[..index].contains(name) && name.as_str() != "_" {
                return Err(wrong(
                    name,
                    "named twice",
                    "a relation needs different nodes",
                ));
            }
        }
        Ok(())
    };
    match predicate {
        Predicate::Inside { object, container } => {
            distinct(&[object, container])?;
            movable(object)?;
            if !graph.node(container).is_some_and(is_container) {
                return Err(wrong(container, "the container", "it is not a container"));
            }
        }
        Predicate::On { object, support } => {
            distinct(&[object, support])?;
            movable(object)?;
            if support == DEFAULT_CONTAINER {
                return Err(wrong(
                    support,
                    "the support of `on`",
                    "use on_table for the table",
                ));
            }
        }
        Predicate::OnTable { object } => movable(object)?,
        Predicate::Between { object, a, b } => {
            distinct(&[object, a, b])?;
            movable(object)?;
        }
        Predicate::Near {
            object,
            target,
            within_m,
        } => {
            distinct(&[object, target])?;
            movable(object)?;
            if within_m.is_some_and(|d| d.is_nan() || d <= 0.0) {
                return Err(wrong(object, "near", "the distance must be positive"));
            }
        }
        Predicate::Closed { container } => {
            if !graph.node(container).is_some_and(is_container) {
                return Err(wrong(container, "closed", "it is not a container"));
            }
            if lid_of(graph, container).is_none() {
                return Err(wrong(
                    container,
                    "closed",
                    "the scene graph has no lid for it",
                ));
            }
        }
        Predicate::HanoiRule { discs } => {
            for disc in discs {
                movable(disc)?;
            }
        }
        Predicate::Not { .. } | Predicate::All { .. } | Predicate::ForAll { .. } => {}
    }
    Ok(())
}

fn check_consistency(
    literals: &[(&Predicate, bool)],
    graph: &SceneGraph,
) -> Result<(), GoalInvalid> {
    let contradiction = |a: &Predicate, b: &Predicate, b_positive: bool| {
        let second = if b_positive {
            super::plain::describe(b)
        } else {
            format!("not {}", super::plain::describe(b))
        };
        GoalInvalid::Contradiction {
            first: super::plain::describe(a),
            second,
        }
    };
    // A literal and its negation: each literal looked up among the earlier ones by its written
    // form (a goal of many literals is checked in linear time). Literals that compare equal
    // write the same: a NaN distance, the one value that would not, was refused above.
    let mut earlier: HashMap<String, [Option<&Predicate>; 2]> = HashMap::new();
    for (a, positive) in literals {
        let seen = earlier.entry(format!("{a:?}")).or_default();
        if let Some(b) = seen[usize::from(!*positive)] {
            return Err(contradiction(b, a, *positive));
        }
        seen[usize::from(*positive)].get_or_insert(a);
    }
    // Where each object must rest: one container (or nested containers), one support.
    let mut inside: BTreeMap<&str, &Predicate> = BTreeMap::new();
    let mut resting: BTreeMap<&str, (&str, &Predicate)> = BTreeMap::new();
    for (predicate, _) in literals.iter().filter(|(_, positive)| *positive) {
        match predicate {
            Predicate::Inside { object, container } => {
                if let Some(earlier) = inside.get(object.as_str()) {
                    let Predicate::Inside {
                        container: other, ..
                    } = earlier
                    else {
                        continue;
                    };
                    let nested =
                        graph.is_inside(container, other) || graph.is_inside(other, container);
                    if other != container && !nested {
                        return Err(contradiction(earlier, predicate, true));
                    }
                }
                inside.insert(object, predicate);
            }
            Predicate::On { object, support } => {
                if let Some((other, earlier)) = resting.get(object.as_str())
                    && *other != support.as_str()
                {
                    return Err(contradiction(earlier, predicate, true));
                }
                resting.insert(object, (support, predicate));
            }
            Predicate::OnTable { object } => {
                if let Some((other, earlier)) = resting.get(object.as_str())
                    && *other != DEFAULT_CONTAINER
                {
                    return Err(contradiction(earlier, predicate, true));
                }
                resting.insert(object, (DEFAULT_CONTAINER, predicate));
            }
            _ => {}
        }
    }
    // Resting directly on the table is not being inside a container.
    for (object, (support, on)) in &resting {
        if *support == DEFAULT_CONTAINER
            && let Some(within) = inside.get(object)
        {
            return Err(contradiction(on, within, true));
        }
    }
    // A cycle of `on`, reported from its first object in name order.
    if let Some(start) = first_on_cycle(&resting) {
        let mut cycle = vec![super::read::spoken(start)];
        let mut at = start;
        while let Some((support, _)) = resting.get(at)
            && *support != start
        {
            cycle.push(super::read::spoken(support));
            at = support;
        }
        return Err(GoalInvalid::Cycle {
            cycle: cycle.join(", "),
        });
    }
    Ok(())
}

/// The first object in name order that stands on a cycle of supports, if any: each object is
/// walked at most once (a walk stops where an earlier one went), so a goal with a long chain of
/// `on` is checked in linear time.
fn first_on_cycle<'a>(resting: &BTreeMap<&'a str, (&'a str, &Predicate)>) -> Option<&'a str> {
    // The walk that first reached each object.
    let mut walk_of: HashMap<&str, usize> = HashMap::new();
    let mut on_cycle: Vec<&str> = Vec::new();
    for (walk, start) in resting.keys().enumerate() {
        let mut at = *start;
        loop {
            match walk_of.get(at) {
                // Back on this walk: the objects from here round to here form a cycle.
                Some(&w) if w == walk => {
                    let first = at;
                    loop {
                        on_cycle.push(at);
                        at = resting[at].0;
                        if at == first {
                            break;
                        }
                    }
                    break;
                }
                Some(_) => break,
                None => {
                    walk_of.insert(at, walk);
                    match resting.get(at) {
                        Some((support, _)) => at = support,
                        None => break,
                    }
                }
            }
        }
    }
    on_cycle.into_iter().min()
}
