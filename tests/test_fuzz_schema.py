"""Property-based fuzz of the scenario schema: every input is a valid scenario or one line of ScenarioError.

The inputs are drawn from the schema itself (``jaxquad.config.schema``), so that they follow every new
key: each key of each section and of each kind of a kinded section, alone or with others of its
section, with values accepted at and near its bounds and values it refuses (another type, NaN, ±inf,
out of range, another length, a table for a value and a value for a table, very long strings and
lists, huge integers), unknown keys and kinds, and tables nested up to 3000 deep. They reach a
scenario three ways: as a dict laid over the default scenario (``files.overlay``, then
``validate``); as a TOML file (``--config`` or ``--gains``) or as ``--set`` overrides, well formed
or not, given to ``jaxquad simulate`` through the checks it makes before it imports JAX
(``_check_output``, ``_scenario_and_precision``); and, for a scenario accepted, through
``scenario.build`` in float64 and float32. The property: each gives a valid scenario (the one
given, where it was given whole) or raises ScenarioError whose message is one line, of at most 300
characters besides the schema's own text of what is accepted, that begins with what it is about: a
key given or one of the schema's (``<dotted key> = ``, ``<dotted key> (in --set)``) or the option
(``--set``, ``--config``, ``--gains``). Any other exception is an error of the project.

CI runs 300 examples of each property, derandomized (the default profile "ci" of
``tests/conftest.py``; about 20 s). The long run draws 10 000 at random (about 10 minutes):

    HYPOTHESIS_PROFILE=long .venv/bin/python -m pytest -n 0 -p no:cacheprovider tests/test_fuzz_schema.py
"""

import json
import math
import re
import tomllib

import jax.numpy as jnp
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jaxquad.app import cli, run_dir
from jaxquad.app.commands import simulate
from jaxquad.config import files, scenario
from jaxquad.config.schema import KINDED, SECTIONS

BUILT_SHARE = 2  # the build property draws 1/BUILT_SHARE of the examples (a build in two dtypes: ~60 ms)

# Every key of the schema: (section, kind or None, name, Key).
LEAVES = [(path, None, name, key) for path, keys in SECTIONS.items() for name, key in keys.items()] + [
    (path, kind, name, key)
    for path, kinds in KINDED.items()
    for kind, keys in kinds.items()
    for name, key in keys.items()
]
# Every table of the schema ("" is the top level) and every dotted key: what a message may name.
TABLES = sorted({".".join(p.split(".")[:i]) for p in [*SECTIONS, *KINDED] for i in range(p.count(".") + 2)})
SCHEMA_KEYS = {f"{path}.{name}" if path else name for path, _, name, _ in LEAVES} | {f"{p}.kind" for p in KINDED}


def _table_keys(table: str) -> set:
    """The names a table of the schema accepts: its keys (of any kind) and the tables inside it."""
    inside = {t.rpartition(".")[2] for t in TABLES if t and t.rpartition(".")[0] == table}
    return {name for path, _, name, _ in LEAVES if path == table} | inside | {"kind"}


# The longest text of what the schema accepts: a key's (Key.accepted) or a table's keys ([tune]'s).
ACCEPTED_MAX = max([len(key.accepted()) for *_, key in LEAVES] + [len(", ".join(_table_keys(t))) for t in TABLES])
MESSAGE_MAX = 300 + ACCEPTED_MAX  # characters of a ScenarioError's message: 300, and what is accepted
HUGE_INTS = (2**31, 2**32 - 1, 2**32, 2**32 + 1, 2**53 + 1, 2**63 - 1, 2**63, 2**64, -(2**63) - 1, 10**400)
SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def _dotted(path: str, name: str) -> str:
    return f"{path}.{name}" if path else name


def _at(path: str, value) -> dict:
    """``{a: {b: value}}`` of the dotted ``path`` "a.b"."""
    for part in reversed(path.split(".")):
        value = {part: value}
    return value


def _put(path: str, name: str, value) -> dict:
    """``{name: value}`` in the table at the dotted ``path`` ("" is the top level)."""
    return _at(path, {name: value}) if path else {name: value}


# ----------------------------------------------------------------------------- values


