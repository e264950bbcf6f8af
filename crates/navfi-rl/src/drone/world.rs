//! The voxel world: boxes rasterised into a grid of material ids, between a floor at z = 0
//! and a ceiling; ray casting by voxel traversal (Amanatides and Woo).

use serde::Serialize;

/// Material ids (0 is empty space).
pub mod material {
    /// Nothing.
    pub const EMPTY: u8 = 0;
    /// Walls, and everything outside the map.
    pub const WALL: u8 = 1;
    /// Pillars and inner blocks.
    pub const BLOCK: u8 = 2;
    /// Clutter: boxes, bins, desks.
    pub const CLUTTER: u8 = 3;
    /// The floor (z = 0).
    pub const FLOOR: u8 = 4;
    /// The ceiling.
    pub const CEILING: u8 = 5;
}

/// A box in metres, `min` inclusive to `max`, turned by `yaw` radians (counter-clockwise)
/// about its vertical centre line: a rotated wall when thin. `yaw` 0 is axis-aligned.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Box3 {
    /// Lower corner (x, y, z) before the turn.
    pub min: [f32; 3],
    /// Upper corner before the turn.
    pub max: [f32; 3],
    /// Its material id.
    pub material: u8,
    /// The turn about the vertical line through the box's centre, radians.
    pub yaw: f32,
}

impl Box3 {
    /// An axis-aligned box from x, y, z ranges.
    pub const fn new(x: [f32; 2], y: [f32; 2], z: [f32; 2], material: u8) -> Self {
        Self {
            min: [x[0], y[0], z[0]],
            max: [x[1], y[1], z[1]],
            material,
            yaw: 0.0,
        }
    }

    /// A wall `length` x `thickness` metres in plan, centred on `centre` (x, y), spanning
    /// heights `z`, its length along the direction `yaw` radians from +x.
    pub fn rotated_wall(
        centre: [f32; 2],
        length: f32,
        thickness: f32,
        z: [f32; 2],
        yaw: f32,
        material: u8,
    ) -> Self {
        let (half_l, half_t) = (length / 2.0, thickness / 2.0);
        Self {
            min: [centre[0] - half_l, centre[1] - half_t, z[0]],
            max: [centre[0] + half_l, centre[1] + half_t, z[1]],
            material,
            yaw,
        }
    }

    /// Whether the point (x, y) is inside the turned box's plan.
    fn contains_plan(&self, x: f32, y: f32) -> bool {
        let centre = [
            (self.min[0] + self.max[0]) / 2.0,
            (self.min[1] + self.max[1]) / 2.0,
        ];
        let (sin, cos) = self.yaw.sin_cos();
        // Into the box's own frame: turn back by yaw.
        let (dx, dy) = (x - centre[0], y - centre[1]);
        let (u, v) = (cos * dx + sin * dy, -sin * dx + cos * dy);
        u.abs() <= (self.max[0] - self.min[0]) / 2.0 && v.abs() <= (self.max[1] - self.min[1]) / 2.0
    }

    /// The plan's axis-aligned bounds (x, y) after the turn.
    fn plan_bounds(&self) -> ([f32; 2], [f32; 2]) {
        if self.yaw == 0.0 {
            return ([self.min[0], self.max[0]], [self.min[1], self.max[1]]);
        }
        let centre = [
            (self.min[0] + self.max[0]) / 2.0,
            (self.min[1] + self.max[1]) / 2.0,
        ];
        let (half_x, half_y) = (
            (self.max[0] - self.min[0]) / 2.0,
            (self.max[1] - self.min[1]) / 2.0,
        );
        let (sin, cos) = self.yaw.sin_cos();
        let reach_x = half_x * cos.abs() + half_y * sin.abs();
        let reach_y = half_x * sin.abs() + half_y * cos.abs();
        (
            [centre[0] - reach_x, centre[0] + reach_x],
            [centre[1] - reach_y, centre[1] + reach_y],
        )
    }
}

/// Rays [`VoxelWorld::cast_batch`] traverses together.
pub const RAY_BATCH: usize = 4;

