//! Instantiation and initialization: instantiate (element order),
//! `fmi2SetupExperiment(start, stop)` (FMI 2.0), the start values, EnterInitializationMode
//! (FMI 3.0 with start and stop); then as many passes as there are components over the
//! components in initialization order, each setting its inputs from the outputs of
//! Initialization Mode; the output cache filled; ExitInitializationMode in step order (a
//! Scheduled Execution instance is then in Clock Activation Mode).

use crate::importer::Error;
use crate::ssp::Value;

use super::parameters::set_start_values;
use super::plan::Plan;
use super::unit::{ArrayImages, Slave};

/// A failed call: the component's index and the error.
pub type CallError = (usize, Error);

/// What initialization hands the stepping loop: the output cache and, per component, the
/// master's images of the FMI 3.0 arrays it set.
pub struct Initialized {
    pub cache: Vec<Value>,
    pub images: Vec<ArrayImages>,
}

/// One instance per component, named as the component.
pub fn instantiate(plan: &Plan) -> Result<Vec<Slave<'_>>, CallError> {
    let mut insts = Vec::with_capacity(plan.fmus.len());
    for (i, (c, fmu)) in plan.ssd.components.iter().zip(&plan.fmus).enumerate() {
        insts.push(fmu.instantiate(&c.name).map_err(|e| (i, e))?);
    }
    Ok(insts)
}

/// Everything up to and including ExitInitializationMode.
pub fn initialize(plan: &Plan, insts: &mut [Slave<'_>]) -> Result<Initialized, CallError> {
    let g = plan.grid;
    for (i, inst) in insts.iter_mut().enumerate() {
        inst.setup_experiment(g.start, g.stop).map_err(|e| (i, e))?;
    }
    let mut images: Vec<ArrayImages> = plan.fmus.iter().map(|f| f.array_images()).collect();
    for (i, inst) in insts.iter_mut().enumerate() {
        set_start_values(inst, &plan.fmus[i], &mut images[i], &plan.parameters.values[i])
            .map_err(|e| (i, e))?;
    }
    for (i, inst) in insts.iter_mut().enumerate() {
        inst.enter_initialization_mode(g.start, g.stop).map_err(|e| (i, e))?;
    }
    for _pass in 0..insts.len() {
        for &c in &plan.init_order {
            for input in &plan.inputs[c] {
                let s = &plan.slots[input.slot];
                let v = insts[s.component].get_value(&s.port).map_err(|e| (s.component, e))?;
                images[c].set(&mut insts[c], &input.port, v).map_err(|e| (c, e))?;
            }
        }
    }
    let mut cache = Vec::with_capacity(plan.slots.len());
    for s in &plan.slots {
        cache.push(insts[s.component].get_value(&s.port).map_err(|e| (s.component, e))?);
    }
    for &c in &plan.step_order {
        insts[c].exit_initialization_mode().map_err(|e| (c, e))?;
    }
    Ok(Initialized { cache, images })
}
