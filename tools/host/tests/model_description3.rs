//! The FMI 3.0 modelDescription.xml of each package says what the declaration says: parsed back
//! with quick-xml, every declared variable is exactly one element of one FMI 3.0 variable, with
//! its start value, and ModelStructure names existing value references; the committed copies
//! under modelDescription/fmi3/ are current.

#![forbid(unsafe_code)]

use std::collections::{BTreeMap, HashMap, HashSet};

use quick_xml::Reader;
use quick_xml::escape::unescape;
use quick_xml::events::Event;
use robot_arm_fmu::fmi::fmi3::variables::EVENT_INDICATORS_NAME;
use robot_arm_fmu::fmi::model::{Causality, Model, Start};
use robot_arm_fmu::models::{FidcController, OftcController, TrajectoryGenerator, TwoLinkArm};
use robot_arm_host::model_description3::{Fmi3Interface, model_description3};

type Attributes = BTreeMap<String, String>;

/// (element name, attributes, the element's nesting depth) in document order.
fn elements(xml: &str) -> Vec<(String, Attributes, usize)> {
    let mut reader = Reader::from_str(xml);
    let mut out = Vec::new();
    let mut depth = 0;
    loop {
        let (e, opens) = match reader.read_event().expect("well-formed XML") {
            Event::Start(e) => (e, true),
            Event::Empty(e) => (e, false),
            Event::End(_) => {
                depth -= 1;
                continue;
            }
            Event::Eof => return out,
            _ => continue,
        };
        let attributes = e
            .attributes()
            .map(|a| {
                let a = a.expect("attribute");
                (a.key.into_inner().to_string(), unescape(&a.value).unwrap().into_owned())
            })
            .collect();
        out.push((e.name().into_inner().to_string(), attributes, depth));
        depth += usize::from(opens);
    }
}

/// One variable of ModelVariables as read back: its element, attributes and dimension.
struct ReadVariable {
    element: String,
    attributes: Attributes,
    size: Option<usize>,
}

/// The children of ModelVariables, each with the `start` of its `<Dimension>`.
fn model_variables(els: &[(String, Attributes, usize)]) -> Vec<ReadVariable> {
    let at = els.iter().position(|(n, _, _)| n == "ModelVariables").expect("ModelVariables");
    let depth = els[at].2 + 1;
    let mut out: Vec<ReadVariable> = Vec::new();
    for (name, attributes, d) in els[at + 1..].iter().take_while(|(_, _, d)| *d >= depth) {
        if *d == depth {
            out.push(ReadVariable { element: name.clone(), attributes: attributes.clone(), size: None });
        } else {
            assert_eq!(name, "Dimension");
            let last = out.last_mut().expect("a Dimension inside a variable");
            assert!(last.size.is_none(), "{}: one dimension", last.attributes["name"]);
            last.size = Some(attributes["start"].parse().unwrap());
        }
    }
    out
}

/// The declared name of element `k` (from 1) of the FMI 3.0 variable `name`: `q[2]` of `q`,
/// `der(q[2])` of `der(q)`.
fn element_name(name: &str, k: usize) -> String {
    match name.strip_prefix("der(").and_then(|inner| inner.strip_suffix(')')) {
        Some(inner) => format!("der({inner}[{k}])"),
        None => format!("{name}[{k}]"),
    }
}

fn start_text(start: Start) -> String {
    match start {
        Start::Real(x) => format!("{x:?}"),
        Start::Integer(i) => i.to_string(),
        Start::Boolean(b) => b.to_string(),
    }
}

