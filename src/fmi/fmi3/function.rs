//! The FMI 3.0 functions as one enum, beside [`FmiFunction`] of FMI 2.0: each function's C
//! name, the interfaces it belongs to, the states FMI 3.0.2 allows it in (the "Allowed
//! Function Calls" of each state, chapters 2.3, 3.2, 4.2 and 5.2) and, for the functions of
//! capabilities these FMUs declare false, why not. The exported symbols, the log texts and the
//! state checks of an FMI 3.0 instance all read it.
//!
//! Our instances never enter Configuration, Reconfiguration, Intermediate Update or Clock
//! Update Mode (no structural parameters, no intermediate update, no output clocks), and a
//! Co-Simulation instance never enters Event Mode (hasEventMode is false): those columns of the
//! spec's table are left out.

use crate::fmi::function::{FmiFunction, Interface};
use crate::fmi::status::State::{
    ClockActivationMode as CA, ContinuousTimeMode as CT, Error as ERR, EventMode as EV,
    InitializationMode as INIT, Instantiated as INST, StepComplete as SM, Terminated as TERM,
};
use crate::fmi::status::{Api, State};

/// Every state; the common functions and the FMU-state functions ("FMU State Settable").
const LIVE: &[State] = &[INST, INIT, SM, EV, CT, CA, TERM, ERR];
/// fmi3Get{VariableType} (in Error "for debugging", as Terminated), the dependency functions.
const READABLE: &[State] = &[INST, INIT, SM, EV, CT, CA, TERM, ERR];
/// fmi3Set{VariableType} (which variables: the instance decides).
const SETTABLE: &[State] = &[INST, INIT, SM, EV, CT, CA];
/// fmi3GetDirectionalDerivative, fmi3GetAdjointDerivative.
const DERIVATIVES: &[State] = &[INIT, SM, EV, CT, CA, TERM, ERR];
/// fmi3GetContinuousStates, fmi3GetContinuousStateDerivatives, fmi3GetEventIndicators,
/// fmi3GetNominalsOfContinuousStates.
const ME_READABLE: &[State] = &[INIT, EV, CT, TERM, ERR];
/// fmi3GetNumberOfContinuousStates, fmi3GetNumberOfEventIndicators.
const ME_COUNTS: &[State] = &[INST, EV];
/// fmi3Terminate: the "Initialized" super state.
const INITIALIZED: &[State] = &[SM, EV, CT, CA];
/// fmi3GetOutputDerivatives.
const OUTPUT_DERIVATIVES: &[State] = &[SM, TERM, ERR];
/// fmi3EnterConfigurationMode.
const CONFIGURABLE: &[State] = &[INST, SM, EV, CA];
/// fmi3GetInterval*.
const INTERVAL_READABLE: &[State] = &[INIT, EV, CA];
/// fmi3ExitConfigurationMode: only in Configuration Mode, never entered.
const NOWHERE: &[State] = &[];

const ALL: &[Interface] = &[Interface::CoSimulation, Interface::ModelExchange, Interface::ScheduledExecution];
const CS: &[Interface] = &[Interface::CoSimulation];
const ME: &[Interface] = &[Interface::ModelExchange];
const SE: &[Interface] = &[Interface::ScheduledExecution];
const ME_CS: &[Interface] = &[Interface::ModelExchange, Interface::CoSimulation];

/// Why the functions of Configuration Mode are refused.
const NO_STRUCTURAL_PARAMETERS: Option<&str> =
    Some("this FMU has no structural parameters, so it has no Configuration Mode");

