//! The FMI 2.0 Co-Simulation state machine of [`Instance`], driven directly from Rust: every
//! cell of the spec's table (FMI 2.0.5, 4.2.4; the table `SPEC_ALLOWED` of
//! tests/python/support/fmi_spec.py), the rule that a rejected call changes nothing, and the rule
//! that checks across parameters run once the set is complete.

use std::sync::{Arc, Mutex};

use robot_arm_fmu::fmi::fmu_state::{Snapshot, serialize};
use robot_arm_fmu::fmi::instance::Instance;
use robot_arm_fmu::fmi::model::{Model, StateFields, Variable, value_reference};
use robot_arm_fmu::fmi::status::{State, Status, StatusKind};
use robot_arm_fmu::models::TwoLinkArm;
use robot_arm_fmu::{boolean_parameter, integer_parameter, real, real_output};

use State::{
    Error as ERR, InitializationMode as INIT, Instantiated as INST, StepComplete as SC, Terminated as TERM,
};

// ---- a small model ---------------------------------------------------------------------------

/// y integrates gain·u; the parameters must satisfy a·b > 1 and gain ≤ a·b (checks across
/// parameters, one of them tunable).
#[derive(Clone, Default)]
struct Toy {
    u: f64,
    y: f64,
    a: f64,
    b: f64,
    gain: f64,
    n: i32,
    flag: bool,
}

impl Model for Toy {
    const MODEL_IDENTIFIER: &'static str = "Toy";
    const DESCRIPTION: &'static str = "test model";
    const DOCUMENTATION_HTML: &'static str = "";
    const VARIABLES: &'static [Variable<Self>] = &[
        real!("u", Input, Continuous, None, 0.0, [-10.0, 10.0], |m| m.u, "input"),
        real_output!("y", None, |m| m.y, ["u"], "output"),
        real!("a", Parameter, Fixed, None, 2.0, [-10.0, 10.0], |m| m.a, "a, with a b > 1"),
        real!("b", Parameter, Fixed, None, 2.0, [-10.0, 10.0], |m| m.b, "b, with a b > 1"),
        real!("gain", Parameter, Tunable, None, 1.0, [0.0, 100.0], |m| m.gain, "gain <= a b"),
        integer_parameter!("n", Fixed, 1, [0, 3], |m| m.n, "an Integer"),
        boolean_parameter!("flag", Fixed, false, |m| m.flag, "a Boolean"),
    ];
    fn validate_parameters(&self) -> Result<(), String> {
        if self.a * self.b <= 1.0 {
            return Err(format!("need a b > 1 (a b = {})", self.a * self.b));
        }
        if self.gain > self.a * self.b {
            return Err(format!("need gain <= a b (gain = {}, a b = {})", self.gain, self.a * self.b));
        }
        Ok(())
    }
    fn initialize(&mut self, _start_time: f64) -> Result<(), String> {
        self.y = self.u;
        Ok(())
    }
    fn do_step(&mut self, _t: f64, h: f64) -> Result<(), String> {
        self.y += h * self.gain * self.u;
        Ok(())
    }
    fn internal_state(&mut self, fields: &mut dyn StateFields) -> Result<(), String> {
        fields.f64("y", &mut self.y)
    }
}

// ---- harness ---------------------------------------------------------------------------------

type Logged = Arc<Mutex<Vec<(Status, String, String)>>>;

fn instance<M: Model>(logging_on: bool) -> (Instance<M>, Logged) {
    let logged: Logged = Arc::default();
    let sink = logged.clone();
    let log = Box::new(move |s: Status, c: &str, m: &str| {
        sink.lock().unwrap().push((s, c.to_string(), m.to_string()))
    });
    (Instance::new(log, logging_on), logged)
}

fn errors(logged: &Logged, from: usize) -> Vec<String> {
    logged.lock().unwrap()[from..]
        .iter()
        .filter(|(s, ..)| *s == Status::Error)
        .map(|(.., m)| m.clone())
        .collect()
}

fn mark(logged: &Logged) -> usize {
    logged.lock().unwrap().len()
}