/// Every declared variable is one element of exactly one FMI 3.0 variable, with its start
/// value and the causality of its declaration; returns the read variables by value reference.
fn check_elements<M: Model>(variables: &[ReadVariable]) -> HashMap<u32, &ReadVariable> {
    let declared: HashMap<&str, usize> = M::VARIABLES.iter().enumerate().map(|(i, v)| (v.name, i)).collect();
    let mut seen = vec![0; M::VARIABLES.len()];
    for v in variables.iter().filter(|v| !matches!(v.element.as_str(), "Clock")) {
        let name = &v.attributes["name"];
        let starts: Vec<&str> = v.attributes.get("start").map_or(vec![], |s| s.split(' ').collect());
        let names: Vec<String> = match v.size {
            Some(n) => (1..=n).map(|k| element_name(name, k)).collect(),
            None => vec![name.clone()],
        };
        for (k, element) in names.iter().enumerate() {
            let Some(&i) = declared.get(element.as_str()) else {
                // beside the declaration: the independent variable and the event indicators only
                assert!(matches!(name.as_str(), "time" | EVENT_INDICATORS_NAME), "{element} is not declared");
                continue;
            };
            seen[i] += 1;
            let d = &M::VARIABLES[i];
            assert_eq!(v.attributes["causality"], causality_name(d.causality), "{element}");
            match d.start {
                Some(start) => {
                    assert_eq!(starts.get(k).copied(), Some(start_text(start).as_str()), "{element}")
                }
                None => assert!(starts.is_empty(), "{element} has no start"),
            }
        }
        if !starts.is_empty() {
            assert_eq!(starts.len(), names.len(), "{name}: one start per element");
        }
    }
    for (i, count) in seen.iter().enumerate() {
        assert_eq!(
            *count,
            1,
            "{}: {} is an element of {count} FMI 3.0 variables",
            M::MODEL_IDENTIFIER,
            M::VARIABLES[i].name
        );
    }
    let mut by_vr = HashMap::new();
    for v in variables {
        let vr: u32 = v.attributes["valueReference"].parse().unwrap();
        assert!(by_vr.insert(vr, v).is_none(), "value reference {vr} is unique");
    }
    let names: HashSet<&String> = variables.iter().map(|v| &v.attributes["name"]).collect();
    assert_eq!(names.len(), variables.len(), "names are unique");
    by_vr
}

fn causality_name(c: Causality) -> &'static str {
    match c {
        Causality::Parameter => "parameter",
        Causality::Input => "input",
        Causality::Output => "output",
        Causality::Local => "local",
    }
}

/// ModelStructure names variables that exist; Outputs are exactly the outputs; Model Exchange's
/// state derivatives give the declared state order.
fn check_model_structure<M: Model>(
    els: &[(String, Attributes, usize)],
    by_vr: &HashMap<u32, &ReadVariable>,
    interface: Fmi3Interface,
) {
    let unknowns = |element: &str| -> Vec<&Attributes> {
        els.iter().filter(|(n, _, _)| n == element).map(|(_, a, _)| a).collect()
    };
    let vr = |a: &Attributes| -> u32 { a["valueReference"].parse().unwrap() };
    for element in ["Output", "ContinuousStateDerivative", "InitialUnknown", "EventIndicator"] {
        for u in unknowns(element) {
            assert!(by_vr.contains_key(&vr(u)), "{element} {}", vr(u));
            for d in u.get("dependencies").map_or("", |s| s.as_str()).split_whitespace() {
                assert!(by_vr.contains_key(&d.parse().unwrap()), "{element} {} depends on {d}", vr(u));
            }
        }
    }
    let outputs: HashSet<u32> = unknowns("Output").into_iter().map(vr).collect();
    let declared: HashSet<u32> =
        by_vr.iter().filter(|(_, v)| v.attributes["causality"] == "output").map(|(k, _)| *k).collect();
    assert_eq!(outputs, declared);
    let me = (interface == Fmi3Interface::CoSimulation).then_some(M::MODEL_EXCHANGE).flatten();
    let mut states: Vec<String> = Vec::new();
    for u in unknowns("ContinuousStateDerivative") {
        let derivative = by_vr[&vr(u)];
        let state = by_vr[&derivative.attributes["derivative"].parse().unwrap()];
        let n = state.size.unwrap_or(1);
        assert_eq!(derivative.size.unwrap_or(1), n);
        states.extend((1..=n).map(|k| element_name(&state.attributes["name"], k)));
    }
    let expected: Vec<String> = me.map_or(vec![], |me| me.states.iter().map(|s| s.to_string()).collect());
    assert_eq!(states, expected, "{}: continuous states in declared order", M::MODEL_IDENTIFIER);
    let indicators: usize = unknowns("EventIndicator").iter().map(|u| by_vr[&vr(u)].size.unwrap_or(1)).sum();
    assert_eq!(indicators, me.map_or(0, |me| me.event_indicators.len()));
    if interface == Fmi3Interface::ScheduledExecution {
        assert!(unknowns("InitialUnknown").is_empty(), "clocked outputs are no initial unknowns");
    }
}