/// Declares [`Fmi3Function`]: `Variant: interfaces, allowed states, refusal;` where the
/// variant is the C name without its `fmi3` prefix.
macro_rules! fmi3_functions {
    ($($variant:ident: $interfaces:expr, $states:expr, $refusal:expr;)*) => {
        /// One FMI 3.0 function; the variant is the C name without `fmi3`.
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
        pub enum Fmi3Function {
            $($variant,)*
        }

        impl Fmi3Function {
            /// Every function of fmi3Functions.h, in its order.
            pub const ALL: &'static [Fmi3Function] = &[$(Fmi3Function::$variant,)*];

            /// The C name, e.g. `fmi3DoStep`.
            pub const fn name(self) -> &'static str {
                match self {
                    $(Fmi3Function::$variant => concat!("fmi3", stringify!($variant)),)*
                }
            }

            /// The interfaces whose instances may call it.
            pub const fn interfaces(self) -> &'static [Interface] {
                match self {
                    $(Fmi3Function::$variant => $interfaces,)*
                }
            }

            /// The states FMI 3.0.2 allows the function in (every interface's rows).
            pub const fn allowed_states(self) -> &'static [State] {
                match self {
                    $(Fmi3Function::$variant => $states,)*
                }
            }

            /// For a function of a capability these FMUs declare false (on every interface
            /// that has it): why it is refused, wherever it is called.
            pub const fn refusal(self) -> Option<&'static str> {
                match self {
                    $(Fmi3Function::$variant => $refusal,)*
                }
            }
        }
    };
}

fmi3_functions! {
    GetVersion: ALL, LIVE, None;
    SetDebugLogging: ALL, LIVE, None;
    InstantiateModelExchange: ME, LIVE, None;
    InstantiateCoSimulation: CS, LIVE, None;
    InstantiateScheduledExecution: SE, LIVE, None;
    FreeInstance: ALL, LIVE, None;
    EnterInitializationMode: ALL, &[INST], None;
    ExitInitializationMode: ALL, &[INIT], None;
    // Co-Simulation: from Step Mode if hasEventMode, which is false (refused by the instance).
    EnterEventMode: ME_CS, &[CT, SM], None;
    Terminate: ALL, INITIALIZED, None;
    Reset: ALL, LIVE, None;
    GetFloat32: ALL, READABLE, None;
    GetFloat64: ALL, READABLE, None;
    GetInt8: ALL, READABLE, None;
    GetUInt8: ALL, READABLE, None;
    GetInt16: ALL, READABLE, None;
    GetUInt16: ALL, READABLE, None;
    GetInt32: ALL, READABLE, None;
    GetUInt32: ALL, READABLE, None;
    GetInt64: ALL, READABLE, None;
    GetUInt64: ALL, READABLE, None;
    GetBoolean: ALL, READABLE, None;
    GetString: ALL, READABLE, None;
    GetBinary: ALL, READABLE, None;
    GetClock: ALL, &[EV], None;
    SetFloat32: ALL, SETTABLE, None;
    SetFloat64: ALL, SETTABLE, None;
    SetInt8: ALL, SETTABLE, None;
    SetUInt8: ALL, SETTABLE, None;
    SetInt16: ALL, SETTABLE, None;
    SetUInt16: ALL, SETTABLE, None;
    SetInt32: ALL, SETTABLE, None;
    SetUInt32: ALL, SETTABLE, None;
    SetInt64: ALL, SETTABLE, None;
    SetUInt64: ALL, SETTABLE, None;
    SetBoolean: ALL, SETTABLE, None;
    SetString: ALL, SETTABLE, None;
    SetBinary: ALL, SETTABLE, None;
    SetClock: ALL, &[EV], None;
    GetNumberOfVariableDependencies: ALL, READABLE,
        Some("providesPerElementDependencies is false in modelDescription.xml");
    GetVariableDependencies: ALL, READABLE,
        Some("providesPerElementDependencies is false in modelDescription.xml");
    GetFMUState: ALL, LIVE, None;
    SetFMUState: ALL, LIVE, None;
    FreeFMUState: ALL, LIVE, None;
    SerializedFMUStateSize: ALL, LIVE, None;
    SerializeFMUState: ALL, LIVE, None;
    DeserializeFMUState: ALL, LIVE, None;
    // Model Exchange provides both; Co-Simulation and Scheduled Execution declare them false
    // (refused by the instance).
    GetDirectionalDerivative: ALL, DERIVATIVES, None;
    GetAdjointDerivative: ALL, DERIVATIVES, None;
    EnterConfigurationMode: ALL, CONFIGURABLE, NO_STRUCTURAL_PARAMETERS;
    ExitConfigurationMode: ALL, NOWHERE, NO_STRUCTURAL_PARAMETERS;
    GetIntervalDecimal: ALL, INTERVAL_READABLE, None;
    GetIntervalFraction: ALL, INTERVAL_READABLE, None;
    GetShiftDecimal: ALL, &[INIT], None;
    GetShiftFraction: ALL, &[INIT], None;
    SetIntervalDecimal: ALL, &[INIT], None;
    SetIntervalFraction: ALL, &[INIT], None;
    SetShiftDecimal: ALL, &[INIT], None;
    SetShiftFraction: ALL, &[INIT], None;
    EvaluateDiscreteStates: ME_CS, &[EV],
        Some("providesEvaluateDiscreteStates is false in modelDescription.xml");
    UpdateDiscreteStates: ME_CS, &[EV], None;
    EnterContinuousTimeMode: ME, &[EV], None;
    CompletedIntegratorStep: ME, &[CT], None;
    SetTime: ME, &[CT], None;
    SetContinuousStates: ME, &[CT], None;
    GetContinuousStateDerivatives: ME, ME_READABLE, None;
    GetEventIndicators: ME, ME_READABLE, None;
    GetContinuousStates: ME, ME_READABLE, None;
    GetNominalsOfContinuousStates: ME, ME_READABLE, None;
    GetNumberOfEventIndicators: ME, ME_COUNTS, None;
    GetNumberOfContinuousStates: ME, ME_COUNTS, None;
    EnterStepMode: CS, &[EV], None;
    GetOutputDerivatives: CS, OUTPUT_DERIVATIVES,
        Some("maxOutputDerivativeOrder is 0 in modelDescription.xml");
    DoStep: CS, &[SM], None;
    ActivateModelPartition: SE, &[CA], None;
}

