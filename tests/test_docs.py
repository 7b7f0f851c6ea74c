"""The committed documentation agrees with the code: the scenario-file reference is the one the schema
generates, docs/equations.md's initial errors of the default scenario are the ones it starts with, and
docs/library.md's layout table names every module."""

import re
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

from jaxquad.config import reference
from jaxquad.math import quaternion as quat

DOCS = Path(__file__).resolve().parents[1] / "docs"


def test_committed_scenario_reference_is_current():
    committed = (DOCS / "scenario-reference.md").read_text()
    assert committed == reference.markdown(), (
        "docs/scenario-reference.md is not the reference the schema generates: run "
        "`python -m jaxquad.config.reference > docs/scenario-reference.md`"
    )


def test_scenario_reference_keys_do_not_wrap():
    """Every key of a table is code that does not wrap (the site's theme breaks plain code mid-word)."""
    rows = [line for line in reference.markdown().splitlines() if line.startswith("| ") and "---" not in line]
    keys = [row.split(" | ")[0].removeprefix("| ") for row in rows]
    headers = {"key", "parameter", "kind"}
    named = [key for key in keys if key not in headers and not key.startswith("`")]  # distribution kinds: `uniform`
    assert named and all(key.startswith('<code style="white-space: nowrap">') for key in named)


def test_initial_errors_of_the_default_scenario(paper_setup):
    """docs/equations.md, "Reference numbers": 5.59 m to p_d(0), a 100° rotation that is 92.9° from Q_d(0)."""
    setup = paper_setup
    state = setup.controller.init(setup.gains)
    _, _, diagnostics = setup.controller.step(setup.gains, state, setup.x0, setup.reference, jnp.asarray(0.0))
    position_error = np.linalg.norm(np.asarray((setup.x0.pos - diagnostics.pos_des).stack()))
    attitude_error = quat.angle(quat.multiply(quat.conjugate(diagnostics.quat_des), setup.x0.quat))
    assert position_error == pytest.approx(5.59, abs=0.01)
    assert np.degrees(float(quat.angle(setup.x0.quat))) == pytest.approx(100.0, abs=1e-9)
    assert np.degrees(float(attitude_error)) == pytest.approx(92.9, abs=0.05)


def test_library_layout_names_every_module():
    """docs/library.md's "Project layout" table names every module and package of jaxquad/ (``ls jaxquad/*``)."""
    text = (DOCS / "library.md").read_text()
    table = text[text.index("## Project layout") :]
    named = {name.removesuffix(".py").removesuffix("/") for name in re.findall(r"`([\w./*]+)`", table)}
    package = DOCS.parent / "jaxquad"
    modules = {p.stem for p in package.rglob("*.py") if p.stem not in ("__init__", "__main__")}
    packages = {p.parent.name for p in package.rglob("__init__.py") if p.parent != package}
    assert modules | packages <= named, sorted((modules | packages) - named)
