//! The C ABI of FMI 3.0: the logger callback, instantiation, and the generic bodies of the 75
//! functions of fmi3Functions.h that [`export_fmi3!`](crate::export_fmi3) exports for one
//! model, beside FMI 2.0's in the same binary. The component, its FMU-state handles and the
//! FMU-state bodies are FMI 2.0's ([`crate::fmi::ffi`]); the instance behind it knows it is an
//! FMI 3.0 one and names the FMI 3.0 functions in its log.
//!
//! Every body checks its pointers, runs inside `catch_unwind` (through
//! [`with_instance`]) and hands plain Rust values to [`Instance`].

use std::ffi::{CString, c_int};
use std::panic::{AssertUnwindSafe, catch_unwind};

use super::abi::{
    FMI3_INTERVAL_UNCHANGED, Fmi3Instance, Fmi3InstanceEnvironment, Fmi3IntervalQualifier,
    Fmi3LogMessageCallback, Fmi3String, Fmi3ValueReference,
};
use super::function::Fmi3Function as F3;
use super::variables::instantiation_token;
use crate::fmi::ffi::{FmuStates, Wrapper, slice, slice_mut, string, tag, with_instance};
use crate::fmi::instance::{Api, Instance, Interface, Log};
use crate::fmi::model::Model;
use crate::fmi::status::Status;

/// The importer's fmi3LogMessageCallback and its environment, handed to the instance as a
/// [`Log`].
struct Fmi3Logger {
    callback: Option<Fmi3LogMessageCallback>,
    environment: Fmi3InstanceEnvironment,
}

// SAFETY: the logger only passes `environment` back to the importer's callback, on whatever
// thread the importer calls the FMU from; FMI 3.0 lets an importer use an instance from any
// thread as long as calls on it do not overlap, which the C contract guarantees.
unsafe impl Send for Fmi3Logger {}

impl Fmi3Logger {
    fn log(&self, status: Status, category: &str, message: &str) {
        let Some(callback) = self.callback else { return };
        let text = CString::new(message.replace('\0', " ")).unwrap_or_default();
        let category = CString::new(category).unwrap_or_default();
        // SAFETY: `callback` and `environment` come from fmi3Instantiate* and are valid for
        // the instance's lifetime; both strings are NUL-terminated CStrings that outlive the
        // call (the callback is not variadic: no format string is interpreted).
        unsafe { callback(self.environment, status as c_int, category.as_ptr(), text.as_ptr()) }
    }

    fn into_log(self) -> Log {
        Box::new(move |status, category, message| self.log(status, category, message))
    }
}

/// What fmi3Instantiate* checks before an instance exists.
pub struct Instantiation {
    pub interface: Interface,
    /// The binary exports this interface's functions for the model.
    pub available: bool,
    pub instance_name: Fmi3String,
    pub instantiation_token: Fmi3String,
    pub resource_path: Fmi3String,
    pub logging_on: bool,
    pub environment: Fmi3InstanceEnvironment,
    pub log_message: Option<Fmi3LogMessageCallback>,
}

/// fmi3Instantiate*: the instance, or NULL with the reason logged. `options` logs what the
/// interface's arguments ask for that these FMUs do not do.
///
/// # Safety
/// The pointers of `args` are NULL or valid for the call (the FMI 3.0 contract).
pub unsafe fn instantiate<M: Model>(
    args: &Instantiation,
    options: impl FnOnce(&Instance<M>),
) -> Fmi3Instance {
    let function = F3::instantiate(args.interface);
    let made = catch_unwind(AssertUnwindSafe(|| {
        let logger = Fmi3Logger { callback: args.log_message, environment: args.environment };
        let fail = |reason: String| {
            logger.log(Status::Error, "logStatusError", &format!("{}: {reason}", function.name()));
            None
        };
        // SAFETY: passed on, same contract.
        if let Err(reason) = unsafe { check_instantiation::<M>(args) } {
            return fail(reason);
        }
        // SAFETY: NULL or a NUL-terminated string valid during this call.
        let resources = unsafe { string(args.resource_path) }.map(str::to_owned);
        // The interface was checked above, so this succeeds.
        let instance = Instance::<M>::new_fmi3(logger.into_log(), args.logging_on, args.interface).ok()?;
        // Our models need no resources; a path that is not a directory is only worth a note.
        if let Some(path) = resources.filter(|p| !std::path::Path::new(p).is_dir()) {
            instance.warn(
                function,
                &format!("resourcePath \"{path}\" is not a directory (ignored: no resources needed)"),
            );
        }
        options(&instance);
        Some(Box::new(Wrapper { tag: tag::<M>(), instance, fmu_states: FmuStates::default() }))
    }));
    match made {
        Ok(Some(wrapper)) => Box::into_raw(wrapper).cast(),
        _ => std::ptr::null_mut(),
    }
}

/// The instance name, the interface and the token, or why not.
///
/// # Safety
/// As for [`instantiate`].
unsafe fn check_instantiation<M: Model>(args: &Instantiation) -> Result<(), String> {
    // SAFETY: NULL or a NUL-terminated string valid during this call.
    let name = unsafe { string(args.instance_name) }.unwrap_or("");
    if name.trim().is_empty() {
        return Err("instanceName is NULL or empty".into());
    }
    let declared = match args.interface {
        Interface::CoSimulation => true,
        Interface::ModelExchange => M::MODEL_EXCHANGE.is_some(),
        Interface::ScheduledExecution => M::SCHEDULED_EXECUTION.is_some(),
    };
    if !(args.available && declared) {
        return Err(format!("{} has no {} interface", M::MODEL_IDENTIFIER, args.interface.name()));
    }
    let expected = instantiation_token::<M>();
    // SAFETY: as above.
    match unsafe { string(args.instantiation_token) } {
        Some(token) if token == expected => Ok(()),
        Some(token) => Err(format!(
            "wrong instantiationToken \"{token}\", expected \"{expected}\" (modelDescription.xml and binary do not match)"
        )),
        None => Err("instantiationToken is NULL".into()),
    }
}

