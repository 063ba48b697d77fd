//! One FMU instance: the FMI 2.0 Co-Simulation state machine, get/set dispatch over the
//! model's declaration, time bookkeeping and logging. Generic over the model; no C here
//! (the logger callback is wrapped by [`super::ffi::Logger`]).

use super::ffi::{FmuStates, Logger};
use super::model::{Access, Causality, Model, Variability, Variable, with_start_values};
use super::fmu_state::Snapshot;
use super::status::Status;

/// The states of the spec's table (FMI 2.0.5, section 4.2.4) that a synchronous FMU can be in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum State {
    Instantiated,
    InitializationMode,
    StepComplete,
    Terminated,
    /// After any `fmi2Error`: only Reset, FreeInstance, the FMU-state functions and debug
    /// reads are accepted.
    Error,
}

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

pub struct Instance<M: Model> {
    pub(crate) logger: Logger,
    pub(crate) state: State,
    /// The last state before an error: a rejected call changed nothing, so a snapshot taken
    /// in Error resumes from here.
    good_state: State,
    pub(crate) model: M,
    /// Index into `M::VARIABLES` by value reference, per base type.
    reals: Vec<RealSlot<M>>,
    integer_vars: Vec<usize>,
    boolean_vars: Vec<usize>,
    log_mask: u8,
    experiment: Option<Experiment>,
    /// Time of the next communication point (after initialization).
    pub(crate) time: f64,
    /// Inputs or parameters changed in Initialization Mode since the outputs were computed.
    initial_outputs_stale: bool,
    /// FMU states handed out and not yet freed (freed with the instance).
    pub(crate) fmu_states: FmuStates,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Experiment {
    pub start: f64,
    pub stop: Option<f64>,
}

/// The result of an FMI call: `Err` carries the reason that is logged.
type Outcome = Result<(), String>;

/// Where fmi2GetXXX is allowed (Error "for debugging"; Instantiated is not in the table).
const READABLE: [State; 4] = [State::InitializationMode, State::StepComplete, State::Terminated, State::Error];
/// Where fmi2SetXXX is allowed at all, even with no variables (which ones: [`Instance::check_settable`]).
const SETTABLE: [State; 3] = [State::Instantiated, State::InitializationMode, State::StepComplete];

impl<M: Model> Instance<M> {
    pub fn new(logger: Logger, logging_on: bool) -> Self {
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
                    settable_in_step: v.causality == Causality::Input || v.variability == Variability::Tunable,
                    parameter: v.causality == Causality::Parameter,
                }),
                Access::Integer { .. } => integer_vars.push(i),
                Access::Boolean { .. } => boolean_vars.push(i),
            }
        }
        Instance {
            logger,
            state: State::Instantiated,
            good_state: State::Instantiated,
            model: with_start_values::<M>(),
            reals,
            integer_vars,
            boolean_vars,
            log_mask: if logging_on { LOG_ALL } else { LOG_ERROR },
            experiment: None,
            time: 0.0,
            initial_outputs_stale: true,
            fmu_states: FmuStates::default(),
        }
    }

    // ---- logging -------------------------------------------------------------------------

    pub fn log_error(&self, function: &str, reason: &str) {
        if self.log_mask & LOG_ERROR != 0 {
            self.logger.log(Status::Error, "logStatusError", &format!("{function}: {reason}"));
        }
    }

    fn log_event(&self, message: &str) {
        if self.log_mask & LOG_EVENTS != 0 {
            self.logger.log(Status::Ok, "logEvents", message);
        }
    }

    fn log_warning(&self, function: &str, message: &str) {
        if self.log_mask & LOG_WARNING != 0 {
            self.logger.log(Status::Warning, "logStatusWarning", &format!("{function}: {message}"));
        }
    }

    /// Rejects a call: logs the reason, enters the Error state, returns `fmi2Error`.
    pub fn reject(&mut self, function: &str, reason: &str) -> Status {
        self.finish(function, Err(reason.to_string()))
    }

    /// Turns an outcome into a status: an error is logged and puts the instance into the
    /// Error state; the model data stay as they were before the call.
    fn finish(&mut self, function: &str, outcome: Outcome) -> Status {
        match outcome {
            Ok(()) => Status::Ok,
            Err(reason) => {
                self.log_error(function, &reason);
                self.enter_error();
                Status::Error
            }
        }
    }

    pub(crate) fn enter_error(&mut self) {
        if self.state != State::Error {
            self.good_state = self.state;
        }
        self.state = State::Error;
    }

    fn require(&self, allowed: &[State]) -> Outcome {
        if allowed.contains(&self.state) {
            Ok(())
        } else {
            Err(format!("illegal call sequence: not allowed in state {:?}", self.state))
        }
    }

    // ---- common functions ----------------------------------------------------------------

    pub fn set_debug_logging(&mut self, on: bool, categories: &[&str]) -> Status {
        let mut mask = 0u8;
        for &name in categories {
            mask |= match name {
                "logEvents" => LOG_EVENTS,
                "logStatusWarning" => LOG_WARNING,
                "logStatusError" => LOG_ERROR,
                "logAll" => LOG_ALL,
                other => {
                    let reason = format!("unknown log category \"{other}\"");
                    return self.finish("fmi2SetDebugLogging", Err(reason));
                }
            };
        }
        if categories.is_empty() {
            mask = LOG_ALL;
        }
        if on { self.log_mask |= mask } else { self.log_mask &= !mask }
        Status::Ok
    }

    pub fn setup_experiment(&mut self, start: f64, stop: Option<f64>) -> Status {
        let outcome = self.require(&[State::Instantiated]).and_then(|()| {
            if !start.is_finite() {
                return Err(format!("startTime {start} is not finite"));
            }
            if let Some(stop) = stop {
                if !(stop.is_finite() && stop >= start) {
                    return Err(format!("stopTime {stop} is not a finite time >= startTime {start}"));
                }
            }
            self.experiment = Some(Experiment { start, stop });
            Ok(())
        });
        if outcome.is_ok() {
            self.log_event(&format!("fmi2SetupExperiment: startTime {start}, stopTime {stop:?}"));
        }
        self.finish("fmi2SetupExperiment", outcome)
    }

    pub fn enter_initialization_mode(&mut self) -> Status {
        let outcome = self.require(&[State::Instantiated]).and_then(|()| {
            let experiment = self
                .experiment
                .ok_or("fmi2SetupExperiment must be called before fmi2EnterInitializationMode")?;
            self.model.validate_parameters()?;
            self.model.initialize(experiment.start)?;
            self.initial_outputs_stale = false;
            self.state = State::InitializationMode;
            Ok(())
        });
        self.finish("fmi2EnterInitializationMode", outcome)
    }

    pub fn exit_initialization_mode(&mut self) -> Status {
        let outcome = self.require(&[State::InitializationMode]).and_then(|()| {
            self.refresh_initial_outputs()?;
            self.time = self.experiment.map_or(0.0, |e| e.start);
            self.state = State::StepComplete;
            Ok(())
        });
        if outcome.is_ok() {
            self.log_event("fmi2ExitInitializationMode: step mode");
        }
        self.finish("fmi2ExitInitializationMode", outcome)
    }

    pub fn terminate(&mut self) -> Status {
        let outcome = self.require(&[State::StepComplete]).map(|()| self.state = State::Terminated);
        self.finish("fmi2Terminate", outcome)
    }

    pub fn reset(&mut self) -> Status {
        // Allowed in every state an instance can be in.
        self.model = with_start_values::<M>();
        self.experiment = None;
        self.time = 0.0;
        self.initial_outputs_stale = true;
        self.state = State::Instantiated;
        self.log_event("fmi2Reset: back to Instantiated");
        Status::Ok
    }

    fn refresh_initial_outputs(&mut self) -> Outcome {
        if self.initial_outputs_stale {
            let start = self.experiment.map_or(0.0, |e| e.start);
            // Computed on a copy so that a failure leaves the last good outputs in place.
            let mut next = self.model.clone();
            next.initialize(start)?;
            self.model = next;
            self.initial_outputs_stale = false;
        }
        Ok(())
    }

    // ---- get / set -----------------------------------------------------------------------

    /// The Boolean variable with value reference `vr`.
    fn boolean(&self, vr: u32) -> Result<&'static Variable<M>, String> {
        self.boolean_vars.get(vr as usize).map(|&i| &M::VARIABLES[i]).ok_or_else(|| unknown_reference("Boolean", vr))
    }

    /// The Integer variable with value reference `vr`.
    fn integer(&self, vr: u32) -> Result<&'static Variable<M>, String> {
        self.integer_vars.get(vr as usize).map(|&i| &M::VARIABLES[i]).ok_or_else(|| unknown_reference("Integer", vr))
    }


    fn check_readable(&mut self, function: &str) -> Outcome {
        self.require(&READABLE).map_err(|e| format!("{e} (outputs exist from Initialization Mode on)"))?;
        if self.state == State::InitializationMode {
            self.refresh_initial_outputs().map_err(|e| format!("{function}: {e}"))?;
        }
        Ok(())
    }

    pub fn get_real(&mut self, vrs: &[u32], values: &mut [f64]) -> Status {
        let outcome = self.check_readable("fmi2GetReal").and_then(|()| {
            for (&vr, value) in vrs.iter().zip(values.iter_mut()) {
                let Some(slot) = self.reals.get(vr as usize) else {
                    return Err(unknown_reference("Real", vr));
                };
                *value = (slot.get)(&self.model);
            }
            Ok(())
        });
        self.finish("fmi2GetReal", outcome)
    }

    pub fn get_boolean(&mut self, vrs: &[u32], values: &mut [i32]) -> Status {
        let outcome = self.check_readable("fmi2GetBoolean").and_then(|()| {
            for (vr, value) in vrs.iter().zip(values.iter_mut()) {
                match self.boolean(*vr)?.access {
                    Access::Boolean { get, .. } => *value = get(&self.model) as i32,
                    _ => unreachable!("boolean table holds Booleans"),
                }
            }
            Ok(())
        });
        self.finish("fmi2GetBoolean", outcome)
    }

    pub fn get_integer(&mut self, vrs: &[u32], values: &mut [i32]) -> Status {
        let outcome = self.check_readable("fmi2GetInteger").and_then(|()| {
            for (vr, value) in vrs.iter().zip(values.iter_mut()) {
                match self.integer(*vr)?.access {
                    Access::Integer { get, .. } => *value = get(&self.model),
                    _ => unreachable!("integer table holds Integers"),
                }
            }
            Ok(())
        });
        self.finish("fmi2GetInteger", outcome)
    }

    pub fn set_integer(&mut self, vrs: &[u32], values: &[i32]) -> Status {
        let outcome = (|| {
            self.require(&SETTABLE)?;
            for (&vr, &value) in vrs.iter().zip(values) {
                let variable = self.integer(vr)?;
                self.check_settable(variable)?;
                if !(f64::from(value) >= variable.min && f64::from(value) <= variable.max) {
                    return Err(format!(
                        "\"{}\" = {value} is outside its range [{}, {}]",
                        variable.name, variable.min, variable.max
                    ));
                }
            }
            let mut next = self.model.clone();
            for (&vr, &value) in vrs.iter().zip(values) {
                if let Access::Integer { set: Some(set), .. } = M::VARIABLES[self.integer_vars[vr as usize]].access {
                    set(&mut next, value);
                }
            }
            next.validate_parameters()?;
            self.model = next;
            if self.state == State::InitializationMode {
                self.initial_outputs_stale = true;
            }
            Ok(())
        })();
        self.finish("fmi2SetInteger", outcome)
    }

    /// Whether `variable` may be set now, by the spec's table, with the documented leniency
    /// that inputs may also be set in Instantiated (fmpy and the Reference FMUs do so).
    fn check_settable(&self, variable: &Variable<M>) -> Outcome {
        let ok = match (self.state, variable.causality, variable.variability) {
            (_, Causality::Output, _) => {
                return Err(format!("\"{}\" is an output and cannot be set", variable.name));
            }
            (State::Instantiated | State::InitializationMode, _, _) => true,
            (State::StepComplete, Causality::Input, _) => true,
            (State::StepComplete, Causality::Parameter, Variability::Tunable) => true,
            (State::StepComplete, Causality::Parameter, _) => {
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
            Err(format!("illegal call sequence: cannot set \"{}\" in state {:?}", variable.name, self.state))
        }
    }

    pub fn set_real(&mut self, vrs: &[u32], values: &[f64]) -> Status {
        let outcome = self.set_real_checked(vrs, values);
        self.finish("fmi2SetReal", outcome)
    }

    fn set_real_checked(&mut self, vrs: &[u32], values: &[f64]) -> Outcome {
        // Check everything first, so that a rejected call changes nothing; the state also for
        // an empty call.
        self.require(&SETTABLE)?;
        let mut touches_parameter = false;
        let step_mode = self.state == State::StepComplete;
        for (&vr, &value) in vrs.iter().zip(values) {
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
        if vrs.is_empty() {
            return Ok(());
        }
        if touches_parameter {
            // Parameters are rare and may be inconsistent together: try them on a copy.
            let mut next = self.model.clone();
            apply_reals(&mut next, &self.reals, vrs, values);
            next.validate_parameters()?;
            self.model = next;
        } else {
            apply_reals(&mut self.model, &self.reals, vrs, values);
        }
        if self.state == State::InitializationMode {
            self.initial_outputs_stale = true;
        }
        if self.state == State::Instantiated && !touches_parameter {
            self.log_warning("fmi2SetReal", "inputs set in Instantiated (accepted; the spec allows it from Initialization Mode)");
        }
        Ok(())
    }

    pub fn set_boolean(&mut self, vrs: &[u32], values: &[i32]) -> Status {
        let outcome = (|| {
            self.require(&SETTABLE)?;
            for &vr in vrs {
                self.check_settable(self.boolean(vr)?)?;
            }
            let mut next = self.model.clone();
            for (&vr, &value) in vrs.iter().zip(values) {
                if let Access::Boolean { set: Some(set), .. } = M::VARIABLES[self.boolean_vars[vr as usize]].access {
                    set(&mut next, value != 0);
                }
            }
            next.validate_parameters()?;
            self.model = next;
            if self.state == State::InitializationMode {
                self.initial_outputs_stale = true;
            }
            Ok(())
        })();
        self.finish("fmi2SetBoolean", outcome)
    }

    /// String: these FMUs declare none, so only empty calls succeed, and only in
    /// the states where getting (`setting == false`) or setting is allowed.
    pub fn no_variables_of_type(&mut self, function: &str, type_name: &str, setting: bool, vrs: &[u32]) -> Status {
        let outcome = self.require(if setting { &SETTABLE } else { &READABLE }).and_then(|()| match vrs.first() {
            None => Ok(()),
            Some(vr) => Err(format!("unknown {type_name} value reference {vr} (this FMU has no {type_name} variables)")),
        });
        self.finish(function, outcome)
    }

    // ---- stepping ------------------------------------------------------------------------

    pub fn do_step(&mut self, t: f64, h: f64) -> Status {
        let outcome = self.require(&[State::StepComplete]).and_then(|()| {
            if !(t.is_finite() && h.is_finite()) {
                return Err(format!("communication point t = {t} and step h = {h} must be finite"));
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
        self.finish("fmi2DoStep", outcome)
    }

    pub fn last_successful_time(&self) -> f64 {
        self.time
    }

    // ---- FMU state -----------------------------------------------------------------------

    /// Get/Set/Free/(De)Serialize FMU state are allowed in every state an instance can be in
    /// (FMI 2.0.5 table: instantiated, init, stepComplete, stepFailed, stepCanceled,
    /// terminated, error).
    pub fn snapshot(&self) -> Snapshot<M> {
        Snapshot {
            state: if self.state == State::Error { self.good_state } else { self.state },
            model: self.model.clone(),
            experiment: self.experiment,
            time: self.time,
            initial_outputs_stale: self.initial_outputs_stale,
        }
    }

    pub fn restore(&mut self, snapshot: &Snapshot<M>) {
        self.state = snapshot.state;
        self.good_state = snapshot.state;
        self.model = snapshot.model.clone();
        self.experiment = snapshot.experiment;
        self.time = snapshot.time;
        self.initial_outputs_stale = snapshot.initial_outputs_stale;
        self.log_event(&format!("fmi2SetFMUstate: restored state {:?} at t = {}", self.state, self.time));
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

#[cold]
fn unknown_reference(type_name: &str, vr: u32) -> String {
    format!("unknown {type_name} value reference {vr}")
}

#[cold]
fn out_of_range<M>(variable: &Variable<M>, value: f64) -> String {
    if value.is_finite() {
        format!("\"{}\" = {value:e} is outside its range [{:e}, {:e}]", variable.name, variable.min, variable.max)
    } else {
        format!("\"{}\" = {value} is not finite", variable.name)
    }
}

/// Applies values already checked against `reals`.
fn apply_reals<M: Model>(model: &mut M, reals: &[RealSlot<M>], vrs: &[u32], values: &[f64]) {
    for (&vr, &value) in vrs.iter().zip(values) {
        if let Some(set) = reals[vr as usize].set {
            set(model, value);
        }
    }
}
