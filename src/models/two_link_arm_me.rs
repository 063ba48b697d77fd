//! TwoLinkArm as Model Exchange: the continuous states x = (q1, q2, q̇1, q̇2), the stick/slip
//! mode of each joint as the discrete state, and the event indicators. The equations are those
//! of [`crate::dynamics`] (the CS integrator's), evaluated with the modes frozen between events.

use crate::dynamics::{
    MAX_ABS_ANGLE, MAX_ABS_VELOCITY, Mode, Vec2, acceleration_in_modes, acceleration_jacobian, decide_modes,
    holding_torques,
};
use crate::fmi::model::{DiscreteUpdate, Model, ModelExchange, StateFields, value_reference};

use super::TwoLinkArm;

/// What der(qd[i]) depends on in Initialization Mode.
pub const DER_QD_INITIAL_DEPENDENCIES: [&str; 16] = [
    "tau[1]",
    "tau[2]",
    "p[1]",
    "p[2]",
    "p[3]",
    "p[4]",
    "fv[1]",
    "fv[2]",
    "fc[1]",
    "fc[2]",
    "dist_amp[1]",
    "dist_amp[2]",
    "dist_freq",
    "q0[2]",
    "qd0[1]",
    "qd0[2]",
];

/// Hysteresis of the velocity indicators (rad/s): a joint that starts slipping from rest at
/// q̇ = 0 has its indicator at +VELOCITY_HYSTERESIS, never at 0.
pub const VELOCITY_HYSTERESIS: f64 = 1e-12;

/// The event indicators, in the order of fmi2GetEventIndicators.
pub const EVENT_INDICATORS: &[(&str, &str)] = &[
    (
        "z1: joint 1 velocity",
        "slipping with direction s: s·qd[1] + 1e-12 rad/s (reverses at <= 0); otherwise 1",
    ),
    (
        "z2: joint 2 velocity",
        "slipping with direction s: s·qd[2] + 1e-12 rad/s (reverses at <= 0); otherwise 1",
    ),
    (
        "z3: joint 1 break-away",
        "stuck: fc[1] − |λ1|, λ1 the friction torque holding joint 1 (breaks away at <= 0); otherwise 1",
    ),
    ("z4: joint 2 break-away", "stuck: fc[2] − |λ2| (breaks away at <= 0); otherwise 1"),
];

/// The time the model's equations are evaluated at and the stick/slip modes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hybrid {
    pub t: f64,
    pub modes: [Mode; 2],
    /// `modes` not decided since the last Co-Simulation step: [`TwoLinkArm::modes`] decides them
    /// on demand (a CS step needs no modes; deciding them costs a sin and a sincos per step).
    pub stale: bool,
}

impl Default for Hybrid {
    fn default() -> Self {
        Hybrid { t: 0.0, modes: [Mode::Frictionless; 2], stale: false }
    }
}

impl Hybrid {
    /// The FMU-state fields: the time and each joint's mode by its code.
    pub(super) fn fields(&mut self, fields: &mut dyn StateFields) -> Result<(), String> {
        fields.f64("time", &mut self.t)?;
        for (i, mode) in self.modes.iter_mut().enumerate() {
            let mut code = mode.code();
            fields.f64("mode", &mut code)?;
            *mode = Mode::from_code(code)
                .ok_or_else(|| format!("joint {} mode code {code} is not 0, ±1 or 2", i + 1))?;
        }
        Ok(())
    }
}

fn describe(m: Mode) -> &'static str {
    match m {
        Mode::Frictionless => "frictionless",
        Mode::Slipping { direction } if direction > 0.0 => "slipping +",
        Mode::Slipping { .. } => "slipping -",
        Mode::Stuck => "stuck",
    }
}

/// The Real value reference of a declared variable.
fn vr(name: &str) -> u32 {
    let i = TwoLinkArm::VARIABLES.iter().position(|v| v.name == name).expect("declared");
    value_reference(TwoLinkArm::VARIABLES, i)
}

/// Rows of the Jacobian: the unknowns.
const UNKNOWNS: [&str; 8] =
    ["der(q[1])", "der(q[2])", "der(qd[1])", "der(qd[2])", "q[1]", "q[2]", "qd[1]", "qd[2]"];
/// Columns: the knowns (states, then inputs).
const KNOWNS: [&str; 6] = ["q[1]", "q[2]", "qd[1]", "qd[2]", "tau[1]", "tau[2]"];

impl TwoLinkArm {
    /// τ + τ_d at the model's time.
    fn applied(&self) -> Vec2 {
        self.tau + self.disturbance.at(self.hybrid.t)
    }

    /// The modes of the Coulomb law at the current state and time.
    pub(super) fn decide_modes(&mut self) {
        self.hybrid.modes = decide_modes(&self.params, &self.state.q, &self.state.qd, &self.applied());
        self.hybrid.stale = false;
    }

    /// The current modes: the discrete state, or decided now after a Co-Simulation step.
    pub fn modes(&self) -> [Mode; 2] {
        if self.hybrid.stale {
            decide_modes(&self.params, &self.state.q, &self.state.qd, &self.applied())
        } else {
            self.hybrid.modes
        }
    }

    /// x'[k] in the current modes (k = 0, 1: der(q); 2, 3: der(qd)).
    pub fn state_derivative(&self, k: usize) -> f64 {
        let modes = &self.modes();
        match k {
            0 | 1 => {
                if modes[k].stuck() {
                    0.0
                } else {
                    self.state.qd[k]
                }
            }
            _ => acceleration_in_modes(&self.params, &self.state.q, &self.state.qd, &self.applied(), modes)
                [k - 2],
        }
    }