/// Runs `body` on the FMI 3.0 instance behind `c`; an FMI 2.0 component is refused.
///
/// # Safety
/// `c` must be NULL or an instance of this model not yet freed (the FMI contract).
pub unsafe fn with3<M: Model>(
    c: Fmi3Instance,
    f: F3,
    body: impl FnOnce(&mut Instance<M>) -> Status,
) -> c_int {
    // SAFETY: passed on, same contract.
    unsafe {
        with_instance::<M>(c, f, |inst| match inst.api() {
            Api::Fmi3 => body(inst),
            Api::Fmi2 => Status::Error,
        })
    }
}

pub mod entry {
    //! Generic bodies of the exported functions; see [`crate::export_fmi3`].
    #![allow(clippy::missing_safety_doc)] // each function's contract is the FMI 3.0 API's

    use super::*;

    /// A function of the instance alone.
    pub unsafe fn call<M: Model>(c: Fmi3Instance, f: F3, body: fn(&mut Instance<M>) -> Status) -> c_int {
        // SAFETY: `c` per the FMI contract.
        unsafe { with3::<M>(c, f, body) }
    }

    /// fmi3Get{Float64,Int32,Boolean}: value references and `n_values` values out.
    pub unsafe fn get_values<M: Model, T>(
        c: Fmi3Instance,
        f: F3,
        (vrs, n_vrs): (*const Fmi3ValueReference, usize),
        (values, n_values): (*mut T, usize),
        body: fn(&mut Instance<M>, &[u32], &mut [T]) -> Status,
    ) -> c_int {
        // SAFETY: `c` per the FMI contract; `vrs` and `values` hold their counts if non-NULL.
        unsafe {
            with3::<M>(c, f, |inst| match (slice(vrs, n_vrs), slice_mut(values, n_values)) {
                (Some(vrs), Some(values)) => body(inst, vrs, values),
                _ => inst.reject(f, "valueReferences or values is NULL"),
            })
        }
    }

    /// fmi3Set{Float64,Int32,Boolean}: value references and `n_values` values in.
    pub unsafe fn set_values<M: Model, T>(
        c: Fmi3Instance,
        f: F3,
        (vrs, n_vrs): (*const Fmi3ValueReference, usize),
        (values, n_values): (*const T, usize),
        body: fn(&mut Instance<M>, &[u32], &[T]) -> Status,
    ) -> c_int {
        // SAFETY: `c` per the FMI contract; `vrs` and `values` hold their counts if non-NULL.
        unsafe {
            with3::<M>(c, f, |inst| match (slice(vrs, n_vrs), slice(values, n_values)) {
                (Some(vrs), Some(values)) => body(inst, vrs, values),
                _ => inst.reject(f, "valueReferences or values is NULL"),
            })
        }
    }

    /// fmi3Get/Set of a type these FMUs have none of; the values are never touched.
    pub unsafe fn absent<M: Model>(
        c: Fmi3Instance,
        f: F3,
        type_name: &str,
        (vrs, n_vrs): (*const Fmi3ValueReference, usize),
        values_null: bool,
        n_values: usize,
    ) -> c_int {
        // SAFETY: `c` per the FMI contract; `vrs` holds `n_vrs` elements if non-NULL.
        unsafe {
            with3::<M>(c, f, |inst| match slice(vrs, n_vrs) {
                Some(_) if values_null && n_values > 0 => inst.reject(f, "values is NULL"),
                Some(vrs) => inst.absent_type(f, type_name, vrs, n_values),
                None => inst.reject(f, "valueReferences is NULL"),
            })
        }
    }

    /// fmi3GetClock / fmi3SetClock (one flag per value reference).
    pub unsafe fn clock_values<M: Model>(
        c: Fmi3Instance,
        f: F3,
        vrs: *const Fmi3ValueReference,
        n: usize,
    ) -> c_int {
        // SAFETY: `c` per the FMI contract; `vrs` holds `n` elements if non-NULL.
        unsafe {
            with3::<M>(c, f, |inst| match slice(vrs, n) {
                Some(vrs) => inst.clock_values(f, vrs),
                None => inst.reject(f, "valueReferences is NULL"),
            })
        }
    }

    pub unsafe fn enter_initialization_mode<M: Model>(
        c: Fmi3Instance,
        tolerance: Option<f64>,
        start: f64,
        stop: Option<f64>,
    ) -> c_int {
        // SAFETY: `c` per the FMI contract.
        unsafe {
            with3::<M>(c, F3::EnterInitializationMode, |inst| {
                inst.enter_initialization_mode_fmi3(tolerance, start, stop)
            })
        }
    }

