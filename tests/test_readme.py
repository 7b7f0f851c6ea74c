"""The README as a new user meets it: its runnable commands work on a clean copy of the repository,
no command writes outside ``runs/`` by default, and every relative link of the Markdown resolves.

A clean copy is HEAD with the working tree's changes: every file that git tracks or would add
(``git ls-files --cached --others --exclude-standard``), nothing that it ignores (no ``runs/``,
``build/`` or ``.venv/``), made a repository of its own with one commit so that ``git status``
shows what a command changed. The commands run with this repository's ``.venv`` and import the
copy's package (``PYTHONPATH``).
"""

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from cli_helpers import TUNING

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent  # the .venv's executables, for the README's ``.venv/bin/...``
RUNNABLE = re.compile(r"<!-- runnable(?: with: (?P<extra>[^\n]*?))? -->\n```(?:bash|sh)\n(?P<body>.*?)```", re.DOTALL)
FENCE = re.compile(r"^```.*?^```", re.DOTALL | re.MULTILINE)
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")

# The pages that the site build generates (docs/hooks.py ``on_files``), as paths under docs/: the
# README as the index, the API reference (its index and one page per layer of hooks.API) and the
# notebooks (the executed copies of notebooks/*.ipynb).
LAYERS = ("app", "config", "studies", "sim", "controllers", "plant", "trajectories", "math")
NOTEBOOKS = ("paper_reproduction.ipynb", "monte_carlo.ipynb", "gain_tuning.ipynb")
GENERATED = {
    "index.md",
    "api/index.md",
    *(f"api/{layer}.md" for layer in LAYERS),
    *(f"notebooks/{name}" for name in NOTEBOOKS),
}


def _git(*args, cwd=ROOT) -> str:
    return subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, check=True).stdout


def _committed() -> list:
    """The files a commit of the working tree holds: those git tracks or would add, that exist
    (a tracked file deleted in the working tree is listed too)."""
    names = _git("ls-files", "-z", "--cached", "--others", "--exclude-standard").split("\0")
    return [name for name in names if name and (ROOT / name).is_file()]


def clean_copy(dest: Path) -> Path:
    """A clean copy of the repository in ``dest`` (module docstring)."""
    for name in _committed():
        (dest / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / name, dest / name)
    identity = ["-c", "user.name=jaxquad", "-c", "user.email=jaxquad@example.org", "-c", "commit.gpgsign=false"]
    _git("init", "-q", cwd=dest)
    _git("add", "-A", "--force", cwd=dest)  # as listed: a tracked file that .gitignore matches too
    _git(*identity, "commit", "-q", "-m", "clean copy", cwd=dest)
    return dest


def _run(command: list, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(cwd), "PYTHONDONTWRITEBYTECODE": "1"}  # no __pycache__ in the copy
    return subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=600)


def _changed_outside_runs(copy: Path) -> list:
    """``git status --porcelain`` lines of the copy, ignored files included, outside ``runs/``."""
    lines = _git("status", "--porcelain", "--ignored", "--untracked-files=all", cwd=copy).splitlines()
    return [line for line in lines if not line[3:].startswith("runs/")]


def runnable_commands(readme: str) -> list:
    """The commands of the README's runnable blocks, in order, as argument lists: ``.venv/bin/X``
    becomes this environment's X, and a ``jaxquad`` command gets the block's ``with:`` arguments."""
    commands = []
    for block in RUNNABLE.finditer(readme):
        extra = shlex.split(block["extra"] or "")
        for line in block["body"].replace("\\\n", " ").splitlines():
            words = shlex.split(line, comments=True)
            if not words:
                continue
            if words[0].startswith(".venv/bin/"):
                words[0] = str(BIN / words[0].removeprefix(".venv/bin/"))
            commands.append(words + (extra if Path(words[0]).name == "jaxquad" else []))
    return commands


def test_runnable_blocks_are_found():
    """The marker's pattern finds the blocks it should (the README test is not vacuous)."""
    text = (
        "<!-- runnable with: --set a=1 -->\n```bash\n.venv/bin/jaxquad simulate \\\n    --out x  # c\n```\n"
        "```bash\n.venv/bin/jaxquad tune\n```\n<!-- runnable -->\n```bash\n.venv/bin/python -V\n```\n"
    )
    found = runnable_commands(text)
    assert found == [[str(BIN / "jaxquad"), "simulate", "--out", "x", "--set", "a=1"], [str(BIN / "python"), "-V"]]
    readme = (ROOT / "README.md").read_text()
    markers = re.findall(r"<!-- runnable[^\n]*-->\n```", readme)
    assert len(list(RUNNABLE.finditer(readme))) == len(markers) >= 4
    assert {c[1] for c in runnable_commands(readme)} >= {"simulate", "montecarlo"}


def test_readme_commands_on_a_clean_copy(tmp_path):
    """Every runnable command of the README exits with status 0, in order, on a clean copy, and
    changes nothing outside ``runs/``."""
    copy = clean_copy(tmp_path)
    commands = runnable_commands((copy / "README.md").read_text())
    for command in commands:
        done = _run(command, copy)
        assert done.returncode == 0, f"{shlex.join(command)}: exit status {done.returncode}\n{done.stderr[-2000:]}"
    assert _changed_outside_runs(copy) == []
    assert (copy / "runs").is_dir()


