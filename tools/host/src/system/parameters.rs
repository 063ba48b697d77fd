//! Start values of the components: the `.ssd`'s parameter bindings, the `--parameter-set`s
//! and the `--set`s, merged per component into one ordered list, then set one
//! `fmi2SetXXX` per variable (FMI 3.0: `x[i]` is element i of the array `x`, set as the
//! whole array with that element changed, so the model sees the same sequence of values).
//!
//! Order per component: the system-level bindings, then the component's own bindings; the
//! first `--parameter-set` that names parameters of a component replaces both for it, the
//! later ones and the `--set`s are merged in. Merging is `dict.update`: a name already
//! listed keeps its place and takes the new value, a new name goes to the end. The order
//! matters for a model that checks its parameters at every set (TwoLinkArm requires
//! p1·p2 > p3² + p4² after each one).

use robot_arm_fmu::fmi::Status;

use crate::importer::{Error, RawStatus, VarType};
use crate::ssp::{ParameterSet, Value};

use super::archive::Archive;
use super::ssd::Ssd;
use super::unit::{ArrayImages, Slave, Unit};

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

/// `dict.update` of one value.
fn merge(values: &mut Vec<StartValue>, name: &str, value: Setting, origin: &str) {
    match values.iter_mut().find(|s| s.name == name) {
        Some(slot) => {
            slot.value = value;
            slot.origin = origin.to_string();
        }
        None => values.push(StartValue { name: name.to_string(), value, origin: origin.to_string() }),
    }
}

/// The start values of every component and the names of the parameter sets applied to each.
#[derive(Clone, Debug, Default)]
pub struct Parameters {
    pub values: Vec<Vec<StartValue>>,
    pub applied: Vec<Vec<String>>,
}

/// One `--parameter-set`: its name and (component, variable, value) in file order.
struct Override {
    name: String,
    origin: String,
    values: Vec<(usize, String, Value)>,
}

/// `--parameter-set NAME|FILE.ssv`: a set of the SSP (by `ssv:ParameterSet/@name`) or a file.
fn find_set(archive: &Archive, item: &str) -> Result<(String, ParameterSet), String> {
    let path = std::path::Path::new(item);
    if item.ends_with(".ssv") && path.is_file() {
        return Ok((item.to_string(), ParameterSet::read(path)?));
    }
    let all = archive.parameter_sets()?;
    let found: Vec<&(String, ParameterSet)> = all.iter().filter(|(_, s)| s.name == item).collect();
    match found.as_slice() {
        [one] => Ok((*one).clone()),
        [] => {
            let names: Vec<String> = all.iter().map(|(_, s)| format!("{:?}", s.name)).collect();
            Err(format!(
                "--parameter-set {item:?}: no such parameter set in the SSP (it has {})",
                names.join(", ")
            ))
        }
        _ => Err(format!("--parameter-set {item:?}: more than one .ssv has that name")),
    }
}

/// Where each parameter of `set` goes: names `component.variable` (every one), or plain
/// names that are all parameters of exactly one component.
fn targets(
    set: &ParameterSet,
    file: &str,
    ssd: &Ssd,
    fmus: &[Unit],
) -> Result<Vec<(usize, String, Value)>, String> {
    let index = |c: &str| ssd.components.iter().position(|k| k.name == c);
    let dotted: Option<Vec<(usize, String, Value)>> = set
        .parameters
        .iter()
        .map(|p| {
            let (c, v) = p.name.split_once('.')?;
            Some((index(c)?, v.to_string(), p.value))
        })
        .collect();
    if let Some(dotted) = dotted.filter(|d| !d.is_empty()) {
        for (c, v, _) in &dotted {
            if fmus[*c].variable(v).is_none() {
                let comp = &ssd.components[*c].name;
                return Err(format!(
                    "--parameter-set {file}: {comp} ({}) has no variable {v:?}",
                    fmus[*c].model_identifier()
                ));
            }
        }
        return Ok(dotted);
    }
    let fits: Vec<usize> = (0..fmus.len())
        .filter(|&i| {
            set.parameters
                .iter()
                .all(|p| fmus[i].variable(&p.name).is_some_and(|v| v.causality == "parameter"))
        })
        .collect();
    match fits.as_slice() {
        [c] => Ok(set.parameters.iter().map(|p| (*c, p.name.clone(), p.value)).collect()),
        _ => Err(format!(
            "--parameter-set {:?} ({file}) fits {} components; it must name parameters of exactly one \
             (or name them COMPONENT.VARIABLE)",
            set.name,
            fits.len()
        )),
    }
}

