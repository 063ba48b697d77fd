"""The FMI cross-check vendor tree ``target/cross-check/``: our FMUs with their reference results,
and the results of every importer that runs here, judged by the cross-check's own rules.

Run through ``tools/cross-check`` (``python -m armfmu.cross_check [--out DIR] [--importers ...]``).
The reference files (``_ref.csv``, ``_in.csv``, ``_ref.opt``) are the host crate's
(``package-fmus --reference-out target/reference``, which ``tools/package`` runs): the model code
stepped on the host. Layout (fmi-standard.org's "Compatibility information")::

    fmus/<fmiVersion>/<cs|me>/<platform>/robot_arm_fmu/<version>/<Model>/
        <Model>.fmu  <Model>_ref.csv  [<Model>_in.csv]  <Model>_ref.opt  ReadMe.md
    results/<fmiVersion>/<cs|me>/<platform>/<Importer>/<Version>/robot_arm_fmu/<version>/<Model>/
        passed|failed|rejected  <Model>_out.csv  ReadMe.md

An importer's outcome: ``rejected`` when it did not simulate the FMU (the error is in its ReadMe),
else ``passed`` when fmpy's ``fmpy.cross_check.validate_result`` finds no problem in its
``_out.csv`` against ``_ref.csv``, else ``failed`` with fmpy's message.
"""

from __future__ import annotations

import argparse
import functools
import os
import re
import shutil
import tempfile
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from armfmu import paths, shared_tools
from armfmu.child import ChildFailed, in_child

TOOL = "robot_arm_fmu"
DEFAULT_OUT = paths.REPO_ROOT / "target" / "cross-check"
REFERENCE_DIR = paths.REPO_ROOT / "target" / "reference"
FMU_DIRS = {"2.0": paths.DEFAULT_FMU_DIR, "3.0": paths.REPO_ROOT / "target" / "fmu3"}
# platform folders of the tree; every .fmu carries both binaries, only the first runs here
PLATFORMS = {"2.0": ("linux64", "win64"), "3.0": ("x86_64-linux", "x86_64-windows")}
CHILD_TIMEOUT = 300.0  # s, one importer run
DOC = paths.REPO_ROOT / "docs" / "cross-check.md"
OUTCOMES = ("passed", "failed", "rejected")


def tool_version() -> str:
    """The workspace version (Cargo.toml), which modelDescription.xml's generationTool carries."""
    with open(paths.REPO_ROOT / "Cargo.toml", "rb") as f:
        return tomllib.load(f)["workspace"]["package"]["version"]


@dataclass(frozen=True)
class Case:
    """One FMU of the tree: FMI version, interface type and model."""

    fmi_version: str
    kind: str  # "cs" or "me"
    model: str

    @property
    def fmu(self) -> Path:
        return FMU_DIRS[self.fmi_version] / f"{self.model}.fmu"

    @property
    def references(self) -> Path:
        return REFERENCE_DIR / self.fmi_version / self.model

    def file(self, suffix: str) -> Path:
        """``<references>/<Model><suffix>`` (``_ref.csv``, ``_in.csv``, ``_ref.opt``)."""
        return self.references / f"{self.model}{suffix}"

    def fmu_folder(self, root: Path, platform: str) -> Path:
        return root / "fmus" / self.fmi_version / self.kind / platform / TOOL / tool_version() / self.model

    def result_folder(self, root: Path, importer: str, version: str) -> Path:
        platform = PLATFORMS[self.fmi_version][0]
        return (root / "results" / self.fmi_version / self.kind / platform / importer / version / TOOL
                / tool_version() / self.model)


CASES = [Case(v, "cs", m) for v in ("2.0", "3.0") for m in paths.MODELS] + \
        [Case(v, "me", paths.PLANT) for v in ("2.0", "3.0")]

