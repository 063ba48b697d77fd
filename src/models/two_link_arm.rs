//! TwoLinkArm: the plant, eq. (24), with the disturbance torque added to the input.

use crate::dynamics::{ArmParameters, ArmState, Disturbance, Vec2, component, integrate_arm};
use crate::fmi::model::{MeDeclaration, Model, StateFields, Unit::*, Variable};
use crate::math;

pub use super::two_link_arm_me::{DER_QD_INITIAL_DEPENDENCIES, EVENT_INDICATORS, Hybrid};
use crate::{integer_parameter, real, real_derivative, real_output};

#[derive(Clone, Debug, Default)]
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
    // --- the encoder model (opt-in; the defaults give q_meas = q bit for bit) ------------
    pub encoder: Encoder,
    /// The measured angles at the end of the last step.
    pub q_meas: Vec2,
}

/// An angle encoder: the nearest of `counts` counts per revolution (0 = ideal), plus seeded
/// Gaussian noise of standard deviation `noise_std` (xorshift64* and Box–Muller).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Encoder {
    pub counts: i32,
    pub noise_std: Vec2,
    pub seed: i32,
    /// Generator state (part of the FMU state).
    pub rng: u64,
}

impl Default for Encoder {
    /// An ideal sensor; the generator state is seeded at initialization (never 0: xorshift64*
    /// stays at 0, and a serialized state with 0 is refused).
    fn default() -> Self {
        Encoder { counts: 0, noise_std: Vec2::zeros(), seed: 0, rng: 1 }
    }
}

impl Encoder {
    /// The generator state of a seed (splitmix64; never 0).
    pub fn seeded(seed: i32) -> u64 {
        let mut z = (seed as i64 as u64).wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        if z == 0 { 1 } else { z }
    }

    fn next_u64(&mut self) -> u64 {
        let mut x = self.rng;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.rng = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// Uniform in (0, 1].
    fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 1.0) * (1.0 / (1u64 << 53) as f64)
    }

    /// q rounded to the encoder's resolution (itself for an ideal sensor).
    pub fn quantize(&self, q: &Vec2) -> Vec2 {
        if self.counts > 0 {
            let delta = 2.0 * std::f64::consts::PI / self.counts as f64;
            q.map(|x| (x / delta).round() * delta)
        } else {
            *q
        }
    }

    /// The measurement of q at a sample instant: itself unless an encoder or noise is configured.
    pub fn measure(&mut self, q: &Vec2) -> Vec2 {
        let mut y = self.quantize(q);
        if self.noise_std[0] != 0.0 || self.noise_std[1] != 0.0 {
            let (u1, u2) = (self.uniform(), self.uniform());
            let r = (-2.0 * math::ln(u1)).sqrt();
            let (s, c) = math::sin_cos(2.0 * std::f64::consts::PI * u2);
            y += Vec2::new(self.noise_std[0] * r * c, self.noise_std[1] * r * s);
        }
        y
    }
}

impl Model for TwoLinkArm {
    const MODEL_IDENTIFIER: &'static str = "TwoLinkArm";
    const DESCRIPTION: &'static str = "Planar 2-joint robot arm (inertia coupling, Coriolis, viscous + Coulomb friction, sinusoidal disturbance torque)";
    const DOCUMENTATION_HTML: &'static str = include_str!("two_link_arm.html");

