"""Controller presets, plant scenarios and reference trajectories, read from the SSP 1.0 parameter sets in the repository.

``fmu/<crate>/presets/*.ssv`` (``ssv:ParameterSet``): the set's ``name`` is the run key
(``oftc``, ``oftc_beyond``, ``fidc``; plant: ``nominal``, ``disturbance x5``, ...; reference
(TrajectoryGenerator): ``sine``, ``point-to-point with hold``), the text of
its ``description`` before the first ':' is the label used in tables and figures, and the
model is given by the folder (``fmu/oftc_controller`` -> ``OftcController``). Parameters keep
the order of the file (the plant checks p1 p2 > p3^2 + p4^2 at every set, so the inertia
scenarios set p3, p4 first). The same files are read by the native runner
(``target/release/cosim``).

Also here: the reference kinds beyond the presets (``REFERENCE_KINDS``: ``sine_parameters``,
``quintic_parameters``), the paper's reference itself (``sine_reference``, ``paper_reference``), for the places
where Python needs it without the TrajectoryGenerator FMU, and the start values the FMUs declare
(``declared_start_values``, from the generated ``modelDescription/<model>.xml``).
"""

from __future__ import annotations

import functools
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import libm
from .paths import FMU_SOURCES, PLANT, REPO_ROOT

