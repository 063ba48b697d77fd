//! The FMI 3.0 importer: Co-Simulation and Scheduled Execution, the way any importer loads
//! an FMI 3.0 FMU.
//!
//! [`Fmu3::load`] unzips a `.fmu`, reads its [`ModelDescription3`] (arrays, clocks, the
//! interfaces), loads `binaries/<arch>-<os>/<modelIdentifier>` ([`PLATFORM3`]) and resolves
//! every function of `fmi3Functions.h` (as fmpy does; the standard asks an FMU to export them
//! all). [`Fmu3::instantiate`] gives an [`Instance3`] of either interface with safe wrappers;
//! get and set take the value references of whole variables and every element of each
//! (`nValues` is the sum of their lengths). The logger (`fmi3LogMessageCallback` is not
//! variadic: it is plain Rust here) collects the messages like the FMI 2.0 importer's.
//! Dropping an instance frees it; the borrow of the `Fmu3` keeps the library loaded.

mod description;

use std::ffi::{CString, c_char, c_void};
use std::path::{Path, PathBuf};

use robot_arm_fmu::fmi::Status;
use robot_arm_fmu::fmi::fmi3::abi::{
    Fmi3ClockUpdateCallback, Fmi3Instance, Fmi3InstanceEnvironment, Fmi3IntermediateUpdateCallback,
    Fmi3LockPreemptionCallback, Fmi3LogMessageCallback, Fmi3Status, Fmi3String, Fmi3UnlockPreemptionCallback,
    Fmi3ValueReference,
};

pub use description::{Element, Interface3, ModelDescription3, OutputDependency, Type3, Variable3};

use super::{Error, Library, LogRecord, LogSink, RawStatus, c_str_lossy, load_error, unzip};

// ---- the C ABI (the prototypes of fmi3FunctionTypes.h over the shared C types) ------------

type Instance = Fmi3Instance;
type InstantiateCsFn = unsafe extern "C" fn(
    Fmi3String,
    Fmi3String,
    Fmi3String,
    bool,
    bool,
    bool,
    bool,
    *const Fmi3ValueReference,
    usize,
    Fmi3InstanceEnvironment,
    Option<Fmi3LogMessageCallback>,
    Option<Fmi3IntermediateUpdateCallback>,
) -> Instance;
type InstantiateSeFn = unsafe extern "C" fn(
    Fmi3String,
    Fmi3String,
    Fmi3String,
    bool,
    bool,
    Fmi3InstanceEnvironment,
    Option<Fmi3LogMessageCallback>,
    Option<Fmi3ClockUpdateCallback>,
    Option<Fmi3LockPreemptionCallback>,
    Option<Fmi3UnlockPreemptionCallback>,
) -> Instance;
type FreeInstanceFn = unsafe extern "C" fn(Instance);
type EnterInitializationModeFn = unsafe extern "C" fn(Instance, bool, f64, f64, bool, f64) -> Fmi3Status;
type InstanceFn = unsafe extern "C" fn(Instance) -> Fmi3Status;
type GetFn<T> = unsafe extern "C" fn(Instance, *const Fmi3ValueReference, usize, *mut T, usize) -> Fmi3Status;
type SetFn<T> =
    unsafe extern "C" fn(Instance, *const Fmi3ValueReference, usize, *const T, usize) -> Fmi3Status;
type DoStepFn =
    unsafe extern "C" fn(Instance, f64, f64, bool, *mut bool, *mut bool, *mut bool, *mut f64) -> Fmi3Status;
type ActivateModelPartitionFn = unsafe extern "C" fn(Instance, Fmi3ValueReference, f64) -> Fmi3Status;
type VersionFn = unsafe extern "C" fn() -> *const c_char;