    const VARIABLES: &'static [Variable<Self>] = &[
        real!(
            "tau[1]",
            Input,
            Continuous,
            Some(NewtonMetre),
            0.0,
            [-1e6, 1e6],
            |m| m.tau[0],
            "Control torque on joint 1, held over each communication step"
        ),
        real!(
            "tau[2]",
            Input,
            Continuous,
            Some(NewtonMetre),
            0.0,
            [-1e6, 1e6],
            |m| m.tau[1],
            "Control torque on joint 2, held over each communication step"
        ),
        real_output!(
            "q[1]",
            Some(Rad),
            |m| m.state.q[0],
            ["q0[1]"],
            "Angle of joint 1 at the end of the last step"
        ),
        real_output!(
            "q[2]",
            Some(Rad),
            |m| m.state.q[1],
            ["q0[2]"],
            "Angle of joint 2 at the end of the last step"
        ),
        real_output!(
            "qd[1]",
            Some(RadPerSecond),
            |m| m.state.qd[0],
            ["qd0[1]"],
            "Velocity of joint 1 at the end of the last step"
        ),
        real_output!(
            "qd[2]",
            Some(RadPerSecond),
            |m| m.state.qd[1],
            ["qd0[2]"],
            "Velocity of joint 2 at the end of the last step"
        ),
        real!(
            "p[1]",
            Parameter,
            Fixed,
            Some(KilogramMetreSquared),
            ArmParameters::TRUE.p[0],
            [-10.0, 10.0],
            |m| m.params.p[0],
            "Minimal inertial parameter p1 (m11 = p1 + p2 + 2 p3 cos q2 - 2 p4 sin q2)"
        ),
        real!(
            "p[2]",
            Parameter,
            Fixed,
            Some(KilogramMetreSquared),
            ArmParameters::TRUE.p[1],
            [-10.0, 10.0],
            |m| m.params.p[1],
            "Minimal inertial parameter p2 (m22 = p2)"
        ),
        real!(
            "p[3]",
            Parameter,
            Fixed,
            Some(KilogramMetreSquared),
            ArmParameters::TRUE.p[2],
            [-10.0, 10.0],
            |m| m.params.p[2],
            "Minimal inertial parameter p3 (cos q2 coupling)"
        ),
        real!(
            "p[4]",
            Parameter,
            Fixed,
            Some(KilogramMetreSquared),
            ArmParameters::TRUE.p[3],
            [-10.0, 10.0],
            |m| m.params.p[3],
            "Minimal inertial parameter p4 (sin q2 coupling)"
        ),
        real!(
            "fv[1]",
            Parameter,
            Fixed,
            Some(NewtonMetreSecondPerRad),
            component(&ArmParameters::TRUE.fv, 0),
            [0.0, 1e3],
            |m| m.params.fv[0],
            "Viscous friction coefficient of joint 1"
        ),
        real!(
            "fv[2]",
            Parameter,
            Fixed,
            Some(NewtonMetreSecondPerRad),
            component(&ArmParameters::TRUE.fv, 1),
            [0.0, 1e3],
            |m| m.params.fv[1],
            "Viscous friction coefficient of joint 2"
        ),
        real!(
            "fc[1]",
            Parameter,
            Fixed,
            Some(NewtonMetre),
            component(&ArmParameters::TRUE.fc, 0),
            [0.0, 1e3],
            |m| m.params.fc[0],
            "Coulomb friction torque of joint 1 (fc sgn(qd), with stiction at qd = 0)"
        ),
        real!(
            "fc[2]",
            Parameter,
            Fixed,
            Some(NewtonMetre),
            component(&ArmParameters::TRUE.fc, 1),
            [0.0, 1e3],
            |m| m.params.fc[1],
            "Coulomb friction torque of joint 2 (fc sgn(qd), with stiction at qd = 0)"
        ),
        real!(
            "dist_amp[1]",
            Parameter,
            Tunable,
            Some(NewtonMetre),
            component(&Disturbance::PAPER.amplitude, 0),
            [-1e3, 1e3],
            |m| m.disturbance.amplitude[0],
            "Amplitude a1 of the disturbance a1 sin(dist_freq t) added to tau[1]"
        ),
        real!(
            "dist_amp[2]",
            Parameter,
            Tunable,
            Some(NewtonMetre),
            component(&Disturbance::PAPER.amplitude, 1),
            [-1e3, 1e3],
            |m| m.disturbance.amplitude[1],
            "Amplitude a2 of the disturbance a2 sin(dist_freq t) added to tau[2]"
        ),
        real!(
            "dist_freq",
            Parameter,
            Tunable,
            Some(RadPerSecond),
            Disturbance::PAPER.frequency,
            [0.0, 1e5],
            |m| m.disturbance.frequency,
            "Angular frequency of the disturbance, evaluated in continuous time"
        ),
        real!(
            "q0[1]",
            Parameter,
            Fixed,
            Some(Rad),
            0.2,
            [-100.0, 100.0],
            |m| m.q0[0],
            "Initial angle of joint 1"
        ),
        real!(
            "q0[2]",
            Parameter,
            Fixed,
            Some(Rad),
            0.2,
            [-100.0, 100.0],
            |m| m.q0[1],
            "Initial angle of joint 2"
        ),
        real!(
            "qd0[1]",
            Parameter,
            Fixed,
            Some(RadPerSecond),
            0.0,
            [-1e4, 1e4],
            |m| m.qd0[0],
            "Initial velocity of joint 1"
        ),
        real!(
            "qd0[2]",
            Parameter,
            Fixed,
            Some(RadPerSecond),
            0.0,
            [-1e4, 1e4],
            |m| m.qd0[1],
            "Initial velocity of joint 2"
        ),
        real!(
            "internal_step",
            Parameter,
            Fixed,
            Some(Second),
            5e-5,
            [1e-8, 1e-2],
            |m| m.internal_step,
            "Longest internal RK4 step; each communication step is split into equal steps no longer than this"
        ),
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
        // --- the encoder model; the defaults leave q_meas = q bit for bit --------------------
        integer_parameter!(
            "encoder_counts",
            Fixed,
            0,
            [0, 1 << 30],
            |m| m.encoder.counts,
            "Encoder resolution: q_meas is the nearest of encoder_counts counts per revolution (0 = ideal sensor)"
        ),
        real!(
            "noise_std[1]",
            Parameter,
            Fixed,
            Some(Rad),
            0.0,
            [0.0, 1.0],
            |m| m.encoder.noise_std[0],
            "Standard deviation of the Gaussian measurement noise added to q_meas[1] (0 = none)"
        ),
        real!(
            "noise_std[2]",
            Parameter,
            Fixed,
            Some(Rad),
            0.0,
            [0.0, 1.0],
            |m| m.encoder.noise_std[1],
            "Standard deviation of the Gaussian measurement noise added to q_meas[2]"
        ),
        integer_parameter!(
            "noise_seed",
            Fixed,
            1,
            [i32::MIN, i32::MAX],
            |m| m.encoder.seed,
            "Seed of the noise generator (xorshift64*, Box-Muller): the same seed gives the same noise, across reset and FMU-state restore"
        ),
        real_output!(
            "q_meas[1]",
            Some(Rad),
            |m| m.q_meas[0],
            ["q0[1]", "encoder_counts", "noise_std[1]", "noise_seed"],
            "Measured angle of joint 1 at the end of the last step: q[1] quantized to encoder_counts plus noise (= q[1] with the defaults; in Model Exchange q[1] quantized, without noise)"
        ),
        real_output!(
            "q_meas[2]",
            Some(Rad),
            |m| m.q_meas[1],
            ["q0[2]", "encoder_counts", "noise_std[2]", "noise_seed"],
            "Measured angle of joint 2 at the end of the last step (= q[2] with the defaults)"
        ),
    ];

    fn validate_parameters(&self) -> Result<(), String> {
        self.params.validate()
    }

    fn initialize(&mut self, _start_time: f64) -> Result<(), String> {
        self.state = ArmState::new(self.q0, self.qd0);
        self.encoder.rng = Encoder::seeded(self.encoder.seed);
        self.q_meas = self.encoder.measure(&self.state.q);
        self.hybrid.t = _start_time;
        self.decide_modes();
        Ok(())
    }

    fn do_step(&mut self, t: f64, h: f64) -> Result<(), String> {
        self.state =
            integrate_arm(&self.params, &self.disturbance, &self.state, &self.tau, t, h, self.internal_step)?;
        self.q_meas = self.encoder.measure(&self.state.q);
        self.hybrid.t = t + h;
        self.hybrid.stale = true; // decided when asked for (der(...), FMU state), not every step
        Ok(())
    }

    /// q, qd, the stick flags, then q_meas and the noise generator's state.
    fn internal_state(&mut self, fields: &mut dyn StateFields) -> Result<(), String> {
        fields.vec2("q", &mut self.state.q)?;
        fields.vec2("qd", &mut self.state.qd)?;
        fields.bools("stuck", &mut self.state.stuck)?;
        fields.vec2("q_meas", &mut self.q_meas)?;
        fields.u64("noise generator state", &mut self.encoder.rng)
    }

    fn restored(&mut self) -> Result<(), String> {
        let ArmState { qd, stuck, .. } = &self.state;
        if (stuck[0] && qd[0] != 0.0) || (stuck[1] && qd[1] != 0.0) {
            return Err("a stuck joint must have zero velocity".into());
        }
        if self.encoder.rng == 0 {
            return Err("noise generator state 0".into());
        }
        Ok(())
    }

    /// The time and the stick/slip modes (decided now if a Co-Simulation step left them stale).
    fn discrete_state(&mut self, fields: &mut dyn StateFields) -> Result<(), String> {
        self.hybrid = Hybrid { modes: self.modes(), stale: false, ..self.hybrid };
        self.hybrid.fields(fields)
    }

    const MODEL_EXCHANGE: Option<MeDeclaration> = Some(MeDeclaration {
        states: &["q[1]", "q[2]", "qd[1]", "qd[2]"],
        event_indicators: EVENT_INDICATORS,
    });
}
