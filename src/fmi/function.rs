//! The FMI 2.0 functions as one enum: each function's C name, the interface it belongs to,
//! the states the spec's tables allow it in (FMI 2.0.5, 4.2.4 and 3.2.3) and, for the
//! functions of capabilities these FMUs declare false, the capability. The exported symbols,
//! the log texts and the state checks all read it, so a function's name is spelled once.

use super::status::State;
use super::status::State::{
    ContinuousTimeMode as CT, Error as ERR, EventMode as EV, InitializationMode as INIT,
    Instantiated as INST, StepComplete as SC, Terminated as TERM,
};

/// The interface a function belongs to, when it is not common to both.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Interface {
    CoSimulation,
    ModelExchange,
    /// FMI 3.0 only.
    ScheduledExecution,
}

impl Interface {
    /// The states an instance of this interface can be in.
    pub fn states(self) -> &'static [State] {
        match self {
            Interface::CoSimulation => &State::ALL,
            Interface::ModelExchange => &State::MODEL_EXCHANGE,
            Interface::ScheduledExecution => &State::SCHEDULED_EXECUTION,
        }
    }

    /// The interface's name as the standard writes it.
    pub const fn name(self) -> &'static str {
        match self {
            Interface::CoSimulation => "Co-Simulation",
            Interface::ModelExchange => "Model Exchange",
            Interface::ScheduledExecution => "Scheduled Execution",
        }
    }
}

/// Every state an instance can be in. The sets below are the rows of both tables (CS and ME);
/// a Co-Simulation instance is never in Event or Continuous-Time Mode, a Model Exchange one
/// never in Step Complete, and the messages name only the states of the instance's interface.
const LIVE: &[State] = &[INST, INIT, SC, EV, CT, TERM, ERR];
/// fmi2GetXXX (Error "for debugging"), fmi2GetDirectionalDerivative.
const READABLE: &[State] = &[INIT, SC, EV, CT, TERM, ERR];
/// fmi2SetXXX, fmi2SetRealInputDerivatives (which variables: the instance decides).
const SETTABLE: &[State] = &[INST, INIT, SC, EV, CT];
/// fmi2GetRealOutputDerivatives.
const OUTPUT_DERIVATIVES: &[State] = &[SC, TERM, ERR];
/// fmi2Get*Status (and stepInProgress, stepFailed, which never occur here).
const STATUS_READABLE: &[State] = &[SC, TERM];
/// fmi2CancelStep: only in stepInProgress, which a synchronous FMU never enters.
const NOWHERE: &[State] = &[];
/// fmi2GetEventIndicators, fmi2GetContinuousStates.
const STATES_READABLE: &[State] = &[INIT, EV, CT, TERM, ERR];
/// fmi2GetDerivatives.
const DERIVATIVES_READABLE: &[State] = &[EV, CT, TERM, ERR];
/// fmi2GetNominalsOfContinuousStates.
const NOMINALS_READABLE: &[State] = &[INST, EV, CT, TERM, ERR];

/// Declares [`FmiFunction`]: `Variant: interface, allowed states, capability;` where the
/// variant is the C name without its `fmi2` prefix.
macro_rules! fmi_functions {
    ($($variant:ident: $interface:expr, $states:expr, $capability:expr;)*) => {
        /// One FMI 2.0 function; the variant is the C name without `fmi2`.
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
        pub enum FmiFunction {
            $($variant,)*
        }

        impl FmiFunction {
            /// Every function, Co-Simulation's 34 first, then Model Exchange's 10.
            pub const ALL: &'static [FmiFunction] = &[$(FmiFunction::$variant,)*];

            /// The C name, e.g. `fmi2DoStep`.
            pub const fn name(self) -> &'static str {
                match self {
                    $(FmiFunction::$variant => concat!("fmi2", stringify!($variant)),)*
                }
            }

            /// `Some` for a function of one interface only (refused by an instance of the other).
            pub const fn interface(self) -> Option<Interface> {
                match self {
                    $(FmiFunction::$variant => $interface,)*
                }
            }

            /// The states the spec's table allows the function in (both interfaces' rows).
            pub const fn allowed_states(self) -> &'static [State] {
                match self {
                    $(FmiFunction::$variant => $states,)*
                }
            }

            /// For a function of a capability these FMUs declare false: the capability as the
            /// XML states it.
            pub const fn unsupported_capability(self) -> Option<&'static str> {
                match self {
                    $(FmiFunction::$variant => $capability,)*
                }
            }
        }
    };
}

