//! A drone map seen from above, with flown paths drawn on it, as a PNG: what `navfi drone
//! map` writes and what drone reports show for each fault location.

use navfi_rl::drone::maps::DroneMap;
use navfi_rl::drone::world::material;
use navfi_rl::drone::{Flight, Pose};

/// Pixels a metre.
const PIXELS_PER_METRE: f32 = 20.0;

/// The colour of fault-free flights (blue).
pub const FAULT_FREE: [u8; 3] = [40, 90, 210];
/// The colour of faulty flights (red).
pub const FAULTY: [u8; 3] = [215, 35, 35];
/// The colour of a faulty flight's collision mark, an X where it ended on geometry (black).
pub const COLLISION: [u8; 3] = [0, 0, 0];
/// The colour of a fault-free flight's collision mark (navy).
pub const FAULT_FREE_COLLISION: [u8; 3] = [15, 30, 110];
/// The colour of spawn poses, a disc and a heading line (green).
pub const SPAWN: [u8; 3] = [20, 150, 60];

/// A top view: a horizontal slice of the map (walls dark, blocks blue-grey, clutter brown)
/// in RGB, north (high y) up, 20 pixels a metre.
#[derive(Debug, Clone)]
pub struct TopView {
    width: usize,
    height: usize,
    map_height: f32,
    rgb: Vec<u8>,
}

