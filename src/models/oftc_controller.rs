//! OftcController: the finite-time output-feedback controller eq. (23) with the high-gain
//! observer eq. (22). Needs only the measured angles.

use crate::control::sampled::{
    AdaptOptions, DELAY_AUTO, MAX_BACKOFFS, NTHETA, PROBE_DEFAULT, SampledGains, SampledState,
};
use crate::control::{
    Action, FiniteTimeGains, Law, LawInputs, LawOutputs, ObserverEstimate, ObserverGains, OftcOptions,
    Reference,
};
use crate::dynamics::{ArmParameters, Vec2, component};
use crate::fmi::model::{Model, SeDeclaration, StateFields, Unit::*, Variable};
use crate::{boolean_parameter, integer_parameter, real, real_output};

#[derive(Clone, Debug, Default)]
pub struct OftcController {
    pub q: Vec2,
    pub reference: Reference,
    pub gains: FiniteTimeGains,
    /// h1, h2, epsilon (and h3, used by the extended observer only).
    pub observer_gains: ObserverGains,
    pub nominal: ArmParameters,
    pub observer_friction: bool,
    /// p1_hat, p2_hat and sigma_hat (0 unless the law's observer estimates it).
    pub observer: ObserverEstimate,
    pub tau: Vec2,
    // --- beyond the paper; the defaults select the paper's law exactly -------------------
    /// Which observer and law: [`LAW_PAPER`] or [`LAW_EXTENDED`] (the `law` parameter).
    pub law: i32,
    /// Scale s of the inertial parameters used by observer and control-law model terms.
    pub model_inertia_scale: f64,
    pub options: OftcOptions,
    // --- law = 2, sampled-data output feedback -------------------------------------------
    pub sampled_gains: SampledGains,
    pub adapt: AdaptOptions,
    /// ESO, parameter estimate, covariance and filters of law 2 (zeros unless law = 2).
    pub sampled: SampledState,
}

/// tau[i] in Initialization Mode: eq. (23) with q̂̇ = 0, row i (σ̂ = 0 and F0(0) = 0 there, so the
/// extended observer and the friction compensation add nothing; the saturation limits act only
/// beyond |τ| = 228 N.m; model_inertia_scale scales M0 and C0).
macro_rules! tau_dependencies {
    (1) => {
        [
            "q[1]",
            "q[2]",
            "q_ref[1]",
            "qd_ref[1]",
            "qd_ref[2]",
            "qdd_ref[1]",
            "qdd_ref[2]",
            "Kp[1]",
            "Kd[1]",
            "alpha1",
            "p_nom[1]",
            "p_nom[2]",
            "p_nom[3]",
            "p_nom[4]",
            "model_inertia_scale",
        ]
    };
    (2) => {
        [
            "q[2]",
            "q_ref[2]",
            "qd_ref[1]",
            "qd_ref[2]",
            "qdd_ref[1]",
            "qdd_ref[2]",
            "Kp[2]",
            "Kd[2]",
            "alpha1",
            "p_nom[2]",
            "p_nom[3]",
            "p_nom[4]",
            "model_inertia_scale",
        ]
    };
}

/// `law` = 0: the paper's high-gain observer eq. (22) and OFTC eq. (23).
pub const LAW_PAPER: i32 = Law::Paper as i32;
/// `law` = 1: Khalil's extended high-gain observer (third state sigma_hat, cancelled in τ).
pub const LAW_EXTENDED: i32 = Law::Extended as i32;
/// `law` = 2: the sampled-data law (discrete ESO, computed torque, online identification).
pub const LAW_SAMPLED: i32 = Law::Sampled as i32;

impl OftcController {
    /// Runs the law the `law` parameter selects; the model only dispatches.
    fn act(&mut self, action: Action) -> Result<(), String> {
        let inputs = LawInputs {
            q: &self.q,
            reference: &self.reference,
            gains: &self.gains,
            observer_gains: &self.observer_gains,
            observer_friction: self.observer_friction,
            nominal: &self.nominal,
            model_inertia_scale: self.model_inertia_scale,
            options: &self.options,
            sampled_gains: &self.sampled_gains,
            adapt: &self.adapt,
        };
        let outputs =
            LawOutputs { observer: &mut self.observer, tau: &mut self.tau, sampled: &mut self.sampled };
        Law::from_parameter(self.law)?.act(&inputs, outputs, action)
    }
}