fn bytes<M: Model>(inst: &Instance<M>) -> Vec<u8> {
    serialize(&inst.snapshot())
}

fn vr<M: Model>(name: &str) -> u32 {
    let i = M::VARIABLES.iter().position(|v| v.name == name).unwrap_or_else(|| panic!("no variable {name}"));
    value_reference(M::VARIABLES, i)
}

const H: f64 = 1e-3;

fn time<M: Model>(inst: &Instance<M>) -> f64 {
    inst.snapshot().time
}

/// A fresh instance in `state` (INST, INIT, SC or TERM).
fn reach<M: Model>(state: State) -> (Instance<M>, Logged) {
    let (mut inst, logged) = instance::<M>(true);
    if state == INST {
        return (inst, logged);
    }
    assert_eq!(inst.setup_experiment(0.0, Some(1.0)), Status::Ok);
    assert_eq!(inst.enter_initialization_mode(), Status::Ok);
    if state == INIT {
        return (inst, logged);
    }
    assert_eq!(inst.exit_initialization_mode(), Status::Ok);
    assert_eq!(inst.do_step(0.0, H), Status::Ok);
    if state == SC {
        return (inst, logged);
    }
    assert_eq!(inst.terminate(), Status::Ok);
    assert_eq!(inst.state(), TERM);
    (inst, logged)
}

/// A call illegal in `state`, to enter Error from it.
fn to_error<M: Model>(inst: &mut Instance<M>, state: State) {
    let status = match state {
        SC => inst.enter_initialization_mode(),
        _ => inst.do_step(time(inst), H),
    };
    assert_eq!(status, Status::Error);
    assert_eq!(inst.state(), ERR);
}

/// `(state, origin)`: the four live states and Error entered from each of them.
fn cases() -> Vec<(State, State)> {
    let live = [INST, INIT, SC, TERM];
    live.iter().map(|&s| (s, s)).chain(live.iter().map(|&s| (ERR, s))).collect()
}

fn enter<M: Model>(state: State, origin: State) -> (Instance<M>, Logged) {
    let (mut inst, logged) = reach::<M>(origin);
    if state == ERR {
        to_error(&mut inst, origin);
    }
    (inst, logged)
}

/// Continues from the instance's state as far as it goes (to Step Complete and 3 steps): the
/// bytes of the end state tell whether two instances are the same.
fn resume<M: Model>(inst: &mut Instance<M>) -> Vec<u8> {
    if inst.state() == INST {
        assert_eq!(inst.setup_experiment(0.0, Some(1.0)), Status::Ok);
        assert_eq!(inst.enter_initialization_mode(), Status::Ok);
    }
    if inst.state() == INIT {
        assert_eq!(inst.exit_initialization_mode(), Status::Ok);
    }
    if inst.state() == SC {
        for _ in 0..3 {
            assert_eq!(inst.do_step(time(inst), H), Status::Ok);
        }
    }
    bytes(inst)
}

// ---- the table -------------------------------------------------------------------------------

const LIVE: &[State] = &[INST, INIT, SC, TERM, ERR];
const GETS: &[State] = &[INIT, SC, TERM, ERR];
const SETS: &[State] = &[INST, INIT, SC];
const STATUS: &[State] = &[SC, TERM];

