//! The FMI 2.0 Model Exchange state machine (FMI 2.0.5, 3.2.3), beside the Co-Simulation one of
//! the parent module: Instantiated → Initialization Mode → Event Mode ⇄ Continuous-Time Mode →
//! Terminated, and Error. The common functions (get/set, FMU states, ...) are the parent's,
//! with the ME rows of their states; here are the ten ME functions and the ME form of
//! fmi2GetDirectionalDerivative. Each lists its allowed states; a call outside them, or on a
//! Co-Simulation instance, is rejected with the reason logged and puts the instance in Error.

use super::{CT, EV, F, INIT, Instance, Interface, Log, Num, Outcome};
use crate::fmi::model::{DiscreteUpdate, ModelExchange};
use crate::fmi::status::Status;

/// fmi2EventInfo as Rust values.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EventInfo {
    pub new_discrete_states_needed: bool,
    pub terminate_simulation: bool,
    pub nominals_of_continuous_states_changed: bool,
    pub values_of_continuous_states_changed: bool,
    pub next_event_time_defined: bool,
    pub next_event_time: f64,
}

impl<M: ModelExchange> Instance<M> {
    /// A fresh Model Exchange instance in Instantiated (fmi2Instantiate with fmi2ModelExchange).
    pub fn new_model_exchange(log: Log, logging_on: bool) -> Self {
        let mut inst = Instance::new(log, logging_on);
        inst.interface = Interface::ModelExchange;
        inst
    }

    /// Number of continuous states.
    pub fn number_of_states() -> usize {
        M::MODEL_EXCHANGE.map_or(0, |d| d.states.len())
    }

    /// Number of event indicators.
    pub fn number_of_event_indicators() -> usize {
        M::MODEL_EXCHANGE.map_or(0, |d| d.event_indicators.len())
    }

    fn check_length(what: &str, given: usize, expected: usize) -> Outcome {
        if given == expected {
            Ok(())
        } else {
            Err(format!("{what}: {given} given, this FMU has {expected}"))
        }
    }

    /// Reading in Initialization Mode computes the initial values first (as fmi2GetReal).
    pub(super) fn refresh_if_initializing(&mut self) -> Outcome {
        if self.state == INIT {
            self.refresh_initial_outputs()
                .map_err(|e| format!("the values of Initialization Mode cannot be computed: {e}"))?;
        }
        Ok(())
    }

    /// fmi2SetTime: Event Mode, Continuous-Time Mode.
    pub fn set_time(&mut self, t: f64) -> Status {
        let outcome = self.check(F::SetTime).and_then(|()| {
            if !t.is_finite() {
                return Err(format!("time {} is not finite", Num(t)));
            }
            self.model.set_time(t);
            self.time = t;
            Ok(())
        });
        self.finish(F::SetTime, outcome)
    }

    /// fmi2SetContinuousStates: Continuous-Time Mode.
    pub fn set_continuous_states(&mut self, x: &[f64]) -> Status {
        let outcome = self.check(F::SetContinuousStates).and_then(|()| {
            Self::check_length("continuous states", x.len(), Self::number_of_states())?;
            if let Some(i) = x.iter().position(|v| !v.is_finite()) {
                return Err(format!("continuous state x[{i}] = {} is not finite", x[i]));
            }
            // on a copy: a refused state changes nothing
            let mut next = self.model.clone();
            next.set_continuous_states(x)?;
            self.model = next;
            Ok(())
        });
        self.finish(F::SetContinuousStates, outcome)
    }

    /// fmi2GetContinuousStates: Initialization Mode, Event Mode, Continuous-Time Mode,
    /// Terminated, Error.
    pub fn get_continuous_states(&mut self, x: &mut [f64]) -> Status {
        let outcome = self.check(F::GetContinuousStates).and_then(|()| {
            Self::check_length("continuous states", x.len(), Self::number_of_states())?;
            self.refresh_if_initializing()?;
            self.model.continuous_states(x);
            Ok(())
        });
        self.finish(F::GetContinuousStates, outcome)
    }

    /// fmi2GetDerivatives: Event Mode, Continuous-Time Mode, Terminated, Error.
    pub fn get_derivatives(&mut self, dx: &mut [f64]) -> Status {
        let outcome = self.check(F::GetDerivatives).and_then(|()| {
            Self::check_length("derivatives", dx.len(), Self::number_of_states())?;
            // FMI 3.0 allows it in Initialization Mode too (FMI 2.0's check refuses it there).
            self.refresh_if_initializing()?;
            self.model.derivatives(dx).map_err(|e| format!("at t = {}: {e}", Num(self.time)))
        });
        self.finish(F::GetDerivatives, outcome)
    }

