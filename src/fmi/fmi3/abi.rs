//! The C types of the FMI 3.0 API (fmi3PlatformTypes.h, fmi3FunctionTypes.h): the one
//! definition that the export layer ([`super::ffi`]) and host-side importers share.
//! Declarations only; a leaf (imports nothing of the crate).
//!
//! `fmi3Boolean` is C `bool` (one byte). Arrays of it cross the ABI as `u8`, so that a byte
//! other than 0 or 1 from an importer is read as a number, never as an invalid Rust `bool`.

use std::ffi::{c_char, c_int, c_void};

pub type Fmi3Instance = *mut c_void;
pub type Fmi3InstanceEnvironment = *mut c_void;
pub type Fmi3FmuState = *mut c_void;
pub type Fmi3ValueReference = u32;
pub type Fmi3String = *const c_char;
pub type Fmi3Byte = u8;
pub type Fmi3Binary = *const Fmi3Byte;
/// `fmi3Boolean` in arrays (see the module's note); by value it is `bool`.
pub type Fmi3BooleanByte = u8;
/// `fmi3Clock` in arrays, as `fmi3Boolean`.
pub type Fmi3ClockByte = u8;

/// `fmi3Status` (C enum, `int`).
pub type Fmi3Status = c_int;
pub const FMI3_OK: Fmi3Status = 0;
pub const FMI3_WARNING: Fmi3Status = 1;
pub const FMI3_DISCARD: Fmi3Status = 2;
pub const FMI3_ERROR: Fmi3Status = 3;
pub const FMI3_FATAL: Fmi3Status = 4;

/// `fmi3DependencyKind` (C enum, `int`).
pub type Fmi3DependencyKind = c_int;
pub const FMI3_INDEPENDENT: Fmi3DependencyKind = 0;
pub const FMI3_CONSTANT: Fmi3DependencyKind = 1;
pub const FMI3_FIXED: Fmi3DependencyKind = 2;
pub const FMI3_TUNABLE: Fmi3DependencyKind = 3;
pub const FMI3_DISCRETE: Fmi3DependencyKind = 4;
pub const FMI3_DEPENDENT: Fmi3DependencyKind = 5;

/// `fmi3IntervalQualifier` (C enum, `int`).
pub type Fmi3IntervalQualifier = c_int;
pub const FMI3_INTERVAL_NOT_YET_KNOWN: Fmi3IntervalQualifier = 0;
pub const FMI3_INTERVAL_UNCHANGED: Fmi3IntervalQualifier = 1;
pub const FMI3_INTERVAL_CHANGED: Fmi3IntervalQualifier = 2;

/// `fmi3LogMessageCallback`: not variadic (unlike FMI 2.0's logger), no instance name.
pub type Fmi3LogMessageCallback = unsafe extern "C" fn(
    environment: Fmi3InstanceEnvironment,
    status: Fmi3Status,
    category: Fmi3String,
    message: Fmi3String,
);

/// `fmi3IntermediateUpdateCallback`.
pub type Fmi3IntermediateUpdateCallback = unsafe extern "C" fn(
    environment: Fmi3InstanceEnvironment,
    intermediate_update_time: f64,
    intermediate_variable_set_requested: bool,
    intermediate_variable_get_allowed: bool,
    intermediate_step_finished: bool,
    can_return_early: bool,
    early_return_requested: *mut bool,
    early_return_time: *mut f64,
);

/// `fmi3ClockUpdateCallback`.
pub type Fmi3ClockUpdateCallback = unsafe extern "C" fn(environment: Fmi3InstanceEnvironment);

/// `fmi3LockPreemptionCallback`.
pub type Fmi3LockPreemptionCallback = unsafe extern "C" fn();

/// `fmi3UnlockPreemptionCallback`.
pub type Fmi3UnlockPreemptionCallback = unsafe extern "C" fn();