def _toml_values(max_leaves: int = 6):
    """Any value a TOML file can hold: numbers of every size, NaN, ±inf, strings, dates, lists, tables."""
    scalars = st.one_of(
        st.booleans(),
        st.integers(),
        st.sampled_from(HUGE_INTS + tuple(-n for n in HUGE_INTS)),
        st.floats(),
        st.text(max_size=12),
        st.dates(),
        st.datetimes(),
        st.times(),
        st.integers(300, 100_000).map(lambda n: "s" * n),  # a very long string
    )
    return st.recursive(scalars, _containers, max_leaves=max_leaves)


def _containers(inner):
    """Arrays and tables of ``inner`` (a named function: hypothesis reads a lambda's source to check
    that it recurses, and misreads it here)."""
    return st.lists(inner, max_size=5) | st.dictionaries(_names(), inner, max_size=3)


def _names():
    """Names of keys and tables: near misses of the schema's, and any text (control characters too)."""
    known = sorted({name for _, _, name, _ in LEAVES} | {p.split(".")[-1] for p in TABLES if p})
    return st.one_of(
        st.sampled_from(known),
        st.sampled_from(known).map(str.upper),
        st.sampled_from(known).map(lambda n: n + "_"),
        st.text(min_size=1, max_size=10),
        st.integers(200, 5000).map(lambda n: "k" * n),
    )


def _number(key, valid: bool, integer: bool):
    """One number of a key: accepted ones at, next to and inside its bounds, or refused ones."""
    low, high = key.low, key.high
    if integer:
        lowest = None if low is None else int(low) + (1 if key.open_low and low == int(low) else 0)
        if valid:
            edges = [v for v in (lowest, high, None if lowest is None else lowest + 1) if v is not None]
            inside = st.integers(min_value=lowest, max_value=high)
            return st.one_of(inside, st.sampled_from(edges)) if edges else inside
        wrong = [-1, *HUGE_INTS] + ([] if lowest is None else [lowest - 1]) + ([] if high is None else [high + 1])
        return st.sampled_from(wrong)
    if valid:
        floats = st.floats(
            min_value=low,
            max_value=high,
            exclude_min=low is not None and key.open_low,
            allow_nan=False,
            allow_infinity=key.allow_inf,
        )
        edges = [] if high is None else [high]
        edges += [] if low is None else [math.nextafter(low, math.inf) if key.open_low else low]
        first, last = (None if low is None else math.floor(low) + 1), (None if high is None else math.floor(high))
        whole = st.integers(min_value=first, max_value=last)  # integers, as a file may give a float key
        accepted = floats | whole if first is None or last is None or first <= last else floats
        return st.one_of(accepted, st.sampled_from(edges)) if edges else accepted
    wrong = [math.nan, -math.inf] + ([] if key.allow_inf else [math.inf])
    if low is not None:
        wrong += [math.nextafter(low, -math.inf), low - 1.0] + ([low] if key.open_low else [])
    if high is not None:
        wrong += [math.nextafter(high, math.inf), high + 1.0, 1e308]
    return st.sampled_from(wrong)


def _valid(key):
    """A value that ``key`` accepts on its own (relations between keys aside)."""
    if key.type == "choice":
        return st.sampled_from(key.choices)
    if key.type == "bool":
        return st.booleans()
    if key.type == "str":
        return st.text(max_size=40)
    if key.type in ("int", "float"):
        return _number(key, True, key.type == "int")
    item = _number(key, True, False)
    if key.type == "list":
        return st.lists(item, min_size=1, max_size=6)
    size = int(key.type[-1])
    vector = st.lists(item, min_size=size, max_size=size)
    return vector | item if key.type == "vec3" else vector


