"""Throughput benchmarks (scripts, not tests): run from the repo root as
`python -m benchmarks.<name>`; every number is a ratio against a Gymnasium env timed in the
same run. Results and how they were obtained: benchmarks/RESULTS.md."""
