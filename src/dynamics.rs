//! The plant: a planar 2-joint arm, eq. (24) of the paper with G = 0, and its integrator.
//!
//! ```text
//! M(q) q̈ + C(q, q̇) q̇ + F(q̇) = τ + τ_d(t)
//! m11 = p1 + p2 + 2 p3 cos q2 − 2 p4 sin q2,  m12 = p2 + p3 cos q2 − p4 sin q2,  m22 = p2
//! b = p3 sin q2 + p4 cos q2,                 C(q, v) = [[−2 b v2, −b v2], [b v1, 0]]
//! F(q̇) = fv∘q̇ + fc∘sgn(q̇)   (viscous + Coulomb, sgn(0) = 0)
//! ```
//!
//! # Integration
//!
//! [`integrate_arm`] advances the arm over one communication step `[t, t + h]` with the
//! control torque τ held constant and the disturbance τ_d(t) evaluated in continuous time. It
//! uses classic fourth-order Runge–Kutta on n ≈ ceil(h / max_substep) equal substeps
//! ([`substep_count`], shared with the observers), so the internal time points are `t + k·h/n`
//! and τ_d is evaluated at the RK4 stage times.
//!
//! # Coulomb friction: a hybrid (stick–slip) model
//!
//! The Coulomb term `fc_i sgn(q̇_i)` jumps when a joint velocity changes sign. Integrating it
//! blindly makes RK4 lose its order and makes a joint that should stand still chatter around
//! zero velocity. The integrator therefore treats each joint with `fc_i > 0` as a hybrid
//! system with three modes — *slip +*, *slip −* and *stuck* — and keeps the mode of every joint
//! frozen within a substep:
//!
//! * **Slip with sign s**: the friction torque is `fv_i q̇_i + fc_i s`, a smooth function, so RK4
//!   keeps its order.
//! * **Stuck**: the joint is held, `q̇_i = 0` exactly and `q̈_i = 0`; the friction torque is
//!   whatever holds it (a constraint torque), and the other joint moves with the reduced
//!   dynamics.
//! * **Sign change within a substep**: if a slipping joint's velocity ends the substep with the
//!   opposite sign, the crossing time is located by a secant on the velocity (a quadratic
//!   estimate from the initial acceleration if the joint started the substep at rest), refined
//!   once by a Newton step with the acceleration at the estimate; the substep is integrated up
//!   to the crossing, that velocity is set to exactly 0, the modes are decided anew there, and
//!   the rest of the substep is integrated with the new modes (further crossings in the same
//!   substep are handled the same way).
//! * **Deciding stick or slip** for a joint at zero velocity (after a crossing, at the start of
//!   every substep while stuck, or because it starts at rest): hold the joint (`q̈_i = 0`) and
//!   compute the friction torque λ_i needed to hold it, solving the coupled 2×2 system with the
//!   other joint free (in its own mode). If `|λ_i| ≤ fc_i` the joint sticks; otherwise it slips
//!   in the direction of λ_i (the direction the other torques push it), with Coulomb torque
//!   `fc_i sgn(λ_i)`. When both joints are at rest, both holding torques are first tried
//!   together (`λ = τ + τ_d`); if either exceeds its limit, the mode pair is the one that
//!   minimises `½ aᵀ M a − rᵀ a + Σ fc_i |a_i|` over the candidate accelerations of all mode
//!   combinations. That strictly convex problem is exactly the Coulomb friction law (its
//!   optimality condition is `M a = r − f` with `f_i = fc_i sgn(a_i)` or `|f_i| ≤ fc_i` when
//!   `a_i = 0`), so the decision is unique, and for a single joint it reduces to the holding-
//!   torque rule above.
//! * **Break-away of a stuck joint**: a stuck joint is re-checked at the start of every substep
//!   (the decision above), and within the substep its holding torque is checked at the end: if
//!   it has left `[−fc_i, fc_i]`, the instant it reached `±fc_i` is located by a secant on
//!   `sgn(λ_i)·λ_i − fc_i`, refined once by a secant on the sub-bracket that still holds the
//!   root; the substep is integrated up to there, the joint starts slipping in the direction of
//!   λ_i, and the rest of the substep is integrated in the new modes.
//!
//! Locating both kinds of event keeps RK4 close to its fourth order through stick–slip
//! transitions (a break-away detected only at substep starts would make it second order).
//!
//! Consequences: a stuck joint's velocity is exactly 0 and its angle does not change at all;
//! with `q̇ = 0`, `τ = 0` and no disturbance the arm stays exactly at rest; a joint with
//! `fc_i = 0` is a smooth system and is integrated without any event handling. At most eight
//! events are located per substep; past that (never seen in practice) the substep is finished
//! in the current modes and a joint that crossed zero again is put at rest.
//!
//! # Accuracy (measured in `tests/physics.rs`)
//!
//! In the paper's sampled-data FIDC loop (T = 50 µs, friction, disturbance, 2 s) one RK4
//! substep per communication step ([`DEFAULT_MAX_SUBSTEP`] = 50 µs) differs from the run with
//! half the substep by at most 1.5e-12 rad over the run. With coarse substeps (1 ms … 62.5 µs)
//! through stick–slip cycles the step-halving differences fall by factors of about 12–24 per
//! halving, i.e. close to fourth order.
//!
//! Everything here works on fixed-size nalgebra types and allocates nothing (only the `Err`
//! paths format a message).

use crate::math;
use nalgebra::{Matrix2, Vector2};

pub type Vec2 = Vector2<f64>;
pub type Mat2 = Matrix2<f64>;

