"""The benchmarks and studies of ``python -m benchmarks``, in the order they run."""

from __future__ import annotations

import importlib

#: name -> module; each writes ``results/<name>.json``
BENCHMARKS = {
    "forward_dynamics": "benchmarks.forward_dynamics",
    "nlp_vs_ipopt": "benchmarks.nlp_vs_ipopt",
    "kkt_scaling": "benchmarks.kkt_scaling",
    "casadi_baseline": "benchmarks.casadi_baseline",
    "gait_vs_ipopt": "benchmarks.gait_vs_ipopt",
    "multistart": "benchmarks.multistart",
    "iteration_cost": "benchmarks.iteration_cost",
    "kkt_strategies": "benchmarks.kkt_strategies",
    "iteration_anatomy": "benchmarks.iteration_anatomy",
    "continuation_schedules": "benchmarks.continuation_schedules",
    "first_process": "benchmarks.first_process",
    "sim_vs_scipy": "benchmarks.sim_vs_scipy",
    "sweep_throughput": "benchmarks.sweep_throughput",
    "gradients": "benchmarks.gradients",
    "implicit_diff": "benchmarks.implicit_diff",
    "gait_gradient": "benchmarks.gait_gradient",
    "reproducible": "benchmarks.reproducible",
}
#: studies of jaxbiped's own optima (no baseline), beyond `jaxbiped reproduce`
STUDIES = {
    "table2_friction": "benchmarks.studies.table2_friction",
    "gait_features": "benchmarks.studies.gait_features",
    "gain_table": "benchmarks.studies.gain_table",
    "stall_diagnosis": "benchmarks.studies.stall_diagnosis",
    "stable_gaits": "benchmarks.studies.stable_gaits",
    "stability_front": "benchmarks.studies.stability_front",
    "robust_targets": "benchmarks.studies.robust_targets",
}
ALL = {**BENCHMARKS, **STUDIES}


def load(name: str):
    """The module of benchmark or study `name` (ValueError naming the known ones otherwise)."""
    if name not in ALL:
        raise ValueError(f"unknown benchmark {name!r}; known: {', '.join(ALL)}")
    return importlib.import_module(ALL[name])
