//! The FMI 2.0 Model Exchange state machine of [`Instance`] (FMI 2.0.5, 3.2.3), driven from
//! Rust with TwoLinkArm: every ME function in every ME state, CS calls refused by ME instances
//! and ME calls by CS instances, hostile arguments, FMU-state round trips with the modes, and
//! the analytic Jacobian against central finite differences in slip and stick modes.

use std::sync::{Arc, Mutex};

use robot_arm_fmu::dynamics::{Mode, Vec2, decide_modes};
use robot_arm_fmu::fmi::fmu_state::{deserialize, serialize};
use robot_arm_fmu::fmi::instance::Instance;
use robot_arm_fmu::fmi::instance::model_exchange::EventInfo;
use robot_arm_fmu::fmi::model::{Model, ModelExchange, value_reference, with_start_values};
use robot_arm_fmu::fmi::status::{State, Status};
use robot_arm_fmu::models::TwoLinkArm;

use State::{
    ContinuousTimeMode as CT, Error as ERR, EventMode as EV, InitializationMode as INIT,
    Instantiated as INST, Terminated as TERM,
};

type Logged = Arc<Mutex<Vec<(Status, String)>>>;

fn me() -> (Instance<TwoLinkArm>, Logged) {
    let logged: Logged = Arc::default();
    let sink = logged.clone();
    let log = Box::new(move |s: Status, _c: &str, m: &str| sink.lock().unwrap().push((s, m.to_string())));
    (Instance::new_model_exchange(log, true), logged)
}

fn cs() -> (Instance<TwoLinkArm>, Logged) {
    let logged: Logged = Arc::default();
    let sink = logged.clone();
    let log = Box::new(move |s: Status, _c: &str, m: &str| sink.lock().unwrap().push((s, m.to_string())));
    (Instance::new(log, true), logged)
}

fn vr(name: &str) -> u32 {
    let i = TwoLinkArm::VARIABLES.iter().position(|v| v.name == name).unwrap();
    value_reference(TwoLinkArm::VARIABLES, i)
}

/// A fresh ME instance in `state`.
fn reach(state: State) -> (Instance<TwoLinkArm>, Logged) {
    let (mut i, l) = me();
    if state == INST {
        return (i, l);
    }
    assert_eq!(i.setup_experiment(0.0, Some(10.0)), Status::Ok);
    assert_eq!(i.enter_initialization_mode(), Status::Ok);
    if state == INIT {
        return (i, l);
    }
    assert_eq!(i.exit_initialization_mode(), Status::Ok);
    assert_eq!(i.state(), EV);
    if state == EV {
        return (i, l);
    }
    let mut info = EventInfo::default();
    assert_eq!(i.new_discrete_states(&mut info), Status::Ok);
    assert_eq!(i.enter_continuous_time_mode(), Status::Ok);
    if state == CT {
        return (i, l);
    }
    if state == TERM {
        assert_eq!(i.terminate(), Status::Ok);
        return (i, l);
    }
    assert_eq!(i.set_time(f64::NAN), Status::Error);
    assert_eq!(i.state(), ERR);
    (i, l)
}

type Call = fn(&mut Instance<TwoLinkArm>) -> Status;

