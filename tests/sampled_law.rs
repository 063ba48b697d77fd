//! Law 2 (preset `sampled_1ms`) in a closed loop with the arm at 1 ms under both masters'
//! timings: the timing detector's decision over time, and the identification's disturbance bias.

use robot_arm_fmu::control::sampled::{
    AdaptOptions, Cov, DELAY_AUTO, IdFilter, N_ARM, ParameterBox, SampledGains, Theta, params_theta,
    regressor, rls_update, sampled_torque,
};
use robot_arm_fmu::control::{OftcOptions, Reference};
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

/// `seconds` of the loop on the TRUE plant with `disturbance`: under Gauss–Seidel the arm
/// steps with the torque the controller has just computed from q(t_k); under Jacobi with the
/// one it output a step earlier. Returns the detector's active hypothesis (true = Jacobi) after
/// each step.
fn closed_loop(m: &mut OftcController, jacobi: bool, disturbance: &Disturbance, seconds: f64) -> Vec<bool> {
    let mut s = ArmState::new(Vec2::new(0.2, 0.2), Vec2::zeros());
    m.q = s.q;
    m.reference = paper_reference(0.0);
    m.initialize(0.0).unwrap();
    let n = (seconds / H).round() as usize;
    let mut delayed = Vec::with_capacity(n);
    for k in 0..n {
        let t = k as f64 * H;
        let on_its_way = m.tau;
        m.q = s.q;
        m.reference = paper_reference(t);
        m.do_step(t, H).unwrap();
        delayed.push(m.sampled.timing.delayed);
        let tau = if jacobi { on_its_way } else { m.tau };
        s = integrate_arm(&ArmParameters::TRUE, disturbance, &s, &tau, t, H, H).unwrap();
    }
    delayed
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
    let jac = closed_loop(&mut m, true, &Disturbance::PAPER, 3.0);
    assert_eq!(switches(&jac), (0, None), "Jacobi is not kept");
    assert!(*jac.last().unwrap());
    let gs = closed_loop(&mut preset_controller(), false, &Disturbance::PAPER, 3.0);
    let (n, first) = switches(&gs);
    assert_eq!(n, 1, "Gauss–Seidel: {n} switches");
    let first = first.unwrap();
    // measured 0.134 s
    assert!(first < 0.3 && first < deadline, "Gauss–Seidel detected at {first} s (deadline {deadline} s)");
    assert!(!gs.last().unwrap());
    println!("Gauss–Seidel detected at {first:.3} s; Jacobi kept; deadline {deadline} s");
}

