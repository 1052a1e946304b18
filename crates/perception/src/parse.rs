//! Parsers for what vision-language models really answer.
//!
//! Real answers wrap JSON in markdown code fences, add prose before and after, stop in the middle
//! of a list (token limits), swap box corners, quote numbers, or answer a point request with
//! `{"point_2d": [x, y]}` or `<points x y>` instead of the asked XML. Each parser takes what it can
//! use and maps coordinates from the model's convention ([`ModelProfile`]) to pixels of the
//! original image; anything else is a typed [`ParseError`] that quotes the answer, never a panic.

use crate::vlm::ModelProfile;
use regex::Regex;
use serde_json::Value;
use std::sync::LazyLock;

/// One bounding box a model gave, in pixels of the original image.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxDetection {
    /// The label the model wrote (empty when it wrote none).
    pub label: String,
    /// `[x_min, y_min, x_max, y_max]` in original-image pixels, clamped to the image.
    pub bbox_px: [f64; 4],
}

impl BoxDetection {
    /// Whether pixel (u, v) lies inside the box.
    pub fn contains(&self, u: f64, v: f64) -> bool {
        let [x0, y0, x1, y1] = self.bbox_px;
        u >= x0 && u <= x1 && v >= y0 && v <= y1
    }
}

/// Why a model's answer could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ParseError {
    /// A presence answer that is neither 1/0 nor yes/no.
    #[error("the VLM's presence answer is not binary (expected 1 or 0): \"{answer}\"")]
    NotBinary {
        /// The answer, shortened.
        answer: String,
    },
    /// No usable `bbox_2d` box in the answer.
    #[error("the VLM's answer holds no usable bounding box: \"{answer}\"")]
    NoBoxes {
        /// The answer, shortened.
        answer: String,
    },
    /// No point in the answer.
    #[error("the VLM's answer holds no point: \"{answer}\"")]
    NoPoint {
        /// The answer, shortened.
        answer: String,
    },
    /// A point outside the image the model was shown.
    #[error(
        "the VLM pointed at ({x}, {y}), outside its {width}x{height} image; ask again with a clearer request"
    )]
    OutsideImage {
        /// x in the model's coordinates.
        x: f64,
        /// y in the model's coordinates.
        y: f64,
        /// Width of the model's coordinate space.
        width: f64,
        /// Height of the model's coordinate space.
        height: f64,
    },
}

/// The answer shortened to 200 characters for an error message.
fn quote(answer: &str) -> String {
    let trimmed = answer.trim();
    match trimmed.char_indices().nth(200) {
        Some((end, _)) => format!("{}…", &trimmed[..end]),
        None => trimmed.to_string(),
    }
}

/// Reads a presence answer: `1`/`0`, `yes`/`no`, `true`/`false`, possibly fenced, quoted, followed
/// by prose ("Yes, there is…") or preceded by it ("Answer: 0").
pub fn parse_presence(answer: &str) -> Result<bool, ParseError> {
    let lower = answer.to_lowercase();
    let words: Vec<&str> = lower
        .split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty())
        .collect();
    let verdict = |word: &str| match word {
        "1" | "yes" | "true" => Some(true),
        "0" | "no" | "false" => Some(false),
        _ => None,
    };
    words
        .first()
        .and_then(|w| verdict(w))
        .or_else(|| words.last().and_then(|w| verdict(w)))
        .ok_or_else(|| ParseError::NotBinary {
            answer: quote(answer),
        })
}

/// Every complete top-level JSON object `{...}` in `text`, in order; a truncated last object is
/// skipped. Braces inside strings do not count.
fn json_objects(text: &str) -> Vec<Value> {
    let bytes = text.as_bytes();
    let mut objects = Vec::new();
    let mut start = None;
    let (mut depth, mut in_string, mut escaped) = (0usize, false, false);
    for (i, &b) in bytes.iter().enumerate() {
        if in_string {
            match b {
                _ if escaped => escaped = false,
                b'\\' => escaped = true,
                b'"' => in_string = false,
                _ => {}
            }
            continue;
        }
        match b {
            b'"' if depth > 0 => in_string = true,
            b'{' => {
                if depth == 0 {
                    start = Some(i);
                }
                depth += 1;
            }
            b'}' if depth > 0 => {
                depth -= 1;
                if depth == 0
                    && let Some(s) = start.take()
                    && let Ok(value) = serde_json::from_str::<Value>(&text[s..=i])
                {
                    objects.push(value);
                }
            }
            _ => {}
        }
    }
    objects
}

