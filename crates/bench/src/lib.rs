//! Benchmarks of graspgraph, one module per benchmark; the `graspgraph bench` command runs them.
//!
//! ```
//! let set = graspgraph_bench::motion::problems(1, 7);
//! assert_eq!(set.len(), 1);
//! ```

pub mod apriltags;
pub mod goals;
pub mod motion;
pub mod paper;
pub mod perception;
pub mod planner;
pub mod render;

/// The median of `values` (NaN when empty).
pub(crate) fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    match values.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => values[n / 2],
        n => (values[n / 2 - 1] + values[n / 2]) / 2.0,
    }
}
