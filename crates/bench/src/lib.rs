//! Benchmarks of graspgraph, one module per benchmark; the `graspgraph bench` command runs them.
//!
//! ```
//! let set = graspgraph_bench::motion::problems(1, 7);
//! assert_eq!(set.len(), 1);
//! ```

pub mod goals;
pub mod motion;
pub mod paper;
pub mod perception;
pub mod planner;
pub mod render;
