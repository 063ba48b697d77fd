//! The shipped presets that restate defaults agree with the declarations: every value of
//! TwoLinkArm's `nominal.ssv` and of each FMU's `paper.ssv` is the variable's start value.

use robot_arm_fmu::fmi::model::{Model, Start};
use robot_arm_fmu::models::{FidcController, OftcController, TrajectoryGenerator, TwoLinkArm};

/// `(name, type, value)` of every `<ssv:Parameter>` of an .ssv file.
fn parameters(ssv: &str) -> Vec<(String, String, String)> {
    let mut out = Vec::new();
    for chunk in ssv.split("<ssv:Parameter name=\"").skip(1) {
        let (name, rest) = chunk.split_once('"').expect("a quoted name");
        let rest = rest.split_once("<ssv:").expect("a typed value").1;
        let (kind, rest) = rest.split_once(' ').expect("a type");
        let value = rest.split_once("value=\"").and_then(|(_, v)| v.split_once('"')).expect("a value").0;
        out.push((name.to_string(), kind.to_string(), value.to_string()));
    }
    out
}

/// The shipped preset `fmu/<preset>`'s values that differ from `M`'s start values.
fn preset_disagreements<M: Model>(preset: &str) -> Vec<String> {
    let path = format!("{}/fmu/{preset}", env!("CARGO_MANIFEST_DIR"));
    let ssv = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    disagreements::<M>(preset, &ssv)
}

/// The values of `ssv` that differ from `M`'s start values (or name no declared variable).
fn disagreements<M: Model>(preset: &str, ssv: &str) -> Vec<String> {
    let values = parameters(ssv);
    assert!(!values.is_empty(), "{preset}: no parameters read");
    let mut wrong = Vec::new();
    for (name, kind, text) in values {
        let start = M::VARIABLES.iter().find(|v| v.name == name).and_then(|v| v.start);
        let agrees = match (kind.as_str(), start) {
            ("Real", Some(Start::Real(x))) => text.parse::<f64>().is_ok_and(|v| v.to_bits() == x.to_bits()),
            ("Integer", Some(Start::Integer(i))) => text.parse::<i32>() == Ok(i),
            ("Boolean", Some(Start::Boolean(b))) => text.parse::<bool>() == Ok(b),
            _ => false,
        };
        if !agrees {
            wrong.push(format!("{preset}: {name} = {text} ({kind}), start value {start:?}"));
        }
    }
    wrong
}

#[test]
fn presets_restating_defaults_agree_with_the_declarations() {
    let mut wrong = preset_disagreements::<TwoLinkArm>("two_link_arm/presets/nominal.ssv");
    wrong.extend(preset_disagreements::<OftcController>("oftc_controller/presets/paper.ssv"));
    wrong.extend(preset_disagreements::<FidcController>("fidc_controller/presets/paper.ssv"));
    wrong.extend(preset_disagreements::<TrajectoryGenerator>("trajectory_generator/presets/paper.ssv"));
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}

#[test]
fn a_changed_value_is_a_disagreement() {
    let ssv = r#"<ssv:Parameter name="p[1]"><ssv:Real value="0.0289"/></ssv:Parameter>"#;
    assert_eq!(parameters(ssv), [("p[1]".into(), "Real".into(), "0.0289".into())]);
    assert!(disagreements::<TwoLinkArm>("p[1] as declared", ssv).is_empty());
    let changed = disagreements::<TwoLinkArm>("p[1] changed", &ssv.replace("0.0289", "0.029"));
    assert_eq!(changed.len(), 1, "{changed:?}");
    let unknown = disagreements::<TwoLinkArm>("unknown name", &ssv.replace("p[1]", "p[9]"));
    assert_eq!(unknown.len(), 1, "{unknown:?}");
}
