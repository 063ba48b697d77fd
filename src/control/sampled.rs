//! `law = 2`: a sampled-data output-feedback law designed in discrete time for the
//! communication step h. Angles only.
//!
//! Per joint i, the arm is written as q̈ = ū + σ with ū = M̂(q)⁻¹[τ − Ĉ(q, v̂) v̂ − F̂(v̂)] (the
//! model with the current parameter estimate θ̂) and σ the lumped rest (mismatch, disturbance).
//! With τ held over [t_k, t_k + h] the exact ZOH discretisation of the triple integrator
//! x = (q, v, σ) is
//!
//! ```text
//! x_{k+1} = A x_k + B ū_k,   A = [[1, h, h²/2], [0, 1, h], [0, 0, 1]],  B = [h²/2, h, 0]ᵀ,  y = C x = q
//! ```
//!
//! and the discrete ESO is the current estimator (measurement update, then time update):
//!
//! ```text
//! x̄_k   = x̂_k + L (y_k − q̂_k)            L = A⁻¹ Lp,  eig(A − Lp C) = e^{−ω_o h} (triple)
//! x̂_{k+1} = A x̄_k + B ū_k                  ū_k from the torque applied over [t_k, t_k+1]
//! ```
//!
//! Law (computed torque with the estimates; in Jacobi masters the torque computed at t_k is
//! applied over [t_k+1, t_k+2]: it is computed from the one-step prediction x̂_{k+1}, itself
//! propagated with the torque already on its way, and the reference at t_k+1):
//!
//! ```text
//! w = q̈_d + 2ω_c (q̇_d − v̂) + ω_c² (q_d − q̂) − sat(σ̂)
//! τ = sat( M̂(q̂) w + Ĉ(q̂, v̂) v̂ + F̂(v̂), tau_max )     F̂(v) = f̂v v + f̂c sat(v / v_s)
//! ```
//!
//! With `omega_rate` > 0, after the start-up ramp (its pole moving in over [`RATE_RAMP`]), each joint's ESO gains a fourth state σ̇
//! (x = (q, v, σ, σ̇), σ ramps over the step, poles (z − e^{−ω_o h})³ (z − e^{−ω_r h})) and the
//! law cancels σ's mean over the held step, σ̂ + σ̇̂ h/2: the third-order ESO's σ̂ lags a
//! sinusoidal disturbance by about 3/ω_o, which sets the tracking error under disturbance.
//!
//! With `chatter_limit` > 0 a limit-cycle monitor ([`ChatterMonitor`]) lowers ω_o and ω_c by
//! 0.7 (at most three times) when, after the start-up, the torque oscillates.
//!
//! The ESO always gets the torque actually applied (saturated): that is the anti-windup (σ̂
//! is the only integrator).
//!
//! Timing: two ESOs run side by side, one per hypothesis on the torque applied over
//! [t_k, t_k+1]: the output of this step (Gauss–Seidel) or of the previous one (Jacobi). Both
//! torques are known whichever hypothesis produced them. The law acts on the active one
//! (Jacobi at first); with `delay_steps` = −1, [`TimingDetector`] decides during the
//! start-up phase, from a small known probe torque, whether to switch (once) to the other.
//! `delay_steps` 0 or 1 forces one. (The ESOs' innovations cannot tell: at start-up they are
//! dominated by the start model's mismatch, not by the one-step shift of a smooth torque.)
//!
//! Estimator: τ = Y(q, q̇, q̈) θ, θ = [p1..p4, fv1, fv2, fc1, fc2, d], on the measured angles and
//! the applied torque filtered alike by [`IdFilter`] (triple pole e^{−ω_f h}; q̇, q̈ by central
//! differences of the filtered q). d = (a1, b1, a2, b2) models the disturbance at the declared
//! ω_d, τ_d,i = a_i sin ω_d t + b_i cos ω_d t (the filter only rotates and scales a sinusoid, so
//! the unfiltered columns fit the filtered disturbance); ω_d = 0 leaves it out. Recursive least
//! squares with forgetting
//! λ = e^{−h/T}, and the safeguards: dead zone on the prediction error, update only under
//! excitation of the arm's columns (Σ_j P0_jj Y_f,ij² ≥ e_min²), covariance capped at P0, projection onto a box
//! around p_nom and onto p1 p2 ≥ (p3² + p4²)/(1 − δ) (M̂ positive definite with margin δ);
//! off (`adapt` = 0) or frozen after `adapt_until`.
//!
//! Start-up: the estimate enters the loop gradually. With f the start-up ramp ([`SampledGains::ramp`],
//! 0 until `ramp_start`, 1 from `ramp_start + ramp_time`) the gains go from (ω_o0, ω_c0) to (ω_o, ω_c)
//! and the loop's model from the start model θ0 (`model_inertia_scale` × p_nom, nominal friction) to θ̂:
//!
//! ```text
//! θ_loop = θ0 + f (θ̂ − θ0)
//! ```
//!
//! M(q; θ) is linear in θ, so M̂_loop is a convex combination of two positive-definite matrices.
//! Until f > 0 the loop runs on θ0 with the start-up gains, whose window of loop gains
//! λ(M⁻¹ M̂) is wide (low ω_c0, ω_o0 ≫ ω_c0) while the estimator learns from the arm's motion;
//! the first, poorly conditioned estimates never reach the torque.

use super::law::{Action, LawInputs, LawOutputs};
use super::{ObserverEstimate, OftcOptions, Reference};
use crate::dynamics::{ArmParameters, Vec2, nonfinite};
use crate::math;
use nalgebra::{Matrix3, Matrix4, SMatrix, SVector, Vector3, Vector4};

/// Number of estimated parameters: the arm's [`N_ARM`], then the disturbance's sine and cosine
/// amplitudes per joint.
pub const NTHETA: usize = 12;
/// The arm's parameters p1..p4, fv1, fv2, fc1, fc2 (the first entries of θ).
pub const N_ARM: usize = 8;
/// Bound on the estimated disturbance amplitudes (N·m).
pub const DISTURBANCE_MAX: f64 = 2.0;
pub type Theta = SVector<f64, NTHETA>;
pub type Cov = SMatrix<f64, NTHETA, NTHETA>;
pub type Regressor = SMatrix<f64, 2, NTHETA>;

/// Velocity scale of the smooth Coulomb sign sat(v / V_S) in regressor and compensation.
pub const V_S: f64 = 0.05;
/// Relative margin δ of the positive-definiteness projection.
pub const PD_MARGIN: f64 = 0.05;

