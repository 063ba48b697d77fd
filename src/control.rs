//! The paper's controllers and observer: sig (eq. 5), the high-gain observer (eq. 22), the
//! output-feedback finite-time controller OFTC (eq. 23) and the finite-time state-feedback
//! baseline FIDC (eq. 25). G0 = 0 throughout (planar arm).
//!
//! All of it works on fixed-size nalgebra types and allocates nothing (only `Err` paths format
//! a message).

use crate::dynamics::{Inertia, ArmParameters, Vec2, sgn};

/// Recommended `max_substep` of [`HighGainObserver::advanced`]: the observer's poles are at
/// |λ| = √h2/ε = 100 rad/s for the paper's gains, so RK4 at 1e-4 s (|λ|h = 0.01) is accurate
/// far below the estimation error: against the matrix-exponential solution (tests/physics.rs)
/// the error after 50 ms is ≈ 6e-10 rad/s on estimates of order 10 rad/s.
pub const OBSERVER_MAX_SUBSTEP: f64 = 1e-4;

/// sig^α(x) = sgn(x)|x|^α (eq. 5)
#[inline]
pub fn sig(x: f64, alpha: f64) -> f64 {
    sgn(x) * x.abs().powf(alpha)
}

/// sig^α applied elementwise (eq. 5)
#[inline]
pub fn sig_vec(x: &Vec2, alpha: f64) -> Vec2 {
    Vec2::new(sig(x[0], alpha), sig(x[1], alpha))
}

/// Desired trajectory q_d with its first two derivatives.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reference {
    pub q: Vec2,
    pub qd: Vec2,
    pub qdd: Vec2,
}

impl Reference {
    /// The paper's reference q_d1 = q_d2 = sin(2πt).
    pub fn paper(t: f64) -> Self {
        const W: f64 = 2.0 * std::f64::consts::PI;
        let (s, c) = (W * t).sin_cos();
        Reference {
            q: Vec2::new(s, s),
            qd: Vec2::new(W * c, W * c),
            qdd: Vec2::new(-W * W * s, -W * W * s),
        }
    }
}

/// Diagonal gains Kp = diag(kp), Kd = diag(kd) and the exponent α1 (α2 = 2α1/(α1+1)).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FiniteTimeGains {
    pub kp: Vec2,
    pub kd: Vec2,
    pub alpha1: f64,
}

impl FiniteTimeGains {
    /// OFTC gains of section 4: Kp = diag(100, 100), Kd = diag(50, 50), α1 = 0.8.
    pub const OFTC_PAPER: Self = FiniteTimeGains {
        kp: Vec2::new(100.0, 100.0),
        kd: Vec2::new(50.0, 50.0),
        alpha1: 0.8,
    };

    /// FIDC gains of section 4: Kp = diag(1000, 1000), Kd = diag(500, 500), α1 = 0.7.
    pub const FIDC_PAPER: Self = FiniteTimeGains {
        kp: Vec2::new(1000.0, 1000.0),
        kd: Vec2::new(500.0, 500.0),
        alpha1: 0.7,
    };

    /// α2 = 2α1/(α1+1)
    #[inline]
    pub fn alpha2(&self) -> f64 {
        2.0 * self.alpha1 / (self.alpha1 + 1.0)
    }

    /// −Kp sig^α1(e) − Kd sig^α2(ė): the finite-time feedback term of eqs. (7), (23), (25).
    #[inline]
    fn feedback(&self, e: &Vec2, ed: &Vec2) -> Vec2 {
        let alpha2 = self.alpha2();
        -self.kp.component_mul(&sig_vec(e, self.alpha1))
            - self.kd.component_mul(&sig_vec(ed, alpha2))
    }
}

/// eq. (23): τ = −Kp sig^α1(q − q_d) − Kd sig^α2(qd_hat − q̇_d) + M0(q) q̈_d + C0(q, q̇_d) q̇_d
/// (G0 = 0). No friction compensation, as printed.
pub fn oftc_torque(
    nominal: &ArmParameters,
    gains: &FiniteTimeGains,
    q: &Vec2,
    qd_hat: &Vec2,
    r: &Reference,
) -> Vec2 {
    oftc_torque_m(&nominal.inertia(q[1]), gains, q, qd_hat, r)
}

