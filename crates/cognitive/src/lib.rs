//! The cognitive layer of graspgraph: what the reasoning model is told, what it answers, and a
//! symbolic model of the tools that checks its plans.
//!
//! - [`tools`]: the paper's nine tools ([`ToolName`]) with our descriptions carrying its rules,
//!   their argument schemas, and the selection a scenario offers ([`ToolSet`]);
//! - [`plan`]: the plan format ([`Plan`], [`Step`]) with `{{step_N}}` placeholders for values of
//!   earlier steps; [`parse`] reads a plan from what models send ([`parse_plan`]).
//!
//! ```
//! use graspgraph_cognitive::{ToolName, parse_plan};
//! let plan = parse_plan("1. pick_object(object_name=\"orange\")\n2. place_object(\"large_box\")")?;
//! assert_eq!(plan.steps[1].tool, ToolName::PlaceObject);
//! assert_eq!(plan.steps[1].arguments["place_position_name"], "large_box");
//! # Ok::<(), graspgraph_cognitive::PlanParseError>(())
//! ```

pub mod parse;
pub mod plan;
pub mod symbolic;
#[cfg(test)]
mod test_support;
pub mod tools;
pub mod verify;
pub mod violation;

pub use parse::{PlanParseError, parse_plan};
pub use plan::{PlaceholderError, Plan, Step, resolve_placeholders, step_references};
pub use symbolic::{CoordinateSource, Effects, Localisation, StepValue, SymbolicState};
pub use tools::{ToolName, ToolSet, UnknownTool};
pub use verify::{VerifyReport, verify};
pub use violation::{Violation, ViolationList};
