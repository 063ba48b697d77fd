//! The stepping loop, Gauss–Seidel or Jacobi, with one recorded row per communication point.
//!
//! Row k holds t_k, the output cache at t_k (the values after the previous step) and the
//! inputs each component was given for [t_k, t_k+1]; the last row (t_n) has no step, so its
//! inputs are NaN. A failing step ends the loop after its row (inputs not reached yet: NaN).

use std::time::Instant;

use crate::importer::{Error, Instance};
use crate::ssp::Value;

use super::Scheme;
use super::initialize::{CallError, get, set};
use super::plan::Plan;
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

struct Loop<'p, 'i, 'f> {
    plan: &'p Plan,
    insts: &'i mut [Instance<'f>],
    cache: Vec<Value>,
    row: Vec<f64>,
    /// Where each component's inputs start in `row`.
    input_at: Vec<usize>,
}

impl Loop<'_, '_, '_> {
    /// Sets component `c`'s inputs from the cache (and notes them in the row).
    fn feed(&mut self, c: usize) -> Result<(), Error> {
        for (j, input) in self.plan.inputs[c].iter().enumerate() {
            let v = self.cache[input.slot];
            self.row[self.input_at[c] + j] = real(v);
            set(&mut self.insts[c], input.port, v)?;
        }
        Ok(())
    }

    fn read_outputs(&mut self, c: usize) -> Result<(), Error> {
        for &s in &self.plan.outputs[c] {
            self.cache[s] = get(&mut self.insts[c], self.plan.slots[s].port)?;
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
        for (x, v) in self.row[1..=n_out].iter_mut().zip(&self.cache) {
            *x = real(*v);
        }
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
    let mut input_at = Vec::with_capacity(plan.inputs.len());
    let mut at = 1 + plan.slots.len();
    for inputs in &plan.inputs {
        input_at.push(at);
        at += inputs.len();
    }
    let mut lp = Loop { plan, insts, cache, row: vec![f64::NAN; at], input_at };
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
