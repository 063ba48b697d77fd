//! The laws of OftcController behind one interface: [`Law::act`] takes the controller's
//! parameters and inputs ([`LawInputs`]) and updates what it carries and outputs
//! ([`LawOutputs`]) at a communication point. Laws 0 and 1 are an observer type each, run
//! through the one torque [`oftc_torque`]; law 2 is the sampled-data law of [`super::sampled`].

use super::sampled::{self, AdaptOptions, SampledGains, SampledState};
use super::{
    ExtendedHighGainObserver, FiniteTimeGains, HeldInputs, HighGainObserver, NominalAt, Observer,
    ObserverEstimate, ObserverGains, OftcOptions, Reference, oftc_torque, scaled_inertia,
};
use crate::dynamics::nonfinite;
use crate::dynamics::{ArmParameters, Vec2};

/// Observer and control law of OftcController, selected by its Integer parameter `law`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(i32)]
pub enum Law {
    /// The paper: high-gain observer eq. (22) and OFTC eq. (23).
    Paper = 0,
    /// Khalil's extended high-gain observer; the law cancels its σ̂.
    Extended = 1,
    /// Sampled-data law: discrete ESO for the communication step, computed torque with
    /// online identification ([`super::sampled`]).
    Sampled = 2,
}

/// What the controller does at a communication point.
#[derive(Clone, Copy, Debug)]
pub enum Action {
    /// τ(t0) from the inputs (Initialization Mode).
    Initialize,
    /// τ(t) held over [t, t+h] and the estimates across the step.
    Step { t: f64, h: f64 },
}

/// What a law reads: the controller's parameters and its inputs now.
#[derive(Clone, Copy, Debug)]
pub struct LawInputs<'a> {
    /// The measured angles.
    pub q: &'a Vec2,
    pub reference: &'a Reference,
    pub gains: &'a FiniteTimeGains,
    pub observer_gains: &'a ObserverGains,
    pub observer_friction: bool,
    pub nominal: &'a ArmParameters,
    /// Scale s of the inertial parameters of the model terms.
    pub model_inertia_scale: f64,
    pub options: &'a OftcOptions,
    pub sampled_gains: &'a SampledGains,
    pub adapt: &'a AdaptOptions,
}

/// What a law carries from step to step and outputs; written only when the law succeeds.
#[derive(Debug)]
pub struct LawOutputs<'a> {
    /// The estimate every law reports: p̂1, p̂2 and σ̂.
    pub observer: &'a mut ObserverEstimate,
    /// The torque held over the coming step.
    pub tau: &'a mut Vec2,
    /// Law 2's state (untouched by the others).
    pub sampled: &'a mut SampledState,
}

impl Law {
    /// The law of the `law` parameter's value.
    pub fn from_parameter(law: i32) -> Result<Law, String> {
        match law {
            0 => Ok(Law::Paper),
            1 => Ok(Law::Extended),
            2 => Ok(Law::Sampled),
            _ => {
                Err(format!("law = {law} is not a law (0 = paper, 1 = extended observer, 2 = sampled-data)"))
            }
        }
    }

    /// The one place where the law selects code. On Err nothing is changed.
    pub fn act(self, inputs: &LawInputs, outputs: LawOutputs, action: Action) -> Result<(), String> {
        match self {
            Law::Paper => observer_law::<HighGainObserver>(inputs, outputs, action),
            Law::Extended => observer_law::<ExtendedHighGainObserver>(inputs, outputs, action),
            Law::Sampled => sampled::act(inputs, outputs, action),
        }
    }
}

/// Laws 0 and 1: τ from the estimate at t by the one torque [`oftc_torque`]; then, for a step,
/// the observer `O` across it with q and τ held.
#[inline]
fn observer_law<O: Observer>(inputs: &LawInputs, outputs: LawOutputs, action: Action) -> Result<(), String> {
    let model = scaled_inertia(inputs.nominal, inputs.model_inertia_scale);
    let at = NominalAt::new(&model, inputs.q);
    let observer = O::from_estimate(outputs.observer);
    let tau = oftc_torque(
        &at,
        inputs.gains,
        inputs.options,
        observer.qd_hat(),
        observer.lumped_uncertainty(),
        inputs.reference,
    );
    nonfinite("tau", &tau)?;
    if let Action::Step { h, .. } = action {
        let held = HeldInputs::new(&at, inputs.observer_gains, inputs.observer_friction, &tau);
        *outputs.observer = observer.advanced(&held, h, O::max_substep(inputs.observer_gains))?.estimate();
    }
    *outputs.tau = tau;
    Ok(())
}
