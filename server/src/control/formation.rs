//! The coupled consensus formation law (4.1)–(4.4) over a directed communication graph.
//!
//! # Interpretation (the thesis's equations are loose, digest §6)
//!
//! Every member `i` has a longitudinal offset `δ_i` relative to the route (the virtual
//! leader): `δ > 0` ahead, `δ < 0` behind. The pairwise offset of (4.4) is
//! `Δ_ij = δ_i − δ_j` (chapter 2's `ξ_i − ξ_j → Δ_ij = δ_i − δ_j`). Links are directed
//! `(from, to)`: `to` receives `from`'s pose. Member 0 is the leader; every member must be
//! reachable from it (a directed spanning tree rooted at the leader); each follower's
//! *parent* is its in-neighbour closest (in hops) to the leader.
//!
//! * Reference of each member: the leader regulates to the current route point (the
//!   [`Sequencer`]) moved forward along the route by its own offset `δ_0` (the thesis:
//!   "Δ > 0 if the robot is to be ahead of each A* point"); a follower regulates to its
//!   parent's position ([`FollowerReference::Parent`], the thesis's reading and the
//!   experiments' default), or to the first route point its parent has passed and it has
//!   not, with its spacing measured along the route ([`FollowerReference::Trail`], what the
//!   fleet drives: a straight line to the parent crosses the inside of every corner, and in
//!   a one-cell corridor that is the wall). Either way the reference
//!   heading is the bearing to the reference point, held inside `tolerance_theta`, and
//!   `e_i = (e_x, e_y, e_θ)` is the error (3.14) to that reference.
//! * Own error `ē_i` of (4.1): the leader's error to its route point; a follower's
//!   spacing error to its parent, `e_x + Δ_{i,parent}` (zero in formation).
//! * A follower's link from its parent is the thesis's "(3.11)/(3.12) with the neighbour's
//!   pose as reference" (§4.1.1, and the two-robot simulation of §4.1.3 with `C_x`, `C_y`
//!   in place of `k_x`, `k_y`): `ε_ij = d_ij`, the parent's position in robot `i`'s frame,
//!   so `ε_x,ij + Δ_ij = 0` exactly when the follower sits at its offset.
//! * Every other link `j → i` (a robot hearing a neighbour that is not its reference: the
//!   CB leader hearing its follower, a CB middle robot hearing the one behind) follows the
//!   selected [`CouplingLaw`]:
//!   - [`CouplingLaw::ErrorDifference`] (default), the literal (4.1):
//!     `ε_ij = ē_i − e_ji`, where `e_ji` is `j`'s error (3.14) against `i`'s pose (what `j`
//!     sends over the link: `i`'s position in `j`'s frame);
//!   - [`CouplingLaw::RelativePosition`]: `ε_ij = d_ij` as for the parent link.
//! * Control (4.2)–(4.4):
//!   `v_i = k_x e_x,i [leader only] + C_x Σ_{j∈N_i} (ε_x,ij + Δ_ij)`,
//!   `ω_i = sinc(e_θ,i) (k_y e_y,i [leader only] + C_y Σ_j ε_y,ij) + k_θ,i e_θ,i`; under the
//!   relative law the lateral sum only takes neighbours ahead (`δ_j > δ_i`).
//!
//! Signs, CB pair (thesis experiment 2, `Δ_12 = +20 cm`: robot 1 ahead of robot 2): with the
//! follower in its slot `e_x,21 = 0.20`, so the leader's `ε_x,12 + Δ_12 = e_x,1 − 0.20 + 0.20
//! = e_x,1` and `v_1 = (k_x + C_x) e_x,1`; a follower lagging by `λ` lowers `v_1` by
//! `C_x λ` (the thesis: robot 1 slows, even stops, to keep the distance). The relative law
//! gives `v_1 = k_x e_x,1 + C_x (d_x,12 + Δ_12) = k_x e_x,1 − C_x λ` instead. With only
//! unidirectional links no robot hears a non-reference neighbour, so both laws command
//! exactly the same (CU experiments 1, 3, 5 are identical).
//!
//! Why the literal law is the default: with the thesis's gains untouched (`k_x = 0.3` in
//! CB) the relative law's CB leader is driven by `k_x e_x` alone and the CB experiments
//! take 186.9 / 251.4 / 116.7 s against the thesis's 54.05 / 54.56 / 42.09 s; the literal
//! law takes 55.0 / 67.5 / 46.9 s, completes every run without contact (min distance
//! 0.25 m) and its CB leaders track the route better than the CU ones (RMS e_y 0.056 /
//! 0.061 / 0.062 m vs 0.090 / 0.090 / 0.104 m). Its cost: the CB spacing RMS is slightly
//! larger than CU's (0.144 / 0.138 / 0.120 m vs 0.137 / 0.131 / 0.116 m), where the relative
//! law holds it tighter (0.032 / 0.045 / 0.046 m). Measured with
//! `convoy experiment all --law literal|relative` (table in `docs/arch/control.md`).
//!
//! Readings rejected. By steady-state algebra (not simulated): taking a follower's `ē_i`
//! as its raw error to its parent (`+s`) and applying (4.1) to the parent link too gives
//! `ε + Δ = 2s + Δ`, so a CU follower (`Δ = −25 cm`, thesis gains) settles at `s = 12.5 cm`
//! (8.8 cm with the `k_x e_x` term of (4.2)), closer than the 15 cm robot diameter; the
//! Laplacian form of (4.5)–(4.8) with a `k_x` term on followers settles at
//! `s = 0.25 C_x / (k_x + C_x) ≈ 13.6 cm` once the leader parks. Simulated with a patch
//! not kept: (4.1) with `ē_i = 0` on every link of a follower made the CB pairs back away
//! from each other after the first corner and leave the map (no CB run completed).
//!
//! Reported errors: the leader's are its errors to the route point; a follower's `e_x` is
//! its spacing error to its parent, `e_x + Δ_{i,parent}` (zero in formation), as in the
//! thesis's plots. When the leader reaches the last point it parks (errors to zero, as the
//! thesis's `cota_xy` does); followers close up until their spacing error is inside
//! `tolerance_xy`, then the run is complete and every command is zero.

