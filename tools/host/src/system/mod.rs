//! The native master: running any SSP 1.0 system of FMI 2.0 Co-Simulation FMUs and FMI 3.0
//! Co-Simulation or Scheduled Execution FMUs ([`unit`]; `cosim`).
//! It is the only host code that steps FMUs; [`run_ssp`] is [`plan`] (read and check),
//! [`initialize`] and [`step`], the rows going to a [`record::Recorder`].
//!
//! **Reading** ([`archive`], [`ssd`], [`plan`]). The `.ssp` is unzipped into a temporary
//! folder; an entry whose name would leave it (`../x`, an absolute path: "zip slip") or a
//! truncated/corrupt archive is an error. `SystemStructure.ssd` gives the components
//! (`source` relative to the archive), their connectors, the connections, the parameter
//! bindings (`.ssv` files; on a component with plain variable names, on the system with
//! names `component.variable`) and the DefaultExperiment. Every connector must be a
//! variable of its FMU with the same kind and type, every connection must go from an output
//! to an input of the same type, and an input takes at most one connection.
//!
//! **Order (Gauss–Seidel)** ([`order`]). Per communication step [t_k, t_k+1] each component
//! reads its inputs right before its `fmi2DoStep` from the latest outputs of the components
//! that feed it. The order is derived from the connections:
//! 1. components with connected inputs first, in topological order (a component after the
//!    components that feed it); a cycle is broken at the first of its components in the
//!    `.ssd`'s element order, which then reads the outputs of the others at t_k. Cycles are
//!    legal when no output in them has direct feed-through (the FMUs' ModelStructure/Outputs
//!    dependencies); a cycle through feed-through outputs is an algebraic loop and an error;
//! 2. then the *sources* (components without connected inputs). A source's outputs after
//!    `fmi2DoStep(t, h)` are its values at t + h; stepped first, it would hand its consumers
//!    the sample at t_k+1 while their other inputs are at t_k. Stepped last, every consumer
//!    samples a source at t_k (what FMI defines for inputs set before `fmi2DoStep(t_k, h)`),
//!    and since a source has no inputs nothing is lost.
//!
//! For the arm's closed loops this is controller, arm, trajectory: the controller samples
//! q(t_k) and the reference at t_k, the arm integrates with the torque just computed — the
//! exact sampled-data loop of `armfmu.master.run_closed_loop` (Gauss–Seidel), bit for bit.
//! **Jacobi:** every component gets the outputs of the end of the previous step (one step
//! of delay on every connection; what libcosim and fmpy's `simulate_ssp` do).
//!
//! **FMI 3.0** ([`unit`]): a component's FMU is FMI 3.0 when its modelDescription.xml says
//! fmiVersion="3.0". Connector and parameter names `x[i]` are element i of its array `x`;
//! each component still moves its inputs in one set and its outputs in one get per type and
//! step. A Scheduled Execution FMU runs at its clock's ticks t0 + k·T, which must be
//! communication points (the step divides T): inputs set, `fmi3ActivateModelPartition`,
//! outputs read, where a Co-Simulation FMU takes its DoStep. `--fmu NAME=FILE`
//! ([`Options::fmus`]) runs a component with another FMU than the SSP's.
//!
//! **Parameters** ([`parameters`]): the bindings, `--parameter-set`s and `--set`s, merged per
//! component. **Initialization** ([`initialize`]): instantiate, setup, start values,
//! Initialization Mode with the inputs propagated, exit. Time grid t_k = start + k·step
//! (t_n = stop), h_k = t_k+1 − t_k.
//!
//! **Recording** ([`record`], [`step`]): columns `t`, every output connector
//! (`component.variable` at t_k) and every connected input (the value held over
//! [t_k, t_k+1], NaN at t_n). [`metrics`] reduces an arm's columns to its metrics.

#![forbid(unsafe_code)]

pub mod archive;
pub mod initialize;
pub mod json;
pub mod metrics;
pub mod order;
pub mod parameters;
pub mod plan;
pub mod record;
pub mod ssd;
pub mod step;
pub mod unit;

use std::path::Path;
use std::time::Instant;

use crate::importer::{Error, LogRecord, RawStatus};

pub use plan::Plan;
pub use record::Recorder;
pub use unit::{Slave, Unit};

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

    pub fn parse(s: &str) -> Result<Scheme, String> {
        match s {
            "gauss-seidel" => Ok(Scheme::GaussSeidel),
            "jacobi" => Ok(Scheme::Jacobi),
            v => Err(format!("unknown scheme {v:?} (gauss-seidel, jacobi)")),
        }
    }
}

/// The communication points t_k = start + step·k, t_n = stop.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Grid {
    pub start: f64,
    pub stop: f64,
    pub step: f64,
}