/// Every function of `fmi3Functions.h`: an FMI 3.0 binary exports them all.
pub const FMI3_FUNCTIONS: [&str; 75] = [
    "fmi3GetVersion",
    "fmi3SetDebugLogging",
    "fmi3InstantiateModelExchange",
    "fmi3InstantiateCoSimulation",
    "fmi3InstantiateScheduledExecution",
    "fmi3FreeInstance",
    "fmi3EnterInitializationMode",
    "fmi3ExitInitializationMode",
    "fmi3EnterEventMode",
    "fmi3Terminate",
    "fmi3Reset",
    "fmi3GetFloat32",
    "fmi3GetFloat64",
    "fmi3GetInt8",
    "fmi3GetUInt8",
    "fmi3GetInt16",
    "fmi3GetUInt16",
    "fmi3GetInt32",
    "fmi3GetUInt32",
    "fmi3GetInt64",
    "fmi3GetUInt64",
    "fmi3GetBoolean",
    "fmi3GetString",
    "fmi3GetBinary",
    "fmi3GetClock",
    "fmi3SetFloat32",
    "fmi3SetFloat64",
    "fmi3SetInt8",
    "fmi3SetUInt8",
    "fmi3SetInt16",
    "fmi3SetUInt16",
    "fmi3SetInt32",
    "fmi3SetUInt32",
    "fmi3SetInt64",
    "fmi3SetUInt64",
    "fmi3SetBoolean",
    "fmi3SetString",
    "fmi3SetBinary",
    "fmi3SetClock",
    "fmi3GetNumberOfVariableDependencies",
    "fmi3GetVariableDependencies",
    "fmi3GetFMUState",
    "fmi3SetFMUState",
    "fmi3FreeFMUState",
    "fmi3SerializedFMUStateSize",
    "fmi3SerializeFMUState",
    "fmi3DeserializeFMUState",
    "fmi3GetDirectionalDerivative",
    "fmi3GetAdjointDerivative",
    "fmi3EnterConfigurationMode",
    "fmi3ExitConfigurationMode",
    "fmi3GetIntervalDecimal",
    "fmi3GetIntervalFraction",
    "fmi3GetShiftDecimal",
    "fmi3GetShiftFraction",
    "fmi3SetIntervalDecimal",
    "fmi3SetIntervalFraction",
    "fmi3SetShiftDecimal",
    "fmi3SetShiftFraction",
    "fmi3EvaluateDiscreteStates",
    "fmi3UpdateDiscreteStates",
    "fmi3EnterContinuousTimeMode",
    "fmi3CompletedIntegratorStep",
    "fmi3SetTime",
    "fmi3SetContinuousStates",
    "fmi3GetContinuousStateDerivatives",
    "fmi3GetEventIndicators",
    "fmi3GetContinuousStates",
    "fmi3GetNominalsOfContinuousStates",
    "fmi3GetNumberOfEventIndicators",
    "fmi3GetNumberOfContinuousStates",
    "fmi3EnterStepMode",
    "fmi3GetOutputDerivatives",
    "fmi3DoStep",
    "fmi3ActivateModelPartition",
];

/// The FMI 3.0 functions this importer calls, resolved from the library.
#[derive(Clone, Copy)]
struct Functions3 {
    get_version: VersionFn,
    instantiate_co_simulation: InstantiateCsFn,
    instantiate_scheduled_execution: InstantiateSeFn,
    free_instance: FreeInstanceFn,
    enter_initialization_mode: EnterInitializationModeFn,
    exit_initialization_mode: InstanceFn,
    terminate: InstanceFn,
    reset: InstanceFn,
    get_float64: GetFn<f64>,
    set_float64: SetFn<f64>,
    get_int32: GetFn<i32>,
    set_int32: SetFn<i32>,
    get_boolean: GetFn<bool>,
    set_boolean: SetFn<bool>,
    do_step: DoStepFn,
    activate_model_partition: ActivateModelPartitionFn,
}

fn functions3(library: &Library) -> Result<Functions3, String> {
    for name in FMI3_FUNCTIONS {
        library.symbol(name)?;
    }
    macro_rules! f {
        ($name:literal, $ty:ty) => {{
            let p = library.symbol($name)?;
            // SAFETY: `p` is the non-NULL address of the exported FMI 3.0 function `$name`,
            // whose C prototype (fmi3FunctionTypes.h) is exactly `$ty`; the library stays
            // loaded while the `Fmu3` holding these pointers exists.
            unsafe { std::mem::transmute::<*mut c_void, $ty>(p) }
        }};
    }
    Ok(Functions3 {
        get_version: f!("fmi3GetVersion", VersionFn),
        instantiate_co_simulation: f!("fmi3InstantiateCoSimulation", InstantiateCsFn),
        instantiate_scheduled_execution: f!("fmi3InstantiateScheduledExecution", InstantiateSeFn),
        free_instance: f!("fmi3FreeInstance", FreeInstanceFn),
        enter_initialization_mode: f!("fmi3EnterInitializationMode", EnterInitializationModeFn),
        exit_initialization_mode: f!("fmi3ExitInitializationMode", InstanceFn),
        terminate: f!("fmi3Terminate", InstanceFn),
        reset: f!("fmi3Reset", InstanceFn),
        get_float64: f!("fmi3GetFloat64", GetFn<f64>),
        set_float64: f!("fmi3SetFloat64", SetFn<f64>),
        get_int32: f!("fmi3GetInt32", GetFn<i32>),
        set_int32: f!("fmi3SetInt32", SetFn<i32>),
        get_boolean: f!("fmi3GetBoolean", GetFn<bool>),
        set_boolean: f!("fmi3SetBoolean", SetFn<bool>),
        do_step: f!("fmi3DoStep", DoStepFn),
        activate_model_partition: f!("fmi3ActivateModelPartition", ActivateModelPartitionFn),
    })
}

