//! The high-gain observers: the paper's eq. (22) and Khalil's extended one. Both integrate
//! over a communication step with q and τ held (sampled-data semantics) by the one RK4 of
//! [`integrate`], in substeps of [`observer_max_substep`] (the one rule) counted by
//! [`crate::dynamics::substep_count`] (the one count, shared with the plant).

use super::oftc::NominalAt;
use crate::dynamics::Vec2;
use crate::math;

/// Observer gains and the small parameter ε: h1, h2 of eq. (22) (s² + h1 s + h2 Hurwitz) and
/// h3 of the extended observer (s³ + h1 s² + h2 s + h3 Hurwitz: h1 h2 > h3 > 0; critically
/// damped (s + 1)³ is h1 = h2 = 3, h3 = 1). The paper's observer does not use h3.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct ObserverGains {
    pub h1: f64,
    pub h2: f64,
    pub h3: f64,
    pub epsilon: f64,
}

impl ObserverGains {
    /// Section 4: h1 = h2 = 1, ε = 0.01 (and h3 = 1, the FMU's default).
    pub const PAPER: Self = ObserverGains { h1: 1.0, h2: 1.0, h3: 1.0, epsilon: 0.01 };
}

/// The RK4 substep of every observer, the one rule: 0.05 ε / max(1, h1, √h2, ∛h3, …) over the
/// gains of the observer's order (`gains[k]` is h_{k+1}; at most three). By Fujiwara's bound
/// the error dynamics' poles have |λ| ≤ 2 max_k h_k^{1/k} / ε, so |λ|·substep ≤ 0.1.
pub fn observer_max_substep(epsilon: f64, gains: &[f64]) -> f64 {
    let roots: [fn(f64) -> f64; 3] = [|h| h, f64::sqrt, math::cbrt];
    let rate = gains.iter().zip(roots).fold(1.0f64, |rate, (&h, root)| rate.max(root(h)));
    0.05 * epsilon / rate
}

/// What is constant over one observer step: the nominal model at the held q, the torque τ,
/// and through them M0(q)⁻¹, b0(q) and the gains h1/ε, h2/ε², h3/ε³.
pub struct HeldInputs<'a> {
    model: NominalAt<'a>,
    friction: bool,
    tau: Vec2,
    // M0(q)⁻¹ = [[i11, i12], [i12, i22]]
    i11: f64,
    i12: f64,
    i22: f64,
    k1: f64,
    k2: f64,
    /// h3/ε³, used by the extended observer only
    k3: f64,
}

impl<'a> HeldInputs<'a> {
    /// With `friction` true, H also subtracts the nominal friction F0(p̂2).
    pub fn new(model: &NominalAt<'a>, gains: &ObserverGains, friction: bool, tau: &Vec2) -> Self {
        let m = &model.m;
        let inv_det = 1.0 / m.det();
        HeldInputs {
            model: *model,
            friction,
            tau: *tau,
            i11: m.m22 * inv_det,
            i12: -m.m12 * inv_det,
            i22: m.m11 * inv_det,
            k1: gains.h1 / gains.epsilon,
            k2: gains.h2 / (gains.epsilon * gains.epsilon),
            k3: gains.h3 / (gains.epsilon * gains.epsilon * gains.epsilon),
        }
    }

    /// Right-hand side of eq. (22) at (p̂1, p̂2).
    #[inline]
    fn rhs(&self, p1: &Vec2, p2: &Vec2) -> (Vec2, Vec2) {
        let e = self.model.q - p1;
        // τ − C0(q, p̂2) p̂2 with C(q, v) v = [−b v2 (2 v1 + v2), b v1²]
        let b = self.model.m.b;
        let mut r =
            Vec2::new(self.tau[0] + b * p2[1] * (2.0 * p2[0] + p2[1]), self.tau[1] - b * p2[0] * p2[0]);
        if self.friction {
            r -= self.model.params.friction(p2);
        }
        let h = Vec2::new(self.i11 * r[0] + self.i12 * r[1], self.i12 * r[0] + self.i22 * r[1]);
        (p2 + e * self.k1, h + e * self.k2)
    }
}

/// The estimates OftcController keeps, whatever its observer: p̂1, p̂2 and σ̂ (σ̂ stays 0 with
/// an observer that does not estimate it).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct ObserverEstimate {
    pub q_hat: Vec2,
    pub qd_hat: Vec2,
    pub sigma_hat: Vec2,
}

impl ObserverEstimate {
    /// p̂1 = q0, p̂2 = 0, σ̂ = 0
    pub fn new(q0: Vec2) -> Self {
        ObserverEstimate { q_hat: q0, qd_hat: Vec2::zeros(), sigma_hat: Vec2::zeros() }
    }
}

/// An observer OftcController can run. Each [`super::Law`] has one.
pub trait Observer: Copy {
    fn from_estimate(e: &ObserverEstimate) -> Self;
    fn estimate(&self) -> ObserverEstimate;
    /// p̂2, used by the control law.
    fn qd_hat(&self) -> &Vec2;
    /// σ̂ for the control law to cancel, if this observer estimates it.
    fn lumped_uncertainty(&self) -> Option<&Vec2>;
    /// The RK4 substep for these gains ([`observer_max_substep`] over the gains it uses).
    fn max_substep(gains: &ObserverGains) -> f64;
    /// Integrates over a step of length h with the held inputs, in the fewest equal RK4
    /// substeps no longer than `max_substep` ([`crate::dynamics::substep_count`]). Pure;
    /// Err(reason) if an input or the result is not finite, h < 0 or max_substep ≤ 0.
    fn advanced(&self, held: &HeldInputs, h: f64, max_substep: f64) -> Result<Self, String>;
}

