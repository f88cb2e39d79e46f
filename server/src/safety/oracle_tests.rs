//! Oracle tests for the safety filter's quadratic programme.
//!
//! The filter solves its least-change QP with Hildreth's method under a bounded work budget
//! ([`hildreth`]). Here the same QP is built independently from its definition in
//! [`filter`](super::filter) — variables are the projected points' velocities `ṗ_k`, the objective is
//! `Σ ‖ṗ_k − ṗ̂_k‖²`, and every pair within the sensing radius contributes its point row
//! and its centre row — and solved by Clarabel, a general interior-point conic solver:
//! `min ½ xᵀ P x + qᵀ x` with `P = 2I`, `q = −2ṗ̂`, `A x + s = b`, `s ≥ 0`. On random scenes
//! (seeded, from two robots far apart to fifty in a crowd) the filter's output must be
//! feasible, and whenever Hildreth reports convergence its solution and objective must
//! agree with Clarabel's.

use super::SafetyConfig;
use super::filter::SafetyFilter;
use super::hildreth::{self, PairRow};
use super::projection::{point_velocity_from_unicycle, projected_point};
use crate::pose::Pose;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Where the robots of a random scene stand.
#[derive(Debug, Clone, Copy)]
enum Layout {
    /// Uniformly in a square of this side (metres), centres at least a robot diameter
    /// (0.15 m) apart: robots touch at most.
    Scattered(f64),
    /// Uniformly in a square of this side, overlapping allowed (pose noise, a bad frame).
    Overlapping(f64),
    /// On a square lattice of this spacing (metres), each jittered by up to ±3 cm.
    Lattice(f64),
}

/// Robots' poses and commanded `(v, ω)`.
struct Scene {
    poses: Vec<(u32, Pose)>,
    commands: Vec<(f64, f64)>,
}

/// A random scene: headings uniform, commands `v ∈ [−0.3, 0.3]` m/s, `ω ∈ [−2, 2]` rad/s,
/// one robot in ten held at `(0, 0)` (the filter then drops its side of every row).
fn random_scene(rng: &mut ChaCha8Rng, robots: usize, layout: Layout) -> Scene {
    let columns = (robots as f64).sqrt().ceil() as usize;
    let diameter = SafetyConfig::default().robot_diameter_m;
    let mut poses: Vec<(u32, Pose)> = Vec::with_capacity(robots);
    for k in 0..robots {
        let (x, y) = match layout {
            Layout::Scattered(side) | Layout::Overlapping(side) => loop {
                let (x, y) = (rng.random_range(0.0..side), rng.random_range(0.0..side));
                let clear = poses
                    .iter()
                    .all(|(_, p)| (p.x - x).hypot(p.y - y) >= diameter);
                if clear || matches!(layout, Layout::Overlapping(_)) {
                    break (x, y);
                }
            },
            Layout::Lattice(spacing) => (
                (k % columns) as f64 * spacing + rng.random_range(-0.03..0.03),
                (k / columns) as f64 * spacing + rng.random_range(-0.03..0.03),
            ),
        };
        let theta = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        poses.push((k as u32, Pose::new(x, y, theta)));
    }
    let commands = (0..robots)
        .map(|_| {
            if rng.random_bool(0.1) {
                (0.0, 0.0)
            } else {
                (rng.random_range(-0.3..0.3), rng.random_range(-2.0..2.0))
            }
        })
        .collect();
    Scene { poses, commands }
}

/// The filter's QP, written out from its definition: desired point velocities and rows
/// `a_i·ṗ_i + a_j·ṗ_j ≤ b` (for every pair within the sensing radius: the projected points'
/// barrier, then the centres'), plus the number of pairs.
struct Programme {
    desired: Vec<[f64; 2]>,
    rows: Vec<PairRow>,
    pairs: usize,
}

