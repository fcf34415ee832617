"""Seeded fuzz test of the command line's input boundary (issue 19, item 5).

Malformed logs (docs/log_format.md), sidecars, parameter files, protocols and CLI paths are fed to
``simulate``, ``fit``, ``predict``, ``params show`` and ``design`` in-process (click's runner).
Every outcome must be either

* a named error: exit code 2, a one-line ``error:`` (or click's ``Error:``) that names the file or
  the field at fault, no traceback, no output file left behind; or
* a valid result: exit code 0, every file it names written completely, no NaN printed or written;

and no input file may change (SHA-256 before and after). Time is bounded three ways: Hypothesis's
per-example ``deadline`` (:data:`EXAMPLE_DEADLINE_S`), a total budget per fuzz target after which the
remaining examples are skipped (:data:`BUDGET_S`; at least half must run), and the run-size limits of
:func:`sma_opt.simulate.check_run`, lowered here so that an accepted protocol is small, while huge
durations, cycle counts and sample counts must be refused before anything is allocated.

The runs are derandomized (the same cases every time). ``pytest -m slow`` runs each target with
:data:`SLOW_FACTOR` times as many cases.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import re
import tempfile
import time
from collections.abc import Callable, Iterator
from datetime import timedelta
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sma_opt.cli import main
from sma_opt.parameters import load_parameters
from sma_opt.protocols.steps import STEP_TYPES

#: Cases per target in the default run (the sum is the default case count).
DEFAULT_CASES = {"logs": 120, "sidecars": 80, "parameter_files": 90, "protocols": 130, "paths": 80}
#: ``-m slow`` runs this many times as many cases per target.
SLOW_FACTOR = 8
#: Longest one case may take, s (Hypothesis fails the example beyond it).
EXAMPLE_DEADLINE_S = 20.0
#: Total time per target, s, default run and slow run; beyond it the remaining examples are skipped.
BUDGET_S = {"default": 12.0, "slow": 300.0}
#: Run-size limits while fuzzing (patched into sma_opt.simulate): an accepted protocol stays small.
FUZZ_MAX_SAMPLES = 4000
FUZZ_MAX_DURATION_S = 200.0

CS_PARAMS = "furst2012_tensile_100um"
CS_LOG_ROWS = [(a, 300.0 + a, 0.04 - 4e-4 * a) for a in np.linspace(0.0, 100.0, 21)]
CS_SIDECAR = {"system": "constant_stress", "stress_Pa": 150e6}

# Values ----------------------------------------------------------------------------------------------

NASTY_NUMBERS = [0, -1, -1e-300, 1e-300, 1e300, -1e300, 1e30, 1e6, 10**30, 2**63, 0.25, -5, 4.0, 100.0, 5000.0]
NASTY_JSON = [None, True, False, "", "5", "25um", "1e8", "nan", [], [1, 2], {}, {"value": 1}, float("nan"), float("inf"),
              -float("inf"), "\u00e9\u6f22", "x" * 300]
NASTY_CELLS = ["", "abc", "nan", "NaN", "inf", "-inf", "1e400", "-370", "0", "-0", "1e300", "4", "25um", "True", " 1.0 ",
               "1,0", '"1"', "0x10", "1e-400", "-1", "\u00e9"]
COLUMN_NAMES = ["time_s", "temperature_K", "strain", "stress_Pa", "power_W", "resistance_ohm", "force_N", "displacement_m",
                "temperature_C", "temperature_k", "strain_pct", "time_ms", "Unnamed: 0", "", " strain", "time_s ", "x_plus",
                "segment", "power_W_1", "power_W_2", "temperture_K", "stress_MPa", "\u00e9", "strain_1", "a,b"]


def json_values(max_leaves: int = 6) -> st.SearchStrategy[Any]:
    """Any JSON value, with the usual suspects (NaN, huge, strings that look like numbers) weighted in."""
    scalars = st.one_of(st.sampled_from(NASTY_JSON + NASTY_NUMBERS), st.none(), st.booleans(), st.integers(),
                        st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12))
    return st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                         st.dictionaries(st.text(max_size=8), inner, max_size=3)),
                        max_leaves=max_leaves)


def file_garbage() -> st.SearchStrategy[bytes]:
    """Whole-file replacements: empty, binary, not UTF-8, BOM, absurd nesting, bare JSON scalars."""
    return st.one_of(
        st.sampled_from([b"", b"\x00\x01\x02", b"\xff\xfe\xfa", "\ufeff".encode() + b'{"a": 1}', b"[" * 100_000,
                         b'{"a": ' * 50_000, b"null", b"3", b'"text"', b"NaN", b"[]", b"{", b"}", b"\n\n\n",
                         b"time_s\n", b"time_s,strain\n0,0\n", b"\xc3\x28" * 10]),
        st.binary(max_size=64))


# Cases ----------------------------------------------------------------------------------------------


@dataclasses.dataclass
class Case:
    """One fuzz case: files to write into a fresh folder, the CLI arguments, and what an error must name."""

    files: dict[str, bytes]
    args: list[str]
    names: set[str]
    outputs: list[str] = dataclasses.field(default_factory=list)
    #: The files the command reads (must stay byte-for-byte unchanged); None: every file written for the case.
    inputs: set[str] | None = None


def _csv(header: list[str], rows: list[list[str]], separator: str = ",", newline: str = "\n") -> bytes:
    return (newline.join([separator.join(header), *(separator.join(r) for r in rows)]) + newline).encode()


@st.composite
def csv_logs(draw) -> tuple[bytes, set[str]]:
    """A constant-stress log with one to three mutations; returns the bytes and the column names touched."""
    header = ["time_s", "temperature_K", "strain"]
    rows = [[repr(float(v)) for v in row] for row in CS_LOG_ROWS]
    touched: set[str] = set()
    separator, newline = ",", "\n"
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["cell", "cell", "drop", "rename", "add", "truncate", "swap", "ragged", "scale",
                                     "separator", "newline", "garbage"]))
        width = len(header)
        if kind == "garbage":
            return draw(file_garbage()), set()
        if kind == "cell" and rows and width:
            r, c = draw(st.integers(0, len(rows) - 1)), draw(st.integers(0, width - 1))
            rows[r][c] = draw(st.one_of(st.sampled_from(NASTY_CELLS), st.floats().map(repr)))
            touched.add(header[c])
        elif kind == "drop" and width:
            c = draw(st.integers(0, width - 1))
            touched.add(header.pop(c))
            rows = [row[:c] + row[c + 1:] for row in rows]
        elif kind == "rename" and width:
            c = draw(st.integers(0, width - 1))
            touched.add(header[c])
            header[c] = draw(st.sampled_from(COLUMN_NAMES))
            touched.add(header[c].strip())
        elif kind == "add":
            name = draw(st.sampled_from(COLUMN_NAMES))
            value = draw(st.one_of(st.sampled_from(NASTY_CELLS), st.floats(-1e3, 1e3).map(repr)))
            header.append(name)
            rows = [row + [value] for row in rows]
            touched.add(name.strip())
        elif kind == "truncate":
            rows = rows[:draw(st.integers(0, 3))]
        elif kind == "swap" and len(rows) > 1:
            i, j = draw(st.integers(0, len(rows) - 1)), draw(st.integers(0, len(rows) - 1))
            rows[i], rows[j] = rows[j], rows[i]
            touched.add("time_s")
        elif kind == "ragged" and rows:
            r = draw(st.integers(0, len(rows) - 1))
            rows[r] = rows[r] + ["1.0"] if draw(st.booleans()) else rows[r][:-1]
            touched.add(f"line {r + 2}")
        elif kind == "scale" and width:
            c = draw(st.integers(0, width - 1))
            factor = draw(st.sampled_from([100.0, -1.0, 1e6, 1e-6, 0.0, 1e300]))
            rows = [[*row[:c], repr(float(row[c]) * factor) if _is_float(row[c]) else row[c], *row[c + 1:]] for row in rows]
            touched.add(header[c])
        elif kind == "separator":
            separator = draw(st.sampled_from([";", "\t", " ", "|"]))
        elif kind == "newline":
            newline = draw(st.sampled_from(["\r\n", "\r"]))
    return _csv(header, rows, separator, newline), touched


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _json_bytes(value: Any) -> bytes:
    return json.dumps(value, allow_nan=True).encode()


@st.composite
def mutated_objects(draw, base: dict[str, Any], keys: list[str]) -> tuple[bytes, set[str]]:
    """``base`` (a JSON object) with fields set to odd values, removed or added, or the whole file replaced."""
    data = json.loads(json.dumps(base))
    touched: set[str] = set()
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["set", "set", "set", "delete", "add", "garbage", "not_object"]))
        if kind == "garbage":
            return draw(file_garbage()), set()
        if kind == "not_object":
            return _json_bytes(draw(json_values())), set()
        if kind == "set":
            key = draw(st.sampled_from(keys))
            data[key] = draw(json_values())
            touched.add(key)
        elif kind == "delete" and data:
            key = draw(st.sampled_from(sorted(data)))
            del data[key]
            touched.add(key)
        elif kind == "add":
            key = draw(st.sampled_from(["stres_Pa", "System", "extra", "", "temperature_K", "wire_radius"]))
            data[key] = draw(json_values())
            touched.add(key)
    return _json_bytes(data), touched


def _cs_files(log: bytes | None = None, sidecar: bytes | None = None) -> dict[str, bytes]:
    header = ["time_s", "temperature_K", "strain"]
    return {"cs.csv": log if log is not None else _csv(header, [[repr(float(v)) for v in row] for row in CS_LOG_ROWS]),
            "cs.json": sidecar if sidecar is not None else _json_bytes(CS_SIDECAR)}


def _log_command(draw, params: str = CS_PARAMS) -> tuple[list[str], list[str], set[str]]:
    """predict (mostly: it is cheap) or a one-constant fit of cs.csv; returns the arguments, the outputs and, for a
    --system other than the log's, what an error may name besides the mutated file (the log, its sidecar, --system)."""
    system = draw(st.sampled_from(["constant_stress"] * 4 + ["single_spring", "opposing"]))
    mismatch = set() if system == "constant_stress" else {"cs.csv", "cs.json", "--system"}
    every = draw(st.sampled_from([[], [], ["--every", "2"], ["--every", "10"]]))
    if draw(st.integers(0, 4)) == 0:
        method = draw(st.sampled_from(["shooting", "collocation"]))
        return (["fit", "cs.csv", "--system", system, "--params", params, "--fit", "hysteresis_width", "--method", method,
                 "--out", "fitted.json", *every], ["fitted.json"], mismatch)
    return (["predict", "cs.csv", "--system", system, "--params", params, "--json", "rms.json", *every], ["rms.json"],
            mismatch)


