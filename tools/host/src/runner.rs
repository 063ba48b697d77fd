//! The native co-simulation master behind the `cosim` binary and `fmu_bench`.
//!
//! It makes exactly the FMI calls of the fmpy master in `tools/cosim.py`
//! (`run_closed_loop`), in the same order and with the same values, so the recorded signals
//! are bitwise equal: load TwoLinkArm, then the controller; `fmi2SetupExperiment(start,
//! stop)` on both; the start values one `fmi2SetXXX` per variable (plant, then controller:
//! each component's parameter set from `fmu/<crate>/presets/*.ssv` in file order, with the
//! `--set` overrides merged in like `dict.update`); `fmi2EnterInitializationMode` on both;
//! plant outputs → controller inputs (with the reference at t0), controller outputs → plant
//! `tau`; `fmi2ExitInitializationMode` (controller, plant); then per communication point t_k:
//!
//! ```text
//! controller.SetReal(inputs(t_k)); controller.DoStep(t_k, h_k); controller.GetReal(outputs)
//! plant.SetReal(tau);              plant.DoStep(t_k, h_k);      plant.GetReal(q, qd)
//! ```
//!
//! with t_k = start + step·k (t_n = stop) and h_k = t_{k+1} − t_k, as numpy computes them;
//! finally Terminate + FreeInstance (controller, plant). Signals are streamed to a [`Sink`]
//! row by row; the metrics of `cosim.metrics()` are accumulated on the fly in the same
//! summation order as numpy, so memory does not grow with the run length.
//!
//! The system is two [`Component`]s (an FMU, a parameter set, overrides) and the fixed
//! closed-loop connections of [`ControllerKind`]; an SSP system file would supply the
//! components and connections instead.

#![forbid(unsafe_code)]

use std::path::{Path, PathBuf};
use std::time::Instant;

use robot_arm_fmu::fmi::Status;

use crate::importer::{Error, Fmu, Instance, RawStatus, VarType};
use crate::ssp::{Preset, Presets, Value};

pub const TWO_PI: f64 = 2.0 * std::f64::consts::PI;

/// The plant's model.
pub const PLANT_MODEL: &str = "TwoLinkArm";
/// The plant scenario of the paper.
pub const DEFAULT_PLANT: &str = "nominal";
/// The controller models the closed loop can connect.
pub const CONTROLLER_MODELS: [&str; 2] = ["OftcController", "FidcController"];

/// How a controller model connects to the plant (its inputs and outputs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ControllerKind {
    /// OftcController: measures q only; outputs tau and the observer's estimate.
    Oftc,
    /// FidcController: measures q and qd; outputs tau.
    Fidc,
}

impl ControllerKind {
    pub fn of_model(model: &str) -> Option<ControllerKind> {
        match model {
            "OftcController" => Some(ControllerKind::Oftc),
            "FidcController" => Some(ControllerKind::Fidc),
            _ => None,
        }
    }
}

/// One FMU of the system: its model, its parameter set and the `--set` overrides.
#[derive(Clone, Debug)]
pub struct Component {
    /// The preset (an SSP parameter set) that configures it; its model names the FMU.
    pub preset: Preset,
    /// Start values by name, in order, applied after the preset (value as text: a number,
    /// true/false, or [a, b, ...] for NAME[1], NAME[2], ...).
    pub overrides: Vec<(String, String)>,
}

impl Component {
    pub fn new(preset: &Preset) -> Component {
        Component { preset: preset.clone(), overrides: Vec::new() }
    }

    pub fn model(&self) -> &str {
        &self.preset.model
    }

    pub fn key(&self) -> &str {
        self.preset.key()
    }

    /// The start values to set, in order: the preset's parameters, then the overrides
    /// (an override of a name already listed takes its place, as `dict.update` does).
    pub fn start_values(&self) -> Vec<StartValue> {
        let origin = self.preset.path.display().to_string();
        let mut out: Vec<StartValue> = self
            .preset
            .set
            .parameters
            .iter()
            .map(|p| StartValue {
                name: p.name.clone(),
                value: Setting::Typed(p.value),
                origin: origin.clone(),
            })
            .collect();
        for (name, text) in &self.overrides {
            let origin = format!("--set {name}={text}");
            for (name, text) in expand(name, text) {
                let v = StartValue { name, value: Setting::Text(text), origin: origin.clone() };
                match out.iter_mut().find(|s| s.name == v.name) {
                    Some(slot) => *slot = v,
                    None => out.push(v),
                }
            }
        }
        out
    }
}

