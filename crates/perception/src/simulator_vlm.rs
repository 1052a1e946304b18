//! [`SimulatorVlm`]: a stand-in for a real vision-language model on simulator frames.
//!
//! It reads the frame's ground-truth segmentation (the only part of the perception layer that
//! does) and answers in Qwen2.5-VL's text formats, in absolute pixels of the smart-resized image,
//! so that its answers go through the same parsers and geometry as a real model's. The paper
//! isolated its layers the same way with AprilTags (Exp. II-B).
//!
//! What it answers:
//! - presence: `1` when a body matching the object (by node name or alias) covers at least
//!   `min_visible_pixels` pixels, else `0`;
//! - boxes: the bounding box of each requested, visible body's pixels;
//! - points, for these requests (case-insensitive; objects named by node name or alias):
//!   - "between A and B": the free table spot nearest the midpoint of A and B in the image;
//!   - "near A" / "next to A" / "beside A" / "close to A": the free table spot nearest A; with
//!     several objects named ("next to the apple, the orange and the peach"), the one whose
//!     farthest member of the group is nearest;
//!   - "free spot in C" / "empty space inside C" (C a container): the point of C's visible pixels
//!     farthest from anything else;
//!   - "free spot on the table" (or any request with free/empty/clear/space and no object): the
//!     table pixel farthest from every object and from the table's edge;
//!   - "... room for A" / "space for A" / "enough for A" with a free spot asked for: the table
//!     spot nearest the image centre that leaves half the diagonal of A's box in the image plus
//!     a margin to every other body and to the robot's base and lies a little inside the table's
//!     edge (else the table spot farthest from the bodies); in "between" and "near" requests
//!     (the "with room for A" clause left out of their places), half the larger side of A's box
//!     plus the margin instead of the default clearance;
//!   - "the knob (or handle) on/of A": the visible pixel of A's highest point;
//!   - "on top of A" / "on A": the centre of A's visible pixels;
//!
//!   where a free table spot leaves `clearance_m` to every object (a search over a 4× downsampled
//!   distance transform of the table pixels). Anything else gets "I cannot tell where that is.";
//! - visual questions about presence ("is there…", "do you see…"), count ("how many…") and colour
//!   ("what colour is…"); which of the objects listed after a colon stands in the centre (the one
//!   nearest the middle of their image positions) or lies apart (the one whose nearest other is
//!   farthest): "Which of these stands in the centre: the cube a, the cube b and the cube c?";
//!   and a request to list what it sees ("list…", "what objects…"): one
//!   line per visible body, `name: where`, the body's name in words and where the image shows it:
//!   among the larger bodies whose outline holds its own, `inside the X` for the smallest whose
//!   top rises above its top, else `on top of the X` for the highest below it, else `on the
//!   table`; anything else gets "I cannot tell.".

use crate::geometry::{box_area, box_overlap, pixel_to_ray};
use crate::vlm::{ModelProfile, Vlm, VlmError, VlmQuery};
use graspgraph_types::{Frame, GroundTruthSegmentation, Point3, Vector3};
use regex::Regex;
use std::collections::HashMap;
use std::sync::LazyLock;

/// The stand-in VLM for simulator frames. Not a model: it reads ground truth.
#[derive(Debug, Clone)]
pub struct SimulatorVlm {
    profile: ModelProfile,
    aliases: HashMap<String, Vec<String>>,
    min_visible_pixels: usize,
    clearance_m: f64,
}

/// What one body looks like in one frame.
#[derive(Debug, Clone)]
struct BodyView {
    body: String,
    pixels: usize,
    /// `[u_min, v_min, u_max + 1, v_max + 1]`.
    bbox: [u32; 4],
    sum_uv: [f64; 2],
    sum_rgb: [f64; 3],
    /// The pixel showing the body's highest point (a lid's knob) and that height in the base
    /// frame, metres.
    highest: ([f64; 2], f64),
}

impl BodyView {
    fn centre(&self) -> [f64; 2] {
        let n = self.pixels.max(1) as f64;
        [self.sum_uv[0] / n, self.sum_uv[1] / n]
    }

    /// Half the larger side and half the diagonal of the body's box in the image, in metres at
    /// the depth of its centre: the room it needs on the table put down as it lies now, and
    /// whichever way it is turned.
    fn half_size_m(&self, frame: &Frame) -> [f64; 2] {
        let [u0, v0, u1, v1] = self.bbox;
        let (w, h) = (
            f64::from(u1.saturating_sub(u0)),
            f64::from(v1.saturating_sub(v0)),
        );
        let [u, v] = self.centre();
        // The centre pixel lies in the image: its coordinates are below width and height.
        let depth = frame.depth.get(u as u32, v as u32).map_or(0.0, f64::from);
        let metres = depth / frame.intrinsics.fx.max(1e-9) / 2.0;
        [w.max(h) * metres, w.hypot(h) * metres]
    }
}

/// Clearance kept around an object a free spot is asked "room for", beyond its half size.
const ROOM_MARGIN_M: f64 = 0.03;
/// The robot's base and shoulder as a body on the table: the radius around the base axis they
/// take, with the room the shoulder sweeps, metres (the UR10e's base is 0.19 m across).
const ROBOT_BASE_M: f64 = 0.15;
/// How far inside the table's edge a spot asked "room for" lies at least.
const EDGE_MARGIN_M: f64 = 0.06;

