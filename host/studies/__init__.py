"""Studies built on rendering: sweeps, reports, ordering, stability, the additional-uses report, benchmarks."""
