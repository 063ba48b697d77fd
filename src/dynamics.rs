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
//! uses classic fourth-order Runge–Kutta on `n = ceil(h / max_substep)` equal substeps, so the
//! internal time points are `t + k·h/n` and τ_d is evaluated at the RK4 stage times.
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
#[derive(Clone, Copy, Debug, PartialEq)]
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
        Vec2::new(
            self.m11 * x[0] + self.m12 * x[1],
            self.m12 * x[0] + self.m22 * x[1],
        )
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
        ArmParameters {
            p: self.p,
            fv: Vec2::new(0.0, 0.0),
            fc: Vec2::new(0.0, 0.0),
        }
    }

    #[inline]
    pub(crate) fn inertia(&self, q2: f64) -> Inertia {
        let (s, c) = q2.sin_cos();
        let [p1, p2, p3, p4] = self.p;
        let k = p3 * c - p4 * s;
        Inertia {
            m11: p1 + p2 + 2.0 * k,
            m12: p2 + k,
            m22: p2,
            b: p3 * s + p4 * c,
        }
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
        Vec2::new(
            self.fv[0] * qd[0] + self.fc[0] * sgn(qd[0]),
            self.fv[1] * qd[1] + self.fc[1] * sgn(qd[1]),
        )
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
        let all = [
            p1, p2, p3, p4, self.fv[0], self.fv[1], self.fc[0], self.fc[1],
        ];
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
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Disturbance {
    pub amplitude: Vec2,
    pub frequency: f64,
}

impl Disturbance {
    /// The paper's τ_d = [0.2 sin 10t, 0.1 sin 10t].
    pub const PAPER: Disturbance = Disturbance {
        amplitude: Vec2::new(0.2, 0.1),
        frequency: 10.0,
    };

    /// No disturbance.
    pub const NONE: Disturbance = Disturbance {
        amplitude: Vec2::new(0.0, 0.0),
        frequency: 0.0,
    };

    #[inline]
    pub fn at(&self, t: f64) -> Vec2 {
        if self.amplitude[0] == 0.0 && self.amplitude[1] == 0.0 {
            return Vec2::zeros();
        }
        self.amplitude * (self.frequency * t).sin()
    }
}

/// Plant state. `stuck[i]` is the Coulomb-friction stick mode of joint i (velocity held at
/// exactly 0).
///
/// The velocities are authoritative: the modes of joints at zero velocity are decided anew at
/// the start of every substep, so `stuck` is an output of [`integrate_arm`] (the mode in which
/// the step ended) and its value on input does not change the result.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmState {
    pub q: Vec2,
    pub qd: Vec2,
    pub stuck: [bool; 2],
}

impl ArmState {
    pub fn new(q: Vec2, qd: Vec2) -> Self {
        ArmState {
            q,
            qd,
            stuck: [false; 2],
        }
    }
}

/// The acceleration q̈ = M⁻¹(τ + τ_d − C(q,q̇)q̇ − F(q̇)) in slip mode (for tests and
/// references). `torque` is the total applied torque τ + τ_d; sgn(0) = 0 in F.
pub fn acceleration(params: &ArmParameters, q: &Vec2, qd: &Vec2, torque: &Vec2) -> Vec2 {
    let m = params.inertia(q[1]);
    m.solve(&(torque - m.coriolis(qd, qd) - params.friction(qd)))
}

/// The acceleration of the hybrid model: joints at zero velocity (with `fc_i > 0`) are decided
/// stuck or slipping as described in the module docs, then q̈ follows from the modes.
/// `torque` is τ + τ_d. Returns q̈ and the stuck flags (`state.stuck` is not used).
pub fn hybrid_acceleration(
    params: &ArmParameters,
    state: &ArmState,
    torque: &Vec2,
) -> (Vec2, [bool; 2]) {
    let plant = Plant {
        p: params,
        d: &Disturbance::NONE,
        tau: *torque,
    };
    let modes = plant.decide(&state.q, &state.qd, torque);
    let a = plant.accel(&state.q, &state.qd, torque, &modes);
    (a, [modes[0] == Mode::Stuck, modes[1] == Mode::Stuck])
}

/// Friction mode of one joint, frozen over a (part of a) substep.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Mode {
    /// Slipping, Coulomb torque fc_i·s with s ∈ {−1, +1}; s = 0 for a joint with fc_i = 0.
    Slip(f64),
    /// Held at q̇_i = 0, q̈_i = 0.
    Stuck,
}