/// [`oftc_torque`] with M0(q) already evaluated (shared with the observer step).
#[inline]
pub(crate) fn oftc_torque_m(m0: &Inertia, gains: &FiniteTimeGains, q: &Vec2, qd_hat: &Vec2, r: &Reference) -> Vec2 {
    gains.feedback(&(q - r.q), &(qd_hat - r.qd)) + m0.mul(&r.qdd) + m0.coriolis(&r.qd, &r.qd)
}

/// eq. (25): τ = M0(q)[q̈_d − Kp sig^α1(e) − Kd sig^α2(ė)] + C0(q, q̇) q̇ + F0(q̇)
pub fn fidc_torque(
    nominal: &ArmParameters,
    gains: &FiniteTimeGains,
    q: &Vec2,
    qd: &Vec2,
    r: &Reference,
) -> Vec2 {
    let m0 = nominal.inertia(q[1]);
    let v = r.qdd + gains.feedback(&(q - r.q), &(qd - r.qd));
    m0.mul(&v) + m0.coriolis(qd, qd) + nominal.friction(qd)
}

/// Observer gains h1, h2 (Hurwitz: s² + h1 s + h2) and the small parameter ε of eq. (22).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObserverGains {
    pub h1: f64,
    pub h2: f64,
    pub epsilon: f64,
}

impl ObserverGains {
    /// Section 4: h1 = h2 = 1, ε = 0.01.
    pub const PAPER: Self = ObserverGains {
        h1: 1.0,
        h2: 1.0,
        epsilon: 0.01,
    };
}

/// High-gain observer eq. (22) as read in paper.md. q_hat = p̂1, qd_hat = p̂2.
///
/// ```text
/// dp̂1/dt = p̂2 + (h1/ε)(q − p̂1)
/// dp̂2/dt = H + (h2/ε²)(q − p̂1),   H = M0(q)⁻¹ [τ − C0(q, p̂2) p̂2 (− F0(p̂2) in the friction variant)]
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HighGainObserver {
    pub q_hat: Vec2,
    pub qd_hat: Vec2,
}

/// What is constant over one observer step: q (held) and through it M0(q)⁻¹ and b0(q).
struct ObserverStep<'a> {
    nominal: &'a ArmParameters,
    friction: bool,
    q: Vec2,
    tau: Vec2,
    // M0(q)⁻¹ = [[i11, i12], [i12, i22]]
    i11: f64,
    i12: f64,
    i22: f64,
    b: f64,
    k1: f64,
    k2: f64,
}

impl<'a> ObserverStep<'a> {
    fn new(
        nominal: &'a ArmParameters,
        gains: &ObserverGains,
        friction: bool,
        q: &Vec2,
        tau: &Vec2,
    ) -> Self {
        Self::with_inertia(&nominal.inertia(q[1]), nominal, gains, friction, q, tau)
    }

    /// [`ObserverStep::new`] with M0(q) already evaluated.
    #[inline]
    fn with_inertia(m: &Inertia, nominal: &'a ArmParameters, gains: &ObserverGains, friction: bool, q: &Vec2, tau: &Vec2) -> Self {
        let inv_det = 1.0 / m.det();
        ObserverStep {
            nominal,
            friction,
            q: *q,
            tau: *tau,
            i11: m.m22 * inv_det,
            i12: -m.m12 * inv_det,
            i22: m.m11 * inv_det,
            b: m.b,
            k1: gains.h1 / gains.epsilon,
            k2: gains.h2 / (gains.epsilon * gains.epsilon),
        }
    }

