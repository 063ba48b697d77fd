//! The arm metrics (`cosim --metrics`): a [`Recorder`] that reduces the recorded columns of
//! a closed loop of the arm (by name, see [`Columns`]) to the numbers a study stores, as
//! `armfmu.study.evaluate` computes them from a trajectory:
//!
//! - `rms_e_0_10`, `rms_e_2_10`, `max_abs_e_2_10`: e = q − q_ref over [0, stop], [2, stop];
//! - `peak_abs_tau`, `rms_tau`: the torque held over each step; `peak_abs_tau_after_0_1`: over
//!   the steps from t >= 0.1 s on (past the start-up transient);
//! - `rms_obs_qd_err` (over [0.5, stop]), `peak_obs_qd_err_0_01` (over [0, 0.1]): q̇ − q̂̇,
//!   when the controller has an observer output, else null;
//! - `hf_tau`: RMS over [2, stop − 0.01] of τ minus its 10 ms moving average (numpy's
//!   `convolve(..., mode="same")`), and `growth`: RMS e of the last quarter of [2, stop]
//!   over that of the first; both null unless stop > 2.02 s.
//!
//! Per joint, as pairs. Sums run in row order, as numpy reduces an (m, 2) array over axis 0,
//! so every metric has numpy's bits except `hf_tau`: numpy's moving average is a BLAS dot
//! product whose summation order is not numpy's to fix (tests/python/host/test_study.py states
//! the tolerance).

use std::io;

use super::Grid;
use super::record::Recorder;

/// The columns the metrics read.
pub struct Columns;

