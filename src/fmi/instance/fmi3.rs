//! The FMI 3.0 face of the one instance: the same state machine, model and checks, with FMI
//! 3.0's value references (arrays, `time` at 0), its typed get/set, fmi3EnterInitializationMode,
//! the outputs of fmi3DoStep, Scheduled Execution's clock and the refusals of what these FMUs
//! declare false. The shared methods of the parent serve the FMI 3.0 functions they
//! correspond to ([`Fmi3Function::counterpart`]); an FMI 3.0 instance logs and checks them
//! under their FMI 3.0 names and states.
//!
//! After fmi3Error an instance is in the Error state, as in FMI 2.0: what FMI 3.0.2 (2.3.1)
//! calls entering Terminated, with the model data of the last good state, so that an FMU state
//! taken then resumes where the rejected call found it.

use super::{Api, F, Instance, Interface, Log, Num, Outcome, State, checked_experiment, describe_experiment};
use crate::fmi::fmi3::function::Fmi3Function as F3;
use crate::fmi::fmi3::variables::{
    EVENT_INDICATORS_NAME, SAMPLE_CLOCK_NAME, TIME_VALUE_REFERENCE, event_indicators_value_reference,
    fmi3_variables, sample_clock_value_reference, type_name,
};
use crate::fmi::model::{Access, BaseType, Model, value_reference};
use crate::fmi::status::Status;

/// One FMI 3.0 variable as get/set need it.
pub(super) struct Fmi3Slot {
    pub(super) name: String,
    base: BaseType,
    /// The FMI 2.0 value reference (per base type) of each element, in element order.
    pub(super) elements: Vec<u32>,
}

/// FMI 3.0 value reference → variable; built once per FMI 3.0 instance.
#[derive(Default)]
pub struct Fmi3Table {
    /// Index = FMI 3.0 value reference; `None` for `time` (0).
    slots: Vec<Option<Fmi3Slot>>,
    /// Scheduled Execution's input clock, if the model has one.
    sample_clock: Option<u32>,
    /// Model Exchange's event indicators, the Float64 array `z`: (value reference, length).
    event_indicators: Option<(u32, usize)>,
}

impl Fmi3Table {
    fn of<M: Model>() -> Fmi3Table {
        let mut slots = vec![None];
        for v in fmi3_variables::<M>() {
            let base = v.declaration::<M>().base_type();
            let elements = v.elements.iter().map(|&i| value_reference(M::VARIABLES, i)).collect();
            slots.push(Some(Fmi3Slot { name: v.name, base, elements }));
        }
        let sample_clock = M::SCHEDULED_EXECUTION.map(|_| sample_clock_value_reference::<M>());
        let event_indicators =
            M::MODEL_EXCHANGE.map(|me| (event_indicators_value_reference::<M>(), me.event_indicators.len()));
        Fmi3Table { slots, sample_clock, event_indicators }
    }

    fn slot(&self, vr: u32) -> Option<&Fmi3Slot> {
        self.slots.get(vr as usize).and_then(Option::as_ref)
    }
}

/// The FMI 2.0 value reference (per base type) of each element of the checked `vrs` of declared
/// variables (setters: `time` and `z` are refused before), in order.
fn declared_elements<'a>(table: &'a Fmi3Table, vrs: &'a [u32]) -> impl Iterator<Item = u32> + Clone + 'a {
    vrs.iter().flat_map(move |&vr| table.slot(vr).map_or(&[][..], |slot| &slot.elements[..])).copied()
}

/// What fmi3GetIntervalDecimal reports beside each interval (fmi3IntervalQualifier; these
/// FMUs' one clock always has its interval known).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum IntervalQualifier {
    Unchanged,
    Changed,
}

/// The outputs of fmi3DoStep besides its status.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepOutcome {
    pub event_handling_needed: bool,
    pub terminate_simulation: bool,
    pub early_return: bool,
    pub last_successful_time: f64,
}