def _invalid(key):
    """A value that ``key`` refuses: another type, a number out of range, another length."""
    other_type = _toml_values().filter(lambda v: not _same_type(key, v))
    if key.type == "choice":  # a choice in capitals, a very long string
        near = sorted({c.upper() for c in key.choices} - set(key.choices))
        long = st.integers(10_000, 1_000_000).map(lambda n: "s" * n)
        return st.one_of(other_type, long, *([st.sampled_from(near)] if near else []))
    if key.type == "str":  # a very long string
        return other_type | st.integers(1_000, 1_000_000).map(lambda n: "s" * n)
    if key.type == "bool":
        return other_type
    bad = _number(key, False, key.type == "int")
    if key.type in ("int", "float"):
        return st.one_of(other_type, bad)
    good = _number(key, True, False)
    size = None if key.type == "list" else int(key.type[-1])
    lengths = st.integers(0, 8).filter(lambda n: n != size and not (key.type == "list" and n > 0))
    return st.one_of(
        other_type,
        bad if key.type == "vec3" else st.nothing(),
        st.builds(lambda n, v: [v] * n, lengths, good),  # another length (an empty list)
        st.builds(
            _inserted, st.lists(good, min_size=(size or 1) - 1, max_size=(size or 1) - 1), bad, st.integers(0, 3)
        ),
        st.lists(st.lists(good, min_size=1, max_size=3), min_size=1, max_size=4),  # nested lists
        st.integers(10_000, 200_000).map(lambda n: [1.0] * n),  # a very long list
    )


def _inserted(items: list, item, index: int) -> list:
    """``items`` with ``item`` inserted at ``index`` (a refused number among accepted ones)."""
    return items[:index] + [item] + items[index:]


def _same_type(key, value) -> bool:
    """Whether ``value`` is of the type ``key`` takes (so it cannot stand for a wrong type)."""
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    return {
        "choice": value in key.choices,
        "bool": isinstance(value, bool),
        "str": isinstance(value, str),
        "int": isinstance(value, int) and not isinstance(value, bool),
        "float": number,
    }.get(key.type, number or isinstance(value, list))


# ----------------------------------------------------------------------------- scenario fragments


@st.composite
def _key_update(draw, valid_only: bool):
    """One key of the schema given a value: in a kinded section, with the kind it belongs to and the
    keys that kind requires."""
    path, kind, name, key = draw(st.sampled_from(LEAVES))
    value = draw(_valid(key) if valid_only or draw(st.booleans()) else _invalid(key))
    if kind is None:
        return _put(path, name, value)
    required = {n: draw(_valid(k)) for n, k in KINDED[path][kind].items() if k.required and n != name}
    return _at(path, {"kind": kind, **required, name: value})


@st.composite
def _kind_update(draw, valid_only: bool):
    """A kinded section given a kind (one of its own, or not), with or without its keys (with those
    the kind requires where ``valid_only``)."""
    path = draw(st.sampled_from(sorted(KINDED)))
    kinds = sorted(KINDED[path])
    kind = draw(st.sampled_from(kinds) if valid_only or draw(st.booleans()) else _toml_values(3))
    table = {"kind": kind}
    for name, key in KINDED[path].get(kind, {}).items() if isinstance(kind, str) else ():
        if (key.required and valid_only) or draw(st.booleans()):
            table[name] = draw(_valid(key))
    return _at(path, table)


@st.composite
def _misplaced(draw):
    """An unknown key, a value for a table, or a table for a value."""
    form = draw(st.sampled_from(("unknown", "value_for_table", "table_for_value")))
    if form == "unknown":
        path = draw(st.sampled_from(TABLES))
        return _put(path, draw(_names()), draw(_toml_values(3)))
    if form == "value_for_table":
        path = draw(st.sampled_from([p for p in TABLES if p]))
        return _at(path, draw(_toml_values(2).filter(lambda v: not isinstance(v, dict))))
    path, _, name, _ = draw(st.sampled_from(LEAVES))
    return _put(path, name, draw(st.dictionaries(_names(), _toml_values(2), max_size=2)))


# Where to nest tables deeper than any scenario's (built in the test, since hypothesis prints what it draws).
DEEP = st.none() | st.tuples(st.integers(2, 3000), st.sampled_from(TABLES), _names())


def _with_deep(tree: dict, deep) -> dict:
    """``tree`` with tables nested ``depth`` deep under the key ``name`` of its table ``path``."""
    if deep is None:
        return tree
    depth, path, name = deep
    chain: dict = {}
    for _ in range(depth):
        chain = {"a": chain}
    node = tree
    for part in filter(None, path.split(".")):
        node = node.setdefault(part, {}) if isinstance(node.get(part, {}), dict) else {}
    node[name] = chain
    return tree


# The sections and kinds with keys: (section, kind or None), each with its keys.
TABLE_KEYS = {
    **{(path, None): keys for path, keys in SECTIONS.items() if keys},
    **{(path, kind): keys for path, kinds in KINDED.items() for kind, keys in kinds.items() if keys},
}