WHAT = {
    "TwoLinkArm": "the planar 2-joint arm (inertia coupling, Coriolis, viscous and Coulomb friction as a "
                  "stick/slip hybrid system); inputs: the joint torques tau",
    "OftcController": "the finite-time output-feedback controller with its nonlinear high-gain observer; "
                      "inputs: the measured angles q and the reference q_ref, qd_ref, qdd_ref",
    "FidcController": "the finite-time state-feedback controller; inputs: the angles q, the velocities qd "
                      "and the reference q_ref, qd_ref, qdd_ref",
    "TrajectoryGenerator": "the reference trajectory q_d = sin 2 pi t with its first two derivatives; no inputs",
}


def fmu_readme(case: Case, options: dict) -> str:
    """ReadMe.md of an FMU folder: what the FMU is, what it exercises, the experiment."""
    inputs = case.file("_in.csv").is_file()
    kind = {"cs": "Co-Simulation", "me": "Model Exchange"}[case.kind]
    lines = [
        f"# {case.model} (FMI {case.fmi_version} {kind}, {TOOL} {tool_version()})", "",
        f"{case.model}: {WHAT[case.model]}.", "",
        f"- Experiment (`{case.model}_ref.opt`): StartTime {options['StartTime']:g} s, StopTime "
        f"{options['StopTime']:g} s, StepSize {options['StepSize']:g} s"
        + (f", RelTol {options['RelTol']:g} (the reference is the Co-Simulation result, integrated with "
           "the FMU's own substeps)" if case.kind == "me" else "")
        + f", files on a {options['OutputIntervalLength']:g} s grid (OutputIntervalLength); default parameters.",
        "- " + (f"Inputs: `{case.model}_in.csv`, on that grid, interpolated linearly between its rows; smooth "
                "signals defined in the host crate's reference module." if inputs else "No inputs."),
        f"- `{case.model}_ref.csv`: computed by the model code itself on the host, stepped as an importer "
        "steps the FMU (inputs set at t, step over [t, t+h], outputs at t+h, kept on the grid).",
        "- Exercises: " + ("fixed-step Co-Simulation, real inputs and outputs, vectors as indexed scalars"
                           if case.fmi_version == "2.0" and case.kind == "cs" else
                           "Model Exchange with state events (the stick/slip switching of Coulomb friction)"
                           if case.kind == "me" else "FMI 3.0 arrays (q, tau, ... as Float64[2])") + ".",
        "- The FMU holds the binaries for x86-64 Linux, x86-64 Windows and ARM64 Linux; the results here "
        "are from importers on x86-64 Linux.",
    ]
    if case.fmi_version == "3.0":
        lines.append("- The FMU embeds the same reference under `extra/org.fmi-standard.fmi-ls-ref/`.")
    return "\n".join(lines) + "\n"


def write_fmus(root: Path, cases=CASES) -> list[Path]:
    """Every case's FMU folder on both platforms; returns the folders."""
    from fmpy.util import read_ref_opt_file

    folders = []
    for case in cases:
        missing = [p for p in (case.fmu, case.file("_ref.csv"), case.file("_ref.opt")) if not p.is_file()]
        if missing:
            raise FileNotFoundError(f"{missing}: run tools/package (package-fmus --reference-out)")
        options = read_ref_opt_file(case.file("_ref.opt"))
        for platform in PLATFORMS[case.fmi_version]:
            folder = case.fmu_folder(root, platform)
            folder.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(case.fmu, folder / case.fmu.name)
            for suffix in ("_ref.csv", "_in.csv", "_ref.opt"):
                if case.file(suffix).is_file():
                    shutil.copyfile(case.file(suffix), folder / f"{case.model}{suffix}")
            (folder / "ReadMe.md").write_text(fmu_readme(case, options))
            folders.append(folder)
    return folders


# --- comparing a result with the reference, by fmpy's rules -----------------------------------
def scalar_columns(signals: np.ndarray) -> np.ndarray:
    """A result with FMI 3.0 array columns (``q`` of shape (2,)) as one column per element
    (``q[1]``, ``q[2]``): fmpy's ``validate_result`` compares scalar signals only."""
    names, columns = [], []
    for name in signals.dtype.names:
        values = np.asarray(signals[name], dtype=float)
        if values.ndim == 1:
            names.append(name)
            columns.append(values)
        else:
            for i in range(values.shape[1]):
                names.append(f"{name}[{i + 1}]")
                columns.append(values[:, i])
    return np.rec.fromarrays(columns, names=names)