impl Model for OftcController {
    const MODEL_IDENTIFIER: &'static str = "OftcController";
    const DESCRIPTION: &'static str = "Finite-time output-feedback tracking controller (OFTC) with a nonlinear high-gain observer, for a 2-joint arm";
    const DOCUMENTATION_HTML: &'static str = include_str!("oftc_controller.html");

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
            tau_dependencies!(1),
            "Control torque of joint 1: computed from the inputs at the step's start t and held over [t, t+h]"
        ),
        real_output!(
            "tau[2]",
            Some(NewtonMetre),
            |m| m.tau[1],
            tau_dependencies!(2),
            "Control torque of joint 2: computed from the inputs at the step's start t and held over [t, t+h]"
        ),
        real_output!(
            "q_hat[1]",
            Some(Rad),
            |m| m.observer.q_hat[0],
            ["q[1]"],
            "Observer estimate p1_hat of the angle of joint 1 at the end of the step"
        ),
        real_output!(
            "q_hat[2]",
            Some(Rad),
            |m| m.observer.q_hat[1],
            ["q[2]"],
            "Observer estimate p1_hat of the angle of joint 2 at the end of the step"
        ),
        real_output!(
            "qd_hat[1]",
            Some(RadPerSecond),
            |m| m.observer.qd_hat[0],
            [],
            "Observer estimate p2_hat of the velocity of joint 1 at the end of the step"
        ),
        real_output!(
            "qd_hat[2]",
            Some(RadPerSecond),
            |m| m.observer.qd_hat[1],
            [],
            "Observer estimate p2_hat of the velocity of joint 2 at the end of the step"
        ),
        real!(
            "Kp[1]",
            Parameter,
            Tunable,
            None,
            component(&FiniteTimeGains::OFTC_PAPER.kp, 0),
            [0.0, 1e9],
            |m| m.gains.kp[0],
            "Proportional gain of joint 1"
        ),
        real!(
            "Kp[2]",
            Parameter,
            Tunable,
            None,
            component(&FiniteTimeGains::OFTC_PAPER.kp, 1),
            [0.0, 1e9],
            |m| m.gains.kp[1],
            "Proportional gain of joint 2"
        ),
        real!(
            "Kd[1]",
            Parameter,
            Tunable,
            None,
            component(&FiniteTimeGains::OFTC_PAPER.kd, 0),
            [0.0, 1e9],
            |m| m.gains.kd[0],
            "Derivative gain of joint 1"
        ),
        real!(
            "Kd[2]",
            Parameter,
            Tunable,
            None,
            component(&FiniteTimeGains::OFTC_PAPER.kd, 1),
            [0.0, 1e9],
            |m| m.gains.kd[1],
            "Derivative gain of joint 2"
        ),
        real!(
            "alpha1",
            Parameter,
            Tunable,
            None,
            FiniteTimeGains::OFTC_PAPER.alpha1,
            [0.01, 1.0],
            |m| m.gains.alpha1,
            "Finite-time exponent alpha1 in (0, 1]; alpha2 = 2 alpha1 / (alpha1 + 1)"
        ),
        real!(
            "h1",
            Parameter,
            Tunable,
            None,
            ObserverGains::PAPER.h1,
            [1e-6, 1e6],
            |m| m.observer_gains.h1,
            "Observer gain h1 (h1, h2 > 0 make s^2 + h1 s + h2 Hurwitz)"
        ),
        real!(
            "h2",
            Parameter,
            Tunable,
            None,
            ObserverGains::PAPER.h2,
            [1e-6, 1e6],
            |m| m.observer_gains.h2,
            "Observer gain h2"
        ),
        real!(
            "epsilon",
            Parameter,
            Tunable,
            Some(Second),
            ObserverGains::PAPER.epsilon,
            [1e-6, 10.0],
            |m| m.observer_gains.epsilon,
            "Observer small parameter epsilon: error dynamics scale as 1/epsilon"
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
            "Nominal viscous friction of joint 1 (used by the observer if observer_friction)"
        ),
        real!(
            "fv_nom[2]",
            Parameter,
            Fixed,
            Some(NewtonMetreSecondPerRad),
            component(&ArmParameters::NOMINAL.fv, 1),
            [0.0, 1e3],
            |m| m.nominal.fv[1],
            "Nominal viscous friction of joint 2"
        ),
        real!(
            "fc_nom[1]",
            Parameter,
            Fixed,
            Some(NewtonMetre),
            component(&ArmParameters::NOMINAL.fc, 0),
            [0.0, 1e3],
            |m| m.nominal.fc[0],
            "Nominal Coulomb friction of joint 1 (used by the observer if observer_friction)"
        ),
        real!(
            "fc_nom[2]",
            Parameter,
            Fixed,
            Some(NewtonMetre),
            component(&ArmParameters::NOMINAL.fc, 1),
            [0.0, 1e3],
            |m| m.nominal.fc[1],
            "Nominal Coulomb friction of joint 2"
        ),
        boolean_parameter!(
            "observer_friction",
            Fixed,
            false,
            |m| m.observer_friction,
            "If true, the observer's H also subtracts the nominal friction F0(p2_hat); false is the paper's eq. (22)"
        ),
        // --- beyond the paper: the defaults keep eqs. (22), (23) exactly -------------------
        integer_parameter!(
            "law",
            Fixed,
            LAW_PAPER,
            [LAW_PAPER, LAW_SAMPLED],
            |m| m.law,
            "Observer and control law: 0 = the paper's high-gain observer eq. (22) with OFTC eq. (23); 1 = Khalil's extended high-gain observer: a third state sigma_hat (dsigma_hat/dt = (h3/epsilon^3)(q - p1_hat), added to dp2_hat/dt) estimates the lumped uncertainty, and tau -= M(q) sat(sigma_hat) cancels it; 2 = sampled-data law for the communication step h: discrete extended-state observer (ZOH-exact, poles exp(-omega_obs h)), computed torque with online identification of p, fv, fc (adapt), delay compensation (delay_steps)"
        ),
        real!(
            "h3",
            Parameter,
            Tunable,
            None,
            ObserverGains::PAPER.h3,
            [1e-6, 1e6],
            |m| m.observer_gains.h3,
            "Extended observer gain h3 (s^3 + h1 s^2 + h2 s + h3 Hurwitz: h1 h2 > h3 > 0; critically damped: h1 = h2 = 3, h3 = 1)"
        ),
        boolean_parameter!(
            "friction_compensation",
            Fixed,
            OftcOptions::PAPER.friction_compensation,
            |m| m.options.friction_compensation,
            "If true, tau += F0(v), the nominal friction at the (saturated) velocity estimate v; false is the paper's eq. (23)"
        ),
        real!(
            "model_inertia_scale",
            Parameter,
            Fixed,
            None,
            1.0,
            [1e-3, 1e3],
            |m| m.model_inertia_scale,
            "Factor s on the inertial parameters p_nom used by the observer and by the control law (M, C terms and the cancellation); 1 is the paper"
        ),
        real!(
            "qd_hat_max",
            Parameter,
            Tunable,
            Some(RadPerSecond),
            OftcOptions::PAPER.qd_hat_max,
            [1e-3, 1e12],
            |m| m.options.qd_hat_max,
            "Saturation |v_i| <= qd_hat_max of the velocity estimate used by the control law (against observer peaking); 1e6 = off"
        ),
        real!(
            "sigma_hat_max",
            Parameter,
            Tunable,
            Some(RadPerSecondSquared),
            OftcOptions::PAPER.sigma_hat_max,
            [1e-3, 1e12],
            |m| m.options.sigma_hat_max,
            "Saturation of sigma_hat in the control law's cancellation; 1e9 = off"
        ),
        real!(
            "tau_max",
            Parameter,
            Tunable,
            Some(NewtonMetre),
            OftcOptions::PAPER.tau_max,
            [1e-3, 1e12],
            |m| m.options.tau_max,
            "Saturation |tau_i| <= tau_max of the control torque; 1e9 = off"
        ),
        real_output!(
            "sigma_hat[1]",
            Some(RadPerSecondSquared),
            |m| m.observer.sigma_hat[0],
            [],
            "Extended observer estimate of the lumped uncertainty (acceleration) of joint 1 at the end of the step; 0 unless law = 1"
        ),
        real_output!(
            "sigma_hat[2]",
            Some(RadPerSecondSquared),
            |m| m.observer.sigma_hat[1],
            [],
            "Extended observer estimate of the lumped uncertainty of joint 2; 0 unless law = 1"
        ),
        // --- law = 2, sampled-data output feedback; no effect unless law = 2 ---------------
        real!(
            "omega_obs",
            Parameter,
            Tunable,
            Some(RadPerSecond),
            300.0,
            [1e-3, 1e6],
            |m| m.sampled_gains.omega_obs,
            "law 2: discrete ESO bandwidth; its three poles per joint are at exp(-omega_obs h) for the communication step h"
        ),
        real!(
            "omega_c",
            Parameter,
            Tunable,
            Some(RadPerSecond),
            50.0,
            [0.0, 1e5],
            |m| m.sampled_gains.omega_c,
            "law 2: PD bandwidth, Kp = omega_c^2, Kd = 2 omega_c (acceleration units, through the estimated inertia)"
        ),
        integer_parameter!(
            "delay_steps",
            Fixed,
            DELAY_AUTO,
            [-1, 1],
            |m| m.sampled_gains.delay_steps,
            "law 2: steps between computing and applying tau: -1 = detected by the law during the start-up phase (one observer per hypothesis; a known probe torque, timing_probe, and a matched filter on the third difference of q decide; Jacobi timing until the evidence for Gauss-Seidel is conclusive; one switch at most); 0 = forced Gauss-Seidel timing; 1 = forced Jacobi timing (the observer uses the torque already on its way and tau is computed from the one-step prediction)"
        ),
        integer_parameter!(
            "adapt",
            Fixed,
            AdaptOptions::DEFAULT.adapt,
            [0, 1],
            |m| m.adapt.adapt,
            "law 2: online identification of p, fv, fc (RLS with forgetting on the filtered regressor, projected): 0 = off (the model is s p_nom, fv_nom, fc_nom), 1 = on"
        ),
        real!(
            "adapt_until",
            Parameter,
            Tunable,
            Some(Second),
            AdaptOptions::DEFAULT.until,
            [-1e12, 1e12],
            |m| m.adapt.until,
            "law 2: the estimate is frozen from this time on"
        ),
        real!(
            "adapt_memory",
            Parameter,
            Tunable,
            Some(Second),
            AdaptOptions::DEFAULT.memory,
            [1e-3, 1e9],
            |m| m.adapt.memory,
            "law 2: forgetting time constant T of the RLS (lambda = exp(-h/T))"
        ),
        real!(
            "adapt_filter",
            Parameter,
            Tunable,
            Some(RadPerSecond),
            AdaptOptions::DEFAULT.omega_f,
            [1e-3, 1e6],
            |m| m.adapt.omega_f,
            "law 2: pole of the first-order low-pass filter applied to regressor and torque"
        ),
        real!(
            "adapt_dead_zone",
            Parameter,
            Tunable,
            Some(NewtonMetre),
            AdaptOptions::DEFAULT.dead_zone,
            [0.0, 1e6],
            |m| m.adapt.dead_zone,
            "law 2: no update while the filtered prediction error is below this on both joints"
        ),
        real!(
            "adapt_excitation",
            Parameter,
            Tunable,
            Some(NewtonMetre),
            AdaptOptions::DEFAULT.excitation,
            [0.0, 1e6],
            |m| m.adapt.excitation,
            "law 2: no update (and no forgetting) while the filtered regressor could explain less torque than this over the parameter box"
        ),
        real!(
            "adapt_range",
            Parameter,
            Fixed,
            None,
            AdaptOptions::DEFAULT.range,
            [1.0, 1e6],
            |m| m.adapt.range,
            "law 2: parameter box: p1, p2 in [p_nom/r, r p_nom], |p3|, |p4| <= r sqrt(p1_nom p2_nom), friction in [0, 4 nominal]; M_hat kept positive definite (p1 p2 >= (p3^2 + p4^2)/0.95)"
        ),
        real!(
            "omega_obs0",
            Parameter,
            Tunable,
            Some(RadPerSecond),
            100.0,
            [1e-3, 1e6],
            |m| m.sampled_gains.omega_obs0,
            "law 2: start-up ESO bandwidth, ramped linearly to omega_obs over [ramp_start, ramp_start + ramp_time] after initialization"
        ),
        real!(
            "omega_c0",
            Parameter,
            Tunable,
            Some(RadPerSecond),
            20.0,
            [0.0, 1e5],
            |m| m.sampled_gains.omega_c0,
            "law 2: start-up PD bandwidth, ramped to omega_c likewise"
        ),
        real!(
            "ramp_start",
            Parameter,
            Tunable,
            Some(Second),
            0.0,
            [0.0, 1e9],
            |m| m.sampled_gains.ramp_start,
            "law 2: time after initialization at which the gains start to ramp from the start-up values, and the loop's model from the start model (model_inertia_scale p_nom, nominal friction) to the estimate (0 with ramp_time 0: no start-up phase)"
        ),
        real!(
            "ramp_time",
            Parameter,
            Tunable,
            Some(Second),
            0.0,
            [0.0, 1e9],
            |m| m.sampled_gains.ramp_time,
            "law 2: duration of the linear ramp of gains and model"
        ),
        real_output!(
            "p_hat[1]",
            Some(KilogramMetreSquared),
            |m| m.sampled.theta[0],
            [],
            "law 2: estimate of p1 (0 unless law = 2)"
        ),
        real_output!(
            "p_hat[2]",
            Some(KilogramMetreSquared),
            |m| m.sampled.theta[1],
            [],
            "law 2: estimate of p2"
        ),
        real_output!(
            "p_hat[3]",
            Some(KilogramMetreSquared),
            |m| m.sampled.theta[2],
            [],
            "law 2: estimate of p3"
        ),
        real_output!(
            "p_hat[4]",
            Some(KilogramMetreSquared),
            |m| m.sampled.theta[3],
            [],
            "law 2: estimate of p4"
        ),
        real_output!(
            "fv_hat[1]",
            Some(NewtonMetreSecondPerRad),
            |m| m.sampled.theta[4],
            [],
            "law 2: estimate of fv1"
        ),
        real_output!(
            "fv_hat[2]",
            Some(NewtonMetreSecondPerRad),
            |m| m.sampled.theta[5],
            [],
            "law 2: estimate of fv2"
        ),
        real_output!("fc_hat[1]", Some(NewtonMetre), |m| m.sampled.theta[6], [], "law 2: estimate of fc1"),
        real_output!("fc_hat[2]", Some(NewtonMetre), |m| m.sampled.theta[7], [], "law 2: estimate of fc2"),
        // declared last: the value references before them stay those of earlier releases
        real!(
            "adapt_disturbance_omega",
            Parameter,
            Fixed,
            Some(RadPerSecond),
            AdaptOptions::DEFAULT.disturbance_omega,
            [0.0, 1e5],
            |m| m.adapt.disturbance_omega,
            "law 2: angular frequency of the sinusoidal disturbance modelled in the identification (unknown amplitude and phase per joint, two regressor columns each); 0 = not modelled"
        ),
        real!(
            "timing_probe",
            Parameter,
            Fixed,
            Some(NewtonMetre),
            PROBE_DEFAULT,
            [0.0, 1e3],
            |m| m.sampled_gains.probe,
            "law 2 with delay_steps = -1: amplitude per joint of the known probe torque added while the master's timing is detected (a differenced pseudo-random sequence, until the decision or the start of the gain ramp)"
        ),
        real!(
            "omega_rate",
            Parameter,
            Fixed,
            Some(RadPerSecond),
            0.0,
            [0.0, 1e6],
            |m| m.sampled_gains.omega_rate,
            "law 2: pole of the ESO's disturbance-rate state (a fourth state per joint, sigma_hat ramping over the step; the torque cancels sigma_hat + h/2 dsigma_hat), from the end of the start-up ramp; 0 = no rate state (a third-order ESO)"
        ),
        real!(
            "chatter_limit",
            Parameter,
            Fixed,
            Some(NewtonMetre),
            0.0,
            [0.0, 1e6],
            |m| m.sampled_gains.chatter_limit,
            "law 2: RMS of the high-frequency torque (deviation from its 10 ms moving average, worse joint, over about 50 ms) above which, after the start-up ramp, the law lowers omega_obs and omega_c by 0.7 (at most three times, never back up); 0 = off"
        ),
    ];

    fn validate_parameters(&self) -> Result<(), String> {
        Law::from_parameter(self.law)?;
        self.nominal.validate().map_err(|e| format!("nominal model: {e}"))
    }

    fn initialize(&mut self, _start_time: f64) -> Result<(), String> {
        // p1_hat(t0) = measured q(t0), p2_hat(t0) = 0, sigma_hat(t0) = 0.
        self.observer = ObserverEstimate::new(self.q);
        self.act(Action::Initialize)
    }

    fn do_step(&mut self, t: f64, h: f64) -> Result<(), String> {
        self.act(Action::Step { t, h })
    }

    /// The observer estimate, τ, σ̂, then law 2's state.
    fn internal_state(&mut self, fields: &mut dyn StateFields) -> Result<(), String> {
        fields.vec2("q_hat", &mut self.observer.q_hat)?;
        fields.vec2("qd_hat", &mut self.observer.qd_hat)?;
        fields.vec2("tau", &mut self.tau)?;
        fields.vec2("sigma_hat", &mut self.observer.sigma_hat)?;
        sampled_state_fields(&mut self.sampled, fields)
    }

    /// Law 2's limit-cycle monitor holds a whole number of back-offs and a mean square.
    fn restored(&mut self) -> Result<(), String> {
        let c = &self.sampled.chatter;
        let whole = c.backoffs.fract() == 0.0 && (0.0..=MAX_BACKOFFS).contains(&c.backoffs);
        if !(whole && c.energy >= 0.0) {
            return Err(format!(
                "chatter monitor: {} back-offs, energy {} (not a possible state)",
                c.backoffs, c.energy
            ));
        }
        Ok(())
    }
}

