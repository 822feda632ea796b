//! A dense |S| × |T| cost matrix between two index sets (no mesh types):
//! what the spectral start (d⁰) and the E-step produce and the assignment
//! consumes. It sits below all three.

/// A dense cost matrix, row-major: `data[i * cols + j]` is the cost of
/// pairing row `i` (a source base) with column `j` (a target base).
#[derive(Debug, Clone, PartialEq)]
pub struct CostMatrix {
    /// Number of rows (|S|).
    pub rows: usize,
    /// Number of columns (|T|).
    pub cols: usize,
    /// rows × cols entries, row-major.
    pub data: Vec<f64>,
}

impl CostMatrix {
    /// Build from a function of (row, column).
    pub fn from_fn(rows: usize, cols: usize, mut f: impl FnMut(usize, usize) -> f64) -> Self {
        let mut data = Vec::with_capacity(rows * cols);
        for i in 0..rows {
            for j in 0..cols {
                data.push(f(i, j));
            }
        }
        CostMatrix { rows, cols, data }
    }

    /// Entry (i, j).
    #[inline]
    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.data[i * self.cols + j]
    }

    /// Row `i`.
    #[inline]
    pub fn row(&self, i: usize) -> &[f64] {
        &self.data[i * self.cols..(i + 1) * self.cols]
    }

    /// The cheapest column of row `i` (ties: lowest index).
    pub fn argmin_in_row(&self, i: usize) -> usize {
        let r = self.row(i);
        let mut best = 0;
        for (j, &c) in r.iter().enumerate() {
            if c < r[best] {
                best = j;
            }
        }
        best
    }
}
