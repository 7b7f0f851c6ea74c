"""The tree passes its static checks: ruff (lint and format), the layer contract (import-linter)
and the type checker (mypy), each with the configuration in pyproject.toml; and the code's docstrings
and comments state no timing (measurements belong in docs/performance.md)."""

import ast
import io
import re
import shutil
import subprocess
import sys
import tokenize
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def _tool(name: str) -> str:
    path = BIN / name
    found = str(path) if path.exists() else shutil.which(name)
    if found is None:
        pytest.fail(f"{name} is not installed: install the test extras (pip install -e '.[test]')")
    return found


@pytest.mark.parametrize(
    "command",
    [["ruff", "check", "."], ["ruff", "format", "--check", "."], ["lint-imports"], ["mypy"]],
    ids=["ruff-check", "ruff-format", "import-layers", "mypy"],
)
def test_static_check_passes(command):
    run = subprocess.run([_tool(command[0]), *command[1:]], cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, f"{' '.join(command)} failed:\n{run.stdout}\n{run.stderr}"


# A measured time or speed-up, in the wordings the code's docstrings and comments once used for one
# ("0.60 s instead of 1.49 s", "1.44 s against 1.53 s", "3.3× faster", "1.8x as fast", "ran at 0.92x
# the throughput", "ran in 1.74 s", "a fifth of the compiled loop's time", "timed in turn").
TIMING = re.compile(
    r"\d s,? (instead of|against) \d"
    r"|\d ?[x×] (faster|slower|less|more|as fast|the speed|the throughput)"
    r"|\b(ran|took) (in |at )?(about )?\d"
    r"|\bcompiles? in \d|\d s compile"
    r"|\b(third|fifth|quarter|tenth) of (its|the) [^.]{0,40}\btime\b"
    r"|\d ?ms (a|per|each) |\btimed in turn\b|\bspeed-?ups?\b",
    re.IGNORECASE,
)


def _docstrings_and_comments(path: Path):
    """``(line, text)`` of each comment and each string statement (docstrings) of the file at ``path``,
    the text's whitespace runs made single spaces so that a wording that wraps a line still matches."""
    source = path.read_text(encoding="utf-8")
    for token in tokenize.generate_tokens(io.StringIO(source).readline):
        if token.type == tokenize.COMMENT:
            yield token.start[0], token.string
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant) and isinstance(node.value.value, str):
            yield node.lineno, " ".join(node.value.value.split())


def test_no_timing_in_docstrings_or_comments():
    found = [
        f"{path.relative_to(ROOT)}:{line}: {text[max(0, match.start() - 30) : match.end() + 10]!r}"
        for path in sorted((ROOT / "jaxquad").rglob("*.py"))
        for line, text in _docstrings_and_comments(path)
        for match in TIMING.finditer(text)
    ]
    assert not found, "a timing in the code (it belongs in docs/performance.md):\n" + "\n".join(found)
