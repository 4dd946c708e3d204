"""Broken plans, generated (property-based, with hypothesis) from the landed plans (test_plans/tendril/*.toml) by
mutations: values replaced by wrong types, NaN or infinities, huge, tiny or negative numbers; keys deleted or
added; lists shortened. Loading gives a plan or one PlanError line naming the file and a key — never anything else;
a few accepted mutants (shortened to a fraction of a second) run through `harness run` and end with exit 0, 1 or 2,
never a traceback. Values outside the ranges the FMU declares (a 100 N tap, a 1e9 N/m plate) are refused at load.
The one exit 3 allowed is the FMU's own report that its state became non-finite under inputs inside those ranges
(a 20 N tap held 50 ms bends the Tendril to its |theta| = 2 pi singularity): DESIGN's "NaN state" run outcome,
which only the run can show (D-run-28)."""
from __future__ import annotations

import contextlib
import copy
import io
import json
import math
import os
import re
import tempfile
import tomllib
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from harness.cli import main
from harness.plan.loader import PlanError, load_plan, load_plan_data

PLAN_DIR = Path(__file__).resolve().parents[1] / "test_plans" / "tendril"
PLANS = {path.stem: tomllib.loads(path.read_text()) for path in sorted(PLAN_DIR.glob("*.toml"))}
SOURCE = "fuzz.toml"
RUN_DURATION = 0.25          # s: the accepted mutants that run are cut to this

SPECIAL = [math.nan, math.inf, -math.inf, 0, 0.0, -0.0, -1, -1.0, 1, 2.0, 5, 0.5, 1e-300, 1e-12, 1e12, 1e300, -1e300,
           2**31, 2**63 - 1, 4096, 3600.0, 1e6]
WRONG_TYPES = ["", "x", "nan", "4.0", "builtins:print", True, False, [], {}, [1.0], [[1.0]], {"a": 1.0}, [True]]
values = st.one_of(st.sampled_from(SPECIAL), st.sampled_from(WRONG_TYPES),
                   st.floats(allow_nan=True, allow_infinity=True), st.integers(-2**70, 2**70),
                   st.text(max_size=6), st.booleans(),
                   st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4))
new_keys = st.one_of(st.sampled_from(["x", "kind", "start", "end", "probability", "node", "signal", "message",
                                      "stiffness", "where", "step", "value", "t", "params", "config", "id"]),
                     st.text(min_size=1, max_size=6))
