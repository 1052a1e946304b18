//! Saving what the VLM saw: the camera image of every VLM call with the boxes and points it
//! answered drawn on it (yellow boxes, red points, as in the paper's figures).
//!
//! Two primitives (rectangle outline, filled disc) are drawn by hand rather than pulling in a
//! drawing crate.

use crate::vlm::VlmQuery;
use graspgraph_types::Frame;
use image::{Rgb, RgbImage};
use std::path::{Path, PathBuf};

/// A mark to draw, in original-image pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mark {
    /// A bounding box `[x_min, y_min, x_max, y_max]`.
    Box([f64; 4]),
    /// A point `[u, v]`.
    Point([f64; 2]),
}

/// Why an annotated image could not be saved.
#[derive(Debug, thiserror::Error)]
#[error("could not save the annotated VLM image {path}: {source}")]
pub struct AnnotationError {
    /// The file.
    pub path: PathBuf,
    /// The cause.
    #[source]
    pub source: image::ImageError,
}

/// The most annotated images one folder (one run) receives; later ones are not written.
pub const MAX_IMAGES_PER_FOLDER: usize = 1000;

/// Writes numbered annotated images into one folder: `NNNN_<view>_<query kind>.png`, at most
/// [`MAX_IMAGES_PER_FOLDER`].
#[derive(Debug)]
pub struct Annotator {
    dir: PathBuf,
    next: usize,
}

const BOX_COLOUR: Rgb<u8> = Rgb([255, 220, 0]);
const POINT_COLOUR: Rgb<u8> = Rgb([255, 0, 0]);

impl Annotator {
    /// An annotator writing into `dir` (created if missing), numbering after the images already
    /// there so that successive calls do not overwrite each other.
    ///
    /// # Errors
    /// The I/O error when `dir` cannot be created or read.
    pub fn new(dir: impl Into<PathBuf>) -> std::io::Result<Self> {
        let dir = dir.into();
        std::fs::create_dir_all(&dir)?;
        let next = std::fs::read_dir(&dir)?
            .filter_map(Result::ok)
            .filter(|e| e.path().extension().is_some_and(|x| x == "png"))
            .count();
        Ok(Self { dir, next })
    }

    /// The folder images go to.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Saves the frame's image as the VLM saw it for `query` in view `view`, with `marks` drawn;
    /// `None` once the folder holds [`MAX_IMAGES_PER_FOLDER`] images (nothing is written).
    ///
    /// # Errors
    /// [`AnnotationError`] when the PNG cannot be written.
    pub fn save(
        &mut self,
        frame: &Frame,
        view: &str,
        query: &VlmQuery,
        marks: &[Mark],
    ) -> Result<Option<PathBuf>, AnnotationError> {
        if self.next >= MAX_IMAGES_PER_FOLDER {
            return Ok(None);
        }
        let mut image = frame.rgb.clone();
        let thickness = (image.width() / 400).max(2);
        for mark in marks {
            match *mark {
                Mark::Box(b) => draw_box(&mut image, b, thickness),
                Mark::Point(p) => draw_disc(&mut image, p, 3 * thickness),
            }
        }
        let safe_view: String = view
            .chars()
            .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
            .collect();
        let path = self
            .dir
            .join(format!("{:04}_{safe_view}_{}.png", self.next, query.kind()));
        self.next += 1;
        // Encoded in memory, then written whole: an interrupted run leaves no partial image.
        let mut png = Vec::new();
        image
            .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
            .and_then(|()| {
                graspgraph_files::write_atomically(&path, &png).map_err(image::ImageError::IoError)
            })
            .map_err(|source| AnnotationError {
                path: path.clone(),
                source,
            })?;
        Ok(Some(path))
    }
}

