//! Reading tool arguments in the forms models actually send.
//!
//! Models write the same value many ways: a list or a comma-separated string, `null`, `[]` or
//! `"None"` for nothing, numbers as strings. These functions accept every form whose meaning is
//! unambiguous and return the description of what was expected otherwise; the edit functions
//! turn that into an error naming the node and field.

use serde_json::Value;

/// Expected form of a list attribute, for error messages.
pub const EXPECTED_LIST: &str =
    "a list of strings such as [\"a\", \"b\"], one string, or null/[]/\"None\" for none";
/// Expected form of a text attribute, for error messages.
pub const EXPECTED_TEXT: &str = "a string";
/// Expected form of coordinates, for error messages.
pub const EXPECTED_COORDINATES: &str = "[x, y, z] with three finite numbers in metres (numbers or numeric strings), or null/[]/\"None\" when unknown";

/// Whether a string means "nothing" (`""`, `None`, `null`, `[]`, any case).
fn is_none_word(text: &str) -> bool {
    let text = text.trim();
    text.is_empty()
        || text == "[]"
        || text.eq_ignore_ascii_case("none")
        || text.eq_ignore_ascii_case("null")
}

/// A list of strings: a JSON list of strings, a string holding a JSON list, a comma-separated
/// string or a single string; `null`, `[]` and none-words give an empty list, and none-word
/// elements are dropped. Elements are trimmed.
pub fn string_list(value: &Value) -> Result<Vec<String>, &'static str> {
    match value {
        Value::Null => Ok(Vec::new()),
        Value::String(text) if is_none_word(text) => Ok(Vec::new()),
        Value::String(text) if text.trim_start().starts_with('[') => {
            let inner: Value = serde_json::from_str(text).map_err(|_| EXPECTED_LIST)?;
            if inner.is_array() {
                string_list(&inner)
            } else {
                Err(EXPECTED_LIST)
            }
        }
        Value::String(text) => Ok(text
            .split(',')
            .map(str::trim)
            .filter(|item| !is_none_word(item))
            .map(str::to_owned)
            .collect()),
        Value::Array(items) => {
            let mut out = Vec::with_capacity(items.len());
            for item in items {
                match item {
                    Value::String(text) if is_none_word(text) => {}
                    Value::String(text) => out.push(text.trim().to_owned()),
                    Value::Null => {}
                    _ => return Err(EXPECTED_LIST),
                }
            }
            Ok(out)
        }
        _ => Err(EXPECTED_LIST),
    }
}

/// Free text: a string as it is; a number or boolean as written; `null` as `"None"`, the word the
/// paper's graphs use for nothing.
pub fn text(value: &Value) -> Result<String, &'static str> {
    match value {
        Value::String(text) => Ok(text.clone()),
        Value::Null => Ok("None".to_owned()),
        Value::Number(number) => Ok(number.to_string()),
        Value::Bool(flag) => Ok(flag.to_string()),
        _ => Err(EXPECTED_TEXT),
    }
}

/// Coordinates in metres: `[x, y, z]` of numbers or numeric strings, a string such as
/// `"[0.1, 0.2, 0.3]"`, `"(0.1, 0.2, 0.3)"` or `"0.1 0.2 0.3"`, or an object `{"x", "y", "z"}`;
/// `null`, `[]` and none-words mean unknown. Every number must be finite.
pub fn coordinates(value: &Value) -> Result<Option<[f64; 3]>, &'static str> {
    let numbers: Vec<f64> = match value {
        Value::Null => return Ok(None),
        Value::String(text) if is_none_word(text) => return Ok(None),
        Value::String(text) => {
            let inner = text
                .trim()
                .trim_start_matches(['[', '('])
                .trim_end_matches([']', ')']);
            inner
                .split(|c: char| c == ',' || c.is_whitespace())
                .filter(|part| !part.is_empty())
                .map(parse_number)
                .collect::<Option<_>>()
                .ok_or(EXPECTED_COORDINATES)?
        }
        Value::Array(items) if items.is_empty() => return Ok(None),
        Value::Array(items) => items
            .iter()
            .map(number)
            .collect::<Option<_>>()
            .ok_or(EXPECTED_COORDINATES)?,
        Value::Object(object) => ["x", "y", "z"]
            .iter()
            .map(|axis| object.get(*axis).and_then(number))
            .collect::<Option<_>>()
            .filter(|_: &Vec<f64>| object.len() == 3)
            .ok_or(EXPECTED_COORDINATES)?,
        _ => return Err(EXPECTED_COORDINATES),
    };
    match numbers.as_slice() {
        &[x, y, z] if numbers.iter().all(|n| n.is_finite()) => Ok(Some([x, y, z])),
        _ => Err(EXPECTED_COORDINATES),
    }
}

