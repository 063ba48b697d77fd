//! The FMI 3.0 face of the one instance, driven from Rust: state-table spot checks with FMI 3.0
//! names in the log, arrays (nValues), `time`, FMU-state round trips, an FMI 3.0 Co-Simulation
//! loop of OFTC + arm against the FMI 2.0 one (bitwise), Scheduled Execution against
//! Co-Simulation at 1 ms (bitwise), and Model Exchange's partial derivatives against finite
//! differences. Value references come from the declaration's FMI 3.0 view, never literals.

use std::sync::{Arc, Mutex};

use robot_arm_fmu::fmi::fmi3::function::Fmi3Function as F3;
use robot_arm_fmu::fmi::fmi3::variables::{
    SAMPLE_CLOCK_NAME, TIME_VALUE_REFERENCE, fmi3_variables, sample_clock_value_reference,
};
use robot_arm_fmu::fmi::fmu_state::serialize;
use robot_arm_fmu::fmi::instance::fmi3::IntervalQualifier;
use robot_arm_fmu::fmi::instance::fmi3_model_exchange::DiscreteStatesUpdate;
use robot_arm_fmu::fmi::instance::{Instance, Interface, Log};
use robot_arm_fmu::fmi::model::{Model, value_reference};
use robot_arm_fmu::fmi::status::{State, Status};
use robot_arm_fmu::models::{FidcController, OftcController, TrajectoryGenerator, TwoLinkArm};

type Messages = Arc<Mutex<Vec<String>>>;

fn logger() -> (Log, Messages) {
    let messages: Messages = Arc::default();
    let sink = messages.clone();
    (Box::new(move |_, _, message| sink.lock().unwrap().push(message.to_string())), messages)
}

fn last(messages: &Messages) -> String {
    messages.lock().unwrap().last().cloned().unwrap_or_default()
}

/// An FMI 3.0 instance of `interface` with logging on.
fn fmi3<M: Model>(interface: Interface) -> (Instance<M>, Messages) {
    let (log, messages) = logger();
    (Instance::new_fmi3(log, true, interface).expect("the model has the interface"), messages)
}

/// The FMI 3.0 value reference and length of the variable `name`.
fn vr3<M: Model>(name: &str) -> (u32, usize) {
    let v = fmi3_variables::<M>().into_iter().find(|v| v.name == name).unwrap_or_else(|| panic!("{name}"));
    (v.value_reference, v.len())
}

/// The FMI 2.0 Real value reference of the declared variable `name`.
fn vr2<M: Model>(name: &str) -> u32 {
    let i = M::VARIABLES.iter().position(|v| v.name == name).unwrap_or_else(|| panic!("{name}"));
    value_reference(M::VARIABLES, i)
}

fn initialized<M: Model>(inst: &mut Instance<M>, interface_state: State) {
    assert_eq!(inst.enter_initialization_mode_fmi3(None, 0.0, None), Status::Ok);
    assert_eq!(inst.exit_initialization_mode(), Status::Ok);
    assert_eq!(inst.state(), interface_state);
}

#[test]
fn calls_out_of_state_are_refused_with_fmi3_names() {
    let (mut arm, messages) = fmi3::<TwoLinkArm>(Interface::CoSimulation);
    assert_eq!(arm.do_step_fmi3(0.0, 1e-3).0, Status::Error);
    assert_eq!(
        last(&messages),
        "fmi3DoStep: illegal call sequence: not allowed in state Instantiated (only in Step Mode)"
    );
    // Error resumes from nothing but Reset or an FMU state.
    assert_eq!(arm.reset(), Status::Ok);
    initialized(&mut arm, State::StepComplete);
    assert_eq!(arm.foreign(F3::EnterStepMode), Status::Error);
    assert_eq!(
        last(&messages),
        "fmi3EnterStepMode: illegal call sequence: not allowed in state Step Mode (only in Event Mode, which this instance never enters)"
    );
    arm.reset();
    initialized(&mut arm, State::StepComplete);
    assert_eq!(arm.set_time(0.5), Status::Error);
    assert_eq!(
        last(&messages),
        "fmi3SetTime: fmi3SetTime is a Model Exchange function; this instance was instantiated with fmi3InstantiateCoSimulation"
    );
    arm.reset();
    assert_eq!(arm.refuse(F3::GetNumberOfVariableDependencies), Status::Error);
    assert!(last(&messages).contains("providesPerElementDependencies is false"), "{}", last(&messages));
}