/// Tuning of law 2 (FMU parameters).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct SampledGains {
    /// ESO poles at e^{−ω_o h} (rad/s).
    pub omega_obs: f64,
    /// PD: Kp = ω_c², Kd = 2 ω_c (rad/s).
    pub omega_c: f64,
    /// 0: the torque computed at t_k is applied over [t_k, t_k+1] (Gauss–Seidel); 1: over
    /// [t_k+1, t_k+2] (Jacobi); [`DELAY_AUTO`]: detected ([`TimingDetector`]).
    pub delay_steps: i32,
    /// Start-up gains (ω_o0, ω_c0), ramped linearly to (ω_o, ω_c) over
    /// [ramp_start, ramp_start + ramp_time] after initialization (while the model is learnt).
    pub omega_obs0: f64,
    pub omega_c0: f64,
    pub ramp_start: f64,
    pub ramp_time: f64,
    /// Amplitude of the timing probe per joint (N·m), [`TimingDetector`].
    pub probe: f64,
    /// Pole of the ESO's disturbance-rate state σ̇ (rad/s), moving in over [`RATE_RAMP`] after the start-up ramp;
    /// 0 = no rate state (a third-order ESO), [`eso_gain_with_rate`].
    pub omega_rate: f64,
    /// RMS of the high-frequency torque (N·m) at which [`ChatterMonitor`] backs off; 0 = off.
    pub chatter_limit: f64,
}

/// `delay_steps` value: the law detects the master's timing itself.
pub const DELAY_AUTO: i32 = -1;

impl SampledGains {
    /// The start of the gain ramp: the timing decision is made before it (at least
    /// [`DETECT_MIN_DEADLINE`] after initialization).
    pub fn decision_deadline(&self) -> f64 {
        self.ramp_start.max(DETECT_MIN_DEADLINE)
    }

    /// The start-up phase's progress `elapsed` seconds after initialization: 0 before
    /// `ramp_start`, 1 from `ramp_start + ramp_time` on, linear in between.
    pub fn ramp(&self, elapsed: f64) -> f64 {
        if elapsed >= self.ramp_start + self.ramp_time {
            1.0
        } else {
            ((elapsed - self.ramp_start) / self.ramp_time).clamp(0.0, 1.0)
        }
    }

    /// The gains `elapsed` seconds after initialization.
    pub fn at(&self, elapsed: f64) -> SampledGains {
        let f = self.ramp(elapsed);
        if f == 1.0 {
            return *self;
        }
        SampledGains {
            omega_obs: self.omega_obs0 + (self.omega_obs - self.omega_obs0) * f,
            omega_c: self.omega_c0 + (self.omega_c - self.omega_c0) * f,
            ..*self
        }
    }
}

/// Tuning and safeguards of the parameter estimator.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct AdaptOptions {
    /// 0 = off, 1 = RLS.
    pub adapt: i32,
    /// No update at or after this time (s).
    pub until: f64,
    /// Forgetting time constant T (s): λ = e^{−h/T}.
    pub memory: f64,
    /// Identification filter pole ω_f (rad/s), [`IdFilter`].
    pub omega_f: f64,
    /// Dead zone on |τ_f − Y_f θ̂|∞ (N·m).
    pub dead_zone: f64,
    /// Excitation threshold e_min (N·m).
    pub excitation: f64,
    /// Box: p1, p2 ∈ [p_nom/ρ, ρ p_nom], |p3|, |p4| ≤ ρ max(|p3_nom|, |p4_nom|, √(p1n p2n)/ρ)…
    /// see [`ParameterBox::new`]; friction in [0, ρ_f nominal].
    pub range: f64,
    /// ω_d of the disturbance modelled in the regressor (rad/s); 0 = not modelled.
    pub disturbance_omega: f64,
}

impl AdaptOptions {
    /// The FMU's start values: estimation off.
    pub const DEFAULT: Self = AdaptOptions {
        adapt: 0,
        until: 1e9,
        memory: 2.0,
        omega_f: 20.0,
        dead_zone: 0.0,
        excitation: 0.05,
        range: 20.0,
        disturbance_omega: 0.0,
    };
}

/// Lower and upper bounds of θ.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParameterBox {
    pub lo: Theta,
    pub hi: Theta,
}

/// Friction coefficients may be estimated in [0, FRICTION_RANGE × nominal].
pub const FRICTION_RANGE: f64 = 4.0;

impl ParameterBox {
    /// p1 ∈ [p1n/ρ, ρ p1n], p2 likewise; p3, p4 ∈ ±√(p1_max p2_max) (the PD projection does
    /// the rest); fv, fc ∈ [0, 4 nominal]; the disturbance amplitudes in ±[`DISTURBANCE_MAX`]
    /// if it is modelled, else 0 (no covariance: they never move).
    pub fn new(nominal: &ArmParameters, range: f64, disturbance: bool) -> Self {
        let p = nominal.p;
        let rho = range.max(1.0);
        let (p1hi, p2hi) = (p[0].abs() * rho, p[1].abs() * rho);
        let c = (p1hi * p2hi).sqrt();
        let d = if disturbance { DISTURBANCE_MAX } else { 0.0 };
        let lo = Theta::from_column_slice(&[
            p[0].abs() / rho,
            p[1].abs() / rho,
            -c,
            -c,
            0.0,
            0.0,
            0.0,
            0.0,
            -d,
            -d,
            -d,
            -d,
        ]);
        let f = FRICTION_RANGE;
        let hi = Theta::from_column_slice(&[
            p1hi,
            p2hi,
            c,
            c,
            f * nominal.fv[0],
            f * nominal.fv[1],
            f * nominal.fc[0],
            f * nominal.fc[1],
            d,
            d,
            d,
            d,
        ]);
        ParameterBox { lo, hi }
    }

    /// Clamp into the box, then scale (p3, p4) radially so that p3² + p4² ≤ (1 − δ) p1 p2:
    /// M(q) ≻ 0 for every q2 with det M ≥ δ p1 p2.
    pub fn project(&self, theta: &mut Theta) {
        for j in 0..NTHETA {
            theta[j] = theta[j].clamp(self.lo[j], self.hi[j]);
        }
        let limit = (1.0 - PD_MARGIN) * theta[0] * theta[1];
        let r2 = theta[2] * theta[2] + theta[3] * theta[3];
        if r2 > limit {
            let s = (limit / r2).sqrt();
            theta[2] *= s;
            theta[3] *= s;
        }
    }

