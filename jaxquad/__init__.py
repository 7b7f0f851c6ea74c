"""jaxquad: a differentiable JAX simulator of a quadrotor's closed loop.

The first controllers are the QABC position loop and QASMC attitude loop of Shevidi & Hashim
(ACC 2024), corrected; ``Dn`` numbers in docstrings refer to ``docs/paper-deviations.md``.
Plant and controllers are pure functions of pytrees; a rollout is one ``lax.scan`` over time and
a batch is one ``vmap`` over samples (``jaxquad.sim.rollout``). Scenario files: ``jaxquad.config.scenario``.
"""

__version__ = "0.1.0"