impl<M: Model> Instance<M> {
    /// A fresh FMI 3.0 instance of `interface` in Instantiated, or why the model has no such
    /// interface (fmi3Instantiate* then returns NULL).
    pub fn new_fmi3(log: Log, logging_on: bool, interface: Interface) -> Result<Self, String> {
        let declared = match interface {
            Interface::CoSimulation => true,
            Interface::ModelExchange => M::MODEL_EXCHANGE.is_some(),
            Interface::ScheduledExecution => M::SCHEDULED_EXECUTION.is_some(),
        };
        if !declared {
            return Err(format!("{} has no {} interface", M::MODEL_IDENTIFIER, interface.name()));
        }
        let mut inst = Instance::new(log, logging_on);
        inst.api = Api::Fmi3;
        inst.interface = interface;
        inst.fmi3 = Fmi3Table::of::<M>();
        Ok(inst)
    }

    /// Serves the event-indicator array `z` through fmi3GetFloat64 with `read` (the model's
    /// [`ModelExchange::event_indicators`](crate::fmi::model::ModelExchange::event_indicators)).
    pub fn serve_event_indicators(&mut self, read: fn(&M, &mut [f64])) {
        self.event_indicators = Some(read);
    }

    /// The value reference and length of `z`, if this instance serves it.
    fn event_indicator_array(&self) -> Option<(u32, usize)> {
        self.fmi3.event_indicators.filter(|_| self.event_indicators.is_some())
    }

    /// Logs a warning for a function of FMI 3.0 (fmi3Instantiate*: an option not used).
    pub fn warn(&self, function: F3, message: &str) {
        self.log_warning(function, message);
    }

    /// The options of fmi3InstantiateCoSimulation these FMUs do not implement: each asked for
    /// is logged as a warning, and the instance proceeds without it (Step Mode after
    /// initialization, no early return, no intermediate update).
    pub fn co_simulation_options(
        &self,
        event_mode_used: bool,
        early_return_allowed: bool,
        n_required: usize,
    ) {
        let function = F3::InstantiateCoSimulation;
        if event_mode_used {
            self.warn(
                function,
                "eventModeUsed = true ignored: hasEventMode is false, the instance uses Step Mode only",
            );
        }
        if early_return_allowed {
            self.warn(function, "earlyReturnAllowed = true ignored: mightReturnEarlyFromDoStep is false");
        }
        if n_required > 0 {
            self.warn(
                function,
                &format!(
                    "{n_required} requiredIntermediateVariables ignored: providesIntermediateUpdate is false"
                ),
            );
        }
    }

    /// Checks that every one of `vrs` is a variable of `base` (or `time`, read only) and that
    /// `n_values` is the number of their elements.
    fn check_elements(&self, base: BaseType, vrs: &[u32], n_values: usize, setting: bool) -> Outcome {
        let mut count = 0;
        for &vr in vrs {
            if vr == TIME_VALUE_REFERENCE && base == BaseType::Real {
                if setting {
                    return Err(
                        "\"time\" (value reference 0) is the independent variable and cannot be set".into()
                    );
                }
                count += 1;
            } else if let Some((_, n)) =
                self.event_indicator_array().filter(|&(z, _)| z == vr && base == BaseType::Real)
            {
                if setting {
                    return Err(format!(
                        "\"{EVENT_INDICATORS_NAME}\" (value reference {vr}) holds the event indicators and cannot be set"
                    ));
                }
                count += n;
            } else {
                count += self.fmi3_slot(vr, base)?.elements.len();
            }
        }
        if count != n_values {
            return Err(format!(
                "nValues = {n_values}, but the {} value references hold {count} values",
                vrs.len()
            ));
        }
        Ok(())
    }

    /// The variable with FMI 3.0 value reference `vr`, if it is of `base`.
    pub(super) fn fmi3_slot(&self, vr: u32, base: BaseType) -> Result<&Fmi3Slot, String> {
        let wanted = type_name(base);
        match self.fmi3.slot(vr) {
            Some(slot) if slot.base == base => Ok(slot),
            Some(slot) => Err(format!(
                "value reference {vr} (\"{}\") is a {} variable, not {wanted}",
                slot.name,
                type_name(slot.base)
            )),
            None if vr == TIME_VALUE_REFERENCE => {
                Err(format!("value reference 0 (\"time\") is a Float64 variable, not {wanted}"))
            }
            None if Some(vr) == self.fmi3.sample_clock => Err(format!(
                "value reference {vr} is the Clock \"{SAMPLE_CLOCK_NAME}\", not a {wanted} variable"
            )),
            None => Err(format!("unknown value reference {vr}")),
        }
    }

