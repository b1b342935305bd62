"""Code shared by the tests and the benchmarks, not part of the jaxbiped wheel.

``hock_schittkowski``: the Hock-Schittkowski test problems, written once for
JAX and CasADi. ``casadi_biped``: the CasADi/IPOPT baseline of the gait
problem. Importable from the repository root (pytest's ``pythonpath`` and
``python -m benchmarks`` both put the root on the path).
"""