/// Lower case, `_`/`-` as spaces, single spaces, leading articles dropped.
fn normalise(text: &str) -> String {
    let lower = text.to_lowercase().replace(['_', '-'], " ");
    let words: Vec<&str> = lower
        .split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty())
        .collect();
    let skip = usize::from(matches!(words.first(), Some(&("the" | "a" | "an"))));
    words[skip.min(words.len())..].join(" ")
}

/// Whether `phrase` names `candidate`, allowing a plural.
fn same_name(phrase: &str, candidate: &str) -> bool {
    let (p, c) = (normalise(phrase), normalise(candidate));
    !c.is_empty()
        && (p == c
            || p.strip_suffix('s') == Some(c.as_str())
            || p.strip_suffix("es") == Some(c.as_str()))
}

/// Whether `text` mentions `candidate` as whole words.
fn mentions(text: &str, candidate: &str) -> bool {
    let (t, c) = (format!(" {} ", normalise(text)), normalise(candidate));
    !c.is_empty()
        && (t.contains(&format!(" {c} "))
            || t.contains(&format!(" {c}s "))
            || t.contains(&format!(" {c}es ")))
}

const TABLE: &str = "table";

static BETWEEN: LazyLock<Regex> = LazyLock::new(|| {
    // A constant pattern, exercised by the tests: it compiles.
    Regex::new(r"(?i)between\s+(.+?)\s+and\s+(.+)").expect("constant regex")
});
static NEAR: LazyLock<Regex> = LazyLock::new(|| {
    Regex::new(r"(?i)\b(?:near|next to|beside|close to|by)\s+(.+)").expect("constant regex")
});
static ROOM: LazyLock<Regex> = LazyLock::new(|| {
    Regex::new(r"(?i)\b(?:room|space|enough)\s+for\s+(.+)").expect("constant regex")
});
/// The whole "with room for A" clause, up to the next comma or stop.
static ROOM_CLAUSE: LazyLock<Regex> = LazyLock::new(|| {
    Regex::new(r"(?i),?\s*\b(?:with\s+)?(?:room|space|enough)\s+for\s+[^,;.]*")
        .expect("constant regex")
});
static INSIDE: LazyLock<Regex> =
    LazyLock::new(|| Regex::new(r"(?i)\b(?:in|inside|into)\s+(.+)").expect("constant regex"));
static KNOB: LazyLock<Regex> = LazyLock::new(|| {
    Regex::new(r"(?i)\b(?:knob|handle)\b.*?\b(?:on|of)\s+(.+)").expect("constant regex")
});
static ON: LazyLock<Regex> =
    LazyLock::new(|| Regex::new(r"(?i)\b(?:on top of|on)\s+(.+)").expect("constant regex"));
static FREE: LazyLock<Regex> = LazyLock::new(|| {
    Regex::new(r"(?i)\b(?:free|empty|clear|open|space|spot|place)\b").expect("constant regex")
});
static COUNT: LazyLock<Regex> = LazyLock::new(|| {
    Regex::new(r"(?i)how many\s+(.+?)(?:\s+(?:are|is|do|can|could|on|in)\b.*)?\??$")
        .expect("constant regex")
});
static COLOUR: LazyLock<Regex> = LazyLock::new(|| {
    Regex::new(r"(?i)what\s+colou?r\s+(?:is|are)\s+(.+?)\??$").expect("constant regex")
});
static LIST: LazyLock<Regex> = LazyLock::new(|| {
    Regex::new(r"(?i)^\s*(?:please\s+)?(?:list|name|enumerate)\b|\b(?:what|which)\s+(?:objects|things|items)\b")
        .expect("constant regex")
});
static WHICH: LazyLock<Regex> = LazyLock::new(|| {
    Regex::new(r"(?i)\bwhich\s+of\s+(?:these|them|the\s+following)\b([^:]*):\s*([^?]+)")
        .expect("constant regex")
});
static CENTRE: LazyLock<Regex> =
    LazyLock::new(|| Regex::new(r"(?i)\b(?:cent(?:re|er)|middle)\b").expect("constant regex"));
static APART: LazyLock<Regex> = LazyLock::new(|| {
    Regex::new(r"(?i)\b(?:apart|alone|away|isolated|odd)\b").expect("constant regex")
});
static PRESENCE: LazyLock<Regex> = LazyLock::new(|| {
    Regex::new(r"(?i)^\s*(?:is there|are there|do you see|can you see|is|are)\s+(.+?)\??$")
        .expect("constant regex")
});

/// Named colours for VQA, in sRGB.
const PALETTE: &[(&str, [f64; 3])] = &[
    ("red", [190.0, 30.0, 30.0]),
    ("orange", [240.0, 140.0, 20.0]),
    ("yellow", [235.0, 215.0, 40.0]),
    ("green", [50.0, 160.0, 60.0]),
    ("blue", [40.0, 70.0, 200.0]),
    ("purple", [110.0, 40.0, 120.0]),
    ("pink", [240.0, 140.0, 180.0]),
    ("brown", [120.0, 80.0, 40.0]),
    ("white", [240.0, 240.0, 240.0]),
    ("grey", [128.0, 128.0, 128.0]),
    ("black", [20.0, 20.0, 20.0]),
];

/// Downsampling of the free-space search grid.
const FREE_GRID_STEP: u32 = 4;

impl SimulatorVlm {
    /// A stand-in VLM answering in Qwen2.5-VL's format. `aliases` maps node names to other names
    /// the planner may use for them (e.g. `"large_box" → ["big box", "fruit box"]`); a word
    /// shared by several bodies ("fruit") makes count questions work over a category.
    pub fn new(aliases: HashMap<String, Vec<String>>) -> Self {
        Self {
            profile: ModelProfile::qwen2_5_vl(),
            aliases,
            min_visible_pixels: 30,
            clearance_m: 0.05,
        }
    }

