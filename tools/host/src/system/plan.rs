//! From an `.ssp` and the options to a [`Plan`]: the FMUs loaded, every connector and
//! connection checked against the model descriptions, no algebraic loop, the step and
//! initialization orders, the output cache and each component's inputs, the start values and
//! the time grid. Everything that can be wrong with a system is found here, before any
//! instance exists.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use crate::importer::VarType;

use super::archive::Archive;
use super::order::{find_cycle, orders};
use super::parameters::{self, Parameters};
use super::ssd::Ssd;
use super::unit::{InputClock, Unit, Var};
use super::{Grid, Options, Scheme};

/// A variable of an instance: value reference, type and, for an element of an FMI 3.0
/// array, its place in the array.
pub type Port = Var;

/// An output connector, one entry of the output cache.
#[derive(Clone, Debug)]
pub struct Slot {
    pub component: usize,
    pub name: String,
    pub port: Port,
}

/// A connected input: its port and the cache slot it reads.
#[derive(Clone, Debug)]
pub struct Input {
    pub name: String,
    pub port: Port,
    pub slot: usize,
}

/// When a Scheduled Execution component runs: its input clock ticks at every `every`-th
/// communication point (t0 + k·T with T = every·step).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Schedule {
    pub clock: InputClock,
    pub every: usize,
}

pub struct Plan {
    pub ssd: Ssd,
    pub fmus: Vec<Unit>,
    /// Where each component's FMU came from: its `source` in the SSP or `--fmu NAME=FILE`.
    pub origins: Vec<String>,
    /// Every output connector (element order, then connector order).
    pub slots: Vec<Slot>,
    /// Per component: its connected inputs (connection order).
    pub inputs: Vec<Vec<Input>>,
    /// Per component: its slots.
    pub outputs: Vec<Vec<usize>>,
    /// Per component: its inputs and outputs batched for the stepping loop.
    pub exchanges: Vec<Exchange>,
    /// Per component: its clock if it is a Scheduled Execution FMU.
    pub schedules: Vec<Option<Schedule>>,
    pub step_order: Vec<usize>,
    pub init_order: Vec<usize>,
    pub parameters: Parameters,
    pub grid: Grid,
    pub steps: usize,
    pub scheme: Scheme,
    _archive: Archive,
}

/// (source component, source connector, destination component, destination connector).
type Link = (usize, String, usize, String);

/// Each component's FMU: from the SSP, or the file of `--fmu NAME=FILE` (with its origin).
fn load_units(
    archive: &Archive,
    ssd: &Ssd,
    replaced: &[(String, PathBuf)],
) -> Result<Vec<(Unit, String)>, String> {
    for (name, file) in replaced {
        if !ssd.components.iter().any(|c| &c.name == name) {
            let names: Vec<&str> = ssd.components.iter().map(|c| c.name.as_str()).collect();
            return Err(format!(
                "--fmu {name}={}: the system has no component {name:?} (components: {})",
                file.display(),
                names.join(", ")
            ));
        }
    }
    let mut units = Vec::with_capacity(ssd.components.len());
    for c in &ssd.components {
        let what = format!("component {:?}", c.name);
        let (file, origin) = match replaced.iter().rev().find(|(n, _)| n == &c.name) {
            Some((_, f)) => (f.clone(), format!("--fmu {}={}", c.name, f.display())),
            None => (archive.file(&c.source, &what)?, c.source.clone()),
        };
        let unit = Unit::load(&file).map_err(|e| format!("{what} ({origin}): {e}"))?;
        units.push((unit, origin));
    }
    Ok(units)
}

impl Plan {
    pub fn build(path: &Path, opts: &Options) -> Result<Plan, String> {
        let archive = Archive::open(path)?;
        let ssd = archive.ssd().map_err(|e| format!("{}: {e}", path.display()))?;
        let (fmus, origins): (Vec<Unit>, Vec<String>) =
            load_units(&archive, &ssd, &opts.fmus)?.into_iter().unzip();
        check_connectors(&ssd, &fmus, &origins)?;
        let links = links(&ssd, &fmus)?;
        check_algebraic_loops(&ssd, &fmus, &links)?;
        let comp_edges: Vec<(usize, usize)> = links.iter().map(|(a, _, b, _)| (*a, *b)).collect();
        let (step_order, init_order) = orders(ssd.components.len(), &comp_edges);
        let (slots, inputs, outputs) = wiring(&ssd, &fmus, &links);
        let exchanges = exchanges(&slots, &inputs, &outputs);
        let parameters = parameters::plan(&archive, &ssd, &fmus, &opts.parameter_sets, &opts.sets)?;
        let grid = grid(&ssd, &fmus, opts)?;
        let steps = grid.steps()?;
        let schedules = schedules(&ssd, &fmus, grid.step)?;
        let scheme = opts.scheme.unwrap_or(Scheme::GaussSeidel);
        Ok(Plan {
            ssd,
            fmus,
            origins,
            slots,
            inputs,
            outputs,
            exchanges,
            schedules,
            step_order,
            init_order,
            parameters,
            grid,
            steps,
            scheme,
            _archive: archive,
        })
    }

