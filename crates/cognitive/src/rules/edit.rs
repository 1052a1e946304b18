//! The scene-graph tools: `add_object_to_scenegraph` and `edit_scenegraph` change the graph
//! with its own edit semantics (and its refusals); they never move a body. Writing coordinates
//! makes a node fresh: a point query's or an AprilTag reading's result, or literal numbers.

use serde_json::{Map, Value, json};

use graspgraph_scene_graph::coerce;
use graspgraph_types::ToolName;

use super::args::{self, symbolic_arguments, symbolic_value};
use super::state::{
    CoordinateSource, Effects, Localisation, SYMBOLIC_POINT, StepValue, SymbolicState, effects,
};
use crate::plan::step_references;
use crate::violation::Violation;

impl SymbolicState {
    pub(super) fn add_object(
        &mut self,
        args: &Map<String, Value>,
        at_step: usize,
    ) -> Result<Effects, Violation> {
        let tool = ToolName::AddObjectToScenegraph;
        let name = args::name(tool, args, "object_name")?;
        let mut resolved = symbolic_arguments(args, self);
        // Unexpected arguments were reported by `run`; the graph gets the ones it takes.
        resolved
            .retain(|key, _| graspgraph_scene_graph::ADD_OBJECT_ARGUMENTS.contains(&key.as_str()));
        let localisation = match args.get("coordinates") {
            Some(value) => {
                let (graph_value, localisation) =
                    self.coordinate_update(tool, value, &name, false, at_step)?;
                resolved.insert("coordinates".to_owned(), graph_value);
                localisation
            }
            None => Localisation::Unknown,
        };
        self.graph
            .add_object(&Value::Object(resolved))
            .map_err(|error| Violation::EditRejected {
                tool,
                message: error.to_string(),
            })?;
        if let Some(parent) = self.graph.parent(&name) {
            self.resting_on.insert(name.clone(), parent.to_owned());
        }
        self.localisation.insert(name.clone(), localisation);
        let summary = format!("added node `{name}`");
        self.added.insert(name);
        Ok(effects(StepValue::Nothing, summary))
    }

    pub(super) fn edit(
        &mut self,
        args: &Map<String, Value>,
        at_step: usize,
    ) -> Result<Effects, Violation> {
        let tool = ToolName::EditScenegraph;
        let name = args::name(tool, args, "node_name")?;
        self.require_node(&name)?;
        let attribute = match args.get("attribute_name") {
            Some(Value::String(attribute)) => attribute.trim().to_owned(),
            Some(other) => {
                return Err(Violation::BadArgument {
                    tool,
                    argument: "attribute_name",
                    expected: "the attribute's name as a string",
                    got: other.to_string(),
                });
            }
            None => {
                return Err(Violation::MissingArgument {
                    tool,
                    argument: "attribute_name",
                });
            }
        };
        let value = args.get("value").ok_or(Violation::MissingArgument {
            tool,
            argument: "value",
        })?;
        let coordinates = attribute.eq_ignore_ascii_case("coordinates");
        let (graph_value, localisation) = if coordinates {
            let (graph_value, localisation) =
                self.coordinate_update(tool, value, &name, true, at_step)?;
            (graph_value, Some(localisation))
        } else {
            (symbolic_value(value, self), None)
        };
        self.graph
            .edit(&name, &attribute, &graph_value)
            .map_err(|error| Violation::EditRejected {
                tool,
                message: error.to_string(),
            })?;
        if let Some(localisation) = localisation {
            self.localisation.insert(name.clone(), localisation);
        }
        Ok(effects(
            StepValue::Nothing,
            format!("set `{attribute}` of `{name}`"),
        ))
    }

    /// What writing `value` into the coordinates of `node` means: the value the graph gets and
    /// the node's localisation after. `existing` is whether the node was there before the step
    /// (an AprilTag reading cannot have seen a node that did not exist).
    pub(super) fn coordinate_update(
        &self,
        tool: ToolName,
        value: &Value,
        node: &str,
        existing: bool,
        at_step: usize,
    ) -> Result<(Value, Localisation), Violation> {
        let stand_in = json!(SYMBOLIC_POINT);
        if let Some(&referenced) = step_references(value).first() {
            // A reference to this or a later step was already reported by `run`.
            let Some((source_tool, result)) =
                self.result(referenced).filter(|_| referenced < at_step)
            else {
                return Ok((stand_in, Localisation::Unknown));
            };
            let source = match result {
                StepValue::Point => CoordinateSource::PointQuery { step: referenced },
                StepValue::TagPositions { visible } => {
                    if existing && !visible.contains(node) {
                        return Err(Violation::NotVisibleToTags {
                            node: node.to_owned(),
                            referenced,
                        });
                    }
                    CoordinateSource::AprilTags { step: referenced }
                }
                _ => {
                    return Err(Violation::PlaceholderNotAPoint {
                        referenced,
                        tool: *source_tool,
                    });
                }
            };
            return Ok((stand_in, Localisation::Fresh(source)));
        }
        match coerce::coordinates(value) {
            Ok(Some(_)) => Ok((
                value.clone(),
                Localisation::Fresh(CoordinateSource::Written { step: at_step }),
            )),
            Ok(None) => Ok((value.clone(), Localisation::Unknown)),
            Err(expected) => Err(Violation::BadArgument {
                tool,
                argument: if tool == ToolName::EditScenegraph {
                    "value"
                } else {
                    "coordinates"
                },
                expected,
                got: value.to_string(),
            }),
        }
    }
}
