"""The gait problem the benchmarks and studies solve at a given knot count."""

from __future__ import annotations

from jaxbiped.gait import GaitSpec


def scaled_spec(knots: int) -> GaitSpec:
    """`GaitSpec()` at N = 60; at other N, the clearance exemption of 5 of 60
    knots at each end scaled to N (at least 1)."""
    if knots == 60:
        return GaitSpec()
    return GaitSpec(knots=knots, exempt=max(1, round(5 * knots / 60)))


def baseline_spec(knots: int) -> GaitSpec:
    """The problem the CasADi/IPOPT baseline solves at N knots: its clearance
    exemption is 5 knots at each end at every N."""
    return GaitSpec(knots=knots, exempt=5)