NS = {"ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
# folder under fmu/ -> model identifier
MODEL_DIRS = {"two_link_arm": "TwoLinkArm", "oftc_controller": "OftcController", "fidc_controller": "FidcController",
              "trajectory_generator": "TrajectoryGenerator"}
CONTROLLERS = ("OftcController", "FidcController")
REFERENCE = "TrajectoryGenerator"
_TYPES = {"Real": float, "Integer": int, "Boolean": lambda s: s.strip() in ("true", "1")}


@dataclass(frozen=True)
class ParameterSet:
    """One .ssv file: ``parameters`` is name -> value (float, int or bool) in file order,
    ``types`` name -> "Real" | "Integer" | "Boolean"."""

    name: str
    model: str
    description: str
    path: Path
    parameters: dict = field(hash=False)
    types: dict = field(hash=False)

    @property
    def label(self) -> str:
        return self.description.split(":", 1)[0].strip()


def read_ssv(path: Path, model: str, source=None) -> ParameterSet:
    """The set in the file ``path`` (or in the open file ``source``, named ``path`` in messages)."""
    root = ET.parse(path if source is None else source).getroot()
    if root.tag != f"{{{NS['ssv']}}}ParameterSet":
        raise ValueError(f"{path}: not an ssv:ParameterSet")
    params, types = {}, {}
    for p in root.findall("ssv:Parameters/ssv:Parameter", NS):
        name = p.get("name")
        (value,) = list(p)
        kind = value.tag.split("}", 1)[1]
        if kind not in _TYPES:
            raise ValueError(f"{path}: parameter {name!r} of type {kind} (Real, Integer, Boolean supported)")
        if name in params:
            raise ValueError(f"{path}: parameter {name!r} twice")
        params[name] = _TYPES[kind](value.get("value"))
        types[name] = kind
    return ParameterSet(root.get("name"), model, root.get("description", ""), Path(path), params, types)


@functools.lru_cache(maxsize=None)
def _all() -> tuple:
    out = []
    for folder, model in MODEL_DIRS.items():
        for path in sorted((FMU_SOURCES / folder / "presets").glob("*.ssv")):
            # paper.ssv first, then the others by file name
            out.append((path.stem != "paper", model, path))
    sets = [read_ssv(path, model) for _, model, path in
            sorted(out, key=lambda x: (list(MODEL_DIRS.values()).index(x[1]), x[0], x[2].name))]
    names = [(s.model if s.model in (PLANT, REFERENCE) else "controller", s.name) for s in sets]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise ValueError(f"parameter set names used twice: {sorted(dup)}")
    return tuple(sets)


def parameter_sets() -> list[ParameterSet]:
    """Every .ssv file of the repository (plant scenarios and controller presets)."""
    return list(_all())


def controllers() -> dict[str, ParameterSet]:
    """Controller presets by run key (OftcController's, then FidcController's)."""
    return {s.name: s for s in _all() if s.model in CONTROLLERS}


def controller_names() -> list[str]:
    return list(controllers())


def preset(name: str) -> ParameterSet:
    presets = controllers()
    if name not in presets:
        raise ValueError(f"controller must be one of {sorted(presets)}, not {name!r}")
    return presets[name]


def label(name: str) -> str:
    """Label of a controller preset (``oftc`` -> ``OFTC + HGO (paper)``)."""
    return preset(name).label


def plant_scenarios() -> dict[str, ParameterSet]:
    """TwoLinkArm parameter sets by name (``nominal``, ``disturbance x5``, ...)."""
    return {s.name: s for s in _all() if s.model == PLANT}


def plant_scenario(name: str) -> dict:
    """The plant parameters of scenario ``name`` (file order)."""
    scen = plant_scenarios()
    if name not in scen:
        raise ValueError(f"plant scenario must be one of {sorted(scen)}, not {name!r}")
    return dict(scen[name].parameters)


def references() -> dict[str, ParameterSet]:
    """TrajectoryGenerator parameter sets by name (``sine``, ``point-to-point with hold``)."""
    return {s.name: s for s in _all() if s.model == REFERENCE}


def reference(name: str) -> dict:
    """The TrajectoryGenerator parameters of reference ``name`` (file order)."""
    refs = references()
    if name not in refs:
        raise ValueError(f"reference must be one of {sorted(refs)}, not {name!r}")
    return dict(refs[name].parameters)


# Reference kinds beyond the presets (the out-of-sample study draws them): TrajectoryGenerator
# parameters of one sine per joint, two tones per joint, or the quintic move with a hold.
REFERENCE_KINDS = ("sine", "two-tone", "quintic with hold")


def sine_parameters(amplitude, frequency, phase, offset, second=None) -> dict:
    """TrajectoryGenerator parameters of q_ref[i] = offset[i] + amplitude[i] sin(2 pi frequency[i] t
    + phase[i]), per joint (pairs); ``second``: (amplitude2, frequency2, phase2), pairs, a second tone."""
    out = {"shape": 0}
    names = ("amplitude", "frequency", "phase", "offset")
    values = (amplitude, frequency, phase, offset)
    if second is not None:
        names, values = names + ("amplitude2", "frequency2", "phase2"), values + tuple(second)
    for name, pair in zip(names, values):
        out.update({f"{name}[{j}]": float(pair[j - 1]) for j in (1, 2)})
    return out


def quintic_parameters(q_start, q_goal, t_start, duration) -> dict:
    """TrajectoryGenerator parameters of the quintic move from q_start to q_goal (pairs) over
    [t_start, t_start + duration], held at q_goal after."""
    out = {"shape": 1}
    for name, pair in (("q_start", q_start), ("q_goal", q_goal)):
        out.update({f"{name}[{j}]": float(pair[j - 1]) for j in (1, 2)})
    out.update({"t_start": float(t_start), "duration": float(duration)})
    return out


TWO_PI = 2.0 * math.pi


def sine_reference(t, sin_cos=libm.sin_cos):
    """The TrajectoryGenerator's default reference (set ``sine``: the paper's q_d = sin 2 pi t, the
    same for both joints) at the times ``t``: (q_d, qd_d, qdd_d) of one joint, with the FMU's
    operations in the FMU's order. ``sin_cos`` is libm's by default (the FMU's bits, elementwise on
    arrays); a scalar pair such as math's suits an ODE right-hand side that needs speed, not bits."""
    s, c = sin_cos(TWO_PI * t)
    return s, TWO_PI * c, -TWO_PI**2 * s


def paper_reference(t):
    """``sine_reference`` for both joints on the times ``t``: (q_ref, qd_ref, qdd_ref), arrays of
    shape (len(t), 2) with the bits of the TrajectoryGenerator's outputs."""
    return tuple(np.stack([x, x], axis=-1) for x in sine_reference(np.asarray(t, dtype=float)))


_START_TYPES = {"Real": float, "Integer": int, "Boolean": lambda s: s == "true"}


@functools.lru_cache(maxsize=None)
def _declared(model: str) -> tuple:
    root = ET.parse(REPO_ROOT / "modelDescription" / f"{model}.xml").getroot()
    out = []
    for v in root.iter("ScalarVariable"):
        (kind,) = [c for c in v if c.tag in _START_TYPES]
        if kind.get("start") is not None:
            out.append((v.get("name"), _START_TYPES[kind.tag](kind.get("start"))))
    return tuple(out)


def declared_start_values(model: str) -> dict:
    """name -> start value of every variable ``model`` declares with one (its modelDescription.xml,
    generated from the model's declaration and committed under modelDescription/)."""
    return dict(_declared(model))