@st.composite
def log_cases(draw) -> Case:
    log, touched = draw(csv_logs())
    args, outputs, also = _log_command(draw)
    return Case(_cs_files(log=log), args, {"cs.csv", *touched, *also}, outputs)


@st.composite
def sidecar_cases(draw) -> Case:
    sidecar, touched = draw(mutated_objects(CS_SIDECAR, ["system", "stress_Pa", "initial_state", "wire_diameter_m",
                                                         "wire_length_m", "notes", "parameters", "source"]))
    args, outputs, also = _log_command(draw)
    return Case(_cs_files(sidecar=sidecar), args, {"cs.json", *touched, *also}, outputs)


PARAMETER_SETS = {name: load_parameters(name).to_dict() for name in (CS_PARAMS, "furst2012_single_spring")}
REST = {"name": "fuzz", "steps": [{"step": "Rest", "duration_s": 1.0}]}


@st.composite
def parameter_entries(draw, entries: dict[str, Any]) -> dict[str, Any]:
    """A parameter set's entries with a value, unit, entry or key changed."""
    entries = json.loads(json.dumps(entries))
    key = draw(st.sampled_from(sorted(entries)))
    kind = draw(st.sampled_from(["value", "value", "value", "unit", "entry", "delete", "unknown", "extra_field"]))
    if kind == "value":
        entries[key]["value"] = draw(json_values())
    elif kind == "unit":
        entries[key]["unit"] = draw(st.one_of(st.sampled_from(["mm", "um", "", "K", "m ", "MPa"]), json_values()))
    elif kind == "entry":
        entries[key] = draw(json_values())
    elif kind == "delete":
        del entries[key]
    elif kind == "unknown":
        entries[draw(st.sampled_from(["wire_radis", "radius", "", "stress"]))] = entries[key]
    else:
        entries[key][draw(st.sampled_from(["note", "notes", "value2"]))] = draw(json_values())
    return entries