def judge(out_csv: Path, case: Case) -> tuple[str, str | None, float]:
    """("passed", None) or ("failed", fmpy's reason) for the result ``out_csv`` of ``case``, and
    the largest |result - reference| of any reference variable (the result interpolated to the
    reference's times): how close the importer came, beyond what the rules ask."""
    from fmpy.cross_check import validate_result
    from fmpy.util import read_csv, read_ref_opt_file

    options = read_ref_opt_file(case.file("_ref.opt"))
    result = scalar_columns(read_csv(out_csv))
    reference = scalar_columns(read_csv(case.file("_ref.csv")))
    problem = validate_result(result=result, reference=reference,
                              t_start=options["StartTime"], t_stop=options["StopTime"])
    common = [n for n in reference.dtype.names[1:] if n in result.dtype.names]
    deviation = max((float(np.max(np.abs(np.interp(reference["time"], result["time"], result[n]) - reference[n])))
                     for n in common), default=float("nan"))
    return ("passed", None, deviation) if problem is None else ("failed", problem, deviation)


# --- the importers ----------------------------------------------------------------------------
@dataclass(frozen=True)
class Run:
    """What an importer run needs: the FMU, its inputs (structured array on the output grid, or
    None), the recorded variables (the reference's columns, FMI 2.0 or FMI 3.0 names) and the
    experiment (step h; the result is kept on the output grid, a multiple of h)."""

    case: Case
    fmu: Path
    inputs: np.ndarray | None
    outputs: list
    start: float
    stop: float
    step: float
    interval: float
    rel_tol: float

    @property
    def steps(self) -> int:
        return int(round((self.stop - self.start) / self.step))

    @property
    def per_output(self) -> int:
        """Steps per output row."""
        return int(round(self.interval / self.step))

    def time(self, k: int) -> float:
        return self.start + k * self.step

    @functools.cached_property
    def _step_inputs(self) -> tuple:
        if self.inputs is None:
            return (), np.zeros((self.steps + 1, 0))
        names = self.inputs.dtype.names[1:]
        t = self.start + np.arange(self.steps + 1) * self.step
        return names, np.column_stack([np.interp(t, self.inputs["time"], self.inputs[n]) for n in names])

    def input_row(self, k: int) -> dict:
        """Input name -> value at t_k = start + k h, interpolated linearly in the table (the rule)."""
        names, values = self._step_inputs
        return dict(zip(names, values[k].tolist()))

    def with_fmu(self, fmu: Path) -> "Run":
        return Run(self.case, fmu, self.inputs, self.outputs, self.start, self.stop, self.step, self.interval,
                   self.rel_tol)


def make_run(case: Case) -> Run:
    from fmpy.util import read_csv, read_ref_opt_file

    options = read_ref_opt_file(case.file("_ref.opt"))
    inputs = read_csv(case.file("_in.csv")) if case.file("_in.csv").is_file() else None
    outputs = list(read_csv(case.file("_ref.csv")).dtype.names[1:])
    return Run(case, case.fmu, inputs, outputs, options["StartTime"], options["StopTime"], options["StepSize"],
               options.get("OutputIntervalLength", options["StepSize"]), options["RelTol"])


def records(time, columns: dict) -> np.ndarray:
    """A result as fmpy returns one: time first, then the columns in order."""
    return np.rec.fromarrays([np.asarray(time, dtype=float)] + [np.asarray(v) for v in columns.values()],
                             names=["time"] + list(columns))


def on_grid(result: np.ndarray, run: Run) -> np.ndarray:
    """The rows of ``result`` nearest to the output grid (each within half a step of it)."""
    grid = run.start + np.arange(int(round((run.stop - run.start) / run.interval)) + 1) * run.interval
    index = np.clip(np.searchsorted(result["time"], grid), 1, len(result) - 1)
    index -= (grid - result["time"][index - 1]) < (result["time"][index] - grid)
    assert np.all(np.abs(result["time"][index] - grid) < run.step / 2), "the result misses output points"
    return result[index]