use crate::control::error::{RobotError, robot_frame_error, robot_from_world};
use crate::control::regulation::Velocity;
use crate::control::regulation::{Gains, GainsError, check_gain, sinc};
use crate::control::sequencer::{Sequencer, SequencerError, Tolerances, bearing_or_hold};
use crate::control::wheels::{WheelError, WheelParams, WheelSpeeds};
use crate::pose::{Point, Pose};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// Formations up to this size step without allocating.
const MAX_INLINE: usize = 16;

/// Which reading of the coupling (4.1)/(4.4) a [`Formation`] uses (see the module docs).
/// Both give identical commands for unidirectional chains; they differ where a robot
/// hears a neighbour that follows it (bidirectional links).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CouplingLaw {
    /// `ε_ij = d_ij`, neighbour `j`'s position in robot `i`'s frame, for every link: a
    /// bidirectional leader is driven by `k_x e_x` plus a term that is zero in formation.
    RelativePosition,
    /// The literal (4.1) (default): from a neighbour `j` that is not its reference, robot `i`
    /// uses `ε_ij = ē_i − e_ji`, its own error minus `j`'s error against `i`'s pose; a
    /// bidirectional leader in formation moves with gain `k_x + C_x`.
    #[default]
    ErrorDifference,
}

/// What a follower steers towards (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FollowerReference {
    /// The thesis's reading (default): the parent's position, in a straight line. Across
    /// the inside of a corner that line crosses the corner's wall.
    #[default]
    Parent,
    /// The parent's trail: while the parent has passed route points the follower has not,
    /// the follower steers to the first of them, and its spacing is measured along the
    /// route (to that point, then point to point, then to the parent). Without such points
    /// it is [`Self::Parent`]. The fleet drives this one: followers keep to the route
    /// round corners instead of cutting them.
    Trail,
}

/// Whether a follower's longitudinal command carries its parent's velocity (see the
/// module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FollowerFeedforward {
    /// Point regulation as written (default of [`Formation`]): the parent is treated as a
    /// fixed reference (the thesis's `f(t, ξ^r) ≡ 0`), so a follower of a parent moving at
    /// `v` lags by `v / C_x` (17.5 cm at 0.21 m/s with `C_x = 1.2`).
    #[default]
    None,
    /// The parent is a moving reference (§2.4, `ξ̇^r = f(t, ξ^r)`): the follower adds the
    /// parent's velocity along its own heading, `v_p cos(θ_p − θ_i)`, to `C_x (ε_x + Δ)`, so
    /// its spacing error decays at rate `C_x` instead of settling at the lag.
    ParentVelocity,
}

/// Formation-wide coupling gains `C_x`, `C_y` of (4.4); both positive.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Coupling {
    /// `C_x`: longitudinal coupling gain.
    pub c_x: f64,
    /// `C_y`: lateral (alignment) coupling gain.
    pub c_y: f64,
}

impl Coupling {
    /// `Ok(())` when both gains are positive and finite.
    pub fn validate(&self) -> Result<(), GainsError> {
        check_gain("c_x", self.c_x)?;
        check_gain("c_y", self.c_y)
    }
}

/// One member of a formation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MemberSpec {
    /// Regulation gains `k_x`, `k_y`, `k_θ` (only the leader uses `k_x`, `k_y`).
    pub gains: Gains,
    /// Longitudinal offset `δ` relative to the route, metres (ahead positive).
    pub offset_m: f64,
    /// Drive geometry and saturation.
    pub wheel: WheelParams,
}

/// A formation: members (leader first), directed links `(from, to)`, coupling gains and the
/// sequencing tolerances.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FormationSpec {
    /// The members; index 0 is the leader (the only one receiving route points).
    pub members: Vec<MemberSpec>,
    /// Directed links `(from, to)`: member `to` receives member `from`'s pose.
    pub links: Vec<(usize, usize)>,
    /// Coupling gains `C_x`, `C_y`.
    pub coupling: Coupling,
    /// `tolerance_xy` / `tolerance_theta` (`cota_xy` / `cota_θ`).
    pub tolerances: Tolerances,
}

impl FormationSpec {
    /// Links of a unidirectional chain `0 → 1 → … → n−1` (CU).
    pub fn chain_links(n: usize) -> Vec<(usize, usize)> {
        (1..n).map(|i| (i - 1, i)).collect()
    }

    /// Links of a bidirectional chain `0 ↔ 1 ↔ … ↔ n−1` (CB).
    pub fn bidirectional_chain_links(n: usize) -> Vec<(usize, usize)> {
        (1..n).flat_map(|i| [(i - 1, i), (i, i - 1)]).collect()
    }
}

/// Errors building a formation or stepping it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FormationError {
    /// No members.
    #[error("a formation needs at least one member")]
    NoMembers,
    /// A link names a member that does not exist.
    #[error("link ({from}, {to}) names a member outside 0..{members}")]
    LinkOutOfRange {
        /// Sender.
        from: usize,
        /// Receiver.
        to: usize,
        /// Number of members.
        members: usize,
    },
    /// A link from a member to itself.
    #[error("link ({0}, {0}) connects a member to itself")]
    SelfLink(usize),
    /// The same link twice.
    #[error("link ({from}, {to}) is listed twice")]
    DuplicateLink {
        /// Sender.
        from: usize,
        /// Receiver.
        to: usize,
    },
    /// A member that no chain of links from the leader reaches.
    #[error(
        "member {0} is not reachable from the leader (member 0): the links need a spanning tree rooted at the leader"
    )]
    NotSpanning(usize),
    /// A member's gain is not positive.
    #[error("member {member}: {reason}")]
    Gain {
        /// The member.
        member: usize,
        /// What is wrong.
        reason: GainsError,
    },
    /// A coupling gain is not positive.
    #[error("coupling: {0}")]
    Coupling(GainsError),
    /// A member's offset is not finite.
    #[error("member {member}: offset {value} m is not finite")]
    Offset {
        /// The member.
        member: usize,
        /// The rejected value.
        value: f64,
    },
    /// A member's wheel parameters are invalid.
    #[error("member {member}: {reason}")]
    Wheel {
        /// The member.
        member: usize,
        /// What is wrong.
        reason: WheelError,
    },
    /// The route or the tolerances are invalid.
    #[error(transparent)]
    Route(#[from] SequencerError),
    /// `step` received the wrong number of poses or output slots.
    #[error("expected {expected} poses and output slots, got {poses} poses and {outputs} slots")]
    Arity {
        /// Number of members.
        expected: usize,
        /// Poses given.
        poses: usize,
        /// Output slots given.
        outputs: usize,
    },
}

