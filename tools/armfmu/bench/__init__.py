"""The benchmarks of tools/bench: their parts (one module each) and the report that writes docs/performance.md."""
