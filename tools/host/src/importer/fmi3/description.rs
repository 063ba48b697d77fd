//! What an FMI 3.0 importer reads from `modelDescription.xml`: the interfaces and their
//! modelIdentifier, the instantiationToken, the DefaultExperiment, every variable (value
//! reference, type, causality, variability, start values, `<Dimension start>`, `clocks`,
//! a clock's interval) and the ModelStructure's outputs with their dependencies (by value
//! reference).

use std::collections::HashMap;

use quick_xml::Reader;
use quick_xml::escape::unescape;
use quick_xml::events::{BytesStart, Event};

/// The FMI 3.0 type of a variable (its element name in ModelVariables).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Type3 {
    Float32,
    Float64,
    Int8,
    UInt8,
    Int16,
    UInt16,
    Int32,
    UInt32,
    Int64,
    UInt64,
    Boolean,
    String,
    Binary,
    Clock,
    Enumeration,
}

impl Type3 {
    const ALL: [Type3; 15] = [
        Type3::Float32,
        Type3::Float64,
        Type3::Int8,
        Type3::UInt8,
        Type3::Int16,
        Type3::UInt16,
        Type3::Int32,
        Type3::UInt32,
        Type3::Int64,
        Type3::UInt64,
        Type3::Boolean,
        Type3::String,
        Type3::Binary,
        Type3::Clock,
        Type3::Enumeration,
    ];

    /// The element name: "Float64", "Int32", …
    pub fn name(self) -> &'static str {
        match self {
            Type3::Float32 => "Float32",
            Type3::Float64 => "Float64",
            Type3::Int8 => "Int8",
            Type3::UInt8 => "UInt8",
            Type3::Int16 => "Int16",
            Type3::UInt16 => "UInt16",
            Type3::Int32 => "Int32",
            Type3::UInt32 => "UInt32",
            Type3::Int64 => "Int64",
            Type3::UInt64 => "UInt64",
            Type3::Boolean => "Boolean",
            Type3::String => "String",
            Type3::Binary => "Binary",
            Type3::Clock => "Clock",
            Type3::Enumeration => "Enumeration",
        }
    }

    fn from_element(name: &str) -> Option<Type3> {
        Type3::ALL.into_iter().find(|t| t.name() == name)
    }
}

/// One variable of ModelVariables: a scalar or an array (`<Dimension start="n"/>`).
#[derive(Clone, Debug, PartialEq)]
pub struct Variable3 {
    pub name: String,
    pub value_reference: u32,
    pub var_type: Type3,
    /// causality attribute ("local" when absent).
    pub causality: String,
    /// variability attribute (when absent: "continuous" for Float32/Float64, else "discrete").
    pub variability: String,
    /// The start attribute split at whitespace (one entry per element; empty: no start).
    pub start: Vec<String>,
    /// The extent of each dimension (empty for a scalar).
    pub dimensions: Vec<usize>,
    /// The value references of the clocks the variable belongs to.
    pub clocks: Vec<u32>,
    /// A Clock's intervalVariability and intervalDecimal, when given.
    pub interval_variability: Option<String>,
    pub interval_decimal: Option<f64>,
}

impl Variable3 {
    /// The number of values a get or set of the variable moves (1 for a scalar).
    pub fn len(&self) -> usize {
        self.dimensions.iter().product()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn is_array(&self) -> bool {
        !self.dimensions.is_empty()
    }
}

/// One of `<CoSimulation>`, `<ModelExchange>`, `<ScheduledExecution>`.
#[derive(Clone, Debug, PartialEq)]
pub struct Interface3 {
    pub model_identifier: String,
    pub can_handle_variable_step: bool,
}

/// A ModelStructure `<Output>`: its value reference and the value references it depends on
/// (`None` when the attribute is absent: on every input).
#[derive(Clone, Debug, PartialEq)]
pub struct OutputDependency {
    pub value_reference: u32,
    pub dependencies: Option<Vec<u32>>,
}

/// What the importer needs from an FMI 3.0 `modelDescription.xml`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ModelDescription3 {
    pub fmi_version: String,
    pub model_name: String,
    pub instantiation_token: String,
    pub co_simulation: Option<Interface3>,
    pub model_exchange: Option<Interface3>,
    pub scheduled_execution: Option<Interface3>,
    pub default_start: Option<f64>,
    pub default_stop: Option<f64>,
    pub default_step: Option<f64>,
    pub variables: Vec<Variable3>,
    pub outputs: Vec<OutputDependency>,
}