    /// fmi2GetEventIndicators: as [`Instance::get_continuous_states`].
    pub fn get_event_indicators(&mut self, z: &mut [f64]) -> Status {
        let outcome = self.check(F::GetEventIndicators).and_then(|()| {
            Self::check_length("event indicators", z.len(), Self::number_of_event_indicators())?;
            self.refresh_if_initializing()?;
            self.model.event_indicators(z);
            Ok(())
        });
        self.finish(F::GetEventIndicators, outcome)
    }

    /// fmi2GetNominalsOfContinuousStates: Instantiated, Event Mode, Continuous-Time Mode,
    /// Terminated, Error.
    pub fn get_nominals(&mut self, x: &mut [f64]) -> Status {
        let outcome = self.check(F::GetNominalsOfContinuousStates).and_then(|()| {
            Self::check_length("nominals", x.len(), Self::number_of_states())?;
            self.model.nominals(x);
            Ok(())
        });
        self.finish(F::GetNominalsOfContinuousStates, outcome)
    }

    /// fmi2EnterEventMode: Event Mode, Continuous-Time Mode.
    pub fn enter_event_mode(&mut self) -> Status {
        let outcome = self.check(F::EnterEventMode).map(|()| self.state = EV);
        self.finish(F::EnterEventMode, outcome)
    }

    /// fmi2NewDiscreteStates: Event Mode. One call reaches the consistent discrete state, so
    /// newDiscreteStatesNeeded is false; no time events.
    pub fn new_discrete_states(&mut self, info: &mut EventInfo) -> Status {
        let outcome = self.check(F::NewDiscreteStates).and_then(|()| {
            let before = self.model.describe_discrete_state();
            let mut next = self.model.clone();
            let DiscreteUpdate { values_changed, modes_changed } =
                next.update_discrete_states().map_err(|e| format!("at t = {}: {e}", Num(self.time)))?;
            self.model = next;
            *info = EventInfo { values_of_continuous_states_changed: values_changed, ..EventInfo::default() };
            if modes_changed || values_changed {
                let after = self.model.describe_discrete_state();
                let reset = if values_changed { ", continuous states reset" } else { "" };
                self.log_event(
                    F::NewDiscreteStates,
                    &format!("t = {}: {before} -> {after}{reset}", Num(self.time)),
                );
            }
            Ok(())
        });
        self.finish(F::NewDiscreteStates, outcome)
    }

    /// fmi2EnterContinuousTimeMode: Event Mode.
    pub fn enter_continuous_time_mode(&mut self) -> Status {
        let outcome = self.check(F::EnterContinuousTimeMode).map(|()| self.state = CT);
        self.finish(F::EnterContinuousTimeMode, outcome)
    }

    /// fmi2CompletedIntegratorStep: Continuous-Time Mode. No step events; the state must be
    /// one the derivatives can be computed at.
    pub fn completed_integrator_step(
        &mut self,
        enter_event_mode: &mut bool,
        terminate_simulation: &mut bool,
    ) -> Status {
        let outcome = self.check(F::CompletedIntegratorStep).and_then(|()| {
            let mut dx = vec![0.0; Self::number_of_states()];
            self.model.derivatives(&mut dx).map_err(|e| format!("at t = {}: {e}", Num(self.time)))?;
            *enter_event_mode = false;
            *terminate_simulation = false;
            Ok(())
        });
        self.finish(F::CompletedIntegratorStep, outcome)
    }

    /// fmi2GetDirectionalDerivative of a Model Exchange instance: Initialization Mode, Event
    /// Mode, Continuous-Time Mode, Terminated, Error. `out = J dv`.
    pub fn get_directional_derivative_me(
        &mut self,
        unknowns: &[u32],
        knowns: &[u32],
        dv: &[f64],
        out: &mut [f64],
    ) -> Status {
        let outcome = (|| {
            if self.interface == Interface::CoSimulation {
                // The Co-Simulation interface declares providesDirectionalDerivative="false".
                self.check(F::GetDirectionalDerivative)?;
                return Err("not supported in Co-Simulation (providesDirectionalDerivative is false in <CoSimulation>)".into());
            }
            self.check(F::GetDirectionalDerivative)?;
            if let Some(i) = dv.iter().position(|v| !v.is_finite()) {
                return Err(format!("dvKnown[{i}] = {} is not finite", dv[i]));
            }
            self.refresh_if_initializing()?;
            self.model.directional_derivative(unknowns, knowns, dv, out)
        })();
        self.finish(F::GetDirectionalDerivative, outcome)
    }
}
