//! docs/interface.md, written from each model's declaration (`Model::VARIABLES`) and from the
//! modelDescription.xml generated from it (capability flags, DefaultExperiment): the page says
//! what the FMUs declare and cannot drift from them (a test compares the committed copy).

#![forbid(unsafe_code)]

use quick_xml::Reader;
use quick_xml::escape::unescape;
use quick_xml::events::Event;

use robot_arm_fmu::fmi::model::{Model, Start, Variable, value_reference};
use robot_arm_fmu::models::{FidcController, OftcController, TrajectoryGenerator, TwoLinkArm};

use crate::model_description::{causality, model_description, variability};

/// Where the committed page lives, relative to the repository root.
pub const INTERFACE_DOC_PATH: &str = "docs/interface.md";

/// The XML elements whose attributes are the FMU's capabilities and default experiment.
const DECLARED_ELEMENTS: [&str; 3] = ["CoSimulation", "ModelExchange", "DefaultExperiment"];

/// The whole page: a header, then one section per FMU.
pub fn interface_doc() -> String {
    let mut page = String::from(
        "# Interface of the FMUs\n\n\
         Generated from the models' declarations (`src/models/`) by `package-fmus --interface-doc`, which \
         `tools/package` runs; `cargo test -p robot_arm_host --test interface_doc` fails if this copy is \
         stale (`UPDATE_SNAPSHOTS=1` rewrites it). Address variables by name: value references count per \
         base type. Each FMU's `documentation/index.html` has the equations and semantics.\n",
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
    for (element, attributes) in declared_attributes(&model_description::<M>()) {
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
    s.push_str(
        "\n| name | value reference | causality | variability | type | start | range | unit | description |\n\
         |---|---|---|---|---|---|---|---|---|\n",
    );
    for (i, v) in M::VARIABLES.iter().enumerate() {
        s.push_str(&variable_row(v, value_reference(M::VARIABLES, i)));
    }
    s
}

fn variable_row<M>(v: &Variable<M>, vr: u32) -> String {
    let start = match v.start {
        Some(Start::Real(x)) => number(x),
        Some(Start::Integer(i)) => i.to_string(),
        Some(Start::Boolean(b)) => b.to_string(),
        None => String::new(),
    };
    format!(
        "| `{}` | {vr} | {} | {} | {} | {start} | {} | {} | {} |\n",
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
fn declared_attributes(xml: &str) -> Vec<(String, Vec<(String, String)>)> {
    let mut reader = Reader::from_str(xml);
    let mut found = Vec::new();
    loop {
        match reader.read_event().expect("generated modelDescription.xml is well-formed") {
            Event::Empty(e) | Event::Start(e) => {
                let name = e.name().into_inner().to_string();
                if !DECLARED_ELEMENTS.contains(&name.as_str()) {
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
        let found = declared_attributes(&model_description::<TwoLinkArm>());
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
