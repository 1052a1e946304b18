//! JSON parsing that reports duplicate keys.
//!
//! `serde_json::Value` silently keeps the last of two equal keys, which would hide a node that a
//! user wrote twice. This module parses into a `Value` with a visitor that records every duplicate
//! key with the dotted path of the object holding it, keeps the first occurrence, and goes on, so
//! that all problems of a document are reported together. Nesting depth is bounded by
//! serde_json's recursion limit, so no input can overflow the stack.

use std::cell::RefCell;
use std::fmt;

use serde::de::{self, DeserializeSeed, MapAccess, SeqAccess, Visitor};
use serde_json::{Map, Value};

/// A key found twice in one object.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Duplicate {
    /// Dotted path of the object holding the key (`""` for the top level).
    pub path: String,
    /// The key.
    pub key: String,
}

/// Parses `text`, returning the value (first occurrence of each key kept) and every duplicate.
pub(crate) fn parse(text: &str) -> Result<(Value, Vec<Duplicate>), serde_json::Error> {
    let duplicates = RefCell::new(Vec::new());
    let mut deserializer = serde_json::Deserializer::from_str(text);
    let value = StrictSeed {
        path: String::new(),
        duplicates: &duplicates,
    }
    .deserialize(&mut deserializer)?;
    deserializer.end()?;
    Ok((value, duplicates.into_inner()))
}

struct StrictSeed<'a> {
    path: String,
    duplicates: &'a RefCell<Vec<Duplicate>>,
}

impl StrictSeed<'_> {
    fn child(&self, segment: &str) -> Self {
        let path = if self.path.is_empty() {
            segment.to_owned()
        } else {
            format!("{}.{segment}", self.path)
        };
        StrictSeed {
            path,
            duplicates: self.duplicates,
        }
    }
}

impl<'de> DeserializeSeed<'de> for StrictSeed<'_> {
    type Value = Value;

    fn deserialize<D: de::Deserializer<'de>>(self, deserializer: D) -> Result<Value, D::Error> {
        deserializer.deserialize_any(self)
    }
}

impl<'de> Visitor<'de> for StrictSeed<'_> {
    type Value = Value;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("any JSON value")
    }

    fn visit_bool<E>(self, v: bool) -> Result<Value, E> {
        Ok(Value::Bool(v))
    }

    fn visit_i64<E>(self, v: i64) -> Result<Value, E> {
        Ok(Value::from(v))
    }

    fn visit_u64<E>(self, v: u64) -> Result<Value, E> {
        Ok(Value::from(v))
    }

    fn visit_f64<E>(self, v: f64) -> Result<Value, E> {
        // serde_json never yields a non-finite number from text; `from_f64` maps one to null anyway.
        Ok(serde_json::Number::from_f64(v).map_or(Value::Null, Value::Number))
    }

    fn visit_str<E>(self, v: &str) -> Result<Value, E> {
        Ok(Value::String(v.to_owned()))
    }

    fn visit_string<E>(self, v: String) -> Result<Value, E> {
        Ok(Value::String(v))
    }

    fn visit_unit<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }

    fn visit_none<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Value, A::Error> {
        let mut items = Vec::new();
        while let Some(item) = seq.next_element_seed(self.child(&items.len().to_string()))? {
            items.push(item);
        }
        Ok(Value::Array(items))
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Value, A::Error> {
        let mut object = Map::new();
        while let Some(key) = map.next_key::<String>()? {
            let value = map.next_value_seed(self.child(&key))?;
            if object.contains_key(&key) {
                self.duplicates.borrow_mut().push(Duplicate {
                    path: self.path.clone(),
                    key,
                });
            } else {
                object.insert(key, value);
            }
        }
        Ok(Value::Object(object))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reports_duplicates_at_every_depth_and_keeps_the_first() {
        let (value, duplicates) =
            parse(r#"{"a": {"x": 1, "x": 2}, "b": [{"y": 1, "y": 3}], "a": 5}"#)
                .expect("valid JSON");
        assert_eq!(value["a"]["x"], 1);
        assert_eq!(
            duplicates,
            vec![
                Duplicate {
                    path: "a".into(),
                    key: "x".into()
                },
                Duplicate {
                    path: "b.0".into(),
                    key: "y".into()
                },
                Duplicate {
                    path: String::new(),
                    key: "a".into()
                },
            ]
        );
    }

    #[test]
    fn deep_nesting_is_an_error_not_a_crash() {
        let text = "[".repeat(100_000);
        assert!(parse(&text).is_err());
    }

    #[test]
    fn trailing_garbage_is_an_error() {
        assert!(parse("{} x").is_err());
    }
}
