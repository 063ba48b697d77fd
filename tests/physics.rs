//! Behavioural tests of the physics core (`dynamics`, `control`) against independent
//! references: closed-form identities of eq. (24), Christoffel symbols by finite differences,
//! conservation and dissipation laws, analytic solutions, the paper's hand-computed torques,
//! matrix-exponential solutions of the observer, and step-halving studies.

use nalgebra::{Matrix3, Vector3};
use robot_arm_fmu::control::*;
use robot_arm_fmu::dynamics::*;
use robot_arm_fmu::models::trajectory_generator::paper_reference;
use std::f64::consts::PI;

fn v(a: f64, b: f64) -> Vec2 {
    Vec2::new(a, b)
}

fn sci(xs: &[f64]) -> String {
    let parts: Vec<String> = xs.iter().map(|x| format!("{x:.2e}")).collect();
    format!("[{}]", parts.join(", "))
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

/// Holding torque of joint `i` (friction torque that keeps q̈_i = 0) with the other joint free
/// and slipping with the sign of its velocity: written here from eq. (24) independently of the
/// library.
fn holding_torque(p: &ArmParameters, s: &ArmState, applied: &Vec2, i: usize) -> f64 {
    let m = p.mass_matrix(&s.q);
    let r = applied - p.coriolis_torque(&s.q, &s.qd, &s.qd) - p.fv.component_mul(&s.qd);
    let j = 1 - i;
    let a_j = (r[j] - p.fc[j] * sgn(s.qd[j])) / m[(j, j)];
    r[i] - m[(i, j)] * a_j
}

// ---------------------------------------------------------------------------------------------
// Model: M, C, F
// ---------------------------------------------------------------------------------------------

#[test]
fn mass_matrix_is_spd_and_det_matches_closed_form() {
    for (name, p) in [("TRUE", ArmParameters::TRUE), ("NOMINAL", ArmParameters::NOMINAL)] {
        let [p1, p2, p3, p4] = p.p;
        let mut min_det = f64::INFINITY;
        let n = 20_000;
        for k in 0..=n {
            let q2 = -PI + 2.0 * PI * k as f64 / n as f64;
            let m = p.mass_matrix(&v(0.7, q2));
            assert_eq!(m[(0, 1)], m[(1, 0)], "{name}: M not symmetric at q2 = {q2}");
            // entries as printed in eq. (24)
            assert!((m[(0, 0)] - (p1 + p2 + 2.0 * p3 * q2.cos() - 2.0 * p4 * q2.sin())).abs() < 1e-15);
            assert!((m[(0, 1)] - (p2 + p3 * q2.cos() - p4 * q2.sin())).abs() < 1e-15);
            assert_eq!(m[(1, 1)], p2);
            let det_formula = p1 * p2 - (p3 * q2.cos() - p4 * q2.sin()).powi(2);
            assert!(rel(m.determinant(), det_formula) < 1e-9, "{name}: det at q2 = {q2}");
            let eig = m.symmetric_eigenvalues();
            assert!(eig.min() > 0.0, "{name}: M not positive definite at q2 = {q2}: {eig:?}");
            min_det = min_det.min(det_formula);
        }
        // the infimum over q2 is p1 p2 − (p3² + p4²)
        let inf = p1 * p2 - (p3 * p3 + p4 * p4);
        assert!(min_det >= inf - 1e-15 && min_det < inf + 1e-9, "{name}: min det {min_det} vs {inf}");
        eprintln!("{name}: min over q2 of det M = {min_det:.4e}");
        assert_eq!(p.validate(), Ok(()));
    }
}

#[test]
fn validate_rejects_unphysical_parameters() {
    let base = ArmParameters::TRUE;
    let mut bad = vec![];
    let mut p = base;
    p.p[0] = -0.01;
    bad.push(p);
    let mut p = base;
    p.p[1] = 0.0;
    bad.push(p);
    let mut p = base;
    p.p[3] = 0.009; // p1 p2 = 8.4e-5 < p3² + p4² = 9.3e-5: singular for some q2
    bad.push(p);
    let mut p = base;
    p.fv[1] = -1e-3;
    bad.push(p);
    let mut p = base;
    p.fc[0] = -0.1;
    bad.push(p);
    let mut p = base;
    p.p[2] = f64::NAN;
    bad.push(p);
    let mut p = base;
    p.fc[1] = f64::INFINITY;
    bad.push(p);
    for p in bad {
        assert!(p.validate().is_err(), "accepted {p:?}");
    }
    assert_eq!(ArmParameters::TRUE.frictionless().validate(), Ok(()));
}

/// C q̇ against the Christoffel symbols of M computed by central differences of `mass_matrix`.
#[test]
fn coriolis_matches_christoffel_symbols_of_m() {
    let d = 1e-6;
    for p in [ArmParameters::TRUE, ArmParameters::NOMINAL] {
        for &(q, qd) in &[
            (v(0.2, 0.2), v(2.0, -3.0)),
            (v(-1.0, 2.5), v(-0.7, 0.4)),
            (v(3.0, -2.9), v(5.0, 1.0)),
            (v(0.0, 0.0), v(1.0, 1.0)),
        ] {
            // dm[k] = ∂M/∂q_k
            let dm: Vec<Mat2> = (0..2)
                .map(|k| {
                    let mut e = Vec2::zeros();
                    e[k] = d;
                    (p.mass_matrix(&(q + e)) - p.mass_matrix(&(q - e))) / (2.0 * d)
                })
                .collect();
            let mut c_ref = Vec2::zeros();
            for k in 0..2 {
                for i in 0..2 {
                    for j in 0..2 {
                        let gamma = 0.5 * (dm[i][(k, j)] + dm[j][(k, i)] - dm[k][(i, j)]);
                        c_ref[k] += gamma * qd[i] * qd[j];
                    }
                }
            }
            let c = p.coriolis_torque(&q, &qd, &qd);
            let scale = c_ref.amax().max(1e-6);
            assert!((c - c_ref).amax() / scale < 1e-7, "C q̇ = {c:?}, Christoffel {c_ref:?}");
            // and C(q, v) w is the matrix of eq. (24) applied to w
            let w = v(0.3, -1.7);
            let cm = p.coriolis_matrix(&q, &qd);
            assert!((cm * w - p.coriolis_torque(&q, &qd, &w)).amax() < 1e-15);

            // q̇ᵀ (Ṁ − 2C) q̇ = 0, Ṁ by a finite difference along q̇
            let mdot = (p.mass_matrix(&(q + qd * d)) - p.mass_matrix(&(q - qd * d))) / (2.0 * d);
            let form = (qd.transpose() * (mdot - 2.0 * cm) * qd)[(0, 0)];
            let size =
                (qd.transpose() * mdot * qd)[(0, 0)].abs().max((qd.transpose() * cm * qd)[(0, 0)].abs());
            assert!(form.abs() <= 1e-7 * size.max(1e-12), "q̇ᵀ(Ṁ − 2C)q̇ = {form} (size {size})");
        }
    }
}

#[test]
fn friction_sgn_and_acceleration() {
    assert_eq!(sgn(0.0), 0.0);
    assert_eq!(sgn(-0.0), 0.0);
    assert_eq!(sgn(3.0), 1.0);
    assert_eq!(sgn(-1e-300), -1.0);
    assert!(sgn(f64::NAN).is_nan());
    let p = ArmParameters::TRUE;
    assert_eq!(p.friction(&v(0.0, 0.0)), v(0.0, 0.0));
    let f = p.friction(&v(2.0, -3.0));
    assert!((f - v(0.5279 * 2.0 + 0.6996, -0.001 * 3.0 - 0.002)).amax() < 1e-15);

    // q̈ satisfies eq. (24): M q̈ + C q̇ + F = τ + τ_d (residual, no inverse involved)
    for (q, qd, u) in [(v(0.2, 0.2), v(2.0, -3.0), v(1.0, 0.5)), (v(-2.0, 1.3), v(-0.1, 0.0), v(-3.0, 0.01))]
    {
        for p in [ArmParameters::TRUE, ArmParameters::NOMINAL] {
            let a = acceleration(&p, &q, &qd, &u);
            let residual = p.mass_matrix(&q) * a + p.coriolis_torque(&q, &qd, &qd) + p.friction(&qd) - u;
            assert!(residual.amax() < 1e-12 * u.amax().max(1.0), "residual {residual:?}");
        }
    }
    let d = Disturbance::PAPER;
    assert!((d.at(0.3) - v(0.2, 0.1) * 3.0f64.sin()).amax() < 1e-16);
    assert_eq!(Disturbance::NONE.at(1.234), v(0.0, 0.0));
}

// ---------------------------------------------------------------------------------------------
// Integrator: conservation, rest, stick–slip
// ---------------------------------------------------------------------------------------------

/// τ = 0, no friction, no disturbance: ½ q̇ᵀ M q̇ is conserved, and so is the momentum
/// conjugate to the cyclic coordinate q1, (M q̇)_1.
#[test]
fn kinetic_energy_and_momentum_conserved_without_friction() {
    let p = ArmParameters::TRUE.frictionless();
    let mut s = ArmState::new(v(0.2, 0.2), v(2.0, -3.0));
    let e0 = p.kinetic_energy(&s.q, &s.qd);
    let m0 = (p.mass_matrix(&s.q) * s.qd)[0];
    let (comm, sub) = (1e-3, DEFAULT_MAX_SUBSTEP);
    let (mut drift_e, mut drift_m) = (0.0f64, 0.0f64);
    let mut q2_range = (f64::INFINITY, f64::NEG_INFINITY);
    for k in 0..10_000 {
        s = integrate_arm(&p, &Disturbance::NONE, &s, &v(0.0, 0.0), k as f64 * comm, comm, sub).unwrap();
        drift_e = drift_e.max(rel(p.kinetic_energy(&s.q, &s.qd), e0));
        drift_m = drift_m.max(rel((p.mass_matrix(&s.q) * s.qd)[0], m0));
        q2_range = (q2_range.0.min(s.q[1]), q2_range.1.max(s.q[1]));
    }
    eprintln!(
        "energy test (10 s, max_substep {sub:e}): max relative drift of KE {drift_e:.2e}, of (M q̇)_1 {drift_m:.2e}; q2 in [{:.2}, {:.2}]",
        q2_range.0, q2_range.1
    );
    assert!(drift_e < 1e-9, "kinetic energy drift {drift_e:e}");
    assert!(drift_m < 1e-9, "momentum drift {drift_m:e}");
    assert!(q2_range.1 - q2_range.0 > 1.0, "the test should exercise the q2 dependence of M");
}

#[test]
fn arm_at_rest_stays_exactly_at_rest() {
    let p = ArmParameters::TRUE;
    let start = ArmState::new(v(0.2, 0.2), v(0.0, 0.0));
    // no torque: exactly at rest, with or without friction
    for params in [p, p.frictionless()] {
        let mut s = start;
        for k in 0..2000 {
            s = integrate_arm(
                &params,
                &Disturbance::NONE,
                &s,
                &v(0.0, 0.0),
                k as f64 * 5e-4,
                5e-4,
                DEFAULT_MAX_SUBSTEP,
            )
            .unwrap();
        }
        assert_eq!((s.q, s.qd), (start.q, start.qd));
    }
    // a constant torque that both Coulomb limits can hold (|τ_i| < fc_i) is held exactly
    let mut s = start;
    for k in 0..2000 {
        s = integrate_arm(
            &p,
            &Disturbance::NONE,
            &s,
            &v(0.69, -0.0019),
            k as f64 * 5e-4,
            5e-4,
            DEFAULT_MAX_SUBSTEP,
        )
        .unwrap();
        assert_eq!(s.stuck, [true, true]);
    }
    assert_eq!((s.q, s.qd), (start.q, start.qd));
}

/// Joint 2 breaks away under τ2 = 0.01 > fc2 while joint 1 is held by its Coulomb friction;
/// with q̇1 ≡ 0 joint 2 obeys p2 q̈2 = τ2 − fc2 − fv2 q̇2, solved in closed form.
#[test]
fn break_away_of_joint2_with_joint1_held_matches_analytic_solution() {
    let p = ArmParameters::TRUE;
    let tau = v(0.0, 0.01);
    let mut s = ArmState::new(v(0.2, 0.2), v(0.0, 0.0));
    let (big_t, v_inf) = (p.p[1] / p.fv[1], (tau[1] - p.fc[1]) / p.fv[1]);
    let comm = 1e-3;
    let mut max_err = (0.0f64, 0.0f64);
    let mut max_hold = 0.0f64;
    for k in 0..1000 {
        let t = (k + 1) as f64 * comm;
        s = integrate_arm(&p, &Disturbance::NONE, &s, &tau, k as f64 * comm, comm, DEFAULT_MAX_SUBSTEP)
            .unwrap();
        // premise: the torque needed to hold joint 1 stays inside its friction cone
        let hold = holding_torque(&p, &s, &tau, 0);
        max_hold = max_hold.max(hold.abs());
        assert!(hold.abs() < p.fc[0]);
        assert_eq!(s.stuck, [true, false]);
        assert_eq!((s.q[0], s.qd[0]), (0.2, 0.0), "joint 1 must not move at all");
        let qd2 = v_inf * (1.0 - (-t / big_t).exp());
        let q2 = 0.2 + v_inf * (t - big_t * (1.0 - (-t / big_t).exp()));
        max_err = (max_err.0.max((s.q[1] - q2).abs()), max_err.1.max((s.qd[1] - qd2).abs()));
    }
    eprintln!(
        "break-away vs analytic over 1 s: |Δq2| ≤ {:.1e}, |Δq̇2| ≤ {:.1e}; max |λ1| = {max_hold:.3} < fc1",
        max_err.0, max_err.1
    );
    assert!(max_err.0 < 1e-10 && max_err.1 < 1e-10, "{max_err:?}");
}

/// Free motion with friction: kinetic energy never increases (dE/dt = −Σ fv q̇² + fc |q̇|), the
/// arm comes to rest in finite time with both joints stuck, and then stays exactly there.
#[test]
fn coulomb_friction_brings_free_motion_to_exact_rest() {
    let p = ArmParameters::TRUE;
    let mut s = ArmState::new(v(0.2, 0.2), v(2.0, -3.0));
    let comm = 1e-3;
    let mut e_prev = p.kinetic_energy(&s.q, &s.qd);
    let e0 = e_prev;
    let mut t_rest = None;
    let mut rest_state = s;
    for k in 0..8000 {
        let t = k as f64 * comm;
        s = integrate_arm(&p, &Disturbance::NONE, &s, &v(0.0, 0.0), t, comm, DEFAULT_MAX_SUBSTEP).unwrap();
        let e = p.kinetic_energy(&s.q, &s.qd);
        assert!(e <= e_prev + 1e-14 * e0, "energy increased at t = {t}: {e_prev} -> {e}");
        e_prev = e;
        for i in 0..2 {
            if s.stuck[i] {
                assert_eq!(s.qd[i], 0.0);
            }
        }
        match t_rest {
            None if s.stuck == [true, true] => {
                t_rest = Some(t + comm);
                rest_state = s;
            }
            Some(_) => assert_eq!(s, rest_state, "the arm moved again after coming to rest"),
            None => {}
        }
    }
    let t_rest = t_rest.expect("the arm should come to rest");
    eprintln!(
        "free motion from q̇ = [2, −3] comes to exact rest at t = {t_rest:.3} s, q = {:?}",
        rest_state.q.as_slice()
    );
    // joint 2 alone would need at least p2·3/(fc2 + fv2·3) ≈ 1.7 s to lose 3 rad/s
    assert!(t_rest > 1.0 && t_rest < 8.0);
}

/// Runs of `true`: (how many, the shortest among those that ended within the record).
fn count_episodes(flags: &[bool]) -> (usize, usize) {
    let (mut runs, mut shortest, mut len) = (0, usize::MAX, 0);
    for &f in flags {
        if f {
            len += 1;
            continue;
        }
        if len > 0 {
            runs += 1;
            shortest = shortest.min(len);
        }
        len = 0;
    }
    if len > 0 {
        runs += 1; // still running at the end: length unknown
    }
    (runs, shortest)
}

/// τ = 0 and the paper's disturbance [0.2, 0.1] sin 10t from rest. The torque needed to hold
/// joint 1 (computed here independently along the trajectory) never reaches fc1 = 0.6996, so
/// physics says joint 1 never moves: it must be stuck with q̇1 exactly 0 and q1 unchanged.
/// Joint 2 (fc2 = 0.002 < 0.1) slips, and can stick only around the zeros of sin 10t, where
/// |0.1 sin 10t| < fc2 — at most once per zero, and never for a single substep (chatter).
#[test]
fn stick_mode_under_the_paper_disturbance() {
    let p = ArmParameters::TRUE;
    let d = Disturbance::PAPER;
    let comm = 1e-4;
    let n = 30_000; // 3 s
    let mut s = ArmState::new(v(0.2, 0.2), v(0.0, 0.0));
    let mut max_hold1 = 0.0f64;
    let mut stuck2 = Vec::with_capacity(n);
    let mut q2_travel = 0.0f64;
    for k in 0..n {
        let t = k as f64 * comm;
        let before = s;
        s = integrate_arm(&p, &d, &s, &v(0.0, 0.0), t, comm, DEFAULT_MAX_SUBSTEP).unwrap();
        let u = d.at(t + comm);
        max_hold1 = max_hold1.max(holding_torque(&p, &s, &u, 0).abs());
        assert!(s.stuck[0], "joint 1 slipped at t = {}", t + comm);
        assert_eq!((s.q[0], s.qd[0]), (0.2, 0.0), "joint 1 moved at t = {}", t + comm);
        if s.stuck[1] {
            assert_eq!(s.qd[1], 0.0);
            // both held: joint 2's holding torque is τ_d2 itself
            assert!(u[1].abs() <= p.fc[1] * (1.0 + 1e-9), "joint 2 stuck with |τ_d2| = {} > fc2", u[1].abs());
        }
        if before.stuck[1] && s.stuck[1] {
            assert_eq!(s.q[1], before.q[1]);
        }
        q2_travel = q2_travel.max((s.q[1] - 0.2).abs());
        stuck2.push(s.stuck[1]);
    }
    let (episodes, shortest) = count_episodes(&stuck2);
    let zeros_of_disturbance = (n as f64 * comm * d.frequency / PI).floor() as usize + 1;
    eprintln!(
        "paper disturbance, τ = 0, 3 s: max |λ1| = {max_hold1:.4} < fc1 = {}; joint 2 travels {q2_travel:.2} rad, \
         sticks in {episodes} episodes (≤ {zeros_of_disturbance} zeros of sin 10t), shortest {shortest} samples of 0.1 ms",
        p.fc[0]
    );
    assert!(max_hold1 < p.fc[0], "premise of the test: joint 1 can be held");
    assert!(q2_travel > 1.0, "joint 2 should slip (0.1 > fc2)");
    assert!(episodes >= 1 && episodes <= zeros_of_disturbance);
    assert!(shortest >= 2, "joint 2 chatters: a stick episode of {shortest} samples");
}

/// Disturbance amplitude 1.0 > fc1 on joint 1: it alternates between sticking and slipping.
/// Physics: while stuck, q̇1 = 0 exactly and the holding torque is within ±fc1; a slip episode
/// starts only once the holding torque has reached fc1, and no episode lasts a substep or two
/// (the disturbance varies on a 0.1 s scale, so mode flips within ~1 ms would be chatter).
#[test]
fn stick_slip_cycles_of_joint1_are_physical() {
    let p = ArmParameters::TRUE;
    let d = Disturbance { amplitude: v(1.0, 0.1), frequency: 10.0 };
    let comm = 1e-4;
    let n = 30_000;
    let mut s = ArmState::new(v(0.2, 0.2), v(0.0, 0.0));
    let mut stuck1 = Vec::with_capacity(n);
    let mut sign_changes = 0;
    let mut max_hold_stuck = 0.0f64;
    let mut min_hold_at_break = f64::INFINITY;
    for k in 0..n {
        let t = k as f64 * comm;
        let before = s;
        s = integrate_arm(&p, &d, &s, &v(0.0, 0.0), t, comm, DEFAULT_MAX_SUBSTEP).unwrap();
        let hold = holding_torque(&p, &s, &d.at(t + comm), 0);
        if s.stuck[0] {
            assert_eq!(s.qd[0], 0.0);
            if before.stuck[0] {
                assert_eq!(s.q[0], before.q[0]);
            }
            max_hold_stuck = max_hold_stuck.max(hold.abs());
        } else if before.stuck[0] {
            // broke away during this step: just after, the holding torque is at or past fc1
            min_hold_at_break = min_hold_at_break.min(hold.abs());
        }
        if s.qd[0] * before.qd[0] < 0.0 {
            sign_changes += 1;
        }
        stuck1.push(s.stuck[0]);
    }
    let (stick_episodes, shortest_stick) = count_episodes(&stuck1);
    let slipping: Vec<bool> = stuck1.iter().map(|x| !x).collect();
    let (slip_episodes, shortest_slip) = count_episodes(&slipping);
    eprintln!(
        "joint 1 under 1.0 sin 10t: {stick_episodes} stick / {slip_episodes} slip episodes in 3 s, shortest {shortest_stick} / {shortest_slip} samples of 0.1 ms; \
         max |λ1| while stuck {max_hold_stuck:.5}, min |λ1| at break-away {min_hold_at_break:.5} (fc1 = {}); {sign_changes} direct velocity reversals",
        p.fc[0]
    );
    assert!(max_hold_stuck <= p.fc[0] * (1.0 + 1e-9));
    assert!(min_hold_at_break > 0.99 * p.fc[0]);
    assert!(slip_episodes >= 3, "joint 1 should break away repeatedly");
    // at most one stick per half period of the disturbance (9.5 in 3 s), plus the start
    assert!(stick_episodes <= 11);
    assert!(shortest_stick >= 10 && shortest_slip >= 10, "chatter");
    assert!(sign_changes <= slip_episodes);
}

#[test]
fn divergence_is_reported_with_the_joint() {
    let p = ArmParameters::TRUE;
    let s = ArmState::new(v(0.2, 0.2), v(0.0, 0.0));
    let err = integrate_arm(&p, &Disturbance::PAPER, &s, &v(1e12, 1e12), 0.0, 5e-5, DEFAULT_MAX_SUBSTEP)
        .unwrap_err();
    eprintln!("divergence message: {err}");
    assert!(err.contains("joint"), "{err}");
    assert!(err.contains("t = "), "{err}");
    let err =
        integrate_arm(&p, &Disturbance::NONE, &s, &v(0.0, 1e12), 0.0, 1e-3, DEFAULT_MAX_SUBSTEP).unwrap_err();
    assert!(err.contains("joint"), "{err}");
    // bad inputs are errors too, never a non-finite state
    assert!(integrate_arm(&p, &Disturbance::NONE, &s, &v(f64::NAN, 0.0), 0.0, 1e-3, 1e-4).is_err());
    assert!(integrate_arm(&p, &Disturbance::NONE, &s, &v(0.0, 0.0), 0.0, -1e-3, 1e-4).is_err());
    assert!(integrate_arm(&p, &Disturbance::NONE, &s, &v(0.0, 0.0), 0.0, 1e-3, 0.0).is_err());
    let bad = ArmState::new(v(0.2, f64::INFINITY), v(0.0, 0.0));
    assert!(integrate_arm(&p, &Disturbance::NONE, &bad, &v(0.0, 0.0), 0.0, 1e-3, 1e-4).is_err());
    assert_eq!(integrate_arm(&p, &Disturbance::NONE, &s, &v(0.0, 0.0), 0.0, 0.0, 1e-4), Ok(s));
}

/// n = ceil(h/max_substep) equal substeps: one call over h with substep h/4 equals four calls
/// over h/4 (same internal time grid), and the function is pure.
#[test]
fn integrate_arm_substep_grid() {
    let p = ArmParameters::TRUE;
    let s0 = ArmState::new(v(0.2, 0.2), v(1.0, -0.5));
    let tau = v(1.5, 0.2);
    let h = 2e-4;
    let one = integrate_arm(&p, &Disturbance::PAPER, &s0, &tau, 0.3, h, h / 4.0).unwrap();
    let again = integrate_arm(&p, &Disturbance::PAPER, &s0, &tau, 0.3, h, h / 4.0).unwrap();
    assert_eq!(one, again);
    let mut s = s0;
    for k in 0..4 {
        s = integrate_arm(&p, &Disturbance::PAPER, &s, &tau, 0.3 + k as f64 * h / 4.0, h / 4.0, 1.0).unwrap();
    }
    assert!((s.q - one.q).amax() < 1e-15 && (s.qd - one.qd).amax() < 1e-12, "{s:?} vs {one:?}");
    // 0.9·h/4 gives ceil(4.44) = 5 substeps: still close to the 4-substep result
    let five = integrate_arm(&p, &Disturbance::PAPER, &s0, &tau, 0.3, h, 0.9 * h / 4.0).unwrap();
    assert!((five.q - one.q).amax() < 1e-12);
}

// ---------------------------------------------------------------------------------------------
// Step-halving studies
// ---------------------------------------------------------------------------------------------

/// Sampled-data FIDC loop on the TRUE plant with friction and the paper's disturbance: τ from
/// `fidc_torque` at each communication point (T = 50 µs) from the plant state, held over the
/// step. Returns q at every communication point.
fn fidc_closed_loop(max_substep: f64, t_end: f64) -> Vec<Vec2> {
    let t_comm = 5e-5;
    let n = (t_end / t_comm).round() as usize;
    let mut s = ArmState::new(v(0.2, 0.2), v(0.0, 0.0));
    let mut out = Vec::with_capacity(n);
    for k in 0..n {
        let t = k as f64 * t_comm;
        let tau = fidc_torque(
            &ArmParameters::NOMINAL,
            &FiniteTimeGains::FIDC_PAPER,
            &s.q,
            &s.qd,
            &paper_reference(t),
        );
        s = integrate_arm(&ArmParameters::TRUE, &Disturbance::PAPER, &s, &tau, t, t_comm, max_substep)
            .unwrap();
        out.push(s.q);
    }
    out
}

fn max_diff(a: &[Vec2], b: &[Vec2]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).amax()).fold(0.0, f64::max)
}

