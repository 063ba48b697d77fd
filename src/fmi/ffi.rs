//! The C ABI of FMI 2.0 Co-Simulation (and Model Exchange): the logger callback, the FMU-state
//! handles, and the generic bodies of the 34 functions that [`export_fmi2!`](crate::export_fmi2)
//! exports for one model, or 44 with `export_fmi2!(Model, model_exchange)`.
//!
//! Every body checks its pointers, runs inside `catch_unwind` (no panic crosses into C) and
//! hands plain Rust values to [`Instance`], which decides everything else (states, values,
//! log texts). This is the only module with `unsafe`; nothing in `fmi` imports it.

use std::ffi::{CStr, CString, c_char, c_int, c_void};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::{Arc, Mutex, MutexGuard};

use super::fmu_state::{Snapshot, serialize};
use super::instance::{Instance, Log};
use super::model::{Model, ModelExchange, guid};
use super::status::{Status, StatusKind};
use super::uri::resource_path;

use super::abi::Fmi2Type;
pub use super::abi::{CallbackFunctions, Component, Fmi2String, FmuState, LoggerFn, ValueReference};

/// The importer's logger, copied out of the callback struct at instantiation; handed to the
/// instance as a [`Log`].
struct CLogger {
    callback: Option<LoggerFn>,
    environment: *mut c_void,
    instance_name: CString,
}

// SAFETY: the logger only passes `environment` back to the importer's callback, on whatever
// thread the importer calls the FMU from; FMI 2.0.5 (2.1.5) lets an importer use an instance
// from any thread as long as calls on it do not overlap, which the C contract guarantees.
unsafe impl Send for CLogger {}

impl CLogger {
    fn log(&self, status: Status, category: &str, message: &str) {
        let Some(callback) = self.callback else { return };
        let text = CString::new(message.replace('\0', " ")).unwrap_or_default();
        let category = CString::new(category).unwrap_or_default();
        // SAFETY: `callback` and `environment` come from the importer's callback struct and
        // are valid for the instance's lifetime (FMI 2.0.5, 2.1.5); every string passed is a
        // NUL-terminated CString that outlives the call, and the format "%s" consumes
        // exactly the one vararg given, so `%` in the text is never interpreted.
        unsafe {
            callback(
                self.environment,
                self.instance_name.as_ptr(),
                status as c_int,
                category.as_ptr(),
                c"%s".as_ptr(),
                text.as_ptr(),
            )
        }
    }
}

impl CLogger {
    fn into_log(self) -> Log {
        Box::new(move |status, category, message| self.log(status, category, message))
    }
}

/// The FMU states an instance handed out (fmi2GetFMUstate, fmi2DeSerializeFMUstate) that the
/// importer has not freed yet: fmi2FreeInstance frees them, as it "frees all the allocated memory
/// and other resources that have been allocated by the functions of the FMU interface" (FMI
/// 2.0.5, 2.1.5). Each state shares its owner's list, so that a state freed through another
/// instance of the same FMU leaves it too.
#[derive(Clone, Default)]
pub struct FmuStates(Arc<Mutex<Vec<usize>>>);

impl FmuStates {
    fn list(&self) -> MutexGuard<'_, Vec<usize>> {
        self.0.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
    }
    fn add(&self, address: usize) {
        self.list().push(address);
    }
    fn remove(&self, address: usize) {
        let mut list = self.list();
        if let Some(i) = list.iter().position(|&a| a == address) {
            list.swap_remove(i);
        }
    }
    fn take_all(&self) -> Vec<usize> {
        std::mem::take(&mut *self.list())
    }
}

/// What an `fmi2Component` points to. The tag catches a component of another FMU (or one
/// already freed, as long as the memory was not reused).
#[repr(C)]
struct Wrapper<M: Model> {
    tag: u64,
    instance: Instance<M>,
    /// FMU states handed out and not yet freed (freed with the instance).
    fmu_states: FmuStates,
}

fn tag<M: Model>() -> u64 {
    M::MODEL_IDENTIFIER
        .bytes()
        .fold(0x9e37_79b9_7f4a_7c15, |h, b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3))
}

/// Runs `body` on the instance behind `c`, containing panics.
///
/// # Safety
/// `c` must be NULL or a pointer returned by [`entry::instantiate`] for the same model and
/// not yet freed (the FMI calling contract).
unsafe fn with_instance<M: Model>(
    c: Component,
    function: &str,
    body: impl FnOnce(&mut Instance<M>) -> Status,
) -> c_int {
    // SAFETY: passed on, same contract.
    unsafe { with_wrapper::<M>(c, function, |w| body(&mut w.instance)) }
}

/// [`with_instance`] for the bodies that also need the FMU-state list.
///
/// # Safety
/// As for [`with_instance`].
unsafe fn with_wrapper<M: Model>(
    c: Component,
    function: &str,
    body: impl FnOnce(&mut Wrapper<M>) -> Status,
) -> c_int {
    if c.is_null() {
        return Status::Error as c_int; // no instance, hence no logger to say why
    }
    let wrapper = c.cast::<Wrapper<M>>();
    // SAFETY: by the contract above, `c` points to a live `Wrapper<M>`; the tag is checked
    // before anything else is touched.
    if unsafe { (*wrapper).tag } != tag::<M>() {
        return Status::Error as c_int;
    }
    // SAFETY: as above; FMI forbids concurrent calls on one instance, so this is the only
    // reference for the duration of the call.
    let w = unsafe { &mut *wrapper };
    match catch_unwind(AssertUnwindSafe(|| body(w))) {
        Ok(status) => status as c_int,
        Err(payload) => {
            // SAFETY: the closure that borrowed the wrapper has ended.
            let instance = unsafe { &mut (*wrapper).instance };
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_default();
            instance.reject(function, &format!("internal error (panic: {what}); the instance must be reset"));
            Status::Error as c_int
        }
    }
}