fn number(value: &Value) -> Option<f64> {
    match value {
        Value::Number(n) => n.as_f64(),
        Value::String(text) => parse_number(text),
        _ => None,
    }
}

fn parse_number(text: &str) -> Option<f64> {
    text.trim().parse::<f64>().ok().filter(|x| x.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn lists_in_every_form_models_send() {
        let pair = vec!["pickable".to_owned(), "edible".to_owned()];
        for value in [
            json!(["pickable", "edible"]),
            json!("pickable, edible"),
            json!("[\"pickable\", \"edible\"]"),
            json!([" pickable", "edible ", "None"]),
        ] {
            assert_eq!(string_list(&value), Ok(pair.clone()), "{value}");
        }
        for none in [
            json!(null),
            json!([]),
            json!("None"),
            json!(["None"]),
            json!(""),
        ] {
            assert_eq!(string_list(&none), Ok(Vec::new()), "{none}");
        }
        assert_eq!(string_list(&json!("apple")), Ok(vec!["apple".to_owned()]));
        for bad in [
            json!(3),
            json!({"a": 1}),
            json!([1, 2]),
            json!("[1, 2]"),
            json!("[oops"),
        ] {
            assert_eq!(string_list(&bad), Err(EXPECTED_LIST), "{bad}");
        }
    }

    #[test]
    fn coordinates_in_every_form_models_send() {
        let xyz = Some([0.1, -0.2, 0.3]);
        for value in [
            json!([0.1, -0.2, 0.3]),
            json!(["0.1", "-0.2", "0.3"]),
            json!("[0.1, -0.2, 0.3]"),
            json!("(0.1, -0.2, 0.3)"),
            json!("0.1 -0.2 0.3"),
            json!({"x": 0.1, "y": "-0.2", "z": 0.3}),
        ] {
            assert_eq!(coordinates(&value), Ok(xyz), "{value}");
        }
        for none in [
            json!(null),
            json!([]),
            json!("None"),
            json!("[]"),
            json!(""),
        ] {
            assert_eq!(coordinates(&none), Ok(None), "{none}");
        }
        for bad in [
            json!([0.1, 0.2]),
            json!([0.1, 0.2, 0.3, 0.4]),
            json!(["a", "b", "c"]),
            json!("near the apple"),
            json!("[1e999, 0, 0]"),
            json!(["NaN", 0, 0]),
            json!({"x": 1, "y": 2}),
            json!({"x": 1, "y": 2, "z": 3, "w": 4}),
            json!(true),
        ] {
            assert_eq!(coordinates(&bad), Err(EXPECTED_COORDINATES), "{bad}");
        }
    }

    #[test]
    fn text_accepts_scalars_only() {
        assert_eq!(
            text(&json!("inside large_box")).as_deref(),
            Ok("inside large_box")
        );
        assert_eq!(text(&json!(null)).as_deref(), Ok("None"));
        assert_eq!(text(&json!(2)).as_deref(), Ok("2"));
        assert_eq!(text(&json!(["a"])), Err(EXPECTED_TEXT));
    }
}
