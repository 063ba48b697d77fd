//! SSP 1.0 parameter sets (`.ssv`, SystemStructureParameterValues), read with quick-xml.
//!
//! The presets of each FMU are committed as parameter sets under `fmu/<crate>/presets/`
//! (the one source for the Python side, the native runner and the `.fmu` archives, which
//! ship them as `resources/presets/*.ssv`). A set's `ssv:ParameterSet/@name` is its key
//! (`oftc`, `oftc_friction`, `fidc`, `nominal`, `disturbance x5`, ...); the model it
//! parameterizes is given by the crate folder (`fmu/oftc_controller` → `OftcController`).
//! Parameters keep their file order; the types are Real, Integer and Boolean.
//!
//! An SSP system (`.ssd`: components, connections, parameter bindings) is the natural
//! extension: its components would bind these same [`ParameterSet`]s.

#![forbid(unsafe_code)]

use std::fmt;
use std::path::{Path, PathBuf};

use quick_xml::Reader;
use quick_xml::escape::unescape;
use quick_xml::events::{BytesStart, Event};

/// The source folder of the FMU crates (`<repo>/fmu`), where `*/presets/*.ssv` live.
pub const DEFAULT_PRESET_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../fmu");

/// A typed parameter value (`ssv:Real`, `ssv:Integer`, `ssv:Boolean`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Value {
    Real(f64),
    Integer(i32),
    Boolean(bool),
}

impl Value {
    pub fn type_name(&self) -> &'static str {
        match self {
            Value::Real(_) => "Real",
            Value::Integer(_) => "Integer",
            Value::Boolean(_) => "Boolean",
        }
    }
}

impl fmt::Display for Value {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Value::Real(x) => write!(f, "{x:?}"),
            Value::Integer(i) => write!(f, "{i}"),
            Value::Boolean(b) => write!(f, "{b}"),
        }
    }
}

/// One `ssv:Parameter`.
#[derive(Clone, Debug, PartialEq)]
pub struct Parameter {
    pub name: String,
    pub value: Value,
}

/// One `ssv:ParameterSet`: its name, description and parameters in file order.
#[derive(Clone, Debug, PartialEq)]
pub struct ParameterSet {
    pub name: String,
    pub description: String,
    pub parameters: Vec<Parameter>,
}

/// The unescaped value of attribute `key` (by local name, namespace prefix ignored).
pub(crate) fn attribute(e: &BytesStart<'_>, key: &str) -> Result<Option<String>, String> {
    for a in e.attributes() {
        let a = a.map_err(|e| e.to_string())?;
        let local = a.key.local_name();
        let k: &str = local.as_ref();
        if k == key {
            return Ok(Some(unescape(&a.value).map_err(|e| e.to_string())?.into_owned()));
        }
    }
    Ok(None)
}

fn parse_value(type_name: &str, text: &str) -> Result<Value, String> {
    let t = text.trim();
    match type_name {
        // xs:double: also INF, -INF, NaN
        "Real" => {
            t.parse::<f64>().map(Value::Real).map_err(|_| format!("Real value {text:?} is not a number"))
        }
        "Integer" => t
            .parse::<i32>()
            .map(Value::Integer)
            .map_err(|_| format!("Integer value {text:?} is not a 32-bit integer")),
        "Boolean" => match t {
            "true" | "1" => Ok(Value::Boolean(true)),
            "false" | "0" => Ok(Value::Boolean(false)),
            _ => Err(format!("Boolean value {text:?} is not true/false")),
        },
        other => Err(format!("parameter type ssv:{other} is not supported (Real, Integer, Boolean)")),
    }
}