/// Every ME function (and the common ones whose ME rows differ from CS) with its allowed states.
fn table() -> Vec<(&'static str, Call, Vec<State>)> {
    vec![
        ("fmi2SetTime", |i| i.set_time(0.0), vec![EV, CT]),
        ("fmi2SetContinuousStates", |i| i.set_continuous_states(&[0.2, 0.2, 0.0, 0.0]), vec![CT]),
        (
            "fmi2GetContinuousStates",
            |i| i.get_continuous_states(&mut [0.0; 4]),
            vec![INIT, EV, CT, TERM, ERR],
        ),
        ("fmi2GetDerivatives", |i| i.get_derivatives(&mut [0.0; 4]), vec![EV, CT, TERM, ERR]),
        ("fmi2GetEventIndicators", |i| i.get_event_indicators(&mut [0.0; 4]), vec![INIT, EV, CT, TERM, ERR]),
        (
            "fmi2GetNominalsOfContinuousStates",
            |i| i.get_nominals(&mut [0.0; 4]),
            vec![INST, EV, CT, TERM, ERR],
        ),
        ("fmi2EnterEventMode", |i| i.enter_event_mode(), vec![EV, CT]),
        ("fmi2NewDiscreteStates", |i| i.new_discrete_states(&mut EventInfo::default()), vec![EV]),
        ("fmi2EnterContinuousTimeMode", |i| i.enter_continuous_time_mode(), vec![EV]),
        ("fmi2CompletedIntegratorStep", |i| i.completed_integrator_step(&mut false, &mut false), vec![CT]),
        (
            "fmi2GetDirectionalDerivative",
            |i| i.get_directional_derivative_me(&[vr("der(qd[1])")], &[vr("tau[1]")], &[1.0], &mut [0.0]),
            vec![INIT, EV, CT, TERM, ERR],
        ),
        ("fmi2Terminate", |i| i.terminate(), vec![EV, CT]),
        ("fmi2GetReal", |i| i.get_real(&[vr("q[1]")], &mut [0.0]), vec![INIT, EV, CT, TERM, ERR]),
        ("fmi2SetReal(tau)", |i| i.set_real(&[vr("tau[1]")], &[0.1]), vec![INST, INIT, EV, CT]),
        ("fmi2SetReal(dist_freq)", |i| i.set_real(&[vr("dist_freq")], &[5.0]), vec![INST, INIT, EV]),
        ("fmi2SetReal(fc[1])", |i| i.set_real(&[vr("fc[1]")], &[0.5]), vec![INST, INIT]),
        ("fmi2SetupExperiment", |i| i.setup_experiment(0.0, None), vec![INST]),
        (
            "fmi2EnterInitializationMode",
            |i| {
                if i.state() == INST {
                    i.setup_experiment(0.0, None);
                }
                i.enter_initialization_mode()
            },
            vec![INST],
        ),
        ("fmi2ExitInitializationMode", |i| i.exit_initialization_mode(), vec![INIT]),
        ("fmi2DoStep", |i| i.do_step(0.0, 1e-3), vec![]),
        ("fmi2GetRealStatus", |i| i.real_status(None, &mut 0.0), vec![]),
        ("fmi2SetRealInputDerivatives", |i| i.set_real_input_derivatives(), vec![]),
        ("fmi2CancelStep", |i| i.cancel_step(), vec![]),
    ]
}

#[test]
fn every_cell_of_the_model_exchange_table() {
    let states = [INST, INIT, EV, CT, TERM, ERR];
    let mut cells = 0;
    for (name, call, allowed) in table() {
        for &state in &states {
            let (mut inst, logged) = reach(state);
            let before = serialize(&inst.snapshot());
            let n = logged.lock().unwrap().len();
            let status = call(&mut inst);
            let ok = allowed.contains(&state);
            if ok {
                assert!(
                    status <= Status::Warning,
                    "{name} in {state}: {status:?} {:?}",
                    logged.lock().unwrap()
                );
            } else {
                assert_eq!(status, Status::Error, "{name} in {state} must be refused");
                assert_eq!(inst.state(), ERR, "{name} in {state}");
                let errors: Vec<String> = logged.lock().unwrap()[n..]
                    .iter()
                    .filter(|(s, _)| *s == Status::Error)
                    .map(|(_, m)| m.clone())
                    .collect();
                assert!(
                    errors.iter().any(|m| m.starts_with(name.split('(').next().unwrap())),
                    "{name} in {state}: {errors:?}"
                );
                if allowed.is_empty() {
                    assert!(
                        errors.iter().any(|m| m.contains("Co-Simulation function")),
                        "{name}: {errors:?}"
                    );
                }
                // a rejected call changes nothing
                assert_eq!(serialize(&inst.snapshot()), before, "{name} in {state} changed the instance");
            }
            cells += 1;
        }
    }
    assert_eq!(cells, table().len() * 6);
}

#[test]
fn co_simulation_instances_refuse_model_exchange_calls() {
    let calls: Vec<(&str, Call)> = vec![
        ("fmi2SetTime", |i| i.set_time(0.0)),
        ("fmi2SetContinuousStates", |i| i.set_continuous_states(&[0.0; 4])),
        ("fmi2GetContinuousStates", |i| i.get_continuous_states(&mut [0.0; 4])),
        ("fmi2GetDerivatives", |i| i.get_derivatives(&mut [0.0; 4])),
        ("fmi2GetEventIndicators", |i| i.get_event_indicators(&mut [0.0; 4])),
        ("fmi2GetNominalsOfContinuousStates", |i| i.get_nominals(&mut [0.0; 4])),
        ("fmi2EnterEventMode", |i| i.enter_event_mode()),
        ("fmi2NewDiscreteStates", |i| i.new_discrete_states(&mut EventInfo::default())),
        ("fmi2EnterContinuousTimeMode", |i| i.enter_continuous_time_mode()),
        ("fmi2CompletedIntegratorStep", |i| i.completed_integrator_step(&mut false, &mut false)),
        ("fmi2GetDirectionalDerivative", |i| i.get_directional_derivative_me(&[], &[], &[], &mut [])),
    ];
    for (name, call) in calls {
        let (mut inst, logged) = cs();
        inst.setup_experiment(0.0, None);
        inst.enter_initialization_mode();
        inst.exit_initialization_mode();
        assert_eq!(call(&mut inst), Status::Error, "{name}");
        let log = logged.lock().unwrap();
        let (_, last) = log.iter().rev().find(|(s, _)| *s == Status::Error).unwrap();
        assert!(
            last.starts_with(name) && (last.contains("Model Exchange") || last.contains("Co-Simulation")),
            "{last}"
        );
    }
}