FACTORS = [-1.0, 0.0, 1e-9, 0.5, 2.0, 1e9, 1e300]
ALL_OPS = ("replace", "replace", "replace", "scale", "delete", "add", "shorten")
MILD_OPS = ("number", "scale", "delete")      # mutants that often still load, for the runs
FUZZ = dict(deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
SCALE = int(os.environ.get("FUZZ_SCALE", "1"))   # FUZZ_SCALE=20: a soak run with twenty times the examples


def locations(data: Any, path: tuple = ()) -> list[tuple]:
    """Every place in the nested data (the path of keys and indices to it), the root excluded."""
    found = []
    items = data.items() if isinstance(data, dict) else enumerate(data) if isinstance(data, list) else ()
    for key, value in items:
        found.append(path + (key,))
        found.extend(locations(value, path + (key,)))
    return found


def containers(data: Any, path: tuple = ()) -> list[tuple]:
    """Every table (dict) in the data, the root included."""
    found = [path] if isinstance(data, dict) else []
    items = data.items() if isinstance(data, dict) else enumerate(data) if isinstance(data, list) else ()
    for key, value in items:
        found.extend(containers(value, path + (key,)))
    return found


def at(data: Any, path: tuple) -> Any:
    for key in path:
        data = data[key]
    return data


@st.composite
def mutation(draw, data: dict, ops: tuple[str, ...] = ALL_OPS) -> None:
    """One mutation, applied to `data` in place."""
    op = draw(st.sampled_from(ops))
    if op == "add":
        table = at(data, draw(st.sampled_from(containers(data))))
        table[draw(new_keys)] = copy.deepcopy(draw(values))     # never the strategy's own list or dict
        return
    places = locations(data)
    if op == "shorten":
        lists = [p for p in places if isinstance(at(data, p), list) and at(data, p)]
        if lists:
            items = at(data, draw(st.sampled_from(lists)))
            del items[draw(st.integers(0, len(items) - 1)):]
        return
    if op == "scale":
        numbers = [p for p in places if isinstance(at(data, p), (int, float)) and not isinstance(at(data, p), bool)]
        if numbers:
            path = draw(st.sampled_from(numbers))
            at(data, path[:-1])[path[-1]] = at(data, path) * draw(st.sampled_from(FACTORS))
        return
    path = draw(st.sampled_from(places))
    parent = at(data, path[:-1])
    if op == "delete":
        del parent[path[-1]]
    elif op == "number":
        parent[path[-1]] = draw(st.sampled_from(SPECIAL))
    else:
        parent[path[-1]] = copy.deepcopy(draw(values))


@st.composite
def mutants(draw, plans: dict[str, dict], most: int = 3, ops: tuple[str, ...] = ALL_OPS) -> dict:
    data = copy.deepcopy(plans[draw(st.sampled_from(sorted(plans)))])
    for _ in range(draw(st.integers(1, most))):
        draw(mutation(data, ops))
    return data


def _one_line_naming_the_file(error: PlanError) -> None:
    text = str(error)
    assert "\n" not in text and text.startswith(f"{SOURCE}: ") and len(text) > len(SOURCE) + 4, text


@settings(max_examples=1000 * SCALE, **FUZZ)
@given(mutants(PLANS))
def test_a_mutated_plan_loads_or_gets_one_line(data):
    try:
        load_plan_data(data, SOURCE)
    except PlanError as error:
        _one_line_naming_the_file(error)
        event(f"refused at {str(error).split(': ')[1].split('[')[0].split('.')[0]}")
    else:
        event("accepted")


@settings(max_examples=200 * SCALE, **FUZZ)
@given(st.sampled_from(sorted(PLANS)), st.data())
def test_mutated_plan_text_loads_or_gets_one_line(name, data):
    """Byte-level damage to the file itself: cut, spliced, duplicated."""
    text = (PLAN_DIR / f"{name}.toml").read_bytes()
    start = data.draw(st.integers(0, len(text)))
    end = data.draw(st.integers(start, min(len(text), start + 40)))
    insert = data.draw(st.one_of(st.binary(max_size=8), st.sampled_from([b"[", b"]", b"=", b'"', b"\n[plan]\n",
                                                                         b"nan", b"inf", b"\x00", b"\xff"])))
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / SOURCE
        path.write_bytes(text[:start] + insert + text[end:])
        try:
            load_plan(path)
        except PlanError as error:
            assert "\n" not in str(error) and str(error).startswith(str(path)), str(error)


# --- running accepted mutants --------------------------------------------------------------------------------------

def shortened(data: dict, duration: float = RUN_DURATION) -> dict:
    """A landed plan cut to `duration`: one pulse early in it, no plates, faults for the whole run, no golden."""
    data = copy.deepcopy(data)
    data["plan"]["duration"] = duration
    data["plan"].pop("baseline", None)
    pulses = [impact for impact in data.get("impact", []) if impact.get("kind", "pulse") == "pulse"]
    data["impact"] = [{**pulses[0], "t": duration / 2, "duration": 0.02}] if pulses else []
    data.get("operator", {}).pop("at", None)
    for fault in data.get("fault", []):
        fault.pop("end", None)
        fault["start"] = 0.0
    data.pop("golden", None)
    data["expect"] = [e for e in data.get("expect", []) if not e["metric"].startswith("golden.")]
    return data


SHORT = {name: shortened(plan) for name, plan in PLANS.items()}


def toml_text(data: dict) -> str:
    """TOML for plain data: every top-level key as one line with an inline value (keys always quoted)."""
    def value(item: Any) -> str:
        if isinstance(item, bool):
            return "true" if item else "false"
        if isinstance(item, int):
            return str(item)
        if isinstance(item, float):
            return "nan" if math.isnan(item) else ("inf" if item > 0 else "-inf") if math.isinf(item) else repr(item)
        if isinstance(item, str):
            return json.dumps(item)
        if isinstance(item, list):
            return "[" + ", ".join(value(v) for v in item) + "]"
        return "{" + ", ".join(f"{json.dumps(str(k))} = {value(v)}" for k, v in item.items()) + "}"

    return "".join(f"{json.dumps(str(key))} = {value(item)}\n" for key, item in data.items())


def test_the_shortened_plans_load_and_the_toml_writer_round_trips():
    for name, data in SHORT.items():
        assert tomllib.loads(toml_text(data)) == data
        load_plan_data(data, name)


@settings(max_examples=16 * SCALE, **FUZZ)
@given(mutants(SHORT, most=2, ops=MILD_OPS))
def test_an_accepted_mutant_runs_to_a_verdict(data):
    try:
        load_plan_data(data, SOURCE)
    except PlanError as error:
        _one_line_naming_the_file(error)
        event("refused")
        return
    event("ran")
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / SOURCE
        path.write_text(toml_text(data))
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(["run", str(path), "--out", str(Path(folder) / "out"), "--no-progress"])
        assert "Traceback" not in err.getvalue()
        if code == 3 and re.search(r"^ERROR .*: \w+: fmi\dDoStep at t = .* state \d+ became non-finite", out.getvalue(),
                                   re.MULTILINE):
            event("the FMU's state became non-finite (a run outcome)")
            return
        assert code in (0, 1, 2), out.getvalue() + err.getvalue()
