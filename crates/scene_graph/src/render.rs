//! Text renderings of a scene graph: a compact form for models and a tree for people.
//!
//! The paper sends models the pretty JSON ([`SceneGraph::to_json_pretty`]). [`SceneGraph::to_compact_text`]
//! carries the same facts in a fraction of the tokens: one line per node, indentation for
//! containment (so `contains` needs no words), empty and `None` attributes left out, coordinates
//! in millimetre precision. On the paper's Exp. III-A initial graph it takes half the tokens of
//! the pretty JSON: 2,703 against 1,341 characters (ratio 2.0 by the four-characters-a-token
//! rule), 2.3 counting words and punctuation marks; most of what is left is the nodes' own prose
//! (`compact_text_is_a_fraction_of_the_json` in this module's tests measures it).

use std::fmt::Write as _;

use crate::graph::SceneGraph;
use crate::node::Node;

/// First line of the compact form: how to read it.
pub const COMPACT_LEGEND: &str = "# one node per line, indented inside its container: name [affordances] @(x, y, z) m, robot base frame | pos: position_in_cartesian_space | know: things_to_know";

impl SceneGraph {
    /// The compact text form for models (see the module documentation); begins with
    /// [`COMPACT_LEGEND`].
    pub fn to_compact_text(&self) -> String {
        let mut out = String::from(COMPACT_LEGEND);
        out.push('\n');
        self.walk(|depth, node| {
            indent(&mut out, depth);
            out.push_str(&one_line(&node.name));
            let affordances: Vec<String> = node
                .affordance
                .iter()
                .filter(|a| !is_none(a))
                .map(|a| one_line(a))
                .collect();
            if !affordances.is_empty() {
                let _ = write!(out, " [{}]", affordances.join(", "));
            }
            if let Some([x, y, z]) = node.coordinates {
                let _ = write!(out, " @({x:.3}, {y:.3}, {z:.3})");
            }
            for (label, text) in [
                ("pos", &node.position_in_cartesian_space),
                ("know", &node.things_to_know),
            ] {
                if !is_none(text) {
                    let _ = write!(out, " | {label}: {}", one_line(text));
                }
            }
            for (key, value) in &node.extra {
                let _ = write!(out, " | {}: {}", one_line(key), value);
            }
            out.push('\n');
        });
        out
    }

    /// The containment tree for people: one node per line, indented inside its container, with
    /// its coordinates in metres.
    pub fn to_tree_text(&self) -> String {
        let mut out = String::new();
        self.walk(|depth, node| {
            indent(&mut out, depth);
            out.push_str(&one_line(&node.name));
            match node.coordinates {
                Some([x, y, z]) => {
                    let _ = write!(out, "  ({x:.3}, {y:.3}, {z:.3}) m");
                }
                None => out.push_str("  (coordinates unknown)"),
            }
            out.push('\n');
        });
        out
    }

    /// Visits every node depth first from the root, children in `contains` order.
    fn walk(&self, mut visit: impl FnMut(usize, &Node)) {
        let mut stack = vec![(0, self.root())];
        while let Some((depth, node)) = stack.pop() {
            visit(depth, node);
            stack.extend(
                self.children(&node.name)
                    .into_iter()
                    .rev()
                    .filter_map(|child| self.node(child))
                    .map(|child| (depth + 1, child)),
            );
        }
    }
}

/// The deepest indentation written out; deeper nodes carry their depth as a number instead, so a
/// line's length does not grow with the depth (a chain of 20,000 nodes would otherwise take
/// 400 MB).
const MAX_INDENT_LEVELS: usize = 16;

/// Indentation of a node at `depth`: two spaces a level, up to [`MAX_INDENT_LEVELS`], then
/// `[depth N] `.
fn indent(out: &mut String, depth: usize) {
    out.push_str(&"  ".repeat(depth.min(MAX_INDENT_LEVELS)));
    if depth > MAX_INDENT_LEVELS {
        let _ = write!(out, "[depth {depth}] ");
    }
}