#[test]
fn hostile_arguments_are_refused_and_change_nothing() {
    let cases: Vec<(&str, Call)> = vec![
        ("NaN state", |i| i.set_continuous_states(&[f64::NAN, 0.0, 0.0, 0.0])),
        ("infinite state", |i| i.set_continuous_states(&[0.0, 0.0, f64::INFINITY, 0.0])),
        ("absurd angle", |i| i.set_continuous_states(&[1e9, 0.0, 0.0, 0.0])),
        ("3 states", |i| i.set_continuous_states(&[0.0; 3])),
        ("5 derivatives", |i| i.get_derivatives(&mut [0.0; 5])),
        ("3 indicators", |i| i.get_event_indicators(&mut [0.0; 3])),
        ("NaN time", |i| i.set_time(f64::NAN)),
        ("unknown VR", |i| i.get_real(&[999], &mut [0.0])),
        ("NaN input", |i| i.set_real(&[vr("tau[1]")], &[f64::NAN])),
        ("set a derivative", |i| i.set_real(&[vr("der(q[1])")], &[1.0])),
        ("Jacobian: parameter as known", |i| {
            i.get_directional_derivative_me(&[vr("der(qd[1])")], &[vr("p[1]")], &[1.0], &mut [0.0])
        }),
        ("Jacobian: input as unknown", |i| {
            i.get_directional_derivative_me(&[vr("tau[1]")], &[vr("q[1]")], &[1.0], &mut [0.0])
        }),
        ("Jacobian: NaN seed", |i| {
            i.get_directional_derivative_me(&[vr("der(qd[1])")], &[vr("q[2]")], &[f64::NAN], &mut [0.0])
        }),
        ("Jacobian: unknown VR", |i| {
            i.get_directional_derivative_me(&[12345], &[vr("q[2]")], &[1.0], &mut [0.0])
        }),
    ];
    for (label, call) in cases {
        let (mut inst, _) = reach(CT);
        let before = serialize(&inst.snapshot());
        assert_eq!(call(&mut inst), Status::Error, "{label}");
        assert_eq!(serialize(&inst.snapshot()), before, "{label}");
    }
}

/// An arm in continuous time with joint 1 slipping and joint 2 slipping, or joint 1 stuck.
fn at(q: [f64; 2], qd: [f64; 2], tau: [f64; 2], t: f64) -> Instance<TwoLinkArm> {
    let (mut inst, _) = reach(CT);
    assert_eq!(inst.set_real(&[vr("tau[1]"), vr("tau[2]")], &tau), Status::Ok);
    assert_eq!(inst.enter_event_mode(), Status::Ok);
    assert_eq!(inst.set_time(t), Status::Ok);
    // put the state there through an event: qd set in CT, then the modes decided
    assert_eq!(inst.enter_continuous_time_mode(), Status::Ok);
    assert_eq!(inst.set_continuous_states(&[q[0], q[1], qd[0], qd[1]]), Status::Ok);
    assert_eq!(inst.enter_event_mode(), Status::Ok);
    let mut info = EventInfo::default();
    assert_eq!(inst.new_discrete_states(&mut info), Status::Ok);
    assert_eq!(inst.enter_continuous_time_mode(), Status::Ok);
    inst
}

/// The model at (q, q̇, τ, t) with the modes of the Coulomb law there.
fn model_at(q: [f64; 2], qd: [f64; 2], tau: [f64; 2], t: f64) -> TwoLinkArm {
    let mut m: TwoLinkArm = with_start_values();
    m.initialize(0.0).unwrap();
    m.tau = Vec2::new(tau[0], tau[1]);
    m.state.q = Vec2::new(q[0], q[1]);
    m.state.qd = Vec2::new(qd[0], qd[1]);
    m.hybrid.t = t;
    m.hybrid.modes = decide_modes(&m.params, &m.state.q, &m.state.qd, &(m.tau + m.disturbance.at(t)));
    m
}

