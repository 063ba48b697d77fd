//! Log messages are written in FMI terms: a full lifecycle of each FMU with logging on,
//! error paths included, and no Rust formatting in any message.

use std::sync::{Arc, Mutex};

use robot_arm_fmu::fmi::instance::Instance;
use robot_arm_fmu::fmi::model::{Access, Causality, Model, Variability, value_reference};
use robot_arm_fmu::fmi::status::{Status, StatusKind};
use robot_arm_fmu::models::{FidcController, OftcController, TwoLinkArm};

type Logged = Arc<Mutex<Vec<(Status, String, String)>>>;

/// Rust formatting that an FMI user should never read.
const ARTEFACTS: &[&str] = &[
    "Some(",
    "None",
    "{",
    "}",
    "[",
    "]",
    " :: ",
    "::",
    "Ok(",
    "Err(",
    "StepComplete",
    "InitializationMode",
    "Experiment",
    "Snapshot",
];

/// The message without its quoted parts (variable names such as "tau[1]", category names)
/// and without the FMI function names (fmi2EnterInitializationMode).
fn unquoted(message: &str) -> String {
    let text = message.split('"').step_by(2).collect::<Vec<_>>().join("\"\"");
    text.split(' ').filter(|w| !w.starts_with("fmi2")).collect::<Vec<_>>().join(" ")
}

