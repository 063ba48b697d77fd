//! `cosim`: the native co-simulation runner. It runs an SSP 1.0 system of FMI 2.0
//! Co-Simulation FMUs and FMI 3.0 Co-Simulation or Scheduled Execution FMUs
//! (`robot_arm_host::system`: the order, the initialization and the checks), loading the
//! FMUs the way any importer does (unzip, dlopen or LoadLibrary, the FMI 2.0 or FMI 3.0 C
//! ABI; `robot_arm_host::importer`).
//!
//! ```text
//! cosim FILE.ssp [OPTIONS]
//! cosim [--controller PRESET] [--plant PRESET] [--trajectory PRESET] [--ssp-dir DIR] [OPTIONS]
//! cosim --list [--ssp-dir DIR]
//! OPTIONS: [--step H] [--stop T] [--start T0] [--scheme gauss-seidel|jacobi]
//!          [--parameter-set NAME|FILE.ssv]... [--set COMPONENT.VAR=VALUE]...
//!          [--fmu COMPONENT=FILE.fmu]...
//!          [--out DIR [--no-signals]] [--csv FILE] [--metrics] [--quiet]
//! ```
//!
//! **Other FMUs.** `--fmu COMPONENT=FILE.fmu` runs the component with that FMU instead of
//! the SSP's, of either FMI version (e.g. `--fmu controller=target/fmu3/OftcController.fmu
//! --fmu arm=target/fmu3/TwoLinkArm.fmu`); its variables must carry the component's
//! connectors and parameters (`x[i]` is element i of an FMI 3.0 array `x`). An FMI 3.0
//! Scheduled Execution FMU (`target/fmu3/OftcControllerSE.fmu`) runs at its clock's ticks
//! t0 + k·T: at each such communication point its inputs are set,
//! `fmi3ActivateModelPartition` computes its outputs, which it holds until the next tick;
//! the step must divide T.
//!
//! **Presets.** `--controller PRESET` picks the system of `--ssp-dir` (default
//! `target/ssp`; `OftcArm.ssp`, `FidcArm.ssp`) that ships a controller set of that name
//! (`resources/controller/*.ssv`, by `ssv:ParameterSet/@name`) and applies it, then
//! `--plant PRESET` (`resources/arm/`) and `--trajectory PRESET` (`resources/trajectory/`)
//! if given: the same as `cosim SYSTEM.ssp --parameter-set CONTROLLER --parameter-set PLANT
//! ...`. Without a file or `--controller`: the paper's `oftc`. Without `--plant`, the arm
//! keeps its FMU's start values (the paper's arm, set `nominal`). `--list` prints the sets.
//!
//! **Parameters.** A component's bindings in the `.ssd` are replaced by the first
//! `--parameter-set` naming its parameters; later sets and `--set` are merged in like
//! Python's `dict.update` (order kept). A set is a name of the SSP or a `.ssv` file; its
//! parameters are plain names (all of one component) or `COMPONENT.VARIABLE`. `--set`
//! takes a number, true/false or `[a, b]` (for NAME[1], NAME[2]); it is for people, a
//! program writes a `.ssv`.
//!
//! **Results.** `--out DIR` writes `DIR/result.json` and, unless `--no-signals`,
//! `DIR/signals.npy`. The manifest:
//!
//! ```text
//! {"format": "robot-arm-cosim-result", "version": 1, "status": "ok" | "failed",
//!  "system", "scheme", "start", "stop", "step", "steps", "steps_done",
//!  "order": [component names in step order],
//!  "components": [{"name", "model", "fmi_version": "2.0" | "3.0",
//!                  "interface": "CoSimulation" | "ScheduledExecution",
//!                  "fmu": the SSP's source or "--fmu NAME=FILE",
//!                  "parameter_sets": [names applied, in order]}],
//!  "columns": ["t", "component.output"..., "component.input"...],
//!  "data": "signals.npy" | null, "rows": N | null,
//!  "failure": null | {"component", "model", "function", "status", "time", "detail",
//!                     "messages": [{"model", "status", "category", "message"}...]},
//!  "metrics": null | {...}, "log": [log records], "timing": {"wall_s", "loop_s"}}
//! ```
//!
//! `signals.npy` is a numpy `.npy` (format 1.0) of little-endian f64, rows × columns: per
//! communication point t_k, `t`, every output connector at t_k, then every connected input
//! as held over [t_k, t_k+1] (NaN in the last row, and in a failed step's row for the
//! inputs not set yet). A failed run keeps the rows up to and including its failing step.
//! `status` names are those of `armfmu.fmi.status_name`. `--csv FILE` writes the same
//! columns as text (NaN as an empty field). `--metrics` adds the arm metrics of
//! `robot_arm_host::system::metrics` (the system must have the arm's columns); without
//! `--out` they go to stdout.
//!
//! Exit status 0 on success, 2 if an FMI call failed or a start value could not be set
//! (the reason and the FMUs' log on stderr and in the manifest), 1 for a bad SSP, option or
//! preset (missing FMU, unknown connector, type mismatch, algebraic loop, zip slip,
//! truncated zip, unknown parameter set, an `--fmu` whose variables lack a connector, a
//! step that does not divide a Scheduled Execution clock's interval) and for output errors.