fn draw_box(image: &mut RgbImage, [x0, y0, x1, y1]: [f64; 4], thickness: u32) {
    let (w, h) = (image.width(), image.height());
    if w == 0 || h == 0 {
        return;
    }
    // Clamped into the image first: the casts keep in-range pixel indices.
    let clamp_u = |x: f64| x.clamp(0.0, f64::from(w - 1)) as u32;
    let clamp_v = |y: f64| y.clamp(0.0, f64::from(h - 1)) as u32;
    let (u0, u1, v0, v1) = (clamp_u(x0), clamp_u(x1), clamp_v(y0), clamp_v(y1));
    for v in v0..=v1 {
        for u in u0..=u1 {
            let edge = u < u0 + thickness
                || u + thickness > u1
                || v < v0 + thickness
                || v + thickness > v1;
            if edge {
                image.put_pixel(u, v, BOX_COLOUR);
            }
        }
    }
}

fn draw_disc(image: &mut RgbImage, [cu, cv]: [f64; 2], radius: u32) {
    let r = f64::from(radius);
    let (w, h) = (image.width(), image.height());
    let (u_lo, u_hi) = ((cu - r).max(0.0), (cu + r).min(f64::from(w) - 1.0));
    let (v_lo, v_hi) = ((cv - r).max(0.0), (cv + r).min(f64::from(h) - 1.0));
    if u_lo > u_hi || v_lo > v_hi {
        return;
    }
    // Bounds checked above: the casts give pixels inside the image.
    for v in v_lo as u32..=v_hi as u32 {
        for u in u_lo as u32..=u_hi as u32 {
            if (f64::from(u) - cu).hypot(f64::from(v) - cv) <= r {
                image.put_pixel(u, v, POINT_COLOUR);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::SynthScene;

    #[test]
    fn marks_are_drawn_and_files_numbered() {
        let dir = tempfile::tempdir().expect("temp dir");
        let frame = &SynthScene::table_with(0.0, vec![]).frames(0.0, 1)[0];
        let query = VlmQuery::Point {
            request: "x".into(),
        };
        let mut annotator = Annotator::new(dir.path()).expect("dir");
        let marks = [
            Mark::Box([10.0, 10.0, 60.0, 40.0]),
            Mark::Point([100.0, 100.0]),
            Mark::Point([-50.0, 9e9]),
        ];
        let first = annotator
            .save(frame, "top view", &query, &marks)
            .expect("saved")
            .expect("under the cap");
        assert!(first.ends_with("0000_top_view_point.png"));
        let image = image::open(&first).expect("png").to_rgb8();
        assert_eq!(*image.get_pixel(10, 20), BOX_COLOUR);
        assert_eq!(*image.get_pixel(100, 100), POINT_COLOUR);
        assert_ne!(*image.get_pixel(35, 25), BOX_COLOUR);
        // A new annotator on the same folder continues the numbering.
        let second = Annotator::new(dir.path())
            .expect("dir")
            .save(frame, "top", &query, &[])
            .expect("saved")
            .expect("under the cap");
        assert!(second.ends_with("0001_top_point.png"));
    }

    /// Regression: one run wrote 803 images; a folder now takes at most the cap.
    #[test]
    fn no_image_is_written_past_the_cap() {
        let dir = tempfile::tempdir().expect("temp dir");
        let frame = &SynthScene::table_with(0.0, vec![]).frames(0.0, 1)[0];
        let query = VlmQuery::Point {
            request: "x".into(),
        };
        let mut annotator = Annotator::new(dir.path()).expect("dir");
        annotator.next = MAX_IMAGES_PER_FOLDER - 1;
        assert!(
            annotator
                .save(frame, "top", &query, &[])
                .expect("saved")
                .is_some()
        );
        assert!(
            annotator
                .save(frame, "top", &query, &[])
                .expect("ok")
                .is_none()
        );
        assert!(
            annotator
                .save(frame, "top", &query, &[])
                .expect("ok")
                .is_none()
        );
        assert_eq!(std::fs::read_dir(dir.path()).expect("dir").count(), 1);
    }
}
