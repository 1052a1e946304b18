//! Where the simulator meets the agent: `episode` lays out a scenario trial, builds the robot
//! cell, the toolbox and the models, runs the interaction layer (or a reference or symbolic plan)
//! and reports; `score` judges the result on the simulator's ground truth; `seeing` answers a
//! goal's visual questions with the VLM. `graspgraph run` and the benchmarks both use it.

pub mod backend;
pub mod episode;
pub mod score;
pub mod seeing;
