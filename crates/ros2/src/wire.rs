//! Between the wire messages and graspgraph's values: joint states mapped by joint name,
//! images and camera info decoded and checked field by field, and the reverse for the served
//! simulator.

use crate::msg::{CameraInfo, Header, Image, JointState, LabelInfo, VisionClass};
use graspgraph_types::{DepthImage, GroundTruthSegmentation, Intrinsics, SegmentLabel};

/// What is wrong with a received message, naming the topic's field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{message} `{field}`: {detail}")]
pub struct WireError {
    /// Which message (e.g. "the colour image").
    pub message: &'static str,
    /// The field.
    pub field: &'static str,
    /// What is wrong.
    pub detail: String,
}

fn wire_error(message: &'static str, field: &'static str, detail: String) -> WireError {
    WireError {
        message,
        field,
        detail,
    }
}

/// The arm's joint positions from a joint state, in the order of `names` (the config's), by
/// name: the message may list other joints (a gripper's) and any order.
///
/// # Errors
/// A joint of `names` missing (the names the message has are quoted), a name listed twice,
/// fewer positions than names, or a position that is not finite.
pub fn arm_joints(names: &[String], state: &JointState) -> Result<Vec<f64>, WireError> {
    let what = "the joint state";
    if state.position.len() != state.name.len() {
        return Err(wire_error(
            what,
            "position",
            format!(
                "{} positions for {} names",
                state.position.len(),
                state.name.len()
            ),
        ));
    }
    names
        .iter()
        .map(|joint| {
            let mut at = state.name.iter().enumerate().filter(|(_, n)| *n == joint);
            let (i, _) = at.next().ok_or_else(|| {
                wire_error(
                    what,
                    "name",
                    format!(
                        "has no joint '{joint}' (it names {}); the arm's joints are {}",
                        quoted(&state.name),
                        quoted(names)
                    ),
                )
            })?;
            if at.next().is_some() {
                return Err(wire_error(
                    what,
                    "name",
                    format!("'{joint}' is listed twice"),
                ));
            }
            let q = state.position[i];
            if !q.is_finite() {
                return Err(wire_error(
                    what,
                    "position",
                    format!("joint '{joint}' is at {q}, not a finite angle"),
                ));
            }
            Ok(q)
        })
        .collect()
}

fn quoted(names: &[String]) -> String {
    const SHOWN: usize = 8;
    let mut text: Vec<String> = names
        .iter()
        .take(SHOWN)
        .map(|n| format!("'{}'", n.chars().take(64).collect::<String>()))
        .collect();
    if names.len() > SHOWN {
        text.push(format!("and {} more", names.len() - SHOWN));
    }
    if text.is_empty() {
        "no joints".into()
    } else {
        text.join(", ")
    }
}

/// Checks the geometry fields of an image: its size as expected, `step` and `data` agreeing.
fn check_layout(
    what: &'static str,
    image: &Image,
    bytes_per_pixel: u32,
    width: u32,
    height: u32,
) -> Result<(), WireError> {
    if image.width != width || image.height != height {
        let field = if image.width != width {
            "width"
        } else {
            "height"
        };
        return Err(wire_error(
            what,
            field,
            format!(
                "the image is {}×{}; the camera info says {width}×{height}",
                image.width, image.height
            ),
        ));
    }
    let row = u64::from(width) * u64::from(bytes_per_pixel);
    if u64::from(image.step) < row {
        return Err(wire_error(
            what,
            "step",
            format!("{} bytes per row; {width} pixels need {row}", image.step),
        ));
    }
    let needed = u64::from(image.step) * u64::from(height);
    if (image.data.len() as u64) < needed {
        return Err(wire_error(
            what,
            "data",
            format!("{} bytes; step × height is {needed}", image.data.len()),
        ));
    }
    Ok(())
}

/// The pinhole intrinsics of a camera info.
///
/// # Errors
/// A zero size, a non-positive focal length or a non-finite value, naming the field.
pub fn intrinsics(info: &CameraInfo) -> Result<Intrinsics, WireError> {
    let what = "the camera info";
    if info.width == 0 || info.height == 0 {
        return Err(wire_error(
            what,
            "width",
            format!("{}×{} is no image size", info.width, info.height),
        ));
    }
    let k = info.k;
    if !k.iter().all(|v| v.is_finite()) || k[0] <= 0.0 || k[4] <= 0.0 {
        return Err(wire_error(
            what,
            "k",
            format!("{k:?} is no intrinsic matrix (fx and fy must be positive, all finite)"),
        ));
    }
    let mut distortion = [0.0; 5];
    if !info.d.is_empty() {
        if info.distortion_model != "plumb_bob" && info.distortion_model != "rational_polynomial" {
            return Err(wire_error(
                what,
                "distortion_model",
                format!(
                    "'{}' is not supported; plumb_bob (k1, k2, t1, t2, k3) is",
                    info.distortion_model
                ),
            ));
        }
        if !info.d.iter().all(|v| v.is_finite()) {
            return Err(wire_error(what, "d", "holds a non-finite value".into()));
        }
        for (to, from) in distortion.iter_mut().zip(&info.d) {
            *to = *from;
        }
    }
    Ok(Intrinsics {
        width: info.width,
        height: info.height,
        fx: k[0],
        fy: k[4],
        cx: k[2],
        cy: k[5],
        distortion,
    })
}

