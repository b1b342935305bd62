"""jaxbiped: differentiable gait optimization for the planar 5-link biped.

Importing the package switches JAX to float64 (``jax_enable_x64``): the NLP
solver and the 1e-9 simulations need double precision. This is the package's
only global side effect.
"""

import jax as _jax

_jax.config.update("jax_enable_x64", True)

__version__ = "0.1.0"
