//! A set of grid cells stored as a bitset over the grid's row-major indices.

use crate::map::{Cell, Grid};

/// A set of cells of one grid size, one bit per cell.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CellSet {
    width: u32,
    height: u32,
    words: Vec<u64>,
    len: usize,
}

impl CellSet {
    /// An empty set sized for `grid`.
    pub fn for_grid(grid: &Grid) -> Self {
        Self::with_size(grid.width(), grid.height())
    }

    /// An empty set for a `width` × `height` grid.
    pub fn with_size(width: u32, height: u32) -> Self {
        let cells = width as usize * height as usize;
        Self {
            width,
            height,
            words: vec![0; cells.div_ceil(64)],
            len: 0,
        }
    }

    /// Width of the grid the set is sized for.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height of the grid the set is sized for.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Whether the set is sized for `grid`.
    pub fn fits(&self, grid: &Grid) -> bool {
        self.width == grid.width() && self.height == grid.height()
    }

    fn index(&self, cell: Cell) -> Option<usize> {
        (cell.x < self.width && cell.y < self.height)
            .then(|| cell.y as usize * self.width as usize + cell.x as usize)
    }

    /// Adds a cell; returns whether it was newly added (cells outside are ignored: `false`).
    pub fn insert(&mut self, cell: Cell) -> bool {
        let Some(i) = self.index(cell) else {
            return false;
        };
        let (w, b) = (i / 64, 1u64 << (i % 64));
        let fresh = self.words[w] & b == 0;
        self.words[w] |= b;
        self.len += fresh as usize;
        fresh
    }

    /// Removes a cell; returns whether it was present.
    pub fn remove(&mut self, cell: Cell) -> bool {
        let Some(i) = self.index(cell) else {
            return false;
        };
        let (w, b) = (i / 64, 1u64 << (i % 64));
        let present = self.words[w] & b != 0;
        self.words[w] &= !b;
        self.len -= present as usize;
        present
    }

    /// Whether the set holds `cell`.
    pub fn contains(&self, cell: Cell) -> bool {
        self.index(cell).is_some_and(|i| self.contains_index(i))
    }

    /// Whether the set holds the cell with row-major index `i` (false outside).
    #[inline]
    pub fn contains_index(&self, i: usize) -> bool {
        self.words
            .get(i / 64)
            .is_some_and(|w| w & (1u64 << (i % 64)) != 0)
    }

    /// Number of cells in the set.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the set is empty.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Removes every cell.
    pub fn clear(&mut self) {
        self.words.fill(0);
        self.len = 0;
    }

    /// The cells in row-major order.
    pub fn iter(&self) -> impl Iterator<Item = Cell> + '_ {
        let w = self.width.max(1) as usize;
        (0..self.width as usize * self.height as usize)
            .filter(|&i| self.contains_index(i))
            .map(move |i| Cell::new((i % w) as u32, (i / w) as u32))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn insert_remove_contains() {
        let mut s = CellSet::with_size(10, 7);
        assert!(s.insert(Cell::new(9, 6)));
        assert!(!s.insert(Cell::new(9, 6)));
        assert!(!s.insert(Cell::new(10, 0)));
        assert!(s.insert(Cell::new(0, 0)));
        assert_eq!(s.len(), 2);
        assert!(s.contains(Cell::new(9, 6)) && !s.contains(Cell::new(8, 6)));
        assert_eq!(
            s.iter().collect::<Vec<_>>(),
            vec![Cell::new(0, 0), Cell::new(9, 6)]
        );
        assert!(s.remove(Cell::new(0, 0)) && !s.remove(Cell::new(0, 0)));
        assert_eq!(s.len(), 1);
        s.clear();
        assert!(s.is_empty() && !s.contains(Cell::new(9, 6)));
    }
}