    /// Half-widths squared: the initial covariance P0 = diag(((hi − lo)/2)²).
    pub fn p0(&self) -> Theta {
        (self.hi - self.lo).map(|w| 0.25 * w * w)
    }
}

/// θ as the arm parameters of the model.
pub fn theta_params(theta: &Theta) -> ArmParameters {
    ArmParameters {
        p: [theta[0], theta[1], theta[2], theta[3]],
        fv: Vec2::new(theta[4], theta[5]),
        fc: Vec2::new(theta[6], theta[7]),
    }
}

/// θ of arm parameters with the inertial ones multiplied by `scale` (no disturbance).
pub fn params_theta(p: &ArmParameters, scale: f64) -> Theta {
    Theta::from_column_slice(&[
        p.p[0] * scale,
        p.p[1] * scale,
        p.p[2] * scale,
        p.p[3] * scale,
        p.fv[0],
        p.fv[1],
        p.fc[0],
        p.fc[1],
        0.0,
        0.0,
        0.0,
        0.0,
    ])
}

#[inline]
fn smooth_sign(v: f64) -> f64 {
    (v / V_S).clamp(-1.0, 1.0)
}

/// F̂(v) = fv v + fc sat(v / v_s)
#[inline]
pub fn smooth_friction(p: &ArmParameters, v: &Vec2) -> Vec2 {
    Vec2::new(p.fv[0] * v[0] + p.fc[0] * smooth_sign(v[0]), p.fv[1] * v[1] + p.fc[1] * smooth_sign(v[1]))
}

/// Y(q, v, a) with M(q) a + C(q, v) v + F̂(v) = Y θ (src/dynamics.rs: m11 = p1 + p2 + 2k,
/// m12 = p2 + k, m22 = p2, k = p3 cos q2 − p4 sin q2, C v = [−b v2 (2 v1 + v2), b v1²],
/// b = p3 sin q2 + p4 cos q2), and τ_d = −(a_i sin ω_d t + b_i cos ω_d t) moved to the left
/// (`wave` = (sin ω_d t, cos ω_d t), zeros if the disturbance is not modelled).
pub fn regressor(q2: f64, v: &Vec2, a: &Vec2, wave: (f64, f64)) -> Regressor {
    let (s, c) = math::sin_cos(q2);
    let w = v[1] * (2.0 * v[0] + v[1]);
    let v1sq = v[0] * v[0];
    Regressor::from_row_slice(&[
        a[0],
        a[0] + a[1],
        c * (2.0 * a[0] + a[1]) - s * w,
        -s * (2.0 * a[0] + a[1]) - c * w,
        v[0],
        0.0,
        smooth_sign(v[0]),
        0.0,
        -wave.0,
        -wave.1,
        0.0,
        0.0,
        0.0,
        a[0] + a[1],
        c * a[0] + s * v1sq,
        -s * a[0] + c * v1sq,
        0.0,
        v[1],
        0.0,
        smooth_sign(v[1]),
        0.0,
        0.0,
        -wave.0,
        -wave.1,
    ])
}

/// The ESO gain L = A⁻¹ Lp (current-estimator form) for the step h, Lp by Ackermann for a
/// triple pole at β = e^{−ω_o h}.
pub fn eso_gain(h: f64, omega_obs: f64) -> Vector3<f64> {
    let a = Matrix3::new(1.0, h, 0.5 * h * h, 0.0, 1.0, h, 0.0, 0.0, 1.0);
    let beta = math::exp(-omega_obs * h);
    let shifted = a - Matrix3::identity() * beta;
    let phi = shifted * shifted * shifted;
    // observability matrix [C; CA; CA²], C = [1, 0, 0]
    let o = Matrix3::new(1.0, 0.0, 0.0, 1.0, h, 0.5 * h * h, 1.0, 2.0 * h, 2.0 * h * h);
    let oinv = o.try_inverse().unwrap_or_else(Matrix3::zeros);
    let lp = phi * oinv * Vector3::new(0.0, 0.0, 1.0);
    let ainv = Matrix3::new(1.0, -h, 0.5 * h * h, 0.0, 1.0, -h, 0.0, 0.0, 1.0);
    ainv * lp
}

/// The identification filter: H(z) = ((1 − β)/(1 − β z⁻¹))³, β = e^{−ω_f h}, applied to the
/// measured q and to the applied torque; the filtered q is differentiated by central
/// differences at k − 1, and the torque paired with it is (τ_{k−2} + τ_{k−1})/2 (the second
/// difference of q over [t_{k−2}, t_k] sees both held torques equally). No model, no
/// observer in the loop: the estimate cannot bias itself.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct IdFilter {
    /// The three stages of H on q.
    pub qf: [Vec2; 3],
    /// H q at k − 1 and k − 2.
    pub hist: [Vec2; 2],
    /// The three stages of H on the averaged torque.
    pub tf: [Vec2; 3],
    /// Torque applied over [t_{k−1}, t_k] (the last step) and over [t_{k−2}, t_{k−1}].
    pub applied: [Vec2; 2],
    /// Steps since initialization (warm-up), saturating.
    pub count: f64,
}

impl IdFilter {
    /// At rest at q0 with no torque history.
    pub fn new(q0: Vec2) -> Self {
        let z = Vec2::zeros();
        IdFilter { qf: [q0; 3], hist: [q0; 2], tf: [z; 3], applied: [z; 2], count: 0.0 }
    }

    /// Takes q_k (and the torque applied over [t_{k−1}, t_k], already in `applied[0]`) and
    /// returns (q2, v, a, τ) at k − 1, all filtered by H.
    pub fn update(&mut self, q: &Vec2, beta: f64) -> (f64, Vec2, Vec2, Vec2) {
        let g = 1.0 - beta;
        self.qf[0] = self.qf[0] * beta + q * g;
        self.qf[1] = self.qf[1] * beta + self.qf[0] * g;
        self.qf[2] = self.qf[2] * beta + self.qf[1] * g;
        let avg = (self.applied[0] + self.applied[1]) * 0.5;
        self.tf[0] = self.tf[0] * beta + avg * g;
        self.tf[1] = self.tf[1] * beta + self.tf[0] * g;
        self.tf[2] = self.tf[2] * beta + self.tf[1] * g;
        let (now, mid, old) = (self.qf[2], self.hist[0], self.hist[1]);
        self.hist = [now, mid];
        self.count = (self.count + 1.0).min(1e9);
        (mid[1], (now - old), (now - mid * 2.0 + old), self.tf[2])
    }
}

