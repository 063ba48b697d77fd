//! TrajectoryGenerator: the reference q_d(t) and its first two derivatives, as a source FMU.
//!
//! Shape 0 (sine, the default) is the paper's q_d = sin 2πt, evaluated with exactly the
//! floating-point operations of the Python master's `reference(t)`, optionally with a second
//! tone per joint (off at its default amplitude 0); shape 1 is a quintic point-to-point move with
//! zero velocity and acceleration at both ends.
//!
//! After `do_step(t, h)` the outputs are the values at t + h; after `initialize(t0)` at t0. A
//! master that sets the controller's inputs at t_k therefore feeds it the reference at t_k, in
//! Gauss–Seidel and in Jacobi order alike.

use crate::math;
use std::f64::consts::PI;

use crate::control::Reference;
use crate::dynamics::Vec2;
use crate::fmi::model::{Model, StateFields, Unit::*, Variable};
use crate::models::nonfinite;
use crate::{integer_parameter, real, real_output};

/// `shape` = 0: q_ref = offset + amplitude sin(2π frequency t + phase)
/// (+ amplitude2 sin(2π frequency2 t + phase2)).
pub const SHAPE_SINE: i32 = 0;
/// `shape` = 1: quintic move from q_start to q_goal over [t_start, t_start + duration].
pub const SHAPE_QUINTIC: i32 = 1;

#[derive(Clone, Debug, Default)]
pub struct TrajectoryGenerator {
    pub shape: i32,
    pub amplitude: Vec2,
    pub frequency: Vec2,
    pub phase: Vec2,
    pub offset: Vec2,
    pub q_start: Vec2,
    pub q_goal: Vec2,
    pub t_start: f64,
    pub duration: f64,
    /// The second tone of the sine (declared last, so the other value references stay).
    pub amplitude2: Vec2,
    pub frequency2: Vec2,
    pub phase2: Vec2,
    /// The time the outputs belong to.
    pub time: f64,
    pub q: Vec2,
    pub qd: Vec2,
    pub qdd: Vec2,
}

/// The reference of one joint at one time: (q, qd, qdd).
type Sample = (f64, f64, f64);

/// q_ref[i] in Initialization Mode may depend on the parameters of both shapes (which ones
/// matter depends on `shape`); qd_ref and qdd_ref not on the offset.
macro_rules! dependencies {
    ($i:literal $(, $offset:literal)?) => {
        ["shape", concat!("amplitude[", $i, "]"), concat!("frequency[", $i, "]"), concat!("phase[", $i, "]"),
         $($offset,)? concat!("q_start[", $i, "]"), concat!("q_goal[", $i, "]"), "t_start", "duration",
         concat!("amplitude2[", $i, "]"), concat!("frequency2[", $i, "]"), concat!("phase2[", $i, "]")]
    };
}

/// The paper's reference q_d = sin 2πt for both joints, and its derivatives: the generator with its
/// declared start values (the one Rust home of the reference, for the tests and benchmarks).
pub fn paper_reference(t: f64) -> Reference {
    let g: TrajectoryGenerator = crate::fmi::model::with_start_values();
    let (q, qd, qdd) = g.sine(0, t);
    Reference { q: Vec2::new(q, q), qd: Vec2::new(qd, qd), qdd: Vec2::new(qdd, qdd) }
}

impl TrajectoryGenerator {
    /// sine: the same operations in the same order as the Python master's `reference(t)`, which
    /// computes s = sin(w t), q = s, qd = w cos(w t), qdd = -(w**2) s with w = 2.0 * math.pi:
    /// with amplitude 1, frequency 1, phase 0, offset 0 every extra operation is exact. The second
    /// tone is skipped at amplitude2 = 0, so a single tone keeps these bits.
    fn sine(&self, i: usize, t: f64) -> Sample {
        let (a, w) = (self.amplitude[i], 2.0 * PI * self.frequency[i]);
        let arg = w * t + self.phase[i];
        let (s, c) = math::sin_cos(arg);
        let (q, qd, qdd) = (a * s, a * w * c, -(a * w * w) * s);
        let a2 = self.amplitude2[i];
        if a2 == 0.0 {
            return (q + self.offset[i], qd, qdd);
        }
        let w2 = 2.0 * PI * self.frequency2[i];
        let (s2, c2) = math::sin_cos(w2 * t + self.phase2[i]);
        (q + a2 * s2 + self.offset[i], qd + a2 * w2 * c2, qdd - (a2 * w2 * w2) * s2)
    }

