//! A small FMI 2.0 Co-Simulation importer: the way any importer loads an FMU.
//!
//! [`Fmu::load`] unzips a `.fmu` into a fresh temporary folder, reads `guid`,
//! `modelIdentifier` and the variables (name → value reference) from `modelDescription.xml`
//! (quick-xml), loads the binary of the platform it was compiled for ([`PLATFORM`]:
//! `binaries/linux64/<modelIdentifier>.so`, `binaries/win64/<modelIdentifier>.dll` or
//! `binaries/aarch64-linux/<modelIdentifier>.so`) with the `libloading` crate (`dlopen`,
//! `LoadLibraryExW`) and resolves the FMI 2.0 functions into a typed table.
//! [`Fmu::instantiate`] gives an [`Instance`] with safe wrappers for the calls a
//! co-simulation master makes; its logger callback collects the FMU's messages
//! ([`Instance::messages`]). Dropping an `Instance` frees it
//! (`fmi2FreeInstance`); dropping the `Fmu` unloads the library and removes the folder.
//! The borrow of the `Fmu` by its instances makes "free every instance before unloading" a
//! compile-time rule.
//!
//! Nothing in the per-step wrappers ([`Instance::set_real`], [`Instance::get_real`],
//! [`Instance::do_step`]) allocates; an error is built (with the messages) only on failure.
//!
//! # The logger callback
//!
//! `fmi2CallbackLogger` is a C *variadic* function (`printf`-style), and defining one in
//! Rust is unstable (`c_variadic`). So the callback is a few lines of C (`src/logger.c`,
//! compiled by the `cc` crate in `build.rs`): it formats the message with `vsnprintf` of
//! the C library, exactly as C would for any format and arguments, and hands the text to
//! [`robot_arm_host_log_sink`], a plain `extern "C"` Rust function. Calling a variadic
//! *foreign* function from Rust (as the tests do) is stable.
//!
//! The C types are those of [`robot_arm_fmu::fmi::abi`], the one definition shared with the
//! export layer; the statuses are [`robot_arm_fmu::fmi::Status`]. All `unsafe` of the host
//! crate is in this module and [`fmi3`] (the FMI 3.0 importer, which shares the loader, the
//! log records and [`Error`]), each block with its `SAFETY:` argument.

use std::collections::{HashMap, VecDeque};
use std::ffi::{CStr, CString, c_char, c_int, c_void};
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

use quick_xml::Reader;
use quick_xml::escape::unescape;
use quick_xml::events::Event;
use robot_arm_fmu::fmi::Status;
use robot_arm_fmu::fmi::abi::{CallbackFunctions, Component, FMI2_CO_SIMULATION, LoggerFn, ValueReference};

pub mod fmi3;

/// `fmi2Status` as returned by the FMU: any int; 0..=5 are the [`Status`] values.
pub type RawStatus = c_int;

/// The [`Status`] of a returned int, if it is one of the defined values.
pub fn status_of(raw: RawStatus) -> Option<Status> {
    use Status::*;
    [Ok, Warning, Discard, Error, Fatal, Pending].into_iter().find(|s| *s as RawStatus == raw)
}

/// The label of an `fmi2Status`: OK, WARNING, ... (the number if it is none of them).
pub fn status_label(status: RawStatus) -> String {
    match status_of(status) {
        Some(s) => format!("{s:?}").to_uppercase(),
        None => status.to_string(),
    }
}

/// Anything that went wrong: loading, XML, or an FMI call that returned more than
/// `fmi2Warning` (like fmpy, a warning counts as success).
#[derive(Debug, Clone)]
pub struct Error {
    /// modelIdentifier (or the file, before it is known).
    pub model: String,
    /// The FMI function, or "load" for loading problems (any name not starting with
    /// "fmi2" or "fmi3" is a problem of the importer's caller, described by `detail`).
    pub function: &'static str,
    /// The status it returned (`Status::Error` for loading problems).
    pub status: RawStatus,
    /// A description (loading problems) or empty.
    pub detail: String,
    /// The FMU's logged messages up to the failure.
    pub messages: Vec<String>,
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // not an FMI call ("load", the runner's "set"): the description says it all
        let fmi_call = self.function.starts_with("fmi2") || self.function.starts_with("fmi3");
        if !fmi_call {
            write!(f, "{}: {}", self.model, self.detail)?;
        } else {
            write!(f, "{}: {} returned {}", self.model, self.function, status_label(self.status))?;
            if !self.detail.is_empty() {
                write!(f, " ({})", self.detail)?;
            }
        }
        if self.messages.is_empty() {
            if fmi_call {
                write!(f, "; the FMU logged nothing")?;
            }
        } else {
            write!(f, "; FMU log:")?;
            for m in &self.messages {
                write!(f, "\n  {m}")?;
            }
        }
        Ok(())
    }
}

impl std::error::Error for Error {}

fn load_error(model: impl Into<String>, detail: impl Into<String>) -> Error {
    Error {
        model: model.into(),
        function: "load",
        status: Status::Error as RawStatus,
        detail: detail.into(),
        messages: Vec::new(),
    }
}

// ---- modelDescription.xml ----------------------------------------------------------------

/// Base type of a scalar variable.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VarType {
    Real,
    Integer,
    Boolean,
    String,
    Enumeration,
}

/// One `ScalarVariable` of the model description.
#[derive(Clone, Debug)]
pub struct ScalarVariable {
    pub name: String,
    pub value_reference: u32,
    pub var_type: VarType,
    /// causality attribute ("local" when absent).
    pub causality: String,
    /// variability attribute ("continuous" when absent).
    pub variability: String,
    /// start attribute as written, if any.
    pub start: Option<String>,
}