@st.composite
def parameter_file_cases(draw) -> Case:
    set_name = draw(st.sampled_from(sorted(PARAMETER_SETS)))
    base = PARAMETER_SETS[set_name]
    if draw(st.integers(0, 3)) == 0:
        text, touched = draw(mutated_objects(base, ["name", "source", "description", "parameters"]))
    else:
        data = dict(base, parameters=draw(parameter_entries(base["parameters"])))
        changed = {k for k in set(base["parameters"]) ^ set(data["parameters"])}
        changed |= {k for k in base["parameters"] if data["parameters"].get(k) != base["parameters"][k]}
        text, touched = _json_bytes(data), changed
    files = {"params.json": text, "p.json": _json_bytes(REST), **_cs_files()}
    command = draw(st.sampled_from(["show", "simulate", "predict"]))
    if command == "show":
        args, outputs = ["params", "show", "params.json", *draw(st.sampled_from([[], ["--json"]]))], []
    elif command == "simulate":
        system = "single_wire" if set_name == CS_PARAMS else "single_spring"
        args, outputs = ["simulate", system, "--params", "params.json", "--protocol", "p.json", "--out", "run.csv",
                         "--rate", "5"], ["run.csv"]
    else:
        args, outputs, also = _log_command(draw, params="params.json")
        touched |= also
    return Case(files, args, {"params.json", *touched}, outputs)