// ---- the platform ------------------------------------------------------------------------

/// The FMI 3.0 platform tuple under `binaries/` and the library suffix of the platform this
/// importer was compiled for.
#[cfg(all(target_os = "linux", target_arch = "x86_64"))]
pub const PLATFORM3: (&str, &str) = ("x86_64-linux", ".so");
#[cfg(all(target_os = "windows", target_arch = "x86_64"))]
pub const PLATFORM3: (&str, &str) = ("x86_64-windows", ".dll");
#[cfg(all(target_os = "linux", target_arch = "aarch64"))]
pub const PLATFORM3: (&str, &str) = ("aarch64-linux", ".so");

/// `binaries/<platform tuple>/<model_identifier><suffix>` of an unzipped FMU in `dir`.
pub fn binary_path3(dir: &Path, model_identifier: &str) -> PathBuf {
    let (folder, suffix) = PLATFORM3;
    dir.join("binaries").join(folder).join(format!("{model_identifier}{suffix}"))
}

// ---- the callbacks -----------------------------------------------------------------------

/// `fmi3LogMessageCallback`: the message into the instance's [`LogSink`].
unsafe extern "C" fn log_message(
    environment: Fmi3InstanceEnvironment,
    status: Fmi3Status,
    category: Fmi3String,
    message: Fmi3String,
) {
    // no panic may unwind into C
    let _ = std::panic::catch_unwind(|| {
        if environment.is_null() {
            return;
        }
        // SAFETY: a non-NULL environment is the instanceEnvironment `Fmu3::instantiate`
        // passed: a `LogSink` boxed in the `Instance3`, alive while the instance exists.
        let sink = unsafe { &*(environment as *const LogSink) };
        sink.push(std::ptr::null(), status, category, &c_str_lossy(message));
    });
}

/// `fmi3ClockUpdateCallback`: the SE FMUs here have input clocks only, so there is nothing
/// to update; an FMU that calls it is told nothing by returning.
unsafe extern "C" fn clock_update(_environment: Fmi3InstanceEnvironment) {}

/// `fmi3LockPreemptionCallback` / `fmi3UnlockPreemptionCallback`: this importer activates
/// one partition at a time on one thread, so there is no preemption to lock out.
unsafe extern "C" fn no_preemption() {}

// ---- Fmu3 --------------------------------------------------------------------------------

/// The interface an instance is created for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    CoSimulation,
    ScheduledExecution,
}

impl Kind {
    /// The element name of the interface in modelDescription.xml.
    pub fn name(self) -> &'static str {
        match self {
            Kind::CoSimulation => "CoSimulation",
            Kind::ScheduledExecution => "ScheduledExecution",
        }
    }
}

/// A loaded FMI 3.0 FMU: the unzipped folder, its model description and the library.
pub struct Fmu3 {
    pub path: PathBuf,
    pub description: ModelDescription3,
    dir: PathBuf,
    functions: Functions3,
    library: Option<Library>,
}

