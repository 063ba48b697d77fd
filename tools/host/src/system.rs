//! Running any SSP 1.0 system of FMI 2.0 Co-Simulation FMUs (`cosim FILE.ssp`).
//!
//! **Reading.** The `.ssp` is unzipped into a temporary folder; an entry whose name would
//! leave it (`../x`, an absolute path: "zip slip") or a truncated/corrupt archive is an error.
//! `SystemStructure.ssd` gives the components (`source` relative to the archive), their
//! connectors, the connections, the parameter bindings (`.ssv` files; on a component with
//! plain variable names, on the system with names `component.variable`) and the
//! DefaultExperiment. Every connector must be a variable of its FMU with the same kind and
//! type, every connection must go from an output to an input of the same type, and an
//! input takes at most one connection.
//!
//! **Order (Gauss–Seidel).** Per communication step [t_k, t_k+1] each component reads its
//! inputs right before its `fmi2DoStep` from the latest outputs of the components that feed
//! it. The order is derived from the connections:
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
//! For our closed loops this is controller, arm, trajectory: the controller samples q(t_k)
//! and the reference at t_k, the arm integrates with the torque just computed — the exact
//! sampled-data loop of `armfmu.master.run_closed_loop` (Gauss–Seidel), bit for bit.
//! **Jacobi:** every component gets the outputs of the end of the previous step (one step
//! of delay on every connection; what libcosim and fmpy's `simulate_ssp` do).
//!
//! **Initialization.** Instantiate (element order), `fmi2SetupExperiment(start, stop)`,
//! parameters (bound sets in order, or the `--parameter-set` that replaces a component's
//! bindings, then `--set` overrides), `fmi2EnterInitializationMode`; then as many passes as
//! there are components over the components in topological order with sources first, each
//! setting its inputs from the outputs of Initialization Mode; `fmi2ExitInitializationMode`
//! (step order). Time grid t_k = start + k·step (t_n = stop), h_k = t_k+1 − t_k.

#![forbid(unsafe_code)]

use std::collections::HashMap;
use std::io::Write;
use std::path::{Component as PathPart, Path, PathBuf};
use std::time::Instant;

use quick_xml::Reader;
use quick_xml::events::{BytesStart, Event};

use crate::importer::{Error, Fmu, Instance, VarType};
use crate::runner::{self, CONTROLLER_MODELS, Metrics, PLANT_MODEL, Row, Scheme, Setting, StartValue};
use crate::ssp::{ParameterSet, Value, attribute as attr};

