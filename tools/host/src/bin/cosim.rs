//! `cosim`: the native co-simulation runner. Loads TwoLinkArm.fmu and a controller FMU the
//! way any importer does (unzip, dlopen or LoadLibrary, the FMI 2.0 C ABI; `robot_arm_host::importer`),
//! configures both from the SSP parameter sets under `fmu/<crate>/presets/` (plus `--set`
//! overrides), couples them Gauss–Seidel (controller first) exactly as `tools/cosim.py`
//! does, and writes the recorded signals (CSV) and the metrics of `cosim.metrics()` (JSON).
//!
//! ```text
//! cosim FILE.ssp [--step H] [--stop T] [--start T0] [--scheme gauss-seidel|jacobi]
//!       [--parameter-set NAME]... [--set COMPONENT.VAR=VALUE]... [--csv FILE | --raw FILE] [--metrics FILE] [--quiet]
//! cosim [--controller PRESET] [--plant PRESET] [--step H] [--stop T] [--start T0]
//!       [--fmu-dir DIR] [--presets DIR] [--set plant.NAME=VALUE]... [--set controller.NAME=VALUE]...
//!       [--scheme gauss-seidel|jacobi] [--csv FILE] [--metrics FILE] [--quiet] [--list]
//! ```
//!
//! Defaults: the paper's scenario (controller `oftc`, plant `nominal`, 50 µs, 10 s,
//! `target/fmu`, the presets of the source tree it was built from). A preset is named by its
//! `ssv:ParameterSet/@name`; `--list` prints them all. The metrics JSON goes to stdout unless
//! `--metrics` names a file (or `--quiet`). Exit status 0 on success, 2 if an FMI call
//! failed or a start value could not be set (the reason and the FMUs' log on stderr; the CSV
//! holds the rows up to the failure and the metrics file says `"status": "failed"`), 1 for
//! usage errors (an unknown preset among them).
//!
//! With an `.ssp` file (any SSP 1.0 system of FMI 2.0 Co-Simulation FMUs;
//! `robot_arm_host::system` documents the order, the initialization and the checks) the
//! components, connections and parameter sets come from the package; the CSV has `t` and
//! every output connector (`component.variable`) at each communication point; the metrics
//! JSON is written when the system is a TwoLinkArm with one of our controllers. Exit 1 for
//! a bad SSP or option (missing FMU, unknown connector, type mismatch, algebraic loop, zip
//! slip, truncated zip), 2 when an FMI call fails. `--controller`/`--plant` keep their own
//! two-FMU loop (reference computed by the runner); on `target/ssp/{OftcArm,FidcArm}.ssp`
//! the SSP path gives the same numbers bit for bit (tests/python/test_ssp.py).

#![forbid(unsafe_code)]

use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::process::ExitCode;

use robot_arm_host::runner::{
    self, Component, Config, CsvSink, DEFAULT_PLANT, PLANT_MODEL, RawSink, Scheme, Sink,
};
use robot_arm_host::ssp::{DEFAULT_PRESET_DIR, Presets};
use robot_arm_host::system;

const USAGE: &str = "usage: cosim FILE.ssp [--step H] [--stop T] [--start T0] [--scheme gauss-seidel|jacobi] \
[--parameter-set NAME]... [--set COMPONENT.VAR=VALUE]... [--csv FILE | --raw FILE] [--metrics FILE] [--quiet]\n   or: cosim [--controller PRESET] [--plant PRESET] [--step H] [--stop T] [--start T0] \
[--fmu-dir DIR] [--presets DIR] [--set plant.NAME=VALUE]... [--set controller.NAME=VALUE]... \
[--scheme gauss-seidel|jacobi] [--csv FILE | --raw FILE] [--metrics FILE] [--quiet] [--list]\n\
   --raw FILE: the --csv columns as little-endian f64 rows, no header (13 columns, 17 for OFTC; for an SSP: t and\n\
   every output connector, Integer and Boolean as f64)";

struct Args {
    cfg: Config,
    csv: Option<PathBuf>,
    raw: Option<PathBuf>,
    metrics: Option<PathBuf>,
    quiet: bool,
}