    /// The full Jacobian ∂(UNKNOWNS)/∂(KNOWNS) in the current modes.
    fn jacobian(&self) -> [[f64; 6]; 8] {
        let modes = &self.modes();
        let da = acceleration_jacobian(&self.params, &self.state.q, &self.state.qd, modes, &self.applied());
        let mut j = [[0.0; 6]; 8];
        for i in 0..2 {
            j[i][2 + i] = if modes[i].stuck() { 0.0 } else { 1.0 };
            j[2 + i] = da[i];
        }
        for s in 0..4 {
            j[4 + s][s] = 1.0;
        }
        j
    }
}

impl ModelExchange for TwoLinkArm {
    fn set_time(&mut self, t: f64) {
        self.hybrid.t = t;
    }

    fn continuous_states(&self, x: &mut [f64]) {
        let s = &self.state;
        x.copy_from_slice(&[s.q[0], s.q[1], s.qd[0], s.qd[1]]);
    }

    fn set_continuous_states(&mut self, x: &[f64]) -> Result<(), String> {
        for i in 0..2 {
            if x[i].abs() > MAX_ABS_ANGLE || x[2 + i].abs() > MAX_ABS_VELOCITY {
                return Err(format!(
                    "joint {} state q = {:e} rad, qd = {:e} rad/s is not physical (limits {MAX_ABS_ANGLE:e} rad, {MAX_ABS_VELOCITY:e} rad/s)",
                    i + 1,
                    x[i],
                    x[2 + i]
                ));
            }
        }
        self.state.q = Vec2::new(x[0], x[1]);
        self.state.qd = Vec2::new(x[2], x[3]);
        // Model Exchange has no sample instants: q_meas is the quantized angle, without noise
        self.q_meas = self.encoder.quantize(&self.state.q);
        Ok(())
    }

    fn derivatives(&self, dx: &mut [f64]) -> Result<(), String> {
        for (k, d) in dx.iter_mut().enumerate() {
            *d = self.state_derivative(k);
        }
        match dx.iter().position(|d| !d.is_finite()) {
            None => Ok(()),
            Some(k) => {
                Err(format!("derivative {k} is not finite (state {:?}, {:?})", self.state.q, self.state.qd))
            }
        }
    }

    fn event_indicators(&self, z: &mut [f64]) {
        let modes = &self.modes();
        let lambda = holding_torques(&self.params, &self.state.q, &self.state.qd, &self.applied(), modes);
        for i in 0..2 {
            z[i] = match modes[i] {
                Mode::Slipping { direction } => direction * self.state.qd[i] + VELOCITY_HYSTERESIS,
                _ => 1.0,
            };
            z[2 + i] = if modes[i].stuck() { self.params.fc[i] - lambda[i].abs() } else { 1.0 };
        }
    }

    fn update_discrete_states(&mut self) -> Result<DiscreteUpdate, String> {
        let old = self.modes();
        let applied = self.applied();
        let lambda = holding_torques(&self.params, &self.state.q, &self.state.qd, &applied, &old);
        let mut values_changed = false;
        for (mode, qd) in old.iter().zip(self.state.qd.iter_mut()) {
            let reset = match *mode {
                // the velocity has crossed zero (or is held): exactly 0 now
                Mode::Slipping { direction } => direction * *qd < 0.0,
                Mode::Stuck => *qd != 0.0,
                Mode::Frictionless => false,
            };
            if reset {
                *qd = 0.0;
                values_changed = true;
            }
        }
        self.decide_modes();
        for i in 0..2 {
            // a located break-away may sit a rounding error short of the threshold
            if old[i].stuck()
                && self.hybrid.modes[i].stuck()
                && lambda[i].abs() >= self.params.fc[i]
                && lambda[i] != 0.0
            {
                self.hybrid.modes[i] = Mode::Slipping { direction: lambda[i].signum() };
            }
        }
        Ok(DiscreteUpdate { values_changed, modes_changed: self.hybrid.modes != old })
    }

    fn describe_discrete_state(&self) -> String {
        let modes = self.modes();
        format!("joint 1 {}, joint 2 {}", describe(modes[0]), describe(modes[1]))
    }

    fn directional_derivative(
        &self,
        unknowns: &[u32],
        knowns: &[u32],
        dv: &[f64],
        out: &mut [f64],
    ) -> Result<(), String> {
        let rows: Vec<u32> = UNKNOWNS.iter().map(|n| vr(n)).collect();
        let cols: Vec<u32> = KNOWNS.iter().map(|n| vr(n)).collect();
        let mut col_of = Vec::with_capacity(knowns.len());
        for &k in knowns {
            match cols.iter().position(|&c| c == k) {
                Some(c) => col_of.push(c),
                None => {
                    return Err(format!(
                        "Real value reference {k} is not a known (a continuous state or an input)"
                    ));
                }
            }
        }
        let mut row_of = Vec::with_capacity(unknowns.len());
        for &u in unknowns {
            match rows.iter().position(|&r| r == u) {
                Some(r) => row_of.push(r),
                None => {
                    return Err(format!(
                        "Real value reference {u} is not an unknown (a state derivative or an output)"
                    ));
                }
            }
        }
        let j = self.jacobian();
        for (o, &r) in out.iter_mut().zip(&row_of) {
            *o = col_of.iter().zip(dv).map(|(&c, &d)| j[r][c] * d).sum();
        }
        Ok(())
    }
}
