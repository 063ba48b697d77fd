//! What a model declares, and nothing about C: the one source of truth per FMU.
//!
//! A model is a plain Rust struct plus a table of [`Variable`]s. The table drives the value
//! references (position among the variables of the same base type), get/set dispatch, the
//! start values (a fresh instance is the model's `Default` with every start value applied
//! through the table's setters) and the modelDescription.xml. Nothing else names a variable.

pub use super::fmu_state::StateFields;

/// FMI 2.0 causality (only the ones our FMUs use).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Causality {
    Parameter,
    Input,
    Output,
    /// Not visible to a connection: state derivatives (Model Exchange).
    Local,
}

/// FMI 2.0 variability (only the ones our FMUs use).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Variability {
    /// Parameter set before initialization, frozen afterwards.
    Fixed,
    /// Parameter that may also change between communication steps.
    Tunable,
    Continuous,
}

/// The units of the project, each with its SI base-unit exponents.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Unit {
    Rad,
    RadPerSecond,
    RadPerSecondSquared,
    NewtonMetre,
    KilogramMetreSquared,
    NewtonMetreSecondPerRad,
    Second,
    Hertz,
}

/// SI exponents of a unit: kg, m, s, rad.
pub struct BaseUnit {
    pub kg: i32,
    pub m: i32,
    pub s: i32,
    pub rad: i32,
}

impl Unit {
    pub const ALL: [Unit; 8] = [
        Unit::Rad,
        Unit::RadPerSecond,
        Unit::RadPerSecondSquared,
        Unit::NewtonMetre,
        Unit::KilogramMetreSquared,
        Unit::NewtonMetreSecondPerRad,
        Unit::Second,
        Unit::Hertz,
    ];

    pub const fn name(self) -> &'static str {
        match self {
            Unit::Rad => "rad",
            Unit::RadPerSecond => "rad/s",
            Unit::RadPerSecondSquared => "rad/s2",
            Unit::NewtonMetre => "N.m",
            Unit::KilogramMetreSquared => "kg.m2",
            Unit::NewtonMetreSecondPerRad => "N.m.s/rad",
            Unit::Second => "s",
            Unit::Hertz => "Hz",
        }
    }

    pub const fn base(self) -> BaseUnit {
        let (kg, m, s, rad) = match self {
            Unit::Rad => (0, 0, 0, 1),
            Unit::RadPerSecond => (0, 0, -1, 1),
            Unit::RadPerSecondSquared => (0, 0, -2, 1),
            Unit::NewtonMetre => (1, 2, -2, 0),
            Unit::KilogramMetreSquared => (1, 2, 0, 0),
            Unit::NewtonMetreSecondPerRad => (1, 2, -1, -1),
            Unit::Second => (0, 0, 1, 0),
            Unit::Hertz => (0, 0, -1, 0),
        };
        BaseUnit { kg, m, s, rad }
    }

    /// Display units: (name, factor) with display value = factor · value.
    pub const fn display_units(self) -> &'static [(&'static str, f64)] {
        match self {
            Unit::Rad => &[("deg", 57.295_779_513_082_32)],
            Unit::RadPerSecond => &[("deg/s", 57.295_779_513_082_32)],
            _ => &[],
        }
    }
}

/// How a variable is read and written, with its base type.
pub enum Access<M> {
    Real {
        get: fn(&M) -> f64,
        /// `None` for outputs.
        set: Option<fn(&mut M, f64)>,
    },
    Integer {
        get: fn(&M) -> i32,
        set: Option<fn(&mut M, i32)>,
    },
    Boolean {
        get: fn(&M) -> bool,
        set: Option<fn(&mut M, bool)>,
    },
}

/// The FMI 2.0 base types our FMUs use; value references are counted per base type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BaseType {
    Real,
    Integer,
    Boolean,
}

impl BaseType {
    pub const fn name(self) -> &'static str {
        match self {
            BaseType::Real => "Real",
            BaseType::Integer => "Integer",
            BaseType::Boolean => "Boolean",
        }
    }
}

/// A start value, of the variable's base type.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Start {
    Real(f64),
    Integer(i32),
    Boolean(bool),
}