impl Fmu3 {
    /// Unzips `path`, reads the FMI 3.0 model description and loads the binary of this
    /// platform ([`binary_path3`]) with every function of `fmi3Functions.h`.
    pub fn load(path: impl AsRef<Path>) -> Result<Fmu3, Error> {
        let path = path.as_ref().to_path_buf();
        let (dir, xml) = unzip(&path)?;
        let cleanup = |e: Error| {
            let _ = std::fs::remove_dir_all(&dir);
            e
        };
        let what = path.display().to_string();
        let description = ModelDescription3::parse(&xml).map_err(|e| cleanup(load_error(&what, e)))?;
        let id = description.model_identifier().to_string();
        let library = Library::open(&binary_path3(&dir, &id)).map_err(|e| cleanup(load_error(&id, e)))?;
        let functions = match functions3(&library) {
            Ok(f) => f,
            Err(e) => {
                drop(library);
                return Err(cleanup(load_error(&id, e)));
            }
        };
        Ok(Fmu3 { path, description, dir, functions, library: Some(library) })
    }

    pub fn model_identifier(&self) -> &str {
        self.description.model_identifier()
    }

    /// The interface a master instantiates: Co-Simulation if declared, else Scheduled
    /// Execution; `None` for a Model Exchange only FMU.
    pub fn master_kind(&self) -> Option<Kind> {
        if self.description.co_simulation.is_some() {
            Some(Kind::CoSimulation)
        } else {
            self.description.scheduled_execution.as_ref().map(|_| Kind::ScheduledExecution)
        }
    }

    /// The unzipped `resources/` folder as a native path ending in a separator (FMI 3.0
    /// passes a path, not a URI).
    pub fn resource_path(&self) -> String {
        let mut p = self.dir.join("resources").display().to_string();
        p.push(std::path::MAIN_SEPARATOR);
        p
    }

    /// `fmi3GetVersion`.
    pub fn version(&self) -> String {
        // SAFETY: fmi3GetVersion takes no arguments and returns a static C string.
        c_str_lossy(unsafe { (self.functions.get_version)() })
    }

    /// `fmi3InstantiateCoSimulation` (no event mode, no early return, no intermediate
    /// update) or `fmi3InstantiateScheduledExecution`, visible = false, with the collecting
    /// logger; `instance_name` defaults to the modelIdentifier.
    pub fn instantiate(
        &self,
        kind: Kind,
        instance_name: Option<&str>,
        logging_on: bool,
    ) -> Result<Instance3<'_>, Error> {
        let model = self.model_identifier().to_string();
        let declared = match kind {
            Kind::CoSimulation => self.description.co_simulation.is_some(),
            Kind::ScheduledExecution => self.description.scheduled_execution.is_some(),
        };
        if !declared {
            return Err(load_error(&model, format!("{model} declares no {} interface", kind.name())));
        }
        let cstring = |s: &str, what: &str| {
            CString::new(s).map_err(|_| load_error(&model, format!("{what} contains NUL")))
        };
        let name = cstring(instance_name.unwrap_or(&model), "instance name")?;
        let token = cstring(&self.description.instantiation_token, "instantiationToken")?;
        let resources = cstring(&self.resource_path(), "resource path")?;
        let sink = Box::new(LogSink::new(&model, 2000));
        let env: Fmi3InstanceEnvironment = (&*sink as *const LogSink).cast_mut().cast();
        let f = &self.functions;
        // SAFETY: the strings are NUL-terminated and live through the call; `env` points to
        // the sink boxed in the returned `Instance3`, which outlives the FMU instance; the
        // callbacks are functions of this process with the prototypes of fmi3FunctionTypes.h;
        // no required intermediate variables (NULL, 0), no intermediate-update callback.
        let instance = unsafe {
            match kind {
                Kind::CoSimulation => (f.instantiate_co_simulation)(
                    name.as_ptr(),
                    token.as_ptr(),
                    resources.as_ptr(),
                    false,
                    logging_on,
                    false,
                    false,
                    std::ptr::null(),
                    0,
                    env,
                    Some(log_message),
                    None,
                ),
                Kind::ScheduledExecution => (f.instantiate_scheduled_execution)(
                    name.as_ptr(),
                    token.as_ptr(),
                    resources.as_ptr(),
                    false,
                    logging_on,
                    env,
                    Some(log_message),
                    Some(clock_update),
                    Some(no_preemption),
                    Some(no_preemption),
                ),
            }
        };
        let instance = Instance3 { fmu: self, instance, kind, sink, model };
        if instance.instance.is_null() {
            let function = match kind {
                Kind::CoSimulation => "fmi3InstantiateCoSimulation",
                Kind::ScheduledExecution => "fmi3InstantiateScheduledExecution",
            };
            let mut e = instance.sink.failure(function, Status::Error as RawStatus);
            e.detail = "returned NULL".into();
            return Err(e);
        }
        Ok(instance)
    }
}

