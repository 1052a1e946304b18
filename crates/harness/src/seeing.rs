//! Goal questions about how the scene looks ("which of these stands in the centre?"), answered
//! by the VLM from the top view; every other question goes to the text answerer.
//!
//! The look moves the arm before any plan is confirmed, so it is asked for like a plan (the
//! user's confirmer) and happens at most once per goal: one frame serves every visual question.
//! The VLM's answer counts only when it names exactly one of the options.

use graspgraph_cognitive::goal::{AnswerError, Question, QuestionAnswerer};
use graspgraph_interaction::{Confirmer, RobotCell};
use graspgraph_perception::viewpoints::capture_top;
use graspgraph_perception::{Vlm, VlmQuery};
use graspgraph_types::Frame;

/// Text questions to `words`, visual ones to `vlm` looking through `cell`'s camera.
pub struct SeeingAnswerer<'a> {
    /// Who answers what needs no eyes.
    words: &'a mut dyn QuestionAnswerer,
    /// The robot whose camera looks.
    cell: &'a mut RobotCell,
    /// Who looks.
    vlm: &'a mut (dyn Vlm + Send),
    /// Who allows the arm to move for the look.
    confirmer: &'a mut dyn Confirmer,
    /// The top view, once taken (or why there is none).
    frame: Option<Result<Frame, String>>,
    /// Whether the last question was visual (for [`QuestionAnswerer::name`]).
    last_visual: bool,
}

impl<'a> SeeingAnswerer<'a> {
    /// An answerer that has not looked yet.
    pub fn new(
        words: &'a mut dyn QuestionAnswerer,
        cell: &'a mut RobotCell,
        vlm: &'a mut (dyn Vlm + Send),
        confirmer: &'a mut dyn Confirmer,
    ) -> Self {
        Self {
            words,
            cell,
            vlm,
            confirmer,
            frame: None,
            last_visual: false,
        }
    }

    /// The top view, taken at the first visual question (after the user allows it).
    fn look(&mut self, question: &str) -> Result<Frame, String> {
        let (cell, confirmer) = (&mut *self.cell, &mut *self.confirmer);
        self.frame
            .get_or_insert_with(|| {
                let notice = format!(
                    "1. Move the camera over the table and look, to answer \"{question}\" (the arm moves; nothing is picked).\nThen the request is planned and shown for confirmation."
                );
                if confirmer.confirm(&notice) {
                    capture_top(cell).map_err(|e| e.to_string())
                } else {
                    Err("the user declined the look at the table".to_owned())
                }
            })
            .clone()
    }
}

impl QuestionAnswerer for SeeingAnswerer<'_> {
    fn answer(&mut self, question: &Question) -> Result<String, AnswerError> {
        self.last_visual = question.visual;
        if !question.visual {
            return self.words.answer(question);
        }
        let not_seen = |reason: String| AnswerError::NotSeen {
            answerer: "the VLM".to_owned(),
            question: question.text.clone(),
            reason,
        };
        let spoken: Vec<String> = question.options.iter().map(|o| spoken(o)).collect();
        let query = VlmQuery::Vqa {
            question: format!(
                "{} Answer with exactly one of: {}.",
                question.text,
                spoken.join(", ")
            ),
        };
        let frame = self.look(&question.text).map_err(not_seen)?;
        let text = self
            .vlm
            .ask(&query, &frame)
            .map_err(|e| not_seen(e.to_string()))?;
        chosen_option(&text, &question.options).ok_or_else(|| AnswerError::OutsideOptions {
            answerer: "the VLM".to_owned(),
            question: question.text.clone(),
            answer: text.clone(),
            options: question.options.clone(),
        })
    }

    fn name(&self) -> String {
        if self.last_visual {
            "the VLM".to_owned()
        } else {
            self.words.name()
        }
    }
}

/// A node name as words (`cube_c` → `cube c`).
fn spoken(name: &str) -> String {
    name.replace('_', " ")
}

/// The one option `text` names as whole words (a name inside a longer named one does not count:
/// "red onion" names `red_onion`, not `onion` too), or `None` when it names none or several.
fn chosen_option(text: &str, options: &[String]) -> Option<String> {
    let words = |s: &str| -> Vec<String> {
        s.to_lowercase()
            .split(|c: char| !c.is_alphanumeric())
            .filter(|w| !w.is_empty())
            .map(str::to_owned)
            .collect()
    };
    let answer = words(text);
    let named: Vec<(Vec<String>, &String)> = options
        .iter()
        .map(|o| (words(&spoken(o)), o))
        .filter(|(name, _)| !name.is_empty() && answer.windows(name.len()).any(|w| w == name))
        .collect();
    let inside_another = |name: &[String]| {
        named.iter().any(|(other, _)| {
            other.len() > name.len() && other.windows(name.len()).any(|w| w == name)
        })
    };
    let kept: Vec<&String> = named
        .iter()
        .filter(|(name, _)| !inside_another(name))
        .map(|(_, o)| *o)
        .collect();
    match kept.as_slice() {
        [one] => Some((*one).clone()),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::chosen_option;

    fn options(names: &[&str]) -> Vec<String> {
        names.iter().map(|n| (*n).to_owned()).collect()
    }

    #[test]
    fn the_answer_counts_only_when_it_names_one_option() {
        let o = options(&["cube_a", "cube_b", "white_cube"]);
        assert_eq!(chosen_option("The cube b.", &o).as_deref(), Some("cube_b"));
        assert_eq!(
            chosen_option("It is the WHITE CUBE in the middle", &o).as_deref(),
            Some("white_cube")
        );
        assert_eq!(chosen_option("cube a or cube b", &o), None);
        assert_eq!(chosen_option("I cannot tell.", &o), None);
        // "cube a" is not "cube about": whole words only.
        assert_eq!(chosen_option("a cube about here", &o), None);
        let nested = options(&["onion", "red_onion"]);
        assert_eq!(
            chosen_option("The red onion.", &nested).as_deref(),
            Some("red_onion")
        );
    }
}
