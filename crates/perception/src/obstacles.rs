//! Obstacles from what the camera saw: the planning scene of the perceived world.
//!
//! A real robot cannot ask its world where the bodies are; the motion planner avoids what the
//! wrist camera saw instead. One look ([`observe`]: the frames of a scan, or a single frame
//! from where the arm stands) gives an [`Observation`]:
//! - the table: the fitted plane, as a slab under it over the part of the table the views saw
//!   and a margin of unseen table around it;
//! - each located body's voxels (the scan's fused cluster matched to its boxes);
//! - the rest of the depth above the table, every voxel of the whole views' fused cloud that no
//!   located body explains, in connected groups;
//! - the space over the table that no frame looked at, up to a height (the caller decides how
//!   long it counts: the interaction layer's cell, until the whole table has been seen).
//!
//! A [`PerceivedScene`] turns an observation into a [`PlanningScene`] and keeps it in step with
//! the scene graph and the robot: the bodies' shapes are read from their voxels (a box from the
//! table up to the top seen; an open container's floor and the walls where its cluster shows
//! them; a lid's plate and knob), groups of unexplained depth that hold the coordinates of a body
//! the scene graph knows ([`PerceivedScene::resolve`]) become that body, and the rest stays
//! occupied space: columns of voxels from the table up to the depth seen. Every perceived body
//! and voxel carries the safety margin ([`ObstacleConfig::margin_m`]) as
//! [`NamedObstacle::margin_m`], so that the planner keeps clear of it while grasp widths and
//! support heights are read from the shapes as seen. The execution layer moves a picked body to
//! the hand and puts a placed one where the robot reports it came to rest
//! ([`PerceivedScene::planning_scene_mut`]); the next look replaces the rest.

use crate::cloud::{CloudConfig, CloudError, Plane, fuse_views};
use crate::geometry::pixel_to_ray;
use crate::locate::{bounds, seen_sphere};
use graspgraph_types::{
    Frame, Isometry3, NamedObstacle, PlacedShape, PlanningScene, Shape, UnitQuaternion, Vector3,
};
use serde::{Deserialize, Serialize};
use std::collections::HashSet;

/// Tunables of the perceived planning scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObstacleConfig {
    /// Clearance the planner keeps from every perceived body and occupied voxel, on top of its
    /// own collision margin, metres (what the camera may have missed: unseen sides, noise).
    pub margin_m: f64,
    /// Edge of the occupancy columns for depth that no body explains, metres.
    pub voxel_m: f64,
    /// Edge of the height-map cells a body's shapes are read from, metres.
    pub cell_m: f64,
}

impl Default for ObstacleConfig {
    fn default() -> Self {
        Self {
            margin_m: 0.005,
            voxel_m: 0.01,
            cell_m: 0.005,
        }
    }
}

/// Name of the table in a perceived scene.
pub const TABLE: &str = "table";

/// Name of the obstacle made of the occupied voxels that no body explains.
pub const UNEXPLAINED: &str = "unexplained depth";

/// Half the thickness of the slab that stands for the table under its plane, metres.
const TABLE_HALF_THICKNESS_M: f64 = 0.02;

/// A body whose lowest voxel is within this of the table plane stands on the table, metres
/// (its box then reaches down to the plane: the camera never sees the underside).
const STANDING_GAP_M: f64 = 0.03;

/// How far the table is taken to reach beyond the part of it the views saw, metres. One look
/// sees only part of the table; where the camera has not looked the arm must not pass under its
/// plane (the arm's upper links swept through the unseen table on the way to the second vantage
/// point). A place there is taken to be over the table too.
const UNSEEN_TABLE_M: f64 = 0.3;

/// Pixel stride of the sample that finds how far the table reaches.
const TABLE_SAMPLE_STRIDE: usize = 4;

/// What one look around the table showed, before any of it is named after the scene graph.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// The table plane.
    pub plane: Plane,
    /// The table: a slab under the plane over the part of it the views saw.
    pub table: PlacedShape,
    /// The located bodies by name, each with the centroids of its voxels (base frame, metres).
    pub located: Vec<(String, Vec<[f64; 3]>)>,
    /// The voxels above the table that no located body explains, in connected groups.
    pub unexplained: Vec<Vec<[f64; 3]>>,
    /// The space over the table that no frame looked at, as boxes from the plane up to
    /// [`UNSEEN_HEIGHT_M`] (the robot's own base left out).
    pub unseen: Vec<PlacedShape>,
    /// Edge of the voxels, metres.
    pub voxel_m: f64,
}

/// Fuses the whole of every frame (not only the VLM's boxes) into one cloud above the table and
/// sorts its voxels: those of the `located` bodies (name and voxel centroids, as the scan
/// matched them) and those that no located body explains (farther than one voxel from all of
/// theirs).
///
/// # Errors
/// [`CloudError`] when there are no frames, a frame is malformed, or no table plane is seen.
pub fn observe(
    frames: &[Frame],
    located: Vec<(String, Vec<[f64; 3]>)>,
    cloud: &CloudConfig,
) -> Result<Observation, CloudError> {
    let fused = fuse_views(frames, cloud)?;
    let voxel_m = cloud.voxel_m;
    let key = |p: &[f64; 3]| {
        // Within the workspace the cast keeps the voxel index.
        (
            (p[0] / voxel_m).floor() as i64,
            (p[1] / voxel_m).floor() as i64,
            (p[2] / voxel_m).floor() as i64,
        )
    };
    let mut claimed: HashSet<(i64, i64, i64)> = HashSet::new();
    for (_, points) in &located {
        for p in points {
            let (x, y, z) = key(p);
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        claimed.insert((x + dx, y + dy, z + dz));
                    }
                }
            }
        }
    }
    let unexplained = fused
        .clusters
        .iter()
        .map(|members| {
            members
                .iter()
                .map(|&j| fused.voxels[j].centroid)
                .filter(|p| !claimed.contains(&key(p)))
                .collect::<Vec<_>>()
        })
        .filter(|group| group.len() >= cloud.min_cluster_voxels)
        .collect();
    let table = table_slab(frames, &fused.plane, cloud);
    Ok(Observation {
        unseen: unseen_space(frames, &fused.plane, &table),
        plane: fused.plane,
        table,
        located,
        unexplained,
        voxel_m,
    })
}

/// Name of the obstacle made of the space over the table that no frame has looked at.
pub const UNSEEN: &str = "unseen space";

/// How high over the table space no frame has looked at counts as occupied, metres: taller than
/// what stands on a table, lower than the vantage points the arm moves between.
const UNSEEN_HEIGHT_M: f64 = 0.25;

/// Edge of the squares of the table tested for having been looked at, metres.
const UNSEEN_CELL_M: f64 = 0.025;

/// Around the robot's base axis the space is its own (its base and shoulder), never an
/// obstacle for it, metres.
const ROBOT_BASE_CLEAR_M: f64 = 0.35;

