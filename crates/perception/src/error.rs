//! Why a perception tool failed, written for the model that called it.

use std::path::PathBuf;

use crate::annotate::AnnotationError;
use crate::cloud::CloudError;
use crate::geometry::GeometryError;
use crate::parse::ParseError;
use crate::vlm::VlmError;
use graspgraph_types::SensorError;

/// Why a frame could not be captured at a vantage point.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CaptureError {
    /// The arm could not bring the camera to the vantage point.
    #[error("the camera could not be moved to vantage point '{view}': {reason}")]
    Unreachable {
        /// The vantage point's name.
        view: String,
        /// Why (from the motion planner).
        reason: String,
    },
    /// The run was interrupted (Ctrl-C or SIGTERM): the arm does not move to another vantage
    /// point.
    #[error(
        "the run was interrupted (Ctrl-C or SIGTERM) before the camera moved to vantage point '{view}'"
    )]
    Stopped {
        /// The vantage point's name.
        view: String,
    },
    /// The camera failed.
    #[error(transparent)]
    Sensor(#[from] SensorError),
}

/// Why a perception tool failed. Written for the model that called the tool.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PerceptionError {
    /// The gripper holds an object that blocks the camera.
    #[error(
        "the camera is blocked: the gripper is holding '{held}'. Place it first (place_object), then use the camera"
    )]
    CameraBlocked {
        /// The held object.
        held: String,
    },
    /// The robot offers no vantage point.
    #[error("no vantage points are configured for the camera")]
    NoVantagePoints,
    /// No target names were given to scan.
    #[error("no targets to scan: name the objects whose coordinates you want")]
    NoTargets,
    /// More distinct targets than one scan takes.
    #[error(
        "{count} distinct targets to scan; one scan takes at most {max}: scan the objects the task needs, in several scans if need be"
    )]
    TooManyTargets {
        /// Distinct targets asked.
        count: usize,
        /// The most one scan takes.
        max: usize,
    },
    /// Capturing at a vantage point failed.
    #[error("capture at vantage point '{view}' failed: {source}")]
    Capture {
        /// The vantage point.
        view: String,
        /// The cause.
        #[source]
        source: CaptureError,
    },
    /// The VLM failed.
    #[error(transparent)]
    Vlm(#[from] VlmError),
    /// The VLM's answer could not be read.
    #[error("in view '{view}': {source}")]
    Parse {
        /// The vantage point.
        view: String,
        /// The cause.
        #[source]
        source: ParseError,
    },
    /// The AprilTag detector failed.
    #[error(transparent)]
    AprilTag(#[from] AprilTagError),
    /// A pixel could not be lifted to 3D.
    #[error(transparent)]
    Geometry(#[from] GeometryError),
    /// The point clouds could not be processed.
    #[error(transparent)]
    Cloud(#[from] CloudError),
    /// An annotated image could not be saved.
    #[error(transparent)]
    Annotation(#[from] AnnotationError),
    /// The annotation folder could not be created.
    #[error("could not use the annotation folder {path}: {source}")]
    AnnotationDir {
        /// The folder.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
}

/// Why the AprilTag library could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("the AprilTag detector could not be set up: {0}")]
pub struct AprilTagError(pub String);