/// Borrows a C array of `n` elements; NULL is accepted only for `n == 0`.
///
/// # Safety
/// If non-NULL, `ptr` must point to `n` initialised elements valid for the call.
unsafe fn slice<'a, T>(ptr: *const T, n: usize) -> Option<&'a [T]> {
    if n == 0 {
        Some(&[])
    } else if ptr.is_null() {
        None
    } else {
        // SAFETY: non-NULL and, by the caller's contract, `n` valid elements.
        Some(unsafe { std::slice::from_raw_parts(ptr, n) })
    }
}

/// Mutable twin of [`slice`].
///
/// # Safety
/// If non-NULL, `ptr` must point to `n` writable elements valid for the call.
unsafe fn slice_mut<'a, T>(ptr: *mut T, n: usize) -> Option<&'a mut [T]> {
    if n == 0 {
        Some(&mut [])
    } else if ptr.is_null() {
        None
    } else {
        // SAFETY: non-NULL and, by the caller's contract, `n` writable elements.
        Some(unsafe { std::slice::from_raw_parts_mut(ptr, n) })
    }
}

/// Reads a C string; `None` for NULL or non-UTF-8.
///
/// # Safety
/// If non-NULL, `s` must be a NUL-terminated string valid for the call.
unsafe fn string<'a>(s: *const c_char) -> Option<&'a str> {
    if s.is_null() {
        return None;
    }
    // SAFETY: non-NULL and NUL-terminated by the caller's contract.
    unsafe { CStr::from_ptr(s) }.to_str().ok()
}

pub mod entry {
    //! Generic bodies of the exported functions; see [`crate::export_fmi2`].
    #![allow(clippy::missing_safety_doc)] // each function's contract is the FMI 2.0 API's

    use super::*;

    pub fn get_types_platform() -> *const c_char {
        c"default".as_ptr()
    }

    pub fn get_version() -> *const c_char {
        c"2.0".as_ptr()
    }

    pub unsafe fn instantiate<M: Model>(
        instance_name: Fmi2String,
        fmu_type: c_int,
        fmu_guid: Fmi2String,
        resource_location: Fmi2String,
        functions: *const CallbackFunctions,
        visible: c_int,
        logging_on: c_int,
    ) -> Component {
        // SAFETY: passed on, same contract.
        unsafe {
            instantiate_with::<M>(
                instance_name,
                fmu_type,
                fmu_guid,
                resource_location,
                functions,
                visible,
                logging_on,
                None,
            )
        }
    }

    /// fmi2Instantiate of a model with both interfaces: fmuType picks the state machine.
    pub unsafe fn instantiate_model_exchange<M: ModelExchange>(
        instance_name: Fmi2String,
        fmu_type: c_int,
        fmu_guid: Fmi2String,
        resource_location: Fmi2String,
        functions: *const CallbackFunctions,
        visible: c_int,
        logging_on: c_int,
    ) -> Component {
        // SAFETY: passed on, same contract.
        unsafe {
            instantiate_with::<M>(
                instance_name,
                fmu_type,
                fmu_guid,
                resource_location,
                functions,
                visible,
                logging_on,
                Some(Instance::<M>::new_model_exchange),
            )
        }
    }

    #[allow(clippy::too_many_arguments)]
    unsafe fn instantiate_with<M: Model>(
        instance_name: Fmi2String,
        fmu_type: c_int,
        fmu_guid: Fmi2String,
        resource_location: Fmi2String,
        functions: *const CallbackFunctions,
        _visible: c_int,
        logging_on: c_int,
        model_exchange: Option<fn(Log, bool) -> Instance<M>>,
    ) -> Component {
        let made = catch_unwind(AssertUnwindSafe(|| {
            // SAFETY: NULL or the importer's callback struct, valid during this call; the
            // members are copied out by value.
            let (callback, environment) = match unsafe { functions.as_ref() } {
                Some(f) => (f.logger, f.component_environment),
                None => (None, std::ptr::null_mut()),
            };
            // SAFETY: NULL or a NUL-terminated string valid during this call (copied).
            let name = unsafe { string(instance_name) }.unwrap_or("");
            let logger =
                CLogger { callback, environment, instance_name: CString::new(name).unwrap_or_default() };
            let fail = |reason: String| {
                logger.log(Status::Error, "logStatusError", &format!("fmi2Instantiate: {reason}"));
                None
            };
            if functions.is_null() {
                return None; // nobody to tell
            }
            if callback.is_none() {
                return None; // the standard requires a logger; without one we cannot explain
            }
            if name.trim().is_empty() {
                return fail("instanceName is NULL or empty".into());
            }
            let me = fmu_type == Fmi2Type::ModelExchange as c_int && model_exchange.is_some();
            if fmu_type != Fmi2Type::CoSimulation as c_int && !me {
                let kind = if fmu_type == Fmi2Type::ModelExchange as c_int {
                    Fmi2Type::ModelExchange.name()
                } else {
                    "an unknown fmuType"
                };
                return fail(format!(
                    "{kind} ({fmu_type}) requested, but this FMU supports only fmi2CoSimulation"
                ));
            }
            let expected = guid::<M>();
            // SAFETY: NULL or a NUL-terminated string valid during this call.
            match unsafe { string(fmu_guid) } {
                Some(g) if g == expected => {}
                Some(g) => {
                    return fail(format!(
                        "wrong GUID \"{g}\", expected \"{expected}\" (modelDescription.xml and binary do not match)"
                    ));
                }
                None => return fail("fmuGUID is NULL".into()),
            }
            // Our models need no resources; a location we cannot read is only worth a note.
            // SAFETY: NULL or a NUL-terminated string valid during this call.
            if let Some(Err(why)) = unsafe { string(resource_location) }.map(resource_path) {
                logger.log(
                    Status::Warning,
                    "logStatusWarning",
                    &format!("fmi2Instantiate: fmuResourceLocation ignored: {why}"),
                );
            }
            let instance = match model_exchange {
                Some(new) if me => new(logger.into_log(), logging_on != 0),
                _ => Instance::<M>::new(logger.into_log(), logging_on != 0),
            };
            Some(Box::new(Wrapper { tag: tag::<M>(), instance, fmu_states: FmuStates::default() }))
        }));
        match made {
            Ok(Some(wrapper)) => Box::into_raw(wrapper).cast(),
            _ => std::ptr::null_mut(),
        }
    }

