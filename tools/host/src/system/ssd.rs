//! `SystemStructure.ssd`: the components, their connectors, the connections, the parameter
//! bindings and the DefaultExperiment of an SSP 1.0 system.

use quick_xml::Reader;
use quick_xml::events::{BytesStart, Event};

use crate::ssp::attribute as attr;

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

/// The element names from the root down to the current element's parent.
struct Stack(Vec<String>);

impl Stack {
    /// The name `up` levels above the current element (1 = its parent).
    fn above(&self, up: usize) -> &str {
        self.0.len().checked_sub(up).map_or("", |i| self.0[i].as_str())
    }
}

impl Ssd {
    pub fn parse(xml: &str) -> Result<Ssd, String> {
        let mut reader = Reader::from_str(xml);
        let mut ssd = Ssd::default();
        let mut stack = Stack(Vec::new());
        let mut seen_root = false;
        loop {
            let event = reader
                .read_event()
                .map_err(|e| format!("SystemStructure.ssd at byte {}: {e}", reader.error_position()))?;
            let (e, empty) = match &event {
                Event::Start(e) => (e, false),
                Event::Empty(e) => (e, true),
                Event::End(_) => {
                    stack.0.pop();
                    continue;
                }
                Event::Eof => break,
                _ => continue,
            };
            let name = e.local_name();
            let local: String = AsRef::<str>::as_ref(&name).to_string();
            seen_root |= local == "SystemStructureDescription";
            ssd.element(&local, e, &stack)?;
            if !empty {
                stack.0.push(local);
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

    /// Takes in one element (`stack`: its ancestors).
    fn element(&mut self, local: &str, e: &BytesStart<'_>, stack: &Stack) -> Result<(), String> {
        match local {
            "SystemStructureDescription" => {
                let v = attr(e, "version")?.unwrap_or_default();
                if v != "1.0" {
                    return Err(format!("SystemStructureDescription version {v:?} is not SSP 1.0"));
                }
                self.name = attr(e, "name")?.unwrap_or_default();
            }
            "System" if stack.0.iter().any(|s| s == "System") => {
                return Err("nested ssd:System elements are not supported".into());
            }
            "Component" => self.component(e)?,
            "SignalDictionaryReference" => return Err("signal dictionaries are not supported".into()),
            // connectors of the system itself (parent of Connectors is System) are ignored
            "Connector" if stack.above(2) == "Component" => {
                let c = Connector {
                    name: need(e, "name", "Connector")?,
                    kind: attr(e, "kind")?.unwrap_or_default(),
                    type_name: String::new(),
                };
                if let Some(comp) = self.components.last_mut() {
                    comp.connectors.push(c);
                }
            }
            t @ ("Real" | "Integer" | "Boolean" | "String" | "Enumeration" | "Binary")
                if stack.above(1) == "Connector" && stack.above(3) == "Component" =>
            {
                if let Some(c) = self.components.last_mut().and_then(|c| c.connectors.last_mut()) {
                    c.type_name = t.to_string();
                }
            }
            "ParameterBinding" => self.binding(e, stack)?,
            "Connection" => self.connection(e)?,
            "DefaultExperiment" if stack.above(1) == "SystemStructureDescription" => {
                let num = |k: &str| -> Result<Option<f64>, String> {
                    attr(e, k)?
                        .map(|s| {
                            s.trim()
                                .parse::<f64>()
                                .map_err(|_| format!("DefaultExperiment {k}={s:?} is not a number"))
                        })
                        .transpose()
                };
                self.start = num("startTime")?;
                self.stop = num("stopTime")?;
            }
            _ => {}
        }
        Ok(())
    }

    fn component(&mut self, e: &BytesStart<'_>) -> Result<(), String> {
        let name = need(e, "name", "Component")?;
        let source = need(e, "source", "Component")?;
        if let Some(t) = attr(e, "type")? {
            if t != "application/x-fmu-sharedlibrary" {
                return Err(format!("component {name:?}: type {t:?} is not an FMU"));
            }
        }
        if self.components.iter().any(|c| c.name == name) {
            return Err(format!("two components named {name:?}"));
        }
        self.components.push(SsdComponent { name, source, ..Default::default() });
        Ok(())
    }

    fn binding(&mut self, e: &BytesStart<'_>, stack: &Stack) -> Result<(), String> {
        let source = attr(e, "source")?
            .ok_or("ssd:ParameterBinding without source (inline ParameterValues are not supported)")?;
        if attr(e, "prefix")?.is_some_and(|p| !p.is_empty()) {
            return Err(format!("ssd:ParameterBinding {source:?}: prefix is not supported"));
        }
        // stack: ..., Component|System, ParameterBindings
        match (stack.above(2), self.components.last_mut()) {
            ("Component", Some(c)) => c.bindings.push(source),
            _ => self.system_bindings.push(source),
        }
        Ok(())
    }

    fn connection(&mut self, e: &BytesStart<'_>) -> Result<(), String> {
        let get = |k: &str| need(e, k, "Connection");
        let start_element = attr(e, "startElement")?
            .ok_or("ssd:Connection from the system's own connectors is not supported")?;
        let end_element =
            attr(e, "endElement")?.ok_or("ssd:Connection to the system's own connectors is not supported")?;
        self.connections.push(Connection {
            start_element,
            start_connector: get("startConnector")?,
            end_element,
            end_connector: get("endConnector")?,
        });
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
    <ssd:ParameterBindings><ssd:ParameterBinding source="resources/s.ssv"/></ssd:ParameterBindings>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0" stopTime="2.5"/>
</ssd:SystemStructureDescription>"#;

    #[test]
    fn parses_an_ssd() {
        let s = Ssd::parse(SSD).unwrap();
        assert_eq!(s.components.len(), 2);
        assert_eq!(s.components[0].bindings, ["resources/p.ssv"]);
        assert_eq!(s.system_bindings, ["resources/s.ssv"]);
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
        assert!(Ssd::parse(&SSD[..SSD.len() / 2]).is_err());
    }
}