fn check_xml<M: Model>(interface: Fmi3Interface) {
    let xml = model_description3::<M>(interface);
    let els = elements(&xml);
    let root = &els[0].1;
    assert_eq!((els[0].0.as_str(), root["fmiVersion"].as_str()), ("fmiModelDescription", "3.0"));
    assert_eq!(root["instantiationToken"], robot_arm_fmu::fmi::fmi3::variables::instantiation_token::<M>());
    let interfaces: Vec<&str> = els
        .iter()
        .filter(|(n, _, _)| matches!(n.as_str(), "ModelExchange" | "CoSimulation" | "ScheduledExecution"))
        .map(|(n, a, _)| {
            assert_eq!(a["modelIdentifier"], M::MODEL_IDENTIFIER);
            n.as_str()
        })
        .collect();
    let expected: &[&str] = match (interface, M::MODEL_EXCHANGE.is_some()) {
        (Fmi3Interface::CoSimulation, true) => &["ModelExchange", "CoSimulation"],
        (Fmi3Interface::CoSimulation, false) => &["CoSimulation"],
        (Fmi3Interface::ScheduledExecution, _) => &["ScheduledExecution"],
    };
    assert_eq!(interfaces, expected);
    let variables = model_variables(&els);
    let time = &variables[0].attributes;
    assert_eq!((time["name"].as_str(), time["valueReference"].as_str()), ("time", "0"));
    assert_eq!(time["causality"], "independent");
    let by_vr = check_elements::<M>(&variables);
    check_model_structure::<M>(&els, &by_vr, interface);
    check_clock::<M>(&variables, interface);
}

/// Scheduled Execution: one clock, and every input and output clocked by it; none elsewhere.
fn check_clock<M: Model>(variables: &[ReadVariable], interface: Fmi3Interface) {
    let clocks: Vec<&ReadVariable> = variables.iter().filter(|v| v.element == "Clock").collect();
    if interface == Fmi3Interface::CoSimulation {
        assert!(clocks.is_empty());
        assert!(variables.iter().all(|v| !v.attributes.contains_key("clocks")));
        return;
    }
    assert_eq!(clocks.len(), 1);
    let clock = &clocks[0].attributes;
    let se = M::SCHEDULED_EXECUTION.unwrap();
    assert_eq!(clock["intervalVariability"], "constant");
    assert_eq!(clock["intervalDecimal"].parse::<f64>().unwrap(), se.interval);
    for v in variables {
        let connected =
            matches!(v.attributes["causality"].as_str(), "input" | "output") && v.element != "Clock";
        assert_eq!(
            v.attributes.get("clocks"),
            connected.then_some(&clock["valueReference"]),
            "{}",
            v.attributes["name"]
        );
    }
}

/// modelDescription/fmi3/<stem>.xml is the committed copy of the generated XML, for review.
/// `UPDATE_SNAPSHOTS=1 cargo test -p robot_arm_host --test model_description3` rewrites it.
fn check_snapshot<M: Model>(interface: Fmi3Interface) {
    let dir = format!("{}/../../modelDescription/fmi3", env!("CARGO_MANIFEST_DIR"));
    let path = format!("{dir}/{}.xml", interface.stem::<M>());
    let generated = model_description3::<M>(interface);
    if std::env::var_os("UPDATE_SNAPSHOTS").is_some() {
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(&path, &generated).unwrap();
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed == generated,
        "{path} is stale: run `UPDATE_SNAPSHOTS=1 cargo test -p robot_arm_host --test model_description3`"
    );
}

macro_rules! model_tests {
    ($module:ident, $model:ty) => {
        mod $module {
            use super::*;
            #[test]
            fn xml_says_what_the_declaration_says() {
                for interface in Fmi3Interface::of::<$model>() {
                    check_xml::<$model>(interface)
                }
            }
            #[test]
            fn committed_model_description_is_current() {
                for interface in Fmi3Interface::of::<$model>() {
                    check_snapshot::<$model>(interface)
                }
            }
        }
    };
}

model_tests!(two_link_arm, TwoLinkArm);
model_tests!(oftc_controller, OftcController);
model_tests!(fidc_controller, FidcController);
model_tests!(trajectory_generator, TrajectoryGenerator);

#[test]
fn the_six_packages_of_the_contract() {
    let stems: Vec<String> = [
        Fmi3Interface::of::<TwoLinkArm>().iter().map(|i| i.stem::<TwoLinkArm>()).collect::<Vec<_>>(),
        Fmi3Interface::of::<OftcController>().iter().map(|i| i.stem::<OftcController>()).collect(),
        Fmi3Interface::of::<FidcController>().iter().map(|i| i.stem::<FidcController>()).collect(),
        Fmi3Interface::of::<TrajectoryGenerator>().iter().map(|i| i.stem::<TrajectoryGenerator>()).collect(),
    ]
    .concat();
    let expected = [
        "TwoLinkArm",
        "OftcController",
        "OftcControllerSE",
        "FidcController",
        "FidcControllerSE",
        "TrajectoryGenerator",
    ];
    assert_eq!(stems, expected);
    let committed: HashSet<String> =
        std::fs::read_dir(format!("{}/../../modelDescription/fmi3", env!("CARGO_MANIFEST_DIR")))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
    let generated: HashSet<String> = expected.iter().map(|s| format!("{s}.xml")).collect();
    assert_eq!(committed, generated, "modelDescription/fmi3 holds exactly the generated descriptions");
}