/// A variable or one element of an array variable, as a name like `x[2]` selects it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Element<'a> {
    pub variable: &'a Variable3,
    /// 0-based index of the element in the array; `None` for the whole variable.
    pub index: Option<usize>,
}

fn attributes(e: &BytesStart<'_>) -> Result<HashMap<String, String>, String> {
    let mut attrs = HashMap::new();
    for a in e.attributes() {
        let a = a.map_err(|e| format!("modelDescription.xml: {e}"))?;
        let key: &str = a.key.as_ref();
        let value = unescape(&a.value).map_err(|e| format!("modelDescription.xml: {e}"))?.into_owned();
        attrs.insert(key.to_string(), value);
    }
    Ok(attrs)
}

fn number<T: std::str::FromStr>(attrs: &HashMap<String, String>, key: &str) -> Result<Option<T>, String>
where
    T::Err: std::fmt::Display,
{
    attrs.get(key).map(|s| s.trim().parse::<T>().map_err(|e| format!("{key}=\"{s}\": {e}"))).transpose()
}

fn numbers(text: Option<&String>, what: &str) -> Result<Option<Vec<u32>>, String> {
    text.map(|d| d.split_whitespace().map(|x| x.parse::<u32>().map_err(|e| format!("{what}: {e}"))).collect())
        .transpose()
}

/// A variable element's attributes (its dimensions come with its children).
fn variable(var_type: Type3, attrs: &HashMap<String, String>) -> Result<Variable3, String> {
    let name = attrs.get("name").cloned().ok_or_else(|| format!("a {} without name", var_type.name()))?;
    let value_reference =
        number(attrs, "valueReference")?.ok_or_else(|| format!("{name}: no valueReference"))?;
    let continuous = matches!(var_type, Type3::Float32 | Type3::Float64);
    Ok(Variable3 {
        value_reference,
        var_type,
        causality: attrs.get("causality").cloned().unwrap_or_else(|| "local".into()),
        variability: attrs
            .get("variability")
            .cloned()
            .unwrap_or_else(|| if continuous { "continuous" } else { "discrete" }.into()),
        start: attrs
            .get("start")
            .map(|s| s.split_whitespace().map(String::from).collect())
            .unwrap_or_default(),
        dimensions: Vec::new(),
        clocks: numbers(attrs.get("clocks"), &format!("{name}: clocks"))?.unwrap_or_default(),
        interval_variability: attrs.get("intervalVariability").cloned(),
        interval_decimal: number(attrs, "intervalDecimal")?,
        name,
    })
}

fn interface(attrs: &HashMap<String, String>, element: &str) -> Result<Interface3, String> {
    Ok(Interface3 {
        model_identifier: attrs
            .get("modelIdentifier")
            .cloned()
            .ok_or_else(|| format!("{element} has no modelIdentifier"))?,
        can_handle_variable_step: attrs.get("canHandleVariableCommunicationStepSize").map(String::as_str)
            == Some("true"),
    })
}

/// Where the reader is: inside ModelVariables (and which variable is open), inside
/// ModelStructure.
#[derive(Default)]
struct Cursor {
    in_variables: bool,
    in_structure: bool,
    open: Option<Variable3>,
}

impl ModelDescription3 {
    /// Parses the text of an FMI 3.0 modelDescription.xml.
    pub fn parse(xml: &str) -> Result<ModelDescription3, String> {
        let mut reader = Reader::from_str(xml);
        let mut md = ModelDescription3::default();
        let mut cursor = Cursor::default();
        loop {
            let event = reader.read_event().map_err(|e| format!("modelDescription.xml: {e}"))?;
            let (element, is_empty) = match &event {
                Event::Start(e) => (e, false),
                Event::Empty(e) => (e, true),
                Event::End(e) => {
                    let name = e.name();
                    md.end(name.as_ref(), &mut cursor)?;
                    continue;
                }
                Event::Eof => break,
                _ => continue,
            };
            let attrs = attributes(element)?;
            let name = element.name();
            let tag: &str = name.as_ref();
            md.start(tag, &attrs, &mut cursor)?;
            if is_empty {
                md.end(tag, &mut cursor)?;
            }
        }
        md.check()?;
        Ok(md)
    }