    pub fn component_name(&self, i: usize) -> &str {
        &self.ssd.components[i].name
    }

    /// The recorded columns: `t`, every output connector (`component.variable`, its value at
    /// t_k), then every connected input (the value it held over [t_k, t_k+1]).
    pub fn columns(&self) -> Vec<String> {
        let mut out = vec!["t".to_string()];
        out.extend(self.slots.iter().map(|s| format!("{}.{}", self.component_name(s.component), s.name)));
        for (c, inputs) in self.inputs.iter().enumerate() {
            out.extend(inputs.iter().map(|i| format!("{}.{}", self.component_name(c), i.name)));
        }
        out
    }
}

/// A Scheduled Execution component's clock must tick on the communication grid: the step
/// divides its interval.
fn schedules(ssd: &Ssd, fmus: &[Unit], step: f64) -> Result<Vec<Option<Schedule>>, String> {
    let mut out = Vec::with_capacity(fmus.len());
    for (c, fmu) in ssd.components.iter().zip(fmus) {
        let Some(clock) = fmu.input_clock().map_err(|e| format!("component {:?}: {e}", c.name))? else {
            out.push(None);
            continue;
        };
        let ratio = clock.interval / step;
        let every = ratio.round();
        if every < 1.0 || (ratio - every).abs() > 1e-9 * ratio {
            return Err(format!(
                "component {:?}: the step {step} s does not divide the interval {} s of {}'s clock (Scheduled \
                 Execution ticks at communication points only; use a step of {} s / n)",
                c.name,
                clock.interval,
                fmu.model_identifier(),
                clock.interval
            ));
        }
        out.push(Some(Schedule { clock, every: every as usize }));
    }
    Ok(out)
}

/// Every connector is a variable of its FMU with the same kind and type.
fn check_connectors(ssd: &Ssd, fmus: &[Unit], origins: &[String]) -> Result<(), String> {
    for ((c, fmu), origin) in ssd.components.iter().zip(fmus).zip(origins) {
        let model = fmu.model_identifier();
        let fmi = fmu.fmi_version();
        for k in &c.connectors {
            let v = fmu.variable(&k.name).ok_or_else(|| {
                format!(
                    "component {:?}: connector {:?} is not a variable of {model} (FMI {fmi}, {origin})",
                    c.name, k.name
                )
            })?;
            if !k.kind.is_empty() && k.kind != v.causality {
                return Err(format!(
                    "component {:?}: connector {:?} has kind {:?}, but {model} declares it with causality {:?}",
                    c.name, k.name, k.kind, v.causality
                ));
            }
            if !k.type_name.is_empty() && k.type_name != v.type_name {
                return Err(format!(
                    "component {:?}: connector {:?} is ssc:{} in the .ssd, but {model} declares it {}",
                    c.name, k.name, k.type_name, v.type_name
                ));
            }
        }
    }
    Ok(())
}