impl Columns {
    pub const Q: [&'static str; 2] = ["arm.q[1]", "arm.q[2]"];
    pub const QD: [&'static str; 2] = ["arm.qd[1]", "arm.qd[2]"];
    pub const Q_REF: [&'static str; 2] = ["trajectory.q_ref[1]", "trajectory.q_ref[2]"];
    /// The arm's input: the torque held over [t_k, t_k+1].
    pub const TAU: [&'static str; 2] = ["arm.tau[1]", "arm.tau[2]"];
    /// Optional: the observer's estimate.
    pub const QD_HAT: [&'static str; 2] = ["controller.qd_hat[1]", "controller.qd_hat[2]"];
}

/// The moving-average window of `hf_tau` (s), the steady state's start (s) and the end of the
/// start-up transient that `peak_abs_tau_after_0_1` leaves out (s).
const SMOOTH_WINDOW: f64 = 0.01;
const STEADY: f64 = 2.0;
const TRANSIENT: f64 = 0.1;

type Pair = [f64; 2];

#[derive(Clone, Debug, Default)]
struct Acc {
    n: usize,
    sum_sq: Pair,
    max_abs: Pair,
}

impl Acc {
    fn add(&mut self, x: Pair) {
        for ((sum, max), xj) in self.sum_sq.iter_mut().zip(&mut self.max_abs).zip(x) {
            *sum += xj * xj;
            let a = xj.abs();
            // np.max propagates NaN
            *max = if a.is_nan() || max.is_nan() { f64::NAN } else { max.max(a) };
        }
        self.n += 1;
    }
    fn rms(&self) -> Option<Pair> {
        (self.n > 0).then(|| self.sum_sq.map(|s| (s / self.n as f64).sqrt()))
    }
    fn max(&self) -> Option<Pair> {
        (self.n > 0).then_some(self.max_abs)
    }
}

fn rms_of(xs: &[Pair]) -> Pair {
    let mut a = Acc::default();
    xs.iter().for_each(|&x| a.add(x));
    a.rms().unwrap_or([f64::NAN; 2])
}

/// The accumulated metrics of one run.
#[derive(Default)]
pub struct ArmMetrics {
    at: Vec<usize>,
    hat_at: Option<[usize; 2]>,
    step: f64,
    t: Vec<f64>,
    e: Vec<Pair>,
    tau: Vec<Pair>,
    obs: Vec<Pair>,
}

impl Recorder for ArmMetrics {
    fn begin(&mut self, columns: &[String], grid: &Grid) -> Result<(), String> {
        let find = |name: &str| columns.iter().position(|c| c == name);
        let need = Columns::Q.iter().chain(&Columns::Q_REF).chain(&Columns::TAU).chain(&Columns::QD);
        self.at = need
            .map(|name| {
                find(name).ok_or_else(|| format!("--metrics needs a column {name:?} (the system has none)"))
            })
            .collect::<Result<_, _>>()?;
        self.hat_at = match (find(Columns::QD_HAT[0]), find(Columns::QD_HAT[1])) {
            (Some(a), Some(b)) => Some([a, b]),
            _ => None,
        };
        self.step = grid.step;
        Ok(())
    }

    fn row(&mut self, v: &[f64]) -> io::Result<()> {
        let a = &self.at;
        self.t.push(v[0]);
        self.e.push([v[a[0]] - v[a[2]], v[a[1]] - v[a[3]]]);
        self.tau.push([v[a[4]], v[a[5]]]);
        if let Some(h) = self.hat_at {
            self.obs.push([v[a[6]] - v[h[0]], v[a[7]] - v[h[1]]]);
        }
        Ok(())
    }

    fn finish(&mut self) -> io::Result<()> {
        Ok(())
    }
}

/// A JSON pair, `[null, null]` for none.
fn pair(p: Option<Pair>) -> String {
    match p {
        Some([a, b]) => format!("[{}, {}]", super::json::num(a), super::json::num(b)),
        None => "[null, null]".into(),
    }
}

impl ArmMetrics {
    /// Indices of the rows with t in [a, stop] (numpy's tolerance 1e-9·max(1, |stop|)).
    fn window(&self, a: f64) -> impl Iterator<Item = usize> + '_ {
        let stop = self.t.last().copied().unwrap_or(0.0);
        let tol = 1e-9 * stop.abs().max(1.0);
        (0..self.t.len()).filter(move |&k| self.t[k] >= a - tol && self.t[k] <= stop + tol)
    }

    fn acc(&self, rows: impl Iterator<Item = usize>, of: &[Pair]) -> Acc {
        let mut acc = Acc::default();
        rows.for_each(|k| acc.add(of[k]));
        acc
    }

    /// The metrics as a JSON object (None: no row was recorded).
    pub fn json(&self) -> Option<String> {
        let n = self.t.len().checked_sub(1)?;
        let e_all = self.acc(self.window(0.0), &self.e);
        let e_ss = self.acc(self.window(STEADY), &self.e);
        let tau = self.acc(0..n, &self.tau);
        let tau_late = self.acc((0..n).filter(|&k| self.t[k] >= TRANSIENT - 1e-9), &self.tau);
        let (obs, peak) = match self.hat_at {
            Some(_) => {
                let early = (0..=n).filter(|&k| self.t[k] <= 0.1 + 1e-12);
                (pair(self.acc(self.window(0.5), &self.obs).rms()), pair(self.acc(early, &self.obs).max()))
            }
            None => ("null".into(), "null".into()),
        };
        let long = self.t[n] > STEADY + 2.0 * SMOOTH_WINDOW;
        let (hf, growth) = if long {
            (pair(Some(self.hf_tau())), pair(Some(self.growth())))
        } else {
            ("null".into(), "null".into())
        };
        Some(format!(
            "{{\"rms_e_0_10\": {}, \"rms_e_2_10\": {}, \"max_abs_e_2_10\": {}, \"peak_abs_tau\": {}, \"rms_tau\": {}, \
             \"rms_obs_qd_err\": {obs}, \"peak_obs_qd_err_0_01\": {peak}, \"hf_tau\": {hf}, \"growth\": {growth}, \
             \"peak_abs_tau_after_0_1\": {}}}",
            pair(e_all.rms()),
            pair(e_ss.rms()),
            pair(e_ss.max()),
            pair(tau.max()),
            pair(tau.rms()),
            pair(tau_late.max()),
        ))
    }

    /// RMS e of the last quarter of the steady rows over that of the first quarter.
    fn growth(&self) -> Pair {
        let steady: Vec<Pair> =
            (0..self.t.len()).filter(|&k| self.t[k] >= STEADY - 1e-9).map(|k| self.e[k]).collect();
        let k = steady.len() / 4;
        let (first, last) = (rms_of(&steady[..k]), rms_of(&steady[steady.len() - k..]));
        // numpy: e[-0:] is every row, and np.maximum propagates NaN
        let last = if k == 0 { rms_of(&steady) } else { last };
        [0, 1].map(|j| last[j] / if first[j].is_nan() { f64::NAN } else { first[j].max(1e-12) })
    }

    /// RMS of τ − its moving average over the steady rows away from the last window.
    fn hf_tau(&self) -> Pair {
        let n = self.t.len() - 1;
        let tau = &self.tau[..n];
        let width = ((SMOOTH_WINDOW / self.step).round_ties_even() as usize).max(1);
        let end = self.t[n - 1] - SMOOTH_WINDOW;
        let rows: Vec<usize> = (0..n).filter(|&k| self.t[k] >= STEADY - 1e-9 && self.t[k] <= end).collect();
        let smooth = moving_average(tau, &rows, width);
        let mut acc = Acc::default();
        for (&k, s) in rows.iter().zip(&smooth) {
            acc.add([tau[k][0] - s[0], tau[k][1] - s[1]]);
        }
        acc.rms().unwrap_or([f64::NAN; 2])
    }
}

/// numpy's `convolve(x, ones(w) / w, mode="same")` at `rows` (ascending): the sum of
/// x[i − w/2 + m]·(1/w) over m = 0..w (indices inside x), in that order. Four rows at a time,
/// each with its own sums (independent chains, the same order per row).
fn moving_average(x: &[Pair], rows: &[usize], width: usize) -> Vec<Pair> {
    let k = 1.0 / width as f64;
    let left = width / 2;
    let inside = |i: usize| i >= left && i - left + width <= x.len();
    let one = |i: usize| {
        let mut s = [0.0; 2];
        for m in 0..width {
            if let Some(v) = (i + m).checked_sub(left).and_then(|j| x.get(j)) {
                s[0] += v[0] * k;
                s[1] += v[1] * k;
            }
        }
        s
    };
    let mut out = Vec::with_capacity(rows.len());
    let mut r = 0;
    while r < rows.len() {
        let block = &rows[r..rows.len().min(r + 4)];
        if block.len() == 4 && block.iter().all(|&i| inside(i)) {
            let mut s = [[0.0f64; 2]; 4];
            for m in 0..width {
                for (b, &i) in block.iter().enumerate() {
                    let v = x[i - left + m];
                    s[b][0] += v[0] * k;
                    s[b][1] += v[1] * k;
                }
            }
            out.extend_from_slice(&s);
        } else {
            out.extend(block.iter().map(|&i| one(i)));
        }
        r += block.len();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moving_average_matches_the_direct_sum_and_numpys_edges() {
        let x: Vec<Pair> = (0..50).map(|i| [(i as f64 * 0.37).sin(), (i * i) as f64]).collect();
        let rows: Vec<usize> = (0..50).collect();
        let got = moving_average(&x, &rows, 6);
        // numpy.convolve(x, ones(6)/6, "same")[0] = (x0 + x1 + x2) / 6 (the window x[-3..3])
        let k = 1.0 / 6.0;
        assert_eq!(got[0][1], 0.0 * k + 1.0 * k + 4.0 * k);
        let direct = |i: usize| (0..6).fold(0.0, |s, m| s + x[i + m - 3][1] * k);
        assert_eq!(got[20][1], direct(20));
        assert_eq!(got[46][1], direct(46));
        assert_eq!(got[49][1], (46..50).fold(0.0, |s, j| s + x[j][1] * k));
    }

    #[test]
    fn metrics_of_a_known_trajectory() {
        let mut m = ArmMetrics::default();
        let cols: Vec<String> = ["t", "arm.q[1]", "arm.q[2]", "trajectory.q_ref[1]", "trajectory.q_ref[2]"]
            .iter()
            .chain(&["arm.tau[1]", "arm.tau[2]", "arm.qd[1]", "arm.qd[2]"])
            .map(|s| s.to_string())
            .collect();
        m.begin(&cols, &Grid { start: 0.0, stop: 3.0, step: 1.0 }).unwrap();
        for (k, tau) in [(0, 5.0), (1, -3.0), (2, 2.0), (3, f64::NAN)] {
            let t = k as f64;
            m.row(&[t, t, 0.0, 0.0, 0.0, tau, 0.0, 0.0, 0.0]).unwrap();
        }
        let v: serde_like::Json = serde_like::parse(&m.json().unwrap());
        assert_eq!(v.get("rms_e_2_10"), "[2.5495097567963922, 0.0]");
        assert_eq!(v.get("max_abs_e_2_10"), "[3.0, 0.0]");
        assert_eq!(v.get("peak_abs_tau"), "[5.0, 0.0]");
        assert_eq!(v.get("peak_abs_tau_after_0_1"), "[3.0, 0.0]"); // rows 1 and 2 (t >= 0.1)
        assert_eq!(v.get("rms_obs_qd_err"), "null");
        assert!(
            m.begin(&cols[..3], &Grid { start: 0.0, stop: 1.0, step: 1.0 }).unwrap_err().contains("q_ref")
        );
    }

    /// Just enough JSON reading for the test: the text of one top-level value.
    mod serde_like {
        pub struct Json(String);
        pub fn parse(s: &str) -> Json {
            Json(s.to_string())
        }
        impl Json {
            pub fn get(&self, key: &str) -> String {
                let at = self.0.find(&format!("\"{key}\": ")).expect(key) + key.len() + 4;
                let rest = &self.0[at..];
                let end = if rest.starts_with('[') {
                    rest.find(']').unwrap() + 1
                } else {
                    rest.find([',', '}']).unwrap()
                };
                rest[..end].to_string()
            }
        }
    }
}