/// One declared variable.
pub struct Variable<M> {
    pub name: &'static str,
    pub description: &'static str,
    pub causality: Causality,
    pub variability: Variability,
    pub unit: Option<Unit>,
    /// Required for inputs and parameters; `None` for outputs (initial="calculated").
    pub start: Option<Start>,
    /// Accepted range of a Real or Integer (also written to the XML); values outside are rejected.
    pub min: f64,
    pub max: f64,
    pub access: Access<M>,
    /// For outputs: the inputs and parameters the output depends on in Initialization Mode
    /// (the InitialUnknowns dependencies). After initialization every output depends on
    /// nothing set at the current communication point (no direct feed-through).
    pub initial_dependencies: &'static [&'static str],
    /// For a state derivative: the name of its state (`derivative` in the XML, Model Exchange).
    pub derivative_of: Option<&'static str>,
    /// For a state derivative: the states and inputs it depends on after initialization
    /// (ModelStructure/Derivatives).
    pub dependencies: &'static [&'static str],
}

impl<M> Variable<M> {
    pub fn is_real(&self) -> bool {
        matches!(self.access, Access::Real { .. })
    }

    pub fn base_type(&self) -> BaseType {
        match self.access {
            Access::Real { .. } => BaseType::Real,
            Access::Integer { .. } => BaseType::Integer,
            Access::Boolean { .. } => BaseType::Boolean,
        }
    }
}

/// A model known to the generic FMI layer. It knows nothing about FMI states or C.
///
/// `Default` is the storage before the start values are applied: the declared variables get
/// theirs from [`Model::VARIABLES`] only ([`with_start_values`]); the rest (integrator state,
/// held outputs) starts at its default.
pub trait Model: Clone + Default + Send + 'static {
    /// C identifier, the shared library's name and the FMU's file name.
    const MODEL_IDENTIFIER: &'static str;
    /// One-line description for the XML.
    const DESCRIPTION: &'static str;
    /// HTML fragment (equations, semantics) for documentation/index.html.
    const DOCUMENTATION_HTML: &'static str;
    /// The declaration: names, causality, units, start values, accessors.
    const VARIABLES: &'static [Variable<Self>];

    /// Consistency of the parameters as a whole (each value is already finite and in range).
    fn validate_parameters(&self) -> Result<(), String>;

    /// Computes the outputs of Initialization Mode from the parameters and the inputs as set
    /// now, and resets the internal state to its initial value.
    fn initialize(&mut self, start_time: f64) -> Result<(), String>;

    /// Advances over the communication step [t, t+h]. On `Err`, `self` must be unchanged.
    fn do_step(&mut self, t: f64, h: f64) -> Result<(), String>;

    /// The state that the declared setters cannot reach (integrator state, held outputs,
    /// generator state): each typed field to `fields`, always in the same order. One
    /// declaration serves the FMU state's writing and reading ([`StateFields`]); a model just
    /// read that way is then completed by [`Model::restored`].
    fn internal_state(&mut self, fields: &mut dyn StateFields) -> Result<(), String>;

    /// After the internal state was read: `Err` if it is not a possible state (each f64 is
    /// finite already); recomputes what derives from it.
    fn restored(&mut self) -> Result<(), String> {
        Ok(())
    }

    /// The time and discrete state the model's equations are evaluated with (Model Exchange
    /// modes), as [`Model::internal_state`]; `Err` if a value read is not a possible state.
    fn discrete_state(&mut self, _fields: &mut dyn StateFields) -> Result<(), String> {
        Ok(())
    }

    /// `Some` if the model also implements [`ModelExchange`] (what the XML declares of it).
    const MODEL_EXCHANGE: Option<MeDeclaration> = None;

    /// `Some` for a sampled-data model also offered as FMI 3.0 Scheduled Execution.
    const SCHEDULED_EXECUTION: Option<SeDeclaration> = None;
}

/// What a sampled-data model declares for FMI 3.0 Scheduled Execution: one model partition,
/// activated by a periodic input clock, that is exactly one communication step of
/// [`Model::do_step`] over `[t, t + interval]`.
#[derive(Clone, Copy, Debug)]
pub struct SeDeclaration {
    /// The clock's constant interval, s (the sampling period the law is designed for).
    pub interval: f64,
}

/// What a Model Exchange model declares beyond its variables.
#[derive(Clone, Copy, Debug)]
pub struct MeDeclaration {
    /// The continuous states, by variable name, in the order of the state vector x.
    pub states: &'static [&'static str],
    /// The event indicators z: (name, definition), for the documentation.
    pub event_indicators: &'static [(&'static str, &'static str)],
}

/// What fmi2NewDiscreteStates reports (fmi2EventInfo; no time events here).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DiscreteUpdate {
    /// An event reset continuous states (valuesOfContinuousStatesChanged).
    pub values_changed: bool,
    /// A discrete state (mode) changed.
    pub modes_changed: bool,
}