/// The spec's table as tests/python/support/fmi_spec.py states it (SPEC_ALLOWED).
const SPEC_ALLOWED: &[(&str, &[State])] = &[
    ("fmi2SetDebugLogging", LIVE),
    ("fmi2FreeInstance", LIVE),
    ("fmi2Reset", LIVE),
    ("fmi2SetupExperiment", &[INST]),
    ("fmi2EnterInitializationMode", &[INST]),
    ("fmi2ExitInitializationMode", &[INIT]),
    ("fmi2Terminate", &[SC]),
    ("fmi2GetReal", GETS),
    ("fmi2GetInteger", GETS),
    ("fmi2GetBoolean", GETS),
    ("fmi2GetString", GETS),
    ("fmi2SetReal", SETS),
    ("fmi2SetInteger", SETS),
    ("fmi2SetBoolean", SETS),
    ("fmi2SetString", SETS),
    ("fmi2GetFMUstate", LIVE),
    ("fmi2SetFMUstate", LIVE),
    ("fmi2FreeFMUstate", LIVE),
    ("fmi2SerializedFMUstateSize", LIVE),
    ("fmi2SerializeFMUstate", LIVE),
    ("fmi2DeSerializeFMUstate", LIVE),
    ("fmi2GetDirectionalDerivative", GETS),
    ("fmi2SetRealInputDerivatives", SETS),
    ("fmi2GetRealOutputDerivatives", &[SC, TERM, ERR]),
    ("fmi2DoStep", &[SC]),
    ("fmi2CancelStep", &[]),
    ("fmi2GetStatus", STATUS),
    ("fmi2GetRealStatus", STATUS),
    ("fmi2GetIntegerStatus", STATUS),
    ("fmi2GetBooleanStatus", STATUS),
    ("fmi2GetStringStatus", STATUS),
];

/// Declared false in modelDescription.xml: fmi2Error with "not supported" where allowed.
const UNSUPPORTED: &[&str] = &[
    "fmi2GetDirectionalDerivative",
    "fmi2SetRealInputDerivatives",
    "fmi2GetRealOutputDerivatives",
    "fmi2CancelStep",
];

/// The state after an accepted call.
#[derive(Clone, Copy, PartialEq, Debug)]
enum Next {
    Same,
    To(State),
    /// fmi2SetFMUstate: the state the snapshot was taken in (the last good one).
    Good,
}

struct Probe {
    label: &'static str,
    function: &'static str,
    allowed: &'static [State],
    status: Status,
    next: Next,
    /// What the log says where the state forbids the call.
    reason: &'static [&'static str],
    call: fn(&mut Instance<Toy>, &Snapshot<Toy>) -> Status,
}

const ILLEGAL: &[&str] = &["illegal call sequence"];

/// A probe whose forbidden states log "illegal call sequence".
fn p(
    label: &'static str,
    function: &'static str,
    allowed: &'static [State],
    status: Status,
    next: Next,
    call: fn(&mut Instance<Toy>, &Snapshot<Toy>) -> Status,
) -> Probe {
    Probe { label, function, allowed, status, next, reason: ILLEGAL, call }
}

/// Every function of the table, with the state each accepted call leaves.
fn probes() -> Vec<Probe> {
    let (u, y, a, gain) = (vr::<Toy>("u"), vr::<Toy>("y"), vr::<Toy>("a"), vr::<Toy>("gain"));
    assert_eq!((u, y, a, gain), (0, 1, 2, 4));
    let mut ps = life_cycle_probes();
    ps.extend(value_probes());
    ps.extend(fmu_state_probes());
    ps.extend(capability_and_status_probes());
    ps.extend(fixed_parameter_probes());
    ps
}

fn life_cycle_probes() -> Vec<Probe> {
    use Next::*;
    vec![
        p("SetDebugLogging(all)", "fmi2SetDebugLogging", LIVE, Status::Ok, Same, |i, _| {
            i.set_debug_logging(true, &[])
        }),
        p("SetDebugLogging(logEvents)", "fmi2SetDebugLogging", LIVE, Status::Ok, Same, |i, _| {
            i.set_debug_logging(true, &["logEvents"])
        }),
        p("FreeInstance", "fmi2FreeInstance", LIVE, Status::Ok, Same, |i, s| {
            // The Rust side of fmi2FreeInstance is drop: of an instance in the same state.
            let (mut twin, _) = instance::<Toy>(true);
            twin.restore(s);
            if i.state() == ERR {
                assert_eq!(twin.do_step(-1.0, H), Status::Error);
            }
            assert_eq!(twin.state(), i.state());
            drop(twin);
            Status::Ok
        }),
        p("SetupExperiment", "fmi2SetupExperiment", &[INST], Status::Ok, Same, |i, _| {
            i.setup_experiment(0.0, Some(1.0))
        }),
        p("EnterInitializationMode", "fmi2EnterInitializationMode", &[INST], Status::Ok, To(INIT), |i, _| {
            i.enter_initialization_mode()
        }),
        p("ExitInitializationMode", "fmi2ExitInitializationMode", &[INIT], Status::Ok, To(SC), |i, _| {
            i.exit_initialization_mode()
        }),
        p("Terminate", "fmi2Terminate", &[SC], Status::Ok, To(TERM), |i, _| i.terminate()),
        p("Reset", "fmi2Reset", LIVE, Status::Ok, To(INST), |i, _| i.reset()),
    ]
}