    /// Whether `phrase` names `body`, by node name or alias.
    fn names(&self, phrase: &str, body: &str) -> bool {
        same_name(phrase, body)
            || self
                .aliases
                .get(body)
                .is_some_and(|a| a.iter().any(|alias| same_name(phrase, alias)))
    }

    /// Whether `text` mentions `body` (name or alias), and how long the mention is.
    fn mention_length(&self, text: &str, body: &str) -> Option<usize> {
        std::iter::once(body)
            .chain(
                self.aliases
                    .get(body)
                    .into_iter()
                    .flatten()
                    .map(String::as_str),
            )
            .filter(|name| mentions(text, name))
            .map(str::len)
            .max()
    }

    /// Per-body pixel statistics of the frame (one pass, indexed by instance id).
    fn body_views(frame: &Frame, gt: &GroundTruthSegmentation) -> Vec<BodyView> {
        let width = frame.depth.width.max(1);
        let slots = gt
            .labels
            .iter()
            .map(|l| usize::from(l.id) + 1)
            .max()
            .unwrap_or(1);
        let mut views: Vec<Option<BodyView>> = vec![None; slots];
        for label in gt.labels.iter().filter(|l| l.id != 0) {
            views[usize::from(label.id)] = Some(BodyView {
                body: label.body.clone(),
                pixels: 0,
                bbox: [u32::MAX, u32::MAX, 0, 0],
                sum_uv: [0.0; 2],
                sum_rgb: [0.0; 3],
                highest: ([0.0; 2], f64::NEG_INFINITY),
            });
        }
        let rgb = frame.rgb.as_raw();
        // Height in the base frame of a camera-frame point: the base z axis seen from the camera.
        let up = frame.base_from_camera.rotation.inverse() * Vector3::z();
        let lift = frame.base_from_camera.translation.z;
        for (i, &id) in gt.ids.iter().enumerate() {
            let Some(Some(view)) = views.get_mut(usize::from(id)) else {
                continue;
            };
            // i indexes a width×height image: both fit in u32.
            let (u, v) = (i as u32 % width, i as u32 / width);
            view.pixels += 1;
            view.bbox = [
                view.bbox[0].min(u),
                view.bbox[1].min(v),
                view.bbox[2].max(u + 1),
                view.bbox[3].max(v + 1),
            ];
            view.sum_uv[0] += f64::from(u);
            view.sum_uv[1] += f64::from(v);
            if let Some(&d) = frame.depth.data.get(i)
                && d.is_finite()
                && d > 0.0
            {
                let (x, y) = pixel_to_ray(&frame.intrinsics, f64::from(u), f64::from(v));
                let d = f64::from(d);
                let z = up.dot(&Vector3::new(x * d, y * d, d)) + lift;
                if z > view.highest.1 {
                    view.highest = ([f64::from(u), f64::from(v)], z);
                }
            }
            if let Some(px) = rgb.get(3 * i..3 * i + 3) {
                for (s, c) in view.sum_rgb.iter_mut().zip(px) {
                    *s += f64::from(*c);
                }
            }
        }
        let mut out: Vec<BodyView> = views
            .into_iter()
            .flatten()
            .filter(|v| v.pixels > 0)
            .collect();
        out.sort_by(|a, b| a.body.cmp(&b.body));
        out
    }