#![forbid(unsafe_code)]

use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use robot_arm_host::system::archive::parameter_sets_in;
use robot_arm_host::system::metrics::ArmMetrics;
use robot_arm_host::system::record::{CsvRecorder, NpyRecorder, Recorder, Recorders};
use robot_arm_host::system::{self, Options, Outcome, Scheme, Written};

const USAGE: &str = "usage: cosim FILE.ssp [OPTIONS]
   or: cosim [--controller PRESET] [--plant PRESET] [--trajectory PRESET] [--ssp-dir DIR] [OPTIONS]
   or: cosim --list [--ssp-dir DIR]
OPTIONS: [--step H] [--stop T] [--start T0] [--scheme gauss-seidel|jacobi]
         [--parameter-set NAME|FILE.ssv]... [--set COMPONENT.VAR=VALUE]...
         [--fmu COMPONENT=FILE.fmu]...
         [--out DIR [--no-signals]] [--csv FILE] [--metrics] [--quiet]

--fmu COMPONENT=FILE.fmu  run COMPONENT with FILE (FMI 2.0 or FMI 3.0) instead of the SSP's FMU;
    its variables must carry the component's connectors (x[i] = element i of an FMI 3.0 array x),
    e.g. --fmu controller=target/fmu3/OftcController.fmu --fmu arm=target/fmu3/TwoLinkArm.fmu.
    An FMI 3.0 Scheduled Execution FMU (target/fmu3/OftcControllerSE.fmu) is activated at its
    clock's ticks t0 + k*T (inputs set, fmi3ActivateModelPartition, outputs read); --step must
    divide T. result.json names each component's fmi_version, interface and fmu.
Exit status: 0 ok; 2 an FMI call failed or a start value could not be set; 1 a bad SSP, option,
    preset, connector, step or output.";

/// The systems `--controller` chooses from.
const SYSTEMS: [&str; 2] = ["OftcArm.ssp", "FidcArm.ssp"];
const SIGNALS: &str = "signals.npy";

#[derive(Default)]
struct Args {
    file: Option<PathBuf>,
    controller: Option<String>,
    plant: Option<String>,
    trajectory: Option<String>,
    ssp_dir: Option<PathBuf>,
    opts: Options,
    out: Option<PathBuf>,
    no_signals: bool,
    csv: Option<PathBuf>,
    metrics: bool,
    quiet: bool,
    list: bool,
}