def test_tuning_command_writes_under_runs(tmp_path):
    """The README's tuning command (``jaxquad tune --config tuning/paper/tune.toml``), with tiny
    settings, runs on a clean copy and changes nothing outside ``runs/``, which git ignores."""
    copy = clean_copy(tmp_path)
    tiny = [*TUNING, "--set", "tune.iterations=2", "--set", "tune.validate_every=1"]
    done = _run([str(BIN / "jaxquad"), "tune", "--config", "tuning/paper/tune.toml", *tiny], copy)
    assert done.returncode == 0, done.stderr[-2000:]
    assert (copy / "runs/tuning/paper/gains.toml").is_file()
    assert _changed_outside_runs(copy) == []
    assert _git("check-ignore", "runs/tuning/paper/gains.toml", cwd=copy).strip() == "runs/tuning/paper/gains.toml"


def test_no_default_output_in_committed_files():
    """Every default output directory (the commands' defaults, the library scenarios' and the tuning
    studies' ``dir``) lies under ``runs/``; the committed results are refused as an output, without
    offering to delete them."""
    from jaxquad.app import run_dir
    from jaxquad.config import files

    studies = sorted(ROOT.glob("tuning/**/*.toml")) + sorted(ROOT.glob("jaxquad/config/scenarios/*.toml"))
    given = [m for p in studies for m in re.findall(r'^dir = "([^"]*)"', p.read_text(), re.MULTILINE)]
    assert len(given) >= 8
    for path in [*files.OUTPUT_DIRS.values(), *given]:
        assert path.startswith("runs/"), path
    with pytest.raises(run_dir.RunDirError) as refused:
        run_dir.check(ROOT / "tuning/results/paper", "--out", "tune", overwrite=True)
    assert "git tracks" in str(refused.value) and "--out" in str(refused.value)
    assert "--overwrite" not in str(refused.value)


def test_regenerate_publishes_what_git_keeps(tmp_path):
    """``tuning/regenerate.py`` replaces a result directory with the staged run's files, less those
    that .gitignore leaves out (checkpoints, validation studies)."""
    copy = clean_copy(tmp_path)
    staged = copy / "runs/regenerate/paper"
    (staged / "validation").mkdir(parents=True)
    for name, text in [("gains.toml", "# new\n"), ("checkpoint.npz", "x"), ("validation/run.json", "{}")]:
        (staged / name).write_text(text)
    done = _run([str(BIN / "python"), "-c", "import sys; sys.path.insert(0, 'tuning'); import regenerate; "
                 "print(*regenerate.publish('paper'))"], copy)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["tuning/results/paper/gains.toml"]
    assert sorted(p.name for p in (copy / "tuning/results/paper").iterdir()) == ["gains.toml"]
    status = {line[3:] for line in _git("status", "--porcelain", "--untracked-files=all", cwd=copy).splitlines()}
    assert "tuning/results/paper/gains.toml" in status and "tuning/results/paper/checkpoint.npz" not in status


def _links(path: Path) -> list:
    """The relative links of a Markdown file outside its code blocks, without their anchors."""
    text = FENCE.sub("", path.read_text())
    targets = [t for t in LINK.findall(text) if not re.match(r"[a-z]+:|#", t)]
    return [t.split("#")[0] for t in targets]


def test_generated_pages_are_those_of_the_site():
    """GENERATED is what mkdocs.yml's nav shows beyond the committed pages of docs/, and its layers
    and notebooks are those of docs/hooks.py and notebooks/."""
    nav = yaml.safe_load((ROOT / "mkdocs.yml").read_text())["nav"]

    def pages(entry):
        if isinstance(entry, str):
            return [entry]
        if isinstance(entry, list):
            return [p for item in entry for p in pages(item)]
        return [p for value in entry.values() for p in pages(value)]

    committed = {name.removeprefix("docs/") for name in _committed() if name.startswith("docs/")}
    assert set(pages(nav)) - committed == GENERATED
    hooks = (ROOT / "docs/hooks.py").read_text()
    assert re.findall(r'^    "(\w+)": \(', hooks, re.MULTILINE) == list(LAYERS)
    assert {p.name for p in (ROOT / "notebooks").glob("*.ipynb")} == set(NOTEBOOKS)


@pytest.mark.parametrize("page", ["README.md", *sorted(p.name for p in (ROOT / "docs").glob("*.md"))])
def test_relative_links_resolve(page):
    """Each relative link of README.md and docs/*.md names a committed file, a folder holding one, or
    a page of GENERATED (README.md's links into docs/ as the site's index, docs/X.md's relative to docs/)."""
    path = ROOT / page if page == "README.md" else ROOT / "docs" / page
    committed = set(_committed())
    folders = {str(parent) for name in committed for parent in Path(name).parents}
    broken = []
    for target in _links(path):
        resolved = os.path.normpath(path.parent.relative_to(ROOT) / target)
        in_site = resolved.removeprefix("docs/") if resolved.startswith("docs/") else None
        if resolved not in committed | folders and in_site not in GENERATED:
            broken.append(target)
    assert broken == []
