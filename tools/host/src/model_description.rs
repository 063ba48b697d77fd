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
fn real(x: f64) -> String {
    format!("{x:?}")
}

fn causality(c: Causality) -> &'static str {
    match c {
        Causality::Parameter => "parameter",
        Causality::Input => "input",
        Causality::Output => "output",
        Causality::Local => "local",
    }
}

fn variability(v: Variability) -> &'static str {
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

type W = Writer<Vec<u8>>;

fn empty(w: &mut W, name: &str, attributes: &[(&str, &str)]) {
    let mut e = BytesStart::new(name);
    for (k, v) in attributes {
        e.push_attribute((*k, *v));
    }
    w.write_event(Event::Empty(e)).expect("writing to memory");
}

fn open(w: &mut W, name: &str, attributes: &[(&str, &str)]) {
    let mut e = BytesStart::new(name);
    for (k, v) in attributes {
        e.push_attribute((*k, *v));
    }
    w.write_event(Event::Start(e)).expect("writing to memory");
}

fn close(w: &mut W, name: &str) {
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
    let guid = guid::<M>();
    // one workspace version: the host crate's is the product crate's
    let tool = concat!("robot_arm_fmu ", env!("CARGO_PKG_VERSION"));
    open(
        &mut w,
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
            &mut w,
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
        &mut w,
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

    let units = used_units::<M>();
    if !units.is_empty() {
        open(&mut w, "UnitDefinitions", &[]);
        for unit in units {
            open(&mut w, "Unit", &[("name", unit.name())]);
            let b = unit.base();
            let exps: Vec<(&str, String)> = [("kg", b.kg), ("m", b.m), ("s", b.s), ("rad", b.rad)]
                .into_iter()
                .filter(|(_, e)| *e != 0)
                .map(|(k, e)| (k, e.to_string()))
                .collect();
            let attrs: Vec<(&str, &str)> = exps.iter().map(|(k, v)| (*k, v.as_str())).collect();
            empty(&mut w, "BaseUnit", &attrs);
            for (name, factor) in unit.display_units() {
                empty(&mut w, "DisplayUnit", &[("name", name), ("factor", &real(*factor))]);
            }
            close(&mut w, "Unit");
        }
        close(&mut w, "UnitDefinitions");
    }

    open(&mut w, "LogCategories", &[]);
    for (name, description) in LOG_CATEGORIES {
        empty(&mut w, "Category", &[("name", name), ("description", description)]);
    }
    close(&mut w, "LogCategories");

    empty(
        &mut w,
        "DefaultExperiment",
        &[
            ("startTime", &real(DEFAULT_START_TIME)),
            ("stopTime", &real(DEFAULT_STOP_TIME)),
            ("tolerance", &real(DEFAULT_TOLERANCE)),
            ("stepSize", &real(DEFAULT_STEP_SIZE)),
        ],
    );

    open(&mut w, "ModelVariables", &[]);
    for (i, v) in M::VARIABLES.iter().enumerate() {
        let vr = value_reference(M::VARIABLES, i).to_string();
        open(
            &mut w,
            "ScalarVariable",
            &[
                ("name", v.name),
                ("valueReference", &vr),
                ("description", v.description),
                ("causality", causality(v.causality)),
                ("variability", variability(v.variability)),
            ],
        );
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
        let attrs: Vec<(&str, &str)> = attrs.iter().map(|(k, s)| (*k, s.as_str())).collect();
        let type_name = v.base_type().name();
        empty(&mut w, type_name, &attrs);
        close(&mut w, "ScalarVariable");
    }
    close(&mut w, "ModelVariables");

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
    open(&mut w, "ModelStructure", &[]);
    open(&mut w, "Outputs", &[]);
    for (index, _) in &outputs {
        // Outputs come from the state reached by the last step: no direct feed-through. An
        // output that is a continuous state (Model Exchange) is that state.
        if is_state(*index) {
            let i = index.to_string();
            empty(
                &mut w,
                "Unknown",
                &[("index", &i), ("dependencies", &i), ("dependenciesKind", "dependent")],
            );
        } else {
            empty(&mut w, "Unknown", &[("index", &index.to_string()), ("dependencies", "")]);
        }
    }
    close(&mut w, "Outputs");
    if !derivatives.is_empty() {
        open(&mut w, "Derivatives", &[]);
        for (index, deps, _) in &derivatives {
            let (deps, kinds) = list(deps);
            empty(
                &mut w,
                "Unknown",
                &[("index", &index.to_string()), ("dependencies", &deps), ("dependenciesKind", &kinds)],
            );
        }
        close(&mut w, "Derivatives");
    }
    let mut initial: Vec<(usize, &'static [&'static str])> = outputs.clone();
    initial.extend(derivatives.iter().map(|(i, _, init)| (*i, *init)));
    initial.sort_by_key(|(i, _)| *i);
    open(&mut w, "InitialUnknowns", &[]);
    for (index, deps) in &initial {
        let mut indices: Vec<usize> = deps.iter().map(|d| index_of::<M>(d)).collect();
        indices.sort_unstable();
        let list = indices.iter().map(usize::to_string).collect::<Vec<_>>().join(" ");
        let kinds = vec!["dependent"; indices.len()].join(" ");
        empty(
            &mut w,
            "Unknown",
            &[("index", &index.to_string()), ("dependencies", &list), ("dependenciesKind", &kinds)],
        );
    }
    close(&mut w, "InitialUnknowns");
    close(&mut w, "ModelStructure");
    close(&mut w, "fmiModelDescription");
    let mut text = String::from_utf8(w.into_inner()).expect("XML is UTF-8");
    text.push('\n');
    text
}