/// `[a, b]` for NAME → (NAME[1], a), (NAME[2], b); anything else as it is.
pub fn expand(name: &str, value: &str) -> Vec<(String, String)> {
    let v = value.trim();
    if v.starts_with('[') && v.ends_with(']') {
        v[1..v.len() - 1]
            .split(',')
            .enumerate()
            .map(|(i, x)| (format!("{name}[{}]", i + 1), x.trim().to_string()))
            .collect()
    } else {
        vec![(name.to_string(), value.to_string())]
    }
}

/// A value to set: typed (from a parameter set) or text (from the command line).
#[derive(Clone, Debug, PartialEq)]
pub enum Setting {
    Typed(Value),
    Text(String),
}

/// One start value and where it came from (for errors).
#[derive(Clone, Debug, PartialEq)]
pub struct StartValue {
    pub name: String,
    pub value: Setting,
    pub origin: String,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scheme {
    GaussSeidel,
    Jacobi,
}

impl Scheme {
    pub fn name(self) -> &'static str {
        match self {
            Scheme::GaussSeidel => "gauss-seidel",
            Scheme::Jacobi => "jacobi",
        }
    }
}

#[derive(Clone, Debug)]
pub struct Config {
    pub controller: Component,
    pub plant: Component,
    pub step: f64,
    pub stop: f64,
    pub start: f64,
    pub fmu_dir: PathBuf,
    pub scheme: Scheme,
}

impl Config {
    /// The paper's run (50 µs, 10 s, Gauss–Seidel) of controller preset `controller` with
    /// the nominal plant.
    pub fn paper(presets: &Presets, controller: &str, fmu_dir: impl Into<PathBuf>) -> Result<Config, String> {
        Ok(Config {
            controller: Component::new(presets.find(controller, &CONTROLLER_MODELS, "controller")?),
            plant: Component::new(presets.find(DEFAULT_PLANT, &[PLANT_MODEL], "plant")?),
            step: 5e-5,
            stop: 10.0,
            start: 0.0,
            fmu_dir: fmu_dir.into(),
            scheme: Scheme::GaussSeidel,
        })
    }

    pub fn controller_kind(&self) -> Result<ControllerKind, String> {
        ControllerKind::of_model(self.controller.model()).ok_or_else(|| {
            format!("{} ({}) is not a controller model", self.controller.model(), self.controller.key())
        })
    }

    pub fn is_oftc(&self) -> bool {
        self.controller_kind() == Ok(ControllerKind::Oftc)
    }

    fn grid(&self) -> Grid {
        Grid { start: self.start, stop: self.stop, step: self.step }
    }

    /// Number of communication steps; Err if stop - start is not a multiple of step
    /// (the same rule as cosim.run_closed_loop).
    pub fn steps(&self) -> Result<usize, String> {
        self.grid().steps()
    }

    /// t_k as numpy computes `start + step * arange(n + 1)` with t_n = stop.
    pub fn time(&self, k: usize, n: usize) -> f64 {
        self.grid().time(k, n)
    }
}

/// The communication points t_k = start + step·k, t_n = stop.
#[derive(Clone, Copy, Debug)]
pub struct Grid {
    pub start: f64,
    pub stop: f64,
    pub step: f64,
}

impl Grid {
    /// Number of communication steps; Err if stop - start is not a multiple of step.
    pub fn steps(&self) -> Result<usize, String> {
        if self.step.is_nan()
            || self.step <= 0.0
            || self.stop.is_nan()
            || self.start.is_nan()
            || self.stop <= self.start
        {
            return Err("need step > 0 and stop > start".into());
        }
        let n = ((self.stop - self.start) / self.step).round_ties_even();
        if n < 1.0 || (self.start + n * self.step - self.stop).abs() > 1e-9 * self.stop.abs().max(1.0) {
            return Err(format!(
                "stop - start = {} is not a multiple of step = {}",
                self.stop - self.start,
                self.step
            ));
        }
        Ok(n as usize)
    }

