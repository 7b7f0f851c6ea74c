"""The throughput benchmark's ratios and table take what ran and say what did not."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import throughput

PLAN = throughput.MODES["quick"]


def _result(entry: str, rate: float, batch: int = 4096) -> dict:
    return {"entry": entry, "batch": batch, "steps": 10, "devices": 2, "dtype": "float32", "sample_steps_per_s": rate}


def test_ratios_divide_jaxquad_by_each_entry_that_ran():
    results = [
        _result("jaxquad continuous", 1e5),
        _result("jaxquad sampled", 4e5),
        _result("ceiling every stage", 1e6),
        _result("ceiling held", 8e6),
        {"entry": "crazyflow", "batch": 4096, "error": "worker exited with status 1"},
        _result("numpy", 2e4),
    ]
    ratios = throughput.ratios(results)[4096]
    assert ratios == {
        "jaxquad continuous / ceiling every stage": 0.1,
        "jaxquad sampled / ceiling held": 0.05,
        "jaxquad continuous / numpy": 5.0,
    }
    text = throughput.table(results, PLAN)
    assert "crazyflow              4096  not run: worker exited with status 1" in text
    assert "crazyflow" not in text.split("ratios at batch 4096:")[1]


def test_ratios_are_per_batch():
    results = [_result("jaxquad continuous", 1e5, 4096), _result("numpy", 1e4, 16384)]
    assert throughput.ratios(results) == {4096: {}, 16384: {}}