/// Largest angle magnitude (rad) that [`integrate_arm`] accepts as physical.
pub const MAX_ABS_ANGLE: f64 = 1e4;
/// Largest velocity magnitude (rad/s) that [`integrate_arm`] accepts as physical.
pub const MAX_ABS_VELOCITY: f64 = 1e5;
/// Recommended `max_substep` of [`integrate_arm`] for the paper's closed loops at a 50 µs
/// communication step (one RK4 substep per step); see `tests/physics.rs` for the step-halving
/// study behind it.
pub const DEFAULT_MAX_SUBSTEP: f64 = 5e-5;

/// sgn with sgn(0) = 0 (and NaN propagated).
#[inline]
pub fn sgn(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else if x == 0.0 {
        0.0
    } else {
        f64::NAN
    }
}

/// Minimal inertial parameters `p` (kg·m²), viscous `fv` (N·m·s/rad) and Coulomb `fc` (N·m)
/// friction coefficients of eq. (24).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct ArmParameters {
    pub p: [f64; 4],
    pub fv: Vec2,
    pub fc: Vec2,
}

/// M(q) and b(q) at one q2, from a single `sin_cos`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Inertia {
    pub m11: f64,
    pub m12: f64,
    pub m22: f64,
    pub b: f64,
}

impl Inertia {
    #[inline]
    pub fn det(&self) -> f64 {
        self.m11 * self.m22 - self.m12 * self.m12
    }

    /// M x
    #[inline]
    pub fn mul(&self, x: &Vec2) -> Vec2 {
        Vec2::new(self.m11 * x[0] + self.m12 * x[1], self.m12 * x[0] + self.m22 * x[1])
    }

    /// M⁻¹ r by Cramer's rule.
    #[inline]
    pub fn solve(&self, r: &Vec2) -> Vec2 {
        let inv_det = 1.0 / self.det();
        Vec2::new(
            (self.m22 * r[0] - self.m12 * r[1]) * inv_det,
            (self.m11 * r[1] - self.m12 * r[0]) * inv_det,
        )
    }

    /// C(q, v) w with C(q, v) = [[−2 b v2, −b v2], [b v1, 0]].
    #[inline]
    pub fn coriolis(&self, v: &Vec2, w: &Vec2) -> Vec2 {
        Vec2::new(-self.b * v[1] * (2.0 * w[0] + w[1]), self.b * v[0] * w[0])
    }
}

impl ArmParameters {
    /// The robot's actual parameters (section 4).
    pub const TRUE: ArmParameters = ArmParameters {
        p: [0.0289, 0.0029, -0.0035, 0.0079],
        fv: Vec2::new(0.5279, 0.001),
        fc: Vec2::new(0.6996, 0.002),
    };

    /// The estimate used by the controllers and the observer (section 4).
    pub const NOMINAL: ArmParameters = ArmParameters {
        p: [0.0268, 0.01528, -0.00025, 0.0041],
        fv: Vec2::new(0.6144, 0.0120),
        fc: Vec2::new(0.8575, 0.0447),
    };

    /// The same inertia with both friction terms removed.
    pub const fn frictionless(&self) -> ArmParameters {
        ArmParameters { p: self.p, fv: Vec2::new(0.0, 0.0), fc: Vec2::new(0.0, 0.0) }
    }

    #[inline]
    pub(crate) fn inertia(&self, q2: f64) -> Inertia {
        let (s, c) = math::sin_cos(q2);
        let [p1, p2, p3, p4] = self.p;
        let k = p3 * c - p4 * s;
        Inertia { m11: p1 + p2 + 2.0 * k, m12: p2 + k, m22: p2, b: p3 * s + p4 * c }
    }

    /// M(q)
    pub fn mass_matrix(&self, q: &Vec2) -> Mat2 {
        let m = self.inertia(q[1]);
        Mat2::new(m.m11, m.m12, m.m12, m.m22)
    }

    /// C(q, v) = [[−2 b v2, −b v2], [b v1, 0]], b = p3 sin q2 + p4 cos q2.
    pub fn coriolis_matrix(&self, q: &Vec2, v: &Vec2) -> Mat2 {
        let b = self.inertia(q[1]).b;
        Mat2::new(-2.0 * b * v[1], -b * v[1], b * v[0], 0.0)
    }

    /// C(q, v) w
    pub fn coriolis_torque(&self, q: &Vec2, v: &Vec2, w: &Vec2) -> Vec2 {
        self.inertia(q[1]).coriolis(v, w)
    }

    /// F(q̇) = fv∘q̇ + fc∘sgn(q̇)
    #[inline]
    pub fn friction(&self, qd: &Vec2) -> Vec2 {
        Vec2::new(self.fv[0] * qd[0] + self.fc[0] * sgn(qd[0]), self.fv[1] * qd[1] + self.fc[1] * sgn(qd[1]))
    }

    /// ½ q̇ᵀ M(q) q̇
    pub fn kinetic_energy(&self, q: &Vec2, qd: &Vec2) -> f64 {
        0.5 * qd.dot(&self.inertia(q[1]).mul(qd))
    }