    /// fmi3DoStep: the outputs are written on fmi3OK, and lastSuccessfulTime always.
    pub unsafe fn do_step<M: Model>(
        c: Fmi3Instance,
        (t, h): (f64, f64),
        event_handling_needed: *mut bool,
        terminate_simulation: *mut bool,
        early_return: *mut bool,
        last_successful_time: *mut f64,
    ) -> c_int {
        let f = F3::DoStep;
        // SAFETY: `c` per the FMI contract; each output pointer NULL or one writable value.
        unsafe {
            with3::<M>(c, f, |inst| {
                let (Some(event), Some(terminate), Some(early), Some(last)) = (
                    event_handling_needed.as_mut(),
                    terminate_simulation.as_mut(),
                    early_return.as_mut(),
                    last_successful_time.as_mut(),
                ) else {
                    return inst.reject(
                        f,
                        "eventHandlingNeeded, terminateSimulation, earlyReturn or lastSuccessfulTime is NULL",
                    );
                };
                let (status, outcome) = inst.do_step_fmi3(t, h);
                if status == Status::Ok {
                    *event = outcome.event_handling_needed;
                    *terminate = outcome.terminate_simulation;
                    *early = outcome.early_return;
                }
                *last = outcome.last_successful_time;
                status
            })
        }
    }

    /// fmi3GetNumberOfContinuousStates / fmi3GetNumberOfEventIndicators.
    pub unsafe fn count<M: Model>(c: Fmi3Instance, f: F3, out: *mut usize) -> c_int {
        // SAFETY: `c` per the FMI contract; `out` NULL or one writable size_t.
        unsafe {
            with3::<M>(c, f, |inst| match out.as_mut() {
                Some(out) => inst.count_fmi3(f, out),
                None => inst.reject(f, "the output pointer is NULL"),
            })
        }
    }

    pub unsafe fn activate_model_partition<M: Model>(
        c: Fmi3Instance,
        clock: Fmi3ValueReference,
        t: f64,
    ) -> c_int {
        // SAFETY: `c` per the FMI contract.
        unsafe { with3::<M>(c, F3::ActivateModelPartition, |inst| inst.activate_model_partition(clock, t)) }
    }

    /// fmi3GetIntervalDecimal: intervals and qualifiers, written on fmi3OK.
    pub unsafe fn get_interval_decimal<M: Model>(
        c: Fmi3Instance,
        (vrs, n): (*const Fmi3ValueReference, usize),
        intervals: *mut f64,
        qualifiers: *mut Fmi3IntervalQualifier,
    ) -> c_int {
        let f = F3::GetIntervalDecimal;
        // SAFETY: `c` per the FMI contract; the arrays hold `n` elements if non-NULL.
        unsafe {
            with3::<M>(c, f, |inst| {
                match (slice(vrs, n), slice_mut(intervals, n), slice_mut(qualifiers, n)) {
                    (Some(vrs), Some(intervals), Some(qualifiers)) => {
                        let status = inst.get_interval_decimal(vrs, intervals);
                        if status == Status::Ok {
                            qualifiers.fill(FMI3_INTERVAL_UNCHANGED);
                        }
                        status
                    }
                    _ => inst.reject(f, "valueReferences, intervals or qualifiers is NULL"),
                }
            })
        }
    }

    /// fmi3GetIntervalFraction: counters, resolutions and qualifiers, written on fmi3OK.
    pub unsafe fn get_interval_fraction<M: Model>(
        c: Fmi3Instance,
        (vrs, n): (*const Fmi3ValueReference, usize),
        (counters, resolutions): (*mut u64, *mut u64),
        qualifiers: *mut Fmi3IntervalQualifier,
    ) -> c_int {
        let f = F3::GetIntervalFraction;
        // SAFETY: `c` per the FMI contract; the arrays hold `n` elements if non-NULL.
        unsafe {
            with3::<M>(c, f, |inst| {
                match (
                    slice(vrs, n),
                    slice_mut(counters, n),
                    slice_mut(resolutions, n),
                    slice_mut(qualifiers, n),
                ) {
                    (Some(vrs), Some(counters), Some(resolutions), Some(qualifiers)) => {
                        let status = inst.get_interval_fraction(vrs, counters, resolutions);
                        if status == Status::Ok {
                            qualifiers.fill(FMI3_INTERVAL_UNCHANGED);
                        }
                        status
                    }
                    _ => inst.reject(f, "valueReferences, counters, resolutions or qualifiers is NULL"),
                }
            })
        }
    }

    /// fmi3GetShiftDecimal (`counters` NULL) / fmi3GetShiftFraction: the shift is 0.
    pub unsafe fn get_shift<M: Model>(
        c: Fmi3Instance,
        f: F3,
        (vrs, n): (*const Fmi3ValueReference, usize),
        shifts: *mut f64,
        (counters, resolutions): (*mut u64, *mut u64),
    ) -> c_int {
        // SAFETY: `c` per the FMI contract; the arrays hold `n` elements if non-NULL.
        unsafe {
            with3::<M>(c, f, |inst| {
                let decimal = f == F3::GetShiftDecimal;
                let outputs = if decimal {
                    slice_mut(shifts, n).map(|s| (Some(s), None))
                } else {
                    slice_mut(counters, n).zip(slice_mut(resolutions, n)).map(|pair| (None, Some(pair)))
                };
                match (slice(vrs, n), outputs) {
                    (Some(vrs), Some((mut shifts, mut fraction))) => inst.get_shift(f, vrs, |i| {
                        if let Some(shifts) = shifts.as_deref_mut() {
                            shifts[i] = 0.0;
                        }
                        if let Some((counters, resolutions)) = fraction.as_mut() {
                            (counters[i], resolutions[i]) = (0, 1);
                        }
                    }),
                    _ => inst.reject(f, "valueReferences or an output array is NULL"),
                }
            })
        }
    }