/// The rate state's pole moves from 1 to e^{−ω_r h} over this time after the start-up ramp (s).
pub const RATE_RAMP: f64 = 0.25;

/// One ESO's estimate per joint: q̂, v̂, σ̂ and σ̇̂ (0 without the rate state).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Eso {
    pub q: Vec2,
    pub v: Vec2,
    pub sigma: Vec2,
    pub dsigma: Vec2,
}

impl Eso {
    /// At rest at q0.
    pub fn at_rest(q0: Vec2) -> Self {
        Eso { q: q0, v: Vec2::zeros(), sigma: Vec2::zeros(), dsigma: Vec2::zeros() }
    }
}

/// No evidence is gathered before this time (s after initialization): the torque's jump at
/// the start would dominate it.
pub const DETECT_FROM: f64 = 0.02;
/// The evidence for the other hypothesis must reach this many standard deviations…
pub const DETECT_Z: f64 = 5.0;
/// …and stay there this long (s).
pub const DETECT_DWELL: f64 = 0.05;
/// The decision window lasts at least this long (s), even without a start-up phase.
pub const DETECT_MIN_DEADLINE: f64 = 0.5;

/// Which timing the measured angle carries: hypothesis 0, the torque output at t_k is applied
/// over [t_k, t_k+1] (Gauss–Seidel); 1, over [t_k+1, t_k+2] (Jacobi).
///
/// Model-free: while deciding, the law adds a known probe p_k = a (r_k − r_k−1)/2 per joint (r
/// a deterministic ±1 sequence; differenced so that the arm's velocity does not random-walk).
/// For any arm, ZOH torques u_j over [t_j, t_j+1] give the third difference
/// D_k−1 = y_k − 3y_k−1 + 3y_k−2 − y_k−3 = (h²/2) M⁻¹ (u_k−1 − u_k−3) + (smooth motion), so
/// the probe shows in D as p_k−1 − p_k−3 (hypothesis 0) or p_k−2 − p_k−4 (hypothesis 1).
/// The matched filter w = (p_k−2 − p_k−4) − (p_k−1 − p_k−3) gives the evidence
/// z = Σ D·w / √(Σ (D·w)²), positive for 1, negative for 0 (M⁻¹'s diagonal is positive).
/// The law acts on hypothesis 1 first (its law also holds the loop under Gauss–Seidel timing,
/// while hypothesis 0's under Jacobi timing starts the loop differently enough to change the
/// start-up's outcome) and switches once to 0 when −z ≥ [`DETECT_Z`] for [`DETECT_DWELL`]
/// before the deadline; the decision is final, the probe then stops.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct TimingDetector {
    /// y_k−1, y_k−2, y_k−3.
    pub y: [Vec2; 3],
    /// The probe output at k−1 … k−4.
    pub probe: [Vec2; 4],
    /// r_k−1 per joint (±1).
    pub last_bit: Vec2,
    /// Σ D·w and Σ (D·w)².
    pub evidence: f64,
    pub variance: f64,
    /// Steps in a row that z has been past the threshold.
    pub dwell: f64,
    /// The generator of r (xorshift64).
    pub rng: u64,
    /// The active hypothesis is 1 (Jacobi).
    pub delayed: bool,
    /// The decision is final (switched, or the deadline passed).
    pub decided: bool,
}

/// The probe amplitude the FMU starts with (N·m): the timing is detected out of the box.
pub const PROBE_DEFAULT: f64 = 0.05;

/// Seed of the probe's sequence.
const PROBE_SEED: u64 = 0x9e37_79b9_7f4a_7c15;

impl TimingDetector {
    /// The hypothesis `delay_steps` forces, or Jacobi to begin with; at rest at y0.
    pub fn new(delay_steps: i32, y0: Vec2) -> Self {
        TimingDetector {
            y: [y0; 3],
            delayed: delay_steps != 0,
            decided: delay_steps != DELAY_AUTO,
            rng: PROBE_SEED,
            ..Default::default()
        }
    }

    /// z, the evidence for hypothesis 1 in standard deviations (0 without any).
    pub fn z(&self) -> f64 {
        if self.variance > 0.0 { self.evidence / self.variance.sqrt() } else { 0.0 }
    }

    /// Takes y_k (`elapsed` s after initialization), adds its evidence and decides; returns
    /// the probe to add to this step's torque (zero once decided).
    pub fn observe(&mut self, y: &Vec2, elapsed: f64, deadline: f64, amplitude: f64, h: f64) -> Vec2 {
        if self.decided {
            return Vec2::zeros();
        }
        let [y1, y2, y3] = self.y;
        let d = y - y1 * 3.0 + y2 * 3.0 - y3;
        let [p1, p2, p3, p4] = self.probe;
        let w = (p2 - p4) - (p1 - p3);
        self.y = [*y, y1, y2];
        if elapsed >= DETECT_FROM {
            let dw = d.dot(&w);
            (self.evidence, self.variance) = (self.evidence + dw, self.variance + dw * dw);
        }
        // the evidence for the other hypothesis
        let other = if self.delayed { -self.z() } else { self.z() };
        self.dwell = if other >= DETECT_Z { self.dwell + 1.0 } else { 0.0 };
        if self.dwell * h >= DETECT_DWELL {
            (self.delayed, self.decided) = (!self.delayed, true);
        } else if elapsed >= deadline {
            self.decided = true;
        }
        let bits = Vec2::new(self.next_bit(), self.next_bit());
        let p = if self.decided { Vec2::zeros() } else { (bits - self.last_bit) * (0.5 * amplitude) };
        (self.last_bit, self.probe) = (bits, [p, p1, p2, p3]);
        p
    }

    /// ±1 from xorshift64's top bit.
    fn next_bit(&mut self) -> f64 {
        let mut x = self.rng;
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        self.rng = x;
        if x >> 63 == 1 { 1.0 } else { -1.0 }
    }
}

/// The torque's moving average is over this time constant (s)…
pub const CHATTER_AVERAGE: f64 = 0.01;
/// …and the mean square of its deviation from it over this one (s).
pub const CHATTER_WINDOW: f64 = 0.05;
/// Each back-off multiplies ω_o and ω_c by this factor…
pub const BACKOFF_FACTOR: f64 = 0.7;
/// …at most this many times.
pub const MAX_BACKOFFS: f64 = 3.0;