fn value_probes() -> Vec<Probe> {
    use Next::*;
    vec![
        p("GetReal(output)", "fmi2GetReal", GETS, Status::Ok, Same, |i, _| i.get_real(&[1], &mut [0.0])),
        p("GetReal(parameter)", "fmi2GetReal", GETS, Status::Ok, Same, |i, _| i.get_real(&[2], &mut [0.0])),
        p("GetReal(empty)", "fmi2GetReal", GETS, Status::Ok, Same, |i, _| i.get_real(&[], &mut [])),
        p("GetInteger(parameter)", "fmi2GetInteger", GETS, Status::Ok, Same, |i, _| {
            i.get_integer(&[0], &mut [0])
        }),
        p("GetInteger(empty)", "fmi2GetInteger", GETS, Status::Ok, Same, |i, _| i.get_integer(&[], &mut [])),
        p("GetBoolean(parameter)", "fmi2GetBoolean", GETS, Status::Ok, Same, |i, _| {
            i.get_boolean(&[0], &mut [0])
        }),
        p("GetBoolean(empty)", "fmi2GetBoolean", GETS, Status::Ok, Same, |i, _| i.get_boolean(&[], &mut [])),
        p("GetString(empty)", "fmi2GetString", GETS, Status::Ok, Same, |i, _| i.get_string(&[])),
        p("SetReal(input)", "fmi2SetReal", SETS, Status::Ok, Same, |i, _| i.set_real(&[0], &[0.5])),
        p("SetReal(empty)", "fmi2SetReal", SETS, Status::Ok, Same, |i, _| i.set_real(&[], &[])),
        p("SetReal(tunable parameter)", "fmi2SetReal", SETS, Status::Ok, Same, |i, _| {
            i.set_real(&[4], &[2.0])
        }),
        p("SetInteger(empty)", "fmi2SetInteger", SETS, Status::Ok, Same, |i, _| i.set_integer(&[], &[])),
        p("SetBoolean(empty)", "fmi2SetBoolean", SETS, Status::Ok, Same, |i, _| i.set_boolean(&[], &[])),
        p("SetString(empty)", "fmi2SetString", SETS, Status::Ok, Same, |i, _| i.set_string(&[])),
    ]
}

fn fmu_state_probes() -> Vec<Probe> {
    use Next::*;
    vec![
        p("GetFMUstate", "fmi2GetFMUstate", LIVE, Status::Ok, Same, |i, _| {
            let _ = i.snapshot();
            Status::Ok
        }),
        p("SetFMUstate", "fmi2SetFMUstate", LIVE, Status::Ok, Good, |i, s| {
            i.restore(s);
            Status::Ok
        }),
        p("FreeFMUstate", "fmi2FreeFMUstate", LIVE, Status::Ok, Same, |_, s| {
            drop(s.clone());
            Status::Ok
        }),
        p("SerializedFMUstateSize", "fmi2SerializedFMUstateSize", LIVE, Status::Ok, Same, |_, s| {
            assert!(!serialize(s).is_empty());
            Status::Ok
        }),
        p("SerializeFMUstate", "fmi2SerializeFMUstate", LIVE, Status::Ok, Same, |_, s| {
            let _ = serialize(s);
            Status::Ok
        }),
        p("DeSerializeFMUstate", "fmi2DeSerializeFMUstate", LIVE, Status::Ok, Same, |i, s| {
            match i.deserialize(&serialize(s)) {
                Ok(_) => Status::Ok,
                Err(status) => status,
            }
        }),
    ]
}