    /// fmi3SetInterval* / fmi3SetShift*: the values are only read after the checks, never.
    pub unsafe fn set_clock_timing<M: Model>(
        c: Fmi3Instance,
        f: F3,
        vrs: *const Fmi3ValueReference,
        n: usize,
    ) -> c_int {
        // SAFETY: `c` per the FMI contract; `vrs` holds `n` elements if non-NULL.
        unsafe {
            with3::<M>(c, f, |inst| match slice(vrs, n) {
                Some(vrs) => inst.set_clock_timing(f, vrs),
                None => inst.reject(f, "valueReferences is NULL"),
            })
        }
    }

    pub unsafe fn set_debug_logging<M: Model>(
        c: Fmi3Instance,
        on: bool,
        n: usize,
        categories: *const Fmi3String,
    ) -> c_int {
        // SAFETY: `c` per the FMI contract; `categories` holds `n` C strings if non-NULL.
        unsafe {
            with3::<M>(c, F3::SetDebugLogging, |inst| {
                let Some(list) = slice(categories, n) else {
                    return inst.reject(F3::SetDebugLogging, "categories is NULL");
                };
                let mut names = Vec::with_capacity(n);
                for &p in list {
                    match string(p) {
                        Some(s) => names.push(s),
                        None => return inst.reject(F3::SetDebugLogging, "a category name is NULL"),
                    }
                }
                inst.set_debug_logging(on, &names)
            })
        }
    }

    /// The FMU-state functions: FMI 2.0's bodies (the handles are the same), which an FMI 3.0
    /// instance names by their FMI 3.0 names.
    pub use crate::fmi::ffi::entry::{
        deserialize_fmu_state, free_fmu_state, get_fmu_state, serialize_fmu_state, serialized_fmu_state_size,
        set_fmu_state,
    };
}

pub mod entry_me {
    //! Generic bodies of the Model Exchange functions and of the partial derivatives of a
    //! model with Model Exchange; see [`crate::export_fmi3`].
    #![allow(clippy::missing_safety_doc)] // each function's contract is the FMI 3.0 API's

    use super::*;
    use crate::fmi::instance::fmi3_model_exchange::DiscreteStatesUpdate;
    use crate::fmi::model::ModelExchange;

    /// fmi3EnterEventMode: Model Exchange's; Co-Simulation declares hasEventMode false.
    pub unsafe fn enter_event_mode<M: ModelExchange>(c: Fmi3Instance) -> c_int {
        // SAFETY: `c` per the FMI contract.
        unsafe {
            with3::<M>(c, F3::EnterEventMode, |inst| match inst.interface() {
                Interface::ModelExchange => inst.enter_event_mode(),
                _ => inst.enter_event_mode_without_event_mode(),
            })
        }
    }

    /// fmi3UpdateDiscreteStates: the six outputs, written on fmi3OK.
    pub unsafe fn update_discrete_states<M: ModelExchange>(
        c: Fmi3Instance,
        flags: [*mut bool; 5],
        next_event_time: *mut f64,
    ) -> c_int {
        let f = F3::UpdateDiscreteStates;
        // SAFETY: `c` per the FMI contract; each output pointer NULL or one writable value.
        unsafe {
            with3::<M>(c, f, |inst| {
                if flags.iter().any(|p| p.is_null()) || next_event_time.is_null() {
                    return inst.reject(f, "an output pointer is NULL");
                }
                let mut out = DiscreteStatesUpdate::default();
                let status = inst.update_discrete_states(&mut out);
                if status == Status::Ok {
                    *flags[0] = out.discrete_states_need_update;
                    *flags[1] = out.terminate_simulation;
                    *flags[2] = out.nominals_of_continuous_states_changed;
                    *flags[3] = out.values_of_continuous_states_changed;
                    *flags[4] = out.next_event_time_defined;
                    *next_event_time = out.next_event_time;
                }
                status
            })
        }
    }

    pub unsafe fn completed_integrator_step<M: ModelExchange>(
        c: Fmi3Instance,
        enter_event_mode: *mut bool,
        terminate_simulation: *mut bool,
    ) -> c_int {
        let f = F3::CompletedIntegratorStep;
        // SAFETY: `c` per the FMI contract; the outputs NULL or one writable bool each.
        unsafe {
            with3::<M>(c, f, |inst| match (enter_event_mode.as_mut(), terminate_simulation.as_mut()) {
                (Some(enter), Some(terminate)) => {
                    let (mut e, mut t) = (false, false);
                    let status = inst.completed_integrator_step(&mut e, &mut t);
                    if status == Status::Ok {
                        (*enter, *terminate) = (e, t);
                    }
                    status
                }
                _ => inst.reject(f, "enterEventMode or terminateSimulation is NULL"),
            })
        }
    }

