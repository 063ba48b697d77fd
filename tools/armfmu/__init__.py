"""armfmu: the Python side of the robot-arm FMUs (one package, installed editable into .venv).

Modules: ``paths`` (repository, FMU folder), ``fmi`` (the one ctypes/fmpy FMI 2.0 layer),
``scenarios`` (presets and plant scenarios from the SSP parameter sets in fmu/*/presets),
``master`` (``run_closed_loop``: Gauss-Seidel or Jacobi), ``metrics``, ``sweep``
(communication-step sweep), ``verify`` (independent scipy integration), ``plots``,
``experiment`` (the main job), ``bench`` (benchmark scripts).
"""
