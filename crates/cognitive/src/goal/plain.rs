//! Goals and the answers they rest on, in plain words for the user's confirmation.

use graspgraph_types::Predicate;

use super::read::spoken;
use super::{Answered, Source};

/// One predicate in plain words ("orange between apple and yarn").
pub fn describe(predicate: &Predicate) -> String {
    let s = |name: &str| {
        if name == "_" {
            "each one".to_owned()
        } else {
            spoken(name)
        }
    };
    match predicate {
        Predicate::Inside { object, container } => format!("{} in {}", s(object), s(container)),
        Predicate::On { object, support } => format!("{} on {}", s(object), s(support)),
        Predicate::OnTable { object } => format!("{} on the table", s(object)),
        Predicate::Between { object, a, b } => {
            format!("{} between {} and {}", s(object), s(a), s(b))
        }
        Predicate::Near {
            object,
            target,
            within_m,
        } => match within_m {
            Some(d) => format!(
                "{} near {} (within {:.0} cm)",
                s(object),
                s(target),
                d * 100.0
            ),
            None => format!("{} near {}", s(object), s(target)),
        },
        Predicate::Closed { container } => format!("{} closed", s(container)),
        Predicate::Not { predicate } => match &**predicate {
            Predicate::Inside { object, container } => {
                format!("{} not in {}", s(object), s(container))
            }
            Predicate::OnTable { object } => format!("{} off the table", s(object)),
            Predicate::All { predicates } if predicates.len() == 2 => {
                let parts: Vec<String> = predicates.iter().map(describe).collect();
                format!("not both {}", parts.join(" and "))
            }
            other => format!("not {}", describe(other)),
        },
        Predicate::All { predicates } => {
            let mut parts = Vec::new();
            if let Some(tower) = one_stack(predicates) {
                parts.push(tower);
            }
            parts.extend(
                predicates
                    .iter()
                    .filter(|p| !is_pair_off_table(p))
                    .map(describe),
            );
            parts.join("; ")
        }
        Predicate::ForAll {
            category,
            predicate,
        } => format!("every {category}: {}", describe(predicate)),
        Predicate::HanoiRule { discs } => {
            let order: Vec<String> = discs.iter().map(|d| s(d)).collect();
            format!(
                "one disc at a time, never a larger disc on a smaller one (smallest first: {})",
                order.join(", ")
            )
        }
    }
}

/// `not (a on the table and b on the table)`: the pairwise form of "one stack".
fn is_pair_off_table(predicate: &Predicate) -> bool {
    pair_off_table(predicate).is_some()
}

fn pair_off_table(predicate: &Predicate) -> Option<[&str; 2]> {
    let Predicate::Not { predicate } = predicate else {
        return None;
    };
    let Predicate::All { predicates } = &**predicate else {
        return None;
    };
    match predicates.as_slice() {
        [
            Predicate::OnTable { object: a },
            Predicate::OnTable { object: b },
        ] => Some([a, b]),
        _ => None,
    }
}

/// "one stack of a, b, c (any order)" for the pairwise conjuncts, if there are any.
fn one_stack(predicates: &[Predicate]) -> Option<String> {
    let mut members: Vec<&str> = Vec::new();
    for pair in predicates.iter().filter_map(pair_off_table) {
        for name in pair {
            if !members.contains(&name) {
                members.push(name);
            }
        }
    }
    (!members.is_empty()).then(|| {
        let names: Vec<String> = members.iter().map(|n| spoken(n)).collect();
        format!(
            "one stack of {} (any order: at most one of them on the table)",
            names.join(", ")
        )
    })
}

/// The answers in plain words, grouped by topic and source
/// ("fruit? (asked gemma): apple yes, garlic no").
pub fn describe_answers(answers: &[Answered]) -> Vec<String> {
    let mut groups: Vec<(String, String, Vec<String>)> = Vec::new();
    for answered in answers {
        let source = match &answered.source {
            Source::Graph => "from the scene graph".to_owned(),
            Source::Model(name) => format!("asked {name}"),
            Source::Geometry => "from the coordinates".to_owned(),
        };
        let item = if answered.question.subject.is_empty() {
            answered.answer.clone()
        } else {
            format!("{} {}", spoken(&answered.question.subject), answered.answer)
        };
        match groups
            .iter_mut()
            .find(|(topic, src, _)| *topic == answered.question.topic && *src == source)
        {
            Some((_, _, items)) => items.push(item),
            None => groups.push((answered.question.topic.clone(), source, vec![item])),
        }
    }
    groups
        .into_iter()
        .map(|(topic, source, items)| format!("{topic} ({source}): {}", items.join(", ")))
        .collect()
}
