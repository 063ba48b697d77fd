"""armfmu: the Python side of the robot-arm FMUs (one package, installed editable into .venv).

Modules: ``paths`` (repository, FMU and SSP folders), ``fmi`` (the one ctypes/fmpy FMI 2.0 layer),
``scenarios`` (presets and plant scenarios from the SSP parameter sets in fmu/*/presets, the
paper's reference), ``master`` (``run_closed_loop``: the closed-loop SSPs, Gauss-Seidel or
Jacobi), ``metrics``, ``sweep`` (communication-step sweep), ``verify`` (independent scipy
integration), ``plots``, ``experiment`` (the main job), ``bench`` (benchmark scripts).
"""