/// A JSON number or a numeric string.
fn number(value: &Value) -> Option<f64> {
    match value {
        Value::Number(n) => n.as_f64(),
        Value::String(s) => s.trim().parse().ok(),
        _ => None,
    }
    .filter(|x: &f64| x.is_finite())
}

/// The first array under one of `keys` holding exactly `n` numbers.
fn numbers_under<const N: usize>(object: &Value, keys: &[&str]) -> Option<[f64; N]> {
    keys.iter().find_map(|key| {
        let items = object.get(key)?.as_array()?;
        if items.len() != N {
            return None;
        }
        let mut out = [0.0; N];
        for (slot, item) in out.iter_mut().zip(items) {
            *slot = number(item)?;
        }
        Some(out)
    })
}

const BOX_KEYS: &[&str] = &["bbox_2d", "bbox", "box_2d", "box"];
const POINT_KEYS: &[&str] = &["point_2d", "point"];

/// Reads a box answer (`[{"bbox_2d": [x1, y1, x2, y2], "label": "..."}, ...]`, in whatever
/// wrapping) into boxes in pixels of the `width`×`height` original image. Corners are sorted,
/// boxes are clamped to the image, empty boxes are dropped.
pub fn parse_boxes(
    answer: &str,
    profile: &ModelProfile,
    width: u32,
    height: u32,
) -> Result<Vec<BoxDetection>, ParseError> {
    let (w, h) = (f64::from(width), f64::from(height));
    let boxes: Vec<BoxDetection> = json_objects(answer)
        .iter()
        .filter_map(|object| {
            let [x1, y1, x2, y2] = numbers_under::<4>(object, BOX_KEYS)?;
            let (u1, v1) = profile.to_image(x1, y1, width, height);
            let (u2, v2) = profile.to_image(x2, y2, width, height);
            let bbox_px = [
                u1.min(u2).clamp(0.0, w),
                v1.min(v2).clamp(0.0, h),
                u1.max(u2).clamp(0.0, w),
                v1.max(v2).clamp(0.0, h),
            ];
            let label = object
                .get("label")
                .and_then(Value::as_str)
                .unwrap_or_default()
                .trim()
                .to_string();
            (bbox_px[2] > bbox_px[0] && bbox_px[3] > bbox_px[1])
                .then_some(BoxDetection { label, bbox_px })
        })
        .collect();
    if boxes.is_empty() {
        return Err(ParseError::NoBoxes {
            answer: quote(answer),
        });
    }
    Ok(boxes)
}

