//! A call of one of the paper's tools, as a model or a reference plan writes it.

use serde::{Deserialize, Serialize};

/// One tool call: the tool's name and its arguments as the JSON object a model sends.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ToolCall {
    /// Tool name, e.g. `pick_object`.
    pub name: String,
    /// Arguments, e.g. `{"object_name": "orange"}`.
    pub arguments: serde_json::Value,
}

impl ToolCall {
    /// Builds a call from a name and a JSON object of arguments.
    pub fn new(name: impl Into<String>, arguments: serde_json::Value) -> Self {
        Self {
            name: name.into(),
            arguments,
        }
    }
}