/// The colour image as RGB, checked against the camera info's size.
///
/// # Errors
/// An encoding other than `rgb8`/`bgr8`, or a size, step or data length that does not agree.
pub fn colour_image(image: &Image, intrinsics: &Intrinsics) -> Result<image::RgbImage, WireError> {
    let what = "the colour image";
    let bgr = match image.encoding.as_str() {
        "rgb8" => false,
        "bgr8" => true,
        other => {
            return Err(wire_error(
                what,
                "encoding",
                format!(
                    "'{}' is not rgb8 or bgr8",
                    other.chars().take(32).collect::<String>()
                ),
            ));
        }
    };
    check_layout(what, image, 3, intrinsics.width, intrinsics.height)?;
    let (w, h) = (intrinsics.width as usize, intrinsics.height as usize);
    let mut rgb = Vec::with_capacity(w * h * 3);
    for row in image.data.chunks(image.step as usize).take(h) {
        for px in row[..w * 3].chunks_exact(3) {
            if bgr {
                rgb.extend_from_slice(&[px[2], px[1], px[0]]);
            } else {
                rgb.extend_from_slice(px);
            }
        }
    }
    image::RgbImage::from_raw(intrinsics.width, intrinsics.height, rgb)
        .ok_or_else(|| wire_error(what, "data", "does not fill the image".into()))
}

/// The depth image in metres, checked against the camera info's size.
///
/// # Errors
/// An encoding other than `32FC1` (metres) or `16UC1` (millimetres), or a size, step or data
/// length that does not agree.
pub fn depth_image(image: &Image, intrinsics: &Intrinsics) -> Result<DepthImage, WireError> {
    let what = "the depth image";
    let millimetres = match image.encoding.as_str() {
        "32FC1" => false,
        "16UC1" | "mono16" => true,
        other => {
            return Err(wire_error(
                what,
                "encoding",
                format!(
                    "'{}' is not 32FC1 (metres) or 16UC1 (millimetres)",
                    other.chars().take(32).collect::<String>()
                ),
            ));
        }
    };
    let size = if millimetres { 2 } else { 4 };
    check_layout(what, image, size, intrinsics.width, intrinsics.height)?;
    let (w, h) = (intrinsics.width as usize, intrinsics.height as usize);
    let big = image.is_bigendian != 0;
    let mut data = Vec::with_capacity(w * h);
    for row in image.data.chunks(image.step as usize).take(h) {
        for px in row[..w * size as usize].chunks_exact(size as usize) {
            data.push(match (millimetres, big) {
                (true, false) => f32::from(u16::from_le_bytes([px[0], px[1]])) * 1e-3,
                (true, true) => f32::from(u16::from_be_bytes([px[0], px[1]])) * 1e-3,
                (false, false) => f32::from_le_bytes([px[0], px[1], px[2], px[3]]),
                (false, true) => f32::from_be_bytes([px[0], px[1], px[2], px[3]]),
            });
        }
    }
    Ok(DepthImage {
        width: intrinsics.width,
        height: intrinsics.height,
        data,
    })
}

