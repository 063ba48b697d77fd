//! FidcController: the finite-time state-feedback controller eq. (25), the paper's baseline.
//! Needs the measured velocities.

use crate::control::{FiniteTimeGains, Reference, fidc_torque};
use crate::dynamics::{ArmParameters, Vec2, component};
use crate::fmi::model::{Model, SeDeclaration, StateFields, Unit::*, Variable};
use crate::models::nonfinite;
use crate::{real, real_output};

#[derive(Clone, Debug, Default)]
pub struct FidcController {
    pub q: Vec2,
    pub qd: Vec2,
    pub reference: Reference,
    pub gains: FiniteTimeGains,
    pub nominal: ArmParameters,
    pub tau: Vec2,
}

/// tau[i] in Initialization Mode: row i of eq. (25).
/// Row 1 also depends on p1 (through m11); row 2 does not.
macro_rules! tau_dependencies {
    ($fv:literal, $fc:literal $(, $p1:literal)?) => {
        ["q[1]", "q[2]", "qd[1]", "qd[2]", "q_ref[1]", "q_ref[2]", "qd_ref[1]", "qd_ref[2]", "qdd_ref[1]", "qdd_ref[2]",
         "Kp[1]", "Kp[2]", "Kd[1]", "Kd[2]", "alpha1", $($p1,)? "p_nom[2]", "p_nom[3]", "p_nom[4]", $fv, $fc]
    };
}

impl FidcController {
    fn torque(&self) -> Result<Vec2, String> {
        let tau = fidc_torque(&self.nominal, &self.gains, &self.q, &self.qd, &self.reference);
        nonfinite("tau", &tau)?;
        Ok(tau)
    }
}

impl Model for FidcController {
    const MODEL_IDENTIFIER: &'static str = "FidcController";
    const DESCRIPTION: &'static str =
        "Finite-time state-feedback tracking controller (FIDC, the paper's baseline) for a 2-joint arm";
    const DOCUMENTATION_HTML: &'static str = include_str!("fidc_controller.html");