    pub unsafe fn free_instance<M: Model>(c: Component) {
        if c.is_null() {
            return;
        }
        let wrapper = c.cast::<Wrapper<M>>();
        // SAFETY: `c` came from `instantiate::<M>` (tag checked) and is freed exactly once
        // here; the tag is cleared so a second free of the same pointer is refused while
        // the memory is not reused. The FMU states still listed are live `StateBox<M>`es of
        // this instance (each leaves the list when freed), freed here exactly once.
        unsafe {
            if (*wrapper).tag != tag::<M>() {
                return;
            }
            (*wrapper).tag = 0;
            let _ = catch_unwind(AssertUnwindSafe(|| {
                for address in (*wrapper).fmu_states.take_all() {
                    let state = address as *mut StateBox<M>;
                    (*state).tag = 0;
                    drop(Box::from_raw(state));
                }
                drop(Box::from_raw(wrapper))
            }));
        }
    }

    pub unsafe fn set_debug_logging<M: Model>(
        c: Component,
        on: c_int,
        n: usize,
        categories: *const Fmi2String,
    ) -> c_int {
        // SAFETY: `c` per the FMI contract; `categories` holds `n` C strings if non-NULL.
        unsafe {
            with_instance::<M>(c, "fmi2SetDebugLogging", |inst| {
                let Some(list) = slice(categories, n) else {
                    return inst.reject("fmi2SetDebugLogging", "categories is NULL");
                };
                let mut names = Vec::with_capacity(n);
                for &p in list {
                    match string(p) {
                        Some(s) => names.push(s),
                        None => return inst.reject("fmi2SetDebugLogging", "a category name is NULL"),
                    }
                }
                inst.set_debug_logging(on != 0, &names)
            })
        }
    }

    pub unsafe fn setup_experiment<M: Model>(
        c: Component,
        _tol_defined: c_int,
        _tol: f64,
        start: f64,
        stop_defined: c_int,
        stop: f64,
    ) -> c_int {
        // SAFETY: `c` per the FMI contract.
        unsafe {
            with_instance::<M>(c, "fmi2SetupExperiment", |i| {
                i.setup_experiment(start, (stop_defined != 0).then_some(stop))
            })
        }
    }

    pub unsafe fn enter_initialization_mode<M: Model>(c: Component) -> c_int {
        // SAFETY: `c` per the FMI contract.
        unsafe { with_instance::<M>(c, "fmi2EnterInitializationMode", |i| i.enter_initialization_mode()) }
    }

    pub unsafe fn exit_initialization_mode<M: Model>(c: Component) -> c_int {
        // SAFETY: `c` per the FMI contract.
        unsafe { with_instance::<M>(c, "fmi2ExitInitializationMode", |i| i.exit_initialization_mode()) }
    }

    pub unsafe fn terminate<M: Model>(c: Component) -> c_int {
        // SAFETY: `c` per the FMI contract.
        unsafe { with_instance::<M>(c, "fmi2Terminate", |i| i.terminate()) }
    }

    pub unsafe fn reset<M: Model>(c: Component) -> c_int {
        // SAFETY: `c` per the FMI contract.
        unsafe { with_instance::<M>(c, "fmi2Reset", |i| i.reset()) }
    }

    pub unsafe fn get_real<M: Model>(
        c: Component,
        vr: *const ValueReference,
        n: usize,
        value: *mut f64,
    ) -> c_int {
        // SAFETY: `c` per the FMI contract; `vr` and `value` hold `n` elements if non-NULL.
        unsafe {
            with_instance::<M>(c, "fmi2GetReal", |inst| match (slice(vr, n), slice_mut(value, n)) {
                (Some(vrs), Some(values)) => inst.get_real(vrs, values),
                _ => inst.reject("fmi2GetReal", "vr or value is NULL"),
            })
        }
    }

    pub unsafe fn get_boolean<M: Model>(
        c: Component,
        vr: *const ValueReference,
        n: usize,
        value: *mut c_int,
    ) -> c_int {
        // SAFETY: as for `get_real`.
        unsafe {
            with_instance::<M>(c, "fmi2GetBoolean", |inst| match (slice(vr, n), slice_mut(value, n)) {
                (Some(vrs), Some(values)) => inst.get_boolean(vrs, values),
                _ => inst.reject("fmi2GetBoolean", "vr or value is NULL"),
            })
        }
    }

    pub unsafe fn set_real<M: Model>(
        c: Component,
        vr: *const ValueReference,
        n: usize,
        value: *const f64,
    ) -> c_int {
        // SAFETY: as for `get_real`.
        unsafe {
            with_instance::<M>(c, "fmi2SetReal", |inst| match (slice(vr, n), slice(value, n)) {
                (Some(vrs), Some(values)) => inst.set_real(vrs, values),
                _ => inst.reject("fmi2SetReal", "vr or value is NULL"),
            })
        }
    }