#: Plausible field values per step field: small enough that an accepted protocol runs in well under a second.
PLAUSIBLE = {
    "heat_power_W": st.floats(0.0, 0.4), "heat_s": st.floats(0.1, 2.0), "cool_s": st.floats(0.1, 2.0),
    "twin": st.booleans(), "strain": st.floats(0.0, 0.05), "ramp_s": st.floats(0.1, 2.0), "release": st.booleans(),
    "release_s": st.floats(0.1, 2.0), "stress_Pa": st.floats(0.0, 3e8), "duration_s": st.floats(0.1, 2.0),
    "power_W": st.one_of(st.floats(0.0, 0.3), st.lists(st.floats(0.0, 0.3), min_size=1, max_size=3)),
    "amplitude_W": st.floats(0.0, 0.4), "frequency_hz": st.floats(0.5, 5.0), "cycles": st.integers(1, 3),
    "wire": st.integers(1, 3), "opposing_W": st.floats(0.0, 0.3), "settle_s": st.floats(0.0, 1.0),
    "max_strain": st.floats(0.001, 0.05), "strain_rate": st.floats(0.01, 0.1),
    "times_s": st.lists(st.floats(0.0, 2.0), min_size=1, max_size=4).map(lambda v: sorted(set([0.0, *v]))),
    "powers_W": st.lists(st.lists(st.floats(0.0, 0.3), min_size=2, max_size=4), min_size=1, max_size=2),
    "strains": st.lists(st.floats(-0.02, 0.02), min_size=2, max_size=4),
}