    /// The visible bodies matching `phrase`, exact node names first.
    fn find<'a>(&self, views: &'a [BodyView], phrase: &str) -> Vec<&'a BodyView> {
        let mut found: Vec<&BodyView> = views
            .iter()
            .filter(|v| v.pixels >= self.min_visible_pixels && self.names(phrase, &v.body))
            .collect();
        found.sort_by_key(|v| !same_name(phrase, &v.body));
        found
    }

    /// The visible body `text` mentions with the longest name (so "red onion" beats "onion").
    fn mentioned<'a>(&self, views: &'a [BodyView], text: &str) -> Option<&'a BodyView> {
        views
            .iter()
            .filter(|v| v.pixels >= self.min_visible_pixels && v.body != TABLE)
            .filter_map(|v| self.mention_length(text, &v.body).map(|n| (n, v)))
            .max_by_key(|(n, _)| *n)
            .map(|(_, v)| v)
    }

    fn presence(&self, views: &[BodyView], object: &str) -> String {
        if self.find(views, object).is_empty() {
            "0"
        } else {
            "1"
        }
        .to_string()
    }

    fn boxes(&self, frame: &Frame, views: &[BodyView], objects: &[String]) -> String {
        let (w, h) = (frame.depth.width, frame.depth.height);
        let items: Vec<String> = objects
            .iter()
            .filter_map(|object| {
                let view = self.find(views, object).into_iter().next()?;
                let (x1, y1) =
                    self.profile
                        .from_image(f64::from(view.bbox[0]), f64::from(view.bbox[1]), w, h);
                let (x2, y2) =
                    self.profile
                        .from_image(f64::from(view.bbox[2]), f64::from(view.bbox[3]), w, h);
                Some(format!(
                    "    {{\"bbox_2d\": [{}, {}, {}, {}], \"label\": \"{}\"}}",
                    x1.floor(),
                    y1.floor(),
                    x2.ceil(),
                    y2.ceil(),
                    object.replace('"', "'")
                ))
            })
            .collect();
        format!("```json\n[\n{}\n]\n```", items.join(",\n"))
    }

    fn point(
        &self,
        frame: &Frame,
        gt: &GroundTruthSegmentation,
        views: &[BodyView],
        request: &str,
    ) -> String {
        let grid = FreeGrid::new(frame, gt, self, FREE_GRID_STEP);
        let lower = request.to_lowercase();
        // "room for the lid": a free spot must keep the clearance that object needs; next to
        // or between objects as it lies now (closeness matters there), elsewhere turned any way.
        let room = ROOM
            .captures(&lower)
            .and_then(|c| self.mentioned(views, &c[1]))
            .map(|view| view.half_size_m(frame));
        let clearance = |r: f64| self.clearance_m.max(r + ROOM_MARGIN_M);
        let clearance_m = room.map_or(self.clearance_m, |[side, _]| clearance(side));
        // Where the spot is, without the clause naming what it needs room for ("next to the
        // apple, with room for the lemon": the lemon is not a neighbour).
        let lower = ROOM_CLAUSE.replace(&lower, "");
        let pixel = if let Some(c) = BETWEEN.captures(&lower) {
            let a = self.mentioned(views, &c[1]);
            let b = self.mentioned(views, &c[2]);
            a.zip(b).and_then(|(a, b)| {
                let (ca, cb) = (a.centre(), b.centre());
                grid.free_nearest(
                    &[[(ca[0] + cb[0]) / 2.0, (ca[1] + cb[1]) / 2.0]],
                    clearance_m,
                )
            })
        } else if let Some(c) = NEAR.captures(&lower) {
            let group: Vec<[f64; 2]> = views
                .iter()
                .filter(|v| v.pixels >= self.min_visible_pixels && v.body != TABLE)
                .filter(|v| self.mention_length(&c[1], &v.body).is_some())
                .map(BodyView::centre)
                .collect();
            (!group.is_empty())
                .then(|| grid.free_nearest(&group, clearance_m))
                .flatten()
        } else if room.is_some() && FREE.is_match(&lower) {
            let centre = [
                f64::from(frame.depth.width) / 2.0,
                f64::from(frame.depth.height) / 2.0,
            ];
            let diagonal = room.map_or(self.clearance_m, |[_, diagonal]| clearance(diagonal));
            grid.roomy_nearest(centre, diagonal)
        } else if let Some(container) = INSIDE
            .captures(&lower)
            .and_then(|c| self.mentioned(views, &c[1]))
        {
            grid.deepest_inside(&container.body)
        } else if let Some(target) = KNOB
            .captures(&lower)
            .and_then(|c| self.mentioned(views, &c[1]))
            .filter(|t| t.highest.1.is_finite())
        {
            Some(target.highest.0)
        } else if let Some(target) = ON
            .captures(&lower)
            .and_then(|c| self.mentioned(views, &c[1]))
        {
            grid.nearest_of(&target.body, target.centre())
        } else if FREE.is_match(&lower) {
            grid.deepest_inside(TABLE)
        } else {
            None
        };
        match pixel {
            Some([u, v]) => {
                let (x, y) = self
                    .profile
                    .from_image(u, v, frame.depth.width, frame.depth.height);
                format!(
                    "<points x1=\"{}\" y1=\"{}\" alt=\"{}\">{}</points>",
                    x.round(),
                    y.round(),
                    request.replace('"', "'"),
                    request.replace(['<', '>'], "")
                )
            }
            None => "I cannot tell where that is.".to_string(),
        }
    }

    /// Which of the objects in `list` ("the cube a, the cube b and the cube c") fits
    /// `criterion` (in the centre, apart from the others), by their image positions.
    fn which(&self, views: &[BodyView], criterion: &str, list: &str) -> String {
        let phrases: Vec<&str> = list
            .split([',', ';'])
            .flat_map(|p| p.split(" and "))
            .flat_map(|p| p.split(" or "))
            .map(str::trim)
            .filter(|p| !p.is_empty())
            .collect();
        let found: Option<Vec<&BodyView>> =
            phrases.iter().map(|p| self.mentioned(views, p)).collect();
        let Some(found) = found.filter(|f| f.len() >= 2) else {
            return "I cannot tell.".to_string();
        };
        let centres: Vec<[f64; 2]> = found.iter().map(|v| v.centre()).collect();
        let distance = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
        let n = centres.len() as f64;
        let middle = centres
            .iter()
            .fold([0.0, 0.0], |m, c| [m[0] + c[0] / n, m[1] + c[1] / n]);
        let isolation = |i: usize| {
            centres
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != i)
                .map(|(_, c)| distance(*c, centres[i]))
                .fold(f64::INFINITY, f64::min)
        };
        let best = if CENTRE.is_match(criterion) {
            (0..centres.len()).min_by(|&a, &b| {
                distance(centres[a], middle).total_cmp(&distance(centres[b], middle))
            })
        } else if APART.is_match(criterion) {
            (0..centres.len()).max_by(|&a, &b| isolation(a).total_cmp(&isolation(b)))
        } else {
            None
        };
        best.map_or_else(
            || "I cannot tell.".to_string(),
            |i| format!("The {}.", spoken(&found[i].body)),
        )
    }

    /// One line per visible body, `name: where` (see the module doc).
    fn inventory(&self, views: &[BodyView]) -> String {
        let visible: Vec<&BodyView> = views
            .iter()
            .filter(|v| v.pixels >= self.min_visible_pixels && !self.names(TABLE, &v.body))
            .collect();
        if visible.is_empty() {
            return "I see no objects on the table.".to_string();
        }
        let area = |b: &[u32; 4]| box_area(&b.map(f64::from));
        let lines: Vec<String> = visible
            .iter()
            .map(|view| {
                let b = view.bbox;
                // Larger outlines holding 90 % of this one: what it sits in or on.
                let holders: Vec<&&BodyView> = visible
                    .iter()
                    .filter(|other| other.body != view.body && area(&other.bbox) > area(&b))
                    .filter(|other| {
                        box_overlap(&b.map(f64::from), &other.bbox.map(f64::from)) >= 0.9 * area(&b)
                    })
                    .collect();
                // One whose top rises above this one's encloses it (the smallest such); else it
                // rests on the highest one below its top (a disc on the next larger disc).
                let enclosing = holders
                    .iter()
                    .filter(|h| h.highest.1 > view.highest.1)
                    .min_by(|x, y| area(&x.bbox).total_cmp(&area(&y.bbox)));
                let under = holders
                    .iter()
                    .filter(|h| h.highest.1 <= view.highest.1)
                    .max_by(|x, y| x.highest.1.total_cmp(&y.highest.1));
                let place = match (enclosing, under) {
                    (Some(h), _) => format!("inside the {}", spoken(&h.body)),
                    (None, Some(h)) => format!("on top of the {}", spoken(&h.body)),
                    (None, None) => "on the table".to_string(),
                };
                format!("{}: {place}", spoken(&view.body))
            })
            .collect();
        lines.join("\n")
    }

    fn vqa(&self, gt: &GroundTruthSegmentation, views: &[BodyView], question: &str) -> String {
        if let Some(c) = WHICH.captures(question) {
            return self.which(views, &c[1], &c[2]);
        }
        if LIST.is_match(question) {
            return self.inventory(views);
        }
        if let Some(c) = COUNT.captures(question) {
            let phrase = &c[1];
            let n = views
                .iter()
                .filter(|v| v.pixels >= self.min_visible_pixels && self.names(phrase, &v.body))
                .count();
            return n.to_string();
        }
        if let Some(c) = COLOUR.captures(question) {
            return match self.find(views, &c[1]).first() {
                Some(view) => {
                    let n = view.pixels.max(1) as f64;
                    let mean = view.sum_rgb.map(|s| s / n);
                    let name = PALETTE
                        .iter()
                        .min_by(|a, b| {
                            colour_distance(&a.1, &mean).total_cmp(&colour_distance(&b.1, &mean))
                        })
                        .map_or("grey", |(name, _)| name);
                    format!("It is {name}.")
                }
                None => "I cannot see it.".to_string(),
            };
        }
        if let Some(c) = PRESENCE.captures(question) {
            let phrase = &c[1];
            let known = gt
                .labels
                .iter()
                .map(|l| l.body.as_str())
                .chain(self.aliases.keys().map(String::as_str))
                .any(|body| self.mention_length(phrase, body).is_some());
            if known
                || views
                    .iter()
                    .any(|v| self.mention_length(phrase, &v.body).is_some())
            {
                let seen = views.iter().any(|v| {
                    v.pixels >= self.min_visible_pixels
                        && self.mention_length(phrase, &v.body).is_some()
                });
                return if seen { "Yes." } else { "No." }.to_string();
            }
        }
        "I cannot tell.".to_string()
    }
}

