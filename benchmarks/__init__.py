"""jaxbiped's benchmarks, each beside its strongest baseline: ``python -m benchmarks``.

``registry`` lists them; each module has ``NAME``, ``COMPARES``, ``FULL`` and
``QUICK`` (the keyword arguments of ``run``), ``run(**settings)`` (the
results as a JSON-ready dict) and ``table(results)`` (Markdown).
"""
