//! Writing the SSP 1.0 packages of the closed loops (`target/ssp/{OftcArm,FidcArm}.ssp`).
//!
//! Each package is a zip with `SystemStructure.ssd` at the root, the three FMUs as
//! `resources/<modelIdentifier>.fmu` and the presets of each component as
//! `resources/<component>/<file>.ssv` (`controller/`, `arm/`: the plant scenarios,
//! `trajectory/`: the references), so that the folder says which component a set is for.
//! Everything in the `.ssd` comes from the models' declarations
//! (`robot_arm_fmu::models::*::VARIABLES`): one `ssd:Connector` per input and output with its
//! kind and type, and the connections by name — every input is connected to the one output
//! of the same name among the other components, or its measured twin where one exists (arm
//! `q_meas`, the encoder output, → controller `q`; arm `qd` → FIDC; controller `tau` →
//! arm, trajectory `q_ref`/`qd_ref`/`qdd_ref` → controller). The controller binds the
//! paper's parameter set (`ssd:ParameterBinding` on the component, parameter names without
//! a prefix: what libcosim applies; fmpy's `simulate_ssp` takes a set with names
//! `controller.NAME` as an argument instead); the other sets are shipped unbound, for
//! `cosim FILE.ssp --parameter-set NAME` (and `cosim --controller/--plant/--trajectory`).
//! The system carries OMSimulator's vendor annotation (its fixed-step master at the FMUs'
//! default step), which OMEdit's loader needs and the other importers ignore.
//! Fixed zip timestamps: the same inputs give the same bytes.

#![forbid(unsafe_code)]

use std::fs::File;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

use quick_xml::Writer;
use quick_xml::events::{BytesDecl, BytesEnd, BytesStart, Event};
use zip::write::SimpleFileOptions;
use zip::{CompressionMethod, DateTime, ZipWriter};

use robot_arm_fmu::fmi::model::{BaseType, Causality, Model};
use robot_arm_fmu::models::{FidcController, OftcController, TrajectoryGenerator, TwoLinkArm};

use crate::model_description::DEFAULT_STEP_SIZE;
use crate::packaging::read_presets;

pub const NS_SSD: &str = "http://ssp-standard.org/SSP1/SystemStructureDescription";
pub const NS_SSC: &str = "http://ssp-standard.org/SSP1/SystemStructureCommon";
/// OMSimulator's annotation namespace (its `oms.xsd`): the location is the namespace name.
pub const NS_OMS: &str = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd";
/// The relative tolerance in OMSimulator's annotation; its fixed-step master does not use it.
/// Numbers there are `xs:decimal` in `oms.xsd`: no exponent.
const OMS_RELATIVE_TOLERANCE: &str = "0.0001";

/// One declared connector: name, kind ("input"/"output"), type ("Real", ...).
#[derive(Clone, Debug, PartialEq)]
pub struct DeclaredConnector {
    pub name: String,
    pub kind: &'static str,
    pub type_name: &'static str,
}

/// The inputs and outputs of a model, from its declaration, in declaration order.
pub fn connectors_of<M: Model>() -> Vec<DeclaredConnector> {
    M::VARIABLES
        .iter()
        .filter_map(|v| {
            let kind = match v.causality {
                Causality::Input => "input",
                Causality::Output => "output",
                Causality::Parameter | Causality::Local => return None,
            };
            let type_name = match v.base_type() {
                BaseType::Real => "Real",
                BaseType::Integer => "Integer",
                BaseType::Boolean => "Boolean",
            };
            Some(DeclaredConnector { name: v.name.to_string(), kind, type_name })
        })
        .collect()
}

/// A component of a system to write.
pub struct ComponentSpec {
    pub name: &'static str,
    pub model: &'static str,
    pub connectors: Vec<DeclaredConnector>,
    /// `resources/<component>/<file>.ssv` bound to the component, in order.
    pub bindings: Vec<String>,
}

/// (startElement, startConnector, endElement, endConnector).
pub type Connection = (String, String, String, String);

/// The measured twin of a variable name: `q[1]` -> `q_meas[1]` (the arm's encoder output).
fn measured(name: &str) -> String {
    match name.split_once('[') {
        Some((base, rest)) => format!("{base}_meas[{rest}"),
        None => format!("{name}_meas"),
    }
}