fn capability_and_status_probes() -> Vec<Probe> {
    use Next::*;
    vec![
        p(
            "GetDirectionalDerivative",
            "fmi2GetDirectionalDerivative",
            GETS,
            Status::Error,
            To(ERR),
            |i, _| i.get_directional_derivative(),
        ),
        p("SetRealInputDerivatives", "fmi2SetRealInputDerivatives", SETS, Status::Error, To(ERR), |i, _| {
            i.set_real_input_derivatives()
        }),
        p(
            "GetRealOutputDerivatives",
            "fmi2GetRealOutputDerivatives",
            &[SC, TERM, ERR],
            Status::Error,
            To(ERR),
            |i, _| i.get_real_output_derivatives(),
        ),
        p("DoStep", "fmi2DoStep", &[SC], Status::Ok, Same, |i, _| {
            let t = i.snapshot().time;
            i.do_step(t, H)
        }),
        p("CancelStep", "fmi2CancelStep", &[], Status::Error, To(ERR), |i, _| i.cancel_step()),
        p("GetStatus(DoStepStatus)", "fmi2GetStatus", STATUS, Status::Discard, Same, |i, _| {
            i.status(Some(StatusKind::DoStepStatus))
        }),
        p("GetRealStatus(LastSuccessfulTime)", "fmi2GetRealStatus", STATUS, Status::Ok, Same, |i, _| {
            let mut t = f64::NAN;
            let status = i.real_status(Some(StatusKind::LastSuccessfulTime), &mut t);
            if status == Status::Ok {
                assert_eq!(t, i.snapshot().time);
            }
            status
        }),
        p("GetRealStatus(DoStepStatus)", "fmi2GetRealStatus", STATUS, Status::Discard, Same, |i, _| {
            i.real_status(Some(StatusKind::DoStepStatus), &mut 0.0)
        }),
        p("GetIntegerStatus", "fmi2GetIntegerStatus", STATUS, Status::Discard, Same, |i, _| {
            i.integer_status(Some(StatusKind::PendingStatus))
        }),
        p("GetBooleanStatus(Terminated)", "fmi2GetBooleanStatus", STATUS, Status::Ok, Same, |i, _| {
            let mut terminated = true;
            let status = i.boolean_status(Some(StatusKind::Terminated), &mut terminated);
            if status == Status::Ok {
                assert!(!terminated);
            }
            status
        }),
        p("GetBooleanStatus(unknown kind)", "fmi2GetBooleanStatus", STATUS, Status::Discard, Same, |i, _| {
            i.boolean_status(None, &mut false)
        }),
        p("GetStringStatus", "fmi2GetStringStatus", STATUS, Status::Discard, Same, |i, _| {
            i.string_status(Some(StatusKind::PendingStatus))
        }),
    ]
}

fn fixed_parameter_probes() -> Vec<Probe> {
    // Variable-specific: fixed parameters only before initialization (a different reason in
    // Step Complete, where setting is allowed in general).
    let fixed = |label, function, call| Probe {
        label,
        function,
        allowed: &[INST, INIT],
        status: Status::Ok,
        next: Next::Same,
        reason: &["illegal call sequence", "fixed parameter"],
        call,
    };
    vec![
        fixed("SetReal(fixed parameter)", "fmi2SetReal", |i, _| i.set_real(&[2], &[3.0])),
        fixed("SetInteger(fixed parameter)", "fmi2SetInteger", |i, _| i.set_integer(&[0], &[2])),
        fixed("SetBoolean(fixed parameter)", "fmi2SetBoolean", |i, _| i.set_boolean(&[0], &[1])),
    ]
}

#[test]
fn probes_agree_with_the_spec_table() {
    let ps = probes();
    for &(function, allowed) in SPEC_ALLOWED {
        let mut union: Vec<State> = Vec::new();
        for p in ps.iter().filter(|p| p.function == function) {
            assert!(p.allowed.iter().all(|s| allowed.contains(s)), "{} allows more than the table", p.label);
            union.extend(p.allowed);
        }
        assert!(ps.iter().any(|p| p.function == function), "{function} has no probe");
        assert!(
            allowed.iter().all(|s| union.contains(s)),
            "{function}: the probes allow {union:?}, the table {allowed:?}"
        );
    }
    assert!(ps.iter().all(|p| SPEC_ALLOWED.iter().any(|(f, _)| *f == p.function)));
}