/// Law 2's FMU-state fields: both ESOs, the timing detector, θ̂, P's upper triangle (P is
/// symmetric: the lower one mirrors it) and the identification filter.
fn sampled_state_fields(s: &mut SampledState, fields: &mut dyn StateFields) -> Result<(), String> {
    for e in s.eso.iter_mut() {
        fields.vec2("q_hat", &mut e.q)?;
        fields.vec2("v_hat", &mut e.v)?;
        fields.vec2("sigma_hat", &mut e.sigma)?;
        fields.vec2("dsigma_hat", &mut e.dsigma)?;
    }
    let c = &mut s.chatter;
    fields.vec2("chatter average", &mut c.tau_avg)?;
    fields.f64("chatter energy", &mut c.energy)?;
    fields.f64("chatter backoffs", &mut c.backoffs)?;
    let d = &mut s.timing;
    for v in d.y.iter_mut().chain(&mut d.probe) {
        fields.vec2("timing history", v)?;
    }
    fields.vec2("timing bit", &mut d.last_bit)?;
    fields.f64("timing evidence", &mut d.evidence)?;
    fields.f64("timing variance", &mut d.variance)?;
    fields.f64("timing dwell", &mut d.dwell)?;
    fields.u64("timing rng", &mut d.rng)?;
    fields.bool("timing delayed", &mut d.delayed)?;
    fields.bool("timing decided", &mut d.decided)?;
    for x in s.theta.iter_mut() {
        fields.f64("theta", x)?;
    }
    for i in 0..NTHETA {
        for j in i..NTHETA {
            fields.f64("P", &mut s.p[(i, j)])?;
            s.p[(j, i)] = s.p[(i, j)];
        }
    }
    let f = &mut s.filter;
    for v in f.qf.iter_mut().chain(&mut f.hist).chain(&mut f.tf).chain(&mut f.applied) {
        fields.vec2("filter", v)?;
    }
    fields.f64("filter count", &mut f.count)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::{HeldInputs, HighGainObserver, NominalAt, Observer, oftc_torque};
    use crate::fmi::fmu_state::{Snapshot, deserialize, serialize};
    use crate::fmi::model::with_start_values;
    use crate::fmi::status::State;
    use crate::math;
    use crate::models::trajectory_generator::paper_reference;

    fn drive(m: &mut OftcController, steps: usize) -> Vec<[f64; 8]> {
        let h = 5e-5;
        m.q = Vec2::new(0.2, 0.2);
        m.reference = paper_reference(0.0);
        m.initialize(0.0).unwrap();
        let mut out = Vec::new();
        for k in 0..steps {
            let t = k as f64 * h;
            m.q = Vec2::new(0.2 + 0.8 * math::sin(6.0 * t), 0.2 + 0.9 * math::sin(6.5 * t));
            m.reference = paper_reference(t);
            m.do_step(t, h).unwrap();
            let o = &m.observer;
            out.push([
                m.tau[0],
                m.tau[1],
                o.q_hat[0],
                o.q_hat[1],
                o.qd_hat[0],
                o.qd_hat[1],
                o.sigma_hat[0],
                o.sigma_hat[1],
            ]);
        }
        out
    }

    /// The defaults are the paper's law: the same numbers as eq. (23) and the observer eq. (22)
    /// called directly with the paper's options.
    #[test]
    fn defaults_are_bitwise_the_paper_law() {
        for friction in [false, true] {
            let mut m: OftcController = with_start_values();
            m.observer_friction = friction;
            let got = drive(&mut m, 2000);
            let (nominal, gains, og) =
                (ArmParameters::NOMINAL, FiniteTimeGains::OFTC_PAPER, ObserverGains::PAPER);
            let mut obs = HighGainObserver::new(Vec2::new(0.2, 0.2));
            let h = 5e-5;
            for (k, row) in got.iter().enumerate() {
                let t = k as f64 * h;
                let q = Vec2::new(0.2 + 0.8 * math::sin(6.0 * t), 0.2 + 0.9 * math::sin(6.5 * t));
                let at = NominalAt::new(&nominal, &q);
                let tau =
                    oftc_torque(&at, &gains, &OftcOptions::PAPER, &obs.qd_hat, None, &paper_reference(t));
                obs = obs.advanced(&HeldInputs::new(&at, &og, friction, &tau), h, 0.05 * og.epsilon).unwrap();
                let want =
                    [tau[0], tau[1], obs.q_hat[0], obs.q_hat[1], obs.qd_hat[0], obs.qd_hat[1], 0.0, 0.0];
                assert_eq!(row.map(f64::to_bits), want.map(f64::to_bits), "step {k}");
            }
        }
    }

    /// Every option at a value that cannot act gives the paper's numbers bit for bit: saturation
    /// limits that are not reached return their argument, s = 1 multiplies exactly, the
    /// compensation is off; the law alone selects the code.
    #[test]
    fn inactive_options_reproduce_the_paper_law() {
        let reference = drive(&mut with_start_values(), 2000);
        let variants: [fn(&mut OftcController); 4] = [
            |m| m.options.tau_max = 1e8,
            |m| m.options.qd_hat_max = 1e5,
            |m| m.options.sigma_hat_max = 1.0, // no σ̂ in the paper's law
            |m| m.observer_gains.h3 = 20.0,    // not used by the paper's observer
        ];
        for (i, change) in variants.iter().enumerate() {
            let mut b: OftcController = with_start_values();
            change(&mut b);
            let rb = drive(&mut b, 2000);
            for (k, (x, y)) in reference.iter().zip(&rb).enumerate() {
                assert_eq!(x.map(f64::to_bits), y.map(f64::to_bits), "variant {i}, step {k}");
            }
        }
    }

    #[test]
    fn extended_observer_estimates_and_cancels() {
        let mut m: OftcController = with_start_values();
        m.law = LAW_EXTENDED;
        m.observer_gains = ObserverGains { h1: 3.0, h2: 3.0, h3: 1.0, epsilon: 0.01 };
        let rows = drive(&mut m, 4000);
        let last = rows.last().unwrap();
        assert!(last[6] != 0.0 && last[7] != 0.0 && last.iter().all(|x| x.is_finite()));
        // σ̂ is part of the FMU state (get/set/serialize)
        let snapshot = Snapshot {
            state: State::StepComplete,
            model: m.clone(),
            experiment: None,
            time: 0.2,
            initial_outputs_stale: false,
            model_exchange: false,
        };
        let n = deserialize::<OftcController>(&serialize(&snapshot)).expect("own bytes decode").model;
        assert_eq!(n.observer.sigma_hat, m.observer.sigma_hat);
    }

    #[test]
    fn saturation_limits_the_torque() {
        let mut m: OftcController = with_start_values();
        m.options.tau_max = 50.0;
        m.q = Vec2::new(0.2, 0.2);
        m.reference = paper_reference(0.0);
        m.initialize(0.0).unwrap();
        assert_eq!(m.tau, Vec2::new(50.0, 50.0)); // unsaturated: 228 N.m
        m.do_step(0.0, 5e-5).unwrap();
        assert!(m.tau.amax() <= 50.0);
    }

    #[test]
    fn an_unknown_law_is_refused() {
        let mut m: OftcController = with_start_values();
        m.law = 7;
        assert!(m.validate_parameters().is_err());
        assert!(m.initialize(0.0).is_err() && m.do_step(0.0, 5e-5).is_err());
    }
}