fn parse_args() -> Result<Args, String> {
    let (mut controller, mut plant) = ("oftc".to_string(), DEFAULT_PLANT.to_string());
    let (mut step, mut stop, mut start) = (None, None, None);
    let (mut fmu_dir, mut preset_dir) = (PathBuf::from("target/fmu"), PathBuf::from(DEFAULT_PRESET_DIR));
    let (mut plant_sets, mut controller_sets) = (Vec::new(), Vec::new());
    let mut scheme = Scheme::GaussSeidel;
    let (mut csv, mut metrics, mut quiet, mut list) = (None, None, false, false);
    let mut raw = None;
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let (flag, inline) = match a.split_once('=') {
            Some((f, v)) if f.starts_with("--") && f != "--set" => (f.to_string(), Some(v.to_string())),
            _ => (a.clone(), None),
        };
        let mut value = || -> Result<String, String> {
            inline.clone().or_else(|| it.next()).ok_or_else(|| format!("{flag} needs a value"))
        };
        let real = |s: String| -> Result<f64, String> {
            s.trim().parse::<f64>().map_err(|_| format!("{flag}: not a number: {s:?}"))
        };
        match flag.as_str() {
            "--controller" => controller = value()?,
            "--plant" => plant = value()?,
            "--step" => step = Some(real(value()?)?),
            "--stop" => stop = Some(real(value()?)?),
            "--start" => start = Some(real(value()?)?),
            "--fmu-dir" => fmu_dir = PathBuf::from(value()?),
            "--presets" => preset_dir = PathBuf::from(value()?),
            "--scheme" => {
                scheme = match value()?.as_str() {
                    "gauss-seidel" => Scheme::GaussSeidel,
                    "jacobi" => Scheme::Jacobi,
                    v => return Err(format!("unknown scheme {v:?} (gauss-seidel, jacobi)")),
                }
            }
            "--set" => {
                let v = value()?;
                let (target, rest) = v
                    .split_once('.')
                    .ok_or_else(|| format!("--set {v}: use plant.NAME=VALUE or controller.NAME=VALUE"))?;
                let (name, val) = rest.split_once('=').ok_or_else(|| format!("--set {v}: missing =VALUE"))?;
                let entry = (name.to_string(), val.to_string());
                match target {
                    "plant" => plant_sets.push(entry),
                    "controller" => controller_sets.push(entry),
                    _ => return Err(format!("--set {v}: prefix must be plant. or controller.")),
                }
            }
            "--csv" => csv = Some(PathBuf::from(value()?)),
            "--raw" => raw = Some(PathBuf::from(value()?)),
            "--metrics" => metrics = Some(PathBuf::from(value()?)),
            "--quiet" => quiet = true,
            "--list" => list = true,
            "-h" | "--help" => {
                println!("{USAGE}");
                std::process::exit(0);
            }
            other => return Err(format!("unknown argument {other:?}")),
        }
    }
    let presets = Presets::load(&preset_dir)?;
    if list {
        for p in &presets.presets {
            let role = if p.model == PLANT_MODEL { "--plant" } else { "--controller" };
            println!("{role} {:?}\t{}\t{}\t{}", p.key(), p.model, p.path.display(), p.set.description);
        }
        std::process::exit(0);
    }
    let mut cfg = Config::paper(&presets, &controller, fmu_dir)?;
    cfg.plant = Component::new(presets.find(&plant, &[PLANT_MODEL], "plant")?);
    cfg.plant.overrides = plant_sets;
    cfg.controller.overrides = controller_sets;
    cfg.scheme = scheme;
    cfg.step = step.unwrap_or(cfg.step);
    cfg.stop = stop.unwrap_or(cfg.stop);
    cfg.start = start.unwrap_or(cfg.start);
    cfg.steps()?;
    if csv.is_some() && raw.is_some() {
        return Err("--csv and --raw: give one".into());
    }
    Ok(Args { cfg, csv, raw, metrics, quiet })
}

enum Out {
    None,
    Csv(CsvSink),
    Raw(RawSink<BufWriter<std::fs::File>>),
}