    /// The time `time` reads: the start time until initialization ends.
    fn fmi3_time(&self) -> f64 {
        match self.state {
            State::Instantiated | State::InitializationMode => self.start_time(),
            _ => self.time,
        }
    }

    /// fmi3GetFloat64: every state but Error's writes (see [`F3::GetFloat64`]).
    pub fn get_float64(&mut self, vrs: &[u32], values: &mut [f64]) -> Status {
        let n_values = values.len();
        let arguments = |inst: &Self| inst.check_elements(BaseType::Real, vrs, n_values, false);
        let outcome = self.check_readable(F::GetReal, arguments).map(|()| {
            // One pass over the checked references: each is a declared array, `z` or `time`.
            let mut at = 0;
            for &vr in vrs {
                if let Some(slot) = self.fmi3.slot(vr) {
                    for (&e, value) in slot.elements.iter().zip(&mut values[at..]) {
                        *value = (self.reals[e as usize].get)(&self.model);
                    }
                    at += slot.elements.len();
                } else if let Some((_, n)) = self.event_indicator_array().filter(|&(z, _)| z == vr) {
                    let read = self.event_indicators.expect("served: event_indicator_array is Some");
                    read(&self.model, &mut values[at..at + n]);
                    at += n;
                } else {
                    values[at] = self.fmi3_time();
                    at += 1;
                }
            }
        });
        self.finish(F::GetReal, outcome)
    }

    /// fmi3GetInt32: as [`Instance::get_float64`].
    pub fn get_int32(&mut self, vrs: &[u32], values: &mut [i32]) -> Status {
        let n_values = values.len();
        let arguments = |inst: &Self| inst.check_elements(BaseType::Integer, vrs, n_values, false);
        let outcome = self.check_readable(F::GetInteger, arguments).and_then(|()| {
            for (element, value) in declared_elements(&self.fmi3, vrs).zip(values.iter_mut()) {
                if let Access::Integer { get, .. } = self.integer(element)?.access {
                    *value = get(&self.model);
                }
            }
            Ok(())
        });
        self.finish(F::GetInteger, outcome)
    }

    /// fmi3GetBoolean: as [`Instance::get_float64`]; values as bytes 0 or 1.
    pub fn get_boolean_fmi3(&mut self, vrs: &[u32], values: &mut [u8]) -> Status {
        let n_values = values.len();
        let arguments = |inst: &Self| inst.check_elements(BaseType::Boolean, vrs, n_values, false);
        let outcome = self.check_readable(F::GetBoolean, arguments).and_then(|()| {
            for (element, value) in declared_elements(&self.fmi3, vrs).zip(values.iter_mut()) {
                if let Access::Boolean { get, .. } = self.boolean(element)?.access {
                    *value = u8::from(get(&self.model));
                }
            }
            Ok(())
        });
        self.finish(F::GetBoolean, outcome)
    }

    /// fmi3SetFloat64: as fmi2SetReal, by FMI 3.0 value reference; all or nothing. The hot
    /// path: no allocation.
    pub fn set_float64(&mut self, vrs: &[u32], values: &[f64]) -> Status {
        let outcome = self.check(F::SetReal).and_then(|()| {
            self.check_elements(BaseType::Real, vrs, values.len(), true)?;
            // The table is lent out for the update (set_reals_checked takes the instance).
            let table = std::mem::take(&mut self.fmi3);
            let pairs = declared_elements(&table, vrs).zip(values.iter().copied());
            let outcome = self.set_reals_checked(pairs);
            self.fmi3 = table;
            outcome
        });
        self.finish(F::SetReal, outcome)
    }