/// A ray in traversal: what does not change along it, its cell, the distances to its next
/// boundary crossings, and how far it has come.
#[derive(Debug, Clone, Copy)]
struct Ray {
    origin: [f32; 3],
    direction: [f32; 3],
    step: [isize; 3],
    delta: [f32; 3],
    inverse: [f32; 3],
    cell: [isize; 3],
    next: [f32; 3],
    t: f32,
    /// The clearance of `cell` (0: solid or outside; every empty cell has at least 1).
    room: u8,
}

impl Ray {
    /// The cell and the next boundary crossings from the point at distance `from`.
    #[inline(always)]
    fn setup(&mut self, from: f32, v: f32) {
        for a in 0..3 {
            let p = self.origin[a] + self.direction[a] * from;
            self.cell[a] = (p / v).floor() as isize;
            self.next[a] = f32::INFINITY;
            if self.step[a] != 0 {
                let boundary = (self.cell[a] + (self.step[a] > 0) as isize) as f32 * v;
                self.next[a] = from + (boundary - p) * self.inverse[a];
            }
        }
    }
}

/// Where a ray stopped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance along the ray, metres.
    pub distance: f32,
    /// What it hit.
    pub material: u8,
    /// The face normal of the hit (axis-aligned, unit).
    pub normal: [f32; 3],
    /// The hit point.
    pub point: [f32; 3],
}

/// A voxel grid of materials over `[0, size]` in metres, `voxel` metres a cell.
#[derive(Debug, Clone, PartialEq)]
pub struct VoxelWorld {
    voxel: f32,
    cells: [usize; 3],
    size: [f32; 3],
    grid: Vec<u8>,
    /// Per cell, its Chebyshev distance in cells to the nearest solid cell (or the outside),
    /// capped at 255: rays leap through empty space with it.
    clearance: Vec<u8>,
}

impl VoxelWorld {
    /// Rasterises `boxes` (a cell is filled when its centre is inside a box; later boxes win)
    /// into a world of `size` metres (x, y, height) with cells of `voxel` metres.
    pub fn new(size: [f32; 3], voxel: f32, boxes: &[Box3]) -> Self {
        let cells = size.map(|s| (s / voxel).ceil() as usize);
        let mut grid = vec![material::EMPTY; cells[0] * cells[1] * cells[2]];
        for b in boxes {
            let (plan_x, plan_y) = b.plan_bounds();
            let bounds = [plan_x, plan_y, [b.min[2], b.max[2]]];
            let range = |axis: usize| {
                let low = ((bounds[axis][0] / voxel - 0.5).ceil().max(0.0)) as usize;
                let high = ((bounds[axis][1] / voxel - 0.5).floor() as isize)
                    .min(cells[axis] as isize - 1);
                low..(high + 1).max(0) as usize
            };
            for z in range(2) {
                for y in range(1) {
                    for x in range(0) {
                        // A turned box also tests each cell centre in its own frame.
                        let centre = |i: usize| (i as f32 + 0.5) * voxel;
                        if b.yaw == 0.0 || b.contains_plan(centre(x), centre(y)) {
                            grid[(z * cells[1] + y) * cells[0] + x] = b.material;
                        }
                    }
                }
            }
        }
        let clearance = clearance(&grid, cells);
        Self {
            voxel,
            cells,
            size,
            grid,
            clearance,
        }
    }

    /// Size in metres (x, y, height).
    pub fn size(&self) -> [f32; 3] {
        self.size
    }

    /// Cell size in metres.
    pub fn voxel(&self) -> f32 {
        self.voxel
    }

    /// The material of the cell holding `point`: walls outside the map in x and y, floor
    /// below z = 0 and ceiling above the height.
    pub fn material_at(&self, point: [f32; 3]) -> u8 {
        if point[2] < 0.0 {
            return material::FLOOR;
        }
        if point[2] >= self.size[2] {
            return material::CEILING;
        }
        let cell = point.map(|p| (p / self.voxel).floor() as isize);
        self.cell(cell)
    }

    fn cell(&self, cell: [isize; 3]) -> u8 {
        if cell[2] < 0 {
            return material::FLOOR;
        }
        if cell[2] >= self.cells[2] as isize {
            return material::CEILING;
        }
        if cell[0] < 0
            || cell[1] < 0
            || cell[0] >= self.cells[0] as isize
            || cell[1] >= self.cells[1] as isize
        {
            return material::WALL;
        }
        self.grid[(cell[2] as usize * self.cells[1] + cell[1] as usize) * self.cells[0]
            + cell[0] as usize]
    }