@st.composite
def _section_update(draw, valid_only: bool):
    """Several keys of one section (or kind) given at once, so that the relations between them are
    tried (steps that divide the run, rotors that lift the vehicle, bounds in order)."""
    path, kind = draw(st.sampled_from(sorted(TABLE_KEYS, key=str)))
    keys = TABLE_KEYS[path, kind]
    names = draw(st.lists(st.sampled_from(sorted(keys)), min_size=1, max_size=5, unique=True))
    names += [n for n, key in keys.items() if key.required and n not in names]
    table = {} if kind is None else {"kind": kind}
    for name in names:
        valid = valid_only or draw(st.integers(0, 3)) > 0
        table[name] = draw(_valid(keys[name]) if valid else _invalid(keys[name]))
    return _at(path, table) if path else table


def _fragment(valid_only: bool = False):
    """A scenario fragment: 1 to 4 updates laid over one another."""
    update = _key_update(valid_only) | _kind_update(valid_only) | _section_update(valid_only)
    return st.lists(update if valid_only else update | _misplaced(), min_size=1, max_size=4).map(_laid)


def _laid(updates: list) -> dict:
    out: dict = {}
    for update in updates:
        out = files.overlay(out, update)
    return out


def _given_paths(tree: dict) -> set:
    """Every dotted path of a fragment, its tables' too, and those of tables in its arrays (an item's
    index left out: ``a.b[0].c`` is ``a.b.c``)."""
    out, stack = set(), [((), tree)]
    while stack:
        prefix, node = stack.pop()
        items = node.items() if isinstance(node, dict) else [((), item) for item in node]
        for name, value in items:
            path = (*prefix, name) if isinstance(node, dict) else prefix
            out.add(".".join(path))
            if isinstance(value, (dict, list)) and len(out) < 100_000:
                stack.append((path, value))
    return out


def _check_refusal(err: Exception, given: set, options: tuple = ()) -> None:
    """The message of a ScenarioError: one line, short, beginning with the key or option it is about."""
    message = str(err)
    assert len(message.splitlines()) == 1, f"not one line: {message[:MESSAGE_MAX]!r}"
    assert len(message) <= MESSAGE_MAX, f"{len(message)} characters: {message[:MESSAGE_MAX]!r}..."
    assert _names_a_key(message, given | SCHEMA_KEYS | set(TABLES)) or message.startswith(options), (
        f"names no key: {message!r}"
    )


def _names_a_key(message: str, named: set) -> bool:
    """Whether ``message`` begins with one of the dotted keys ``named``, written as TOML writes it
    (``vehicle."odd key"``), before `` = value`` or `` (in --set)``; or with a key too long to show
    whole, cut short (``vehicle.'kkk…'…``)."""
    for end in re.finditer(r" = | \(", message):
        try:  # an array's item, "controller[0][0]", names the array
            tree = tomllib.loads(re.sub(r"\[\d+\]", "", message[: end.start()]) + " = 0")
        except tomllib.TOMLDecodeError:
            continue
        parts = []
        while isinstance(tree, dict) and len(tree) == 1:
            (name, tree), *_ = tree.items()
            parts.append(name)
        return ".".join(parts) in named
    head = re.sub(r"\[\d+\]", "", message.split("…")[0])
    return "…" in message and any(head.startswith(n + ".") or (len(n) > 40 and n[:20] in head) for n in named)


# ----------------------------------------------------------------------------- TOML text


