"""The closed loops as one FMU each: ``target/container/{OftcArm,FidcArm}.fmu`` from the SSP packages.

Run through ``tools/container`` (``python -m armfmu.container [--ssp-dir DIR] [--out DIR]``).
fmu-manipulation-toolbox (PyPI, its Python API, as its ``fmucontainer`` CLI does) reads each
``.ssp``'s components and connections and writes an FMI 2.0 Co-Simulation FMU embedding the three
FMUs (``resources/NN/``) with its own scheduler (Jacobi-like: every embedded FMU steps on the values
of the previous step). Added here, because the toolbox takes neither from an SSP:

- outputs ``OUTPUTS`` (the arm's angles, the references, tau), named ``component.variable`` as in the
  ``.ssd`` (its links alone become locals named after the FMU);
- the parameter sets the ``.ssd`` binds to a component, as start values of that FMU.

The step is the FMUs' default step (the toolbox's default; the SSD's annotation holds the same).
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import zipfile
from pathlib import Path

from fmpy.ssp.ssd import read_ssd
from fmu_manipulation_toolbox.assembly import Assembly

from armfmu import paths, scenarios

SYSTEMS = ("OftcArm", "FidcArm")
OUTPUTS = [("arm", "q[1]"), ("arm", "q[2]"),
           ("trajectory", "q_ref[1]"), ("trajectory", "q_ref[2]"),
           ("trajectory", "qd_ref[1]"), ("trajectory", "qd_ref[2]"),
           ("trajectory", "qdd_ref[1]"), ("trajectory", "qdd_ref[2]"),
           ("controller", "tau[1]"), ("controller", "tau[2]")]
DEFAULT_OUT = paths.REPO_ROOT / "target" / "container"


def output_name(component: str, variable: str) -> str:
    """The container's name of an exposed output: ``arm.q[1]``."""
    return f"{component}.{variable}"


def start_text(value) -> str:
    """A parameter value as the toolbox's start value (shortest text that reads back as the double)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value)


def bound_start_values(ssp: Path, element) -> dict:
    """Name -> start text of every parameter the ``.ssd`` binds to ``element``, in binding order."""
    values = {}
    with zipfile.ZipFile(ssp) as z:
        for binding in element.parameterBindings:
            with z.open(binding.source) as f:
                pset = scenarios.read_ssv(Path(f"{ssp}!{binding.source}"), Path(element.source).stem, source=f)
            values.update({name: start_text(v) for name, v in pset.parameters.items()})
    return values


def _embedded_names(node, system) -> dict:
    """Component name -> the toolbox's name of its embedded FMU (``OftcArm.dir/TwoLinkArm.fmu``)."""
    names = {}
    for element in system.elements:
        file = Path(element.source).name
        matches = [n for n in node.fmu_names_list if Path(n).name == file]
        assert len(matches) == 1, (element.name, file, node.fmu_names_list)
        names[element.name] = matches[0]
    return names


def build(ssp: Path, out_dir: Path) -> Path:
    """``out_dir/<ssp stem>.fmu``: the container of the package ``ssp``."""
    system = read_ssd(str(ssp)).system
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as work:
        # the toolbox unpacks the FMUs beside the package and writes the container there
        shutil.copy(ssp, work)
        assembly = Assembly(ssp.name, fmu_directory=Path(work))
        node = assembly.root
        fmus = _embedded_names(node, system)
        for component, variable in OUTPUTS:
            node.add_output(fmus[component], variable, output_name(component, variable))
        for element in system.elements:
            for name, text in bound_start_values(ssp, element).items():
                node.add_start_value(fmus[element.name], name, text)
        assembly.make_fmu()
        built = Path(work) / ssp.with_suffix(".fmu").name
        target = out_dir / built.name
        shutil.move(built, target)
    return target


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="tools/container", description=__doc__.splitlines()[0])
    parser.add_argument("--ssp-dir", type=Path, default=paths.ssp_dir(), help="folder of the .ssp packages")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="folder for the container FMUs")
    args = parser.parse_args(argv)
    for name in SYSTEMS:
        print(f"wrote {build(args.ssp_dir / f'{name}.ssp', args.out)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