/// What the importer needs from `modelDescription.xml`.
#[derive(Clone, Debug)]
pub struct ModelDescription {
    pub fmi_version: String,
    pub model_name: String,
    pub guid: String,
    pub model_identifier: String,
    pub can_handle_variable_step: bool,
    /// DefaultExperiment (startTime, stopTime, stepSize), when given.
    pub default_start: Option<f64>,
    pub default_stop: Option<f64>,
    pub default_step: Option<f64>,
    pub variables: Vec<ScalarVariable>,
    /// ModelStructure/Outputs: (index of the output, 1-based into `variables`; the indices
    /// it depends on, `None` when the attribute is absent = on every input).
    pub output_dependencies: Vec<(usize, Option<Vec<usize>>)>,
}

/// A ScalarVariable's attributes (its type comes with the child element).
fn scalar_variable(attrs: &HashMap<String, String>) -> Result<ScalarVariable, String> {
    let get = |k: &str| attrs.get(k).cloned();
    let name = get("name").ok_or("ScalarVariable without name")?;
    let vr = get("valueReference")
        .ok_or_else(|| format!("{name}: no valueReference"))?
        .trim()
        .parse::<u32>()
        .map_err(|e| format!("{name}: valueReference: {e}"))?;
    Ok(ScalarVariable {
        name,
        value_reference: vr,
        var_type: VarType::Real,
        causality: get("causality").unwrap_or_else(|| "local".into()),
        variability: get("variability").unwrap_or_else(|| "continuous".into()),
        start: None,
    })
}

/// ModelStructure/Outputs/Unknown: (index, dependencies; None = depends on every input).
fn output_unknown(attrs: &HashMap<String, String>) -> Result<(usize, Option<Vec<usize>>), String> {
    let index = attrs
        .get("index")
        .ok_or("ModelStructure/Outputs/Unknown without index")?
        .trim()
        .parse::<usize>()
        .map_err(|e| format!("Outputs/Unknown index: {e}"))?;
    let deps = match attrs.get("dependencies") {
        None => None,
        Some(d) => Some(
            d.split_whitespace()
                .map(|x| x.parse::<usize>().map_err(|e| format!("Outputs/Unknown dependencies: {e}")))
                .collect::<Result<Vec<_>, _>>()?,
        ),
    };
    Ok((index, deps))
}

impl ModelDescription {
    /// Parses the text of a modelDescription.xml (FMI 2.0, Co-Simulation).
    pub fn parse(xml: &str) -> Result<ModelDescription, String> {
        let mut reader = Reader::from_str(xml);
        let mut md = ModelDescription {
            fmi_version: String::new(),
            model_name: String::new(),
            guid: String::new(),
            model_identifier: String::new(),
            can_handle_variable_step: false,
            default_start: None,
            default_stop: None,
            default_step: None,
            variables: Vec::new(),
            output_dependencies: Vec::new(),
        };
        let mut current: Option<ScalarVariable> = None;
        let mut in_outputs = false;
        loop {
            let event = reader.read_event().map_err(|e| format!("modelDescription.xml: {e}"))?;
            let (element, is_empty) = match &event {
                Event::Start(e) => (e, false),
                Event::Empty(e) => (e, true),
                Event::End(e) => {
                    if e.name().as_ref() == "Outputs" {
                        in_outputs = false;
                    }
                    if e.name().as_ref() == "ScalarVariable" {
                        let v = current.take().ok_or("unbalanced ScalarVariable")?;
                        md.variables.push(v);
                    }
                    continue;
                }
                Event::Eof => break,
                _ => continue,
            };
            let mut attrs = HashMap::new();
            for a in element.attributes() {
                let a = a.map_err(|e| format!("modelDescription.xml: {e}"))?;
                let key: &str = a.key.as_ref();
                let key = key.to_string();
                let value =
                    unescape(&a.value).map_err(|e| format!("modelDescription.xml: {e}"))?.into_owned();
                attrs.insert(key, value);
            }
            let get = |k: &str| attrs.get(k).cloned();
            let num = |k: &str| -> Result<Option<f64>, String> {
                attrs
                    .get(k)
                    .map(|s| s.trim().parse::<f64>().map_err(|e| format!("{k}=\"{s}\": {e}")))
                    .transpose()
            };
            match element.name().as_ref() {
                "fmiModelDescription" => {
                    md.fmi_version = get("fmiVersion").unwrap_or_default();
                    md.model_name = get("modelName").unwrap_or_default();
                    md.guid = get("guid").ok_or("fmiModelDescription has no guid")?;
                }
                "CoSimulation" => {
                    md.model_identifier =
                        get("modelIdentifier").ok_or("CoSimulation has no modelIdentifier")?;
                    md.can_handle_variable_step =
                        get("canHandleVariableCommunicationStepSize").as_deref() == Some("true");
                }
                "DefaultExperiment" => {
                    md.default_start = num("startTime")?;
                    md.default_stop = num("stopTime")?;
                    md.default_step = num("stepSize")?;
                }
                "ScalarVariable" => {
                    let v = scalar_variable(&attrs)?;
                    if is_empty {
                        return Err(format!("{}: ScalarVariable without a type element", v.name));
                    }
                    current = Some(v);
                }
                "Outputs" => in_outputs = !is_empty,
                "Unknown" if in_outputs => md.output_dependencies.push(output_unknown(&attrs)?),
                tag @ ("Real" | "Integer" | "Boolean" | "String" | "Enumeration") => {
                    if let Some(v) = current.as_mut() {
                        v.var_type = match tag {
                            "Real" => VarType::Real,
                            "Integer" => VarType::Integer,
                            "Boolean" => VarType::Boolean,
                            "String" => VarType::String,
                            _ => VarType::Enumeration,
                        };
                        v.start = get("start");
                    }
                }
                _ => {}
            }
        }
        if md.model_identifier.is_empty() {
            return Err("no CoSimulation element (not a Co-Simulation FMU)".into());
        }
        if !md.fmi_version.starts_with("2.") {
            return Err(format!("fmiVersion \"{}\" is not FMI 2.0", md.fmi_version));
        }
        Ok(md)
    }

