//! docs/interface.md, written from each model's declaration (`Model::VARIABLES`) and from the
//! modelDescription.xml generated from it (capability flags, DefaultExperiment): the page says
//! what the FMUs declare and cannot drift from them (a test compares the committed copy).

#![forbid(unsafe_code)]

use quick_xml::Reader;
use quick_xml::escape::unescape;
use quick_xml::events::Event;

use robot_arm_fmu::fmi::fmi3::variables::{
    EVENT_INDICATORS_NAME, SAMPLE_CLOCK_NAME, TIME_VALUE_REFERENCE, event_indicators_value_reference,
    fmi3_variables, sample_clock_value_reference,
};
use robot_arm_fmu::fmi::model::{Model, Start, Variable, value_reference};
use robot_arm_fmu::models::{FidcController, OftcController, TrajectoryGenerator, TwoLinkArm};

use crate::model_description::{causality, model_description, real, variability};
use crate::model_description3::{Fmi3Interface, model_description3};

/// Where the committed page lives, relative to the repository root.
pub const INTERFACE_DOC_PATH: &str = "docs/interface.md";

/// The XML elements whose attributes are the FMU's capabilities and default experiment.
const DECLARED_ELEMENTS: [&str; 3] = ["CoSimulation", "ModelExchange", "DefaultExperiment"];

/// The same for an FMI 3.0 package (its DefaultExperiment is the FMI 2.0 one, or the clock's
/// step in Scheduled Execution, which the page states with the clock).
const DECLARED_ELEMENTS3: [&str; 3] = ["ModelExchange", "CoSimulation", "ScheduledExecution"];

/// The whole page: a header, then one section per FMU.
pub fn interface_doc() -> String {
    let mut page = String::from(
        "# Interface of the FMUs\n\n\
         Generated from the models' declarations (`src/models/`) by `package-fmus --interface-doc`, which \
         `tools/package` runs; `cargo test -p robot_arm_host --test interface_doc` fails if this copy is \
         stale (`UPDATE_SNAPSHOTS=1` rewrites it). Address variables by name: FMI 2.0 value references count \
         per base type. FMI 3.0 (`target/fmu3/`, the same binaries) groups each vector `x[1]`..`x[n]` into one \
         array `x`; its value references are unique across types (0 is `time`, then 1, 2, … in declaration \
         order): the column FMI 3.0 gives the array, its value reference and the element. Each FMU's \
         `documentation/index.html` has the equations and semantics.\n",
    );
    page.push_str(&model_section::<TwoLinkArm>());
    page.push_str(&model_section::<OftcController>());
    page.push_str(&model_section::<FidcController>());
    page.push_str(&model_section::<TrajectoryGenerator>());
    page
}

/// One FMU: its description, capability flags, default experiment and variable table.
fn model_section<M: Model>() -> String {
    let mut s = format!("\n## {}\n\n{}.\n\n", M::MODEL_IDENTIFIER, M::DESCRIPTION);
    for (element, attributes) in declared_attributes(&model_description::<M>(), &DECLARED_ELEMENTS) {
        let list: Vec<String> = attributes.iter().map(|(k, v)| format!("`{k}={v}`")).collect();
        s.push_str(&format!("- **{element}**: {}\n", list.join(", ")));
    }
    if let Some(me) = M::MODEL_EXCHANGE {
        let states: Vec<String> = me.states.iter().map(|n| format!("`{n}`")).collect();
        s.push_str(&format!("- **continuous states** (Model Exchange): {}\n", states.join(", ")));
        for (name, definition) in me.event_indicators {
            s.push_str(&format!("- **event indicator** `{name}`: {}\n", cell(definition)));
        }
    }
    s.push_str(&fmi3_lines::<M>());
    s.push_str(
        "\n| name | value reference | FMI 3.0 | causality | variability | type | start | range | unit | description |\n\
         |---|---|---|---|---|---|---|---|---|---|\n",
    );
    let fmi3 = fmi3_cells::<M>();
    for (i, v) in M::VARIABLES.iter().enumerate() {
        s.push_str(&variable_row(v, value_reference(M::VARIABLES, i), &fmi3[i]));
    }
    s
}

/// The FMI 3.0 packages of `M`: their capability flags, and the variables beside the declared ones.
fn fmi3_lines<M: Model>() -> String {
    let mut s = String::new();
    for interface in Fmi3Interface::of::<M>() {
        let xml = model_description3::<M>(interface);
        for (element, attributes) in declared_attributes(&xml, &DECLARED_ELEMENTS3) {
            let list: Vec<String> = attributes.iter().map(|(k, v)| format!("`{k}={v}`")).collect();
            s.push_str(&format!(
                "- **FMI 3.0 `{}.fmu` {element}**: {}\n",
                interface.stem::<M>(),
                list.join(", ")
            ));
        }
    }
    let mut extra = vec![format!("`time` ({TIME_VALUE_REFERENCE}, independent)")];
    if let Some(me) = M::MODEL_EXCHANGE {
        let vr = event_indicators_value_reference::<M>();
        let n = me.event_indicators.len();
        extra.push(format!(
            "`{EVENT_INDICATORS_NAME}` ({vr}, Float64[{n}], local: the event indicators z1..z{n})"
        ));
    }
    if let Some(se) = M::SCHEDULED_EXECUTION {
        let vr = sample_clock_value_reference::<M>();
        extra.push(format!(
            "`{SAMPLE_CLOCK_NAME}` ({vr}, input Clock of `{}SE.fmu`, interval {} s: clocks every input and output there, discrete there)",
            M::MODEL_IDENTIFIER,
            real(se.interval)
        ));
    }
    s.push_str(&format!("- **FMI 3.0 variables beside the declared ones**: {}\n", extra.join(", ")));
    s
}

