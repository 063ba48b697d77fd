//! OftcController: the finite-time output-feedback controller eq. (23) with the high-gain
//! observer eq. (22). Needs only the measured angles.

use crate::control::{FiniteTimeGains, HighGainObserver, ObserverGains, Reference, oftc_torque};
use crate::dynamics::{ArmParameters, Vec2};
use crate::fmi::model::{Model, Unit::*, Variable};
use crate::models::nonfinite;
use crate::{boolean_parameter, real, real_output};

#[derive(Clone, Debug)]
pub struct OftcController {
    pub q: Vec2,
    pub reference: Reference,
    pub gains: FiniteTimeGains,
    pub observer_gains: ObserverGains,
    pub nominal: ArmParameters,
    pub observer_friction: bool,
    pub observer: HighGainObserver,
    pub tau: Vec2,
}

/// tau[i] in Initialization Mode: eq. (23) with q̂̇ = 0, row i.
macro_rules! tau_dependencies {
    (1) => { ["q[1]", "q[2]", "q_ref[1]", "qd_ref[1]", "qd_ref[2]", "qdd_ref[1]", "qdd_ref[2]",
              "Kp[1]", "Kd[1]", "alpha1", "p_nom[1]", "p_nom[2]", "p_nom[3]", "p_nom[4]"] };
    (2) => { ["q[2]", "q_ref[2]", "qd_ref[1]", "qd_ref[2]", "qdd_ref[1]", "qdd_ref[2]",
              "Kp[2]", "Kd[2]", "alpha1", "p_nom[2]", "p_nom[3]", "p_nom[4]"] };
}

impl OftcController {
    /// RK4 substep of the observer: a small fraction of its time constant ε/h1.
    fn observer_substep(&self) -> f64 {
        let g = &self.observer_gains;
        0.05 * g.epsilon / g.h1.max(g.h2.sqrt()).max(1.0)
    }

    fn torque(&self) -> Result<Vec2, String> {
        let tau = oftc_torque(&self.nominal, &self.gains, &self.q, &self.observer.qd_hat, &self.reference);
        nonfinite("tau", &tau)?;
        Ok(tau)
    }
}

impl Model for OftcController {
    const MODEL_IDENTIFIER: &'static str = "OftcController";
    const DESCRIPTION: &'static str = "Finite-time output-feedback tracking controller (OFTC) with a nonlinear high-gain observer, for a 2-joint arm";
    const DOCUMENTATION_HTML: &'static str = include_str!("oftc_controller.html");

