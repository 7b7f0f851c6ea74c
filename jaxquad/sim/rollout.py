"""Closed-loop rollouts: one ``lax.scan`` over time, a ``vmap`` over samples (in blocks).

The public face of the simulator; its pieces live in one module each:

* ``sim.config``: ``SimConfig`` (time step, ``MODES``: ``"continuous"`` or ``"sampled"``, divergence
  bounds);
* ``sim.closed_loop``: ``Plant``, the actuation, the plant's and the closed loop's vector fields and
  one control step in either mode;
* ``sim.time_loop``: ``rollout``, the scan over steps with its records (``Trajectory``), metrics and
  divergence handling, returning a ``Result``;
* ``sim.simulator``: ``Simulator``, jitted single and batched rollouts;
* ``sim.blocks``: batches run as a ``lax.map`` over blocks of lanes, each block one ``vmap``.
"""

from jaxquad.sim.closed_loop import Plant
from jaxquad.sim.config import MODES, SimConfig
from jaxquad.sim.simulator import Simulator
from jaxquad.sim.time_loop import Result, Trajectory, rollout

__all__ = ["MODES", "Plant", "Result", "SimConfig", "Simulator", "Trajectory", "rollout"]