/// Every input connected to the unique output of the same name among the other components
/// (in element order, then connector order); where a component has a measured output of that
/// name (`q_meas[i]` for `q[i]`), the input takes the measurement: a controller reads the
/// sensor, not the state. Err if an input has no or several sources.
pub fn connections_by_name(components: &[ComponentSpec]) -> Result<Vec<Connection>, String> {
    let mut out = Vec::new();
    for c in components {
        for input in c.connectors.iter().filter(|k| k.kind == "input") {
            let provides = |o: &ComponentSpec, name: &str| {
                o.connectors
                    .iter()
                    .any(|k| k.kind == "output" && k.name == name && k.type_name == input.type_name)
            };
            let meas = measured(&input.name);
            let others = || components.iter().filter(|o| o.name != c.name);
            let (source_name, sources): (String, Vec<&ComponentSpec>) =
                match others().filter(|o| provides(o, &meas)).collect::<Vec<_>>() {
                    m if !m.is_empty() => (meas, m),
                    _ => (input.name.clone(), others().filter(|o| provides(o, &input.name)).collect()),
                };
            match sources.as_slice() {
                [s] => out.push((s.name.to_string(), source_name, c.name.to_string(), input.name.clone())),
                [] => return Err(format!("{}.{}: no output of that name to connect", c.name, input.name)),
                _ => return Err(format!("{}.{}: more than one output of that name", c.name, input.name)),
            }
        }
    }
    Ok(out)
}

type W = Writer<Vec<u8>>;

fn start(w: &mut W, name: &str, attributes: &[(&str, &str)], empty: bool) {
    let mut e = BytesStart::new(name);
    for (k, v) in attributes {
        e.push_attribute((*k, *v));
    }
    let event = if empty { Event::Empty(e) } else { Event::Start(e) };
    w.write_event(event).expect("writing to memory");
}

fn end(w: &mut W, name: &str) {
    w.write_event(Event::End(BytesEnd::new(name))).expect("writing to memory");
}

/// OMSimulator's vendor annotation of a system: its `oms_importFile` (OMEdit's loader) takes
/// the system type from it and refuses a system without one; other importers ignore it.
fn oms_annotation(w: &mut W, step: f64) {
    start(w, "ssd:Annotations", &[], false);
    start(w, "ssc:Annotation", &[("type", "org.openmodelica")], false);
    start(w, "oms:Annotations", &[], false);
    start(w, "oms:SimulationInformation", &[], false);
    start(
        w,
        "oms:FixedStepMaster",
        &[
            ("description", "oms-ma"),
            // Display never writes an exponent: an xs:decimal that reads back as `step`
            ("stepSize", &format!("{step}")),
            ("relativeTolerance", OMS_RELATIVE_TOLERANCE),
        ],
        true,
    );
    end(w, "oms:SimulationInformation");
    end(w, "oms:Annotations");
    end(w, "ssc:Annotation");
    end(w, "ssd:Annotations");
}

/// The text of `SystemStructure.ssd`.
pub fn system_structure(
    name: &str,
    description: &str,
    components: &[ComponentSpec],
    connections: &[Connection],
    stop: f64,
) -> String {
    let mut w = Writer::new_with_indent(Vec::new(), b' ', 2);
    w.write_event(Event::Decl(BytesDecl::new("1.0", Some("UTF-8"), None))).expect("writing to memory");
    let tool = concat!("robot_arm_host ", env!("CARGO_PKG_VERSION"));
    start(
        &mut w,
        "ssd:SystemStructureDescription",
        &[
            ("xmlns:ssc", NS_SSC),
            ("xmlns:ssd", NS_SSD),
            ("xmlns:oms", NS_OMS),
            ("version", "1.0"),
            ("name", name),
            ("description", description),
            ("generationTool", tool),
        ],
        false,
    );
    start(&mut w, "ssd:System", &[("name", name)], false);
    start(&mut w, "ssd:Elements", &[], false);
    for c in components {
        let source = format!("resources/{}.fmu", c.model);
        start(
            &mut w,
            "ssd:Component",
            &[("name", c.name), ("type", "application/x-fmu-sharedlibrary"), ("source", &source)],
            false,
        );
        start(&mut w, "ssd:Connectors", &[], false);
        for k in &c.connectors {
            start(&mut w, "ssd:Connector", &[("name", &k.name), ("kind", k.kind)], false);
            start(&mut w, &format!("ssc:{}", k.type_name), &[], true);
            end(&mut w, "ssd:Connector");
        }
        end(&mut w, "ssd:Connectors");
        if !c.bindings.is_empty() {
            start(&mut w, "ssd:ParameterBindings", &[], false);
            for b in &c.bindings {
                start(
                    &mut w,
                    "ssd:ParameterBinding",
                    &[("type", "application/x-ssp-parameter-set"), ("source", b)],
                    true,
                );
            }
            end(&mut w, "ssd:ParameterBindings");
        }
        end(&mut w, "ssd:Component");
    }
    end(&mut w, "ssd:Elements");
    start(&mut w, "ssd:Connections", &[], false);
    for (se, sc, ee, ec) in connections {
        start(
            &mut w,
            "ssd:Connection",
            &[("startElement", se), ("startConnector", sc), ("endElement", ee), ("endConnector", ec)],
            true,
        );
    }
    end(&mut w, "ssd:Connections");
    oms_annotation(&mut w, DEFAULT_STEP_SIZE);
    end(&mut w, "ssd:System");
    start(&mut w, "ssd:DefaultExperiment", &[("startTime", "0.0"), ("stopTime", &format!("{stop:?}"))], true);
    end(&mut w, "ssd:SystemStructureDescription");
    let mut text = String::from_utf8(w.into_inner()).expect("UTF-8");
    text.push('\n');
    text
}