/// Every function in every state: allowed → the documented status and next state, no error
/// logged; not allowed → fmi2Error, "illegal call sequence" logged, the instance in Error, and
/// nothing else changed (byte-identical snapshot; it resumes from its last good state exactly
/// like an instance that never saw the call).
#[test]
fn every_function_in_every_state() {
    let mut cells = std::collections::BTreeSet::new();
    let mut problems = Vec::new();
    for p in probes() {
        for (state, origin) in cases() {
            let (mut inst, logged) = enter::<Toy>(state, origin);
            if p.function == "fmi2EnterInitializationMode" && state == INST {
                assert_eq!(inst.setup_experiment(0.0, Some(1.0)), Status::Ok);
            }
            let snapshot = inst.snapshot();
            let before = bytes(&inst);
            let m = mark(&logged);
            let status = (p.call)(&mut inst, &snapshot);
            let logged_errors = errors(&logged, m);
            let allowed = p.allowed.contains(&state);
            let from = if state == ERR { format!(" (from {})", origin) } else { String::new() };
            let at = format!("{} in {state}{from}", p.label);
            cells.insert((p.function, state.name()));
            if allowed {
                if status != p.status {
                    problems.push(format!(
                        "{at}: returned {status:?}, expected {:?}: {logged_errors:?}",
                        p.status
                    ));
                }
                if UNSUPPORTED.contains(&p.function) {
                    if !logged_errors.iter().any(|e| e.contains(p.function) && e.contains("not supported")) {
                        problems.push(format!("{at}: no \"not supported\" reason: {logged_errors:?}"));
                    }
                } else if !logged_errors.is_empty() {
                    problems.push(format!("{at}: accepted but logged {logged_errors:?}"));
                }
                let want = match p.next {
                    Next::Same => state,
                    Next::To(s) => s,
                    Next::Good => origin,
                };
                if inst.state() != want {
                    problems.push(format!("{at}: in {} afterwards, expected {want}", inst.state()));
                }
            } else {
                let explained = logged_errors.iter().any(|e| {
                    e.starts_with(&format!("{}: ", p.function)) && p.reason.iter().any(|r| e.contains(r))
                });
                if status != Status::Error || !explained {
                    problems
                        .push(format!("{at}: not allowed, returned {status:?}, logged {logged_errors:?}"));
                }
                if inst.state() != ERR {
                    problems.push(format!("{at}: rejected, but in {} afterwards", inst.state()));
                }
                if bytes(&inst) != before {
                    problems.push(format!("{at}: the rejected call changed the instance"));
                }
                // The snapshot taken now resumes from the last good state, as if nothing happened.
                let after = inst.snapshot();
                assert_eq!(after.state, origin, "{at}");
                inst.restore(&after);
                let (mut untouched, _) = reach::<Toy>(origin);
                if resume(&mut inst) != resume(&mut untouched) {
                    problems.push(format!("{at}: does not resume like an instance that never saw the call"));
                }
            }
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
    assert_eq!(cells.len(), SPEC_ALLOWED.len() * 5, "cells covered");
}

/// Rejected calls for a reason other than the state change nothing either.
#[test]
fn rejected_calls_change_nothing() {
    type Call = fn(&mut Instance<Toy>) -> Status;
    let bad: &[(&str, &[State], Call)] = &[
        ("SetReal out of range", SETS, |i| i.set_real(&[0, 0], &[1.0, 11.0])),
        ("SetReal NaN", SETS, |i| i.set_real(&[0], &[f64::NAN])),
        ("SetReal of an output", SETS, |i| i.set_real(&[1], &[1.0])),
        ("SetReal unknown reference", SETS, |i| i.set_real(&[0, 99], &[1.0, 1.0])),
        ("SetReal tunable, inconsistent", &[SC], |i| i.set_real(&[0, 4], &[1.0, 50.0])),
        ("SetReal fixed in step mode", &[SC], |i| i.set_real(&[2], &[3.0])),
        ("SetInteger out of range", SETS, |i| i.set_integer(&[0], &[7])),
        ("SetBoolean unknown", SETS, |i| i.set_boolean(&[3], &[1])),
        ("GetReal unknown", GETS, |i| i.get_real(&[99], &mut [0.0])),
        ("SetupExperiment stop < start", &[INST], |i| i.setup_experiment(1.0, Some(0.5))),
        ("SetupExperiment NaN", &[INST], |i| i.setup_experiment(f64::NAN, None)),
        ("SetDebugLogging unknown", LIVE, |i| i.set_debug_logging(true, &["logNothing"])),
        ("DoStep wrong time", &[SC], |i| i.do_step(0.5, H)),
        ("DoStep h <= 0", &[SC], |i| i.do_step(i.snapshot().time, 0.0)),
        ("DoStep past stopTime", &[SC], |i| i.do_step(i.snapshot().time, 2.0)),
        ("DeSerialize garbage", LIVE, |i| i.deserialize(b"not a state").err().unwrap_or(Status::Ok)),
    ];
    for &(label, states, call) in bad {
        for (state, origin) in cases().into_iter().filter(|(s, _)| states.contains(s)) {
            let (mut inst, logged) = enter::<Toy>(state, origin);
            let before = bytes(&inst);
            let m = mark(&logged);
            assert_eq!(call(&mut inst), Status::Error, "{label} in {state}");
            assert!(!errors(&logged, m).is_empty(), "{label} in {state}: no reason logged");
            assert_eq!(inst.state(), ERR);
            assert_eq!(bytes(&inst), before, "{label} in {state}: changed the instance");
            let after = inst.snapshot();
            inst.restore(&after);
            let (mut untouched, _) = reach::<Toy>(origin);
            assert_eq!(resume(&mut inst), resume(&mut untouched), "{label} in {state}: resumes differently");
        }
    }
}

// ---- checks across parameters ----------------------------------------------------------------

fn permutations(items: &[usize]) -> Vec<Vec<usize>> {
    if items.len() <= 1 {
        return vec![items.to_vec()];
    }
    let mut out = Vec::new();
    for (i, &first) in items.iter().enumerate() {
        let rest: Vec<usize> = items.iter().enumerate().filter(|&(j, _)| j != i).map(|(_, &x)| x).collect();
        for mut tail in permutations(&rest) {
            tail.insert(0, first);
            out.push(tail);
        }
    }
    out
}

/// The arm's inertial parameters scaled together stay consistent (p1 p2 > p3² + p4²), though
/// not every partial set is: set one value per call, in every order, in Instantiated.
#[test]
fn a_consistent_set_applies_one_value_at_a_time_in_any_order() {
    let names = ["p[1]", "p[2]", "p[3]", "p[4]"];
    let vrs: Vec<u32> = names.iter().map(|n| vr::<TwoLinkArm>(n)).collect();
    let orders = permutations(&[0, 1, 2, 3]);
    assert_eq!(orders.len(), 24);
    for factor in [0.7, 0.5] {
        let mut reference: Option<Vec<u8>> = None;
        for order in &orders {
            let (mut inst, logged) = instance::<TwoLinkArm>(true);
            let start = inst.model().params.p;
            assert_eq!(inst.setup_experiment(0.0, Some(1.0)), Status::Ok);
            for &k in order {
                assert_eq!(
                    inst.set_real(&[vrs[k]], &[start[k] * factor]),
                    Status::Ok,
                    "{factor} {order:?}: {:?}",
                    errors(&logged, 0)
                );
            }
            assert_eq!(inst.enter_initialization_mode(), Status::Ok);
            assert_eq!(inst.get_real(&[vr::<TwoLinkArm>("q[1]")], &mut [0.0]), Status::Ok);
            assert_eq!(
                inst.exit_initialization_mode(),
                Status::Ok,
                "{factor} {order:?}: {:?}",
                errors(&logged, 0)
            );
            let mut p = [0.0; 4];
            assert_eq!(inst.get_real(&vrs, &mut p), Status::Ok);
            assert_eq!(p, start.map(|x| x * factor));
            for k in 0..10 {
                assert_eq!(inst.do_step(k as f64 * H, H), Status::Ok);
            }
            assert!(errors(&logged, 0).is_empty());
            // The order of the calls leaves no trace.
            let end = bytes(&inst);
            assert_eq!(reference.get_or_insert_with(|| end.clone()), &end, "{factor} {order:?}");
        }
    }
}

/// An inconsistent final set is refused at fmi2ExitInitializationMode with the reason; the
/// outputs of Initialization Mode are not computed from it; nothing changes, and once the set
/// is mended the instance goes on.
#[test]
fn an_inconsistent_set_is_refused_at_initialization() {
    let p1 = vr::<TwoLinkArm>("p[1]");
    let q1 = vr::<TwoLinkArm>("q[1]");
    let (mut inst, logged) = instance::<TwoLinkArm>(true);
    let good = inst.model().params.p[0];
    assert_eq!(inst.setup_experiment(0.0, Some(1.0)), Status::Ok);
    assert_eq!(inst.set_real(&[p1], &[good * 0.5]), Status::Ok, "a single value is only range-checked");
    assert_eq!(inst.enter_initialization_mode(), Status::Ok);
    assert_eq!(inst.state(), INIT);

    // Get in Initialization Mode: the outputs cannot come from this set.
    let before = bytes(&inst);
    let m = mark(&logged);
    assert_eq!(inst.get_real(&[q1], &mut [0.0]), Status::Error);
    let why = errors(&logged, m);
    assert!(why.iter().any(|e| e.starts_with("fmi2GetReal: ") && e.contains("p1 p2 > p3² + p4²")), "{why:?}");
    assert_eq!(bytes(&inst), before);
    let s = inst.snapshot();
    inst.restore(&s);

    // Exit: refused with the reason, the instance unchanged and back in Initialization Mode.
    let before = bytes(&inst);
    let m = mark(&logged);
    assert_eq!(inst.exit_initialization_mode(), Status::Error);
    let why = errors(&logged, m);
    assert!(
        why.iter().any(|e| e.starts_with("fmi2ExitInitializationMode: ") && e.contains("p1 p2 > p3² + p4²")),
        "{why:?}"
    );
    assert_eq!(inst.state(), ERR);
    assert_eq!(bytes(&inst), before, "the refused call changed the instance");
    let s = inst.snapshot();
    assert_eq!(s.state, INIT);
    // The serialized state of an incomplete set is a state like any other.
    let s = inst.deserialize(&serialize(&s)).expect("the bytes of Initialization Mode decode");
    inst.restore(&s);
    assert_eq!(inst.state(), INIT);

    // Mended in Initialization Mode, it goes on as if it had been right from the start.
    assert_eq!(inst.set_real(&[p1], &[good]), Status::Ok);
    assert_eq!(inst.exit_initialization_mode(), Status::Ok);
    let (mut right, _) = reach::<TwoLinkArm>(INIT);
    assert_eq!(right.exit_initialization_mode(), Status::Ok);
    assert_eq!(resume(&mut inst), resume(&mut right));
}

/// Tunable parameters in step mode are checked together with the current values, per call.
#[test]
fn tunable_parameters_are_checked_per_call_in_step_mode() {
    let (mut inst, logged) = reach::<Toy>(SC);
    let before = bytes(&inst);
    assert_eq!(inst.set_real(&[4], &[5.0]), Status::Error, "gain 5 > a b = 4");
    assert!(errors(&logged, 0).iter().any(|e| e.contains("need gain <= a b")));
    assert_eq!(bytes(&inst), before);
    // Before initialization the same value waits for the complete set.
    let (mut inst, _) = reach::<Toy>(INST);
    assert_eq!(inst.set_real(&[4], &[5.0]), Status::Ok);
    assert_eq!(inst.set_real(&[2], &[3.0]), Status::Ok);
    assert_eq!(inst.setup_experiment(0.0, None), Status::Ok);
    assert_eq!(inst.enter_initialization_mode(), Status::Ok);
    assert_eq!(inst.exit_initialization_mode(), Status::Ok, "gain 5 <= a b = 6");
}
