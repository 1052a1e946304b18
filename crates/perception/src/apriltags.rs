//! AprilTag (tag36h11) detection on the camera image, with 3D positions from depth.
//!
//! Detection is the AprilTag 3 C library through the `apriltag` crate (vendored sources built
//! with `cc`). Only tags the camera sees are reported: a tag under another object is not.

use crate::geometry::lift_pixel;
use crate::scan::{PerceptionError, Viewpoints, capture_top};
use apriltag::{Detector, DetectorBuilder, Image, families::Tag36h11};
use graspgraph_types::Frame;
use serde::{Deserialize, Serialize};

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

/// Why the AprilTag library could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("the AprilTag detector could not be set up: {0}")]
pub struct AprilTagError(pub String);

fn detector() -> Result<Detector, AprilTagError> {
    DetectorBuilder::new()
        .add_family_bits(Tag36h11::default(), MAX_HAMMING)
        .build()
        .map_err(|e| AprilTagError(e.to_string()))
}

/// Detects the tag36h11 tags in a frame and lifts each centre to the base frame with the robust
/// depth around it. Tags without depth at their centre are skipped. Sorted by id.
///
/// # Errors
/// [`AprilTagError`] when the C library cannot allocate its image or detector.
pub fn detect_apriltags(frame: &Frame) -> Result<Vec<TagSighting>, AprilTagError> {
    let (w, h) = (frame.rgb.width() as usize, frame.rgb.height() as usize);
    let mut image = Image::zeros_with_alignment(w.max(1), h.max(1), 96)
        .map_err(|e| AprilTagError(e.to_string()))?;
    for (x, y, px) in frame.rgb.enumerate_pixels() {
        let [r, g, b] = px.0;
        // Rec. 601 luma.
        let luma = (299 * u32::from(r) + 587 * u32::from(g) + 114 * u32::from(b)) / 1000;
        image[(x as usize, y as usize)] = luma as u8;
    }
    let mut detector = detector()?;
    let mut sightings: Vec<TagSighting> = detector
        .detect(&image)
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

    /// tag36h11 codes of ids 0, 1 and 5 (AprilTag 3's code table).
    const CODES: [(usize, u64); 3] = [
        (0, 0x000d_7e00_984b),
        (1, 0x000d_da66_4ca7),
        (5, 0x000f_429c_dd73),
    ];
    /// Cell (x, y) of each of the 36 data bits, most significant bit first, inside the black
    /// border (AprilTag 3's tag36h11 layout).
    const BIT_CELLS: [(u32, u32); 36] = [
        (1, 1),
        (2, 1),
        (3, 1),
        (4, 1),
        (5, 1),
        (2, 2),
        (3, 2),
        (4, 2),
        (3, 3),
        (6, 1),
        (6, 2),
        (6, 3),
        (6, 4),
        (6, 5),
        (5, 2),
        (5, 3),
        (5, 4),
        (4, 3),
        (6, 6),
        (5, 6),
        (4, 6),
        (3, 6),
        (2, 6),
        (5, 5),
        (4, 5),
        (3, 5),
        (4, 4),
        (1, 6),
        (1, 5),
        (1, 4),
        (1, 3),
        (1, 2),
        (2, 5),
        (2, 4),
        (2, 3),
        (3, 4),
    ];

    /// Paints tag `code` with its top-left corner at pixel (u0, v0), `cell` pixels per cell:
    /// a white quiet zone, a black border, then the 6×6 data cells.
    fn paint_tag(image: &mut image::RgbImage, code: u64, u0: u32, v0: u32, cell: u32) {
        for cy in 0..10u32 {
            for cx in 0..10u32 {
                let white = if cx == 0 || cy == 0 || cx == 9 || cy == 9 {
                    true
                } else if cx == 1 || cy == 1 || cx == 8 || cy == 8 {
                    false
                } else {
                    let bit = BIT_CELLS
                        .iter()
                        .position(|&(bx, by)| (bx + 1, by + 1) == (cx, cy))
                        .expect("the 36 bits cover the 6x6 data cells");
                    code & (1 << (35 - bit)) != 0
                };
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
        for (&(_, code), &(u, v)) in CODES.iter().zip(&places) {
            paint_tag(&mut frame.rgb, code, u, v, 6);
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
    }
}
