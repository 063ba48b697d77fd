//! TwoLinkArm: the plant, eq. (24), with the disturbance torque added to the input.

use crate::dynamics::{ArmParameters, ArmState, Disturbance, Vec2, integrate_arm};
use crate::fmi::model::{MeDeclaration, Model, Unit::*, Variable};

pub use super::two_link_arm_me::{DER_QD_INITIAL_DEPENDENCIES, EVENT_INDICATORS, Hybrid};
use crate::models::nonfinite;
use crate::{real, real_derivative, real_output};

#[derive(Clone, Debug)]
pub struct TwoLinkArm {
    pub tau: Vec2,
    pub params: ArmParameters,
    pub disturbance: Disturbance,
    pub q0: Vec2,
    pub qd0: Vec2,
    pub internal_step: f64,
    pub state: ArmState,
    /// Time and stick/slip modes of the state (the discrete state of Model Exchange).
    pub hybrid: Hybrid,
}

impl Model for TwoLinkArm {
    const MODEL_IDENTIFIER: &'static str = "TwoLinkArm";
    const DESCRIPTION: &'static str = "Planar 2-joint robot arm (inertia coupling, Coriolis, viscous + Coulomb friction, sinusoidal disturbance torque)";
    const DOCUMENTATION_HTML: &'static str = include_str!("two_link_arm.html");

