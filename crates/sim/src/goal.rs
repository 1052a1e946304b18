//! Goal predicates evaluated on the simulator's ground truth (the Task Completion Rate's judge).

use crate::world::World;
use graspgraph_types::{Predicate, Support};

/// Default distance of [`Predicate::Near`], metres.
pub const NEAR_DEFAULT_M: f64 = 0.15;

/// Why a predicate could not be evaluated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GoalError {
    /// The predicate names a body the world does not have.
    #[error("the goal names '{0}', which is not a body of the world")]
    UnknownBody(String),
    /// A `for_all` was left unexpanded.
    #[error("the goal still holds a for_all over '{0}'; expand it with expand_for_all first")]
    Unexpanded(String),
}

/// Replaces every [`Predicate::ForAll`] by an [`Predicate::All`] over the world's bodies of that
/// category, with `"_"` replaced by each body's name.
pub fn expand_for_all(predicate: &Predicate, world: &World) -> Predicate {
    match predicate {
        Predicate::ForAll {
            category,
            predicate,
        } => Predicate::All {
            predicates: world
                .bodies()
                .iter()
                .filter(|b| &b.category == category)
                .map(|b| expand_for_all(&substitute(predicate, &b.name), world))
                .collect(),
        },
        Predicate::Not { predicate } => Predicate::Not {
            predicate: Box::new(expand_for_all(predicate, world)),
        },
        Predicate::All { predicates } => Predicate::All {
            predicates: predicates
                .iter()
                .map(|p| expand_for_all(p, world))
                .collect(),
        },
        other => other.clone(),
    }
}

fn substitute(predicate: &Predicate, name: &str) -> Predicate {
    let s = |v: &String| {
        if v == "_" {
            name.to_string()
        } else {
            v.clone()
        }
    };
    match predicate {
        Predicate::Inside { object, container } => Predicate::Inside {
            object: s(object),
            container: s(container),
        },
        Predicate::On { object, support } => Predicate::On {
            object: s(object),
            support: s(support),
        },
        Predicate::OnTable { object } => Predicate::OnTable { object: s(object) },
        Predicate::Between { object, a, b } => Predicate::Between {
            object: s(object),
            a: s(a),
            b: s(b),
        },
        Predicate::Near {
            object,
            target,
            within_m,
        } => Predicate::Near {
            object: s(object),
            target: s(target),
            within_m: *within_m,
        },
        Predicate::Closed { container } => Predicate::Closed {
            container: s(container),
        },
        Predicate::Not { predicate } => Predicate::Not {
            predicate: Box::new(substitute(predicate, name)),
        },
        Predicate::All { predicates } => Predicate::All {
            predicates: predicates.iter().map(|p| substitute(p, name)).collect(),
        },
        Predicate::ForAll {
            category,
            predicate,
        } => Predicate::ForAll {
            category: category.clone(),
            predicate: predicate.clone(),
        },
        Predicate::HanoiRule { discs } => Predicate::HanoiRule {
            discs: discs.iter().map(s).collect(),
        },
    }
}

/// Whether the predicate holds in the world now (the Hanoi rule: over the whole episode log).
pub fn evaluate(world: &World, predicate: &Predicate) -> Result<bool, GoalError> {
    for name in predicate.bodies() {
        if world.body(name).is_none() {
            return Err(GoalError::UnknownBody(name.to_string()));
        }
    }
    holds(world, predicate)
}

/// The conjuncts of the goal (flattening nested `all`) that do not hold now.
pub fn unmet(world: &World, predicate: &Predicate) -> Result<Vec<Predicate>, GoalError> {
    let mut out = Vec::new();
    let mut stack = vec![predicate];
    while let Some(p) = stack.pop() {
        match p {
            Predicate::All { predicates } => stack.extend(predicates.iter().rev()),
            leaf => {
                if !evaluate(world, leaf)? {
                    out.push(leaf.clone());
                }
            }
        }
    }
    Ok(out)
}

fn holds(world: &World, predicate: &Predicate) -> Result<bool, GoalError> {
    let xy = |name: &str| {
        world
            .centroid(name)
            .map(|c| [c.x, c.y])
            .ok_or_else(|| GoalError::UnknownBody(name.to_string()))
    };
    Ok(match predicate {
        Predicate::Inside { object, container } => world.is_inside(object, container),
        Predicate::On { object, support } => {
            matches!(world.support(object), Some(Support::Body(s)) if s == support)
        }
        Predicate::OnTable { object } => matches!(world.support(object), Some(Support::Table)),
        Predicate::Between { object, a, b } => {
            let (p, a, b) = (xy(object)?, xy(a)?, xy(b)?);
            let ab = [b[0] - a[0], b[1] - a[1]];
            let len2 = ab[0] * ab[0] + ab[1] * ab[1];
            if len2 < 1e-12 {
                return Ok(false);
            }
            let ap = [p[0] - a[0], p[1] - a[1]];
            let t = (ap[0] * ab[0] + ap[1] * ab[1]) / len2;
            let lateral = (ap[0] * ab[1] - ap[1] * ab[0]).abs() / len2.sqrt();
            (0.15..=0.85).contains(&t) && lateral <= (0.3 * len2.sqrt()).max(0.04)
        }
        Predicate::Near {
            object,
            target,
            within_m,
        } => {
            let (p, q) = (xy(object)?, xy(target)?);
            (p[0] - q[0]).hypot(p[1] - q[1]) <= within_m.unwrap_or(NEAR_DEFAULT_M)
        }
        Predicate::Closed { container } => world.is_closed(container),
        Predicate::Not { predicate } => !holds(world, predicate)?,
        Predicate::All { predicates } => {
            for p in predicates {
                if !holds(world, p)? {
                    return Ok(false);
                }
            }
            true
        }
        Predicate::ForAll { category, .. } => return Err(GoalError::Unexpanded(category.clone())),
        Predicate::HanoiRule { discs } => {
            let rank = |n: &str| discs.iter().position(|d| d == n);
            let violates = |supports: &[(String, Support)]| {
                supports
                    .iter()
                    .any(|(body, support)| match (rank(body), support) {
                        (Some(upper), Support::Body(under)) => {
                            rank(under).is_some_and(|l| l < upper)
                        }
                        _ => false,
                    })
            };
            let now: Vec<(String, Support)> = discs
                .iter()
                .filter_map(|d| world.support(d).map(|s| (d.clone(), s.clone())))
                .collect();
            !violates(&now) && !world.log().iter().any(|e| violates(&e.supports))
        }
    })
}