    /// t_k as numpy computes `start + step * arange(n + 1)` with t_n = stop.
    pub fn time(&self, k: usize, n: usize) -> f64 {
        if k == n { self.stop } else { self.start + self.step * k as f64 }
    }
}

/// What the metrics JSON says about the run besides the numbers.
pub struct Header<'a> {
    pub controller: &'a str,
    pub label: &'a str,
    pub plant: &'a str,
    pub scheme: Scheme,
    pub step: f64,
    pub is_oftc: bool,
    pub master: &'a str,
}

/// The reference of the paper at t, as armfmu.master.reference computes it: with the FMUs' libm
/// (`robot_arm_fmu::math`), so the same bits as the TrajectoryGenerator FMU on every platform.
#[inline]
pub fn reference(t: f64) -> (f64, f64, f64) {
    let (s, c) = robot_arm_fmu::math::sin_cos(TWO_PI * t);
    (s, TWO_PI * c, -(TWO_PI * TWO_PI) * s)
}

/// Plant outputs [qd1, qd2, q1, q2] (cosim._PLANT_OUT).
pub const PLANT_OUT: [&str; 4] = ["qd[1]", "qd[2]", "q[1]", "q[2]"];
pub const TAU: [&str; 2] = ["tau[1]", "tau[2]"];
pub const REF_IN: [&str; 6] = ["q_ref[1]", "q_ref[2]", "qd_ref[1]", "qd_ref[2]", "qdd_ref[1]", "qdd_ref[2]"];
pub const OFTC_IN: [&str; 8] =
    ["q[1]", "q[2]", "q_ref[1]", "q_ref[2]", "qd_ref[1]", "qd_ref[2]", "qdd_ref[1]", "qdd_ref[2]"];
pub const FIDC_IN: [&str; 10] = [
    "qd[1]",
    "qd[2]",
    "q[1]",
    "q[2]",
    "q_ref[1]",
    "q_ref[2]",
    "qd_ref[1]",
    "qd_ref[2]",
    "qdd_ref[1]",
    "qdd_ref[2]",
];
pub const OFTC_OUT: [&str; 6] = ["tau[1]", "tau[2]", "q_hat[1]", "q_hat[2]", "qd_hat[1]", "qd_hat[2]"];
pub const FIDC_OUT: [&str; 2] = ["tau[1]", "tau[2]"];

/// One communication point t_k of the recorded signals.
///
/// `rec` = [qd1, qd2, q1, q2, q_ref1, q_ref2, qd_ref1, qd_ref2, qdd_ref1, qdd_ref2] at t_k;
/// `tau` = the torque applied over [t_k, t_{k+1}] (None at t_n); `hat` = [q_hat1, q_hat2,
/// qd_hat1, qd_hat2] at t_k (OFTC only).
pub struct Row<'a> {
    pub k: usize,
    pub t: f64,
    pub rec: &'a [f64; 10],
    pub tau: Option<[f64; 2]>,
    pub hat: Option<[f64; 4]>,
}

/// Receives the rows in order k = 0..=n.
pub trait Sink {
    fn row(&mut self, row: &Row<'_>);
}

impl Sink for () {
    #[inline]
    fn row(&mut self, _row: &Row<'_>) {}
}

/// The scalar metrics of `cosim.metrics()`, accumulated row by row. Sums of squares are
/// sequential per joint in row order (what numpy's `mean(axis=0)` does for an (m, 2)
/// array), then divided by the count and square-rooted.
#[derive(Clone, Debug, Default)]
pub struct Metrics {
    stop: f64,
    tol_stop: f64,
    e_all: Acc,
    e_ss: Acc,
    tau: Acc,
    obs: Acc,
}

#[derive(Clone, Debug, Default)]
struct Acc {
    n: usize,
    sum_sq: [f64; 2],
    max_abs: [f64; 2],
}

impl Acc {
    #[inline]
    fn add(&mut self, x: [f64; 2]) {
        for (j, &xj) in x.iter().enumerate() {
            self.sum_sq[j] += xj * xj;
            let a = xj.abs();
            // np.max propagates NaN
            self.max_abs[j] =
                if a.is_nan() || self.max_abs[j].is_nan() { f64::NAN } else { self.max_abs[j].max(a) };
        }
        self.n += 1;
    }
    fn rms(&self) -> Option<[f64; 2]> {
        (self.n > 0)
            .then(|| [(self.sum_sq[0] / self.n as f64).sqrt(), (self.sum_sq[1] / self.n as f64).sqrt()])
    }
    fn max(&self) -> Option<[f64; 2]> {
        (self.n > 0).then_some(self.max_abs)
    }
}

impl Metrics {
    pub fn new(stop: f64) -> Metrics {
        Metrics { stop, tol_stop: 1e-9 * stop.abs().max(1.0), ..Default::default() }
    }