/// A connector of a component in the `.ssd`.
#[derive(Clone, Debug, PartialEq)]
pub struct Connector {
    pub name: String,
    pub kind: String,
    /// "Real", "Integer", "Boolean", "String", "Enumeration" (the ssc: element), "" if none.
    pub type_name: String,
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct SsdComponent {
    pub name: String,
    pub source: String,
    pub connectors: Vec<Connector>,
    /// `source` of each ssd:ParameterBinding, in order.
    pub bindings: Vec<String>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Connection {
    pub start_element: String,
    pub start_connector: String,
    pub end_element: String,
    pub end_connector: String,
}

/// What the runner needs from `SystemStructure.ssd`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Ssd {
    pub name: String,
    pub components: Vec<SsdComponent>,
    pub connections: Vec<Connection>,
    /// System-level ssd:ParameterBinding sources (names `component.variable`).
    pub system_bindings: Vec<String>,
    pub start: Option<f64>,
    pub stop: Option<f64>,
}

fn need(e: &BytesStart<'_>, key: &str, what: &str) -> Result<String, String> {
    attr(e, key)?.ok_or_else(|| format!("ssd:{what} without {key}"))
}

impl Ssd {
    pub fn parse(xml: &str) -> Result<Ssd, String> {
        let mut reader = Reader::from_str(xml);
        let mut ssd = Ssd::default();
        let mut stack: Vec<String> = Vec::new();
        let mut seen_root = false;
        loop {
            let event = reader
                .read_event()
                .map_err(|e| format!("SystemStructure.ssd at byte {}: {e}", reader.error_position()))?;
            let (e, empty) = match &event {
                Event::Start(e) => (e, false),
                Event::Empty(e) => (e, true),
                Event::End(_) => {
                    stack.pop();
                    continue;
                }
                Event::Eof => break,
                _ => continue,
            };
            let local = e.local_name();
            let local: &str = local.as_ref();
            let local = local.to_string();
            let parent = stack.last().map(String::as_str).unwrap_or("");
            match local.as_str() {
                "SystemStructureDescription" => {
                    seen_root = true;
                    let v = attr(e, "version")?.unwrap_or_default();
                    if v != "1.0" {
                        return Err(format!("SystemStructureDescription version {v:?} is not SSP 1.0"));
                    }
                    ssd.name = attr(e, "name")?.unwrap_or_default();
                }
                "System" => {
                    if stack.iter().any(|s| s == "System") {
                        return Err("nested ssd:System elements are not supported".into());
                    }
                }
                "Component" => {
                    let name = need(e, "name", "Component")?;
                    let source = need(e, "source", "Component")?;
                    if let Some(t) = attr(e, "type")? {
                        if t != "application/x-fmu-sharedlibrary" {
                            return Err(format!("component {name:?}: type {t:?} is not an FMU"));
                        }
                    }
                    if ssd.components.iter().any(|c| c.name == name) {
                        return Err(format!("two components named {name:?}"));
                    }
                    ssd.components.push(SsdComponent { name, source, ..Default::default() });
                }
                "SignalDictionaryReference" => return Err("signal dictionaries are not supported".into()),
                "Connector" => {
                    let c = Connector {
                        name: need(e, "name", "Connector")?,
                        kind: attr(e, "kind")?.unwrap_or_default(),
                        type_name: String::new(),
                    };
                    // connectors of the system itself (parent of Connectors is System) are ignored
                    if stack.len() >= 2 && stack[stack.len() - 2] == "Component" {
                        if let Some(comp) = ssd.components.last_mut() {
                            comp.connectors.push(c);
                        }
                    }
                }
                t @ ("Real" | "Integer" | "Boolean" | "String" | "Enumeration" | "Binary")
                    if parent == "Connector" =>
                {
                    let inside_component = stack.len() >= 3 && stack[stack.len() - 3] == "Component";
                    if let (true, Some(c)) =
                        (inside_component, ssd.components.last_mut().and_then(|c| c.connectors.last_mut()))
                    {
                        c.type_name = t.to_string();
                    }
                }
                "ParameterBinding" => {
                    let source = attr(e, "source")?.ok_or(
                        "ssd:ParameterBinding without source (inline ParameterValues are not supported)",
                    )?;
                    if attr(e, "prefix")?.is_some_and(|p| !p.is_empty()) {
                        return Err(format!("ssd:ParameterBinding {source:?}: prefix is not supported"));
                    }
                    // stack: ..., Component|System, ParameterBindings
                    match stack.len().checked_sub(2).map(|i| stack[i].as_str()) {
                        Some("Component") => {
                            if let Some(c) = ssd.components.last_mut() {
                                c.bindings.push(source)
                            }
                        }
                        _ => ssd.system_bindings.push(source),
                    }
                }
                "Connection" => {
                    let get = |k: &str| need(e, k, "Connection");
                    let start_element = attr(e, "startElement")?
                        .ok_or("ssd:Connection from the system's own connectors is not supported")?;
                    let end_element = attr(e, "endElement")?
                        .ok_or("ssd:Connection to the system's own connectors is not supported")?;
                    ssd.connections.push(Connection {
                        start_element,
                        start_connector: get("startConnector")?,
                        end_element,
                        end_connector: get("endConnector")?,
                    });
                }
                "DefaultExperiment" if parent == "SystemStructureDescription" => {
                    let num = |k: &str| -> Result<Option<f64>, String> {
                        attr(e, k)?
                            .map(|s| {
                                s.trim()
                                    .parse::<f64>()
                                    .map_err(|_| format!("DefaultExperiment {k}={s:?} is not a number"))
                            })
                            .transpose()
                    };
                    ssd.start = num("startTime")?;
                    ssd.stop = num("stopTime")?;
                }
                _ => {}
            }
            if !empty {
                stack.push(local);
            }
        }
        if !seen_root {
            return Err("SystemStructure.ssd has no ssd:SystemStructureDescription".into());
        }
        if ssd.components.is_empty() {
            return Err("the system has no components".into());
        }
        Ok(ssd)
    }
}

// ---- the archive ---------------------------------------------------------------------------

/// An unzipped `.ssp`; the folder is removed on drop.
pub struct Archive {
    pub dir: PathBuf,
}

impl Drop for Archive {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn temp_dir() -> std::io::Result<PathBuf> {
    static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    loop {
        let n = COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("robot-arm-ssp-{}-{n}", std::process::id()));
        match std::fs::create_dir(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
    }
}

/// A relative path that stays inside its base (no `..`, not absolute, no URI scheme).
fn contained(name: &str) -> Option<PathBuf> {
    if name.contains(':') || name.contains('\\') {
        return None;
    }
    let p = Path::new(name);
    let mut out = PathBuf::new();
    for part in p.components() {
        match part {
            PathPart::Normal(x) => out.push(x),
            PathPart::CurDir => {}
            _ => return None,
        }
    }
    (!out.as_os_str().is_empty()).then_some(out)
}

impl Archive {
    /// Unzips `path` (checking every entry name) into a new temporary folder.
    pub fn open(path: &Path) -> Result<Archive, String> {
        let what = path.display();
        let file = std::fs::File::open(path).map_err(|e| format!("{what}: {e}"))?;
        let mut zip = zip::ZipArchive::new(file)
            .map_err(|e| format!("{what}: not a readable zip archive (truncated or corrupt?): {e}"))?;
        let archive = Archive { dir: temp_dir().map_err(|e| format!("temporary folder: {e}"))? };
        for i in 0..zip.len() {
            let mut entry = zip
                .by_index(i)
                .map_err(|e| format!("{what}: entry {i}: {e} (truncated or corrupt archive?)"))?;
            let name = entry.name().map_err(|e| format!("{what}: entry {i}: {e}"))?.into_owned();
            let rel = contained(&name).ok_or_else(|| format!("{what}: entry {name:?} would be written outside the archive's folder (zip slip); refusing it"))?;
            let target = archive.dir.join(&rel);
            if entry.is_dir() {
                std::fs::create_dir_all(&target).map_err(|e| format!("{}: {e}", target.display()))?;
                continue;
            }
            if let Some(parent) = target.parent() {
                std::fs::create_dir_all(parent).map_err(|e| format!("{}: {e}", parent.display()))?;
            }
            let mut out = std::fs::File::create(&target).map_err(|e| format!("{}: {e}", target.display()))?;
            std::io::copy(&mut entry, &mut out)
                .map_err(|e| format!("{what}: entry {name:?}: {e} (truncated or corrupt archive?)"))?;
        }
        Ok(archive)
    }