    /// fmi3SetInt32: as fmi2SetInteger, by FMI 3.0 value reference; all or nothing.
    pub fn set_int32(&mut self, vrs: &[u32], values: &[i32]) -> Status {
        let outcome = self.check(F::SetInteger).and_then(|()| {
            self.check_elements(BaseType::Integer, vrs, values.len(), true)?;
            let table = std::mem::take(&mut self.fmi3);
            let outcome =
                self.set_integers_checked(declared_elements(&table, vrs).zip(values.iter().copied()));
            self.fmi3 = table;
            outcome
        });
        self.finish(F::SetInteger, outcome)
    }

    /// fmi3SetBoolean: as fmi2SetBoolean, by FMI 3.0 value reference; a byte other than 0 or 1
    /// is refused.
    pub fn set_boolean_fmi3(&mut self, vrs: &[u32], values: &[u8]) -> Status {
        let outcome = self.check(F::SetBoolean).and_then(|()| {
            self.check_elements(BaseType::Boolean, vrs, values.len(), true)?;
            if let Some(i) = values.iter().position(|&b| b > 1) {
                return Err(format!("values[{i}] = {} is not fmi3False (0) or fmi3True (1)", values[i]));
            }
            let table = std::mem::take(&mut self.fmi3);
            let pairs = declared_elements(&table, vrs).zip(values.iter().map(|&b| b == 1));
            let outcome = self.set_booleans_checked(pairs);
            self.fmi3 = table;
            outcome
        });
        self.finish(F::SetBoolean, outcome)
    }

    /// fmi3Get/Set of a type these FMUs have no variables of (Float32, Int8, …, String,
    /// Binary): only an empty call succeeds.
    pub fn absent_type(&mut self, function: F3, type_name: &str, vrs: &[u32], n_values: usize) -> Status {
        let outcome = self.check(function).and_then(|()| match vrs.first() {
            Some(vr) => Err(format!(
                "value reference {vr} is not a {type_name} variable (this FMU has no {type_name} variables)"
            )),
            None if n_values != 0 => Err(format!("nValues = {n_values} for no value references")),
            None => Ok(()),
        });
        self.finish(function, outcome)
    }

    /// fmi3EnterInitializationMode: Instantiated. fmi2SetupExperiment's checks and a defined
    /// tolerance's (finite, > 0), then fmi2EnterInitializationMode's; the tolerance is
    /// logged, not used (no error control inside these models).
    pub fn enter_initialization_mode_fmi3(
        &mut self,
        tolerance: Option<f64>,
        start: f64,
        stop: Option<f64>,
    ) -> Status {
        let function = F3::EnterInitializationMode;
        let checked = self.check(function).and_then(|()| {
            checked_tolerance(tolerance)?;
            checked_experiment(start, stop)
        });
        let experiment = match checked {
            Ok(experiment) => experiment,
            Err(reason) => return self.reject(function, &reason),
        };
        let before = self.experiment.replace(experiment);
        let tolerance = match tolerance {
            Some(tol) => format!(", tolerance {} (not used: no error control inside the model)", Num(tol)),
            None => String::new(),
        };
        self.log_event(function, &format!("{}{tolerance}", describe_experiment(start, stop)));
        let status = self.enter_initialization_mode();
        if status != Status::Ok {
            self.experiment = before;
        }
        status
    }

    /// fmi3DoStep: Step Mode; fmi2DoStep's semantics. The FMU neither needs event handling
    /// nor returns early; `lastSuccessfulTime` is t + h, or the FMU's time after a refusal.
    pub fn do_step_fmi3(&mut self, t: f64, h: f64) -> (Status, StepOutcome) {
        let status = self.do_step(t, h);
        (status, StepOutcome { last_successful_time: self.time, ..StepOutcome::default() })
    }

    /// A function of a capability these FMUs declare false: fmi3Error wherever it is called.
    pub fn refuse(&mut self, function: F3) -> Status {
        let reason = function.refusal().unwrap_or("not supported by this FMU");
        self.reject(function, &format!("not supported: {reason}"))
    }

    /// A function the model has no interface for (Model Exchange of a Co-Simulation-only
    /// model): no instance of that interface exists, so the check names the interface.
    pub fn foreign(&mut self, function: F3) -> Status {
        let outcome = self
            .check(function)
            .and_then(|()| Err(format!("{} has no interface with {}", M::MODEL_IDENTIFIER, function.name())));
        self.finish(function, outcome)
    }

