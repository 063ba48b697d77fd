//! FMI 3.0 modelDescription.xml, written with quick-xml from the same declaration as the FMI 2.0
//! one, through its FMI 3.0 view (`robot_arm_fmu::fmi::fmi3::variables`): arrays, value
//! references, the instantiation token and Scheduled Execution's clock. The same binary serves
//! both versions, so nothing here may say what the declaration does not.

#![forbid(unsafe_code)]

use quick_xml::Writer;
use quick_xml::events::{BytesDecl, Event};

use robot_arm_fmu::fmi::LOG_CATEGORIES;
use robot_arm_fmu::fmi::fmi3::variables::{
    EVENT_INDICATORS_NAME, Fmi3Variable, SAMPLE_CLOCK_NAME, TIME_VALUE_REFERENCE,
    event_indicators_value_reference, fmi3_variables, instantiation_token, sample_clock_value_reference,
    type_name,
};
use robot_arm_fmu::fmi::model::{Causality, Model, SeDeclaration, Start};

use crate::model_description::{
    DEFAULT_START_TIME, DEFAULT_STEP_SIZE, DEFAULT_STOP_TIME, DEFAULT_TOLERANCE, W, causality, close, empty,
    open, real, variability, write_units,
};

/// Which FMI 3.0 package of a model a description is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fmi3Interface {
    /// Co-Simulation, and Model Exchange where the model declares it.
    CoSimulation,
    /// Scheduled Execution only: the sampled controller as one clocked model partition.
    ScheduledExecution,
}

impl Fmi3Interface {
    /// The packages of `M`: Co-Simulation always, Scheduled Execution where declared.
    pub fn of<M: Model>() -> Vec<Fmi3Interface> {
        let mut all = vec![Fmi3Interface::CoSimulation];
        if M::SCHEDULED_EXECUTION.is_some() {
            all.push(Fmi3Interface::ScheduledExecution);
        }
        all
    }

    /// The file stem of the package and of its committed XML: `OftcController`, `OftcControllerSE`.
    pub fn stem<M: Model>(self) -> String {
        match self {
            Fmi3Interface::CoSimulation => M::MODEL_IDENTIFIER.to_string(),
            Fmi3Interface::ScheduledExecution => format!("{}SE", M::MODEL_IDENTIFIER),
        }
    }

    /// The Scheduled Execution declaration this description is written for, if any.
    fn scheduled<M: Model>(self) -> Option<SeDeclaration> {
        match self {
            Fmi3Interface::CoSimulation => None,
            Fmi3Interface::ScheduledExecution => Some(
                M::SCHEDULED_EXECUTION
                    .unwrap_or_else(|| panic!("{} declares no Scheduled Execution", M::MODEL_IDENTIFIER)),
            ),
        }
    }

    /// Model Exchange is offered beside Co-Simulation where the model implements it.
    fn model_exchange<M: Model>(self) -> bool {
        self == Fmi3Interface::CoSimulation && M::MODEL_EXCHANGE.is_some()
    }
}

/// The FMI 3.0 variables of `M` and, for each declared variable, the value reference of the
/// FMI 3.0 variable it is an element of.
struct Layout {
    variables: Vec<Fmi3Variable>,
    value_reference_of: Vec<u32>,
}

impl Layout {
    fn of<M: Model>() -> Layout {
        let variables = fmi3_variables::<M>();
        let mut value_reference_of = vec![0; M::VARIABLES.len()];
        for v in &variables {
            for &e in &v.elements {
                value_reference_of[e] = v.value_reference;
            }
        }
        Layout { variables, value_reference_of }
    }

    /// The value reference of the FMI 3.0 variable holding the declared variable `name`.
    fn value_reference<M: Model>(&self, name: &str) -> u32 {
        let index = M::VARIABLES.iter().position(|v| v.name == name).unwrap_or_else(|| {
            panic!("{}: reference to undeclared variable \"{name}\"", M::MODEL_IDENTIFIER)
        });
        self.value_reference_of[index]
    }

    /// Element-level dependencies mapped to their FMI 3.0 variables, sorted, each once.
    fn dependencies<M: Model>(&self, names: &[&str]) -> Vec<u32> {
        let mut vrs: Vec<u32> = names.iter().map(|n| self.value_reference::<M>(n)).collect();
        vrs.sort_unstable();
        vrs.dedup();
        vrs
    }