fn model_derivatives(m: &TwoLinkArm) -> [f64; 4] {
    let mut dx = [0.0; 4];
    m.derivatives(&mut dx).unwrap();
    dx
}

fn derivatives(inst: &mut Instance<TwoLinkArm>) -> [f64; 4] {
    let mut dx = [0.0; 4];
    assert_eq!(inst.get_derivatives(&mut dx), Status::Ok);
    dx
}

/// Max relative error of ∂ẋ/∂(x, τ) and ∂y/∂x against central differences, over random
/// states, in slip and in stick (joint 1 stuck) modes.
#[test]
fn jacobian_matches_central_finite_differences() {
    let unknowns =
        ["der(q[1])", "der(q[2])", "der(qd[1])", "der(qd[2])", "q[1]", "q[2]", "qd[1]", "qd[2]"].map(vr);
    let knowns = ["q[1]", "q[2]", "qd[1]", "qd[2]", "tau[1]", "tau[2]"];
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut rnd = move |a: f64, b: f64| {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        a + (b - a) * (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut worst = [0.0f64; 2];
    let mut seen = [0usize; 2];
    for k in 0..200 {
        let stuck_case = k % 2 == 1;
        let q = [rnd(-3.0, 3.0), rnd(-3.0, 3.0)];
        let (qd, tau) = if stuck_case {
            ([0.0, rnd(-3.0, 3.0)], [rnd(-0.3, 0.3), rnd(-0.5, 0.5)])
        } else {
            (
                [rnd(0.5, 3.0) * if k % 4 == 0 { 1.0 } else { -1.0 }, rnd(-3.0, 3.0)],
                [rnd(-2.0, 2.0), rnd(-2.0, 2.0)],
            )
        };
        let m = model_at(q, qd, tau, rnd(0.0, 10.0));
        let modes = m.hybrid.modes;
        if stuck_case != (modes[0] == Mode::Stuck) || (!stuck_case && modes[1] == Mode::Stuck) {
            continue; // the Coulomb law chose otherwise at this point
        }
        seen[stuck_case as usize] += 1;
        for (c, name) in knowns.iter().enumerate() {
            let mut analytic = [0.0; 8];
            m.directional_derivative(&unknowns, &[vr(name)], &[1.0], &mut analytic).unwrap();
            // central differences with the modes frozen (as in Continuous-Time Mode)
            let h = 1e-6;
            let eval = |delta: f64| -> [f64; 8] {
                let mut p = m.clone();
                let mut x = [0.0; 4];
                p.continuous_states(&mut x);
                if c < 4 {
                    x[c] += delta
                } else {
                    p.tau[c - 4] += delta
                }
                p.set_continuous_states(&x).unwrap();
                let dx = model_derivatives(&p);
                [dx[0], dx[1], dx[2], dx[3], x[0], x[1], x[2], x[3]]
            };
            let (plus, minus) = (eval(h), eval(-h));
            for r in 0..8 {
                let fd = (plus[r] - minus[r]) / (2.0 * h);
                let err = (analytic[r] - fd).abs() / fd.abs().max(analytic[r].abs()).max(1.0);
                worst[stuck_case as usize] = worst[stuck_case as usize].max(err);
                assert!(
                    err < 1e-6,
                    "{name} -> unknown {r}: analytic {} vs fd {fd} (modes {modes:?})",
                    analytic[r]
                );
            }
        }
    }
    println!(
        "Jacobian vs central differences: max relative error slip {:.1e} ({} states), stuck {:.1e} ({} states)",
        worst[0], seen[0], worst[1], seen[1]
    );
    assert!(seen[0] >= 50 && seen[1] >= 20, "{seen:?}");
}

#[test]
fn crossing_resets_the_velocity_and_the_indicators_restart_positive() {
    // joint 1 slipping backwards slowly: its velocity crosses zero
    // in Continuous-Time Mode after a kick: both joints slipping backwards
    let (mut inst, _) = reach(CT);
    inst.set_real(&[vr("tau[1]"), vr("tau[2]")], &[-2.0, -0.1]);
    inst.enter_event_mode();
    inst.new_discrete_states(&mut EventInfo::default());
    assert_eq!(inst.model().hybrid.modes[0], Mode::Slipping { direction: -1.0 });
    inst.set_real(&[vr("tau[1]"), vr("tau[2]")], &[0.0, 0.0]);
    inst.enter_continuous_time_mode();
    inst.set_continuous_states(&[0.2, 0.2, 1e-6, -0.1]); // the integrator stepped past zero
    let mut z = [0.0; 4];
    inst.get_event_indicators(&mut z);
    assert!(z[0] < 0.0, "{z:?}");
    inst.enter_event_mode();
    let mut info = EventInfo::default();
    assert_eq!(inst.new_discrete_states(&mut info), Status::Ok);
    assert!(info.values_of_continuous_states_changed && !info.new_discrete_states_needed);
    let mut x = [0.0; 4];
    inst.get_continuous_states(&mut x);
    assert_eq!(x[2], 0.0);
    inst.get_event_indicators(&mut z);
    assert!(z.iter().all(|&v| v > 0.0), "after the event every indicator is away from zero: {z:?}");
    // the arm at rest with tau = 0 and friction: stuck, derivatives exactly 0 for joint 1
    assert_eq!(inst.model().hybrid.modes[0], Mode::Stuck);
    inst.enter_continuous_time_mode();
    let dx = derivatives(&mut inst);
    assert_eq!((dx[0], dx[2]), (0.0, 0.0));
}

#[test]
fn fmu_states_round_trip_with_the_modes() {
    let mut inst = at([0.3, -0.1], [0.0, 0.4], [0.1, 0.0], 1.5);
    let snap = inst.snapshot();
    assert!(snap.model_exchange);
    let bytes = serialize(&snap);
    let back = deserialize::<TwoLinkArm>(&bytes).unwrap();
    assert_eq!(back.state, CT);
    assert_eq!(back.model.hybrid, inst.model().hybrid);
    assert_eq!(serialize(&back), bytes);
    // a later state, then restore: bitwise the same derivatives
    let d0 = derivatives(&mut inst);
    inst.set_continuous_states(&[1.0, 1.0, 1.0, 1.0]);
    inst.enter_event_mode();
    inst.new_discrete_states(&mut EventInfo::default());
    assert_eq!(inst.restore(&back), Status::Ok);
    assert_eq!(derivatives(&mut inst).map(f64::to_bits), d0.map(f64::to_bits));
    // an ME state into a CS instance (and back) is refused
    let (mut c, _) = cs();
    assert_eq!(c.restore(&back), Status::Error);
    let (mut m, _) = me();
    let cs_snap = cs().0.snapshot();
    assert_eq!(m.restore(&cs_snap), Status::Error);
    // a corrupted mode code or time is refused (the checksum recomputed)
    for (slot, value) in [(1, 3.0), (2, 0.5), (0, f64::NAN)] {
        let err = deserialize::<TwoLinkArm>(&with_discrete_slot(&bytes, slot, value)).err();
        assert!(err.is_some(), "discrete slot {slot} = {value} accepted");
    }
    assert!(deserialize::<TwoLinkArm>(&with_discrete_slot(&bytes, 1, 1.0)).is_ok());
}

/// Serialized TwoLinkArm bytes with one of the three discrete-state slots (the last before the
/// checksum) replaced and the checksum (FNV-1a) recomputed.
fn with_discrete_slot(bytes: &[u8], slot: usize, value: f64) -> Vec<u8> {
    let mut out = bytes[..bytes.len() - 8].to_vec();
    let at = out.len() - 8 * (3 - slot);
    out[at..at + 8].copy_from_slice(&value.to_le_bytes());
    let check =
        out.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3));
    out.extend_from_slice(&check.to_le_bytes());
    out
}

/// In Model Exchange the encoder output follows the continuous state: q quantized to the
/// encoder's resolution (no noise: Model Exchange has no sample instants).
#[test]
fn model_exchange_q_meas_is_the_quantized_state() {
    let mut arm: TwoLinkArm = with_start_values();
    arm.encoder.counts = 4096;
    arm.encoder.noise_std = Vec2::new(1e-3, 1e-3); // ignored in ME
    let x = [0.123456, -0.654321, 1.0, -2.0];
    arm.set_continuous_states(&x).unwrap();
    let delta = 2.0 * std::f64::consts::PI / 4096.0;
    for (measured, q) in arm.q_meas.iter().zip(x) {
        assert_eq!(measured.to_bits(), ((q / delta).round() * delta).to_bits());
    }
    arm.encoder.counts = 0;
    arm.set_continuous_states(&x).unwrap();
    assert_eq!((arm.q_meas[0], arm.q_meas[1]), (x[0], x[1]));
}
