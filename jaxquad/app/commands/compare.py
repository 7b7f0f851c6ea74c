"""``jaxquad compare``: several control laws on the same scenarios and uncertainty samples
(``jaxquad.app.comparison``)."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from jaxquad.app.commands import error

__all__ = ["add_parser", "compare"]


def add_parser(sub) -> None:
    cp = sub.add_parser("compare", help="fly several controllers on the same scenarios and uncertainty samples")
    cp.add_argument(
        "--config",
        type=Path,
        default=None,
        help="TOML file with a [compare] table (controllers, scenarios, samples, gains, log_every, dir)",
    )
    cp.add_argument("--controllers", nargs="+", default=None, help="control laws (controller.kind values)")
    cp.add_argument("--scenarios", nargs="+", default=None, help="library scenario names or scenario files")
    cp.add_argument("--samples", type=int, default=None, help="Monte Carlo samples per row (default 256)")
    cp.add_argument("--out", type=Path, default=None, help="output directory (default: compare.dir)")
    cp.add_argument("--x64", action="store_true", help="simulate in float64 (default float32)")
    cp.set_defaults(handler=compare)


def _given(args) -> dict:
    """The ``[compare]`` table of ``--config`` (if any) with the options over it; ValueError for an unreadable file."""
    import tomllib

    given = {}
    if args.config is not None:
        try:
            given = tomllib.loads(args.config.read_text()).get("compare", {})
        except (OSError, tomllib.TOMLDecodeError) as err:
            raise ValueError(f"--config = {str(args.config)!r}: not a readable TOML file ({err})") from None
    options = (("controllers", args.controllers), ("scenarios", args.scenarios), ("samples", args.samples))
    given.update({k: v for k, v in options if v is not None})
    if args.out is not None:
        given["dir"] = str(args.out)
    return given


def _progress(tic: float):
    def report(i, n, row):
        elapsed = time.perf_counter() - tic
        eta = f", ETA {elapsed / i * (n - i):.0f} s" if i else ""
        print(
            f"  [{i + 1}/{n}] {row.scenario}: {row.controller} ({row.gains} gains), {elapsed:.0f} s elapsed{eta}",
            file=sys.stderr,
        )

    return report


def compare(args) -> int:
    """Run ``jaxquad compare`` (``jaxquad.app.cli``); returns the exit code."""
    from jaxquad.config import compare as compare_config
    from jaxquad.config import scenario as scenario_lib

    try:
        config = compare_config.settings(_given(args))
    except (ValueError, compare_config.CompareError, scenario_lib.ScenarioError) as err:
        return error("compare", err)

    import jax

    jax.config.update("jax_enable_x64", bool(args.x64))
    import jax.numpy as jnp

    from jaxquad.app import comparison

    dtype = jnp.float64 if args.x64 else jnp.float32
    print(
        f"jaxquad compare: {len(config['scenarios'])} scenarios x {len(config['controllers'])} controllers, "
        f"{config['samples']} samples each, {jnp.dtype(dtype).name}, into {config['dir']}",
        file=sys.stderr,
    )
    tic = time.perf_counter()
    result = comparison.run(config, dtype=dtype, progress=_progress(tic))
    print(comparison.markdown_table(result.rows))
    print(
        f"  done in {time.perf_counter() - tic:.0f} s; wrote {config['dir']}/comparison.md, comparison.json and "
        "the figures",
        file=sys.stderr,
    )
    return 0