    fn start(
        &mut self,
        tag: &str,
        attrs: &HashMap<String, String>,
        cursor: &mut Cursor,
    ) -> Result<(), String> {
        let get = |k: &str| attrs.get(k).cloned().unwrap_or_default();
        match tag {
            "fmiModelDescription" => {
                self.fmi_version = get("fmiVersion");
                self.model_name = get("modelName");
                self.instantiation_token = attrs
                    .get("instantiationToken")
                    .cloned()
                    .ok_or("fmiModelDescription has no instantiationToken")?;
            }
            "CoSimulation" => self.co_simulation = Some(interface(attrs, tag)?),
            "ModelExchange" => self.model_exchange = Some(interface(attrs, tag)?),
            "ScheduledExecution" => self.scheduled_execution = Some(interface(attrs, tag)?),
            "DefaultExperiment" => {
                self.default_start = number(attrs, "startTime")?;
                self.default_stop = number(attrs, "stopTime")?;
                self.default_step = number(attrs, "stepSize")?;
            }
            "ModelVariables" => cursor.in_variables = true,
            "ModelStructure" => cursor.in_structure = true,
            "Dimension" if cursor.in_variables => {
                let v = cursor.open.as_mut().ok_or("a Dimension outside a variable")?;
                if attrs.contains_key("valueReference") {
                    return Err(format!(
                        "{}: dimensions set by a structural parameter are not supported",
                        v.name
                    ));
                }
                let n = number(attrs, "start")?
                    .ok_or_else(|| format!("{}: a Dimension without start", v.name))?;
                v.dimensions.push(n);
            }
            "Output" if cursor.in_structure => self.outputs.push(OutputDependency {
                value_reference: number(attrs, "valueReference")?
                    .ok_or("an Output without valueReference")?,
                dependencies: numbers(attrs.get("dependencies"), "Output dependencies")?,
            }),
            t if cursor.in_variables && cursor.open.is_none() => {
                if let Some(var_type) = Type3::from_element(t) {
                    cursor.open = Some(variable(var_type, attrs)?);
                }
            }
            _ => {}
        }
        Ok(())
    }

    fn end(&mut self, tag: &str, cursor: &mut Cursor) -> Result<(), String> {
        match tag {
            "ModelVariables" => cursor.in_variables = false,
            "ModelStructure" => cursor.in_structure = false,
            t => {
                let closes_open = cursor.open.as_ref().is_some_and(|v| v.var_type.name() == t);
                if closes_open {
                    let v = cursor.open.take().ok_or("unbalanced variable element")?;
                    self.variables.push(v);
                }
            }
        }
        Ok(())
    }

    /// FMI 3.0, an interface, unique value references, start values that fit the dimensions.
    fn check(&self) -> Result<(), String> {
        if !self.fmi_version.starts_with("3.") {
            return Err(format!("fmiVersion \"{}\" is not FMI 3.0", self.fmi_version));
        }
        if self.co_simulation.is_none() && self.model_exchange.is_none() && self.scheduled_execution.is_none()
        {
            return Err("no CoSimulation, ModelExchange or ScheduledExecution element".into());
        }
        let mut seen = std::collections::HashSet::new();
        for v in &self.variables {
            if !seen.insert(v.value_reference) {
                return Err(format!("{}: value reference {} is used twice", v.name, v.value_reference));
            }
            let fits = v.start.is_empty() || v.start.len() == v.len() || v.var_type == Type3::String;
            if !fits {
                return Err(format!("{}: {} start values for {} elements", v.name, v.start.len(), v.len()));
            }
        }
        Ok(())
    }

    /// The modelIdentifier of the binary: Co-Simulation's, else Scheduled Execution's,
    /// else Model Exchange's (one binary serves them all here).
    pub fn model_identifier(&self) -> &str {
        [&self.co_simulation, &self.scheduled_execution, &self.model_exchange]
            .into_iter()
            .flatten()
            .map(|i| i.model_identifier.as_str())
            .next()
            .unwrap_or("")
    }

    pub fn variable(&self, name: &str) -> Option<&Variable3> {
        self.variables.iter().find(|v| v.name == name)
    }

    pub fn by_value_reference(&self, vr: u32) -> Option<&Variable3> {
        self.variables.iter().find(|v| v.value_reference == vr)
    }

