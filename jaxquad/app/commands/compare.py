"""``jaxquad compare``: several control laws on the same scenarios and uncertainty samples
(``jaxquad.app.comparison``)."""

from __future__ import annotations

import sys
import time

from jaxquad.app.commands import add_overwrite, dtype_name, error, path

__all__ = ["add_parser", "compare"]


def add_parser(sub) -> None:
    cp = sub.add_parser("compare", help="fly several controllers on the same scenarios and uncertainty samples")
    cp.add_argument(
        "--config",
        type=path,
        default=None,
        help="TOML file with a [compare] table (controllers, scenarios, samples, gains, log_every, dir)",
    )
    cp.add_argument("--controllers", nargs="+", default=None, help="control laws (controller.kind values)")
    cp.add_argument("--scenarios", nargs="+", default=None, help="library scenario names or scenario files")
    cp.add_argument("--samples", type=int, default=None, help="Monte Carlo samples per row (default 256)")
    cp.add_argument("--out", type=path, default=None, help="output directory (default: compare.dir)")
    add_overwrite(cp)
    cp.add_argument("--x64", action="store_true", help="simulate in float64 (default float32)")
    cp.set_defaults(handler=compare)


_OPTIONS = ("controllers", "scenarios", "samples")  # the settings that an option of the same name gives


def _given(args) -> tuple:
    """``(given, given_as)`` of ``compare.settings``: the ``[compare]`` table of ``--config`` (if any)
    with the options over it, and the option that gave each setting; ScenarioError for a file
    that cannot be read or a ``compare`` that is not a table."""
    from jaxquad.config import files
    from jaxquad.config.keys import ScenarioError

    given = {}
    if args.config is not None:
        given = files.read(args.config, "--config").get("compare", {})
        if not isinstance(given, dict):
            raise ScenarioError(f"compare = {given!r} (in --config {str(args.config)!r}): expected a table")
    options = {key: getattr(args, key) for key in _OPTIONS if getattr(args, key) is not None}
    given.update(options)
    given_as = {key: f"--{key}" for key in options}
    if args.out is not None:
        given["dir"], given_as["dir"] = str(args.out), "--out"
    return given, given_as


def _settings(table: dict, x64: bool) -> dict:
    """The run's settings (``run_dir``) of a ``[compare]`` table (``identity.settings``: all but the directory)."""
    from jaxquad.config import identity

    return identity.settings({"compare": table}, dtype=dtype_name(x64))


def _progress(tic: float, header: str, line):
    """A ``progress(i, n, row)`` callback on the ``progress.Line`` ``line``: ``header`` before the
    first row (every row's study is resolved then), then the row being run."""

    def report(i, n, row):
        if i == 0:
            line.note(header)
        elapsed = time.perf_counter() - tic
        eta = f", ETA {elapsed / i * (n - i):.0f} s" if i else ""
        line.show(f"  [{i + 1}/{n}] {row.scenario}: {row.controller} ({row.gains} gains), {elapsed:.0f} s elapsed{eta}")

    return report


def compare(args) -> int:
    """Run ``jaxquad compare`` (``jaxquad.app.cli``); returns the exit code."""
    from jaxquad.app import run_dir
    from jaxquad.config import files
    from jaxquad.config.keys import ScenarioError

    option = "--out" if args.out else "compare.dir"
    # A rerun of the same settings resumes the rows' studies (jaxquad.app.comparison).
    checks = {"overwrite": args.overwrite, "resume": True, "progress": run_dir.PROGRESS["compare"]}
    try:  # before JAX: the directory and the settings given
        given, given_as = _given(args)
        if (out := files.output_dir({"compare": given}, "compare")) is not None:
            run_dir.check(out, option, "compare", _settings(given, args.x64), **checks)
    except (ScenarioError, run_dir.RunDirError) as err:
        return error("compare", err)
    from jaxquad.config import compare_plan as compare_config

    try:
        config = compare_config.settings(given, given_as)
        run_dir.prepare(config.dir, option, "compare", _settings(config.table(), args.x64), **checks)
    except (compare_config.CompareError, ScenarioError, run_dir.RunDirError) as err:
        return error("compare", err)

    import jax

    jax.config.update("jax_enable_x64", bool(args.x64))
    import jax.numpy as jnp

    from jaxquad.app import comparison
    from jaxquad.app.progress import Line

    dtype = jnp.float64 if args.x64 else jnp.float32
    header = (
        f"jaxquad compare: {len(config.scenarios)} scenarios x {len(config.controllers)} controllers, "
        f"{config.samples} samples each, {jnp.dtype(dtype).name}, into {config.dir}"
    )
    tic = time.perf_counter()
    samples_as = given_as.get("samples", "compare.samples")
    line = Line()
    try:
        result = comparison.run(config, dtype=dtype, progress=_progress(tic, header, line), samples_as=samples_as)
    except ScenarioError as err:  # a TooLargeError, before anything is compiled
        return error("compare", err)
    finally:
        line.end()
    run_dir.finished(config.dir)
    print(comparison.markdown_table(result.rows))
    print(
        f"  done in {time.perf_counter() - tic:.0f} s; wrote {config.dir}/comparison.md, comparison.json and "
        "the figures",
        file=sys.stderr,
    )
    return 0
