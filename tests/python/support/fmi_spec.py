"""The FMI 2.0 Co-Simulation rules the conformance tests and the fuzzer hold the FMUs to.

The state table is the spec's (FMI 2.0.5, 4.2.4), restricted to the states a synchronous FMU can
be in: where each function that takes a component may be called. Which variables may be set where
is finer: see check_settable in src/fmi/instance.rs (the documented leniency lets inputs be set in
Instantiated). fmi2CancelStep is only allowed in stepInProgress, which never occurs.
"""

from __future__ import annotations

from armfmu.fmi import DISCARD, ERROR, OK, WARNING

INST, INIT, SC, TERM, ERR, SE = "instantiated", "initializationMode", "stepComplete", "terminated", "error", "startEnd"
_LIVE = {INST, INIT, SC, TERM, ERR}

SPEC_ALLOWED = {
    "fmi2SetDebugLogging": _LIVE, "fmi2FreeInstance": _LIVE, "fmi2Reset": _LIVE,
    "fmi2SetupExperiment": {INST}, "fmi2EnterInitializationMode": {INST},
    "fmi2ExitInitializationMode": {INIT}, "fmi2Terminate": {SC},
    **{f"fmi2Get{t}": {INIT, SC, TERM, ERR} for t in ("Real", "Integer", "Boolean", "String")},
    **{f"fmi2Set{t}": {INST, INIT, SC} for t in ("Real", "Integer", "Boolean", "String")},
    **{f: _LIVE for f in ("fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize",
                          "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate")},
    "fmi2GetDirectionalDerivative": {INIT, SC, TERM, ERR}, "fmi2SetRealInputDerivatives": {INST, INIT, SC},
    "fmi2GetRealOutputDerivatives": {SC, TERM, ERR}, "fmi2DoStep": {SC}, "fmi2CancelStep": set(),
    **{f"fmi2Get{t}Status": {SC, TERM} for t in ("", "Real", "Integer", "Boolean", "String")},
}
# Declared false in modelDescription.xml: fmi2Error (with a reason) wherever they are called.
UNSUPPORTED = {"fmi2GetDirectionalDerivative", "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives",
               "fmi2CancelStep"}

# Functions that take no component, or whose first argument is not a component.
CLASS_FUNCTIONS = {"fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2Instantiate"}

# What a synchronous FMU may return (fmi2Fatal ends everything; fmi2Pending needs asynchronous steps).
VALID_STATUSES = {OK, WARNING, DISCARD, ERROR}
# The log categories every FMU declares in its modelDescription.xml.
LOG_CATEGORIES = {b"logEvents", b"logStatusWarning", b"logStatusError", b"logAll"}
