//! Law 2 (preset `sampled_1ms`) in a closed loop with the arm at 1 ms under both masters'
//! timings: the timing detector's decision over time, and the identification's disturbance bias.

use robot_arm_fmu::control::sampled::{DELAY_AUTO, N_ARM, Theta, params_theta, regressor};
use robot_arm_fmu::dynamics::{ArmParameters, ArmState, Disturbance, Vec2, integrate_arm};
use robot_arm_fmu::fmi::model::{Access, Model, with_start_values};
use robot_arm_fmu::models::OftcController;
use robot_arm_fmu::models::trajectory_generator::paper_reference;

const H: f64 = 1e-3;
/// Length of the identification runs (s).
const SECONDS: f64 = 4.0;

/// OftcController with the shipped preset `sampled_1ms` applied.
fn preset_controller() -> OftcController {
    let path = format!("{}/fmu/oftc_controller/presets/sampled_1ms.ssv", env!("CARGO_MANIFEST_DIR"));
    let ssv = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let mut m: OftcController = with_start_values();
    for chunk in ssv.split("<ssv:Parameter name=\"").skip(1) {
        let (name, rest) = chunk.split_once('"').expect("a quoted name");
        let value = rest.split_once("value=\"").and_then(|(_, v)| v.split_once('"')).expect("a value").0;
        let var = OftcController::VARIABLES.iter().find(|v| v.name == name).expect("a declared variable");
        match var.access {
            Access::Real { set: Some(set), .. } => set(&mut m, value.parse().unwrap()),
            Access::Integer { set: Some(set), .. } => set(&mut m, value.parse().unwrap()),
            _ => panic!("{name} is not a settable Real or Integer"),
        }
    }
    m
}

/// What one closed-loop run records per step.
struct Run {
    /// The detector's active hypothesis (true = Jacobi) after each step.
    delayed: Vec<bool>,
    /// The arm's estimated parameters at the end.
    theta_end: [f64; N_ARM],
    /// The estimated disturbance amplitudes (a1, b1, a2, b2) at the end.
    disturbance_end: [f64; 4],
    /// RMS tracking error over 2 s..end per joint.
    rms_e: [f64; 2],
}

/// `seconds` of the loop on the TRUE plant with `disturbance`: under Gauss–Seidel the arm
/// steps with the torque the controller has just computed from q(t_k); under Jacobi with the
/// one it output a step earlier.
fn closed_loop(m: &mut OftcController, jacobi: bool, disturbance: &Disturbance, seconds: f64) -> Run {
    let mut s = ArmState::new(Vec2::new(0.2, 0.2), Vec2::zeros());
    m.q = s.q;
    m.reference = paper_reference(0.0);
    m.initialize(0.0).unwrap();
    let n = (seconds / H).round() as usize;
    let (mut delayed, mut sq, mut count) = (Vec::with_capacity(n), [0.0; 2], 0.0);
    for k in 0..n {
        let t = k as f64 * H;
        let on_its_way = m.tau;
        m.q = s.q;
        m.reference = paper_reference(t);
        m.do_step(t, H).unwrap();
        delayed.push(m.sampled.timing.delayed);
        let tau = if jacobi { on_its_way } else { m.tau };
        s = integrate_arm(&ArmParameters::TRUE, disturbance, &s, &tau, t, H, H).unwrap();
        if t + H >= 2.0 {
            let e = s.q - paper_reference(t + H).q;
            (sq[0], sq[1], count) = (sq[0] + e[0] * e[0], sq[1] + e[1] * e[1], count + 1.0);
        }
    }
    let mut theta_end = [0.0; N_ARM];
    theta_end.copy_from_slice(&m.sampled.theta.as_slice()[..N_ARM]);
    let mut disturbance_end = [0.0; 4];
    disturbance_end.copy_from_slice(&m.sampled.theta.as_slice()[N_ARM..]);
    Run { delayed, theta_end, disturbance_end, rms_e: [(sq[0] / count).sqrt(), (sq[1] / count).sqrt()] }
}

/// Switches of the active hypothesis, and the time of the first.
fn switches(delayed: &[bool]) -> (usize, Option<f64>) {
    let at: Vec<usize> = (1..delayed.len()).filter(|&k| delayed[k] != delayed[k - 1]).collect();
    (at.len(), at.first().map(|&k| k as f64 * H))
}

#[test]
fn the_preset_detects_each_masters_timing_once_and_for_good() {
    let mut m = preset_controller();
    assert_eq!(m.sampled_gains.delay_steps, DELAY_AUTO, "the preset is not automatic");
    let deadline = m.sampled_gains.decision_deadline();
    let gs = closed_loop(&mut m, false, &Disturbance::PAPER, 3.0);
    assert_eq!(switches(&gs.delayed), (0, None), "Gauss–Seidel is not kept");
    assert!(!gs.delayed.last().unwrap());
    let jac = closed_loop(&mut preset_controller(), true, &Disturbance::PAPER, 3.0);
    let (n, first) = switches(&jac.delayed);
    assert_eq!(n, 1, "Jacobi: {n} switches");
    let first = first.unwrap();
    assert!(first < deadline, "Jacobi detected at {first} s, after the start-up phase ({deadline} s)");
    assert!(*jac.delayed.last().unwrap());
    println!("Jacobi detected at {first:.3} s; Gauss–Seidel kept; deadline {deadline} s");
}