    pub fn variable(&self, name: &str) -> Option<&ScalarVariable> {
        self.variables.iter().find(|v| v.name == name)
    }
}

// ---- the C ABI ---------------------------------------------------------------------------

type InstantiateFn = unsafe extern "C" fn(
    *const c_char,
    c_int,
    *const c_char,
    *const c_char,
    *const CallbackFunctions,
    c_int,
    c_int,
) -> Component;
type FreeInstanceFn = unsafe extern "C" fn(Component);
type SetupExperimentFn = unsafe extern "C" fn(Component, c_int, f64, f64, c_int, f64) -> c_int;
type ComponentFn = unsafe extern "C" fn(Component) -> c_int;
type SetRealFn = unsafe extern "C" fn(Component, *const ValueReference, usize, *const f64) -> c_int;
type GetRealFn = unsafe extern "C" fn(Component, *const ValueReference, usize, *mut f64) -> c_int;
type SetIntFn = unsafe extern "C" fn(Component, *const ValueReference, usize, *const c_int) -> c_int;
type GetIntFn = unsafe extern "C" fn(Component, *const ValueReference, usize, *mut c_int) -> c_int;
type DoStepFn = unsafe extern "C" fn(Component, f64, f64, c_int) -> c_int;
type VersionFn = unsafe extern "C" fn() -> *const c_char;

/// The FMI 2.0 functions a master uses, resolved from the library.
#[derive(Clone, Copy)]
struct Functions {
    get_version: VersionFn,
    get_types_platform: VersionFn,
    instantiate: InstantiateFn,
    free_instance: FreeInstanceFn,
    setup_experiment: SetupExperimentFn,
    enter_initialization_mode: ComponentFn,
    exit_initialization_mode: ComponentFn,
    terminate: ComponentFn,
    reset: ComponentFn,
    set_real: SetRealFn,
    get_real: GetRealFn,
    set_integer: SetIntFn,
    get_integer: GetIntFn,
    set_boolean: SetIntFn,
    get_boolean: GetIntFn,
    do_step: DoStepFn,
}

/// The 34 functions an FMI 2.0 CS binary must export (checked at load, like fmpy does).
pub const FMI2_CS_FUNCTIONS: [&str; 34] = [
    "fmi2GetTypesPlatform",
    "fmi2GetVersion",
    "fmi2SetDebugLogging",
    "fmi2Instantiate",
    "fmi2FreeInstance",
    "fmi2SetupExperiment",
    "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode",
    "fmi2Terminate",
    "fmi2Reset",
    "fmi2GetReal",
    "fmi2GetInteger",
    "fmi2GetBoolean",
    "fmi2GetString",
    "fmi2SetReal",
    "fmi2SetInteger",
    "fmi2SetBoolean",
    "fmi2SetString",
    "fmi2GetFMUstate",
    "fmi2SetFMUstate",
    "fmi2FreeFMUstate",
    "fmi2SerializedFMUstateSize",
    "fmi2SerializeFMUstate",
    "fmi2DeSerializeFMUstate",
    "fmi2GetDirectionalDerivative",
    "fmi2SetRealInputDerivatives",
    "fmi2GetRealOutputDerivatives",
    "fmi2DoStep",
    "fmi2CancelStep",
    "fmi2GetStatus",
    "fmi2GetRealStatus",
    "fmi2GetIntegerStatus",
    "fmi2GetBooleanStatus",
    "fmi2GetStringStatus",
];

// ---- the platform and the loader ---------------------------------------------------------

/// The FMI 2.0 platform folder under `binaries/` and the library suffix of the platform
/// this importer was compiled for (chosen at compile time: an importer loads the binary of
/// its own platform). FMI 2.0 names no ARM platform; for aarch64 Linux FMI 2.0.4 advises
/// the FMI 3.0 platform tuple, `aarch64-linux`.
#[cfg(all(target_os = "linux", target_arch = "x86_64"))]
pub const PLATFORM: (&str, &str) = ("linux64", ".so");
#[cfg(all(target_os = "windows", target_arch = "x86_64"))]
pub const PLATFORM: (&str, &str) = ("win64", ".dll");
#[cfg(all(target_os = "linux", target_arch = "aarch64"))]
pub const PLATFORM: (&str, &str) = ("aarch64-linux", ".so");
#[cfg(not(any(
    all(target_os = "linux", target_arch = "x86_64"),
    all(target_os = "windows", target_arch = "x86_64"),
    all(target_os = "linux", target_arch = "aarch64")
)))]
compile_error!(
    "the importer knows the FMU binaries of x86-64 Linux (linux64), x86-64 Windows (win64) and aarch64 Linux (aarch64-linux) only"
);

/// `binaries/<platform>/<model_identifier><suffix>` of an unzipped FMU in `dir`.
pub fn binary_path(dir: &Path, model_identifier: &str) -> PathBuf {
    let (folder, suffix) = PLATFORM;
    dir.join("binaries").join(folder).join(format!("{model_identifier}{suffix}"))
}

/// A loaded shared library (unloaded on drop). The loader is the `libloading` crate, the
/// well-kept portable wrapper of `dlopen`/`dlsym`/`dlclose` and
/// `LoadLibraryExW`/`GetProcAddress`/`FreeLibrary`.
struct Library {
    lib: libloading::Library,
}

