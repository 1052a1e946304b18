//! Render benchmark: the simulator's RGB + depth + segmentation frame at Zivid 2 resolution
//! (1944×1200) of a 20-body tabletop scene, seen from the top vantage point.
//!
//! The frame is rendered on rayon's pool (all cores); the figure is wall time per frame.

use graspgraph_sim::body::{Body, BodyShape};
use graspgraph_sim::render::{RenderOptions, look_at, render};
use graspgraph_sim::scenario::default_vantage_points;
use graspgraph_sim::world::{Placement, Table, World, WorldError};
use graspgraph_types::Intrinsics;
use serde::Serialize;
use std::time::Instant;

/// Frames rendered by the standard run.
pub const FRAMES: usize = 20;

/// Milliseconds per frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FrameMs {
    /// Median.
    pub median: f64,
    /// Fastest.
    pub min: f64,
    /// Slowest.
    pub max: f64,
}

/// What the benchmark measured.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RenderFigures {
    /// Bodies in the scene.
    pub bodies: usize,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Frames rendered.
    pub frames: usize,
    /// Threads of the renderer's pool (rayon's global pool: one per core unless
    /// `RAYON_NUM_THREADS` says otherwise).
    pub threads: usize,
    /// Wall time per frame (RGB, depth and segmentation together).
    pub ms_per_frame: FrameMs,
}

fn body(name: &str, shape: BodyShape, colour: [u8; 3]) -> Body {
    Body {
        name: name.to_string(),
        shape,
        colour,
        category: "object".to_string(),
        mass_kg: 0.1,
        aliases: Vec::new(),
        apriltag: None,
        fixed: false,
    }
}

/// The benchmark scene: two boxes with lids beside them, four objects inside the boxes and
/// twelve on the table; spheres, boxes and cylinders: 20 bodies.
pub fn scene() -> Result<World, WorldError> {
    let table = Table {
        height_m: 0.0,
        centre_xy: [0.0, -0.65],
        size_m: [1.4, 0.9],
        colour: [196, 170, 132],
    };
    let mut world = World::new(table);
    for (k, x) in [-0.3, 0.3].into_iter().enumerate() {
        let mut container = body(
            &format!("box_{k}"),
            BodyShape::Container {
                size_m: [0.34, 0.26, 0.12],
                round: false,
                wall_m: 0.006,
            },
            [[50, 100, 200], [120, 122, 128]][k],
        );
        container.fixed = true;
        world.add_body(
            container,
            Placement::Table {
                xy: [x, -0.82],
                yaw: 0.0,
            },
        )?;
        let lid = body(
            &format!("lid_{k}"),
            BodyShape::Lid {
                size_m: [0.34, 0.26],
                round: false,
                thickness_m: 0.01,
                knob_radius_m: 0.015,
                knob_height_m: 0.03,
            },
            [[35, 70, 160], [95, 97, 104]][k],
        );
        world.add_body(
            lid,
            Placement::Table {
                xy: [x * 1.75, -0.42],
                yaw: 0.0,
            },
        )?;
        for (j, dx) in [-0.08, 0.08].into_iter().enumerate() {
            let fruit = body(
                &format!("inside_{k}_{j}"),
                BodyShape::Sphere { radius_m: 0.035 },
                [[250, 225, 40], [200, 30, 35]][j],
            );
            world.add_body(
                fruit,
                Placement::Inside {
                    container: format!("box_{k}"),
                    offset_xy: [dx, 0.0],
                    yaw: 0.0,
                },
            )?;
        }
    }
    let shapes = [
        BodyShape::Sphere { radius_m: 0.037 },
        BodyShape::Box {
            size_m: [0.05, 0.05, 0.05],
        },
        BodyShape::Cylinder {
            radius_m: 0.025,
            height_m: 0.15,
        },
        BodyShape::Box {
            size_m: [0.16, 0.04, 0.02],
        },
    ];
    let colours = [
        [255, 130, 0],
        [40, 170, 70],
        [70, 35, 20],
        [150, 152, 160],
        [140, 60, 200],
        [240, 240, 240],
    ];
    let spots = [
        [-0.12, -0.36],
        [0.12, -0.36],
        [-0.1, -0.5],
        [0.1, -0.5],
        [-0.3, -0.58],
        [0.3, -0.58],
        [0.0, -0.62],
        [-0.58, -0.64],
        [0.58, -0.64],
        [0.0, -0.76],
        [0.0, -0.92],
        [0.0, -1.04],
    ];
    for (k, xy) in spots.into_iter().enumerate() {
        let b = body(
            &format!("object_{k}"),
            shapes[k % shapes.len()],
            colours[k % colours.len()],
        );
        world.add_body(
            b,
            Placement::Table {
                xy,
                yaw: 0.3 * k as f64,
            },
        )?;
    }
    Ok(world)
}

/// Renders `frames` frames of [`scene`] from its top vantage point at Zivid 2 resolution.
pub fn measure(frames: usize) -> Result<RenderFigures, WorldError> {
    let world = scene()?;
    let views = default_vantage_points(world.table());
    let top = &views[0];
    let camera = look_at(top.camera_position, top.look_at);
    let intrinsics = Intrinsics::zivid2();
    let mut ms: Vec<f64> = (0..frames.max(1))
        .map(|k| {
            let options = RenderOptions {
                seed: k as u64,
                ..RenderOptions::default()
            };
            let start = Instant::now();
            let frame = render(&world, &camera, &intrinsics, &options);
            let elapsed = start.elapsed().as_secs_f64() * 1e3;
            std::hint::black_box(frame);
            elapsed
        })
        .collect();
    ms.sort_by(f64::total_cmp);
    Ok(RenderFigures {
        bodies: world.bodies().len(),
        width: intrinsics.width,
        height: intrinsics.height,
        frames: ms.len(),
        threads: rayon::current_num_threads(),
        ms_per_frame: FrameMs {
            median: ms[ms.len() / 2],
            min: ms[0],
            max: ms[ms.len() - 1],
        },
    })
}

/// The figures as lines for people.
pub fn summary(figures: &RenderFigures) -> Vec<String> {
    vec![
        format!(
            "render: {} bodies, {}x{} RGB + depth + segmentation, {} frames on {} threads",
            figures.bodies, figures.width, figures.height, figures.frames, figures.threads
        ),
        format!(
            "ms per frame: median {:.1}, min {:.1}, max {:.1} (target <= 30)",
            figures.ms_per_frame.median, figures.ms_per_frame.min, figures.ms_per_frame.max
        ),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_benchmark_scene_has_twenty_bodies_resting_where_placed() {
        let world = scene().expect("the layout fits");
        assert_eq!(world.bodies().len(), 20);
        assert!(world.is_inside("inside_0_0", "box_0"));
        assert!(world.is_inside("inside_1_1", "box_1"));
        assert!(!world.is_closed("box_0"));
    }
}