    /// The value reference of the state a derivative array is the derivative of: element k of
    /// the derivative must be the derivative of element k of one state array.
    fn state_of<M: Model>(&self, derivative: &Fmi3Variable) -> Option<u32> {
        let states: Vec<&str> =
            derivative.elements.iter().filter_map(|&e| M::VARIABLES[e].derivative_of).collect();
        if states.is_empty() {
            return None;
        }
        let vr = self.value_reference::<M>(states[0]);
        let state = self.variables.iter().find(|v| v.value_reference == vr).expect("a declared state");
        let in_order = states.len() == derivative.len()
            && state.elements.iter().zip(&states).all(|(&e, s)| M::VARIABLES[e].name == *s);
        assert!(in_order, "{}: {} is not the derivative of one array", M::MODEL_IDENTIFIER, derivative.name);
        Some(vr)
    }
}

pub fn model_description3<M: Model>(interface: Fmi3Interface) -> String {
    let layout = Layout::of::<M>();
    let mut w = Writer::new_with_indent(Vec::new(), b' ', 2);
    w.write_event(Event::Decl(BytesDecl::new("1.0", Some("UTF-8"), None))).expect("writing to memory");
    write_header::<M>(&mut w, interface);
    write_units::<M>(&mut w);
    write_experiment::<M>(&mut w, interface);
    write_variables::<M>(&mut w, &layout, interface);
    write_model_structure::<M>(&mut w, &layout, interface);
    close(&mut w, "fmiModelDescription");
    let mut text = String::from_utf8(w.into_inner()).expect("XML is UTF-8");
    text.push('\n');
    text
}

/// Capabilities every interface of every FMU declares alike.
const COMMON_CAPABILITIES: [(&str, &str); 3] = [
    ("needsExecutionTool", "false"),
    ("canBeInstantiatedOnlyOncePerProcess", "false"),
    ("canGetAndSetFMUState", "true"),
];

/// The root element's attributes and the interface elements with their capability flags.
fn write_header<M: Model>(w: &mut W, interface: Fmi3Interface) {
    let token = instantiation_token::<M>();
    // one workspace version: the host crate's is the product crate's
    let tool = concat!("robot_arm_fmu ", env!("CARGO_PKG_VERSION"));
    open(
        w,
        "fmiModelDescription",
        &[
            ("fmiVersion", "3.0"),
            ("modelName", M::MODEL_IDENTIFIER),
            ("instantiationToken", &token),
            ("description", M::DESCRIPTION),
            ("version", env!("CARGO_PKG_VERSION")),
            ("generationTool", tool),
            ("variableNamingConvention", "structured"),
        ],
    );
    let interface_element = |w: &mut W, name: &str, derivatives: &str, specific: &[(&str, &str)]| {
        let mut attributes = vec![("modelIdentifier", M::MODEL_IDENTIFIER)];
        attributes.extend(COMMON_CAPABILITIES);
        attributes.extend([
            ("canSerializeFMUState", "true"),
            ("providesDirectionalDerivatives", derivatives),
            ("providesAdjointDerivatives", derivatives),
            ("providesPerElementDependencies", "false"),
        ]);
        attributes.extend(specific);
        empty(w, name, &attributes);
    };
    if interface.model_exchange::<M>() {
        interface_element(
            w,
            "ModelExchange",
            "true",
            &[("needsCompletedIntegratorStep", "false"), ("providesEvaluateDiscreteStates", "false")],
        );
    }
    match interface {
        Fmi3Interface::CoSimulation => interface_element(
            w,
            "CoSimulation",
            "false",
            &[
                ("canHandleVariableCommunicationStepSize", "true"),
                ("maxOutputDerivativeOrder", "0"),
                ("providesIntermediateUpdate", "false"),
                ("mightReturnEarlyFromDoStep", "false"),
                ("canReturnEarlyAfterIntermediateUpdate", "false"),
                ("hasEventMode", "false"),
                ("providesEvaluateDiscreteStates", "false"),
            ],
        ),
        Fmi3Interface::ScheduledExecution => interface_element(w, "ScheduledExecution", "false", &[]),
    }
}

/// LogCategories (the FMI 2.0 layer's categories; the FMI 3.0 layer logs the same, and its
/// statuses are named fmi3*) and DefaultExperiment (Scheduled Execution's step is the clock's).
fn write_experiment<M: Model>(w: &mut W, interface: Fmi3Interface) {
    open(w, "LogCategories", &[]);
    for (name, description) in LOG_CATEGORIES {
        empty(w, "Category", &[("name", name), ("description", &description.replace("fmi2", "fmi3"))]);
    }
    close(w, "LogCategories");
    let step = interface.scheduled::<M>().map_or(DEFAULT_STEP_SIZE, |se| se.interval);
    empty(
        w,
        "DefaultExperiment",
        &[
            ("startTime", &real(DEFAULT_START_TIME)),
            ("stopTime", &real(DEFAULT_STOP_TIME)),
            ("tolerance", &real(DEFAULT_TOLERANCE)),
            ("stepSize", &real(step)),
        ],
    );
}