/// A limit-cycle monitor: once the start-up ramp is over, a high-frequency torque whose RMS
/// (deviation from its 10 ms moving average, worse joint, over ≈ 50 ms) exceeds `chatter_limit`
/// means the loop oscillates — the estimated inertia is too far from the arm's for the loop
/// gains. The law then lowers both bandwidths, ω_o and ω_c, by [`BACKOFF_FACTOR`], which widens
/// the window of loop-gain mismatch it tolerates; at most [`MAX_BACKOFFS`] times, never back up
/// (no chattering between modes).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct ChatterMonitor {
    /// Moving average of the torque (N·m).
    pub tau_avg: Vec2,
    /// Moving mean square of the torque's deviation from `tau_avg` (N²·m²).
    pub energy: f64,
    /// Back-offs so far (0…[`MAX_BACKOFFS`]).
    pub backoffs: f64,
}

impl ChatterMonitor {
    /// The bandwidth factor of the back-offs so far.
    pub fn factor(&self) -> f64 {
        (0..self.backoffs as usize).fold(1.0, |k, _| k * BACKOFF_FACTOR)
    }

    /// Takes the step's torque; with `watch` (the start-up is over) and `limit` > 0 decides
    /// whether to back off once more (then the window starts afresh).
    pub fn observe(&mut self, tau: &Vec2, h: f64, limit: f64, watch: bool) {
        self.tau_avg += (tau - self.tau_avg) * (1.0 - math::exp(-h / CHATTER_AVERAGE));
        let dev = (tau - self.tau_avg).amax();
        self.energy += (dev * dev - self.energy) * (1.0 - math::exp(-h / CHATTER_WINDOW));
        if watch && limit > 0.0 && self.backoffs < MAX_BACKOFFS && self.energy > limit * limit {
            self.backoffs += 1.0;
            self.energy = 0.0;
        }
    }
}

/// Everything law 2 carries from step to step (part of the FMU state).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct SampledState {
    /// Each timing hypothesis's ESO, predicted to the current communication point.
    pub eso: [Eso; 2],
    pub timing: TimingDetector,
    pub theta: Theta,
    pub p: Cov,
    pub filter: IdFilter,
    pub chatter: ChatterMonitor,
}

impl SampledState {
    pub fn new(q0: Vec2, theta0: Theta, p0: &Theta, delay_steps: i32) -> Self {
        SampledState {
            eso: [Eso::at_rest(q0); 2],
            timing: TimingDetector::new(delay_steps, q0),
            theta: theta0,
            p: Cov::from_diagonal(p0),
            filter: IdFilter::new(q0),
            chatter: ChatterMonitor::default(),
        }
    }

    pub fn zeros() -> Self {
        SampledState::new(Vec2::zeros(), Theta::zeros(), &Theta::zeros(), 0)
    }

    /// The active hypothesis's ESO.
    pub fn active(&self) -> &Eso {
        &self.eso[self.timing.delayed as usize]
    }
}
/// One RLS update of θ̂ and P from the filtered pair (Y_f, τ_f) with the safeguards; returns
/// whether it updated. `lambda` ∈ (0, 1]; the box's P0 caps P's diagonal. Without the
/// disturbance model its columns, rows of P and entries of θ̂ are exact zeros, so the update
/// runs on the arm's [`N_ARM`] parameters alone (the same bits at a fraction of the cost).
pub fn rls_update(
    theta: &mut Theta,
    p: &mut Cov,
    y: &Regressor,
    tau: &Vec2,
    lambda: f64,
    opts: &AdaptOptions,
    bounds: &ParameterBox,
) -> bool {
    let p0 = &bounds.p0();
    // excitation: the torque the arm's columns can explain over the parameter range (the
    // disturbance's columns are always lit, and say nothing of the arm)
    let mut excitation = 0.0f64;
    for i in 0..2 {
        let mut s = 0.0;
        for j in 0..N_ARM {
            s += p0[j] * y[(i, j)] * y[(i, j)];
        }
        excitation = excitation.max(s);
    }
    if excitation < opts.excitation * opts.excitation {
        return false;
    }
    let disturbance_fixed = (N_ARM..NTHETA).all(|j| p0[j] == 0.0);
    let next = if disturbance_fixed {
        let arm = |x: &Theta| x.fixed_rows::<N_ARM>(0).into_owned();
        let (theta8, p8) = (arm(theta), p.fixed_view::<N_ARM, N_ARM>(0, 0).into_owned());
        let y8 = y.fixed_columns::<N_ARM>(0).into_owned();
        rls_step(&theta8, &p8, &y8, tau, lambda, &arm(p0), opts.dead_zone).map(|(t8, p8)| {
            let (mut t, mut p12) = (*theta, *p);
            t.fixed_rows_mut::<N_ARM>(0).copy_from(&t8);
            p12.fixed_view_mut::<N_ARM, N_ARM>(0, 0).copy_from(&p8);
            (t, p12)
        })
    } else {
        rls_step(theta, p, y, tau, lambda, p0, opts.dead_zone)
    };
    let Some((next_theta, next_p)) = next else { return false };
    *theta = next_theta;
    bounds.project(theta);
    *p = next_p;
    true
}

/// The RLS step over N parameters: (θ̂, P) after the update, or None inside the dead zone or
/// if the result is not finite (the excitation test and the projection are the caller's).
fn rls_step<const N: usize>(
    theta: &SVector<f64, N>,
    p: &SMatrix<f64, N, N>,
    y: &SMatrix<f64, 2, N>,
    tau: &Vec2,
    lambda: f64,
    p0: &SVector<f64, N>,
    dead_zone: f64,
) -> Option<(SVector<f64, N>, SMatrix<f64, N, N>)> {
    let err = tau - y * theta;
    if err.amax() <= dead_zone {
        return None;
    }
    let py = p * y.transpose(); // N×2
    let s = nalgebra::Matrix2::identity() * lambda + y * py;
    let sinv = s.try_inverse()?;
    let k = py * sinv; // N×2
    let next_theta = theta + k * err;
    let mut next_p = p - k * py.transpose();
    // forgetting only while P stays below its initial size (no covariance windup)
    let capped = (0..N).any(|j| next_p[(j, j)] / lambda > p0[j]);
    if !capped {
        next_p /= lambda;
    }
    next_p = (next_p + next_p.transpose()) * 0.5;
    if !(next_theta.iter().all(|x| x.is_finite()) && next_p.iter().all(|x| x.is_finite())) {
        return None;
    }
    Some((next_theta, next_p))
}