#[test]
fn a_forced_hypothesis_is_kept() {
    for (forced, jacobi) in [(0, true), (1, false)] {
        let mut m = preset_controller();
        m.sampled_gains.delay_steps = forced;
        let r = closed_loop(&mut m, jacobi, &Disturbance::PAPER, 1.0);
        assert!(r.iter().all(|&d| d == (forced == 1)), "delay_steps = {forced}");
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

/// Computed torque on the true state with the TRUE model, PD at 20 rad/s: a smooth loop that
/// holds at 1 ms.
fn computed_torque(s: &ArmState, r: &Reference) -> Vec2 {
    let pd = SampledGains { omega_c: 20.0, ..Default::default() };
    sampled_torque(&ArmParameters::TRUE, &pd, (&s.q, &s.qd, &Vec2::zeros()), &OftcOptions::PAPER, r)
}

/// The estimator alone (filter and RLS with the preset's tuning and safeguards) on the TRUE arm
/// tracking the paper's reference under [`computed_torque`], with `disturbance`, modelled
/// at `omega` (0 = not): θ̂ after `SECONDS`.
fn identified(disturbance: &Disturbance, omega: f64) -> Theta {
    let m = preset_controller();
    let opts = AdaptOptions { disturbance_omega: omega, ..m.adapt };
    let bounds = ParameterBox::new(&m.nominal, opts.range, omega != 0.0);
    let mut theta = params_theta(&m.nominal, m.model_inertia_scale);
    bounds.project(&mut theta);
    let mut p = Cov::from_diagonal(&bounds.p0());
    let mut s = ArmState::new(Vec2::new(0.2, 0.2), Vec2::zeros());
    let mut filter = IdFilter::new(s.q);
    let beta = (-opts.omega_f * H).exp();
    let lambda = (-H / opts.memory).exp();
    for k in 0..(SECONDS / H).round() as usize {
        let t = k as f64 * H;
        let (q2, dq, ddq, tau_f) = filter.update(&s.q, beta);
        let tau = computed_torque(&s, &paper_reference(t));
        filter.applied = [tau, filter.applied[0]];
        if filter.count * opts.omega_f * H >= 10.0 {
            let wave =
                if omega != 0.0 { ((omega * (t - H)).sin(), (omega * (t - H)).cos()) } else { (0.0, 0.0) };
            let y = regressor(q2, &(dq * (0.5 / H)), &(ddq * (1.0 / (H * H))), wave);
            rls_update(&mut theta, &mut p, &y, &tau_f, lambda, &opts, &bounds);
        }
        s = integrate_arm(&ArmParameters::TRUE, disturbance, &s, &tau, t, H, H).unwrap();
    }
    theta
}

#[test]
fn modelling_the_disturbance_removes_its_bias() {
    let strong = Disturbance { amplitude: Vec2::new(1.0, 0.5), ..Disturbance::PAPER };
    let arm = |th: &Theta| {
        let mut a = [0.0; N_ARM];
        a.copy_from_slice(&th.as_slice()[..N_ARM]);
        torque_error(&a)
    };
    let clean = arm(&identified(&Disturbance::NONE, 0.0));
    let biased = arm(&identified(&strong, 0.0));
    let with_model = identified(&strong, strong.frequency);
    let modelled = arm(&with_model);
    println!(
        "RMS torque error of the estimated arm model (N.m): no disturbance {clean:.4}, x5 unmodelled {biased:.4}, modelled {modelled:.4}"
    );
    // measured 0.142 / 0.184 / 0.131 N·m: the disturbance's share of the error is gone
    assert!(
        biased > 1.2 * clean && modelled < 1.05 * clean,
        "unmodelled {biased}, modelled {modelled}, none {clean}"
    );
    // the estimated sinusoid is the disturbance through the identification filter H (gain
    // |H(iω_d)| = (1 + (ω_d/ω_f)²)^(−3/2))
    let gain = (1.0 + (strong.frequency / preset_controller().adapt.omega_f).powi(2)).powf(-1.5);
    let d = &with_model.as_slice()[N_ARM..];
    for (i, (a, b)) in [(d[0], d[1]), (d[2], d[3])].into_iter().enumerate() {
        let want = gain * strong.amplitude[i];
        assert!(((a * a + b * b).sqrt() / want - 1.0).abs() < 0.1, "joint {i}: ({a}, {b}) against {want}");
    }
}

/// Law 2 with the TRUE model scaled by `inertia_scale` in its inertia (no identification, no
/// start-up phase, Gauss–Seidel timing) on the TRUE arm under `disturbance`, with the ESO's rate
/// state at `omega_rate` (0 = none) and the monitor at `chatter_limit`: the RMS tracking error
/// (rad, per joint), the RMS high-frequency torque (N·m, worse joint: τ minus its 10 ms moving
/// average) over [2, `seconds`], and the back-offs.
fn fixed_model_run(
    disturbance: &Disturbance,
    inertia_scale: f64,
    omega_rate: f64,
    chatter_limit: f64,
    seconds: f64,
    start_up: bool,
) -> (Vec2, f64, f64) {
    let mut m = preset_controller();
    m.nominal = ArmParameters::TRUE;
    (m.model_inertia_scale, m.adapt.adapt) = (inertia_scale, 0);
    let g = SampledGains { delay_steps: 0, omega_rate, chatter_limit, ..m.sampled_gains };
    m.sampled_gains = if start_up { g } else { SampledGains { ramp_start: 0.0, ramp_time: 0.0, ..g } };
    let mut s = ArmState::new(Vec2::new(0.0, 0.0), Vec2::zeros());
    m.q = s.q;
    m.reference = paper_reference(0.0);
    m.initialize(0.0).unwrap();
    let n = (seconds / H).round() as usize;
    let (mut sq, mut taus) = (Vec2::zeros(), Vec::with_capacity(n));
    for k in 0..n {
        let t = k as f64 * H;
        m.q = s.q;
        m.reference = paper_reference(t);
        if m.do_step(t, H).is_err() {
            return (Vec2::repeat(f64::INFINITY), f64::INFINITY, m.sampled.chatter.backoffs);
        }
        s = integrate_arm(&ArmParameters::TRUE, disturbance, &s, &m.tau, t, H, H).unwrap();
        if t + H >= 2.0 {
            let e = s.q - paper_reference(t + H).q;
            sq += e.component_mul(&e);
            taus.push(m.tau);
        }
    }
    let w = 10; // 10 ms at 1 ms
    let hf = (0..taus.len() - w)
        .map(|i| {
            let avg = taus[i..i + w].iter().sum::<Vec2>() / w as f64;
            (taus[i + w / 2] - avg).amax().powi(2)
        })
        .sum::<f64>()
        / (taus.len() - w) as f64;
    ((sq / taus.len() as f64).map(f64::sqrt), hf.sqrt(), m.sampled.chatter.backoffs)
}

#[test]
fn the_rate_state_removes_the_lag_of_the_disturbance_estimate() {
    let strong = Disturbance { amplitude: Vec2::new(1.0, 0.5), ..Disturbance::PAPER };
    let omega_obs = preset_controller().sampled_gains.omega_obs;
    let run = |d: &Disturbance, rate: f64| fixed_model_run(d, 1.0, rate, 0.0, 4.0, false).0;
    let (without, with, slow) = (run(&strong, 0.0), run(&strong, omega_obs), run(&strong, 60.0));
    let undisturbed = run(&Disturbance::NONE, 0.0);
    println!(
        "RMS e 2-4 s: no rate state {without:?}, omega_rate = omega_obs {with:?}, 60 {slow:?}; undisturbed {undisturbed:?}"
    );
    // the third-order ESO's lag (≈ 3/ω_o) on the 10 rad/s disturbance dominates its error …
    assert!(without.max() > 3.0 * undisturbed.max(), "{without:?} vs undisturbed {undisturbed:?}");
    // … and the rate state removes most of it
    assert!(with.max() < without.max() / 3.0, "{with:?} vs {without:?}");
    assert!(slow.max() < without.max() / 2.0, "{slow:?} vs {without:?}");
}