def _toml(value) -> str:
    """A value in TOML syntax (tables inline)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ("nan" if math.isnan(value) else "inf" if value > 0 else "-inf")
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False).replace("\x7f", "\\u007f")
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml(v)}" for k, v in value.items()) + "}"
    return value.isoformat() if hasattr(value, "isoformat") else str(value)


def _toml_key(name: str) -> str:
    bare = name and all(c.isascii() and (c.isalnum() or c in "_-") for c in name)
    return name if bare else _toml(name)


def _document(fragment: dict, style: str) -> str:
    """A fragment as a TOML document: dotted keys, inline tables, or one [table] per top-level table."""
    if style == "dotted" or max((len(p) for p, _ in _leaves(fragment)), default=0) > 50:
        return "".join(f"{'.'.join(map(_toml_key, p))} = {_toml(v)}\n" for p, v in _leaves(fragment))
    if style == "inline":
        return "".join(f"{_toml_key(k)} = {_toml(v)}\n" for k, v in fragment.items())
    plain = [f"{_toml_key(k)} = {_toml(v)}\n" for k, v in fragment.items() if not isinstance(v, dict)]
    tables = [
        f"[{_toml_key(k)}]\n" + "".join(f"{_toml_key(n)} = {_toml(x)}\n" for n, x in v.items())
        for k, v in fragment.items()
        if isinstance(v, dict)
    ]
    return "".join(plain + tables)


def _leaves(tree: dict, tables: bool = False) -> list:
    """(path, value) of every non-table value and empty table of a fragment, in order (``tables``: of
    its tables too), however deep; a path is a tuple of names."""
    out, stack = [], [((), iter(tree.items()))]
    while stack:
        prefix, items = stack[-1]
        entry = next(items, None)
        if entry is None:
            stack.pop()
            continue
        path, value = (*prefix, entry[0]), entry[1]
        nested = isinstance(value, dict) and bool(value)
        if tables or not nested:
            out.append((path, value))
        if nested:
            stack.append((path, iter(value.items())))
    return out


def _set_items(fragment: dict) -> list:
    """The fragment as ``--set`` overrides: its values one by one, in TOML syntax."""
    return [f"{'.'.join(p)}={_toml(v)}" for p, v in _leaves(fragment)]


def _set_paths(sets: list) -> set:
    """The dotted keys that ``--set`` overrides give, as the project reads them: the text before the
    first "=", stripped (so the key " 0" of a fragment is "0" there), and its tables."""
    dotted = [item.split("=", 1)[0].strip().split(".") for item in sets if "=" in item]
    return {".".join(parts[:i]) for parts in dotted for i in range(1, len(parts) + 1)}


# ``--set`` forms ill-written: without "=", with an empty part, a value cut short, any text.
ILL_FORMED_SETS = st.lists(
    st.one_of(
        st.sampled_from(["", "=", "vehicle.mass", "=2", ".mass=2", "vehicle..mass=2", "vehicle.=2", " . =1"]),
        st.sampled_from(["vehicle.mass=[1,", "vehicle.mass={", "vehicle.mass=", "vehicle.mass==2", 'name="x']),
        st.text(max_size=30),
        st.builds(lambda k, t: f"{k}={t}", st.sampled_from(sorted(SCHEMA_KEYS)), st.text(max_size=30)),
    ),
    max_size=2,
)


# ----------------------------------------------------------------------------- the properties


@settings(**SETTINGS)
@given(fragment=_fragment(), deep=DEEP)
def test_a_scenario_dict_is_valid_or_refused_in_one_line(fragment, deep):
    """``scenario.validate`` of a dict: the default scenario with the fragment laid over it."""
    doc = _with_deep(files.overlay(files.default_scenario(), fragment), deep)
    try:
        scenario.validate(doc)
    except scenario.ScenarioError as err:
        _check_refusal(err, _given_paths(_with_deep(fragment, deep)))


@settings(**SETTINGS)
@given(data=st.data(), fragment=_fragment(), deep=DEEP, style=st.sampled_from(("dotted", "inline", "tables")))
def test_a_scenario_file_and_sets_are_valid_or_refused_in_one_line(tmp_path_factory, data, fragment, deep, style):
    """``jaxquad simulate --config FILE --set ...`` (or ``--gains FILE``): its checks before it imports JAX."""
    fragment = _with_deep(fragment, deep)
    folder = tmp_path_factory.mktemp("fuzz")
    text = _document(fragment, style)
    config = folder / "scenario.toml"
    sets: list = []
    mangled = False
    if data.draw(st.booleans(), "sets"):  # the fragment as --set overrides, in half the examples
        sets = _set_items(fragment) + data.draw(ILL_FORMED_SETS, "ill-formed --set")
        text = ""
    elif mangled := data.draw(st.integers(0, 9), "mangled") == 0:  # a file cut short, a tail added
        text = text[: data.draw(st.integers(0, len(text)), "cut")] + data.draw(st.text(max_size=5), "tail")
    config.write_text(text, encoding="utf-8")
    option = data.draw(st.sampled_from(("--config", "--gains")), "file given as")
    argv = ["simulate", option, str(config), *(f"--set={item}" for item in sets), "--out", str(folder / "out")]
    args = cli.build_parser().parse_args(argv)
    given = _given_paths(fragment) | _set_paths(sets)
    try:
        merged = simulate._check_output(args)
        loaded, _, _ = simulate._scenario_and_precision(args, merged)
    except (scenario.ScenarioError, run_dir.RunDirError) as err:
        _check_refusal(err, given, ("--set ", f"{option} = ", f"{option} "))
        return
    if not mangled and len(sets) in (0, len(_leaves(fragment))):  # honoured as given, not read in part
        assert loaded == scenario.validate(files.overlay(files.default_scenario(), fragment))


@settings(**SETTINGS, max_examples=max(settings.default.max_examples // BUILT_SHARE, 1))
@given(fragment=_fragment(valid_only=True))
def test_an_accepted_scenario_builds_or_is_refused_in_one_line(fragment):
    doc = files.overlay(files.default_scenario(), fragment)
    try:
        loaded = scenario.validate(doc)
    except scenario.ScenarioError as err:
        _check_refusal(err, _given_paths(fragment))
        return
    for dtype in (jnp.float64, jnp.float32):
        try:
            setup = scenario.build(loaded, dtype)
        except scenario.ScenarioError as err:
            _check_refusal(err, _given_paths(fragment))
            continue
        assert setup.config.n_steps >= 1


@pytest.mark.parametrize(
    "override, key",
    [
        ("vehicle.mass=1" + "0" * 400, "vehicle.mass"),  # an integer no float holds: OverflowError
        ("vehicle.max_thrust=1" + "0" * 400, "vehicle.max_thrust"),  # ... where inf is allowed too
        ("vehicle.inertia=[1, 2, 1" + "0" * 400 + "]", "vehicle.inertia"),
        ("montecarlo.samples=1" + "0" * 400, "montecarlo.samples"),
        ("reference.kind={a = 1}", "reference.kind"),  # a table as kind: TypeError (unhashable)
        ("montecarlo.initial.position.kind=[1]", "montecarlo.initial.position.kind"),
    ],
)
def test_what_the_fuzz_found_is_refused_in_one_line(override, key):
    """Each raised another exception before (OverflowError, TypeError)."""
    with pytest.raises(scenario.ScenarioError) as err:
        scenario.load(overrides=[override])
    _check_refusal(err.value, set())
    assert str(err.value).startswith(f"{key} = ")


SAMPLED = ("integration.mode='sampled'",)
BIG = "1" + "0" * 200  # an integer that a float holds, whose square it does not


@pytest.mark.parametrize(
    "overrides, key",
    [
        ((*SAMPLED, "integration.control_dt=1e308"), "integration.control_dt"),  # round(inf): OverflowError
        ((*SAMPLED, "integration.delay=1e308"), "integration.delay"),
        (("integration.dt=1e8",), "integration.dt"),  # a run of 0 steps was accepted, and built
        ((*SAMPLED, "integration.control_dt=1e8"), "integration.control_dt"),  # ... of 0 control periods
        (("initial.quaternion=[1e-200, 0, 0, 0]",), "initial.quaternion"),  # a norm of 1e-200 is 0
    ],
)
def test_relations_of_extreme_values_are_refused_in_one_line(overrides, key):
    """Each raised OverflowError before, or was accepted (a run of no steps)."""
    with pytest.raises(scenario.ScenarioError) as err:
        scenario.load(overrides=list(overrides))
    _check_refusal(err.value, set())
    assert str(err.value).startswith(f"{key} = ")


@pytest.mark.parametrize(
    "overrides",
    [
        (f"initial.quaternion=[{BIG}, 0, 0, 0]",),  # the norm of integers: OverflowError (int to float)
        (f"initial.attitude_axis={BIG}",),
        ("vehicle.rotors.kind='x'", f"vehicle.rotors.speed_max={BIG}"),  # speed_max ** 2: OverflowError
        ("vehicle.rotors.kind='x'", "vehicle.rotors.speed_max=1e300"),
    ],
)
def test_extreme_values_that_relate_are_accepted_and_build(overrides):
    loaded = scenario.load(overrides=list(overrides))
    setup = scenario.build(loaded, jnp.float64)
    assert setup.config.n_steps == 100_000  # the default run, built