    /// Ok if M(q) is symmetric positive definite for every q2, the friction coefficients are
    /// non-negative and everything is finite.
    ///
    /// det M = p1 p2 − (p3 cos q2 − p4 sin q2)² ≥ p1 p2 − (p3² + p4²), and m11 > 0 follows from
    /// p1, p2 > 0 and p3² + p4² < p1 p2 ≤ ((p1 + p2)/2)².
    pub fn validate(&self) -> Result<(), String> {
        let [p1, p2, p3, p4] = self.p;
        let all = [p1, p2, p3, p4, self.fv[0], self.fv[1], self.fc[0], self.fc[1]];
        if all.iter().any(|x| !x.is_finite()) {
            return Err(format!("arm parameters must be finite: {self:?}"));
        }
        if p1 <= 0.0 || p2 <= 0.0 {
            return Err(format!("p1 and p2 must be positive (p1 = {p1}, p2 = {p2})"));
        }
        if p1 * p2 <= p3 * p3 + p4 * p4 {
            return Err(format!(
                "M(q) is singular or indefinite for some q2: need p1 p2 > p3² + p4² \
                 (p1 p2 = {:e}, p3² + p4² = {:e})",
                p1 * p2,
                p3 * p3 + p4 * p4
            ));
        }
        for i in 0..2 {
            if self.fv[i] < 0.0 || self.fc[i] < 0.0 {
                return Err(format!(
                    "friction coefficients must be non-negative (joint {}: fv = {}, fc = {})",
                    i + 1,
                    self.fv[i],
                    self.fc[i]
                ));
            }
        }
        Ok(())
    }
}

/// External disturbance torque τ_d(t) = amplitude · sin(frequency · t) (N·m, rad/s).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Disturbance {
    pub amplitude: Vec2,
    pub frequency: f64,
}

impl Disturbance {
    /// The paper's τ_d = [0.2 sin 10t, 0.1 sin 10t].
    pub const PAPER: Disturbance = Disturbance { amplitude: Vec2::new(0.2, 0.1), frequency: 10.0 };

    /// No disturbance.
    pub const NONE: Disturbance = Disturbance { amplitude: Vec2::new(0.0, 0.0), frequency: 0.0 };

    #[inline]
    pub fn at(&self, t: f64) -> Vec2 {
        if self.amplitude[0] == 0.0 && self.amplitude[1] == 0.0 {
            return Vec2::zeros();
        }
        self.amplitude * math::sin(self.frequency * t)
    }
}

/// Plant state. `stuck[i]` is the Coulomb-friction stick mode of joint i (velocity held at
/// exactly 0).
///
/// The velocities are authoritative: the modes of joints at zero velocity are decided anew at
/// the start of every substep, so `stuck` is an output of [`integrate_arm`] (the mode in which
/// the step ended) and its value on input does not change the result.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct ArmState {
    pub q: Vec2,
    pub qd: Vec2,
    pub stuck: [bool; 2],
}

impl ArmState {
    pub fn new(q: Vec2, qd: Vec2) -> Self {
        ArmState { q, qd, stuck: [false; 2] }
    }
}

/// The acceleration q̈ = M⁻¹(τ + τ_d − C(q,q̇)q̇ − F(q̇)) in slip mode (for tests and
/// references). `torque` is the total applied torque τ + τ_d; sgn(0) = 0 in F.
pub fn acceleration(params: &ArmParameters, q: &Vec2, qd: &Vec2, torque: &Vec2) -> Vec2 {
    let m = params.inertia(q[1]);
    m.solve(&(torque - m.coriolis(qd, qd) - params.friction(qd)))
}

/// Friction mode of one joint, frozen over a (part of a) substep (and, in Model Exchange, the
/// joint's discrete state between events).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Mode {
    /// No Coulomb friction on this joint (fc_i = 0): a smooth system, no events.
    Frictionless,
    /// Slipping: Coulomb torque fc_i·direction, direction ∈ {−1, +1}.
    Slipping { direction: f64 },
    /// Held at q̇_i = 0, q̈_i = 0 by a friction torque within [−fc_i, fc_i].
    Stuck,
}

impl Mode {
    /// A slipping joint whose velocity `qd` is against its slip direction.
    #[inline]
    fn reversed(self, qd: f64) -> bool {
        matches!(self, Mode::Slipping { direction } if direction * qd < 0.0)
    }

    /// The sign s of the Coulomb torque fc_i·s in the equations of motion (0 unless slipping).
    #[inline]
    fn coulomb_sign(self) -> f64 {
        match self {
            Mode::Slipping { direction } => direction,
            Mode::Frictionless | Mode::Stuck => 0.0,
        }
    }

    #[inline]
    fn is_stuck(self) -> bool {
        self == Mode::Stuck
    }
}

/// Events (velocity zero crossings and break-aways) located within one substep before giving
/// up on locating more; far more than physics produces in a few tens of microseconds.
const MAX_EVENTS_PER_SUBSTEP: usize = 8;

struct Plant<'a> {
    p: &'a ArmParameters,
    d: &'a Disturbance,
    tau: Vec2,
}

/// The state at the end of one RK4 step in frozen modes, and the acceleration at its start.
#[derive(Clone, Copy)]
struct Rk4Step {
    q: Vec2,
    qd: Vec2,
    accel_at_start: Vec2,
}

/// The part of a substep still to integrate: from (q, qd) at t over `remaining`, with τ + τ_d
/// at t, t + remaining/2 and t + remaining.
#[derive(Clone, Copy)]
struct Segment {
    q: Vec2,
    qd: Vec2,
    t: f64,
    remaining: f64,
    u: [Vec2; 3],
}

/// What ends a segment early.
#[derive(Clone, Copy)]
enum EventKind {
    /// The joint's velocity reaches zero.
    VelocityCrossing { joint: usize },
    /// The stuck joint's holding torque λ reaches fc in `direction` = sgn λ; g = direction·λ − fc
    /// at the segment's start (≤ 0) and end (> 0).
    BreakAway { joint: usize, direction: f64, g_start: f64, g_end: f64 },
}