    /// Right-hand side of eq. (22) at (p̂1, p̂2).
    #[inline]
    fn rhs(&self, p1: &Vec2, p2: &Vec2) -> (Vec2, Vec2) {
        let e = self.q - p1;
        // τ − C0(q, p̂2) p̂2 with C(q, v) v = [−b v2 (2 v1 + v2), b v1²]
        let mut r = Vec2::new(
            self.tau[0] + self.b * p2[1] * (2.0 * p2[0] + p2[1]),
            self.tau[1] - self.b * p2[0] * p2[0],
        );
        if self.friction {
            r -= self.nominal.friction(p2);
        }
        let h = Vec2::new(
            self.i11 * r[0] + self.i12 * r[1],
            self.i12 * r[0] + self.i22 * r[1],
        );
        (p2 + e * self.k1, h + e * self.k2)
    }
}

impl HighGainObserver {
    /// p̂1 = q0, p̂2 = 0
    pub fn new(q0: Vec2) -> Self {
        HighGainObserver {
            q_hat: q0,
            qd_hat: Vec2::zeros(),
        }
    }

    /// The observer's time derivative (dp̂1/dt, dp̂2/dt) for measured q and torque tau.
    pub fn derivative(
        &self,
        nominal: &ArmParameters,
        gains: &ObserverGains,
        friction: bool,
        q: &Vec2,
        tau: &Vec2,
    ) -> (Vec2, Vec2) {
        ObserverStep::new(nominal, gains, friction, q, tau).rhs(&self.q_hat, &self.qd_hat)
    }

    /// Integrates the observer over a step of length h with the measured q and the control
    /// torque tau both held constant (sampled-data semantics), `ceil(h/max_substep)` equal
    /// classic RK4 substeps. With `friction` true, H also subtracts F0(p̂2).
    /// Pure: returns the new observer; Err(reason) if non-finite (or if h < 0,
    /// max_substep ≤ 0, or an input is non-finite).
    #[allow(clippy::too_many_arguments)]
    pub fn advanced(
        &self,
        nominal: &ArmParameters,
        gains: &ObserverGains,
        friction: bool,
        q: &Vec2,
        tau: &Vec2,
        h: f64,
        max_substep: f64,
    ) -> Result<Self, String> {
        self.advanced_m(&nominal.inertia(q[1]), nominal, gains, friction, q, tau, h, max_substep)
    }