/// The closed loop of one controller model: trajectory, controller, arm.
pub fn closed_loop_components<C: Model>(controller_bindings: Vec<String>) -> Vec<ComponentSpec> {
    vec![
        ComponentSpec {
            name: "trajectory",
            model: TrajectoryGenerator::MODEL_IDENTIFIER,
            connectors: connectors_of::<TrajectoryGenerator>(),
            bindings: vec![],
        },
        ComponentSpec {
            name: "controller",
            model: C::MODEL_IDENTIFIER,
            connectors: connectors_of::<C>(),
            bindings: controller_bindings,
        },
        ComponentSpec {
            name: "arm",
            model: TwoLinkArm::MODEL_IDENTIFIER,
            connectors: connectors_of::<TwoLinkArm>(),
            bindings: vec![],
        },
    ]
}

/// The preset folder of each component of the closed loop, under the FMU crates' folder.
pub fn preset_folders(controller_crate: &str) -> [(&'static str, String); 3] {
    [
        ("controller", format!("{controller_crate}/presets")),
        ("arm", "two_link_arm/presets".into()),
        ("trajectory", "trajectory_generator/presets".into()),
    ]
}

/// The entries of `<name>.ssp` for controller model `C`: the FMUs from `fmu_dir`, the
/// presets of `<presets_root>/<controller_crate>/presets` (the set named `default_set` bound
/// to the controller), of the arm and of the trajectory.
pub fn closed_loop_entries<C: Model>(
    name: &str,
    description: &str,
    fmu_dir: &Path,
    presets_root: &Path,
    controller_crate: &str,
    default_set: &str,
) -> io::Result<Vec<(String, Vec<u8>)>> {
    let invalid = |m: String| io::Error::new(io::ErrorKind::InvalidData, m);
    let mut sets: Vec<(String, Vec<u8>)> = Vec::new();
    let mut binding = None;
    for (component, folder) in preset_folders(controller_crate) {
        for p in read_presets(&presets_root.join(folder))? {
            let entry = format!("resources/{component}/{}", p.file);
            if component == "controller" && p.set.name == default_set {
                binding = Some(entry.clone());
            }
            sets.push((entry, p.text.into_bytes()));
        }
    }
    let binding = binding
        .ok_or_else(|| invalid(format!("{controller_crate}: no parameter set named {default_set:?}")))?;
    let components = closed_loop_components::<C>(vec![binding]);
    let connections = connections_by_name(&components).map_err(invalid)?;
    let ssd = system_structure(name, description, &components, &connections, 10.0);
    let mut entries: Vec<(String, Vec<u8>)> = vec![("SystemStructure.ssd".into(), ssd.into_bytes())];
    for c in &components {
        let fmu = fmu_dir.join(format!("{}.fmu", c.model));
        let bytes =
            std::fs::read(&fmu).map_err(|e| io::Error::new(e.kind(), format!("{}: {e}", fmu.display())))?;
        entries.push((format!("resources/{}.fmu", c.model), bytes));
    }
    entries.extend(sets);
    Ok(entries)
}

/// Writes `entries` as `<out_dir>/<name>.ssp` (FMUs stored, the rest deflated, fixed times).
fn write_zip(out_dir: &Path, name: &str, entries: Vec<(String, Vec<u8>)>) -> io::Result<PathBuf> {
    std::fs::create_dir_all(out_dir)?;
    let path = out_dir.join(format!("{name}.ssp"));
    let mut zip = ZipWriter::new(File::create(&path)?);
    let options = SimpleFileOptions::default()
        .compression_method(CompressionMethod::Deflated)
        .last_modified_time(DateTime::default())
        .unix_permissions(0o644);
    for (entry, bytes) in entries {
        // the FMUs are zips already
        let o = if entry.ends_with(".fmu") {
            options.compression_method(CompressionMethod::Stored)
        } else {
            options
        };
        zip.start_file(entry, o).map_err(io::Error::other)?;
        zip.write_all(&bytes)?;
    }
    zip.finish().map_err(io::Error::other)?;
    Ok(path)
}

/// Both packages: `OftcArm.ssp` (the paper's OFTC bound) and `FidcArm.ssp` (FIDC).
pub fn write_all(fmu_dir: &Path, presets_root: &Path, out_dir: &Path) -> io::Result<Vec<PathBuf>> {
    let oftc = closed_loop_entries::<OftcController>(
        "OftcArm",
        "TwoLinkArm under OftcController (output feedback + high-gain observer) tracking the TrajectoryGenerator's reference",
        fmu_dir,
        presets_root,
        "oftc_controller",
        "oftc",
    )?;
    let fidc = closed_loop_entries::<FidcController>(
        "FidcArm",
        "TwoLinkArm under FidcController (state feedback) tracking the TrajectoryGenerator's reference",
        fmu_dir,
        presets_root,
        "fidc_controller",
        "fidc",
    )?;
    Ok(vec![write_zip(out_dir, "OftcArm", oftc)?, write_zip(out_dir, "FidcArm", fidc)?])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn connections_from_the_declarations() {
        let oftc = connections_by_name(&closed_loop_components::<OftcController>(vec![])).unwrap();
        let fidc = connections_by_name(&closed_loop_components::<FidcController>(vec![])).unwrap();
        assert_eq!(oftc.len(), 10);
        assert_eq!(fidc.len(), 12);
        let has = |c: &[Connection], s: &str, v: &str, e: &str| {
            c.iter().any(|(a, b, x, y)| a == s && b == v && x == e && y == v)
        };
        let measured = |c: &[Connection], i: u32| {
            c.iter().any(|(a, b, x, y)| {
                a == "arm" && *b == format!("q_meas[{i}]") && x == "controller" && *y == format!("q[{i}]")
            })
        };
        // the controllers read the encoder output q_meas (= q bit for bit with the arm's defaults)
        assert!(
            measured(&oftc, 1)
                && measured(&oftc, 2)
                && measured(&fidc, 1)
                && !has(&oftc, "arm", "q[1]", "controller")
        );
        assert!(has(&oftc, "controller", "tau[2]", "arm"));
        assert!(
            has(&oftc, "trajectory", "qdd_ref[2]", "controller") && !has(&oftc, "arm", "qd[1]", "controller")
        );
        assert!(has(&fidc, "arm", "qd[2]", "controller"));
    }

    #[test]
    fn the_ssd_is_deterministic_and_lists_what_it_binds() {
        let comps = closed_loop_components::<OftcController>(vec!["resources/controller/paper.ssv".into()]);
        let conns = connections_by_name(&comps).unwrap();
        let a = system_structure("OftcArm", "d", &comps, &conns, 10.0);
        assert_eq!(a, system_structure("OftcArm", "d", &comps, &conns, 10.0));
        assert!(a.contains(
            r#"<ssd:ParameterBinding type="application/x-ssp-parameter-set" source="resources/controller/paper.ssv"/>"#
        ));
        assert!(a.contains(r#"<ssd:DefaultExperiment startTime="0.0" stopTime="10.0"/>"#));
        assert!(a.contains(r#"<ssd:Connector name="tau[1]" kind="output">"#));
        // OMSimulator's annotation: last in the system, after the connections, at the FMUs' step
        let annotation = a.find(r#"<ssc:Annotation type="org.openmodelica">"#).unwrap();
        assert!(a.find("</ssd:Connections>").unwrap() < annotation);
        assert!(annotation < a.find("</ssd:System>").unwrap());
        assert!(a.contains(
            r#"<oms:FixedStepMaster description="oms-ma" stepSize="0.00005" relativeTolerance="0.0001"/>"#
        ));
        assert!(a.contains(&format!(r#"xmlns:oms="{NS_OMS}""#)));
    }
}
