//! The small questions a goal may rest on, and the models that answer them.
//!
//! A [`Question`] is a choice among enumerated answers about one subject ("is the garlic a
//! fruit? yes / no", "where does the wrench belong? toolbox / food items box"). Two answerers:
//! - [`LikelihoodAnswerer`] for a small base model (the embedded one): it writes the question as
//!   plain few-shot lines, scores every option's continuation ([`OptionScorer`]) and subtracts
//!   the option's score after the same lines about a content-free subject (calibration: a base
//!   model prefers some words whatever the subject);
//! - [`ChatAnswerer`] for a capable chat endpoint: the question under a JSON-schema
//!   `response_format` whose `answer` is an `enum` of the options, with one repair round when the
//!   answer is not an option.
//!
//! Visual questions (which block stands in the centre) go to whoever can see: text models refuse
//! them with [`AnswerError::CannotSee`], and the caller wires a VLM-backed answerer for them.

use std::collections::HashMap;

use graspgraph_providers::{
    ChatModel, ChatRequest, Message, OptionScorer, ProviderError, ResponseFormat,
};
use serde_json::{Value, json};

/// One question with enumerated answers about one subject.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Question {
    /// What is asked, in a word or two, for the user's summary (`fruit?`, `belongs in`).
    pub topic: String,
    /// The node the question is about (a scene-graph node name), or empty for a question about
    /// the whole scene.
    pub subject: String,
    /// The question in words, for a chat model or a VLM ("Is a garlic a fruit?").
    pub text: String,
    /// The answers to choose from, in words.
    pub options: Vec<String>,
    /// Plain few-shot lines for a base model: every line ends in its answer, and the question's
    /// own line is `prompt_line` with the answer left off.
    pub examples: Vec<String>,
    /// The question as a few-shot line without its answer ("garlic is a kind of").
    pub prompt_line: String,
    /// The same line about a content-free subject, to calibrate the options' scores.
    pub neutral_line: String,
    /// Whether the answer is visual (a VLM must look at the scene).
    pub visual: bool,
}

/// Why a question got no usable answer.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum AnswerError {
    /// The answerer cannot look at the scene.
    #[error("{answerer} cannot look at the scene to answer \"{question}\"")]
    CannotSee {
        /// The answerer's name.
        answerer: String,
        /// The question.
        question: String,
    },
    /// The answerer tried to look at the scene and could not (the look was declined, the
    /// camera or the VLM failed).
    #[error("{answerer} could not look at the scene to answer \"{question}\": {reason}")]
    NotSeen {
        /// The answerer's name.
        answerer: String,
        /// The question.
        question: String,
        /// Why not.
        reason: String,
    },
    /// The model answered something that is not an option, also after the repair round.
    #[error("{answerer} answered {answer:?} to \"{question}\", which is none of {options:?}")]
    OutsideOptions {
        /// The answerer's name.
        answerer: String,
        /// The question.
        question: String,
        /// What it answered.
        answer: String,
        /// The options.
        options: Vec<String>,
    },
    /// The model could not be run.
    #[error("{answerer} could not answer \"{question}\": {source}")]
    Provider {
        /// The answerer's name.
        answerer: String,
        /// The question.
        question: String,
        /// What failed.
        #[source]
        source: Box<ProviderError>,
    },
}

/// Whatever answers goal questions: a model, a VLM, a person, a test script.
pub trait QuestionAnswerer {
    /// One of `question.options`, exactly as written there.
    ///
    /// # Errors
    /// [`AnswerError`] when no option can be given (the caller also rejects any answer that is
    /// not an option).
    fn answer(&mut self, question: &Question) -> Result<String, AnswerError>;

    /// A short name for the user's summary (`the model`, `gemma-3-270m`, `the VLM`).
    fn name(&self) -> String;
}

/// Answers by comparing the options' calibrated log-likelihoods under a base model.
pub struct LikelihoodAnswerer<S: OptionScorer> {
    scorer: S,
    /// How much of the neutral line's score is subtracted (1: all of it).
    calibration: f64,
    /// Neutral-line scores by (prompt, options): the same for every subject of a question kind.
    neutral: HashMap<(String, Vec<String>), Vec<f64>>,
}

impl<S: OptionScorer> std::fmt::Debug for LikelihoodAnswerer<S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LikelihoodAnswerer")
            .field("scorer", &self.scorer.scorer_name())
            .finish_non_exhaustive()
    }
}

impl<S: OptionScorer> LikelihoodAnswerer<S> {
    /// An answerer over `scorer`, subtracting [`Self::DEFAULT_CALIBRATION`] of the neutral
    /// line's score.
    pub fn new(scorer: S) -> Self {
        Self::with_calibration(scorer, Self::DEFAULT_CALIBRATION)
    }

    /// How much of the neutral score is subtracted by default: all of it (on the embedded
    /// model's choice of kind, all of it did better than half or none).
    pub const DEFAULT_CALIBRATION: f64 = 1.0;

    /// An answerer subtracting `calibration` times each option's score after the neutral line
    /// (0: raw likelihoods).
    pub fn with_calibration(scorer: S, calibration: f64) -> Self {
        Self {
            scorer,
            calibration,
            neutral: HashMap::new(),
        }
    }

