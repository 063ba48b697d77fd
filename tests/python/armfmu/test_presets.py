"""The presets and plant scenarios (fmu/*/presets/*.ssv, read by armfmu.scenarios and the native
runner): valid SSP 1.0 parameter sets, and every parameter exists in its FMU with that type."""

from pathlib import Path

import fmpy
import pytest
from fmpy import read_model_description
from lxml import etree

from armfmu import scenarios
from armfmu.paths import MODELS

SCHEMA = Path(fmpy.__file__).parent / "ssp" / "schema" / "SystemStructureParameterValues.xsd"
SETS = scenarios.parameter_sets()


@pytest.fixture(scope="module")
def schema():
    return etree.XMLSchema(etree.parse(str(SCHEMA)))


def test_every_file_is_read():
    files = sorted(Path(scenarios.FMU_SOURCES).glob("*/presets/*.ssv"))
    assert sorted(s.path for s in SETS) == files and len(files) >= 12
    assert {"oftc", "oftc_friction", "fidc", "oftc_tuned", "oftc_eso", "oftc_beyond"} <= set(scenarios.controller_names())
    assert "nominal" in scenarios.plant_scenarios()
    assert set(scenarios.references()) == {"sine", "point-to-point with hold"}
    # every model's folder is read (a folder missing from scenarios.MODEL_DIRS is caught above)
    assert {s.model for s in SETS} == set(MODELS)


@pytest.mark.parametrize("pset", SETS, ids=lambda s: f"{s.path.parent.parent.name}/{s.path.name}")
def test_validates_against_the_ssp_schema(schema, pset):
    doc = etree.parse(str(pset.path))
    assert schema.validate(doc), "\n".join(str(e) for e in schema.error_log)


@pytest.mark.parametrize("pset", SETS, ids=lambda s: f"{s.path.parent.parent.name}/{s.path.name}")
def test_parameters_exist_in_the_fmu_with_their_type(fmu_dir, pset):
    md = read_model_description(str(fmu_dir / f"{pset.model}.fmu"))
    variables = {v.name: v for v in md.modelVariables}
    assert pset.parameters and pset.label
    for name, kind in pset.types.items():
        assert name in variables, f"{pset.path.name}: {pset.model} has no variable {name!r}"
        v = variables[name]
        assert v.type == kind, f"{pset.path.name}: {name} is {v.type} in {pset.model}, {kind} in the file"
        assert v.causality == "parameter", f"{pset.path.name}: {name} is a {v.causality}"
