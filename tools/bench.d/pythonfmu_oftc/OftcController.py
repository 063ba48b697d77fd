"""OFTC + high-gain observer as a PythonFMU (pure Python): the benchmark twin of our
OftcController.fmu, with the same variable names, so that the fmpy master (armfmu.master)
drives it with exactly the same FMI calls. Same equations as src/control/ (eqs. 22, 23 of the paper),
same sampling semantics (tau computed from the inputs at t and held over [t, t+h]; the
observer integrated across the step with classic RK4 substeps of 0.05 eps / max(h1, sqrt h2, 1)).

Build: pythonfmu build -f tools/bench.d/pythonfmu_oftc/OftcController.py -d <out dir>
(tools/bench does it). Benchmark use only: no input validation.
"""

import math

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real


def _sig(x, a):
    if x > 0.0:
        return abs(x) ** a
    if x < 0.0:
        return -(abs(x) ** a)
    return 0.0


class OftcController(Fmi2Slave):
    author = "robot-arm-fmu benchmark"
    description = "OFTC + nonlinear high-gain observer in pure Python (PythonFMU twin of OftcController.fmu)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.law = 0  # the paper's law only (the presets set it)
        self.q = [0.0, 0.0]
        self.q_ref = [0.0, 0.0]
        self.qd_ref = [0.0, 0.0]
        self.qdd_ref = [0.0, 0.0]
        self.tau = [0.0, 0.0]
        self.q_hat = [0.0, 0.0]
        self.qd_hat = [0.0, 0.0]
        self.Kp = [100.0, 100.0]
        self.Kd = [50.0, 50.0]
        self.alpha1 = 0.8
        self.h1 = 1.0
        self.h2 = 1.0
        self.epsilon = 0.01
        self.p_nom = [0.0268, 0.01528, -0.00025, 0.0041]
        self.fv_nom = [0.6144, 0.012]
        self.fc_nom = [0.8575, 0.0447]
        self.observer_friction = False
        self._init_mode = False
        self._stale = True

        def vec(name, store, causality, variability=None, n=2):
            for i in range(n):
                def get(i=i, store=store):
                    if causality == Fmi2Causality.output:
                        self._refresh()
                    return getattr(self, store)[i]

                def put(v, i=i, store=store):
                    getattr(self, store)[i] = v
                    self._stale = True

                kw = dict(causality=causality, getter=get)
                if causality != Fmi2Causality.output:
                    kw["setter"] = put
                if variability is not None:
                    kw["variability"] = variability
                self.register_variable(Real(f"{name}[{i + 1}]", **kw))

        vec("q", "q", Fmi2Causality.input)
        vec("q_ref", "q_ref", Fmi2Causality.input)
        vec("qd_ref", "qd_ref", Fmi2Causality.input)
        vec("qdd_ref", "qdd_ref", Fmi2Causality.input)
        vec("tau", "tau", Fmi2Causality.output)
        vec("q_hat", "q_hat", Fmi2Causality.output)
        vec("qd_hat", "qd_hat", Fmi2Causality.output)
        vec("Kp", "Kp", Fmi2Causality.parameter, Fmi2Variability.tunable)
        vec("Kd", "Kd", Fmi2Causality.parameter, Fmi2Variability.tunable)
        for name in ("alpha1", "h1", "h2", "epsilon"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        vec("p_nom", "p_nom", Fmi2Causality.parameter, Fmi2Variability.fixed, n=4)
        vec("fv_nom", "fv_nom", Fmi2Causality.parameter, Fmi2Variability.fixed)
        vec("fc_nom", "fc_nom", Fmi2Causality.parameter, Fmi2Variability.fixed)
        self.register_variable(Boolean("observer_friction", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed))
        self.register_variable(Integer("law", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))

    # -- model -----------------------------------------------------------------------------
    def _inertia(self, q2):
        p1, p2, p3, p4 = self.p_nom
        s, c = math.sin(q2), math.cos(q2)
        k = p3 * c - p4 * s
        return p1 + p2 + 2.0 * k, p2 + k, p2, p3 * s + p4 * c

    def _torque(self):
        m11, m12, m22, b = self._inertia(self.q[1])
        a1 = self.alpha1
        a2 = 2.0 * a1 / (a1 + 1.0)
        qd, qdd = self.qd_ref, self.qdd_ref
        out = []
        for i in range(2):
            e = self.q[i] - self.q_ref[i]
            ed = self.qd_hat[i] - qd[i]
            out.append(-self.Kp[i] * _sig(e, a1) - self.Kd[i] * _sig(ed, a2))
        # + M0 qdd_ref + C0(q, qd_ref) qd_ref
        out[0] += m11 * qdd[0] + m12 * qdd[1] - b * qd[1] * (2.0 * qd[0] + qd[1])
        out[1] += m12 * qdd[0] + m22 * qdd[1] + b * qd[0] * qd[0]
        return out

    def _observer(self, tau, h):
        m11, m12, m22, b = self._inertia(self.q[1])
        inv_det = 1.0 / (m11 * m22 - m12 * m12)
        i11, i12, i22 = m22 * inv_det, -m12 * inv_det, m11 * inv_det
        k1 = self.h1 / self.epsilon
        k2 = self.h2 / (self.epsilon * self.epsilon)
        q0, q1 = self.q
        t0, t1 = tau
        fric = self.observer_friction
        fv, fc = self.fv_nom, self.fc_nom

        def rhs(a0, a1, v0, v1):
            e0, e1 = q0 - a0, q1 - a1
            r0 = t0 + b * v1 * (2.0 * v0 + v1)
            r1 = t1 - b * v0 * v0
            if fric:
                r0 -= fv[0] * v0 + fc[0] * ((v0 > 0) - (v0 < 0))
                r1 -= fv[1] * v1 + fc[1] * ((v1 > 0) - (v1 < 0))
            return (v0 + e0 * k1, v1 + e1 * k1,
                    i11 * r0 + i12 * r1 + e0 * k2, i12 * r0 + i22 * r1 + e1 * k2)

        sub = 0.05 * self.epsilon / max(max(self.h1, math.sqrt(self.h2)), 1.0)
        n = max(math.ceil(h / sub), 1)
        hs = h / n
        half, sixth = 0.5 * hs, hs / 6.0
        a0, a1 = self.q_hat
        v0, v1 = self.qd_hat
        for _ in range(n):
            k1_ = rhs(a0, a1, v0, v1)
            k2_ = rhs(a0 + k1_[0] * half, a1 + k1_[1] * half, v0 + k1_[2] * half, v1 + k1_[3] * half)
            k3_ = rhs(a0 + k2_[0] * half, a1 + k2_[1] * half, v0 + k2_[2] * half, v1 + k2_[3] * half)
            k4_ = rhs(a0 + k3_[0] * hs, a1 + k3_[1] * hs, v0 + k3_[2] * hs, v1 + k3_[3] * hs)
            a0 += (k1_[0] + (k2_[0] + k3_[0]) * 2.0 + k4_[0]) * sixth
            a1 += (k1_[1] + (k2_[1] + k3_[1]) * 2.0 + k4_[1]) * sixth
            v0 += (k1_[2] + (k2_[2] + k3_[2]) * 2.0 + k4_[2]) * sixth
            v1 += (k1_[3] + (k2_[3] + k3_[3]) * 2.0 + k4_[3]) * sixth
        self.q_hat = [a0, a1]
        self.qd_hat = [v0, v1]

    def _refresh(self):
        # Initialization Mode: outputs follow the inputs set there (p1_hat = q, p2_hat = 0)
        if self._init_mode and self._stale:
            self.q_hat = list(self.q)
            self.qd_hat = [0.0, 0.0]
            self.tau = self._torque()
            self._stale = False

    # -- FMI -------------------------------------------------------------------------------
    def enter_initialization_mode(self):
        self._init_mode = True
        self._stale = True

    def exit_initialization_mode(self):
        self._refresh()
        self._init_mode = False

    def do_step(self, current_time, step_size):
        if self.law != 0:  # the twin has the paper's law only: refuse rather than compute another
            return False
        tau = self._torque()
        self._observer(tau, step_size)
        self.tau = tau
        return True