/// The squares of the table under `table` whose centre on the plane no frame's image holds, in
/// runs along x, as boxes from the plane up to [`UNSEEN_HEIGHT_M`].
fn unseen_space(frames: &[Frame], plane: &Plane, table: &PlacedShape) -> Vec<PlacedShape> {
    let Shape::Box { half_extents } = table.shape else {
        return Vec::new();
    };
    let centre = table.pose.translation.vector;
    let (nx, ny) = (
        (2.0 * half_extents.x / UNSEEN_CELL_M).ceil() as usize,
        (2.0 * half_extents.y / UNSEEN_CELL_M).ceil() as usize,
    );
    let (x0, y0) = (centre.x - half_extents.x, centre.y - half_extents.y);
    let looked_at = |x: f64, y: f64| {
        let p = graspgraph_types::Point3::new(x, y, plane.z_at(x, y));
        frames.iter().any(|f| {
            let c = f.base_from_camera.inverse_transform_point(&p);
            let k = &f.intrinsics;
            c.z > 0.0 && {
                let (u, v) = (k.fx * c.x / c.z + k.cx, k.fy * c.y / c.z + k.cy);
                (0.0..f64::from(k.width)).contains(&u) && (0.0..f64::from(k.height)).contains(&v)
            }
        })
    };
    let mut out = Vec::new();
    for j in 0..ny {
        let y = y0 + (j as f64 + 0.5) * UNSEEN_CELL_M;
        let mut run: Option<usize> = None;
        for i in 0..=nx {
            let x = x0 + (i as f64 + 0.5) * UNSEEN_CELL_M;
            let unseen = i < nx && x.hypot(y) > ROBOT_BASE_CLEAR_M && !looked_at(x, y);
            match (unseen, run) {
                (true, None) => run = Some(i),
                (false, Some(start)) => {
                    let (a, b) = (
                        x0 + start as f64 * UNSEEN_CELL_M,
                        x0 + i as f64 * UNSEEN_CELL_M,
                    );
                    out.push(upright_box(
                        plane,
                        0.0,
                        [(a + b) / 2.0, y],
                        [(b - a) / 2.0, UNSEEN_CELL_M / 2.0],
                        [0.0, UNSEEN_HEIGHT_M],
                    ));
                    run = None;
                }
                _ => {}
            }
        }
    }
    out
}