def run_fmpy(run: Run) -> np.ndarray:
    """fmpy's ``simulate_fmu``: Co-Simulation at the step (its communication step is its output
    interval), then the rows of the output grid; Model Exchange (CVode) output on the grid."""
    import fmpy

    me = run.case.kind == "me"
    result = fmpy.simulate_fmu(str(run.fmu), fmi_type="ModelExchange" if me else "CoSimulation",
                               start_time=run.start, stop_time=run.stop, step_size=run.step,
                               output_interval=run.interval if me else run.step, relative_tolerance=run.rel_tol,
                               input=run.inputs, output=run.outputs, validate=True)
    return on_grid(result, run)


def run_libcosim(run: Run) -> np.ndarray:
    """libcosim's fixed-step algorithm with the FMU alone: the inputs at t_0 as initial values
    and before each step through an override manipulator, the outputs from a time-series observer
    (through libcosimc: libcosimpy 0.0.6's own reader drops the sample of step 0)."""
    import ctypes

    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave
    from libcosimpy._internal import get_last_error_message, libcosimc

    n, step_ns = run.steps, int(round(run.step * 1e9))
    assert abs(step_ns * 1e-9 - run.step) < 1e-15, f"libcosim's steps are integer nanoseconds, not {run.step} s"
    ex = CosimExecution.from_step_size(step_ns)
    slave = CosimLocalSlave(fmu_path=str(run.fmu), instance_name="fmu")
    index = ex.add_local_slave(slave)
    assert index >= 0, f"add_local_slave: {get_last_error_message()}"
    vr = {d.name.decode(): d.reference for d in ex.slave_variables(index)}
    for name, value in run.input_row(0).items():
        assert ex.real_initial_value(index, vr[name], value), get_last_error_message()
    observer = CosimObserver.create_time_series(buffer_size=n + 1)
    assert ex.add_observer(observer)
    for name in run.outputs:
        assert observer.start_time_series(index, vr[name], CosimVariableType.REAL)
    manipulator = CosimManipulator.create_override()
    assert ex.add_manipulator(manipulator)
    for k in range(n):
        inputs = run.input_row(k)
        if inputs:
            assert manipulator.slave_real_values(index, [vr[x] for x in inputs], list(inputs.values())), \
                get_last_error_message()
        assert ex.step(1), f"step {k}: {get_last_error_message()}"
    get_samples = libcosimc().cosim_observer_slave_get_real_samples
    get_samples.restype = ctypes.c_int64
    get_samples.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_uint32, ctypes.c_int64,
                            ctypes.c_size_t, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    obs = ctypes.cast(observer.ptr(), ctypes.c_void_p)
    columns, t_ns = {}, np.zeros(n + 1, dtype=np.int64)
    for name in run.outputs:
        values, step_no = np.zeros(n + 1), np.zeros(n + 1, dtype=np.int64)
        got = get_samples(obs, index, vr[name], 0, n + 1, values.ctypes.data, step_no.ctypes.data, t_ns.ctypes.data)
        assert got == n + 1, f"{got} samples of {name}, not {n + 1}: {get_last_error_message()}"
        columns[name] = values
    del ex, manipulator, observer
    return on_grid(records(t_ns / 1e9, columns), run)