/// The Model Exchange side of a model: a hybrid ODE x' = f(x, u, t, m) whose discrete state m
/// (kept in the model) changes only in Event Mode, with event indicators z(x, u, t, m).
/// Variables keep their meaning: states are declared variables (see [`MeDeclaration`]).
pub trait ModelExchange: Model {
    /// Sets the independent variable (fmi2SetTime).
    fn set_time(&mut self, t: f64);
    /// x (fmi2GetContinuousStates).
    fn continuous_states(&self, x: &mut [f64]);
    /// Sets x (fmi2SetContinuousStates); each value is finite. `Err` if not a possible state.
    fn set_continuous_states(&mut self, x: &[f64]) -> Result<(), String>;
    /// Nominal magnitudes of x.
    fn nominals(&self, out: &mut [f64]) {
        out.fill(1.0);
    }
    /// x' in the current discrete state; `Err` if the state is not physical.
    fn derivatives(&self, dx: &mut [f64]) -> Result<(), String>;
    /// z in the current discrete state: a sign change from > 0 to <= 0 is an event.
    fn event_indicators(&self, z: &mut [f64]);
    /// The event iteration at the current time and state (fmi2NewDiscreteStates): one call
    /// reaches the consistent discrete state.
    fn update_discrete_states(&mut self) -> Result<DiscreteUpdate, String>;
    /// A short description of the discrete state, for logEvents.
    fn describe_discrete_state(&self) -> String;
    /// fmi2GetDirectionalDerivative: `out = J dv` for the unknowns (derivatives, outputs) and
    /// knowns (states, inputs) given by Real value reference; `Err` for other references.
    fn directional_derivative(
        &self,
        unknowns: &[u32],
        knowns: &[u32],
        dv: &[f64],
        out: &mut [f64],
    ) -> Result<(), String>;
}

/// Declares a Real variable with a setter, reading and writing one place of the model.
///
/// `real!(name, causality, variability, unit, start, [min, max], |m| place, "description")`
#[macro_export]
macro_rules! real {
    ($name:literal, $caus:ident, $var:ident, $unit:expr, $start:expr, [$min:expr, $max:expr],
     |$m:ident| $place:expr, $desc:literal) => {
        $crate::fmi::model::Variable {
            name: $name,
            description: $desc,
            causality: $crate::fmi::model::Causality::$caus,
            variability: $crate::fmi::model::Variability::$var,
            unit: $unit,
            start: Some($crate::fmi::model::Start::Real($start)),
            min: $min,
            max: $max,
            access: $crate::fmi::model::Access::Real {
                get: |$m| $place,
                set: Some(|$m, value| $place = value),
            },
            initial_dependencies: &[],
            derivative_of: None,
            dependencies: &[],
        }
    };
}

/// Declares a Real output (initial="calculated", no start value).
///
/// `real_output!(name, unit, |m| place, [initial dependencies], "description")`
#[macro_export]
macro_rules! real_output {
    ($name:literal, $unit:expr, |$m:ident| $place:expr, $deps:expr, $desc:literal) => {
        $crate::fmi::model::Variable {
            name: $name,
            description: $desc,
            causality: $crate::fmi::model::Causality::Output,
            variability: $crate::fmi::model::Variability::Continuous,
            unit: $unit,
            start: None,
            min: f64::NEG_INFINITY,
            max: f64::INFINITY,
            access: $crate::fmi::model::Access::Real { get: |$m| $place, set: None },
            initial_dependencies: &$deps,
            derivative_of: None,
            dependencies: &[],
        }
    };
}

/// Declares a Boolean parameter.
#[macro_export]
macro_rules! boolean_parameter {
    ($name:literal, $var:ident, $start:expr, |$m:ident| $place:expr, $desc:literal) => {
        $crate::fmi::model::Variable {
            name: $name,
            description: $desc,
            causality: $crate::fmi::model::Causality::Parameter,
            variability: $crate::fmi::model::Variability::$var,
            unit: None,
            start: Some($crate::fmi::model::Start::Boolean($start)),
            min: f64::NEG_INFINITY,
            max: f64::INFINITY,
            access: $crate::fmi::model::Access::Boolean {
                get: |$m| $place,
                set: Some(|$m, value| $place = value),
            },
            initial_dependencies: &[],
            derivative_of: None,
            dependencies: &[],
        }
    };
}

