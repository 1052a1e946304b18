//! Reading what a request states literally, and what the scene graph states, by code.
//!
//! - words of a request, lower-cased, with a plural's stem (`boxes` → `box`, `potatoes` →
//!   `potato`), so a node is found whatever number the user says;
//! - node mentions in order: a node's whole name as words (`red onion` → `red_onion`, `base 1`
//!   → `base_1`, `tool box` → `toolbox`), else its last name word (`ball of yarn` → `yarn`,
//!   `the box` → every `*_box`), narrowed by a modifier before it (`white one` →
//!   `white_block`); a plural names the whole class (`the blocks`);
//! - what the graph knows of a node: movable (pickable, not a container, a lid or fixed),
//!   container, lid (and which container it closes), edible, and the words of its notes.

use graspgraph_scene_graph::{DEFAULT_CONTAINER, Node, SceneGraph};

use crate::rules::{is_container, is_lid, is_pickable};

/// One word of a request.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Word {
    /// As written, lower-cased.
    pub text: String,
    /// Its singular stem.
    pub stem: String,
}

impl Word {
    /// Whether the word was written in a plural form.
    pub fn is_plural(&self) -> bool {
        self.text != self.stem
    }
}

/// The singular stem of a lower-case word (English plurals, no dictionary).
pub(crate) fn stem(word: &str) -> String {
    let keep = ["glass", "grass", "class", "gas", "bus", "lens", "news"];
    if word.len() <= 3 || keep.contains(&word) || word.ends_with("ss") {
        return word.to_owned();
    }
    if let Some(base) = word.strip_suffix("ies") {
        return format!("{base}y");
    }
    for suffix in ["xes", "ches", "shes", "sses", "oes", "zes"] {
        if let Some(base) = word.strip_suffix(suffix) {
            return format!("{base}{}", &suffix[..suffix.len() - 2]);
        }
    }
    word.strip_suffix('s').unwrap_or(word).to_owned()
}

/// The words of `text`: letters and digits runs, lower-cased, digits split from letters.
pub(crate) fn words(text: &str) -> Vec<Word> {
    let mut out = Vec::new();
    let mut current = String::new();
    let mut flush = |current: &mut String| {
        if !current.is_empty() {
            let text = std::mem::take(current);
            out.push(Word {
                stem: stem(&text),
                text,
            });
        }
    };
    for c in text.chars().flat_map(char::to_lowercase) {
        if c.is_alphanumeric() || c == '\'' {
            let switch = current
                .chars()
                .last()
                .is_some_and(|last| last.is_ascii_digit() != c.is_ascii_digit());
            if switch {
                flush(&mut current);
            }
            if c != '\'' {
                current.push(c);
            }
        } else {
            flush(&mut current);
        }
    }
    flush(&mut current);
    out
}

/// The stems of a node name's words (`red_onion` → `red`, `onion`).
pub(crate) fn name_stems(name: &str) -> Vec<String> {
    words(name).into_iter().map(|w| w.stem).collect()
}

/// The name in words (`red_onion` → `red onion`).
pub(crate) fn spoken(name: &str) -> String {
    name.replace('_', " ")
}

/// Words that end a compound name and may be written apart (`toolbox` ↔ `tool box`).
const COMPOUND_HEADS: [&str; 6] = ["box", "bin", "basket", "bowl", "case", "tray"];

/// The ways a name may be written as words: its words, and compounds split (`toolbox` →
/// `tool box`).
fn spellings(name: &str) -> Vec<Vec<String>> {
    let plain = name_stems(name);
    let mut out = vec![plain.clone()];
    for (index, word) in plain.iter().enumerate() {
        for head in COMPOUND_HEADS {
            if let Some(first) = word.strip_suffix(head).filter(|f| f.len() >= 3) {
                let mut split = plain.clone();
                split.splice(index..=index, [first.to_owned(), head.to_owned()]);
                out.push(split);
            }
        }
    }
    out
}

/// A node or class of nodes the request mentions.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Mention {
    /// Index of its first word.
    pub start: usize,
    /// One past its last word.
    pub end: usize,
    /// The nodes it may mean (one for a specific mention).
    pub nodes: Vec<String>,
    /// Whether it names a class in the plural (`the blocks`).
    pub plural: bool,
    /// The words as written.
    pub text: String,
}

/// Words that stand for a noun already named (`the white one`).
const PRONOUN_HEADS: [&str; 2] = ["one", "ones"];