/// A first estimate of an event, `after` seconds into the segment.
#[derive(Clone, Copy)]
struct Event {
    kind: EventKind,
    after: f64,
}

/// Outcome of the search for velocity zero crossings in a segment.
enum CrossingSearch {
    /// The earliest crossing of a slipping joint, if any.
    Found(Option<Event>),
    /// The joint started the segment at rest and cannot slip in its direction at all (a tie at
    /// the threshold): it must be held and the segment integrated again.
    CannotSlip { joint: usize },
}

/// The state at a located event, `after` seconds into the segment.
#[derive(Clone, Copy)]
struct Landing {
    q: Vec2,
    qd: Vec2,
    after: f64,
}

impl Plant<'_> {
    /// τ + τ_d(t)
    #[inline]
    fn applied(&self, t: f64) -> Vec2 {
        self.tau + self.d.at(t)
    }

    /// r = τ + τ_d − C(q, q̇) q̇ − fv∘q̇: everything but the Coulomb term.
    #[inline]
    fn smooth_rhs(&self, m: &Inertia, qd: &Vec2, applied: &Vec2) -> Vec2 {
        applied - m.coriolis(qd, qd) - self.p.fv.component_mul(qd)
    }

    /// q̈ in the given (frozen) modes.
    #[inline]
    fn accel(&self, q: &Vec2, qd: &Vec2, applied: &Vec2, modes: &[Mode; 2]) -> Vec2 {
        let m = self.p.inertia(q[1]);
        let r = self.smooth_rhs(&m, qd, applied);
        let fc = &self.p.fc;
        let r = Vec2::new(r[0] - fc[0] * modes[0].coulomb_sign(), r[1] - fc[1] * modes[1].coulomb_sign());
        accel_in_modes(&m, &r, modes)
    }

    /// Modes at the current state: frictionless joints are frictionless, moving joints slip
    /// in the direction of their velocity; joints at rest with fc_i > 0 are decided from the
    /// holding torque.
    fn decide(&self, q: &Vec2, qd: &Vec2, applied: &Vec2) -> [Mode; 2] {
        let fc = &self.p.fc;
        let at_rest = [fc[0] > 0.0 && qd[0] == 0.0, fc[1] > 0.0 && qd[1] == 0.0];
        let mut modes = [Mode::Frictionless; 2];
        for i in 0..2 {
            if !at_rest[i] && fc[i] > 0.0 {
                modes[i] = Mode::Slipping { direction: sgn(qd[i]) };
            }
        }
        if !at_rest[0] && !at_rest[1] {
            return modes;
        }
        let m = self.p.inertia(q[1]);
        let r = self.smooth_rhs(&m, qd, applied);
        match at_rest {
            [true, true] => decide_both(&m, &r, fc),
            _ => {
                // One joint i at rest, joint j free in its own mode: q̈_i = 0, so
                // m_jj q̈_j = r_j − fc_j s_j and the holding torque is λ_i = r_i − m_ij q̈_j.
                let i = if at_rest[0] { 0 } else { 1 };
                let j = 1 - i;
                let m_jj = if j == 0 { m.m11 } else { m.m22 };
                let a_j = (r[j] - fc[j] * modes[j].coulomb_sign()) / m_jj;
                let lambda = r[i] - m.m12 * a_j;
                modes[i] = if lambda.abs() <= fc[i] {
                    Mode::Stuck
                } else {
                    Mode::Slipping { direction: sgn(lambda) }
                };
                modes
            }
        }
    }

    /// Holding torques λ of the stuck joints in the given modes (0 for the others): the
    /// friction torque that keeps q̈_i = 0, with the other joint free in its own mode.
    #[inline]
    fn holding(&self, q: &Vec2, qd: &Vec2, applied: &Vec2, modes: &[Mode; 2]) -> Vec2 {
        let m = self.p.inertia(q[1]);
        let r = self.smooth_rhs(&m, qd, applied);
        let fc = &self.p.fc;
        match (modes[0].is_stuck(), modes[1].is_stuck()) {
            (true, true) => r,
            (true, false) => Vec2::new(r[0] - m.m12 * (r[1] - fc[1] * modes[1].coulomb_sign()) / m.m22, 0.0),
            (false, true) => Vec2::new(0.0, r[1] - m.m12 * (r[0] - fc[0] * modes[0].coulomb_sign()) / m.m11),
            (false, false) => Vec2::zeros(),
        }
    }

    /// One classic RK4 step of length dt from (q, qd) in frozen modes, with the applied torque
    /// τ + τ_d given at the start, middle and end of the step.
    #[inline]
    fn rk4(&self, q: &Vec2, qd: &Vec2, dt: f64, modes: &[Mode; 2], u: &[Vec2; 3]) -> Rk4Step {
        let half = 0.5 * dt;
        let a1 = self.accel(q, qd, &u[0], modes);
        let v2 = qd + a1 * half;
        let a2 = self.accel(&(q + qd * half), &v2, &u[1], modes);
        let v3 = qd + a2 * half;
        let a3 = self.accel(&(q + v2 * half), &v3, &u[1], modes);
        let v4 = qd + a3 * dt;
        let a4 = self.accel(&(q + v3 * dt), &v4, &u[2], modes);
        let sixth = dt / 6.0;
        Rk4Step {
            q: q + (qd + (v2 + v3) * 2.0 + v4) * sixth,
            qd: qd + (a1 + (a2 + a3) * 2.0 + a4) * sixth,
            accel_at_start: a1,
        }
    }

    /// τ + τ_d at the RK4 stage times of [t, t + dt].
    #[inline]
    fn stage_torques(&self, t: f64, dt: f64) -> [Vec2; 3] {
        [self.applied(t), self.applied(t + 0.5 * dt), self.applied(t + dt)]
    }

    /// The segment integrated from its start over `dt` ≤ `remaining` in frozen modes.
    #[inline]
    fn rk4_part(&self, seg: &Segment, dt: f64, modes: &[Mode; 2]) -> Rk4Step {
        self.rk4(&seg.q, &seg.qd, dt, modes, &self.stage_torques(seg.t, dt))
    }

    /// Slip → zero velocity: the earliest first estimate of a sign change of a slipping
    /// joint's velocity (direction·q̇_i < 0 at the segment's `end`).
    fn locate_velocity_crossing(&self, seg: &Segment, end: &Rk4Step, modes: &[Mode; 2]) -> CrossingSearch {
        let mut earliest: Option<Event> = None;
        let rem = seg.remaining;
        for (i, mode) in modes.iter().enumerate() {
            if !mode.reversed(end.qd[i]) {
                continue;
            }
            let (v0, v1, a0) = (seg.qd[i], end.qd[i], end.accel_at_start[i]);
            let after = if v0 != 0.0 {
                // secant on the velocity
                rem * v0 / (v0 - v1)
            } else if mode.coulomb_sign() * a0 > 0.0 {
                // started from rest: q̇_i ≈ a0 τ + c τ² through q̇_i(remaining)
                rem * rem * a0 / (a0 * rem - v1)
            } else {
                return CrossingSearch::CannotSlip { joint: i };
            };
            if after < earliest.map_or(f64::INFINITY, |e| e.after) {
                earliest = Some(Event { kind: EventKind::VelocityCrossing { joint: i }, after });
            }
        }
        CrossingSearch::Found(earliest)
    }

    /// Stick → slip: the earliest first estimate of a stuck joint's holding torque leaving
    /// [−fc_i, fc_i], if it has left by the segment's `end`.
    fn locate_break_away(&self, seg: &Segment, end: &Rk4Step, modes: &[Mode; 2]) -> Option<Event> {
        if !modes[0].is_stuck() && !modes[1].is_stuck() {
            return None;
        }
        let fc = &self.p.fc;
        let lam_end = self.holding(&end.q, &end.qd, &seg.u[2], modes);
        let mut lam_start = None;
        let mut earliest: Option<Event> = None;
        for i in 0..2 {
            if !modes[i].is_stuck() || lam_end[i].abs() <= fc[i] {
                continue;
            }
            let direction = sgn(lam_end[i]);
            let l0 = *lam_start.get_or_insert_with(|| self.holding(&seg.q, &seg.qd, &seg.u[0], modes));
            let (g_start, g_end) = (direction * l0[i] - fc[i], direction * lam_end[i] - fc[i]);
            // secant on g = direction·λ_i − fc_i (g_start ≤ 0 < g_end)
            let after = seg.remaining * (g_start / (g_start - g_end)).clamp(0.0, 1.0);
            if after < earliest.map_or(f64::INFINITY, |e| e.after) {
                earliest =
                    Some(Event { kind: EventKind::BreakAway { joint: i, direction, g_start, g_end }, after });
            }
        }
        earliest
    }

    /// The zero crossing refined once by a Newton step on q̇_i(τ) with the frozen-mode
    /// acceleration at the first estimate; the joint's velocity is set to exactly 0 there.
    fn refine_velocity_crossing(
        &self,
        seg: &Segment,
        joint: usize,
        estimate: f64,
        modes: &[Mode; 2],
    ) -> Landing {
        let at = self.rk4_part(seg, estimate, modes);
        let a = self.accel(&at.q, &at.qd, &self.applied(seg.t + estimate), modes)[joint];
        let refined = estimate - at.qd[joint] / a;
        let mut landing = Landing { q: at.q, qd: at.qd, after: estimate };
        if refined.is_finite() && refined > 0.0 && refined <= seg.remaining {
            let at = self.rk4_part(seg, refined, modes);
            landing = Landing { q: at.q, qd: at.qd, after: refined };
        }
        landing.qd[joint] = 0.0;
        landing
    }

    /// The break-away refined once by a secant on the sub-bracket that still holds the root.
    #[allow(clippy::too_many_arguments)]
    fn refine_break_away(
        &self,
        seg: &Segment,
        joint: usize,
        direction: f64,
        (g_start, g_end): (f64, f64),
        estimate: f64,
        modes: &[Mode; 2],
    ) -> Landing {
        let at = self.rk4_part(seg, estimate, modes);
        let g = direction * self.holding(&at.q, &at.qd, &self.applied(seg.t + estimate), modes)[joint]
            - self.p.fc[joint];
        let refined = if g > 0.0 {
            estimate * g_start / (g_start - g)
        } else {
            estimate + (seg.remaining - estimate) * (-g / (g_end - g))
        };
        let after = if refined.is_finite() { refined.clamp(0.0, seg.remaining) } else { estimate };
        let at = self.rk4_part(seg, after, modes);
        Landing { q: at.q, qd: at.qd, after }
    }

    /// One substep [t0, t0 + dt] with stick–slip event handling (see the module docs). `u` is
    /// τ + τ_d at t0, t0 + dt/2 and t0 + dt.
    fn substep(&self, q0: &Vec2, qd0: &Vec2, t0: f64, dt: f64, u: &[Vec2; 3]) -> (Vec2, Vec2, [Mode; 2]) {
        let mut seg = Segment { q: *q0, qd: *qd0, t: t0, remaining: dt, u: *u };
        let mut modes = self.decide(&seg.q, &seg.qd, &seg.u[0]);
        for _ in 0..MAX_EVENTS_PER_SUBSTEP {
            let end = self.rk4(&seg.q, &seg.qd, seg.remaining, &modes, &seg.u);
            let crossing = match self.locate_velocity_crossing(&seg, &end, &modes) {
                CrossingSearch::Found(crossing) => crossing,
                CrossingSearch::CannotSlip { joint } => {
                    modes[joint] = Mode::Stuck;
                    continue;
                }
            };
            // The earliest event; a crossing wins a tie.
            let event = match (crossing, self.locate_break_away(&seg, &end, &modes)) {
                (Some(c), Some(b)) => Some(if b.after < c.after { b } else { c }),
                (c, b) => c.or(b),
            };
            let Some(event) = event else {
                return (end.q, end.qd, modes);
            };
            let mut landing = match event.kind {
                EventKind::VelocityCrossing { joint } => {
                    self.refine_velocity_crossing(&seg, joint, event.after, &modes)
                }
                EventKind::BreakAway { joint, direction, g_start, g_end } => {
                    self.refine_break_away(&seg, joint, direction, (g_start, g_end), event.after, &modes)
                }
            };
            // Any other slipping joint that has crossed by now is at rest too.
            rest_if_reversed(&modes, &mut landing.qd);
            seg.q = landing.q;
            seg.qd = landing.qd;
            seg.t += landing.after;
            seg.remaining -= landing.after;
            let u_now = self.applied(seg.t);
            modes = self.decide(&seg.q, &seg.qd, &u_now);
            if let EventKind::BreakAway { joint, direction, .. } = event.kind {
                // The located root may sit a rounding error short of the threshold.
                modes[joint] = Mode::Slipping { direction };
            }
            if seg.remaining <= 1e-12 * dt {
                return (seg.q, seg.qd, modes);
            }
            seg.u = [u_now, self.applied(seg.t + 0.5 * seg.remaining), seg.u[2]];
        }
        // Pathological: too many events in one substep. Finish it in the current modes and
        // put any joint that crossed again at rest.
        let mut end = self.rk4(&seg.q, &seg.qd, seg.remaining, &modes, &seg.u);
        rest_if_reversed(&modes, &mut end.qd);
        (end.q, end.qd, modes)
    }
}

