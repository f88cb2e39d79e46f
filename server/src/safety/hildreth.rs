//! Hildreth's method for the safety filter's quadratic programme.
//!
//! Solves `min ½ Σ_k ‖x_k − x̂_k‖²` subject to pairwise half-planes
//! `a_i·x_i + a_j·x_j ≤ b` (each row couples two 2-D variables), by coordinate ascent on the
//! dual: row by row, `λ ← max(0, λ + (a·x − b)/‖a‖²)` and `x ← x̂ − Σ λ a`. Each row update
//! is the exact projection of the current point onto that row's half-plane, corrected for
//! its previous multiplier, so the iterates converge to the QP's solution whenever it is
//! feasible (Hildreth 1957). No matrix is formed: a sweep costs O(rows).

/// One constraint `a_i·x_i + a_j·x_j ≤ b` between variables `i` and `j`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairRow {
    /// First variable's index.
    pub i: usize,
    /// Second variable's index.
    pub j: usize,
    /// Coefficients on `x_i`.
    pub a_i: [f64; 2],
    /// Coefficients on `x_j`.
    pub a_j: [f64; 2],
    /// Right-hand side.
    pub b: f64,
}

impl PairRow {
    /// `‖a‖²` over both variables.
    pub fn norm_squared(&self) -> f64 {
        dot(self.a_i, self.a_i) + dot(self.a_j, self.a_j)
    }

    /// `a·x − b` (positive when violated).
    pub fn residual(&self, x: &[[f64; 2]]) -> f64 {
        match (x.get(self.i), x.get(self.j)) {
            (Some(&xi), Some(&xj)) => dot(self.a_i, xi) + dot(self.a_j, xj) - self.b,
            _ => 0.0,
        }
    }
}

/// Outcome of [`solve`].
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// One dual multiplier `λ ≥ 0` per input row (0 for rows that are not active).
    pub multipliers: Vec<f64>,
    /// Sweeps performed.
    pub sweeps: usize,
    /// Whether the last sweep's largest correction fell below the tolerance.
    pub converged: bool,
    /// Largest remaining violation `(a·x − b)/‖a‖` over the rows, in the units of `x`
    /// (0 when every row holds).
    pub max_violation: f64,
}

fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

/// Projects `x` (initially the desired `x̂`, overwritten with the solution) onto the rows'
/// intersection by Hildreth's method, for at most `max_sweeps` sweeps, stopping when no
/// row moves `x` by more than `tolerance` (units of `x`) in a sweep.
///
/// Rows with a zero coefficient vector or an index outside `x` are skipped (multiplier 0).
pub fn solve(x: &mut [[f64; 2]], rows: &[PairRow], max_sweeps: usize, tolerance: f64) -> Solution {
    let n = x.len();
    let norms: Vec<f64> = rows
        .iter()
        .map(|r| {
            let ns = r.norm_squared();
            if r.i < n && r.j < n && r.i != r.j && ns > 0.0 && ns.is_finite() && r.b.is_finite() {
                ns
            } else {
                0.0
            }
        })
        .collect();
    let mut multipliers = vec![0.0; rows.len()];
    let mut sweeps = 0;
    let mut converged = rows.is_empty();
    while !converged && sweeps < max_sweeps {
        sweeps += 1;
        let mut largest = 0.0_f64;
        for (k, row) in rows.iter().enumerate() {
            let ns = norms[k];
            if ns == 0.0 {
                continue;
            }
            let lambda = multipliers[k];
            let next = (lambda + row.residual(x) / ns).max(0.0);
            let delta = next - lambda;
            if delta != 0.0 {
                multipliers[k] = next;
                x[row.i][0] -= delta * row.a_i[0];
                x[row.i][1] -= delta * row.a_i[1];
                x[row.j][0] -= delta * row.a_j[0];
                x[row.j][1] -= delta * row.a_j[1];
                largest = largest.max(delta.abs() * ns.sqrt());
            }
        }
        converged = largest <= tolerance;
    }
    let max_violation = rows
        .iter()
        .zip(&norms)
        .filter(|(_, ns)| **ns > 0.0)
        .map(|(r, ns)| r.residual(x) / ns.sqrt())
        .fold(0.0_f64, f64::max);
    Solution {
        multipliers,
        sweeps,
        converged,
        max_violation,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn single_violated_row_gives_the_euclidean_projection() {
        // x_0 + x_1 (first components) ≤ 1 from (1, 1): projection is (0.5, 0.5).
        let mut x = [[1.0, 3.0], [1.0, -2.0]];
        let rows = [PairRow {
            i: 0,
            j: 1,
            a_i: [1.0, 0.0],
            a_j: [1.0, 0.0],
            b: 1.0,
        }];
        let s = solve(&mut x, &rows, 50, 1e-12);
        assert!(s.converged);
        assert!((x[0][0] - 0.5).abs() < 1e-12 && (x[1][0] - 0.5).abs() < 1e-12);
        assert_eq!((x[0][1], x[1][1]), (3.0, -2.0));
        assert!((s.multipliers[0] - 0.5).abs() < 1e-12);
        assert!(s.max_violation <= 1e-12);
    }

    #[test]
    fn satisfied_rows_leave_x_untouched_exactly() {
        let mut x = [[0.1, 0.2], [0.3, 0.4]];
        let rows = [PairRow {
            i: 0,
            j: 1,
            a_i: [1.0, 1.0],
            a_j: [-1.0, 0.0],
            b: 5.0,
        }];
        let s = solve(&mut x, &rows, 50, 1e-12);
        assert_eq!(x, [[0.1, 0.2], [0.3, 0.4]]);
        assert_eq!(s.multipliers, vec![0.0]);
        assert_eq!(s.sweeps, 1);
    }

    #[test]
    fn two_coupled_rows_reach_the_kkt_point() {
        // min ½‖x − (2, 1)‖² s.t. x0 ≤ 0 and x0 + x1 ≤ 0 (variable 1 is a bystander).
        // KKT: x = (0, 0), (x − x̂) + λ1 (1, 0) + λ2 (1, 1) = 0 → λ = (1, 1), both active.
        let mut x = [[2.0, 1.0], [0.0, 0.0]];
        let rows = [
            PairRow {
                i: 0,
                j: 1,
                a_i: [1.0, 0.0],
                a_j: [0.0, 0.0],
                b: 0.0,
            },
            PairRow {
                i: 0,
                j: 1,
                a_i: [1.0, 1.0],
                a_j: [0.0, 0.0],
                b: 0.0,
            },
        ];
        let s = solve(&mut x, &rows, 500, 1e-12);
        assert!(s.converged, "{s:?}");
        assert!(x[0][0].abs() < 1e-9 && x[0][1].abs() < 1e-9, "{x:?}");
        assert!((s.multipliers[0] - 1.0).abs() < 1e-9 && (s.multipliers[1] - 1.0).abs() < 1e-9);
    }

    #[test]
    fn degenerate_rows_are_skipped_without_nan() {
        let mut x = [[1.0, 1.0], [2.0, 2.0]];
        let rows = [
            PairRow {
                i: 0,
                j: 1,
                a_i: [0.0, 0.0],
                a_j: [0.0, 0.0],
                b: -1.0,
            },
            PairRow {
                i: 0,
                j: 7,
                a_i: [1.0, 0.0],
                a_j: [1.0, 0.0],
                b: -1.0,
            },
        ];
        let s = solve(&mut x, &rows, 10, 1e-12);
        assert_eq!(x, [[1.0, 1.0], [2.0, 2.0]]);
        assert_eq!(s.multipliers, vec![0.0, 0.0]);
        assert!(s.max_violation.is_finite());
    }
}