fn programme(cfg: &SafetyConfig, scene: &Scene) -> Programme {
    let l = cfg.projection_distance_m;
    let ds2 = cfg.safety_distance_m.powi(2);
    let rate = |h: f64| cfg.gamma * cfg.barrier_rate.alpha(h.max(0.0));
    let desired: Vec<[f64; 2]> = scene
        .poses
        .iter()
        .zip(&scene.commands)
        .map(|((_, p), &(v, w))| point_velocity_from_unicycle(p.theta, l, v, w))
        .collect();
    let held: Vec<bool> = scene.commands.iter().map(|c| *c == (0.0, 0.0)).collect();
    let mut rows = Vec::new();
    let mut pairs = 0;
    let n = scene.poses.len();
    for i in 0..n {
        for j in i + 1..n {
            let (pi, pj) = (&scene.poses[i].1, &scene.poses[j].1);
            let centre = [pi.x - pj.x, pi.y - pj.y];
            if centre[0].hypot(centre[1]) >= cfg.sensing_radius_m {
                continue;
            }
            pairs += 1;
            let keep = |k: usize, a: [f64; 2]| if held[k] { [0.0; 2] } else { a };
            // ḣ = 2 d·(ṗ_i − ṗ_j) ≥ −γ α(max(h, 0)) for the projected points p = c + l u.
            let (qi, qj) = (projected_point(pi, l), projected_point(pj, l));
            let d = [qi.x - qj.x, qi.y - qj.y];
            rows.push(PairRow {
                i,
                j,
                a_i: keep(i, [-2.0 * d[0], -2.0 * d[1]]),
                a_j: keep(j, [2.0 * d[0], 2.0 * d[1]]),
                b: rate(d[0] * d[0] + d[1] * d[1] - ds2),
            });
            // ġ = 2 e·(u_i u_iᵀ ṗ_i − u_j u_jᵀ ṗ_j) ≥ −γ α(max(g, 0)) for the centres.
            let (ui, uj) = (
                [pi.theta.cos(), pi.theta.sin()],
                [pj.theta.cos(), pj.theta.sin()],
            );
            let ei = centre[0] * ui[0] + centre[1] * ui[1];
            let ej = centre[0] * uj[0] + centre[1] * uj[1];
            rows.push(PairRow {
                i,
                j,
                a_i: keep(i, [-2.0 * ei * ui[0], -2.0 * ei * ui[1]]),
                a_j: keep(j, [2.0 * ej * uj[0], 2.0 * ej * uj[1]]),
                b: rate(centre[0] * centre[0] + centre[1] * centre[1] - ds2),
            });
        }
    }
    Programme {
        desired,
        rows,
        pairs,
    }
}

/// `Σ ‖x_k − x̂_k‖²`.
fn objective(x: &[[f64; 2]], desired: &[[f64; 2]]) -> f64 {
    x.iter()
        .zip(desired)
        .map(|(a, b)| (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2))
        .sum()
}

/// Largest `(a·x − b)/‖a‖` over the rows with a non-zero `a` (0 when all hold), in m/s.
fn max_violation(rows: &[PairRow], x: &[[f64; 2]]) -> f64 {
    rows.iter()
        .filter(|r| r.norm_squared() > 0.0)
        .map(|r| r.residual(x) / r.norm_squared().sqrt())
        .fold(0.0, f64::max)
}

/// Largest component-wise difference, in m/s.
fn max_difference(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p[0] - q[0]).abs().max((p[1] - q[1]).abs()))
        .fold(0.0, f64::max)
}

