//! The C ABI of FMI 2.0 Co-Simulation (and Model Exchange): the logger callback, the FMU-state
//! handles, and the generic bodies of the 34 functions that [`export_fmi2!`](crate::export_fmi2)
//! exports for one model, or 44 with `export_fmi2!(Model, model_exchange)`. Each function is
//! named by its [`FmiFunction`]: the symbol, the log texts and the state checks come from it.
//!
//! Every body checks its pointers, runs inside `catch_unwind` (no panic crosses into C) and
//! hands plain Rust values to [`Instance`], which decides everything else (states, values,
//! log texts). This is the only module with `unsafe`; nothing in `fmi` imports it.

use std::ffi::{CStr, CString, c_char, c_int, c_void};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::{Arc, Mutex, MutexGuard};

use super::fmi3::function::Call;
use super::fmu_state::{Snapshot, serialize};
pub use super::function::FmiFunction;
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
pub(crate) struct Wrapper<M: Model> {
    pub(crate) tag: u64,
    pub(crate) instance: Instance<M>,
    /// FMU states handed out and not yet freed (freed with the instance).
    pub(crate) fmu_states: FmuStates,
}

pub(crate) fn tag<M: Model>() -> u64 {
    M::MODEL_IDENTIFIER
        .bytes()
        .fold(0x9e37_79b9_7f4a_7c15, |h, b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3))
}

/// Runs `body` on the instance behind `c`, containing panics.
///
/// # Safety
/// `c` must be NULL or a pointer returned by [`entry::instantiate`] for the same model and
/// not yet freed (the FMI calling contract).
pub(crate) unsafe fn with_instance<M: Model>(
    c: Component,
    function: impl Into<Call>,
    body: impl FnOnce(&mut Instance<M>) -> Status,
) -> c_int {
    // SAFETY: passed on, same contract.
    unsafe { with_wrapper::<M>(c, function, |w| body(&mut w.instance)) }
}