fn parse_args(argv: &[String]) -> Result<Args, String> {
    let mut a = Args::default();
    let mut it = argv.iter().cloned();
    while let Some(arg) = it.next() {
        let (flag, inline) = match arg.split_once('=') {
            Some((f, v)) if f.starts_with("--") && f != "--set" => (f.to_string(), Some(v.to_string())),
            _ => (arg.clone(), None),
        };
        let mut value =
            || inline.clone().or_else(|| it.next()).ok_or_else(|| format!("{flag} needs a value"));
        let real = |s: String| s.trim().parse::<f64>().map_err(|_| format!("{flag}: not a number: {s:?}"));
        match flag.as_str() {
            "--controller" => a.controller = Some(value()?),
            "--plant" => a.plant = Some(value()?),
            "--trajectory" => a.trajectory = Some(value()?),
            "--ssp-dir" => a.ssp_dir = Some(value()?.into()),
            "--step" => a.opts.step = Some(real(value()?)?),
            "--stop" => a.opts.stop = Some(real(value()?)?),
            "--start" => a.opts.start = Some(real(value()?)?),
            "--scheme" => a.opts.scheme = Some(Scheme::parse(&value()?)?),
            "--parameter-set" => a.opts.parameter_sets.push(value()?),
            "--fmu" => {
                let v = value()?;
                let (component, file) = v
                    .split_once('=')
                    .filter(|(c, f)| !c.is_empty() && !f.is_empty())
                    .ok_or_else(|| format!("--fmu {v}: use COMPONENT=FILE.fmu"))?;
                a.opts.fmus.push((component.to_string(), PathBuf::from(file)));
            }
            "--set" => {
                let v = value()?;
                let (target, rest) =
                    v.split_once('.').ok_or_else(|| format!("--set {v}: use COMPONENT.NAME=VALUE"))?;
                let (name, val) = rest.split_once('=').ok_or_else(|| format!("--set {v}: missing =VALUE"))?;
                a.opts.sets.push((target.to_string(), name.to_string(), val.to_string()));
            }
            "--out" => a.out = Some(value()?.into()),
            "--no-signals" => a.no_signals = true,
            "--csv" => a.csv = Some(value()?.into()),
            "--metrics" => a.metrics = true,
            "--quiet" => a.quiet = true,
            "--list" => a.list = true,
            "-h" | "--help" => {
                println!("{USAGE}");
                std::process::exit(0);
            }
            f if !f.starts_with("--") && a.file.is_none() => a.file = Some(PathBuf::from(f)),
            other => return Err(format!("unknown argument {other:?}")),
        }
    }
    if a.file.is_some() && (a.controller.is_some() || a.plant.is_some() || a.trajectory.is_some()) {
        return Err("give an .ssp file or --controller/--plant/--trajectory, not both".into());
    }
    if a.no_signals && a.out.is_none() {
        return Err("--no-signals needs --out DIR".into());
    }
    Ok(a)
}

/// The sets of each system of `dir` in `resources/<component>/`: (system file, component, set name, description).
fn shipped_sets(dir: &Path) -> Result<Vec<(PathBuf, String, String, String)>, String> {
    let mut out = Vec::new();
    for name in SYSTEMS {
        let path = dir.join(name);
        for (entry, set) in parameter_sets_in(&path)? {
            let component = entry.strip_prefix("resources/").and_then(|r| r.split_once('/')).map(|(c, _)| c);
            if let Some(c) = component {
                out.push((path.clone(), c.to_string(), set.name.clone(), set.description.clone()));
            }
        }
    }
    Ok(out)
}

/// `--controller/--plant/--trajectory` → the system file and its parameter sets, first.
fn from_presets(a: &mut Args) -> Result<PathBuf, String> {
    let dir = a.ssp_dir.clone().unwrap_or_else(|| PathBuf::from("target/ssp"));
    let sets = shipped_sets(&dir)?;
    let names = |component: &str| {
        let mut v: Vec<String> =
            sets.iter().filter(|s| s.1 == component).map(|s| format!("{:?}", s.2)).collect();
        v.dedup();
        v.join(", ")
    };
    let controller = a.controller.clone().unwrap_or_else(|| "oftc".into());
    let file = sets
        .iter()
        .find(|s| s.1 == "controller" && s.2 == controller)
        .map(|s| s.0.clone())
        .ok_or_else(|| {
            format!("unknown controller preset {controller:?} (controller presets: {})", names("controller"))
        })?;
    let mut chosen = vec![controller];
    for (component, preset) in [("arm", &a.plant), ("trajectory", &a.trajectory)] {
        if let Some(p) = preset {
            if !sets.iter().any(|s| s.0 == file && s.1 == component && &s.2 == p) {
                return Err(format!(
                    "unknown {component} preset {p:?} ({component} presets: {})",
                    names(component)
                ));
            }
            chosen.push(p.clone());
        }
    }
    chosen.append(&mut a.opts.parameter_sets);
    a.opts.parameter_sets = chosen;
    Ok(file)
}