/// Whether a text says nothing (`""` or `None`).
fn is_none(text: &str) -> bool {
    let text = text.trim();
    text.is_empty() || text == "None"
}

/// The text on one line: line breaks written as `\n`.
fn one_line(text: &str) -> String {
    text.replace('\r', "").replace('\n', "\\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    const INITIAL: &str = include_str!("../tests/fixtures/exp_3a_initial.json");

    /// Token estimate of the usual rule of thumb for English and JSON: four characters a token.
    fn tokens_by_chars(text: &str) -> usize {
        text.chars().count().div_ceil(4)
    }

    /// Tokens counted as whitespace-separated words plus punctuation marks, which BPE tokenisers
    /// mostly split off.
    fn tokens_by_words(text: &str) -> usize {
        text.split_whitespace().count()
            + text.chars().filter(|c| "{}[]\":,()|@".contains(*c)).count()
    }

    #[test]
    fn compact_text_is_a_fraction_of_the_json() {
        let graph = SceneGraph::from_json_str(INITIAL).expect("valid");
        let json = graph.to_json_pretty();
        let compact = graph.to_compact_text();
        let by_chars = tokens_by_chars(&json) as f64 / tokens_by_chars(&compact) as f64;
        let by_words = tokens_by_words(&json) as f64 / tokens_by_words(&compact) as f64;
        // Measured on the III-A initial graph: 2.01 by characters, 2.27 by words and marks.
        println!(
            "{} vs {} characters; tokens: chars/4 ratio {by_chars:.2}, words+marks ratio {by_words:.2}",
            json.chars().count(),
            compact.chars().count()
        );
        assert!(by_chars > 1.95, "chars ratio {by_chars:.2}");
        assert!(by_words > 2.2, "words ratio {by_words:.2}");
    }

    #[test]
    fn compact_text_keeps_every_fact() {
        let graph = SceneGraph::from_json_str(INITIAL).expect("valid");
        let compact = graph.to_compact_text();
        for node in graph.nodes() {
            let line = compact
                .lines()
                .find(|line| {
                    line.trim_start().starts_with(&format!("{} ", node.name))
                        || line.trim() == node.name
                })
                .unwrap_or_else(|| panic!("no line for {}", node.name));
            let indent = line.len() - line.trim_start().len();
            assert_eq!(Some(indent / 2), graph.depth(&node.name), "{line}");
            for affordance in &node.affordance {
                assert!(
                    is_none(affordance) || line.contains(affordance.as_str()),
                    "{line}"
                );
            }
            assert!(is_none(&node.things_to_know) || line.contains(&node.things_to_know));
            assert!(line.contains(&node.position_in_cartesian_space));
        }
        assert!(
            compact.contains("small_box [pickable] @(0.200, -0.675, 0.150)"),
            "{compact}"
        );
    }

    #[test]
    fn compact_text_snapshot_of_the_final_graph() {
        let graph = SceneGraph::from_json_str(include_str!("../tests/fixtures/exp_3a_final.json"))
            .expect("valid");
        assert_eq!(
            graph.to_compact_text(),
            include_str!("../tests/fixtures/exp_3a_final.compact.txt")
        );
    }

    #[test]
    fn tree_text_shows_containment_and_coordinates() {
        let graph = SceneGraph::from_json_str(include_str!("../tests/fixtures/exp_3a_final.json"))
            .expect("valid");
        let tree = graph.to_tree_text();
        let lines: Vec<&str> = tree.lines().collect();
        assert_eq!(lines[0], "workspace  (coordinates unknown)");
        assert_eq!(lines[1], "  table  (coordinates unknown)");
        assert_eq!(lines[2], "    small_box  (0.200, -0.675, 0.150) m");
        assert_eq!(lines[3], "      garlic  (coordinates unknown)");
        assert_eq!(lines.len(), graph.node_count());
    }
}