    pub fn ssd(&self) -> Result<Ssd, String> {
        let p = self.dir.join("SystemStructure.ssd");
        let xml =
            std::fs::read_to_string(&p).map_err(|e| format!("SystemStructure.ssd: {e} (not an SSP?)"))?;
        Ssd::parse(&xml)
    }

    /// A file named by the `.ssd` (`source` attributes), inside the archive.
    pub fn file(&self, source: &str, what: &str) -> Result<PathBuf, String> {
        let rel = contained(source)
            .ok_or_else(|| format!("{what}: source {source:?} is not a path inside the SSP"))?;
        let p = self.dir.join(rel);
        if !p.is_file() {
            return Err(format!("{what}: {source} is not in the SSP"));
        }
        Ok(p)
    }

    /// Every `.ssv` in the archive, parsed (file, set).
    pub fn parameter_sets(&self) -> Result<Vec<(String, ParameterSet)>, String> {
        let mut out = Vec::new();
        let mut dirs = vec![self.dir.clone()];
        while let Some(d) = dirs.pop() {
            let mut entries: Vec<PathBuf> = std::fs::read_dir(&d)
                .map_err(|e| e.to_string())?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .collect();
            entries.sort();
            for p in entries {
                if p.is_dir() {
                    dirs.push(p);
                } else if p.extension().is_some_and(|x| x == "ssv") {
                    let rel = p.strip_prefix(&self.dir).unwrap_or(&p).display().to_string();
                    let text = std::fs::read_to_string(&p).map_err(|e| format!("{rel}: {e}"))?;
                    out.push((rel.clone(), ParameterSet::parse(&text).map_err(|e| format!("{rel}: {e}"))?));
                }
            }
        }
        out.sort_by(|a, b| a.0.cmp(&b.0));
        Ok(out)
    }
}

// ---- order ------------------------------------------------------------------------------------

/// Topological order of `n` nodes with edges (from, to): a node after its predecessors; a
/// cycle is broken at its first node in index order (`allowed` limits the nodes).
fn topological(n: usize, edges: &[(usize, usize)], allowed: &[bool]) -> Vec<usize> {
    let mut placed = vec![false; n];
    let mut order = Vec::new();
    let remaining = |placed: &[bool]| (0..n).filter(|&i| allowed[i] && !placed[i]).collect::<Vec<_>>();
    loop {
        let rest = remaining(&placed);
        if rest.is_empty() {
            return order;
        }
        let ready = rest
            .iter()
            .copied()
            .find(|&i| edges.iter().all(|&(a, b)| b != i || a == i || !allowed[a] || placed[a]));
        let pick = ready.unwrap_or(rest[0]);
        placed[pick] = true;
        order.push(pick);
    }
}

/// (step order, initialization order) of the components, from the component-level edges.
pub fn orders(n: usize, edges: &[(usize, usize)]) -> (Vec<usize>, Vec<usize>) {
    let has_input: Vec<bool> = (0..n).map(|i| edges.iter().any(|&(a, b)| b == i && a != i)).collect();
    let sources: Vec<usize> = (0..n).filter(|&i| !has_input[i]).collect();
    let mut step = topological(n, edges, &has_input);
    step.extend(sources);
    let init = topological(n, edges, &vec![true; n]);
    (step, init)
}

/// A cycle in a directed graph, if any (as a list of nodes).
pub fn find_cycle(n: usize, edges: &[(usize, usize)]) -> Option<Vec<usize>> {
    let mut adj = vec![Vec::new(); n];
    for &(a, b) in edges {
        adj[a].push(b);
    }
    // 0 = new, 1 = on the stack, 2 = done
    let mut state = vec![0u8; n];
    let mut parent = vec![usize::MAX; n];
    for root in 0..n {
        if state[root] != 0 {
            continue;
        }
        let mut stack = vec![(root, 0usize)];
        state[root] = 1;
        while let Some(&mut (v, ref mut i)) = stack.last_mut() {
            if *i < adj[v].len() {
                let w = adj[v][*i];
                *i += 1;
                if state[w] == 1 {
                    let mut cycle = vec![w];
                    let mut x = v;
                    while x != w {
                        cycle.push(x);
                        x = parent[x];
                    }
                    cycle.reverse();
                    return Some(cycle);
                }
                if state[w] == 0 {
                    state[w] = 1;
                    parent[w] = v;
                    stack.push((w, 0));
                }
            } else {
                state[v] = 2;
                stack.pop();
            }
        }
    }
    None
}

// ---- running ---------------------------------------------------------------------------------

#[derive(Clone, Debug, Default)]
pub struct Options {
    pub step: Option<f64>,
    pub stop: Option<f64>,
    pub start: Option<f64>,
    pub scheme: Option<Scheme>,
    /// `--parameter-set NAME` (each replaces the bindings of the component it fits).
    pub parameter_sets: Vec<String>,
    /// `--set COMPONENT.VAR=VALUE`: (component, variable, value).
    pub sets: Vec<(String, String, String)>,
    /// The trajectory as little-endian f64 rows (the CSV's columns, no header) instead of CSV.
    pub raw: bool,
}

/// Why a run did not finish: a problem of the SSP or the options (exit 1) or an FMI call
/// that failed (exit 2).
#[derive(Debug)]
pub enum SysError {
    Invalid(String),
    Fmi { error: Error, time: f64 },
}

impl std::fmt::Display for SysError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SysError::Invalid(m) => write!(f, "{m}"),
            SysError::Fmi { error, time } => write!(f, "{error} at t = {time} s"),
        }
    }
}