#[test]
fn fidc_closed_loop_step_halving() {
    let subs = [5e-5, 2.5e-5, 1.25e-5];
    let runs: Vec<Vec<Vec2>> = subs.iter().map(|&h| fidc_closed_loop(h, 2.0)).collect();
    let mut est = vec![];
    eprintln!(
        "FIDC sampled-data loop, T = 50 µs, 2 s; error estimate = difference to the run with half the substep:"
    );
    for i in 0..subs.len() - 1 {
        let end = (runs[i].last().unwrap() - runs[i + 1].last().unwrap()).amax();
        let max = max_diff(&runs[i], &runs[i + 1]);
        eprintln!(
            "  max_substep {:.3e}: |Δq(2 s)| = {end:.2e} rad, max over t |Δq| = {max:.2e} rad",
            subs[i]
        );
        est.push(max);
    }
    let finest = runs.last().unwrap();
    let e_end = (finest.last().unwrap() - paper_reference(2.0).q).amax();
    eprintln!("  tracking error at 2 s: {e_end:.2e} rad");
    assert!(e_end < 0.05, "the FIDC loop should track at T = 50 µs");
    // the default substep is far inside the 1e-6 rad budget ...
    assert!(est[0] < 1e-6, "error estimate at the default substep: {}", est[0]);
    // ... and the error falls with the substep until it reaches rounding (~1e-13 here)
    assert!(est[0] > 4.0 * est[1], "{est:?}");
    assert!(est[1] < 1e-11, "{est:?}");
}