/// Reference at t + h by its second-order Taylor expansion (delay compensation).
pub fn reference_ahead(r: &Reference, h: f64) -> Reference {
    Reference { q: r.q + r.qd * h + r.qdd * (0.5 * h * h), qd: r.qd + r.qdd * h, qdd: r.qdd }
}

/// w and τ of the law from an estimate (q̂, v̂, σ̂) and θ̂, with σ̂ and τ saturated at the
/// options' `sigma_hat_max` and `tau_max`.
pub fn sampled_torque(
    model: &ArmParameters,
    gains: &SampledGains,
    (q, v, sigma): (&Vec2, &Vec2, &Vec2),
    options: &OftcOptions,
    r: &Reference,
) -> Vec2 {
    let (sigma_max, tau_max) = (options.sigma_hat_max, options.tau_max);
    let (kp, kd) = (gains.omega_c * gains.omega_c, 2.0 * gains.omega_c);
    let s = Vec2::new(sigma[0].clamp(-sigma_max, sigma_max), sigma[1].clamp(-sigma_max, sigma_max));
    let w = r.qdd + (r.qd - v) * kd + (r.q - q) * kp - s;
    let m = model.inertia(q[1]);
    let tau = m.mul(&w) + m.coriolis(v, v) + smooth_friction(model, v);
    Vec2::new(tau[0].clamp(-tau_max, tau_max), tau[1].clamp(-tau_max, tau_max))
}

/// ū = M̂(q)⁻¹ [τ − Ĉ(q, v) v − F̂(v)]
pub fn model_acceleration(model: &ArmParameters, q: &Vec2, v: &Vec2, tau: &Vec2) -> Vec2 {
    let m = model.inertia(q[1]);
    m.solve(&(tau - m.coriolis(v, v) - smooth_friction(model, v)))
}

/// The ESO gain per joint (current-estimator form): without the rate state (`omega_rate` = 0)
/// [`eso_gain`] with L₄ = 0; with it, the fourth-order ESO of x = (q, v, σ, σ̇), poles
/// (z − e^{−ω_o h})³ (z − e^{−ω_r h}), by Ackermann.
pub fn eso_gain_with_rate(h: f64, omega_obs: f64, omega_rate: f64) -> Vector4<f64> {
    if omega_rate <= 0.0 {
        let l = eso_gain(h, omega_obs);
        return Vector4::new(l[0], l[1], l[2], 0.0);
    }
    let (h2, h3) = (h * h, h * h * h);
    let a =
        Matrix4::new(1.0, h, 0.5 * h2, h3 / 6.0, 0.0, 1.0, h, 0.5 * h2, 0.0, 0.0, 1.0, h, 0.0, 0.0, 0.0, 1.0);
    let shifted = |w: f64| a - Matrix4::identity() * math::exp(-w * h);
    let s = shifted(omega_obs);
    let phi = s * s * s * shifted(omega_rate);
    // observability matrix [C; CA; CA²; CA³], C = [1, 0, 0, 0]: C A^k = [1, kh, (kh)²/2, (kh)³/6]
    let row = |k: f64| {
        let x = k * h;
        nalgebra::RowVector4::new(1.0, x, 0.5 * x * x, x * x * x / 6.0)
    };
    let o = Matrix4::from_rows(&[row(0.0), row(1.0), row(2.0), row(3.0)]);
    let lp = phi * o.try_inverse().unwrap_or_else(Matrix4::zeros) * Vector4::new(0.0, 0.0, 0.0, 1.0);
    a.try_inverse().unwrap_or_else(Matrix4::zeros) * lp
}

/// The ESO's measurement update x̄ = x̂ + L e with the innovation e = y − q̂, per joint.
pub fn eso_correct(s: &Eso, l: &Vector4<f64>, e: &Vec2) -> Eso {
    Eso { q: s.q + e * l[0], v: s.v + e * l[1], sigma: s.sigma + e * l[2], dsigma: s.dsigma + e * l[3] }
}

/// The ESO's time update x̂⁺ = A x̄ + B ū over h, ū the model's acceleration under `tau`.
pub fn eso_predict(model: &ArmParameters, x: &Eso, tau: &Vec2, h: f64) -> Eso {
    let acc = model_acceleration(model, &x.q, &x.v, tau) + x.sigma;
    let ds = x.dsigma;
    Eso {
        q: x.q + x.v * h + acc * (0.5 * h * h) + ds * (h * h * h / 6.0),
        v: x.v + acc * h + ds * (0.5 * h * h),
        sigma: x.sigma + ds * h,
        dsigma: ds,
    }
}

/// Law 2 at a communication point: at t_k each hypothesis's ESO takes its measurement update
/// with q(t_k), and the timing detector q(t_k); the torque (plus the detector's probe) from the
/// active one (its
/// corrected estimate under Gauss–Seidel, its one-step prediction and the reference at t_k+1
/// under Jacobi); each ESO's time update with its own hypothesis's torque over [t_k, t_k+1];
/// then the estimator with the active one's. On Err nothing is changed.
pub fn act(inputs: &LawInputs, outputs: LawOutputs, action: Action) -> Result<(), String> {
    match action {
        Action::Initialize => initialize(inputs, outputs),
        Action::Step { t, h } => step(inputs, outputs, t, h),
    }
}

/// The parameter box of the inputs' nominal model, range and disturbance model.
fn parameter_box(inputs: &LawInputs) -> ParameterBox {
    ParameterBox::new(inputs.nominal, inputs.adapt.range, inputs.adapt.disturbance_omega != 0.0)
}

/// The state at t0: both ESOs at rest at q(t0), θ̂ = θ0, and τ(t0) from it.
fn initialize(inputs: &LawInputs, outputs: LawOutputs) -> Result<(), String> {
    let g = inputs.sampled_gains.at(0.0);
    let bounds = parameter_box(inputs);
    let theta0 = start_theta(inputs, &bounds);
    let state = SampledState::new(*inputs.q, theta0, &bounds.p0(), g.delay_steps);
    let z = Vec2::zeros();
    let tau =
        sampled_torque(&theta_params(&theta0), &g, (inputs.q, &z, &z), inputs.options, inputs.reference);
    nonfinite("tau", &tau)?;
    (*outputs.sampled, *outputs.tau, *outputs.observer) = (state, tau, ObserverEstimate::new(*inputs.q));
    Ok(())
}