impl Grid {
    /// Number of communication steps; Err if stop − start is not a multiple of step.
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

#[derive(Clone, Debug, Default)]
pub struct Options {
    pub step: Option<f64>,
    pub stop: Option<f64>,
    pub start: Option<f64>,
    pub scheme: Option<Scheme>,
    /// `--parameter-set NAME|FILE.ssv`, in order (see [`parameters`]).
    pub parameter_sets: Vec<String>,
    /// `--set COMPONENT.VAR=VALUE`: (component, variable, value).
    pub sets: Vec<(String, String, String)>,
    /// `--fmu COMPONENT=FILE.fmu`: the FMU a component runs instead of the SSP's (any FMI
    /// version; its variables must still carry the component's connectors).
    pub fmus: Vec<(String, std::path::PathBuf)>,
}

/// An FMI call (or a start value) that failed.
#[derive(Clone, Debug)]
pub struct Failure {
    pub component: String,
    pub error: Error,
    /// The communication point t_k of the step (start for instantiation and initialization).
    pub time: f64,
    /// Every instance's log at the failure, in the order logged.
    pub log: Vec<LogRecord>,
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} at t = {} s", self.error, self.time)
    }
}

/// A component as it ran: its name, model, FMI version ("2.0", "3.0") and interface
/// ("CoSimulation", "ScheduledExecution"), where its FMU came from and the parameter sets
/// applied (in order).
#[derive(Clone, Debug)]
pub struct ComponentInfo {
    pub name: String,
    pub model: String,
    pub fmi_version: String,
    pub interface: String,
    pub fmu: String,
    pub parameter_sets: Vec<String>,
}

/// How a run went (finished or failed).
pub struct Outcome {
    pub system: String,
    pub scheme: Scheme,
    pub grid: Grid,
    pub steps: usize,
    pub steps_done: usize,
    pub components: Vec<ComponentInfo>,
    /// Component names in step order.
    pub order: Vec<String>,
    pub columns: Vec<String>,
    pub failure: Option<Failure>,
    /// Every instance's log, in the order logged.
    pub log: Vec<LogRecord>,
    /// Whole run: unzip, load, instantiate, initialize, loop, free.
    pub wall_time: f64,
    pub loop_time: f64,
}