impl Sink for Out {
    #[inline]
    fn row(&mut self, row: &runner::Row<'_>) {
        match self {
            Out::Csv(c) => c.row(row),
            Out::Raw(r) => r.row(row),
            Out::None => {}
        }
    }
}

/// `cosim FILE.ssp ...`
fn run_ssp_main(argv: &[String]) -> ExitCode {
    let usage = |e: String| {
        eprintln!("cosim: {e}\n{USAGE}");
        ExitCode::from(1)
    };
    let mut opts = system::Options::default();
    let (mut file, mut csv, mut metrics, mut quiet) = (None, None, None, false);
    let mut it = argv.iter().cloned();
    while let Some(a) = it.next() {
        let (flag, inline) = match a.split_once('=') {
            Some((f, v)) if f.starts_with("--") && f != "--set" => (f.to_string(), Some(v.to_string())),
            _ => (a.clone(), None),
        };
        let mut value = || -> Result<String, String> {
            inline.clone().or_else(|| it.next()).ok_or_else(|| format!("{flag} needs a value"))
        };
        let real = |s: String| -> Result<f64, String> {
            s.trim().parse::<f64>().map_err(|_| format!("{flag}: not a number: {s:?}"))
        };
        let r: Result<(), String> = (|| {
            match flag.as_str() {
                "--step" => opts.step = Some(real(value()?)?),
                "--stop" => opts.stop = Some(real(value()?)?),
                "--start" => opts.start = Some(real(value()?)?),
                "--scheme" => {
                    opts.scheme = Some(match value()?.as_str() {
                        "gauss-seidel" => Scheme::GaussSeidel,
                        "jacobi" => Scheme::Jacobi,
                        v => return Err(format!("unknown scheme {v:?} (gauss-seidel, jacobi)")),
                    })
                }
                "--parameter-set" => opts.parameter_sets.push(value()?),
                "--set" => {
                    let v = value()?;
                    let (target, rest) =
                        v.split_once('.').ok_or_else(|| format!("--set {v}: use COMPONENT.NAME=VALUE"))?;
                    let (name, val) =
                        rest.split_once('=').ok_or_else(|| format!("--set {v}: missing =VALUE"))?;
                    opts.sets.push((target.to_string(), name.to_string(), val.to_string()));
                }
                "--csv" | "--raw" => {
                    if csv.is_some() {
                        return Err("--csv and --raw: give one".into());
                    }
                    csv = Some(PathBuf::from(value()?));
                    opts.raw = flag == "--raw";
                }
                "--metrics" => metrics = Some(PathBuf::from(value()?)),
                "--quiet" => quiet = true,
                "-h" | "--help" => {
                    println!("{USAGE}");
                    std::process::exit(0);
                }
                f if !f.starts_with("--") && file.is_none() => file = Some(PathBuf::from(f)),
                other => return Err(format!("unknown argument {other:?}")),
            }
            Ok(())
        })();
        if let Err(e) = r {
            return usage(e);
        }
    }
    let Some(file) = file else { return usage("no .ssp file".into()) };
    let mut out = match &csv {
        None => None,
        Some(p) => match std::fs::File::create(p) {
            Ok(f) => Some(BufWriter::with_capacity(1 << 20, f)),
            Err(e) => return usage(format!("{}: {e}", p.display())),
        },
    };
    let result = system::run_ssp(&file, &opts, out.as_mut().map(|w| w as &mut dyn Write));
    match result {
        Ok(o) => {
            let mut ok = true;
            if let Some(json) = &o.metrics {
                match &metrics {
                    Some(p) => {
                        if let Err(e) = std::fs::write(p, json) {
                            eprintln!("cosim: {}: {e}", p.display());
                            ok = false;
                        }
                    }
                    None if !quiet => {
                        let _ = std::io::stdout().write_all(json.as_bytes());
                    }
                    None => {}
                }
            }
            if !quiet {
                eprintln!(
                    "cosim: {} ({}), order {}, step {} s, {} steps: wall {:.4} s (loop {:.4} s)",
                    file.display(),
                    o.scheme.name(),
                    o.order.join(", "),
                    o.step,
                    o.steps,
                    o.wall_time,
                    o.loop_time
                );
                for m in &o.messages {
                    eprintln!("  {m}");
                }
            }
            if ok { ExitCode::SUCCESS } else { ExitCode::from(1) }
        }
        Err(e) => {
            eprintln!("cosim: {}: {e}", file.display());
            match e {
                system::SysError::Invalid(_) => ExitCode::from(1),
                system::SysError::Fmi { .. } => ExitCode::from(2),
            }
        }
    }
}