impl TopView {
    /// The slice of `map` at `height` metres above the floor (clutter lower than it shows as
    /// free space).
    pub fn of(map: &DroneMap, height: f32) -> Self {
        let world = map.world();
        let width = (map.size[0] * PIXELS_PER_METRE).round() as usize;
        let rows = (map.size[1] * PIXELS_PER_METRE).round() as usize;
        let mut rgb = vec![0u8; width * rows * 3];
        for py in 0..rows {
            for px in 0..width {
                let x = (px as f32 + 0.5) / PIXELS_PER_METRE;
                let y = map.size[1] - (py as f32 + 0.5) / PIXELS_PER_METRE;
                let colour = match world.material_at([x, y, height]) {
                    material::EMPTY => [235, 235, 230],
                    material::WALL => [60, 60, 60],
                    material::BLOCK => [90, 110, 150],
                    material::CLUTTER => [190, 120, 60],
                    _ => [0, 0, 0],
                };
                let at = 3 * (py * width + px);
                rgb[at..at + 3].copy_from_slice(&colour);
            }
        }
        Self {
            width,
            height: rows,
            map_height: map.size[1],
            rgb,
        }
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// The RGB bytes, row by row from the north edge.
    pub fn rgb(&self) -> &[u8] {
        &self.rgb
    }

    /// The pixel of a position (metres), as real coordinates.
    fn pixel(&self, x: f32, y: f32) -> (f32, f32) {
        (
            x * PIXELS_PER_METRE,
            (self.map_height - y) * PIXELS_PER_METRE,
        )
    }

    /// Paints the pixel at (`px`, `py`) if it is inside the picture.
    fn paint(&mut self, px: i64, py: i64, colour: [u8; 3]) {
        if px >= 0 && py >= 0 && (px as usize) < self.width && (py as usize) < self.height {
            let at = 3 * (py as usize * self.width + px as usize);
            self.rgb[at..at + 3].copy_from_slice(&colour);
        }
    }

    /// A disc of `radius` pixels around the real pixel (`cx`, `cy`).
    fn disc(&mut self, cx: f32, cy: f32, radius: f32, colour: [u8; 3]) {
        let r = radius.ceil() as i64;
        let (ix, iy) = (cx.round() as i64, cy.round() as i64);
        for dy in -r..=r {
            for dx in -r..=r {
                let (fx, fy) = ((ix + dx) as f32 - cx, (iy + dy) as f32 - cy);
                if fx * fx + fy * fy <= radius * radius {
                    self.paint(ix + dx, iy + dy, colour);
                }
            }
        }
    }

    /// A line `width` pixels wide between two positions (metres).
    fn line(&mut self, from: (f32, f32), to: (f32, f32), width: f32, colour: [u8; 3]) {
        let (a, b) = (self.pixel(from.0, from.1), self.pixel(to.0, to.1));
        let length = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
        let dots = (length * 2.0).ceil().max(1.0) as usize;
        for k in 0..=dots {
            let t = k as f32 / dots as f32;
            self.disc(
                a.0 + t * (b.0 - a.0),
                a.1 + t * (b.1 - a.1),
                width / 2.0,
                colour,
            );
        }
    }

    /// Draws the spawn poses: a disc and a line along the heading.
    pub fn draw_spawns(&mut self, spawns: &[Pose]) {
        for pose in spawns {
            let ahead = (pose.x + 0.7 * pose.yaw.cos(), pose.y + 0.7 * pose.yaw.sin());
            self.line((pose.x, pose.y), ahead, 2.0, SPAWN);
            let (cx, cy) = self.pixel(pose.x, pose.y);
            self.disc(cx, cy, 4.0, SPAWN);
        }
    }

    /// Draws a flown path (poses in order, as `navfi_rl::drone::fly_traced` gives them) as a
    /// line `width` pixels wide, and an X in `collision` at its end if one is given (a
    /// flight that ended on geometry).
    pub fn draw_path(
        &mut self,
        path: &[Pose],
        width: f32,
        colour: [u8; 3],
        collision: Option<[u8; 3]>,
    ) {
        for pair in path.windows(2) {
            self.line(
                (pair[0].x, pair[0].y),
                (pair[1].x, pair[1].y),
                width,
                colour,
            );
        }
        if let (Some(mark), Some(end)) = (collision, path.last()) {
            let (cx, cy) = self.pixel(end.x, end.y);
            for k in -6i64..=6 {
                for thick in -1i64..=1 {
                    let (x, y) = (cx.round() as i64 + k, cy.round() as i64 + k);
                    self.paint(x + thick, y, mark);
                    let y = cy.round() as i64 - k;
                    self.paint(x + thick, y, mark);
                }
            }
        }
    }

    /// Draws every flight of `paths` (one a flight, in `flights`' order) with
    /// [`draw_path`](Self::draw_path), marking in `collision` those that ended on geometry.
    pub fn draw_flights(
        &mut self,
        paths: &[Vec<Pose>],
        flights: &[Flight],
        width: f32,
        colour: [u8; 3],
        collision: [u8; 3],
    ) {
        for (path, flight) in paths.iter().zip(flights) {
            self.draw_path(path, width, colour, flight.collided.then_some(collision));
        }
    }

    /// The picture as PNG bytes.
    pub fn png(&self) -> Vec<u8> {
        png_bytes(self.width as u32, self.height as u32, &self.rgb)
    }
}

/// An 8-bit RGB image (`rgb`: `width * height * 3` bytes, row by row) encoded as PNG.
/// Panics if `rgb` has another length.
pub fn png_bytes(width: u32, height: u32, rgb: &[u8]) -> Vec<u8> {
    assert_eq!(rgb.len(), width as usize * height as usize * 3, "RGB size");
    let mut bytes = Vec::new();
    let mut encoder = png::Encoder::new(&mut bytes, width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    // Writing into memory cannot fail but for sizes, which the assertion checks.
    let mut writer = encoder.write_header().expect("a PNG header in memory");
    writer
        .write_image_data(rgb)
        .expect("PNG data of the asserted size");
    writer.finish().expect("a PNG in memory");
    bytes
}

#[cfg(test)]
mod tests {
    use super::*;

    fn colour_at(view: &TopView, x: f32, y: f32) -> [u8; 3] {
        let (px, py) = view.pixel(x, y);
        let at = 3 * (py as usize * view.width + px as usize);
        [view.rgb[at], view.rgb[at + 1], view.rgb[at + 2]]
    }

    #[test]
    fn a_path_is_drawn_where_it_flew_and_a_collision_is_marked() {
        let map = DroneMap::named("long").unwrap();
        let mut view = TopView::of(&map, 1.5);
        assert_eq!(view.width(), (map.size[0] * 20.0).round() as usize);
        let spawn = map.spawns[0];
        assert_eq!(colour_at(&view, spawn.x, spawn.y), [235, 235, 230]);
        let ahead = Pose {
            x: spawn.x + 2.0 * spawn.yaw.cos(),
            y: spawn.y + 2.0 * spawn.yaw.sin(),
            ..spawn
        };
        let halfway = (spawn.x + spawn.yaw.cos(), spawn.y + spawn.yaw.sin());
        view.draw_path(&[spawn, ahead], 3.0, FAULTY, Some(COLLISION));
        assert_eq!(colour_at(&view, halfway.0, halfway.1), FAULTY);
        assert_eq!(colour_at(&view, ahead.x, ahead.y), COLLISION);
        let png = view.png();
        assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"));
        let decoder = png::Decoder::new(std::io::Cursor::new(png));
        let info = decoder.read_info().unwrap().info().clone();
        assert_eq!(
            (info.width as usize, info.height as usize),
            (view.width(), view.height())
        );
    }
}