/// Open loop with coarse substeps (comm step 10 ms, substeps 1 ms … 62.5 µs) through many
/// stick–slip events: the located events keep RK4 close to fourth order.
#[test]
fn step_halving_through_friction_events_is_fourth_order() {
    let subs = [1e-3, 5e-4, 2.5e-4, 1.25e-4, 6.25e-5];
    let cases = [
        ("paper disturbance (joint 2 stick–slip)", Disturbance::PAPER),
        ("joint 1 break-away cycles", Disturbance { amplitude: v(1.0, 0.1), frequency: 10.0 }),
    ];
    for (name, d) in cases {
        let runs: Vec<Vec<Vec2>> = subs
            .iter()
            .map(|&h| {
                let mut s = ArmState::new(v(0.2, 0.2), v(0.0, 0.0));
                (0..200)
                    .map(|k| {
                        s = integrate_arm(
                            &ArmParameters::TRUE,
                            &d,
                            &s,
                            &v(0.0, 0.0),
                            k as f64 * 1e-2,
                            1e-2,
                            h,
                        )
                        .unwrap();
                        s.q
                    })
                    .collect()
            })
            .collect();
        let est: Vec<f64> = (0..subs.len() - 1).map(|i| max_diff(&runs[i], &runs[i + 1])).collect();
        let ratios: Vec<f64> = est.windows(2).map(|w| w[0] / w[1]).collect();
        eprintln!("{name}: max |Δq| vs half substep {}, ratios {ratios:.1?} (16 = 4th order)", sci(&est));
        for r in &ratios[..2] {
            assert!(*r > 6.0, "{name}: ratios {ratios:?}");
        }
        assert!(est[0] / est[3] > 2f64.powf(3.0 * 3.5), "{name}: mean order below 3.5: {est:?}");
    }
}

