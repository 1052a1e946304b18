//! Integration tests of the harness: episodes on the simulator, and the agent end to end over a
//! loopback OpenAI-compatible server.

mod agent;
mod episode;
mod goal_route;