    const VARIABLES: &'static [Variable<Self>] = &[
        real!("tau[1]", Input, Continuous, Some(NewtonMetre), 0.0, [-1e6, 1e6], |m| m.tau[0],
            "Control torque on joint 1, held over each communication step"),
        real!("tau[2]", Input, Continuous, Some(NewtonMetre), 0.0, [-1e6, 1e6], |m| m.tau[1],
            "Control torque on joint 2, held over each communication step"),
        real_output!("q[1]", Some(Rad), |m| m.state.q[0], ["q0[1]"], "Angle of joint 1 at the end of the last step"),
        real_output!("q[2]", Some(Rad), |m| m.state.q[1], ["q0[2]"], "Angle of joint 2 at the end of the last step"),
        real_output!("qd[1]", Some(RadPerSecond), |m| m.state.qd[0], ["qd0[1]"], "Velocity of joint 1 at the end of the last step"),
        real_output!("qd[2]", Some(RadPerSecond), |m| m.state.qd[1], ["qd0[2]"], "Velocity of joint 2 at the end of the last step"),
        real!("p[1]", Parameter, Fixed, Some(KilogramMetreSquared), 0.0289, [-10.0, 10.0], |m| m.params.p[0],
            "Minimal inertial parameter p1 (m11 = p1 + p2 + 2 p3 cos q2 - 2 p4 sin q2)"),
        real!("p[2]", Parameter, Fixed, Some(KilogramMetreSquared), 0.0029, [-10.0, 10.0], |m| m.params.p[1],
            "Minimal inertial parameter p2 (m22 = p2)"),
        real!("p[3]", Parameter, Fixed, Some(KilogramMetreSquared), -0.0035, [-10.0, 10.0], |m| m.params.p[2],
            "Minimal inertial parameter p3 (cos q2 coupling)"),
        real!("p[4]", Parameter, Fixed, Some(KilogramMetreSquared), 0.0079, [-10.0, 10.0], |m| m.params.p[3],
            "Minimal inertial parameter p4 (sin q2 coupling)"),
        real!("fv[1]", Parameter, Fixed, Some(NewtonMetreSecondPerRad), 0.5279, [0.0, 1e3], |m| m.params.fv[0],
            "Viscous friction coefficient of joint 1"),
        real!("fv[2]", Parameter, Fixed, Some(NewtonMetreSecondPerRad), 0.001, [0.0, 1e3], |m| m.params.fv[1],
            "Viscous friction coefficient of joint 2"),
        real!("fc[1]", Parameter, Fixed, Some(NewtonMetre), 0.6996, [0.0, 1e3], |m| m.params.fc[0],
            "Coulomb friction torque of joint 1 (fc sgn(qd), with stiction at qd = 0)"),
        real!("fc[2]", Parameter, Fixed, Some(NewtonMetre), 0.002, [0.0, 1e3], |m| m.params.fc[1],
            "Coulomb friction torque of joint 2 (fc sgn(qd), with stiction at qd = 0)"),
        real!("dist_amp[1]", Parameter, Tunable, Some(NewtonMetre), 0.2, [-1e3, 1e3], |m| m.disturbance.amplitude[0],
            "Amplitude a1 of the disturbance a1 sin(dist_freq t) added to tau[1]"),
        real!("dist_amp[2]", Parameter, Tunable, Some(NewtonMetre), 0.1, [-1e3, 1e3], |m| m.disturbance.amplitude[1],
            "Amplitude a2 of the disturbance a2 sin(dist_freq t) added to tau[2]"),
        real!("dist_freq", Parameter, Tunable, Some(RadPerSecond), 10.0, [0.0, 1e5], |m| m.disturbance.frequency,
            "Angular frequency of the disturbance, evaluated in continuous time"),
        real!("q0[1]", Parameter, Fixed, Some(Rad), 0.2, [-100.0, 100.0], |m| m.q0[0], "Initial angle of joint 1"),
        real!("q0[2]", Parameter, Fixed, Some(Rad), 0.2, [-100.0, 100.0], |m| m.q0[1], "Initial angle of joint 2"),
        real!("qd0[1]", Parameter, Fixed, Some(RadPerSecond), 0.0, [-1e4, 1e4], |m| m.qd0[0], "Initial velocity of joint 1"),
        real!("qd0[2]", Parameter, Fixed, Some(RadPerSecond), 0.0, [-1e4, 1e4], |m| m.qd0[1], "Initial velocity of joint 2"),
        real!("internal_step", Parameter, Fixed, Some(Second), 5e-5, [1e-8, 1e-2], |m| m.internal_step,
            "Longest internal RK4 step; each communication step is split into equal steps no longer than this"),
        // ---- Model Exchange: the state derivatives (appended: earlier value references stay) ----
        real_derivative!("der(q[1])", Some(RadPerSecond), of "q[1]", |m| m.state_derivative(0), ["qd[1]"], ["qd0[1]"],
            "Derivative of q[1]: qd[1], or 0 while joint 1 is stuck"),
        real_derivative!("der(q[2])", Some(RadPerSecond), of "q[2]", |m| m.state_derivative(1), ["qd[2]"], ["qd0[2]"],
            "Derivative of q[2]: qd[2], or 0 while joint 2 is stuck"),
        real_derivative!("der(qd[1])", Some(RadPerSecondSquared), of "qd[1]", |m| m.state_derivative(2),
            ["q[2]", "qd[1]", "qd[2]", "tau[1]", "tau[2]"], DER_QD_INITIAL_DEPENDENCIES,
            "Acceleration of joint 1 from eq. (24) in the current stick/slip modes"),
        real_derivative!("der(qd[2])", Some(RadPerSecondSquared), of "qd[2]", |m| m.state_derivative(3),
            ["q[2]", "qd[1]", "qd[2]", "tau[1]", "tau[2]"], DER_QD_INITIAL_DEPENDENCIES,
            "Acceleration of joint 2 from eq. (24) in the current stick/slip modes"),
    ];

    fn blank() -> Self {
        TwoLinkArm {
            tau: Vec2::zeros(),
            params: ArmParameters::TRUE,
            disturbance: Disturbance { amplitude: Vec2::zeros(), frequency: 0.0 },
            q0: Vec2::zeros(),
            qd0: Vec2::zeros(),
            internal_step: 1e-5,
            state: ArmState::new(Vec2::zeros(), Vec2::zeros()),
            hybrid: Hybrid::default(),
        }
    }

    fn validate_parameters(&self) -> Result<(), String> {
        self.params.validate()
    }

    fn initialize(&mut self, _start_time: f64) -> Result<(), String> {
        self.state = ArmState::new(self.q0, self.qd0);
        self.hybrid.t = _start_time;
        self.decide_modes();
        Ok(())
    }

    fn do_step(&mut self, t: f64, h: f64) -> Result<(), String> {
        self.state = integrate_arm(&self.params, &self.disturbance, &self.state, &self.tau, t, h, self.internal_step)?;
        self.hybrid.t = t + h;
        self.decide_modes();
        Ok(())
    }

    const INTERNAL_STATE_LEN: usize = 6;

    fn internal_state(&self, out: &mut [f64]) {
        let s = &self.state;
        out.copy_from_slice(&[s.q[0], s.q[1], s.qd[0], s.qd[1], s.stuck[0] as u8 as f64, s.stuck[1] as u8 as f64]);
    }

    fn set_internal_state(&mut self, x: &[f64]) -> Result<(), String> {
        let flag = |v: f64| if v == 0.0 || v == 1.0 { Ok(v == 1.0) } else { Err(format!("stick flag {v} is not 0 or 1")) };
        let stuck = [flag(x[4])?, flag(x[5])?];
        let state = ArmState { q: Vec2::new(x[0], x[1]), qd: Vec2::new(x[2], x[3]), stuck };
        nonfinite("q", &state.q)?;
        nonfinite("qd", &state.qd)?;
        if (stuck[0] && state.qd[0] != 0.0) || (stuck[1] && state.qd[1] != 0.0) {
            return Err("a stuck joint must have zero velocity".into());
        }
        self.state = state;
        Ok(())
    }

    const DISCRETE_STATE_LEN: usize = 3;

    fn discrete_state(&self, out: &mut [f64]) {
        self.hybrid.write(out);
    }

    fn set_discrete_state(&mut self, x: &[f64]) -> Result<(), String> {
        self.hybrid = Hybrid::read(x)?;
        Ok(())
    }

    const MODEL_EXCHANGE: Option<MeDeclaration> = Some(MeDeclaration {
        states: &["q[1]", "q[2]", "qd[1]", "qd[2]"],
        event_indicators: EVENT_INDICATORS,
    });
}
