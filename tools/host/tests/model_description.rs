//! The declaration of each FMU is consistent, and modelDescription.xml says exactly what
//! the declaration says (parsed back with quick-xml, not compared as text only).

#![forbid(unsafe_code)]

use std::collections::{BTreeMap, HashSet};

use quick_xml::Reader;
use quick_xml::escape::unescape;
use quick_xml::events::Event;
use robot_arm_fmu::fmi::model::{Access, Causality, Model, Start, value_reference, with_start_values};
use robot_arm_fmu::models::{FidcController, OftcController, TrajectoryGenerator, TwoLinkArm};
use robot_arm_host::model_description::model_description;

type Attributes = BTreeMap<String, String>;

/// (element name, attributes) of every element, in document order.
fn elements(xml: &str) -> Vec<(String, Attributes)> {
    let mut reader = Reader::from_str(xml);
    let mut out = Vec::new();
    loop {
        match reader.read_event().expect("well-formed XML") {
            Event::Start(e) | Event::Empty(e) => {
                let attributes = e
                    .attributes()
                    .map(|a| {
                        let a = a.expect("attribute");
                        (a.key.into_inner().to_string(), unescape(&a.value).unwrap().into_owned())
                    })
                    .collect();
                out.push((e.name().into_inner().to_string(), attributes));
            }
            Event::Eof => break,
            _ => {}
        }
    }
    out
}

fn check_declaration<M: Model>() {
    let vars = M::VARIABLES;
    let names: HashSet<&str> = vars.iter().map(|v| v.name).collect();
    assert_eq!(names.len(), vars.len(), "{}: duplicate names", M::MODEL_IDENTIFIER);
    let model = with_start_values::<M>();
    for (i, v) in vars.iter().enumerate() {
        assert!(!v.description.is_empty(), "{} has no description", v.name);
        match v.causality {
            Causality::Output | Causality::Local => {
                assert!(v.start.is_none(), "output {} must be calculated", v.name)
            }
            _ => assert!(v.start.is_some(), "{} needs a start value", v.name),
        }
        if let Some(Start::Real(x)) = v.start {
            assert!(v.min <= x && x <= v.max, "{}: start {x} outside [{}, {}]", v.name, v.min, v.max);
        }
        // The accessors read back what the start value put there.
        match (&v.access, v.start) {
            (Access::Real { get, .. }, Some(Start::Real(x))) => assert_eq!(get(&model), x, "{}", v.name),
            (Access::Integer { get, .. }, Some(Start::Integer(x))) => {
                assert_eq!(get(&model), x, "{}", v.name)
            }
            (Access::Boolean { get, .. }, Some(Start::Boolean(b))) => {
                assert_eq!(get(&model), b, "{}", v.name)
            }
            _ => {}
        }
        let unique: HashSet<&&str> = v.initial_dependencies.iter().collect();
        assert_eq!(unique.len(), v.initial_dependencies.len(), "{}: a dependency is listed twice", v.name);
        for dep in v.initial_dependencies {
            let d = vars
                .iter()
                .find(|w| w.name == *dep)
                .unwrap_or_else(|| panic!("{}: unknown dependency {dep}", v.name));
            assert_ne!(d.causality, Causality::Output, "{} depends on output {dep}", v.name);
        }
        let vr = value_reference(vars, i);
        let same_type_and_vr = vars
            .iter()
            .enumerate()
            .filter(|(j, w)| w.base_type() == v.base_type() && value_reference(vars, *j) == vr)
            .count();
        assert_eq!(same_type_and_vr, 1, "{}: value reference {vr} not unique", v.name);
    }
}