    /// fmi3GetDirectionalDerivative / fmi3GetAdjointDerivative: Model Exchange provides them,
    /// the other interfaces declare them false.
    pub unsafe fn partial_derivative<M: ModelExchange>(
        c: Fmi3Instance,
        f: F3,
        (unknowns, n_unknowns): (*const Fmi3ValueReference, usize),
        (knowns, n_knowns): (*const Fmi3ValueReference, usize),
        (seed, n_seed): (*const f64, usize),
        (sensitivity, n_sensitivity): (*mut f64, usize),
    ) -> c_int {
        // SAFETY: `c` per the FMI contract; each array holds its count if non-NULL.
        unsafe {
            with3::<M>(c, f, |inst| {
                if inst.interface() != Interface::ModelExchange {
                    return inst.refuse_derivatives(f);
                }
                match (
                    slice(unknowns, n_unknowns),
                    slice(knowns, n_knowns),
                    slice(seed, n_seed),
                    slice_mut(sensitivity, n_sensitivity),
                ) {
                    (Some(u), Some(k), Some(s), Some(out)) if f == F3::GetAdjointDerivative => {
                        inst.get_adjoint_derivative(u, k, s, out)
                    }
                    (Some(u), Some(k), Some(s), Some(out)) => {
                        inst.get_directional_derivative_fmi3(u, k, s, out)
                    }
                    _ => inst.reject(f, "unknowns, knowns, seed or sensitivity is NULL"),
                }
            })
        }
    }
}

/// Exports the 75 functions of fmi3Functions.h for one model type: Co-Simulation (and, for a
/// model with [`SCHEDULED_EXECUTION`](crate::fmi::model::Model::SCHEDULED_EXECUTION), Scheduled
/// Execution); with `export_fmi3!(Model, model_exchange)` (the model implements
/// [`ModelExchange`](crate::fmi::model::ModelExchange)) Model Exchange too. The functions of an
/// interface the model lacks are exported all the same and refuse every call.
#[macro_export]
macro_rules! export_fmi3 {
    ($model:ty) => {
        $crate::__export_fmi3_common!($model, false);
        const _: () = {
            use $crate::fmi::fmi3::abi::Fmi3ValueReference as Vr;
            use $crate::fmi::fmi3::ffi::entry;
            use $crate::fmi::fmi3::function::Fmi3Function as F3;
            $crate::__fmi3_export! { c;
                EnterEventMode() => entry::call::<$model>(c, F3::EnterEventMode, |i| i.enter_event_mode_without_event_mode());
                GetDirectionalDerivative(_u: *const Vr, _nu: usize, _k: *const Vr, _nk: usize, _s: *const f64, _ns: usize, _o: *mut f64, _no: usize)
                    => entry::call::<$model>(c, F3::GetDirectionalDerivative, |i| i.refuse_derivatives(F3::GetDirectionalDerivative));
                GetAdjointDerivative(_u: *const Vr, _nu: usize, _k: *const Vr, _nk: usize, _s: *const f64, _ns: usize, _o: *mut f64, _no: usize)
                    => entry::call::<$model>(c, F3::GetAdjointDerivative, |i| i.refuse_derivatives(F3::GetAdjointDerivative));
                UpdateDiscreteStates(_a: *mut bool, _b: *mut bool, _n: *mut bool, _d: *mut bool, _e: *mut bool, _t: *mut f64)
                    => entry::call::<$model>(c, F3::UpdateDiscreteStates, |i| i.foreign(F3::UpdateDiscreteStates));
                EnterContinuousTimeMode() => entry::call::<$model>(c, F3::EnterContinuousTimeMode, |i| i.foreign(F3::EnterContinuousTimeMode));
                CompletedIntegratorStep(_n: bool, _e: *mut bool, _t: *mut bool)
                    => entry::call::<$model>(c, F3::CompletedIntegratorStep, |i| i.foreign(F3::CompletedIntegratorStep));
                SetTime(_t: f64) => entry::call::<$model>(c, F3::SetTime, |i| i.foreign(F3::SetTime));
                SetContinuousStates(_x: *const f64, _n: usize) => entry::call::<$model>(c, F3::SetContinuousStates, |i| i.foreign(F3::SetContinuousStates));
                GetContinuousStateDerivatives(_x: *mut f64, _n: usize)
                    => entry::call::<$model>(c, F3::GetContinuousStateDerivatives, |i| i.foreign(F3::GetContinuousStateDerivatives));
                GetEventIndicators(_x: *mut f64, _n: usize) => entry::call::<$model>(c, F3::GetEventIndicators, |i| i.foreign(F3::GetEventIndicators));
                GetContinuousStates(_x: *mut f64, _n: usize) => entry::call::<$model>(c, F3::GetContinuousStates, |i| i.foreign(F3::GetContinuousStates));
                GetNominalsOfContinuousStates(_x: *mut f64, _n: usize)
                    => entry::call::<$model>(c, F3::GetNominalsOfContinuousStates, |i| i.foreign(F3::GetNominalsOfContinuousStates));
            }
        };
    };
    ($model:ty, model_exchange) => {
        $crate::__export_fmi3_common!($model, true);
        const _: () = {
            use $crate::fmi::fmi3::abi::Fmi3ValueReference as Vr;
            use $crate::fmi::fmi3::ffi::{entry, entry_me};
            use $crate::fmi::fmi3::function::Fmi3Function as F3;
            use $crate::fmi::ffi::{FmiFunction as F2, entry_me as entry2_me};
            use $crate::fmi::instance::Instance;
            $crate::__fmi3_export! { c;
                EnterEventMode() => entry_me::enter_event_mode::<$model>(c);
                GetDirectionalDerivative(u: *const Vr, nu: usize, k: *const Vr, nk: usize, s: *const f64, ns: usize, o: *mut f64, no: usize)
                    => entry_me::partial_derivative::<$model>(c, F3::GetDirectionalDerivative, (u, nu), (k, nk), (s, ns), (o, no));
                GetAdjointDerivative(u: *const Vr, nu: usize, k: *const Vr, nk: usize, s: *const f64, ns: usize, o: *mut f64, no: usize)
                    => entry_me::partial_derivative::<$model>(c, F3::GetAdjointDerivative, (u, nu), (k, nk), (s, ns), (o, no));
                UpdateDiscreteStates(a: *mut bool, b: *mut bool, d: *mut bool, e: *mut bool, g: *mut bool, t: *mut f64)
                    => entry_me::update_discrete_states::<$model>(c, [a, b, d, e, g], t);
                EnterContinuousTimeMode() => entry::call::<$model>(c, F3::EnterContinuousTimeMode, Instance::enter_continuous_time_mode);
                CompletedIntegratorStep(_n: bool, e: *mut bool, t: *mut bool) => entry_me::completed_integrator_step::<$model>(c, e, t);
                SetTime(t: f64) => entry2_me::set_time::<$model>(c, F2::SetTime, t);
                SetContinuousStates(x: *const f64, n: usize) => entry2_me::set_continuous_states::<$model>(c, F2::SetContinuousStates, x, n);
                GetContinuousStateDerivatives(x: *mut f64, n: usize)
                    => entry2_me::get_array::<$model>(c, F2::GetDerivatives, x, n, Instance::get_derivatives);
                GetEventIndicators(x: *mut f64, n: usize)
                    => entry2_me::get_array::<$model>(c, F2::GetEventIndicators, x, n, Instance::get_event_indicators);
                GetContinuousStates(x: *mut f64, n: usize)
                    => entry2_me::get_array::<$model>(c, F2::GetContinuousStates, x, n, Instance::get_continuous_states);
                GetNominalsOfContinuousStates(x: *mut f64, n: usize)
                    => entry2_me::get_array::<$model>(c, F2::GetNominalsOfContinuousStates, x, n, Instance::get_nominals);
            }
        };
    };
}

