"""What only the tests need, kept out of the shipped package ``armfmu``: the FMI 2.0 oracles
(``fmi_spec``: the state table, the valid statuses), the conformance harness (``harness``), the
C-ABI fuzzer (``fuzz``, run by tools/fuzz-fmi), the other platforms' binaries under wine64 and
qemu (``platforms``), and the figures the tests check against (``paper``: the interface contract
and the paper's scenario).

tests/python/pytest.ini puts tests/python on the module path, so tests import ``support.*``.
"""