impl Library {
    #[cfg(unix)]
    fn open(path: &Path) -> Result<Library, String> {
        use libloading::os::unix::{Library as Unix, RTLD_LOCAL, RTLD_NOW};
        // SAFETY: dlopen of a path runs the library's initialisers, which is what loading an
        // FMU means (the FMU is trusted code, as in any importer). RTLD_NOW: every symbol
        // resolved at load, so a broken binary fails here and not in the middle of a step.
        let lib = unsafe { Unix::open(Some(path), RTLD_NOW | RTLD_LOCAL) }
            .map_err(|e| format!("dlopen {}: {e}", path.display()))?;
        Ok(Library { lib: lib.into() })
    }

    #[cfg(windows)]
    fn open(path: &Path) -> Result<Library, String> {
        use libloading::os::windows::{LOAD_WITH_ALTERED_SEARCH_PATH, Library as Windows};
        // SAFETY: LoadLibraryExW runs the DLL's initialisers (DllMain), which is what loading
        // an FMU means (trusted code, as in any importer). LOAD_WITH_ALTERED_SEARCH_PATH with
        // the absolute path: DLLs the FMU depends on are looked up beside it first.
        let lib = unsafe { Windows::load_with_flags(path, LOAD_WITH_ALTERED_SEARCH_PATH) }
            .map_err(|e| format!("LoadLibraryExW {}: {e}", path.display()))?;
        Ok(Library { lib: lib.into() })
    }

    fn symbol(&self, name: &str) -> Result<*mut c_void, String> {
        // SAFETY: the symbol is read as an untyped address (a data pointer, valid for any
        // symbol); it is checked for NULL here and typed only by `functions`.
        let p = unsafe { self.lib.get::<*mut c_void>(name.as_bytes()) }
            .map(|s| *s)
            .map_err(|_| format!("undefined symbol: {name}"))?;
        if p.is_null() { Err(format!("undefined symbol: {name}")) } else { Ok(p) }
    }

    fn functions(&self) -> Result<Functions, String> {
        for name in FMI2_CS_FUNCTIONS {
            self.symbol(name)?;
        }
        macro_rules! f {
            ($name:literal, $ty:ty) => {{
                let p = self.symbol($name)?;
                // SAFETY: `p` is the non-NULL address of the exported FMI 2.0 function `$name`,
                // whose C prototype (fmi2FunctionTypes.h) is exactly `$ty`; the library stays
                // loaded while the `Fmu` holding these pointers exists (see `Fmu`).
                unsafe { std::mem::transmute::<*mut c_void, $ty>(p) }
            }};
        }
        Ok(Functions {
            get_version: f!("fmi2GetVersion", VersionFn),
            get_types_platform: f!("fmi2GetTypesPlatform", VersionFn),
            instantiate: f!("fmi2Instantiate", InstantiateFn),
            free_instance: f!("fmi2FreeInstance", FreeInstanceFn),
            setup_experiment: f!("fmi2SetupExperiment", SetupExperimentFn),
            enter_initialization_mode: f!("fmi2EnterInitializationMode", ComponentFn),
            exit_initialization_mode: f!("fmi2ExitInitializationMode", ComponentFn),
            terminate: f!("fmi2Terminate", ComponentFn),
            reset: f!("fmi2Reset", ComponentFn),
            set_real: f!("fmi2SetReal", SetRealFn),
            get_real: f!("fmi2GetReal", GetRealFn),
            set_integer: f!("fmi2SetInteger", SetIntFn),
            get_integer: f!("fmi2GetInteger", GetIntFn),
            set_boolean: f!("fmi2SetBoolean", SetIntFn),
            get_boolean: f!("fmi2GetBoolean", GetIntFn),
            do_step: f!("fmi2DoStep", DoStepFn),
        })
    }
}

// ---- the logger --------------------------------------------------------------------------

/// One message an FMU logged: the order it came in (over every instance of the process),
/// its model, status, category and text.
#[derive(Clone, Debug, PartialEq)]
pub struct LogRecord {
    pub seq: u64,
    pub model: String,
    pub status: RawStatus,
    pub category: String,
    pub text: String,
}

impl fmt::Display for LogRecord {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let cat = if self.category.is_empty() { String::new() } else { format!(" ({})", self.category) };
        write!(f, "[{}] {}{cat}: {}", status_label(self.status), self.model, self.text)
    }
}

/// Orders the records of all instances (they are merged by it).
static LOG_SEQ: AtomicU64 = AtomicU64::new(0);

/// Where an instance's logger puts its messages (the `componentEnvironment`).
struct LogSink {
    model: String,
    max: usize,
    messages: Mutex<VecDeque<LogRecord>>,
}

impl LogSink {
    fn new(model: &str, max: usize) -> LogSink {
        LogSink { model: model.to_string(), max, messages: Mutex::new(VecDeque::new()) }
    }

    /// The records so far, oldest first.
    fn records(&self) -> Vec<LogRecord> {
        self.messages.lock().map(|m| m.iter().cloned().collect()).unwrap_or_default()
    }

    /// `Err` with the records for a status worse than Warning (both FMI versions' numbering).
    #[inline]
    fn check(&self, function: &'static str, status: RawStatus) -> Result<(), Error> {
        if status > Status::Warning as RawStatus { Err(self.failure(function, status)) } else { Ok(()) }
    }

    #[cold]
    #[inline(never)]
    fn failure(&self, function: &'static str, status: RawStatus) -> Error {
        let messages = self.records().iter().map(LogRecord::to_string).collect();
        Error { model: self.model.clone(), function, status, detail: String::new(), messages }
    }

