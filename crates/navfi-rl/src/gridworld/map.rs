//! Grid maps as text: one row per line, `S` source, `G` goal, `H` hell, `F` or `.` free.
//!
//! These are the FrozenLake letters, so a FrozenLake map is a valid map. Lines starting with
//! `#` are comments and blank lines are skipped, so a map file can say what it is. Rows must
//! all have the same length; there must be exactly one source and one goal, and a path from
//! the source to the goal that avoids hell.

use crate::error::{Error, Result};
use serde::Serialize;
use std::collections::VecDeque;

/// What a cell is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Cell {
    /// Where every episode starts (a free cell otherwise).
    Source,
    /// Entering it ends the episode with reward +1.
    Goal,
    /// Entering it ends the episode with reward -1.
    Hell,
    /// Entering it gives reward 0.
    Free,
}

impl Cell {
    /// The map letter.
    pub const fn letter(&self) -> char {
        match self {
            Self::Source => 'S',
            Self::Goal => 'G',
            Self::Hell => 'H',
            Self::Free => 'F',
        }
    }
}

/// A rectangular grid of cells with one source and one goal reachable from it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GridMap {
    name: String,
    rows: usize,
    cols: usize,
    cells: Vec<Cell>,
    source: usize,
    goal: usize,
}

impl GridMap {
    /// Parses a map; `origin` (a file name) is what errors name, with line and column. A
    /// map of more than [`crate::limits::MAX_CELLS`] cells is refused at the row that
    /// passes the limit, before the rest is read.
    pub fn parse(text: &str, origin: &str) -> Result<Self> {
        let bad = |line: usize, column: usize, reason: String| Error::BadMap {
            origin: origin.to_string(),
            line,
            column,
            reason,
        };
        let mut cells = Vec::new();
        let mut cols = 0;
        let mut rows = 0;
        let mut source: Option<(usize, usize, usize)> = None;
        let mut goal: Option<(usize, usize, usize)> = None;
        for (line_index, line) in text.lines().enumerate() {
            let line_number = line_index + 1;
            let row_text = line.trim_end();
            if row_text.trim().is_empty() || row_text.trim_start().starts_with('#') {
                continue;
            }
            let letters: Vec<char> = row_text.chars().collect();
            if cells.len() + letters.len() > crate::limits::MAX_CELLS {
                return Err(bad(
                    line_number,
                    1,
                    format!(
                        "the map passes {} cells here, the most a map may have (navfi_rl::limits::MAX_CELLS, 1024 x 1024)",
                        crate::limits::MAX_CELLS
                    ),
                ));
            }
            if rows == 0 {
                cols = letters.len();
            } else if letters.len() != cols {
                return Err(bad(
                    line_number,
                    letters.len().min(cols) + 1,
                    format!(
                        "row has {} cells, the rows above have {cols}",
                        letters.len()
                    ),
                ));
            }
            for (column_index, &letter) in letters.iter().enumerate() {
                let column = column_index + 1;
                let index = rows * cols + column_index;
                let cell = match letter {
                    'S' | 's' => Cell::Source,
                    'G' | 'g' => Cell::Goal,
                    'H' | 'h' => Cell::Hell,
                    'F' | 'f' | '.' => Cell::Free,
                    other => {
                        return Err(bad(
                            line_number,
                            column,
                            format!("unknown cell `{other}` (expected S, G, H, F or .)"),
                        ));
                    }
                };
                let slot = match cell {
                    Cell::Source => Some((&mut source, "source")),
                    Cell::Goal => Some((&mut goal, "goal")),
                    _ => None,
                };
                if let Some((slot, what)) = slot {
                    if let Some((_, first_line, first_column)) = *slot {
                        return Err(bad(
                            line_number,
                            column,
                            format!("a second {what}; the first is at {first_line}:{first_column}"),
                        ));
                    }
                    *slot = Some((index, line_number, column));
                }
                cells.push(cell);
            }
            rows += 1;
        }
        if rows == 0 {
            return Err(bad(0, 0, "the map has no rows".into()));
        }
        let (source, _, _) = source.ok_or_else(|| bad(0, 0, "no source cell (S)".into()))?;
        let (goal, goal_line, goal_column) =
            goal.ok_or_else(|| bad(0, 0, "no goal cell (G)".into()))?;
        let map = Self {
            name: origin.to_string(),
            rows,
            cols,
            cells,
            source,
            goal,
        };
        if map.shortest_path_length().is_none() {
            return Err(bad(
                goal_line,
                goal_column,
                "the goal cannot be reached from the source without entering hell".into(),
            ));
        }
        Ok(map)
    }

    /// The name errors and reports use (the origin given to [`parse`](Self::parse)).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Number of cells, `rows * cols`: the number of states.
    pub fn len(&self) -> usize {
        self.cells.len()
    }