fn overrides(archive: &Archive, ssd: &Ssd, fmus: &[Unit], items: &[String]) -> Result<Vec<Override>, String> {
    let mut out = Vec::new();
    for item in items {
        let (file, set) = find_set(archive, item)?;
        let values = targets(&set, &file, ssd, fmus)?;
        out.push(Override { name: set.name.clone(), origin: format!("--parameter-set {file}"), values });
    }
    Ok(out)
}

/// Every component's start values from the bindings, `parameter_sets` and `sets`
/// (`--set COMPONENT.VAR=VALUE` as (component, variable, value text)).
pub fn plan(
    archive: &Archive,
    ssd: &Ssd,
    fmus: &[Unit],
    parameter_sets: &[String],
    sets: &[(String, String, String)],
) -> Result<Parameters, String> {
    let n = ssd.components.len();
    let mut p = Parameters { values: vec![Vec::new(); n], applied: vec![Vec::new(); n] };
    let given = overrides(archive, ssd, fmus, parameter_sets)?;
    let replaced: Vec<bool> =
        (0..n).map(|i| given.iter().any(|o| o.values.iter().any(|v| v.0 == i))).collect();
    let read = |source: &str, what: &str| -> Result<ParameterSet, String> {
        ParameterSet::read(&archive.file(source, what)?).map_err(|e| format!("{what}: {e}"))
    };
    for source in &ssd.system_bindings {
        let set = read(source, "system parameter binding")?;
        let mut touched = vec![false; n];
        for q in &set.parameters {
            let (comp, var) = q
                .name
                .split_once('.')
                .ok_or_else(|| format!("{source}: parameter {:?} is not COMPONENT.NAME", q.name))?;
            let i = ssd
                .components
                .iter()
                .position(|c| c.name == comp)
                .ok_or_else(|| format!("{source}: no component {comp:?} for {:?}", q.name))?;
            if !replaced[i] {
                merge(&mut p.values[i], var, Setting::Typed(q.value), source);
                touched[i] = true;
            }
        }
        (0..n).filter(|&i| touched[i]).for_each(|i| p.applied[i].push(set.name.clone()));
    }
    for (i, c) in ssd.components.iter().enumerate().filter(|(i, _)| !replaced[*i]) {
        for source in &c.bindings {
            let set = read(source, &format!("component {:?}: parameter binding", c.name))?;
            for q in &set.parameters {
                merge(&mut p.values[i], &q.name, Setting::Typed(q.value), source);
            }
            p.applied[i].push(set.name.clone());
        }
    }
    for o in &given {
        for (i, var, v) in &o.values {
            merge(&mut p.values[*i], var, Setting::Typed(*v), &o.origin);
            if p.applied[*i].last() != Some(&o.name) {
                p.applied[*i].push(o.name.clone());
            }
        }
    }
    command_line_sets(&mut p, ssd, fmus, sets)?;
    Ok(p)
}

/// `--set COMPONENT.VAR=VALUE`, merged last.
fn command_line_sets(
    p: &mut Parameters,
    ssd: &Ssd,
    fmus: &[Unit],
    sets: &[(String, String, String)],
) -> Result<(), String> {
    for (comp, var, text) in sets {
        let i = ssd.components.iter().position(|c| &c.name == comp).ok_or_else(|| {
            let names: Vec<&str> = ssd.components.iter().map(|c| c.name.as_str()).collect();
            format!("--set {comp}.{var}={text}: no component {comp:?} (components: {})", names.join(", "))
        })?;
        for (name, t) in expand(var, text) {
            if fmus[i].variable(&name).is_none() {
                return Err(format!(
                    "--set {comp}.{var}={text}: {} has no variable {name:?}",
                    fmus[i].model_identifier()
                ));
            }
            merge(&mut p.values[i], &name, Setting::Text(t), &format!("--set {comp}.{var}={text}"));
        }
    }
    Ok(())
}

