//! AprilTag (tag36h11) detection on the camera image, with 3D positions from depth.
//!
//! Detection is the AprilTag 3 C library through the `apriltag` crate (vendored sources built
//! with `cc`). Only tags the camera sees are reported: a tag under another object is not.

use crate::error::{AprilTagError, PerceptionError};
use crate::geometry::lift_pixel;
use crate::viewpoints::{Viewpoints, capture_top};
use apriltag::{Detector, DetectorBuilder, Image, families::Tag36h11};
use graspgraph_types::Frame;
use serde::{Deserialize, Serialize};
use std::cell::RefCell;

/// One visible tag.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TagSighting {
    /// The tag36h11 id.
    pub id: usize,
    /// The tag centre in the robot's base frame, metres.
    pub position: [f64; 3],
    /// The tag centre in the image, pixels.
    pub pixel: [f64; 2],
}

/// Detections with more corrected bits than this are rejected (false positives on texture).
const MAX_HAMMING: usize = 1;

/// Frames at least this wide are decimated by 2 before quad detection (for speed).
const DECIMATE_FROM_WIDTH_PX: usize = 1000;

thread_local! {
    /// The detector of this thread, built on its first detection: building one (the tag
    /// family's quick-decode table) costs more than a detection on a small frame.
    static DETECTOR: RefCell<Option<Detector>> = const { RefCell::new(None) };
}

/// The frame's colour image as the detector's grey image: Rec. 601 luma in 8-bit fixed point
/// (77, 150 and 29 of 256 sum to 256: white stays 255), row by row over both buffers, a shift
/// instead of a division and no per-pixel indexing, so that the loop vectorises.
///
/// # Errors
/// [`AprilTagError`] when the C library cannot allocate the image.
pub fn grey_image(frame: &Frame) -> Result<Image, AprilTagError> {
    let (w, h) = (frame.rgb.width() as usize, frame.rgb.height() as usize);
    let mut image =
        Image::zeros_with_alignment(w, h, 96).map_err(|e| AprilTagError(e.to_string()))?;
    let stride = image.stride();
    let rows = image.as_slice_mut().chunks_exact_mut(stride);
    for (row, rgb) in rows.zip(frame.rgb.as_raw().chunks_exact(3 * w)) {
        for (grey, px) in row.iter_mut().zip(rgb.chunks_exact(3)) {
            let luma = 77 * u32::from(px[0]) + 150 * u32::from(px[1]) + 29 * u32::from(px[2]);
            // At most 255 · 256 before the shift: the cast keeps the value.
            *grey = (luma >> 8) as u8;
        }
    }
    Ok(image)
}

/// Detects the tag36h11 tags in `image` (the grey image of `frame`, [`grey_image`]) and lifts
/// each centre to the base frame with the robust depth around it. Tags without depth at their
/// centre are skipped. Sorted by id. The thread's detector is built on its first call.
///
/// # Errors
/// [`AprilTagError`] when the C library cannot allocate its detector.
pub fn detect_in(image: &Image, frame: &Frame) -> Result<Vec<TagSighting>, AprilTagError> {
    let detections = DETECTOR.with_borrow_mut(|slot| {
        let detector = match slot {
            Some(detector) => detector,
            None => slot.insert(
                DetectorBuilder::new()
                    .add_family_bits(Tag36h11::default(), MAX_HAMMING)
                    .build()
                    .map_err(|e| AprilTagError(e.to_string()))?,
            ),
        };
        // The detector halves the image before finding quads by default, which loses tags of
        // a few pixels per cell (a 4.5 cm disc tag on the small camera preset); only big frames
        // need it.
        detector.set_decimation(if image.width() >= DECIMATE_FROM_WIDTH_PX {
            2.0
        } else {
            1.0
        });
        Ok::<_, AprilTagError>(detector.detect(image))
    })?;
    let mut sightings: Vec<TagSighting> = detections
        .into_iter()
        .filter(|d| d.hamming() <= MAX_HAMMING)
        .filter_map(|d| {
            let [u, v] = d.center();
            let p = lift_pixel(frame, u, v).ok()?;
            Some(TagSighting {
                id: d.id(),
                position: [p.x, p.y, p.z],
                pixel: [u, v],
            })
        })
        .collect();
    sightings.sort_by_key(|s| s.id);
    sightings.dedup_by_key(|s| s.id);
    Ok(sightings)
}