impl Fmi3Function {
    /// The FMI 3.0 function that a shared method of the instance serves when it runs for an
    /// FMI 3.0 instance; `None` for the FMI 2.0 functions FMI 3.0 dropped.
    pub const fn counterpart(f: FmiFunction) -> Option<Fmi3Function> {
        use Fmi3Function as F3;
        use FmiFunction as F2;
        Some(match f {
            F2::GetVersion => F3::GetVersion,
            F2::SetDebugLogging => F3::SetDebugLogging,
            F2::Instantiate => F3::InstantiateCoSimulation,
            F2::FreeInstance => F3::FreeInstance,
            F2::SetupExperiment | F2::EnterInitializationMode => F3::EnterInitializationMode,
            F2::ExitInitializationMode => F3::ExitInitializationMode,
            F2::Terminate => F3::Terminate,
            F2::Reset => F3::Reset,
            F2::GetReal => F3::GetFloat64,
            F2::GetInteger => F3::GetInt32,
            F2::GetBoolean => F3::GetBoolean,
            F2::GetString => F3::GetString,
            F2::SetReal => F3::SetFloat64,
            F2::SetInteger => F3::SetInt32,
            F2::SetBoolean => F3::SetBoolean,
            F2::SetString => F3::SetString,
            F2::GetFMUstate => F3::GetFMUState,
            F2::SetFMUstate => F3::SetFMUState,
            F2::FreeFMUstate => F3::FreeFMUState,
            F2::SerializedFMUstateSize => F3::SerializedFMUStateSize,
            F2::SerializeFMUstate => F3::SerializeFMUState,
            F2::DeSerializeFMUstate => F3::DeserializeFMUState,
            F2::GetDirectionalDerivative => F3::GetDirectionalDerivative,
            F2::GetRealOutputDerivatives => F3::GetOutputDerivatives,
            F2::DoStep => F3::DoStep,
            F2::EnterEventMode => F3::EnterEventMode,
            F2::NewDiscreteStates => F3::UpdateDiscreteStates,
            F2::EnterContinuousTimeMode => F3::EnterContinuousTimeMode,
            F2::CompletedIntegratorStep => F3::CompletedIntegratorStep,
            F2::SetTime => F3::SetTime,
            F2::SetContinuousStates => F3::SetContinuousStates,
            F2::GetEventIndicators => F3::GetEventIndicators,
            F2::GetContinuousStates => F3::GetContinuousStates,
            F2::GetDerivatives => F3::GetContinuousStateDerivatives,
            F2::GetNominalsOfContinuousStates => F3::GetNominalsOfContinuousStates,
            F2::GetTypesPlatform
            | F2::SetRealInputDerivatives
            | F2::CancelStep
            | F2::GetStatus
            | F2::GetRealStatus
            | F2::GetIntegerStatus
            | F2::GetBooleanStatus
            | F2::GetStringStatus => return None,
        })
    }

