//! A node of the scene graph and its JSON form.
//!
//! A node is an object, a container or a place (`workspace`, `table`, `large_box`, a waypoint).
//! In the paper's JSON format a node is an object of attributes under its name; the five standard
//! attributes come first, in the paper's order, followed by any attributes a user added, which are
//! kept as they are.

use indexmap::IndexMap;
use serde_json::{Map, Value};

use crate::error::ValidationError;

/// Name of the `affordance` attribute.
pub const AFFORDANCE: &str = "affordance";
/// Name of the `contains` attribute.
pub const CONTAINS: &str = "contains";
/// Name of the `position_in_cartesian_space` attribute.
pub const POSITION_IN_CARTESIAN_SPACE: &str = "position_in_cartesian_space";
/// Name of the `things_to_know` attribute.
pub const THINGS_TO_KNOW: &str = "things_to_know";
/// Name of the `coordinates` attribute.
pub const COORDINATES: &str = "coordinates";
/// The standard attributes, in the order the paper writes them.
pub const STANDARD_ATTRIBUTES: [&str; 5] = [
    AFFORDANCE,
    CONTAINS,
    POSITION_IN_CARTESIAN_SPACE,
    THINGS_TO_KNOW,
    COORDINATES,
];

/// One node of the scene graph.
#[derive(Debug, Clone, PartialEq)]
pub struct Node {
    /// Unique name, the node's key in the JSON document (`orange`, `large_box`).
    pub name: String,
    /// What can be done with it (`pickable`, `edible`, `fixed in space`).
    pub affordance: Vec<String>,
    /// Names of the nodes directly inside it, in order.
    pub contains: Vec<String>,
    /// Free text on where it is (`centroid_can_be_obtained`, `inside large_box`).
    pub position_in_cartesian_space: String,
    /// Free text for the models (`A small, round, orange-colored fruit.`).
    pub things_to_know: String,
    /// Centroid `[x, y, z]` in metres in the robot's base frame (z up); `None` (`[]` in JSON) when
    /// unknown.
    pub coordinates: Option<[f64; 3]>,
    /// Attributes beyond the standard five, kept and written back in their order.
    pub extra: IndexMap<String, Value>,
}

impl Node {
    /// A node with the given name and every attribute empty.
    pub fn new(name: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            affordance: Vec::new(),
            contains: Vec::new(),
            position_in_cartesian_space: String::new(),
            things_to_know: String::new(),
            coordinates: None,
            extra: IndexMap::new(),
        }
    }

    /// The node's attributes as a JSON object in the paper's format.
    pub fn to_json(&self) -> Value {
        let mut object = Map::new();
        object.insert(AFFORDANCE.into(), Value::from(self.affordance.clone()));
        object.insert(CONTAINS.into(), Value::from(self.contains.clone()));
        object.insert(
            POSITION_IN_CARTESIAN_SPACE.into(),
            Value::from(self.position_in_cartesian_space.clone()),
        );
        object.insert(
            THINGS_TO_KNOW.into(),
            Value::from(self.things_to_know.clone()),
        );
        object.insert(
            COORDINATES.into(),
            self.coordinates.map_or(Value::Array(Vec::new()), |c| {
                c.iter().map(|&x| Value::from(x)).collect()
            }),
        );
        for (key, value) in &self.extra {
            object.insert(key.clone(), value.clone());
        }
        Value::Object(object)
    }

    /// Reads a node from its JSON attributes, strictly: the paper's types only. A missing standard
    /// attribute is left empty. Returns the node (with the readable parts) and every problem found.
    pub fn from_json(name: &str, value: &Value) -> (Self, Vec<ValidationError>) {
        let mut node = Node::new(name);
        let mut errors = Vec::new();
        let Value::Object(object) = value else {
            errors.push(ValidationError::NodeNotAnObject {
                node: name.to_owned(),
                found: json_type(value),
            });
            return (node, errors);
        };
        for (key, value) in object {
            match key.as_str() {
                AFFORDANCE => node.affordance = string_list(name, key, value, &mut errors),
                CONTAINS => node.contains = string_list(name, key, value, &mut errors),
                POSITION_IN_CARTESIAN_SPACE => {
                    node.position_in_cartesian_space = string(name, key, value, &mut errors);
                }
                THINGS_TO_KNOW => node.things_to_know = string(name, key, value, &mut errors),
                COORDINATES => match coordinates_from_json(value) {
                    Ok(coordinates) => node.coordinates = coordinates,
                    Err(reason) => errors.push(ValidationError::InvalidCoordinates {
                        node: name.to_owned(),
                        reason,
                    }),
                },
                _ => {
                    node.extra.insert(key.clone(), value.clone());
                }
            }
        }
        (node, errors)
    }

    /// Every attribute name of this node: the standard five, then the extra ones.
    pub fn attribute_names(&self) -> Vec<String> {
        STANDARD_ATTRIBUTES
            .iter()
            .map(|s| (*s).to_owned())
            .chain(self.extra.keys().cloned())
            .collect()
    }
}

