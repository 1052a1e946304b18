//! Where the camera can look from: the robot as the perception layer sees it, and the top view
//! that point queries, VQA and AprilTags use. Every tool refuses while the gripper holds an
//! object (it hangs in front of the lens), before moving anything.

use crate::error::{CaptureError, PerceptionError};
use graspgraph_types::{Frame, VantagePoint};

/// What the perception layer needs from the robot: where the camera can look from, and frames
/// captured there. The interaction layer implements it with the execution layer and the camera.
pub trait Viewpoints {
    /// The object in the gripper, if any: while there is one, the camera sees only it.
    fn held_object(&self) -> Option<String>;
    /// The vantage points of a scan. The one named `top` (or else the first) is the top view that
    /// point queries, VQA and AprilTags use.
    fn vantage_points(&self) -> Vec<VantagePoint>;
    /// Moves the camera to `view` and captures one RGB-D frame there.
    ///
    /// # Errors
    /// [`CaptureError`] when the arm cannot get there or the camera fails.
    fn capture_at(&mut self, view: &VantagePoint) -> Result<Frame, CaptureError>;
}

/// Refuses while the gripper holds something.
pub(crate) fn ensure_camera_free(
    viewpoints: &(impl Viewpoints + ?Sized),
) -> Result<(), PerceptionError> {
    match viewpoints.held_object() {
        Some(held) => Err(PerceptionError::CameraBlocked { held }),
        None => Ok(()),
    }
}

/// The vantage point named `top`, or the first one.
pub(crate) fn top_view(
    viewpoints: &(impl Viewpoints + ?Sized),
) -> Result<VantagePoint, PerceptionError> {
    let views = viewpoints.vantage_points();
    views
        .iter()
        .find(|v| v.name == "top")
        .or(views.first())
        .cloned()
        .ok_or(PerceptionError::NoVantagePoints)
}

pub(crate) fn capture(
    viewpoints: &mut (impl Viewpoints + ?Sized),
    view: &VantagePoint,
) -> Result<Frame, PerceptionError> {
    viewpoints
        .capture_at(view)
        .map_err(|source| PerceptionError::Capture {
            view: view.name.clone(),
            source,
        })
}

/// Captures the top view, for tools that need one frame (AprilTags, scene-graph generation).
///
/// # Errors
/// [`PerceptionError::CameraBlocked`] while holding; no vantage point; a failed capture.
pub fn capture_top(viewpoints: &mut (impl Viewpoints + ?Sized)) -> Result<Frame, PerceptionError> {
    ensure_camera_free(viewpoints)?;
    let view = top_view(viewpoints)?;
    capture(viewpoints, &view)
}
