"""``sim.xla_flags``: the small-while-loop and multi-output-fusion options merged into XLA_FLAGS without
losing the user's flags, in force in this test process (as in the CLI's), checked in the compiled program,
and refused once JAX has started."""

import os
import subprocess
import sys

import pytest

from jaxquad.sim import xla_flags

OPTION = "xla_cpu_small_while_loop_byte_threshold"
OPTIONS = f"{OPTION}={2**20},xla_cpu_use_multi_output_fusion=true"
# Whether XLA:CPU compiles a time loop with a 40 kB carry (one sample's states, 10⁴ floats) as one
# small call, and one with a 4 MB carry (a large batch) as separate kernels.
PROBE = """
import jax, jax.numpy as jnp
scan = lambda x: jax.lax.scan(lambda c, _: (jnp.sin(c) + 1.0, None), x, None, length=9)[0]
small_call = lambda n: 'xla_cpu_small_call="true"' in jax.jit(scan).lower(jnp.ones(n)).compile().as_text()
hoisted = small_call(10**4) and not small_call(10**6)
"""


def _python(code: str, flags: str | None) -> list[str]:
    """The words printed by ``code`` run in a fresh interpreter with XLA_FLAGS = ``flags`` (None: unset)
    that compiles every program itself (no compilation cache)."""
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAX_COMPILATION_CACHE_DIR")}
    env.update({} if flags is None else {"XLA_FLAGS": flags})
    return subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    ).stdout.split()


def test_merge_keeps_the_users_flags_and_options():
    merged = xla_flags.with_options("--xla_force_host_platform_device_count=2 --xla_backend_extra_options=a=1,b=2")
    assert merged.split() == [
        "--xla_force_host_platform_device_count=2",
        f"--xla_backend_extra_options={OPTIONS},a=1,b=2",
    ]


def test_a_value_the_user_set_wins():
    env = {"XLA_FLAGS": f"--xla_backend_extra_options={OPTION}=4096"}
    xla_flags.configure(env)
    assert env == {"XLA_FLAGS": f"--xla_backend_extra_options={OPTION}=4096,xla_cpu_use_multi_output_fusion=true"}


def test_configure_sets_an_empty_environment():
    env: dict[str, str] = {}
    xla_flags.configure(env)
    assert env == {"XLA_FLAGS": f"--xla_backend_extra_options={OPTIONS}"}


def test_in_force_in_this_process():
    namespace: dict = {}
    exec(PROBE, namespace)
    assert xla_flags.in_force() and namespace["hoisted"]
    assert xla_flags.options() == xla_flags.BACKEND_OPTIONS


@pytest.mark.parametrize("flags", [None, "--xla_cpu_enable_fast_math=false"])
def test_configured_in_a_fresh_process(flags):
    code = "from jaxquad.sim import xla_flags; xla_flags.configure()" + PROBE + "print(xla_flags.in_force(), hoisted)"
    assert _python(code, flags) == ["True", "True"]


def test_without_it_the_loop_is_not_hoisted():
    """The probe can fail: with the option off, XLA:CPU runs the same loop as separate kernels."""
    assert _python(PROBE + "print(hoisted)", f"--xla_backend_extra_options={OPTION}=0") == ["False"]


def test_refused_after_jax_started():
    code = (
        "import jax.numpy as jnp; from jaxquad.sim import xla_flags; jnp.ones(1).block_until_ready()\n"
        "try:\n    xla_flags.configure()\nexcept xla_flags.BackendStartedError as e:\n    print('refused:', e)\n"
        "print(xla_flags.in_force())"
    )
    words = _python(code, None)
    assert " ".join(words[:6]) == "refused: jaxquad.sim.xla_flags.configure(): JAX has started already"
    assert words[-1] == "False"


# The compiled closed loop's count of each operation against the traced one's: one step of the default
# scenario (an RK4 step, four calls of the plant and both control loops, the metrics).
COUNTS = """
import dataclasses, jax, jax.numpy as jnp
from jaxquad.config import scenario
from jaxquad.sim.rollout import rollout
doc = scenario.load(overrides=["integration.duration=0.01", "metrics.window=0.01", "metrics.settle_time=0"])
setup = scenario.build(doc, jnp.float32)
config = dataclasses.replace(setup.config, log_every=0)
run = jax.jit(lambda g, p, r, x: rollout(setup.controller, config, g, p, r, x))
lowered = run.lower(setup.gains, setup.plant, setup.reference, setup.x0)
traced, compiled = lowered.as_text(dialect="hlo"), lowered.compile().as_text()
for op in ("add", "multiply"):
    print(compiled.count(f" {op}(") / traced.count(f" {op}("))
"""


@pytest.mark.parametrize("multi_output_fusion", [True, False])
def test_multi_output_fusion_computes_each_operation_once(multi_output_fusion):
    """With the option the compiled loop holds each operation of the traced one at most once; without
    it, XLA:CPU duplicates the shared producers into their consumers (the check can fail)."""
    flags = f"--xla_backend_extra_options={OPTIONS if multi_output_fusion else f'{OPTION}={2**20}'}"
    additions, multiplies = map(float, _python(COUNTS, flags))
    if multi_output_fusion:
        assert additions <= 1.0 and multiplies <= 1.0
    else:
        assert additions > 3.0 and multiplies > 3.0