    #[inline]
    fn in_window(&self, t: f64, a: f64) -> bool {
        t >= a - self.tol_stop && t <= self.stop + self.tol_stop
    }

    #[inline]
    pub fn add(&mut self, row: &Row<'_>) {
        let r = row.rec;
        let e = [r[2] - r[4], r[3] - r[5]];
        if self.in_window(row.t, 0.0) {
            self.e_all.add(e);
        }
        if self.in_window(row.t, 2.0) {
            self.e_ss.add(e);
        }
        if let Some(tau) = row.tau {
            self.tau.add(tau);
        }
        if let Some(h) = row.hat {
            if self.in_window(row.t, 0.5) {
                self.obs.add([r[0] - h[2], r[1] - h[3]]);
            }
        }
    }

    /// The metrics JSON object, with the keys of cosim.metrics() (+ loop_time_s, steps).
    pub fn json(&self, cfg: &Config, n: usize, wall_time: f64, loop_time: f64) -> String {
        self.json_with(
            &Header {
                controller: cfg.controller.key(),
                label: cfg.controller.preset.set.label(),
                plant: cfg.plant.key(),
                scheme: cfg.scheme,
                step: cfg.step,
                is_oftc: cfg.is_oftc(),
                master: "native (tools/host/src/bin/cosim.rs)",
            },
            n,
            wall_time,
            loop_time,
        )
    }