/// The table as a slab under its plane, over the horizontal extent of the points on the plane
/// in a strided sample of every frame and [`UNSEEN_TABLE_M`] around it.
fn table_slab(frames: &[Frame], plane: &Plane, cloud: &CloudConfig) -> PlacedShape {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for frame in frames {
        let (w, h) = (frame.depth.width, frame.depth.height);
        for v in (0..h).step_by(TABLE_SAMPLE_STRIDE) {
            for u in (0..w).step_by(TABLE_SAMPLE_STRIDE) {
                let Some(d) = frame.depth.get(u, v).map(f64::from) else {
                    continue;
                };
                let (x, y) = pixel_to_ray(&frame.intrinsics, f64::from(u), f64::from(v));
                let p = frame.base_from_camera * graspgraph_types::Point3::new(x * d, y * d, d);
                if plane.distance(&[p.x, p.y, p.z]).abs() < cloud.plane_threshold_m {
                    lo = [lo[0].min(p.x), lo[1].min(p.y)];
                    hi = [hi[0].max(p.x), hi[1].max(p.y)];
                }
            }
        }
    }
    if lo[0] > hi[0] {
        // The plane was fitted, so some points lie on it; keep a degenerate slab regardless.
        lo = [0.0; 2];
        hi = [0.0; 2];
    }
    lo = [lo[0] - UNSEEN_TABLE_M, lo[1] - UNSEEN_TABLE_M];
    hi = [hi[0] + UNSEEN_TABLE_M, hi[1] + UNSEEN_TABLE_M];
    let (cx, cy) = ((lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0);
    let normal = Vector3::from(plane.normal);
    let rotation = UnitQuaternion::rotation_between(&Vector3::z(), &normal)
        .unwrap_or_else(UnitQuaternion::identity);
    let top = Vector3::new(cx, cy, plane.z_at(cx, cy));
    let centre = top - normal * TABLE_HALF_THICKNESS_M;
    PlacedShape::new(
        Shape::Box {
            half_extents: Vector3::new(
                (hi[0] - lo[0]) / 2.0,
                (hi[1] - lo[1]) / 2.0,
                TABLE_HALF_THICKNESS_M,
            ),
        },
        Isometry3::from_parts(centre.into(), rotation),
    )
}

/// A body the scene graph knows: what depth the camera saw at its coordinates is named after.
#[derive(Debug, Clone, PartialEq)]
pub struct KnownBody {
    /// Its node name.
    pub name: String,
    /// Its centroid, base frame, metres.
    pub centroid_m: [f64; 3],
    /// The body the scene graph puts it in or on, other than the table.
    pub inside: Option<String>,
}

impl KnownBody {
    /// A body at `centroid_m`, inside `inside` when given.
    pub fn new(name: &str, centroid_m: [f64; 3], inside: Option<&str>) -> Self {
        Self {
            name: name.to_string(),
            centroid_m,
            inside: inside.map(str::to_string),
        }
    }
}

/// The planning scene of what the camera saw, kept in step with the scene graph and the robot.
#[derive(Debug, Clone, PartialEq)]
pub struct PerceivedScene {
    scene: PlanningScene,
    plane: Plane,
    voxel_m: f64,
    /// Groups of unexplained voxels not (yet) named after a body of the scene graph.
    unexplained: Vec<Vec<[f64; 3]>>,
    /// The bodies named from groups of unexplained voxels, with their voxels and the shapes
    /// read from them: while a body still stands as seen, a body the scene graph comes to know
    /// inside it (a fruit in a box) is shared out of its voxels again.
    from_groups: Vec<(String, Vec<[f64; 3]>, Vec<PlacedShape>)>,
    /// The located bodies with their voxels and the shapes read from them.
    located: Vec<(String, Vec<[f64; 3]>, Vec<PlacedShape>)>,
    config: ObstacleConfig,
}

impl PerceivedScene {
    /// The scene of one look: the table, a body per located target, and the unexplained depth
    /// as occupied voxels (see [`PerceivedScene::resolve`] to name groups of it).
    pub fn new(observation: Observation, config: &ObstacleConfig) -> Self {
        let Observation {
            plane,
            table,
            located,
            unexplained,
            unseen,
            voxel_m,
        } = observation;
        let mut scene = PlanningScene {
            obstacles: vec![NamedObstacle {
                name: TABLE.to_string(),
                shapes: vec![table],
                manipulable: false,
                margin_m: 0.0,
            }],
            attached: None,
        };
        if !unseen.is_empty() {
            scene.obstacles.push(NamedObstacle {
                name: UNSEEN.to_string(),
                shapes: unseen,
                manipulable: false,
                margin_m: 0.0,
            });
        }
        let mut seen = Vec::new();
        for (name, points) in located {
            let shapes = body_shapes(&points, &plane, voxel_m, config.cell_m);
            if !shapes.is_empty() {
                scene.obstacles.push(NamedObstacle {
                    name: name.clone(),
                    shapes: shapes.clone(),
                    manipulable: true,
                    margin_m: config.margin_m,
                });
                seen.push((name, points, shapes));
            }
        }
        let mut out = Self {
            scene,
            plane,
            voxel_m,
            unexplained,
            from_groups: Vec::new(),
            located: seen,
            config: config.clone(),
        };
        out.absorb_fragments();
        out.rebuild_unexplained();
        out
    }

    /// A new look replaces everything seen before; the held object stays in the hand.
    pub fn observe(&mut self, observation: Observation) {
        let attached = self.scene.attached.take();
        *self = Self::new(observation, &self.config);
        self.scene.obstacles.retain(|o| {
            attached
                .as_ref()
                .is_none_or(|held: &NamedObstacle| held.name != o.name)
        });
        self.scene.attached = attached;
    }

    /// Names the groups of unexplained depth after the bodies the scene graph knows: a group
    /// whose extent holds the coordinates of one or more of `known` becomes those bodies, its
    /// voxels shared out among them ([`share_out`]). Bodies the scene already holds (located, or
    /// held) are left as they are.
    pub fn resolve(&mut self, known: &[KnownBody]) {
        self.reopen(known);
        let present = |name: &str| {
            self.scene.obstacles.iter().any(|o| o.name == name)
                || self.scene.attached.as_ref().is_some_and(|a| a.name == name)
        };
        let known: Vec<&KnownBody> = known
            .iter()
            .filter(|k| !present(&k.name) && k.centroid_m.iter().all(|v| v.is_finite()))
            .collect();
        if known.is_empty() {
            return;
        }
        let reach = 2.0 * self.voxel_m.max(self.config.cell_m);
        let mut bodies: Vec<NamedObstacle> = Vec::new();
        let mut named_any = false;
        let groups = std::mem::take(&mut self.unexplained);
        for group in groups {
            let (lo, hi) = bounds(&group);
            let within = |c: &[f64; 3]| {
                (0..2).all(|i| c[i] >= lo[i] - reach && c[i] <= hi[i] + reach)
                    && c[2] >= self.plane.z_at(c[0], c[1]) - reach
                    && c[2] <= hi[2] + reach
            };
            let candidates: Vec<&KnownBody> = known
                .iter()
                .copied()
                .filter(|k| within(&k.centroid_m) && !bodies.iter().any(|b| b.name == k.name))
                .collect();
            if candidates.is_empty() {
                self.unexplained.push(group);
                continue;
            }
            named_any = true;
            let shares = share_out(group, &candidates, &self.plane);
            for (body, points) in candidates.iter().zip(shares) {
                let shapes = body_shapes(&points, &self.plane, self.voxel_m, self.config.cell_m);
                if !shapes.is_empty() {
                    self.from_groups
                        .push((body.name.clone(), points, shapes.clone()));
                    bodies.push(NamedObstacle {
                        name: body.name.clone(),
                        shapes,
                        manipulable: true,
                        margin_m: self.config.margin_m,
                    });
                }
            }
        }
        self.scene.obstacles.extend(bodies);
        if self.absorb_fragments() || named_any {
            self.rebuild_unexplained();
        }
    }

    /// Gives to the bodies seen (located, or named from groups) the unexplained voxels against
    /// them ([`ATTACHED_DEPTH_M`]) over their footprints, letting go of those beside them; then
    /// each group of unexplained voxels that lies against one body and over its footprint, and
    /// no other, until none is left: a thin lid's plate seen in patches, or a knob's top seen
    /// apart from its side, is that body, not occupied space beside it (where the fingers
    /// closing on the knob would meet it, and the knob read from half its voxels would be half
    /// as wide as it is). A body moved since it was seen keeps its shape. Returns whether any
    /// group was given.
    fn absorb_fragments(&mut self) -> bool {
        let reach = 2.0 * self.voxel_m.max(self.config.cell_m);
        let cell = |p: &[f64; 3]| [0, 1, 2].map(|i| (p[i] / reach).floor() as i64);
        // Both kinds of body in one list, split again at the end.
        let split = self.located.len();
        let mut bodies = std::mem::take(&mut self.located);
        bodies.append(&mut self.from_groups);
        let as_seen: Vec<usize> = (0..bodies.len())
            .filter(|&k| {
                let (name, _, shapes) = &bodies[k];
                self.scene
                    .obstacles
                    .iter()
                    .any(|o| &o.name == name && &o.shapes == shapes)
            })
            .collect();
        let mut grown = vec![false; bodies.len()];
        // What lies against a body is that body's, not occupied space of its own: a voxel over
        // its footprint joins it, one of its side that a view saw outside its shapes is let go.
        let against = |p: &[f64; 3]| {
            as_seen
                .iter()
                .copied()
                .find(|&k| within_shapes(&bodies[k].2, p, ATTACHED_DEPTH_M, false))
                .map(|k| (k, within_shapes(&bodies[k].2, p, 0.0, true)))
        };
        let mut joining: Vec<(usize, [f64; 3])> = Vec::new();
        self.unexplained = std::mem::take(&mut self.unexplained)
            .into_iter()
            .map(|group| {
                group
                    .into_iter()
                    .filter(|p| match against(p) {
                        Some((k, true)) => {
                            joining.push((k, *p));
                            false
                        }
                        Some((_, false)) => false,
                        None => true,
                    })
                    .collect::<Vec<_>>()
            })
            .filter(|group| !group.is_empty())
            .collect();
        for (k, p) in joining {
            bodies[k].1.push(p);
            grown[k] = true;
        }
        loop {
            // Which body's voxels lie in each cell of the reach's size.
            let mut owner: std::collections::HashMap<[i64; 3], usize> =
                std::collections::HashMap::new();
            for &k in &as_seen {
                for p in &bodies[k].1 {
                    owner.insert(cell(p), k);
                }
            }
            let touching = |group: &[[f64; 3]]| {
                let mut owners = HashSet::new();
                for p in group {
                    let [x, y, z] = cell(p);
                    for d in 0..27 {
                        let at = [x + d % 3 - 1, y + d / 3 % 3 - 1, z + d / 9 - 1];
                        owners.extend(owner.get(&at).copied());
                    }
                }
                owners
            };
            // Within the body's footprint: what stands beside it is a neighbour (an unscanned
            // fruit against a screwdriver), not a part of it.
            let over = |k: usize, group: &[[f64; 3]]| {
                group
                    .iter()
                    .all(|p| within_shapes(&bodies[k].2, p, reach, true))
            };
            let groups: Vec<(Vec<[f64; 3]>, Option<usize>)> = std::mem::take(&mut self.unexplained)
                .into_iter()
                .map(|group| {
                    let owners: Vec<usize> = touching(&group)
                        .into_iter()
                        .filter(|&k| over(k, &group))
                        .collect();
                    let sole = (owners.len() == 1).then(|| owners[0]);
                    (group, sole)
                })
                .collect();
            let mut joined = false;
            for (group, sole) in groups {
                match sole {
                    Some(k) => {
                        bodies[k].1.extend(group);
                        grown[k] = true;
                        joined = true;
                    }
                    None => self.unexplained.push(group),
                }
            }
            if !joined {
                break;
            }
        }
        for (k, _) in grown.iter().enumerate().filter(|(_, g)| **g) {
            let (name, points, shapes) = &mut bodies[k];
            let new = body_shapes(points, &self.plane, self.voxel_m, self.config.cell_m);
            if let Some(o) = self.scene.obstacles.iter_mut().find(|o| &o.name == name) {
                o.shapes.clone_from(&new);
            }
            *shapes = new;
        }
        self.from_groups = bodies.split_off(split);
        self.located = bodies;
        grown.contains(&true)
    }

    /// Puts back among the unexplained groups the voxels of every body named from a group that
    /// still stands as seen and holds the coordinates of a body of `known` the scene lacks, so
    /// that [`PerceivedScene::resolve`] shares them out again.
    fn reopen(&mut self, known: &[KnownBody]) {
        let missing: Vec<&[f64; 3]> = known
            .iter()
            .filter(|k| {
                !self.scene.obstacles.iter().any(|o| o.name == k.name)
                    && self
                        .scene
                        .attached
                        .as_ref()
                        .is_none_or(|a| a.name != k.name)
            })
            .map(|k| &k.centroid_m)
            .collect();
        if missing.is_empty() {
            return;
        }
        let reach = 2.0 * self.voxel_m.max(self.config.cell_m);
        let mut kept = Vec::new();
        for (name, points, shapes) in std::mem::take(&mut self.from_groups) {
            let (lo, hi) = bounds(&points);
            let holds = missing
                .iter()
                .any(|c| (0..3).all(|i| c[i] >= lo[i] - reach && c[i] <= hi[i] + reach));
            let as_seen = self
                .scene
                .obstacles
                .iter()
                .any(|o| o.name == name && o.shapes == shapes);
            if holds && as_seen {
                self.scene.obstacles.retain(|o| o.name != name);
                self.unexplained.push(points);
            } else {
                kept.push((name, points, shapes));
            }
        }
        self.from_groups = kept;
    }

    /// The planning scene: the table, the perceived bodies, the occupied voxels and the held
    /// object.
    pub fn planning_scene(&self) -> &PlanningScene {
        &self.scene
    }

    /// The planning scene for the execution layer to update: a picked body attached to the
    /// tool, a placed one where it came to rest.
    pub fn planning_scene_mut(&mut self) -> &mut PlanningScene {
        &mut self.scene
    }

    /// The settings the scene was built with.
    pub fn config(&self) -> &ObstacleConfig {
        &self.config
    }

    /// Replaces the obstacle of unexplained depth with columns over the groups left.
    fn rebuild_unexplained(&mut self) {
        self.scene.obstacles.retain(|o| o.name != UNEXPLAINED);
        let points: Vec<[f64; 3]> = self.unexplained.iter().flatten().copied().collect();
        let shapes = occupancy_columns(&points, &self.plane, self.config.voxel_m, self.voxel_m);
        if !shapes.is_empty() {
            self.scene.obstacles.push(NamedObstacle {
                name: UNEXPLAINED.to_string(),
                shapes,
                manipulable: false,
                margin_m: self.config.margin_m,
            });
        }
    }
}

/// Shares the voxels of one group out among the known bodies whose coordinates it holds, one
/// share per body in order:
/// - each voxel goes to the nearest body centre, a body centred above the voxel counting a
///   little farther ([`STACK_BIAS_M2`]: the surface between two stacked bodies is the lower
///   one's top);
/// - then the contents of a container (bodies the scene graph puts in it whose centre lies
///   below its centre: not a lid or a disc stacked on it) take from its share the voxels nearer
///   their centre than the container's outline or bottom, so that its walls and floor stay its
///   own however close its contents lie to them.
fn share_out(group: Vec<[f64; 3]>, bodies: &[&KnownBody], plane: &Plane) -> Vec<Vec<[f64; 3]>> {
    let index = |name: &str| bodies.iter().position(|b| b.name == name);
    let container_of = |b: &KnownBody| {
        let c = index(b.inside.as_deref()?)?;
        (b.centroid_m[2] < bodies[c].centroid_m[2]).then_some(c)
    };
    let contents: Vec<Option<usize>> = bodies.iter().map(|b| container_of(b)).collect();
    let mut shares: Vec<Vec<[f64; 3]>> = vec![Vec::new(); bodies.len()];
    for p in group {
        let cost = |c: &[f64; 3]| distance2(&p, c) + if c[2] > p[2] { STACK_BIAS_M2 } else { 0.0 };
        let nearest = bodies
            .iter()
            .enumerate()
            .filter(|(k, _)| contents[*k].is_none())
            .map(|(k, b)| (k, cost(&b.centroid_m)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map_or(0, |(k, _)| k);
        shares[nearest].push(p);
    }
    for c in 0..bodies.len() {
        let inner: Vec<usize> = (0..bodies.len())
            .filter(|k| contents[*k] == Some(c))
            .collect();
        if inner.is_empty() || shares[c].is_empty() {
            continue;
        }
        let outline = convex_hull(&shares[c]);
        for p in std::mem::take(&mut shares[c]) {
            let to_shell = distance_to_outline(&outline, &p).min(p[2] - plane.z_at(p[0], p[1]));
            let to_inner = inner
                .iter()
                .map(|&k| (k, distance2(&p, &bodies[k].centroid_m).sqrt()))
                .min_by(|a, b| a.1.total_cmp(&b.1));
            match to_inner {
                Some((k, d)) if d < to_shell => shares[k].push(p),
                _ => shares[c].push(p),
            }
        }
    }
    shares
}

/// The convex outline of the points seen from above, counter-clockwise (Andrew's monotone
/// chain: a few lines, where a 2D geometry crate would be a dependency for one function).
fn convex_hull(points: &[[f64; 3]]) -> Vec<[f64; 2]> {
    let mut p: Vec<[f64; 2]> = points.iter().map(|q| [q[0], q[1]]).collect();
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: &[f64; 2], a: &[f64; 2], b: &[f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * p.len());
    for pass in [p.clone(), p.into_iter().rev().collect()] {
        let floor = hull.len();
        for q in pass {
            while hull.len() >= floor + 2
                && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], &q) <= 0.0
            {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

/// How far `p` lies inside the outline (0 on or outside it), seen from above, metres.
fn distance_to_outline(outline: &[[f64; 2]], p: &[f64; 3]) -> f64 {
    let n = outline.len();
    if n < 3 {
        return 0.0;
    }
    (0..n)
        .map(|i| {
            let (a, b) = (outline[i], outline[(i + 1) % n]);
            let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
            let len = ex.hypot(ey);
            if len == 0.0 {
                return f64::INFINITY;
            }
            // Signed distance to the edge's line, positive inside a counter-clockwise outline.
            (ex * (p[1] - a[1]) - ey * (p[0] - a[0])) / len
        })
        .fold(f64::INFINITY, f64::min)
        .max(0.0)
}

/// Unexplained voxels this close to a seen body's shapes are taken as its own, metres.
const ATTACHED_DEPTH_M: f64 = 0.01;

/// Whether `p` lies in any of `shapes` (upright boxes and cylinders, spheres) grown by `grow_m`,
/// or with `footprint` over one of them seen from above, whatever its height.
fn within_shapes(shapes: &[PlacedShape], p: &[f64; 3], grow_m: f64, footprint: bool) -> bool {
    shapes.iter().any(|s| {
        let local = s
            .pose
            .inverse_transform_point(&graspgraph_types::Point3::new(p[0], p[1], p[2]));
        let height = |half_height: f64| footprint || local.z.abs() <= half_height + grow_m;
        match s.shape {
            Shape::Box { half_extents } => {
                (0..2).all(|i| local[i].abs() <= half_extents[i] + grow_m) && height(half_extents.z)
            }
            Shape::Cylinder {
                radius,
                half_height,
            } => local.x.hypot(local.y) <= radius + grow_m && height(half_height),
            Shape::Sphere { radius } => {
                let across = if footprint {
                    local.x.hypot(local.y)
                } else {
                    local.coords.norm()
                };
                across <= radius + grow_m
            }
            Shape::Capsule { .. } => false,
        }
    })
}

/// What a body whose centre lies above a voxel adds to the voxel's squared distance from it, when
/// the voxels of one group are shared out, square metres: the top face of a disc lies as far
/// from its own centre as from the centre of the disc stacked on it, and belongs to the lower.
const STACK_BIAS_M2: f64 = 1e-5;

fn distance2(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum()
}

/// Columns from the table plane up to the highest voxel in each `edge_m` square of the grid,
/// runs of neighbouring squares along x merged into one box. `voxel_m` is the edge of the
/// voxels whose centroids `points` are: a column reaches half a voxel beyond the centroids in
/// it, sideways and above (as a body's box does), not out to the square's edges.
fn occupancy_columns(
    points: &[[f64; 3]],
    plane: &Plane,
    edge_m: f64,
    voxel_m: f64,
) -> Vec<PlacedShape> {
    /// What a square holds: the extent of its centroids (lower x, lower y, upper x, upper y)
    /// and the height of the highest.
    #[derive(Clone, Copy)]
    struct Cell {
        lo: [f64; 2],
        hi: [f64; 2],
        top: f64,
    }
    let half = voxel_m / 2.0;
    let mut cells: std::collections::BTreeMap<(i64, i64), Cell> = std::collections::BTreeMap::new();
    for p in points {
        // Within the workspace the casts keep the cell index.
        let key = (
            (p[1] / edge_m).floor() as i64,
            (p[0] / edge_m).floor() as i64,
        );
        let h = plane.distance(p) + half;
        let cell = cells.entry(key).or_insert(Cell {
            lo: [p[0], p[1]],
            hi: [p[0], p[1]],
            top: h,
        });
        cell.lo = [cell.lo[0].min(p[0]), cell.lo[1].min(p[1])];
        cell.hi = [cell.hi[0].max(p[0]), cell.hi[1].max(p[1])];
        cell.top = cell.top.max(h);
    }
    let mut out = Vec::new();
    // A run of squares along x: its row, last column, and what its squares hold together.
    let mut run: Option<(i64, i64, Cell)> = None;
    let close = |cell: Cell, out: &mut Vec<PlacedShape>| {
        let (x0, x1) = (cell.lo[0] - half, cell.hi[0] + half);
        let (y0, y1) = (cell.lo[1] - half, cell.hi[1] + half);
        out.push(upright_box(
            plane,
            0.0,
            [(x0 + x1) / 2.0, (y0 + y1) / 2.0],
            [(x1 - x0) / 2.0, (y1 - y0) / 2.0],
            [0.0, cell.top],
        ));
    };
    for (&(row, column), &cell) in &cells {
        run = match run {
            Some((r, last, joined)) if r == row && last + 1 == column => Some((
                r,
                column,
                Cell {
                    lo: [joined.lo[0].min(cell.lo[0]), joined.lo[1].min(cell.lo[1])],
                    hi: [joined.hi[0].max(cell.hi[0]), joined.hi[1].max(cell.hi[1])],
                    top: joined.top.max(cell.top),
                },
            )),
            Some((_, _, done)) => {
                close(done, &mut out);
                Some((row, column, cell))
            }
            None => Some((row, column, cell)),
        };
    }
    if let Some((_, _, done)) = run {
        close(done, &mut out);
    }
    out
}

/// A box upright on the table plane, yawed by `yaw` about the base z axis: centre `xy` and half
/// extents along its own x and y, from `heights[0]` to `heights[1]` above the plane.
fn upright_box(
    plane: &Plane,
    yaw: f64,
    xy: [f64; 2],
    half_xy: [f64; 2],
    heights: [f64; 2],
) -> PlacedShape {
    let z = plane.z_at(xy[0], xy[1]) + (heights[0] + heights[1]) / 2.0;
    PlacedShape::new(
        Shape::Box {
            half_extents: Vector3::new(
                half_xy[0],
                half_xy[1],
                ((heights[1] - heights[0]) / 2.0).max(1e-4),
            ),
        },
        Isometry3::from_parts(
            Vector3::new(xy[0], xy[1], z).into(),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        ),
    )
}

/// The share of a ball's voxels that may lie farther out than a voxel beyond its fitted sphere:
/// a few of a neighbour's (a container's floor under a fruit) must not make the ball larger,
/// and more than a few say the points are no ball.
const BALL_OUTLIERS: f64 = 0.02;

/// A round footprint fills at most this share of its tightest rectangle (a disc: π/4), a
/// rectangular one nearly all of it.
const ROUND_FILL: f64 = 0.88;

/// A round footprint's rectangle is at most this much longer than wide (a body seen only in
/// part stays a box: a disc around the part seen would reach past the side seen).
const ROUND_ASPECT: f64 = 1.1;

/// Whether the voxels' footprint is round, and then its centre (in the frame yawed by `yaw`)
/// and radius: the convex outline of the centroids fills a disc's share of the rectangle
/// `bounds` (around them, half a voxel out) and the rectangle is about square.
fn round(
    points: &[[f64; 3]],
    yaw: f64,
    [lo, hi]: [[f64; 2]; 2],
    voxel_m: f64,
) -> Option<([f64; 2], f64)> {
    let (w, h) = (hi[0] - lo[0] - voxel_m, hi[1] - lo[1] - voxel_m);
    if w <= voxel_m || h <= voxel_m || w.max(h) > ROUND_ASPECT * w.min(h) {
        return None;
    }
    let yawed_points: Vec<[f64; 3]> = points
        .iter()
        .map(|p| {
            let q = yawed(p, yaw);
            [q[0], q[1], 0.0]
        })
        .collect();
    let outline = convex_hull(&yawed_points);
    let area = (0..outline.len())
        .map(|i| {
            let (a, b) = (outline[i], outline[(i + 1) % outline.len()]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum::<f64>()
        / 2.0;
    if area > ROUND_FILL * w * h {
        return None;
    }
    // The disc the rectangle (half a voxel beyond the voxels) holds along its longer side.
    let centre = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
    Some((centre, (hi[0] - lo[0]).max(hi[1] - lo[1]) / 2.0))
}

/// An upright cylinder on the table plane at `xy`, from `heights[0]` to `heights[1]` above it.
fn upright_cylinder(plane: &Plane, xy: [f64; 2], radius: f64, heights: [f64; 2]) -> PlacedShape {
    let z = plane.z_at(xy[0], xy[1]) + (heights[0] + heights[1]) / 2.0;
    PlacedShape::new(
        Shape::Cylinder {
            radius,
            half_height: ((heights[1] - heights[0]) / 2.0).max(1e-4),
        },
        Isometry3::translation(xy[0], xy[1], z),
    )
}

/// Yaw steps searched for a body's tightest footprint rectangle.
const YAW_STEPS: usize = 45;

/// The yaw in [0, π/2) whose rectangle around the points' footprint has the least area.
fn tightest_yaw(points: &[[f64; 3]]) -> f64 {
    (0..YAW_STEPS)
        .map(|k| k as f64 * std::f64::consts::FRAC_PI_2 / YAW_STEPS as f64)
        .map(|yaw| {
            let (lo, hi) = footprint_bounds(points, yaw);
            (yaw, (hi[0] - lo[0]) * (hi[1] - lo[1]))
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map_or(0.0, |(yaw, _)| yaw)
}

/// The point's coordinates in the frame yawed by `yaw` about z.
fn yawed(p: &[f64; 3], yaw: f64) -> [f64; 2] {
    let (s, c) = yaw.sin_cos();
    [c * p[0] + s * p[1], -s * p[0] + c * p[1]]
}

fn footprint_bounds(points: &[[f64; 3]], yaw: f64) -> ([f64; 2], [f64; 2]) {
    points.iter().fold(
        ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]),
        |(lo, hi), p| {
            let q = yawed(p, yaw);
            (
                [lo[0].min(q[0]), lo[1].min(q[1])],
                [hi[0].max(q[0]), hi[1].max(q[1])],
            )
        },
    )
}

/// A body's shapes from its voxels (centroids, voxels `voxel_m` wide), read from a height map of
/// `cell_m` squares over its tightest footprint rectangle:
/// - an open container (a rim all round, the middle low): its floor over the whole footprint (a
///   disc when the footprint is round) and its walls, a box per run of high squares along each
///   row of the map;
/// - a lid (a small high part, the knob, over a low wide one, the plate): both, one box each;
/// - a ball (a sphere fitted by least squares explains the voxels, as the scan's centroid fit
///   accepts it, and all but 2 % of them lie within a voxel of it): that sphere;
/// - anything else: from the table (or its lowest voxel, when it stands on something else) up
///   to the top seen, an upright cylinder when its footprint is round, else one box.
///
/// No points, no shapes.
pub fn body_shapes(
    points: &[[f64; 3]],
    plane: &Plane,
    voxel_m: f64,
    cell_m: f64,
) -> Vec<PlacedShape> {
    if points.is_empty() {
        return Vec::new();
    }
    let yaw = tightest_yaw(points);
    let (mut lo, mut hi) = footprint_bounds(points, yaw);
    let half_voxel = voxel_m / 2.0;
    lo = [lo[0] - half_voxel, lo[1] - half_voxel];
    hi = [hi[0] + half_voxel, hi[1] + half_voxel];
    let heights: Vec<f64> = points.iter().map(|p| plane.distance(p)).collect();
    let top = heights.iter().copied().fold(f64::NEG_INFINITY, f64::max) + half_voxel;
    let lowest = heights.iter().copied().fold(f64::INFINITY, f64::min) - half_voxel;
    let bottom = if lowest < STANDING_GAP_M { 0.0 } else { lowest };
    // Back from the yawed frame to the base frame.
    let (s, c) = yaw.sin_cos();
    let to_base = |q: [f64; 2]| [c * q[0] - s * q[1], s * q[0] + c * q[1]];
    let shape = |x: [f64; 2], y: [f64; 2], z: [f64; 2]| {
        upright_box(
            plane,
            yaw,
            to_base([(x[0] + x[1]) / 2.0, (y[0] + y[1]) / 2.0]),
            [(x[1] - x[0]) / 2.0, (y[1] - y[0]) / 2.0],
            z,
        )
    };
    let whole = || {
        // The fit is to the surface itself (the voxels' centroids lie on it), so the sphere is
        // not grown by half a voxel as the boxes around the centroids are: measured on the
        // simulator's fruit, the fitted radius is within 0.2 mm of the true one.
        if let Some((centre, radius)) = seen_sphere(points, plane) {
            let outside = points
                .iter()
                .filter(|p| distance2(p, &centre).sqrt() > radius + voxel_m)
                .count();
            if outside as f64 <= BALL_OUTLIERS * points.len() as f64 {
                return vec![PlacedShape::new(
                    Shape::Sphere { radius },
                    Isometry3::translation(centre[0], centre[1], centre[2]),
                )];
            }
        }
        vec![round(points, yaw, [lo, hi], voxel_m).map_or_else(
            || shape([lo[0], hi[0]], [lo[1], hi[1]], [bottom, top]),
            |(centre, radius)| upright_cylinder(plane, to_base(centre), radius, [bottom, top]),
        )]
    };
    if top - bottom <= 0.0 {
        return whole();
    }
    // The height map: the highest height in each square (NaN where nothing was seen).
    // Non-negative and bounded by the footprint: the casts keep the square's index.
    let nx = (((hi[0] - lo[0]) / cell_m).ceil() as usize).max(1);
    let ny = (((hi[1] - lo[1]) / cell_m).ceil() as usize).max(1);
    let mut grid = vec![f64::NAN; nx * ny];
    // The extent of the voxels seen in each square (lower x, lower y, upper x, upper y): walls
    // are as thick as seen, not a whole square.
    let mut seen_in = vec![
        [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY
        ];
        nx * ny
    ];
    for (p, &h) in points.iter().zip(&heights) {
        let q = yawed(p, yaw);
        let i = (((q[0] - lo[0]) / cell_m) as usize).min(nx - 1);
        let j = (((q[1] - lo[1]) / cell_m) as usize).min(ny - 1);
        let m = &mut grid[j * nx + i];
        *m = if m.is_nan() { h } else { m.max(h) };
        let e = &mut seen_in[j * nx + i];
        *e = [
            e[0].min(q[0] - half_voxel),
            e[1].min(q[1] - half_voxel),
            e[2].max(q[0] + half_voxel),
            e[3].max(q[1] + half_voxel),
        ];
    }
    let relative = |h: f64| (h - bottom) / (top - bottom);
    let square = |i: usize, j: usize| -> ([f64; 2], [f64; 2]) {
        (
            [lo[0] + i as f64 * cell_m, lo[0] + (i + 1) as f64 * cell_m],
            [lo[1] + j as f64 * cell_m, lo[1] + (j + 1) as f64 * cell_m],
        )
    };
    if let Some(shapes) = container_floor(&grid, nx, ny, &relative, top - bottom).map(|floor_h| {
        let floor_top = (bottom + floor_h).max(bottom + voxel_m);
        // A round container's floor is a disc: the corners of the square around it lie
        // outside it, where an object let go would fall past the wall onto the table.
        let floor = round(points, yaw, [lo, hi], voxel_m).map_or_else(
            || shape([lo[0], hi[0]], [lo[1], hi[1]], [bottom, floor_top]),
            |(centre, radius)| {
                upright_cylinder(plane, to_base(centre), radius, [bottom, floor_top])
            },
        );
        let mut shapes = vec![floor];
        for j in 0..ny {
            let mut i = 0;
            while i < nx {
                let high = |i: usize| {
                    let h = grid[j * nx + i];
                    !h.is_nan() && relative(h) >= WALL_FRACTION
                };
                if !high(i) {
                    i += 1;
                    continue;
                }
                let mut wall_top = f64::NEG_INFINITY;
                let mut extent = [
                    f64::INFINITY,
                    f64::INFINITY,
                    f64::NEG_INFINITY,
                    f64::NEG_INFINITY,
                ];
                while i < nx && high(i) {
                    wall_top = wall_top.max(grid[j * nx + i] + half_voxel);
                    let e = seen_in[j * nx + i];
                    extent = [
                        extent[0].min(e[0]),
                        extent[1].min(e[1]),
                        extent[2].max(e[2]),
                        extent[3].max(e[3]),
                    ];
                    i += 1;
                }
                shapes.push(shape(
                    [extent[0], extent[2]],
                    [extent[1], extent[3]],
                    [bottom, wall_top.min(top)],
                ));
            }
        }
        shapes
    }) {
        return shapes;
    }
    // A lid: few high squares (the knob) over a low, wide plate.
    let seen: Vec<(usize, usize, f64)> = (0..ny)
        .flat_map(|j| (0..nx).map(move |i| (i, j)))
        .filter_map(|(i, j)| {
            let h = grid[j * nx + i];
            (!h.is_nan()).then_some((i, j, h))
        })
        .collect();
    // The plate's level is where most squares are: what the views saw below it (the sides of
    // the box a lid closes) lies under the plate, not in its height map.
    let mut levels: Vec<f64> = seen.iter().map(|&(_, _, h)| h).collect();
    levels.sort_by(f64::total_cmp);
    let plate_level = levels.get(levels.len() / 2).copied().unwrap_or(bottom);
    let knob_from = plate_level + KNOB_RISE_VOXELS * voxel_m;
    let knob: Vec<&(usize, usize, f64)> = seen.iter().filter(|(_, _, h)| *h >= knob_from).collect();
    let plate_top = seen
        .iter()
        .filter(|(_, _, h)| *h < knob_from)
        .map(|(_, _, h)| h + half_voxel)
        .fold(f64::NEG_INFINITY, f64::max);
    let is_lid = seen.len() >= LID_MIN_SQUARES
        && !knob.is_empty()
        && (knob.len() as f64) < KNOB_SHARE * seen.len() as f64
        && top - plate_top > voxel_m;
    if is_lid {
        let (i0, i1) = knob
            .iter()
            .fold((usize::MAX, 0), |(a, b), k| (a.min(k.0), b.max(k.0)));
        let (j0, j1) = knob
            .iter()
            .fold((usize::MAX, 0), |(a, b), k| (a.min(k.1), b.max(k.1)));
        let (x0, y0) = square(i0, j0);
        let (x1, y1) = square(i1, j1);
        // The knob stands in the middle of its plate: the plate reaches as far on the side the
        // views did not see (a lid over the table's edge) as on the side they did.
        let (kx, ky) = ((x0[0] + x1[1]) / 2.0, (y0[0] + y1[1]) / 2.0);
        let (dx, dy) = ((kx - lo[0]).max(hi[0] - kx), (ky - lo[1]).max(hi[1] - ky));
        return vec![
            shape([kx - dx, kx + dx], [ky - dy, ky + dy], [bottom, plate_top]),
            shape([x0[0], x1[1]], [y0[0], y1[1]], [plate_top, top]),
        ];
    }
    whole()
}

/// A container's walls rise to at least this share of its height.
const WALL_FRACTION: f64 = 0.5;
/// An open container's middle stays below this share of its height.
const CONTAINER_MIDDLE_FRACTION: f64 = 0.4;
/// Squares of a container's rim (at [`WALL_FRACTION`] or higher) seen in each quarter band.
const RIM_SQUARES_PER_SIDE: usize = 2;
/// A container is at least this many squares across.
const CONTAINER_MIN_SQUARES: usize = 8;
/// A container is at least this tall, metres.
const CONTAINER_MIN_HEIGHT_M: f64 = 0.04;
/// A knob rises at least this many voxels above the level of its lid's plate...
const KNOB_RISE_VOXELS: f64 = 1.5;
/// ...over at most this share of the squares seen.
const KNOB_SHARE: f64 = 0.15;
/// A lid's plate covers at least this many squares.
const LID_MIN_SQUARES: usize = 16;

/// Whether the height map is an open container's (a rim in each quarter band along the four
/// sides, the middle half low): the height of its floor above the bottom, if so.
fn container_floor(
    map: &[f64],
    nx: usize,
    ny: usize,
    relative: &dyn Fn(f64) -> f64,
    height_m: f64,
) -> Option<f64> {
    if nx < CONTAINER_MIN_SQUARES || ny < CONTAINER_MIN_SQUARES || height_m < CONTAINER_MIN_HEIGHT_M
    {
        return None;
    }
    let (qx, qy) = (nx / 4, ny / 4);
    let at = |i: usize, j: usize| map[j * nx + i];
    let middle = (qy..ny - qy)
        .flat_map(|j| (qx..nx - qx).map(move |i| (i, j)))
        .map(|(i, j)| at(i, j))
        .filter(|h| !h.is_nan())
        .fold(None, |acc: Option<f64>, h| {
            Some(acc.map_or(h, |a| a.max(h)))
        });
    if middle.is_some_and(|h| relative(h) >= CONTAINER_MIDDLE_FRACTION) {
        return None;
    }
    let rim = |cells: &mut dyn Iterator<Item = (usize, usize)>| {
        cells
            .filter(|&(i, j)| {
                let h = at(i, j);
                !h.is_nan() && relative(h) >= WALL_FRACTION
            })
            .count()
            >= RIM_SQUARES_PER_SIDE
    };
    let sides = [
        rim(&mut (0..ny).flat_map(|j| (0..qx).map(move |i| (i, j)))),
        rim(&mut (0..ny).flat_map(|j| (nx - qx..nx).map(move |i| (i, j)))),
        rim(&mut (0..qy).flat_map(|j| (0..nx).map(move |i| (i, j)))),
        rim(&mut (ny - qy..ny).flat_map(|j| (0..nx).map(move |i| (i, j)))),
    ];
    if !sides.iter().all(|&s| s) {
        return None;
    }
    // The floor: as high as the middle was seen (a floor thinner than the table threshold is
    // not seen at all; the caller keeps one voxel).
    Some(middle.map_or(0.0, |h| (relative(h) * height_m).max(0.0)))
}

#[cfg(test)]
mod tests {
    use super::{
        Observation, ObstacleConfig, PerceivedScene, Plane, UNEXPLAINED, body_shapes,
        occupancy_columns,
    };
    use graspgraph_types::{Isometry3, PlacedShape, Shape, Vector3};

    /// The table plane z = 0.
    fn flat_table() -> Plane {
        Plane {
            normal: [0.0, 0.0, 1.0],
            offset: 0.0,
        }
    }

    /// Regression: a lid's knob whose top the views saw apart from its side stayed half
    /// unexplained depth: the knob read from the other half was 1 cm wide, and the fingers
    /// closing on it were refused for the rest of the knob (or, without it, would have met it).
    #[test]
    fn depth_over_a_seen_body_joins_it_and_depth_beside_it_does_not() {
        let plane = flat_table();
        let voxel = 0.005;
        let at =
            |i: i32, j: i32, z: f64| [0.4 + voxel * f64::from(i), -0.5 + voxel * f64::from(j), z];
        // A plate 30 x 20 cm, 1 cm thick, with a knob 3 cm across of which the scan took only
        // the near half (its side and top); the top of the far half is a group of its own.
        let mut lid = Vec::new();
        let mut far_knob = Vec::new();
        for i in -30..30 {
            for j in -20..20 {
                let knob = (-3..3).contains(&i) && (-3..3).contains(&j);
                if !knob {
                    lid.push(at(i, j, 0.01));
                } else if i < 0 {
                    lid.extend([0.01, 0.02, 0.03, 0.04].map(|z| at(i, j, z)));
                } else {
                    far_knob.push(at(i, j, 0.04));
                }
            }
        }
        // A fruit against the plate's edge, beside it.
        let fruit: Vec<[f64; 3]> = (30..40)
            .flat_map(|i| (-5..5).map(move |j| (i, j)))
            .map(|(i, j)| at(i, j, 0.05))
            .collect();
        let observation = Observation {
            plane,
            table: PlacedShape::new(
                Shape::Box {
                    half_extents: Vector3::new(1.0, 1.0, 0.02),
                },
                Isometry3::translation(0.0, -0.5, -0.02),
            ),
            located: vec![("lid".to_string(), lid)],
            unexplained: vec![far_knob, fruit],
            unseen: Vec::new(),
            voxel_m: voxel,
        };
        let scene = PerceivedScene::new(observation, &ObstacleConfig::default());
        let obstacles = &scene.planning_scene().obstacles;
        let lid = obstacles.iter().find(|o| o.name == "lid").expect("the lid");
        let knob = lid
            .shapes
            .iter()
            .max_by(|a, b| a.top_z().total_cmp(&b.top_z()))
            .expect("shapes");
        let Shape::Box { half_extents } = knob.shape else {
            panic!("a box knob: {:?}", lid.shapes);
        };
        // The whole knob: 6 voxels across, within half a voxel beyond them on either side.
        assert!(
            (2.0 * half_extents.x - 0.03).abs() <= 0.005 + 1e-9,
            "{:?}",
            lid.shapes
        );
        let rest = obstacles
            .iter()
            .find(|o| o.name == UNEXPLAINED)
            .expect("the fruit stays unexplained depth");
        for column in &rest.shapes {
            assert!(
                column.pose.translation.x > 0.4 + 0.15 - 0.005,
                "a column over the lid: {column:?}"
            );
        }
    }

    /// Regression: a fruit seen from one side only (its far side hidden by a neighbour) was a
    /// box around the part seen, whose corners reached 1.5 cm past the fruit where the fingers
    /// of a place beside it went.
    #[test]
    fn a_ball_seen_in_part_is_its_sphere_and_a_can_stays_a_cylinder() {
        let plane = flat_table();
        let (c, r) = ([0.3, -0.6, 0.04], 0.04);
        // The visible surface, 2.5 mm apart: the top and the side facing -x.
        let mut ball = Vec::new();
        for i in 0..40 {
            for j in 0..80 {
                let polar = std::f64::consts::PI * f64::from(i) / 40.0;
                let azimuth = std::f64::consts::TAU * f64::from(j) / 80.0;
                let p = [
                    c[0] + r * polar.sin() * azimuth.cos(),
                    c[1] + r * polar.sin() * azimuth.sin(),
                    c[2] + r * polar.cos(),
                ];
                if p[0] < c[0] + 0.01 && p[2] > 0.012 {
                    ball.push(p);
                }
            }
        }
        // A few voxels of what it rests against.
        ball.extend((0..4).map(|k| [0.33 + 0.005 * f64::from(k), -0.6, 0.003]));
        let shapes = body_shapes(&ball, &plane, 0.005, 0.005);
        let [sphere] = shapes.as_slice() else {
            panic!("one shape: {shapes:?}");
        };
        let Shape::Sphere { radius } = sphere.shape else {
            panic!("a sphere: {shapes:?}");
        };
        let off = (sphere.pose.translation.vector - Vector3::from(c)).norm();
        assert!(off < 0.001 && (radius - r).abs() < 0.001, "{off} {radius}");
        // An upright can of the same size: its side and top, no sphere.
        let mut can = Vec::new();
        for k in 0..80 {
            let a = std::f64::consts::TAU * f64::from(k) / 80.0;
            for h in 0..16 {
                can.push([c[0] + r * a.cos(), c[1] + r * a.sin(), 0.005 * f64::from(h)]);
            }
            for ring in 1..8 {
                let q = r * f64::from(ring) / 8.0;
                can.push([c[0] + q * a.cos(), c[1] + q * a.sin(), 0.08]);
            }
        }
        let shapes = body_shapes(&can, &plane, 0.005, 0.005);
        assert!(
            matches!(shapes.as_slice(), [s] if matches!(s.shape, Shape::Cylinder { .. })),
            "{shapes:?}"
        );
    }

    /// Regression: the voxels a scan took in with a lid shut on a box (the box's sides under
    /// the plate's rim) set the lid's bottom so low that the whole plate counted as knob, and
    /// the lid became one box 26 cm across that no grasp could hold.
    #[test]
    fn a_lid_on_a_box_is_its_plate_and_knob_whatever_lies_under_its_rim() {
        let plane = flat_table();
        let mut points = Vec::new();
        for i in 0..30 {
            for j in 0..20 {
                let (x, y) = (0.105 + 0.01 * f64::from(i), -0.925 + 0.01 * f64::from(j));
                let knob = (13..=16).contains(&i) && (8..=11).contains(&j);
                points.push([x, y, if knob { 0.158 } else { 0.13 }]);
                // The box's sides, seen under the rim.
                if i == 0 || i == 29 || j == 0 || j == 19 {
                    points.extend([0.075, 0.09, 0.105].map(|z| [x, y, z]));
                }
            }
        }
        let shapes = body_shapes(&points, &plane, 0.01, 0.005);
        assert_eq!(shapes.len(), 2, "plate and knob: {shapes:?}");
        let top = |k: usize| shapes[k].pose.translation.z + shapes[k].shape.half_height();
        let Shape::Box { half_extents } = shapes[1].shape else {
            panic!("a box: {shapes:?}");
        };
        assert!(half_extents.x < 0.03 && half_extents.y < 0.03, "{shapes:?}");
        assert!((top(1) - 0.163).abs() < 1e-9, "{shapes:?}");
        assert!((top(0) - 0.135).abs() < 1e-9, "{shapes:?}");
    }

    /// A round body (a fruit, a disc) is an upright cylinder around its voxels, not the box
    /// whose corners reach out 41 % farther; a square one stays a box.
    /// Regression: a round bowl's floor was the square around it, and a place aimed at a corner
    /// of the square (outside the bowl) let the orange fall onto the table (exp3a, seed
    /// 14069437478821769144).
    #[test]
    fn a_round_container_stands_on_a_disc_and_a_square_one_on_a_box() {
        let plane = flat_table();
        let (c, r) = ([0.3, -0.6], 0.15);
        // The rim seen all round (two voxels thick, 12 cm high), the floor not seen.
        let rim = |inside: &dyn Fn(f64, f64) -> bool| {
            let mut points = Vec::new();
            for i in -32..=32 {
                for j in -32..=32 {
                    let (x, y) = (0.005 * f64::from(i), 0.005 * f64::from(j));
                    if inside(x, y) {
                        points.extend([0.04, 0.08, 0.118].map(|z| [c[0] + x, c[1] + y, z]));
                    }
                }
            }
            points
        };
        let bowl = rim(&|x, y| (r - 0.01..=r).contains(&x.hypot(y)));
        let shapes = body_shapes(&bowl, &plane, 0.005, 0.005);
        assert!(shapes.len() > 2, "a floor and walls: {shapes:?}");
        let Shape::Cylinder { radius, .. } = shapes[0].shape else {
            panic!("a disc floor: {:?}", shapes[0]);
        };
        let at = shapes[0].pose.translation.vector;
        assert!((at.x - c[0]).hypot(at.y - c[1]) < 0.003, "{at:?}");
        assert!((radius - r).abs() < 0.006, "{radius}");
        let tray = rim(&|x, y| (r - 0.01..=r).contains(&x.abs().max(y.abs())));
        let shapes = body_shapes(&tray, &plane, 0.005, 0.005);
        assert!(
            matches!(shapes[0].shape, Shape::Box { .. }) && shapes.len() > 2,
            "{shapes:?}"
        );
    }

    #[test]
    fn a_round_footprint_is_a_cylinder_and_a_square_one_a_box() {
        let plane = flat_table();
        let grid = |keep: &dyn Fn(f64, f64) -> bool| {
            let mut points = Vec::new();
            for i in -4..=4 {
                for j in -4..=4 {
                    let (x, y) = (0.01 * f64::from(i), 0.01 * f64::from(j));
                    if keep(x, y) {
                        points.push([0.3 + x, -0.6 + y, 0.035 + 0.01 * f64::from((i + j) % 2)]);
                    }
                }
            }
            points
        };
        let disc = body_shapes(
            &grid(&|x, y| x.hypot(y) <= 0.04 + 1e-9),
            &plane,
            0.01,
            0.005,
        );
        let [ball] = disc.as_slice() else {
            panic!("one shape: {disc:?}");
        };
        let Shape::Cylinder { radius, .. } = ball.shape else {
            panic!("a cylinder: {disc:?}");
        };
        // Around every voxel centre (the farthest 4 cm out), within half a voxel beyond them.
        let c = ball.pose.translation.vector;
        let off = (c.x - 0.3).hypot(c.y + 0.6);
        assert!(off < 0.002, "{c:?}");
        assert!(radius >= 0.04 + off && radius <= 0.045 + 1e-9, "{radius}");
        let square = body_shapes(&grid(&|_, _| true), &plane, 0.01, 0.005);
        assert!(
            matches!(square.as_slice(), [s] if matches!(s.shape, Shape::Box { .. })),
            "{square:?}"
        );
    }

    /// Regression: a column ran out to the edges of its grid squares, up to a whole square
    /// beyond the depth seen on one side and not even half a voxel on the other.
    #[test]
    fn a_column_reaches_half_a_voxel_beyond_the_voxels_in_it() {
        let plane = flat_table();
        // One row of three squares 1 cm wide, the voxels off their centres.
        let points = [
            [0.0123, 0.5012, 0.02],
            [0.0251, 0.5049, 0.04],
            [0.0377, 0.5031, 0.03],
        ];
        let columns = occupancy_columns(&points, &plane, 0.01, 0.01);
        assert_eq!(columns.len(), 1, "one run: {columns:?}");
        let Shape::Box { half_extents } = columns[0].shape else {
            panic!("a box: {columns:?}");
        };
        let c = columns[0].pose.translation.vector;
        let close = |a: f64, b: f64| (a - b).abs() < 1e-9;
        assert!(close(c.x - half_extents.x, 0.0073) && close(c.x + half_extents.x, 0.0427));
        assert!(close(c.y - half_extents.y, 0.4962) && close(c.y + half_extents.y, 0.5099));
        // From the table up to half a voxel above the highest.
        assert!(close(c.z - half_extents.z, 0.0) && close(c.z + half_extents.z, 0.045));
    }
}
