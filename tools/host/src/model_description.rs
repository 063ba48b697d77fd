//! modelDescription.xml, written with quick-xml from the model's declaration only
//! (`robot_arm_fmu::fmi::model`): host-side, at packaging time; no FMU parses or writes XML.

#![forbid(unsafe_code)]

use quick_xml::Writer;
use quick_xml::events::{BytesDecl, BytesEnd, BytesStart, Event};

use robot_arm_fmu::fmi::LOG_CATEGORIES;
use robot_arm_fmu::fmi::model::{Causality, Model, Start, Unit, Variability, guid, value_reference};

/// The default experiment of every FMU: the paper's run.
pub const DEFAULT_START_TIME: f64 = 0.0;
pub const DEFAULT_STOP_TIME: f64 = 10.0;
pub const DEFAULT_STEP_SIZE: f64 = 5e-5;
/// Relative tolerance the results are good to: the plant's fixed-step RK4 at `internal_step`
/// = 5e-5 s is within 1e-11 rad of the step-halved limit (README), so 1e-9 is met with margin;
/// an importer's variable-step solver (Model Exchange) may use it as its rtol.
pub const DEFAULT_TOLERANCE: f64 = 1e-9;

/// Shortest text that reads back as the same double.
pub(crate) fn real(x: f64) -> String {
    format!("{x:?}")
}

/// The XML (and docs/interface.md) name of a causality.
pub(crate) fn causality(c: Causality) -> &'static str {
    match c {
        Causality::Parameter => "parameter",
        Causality::Input => "input",
        Causality::Output => "output",
        Causality::Local => "local",
    }
}

/// The XML (and docs/interface.md) name of a variability.
pub(crate) fn variability(v: Variability) -> &'static str {
    match v {
        Variability::Fixed => "fixed",
        Variability::Tunable => "tunable",
        Variability::Continuous => "continuous",
    }
}

/// 1-based index in ModelVariables of the variable called `name`.
fn index_of<M: Model>(name: &str) -> usize {
    M::VARIABLES
        .iter()
        .position(|v| v.name == name)
        .map(|i| i + 1)
        .unwrap_or_else(|| panic!("{}: dependency on undeclared variable \"{name}\"", M::MODEL_IDENTIFIER))
}

pub(crate) type W = Writer<Vec<u8>>;

pub(crate) fn empty(w: &mut W, name: &str, attributes: &[(&str, &str)]) {
    let mut e = BytesStart::new(name);
    for (k, v) in attributes {
        e.push_attribute((*k, *v));
    }
    w.write_event(Event::Empty(e)).expect("writing to memory");
}

pub(crate) fn open(w: &mut W, name: &str, attributes: &[(&str, &str)]) {
    let mut e = BytesStart::new(name);
    for (k, v) in attributes {
        e.push_attribute((*k, *v));
    }
    w.write_event(Event::Start(e)).expect("writing to memory");
}

pub(crate) fn close(w: &mut W, name: &str) {
    w.write_event(Event::End(BytesEnd::new(name))).expect("writing to memory");
}

/// Units the model uses, in a stable order.
fn used_units<M: Model>() -> Vec<Unit> {
    let mut units: Vec<Unit> = M::VARIABLES.iter().filter_map(|v| v.unit).collect();
    units.sort();
    units.dedup();
    units
}

pub fn model_description<M: Model>() -> String {
    let mut w = Writer::new_with_indent(Vec::new(), b' ', 2);
    w.write_event(Event::Decl(BytesDecl::new("1.0", Some("UTF-8"), None))).expect("writing to memory");
    write_header::<M>(&mut w);
    write_units::<M>(&mut w);
    write_experiment(&mut w);
    write_variables::<M>(&mut w);
    write_model_structure::<M>(&mut w);
    close(&mut w, "fmiModelDescription");
    let mut text = String::from_utf8(w.into_inner()).expect("XML is UTF-8");
    text.push('\n');
    text
}

