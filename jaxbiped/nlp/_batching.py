"""A `lax.cond` that stays a branch under `vmap`.

Under `jax.vmap` a `lax.cond` with a batched predicate becomes a select:
both branches run for every member on every call, and every operand,
including the index tables the structured KKT code closes over, is first
broadcast to the batch. In the interior-point loop that makes each
line-search trial of a batched solve pay for a KKT solve that only the first
one or two trials need, and runs the whole step on broadcast tables.

`any_cond` is a `lax.while_loop` that runs its body at most once. A batched
while loop runs its body while any member's predicate holds and keeps each
member's carry where its own predicate is false, which is exactly a branch
taken by the members that need it, with unbatched constants left alone.

The body's operands pass through `lax.optimization_barrier` with the loop's
flag. The body computes only from values defined outside the loop, and XLA's
loop-invariant code motion moved such a body out of the batched loop, where
it ran on every call; the barrier makes the operands loop values.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import lax


def any_cond(pred, true_fn, false_fn, *operands):
    """``lax.cond(pred, true_fn, false_fn, *operands)``, but under `vmap`
    with a batched `pred`, ``true_fn`` runs (for the whole batch) only when
    some member's `pred` holds, and the others keep ``false_fn``'s value.

    ``false_fn`` always runs, so it should be the cheap branch (a stored
    value, an identity). Both must return the same pytree structure, shapes
    and dtypes, as for `lax.cond`. No reverse-mode autodiff (a while loop).
    """
    other = false_fn(*operands)

    def body(carry):
        # The barrier ties the operands to the loop's state. Without it, in
        # a batched program XLA saw true_fn(*operands) as loop-invariant and
        # hoisted it out of the loop, so that it ran whether a member needed
        # it or not: every line-search backtracking trial of a batched solve
        # paid for a KKT solve (a batch of 8 warm re-solves ran 6.5x slower).
        _, ops = lax.optimization_barrier((carry[0], operands))
        return jnp.asarray(False), true_fn(*ops)

    return lax.while_loop(lambda c: c[0], body, (jnp.asarray(pred), other))[1]