/// One member's command for a control tick.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct MemberCommand {
    /// Linear velocity `v` after saturation, m/s.
    pub v: f64,
    /// Angular velocity `ω` after saturation, rad/s.
    pub omega: f64,
    /// The member's errors (see the module docs for what a follower reports).
    pub error: RobotError,
    /// Saturated wheel speeds.
    pub wheels: WheelSpeeds,
    /// Whether saturation changed the wheel speeds.
    pub saturated: bool,
}

/// Where a formation is along its route.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Progress {
    /// Index of the route point the leader regulates to.
    pub waypoint: usize,
    /// Number of route points.
    pub waypoints: usize,
    /// The leader has reached the last point.
    pub route_finished: bool,
    /// Route finished and every follower in its slot: all commands are zero.
    pub complete: bool,
}

/// A running formation: the consensus law of the module docs over one route.
#[derive(Debug, Clone)]
pub struct Formation {
    members: Vec<MemberSpec>,
    coupling: Coupling,
    tolerances: Tolerances,
    sequencer: Sequencer,
    /// Parent (in-neighbour nearest the leader) of each member; `None` for the leader.
    parent: Vec<Option<usize>>,
    /// In-neighbours of member `i`: `neighbours[start[i]..start[i + 1]]`.
    start: Vec<usize>,
    neighbours: Vec<usize>,
    held_theta: Vec<Option<f64>>,
    /// Per member, the next route point it has not passed (followers under
    /// [`FollowerReference::Trail`]; unused for the leader).
    trail: Vec<usize>,
    complete: bool,
    law: CouplingLaw,
    follower_reference: FollowerReference,
    feedforward: FollowerFeedforward,
    /// Each member's applied `v` at the last tick (the velocity a parent sends its
    /// followers under [`FollowerFeedforward::ParentVelocity`]).
    last_v: Vec<f64>,
}

impl Formation {
    /// Validates the spec (gains, offsets, wheels, graph with a spanning tree from the
    /// leader, route) and starts at the route's first point.
    pub fn new(spec: FormationSpec, waypoints: Vec<Point>) -> Result<Self, FormationError> {
        let n = spec.members.len();
        if n == 0 {
            return Err(FormationError::NoMembers);
        }
        for (member, m) in spec.members.iter().enumerate() {
            m.gains
                .validate()
                .map_err(|reason| FormationError::Gain { member, reason })?;
            if !m.offset_m.is_finite() {
                return Err(FormationError::Offset {
                    member,
                    value: m.offset_m,
                });
            }
            m.wheel
                .validate()
                .map_err(|reason| FormationError::Wheel { member, reason })?;
        }
        spec.coupling.validate().map_err(FormationError::Coupling)?;
        let mut inbound: Vec<Vec<usize>> = vec![Vec::new(); n];
        let mut outbound: Vec<Vec<usize>> = vec![Vec::new(); n];
        for &(from, to) in &spec.links {
            if from >= n || to >= n {
                return Err(FormationError::LinkOutOfRange {
                    from,
                    to,
                    members: n,
                });
            }
            if from == to {
                return Err(FormationError::SelfLink(from));
            }
            if inbound[to].contains(&from) {
                return Err(FormationError::DuplicateLink { from, to });
            }
            inbound[to].push(from);
            outbound[from].push(to);
        }
        // Breadth-first from the leader: depth gives each follower's parent.
        let mut depth = vec![usize::MAX; n];
        depth[0] = 0;
        let mut queue = VecDeque::from([0usize]);
        while let Some(i) = queue.pop_front() {
            for &j in &outbound[i] {
                if depth[j] == usize::MAX {
                    depth[j] = depth[i] + 1;
                    queue.push_back(j);
                }
            }
        }
        if let Some(member) = depth.iter().position(|d| *d == usize::MAX) {
            return Err(FormationError::NotSpanning(member));
        }
        let parent = (0..n)
            .map(|i| {
                if i == 0 {
                    None
                } else {
                    inbound[i].iter().copied().min_by_key(|&j| (depth[j], j))
                }
            })
            .collect();
        let mut start = Vec::with_capacity(n + 1);
        let mut neighbours = Vec::with_capacity(spec.links.len());
        for list in &inbound {
            start.push(neighbours.len());
            neighbours.extend_from_slice(list);
        }
        start.push(neighbours.len());
        Ok(Self {
            sequencer: Sequencer::new(waypoints, spec.tolerances)?
                .with_lead_m(spec.members[0].offset_m),
            members: spec.members,
            coupling: spec.coupling,
            tolerances: spec.tolerances,
            parent,
            start,
            neighbours,
            held_theta: vec![None; n],
            trail: vec![0; n],
            complete: false,
            law: CouplingLaw::default(),
            follower_reference: FollowerReference::default(),
            feedforward: FollowerFeedforward::default(),
            last_v: vec![0.0; n],
        })
    }

    /// The same formation driven by coupling law `law` (builder form of [`Self::set_law`]).
    pub fn with_law(mut self, law: CouplingLaw) -> Self {
        self.law = law;
        self
    }

    /// Switches the coupling law; takes effect at the next tick.
    pub fn set_law(&mut self, law: CouplingLaw) {
        self.law = law;
    }