    /// quintic: q = q0 + (q1 - q0) p(σ), p = 10σ³ − 15σ⁴ + 6σ⁵, σ = (t − t_start)/duration;
    /// exactly (q0, 0, 0) for t <= t_start and (q1, 0, 0) for t >= t_start + duration.
    fn quintic(&self, i: usize, t: f64) -> Sample {
        let (q0, q1, d) = (self.q_start[i], self.q_goal[i], self.duration);
        if t <= self.t_start {
            return (q0, 0.0, 0.0);
        }
        if t >= self.t_start + d {
            return (q1, 0.0, 0.0);
        }
        let s = ((t - self.t_start) / d).clamp(0.0, 1.0);
        let r = 1.0 - s;
        let delta = q1 - q0;
        let p = s * s * s * (10.0 + s * (-15.0 + 6.0 * s));
        // Rounding must not carry q past q_goal before the end.
        let q = (q0 + delta * p).clamp(q0.min(q1), q0.max(q1));
        let qd = 30.0 * delta * (s * r) * (s * r) / d;
        let qdd = 60.0 * delta * (s * r) * (r - s) / (d * d);
        (q, qd, qdd)
    }

    /// The outputs at time t; `Err` (and nothing changed) if they are not finite.
    fn evaluate(&self, t: f64) -> Result<[Vec2; 3], String> {
        let mut out = [Vec2::zeros(); 3];
        let [q, qd, qdd] = &mut out;
        for i in 0..2 {
            (q[i], qd[i], qdd[i]) =
                if self.shape == SHAPE_QUINTIC { self.quintic(i, t) } else { self.sine(i, t) };
        }
        for (name, value) in ["q_ref", "qd_ref", "qdd_ref"].iter().zip(&out) {
            nonfinite(name, value).map_err(|_| format!("{name} at t = {t:e} is not finite"))?;
        }
        Ok(out)
    }

    fn advance_to(&mut self, t: f64) -> Result<(), String> {
        let [q, qd, qdd] = self.evaluate(t)?;
        (self.time, self.q, self.qd, self.qdd) = (t, q, qd, qdd);
        Ok(())
    }
}

impl Model for TrajectoryGenerator {
    const MODEL_IDENTIFIER: &'static str = "TrajectoryGenerator";
    const DESCRIPTION: &'static str = "Reference trajectory q_ref(t), qd_ref(t), qdd_ref(t) for a 2-joint arm: the paper's sine or a quintic point-to-point move";
    const DOCUMENTATION_HTML: &'static str = include_str!("trajectory_generator.html");

