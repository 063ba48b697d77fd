//! One FMU instance: the FMI 2.0 Co-Simulation state machine, get/set dispatch over the
//! model's declaration, time bookkeeping and logging. Plain Rust, generic over the model: no
//! C, no pointers. The importer's logger reaches it as a [`Log`] (the C callback is wrapped
//! in [`super::ffi`]), so an instance can be built and driven in a Rust test.
//!
//! Every function of the spec's table (FMI 2.0.5, 4.2.4) that takes a component is a method
//! here that checks its state first: allowed states are listed next to each method, and a
//! call outside them is rejected with "illegal call sequence" and puts the instance in Error.

use std::fmt;

use super::fmi3::function::{Call, Fmi3Function};
use super::fmu_state::{Snapshot, deserialize};
use super::function::FmiFunction as F;
use super::model::{Access, Causality, Model, Variability, Variable, with_start_values};
use super::status::{Status, StatusKind};

pub use super::fmu_state::Experiment;
pub use super::function::{FmiFunction, Interface};
pub use super::status::{Api, State};

/// Where log messages go: `(status, category, message)`. The message is complete and in FMI
/// terms; which categories are on is decided here.
pub type Log = Box<dyn Fn(Status, &str, &str) + Send>;

/// Log categories declared in the XML; the index is the bit in [`Instance::log_mask`].
pub const LOG_CATEGORIES: [(&str, &str); 4] = [
    ("logEvents", "Mode changes and the experiment's setup"),
    ("logStatusWarning", "Calls that returned fmi2Warning"),
    ("logStatusError", "Calls that returned fmi2Error, with the reason"),
    ("logAll", "All of the above"),
];
const LOG_EVENTS: u8 = 1 << 0;
const LOG_WARNING: u8 = 1 << 1;
const LOG_ERROR: u8 = 1 << 2;
const LOG_ALL: u8 = LOG_EVENTS | LOG_WARNING | LOG_ERROR;

use State::{
    ClockActivationMode as CA, ContinuousTimeMode as CT, EventMode as EV, InitializationMode as INIT,
    Instantiated as INST, StepComplete as SC, Terminated as TERM,
};

pub mod fmi3;
pub mod fmi3_model_exchange;
pub mod model_exchange;

pub struct Instance<M: Model> {
    log: Log,
    /// The C API the instance was created through: names in the log, allowed states.
    api: Api,
    interface: Interface,
    state: State,
    /// The last state before an error: a rejected call changed nothing, so a snapshot taken
    /// in Error resumes from here.
    good_state: State,
    model: M,
    /// Index into `M::VARIABLES` by value reference, per base type.
    reals: Vec<RealSlot<M>>,
    integer_vars: Vec<usize>,
    boolean_vars: Vec<usize>,
    log_mask: u8,
    /// FMI 3.0 value references to the declared variables (empty for FMI 2.0).
    fmi3: fmi3::Fmi3Table,
    experiment: Option<Experiment>,
    /// Time of the next communication point (after initialization).
    time: f64,
    /// Inputs or parameters changed in Initialization Mode since the outputs were computed
    /// (or the parameters were not consistent when they would have been).
    initial_outputs_stale: bool,
}

/// The result of an FMI call: `Err` carries the reason that is logged.
type Outcome = Result<(), String>;

impl<M: Model> Instance<M> {
    /// A fresh instance in Instantiated, with the start values; `logging_on` as in
    /// fmi2Instantiate (off: only errors are logged).
    pub fn new(log: Log, logging_on: bool) -> Self {
        let mut reals = Vec::new();
        let mut integer_vars = Vec::new();
        let mut boolean_vars = Vec::new();
        for (i, v) in M::VARIABLES.iter().enumerate() {
            match v.access {
                Access::Real { get, set } => reals.push(RealSlot {
                    variable: v,
                    get,
                    set,
                    min: v.min,
                    max: v.max,
                    settable_in_step: v.causality == Causality::Input
                        || v.variability == Variability::Tunable,
                    parameter: v.causality == Causality::Parameter,
                }),
                Access::Integer { .. } => integer_vars.push(i),
                Access::Boolean { .. } => boolean_vars.push(i),
            }
        }
        Instance {
            log,
            api: Api::Fmi2,
            interface: Interface::CoSimulation,
            state: State::Instantiated,
            good_state: State::Instantiated,
            model: with_start_values::<M>(),
            reals,
            integer_vars,
            boolean_vars,
            log_mask: if logging_on { LOG_ALL } else { LOG_ERROR },
            fmi3: fmi3::Fmi3Table::default(),
            experiment: None,
            time: 0.0,
            initial_outputs_stale: true,
        }
    }