    const VARIABLES: &'static [Variable<Self>] = &[
        real!("q[1]", Input, Continuous, Some(Rad), 0.0, [-1e4, 1e4], |m| m.q[0], "Measured angle of joint 1, sampled at the start of each step"),
        real!("q[2]", Input, Continuous, Some(Rad), 0.0, [-1e4, 1e4], |m| m.q[1], "Measured angle of joint 2, sampled at the start of each step"),
        real!("q_ref[1]", Input, Continuous, Some(Rad), 0.0, [-1e4, 1e4], |m| m.reference.q[0], "Reference angle q_d of joint 1"),
        real!("q_ref[2]", Input, Continuous, Some(Rad), 0.0, [-1e4, 1e4], |m| m.reference.q[1], "Reference angle q_d of joint 2"),
        real!("qd_ref[1]", Input, Continuous, Some(RadPerSecond), 0.0, [-1e5, 1e5], |m| m.reference.qd[0], "Reference velocity of joint 1"),
        real!("qd_ref[2]", Input, Continuous, Some(RadPerSecond), 0.0, [-1e5, 1e5], |m| m.reference.qd[1], "Reference velocity of joint 2"),
        real!("qdd_ref[1]", Input, Continuous, Some(RadPerSecondSquared), 0.0, [-1e7, 1e7], |m| m.reference.qdd[0], "Reference acceleration of joint 1"),
        real!("qdd_ref[2]", Input, Continuous, Some(RadPerSecondSquared), 0.0, [-1e7, 1e7], |m| m.reference.qdd[1], "Reference acceleration of joint 2"),
        real_output!("tau[1]", Some(NewtonMetre), |m| m.tau[0], tau_dependencies!(1),
            "Control torque of joint 1: computed from the inputs at the step's start t and held over [t, t+h]"),
        real_output!("tau[2]", Some(NewtonMetre), |m| m.tau[1], tau_dependencies!(2),
            "Control torque of joint 2: computed from the inputs at the step's start t and held over [t, t+h]"),
        real_output!("q_hat[1]", Some(Rad), |m| m.observer.q_hat[0], ["q[1]"], "Observer estimate p1_hat of the angle of joint 1 at the end of the step"),
        real_output!("q_hat[2]", Some(Rad), |m| m.observer.q_hat[1], ["q[2]"], "Observer estimate p1_hat of the angle of joint 2 at the end of the step"),
        real_output!("qd_hat[1]", Some(RadPerSecond), |m| m.observer.qd_hat[0], [], "Observer estimate p2_hat of the velocity of joint 1 at the end of the step"),
        real_output!("qd_hat[2]", Some(RadPerSecond), |m| m.observer.qd_hat[1], [], "Observer estimate p2_hat of the velocity of joint 2 at the end of the step"),
        real!("Kp[1]", Parameter, Tunable, None, 100.0, [0.0, 1e9], |m| m.gains.kp[0], "Proportional gain of joint 1"),
        real!("Kp[2]", Parameter, Tunable, None, 100.0, [0.0, 1e9], |m| m.gains.kp[1], "Proportional gain of joint 2"),
        real!("Kd[1]", Parameter, Tunable, None, 50.0, [0.0, 1e9], |m| m.gains.kd[0], "Derivative gain of joint 1"),
        real!("Kd[2]", Parameter, Tunable, None, 50.0, [0.0, 1e9], |m| m.gains.kd[1], "Derivative gain of joint 2"),
        real!("alpha1", Parameter, Tunable, None, 0.8, [0.01, 1.0], |m| m.gains.alpha1,
            "Finite-time exponent alpha1 in (0, 1]; alpha2 = 2 alpha1 / (alpha1 + 1)"),
        real!("h1", Parameter, Tunable, None, 1.0, [1e-6, 1e6], |m| m.observer_gains.h1, "Observer gain h1 (h1, h2 > 0 make s^2 + h1 s + h2 Hurwitz)"),
        real!("h2", Parameter, Tunable, None, 1.0, [1e-6, 1e6], |m| m.observer_gains.h2, "Observer gain h2"),
        real!("epsilon", Parameter, Tunable, Some(Second), 0.01, [1e-6, 10.0], |m| m.observer_gains.epsilon,
            "Observer small parameter epsilon: error dynamics scale as 1/epsilon"),
        real!("p_nom[1]", Parameter, Fixed, Some(KilogramMetreSquared), 0.0268, [-10.0, 10.0], |m| m.nominal.p[0], "Nominal p1 of the controller's model M0, C0"),
        real!("p_nom[2]", Parameter, Fixed, Some(KilogramMetreSquared), 0.01528, [-10.0, 10.0], |m| m.nominal.p[1], "Nominal p2"),
        real!("p_nom[3]", Parameter, Fixed, Some(KilogramMetreSquared), -0.00025, [-10.0, 10.0], |m| m.nominal.p[2], "Nominal p3"),
        real!("p_nom[4]", Parameter, Fixed, Some(KilogramMetreSquared), 0.0041, [-10.0, 10.0], |m| m.nominal.p[3], "Nominal p4"),
        real!("fv_nom[1]", Parameter, Fixed, Some(NewtonMetreSecondPerRad), 0.6144, [0.0, 1e3], |m| m.nominal.fv[0],
            "Nominal viscous friction of joint 1 (used by the observer if observer_friction)"),
        real!("fv_nom[2]", Parameter, Fixed, Some(NewtonMetreSecondPerRad), 0.012, [0.0, 1e3], |m| m.nominal.fv[1], "Nominal viscous friction of joint 2"),
        real!("fc_nom[1]", Parameter, Fixed, Some(NewtonMetre), 0.8575, [0.0, 1e3], |m| m.nominal.fc[0],
            "Nominal Coulomb friction of joint 1 (used by the observer if observer_friction)"),
        real!("fc_nom[2]", Parameter, Fixed, Some(NewtonMetre), 0.0447, [0.0, 1e3], |m| m.nominal.fc[1], "Nominal Coulomb friction of joint 2"),
        boolean_parameter!("observer_friction", Fixed, false, |m| m.observer_friction,
            "If true, the observer's H also subtracts the nominal friction F0(p2_hat); false is the paper's eq. (22)"),
    ];

    fn blank() -> Self {
        OftcController {
            q: Vec2::zeros(),
            reference: Reference { q: Vec2::zeros(), qd: Vec2::zeros(), qdd: Vec2::zeros() },
            gains: FiniteTimeGains::OFTC_PAPER,
            observer_gains: ObserverGains::PAPER,
            nominal: ArmParameters::NOMINAL,
            observer_friction: false,
            observer: HighGainObserver::new(Vec2::zeros()),
            tau: Vec2::zeros(),
        }
    }

    fn validate_parameters(&self) -> Result<(), String> {
        self.nominal.validate().map_err(|e| format!("nominal model: {e}"))
    }

    fn initialize(&mut self, _start_time: f64) -> Result<(), String> {
        // p1_hat(t0) = measured q(t0), p2_hat(t0) = 0.
        self.observer = HighGainObserver::new(self.q);
        self.tau = self.torque()?;
        Ok(())
    }

    fn do_step(&mut self, _t: f64, h: f64) -> Result<(), String> {
        let tau = self.torque()?;
        let observer = self.observer.advanced(
            &self.nominal,
            &self.observer_gains,
            self.observer_friction,
            &self.q,
            &tau,
            h,
            self.observer_substep(),
        )?;
        self.tau = tau;
        self.observer = observer;
        Ok(())
    }

    const INTERNAL_STATE_LEN: usize = 6;

    fn internal_state(&self, out: &mut [f64]) {
        let (o, t) = (&self.observer, &self.tau);
        out.copy_from_slice(&[o.q_hat[0], o.q_hat[1], o.qd_hat[0], o.qd_hat[1], t[0], t[1]]);
    }

    fn set_internal_state(&mut self, x: &[f64]) -> Result<(), String> {
        let observer = HighGainObserver { q_hat: Vec2::new(x[0], x[1]), qd_hat: Vec2::new(x[2], x[3]) };
        let tau = Vec2::new(x[4], x[5]);
        nonfinite("q_hat", &observer.q_hat)?;
        nonfinite("qd_hat", &observer.qd_hat)?;
        nonfinite("tau", &tau)?;
        (self.observer, self.tau) = (observer, tau);
        Ok(())
    }
}