/// The node mentions of `request`, in order of mention. Candidates are every node but the
/// workspace (the table included).
pub(crate) fn mentions(request: &[Word], graph: &SceneGraph) -> Vec<Mention> {
    let names: Vec<&str> = graph
        .object_names()
        .chain(
            graph
                .contains_node(DEFAULT_CONTAINER)
                .then_some(DEFAULT_CONTAINER),
        )
        .collect();
    let spelled: Vec<(&str, Vec<Vec<String>>)> =
        names.iter().map(|name| (*name, spellings(name))).collect();
    let text_of = |from: usize, to: usize| {
        request[from..to]
            .iter()
            .map(|w| w.text.as_str())
            .collect::<Vec<_>>()
            .join(" ")
    };
    let mut out = Vec::new();
    let mut at = 0;
    while at < request.len() {
        // The longest whole-name match starting here.
        let mut best: Option<(usize, Vec<String>)> = None;
        for (name, ways) in &spelled {
            for way in ways {
                let end = at + way.len();
                let matches = end <= request.len()
                    && way.iter().zip(&request[at..end]).all(|(n, w)| *n == w.stem);
                if matches {
                    match &mut best {
                        Some((len, nodes)) if *len == way.len() => {
                            if !nodes.iter().any(|n| n == name) {
                                nodes.push((*name).to_owned());
                            }
                        }
                        Some((len, _)) if *len > way.len() => {}
                        _ => best = Some((way.len(), vec![(*name).to_owned()])),
                    }
                }
            }
        }
        if let Some((len, nodes)) = best {
            let plural = request[at + len - 1].is_plural();
            out.push(Mention {
                start: at,
                end: at + len,
                nodes,
                plural,
                text: text_of(at, at + len),
            });
            at += len;
            continue;
        }
        // A last-name-word match (or "one" after a modifier), narrowed by the words before it.
        let word = &request[at];
        let pronoun = PRONOUN_HEADS.contains(&word.text.as_str());
        let mut nodes: Vec<&str> = if pronoun {
            Vec::new()
        } else {
            spelled
                .iter()
                .filter(|(_, ways)| ways.iter().any(|w| w.last() == Some(&word.stem)))
                .map(|(name, _)| *name)
                .collect()
        };
        let mut start = at;
        for back in (at.saturating_sub(2)..at).rev() {
            let modifier = &request[back].stem;
            let narrowed: Vec<&str> = if pronoun && nodes.is_empty() {
                names
                    .iter()
                    .copied()
                    .filter(|n| name_stems(n).contains(modifier))
                    .collect()
            } else {
                nodes
                    .iter()
                    .copied()
                    .filter(|n| name_stems(n).contains(modifier))
                    .collect()
            };
            if narrowed.is_empty() || out.last().is_some_and(|m: &Mention| m.end > back) {
                break;
            }
            nodes = narrowed;
            start = back;
        }
        if nodes.is_empty() {
            at += 1;
            continue;
        }
        out.push(Mention {
            start,
            end: at + 1,
            nodes: nodes.into_iter().map(str::to_owned).collect(),
            plural: word.is_plural(),
            text: text_of(start, at + 1),
        });
        at += 1;
    }
    out
}

/// Whether the node is fixed in place (an affordance `fixed in space` or `fixed`).
pub(crate) fn is_fixed(node: &Node) -> bool {
    node.affordance
        .iter()
        .any(|a| a.to_ascii_lowercase().starts_with("fixed"))
}

/// Whether the robot may move the node to satisfy a goal about it: pickable, and neither a
/// container, a lid nor fixed.
pub(crate) fn is_movable(node: &Node) -> bool {
    is_pickable(node) && !is_container(node) && !is_lid(node) && !is_fixed(node)
}

/// Whether the graph calls the node edible (affordance `edible`, and its notes do not say
/// "not edible").
pub(crate) fn is_edible(node: &Node) -> bool {
    node.affordance
        .iter()
        .any(|a| a.trim().eq_ignore_ascii_case("edible"))
        && !node
            .things_to_know
            .to_ascii_lowercase()
            .contains("not edible")
}

/// Whether the graph says the node is not edible (in its notes).
pub(crate) fn is_said_inedible(node: &Node) -> bool {
    let notes = node.things_to_know.to_ascii_lowercase();
    notes.contains("not edible") || notes.contains("inedible")
}

/// The stems of the node's notes (`things_to_know`).
pub(crate) fn note_stems(node: &Node) -> Vec<String> {
    words(&node.things_to_know)
        .into_iter()
        .map(|w| w.stem)
        .collect()
}

/// The lid that closes `container`: a lid node whose name holds the container's name, or that
/// the container's notes name, or whose notes name the container.
pub(crate) fn lid_of<'g>(graph: &'g SceneGraph, container: &str) -> Option<&'g str> {
    let container_node = graph.node(container)?;
    let container_words = name_stems(container);
    let lids: Vec<&Node> = graph
        .nodes()
        .filter(|node| is_lid(node) && node.name != container)
        .collect();
    let named_by_container = |lid: &Node| {
        let notes = container_node.things_to_know.to_ascii_lowercase();
        notes.contains(&lid.name.to_ascii_lowercase())
            || notes.contains(&spoken(&lid.name).to_ascii_lowercase())
    };
    let holds_name = |lid: &Node| {
        let lid_words = name_stems(&lid.name);
        contains_run(&lid_words, &container_words)
    };
    let names_container = |lid: &Node| {
        spellings(container)
            .iter()
            .any(|way| contains_run(&note_stems(lid), way))
    };
    for test in [
        &named_by_container as &dyn Fn(&Node) -> bool,
        &holds_name,
        &names_container,
    ] {
        let found: Vec<&&Node> = lids.iter().filter(|lid| test(lid)).collect();
        if let [only] = found.as_slice() {
            return Some(only.name.as_str());
        }
    }
    None
}

/// Whether `run` occurs in `words` as consecutive items.
pub(crate) fn contains_run(words: &[String], run: &[String]) -> bool {
    !run.is_empty() && words.windows(run.len()).any(|window| window == run)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plurals_are_stemmed_and_digits_split() {
        let stems: Vec<String> = words("Boxes, potatoes, cherries and glass; disc2 base_3")
            .into_iter()
            .map(|w| w.stem)
            .collect();
        assert_eq!(
            stems,
            [
                "box", "potato", "cherry", "and", "glass", "disc", "2", "base", "3"
            ]
        );
    }

    #[test]
    fn compounds_are_spelled_apart_too() {
        assert!(spellings("lunchbox").contains(&vec!["lunch".to_owned(), "box".to_owned()]));
        assert_eq!(spellings("mug"), vec![vec!["mug".to_owned()]]);
    }
}