impl Drop for Fmu3 {
    fn drop(&mut self) {
        drop(self.library.take());
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

// ---- Instance3 ---------------------------------------------------------------------------

/// What `fmi3DoStep` reported besides its status.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepResult {
    pub event_handling_needed: bool,
    pub terminate_simulation: bool,
    pub early_return: bool,
    pub last_successful_time: f64,
}

/// One instance of an FMI 3.0 FMU (Co-Simulation or Scheduled Execution). Freed
/// (`fmi3FreeInstance`) on drop.
pub struct Instance3<'a> {
    fmu: &'a Fmu3,
    instance: Instance,
    kind: Kind,
    sink: Box<LogSink>,
    model: String,
}

impl Instance3<'_> {
    pub fn model(&self) -> &str {
        &self.model
    }

    pub fn fmu(&self) -> &Fmu3 {
        self.fmu
    }

    pub fn kind(&self) -> Kind {
        self.kind
    }

    /// The messages the FMU logged so far (oldest first; at most the last 2000).
    pub fn messages(&self) -> Vec<String> {
        self.log().iter().map(LogRecord::to_string).collect()
    }

    pub fn log(&self) -> Vec<LogRecord> {
        self.sink.records()
    }

    #[inline]
    fn check(&self, function: &'static str, status: RawStatus) -> Result<(), Error> {
        self.sink.check(function, status)
    }

    /// `fmi3EnterInitializationMode(tolerance, start, stop)`.
    pub fn enter_initialization_mode(
        &mut self,
        tolerance: Option<f64>,
        start: f64,
        stop: Option<f64>,
    ) -> Result<(), Error> {
        let f = self.fmu.functions.enter_initialization_mode;
        let (tol, stop_time) = (tolerance.unwrap_or(0.0), stop.unwrap_or(0.0));
        // SAFETY: `instance` is a live instance of this library (freed only in Drop).
        let s = unsafe { f(self.instance, tolerance.is_some(), tol, start, stop.is_some(), stop_time) };
        self.check("fmi3EnterInitializationMode", s)
    }

    /// `fmi3ExitInitializationMode`.
    pub fn exit_initialization_mode(&mut self) -> Result<(), Error> {
        // SAFETY: live instance.
        let s = unsafe { (self.fmu.functions.exit_initialization_mode)(self.instance) };
        self.check("fmi3ExitInitializationMode", s)
    }

    /// `fmi3Terminate`.
    pub fn terminate(&mut self) -> Result<(), Error> {
        // SAFETY: live instance.
        let s = unsafe { (self.fmu.functions.terminate)(self.instance) };
        self.check("fmi3Terminate", s)
    }

    /// `fmi3Reset`.
    pub fn reset(&mut self) -> Result<(), Error> {
        // SAFETY: live instance.
        let s = unsafe { (self.fmu.functions.reset)(self.instance) };
        self.check("fmi3Reset", s)
    }

    /// `fmi3SetFloat64`: `values` holds every element of each variable of `vr`, in order.
    #[inline]
    pub fn set_float64(&mut self, vr: &[u32], values: &[f64]) -> Result<(), Error> {
        let f = self.fmu.functions.set_float64;
        // SAFETY: live instance; `vr` holds `vr.len()` and `values` `values.len()` elements.
        let s = unsafe { f(self.instance, vr.as_ptr(), vr.len(), values.as_ptr(), values.len()) };
        self.check("fmi3SetFloat64", s)
    }

    /// `fmi3GetFloat64`: `values` has room for every element of each variable of `vr`.
    #[inline]
    pub fn get_float64(&mut self, vr: &[u32], values: &mut [f64]) -> Result<(), Error> {
        let f = self.fmu.functions.get_float64;
        // SAFETY: live instance; `vr` holds `vr.len()` elements, `values` has room for
        // `values.len()`.
        let s = unsafe { f(self.instance, vr.as_ptr(), vr.len(), values.as_mut_ptr(), values.len()) };
        self.check("fmi3GetFloat64", s)
    }

    /// `fmi3SetInt32`.
    pub fn set_int32(&mut self, vr: &[u32], values: &[i32]) -> Result<(), Error> {
        let f = self.fmu.functions.set_int32;
        // SAFETY: as for `set_float64`.
        let s = unsafe { f(self.instance, vr.as_ptr(), vr.len(), values.as_ptr(), values.len()) };
        self.check("fmi3SetInt32", s)
    }

    /// `fmi3GetInt32`.
    pub fn get_int32(&mut self, vr: &[u32], values: &mut [i32]) -> Result<(), Error> {
        let f = self.fmu.functions.get_int32;
        // SAFETY: as for `get_float64`.
        let s = unsafe { f(self.instance, vr.as_ptr(), vr.len(), values.as_mut_ptr(), values.len()) };
        self.check("fmi3GetInt32", s)
    }

    /// `fmi3SetBoolean` (fmi3Boolean is C `bool`, the layout of Rust's `bool`).
    pub fn set_boolean(&mut self, vr: &[u32], values: &[bool]) -> Result<(), Error> {
        let f = self.fmu.functions.set_boolean;
        // SAFETY: as for `set_float64`.
        let s = unsafe { f(self.instance, vr.as_ptr(), vr.len(), values.as_ptr(), values.len()) };
        self.check("fmi3SetBoolean", s)
    }

    /// `fmi3GetBoolean`. The FMU writes C `bool`s, which are 0 or 1 (a valid Rust `bool`).
    pub fn get_boolean(&mut self, vr: &[u32], values: &mut [bool]) -> Result<(), Error> {
        let f = self.fmu.functions.get_boolean;
        // SAFETY: as for `get_float64`.
        let s = unsafe { f(self.instance, vr.as_ptr(), vr.len(), values.as_mut_ptr(), values.len()) };
        self.check("fmi3GetBoolean", s)
    }

    /// `fmi3DoStep(t, h, noSetFMUStatePriorToCurrentPoint)`.
    #[inline]
    pub fn do_step(&mut self, t: f64, h: f64, no_set_prior: bool) -> Result<StepResult, Error> {
        let mut r = StepResult {
            event_handling_needed: false,
            terminate_simulation: false,
            early_return: false,
            last_successful_time: t,
        };
        let f = self.fmu.functions.do_step;
        // SAFETY: live instance; the four out-pointers point to distinct live locals.
        let s = unsafe {
            f(
                self.instance,
                t,
                h,
                no_set_prior,
                &mut r.event_handling_needed,
                &mut r.terminate_simulation,
                &mut r.early_return,
                &mut r.last_successful_time,
            )
        };
        self.check("fmi3DoStep", s)?;
        Ok(r)
    }

    /// `fmi3ActivateModelPartition(clock, t)`.
    #[inline]
    pub fn activate_model_partition(&mut self, clock: u32, t: f64) -> Result<(), Error> {
        // SAFETY: live instance.
        let s = unsafe { (self.fmu.functions.activate_model_partition)(self.instance, clock, t) };
        self.check("fmi3ActivateModelPartition", s)
    }

    /// `fmi3FreeInstance` now (also done on drop).
    pub fn free(self) {}
}