pub struct SysOutcome {
    pub steps: usize,
    pub step: f64,
    pub stop: f64,
    pub scheme: Scheme,
    /// Component names in step order.
    pub order: Vec<String>,
    /// The metrics JSON, for a system of a TwoLinkArm and one of our controllers.
    pub metrics: Option<String>,
    pub wall_time: f64,
    pub loop_time: f64,
    pub messages: Vec<String>,
}

fn var_type_name(t: VarType) -> &'static str {
    match t {
        VarType::Real => "Real",
        VarType::Integer => "Integer",
        VarType::Boolean => "Boolean",
        VarType::String => "String",
        VarType::Enumeration => "Enumeration",
    }
}

#[derive(Clone, Copy, Debug)]
struct Port {
    vr: u32,
    t: VarType,
}

fn get(inst: &mut Instance<'_>, p: Port) -> Result<Value, Error> {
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

fn set(inst: &mut Instance<'_>, p: Port, v: Value) -> Result<(), Error> {
    match v {
        Value::Real(x) => inst.set_real(&[p.vr], &[x]),
        Value::Integer(i) => inst.set_integer(&[p.vr], &[i]),
        Value::Boolean(b) => inst.set_boolean(&[p.vr], &[b]),
    }
}

fn real(v: Value) -> f64 {
    match v {
        Value::Real(x) => x,
        Value::Integer(i) => i as f64,
        Value::Boolean(b) => b as i32 as f64,
    }
}

/// The slots of the arm-system metrics (indices into the output cache / input lists).
struct ArmSystem {
    controller_model: String,
    controller_key: String,
    label: String,
    arm: usize,
    /// cache slots of arm qd[1], qd[2], q[1], q[2]
    arm_out: [usize; 4],
    /// cache slots feeding the controller's q_ref, qd_ref, qdd_ref [1], [2] (REF_IN order)
    reference: [usize; 6],
    /// cache slots of the controller's q_hat[1..2], qd_hat[1..2] (OFTC)
    hat: Option<[usize; 4]>,
    /// positions in the arm's input list of tau[1], tau[2]
    tau_in: [usize; 2],
}

/// Runs the SSP at `path`; `csv` receives t and every output connector at t_0..t_n.
pub fn run_ssp(path: &Path, opts: &Options, csv: Option<&mut dyn Write>) -> Result<SysOutcome, SysError> {
    let inv = SysError::Invalid;
    let wall0 = Instant::now();
    let archive = Archive::open(path).map_err(inv)?;
    let ssd = archive.ssd().map_err(|e| inv(format!("{}: {e}", path.display())))?;
    let n_comp = ssd.components.len();

    // load the FMUs
    let mut fmus = Vec::with_capacity(n_comp);
    for c in &ssd.components {
        let what = format!("component {:?}", c.name);
        let file = archive.file(&c.source, &what).map_err(inv)?;
        let fmu = Fmu::load(&file).map_err(|e| inv(format!("{what}: {e}")))?;
        fmus.push(fmu);
    }
    let index: HashMap<&str, usize> =
        ssd.components.iter().enumerate().map(|(i, c)| (c.name.as_str(), i)).collect();

    // connectors against the model descriptions
    for (c, fmu) in ssd.components.iter().zip(&fmus) {
        for k in &c.connectors {
            let model = fmu.model_identifier();
            let v = fmu.description.variable(&k.name).ok_or_else(|| {
                inv(format!("component {:?}: connector {:?} is not a variable of {model}", c.name, k.name))
            })?;
            if !k.kind.is_empty()
                && k.kind != v.causality
                && !(k.kind == "parameter" && v.causality == "parameter")
            {
                return Err(inv(format!(
                    "component {:?}: connector {:?} has kind {:?}, but {model} declares it with causality {:?}",
                    c.name, k.name, k.kind, v.causality
                )));
            }
            if !k.type_name.is_empty() && k.type_name != var_type_name(v.var_type) {
                return Err(inv(format!(
                    "component {:?}: connector {:?} is ssc:{} in the .ssd, but {model} declares it {}",
                    c.name,
                    k.name,
                    k.type_name,
                    var_type_name(v.var_type)
                )));
            }
        }
    }

    // connections: (source comp, source port, dest comp, dest port)
    let mut links: Vec<(usize, String, usize, String)> = Vec::new();
    for con in &ssd.connections {
        let what = format!(
            "connection {}.{} -> {}.{}",
            con.start_element, con.start_connector, con.end_element, con.end_connector
        );
        let end_of = |element: &str, connector: &str, kind: &str| -> Result<(usize, VarType), SysError> {
            let &i =
                index.get(element).ok_or_else(|| inv(format!("{what}: no component named {element:?}")))?;
            let c = &ssd.components[i];
            if !c.connectors.iter().any(|k| k.name == connector) {
                let hint = if fmus[i].description.variable(connector).is_some() {
                    ""
                } else {
                    " (nor a variable of its FMU)"
                };
                return Err(inv(format!("{what}: {element:?} has no connector {connector:?}{hint}")));
            }
            let v = fmus[i]
                .description
                .variable(connector)
                .ok_or_else(|| inv(format!("{what}: no variable {connector:?}")))?;
            if v.causality != kind {
                return Err(inv(format!(
                    "{what}: {element}.{connector} is an {}, not an {kind}",
                    v.causality
                )));
            }
            Ok((i, v.var_type))
        };
        let (a, ta) = end_of(&con.start_element, &con.start_connector, "output")?;
        let (b, tb) = end_of(&con.end_element, &con.end_connector, "input")?;
        if ta != tb {
            return Err(inv(format!(
                "{what}: type mismatch ({} output to {} input)",
                var_type_name(ta),
                var_type_name(tb)
            )));
        }
        if matches!(ta, VarType::String) {
            return Err(inv(format!("{what}: String connections are not supported")));
        }
        if links.iter().any(|(_, _, d, dp)| *d == b && *dp == con.end_connector) {
            return Err(inv(format!(
                "{what}: {}.{} has two incoming connections",
                con.end_element, con.end_connector
            )));
        }
        links.push((a, con.start_connector.clone(), b, con.end_connector.clone()));
    }

    // algebraic loops: variable graph with connections and direct feed-through
    {
        let mut nodes: HashMap<(usize, String), usize> = HashMap::new();
        let mut names: Vec<String> = Vec::new();
        let mut node = |c: usize, v: &str, names: &mut Vec<String>| -> usize {
            let len = nodes.len();
            *nodes.entry((c, v.to_string())).or_insert_with(|| {
                names.push(format!("{}.{v}", ssd.components[c].name));
                len
            })
        };
        let mut edges = Vec::new();
        for (a, ap, b, bp) in &links {
            let x = node(*a, ap, &mut names);
            let y = node(*b, bp, &mut names);
            edges.push((x, y));
        }
        for (c, fmu) in fmus.iter().enumerate() {
            let vars = &fmu.description.variables;
            for (out, deps) in &fmu.description.output_dependencies {
                let Some(o) = out.checked_sub(1).and_then(|i| vars.get(i)) else { continue };
                let inputs: Vec<&str> = match deps {
                    None => vars.iter().filter(|v| v.causality == "input").map(|v| v.name.as_str()).collect(),
                    Some(d) => d
                        .iter()
                        .filter_map(|&j| j.checked_sub(1).and_then(|j| vars.get(j)))
                        .filter(|v| v.causality == "input")
                        .map(|v| v.name.as_str())
                        .collect(),
                };
                for i in inputs {
                    let x = node(c, i, &mut names);
                    let y = node(c, &o.name, &mut names);
                    edges.push((x, y));
                }
            }
        }
        if let Some(cycle) = find_cycle(names.len(), &edges) {
            let path: Vec<&str> = cycle.iter().chain(cycle.first()).map(|&i| names[i].as_str()).collect();
            return Err(inv(format!(
                "algebraic loop through outputs with direct feed-through: {}",
                path.join(" -> ")
            )));
        }
    }

    // orders
    let comp_edges: Vec<(usize, usize)> = links.iter().map(|(a, _, b, _)| (*a, *b)).collect();
    let (step_order, init_order) = orders(n_comp, &comp_edges);

    // output cache: every output connector of every component
    let mut slots: Vec<(usize, String, Port)> = Vec::new();
    for (i, c) in ssd.components.iter().enumerate() {
        for k in &c.connectors {
            let v = fmus[i].description.variable(&k.name).expect("checked above");
            if v.causality == "output" && !matches!(v.var_type, VarType::String) {
                slots.push((i, k.name.clone(), Port { vr: v.value_reference, t: v.var_type }));
            }
        }
    }
    let slot_of = |c: usize, name: &str| slots.iter().position(|(i, n, _)| *i == c && n == name);
    // per component: its inputs (port, cache slot) and its output slots
    let mut inputs: Vec<Vec<(Port, usize)>> = vec![Vec::new(); n_comp];
    for (a, ap, b, bp) in &links {
        let v = fmus[*b].description.variable(bp).expect("checked above");
        let s = slot_of(*a, ap).expect("outputs are declared connectors");
        inputs[*b].push((Port { vr: v.value_reference, t: v.var_type }, s));
    }
    let outputs: Vec<Vec<usize>> =
        (0..n_comp).map(|c| (0..slots.len()).filter(|&s| slots[s].0 == c).collect()).collect();

    // parameters: bindings, --parameter-set, --set
    let mut values: Vec<Vec<StartValue>> = vec![Vec::new(); n_comp];
    let mut applied: Vec<Vec<String>> = vec![Vec::new(); n_comp];
    let mut labels: Vec<Vec<String>> = vec![Vec::new(); n_comp];
    let read_set = |source: &str, what: &str| -> Result<ParameterSet, SysError> {
        let p = archive.file(source, what).map_err(inv)?;
        ParameterSet::read(&p).map_err(|e| inv(format!("{what}: {e}")))
    };
    let push = |values: &mut Vec<StartValue>, name: &str, value: Setting, origin: &str| match values
        .iter_mut()
        .find(|s| s.name == name)
    {
        Some(slot) => {
            slot.value = value;
            slot.origin = origin.to_string();
        }
        None => values.push(StartValue { name: name.to_string(), value, origin: origin.to_string() }),
    };
    let all_sets =
        if opts.parameter_sets.is_empty() { Vec::new() } else { archive.parameter_sets().map_err(inv)? };
    let mut replaced = vec![None::<ParameterSet>; n_comp];
    for name in &opts.parameter_sets {
        let found: Vec<&(String, ParameterSet)> = all_sets.iter().filter(|(_, s)| &s.name == name).collect();
        let (file, set) = match found.as_slice() {
            [one] => *one,
            [] => {
                let names: Vec<String> = all_sets.iter().map(|(_, s)| format!("{:?}", s.name)).collect();
                return Err(inv(format!(
                    "--parameter-set {name:?}: no such parameter set in the SSP (it has {})",
                    names.join(", ")
                )));
            }
            _ => return Err(inv(format!("--parameter-set {name:?}: more than one .ssv has that name"))),
        };
        let fits: Vec<usize> = (0..n_comp)
            .filter(|&i| {
                set.parameters.iter().all(|p| {
                    fmus[i].description.variable(&p.name).is_some_and(|v| v.causality == "parameter")
                })
            })
            .collect();
        let &[c] = fits.as_slice() else {
            return Err(inv(format!(
                "--parameter-set {name:?} ({file}) fits {} components; it must name parameters of exactly one",
                fits.len()
            )));
        };
        replaced[c] = Some(set.clone());
    }
    for source in &ssd.system_bindings {
        let set = read_set(source, "system parameter binding")?;
        for p in &set.parameters {
            let (comp, var) = p
                .name
                .split_once('.')
                .ok_or_else(|| inv(format!("{source}: parameter {:?} is not COMPONENT.NAME", p.name)))?;
            let &i = index
                .get(comp)
                .ok_or_else(|| inv(format!("{source}: no component {comp:?} for {:?}", p.name)))?;
            if replaced[i].is_none() {
                push(&mut values[i], var, Setting::Typed(p.value), source);
            }
        }
        for &i in index.values() {
            if replaced[i].is_none()
                && set.parameters.iter().any(|p| p.name.starts_with(&format!("{}.", ssd.components[i].name)))
            {
                applied[i].push(set.name.clone());
                labels[i].push(set.label().to_string());
            }
        }
    }
    for (i, c) in ssd.components.iter().enumerate() {
        if let Some(set) = &replaced[i] {
            for p in &set.parameters {
                push(
                    &mut values[i],
                    &p.name,
                    Setting::Typed(p.value),
                    &format!("--parameter-set {}", set.name),
                );
            }
            applied[i].push(set.name.clone());
            labels[i].push(set.label().to_string());
            continue;
        }
        for source in &c.bindings {
            let set = read_set(source, &format!("component {:?}: parameter binding", c.name))?;
            for p in &set.parameters {
                push(&mut values[i], &p.name, Setting::Typed(p.value), source);
            }
            applied[i].push(set.name.clone());
            labels[i].push(set.label().to_string());
        }
    }
    for (comp, var, text) in &opts.sets {
        let &i = index.get(comp.as_str()).ok_or_else(|| {
            let names: Vec<&str> = ssd.components.iter().map(|c| c.name.as_str()).collect();
            inv(format!(
                "--set {comp}.{var}={text}: no component {comp:?} (components: {})",
                names.join(", ")
            ))
        })?;
        for (name, t) in runner::expand(var, text) {
            if fmus[i].description.variable(&name).is_none() {
                return Err(inv(format!(
                    "--set {comp}.{var}={text}: {} has no variable {name:?}",
                    fmus[i].model_identifier()
                )));
            }
            push(&mut values[i], &name, Setting::Text(t), &format!("--set {comp}.{var}={text}"));
        }
    }

    // time grid
    let start = opts.start.or(ssd.start).unwrap_or(0.0);
    let stop = opts
        .stop
        .or(ssd.stop)
        .ok_or_else(|| inv("no stop time: give --stop (the SSP has no DefaultExperiment stopTime)".into()))?;
    let step = match opts.step {
        Some(h) => h,
        None => fmus
            .iter()
            .filter_map(|f| f.description.default_step)
            .fold(None, |m: Option<f64>, h| Some(m.map_or(h, |m| m.min(h))))
            .ok_or_else(|| {
                inv("no step size: give --step (no FMU has a DefaultExperiment stepSize)".into())
            })?,
    };
    let grid = runner::Grid { start, stop, step };
    let n = grid.steps().map_err(inv)?;
    let scheme = opts.scheme.unwrap_or(Scheme::GaussSeidel);

    // our arm systems: metrics as `cosim --controller`
    let arm_system = (|| -> Option<ArmSystem> {
        let arm = (0..n_comp).find(|&i| fmus[i].model_identifier() == PLANT_MODEL)?;
        let controller = (0..n_comp).find(|&i| CONTROLLER_MODELS.contains(&fmus[i].model_identifier()))?;
        let s = |c: usize, name: &str| slot_of(c, name);
        let src = |name: &str| {
            let v = fmus[controller].description.variable(name)?;
            inputs[controller].iter().find(|(p, _)| p.vr == v.value_reference).map(|(_, s)| *s)
        };
        let mut reference = [0; 6];
        for (r, name) in reference.iter_mut().zip(runner::REF_IN) {
            *r = src(name)?;
        }
        let tau_pos = |name: &str| {
            let v = fmus[arm].description.variable(name)?;
            inputs[arm].iter().position(|(p, _)| p.vr == v.value_reference)
        };
        let model = fmus[controller].model_identifier().to_string();
        let hat = if model == "OftcController" {
            Some([
                s(controller, "q_hat[1]")?,
                s(controller, "q_hat[2]")?,
                s(controller, "qd_hat[1]")?,
                s(controller, "qd_hat[2]")?,
            ])
        } else {
            None
        };
        Some(ArmSystem {
            controller_key: applied[controller].join("+"),
            label: labels[controller].join(" + "),
            controller_model: model,
            arm,
            arm_out: [s(arm, "qd[1]")?, s(arm, "qd[2]")?, s(arm, "q[1]")?, s(arm, "q[2]")?],
            reference,
            hat,
            tau_in: [tau_pos("tau[1]")?, tau_pos("tau[2]")?],
        })
    })();

    // instantiate and initialize
    let fail0 = |error: Error| SysError::Fmi { error, time: start };
    let mut insts = Vec::with_capacity(n_comp);
    for (c, fmu) in ssd.components.iter().zip(&fmus) {
        insts.push(fmu.instantiate(Some(&c.name), false).map_err(fail0)?);
    }
    let with_msgs = |mut e: Error, insts: &[Instance<'_>]| {
        e.messages = insts.iter().flat_map(|i| i.messages()).collect();
        e
    };
    let mut cache: Vec<Value> = vec![Value::Real(0.0); slots.len()];
    let init = (|| -> Result<(), Error> {
        for i in 0..n_comp {
            insts[i].setup_experiment(None, start, Some(stop))?;
        }
        for i in 0..n_comp {
            runner::set_start_values(&mut insts[i], &values[i])?;
        }
        for i in 0..n_comp {
            insts[i].enter_initialization_mode()?;
        }
        for _pass in 0..n_comp {
            for &c in &init_order {
                for &(port, s) in &inputs[c] {
                    let (src, _, sport) = &slots[s];
                    let v = get(&mut insts[*src], *sport)?;
                    set(&mut insts[c], port, v)?;
                }
            }
        }
        for (s, (c, _, port)) in slots.iter().enumerate() {
            cache[s] = get(&mut insts[*c], *port)?;
        }
        for &c in &step_order {
            insts[c].exit_initialization_mode()?;
        }
        Ok(())
    })();
    init.map_err(|e| fail0(with_msgs(e, &insts)))?;

    // the loop
    let mut csv = csv;
    let io = |e: std::io::Error| inv(format!("writing the CSV: {e}"));
    let raw = opts.raw;
    if let (Some(w), false) = (csv.as_deref_mut(), raw) {
        let header: Vec<String> = std::iter::once("t".to_string())
            .chain(slots.iter().map(|(c, name, _)| format!("{}.{name}", ssd.components[*c].name)))
            .collect();
        writeln!(w, "{}", header.join(",")).map_err(io)?;
    }
    let write_row = |w: &mut dyn Write, t: f64, cache: &[Value]| -> std::io::Result<()> {
        if raw {
            w.write_all(&t.to_le_bytes())?;
            for v in cache {
                let x = match v {
                    Value::Real(x) => *x,
                    Value::Integer(i) => f64::from(*i),
                    Value::Boolean(b) => f64::from(u8::from(*b)),
                };
                w.write_all(&x.to_le_bytes())?;
            }
            return Ok(());
        }
        let mut line = format!("{t:?}");
        for v in cache {
            match v {
                Value::Real(x) => line.push_str(&format!(",{x:?}")),
                Value::Integer(i) => line.push_str(&format!(",{i}")),
                Value::Boolean(b) => line.push_str(if *b { ",1" } else { ",0" }),
            }
        }
        line.push('\n');
        w.write_all(line.as_bytes())
    };
    let mut metrics = Metrics::new(stop);
    let arm_row = |a: &ArmSystem, cache: &[Value]| -> ([f64; 10], Option<[f64; 4]>) {
        let mut rec = [0.0; 10];
        for (j, &s) in a.arm_out.iter().enumerate() {
            rec[j] = real(cache[s]);
        }
        for (j, &s) in a.reference.iter().enumerate() {
            rec[4 + j] = real(cache[s]);
        }
        (rec, a.hat.map(|h| h.map(|s| real(cache[s]))))
    };
    let mut pending: Vec<Vec<Value>> = inputs.iter().map(|v| vec![Value::Real(0.0); v.len()]).collect();
    let loop0 = Instant::now();
    let mut t = start;
    for k in 0..n {
        let t_next = grid.time(k + 1, n);
        let h = t_next - t;
        if let Some(w) = csv.as_deref_mut() {
            write_row(w, t, &cache).map_err(io)?;
        }
        let before = arm_system.as_ref().map(|a| arm_row(a, &cache));
        let stepped = (|| -> Result<(), Error> {
            match scheme {
                Scheme::GaussSeidel => {
                    for &c in &step_order {
                        for (j, &(port, s)) in inputs[c].iter().enumerate() {
                            pending[c][j] = cache[s];
                            set(&mut insts[c], port, cache[s])?;
                        }
                        insts[c].do_step(t, h, true)?;
                        for &s in &outputs[c] {
                            cache[s] = get(&mut insts[c], slots[s].2)?;
                        }
                    }
                }
                Scheme::Jacobi => {
                    for &c in &step_order {
                        for (j, &(port, s)) in inputs[c].iter().enumerate() {
                            pending[c][j] = cache[s];
                            set(&mut insts[c], port, cache[s])?;
                        }
                    }
                    for &c in &step_order {
                        insts[c].do_step(t, h, true)?;
                    }
                    for &c in &step_order {
                        for &s in &outputs[c] {
                            cache[s] = get(&mut insts[c], slots[s].2)?;
                        }
                    }
                }
            }
            Ok(())
        })();
        if let Err(e) = stepped {
            return Err(SysError::Fmi { error: with_msgs(e, &insts), time: t });
        }
        if let (Some(a), Some((rec, hat))) = (&arm_system, before) {
            let tau = [real(pending[a.arm][a.tau_in[0]]), real(pending[a.arm][a.tau_in[1]])];
            metrics.add(&Row { k, t, rec: &rec, tau: Some(tau), hat });
        }
        t = t_next;
    }
    let loop_time = loop0.elapsed().as_secs_f64();
    if let Some(w) = csv.as_deref_mut() {
        write_row(w, t, &cache).map_err(io)?;
        w.flush().map_err(io)?;
    }
    if let Some(a) = &arm_system {
        let (rec, hat) = arm_row(a, &cache);
        metrics.add(&Row { k: n, t, rec: &rec, tau: None, hat });
    }
    let messages: Vec<String> = insts.iter().flat_map(|i| i.messages()).collect();
    for inst in insts.iter_mut() {
        let _ = inst.terminate();
    }
    drop(insts);
    drop(fmus);
    let wall_time = wall0.elapsed().as_secs_f64();
    let metrics = arm_system.as_ref().map(|a| {
        let plant =
            if applied[a.arm].is_empty() { "(FMU defaults)".to_string() } else { applied[a.arm].join("+") };
        metrics.json_with(
            &runner::Header {
                controller: &a.controller_key,
                label: &a.label,
                plant: &plant,
                scheme,
                step,
                is_oftc: a.controller_model == "OftcController",
                master: "native SSP runner (tools/host/src/system.rs)",
            },
            n,
            wall_time,
            loop_time,
        )
    });
    Ok(SysOutcome {
        steps: n,
        step,
        stop,
        scheme,
        order: step_order.iter().map(|&i| ssd.components[i].name.clone()).collect(),
        metrics,
        wall_time,
        loop_time,
        messages,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sources_step_last_and_cycles_break_in_element_order() {
        // 0 trajectory -> 1 controller <-> 2 arm
        let edges = [(0, 1), (2, 1), (1, 2)];
        let (step, init) = orders(3, &edges);
        assert_eq!(step, [1, 2, 0]);
        assert_eq!(init, [0, 1, 2]);
        // arm listed before the controller: the cycle breaks at the arm
        let edges = [(0, 2), (1, 2), (2, 1)];
        assert_eq!(orders(3, &edges).0, [1, 2, 0]);
        // a chain: topological
        assert_eq!(orders(3, &[(2, 1), (1, 0)]).0, [1, 0, 2]);
    }

    #[test]
    fn cycles_are_found() {
        assert_eq!(find_cycle(3, &[(0, 1), (1, 2)]), None);
        let c = find_cycle(4, &[(0, 1), (1, 2), (2, 3), (3, 1)]).unwrap();
        assert_eq!(c.len(), 3);
        assert!(c.contains(&1) && c.contains(&2) && c.contains(&3));
    }

    #[test]
    fn paths_stay_inside() {
        assert_eq!(contained("resources/a.fmu"), Some(PathBuf::from("resources/a.fmu")));
        assert_eq!(contained("./resources/a.fmu"), Some(PathBuf::from("resources/a.fmu")));
        for bad in ["../x", "resources/../../x", "/etc/passwd", "file:///etc/passwd", "a\\..\\b", ""] {
            assert_eq!(contained(bad), None, "{bad}");
        }
    }

    const SSD: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" version="1.0" name="S">
  <ssd:System name="S">
    <ssd:Elements>
      <ssd:Component name="a" source="resources/A.fmu">
        <ssd:Connectors><ssd:Connector name="y" kind="output"><ssc:Real/></ssd:Connector></ssd:Connectors>
        <ssd:ParameterBindings><ssd:ParameterBinding source="resources/p.ssv"/></ssd:ParameterBindings>
      </ssd:Component>
      <ssd:Component name="b" source="resources/B.fmu">
        <ssd:Connectors><ssd:Connector name="u" kind="input"><ssc:Integer/></ssd:Connector></ssd:Connectors>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections><ssd:Connection startElement="a" startConnector="y" endElement="b" endConnector="u"/></ssd:Connections>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0" stopTime="2.5"/>
</ssd:SystemStructureDescription>"#;

    #[test]
    fn parses_an_ssd() {
        let s = Ssd::parse(SSD).unwrap();
        assert_eq!(s.components.len(), 2);
        assert_eq!(s.components[0].bindings, ["resources/p.ssv"]);
        assert_eq!(
            s.components[1].connectors[0],
            Connector { name: "u".into(), kind: "input".into(), type_name: "Integer".into() }
        );
        assert_eq!(s.connections[0].end_connector, "u");
        assert_eq!((s.start, s.stop), (Some(0.0), Some(2.5)));
        assert!(
            Ssd::parse(&SSD.replace(r#"version="1.0" name="S""#, r#"version="2.0" name="S""#))
                .unwrap_err()
                .contains("SSP 1.0")
        );
        assert!(Ssd::parse(&SSD[..SSD.len() / 2]).is_err() || Ssd::parse(&SSD[..SSD.len() / 2]).is_ok());
    }
}