    fn push(&self, instance: *const c_char, status: c_int, category: *const c_char, text: &str) {
        let _ = instance;
        let record = LogRecord {
            seq: LOG_SEQ.fetch_add(1, Ordering::Relaxed),
            model: self.model.clone(),
            status,
            category: c_str_lossy(category),
            text: text.to_string(),
        };
        if let Ok(mut m) = self.messages.lock() {
            if m.len() == self.max {
                m.pop_front();
            }
            m.push_back(record);
        }
    }
}

fn c_str_lossy(p: *const c_char) -> String {
    if p.is_null() {
        return String::new();
    }
    // SAFETY: the FMU passes NUL-terminated strings (or NULL, handled above) valid for the
    // duration of the logger call, during which this runs.
    unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
}

unsafe extern "C" {
    /// `src/logger.c`: the variadic `fmi2CallbackLogger`; formats and calls
    /// [`robot_arm_host_log_sink`].
    fn robot_arm_host_logger(
        environment: *mut c_void,
        instance_name: *const c_char,
        status: c_int,
        category: *const c_char,
        message: *const c_char,
        ...
    );
}

/// Called by `src/logger.c` with the formatted message (never NULL there). `environment` is
/// the `componentEnvironment` the importer passed: a [`LogSink`] or NULL.
#[unsafe(no_mangle)]
pub extern "C" fn robot_arm_host_log_sink(
    environment: *mut c_void,
    instance_name: *const c_char,
    status: c_int,
    category: *const c_char,
    message: *const c_char,
) {
    // no panic may unwind into C
    let _ = std::panic::catch_unwind(|| {
        if environment.is_null() {
            return;
        }
        // SAFETY: a non-NULL environment is the componentEnvironment `Fmu::instantiate`
        // passed: a `LogSink` boxed in the `Instance`, alive while the instance exists (the
        // FMU calls the logger only then).
        let sink = unsafe { &*(environment as *const LogSink) };
        sink.push(instance_name, status, category, &c_str_lossy(message));
    });
}

/// The importer's logger callback (collects into the instance's message list).
pub fn logger_callback() -> LoggerFn {
    robot_arm_host_logger
}

// ---- Fmu ---------------------------------------------------------------------------------

static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// A loaded FMU: the unzipped folder, its model description and the library.
pub struct Fmu {
    pub path: PathBuf,
    pub description: ModelDescription,
    dir: PathBuf,
    functions: Functions,
    // Dropped after `functions` is no longer usable; instances borrow `self`.
    library: Option<Library>,
}

impl Fmu {
    /// Unzips `path` into a new temporary folder, reads the model description and loads
    /// the binary of this platform ([`binary_path`]: `binaries/linux64/<modelIdentifier>.so`,
    /// `binaries/win64/<modelIdentifier>.dll`, `binaries/aarch64-linux/<modelIdentifier>.so`)
    /// with all 34 FMI 2.0 CS functions.
    pub fn load(path: impl AsRef<Path>) -> Result<Fmu, Error> {
        let path = path.as_ref().to_path_buf();
        let what = path.display().to_string();
        let (dir, xml) = unzip(&path)?;
        let cleanup = |e: Error| {
            let _ = std::fs::remove_dir_all(&dir);
            e
        };
        let description = ModelDescription::parse(&xml).map_err(|e| cleanup(load_error(&what, e)))?;
        let so = binary_path(&dir, &description.model_identifier);
        let library =
            Library::open(&so).map_err(|e| cleanup(load_error(&description.model_identifier, e)))?;
        let functions = match library.functions() {
            Ok(f) => f,
            Err(e) => {
                drop(library);
                return Err(cleanup(load_error(&description.model_identifier, e)));
            }
        };
        Ok(Fmu { path, description, dir, functions, library: Some(library) })
    }

    pub fn model_identifier(&self) -> &str {
        &self.description.model_identifier
    }

    /// The unzipped folder.
    pub fn unzip_dir(&self) -> &Path {
        &self.dir
    }

    /// `file:` URI of the unzipped `resources/` folder (percent-encoded), as fmpy passes it.
    pub fn resource_uri(&self) -> String {
        file_uri(&self.dir.join("resources"))
    }

    /// Value reference of a variable by name.
    pub fn vr(&self, name: &str) -> Result<u32, Error> {
        self.description
            .variable(name)
            .map(|v| v.value_reference)
            .ok_or_else(|| load_error(self.model_identifier(), format!("no variable {name:?}")))
    }

    /// Value references of several variables by name.
    pub fn vrs(&self, names: &[&str]) -> Result<Vec<u32>, Error> {
        names.iter().map(|n| self.vr(n)).collect()
    }

    /// `fmi2GetVersion`.
    pub fn version(&self) -> String {
        // SAFETY: fmi2GetVersion takes no arguments and returns a static C string.
        c_str_lossy(unsafe { (self.functions.get_version)() })
    }

    /// `fmi2GetTypesPlatform`.
    pub fn types_platform(&self) -> String {
        // SAFETY: as for `version`.
        c_str_lossy(unsafe { (self.functions.get_types_platform)() })
    }