// ---------------------------------------------------------------------------------------------
// Controllers
// ---------------------------------------------------------------------------------------------

#[test]
fn sig_properties() {
    for &a in &[0.3, 0.7, 0.8, 0.8235, 1.0, 1.5] {
        assert_eq!(sig(0.0, a), 0.0);
        for &x in &[1e-8, 0.2, 1.0, 2.0 * PI, 37.0] {
            assert_eq!(sig(-x, a), -sig(x, a), "odd");
            assert!(rel(sig(x, a), x.powf(a)) < 1e-15);
        }
    }
    for &x in &[-3.5, -1e-3, 0.0, 0.25, 7.0] {
        assert_eq!(sig(x, 1.0), x);
    }
    assert!(rel(sig(0.2, 0.8), 0.275_945_932_1) < 1e-9);
    assert!(rel(sig(-4.0, 0.5), -2.0) < 1e-15);
    let s = sig_vec(&v(-8.0, 27.0), 1.0 / 3.0);
    assert!((s - v(-2.0, 3.0)).amax() < 1e-14);
    assert!(rel(FiniteTimeGains::FIDC_PAPER.alpha2(), 1.4 / 1.7) < 1e-15);
    assert!(rel(FiniteTimeGains::OFTC_PAPER.alpha2(), 1.6 / 1.8) < 1e-15);
}

#[test]
fn reference_derivatives_are_consistent() {
    let d = 1e-5;
    for &t in &[0.0, 0.13, 0.25, 1.7] {
        let r = paper_reference(t);
        let s = robot_arm_fmu::math::sin(2.0 * PI * t);
        assert_eq!(r.q, v(s, s));
        let qd_fd = (paper_reference(t + d).q - paper_reference(t - d).q) / (2.0 * d);
        let qdd_fd = (paper_reference(t + d).qd - paper_reference(t - d).qd) / (2.0 * d);
        assert!((r.qd - qd_fd).amax() < 1e-7 && (r.qdd - qdd_fd).amax() < 1e-6);
    }
}