/// Reads `coordinates` as stored in a file: `[]` or `null` is unknown, else three finite numbers.
fn coordinates_from_json(value: &Value) -> Result<Option<[f64; 3]>, String> {
    match value {
        Value::Null => Ok(None),
        Value::Array(items) if items.is_empty() => Ok(None),
        Value::Array(items) if items.len() != 3 => {
            Err(format!("found a list of {} elements", items.len()))
        }
        Value::Array(items) => {
            let mut xyz = [0.0; 3];
            for (slot, item) in xyz.iter_mut().zip(items) {
                *slot = item
                    .as_f64()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| format!("found the element {item}"))?;
            }
            Ok(Some(xyz))
        }
        other => Err(format!("found {}", json_type(other))),
    }
}

fn string(node: &str, field: &str, value: &Value, errors: &mut Vec<ValidationError>) -> String {
    match value {
        Value::String(s) => s.clone(),
        other => {
            errors.push(ValidationError::WrongType {
                node: node.to_owned(),
                field: field.to_owned(),
                expected: "a string",
                found: json_type(other).to_owned(),
            });
            String::new()
        }
    }
}

fn string_list(
    node: &str,
    field: &str,
    value: &Value,
    errors: &mut Vec<ValidationError>,
) -> Vec<String> {
    let wrong = |found: String| ValidationError::WrongType {
        node: node.to_owned(),
        field: field.to_owned(),
        expected: "a list of strings",
        found,
    };
    let Value::Array(items) = value else {
        errors.push(wrong(json_type(value).to_owned()));
        return Vec::new();
    };
    let mut strings = Vec::with_capacity(items.len());
    for item in items {
        match item {
            Value::String(s) => strings.push(s.clone()),
            other => errors.push(wrong(format!("the element {other}"))),
        }
    }
    strings
}

/// The JSON type of a value, for messages.
pub(crate) fn json_type(value: &Value) -> &'static str {
    match value {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "a list",
        Value::Object(_) => "an object",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn json_round_trip_keeps_extra_attributes_in_order() {
        let value = json!({
            "affordance": ["pickable"], "contains": [], "position_in_cartesian_space": "p",
            "things_to_know": "t", "coordinates": [0.1, -0.2, 0.3], "zeta": 1, "alpha": {"k": [2]}
        });
        let (node, errors) = Node::from_json("cup", &value);
        assert!(errors.is_empty());
        assert_eq!(node.coordinates, Some([0.1, -0.2, 0.3]));
        assert_eq!(node.extra.keys().collect::<Vec<_>>(), vec!["zeta", "alpha"]);
        assert_eq!(node.to_json(), value);
    }

    #[test]
    fn wrong_types_name_node_and_field() {
        let (_, errors) = Node::from_json(
            "cup",
            &json!({"affordance": "pickable", "contains": [1], "things_to_know": 3}),
        );
        assert_eq!(errors.len(), 3);
        assert!(
            matches!(&errors[0], ValidationError::WrongType { node, field, .. } if node == "cup" && field == "affordance")
        );
        assert!(
            matches!(&errors[1], ValidationError::WrongType { field, .. } if field == "contains")
        );
        assert!(
            matches!(&errors[2], ValidationError::WrongType { field, .. } if field == "things_to_know")
        );
    }

    #[test]
    fn coordinates_must_be_empty_or_three_numbers() {
        for bad in [
            json!([1.0, 2.0]),
            json!([1, "2", 3]),
            json!("1,2,3"),
            json!([1, 2, 3, 4]),
        ] {
            let (_, errors) = Node::from_json("cup", &json!({ "coordinates": bad }));
            assert!(
                matches!(errors.as_slice(), [ValidationError::InvalidCoordinates { node, .. }] if node == "cup"),
                "{bad}: {errors:?}"
            );
        }
        let (node, errors) = Node::from_json("cup", &json!({ "coordinates": [] }));
        assert!(errors.is_empty());
        assert_eq!(node.coordinates, None);
    }
}
