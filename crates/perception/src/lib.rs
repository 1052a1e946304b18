//! The perception layer of graspgraph: the robot's eyes.
//!
//! A vision-language model ([`Vlm`]) answers structured queries ([`VlmQuery`]) about camera
//! frames; geometry turns its 2D answers into 3D coordinates in the robot's base frame. The
//! tools behind the paper's perception functions:
//! - [`scan`] (`scan_and_update_coordinates_in_scene_graph`): several vantage points, a presence
//!   question per target (so the model cannot invent objects), boxes for the present ones,
//!   fused point clouds, table-plane removal, outliers, clusters matched to the boxes; returns
//!   positions as data and the targets not seen;
//! - [`point`] (`get_a_specific_coordinate_point_using_vlm`): one pixel from the model, lifted
//!   with the robust depth around it;
//! - [`vqa`] (`ask_vqa_vlm`): one question, one image, no chat history;
//! - [`visible_apriltags`] (`get_current_position_of_visible_apriltags`): tag36h11 detection.
//!
//! - [`obstacles`]: what the motion planner avoids, from what the camera saw: the table plane,
//!   each located body's shapes from its cluster, and the depth no body explains as occupied
//!   voxels ([`PerceivedScene`]).
//!
//! Every camera function refuses while the gripper holds an object. Moving the camera is the
//! caller's job, through [`Viewpoints`]. The crate knows no simulator: [`SimulatorVlm`] reads
//! the ground truth a simulator puts in a [`graspgraph_types::Frame`], and answers in a real
//! model's text format; [`EndpointVlm`] talks to any OpenAI-compatible vision endpoint through
//! the providers crate.
//!
//! ```
//! use graspgraph_perception::{ModelProfile, parse::parse_boxes};
//! // Qwen2.5-VL answers in pixels of the smart-resized image (1932×1204 for a Zivid 2 frame).
//! let answer = "```json\n[{\"bbox_2d\": [966, 602, 1000, 650], \"label\": \"lemon\"}]\n```";
//! let boxes = parse_boxes(answer, &ModelProfile::qwen2_5_vl(), 1944, 1200).unwrap();
//! assert_eq!(boxes[0].label, "lemon");
//! assert!((boxes[0].bbox_px[0] - 972.0).abs() < 0.1 && (boxes[0].bbox_px[1] - 600.0).abs() < 0.1);
//! ```

pub mod annotate;
pub mod apriltags;
pub mod cloud;
pub mod endpoint;
pub mod error;
pub mod geometry;
pub mod locate;
pub mod obstacles;
pub mod parse;
pub mod scan;
pub mod simulator_vlm;
#[cfg(test)]
mod synth;
pub mod viewpoints;
pub mod vlm;

pub use apriltags::{TagSighting, detect_apriltags, visible_apriltags};
pub use endpoint::EndpointVlm;
pub use error::{AprilTagError, CaptureError, PerceptionError};
pub use obstacles::{KnownBody, Observation, ObstacleConfig, PerceivedScene, UNSEEN, observe};
pub use scan::{LocatedObject, PerceptionOptions, PointAnswer, ScanReport, point, scan, vqa};
pub use simulator_vlm::SimulatorVlm;
pub use viewpoints::{Viewpoints, capture_top};
pub use vlm::{CoordinateConvention, ModelProfile, Prompt, Vlm, VlmError, VlmQuery, smart_resize};
