//! A component's FMU as the master sees it, FMI 2.0 or FMI 3.0 (detected by the
//! `fmiVersion` of its modelDescription.xml): [`Unit`] is the loaded FMU, [`Slave`] its
//! instance (FMI 2.0 Co-Simulation, FMI 3.0 Co-Simulation or Scheduled Execution).
//!
//! Names are those of the SSP and of the FMI 2.0 declaration: `x[i]` is the FMI 2.0 scalar
//! `x[i]` or element i of the FMI 3.0 array `x` ([`Var::element`]). FMI 3.0 sets whole
//! variables, so the master keeps an [`ArrayImages`] of every FMI 3.0 array it sets: the
//! values it holds (start values first), one element changed per start value or input.

use std::collections::HashMap;
use std::path::Path;

use robot_arm_fmu::fmi::Status;

use crate::importer::fmi3::{Fmu3, Instance3, Kind, ModelDescription3, Type3, Variable3};
use crate::importer::{self, Error, Fmu, Instance, LogRecord, RawStatus, VarType};
use crate::ssp::Value;

/// A loaded FMU of either version.
pub enum Unit {
    Fmi2(Fmu),
    Fmi3(Fmu3),
}

/// A variable name resolved in a component's FMU.
#[derive(Clone, Debug, PartialEq)]
pub struct Var {
    /// The value reference a get or set of it passes.
    pub vr: u32,
    /// Its type as the master exchanges it (String for an FMI 3.0 type it does not).
    pub t: VarType,
    /// The type's name for messages: the SSP's (Real, Integer, …) or FMI 3.0's (Float32, …).
    pub type_name: &'static str,
    pub causality: String,
    /// Element `index` (0-based) of an FMI 3.0 array of `len` values; `None`: a scalar.
    pub element: Option<(usize, usize)>,
}

/// The periodic input clock of a Scheduled Execution FMU: its value reference and interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InputClock {
    pub vr: u32,
    pub interval: f64,
}

fn fmi2_type_name(t: VarType) -> &'static str {
    match t {
        VarType::Real => "Real",
        VarType::Integer => "Integer",
        VarType::Boolean => "Boolean",
        VarType::String => "String",
        VarType::Enumeration => "Enumeration",
    }
}

/// The master's type of an FMI 3.0 type (the calls it makes: Float64, Int32, Boolean).
fn fmi3_type(t: Type3) -> (VarType, &'static str) {
    match t {
        Type3::Float64 => (VarType::Real, "Real"),
        Type3::Int32 => (VarType::Integer, "Integer"),
        Type3::Boolean => (VarType::Boolean, "Boolean"),
        other => (VarType::String, other.name()),
    }
}

fn fmi3_var(v: &Variable3, index: Option<usize>) -> Var {
    let (t, type_name) = fmi3_type(v.var_type);
    let element = if v.is_array() { Some((index.unwrap_or(0), v.len())) } else { None };
    Var { vr: v.value_reference, t, type_name, causality: v.causality.clone(), element }
}

impl Unit {
    /// Loads the `.fmu` at `path` with the importer of its `fmiVersion`. An FMI 3.0 FMU must
    /// declare Co-Simulation or Scheduled Execution.
    pub fn load(path: &Path) -> Result<Unit, Error> {
        let version = importer::fmi_version_of(path)?;
        if !version.starts_with("3.") {
            return Fmu::load(path).map(Unit::Fmi2);
        }
        let fmu = Fmu3::load(path)?;
        if fmu.master_kind().is_none() {
            let detail =
                "an FMI 3.0 Model Exchange FMU: the master needs Co-Simulation or Scheduled Execution";
            return Err(Error {
                model: fmu.model_identifier().to_string(),
                function: "load",
                status: Status::Error as RawStatus,
                detail: detail.into(),
                messages: Vec::new(),
            });
        }
        Ok(Unit::Fmi3(fmu))
    }

    pub fn model_identifier(&self) -> &str {
        match self {
            Unit::Fmi2(f) => f.model_identifier(),
            Unit::Fmi3(f) => f.model_identifier(),
        }
    }

    /// "2.0" or "3.0" (the modelDescription's fmiVersion).
    pub fn fmi_version(&self) -> &str {
        match self {
            Unit::Fmi2(f) => &f.description.fmi_version,
            Unit::Fmi3(f) => &f.description.fmi_version,
        }
    }