    pub unsafe fn set_boolean<M: Model>(
        c: Component,
        vr: *const ValueReference,
        n: usize,
        value: *const c_int,
    ) -> c_int {
        // SAFETY: as for `get_real`.
        unsafe {
            with_instance::<M>(c, "fmi2SetBoolean", |inst| match (slice(vr, n), slice(value, n)) {
                (Some(vrs), Some(values)) => inst.set_boolean(vrs, values),
                _ => inst.reject("fmi2SetBoolean", "vr or value is NULL"),
            })
        }
    }

    pub unsafe fn get_integer<M: Model>(
        c: Component,
        vr: *const ValueReference,
        n: usize,
        value: *mut c_int,
    ) -> c_int {
        // SAFETY: as for `get_real`.
        unsafe {
            with_instance::<M>(c, "fmi2GetInteger", |inst| match (slice(vr, n), slice_mut(value, n)) {
                (Some(vrs), Some(values)) => inst.get_integer(vrs, values),
                _ => inst.reject("fmi2GetInteger", "vr or value is NULL"),
            })
        }
    }

    pub unsafe fn set_integer<M: Model>(
        c: Component,
        vr: *const ValueReference,
        n: usize,
        value: *const c_int,
    ) -> c_int {
        // SAFETY: as for `get_real`.
        unsafe {
            with_instance::<M>(c, "fmi2SetInteger", |inst| match (slice(vr, n), slice(value, n)) {
                (Some(vrs), Some(values)) => inst.set_integer(vrs, values),
                _ => inst.reject("fmi2SetInteger", "vr or value is NULL"),
            })
        }
    }

    /// Get/Set String: no such variables, so only empty calls succeed.
    pub unsafe fn no_variables<M: Model>(
        c: Component,
        function: &'static str,
        type_name: &'static str,
        vr: *const ValueReference,
        n: usize,
        value: *const c_void,
    ) -> c_int {
        let setting = function.starts_with("fmi2Set");
        // SAFETY: `c` per the FMI contract; `vr` holds `n` elements if non-NULL.
        unsafe {
            with_instance::<M>(c, function, |inst| match slice(vr, n) {
                Some(vrs) if n == 0 || !value.is_null() => {
                    inst.no_variables_of_type(function, type_name, setting, vrs)
                }
                _ => inst.reject(function, "vr or value is NULL"),
            })
        }
    }

    pub unsafe fn do_step<M: Model>(c: Component, t: f64, h: f64, _no_set_prior: c_int) -> c_int {
        // SAFETY: `c` per the FMI contract.
        unsafe { with_instance::<M>(c, "fmi2DoStep", |i| i.do_step(t, h)) }
    }

    /// Runs a body that needs no pointer: the functions of capabilities declared false.
    pub unsafe fn no_arguments<M: Model>(
        c: Component,
        function: &'static str,
        body: fn(&mut Instance<M>) -> Status,
    ) -> c_int {
        // SAFETY: `c` per the FMI contract.
        unsafe { with_instance::<M>(c, function, body) }
    }

    /// fmi2GetStatus, fmi2GetIntegerStatus, fmi2GetStringStatus: `value` is only checked, as
    /// these report nothing (fmi2Discard where the table allows them).
    pub unsafe fn get_other_status<M: Model>(
        c: Component,
        function: &'static str,
        kind: c_int,
        value: *mut c_void,
        body: fn(&mut Instance<M>, Option<StatusKind>) -> Status,
    ) -> c_int {
        // SAFETY: `c` per the FMI contract; `value` is not dereferenced.
        unsafe {
            with_instance::<M>(c, function, |inst| {
                if value.is_null() {
                    return inst.reject(function, "value is NULL");
                }
                body(inst, StatusKind::from_c(kind))
            })
        }
    }

    pub unsafe fn get_real_status<M: Model>(c: Component, kind: c_int, value: *mut f64) -> c_int {
        // SAFETY: `c` per the FMI contract; `value` is NULL or one writable double.
        unsafe {
            with_instance::<M>(c, "fmi2GetRealStatus", |inst| match value.as_mut() {
                Some(value) => inst.real_status(StatusKind::from_c(kind), value),
                None => inst.reject("fmi2GetRealStatus", "value is NULL"),
            })
        }
    }

    pub unsafe fn get_boolean_status<M: Model>(c: Component, kind: c_int, value: *mut c_int) -> c_int {
        // SAFETY: `c` per the FMI contract; `value` is NULL or one writable int.
        unsafe {
            with_instance::<M>(c, "fmi2GetBooleanStatus", |inst| match value.as_mut() {
                Some(value) => {
                    let mut b = *value != 0;
                    let status = inst.boolean_status(StatusKind::from_c(kind), &mut b);
                    if status == Status::Ok {
                        *value = b as c_int;
                    }
                    status
                }
                None => inst.reject("fmi2GetBooleanStatus", "value is NULL"),
            })
        }
    }

    /// What an `fmi2FMUstate` points to.
    #[repr(C)]
    struct StateBox<M: Model> {
        tag: u64,
        snapshot: Snapshot<M>,
        /// The list of the wrapper that allocated it (freed with that instance).
        owner: FmuStates,
    }

    fn state_tag<M: Model>() -> u64 {
        tag::<M>() ^ 0x5354_4154_455f_4d55
    }

    /// The snapshot behind an FMU-state handle of this model, if it is one.
    ///
    /// # Safety
    /// `s` must be NULL or a handle this FMU returned and did not free yet.
    unsafe fn state_box<'a, M: Model>(s: FmuState) -> Option<&'a mut StateBox<M>> {
        let b = s.cast::<StateBox<M>>();
        // SAFETY: per the contract, a non-NULL `s` points to a live StateBox<M>; the tag
        // is read before anything else.
        unsafe { (!b.is_null() && (*b).tag == state_tag::<M>()).then(|| &mut *b) }
    }