def run_ecos(run: Run) -> np.ndarray:
    """Ecos with the FMU alone: the inputs at t_0 as a parameter set applied at initialization,
    then set before each step; the outputs read after initialization and each step, at the
    communication point k h (Ecos's own clock within 1e-6 h of it, the tolerance our FMUs allow)."""
    from ecospy import EcosSimulation, EcosSimulationStructure

    def read(sim):
        return [sim.get_real(f"fmu::{n}") for n in run.outputs]

    with EcosSimulationStructure() as structure:
        structure.add_model("fmu", str(run.fmu))
        initial = {f"fmu::{n}": v for n, v in run.input_row(0).items()}
        if initial:
            structure.add_parameter_set("inputs", initial)
        with EcosSimulation(structure=structure, step_size=run.step) as sim:
            sim.init(parameter_set="inputs" if initial else None)
            time, rows = [sim.get_time()], [read(sim)]
            for k in range(run.steps):
                for name, value in run.input_row(k).items():
                    sim.set_real(f"fmu::{name}", value)
                t = sim.step()
                # Ecos's clock adds h per step and so ends 1e-13 s short of StopTime, which fmpy's
                # rule counts as not reaching it: the rows carry the communication point k h
                assert abs(t - run.time(k + 1)) < 1e-6 * run.step, (t, run.time(k + 1))
                if (k + 1) % run.per_output == 0:
                    time.append(run.time(k + 1))
                    rows.append(read(sim))
            sim.terminate()
    rows = np.array(rows)
    return records(time, {n: rows[:, j] for j, n in enumerate(run.outputs)})


def run_fmucheck(run: Run) -> np.ndarray:
    """The FMU Compliance Checker's own simulation (``-k cs|me``, fixed step; Model Exchange with
    its forward Euler at a tenth of the step), the inputs from the ``_in.csv``, output on the grid."""
    import subprocess

    from fmpy.util import read_csv

    me = run.case.kind == "me"
    with tempfile.TemporaryDirectory() as d:
        out, log = Path(d) / "out.csv", Path(d) / "log.txt"
        rows = int(round((run.stop - run.start) / run.interval))
        command = [str(shared_tools.FMUCHECK), "-k", run.case.kind, "-h", repr(run.step / 10 if me else run.step),
                   "-s", repr(run.stop), "-n", str(rows), "-l", "3", "-o", str(out), "-e", str(log)]
        if run.inputs is not None:
            command += ["-i", str(run.case.file("_in.csv"))]
        done = subprocess.run(command + [str(run.fmu)], capture_output=True, text=True, cwd=d)
        assert done.returncode == 0, f"{' '.join(command)}: exit {done.returncode}\n{log.read_text()[-2000:]}"
        result = read_csv(out)
    return records(result["time"], {n: result[n] for n in run.outputs})


def run_container(run: Run) -> np.ndarray:
    """fmu-manipulation-toolbox's container of the FMU alone (an FMI 2.0 Co-Simulation FMU whose
    ``container.so`` imports ours), its inputs and outputs exposed under the FMU's names, run in fmpy."""
    from fmu_manipulation_toolbox.assembly import AssemblyNode

    with tempfile.TemporaryDirectory() as d:
        shutil.copyfile(run.fmu, Path(d) / run.fmu.name)
        node = AssemblyNode("Container.fmu", step_size=run.step, auto_input=True, auto_output=True)
        node.add_fmu(run.fmu.name)
        node.make_fmu(Path(d))
        return run_fmpy(run.with_fmu(Path(d) / "Container.fmu"))


def run_omsimulator(run: Run) -> np.ndarray:
    """OMSimulator's C API (as OMEdit uses it): a weakly coupled system holding the FMU, its
    master stepping the fixed step, the inputs set before each step, the outputs read after."""
    oms = shared_tools.load_omsimulator()
    capi, ok = oms.Capi, oms.capi.Status.ok
    prefix = "cc.root.fmu."

    def call(name, *args):
        status = getattr(capi, name)(*args)
        status = status[-1] if isinstance(status, tuple) else status
        assert status == ok, f"Capi.{name}{args}: {status}"

    def read():
        values = [capi.getReal(prefix + n) for n in run.outputs]
        assert all(s == ok for _, s in values), values
        return [v for v, _ in values]

    with tempfile.TemporaryDirectory() as d:
        os.chdir(d)
        capi.setTempDirectory(d)
        for name, *args in [("newModel", "cc"), ("addSystem", "cc.root", 1), ("addSubModel", "cc.root.fmu", str(run.fmu)),
                            ("setStartTime", "cc", run.start), ("setStopTime", "cc", run.stop),
                            ("setFixedStepSize", "cc.root", run.step), ("setResultFile", "cc", ""),
                            ("instantiate", "cc")]:
            call(name, *args)
        for name, value in run.input_row(0).items():
            call("setReal", prefix + name, value)
        call("initialize", "cc")
        time, rows = [run.start], [read()]
        for k in range(run.steps):
            for name, value in run.input_row(k).items():
                call("setReal", prefix + name, value)
            call("stepUntil", "cc", run.time(k + 1))
            if (k + 1) % run.per_output == 0:
                time.append(run.time(k + 1))
                rows.append(read())
        call("terminate", "cc")
        call("delete", "cc")
    rows = np.array(rows)
    return records(time, {n: rows[:, j] for j, n in enumerate(run.outputs)})


