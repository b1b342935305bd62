"""Physical parameters of the planar 5-link biped.

Link order (index 0..4 here, 1..5 in the paper and docs/formulation.md):
stance femur, swing femur, stance tibia, swing tibia, torso. Links are uniform
rods: the centre of mass sits at ``com`` metres from the proximal joint (hip
for femurs and torso, knee for tibias), and ``inertia`` is about the centre of
mass. SI units throughout (kg, m, kg m^2, m/s^2).

Because the legs swap roles at every impact, a periodic one-step gait needs
identical legs (``masses[0] == masses[1]``, ``masses[2] == masses[3]``, same
lengths); the model itself does not require it.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

#: Paper link lengths (m): femur, femur, tibia, tibia, torso.
PAPER_LENGTHS = (0.40, 0.40, 0.43, 0.43, 0.77)
#: Paper mass sets (kg), Talele & Byl Table I; every set totals 70 kg.
PAPER_MASS_SETS = {
    1: (7.0, 7.0, 7.0, 7.0, 42.0),
    2: (5.0, 5.0, 7.0, 7.0, 46.0),
    3: (7.0, 7.0, 5.0, 5.0, 46.0),
    4: (5.0, 5.0, 5.0, 5.0, 50.0),
    5: (7.0, 7.0, 3.0, 3.0, 50.0),
}
#: Optimal cost of transport reported in the paper's Table II, per mass set.
PAPER_COT = {1: 0.0992, 2: 0.0996, 3: 0.0861, 4: 0.0853, 5: 0.0705}

_FIELDS_5 = ("masses", "lengths", "com", "inertia")


def _is_concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


class BipedParams(eqx.Module):
    """Masses, geometry and gravity of the biped; a pytree of arrays.

    Attributes:
        masses: (5,) kg.
        lengths: (5,) m.
        com: (5,) m, centre of mass distance from the proximal joint.
        inertia: (5,) kg m^2, about each link's centre of mass.
        g: () m/s^2, gravity acting along -y.

    All fields are leaves, so the dynamics can be differentiated and vmapped
    with respect to them. Concrete values are validated at construction:
    a non-finite or non-positive entry, or a wrong shape, raises `ValueError`
    naming the field.
    """

    masses: jax.Array
    lengths: jax.Array
    com: jax.Array
    inertia: jax.Array
    g: jax.Array

    def __init__(self, masses, lengths, com, inertia, g=9.81):
        self.masses = jnp.asarray(masses, dtype=float)
        self.lengths = jnp.asarray(lengths, dtype=float)
        self.com = jnp.asarray(com, dtype=float)
        self.inertia = jnp.asarray(inertia, dtype=float)
        self.g = jnp.asarray(g, dtype=float)

    def __check_init__(self):
        for name in _FIELDS_5:
            value = getattr(self, name)
            # Under vmap the leaves carry a batch axis; only unbatched
            # construction has a fixed shape to check.
            if value.shape[-1:] != (5,):
                raise ValueError(
                    f"BipedParams.{name} must have shape (5,) (one entry per link), "
                    f"got shape {value.shape}"
                )
        for name in _FIELDS_5 + ("g",):
            value = getattr(self, name)
            if not _is_concrete(value):
                continue
            arr = np.asarray(value)
            if not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
                raise ValueError(
                    f"BipedParams.{name} must be finite and positive, got {arr.tolist()}"
                )
        com, lengths = self.com, self.lengths
        if _is_concrete(com) and _is_concrete(lengths):
            if np.any(np.asarray(com) > np.asarray(lengths)):
                raise ValueError(
                    "BipedParams.com must not exceed the link length, got "
                    f"com={np.asarray(com).tolist()}, lengths={np.asarray(lengths).tolist()}"
                )

    @property
    def total_mass(self) -> jax.Array:
        """Total mass M (kg)."""
        return jnp.sum(self.masses, axis=-1)


def from_masses(masses, lengths=PAPER_LENGTHS, g: float = 9.81) -> BipedParams:
    """Uniform-rod parameters from five link masses (kg) and lengths (m).

    The centre of mass is at mid-length and the inertia is m L^2 / 12.
    Works with traced masses (for gradients and vmap).
    """
    masses_arr = jnp.asarray(masses, dtype=float)
    lengths_arr = jnp.asarray(lengths, dtype=float)
    for name, arr in (("masses", masses_arr), ("lengths", lengths_arr)):
        if arr.shape != (5,):
            raise ValueError(
                f"{name} must have shape (5,) (one entry per link), got shape {arr.shape}"
            )
    inertia = masses_arr * lengths_arr**2 / 12.0
    if _is_concrete(masses_arr) and _is_concrete(lengths_arr):
        m, L = np.asarray(masses_arr), np.asarray(lengths_arr)
        valid = np.all(np.isfinite(m) & (m > 0)) and np.all(np.isfinite(L) & (L > 0))
        if valid and np.any(np.asarray(inertia) <= 0):
            # a subnormal mass: positive, but its inertia underflows to zero
            raise ValueError(f"BipedParams.masses are too small (m L^2 / 12 is 0): {m.tolist()}")
    return BipedParams(
        masses=masses_arr,
        lengths=lengths_arr,
        com=0.5 * lengths_arr,
        inertia=inertia,
        g=g,
    )


def paper_params(mass_set: int) -> BipedParams:
    """Parameters of the paper's mass set 1..5 (Talele & Byl, Table I)."""
    if isinstance(mass_set, bool) or mass_set not in PAPER_MASS_SETS:
        raise ValueError(f"mass_set must be one of {sorted(PAPER_MASS_SETS)}, got {mass_set!r}")
    return from_masses(PAPER_MASS_SETS[mass_set])