#[test]
fn values_are_readable_in_instantiated_and_time_reads_the_time() {
    let (mut arm, _) = fmi3::<TwoLinkArm>(Interface::CoSimulation);
    let (q, n) = vr3::<TwoLinkArm>("q0");
    let mut q0 = vec![f64::NAN; n];
    assert_eq!(arm.get_float64(&[q], &mut q0), Status::Ok);
    assert!(q0.iter().all(|x| x.is_finite()));
    assert_eq!(arm.enter_initialization_mode_fmi3(Some(1e-6), 0.25, Some(1.0)), Status::Ok);
    arm.exit_initialization_mode();
    for _ in 0..4 {
        let t = time(&mut arm);
        assert_eq!(arm.do_step_fmi3(t, 1e-3).0, Status::Ok);
    }
    assert_eq!(time(&mut arm), 0.25 + 1e-3 + 1e-3 + 1e-3 + 1e-3);
    assert_eq!(arm.set_float64(&[TIME_VALUE_REFERENCE], &[0.0]), Status::Error);
}

fn time<M: Model>(inst: &mut Instance<M>) -> f64 {
    let mut t = [f64::NAN];
    assert_eq!(inst.get_float64(&[TIME_VALUE_REFERENCE], &mut t), Status::Ok);
    t[0]
}

#[test]
fn arrays_need_exactly_their_number_of_values_and_change_nothing_otherwise() {
    let (mut ctl, messages) = fmi3::<FidcController>(Interface::CoSimulation);
    let (q_ref, n) = vr3::<FidcController>("q_ref");
    let (alpha, _) = vr3::<FidcController>("alpha1");
    assert_eq!(n, 2);
    initialized(&mut ctl, State::StepComplete);
    assert_eq!(ctl.set_float64(&[q_ref, alpha], &[0.1, 0.2]), Status::Error);
    assert_eq!(last(&messages), "fmi3SetFloat64: nValues = 2, but the 2 value references hold 3 values");
    let bytes = serialize(&ctl.snapshot());
    ctl.reset();
    initialized(&mut ctl, State::StepComplete);
    assert_eq!(ctl.set_float64(&[q_ref], &[0.1, f64::NAN]), Status::Error);
    assert!(last(&messages).contains("\"q_ref[2]\" = NaN is not finite"), "{}", last(&messages));
    assert_eq!(serialize(&ctl.snapshot()), bytes, "the first element was not applied");
    ctl.reset();
    initialized(&mut ctl, State::StepComplete);
    assert_eq!(ctl.set_float64(&[q_ref], &[0.1, 0.2]), Status::Ok);
    let mut read = [0.0; 2];
    assert_eq!(ctl.get_float64(&[q_ref], &mut read), Status::Ok);
    assert_eq!(read, [0.1, 0.2]);
    let mut wrong = [0i32; 2];
    assert_eq!(ctl.get_int32(&[q_ref], &mut wrong), Status::Error);
    assert!(last(&messages).contains("(\"q_ref\") is a Float64 variable, not Int32"), "{}", last(&messages));
    ctl.reset();
    assert_eq!(ctl.absent_type(F3::GetFloat32, "Float32", &[q_ref], 2), Status::Error);
    assert!(last(&messages).contains("this FMU has no Float32 variables"), "{}", last(&messages));
}

