"""End-to-end: `jaxquad simulate` writes its summary, trajectory and figures."""

import json
import subprocess
import sys

import numpy as np


def test_simulate_writes_summary_trajectory_and_figures(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "jaxquad.app.cli",
            "simulate",
            "--x64",
            "--out",
            str(out),
            "--set",
            "integration.duration=4",
            "--set",
            "metrics.window=2",
            "--set",
            "metrics.settle_time=2",
            "--set",
            "output.log_every=10",
        ],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stderr
    assert "ETA" in proc.stderr and "compiled in" in proc.stderr
    assert "pos_rms_window" in proc.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["dtype"] == "float64"
    assert summary["metrics"]["diverged"] is False
    assert summary["config"]["integration"]["duration"] == 4
    traj = np.load(out / "trajectory.npz")
    assert traj["t"].shape == (400,) and traj["pos"].shape == (400, 3) and traj["quat"].shape == (400, 4)
    np.testing.assert_allclose(traj["t"][1] - traj["t"][0], 0.01)
    err = traj["pos"] - traj["pos_des"]
    np.testing.assert_allclose(summary["metrics"]["pos_rms"], np.sqrt(np.mean(np.sum(err**2, axis=1))), rtol=0.05)
    for name in ("tracking.png", "errors.png", "inputs.png", "adaptation.png"):
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    assert not list(out.glob(".*"))  # no temporary files left behind