    /// The interface this instance was instantiated for.
    pub fn interface(&self) -> Interface {
        self.interface
    }

    /// The C API this instance was created through.
    pub fn api(&self) -> Api {
        self.api
    }

    /// The FMI state now.
    pub fn state(&self) -> State {
        self.state
    }

    /// The model's data now (for inspection; set them through the FMI functions).
    pub fn model(&self) -> &M {
        &self.model
    }

    // ---- logging -------------------------------------------------------------------------

    /// The C name of `function` as this instance runs it (FMI 2.0 or 3.0).
    fn name_of(&self, function: impl Into<Call>) -> &'static str {
        function.into().in_api(self.api).name()
    }

    fn log_error(&self, function: impl Into<Call>, reason: &str) {
        if self.log_mask & LOG_ERROR != 0 {
            (self.log)(Status::Error, "logStatusError", &format!("{}: {reason}", self.name_of(function)));
        }
    }

    fn log_event(&self, function: impl Into<Call>, message: &str) {
        if self.log_mask & LOG_EVENTS != 0 {
            (self.log)(Status::Ok, "logEvents", &format!("{}: {message}", self.name_of(function)));
        }
    }

    /// A state's name in this instance's API.
    fn state_name(&self, state: State) -> &'static str {
        state.name_in(self.api)
    }

    fn log_warning(&self, function: impl Into<Call>, message: &str) {
        if self.log_mask & LOG_WARNING != 0 {
            (self.log)(
                Status::Warning,
                "logStatusWarning",
                &format!("{}: {message}", self.name_of(function)),
            );
        }
    }

    /// Rejects a call: logs the reason, enters the Error state, returns `fmi2Error`.
    pub fn reject(&mut self, function: impl Into<Call>, reason: &str) -> Status {
        self.finish(function, Err(reason.to_string()))
    }

    /// Turns an outcome into a status: an error is logged and puts the instance into the
    /// Error state; the model data stay as they were before the call.
    fn finish(&mut self, function: impl Into<Call>, outcome: Outcome) -> Status {
        match outcome {
            Ok(()) => Status::Ok,
            Err(reason) => {
                self.log_error(function, &reason);
                self.enter_error();
                Status::Error
            }
        }
    }

    fn enter_error(&mut self) {
        if self.state != State::Error {
            self.good_state = self.state;
        }
        self.state = State::Error;
    }

    /// Ok if the function belongs to the instance's interface and the state now is one of
    /// those the function is allowed in.
    fn check(&self, function: impl Into<Call>) -> Outcome {
        let call = function.into().in_api(self.api);
        if call.belongs_to(self.interface) {
            return self.require(call.allowed_states());
        }
        let (theirs, ours) = match self.interface {
            Interface::CoSimulation => ("Model Exchange", Interface::CoSimulation),
            _ => ("Co-Simulation", self.interface),
        };
        Err(match (call, self.api) {
            (Call::Fmi2(_), _) => format!(
                "{} is a {theirs} function; this instance was instantiated as {}",
                call.name(),
                if ours == Interface::CoSimulation { "fmi2CoSimulation" } else { "fmi2ModelExchange" }
            ),
            (Call::Fmi3(f), _) => {
                let interfaces: Vec<&str> = f.interfaces().iter().map(|i| i.name()).collect();
                format!(
                    "{} is a {} function; this instance was instantiated with {}",
                    call.name(),
                    interfaces.join(" and "),
                    Fmi3Function::instantiate(ours).name()
                )
            }
        })
    }

    /// Ok if the state now is one of `allowed` (a row of the spec's table).
    fn require(&self, allowed: &[State]) -> Outcome {
        if allowed.contains(&self.state) {
            Ok(())
        } else {
            let mine: Vec<State> =
                allowed.iter().copied().filter(|s| self.interface.states().contains(s)).collect();
            Err(illegal_call_sequence(self.api, self.state, &mine, allowed))
        }
    }

    // ---- common functions ----------------------------------------------------------------

    /// fmi2SetDebugLogging: every state.
    pub fn set_debug_logging(&mut self, on: bool, categories: &[&str]) -> Status {
        let outcome = self.check(F::SetDebugLogging).and_then(|()| {
            let mut mask = 0u8;
            for &name in categories {
                mask |= match name {
                    "logEvents" => LOG_EVENTS,
                    "logStatusWarning" => LOG_WARNING,
                    "logStatusError" => LOG_ERROR,
                    "logAll" => LOG_ALL,
                    other => return Err(format!("unknown log category \"{other}\"")),
                };
            }
            if categories.is_empty() {
                mask = LOG_ALL;
            }
            if on {
                self.log_mask |= mask
            } else {
                self.log_mask &= !mask
            }
            Ok(())
        });
        self.finish(F::SetDebugLogging, outcome)
    }

    /// fmi2SetupExperiment: Instantiated.
    pub fn setup_experiment(&mut self, start: f64, stop: Option<f64>) -> Status {
        let outcome = self.check(F::SetupExperiment).and_then(|()| {
            self.experiment = Some(checked_experiment(start, stop)?);
            Ok(())
        });
        if outcome.is_ok() {
            self.log_event(F::SetupExperiment, &describe_experiment(start, stop));
        }
        self.finish(F::SetupExperiment, outcome)
    }

    /// fmi2EnterInitializationMode: Instantiated.
    ///
    /// The parameters need not be consistent yet: fixed parameters may still be set in
    /// Initialization Mode, so the set is complete only at fmi2ExitInitializationMode, which
    /// checks it. Until it is consistent, no outputs are computed from it.
    pub fn enter_initialization_mode(&mut self) -> Status {
        let mut not_yet = None;
        let outcome = self.check(F::EnterInitializationMode).and_then(|()| {
            if self.experiment.is_none() {
                return Err("fmi2SetupExperiment must be called before fmi2EnterInitializationMode".into());
            }
            // Initialization Mode starts from the initial internal state, always.
            self.initial_outputs_stale = true;
            match self.model.validate_parameters() {
                Ok(()) => self.refresh_initial_outputs()?,
                Err(why) => not_yet = Some(why),
            }
            self.state = INIT;
            Ok(())
        });
        if let Some(why) = not_yet {
            self.log_event(
                F::EnterInitializationMode,
                &format!(
                    "the parameters are not consistent yet ({why}); \
                 outputs are computed once they are, fmi2ExitInitializationMode requires it"
                ),
            );
        }
        self.finish(F::EnterInitializationMode, outcome)
    }

    /// fmi2ExitInitializationMode: Initialization Mode.
    ///
    /// Checks the parameters as a whole. Here and not at fmi2EnterInitializationMode: the
    /// spec lets an importer set fixed parameters in Initialization Mode too, one value per
    /// call in any order, so only now is the set complete. A refused set leaves the instance
    /// as it was (a snapshot resumes in Initialization Mode, where the set can be mended).
    pub fn exit_initialization_mode(&mut self) -> Status {
        let outcome = self.check(F::ExitInitializationMode).and_then(|()| {
            self.model.validate_parameters()?;
            self.refresh_initial_outputs()?;
            self.time = self.start_time();
            self.state = match self.interface {
                Interface::CoSimulation => SC,
                Interface::ModelExchange => EV,
                Interface::ScheduledExecution => CA,
            };
            Ok(())
        });
        if outcome.is_ok() {
            let message = format!("{} at t = {}", self.state_name(self.state), Num(self.time));
            self.log_event(F::ExitInitializationMode, &message);
        }
        self.finish(F::ExitInitializationMode, outcome)
    }

    /// fmi2Terminate: Step Complete.
    pub fn terminate(&mut self) -> Status {
        let outcome = self.check(F::Terminate).map(|()| self.state = TERM);
        self.finish(F::Terminate, outcome)
    }

    /// fmi2Reset: every state.
    pub fn reset(&mut self) -> Status {
        self.model = with_start_values::<M>();
        self.experiment = None;
        self.time = 0.0;
        self.initial_outputs_stale = true;
        self.state = INST;
        self.log_event(F::Reset, "back to Instantiated");
        Status::Ok
    }

    fn start_time(&self) -> f64 {
        self.experiment.map_or(0.0, |e| e.start)
    }

    /// Computes the outputs of Initialization Mode if inputs or parameters changed since,
    /// from a consistent parameter set only.
    fn refresh_initial_outputs(&mut self) -> Outcome {
        if self.initial_outputs_stale {
            self.model.validate_parameters()?;
            // Computed on a copy so that a failure leaves the last good outputs in place.
            let mut next = self.model.clone();
            next.initialize(self.start_time())?;
            self.model = next;
            self.initial_outputs_stale = false;
        }
        Ok(())
    }

    // ---- get / set -----------------------------------------------------------------------

    /// The Boolean variable with value reference `vr`.
    fn boolean(&self, vr: u32) -> Result<&'static Variable<M>, String> {
        self.boolean_vars
            .get(vr as usize)
            .map(|&i| &M::VARIABLES[i])
            .ok_or_else(|| unknown_reference("Boolean", vr))
    }

    /// The Integer variable with value reference `vr`.
    fn integer(&self, vr: u32) -> Result<&'static Variable<M>, String> {
        self.integer_vars
            .get(vr as usize)
            .map(|&i| &M::VARIABLES[i])
            .ok_or_else(|| unknown_reference("Integer", vr))
    }

    fn check_readable(&mut self, function: F) -> Outcome {
        self.check(function)?;
        if self.state == INIT {
            self.refresh_initial_outputs()
                .map_err(|e| format!("the outputs of Initialization Mode cannot be computed: {e}"))?;
        }
        Ok(())
    }

    /// fmi2GetReal: Initialization Mode, Step Complete, Terminated, Error.
    pub fn get_real(&mut self, vrs: &[u32], values: &mut [f64]) -> Status {
        let outcome = self.check_readable(F::GetReal).and_then(|()| {
            for (&vr, value) in vrs.iter().zip(values.iter_mut()) {
                let Some(slot) = self.reals.get(vr as usize) else {
                    return Err(unknown_reference("Real", vr));
                };
                *value = (slot.get)(&self.model);
            }
            Ok(())
        });
        self.finish(F::GetReal, outcome)
    }

    /// fmi2GetBoolean: as [`Instance::get_real`].
    pub fn get_boolean(&mut self, vrs: &[u32], values: &mut [i32]) -> Status {
        let outcome = self.check_readable(F::GetBoolean).and_then(|()| {
            for (vr, value) in vrs.iter().zip(values.iter_mut()) {
                match self.boolean(*vr)?.access {
                    Access::Boolean { get, .. } => *value = get(&self.model) as i32,
                    _ => unreachable!("boolean table holds Booleans"),
                }
            }
            Ok(())
        });
        self.finish(F::GetBoolean, outcome)
    }

    /// fmi2GetInteger: as [`Instance::get_real`].
    pub fn get_integer(&mut self, vrs: &[u32], values: &mut [i32]) -> Status {
        let outcome = self.check_readable(F::GetInteger).and_then(|()| {
            for (vr, value) in vrs.iter().zip(values.iter_mut()) {
                match self.integer(*vr)?.access {
                    Access::Integer { get, .. } => *value = get(&self.model),
                    _ => unreachable!("integer table holds Integers"),
                }
            }
            Ok(())
        });
        self.finish(F::GetInteger, outcome)
    }

    /// Takes the model with checked values applied: before initialization as it is (checks
    /// across parameters wait for the complete set, at fmi2ExitInitializationMode); in step
    /// mode, where only inputs and tunable parameters can be set, if the parameters stay
    /// consistent.
    fn commit(&mut self, next: M, touches_parameter: bool) -> Outcome {
        if matches!(self.state, SC | EV | CT | CA) && touches_parameter {
            next.validate_parameters()?;
        }
        self.model = next;
        if self.state == INIT {
            self.initial_outputs_stale = true;
        }
        Ok(())
    }

    /// fmi2SetInteger: Instantiated, Initialization Mode, Step Complete (which variables:
    /// [`Instance::check_settable`]).
    pub fn set_integer(&mut self, vrs: &[u32], values: &[i32]) -> Status {
        let outcome = self.set_integers_checked(vrs.iter().copied().zip(values.iter().copied()));
        self.finish(F::SetInteger, outcome)
    }

    /// fmi2SetInteger's checks and update, over (Integer value reference, value) pairs.
    fn set_integers_checked(&mut self, pairs: impl Iterator<Item = (u32, i32)> + Clone) -> Outcome {
        {
            self.check(F::SetInteger)?;
            for (vr, value) in pairs.clone() {
                let variable = self.integer(vr)?;
                self.check_settable(variable)?;
                if !(f64::from(value) >= variable.min && f64::from(value) <= variable.max) {
                    return Err(format!(
                        "\"{}\" = {value} is outside its range (min {}, max {})",
                        variable.name,
                        Num(variable.min),
                        Num(variable.max)
                    ));
                }
            }
            let mut next = self.model.clone();
            let mut any = false;
            for (vr, value) in pairs {
                any = true;
                if let Access::Integer { set: Some(set), .. } =
                    M::VARIABLES[self.integer_vars[vr as usize]].access
                {
                    set(&mut next, value);
                }
            }
            self.commit(next, any)
        }
    }

    /// Whether `variable` may be set now, by the spec's table, with the documented leniency
    /// that inputs may also be set in Instantiated (fmpy and the Reference FMUs do so).
    fn check_settable(&self, variable: &Variable<M>) -> Outcome {
        let ok = match (self.state, variable.causality, variable.variability) {
            (_, Causality::Output, _) => {
                return Err(format!("\"{}\" is an output and cannot be set", variable.name));
            }
            (INST | INIT, _, _) => true,
            (_, Causality::Local, _) => {
                return Err(format!("\"{}\" is a local variable and cannot be set", variable.name));
            }
            (SC | EV | CA, Causality::Input, _) => true,
            (SC | EV | CA, Causality::Parameter, Variability::Tunable) => true,
            (CT, Causality::Input, Variability::Continuous) => true,
            (CT, Causality::Parameter, Variability::Tunable) => {
                return Err(format!(
                    "\"{}\" is a tunable parameter: it can change in Event Mode only, not in Continuous-Time Mode",
                    variable.name
                ));
            }
            (SC | EV | CT | CA, Causality::Parameter, _) => {
                return Err(format!(
                    "\"{}\" is a fixed parameter and cannot be changed after initialization",
                    variable.name
                ));
            }
            _ => false,
        };
        if ok {
            Ok(())
        } else {
            let state = self.state_name(self.state);
            Err(format!("illegal call sequence: cannot set \"{}\" in state {state}", variable.name))
        }
    }

    /// fmi2SetReal: as [`Instance::set_integer`]. The hot path: no allocation, and no copy of
    /// the model unless a parameter changes in step mode.
    pub fn set_real(&mut self, vrs: &[u32], values: &[f64]) -> Status {
        let outcome = self.set_reals_checked(vrs.iter().copied().zip(values.iter().copied()));
        self.finish(F::SetReal, outcome)
    }

    /// fmi2SetReal's checks and update, over (Real value reference, value) pairs.
    fn set_reals_checked(&mut self, pairs: impl Iterator<Item = (u32, f64)> + Clone) -> Outcome {
        // Check everything first, so that a rejected call changes nothing; the state also for
        // an empty call.
        self.check(F::SetReal)?;
        let mut touches_parameter = false;
        let mut any = false;
        let step_mode = matches!(self.state, SC | EV | CA);
        for (vr, value) in pairs.clone() {
            any = true;
            let Some(slot) = self.reals.get(vr as usize) else {
                return Err(unknown_reference("Real", vr));
            };
            if !(step_mode && slot.settable_in_step) {
                self.check_settable(slot.variable)?;
            }
            if !(value.is_finite() && value >= slot.min && value <= slot.max) {
                return Err(out_of_range(slot.variable, value));
            }
            touches_parameter |= slot.parameter;
        }
        if !any {
            return Ok(());
        }
        let reals = &self.reals;
        if (step_mode || self.state == CT) && touches_parameter {
            // Tunable parameters may be inconsistent with the others: try them on a copy.
            let mut next = self.model.clone();
            apply_reals(&mut next, reals, pairs);
            next.validate_parameters()?;
            self.model = next;
        } else {
            apply_reals(&mut self.model, reals, pairs);
        }
        if self.state == INIT {
            self.initial_outputs_stale = true;
        }
        // FMI 3.0 allows inputs (initial="exact") in Instantiated.
        if self.state == INST && !touches_parameter && self.api == Api::Fmi2 {
            self.log_warning(
                F::SetReal,
                "inputs set in Instantiated (accepted; the spec allows it from Initialization Mode)",
            );
        }
        Ok(())
    }

    /// fmi2SetBoolean: as [`Instance::set_integer`].
    pub fn set_boolean(&mut self, vrs: &[u32], values: &[i32]) -> Status {
        let outcome = self.set_booleans_checked(vrs.iter().copied().zip(values.iter().map(|&v| v != 0)));
        self.finish(F::SetBoolean, outcome)
    }

    /// fmi2SetBoolean's checks and update, over (Boolean value reference, value) pairs.
    fn set_booleans_checked(&mut self, pairs: impl Iterator<Item = (u32, bool)> + Clone) -> Outcome {
        self.check(F::SetBoolean)?;
        for (vr, _) in pairs.clone() {
            self.check_settable(self.boolean(vr)?)?;
        }
        let mut next = self.model.clone();
        let mut any = false;
        for (vr, value) in pairs {
            any = true;
            if let Access::Boolean { set: Some(set), .. } =
                M::VARIABLES[self.boolean_vars[vr as usize]].access
            {
                set(&mut next, value);
            }
        }
        self.commit(next, any)
    }

    /// fmi2GetString: as [`Instance::get_real`]; these FMUs declare no String variables, so
    /// only empty calls succeed.
    pub fn get_string(&mut self, vrs: &[u32]) -> Status {
        self.no_strings(F::GetString, vrs)
    }

    /// fmi2SetString: as [`Instance::set_real`], and as [`Instance::get_string`] no variables.
    pub fn set_string(&mut self, vrs: &[u32]) -> Status {
        self.no_strings(F::SetString, vrs)
    }

    fn no_strings(&mut self, function: F, vrs: &[u32]) -> Status {
        let outcome = self.check(function).and_then(|()| match vrs.first() {
            None => Ok(()),
            Some(vr) => {
                Err(format!("unknown String value reference {vr} (this FMU has no String variables)"))
            }
        });
        self.finish(function, outcome)
    }

    // ---- stepping ------------------------------------------------------------------------

    /// fmi2DoStep: Step Complete.
    pub fn do_step(&mut self, t: f64, h: f64) -> Status {
        let outcome = self.check(F::DoStep).and_then(|()| {
            if !(t.is_finite() && h.is_finite()) {
                return Err(format!(
                    "communication point t = {} and step h = {} must be finite",
                    Num(t),
                    Num(h)
                ));
            }
            if h <= 0.0 {
                return Err(format!("communication step h = {h:e} must be > 0"));
            }
            // The master's time may differ from ours by rounding; anything more is a mistake.
            let tolerance = 1e-6 * h + 8.0 * f64::EPSILON * t.abs().max(1.0);
            if (t - self.time).abs() > tolerance {
                return Err(format!(
                    "communication point t = {t:.17e} does not match the FMU's time {:.17e}",
                    self.time
                ));
            }
            if let Some(stop) = self.experiment.and_then(|e| e.stop) {
                if t + h > stop + tolerance {
                    return Err(format!("step to t + h = {:.17e} goes past stopTime {stop:e}", t + h));
                }
            }
            self.model.do_step(t, h).map_err(|e| format!("at t = {t:e}: {e}"))?;
            self.time = t + h;
            Ok(())
        });
        self.finish(F::DoStep, outcome)
    }

    /// fmi2CancelStep: only in stepInProgress, which never occurs.
    pub fn cancel_step(&mut self) -> Status {
        self.unsupported(F::CancelStep)
    }

    /// fmi2GetDirectionalDerivative: as [`Instance::get_real`], but not provided.
    pub fn get_directional_derivative(&mut self) -> Status {
        self.unsupported(F::GetDirectionalDerivative)
    }

    /// fmi2SetRealInputDerivatives: as [`Instance::set_real`], but not provided.
    pub fn set_real_input_derivatives(&mut self) -> Status {
        self.unsupported(F::SetRealInputDerivatives)
    }

    /// fmi2GetRealOutputDerivatives: Step Complete, Terminated, Error, but not provided.
    pub fn get_real_output_derivatives(&mut self) -> Status {
        self.unsupported(F::GetRealOutputDerivatives)
    }

    /// A function for a capability this FMU declares false: fmi2Error wherever it is called,
    /// with the reason why in the states the table allows it.
    fn unsupported(&mut self, function: F) -> Status {
        debug_assert_eq!(self.api, Api::Fmi2, "FMI 3.0 refuses capabilities in instance::fmi3");
        let capability = function.unsupported_capability().unwrap_or("the capability");
        let outcome = self
            .check(function)
            .and_then(|()| Err(format!("not supported ({capability} is false in modelDescription.xml)")));
        self.finish(function, outcome)
    }

    // ---- status --------------------------------------------------------------------------

    /// fmi2GetStatus: Step Complete, Terminated. Nothing to report for a synchronous FMU
    /// (FMI 2.0.5, 4.2.3), so fmi2Discard.
    pub fn status(&mut self, _kind: Option<StatusKind>) -> Status {
        self.no_status(F::GetStatus)
    }

    /// fmi2GetIntegerStatus: as [`Instance::status`].
    pub fn integer_status(&mut self, _kind: Option<StatusKind>) -> Status {
        self.no_status(F::GetIntegerStatus)
    }

    /// fmi2GetStringStatus: as [`Instance::status`].
    pub fn string_status(&mut self, _kind: Option<StatusKind>) -> Status {
        self.no_status(F::GetStringStatus)
    }

    fn no_status(&mut self, function: F) -> Status {
        match self.check(function) {
            Ok(()) => Status::Discard,
            Err(reason) => self.finish(function, Err(reason)),
        }
    }

    /// fmi2GetRealStatus: as [`Instance::status`]; fmi2LastSuccessfulTime is the time of the
    /// last communication point, every other kind is fmi2Discard.
    pub fn real_status(&mut self, kind: Option<StatusKind>, value: &mut f64) -> Status {
        match self.check(F::GetRealStatus) {
            Err(reason) => self.finish(F::GetRealStatus, Err(reason)),
            Ok(()) if kind == Some(StatusKind::LastSuccessfulTime) => {
                *value = self.time;
                Status::Ok
            }
            Ok(()) => Status::Discard,
        }
    }

    /// fmi2GetBooleanStatus: as [`Instance::status`]; fmi2Terminated is false (the FMU never
    /// ends a simulation by itself), every other kind is fmi2Discard.
    pub fn boolean_status(&mut self, kind: Option<StatusKind>, value: &mut bool) -> Status {
        match self.check(F::GetBooleanStatus) {
            Err(reason) => self.finish(F::GetBooleanStatus, Err(reason)),
            Ok(()) if kind == Some(StatusKind::Terminated) => {
                *value = false;
                Status::Ok
            }
            Ok(()) => Status::Discard,
        }
    }

    // ---- FMU state -----------------------------------------------------------------------
    // Get/Set/Free/(De)Serialize FMU state are allowed in every state an instance can be in
    // (FMI 2.0.5 table: instantiated, init, stepComplete, stepFailed, stepCanceled,
    // terminated, error); which handles exist is the C layer's business.

    /// fmi2GetFMUstate: the instance now; in Error, as it was before the rejected call.
    pub fn snapshot(&self) -> Snapshot<M> {
        Snapshot {
            state: if self.state == State::Error { self.good_state } else { self.state },
            model: self.model.clone(),
            experiment: self.experiment,
            time: self.time,
            initial_outputs_stale: self.initial_outputs_stale,
            model_exchange: self.interface == Interface::ModelExchange,
        }
    }

    /// fmi2SetFMUstate: fmi2Error if the snapshot is of the other interface.
    pub fn restore(&mut self, snapshot: &Snapshot<M>) -> Status {
        // Step Mode occurs in Co-Simulation only, Clock Activation Mode in Scheduled Execution.
        let se = self.interface == Interface::ScheduledExecution;
        if (snapshot.state == SC && se) || (snapshot.state == CA && !se) {
            let (theirs, ours) = if se {
                ("Co-Simulation", "Scheduled Execution")
            } else {
                ("Scheduled Execution", self.interface.name())
            };
            return self.reject(
                F::SetFMUstate,
                &format!("the FMU state is of a {theirs} instance, this is a {ours} instance"),
            );
        }
        if snapshot.model_exchange != (self.interface == Interface::ModelExchange) {
            let (theirs, ours) = if snapshot.model_exchange {
                ("Model Exchange", "Co-Simulation")
            } else {
                ("Co-Simulation", "Model Exchange")
            };
            return self.reject(
                F::SetFMUstate,
                &format!("the FMU state is of a {theirs} instance, this is a {ours} instance"),
            );
        }
        self.state = snapshot.state;
        self.good_state = snapshot.state;
        self.model = snapshot.model.clone();
        self.experiment = snapshot.experiment;
        self.time = snapshot.time;
        self.initial_outputs_stale = snapshot.initial_outputs_stale;
        let message = format!("restored, in {} at t = {}", self.state_name(self.state), Num(self.time));
        self.log_event(F::SetFMUstate, &message);
        Status::Ok
    }

    /// fmi2DeSerializeFMUstate: the snapshot `bytes` encode, or fmi2Error with the reason.
    pub fn deserialize(&mut self, bytes: &[u8]) -> Result<Snapshot<M>, Status> {
        deserialize::<M>(bytes).map_err(|reason| self.reject(F::DeSerializeFMUstate, &reason))
    }
}