#[test]
fn a_forced_hypothesis_is_kept() {
    for (forced, jacobi) in [(0, true), (1, false)] {
        let mut m = preset_controller();
        m.sampled_gains.delay_steps = forced;
        let r = closed_loop(&mut m, jacobi, &Disturbance::PAPER, 1.0);
        assert!(r.delayed.iter().all(|&d| d == (forced == 1)), "delay_steps = {forced}");
    }
}

/// The RMS torque error (N·m, worse joint) of the estimated arm model against TRUE's along the
/// paper's reference: |Y(q_d, q̇_d, q̈_d) (θ̂ − θ)| over 0–5 s.
fn torque_error(theta: &[f64; N_ARM]) -> f64 {
    let truth = params_theta(&ArmParameters::TRUE, 1.0);
    let mut err = Theta::zeros();
    err.as_mut_slice()[..N_ARM].copy_from_slice(theta);
    err -= truth;
    let mut sq = Vec2::zeros();
    let n = 5000;
    for k in 0..n {
        let r = paper_reference(k as f64 * H);
        let e = regressor(r.q[1], &r.qd, &r.qdd, (0.0, 0.0)) * err;
        sq += e.component_mul(&e);
    }
    (sq / n as f64).map(f64::sqrt).max()
}

#[test]
fn the_disturbance_is_identified_and_the_arm_estimate_improves() {
    let strong = Disturbance { amplitude: Vec2::new(1.0, 0.5), ..Disturbance::PAPER };
    let run = |omega: f64, d: &Disturbance| {
        let mut m = preset_controller();
        m.adapt.disturbance_omega = omega;
        closed_loop(&mut m, false, d, SECONDS)
    };
    let clean = torque_error(&run(0.0, &Disturbance::NONE).theta_end);
    let biased = torque_error(&run(0.0, &strong).theta_end);
    let with_model = run(strong.frequency, &strong);
    let modelled = torque_error(&with_model.theta_end);
    // the estimated sinusoid is the disturbance through the identification filter H (gain
    // |H(iω_d)| = (1 + (ω_d/ω_f)²)^(−3/2))
    let m = preset_controller();
    let gain = (1.0 + (strong.frequency / m.adapt.omega_f).powi(2)).powf(-1.5);
    let d = with_model.disturbance_end;
    for (i, (a, b)) in [(d[0], d[1]), (d[2], d[3])].into_iter().enumerate() {
        let want = gain * strong.amplitude[i];
        assert!(((a * a + b * b).sqrt() / want - 1.0).abs() < 0.2, "joint {i}: ({a}, {b}) against {want}");
    }
    println!(
        "RMS torque error of the estimated model (N.m): no disturbance {clean:.3}, x5 unmodelled {biased:.3}, modelled {modelled:.3}"
    );
    // measured over 4 s: 0.118 / 0.216 / 0.193 N·m (what is left is the different motion the
    // disturbance causes, not a bias: the sinusoid itself is identified)
    assert!(biased > 1.08 * modelled, "unmodelled {biased} vs modelled {modelled}");
}

#[test]
#[ignore]
fn scratch_scores() {
    for jacobi in [false, true] {
        let mut m = preset_controller();
        let mut s = ArmState::new(Vec2::new(0.2, 0.2), Vec2::zeros());
        m.q = s.q;
        m.reference = paper_reference(0.0);
        m.initialize(0.0).unwrap();
        for k in 0..3000 {
            let t = k as f64 * H;
            let on_its_way = m.tau;
            m.q = s.q;
            m.reference = paper_reference(t);
            m.do_step(t, H).unwrap();
            let tau = if jacobi { on_its_way } else { m.tau };
            s = integrate_arm(&ArmParameters::TRUE, &Disturbance::PAPER, &s, &tau, t, H, H).unwrap();
            if k % 100 == 0 {
                let d = m.sampled.timing;
                println!(
                    "{jacobi} {t:.2} z {:.2} delayed {} decided {} tau {:.3} {:.3} th {:?}",
                    d.z(),
                    d.delayed,
                    d.decided,
                    m.tau[0],
                    m.tau[1],
                    &m.sampled.theta.as_slice()[..8]
                );
            }
        }
    }
}

#[test]
#[ignore]
fn scratch_rms() {
    for jacobi in [false, true] {
        for (forced, lead) in [(DELAY_AUTO, 0.5), (0, 0.0), (1, 0.0)] {
            let mut m = preset_controller();
            m.sampled_gains.delay_steps = forced;
            m.sampled_gains.lead = lead;
            let r = closed_loop(&mut m, jacobi, &Disturbance::PAPER, 10.0);
            println!(
                "delayed {} jacobi {jacobi} lead {lead}: rms {:.3e} {:.3e}  x fidc {:.2} {:.2}",
                r.delayed.last().unwrap(),
                r.rms_e[0],
                r.rms_e[1],
                r.rms_e[0] / 2.52e-3,
                r.rms_e[1] / 7.04e-3
            );
        }
    }
}