# --- versions, in the parent (cheap) or from the run ---------------------------------------------
def fmpy_version() -> str:
    import fmpy
    return fmpy.__version__


def libcosim_version() -> str:
    import ctypes

    from libcosimpy._internal import libcosimc

    class Version(ctypes.Structure):
        _fields_ = [("major", ctypes.c_int), ("minor", ctypes.c_int), ("patch", ctypes.c_int)]

    lib = libcosimc()
    lib.cosim_libcosim_version.restype = Version
    v = lib.cosim_libcosim_version()
    return f"{v.major}.{v.minor}.{v.patch}"


def ecos_version() -> str:
    from ecospy import EcosLib
    return str(EcosLib.version()).lstrip("v")


def recorded_version(folder: str, pattern: str) -> str:
    """The version the README beside the prebuilt tools records for the tool in ``folder``."""
    found = re.search(pattern, shared_tools.documented_version(folder) or "")
    return found.group(1) if found else "unknown"


def fmucheck_version() -> str:
    """The checker's banner version, or (a source build says "Test") the commit it was built from."""
    import subprocess

    banner = subprocess.run([str(shared_tools.FMUCHECK)], capture_output=True, text=True).stdout.splitlines()[0]
    found = re.match(r"FMI compliance checker (\S+)", banner)
    if found and found.group(1) != "Test":
        return found.group(1)
    return recorded_version("fmuchecker", r"commit ([0-9a-f]{7,})")


def container_version() -> str:
    from importlib.metadata import version
    return version("fmu-manipulation-toolbox")


def omsimulator_version() -> str:
    """OMSimulator's version from its library (loaded in a child: it may end the process), or
    (a build without one says "unknown") the version the tools' README records."""
    said, _ = in_child(lambda: shared_tools.load_omsimulator().Capi.getVersion(), timeout=60.0)
    found = re.search(r"v?(\d+\.\d+\.\d+\S*)", said)
    return found.group(1) if found else recorded_version("omsimulator", r"(\d+\.\d+\.\d+\S*) \(")


@dataclass(frozen=True)
class Importer:
    """An importing tool: its folder name, which cases it runs, how, its version, and how a
    reader reproduces a run."""

    name: str
    runs: callable
    accepts: callable
    version: callable
    present: callable
    procedure: str


def _always() -> bool:
    return True