    /// `fmi2Instantiate` as a Co-Simulation slave (visible = false), with the collecting
    /// logger. `instance_name` defaults to the modelIdentifier (as fmpy does).
    pub fn instantiate(&self, instance_name: Option<&str>, logging_on: bool) -> Result<Instance<'_>, Error> {
        let model = self.model_identifier().to_string();
        let name = instance_name.unwrap_or(&model).to_string();
        let c_name = CString::new(name).map_err(|_| load_error(&model, "instance name contains NUL"))?;
        let c_guid = CString::new(self.description.guid.clone())
            .map_err(|_| load_error(&model, "guid contains NUL"))?;
        let c_res = CString::new(self.resource_uri()).map_err(|_| load_error(&model, "path contains NUL"))?;
        let sink = Box::new(LogSink::new(&model, 2000));
        let callbacks = Box::new(CallbackFunctions {
            logger: Some(logger_callback()),
            allocate_memory: Some(libc::calloc),
            free_memory: Some(libc::free),
            step_finished: None,
            component_environment: (&*sink as *const LogSink).cast_mut().cast(),
        });
        // SAFETY: the strings are NUL-terminated and live through the call; `callbacks` and
        // the sink it points to are boxed in the returned `Instance` and outlive the component
        // (some FMUs keep the callbacks pointer).
        let component = unsafe {
            (self.functions.instantiate)(
                c_name.as_ptr(),
                FMI2_CO_SIMULATION,
                c_guid.as_ptr(),
                c_res.as_ptr(),
                &*callbacks,
                0,
                logging_on as c_int,
            )
        };
        let instance = Instance { fmu: self, component, sink, _callbacks: callbacks, model };
        if component.is_null() {
            let messages = instance.messages();
            return Err(Error {
                model: instance.model.clone(),
                function: "fmi2Instantiate",
                status: Status::Error as RawStatus,
                detail: "returned NULL".into(),
                messages,
            });
        }
        Ok(instance)
    }
}