    /// The calibrated score of every option (log-likelihood after the question's line minus
    /// the calibration weight times that after its neutral line), in the options' order.
    ///
    /// # Errors
    /// [`AnswerError::Provider`] when the model cannot run.
    pub fn calibrated_scores(&mut self, question: &Question) -> Result<Vec<f64>, AnswerError> {
        let spoken: Vec<String> = question.options.iter().map(|o| format!(" {o}")).collect();
        let head: String = question.examples.iter().map(|l| format!("{l}\n")).collect();
        let answerer = self.scorer.scorer_name();
        let provider = |source| AnswerError::Provider {
            answerer: answerer.clone(),
            question: question.text.clone(),
            source: Box::new(source),
        };
        let scores = self
            .scorer
            .score_options(&format!("{head}{}", question.prompt_line), &spoken)
            .map_err(provider)?;
        let neutral_prompt = format!("{head}{}", question.neutral_line);
        let key = (neutral_prompt, spoken);
        let neutral = match self.neutral.get(&key) {
            Some(scores) => scores.clone(),
            None => {
                let scores = self
                    .scorer
                    .score_options(&key.0, &key.1)
                    .map_err(provider)?;
                self.neutral.insert(key, scores.clone());
                scores
            }
        };
        Ok(scores
            .iter()
            .zip(&neutral)
            .map(|(s, n)| s - self.calibration * n)
            .collect())
    }
}

impl<S: OptionScorer> QuestionAnswerer for LikelihoodAnswerer<S> {
    fn answer(&mut self, question: &Question) -> Result<String, AnswerError> {
        if question.visual {
            return Err(AnswerError::CannotSee {
                answerer: self.name(),
                question: question.text.clone(),
            });
        }
        let scores = self.calibrated_scores(question)?;
        let best = scores
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map(|(index, _)| index);
        best.and_then(|index| question.options.get(index))
            .cloned()
            .ok_or_else(|| AnswerError::OutsideOptions {
                answerer: self.name(),
                question: question.text.clone(),
                answer: String::new(),
                options: question.options.clone(),
            })
    }

    fn name(&self) -> String {
        self.scorer.scorer_name()
    }
}

/// Answers through a chat model under a JSON schema with the options as an `enum`.
pub struct ChatAnswerer<M: ChatModel> {
    model: M,
}

impl<M: ChatModel> std::fmt::Debug for ChatAnswerer<M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ChatAnswerer")
            .field("model", &self.model.name())
            .finish()
    }
}

impl<M: ChatModel> ChatAnswerer<M> {
    /// An answerer over `model`.
    pub fn new(model: M) -> Self {
        Self { model }
    }

    fn ask(&mut self, messages: Vec<Message>, question: &Question) -> Result<String, AnswerError> {
        let schema = json!({
            "type": "object",
            "properties": {"answer": {"type": "string", "enum": question.options}},
            "required": ["answer"],
            "additionalProperties": false,
        });
        let request = ChatRequest {
            response_format: Some(ResponseFormat {
                name: "answer".into(),
                schema,
                strict: true,
            }),
            temperature: Some(0.0),
            max_tokens: Some(64),
            ..ChatRequest::new(messages)
        };
        let response = self
            .model
            .complete(&request)
            .map_err(|source| AnswerError::Provider {
                answerer: self.model.name(),
                question: question.text.clone(),
                source: Box::new(source),
            })?;
        let text = response.message.text_content();
        // The schema's answer, or the whole text when the model ignored the schema.
        Ok(serde_json::from_str::<Value>(&text)
            .ok()
            .and_then(|value| {
                value
                    .get("answer")
                    .and_then(Value::as_str)
                    .map(str::to_owned)
            })
            .unwrap_or(text))
    }
}

impl<M: ChatModel> QuestionAnswerer for ChatAnswerer<M> {
    fn answer(&mut self, question: &Question) -> Result<String, AnswerError> {
        if question.visual {
            return Err(AnswerError::CannotSee {
                answerer: self.name(),
                question: question.text.clone(),
            });
        }
        let mut messages = vec![
            Message::system(
                "You answer one question about objects on a table in front of a robot. Answer with JSON {\"answer\": <one of the options, exactly as written>}.",
            ),
            Message::user(format!(
                "{}\nOptions: {}",
                question.text,
                question.options.join(", ")
            )),
        ];
        let first = self.ask(messages.clone(), question)?;
        if question.options.contains(&first) {
            return Ok(first);
        }
        messages.push(Message::assistant(json!({ "answer": first }).to_string()));
        messages.push(Message::user(format!(
            "{first:?} is not one of the options. Answer with exactly one of: {}.",
            question.options.join(", ")
        )));
        let second = self.ask(messages, question)?;
        if question.options.contains(&second) {
            Ok(second)
        } else {
            Err(AnswerError::OutsideOptions {
                answerer: self.name(),
                question: question.text.clone(),
                answer: second,
                options: question.options.clone(),
            })
        }
    }

    fn name(&self) -> String {
        self.model.name()
    }
}