fn check_xml<M: Model>() {
    let xml = model_description::<M>();
    let els = elements(&xml);
    let root = &els[0].1;
    assert_eq!(root["fmiVersion"], "2.0");
    assert_eq!(root["variableNamingConvention"], "structured");
    let cs = &els.iter().find(|(n, _)| n == "CoSimulation").unwrap().1;
    assert_eq!(cs["modelIdentifier"], M::MODEL_IDENTIFIER);
    assert_eq!(cs["canHandleVariableCommunicationStepSize"], "true");
    assert_eq!(cs["canNotUseMemoryManagementFunctions"], "true");
    let experiment = &els.iter().find(|(n, _)| n == "DefaultExperiment").unwrap().1;
    assert_eq!((experiment["startTime"].as_str(), experiment["stopTime"].as_str()), ("0.0", "10.0"));
    assert_eq!(experiment["stepSize"].parse::<f64>().unwrap(), 5e-5);
    assert_eq!(experiment["tolerance"].parse::<f64>().unwrap(), 1e-9); // FMI Library 3 warns without one

    // ScalarVariable i is declaration i, with its type element right after it.
    let scalar: Vec<usize> = (0..els.len()).filter(|&i| els[i].0 == "ScalarVariable").collect();
    assert_eq!(scalar.len(), M::VARIABLES.len());
    let units: HashSet<&str> =
        els.iter().filter(|(n, _)| n == "Unit").map(|(_, a)| a["name"].as_str()).collect();
    for (k, (&at, v)) in scalar.iter().zip(M::VARIABLES).enumerate() {
        let (sv, (type_name, ty)) = (&els[at].1, &els[at + 1]);
        assert_eq!(sv["name"], v.name);
        assert_eq!(sv["valueReference"], value_reference(M::VARIABLES, k).to_string());
        assert_eq!(sv["description"], v.description);
        assert_eq!(type_name, v.base_type().name());
        match v.start {
            Some(Start::Real(x)) => assert_eq!(ty["start"].parse::<f64>().unwrap(), x, "{}", v.name),
            Some(Start::Integer(i)) => assert_eq!(ty["start"], i.to_string()),
            Some(Start::Boolean(b)) => assert_eq!(ty["start"], b.to_string()),
            None => assert!(!ty.contains_key("start")),
        }
        if let Some(unit) = v.unit {
            assert_eq!(ty["unit"], unit.name());
            assert!(units.contains(unit.name()), "unit {} not defined", unit.name());
        }
    }

    // ModelStructure: Outputs without dependencies (a continuous state of Model Exchange
    // depends on itself); Derivatives as declared; InitialUnknowns = outputs and derivatives,
    // with the declared dependencies.
    let names = |u: &Attributes, key: &str| -> HashSet<&str> {
        u[key].split_whitespace().map(|d| M::VARIABLES[d.parse::<usize>().unwrap() - 1].name).collect()
    };
    let section = |name: &str| -> Vec<&Attributes> {
        let Some(start) = els.iter().position(|(n, _)| n == name) else { return vec![] };
        els[start + 1..].iter().take_while(|(n, _)| n == "Unknown").map(|(_, a)| a).collect()
    };
    let states: HashSet<&str> = M::VARIABLES.iter().filter_map(|v| v.derivative_of).collect();
    let outputs: Vec<usize> = M::VARIABLES
        .iter()
        .enumerate()
        .filter(|(_, v)| v.causality == Causality::Output)
        .map(|(i, _)| i + 1)
        .collect();
    let in_outputs = section("Outputs");
    assert_eq!(in_outputs.len(), outputs.len());
    for (u, &index) in in_outputs.iter().zip(&outputs) {
        assert_eq!(u["index"], index.to_string());
        let name = M::VARIABLES[index - 1].name;
        if states.contains(name) {
            assert_eq!(names(u, "dependencies"), HashSet::from([name]));
        } else {
            assert_eq!(u["dependencies"], "");
        }
    }
    let derivatives: Vec<usize> = M::VARIABLES
        .iter()
        .enumerate()
        .filter(|(_, v)| v.derivative_of.is_some())
        .map(|(i, _)| i + 1)
        .collect();
    let in_derivatives = section("Derivatives");
    assert_eq!(in_derivatives.len(), derivatives.len());
    for (u, &index) in in_derivatives.iter().zip(&derivatives) {
        assert_eq!(u["index"], index.to_string());
        let declared: HashSet<&str> = M::VARIABLES[index - 1].dependencies.iter().copied().collect();
        assert_eq!(names(u, "dependencies"), declared);
    }
    let mut initial = outputs.clone();
    initial.extend(&derivatives);
    initial.sort_unstable();
    let in_initial = section("InitialUnknowns");
    assert_eq!(in_initial.len(), initial.len());
    for (u, &index) in in_initial.iter().zip(&initial) {
        assert_eq!(u["index"], index.to_string());
        let declared: HashSet<&str> = M::VARIABLES[index - 1].initial_dependencies.iter().copied().collect();
        assert_eq!(names(u, "dependencies"), declared, "InitialUnknowns of {}", M::VARIABLES[index - 1].name);
    }
    assert_eq!(M::MODEL_EXCHANGE.is_some(), els.iter().any(|(n, _)| n == "ModelExchange"));
}

/// modelDescription/<id>.xml is the committed copy of the generated XML, for review.
/// `UPDATE_SNAPSHOTS=1 cargo test` rewrites it.
fn check_snapshot<M: Model>() {
    let path = format!("{}/../../modelDescription/{}.xml", env!("CARGO_MANIFEST_DIR"), M::MODEL_IDENTIFIER);
    let generated = model_description::<M>();
    if std::env::var_os("UPDATE_SNAPSHOTS").is_some() {
        std::fs::write(&path, &generated).unwrap();
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed == generated,
        "{path} is stale: run `UPDATE_SNAPSHOTS=1 cargo test -p robot_arm_host --test model_description`"
    );
}

macro_rules! model_tests {
    ($module:ident, $model:ty) => {
        mod $module {
            use super::*;
            #[test]
            fn declaration_is_consistent() {
                check_declaration::<$model>()
            }
            #[test]
            fn xml_says_what_the_declaration_says() {
                check_xml::<$model>()
            }
            #[test]
            fn committed_model_description_is_current() {
                check_snapshot::<$model>()
            }
        }
    };
}

model_tests!(two_link_arm, TwoLinkArm);
model_tests!(oftc_controller, OftcController);
model_tests!(fidc_controller, FidcController);
model_tests!(trajectory_generator, TrajectoryGenerator);

#[test]
fn guids_differ_between_models() {
    use robot_arm_fmu::fmi::model::guid;
    let g = [
        guid::<TwoLinkArm>(),
        guid::<OftcController>(),
        guid::<FidcController>(),
        guid::<TrajectoryGenerator>(),
    ];
    assert!(g.iter().collect::<HashSet<_>>().len() == g.len());
}