/// `<points x1="12" y1="34" ...>`, `<point x="12" y="34">`, `<points 12 34>`: the opening tag.
static POINT_TAG: LazyLock<Regex> = LazyLock::new(|| {
    // A constant pattern, exercised by the tests: it compiles.
    Regex::new(r"(?i)<\s*points?\b([^>]*)>").expect("constant regex")
});
/// `x1="12.5"` or `x=12` inside a tag.
static X_ATTR: LazyLock<Regex> = LazyLock::new(|| {
    Regex::new(r#"(?i)\bx1?\s*=\s*["']?\s*(-?\d+(?:\.\d+)?)"#).expect("constant regex")
});
static Y_ATTR: LazyLock<Regex> = LazyLock::new(|| {
    Regex::new(r#"(?i)\by1?\s*=\s*["']?\s*(-?\d+(?:\.\d+)?)"#).expect("constant regex")
});
/// Any number.
static NUMBER: LazyLock<Regex> =
    LazyLock::new(|| Regex::new(r"-?\d+(?:\.\d+)?").expect("constant regex"));
/// A bare pair `[12, 34]` or `(12, 34)`.
static PAIR: LazyLock<Regex> = LazyLock::new(|| {
    Regex::new(r"[\[\(]\s*(-?\d+(?:\.\d+)?)\s*,\s*(-?\d+(?:\.\d+)?)\s*[\]\)]")
        .expect("constant regex")
});

/// The first point in the answer, in the model's own coordinates.
fn raw_point(answer: &str) -> Option<(f64, f64)> {
    let parse = |m: Option<regex::Match>| m.and_then(|m| m.as_str().parse::<f64>().ok());
    if let Some(tag) = POINT_TAG.captures(answer).and_then(|c| c.get(1)) {
        let attrs = tag.as_str();
        let x = parse(X_ATTR.captures(attrs).and_then(|c| c.get(1)));
        let y = parse(Y_ATTR.captures(attrs).and_then(|c| c.get(1)));
        if let (Some(x), Some(y)) = (x, y) {
            return Some((x, y));
        }
        let mut numbers = NUMBER.find_iter(attrs).filter_map(|m| parse(Some(m)));
        if let (Some(x), Some(y)) = (numbers.next(), numbers.next()) {
            return Some((x, y));
        }
    }
    let objects = json_objects(answer);
    if let Some([x, y]) = objects
        .iter()
        .find_map(|o| numbers_under::<2>(o, POINT_KEYS))
    {
        return Some((x, y));
    }
    // A box where a point was asked for: its centre.
    if let Some([x1, y1, x2, y2]) = objects.iter().find_map(|o| numbers_under::<4>(o, BOX_KEYS)) {
        return Some(((x1 + x2) / 2.0, (y1 + y2) / 2.0));
    }
    PAIR.captures(answer)
        .and_then(|c| Some((parse(c.get(1))?, parse(c.get(2))?)))
}

/// Reads a point answer into a pixel `[u, v]` of the `width`×`height` original image.
pub fn parse_point(
    answer: &str,
    profile: &ModelProfile,
    width: u32,
    height: u32,
) -> Result<[f64; 2], ParseError> {
    let (x, y) = raw_point(answer).ok_or_else(|| ParseError::NoPoint {
        answer: quote(answer),
    })?;
    let (w_in, h_in) = profile.answer_space(width, height);
    // A point just past the border (rounding) is clamped; one far outside is an error.
    let slack = 0.02;
    if x < -slack * w_in
        || y < -slack * h_in
        || x > (1.0 + slack) * w_in
        || y > (1.0 + slack) * h_in
    {
        return Err(ParseError::OutsideImage {
            x,
            y,
            width: w_in,
            height: h_in,
        });
    }
    let (u, v) = profile.to_image(x, y, width, height);
    let max_u = f64::from(width.max(1)) - 1.0;
    let max_v = f64::from(height.max(1)) - 1.0;
    Ok([u.clamp(0.0, max_u), v.clamp(0.0, max_v)])
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const W: u32 = 1944;
    const H: u32 = 1200;

    fn q25() -> ModelProfile {
        ModelProfile::qwen2_5_vl()
    }

    #[test]
    fn presence_reads_digits_words_and_prose() {
        for (answer, expected) in [
            ("1", true),
            ("0", false),
            (" 1.\n", true),
            ("Yes", true),
            ("no", false),
            ("`1`", true),
            ("```\n0\n```", false),
            ("Yes, there is a lemon on the left.", true),
            ("Answer: 0", false),
            ("\"1\"", true),
            ("True", true),
        ] {
            assert_eq!(parse_presence(answer), Ok(expected), "answer {answer:?}");
        }
        for garbage in ["", "maybe", "10", "I am not sure what you mean", "🍋"] {
            assert!(
                matches!(parse_presence(garbage), Err(ParseError::NotBinary { .. })),
                "{garbage:?}"
            );
        }
    }

    #[test]
    fn boxes_survive_fences_prose_swapped_corners_and_truncation() {
        let answer = "Sure! Here are the boxes:\n```json\n[\n  {\"bbox_2d\": [120, 300, 80, 200], \"label\": \"apple\"},\n  {\"bbox_2d\": [\"500\", 40, 560, 90], \"label\": \"lemon\"},\n  {\"bbox_2d\": [700, 700, 7";
        let boxes = parse_boxes(answer, &q25(), W, H).expect("two complete boxes");
        assert_eq!(boxes.len(), 2);
        assert_eq!(boxes[0].label, "apple");
        let [x0, y0, x1, y1] = boxes[0].bbox_px;
        // Corners sorted, then mapped from the 1932×1204 resized image to 1944×1200.
        assert!((x0 - 80.0 * 1944.0 / 1932.0).abs() < 1e-9);
        assert!((y0 - 200.0 * 1200.0 / 1204.0).abs() < 1e-9);
        assert!(x1 > x0 && y1 > y0);
        assert_eq!(boxes[1].label, "lemon");
    }

    #[test]
    fn boxes_in_normalised_coordinates_map_to_the_whole_image() {
        let boxes = parse_boxes(
            r#"{"bbox_2d": [0, 0, 1000, 500], "label": "table"}"#,
            &ModelProfile::qwen3_vl(),
            W,
            H,
        )
        .expect("one box");
        assert_eq!(boxes[0].bbox_px, [0.0, 0.0, 1944.0, 600.0]);
    }

    #[test]
    fn boxes_reject_garbage_and_empty_boxes() {
        for garbage in [
            "",
            "I cannot see any of those objects.",
            "[]",
            r#"[{"bbox_2d": [1, 2, 3], "label": "x"}]"#,
            r#"[{"bbox_2d": [5, 5, 5, 9], "label": "flat"}]"#,
            r#"{"bbox_2d": [1, 2, 3, {"a": 1}]}"#,
            "{{{{",
        ] {
            assert!(
                matches!(
                    parse_boxes(garbage, &q25(), W, H),
                    Err(ParseError::NoBoxes { .. })
                ),
                "{garbage:?}"
            );
        }
    }

    #[test]
    fn points_in_every_shape_models_send() {
        let expect = |answer: &str, x: f64, y: f64| {
            let [u, v] = parse_point(answer, &q25(), W, H).expect(answer);
            let (eu, ev) = q25().to_image(x, y, W, H);
            assert!((u - eu).abs() < 1e-9 && (v - ev).abs() < 1e-9, "{answer}");
        };
        expect(
            r#"<points x1="412" y1="300" alt="free spot">free spot</points>"#,
            412.0,
            300.0,
        );
        expect(r#"<point x="10.5" y="20">lemon</point>"#, 10.5, 20.0);
        expect("<points 120 340>lemon</points>", 120.0, 340.0);
        expect(
            "```json\n{\"point_2d\": [77, 88], \"label\": \"spot\"}\n```",
            77.0,
            88.0,
        );
        expect(
            r#"[{"bbox_2d": [10, 20, 30, 40], "label": "knob"}]"#,
            20.0,
            30.0,
        );
        expect("The point is at (640, 480).", 640.0, 480.0);
    }

    #[test]
    fn points_outside_the_image_or_missing_are_errors() {
        assert!(matches!(
            parse_point("<points x1=\"5000\" y1=\"10\">x</points>", &q25(), W, H),
            Err(ParseError::OutsideImage { .. })
        ));
        for garbage in [
            "",
            "I cannot tell where that is.",
            "<points>none</points>",
            "x=1",
        ] {
            assert!(
                matches!(
                    parse_point(garbage, &q25(), W, H),
                    Err(ParseError::NoPoint { .. })
                ),
                "{garbage:?}"
            );
        }
    }

    proptest! {
        #[test]
        fn formatted_boxes_parse_back_inside_the_image(
            coords in proptest::collection::vec((0u32..1932, 0u32..1204, 0u32..1932, 0u32..1204), 1..6),
            cut in 0usize..400,
            prose in "[a-zA-Z .,!]{0,40}",
        ) {
            let items: Vec<String> = coords
                .iter()
                .enumerate()
                .map(|(i, (a, b, c, d))| format!(r#"{{"bbox_2d": [{a}, {b}, {c}, {d}], "label": "obj_{i}"}}"#))
                .collect();
            let full = format!("{prose}\n```json\n[{}]\n```", items.join(",\n"));
            let truncated = &full[..full.len().saturating_sub(cut)];
            if let Ok(boxes) = parse_boxes(truncated, &q25(), W, H) {
                for b in &boxes {
                    let [x0, y0, x1, y1] = b.bbox_px;
                    prop_assert!(0.0 <= x0 && x0 < x1 && x1 <= f64::from(W));
                    prop_assert!(0.0 <= y0 && y0 < y1 && y1 <= f64::from(H));
                }
            }
            let non_empty = coords.iter().filter(|(a, b, c, d)| a != c && b != d).count();
            if cut == 0 {
                prop_assert_eq!(parse_boxes(&full, &q25(), W, H).map(|b| b.len()).unwrap_or(0), non_empty);
            }
        }

        #[test]
        fn formatted_points_parse_back(x in 0u32..1932, y in 0u32..1204) {
            let [u, v] = parse_point(&format!(r#"<points x1="{x}" y1="{y}">spot</points>"#), &q25(), W, H)
                .expect("well-formed point");
            let (eu, ev) = q25().to_image(f64::from(x), f64::from(y), W, H);
            prop_assert!((u - eu.min(f64::from(W) - 1.0)).abs() < 1e-9);
            prop_assert!((v - ev.min(f64::from(H) - 1.0)).abs() < 1e-9);
        }
    }
}