/// τ(0) at q = [0.2, 0.2], q̇ (or q̇̂) = 0, paper_reference(0): the paper's hand values.
#[test]
fn initial_torques_match_hand_values() {
    let q = v(0.2, 0.2);
    let r = paper_reference(0.0);
    let oftc = oftc_torque(
        &NominalAt::new(&ArmParameters::NOMINAL, &q),
        &FiniteTimeGains::OFTC_PAPER,
        &OftcOptions::PAPER,
        &v(0.0, 0.0),
        None,
        &r,
    );
    let fidc = fidc_torque(&ArmParameters::NOMINAL, &FiniteTimeGains::FIDC_PAPER, &q, &v(0.0, 0.0), &r);
    eprintln!("OFTC τ(0) = [{:.8}, {:.8}], FIDC τ(0) = [{:.8}, {:.8}]", oftc[0], oftc[1], fidc[0], fidc[1]);
    for (got, want) in
        [(oftc[0], 228.06702), (oftc[1], 228.69372), (fidc[0], 105.50586), (fidc[1], 57.445432)]
    {
        assert!(rel(got, want) < 1e-6, "{got} vs {want}");
    }
    // the same numbers term by term, as written in the paper
    let w = 2.0 * PI;
    let [p1, p2, p3, p4] = ArmParameters::NOMINAL.p;
    let (s2, c2) = (0.2f64.sin(), 0.2f64.cos());
    let b = p3 * s2 + p4 * c2;
    let fb = -100.0 * 0.2f64.powf(0.8) + 50.0 * w.powf(1.6 / 1.8);
    let oftc_ref = v(fb - 3.0 * b * w * w, fb + b * w * w);
    assert!((oftc - oftc_ref).amax() < 1e-10);
    let acc = -1000.0 * 0.2f64.powf(0.7) + 500.0 * w.powf(1.4 / 1.7);
    let (m11, m12) = (p1 + p2 + 2.0 * (p3 * c2 - p4 * s2), p2 + p3 * c2 - p4 * s2);
    assert!((fidc - v((m11 + m12) * acc, (m12 + p2) * acc)).amax() < 1e-10);
}

/// Away from t = 0: the controllers against their equations written with nalgebra matrices.
#[test]
fn controllers_match_their_equations() {
    let p0 = ArmParameters::NOMINAL;
    let q = v(-0.4, 1.1);
    let qd = v(0.8, -2.3);
    let r = paper_reference(0.37);
    let g = FiniteTimeGains::OFTC_PAPER;
    let m0 = p0.mass_matrix(&q);
    let sigv = |x: Vec2, a: f64| x.map(|e| e.signum() * e.abs().powf(a));
    let want = -Mat2::from_diagonal(&g.kp) * sigv(q - r.q, g.alpha1)
        - Mat2::from_diagonal(&g.kd) * sigv(qd - r.qd, g.alpha2())
        + m0 * r.qdd
        + p0.coriolis_matrix(&q, &r.qd) * r.qd;
    let oftc = oftc_torque(&NominalAt::new(&p0, &q), &g, &OftcOptions::PAPER, &qd, None, &r);
    assert!((oftc - want).amax() < 1e-12);
    let g = FiniteTimeGains::FIDC_PAPER;
    let want = m0
        * (r.qdd
            - Mat2::from_diagonal(&g.kp) * sigv(q - r.q, g.alpha1)
            - Mat2::from_diagonal(&g.kd) * sigv(qd - r.qd, g.alpha2()))
        + p0.coriolis_matrix(&q, &qd) * qd
        + p0.friction(&qd);
    assert!((fidc_torque(&p0, &g, &q, &qd, &r) - want).amax() < 1e-10);
}

// ---------------------------------------------------------------------------------------------
// High-gain observer
// ---------------------------------------------------------------------------------------------

/// With q2 where b0(q2) = p3 sin q2 + p4 cos q2 = 0 the observer is linear with constant input
/// H = M0(q)⁻¹τ; per joint, x = (p̂1, p̂2, 1) obeys ẋ = A x with a constant 3×3 A, solved by the
/// matrix exponential.
#[test]
fn observer_matches_matrix_exponential_solution() {
    let p0 = ArmParameters::NOMINAL;
    let q2 = (-p0.p[3] / p0.p[2]).atan(); // tan q2 = −p4/p3
    let q = v(0.3, q2);
    assert!(p0.coriolis_torque(&q, &v(1.0, 1.0), &v(1.0, 1.0)).amax() < 1e-18);
    let tau = v(0.05, -0.02);
    let hh = p0.mass_matrix(&q).try_inverse().unwrap() * tau;
    for g in
        [ObserverGains::PAPER, ObserverGains { h1: 2.0, h2: 1.5, epsilon: 0.004, ..ObserverGains::PAPER }]
    {
        let obs0 = HighGainObserver { q_hat: v(0.1, q2 + 0.2), qd_hat: v(0.5, -1.0) };
        let h = 0.05;
        // the FMU's substep rule
        let held = HeldInputs::new(&NominalAt::new(&p0, &q), &g, false, &tau);
        let obs = obs0.advanced(&held, h, HighGainObserver::max_substep(&g)).unwrap();
        let (k1, k2) = (g.h1 / g.epsilon, g.h2 / (g.epsilon * g.epsilon));
        for i in 0..2 {
            let a = Matrix3::new(-k1, 1.0, k1 * q[i], -k2, 0.0, hh[i] + k2 * q[i], 0.0, 0.0, 0.0);
            let x = (a * h).exp() * Vector3::new(obs0.q_hat[i], obs0.qd_hat[i], 1.0);
            let err = (obs.q_hat[i] - x[0]).abs().max((obs.qd_hat[i] - x[1]).abs());
            eprintln!("observer vs expm over 50 ms, ε = {}, joint {}: max error {err:.1e}", g.epsilon, i + 1);
            // At the FMU's substep (|λ|·substep ≤ 0.05 here) and states of order 10 rad/s:
            // ~4e-8 relative, far below the estimation error of the paper's loop (~1 rad/s).
            assert!(err < 2e-6, "joint {i}, {g:?}: {err:e}");
        }
    }
}

#[test]
fn observer_friction_variant_subtracts_f0() {
    let p0 = ArmParameters::NOMINAL;
    let obs = HighGainObserver { q_hat: v(0.21, 0.19), qd_hat: v(0.7, -1.2) };
    let (q, tau) = (v(0.2, 0.2), v(0.3, 0.1));
    let at = NominalAt::new(&p0, &q);
    let (a1, a2) = obs.derivative(&HeldInputs::new(&at, &ObserverGains::PAPER, false, &tau));
    let (b1, b2) = obs.derivative(&HeldInputs::new(&at, &ObserverGains::PAPER, true, &tau));
    assert_eq!(a1, b1);
    let minv_f = p0.mass_matrix(&q).try_inverse().unwrap() * p0.friction(&obs.qd_hat);
    assert!((a2 - b2 - minv_f).amax() < 1e-10);
    // eq. (22) directly
    let e = q - obs.q_hat;
    let h =
        p0.mass_matrix(&q).try_inverse().unwrap() * (tau - p0.coriolis_matrix(&q, &obs.qd_hat) * obs.qd_hat);
    assert!((a1 - (obs.qd_hat + e * 100.0)).amax() < 1e-12);
    assert!((a2 - (h + e * 1e4)).amax() < 1e-9);
    assert_eq!(HighGainObserver::new(q), HighGainObserver { q_hat: q, qd_hat: v(0.0, 0.0) });
    assert!(
        obs.advanced(&HeldInputs::new(&at, &ObserverGains::PAPER, false, &v(f64::NAN, 0.0)), 5e-5, 1e-4)
            .is_err()
    );
}

/// Sampled-data run: plant integrated with `integrate_arm` over T, observer fed q(t_k) and the
/// same held τ. Returns (|q̇ − q̇̂| at 1 s, max over [1, 2] s, max |q̇|, max |q̈|).
fn observer_run(
    plant: &ArmParameters,
    d: &Disturbance,
    eps: f64,
    qd0: Vec2,
    t_comm: f64,
) -> (f64, f64, f64, f64) {
    let g = ObserverGains { epsilon: eps, ..ObserverGains::PAPER };
    let mut s = ArmState::new(v(0.2, 0.2), qd0);
    let mut obs = HighGainObserver::new(s.q);
    let n = (2.0 / t_comm).round() as usize;
    let (mut at_1, mut late, mut vmax, mut amax) = (0.0, 0.0f64, 0.0f64, 0.0f64);
    for k in 0..n {
        let t = k as f64 * t_comm;
        let tau = v(0.05 * (3.0 * t).sin(), 0.02 * (2.0 * t).cos());
        let held = HeldInputs::new(&NominalAt::new(&ArmParameters::NOMINAL, &s.q), &g, false, &tau);
        obs = obs.advanced(&held, t_comm, HighGainObserver::max_substep(&g)).unwrap();
        s = integrate_arm(plant, d, &s, &tau, t, t_comm, DEFAULT_MAX_SUBSTEP).unwrap();
        let t1 = (k + 1) as f64 * t_comm;
        let err = (obs.qd_hat - s.qd).amax();
        if (t1 - 1.0).abs() < 0.5 * t_comm {
            at_1 = err;
        }
        if t1 >= 1.0 - 0.5 * t_comm {
            late = late.max(err);
        }
        vmax = vmax.max(s.qd.amax());
        amax = amax.max(acceleration(plant, &s.q, &s.qd, &(tau + d.at(t1))).amax());
    }
    (at_1, late, vmax, amax)
}