    /// The fmi3Instantiate* function of an interface.
    pub const fn instantiate(interface: Interface) -> Fmi3Function {
        match interface {
            Interface::CoSimulation => Fmi3Function::InstantiateCoSimulation,
            Interface::ModelExchange => Fmi3Function::InstantiateModelExchange,
            Interface::ScheduledExecution => Fmi3Function::InstantiateScheduledExecution,
        }
    }
}

/// A function of either API, as the instance logs and checks it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Call {
    Fmi2(FmiFunction),
    Fmi3(Fmi3Function),
}

impl From<FmiFunction> for Call {
    fn from(f: FmiFunction) -> Call {
        Call::Fmi2(f)
    }
}

impl From<Fmi3Function> for Call {
    fn from(f: Fmi3Function) -> Call {
        Call::Fmi3(f)
    }
}

impl Call {
    /// The function as an instance of `api` runs it: an FMI 2.0 function of a shared method
    /// becomes its FMI 3.0 counterpart in an FMI 3.0 instance.
    pub fn in_api(self, api: Api) -> Call {
        match (self, api) {
            (Call::Fmi2(f), Api::Fmi3) => Fmi3Function::counterpart(f).map_or(self, Call::Fmi3),
            _ => self,
        }
    }

    /// The C name.
    pub fn name(self) -> &'static str {
        match self {
            Call::Fmi2(f) => f.name(),
            Call::Fmi3(f) => f.name(),
        }
    }

    /// The states the function is allowed in.
    pub fn allowed_states(self) -> &'static [State] {
        match self {
            Call::Fmi2(f) => f.allowed_states(),
            Call::Fmi3(f) => f.allowed_states(),
        }
    }

    /// Whether an instance of `interface` may call it.
    pub fn belongs_to(self, interface: Interface) -> bool {
        match self {
            Call::Fmi2(f) => f.interface().is_none_or(|i| i == interface),
            Call::Fmi3(f) => f.interfaces().contains(&interface),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seventy_five_functions_with_unique_names() {
        let mut names: Vec<&str> = Fmi3Function::ALL.iter().map(|f| f.name()).collect();
        assert_eq!(names.len(), 75);
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), 75);
        assert_eq!(Fmi3Function::DeserializeFMUState.name(), "fmi3DeserializeFMUState");
    }

    #[test]
    fn every_shared_fmi2_function_has_its_fmi3_counterpart() {
        assert_eq!(Fmi3Function::counterpart(FmiFunction::GetReal), Some(Fmi3Function::GetFloat64));
        assert_eq!(
            Fmi3Function::counterpart(FmiFunction::NewDiscreteStates),
            Some(Fmi3Function::UpdateDiscreteStates)
        );
        assert_eq!(Fmi3Function::counterpart(FmiFunction::CancelStep), None);
        // A counterpart belongs to at least the interfaces of its FMI 2.0 function.
        for &f in FmiFunction::ALL {
            if let (Some(f3), Some(interface)) = (Fmi3Function::counterpart(f), f.interface()) {
                assert!(f3.interfaces().contains(&interface), "{} -> {}", f.name(), f3.name());
            }
        }
    }
}
