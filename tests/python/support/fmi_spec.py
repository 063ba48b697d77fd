"""The FMI rules the conformance tests and the fuzzer hold the FMUs to: FMI 2.0 Co-Simulation, then
FMI 3.0 Co-Simulation, Model Exchange and Scheduled Execution (below).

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


# ==== FMI 3.0 ===================================================================================
# Written from the FMI 3.0.2 specification (github.com/modelica/fmi-standard at tag v3.0.2: its chapters
# on the common states, Model Exchange, Co-Simulation and Scheduled Execution): the "Allowed Function
# Calls" of every state, for the three interface types.
#
# Spec points the table encodes:
# - FMU State Settable (every live state): fmi3SetDebugLogging, fmi3Reset, fmi3FreeInstance and the six
#   FMU-state functions; Initialized (Event, Continuous-Time, Step, Clock Activation Mode):
#   fmi3Terminate, fmi3GetNominalsOfContinuousStates.
# - fmi3Get{Type} in Instantiated: the state's table of equations lists it ("get variable start values");
#   later revisions of the text list it among the allowed calls too.
# - fmi3EnterConfigurationMode "must not be called if the FMU contains no structural parameter" (ours
#   have none), so Configuration and Reconfiguration Mode are never entered.
# - fmi3GetNumberOf{ContinuousStates,EventIndicators}, fmi3GetContinuousStates, ...Derivatives,
#   fmi3GetNominalsOfContinuousStates, fmi3GetEventIndicators: "can only be called in Model Exchange".
# - Clocks: fmi3SetClock/fmi3GetClock only in Event Mode and "must not be called in Scheduled Execution";
#   a constant periodic clock's interval and shift are read (fmi3GetInterval*, fmi3GetShift*) in
#   Initialization Mode, never set; the Fraction variants only with supportsFraction (ours: absent).
# - fmi3ExitInitializationMode: to Step Mode (CS, eventModeUsed = false), Event Mode (ME), Clock
#   Activation Mode (SE).
# - After fmi3Error "the simulation must not be continued"; "it is possible to restore a previously
#   retrieved FMU state by calling fmi3SetFMUState or to reset the instance by calling fmi3Reset"
#   (2.2.4, fmi3Error), and later revisions name the state entered Terminated. Our FMUs enter a state
#   Error (ERR3) whose allowed calls are Terminated's plus the FMU State Settable ones, and an FMU state
#   taken there is the last good one (it resumes where the rejected call found the instance).

CS3, ME3, SE3 = "CoSimulation", "ModelExchange", "ScheduledExecution"
INTERFACES3 = (CS3, ME3, SE3)

START3, INST3, INIT3 = "start", "Instantiated", "InitializationMode"
EVENT3, CT3, STEP3, CAM3 = "EventMode", "ContinuousTimeMode", "StepMode", "ClockActivationMode"
CONFIG3, RECONFIG3, IUM3, TERM3 = "ConfigurationMode", "ReconfigurationMode", "IntermediateUpdateMode", "Terminated"
ERR3 = "Error"  # after a call returned fmi3Error (see above)

# The states of each interface type (Intermediate Update Mode: CS only, inside the intermediateUpdate
# callback; Clock Update Mode of SE likewise exists only inside clockUpdate: neither is reachable by a call).
STATES3 = {
    CS3: (INST3, INIT3, EVENT3, STEP3, CONFIG3, RECONFIG3, IUM3, TERM3, ERR3),
    ME3: (INST3, INIT3, EVENT3, CT3, CONFIG3, RECONFIG3, TERM3, ERR3),
    SE3: (INST3, INIT3, CAM3, CONFIG3, RECONFIG3, TERM3, ERR3),
}
# The states each interface type's instance of our FMUs can be driven into by calls.
REACHABLE3 = {CS3: (INST3, INIT3, STEP3, TERM3), ME3: (INST3, INIT3, EVENT3, CT3, TERM3),
              SE3: (INST3, INIT3, CAM3, TERM3)}
# fmi3ExitInitializationMode's target
AFTER_INIT3 = {CS3: STEP3, ME3: EVENT3, SE3: CAM3}

VALUE_TYPES3 = ("Float32", "Float64", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64",
                "Boolean", "String", "Binary")
_SETTABLE = frozenset({INST3, INIT3, EVENT3, CT3, STEP3, CAM3, CONFIG3, RECONFIG3, IUM3})
_GETTABLE = frozenset({INST3, INIT3, EVENT3, CT3, STEP3, CAM3, IUM3, TERM3})
_SETTABLE_STATE_FNS = ("fmi3SetDebugLogging", "fmi3Reset", "fmi3FreeInstance", "fmi3GetFMUState", "fmi3SetFMUState",
                       "fmi3FreeFMUState", "fmi3SerializedFMUStateSize", "fmi3SerializeFMUState",
                       "fmi3DeserializeFMUState")
_ME_QUERIES = ("fmi3GetContinuousStateDerivatives", "fmi3GetContinuousStates", "fmi3GetEventIndicators")
_INTERVAL_GET = ("fmi3GetIntervalDecimal", "fmi3GetIntervalFraction")
_INTERVAL_SET = ("fmi3SetIntervalDecimal", "fmi3SetIntervalFraction")
_SHIFT_GET = ("fmi3GetShiftDecimal", "fmi3GetShiftFraction")
_SHIFT_SET = ("fmi3SetShiftDecimal", "fmi3SetShiftFraction")
_CLOCK_QUERIES = _INTERVAL_GET + _SHIFT_GET
_CLOCK_SETTERS = _INTERVAL_SET + _SHIFT_SET


def _allowed3(interface: str) -> dict[str, frozenset]:
    """{function: states where the spec allows it} for one interface type."""
    live = frozenset(STATES3[interface])
    me, cs, se = interface == ME3, interface == CS3, interface == SE3
    none = frozenset()

    def only(cond, *states):
        return frozenset(states) if cond else none

    table = {f: live for f in _SETTABLE_STATE_FNS}
    table.update({f"fmi3Get{t}": _GETTABLE & live for t in VALUE_TYPES3})
    table.update({f"fmi3Set{t}": _SETTABLE & live for t in VALUE_TYPES3})
    table.update({
        "fmi3GetClock": only(not se, EVENT3), "fmi3SetClock": only(not se, EVENT3),
        "fmi3EnterInitializationMode": frozenset({INST3}), "fmi3ExitInitializationMode": frozenset({INIT3}),
        "fmi3EnterEventMode": only(me, CT3) | only(cs, STEP3),
        "fmi3Terminate": frozenset({EVENT3, CT3, STEP3, CAM3}) & live,
        "fmi3EnterConfigurationMode": frozenset({INST3, EVENT3, STEP3, CAM3}) & live,
        "fmi3ExitConfigurationMode": frozenset({CONFIG3, RECONFIG3}),
        "fmi3GetNumberOfVariableDependencies": live, "fmi3GetVariableDependencies": live,
        "fmi3GetDirectionalDerivative": frozenset({INIT3, EVENT3, CT3, STEP3, CAM3, TERM3}) & live,
        "fmi3GetAdjointDerivative": frozenset({INIT3, EVENT3, CT3, STEP3, CAM3, TERM3}) & live,
        **{f: only(me, INIT3, EVENT3, CT3, TERM3) for f in _ME_QUERIES},
        "fmi3GetNominalsOfContinuousStates": only(me, INIT3, EVENT3, CT3, TERM3),
        "fmi3GetNumberOfEventIndicators": only(me, INST3, EVENT3),
        "fmi3GetNumberOfContinuousStates": only(me, INST3, EVENT3),
        # interval: Initialization Mode, Event Mode, Clock Activation Mode; shift: Initialization Mode only
        **{f: frozenset({INIT3}) | only(se, CAM3) | only(not se, EVENT3) for f in _INTERVAL_GET + _INTERVAL_SET},
        **{f: frozenset({INIT3}) for f in _SHIFT_GET + _SHIFT_SET},
        "fmi3EvaluateDiscreteStates": only(not se, EVENT3), "fmi3UpdateDiscreteStates": only(not se, EVENT3),
        "fmi3EnterContinuousTimeMode": only(me, EVENT3), "fmi3CompletedIntegratorStep": only(me, CT3),
        "fmi3SetTime": only(me, CT3), "fmi3SetContinuousStates": only(me, CT3),
        "fmi3EnterStepMode": only(cs, EVENT3), "fmi3GetOutputDerivatives": only(cs, STEP3, IUM3, TERM3),
        "fmi3DoStep": only(cs, STEP3), "fmi3ActivateModelPartition": only(se, CAM3),
    })
    return table


def _with_error_state(table: dict) -> dict:
    """ERR3 allows what Terminated allows, and the FMU State Settable calls."""
    return {f: states | ({ERR3} if TERM3 in states or f in _SETTABLE_STATE_FNS else set())
            for f, states in table.items()}


SPEC_ALLOWED3 = {interface: _with_error_state(_allowed3(interface)) for interface in INTERFACES3}

# Functions that take no instance.
CLASS_FUNCTIONS3 = {"fmi3GetVersion", "fmi3InstantiateModelExchange", "fmi3InstantiateCoSimulation",
                    "fmi3InstantiateScheduledExecution"}

# Of capabilities our modelDescription.xml declares false (or of things our FMUs do not have): fmi3Error
# with a reason wherever they are called. Per interface type.
_NO_STRUCTURAL = {"fmi3EnterConfigurationMode", "fmi3ExitConfigurationMode"}
# providesPerElementDependencies
_NO_DEPENDENCIES = {"fmi3GetNumberOfVariableDependencies", "fmi3GetVariableDependencies"}
_COMMON_UNSUPPORTED = (_NO_STRUCTURAL | _NO_DEPENDENCIES | {"fmi3EvaluateDiscreteStates"}
                       | {f"fmi3{a}{t}" for a in ("Get", "Set") for t in ("Float32", "Int8", "UInt8", "Int16", "UInt16",
                                                                         "UInt32", "Int64", "UInt64", "String",
                                                                         "Binary")})
UNSUPPORTED3 = {
    # no Event Mode (hasEventMode), no output derivatives (maxOutputDerivativeOrder = 0), no derivatives,
    # no clocks
    CS3: _COMMON_UNSUPPORTED | {"fmi3EnterEventMode", "fmi3EnterStepMode", "fmi3UpdateDiscreteStates",
                                "fmi3GetOutputDerivatives", "fmi3GetDirectionalDerivative", "fmi3GetAdjointDerivative",
                                "fmi3GetClock", "fmi3SetClock", *_CLOCK_QUERIES, *_CLOCK_SETTERS},
    # providesDirectionalDerivatives and providesAdjointDerivatives are true; no clocks
    ME3: _COMMON_UNSUPPORTED | {"fmi3GetClock", "fmi3SetClock", *_CLOCK_QUERIES, *_CLOCK_SETTERS},
    # one constant periodic input clock without supportsFraction: its interval and shift are only read
    SE3: _COMMON_UNSUPPORTED | {"fmi3GetDirectionalDerivative", "fmi3GetAdjointDerivative", "fmi3GetIntervalFraction",
                                "fmi3GetShiftFraction", *_CLOCK_SETTERS},
}
# The value types our FMUs use (Real -> Float64, Integer -> Int32, Boolean -> Boolean).
USED_TYPES3 = ("Float64", "Int32", "Boolean")

# The log categories every FMU declares.
LOG_CATEGORIES3 = LOG_CATEGORIES