IMPORTERS = {
    "FMPy": Importer("FMPy", run_fmpy, lambda c: True, fmpy_version, _always,
                     "`fmpy.simulate_fmu(fmu, fmi_type, stop_time, step_size, output_interval=step_size, "
                     "relative_tolerance=RelTol, input=read_csv(_in.csv), output=<the reference's columns>)`"),
    "libcosim": Importer("libcosim", run_libcosim, lambda c: c.fmi_version == "2.0" and c.kind == "cs",
                         libcosim_version, _always,
                         "libcosimpy: `CosimExecution.from_step_size`, one local slave, the inputs at t_0 by "
                         "`real_initial_value` and before each step by an override manipulator, a time-series observer"),
    "Ecos": Importer("Ecos", run_ecos, lambda c: c.fmi_version == "2.0" and c.kind == "cs", ecos_version, _always,
                     "ecospy: an `EcosSimulationStructure` of the FMU alone, the inputs at t_0 as a parameter set, "
                     "`set_real` before each `step()`, `get_real` after; the time column is the communication point "
                     "k·h (Ecos's clock, t += h, is within 1e-6·h of it but ends about 1e-13 s short of StopTime, "
                     "which fmpy's rule would count as not reaching it)"),
    "FMUChecker": Importer("FMUChecker", run_fmucheck, lambda c: c.fmi_version == "2.0", fmucheck_version,
                           lambda: shared_tools.FMUCHECK.is_file(),
                           "`fmuCheck.linux64 -k cs|me -h StepSize (Model Exchange: StepSize/10) -s StopTime -n steps "
                           "-i _in.csv -o out.csv`"),
    "OMSimulator": Importer("OMSimulator", run_omsimulator, lambda c: c.fmi_version == "2.0" and c.kind == "cs",
                            omsimulator_version, lambda: shared_tools.omsimulator_present(),
                            "OMSimulator's C API: `newModel`, `addSystem` (weakly coupled), `addSubModel`, "
                            "`setFixedStepSize`, `instantiate`, `setReal` of the inputs, `initialize`, then "
                            "`setReal` and `stepUntil` per step, `getReal` of the outputs"),
    "FMUContainer": Importer("FMUContainer", run_container, lambda c: c.fmi_version == "2.0" and c.kind == "cs",
                             container_version, _always,
                             "fmu-manipulation-toolbox's `AssemblyNode` of the FMU alone (inputs and outputs "
                             "exposed), `make_fmu`, the container simulated by `fmpy.simulate_fmu` as FMPy's run"),
}


@dataclass(frozen=True)
class Outcome:
    importer: str
    version: str
    case: Case
    outcome: str  # one of OUTCOMES
    reason: str | None
    deviation: float | None  # max |out - ref|, None when rejected
    folder: Path


def result_readme(importer: Importer, version: str, case: Case, outcome: str, reason: str | None,
                  deviation: float | None) -> str:
    lines = [f"# {case.model}: FMI {case.fmi_version} {case.kind} in {importer.name} {version}", "",
             f"- Importer: {importer.name} {version}, on {PLATFORMS[case.fmi_version][0]} (x86-64 Debian).",
             f"- Run: {importer.procedure}; experiment of `{case.model}_ref.opt`, inputs of `{case.model}_in.csv` "
             "where the FMU has inputs.",
             "- Written by `tools/cross-check` (`python -m armfmu.cross_check`).",
             f"- Outcome: **{outcome}**" + ("" if outcome != "passed" else
                                             ": fmpy's `fmpy.cross_check.validate_result` finds no problem against "
                                             f"`{case.model}_ref.csv`") + "."]
    if deviation is not None:
        lines.append(f"- Largest |{case.model}_out.csv − {case.model}_ref.csv| of any reference variable: {deviation:.2g}.")
    if reason:
        lines += ["", "```", reason.strip()[-3000:], "```"]
    return "\n".join(lines) + "\n"


def run_case(root: Path, importer: Importer, version: str, case: Case) -> Outcome:
    """``importer`` on ``case``: its result folder with the outcome, ``_out.csv`` and ReadMe.md."""
    from fmpy.util import write_csv

    folder = case.result_folder(root, importer.name, version)
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    try:
        result, _ = in_child(importer.runs, make_run(case), timeout=CHILD_TIMEOUT)
    except ChildFailed as exc:
        outcome, reason, deviation = "rejected", str(exc), None
    else:
        write_csv(folder / f"{case.model}_out.csv", result)
        outcome, reason, deviation = judge(folder / f"{case.model}_out.csv", case)
    (folder / outcome).touch()
    (folder / "ReadMe.md").write_text(result_readme(importer, version, case, outcome, reason, deviation))
    return Outcome(importer.name, version, case, outcome, reason, deviation, folder)


