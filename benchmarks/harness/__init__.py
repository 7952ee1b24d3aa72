"""The kitchen benchmark harness behind ``benchmarks/run.py``: :mod:`~harness.config` (methods, variants, YAML,
budgets), :mod:`~harness.sweep` (shared offline stages, then every run), :mod:`~harness.evaluation` (one resumable
run), :mod:`~harness.results` (the CSV) and :mod:`~harness.report` (plot and table)."""
