"""CasADi/IPOPT baseline for the jaxbiped gait optimization (docs/formulation.md).

Modules: ``model`` (the biped in CasADi SX), ``gait`` (the transcription, a
naive and a strong IPOPT pipeline, the initial guess). The benchmark that
runs it alone is ``python -m benchmarks casadi_baseline``.
"""