    /// Stores `snapshot` in `*out`: in the handle already there, or in a new one.
    ///
    /// # Safety
    /// `out` must be non-NULL and `*out` NULL or a live handle of this FMU.
    unsafe fn store<M: Model>(
        w: &mut Wrapper<M>,
        function: &str,
        out: *mut FmuState,
        snapshot: Snapshot<M>,
    ) -> Status {
        // SAFETY: `out` is non-NULL (checked by the callers) and writable per the FMI contract.
        unsafe {
            if (*out).is_null() {
                let owner = w.fmu_states.clone();
                let state = Box::into_raw(Box::new(StateBox { tag: state_tag::<M>(), snapshot, owner }));
                w.fmu_states.add(state as usize);
                *out = state.cast();
                return Status::Ok;
            }
            match state_box::<M>(*out) {
                Some(b) => {
                    b.snapshot = snapshot;
                    Status::Ok
                }
                None => w.instance.reject(function, "*FMUstate is neither NULL nor an FMU state of this FMU"),
            }
        }
    }

    pub unsafe fn get_fmu_state<M: Model>(c: Component, out: *mut FmuState) -> c_int {
        // SAFETY: `c` per the FMI contract; `out` is NULL or a writable handle slot.
        unsafe {
            with_wrapper::<M>(c, "fmi2GetFMUstate", |w| {
                if out.is_null() {
                    return w.instance.reject("fmi2GetFMUstate", "FMUstate is NULL");
                }
                let snapshot = w.instance.snapshot();
                store(w, "fmi2GetFMUstate", out, snapshot)
            })
        }
    }

    pub unsafe fn set_fmu_state<M: Model>(c: Component, s: FmuState) -> c_int {
        // SAFETY: `c` per the FMI contract; `s` a handle of this FMU or invalid (tag check).
        unsafe {
            with_instance::<M>(c, "fmi2SetFMUstate", |inst| match state_box::<M>(s) {
                Some(b) => inst.restore(&b.snapshot),
                None => inst.reject("fmi2SetFMUstate", "FMUstate is NULL or not an FMU state of this FMU"),
            })
        }
    }

    pub unsafe fn free_fmu_state<M: Model>(c: Component, s: *mut FmuState) -> c_int {
        // SAFETY: `c` per the FMI contract; `s` NULL or a slot holding NULL or a live handle.
        unsafe {
            with_instance::<M>(c, "fmi2FreeFMUstate", |inst| {
                if s.is_null() || (*s).is_null() {
                    return Status::Ok; // freeing nothing is a no-op
                }
                match state_box::<M>(*s) {
                    Some(b) => {
                        let state: *mut StateBox<M> = b;
                        (*state).tag = 0;
                        (*state).owner.remove(state as usize);
                        drop(Box::from_raw(state));
                        *s = std::ptr::null_mut();
                        Status::Ok
                    }
                    None => inst.reject("fmi2FreeFMUstate", "not an FMU state of this FMU"),
                }
            })
        }
    }

    pub unsafe fn serialized_fmu_state_size<M: Model>(c: Component, s: FmuState, size: *mut usize) -> c_int {
        // SAFETY: `c` per the FMI contract; `size` NULL or writable.
        unsafe {
            with_instance::<M>(c, "fmi2SerializedFMUstateSize", |inst| {
                match (state_box::<M>(s), size.is_null()) {
                    (Some(b), false) => {
                        *size = serialize(&b.snapshot).len();
                        Status::Ok
                    }
                    (None, _) => inst.reject(
                        "fmi2SerializedFMUstateSize",
                        "FMUstate is NULL or not an FMU state of this FMU",
                    ),
                    (_, true) => inst.reject("fmi2SerializedFMUstateSize", "size is NULL"),
                }
            })
        }
    }

    pub unsafe fn serialize_fmu_state<M: Model>(
        c: Component,
        s: FmuState,
        bytes: *mut c_char,
        size: usize,
    ) -> c_int {
        // SAFETY: `c` per the FMI contract; `bytes` NULL or `size` writable bytes.
        unsafe {
            with_instance::<M>(c, "fmi2SerializeFMUstate", |inst| {
                let Some(b) = state_box::<M>(s) else {
                    return inst
                        .reject("fmi2SerializeFMUstate", "FMUstate is NULL or not an FMU state of this FMU");
                };
                let encoded = serialize(&b.snapshot);
                if encoded.len() != size {
                    let reason = format!(
                        "buffer of {size} bytes given, the state needs {} (fmi2SerializedFMUstateSize)",
                        encoded.len()
                    );
                    return inst.reject("fmi2SerializeFMUstate", &reason);
                }
                match slice_mut(bytes.cast::<u8>(), size) {
                    Some(out) => {
                        out.copy_from_slice(&encoded);
                        Status::Ok
                    }
                    None => inst.reject("fmi2SerializeFMUstate", "serializedState is NULL"),
                }
            })
        }
    }

    pub unsafe fn deserialize_fmu_state<M: Model>(
        c: Component,
        bytes: *const c_char,
        size: usize,
        out: *mut FmuState,
    ) -> c_int {
        // SAFETY: `c` per the FMI contract; `bytes` NULL or `size` readable bytes; `out`
        // NULL or a slot holding NULL or a live handle.
        unsafe {
            with_wrapper::<M>(c, "fmi2DeSerializeFMUstate", |w| {
                let Some(input) = slice(bytes.cast::<u8>(), size) else {
                    return w.instance.reject("fmi2DeSerializeFMUstate", "serializedState is NULL");
                };
                if out.is_null() {
                    return w.instance.reject("fmi2DeSerializeFMUstate", "FMUstate is NULL");
                }
                match w.instance.deserialize(input) {
                    Ok(snapshot) => store(w, "fmi2DeSerializeFMUstate", out, snapshot),
                    Err(status) => status,
                }
            })
        }
    }
}