    const VARIABLES: &'static [Variable<Self>] = &[
        real_output!(
            "q_ref[1]",
            Some(Rad),
            |m| m.q[0],
            dependencies!("1", "offset[1]"),
            "Reference angle of joint 1 at the end of the last step (at the start time in Initialization Mode)"
        ),
        real_output!(
            "q_ref[2]",
            Some(Rad),
            |m| m.q[1],
            dependencies!("2", "offset[2]"),
            "Reference angle of joint 2 at the end of the last step (at the start time in Initialization Mode)"
        ),
        real_output!(
            "qd_ref[1]",
            Some(RadPerSecond),
            |m| m.qd[0],
            dependencies!("1"),
            "Reference velocity of joint 1, d q_ref[1]/dt, at the same time"
        ),
        real_output!(
            "qd_ref[2]",
            Some(RadPerSecond),
            |m| m.qd[1],
            dependencies!("2"),
            "Reference velocity of joint 2, d q_ref[2]/dt, at the same time"
        ),
        real_output!(
            "qdd_ref[1]",
            Some(RadPerSecondSquared),
            |m| m.qdd[0],
            dependencies!("1"),
            "Reference acceleration of joint 1, d2 q_ref[1]/dt2, at the same time"
        ),
        real_output!(
            "qdd_ref[2]",
            Some(RadPerSecondSquared),
            |m| m.qdd[1],
            dependencies!("2"),
            "Reference acceleration of joint 2, d2 q_ref[2]/dt2, at the same time"
        ),
        integer_parameter!(
            "shape",
            Fixed,
            SHAPE_SINE,
            [SHAPE_SINE, SHAPE_QUINTIC],
            |m| m.shape,
            "Trajectory shape: 0 = sine, q_ref[i] = offset[i] + amplitude[i] sin(2 pi frequency[i] t + phase[i]) + amplitude2[i] sin(2 pi frequency2[i] t + phase2[i]) (the default: the paper's q_d = sin 2 pi t, amplitude2 = 0); 1 = quintic, q_ref[i] moves from q_start[i] to q_goal[i] over [t_start, t_start + duration] along 10 s^3 - 15 s^4 + 6 s^5, s = (t - t_start)/duration, with zero velocity and acceleration at both ends, q_start[i] before and q_goal[i] after"
        ),
        real!(
            "amplitude[1]",
            Parameter,
            Fixed,
            Some(Rad),
            1.0,
            [-1e3, 1e3],
            |m| m.amplitude[0],
            "Sine: amplitude of joint 1"
        ),
        real!(
            "amplitude[2]",
            Parameter,
            Fixed,
            Some(Rad),
            1.0,
            [-1e3, 1e3],
            |m| m.amplitude[1],
            "Sine: amplitude of joint 2"
        ),
        real!(
            "frequency[1]",
            Parameter,
            Fixed,
            Some(Hertz),
            1.0,
            [0.0, 1e3],
            |m| m.frequency[0],
            "Sine: frequency of joint 1 (>= 0)"
        ),
        real!(
            "frequency[2]",
            Parameter,
            Fixed,
            Some(Hertz),
            1.0,
            [0.0, 1e3],
            |m| m.frequency[1],
            "Sine: frequency of joint 2 (>= 0)"
        ),
        real!(
            "phase[1]",
            Parameter,
            Fixed,
            Some(Rad),
            0.0,
            [-1e3, 1e3],
            |m| m.phase[0],
            "Sine: phase of joint 1"
        ),
        real!(
            "phase[2]",
            Parameter,
            Fixed,
            Some(Rad),
            0.0,
            [-1e3, 1e3],
            |m| m.phase[1],
            "Sine: phase of joint 2"
        ),
        real!(
            "offset[1]",
            Parameter,
            Fixed,
            Some(Rad),
            0.0,
            [-1e3, 1e3],
            |m| m.offset[0],
            "Sine: offset of joint 1"
        ),
        real!(
            "offset[2]",
            Parameter,
            Fixed,
            Some(Rad),
            0.0,
            [-1e3, 1e3],
            |m| m.offset[1],
            "Sine: offset of joint 2"
        ),
        real!(
            "q_start[1]",
            Parameter,
            Fixed,
            Some(Rad),
            0.0,
            [-1e3, 1e3],
            |m| m.q_start[0],
            "Quintic: angle of joint 1 up to t_start"
        ),
        real!(
            "q_start[2]",
            Parameter,
            Fixed,
            Some(Rad),
            0.0,
            [-1e3, 1e3],
            |m| m.q_start[1],
            "Quintic: angle of joint 2 up to t_start"
        ),
        real!(
            "q_goal[1]",
            Parameter,
            Fixed,
            Some(Rad),
            1.0,
            [-1e3, 1e3],
            |m| m.q_goal[0],
            "Quintic: angle of joint 1 from t_start + duration on"
        ),
        real!(
            "q_goal[2]",
            Parameter,
            Fixed,
            Some(Rad),
            1.0,
            [-1e3, 1e3],
            |m| m.q_goal[1],
            "Quintic: angle of joint 2 from t_start + duration on"
        ),
        real!(
            "t_start",
            Parameter,
            Fixed,
            Some(Second),
            0.0,
            [-1e6, 1e6],
            |m| m.t_start,
            "Quintic: time the move starts"
        ),
        real!(
            "duration",
            Parameter,
            Fixed,
            Some(Second),
            1.0,
            [0.0, 1e6],
            |m| m.duration,
            "Quintic: duration of the move (> 0)"
        ),
        real!(
            "amplitude2[1]",
            Parameter,
            Fixed,
            Some(Rad),
            0.0,
            [-1e3, 1e3],
            |m| m.amplitude2[0],
            "Sine: amplitude of the second tone of joint 1 (0: one tone)"
        ),
        real!(
            "amplitude2[2]",
            Parameter,
            Fixed,
            Some(Rad),
            0.0,
            [-1e3, 1e3],
            |m| m.amplitude2[1],
            "Sine: amplitude of the second tone of joint 2 (0: one tone)"
        ),
        real!(
            "frequency2[1]",
            Parameter,
            Fixed,
            Some(Hertz),
            1.0,
            [0.0, 1e3],
            |m| m.frequency2[0],
            "Sine: frequency of the second tone of joint 1 (>= 0)"
        ),
        real!(
            "frequency2[2]",
            Parameter,
            Fixed,
            Some(Hertz),
            1.0,
            [0.0, 1e3],
            |m| m.frequency2[1],
            "Sine: frequency of the second tone of joint 2 (>= 0)"
        ),
        real!(
            "phase2[1]",
            Parameter,
            Fixed,
            Some(Rad),
            0.0,
            [-1e3, 1e3],
            |m| m.phase2[0],
            "Sine: phase of the second tone of joint 1"
        ),
        real!(
            "phase2[2]",
            Parameter,
            Fixed,
            Some(Rad),
            0.0,
            [-1e3, 1e3],
            |m| m.phase2[1],
            "Sine: phase of the second tone of joint 2"
        ),
    ];

    fn validate_parameters(&self) -> Result<(), String> {
        // NaN is refused too
        if self.duration.is_nan() || self.duration <= 0.0 {
            return Err(format!("duration = {} must be > 0", self.duration));
        }
        for (name, f) in [("frequency", &self.frequency), ("frequency2", &self.frequency2)] {
            if let Some(i) = f.iter().position(|f| f.is_nan() || *f < 0.0) {
                return Err(format!("{name}[{}] = {} must be >= 0", i + 1, f[i]));
            }
        }
        // Peak |qdd| of the quintic is (10/√3) |q_goal - q_start| / duration².
        for i in 0..2 {
            let peak = 5.8 * (self.q_goal[i] - self.q_start[i]).abs() / (self.duration * self.duration);
            if !peak.is_finite() {
                return Err(format!(
                    "duration = {:e} is too short: the acceleration of joint {} is not finite",
                    self.duration,
                    i + 1
                ));
            }
        }
        Ok(())
    }

    fn initialize(&mut self, start_time: f64) -> Result<(), String> {
        self.advance_to(start_time)
    }

    fn do_step(&mut self, t: f64, h: f64) -> Result<(), String> {
        self.advance_to(t + h)
    }

    fn internal_state(&mut self, fields: &mut dyn StateFields) -> Result<(), String> {
        fields.f64("time", &mut self.time)
    }

    /// The outputs are a function of the time and the (already restored) parameters.
    fn restored(&mut self) -> Result<(), String> {
        self.advance_to(self.time)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fmi::fmu_state::{Snapshot, deserialize, serialize};
    use crate::fmi::model::with_start_values;
    use crate::fmi::status::State;

    const W: f64 = 2.0 * PI;

    fn started(shape: i32, t0: f64) -> TrajectoryGenerator {
        let mut m = with_start_values::<TrajectoryGenerator>();
        m.shape = shape;
        m.validate_parameters().unwrap();
        m.initialize(t0).unwrap();
        m
    }

    fn bits(v: &Vec2) -> [u64; 2] {
        [v[0].to_bits(), v[1].to_bits()]
    }

    /// The formulas of the Python master's `reference(t)`, bit for bit.
    fn paper(t: f64) -> [f64; 3] {
        let (s, c) = math::sin_cos(W * t);
        [s, W * c, -(W * W) * s]
    }

    fn assert_paper(m: &TrajectoryGenerator, t: f64) {
        let [q, qd, qdd] = paper(t);
        assert_eq!(bits(&m.q), [q.to_bits(); 2], "q at t = {t:e}");
        assert_eq!(bits(&m.qd), [qd.to_bits(); 2], "qd at t = {t:e}");
        assert_eq!(bits(&m.qdd), [qdd.to_bits(); 2], "qdd at t = {t:e}");
    }

    #[test]
    fn two_pi_times_frequency_is_pythons_two_pi() {
        assert_eq!((2.0 * PI * 1.0).to_bits(), W.to_bits());
        assert_eq!(W.to_bits(), 0x4019_21fb_5444_2d18, "Python's 2 * math.pi is 6.283185307179586");
    }

    #[test]
    fn sine_defaults_are_the_papers_reference_at_t0_and_after_steps() {
        for t0 in [0.0, 0.3, -1.25] {
            let mut m = started(SHAPE_SINE, t0);
            assert_eq!(m.time, t0);
            assert_paper(&m, t0);
            // the master's times t_{k+1} = fl(t_k + h), with round-off in h
            let (mut t, h) = (t0, 5e-5);
            for _ in 0..20_000 {
                m.do_step(t, h).unwrap();
                t += h;
                assert_eq!(m.time.to_bits(), t.to_bits());
                assert_paper(&m, t);
            }
        }
    }

    #[test]
    fn sine_with_parameters() {
        let mut m = with_start_values::<TrajectoryGenerator>();
        (m.amplitude, m.frequency, m.phase, m.offset) =
            (Vec2::new(0.5, 2.0), Vec2::new(0.25, 3.0), Vec2::new(0.1, -1.0), Vec2::new(-0.2, 0.7));
        m.initialize(0.0).unwrap();
        m.do_step(0.0, 0.4).unwrap();
        for i in 0..2 {
            let (a, w, p, o) = (m.amplitude[i], 2.0 * PI * m.frequency[i], m.phase[i], m.offset[i]);
            let x = w * 0.4 + p;
            assert_eq!(m.q[i], a * math::sin(x) + o);
            assert_eq!(m.qd[i], a * w * math::cos(x));
            assert_eq!(m.qdd[i], -(a * w * w) * math::sin(x));
        }
    }

    #[test]
    fn second_tone_adds_to_the_first() {
        let mut one = with_start_values::<TrajectoryGenerator>();
        (one.amplitude, one.frequency, one.phase, one.offset) =
            (Vec2::new(0.6, 0.4), Vec2::new(0.7, 1.9), Vec2::new(0.3, -2.0), Vec2::new(0.1, -0.4));
        let mut two = one.clone();
        (two.amplitude2, two.frequency2, two.phase2) =
            (Vec2::new(0.25, 0.1), Vec2::new(1.6, 0.55), Vec2::new(1.0, 0.0));
        two.validate_parameters().unwrap();
        for t in [0.0, 0.37, 2.5] {
            one.initialize(t).unwrap();
            two.initialize(t).unwrap();
            for i in 0..2 {
                let (a2, w2) = (two.amplitude2[i], 2.0 * PI * two.frequency2[i]);
                let (s2, c2) = math::sin_cos(w2 * t + two.phase2[i]);
                let (q1, qd1, qdd1) = (one.q[i] - one.offset[i], one.qd[i], one.qdd[i]);
                assert!((two.q[i] - (q1 + a2 * s2 + one.offset[i])).abs() < 1e-15);
                assert!((two.qd[i] - (qd1 + a2 * w2 * c2)).abs() < 1e-14);
                assert!((two.qdd[i] - (qdd1 - a2 * w2 * w2 * s2)).abs() < 1e-12);
            }
        }
        two.frequency2[1] = -0.5;
        assert!(two.validate_parameters().unwrap_err().contains("frequency2[2]"));
    }

    fn quintic(t_start: f64, duration: f64, q_start: [f64; 2], q_goal: [f64; 2]) -> TrajectoryGenerator {
        let mut m = with_start_values::<TrajectoryGenerator>();
        m.shape = SHAPE_QUINTIC;
        (m.t_start, m.duration) = (t_start, duration);
        (m.q_start, m.q_goal) = (Vec2::from(q_start), Vec2::from(q_goal));
        m.validate_parameters().unwrap();
        m
    }

    #[test]
    fn quintic_ends_exactly() {
        for (t_start, duration, q0, q1) in [
            (0.0, 1.0, [0.0, 0.1], [1.0, 0.3]),
            (0.3, 0.7, [0.2, -0.4], [-1.3, 2.9]),
            (1.0 / 3.0, 0.1, [0.1, 0.2], [0.7, 0.2]),
        ] {
            let mut m = quintic(t_start, duration, q0, q1);
            let end = t_start + duration;
            for (t, q) in [(t_start, q0), (t_start - 0.5, q0), (end, q1), (end + 1e-9, q1), (end + 10.0, q1)]
            {
                m.initialize(t).unwrap();
                assert_eq!(bits(&m.q), [q[0].to_bits(), q[1].to_bits()], "q at t = {t}");
                assert_eq!(bits(&m.qd), [0; 2], "qd at t = {t}");
                assert_eq!(bits(&m.qdd), [0; 2], "qdd at t = {t}");
            }
            // and as reached by steps: held after the end
            m.initialize(t_start).unwrap();
            let (mut t, h) = (t_start, duration / 64.0);
            while t < end + duration {
                m.do_step(t, h).unwrap();
                t += h;
                if t >= end {
                    assert_eq!(bits(&m.q), [q1[0].to_bits(), q1[1].to_bits()]);
                    assert_eq!(bits(&m.qd), [0; 2]);
                }
            }
        }
    }

    #[test]
    fn quintic_is_monotone_and_smooth_in_between() {
        let mut m = quintic(0.25, 1.5, [-0.3, 0.1], [0.8, 0.1 + 1e-12]);
        let n = 200_000;
        let mut last = m.clone();
        m.initialize(0.25).unwrap();
        for k in 1..=n {
            last.clone_from(&m);
            let t = 0.25 + 1.5 * k as f64 / n as f64;
            m.initialize(t).unwrap();
            for i in 0..2 {
                assert!(m.q[i] >= last.q[i], "q[{i}] decreases at t = {t}");
                assert!(m.q[i] <= m.q_goal[i] && m.q[i] >= m.q_start[i]);
                assert!(m.qd[i] >= 0.0);
            }
        }
        // the derivatives agree with central differences of q in the middle of the move
        let (t, e) = (0.7, 1e-5);
        let at = |t: f64| {
            let mut c = m.clone();
            c.initialize(t).unwrap();
            c
        };
        let (a, b, c) = (at(t - e), at(t), at(t + e));
        let fd_qd = (c.q[0] - a.q[0]) / (2.0 * e);
        let fd_qdd = (c.q[0] - 2.0 * b.q[0] + a.q[0]) / (e * e);
        assert!((b.qd[0] - fd_qd).abs() < 1e-8, "{} vs {fd_qd}", b.qd[0]);
        assert!((b.qdd[0] - fd_qdd).abs() < 1e-4, "{} vs {fd_qdd}", b.qdd[0]);
        let fd_qdd2 = (c.qd[0] - a.qd[0]) / (2.0 * e);
        assert!((b.qdd[0] - fd_qdd2).abs() < 1e-7);
        // peak velocity 15/8 Δ/D at the midpoint
        let mid = at(1.0);
        assert!((mid.qd[0] - 1.875 * 1.1 / 1.5).abs() < 1e-14);
        assert!(mid.qdd[0].abs() < 1e-12);
    }

    #[test]
    fn outputs_after_do_step_are_the_values_at_t_plus_h() {
        for shape in [SHAPE_SINE, SHAPE_QUINTIC] {
            let mut m = started(shape, 0.1);
            let reference = |t| started(shape, t);
            m.do_step(0.1, 0.2).unwrap();
            let r = reference(0.1 + 0.2);
            assert_eq!((bits(&m.q), bits(&m.qd), bits(&m.qdd)), (bits(&r.q), bits(&r.qd), bits(&r.qdd)));
            assert_eq!(m.time, 0.1 + 0.2);
        }
    }

    /// The model through a serialized FMU state.
    fn round_trip(m: &TrajectoryGenerator) -> TrajectoryGenerator {
        let snapshot = Snapshot {
            state: State::StepComplete,
            model: m.clone(),
            experiment: None,
            time: m.time,
            initial_outputs_stale: false,
            model_exchange: false,
        };
        deserialize::<TrajectoryGenerator>(&serialize(&snapshot)).expect("own bytes decode").model
    }

    #[test]
    fn internal_state_round_trips_bitwise() {
        for shape in [SHAPE_SINE, SHAPE_QUINTIC] {
            let mut m = started(shape, 0.0);
            let mut t = 0.0;
            for _ in 0..7 {
                m.do_step(t, 0.0731).unwrap();
                t += 0.0731;
            }
            let r = round_trip(&m);
            assert_eq!((bits(&m.q), bits(&m.qd), bits(&m.qdd)), (bits(&r.q), bits(&r.qd), bits(&r.qdd)));
            assert_eq!(m.time.to_bits(), r.time.to_bits());
        }
    }

    #[test]
    fn parameters_are_validated() {
        let mut m = with_start_values::<TrajectoryGenerator>();
        m.duration = 0.0;
        assert!(m.validate_parameters().is_err());
        m.duration = 1e-200;
        assert!(m.validate_parameters().is_err());
        m.duration = 1.0;
        m.frequency[1] = -1.0;
        assert!(m.validate_parameters().is_err());
        m.frequency[1] = 0.0;
        assert!(m.validate_parameters().is_ok());
    }

    #[test]
    fn failed_step_changes_nothing() {
        let mut m = started(SHAPE_SINE, 0.0);
        let before = m.clone();
        assert!(m.do_step(0.0, f64::MAX).is_err());
        assert_eq!(bits(&m.q), bits(&before.q));
        assert_eq!(m.time, before.time);
    }
}
