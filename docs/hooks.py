"""Pages of the documentation site that are made when it is built (mkdocs.yml ``hooks``).

* ``index.md``: the README, its links into ``docs/`` made relative to the site.
* ``api/<layer>.md``: the API reference, one page per layer, from the module table ``API`` below;
  a module of the package missing from it, or listed but gone, is a warning (an error under
  ``mkdocs build --strict``). A module's names that it imports and re-exports (in its ``__all__``)
  are shown only where they are defined.
* ``tuning/results/**.png``: the result figures that the README or a page links to, published at
  the same path.
* ``notebooks/*.ipynb``: the notebooks as executed by ``tests/test_notebooks.py``, which writes
  them to ``build/notebooks/``. A notebook that was not executed, or was edited since, is a warning
  and the site shows its stored copy, without outputs.

The Markdown links to committed files outside ``docs/`` (right on a code host) become links to the
site's pages for them (``SITE_LINKS``): a result figure, a notebook, a module's source (its API page).
The scenario-file reference ``docs/scenario-reference.md`` is committed, generated from the schema by
``python -m jaxquad.config.reference``; ``tests/test_docs.py`` checks that it is current.
"""

import ast
import json
import re
from pathlib import Path

from mkdocs.plugins import event_priority, get_plugin_logger
from mkdocs.structure.files import File, Files

log = get_plugin_logger("jaxquad-docs")

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ROOT / "notebooks"
EXECUTED_NOTEBOOKS = ROOT / "build" / "notebooks"  # written by tests/test_notebooks.py

# The API reference: layer -> (what it holds, its modules in reading order; empty: the layer is one module).
API = {
    "app": (
        "The command line, result directories, resuming and figures.",
        [
            "cli",
            "commands.simulate",
            "commands.montecarlo",
            "commands.compare",
            "commands.tune",
            "commands.worst_case",
            "run_dir",
            "settings_diff",
            "study_dir",
            "comparison",
            "tune_study",
            "tune_warnings",
            "worst_case_study",
            "worst_case_figures",
            "minimax_study",
            "failures",
            "memory",
            "progress",
            "compile_cache",
            "exported",
            "io",
            "plotting",
        ],
    ),
    "config": (
        "Scenario files to typed set-ups, dispersions and tuning problems.",
        [
            "scenario",
            "files",
            "limits",
            "validate",
            "typed",
            "identity",
            "build",
            "lookup",
            "keys",
            "shown",
            "precision",
            "schema",
            "sections",
            "kinds",
            "montecarlo_sections",
            "tune_sections",
            "reference",
            "laws",
            "gain_keys",
            "dispersion",
            "study_plan",
            "compare_plan",
            "tune_plan",
            "derived",
            "surrogate",
            "worst_case_sections",
            "worst_case_plan",
        ],
    ),
    "studies": (
        "Batched studies: typed objects in, results out.",
        [
            "sampling",
            "seeds",
            "montecarlo",
            "statistics",
            "compare",
            "tuning.problem",
            "tuning.bounds",
            "tuning.objective",
            "tuning.gradient",
            "tuning.optimizer",
            "tuning.candidates",
            "tuning.method",
            "tuning.descent",
            "tuning.line_search",
            "tuning.population",
            "tuning.hybrid",
            "tuning.diagnostics",
            "tuning.checkpoint",
            "tuning.loop",
            "tuning.errors",
            "worst_case.box",
            "worst_case.problem",
            "worst_case.settings",
            "worst_case.methods",
            "minimax",
        ],
    ),
    "sim": (
        "The closed loop over time and its metrics.",
        [
            "rollout",
            "config",
            "closed_loop",
            "open_loop",
            "time_loop",
            "simulator",
            "blocks",
            "integrators",
            "metrics",
            "setup",
            "xla_flags",
        ],
    ),
    "controllers": (
        "The control laws and their gains.",
        [
            "base",
            "gain_spec",
            "gains",
            "thrust_vector",
            "feedforward",
            "attitude_rates",
            "qabc_gains",
            "qabc",
            "qasmc_gains",
            "qasmc",
            "outer_loop",
            "cascade",
            "euler_fts_gains",
            "euler_fts",
            "se3_gains",
            "se3",
            "pid_gains",
            "pid",
        ],
    ),
    "plant": (
        "The vehicle and what the controller does not know about it.",
        ["vehicle", "dynamics", "rotors", "signals", "truth_model", "disturbances", "sensors"],
    ),
    "trajectories": ("Reference trajectories p_d(t), psi_d(t) with exact derivatives.", []),
    "math": (
        "Component-form vectors and quaternions, Euler angles, smooth surrogates, float32 vector functions.",
        ["vector", "quaternion", "euler", "smooth", "elementary"],
    ),
}


def _modules(layer: str) -> list:
    """The dotted names of a layer's modules (a layer that is one module: that module)."""
    return [f"jaxquad.{layer}.{name}" for name in API[layer][1]] or [f"jaxquad.{layer}"]


def _package_modules() -> set:
    """The dotted names of the package's modules, read from the source tree."""
    paths = (ROOT / "jaxquad").rglob("*.py")
    names = {".".join(p.relative_to(ROOT).with_suffix("").parts) for p in paths}
    return {n for n in names if not n.endswith(("__init__", "__main__"))}