/// The root element's attributes and the capabilities (ModelExchange, CoSimulation).
fn write_header<M: Model>(w: &mut W) {
    let guid = guid::<M>();
    // one workspace version: the host crate's is the product crate's
    let tool = concat!("robot_arm_fmu ", env!("CARGO_PKG_VERSION"));
    open(
        w,
        "fmiModelDescription",
        &[
            ("fmiVersion", "2.0"),
            ("modelName", M::MODEL_IDENTIFIER),
            ("guid", &guid),
            ("description", M::DESCRIPTION),
            ("version", env!("CARGO_PKG_VERSION")),
            ("generationTool", tool),
            ("variableNamingConvention", "structured"),
            (
                "numberOfEventIndicators",
                &M::MODEL_EXCHANGE.map_or(0, |me| me.event_indicators.len()).to_string(),
            ),
        ],
    );
    if M::MODEL_EXCHANGE.is_some() {
        empty(
            w,
            "ModelExchange",
            &[
                ("modelIdentifier", M::MODEL_IDENTIFIER),
                ("needsExecutionTool", "false"),
                ("completedIntegratorStepNotNeeded", "true"),
                ("canBeInstantiatedOnlyOncePerProcess", "false"),
                ("canNotUseMemoryManagementFunctions", "true"),
                ("canGetAndSetFMUstate", "true"),
                ("canSerializeFMUstate", "true"),
                ("providesDirectionalDerivative", "true"),
            ],
        );
    }
    empty(
        w,
        "CoSimulation",
        &[
            ("modelIdentifier", M::MODEL_IDENTIFIER),
            ("needsExecutionTool", "false"),
            ("canHandleVariableCommunicationStepSize", "true"),
            ("canInterpolateInputs", "false"),
            ("maxOutputDerivativeOrder", "0"),
            ("canRunAsynchronuously", "false"),
            ("canBeInstantiatedOnlyOncePerProcess", "false"),
            ("canNotUseMemoryManagementFunctions", "true"),
            ("canGetAndSetFMUstate", "true"),
            ("canSerializeFMUstate", "true"),
            ("providesDirectionalDerivative", "false"),
        ],
    );
}

pub(crate) fn write_units<M: Model>(w: &mut W) {
    let units = used_units::<M>();
    if !units.is_empty() {
        open(w, "UnitDefinitions", &[]);
        for unit in units {
            open(w, "Unit", &[("name", unit.name())]);
            let b = unit.base();
            let exps: Vec<(&str, String)> = [("kg", b.kg), ("m", b.m), ("s", b.s), ("rad", b.rad)]
                .into_iter()
                .filter(|(_, e)| *e != 0)
                .map(|(k, e)| (k, e.to_string()))
                .collect();
            let attrs: Vec<(&str, &str)> = exps.iter().map(|(k, v)| (*k, v.as_str())).collect();
            empty(w, "BaseUnit", &attrs);
            for (name, factor) in unit.display_units() {
                empty(w, "DisplayUnit", &[("name", name), ("factor", &real(*factor))]);
            }
            close(w, "Unit");
        }
        close(w, "UnitDefinitions");
    }
}

/// LogCategories and DefaultExperiment.
fn write_experiment(w: &mut W) {
    open(w, "LogCategories", &[]);
    for (name, description) in LOG_CATEGORIES {
        empty(w, "Category", &[("name", name), ("description", description)]);
    }
    close(w, "LogCategories");

    empty(
        w,
        "DefaultExperiment",
        &[
            ("startTime", &real(DEFAULT_START_TIME)),
            ("stopTime", &real(DEFAULT_STOP_TIME)),
            ("tolerance", &real(DEFAULT_TOLERANCE)),
            ("stepSize", &real(DEFAULT_STEP_SIZE)),
        ],
    );
}

fn write_variables<M: Model>(w: &mut W) {
    open(w, "ModelVariables", &[]);
    for (i, v) in M::VARIABLES.iter().enumerate() {
        let vr = value_reference(M::VARIABLES, i).to_string();
        open(
            w,
            "ScalarVariable",
            &[
                ("name", v.name),
                ("valueReference", &vr),
                ("description", v.description),
                ("causality", causality(v.causality)),
                ("variability", variability(v.variability)),
            ],
        );
        let attrs = variable_attributes::<M>(v);
        let attrs: Vec<(&str, &str)> = attrs.iter().map(|(k, s)| (*k, s.as_str())).collect();
        let type_name = v.base_type().name();
        empty(w, type_name, &attrs);
        close(w, "ScalarVariable");
    }
    close(w, "ModelVariables");
}