/// The arm driven by OFTC for `steps` steps of `h`, through FMI 2.0 (`fmi3` false) or FMI 3.0
/// instances: every output of both FMUs after every step, as bits.
fn closed_loop(fmi3_api: bool, steps: usize, h: f64) -> Vec<u64> {
    let mut trace = Vec::new();
    if fmi3_api {
        let (mut arm, _) = fmi3::<TwoLinkArm>(Interface::CoSimulation);
        let (mut ctl, _) = fmi3::<OftcController>(Interface::CoSimulation);
        initialized(&mut arm, State::StepComplete);
        initialized(&mut ctl, State::StepComplete);
        let [(q, _), (qd, _), (tau_in, _)] = ["q", "qd", "tau"].map(vr3::<TwoLinkArm>);
        let [(q_in, _), (q_ref, _), (tau, _)] = ["q", "q_ref", "tau"].map(vr3::<OftcController>);
        let (mut qv, mut qdv, mut tv) = ([0.0; 2], [0.0; 2], [0.0; 2]);
        for k in 0..steps {
            let t = k as f64 * h;
            arm.get_float64(&[q], &mut qv);
            arm.get_float64(&[qd], &mut qdv);
            assert_eq!(
                ctl.set_float64(&[q_in, q_ref], &[qv[0], qv[1], reference(t), -reference(t)]),
                Status::Ok
            );
            assert_eq!(ctl.do_step_fmi3(t, h).0, Status::Ok);
            ctl.get_float64(&[tau], &mut tv);
            assert_eq!(arm.set_float64(&[tau_in], &tv), Status::Ok);
            assert_eq!(arm.do_step_fmi3(t, h).0, Status::Ok);
            trace.extend(qv.iter().chain(&qdv).chain(&tv).map(|x| x.to_bits()));
        }
    } else {
        let (log, _) = logger();
        let mut arm = Instance::<TwoLinkArm>::new(log, false);
        let (log, _) = logger();
        let mut ctl = Instance::<OftcController>::new(log, false);
        for inst_setup in [arm.setup_experiment(0.0, None), ctl.setup_experiment(0.0, None)] {
            assert_eq!(inst_setup, Status::Ok);
        }
        assert_eq!(arm.enter_initialization_mode(), Status::Ok);
        assert_eq!(arm.exit_initialization_mode(), Status::Ok);
        assert_eq!(ctl.enter_initialization_mode(), Status::Ok);
        assert_eq!(ctl.exit_initialization_mode(), Status::Ok);
        let arm_out = ["q[1]", "q[2]", "qd[1]", "qd[2]"].map(vr2::<TwoLinkArm>);
        let arm_in = ["tau[1]", "tau[2]"].map(vr2::<TwoLinkArm>);
        let ctl_in = ["q[1]", "q[2]", "q_ref[1]", "q_ref[2]"].map(vr2::<OftcController>);
        let ctl_out = ["tau[1]", "tau[2]"].map(vr2::<OftcController>);
        let (mut y, mut tv) = ([0.0; 4], [0.0; 2]);
        for k in 0..steps {
            let t = k as f64 * h;
            arm.get_real(&arm_out, &mut y);
            assert_eq!(ctl.set_real(&ctl_in, &[y[0], y[1], reference(t), -reference(t)]), Status::Ok);
            assert_eq!(ctl.do_step(t, h), Status::Ok);
            ctl.get_real(&ctl_out, &mut tv);
            assert_eq!(arm.set_real(&arm_in, &tv), Status::Ok);
            assert_eq!(arm.do_step(t, h), Status::Ok);
            trace.extend(y.iter().chain(&tv).map(|x| x.to_bits()));
        }
    }
    trace
}

fn reference(t: f64) -> f64 {
    0.3 * robot_arm_fmu::math::sin(2.0 * t)
}

#[test]
fn an_fmi3_co_simulation_loop_gives_the_fmi2_bits() {
    let (fmi2, fmi3_bits) = (closed_loop(false, 2000, 1e-4), closed_loop(true, 2000, 1e-4));
    assert_eq!(fmi2.len(), 2000 * 6);
    assert!(fmi2.iter().any(|&b| f64::from_bits(b).abs() > 1e-3), "the loop moves");
    assert!(fmi2 == fmi3_bits, "FMI 3.0 and FMI 2.0 loops differ");
}

/// τ after each of `ticks` activations of an SE instance (or DoSteps of a CS instance on the
/// grid k T, as a master steps it), with the same inputs before each.
fn controller_tau<M: Model>(interface: Interface, ticks: usize) -> Vec<u64> {
    let (mut ctl, messages) = fmi3::<M>(interface);
    let state = if interface == Interface::ScheduledExecution {
        State::ClockActivationMode
    } else {
        State::StepComplete
    };
    initialized(&mut ctl, state);
    let interval = M::SCHEDULED_EXECUTION.expect("a sampled controller").interval;
    let [(q, _), (q_ref, _), (tau, _)] = ["q", "q_ref", "tau"].map(vr3::<M>);
    let clock = sample_clock_value_reference::<M>();
    let mut out = Vec::new();
    for k in 0..ticks {
        let (t, next) = (k as f64 * interval, (k + 1) as f64 * interval);
        let x = reference(t);
        assert_eq!(ctl.set_float64(&[q, q_ref], &[0.5 * x, 0.1, x, -x]), Status::Ok);
        let status = match interface {
            Interface::ScheduledExecution => ctl.activate_model_partition(clock, t),
            _ => ctl.do_step_fmi3(t, next - t).0,
        };
        assert_eq!(status, Status::Ok, "{}", last(&messages));
        let mut tv = [0.0; 2];
        assert_eq!(ctl.get_float64(&[tau], &mut tv), Status::Ok);
        out.extend(tv.map(f64::to_bits));
    }
    out
}