/// An instance segmentation from a `16UC1` (or `mono16`) label image and the label info of
/// the same stamp, checked against the camera info's size.
///
/// # Errors
/// Another encoding, a size, step or data length that does not agree, an id 0 or twice in the
/// label map, or an empty name.
pub fn segmentation(
    image: &Image,
    labels: &LabelInfo,
    intrinsics: &Intrinsics,
) -> Result<GroundTruthSegmentation, WireError> {
    let what = "the label image";
    if !matches!(image.encoding.as_str(), "16UC1" | "mono16") {
        return Err(wire_error(
            what,
            "encoding",
            format!(
                "'{}' is not 16UC1 (one instance id per pixel)",
                image.encoding.chars().take(32).collect::<String>()
            ),
        ));
    }
    check_layout(what, image, 2, intrinsics.width, intrinsics.height)?;
    let mut map: Vec<SegmentLabel> = Vec::with_capacity(labels.class_map.len());
    for class in &labels.class_map {
        let bad = |detail: String| Err(wire_error("the label info", "class_map", detail));
        if class.class_id == 0 {
            return bad(format!(
                "'{}' has id 0, which is the background",
                class.class_name
            ));
        }
        if class.class_name.trim().is_empty() {
            return bad(format!("id {} has an empty name", class.class_id));
        }
        if map.iter().any(|l| l.id == class.class_id) {
            return bad(format!("id {} is listed twice", class.class_id));
        }
        map.push(SegmentLabel {
            id: class.class_id,
            body: class.class_name.clone(),
        });
    }
    let (w, big) = (intrinsics.width as usize, image.is_bigendian != 0);
    let mut ids = Vec::with_capacity(w * intrinsics.height as usize);
    for row in image
        .data
        .chunks(image.step as usize)
        .take(intrinsics.height as usize)
    {
        ids.extend(row[..w * 2].chunks_exact(2).map(|px| {
            if big {
                u16::from_be_bytes([px[0], px[1]])
            } else {
                u16::from_le_bytes([px[0], px[1]])
            }
        }));
    }
    Ok(GroundTruthSegmentation { ids, labels: map })
}

/// A `16UC1` label image (little-endian) and its label info, both with `header`.
pub fn segmentation_messages(
    header: Header,
    width: u32,
    height: u32,
    segmentation: &GroundTruthSegmentation,
) -> (Image, LabelInfo) {
    let image = Image {
        header: header.clone(),
        height,
        width,
        encoding: "16UC1".into(),
        is_bigendian: 0,
        step: width * 2,
        data: segmentation
            .ids
            .iter()
            .flat_map(|id| id.to_le_bytes())
            .collect(),
    };
    let labels = LabelInfo {
        header,
        class_map: segmentation
            .labels
            .iter()
            .map(|l| VisionClass {
                class_id: l.id,
                class_name: l.body.clone(),
            })
            .collect(),
        threshold: 1.0,
    };
    (image, labels)
}

/// An `rgb8` image message.
pub fn colour_message(header: Header, rgb: &image::RgbImage) -> Image {
    Image {
        header,
        height: rgb.height(),
        width: rgb.width(),
        encoding: "rgb8".into(),
        is_bigendian: 0,
        step: rgb.width() * 3,
        data: rgb.as_raw().clone(),
    }
}

/// A `32FC1` depth message (metres, little-endian).
pub fn depth_message(header: Header, depth: &DepthImage) -> Image {
    Image {
        header,
        height: depth.height,
        width: depth.width,
        encoding: "32FC1".into(),
        is_bigendian: 0,
        step: depth.width * 4,
        data: depth.data.iter().flat_map(|d| d.to_le_bytes()).collect(),
    }
}