    /// Scheduled Execution at the 1 ms the sampled law is designed for (FMI 3.0).
    const SCHEDULED_EXECUTION: Option<SeDeclaration> = Some(SeDeclaration { interval: 1e-3 });
    const VARIABLES: &'static [Variable<Self>] = &[
        real!(
            "q[1]",
            Input,
            Continuous,
            Some(Rad),
            0.0,
            [-1e4, 1e4],
            |m| m.q[0],
            "Measured angle of joint 1, sampled at the start of each step"
        ),
        real!(
            "q[2]",
            Input,
            Continuous,
            Some(Rad),
            0.0,
            [-1e4, 1e4],
            |m| m.q[1],
            "Measured angle of joint 2, sampled at the start of each step"
        ),
        real!(
            "qd[1]",
            Input,
            Continuous,
            Some(RadPerSecond),
            0.0,
            [-1e5, 1e5],
            |m| m.qd[0],
            "Measured velocity of joint 1, sampled at the start of each step"
        ),
        real!(
            "qd[2]",
            Input,
            Continuous,
            Some(RadPerSecond),
            0.0,
            [-1e5, 1e5],
            |m| m.qd[1],
            "Measured velocity of joint 2, sampled at the start of each step"
        ),
        real!(
            "q_ref[1]",
            Input,
            Continuous,
            Some(Rad),
            0.0,
            [-1e4, 1e4],
            |m| m.reference.q[0],
            "Reference angle q_d of joint 1"
        ),
        real!(
            "q_ref[2]",
            Input,
            Continuous,
            Some(Rad),
            0.0,
            [-1e4, 1e4],
            |m| m.reference.q[1],
            "Reference angle q_d of joint 2"
        ),
        real!(
            "qd_ref[1]",
            Input,
            Continuous,
            Some(RadPerSecond),
            0.0,
            [-1e5, 1e5],
            |m| m.reference.qd[0],
            "Reference velocity of joint 1"
        ),
        real!(
            "qd_ref[2]",
            Input,
            Continuous,
            Some(RadPerSecond),
            0.0,
            [-1e5, 1e5],
            |m| m.reference.qd[1],
            "Reference velocity of joint 2"
        ),
        real!(
            "qdd_ref[1]",
            Input,
            Continuous,
            Some(RadPerSecondSquared),
            0.0,
            [-1e7, 1e7],
            |m| m.reference.qdd[0],
            "Reference acceleration of joint 1"
        ),
        real!(
            "qdd_ref[2]",
            Input,
            Continuous,
            Some(RadPerSecondSquared),
            0.0,
            [-1e7, 1e7],
            |m| m.reference.qdd[1],
            "Reference acceleration of joint 2"
        ),
        real_output!(
            "tau[1]",
            Some(NewtonMetre),
            |m| m.tau[0],
            tau_dependencies!("fv_nom[1]", "fc_nom[1]", "p_nom[1]"),
            "Control torque of joint 1: computed from the inputs at the step's start t and held over [t, t+h]"
        ),
        real_output!(
            "tau[2]",
            Some(NewtonMetre),
            |m| m.tau[1],
            tau_dependencies!("fv_nom[2]", "fc_nom[2]"),
            "Control torque of joint 2: computed from the inputs at the step's start t and held over [t, t+h]"
        ),
        real!(
            "Kp[1]",
            Parameter,
            Tunable,
            None,
            component(&FiniteTimeGains::FIDC_PAPER.kp, 0),
            [0.0, 1e9],
            |m| m.gains.kp[0],
            "Proportional gain of joint 1"
        ),
        real!(
            "Kp[2]",
            Parameter,
            Tunable,
            None,
            component(&FiniteTimeGains::FIDC_PAPER.kp, 1),
            [0.0, 1e9],
            |m| m.gains.kp[1],
            "Proportional gain of joint 2"
        ),
        real!(
            "Kd[1]",
            Parameter,
            Tunable,
            None,
            component(&FiniteTimeGains::FIDC_PAPER.kd, 0),
            [0.0, 1e9],
            |m| m.gains.kd[0],
            "Derivative gain of joint 1"
        ),
        real!(
            "Kd[2]",
            Parameter,
            Tunable,
            None,
            component(&FiniteTimeGains::FIDC_PAPER.kd, 1),
            [0.0, 1e9],
            |m| m.gains.kd[1],
            "Derivative gain of joint 2"
        ),
        real!(
            "alpha1",
            Parameter,
            Tunable,
            None,
            FiniteTimeGains::FIDC_PAPER.alpha1,
            [0.01, 1.0],
            |m| m.gains.alpha1,
            "Finite-time exponent alpha1 in (0, 1]; alpha2 = 2 alpha1 / (alpha1 + 1)"
        ),
        real!(
            "p_nom[1]",
            Parameter,
            Fixed,
            Some(KilogramMetreSquared),
            ArmParameters::NOMINAL.p[0],
            [-10.0, 10.0],
            |m| m.nominal.p[0],
            "Nominal p1 of the controller's model M0, C0"
        ),
        real!(
            "p_nom[2]",
            Parameter,
            Fixed,
            Some(KilogramMetreSquared),
            ArmParameters::NOMINAL.p[1],
            [-10.0, 10.0],
            |m| m.nominal.p[1],
            "Nominal p2"
        ),
        real!(
            "p_nom[3]",
            Parameter,
            Fixed,
            Some(KilogramMetreSquared),
            ArmParameters::NOMINAL.p[2],
            [-10.0, 10.0],
            |m| m.nominal.p[2],
            "Nominal p3"
        ),
        real!(
            "p_nom[4]",
            Parameter,
            Fixed,
            Some(KilogramMetreSquared),
            ArmParameters::NOMINAL.p[3],
            [-10.0, 10.0],
            |m| m.nominal.p[3],
            "Nominal p4"
        ),
        real!(
            "fv_nom[1]",
            Parameter,
            Fixed,
            Some(NewtonMetreSecondPerRad),
            component(&ArmParameters::NOMINAL.fv, 0),
            [0.0, 1e3],
            |m| m.nominal.fv[0],
            "Nominal viscous friction of joint 1 (F0)"
        ),
        real!(
            "fv_nom[2]",
            Parameter,
            Fixed,
            Some(NewtonMetreSecondPerRad),
            component(&ArmParameters::NOMINAL.fv, 1),
            [0.0, 1e3],
            |m| m.nominal.fv[1],
            "Nominal viscous friction of joint 2 (F0)"
        ),
        real!(
            "fc_nom[1]",
            Parameter,
            Fixed,
            Some(NewtonMetre),
            component(&ArmParameters::NOMINAL.fc, 0),
            [0.0, 1e3],
            |m| m.nominal.fc[0],
            "Nominal Coulomb friction of joint 1 (F0)"
        ),
        real!(
            "fc_nom[2]",
            Parameter,
            Fixed,
            Some(NewtonMetre),
            component(&ArmParameters::NOMINAL.fc, 1),
            [0.0, 1e3],
            |m| m.nominal.fc[1],
            "Nominal Coulomb friction of joint 2 (F0)"
        ),
    ];

    fn validate_parameters(&self) -> Result<(), String> {
        self.nominal.validate().map_err(|e| format!("nominal model: {e}"))
    }

    fn initialize(&mut self, _start_time: f64) -> Result<(), String> {
        self.tau = self.torque()?;
        Ok(())
    }

    fn do_step(&mut self, _t: f64, _h: f64) -> Result<(), String> {
        self.tau = self.torque()?;
        Ok(())
    }

    fn internal_state(&mut self, fields: &mut dyn StateFields) -> Result<(), String> {
        fields.vec2("tau", &mut self.tau)
    }
}