/// Solves the programme with Clarabel: `x = (ṗ_0x, ṗ_0y, ṗ_1x, …)`, `P = 2I`, `q = −2ṗ̂`,
/// one row of `A` per constraint with a non-zero coefficient vector, all in the
/// nonnegative cone (`b − A x ≥ 0`). Tolerances are far below Hildreth's.
fn clarabel_solve(p: &Programme) -> Vec<[f64; 2]> {
    let n = 2 * p.desired.len();
    let q: Vec<f64> = p.desired.iter().flatten().map(|v| -2.0 * v).collect();
    let hessian = CscMatrix::new(n, n, (0..=n).collect(), (0..n).collect(), vec![2.0; n]);
    let (mut rows_idx, mut cols_idx, mut values, mut b) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for r in p.rows.iter().filter(|r| r.norm_squared() > 0.0) {
        let m = b.len();
        for (var, coefficients) in [(r.i, r.a_i), (r.j, r.a_j)] {
            for (axis, &value) in coefficients.iter().enumerate() {
                if value != 0.0 {
                    rows_idx.push(m);
                    cols_idx.push(2 * var + axis);
                    values.push(value);
                }
            }
        }
        b.push(r.b);
    }
    let a = CscMatrix::new_from_triplets(b.len(), n, rows_idx, cols_idx, values);
    let cones = [SupportedConeT::NonnegativeConeT(b.len())];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-10)
        .tol_gap_rel(1e-10)
        .tol_feas(1e-10)
        .max_iter(200)
        .build()
        .expect("valid Clarabel settings");
    let mut solver = DefaultSolver::new(&hessian, &q, &a, &b, &cones, settings)
        .expect("a well-formed Clarabel problem");
    solver.solve();
    assert_eq!(
        solver.solution.status,
        SolverStatus::Solved,
        "Clarabel failed"
    );
    solver
        .solution
        .x
        .chunks_exact(2)
        .map(|c| [c[0], c[1]])
        .collect()
}

/// What one comparison over many scenes measured.
#[derive(Debug, Default)]
struct Agreement {
    scenes: usize,
    /// Scenes where Hildreth reported convergence within its budget.
    converged: usize,
    /// Converged scenes where Hildreth's solution still violated a row by more than the
    /// tolerance (the filter then stopped robots: `uncertified_stops > 0`).
    converged_but_uncertified: usize,
    /// Over converged scenes: largest `|ṗ_Hildreth − ṗ_Clarabel|`, m/s.
    max_solution_gap_mps: f64,
    /// Over converged scenes: largest `|f_H − f_C|`, (m/s)².
    max_objective_gap: f64,
    /// Over converged scenes: largest violation of Hildreth's solution, in tolerances.
    max_hildreth_violation_tol: f64,
    /// Over all scenes: largest violation of the filter's output, m/s.
    max_filter_violation_mps: f64,
    /// Largest number of rows in a scene.
    max_rows: usize,
}

/// Bounds asserted by [`compare`] on converged scenes.
#[derive(Debug, Clone, Copy)]
struct Bounds {
    /// On `|ṗ_Hildreth − ṗ_Clarabel|`, component-wise, m/s.
    solution_mps: f64,
    /// On `|f_H − f_C|`, (m/s)².
    objective: f64,
    /// On Hildreth's largest row violation, in multiples of the stopping tolerance.
    violation_tol: f64,
}