/// The connections, each from an output to an input of the same type, an input fed once.
fn links(ssd: &Ssd, fmus: &[Unit]) -> Result<Vec<Link>, String> {
    let index: HashMap<&str, usize> =
        ssd.components.iter().enumerate().map(|(i, c)| (c.name.as_str(), i)).collect();
    let mut links: Vec<Link> = Vec::new();
    for con in &ssd.connections {
        let what = format!(
            "connection {}.{} -> {}.{}",
            con.start_element, con.start_connector, con.end_element, con.end_connector
        );
        let end_of = |element: &str, connector: &str, kind: &str| -> Result<(usize, Var), String> {
            let &i = index.get(element).ok_or_else(|| format!("{what}: no component named {element:?}"))?;
            let variable = fmus[i].variable(connector);
            if !ssd.components[i].connectors.iter().any(|k| k.name == connector) {
                let hint = if variable.is_some() { "" } else { " (nor a variable of its FMU)" };
                return Err(format!("{what}: {element:?} has no connector {connector:?}{hint}"));
            }
            let v = variable.ok_or_else(|| format!("{what}: no variable {connector:?}"))?;
            if v.causality != kind {
                return Err(format!("{what}: {element}.{connector} is an {}, not an {kind}", v.causality));
            }
            Ok((i, v))
        };
        let (a, va) = end_of(&con.start_element, &con.start_connector, "output")?;
        let (b, vb) = end_of(&con.end_element, &con.end_connector, "input")?;
        if va.type_name != vb.type_name {
            return Err(format!("{what}: type mismatch ({} output to {} input)", va.type_name, vb.type_name));
        }
        if matches!(va.t, VarType::String) {
            return Err(format!("{what}: {} connections are not supported", va.type_name));
        }
        if links.iter().any(|(_, _, d, dp)| *d == b && *dp == con.end_connector) {
            return Err(format!(
                "{what}: {}.{} has two incoming connections",
                con.end_element, con.end_connector
            ));
        }
        links.push((a, con.start_connector.clone(), b, con.end_connector.clone()));
    }
    Ok(links)
}

/// No cycle in the graph of variables through the connections and the FMUs' direct
/// feed-through (ModelStructure outputs' dependencies).
fn check_algebraic_loops(ssd: &Ssd, fmus: &[Unit], links: &[Link]) -> Result<(), String> {
    let mut nodes: HashMap<(usize, String), usize> = HashMap::new();
    let mut names: Vec<String> = Vec::new();
    let mut node = |c: usize, v: &str| -> usize {
        let len = nodes.len();
        *nodes.entry((c, v.to_string())).or_insert_with(|| {
            names.push(format!("{}.{v}", ssd.components[c].name));
            len
        })
    };
    let mut edges = Vec::new();
    for (a, ap, b, bp) in links {
        edges.push((node(*a, ap), node(*b, bp)));
    }
    for (c, fmu) in fmus.iter().enumerate() {
        for (output, inputs) in fmu.feedthrough() {
            for i in inputs {
                edges.push((node(c, &i), node(c, &output)));
            }
        }
    }
    match find_cycle(names.len(), &edges) {
        Some(cycle) => {
            let path: Vec<&str> = cycle.iter().chain(cycle.first()).map(|&i| names[i].as_str()).collect();
            Err(format!("algebraic loop through outputs with direct feed-through: {}", path.join(" -> ")))
        }
        None => Ok(()),
    }
}

/// The FMI call family of a connected variable (String is never connected).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Family {
    Real,
    /// Integer and Enumeration.
    Integer,
    Boolean,
}

impl Family {
    const ALL: [Family; 3] = [Family::Real, Family::Integer, Family::Boolean];

    fn of(t: VarType) -> Option<Family> {
        match t {
            VarType::Real => Some(Family::Real),
            VarType::Integer | VarType::Enumeration => Some(Family::Integer),
            VarType::Boolean => Some(Family::Boolean),
            VarType::String => None,
        }
    }
}

/// The variables of one component that one `Set*`/`Get*` call moves per step: the value
/// references of the call, where each one's values start in the call's value array
/// (`offsets`; an FMI 3.0 array moves all its elements) and their number (`n_values`); for
/// each connector, its output cache slot (the slot an input reads or an output fills), its
/// place in the value array (`positions`) and its column in the recorded row (inputs only;
/// empty for outputs). For FMI 2.0 the value array is the connectors in order.
#[derive(Clone, Debug)]
pub struct Batch {
    pub family: Family,
    pub vrs: Vec<u32>,
    pub offsets: Vec<usize>,
    pub n_values: usize,
    pub slots: Vec<usize>,
    pub positions: Vec<usize>,
    pub columns: Vec<usize>,
}

impl Batch {
    fn new(family: Family) -> Batch {
        Batch {
            family,
            vrs: Vec::new(),
            offsets: Vec::new(),
            n_values: 0,
            slots: Vec::new(),
            positions: Vec::new(),
            columns: Vec::new(),
        }
    }