/// Exact-model plant (NOMINAL, no friction, no disturbance), initial velocity error 1 rad/s.
/// The observer's error dynamics have poles at (−1 ± i√3)/(2ε), i.e. decay like e^{−50 t}: after
/// 1 s only the sample-and-hold of q is left. q held over [t_k, t_k + T] acts like a delay of
/// about T/2, so the velocity error is about |q̈| T/2; we assert ≤ |q̈|max · T, and that halving T
/// halves it (which shows there is no other bias).
#[test]
fn observer_converges_on_exact_model() {
    let plant = ArmParameters::NOMINAL.frictionless();
    let (at_1, late, vmax, amax) = observer_run(&plant, &Disturbance::NONE, 0.01, v(1.0, -1.0), 5e-5);
    let (at_1_half, ..) = observer_run(&plant, &Disturbance::NONE, 0.01, v(1.0, -1.0), 2.5e-5);
    eprintln!(
        "observer, exact model, T = 50 µs: |q̇ − q̇̂| = {at_1:.2e} rad/s at 1 s (max {late:.2e} over [1, 2] s), |q̇|max = {vmax:.2}, \
         |q̈|max·T = {:.2e}; with T = 25 µs: {at_1_half:.2e} (ratio {:.2})",
        amax * 5e-5,
        at_1 / at_1_half
    );
    assert!(late <= amax * 5e-5, "{late:e} > |q̈|max·T = {:e}", amax * 5e-5);
    assert!(late <= 1e-4 * vmax);
    let ratio = at_1 / at_1_half;
    assert!(ratio > 1.6 && ratio < 2.5, "halving T should halve the error: ratio {ratio}");
}

/// Model mismatch: the plant gets the paper's disturbance, which the observer does not know.
/// For a high-gain observer the steady velocity error is ≈ ε (h1/h2)·Δ with Δ = M0⁻¹τ_d the
/// unmodelled acceleration, so halving ε halves it.
#[test]
fn observer_error_is_order_epsilon_under_mismatch() {
    let plant = ArmParameters::NOMINAL.frictionless();
    let d = Disturbance::PAPER;
    let eps = [0.02, 0.01, 0.005];
    let errs: Vec<f64> = eps.iter().map(|&e| observer_run(&plant, &d, e, v(0.0, 0.0), 5e-5).1).collect();
    // size of Δ = M0(q)⁻¹ τ_d along q near its start (M0 varies little over the run)
    let delta = (p0_inverse(&v(0.2, 0.2)) * d.amplitude).amax();
    eprintln!(
        "observer under the unknown disturbance: max |q̇ − q̇̂| over [1, 2] s = {} for ε = {eps:?}; ratios {:.2} {:.2}; ε|M0⁻¹τ_d|max ≈ {}",
        sci(&errs),
        errs[0] / errs[1],
        errs[1] / errs[2],
        sci(&eps.iter().map(|e| e * delta).collect::<Vec<_>>())
    );
    for w in errs.windows(2) {
        assert!(w[0] / w[1] > 1.8, "halving ε should halve the error: {errs:?}");
    }
    assert!(
        errs[1] > 0.5 * 0.01 * delta && errs[1] < 2.0 * 0.01 * delta,
        "{errs:?} vs ε Δ = {}",
        0.01 * delta
    );
}

fn p0_inverse(q: &Vec2) -> Mat2 {
    ArmParameters::NOMINAL.mass_matrix(q).try_inverse().unwrap()
}

/// A step that would need more than MAX_SUBSTEPS internal steps is refused up front (had it
/// started, 1e300 s would never return).
#[test]
fn absurdly_long_step_is_refused_quickly() {
    use robot_arm_fmu::dynamics::{ArmState, Disturbance, integrate_arm};
    let state = ArmState::new(Vec2::new(0.2, 0.2), Vec2::zeros());
    let err =
        integrate_arm(&ArmParameters::TRUE, &Disturbance::PAPER, &state, &Vec2::zeros(), 0.0, 1e300, 5e-5)
            .expect_err("refused");
    assert!(err.contains("internal steps"), "{err}");
}

/// The observer refuses the same way (ε = 1e-6 with h1 = 1e6 would otherwise take minutes).
#[test]
fn observer_refuses_a_step_needing_too_many_substeps() {
    let observer = HighGainObserver::new(Vec2::new(0.2, 0.2));
    let q = Vec2::new(0.2, 0.2);
    let held = HeldInputs::new(
        &NominalAt::new(&ArmParameters::NOMINAL, &q),
        &ObserverGains::PAPER,
        false,
        &Vec2::zeros(),
    );
    let err = observer.advanced(&held, 5e-5, 5e-14).expect_err("refused");
    assert!(err.contains("internal steps"), "{err}");
}

// ---------------------------------------------------------------------------------------------
// Bitwise regression: the paper's closed loops through the model API
// ---------------------------------------------------------------------------------------------

mod closed_loop {
    use robot_arm_fmu::dynamics::Vec2;
    use robot_arm_fmu::fmi::model::{Access, Causality, Model, StateFields, with_start_values};
    use robot_arm_fmu::models::trajectory_generator::paper_reference;
    use robot_arm_fmu::models::{FidcController, OftcController, TwoLinkArm};

    /// A parameter value, set by name through the model's declaration.
    #[derive(Clone, Copy)]
    pub enum Value {
        Real(f64),
        Integer(i32),
        Boolean(bool),
    }

    pub fn set<M: Model>(m: &mut M, name: &str, value: Value) {
        let var =
            M::VARIABLES.iter().find(|v| v.name == name).unwrap_or_else(|| panic!("no variable {name}"));
        match (&var.access, value) {
            (Access::Real { set: Some(s), .. }, Value::Real(x)) => s(m, x),
            (Access::Integer { set: Some(s), .. }, Value::Integer(i)) => s(m, i),
            (Access::Boolean { set: Some(s), .. }, Value::Boolean(b)) => s(m, b),
            _ => panic!("{name}: wrong type or not settable"),
        }
    }

    pub fn get<M: Model>(m: &M, name: &str) -> f64 {
        match M::VARIABLES.iter().find(|v| v.name == name).map(|v| &v.access) {
            Some(Access::Real { get, .. }) => get(m),
            _ => panic!("no Real {name}"),
        }
    }

    /// Outputs declared after the hashes were recorded (the encoder, law 2); not hashed, but
    /// [`fold`] checks that the paper's configurations leave them neutral.
    const NEWER_OUTPUTS: [&str; 10] = [
        "q_meas[1]",
        "q_meas[2]",
        "p_hat[1]",
        "p_hat[2]",
        "p_hat[3]",
        "p_hat[4]",
        "fv_hat[1]",
        "fv_hat[2]",
        "fc_hat[1]",
        "fc_hat[2]",
    ];
    /// The Real outputs and internal-state length of each model when the hashes were recorded
    /// (law 2's state was appended to OftcController's since, the encoder's to TwoLinkArm's).
    fn recorded(model: &str) -> Option<(usize, usize)> {
        match model {
            "OftcController" => Some((8, 8)),
            "TwoLinkArm" => Some((4, 6)),
            _ => None,
        }
    }

