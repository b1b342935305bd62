"""The filter and the acceptance test of a trial point (Waechter & Biegler
2006, section 2.3; the paper's constants below).

The filter holds pairs ``(theta, phi)`` (constraint violation, barrier
objective); a trial point is acceptable if it is not dominated by an entry,
``theta <= theta_max``, and it either satisfies the Armijo condition on
``phi`` (an "f-type" step: the switching condition holds and ``theta <=
theta_min``) or sufficiently reduces ``theta`` or ``phi``.  Departure from
IPOPT: the filter is a fixed-size ring buffer (``SolverOptions.max_filter``
entries, the oldest overwritten), so that its shape is static.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

GAMMA_THETA = 1e-5  # gamma_theta: required decrease of theta
GAMMA_PHI = 1e-8  # gamma_phi: required decrease of phi
DELTA = 1.0  # delta, s_theta, s_phi: the switching condition
S_THETA = 1.1
S_PHI = 2.3
ETA_PHI = 1e-8  # eta_phi: Armijo constant
GAMMA_ALPHA = 0.05  # gamma_alpha: safety factor of the minimum step


class Filter(eqx.Module):
    """Ring buffer of filter entries.

    Attributes:
      theta, phi: the entries, shape ``(max_filter,)``; unused slots are
        ``inf`` (which dominates nothing).
      count: entries added since the last reset (the next slot is
        ``count % max_filter``).
    """

    theta: jax.Array
    phi: jax.Array
    count: jax.Array

    @classmethod
    def empty(cls, size: int) -> Filter:
        return cls(
            theta=jnp.full(size, jnp.inf, jnp.float64),
            phi=jnp.full(size, jnp.inf, jnp.float64),
            count=jnp.asarray(0, jnp.int32),
        )

    def contains(self, theta, phi):
        """Whether ``(theta, phi)`` is dominated by (lies in) the filter."""
        return jnp.any((theta >= self.theta) & (phi >= self.phi))

    def add(self, theta, phi) -> Filter:
        """The filter with ``(theta, phi)`` added (overwriting the oldest entry
        when it is full)."""
        k = self.count % self.theta.shape[0]
        return Filter(
            theta=self.theta.at[k].set(theta), phi=self.phi.at[k].set(phi), count=self.count + 1
        )

    def reset_where(self, cond) -> Filter:
        """The empty filter where ``cond`` holds (a new barrier problem), else
        this one."""
        return Filter(
            theta=jnp.where(cond, jnp.inf, self.theta),
            phi=jnp.where(cond, jnp.inf, self.phi),
            count=jnp.where(cond, 0, self.count),
        )


def augmented(filt, theta, phi):
    """The filter after a step that was not f-type: the margin-shifted
    current pair ``((1 - gamma_theta) theta, phi - gamma_phi theta)``."""
    return filt.add((1 - GAMMA_THETA) * theta, phi - GAMMA_PHI * theta)


def minimum_step(gd, ngd, theta, theta_min):
    """IPOPT's ``alpha_min`` (before its floor), from the directional
    derivative ``gd`` of ``phi`` and ``ngd = max(-gd, tiny)``: below it no
    step can be accepted and restoration starts."""
    return jnp.where(
        gd < 0,
        GAMMA_ALPHA
        * jnp.where(
            theta <= theta_min,
            jnp.minimum(
                jnp.minimum(GAMMA_THETA, GAMMA_PHI * theta / ngd),
                DELTA * theta**S_THETA / ngd**S_PHI,
            ),
            jnp.minimum(GAMMA_THETA, GAMMA_PHI * theta / ngd),
        ),
        GAMMA_ALPHA * GAMMA_THETA,
    )


def acceptable(filt, theta, phi, theta_t, phi_t, finite_t, alpha, gd, ngd, theta_min, theta_max):
    """The filter's verdict on a trial point.

    ``theta, phi``: the current point's; ``theta_t, phi_t, finite_t``: the
    trial's; ``alpha``: the step taken along the direction, whose derivative
    of ``phi`` is ``gd`` (``ngd = max(-gd, tiny)``).  Returns ``(accepted,
    f_type)``: ``f_type`` (switching condition and ``theta <= theta_min``)
    says whether the Armijo condition was the test."""
    switching = (gd < 0) & (alpha * ngd**S_PHI > DELTA * theta**S_THETA)
    armijo = phi_t <= phi + ETA_PHI * alpha * gd
    f_type = switching & (theta <= theta_min)
    suff = (theta_t <= (1 - GAMMA_THETA) * theta) | (phi_t <= phi - GAMMA_PHI * theta)
    ok = jnp.where(f_type, armijo, suff)
    ok = ok & ~filt.contains(theta_t, phi_t) & (theta_t <= theta_max) & finite_t
    return ok, f_type, armijo