    /// Adds one connector: a scalar gets a value of its own, an array element the place of
    /// its element in its array (the array added once, whole).
    fn push(&mut self, port: &Port, slot: usize) {
        let position = match port.element {
            None => {
                self.vrs.push(port.vr);
                self.offsets.push(self.n_values);
                self.n_values += 1;
                self.n_values - 1
            }
            Some((index, len)) => match self.vrs.iter().position(|&v| v == port.vr) {
                Some(k) => self.offsets[k] + index,
                None => {
                    self.vrs.push(port.vr);
                    self.offsets.push(self.n_values);
                    self.n_values += len;
                    self.n_values - len + index
                }
            },
        };
        self.slots.push(slot);
        self.positions.push(position);
    }
}

/// A component's per-step traffic: its connected inputs and its outputs, one batch per
/// family that has any (Real, Integer, Boolean): one FMI call per family and step instead of
/// one per variable, the same values (a call on several value references is the calls on each).
#[derive(Clone, Debug, Default)]
pub struct Exchange {
    pub inputs: Vec<Batch>,
    pub outputs: Vec<Batch>,
}

/// Each component's [`Exchange`], inputs in connection order and outputs in slot order
/// within a family; input columns as [`Plan::columns`] numbers them.
fn exchanges(slots: &[Slot], inputs: &[Vec<Input>], outputs: &[Vec<usize>]) -> Vec<Exchange> {
    let mut column = 1 + slots.len();
    let mut all = Vec::with_capacity(inputs.len());
    for (ins, outs) in inputs.iter().zip(outputs) {
        let mut ex = Exchange::default();
        for family in Family::ALL {
            let mut b = Batch::new(family);
            for (j, i) in ins.iter().enumerate() {
                if Family::of(i.port.t) == Some(family) {
                    b.push(&i.port, i.slot);
                    b.columns.push(column + j);
                }
            }
            if !b.vrs.is_empty() {
                ex.inputs.push(b);
            }
            let mut b = Batch::new(family);
            for &s in outs.iter().filter(|&&s| Family::of(slots[s].port.t) == Some(family)) {
                b.push(&slots[s].port, s);
            }
            if !b.vrs.is_empty() {
                ex.outputs.push(b);
            }
        }
        column += ins.len();
        all.push(ex);
    }
    all
}

/// The output cache (every non-String output connector), each component's inputs and slots.
fn wiring(ssd: &Ssd, fmus: &[Unit], links: &[Link]) -> (Vec<Slot>, Vec<Vec<Input>>, Vec<Vec<usize>>) {
    let port = |c: usize, name: &str| {
        let v = fmus[c].variable(name).expect("checked by check_connectors");
        let is_output = v.causality == "output";
        (v, is_output)
    };
    let mut slots = Vec::new();
    for (i, c) in ssd.components.iter().enumerate() {
        for k in &c.connectors {
            let (p, is_output) = port(i, &k.name);
            if is_output && !matches!(p.t, VarType::String) {
                slots.push(Slot { component: i, name: k.name.clone(), port: p });
            }
        }
    }
    let mut inputs: Vec<Vec<Input>> = vec![Vec::new(); ssd.components.len()];
    for (a, ap, b, bp) in links {
        let slot =
            slots.iter().position(|s| s.component == *a && &s.name == ap).expect("outputs are connectors");
        inputs[*b].push(Input { name: bp.clone(), port: port(*b, bp).0, slot });
    }
    let outputs = (0..ssd.components.len())
        .map(|c| (0..slots.len()).filter(|&s| slots[s].component == c).collect())
        .collect();
    (slots, inputs, outputs)
}

