//! The stepping loop, Gauss–Seidel or Jacobi, with one recorded row per communication point.
//!
//! Row k holds t_k, the output cache at t_k (the values after the previous step) and the
//! inputs each component was given for [t_k, t_k+1]; the last row (t_n) has no step, so its
//! inputs are NaN. A failing step ends the loop after its row (inputs not reached yet: NaN).
//!
//! Each component's inputs go in one `Set*` call per type and its outputs come back in one
//! `Get*` per type (the plan's [`Exchange`](super::plan::Exchange)s; an FMI 3.0 array moves
//! whole). The cache holds every output as f64, which is exact for Integer and Boolean
//! values; nothing is allocated per step.
//!
//! A Scheduled Execution component runs only at its clock's ticks (every
//! [`Schedule::every`](super::plan::Schedule)-th point): its inputs set, then
//! `fmi3ActivateModelPartition(clock, t_k)`, then its outputs read, in the place a
//! Co-Simulation component takes its DoStep. Between ticks its outputs keep their values in
//! the cache and its row shows the inputs it holds.

use std::time::Instant;

use crate::importer::Error;
use crate::ssp::Value;

use super::Scheme;
use super::initialize::{CallError, Initialized};
use super::plan::{Batch, Family, Plan};
use super::record::Recorder;
use super::unit::{ArrayImages, Slave};

pub fn real(v: Value) -> f64 {
    match v {
        Value::Real(x) => x,
        Value::Integer(i) => f64::from(i),
        Value::Boolean(b) => f64::from(u8::from(b)),
    }
}

/// How the loop ended.
pub struct Stepped {
    /// Steps completed (n on success).
    pub steps_done: usize,
    /// The failed call and the communication point t_k of its step.
    pub failure: Option<(CallError, f64)>,
    pub loop_time: f64,
}

/// The values of one batch on their way to or from an FMI call, sized for the largest batch.
struct Scratch {
    reals: Vec<f64>,
    integers: Vec<i32>,
    booleans: Vec<bool>,
}

impl Scratch {
    fn for_plan(plan: &Plan) -> Scratch {
        let batches = plan.exchanges.iter().flat_map(|e| e.inputs.iter().chain(&e.outputs));
        let n = batches.map(|b| b.n_values).max().unwrap_or(0);
        Scratch { reals: vec![0.0; n], integers: vec![0; n], booleans: vec![false; n] }
    }

    /// Sets the batch's inputs: each connector's value from the cache into its place in
    /// `held` (the batch's value array: an FMI 3.0 array's other elements keep what the
    /// master set last) and into the row; then one call with the whole value array.
    fn set(
        &mut self,
        inst: &mut Slave<'_>,
        b: &Batch,
        held: &mut [f64],
        cache: &[f64],
        row: &mut [f64],
    ) -> Result<(), Error> {
        let n = b.n_values;
        for ((&s, &p), &col) in b.slots.iter().zip(&b.positions).zip(&b.columns) {
            held[p] = cache[s];
            row[col] = cache[s];
        }
        match b.family {
            Family::Real => inst.set_real(&b.vrs, held),
            Family::Integer => {
                // Exact: the cache got these values from an integer get.
                self.integers.iter_mut().zip(held.iter()).for_each(|(x, &v)| *x = v as i32);
                inst.set_integer(&b.vrs, &self.integers[..n])
            }
            Family::Boolean => {
                self.booleans.iter_mut().zip(held.iter()).for_each(|(x, &v)| *x = v != 0.0);
                inst.set_boolean(&b.vrs, &self.booleans[..n])
            }
        }
    }

    /// Reads the batch's outputs into the cache.
    fn get(&mut self, inst: &mut Slave<'_>, b: &Batch, cache: &mut [f64]) -> Result<(), Error> {
        let n = b.n_values;
        let places = b.slots.iter().zip(&b.positions);
        match b.family {
            Family::Real => {
                inst.get_real(&b.vrs, &mut self.reals[..n])?;
                places.for_each(|(&s, &p)| cache[s] = self.reals[p]);
            }
            Family::Integer => {
                inst.get_integer(&b.vrs, &mut self.integers[..n])?;
                places.for_each(|(&s, &p)| cache[s] = f64::from(self.integers[p]));
            }
            Family::Boolean => {
                inst.get_boolean(&b.vrs, &mut self.booleans[..n])?;
                places.for_each(|(&s, &p)| cache[s] = f64::from(u8::from(self.booleans[p])));
            }
        }
        Ok(())
    }
}

/// Each input batch's value array at the start of the loop: the master's images of the
/// FMI 3.0 arrays (what initialization left in them), zeros elsewhere (every place of an
/// FMI 2.0 batch is a connector, set before each call).
fn held_values(plan: &Plan, images: &[ArrayImages]) -> Vec<Vec<Vec<f64>>> {
    let batch = |b: &Batch, image: &ArrayImages| {
        let mut held = vec![0.0; b.n_values];
        for (vr, &offset) in b.vrs.iter().zip(&b.offsets) {
            if let Some(values) = image.0.get(vr) {
                held[offset..offset + values.len()].copy_from_slice(values);
            }
        }
        held
    };
    plan.exchanges
        .iter()
        .zip(images)
        .map(|(ex, image)| ex.inputs.iter().map(|b| batch(b, image)).collect())
        .collect()
}