/// A node name as words (`large_box` → `large box`).
fn spoken(name: &str) -> String {
    name.replace('_', " ")
}

/// Distance between colours, on chromaticity and brightness, so shading changes little.
fn colour_distance(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    let sum = |c: &[f64; 3]| (c[0] + c[1] + c[2]).max(1.0);
    let (sa, sb) = (sum(a), sum(b));
    let chroma: f64 = (0..3).map(|i| (a[i] / sa - b[i] / sb).powi(2)).sum();
    chroma * 9.0 + ((sa - sb) / 765.0).powi(2)
}

/// The segmentation on a coarse grid with, per cell, the distance to the nearest cell of another
/// body (cells), for free-space search.
struct FreeGrid<'a> {
    step: u32,
    cols: usize,
    rows: usize,
    /// Body name per cell (`None`: background).
    cells: Vec<Option<&'a str>>,
    /// Depth per cell, metres (0 where unknown).
    depth: Vec<f32>,
    /// Horizontal distance per cell from the robot's base axis, metres (the base frame's z axis).
    from_base: Vec<f64>,
    fx: f64,
}

impl<'a> FreeGrid<'a> {
    fn new(frame: &Frame, gt: &'a GroundTruthSegmentation, vlm: &SimulatorVlm, step: u32) -> Self {
        let (w, h) = (frame.depth.width, frame.depth.height);
        let cols = w.div_ceil(step) as usize;
        let rows = h.div_ceil(step) as usize;
        let mut cells = Vec::with_capacity(cols * rows);
        let mut depth = Vec::with_capacity(cols * rows);
        let mut heights = Vec::with_capacity(cols * rows);
        let mut from_base = Vec::with_capacity(cols * rows);
        for r in 0..rows as u32 {
            for c in 0..cols as u32 {
                let (u, v) = ((c * step).min(w - 1), (r * step).min(h - 1));
                let id = gt.ids.get((v * w + u) as usize).copied().unwrap_or(0);
                let body = gt.labels.iter().find(|l| l.id == id).map(|l| {
                    if vlm.names(TABLE, &l.body) {
                        TABLE
                    } else {
                        l.body.as_str()
                    }
                });
                let d = frame.depth.get(u, v).unwrap_or(0.0);
                let (x, y) = pixel_to_ray(&frame.intrinsics, f64::from(u), f64::from(v));
                let d64 = f64::from(d);
                let p = frame.base_from_camera * Point3::new(x * d64, y * d64, d64);
                let z = p.z;
                from_base.push(p.x.hypot(p.y));
                cells.push(body);
                depth.push(d);
                heights.push((id == 0 && d > 0.0).then_some(z));
            }
        }
        // Unlabelled pixels are the table when they lie at the height most of them share (the
        // floor past the table's edge lies far lower).
        let mut background: Vec<f64> = heights.iter().flatten().copied().collect();
        if !background.is_empty() {
            let mid = background.len() / 2;
            let (_, &mut table_z, _) = background.select_nth_unstable_by(mid, f64::total_cmp);
            for (cell, z) in cells.iter_mut().zip(&heights) {
                if z.is_some_and(|z| (z - table_z).abs() < 0.02) {
                    *cell = Some(TABLE);
                }
            }
        }
        Self {
            step,
            cols,
            rows,
            cells,
            depth,
            from_base,
            fx: frame.intrinsics.fx,
        }
    }

