//! Hildreth's method for the safety filter's quadratic programme.
//!
//! Solves `min ½ Σ_k ‖x_k − x̂_k‖²` subject to pairwise half-planes
//! `a_i·x_i + a_j·x_j ≤ b` (each row couples two 2-D variables), by coordinate ascent on the
//! dual (Hildreth 1957): constraint by constraint, the multipliers are re-optimised with the
//! others fixed and `x = x̂ − Σ λ a` is kept up to date; the iterates converge to the QP's
//! solution whenever it is feasible. No matrix is formed: a sweep costs O(rows).
//!
//! Consecutive rows on the same pair of variables (the filter's two barriers of one robot
//! pair) form a block whose multipliers are re-optimised *jointly*, by an exact projection
//! onto the intersection of the two half-spaces. Those two rows are often nearly parallel
//! (robots on one line), where one-row-at-a-time updates zig-zag for thousands of sweeps.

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

    fn coefficients(&self) -> [f64; 4] {
        [self.a_i[0], self.a_i[1], self.a_j[0], self.a_j[1]]
    }
}

/// Outcome of [`solve`].
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// One dual multiplier `λ ≥ 0` per input row (0 for rows that are not active).
    pub multipliers: Vec<f64>,
    /// Full sweeps (over every row) performed.
    pub sweeps: usize,
    /// Whether the last full sweep moved `x` by no more than the tolerance.
    pub converged: bool,
    /// Largest remaining violation `(a·x − b)/‖a‖` over the rows, in the units of `x`
    /// (0 when every row holds).
    pub max_violation: f64,
}

fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

fn dot4(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]
}

/// A block of one or two rows on the same variable pair.
#[derive(Debug, Clone, Copy)]
struct Block {
    i: usize,
    j: usize,
    /// Indices into the row slice; `second` is `None` for a one-row block.
    first: usize,
    second: Option<usize>,
}

/// Multipliers `μ ≥ 0` projecting `z` onto `{a1·y ≤ b1, a2·y ≤ b2}`: `y = z − μ1 a1 − μ2 a2`.
/// `r` are the residuals `a·z − b`, `n` the squared norms, `g` the cross product `a1·a2`.
/// The KKT conditions single out the projection; the cases are tried in turn.
fn project_two(r: [f64; 2], n: [f64; 2], g: f64) -> [f64; 2] {
    // Slack for "satisfied" that absorbs rounding, relative to the residuals' scale.
    let slack = 1e-12 * (r[0].abs() + r[1].abs());
    if r[0] <= 0.0 && r[1] <= 0.0 {
        return [0.0, 0.0];
    }
    if r[0] > 0.0 {
        let m = r[0] / n[0];
        if r[1] - m * g <= slack {
            return [m, 0.0];
        }
    }
    if r[1] > 0.0 {
        let m = r[1] / n[1];
        if r[0] - m * g <= slack {
            return [0.0, m];
        }
    }
    let det = n[0] * n[1] - g * g;
    if det > 1e-12 * n[0] * n[1] {
        let m0 = (r[0] * n[1] - r[1] * g) / det;
        let m1 = (r[1] * n[0] - r[0] * g) / det;
        if m0 >= 0.0 && m1 >= 0.0 {
            return [m0, m1];
        }
    }
    // Numerically parallel rows: the more violated one alone (the other is then within
    // rounding of its boundary).
    if r[0] / n[0].sqrt() >= r[1] / n[1].sqrt() {
        [r[0].max(0.0) / n[0], 0.0]
    } else {
        [0.0, r[1].max(0.0) / n[1]]
    }
}