    /// FNV-1a over the bits of every Real output and the internal state of `m` that existed
    /// when the hashes were recorded. What was added since is checked instead of hashed:
    /// q_meas is q bit for bit (ideal encoder, no noise), law 2's outputs are 0, and the rest
    /// of the internal state (law 2's, the noise generator's) is the same at every call with
    /// the same `tail` (it does not evolve), so that no addition can hide a paper change.
    pub fn fold<M: Model>(hash: &mut u64, tail: &mut Option<Vec<f64>>, m: &M) {
        let mut eat = |x: f64| {
            for byte in x.to_bits().to_le_bytes() {
                *hash = (*hash ^ byte as u64).wrapping_mul(0x0000_0100_0000_01b3);
            }
        };
        let mut outputs = 0;
        for v in M::VARIABLES.iter().filter(|v| v.causality == Causality::Output) {
            if let Access::Real { get, .. } = v.access {
                if !NEWER_OUTPUTS.contains(&v.name) {
                    eat(get(m));
                    outputs += 1;
                } else if let Some(i) = v.name.strip_prefix("q_meas") {
                    let q = self::get(m, &format!("q{i}"));
                    assert_eq!(
                        get(m).to_bits(),
                        q.to_bits(),
                        "{} is not q{i} in a paper configuration",
                        v.name
                    );
                } else {
                    assert_eq!(
                        get(m).to_bits(),
                        0.0f64.to_bits(),
                        "{} is not 0 in a paper configuration",
                        v.name
                    );
                }
            }
        }
        let mut state = internal_values(m);
        let (recorded_outputs, recorded_len) =
            recorded(M::MODEL_IDENTIFIER).unwrap_or((outputs, state.len()));
        assert_eq!(outputs, recorded_outputs, "{}: hashed outputs", M::MODEL_IDENTIFIER);
        let mut rest = state.split_off(recorded_len);
        if M::MODEL_IDENTIFIER == "TwoLinkArm" {
            // q_meas[1], q_meas[2], then the generator's state
            assert_eq!(
                [rest[0].to_bits(), rest[1].to_bits()],
                [state[0].to_bits(), state[1].to_bits()],
                "q_meas is not q"
            );
            rest.drain(..2);
        }
        match tail {
            Some(first) => assert_eq!(
                first.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                rest.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                "{}: state added after the hashes were recorded evolves in a paper configuration",
                M::MODEL_IDENTIFIER
            ),
            None => *tail = Some(rest),
        }
        state.into_iter().for_each(eat);
    }

    const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;

    /// The internal state as the numbers the hashes were recorded over: a bool as 0 or 1, a
    /// u64 as its high and low 32-bit words.
    fn internal_values<M: Model>(m: &M) -> Vec<f64> {
        struct Values(Vec<f64>);
        impl StateFields for Values {
            fn f64(&mut self, _: &str, x: &mut f64) -> Result<(), String> {
                self.0.push(*x);
                Ok(())
            }
            fn u64(&mut self, _: &str, x: &mut u64) -> Result<(), String> {
                self.0.extend([(*x >> 32) as f64, (*x & 0xffff_ffff) as f64]);
                Ok(())
            }
            fn bool(&mut self, _: &str, b: &mut bool) -> Result<(), String> {
                self.0.push(f64::from(u8::from(*b)));
                Ok(())
            }
        }
        let mut values = Values(Vec::new());
        m.clone().internal_state(&mut values).expect("collecting refuses nothing");
        values.0
    }

    /// Controller inputs: the plant's angles (and velocities), the paper's reference at t.
    pub trait Controller: Model {
        fn sample(&mut self, plant: &TwoLinkArm, t: f64);
        fn tau(&self) -> Vec2;
    }

    fn sample_common<M: Model>(c: &mut M, plant: &TwoLinkArm, t: f64) {
        let r = paper_reference(t);
        for (name, x) in [
            ("q[1]", plant.state.q[0]),
            ("q[2]", plant.state.q[1]),
            ("q_ref[1]", r.q[0]),
            ("q_ref[2]", r.q[1]),
            ("qd_ref[1]", r.qd[0]),
            ("qd_ref[2]", r.qd[1]),
            ("qdd_ref[1]", r.qdd[0]),
            ("qdd_ref[2]", r.qdd[1]),
        ] {
            set(c, name, Value::Real(x));
        }
    }

    impl Controller for OftcController {
        fn sample(&mut self, plant: &TwoLinkArm, t: f64) {
            sample_common(self, plant, t);
        }
        fn tau(&self) -> Vec2 {
            Vec2::new(get(self, "tau[1]"), get(self, "tau[2]"))
        }
    }

    impl Controller for FidcController {
        fn sample(&mut self, plant: &TwoLinkArm, t: f64) {
            sample_common(self, plant, t);
            set(self, "qd[1]", Value::Real(plant.state.qd[0]));
            set(self, "qd[2]", Value::Real(plant.state.qd[1]));
        }
        fn tau(&self) -> Vec2 {
            Vec2::new(get(self, "tau[1]"), get(self, "tau[2]"))
        }
    }

    /// The paper's Gauss–Seidel loop (controller, then plant) at the start values except
    /// `params`, over the communication steps (t_k, h_k) of `steps`; the FNV hash of every
    /// output and internal state after initialization and after every step.
    pub fn run<C: Controller>(params: &[(&str, Value)], steps: &[(f64, f64)]) -> u64 {
        let mut plant: TwoLinkArm = with_start_values();
        let mut ctl: C = with_start_values();
        for &(name, value) in params {
            set(&mut ctl, name, value);
        }
        plant.initialize(0.0).unwrap();
        ctl.sample(&plant, 0.0);
        ctl.initialize(0.0).unwrap();
        let mut hash = FNV_OFFSET;
        let (mut ctl_tail, mut plant_tail) = (None, None);
        fold(&mut hash, &mut ctl_tail, &ctl);
        fold(&mut hash, &mut plant_tail, &plant);
        for &(t, h) in steps {
            ctl.sample(&plant, t);
            ctl.do_step(t, h).unwrap();
            let tau = ctl.tau();
            set(&mut plant, "tau[1]", Value::Real(tau[0]));
            set(&mut plant, "tau[2]", Value::Real(tau[1]));
            plant.do_step(t, h).unwrap();
            fold(&mut hash, &mut ctl_tail, &ctl);
            fold(&mut hash, &mut plant_tail, &plant);
        }
        hash
    }

    /// (t_k, h) with t_k = k h and h itself, k < n (as fmpy and the tools call fmi2DoStep).
    pub fn exact_steps(h: f64, n: usize) -> Vec<(f64, f64)> {
        (0..n).map(|k| (k as f64 * h, h)).collect()
    }
}

/// Hashes of every output of 2 s of the paper's closed loops at h = 5e-5, recorded on the code
/// before the first redesign and re-recorded once when the maths moved to the `libm`
/// crate (src/math.rs): refactoring must not change a single bit.
#[test]
fn closed_loops_are_bitwise_unchanged() {
    use closed_loop::{Value::*, exact_steps, run};
    use robot_arm_fmu::models::{FidcController, OftcController};
    let times = exact_steps(5e-5, 40_000);
    let beyond = [
        ("law", Integer(1)),
        ("h1", Real(3.0)),
        ("h2", Real(3.0)),
        ("h3", Real(1.0)),
        ("epsilon", Real(0.002)),
        ("model_inertia_scale", Real(0.175)),
        ("Kd[1]", Real(12.5)),
        ("Kd[2]", Real(12.5)),
        ("observer_friction", Boolean(true)),
        ("friction_compensation", Boolean(true)),
        ("tau_max", Real(250.0)),
    ];
    let got = [
        ("OFTC paper", run::<OftcController>(&[], &times)),
        ("OFTC observer_friction", run::<OftcController>(&[("observer_friction", Boolean(true))], &times)),
        (
            "OFTC extended",
            run::<OftcController>(
                &[("law", Integer(1)), ("h1", Real(3.0)), ("h2", Real(3.0)), ("h3", Real(1.0))],
                &times,
            ),
        ),
        ("OFTC beyond", run::<OftcController>(&beyond, &times)),
        ("FIDC paper", run::<FidcController>(&[], &times)),
    ];
    let want: [u64; 5] =
        [0x4bcfb58a416ea8fd, 0x28f1e9cf6fe697cd, 0x46925c45706662a4, 0xbc99ae6119a5d709, 0x3ee93fbb29d5d15d];
    for (name, hash) in &got {
        println!("{name}: {hash:#018x}");
    }
    for ((name, hash), want) in got.iter().zip(want) {
        assert_eq!(*hash, want, "{name}: {hash:#018x}");
    }
}