    /// [`Self::advanced`] with M0(q) already evaluated (shared with the torque).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn advanced_m(
        &self,
        m: &Inertia,
        nominal: &ArmParameters,
        gains: &ObserverGains,
        friction: bool,
        q: &Vec2,
        tau: &Vec2,
        h: f64,
        max_substep: f64,
    ) -> Result<Self, String> {
        let n = observer_substeps(q, tau, h, max_substep)?;
        let hs = h / n;
        let step = ObserverStep::with_inertia(m, nominal, gains, friction, q, tau);
        let (mut p1, mut p2) = (self.q_hat, self.qd_hat);
        let half = 0.5 * hs;
        let sixth = hs / 6.0;
        for _ in 0..n as usize {
            let (k1a, k1b) = step.rhs(&p1, &p2);
            let (k2a, k2b) = step.rhs(&(p1 + k1a * half), &(p2 + k1b * half));
            let (k3a, k3b) = step.rhs(&(p1 + k2a * half), &(p2 + k2b * half));
            let (k4a, k4b) = step.rhs(&(p1 + k3a * hs), &(p2 + k3b * hs));
            p1 += (k1a + (k2a + k3a) * 2.0 + k4a) * sixth;
            p2 += (k1b + (k2b + k3b) * 2.0 + k4b) * sixth;
        }
        if p1.iter().chain(p2.iter()).all(|x| x.is_finite()) {
            Ok(HighGainObserver {
                q_hat: p1,
                qd_hat: p2,
            })
        } else {
            Err(format!(
                "observer state is not finite: q_hat = [{}, {}], qd_hat = [{}, {}]",
                p1[0], p1[1], p2[0], p2[1]
            ))
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Beyond the paper (issue 5): an extended high-gain observer, friction compensation and
// saturation against peaking. None of this is used with OftcController's default parameters,
// which run exactly the code above (eqs. (22), (23)).
// ---------------------------------------------------------------------------------------------

/// Options of the output-feedback law beyond eq. (23). [`OftcOptions::PAPER`] is eq. (23).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OftcOptions {
    /// Add the nominal friction F0(v) at the (saturated) velocity estimate v to τ.
    pub friction_compensation: bool,
    /// |p̂2_i| used by the control law is clamped to this (rad/s).
    pub qd_hat_max: f64,
    /// |σ̂_i| used by the control law is clamped to this (rad/s²).
    pub sigma_hat_max: f64,
    /// |τ_i| is clamped to this (N·m).
    pub tau_max: f64,
}

impl OftcOptions {
    /// eq. (23): no compensation, saturation limits that never act (the FMU's defaults).
    pub const PAPER: Self = OftcOptions {
        friction_compensation: false,
        qd_hat_max: 1e6,
        sigma_hat_max: 1e9,
        tau_max: 1e9,
    };
}

#[inline]
fn clamp_vec(x: &Vec2, limit: f64) -> Vec2 {
    Vec2::new(x[0].clamp(-limit, limit), x[1].clamp(-limit, limit))
}

/// eq. (23) with the options of [`OftcOptions`] and, if `sigma_hat` is given, the extended
/// observer's disturbance cancellation:
///
/// ```text
/// v = sat(p̂2, qd_hat_max)
/// τ = sat( −Kp sig^α1(e) − Kd sig^α2(v − q̇_d) + M0 q̈_d + C0(q, q̇_d) q̇_d
///          [+ F0(v)] [− M0(q) sat(σ̂, sigma_hat_max)],  tau_max )
/// ```
pub fn oftc_torque_extended(
    nominal: &ArmParameters,
    gains: &FiniteTimeGains,
    options: &OftcOptions,
    q: &Vec2,
    qd_hat: &Vec2,
    sigma_hat: Option<&Vec2>,
    r: &Reference,
) -> Vec2 {
    let v = clamp_vec(qd_hat, options.qd_hat_max);
    let mut tau = oftc_torque(nominal, gains, q, &v, r);
    if options.friction_compensation {
        tau += nominal.friction(&v);
    }
    if let Some(s) = sigma_hat {
        tau -= nominal.inertia(q[1]).mul(&clamp_vec(s, options.sigma_hat_max));
    }
    clamp_vec(&tau, options.tau_max)
}

/// The nominal model with every inertial parameter multiplied by `scale` (friction unchanged).
pub fn scaled_inertia(nominal: &ArmParameters, scale: f64) -> ArmParameters {
    let p = nominal.p;
    ArmParameters {
        p: [p[0] * scale, p[1] * scale, p[2] * scale, p[3] * scale],
        fv: nominal.fv,
        fc: nominal.fc,
    }
}

/// Gains of the extended observer: s³ + h1 s² + h2 s + h3 Hurwitz (h1 h2 > h3 > 0);
/// (s + 1)³ is h1 = h2 = 3, h3 = 1 (critically damped, all poles at −1/ε).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExtendedObserverGains {
    pub h1: f64,
    pub h2: f64,
    pub h3: f64,
    pub epsilon: f64,
}

/// Checks the inputs of an observer step and returns its number of RK4 substeps.
fn observer_substeps(q: &Vec2, tau: &Vec2, h: f64, max_substep: f64) -> Result<f64, String> {
    if !h.is_finite() || h < 0.0 || max_substep.is_nan() || max_substep <= 0.0 {
        return Err(format!("invalid observer step: h = {h}, max_substep = {max_substep}"));
    }
    if !(q[0].is_finite() && q[1].is_finite() && tau[0].is_finite() && tau[1].is_finite()) {
        return Err(format!(
            "observer input is not finite: q = [{}, {}], tau = [{}, {}]",
            q[0], q[1], tau[0], tau[1]
        ));
    }
    crate::dynamics::substep_count(h, max_substep).map_err(|e| format!("observer: {e}"))
}