/// Runs `scenes` random scenes per `(robots, layout)` through the filter (Hildreth, as the
/// control loop calls it), Hildreth alone on the programme built here, and Clarabel, and
/// asserts:
/// - the filter saw the same pairs as the programme, and its output is Hildreth's solution
///   unless it had to stop robots (so the programme is the filter's QP);
/// - the filter's output satisfies every row within the tolerance, converged or not;
/// - if Hildreth converged: its solution within `bounds` of Clarabel's, in the solution,
///   the objective `Σ ‖ṗ_k − ṗ̂_k‖²` and feasibility.
fn compare(
    cfg: SafetyConfig,
    cases: &[(usize, Layout, usize)],
    seed: u64,
    bounds: Bounds,
) -> Agreement {
    let filter = SafetyFilter::new(cfg).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut agreement = Agreement::default();
    for &(robots, layout, scenes) in cases {
        for s in 0..scenes {
            let scene = random_scene(&mut rng, robots, layout);
            let what = format!("{robots} robots, {layout:?}, scene {s}");
            let qp = programme(&cfg, &scene);
            agreement.scenes += 1;
            agreement.max_rows = agreement.max_rows.max(qp.rows.len());

            let mut commands = scene.commands.clone();
            let report = filter.apply(&scene.poses, &mut commands).unwrap();
            assert_eq!(report.pairs_considered, qp.pairs, "{what}");
            assert_eq!(report.coincident_pairs, 0, "{what}");
            let filtered: Vec<[f64; 2]> = scene
                .poses
                .iter()
                .zip(&commands)
                .map(|((_, p), &(v, w))| {
                    point_velocity_from_unicycle(p.theta, cfg.projection_distance_m, v, w)
                })
                .collect();
            let violation = max_violation(&qp.rows, &filtered);
            assert!(
                violation <= cfg.tolerance * (1.0 + 1e-6),
                "{what}: filter output violates a row by {violation} m/s"
            );
            agreement.max_filter_violation_mps = agreement.max_filter_violation_mps.max(violation);

            let mut hildreth_x = qp.desired.clone();
            let solution =
                hildreth::solve(&mut hildreth_x, &qp.rows, cfg.max_sweeps, cfg.tolerance);
            assert_eq!(solution.converged, report.converged, "{what}");
            if report.uncertified_stops == 0 {
                let same = max_difference(&hildreth_x, &filtered);
                assert!(same <= 1e-9, "{what}: filter and Hildreth differ by {same}");
            }
            if !solution.converged {
                continue;
            }
            agreement.converged += 1;
            if report.uncertified_stops > 0 {
                agreement.converged_but_uncertified += 1;
            }

            let oracle = clarabel_solve(&qp);
            assert!(
                max_violation(&qp.rows, &oracle) <= 1e-8,
                "{what}: Clarabel infeasible"
            );
            let gap = max_difference(&hildreth_x, &oracle);
            let (f_h, f_c) = (
                objective(&hildreth_x, &qp.desired),
                objective(&oracle, &qp.desired),
            );
            let hildreth_violation = max_violation(&qp.rows, &hildreth_x) / cfg.tolerance;
            assert!(
                gap <= bounds.solution_mps,
                "{what}: solutions differ by {gap} m/s (Hildreth {hildreth_x:?}, objective {f_h}, \
                 violation {hildreth_violation} tolerances; Clarabel {oracle:?}, objective {f_c}, \
                 violation {} m/s)",
                max_violation(&qp.rows, &oracle)
            );
            assert!(
                (f_h - f_c).abs() <= bounds.objective,
                "{what}: objectives {f_h} (Hildreth) vs {f_c} (Clarabel)"
            );
            assert!(
                hildreth_violation <= bounds.violation_tol,
                "{what}: Hildreth violates a row by {hildreth_violation} tolerances"
            );
            agreement.max_solution_gap_mps = agreement.max_solution_gap_mps.max(gap);
            agreement.max_objective_gap = agreement.max_objective_gap.max((f_h - f_c).abs());
            agreement.max_hildreth_violation_tol =
                agreement.max_hildreth_violation_tol.max(hildreth_violation);
        }
    }
    agreement
}

/// Formation-sized scenes (2–4 robots), scattered from sparse to tight.
const FORMATIONS: [(usize, Layout, usize); 3] = [
    (2, Layout::Scattered(0.5), 150),
    (3, Layout::Scattered(0.6), 150),
    (4, Layout::Scattered(0.7), 150),
];

/// Crowds: eight robots in a square metre, four overlapping in a 0.4 m square, and
/// lattices; at 0.20 m neighbours stand inside `D_s` = 0.21 m, where their rows only
/// forbid closing further.
const CROWDS: [(usize, Layout, usize); 5] = [
    (8, Layout::Scattered(1.0), 80),
    (4, Layout::Overlapping(0.4), 80),
    (20, Layout::Lattice(0.3), 30),
    (20, Layout::Lattice(0.24), 30),
    (50, Layout::Lattice(0.20), 15),
];

