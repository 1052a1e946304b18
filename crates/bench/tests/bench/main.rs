//! Integration tests of the benchmarks: the paper's Table I suite and the goal-translation figure.

mod goals;
mod paper;