/// x + k·a, componentwise.
#[inline(always)]
fn axpy<const N: usize>(x: &[Vec2; N], k: &[Vec2; N], a: f64) -> [Vec2; N] {
    std::array::from_fn(|j| x[j] + k[j] * a)
}

/// The one observer integrator: classic RK4 for x' = f(x) (autonomous: q and τ held) over h,
/// for an observer state of N vectors (p̂1, p̂2[, σ̂]).
#[inline(always)]
fn integrate<const N: usize>(
    x: [Vec2; N],
    held: &HeldInputs,
    h: f64,
    max_substep: f64,
    f: impl Fn(&[Vec2; N]) -> [Vec2; N],
) -> Result<[Vec2; N], String> {
    let q = &held.model.q;
    let tau = &held.tau;
    if !h.is_finite() || h < 0.0 || max_substep.is_nan() || max_substep <= 0.0 {
        return Err(format!("invalid observer step: h = {h}, max_substep = {max_substep}"));
    }
    if !(q[0].is_finite() && q[1].is_finite() && tau[0].is_finite() && tau[1].is_finite()) {
        return Err(format!(
            "observer input is not finite: q = [{}, {}], tau = [{}, {}]",
            q[0], q[1], tau[0], tau[1]
        ));
    }
    let n = crate::dynamics::substep_count(h, max_substep).map_err(|e| format!("observer: {e}"))?;
    let hs = h / n;
    let (half, sixth) = (0.5 * hs, hs / 6.0);
    let mut x = x;
    for _ in 0..n as usize {
        let k1 = f(&x);
        let k2 = f(&axpy(&x, &k1, half));
        let k3 = f(&axpy(&x, &k2, half));
        let k4 = f(&axpy(&x, &k3, hs));
        for j in 0..N {
            x[j] += (k1[j] + (k2[j] + k3[j]) * 2.0 + k4[j]) * sixth;
        }
    }
    if x.iter().all(|v| v[0].is_finite() && v[1].is_finite()) { Ok(x) } else { Err(not_finite(&x)) }
}

#[cold]
fn not_finite(x: &[Vec2]) -> String {
    const NAMES: [&str; 3] = ["q_hat", "qd_hat", "sigma_hat"];
    let parts: Vec<String> =
        x.iter().zip(NAMES).map(|(v, name)| format!("{name} = [{}, {}]", v[0], v[1])).collect();
    format!("observer state is not finite: {}", parts.join(", "))
}

/// High-gain observer eq. (22) as read in the paper. q_hat = p̂1, qd_hat = p̂2.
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

impl HighGainObserver {
    /// p̂1 = q0, p̂2 = 0
    pub fn new(q0: Vec2) -> Self {
        HighGainObserver { q_hat: q0, qd_hat: Vec2::zeros() }
    }

    /// The observer's time derivative (dp̂1/dt, dp̂2/dt) with the held inputs.
    pub fn derivative(&self, held: &HeldInputs) -> (Vec2, Vec2) {
        held.rhs(&self.q_hat, &self.qd_hat)
    }
}

impl Observer for HighGainObserver {
    fn from_estimate(e: &ObserverEstimate) -> Self {
        HighGainObserver { q_hat: e.q_hat, qd_hat: e.qd_hat }
    }

    fn estimate(&self) -> ObserverEstimate {
        ObserverEstimate { q_hat: self.q_hat, qd_hat: self.qd_hat, sigma_hat: Vec2::zeros() }
    }

    fn qd_hat(&self) -> &Vec2 {
        &self.qd_hat
    }

    fn lumped_uncertainty(&self) -> Option<&Vec2> {
        None
    }

    /// 0.05 ε / max(1, h1, √h2)
    fn max_substep(g: &ObserverGains) -> f64 {
        observer_max_substep(g.epsilon, &[g.h1, g.h2])
    }

    #[inline]
    fn advanced(&self, held: &HeldInputs, h: f64, max_substep: f64) -> Result<Self, String> {
        let [q_hat, qd_hat] = integrate([self.q_hat, self.qd_hat], held, h, max_substep, |[p1, p2]| {
            let (d1, d2) = held.rhs(p1, p2);
            [d1, d2]
        })?;
        Ok(HighGainObserver { q_hat, qd_hat })
    }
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
}

impl Observer for ExtendedHighGainObserver {
    fn from_estimate(e: &ObserverEstimate) -> Self {
        ExtendedHighGainObserver { q_hat: e.q_hat, qd_hat: e.qd_hat, sigma_hat: e.sigma_hat }
    }

    fn estimate(&self) -> ObserverEstimate {
        ObserverEstimate { q_hat: self.q_hat, qd_hat: self.qd_hat, sigma_hat: self.sigma_hat }
    }

    fn qd_hat(&self) -> &Vec2 {
        &self.qd_hat
    }

    fn lumped_uncertainty(&self) -> Option<&Vec2> {
        Some(&self.sigma_hat)
    }

    /// 0.05 ε / max(1, h1, √h2, ∛h3)
    fn max_substep(g: &ObserverGains) -> f64 {
        observer_max_substep(g.epsilon, &[g.h1, g.h2, g.h3])
    }

    #[inline]
    fn advanced(&self, held: &HeldInputs, h: f64, max_substep: f64) -> Result<Self, String> {
        let (q, k3) = (held.model.q, held.k3);
        let x = [self.q_hat, self.qd_hat, self.sigma_hat];
        let [q_hat, qd_hat, sigma_hat] = integrate(x, held, h, max_substep, |[p1, p2, s]| {
            let (d1, d2) = held.rhs(p1, p2);
            [d1, d2 + s, (q - p1) * k3]
        })?;
        Ok(ExtendedHighGainObserver { q_hat, qd_hat, sigma_hat })
    }
}