/// Re-optimises the block's multipliers with all others fixed; returns how far `x` moved.
fn update(
    x: &mut [[f64; 2]],
    rows: &[PairRow],
    norms: &[f64],
    lambda: &mut [f64],
    b: &Block,
) -> f64 {
    let (i, j) = (b.i, b.j);
    let a1 = rows[b.first].coefficients();
    // z: x with this block's current contribution added back.
    let mut z = [x[i][0], x[i][1], x[j][0], x[j][1]];
    let l1 = lambda[b.first];
    for (zk, ak) in z.iter_mut().zip(&a1) {
        *zk += l1 * ak;
    }
    let r1 = dot4(&a1, &z) - rows[b.first].b;
    let (mu, a2) = match b.second {
        None => ([r1.max(0.0) / norms[b.first], 0.0], [0.0; 4]),
        Some(k) => {
            let a2 = rows[k].coefficients();
            let l2 = lambda[k];
            for (zk, ak) in z.iter_mut().zip(&a2) {
                *zk += l2 * ak;
            }
            let r1 = dot4(&a1, &z) - rows[b.first].b;
            let r2 = dot4(&a2, &z) - rows[k].b;
            (
                project_two([r1, r2], [norms[b.first], norms[k]], dot4(&a1, &a2)),
                a2,
            )
        }
    };
    lambda[b.first] = mu[0];
    if let Some(k) = b.second {
        lambda[k] = mu[1];
    }
    let y = [
        z[0] - mu[0] * a1[0] - mu[1] * a2[0],
        z[1] - mu[0] * a1[1] - mu[1] * a2[1],
        z[2] - mu[0] * a1[2] - mu[1] * a2[2],
        z[3] - mu[0] * a1[3] - mu[1] * a2[3],
    ];
    let moved = (y[0] - x[i][0])
        .abs()
        .max((y[1] - x[i][1]).abs())
        .max((y[2] - x[j][0]).abs())
        .max((y[3] - x[j][1]).abs());
    x[i] = [y[0], y[1]];
    x[j] = [y[2], y[3]];
    moved
}

/// One Gauss–Seidel pass over `blocks`; returns the largest move of `x`.
fn sweep(
    x: &mut [[f64; 2]],
    rows: &[PairRow],
    norms: &[f64],
    lambda: &mut [f64],
    blocks: &[Block],
) -> f64 {
    blocks
        .iter()
        .map(|b| update(x, rows, norms, lambda, b))
        .fold(0.0, f64::max)
}

/// Projects `x` (initially the desired `x̂`, overwritten with the solution) onto the rows'
/// intersection by Hildreth's method, stopping when a full sweep moves no component of `x`
/// by more than `tolerance` (units of `x`). After each full sweep, sweeps over the active
/// blocks alone (a multiplier > 0) settle them cheaply before the next full sweep checks
/// the rest. All sweeps share a budget of `max_sweeps` full sweeps' worth of block updates;
/// when it runs out the result is returned unconverged (see [`Solution::max_violation`]).
///
/// Rows with a zero coefficient vector, a non-finite entry or an index outside `x` are
/// skipped (multiplier 0).
pub fn solve(x: &mut [[f64; 2]], rows: &[PairRow], max_sweeps: usize, tolerance: f64) -> Solution {
    let n = x.len();
    let usable = |r: &PairRow| {
        let ns = r.norm_squared();
        r.i < n && r.j < n && r.i != r.j && ns > 0.0 && ns.is_finite() && r.b.is_finite()
    };
    let norms: Vec<f64> = rows
        .iter()
        .map(|r| if usable(r) { r.norm_squared() } else { 0.0 })
        .collect();
    let mut blocks: Vec<Block> = Vec::with_capacity(rows.len());
    for (k, r) in rows.iter().enumerate() {
        if norms[k] == 0.0 {
            continue;
        }
        match blocks.last_mut() {
            Some(b) if b.second.is_none() && (b.i, b.j) == (r.i, r.j) && b.first + 1 == k => {
                b.second = Some(k);
            }
            _ => blocks.push(Block {
                i: r.i,
                j: r.j,
                first: k,
                second: None,
            }),
        }
    }
    let mut multipliers = vec![0.0; rows.len()];
    let mut sweeps = 0;
    let mut converged = blocks.is_empty();
    let mut active: Vec<Block> = Vec::new();
    // Work budget in block updates: `max_sweeps` full sweeps' worth, shared by full and
    // active-only sweeps, so the worst case per tick is bounded whatever the jam.
    let budget = max_sweeps.saturating_mul(blocks.len());
    let mut spent = 0usize;
    while !converged && spent < budget {
        // A full sweep finds every block that is violated or active ...
        sweeps += 1;
        spent += blocks.len();
        converged = sweep(x, rows, &norms, &mut multipliers, &blocks) <= tolerance;
        if converged {
            break;
        }
        // ... then sweeps over the (few) active blocks alone settle their multipliers.
        active.clear();
        active.extend(blocks.iter().copied().filter(|b| {
            multipliers[b.first] > 0.0 || b.second.is_some_and(|k| multipliers[k] > 0.0)
        }));
        while spent + active.len() <= budget {
            spent += active.len();
            if sweep(x, rows, &norms, &mut multipliers, &active) <= tolerance {
                break;
            }
        }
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
