//! The output-feedback finite-time controller OFTC, eq. (23), with its options beyond the
//! paper (friction compensation, saturation against peaking, σ̂ cancellation).

use super::{FiniteTimeGains, Reference};
use crate::dynamics::{ArmParameters, Inertia, Vec2};

/// The controller's nominal model at the measured angles q: M0(q) and b0(q) from one
/// `sin_cos`, shared by the control law and the observer step.
#[derive(Clone, Copy, Debug)]
pub struct NominalAt<'a> {
    pub(crate) params: &'a ArmParameters,
    pub(crate) q: Vec2,
    pub(crate) m: Inertia,
}

impl<'a> NominalAt<'a> {
    pub fn new(params: &'a ArmParameters, q: &Vec2) -> Self {
        NominalAt { params, q: *q, m: params.inertia(q[1]) }
    }
}

/// Options of the output-feedback law beyond eq. (23). With [`OftcOptions::PAPER`] every one
/// is an exact no-op.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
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
    pub const PAPER: Self =
        OftcOptions { friction_compensation: false, qd_hat_max: 1e6, sigma_hat_max: 1e9, tau_max: 1e9 };
}

/// sat(x, limit) componentwise: x itself, bit for bit, where |x_i| ≤ limit.
#[inline]
fn saturate(x: &Vec2, limit: f64) -> Vec2 {
    Vec2::new(x[0].clamp(-limit, limit), x[1].clamp(-limit, limit))
}

/// The one OFTC torque: eq. (23) with the options of [`OftcOptions`] and, if the observer
/// estimates it, the cancellation of σ̂:
///
/// ```text
/// v = sat(p̂2, qd_hat_max)
/// τ = sat( −Kp sig^α1(q − q_d) − Kd sig^α2(v − q̇_d) + M0(q) q̈_d + C0(q, q̇_d) q̇_d
///          [+ F0(v)] [− M0(q) sat(σ̂, sigma_hat_max)],  tau_max )
/// ```
///
/// With [`OftcOptions::PAPER`], no σ̂ and limits that are not reached this is eq. (23) as
/// printed, bit for bit (G0 = 0, no friction compensation).
pub fn oftc_torque(
    model: &NominalAt,
    gains: &FiniteTimeGains,
    options: &OftcOptions,
    qd_hat: &Vec2,
    sigma_hat: Option<&Vec2>,
    r: &Reference,
) -> Vec2 {
    let m0 = &model.m;
    let v = saturate(qd_hat, options.qd_hat_max);
    let mut tau = gains.feedback(&(model.q - r.q), &(v - r.qd)) + m0.mul(&r.qdd) + m0.coriolis(&r.qd, &r.qd);
    if options.friction_compensation {
        tau += model.params.friction(&v);
    }
    if let Some(s) = sigma_hat {
        tau -= m0.mul(&saturate(s, options.sigma_hat_max));
    }
    saturate(&tau, options.tau_max)
}

/// The nominal model with every inertial parameter multiplied by `scale` (friction unchanged);
/// scale = 1 returns the same numbers exactly.
pub fn scaled_inertia(nominal: &ArmParameters, scale: f64) -> ArmParameters {
    let p = nominal.p;
    ArmParameters {
        p: [p[0] * scale, p[1] * scale, p[2] * scale, p[3] * scale],
        fv: nominal.fv,
        fc: nominal.fc,
    }
}