const BOTH: Option<Interface> = None;
const CS: Option<Interface> = Some(Interface::CoSimulation);
const ME: Option<Interface> = Some(Interface::ModelExchange);

fmi_functions! {
    GetTypesPlatform: BOTH, LIVE, None;
    GetVersion: BOTH, LIVE, None;
    SetDebugLogging: BOTH, LIVE, None;
    Instantiate: BOTH, LIVE, None;
    FreeInstance: BOTH, LIVE, None;
    SetupExperiment: BOTH, &[INST], None;
    EnterInitializationMode: BOTH, &[INST], None;
    ExitInitializationMode: BOTH, &[INIT], None;
    Terminate: BOTH, &[SC, EV, CT], None;
    Reset: BOTH, LIVE, None;
    GetReal: BOTH, READABLE, None;
    GetInteger: BOTH, READABLE, None;
    GetBoolean: BOTH, READABLE, None;
    GetString: BOTH, READABLE, None;
    SetReal: BOTH, SETTABLE, None;
    SetInteger: BOTH, SETTABLE, None;
    SetBoolean: BOTH, SETTABLE, None;
    SetString: BOTH, SETTABLE, None;
    GetFMUstate: BOTH, LIVE, None;
    SetFMUstate: BOTH, LIVE, None;
    FreeFMUstate: BOTH, LIVE, None;
    SerializedFMUstateSize: BOTH, LIVE, None;
    SerializeFMUstate: BOTH, LIVE, None;
    DeSerializeFMUstate: BOTH, LIVE, None;
    GetDirectionalDerivative: BOTH, READABLE, Some("providesDirectionalDerivative");
    SetRealInputDerivatives: CS, SETTABLE, Some("canInterpolateInputs");
    GetRealOutputDerivatives: CS, OUTPUT_DERIVATIVES, Some("maxOutputDerivativeOrder > 0");
    DoStep: CS, &[SC], None;
    CancelStep: CS, NOWHERE, Some("canRunAsynchronuously");
    GetStatus: CS, STATUS_READABLE, None;
    GetRealStatus: CS, STATUS_READABLE, None;
    GetIntegerStatus: CS, STATUS_READABLE, None;
    GetBooleanStatus: CS, STATUS_READABLE, None;
    GetStringStatus: CS, STATUS_READABLE, None;
    EnterEventMode: ME, &[EV, CT], None;
    NewDiscreteStates: ME, &[EV], None;
    EnterContinuousTimeMode: ME, &[EV], None;
    CompletedIntegratorStep: ME, &[CT], None;
    SetTime: ME, &[EV, CT], None;
    SetContinuousStates: ME, &[CT], None;
    GetEventIndicators: ME, STATES_READABLE, None;
    GetContinuousStates: ME, STATES_READABLE, None;
    GetDerivatives: ME, DERIVATIVES_READABLE, None;
    GetNominalsOfContinuousStates: ME, NOMINALS_READABLE, None;
}

impl FmiFunction {
    /// Whether an FMU exports the function: every Co-Simulation one, and the Model Exchange
    /// ones if it has that interface too.
    pub fn exported(self, model_exchange: bool) -> bool {
        model_exchange || self.interface() != ME
    }

    /// A setter (fmi2Set*), as opposed to a getter.
    pub fn is_setter(self) -> bool {
        self.name().starts_with("fmi2Set")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thirty_four_co_simulation_and_ten_model_exchange_functions() {
        let cs = FmiFunction::ALL.iter().filter(|f| f.exported(false)).count();
        assert_eq!((cs, FmiFunction::ALL.len()), (34, 44));
        let mut names: Vec<&str> = FmiFunction::ALL.iter().map(|f| f.name()).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), 44);
        assert_eq!(FmiFunction::DeSerializeFMUstate.name(), "fmi2DeSerializeFMUstate");
    }
}
