//! The thesis's experiment table (§4.3, digest §8) as data: environment, robots, links,
//! gains, offsets and start poses of experiments 1–6.

use crate::control::{Coupling, FormationSpec, Gains, MemberSpec, Tolerances, WheelParams};
use crate::map::Cell;
use crate::pose::Pose;
use std::f64::consts::FRAC_PI_2;

/// Which of the two environments (`maps/env1.*`, `maps/env2.*`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Environment {
    /// Few corridors, one route (experiments 1–4).
    One,
    /// Symmetric, two equal routes (experiments 5–6).
    Two,
}

/// One formation of an experiment: its route request, members and start poses.
#[derive(Debug, Clone, PartialEq)]
pub struct FormationSetup {
    /// Route start cell (the leader's cell).
    pub start: Cell,
    /// Route goal cell.
    pub goal: Cell,
    /// Members, links, coupling and tolerances (member 0 leads).
    pub spec: FormationSpec,
    /// Start pose of each member, same order as `spec.members`.
    pub start_poses: Vec<Pose>,
    /// Robot label of each member (CSV prefix and JSON id), e.g. `r1`, `r1_R2`.
    pub labels: Vec<String>,
}

/// An experiment of the table.
#[derive(Debug, Clone, PartialEq)]
pub struct ThesisExperiment {
    /// 1..=6.
    pub number: u8,
    /// The environment.
    pub environment: Environment,
    /// Formations in route-priority order (Algorithm 2).
    pub formations: Vec<FormationSetup>,
    /// The thesis's completion time, seconds.
    pub thesis_time_s: f64,
    /// One-line description for tables.
    pub description: &'static str,
}

/// The thesis's times to complete, experiments 1..6 (seconds).
pub const THESIS_TIMES_S: [f64; 6] = [45.63, 54.05, 44.26, 54.56, 32.85, 42.09];

/// Spacing of the robots at the start, centre to centre (thesis: 25 cm between markers).
pub const START_SPACING_M: f64 = 0.25;

fn member(k_x: f64, k_y: f64, k_theta: f64, offset_m: f64) -> MemberSpec {
    MemberSpec {
        gains: Gains { k_x, k_y, k_theta },
        offset_m,
        wheel: WheelParams::default(),
    }
}

/// Gains (4.22) and coupling (4.23), experiments 1, 3, 5: `k = (1, 0.0001, 1)`,
/// `C_x = 1.2 k_x`, `C_y = 0.1 k_y`.
fn cu_member(offset_m: f64) -> MemberSpec {
    member(1.0, 0.0001, 1.0, offset_m)
}

fn coupling(cx_factor: f64, k_x: f64, k_y: f64) -> Coupling {
    Coupling {
        c_x: cx_factor * k_x,
        c_y: 0.1 * k_y,
    }
}

/// Centre of cell (col, row) on the 0.353 m environments.
fn centre(col: u32, row: u32) -> (f64, f64) {
    let s = crate::map::grid::DEFAULT_CELL_SIZE_M;
    ((col as f64 + 0.5) * s, (6.0 - row as f64 - 0.5) * s)
}

/// Environment 1 start: the leader on the start cell (0, 2) heading −π/2 (down the first
/// corridor), the others stacked behind it (up) every 25 cm, all heading −π/2.
fn env1_column(n: usize) -> Vec<Pose> {
    let (x, y) = centre(0, 2);
    (0..n)
        .map(|k| Pose::new(x, y + k as f64 * START_SPACING_M, -FRAC_PI_2))
        .collect()
}

fn labels(n: usize, suffix: &str) -> Vec<String> {
    (1..=n).map(|k| format!("r{k}{suffix}")).collect()
}