/// The functions common to both forms of [`export_fmi3!`](crate::export_fmi3);
/// `$model_exchange`: the binary has the Model Exchange functions.
#[macro_export]
#[doc(hidden)]
macro_rules! __export_fmi3_common {
    ($model:ty, $model_exchange:expr) => {
        const _: () = {
            use std::ffi::{c_char, c_int};
            use $crate::fmi::fmi3::abi::{
                Fmi3Binary, Fmi3ClockUpdateCallback, Fmi3FmuState as S, Fmi3Instance, Fmi3InstanceEnvironment,
                Fmi3IntermediateUpdateCallback, Fmi3LockPreemptionCallback, Fmi3LogMessageCallback, Fmi3String,
                Fmi3UnlockPreemptionCallback, Fmi3ValueReference as Vr,
            };
            use $crate::fmi::fmi3::ffi::{Instantiation, entry, instantiate};
            use $crate::fmi::fmi3::function::Fmi3Function as F3;
            use $crate::fmi::ffi::FmiFunction as F2;
            use $crate::fmi::instance::{Instance, Interface};

            #[unsafe(export_name = "fmi3GetVersion")]
            pub extern "C" fn get_version() -> *const c_char {
                c"3.0".as_ptr()
            }
            #[allow(clippy::too_many_arguments)]
            #[unsafe(export_name = "fmi3InstantiateModelExchange")]
            pub unsafe extern "C" fn instantiate_model_exchange(
                instance_name: Fmi3String,
                instantiation_token: Fmi3String,
                resource_path: Fmi3String,
                _visible: bool,
                logging_on: bool,
                environment: Fmi3InstanceEnvironment,
                log_message: Option<Fmi3LogMessageCallback>,
            ) -> Fmi3Instance {
                let interface = Interface::ModelExchange;
                let args = Instantiation { interface, available: $model_exchange, instance_name, instantiation_token,
                    resource_path, logging_on, environment, log_message };
                // SAFETY: the importer's arguments, passed on under the same contract.
                unsafe { instantiate::<$model>(&args, |_| ()) }
            }
            #[allow(clippy::too_many_arguments)]
            #[unsafe(export_name = "fmi3InstantiateCoSimulation")]
            pub unsafe extern "C" fn instantiate_co_simulation(
                instance_name: Fmi3String,
                instantiation_token: Fmi3String,
                resource_path: Fmi3String,
                _visible: bool,
                logging_on: bool,
                event_mode_used: bool,
                early_return_allowed: bool,
                _required: *const Vr,
                n_required: usize,
                environment: Fmi3InstanceEnvironment,
                log_message: Option<Fmi3LogMessageCallback>,
                _intermediate_update: Option<Fmi3IntermediateUpdateCallback>,
            ) -> Fmi3Instance {
                let interface = Interface::CoSimulation;
                let args = Instantiation { interface, available: true, instance_name, instantiation_token,
                    resource_path, logging_on, environment, log_message };
                let options = |i: &Instance<$model>| i.co_simulation_options(event_mode_used, early_return_allowed, n_required);
                // SAFETY: the importer's arguments, passed on under the same contract.
                unsafe { instantiate::<$model>(&args, options) }
            }
            #[allow(clippy::too_many_arguments)]
            #[unsafe(export_name = "fmi3InstantiateScheduledExecution")]
            pub unsafe extern "C" fn instantiate_scheduled_execution(
                instance_name: Fmi3String,
                instantiation_token: Fmi3String,
                resource_path: Fmi3String,
                _visible: bool,
                logging_on: bool,
                environment: Fmi3InstanceEnvironment,
                log_message: Option<Fmi3LogMessageCallback>,
                // No output clocks and one partition: nothing to signal, nothing to lock.
                _clock_update: Option<Fmi3ClockUpdateCallback>,
                _lock_preemption: Option<Fmi3LockPreemptionCallback>,
                _unlock_preemption: Option<Fmi3UnlockPreemptionCallback>,
            ) -> Fmi3Instance {
                let interface = Interface::ScheduledExecution;
                let args = Instantiation { interface, available: true, instance_name, instantiation_token,
                    resource_path, logging_on, environment, log_message };
                // SAFETY: the importer's arguments, passed on under the same contract.
                unsafe { instantiate::<$model>(&args, |_| ()) }
            }
            #[unsafe(export_name = "fmi3FreeInstance")]
            pub unsafe extern "C" fn free_instance(c: Fmi3Instance) {
                // SAFETY: as above.
                unsafe { $crate::fmi::ffi::entry::free_instance::<$model>(c) }
            }
            $crate::__fmi3_export! { c;
                SetDebugLogging(on: bool, n: usize, categories: *const Fmi3String) => entry::set_debug_logging::<$model>(c, on, n, categories);
                EnterInitializationMode(tol_defined: bool, tol: f64, start: f64, stop_defined: bool, stop: f64)
                    => entry::enter_initialization_mode::<$model>(c, tol_defined.then_some(tol), start, stop_defined.then_some(stop));
                ExitInitializationMode() => entry::call::<$model>(c, F3::ExitInitializationMode, Instance::exit_initialization_mode);
                Terminate() => entry::call::<$model>(c, F3::Terminate, Instance::terminate);
                Reset() => entry::call::<$model>(c, F3::Reset, Instance::reset);
                GetFloat64(v: *const Vr, nv: usize, x: *mut f64, n: usize) => entry::get_values::<$model, f64>(c, F3::GetFloat64, (v, nv), (x, n), Instance::get_float64);
                GetInt32(v: *const Vr, nv: usize, x: *mut i32, n: usize) => entry::get_values::<$model, i32>(c, F3::GetInt32, (v, nv), (x, n), Instance::get_int32);
                GetBoolean(v: *const Vr, nv: usize, x: *mut u8, n: usize) => entry::get_values::<$model, u8>(c, F3::GetBoolean, (v, nv), (x, n), Instance::get_boolean_fmi3);
                SetFloat64(v: *const Vr, nv: usize, x: *const f64, n: usize) => entry::set_values::<$model, f64>(c, F3::SetFloat64, (v, nv), (x, n), Instance::set_float64);
                SetInt32(v: *const Vr, nv: usize, x: *const i32, n: usize) => entry::set_values::<$model, i32>(c, F3::SetInt32, (v, nv), (x, n), Instance::set_int32);
                SetBoolean(v: *const Vr, nv: usize, x: *const u8, n: usize) => entry::set_values::<$model, u8>(c, F3::SetBoolean, (v, nv), (x, n), Instance::set_boolean_fmi3);
                GetClock(v: *const Vr, nv: usize, _x: *mut u8) => entry::clock_values::<$model>(c, F3::GetClock, v, nv);
                SetClock(v: *const Vr, nv: usize, _x: *const u8) => entry::clock_values::<$model>(c, F3::SetClock, v, nv);
                GetBinary(v: *const Vr, nv: usize, _sizes: *mut usize, x: *mut Fmi3Binary, n: usize)
                    => entry::absent::<$model>(c, F3::GetBinary, "Binary", (v, nv), x.is_null(), n);
                SetBinary(v: *const Vr, nv: usize, _sizes: *const usize, x: *const Fmi3Binary, n: usize)
                    => entry::absent::<$model>(c, F3::SetBinary, "Binary", (v, nv), x.is_null(), n);
                GetNumberOfVariableDependencies(_v: Vr, _n: *mut usize)
                    => entry::call::<$model>(c, F3::GetNumberOfVariableDependencies, |i| i.refuse(F3::GetNumberOfVariableDependencies));
                GetVariableDependencies(_d: Vr, _ed: *mut usize, _i: *mut Vr, _ei: *mut usize, _k: *mut c_int, _n: usize)
                    => entry::call::<$model>(c, F3::GetVariableDependencies, |i| i.refuse(F3::GetVariableDependencies));
                GetFMUState(s: *mut S) => entry::get_fmu_state::<$model>(c, F2::GetFMUstate, s);
                SetFMUState(s: S) => entry::set_fmu_state::<$model>(c, F2::SetFMUstate, s);
                FreeFMUState(s: *mut S) => entry::free_fmu_state::<$model>(c, F2::FreeFMUstate, s);
                SerializedFMUStateSize(s: S, size: *mut usize) => entry::serialized_fmu_state_size::<$model>(c, F2::SerializedFMUstateSize, s, size);
                SerializeFMUState(s: S, bytes: *mut u8, size: usize)
                    => entry::serialize_fmu_state::<$model>(c, F2::SerializeFMUstate, s, bytes.cast(), size);
                DeserializeFMUState(bytes: *const u8, size: usize, s: *mut S)
                    => entry::deserialize_fmu_state::<$model>(c, F2::DeSerializeFMUstate, bytes.cast(), size, s);
                EnterConfigurationMode() => entry::call::<$model>(c, F3::EnterConfigurationMode, |i| i.refuse(F3::EnterConfigurationMode));
                ExitConfigurationMode() => entry::call::<$model>(c, F3::ExitConfigurationMode, |i| i.refuse(F3::ExitConfigurationMode));
                GetIntervalDecimal(v: *const Vr, n: usize, x: *mut f64, q: *mut c_int) => entry::get_interval_decimal::<$model>(c, (v, n), x, q);
                GetIntervalFraction(v: *const Vr, n: usize, k: *mut u64, r: *mut u64, q: *mut c_int)
                    => entry::get_interval_fraction::<$model>(c, (v, n), (k, r), q);
                GetShiftDecimal(v: *const Vr, n: usize, x: *mut f64)
                    => entry::get_shift::<$model>(c, F3::GetShiftDecimal, (v, n), x, (std::ptr::null_mut(), std::ptr::null_mut()));
                GetShiftFraction(v: *const Vr, n: usize, k: *mut u64, r: *mut u64)
                    => entry::get_shift::<$model>(c, F3::GetShiftFraction, (v, n), std::ptr::null_mut(), (k, r));
                SetIntervalDecimal(v: *const Vr, n: usize, _x: *const f64) => entry::set_clock_timing::<$model>(c, F3::SetIntervalDecimal, v, n);
                SetIntervalFraction(v: *const Vr, n: usize, _k: *const u64, _r: *const u64) => entry::set_clock_timing::<$model>(c, F3::SetIntervalFraction, v, n);
                SetShiftDecimal(v: *const Vr, n: usize, _x: *const f64) => entry::set_clock_timing::<$model>(c, F3::SetShiftDecimal, v, n);
                SetShiftFraction(v: *const Vr, n: usize, _k: *const u64, _r: *const u64) => entry::set_clock_timing::<$model>(c, F3::SetShiftFraction, v, n);
                EvaluateDiscreteStates() => entry::call::<$model>(c, F3::EvaluateDiscreteStates, |i| i.refuse(F3::EvaluateDiscreteStates));
                GetNumberOfEventIndicators(n: *mut usize) => entry::count::<$model>(c, F3::GetNumberOfEventIndicators, n);
                GetNumberOfContinuousStates(n: *mut usize) => entry::count::<$model>(c, F3::GetNumberOfContinuousStates, n);
                EnterStepMode() => entry::call::<$model>(c, F3::EnterStepMode, |i| i.foreign(F3::EnterStepMode));
                GetOutputDerivatives(_v: *const Vr, _nv: usize, _o: *const i32, _x: *mut f64, _n: usize)
                    => entry::call::<$model>(c, F3::GetOutputDerivatives, |i| i.refuse(F3::GetOutputDerivatives));
                DoStep(t: f64, h: f64, _no_set_prior: bool, event: *mut bool, terminate: *mut bool, early: *mut bool, last: *mut f64)
                    => entry::do_step::<$model>(c, (t, h), event, terminate, early, last);
                ActivateModelPartition(clock: Vr, t: f64) => entry::activate_model_partition::<$model>(c, clock, t);
            }
            $crate::__fmi3_absent! { $model; c;
                GetFloat32: *mut f32, "Float32";
                GetInt8: *mut i8, "Int8";
                GetUInt8: *mut u8, "UInt8";
                GetInt16: *mut i16, "Int16";
                GetUInt16: *mut u16, "UInt16";
                GetUInt32: *mut u32, "UInt32";
                GetInt64: *mut i64, "Int64";
                GetUInt64: *mut u64, "UInt64";
                GetString: *mut Fmi3String, "String";
                SetFloat32: *const f32, "Float32";
                SetInt8: *const i8, "Int8";
                SetUInt8: *const u8, "UInt8";
                SetInt16: *const i16, "Int16";
                SetUInt16: *const u16, "UInt16";
                SetUInt32: *const u32, "UInt32";
                SetInt64: *const i64, "Int64";
                SetUInt64: *const u64, "UInt64";
                SetString: *const Fmi3String, "String";
            }
        };
    };
}

