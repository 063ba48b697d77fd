//! Reference results of the FMUs for the FMI cross-check and for the FMI 3.0 packages'
//! `extra/org.fmi-standard.fmi-ls-ref/`: one experiment ([`EXPERIMENT`]), one input signal per
//! input variable ([`input_signal`]) tabulated on the output grid, computed by the model code
//! itself on the host, stepped as an importer steps the FMU (inputs interpolated linearly and set
//! at t, then the step over [t, t+h], outputs at t+h, kept on the output grid). The same build
//! gives the same bytes: the inputs use the FMUs' own `libm` functions and every number is printed
//! as the shortest text that reads back as the same double.

#![forbid(unsafe_code)]

use std::f64::consts::PI;
use std::io;
use std::path::{Path, PathBuf};

use robot_arm_fmu::fmi::fmi3::variables::fmi3_variables;
use robot_arm_fmu::fmi::model::{Access, Causality, Model, with_start_values};
use robot_arm_fmu::math;

/// The cross-check's `_ref.opt`: StartTime, StopTime, StepSize, RelTol, OutputIntervalLength.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Experiment {
    pub start_time: f64,
    pub stop_time: f64,
    /// the communication step (Co-Simulation), the largest solver step (Model Exchange)
    pub step_size: f64,
    /// for Model Exchange importers (the Co-Simulation reference integrates with its own substeps)
    pub rel_tol: f64,
    /// the grid of the CSV files, a multiple of the step
    pub output_interval: f64,
}

/// One period of the paper's 1 Hz reference at the paper's step, 50 µs (the FMUs'
/// DefaultExperiment step; OftcController's default observer diverges at 1 ms), the files on a
/// 1 ms grid: 1001 rows keep each well under the cross-check's 1 MB, and 20,000 steps keep a run
/// of the slowest importer here to seconds.
pub const EXPERIMENT: Experiment =
    Experiment { start_time: 0.0, stop_time: 1.0, step_size: 5e-5, rel_tol: 1e-6, output_interval: 1e-3 };

/// The folder of the layered standard's files inside an FMI 3.0 package.
pub const LS_REF_FOLDER: &str = "extra/org.fmi-standard.fmi-ls-ref";

/// The most variables a reference result holds (the cross-check's rule).
const MAX_REFERENCE_VARIABLES: usize = 10;

/// Signals on the experiment's grid: `rows[k]` holds the values of `names` at `time[k]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Signals {
    /// FMI 2.0 names (`q[1]`), in declaration order
    pub names: Vec<&'static str>,
    pub time: Vec<f64>,
    pub rows: Vec<Vec<f64>>,
}

/// A model's reference result and, if it has inputs, the input signals it was computed with.
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceResult {
    pub inputs: Option<Signals>,
    pub outputs: Signals,
}

/// The input signal of the input variable `name` at time `t`, `None` for a name without one.
/// The arm gets torques of 1 Hz that swing joint 1 through about a radian, sticking under
/// Coulomb friction at its turning points, and the light joint 2, mostly through the coupling,
/// through about 7 rad (events for Model Exchange, no singular pose: the arm is planar); a controller sees the paper's reference q_d = sin 2πt and angles that
/// converge to it (errors 0.2 and 0.1 rad at t = 0, decaying at 3/s), with their velocities.
pub fn input_signal(name: &str, t: f64) -> Option<f64> {
    let w = 2.0 * PI;
    let (s, c) = math::sin_cos(w * t);
    let error = |e0: f64| e0 * math::exp(-3.0 * t);
    let value = match name {
        "tau[1]" => 2.0 * c,
        "tau[2]" => -0.3 * c,
        "q_ref[1]" | "q_ref[2]" => s,
        "qd_ref[1]" | "qd_ref[2]" => w * c,
        "qdd_ref[1]" | "qdd_ref[2]" => -w * w * s,
        "q[1]" => s - error(0.2),
        "q[2]" => s - error(0.1),
        "qd[1]" => w * c + 3.0 * error(0.2),
        "qd[2]" => w * c + 3.0 * error(0.1),
        _ => return None,
    };
    Some(value)
}