fn main() -> ExitCode {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    if argv.iter().any(|a| a.ends_with(".ssp") && !a.starts_with("--")) {
        return run_ssp_main(&argv);
    }
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("cosim: {e}\n{USAGE}");
            return ExitCode::from(1);
        }
    };
    let cfg = &args.cfg;
    let mut out = match (&args.csv, &args.raw) {
        (Some(p), _) | (_, Some(p)) => match std::fs::File::create(p) {
            Ok(f) if args.csv.is_some() => {
                Out::Csv(CsvSink::new(BufWriter::with_capacity(1 << 20, f), cfg.is_oftc()))
            }
            Ok(f) => Out::Raw(RawSink::new(BufWriter::with_capacity(1 << 20, f), cfg.is_oftc())),
            Err(e) => {
                eprintln!("cosim: {}: {e}", p.display());
                return ExitCode::from(1);
            }
        },
        (None, None) => Out::None,
    };
    let result = runner::run(cfg, &mut out);
    let csv_ok = match out {
        Out::Csv(c) => c.finish().map_err(|e| eprintln!("cosim: writing the CSV: {e}")).is_ok(),
        Out::Raw(r) => r.finish().map_err(|e| eprintln!("cosim: writing the raw trajectory: {e}")).is_ok(),
        Out::None => true,
    };
    let write_metrics = |text: &str| -> bool {
        match &args.metrics {
            Some(p) => match std::fs::write(p, text) {
                Ok(()) => true,
                Err(e) => {
                    eprintln!("cosim: {}: {e}", p.display());
                    false
                }
            },
            None => {
                if !args.quiet {
                    let _ = std::io::stdout().write_all(text.as_bytes());
                }
                true
            }
        }
    };
    match result {
        Ok(o) => {
            let json = o.metrics.json(cfg, o.steps, o.wall_time, o.loop_time);
            let ok = write_metrics(&json);
            if !args.quiet {
                eprintln!(
                    "cosim: {} ({}) + {} ({}), {}, step {} s, {} steps: wall {:.4} s (loop {:.4} s, {:.0} ns/step)",
                    cfg.controller.model(),
                    cfg.controller.key(),
                    cfg.plant.model(),
                    cfg.plant.key(),
                    cfg.scheme.name(),
                    cfg.step,
                    o.steps,
                    o.wall_time,
                    o.loop_time,
                    o.loop_time / o.steps as f64 * 1e9
                );
                for m in &o.messages {
                    eprintln!("  {m}");
                }
            }
            if ok && csv_ok { ExitCode::SUCCESS } else { ExitCode::from(1) }
        }
        Err(f) => {
            eprintln!("cosim: {} at t = {} s", f.error, f.time);
            let msg = f.error.to_string();
            let json = format!(
                "{{\n  \"controller\": {},\n  \"label\": {},\n  \"plant\": {},\n  \"scheme\": \"{}\",\n  \"step_s\": {},\n  \"stop_s\": {},\n  \
                 \"status\": \"failed\",\n  \"function\": \"{}\",\n  \"failed_at_s\": {},\n  \"error\": {}\n}}\n",
                runner::json_string(cfg.controller.key()),
                runner::json_string(cfg.controller.preset.set.label()),
                runner::json_string(cfg.plant.key()),
                cfg.scheme.name(),
                runner::num(cfg.step),
                runner::num(cfg.stop),
                f.error.function,
                runner::num(f.time),
                runner::json_string(&msg)
            );
            write_metrics(&json);
            ExitCode::from(2)
        }
    }
}