    /// The coupling law in use.
    pub fn law(&self) -> CouplingLaw {
        self.law
    }

    /// The same formation with followers steering by `reference`.
    pub fn with_follower_reference(mut self, reference: FollowerReference) -> Self {
        self.follower_reference = reference;
        self
    }

    /// The same formation with followers' feedforward `feedforward`.
    pub fn with_feedforward(mut self, feedforward: FollowerFeedforward) -> Self {
        self.feedforward = feedforward;
        self
    }

    /// Whether followers feed their parent's velocity forward.
    pub fn feedforward(&self) -> FollowerFeedforward {
        self.feedforward
    }

    /// What the followers steer towards.
    pub fn follower_reference(&self) -> FollowerReference {
        self.follower_reference
    }

    /// Route points member `i` has passed: the leader's reached points, a follower's own
    /// trail position.
    fn passed(&self, i: usize) -> usize {
        match self.parent[i] {
            None => self.sequencer.index(),
            Some(_) => self.trail[i],
        }
    }

    /// Follower `i`'s reference point and the length to add to that point's distance ahead
    /// to reach its parent `p`: the parent itself (length 0), or under
    /// [`FollowerReference::Trail`] the first route point the parent has passed and `i` has
    /// not, with the rest of the way along the route (but never more than the straight
    /// line to the parent). Advances `i`'s trail past the points it
    /// has reached (inside `tolerance_xy`) or gone beyond (across the line through the
    /// point square to the way it came).
    fn follower_target(&mut self, i: usize, p: usize, poses: &[Pose]) -> (Point, f64) {
        let parent = poses[p].point();
        if self.follower_reference == FollowerReference::Parent {
            return (parent, 0.0);
        }
        let ahead = self.passed(p);
        let pose = poses[i].point();
        let points = self.sequencer.waypoints();
        let mut k = self.trail[i].min(ahead);
        while k < ahead {
            let w = points[k];
            let way = if k > 0 {
                Some(points[k - 1])
            } else {
                points
                    .get(1)
                    .map(|n| Point::new(2.0 * w.x - n.x, 2.0 * w.y - n.y))
            };
            let beyond = way.is_some_and(|b| {
                (pose.x - w.x) * (w.x - b.x) + (pose.y - w.y) * (w.y - b.y) >= 0.0
            });
            if beyond || pose.distance(w) <= self.tolerances.xy_m {
                k += 1;
            } else {
                break;
            }
        }
        self.trail[i] = k;
        if k >= ahead {
            return (parent, 0.0);
        }
        let mut along = points[ahead - 1].distance(parent);
        for j in k..ahead - 1 {
            along += points[j].distance(points[j + 1]);
        }
        // Round a corner the straight line to the parent is shorter than the way along the
        // route: the spacing takes the shorter, so that a follower never closes in on its
        // parent across the corner.
        let q = points[k];
        let (q_x, _) = robot_from_world(&poses[i], q);
        let ahead_m = (q_x + along).min(pose.distance(parent));
        (q, ahead_m - q_x)
    }

    /// Number of members.
    pub fn len(&self) -> usize {
        self.members.len()
    }

    /// Always false: a formation has at least one member.
    pub fn is_empty(&self) -> bool {
        self.members.is_empty()
    }

    /// The members' specs.
    pub fn members(&self) -> &[MemberSpec] {
        &self.members
    }

    /// The sequencing tolerances.
    pub fn tolerances(&self) -> Tolerances {
        self.tolerances
    }

    /// The route's points, in driving order.
    pub fn waypoints(&self) -> &[Point] {
        self.sequencer.waypoints()
    }

    /// The members whose pose member `i` receives (its in-neighbours).
    pub fn neighbours_of(&self, i: usize) -> &[usize] {
        match (self.start.get(i), self.start.get(i + 1)) {
            (Some(&a), Some(&b)) => &self.neighbours[a..b],
            _ => &[],
        }
    }

    /// Each member's parent (the in-neighbour nearest the leader); `None` for the leader.
    pub fn parents(&self) -> &[Option<usize>] {
        &self.parent
    }

    /// The pairwise offset `Δ_ij = δ_i − δ_j` of (4.4), metres.
    pub fn offset_between(&self, i: usize, j: usize) -> f64 {
        match (self.members.get(i), self.members.get(j)) {
            (Some(a), Some(b)) => a.offset_m - b.offset_m,
            _ => 0.0,
        }
    }

    /// One control tick: `poses` holds one pose per member (leader first); returns one
    /// command per member. Allocates the result; see [`Self::step_into`] for the
    /// allocation-free form.
    pub fn step(&mut self, poses: &[Pose]) -> Result<Vec<MemberCommand>, FormationError> {
        let mut out = vec![MemberCommand::default(); self.members.len()];
        self.step_into(poses, &mut out)?;
        Ok(out)
    }