/// A Real variable as get/set need it, flattened out of the declaration once per instance.
struct RealSlot<M: 'static> {
    variable: &'static Variable<M>,
    get: fn(&M) -> f64,
    set: Option<fn(&mut M, f64)>,
    min: f64,
    max: f64,
    /// Input or tunable parameter: settable in step mode.
    settable_in_step: bool,
    parameter: bool,
}

/// A number as an FMI user writes it: `0`, `2`, `0.0289`, `1e-8`, `-1e6`, `inf`.
struct Num(f64);

impl fmt::Display for Num {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let x = self.0;
        let magnitude = x.abs();
        if !x.is_finite() || x == 0.0 || (1e-4..1e6).contains(&magnitude) {
            write!(f, "{x}")
        } else {
            write!(f, "{x:e}")
        }
    }
}

/// `allowed`: the states of the instance's interface the function is allowed in; `spec`: all
/// those of the spec's table (FMI 3.0 names them when the instance never enters any).
#[cold]
fn illegal_call_sequence(api: Api, state: State, allowed: &[State], spec: &[State]) -> String {
    let names = |states: &[State]| -> String {
        match states {
            [only] => only.name_in(api).to_string(),
            [first @ .., last] => {
                let first: Vec<&str> = first.iter().map(|s| s.name_in(api)).collect();
                format!("{} or {}", first.join(", "), last.name_in(api))
            }
            [] => String::new(),
        }
    };
    let allowed = match (allowed, api) {
        ([], Api::Fmi2) => "only in Step In Progress, which this FMU never enters".to_string(),
        ([], Api::Fmi3) if spec.is_empty() => "in no state this FMU enters".to_string(),
        ([], Api::Fmi3) => format!("only in {}, which this instance never enters", names(spec)),
        (states, _) => format!("only in {}", names(states)),
    };
    format!("illegal call sequence: not allowed in state {} ({allowed})", state.name_in(api))
}