impl Drop for Instance3<'_> {
    fn drop(&mut self) {
        if !self.instance.is_null() {
            // SAFETY: the instance is live and freed exactly once here; the library stays
            // loaded because `self.fmu` is borrowed.
            unsafe { (self.fmu.functions.free_instance)(self.instance) };
            self.instance = std::ptr::null_mut();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_logger_collects_messages() {
        let sink = LogSink::new("M", 10);
        let env = (&sink as *const LogSink).cast_mut().cast();
        // SAFETY: the environment is a live sink; the strings are NUL-terminated.
        unsafe {
            log_message(env, 3, c"logStatusError".as_ptr(), c"fmi3DoStep: h <= 0".as_ptr());
            log_message(std::ptr::null_mut(), 0, std::ptr::null(), c"dropped".as_ptr());
        }
        let m: Vec<String> = sink.messages.lock().unwrap().iter().map(LogRecord::to_string).collect();
        assert_eq!(m, ["[ERROR] M (logStatusError): fmi3DoStep: h <= 0"]);
    }

    #[test]
    fn the_function_list_is_the_header() {
        let mut names = FMI3_FUNCTIONS.to_vec();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), FMI3_FUNCTIONS.len(), "no function listed twice");
        let folder = PLATFORM3.0;
        assert!(
            binary_path3(Path::new("d"), "M").ends_with(Path::new(folder).join(format!("M{}", PLATFORM3.1)))
        );
    }
}