@st.composite
def steps(draw) -> tuple[dict[str, Any], set[str]]:
    """One protocol step: half the time every field plausible (most such protocols run), else an odd type name or
    fields odd (a huge count, a string, NaN), missing or unknown."""
    if draw(st.booleans()):
        kind = draw(st.sampled_from(sorted(STEP_TYPES)))
        return {"step": kind, **{f.name: draw(PLAUSIBLE[f.name]) for f in dataclasses.fields(STEP_TYPES[kind])}}, {kind}
    kind = draw(st.sampled_from([*STEP_TYPES, *STEP_TYPES, "Wait", "rest", ""]))
    step: dict[str, Any] = {"step": kind}
    touched = {kind}
    for f in dataclasses.fields(STEP_TYPES.get(kind, STEP_TYPES["Rest"])):
        choice = draw(st.integers(0, 7))
        if choice < 5:
            step[f.name] = draw(PLAUSIBLE[f.name])
        elif choice < 7:
            step[f.name] = draw(st.one_of(st.sampled_from(NASTY_NUMBERS), json_values(3)))
            touched.add(f.name)
        else:
            touched.add(f.name)  # left out
    if draw(st.integers(0, 9)) == 0:
        step[draw(st.sampled_from(["durationS", "power", "cycle"]))] = 1.0
        touched.update(["durationS", "power", "cycle"])
    return step, touched


@st.composite
def protocol_cases(draw) -> Case:
    if draw(st.integers(0, 9)) == 0:
        data: Any = draw(st.one_of(json_values(), st.fixed_dictionaries({"name": json_values(2)})))
        text, touched = (draw(file_garbage()) if draw(st.booleans()) else _json_bytes(data)), set()
    else:
        drawn = draw(st.lists(steps(), min_size=1, max_size=3) if draw(st.integers(0, 19)) else st.just([]))
        data = {"name": "fuzz", "steps": [s for s, _ in drawn]}
        touched = set().union(*(t for _, t in drawn)) if drawn else {"steps"}
        text = _json_bytes(data)
    system, params = draw(st.sampled_from([("single_wire", CS_PARAMS), ("single_spring", "furst2012_single_spring"),
                                           ("opposing", "furst2012_opposing")]))
    rate = draw(st.sampled_from(["5"] * 6 + ["20", "0.5", "1e5", "0", "nan", "-1", "abc"]))
    args = ["simulate", system, "--params", params, "--protocol", "p.json", "--out", "run.csv", "--rate", rate]
    if draw(st.integers(0, 5)) == 0:
        args.append("--smooth")
    # "segment N ('name'): P W per wire ... melting point" names the protocol's segment and its power
    return Case({"p.json": text}, args, {"p.json", "fuzz", "--rate", "segment ", *touched}, ["run.csv"])


#: Output path choices: fresh, an input, reached by a symlink or '..', under a file, a folder, nested, odd names.
OUTPUT_CHOICES = ["new.csv", "new.json", "cs.csv", "cs.json", "params.json", "p.json", "link.json", "sub/../cs.csv",
                  "cs.csv/x.csv", "p.json/x", ".", "folder", "nested/a/b/out.csv", "", " ", "x" * 300 + ".csv",
                  "\u00e9 space.json", "folder/", "cs.CSV"]
INPUT_CHOICES = ["cs.csv", "missing.csv", "folder", "p.json", "params.json", "link.json", "cs.json", ""]