/// `time`, the declared variables as FMI 3.0 variables, then Model Exchange's event indicators
/// or Scheduled Execution's clock.
fn write_variables<M: Model>(w: &mut W, layout: &Layout, interface: Fmi3Interface) {
    open(w, "ModelVariables", &[]);
    let time_vr = TIME_VALUE_REFERENCE.to_string();
    empty(
        w,
        "Float64",
        &[
            ("name", "time"),
            ("valueReference", &time_vr),
            ("description", "Simulation time"),
            ("causality", "independent"),
            ("variability", "continuous"),
        ],
    );
    for v in &layout.variables {
        let attributes = variable_attributes::<M>(v, layout, interface);
        let attributes: Vec<(&str, &str)> = attributes.iter().map(|(k, s)| (*k, s.as_str())).collect();
        let element = type_name(v.declaration::<M>().base_type());
        write_variable(w, element, &attributes, v.is_array.then_some(v.len()));
    }
    if interface.model_exchange::<M>() {
        write_event_indicators::<M>(w);
    }
    if let Some(se) = interface.scheduled::<M>() {
        let vr = sample_clock_value_reference::<M>().to_string();
        let description = format!(
            "Periodic input clock of the model partition: each tick at t0 + k·{} s samples the inputs and computes tau held to the next tick",
            real(se.interval)
        );
        empty(
            w,
            "Clock",
            &[
                ("name", SAMPLE_CLOCK_NAME),
                ("valueReference", &vr),
                ("description", &description),
                ("causality", "input"),
                ("variability", "discrete"),
                ("intervalVariability", "constant"),
                ("intervalDecimal", &real(se.interval)),
            ],
        );
    }
    close(w, "ModelVariables");
}

/// One variable element, with `<Dimension start="n"/>` for an array.
fn write_variable(w: &mut W, element: &str, attributes: &[(&str, &str)], dimension: Option<usize>) {
    match dimension {
        None => empty(w, element, attributes),
        Some(n) => {
            open(w, element, attributes);
            empty(w, "Dimension", &[("start", &n.to_string())]);
            close(w, element);
        }
    }
}

/// The event indicators of Model Exchange as one local array `z`, in the order of the declaration.
fn write_event_indicators<M: Model>(w: &mut W) {
    let me = M::MODEL_EXCHANGE.expect("a Model Exchange model");
    let names: Vec<&str> = me.event_indicators.iter().map(|(name, _)| *name).collect();
    let description =
        format!("Event indicators (Model Exchange), as fmi3GetEventIndicators: {}", names.join("; "));
    let vr = event_indicators_value_reference::<M>().to_string();
    let attributes = [
        ("name", EVENT_INDICATORS_NAME),
        ("valueReference", vr.as_str()),
        ("description", description.as_str()),
        ("causality", "local"),
        ("variability", "continuous"),
        ("initial", "calculated"),
    ];
    write_variable(w, "Float64", &attributes, Some(me.event_indicators.len()));
}

/// One description for an array: the elements' own where they differ.
fn description<M: Model>(v: &Fmi3Variable) -> String {
    let first = v.declaration::<M>().description;
    if v.elements.iter().all(|&e| M::VARIABLES[e].description == first) {
        return first.to_string();
    }
    let parts: Vec<String> = v
        .elements
        .iter()
        .map(|&e| format!("{}: {}", M::VARIABLES[e].name, M::VARIABLES[e].description))
        .collect();
    parts.join("; ")
}

/// The start values of the elements, space-separated; `None` where none is declared.
fn start_values<M: Model>(v: &Fmi3Variable) -> Option<String> {
    let values: Option<Vec<String>> = v
        .elements
        .iter()
        .map(|&e| match M::VARIABLES[e].start? {
            Start::Real(x) => Some(real(x)),
            Start::Integer(i) => Some(i.to_string()),
            Start::Boolean(b) => Some(b.to_string()),
        })
        .collect();
    values.map(|list| list.join(" "))
}