impl ParameterSet {
    /// Parses the text of an `.ssv` file.
    pub fn parse(xml: &str) -> Result<ParameterSet, String> {
        let mut reader = Reader::from_str(xml);
        let mut set: Option<ParameterSet> = None;
        // the ssv:Parameter being read: its name and, once seen, its value
        let mut current: Option<(String, Option<Value>)> = None;
        loop {
            let event =
                reader.read_event().map_err(|e| format!("at byte {}: {e}", reader.error_position()))?;
            let (e, empty) = match &event {
                Event::Start(e) => (e, false),
                Event::Empty(e) => (e, true),
                Event::End(e) => {
                    let local = e.local_name();
                    let local: &str = local.as_ref();
                    if local == "Parameter" {
                        let (name, value) = current.take().ok_or("unbalanced ssv:Parameter")?;
                        let value =
                            value.ok_or_else(|| format!("parameter {name:?} has no value element"))?;
                        set.as_mut()
                            .ok_or("ssv:Parameter outside ssv:ParameterSet")?
                            .parameters
                            .push(Parameter { name, value });
                    }
                    continue;
                }
                Event::Eof => break,
                _ => continue,
            };
            let local = e.local_name();
            let local: &str = local.as_ref();
            let local = local.to_string();
            match local.as_str() {
                "ParameterSet" => {
                    if set.is_some() {
                        return Err("more than one ssv:ParameterSet".into());
                    }
                    let version = attribute(e, "version")?.unwrap_or_default();
                    if version != "1.0" {
                        return Err(format!("ssv:ParameterSet version {version:?} is not SSP 1.0"));
                    }
                    let name = attribute(e, "name")?.ok_or("ssv:ParameterSet has no name")?;
                    let description = attribute(e, "description")?.unwrap_or_default();
                    set = Some(ParameterSet { name, description, parameters: Vec::new() });
                }
                "Parameter" => {
                    let name = attribute(e, "name")?.ok_or("ssv:Parameter without a name")?;
                    if empty {
                        return Err(format!("parameter {name:?} has no value element"));
                    }
                    current = Some((name, None));
                }
                "Real" | "Integer" | "Boolean" | "String" | "Enumeration" | "Binary" => {
                    if let Some((name, value)) = current.as_mut() {
                        if value.is_some() {
                            return Err(format!("parameter {name:?} has two value elements"));
                        }
                        let text = attribute(e, "value")?
                            .ok_or_else(|| format!("parameter {name:?}: ssv:{local} without value"))?;
                        *value =
                            Some(parse_value(&local, &text).map_err(|m| format!("parameter {name:?}: {m}"))?);
                    }
                }
                _ => {}
            }
        }
        set.ok_or_else(|| "no ssv:ParameterSet element".into())
    }

    /// Reads and parses an `.ssv` file; errors name the file.
    pub fn read(path: &Path) -> Result<ParameterSet, String> {
        let xml = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        ParameterSet::parse(&xml).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// The description up to its first ": " (the short label the metrics carry).
    pub fn label(&self) -> &str {
        self.description.split(": ").next().unwrap_or(&self.description)
    }
}

/// `two_link_arm` → `TwoLinkArm`: the modelIdentifier of an FMU crate folder.
pub fn model_of_crate(folder: &str) -> String {
    folder
        .split('_')
        .map(|w| {
            let mut c = w.chars();
            c.next().map(|f| f.to_ascii_uppercase().to_string() + c.as_str()).unwrap_or_default()
        })
        .collect()
}

/// The `.ssv` files of one folder, sorted by file name.
pub fn ssv_files(dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)?
        .map(|e| e.map(|e| e.path()))
        .collect::<Result<Vec<_>, _>>()?
        .into_iter()
        .filter(|p| p.extension().is_some_and(|x| x == "ssv") && p.is_file())
        .collect();
    files.sort();
    Ok(files)
}

/// A parameter set for one model, found under `fmu/<crate>/presets/`.
#[derive(Clone, Debug)]
pub struct Preset {
    /// The modelIdentifier of the FMU it parameterizes.
    pub model: String,
    pub path: PathBuf,
    pub set: ParameterSet,
}

impl Preset {
    /// The key: `ssv:ParameterSet/@name`.
    pub fn key(&self) -> &str {
        &self.set.name
    }
}

/// Every preset under a source folder of FMU crates.
#[derive(Clone, Debug, Default)]
pub struct Presets {
    pub presets: Vec<Preset>,
}

impl Presets {
    /// Reads `<dir>/*/presets/*.ssv`; the keys must be unique.
    pub fn load(dir: &Path) -> Result<Presets, String> {
        // absolute and without `..`, for the paths errors show
        let dir = &dir.canonicalize().map_err(|e| format!("presets folder {}: {e}", dir.display()))?;
        let io = |e: std::io::Error| format!("{}: {e}", dir.display());
        let mut crates: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(io)?
            .map(|e| e.map(|e| e.path()))
            .collect::<Result<_, _>>()
            .map_err(io)?;
        crates.sort();
        let mut presets = Presets::default();
        for c in crates {
            let folder = c.join("presets");
            if !folder.is_dir() {
                continue;
            }
            let model = model_of_crate(&c.file_name().unwrap_or_default().to_string_lossy());
            for path in ssv_files(&folder).map_err(|e| format!("{}: {e}", folder.display()))? {
                let set = ParameterSet::read(&path)?;
                if let Some(other) = presets.get(&set.name) {
                    return Err(format!(
                        "preset {:?} is defined twice: {} and {}",
                        set.name,
                        other.path.display(),
                        path.display()
                    ));
                }
                presets.presets.push(Preset { model: model.clone(), path, set });
            }
        }
        if presets.presets.is_empty() {
            return Err(format!("{}: no presets (*/presets/*.ssv)", dir.display()));
        }
        Ok(presets)
    }