/// One step [t, t+h] of the ESOs, the detector, the torque and the estimator.
fn step(inputs: &LawInputs, outputs: LawOutputs, t: f64, h: f64) -> Result<(), String> {
    let mut st = *outputs.sampled;
    let elapsed = st.filter.count * h;
    let g = inputs.sampled_gains.at(elapsed);
    // the loop's model moves from the start model to the estimate with the gains
    let bounds = parameter_box(inputs);
    let f = inputs.sampled_gains.ramp(elapsed);
    let model = if f == 1.0 {
        theta_params(&st.theta)
    } else {
        let theta0 = start_theta(inputs, &bounds);
        theta_params(&(theta0 + (st.theta - theta0) * f))
    };
    // the limit-cycle monitor's back-offs so far
    let g = if st.chatter.backoffs > 0.0 {
        let k = st.chatter.factor();
        SampledGains { omega_obs: g.omega_obs * k, omega_c: g.omega_c * k, ..g }
    } else {
        g
    };
    // the rate state joins after the start-up ramp (during it σ carries the start model's
    // mismatch, whose rate says nothing about the disturbance), its pole moving from 1 (ω_r = 0:
    // the third-order ESO) to e^{−ω_r h} over RATE_RAMP: continuously, so that a master's time
    // round-off cannot move its entry by a step
    let g0 = &inputs.sampled_gains;
    let rate = ((elapsed - g0.ramp_start - g0.ramp_time) / RATE_RAMP).clamp(0.0, 1.0);
    let l = eso_gain_with_rate(h, g.omega_obs, g.omega_rate * rate);
    let deadline = inputs.sampled_gains.decision_deadline();
    let probe = st.timing.observe(inputs.q, elapsed, deadline, g.probe, h);
    // once the decision is final only the active hypothesis's ESO is run; the other keeps its
    // last estimate and is never read again
    let undecided = !st.timing.decided;
    let (run_now, run_delayed) = (undecided || !st.timing.delayed, undecided || st.timing.delayed);
    let correct = |x: &Eso| eso_correct(x, &l, &(inputs.q - x.q));
    let now = if run_now { correct(&st.eso[0]) } else { st.eso[0] };
    // Jacobi: the torque already on its way is the previous output
    let previous = *outputs.tau;
    let delayed_next =
        if run_delayed { eso_predict(&model, &correct(&st.eso[1]), &previous, h) } else { st.eso[1] };
    let (x, r) = if st.timing.delayed {
        (delayed_next, reference_ahead(inputs.reference, h))
    } else {
        (now, *inputs.reference)
    };
    // the held torque cancels σ's mean over the step: σ̂ + σ̇̂ h/2 (σ̂ itself without the rate state)
    let sigma = x.sigma + x.dsigma * (0.5 * h);
    let tau = sampled_torque(&model, &g, (&x.q, &x.v, &sigma), inputs.options, &r);
    let tau_max = inputs.options.tau_max;
    let tau = (tau + probe).map(|x| x.clamp(-tau_max, tau_max));
    st.eso = [if run_now { eso_predict(&model, &now, &tau, h) } else { now }, delayed_next];
    let applied = if st.timing.delayed { previous } else { tau };
    st.chatter.observe(&tau, h, inputs.sampled_gains.chatter_limit, f == 1.0);
    identify(inputs, &mut st, &bounds, &applied, t, h);
    let x = *st.active();
    nonfinite("tau", &tau)?;
    for e in &st.eso {
        nonfinite("q_hat", &e.q)?;
        nonfinite("qd_hat", &e.v)?;
        nonfinite("sigma_hat", &e.sigma)?;
    }
    *outputs.observer = ObserverEstimate { q_hat: x.q, qd_hat: x.v, sigma_hat: x.sigma };
    (*outputs.sampled, *outputs.tau) = (st, tau);
    Ok(())
}

/// The estimator's step: the identification data (q_k and the torque `applied` over
/// [t_k−1, t_k]) through the filter, then RLS while adaptation is on and the filter warm.
fn identify(
    inputs: &LawInputs,
    st: &mut SampledState,
    bounds: &ParameterBox,
    applied: &Vec2,
    t: f64,
    h: f64,
) {
    let adapt = inputs.adapt;
    let beta = math::exp(-adapt.omega_f * h);
    let (q2, dq, ddq, tau_f) = st.filter.update(inputs.q, beta);
    st.filter.applied = [*applied, st.filter.applied[0]];
    let warm = st.filter.count * adapt.omega_f * h >= 10.0;
    if adapt.adapt == 1 && t < adapt.until && warm && h > 0.0 {
        // the filter's sample is at t_k−1
        let wave = if adapt.disturbance_omega != 0.0 {
            math::sin_cos(adapt.disturbance_omega * (t - h))
        } else {
            (0.0, 0.0)
        };
        let y = regressor(q2, &(dq * (0.5 / h)), &(ddq * (1.0 / (h * h))), wave);
        let lambda = math::exp(-h / adapt.memory);
        rls_update(&mut st.theta, &mut st.p, &y, &tau_f, lambda, adapt, bounds);
    }
}
/// The start model θ0: `model_inertia_scale` × p_nom with the nominal friction, in the box.
fn start_theta(inputs: &LawInputs, bounds: &ParameterBox) -> Theta {
    let mut theta0 = params_theta(inputs.nominal, inputs.model_inertia_scale);
    bounds.project(&mut theta0);
    theta0
}

#[cfg(test)]
mod tests {
    use super::*;

    fn nominal_box() -> ParameterBox {
        ParameterBox::new(&ArmParameters::NOMINAL, 20.0, false)
    }

    #[test]
    fn projection_keeps_the_inertia_positive_definite() {
        let b = nominal_box();
        for raw in [
            [0.03, 0.003, 0.5, -0.5],
            [1e-9, 1e-9, 0.01, 0.01],
            [0.02, 0.002, -0.0069, 0.0069],
            [5.0, 5.0, 5.0, 5.0],
        ] {
            let mut th = Theta::from_column_slice(&[
                raw[0], raw[1], raw[2], raw[3], 0.5, 0.0, 0.7, 0.0, 0.0, 0.0, 0.0, 0.0,
            ]);
            b.project(&mut th);
            assert!(
                th[0] * th[1] - th[2] * th[2] - th[3] * th[3] >= PD_MARGIN * th[0] * th[1] * (1.0 - 1e-12)
            );
            assert!((0..NTHETA).all(|j| th[j] >= b.lo[j] && th[j] <= b.hi[j]));
            theta_params(&th).validate().unwrap();
        }
        // the true parameters and the inertia scenarios ×0.5 … ×2 are inside and untouched
        for s in [0.5, 0.7, 1.0, 2.0] {
            let t = params_theta(&ArmParameters::TRUE, s);
            let mut u = t;
            b.project(&mut u);
            assert_eq!(t, u, "scale {s}");
        }
    }