    /// One control tick writing into `out` (one slot per member); allocates nothing.
    pub fn step_into(
        &mut self,
        poses: &[Pose],
        out: &mut [MemberCommand],
    ) -> Result<(), FormationError> {
        let n = self.members.len();
        if poses.len() != n || out.len() != n {
            return Err(FormationError::Arity {
                expected: n,
                poses: poses.len(),
                outputs: out.len(),
            });
        }
        if self.complete {
            out.fill(MemberCommand::default());
            return Ok(());
        }
        let leader_error = self.sequencer.update(&poses[0]);
        let route_finished = leader_error.is_none();
        let mut settled = true;
        // Each follower's reference point and the route length from it to the parent.
        let mut reference = [(Point::new(0.0, 0.0), 0.0); MAX_INLINE];
        let mut spill;
        let reference: &mut [(Point, f64)] = if n <= MAX_INLINE {
            &mut reference[..n]
        } else {
            spill = vec![(Point::new(0.0, 0.0), 0.0); n];
            &mut spill
        };
        for i in 0..n {
            let pose = &poses[i];
            let member = self.members[i];
            // Own reference: route point (leader) or parent's position (follower).
            let (error, own_v, own_y, spacing) = match self.parent[i] {
                None => match leader_error {
                    Some(e) => (e, member.gains.k_x * e.x, member.gains.k_y * e.y, 0.0),
                    None => (RobotError::default(), 0.0, 0.0, 0.0),
                },
                Some(p) => {
                    let (target, along) = self.follower_target(i, p, poses);
                    reference[i] = (target, along);
                    let held = self.held_theta[i]
                        .filter(|t| t.is_finite())
                        .unwrap_or(pose.theta);
                    let theta = bearing_or_hold(pose, target, held, self.tolerances.theta_m);
                    self.held_theta[i] = Some(theta);
                    let e = robot_frame_error(pose, &Pose::new(target.x, target.y, theta));
                    let spacing = e.x + along + self.offset_between(i, p);
                    (e, 0.0, 0.0, spacing)
                }
            };
            let parked = self.parent[i].is_none() && route_finished;
            if self.parent[i].is_some() && spacing.abs() >= self.tolerances.xy_m {
                settled = false;
            }
            let mut u_x = 0.0;
            let mut u_y = 0.0;
            // The part of u_x by which neighbours that are not i's reference hold it back
            // (zero with them in their slots; negative when they lag).
            let mut wait_x = 0.0;
            // Robot i's own error ē_i of (4.1): the leader's to its route point, a follower's
            // spacing error to its parent (zero in formation).
            let (own_error_x, own_error_y) = match self.parent[i] {
                None => (error.x, error.y),
                Some(_) => (spacing, error.y),
            };
            for &j in &self.neighbours[self.start[i]..self.start[i + 1]] {
                let delta = member.offset_m - self.members[j].offset_m;
                if self.law == CouplingLaw::ErrorDifference && self.parent[i] != Some(j) {
                    // e_ji: neighbour j's error (3.14) against robot i's pose, what j sends.
                    let (e_x_ji, e_y_ji) = robot_from_world(&poses[j], pose.point());
                    u_x += own_error_x - e_x_ji + delta;
                    wait_x += delta - e_x_ji;
                    u_y += own_error_y - e_y_ji;
                } else {
                    // d_ij: neighbour j's position in robot i's frame, (3.14)'s position part
                    // (for the parent under a trail reference: its trail point, the rest
                    // of the way to the parent added along the route).
                    let (d_x, d_y) = if self.parent[i] == Some(j) {
                        let (q, along) = reference[i];
                        let (x, y) = robot_from_world(pose, q);
                        (x + along, y)
                    } else {
                        robot_from_world(pose, poses[j].point())
                    };
                    u_x += d_x + delta;
                    if self.parent[i] != Some(j) {
                        wait_x += d_x + delta;
                    }
                    if self.members[j].offset_m > member.offset_m {
                        u_y += d_y;
                    }
                }
            }
            let feedforward = match (self.feedforward, self.parent[i]) {
                (FollowerFeedforward::ParentVelocity, Some(p)) => {
                    // The parent's applied velocity: this tick's when it has been computed.
                    let v_p = if p < i { out[p].v } else { self.last_v[p] };
                    // Its component along the line of sight from the follower to its
                    // reference: the rate at which the parent opens the gap.
                    let (target, _) = reference[i];
                    let sight = (target.y - pose.y).atan2(target.x - pose.x);
                    let v = v_p * (poses[p].theta - sight).cos();
                    if v.is_finite() { v } else { 0.0 }
                }
                _ => 0.0,
            };
            let cmd = if parked {
                Velocity::default()
            } else {
                Velocity {
                    v: feedforward + own_v + self.coupling.c_x * u_x,
                    omega: sinc(error.theta) * (own_y + self.coupling.c_y * u_y)
                        + member.gains.k_theta * error.theta,
                }
            };
            let (mut wheels, mut saturated) = member.wheel.saturated_wheels(cmd);
            let mut applied = crate::control::wheels::unicycle_from_wheels(&member.wheel, wheels);
            if self.feedforward == FollowerFeedforward::ParentVelocity
                && wait_x < 0.0
                && saturated
                && applied.v > 0.0
            {
                // A lagging neighbour slows robot i even when the rest of its command is
                // beyond the wheel limit: the wait term acts on the saturated speed
                // (the curvature ω/v is kept).
                let drive = Velocity {
                    v: cmd.v - self.coupling.c_x * wait_x,
                    omega: cmd.omega,
                };
                let (w, _) = member.wheel.saturated_wheels(drive);
                let top = crate::control::wheels::unicycle_from_wheels(&member.wheel, w);
                let v = (top.v + self.coupling.c_x * wait_x).max(0.0);
                if top.v > 0.0 && v < applied.v {
                    let slowed = Velocity {
                        v,
                        omega: top.omega * v / top.v,
                    };
                    (wheels, saturated) = member.wheel.saturated_wheels(slowed);
                    applied = crate::control::wheels::unicycle_from_wheels(&member.wheel, wheels);
                }
            }
            out[i] = MemberCommand {
                v: applied.v,
                omega: applied.omega,
                error: RobotError {
                    x: if self.parent[i].is_some() {
                        spacing
                    } else {
                        error.x
                    },
                    ..error
                },
                wheels,
                saturated,
            };
        }
        for (last, c) in self.last_v.iter_mut().zip(out.iter()) {
            *last = c.v;
        }
        if route_finished && settled {
            self.complete = true;
            for slot in out.iter_mut() {
                slot.v = 0.0;
                slot.omega = 0.0;
                slot.wheels = WheelSpeeds::default();
            }
        }
        Ok(())
    }

    /// Where the formation is along its route.
    pub fn progress(&self) -> Progress {
        Progress {
            waypoint: self.sequencer.index(),
            waypoints: self.sequencer.len(),
            route_finished: self.sequencer.is_finished(),
            complete: self.complete,
        }
    }

    /// Route finished and every follower in its slot.
    pub fn is_complete(&self) -> bool {
        self.complete
    }