    /// Chamfer distance (cells) from every cell to the nearest cell not of `body`.
    fn distance_within(&self, body: &str) -> Vec<f64> {
        // Image borders count as "not body".
        self.distance_from(|c| c != Some(body), 0.0)
    }

    /// Chamfer distance (cells) from every cell to the nearest cell of a body other than the
    /// table; past the image's border nothing is assumed.
    fn distance_to_bodies(&self) -> Vec<f64> {
        self.distance_from(|c| c.is_some_and(|b| b != TABLE), f64::INFINITY)
    }

    /// Chamfer distance (cells) from every cell to the nearest cell where `obstacle` holds;
    /// `border` is the distance of cells outside the image.
    fn distance_from(&self, obstacle: impl Fn(Option<&str>) -> bool, border: f64) -> Vec<f64> {
        let (cols, rows) = (self.cols, self.rows);
        let mut d: Vec<f64> = self
            .cells
            .iter()
            .map(|c| if obstacle(*c) { 0.0 } else { f64::INFINITY })
            .collect();
        let diag = std::f64::consts::SQRT_2;
        let at = |d: &Vec<f64>, r: isize, c: isize| {
            if r < 0 || c < 0 || r >= rows as isize || c >= cols as isize {
                border
            } else {
                d[r as usize * cols + c as usize]
            }
        };
        for r in 0..rows as isize {
            for c in 0..cols as isize {
                let i = r as usize * cols + c as usize;
                let best = d[i]
                    .min(at(&d, r, c - 1) + 1.0)
                    .min(at(&d, r - 1, c) + 1.0)
                    .min(at(&d, r - 1, c - 1) + diag)
                    .min(at(&d, r - 1, c + 1) + diag);
                d[i] = best;
            }
        }
        for r in (0..rows as isize).rev() {
            for c in (0..cols as isize).rev() {
                let i = r as usize * cols + c as usize;
                let best = d[i]
                    .min(at(&d, r, c + 1) + 1.0)
                    .min(at(&d, r + 1, c) + 1.0)
                    .min(at(&d, r + 1, c + 1) + diag)
                    .min(at(&d, r + 1, c - 1) + diag);
                d[i] = best;
            }
        }
        d
    }

    fn pixel(&self, i: usize) -> [f64; 2] {
        let half = f64::from(self.step) / 2.0;
        [
            ((i % self.cols) as f64) * f64::from(self.step) + half,
            ((i / self.cols) as f64) * f64::from(self.step) + half,
        ]
    }

    /// The cell of `body` farthest from everything else.
    fn deepest_inside(&self, body: &str) -> Option<[f64; 2]> {
        let d = self.distance_within(body);
        d.iter()
            .enumerate()
            .filter(|(_, x)| x.is_finite() && **x > 0.0)
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map(|(i, _)| self.pixel(i))
    }

    /// The table cell that leaves `clearance_m` to every object and whose farthest `targets`
    /// is nearest (next to all of them); when none leaves that clearance, the table cell with
    /// the most clearance near them.
    fn free_nearest(&self, targets: &[[f64; 2]], clearance_m: f64) -> Option<[f64; 2]> {
        let d = self.distance_within(TABLE);
        let step = f64::from(self.step);
        let distance_to = |i: usize| {
            let p = self.pixel(i);
            targets
                .iter()
                .map(|t| (p[0] - t[0]).hypot(p[1] - t[1]))
                .fold(0.0, f64::max)
        };
        let roomy = (0..d.len())
            .filter(|&i| {
                let depth = f64::from(self.depth[i]);
                depth > 0.0 && d[i] * step * depth / self.fx >= clearance_m
            })
            .min_by(|&a, &b| distance_to(a).total_cmp(&distance_to(b)));
        roomy
            .or_else(|| {
                (0..d.len()).filter(|&i| d[i] > 0.0).max_by(|&a, &b| {
                    (d[a] - distance_to(a) / step * 0.1)
                        .total_cmp(&(d[b] - distance_to(b) / step * 0.1))
                })
            })
            .map(|i| self.pixel(i))
    }