    /// Casts a ray from `origin` along the unit vector `direction` for at most `range`
    /// metres; `None` if it meets nothing. Exact voxel traversal, leaping through empty space
    /// where the clearance allows (the result is the same as without the leaps: tested).
    pub fn cast(&self, origin: [f32; 3], direction: [f32; 3], range: f32) -> Option<Hit> {
        self.traverse(origin, direction, range, true)
    }

    /// [`cast`](Self::cast) of up to [`RAY_BATCH`] rays from one `origin`, bit for bit the
    /// same hits, traversed in lockstep: one ray's steps wait on memory and division, so
    /// several independent rays keep the core busy.
    pub fn cast_batch(
        &self,
        origin: [f32; 3],
        directions: &[[f32; 3]],
        range: f32,
        hits: &mut [Option<Hit>],
    ) {
        assert!(directions.len() <= RAY_BATCH && hits.len() == directions.len());
        let mut rays: [Option<Ray>; RAY_BATCH] = [None; RAY_BATCH];
        let mut active = 0;
        for (k, &direction) in directions.iter().enumerate() {
            match self.start(origin, direction) {
                Ok(ray) => {
                    rays[k] = Some(ray);
                    active += 1;
                }
                Err(hit) => hits[k] = Some(hit),
            }
        }
        while active > 0 {
            for (k, slot) in rays.iter_mut().enumerate().take(directions.len()) {
                if let Some(ray) = slot
                    && let Some(outcome) = self.advance(ray, range, true)
                {
                    hits[k] = outcome;
                    *slot = None;
                    active -= 1;
                }
            }
        }
    }

    fn traverse(
        &self,
        origin: [f32; 3],
        direction: [f32; 3],
        range: f32,
        leap: bool,
    ) -> Option<Hit> {
        let mut ray = match self.start(origin, direction) {
            Ok(ray) => ray,
            Err(hit) => return Some(hit),
        };
        loop {
            if let Some(outcome) = self.advance(&mut ray, range, leap) {
                return outcome;
            }
        }
    }

    /// A ray's state at its origin, or the hit if the origin is inside something.
    fn start(&self, origin: [f32; 3], direction: [f32; 3]) -> Result<Ray, Hit> {
        let v = self.voxel;
        let start = self.cell(origin.map(|p| (p / v).floor() as isize));
        if start != material::EMPTY {
            return Err(Hit {
                distance: 0.0,
                material: start,
                normal: [0.0; 3],
                point: origin,
            });
        }
        // Steps, per-cell distances and inverse directions do not change along the ray.
        let mut ray = Ray {
            origin,
            direction,
            step: [0; 3],
            delta: [f32::INFINITY; 3],
            inverse: [0.0; 3],
            cell: [0; 3],
            next: [f32::INFINITY; 3],
            t: 0.0,
            room: 0,
        };
        for (a, &d) in direction.iter().enumerate() {
            if d != 0.0 {
                ray.inverse[a] = 1.0 / d;
                ray.step[a] = if d > 0.0 { 1 } else { -1 };
                ray.delta[a] = v * ray.inverse[a].abs();
            }
        }
        ray.setup(0.0, v);
        ray.room = self.clearance_of(ray.cell);
        Ok(ray)
    }

    /// One step of `ray`: a leap through empty space (with `leap`, where the clearance allows)
    /// or a move to the next cell. `Some(outcome)` when the ray is done: its hit, or `None`
    /// past `range`.
    #[inline(always)]
    fn advance(&self, ray: &mut Ray, range: f32, leap: bool) -> Option<Option<Hit>> {
        let v = self.voxel;
        if leap && ray.room >= 3 {
            // Every cell within room - 1 (Chebyshev) is empty: moving room - 2 cells' length
            // cannot leave that block.
            ray.t += (ray.room - 2) as f32 * v;
            if ray.t > range {
                return Some(None);
            }
            ray.setup(ray.t, v);
            ray.room = self.clearance_of(ray.cell);
            return None;
        }
        let next = ray.next;
        let axis = if next[0] < next[1] {
            if next[0] < next[2] { 0 } else { 2 }
        } else if next[1] < next[2] {
            1
        } else {
            2
        };
        ray.t = next[axis];
        if ray.t > range {
            return Some(None);
        }
        ray.cell[axis] += ray.step[axis];
        ray.next[axis] += ray.delta[axis];
        // One load tells empty from solid (clearance 0) and gives the next leap's room.
        ray.room = self.clearance_of(ray.cell);
        if ray.room != 0 {
            return None;
        }
        let m = self.cell(ray.cell);
        let mut normal = [0.0; 3];
        normal[axis] = -ray.step[axis] as f32;
        let (origin, direction, t) = (ray.origin, ray.direction, ray.t);
        Some(Some(Hit {
            distance: t,
            material: m,
            normal,
            point: [
                origin[0] + direction[0] * t,
                origin[1] + direction[1] * t,
                origin[2] + direction[2] * t,
            ],
        }))
    }