    /// The interface the master runs: "CoSimulation" or "ScheduledExecution".
    pub fn interface(&self) -> &'static str {
        match self {
            Unit::Fmi2(_) => Kind::CoSimulation.name(),
            Unit::Fmi3(f) => f.master_kind().unwrap_or(Kind::CoSimulation).name(),
        }
    }

    pub fn default_step(&self) -> Option<f64> {
        match self {
            Unit::Fmi2(f) => f.description.default_step,
            Unit::Fmi3(f) => f.description.default_step,
        }
    }

    /// `name` resolved: an FMI 2.0 scalar, an FMI 3.0 scalar or an element `x[i]` of an
    /// FMI 3.0 array `x` (a whole array of several values is not a name the master sets).
    pub fn variable(&self, name: &str) -> Option<Var> {
        match self {
            Unit::Fmi2(f) => f.description.variable(name).map(|v| Var {
                vr: v.value_reference,
                t: v.var_type,
                type_name: fmi2_type_name(v.var_type),
                causality: v.causality.clone(),
                element: None,
            }),
            Unit::Fmi3(f) => {
                let e = f.description.element(name)?;
                let whole_array = e.index.is_none() && e.variable.is_array();
                (!whole_array).then(|| fmi3_var(e.variable, e.index))
            }
        }
    }

    /// The periodic input clock of a Scheduled Execution FMU (`None` for Co-Simulation);
    /// Err if it has none.
    pub fn input_clock(&self) -> Result<Option<InputClock>, String> {
        let Unit::Fmi3(f) = self else { return Ok(None) };
        if f.master_kind() != Some(Kind::ScheduledExecution) {
            return Ok(None);
        }
        f.description
            .variables
            .iter()
            .find(|v| v.var_type == Type3::Clock && v.causality == "input" && v.interval_decimal.is_some())
            .map(|v| Some(InputClock { vr: v.value_reference, interval: v.interval_decimal.unwrap_or(0.0) }))
            .ok_or_else(|| {
                format!("{}: Scheduled Execution without a periodic input clock", self.model_identifier())
            })
    }

    /// Direct feed-through by name: (output, the inputs it depends on), element by element
    /// (an FMI 3.0 array's elements each depend on every element of its dependencies).
    pub fn feedthrough(&self) -> Vec<(String, Vec<String>)> {
        match self {
            Unit::Fmi2(f) => fmi2_feedthrough(f),
            Unit::Fmi3(f) => fmi3_feedthrough(&f.description),
        }
    }

    /// One instance named `name` of the interface the master runs.
    pub fn instantiate(&self, name: &str) -> Result<Slave<'_>, Error> {
        match self {
            Unit::Fmi2(f) => f.instantiate(Some(name), false).map(Slave::Fmi2),
            Unit::Fmi3(f) => {
                let kind = f.master_kind().unwrap_or(Kind::CoSimulation);
                f.instantiate(kind, Some(name), false).map(Slave::Fmi3)
            }
        }
    }

    /// The value references of one get or set call that moves exactly the values of `names`
    /// in that order: the names' own for FMI 2.0 and FMI 3.0 scalars; for FMI 3.0 arrays,
    /// each array once, which the names must list whole and in element order.
    pub fn call_value_references(&self, names: &[&str]) -> Result<Vec<u32>, String> {
        let mut vrs = Vec::new();
        let mut next = 0;
        while next < names.len() {
            let name = names[next];
            let var = self
                .variable(name)
                .ok_or_else(|| format!("{}: no variable {name:?}", self.model_identifier()))?;
            let (index, len) = var.element.unwrap_or((0, 1));
            let whole = (0..len).all(|i| {
                names
                    .get(next + i)
                    .and_then(|n| self.variable(n))
                    .is_some_and(|v| v.vr == var.vr && v.element.map_or(0, |e| e.0) == i)
            });
            if index != 0 || !whole {
                return Err(format!(
                    "{}: {name:?} starts no whole array in order (FMI 3.0 moves all {len} elements)",
                    self.model_identifier()
                ));
            }
            vrs.push(var.vr);
            next += len;
        }
        Ok(vrs)
    }

    /// The master's image of every FMI 3.0 array the master may set, from its start values.
    pub fn array_images(&self) -> ArrayImages {
        let mut images = ArrayImages::default();
        if let Unit::Fmi3(f) = self {
            for v in f.description.variables.iter().filter(|v| v.is_array() && !v.start.is_empty()) {
                let values = v.start.iter().map(|s| start_number(s)).collect();
                images.0.insert(v.value_reference, values);
            }
        }
        images
    }
}