/// Puts at rest (q̇_i = 0) every slipping joint whose velocity is against its slip direction.
#[inline]
fn rest_if_reversed(modes: &[Mode; 2], qd: &mut Vec2) {
    for (mode, v) in modes.iter().zip(qd.iter_mut()) {
        if mode.reversed(*v) {
            *v = 0.0;
        }
    }
}

/// q̈ from r = τ + τ_d − C q̇ − fv∘q̇ − fc∘s in the given modes (stuck joints have q̈_i = 0).
#[inline]
fn accel_in_modes(m: &Inertia, r: &Vec2, modes: &[Mode; 2]) -> Vec2 {
    match (modes[0].is_stuck(), modes[1].is_stuck()) {
        (false, false) => m.solve(r),
        (true, false) => Vec2::new(0.0, r[1] / m.m22),
        (false, true) => Vec2::new(r[0] / m.m11, 0.0),
        (true, true) => Vec2::zeros(),
    }
}

/// Both joints at rest: the unique mode pair of the Coulomb law, i.e. the minimiser of
/// Φ(a) = ½ aᵀ M a − rᵀ a + fc1 |a1| + fc2 |a2| over the candidate accelerations.
fn decide_both(m: &Inertia, r: &Vec2, fc: &Vec2) -> [Mode; 2] {
    // Both held: the holding torques are λ = r.
    if r[0].abs() <= fc[0] && r[1].abs() <= fc[1] {
        return [Mode::Stuck, Mode::Stuck];
    }
    const CHOICES: [Mode; 3] =
        [Mode::Stuck, Mode::Slipping { direction: 1.0 }, Mode::Slipping { direction: -1.0 }];
    let mut best = [Mode::Stuck, Mode::Stuck];
    let mut best_phi = 0.0; // Φ(0)
    for m0 in CHOICES {
        for m1 in CHOICES {
            let modes = [m0, m1];
            let rs = Vec2::new(r[0] - fc[0] * m0.coulomb_sign(), r[1] - fc[1] * m1.coulomb_sign());
            let a = accel_in_modes(m, &rs, &modes);
            let phi = 0.5 * a.dot(&m.mul(&a)) - r.dot(&a) + fc[0] * a[0].abs() + fc[1] * a[1].abs();
            if phi < best_phi {
                best_phi = phi;
                best = modes;
            }
        }
    }
    best
}