    /// The table cell nearest `target` with `clearance_m` to every other body and to the robot's
    /// base ([`ROBOT_BASE_M`] around its axis: the robot stands in the view as a body does), and
    /// at least [`EDGE_MARGIN_M`] to the table's edge (an object may overhang the edge a little,
    /// not lie on another); when none has, the table cell farthest from the bodies.
    fn roomy_nearest(&self, target: [f64; 2], clearance_m: f64) -> Option<[f64; 2]> {
        let bodies = self.distance_to_bodies();
        let edge = self.distance_within(TABLE);
        let step = f64::from(self.step);
        let metres = |cells: f64, i: usize| cells * step * f64::from(self.depth[i]) / self.fx;
        let on_table = |i: usize| {
            self.cells[i] == Some(TABLE)
                && self.depth[i] > 0.0
                && metres(edge[i], i) >= EDGE_MARGIN_M
        };
        let distance_to = |i: usize| {
            let p = self.pixel(i);
            (p[0] - target[0]).hypot(p[1] - target[1])
        };
        (0..self.cells.len())
            .filter(|&i| {
                on_table(i)
                    && metres(bodies[i], i) >= clearance_m
                    && self.from_base[i] >= ROBOT_BASE_M + clearance_m
            })
            .min_by(|&a, &b| distance_to(a).total_cmp(&distance_to(b)))
            .or_else(|| {
                (0..self.cells.len())
                    .filter(|&i| on_table(i) && bodies[i].is_finite())
                    .max_by(|&a, &b| bodies[a].total_cmp(&bodies[b]))
            })
            .map(|i| self.pixel(i))
    }

    /// The cell of `body` nearest `target`.
    fn nearest_of(&self, body: &str, target: [f64; 2]) -> Option<[f64; 2]> {
        (0..self.cells.len())
            .filter(|&i| self.cells[i] == Some(body))
            .min_by(|&a, &b| {
                let (pa, pb) = (self.pixel(a), self.pixel(b));
                (pa[0] - target[0])
                    .hypot(pa[1] - target[1])
                    .total_cmp(&(pb[0] - target[0]).hypot(pb[1] - target[1]))
            })
            .map(|i| self.pixel(i))
    }
}

impl Vlm for SimulatorVlm {
    fn profile(&self) -> &ModelProfile {
        &self.profile
    }