/// Generic bodies of the ten Model Exchange functions and the ME form of
/// fmi2GetDirectionalDerivative; see [`crate::export_fmi2`].
pub mod entry_me {
    #![allow(clippy::missing_safety_doc)] // each function's contract is the FMI 2.0 API's

    use super::*;
    use crate::fmi::abi::EventInfo as CEventInfo;
    use crate::fmi::instance::model_exchange::EventInfo;

    pub unsafe fn set_time<M: ModelExchange>(c: Component, t: f64) -> c_int {
        // SAFETY: `c` per the FMI contract.
        unsafe { with_instance::<M>(c, "fmi2SetTime", |i| i.set_time(t)) }
    }

    pub unsafe fn set_continuous_states<M: ModelExchange>(c: Component, x: *const f64, n: usize) -> c_int {
        // SAFETY: `c` per the FMI contract; `x` holds `n` values if non-NULL.
        unsafe {
            with_instance::<M>(c, "fmi2SetContinuousStates", |inst| match slice(x, n) {
                Some(x) => inst.set_continuous_states(x),
                None => inst.reject("fmi2SetContinuousStates", "x is NULL"),
            })
        }
    }

    /// fmi2GetContinuousStates, fmi2GetDerivatives, fmi2GetEventIndicators,
    /// fmi2GetNominalsOfContinuousStates: fill an array of `n` values.
    pub unsafe fn get_array<M: ModelExchange>(
        c: Component,
        function: &'static str,
        out: *mut f64,
        n: usize,
        body: fn(&mut Instance<M>, &mut [f64]) -> Status,
    ) -> c_int {
        // SAFETY: `c` per the FMI contract; `out` holds `n` writable values if non-NULL.
        unsafe {
            with_instance::<M>(c, function, |inst| match slice_mut(out, n) {
                Some(values) => body(inst, values),
                None => inst.reject(function, "the array is NULL"),
            })
        }
    }

    pub unsafe fn enter_event_mode<M: ModelExchange>(c: Component) -> c_int {
        // SAFETY: `c` per the FMI contract.
        unsafe { with_instance::<M>(c, "fmi2EnterEventMode", |i| i.enter_event_mode()) }
    }

    pub unsafe fn enter_continuous_time_mode<M: ModelExchange>(c: Component) -> c_int {
        // SAFETY: `c` per the FMI contract.
        unsafe { with_instance::<M>(c, "fmi2EnterContinuousTimeMode", |i| i.enter_continuous_time_mode()) }
    }

    pub unsafe fn new_discrete_states<M: ModelExchange>(c: Component, info: *mut CEventInfo) -> c_int {
        // SAFETY: `c` per the FMI contract; `info` NULL or one writable fmi2EventInfo.
        unsafe {
            with_instance::<M>(c, "fmi2NewDiscreteStates", |inst| match info.as_mut() {
                Some(out) => {
                    let mut e = EventInfo::default();
                    let status = inst.new_discrete_states(&mut e);
                    if status == Status::Ok {
                        *out = CEventInfo {
                            new_discrete_states_needed: e.new_discrete_states_needed as c_int,
                            terminate_simulation: e.terminate_simulation as c_int,
                            nominals_of_continuous_states_changed: e.nominals_of_continuous_states_changed
                                as c_int,
                            values_of_continuous_states_changed: e.values_of_continuous_states_changed
                                as c_int,
                            next_event_time_defined: e.next_event_time_defined as c_int,
                            next_event_time: e.next_event_time,
                        };
                    }
                    status
                }
                None => inst.reject("fmi2NewDiscreteStates", "fmi2EventInfo is NULL"),
            })
        }
    }

    pub unsafe fn completed_integrator_step<M: ModelExchange>(
        c: Component,
        _no_set_prior: c_int,
        enter: *mut c_int,
        terminate: *mut c_int,
    ) -> c_int {
        // SAFETY: `c` per the FMI contract; `enter`, `terminate` NULL or one writable int each.
        unsafe {
            with_instance::<M>(c, "fmi2CompletedIntegratorStep", |inst| {
                match (enter.as_mut(), terminate.as_mut()) {
                    (Some(enter), Some(terminate)) => {
                        let (mut e, mut t) = (false, false);
                        let status = inst.completed_integrator_step(&mut e, &mut t);
                        if status == Status::Ok {
                            *enter = e as c_int;
                            *terminate = t as c_int;
                        }
                        status
                    }
                    _ => inst.reject(
                        "fmi2CompletedIntegratorStep",
                        "enterEventMode or terminateSimulation is NULL",
                    ),
                }
            })
        }
    }

    #[allow(clippy::too_many_arguments)]
    pub unsafe fn get_directional_derivative<M: ModelExchange>(
        c: Component,
        unknowns: *const ValueReference,
        n_unknown: usize,
        knowns: *const ValueReference,
        n_known: usize,
        dv_known: *const f64,
        dv_unknown: *mut f64,
    ) -> c_int {
        // SAFETY: `c` per the FMI contract; the arrays hold n_unknown / n_known elements if non-NULL.
        unsafe {
            with_instance::<M>(c, "fmi2GetDirectionalDerivative", |inst| {
                match (
                    slice(unknowns, n_unknown),
                    slice(knowns, n_known),
                    slice(dv_known, n_known),
                    slice_mut(dv_unknown, n_unknown),
                ) {
                    (Some(u), Some(k), Some(dv), Some(out)) => {
                        inst.get_directional_derivative_me(u, k, dv, out)
                    }
                    _ => inst.reject(
                        "fmi2GetDirectionalDerivative",
                        "vUnknown_ref, vKnown_ref, dvKnown or dvUnknown is NULL",
                    ),
                }
            })
        }
    }
}

