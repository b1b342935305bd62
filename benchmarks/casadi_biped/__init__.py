"""CasADi/IPOPT baseline for the jaxbiped gait optimization (FORMULATION.md).

Modules: ``model`` (the biped in CasADi SX), ``gait`` (the transcription, a
naive and a strong IPOPT pipeline, the initial guess), ``run_baseline``
(the benchmark script).
"""