/// The camera info of pinhole intrinsics.
pub fn camera_info_message(header: Header, k: &Intrinsics) -> CameraInfo {
    CameraInfo {
        header,
        height: k.height,
        width: k.width,
        distortion_model: "plumb_bob".into(),
        d: k.distortion.to_vec(),
        k: [k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0],
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: [
            k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0,
        ],
        ..CameraInfo::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names() -> Vec<String> {
        crate::UR_JOINT_NAMES
            .iter()
            .map(|n| n.to_string())
            .collect()
    }

    fn state(names: &[&str], position: &[f64]) -> JointState {
        JointState {
            name: names.iter().map(|n| n.to_string()).collect(),
            position: position.to_vec(),
            ..JointState::default()
        }
    }

    #[test]
    fn joints_are_read_by_name_whatever_the_order_and_extra_joints() {
        let mut order: Vec<&str> = crate::UR_JOINT_NAMES.iter().rev().copied().collect();
        order.insert(2, "finger_joint");
        let msg = state(&order, &[5.0, 4.0, 9.0, 3.0, 2.0, 1.0, 0.0]);
        assert_eq!(
            arm_joints(&names(), &msg),
            Ok(vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0])
        );
    }

    #[test]
    fn unknown_names_nan_and_short_arrays_are_refused_naming_the_field() {
        let unknown = state(&["a", "b", "c", "d", "e", "f"], &[0.0; 6]);
        let e = arm_joints(&names(), &unknown).expect_err("no UR joint in it");
        assert_eq!(e.field, "name");
        assert!(e.to_string().contains("'shoulder_pan_joint'") && e.to_string().contains("'a'"));
        let mut nan = state(&crate::UR_JOINT_NAMES, &[0.0; 6]);
        nan.position[2] = f64::NAN;
        let e = arm_joints(&names(), &nan).expect_err("NaN");
        assert_eq!(e.field, "position");
        assert!(e.to_string().contains("elbow_joint"), "{e}");
        let short = state(&crate::UR_JOINT_NAMES, &[0.0; 5]);
        assert_eq!(
            arm_joints(&names(), &short).expect_err("short").field,
            "position"
        );
    }

    fn small() -> Intrinsics {
        Intrinsics {
            width: 4,
            height: 2,
            fx: 3.0,
            fy: 3.0,
            cx: 2.0,
            cy: 1.0,
            distortion: [0.0; 5],
        }
    }

    #[test]
    fn images_round_trip_and_bgr_and_millimetres_are_read() {
        let k = small();
        let info = camera_info_message(Header::default(), &k);
        assert_eq!(intrinsics(&info), Ok(k));
        let rgb = image::RgbImage::from_fn(4, 2, |x, y| image::Rgb([x as u8, y as u8, 7]));
        let msg = colour_message(Header::default(), &rgb);
        assert_eq!(colour_image(&msg, &k), Ok(rgb.clone()));
        let mut bgr = msg.clone();
        bgr.encoding = "bgr8".into();
        assert_eq!(
            colour_image(&bgr, &k).expect("bgr8").get_pixel(3, 1).0,
            [7, 1, 3]
        );
        let depth = DepthImage {
            width: 4,
            height: 2,
            data: vec![0.5; 8],
        };
        assert_eq!(
            depth_image(&depth_message(Header::default(), &depth), &k),
            Ok(depth)
        );
        let mm = Image {
            encoding: "16UC1".into(),
            width: 4,
            height: 2,
            step: 8,
            data: [1500u16; 8].iter().flat_map(|d| d.to_le_bytes()).collect(),
            ..Image::default()
        };
        let read = depth_image(&mm, &k).expect("16UC1");
        assert!(read.data.iter().all(|d| (d - 1.5).abs() < 1e-6));
    }

    #[test]
    fn a_wrong_encoding_or_size_is_refused_naming_the_field() {
        let k = small();
        let rgb = colour_message(Header::default(), &image::RgbImage::new(4, 2));
        let mut mono = rgb.clone();
        mono.encoding = "mono8".into();
        let e = colour_image(&mono, &k).expect_err("mono8");
        assert_eq!((e.message, e.field), ("the colour image", "encoding"));
        let mut wide = rgb.clone();
        wide.width = 5;
        assert_eq!(colour_image(&wide, &k).expect_err("width").field, "width");
        let mut cut = rgb.clone();
        cut.data.truncate(10);
        assert_eq!(colour_image(&cut, &k).expect_err("data").field, "data");
        let mut narrow = rgb;
        narrow.step = 5;
        assert_eq!(colour_image(&narrow, &k).expect_err("step").field, "step");
        let depth = depth_message(
            Header::default(),
            &DepthImage {
                width: 4,
                height: 3,
                data: vec![1.0; 12],
            },
        );
        let e = depth_image(&depth, &k).expect_err("height");
        assert_eq!((e.message, e.field), ("the depth image", "height"));
        let mut rgb_depth = depth;
        rgb_depth.encoding = "rgb8".into();
        assert_eq!(
            depth_image(&rgb_depth, &k).expect_err("rgb8").field,
            "encoding"
        );
        let mut info = camera_info_message(Header::default(), &k);
        info.k[0] = f64::NAN;
        assert_eq!(intrinsics(&info).expect_err("NaN fx").field, "k");
    }

    #[test]
    fn a_label_image_round_trips_and_a_bad_label_map_is_named() {
        let k = small();
        let truth = GroundTruthSegmentation {
            ids: (0..8).map(|i| i % 3).collect(),
            labels: vec![
                SegmentLabel {
                    id: 1,
                    body: "apple".into(),
                },
                SegmentLabel {
                    id: 2,
                    body: "yarn".into(),
                },
            ],
        };
        let (image, labels) = segmentation_messages(Header::default(), 4, 2, &truth);
        assert_eq!(segmentation(&image, &labels, &k), Ok(truth));
        let mut twice = labels.clone();
        twice.class_map[1].class_id = 1;
        let e = segmentation(&image, &twice, &k).expect_err("id 1 twice");
        assert_eq!((e.message, e.field), ("the label info", "class_map"));
        let mut background = labels.clone();
        background.class_map[0].class_id = 0;
        assert_eq!(
            segmentation(&image, &background, &k)
                .expect_err("id 0")
                .field,
            "class_map"
        );
        let mut depth_like = image;
        depth_like.encoding = "32FC1".into();
        assert_eq!(
            segmentation(&depth_like, &labels, &k)
                .expect_err("32FC1")
                .field,
            "encoding"
        );
    }
}