    #[test]
    fn rls_converges_and_holds_without_excitation() {
        const N_STEPS: usize = 20000;
        let truth = params_theta(&ArmParameters::TRUE, 1.0);
        let b = nominal_box();
        let p0 = b.p0();
        let opts = AdaptOptions { adapt: 1, ..AdaptOptions::DEFAULT };
        let mut th = params_theta(&ArmParameters::NOMINAL, 0.2);
        let mut p = Cov::from_diagonal(&p0);
        let lambda = math::exp(-1e-3f64 / opts.memory);
        for k in 0..N_STEPS {
            let t = k as f64 * 1e-3;
            let w = 2.0 * std::f64::consts::PI;
            let q2 = math::sin(w * t);
            let v = Vec2::new(w * math::cos(w * t), w * math::cos(1.3 * w * t));
            let a = Vec2::new(-w * w * math::sin(w * t), -1.3 * w * w * math::sin(1.3 * w * t));
            let y = regressor(q2, &v, &a, (0.0, 0.0));
            rls_update(&mut th, &mut p, &y, &(y * truth), lambda, &opts, &b);
        }
        assert!((th - truth).amax() < 1e-5, "{:?}", th - truth);
        // zero excitation: nothing changes, bit for bit, however long
        let (th1, p1) = (th, p);
        for _ in 0..100_000 {
            let y = regressor(0.3, &Vec2::zeros(), &Vec2::zeros(), (0.0, 0.0));
            assert!(!rls_update(&mut th, &mut p, &y, &Vec2::new(0.2, 0.1), lambda, &opts, &b));
        }
        assert_eq!((th, p), (th1, p1));
    }

    #[test]
    fn start_up_ramp_runs_from_zero_to_one() {
        let g = SampledGains {
            omega_obs: 400.0,
            omega_c: 60.0,
            delay_steps: 0,
            omega_obs0: 100.0,
            omega_c0: 6.0,
            ramp_start: 1.0,
            ramp_time: 0.5,
            probe: 0.0,
            omega_rate: 0.0,
            chatter_limit: 0.0,
        };
        assert_eq!(
            [g.ramp(0.0), g.ramp(1.0), g.ramp(1.25), g.ramp(1.5), g.ramp(9.0)],
            [0.0, 0.0, 0.5, 1.0, 1.0]
        );
        assert_eq!((g.at(0.3).omega_obs, g.at(0.3).omega_c), (100.0, 6.0));
        assert_eq!((g.at(1.25).omega_obs, g.at(1.25).omega_c), (250.0, 33.0));
        assert_eq!(g.at(2.0), g);
        // no start-up phase: the final gains (and the estimate) from the first step
        let none = SampledGains { ramp_start: 0.0, ramp_time: 0.0, ..g };
        assert_eq!(none.ramp(0.0), 1.0);
    }

    #[test]
    fn the_rate_state_places_its_poles_and_is_off_at_zero() {
        let (h, w, wr) = (1e-3, 392.2, 60.0);
        let l = eso_gain_with_rate(h, w, wr);
        let (h2, h3) = (h * h, h * h * h);
        let a = Matrix4::new(
            1.0,
            h,
            0.5 * h2,
            h3 / 6.0,
            0.0,
            1.0,
            h,
            0.5 * h2,
            0.0,
            0.0,
            1.0,
            h,
            0.0,
            0.0,
            0.0,
            1.0,
        );
        let c = nalgebra::RowVector4::new(1.0, 0.0, 0.0, 0.0);
        let cl = a - a * l * c;
        let (b, br) = (math::exp(-w * h), math::exp(-wr * h));
        // the characteristic polynomial (z − β)³ (z − β_r) vanishes at each pole
        for z in [b, br] {
            let det = (cl - Matrix4::identity() * z).determinant();
            assert!(det.abs() < 1e-12, "det(cl - {z}) = {det}");
        }
        assert!((cl.trace() - (3.0 * b + br)).abs() < 1e-9);
        let l3 = eso_gain(h, w);
        assert_eq!(eso_gain_with_rate(h, w, 0.0), Vector4::new(l3[0], l3[1], l3[2], 0.0));
    }

    #[test]
    fn the_monitor_backs_off_on_a_limit_cycle_only_and_at_most_three_times() {
        let h = 1e-3;
        let smooth = |k: usize| Vec2::new(3.0 * math::sin(k as f64 * h * 6.0), 1.0);
        let cycle = |k: usize| smooth(k) + Vec2::new(if k % 4 < 2 { 8.0 } else { -8.0 }, 0.0);
        let mut m = ChatterMonitor::default();
        for k in 0..10_000 {
            m.observe(&smooth(k), h, 5.0, true);
        }
        assert_eq!(m.backoffs, 0.0, "a smooth torque");
        let mut first = None;
        for k in 0..2_000 {
            m.observe(&cycle(k), h, 5.0, k >= 500);
            if m.backoffs > 0.0 && first.is_none() {
                first = Some(k);
            }
        }
        // not while not watched, within about a window once watched; then once per window, ≤ 3
        assert!(first.is_some_and(|k| (500..600).contains(&k)), "{first:?}");
        assert_eq!(m.backoffs, MAX_BACKOFFS);
        assert!((m.factor() - 0.343).abs() < 1e-12);
        let mut off = ChatterMonitor::default();
        for k in 0..2_000 {
            off.observe(&cycle(k), h, 0.0, true);
        }
        assert_eq!(off.backoffs, 0.0, "limit 0 is off");
    }

    #[test]
    fn eso_gain_places_the_poles() {
        let (h, w) = (1e-3, 300.0);
        let l = eso_gain(h, w);
        let a = Matrix3::new(1.0, h, 0.5 * h * h, 0.0, 1.0, h, 0.0, 0.0, 1.0);
        let c = nalgebra::RowVector3::new(1.0, 0.0, 0.0);
        let cl = a - a * l * c;
        let beta = math::exp(-w * h);
        // (z − β)³: trace 3β, det β³
        assert!((cl.trace() - 3.0 * beta).abs() < 1e-9 && (cl.determinant() - beta.powi(3)).abs() < 1e-9);
    }
}
