//! The VLM protocol: the structured queries the perception layer asks, the prompts they become,
//! and the model profile that says which coordinate convention the model's answers use.
//!
//! The prompts keep the structure of the paper's Qwen2.5-VL prompts (supplement, "Prompts used
//! for Qwen2.5 VL"): a binary presence question under a system prompt that demands a binary
//! answer (so the model cannot invent objects), a JSON list of `bbox_2d` boxes, a single point in
//! XML, and single-turn visual question answering with no chat history. The wording is ours.

use graspgraph_types::Frame;
use serde::{Deserialize, Serialize};

/// One question to a vision-language model about one image.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum VlmQuery {
    /// Is `object` in the image? The answer is 1 or 0.
    Presence {
        /// The object's name as the scene graph knows it.
        object: String,
    },
    /// Bounding boxes of the listed objects, as a JSON list of `{"bbox_2d": [...], "label": ...}`.
    Boxes {
        /// Names of the objects to outline.
        objects: Vec<String>,
    },
    /// One image point satisfying a free-text request (e.g. "a free spot between the apple and the
    /// yarn"), as `<points x1="..." y1="...">label</points>`.
    Point {
        /// What to point at.
        request: String,
    },
    /// A free question about the image, answered in text.
    Vqa {
        /// The question.
        question: String,
    },
}

impl VlmQuery {
    /// Short name of the query kind (`presence`, `boxes`, `point`, `vqa`), for file names and logs.
    pub fn kind(&self) -> &'static str {
        match self {
            VlmQuery::Presence { .. } => "presence",
            VlmQuery::Boxes { .. } => "boxes",
            VlmQuery::Point { .. } => "point",
            VlmQuery::Vqa { .. } => "vqa",
        }
    }

    /// The system and user prompts sent to a real model for this query.
    pub fn prompt(&self) -> Prompt {
        match self {
            VlmQuery::Presence { object } => Prompt {
                system: "Your answer is a single binary digit: 1 or 0. Write nothing else.".into(),
                user: format!(
                    "Is there {} in this image? Answer strictly in binary: 1 if you see it, 0 if you do not.",
                    readable(object)
                ),
            },
            VlmQuery::Boxes { objects } => Prompt {
                system: "Keep strictly to this output format, a JSON list with one entry per object:\n\
                         [{\"bbox_2d\": [integer, integer, integer, integer], \"label\": \"object_name\"},\n \
                         {\"bbox_2d\": [integer, integer, integer, integer], \"label\": \"object_name\"}]"
                    .into(),
                user: format!(
                    "Locate each of these objects: {}. Give the bounding box of every one of them in the JSON format, labelled with the names given.",
                    objects.join(", ")
                ),
            },
            VlmQuery::Point { request } => Prompt {
                system: "Keep strictly to the output format <points x1=\"x\" y1=\"y\">label</points> \
                         with exactly one coordinate. Nothing else."
                    .into(),
                user: format!(
                    "Point to {request}. Output exactly one coordinate in the XML format <points x1=\"x\" y1=\"y\">label</points>."
                ),
            },
            VlmQuery::Vqa { question } => Prompt {
                system: "Answer the question about the image briefly and directly.".into(),
                user: question.clone(),
            },
        }
    }
}

/// "red_onion" → "a red onion": how a node name reads in a question.
fn readable(name: &str) -> String {
    let words = name.replace(['_', '-'], " ");
    let article = if words.starts_with(['a', 'e', 'i', 'o', 'u']) {
        "an"
    } else {
        "a"
    };
    format!("{article} {words}")
}

/// The two messages of one single-turn query.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Prompt {
    /// The system prompt: the output format the answer must keep.
    pub system: String,
    /// The user prompt, sent together with the image.
    pub user: String,
}