/// The outputs a reference result records: whole vectors in declaration order while at most
/// [`MAX_REFERENCE_VARIABLES`] variables in all.
pub fn reference_outputs<M: Model>() -> Vec<&'static str> {
    let mut names = Vec::new();
    for v in fmi3_variables::<M>() {
        if v.declaration::<M>().causality != Causality::Output {
            continue;
        }
        if names.len() + v.elements.len() > MAX_REFERENCE_VARIABLES {
            break;
        }
        names.extend(v.elements.iter().map(|&e| M::VARIABLES[e].name));
    }
    names
}

fn declared<M: Model>(name: &str) -> Result<&'static robot_arm_fmu::fmi::Variable<M>, String> {
    M::VARIABLES
        .iter()
        .find(|v| v.name == name)
        .ok_or_else(|| format!("{}: no variable {name}", M::MODEL_IDENTIFIER))
}

/// The input table: the signal of each of `names` at each time.
fn input_rows(names: &[&'static str], time: &[f64]) -> Result<Vec<Vec<f64>>, String> {
    time.iter()
        .map(|&t| {
            names
                .iter()
                .map(|&n| input_signal(n, t).ok_or_else(|| format!("no input signal for {n}")))
                .collect()
        })
        .collect()
}

fn set_inputs<M: Model>(model: &mut M, names: &[&'static str], values: &[f64]) -> Result<(), String> {
    for (&name, &value) in names.iter().zip(values) {
        match declared::<M>(name)?.access {
            Access::Real { set: Some(set), .. } => set(model, value),
            _ => return Err(format!("{}: input {name} is not a settable Real", M::MODEL_IDENTIFIER)),
        }
    }
    Ok(())
}

fn get_outputs<M: Model>(model: &M, names: &[&'static str]) -> Result<Vec<f64>, String> {
    let mut values = Vec::with_capacity(names.len());
    for &name in names {
        let value = match declared::<M>(name)?.access {
            Access::Real { get, .. } => get(model),
            _ => return Err(format!("{}: output {name} is not a Real", M::MODEL_IDENTIFIER)),
        };
        if !value.is_finite() {
            return Err(format!("{}: {name} = {value} is not finite", M::MODEL_IDENTIFIER));
        }
        values.push(value);
    }
    Ok(values)
}

/// `value` of the input table (`time`, `rows`) at `t`, interpolated linearly (the cross-check's
/// rule for values between the rows), held beyond its ends.
fn interpolate(time: &[f64], rows: &[Vec<f64>], t: f64, column: usize) -> f64 {
    let after = time.partition_point(|&x| x <= t).clamp(1, time.len() - 1);
    let (t0, t1) = (time[after - 1], time[after]);
    let (y0, y1) = (rows[after - 1][column], rows[after][column]);
    let w = ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
    y0 + (y1 - y0) * w
}

/// `M`'s reference result of [`EXPERIMENT`] with its default parameters: the inputs set at the
/// start time before initialization and at each t_j = start + j·h before the step [t_j, t_j+h],
/// interpolated from the table on the output grid; the outputs kept on that grid.
pub fn reference_result<M: Model>() -> Result<ReferenceResult, String> {
    let e = EXPERIMENT;
    let input_names: Vec<&'static str> =
        M::VARIABLES.iter().filter(|v| v.causality == Causality::Input).map(|v| v.name).collect();
    let output_names = reference_outputs::<M>();
    let per_output = (e.output_interval / e.step_size).round() as usize;
    let rows = ((e.stop_time - e.start_time) / e.output_interval).round() as usize;
    let grid: Vec<f64> = (0..=rows).map(|k| e.start_time + k as f64 * e.output_interval).collect();
    let table = input_rows(&input_names, &grid)?;
    let inputs_at =
        |t: f64| -> Vec<f64> { (0..input_names.len()).map(|c| interpolate(&grid, &table, t, c)).collect() };
    let mut model = with_start_values::<M>();
    model.validate_parameters()?;
    set_inputs(&mut model, &input_names, &inputs_at(e.start_time))?;
    model.initialize(e.start_time)?;
    let mut output_rows = vec![get_outputs(&model, &output_names)?];
    for j in 0..rows * per_output {
        let t = e.start_time + j as f64 * e.step_size;
        set_inputs(&mut model, &input_names, &inputs_at(t))?;
        model.do_step(t, e.step_size).map_err(|err| format!("at t = {t}: {err}"))?;
        if (j + 1) % per_output == 0 {
            output_rows.push(get_outputs(&model, &output_names)?);
        }
    }
    let inputs =
        (!input_names.is_empty()).then(|| Signals { names: input_names, time: grid.clone(), rows: table });
    Ok(ReferenceResult { inputs, outputs: Signals { names: output_names, time: grid, rows: output_rows } })
}

/// A number as the CSV rules want it: a C floating-point literal, the shortest that reads back
/// as the same double.
fn number(x: f64) -> String {
    format!("{x:?}")
}

impl Signals {
    /// The FMI 2.0 CSV: `"time"` and one quoted column per variable.
    pub fn csv_fmi2(&self) -> String {
        let columns: Vec<Vec<usize>> = (0..self.names.len()).map(|i| vec![i]).collect();
        let header: Vec<&str> = self.names.clone();
        self.csv(&header, &columns)
    }

    /// The FMI 3.0 CSV: one column per variable of `M`'s FMI 3.0 view, an array's elements
    /// separated by spaces (as its start values are written).
    pub fn csv_fmi3<M: Model>(&self) -> String {
        let mut header = Vec::new();
        let mut columns = Vec::new();
        for v in fmi3_variables::<M>() {
            let positions: Vec<usize> = v
                .elements
                .iter()
                .filter_map(|&e| self.names.iter().position(|&n| n == M::VARIABLES[e].name))
                .collect();
            if !positions.is_empty() {
                header.push(v.name.clone());
                columns.push(positions);
            }
        }
        let header: Vec<&str> = header.iter().map(String::as_str).collect();
        self.csv(&header, &columns)
    }

    fn csv(&self, header: &[&str], columns: &[Vec<usize>]) -> String {
        let mut out = String::from("\"time\"");
        for name in header {
            out.push_str(&format!(",\"{name}\""));
        }
        out.push('\n');
        for (t, row) in self.time.iter().zip(&self.rows) {
            out.push_str(&number(*t));
            for column in columns {
                let cell: Vec<String> = column.iter().map(|&i| number(row[i])).collect();
                out.push(',');
                out.push_str(&cell.join(" "));
            }
            out.push('\n');
        }
        out
    }
}

/// The `_ref.opt` of [`EXPERIMENT`].
pub fn ref_opt() -> String {
    let e = EXPERIMENT;
    format!(
        "StartTime, {}\nStopTime, {}\nStepSize, {}\nRelTol, {}\nOutputIntervalLength, {}\n",
        number(e.start_time),
        number(e.stop_time),
        number(e.step_size),
        number(e.rel_tol),
        number(e.output_interval)
    )
}

/// `fmi-ls-manifest.xml` of the layered standard: the reference result and its input signals.
fn ls_ref_manifest(model_identifier: &str, has_inputs: bool) -> String {
    let e = EXPERIMENT;
    let experiment = format!(
        "StartTime {} s, StopTime {} s, StepSize {} s, OutputIntervalLength {} s",
        number(e.start_time),
        number(e.stop_time),
        number(e.step_size),
        number(e.output_interval)
    );
    let mut related = if has_inputs {
        format!(
            "    <Related type=\"text/csv\" source=\"{model_identifier}_out.csv\" role=\"result\" description=\"Output of the cross-check experiment ({experiment}) with the inputs of {model_identifier}_in.csv\"/>\n    <Related type=\"text/csv\" source=\"{model_identifier}_in.csv\" role=\"testcase\" description=\"Input signals of the cross-check experiment, interpolated linearly\"/>\n"
        )
    } else {
        format!(
            "    <Related type=\"text/csv\" source=\"{model_identifier}_out.csv\" role=\"result\" description=\"Output of the cross-check experiment ({experiment})\"/>\n"
        )
    };
    related.insert_str(
        0,
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>
<fmiReferences
    xmlns:fmi-ls=\"http://fmi-standard.org/fmi-ls-manifest\"
    fmi-ls:fmi-ls-name=\"org.fmi-standard.fmi-ls-ref\"
    fmi-ls:fmi-ls-version=\"1.0.0-alpha.1\"
    fmi-ls:fmi-ls-description=\"Layered Standard providing information on related files included in an FMU.\">
",
    );
    related.push_str("</fmiReferences>\n");
    related
}

/// The archive entries of `M`'s reference under [`LS_REF_FOLDER`]: the manifest,
/// `<id>_out.csv` and, with inputs, `<id>_in.csv` (FMI 3.0 CSVs).
pub fn ls_ref_entries<M: Model>() -> io::Result<Vec<(String, Vec<u8>)>> {
    let reference = reference_result::<M>().map_err(io::Error::other)?;
    let id = M::MODEL_IDENTIFIER;
    let mut entries = vec![
        (
            format!("{LS_REF_FOLDER}/fmi-ls-manifest.xml"),
            ls_ref_manifest(id, reference.inputs.is_some()).into_bytes(),
        ),
        (format!("{LS_REF_FOLDER}/{id}_out.csv"), reference.outputs.csv_fmi3::<M>().into_bytes()),
    ];
    if let Some(inputs) = &reference.inputs {
        entries.push((format!("{LS_REF_FOLDER}/{id}_in.csv"), inputs.csv_fmi3::<M>().into_bytes()));
    }
    Ok(entries)
}

/// Writes the cross-check files of `M`: `<dir>/2.0/<id>/` and `<dir>/3.0/<id>/`, each with
/// `<id>_ref.csv`, `<id>_ref.opt` and, with inputs, `<id>_in.csv` (FMI 2.0 names there, the
/// FMI 3.0 arrays here). Returns the folders written.
pub fn write_reference_files<M: Model>(dir: &Path) -> io::Result<Vec<PathBuf>> {
    let reference = reference_result::<M>().map_err(io::Error::other)?;
    let id = M::MODEL_IDENTIFIER;
    let mut folders = Vec::new();
    for version in ["2.0", "3.0"] {
        let folder = dir.join(version).join(id);
        std::fs::create_dir_all(&folder)?;
        let csv = |s: &Signals| if version == "2.0" { s.csv_fmi2() } else { s.csv_fmi3::<M>() };
        std::fs::write(folder.join(format!("{id}_ref.csv")), csv(&reference.outputs))?;
        std::fs::write(folder.join(format!("{id}_ref.opt")), ref_opt())?;
        if let Some(inputs) = &reference.inputs {
            std::fs::write(folder.join(format!("{id}_in.csv")), csv(inputs))?;
        }
        folders.push(folder);
    }
    Ok(folders)
}

#[cfg(test)]
mod tests {
    use super::*;
    use robot_arm_fmu::models::{FidcController, OftcController, TrajectoryGenerator, TwoLinkArm};

    fn check<M: Model>(inputs: usize) {
        let a = reference_result::<M>().unwrap();
        assert_eq!(a, reference_result::<M>().unwrap(), "{}: the same each run", M::MODEL_IDENTIFIER);
        assert_eq!(a.outputs.time.len(), 1001);
        assert_eq!(a.inputs.as_ref().map_or(0, |s| s.names.len()), inputs);
        assert!(a.outputs.names.len() <= MAX_REFERENCE_VARIABLES);
        for csv in [a.outputs.csv_fmi2(), a.outputs.csv_fmi3::<M>()] {
            assert!(csv.len() < 1_000_000, "{}: {} bytes", M::MODEL_IDENTIFIER, csv.len());
            assert!(csv.starts_with("\"time\",\""), "{csv:.40}");
            assert_eq!(csv.lines().count(), 1002);
        }
        if let Some(inputs) = &a.inputs {
            assert!(inputs.csv_fmi2().len() < 1_000_000);
        }
    }

    #[test]
    fn every_model_has_a_reference_under_the_limits() {
        check::<TwoLinkArm>(2);
        check::<OftcController>(8);
        check::<FidcController>(10);
        check::<TrajectoryGenerator>(0);
    }

    #[test]
    fn the_fmi3_csv_writes_an_array_as_one_column() {
        let a = reference_result::<TwoLinkArm>().unwrap();
        let csv = a.outputs.csv_fmi3::<TwoLinkArm>();
        assert_eq!(csv.lines().next().unwrap(), "\"time\",\"q\",\"qd\",\"q_meas\"");
        let first = csv.lines().nth(1).unwrap();
        assert_eq!(first.split(',').nth(1).unwrap().split(' ').count(), 2, "{first}");
        let fmi2 = a.outputs.csv_fmi2();
        assert!(fmi2.starts_with("\"time\",\"q[1]\",\"q[2]\",\"qd[1]\""), "{fmi2:.60}");
    }

    #[test]
    fn an_input_without_a_signal_is_an_error() {
        assert_eq!(input_signal("dist_amp[1]", 0.0), None);
        assert_eq!(input_signal("q_ref[1]", 0.25), Some(1.0));
        assert!(input_rows(&["q[1]", "dist_amp[1]"], &[0.0]).is_err());
    }

    #[test]
    fn inputs_between_the_rows_are_interpolated_linearly() {
        let time = [0.0, 1.0, 2.0];
        let rows = vec![vec![0.0], vec![10.0], vec![30.0]];
        assert_eq!(interpolate(&time, &rows, 0.25, 0), 2.5);
        assert_eq!(interpolate(&time, &rows, 1.0, 0), 10.0);
        assert_eq!(interpolate(&time, &rows, 1.5, 0), 20.0);
        assert_eq!(interpolate(&time, &rows, 2.0, 0), 30.0);
        assert_eq!(interpolate(&time, &rows, 3.0, 0), 30.0, "held beyond the end");
    }

    #[test]
    fn the_manifest_names_the_files_it_ships() {
        let entries = ls_ref_entries::<OftcController>().unwrap();
        let names: Vec<&str> = entries.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(
            names,
            [
                "extra/org.fmi-standard.fmi-ls-ref/fmi-ls-manifest.xml",
                "extra/org.fmi-standard.fmi-ls-ref/OftcController_out.csv",
                "extra/org.fmi-standard.fmi-ls-ref/OftcController_in.csv"
            ]
        );
        let manifest = String::from_utf8(entries[0].1.clone()).unwrap();
        assert!(manifest.contains("source=\"OftcController_out.csv\" role=\"result\""), "{manifest}");
        assert!(manifest.contains("source=\"OftcController_in.csv\" role=\"testcase\""), "{manifest}");
        let generator = ls_ref_entries::<TrajectoryGenerator>().unwrap();
        assert_eq!(generator.len(), 2, "no inputs, no _in.csv");
        assert_eq!(
            ref_opt(),
            "StartTime, 0.0\nStopTime, 1.0\nStepSize, 5e-5\nRelTol, 1e-6\nOutputIntervalLength, 0.001\n"
        );
    }
}
