"""Is the landscape worth descending? A line scan along the first gradient and the spread of the
per-sample gradients at the starting gains, before any optimisation.

At the starting point u0 (n,) of the unconstrained parameters, with the N training samples:

    G = ∂c/∂u (N, n)               per-sample cost gradients, forward mode (one jvp per component)
    g = ∇L(u0) (n,)                the gradient of the aggregate loss L (the mean or CVaR of c)
    d = −g/‖g‖,   L(u0 + α d)       for the scan's step sizes α [unconstrained units], one batched call
    cos_i = G_i·g / (‖G_i‖ ‖g‖)     how well each sample agrees with the descent direction
    cos_½ = cosine of the mean gradients of the first and the second half of the samples

A smooth landscape gives a scan whose first differences change gradually (``jump_ratio``, the
largest |ΔL| over the median, stays near 1–3); a guard switching or a sample diverging along the
line shows as one step far larger than the others. Cosines near 1 mean few samples give the
direction (a line search on few-sample gradients will do); cosines spread around 0 mean the
samples disagree and a batch gradient, or a population method, is needed.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from jaxquad.studies.tuning.bounds import check_bounds, to_unconstrained
from jaxquad.studies.tuning.candidates import descent_direction, flat_loss, many, training_loss
from jaxquad.studies.tuning.objective import sample_costs
from jaxquad.studies.tuning.problem import Problem

__all__ = ["SCAN", "Landscape", "landscape"]

# The line scan of ``tune.diagnose`` and of a stall point's diagnosis: 33 steps within ±4 learning
# rates (multiply by the learning rate for ``landscape``'s steps).
SCAN = np.linspace(-4.0, 4.0, 33)


class Landscape(NamedTuple):
    """What ``landscape`` measured (module docstring), as NumPy arrays and floats.

    Attributes:
        steps: (S,) step sizes α along d [unconstrained units].
        losses: (S,) training loss L(u0 + α d).
        diverged: (S,) training samples diverged at each step.
        gradient: (n,) g; sample_gradients: (N, n) G.
        gradient_norm: ‖g‖.
        cosines: (N,) cos_i of each sample's gradient to g (0 for a sample whose gradient is 0).
        half_cosine: cos_½.
        jump_ratio: the largest |ΔL| of the scan over the median |ΔL|.
    """

    steps: np.ndarray
    losses: np.ndarray
    diverged: np.ndarray
    gradient: np.ndarray
    sample_gradients: np.ndarray
    gradient_norm: float
    cosines: np.ndarray
    half_cosine: float
    jump_ratio: float

    def summary(self) -> dict:
        """The scalars and the arrays as lists (JSON)."""
        return {name: np.asarray(value).tolist() for name, value in self._asdict().items()}


def _cosine(a, b):
    norms = jnp.linalg.norm(a, axis=-1) * jnp.linalg.norm(b, axis=-1)
    return jnp.where(norms > 0, jnp.sum(a * b, axis=-1) / jnp.where(norms > 0, norms, 1), 0.0)


def landscape(problem: Problem, steps) -> Landscape:
    """The line scan along −g/‖g‖ at ``steps`` (S,) and the per-sample gradients' spread at the
    problem's starting gains over its training samples (module docstring); TuneError, before
    anything is compiled, where ``problem.bounds`` are not accepted (``bounds.check_bounds``)."""
    check_bounds(problem.gains, problem.bounds)
    u0, unravel = ravel_pytree(to_unconstrained(problem.gains, problem.bounds))
    loss = flat_loss(training_loss(problem), unravel)
    plants, x0s = problem.train

    def costs(u):
        value, metrics = loss(u, problem.gains, plants, x0s)
        return value, sample_costs(metrics, problem.objective)

    grad, per_sample = jax.jit(jax.jacfwd(costs))(u0)  # (n,), (N, n)
    direction = descent_direction(grad)
    steps = jnp.asarray(steps, u0.dtype)
    scan = jax.jit(many(training_loss(problem), unravel))
    losses, metrics = scan(u0[None, :] + steps[:, None] * direction[None, :], problem.gains, plants, x0s)
    half = per_sample.shape[0] // 2
    differences = np.abs(np.diff(np.asarray(losses, np.float64)))
    median = float(np.median(differences)) if differences.size else 0.0
    return Landscape(
        steps=np.asarray(steps),
        losses=np.asarray(losses),
        diverged=np.asarray(jnp.sum(metrics.diverged, axis=1)),
        gradient=np.asarray(grad),
        sample_gradients=np.asarray(per_sample),
        gradient_norm=float(jnp.linalg.norm(grad)),
        cosines=np.asarray(_cosine(per_sample, grad[None, :])),
        half_cosine=float(_cosine(jnp.mean(per_sample[:half], 0), jnp.mean(per_sample[half:], 0))),
        jump_ratio=float(differences.max() / median) if median > 0 else 0.0,
    )