@st.composite
def path_cases(draw) -> Case:
    files = {"params.json": _json_bytes(PARAMETER_SETS[CS_PARAMS]), "p.json": _json_bytes(REST), **_cs_files()}
    out1, out2 = draw(st.sampled_from(OUTPUT_CHOICES)), draw(st.sampled_from(OUTPUT_CHOICES))
    command = draw(st.sampled_from(["simulate", "simulate", "predict", "predict", "fit", "design", "show"]))
    if command == "simulate":
        protocol = draw(st.sampled_from(["p.json", "p.json", "missing.json", "folder", "link.json", "cs.csv"]))
        params = draw(st.sampled_from([CS_PARAMS, "params.json", "missing.json", "folder", "cs.json"]))
        args = ["simulate", "single_wire", "--params", params, "--protocol", protocol, "--out", out1, "--rate", "5"]
        if draw(st.booleans()):
            args += ["--plot", out2]
        names = {"--out", "--plot", "--protocol", "--params", protocol, params}
        inputs = {params, protocol, "p.json" if protocol == "link.json" else protocol}
    elif command in ("predict", "fit"):
        log = draw(st.sampled_from(INPUT_CHOICES))
        params = draw(st.sampled_from([CS_PARAMS, "params.json", "missing.json", "cs.json"]))
        if command == "predict":
            args = ["predict", log, "--system", "constant_stress", "--params", params, "--json", out1]
        else:
            args = ["fit", log, "--system", "constant_stress", "--params", params, "--fit", "hysteresis_width",
                    "--method", "shooting", "--out", out1, "--json", out2]
        names = {"--out", "--json", "LOG", "LOGS", log, params}
        inputs = {log, params, str(Path(log).with_suffix(".json")) if log.endswith(".csv") else log}
    elif command == "design":
        args = ["design", "bat", "--starts", "1", "--json", out1 or "bad", "--report-dir", draw(
            st.sampled_from(["cs.csv", "p.json/r", "cs.csv/sub"]))]  # refused before the solve (the solve takes seconds)
        names = {"--json", "--report-dir"}
        inputs = set()
    else:
        args = ["params", "show", draw(st.sampled_from(INPUT_CHOICES + [CS_PARAMS, "furst2012_tensile"]))]
        names = {args[-1], "NAME", "furst2012_tensile", "parameter set name is empty"}
        inputs = {args[-1]}
    outputs = [p for p in (out1, out2) if p.strip() and p not in INPUT_CHOICES and p not in (".", "folder", "folder/")]
    return Case(files, args, {n for n in names if n}, outputs, {"p.json" if i == "link.json" else i for i in inputs})


# Running and judging a case -----------------------------------------------------------------------


def _digests(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file() and not p.is_symlink()}


@contextlib.contextmanager
def _case_folder(case: Case) -> Iterator[Path]:
    with tempfile.TemporaryDirectory(prefix="fuzz") as name:
        folder = Path(name)
        for relative, data in case.files.items():
            (folder / relative).write_bytes(data)
        (folder / "folder").mkdir()
        if (folder / "p.json").exists():
            (folder / "link.json").symlink_to(folder / "p.json")
        yield folder


def _exists(path: Path) -> bool:
    try:
        return path.exists()
    except OSError:  # a name the system refuses (too long) cannot have been written
        return False


def _no_nan_in(path: Path) -> bool:
    text = path.read_text(encoding="utf-8", errors="replace") if path.suffix in (".csv", ".json") else ""
    return re.search(r"\b(nan|inf)\b", text, re.IGNORECASE) is None


def judge(case: Case, result, folder: Path, before: dict[str, str]) -> None:
    """Raise AssertionError unless the outcome is a named error or a valid result and no input changed."""
    label = f"sma-opt {' '.join(case.args)}"
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        import traceback

        shown = "".join(traceback.format_exception(*result.exc_info))
        raise AssertionError(f"{label}: traceback\n{shown}\noutput:\n{result.output}")
    output = result.output
    assert "Traceback" not in output, f"{label}: {output}"
    after = _digests(folder)
    changed = [name for name, digest in before.items() if after.get(name) != digest
               and (case.inputs is None or name in case.inputs)]
    assert not changed, f"{label}: inputs modified or removed: {changed}\n{output}"
    if result.exit_code == 0:
        assert re.search(r"\bnan\b", output, re.IGNORECASE) is None, f"{label}: NaN printed\n{output}"
        for written in re.findall(r"^wrote (\S+)", output, re.MULTILINE):
            path = Path(written) if Path(written).is_absolute() else folder / written
            assert path.is_file() and path.stat().st_size > 0, f"{label}: says it wrote {written}, but it is not there"
            assert _no_nan_in(path), f"{label}: NaN or inf in {written}"
        return
    assert result.exit_code == 2, f"{label}: exit code {result.exit_code}\n{output}"
    message = next((line for line in output.splitlines() if line.startswith(("error:", "Error:"))), None)
    assert message is not None, f"{label}: exit 2 without an error line\n{output}"
    assert any(name in message for name in case.names), f"{label}: the error names none of {sorted(case.names)}: {message}"
    assert not re.search(r"could not broadcast|object is not (iterable|subscriptable)|unsupported operand|"
                         r"has no attribute|index \d+ is out of bounds", message), f"{label}: vague error: {message}"
    left = [p for p in case.outputs if _exists(folder / p) and p not in before]
    assert not left, f"{label}: failed but left {left} behind\n{output}"