/// The same for the plant through stick–slip cycles (break-aways, crossings, both joints at
/// rest), at the default substep and at coarse ones that put several events in one substep.
#[test]
fn stick_slip_integration_is_bitwise_unchanged() {
    let mut got = Vec::new();
    for (amp, max_substep) in
        [(v(1.0, 0.1), 5e-5), (v(1.0, 0.1), 1e-3), (v(0.8, 0.004), 2.5e-4), (v(0.0, 0.01), 1e-4)]
    {
        let d = Disturbance { amplitude: amp, frequency: 10.0 };
        let mut s = ArmState::new(v(0.2, 0.2), v(0.0, 0.0));
        let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
        let comm = 1e-3;
        for k in 0..3000 {
            let t = k as f64 * comm;
            let tau = v(0.3 * robot_arm_fmu::math::sin(2.0 * t), 0.0);
            s = integrate_arm(&ArmParameters::TRUE, &d, &s, &tau, t, comm, max_substep).unwrap();
            for x in [s.q[0], s.q[1], s.qd[0], s.qd[1], s.stuck[0] as u8 as f64, s.stuck[1] as u8 as f64] {
                for byte in x.to_bits().to_le_bytes() {
                    hash = (hash ^ byte as u64).wrapping_mul(0x0000_0100_0000_01b3);
                }
            }
        }
        got.push(hash);
    }
    println!("{got:#018x?}");
    let want: [u64; 4] = [0x6b6ddefa7137c56b, 0xb13583b8c9974332, 0x5749410e590568f8, 0x5e09927bafea2396];
    assert_eq!(got, want, "{got:#018x?}");
}

// ---------------------------------------------------------------------------------------------
// Substep counts robust to round-off in h
// ---------------------------------------------------------------------------------------------

/// t_{k+1} = fl(t_k + h) from t_0 = 0, k = 0..=n: the communication points of OMSimulator,
/// whose steps h_k = t_{k+1} − t_k differ from h by up to ~1e-11 relative.
fn accumulated_times(h: f64, n: usize) -> Vec<f64> {
    let mut t = vec![0.0; n + 1];
    for k in 0..n {
        t[k + 1] = t[k] + h;
    }
    t
}

/// (t_k, h_k) of a sequence of communication points.
fn steps_of(times: &[f64]) -> impl Iterator<Item = (f64, f64)> + '_ {
    times.windows(2).map(|w| (w[0], w[1] - w[0]))
}

/// Gains whose substep is exactly h/n for h = `h_over_n`·n (the count is on a boundary).
fn boundary_gains(h1: f64, epsilon: f64) -> ObserverGains {
    ObserverGains { h1, h2: h1, h3: 1.0, epsilon }
}

/// Every h_k of the OMSimulator sequences gets the substep count of the exact h: for the plant
/// (internal_step = h = 5e-5 and = 0.01) and for both observers at their FMU substep, with
/// counts exactly on a boundary (h = n·max_substep).
#[test]
fn substep_counts_are_robust_to_round_off_in_h() {
    let paper = HighGainObserver::max_substep(&boundary_gains(1.0, 1e-3));
    let extended = ExtendedHighGainObserver::max_substep(&boundary_gains(3.0, 3e-3));
    let beyond = ExtendedHighGainObserver::max_substep(&boundary_gains(3.0, 0.002));
    for (name, h, max_substep, n, t_end) in [
        ("plant, internal_step = h = 5e-5", 5e-5, 5e-5, 1.0, 10.0),
        ("plant, internal_step = h = 0.01", 0.01, 0.01, 1.0, 200.0),
        ("paper observer, h = max_substep", paper, paper, 1.0, 10.0),
        ("extended observer, h = 2 max_substep", 2.0 * extended, extended, 2.0, 10.0),
        ("beyond observer (eps 2 ms), h = 5e-5", 5e-5, beyond, 2.0, 10.0),
    ] {
        assert_eq!(substep_count(h, max_substep), Ok(n), "{name}: exact h");
        let times = accumulated_times(h, (t_end / h).round() as usize);
        let mut worst = 0.0f64;
        for (t, hk) in steps_of(&times) {
            worst = worst.max((hk / h - 1.0).abs());
            assert_eq!(substep_count(hk, max_substep), Ok(n), "{name}: t = {t}, h_k = {hk:e}");
        }
        eprintln!("{name}: max |h_k/h - 1| = {worst:.1e} over {t_end} s, always {n} substep(s)");
        // at 50 µs, more than the slack of the old rule ceil(h/max_substep·(1 − 1e-12))
        assert!(h > 1e-3 || worst > 1e-12, "{name}: {worst:e}");
    }
}

/// The same through the model API (`Model::do_step` with t_k, h_k as OMSimulator calls it):
/// TwoLinkArm with internal_step = h is bitwise the plant forced to one substep per step, and
/// OftcController (paper and extended law) is bitwise its equations integrated in the count of
/// the exact h.
#[test]
fn models_take_the_exact_h_substep_count_under_round_off() {
    use closed_loop::{Value::*, set};
    use robot_arm_fmu::fmi::model::{Model, with_start_values};
    use robot_arm_fmu::models::{OftcController, TwoLinkArm};

    for (h, t_end) in [(5e-5, 4.0), (0.01, 200.0)] {
        let times = accumulated_times(h, (t_end / h).round() as usize);
        let mut a: TwoLinkArm = with_start_values();
        set(&mut a, "internal_step", Real(h));
        let mut one = a.clone();
        one.internal_step = 1.0; // one substep per step whatever h_k
        a.initialize(0.0).unwrap();
        one.initialize(0.0).unwrap();
        for (t, hk) in steps_of(&times) {
            let tau = v(0.3 * (2.0 * t).sin(), 0.01 * (3.0 * t).cos());
            a.tau = tau;
            one.tau = tau;
            a.do_step(t, hk).unwrap();
            one.do_step(t, hk).unwrap();
            assert_eq!(a.state, one.state, "h = {h}, t = {t}");
        }
    }

    /// OftcController with `params` against its equations with `n` substeps per step.
    fn check<O: Observer>(params: &[(&str, closed_loop::Value)], h: f64, n: f64) {
        let mut m: OftcController = with_start_values();
        for &(name, value) in params {
            set(&mut m, name, value);
        }
        let q_at = |t: f64| v(0.2 + 0.8 * (6.0 * t).sin(), 0.2 + 0.9 * (6.5 * t).sin());
        m.q = q_at(0.0);
        m.reference = paper_reference(0.0);
        m.initialize(0.0).unwrap();
        let model = scaled_inertia(&m.nominal, m.model_inertia_scale);
        let mut obs = O::from_estimate(&ObserverEstimate::new(q_at(0.0)));
        for (t, hk) in steps_of(&accumulated_times(h, (2.0 / h).round() as usize)) {
            let (q, r) = (q_at(t), paper_reference(t));
            m.q = q;
            m.reference = r;
            m.do_step(t, hk).unwrap();
            let at = NominalAt::new(&model, &q);
            let tau = oftc_torque(&at, &m.gains, &m.options, obs.qd_hat(), obs.lumped_uncertainty(), &r);
            let held = HeldInputs::new(&at, &m.observer_gains, m.observer_friction, &tau);
            obs = obs.advanced(&held, hk, hk / n).unwrap();
            assert_eq!(m.tau, tau, "t = {t}");
            assert_eq!(m.observer, obs.estimate(), "t = {t}");
        }
    }
    let g = boundary_gains(1.0, 1e-3);
    check::<HighGainObserver>(&[("epsilon", Real(g.epsilon))], HighGainObserver::max_substep(&g), 1.0);
    let g = boundary_gains(3.0, 3e-3);
    let extended = [("law", Integer(1)), ("h1", Real(3.0)), ("h2", Real(3.0)), ("epsilon", Real(g.epsilon))];
    check::<ExtendedHighGainObserver>(&extended, 2.0 * ExtendedHighGainObserver::max_substep(&g), 2.0);
    let beyond = [
        ("law", Integer(1)),
        ("h1", Real(3.0)),
        ("h2", Real(3.0)),
        ("epsilon", Real(0.002)),
        ("model_inertia_scale", Real(0.175)),
        ("Kd[1]", Real(12.5)),
        ("Kd[2]", Real(12.5)),
        ("observer_friction", Boolean(true)),
        ("friction_compensation", Boolean(true)),
        ("tau_max", Real(250.0)),
    ];
    check::<ExtendedHighGainObserver>(&beyond, 5e-5, 2.0);
}