    fn clearance_of(&self, cell: [isize; 3]) -> u8 {
        if (0..3).any(|a| cell[a] < 0 || cell[a] >= self.cells[a] as isize) {
            return 0;
        }
        self.clearance[(cell[2] as usize * self.cells[1] + cell[1] as usize) * self.cells[0]
            + cell[0] as usize]
    }

    /// Whether a sphere of `radius` at `centre` touches anything (geometry, floor, ceiling,
    /// or the map's edge).
    pub fn collides(&self, centre: [f32; 3], radius: f32) -> bool {
        if centre[2] - radius < 0.0 || centre[2] + radius > self.size[2] {
            return true;
        }
        let v = self.voxel;
        let low = centre.map(|c| ((c - radius) / v).floor() as isize);
        let high = centre.map(|c| ((c + radius) / v).floor() as isize);
        for z in low[2]..=high[2] {
            for y in low[1]..=high[1] {
                for x in low[0]..=high[0] {
                    if self.cell([x, y, z]) == material::EMPTY {
                        continue;
                    }
                    // Distance from the centre to the cell's box.
                    let cell = [x, y, z];
                    let mut d2 = 0.0;
                    for a in 0..3 {
                        let (lo, hi) = (cell[a] as f32 * v, (cell[a] + 1) as f32 * v);
                        let d = if centre[a] < lo {
                            lo - centre[a]
                        } else if centre[a] > hi {
                            centre[a] - hi
                        } else {
                            0.0
                        };
                        d2 += d * d;
                    }
                    if d2 <= radius * radius {
                        return true;
                    }
                }
            }
        }
        false
    }
}

/// Chebyshev distance transform: two chamfer passes over the 26-neighbourhood, with the
/// outside of the grid solid.
fn clearance(grid: &[u8], cells: [usize; 3]) -> Vec<u8> {
    let [nx, ny, nz] = cells;
    let index = |x: usize, y: usize, z: usize| (z * ny + y) * nx + x;
    let mut d = vec![0u8; grid.len()];
    for z in 0..nz {
        for y in 0..ny {
            for x in 0..nx {
                if grid[index(x, y, z)] == material::EMPTY {
                    let edge = [x + 1, nx - x, y + 1, ny - y, z + 1, nz - z]
                        .into_iter()
                        .min()
                        .unwrap_or(0);
                    d[index(x, y, z)] = edge.min(255) as u8;
                }
            }
        }
    }
    let mut pass = |order: &mut dyn Iterator<Item = (usize, usize, usize)>, sign: isize| {
        for (x, y, z) in order {
            let here = index(x, y, z);
            if d[here] == 0 {
                continue;
            }
            let mut best = d[here];
            for dz in -1..=1isize {
                for dy in -1..=1isize {
                    for dx in -1..=1isize {
                        // Only the neighbours the pass has already visited.
                        let earlier = (dz, dy, dx) < (0, 0, 0);
                        if (sign < 0) != earlier || (dz, dy, dx) == (0, 0, 0) {
                            continue;
                        }
                        let (qx, qy, qz) = (x as isize + dx, y as isize + dy, z as isize + dz);
                        if qx < 0
                            || qy < 0
                            || qz < 0
                            || qx >= nx as isize
                            || qy >= ny as isize
                            || qz >= nz as isize
                        {
                            continue;
                        }
                        best = best
                            .min(d[index(qx as usize, qy as usize, qz as usize)].saturating_add(1));
                    }
                }
            }
            d[here] = best;
        }
    };
    let forward = (0..nz).flat_map(|z| (0..ny).flat_map(move |y| (0..nx).map(move |x| (x, y, z))));
    pass(&mut forward.into_iter(), -1);
    let backward = (0..nz).rev().flat_map(|z| {
        (0..ny)
            .rev()
            .flat_map(move |y| (0..nx).rev().map(move |x| (x, y, z)))
    });
    pass(&mut backward.into_iter(), 1);
    d
}

