"""The native runner's results, read by column name: ``cosim ... --out DIR`` writes
``DIR/result.json`` (a manifest that describes itself: format, status, columns, failure,
metrics, timing) beside ``DIR/signals.npy`` (little-endian f64, rows x columns); the cosim
binary's module documentation (tools/host/src/bin/cosim.rs) defines the format.

``load(dir) -> CosimResult``: ``.status`` ("ok" | "failed"), ``.failure`` (dict or None),
``.metrics`` (dict or None), ``.columns``, ``r["arm.q[1]"]`` (a column), ``r.error()`` (the
failure as an ``armfmu.fmi.CosimError``, with the text the fmpy master writes) and
``r.to_result(controller)`` (an ``armfmu.master.Result`` of an arm's closed loop).
``write_parameter_set`` writes the ``.ssv`` a program gives ``cosim --parameter-set``
(names ``component.variable``, typed as the FMUs declare them); ``run`` runs ``cosim`` into
a folder and loads it.
"""

from __future__ import annotations

import functools
import json
import subprocess
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from .fmi import STATUS_NAMES, CosimError

FORMAT = "robot-arm-cosim-result"
VERSION = 1


class CosimResult:
    """One run of the native runner: its manifest and, if written, its signals."""

    def __init__(self, manifest: dict, data: np.ndarray | None):
        if manifest.get("format") != FORMAT or manifest.get("version") != VERSION:
            raise ValueError(f"not a {FORMAT} version {VERSION} manifest: "
                             f"{manifest.get('format')!r} {manifest.get('version')!r}")
        self.manifest = manifest
        self.data = data
        self._at = {c: i for i, c in enumerate(manifest["columns"])}

    status = property(lambda self: self.manifest["status"])
    failure = property(lambda self: self.manifest["failure"])
    metrics = property(lambda self: self.manifest["metrics"])
    columns = property(lambda self: list(self.manifest["columns"]))
    wall_time = property(lambda self: self.manifest["timing"]["wall_s"])
    loop_time = property(lambda self: self.manifest["timing"]["loop_s"])

    def __contains__(self, name):
        return name in self._at

    def __getitem__(self, name) -> np.ndarray:
        if self.data is None:
            raise KeyError(f"{name!r}: the run wrote no signals (--no-signals)")
        return self.data[:, self._at[name]]

    def pair(self, name) -> np.ndarray:
        """``name[1]``, ``name[2]`` as an (rows, 2) array (``pair("arm.q")``)."""
        return np.ascontiguousarray(np.stack([self[f"{name}[1]"], self[f"{name}[2]"]], axis=1))

    def messages(self) -> list[str]:
        """The failure's log lines as the fmpy layer writes them (``armfmu.fmi.Slave``)."""
        out = []
        for m in (self.failure or {}).get("messages", []):
            cat = f" ({m['category']})" if m["category"] else ""
            out.append(f"[{m['status']}] {m['model']}{cat}: {m['message']}")
        return out

    def error(self) -> CosimError:
        """The failure as the fmpy master raises it."""
        f = self.failure
        status = STATUS_NAMES.index(f["status"]) if f["status"] in STATUS_NAMES else int(f["status"])
        return CosimError(f["model"], f["function"], status, f["time"], self.messages())

    def to_result(self, controller: str):
        """The ``armfmu.master.Result`` of an arm's closed loop (columns ``arm.*``,
        ``trajectory.*``, ``controller.*``); ``tau`` is the torque the arm held over each step."""
        from . import scenarios
        from .master import Result

        m, n = self.manifest, len(self.data) - 1
        hat = "controller.q_hat[1]" in self
        return Result(controller=controller, label=scenarios.label(controller), scheme=m["scheme"], step=m["step"],
                      stop=m["stop"], t=np.ascontiguousarray(self["t"]), q=self.pair("arm.q"), qd=self.pair("arm.qd"),
                      q_ref=self.pair("trajectory.q_ref"), qd_ref=self.pair("trajectory.qd_ref"),
                      qdd_ref=self.pair("trajectory.qdd_ref"), tau=self.pair("arm.tau")[:n],
                      q_hat=self.pair("controller.q_hat") if hat else None,
                      qd_hat=self.pair("controller.qd_hat") if hat else None,
                      wall_time=self.wall_time, loop_time=self.loop_time, tau_out=self.pair("controller.tau"))


def load(directory) -> CosimResult:
    """The result in ``directory`` (the signals read into memory)."""
    d = Path(directory)
    manifest = json.loads((d / "result.json").read_text())
    data = None
    if manifest["data"] is not None:
        data = np.load(d / manifest["data"])
        if data.shape != (manifest["rows"], len(manifest["columns"])):
            raise ValueError(f"{d}: signals of shape {data.shape}, the manifest says "
                             f"({manifest['rows']}, {len(manifest['columns'])})")
    return CosimResult(manifest, data)


def expand(params: dict) -> dict:
    """``{"Kp": [1, 2]}`` -> ``{"Kp[1]": 1, "Kp[2]": 2}`` (order kept)."""
    out = {}
    for k, v in params.items():
        if isinstance(v, (list, tuple)):
            out.update({f"{k}[{i}]": x for i, x in enumerate(v, start=1)})
        else:
            out[k] = v
    return out


@functools.lru_cache(maxsize=None)
def variable_types(fmu) -> dict:
    """name -> "Real" | "Integer" | "Boolean" of the FMU's variables."""
    from fmpy import read_model_description

    return {v.name: v.type for v in read_model_description(str(fmu)).modelVariables}


def _typed(kind, value) -> str:
    if kind == "Boolean":
        return f'<ssv:Boolean value="{"true" if value else "false"}"/>'
    if kind == "Integer":
        return f'<ssv:Integer value="{int(value)}"/>'
    return f'<ssv:Real value="{float(value)!r}"/>'


def write_parameter_set(path, name, values: dict, types: dict) -> Path:
    """An SSP 1.0 parameter set of ``values`` (``{"arm.p[1]": 0.03, ...}``, in order), each
    typed by ``types[component][variable]``."""
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             '<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
             f'version="1.0" name={quoteattr(name)}>', "  <ssv:Parameters>"]
    for key, value in values.items():
        component, variable = key.split(".", 1)
        kind = types[component].get(variable)
        if kind is None:
            raise KeyError(f"{component} has no variable {variable!r}")
        lines.append(f"    <ssv:Parameter name={quoteattr(key)}>{_typed(kind, value)}</ssv:Parameter>")
    lines += ["  </ssv:Parameters>", "</ssv:ParameterSet>", ""]
    Path(path).write_text("\n".join(lines))
    return Path(path)


def run(cosim, args, out_dir) -> CosimResult:
    """``cosim ARGS --out OUT_DIR --quiet`` and its result (a failed FMI call is a result);
    RuntimeError if the runner wrote none (a bad option or SSP: exit status 1)."""
    proc = subprocess.run([str(cosim), *map(str, args), "--out", str(out_dir), "--quiet"], capture_output=True)
    manifest = Path(out_dir) / "result.json"
    if proc.returncode not in (0, 2) or not manifest.is_file():
        raise RuntimeError(f"cosim exited with {proc.returncode}: {proc.stderr.decode(errors='replace')[-2000:]}")
    return load(out_dir)
