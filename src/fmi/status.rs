//! The plain FMI enums as Rust types: `fmi2Status`, `fmi2StatusKind` and the states of the
//! Co-Simulation state machine, each with the name an FMI user reads in a log. A leaf: it
//! imports nothing.

use std::fmt;

/// `fmi2Status` (C enum, `int`).
#[repr(i32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Status {
    Ok = 0,
    Warning = 1,
    Discard = 2,
    Error = 3,
    Fatal = 4,
    Pending = 5,
}

/// `fmi2StatusKind` (C enum, `int`): what fmi2Get*Status is asked about.
#[repr(i32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StatusKind {
    DoStepStatus = 0,
    PendingStatus = 1,
    LastSuccessfulTime = 2,
    Terminated = 3,
}

impl StatusKind {
    /// The kind with C value `kind`, `None` for a value the standard does not define.
    pub fn from_c(kind: i32) -> Option<StatusKind> {
        [Self::DoStepStatus, Self::PendingStatus, Self::LastSuccessfulTime, Self::Terminated]
            .into_iter()
            .find(|k| *k as i32 == kind)
    }
}

/// The states of the spec's tables (FMI 2.0.5, 4.2.4 for Co-Simulation, 3.2.3 for Model
/// Exchange) that a synchronous FMU can be in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum State {
    Instantiated,
    InitializationMode,
    StepComplete,
    Terminated,
    /// Model Exchange: discrete states may change (fmi2NewDiscreteStates).
    EventMode,
    /// Model Exchange: the importer integrates; the discrete states are frozen.
    ContinuousTimeMode,
    /// After any `fmi2Error`: only Reset, FreeInstance, the FMU-state functions and debug
    /// reads are accepted.
    Error,
    /// FMI 3.0 Scheduled Execution: the importer activates model partitions.
    ClockActivationMode,
}

impl State {
    /// The states of a Co-Simulation instance.
    pub const ALL: [State; 5] = [
        State::Instantiated,
        State::InitializationMode,
        State::StepComplete,
        State::Terminated,
        State::Error,
    ];

    /// The states of a Model Exchange instance.
    pub const MODEL_EXCHANGE: [State; 6] = [
        State::Instantiated,
        State::InitializationMode,
        State::EventMode,
        State::ContinuousTimeMode,
        State::Terminated,
        State::Error,
    ];

    /// The states of an FMI 3.0 Scheduled Execution instance.
    pub const SCHEDULED_EXECUTION: [State; 5] = [
        State::Instantiated,
        State::InitializationMode,
        State::ClockActivationMode,
        State::Terminated,
        State::Error,
    ];

    /// The state's name as the FMI 2.0 standard writes it.
    pub const fn name(self) -> &'static str {
        match self {
            State::Instantiated => "Instantiated",
            State::InitializationMode => "Initialization Mode",
            State::StepComplete => "Step Complete",
            State::Terminated => "Terminated",
            State::EventMode => "Event Mode",
            State::ContinuousTimeMode => "Continuous-Time Mode",
            State::Error => "Error",
            State::ClockActivationMode => "Clock Activation Mode",
        }
    }

    /// The state's name in the standard of `api`: FMI 3.0 calls Step Complete "Step Mode".
    pub const fn name_in(self, api: Api) -> &'static str {
        match (self, api) {
            (State::StepComplete, Api::Fmi3) => "Step Mode",
            _ => self.name(),
        }
    }
}

/// The version of the C API an instance was created through: it names the functions and
/// states in the log, and FMI 3.0 has its own table of allowed states.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Api {
    Fmi2,
    Fmi3,
}

/// The FMI name (`Step Complete`), for log messages.
impl fmt::Display for State {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}
