//! The two indoor maps, in the spirit of PEDRA's indoor-long and indoor-vanleer: solid rock
//! carved into rooms and corridors, with blocks, low clutter (so that climbing and descending
//! matter) and several spawn poses each. Heights are 3 m.

use super::Pose;
use super::world::{Box3, VoxelWorld, material::*};
use std::f32::consts::{FRAC_PI_2, PI};

/// A drone map: its boxes (later ones win: rock, then carved space, then objects) and spawns.
#[derive(Debug, Clone, PartialEq)]
pub struct DroneMap {
    /// `long` or `vanleer`.
    pub name: &'static str,
    /// Size in metres (x, y, height).
    pub size: [f32; 3],
    /// The geometry.
    pub boxes: Vec<Box3>,
    /// Where episodes start.
    pub spawns: Vec<Pose>,
}

/// Cell size of the voxel grid, metres.
pub const VOXEL: f32 = 0.2;

impl DroneMap {
    /// The map called `name` (`long` or `vanleer`), or `None`.
    pub fn named(name: &str) -> Option<Self> {
        match name {
            "long" | "indoor-long" => Some(indoor_long()),
            "vanleer" | "indoor-vanleer" => Some(indoor_vanleer()),
            _ => None,
        }
    }

    /// The voxel world of the map.
    pub fn world(&self) -> VoxelWorld {
        VoxelWorld::new(self.size, VOXEL, &self.boxes)
    }
}

const H: [f32; 2] = [0.0, 3.0];

fn open(x: [f32; 2], y: [f32; 2]) -> Box3 {
    Box3::new(x, y, H, EMPTY)
}

/// A 40 x 24 m level: a hall with inner blocks, a corridor with a dogleg (about 35 m of it)
/// and a square room whose central block makes a loop.
pub fn indoor_long() -> DroneMap {
    let mut boxes = vec![Box3::new([0.0, 40.0], [0.0, 24.0], H, WALL)];
    boxes.extend([
        open([0.5, 18.0], [14.0, 23.5]), // the hall
        open([0.5, 21.0], [10.0, 13.0]), // corridor, first leg
        open([18.0, 21.0], [6.0, 13.0]), // the dogleg
        open([18.0, 30.5], [6.0, 9.0]),  // corridor, second leg
        open([30.0, 39.5], [0.5, 12.0]), // the room
        open([8.0, 11.0], [13.0, 14.0]), // a door from the hall to the corridor
    ]);
    boxes.extend([
        Box3::new([4.0, 6.0], [16.0, 18.0], H, BLOCK),
        Box3::new([10.0, 12.0], [19.0, 21.0], H, BLOCK),
        Box3::new([14.0, 15.0], [15.0, 17.5], H, BLOCK),
        Box3::new([33.5, 36.0], [4.0, 8.5], H, BLOCK), // the room's loop
        Box3::new([6.0, 7.0], [10.0, 11.0], [0.0, 1.0], CLUTTER),
        Box3::new([13.0, 13.3], [11.8, 13.0], H, WALL), // a partial wall
        Box3::new([24.0, 25.0], [8.0, 9.0], [0.0, 1.2], CLUTTER),
        Box3::new([27.0, 27.8], [6.0, 6.8], [0.0, 0.8], CLUTTER),
        Box3::new([37.0, 38.0], [10.0, 11.0], [0.0, 0.8], CLUTTER),
        Box3::new([2.0, 3.0], [21.0, 22.0], [0.0, 1.0], CLUTTER),
    ]);
    DroneMap {
        name: "long",
        size: [40.0, 24.0, 3.0],
        boxes,
        spawns: vec![
            Pose {
                x: 2.0,
                y: 11.5,
                z: 1.5,
                yaw: 0.0,
            },
            Pose {
                x: 16.0,
                y: 21.0,
                z: 1.5,
                yaw: PI,
            },
            Pose {
                x: 38.0,
                y: 2.0,
                z: 1.5,
                yaw: FRAC_PI_2,
            },
            Pose {
                x: 23.0,
                y: 7.5,
                z: 1.5,
                yaw: 0.0,
            },
        ],
    }
}

/// A 26 x 37 m building whose two inner blocks make a figure-8 ring of corridors, with a row
/// of desks and benches.
pub fn indoor_vanleer() -> DroneMap {
    let mut boxes = vec![
        Box3::new([0.0, 26.0], [0.0, 37.0], H, WALL),
        open([0.5, 25.5], [0.5, 36.5]),
        Box3::new([6.0, 20.0], [6.0, 16.0], H, BLOCK),
        Box3::new([6.0, 20.0], [21.0, 31.0], H, BLOCK),
    ];
    for k in 0..5 {
        let y = 8.0 + 2.0 * k as f32;
        boxes.push(Box3::new([1.5, 2.7], [y, y + 0.7], [0.0, 0.8], CLUTTER)); // desks
    }
    for k in 0..3 {
        let x = 8.0 + 4.0 * k as f32;
        boxes.push(Box3::new([x, x + 1.5], [33.0, 33.5], [0.0, 0.5], CLUTTER)); // benches
    }
    DroneMap {
        name: "vanleer",
        size: [26.0, 37.0, 3.0],
        boxes,
        spawns: vec![
            Pose {
                x: 3.0,
                y: 3.0,
                z: 1.5,
                yaw: FRAC_PI_2,
            },
            Pose {
                x: 23.0,
                y: 18.5,
                z: 1.5,
                yaw: FRAC_PI_2,
            },
            Pose {
                x: 13.0,
                y: 34.5,
                z: 1.5,
                yaw: 0.0,
            },
            Pose {
                x: 13.0,
                y: 18.5,
                z: 1.5,
                yaw: 0.0,
            },
        ],
    }
}

#[cfg(test)]
mod tests {
    use super::super::{RADIUS, camera};
    use super::*;

    #[test]
    fn every_spawn_is_free_and_sees_something() {
        for map in [indoor_long(), indoor_vanleer()] {
            let world = map.world();
            assert!(map.spawns.len() >= 3);
            for pose in &map.spawns {
                assert!(
                    !world.collides([pose.x, pose.y, pose.z], RADIUS),
                    "{}: {pose:?}",
                    map.name
                );
                let frame = camera::render(&world, pose);
                let nearest = frame.depth.iter().copied().fold(f32::INFINITY, f32::min);
                assert!(nearest > RADIUS, "{}: {pose:?} sees {nearest}", map.name);
            }
        }
    }

    #[test]
    fn the_maps_are_carved_as_described() {
        let long = indoor_long().world();
        assert_eq!(long.material_at([10.0, 11.5, 1.5]), EMPTY, "corridor");
        assert_eq!(long.material_at([10.0, 5.0, 1.5]), WALL, "rock");
        assert_eq!(long.material_at([35.0, 6.0, 1.5]), BLOCK, "the room's loop");
        assert_eq!(long.material_at([6.5, 10.5, 0.5]), CLUTTER);
        assert_eq!(
            long.material_at([6.5, 10.5, 1.5]),
            EMPTY,
            "fly over the clutter"
        );
        let vanleer = indoor_vanleer().world();
        assert_eq!(
            vanleer.material_at([13.0, 18.5, 1.5]),
            EMPTY,
            "the figure-8's waist"
        );
        assert_eq!(vanleer.material_at([13.0, 10.0, 1.5]), BLOCK);
    }
}
