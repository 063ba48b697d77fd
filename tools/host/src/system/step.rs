//! The stepping loop, Gauss–Seidel or Jacobi, with one recorded row per communication point.
//!
//! Row k holds t_k, the output cache at t_k (the values after the previous step) and the
//! inputs each component was given for [t_k, t_k+1]; the last row (t_n) has no step, so its
//! inputs are NaN. A failing step ends the loop after its row (inputs not reached yet: NaN).
//!
//! Each component's inputs go in one `fmi2Set*` call per type and its outputs come back in
//! one `fmi2Get*` per type (the plan's [`Exchange`](super::plan::Exchange)s). The cache holds
//! every output as f64, which is exact for Integer and Boolean values; nothing is allocated
//! per step.

use std::time::Instant;

use crate::importer::{Error, Instance};
use crate::ssp::Value;

use super::Scheme;
use super::initialize::CallError;
use super::plan::{Batch, Family, Plan};
use super::record::Recorder;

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
        let n = batches.map(|b| b.vrs.len()).max().unwrap_or(0);
        Scratch { reals: vec![0.0; n], integers: vec![0; n], booleans: vec![false; n] }
    }

    /// Sets the batch's inputs from the cache, noting each in the row first.
    fn set(
        &mut self,
        inst: &mut Instance<'_>,
        b: &Batch,
        cache: &[f64],
        row: &mut [f64],
    ) -> Result<(), Error> {
        let n = b.vrs.len();
        for (&s, &col) in b.slots.iter().zip(&b.columns) {
            row[col] = cache[s];
        }
        let values = b.slots.iter().map(|&s| cache[s]);
        match b.family {
            Family::Real => {
                self.reals.iter_mut().zip(values).for_each(|(x, v)| *x = v);
                inst.set_real(&b.vrs, &self.reals[..n])
            }
            Family::Integer => {
                // Exact: the cache got these values from fmi2GetInteger.
                self.integers.iter_mut().zip(values).for_each(|(x, v)| *x = v as i32);
                inst.set_integer(&b.vrs, &self.integers[..n])
            }
            Family::Boolean => {
                self.booleans.iter_mut().zip(values).for_each(|(x, v)| *x = v != 0.0);
                inst.set_boolean(&b.vrs, &self.booleans[..n])
            }
        }
    }

    /// Reads the batch's outputs into the cache.
    fn get(&mut self, inst: &mut Instance<'_>, b: &Batch, cache: &mut [f64]) -> Result<(), Error> {
        let n = b.vrs.len();
        match b.family {
            Family::Real => {
                inst.get_real(&b.vrs, &mut self.reals[..n])?;
                b.slots.iter().zip(&self.reals).for_each(|(&s, &x)| cache[s] = x);
            }
            Family::Integer => {
                inst.get_integer(&b.vrs, &mut self.integers[..n])?;
                b.slots.iter().zip(&self.integers).for_each(|(&s, &x)| cache[s] = f64::from(x));
            }
            Family::Boolean => {
                inst.get_boolean(&b.vrs, &mut self.booleans[..n])?;
                b.slots.iter().zip(&self.booleans).for_each(|(&s, &x)| cache[s] = f64::from(u8::from(x)));
            }
        }
        Ok(())
    }
}

struct Loop<'p, 'i, 'f> {
    plan: &'p Plan,
    insts: &'i mut [Instance<'f>],
    cache: Vec<f64>,
    row: Vec<f64>,
    scratch: Scratch,
}

impl Loop<'_, '_, '_> {
    /// Sets component `c`'s inputs from the cache (and notes them in the row).
    fn feed(&mut self, c: usize) -> Result<(), Error> {
        for b in &self.plan.exchanges[c].inputs {
            self.scratch.set(&mut self.insts[c], b, &self.cache, &mut self.row)?;
        }
        Ok(())
    }

    fn read_outputs(&mut self, c: usize) -> Result<(), Error> {
        for b in &self.plan.exchanges[c].outputs {
            self.scratch.get(&mut self.insts[c], b, &mut self.cache)?;
        }
        Ok(())
    }

    /// One communication step [t, t + h] of every component.
    fn step(&mut self, t: f64, h: f64) -> Result<(), CallError> {
        let order = &self.plan.step_order;
        match self.plan.scheme {
            Scheme::GaussSeidel => {
                for &c in order {
                    self.feed(c).map_err(|e| (c, e))?;
                    self.insts[c].do_step(t, h, true).map_err(|e| (c, e))?;
                    self.read_outputs(c).map_err(|e| (c, e))?;
                }
            }
            Scheme::Jacobi => {
                for &c in order {
                    self.feed(c).map_err(|e| (c, e))?;
                }
                for &c in order {
                    self.insts[c].do_step(t, h, true).map_err(|e| (c, e))?;
                }
                for &c in order {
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
    insts: &mut [Instance<'_>],
    cache: Vec<Value>,
    recorder: &mut dyn Recorder,
) -> Result<Stepped, String> {
    let width = 1 + plan.slots.len() + plan.inputs.iter().map(Vec::len).sum::<usize>();
    let cache = cache.into_iter().map(real).collect();
    let scratch = Scratch::for_plan(plan);
    let mut lp = Loop { plan, insts, cache, row: vec![f64::NAN; width], scratch };
    let (grid, n) = (plan.grid, plan.steps);
    let io = |e: std::io::Error| format!("recording: {e}");
    let loop0 = Instant::now();
    let mut t = grid.start;
    for k in 0..n {
        let t_next = grid.time(k + 1, n);
        lp.begin_row(t);
        let stepped = lp.step(t, t_next - t);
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