    /// fmi3EnterEventMode of a Co-Simulation or Scheduled Execution instance (hasEventMode is
    /// false; Scheduled Execution has no Event Mode).
    pub fn enter_event_mode_without_event_mode(&mut self) -> Status {
        let function = F3::EnterEventMode;
        let outcome = self.check(function).and_then(|()| {
            Err("not supported: hasEventMode is false in <CoSimulation> (instantiated with eventModeUsed = false)".into())
        });
        self.finish(function, outcome)
    }

    /// fmi3GetDirectionalDerivative / fmi3GetAdjointDerivative of an instance whose
    /// interface declares them false.
    pub fn refuse_derivatives(&mut self, function: F3) -> Status {
        let flag = if function == F3::GetAdjointDerivative {
            "providesAdjointDerivatives"
        } else {
            "providesDirectionalDerivatives"
        };
        let element = match self.interface {
            Interface::ScheduledExecution => "ScheduledExecution",
            _ => "CoSimulation",
        };
        self.reject(function, &format!("not supported: {flag} is false in <{element}>"))
    }

    /// fmi3GetNumberOfContinuousStates / fmi3GetNumberOfEventIndicators: Model Exchange,
    /// Instantiated or Event Mode.
    pub fn count_fmi3(&mut self, function: F3, out: &mut usize) -> Status {
        let outcome = self.check(function).map(|()| {
            let me = M::MODEL_EXCHANGE.expect("only Model Exchange instances pass the check");
            *out = match function {
                F3::GetNumberOfEventIndicators => me.event_indicators.len(),
                _ => me.states.len(),
            };
        });
        self.finish(function, outcome)
    }

    /// fmi3ActivateModelPartition: Clock Activation Mode. The one partition of the input
    /// clock `sample` is one step of the model over [t, t + interval]: it samples the inputs
    /// set before, computes the outputs held over the interval, advances the internal state.
    /// Ticks are t0, t0 + T, t0 + 2T, … (each the previous one plus T, as Co-Simulation's
    /// communication points); another time is refused and changes nothing.
    pub fn activate_model_partition(&mut self, clock: u32, t: f64) -> Status {
        let function = F3::ActivateModelPartition;
        let outcome = self.check(function).and_then(|()| {
            let interval = self.sample_clock(clock)?;
            if !t.is_finite() {
                return Err(format!("activationTime {t} is not finite"));
            }
            let tolerance = 1e-9 * interval;
            if (t - self.time).abs() > tolerance {
                return Err(format!(
                    "activationTime {t:.17e} is not the next activation {:.17e} of \"{SAMPLE_CLOCK_NAME}\" \
                     (every {} s from startTime {})",
                    self.time,
                    Num(interval),
                    Num(self.start_time())
                ));
            }
            if let Some(stop) = self.experiment.and_then(|e| e.stop) {
                if t > stop + tolerance {
                    return Err(format!("activationTime {t:.17e} is past stopTime {stop:e}"));
                }
            }
            // The partition advances to the next tick of the grid t0 + k T, as a Co-Simulation
            // master's step on that grid does: its length is the next tick minus t (T up to
            // rounding), so SE and CS compute the same bits.
            let start = self.start_time();
            let next = start + (((t - start) / interval).round() + 1.0) * interval;
            self.model.do_step(t, next - t).map_err(|e| format!("at t = {t:e}: {e}"))?;
            self.time = next;
            Ok(())
        });
        self.finish(function, outcome)
    }

    /// The interval of the clock with value reference `vr`, if it is `sample`.
    fn sample_clock(&self, vr: u32) -> Result<f64, String> {
        match (self.fmi3.sample_clock, M::SCHEDULED_EXECUTION) {
            (Some(sample), Some(se)) if vr == sample => Ok(se.interval),
            (Some(sample), _) => Err(format!(
                "value reference {vr} is not a Clock (the only Clock is \"{SAMPLE_CLOCK_NAME}\", value reference {sample})"
            )),
            _ => Err(format!("value reference {vr} is not a Clock (this FMU has no Clocks)")),
        }
    }

