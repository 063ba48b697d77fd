//! Instantiation and initialization: instantiate (element order),
//! `fmi2SetupExperiment(start, stop)`, the start values, `fmi2EnterInitializationMode`; then
//! as many passes as there are components over the components in initialization order, each
//! setting its inputs from the outputs of Initialization Mode; the output cache filled;
//! `fmi2ExitInitializationMode` in step order.

use crate::importer::{Error, Instance};
use crate::ssp::Value;

use super::parameters::set_start_values;
use super::plan::{Plan, Port};

/// A failed call: the component's index and the error.
pub type CallError = (usize, Error);

pub fn get(inst: &mut Instance<'_>, p: Port) -> Result<Value, Error> {
    use crate::importer::VarType;
    Ok(match p.t {
        VarType::Integer | VarType::Enumeration => {
            let mut v = [0];
            inst.get_integer(&[p.vr], &mut v)?;
            Value::Integer(v[0])
        }
        VarType::Boolean => {
            let mut v = [false];
            inst.get_boolean(&[p.vr], &mut v)?;
            Value::Boolean(v[0])
        }
        _ => {
            let mut v = [0.0];
            inst.get_real(&[p.vr], &mut v)?;
            Value::Real(v[0])
        }
    })
}

pub fn set(inst: &mut Instance<'_>, p: Port, v: Value) -> Result<(), Error> {
    match v {
        Value::Real(x) => inst.set_real(&[p.vr], &[x]),
        Value::Integer(i) => inst.set_integer(&[p.vr], &[i]),
        Value::Boolean(b) => inst.set_boolean(&[p.vr], &[b]),
    }
}

/// One instance per component, named as the component.
pub fn instantiate(plan: &Plan) -> Result<Vec<Instance<'_>>, CallError> {
    let mut insts = Vec::with_capacity(plan.fmus.len());
    for (i, (c, fmu)) in plan.ssd.components.iter().zip(&plan.fmus).enumerate() {
        insts.push(fmu.instantiate(Some(&c.name), false).map_err(|e| (i, e))?);
    }
    Ok(insts)
}

/// Everything up to and including `fmi2ExitInitializationMode`; returns the output cache.
pub fn initialize(plan: &Plan, insts: &mut [Instance<'_>]) -> Result<Vec<Value>, CallError> {
    let g = plan.grid;
    for (i, inst) in insts.iter_mut().enumerate() {
        inst.setup_experiment(None, g.start, Some(g.stop)).map_err(|e| (i, e))?;
    }
    for (i, inst) in insts.iter_mut().enumerate() {
        set_start_values(inst, &plan.parameters.values[i]).map_err(|e| (i, e))?;
    }
    for (i, inst) in insts.iter_mut().enumerate() {
        inst.enter_initialization_mode().map_err(|e| (i, e))?;
    }
    for _pass in 0..insts.len() {
        for &c in &plan.init_order {
            for input in &plan.inputs[c] {
                let s = &plan.slots[input.slot];
                let v = get(&mut insts[s.component], s.port).map_err(|e| (s.component, e))?;
                set(&mut insts[c], input.port, v).map_err(|e| (c, e))?;
            }
        }
    }
    let mut cache = Vec::with_capacity(plan.slots.len());
    for s in &plan.slots {
        cache.push(get(&mut insts[s.component], s.port).map_err(|e| (s.component, e))?);
    }
    for &c in &plan.step_order {
        insts[c].exit_initialization_mode().map_err(|e| (c, e))?;
    }
    Ok(cache)
}