/// [`with_instance`] for the bodies that also need the FMU-state list.
///
/// # Safety
/// As for [`with_instance`].
pub(crate) unsafe fn with_wrapper<M: Model>(
    c: Component,
    function: impl Into<Call>,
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
pub(crate) unsafe fn slice<'a, T>(ptr: *const T, n: usize) -> Option<&'a [T]> {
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
pub(crate) unsafe fn slice_mut<'a, T>(ptr: *mut T, n: usize) -> Option<&'a mut [T]> {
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
pub(crate) unsafe fn string<'a>(s: *const c_char) -> Option<&'a str> {
    if s.is_null() {
        return None;
    }
    // SAFETY: non-NULL and NUL-terminated by the caller's contract.
    unsafe { CStr::from_ptr(s) }.to_str().ok()
}

pub mod entry {
    //! Generic bodies of the exported functions; see [`crate::export_fmi2`]. Each takes the
    //! [`FmiFunction`] it runs for, which names it in the log.
    #![allow(clippy::missing_safety_doc)] // each function's contract is the FMI 2.0 API's

    use super::*;
    use FmiFunction as F;

    /// fmi2Instantiate of a Co-Simulation-only model.
    pub unsafe fn instantiate<M: Model>(
        instance_name: Fmi2String,
        fmu_type: c_int,
        fmu_guid: Fmi2String,
        resource_location: Fmi2String,
        functions: *const CallbackFunctions,
        _visible: c_int,
        logging_on: c_int,
    ) -> Component {
        let arguments =
            InstantiateArguments { instance_name, fmu_type, fmu_guid, resource_location, functions };
        // SAFETY: passed on, same contract.
        unsafe { instantiate_with::<M>(&arguments, logging_on, None) }
    }

    /// fmi2Instantiate of a model with both interfaces: fmuType picks the state machine.
    pub unsafe fn instantiate_model_exchange<M: ModelExchange>(
        instance_name: Fmi2String,
        fmu_type: c_int,
        fmu_guid: Fmi2String,
        resource_location: Fmi2String,
        functions: *const CallbackFunctions,
        _visible: c_int,
        logging_on: c_int,
    ) -> Component {
        let arguments =
            InstantiateArguments { instance_name, fmu_type, fmu_guid, resource_location, functions };
        // SAFETY: passed on, same contract.
        unsafe { instantiate_with::<M>(&arguments, logging_on, Some(Instance::<M>::new_model_exchange)) }
    }

    /// The pointers of fmi2Instantiate that are checked before an instance exists.
    struct InstantiateArguments {
        instance_name: Fmi2String,
        fmu_type: c_int,
        fmu_guid: Fmi2String,
        resource_location: Fmi2String,
        functions: *const CallbackFunctions,
    }

    /// # Safety
    /// Every pointer of `arguments` is NULL or valid for the call (the FMI contract).
    unsafe fn instantiate_with<M: Model>(
        arguments: &InstantiateArguments,
        logging_on: c_int,
        model_exchange: Option<fn(Log, bool) -> Instance<M>>,
    ) -> Component {
        let made = catch_unwind(AssertUnwindSafe(|| {
            // SAFETY: NULL or the importer's callback struct, valid during this call; the
            // members are copied out by value.
            let functions = unsafe { arguments.functions.as_ref() }?;
            // The standard requires a logger; without one we cannot explain a refusal.
            functions.logger?;
            // SAFETY: NULL or a NUL-terminated string valid during this call (copied).
            let name = unsafe { string(arguments.instance_name) }.unwrap_or("");
            let logger = CLogger {
                callback: functions.logger,
                environment: functions.component_environment,
                instance_name: CString::new(name).unwrap_or_default(),
            };
            let fail = |reason: String| {
                let text = format!("{}: {reason}", F::Instantiate.name());
                logger.log(Status::Error, "logStatusError", &text);
                None
            };
            // SAFETY: passed on, same contract.
            let me = match unsafe { check_instantiation::<M>(arguments, name, model_exchange.is_some()) } {
                Ok(me) => me,
                Err(reason) => return fail(reason),
            };
            // Our models need no resources; a location we cannot read is only worth a note.
            // SAFETY: NULL or a NUL-terminated string valid during this call.
            if let Some(Err(why)) = unsafe { string(arguments.resource_location) }.map(resource_path) {
                let text = format!("{}: fmuResourceLocation ignored: {why}", F::Instantiate.name());
                logger.log(Status::Warning, "logStatusWarning", &text);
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

    /// The instance name, the fmuType and the GUID: `Ok(true)` for a Model Exchange instance,
    /// `Ok(false)` for Co-Simulation, or why not.
    ///
    /// # Safety
    /// As for [`instantiate_with`].
    unsafe fn check_instantiation<M: Model>(
        arguments: &InstantiateArguments,
        name: &str,
        has_model_exchange: bool,
    ) -> Result<bool, String> {
        if name.trim().is_empty() {
            return Err("instanceName is NULL or empty".into());
        }
        let fmu_type = arguments.fmu_type;
        let me = fmu_type == Fmi2Type::ModelExchange as c_int && has_model_exchange;
        if fmu_type != Fmi2Type::CoSimulation as c_int && !me {
            let kind = if fmu_type == Fmi2Type::ModelExchange as c_int {
                Fmi2Type::ModelExchange.name()
            } else {
                "an unknown fmuType"
            };
            return Err(format!(
                "{kind} ({fmu_type}) requested, but this FMU supports only fmi2CoSimulation"
            ));
        }
        let expected = guid::<M>();
        // SAFETY: NULL or a NUL-terminated string valid during this call.
        match unsafe { string(arguments.fmu_guid) } {
            Some(g) if g == expected => Ok(me),
            Some(g) => Err(format!(
                "wrong GUID \"{g}\", expected \"{expected}\" (modelDescription.xml and binary do not match)"
            )),
            None => Err("fmuGUID is NULL".into()),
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

    /// A function of the component alone (the other C arguments, if any, are unused).
    pub unsafe fn call<M: Model>(c: Component, f: F, body: fn(&mut Instance<M>) -> Status) -> c_int {
        // SAFETY: `c` per the FMI contract.
        unsafe { with_instance::<M>(c, f, body) }
    }

    /// fmi2Get{Real,Integer,Boolean,String}: `n` value references in, `n` values out.
    pub unsafe fn get_values<M: Model, T>(
        c: Component,
        f: F,
        vr: *const ValueReference,
        n: usize,
        value: *mut T,
        body: fn(&mut Instance<M>, &[u32], &mut [T]) -> Status,
    ) -> c_int {
        // SAFETY: `c` per the FMI contract; `vr` and `value` hold `n` elements if non-NULL.
        unsafe {
            with_instance::<M>(c, f, |inst| match (slice(vr, n), slice_mut(value, n)) {
                (Some(vrs), Some(values)) => body(inst, vrs, values),
                _ => inst.reject(f, "vr or value is NULL"),
            })
        }
    }

    /// fmi2Set{Real,Integer,Boolean,String}: `n` value references and `n` values in.
    pub unsafe fn set_values<M: Model, T>(
        c: Component,
        f: F,
        vr: *const ValueReference,
        n: usize,
        value: *const T,
        body: fn(&mut Instance<M>, &[u32], &[T]) -> Status,
    ) -> c_int {
        // SAFETY: `c` per the FMI contract; `vr` and `value` hold `n` elements if non-NULL.
        unsafe {
            with_instance::<M>(c, f, |inst| match (slice(vr, n), slice(value, n)) {
                (Some(vrs), Some(values)) => body(inst, vrs, values),
                _ => inst.reject(f, "vr or value is NULL"),
            })
        }
    }

    /// fmi2Get*Status: one value out for a status kind.
    pub unsafe fn get_status<M: Model, T>(
        c: Component,
        f: F,
        kind: c_int,
        value: *mut T,
        body: fn(&mut Instance<M>, Option<StatusKind>, &mut T) -> Status,
    ) -> c_int {
        // SAFETY: `c` per the FMI contract; `value` is NULL or one writable `T`.
        unsafe {
            with_instance::<M>(c, f, |inst| match value.as_mut() {
                Some(value) => body(inst, StatusKind::from_c(kind), value),
                None => inst.reject(f, "value is NULL"),
            })
        }
    }

    /// fmi2GetBooleanStatus through a C int: written only on fmi2OK.
    pub fn boolean_status<M: Model>(
        inst: &mut Instance<M>,
        kind: Option<StatusKind>,
        value: &mut c_int,
    ) -> Status {
        let mut b = *value != 0;
        let status = inst.boolean_status(kind, &mut b);
        if status == Status::Ok {
            *value = b as c_int;
        }
        status
    }

    pub unsafe fn set_debug_logging<M: Model>(
        c: Component,
        f: F,
        on: c_int,
        n: usize,
        categories: *const Fmi2String,
    ) -> c_int {
        // SAFETY: `c` per the FMI contract; `categories` holds `n` C strings if non-NULL.
        unsafe {
            with_instance::<M>(c, f, |inst| {
                let Some(list) = slice(categories, n) else {
                    return inst.reject(f, "categories is NULL");
                };
                let mut names = Vec::with_capacity(n);
                for &p in list {
                    match string(p) {
                        Some(s) => names.push(s),
                        None => return inst.reject(f, "a category name is NULL"),
                    }
                }
                inst.set_debug_logging(on != 0, &names)
            })
        }
    }

    pub unsafe fn setup_experiment<M: Model>(
        c: Component,
        f: F,
        _tol_defined: c_int,
        _tol: f64,
        start: f64,
        stop_defined: c_int,
        stop: f64,
    ) -> c_int {
        // SAFETY: `c` per the FMI contract.
        unsafe {
            with_instance::<M>(c, f, |i| i.setup_experiment(start, (stop_defined != 0).then_some(stop)))
        }
    }

    pub unsafe fn do_step<M: Model>(c: Component, f: F, t: f64, h: f64, _no_set_prior: c_int) -> c_int {
        // SAFETY: `c` per the FMI contract.
        unsafe { with_instance::<M>(c, f, |i| i.do_step(t, h)) }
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
        function: F,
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

    pub unsafe fn get_fmu_state<M: Model>(c: Component, f: F, out: *mut FmuState) -> c_int {
        // SAFETY: `c` per the FMI contract; `out` is NULL or a writable handle slot.
        unsafe {
            with_wrapper::<M>(c, f, |w| {
                if out.is_null() {
                    return w.instance.reject(f, "FMUstate is NULL");
                }
                let snapshot = w.instance.snapshot();
                store(w, f, out, snapshot)
            })
        }
    }

    pub unsafe fn set_fmu_state<M: Model>(c: Component, f: F, s: FmuState) -> c_int {
        // SAFETY: `c` per the FMI contract; `s` a handle of this FMU or invalid (tag check).
        unsafe {
            with_instance::<M>(c, f, |inst| match state_box::<M>(s) {
                Some(b) => inst.restore(&b.snapshot),
                None => inst.reject(f, "FMUstate is NULL or not an FMU state of this FMU"),
            })
        }
    }

    pub unsafe fn free_fmu_state<M: Model>(c: Component, f: F, s: *mut FmuState) -> c_int {
        // SAFETY: `c` per the FMI contract; `s` NULL or a slot holding NULL or a live handle.
        unsafe {
            with_instance::<M>(c, f, |inst| {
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
                    None => inst.reject(f, "not an FMU state of this FMU"),
                }
            })
        }
    }

    pub unsafe fn serialized_fmu_state_size<M: Model>(
        c: Component,
        f: F,
        s: FmuState,
        size: *mut usize,
    ) -> c_int {
        // SAFETY: `c` per the FMI contract; `size` NULL or writable.
        unsafe {
            with_instance::<M>(c, f, |inst| match (state_box::<M>(s), size.is_null()) {
                (Some(b), false) => {
                    *size = serialize(&b.snapshot).len();
                    Status::Ok
                }
                (None, _) => inst.reject(f, "FMUstate is NULL or not an FMU state of this FMU"),
                (_, true) => inst.reject(f, "size is NULL"),
            })
        }
    }

    pub unsafe fn serialize_fmu_state<M: Model>(
        c: Component,
        f: F,
        s: FmuState,
        bytes: *mut c_char,
        size: usize,
    ) -> c_int {
        // SAFETY: `c` per the FMI contract; `bytes` NULL or `size` writable bytes.
        unsafe {
            with_instance::<M>(c, f, |inst| {
                let Some(b) = state_box::<M>(s) else {
                    return inst.reject(f, "FMUstate is NULL or not an FMU state of this FMU");
                };
                let encoded = serialize(&b.snapshot);
                if encoded.len() != size {
                    let reason = format!(
                        "buffer of {size} bytes given, the state needs {} ({})",
                        encoded.len(),
                        F::SerializedFMUstateSize.name()
                    );
                    return inst.reject(f, &reason);
                }
                match slice_mut(bytes.cast::<u8>(), size) {
                    Some(out) => {
                        out.copy_from_slice(&encoded);
                        Status::Ok
                    }
                    None => inst.reject(f, "serializedState is NULL"),
                }
            })
        }
    }

    pub unsafe fn deserialize_fmu_state<M: Model>(
        c: Component,
        f: F,
        bytes: *const c_char,
        size: usize,
        out: *mut FmuState,
    ) -> c_int {
        // SAFETY: `c` per the FMI contract; `bytes` NULL or `size` readable bytes; `out`
        // NULL or a slot holding NULL or a live handle.
        unsafe {
            with_wrapper::<M>(c, f, |w| {
                let Some(input) = slice(bytes.cast::<u8>(), size) else {
                    return w.instance.reject(f, "serializedState is NULL");
                };
                if out.is_null() {
                    return w.instance.reject(f, "FMUstate is NULL");
                }
                match w.instance.deserialize(input) {
                    Ok(snapshot) => store(w, f, out, snapshot),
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
    use FmiFunction as F;

    pub unsafe fn set_time<M: ModelExchange>(c: Component, f: F, t: f64) -> c_int {
        // SAFETY: `c` per the FMI contract.
        unsafe { with_instance::<M>(c, f, |i| i.set_time(t)) }
    }

    pub unsafe fn set_continuous_states<M: ModelExchange>(
        c: Component,
        f: F,
        x: *const f64,
        n: usize,
    ) -> c_int {
        // SAFETY: `c` per the FMI contract; `x` holds `n` values if non-NULL.
        unsafe {
            with_instance::<M>(c, f, |inst| match slice(x, n) {
                Some(x) => inst.set_continuous_states(x),
                None => inst.reject(f, "x is NULL"),
            })
        }
    }

    /// fmi2GetContinuousStates, fmi2GetDerivatives, fmi2GetEventIndicators,
    /// fmi2GetNominalsOfContinuousStates: fill an array of `n` values.
    pub unsafe fn get_array<M: ModelExchange>(
        c: Component,
        f: F,
        out: *mut f64,
        n: usize,
        body: fn(&mut Instance<M>, &mut [f64]) -> Status,
    ) -> c_int {
        // SAFETY: `c` per the FMI contract; `out` holds `n` writable values if non-NULL.
        unsafe {
            with_instance::<M>(c, f, |inst| match slice_mut(out, n) {
                Some(values) => body(inst, values),
                None => inst.reject(f, "the array is NULL"),
            })
        }
    }

    pub unsafe fn new_discrete_states<M: ModelExchange>(c: Component, f: F, info: *mut CEventInfo) -> c_int {
        // SAFETY: `c` per the FMI contract; `info` NULL or one writable fmi2EventInfo.
        unsafe {
            with_instance::<M>(c, f, |inst| match info.as_mut() {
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
                None => inst.reject(f, "fmi2EventInfo is NULL"),
            })
        }
    }

    pub unsafe fn completed_integrator_step<M: ModelExchange>(
        c: Component,
        f: F,
        _no_set_prior: c_int,
        enter: *mut c_int,
        terminate: *mut c_int,
    ) -> c_int {
        // SAFETY: `c` per the FMI contract; `enter`, `terminate` NULL or one writable int each.
        unsafe {
            with_instance::<M>(c, f, |inst| match (enter.as_mut(), terminate.as_mut()) {
                (Some(enter), Some(terminate)) => {
                    let (mut e, mut t) = (false, false);
                    let status = inst.completed_integrator_step(&mut e, &mut t);
                    if status == Status::Ok {
                        *enter = e as c_int;
                        *terminate = t as c_int;
                    }
                    status
                }
                _ => inst.reject(f, "enterEventMode or terminateSimulation is NULL"),
            })
        }
    }

    #[allow(clippy::too_many_arguments)]
    pub unsafe fn get_directional_derivative<M: ModelExchange>(
        c: Component,
        f: F,
        unknowns: *const ValueReference,
        n_unknown: usize,
        knowns: *const ValueReference,
        n_known: usize,
        dv_known: *const f64,
        dv_unknown: *mut f64,
    ) -> c_int {
        // SAFETY: `c` per the FMI contract; the arrays hold n_unknown / n_known elements if non-NULL.
        unsafe {
            with_instance::<M>(c, f, |inst| {
                match (
                    slice(unknowns, n_unknown),
                    slice(knowns, n_known),
                    slice(dv_known, n_known),
                    slice_mut(dv_unknown, n_unknown),
                ) {
                    (Some(u), Some(k), Some(dv), Some(out)) => {
                        inst.get_directional_derivative_me(u, k, dv, out)
                    }
                    _ => inst.reject(f, "vUnknown_ref, vKnown_ref, dvKnown or dvUnknown is NULL"),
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
        $crate::__export_fmi2_common!($model, instantiate);
        const _: () = {
            use std::ffi::c_int;
            use $crate::fmi::ffi::ValueReference;
            use $crate::fmi::instance::Instance;
            $crate::__fmi2_method! { $model;
                GetDirectionalDerivative(
                    _u: *const ValueReference,
                    _nu: usize,
                    _k: *const ValueReference,
                    _nk: usize,
                    _dk: *const f64,
                    _du: *mut f64
                ) => Instance::get_directional_derivative;
            }
        };
    };
    ($model:ty, model_exchange) => {
        $crate::__export_fmi2_common!($model, instantiate_model_exchange);
        const _: () = {
            use std::ffi::c_int;
            use $crate::fmi::abi::EventInfo;
            use $crate::fmi::ffi::{ValueReference, entry_me};
            use $crate::fmi::instance::Instance;
            $crate::__fmi2_method! { $model;
                EnterEventMode() => Instance::enter_event_mode;
                EnterContinuousTimeMode() => Instance::enter_continuous_time_mode;
            }
            $crate::__fmi2_arrays! { $model;
                GetContinuousStates => Instance::get_continuous_states;
                GetDerivatives => Instance::get_derivatives;
                GetEventIndicators => Instance::get_event_indicators;
                GetNominalsOfContinuousStates => Instance::get_nominals;
            }
            $crate::__fmi2_forward! { $model;
                GetDirectionalDerivative(
                    u: *const ValueReference,
                    nu: usize,
                    k: *const ValueReference,
                    nk: usize,
                    dk: *const f64,
                    du: *mut f64
                ) => entry_me::get_directional_derivative;
                SetTime(t: f64) => entry_me::set_time;
                SetContinuousStates(x: *const f64, n: usize) => entry_me::set_continuous_states;
                NewDiscreteStates(info: *mut EventInfo) => entry_me::new_discrete_states;
                CompletedIntegratorStep(no_set_prior: c_int, enter: *mut c_int, terminate: *mut c_int)
                    => entry_me::completed_integrator_step;
            }
        };
    };
}

/// The functions common to both forms of [`export_fmi2!`](crate::export_fmi2); `$instantiate`
/// is the body of fmi2Instantiate in [`entry`].
#[macro_export]
#[doc(hidden)]
macro_rules! __export_fmi2_common {
    ($model:ty, $instantiate:ident) => {
        const _: () = {
            use std::ffi::{c_char, c_int};
            use $crate::fmi::ffi::{CallbackFunctions, Component, Fmi2String, FmuState, ValueReference, entry};
            use $crate::fmi::instance::Instance;

            #[unsafe(export_name = "fmi2GetTypesPlatform")]
            pub extern "C" fn get_types_platform() -> *const c_char {
                c"default".as_ptr()
            }
            #[unsafe(export_name = "fmi2GetVersion")]
            pub extern "C" fn get_version() -> *const c_char {
                c"2.0".as_ptr()
            }
            #[unsafe(export_name = "fmi2Instantiate")]
            pub unsafe extern "C" fn instantiate(
                name: Fmi2String,
                kind: c_int,
                guid: Fmi2String,
                res: Fmi2String,
                functions: *const CallbackFunctions,
                visible: c_int,
                logging_on: c_int,
            ) -> Component {
                // SAFETY: the importer's arguments, passed on under the same contract.
                unsafe { entry::$instantiate::<$model>(name, kind, guid, res, functions, visible, logging_on) }
            }
            #[unsafe(export_name = "fmi2FreeInstance")]
            pub unsafe extern "C" fn free_instance(c: Component) {
                // SAFETY: as above.
                unsafe { entry::free_instance::<$model>(c) }
            }
            $crate::__fmi2_method! { $model;
                EnterInitializationMode() => Instance::enter_initialization_mode;
                ExitInitializationMode() => Instance::exit_initialization_mode;
                Terminate() => Instance::terminate;
                Reset() => Instance::reset;
                CancelStep() => Instance::cancel_step;
                SetRealInputDerivatives(_vr: *const ValueReference, _n: usize, _order: *const c_int, _v: *const f64)
                    => Instance::set_real_input_derivatives;
                GetRealOutputDerivatives(_vr: *const ValueReference, _n: usize, _order: *const c_int, _v: *mut f64)
                    => Instance::get_real_output_derivatives;
            }
            $crate::__fmi2_values! { $model; get_values, mut;
                GetReal: f64 => Instance::get_real;
                GetInteger: c_int => Instance::get_integer;
                GetBoolean: c_int => Instance::get_boolean;
                GetString: Fmi2String => |i, vrs, _| i.get_string(vrs);
            }
            $crate::__fmi2_values! { $model; set_values, const;
                SetReal: f64 => Instance::set_real;
                SetInteger: c_int => Instance::set_integer;
                SetBoolean: c_int => Instance::set_boolean;
                SetString: Fmi2String => |i, vrs, _| i.set_string(vrs);
            }
            $crate::__fmi2_status! { $model;
                GetStatus: c_int => |i, kind, _| i.status(kind);
                GetRealStatus: f64 => Instance::real_status;
                GetIntegerStatus: c_int => |i, kind, _| i.integer_status(kind);
                GetBooleanStatus: c_int => entry::boolean_status;
                GetStringStatus: Fmi2String => |i, kind, _| i.string_status(kind);
            }
            $crate::__fmi2_forward! { $model;
                SetDebugLogging(on: c_int, n: usize, categories: *const Fmi2String) => entry::set_debug_logging;
                SetupExperiment(tol_defined: c_int, tol: f64, start: f64, stop_defined: c_int, stop: f64)
                    => entry::setup_experiment;
                DoStep(t: f64, h: f64, no_set_prior: c_int) => entry::do_step;
                GetFMUstate(s: *mut FmuState) => entry::get_fmu_state;
                SetFMUstate(s: FmuState) => entry::set_fmu_state;
                FreeFMUstate(s: *mut FmuState) => entry::free_fmu_state;
                SerializedFMUstateSize(s: FmuState, size: *mut usize) => entry::serialized_fmu_state_size;
                SerializeFMUstate(s: FmuState, bytes: *mut c_char, size: usize) => entry::serialize_fmu_state;
                DeSerializeFMUstate(bytes: *const c_char, size: usize, s: *mut FmuState)
                    => entry::deserialize_fmu_state;
            }
        };
    };
}

/// Entry points that run one method of the instance: `Function(ignored C arguments) => method;`.
#[macro_export]
#[doc(hidden)]
macro_rules! __fmi2_method {
    ($model:ty; $($function:ident($($arg:ident: $type:ty),*) => $method:expr;)*) => {
        $(
            #[allow(non_snake_case)]
            #[unsafe(export_name = concat!("fmi2", stringify!($function)))]
            pub unsafe extern "C" fn $function(
                c: $crate::fmi::ffi::Component
                $(, $arg: $type)*
            ) -> std::ffi::c_int {
                // SAFETY: `c` per the FMI contract; the other arguments are not read.
                unsafe {
                    $crate::fmi::ffi::entry::call::<$model>(c, $crate::fmi::ffi::FmiFunction::$function, $method)
                }
            }
        )*
    };
}

/// fmi2Get/fmi2Set of value arrays: `entry body, mut|const; Function: C element type => method;`.
#[macro_export]
#[doc(hidden)]
macro_rules! __fmi2_values {
    ($model:ty; $entry:ident, $pointer:tt; $($function:ident: $type:ty => $method:expr;)*) => {
        $(
            #[allow(non_snake_case)]
            #[unsafe(export_name = concat!("fmi2", stringify!($function)))]
            pub unsafe extern "C" fn $function(
                c: $crate::fmi::ffi::Component,
                vr: *const $crate::fmi::ffi::ValueReference,
                n: usize,
                value: *$pointer $type,
            ) -> std::ffi::c_int {
                let f = $crate::fmi::ffi::FmiFunction::$function;
                // SAFETY: the importer's arguments, passed on under the same contract.
                unsafe { $crate::fmi::ffi::entry::$entry::<$model, $type>(c, f, vr, n, value, $method) }
            }
        )*
    };
}

/// fmi2Get*Status: `Function: C value type => body;`.
#[macro_export]
#[doc(hidden)]
macro_rules! __fmi2_status {
    ($model:ty; $($function:ident: $type:ty => $body:expr;)*) => {
        $(
            #[allow(non_snake_case)]
            #[unsafe(export_name = concat!("fmi2", stringify!($function)))]
            pub unsafe extern "C" fn $function(
                c: $crate::fmi::ffi::Component,
                kind: std::ffi::c_int,
                value: *mut $type,
            ) -> std::ffi::c_int {
                let f = $crate::fmi::ffi::FmiFunction::$function;
                // SAFETY: the importer's arguments, passed on under the same contract.
                unsafe { $crate::fmi::ffi::entry::get_status::<$model, $type>(c, f, kind, value, $body) }
            }
        )*
    };
}

/// Model Exchange functions that fill an array of `n` doubles: `Function => method;`.
#[macro_export]
#[doc(hidden)]
macro_rules! __fmi2_arrays {
    ($model:ty; $($function:ident => $method:expr;)*) => {
        $(
            #[allow(non_snake_case)]
            #[unsafe(export_name = concat!("fmi2", stringify!($function)))]
            pub unsafe extern "C" fn $function(c: $crate::fmi::ffi::Component, x: *mut f64, n: usize) -> std::ffi::c_int {
                let f = $crate::fmi::ffi::FmiFunction::$function;
                // SAFETY: the importer's arguments, passed on under the same contract.
                unsafe { $crate::fmi::ffi::entry_me::get_array::<$model>(c, f, x, n, $method) }
            }
        )*
    };
}

/// Entry points with a body of their own in [`entry`] or [`entry_me`]:
/// `Function(C arguments after the component) => body;`.
#[macro_export]
#[doc(hidden)]
macro_rules! __fmi2_forward {
    ($model:ty; $($function:ident($($arg:ident: $type:ty),*) => $($body:ident)::+;)*) => {
        $(
            #[allow(non_snake_case)]
            #[unsafe(export_name = concat!("fmi2", stringify!($function)))]
            pub unsafe extern "C" fn $function(
                c: $crate::fmi::ffi::Component
                $(, $arg: $type)*
            ) -> std::ffi::c_int {
                let f = $crate::fmi::ffi::FmiFunction::$function;
                // SAFETY: the importer's arguments, passed on under the same contract.
                unsafe { $($body)::+::<$model>(c, f $(, $arg)*) }
            }
        )*
    };
}