/// Exported functions whose first argument is the instance: `c; Function(other C arguments)
/// => body;` where the body may use `c` and the arguments.
#[macro_export]
#[doc(hidden)]
macro_rules! __fmi3_export {
    ($c:ident; $($function:ident($($arg:ident: $type:ty),*) => $body:expr;)*) => {
        $(
            #[allow(non_snake_case, clippy::too_many_arguments)]
            #[unsafe(export_name = concat!("fmi3", stringify!($function)))]
            pub unsafe extern "C" fn $function(
                $c: $crate::fmi::fmi3::abi::Fmi3Instance
                $(, $arg: $type)*
            ) -> std::ffi::c_int {
                // SAFETY: the importer's arguments, passed on under the same contract.
                unsafe { $body }
            }
        )*
    };
}

/// fmi3Get/fmi3Set of the types these FMUs have no variables of: `Function: values, name;`.
#[macro_export]
#[doc(hidden)]
macro_rules! __fmi3_absent {
    ($model:ty; $c:ident; $($function:ident: $values:ty, $name:literal;)*) => {
        $crate::__fmi3_export! { $c;
            $($function(v: *const $crate::fmi::fmi3::abi::Fmi3ValueReference, nv: usize, x: $values, n: usize)
                => $crate::fmi::fmi3::ffi::entry::absent::<$model>(
                    $c, $crate::fmi::fmi3::function::Fmi3Function::$function, $name, (v, nv), x.is_null(), n);)*
        }
    };
}