def build(root: Path, importers=tuple(IMPORTERS), cases=CASES) -> list[Outcome]:
    """The tree under ``root``: the FMU folders, then every present importer on every case it
    takes. Returns the outcomes (also the ones that are not ``passed``)."""
    write_fmus(root, cases)
    outcomes = []
    for name in importers:
        importer = IMPORTERS[name]
        if not importer.present():
            print(f"{name}: skipped: tool not present")
            continue
        version = importer.version()
        for case in cases:
            if importer.accepts(case):
                outcomes.append(run_case(root, importer, version, case))
                o = outcomes[-1]
                print(f"{o.outcome:8s} {name} {version}: FMI {case.fmi_version} {case.kind} {case.model}")
    return outcomes


# --- the table of docs/cross-check.md -----------------------------------------------------------
def outcome_table(outcomes: list[Outcome], cases=CASES) -> str:
    """Importers x cases: each run's outcome and its largest |out - ref|, ``–`` where the importer
    does not take the case."""
    columns = [c for c in cases if any(o.case == c for o in outcomes)]
    head = ["importer"] + [f"{c.fmi_version} {c.kind} {c.model}" for c in columns]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]

    def cell(o: Outcome | None) -> str:
        if o is None:
            return "–"
        return o.outcome if o.deviation is None else f"{o.outcome} ({o.deviation:.1e})"

    for key in dict.fromkeys((o.importer, o.version) for o in outcomes):
        by_case = {o.case: o for o in outcomes if (o.importer, o.version) == key}
        lines.append(f"| {key[0]} {key[1]} | " + " | ".join(cell(by_case.get(c)) for c in columns) + " |")
    counts = {k: sum(o.outcome == k for o in outcomes) for k in OUTCOMES}
    lines += ["", f"{len(outcomes)} results: " + ", ".join(f"{v} {k}" for k, v in counts.items())
              + "; in brackets the largest |out − ref| of any reference variable."]
    return "\n".join(lines)


def write_doc_table(doc: Path, table: str) -> None:
    """Rewrites the ``cross-check`` generated block of ``doc`` (the markers of armfmu.results_doc)."""
    from armfmu.results_doc import BLOCK

    text = doc.read_text(encoding="utf-8")
    found = [m for m in BLOCK.finditer(text) if m.group("name") == "cross-check"]
    if len(found) != 1:
        raise ValueError(f"{doc}: {len(found)} generated:cross-check blocks, not 1")
    m = found[0]
    doc.write_text(text[:m.start()] + m.group(1) + table + "\n" + m.group(5) + text[m.end():], encoding="utf-8")


def tree_size(root: Path) -> tuple[int, int]:
    """(files, bytes) under ``root``."""
    files = [p for p in root.rglob("*") if p.is_file()]
    return len(files), sum(p.stat().st_size for p in files)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="tools/cross-check", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="the tree's folder (emptied first)")
    parser.add_argument("--importers", nargs="+", choices=list(IMPORTERS), default=list(IMPORTERS))
    parser.add_argument("--doc", type=Path, default=DOC, help="the page whose cross-check table is rewritten")
    parser.add_argument("--no-doc", action="store_true", help="leave the page alone")
    args = parser.parse_args(argv)
    if args.out.exists():
        shutil.rmtree(args.out)
    outcomes = build(args.out, args.importers)
    table = outcome_table(outcomes) + "\n\n" + validation_summary(args.out)
    print(table)
    if not args.no_doc:
        write_doc_table(args.doc, table)
    return 0 if all(o.outcome == "passed" for o in outcomes) else 1


def validation_summary(root: Path) -> str:
    """What fmpy's validator says of the tree, and the tree's size."""
    from fmpy.cross_check.validate_vendor_repo import validate_repo

    fmus, results, problems = validate_repo(str(root))
    files, size = tree_size(root)
    text = (f"`python -m fmpy.cross_check.validate_vendor_repo target/cross-check`: {len(problems)} problems, "
            f"validated {fmus} FMUs and {results} results (it checks FMI 1.0/2.0 folders only and counts the "
            f"FMI 3.0 ones). The tree: {files} files, {size / 1e6:.1f} MB.")
    return "\n".join([text] + [f"- {p}" for p in problems])


if __name__ == "__main__":
    raise SystemExit(main())