fn lifecycle<M: Model>(extra: impl FnOnce(&mut Instance<M>)) -> Vec<(Status, String, String)> {
    let logged: Logged = Arc::default();
    let sink = logged.clone();
    let mut inst = Instance::<M>::new(
        Box::new(move |s: Status, c: &str, m: &str| sink.lock().unwrap().push((s, c.into(), m.into()))),
        true,
    );
    let reals: Vec<(u32, &'static robot_arm_fmu::fmi::Variable<M>)> = M::VARIABLES
        .iter()
        .enumerate()
        .filter(|(_, v)| v.is_real())
        .map(|(i, v)| (value_reference(M::VARIABLES, i), v))
        .collect();
    let input = reals.iter().find(|(_, v)| v.causality == Causality::Input).expect("an input").0;
    let fixed = reals
        .iter()
        .find(|(_, v)| v.causality == Causality::Parameter && v.variability == Variability::Fixed)
        .map(|&(vr, v)| {
            (
                vr,
                match v.access {
                    Access::Real { get, .. } => get(&robot_arm_fmu::fmi::model::with_start_values::<M>()),
                    _ => unreachable!(),
                },
            )
        })
        .expect("a fixed parameter");
    let all: Vec<u32> = reals.iter().map(|(vr, _)| *vr).collect();
    let mut values = vec![0.0; all.len()];

    // Each rejected call is undone by restoring the snapshot taken before it.
    macro_rules! rejected {
        ($call:expr) => {{
            let s = inst.snapshot();
            assert_eq!($call, Status::Error, stringify!($call));
            inst.restore(&s);
        }};
    }
    assert_eq!(inst.set_debug_logging(true, &[]), Status::Ok);
    rejected!(inst.set_debug_logging(true, &["logBogus"]));
    rejected!(inst.do_step(0.0, 1e-3));
    rejected!(inst.get_real(&all, &mut values));
    rejected!(inst.status(Some(StatusKind::DoStepStatus)));
    assert_eq!(inst.setup_experiment(0.0, None), Status::Ok);
    assert_eq!(inst.reset(), Status::Ok);
    rejected!(inst.setup_experiment(1.0, Some(0.5)));
    rejected!(inst.setup_experiment(f64::INFINITY, None));
    assert_eq!(inst.setup_experiment(0.0, Some(2.0)), Status::Ok);
    assert_eq!(inst.set_real(&[input], &[0.0]), Status::Ok);
    rejected!(inst.set_real(&[input], &[1e9]));
    rejected!(inst.set_real(&[input], &[f64::NAN]));
    rejected!(inst.set_real(&[9999], &[0.0]));
    rejected!(inst.set_integer(&[9999], &[0]));
    rejected!(inst.set_boolean(&[9999], &[0]));
    rejected!(inst.set_string(&[0]));
    extra(&mut inst);
    assert_eq!(inst.enter_initialization_mode(), Status::Ok);
    assert_eq!(inst.get_real(&all, &mut values), Status::Ok);
    rejected!(inst.terminate());
    rejected!(inst.do_step(0.0, 1e-3));
    assert_eq!(inst.exit_initialization_mode(), Status::Ok);
    let mut t = 0.0;
    for _ in 0..3 {
        assert_eq!(inst.do_step(t, 1e-3), Status::Ok);
        t += 1e-3;
    }
    rejected!(inst.do_step(0.5, 1e-3));
    rejected!(inst.do_step(t, 5.0));
    rejected!(inst.do_step(t, -1e-3));
    rejected!(inst.do_step(f64::NAN, 1e-3));
    rejected!(inst.set_real(&[fixed.0], &[fixed.1]));
    rejected!(inst.get_directional_derivative());
    rejected!(inst.set_real_input_derivatives());
    rejected!(inst.get_real_output_derivatives());
    rejected!(inst.cancel_step());
    rejected!(inst.enter_initialization_mode());
    assert_eq!(inst.real_status(Some(StatusKind::LastSuccessfulTime), &mut 0.0), Status::Ok);
    assert_eq!(inst.status(Some(StatusKind::DoStepStatus)), Status::Discard);
    rejected!(inst.deserialize(b"junk").err().unwrap());
    let mut bad = robot_arm_fmu::fmi::fmu_state::serialize(&inst.snapshot());
    bad[30] ^= 1;
    rejected!(inst.deserialize(&bad).err().unwrap());
    assert_eq!(inst.get_real(&all, &mut values), Status::Ok);
    assert_eq!(inst.terminate(), Status::Ok);
    rejected!(inst.set_real(&[input], &[0.0]));
    rejected!(inst.exit_initialization_mode());
    assert_eq!(inst.reset(), Status::Ok);
    drop(inst);
    Arc::try_unwrap(logged).unwrap().into_inner().unwrap()
}

fn check(model: &str, log: &[(Status, String, String)]) {
    assert!(log.len() > 30, "{model}: only {} messages", log.len());
    let mut problems = Vec::new();
    for (_, category, message) in log {
        let text = unquoted(message);
        for a in ARTEFACTS {
            if text.contains(a) {
                problems.push(format!("{model}: {category}: {message}  <- {a}"));
            }
        }
    }
    assert!(problems.is_empty(), "\n{}", problems.join("\n"));
    let all: Vec<&str> = log.iter().map(|(.., m)| m.as_str()).collect();
    for expected in [
        "fmi2SetupExperiment: startTime 0, stopTime 2",
        "fmi2SetupExperiment: startTime 0, no stop time",
        "illegal call sequence: not allowed in state Initialization Mode",
        "illegal call sequence: not allowed in state Step Complete",
        "illegal call sequence: not allowed in state Instantiated",
        "illegal call sequence: not allowed in state Terminated",
        "fmi2SetFMUstate: restored, in Step Complete",
        "fmi2ExitInitializationMode: Step Complete at t = 0",
    ] {
        assert!(
            all.iter().any(|m| m.contains(expected)),
            "{model}: nothing says \"{expected}\":\n{}",
            all.join("\n")
        );
    }
}

#[test]
fn two_link_arm_logs_in_fmi_terms() {
    let p1 = {
        let i = TwoLinkArm::VARIABLES.iter().position(|v| v.name == "p[1]").unwrap();
        value_reference(TwoLinkArm::VARIABLES, i)
    };
    // An inconsistent set before initialization, mended in Initialization Mode.
    let log = lifecycle::<TwoLinkArm>(|inst| {
        assert_eq!(inst.set_real(&[p1], &[0.01]), Status::Ok);
        assert_eq!(inst.enter_initialization_mode(), Status::Ok);
        let s = inst.snapshot();
        assert_eq!(inst.get_real(&[0], &mut [0.0]), Status::Error);
        inst.restore(&s);
        assert_eq!(inst.exit_initialization_mode(), Status::Error);
        assert_eq!(inst.reset(), Status::Ok);
        assert_eq!(inst.setup_experiment(0.0, Some(2.0)), Status::Ok);
    });
    assert!(log.iter().any(|(.., m)| m.contains("fmi2ExitInitializationMode: M(q)")));
    check("TwoLinkArm", &log);
}

#[test]
fn oftc_controller_logs_in_fmi_terms() {
    check("OftcController", &lifecycle::<OftcController>(|_| {}));
}

#[test]
fn fidc_controller_logs_in_fmi_terms() {
    check("FidcController", &lifecycle::<FidcController>(|_| {}));
}