/// The attributes of one FMI 3.0 variable element.
fn variable_attributes<M: Model>(
    v: &Fmi3Variable,
    layout: &Layout,
    interface: Fmi3Interface,
) -> Vec<(&'static str, String)> {
    let d = v.declaration::<M>();
    let clocked =
        interface.scheduled::<M>().is_some() && matches!(d.causality, Causality::Input | Causality::Output);
    // clocked variables change only at clock ticks: discrete-time
    let variability_name = if clocked { "discrete" } else { variability(d.variability) };
    let mut attrs: Vec<(&'static str, String)> = vec![
        ("name", v.name.clone()),
        ("valueReference", v.value_reference.to_string()),
        ("description", description::<M>(v)),
        ("causality", causality(d.causality).to_string()),
        ("variability", variability_name.to_string()),
    ];
    if clocked {
        attrs.push(("clocks", sample_clock_value_reference::<M>().to_string()));
    }
    match d.causality {
        Causality::Parameter => attrs.push(("initial", "exact".into())),
        Causality::Output | Causality::Local => attrs.push(("initial", "calculated".into())),
        Causality::Input => {} // an input's start is exact: no other initial is allowed
    }
    if let Some(unit) = d.unit {
        attrs.push(("unit", unit.name().to_string()));
        if let Some((display, _)) = unit.display_units().first() {
            attrs.push(("displayUnit", display.to_string()));
        }
    }
    if let Some(start) = start_values::<M>(v) {
        attrs.push(("start", start));
    }
    // Integer bounds are whole numbers: written as integers.
    let bound = |x: f64| if d.is_real() { real(x) } else { format!("{}", x as i64) };
    if d.min.is_finite() {
        attrs.push(("min", bound(d.min)));
    }
    if d.max.is_finite() {
        attrs.push(("max", bound(d.max)));
    }
    if let Some(state) = layout.state_of::<M>(v) {
        attrs.push(("derivative", state.to_string()));
    }
    attrs
}

/// One `<Output>`, `<ContinuousStateDerivative>`, … element; `None`: depends on every known.
fn write_unknown(w: &mut W, element: &str, value_reference: u32, dependencies: Option<&[u32]>) {
    let vr = value_reference.to_string();
    let mut attributes = vec![("valueReference", vr)];
    if let Some(deps) = dependencies {
        let list: Vec<String> = deps.iter().map(u32::to_string).collect();
        attributes.push(("dependencies", list.join(" ")));
        if !deps.is_empty() {
            attributes.push(("dependenciesKind", vec!["dependent"; deps.len()].join(" ")));
        }
    }
    let attributes: Vec<(&str, &str)> = attributes.iter().map(|(k, v)| (*k, v.as_str())).collect();
    empty(w, element, &attributes);
}

/// ModelStructure: Outputs, ContinuousStateDerivatives and EventIndicators (Model Exchange),
/// InitialUnknowns.
fn write_model_structure<M: Model>(w: &mut W, layout: &Layout, interface: Fmi3Interface) {
    let of_causality =
        |c: Causality| layout.variables.iter().filter(move |v| v.declaration::<M>().causality == c);
    let derivatives: Vec<&Fmi3Variable> = if interface.model_exchange::<M>() {
        layout.variables.iter().filter(|v| layout.state_of::<M>(v).is_some()).collect()
    } else {
        Vec::new()
    };
    let is_state = |vr: u32| derivatives.iter().any(|d| layout.state_of::<M>(d) == Some(vr));
    open(w, "ModelStructure", &[]);
    for output in of_causality(Causality::Output) {
        let vr = output.value_reference;
        match interface {
            // A clocked output is computed in the activation from the inputs sampled for it.
            Fmi3Interface::ScheduledExecution => write_unknown(w, "Output", vr, None),
            // Outputs come from the state reached by the last step: no direct feed-through. An
            // output that is a continuous state (Model Exchange) is that state.
            Fmi3Interface::CoSimulation if is_state(vr) => write_unknown(w, "Output", vr, Some(&[vr])),
            Fmi3Interface::CoSimulation => write_unknown(w, "Output", vr, Some(&[])),
        }
    }
    for derivative in &derivatives {
        let names: Vec<&str> =
            derivative.elements.iter().flat_map(|&e| M::VARIABLES[e].dependencies.iter().copied()).collect();
        let deps = layout.dependencies::<M>(&names);
        write_unknown(w, "ContinuousStateDerivative", derivative.value_reference, Some(&deps));
    }
    // Clocked outputs are no initial unknowns: they are first computed at the first tick.
    if interface == Fmi3Interface::CoSimulation {
        let mut initial: Vec<&Fmi3Variable> =
            of_causality(Causality::Output).chain(derivatives.iter().copied()).collect();
        initial.sort_by_key(|v| v.value_reference);
        for unknown in initial {
            let names: Vec<&str> = unknown
                .elements
                .iter()
                .flat_map(|&e| M::VARIABLES[e].initial_dependencies.iter().copied())
                .collect();
            let deps = layout.dependencies::<M>(&names);
            write_unknown(w, "InitialUnknown", unknown.value_reference, Some(&deps));
        }
    }
    if interface.model_exchange::<M>() {
        write_unknown(w, "EventIndicator", event_indicators_value_reference::<M>(), None);
    }
    close(w, "ModelStructure");
}
