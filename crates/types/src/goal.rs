//! Goal predicates of a scenario: evaluated on ground truth by the simulator, and on the scene
//! graph by the cognitive layer's symbolic tool model (Planning Feasibility).

use serde::{Deserialize, Serialize};

/// A goal predicate over named bodies. Serialised with an `op` tag, e.g.
/// `{"op": "inside", "object": "orange", "container": "large_box"}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "op", rename_all = "snake_case", deny_unknown_fields)]
pub enum Predicate {
    /// `object` rests inside `container` (transitively: inside something inside it counts).
    Inside {
        /// The contained body.
        object: String,
        /// The container.
        container: String,
    },
    /// `object` rests directly on top of `support`.
    On {
        /// The upper body.
        object: String,
        /// The body under it.
        support: String,
    },
    /// `object` rests directly on the table.
    OnTable {
        /// The body.
        object: String,
    },
    /// `object` lies between `a` and `b`: its centroid projects onto the inner part of segment a–b
    /// and lies close to it, on the table plane.
    Between {
        /// The body that must be between.
        object: String,
        /// One end.
        a: String,
        /// The other end.
        b: String,
    },
    /// `object` lies within `within_m` (horizontal distance, default 0.15 m) of `target`.
    Near {
        /// The body.
        object: String,
        /// What it must be near.
        target: String,
        /// Horizontal distance limit in metres.
        #[serde(default)]
        within_m: Option<f64>,
    },
    /// `container` is closed by a lid.
    Closed {
        /// The container.
        container: String,
    },
    /// The negation.
    Not {
        /// The negated predicate.
        predicate: Box<Predicate>,
    },
    /// Conjunction of all.
    All {
        /// The conjuncts.
        predicates: Vec<Predicate>,
    },
    /// Holds when every body of `category` satisfies `predicate` with `"_"` standing for it.
    /// Scenarios expand it into an [`Predicate::All`] before anyone evaluates it.
    ForAll {
        /// Semantic category, e.g. `fruit`.
        category: String,
        /// The predicate, with `"_"` where the body goes.
        predicate: Box<Predicate>,
    },
    /// Tower-of-Hanoi rule, checked over the whole episode: no disc ever rests on a smaller one.
    /// `discs` lists the discs from smallest to largest.
    HanoiRule {
        /// Disc names, smallest first.
        discs: Vec<String>,
    },
}

impl Predicate {
    /// Every body name the predicate mentions (the `"_"` placeholder excluded).
    pub fn bodies(&self) -> Vec<&str> {
        let mut out = Vec::new();
        self.collect_bodies(&mut out);
        out
    }

    /// The same predicate with every body name passed through `rename` (the `"_"` placeholder
    /// kept): a goal written with the world's body names, read in a scene graph's node names.
    pub fn renamed(&self, rename: &impl Fn(&str) -> String) -> Predicate {
        let mut out = self.clone();
        out.rename_in_place(rename);
        out
    }

    fn rename_in_place(&mut self, rename: &impl Fn(&str) -> String) {
        let names: Vec<&mut String> = match self {
            Predicate::Inside { object, container } => vec![object, container],
            Predicate::On { object, support } => vec![object, support],
            Predicate::OnTable { object } => vec![object],
            Predicate::Between { object, a, b } => vec![object, a, b],
            Predicate::Near { object, target, .. } => vec![object, target],
            Predicate::Closed { container } => vec![container],
            Predicate::HanoiRule { discs } => discs.iter_mut().collect(),
            Predicate::Not { predicate } | Predicate::ForAll { predicate, .. } => {
                return predicate.rename_in_place(rename);
            }
            Predicate::All { predicates } => {
                return predicates
                    .iter_mut()
                    .for_each(|p| p.rename_in_place(rename));
            }
        };
        for name in names.into_iter().filter(|n| *n != "_") {
            *name = rename(name);
        }
    }

    fn collect_bodies<'a>(&'a self, out: &mut Vec<&'a str>) {
        let mut push = |s: &'a String| {
            if s != "_" {
                out.push(s.as_str());
            }
        };
        match self {
            Predicate::Inside { object, container } => {
                push(object);
                push(container);
            }
            Predicate::On { object, support } => {
                push(object);
                push(support);
            }
            Predicate::OnTable { object } => push(object),
            Predicate::Between { object, a, b } => {
                push(object);
                push(a);
                push(b);
            }
            Predicate::Near { object, target, .. } => {
                push(object);
                push(target);
            }
            Predicate::Closed { container } => push(container),
            Predicate::HanoiRule { discs } => discs.iter().for_each(push),
            Predicate::Not { predicate } | Predicate::ForAll { predicate, .. } => {
                predicate.collect_bodies(out)
            }
            Predicate::All { predicates } => predicates.iter().for_each(|p| p.collect_bodies(out)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_tagged_json_and_lists_bodies() {
        let p: Predicate = serde_json::from_str(
            r#"{"op": "all", "predicates": [
                {"op": "inside", "object": "orange", "container": "large_box"},
                {"op": "not", "predicate": {"op": "on_table", "object": "_"}}]}"#,
        )
        .expect("valid predicate JSON");
        assert_eq!(p.bodies(), vec!["orange", "large_box"]);
        let renamed = p.renamed(&|name: &str| format!("{name}_node"));
        assert_eq!(renamed.bodies(), vec!["orange_node", "large_box_node"]);
        assert!(
            serde_json::to_string(&renamed)
                .expect("serialises")
                .contains(r#""object":"_""#),
            "the placeholder is kept"
        );
    }

    #[test]
    fn rejects_unknown_fields() {
        let r: Result<Predicate, _> =
            serde_json::from_str(r#"{"op": "on_table", "object": "a", "colour": "red"}"#);
        assert!(r.is_err());
    }
}