impl Mode {
    /// A slipping joint (with Coulomb friction) whose velocity `qd` has the opposite sign.
    #[inline]
    fn reversed(self, qd: f64) -> bool {
        matches!(self, Mode::Slip(s) if s * qd < 0.0)
    }

    #[inline]
    fn coulomb_sign(self) -> f64 {
        match self {
            Mode::Slip(s) => s,
            Mode::Stuck => 0.0,
        }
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
        let r = Vec2::new(
            r[0] - fc[0] * modes[0].coulomb_sign(),
            r[1] - fc[1] * modes[1].coulomb_sign(),
        );
        accel_in_modes(&m, &r, modes)
    }

    /// Modes at the current state: joints moving (or frictionless) slip with the sign of their
    /// velocity; joints at rest with fc_i > 0 are decided from the holding torque.
    fn decide(&self, q: &Vec2, qd: &Vec2, applied: &Vec2) -> [Mode; 2] {
        let fc = &self.p.fc;
        let at_rest = [fc[0] > 0.0 && qd[0] == 0.0, fc[1] > 0.0 && qd[1] == 0.0];
        let mut modes = [Mode::Slip(0.0); 2];
        for i in 0..2 {
            if !at_rest[i] && fc[i] > 0.0 {
                modes[i] = Mode::Slip(sgn(qd[i]));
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
                    Mode::Slip(sgn(lambda))
                };
                modes
            }
        }
    }

    /// Holding torques λ of the stuck joints in the given modes (0 for slipping joints): the
    /// friction torque that keeps q̈_i = 0, with the other joint free in its own mode.
    #[inline]
    fn holding(&self, q: &Vec2, qd: &Vec2, applied: &Vec2, modes: &[Mode; 2]) -> Vec2 {
        let m = self.p.inertia(q[1]);
        let r = self.smooth_rhs(&m, qd, applied);
        let fc = &self.p.fc;
        match (modes[0], modes[1]) {
            (Mode::Stuck, Mode::Stuck) => r,
            (Mode::Stuck, Mode::Slip(s)) => {
                Vec2::new(r[0] - m.m12 * (r[1] - fc[1] * s) / m.m22, 0.0)
            }
            (Mode::Slip(s), Mode::Stuck) => {
                Vec2::new(0.0, r[1] - m.m12 * (r[0] - fc[0] * s) / m.m11)
            }
            (Mode::Slip(_), Mode::Slip(_)) => Vec2::zeros(),
        }
    }

    /// One classic RK4 step of length dt from (q, qd) in frozen modes, with the applied torque
    /// τ + τ_d given at the start, middle and end of the step. Also returns the acceleration
    /// at the start (the first stage).
    #[inline]
    fn rk4(
        &self,
        q: &Vec2,
        qd: &Vec2,
        dt: f64,
        modes: &[Mode; 2],
        u: &[Vec2; 3],
    ) -> (Vec2, Vec2, Vec2) {
        let half = 0.5 * dt;
        let a1 = self.accel(q, qd, &u[0], modes);
        let v2 = qd + a1 * half;
        let a2 = self.accel(&(q + qd * half), &v2, &u[1], modes);
        let v3 = qd + a2 * half;
        let a3 = self.accel(&(q + v2 * half), &v3, &u[1], modes);
        let v4 = qd + a3 * dt;
        let a4 = self.accel(&(q + v3 * dt), &v4, &u[2], modes);
        let sixth = dt / 6.0;
        let q_new = q + (qd + (v2 + v3) * 2.0 + v4) * sixth;
        let qd_new = qd + (a1 + (a2 + a3) * 2.0 + a4) * sixth;
        (q_new, qd_new, a1)
    }

    /// τ + τ_d at the RK4 stage times of [t, t + dt].
    #[inline]
    fn stage_torques(&self, t: f64, dt: f64) -> [Vec2; 3] {
        [
            self.applied(t),
            self.applied(t + 0.5 * dt),
            self.applied(t + dt),
        ]
    }

    /// One substep [t0, t0 + dt] with stick–slip event handling (see the module docs). `u` is
    /// τ + τ_d at t0, t0 + dt/2 and t0 + dt.
    fn substep(
        &self,
        q0: &Vec2,
        qd0: &Vec2,
        t0: f64,
        dt: f64,
        u: &[Vec2; 3],
    ) -> (Vec2, Vec2, [Mode; 2]) {
        let (mut q, mut qd) = (*q0, *qd0);
        let mut t = t0;
        let mut remaining = dt;
        let mut u = *u;
        let mut modes = self.decide(&q, &qd, &u[0]);
        let fc = &self.p.fc;
        for _ in 0..MAX_EVENTS_PER_SUBSTEP {
            let (q1, qd1, a0) = self.rk4(&q, &qd, remaining, &modes, &u);
            let mut t_event = f64::INFINITY;
            let mut event = Event::None;
            let mut retry = false;
            // Slip → zero velocity: the earliest sign change of a slipping joint (s·q̇_i < 0 at the end).
            for i in 0..2 {
                if !modes[i].reversed(qd1[i]) {
                    continue;
                }
                let s = modes[i].coulomb_sign();
                let estimate = if qd[i] != 0.0 {
                    // secant on the velocity
                    remaining * qd[i] / (qd[i] - qd1[i])
                } else if s * a0[i] > 0.0 {
                    // started from rest: q̇_i ≈ a0 τ + c τ² through q̇_i(remaining)
                    remaining * remaining * a0[i] / (a0[i] * remaining - qd1[i])
                } else {
                    // Cannot slip in direction s at all (a tie at the threshold): hold it.
                    modes[i] = Mode::Stuck;
                    retry = true;
                    break;
                };
                if estimate < t_event {
                    t_event = estimate;
                    event = Event::Crossing(i);
                }
            }
            if retry {
                continue;
            }
            // Stick → slip: a stuck joint whose holding torque leaves [−fc_i, fc_i] by the end.
            if modes[0] == Mode::Stuck || modes[1] == Mode::Stuck {
                let lam1 = self.holding(&q1, &qd1, &u[2], &modes);
                let mut lam0 = None;
                for i in 0..2 {
                    if modes[i] != Mode::Stuck || lam1[i].abs() <= fc[i] {
                        continue;
                    }
                    let s = sgn(lam1[i]);
                    let l0 = *lam0.get_or_insert_with(|| self.holding(&q, &qd, &u[0], &modes));
                    let (g0, g1) = (s * l0[i] - fc[i], s * lam1[i] - fc[i]);
                    // secant on g = s·λ_i − fc_i (g0 ≤ 0 < g1)
                    let estimate = remaining * (g0 / (g0 - g1)).clamp(0.0, 1.0);
                    if estimate < t_event {
                        t_event = estimate;
                        event = Event::BreakAway(i, s, g0, g1);
                    }
                }
            }
            let (qc, mut qdc, t_event) = match event {
                Event::None => return (q1, qd1, modes),
                Event::Crossing(i) => {
                    // Refine once: Newton step on q̇_i(τ) with the frozen-mode acceleration there.
                    let (qc, qdc, _) =
                        self.rk4(&q, &qd, t_event, &modes, &self.stage_torques(t, t_event));
                    let ac = self.accel(&qc, &qdc, &self.applied(t + t_event), &modes)[i];
                    let refined = t_event - qdc[i] / ac;
                    let (mut qc, mut qdc, mut te) = (qc, qdc, t_event);
                    if refined.is_finite() && refined > 0.0 && refined <= remaining {
                        te = refined;
                        (qc, qdc, _) = self.rk4(&q, &qd, te, &modes, &self.stage_torques(t, te));
                    }
                    qdc[i] = 0.0;
                    (qc, qdc, te)
                }
                Event::BreakAway(i, s, g0, g1) => {
                    // Refine once: secant on the sub-bracket that still contains the root.
                    let (qc, qdc, _) =
                        self.rk4(&q, &qd, t_event, &modes, &self.stage_torques(t, t_event));
                    let gc =
                        s * self.holding(&qc, &qdc, &self.applied(t + t_event), &modes)[i] - fc[i];
                    let refined = if gc > 0.0 {
                        t_event * g0 / (g0 - gc)
                    } else {
                        t_event + (remaining - t_event) * (-gc / (g1 - gc))
                    };
                    let te = if refined.is_finite() {
                        refined.clamp(0.0, remaining)
                    } else {
                        t_event
                    };
                    let (qc, qdc, _) = self.rk4(&q, &qd, te, &modes, &self.stage_torques(t, te));
                    (qc, qdc, te)
                }
            };
            // Any other slipping joint that has crossed by now is at rest too.
            for j in 0..2 {
                if modes[j].reversed(qdc[j]) {
                    qdc[j] = 0.0;
                }
            }
            q = qc;
            qd = qdc;
            t += t_event;
            remaining -= t_event;
            let u_now = self.applied(t);
            let break_away = match event {
                Event::BreakAway(i, s, ..) => Some((i, s)),
                _ => None,
            };
            modes = self.decide(&q, &qd, &u_now);
            if let Some((i, s)) = break_away {
                // The located root may sit a rounding error short of the threshold.
                modes[i] = Mode::Slip(s);
            }
            if remaining <= 1e-12 * dt {
                return (q, qd, modes);
            }
            u = [u_now, self.applied(t + 0.5 * remaining), u[2]];
        }
        // Pathological: too many events in one substep. Finish it in the current modes and
        // put any joint that crossed again at rest.
        let (q1, mut qd1, _) = self.rk4(&q, &qd, remaining, &modes, &u);
        for i in 0..2 {
            if modes[i].reversed(qd1[i]) {
                qd1[i] = 0.0;
            }
        }
        (q1, qd1, modes)
    }
}