/// Detects the tag36h11 tags in a frame: [`grey_image`], then [`detect_in`].
///
/// # Errors
/// [`AprilTagError`] when the C library cannot allocate its image or detector.
pub fn detect_apriltags(frame: &Frame) -> Result<Vec<TagSighting>, AprilTagError> {
    if frame.rgb.width() == 0 || frame.rgb.height() == 0 {
        return Ok(Vec::new());
    }
    detect_in(&grey_image(frame)?, frame)
}

/// The ids and positions of the AprilTags visible from the top view.
///
/// # Errors
/// [`PerceptionError::CameraBlocked`] while holding an object; capture and detector errors.
pub fn visible_apriltags(
    viewpoints: &mut (impl Viewpoints + ?Sized),
) -> Result<Vec<TagSighting>, PerceptionError> {
    let frame = capture_top(viewpoints)?;
    Ok(detect_apriltags(&frame)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::lift_pixel;
    use crate::synth::SynthScene;

    /// Paints tag `id` (the simulator's tag36h11 table) with its top-left corner at pixel
    /// (u0, v0), `cell` pixels per cell.
    fn paint_tag(image: &mut image::RgbImage, id: u16, u0: u32, v0: u32, cell: u32) {
        let cells = graspgraph_sim::tag36h11::pattern(id).expect("a tag36h11 id");
        for (cy, row) in (0u32..).zip(cells) {
            for (cx, white) in (0u32..).zip(row) {
                let colour = if white { [255, 255, 255] } else { [0, 0, 0] };
                for dy in 0..cell {
                    for dx in 0..cell {
                        image.put_pixel(
                            u0 + cx * cell + dx,
                            v0 + cy * cell + dy,
                            image::Rgb(colour),
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn painted_tags_are_detected_with_their_ids_and_positions() {
        let mut frame = SynthScene::table_with(0.02, vec![])
            .frames(0.0003, 1)
            .remove(0);
        let places = [(60u32, 60u32), (250, 120), (380, 200)];
        for (&id, &(u, v)) in [0u16, 1, 5].iter().zip(&places) {
            paint_tag(&mut frame.rgb, id, u, v, 6);
        }
        let sightings = detect_apriltags(&frame).expect("detector");
        assert_eq!(
            sightings.iter().map(|s| s.id).collect::<Vec<_>>(),
            vec![0, 1, 5]
        );
        for (s, &(u, v)) in sightings.iter().zip(&places) {
            // The tag centre is the centre of its 10×10 cells.
            let (cu, cv) = (f64::from(u) + 30.0, f64::from(v) + 30.0);
            assert!((s.pixel[0] - cu).hypot(s.pixel[1] - cv) < 1.5, "{s:?}");
            let expected = lift_pixel(&frame, cu, cv).expect("depth");
            let error = (graspgraph_types::Point3::from(s.position) - expected).norm();
            assert!(
                error < 0.003 && (s.position[2] - 0.02).abs() < 0.002,
                "{s:?}"
            );
        }
    }

    #[test]
    fn an_image_without_tags_reports_none() {
        let frame = SynthScene::table_with(0.0, vec![]).frames(0.0, 1).remove(0);
        assert!(detect_apriltags(&frame).expect("detector").is_empty());
        let mut empty = frame.clone();
        empty.rgb = image::RgbImage::new(0, 0);
        assert!(
            detect_apriltags(&empty)
                .expect("no pixels, no tags")
                .is_empty()
        );
    }
}