struct Loop<'p, 'i, 'f> {
    plan: &'p Plan,
    insts: &'i mut [Slave<'f>],
    cache: Vec<f64>,
    /// Per component and input batch: the value array the master holds.
    held: Vec<Vec<Vec<f64>>>,
    row: Vec<f64>,
    scratch: Scratch,
}

/// Whether component `c` runs at communication point k: a Co-Simulation FMU always, a
/// Scheduled Execution FMU at its clock's ticks (between them it holds its inputs and
/// outputs).
fn runs(plan: &Plan, c: usize, k: usize) -> bool {
    plan.schedules[c].is_none_or(|s| k % s.every == 0)
}

impl Loop<'_, '_, '_> {
    /// Sets component `c`'s inputs from the cache (and notes them in the row).
    fn feed(&mut self, c: usize) -> Result<(), Error> {
        for (b, held) in self.plan.exchanges[c].inputs.iter().zip(&mut self.held[c]) {
            self.scratch.set(&mut self.insts[c], b, held, &self.cache, &mut self.row)?;
        }
        Ok(())
    }

    /// Notes in the row the inputs component `c` holds from its last clock tick.
    fn note_held(&mut self, c: usize) {
        for (b, held) in self.plan.exchanges[c].inputs.iter().zip(&self.held[c]) {
            for (&p, &col) in b.positions.iter().zip(&b.columns) {
                self.row[col] = held[p];
            }
        }
    }

    fn read_outputs(&mut self, c: usize) -> Result<(), Error> {
        for b in &self.plan.exchanges[c].outputs {
            self.scratch.get(&mut self.insts[c], b, &mut self.cache)?;
        }
        Ok(())
    }

    /// Component `c`'s step over [t, t + h]: DoStep, or the activation of its clock at t.
    fn advance(&mut self, c: usize, t: f64, h: f64) -> Result<(), Error> {
        match self.plan.schedules[c] {
            None => self.insts[c].do_step(t, h),
            Some(s) => self.insts[c].activate_model_partition(s.clock.vr, t),
        }
    }

    /// One communication step [t, t + h] (the k-th) of every component.
    fn step(&mut self, k: usize, t: f64, h: f64) -> Result<(), CallError> {
        let plan = self.plan;
        let order = &plan.step_order;
        match plan.scheme {
            Scheme::GaussSeidel => {
                for &c in order {
                    if !runs(plan, c, k) {
                        self.note_held(c);
                        continue;
                    }
                    self.feed(c).map_err(|e| (c, e))?;
                    self.advance(c, t, h).map_err(|e| (c, e))?;
                    self.read_outputs(c).map_err(|e| (c, e))?;
                }
            }
            Scheme::Jacobi => {
                for &c in order {
                    if runs(plan, c, k) { self.feed(c).map_err(|e| (c, e))? } else { self.note_held(c) }
                }
                for &c in order.iter().filter(|&&c| runs(plan, c, k)) {
                    self.advance(c, t, h).map_err(|e| (c, e))?;
                }
                for &c in order.iter().filter(|&&c| runs(plan, c, k)) {
                    self.read_outputs(c).map_err(|e| (c, e))?;
                }
            }
        }
        Ok(())
    }

    /// t and the cache into the row; the inputs NaN until they are set.
    fn begin_row(&mut self, t: f64) {
        let n_out = self.cache.len();
        self.row[0] = t;
        self.row[1..=n_out].copy_from_slice(&self.cache);
        self.row[1 + n_out..].fill(f64::NAN);
    }
}

/// Runs the steps from the initialized instances and the cache of Initialization Mode.
pub fn run(
    plan: &Plan,
    insts: &mut [Slave<'_>],
    init: Initialized,
    recorder: &mut dyn Recorder,
) -> Result<Stepped, String> {
    let width = 1 + plan.slots.len() + plan.inputs.iter().map(Vec::len).sum::<usize>();
    let cache = init.cache.into_iter().map(real).collect();
    let held = held_values(plan, &init.images);
    let scratch = Scratch::for_plan(plan);
    let mut lp = Loop { plan, insts, cache, held, row: vec![f64::NAN; width], scratch };
    let (grid, n) = (plan.grid, plan.steps);
    let io = |e: std::io::Error| format!("recording: {e}");
    let loop0 = Instant::now();
    let mut t = grid.start;
    for k in 0..n {
        let t_next = grid.time(k + 1, n);
        lp.begin_row(t);
        let stepped = lp.step(k, t, t_next - t);
        recorder.row(&lp.row).map_err(io)?;
        if let Err(e) = stepped {
            return Ok(Stepped {
                steps_done: k,
                failure: Some((e, t)),
                loop_time: loop0.elapsed().as_secs_f64(),
            });
        }
        t = t_next;
    }
    let loop_time = loop0.elapsed().as_secs_f64();
    lp.begin_row(t);
    recorder.row(&lp.row).map_err(io)?;
    Ok(Stepped { steps_done: n, failure: None, loop_time })
}