    pub fn get(&self, key: &str) -> Option<&Preset> {
        self.presets.iter().find(|p| p.key() == key)
    }

    /// The preset `key` of one of `models` (`what` names the role in errors).
    pub fn find(&self, key: &str, models: &[&str], what: &str) -> Result<&Preset, String> {
        let keys = || {
            self.presets
                .iter()
                .filter(|p| models.contains(&p.model.as_str()))
                .map(|p| format!("{:?}", p.key()))
                .collect::<Vec<_>>()
                .join(", ")
        };
        match self.get(key) {
            Some(p) if models.contains(&p.model.as_str()) => Ok(p),
            Some(p) => {
                Err(format!("preset {key:?} is for {}, not a {what} ({what} presets: {})", p.model, keys()))
            }
            None => Err(format!("unknown {what} preset {key:?} ({what} presets: {})", keys())),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const XML: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" name="a &amp; b" description="Short: long">
  <ssv:Parameters>
    <ssv:Parameter name="law"><ssv:Integer value="1"/></ssv:Parameter>
    <ssv:Parameter name="Kp[1]"><ssv:Real value="-2.5e-3"/></ssv:Parameter>
    <ssv:Parameter name="flag"><ssv:Boolean value="true"/></ssv:Parameter>
  </ssv:Parameters>
</ssv:ParameterSet>"#;

    #[test]
    fn parses_in_file_order() {
        let s = ParameterSet::parse(XML).unwrap();
        assert_eq!(s.name, "a & b");
        assert_eq!(s.label(), "Short");
        let got: Vec<(&str, Value)> = s.parameters.iter().map(|p| (p.name.as_str(), p.value)).collect();
        assert_eq!(
            got,
            [("law", Value::Integer(1)), ("Kp[1]", Value::Real(-2.5e-3)), ("flag", Value::Boolean(true))]
        );
    }

    #[test]
    fn rejects_what_it_cannot_apply() {
        let bad = |from: &str, to: &str| ParameterSet::parse(&XML.replace(from, to)).unwrap_err();
        assert!(bad(r#"<ssv:Integer value="1"/>"#, r#"<ssv:String value="x"/>"#).contains("not supported"));
        assert!(bad(r#"value="1""#, r#"value="1.5""#).contains("not a 32-bit integer"));
        assert!(bad(r#"value="true""#, r#"value="yes""#).contains("not true/false"));
        assert!(bad(r#"version="1.0""#, r#"version="2.0""#).contains("SSP 1.0"));
        assert!(bad(r#"<ssv:Real value="-2.5e-3"/>"#, "").contains("no value element"));
    }

    #[test]
    fn crate_folder_names_the_model() {
        assert_eq!(model_of_crate("two_link_arm"), "TwoLinkArm");
        assert_eq!(model_of_crate("oftc_controller"), "OftcController");
    }

    #[test]
    fn the_committed_presets() {
        let p = Presets::load(Path::new(DEFAULT_PRESET_DIR)).unwrap();
        for (key, model) in [
            ("oftc", "OftcController"),
            ("oftc_friction", "OftcController"),
            ("oftc_tuned", "OftcController"),
            ("oftc_eso", "OftcController"),
            ("oftc_beyond", "OftcController"),
            ("fidc", "FidcController"),
            ("nominal", "TwoLinkArm"),
            ("disturbance x5", "TwoLinkArm"),
        ] {
            assert_eq!(p.get(key).map(|p| p.model.as_str()), Some(model), "{key}");
        }
        assert!(
            p.find("nominal", &["OftcController"], "controller").unwrap_err().contains("is for TwoLinkArm")
        );
        assert!(p.find("nope", &["TwoLinkArm"], "plant").unwrap_err().contains("\"disturbance x5\""));
    }
}