fn merged_log(insts: &[Slave<'_>]) -> Vec<LogRecord> {
    let mut log: Vec<LogRecord> = insts.iter().flat_map(|i| i.log()).collect();
    log.sort_by_key(|r| r.seq);
    log
}

/// Runs the SSP at `path`, every row to `recorder`. Err: a problem of the SSP, the options
/// or the recording (nothing ran); an FMI call that failed is an `Outcome` with a failure.
pub fn run_ssp(path: &Path, opts: &Options, recorder: &mut dyn Recorder) -> Result<Outcome, String> {
    let wall0 = Instant::now();
    let plan = Plan::build(path, opts)?;
    let columns = plan.columns();
    recorder.begin(&columns, &plan.grid)?;
    let start = plan.grid.start;
    let fail = |(c, error): initialize::CallError, time: f64, insts: &[Slave<'_>]| Failure {
        component: plan.component_name(c).to_string(),
        error,
        time,
        log: merged_log(insts),
    };
    let (failure, steps_done, loop_time, log) = match initialize::instantiate(&plan) {
        Err(e) => (Some(fail(e, start, &[])), 0, 0.0, Vec::new()),
        Ok(mut insts) => {
            let stepped = match initialize::initialize(&plan, &mut insts) {
                Ok(init) => step::run(&plan, &mut insts, init, recorder)?,
                Err(e) => step::Stepped { steps_done: 0, failure: Some((e, start)), loop_time: 0.0 },
            };
            let failure = stepped.failure.map(|(e, t)| fail(e, t, &insts));
            let log = merged_log(&insts);
            if failure.is_none() {
                insts.iter_mut().for_each(|i| drop(i.terminate()));
            }
            (failure, stepped.steps_done, stepped.loop_time, log)
        }
    };
    recorder.finish().map_err(|e| format!("recording: {e}"))?;
    let components = (0..plan.fmus.len())
        .map(|i| ComponentInfo {
            name: plan.component_name(i).to_string(),
            model: plan.fmus[i].model_identifier().to_string(),
            fmi_version: plan.fmus[i].fmi_version().to_string(),
            interface: plan.fmus[i].interface().to_string(),
            fmu: plan.origins[i].clone(),
            parameter_sets: plan.parameters.applied[i].clone(),
        })
        .collect();
    let order = plan.step_order.iter().map(|&i| plan.component_name(i).to_string()).collect();
    let (system, scheme, grid, steps) = (plan.ssd.name.clone(), plan.scheme, plan.grid, plan.steps);
    drop(plan);
    Ok(Outcome {
        system,
        scheme,
        grid,
        steps,
        steps_done,
        components,
        order,
        columns,
        failure,
        log,
        wall_time: wall0.elapsed().as_secs_f64(),
        loop_time,
    })
}

/// The label of a status as Python's `armfmu.fmi.status_name` writes it.
pub fn status_name(status: RawStatus) -> String {
    const NAMES: [&str; 6] = ["OK", "Warning", "Discard", "Error", "Fatal", "Pending"];
    usize::try_from(status)
        .ok()
        .and_then(|i| NAMES.get(i))
        .map_or_else(|| status.to_string(), |s| s.to_string())
}

/// A log record as JSON.
fn record_json(r: &LogRecord) -> String {
    format!(
        "{{\"model\": {}, \"status\": {}, \"category\": {}, \"message\": {}}}",
        json::string(&r.model),
        json::string(&status_name(r.status)),
        json::string(&r.category),
        json::string(&r.text)
    )
}

fn records_json(log: &[LogRecord]) -> String {
    let v: Vec<String> = log.iter().map(record_json).collect();
    format!("[{}]", v.join(", "))
}

impl Failure {
    fn json(&self) -> String {
        let e = &self.error;
        format!(
            "{{\"component\": {}, \"model\": {}, \"function\": {}, \"status\": {}, \"time\": {}, \"detail\": {}, \
             \"messages\": {}}}",
            json::string(&self.component),
            json::string(&e.model),
            json::string(e.function),
            json::string(&status_name(e.status)),
            json::num(self.time),
            json::string(&e.detail),
            records_json(&self.log)
        )
    }
}

/// What a result folder holds besides the outcome.
pub struct Written<'a> {
    /// The signals file (relative to the folder) and its row count, if written.
    pub data: Option<(&'a str, usize)>,
    /// The metrics JSON object, if computed.
    pub metrics: Option<&'a str>,
}

pub const RESULT_FORMAT: &str = "robot-arm-cosim-result";
pub const RESULT_VERSION: u32 = 1;

impl Outcome {
    /// The result manifest (`result.json`; the cosim binary documents the format).
    pub fn manifest(&self, w: &Written<'_>) -> String {
        let components: Vec<String> = self
            .components
            .iter()
            .map(|c| {
                format!(
                    "{{\"name\": {}, \"model\": {}, \"fmi_version\": {}, \"interface\": {}, \"fmu\": {}, \
                     \"parameter_sets\": {}}}",
                    json::string(&c.name),
                    json::string(&c.model),
                    json::string(&c.fmi_version),
                    json::string(&c.interface),
                    json::string(&c.fmu),
                    json::strings(&c.parameter_sets)
                )
            })
            .collect();
        let (data, rows) = match w.data {
            Some((file, rows)) => (json::string(file), rows.to_string()),
            None => ("null".into(), "null".into()),
        };
        let g = self.grid;
        format!(
            "{{\n  \"format\": \"{RESULT_FORMAT}\",\n  \"version\": {RESULT_VERSION},\n  \"status\": \"{}\",\n  \
             \"system\": {},\n  \"scheme\": \"{}\",\n  \"start\": {},\n  \"stop\": {},\n  \"step\": {},\n  \
             \"steps\": {},\n  \"steps_done\": {},\n  \"order\": {},\n  \"components\": [{}],\n  \"columns\": {},\n  \
             \"data\": {data},\n  \"rows\": {rows},\n  \"failure\": {},\n  \"metrics\": {},\n  \"log\": {},\n  \
             \"timing\": {{\"wall_s\": {}, \"loop_s\": {}}}\n}}\n",
            if self.failure.is_some() { "failed" } else { "ok" },
            json::string(&self.system),
            self.scheme.name(),
            json::num(g.start),
            json::num(g.stop),
            json::num(g.step),
            self.steps,
            self.steps_done,
            json::strings(&self.order),
            components.join(", "),
            json::strings(&self.columns),
            self.failure.as_ref().map_or_else(|| "null".into(), Failure::json),
            w.metrics.unwrap_or("null"),
            records_json(&self.log),
            json::num(self.wall_time),
            json::num(self.loop_time),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grid_is_numpys() {
        let g = Grid { start: 0.0, stop: 10.0, step: 5e-5 };
        assert_eq!(g.steps(), Ok(200_000));
        assert_eq!(g.time(3, 200_000), 3.0 * 5e-5);
        assert_eq!(g.time(200_000, 200_000), 10.0);
        assert!(Grid { start: 0.0, stop: 1.0, step: 0.3 }.steps().is_err());
        assert!(Grid { start: 0.0, stop: 1.0, step: 0.0 }.steps().is_err());
    }

    #[test]
    fn status_names_are_pythons() {
        assert_eq!(status_name(3), "Error");
        assert_eq!(status_name(0), "OK");
        assert_eq!(status_name(9), "9");
    }
}