/// A start value's text as the f64 the master holds (Boolean true/false as 1/0).
fn start_number(text: &str) -> f64 {
    match text {
        "true" => 1.0,
        "false" => 0.0,
        t => t.parse().unwrap_or(f64::NAN),
    }
}

fn fmi2_feedthrough(f: &Fmu) -> Vec<(String, Vec<String>)> {
    let vars = &f.description.variables;
    let inputs_of = |deps: &Option<Vec<usize>>| -> Vec<String> {
        let all = || vars.iter().filter(|v| v.causality == "input").map(|v| v.name.clone()).collect();
        match deps {
            None => all(),
            Some(d) => d
                .iter()
                .filter_map(|&j| j.checked_sub(1).and_then(|j| vars.get(j)))
                .filter(|v| v.causality == "input")
                .map(|v| v.name.clone())
                .collect(),
        }
    };
    f.description
        .output_dependencies
        .iter()
        .filter_map(|(out, deps)| Some((vars.get(out.checked_sub(1)?)?.name.clone(), inputs_of(deps))))
        .collect()
}

fn fmi3_feedthrough(md: &ModelDescription3) -> Vec<(String, Vec<String>)> {
    let is_input = |v: &&Variable3| v.causality == "input" && v.var_type != Type3::Clock;
    let mut out = Vec::new();
    for o in &md.outputs {
        let Some(output) = md.by_value_reference(o.value_reference) else { continue };
        let inputs: Vec<String> = match &o.dependencies {
            None => md.variables.iter().filter(is_input).flat_map(ModelDescription3::element_names).collect(),
            Some(d) => d
                .iter()
                .filter_map(|&vr| md.by_value_reference(vr))
                .filter(is_input)
                .flat_map(ModelDescription3::element_names)
                .collect(),
        };
        for name in ModelDescription3::element_names(output) {
            out.push((name, inputs.clone()));
        }
    }
    out
}

/// The values the master holds of the FMI 3.0 arrays it sets, by value reference.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ArrayImages(pub HashMap<u32, Vec<f64>>);

impl ArrayImages {
    /// Sets `var` to `value`: a scalar directly; an element of an FMI 3.0 array as the whole
    /// array with that element changed (the image changes only if the FMU took it).
    pub fn set(&mut self, slave: &mut Slave<'_>, var: &Var, value: Value) -> Result<(), Error> {
        let Some((index, len)) = var.element else { return slave.set_value(var.vr, value) };
        let mut values = self.0.get(&var.vr).cloned().unwrap_or_else(|| vec![0.0; len]);
        values[index] = super::step::real(value);
        slave.set_values(var.vr, var.t, &values)?;
        self.0.insert(var.vr, values);
        Ok(())
    }
}