/// Khalil's extended high-gain observer: a third state σ̂ per joint estimates the lumped
/// uncertainty σ = q̈ − M0⁻¹[τ − C0 q̇ (− F0)] (model mismatch, friction, disturbance).
///
/// ```text
/// dp̂1/dt = p̂2 + (h1/ε)(q − p̂1)
/// dp̂2/dt = H + σ̂ + (h2/ε²)(q − p̂1),   H as in eq. (22) (− F0(p̂2) in the friction variant)
/// dσ̂/dt  = (h3/ε³)(q − p̂1)
/// p̂1(t0) = q(t0), p̂2(t0) = 0, σ̂(t0) = 0
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExtendedHighGainObserver {
    pub q_hat: Vec2,
    pub qd_hat: Vec2,
    pub sigma_hat: Vec2,
}

impl ExtendedHighGainObserver {
    pub fn new(q0: Vec2) -> Self {
        ExtendedHighGainObserver { q_hat: q0, qd_hat: Vec2::zeros(), sigma_hat: Vec2::zeros() }
    }

    /// Recommended RK4 substep: 0.05 ε / max(h1, √h2, ∛h3, 1).
    pub fn substep(gains: &ExtendedObserverGains) -> f64 {
        0.05 * gains.epsilon / gains.h1.max(gains.h2.sqrt()).max(gains.h3.cbrt()).max(1.0)
    }

    /// Integrates over [t, t+h] with q and τ held (sampled-data semantics), ceil(h/max_substep)
    /// equal RK4 substeps. Pure; Err if an input or the result is not finite.
    #[allow(clippy::too_many_arguments)]
    pub fn advanced(
        &self,
        nominal: &ArmParameters,
        gains: &ExtendedObserverGains,
        friction: bool,
        q: &Vec2,
        tau: &Vec2,
        h: f64,
        max_substep: f64,
    ) -> Result<Self, String> {
        let n = observer_substeps(q, tau, h, max_substep)?;
        let base = ObserverGains { h1: gains.h1, h2: gains.h2, epsilon: gains.epsilon };
        let step = ObserverStep::new(nominal, &base, friction, q, tau);
        let k3 = gains.h3 / (gains.epsilon * gains.epsilon * gains.epsilon);
        let rhs = |p1: &Vec2, p2: &Vec2, s: &Vec2| {
            let (d1, d2) = step.rhs(p1, p2);
            (d1, d2 + s, (q - p1) * k3)
        };
        let hs = h / n;
        let (half, sixth) = (0.5 * hs, hs / 6.0);
        let (mut p1, mut p2, mut s) = (self.q_hat, self.qd_hat, self.sigma_hat);
        for _ in 0..n as usize {
            let (a1, a2, a3) = rhs(&p1, &p2, &s);
            let (b1, b2, b3) = rhs(&(p1 + a1 * half), &(p2 + a2 * half), &(s + a3 * half));
            let (c1, c2, c3) = rhs(&(p1 + b1 * half), &(p2 + b2 * half), &(s + b3 * half));
            let (d1, d2, d3) = rhs(&(p1 + c1 * hs), &(p2 + c2 * hs), &(s + c3 * hs));
            p1 += (a1 + (b1 + c1) * 2.0 + d1) * sixth;
            p2 += (a2 + (b2 + c2) * 2.0 + d2) * sixth;
            s += (a3 + (b3 + c3) * 2.0 + d3) * sixth;
        }
        if p1.iter().chain(p2.iter()).chain(s.iter()).all(|x| x.is_finite()) {
            Ok(ExtendedHighGainObserver { q_hat: p1, qd_hat: p2, sigma_hat: s })
        } else {
            Err(format!(
                "observer state is not finite: q_hat = [{}, {}], qd_hat = [{}, {}], sigma_hat = [{}, {}]",
                p1[0], p1[1], p2[0], p2[1], s[0], s[1]
            ))
        }
    }
}
