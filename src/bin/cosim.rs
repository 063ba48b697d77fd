//! `cosim`: the native co-simulation runner. Loads TwoLinkArm.fmu and a controller FMU the
//! way any importer does (unzip, dlopen, the FMI 2.0 C ABI; `robot_arm_fmu::importer`),
//! couples them Gauss–Seidel (controller first) exactly as `tools/cosim.py` does, and writes
//! the recorded signals (CSV) and the metrics of `cosim.metrics()` (JSON).
//!
//! ```text
//! cosim [--controller oftc|oftc_friction|fidc] [--step H] [--stop T] [--start T0]
//!       [--fmu-dir DIR] [--set plant.NAME=VALUE]... [--set controller.NAME=VALUE]...
//!       [--scheme gauss-seidel|jacobi] [--csv FILE] [--metrics FILE] [--quiet]
//! ```
//!
//! Defaults: the paper's scenario (oftc, 50 µs, 10 s, target/fmu). The metrics JSON goes to
//! stdout unless `--metrics` names a file (or `--quiet`). Exit status 0 on success, 2 if an
//! FMI call failed (the reason and the FMUs' log on stderr; the CSV holds the rows up to the
//! failure and the metrics file says `"status": "failed"`), 1 for usage errors.

#[path = "shared/runner.rs"]
mod runner;

use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::process::ExitCode;

use runner::{Config, Controller, CsvSink, Scheme, Sink};

const USAGE: &str = "usage: cosim [--controller oftc|oftc_friction|fidc] [--step H] [--stop T] [--start T0] \
[--fmu-dir DIR] [--set plant.NAME=VALUE]... [--set controller.NAME=VALUE]... [--scheme gauss-seidel|jacobi] \
[--csv FILE] [--metrics FILE] [--quiet]";

struct Args {
    cfg: Config,
    csv: Option<PathBuf>,
    metrics: Option<PathBuf>,
    quiet: bool,
}

fn parse_args() -> Result<Args, String> {
    let mut cfg = Config::paper(Controller::Oftc, "target/fmu");
    let (mut csv, mut metrics, mut quiet) = (None, None, false);
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let (flag, inline) = match a.split_once('=') {
            Some((f, v)) if f.starts_with("--") && f != "--set" => (f.to_string(), Some(v.to_string())),
            _ => (a.clone(), None),
        };
        let mut value = || -> Result<String, String> {
            inline.clone().or_else(|| it.next()).ok_or_else(|| format!("{flag} needs a value"))
        };
        let real = |s: String| -> Result<f64, String> { s.trim().parse::<f64>().map_err(|_| format!("{flag}: not a number: {s:?}")) };
        match flag.as_str() {
            "--controller" => {
                let v = value()?;
                cfg.controller = Controller::parse(&v).ok_or_else(|| format!("unknown controller {v:?} (oftc, oftc_friction, fidc)"))?;
            }
            "--step" => cfg.step = real(value()?)?,
            "--stop" => cfg.stop = real(value()?)?,
            "--start" => cfg.start = real(value()?)?,
            "--fmu-dir" => cfg.fmu_dir = PathBuf::from(value()?),
            "--scheme" => {
                cfg.scheme = match value()?.as_str() {
                    "gauss-seidel" => Scheme::GaussSeidel,
                    "jacobi" => Scheme::Jacobi,
                    v => return Err(format!("unknown scheme {v:?} (gauss-seidel, jacobi)")),
                }
            }
            "--set" => {
                let v = value()?;
                let (target, rest) = v.split_once('.').ok_or_else(|| format!("--set {v}: use plant.NAME=VALUE or controller.NAME=VALUE"))?;
                let (name, val) = rest.split_once('=').ok_or_else(|| format!("--set {v}: missing =VALUE"))?;
                let entry = (name.to_string(), val.to_string());
                match target {
                    "plant" => cfg.plant_params.push(entry),
                    "controller" => cfg.controller_params.push(entry),
                    _ => return Err(format!("--set {v}: prefix must be plant. or controller.")),
                }
            }
            "--csv" => csv = Some(PathBuf::from(value()?)),
            "--metrics" => metrics = Some(PathBuf::from(value()?)),
            "--quiet" => quiet = true,
            "-h" | "--help" => {
                println!("{USAGE}");
                std::process::exit(0);
            }
            other => return Err(format!("unknown argument {other:?}")),
        }
    }
    cfg.steps()?;
    Ok(Args { cfg, csv, metrics, quiet })
}

enum Out {
    None,
    Csv(CsvSink),
}

impl Sink for Out {
    #[inline]
    fn row(&mut self, row: &runner::Row<'_>) {
        if let Out::Csv(c) = self {
            c.row(row);
        }
    }
}

fn main() -> ExitCode {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("cosim: {e}\n{USAGE}");
            return ExitCode::from(1);
        }
    };
    let cfg = &args.cfg;
    let mut out = match &args.csv {
        None => Out::None,
        Some(p) => match std::fs::File::create(p) {
            Ok(f) => Out::Csv(CsvSink::new(BufWriter::with_capacity(1 << 20, f), cfg.controller.is_oftc())),
            Err(e) => {
                eprintln!("cosim: {}: {e}", p.display());
                return ExitCode::from(1);
            }
        },
    };
    let result = runner::run(cfg, &mut out);
    let csv_ok = match out {
        Out::Csv(c) => c.finish().map_err(|e| eprintln!("cosim: writing the CSV: {e}")).is_ok(),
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
                    "cosim: {} + TwoLinkArm, {}, step {} s, {} steps: wall {:.4} s (loop {:.4} s, {:.0} ns/step)",
                    cfg.controller.model(),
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
                "{{\n  \"controller\": \"{}\",\n  \"label\": \"{}\",\n  \"scheme\": \"{}\",\n  \"step_s\": {},\n  \"stop_s\": {},\n  \
                 \"status\": \"failed\",\n  \"function\": \"{}\",\n  \"failed_at_s\": {},\n  \"error\": {}\n}}\n",
                cfg.controller.name(),
                cfg.controller.label(),
                cfg.scheme.name(),
                runner::num(cfg.step),
                runner::num(cfg.stop),
                f.error.function,
                runner::num(f.time),
                json_string(&msg)
            );
            write_metrics(&json);
            ExitCode::from(2)
        }
    }
}

fn json_string(s: &str) -> String {
    let mut o = String::with_capacity(s.len() + 2);
    o.push('"');
    for c in s.chars() {
        match c {
            '"' => o.push_str("\\\""),
            '\\' => o.push_str("\\\\"),
            '\n' => o.push_str("\\n"),
            '\r' => o.push_str("\\r"),
            '\t' => o.push_str("\\t"),
            c if (c as u32) < 0x20 => o.push_str(&format!("\\u{:04x}", c as u32)),
            c => o.push(c),
        }
    }
    o.push('"');
    o
}