/// An instance of either version and interface.
pub enum Slave<'a> {
    Fmi2(Instance<'a>),
    Fmi3(Instance3<'a>),
}

impl Slave<'_> {
    pub fn model(&self) -> &str {
        match self {
            Slave::Fmi2(i) => i.model(),
            Slave::Fmi3(i) => i.model(),
        }
    }

    pub fn log(&self) -> Vec<LogRecord> {
        match self {
            Slave::Fmi2(i) => i.log(),
            Slave::Fmi3(i) => i.log(),
        }
    }

    /// `fmi2SetupExperiment(start, stop)`; FMI 3.0 passes them to EnterInitializationMode.
    pub fn setup_experiment(&mut self, start: f64, stop: f64) -> Result<(), Error> {
        match self {
            Slave::Fmi2(i) => i.setup_experiment(None, start, Some(stop)),
            Slave::Fmi3(_) => Ok(()),
        }
    }

    pub fn enter_initialization_mode(&mut self, start: f64, stop: f64) -> Result<(), Error> {
        match self {
            Slave::Fmi2(i) => i.enter_initialization_mode(),
            Slave::Fmi3(i) => i.enter_initialization_mode(None, start, Some(stop)),
        }
    }

    pub fn exit_initialization_mode(&mut self) -> Result<(), Error> {
        match self {
            Slave::Fmi2(i) => i.exit_initialization_mode(),
            Slave::Fmi3(i) => i.exit_initialization_mode(),
        }
    }

    pub fn terminate(&mut self) -> Result<(), Error> {
        match self {
            Slave::Fmi2(i) => i.terminate(),
            Slave::Fmi3(i) => i.terminate(),
        }
    }

    /// `fmi2DoStep` / `fmi3DoStep(t, h, noSetFMUStatePriorToCurrentPoint = true)`.
    #[inline]
    pub fn do_step(&mut self, t: f64, h: f64) -> Result<(), Error> {
        match self {
            Slave::Fmi2(i) => i.do_step(t, h, true),
            Slave::Fmi3(i) => i.do_step(t, h, true).map(drop),
        }
    }

    /// `fmi3ActivateModelPartition(clock, t)` (FMI 3.0 Scheduled Execution only).
    #[inline]
    pub fn activate_model_partition(&mut self, clock: u32, t: f64) -> Result<(), Error> {
        match self {
            Slave::Fmi3(i) => i.activate_model_partition(clock, t),
            Slave::Fmi2(i) => Err(Error {
                model: i.model().to_string(),
                function: "activate",
                status: Status::Error as RawStatus,
                detail: "an FMI 2.0 FMU has no model partitions".into(),
                messages: Vec::new(),
            }),
        }
    }

    /// `fmi2SetReal` / `fmi3SetFloat64`: `values` holds every element of each of `vr`.
    #[inline]
    pub fn set_real(&mut self, vr: &[u32], values: &[f64]) -> Result<(), Error> {
        match self {
            Slave::Fmi2(i) => i.set_real(vr, values),
            Slave::Fmi3(i) => i.set_float64(vr, values),
        }
    }

    #[inline]
    pub fn get_real(&mut self, vr: &[u32], values: &mut [f64]) -> Result<(), Error> {
        match self {
            Slave::Fmi2(i) => i.get_real(vr, values),
            Slave::Fmi3(i) => i.get_float64(vr, values),
        }
    }

    pub fn set_integer(&mut self, vr: &[u32], values: &[i32]) -> Result<(), Error> {
        match self {
            Slave::Fmi2(i) => i.set_integer(vr, values),
            Slave::Fmi3(i) => i.set_int32(vr, values),
        }
    }

    pub fn get_integer(&mut self, vr: &[u32], values: &mut [i32]) -> Result<(), Error> {
        match self {
            Slave::Fmi2(i) => i.get_integer(vr, values),
            Slave::Fmi3(i) => i.get_int32(vr, values),
        }
    }

    pub fn set_boolean(&mut self, vr: &[u32], values: &[bool]) -> Result<(), Error> {
        match self {
            Slave::Fmi2(i) => i.set_boolean(vr, values),
            Slave::Fmi3(i) => i.set_boolean(vr, values),
        }
    }

    pub fn get_boolean(&mut self, vr: &[u32], values: &mut [bool]) -> Result<(), Error> {
        match self {
            Slave::Fmi2(i) => i.get_boolean(vr, values),
            Slave::Fmi3(i) => i.get_boolean(vr, values),
        }
    }

    /// One scalar value with the call of its type.
    pub fn set_value(&mut self, vr: u32, v: Value) -> Result<(), Error> {
        match v {
            Value::Real(x) => self.set_real(&[vr], &[x]),
            Value::Integer(i) => self.set_integer(&[vr], &[i]),
            Value::Boolean(b) => self.set_boolean(&[vr], &[b]),
        }
    }

    /// Every value of one variable of type `t`, given as f64 (exact for Integer, Boolean).
    pub fn set_values(&mut self, vr: u32, t: VarType, values: &[f64]) -> Result<(), Error> {
        match t {
            VarType::Integer | VarType::Enumeration => {
                let ints: Vec<i32> = values.iter().map(|&x| x as i32).collect();
                self.set_integer(&[vr], &ints)
            }
            VarType::Boolean => {
                let bools: Vec<bool> = values.iter().map(|&x| x != 0.0).collect();
                self.set_boolean(&[vr], &bools)
            }
            _ => self.set_real(&[vr], values),
        }
    }

    /// The value of `var` (a scalar, or one element read with its whole array).
    pub fn get_value(&mut self, var: &Var) -> Result<Value, Error> {
        let (index, len) = var.element.unwrap_or((0, 1));
        Ok(match var.t {
            VarType::Integer | VarType::Enumeration => {
                let mut v = vec![0; len];
                self.get_integer(&[var.vr], &mut v)?;
                Value::Integer(v[index])
            }
            VarType::Boolean => {
                let mut v = vec![false; len];
                self.get_boolean(&[var.vr], &mut v)?;
                Value::Boolean(v[index])
            }
            _ => {
                let mut v = vec![0.0; len];
                self.get_real(&[var.vr], &mut v)?;
                Value::Real(v[index])
            }
        })
    }
}