fn env2_pairs(
    leader: fn(f64) -> MemberSpec,
    follower: fn(f64) -> MemberSpec,
    c: Coupling,
    cb: bool,
) -> Vec<FormationSetup> {
    let links = if cb {
        FormationSpec::bidirectional_chain_links(2)
    } else {
        FormationSpec::chain_links(2)
    };
    // R1 over the top (leader heading north), R2 over the bottom (heading south); each
    // follower 25 cm west of its leader heading east: 90° off its leader.
    [
        (Cell::new(1, 2), Cell::new(10, 2), FRAC_PI_2, "_R1"),
        (Cell::new(1, 3), Cell::new(10, 3), -FRAC_PI_2, "_R2"),
    ]
    .into_iter()
    .map(|(start, goal, heading, suffix)| {
        let (x, y) = centre(start.x, start.y);
        FormationSetup {
            start,
            goal,
            spec: FormationSpec {
                members: vec![leader(0.0), follower(0.0)],
                links: links.clone(),
                coupling: c,
                tolerances: Tolerances::default(),
            },
            start_poses: vec![
                Pose::new(x, y, heading),
                Pose::new(x - START_SPACING_M, y, 0.0),
            ],
            labels: labels(2, suffix),
        }
    })
    .collect()
}

/// The experiment `number` (1..=6) as the thesis ran it (experiment 4 with robots 2 and 3
/// swapped at the start, as the thesis had to); `None` for other numbers.
pub fn experiment(number: u8) -> Option<ThesisExperiment> {
    let tol = Tolerances::default();
    let one_route = |members: Vec<MemberSpec>, links, coupling| {
        let n = members.len();
        vec![FormationSetup {
            start: Cell::new(0, 2),
            goal: Cell::new(10, 5),
            spec: FormationSpec {
                members,
                links,
                coupling,
                tolerances: tol,
            },
            start_poses: env1_column(n),
            labels: labels(n, ""),
        }]
    };
    let (environment, formations, description) = match number {
        1 => (
            Environment::One,
            one_route(
                vec![cu_member(0.0), cu_member(-0.25)],
                FormationSpec::chain_links(2),
                coupling(1.2, 1.0, 0.0001),
            ),
            "env 1, 2 robots, CU 1->2, delta_21 = -25 cm",
        ),
        2 => (
            Environment::One,
            one_route(
                vec![
                    member(0.3, 0.0001, 1.0, 0.20),
                    member(0.3, 0.0001, 0.5, 0.0),
                ],
                FormationSpec::bidirectional_chain_links(2),
                coupling(1.2, 1.0, 0.0001),
            ),
            "env 1, 2 robots, CB 1<->2, delta_12 = +20 cm",
        ),
        3 => (
            Environment::One,
            one_route(
                vec![cu_member(0.0), cu_member(-0.25), cu_member(-0.5)],
                FormationSpec::chain_links(3),
                coupling(1.2, 1.0, 0.0001),
            ),
            "env 1, 3 robots, CU chain 1->2->3, -25 cm each",
        ),
        4 => (
            Environment::One,
            one_route(
                vec![
                    member(0.3, 0.0001, 1.0, 0.40),
                    member(0.3, 0.0001, 0.5, 0.20),
                    member(0.3, 0.0001, 0.5, 0.0),
                ],
                FormationSpec::bidirectional_chain_links(3),
                coupling(0.8, 1.0, 0.0001),
            ),
            "env 1, 3 robots, CB chain 1<->2<->3, +20 cm each",
        ),
        5 => (
            Environment::Two,
            env2_pairs(
                cu_member,
                |_| cu_member(-0.25),
                coupling(1.2, 1.0, 0.0001),
                false,
            ),
            "env 2, 2 routes x 2 robots, CU in each pair, followers -25 cm",
        ),
        6 => (
            Environment::Two,
            env2_pairs(
                |_| member(0.3, 0.0001, 1.0, 0.25),
                |_| member(0.3, 0.0001, 0.5, 0.0),
                coupling(0.8, 1.0, 0.0001),
                true,
            ),
            "env 2, 2 routes x 2 robots, CB in each pair, leaders +25 cm",
        ),
        _ => return None,
    };
    Some(ThesisExperiment {
        number,
        environment,
        formations,
        thesis_time_s: THESIS_TIMES_S[number as usize - 1],
        description,
    })
}

/// Experiment 4 with the thesis's *original* start (its figure 4.24): robot 2 at the back
/// and robot 3 in the middle, which collided with CB and was swapped by hand.
pub fn experiment4_original_order() -> Option<ThesisExperiment> {
    let mut e = experiment(4)?;
    let f = e.formations.first_mut()?;
    f.start_poses.swap(1, 2);
    e.description = "env 1, 3 robots, CB chain, original start order (robot 3 in the middle)";
    Some(e)
}