def run_case(case: Case) -> int:
    """Run ``case`` in a fresh folder and judge it; return the exit code."""
    with _case_folder(case) as folder, contextlib.chdir(folder):
        before = _digests(folder)
        result = CliRunner().invoke(main, case.args)
        judge(case, result, folder, before)
    return result.exit_code


@dataclasses.dataclass
class Budget:
    """Wall-clock budget of one fuzz target: examples after it is spent are skipped (and counted)."""

    seconds: float
    start: float = dataclasses.field(default_factory=time.perf_counter)
    ran: int = 0
    skipped: int = 0
    #: Exit code -> count, for the printed summary (a fuzzer that only ever hits one error proves little).
    exits: dict[int, int] = dataclasses.field(default_factory=dict)

    def spent(self) -> bool:
        return time.perf_counter() - self.start > self.seconds


def fuzz(strategy: st.SearchStrategy[Case], cases: int, budget_s: float) -> Budget:
    """Run ``cases`` derandomized examples of ``strategy`` within ``budget_s``; return the counts."""
    budget = Budget(budget_s)

    @settings(max_examples=cases, derandomize=True, database=None, deadline=timedelta(seconds=EXAMPLE_DEADLINE_S),
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much],
              print_blob=True)
    @given(strategy)
    def examples(case: Case) -> None:
        if budget.spent():
            budget.skipped += 1
            return
        budget.ran += 1
        code = run_case(case)
        budget.exits[code] = budget.exits.get(code, 0) + 1

    examples()
    print(f"{budget.ran} cases run (exit codes {dict(sorted(budget.exits.items()))}), {budget.skipped} skipped by the "
          f"{budget_s:g} s budget, {time.perf_counter() - budget.start:.1f} s")
    assert budget.ran >= cases // 2, f"only {budget.ran} of {cases} cases ran within the {budget_s:g} s budget"
    return budget


STRATEGIES: dict[str, Callable[[], st.SearchStrategy[Case]]] = {
    "logs": log_cases, "sidecars": sidecar_cases, "parameter_files": parameter_file_cases,
    "protocols": protocol_cases, "paths": path_cases,
}


@pytest.fixture
def small_runs(monkeypatch):
    """Lower the run-size limits so that every protocol the fuzzer gets accepted is small."""
    import sma_opt.simulate

    monkeypatch.setattr(sma_opt.simulate, "MAX_SAMPLES", FUZZ_MAX_SAMPLES)
    monkeypatch.setattr(sma_opt.simulate, "MAX_DURATION_S", FUZZ_MAX_DURATION_S)


@pytest.mark.parametrize("target", sorted(STRATEGIES))
def test_fuzz_inputs(target, small_runs):
    fuzz(STRATEGIES[target](), DEFAULT_CASES[target], BUDGET_S["default"])


@pytest.mark.slow
@pytest.mark.parametrize("target", sorted(STRATEGIES))
def test_fuzz_inputs_many(target, small_runs):
    fuzz(STRATEGIES[target](), SLOW_FACTOR * DEFAULT_CASES[target], BUDGET_S["slow"])


