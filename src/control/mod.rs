//! The paper's controllers and observers: sig (eq. 5), the high-gain observer (eq. 22) and
//! the extended one ([`observer`]), the output-feedback finite-time controller OFTC (eq. 23)
//! with its options beyond the paper ([`oftc`]) and the finite-time state-feedback baseline
//! FIDC (eq. 25). G0 = 0 throughout (planar arm).
//!
//! All of it works on fixed-size nalgebra types and allocates nothing (only `Err` paths format
//! a message).

pub mod law;
pub mod observer;
pub mod oftc;
pub mod sampled;

pub use law::{Action, Law, LawInputs, LawOutputs};
pub use observer::{
    ExtendedHighGainObserver, HeldInputs, HighGainObserver, Observer, ObserverEstimate, ObserverGains,
    observer_max_substep,
};
pub use oftc::{NominalAt, OftcOptions, oftc_torque, scaled_inertia};

use crate::dynamics::{ArmParameters, Vec2, sgn};
use crate::math;

/// sig^α(x) = sgn(x)|x|^α (eq. 5)
#[inline]
pub fn sig(x: f64, alpha: f64) -> f64 {
    sgn(x) * math::powf(x.abs(), alpha)
}

/// sig^α applied elementwise (eq. 5)
#[inline]
pub fn sig_vec(x: &Vec2, alpha: f64) -> Vec2 {
    Vec2::new(sig(x[0], alpha), sig(x[1], alpha))
}

/// Desired trajectory q_d with its first two derivatives.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Reference {
    pub q: Vec2,
    pub qd: Vec2,
    pub qdd: Vec2,
}

/// Diagonal gains Kp = diag(kp), Kd = diag(kd) and the exponent α1 (α2 = 2α1/(α1+1)).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct FiniteTimeGains {
    pub kp: Vec2,
    pub kd: Vec2,
    pub alpha1: f64,
}

impl FiniteTimeGains {
    /// OFTC gains of section 4: Kp = diag(100, 100), Kd = diag(50, 50), α1 = 0.8.
    pub const OFTC_PAPER: Self =
        FiniteTimeGains { kp: Vec2::new(100.0, 100.0), kd: Vec2::new(50.0, 50.0), alpha1: 0.8 };

    /// FIDC gains of section 4: Kp = diag(1000, 1000), Kd = diag(500, 500), α1 = 0.7.
    pub const FIDC_PAPER: Self =
        FiniteTimeGains { kp: Vec2::new(1000.0, 1000.0), kd: Vec2::new(500.0, 500.0), alpha1: 0.7 };

    /// α2 = 2α1/(α1+1)
    #[inline]
    pub fn alpha2(&self) -> f64 {
        2.0 * self.alpha1 / (self.alpha1 + 1.0)
    }

    /// −Kp sig^α1(e) − Kd sig^α2(ė): the finite-time feedback term of eqs. (7), (23), (25).
    #[inline]
    fn feedback(&self, e: &Vec2, ed: &Vec2) -> Vec2 {
        let alpha2 = self.alpha2();
        -self.kp.component_mul(&sig_vec(e, self.alpha1)) - self.kd.component_mul(&sig_vec(ed, alpha2))
    }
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