    /// The same for any run described by `h`.
    pub fn json_with(&self, h: &Header<'_>, n: usize, wall_time: f64, loop_time: f64) -> String {
        let pair = |v: Option<[f64; 2]>| match v {
            Some([a, b]) => format!("[{}, {}]", num(a), num(b)),
            None => "[null, null]".into(),
        };
        let obs = if h.is_oftc { pair(self.obs.rms()) } else { "null".into() };
        format!(
            "{{\n  \"controller\": {},\n  \"label\": {},\n  \"plant\": {},\n  \"scheme\": \"{}\",\n  \"step_s\": {},\n  \"stop_s\": {},\n  \
             \"rms_e_0_10\": {},\n  \"rms_e_2_10\": {},\n  \"max_abs_e_2_10\": {},\n  \"peak_abs_tau\": {},\n  \
             \"rms_tau\": {},\n  \"rms_obs_qd_err\": {},\n  \"wall_time_s\": {},\n  \"loop_time_s\": {},\n  \"steps\": {},\n  \
             \"master\": {}\n}}\n",
            json_string(h.controller),
            json_string(h.label),
            json_string(h.plant),
            h.scheme.name(),
            num(h.step),
            num(self.stop),
            pair(self.e_all.rms()),
            pair(self.e_ss.rms()),
            pair(self.e_ss.max()),
            pair(self.tau.max()),
            pair(self.tau.rms()),
            obs,
            num(wall_time),
            num(loop_time),
            n,
            json_string(h.master)
        )
    }
}

/// A JSON number that parses back to the same f64 (shortest round-trip form); NaN and
/// infinities as Python's json writes them.
pub fn num(x: f64) -> String {
    if x.is_nan() {
        "NaN".into()
    } else if x.is_infinite() {
        if x > 0.0 { "Infinity".into() } else { "-Infinity".into() }
    } else {
        format!("{x:?}")
    }
}

/// How a run ended.
pub struct Outcome {
    pub steps: usize,
    pub metrics: Metrics,
    /// Whole run: load (unzip, dlopen/LoadLibrary), instantiate, initialize, loop, free (as cosim's wall_time).
    pub wall_time: f64,
    /// The stepping loop alone.
    pub loop_time: f64,
    pub messages: Vec<String>,
}

/// A failed run: the error, the time reached and the metrics up to there.
pub struct Failure {
    pub error: Error,
    pub time: f64,
    pub rows_done: usize,
}

/// Sets each start value with the `fmi2SetXXX` of the variable's type. A typed value (from
/// a parameter set) must have the variable's type; a text value is parsed as that type.
pub fn set_start_values(inst: &mut Instance<'_>, values: &[StartValue]) -> Result<(), Error> {
    for StartValue { name, value, origin } in values {
        let var = inst
            .fmu()
            .description
            .variable(name)
            .cloned()
            .ok_or_else(|| bad(inst, format!("{origin}: {} has no variable {name:?}", inst.model())))?;
        let vr = [var.value_reference];
        let typed = match value {
            Setting::Typed(v) => {
                let matches = matches!(
                    (v, var.var_type),
                    (Value::Real(_), VarType::Real)
                        | (Value::Integer(_), VarType::Integer)
                        | (Value::Boolean(_), VarType::Boolean)
                );
                if !matches {
                    return Err(bad(
                        inst,
                        format!(
                            "{origin}: {name} is {:?} in {}, the parameter set gives {} {v}",
                            var.var_type,
                            inst.model(),
                            v.type_name()
                        ),
                    ));
                }
                *v
            }
            Setting::Text(text) => match var.var_type {
                VarType::Real => {
                    Value::Real(parse_real(text).ok_or_else(|| {
                        bad(inst, format!("{origin}: {name} is Real, not a number: {text:?}"))
                    })?)
                }
                VarType::Boolean => match text.trim().to_ascii_lowercase().as_str() {
                    "true" | "1" => Value::Boolean(true),
                    "false" | "0" => Value::Boolean(false),
                    _ => {
                        return Err(bad(
                            inst,
                            format!("{origin}: {name} is Boolean, not true/false: {text:?}"),
                        ));
                    }
                },
                VarType::Integer => Value::Integer(text.trim().parse().map_err(|_| {
                    bad(inst, format!("{origin}: {name} is Integer, not an integer: {text:?}"))
                })?),
                other => return Err(bad(inst, format!("{origin}: cannot set {other:?} variable {name:?}"))),
            },
        };
        match typed {
            Value::Real(x) => inst.set_real(&vr, &[x])?,
            Value::Integer(i) => inst.set_integer(&vr, &[i])?,
            Value::Boolean(b) => inst.set_boolean(&vr, &[b])?,
        }
    }
    Ok(())
}

/// Python's float(): also "inf", "nan", "1e-3", "+2".
fn parse_real(s: &str) -> Option<f64> {
    let s = s.trim();
    match s.to_ascii_lowercase().as_str() {
        "true" => Some(1.0),
        "false" => Some(0.0),
        _ => s.parse().ok(),
    }
}

fn bad(inst: &Instance<'_>, detail: String) -> Error {
    Error {
        model: inst.model().to_string(),
        function: "set",
        status: Status::Error as RawStatus,
        detail,
        messages: vec![],
    }
}

/// A JSON string literal.
pub fn json_string(s: &str) -> String {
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

pub fn fmu_path(dir: &Path, model: &str) -> PathBuf {
    dir.join(format!("{model}.fmu"))
}

/// Runs the closed loop of `cfg`, streaming every row to `sink`.
pub fn run(cfg: &Config, sink: &mut impl Sink) -> Result<Outcome, Failure> {
    let usage = |detail: String| Failure {
        error: Error {
            model: "cosim".into(),
            function: "load",
            status: Status::Error as RawStatus,
            detail,
            messages: vec![],
        },
        time: cfg.start,
        rows_done: 0,
    };
    let n = cfg.steps().map_err(usage)?;
    let kind = cfg.controller_kind().map_err(usage)?;
    if cfg.plant.model() != PLANT_MODEL {
        return Err(usage(format!("the plant must be a {PLANT_MODEL}, not {}", cfg.plant.model())));
    }
    let wall0 = Instant::now();
    let fail0 = |error: Error| Failure { error, time: cfg.start, rows_done: 0 };
    let plant_fmu = Fmu::load(fmu_path(&cfg.fmu_dir, cfg.plant.model())).map_err(fail0)?;
    let mut plant = plant_fmu.instantiate(None, false).map_err(fail0)?;
    let ctrl_fmu = Fmu::load(fmu_path(&cfg.fmu_dir, cfg.controller.model())).map_err(fail0)?;
    let mut ctrl = ctrl_fmu.instantiate(None, false).map_err(fail0)?;

    let is_oftc = kind == ControllerKind::Oftc;
    let with_msgs = |mut e: Error, a: &Instance<'_>, b: &Instance<'_>| {
        e.messages = a.messages().into_iter().chain(b.messages()).collect();
        e
    };

    let setup = (|| -> Result<_, Error> {
        plant.setup_experiment(None, cfg.start, Some(cfg.stop))?;
        ctrl.setup_experiment(None, cfg.start, Some(cfg.stop))?;
        set_start_values(&mut plant, &cfg.plant.start_values())?;
        set_start_values(&mut ctrl, &cfg.controller.start_values())?;
        plant.enter_initialization_mode()?;
        ctrl.enter_initialization_mode()?;
        let p_out = plant_fmu.vrs(&PLANT_OUT)?;
        let p_tau = plant_fmu.vrs(&TAU)?;
        let c_in = if is_oftc { ctrl_fmu.vrs(&OFTC_IN)? } else { ctrl_fmu.vrs(&FIDC_IN)? };
        let c_out = if is_oftc { ctrl_fmu.vrs(&OFTC_OUT)? } else { ctrl_fmu.vrs(&FIDC_OUT)? };
        Ok((p_out, p_tau, c_in, c_out))
    })();
    let (p_out, p_tau, c_in, c_out) = setup.map_err(|e| fail0(with_msgs(e, &ctrl, &plant)))?;
    let in_off = if is_oftc { 2 } else { 0 };
    let n_cout = c_out.len();

    let mut metrics = Metrics::new(cfg.stop);
    let mut rec = [0.0f64; 10];
    let mut next = [0.0f64; 10];
    let fill_ref = |r: &mut [f64; 10], t: f64| {
        let (q, qd, qdd) = reference(t);
        r[4] = q;
        r[5] = q;
        r[6] = qd;
        r[7] = qd;
        r[8] = qdd;
        r[9] = qdd;
    };
    // crec: controller outputs after init (crec_prev) and after each step (crec_now)
    let mut crec_prev = [0.0f64; 6];
    let mut crec_now = [0.0f64; 6];
    let t0 = cfg.time(0, n);
    fill_ref(&mut rec, t0);

    let init = (|| -> Result<(), Error> {
        plant.get_real(&p_out, &mut rec[0..4])?;
        ctrl.set_real(&c_in, &rec[in_off..10])?;
        ctrl.get_real(&c_out, &mut crec_prev[..n_cout])?;
        plant.set_real(&p_tau, &crec_prev[0..2])?;
        ctrl.exit_initialization_mode()?;
        plant.exit_initialization_mode()?;
        Ok(())
    })();
    init.map_err(|e| fail0(with_msgs(e, &ctrl, &plant)))?;

    let hat_of = |c: &[f64; 6]| if is_oftc { Some([c[2], c[3], c[4], c[5]]) } else { None };
    let loop0 = Instant::now();
    let mut t = t0;
    for k in 0..n {
        let t_next = cfg.time(k + 1, n);
        let h = t_next - t;
        let stepped = (|| -> Result<(), Error> {
            ctrl.set_real(&c_in, &rec[in_off..10])?;
            ctrl.do_step(t, h, true)?;
            ctrl.get_real(&c_out, &mut crec_now[..n_cout])?;
            let tau = match cfg.scheme {
                Scheme::GaussSeidel => [crec_now[0], crec_now[1]],
                Scheme::Jacobi => [crec_prev[0], crec_prev[1]],
            };
            plant.set_real(&p_tau, &tau)?;
            // row k is complete: its torque and the estimate at t_k are known
            let row = Row { k, t, rec: &rec, tau: Some(tau), hat: hat_of(&crec_prev) };
            metrics.add(&row);
            sink.row(&row);
            plant.do_step(t, h, true)?;
            plant.get_real(&p_out, &mut next[0..4])?;
            Ok(())
        })();
        if let Err(e) = stepped {
            return Err(Failure { error: with_msgs(e, &ctrl, &plant), time: t, rows_done: k });
        }
        fill_ref(&mut next, t_next);
        rec = next;
        crec_prev = crec_now;
        t = t_next;
    }
    let loop_time = loop0.elapsed().as_secs_f64();
    let last = Row { k: n, t, rec: &rec, tau: None, hat: hat_of(&crec_prev) };
    metrics.add(&last);
    sink.row(&last);
    let messages: Vec<String> = ctrl.messages().into_iter().chain(plant.messages()).collect();
    // close as cosim.Slave.close: terminate + free, controller first
    let _ = ctrl.terminate();
    drop(ctrl);
    drop(ctrl_fmu);
    let _ = plant.terminate();
    drop(plant);
    drop(plant_fmu);
    let wall_time = wall0.elapsed().as_secs_f64();
    Ok(Outcome { steps: n, metrics, wall_time, loop_time, messages })
}

/// Writes the rows as CSV (header + one line per t_k; floats in shortest round-trip form).
///
/// Formatting the numbers costs several times the co-simulation itself, so it runs on a
/// writer thread: the loop only copies each row into a batch and hands full batches over a
/// bounded channel (at most a few batches in flight, so memory stays flat).
pub struct CsvSink {
    batch: Vec<[f64; 17]>,
    tx: Option<std::sync::mpsc::SyncSender<Vec<[f64; 17]>>>,
    writer: Option<std::thread::JoinHandle<std::io::Result<()>>>,
}

const CSV_BATCH: usize = 4096;

impl CsvSink {
    pub fn new<W: std::io::Write + Send + 'static>(mut out: W, oftc: bool) -> CsvSink {
        let (tx, rx) = std::sync::mpsc::sync_channel::<Vec<[f64; 17]>>(4);
        let writer = std::thread::spawn(move || -> std::io::Result<()> {
            use std::fmt::Write as _;
            let mut header = String::from(
                "t,q[1],q[2],qd[1],qd[2],q_ref[1],q_ref[2],qd_ref[1],qd_ref[2],qdd_ref[1],qdd_ref[2],tau[1],tau[2]",
            );
            if oftc {
                header.push_str(",q_hat[1],q_hat[2],qd_hat[1],qd_hat[2]");
            }
            header.push('\n');
            out.write_all(header.as_bytes())?;
            let cols = if oftc { 17 } else { 13 };
            let mut text = String::with_capacity(CSV_BATCH * 300);
            for batch in rx {
                text.clear();
                for row in &batch {
                    for (i, x) in row[..cols].iter().enumerate() {
                        if i > 0 {
                            text.push(',');
                        }
                        if !x.is_nan() {
                            let _ = write!(text, "{x:?}");
                        }
                    }
                    text.push('\n');
                }
                out.write_all(text.as_bytes())?;
            }
            out.flush()
        });
        CsvSink { batch: Vec::with_capacity(CSV_BATCH), tx: Some(tx), writer: Some(writer) }
    }

    fn send(&mut self) {
        if let Some(tx) = &self.tx {
            let full = std::mem::replace(&mut self.batch, Vec::with_capacity(CSV_BATCH));
            if tx.send(full).is_err() {
                self.tx = None; // the writer stopped on an I/O error; finish() reports it
            }
        }
    }

    /// Writes what is left and waits for the writer thread.
    pub fn finish(mut self) -> std::io::Result<()> {
        if !self.batch.is_empty() {
            self.send();
        }
        drop(self.tx.take());
        match self.writer.take().map(|w| w.join()) {
            Some(Ok(result)) => result,
            Some(Err(_)) => Err(std::io::Error::other("CSV writer thread panicked")),
            None => Ok(()),
        }
    }
}

/// Writes the rows as raw little-endian f64 values, no header: the CSV's columns (13, or 17 for
/// OFTC) in the same order, NaN where the CSV has an empty field. For programs that read the
/// trajectory back (the study runner): no formatting or parsing, the exact bits.
pub struct RawSink<W: std::io::Write> {
    out: W,
    cols: usize,
    error: Option<std::io::Error>,
}

impl<W: std::io::Write> RawSink<W> {
    pub fn new(out: W, oftc: bool) -> Self {
        RawSink { out, cols: if oftc { 17 } else { 13 }, error: None }
    }