    /// Always false: a map has a source and a goal.
    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }

    /// The cell at state `index` (`row * cols + col`).
    pub fn cell(&self, index: usize) -> Cell {
        self.cells[index]
    }

    /// The source's state index.
    pub fn source(&self) -> usize {
        self.source
    }

    /// The goal's state index.
    pub fn goal(&self) -> usize {
        self.goal
    }

    /// `(row, col)` of state `index`.
    pub fn position(&self, index: usize) -> (usize, usize) {
        (index / self.cols, index % self.cols)
    }

    /// Number of hell cells.
    pub fn hell_count(&self) -> usize {
        self.cells.iter().filter(|&&c| c == Cell::Hell).count()
    }

    /// The fewest moves from the source to the goal without entering hell, or `None` when
    /// there is no such path.
    pub fn shortest_path_length(&self) -> Option<usize> {
        let mut distance = vec![usize::MAX; self.cells.len()];
        let mut queue = VecDeque::from([self.source]);
        distance[self.source] = 0;
        while let Some(state) = queue.pop_front() {
            if state == self.goal {
                return Some(distance[state]);
            }
            let (row, col) = self.position(state);
            let neighbours = [
                (row > 0).then(|| state - self.cols),
                (row + 1 < self.rows).then(|| state + self.cols),
                (col > 0).then(|| state - 1),
                (col + 1 < self.cols).then(|| state + 1),
            ];
            for next in neighbours.into_iter().flatten() {
                if self.cells[next] != Cell::Hell && distance[next] == usize::MAX {
                    distance[next] = distance[state] + 1;
                    queue.push_back(next);
                }
            }
        }
        None
    }

    /// The map as text, one row per line, in the canonical letters.
    pub fn to_text(&self) -> String {
        let mut text = String::with_capacity(self.cells.len() + self.rows);
        for row in self.cells.chunks(self.cols) {
            text.extend(row.iter().map(Cell::letter));
            text.push('\n');
        }
        text
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn error(text: &str) -> (usize, usize, String) {
        match GridMap::parse(text, "m.txt") {
            Err(Error::BadMap {
                line,
                column,
                reason,
                ..
            }) => (line, column, reason),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn frozen_lake_parses() {
        let map = GridMap::parse("SFFF\nFHFH\nFFFH\nHFFG\n", "4x4").unwrap();
        assert_eq!((map.rows(), map.cols()), (4, 4));
        assert_eq!(map.source(), 0);
        assert_eq!(map.goal(), 15);
        assert_eq!(map.hell_count(), 4);
        assert_eq!(map.shortest_path_length(), Some(6));
        assert_eq!(map.to_text(), "SFFF\nFHFH\nFFFH\nHFFG\n");
    }

    #[test]
    fn comments_blank_lines_and_dots_are_fine() {
        let map = GridMap::parse("# a map\n\nS..\n.H.\n..G\n", "m").unwrap();
        assert_eq!(map.len(), 9);
        assert_eq!(map.cell(4), Cell::Hell);
        assert_eq!(map.position(5), (1, 2));
    }

    #[test]
    fn bad_maps_name_line_and_column() {
        assert_eq!(error("S.\n.G.\n").0, 2);
        let (line, column, reason) = error("S.\n.X\n..G\n");
        assert_eq!((line, column), (2, 2));
        assert!(reason.contains("`X`"), "{reason}");
        let (line, column, reason) = error("S.\n.S\n.G\n");
        assert_eq!((line, column), (2, 2));
        assert!(reason.contains("second source"), "{reason}");
        assert!(reason.contains("1:1"), "{reason}");
        assert!(error("..\n.G\n").2.contains("no source"));
        assert!(error("S.\n..\n").2.contains("no goal"));
        let (line, column, reason) = error("SH.\nH..\n..G\n");
        assert_eq!((line, column), (3, 3));
        assert!(reason.contains("cannot be reached"), "{reason}");
        assert!(error("# only a comment\n").2.contains("no rows"));
    }

    #[test]
    fn a_map_past_the_cell_limit_is_refused_at_the_row_that_passes_it() {
        let wide = format!("S{}G\n", ".".repeat(crate::limits::MAX_CELLS));
        let message = GridMap::parse(&wide, "wide.txt").unwrap_err().to_string();
        assert!(
            message.contains("wide.txt:1:1") && message.contains("MAX_CELLS"),
            "{message}"
        );
        let tall = "S\n".to_string() + &".\n".repeat(crate::limits::MAX_CELLS) + "G\n";
        let message = GridMap::parse(&tall, "tall.txt").unwrap_err().to_string();
        let passing_row = crate::limits::MAX_CELLS + 1;
        assert!(
            message.contains(&format!("tall.txt:{passing_row}:1")) && message.contains("MAX_CELLS"),
            "{message}"
        );
    }

    #[test]
    fn error_messages_carry_file_line_and_column() {
        let message = GridMap::parse("S.\n.X\n..G\n", "maps/bad.txt")
            .unwrap_err()
            .to_string();
        assert!(message.starts_with("maps/bad.txt:2:2: "), "{message}");
    }
}
