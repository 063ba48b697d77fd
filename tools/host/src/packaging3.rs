//! Writing the FMI 3.0 packages (`target/fmu3/`): the same shared libraries as the FMI 2.0
//! `.fmu`s, under the FMI 3.0 platform folders, with the FMI 3.0 modelDescription.xml of the
//! interface (Co-Simulation with Model Exchange where declared, or Scheduled Execution), the
//! documentation of that view, and the presets. Same archive rules as FMI 2.0: fixed dates,
//! fixed order, the glibc floor.

#![forbid(unsafe_code)]

use std::io;
use std::path::{Path, PathBuf};

use robot_arm_fmu::fmi::fmi3::variables::{
    EVENT_INDICATORS_NAME, SAMPLE_CLOCK_NAME, TIME_VALUE_REFERENCE, event_indicators_value_reference,
    fmi3_variables, sample_clock_value_reference, type_name,
};
use robot_arm_fmu::fmi::model::{Causality, Model, SeDeclaration, Start, Variability};

use crate::model_description::real;
use crate::model_description3::{Fmi3Interface, model_description3};
use crate::packaging::{
    Platform, ShippedPreset, escape, presets_html, read_libraries, read_presets, write_archive,
};
use crate::reference_result::ls_ref_entries;

/// Writes `<out_dir>/<stem>.fmu` for `interface` (`TwoLinkArm.fmu`, `OftcControllerSE.fmu`, …)
/// with one library per platform (`libraries`, in archive order) under
/// `binaries/<FMI 3.0 platform>/<modelIdentifier>`, and the `*.ssv` files of `presets_dir` as
/// `resources/presets/`, and (Co-Simulation) the reference result of [`crate::reference_result`]
/// under `extra/org.fmi-standard.fmi-ls-ref/`. `max_glibc` as for [`crate::packaging::write_fmu`].
pub fn write_fmu3<M: Model>(
    libraries: &[(&Platform, PathBuf)],
    presets_dir: &Path,
    out_dir: &Path,
    max_glibc: Option<(u32, u32)>,
    interface: Fmi3Interface,
) -> io::Result<PathBuf> {
    let stem = interface.stem::<M>();
    if libraries.is_empty() {
        return Err(io::Error::other(format!("{stem}: no platform library given")));
    }
    let binaries = read_libraries(libraries, max_glibc, |p| p.fmu3_entry(M::MODEL_IDENTIFIER))?;
    let folders: Vec<&str> = libraries.iter().map(|(p, _)| p.fmi3_folder).collect();
    let presets = read_presets(presets_dir)?;
    let mut entries: Vec<(String, Vec<u8>)> =
        vec![("modelDescription.xml".into(), model_description3::<M>(interface).into_bytes())];
    entries.extend(binaries);
    let html = documentation3::<M>(&presets, &folders, interface);
    entries.push(("documentation/index.html".into(), html.into_bytes()));
    for p in &presets {
        entries.push((format!("resources/presets/{}", p.file), p.text.clone().into_bytes()));
    }
    // the Scheduled Execution variants have no reference: their 1 ms clock suits only a law
    // designed for it, not the default parameters
    if interface == Fmi3Interface::CoSimulation {
        entries.extend(ls_ref_entries::<M>()?);
    }
    std::fs::create_dir_all(out_dir)?;
    let path = out_dir.join(format!("{stem}.fmu"));
    write_archive(&path, entries)?;
    Ok(path)
}

/// FMI 2.0 calls the models' own pages name, and what an FMI 3.0 importer calls instead.
const FMI2_TO_FMI3: [(&str, &str); 9] = [
    ("fmi2DoStep", "fmi3DoStep"),
    ("fmi2SetupExperiment", "the start time argument of fmi3EnterInitializationMode"),
    ("fmi2EnterInitializationMode", "fmi3EnterInitializationMode"),
    ("fmi2Error", "fmi3Error"),
    ("fmi2GetDirectionalDerivative", "fmi3GetDirectionalDerivative (and fmi3GetAdjointDerivative)"),
    ("fmi2ModelExchange", "Model Exchange"),
    ("fmi2NewDiscreteStates", "fmi3UpdateDiscreteStates"),
    ("fmi2SetReal", "fmi3SetFloat64"),
    ("fmi2SetTime", "fmi3SetTime"),
];