/// For each declared variable, its FMI 3.0 array (or scalar), value reference and element.
fn fmi3_cells<M: Model>() -> Vec<String> {
    let mut cells = vec![String::new(); M::VARIABLES.len()];
    for v in fmi3_variables::<M>() {
        for (k, &e) in v.elements.iter().enumerate() {
            cells[e] = if v.is_array {
                format!("`{}` ({}) [{}]", v.name, v.value_reference, k + 1)
            } else {
                format!("`{}` ({})", v.name, v.value_reference)
            };
        }
    }
    cells
}

fn variable_row<M>(v: &Variable<M>, vr: u32, fmi3: &str) -> String {
    let start = match v.start {
        Some(Start::Real(x)) => number(x),
        Some(Start::Integer(i)) => i.to_string(),
        Some(Start::Boolean(b)) => b.to_string(),
        None => String::new(),
    };
    format!(
        "| `{}` | {vr} | {fmi3} | {} | {} | {} | {start} | {} | {} | {} |\n",
        v.name,
        causality(v.causality),
        variability(v.variability),
        v.base_type().name(),
        range(v),
        v.unit.map_or("", |u| u.name()),
        cell(v.description),
    )
}

/// The accepted range, where it is bounded (Integers are whole numbers).
fn range<M>(v: &Variable<M>) -> String {
    let bound = |x: f64| if v.is_real() { number(x) } else { format!("{}", x as i64) };
    match (v.min.is_finite(), v.max.is_finite()) {
        (true, true) => format!("[{}, {}]", bound(v.min), bound(v.max)),
        (true, false) => format!("≥ {}", bound(v.min)),
        (false, true) => format!("≤ {}", bound(v.max)),
        (false, false) => String::new(),
    }
}

/// Shortest text that reads back as the same double, in exponent form where that is much
/// shorter (1e9 rather than 1000000000.0).
fn number(x: f64) -> String {
    let plain = format!("{x:?}");
    let exponent = format!("{x:e}");
    if plain.len() > 6 && exponent.len() < plain.len() { exponent } else { plain }
}

/// Text safe inside a Markdown table cell.
fn cell(text: &str) -> String {
    text.replace('|', "\\|").replace('\n', " ")
}

/// (element, attributes without `modelIdentifier`) of the capability and experiment elements of
/// a modelDescription.xml, in document order: read back from the XML so the page states what
/// the FMU declares.
fn declared_attributes(xml: &str, elements: &[&str]) -> Vec<(String, Vec<(String, String)>)> {
    let mut reader = Reader::from_str(xml);
    let mut found = Vec::new();
    loop {
        match reader.read_event().expect("generated modelDescription.xml is well-formed") {
            Event::Empty(e) | Event::Start(e) => {
                let name = e.name().into_inner().to_string();
                if !elements.contains(&name.as_str()) {
                    continue;
                }
                let attributes = e
                    .attributes()
                    .map(|a| a.expect("attribute of generated XML"))
                    .map(|a| {
                        let key = a.key.into_inner().to_string();
                        let value = unescape(&a.value).expect("escaped attribute").into_owned();
                        (key, value)
                    })
                    .filter(|(key, _)| key != "modelIdentifier")
                    .collect();
                found.push((name, attributes));
            }
            Event::Eof => return found,
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_capabilities_and_experiment_from_the_xml() {
        let found = declared_attributes(&model_description::<TwoLinkArm>(), &DECLARED_ELEMENTS);
        let names: Vec<&str> = found.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["ModelExchange", "CoSimulation", "DefaultExperiment"]);
        let experiment = &found[2].1;
        assert!(experiment.contains(&("stepSize".to_string(), "5e-5".to_string())), "{experiment:?}");
        assert!(found.iter().all(|(_, a)| a.iter().all(|(k, _)| k != "modelIdentifier")));
    }

    #[test]
    fn every_variable_has_one_row() {
        let section = model_section::<OftcController>();
        let rows = section.lines().filter(|l| l.starts_with("| `")).count();
        assert_eq!(rows, OftcController::VARIABLES.len());
    }

    #[test]
    fn every_variable_has_its_fmi3_array_and_element() {
        let cells = fmi3_cells::<TwoLinkArm>();
        assert!(cells.iter().all(|c| !c.is_empty()));
        let at = |name: &str| &cells[TwoLinkArm::VARIABLES.iter().position(|v| v.name == name).unwrap()];
        assert_eq!(at("q[2]"), "`q` (2) [2]");
        assert_eq!(at("der(qd[1])"), "`der(qd)` (13) [1]");
        assert_eq!(at("dist_freq"), "`dist_freq` (8)");
    }

    #[test]
    fn numbers_read_back_exactly() {
        for x in [0.0, 10.0, 0.0289, 5e-5, 1e9, -1e6, 57.295_779_513_082_32] {
            assert_eq!(number(x).parse::<f64>().unwrap(), x);
        }
        assert_eq!((number(1e9).as_str(), number(10.0).as_str()), ("1e9", "10.0"));
    }

    #[test]
    fn pipes_in_descriptions_do_not_split_cells() {
        assert_eq!(cell("a | b\nc"), "a \\| b c");
    }
}