/// The experiment of fmi2SetupExperiment / fmi3EnterInitializationMode, or why not.
fn checked_experiment(start: f64, stop: Option<f64>) -> Result<Experiment, String> {
    if !start.is_finite() {
        return Err(format!("startTime {} is not finite", Num(start)));
    }
    if let Some(stop) = stop {
        if !(stop.is_finite() && stop >= start) {
            return Err(format!("stopTime {} is not a finite time >= startTime {}", Num(stop), Num(start)));
        }
    }
    Ok(Experiment { start, stop })
}

/// "startTime 0, stopTime 10" for the log.
fn describe_experiment(start: f64, stop: Option<f64>) -> String {
    let stop = match stop {
        Some(stop) => format!("stopTime {}", Num(stop)),
        None => "no stop time".to_string(),
    };
    format!("startTime {}, {stop}", Num(start))
}

#[cold]
fn unknown_reference(type_name: &str, vr: u32) -> String {
    format!("unknown {type_name} value reference {vr}")
}

#[cold]
fn out_of_range<M>(variable: &Variable<M>, value: f64) -> String {
    if value.is_finite() {
        format!(
            "\"{}\" = {} is outside its range (min {}, max {})",
            variable.name,
            Num(value),
            Num(variable.min),
            Num(variable.max)
        )
    } else {
        format!("\"{}\" = {value} is not finite", variable.name)
    }
}

/// Applies (Real value reference, value) pairs already checked against `reals`.
fn apply_reals<M: Model>(model: &mut M, reals: &[RealSlot<M>], pairs: impl Iterator<Item = (u32, f64)>) {
    for (vr, value) in pairs {
        if let Some(set) = reals[vr as usize].set {
            set(model, value);
        }
    }
}