    fn ask(&mut self, query: &VlmQuery, frame: &Frame) -> Result<String, VlmError> {
        let gt = frame.ground_truth.as_ref().ok_or_else(|| VlmError::Model {
            model: "simulator-vlm".into(),
            detail: "the frame carries no ground-truth segmentation: the simulator VLM only works on simulator frames; configure a real VLM endpoint for camera frames".into(),
        })?;
        let views = Self::body_views(frame, gt);
        Ok(match query {
            VlmQuery::Presence { object } => self.presence(&views, object),
            VlmQuery::Boxes { objects } => self.boxes(frame, &views, objects),
            VlmQuery::Point { request } => self.point(frame, gt, &views, request),
            VlmQuery::Vqa { question } => self.vqa(gt, &views, question),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::lift_pixel;
    use crate::parse::{parse_boxes, parse_point, parse_presence};
    use crate::synth::{SynthObject, SynthScene};

    fn scene() -> SynthScene {
        SynthScene::table_with(
            0.0,
            vec![
                SynthObject::sphere("apple", [0.45, -0.15], 0.04).with_colour([200, 30, 30]),
                SynthObject::sphere("orange", [0.55, 0.15], 0.04).with_colour([240, 140, 20]),
                SynthObject::cylinder("large_box", [0.7, 0.0], 0.08, 0.05)
                    .with_colour([60, 80, 200]),
            ],
        )
    }

    fn vlm() -> SimulatorVlm {
        SimulatorVlm::new(HashMap::from([
            ("apple".to_string(), vec!["fruit".to_string()]),
            ("orange".to_string(), vec!["fruit".to_string()]),
            ("large_box".to_string(), vec!["big box".to_string()]),
        ]))
    }

    fn ask(frame: &Frame, query: VlmQuery) -> String {
        vlm().ask(&query, frame).expect("simulator frame")
    }

    #[test]
    fn presence_and_boxes_come_from_ground_truth() {
        let frame = &scene().frames(0.0, 1)[0];
        let yes = ask(
            frame,
            VlmQuery::Presence {
                object: "big box".into(),
            },
        );
        assert_eq!(parse_presence(&yes), Ok(true));
        let no = ask(
            frame,
            VlmQuery::Presence {
                object: "yarn".into(),
            },
        );
        assert_eq!(parse_presence(&no), Ok(false));
        let answer = ask(
            frame,
            VlmQuery::Boxes {
                objects: vec!["apple".into(), "yarn".into()],
            },
        );
        let boxes = parse_boxes(
            &answer,
            vlm().profile(),
            frame.depth.width,
            frame.depth.height,
        )
        .expect(&answer);
        assert_eq!(boxes.len(), 1);
        assert_eq!(boxes[0].label, "apple");
        // The box centre lifts to a point near the apple.
        let [x0, y0, x1, y1] = boxes[0].bbox_px;
        let p = lift_pixel(frame, (x0 + x1) / 2.0, (y0 + y1) / 2.0).expect("depth");
        assert!((p.x - 0.45).hypot(p.y + 0.15) < 0.02, "{p}");
    }

    #[test]
    fn point_requests_land_where_asked() {
        let frame = &scene().frames(0.0, 1)[0];
        let point = |request: &str| {
            let answer = ask(
                frame,
                VlmQuery::Point {
                    request: request.into(),
                },
            );
            let [u, v] = parse_point(
                &answer,
                vlm().profile(),
                frame.depth.width,
                frame.depth.height,
            )
            .unwrap_or_else(|e| panic!("{request}: {e}"));
            lift_pixel(frame, u, v).expect("depth")
        };
        let between = point("a free spot between the apple and the orange");
        assert!(
            (between.x - 0.5).abs() < 0.03 && between.y.abs() < 0.03,
            "{between}"
        );
        assert!(between.z.abs() < 0.005, "on the table: {between}");
        let near = point("somewhere near the apple");
        let apple = Point3::new(0.45, -0.15, 0.04);
        let gap = (near.x - apple.x).hypot(near.y - apple.y);
        assert!((0.04..0.15).contains(&gap), "{near}: {gap}");
        let group = point("a spot next to the group of the apple and the orange");
        assert!(
            (group.x - 0.5).hypot(group.y) < 0.05,
            "near the middle of the group: {group}"
        );
        let inside = point("a free spot in the big box");
        assert!(
            (inside.x - 0.7).hypot(inside.y) < 0.03 && inside.z > 0.09,
            "{inside}"
        );
        let on = point("on top of the orange");
        assert!(
            (on.x - 0.55).hypot(on.y - 0.15) < 0.02 && on.z > 0.06,
            "{on}"
        );
        // The orange's highest visible point: near its top.
        let knob = point("the handle on the orange");
        assert!(
            (knob.x - 0.55).hypot(knob.y - 0.15) < 0.03 && knob.z > 0.06,
            "{knob}"
        );
        let free = point("free spot on the table");
        for o in &scene().objects {
            assert!(
                (free.x - o.xy[0]).hypot(free.y - o.xy[1]) > 0.1,
                "{free} near {}",
                o.name
            );
        }
        let unknown = ask(
            frame,
            VlmQuery::Point {
                request: "the meaning of life".into(),
            },
        );
        assert!(parse_point(&unknown, vlm().profile(), 10, 10).is_err());
    }

    #[test]
    fn vqa_answers_presence_count_and_colour_only() {
        let frame = &scene().frames(0.0, 1)[0];
        let vqa = |q: &str| ask(frame, VlmQuery::Vqa { question: q.into() });
        assert_eq!(vqa("How many fruits are on the table?"), "2");
        assert_eq!(vqa("Is there an apple?"), "Yes.");
        assert_eq!(vqa("Do you see the large box?"), "Yes.");
        assert_eq!(vqa("What colour is the orange?"), "It is orange.");
        assert_eq!(vqa("What color is the apple?"), "It is red.");
        assert_eq!(vqa("What colour is the big box?"), "It is blue.");
        assert_eq!(vqa("Why is the sky blue?"), "I cannot tell.");
    }

    #[test]
    fn which_of_several_stands_in_the_centre_or_lies_apart() {
        let frame = &scene().frames(0.0, 1)[0];
        let vqa = |q: &str| ask(frame, VlmQuery::Vqa { question: q.into() });
        // The apple (0.45, -0.15), the orange (0.55, 0.15) and the box (0.7, 0.0): the box is
        // nearest their middle (0.13 m), the apple farthest from its nearest neighbour (0.29 m).
        assert_eq!(
            vqa("Which of these stands in the centre: apple, orange, large box?"),
            "The large box."
        );
        assert_eq!(
            vqa(
                "Which of these lies apart from the others: the apple, the orange and the big box?"
            ),
            "The apple."
        );
        assert_eq!(
            vqa("Which of these stands in the centre: apple, yarn?"),
            "I cannot tell."
        );
    }

    #[test]
    fn the_inventory_lists_visible_bodies_and_what_they_sit_on() {
        let frame = &scene().frames(0.0, 1)[0];
        let list = |frame: &Frame| {
            ask(
                frame,
                VlmQuery::Vqa {
                    question: "List every object you can see on the table, one per line.".into(),
                },
            )
        };
        assert_eq!(
            list(frame),
            "apple: on the table\nlarge box: on the table\norange: on the table"
        );
        // A ball resting on the box's top: its outline lies within the box's and it is higher.
        let mut stacked = scene();
        let mut ball = SynthObject::sphere("orange", [0.7, 0.0], 0.03);
        ball.lift = 0.1 + 0.03;
        stacked.objects[1] = ball;
        let frame = &stacked.frames(0.0, 1)[0];
        assert!(
            list(frame).contains("orange: on top of the large box"),
            "{}",
            list(frame)
        );
        // A tower of discs, each a little smaller: each rests on the next larger one.
        let disc = |name: &str, radius: f64, level: f64| {
            let mut d = SynthObject::cylinder(name, [0.6, 0.0], radius, 0.0125);
            d.lift = 0.0125 + 0.025 * level;
            d
        };
        let tower = SynthScene::table_with(
            0.0,
            vec![
                disc("disc_3", 0.065, 0.0),
                disc("disc_2", 0.05, 1.0),
                disc("disc_1", 0.035, 2.0),
            ],
        );
        assert_eq!(
            list(&tower.frames(0.0, 1)[0]),
            "disc 1: on top of the disc 2\ndisc 2: on top of the disc 3\ndisc 3: on the table"
        );
        let empty = SynthScene::table_with(0.0, Vec::new());
        assert_eq!(
            list(&empty.frames(0.0, 1)[0]),
            "I see no objects on the table."
        );
    }

    #[test]
    fn frames_without_ground_truth_are_refused() {
        let mut frame = scene().frames(0.0, 1).remove(0);
        frame.ground_truth = None;
        let err = vlm().ask(
            &VlmQuery::Presence {
                object: "apple".into(),
            },
            &frame,
        );
        assert!(matches!(err, Err(VlmError::Model { .. })));
    }
}