#[cold]
fn check_state(q: &Vec2, qd: &Vec2, t: f64) -> Result<(), String> {
    for i in 0..2 {
        if !q[i].is_finite() || q[i].abs() > MAX_ABS_ANGLE {
            return Err(format!(
                "arm integration diverged: joint {} angle q{} = {:e} rad at t = {} s (limit {:e} rad)",
                i + 1,
                i + 1,
                q[i],
                t,
                MAX_ABS_ANGLE
            ));
        }
        if !qd[i].is_finite() || qd[i].abs() > MAX_ABS_VELOCITY {
            return Err(format!(
                "arm integration diverged: joint {} velocity qd{} = {:e} rad/s at t = {} s (limit {:e} rad/s)",
                i + 1,
                i + 1,
                qd[i],
                t,
                MAX_ABS_VELOCITY
            ));
        }
    }
    Ok(())
}

#[inline]
fn state_ok(q: &Vec2, qd: &Vec2) -> bool {
    // written so that NaN fails
    q[0].abs() <= MAX_ABS_ANGLE
        && q[1].abs() <= MAX_ABS_ANGLE
        && qd[0].abs() <= MAX_ABS_VELOCITY
        && qd[1].abs() <= MAX_ABS_VELOCITY
}

/// Most internal steps one communication step may take (about 2 s of CPU): a master asking
/// for more gets an error instead of a call that seems to hang.
pub const MAX_SUBSTEPS: f64 = 1e7;