#[test]
fn hildreth_agrees_with_clarabel_under_the_default_budget() {
    // Hildreth stops when a full sweep moves no component by more than the tolerance
    // (1e-5 m/s); the optimum can be a few such steps away (Gauss–Seidel tails), and rows
    // settled early in the last sweep can be pushed out again by later ones, so a converged
    // solution may violate a row by slightly more than the tolerance (the filter then stops
    // the robots of that row). Measured, formations (seed 12): within 3.4e-6 m/s,
    // 2.1e-6 (m/s)², 0.35 tolerances; crowds (seed 13): 230 of 235 converged, within
    // 6.3e-5 m/s, 1.7e-5 (m/s)², 1.09 tolerances (one converged scene left a row uncertified).
    // Asserted with margin: 2e-4 m/s, 1e-4 (m/s)², 2 tolerances.
    let bounds = Bounds {
        solution_mps: 2e-4,
        objective: 1e-4,
        violation_tol: 2.0,
    };
    let formations = compare(SafetyConfig::default(), &FORMATIONS, 12, bounds);
    println!("default budget, formations: {formations:?}");
    assert_eq!(formations.converged, formations.scenes, "{formations:?}");
    let crowds = compare(SafetyConfig::default(), &CROWDS, 13, bounds);
    println!("default budget, crowds: {crowds:?}");
    // A crowd may exhaust the budget; then only the output's feasibility is asserted.
    assert!(crowds.converged * 10 >= crowds.scenes * 8, "{crowds:?}");
}

#[test]
fn hildreth_with_a_tight_tolerance_reaches_clarabels_optimum() {
    // With a 1e-10 m/s stopping tolerance and budget to spare, Hildreth is an exact QP
    // solver; the limit is then Clarabel, which stops at a relative objective gap of 1e-10:
    // with P = 2I a feasible point ε above the optimum in objective lies within √ε of it.
    // Measured (seed 34, 670 scenes): solutions within 1.3e-6 m/s (four overlapping robots,
    // where Hildreth's objective was the lower one), objectives within 7.4e-11 (m/s)²,
    // violations up to 1.19 tolerances. Asserted: 5e-6 m/s, 1e-9 (m/s)², 2 tolerances.
    let cfg = SafetyConfig {
        tolerance: 1e-10,
        max_sweeps: 20_000,
        ..SafetyConfig::default()
    };
    let bounds = Bounds {
        solution_mps: 5e-6,
        objective: 1e-9,
        violation_tol: 2.0,
    };
    let cases = [FORMATIONS.as_slice(), &CROWDS[..4]].concat();
    let agreement = compare(cfg, &cases, 34, bounds);
    println!("tight tolerance: {agreement:?}");
    assert_eq!(agreement.converged, agreement.scenes, "{agreement:?}");
}

#[test]
fn oracle_programme_matches_a_hand_solved_pair() {
    // Two robots 0.3 m apart facing each other, both driving at 0.2 m/s. Projected points
    // 0.24 m apart: h = 0.24² − 0.21² = 0.0135, so the point row is
    // 0.48 ṗ_1x − 0.48 ṗ_2x ≤ 5 h, violated by the desired ±0.2 m/s (0.192 > 0.0675); the
    // centre row holds. Symmetric projection: ṗ_1x = −ṗ_2x = 5h / 0.96, no lateral part.
    let cfg = SafetyConfig::default();
    let scene = Scene {
        poses: vec![
            (1, Pose::new(0.0, 0.0, 0.0)),
            (2, Pose::new(0.3, 0.0, std::f64::consts::PI)),
        ],
        commands: vec![(0.2, 0.0), (0.2, 0.0)],
    };
    let qp = programme(&cfg, &scene);
    assert_eq!((qp.pairs, qp.rows.len()), (1, 2));
    let expected = 5.0 * (0.24_f64.powi(2) - 0.21_f64.powi(2)) / 0.96;
    let want = [[expected, 0.0], [-expected, 0.0]];
    let oracle = clarabel_solve(&qp);
    assert!(
        max_difference(&oracle, &want) < 1e-7,
        "{oracle:?} vs {want:?}"
    );
    let mut x = qp.desired.clone();
    let s = hildreth::solve(&mut x, &qp.rows, 50, 1e-12);
    assert!(s.converged);
    assert!(max_difference(&x, &want) < 1e-9, "{x:?} vs {want:?}");
}