#[test]
fn scheduled_execution_tau_at_each_tick_is_co_simulation_tau_at_its_interval() {
    for (se, cs) in [
        (
            controller_tau::<OftcController>(Interface::ScheduledExecution, 500),
            controller_tau::<OftcController>(Interface::CoSimulation, 500),
        ),
        (
            controller_tau::<FidcController>(Interface::ScheduledExecution, 500),
            controller_tau::<FidcController>(Interface::CoSimulation, 500),
        ),
    ] {
        assert!(se.iter().any(|&b| b != 0));
        assert!(se == cs, "SE and CS tau differ");
    }
}

#[test]
fn an_activation_off_the_tick_grid_is_refused_and_changes_nothing() {
    let (mut ctl, messages) = fmi3::<OftcController>(Interface::ScheduledExecution);
    initialized(&mut ctl, State::ClockActivationMode);
    let clock = sample_clock_value_reference::<OftcController>();
    assert_eq!(ctl.activate_model_partition(clock, 0.0), Status::Ok);
    let before = serialize(&ctl.snapshot());
    assert_eq!(ctl.activate_model_partition(clock, 1.5e-3), Status::Error);
    assert!(last(&messages).starts_with("fmi3ActivateModelPartition: activationTime"), "{}", last(&messages));
    assert_eq!(serialize(&ctl.snapshot()), before);
    let snapshot = ctl.snapshot();
    assert_eq!(ctl.restore(&snapshot), Status::Ok);
    assert_eq!(ctl.activate_model_partition(clock + 1, 1e-3), Status::Error);
    assert!(
        last(&messages).contains(&format!("the only Clock is \"{SAMPLE_CLOCK_NAME}\"")),
        "{}",
        last(&messages)
    );
    ctl.restore(&snapshot);
    assert_eq!(ctl.activate_model_partition(clock, 1e-3), Status::Ok);
    let (mut interval, mut qualifier) = ([0.0], [IntervalQualifier::Unchanged]);
    assert_eq!(ctl.get_interval_decimal(&[clock], &mut interval, &mut qualifier), Status::Ok);
    assert_eq!(interval, [1e-3]);
    assert_eq!(ctl.do_step_fmi3(2e-3, 1e-3).0, Status::Error);
    assert!(last(&messages).contains(
        "Co-Simulation function; this instance was instantiated with fmi3InstantiateScheduledExecution"
    ));
}

#[test]
fn the_interval_is_reported_changed_once_per_instance_and_fractions_are_refused() {
    let (mut ctl, messages) = fmi3::<FidcController>(Interface::ScheduledExecution);
    let clock = sample_clock_value_reference::<FidcController>();
    let read = |ctl: &mut Instance<FidcController>| {
        let (mut interval, mut qualifier) = ([0.0], [IntervalQualifier::Unchanged]);
        assert_eq!(ctl.get_interval_decimal(&[clock], &mut interval, &mut qualifier), Status::Ok);
        assert_eq!(interval, [1e-3]);
        qualifier[0]
    };
    assert_eq!(ctl.enter_initialization_mode_fmi3(None, 0.0, None), Status::Ok);
    let bytes = serialize(&ctl.snapshot());
    assert_eq!(read(&mut ctl), IntervalQualifier::Changed);
    assert_eq!(read(&mut ctl), IntervalQualifier::Unchanged);
    // What the importer was told is not part of the FMU state.
    assert_eq!(serialize(&ctl.snapshot()), bytes);
    for function in [F3::GetIntervalFraction, F3::GetShiftFraction] {
        assert_eq!(ctl.clock_fraction(function, &[clock]), Status::Error);
        let expected = format!(
            "{}: the clock \"{SAMPLE_CLOCK_NAME}\" does not support fractions (supportsFraction is false)",
            function.name()
        );
        assert_eq!(last(&messages), expected);
        assert_eq!(serialize(&ctl.snapshot()), bytes);
        let snapshot = ctl.snapshot();
        assert_eq!(ctl.restore(&snapshot), Status::Ok);
    }
    assert_eq!(ctl.exit_initialization_mode(), Status::Ok);
    assert_eq!(read(&mut ctl), IntervalQualifier::Unchanged);
    ctl.reset();
    assert_eq!(ctl.enter_initialization_mode_fmi3(None, 0.0, None), Status::Ok);
    assert_eq!(read(&mut ctl), IntervalQualifier::Changed, "fmi3Reset: reported anew");
}