    /// `x` (the variable x) or `x[i]` (element i, 1-based, of the one-dimensional array x).
    pub fn element(&self, name: &str) -> Option<Element<'_>> {
        if let Some(variable) = self.variable(name) {
            return Some(Element { variable, index: None });
        }
        let (base, index) = robot_arm_fmu::fmi::fmi3::variables::split_index(name)?;
        let variable = self.variable(&base)?;
        let in_range = variable.dimensions.len() == 1 && (1..=variable.len()).contains(&index);
        in_range.then_some(Element { variable, index: Some(index - 1) })
    }

    /// The names of a variable's elements as an SSP or an FMI 2.0 declaration writes them:
    /// `x[1]` … `x[n]` for an array, the name for a scalar.
    pub fn element_names(v: &Variable3) -> Vec<String> {
        if v.is_array() {
            (1..=v.len()).map(|i| format!("{}[{i}]", v.name)).collect()
        } else {
            vec![v.name.clone()]
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const XML: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="C &amp; D" instantiationToken="{tok}">
  <CoSimulation modelIdentifier="Ctl" canHandleVariableCommunicationStepSize="true"/>
  <ScheduledExecution modelIdentifier="Ctl"/>
  <DefaultExperiment startTime="0" stopTime="10" stepSize="5e-05"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float64 name="q" valueReference="1" causality="input" start="0.5 -1" clocks="4">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="tau" valueReference="2" causality="output" clocks="4"><Dimension start="2"/></Float64>
    <Int32 name="law" valueReference="3" causality="parameter" variability="fixed" start="1"/>
    <Clock name="sample" valueReference="4" causality="input" variability="discrete" intervalVariability="constant" intervalDecimal="0.001"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="2" dependencies="1"/>
    <InitialUnknown valueReference="2"/>
  </ModelStructure>
</fmiModelDescription>"#;

    #[test]
    fn parses_arrays_clocks_and_interfaces() {
        let md = ModelDescription3::parse(XML).unwrap();
        assert_eq!(md.model_name, "C & D");
        assert_eq!(md.instantiation_token, "{tok}");
        assert_eq!(md.model_identifier(), "Ctl");
        assert!(md.co_simulation.as_ref().unwrap().can_handle_variable_step);
        assert!(md.scheduled_execution.is_some() && md.model_exchange.is_none());
        assert_eq!(md.default_step, Some(5e-5));
        assert_eq!(md.variables.len(), 5);
        let q = md.variable("q").unwrap();
        assert_eq!((q.value_reference, q.var_type, q.len()), (1, Type3::Float64, 2));
        assert_eq!((q.start.clone(), q.clocks.clone()), (vec!["0.5".to_string(), "-1".into()], vec![4]));
        assert_eq!(md.variable("law").unwrap().variability, "fixed");
        let clock = md.variable("sample").unwrap();
        assert_eq!((clock.var_type, clock.interval_decimal), (Type3::Clock, Some(1e-3)));
        assert_eq!(clock.interval_variability.as_deref(), Some("constant"));
        assert_eq!(md.outputs, vec![OutputDependency { value_reference: 2, dependencies: Some(vec![1]) }]);
    }

    #[test]
    fn element_names_select_array_elements() {
        let md = ModelDescription3::parse(XML).unwrap();
        let e = md.element("tau[2]").unwrap();
        assert_eq!((e.variable.name.as_str(), e.index), ("tau", Some(1)));
        assert_eq!(md.element("tau").unwrap().index, None);
        assert!(md.element("tau[3]").is_none() && md.element("tau[0]").is_none());
        assert!(md.element("law[1]").is_none());
        assert_eq!(ModelDescription3::element_names(md.variable("q").unwrap()), ["q[1]", "q[2]"]);
    }

    #[test]
    fn refuses_what_it_cannot_read() {
        let not3 = XML.replace(r#"fmiVersion="3.0""#, r#"fmiVersion="2.0""#);
        assert!(ModelDescription3::parse(&not3).unwrap_err().contains("not FMI 3.0"));
        let short = XML.replace(r#"start="0.5 -1""#, r#"start="0.5""#);
        assert!(ModelDescription3::parse(&short).unwrap_err().contains("1 start values for 2 elements"));
        let twice = XML.replace(r#"valueReference="3""#, r#"valueReference="2""#);
        assert!(ModelDescription3::parse(&twice).unwrap_err().contains("used twice"));
        let structural = XML.replace(r#"<Dimension start="2"/>"#, r#"<Dimension valueReference="3"/>"#);
        assert!(ModelDescription3::parse(&structural).unwrap_err().contains("structural parameter"));
    }
}