    /// fmi3GetIntervalDecimal: the interval of each listed clock, qualified "changed" the
    /// first time this instance reports it (after instantiation or fmi3Reset), "unchanged"
    /// afterwards (a constant clock's interval never changes).
    pub fn get_interval_decimal(
        &mut self,
        vrs: &[u32],
        intervals: &mut [f64],
        qualifiers: &mut [IntervalQualifier],
    ) -> Status {
        let qualifier =
            if self.interval_reported { IntervalQualifier::Unchanged } else { IntervalQualifier::Changed };
        let status = self.for_each_clock(F3::GetIntervalDecimal, vrs, |i, interval| {
            (intervals[i], qualifiers[i]) = (interval, qualifier);
        });
        if status == Status::Ok && !vrs.is_empty() {
            self.interval_reported = true;
        }
        status
    }

    /// fmi3GetShiftDecimal: Initialization Mode; `sample` has no shift.
    pub fn get_shift_decimal(&mut self, vrs: &[u32], shifts: &mut [f64]) -> Status {
        self.for_each_clock(F3::GetShiftDecimal, vrs, |i, _| shifts[i] = 0.0)
    }

    /// fmi3GetIntervalFraction / fmi3GetShiftFraction: the spec offers them only for clocks
    /// that declare supportsFraction = true, and `sample` does not, so a call that names it
    /// is refused (an empty call names no clock).
    pub fn clock_fraction(&mut self, function: F3, vrs: &[u32]) -> Status {
        let outcome = self.check(function).and_then(|()| {
            vrs.iter().try_for_each(|&vr| self.sample_clock(vr).map(drop))?;
            match vrs.first() {
                Some(_) => Err(format!(
                    "the clock \"{SAMPLE_CLOCK_NAME}\" does not support fractions (supportsFraction is false)"
                )),
                None => Ok(()),
            }
        });
        self.finish(function, outcome)
    }

    /// Checks the state and that every `vrs` is the clock, then calls `each(index, interval)`.
    fn for_each_clock(&mut self, function: F3, vrs: &[u32], mut each: impl FnMut(usize, f64)) -> Status {
        let outcome = self.check(function).and_then(|()| {
            let intervals =
                vrs.iter().map(|&vr| self.sample_clock(vr)).collect::<Result<Vec<f64>, String>>()?;
            intervals.into_iter().enumerate().for_each(|(i, interval)| each(i, interval));
            Ok(())
        });
        self.finish(function, outcome)
    }

    /// fmi3SetInterval* / fmi3SetShift*: `sample` is a constant clock, neither is settable.
    pub fn set_clock_timing(&mut self, function: F3, vrs: &[u32]) -> Status {
        let outcome = self.check(function).and_then(|()| match vrs.first() {
            None => Ok(()),
            Some(&vr) => {
                let interval = self.sample_clock(vr)?;
                Err(format!(
                    "\"{SAMPLE_CLOCK_NAME}\" has intervalVariability=\"constant\": its interval ({} s) and shift (0) cannot be set",
                    Num(interval)
                ))
            }
        });
        self.finish(function, outcome)
    }

    /// fmi3GetClock / fmi3SetClock: Event Mode; these FMUs have no clock an importer reads or
    /// sets (Scheduled Execution's `sample` is activated by fmi3ActivateModelPartition).
    pub fn clock_values(&mut self, function: F3, vrs: &[u32]) -> Status {
        let outcome = self.check(function).and_then(|()| match vrs.first() {
            None => Ok(()),
            Some(vr) => Err(format!(
                "value reference {vr} is not a Clock of this function (this FMU has no Clocks in Event Mode)"
            )),
        });
        self.finish(function, outcome)
    }

    /// The state now, as FMI 3.0 names it.
    pub fn state_name_fmi3(&self) -> &'static str {
        self.state.name_in(Api::Fmi3)
    }
}

/// A relative tolerance, if defined, is a finite number > 0.
fn checked_tolerance(tolerance: Option<f64>) -> Result<(), String> {
    match tolerance {
        Some(tol) if !(tol.is_finite() && tol > 0.0) => {
            Err(format!("tolerance {} (toleranceDefined = true) is not a finite number > 0", Num(tol)))
        }
        _ => Ok(()),
    }
}