fn list(a: &Args) -> Result<(), String> {
    let dir = a.ssp_dir.clone().unwrap_or_else(|| PathBuf::from("target/ssp"));
    let flag = |c: &str| match c {
        "controller" => "--controller",
        "arm" => "--plant",
        _ => "--trajectory",
    };
    let mut seen = Vec::new();
    for (file, component, name, description) in shipped_sets(&dir)? {
        if !seen.contains(&(component.clone(), name.clone())) {
            println!("{} {name:?}\t{}\t{description}", flag(&component), file.display());
            seen.push((component, name));
        }
    }
    Ok(())
}

/// The recorders the options ask for.
struct Outputs {
    npy: Option<NpyRecorder>,
    csv: Option<CsvRecorder<BufWriter<std::fs::File>>>,
    metrics: Option<ArmMetrics>,
}

impl Outputs {
    fn create(a: &Args) -> Result<Outputs, String> {
        let npy = match &a.out {
            Some(dir) if !a.no_signals => {
                std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
                Some(NpyRecorder::create(&dir.join(SIGNALS)).map_err(|e| e.to_string())?)
            }
            Some(dir) => {
                std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
                None
            }
            None => None,
        };
        let csv = match &a.csv {
            Some(p) => {
                let f = std::fs::File::create(p).map_err(|e| format!("{}: {e}", p.display()))?;
                Some(CsvRecorder::new(BufWriter::with_capacity(1 << 20, f)))
            }
            None => None,
        };
        Ok(Outputs { npy, csv, metrics: a.metrics.then(ArmMetrics::default) })
    }

    fn recorders(&mut self) -> Recorders<'_> {
        let mut all: Vec<&mut dyn Recorder> = Vec::new();
        if let Some(r) = &mut self.npy {
            all.push(r);
        }
        if let Some(r) = &mut self.csv {
            all.push(r);
        }
        if let Some(r) = &mut self.metrics {
            all.push(r);
        }
        Recorders(all)
    }
}

/// The manifest, the metrics and the report on stderr; the exit status.
fn report(a: &Args, file: &Path, o: &Outcome, outputs: &Outputs) -> ExitCode {
    let metrics = match (&o.failure, &outputs.metrics) {
        (None, Some(m)) => m.json(),
        _ => None,
    };
    if let Some(dir) = &a.out {
        let data = outputs.npy.as_ref().map(|n| (SIGNALS, n.rows()));
        let text = o.manifest(&Written { data, metrics: metrics.as_deref() });
        let path = dir.join("result.json");
        if let Err(e) = std::fs::write(&path, text) {
            eprintln!("cosim: {}: {e}", path.display());
            return ExitCode::from(1);
        }
    } else if let (Some(m), false) = (&metrics, a.quiet) {
        println!("{m}");
    }
    if let Some(f) = &o.failure {
        eprintln!("cosim: {}: {} ({}) {f}", file.display(), f.component, f.error.model);
        return ExitCode::from(2);
    }
    if !a.quiet {
        eprintln!(
            "cosim: {} ({}), order {}, step {} s, {} steps: wall {:.4} s (loop {:.4} s)",
            file.display(),
            o.scheme.name(),
            o.order.join(", "),
            o.grid.step,
            o.steps,
            o.wall_time,
            o.loop_time
        );
        o.log.iter().for_each(|m| eprintln!("  {m}"));
    }
    ExitCode::SUCCESS
}

fn main() -> ExitCode {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    let usage = |e: String| {
        eprintln!("cosim: {e}\n{USAGE}");
        ExitCode::from(1)
    };
    let mut a = match parse_args(&argv) {
        Ok(a) => a,
        Err(e) => return usage(e),
    };
    if a.list {
        return list(&a).map_or_else(usage, |()| ExitCode::SUCCESS);
    }
    let file = match a.file.clone() {
        Some(f) => f,
        None => match from_presets(&mut a) {
            Ok(f) => f,
            Err(e) => return usage(e),
        },
    };
    let mut outputs = match Outputs::create(&a) {
        Ok(o) => o,
        Err(e) => return usage(e),
    };
    let result = system::run_ssp(&file, &a.opts, &mut outputs.recorders());
    match result {
        Ok(o) => report(&a, &file, &o, &outputs),
        Err(e) => {
            eprintln!("cosim: {}: {e}", file.display());
            ExitCode::from(1)
        }
    }
}