/// The `file:` URI of an absolute local path, percent-encoded (RFC 8089): `/tmp/a b` gives
/// `file:///tmp/a%20b`; on Windows `C:\Temp\a` gives `file:///C:/Temp/a` (separators as `/`,
/// the drive letter's colon kept, a `\\?\` verbatim prefix dropped).
pub fn file_uri(path: &Path) -> String {
    let bytes = path.as_os_str().as_encoded_bytes();
    let mut uri = String::from("file://");
    let windows = cfg!(windows);
    let bytes = if windows { bytes.strip_prefix(br"\\?\").unwrap_or(bytes) } else { bytes };
    if windows && bytes.get(1) == Some(&b':') {
        uri.push('/');
    }
    for (i, b) in bytes.iter().enumerate() {
        match *b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'/' | b'-' | b'_' | b'.' | b'~' => {
                uri.push(*b as char)
            }
            b'\\' if windows => uri.push('/'),
            b':' if windows && i == 1 => uri.push(':'),
            other => uri.push_str(&format!("%{other:02X}")),
        }
    }
    uri
}

/// Unzips the `.fmu` at `path` into a new temporary folder: (the folder, its
/// modelDescription.xml). On an error the folder is removed.
fn unzip(path: &Path) -> Result<(PathBuf, String), Error> {
    let what = path.display().to_string();
    let file = std::fs::File::open(path).map_err(|e| load_error(&what, format!("{what}: {e}")))?;
    let mut archive =
        zip::ZipArchive::new(file).map_err(|e| load_error(&what, format!("{what}: not a zip: {e}")))?;
    let dir = new_temp_dir().map_err(|e| load_error(&what, format!("temporary folder: {e}")))?;
    let xml = archive.extract(&dir).map_err(|e| format!("unzip {what}: {e}")).and_then(|()| {
        std::fs::read_to_string(dir.join("modelDescription.xml"))
            .map_err(|e| format!("modelDescription.xml: {e}"))
    });
    match xml {
        Ok(xml) => Ok((dir, xml)),
        Err(e) => {
            let _ = std::fs::remove_dir_all(&dir);
            Err(load_error(&what, e))
        }
    }
}

/// The `fmiVersion` attribute of a modelDescription.xml's root element ("2.0", "3.0").
pub fn fmi_version(xml: &str) -> Result<String, String> {
    let mut reader = Reader::from_str(xml);
    loop {
        match reader.read_event().map_err(|e| format!("modelDescription.xml: {e}"))? {
            Event::Start(e) | Event::Empty(e) => {
                let name = e.name();
                let tag: &str = name.as_ref();
                if tag != "fmiModelDescription" {
                    return Err("modelDescription.xml: the root is not fmiModelDescription".into());
                }
                let version = e
                    .try_get_attribute("fmiVersion")
                    .map_err(|e| format!("modelDescription.xml: {e}"))?
                    .ok_or("fmiModelDescription has no fmiVersion")?;
                return Ok(version.value.into_owned());
            }
            Event::Eof => return Err("modelDescription.xml: no fmiModelDescription".into()),
            _ => {}
        }
    }
}

/// The `fmiVersion` of the `.fmu` at `path` (read from its modelDescription.xml, without
/// unzipping the rest).
pub fn fmi_version_of(path: &Path) -> Result<String, Error> {
    use std::io::Read;
    let what = path.display().to_string();
    let file = std::fs::File::open(path).map_err(|e| load_error(&what, format!("{what}: {e}")))?;
    let mut archive =
        zip::ZipArchive::new(file).map_err(|e| load_error(&what, format!("{what}: not a zip: {e}")))?;
    let mut xml = String::new();
    archive
        .by_name("modelDescription.xml")
        .map_err(|e| load_error(&what, format!("{what}: modelDescription.xml: {e}")))?
        .read_to_string(&mut xml)
        .map_err(|e| load_error(&what, format!("{what}: modelDescription.xml: {e}")))?;
    fmi_version(&xml).map_err(|e| load_error(&what, format!("{what}: {e}")))
}

fn new_temp_dir() -> std::io::Result<PathBuf> {
    let base = std::env::temp_dir();
    loop {
        let n = TEMP_COUNTER.fetch_add(1, Ordering::Relaxed);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.subsec_nanos());
        let dir = base.join(format!("robot-arm-fmu-{}-{nanos:x}-{n}", std::process::id()));
        match std::fs::create_dir(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
    }
}

impl Drop for Fmu {
    fn drop(&mut self) {
        drop(self.library.take());
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

// ---- Instance ----------------------------------------------------------------------------

/// One instantiated Co-Simulation slave. Freed (`fmi2FreeInstance`) on drop.
pub struct Instance<'a> {
    fmu: &'a Fmu,
    component: Component,
    sink: Box<LogSink>,
    _callbacks: Box<CallbackFunctions>,
    model: String,
}

impl Instance<'_> {
    pub fn model(&self) -> &str {
        &self.model
    }

    pub fn fmu(&self) -> &Fmu {
        self.fmu
    }

    /// The messages the FMU logged so far (oldest first; at most the last 2000).
    pub fn messages(&self) -> Vec<String> {
        self.log().iter().map(LogRecord::to_string).collect()
    }

    /// The same as records (oldest first).
    pub fn log(&self) -> Vec<LogRecord> {
        self.sink.records()
    }

    #[inline]
    fn check(&self, function: &'static str, status: RawStatus) -> Result<(), Error> {
        self.sink.check(function, status)
    }

    /// `fmi2SetupExperiment`.
    pub fn setup_experiment(
        &mut self,
        tolerance: Option<f64>,
        start: f64,
        stop: Option<f64>,
    ) -> Result<(), Error> {
        // SAFETY: `component` is a live instance of this library (freed only in Drop).
        let s = unsafe {
            (self.fmu.functions.setup_experiment)(
                self.component,
                tolerance.is_some() as c_int,
                tolerance.unwrap_or(0.0),
                start,
                stop.is_some() as c_int,
                stop.unwrap_or(0.0),
            )
        };
        self.check("fmi2SetupExperiment", s)
    }

    /// `fmi2EnterInitializationMode`.
    pub fn enter_initialization_mode(&mut self) -> Result<(), Error> {
        // SAFETY: live component (see `setup_experiment`).
        let s = unsafe { (self.fmu.functions.enter_initialization_mode)(self.component) };
        self.check("fmi2EnterInitializationMode", s)
    }

    /// `fmi2ExitInitializationMode`.
    pub fn exit_initialization_mode(&mut self) -> Result<(), Error> {
        // SAFETY: live component.
        let s = unsafe { (self.fmu.functions.exit_initialization_mode)(self.component) };
        self.check("fmi2ExitInitializationMode", s)
    }

    /// `fmi2Terminate`.
    pub fn terminate(&mut self) -> Result<(), Error> {
        // SAFETY: live component.
        let s = unsafe { (self.fmu.functions.terminate)(self.component) };
        self.check("fmi2Terminate", s)
    }

    /// `fmi2Reset`.
    pub fn reset(&mut self) -> Result<(), Error> {
        // SAFETY: live component.
        let s = unsafe { (self.fmu.functions.reset)(self.component) };
        self.check("fmi2Reset", s)
    }

    /// `fmi2SetReal` (`vr.len() == values.len()`).
    #[inline]
    pub fn set_real(&mut self, vr: &[u32], values: &[f64]) -> Result<(), Error> {
        assert_eq!(vr.len(), values.len(), "fmi2SetReal: vr and values differ in length");
        // SAFETY: live component; both arrays hold `vr.len()` elements for the call.
        let s =
            unsafe { (self.fmu.functions.set_real)(self.component, vr.as_ptr(), vr.len(), values.as_ptr()) };
        self.check("fmi2SetReal", s)
    }

    /// `fmi2GetReal` (`vr.len() == values.len()`).
    #[inline]
    pub fn get_real(&mut self, vr: &[u32], values: &mut [f64]) -> Result<(), Error> {
        assert_eq!(vr.len(), values.len(), "fmi2GetReal: vr and values differ in length");
        // SAFETY: live component; `vr` holds and `values` has room for `vr.len()` elements.
        let s = unsafe {
            (self.fmu.functions.get_real)(self.component, vr.as_ptr(), vr.len(), values.as_mut_ptr())
        };
        self.check("fmi2GetReal", s)
    }

    /// `fmi2SetInteger`.
    pub fn set_integer(&mut self, vr: &[u32], values: &[i32]) -> Result<(), Error> {
        assert_eq!(vr.len(), values.len(), "fmi2SetInteger: vr and values differ in length");
        // SAFETY: live component; both arrays hold `vr.len()` elements.
        let s = unsafe {
            (self.fmu.functions.set_integer)(self.component, vr.as_ptr(), vr.len(), values.as_ptr())
        };
        self.check("fmi2SetInteger", s)
    }

    /// `fmi2GetInteger`.
    pub fn get_integer(&mut self, vr: &[u32], values: &mut [i32]) -> Result<(), Error> {
        assert_eq!(vr.len(), values.len(), "fmi2GetInteger: vr and values differ in length");
        // SAFETY: live component; room for `vr.len()` elements.
        let s = unsafe {
            (self.fmu.functions.get_integer)(self.component, vr.as_ptr(), vr.len(), values.as_mut_ptr())
        };
        self.check("fmi2GetInteger", s)
    }

    /// `fmi2SetBoolean` (fmi2Boolean is a C int: 1/0).
    pub fn set_boolean(&mut self, vr: &[u32], values: &[bool]) -> Result<(), Error> {
        assert_eq!(vr.len(), values.len(), "fmi2SetBoolean: vr and values differ in length");
        let ints: Vec<c_int> = values.iter().map(|&b| b as c_int).collect();
        // SAFETY: live component; both arrays hold `vr.len()` elements.
        let s =
            unsafe { (self.fmu.functions.set_boolean)(self.component, vr.as_ptr(), vr.len(), ints.as_ptr()) };
        self.check("fmi2SetBoolean", s)
    }

    /// `fmi2GetBoolean`.
    pub fn get_boolean(&mut self, vr: &[u32], values: &mut [bool]) -> Result<(), Error> {
        assert_eq!(vr.len(), values.len(), "fmi2GetBoolean: vr and values differ in length");
        let mut ints: Vec<c_int> = vec![0; vr.len()];
        // SAFETY: live component; room for `vr.len()` elements.
        let s = unsafe {
            (self.fmu.functions.get_boolean)(self.component, vr.as_ptr(), vr.len(), ints.as_mut_ptr())
        };
        self.check("fmi2GetBoolean", s)?;
        for (v, i) in values.iter_mut().zip(ints) {
            *v = i != 0;
        }
        Ok(())
    }

    /// `fmi2DoStep(t, h, noSetFMUStatePriorToCurrentPoint)`.
    #[inline]
    pub fn do_step(&mut self, t: f64, h: f64, no_set_prior: bool) -> Result<(), Error> {
        // SAFETY: live component.
        let s = unsafe { (self.fmu.functions.do_step)(self.component, t, h, no_set_prior as c_int) };
        self.check("fmi2DoStep", s)
    }

    /// `fmi2FreeInstance` now (also done on drop).
    pub fn free(self) {}
}

impl Drop for Instance<'_> {
    fn drop(&mut self) {
        if !self.component.is_null() {
            // SAFETY: the component is live and freed exactly once here; the library stays
            // loaded because `self.fmu` is borrowed.
            unsafe { (self.fmu.functions.free_instance)(self.component) };
            self.component = std::ptr::null_mut();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sink_env(sink: &LogSink) -> *mut c_void {
        (sink as *const LogSink).cast_mut().cast()
    }

    #[test]
    fn logger_formats_like_printf() {
        let sink = LogSink::new("M", 10);
        let log = logger_callback();
        let name = c"inst";
        let cat = c"logAll";
        // SAFETY: a variadic call with arguments matching each format, as an FMU makes it.
        unsafe {
            log(sink_env(&sink), name.as_ptr(), 0, cat.as_ptr(), c"%s".as_ptr(), c"plain 100% text".as_ptr());
            log(
                sink_env(&sink),
                name.as_ptr(),
                3,
                std::ptr::null(),
                c"%d %s %.3f %d %d %d %d %d %g %g %g %g %g %g %g %g %g %s".as_ptr(),
                1 as c_int,
                c"two".as_ptr(),
                3.0f64,
                4 as c_int,
                5 as c_int,
                6 as c_int,
                7 as c_int,
                8 as c_int,
                1.5f64,
                2.5f64,
                3.5f64,
                4.5f64,
                5.5f64,
                6.5f64,
                7.5f64,
                8.5f64,
                9.5f64,
                c"end".as_ptr(),
            );
        }
        let m: Vec<String> = sink.messages.lock().unwrap().iter().map(LogRecord::to_string).collect();
        assert_eq!(m[0], "[OK] M (logAll): plain 100% text");
        assert_eq!(m[1], "[ERROR] M: 1 two 3.000 4 5 6 7 8 1.5 2.5 3.5 4.5 5.5 6.5 7.5 8.5 9.5 end");
    }

    #[test]
    fn logger_long_message() {
        let sink = LogSink::new("M", 10);
        let long = CString::new("x".repeat(5000)).unwrap();
        // SAFETY: "%s" with one string argument.
        unsafe {
            logger_callback()(sink_env(&sink), c"i".as_ptr(), 1, c"c".as_ptr(), c"%s".as_ptr(), long.as_ptr())
        };
        let m = sink.messages.lock().unwrap();
        assert!(m[0].text.ends_with(&"x".repeat(5000)) && m[0].category == "c");
    }

    #[test]
    fn file_uris() {
        assert_eq!(
            PLATFORM.0,
            if cfg!(windows) {
                "win64"
            } else if cfg!(target_arch = "aarch64") {
                "aarch64-linux"
            } else {
                "linux64"
            }
        );
        if cfg!(windows) {
            assert_eq!(file_uri(Path::new(r"C:\Temp\a b\resources")), "file:///C:/Temp/a%20b/resources");
            assert_eq!(file_uri(Path::new(r"\\?\C:\Temp\x")), "file:///C:/Temp/x");
        } else {
            assert_eq!(file_uri(Path::new("/tmp/a b:c/resources")), "file:///tmp/a%20b%3Ac/resources");
        }
        assert_eq!(
            binary_path(Path::new("d"), "M"),
            Path::new("d").join("binaries").join(PLATFORM.0).join(format!("M{}", PLATFORM.1))
        );
    }

    #[test]
    fn parses_model_description() {
        let xml = r#"<?xml version="1.0"?>
<fmiModelDescription fmiVersion="2.0" modelName="A &amp; B" guid="{x}">
  <CoSimulation modelIdentifier="Ab" canHandleVariableCommunicationStepSize="true"/>
  <DefaultExperiment startTime="0" stopTime="10" stepSize="5e-05"/>
  <ModelVariables>
    <ScalarVariable name="q[1]" valueReference="3" causality="input"><Real start="0.5"/></ScalarVariable>
    <ScalarVariable name="flag" valueReference="0" causality="parameter" variability="fixed"><Boolean start="false"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure/>
</fmiModelDescription>"#;
        let md = ModelDescription::parse(xml).unwrap();
        assert_eq!(md.model_name, "A & B");
        assert_eq!(md.model_identifier, "Ab");
        assert_eq!(md.default_step, Some(5e-5));
        assert_eq!(md.variables.len(), 2);
        let q = md.variable("q[1]").unwrap();
        assert_eq!((q.value_reference, q.var_type, q.start.as_deref()), (3, VarType::Real, Some("0.5")));
        assert_eq!(md.variable("flag").unwrap().var_type, VarType::Boolean);
        assert_eq!(md.variable("flag").unwrap().variability, "fixed");
    }
}