/// start, stop and step: the options, else the DefaultExperiment, else the smallest
/// DefaultExperiment stepSize of the FMUs.
fn grid(ssd: &Ssd, fmus: &[Unit], opts: &Options) -> Result<Grid, String> {
    let start = opts.start.or(ssd.start).unwrap_or(0.0);
    let stop = opts
        .stop
        .or(ssd.stop)
        .ok_or("no stop time: give --stop (the SSP has no DefaultExperiment stopTime)")?;
    let step = match opts.step {
        Some(h) => h,
        None => fmus
            .iter()
            .filter_map(Unit::default_step)
            .reduce(f64::min)
            .ok_or("no step size: give --step (no FMU has a DefaultExperiment stepSize)")?,
    };
    Ok(Grid { start, stop, step })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A batch as (family, value references, slots, columns).
    type Shape = (Family, Vec<u32>, Vec<usize>, Vec<usize>);

    fn port(vr: u32, t: VarType, element: Option<(usize, usize)>) -> Port {
        Port { vr, t, type_name: "", causality: String::new(), element }
    }

    fn slot(component: usize, vr: u32, t: VarType) -> Slot {
        Slot { component, name: format!("y{vr}"), port: port(vr, t, None) }
    }

    fn input(vr: u32, t: VarType, slot: usize) -> Input {
        Input { name: format!("u{vr}"), port: port(vr, t, None), slot }
    }

    #[test]
    fn fmi3_arrays_move_whole_with_each_element_in_its_place() {
        // Inputs q[2] (vr 1, len 2) and qd[2] (vr 2), connected as qd[2], q[1], q[2], qd[1];
        // a scalar input (vr 7) between; outputs tau[1], tau[2] (vr 3).
        let element = |vr, i: usize, slot| Input {
            name: format!("x{vr}[{i}]"),
            port: port(vr, VarType::Real, Some((i - 1, 2))),
            slot,
        };
        let inputs = vec![
            vec![],
            vec![
                element(2, 2, 0),
                element(1, 1, 1),
                input(7, VarType::Real, 2),
                element(1, 2, 3),
                element(2, 1, 4),
            ],
        ];
        let mut slots: Vec<Slot> = (0..5).map(|k| slot(0, 10 + k, VarType::Real)).collect();
        for i in 1..=2 {
            slots.push(Slot {
                component: 1,
                name: format!("tau[{i}]"),
                port: port(3, VarType::Real, Some((i - 1, 2))),
            });
        }
        let outputs = vec![vec![0, 1, 2, 3, 4], vec![5, 6]];
        let ex = exchanges(&slots, &inputs, &outputs);
        let b = &ex[1].inputs[0];
        assert_eq!((b.vrs.clone(), b.offsets.clone(), b.n_values), (vec![2, 1, 7], vec![0, 2, 4], 5));
        assert_eq!(b.positions, [1, 2, 4, 3, 0]);
        assert_eq!(b.slots, [0, 1, 2, 3, 4]);
        let o = &ex[1].outputs[0];
        assert_eq!((o.vrs.clone(), o.n_values, o.positions.clone()), (vec![3], 2, vec![0, 1]));
    }

    #[test]
    fn exchanges_batch_by_family_in_order_with_the_row_columns() {
        // Component 0: outputs Real 10, Integer 11, Real 12, Boolean 13; no inputs.
        // Component 1: inputs from them, mixed types, plus an Enumeration; one Real output.
        let slots = vec![
            slot(0, 10, VarType::Real),
            slot(0, 11, VarType::Integer),
            slot(0, 12, VarType::Real),
            slot(0, 13, VarType::Boolean),
            slot(1, 20, VarType::Real),
        ];
        let inputs = vec![
            vec![],
            vec![
                input(5, VarType::Boolean, 3),
                input(6, VarType::Real, 2),
                input(7, VarType::Integer, 1),
                input(8, VarType::Real, 0),
                input(9, VarType::Enumeration, 1),
            ],
        ];
        let outputs = vec![vec![0, 1, 2, 3], vec![4]];
        let ex = exchanges(&slots, &inputs, &outputs);
        let shape = |bs: &[Batch]| -> Vec<Shape> {
            bs.iter().map(|b| (b.family, b.vrs.clone(), b.slots.clone(), b.columns.clone())).collect()
        };
        assert!(ex[0].inputs.is_empty());
        assert_eq!(
            shape(&ex[0].outputs),
            vec![
                (Family::Real, vec![10, 12], vec![0, 2], vec![]),
                (Family::Integer, vec![11], vec![1], vec![]),
                (Family::Boolean, vec![13], vec![3], vec![]),
            ]
        );
        // Row: t, 5 slots, then component 1's inputs at columns 6..=10 in connection order.
        assert_eq!(
            shape(&ex[1].inputs),
            vec![
                (Family::Real, vec![6, 8], vec![2, 0], vec![7, 9]),
                (Family::Integer, vec![7, 9], vec![1, 1], vec![8, 10]),
                (Family::Boolean, vec![5], vec![3], vec![6]),
            ]
        );
        assert_eq!(shape(&ex[1].outputs), vec![(Family::Real, vec![20], vec![4], vec![])]);
    }
}