#[test]
fn a_defined_tolerance_must_be_finite_and_positive() {
    let (mut arm, messages) = fmi3::<TwoLinkArm>(Interface::CoSimulation);
    let bytes = serialize(&arm.snapshot());
    for tolerance in [f64::NAN, 0.0, -1e-6, f64::INFINITY] {
        assert_eq!(arm.enter_initialization_mode_fmi3(Some(tolerance), 0.0, None), Status::Error);
        assert!(last(&messages).starts_with("fmi3EnterInitializationMode: tolerance"), "{}", last(&messages));
        assert_eq!(serialize(&arm.snapshot()), bytes, "tolerance {tolerance}");
        let snapshot = arm.snapshot();
        assert_eq!(arm.restore(&snapshot), Status::Ok);
        assert_eq!(arm.state(), State::Instantiated);
    }
    assert_eq!(arm.enter_initialization_mode_fmi3(Some(1e-6), 0.0, None), Status::Ok);
}

#[test]
fn a_refused_read_in_initialization_mode_computes_nothing() {
    let (mut arm, messages) = fmi3::<TwoLinkArm>(Interface::CoSimulation);
    let ((q, n), (q0, _)) = (vr3::<TwoLinkArm>("q"), vr3::<TwoLinkArm>("q0"));
    assert_eq!(arm.enter_initialization_mode_fmi3(None, 0.0, None), Status::Ok);
    assert_eq!(arm.set_float64(&[q0], &[0.3, 0.1]), Status::Ok);
    let bytes = serialize(&arm.snapshot());
    assert_eq!(arm.get_float64(&[q], &mut vec![0.0; n - 1]), Status::Error);
    assert!(last(&messages).starts_with("fmi3GetFloat64: nValues"), "{}", last(&messages));
    assert_eq!(serialize(&arm.snapshot()), bytes);
    let snapshot = arm.snapshot();
    arm.restore(&snapshot);
    let mut read = vec![0.0; n];
    assert_eq!(arm.get_float64(&[q], &mut read), Status::Ok);
    assert_eq!(read, [0.3, 0.1]);
    assert_ne!(serialize(&arm.snapshot()), bytes, "the accepted read computed the initial outputs");

    // FMI 2.0's getters check their references first too.
    let (log, _) = logger();
    let mut arm2 = Instance::<TwoLinkArm>::new(log, true);
    assert_eq!(arm2.setup_experiment(0.0, None), Status::Ok);
    assert_eq!(arm2.enter_initialization_mode(), Status::Ok);
    assert_eq!(arm2.set_real(&[vr2::<TwoLinkArm>("q0[1]")], &[0.3]), Status::Ok);
    let bytes = serialize(&arm2.snapshot());
    let unknown = u32::MAX;
    assert_eq!(arm2.get_real(&[vr2::<TwoLinkArm>("q[1]"), unknown], &mut [0.0; 2]), Status::Error);
    assert_eq!(arm2.get_integer(&[unknown], &mut [0]), Status::Error);
    assert_eq!(arm2.get_boolean(&[unknown], &mut [0]), Status::Error);
    assert_eq!(serialize(&arm2.snapshot()), bytes);
}

#[test]
fn models_without_an_interface_have_no_instance_of_it() {
    let (log, _) = logger();
    let refused = Instance::<TrajectoryGenerator>::new_fmi3(log, true, Interface::ScheduledExecution);
    assert_eq!(refused.err().as_deref(), Some("TrajectoryGenerator has no Scheduled Execution interface"));
    let (log, _) = logger();
    assert!(Instance::<OftcController>::new_fmi3(log, true, Interface::ModelExchange).is_err());
}