def _own_exports(module: str):
    """The names of ``module``'s ``__all__`` that it defines itself, or None where it exports nothing
    that it imports (``__all__`` absent, or all its own)."""
    path = ROOT.joinpath(*module.split("."))
    source = path / "__init__.py" if path.is_dir() else path.with_suffix(".py")
    body = ast.parse(source.read_text()).body
    imports = (node for node in body if isinstance(node, (ast.Import, ast.ImportFrom)))
    imported = {alias.asname or alias.name.split(".")[0] for node in imports for alias in node.names}
    exports = [
        ast.literal_eval(node.value)
        for node in body
        if isinstance(node, ast.Assign) and any(getattr(target, "id", None) == "__all__" for target in node.targets)
    ]
    if not exports or not imported.intersection(exports[0]):
        return None
    return [name for name in exports[0] if name not in imported]


def _api_entry(module: str) -> str:
    """The mkdocstrings block of ``module``: its own members only (``_own_exports``)."""
    own = _own_exports(module)
    return f"::: {module}\n" if own is None else f"::: {module}\n    options:\n      members: {json.dumps(own)}\n"


def _api_pages(config) -> list:
    listed = {module for layer in API for module in _modules(layer)}
    for module in sorted(_package_modules() - listed):
        log.warning(f"module {module} is not in the API reference: add it to API in docs/hooks.py")
    for module in sorted(listed - _package_modules()):
        log.warning(f"module {module} in the API reference (API in docs/hooks.py) does not exist")
    index = ["# API reference", "", "Generated from the docstrings, one page per layer, top to bottom.", ""]
    index += [f"- [`jaxquad.{layer}`]({layer}.md): {about}" for layer, (about, _) in API.items()]
    pages = [File.generated(config, "api/index.md", content="\n".join(index) + "\n")]
    for layer, (about, _) in API.items():
        body = [f"# `jaxquad.{layer}`", "", about, ""] + [_api_entry(module) for module in _modules(layer)]
        pages.append(File.generated(config, f"api/{layer}.md", content="\n".join(body)))
    return pages


def _cell_sources(path: Path) -> list:
    cells = json.loads(path.read_text())["cells"]
    return [(c["cell_type"], "".join(c["source"])) for c in cells]


def _notebook_page(config, stored: Path) -> File:
    """The executed copy of a stored notebook if it is current, else the stored one and a warning."""
    executed = EXECUTED_NOTEBOOKS / stored.name
    fallback = f"showing {stored.relative_to(ROOT)} without outputs"
    rerun = "run `python -m pytest tests/test_notebooks.py` before building the site"
    shown = stored
    if not executed.exists():
        log.warning(f"{executed.relative_to(ROOT)} does not exist: {fallback}; {rerun}")
    elif _cell_sources(executed) != _cell_sources(stored):
        log.warning(f"{executed.relative_to(ROOT)} is older than {stored.relative_to(ROOT)}: {fallback}; {rerun}")
    else:
        shown = executed
    # A File with a source folder, not File.generated: mkdocs-jupyter reads the notebook from its path.
    source_folder = shown.parents[1]  # build/ or the repository root: both hold notebooks/<name>
    return File(f"notebooks/{shown.name}", str(source_folder), config.site_dir, config.use_directory_urls)


RESULT_FIGURE_LINK = re.compile(r"\]\((?:\.\./)?(tuning/results/[^)\s]+\.png)\)")


def _result_figures(config) -> list:
    """The figures under tuning/results/ that the README or a page of docs/ links to."""
    texts = [(ROOT / "README.md").read_text()] + [page.read_text() for page in (ROOT / "docs").glob("*.md")]
    linked = sorted({match for text in texts for match in RESULT_FIGURE_LINK.findall(text)})
    missing = [path for path in linked if not (ROOT / path).is_file()]
    for path in missing:
        log.warning(f"{path} is linked from the documentation but does not exist")
    return [File(path, str(ROOT), config.site_dir, config.use_directory_urls) for path in linked if path not in missing]


# A link to a committed file outside docs/, as a page of docs/ writes it -> the site's page for it.
SITE_LINKS = [
    (re.compile(r"\]\(\.\./(tuning/results/|notebooks/)"), r"](\1"),  # published at the same path
    (re.compile(r"\]\(\.\./jaxquad/\)"), "](api/index.md)"),
    (re.compile(r"\]\(\.\./jaxquad/(\w+)(?:/|\.py)\)"), r"](api/\1.md)"),  # a layer's source: its API page
]


def _site_links(markdown: str) -> str:
    """``markdown``'s links to committed files outside docs/ (``SITE_LINKS``) as links within the site."""
    for pattern, replacement in SITE_LINKS:
        markdown = pattern.sub(replacement, markdown)
    return markdown


def on_page_markdown(markdown: str, page, config, files) -> str:
    """A page's links to committed files outside docs/, written for a code host, made site pages."""
    return _site_links(markdown)


def _readme_as_index(config) -> File:
    """The README as the site's index: its links into docs/ and outside it, as if written from docs/."""
    readme = (ROOT / "README.md").read_text()
    as_from_docs = re.sub(r"\]\((?!docs/|https?:|#)", "](../", readme).replace("](docs/", "](")
    return File.generated(config, "index.md", content=as_from_docs)


@event_priority(100)  # before mkdocs-jupyter's on_files, which takes the notebooks
def on_files(files: Files, config) -> Files:
    pages = [_readme_as_index(config)]
    pages += _api_pages(config)
    pages += _result_figures(config)
    pages += [_notebook_page(config, stored) for stored in sorted(NOTEBOOKS.glob("*.ipynb"))]
    for page in pages:
        files.append(page)
    return files