/// Relative slack of [`substep_count`]. Importers pass steps that are a little off the nominal
/// h: OMSimulator h_k = fl(t_k + h) − t_k, up to ~1.5e-11 relative at 5e-5 s over 10 s;
/// libcosim integer nanoseconds. 1e-9 keeps every such step on the nominal count, hence on the
/// same results, for t up to ~1e3 s at 5e-5 s.
pub const SUBSTEP_SLACK: f64 = 1e-9;

/// The one substep count, of the plant and of every observer: the fewest equal substeps
/// covering `h` that are no longer than `max_substep·(1 + SUBSTEP_SLACK)`,
/// n = max(1, ceil(h/max_substep · (1 − SUBSTEP_SLACK))), or Err if n > [`MAX_SUBSTEPS`].
pub fn substep_count(h: f64, max_substep: f64) -> Result<f64, String> {
    let n = (h / max_substep * (1.0 - SUBSTEP_SLACK)).ceil().max(1.0);
    if n > MAX_SUBSTEPS {
        return Err(format!(
            "a step of h = {h:e} s needs {n:e} internal steps of at most {max_substep:e} s (limit {MAX_SUBSTEPS:e}); use a shorter communication step"
        ));
    }
    Ok(n)
}

/// Integrates the arm over [t, t+h] with the control torque `tau` held constant and the
/// disturbance evaluated in continuous time, using n = [`substep_count`] ≈ ceil(h/max_substep) equal RK4
/// substeps with stick–slip handling (module docs). Returns the state at t+h; pure.
///
/// Returns Err(reason) if the state becomes non-finite or absurd (|q_i| > 1e4 rad or
/// |qd_i| > 1e5 rad/s), stating which joint, the value and the time; also for a non-finite
/// torque or state, or a step that is negative, non-finite or has `max_substep ≤ 0`.
pub fn integrate_arm(
    params: &ArmParameters,
    disturbance: &Disturbance,
    state: &ArmState,
    tau: &Vec2,
    t: f64,
    h: f64,
    max_substep: f64,
) -> Result<ArmState, String> {
    if !h.is_finite() || h < 0.0 || !t.is_finite() {
        return Err(format!("invalid step: t = {t}, h = {h}"));
    }
    if max_substep.is_nan() || max_substep <= 0.0 {
        return Err(format!("max_substep must be positive, got {max_substep}"));
    }
    if !(tau[0].is_finite() && tau[1].is_finite()) {
        return Err(format!("control torque is not finite: [{}, {}] at t = {t} s", tau[0], tau[1]));
    }
    if !state_ok(&state.q, &state.qd) {
        check_state(&state.q, &state.qd, t)?;
    }
    if h == 0.0 {
        return Ok(*state);
    }
    let n = substep_count(h, max_substep)?;
    let hs = h / n;
    let n = n as usize;
    let plant = Plant { p: params, d: disturbance, tau: *tau };
    let (mut q, mut qd) = (state.q, state.qd);
    let mut modes = [Mode::Frictionless; 2];
    let mut u_start = plant.applied(t);
    for k in 0..n {
        let tk = t + k as f64 * hs;
        let t_next = t + (k + 1) as f64 * hs;
        // τ + τ_d at the stage times; the end value is the next substep's start value
        let u = [u_start, plant.applied(tk + 0.5 * hs), plant.applied(t_next)];
        (q, qd, modes) = plant.substep(&q, &qd, tk, hs, &u);
        if !state_ok(&q, &qd) {
            check_state(&q, &qd, t_next)?;
        }
        u_start = u[2];
    }
    Ok(ArmState { q, qd, stuck: [modes[0].is_stuck(), modes[1].is_stuck()] })
}

// ---- the same equations for Model Exchange ------------------------------------------------------
//
// An ME importer integrates the state itself; the stick/slip mode of each joint is a discrete
// state that changes only in Event Mode. These are the CS integrator's own functions
// (`Plant::decide`, `Plant::accel`, `Plant::holding`), exposed with the modes frozen by the
// caller, plus the analytic Jacobian of the acceleration.

impl Mode {
    /// The mode as a number for serialized states: 0 frictionless, ±1 slipping, 2 stuck.
    pub fn code(self) -> f64 {
        match self {
            Mode::Frictionless => 0.0,
            Mode::Slipping { direction } => direction,
            Mode::Stuck => 2.0,
        }
    }

    /// Inverse of [`Mode::code`].
    pub fn from_code(x: f64) -> Option<Mode> {
        match x {
            0.0 => Some(Mode::Frictionless),
            1.0 | -1.0 => Some(Mode::Slipping { direction: x }),
            2.0 => Some(Mode::Stuck),
            _ => None,
        }
    }

    /// Whether the joint is held at zero velocity.
    pub fn stuck(self) -> bool {
        self == Mode::Stuck
    }
}