#[test]
fn fmu_states_round_trip_bitwise_and_refuse_the_other_interface() {
    let (mut arm, _) = fmi3::<TwoLinkArm>(Interface::CoSimulation);
    initialized(&mut arm, State::StepComplete);
    let (tau, _) = vr3::<TwoLinkArm>("tau");
    let (q, _) = vr3::<TwoLinkArm>("q");
    arm.set_float64(&[tau], &[0.4, -0.2]);
    let run = |arm: &mut Instance<TwoLinkArm>| {
        let mut t = time(arm);
        for _ in 0..50 {
            assert_eq!(arm.do_step_fmi3(t, 1e-3).0, Status::Ok);
            t += 1e-3;
        }
        let mut out = [0.0; 2];
        arm.get_float64(&[q], &mut out);
        out.map(f64::to_bits)
    };
    let bytes = serialize(&arm.snapshot());
    let first = run(&mut arm);
    let Ok(restored) = arm.deserialize(&bytes) else { panic!("its own bytes are refused") };
    assert_eq!(arm.restore(&restored), Status::Ok);
    assert_eq!(run(&mut arm), first);
    let (mut se, messages) = fmi3::<OftcController>(Interface::ScheduledExecution);
    let (mut cs, _) = fmi3::<OftcController>(Interface::CoSimulation);
    initialized(&mut cs, State::StepComplete);
    assert_eq!(se.restore(&cs.snapshot()), Status::Error);
    assert!(last(&messages).contains("of a Co-Simulation instance, this is a Scheduled Execution instance"));
}

#[test]
fn model_exchange_partial_derivatives_match_finite_differences() {
    let (mut arm, messages) = fmi3::<TwoLinkArm>(Interface::ModelExchange);
    initialized(&mut arm, State::EventMode);
    let mut update = DiscreteStatesUpdate::default();
    assert_eq!(arm.update_discrete_states(&mut update), Status::Ok);
    assert!(!update.discrete_states_need_update);
    arm.enter_continuous_time_mode();
    let [(q, _), (qd, _), (tau, _), (der_qd, n)] = ["q", "qd", "tau", "der(qd)"].map(vr3::<TwoLinkArm>);
    arm.set_float64(&[tau], &[0.3, -0.1]);
    let x = [0.2, -0.4, 0.7, 0.3];
    assert_eq!(arm.set_continuous_states(&x), Status::Ok);
    let (unknowns, knowns) = ([der_qd], [q, qd, tau]);
    let seed = [1.0, 0.5, -0.25, 0.125, 2.0, -1.0];
    let mut jv = vec![0.0; n];
    assert_eq!(
        arm.get_directional_derivative_fmi3(&unknowns, &knowns, &seed, &mut jv),
        Status::Ok,
        "{}",
        last(&messages)
    );
    // Central difference of der(qd) along the seed (states and inputs moved together).
    let eps = 1e-6;
    let mut at = |sign: f64| {
        let xs: Vec<f64> = x.iter().zip(&seed[..4]).map(|(x, s)| x + sign * eps * s).collect();
        arm.set_continuous_states(&xs);
        arm.set_float64(&[tau], &[0.3 + sign * eps * seed[4], -0.1 + sign * eps * seed[5]]);
        let mut out = vec![0.0; n];
        arm.get_float64(&[der_qd], &mut out);
        out
    };
    let (plus, minus) = (at(1.0), at(-1.0));
    for i in 0..n {
        let fd = (plus[i] - minus[i]) / (2.0 * eps);
        assert!(
            (fd - jv[i]).abs() < 1e-5 * (1.0 + fd.abs()),
            "row {i}: J v = {}, finite difference {fd}",
            jv[i]
        );
    }
    // Adjoint: wᵀ (J v) = (Jᵀ w)ᵀ v.
    let w = [0.7, -1.3];
    let mut jtw = vec![0.0; seed.len()];
    assert_eq!(
        arm.get_adjoint_derivative(&unknowns, &knowns, &w, &mut jtw),
        Status::Ok,
        "{}",
        last(&messages)
    );
    let lhs: f64 = w.iter().zip(&jv).map(|(a, b)| a * b).sum();
    let rhs: f64 = jtw.iter().zip(&seed).map(|(a, b)| a * b).sum();
    assert!((lhs - rhs).abs() < 1e-12 * (1.0 + lhs.abs()), "{lhs} vs {rhs}");
    assert_eq!(arm.get_adjoint_derivative(&unknowns, &knowns, &w[..1], &mut jtw), Status::Error);
    assert_eq!(last(&messages), "fmi3GetAdjointDerivative: nSeed = 1, but the unknowns hold 2 values");
}
