//! FMI 3.0 Model Exchange on the shared state machine: fmi3UpdateDiscreteStates is
//! fmi2NewDiscreteStates with FMI 3.0's outputs, and the partial derivatives take FMI 3.0 value
//! references (arrays: nSeed and nSensitivity count elements). Directional derivatives are
//! `J·seed`, adjoint derivatives `Jᵀ·seed`, both from the model's one Jacobian.

use super::model_exchange::EventInfo;
use super::{F, Instance, Num, Outcome};
use crate::fmi::fmi3::function::Fmi3Function as F3;
use crate::fmi::fmi3::variables::TIME_VALUE_REFERENCE;
use crate::fmi::model::{BaseType, ModelExchange};
use crate::fmi::status::Status;

/// The outputs of fmi3UpdateDiscreteStates.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DiscreteStatesUpdate {
    pub discrete_states_need_update: bool,
    pub terminate_simulation: bool,
    pub nominals_of_continuous_states_changed: bool,
    pub values_of_continuous_states_changed: bool,
    pub next_event_time_defined: bool,
    pub next_event_time: f64,
}

/// Which side of a partial derivative a value reference is on.
#[derive(Clone, Copy, PartialEq)]
enum Side {
    Unknown,
    Known,
}

impl<M: ModelExchange> Instance<M> {
    /// fmi3UpdateDiscreteStates: Event Mode. One call reaches the consistent discrete state;
    /// no time events.
    pub fn update_discrete_states(&mut self, out: &mut DiscreteStatesUpdate) -> Status {
        let mut info = EventInfo::default();
        let status = self.new_discrete_states(&mut info);
        if status == Status::Ok {
            *out = DiscreteStatesUpdate {
                discrete_states_need_update: info.new_discrete_states_needed,
                terminate_simulation: info.terminate_simulation,
                nominals_of_continuous_states_changed: info.nominals_of_continuous_states_changed,
                values_of_continuous_states_changed: info.values_of_continuous_states_changed,
                next_event_time_defined: info.next_event_time_defined,
                next_event_time: info.next_event_time,
            };
        }
        status
    }

    /// The FMI 2.0 Real value references of the elements of `vrs`, each of which must be an
    /// unknown (a state derivative or an output) or a known (a continuous state or an input).
    fn partial_elements(&self, vrs: &[u32], side: Side) -> Result<Vec<u32>, String> {
        let what = match side {
            Side::Unknown => "an unknown (a state derivative or an output)",
            Side::Known => "a known (a continuous state or an input)",
        };
        let mut all = Vec::new();
        for &vr in vrs {
            if vr == TIME_VALUE_REFERENCE {
                return Err(format!("value reference 0 (\"time\") is not {what}"));
            }
            let slot = self.fmi3_slot(vr, BaseType::Real)?;
            // The model checks membership by FMI 2.0 value reference; an empty other side
            // makes it a pure check.
            let zeros = vec![0.0; slot.elements.len()];
            let checked = match side {
                Side::Unknown => {
                    self.model.directional_derivative(&slot.elements, &[], &[], &mut vec![0.0; zeros.len()])
                }
                Side::Known => self.model.directional_derivative(&[], &slot.elements, &zeros, &mut []),
            };
            checked.map_err(|_| format!("value reference {vr} (\"{}\") is not {what}", slot.name))?;
            all.extend_from_slice(&slot.elements);
        }
        Ok(all)
    }

    /// The checks common to both partial derivatives: state, references, lengths, finite seed.
    fn check_partial(
        &mut self,
        function: F3,
        (unknowns, knowns): (&[u32], &[u32]),
        (n_seed, n_sensitivity): (usize, usize),
        seed: &[f64],
    ) -> Result<(Vec<u32>, Vec<u32>), String> {
        self.check(function)?;
        let rows = self.partial_elements(unknowns, Side::Unknown)?;
        let cols = self.partial_elements(knowns, Side::Known)?;
        let (seed_side, sensitivity_side) = match function {
            F3::GetAdjointDerivative => ((rows.len(), "unknowns"), (cols.len(), "knowns")),
            _ => ((cols.len(), "knowns"), (rows.len(), "unknowns")),
        };
        if n_seed != seed_side.0 {
            return Err(format!("nSeed = {n_seed}, but the {} hold {} values", seed_side.1, seed_side.0));
        }
        if n_sensitivity != sensitivity_side.0 {
            return Err(format!(
                "nSensitivity = {n_sensitivity}, but the {} hold {} values",
                sensitivity_side.1, sensitivity_side.0
            ));
        }
        if let Some(i) = seed.iter().position(|v| !v.is_finite()) {
            return Err(format!("seed[{i}] = {} is not finite", Num(seed[i])));
        }
        self.refresh_if_initializing()?;
        Ok((rows, cols))
    }

    /// fmi3GetDirectionalDerivative of a Model Exchange instance: `sensitivity = J·seed`.
    pub fn get_directional_derivative_fmi3(
        &mut self,
        unknowns: &[u32],
        knowns: &[u32],
        seed: &[f64],
        sensitivity: &mut [f64],
    ) -> Status {
        let function = F3::GetDirectionalDerivative;
        let outcome = (|| -> Outcome {
            let lengths = (seed.len(), sensitivity.len());
            let (rows, cols) = self.check_partial(function, (unknowns, knowns), lengths, seed)?;
            self.model.directional_derivative(&rows, &cols, seed, sensitivity)
        })();
        self.finish(F::GetDirectionalDerivative, outcome)
    }

    /// fmi3GetAdjointDerivative of a Model Exchange instance: `sensitivity = Jᵀ·seed`, with
    /// the Jacobian's columns read as directional derivatives along each known.
    pub fn get_adjoint_derivative(
        &mut self,
        unknowns: &[u32],
        knowns: &[u32],
        seed: &[f64],
        sensitivity: &mut [f64],
    ) -> Status {
        let function = F3::GetAdjointDerivative;
        let outcome = (|| -> Outcome {
            let lengths = (seed.len(), sensitivity.len());
            let (rows, cols) = self.check_partial(function, (unknowns, knowns), lengths, seed)?;
            let mut column = vec![0.0; rows.len()];
            for (out, &known) in sensitivity.iter_mut().zip(&cols) {
                self.model.directional_derivative(&rows, &[known], &[1.0], &mut column)?;
                *out = column.iter().zip(seed).map(|(j, s)| j * s).sum();
            }
            Ok(())
        })();
        self.finish(function, outcome)
    }
}