/// Sets each start value with the set call of the variable's type (an FMI 3.0 array
/// element through `images`). A typed value (from a parameter set) must have the variable's
/// type; a text value is parsed as that type.
pub fn set_start_values(
    inst: &mut Slave<'_>,
    unit: &Unit,
    images: &mut ArrayImages,
    values: &[StartValue],
) -> Result<(), Error> {
    for StartValue { name, value, origin } in values {
        let var = unit
            .variable(name)
            .ok_or_else(|| bad(inst, format!("{origin}: {} has no variable {name:?}", inst.model())))?;
        let typed = match value {
            Setting::Typed(v) => typed_value(*v, var.t).map_err(|want| {
                bad(
                    inst,
                    format!(
                        "{origin}: {name} is {want} in {}, the parameter set gives {} {v}",
                        inst.model(),
                        v.type_name()
                    ),
                )
            })?,
            Setting::Text(text) => parse_value(text, var.t)
                .map_err(|want| bad(inst, format!("{origin}: {name} is {want}: {text:?}")))?,
        };
        images.set(inst, &var, typed)?;
    }
    Ok(())
}

/// A typed value if it has the variable's type; Err(the variable's type) otherwise.
fn typed_value(v: Value, t: VarType) -> Result<Value, String> {
    match (v, t) {
        (Value::Real(_), VarType::Real)
        | (Value::Integer(_), VarType::Integer)
        | (Value::Boolean(_), VarType::Boolean) => Ok(v),
        _ => Err(format!("{t:?}")),
    }
}

/// A command-line value parsed as the variable's type; Err(what it should have been).
fn parse_value(text: &str, t: VarType) -> Result<Value, String> {
    match t {
        VarType::Real => parse_real(text).map(Value::Real).ok_or_else(|| "Real, not a number".to_string()),
        VarType::Boolean => match text.trim().to_ascii_lowercase().as_str() {
            "true" | "1" => Ok(Value::Boolean(true)),
            "false" | "0" => Ok(Value::Boolean(false)),
            _ => Err("Boolean, not true/false".into()),
        },
        VarType::Integer => {
            text.trim().parse().map(Value::Integer).map_err(|_| "Integer, not an integer".to_string())
        }
        other => Err(format!("{other:?}, which cannot be set")),
    }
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

fn bad(inst: &Slave<'_>, detail: String) -> Error {
    Error {
        model: inst.model().to_string(),
        function: "set",
        status: Status::Error as RawStatus,
        detail,
        messages: vec![],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_merge_like_dict_update() {
        let mut v = Vec::new();
        let real = |x| Setting::Typed(Value::Real(x));
        for (name, x) in [("law", 0.0), ("Kp[1]", 100.0), ("Kp[2]", 100.0)] {
            merge(&mut v, name, real(x), "preset");
        }
        for (name, t) in expand("Kp", "[120, 110]").into_iter().chain(expand("epsilon", "0.02")) {
            merge(&mut v, &name, Setting::Text(t), "--set");
        }
        let got: Vec<(&str, &Setting)> = v.iter().map(|s| (s.name.as_str(), &s.value)).collect();
        let text = |s: &str| Setting::Text(s.into());
        assert_eq!(
            got,
            [
                ("law", &real(0.0)),
                ("Kp[1]", &text("120")),
                ("Kp[2]", &text("110")),
                ("epsilon", &text("0.02"))
            ]
        );
    }

    #[test]
    fn values_are_typed_by_the_variable() {
        assert_eq!(parse_value(" 1e-3 ", VarType::Real), Ok(Value::Real(1e-3)));
        assert_eq!(parse_value("true", VarType::Boolean), Ok(Value::Boolean(true)));
        assert_eq!(parse_value("7", VarType::Integer), Ok(Value::Integer(7)));
        assert!(parse_value("7.5", VarType::Integer).is_err());
        assert!(typed_value(Value::Integer(1), VarType::Real).is_err());
        assert_eq!(typed_value(Value::Real(2.0), VarType::Real), Ok(Value::Real(2.0)));
    }
}