/// Exports the 34 FMI 2.0 Co-Simulation functions for one model type; with
/// `export_fmi2!(Model, model_exchange)` (the model implements
/// [`ModelExchange`](crate::fmi::model::ModelExchange)) all 44 functions of an FMU with both
/// interfaces: fmi2Instantiate's fmuType picks the state machine.
#[macro_export]
macro_rules! export_fmi2 {
    ($model:ty) => {
        $crate::__export_fmi2_common!($model);
        const _: () = {
            use std::ffi::c_int;
            use $crate::fmi::ffi::{CallbackFunctions, Component, Fmi2String, ValueReference, entry};
            type M = $model;

            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2Instantiate(
                name: Fmi2String,
                kind: c_int,
                guid: Fmi2String,
                res: Fmi2String,
                functions: *const CallbackFunctions,
                visible: c_int,
                logging_on: c_int,
            ) -> Component {
                unsafe { entry::instantiate::<M>(name, kind, guid, res, functions, visible, logging_on) }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2GetDirectionalDerivative(
                c: Component,
                _u: *const ValueReference,
                _nu: usize,
                _k: *const ValueReference,
                _nk: usize,
                _dk: *const f64,
                _du: *mut f64,
            ) -> c_int {
                unsafe {
                    entry::no_arguments::<M>(c, "fmi2GetDirectionalDerivative", |i| {
                        i.get_directional_derivative()
                    })
                }
            }
        };
    };
    ($model:ty, model_exchange) => {
        $crate::__export_fmi2_common!($model);
        const _: () = {
            use std::ffi::c_int;
            use $crate::fmi::abi::EventInfo;
            use $crate::fmi::ffi::{CallbackFunctions, Component, Fmi2String, ValueReference, entry_me};
            use $crate::fmi::instance::Instance;
            type M = $model;

            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2Instantiate(
                name: Fmi2String,
                kind: c_int,
                guid: Fmi2String,
                res: Fmi2String,
                functions: *const CallbackFunctions,
                visible: c_int,
                logging_on: c_int,
            ) -> Component {
                unsafe {
                    $crate::fmi::ffi::entry::instantiate_model_exchange::<M>(
                        name, kind, guid, res, functions, visible, logging_on,
                    )
                }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2GetDirectionalDerivative(
                c: Component,
                u: *const ValueReference,
                nu: usize,
                k: *const ValueReference,
                nk: usize,
                dk: *const f64,
                du: *mut f64,
            ) -> c_int {
                unsafe { entry_me::get_directional_derivative::<M>(c, u, nu, k, nk, dk, du) }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2SetTime(c: Component, t: f64) -> c_int {
                unsafe { entry_me::set_time::<M>(c, t) }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2SetContinuousStates(c: Component, x: *const f64, n: usize) -> c_int {
                unsafe { entry_me::set_continuous_states::<M>(c, x, n) }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2GetContinuousStates(c: Component, x: *mut f64, n: usize) -> c_int {
                unsafe {
                    entry_me::get_array::<M>(
                        c,
                        "fmi2GetContinuousStates",
                        x,
                        n,
                        Instance::get_continuous_states,
                    )
                }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2GetDerivatives(c: Component, dx: *mut f64, n: usize) -> c_int {
                unsafe { entry_me::get_array::<M>(c, "fmi2GetDerivatives", dx, n, Instance::get_derivatives) }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2GetEventIndicators(c: Component, z: *mut f64, n: usize) -> c_int {
                unsafe {
                    entry_me::get_array::<M>(
                        c,
                        "fmi2GetEventIndicators",
                        z,
                        n,
                        Instance::get_event_indicators,
                    )
                }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2GetNominalsOfContinuousStates(
                c: Component,
                x: *mut f64,
                n: usize,
            ) -> c_int {
                unsafe {
                    entry_me::get_array::<M>(
                        c,
                        "fmi2GetNominalsOfContinuousStates",
                        x,
                        n,
                        Instance::get_nominals,
                    )
                }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2EnterEventMode(c: Component) -> c_int {
                unsafe { entry_me::enter_event_mode::<M>(c) }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2NewDiscreteStates(c: Component, info: *mut EventInfo) -> c_int {
                unsafe { entry_me::new_discrete_states::<M>(c, info) }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2EnterContinuousTimeMode(c: Component) -> c_int {
                unsafe { entry_me::enter_continuous_time_mode::<M>(c) }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2CompletedIntegratorStep(
                c: Component,
                no_set_prior: c_int,
                enter: *mut c_int,
                terminate: *mut c_int,
            ) -> c_int {
                unsafe { entry_me::completed_integrator_step::<M>(c, no_set_prior, enter, terminate) }
            }
        };
    };
}

#[macro_export]
#[doc(hidden)]
macro_rules! __export_fmi2_common {
    ($model:ty) => {
        const _: () = {
            use std::ffi::{c_char, c_int};
            use $crate::fmi::ffi::{Component, Fmi2String, FmuState, ValueReference, entry};
            type M = $model;

            #[unsafe(no_mangle)]
            pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
                entry::get_types_platform()
            }
            #[unsafe(no_mangle)]
            pub extern "C" fn fmi2GetVersion() -> *const c_char {
                entry::get_version()
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2SetDebugLogging(
                c: Component,
                on: c_int,
                n: usize,
                cats: *const Fmi2String,
            ) -> c_int {
                unsafe { entry::set_debug_logging::<M>(c, on, n, cats) }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2FreeInstance(c: Component) {
                unsafe { entry::free_instance::<M>(c) }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2SetupExperiment(
                c: Component,
                tol_defined: c_int,
                tol: f64,
                start: f64,
                stop_defined: c_int,
                stop: f64,
            ) -> c_int {
                unsafe { entry::setup_experiment::<M>(c, tol_defined, tol, start, stop_defined, stop) }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2EnterInitializationMode(c: Component) -> c_int {
                unsafe { entry::enter_initialization_mode::<M>(c) }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2ExitInitializationMode(c: Component) -> c_int {
                unsafe { entry::exit_initialization_mode::<M>(c) }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2Terminate(c: Component) -> c_int {
                unsafe { entry::terminate::<M>(c) }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2Reset(c: Component) -> c_int {
                unsafe { entry::reset::<M>(c) }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2GetReal(
                c: Component,
                vr: *const ValueReference,
                n: usize,
                v: *mut f64,
            ) -> c_int {
                unsafe { entry::get_real::<M>(c, vr, n, v) }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2GetInteger(
                c: Component,
                vr: *const ValueReference,
                n: usize,
                v: *mut c_int,
            ) -> c_int {
                unsafe { entry::get_integer::<M>(c, vr, n, v) }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2GetBoolean(
                c: Component,
                vr: *const ValueReference,
                n: usize,
                v: *mut c_int,
            ) -> c_int {
                unsafe { entry::get_boolean::<M>(c, vr, n, v) }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2GetString(
                c: Component,
                vr: *const ValueReference,
                n: usize,
                v: *mut Fmi2String,
            ) -> c_int {
                unsafe { entry::no_variables::<M>(c, "fmi2GetString", "String", vr, n, v.cast()) }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2SetReal(
                c: Component,
                vr: *const ValueReference,
                n: usize,
                v: *const f64,
            ) -> c_int {
                unsafe { entry::set_real::<M>(c, vr, n, v) }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2SetInteger(
                c: Component,
                vr: *const ValueReference,
                n: usize,
                v: *const c_int,
            ) -> c_int {
                unsafe { entry::set_integer::<M>(c, vr, n, v) }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2SetBoolean(
                c: Component,
                vr: *const ValueReference,
                n: usize,
                v: *const c_int,
            ) -> c_int {
                unsafe { entry::set_boolean::<M>(c, vr, n, v) }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2SetString(
                c: Component,
                vr: *const ValueReference,
                n: usize,
                v: *const Fmi2String,
            ) -> c_int {
                unsafe { entry::no_variables::<M>(c, "fmi2SetString", "String", vr, n, v.cast()) }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2GetFMUstate(c: Component, s: *mut FmuState) -> c_int {
                unsafe { entry::get_fmu_state::<M>(c, s) }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2SetFMUstate(c: Component, s: FmuState) -> c_int {
                unsafe { entry::set_fmu_state::<M>(c, s) }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2FreeFMUstate(c: Component, s: *mut FmuState) -> c_int {
                unsafe { entry::free_fmu_state::<M>(c, s) }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2SerializedFMUstateSize(
                c: Component,
                s: FmuState,
                size: *mut usize,
            ) -> c_int {
                unsafe { entry::serialized_fmu_state_size::<M>(c, s, size) }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2SerializeFMUstate(
                c: Component,
                s: FmuState,
                bytes: *mut c_char,
                size: usize,
            ) -> c_int {
                unsafe { entry::serialize_fmu_state::<M>(c, s, bytes, size) }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
                c: Component,
                bytes: *const c_char,
                size: usize,
                s: *mut FmuState,
            ) -> c_int {
                unsafe { entry::deserialize_fmu_state::<M>(c, bytes, size, s) }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2SetRealInputDerivatives(
                c: Component,
                _vr: *const ValueReference,
                _n: usize,
                _order: *const c_int,
                _v: *const f64,
            ) -> c_int {
                unsafe {
                    entry::no_arguments::<M>(c, "fmi2SetRealInputDerivatives", |i| {
                        i.set_real_input_derivatives()
                    })
                }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2GetRealOutputDerivatives(
                c: Component,
                _vr: *const ValueReference,
                _n: usize,
                _order: *const c_int,
                _v: *mut f64,
            ) -> c_int {
                unsafe {
                    entry::no_arguments::<M>(c, "fmi2GetRealOutputDerivatives", |i| {
                        i.get_real_output_derivatives()
                    })
                }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2DoStep(c: Component, t: f64, h: f64, no_set_prior: c_int) -> c_int {
                unsafe { entry::do_step::<M>(c, t, h, no_set_prior) }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2CancelStep(c: Component) -> c_int {
                unsafe { entry::no_arguments::<M>(c, "fmi2CancelStep", |i| i.cancel_step()) }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2GetStatus(c: Component, kind: c_int, v: *mut c_int) -> c_int {
                unsafe {
                    entry::get_other_status::<M>(c, "fmi2GetStatus", kind, v.cast(), |i, k| i.status(k))
                }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2GetRealStatus(c: Component, kind: c_int, v: *mut f64) -> c_int {
                unsafe { entry::get_real_status::<M>(c, kind, v) }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2GetIntegerStatus(c: Component, kind: c_int, v: *mut c_int) -> c_int {
                unsafe {
                    entry::get_other_status::<M>(c, "fmi2GetIntegerStatus", kind, v.cast(), |i, k| {
                        i.integer_status(k)
                    })
                }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2GetBooleanStatus(c: Component, kind: c_int, v: *mut c_int) -> c_int {
                unsafe { entry::get_boolean_status::<M>(c, kind, v) }
            }
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn fmi2GetStringStatus(
                c: Component,
                kind: c_int,
                v: *mut Fmi2String,
            ) -> c_int {
                unsafe {
                    entry::get_other_status::<M>(c, "fmi2GetStringStatus", kind, v.cast(), |i, k| {
                        i.string_status(k)
                    })
                }
            }
        };
    };
}