/// The attributes of a variable's type element (unit, start, bounds, derivative).
fn variable_attributes<M: Model>(v: &robot_arm_fmu::fmi::model::Variable<M>) -> Vec<(&'static str, String)> {
    let mut attrs: Vec<(&str, String)> = Vec::new();
    if let Some(unit) = v.unit {
        attrs.push(("unit", unit.name().to_string()));
        if let Some((display, _)) = unit.display_units().first() {
            attrs.push(("displayUnit", display.to_string()));
        }
    }
    match v.start {
        Some(Start::Real(x)) => attrs.push(("start", real(x))),
        Some(Start::Integer(i)) => attrs.push(("start", i.to_string())),
        Some(Start::Boolean(b)) => attrs.push(("start", b.to_string())),
        None => {}
    }
    // Integer bounds are whole numbers: written as integers.
    let bound = |x: f64| if v.is_real() { real(x) } else { format!("{}", x as i64) };
    if v.min.is_finite() {
        attrs.push(("min", bound(v.min)));
    }
    if v.max.is_finite() {
        attrs.push(("max", bound(v.max)));
    }
    if let Some(state) = v.derivative_of {
        attrs.push(("derivative", index_of::<M>(state).to_string()));
    }
    attrs
}

/// ModelStructure: Outputs, Derivatives (Model Exchange) and InitialUnknowns.
fn write_model_structure<M: Model>(w: &mut W) {
    let outputs: Vec<(usize, &'static [&'static str])> = M::VARIABLES
        .iter()
        .enumerate()
        .filter(|(_, v)| v.causality == Causality::Output)
        .map(|(i, v)| (i + 1, v.initial_dependencies))
        .collect();
    // Model Exchange: the state derivatives, and the states among the outputs.
    let derivatives: Vec<(usize, &'static [&'static str], &'static [&'static str])> = M::VARIABLES
        .iter()
        .enumerate()
        .filter(|(_, v)| v.derivative_of.is_some())
        .map(|(i, v)| (i + 1, v.dependencies, v.initial_dependencies))
        .collect();
    let is_state = |index: usize| {
        M::VARIABLES.iter().any(|v| v.derivative_of.is_some_and(|s| index_of::<M>(s) == index))
    };
    let list = |deps: &[&str]| {
        let mut indices: Vec<usize> = deps.iter().map(|d| index_of::<M>(d)).collect();
        indices.sort_unstable();
        let kinds = vec!["dependent"; indices.len()].join(" ");
        (indices.iter().map(usize::to_string).collect::<Vec<_>>().join(" "), kinds)
    };
    open(w, "ModelStructure", &[]);
    open(w, "Outputs", &[]);
    for (index, _) in &outputs {
        // Outputs come from the state reached by the last step: no direct feed-through. An
        // output that is a continuous state (Model Exchange) is that state.
        if is_state(*index) {
            let i = index.to_string();
            empty(w, "Unknown", &[("index", &i), ("dependencies", &i), ("dependenciesKind", "dependent")]);
        } else {
            empty(w, "Unknown", &[("index", &index.to_string()), ("dependencies", "")]);
        }
    }
    close(w, "Outputs");
    if !derivatives.is_empty() {
        open(w, "Derivatives", &[]);
        for (index, deps, _) in &derivatives {
            let (deps, kinds) = list(deps);
            empty(
                w,
                "Unknown",
                &[("index", &index.to_string()), ("dependencies", &deps), ("dependenciesKind", &kinds)],
            );
        }
        close(w, "Derivatives");
    }
    write_initial_unknowns::<M>(w, &outputs, &derivatives);
    close(w, "ModelStructure");
}

type Deps = &'static [&'static str];

fn write_initial_unknowns<M: Model>(
    w: &mut W,
    outputs: &[(usize, Deps)],
    derivatives: &[(usize, Deps, Deps)],
) {
    let mut initial: Vec<(usize, Deps)> = outputs.to_vec();
    initial.extend(derivatives.iter().map(|(i, _, init)| (*i, *init)));
    initial.sort_by_key(|(i, _)| *i);
    open(w, "InitialUnknowns", &[]);
    for (index, deps) in &initial {
        let mut indices: Vec<usize> = deps.iter().map(|d| index_of::<M>(d)).collect();
        indices.sort_unstable();
        let list = indices.iter().map(usize::to_string).collect::<Vec<_>>().join(" ");
        let kinds = vec!["dependent"; indices.len()].join(" ");
        empty(
            w,
            "Unknown",
            &[("index", &index.to_string()), ("dependencies", &list), ("dependenciesKind", &kinds)],
        );
    }
    close(w, "InitialUnknowns");
}