/// A note under the model's own page naming the FMI 3.0 call for each FMI 2.0 call it names.
fn fmi2_names_note(model_html: &str) -> String {
    let used: Vec<String> = FMI2_TO_FMI3
        .iter()
        .filter(|(fmi2, _)| model_html.contains(fmi2))
        .map(|(fmi2, fmi3)| format!("<code>{fmi2}</code> is {fmi3}"))
        .collect();
    if used.is_empty() {
        return String::new();
    }
    format!("<p>The section above names the FMI 2.0 calls; in FMI 3.0 {}.</p>\n", used.join(", "))
}

/// documentation/index.html of an FMI 3.0 package: the model's equations, the semantics of the
/// interface, the FMI 3.0 variables and the shipped presets.
pub fn documentation3<M: Model>(
    presets: &[ShippedPreset],
    platforms: &[&str],
    interface: Fmi3Interface,
) -> String {
    let kind = match (interface, M::MODEL_EXCHANGE.is_some()) {
        (Fmi3Interface::CoSimulation, true) => "FMI 3.0 Co-Simulation and Model Exchange",
        (Fmi3Interface::CoSimulation, false) => "FMI 3.0 Co-Simulation",
        (Fmi3Interface::ScheduledExecution, _) => "FMI 3.0 Scheduled Execution",
    };
    let semantics = match interface {
        Fmi3Interface::CoSimulation => co_simulation_html(),
        Fmi3Interface::ScheduledExecution => {
            scheduled_execution_html::<M>(M::SCHEDULED_EXECUTION.expect("declared Scheduled Execution"))
        }
    };
    let note = " Element names <code>x[i]</code> in a preset mean element i of the FMI 3.0 array <code>x</code> \
                (<code>fmi3SetFloat64</code> of <code>x</code> sets all its elements at once).";
    format!(
        r#"<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{stem}</title>
<style>body{{font-family:sans-serif;max-width:60em;margin:2em auto;line-height:1.45}}
table{{border-collapse:collapse}}td,th{{border:1px solid #bbb;padding:.2em .5em;text-align:left;vertical-align:top}}
code{{background:#f4f4f4}}</style></head><body>
<h1>{stem}</h1>
<p>{description}. {kind}, binaries for {platform} (the same results bit for bit on each, and the same binary as the FMI 2.0 <code>{id}.fmu</code>), generated by robot_arm_fmu {version}.</p>
{model}
{fmi2_names}{semantics}<h2>FMI behaviour</h2>
<ul>
<li>Every call the FMI 3.0 state machine does not allow, every value that is not finite or lies outside a variable's
<code>min</code>/<code>max</code>, every unknown value reference or wrong number of values returns <code>fmi3Error</code>
with the reason in the log (<code>fmi3DoStep: …</code>) and leaves the instance as it was: the last good state.</li>
<li><code>instantiationToken</code> is the content hash of the declaration, the FMI 2.0 GUID; instantiating with another
token fails.</li>
<li>Log categories: <code>logEvents</code>, <code>logStatusWarning</code>, <code>logStatusError</code>,
<code>logAll</code>. Errors are logged unless switched off with <code>fmi3SetDebugLogging</code>.</li>
</ul>
<h2>Variables</h2>
<p>Value references are unique across types: 0 is <code>time</code>, then 1, 2, … in declaration order. A vector is one
array (<code>&lt;Dimension&gt;</code>); its elements are the FMI 2.0 variables listed.</p>
{variables}{presets}</body></html>
"#,
        stem = interface.stem::<M>(),
        id = M::MODEL_IDENTIFIER,
        description = escape(M::DESCRIPTION),
        platform = platforms.iter().map(|p| format!("<code>{p}</code>")).collect::<Vec<_>>().join(", "),
        version = env!("CARGO_PKG_VERSION"),
        model = M::DOCUMENTATION_HTML,
        fmi2_names = fmi2_names_note(M::DOCUMENTATION_HTML),
        variables = variables_html::<M>(interface),
        presets = presets_html(presets, "fmi3EnterInitializationMode", note),
    )
}

/// The sampling semantics of Co-Simulation, in FMI 3.0 calls.
fn co_simulation_html() -> String {
    "<h2>Sampling semantics</h2>
<ul>
<li>A controller's <code>fmi3DoStep(t, h)</code> samples its inputs as set for time t, computes &tau;(t), holds it over
[t, t+h] and, after the step, outputs that held &tau;. In Initialization Mode &tau;(t0) is computed from the inputs set
there (ModelStructure/InitialUnknown lists those dependencies). After initialization no output depends on an input set
at the same communication point (<code>dependencies=\"\"</code>): there is no algebraic loop.</li>
<li>The plant integrates [t, t+h] with &tau; held and outputs its state at t+h. Stepping the controller first and then
the plant at each communication point is an exact sampled-data loop with no delay.</li>
<li>No event mode, early return or intermediate update (<code>hasEventMode=\"false\"</code>,
<code>mightReturnEarlyFromDoStep=\"false\"</code>, <code>providesIntermediateUpdate=\"false\"</code>).</li>
</ul>
"
    .to_string()
}

/// The clock semantics of a Scheduled Execution package.
fn scheduled_execution_html<M: Model>(se: SeDeclaration) -> String {
    let clock = sample_clock_value_reference::<M>();
    let t = real(se.interval);
    let ms = se.interval * 1e3;
    format!(
        "<h2>Scheduled Execution: the clock <code>{SAMPLE_CLOCK_NAME}</code></h2>
<ul>
<li><code>{SAMPLE_CLOCK_NAME}</code> (value reference {clock}) is a periodic input clock of constant interval
T = {ms}&nbsp;ms (<code>intervalVariability=\"constant\" intervalDecimal=\"{t}\"</code>). Every input and output is
clocked by it (<code>clocks=\"{clock}\"</code>, variability discrete); parameters are not.</li>
<li>There is one model partition. <code>fmi3ActivateModelPartition({SAMPLE_CLOCK_NAME}, t)</code> is exactly one
Co-Simulation step <code>fmi3DoStep(t, T)</code> of <code>{id}.fmu</code>: it samples the inputs as set before the call,
computes &tau;(t), holds it over [t, t+T] and advances the internal state to t+T. &tau; and the other outputs are
readable when it returns.</li>
<li>After <code>fmi3ExitInitializationMode</code> the instance is in Clock Activation Mode. The ticks must be
t0, t0+T, t0+2T, &hellip;: the k-th is t0 + k&middot;T (relative tolerance 1e-9&middot;T). An activation at any other
time returns <code>fmi3Error</code> with the reason in the log and changes nothing.</li>
<li>So &tau; at tick k equals &tau; of <code>{id}.fmu</code> after <code>fmi3DoStep(t_k, T)</code>, bit for bit (one
binary serves both). A scheduler couples it to a plant as a Co-Simulation master would at step T: at each tick set the
inputs, activate, read &tau;, then advance the plant over [t_k, t_k+T] with &tau; held.</li>
<li>The interval is fixed at T: use a law designed for it. OftcController's law 2 (preset <code>sampled_1ms</code>) is;
laws tuned for steps of 50&ndash;100&nbsp;&micro;s (OftcController's laws 0 and 1, FidcController with the paper's
gains) go unstable at 1&nbsp;ms, here as in Co-Simulation.</li>
</ul>
",
        id = M::MODEL_IDENTIFIER,
    )
}

/// One row of the variables table.
struct Row {
    name: String,
    value_reference: u32,
    kind: String,
    causality: &'static str,
    unit: &'static str,
    start: String,
    elements: String,
}

/// The FMI 3.0 variables table: `time`, the declared variables as arrays and scalars, and
/// the event indicators (Model Exchange) or the clock (Scheduled Execution).
fn variables_html<M: Model>(interface: Fmi3Interface) -> String {
    let row = |name: &str, vr: u32, kind: &str, causality: &'static str, elements: String| Row {
        name: name.into(),
        value_reference: vr,
        kind: kind.into(),
        causality,
        unit: "",
        start: String::new(),
        elements,
    };
    let mut rows =
        vec![row("time", TIME_VALUE_REFERENCE, "Float64", "independent", "simulation time".into())];
    let clocked = interface == Fmi3Interface::ScheduledExecution;
    for v in fmi3_variables::<M>() {
        let d = v.declaration::<M>();
        let kind = type_name(d.base_type());
        let starts: Vec<String> = v
            .elements
            .iter()
            .filter_map(|&e| M::VARIABLES[e].start)
            .map(|s| match s {
                Start::Real(x) => real(x),
                Start::Integer(i) => i.to_string(),
                Start::Boolean(b) => b.to_string(),
            })
            .collect();
        let elements: Vec<String> =
            v.elements.iter().map(|&e| format!("<code>{}</code>", escape(M::VARIABLES[e].name))).collect();
        rows.push(Row {
            name: v.name.clone(),
            value_reference: v.value_reference,
            kind: if v.is_array { format!("{kind}[{}]", v.len()) } else { kind.to_string() },
            causality: causality_text(d.causality, d.variability, clocked),
            unit: d.unit.map_or("", |u| u.name()),
            start: starts.join(" "),
            elements: format!("{}: {}", elements.join(", "), escape(d.description)),
        });
    }
    if interface == Fmi3Interface::CoSimulation {
        if let Some(me) = M::MODEL_EXCHANGE {
            let kind = format!("Float64[{}]", me.event_indicators.len());
            let names: Vec<String> = me.event_indicators.iter().map(|(n, d)| format!("{n}: {d}")).collect();
            let vr = event_indicators_value_reference::<M>();
            rows.push(row(
                EVENT_INDICATORS_NAME,
                vr,
                &kind,
                "local (event indicators, Model Exchange)",
                escape(&names.join("; ")),
            ));
        }
    }
    if clocked {
        rows.push(row(
            SAMPLE_CLOCK_NAME,
            sample_clock_value_reference::<M>(),
            "Clock",
            "input (periodic clock)",
            "the model partition's clock (above)".into(),
        ));
    }
    let mut html = String::from(
        "<table><tr><th>name</th><th>value reference</th><th>type</th><th>causality</th><th>unit</th><th>start</th><th>elements and description</th></tr>\n",
    );
    for r in rows {
        html.push_str(&format!(
            "<tr><td><code>{}</code></td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>\n",
            escape(&r.name),
            r.value_reference,
            r.kind,
            r.causality,
            r.unit,
            r.start,
            r.elements
        ));
    }
    html.push_str("</table>\n");
    html
}

fn causality_text(causality: Causality, variability: Variability, clocked: bool) -> &'static str {
    match (causality, variability, clocked) {
        (Causality::Parameter, Variability::Tunable, _) => "parameter (tunable)",
        (Causality::Parameter, _, _) => "parameter (fixed)",
        (Causality::Input, _, true) => "input (clocked)",
        (Causality::Input, _, false) => "input",
        (Causality::Output, _, true) => "output (clocked)",
        (Causality::Output, _, false) => "output",
        (Causality::Local, _, _) => "local (state derivative, Model Exchange)",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::packaging::{MAX_GLIBC, PLATFORMS};
    use robot_arm_fmu::models::{OftcController, TwoLinkArm};
    use std::fs::File;
    use std::io::Read;

    fn entries(fmu: &Path) -> (Vec<String>, String, String) {
        let mut zip = zip::ZipArchive::new(File::open(fmu).unwrap()).unwrap();
        let names: Vec<String> = zip.file_names().map(|n| n.unwrap().into_owned()).collect();
        let mut read = |entry: &str| {
            let mut text = String::new();
            zip.by_name(entry).unwrap().read_to_string(&mut text).unwrap();
            text
        };
        let xml = read("modelDescription.xml");
        let html = read("documentation/index.html");
        (names, xml, html)
    }

    #[test]
    fn the_fmi3_packages_hold_the_fmi3_view() {
        let dir = std::env::temp_dir().join(format!("robot-arm-host-packaging3-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let libraries: Vec<(&Platform, PathBuf)> = PLATFORMS
            .iter()
            .map(|p| {
                let path = dir.join(p.cargo_library("fake"));
                std::fs::write(&path, format!("not a library for {}", p.rust_target)).unwrap();
                (p, path)
            })
            .collect();
        let presets = Path::new(crate::ssp::DEFAULT_PRESET_DIR).join("oftc_controller/presets");
        let interfaces = Fmi3Interface::of::<OftcController>();
        assert_eq!(interfaces, [Fmi3Interface::CoSimulation, Fmi3Interface::ScheduledExecution]);
        for interface in interfaces {
            let fmu =
                write_fmu3::<OftcController>(&libraries, &presets, &dir, Some(MAX_GLIBC), interface).unwrap();
            assert_eq!(
                fmu.file_name().unwrap().to_string_lossy(),
                format!("{}.fmu", interface.stem::<OftcController>())
            );
            let (names, xml, html) = entries(&fmu);
            for folder in ["x86_64-linux", "x86_64-windows", "aarch64-linux"] {
                let suffix = if folder.ends_with("windows") { "dll" } else { "so" };
                let entry = format!("binaries/{folder}/OftcController.{suffix}");
                assert!(names.contains(&entry), "{entry} missing from {names:?}");
            }
            assert!(names.contains(&"resources/presets/sampled_1ms.ssv".to_string()), "{names:?}");
            let manifest = "extra/org.fmi-standard.fmi-ls-ref/fmi-ls-manifest.xml".to_string();
            assert_eq!(names.contains(&manifest), interface == Fmi3Interface::CoSimulation, "{names:?}");
            assert_eq!(xml, model_description3::<OftcController>(interface));
            let clock_section = html.contains("<h2>Scheduled Execution: the clock <code>sample</code></h2>");
            assert_eq!(clock_section, interface == Fmi3Interface::ScheduledExecution);
            assert!(html.contains("<tr><td><code>q</code></td><td>1</td><td>Float64[2]</td>"), "{html}");
            assert!(html.contains("binaries for <code>x86_64-linux</code>, <code>x86_64-windows</code>, <code>aarch64-linux</code>"));
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_fmi3_packages_keep_the_glibc_floor() {
        let dir = std::env::temp_dir().join(format!("robot-arm-host-glibc3-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let lib = dir.join("libnew.so");
        std::fs::write(&lib, b"\0GLIBC_2.2.5\0GLIBC_2.34\0").unwrap();
        let presets = Path::new(crate::ssp::DEFAULT_PRESET_DIR).join("two_link_arm/presets");
        let refused = write_fmu3::<TwoLinkArm>(
            &[(&PLATFORMS[0], lib)],
            &presets,
            &dir,
            Some(MAX_GLIBC),
            Fmi3Interface::CoSimulation,
        )
        .unwrap_err();
        assert!(refused.to_string().contains("needs glibc 2.34"), "{refused}");
        assert!(write_fmu3::<TwoLinkArm>(&[], &presets, &dir, None, Fmi3Interface::CoSimulation).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_model_page_gets_the_fmi3_names_of_its_fmi2_calls() {
        let note = fmi2_names_note(TwoLinkArm::DOCUMENTATION_HTML);
        assert!(note.contains("<code>fmi2NewDiscreteStates</code> is fmi3UpdateDiscreteStates"), "{note}");
        assert_eq!(fmi2_names_note("<p>no calls</p>"), "");
        let html = documentation3::<TwoLinkArm>(&[], &["x86_64-linux"], Fmi3Interface::CoSimulation);
        assert!(html.contains("FMI 3.0 Co-Simulation and Model Exchange"));
        assert!(html.contains("<tr><td><code>z</code></td>"), "the event indicators have a row");
    }
}