/// Declares an Integer parameter (structural switches: libcosim ignores FMI 2.0 Enumerations).
///
/// `integer_parameter!(name, variability, start, [min, max], |m| place, "description")`
#[macro_export]
macro_rules! integer_parameter {
    ($name:literal, $var:ident, $start:expr, [$min:expr, $max:expr], |$m:ident| $place:expr, $desc:literal) => {
        $crate::fmi::model::Variable {
            name: $name,
            description: $desc,
            causality: $crate::fmi::model::Causality::Parameter,
            variability: $crate::fmi::model::Variability::$var,
            unit: None,
            start: Some($crate::fmi::model::Start::Integer($start)),
            min: $min as f64,
            max: $max as f64,
            access: $crate::fmi::model::Access::Integer {
                get: |$m| $place,
                set: Some(|$m, value| $place = value),
            },
            initial_dependencies: &[],
            derivative_of: None,
            dependencies: &[],
        }
    };
}

/// Value references: the position of each variable among those of its base type.
pub fn value_reference<M>(variables: &[Variable<M>], index: usize) -> u32 {
    let base = variables[index].base_type();
    variables[..index].iter().filter(|v| v.base_type() == base).count() as u32
}

/// The model with every start value applied through the declaration: the initial and reset
/// state of an instance.
pub fn with_start_values<M: Model>() -> M {
    let mut model = M::default();
    for variable in M::VARIABLES {
        match (&variable.access, variable.start) {
            (Access::Real { set: Some(set), .. }, Some(Start::Real(x))) => set(&mut model, x),
            (Access::Integer { set: Some(set), .. }, Some(Start::Integer(i))) => set(&mut model, i),
            (Access::Boolean { set: Some(set), .. }, Some(Start::Boolean(b))) => set(&mut model, b),
            _ => {}
        }
    }
    model
}

/// A GUID derived from everything the XML declares, so binary and XML agree by construction
/// and any change of the interface changes the GUID.
pub fn guid<M: Model>() -> String {
    // FNV-1a, 128 bits from two differently seeded 64-bit lanes.
    let mut a: u64 = 0xcbf2_9ce4_8422_2325;
    let mut b: u64 = 0x8422_2325_cbf2_9ce4;
    let mut feed = |bytes: &[u8]| {
        for &byte in bytes {
            a = (a ^ byte as u64).wrapping_mul(0x0000_0100_0000_01b3);
            b = (b ^ byte as u64).wrapping_mul(0x0000_0100_0000_01b3).rotate_left(5);
        }
        a = (a ^ 0xff).wrapping_mul(0x0000_0100_0000_01b3);
    };
    feed(M::MODEL_IDENTIFIER.as_bytes());
    feed(env!("CARGO_PKG_VERSION").as_bytes());
    for v in M::VARIABLES {
        feed(v.name.as_bytes());
        feed(v.description.as_bytes());
        feed(format!("{:?}{:?}{:?}{:?}", v.causality, v.variability, v.unit, v.start).as_bytes());
        feed(format!("{:e}{:e}{}", v.min, v.max, v.is_real()).as_bytes());
        for d in v.initial_dependencies {
            feed(d.as_bytes());
        }
        // Model Exchange attributes only where present: CS-only FMUs keep their GUIDs.
        if let Some(state) = v.derivative_of {
            feed(b"derivative");
            feed(state.as_bytes());
            for d in v.dependencies {
                feed(d.as_bytes());
            }
        }
    }
    if let Some(me) = M::MODEL_EXCHANGE {
        feed(b"ModelExchange");
        for s in me.states {
            feed(s.as_bytes());
        }
        for (name, _) in me.event_indicators {
            feed(name.as_bytes());
        }
    }
    format!(
        "{{{:08x}-{:04x}-{:04x}-{:04x}-{:012x}}}",
        a >> 32,
        (a >> 16) & 0xffff,
        a & 0xffff,
        b >> 48,
        b & 0xffff_ffff_ffff
    )
}

/// Declares a state derivative of Model Exchange: a Real local variable with `derivative`.
///
/// `real_derivative!(name, unit, of "state", |m| value, [dependencies], [initial dependencies], "description")`
#[macro_export]
macro_rules! real_derivative {
    ($name:literal, $unit:expr, of $state:literal, |$m:ident| $value:expr, $deps:expr, $init:expr, $desc:literal) => {
        $crate::fmi::model::Variable {
            name: $name,
            description: $desc,
            causality: $crate::fmi::model::Causality::Local,
            variability: $crate::fmi::model::Variability::Continuous,
            unit: $unit,
            start: None,
            min: f64::NEG_INFINITY,
            max: f64::INFINITY,
            access: $crate::fmi::model::Access::Real { get: |$m| $value, set: None },
            initial_dependencies: &$init,
            derivative_of: Some($state),
            dependencies: &$deps,
        }
    };
}