/// The modes of the Coulomb law at (q, q̇) with τ + τ_d = `applied`: moving joints slip in the
/// direction of their velocity, joints at rest are decided from their holding torque (module
/// docs), and a joint at rest that is decided to slip but whose acceleration in that mode does not
/// point that way (a tie at the threshold) is held, as the CS integrator does.
pub fn decide_modes(params: &ArmParameters, q: &Vec2, qd: &Vec2, applied: &Vec2) -> [Mode; 2] {
    let plant = Plant { p: params, d: &Disturbance::NONE, tau: *applied };
    let mut modes = plant.decide(q, qd, applied);
    for _ in 0..2 {
        let a = plant.accel(q, qd, applied, &modes);
        let mut held = false;
        for i in 0..2 {
            if let Mode::Slipping { direction } = modes[i] {
                if qd[i] == 0.0 && direction * a[i] <= 0.0 {
                    modes[i] = Mode::Stuck;
                    held = true;
                }
            }
        }
        if !held {
            break;
        }
    }
    modes
}

/// The velocities the equations see in `modes`: a stuck joint's velocity is exactly 0.
#[inline]
pub fn held_velocities(qd: &Vec2, modes: &[Mode; 2]) -> Vec2 {
    Vec2::new(if modes[0].stuck() { 0.0 } else { qd[0] }, if modes[1].stuck() { 0.0 } else { qd[1] })
}

/// q̈ in frozen `modes` (stuck joints: q̈_i = 0, q̇_i taken as 0), τ + τ_d = `applied`.
pub fn acceleration_in_modes(
    params: &ArmParameters,
    q: &Vec2,
    qd: &Vec2,
    applied: &Vec2,
    modes: &[Mode; 2],
) -> Vec2 {
    let plant = Plant { p: params, d: &Disturbance::NONE, tau: *applied };
    plant.accel(q, &held_velocities(qd, modes), applied, modes)
}

/// Holding torques λ of the stuck joints in frozen `modes` (0 for the others).
pub fn holding_torques(
    params: &ArmParameters,
    q: &Vec2,
    qd: &Vec2,
    applied: &Vec2,
    modes: &[Mode; 2],
) -> Vec2 {
    let plant = Plant { p: params, d: &Disturbance::NONE, tau: *applied };
    plant.holding(q, &held_velocities(qd, modes), applied, modes)
}

/// ∂q̈/∂(q1, q2, q̇1, q̇2, u1, u2) of [`acceleration_in_modes`] (u = τ + τ_d), exactly: row i
/// is joint i. With M(q2) a = r, r = u − C(q2, v) v − fv∘v − fc∘s:
/// ∂a = M⁻¹(∂r − (∂M) a) with ∂M/∂q2 = [[−2b, −b], [−b, 0]], ∂b/∂q2 = p3 cos q2 − p4 sin q2;
/// a stuck joint has a row of zeros and its velocity column is zero (it is held at 0); with
/// one joint j free, a_j = r_j / m_jj.
pub fn acceleration_jacobian(
    params: &ArmParameters,
    q: &Vec2,
    qd: &Vec2,
    modes: &[Mode; 2],
    applied: &Vec2,
) -> [[f64; 6]; 2] {
    let v = held_velocities(qd, modes);
    let a = acceleration_in_modes(params, q, qd, applied, modes);
    let m = params.inertia(q[1]);
    let [_, _, p3, p4] = params.p;
    let (s, c) = math::sin_cos(q[1]);
    let db = p3 * c - p4 * s;
    let (b, (v1, v2)) = (m.b, (v[0], v[1]));
    // columns of ∂r: q1, q2, v1, v2, u1, u2
    let mut dr = [
        [0.0, db * v2 * (2.0 * v1 + v2), 2.0 * b * v2 - params.fv[0], 2.0 * b * (v1 + v2), 1.0, 0.0],
        [0.0, -db * v1 * v1, -2.0 * b * v1, -params.fv[1], 0.0, 1.0],
    ];
    for (k, mode) in modes.iter().enumerate() {
        if mode.stuck() {
            dr[0][2 + k] = 0.0;
            dr[1][2 + k] = 0.0;
        }
    }
    // ∂M/∂q2 a, only in the q2 column
    let dm_a = [-2.0 * m.b * a[0] - m.b * a[1], -m.b * a[0]];
    let mut out = [[0.0; 6]; 2];
    match (modes[0].stuck(), modes[1].stuck()) {
        (false, false) => {
            for col in 0..6 {
                let rhs = Vec2::new(
                    dr[0][col] - if col == 1 { dm_a[0] } else { 0.0 },
                    dr[1][col] - if col == 1 { dm_a[1] } else { 0.0 },
                );
                let x = m.solve(&rhs);
                out[0][col] = x[0];
                out[1][col] = x[1];
            }
        }
        (true, false) => {
            for col in 0..6 {
                out[1][col] = dr[1][col] / m.m22; // ∂m22 = 0
            }
        }
        (false, true) => {
            for col in 0..6 {
                out[0][col] = (dr[0][col] - if col == 1 { -2.0 * m.b * a[0] } else { 0.0 }) / m.m11;
            }
        }
        (true, true) => {}
    }
    out
}

/// Err naming the first non-finite component of `value`.
pub(crate) fn nonfinite(name: &str, value: &Vec2) -> Result<(), String> {
    match value.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(i) => Err(format!("{name}[{}] = {} is not finite (the closed loop diverged)", i + 1, value[i])),
    }
}

/// Component `i` of a vector where a const is needed (the declarations' start values).
pub const fn component(v: &Vec2, i: usize) -> f64 {
    v.data.0[0][i]
}