/// The event that ends a segment of a substep early.
#[derive(Clone, Copy)]
enum Event {
    None,
    /// Joint i's velocity reaches zero.
    Crossing(usize),
    /// Joint i's holding torque reaches fc_i in direction s; g = s·λ_i − fc_i at the segment ends.
    BreakAway(usize, f64, f64, f64),
}

/// q̈ from r = τ + τ_d − C q̇ − fv∘q̇ − fc∘s in the given modes (stuck joints have q̈_i = 0).
#[inline]
fn accel_in_modes(m: &Inertia, r: &Vec2, modes: &[Mode; 2]) -> Vec2 {
    match (modes[0], modes[1]) {
        (Mode::Slip(_), Mode::Slip(_)) => m.solve(r),
        (Mode::Stuck, Mode::Slip(_)) => Vec2::new(0.0, r[1] / m.m22),
        (Mode::Slip(_), Mode::Stuck) => Vec2::new(r[0] / m.m11, 0.0),
        (Mode::Stuck, Mode::Stuck) => Vec2::zeros(),
    }
}

/// Both joints at rest: the unique mode pair of the Coulomb law, i.e. the minimiser of
/// Φ(a) = ½ aᵀ M a − rᵀ a + fc1 |a1| + fc2 |a2| over the candidate accelerations.
fn decide_both(m: &Inertia, r: &Vec2, fc: &Vec2) -> [Mode; 2] {
    // Both held: the holding torques are λ = r.
    if r[0].abs() <= fc[0] && r[1].abs() <= fc[1] {
        return [Mode::Stuck, Mode::Stuck];
    }
    const CHOICES: [Mode; 3] = [Mode::Stuck, Mode::Slip(1.0), Mode::Slip(-1.0)];
    let mut best = [Mode::Stuck, Mode::Stuck];
    let mut best_phi = 0.0; // Φ(0)
    for m0 in CHOICES {
        for m1 in CHOICES {
            let modes = [m0, m1];
            let rs = Vec2::new(
                r[0] - fc[0] * m0.coulomb_sign(),
                r[1] - fc[1] * m1.coulomb_sign(),
            );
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

/// Number of equal substeps of at most `max_substep` (up to rounding) covering `h`, or why
/// there would be too many. The relative slack keeps importers whose h is a few ulp off
/// (libcosim's integer nanoseconds) on the same substep count, hence on the same results.
pub fn substep_count(h: f64, max_substep: f64) -> Result<f64, String> {
    let n = (h / max_substep * (1.0 - 1e-12)).ceil().max(1.0);
    if n > MAX_SUBSTEPS {
        return Err(format!(
            "a step of h = {h:e} s needs {n:e} internal steps of at most {max_substep:e} s (limit {MAX_SUBSTEPS:e}); use a shorter communication step"
        ));
    }
    Ok(n)
}

/// Integrates the arm over [t, t+h] with the control torque `tau` held constant and the
/// disturbance evaluated in continuous time, using `n = ceil(h/max_substep)` equal RK4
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
        return Err(format!(
            "control torque is not finite: [{}, {}] at t = {t} s",
            tau[0], tau[1]
        ));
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
    let plant = Plant {
        p: params,
        d: disturbance,
        tau: *tau,
    };
    let (mut q, mut qd) = (state.q, state.qd);
    let mut modes = [Mode::Slip(0.0); 2];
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
    Ok(ArmState {
        q,
        qd,
        stuck: [modes[0] == Mode::Stuck, modes[1] == Mode::Stuck],
    })
}
