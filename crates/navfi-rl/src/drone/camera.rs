//! The level front camera: one ray per pixel of a 103 x 103 image spanning 80 x 45 degrees,
//! shaded colour (albedo x (ambient + Lambert) with distance fog, a checker on the floor) and
//! planar depth in metres.

use super::Pose;
use super::world::{RAY_BATCH, VoxelWorld, material};

/// Image side in pixels.
pub const SIDE: usize = 103;
/// Horizontal field of view, degrees.
pub const HORIZONTAL_FOV: f32 = 80.0;
/// Vertical field of view, degrees.
pub const VERTICAL_FOV: f32 = 45.0;
/// Rays stop here (metres); depth beyond is this.
pub const RANGE: f32 = 20.0;

/// One camera frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Colour in [0, 1], channel major (3 x 103 x 103): the network's input layout.
    pub rgb: Vec<f32>,
    /// Planar depth in metres, row major (103 x 103), at most [`RANGE`].
    pub depth: Vec<f32>,
}

fn albedo(material: u8, point: [f32; 3]) -> [f32; 3] {
    match material {
        material::WALL => [0.78, 0.74, 0.66],
        material::BLOCK => [0.45, 0.52, 0.62],
        material::CLUTTER => [0.70, 0.45, 0.25],
        material::FLOOR => {
            let checker = ((point[0].floor() + point[1].floor()) as i64).rem_euclid(2) == 0;
            if checker {
                [0.35, 0.33, 0.30]
            } else {
                [0.55, 0.52, 0.48]
            }
        }
        material::CEILING => [0.90, 0.90, 0.88],
        _ => [1.0, 0.0, 1.0],
    }
}

/// Renders the view from `pose` (camera at the drone's centre, level, looking along yaw).
pub fn render(world: &VoxelWorld, pose: &Pose) -> Frame {
    let (sin, cos) = pose.yaw.sin_cos();
    let forward = [cos, sin, 0.0];
    let right = [sin, -cos, 0.0];
    let half_w = (HORIZONTAL_FOV.to_radians() / 2.0).tan();
    let half_h = (VERTICAL_FOV.to_radians() / 2.0).tan();
    let light = {
        let l = [0.3f32, 0.5, 1.0];
        let n = (l[0] * l[0] + l[1] * l[1] + l[2] * l[2]).sqrt();
        l.map(|v| v / n)
    };
    let mut rgb = vec![0.0; 3 * SIDE * SIDE];
    let mut depth = vec![RANGE; SIDE * SIDE];
    let origin = [pose.x, pose.y, pose.z];
    let mut directions = [[0.0f32; 3]; RAY_BATCH];
    let mut norms = [0.0f32; RAY_BATCH];
    let mut hits = [None; RAY_BATCH];
    for row in 0..SIDE {
        let up = (1.0 - 2.0 * (row as f32 + 0.5) / SIDE as f32) * half_h;
        // A few pixels of the row at a time: their rays are traversed together.
        for first in (0..SIDE).step_by(RAY_BATCH) {
            let count = RAY_BATCH.min(SIDE - first);
            for k in 0..count {
                let col = first + k;
                let across = (2.0 * (col as f32 + 0.5) / SIDE as f32 - 1.0) * half_w;
                let d = [
                    forward[0] + across * right[0],
                    forward[1] + across * right[1],
                    up,
                ];
                norms[k] = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                directions[k] = d.map(|v| v / norms[k]);
            }
            world.cast_batch(origin, &directions[..count], RANGE, &mut hits[..count]);
            for k in 0..count {
                let pixel = row * SIDE + first + k;
                let colour = match hits[k] {
                    Some(hit) => {
                        // Planar depth: along the optical axis.
                        depth[pixel] = (hit.distance / norms[k]).min(RANGE);
                        let lambert = (hit.normal[0] * light[0]
                            + hit.normal[1] * light[1]
                            + hit.normal[2] * light[2])
                            .abs();
                        let fog = (-hit.distance / 25.0).exp();
                        let base = albedo(hit.material, hit.point);
                        base.map(|a| a * (0.35 + 0.65 * lambert) * fog + 0.6 * (1.0 - fog))
                    }
                    None => [0.6, 0.6, 0.6],
                };
                for (c, value) in colour.iter().enumerate() {
                    rgb[c * SIDE * SIDE + pixel] = value.clamp(0.0, 1.0);
                }
            }
        }
    }
    Frame { rgb, depth }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::drone::world::test_room;

    #[test]
    fn the_centre_pixel_sees_the_wall_ahead_at_its_distance() {
        let world = test_room(10.0);
        let frame = render(
            &world,
            &Pose {
                x: 1.05,
                y: 3.05,
                z: 1.5,
                yaw: 0.0,
            },
        );
        let centre = frame.depth[51 * SIDE + 51];
        assert!((centre - 4.95).abs() < 0.05, "{centre}");
        // The top rows see the ceiling, the bottom rows the floor: both nearer than the wall
        // at the image's edge columns... and every value is a colour.
        assert!(frame.depth[0] < 4.95 && frame.depth[SIDE * SIDE - 1] < 4.95);
        assert!(frame.rgb.iter().all(|v| (0.0..=1.0).contains(v)));
        // Turning round, the near wall behind is at about 1 m.
        let back = render(
            &world,
            &Pose {
                x: 1.05,
                y: 3.05,
                z: 1.5,
                yaw: std::f32::consts::PI,
            },
        );
        assert!((back.depth[51 * SIDE + 51] - 1.05).abs() < 0.05);
    }
}