/// How a model writes image coordinates in its answers.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "convention", rename_all = "snake_case")]
pub enum CoordinateConvention {
    /// Absolute pixels of the image after the processor's `smart_resize` (Qwen2.5-VL): each side
    /// rounded to a multiple of `factor`, the area kept within `[min_pixels, max_pixels]`.
    SmartResizedPixels {
        /// Side multiple (28 for Qwen2.5-VL: 14-pixel patches merged 2×2).
        factor: u32,
        /// Smallest area the processor allows.
        min_pixels: u64,
        /// Largest area the processor allows.
        max_pixels: u64,
    },
    /// Coordinates normalised to 0–1000 on both axes (Qwen2-VL, Qwen3-VL).
    Normalised1000,
}

/// What the perception layer needs to know about a model to read its answers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelProfile {
    /// Profile name, e.g. `qwen2.5-vl`.
    pub name: String,
    /// The coordinate convention of its boxes and points.
    pub coordinates: CoordinateConvention,
}

impl ModelProfile {
    /// Qwen2.5-VL with the processor's default limits (min 3,136, max 12,845,056 pixels).
    pub fn qwen2_5_vl() -> Self {
        Self {
            name: "qwen2.5-vl".into(),
            coordinates: CoordinateConvention::SmartResizedPixels {
                factor: 28,
                min_pixels: 3_136,
                max_pixels: 12_845_056,
            },
        }
    }

    /// Qwen2-VL: 0–1000 normalised coordinates.
    pub fn qwen2_vl() -> Self {
        Self {
            name: "qwen2-vl".into(),
            coordinates: CoordinateConvention::Normalised1000,
        }
    }

    /// Qwen3-VL: 0–1000 normalised coordinates.
    pub fn qwen3_vl() -> Self {
        Self {
            name: "qwen3-vl".into(),
            coordinates: CoordinateConvention::Normalised1000,
        }
    }

    /// The size (width, height) of the coordinate space the model answers in for an image of
    /// `width`×`height` pixels: the smart-resized size, or 1000×1000.
    pub fn answer_space(&self, width: u32, height: u32) -> (f64, f64) {
        match self.coordinates {
            CoordinateConvention::SmartResizedPixels {
                factor,
                min_pixels,
                max_pixels,
            } => {
                let (w, h) = smart_resize(width, height, factor, min_pixels, max_pixels);
                (f64::from(w), f64::from(h))
            }
            CoordinateConvention::Normalised1000 => (1000.0, 1000.0),
        }
    }

    /// Maps a point in the model's coordinates back to pixels of the original `width`×`height`
    /// image (`x·W/W_in`, `y·H/H_in`).
    pub fn to_image(&self, x: f64, y: f64, width: u32, height: u32) -> (f64, f64) {
        let (w_in, h_in) = self.answer_space(width, height);
        (x * f64::from(width) / w_in, y * f64::from(height) / h_in)
    }

    /// Maps a pixel of the original image to the model's coordinates (the inverse of
    /// [`ModelProfile::to_image`]); the simulator VLM writes its answers with it.
    pub fn from_image(&self, u: f64, v: f64, width: u32, height: u32) -> (f64, f64) {
        let (w_in, h_in) = self.answer_space(width, height);
        (u * w_in / f64::from(width), v * h_in / f64::from(height))
    }
}

/// Qwen2-VL's `smart_resize`: the (width, height) the processor resizes an image to. Each side is
/// rounded (half to even, as Python's `round`) to a multiple of `factor`; when the area leaves
/// `[min_pixels, max_pixels]` both sides are scaled by the same factor first.
///
/// ```
/// use graspgraph_perception::smart_resize;
/// assert_eq!(smart_resize(1944, 1200, 28, 3_136, 12_845_056), (1932, 1204));
/// assert_eq!(smart_resize(1944, 1200, 28, 3_136, 1280 * 28 * 28), (1260, 784));
/// ```
pub fn smart_resize(
    width: u32,
    height: u32,
    factor: u32,
    min_pixels: u64,
    max_pixels: u64,
) -> (u32, u32) {
    let f = f64::from(factor.max(1));
    let (w, h) = (f64::from(width.max(1)), f64::from(height.max(1)));
    let mut w_bar = (w / f).round_ties_even().max(1.0) * f;
    let mut h_bar = (h / f).round_ties_even().max(1.0) * f;
    let area = w_bar * h_bar;
    if area > max_pixels as f64 {
        let beta = (w * h / max_pixels as f64).sqrt();
        w_bar = ((w / beta / f).floor().max(1.0)) * f;
        h_bar = ((h / beta / f).floor().max(1.0)) * f;
    } else if area < min_pixels as f64 {
        let beta = (min_pixels as f64 / (w * h)).sqrt();
        w_bar = (w * beta / f).ceil() * f;
        h_bar = (h * beta / f).ceil() * f;
    }
    // Sides are whole multiples of `factor` and at most a few times the input: they fit in u32.
    (w_bar as u32, h_bar as u32)
}