#: Steps each within its own field limits whose run is beyond a whole run's (30 days, or 1e7 samples at the rate).
HUGE_STEPS = st.one_of(
    st.builds(lambda d, n: [{"step": "Rest", "duration_s": d}] * n, st.floats(1.3e6, 2.592e6), st.integers(2, 40)),
    st.builds(lambda f, n: [{"step": "TrianglePower", "amplitude_W": 0.1, "frequency_hz": f, "cycles": n}],
              st.floats(1e-6, 1e-2), st.integers(30_000, 100_000)),
    st.builds(lambda n: [{"step": "AlternatingActuation", "amplitude_W": 0.1, "frequency_hz": 1e-3, "cycles": n}],
              st.integers(2_000, 100_000)),
    st.builds(lambda r: [{"step": "TensileCycles", "strain_rate": r, "cycles": 100_000}], st.floats(1e-6, 1e-3)),
)


@settings(max_examples=40, derandomize=True, database=None, deadline=timedelta(seconds=5))
@given(steps=HUGE_STEPS, rate=st.sampled_from(["0.001", "1", "100", "1e5"]))
def test_oversized_protocols_are_refused_before_anything_runs(steps, rate):
    """With the real limits (not lowered), a protocol beyond a run's duration or sample count is a named error within
    a second, and the simulation is never called (so nothing is allocated for it)."""
    import sma_opt.simulate

    system = "single_wire" if steps[0]["step"] == "TensileCycles" else "opposing"
    params = CS_PARAMS if system == "single_wire" else "furst2012_opposing"
    case = Case({"p.json": _json_bytes({"name": "huge", "steps": steps})},
                ["simulate", system, "--params", params, "--protocol", "p.json", "--out", "run.csv", "--rate", rate],
                {"a run may last at most", "a run may have at most"}, ["run.csv"])
    real = sma_opt.simulate.simulate
    sma_opt.simulate.simulate = lambda *a, **k: pytest.fail("simulate() was called for an oversized protocol")
    try:
        start = time.perf_counter()
        assert run_case(case) == 2
        assert time.perf_counter() - start < 1.0
    finally:
        sma_opt.simulate.simulate = real


def test_the_judge_rejects_tracebacks_unnamed_errors_and_changed_inputs(tmp_path):
    """The fuzz test's own check must fail on each kind of bad outcome (else the fuzzing proves nothing)."""
    case = Case({}, ["x"], {"cs.csv"})
    (tmp_path / "cs.csv").write_text("a")
    before = _digests(tmp_path)

    @dataclasses.dataclass
    class Outcome:
        exit_code: int
        output: str
        exception: BaseException | None = None
        exc_info: Any = None

    judge(case, Outcome(2, "error: cs.csv: column 'strain' is bad\n", SystemExit(2)), tmp_path, before)
    judge(case, Outcome(0, "rms cs: strain 0.01\n"), tmp_path, before)
    bad = [Outcome(2, "error: something went wrong\n", SystemExit(2)),  # names nothing
           Outcome(1, "error: cs.csv\n", SystemExit(1)),  # not exit 2
           Outcome(0, "rms cs: strain nan\n"),  # NaN printed
           Outcome(2, "error: cs.csv: could not broadcast input array\n", SystemExit(2))]
    for outcome in bad:
        with pytest.raises(AssertionError):
            judge(case, outcome, tmp_path, before)
    try:
        raise TypeError("boom")
    except TypeError as exc:
        import sys

        with pytest.raises(AssertionError, match="traceback"):
            judge(case, Outcome(1, "", exc, sys.exc_info()), tmp_path, before)
    (tmp_path / "cs.csv").write_text("b")
    with pytest.raises(AssertionError, match="inputs modified"):
        judge(case, Outcome(2, "error: cs.csv bad\n", SystemExit(2)), tmp_path, before)
    assert math.isfinite(BUDGET_S["default"])
