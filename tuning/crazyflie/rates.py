"""The Crazyflie study's gains flown at three position-loop rates: what gains tuned with both loops at
500 Hz lose at the firmware's rates (position 100 Hz, attitude 500 Hz) and at a position loop ten times
slower still (10 Hz), and what tuning at those rates gains back.

Four sets of gains, each flown at each rate (the attitude loop at 500 Hz throughout) on the study's 64
held-out validation samples (the validation runs of ``jaxquad tune``: ``tune.validation``'s samples and
seed, 30 s at 1 ms, the flown law), in float32:

* ``default``: the preset's gains;
* ``single-rate``: ``tuning/results/crazyflie-single-rate/gains.toml`` (tuned at 500/500 Hz);
* ``multi-rate``: ``tuning/results/crazyflie/gains.toml`` (tuned at the firmware's 100/500 Hz);
* ``position-10hz``: ``tuning/results/crazyflie-position-10hz/gains.toml`` (tuned at 10/500 Hz).

Writes ``OUT/rates.json`` (each cell's means over the samples that did not diverge, ``tune.mean_metrics``,
and its diverged count) and ``OUT/rates.md`` (the table that docs/vehicles.md quotes). A cell flown at
the rate its gains were tuned at is the tuning run's own validation (``report.json``), which the
script checks it reproduces.

    python tuning/crazyflie/rates.py [--out tuning/results/crazyflie-rates]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
GAINS = {
    "default": None,
    "single-rate": "tuning/results/crazyflie-single-rate/gains.toml",
    "multi-rate": "tuning/results/crazyflie/gains.toml",
    "position-10hz": "tuning/results/crazyflie-position-10hz/gains.toml",
}
TUNED_AT = {"single-rate": 500.0, "multi-rate": 100.0, "position-10hz": 10.0}  # position rate [Hz] of each tuning
RATES = {"500/500": 500.0, "100/500": 100.0, "10/500": 10.0}  # label -> integration.rates.position [Hz]
SHOWN = (
    ("pos_rms", "position RMS, whole run [m]", "{:.5f}"),
    ("pos_rms_window", "position RMS, final 10 s [m]", "{:.5f}"),
    ("att_rms_window_deg", "attitude RMS, final 10 s [deg]", "{:.3f}"),
    ("rate_peak", "peak body rate [rad/s]", "{:.3f}"),
    ("diverged", "diverged of 64", "{:d}"),
)


def cell(gains: str | None, position_rate: float) -> dict:
    """The validation means of ``gains`` flown with the position loop at ``position_rate`` [Hz]."""
    import jax.numpy as jnp

    from jaxquad.app import study_dir
    from jaxquad.config import scenario as scenario_lib
    from jaxquad.config import study_plan, tune_plan
    from jaxquad.studies import statistics
    from jaxquad.studies import tuning as tune

    files = ["crazyflie", str(ROOT / "tuning/crazyflie/tune.toml")] + ([str(ROOT / gains)] if gains else [])
    loaded = scenario_lib.load(files, [f"integration.rates.position={position_rate}"])
    validation = tune_plan.validation_scenario(loaded)
    study = study_dir.run(study_plan.plan(validation, jnp.float32), figures=False)
    return tune.mean_metrics(statistics.batched_metrics(study.columns))


def table(cells: dict) -> str:
    """The markdown table of ``cells`` ({gains: {rates: metrics}})."""
    header = "| gains | rates [Hz] | " + " | ".join(label for _, label, _ in SHOWN) + " |"
    lines = [header, "|" + "---|" * (len(SHOWN) + 2)]
    for gains, by_rate in cells.items():
        for rates, metrics in by_rate.items():
            values = [fmt.format(int(metrics[k]) if k == "diverged" else metrics[k]) for k, _, fmt in SHOWN]
            lines.append(f"| {gains} | {rates} | " + " | ".join(values) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "tuning/results/crazyflie-rates")
    args = parser.parse_args(argv)
    from jaxquad.app import io
    from jaxquad.sim import xla_flags

    xla_flags.configure()
    cells: dict = {}
    total, tic = len(GAINS) * len(RATES), time.perf_counter()
    for gains, path in GAINS.items():
        cells[gains] = {}
        for label, rate in RATES.items():
            done, elapsed = sum(map(len, cells.values())), time.perf_counter() - tic
            eta = f", ETA {elapsed / done * (total - done):.0f} s" if done else ""
            print(f"[rates] {done + 1}/{total}: {gains} gains at {label} Hz ({elapsed:.0f} s{eta})", file=sys.stderr)
            cells[gains][label] = cell(path, rate)
    for gains, rate in TUNED_AT.items():  # the tuning run's own validation, reproduced
        report = json.loads((ROOT / GAINS[gains]).with_name("report.json").read_text())
        own = report["validation"]["tuned_flown"]
        label = next(k for k, v in RATES.items() if v == rate)
        for name in ("pos_rms", "pos_rms_window"):
            if abs(cells[gains][label][name] - own[name]) > 1e-6 * own[name]:
                print(
                    f"rates.py: error: {gains} gains at {label} Hz: {name} = {cells[gains][label][name]:.7g}, "
                    f"but their tuning run's validation (report.json) gave {own[name]:.7g}",
                    file=sys.stderr,
                )
                return 1
    args.out.mkdir(parents=True, exist_ok=True)
    io.write_json(args.out / "rates.json", {"gains": GAINS, "rates": RATES, "cells": cells})
    markdown = table(cells)
    with io.atomic_path(args.out / "rates.md") as path:
        Path(path).write_text(markdown)
    print(markdown)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