    pub fn finish(mut self) -> std::io::Result<()> {
        match self.error.take() {
            Some(e) => Err(e),
            None => self.out.flush(),
        }
    }
}

impl<W: std::io::Write> Sink for RawSink<W> {
    #[inline]
    fn row(&mut self, row: &Row<'_>) {
        if self.error.is_some() {
            return;
        }
        let r = row.rec;
        let nan = f64::NAN;
        let [t1, t2] = row.tau.unwrap_or([nan, nan]);
        let h = row.hat.unwrap_or([nan; 4]);
        let values = [
            row.t, r[2], r[3], r[0], r[1], r[4], r[5], r[6], r[7], r[8], r[9], t1, t2, h[0], h[1], h[2], h[3],
        ];
        let mut bytes = [0u8; 17 * 8];
        for (chunk, x) in bytes.chunks_exact_mut(8).zip(&values[..self.cols]) {
            chunk.copy_from_slice(&x.to_le_bytes());
        }
        if let Err(e) = self.out.write_all(&bytes[..self.cols * 8]) {
            self.error = Some(e);
        }
    }
}

impl Sink for CsvSink {
    #[inline]
    fn row(&mut self, row: &Row<'_>) {
        let r = row.rec;
        let nan = f64::NAN; // written as an empty field
        let [t1, t2] = row.tau.unwrap_or([nan, nan]);
        let h = row.hat.unwrap_or([nan; 4]);
        self.batch.push([
            row.t, r[2], r[3], r[0], r[1], r[4], r[5], r[6], r[7], r[8], r[9], t1, t2, h[0], h[1], h[2], h[3],
        ]);
        if self.batch.len() == CSV_BATCH {
            self.send();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ssp::{Parameter, ParameterSet};

    fn component(overrides: &[(&str, &str)]) -> Component {
        let p = |name: &str, value| Parameter { name: name.into(), value };
        let set = ParameterSet {
            name: "x".into(),
            description: "X: test".into(),
            parameters: vec![
                p("law", Value::Integer(0)),
                p("Kp[1]", Value::Real(100.0)),
                p("Kp[2]", Value::Real(100.0)),
            ],
        };
        let preset = Preset { model: "OftcController".into(), path: "x.ssv".into(), set };
        let mut c = Component::new(&preset);
        c.overrides = overrides.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
        c
    }

    #[test]
    fn overrides_merge_like_dict_update() {
        let c = component(&[("Kp", "[120, 110]"), ("epsilon", "0.02"), ("law", "1")]);
        let got: Vec<(String, Setting)> = c.start_values().into_iter().map(|s| (s.name, s.value)).collect();
        let text = |s: &str| Setting::Text(s.into());
        assert_eq!(
            got,
            [
                ("law".into(), text("1")),
                ("Kp[1]".into(), text("120")),
                ("Kp[2]".into(), text("110")),
                ("epsilon".into(), text("0.02")),
            ]
        );
    }

    #[test]
    fn the_paper_configuration() {
        let presets = Presets::load(Path::new(crate::ssp::DEFAULT_PRESET_DIR)).unwrap();
        let cfg = Config::paper(&presets, "oftc_friction", "target/fmu").unwrap();
        assert_eq!(
            (cfg.controller.model(), cfg.plant.key(), cfg.is_oftc()),
            ("OftcController", "nominal", true)
        );
        assert_eq!(cfg.controller.preset.set.label(), "OFTC + HGO + observer friction");
        assert_eq!(cfg.steps(), Ok(200_000));
        assert!(Config::paper(&presets, "nominal", "target/fmu").is_err());
    }
}