/// The test fixture of the drone modules: a room `length` x 6 x 3 m on 0.1 m cells, with a
/// 1 m thick block filling its width at x = 6..7 m.
#[cfg(test)]
pub(crate) fn test_room(length: f32) -> VoxelWorld {
    VoxelWorld::new(
        [length, 6.0, 3.0],
        0.1,
        &[Box3::new(
            [6.0, 7.0],
            [0.0, 6.0],
            [0.0, 3.0],
            material::BLOCK,
        )],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn room() -> VoxelWorld {
        test_room(10.0)
    }

    #[test]
    fn a_rotated_wall_is_hit_where_its_plane_is() {
        // A wall at 45 degrees through (5, 3), along x - y = 2: at height y its face towards
        // -x is at x = y + 2 - (thickness / 2) sqrt(2).
        let wall = Box3::rotated_wall(
            [5.0, 3.0],
            6.0,
            0.4,
            [0.0, 3.0],
            std::f32::consts::FRAC_PI_4,
            material::BLOCK,
        );
        let world = VoxelWorld::new([10.0, 6.0, 3.0], 0.1, &[wall]);
        for y0 in [1.5f32, 2.5, 3.5] {
            // A ray along +x from (1, y0) meets the face at x = y0 + 2 - 0.2 sqrt(2).
            let hit = world.cast([1.0, y0, 1.5], [1.0, 0.0, 0.0], 20.0).unwrap();
            let expected = y0 + 2.0 - 0.2 * std::f32::consts::SQRT_2 - 1.0;
            // Voxels make a staircase: within one cell's diagonal.
            assert!(
                (hit.distance - expected).abs() <= 0.1 * std::f32::consts::SQRT_2,
                "from y {y0}: {} against {expected}",
                hit.distance
            );
            assert_eq!(hit.material, material::BLOCK);
        }
        // Beyond its ends (|along| > 3 m) there is no wall: a ray at y = 0.3 passes below it.
        let clear = world.cast([0.5, 0.3, 1.5], [1.0, 0.0, 0.0], 20.0).unwrap();
        assert_eq!(
            clear.material,
            material::WALL,
            "the map's edge, not the wall"
        );
        // An axis-aligned box rasterises as before.
        assert_eq!(Box3::new([0.0, 1.0], [0.0, 1.0], [0.0, 1.0], 2).yaw, 0.0);
    }

    #[test]
    fn rays_stop_at_the_first_surface() {
        let w = room();
        let hit = w.cast([1.05, 3.05, 1.5], [1.0, 0.0, 0.0], 20.0).unwrap();
        assert!((hit.distance - 4.95).abs() < 1e-4, "{hit:?}");
        assert_eq!(
            (hit.material, hit.normal),
            (material::BLOCK, [-1.0, 0.0, 0.0])
        );
        let down = w.cast([1.05, 3.05, 1.5], [0.0, 0.0, -1.0], 20.0).unwrap();
        assert_eq!(down.material, material::FLOOR);
        assert!((down.distance - 1.5).abs() < 1e-4);
        let up = w.cast([1.05, 3.05, 1.5], [0.0, 0.0, 1.0], 20.0).unwrap();
        assert_eq!(up.material, material::CEILING);
        let back = w.cast([1.05, 3.05, 1.5], [-1.0, 0.0, 0.0], 20.0).unwrap();
        assert_eq!(back.material, material::WALL);
        assert!((back.distance - 1.05).abs() < 1e-4);
        assert!(w.cast([1.05, 3.05, 1.5], [1.0, 0.0, 0.0], 2.0).is_none());
    }

    #[test]
    fn leaping_rays_hit_exactly_what_stepping_rays_hit() {
        let maps = [
            crate::drone::maps::indoor_long(),
            crate::drone::maps::indoor_vanleer(),
        ];
        let mut rng = navfi_core::TrialSeed::from_value(9).stream("rays");
        use rand::RngExt;
        for map in maps {
            let world = map.world();
            for pose in &map.spawns {
                for _ in 0..300 {
                    let (yaw, pitch): (f32, f32) =
                        (rng.random_range(-3.2..3.2), rng.random_range(-0.8..0.8));
                    let d = [
                        yaw.cos() * pitch.cos(),
                        yaw.sin() * pitch.cos(),
                        pitch.sin(),
                    ];
                    let o = [pose.x, pose.y, pose.z];
                    let (fast, slow) = (
                        world.traverse(o, d, 20.0, true),
                        world.traverse(o, d, 20.0, false),
                    );
                    match (fast, slow) {
                        (Some(a), Some(b)) => {
                            assert_eq!((a.material, a.normal), (b.material, b.normal), "{d:?}");
                            assert!(
                                (a.distance - b.distance).abs() < 1e-3,
                                "{} vs {}",
                                a.distance,
                                b.distance
                            );
                        }
                        (None, None) => {}
                        other => panic!("{other:?}"),
                    }
                }
            }
        }
    }

    #[test]
    fn batched_rays_hit_bit_for_bit_what_single_rays_hit() {
        let map = crate::drone::maps::indoor_long();
        let world = map.world();
        let mut rng = navfi_core::TrialSeed::from_value(10).stream("rays");
        use rand::RngExt;
        for pose in &map.spawns {
            let origin = [pose.x, pose.y, pose.z];
            for count in [1, RAY_BATCH - 1, RAY_BATCH, 2, RAY_BATCH] {
                let directions: Vec<[f32; 3]> = (0..count)
                    .map(|_| {
                        let (yaw, pitch): (f32, f32) =
                            (rng.random_range(-3.2..3.2), rng.random_range(-0.8..0.8));
                        [
                            yaw.cos() * pitch.cos(),
                            yaw.sin() * pitch.cos(),
                            pitch.sin(),
                        ]
                    })
                    .collect();
                let range = rng.random_range(0.5..20.0);
                let mut hits = vec![None; count];
                world.cast_batch(origin, &directions, range, &mut hits);
                for (direction, hit) in directions.iter().zip(&hits) {
                    let single = world.cast(origin, *direction, range);
                    assert_eq!(
                        hit.map(|h| (h.distance.to_bits(), h.material, h.point.map(f32::to_bits))),
                        single.map(|h| (
                            h.distance.to_bits(),
                            h.material,
                            h.point.map(f32::to_bits)
                        )),
                        "{direction:?}"
                    );
                }
            }
        }
        // A ray from inside a wall stops where it starts, in a batch too.
        let mut hits = [None; 2];
        world.cast_batch(
            [-1.0, 1.0, 1.0],
            &[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            20.0,
            &mut hits,
        );
        assert!(hits.iter().all(|h| h.is_some_and(|h| h.distance == 0.0)));
    }

    #[test]
    fn clearance_is_the_chebyshev_distance_to_solid() {
        let w = room(); // 0.1 m cells; block from x = 6 m; walls outside
        let at = |x: f32, y: f32, z: f32| {
            w.clearance_of([(x / 0.1) as isize, (y / 0.1) as isize, (z / 0.1) as isize])
        };
        assert_eq!(at(5.95, 3.05, 1.55), 1, "next to the block");
        assert_eq!(at(5.55, 3.05, 1.55), 5);
        assert_eq!(at(0.05, 3.05, 1.55), 1, "next to the map's edge");
        assert_eq!(
            at(3.05, 3.05, 1.45),
            15,
            "1.5 m from the floor is the nearest"
        );
    }

    #[test]
    fn spheres_collide_with_geometry_floor_and_ceiling() {
        let w = room();
        assert!(!w.collides([3.0, 3.0, 1.5], 0.3));
        assert!(w.collides([5.8, 3.0, 1.5], 0.3));
        assert!(!w.collides([5.6, 3.0, 1.5], 0.3));
        assert!(w.collides([3.0, 3.0, 0.2], 0.3));
        assert!(w.collides([3.0, 3.0, 2.8], 0.3));
        assert!(w.collides([0.1, 3.0, 1.5], 0.3), "the map's edge is a wall");
    }
}
