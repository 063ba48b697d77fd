//! The C types of the FMI 2.0 API (fmi2TypesPlatform.h, fmi2FunctionTypes.h): the one
//! definition that the export layer ([`super::ffi`]) and host-side importers share.
//! Declarations only; a leaf (imports nothing of the crate).

use std::ffi::{c_char, c_int, c_uint, c_void};

pub type Component = *mut c_void;
pub type FmuState = *mut c_void;
pub type ValueReference = c_uint;
pub type Fmi2String = *const c_char;

/// `fmi2CallbackLogger`: variadic, printf-style. We always pass `"%s"` and the text.
pub type LoggerFn = unsafe extern "C" fn(
    environment: *mut c_void,
    instance_name: *const c_char,
    status: c_int,
    category: *const c_char,
    message: *const c_char,
    ...
);

/// `fmi2CallbackFunctions`.
#[repr(C)]
pub struct CallbackFunctions {
    pub logger: Option<LoggerFn>,
    pub allocate_memory: Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>,
    pub free_memory: Option<unsafe extern "C" fn(*mut c_void)>,
    pub step_finished: Option<unsafe extern "C" fn(*mut c_void, c_int)>,
    pub component_environment: *mut c_void,
}

/// `fmi2Type` (C enum, `int`).
#[repr(i32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fmi2Type {
    ModelExchange = 0,
    CoSimulation = 1,
}

impl Fmi2Type {
    /// The C name, for log messages.
    pub const fn name(self) -> &'static str {
        match self {
            Fmi2Type::ModelExchange => "fmi2ModelExchange",
            Fmi2Type::CoSimulation => "fmi2CoSimulation",
        }
    }
}

/// `fmi2Type` values as C `int`s.
pub const FMI2_MODEL_EXCHANGE: c_int = Fmi2Type::ModelExchange as c_int;
pub const FMI2_CO_SIMULATION: c_int = Fmi2Type::CoSimulation as c_int;

/// `fmi2EventInfo`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct EventInfo {
    pub new_discrete_states_needed: c_int,
    pub terminate_simulation: c_int,
    pub nominals_of_continuous_states_changed: c_int,
    pub values_of_continuous_states_changed: c_int,
    pub next_event_time_defined: c_int,
    pub next_event_time: f64,
}