/// Why a VLM gave no answer.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum VlmError {
    /// The model or its transport failed.
    #[error("the VLM '{model}' failed: {detail}")]
    Model {
        /// Which model.
        model: String,
        /// What went wrong.
        detail: String,
    },
    /// The image could not be encoded for the model.
    #[error("could not encode the camera image for the VLM: {0}")]
    Encode(String),
}

/// A vision-language model: answers one query about one frame with raw text, which the
/// perception layer parses with the model's [`ModelProfile`].
pub trait Vlm {
    /// How this model writes coordinates.
    fn profile(&self) -> &ModelProfile;

    /// Asks one question about one frame (no chat history) and returns the model's raw answer.
    ///
    /// # Errors
    /// [`VlmError`] when the model cannot be reached or the image cannot be sent.
    fn ask(&mut self, query: &VlmQuery, frame: &Frame) -> Result<String, VlmError>;
}

impl<V: Vlm + ?Sized> Vlm for Box<V> {
    fn profile(&self) -> &ModelProfile {
        (**self).profile()
    }

    fn ask(&mut self, query: &VlmQuery, frame: &Frame) -> Result<String, VlmError> {
        (**self).ask(query, frame)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn smart_resize_matches_the_processor_on_known_sizes() {
        assert_eq!(
            smart_resize(1944, 1200, 28, 3_136, 12_845_056),
            (1932, 1204)
        );
        assert_eq!(
            smart_resize(1944, 1200, 28, 3_136, 1280 * 28 * 28),
            (1260, 784)
        );
        assert_eq!(smart_resize(486, 300, 28, 3_136, 12_845_056), (476, 308));
        // Below min_pixels the image is scaled up.
        let (w, h) = smart_resize(20, 20, 28, 3_136, 12_845_056);
        assert!(u64::from(w) * u64::from(h) >= 3_136);
        assert_eq!((w % 28, h % 28), (0, 0));
    }

    #[test]
    fn coordinates_round_trip_through_each_profile() {
        for profile in [ModelProfile::qwen2_5_vl(), ModelProfile::qwen3_vl()] {
            let (x, y) = profile.from_image(1000.0, 333.0, 1944, 1200);
            let (u, v) = profile.to_image(x, y, 1944, 1200);
            assert!((u - 1000.0).abs() < 1e-9 && (v - 333.0).abs() < 1e-9);
        }
        let (x, _) = ModelProfile::qwen2_5_vl().from_image(1944.0, 0.0, 1944, 1200);
        assert!((x - 1932.0).abs() < 1e-9);
    }

    #[test]
    fn prompts_keep_the_paper_structure() {
        let p = VlmQuery::Presence {
            object: "red_onion".into(),
        }
        .prompt();
        assert!(p.user.contains("a red onion") && p.system.contains("1 or 0"));
        let b = VlmQuery::Boxes {
            objects: vec!["apple".into(), "lemon".into()],
        }
        .prompt();
        assert!(b.system.contains("bbox_2d") && b.user.contains("apple, lemon"));
        let pt = VlmQuery::Point {
            request: "the lemon".into(),
        }
        .prompt();
        assert!(pt.system.contains("<points") && pt.user.contains("the lemon"));
    }
}