    /// Drives the same route back (return trip): reverses the points and restarts. The
    /// member order is kept, so the caller reorders members (see
    /// [`crate::control::start_order`]) when the leader should change.
    pub fn reverse(&mut self) {
        self.sequencer.reverse();
        self.restart();
    }

    /// Replaces the route and restarts at its first point.
    pub fn set_route(&mut self, waypoints: Vec<Point>) -> Result<(), FormationError> {
        let lead = self.members.first().map_or(0.0, |m| m.offset_m);
        self.sequencer = Sequencer::new(waypoints, self.tolerances)?.with_lead_m(lead);
        self.restart();
        Ok(())
    }

    fn restart(&mut self) {
        self.sequencer.restart();
        self.held_theta.fill(None);
        self.trail.fill(0);
        self.last_v.fill(0.0);
        self.complete = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::wheels::unicycle_from_wheels;

    fn member(offset_m: f64) -> MemberSpec {
        MemberSpec {
            gains: Gains::new(1.0, 0.0001, 1.0).unwrap(),
            offset_m,
            wheel: WheelParams::default(),
        }
    }

    fn spec(offsets: &[f64], links: Vec<(usize, usize)>) -> FormationSpec {
        FormationSpec {
            members: offsets.iter().map(|o| member(*o)).collect(),
            links,
            coupling: Coupling {
                c_x: 1.2,
                c_y: 0.00001,
            },
            tolerances: Tolerances::default(),
        }
    }

    fn route() -> Vec<Point> {
        (1..=8)
            .map(|k| Point::new(0.0, -0.353 * k as f64))
            .collect()
    }

    #[test]
    fn graphs_without_a_spanning_tree_are_rejected() {
        let err = Formation::new(spec(&[0.0, -0.25, -0.5], vec![(0, 1)]), route()).unwrap_err();
        assert_eq!(err, FormationError::NotSpanning(2));
        // Links only towards the leader: the leader reaches nobody.
        let err = Formation::new(spec(&[0.0, -0.25], vec![(1, 0)]), route()).unwrap_err();
        assert_eq!(err, FormationError::NotSpanning(1));
        let err = Formation::new(spec(&[0.0, -0.25], vec![(0, 2)]), route()).unwrap_err();
        assert!(matches!(err, FormationError::LinkOutOfRange { .. }));
        let err = Formation::new(spec(&[0.0], vec![(0, 0)]), route()).unwrap_err();
        assert_eq!(err, FormationError::SelfLink(0));
        let err = Formation::new(spec(&[0.0, -0.25], vec![(0, 1), (0, 1)]), route()).unwrap_err();
        assert!(matches!(
            err,
            FormationError::DuplicateLink { from: 0, to: 1 }
        ));
        assert_eq!(
            Formation::new(spec(&[], vec![]), route()).unwrap_err(),
            FormationError::NoMembers
        );
    }

    #[test]
    fn bad_gains_offsets_and_routes_are_rejected() {
        let mut s = spec(&[0.0, -0.25], vec![(0, 1)]);
        s.members[1].gains.k_theta = 0.0;
        assert!(matches!(
            Formation::new(s, route()).unwrap_err(),
            FormationError::Gain { member: 1, .. }
        ));
        let mut s = spec(&[0.0, -0.25], vec![(0, 1)]);
        s.coupling.c_x = -1.0;
        assert!(matches!(
            Formation::new(s, route()).unwrap_err(),
            FormationError::Coupling(_)
        ));
        let s = spec(&[0.0, f64::INFINITY], vec![(0, 1)]);
        assert!(matches!(
            Formation::new(s, route()).unwrap_err(),
            FormationError::Offset { member: 1, .. }
        ));
        let s = spec(&[0.0, -0.25], vec![(0, 1)]);
        assert!(matches!(
            Formation::new(s, vec![]).unwrap_err(),
            FormationError::Route(SequencerError::EmptyRoute)
        ));
    }

    #[test]
    fn parents_follow_the_spanning_tree() {
        // Star plus a cross link: 0 → 1, 0 → 2, 1 → 3, 2 → 3: 3's parent is 1 (lower index).
        let f = Formation::new(
            spec(
                &[0.0, -0.25, -0.25, -0.5],
                vec![(0, 1), (0, 2), (1, 3), (2, 3), (3, 1)],
            ),
            route(),
        )
        .unwrap();
        assert_eq!(f.parents(), &[None, Some(0), Some(0), Some(1)]);
    }

    #[test]
    fn non_finite_poses_give_zero_wheel_speeds_not_a_panic() {
        let mut f = Formation::new(
            spec(&[0.25, 0.0], FormationSpec::bidirectional_chain_links(2)),
            route(),
        )
        .unwrap();
        let out = f
            .step(&[Pose::new(f64::NAN, 0.0, 0.0), Pose::new(0.0, 0.25, 0.0)])
            .unwrap();
        for c in &out {
            assert!(c.saturated);
            assert_eq!(c.wheels, WheelSpeeds::default());
            assert_eq!((c.v, c.omega), (0.0, 0.0));
        }
        // A good frame afterwards drives again.
        let h = -std::f64::consts::FRAC_PI_2;
        let out = f
            .step(&[Pose::new(0.0, 0.0, h), Pose::new(0.0, 0.25, h)])
            .unwrap();
        assert!(out[0].v > 0.0, "{out:?}");
    }

    #[test]
    fn wrong_pose_count_is_an_error() {
        let mut f = Formation::new(spec(&[0.0, -0.25], vec![(0, 1)]), route()).unwrap();
        assert!(matches!(
            f.step(&[Pose::default()]),
            Err(FormationError::Arity { expected: 2, .. })
        ));
    }

    /// Integrates a formation with ideal kinematics at dt until complete (or `max_s`),
    /// showing `each` the poses after every tick; returns the final poses and the time.
    fn drive_with(
        f: &mut Formation,
        mut poses: Vec<Pose>,
        max_s: f64,
        mut each: impl FnMut(&[Pose]),
    ) -> (Vec<Pose>, f64) {
        let dt = 0.02;
        let mut t = 0.0;
        let mut out = vec![MemberCommand::default(); poses.len()];
        while t < max_s && !f.is_complete() {
            f.step_into(&poses, &mut out).unwrap();
            for (p, (c, m)) in poses.iter_mut().zip(out.iter().zip(f.members())) {
                let u = unicycle_from_wheels(&m.wheel, c.wheels);
                *p = Pose::new(
                    p.x + u.v * p.theta.cos() * dt,
                    p.y + u.v * p.theta.sin() * dt,
                    p.theta + u.omega * dt,
                );
            }
            each(&poses);
            t += dt;
        }
        (poses, t)
    }

    /// [`drive_with`] keeping the smallest distance between any two members.
    fn drive(f: &mut Formation, poses: Vec<Pose>, max_s: f64) -> (Vec<Pose>, f64, f64) {
        let mut min_gap = f64::INFINITY;
        let (poses, t) = drive_with(f, poses, max_s, |poses| {
            for a in 0..poses.len() {
                for b in a + 1..poses.len() {
                    min_gap = min_gap.min(poses[a].point().distance(poses[b].point()));
                }
            }
        });
        (poses, t, min_gap)
    }

    /// Distance from `p` to the polyline `line`.
    fn off_line(p: Point, line: &[Point]) -> f64 {
        crate::task::arc_position(line, p).map_or(f64::INFINITY, |(_, d)| d)
    }

    /// A three-robot chain round a right-angle corner of a one-cell corridor (35.3 cm
    /// cells): the farthest any follower's centre strays from the route, the farthest the
    /// leader's does, and whether the formation completed.
    fn corner_run(reference: FollowerReference) -> (f64, f64, bool) {
        let c = 0.353;
        let mut way: Vec<Point> = (1..=4).map(|k| Point::new(0.0, -c * k as f64)).collect();
        way.extend((1..=4).map(|k| Point::new(c * k as f64, -4.0 * c)));
        let mut f = Formation::new(
            spec(&[0.0, -0.25, -0.5], FormationSpec::chain_links(3)),
            way.clone(),
        )
        .unwrap()
        .with_follower_reference(reference);
        let h = -std::f64::consts::FRAC_PI_2;
        let poses = vec![
            Pose::new(0.0, 0.0, h),
            Pose::new(0.0, 0.25, h),
            Pose::new(0.0, 0.5, h),
        ];
        // The line the followers should keep to: from behind the start along the route.
        let mut line = vec![Point::new(0.0, 0.5), Point::new(0.0, 0.0)];
        line.extend(way.iter().copied());
        let mut worst: f64 = 0.0;
        let mut lead: f64 = 0.0;
        drive_with(&mut f, poses, 120.0, |poses| {
            for p in &poses[1..] {
                worst = worst.max(off_line(p.point(), &line));
            }
            lead = lead.max(off_line(poses[0].point(), &line));
        });
        (worst, lead, f.is_complete())
    }

    #[test]
    fn trail_followers_keep_to_the_corridor_round_a_corner_where_parent_followers_cut_it() {
        let (parent, _, parent_done) = corner_run(FollowerReference::Parent);
        let (trail, lead, trail_done) = corner_run(FollowerReference::Trail);
        assert!(parent_done && trail_done);
        println!(
            "followers off the route: parent {parent:.3} m, trail {trail:.3} m, leader {lead:.3} m"
        );
        // The leader's own overshoot at the corner (9 cm here, on an untrimmed route) bounds
        // what a follower on its trail does (10 cm); a straight line to the parent cuts the
        // corner deeper (14 cm).
        assert!(
            trail <= lead + 0.015,
            "trail followers strayed {trail:.3} m, the leader {lead:.3} m"
        );
        assert!(
            parent > trail + 0.03,
            "parent followers strayed {parent:.3} m, trail followers {trail:.3} m"
        );
    }

    #[test]
    fn unidirectional_pair_keeps_its_offset_and_completes() {
        let mut f = Formation::new(spec(&[0.0, -0.25], vec![(0, 1)]), route()).unwrap();
        let h = -std::f64::consts::FRAC_PI_2;
        let (poses, t, gap) = drive(
            &mut f,
            vec![Pose::new(0.0, 0.0, h), Pose::new(0.0, 0.25, h)],
            120.0,
        );
        assert!(f.is_complete(), "not complete after {t} s: {poses:?}");
        let goal = *route().last().unwrap();
        assert!(poses[0].point().distance(goal) < 0.1);
        let spacing = poses[0].point().distance(poses[1].point());
        assert!((spacing - 0.25).abs() < 0.1, "spacing {spacing}");
        assert!(gap > 0.15, "robots touched: {gap}");
    }

    #[test]
    /// Written for the relative law and kept for it: under the literal law these gains
    /// (k_x = 1, C_x = 1.2, route point 0.6 m ahead) saturate the leader at 0.21 m/s in
    /// both poses; its slow-down is checked unsaturated in
    /// `literal_law_drives_a_bidirectional_leader_in_formation_with_gain_k_x_plus_c_x`.
    fn bidirectional_link_slows_the_leader_when_the_follower_lags() {
        let s = spec(&[0.25, 0.0], FormationSpec::bidirectional_chain_links(2));
        let mut f = Formation::new(s, route())
            .unwrap()
            .with_law(CouplingLaw::RelativePosition);
        let h = -std::f64::consts::FRAC_PI_2;
        let lagging = [Pose::new(0.0, 0.0, h), Pose::new(0.0, 0.6, h)];
        let in_slot = [Pose::new(0.0, 0.0, h), Pose::new(0.0, 0.25, h)];
        let v_lag = f.step(&lagging).unwrap()[0].v;
        let mut f2 = Formation::new(
            spec(&[0.25, 0.0], FormationSpec::bidirectional_chain_links(2)),
            route(),
        )
        .unwrap()
        .with_law(CouplingLaw::RelativePosition);
        let v_slot = f2.step(&in_slot).unwrap()[0].v;
        assert!(
            v_lag < v_slot,
            "lagging follower: leader v {v_lag} vs {v_slot}"
        );
        // Unidirectional: the leader ignores the follower.
        let mut cu = Formation::new(spec(&[0.0, -0.25], vec![(0, 1)]), route()).unwrap();
        let mut cu2 = cu.clone();
        assert_eq!(
            cu.step(&lagging).unwrap()[0].v,
            cu2.step(&in_slot).unwrap()[0].v
        );
    }

    #[test]
    fn bidirectional_chain_of_three_completes() {
        let s = spec(
            &[0.4, 0.2, 0.0],
            FormationSpec::bidirectional_chain_links(3),
        );
        let mut f = Formation::new(s, route()).unwrap();
        let h = -std::f64::consts::FRAC_PI_2;
        let (poses, t, gap) = drive(
            &mut f,
            vec![
                Pose::new(0.0, 0.0, h),
                Pose::new(0.0, 0.2, h),
                Pose::new(0.0, 0.4, h),
            ],
            120.0,
        );
        assert!(f.is_complete(), "not complete after {t} s: {poses:?}");
        assert!(gap > 0.15, "robots touched: {gap}");
    }
    /// A leader on the route heading along it, and a follower `gap` behind on the same line.
    fn on_route_pair(gap: f64) -> [Pose; 2] {
        let h = -std::f64::consts::FRAC_PI_2;
        [Pose::new(0.0, 0.0, h), Pose::new(0.0, gap, h)]
    }

    fn cb_pair(k_x: f64, c_x: f64, law: CouplingLaw) -> Formation {
        let mut s = spec(&[0.2, 0.0], FormationSpec::bidirectional_chain_links(2));
        for m in &mut s.members {
            m.gains.k_x = k_x;
        }
        s.coupling.c_x = c_x;
        Formation::new(s, route()).unwrap().with_law(law)
    }

    #[test]
    fn the_default_law_is_the_literal_error_difference() {
        let f = Formation::new(spec(&[0.0, -0.25], vec![(0, 1)]), route()).unwrap();
        assert_eq!(f.law(), CouplingLaw::ErrorDifference);
        let mut f = f.with_law(CouplingLaw::RelativePosition);
        assert_eq!(f.law(), CouplingLaw::RelativePosition);
        f.set_law(CouplingLaw::ErrorDifference);
        assert_eq!(f.law(), CouplingLaw::ErrorDifference);
    }

    /// (4.1)–(4.4) read literally: with the follower in its slot (`e_x,21 = Δ_12`),
    /// `ε_x,12 + Δ_12 = e_x,1`, so the leader's `v = (k_x + C_x) e_x,1`; the relative
    /// reading gives `v = k_x e_x,1`.
    #[test]
    fn literal_law_drives_a_bidirectional_leader_in_formation_with_gain_k_x_plus_c_x() {
        let (k_x, c_x) = (0.1, 0.2);
        let poses = on_route_pair(0.2);
        let lit = cb_pair(k_x, c_x, CouplingLaw::ErrorDifference)
            .step(&poses)
            .unwrap();
        let rel = cb_pair(k_x, c_x, CouplingLaw::RelativePosition)
            .step(&poses)
            .unwrap();
        let e_x = lit[0].error.x;
        assert!(e_x > 0.2, "route point ahead: {e_x}");
        assert_eq!(rel[0].error, lit[0].error);
        assert!(!lit[0].saturated && !rel[0].saturated);
        assert!((lit[0].v - (k_x + c_x) * e_x).abs() < 1e-9, "{:?}", lit[0]);
        assert!((rel[0].v - k_x * e_x).abs() < 1e-9, "{:?}", rel[0]);
        // The follower in its slot is commanded alike by both (its parent link is (3.11)).
        assert!((lit[1].v - rel[1].v).abs() < 1e-12);
        // A lagging follower still slows the literal leader: v drops by C_x · lag.
        let lag = 0.15;
        let slow = cb_pair(k_x, c_x, CouplingLaw::ErrorDifference)
            .step(&on_route_pair(0.2 + lag))
            .unwrap();
        assert!((lit[0].v - slow[0].v - c_x * lag).abs() < 1e-9, "{slow:?}");
    }

    #[test]
    fn both_laws_give_identical_commands_on_a_unidirectional_chain() {
        let s = spec(&[0.0, -0.25, -0.5], FormationSpec::chain_links(3));
        let mut lit = Formation::new(s.clone(), route())
            .unwrap()
            .with_law(CouplingLaw::ErrorDifference);
        let mut rel = Formation::new(s, route())
            .unwrap()
            .with_law(CouplingLaw::RelativePosition);
        let h = -std::f64::consts::FRAC_PI_2;
        let start = vec![
            Pose::new(0.0, 0.0, h),
            Pose::new(0.05, 0.3, h + 0.4),
            Pose::new(-0.1, 0.55, h - 0.3),
        ];
        let (a, ta, _) = drive(&mut lit, start.clone(), 120.0);
        let (b, tb, _) = drive(&mut rel, start, 120.0);
        assert!(lit.is_complete() && rel.is_complete());
        assert_eq!((a, ta), (b, tb));
    }

    #[test]
    fn literal_law_bidirectional_pair_and_chain_complete_without_contact() {
        for offsets in [&[0.2, 0.0][..], &[0.4, 0.2, 0.0][..]] {
            let n = offsets.len();
            let s = spec(offsets, FormationSpec::bidirectional_chain_links(n));
            let mut f = Formation::new(s, route())
                .unwrap()
                .with_law(CouplingLaw::ErrorDifference);
            let h = -std::f64::consts::FRAC_PI_2;
            let start = (0..n).map(|k| Pose::new(0.0, 0.2 * k as f64, h)).collect();
            let (poses, t, gap) = drive(&mut f, start, 120.0);
            assert!(f.is_complete(), "{n}: not complete after {t} s: {poses:?}");
            assert!(gap > 0.15, "{n}: robots touched: {gap}");
            let goal = *route().last().unwrap();
            assert!(poses[0].point().distance(goal) < 0.1, "{poses:?}");
        }
    }
}
