"""Property-based tier: wcopt's contract for untrusted input, fuzzed with hypothesis.

The contract (README "Commands", ``wcopt/cli.py``): every command ends with exit 0 and finite
results, or exit 2 with exactly one line on stderr that starts ``wcopt: error:`` (exit 1 only
for a failed check, such as a gate regression); never a Python traceback, never a file written
outside the ``--out`` folder. The generators attack the files that arrive from outside:

1. **Campaign files.** ``tests/data/tiny.yaml``'s mapping, mutated: keys dropped or added,
   values replaced by values of other types, ``.inf``/``.nan``, huge and negative numbers, empty
   lists, ``min > max``, control characters, path-like names (``../x``, ``/abs``, ``..``); also
   raw byte soup, truncated files, deep nesting and YAML alias bombs. Each goes through
   ``wcopt run FILE --quick --max-simulations 0.5``: the same path as a run up to the budget
   check, which then refuses every valid campaign before anything is written. A second property
   mutates the campaign's values within plausible types and really runs the few that validate.
2. **Thresholds files for ``wcopt gate``.** A real ``thresholds.yaml`` (one quick run of
   tiny.yaml per module), its baseline and candidate mutated (NaN/inf/missing margins, empty or
   renamed residuals, other units, model or campaign hashes, strings for booleans,
   ``schema_version``, truncation at a random byte, random bytes), with random ``--allow``,
   ``--tolerance``, ``--relative``, ``--require-converged``, ``--junit`` and ``--json``. An
   independent oracle of the gate's documented rules says whether the pair must pass (exit 0)
   or fail (exit 1); unreadable files and bad flags must be exit 2. The JUnit XML and the JSON
   must parse and agree with the exit code.
3. **Store rows.** Hostile rows written with sqlite3 into a copy of the run's ``store.sqlite``
   (wrong shapes, wrong types, NaN, truncated hex floats, unknown subproblem ids, bad ``done``
   results, a damaged header or file), then ``wcopt report OUT`` (rebuilding thresholds.yaml
   from the store) and ``wcopt run CAMPAIGN --out OUT`` (a resume).
4. **The other readers.** Version-1 campaigns (tests/data/v1, mutated) through ``wcopt migrate
   OLD --out NEW`` (and NEW back through ``wcopt run``); the mutated thresholds files through
   ``wcopt simulate MODEL --witness FILE:RES:SIDE`` and ``wcopt detectability MODEL --thresholds
   FILE``; an output folder whose ``run.json`` names another campaign through ``wcopt report``.

Every CLI call runs in process with ``WCOPT_TRACEBACK=1``, so an exception that wcopt did not
foresee (a traceback in a shell, "internal error" otherwise) reaches the test as itself; Python
warnings are counted as the stderr lines they would print. Before and after every call the test
folder is snapshotted: nothing may change outside its ``out/``.

Bugs found in wcopt are listed in :data:`KNOWN_BUGS`. Each has a strict-xfail test below with
its failing example pinned, and the generators leave out (only) the inputs that trigger it, so
the properties stay green and keep looking for new bugs. When a bug is fixed, its xfail test
XPASSes and fails: move the entry from ``KNOWN_BUGS`` to ``FIXED_BUGS``, which also puts those
inputs back into the generators and keeps the pinned test as a regression test.

Profiles: ``ci`` (the default: derandomized, few examples, about a minute on a 2-core machine)
and ``long`` (many examples, random)::

    python -m pytest tests/test_properties.py                      # ci
    WCOPT_FUZZ=long python -m pytest tests/test_properties.py      # long (tens of minutes)
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import hashlib
import io
import json
import math
import os
import re
import shutil
import signal
import sqlite3
import tempfile
import traceback
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, Phase, event, example, given, note, settings
from hypothesis import strategies as st
from hypothesis.control import currently_in_test_context

from tests.conftest import DATA, ROOT
from wcopt.cli import build_parser, main

# ------------------------------------------------------------------ profiles
_COMMON = dict(deadline=None, database=None, print_blob=True,
               suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                      HealthCheck.filter_too_much, HealthCheck.large_base_example])
settings.register_profile("ci", derandomize=True, max_examples=10, **_COMMON)
settings.register_profile("long", max_examples=500, **_COMMON)
FUZZ = os.environ.get("WCOPT_FUZZ", "ci")
if FUZZ not in ("ci", "long"):
    raise ValueError(f"WCOPT_FUZZ={FUZZ!r}: use ci or long")
PROFILE = settings.get_profile(FUZZ)     # used as the parent below, so other modules' defaults stay as they are


def fuzz(ci: int, long: int) -> settings:
    """This file's profile with a per-test number of examples (``ci`` in the ci profile, ``long`` in long)."""
    return settings(parent=PROFILE, max_examples=ci if FUZZ == "ci" else long)


def pinned() -> settings:
    """Only the ``@example``s of a test (its pinned failing inputs)."""
    return settings(parent=PROFILE, phases=[Phase.explicit])


# ------------------------------------------------------------------ known bugs
#: wcopt bugs these properties found: id -> what goes wrong. Inputs that trigger one are left out of
#: the generators while it is listed; its strict-xfail test below pins the failing example.
KNOWN_BUGS = {
}

#: Bugs this tier found that have been fixed since: their pinned tests below now guard against a return.
FIXED_BUGS = {
    "store-point-shape": "a store row whose point had the wrong number of coordinates (zip truncated it) or lay "
                         "outside its family's box was taken as a result",
    "report-imports-recorded-model": "`wcopt report OUT` imports, so runs, the model of whatever campaign OUT/run.json "
                                     "names, before any check (the store's hash refuses it only afterwards): "
                                     "anyone who can edit an output folder runs code, and writes files, as the "
                                     "user who rebuilds its report",
    "store-overflow": "a store row with an int beyond float range (10**400), a hex float whose exponent overflows "
                      "(0x1p+99999) or a NaN payload that is not 64 bits (nan:1ffffffffffffffff, nan:-1) ends in an "
                      "internal OverflowError or struct.error, not one line",
    "migrate-notes-before-error": "`wcopt migrate OLD --out NEW` prints its notes before it writes NEW, so a NEW that "
                                  "exists (without --force) or whose folder is missing is exit 2 with three "
                                  "stderr lines: two notes, then the error",
    "search-diverged-nlopt": "a simulation that diverged inside a DIRECT-L/CRS2/MLSL/ISRES search (a command "
                             "amplitude of 1e308) ended as an internal SystemError, not its SimulationError line",
    "range-width-overflow": "a search range wider than a float ({min: -1e308, max: 1e308}) was accepted, and numpy "
                            "printed an overflow RuntimeWarning next to the error line",
    "gate-provenance-shape": "provenance.campaign or provenance.model that is not a mapping crashed the gate "
                             "(internal AttributeError)",
    "store-done-shape": "a done row whose result_json is valid JSON of the wrong shape was an internal "
                        "KeyError/TypeError/ValueError/IndexError",
    "store-nonfinite": "non-finite floats or a negative seed in store rows were taken as results: exit 0 with "
                       "J^f = inf or NaN, or a thresholds.yaml that wcopt itself refused to read",
}


def known(bug: str):
    """Strict xfail while ``bug`` is listed in :data:`KNOWN_BUGS` (a plain test once it moved to FIXED_BUGS)."""
    assert bug in KNOWN_BUGS or bug in FIXED_BUGS, bug
    return pytest.mark.xfail(bug in KNOWN_BUGS, strict=True,
                             reason=f"wcopt bug {bug}: {KNOWN_BUGS.get(bug, '')} (when this XPASSes, the bug is "
                                    f"fixed: move {bug!r} from KNOWN_BUGS to FIXED_BUGS in tests/test_properties.py)")


TINY = DATA / "tiny.yaml"
MODEL = ROOT / "models" / "paper_linear.py"
CHANGES = ("campaign", "model", "units", "residuals")
BUDGET_LINE = re.compile(r"^wcopt: error: this campaign may run up to [\d,]+ simulations")

#: What the properties saw (exit codes per kind), for the last test's check that they are not vacuous.
SEEN: dict = {}


# ------------------------------------------------------------------ running the CLI in process
class _Timeout(BaseException):
    """A CLI call took longer than its limit (raised by SIGALRM; not an Exception, so main lets it through)."""


@dataclasses.dataclass
class Result:
    argv: list
    rc: object
    out: str
    err: str
    warned: list
    crash: str | None

    @property
    def stderr_lines(self) -> list:
        """stderr as a terminal would show it: wcopt's lines, then one per Python warning."""
        return [ln for ln in self.err.splitlines() if ln.strip()] + self.warned


def cli(*argv, cwd=None, limit: int = 120) -> Result:
    """``wcopt ARGV`` in process: exit code, stdout, stderr, warnings, and any exception main let out."""
    argv = [str(a) for a in argv]
    out, err = io.StringIO(), io.StringIO()
    saved_env, saved_cwd = os.environ.get("WCOPT_TRACEBACK"), os.getcwd()
    os.environ["WCOPT_TRACEBACK"] = "1"        # an unforeseen exception propagates instead of "internal error"

    def on_alarm(signum, frame):
        raise _Timeout()

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.alarm(limit)
    rc, crash, caught = None, None, []
    try:
        if cwd is not None:
            os.chdir(cwd)
        with warnings.catch_warnings(record=True) as caught, \
                contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            warnings.simplefilter("default")      # Python's own defaults: what a user's terminal shows
            for cat in (DeprecationWarning, PendingDeprecationWarning, ImportWarning, ResourceWarning):
                warnings.simplefilter("ignore", cat)
            try:
                try:
                    build_parser().parse_args(argv)
                except SystemExit as exc:        # argparse: a usage error (or --help), before main's handlers
                    rc = exc.code
                else:
                    rc = main(argv)              # any SystemExit from here on is a crash
            except _Timeout:
                crash = f"took more than {limit} s"
            except Exception:                    # noqa: BLE001 - what the real CLI would show as a traceback
                crash = traceback.format_exc()
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
        os.chdir(saved_cwd)
        if saved_env is None:
            os.environ.pop("WCOPT_TRACEBACK", None)
        else:
            os.environ["WCOPT_TRACEBACK"] = saved_env
    warned = [f"{w.filename}:{w.lineno}: {w.category.__name__}: {w.message}" for w in caught]
    res = Result(argv, rc, out.getvalue(), err.getvalue(), warned, crash)
    if currently_in_test_context():
        note(f"wcopt {' '.join(argv)} -> {rc}; stderr: {res.stderr_lines[:8]!r}")
    return res


def assert_contract(res: Result, codes=(0, 2)) -> None:
    """Exit code in ``codes``; no unforeseen exception; on exit 2 exactly one ``wcopt: error:`` line."""
    assert res.crash is None, f"wcopt {' '.join(res.argv)}: unhandled exception (a traceback in a shell):\n" \
                              f"{res.crash}"
    assert "Traceback" not in res.err and "internal error" not in res.err, res.err
    assert res.rc in codes, f"exit {res.rc!r}, expected one of {codes}; stderr {res.stderr_lines}"
    if res.rc == 2:
        lines = res.stderr_lines
        assert lines, "exit 2 without a message"
        assert all(ln.startswith("wcopt: error: ") for ln in lines), lines
        assert len(lines) == 1, f"exit 2 with {len(lines)} lines on stderr: {lines}"


def _entries(root: Path) -> dict:
    out = {}
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root).as_posix()
        if p.is_symlink():
            out[rel] = ("link", os.readlink(p))
        elif p.is_dir():
            out[rel] = ("dir",)
        else:
            out[rel] = ("file", hashlib.sha256(p.read_bytes()).hexdigest())
    return out


def assert_only_out_changed(before: dict, root: Path) -> None:
    """Nothing was created, changed or removed under ``root`` except in ``root/out``."""
    after = _entries(root)
    changed = sorted(k for k in before.keys() | after.keys() if before.get(k) != after.get(k))
    outside = [k for k in changed if k != "out" and not k.startswith("out/")]
    assert not outside, f"written outside the --out folder: {outside}"


def _number(x) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise AssertionError(f"not a number: {x!r}")
    return float(x)


def assert_finite_thresholds(path: Path) -> None:
    """A thresholds.yaml wcopt wrote: finite figures (J^d = inf only without a fault to detect), J^f < J_th <= J^d
    where feasible, and readable again by wcopt itself."""
    from wcopt.errors import SpecError
    from wcopt.export import read_thresholds
    assert path.is_file(), f"exit 0 but no {path}"
    doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    assert doc["residuals"], "no residual"
    for name, r in doc["residuals"].items():
        assert r["j_false"] is not None and math.isfinite(_number(r["j_false"])), (name, "J^f", r["j_false"])
        jf = float(r["j_false"])
        assert r["j_detect"] is not None, (name, "J^d is null")
        jd = _number(r["j_detect"])
        assert math.isfinite(jd) or jd == math.inf, (name, "J^d", jd)
        m = _number(r["margin"]) if r["margin"] is not None else math.nan
        assert m == jd - jf or math.isclose(m, jd - jf, rel_tol=1e-9), (name, "margin", m, jd - jf)
        assert isinstance(r["feasible"], bool) and r["feasible"] == (jf < jd), (name, "feasible", r["feasible"])
        if r["feasible"]:
            th = _number(r["threshold"])
            assert math.isfinite(th) and jf < th <= jd, (name, "J_th outside (J^f, J^d]", jf, th, jd)
        else:
            assert r["threshold"] is None, (name, "J_th of an infeasible residual", r["threshold"])
    try:
        read_thresholds(path)
    except SpecError as exc:
        raise AssertionError(f"wcopt wrote a thresholds file it cannot read back: {exc}") from None


def _seen(kind: str, rc) -> None:
    SEEN.setdefault(kind, set()).add(rc)


@pytest.fixture(scope="module")
def scratch(tmp_path_factory):
    return tmp_path_factory.mktemp("props")


@contextlib.contextmanager
def workdir(scratch: Path):
    """A fresh folder per example, with ``in/`` for inputs (``out/`` is left to wcopt)."""
    d = Path(tempfile.mkdtemp(dir=scratch))
    (d / "in").mkdir()
    try:
        yield d
    finally:
        shutil.rmtree(d, ignore_errors=True)


@pytest.fixture(scope="module")
def golden(tmp_path_factory):
    """One quick run of tiny.yaml: its output folder (thresholds.yaml, store.sqlite, run.json...)."""
    out = tmp_path_factory.mktemp("golden") / "out"
    res = cli("run", TINY, "--quick", "--no-report", "--quiet", "--out", out)
    assert res.rc == 0 and res.crash is None, res
    assert_finite_thresholds(out / "thresholds.yaml")
    return out


# ================================================================== 1. campaign files
BASE = yaml.safe_load(TINY.read_text())
BASE["model"] = str(MODEL)          # the copy lives in another folder than tiny.yaml

PATHLIKE = ["../x", "/abs", "..", ".", "/", "~", "x/../../y", "../../models/paper_linear.py", "/etc/passwd",
            "C:\\x", "nul", "a\x00b", "out", "out/../../x", "%2e%2e/x"]
CONTROL_TEXT = st.lists(st.characters(max_codepoint=0x9f) | st.sampled_from(
    ["\u202e", "\u2028", "\u2066", "\x1b[31m", "\ufeff", "é", "\x7f"]), max_size=10).map("".join)
NONFINITE = st.sampled_from([math.inf, -math.inf, math.nan])
HUGE = st.sampled_from([1e308, -1e308, 1.7976931348623157e308, 5e-324, -0.0, 10 ** 30, -(10 ** 30), 2 ** 63, 2 ** 64,
                        10 ** 400])


def _nest(depth: int, kind: str):
    node = 1
    for i in range(depth):
        node = [node] if kind == "list" or (kind == "mix" and i % 2) else {"a": node}
    return node


SCALARS = st.one_of(NONFINITE, HUGE, st.integers(-10 ** 6, -1), st.floats(-1e6, -1e-9),
                    st.floats(-1e3, 1e3, allow_nan=False), st.integers(0, 100), st.booleans(), st.none(),
                    CONTROL_TEXT, st.sampled_from(PATHLIKE))
RANGES = st.one_of(
    st.tuples(st.floats(-1e3, 1e3), st.floats(0.001, 1e3)).map(lambda t: {"min": t[0] + t[1], "max": t[0]}),
    st.fixed_dictionaries({"min": SCALARS, "max": SCALARS}),
    st.fixed_dictionaries({"min": st.floats(0, 10), "max": st.floats(10, 20),
                           "distribution": st.fixed_dictionaries({"kind": st.sampled_from(
                               ["normal", "triangular", "uniform", "cauchy", 3])}, optional={
                               "mean": SCALARS, "std": SCALARS, "mode": SCALARS})}),
    st.fixed_dictionaries({"values": st.lists(SCALARS, max_size=3)}),
)
VALUES = st.one_of(SCALARS, RANGES, st.just([]), st.just({}), st.lists(SCALARS, min_size=1, max_size=4),
                   st.tuples(st.integers(1, 90), st.sampled_from(["list", "dict", "mix"])).map(lambda t: _nest(*t)))
KEYS = st.one_of(st.sampled_from(["colour", "kind", "version", "values", "min", "max", "distribution", "seed",
                                  "name", "model", "ka", "kp", "a", "width_s", "amplitude", "onset_s", "signs",
                                  "uncertainty", "horizon", "search", "", " "] + PATHLIKE),
                 CONTROL_TEXT, st.integers(-5, 5), st.none(), st.booleans())


def _paths(node, prefix=()):
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    out = []
    for k, v in items:
        out.append(prefix + (k,))
        out += _paths(v, prefix + (k,))
    return out


def _get(doc, path):
    for k in path:
        doc = doc[k]
    return doc


@st.composite
def mutated_campaigns(draw, base=None):
    """tiny.yaml's mapping (or ``base``) after one to three random edits."""
    doc = copy.deepcopy(BASE if base is None else base)
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["drop", "add", "replace", "replace"]))
        paths = _paths(doc)
        if op == "drop" and paths:
            path = draw(st.sampled_from(paths))
            del _get(doc, path[:-1])[path[-1]]
        elif op == "add" or not paths:
            holders = [()] + [p for p in paths if isinstance(_get(doc, p), dict)]
            holder = _get(doc, draw(st.sampled_from(holders)))
            holder[draw(KEYS)] = draw(VALUES)
        else:
            path = draw(st.sampled_from(paths))
            _get(doc, path[:-1])[path[-1]] = draw(VALUES)
    return doc


def _dump(doc, draw) -> bytes:
    return yaml.safe_dump(doc, sort_keys=False, allow_unicode=draw(st.booleans()),
                          default_flow_style=draw(st.sampled_from([False, None, True]))).encode("utf-8")


def _alias_bomb(levels: int) -> bytes:
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]" for i in range(1, levels)]
    return ("\n".join(lines) + f"\nversion: 2\nname: bomb\nmodel: {MODEL}\nfaults: *a{levels - 1}\n").encode()


RAW_SAMPLES = [b"", b"\xef\xbb\xbf", b"---\n...\n", b"- 1\n- 2\n", b"[]", b"{}", b"null", b"3", b"version: 2\n",
               b"version: 1\nkind: linear\n", b"version: 2\nversion: 2\n", b"a: &x 1\nb: *y\n",
               b"!!python/object/apply:os.system [touch pwned]\n", b"? [a, b]\n: 1\n", b"\x00\x01\x02",
               b"\xff\xfe" + "version: 2".encode("utf-16-le"), b"version: 2\nname: \xc3\x28\n",
               b"%YAML 9.9\n---\nversion: 2\n", b"x: !!binary AAAA\n", b"x: 2001-12-14t21:59:43.10-05:00\n"]


CAMPAIGN_KINDS = {"mutated mapping": ["mutated"], "plausible values": ["plausible"],
                  "broken bytes": ["truncated", "spliced", "soup", "sample"], "nesting": ["bomb", "deep"]}


@st.composite
def campaign_files(draw, kinds=("mutated", "plausible", "truncated", "spliced", "soup", "sample", "bomb", "deep")):
    """The bytes of a campaign file: a mutated mapping, or something that is not one."""
    kind = draw(st.sampled_from(list(kinds)))
    event(f"campaign file: {kind}")
    if kind == "mutated":
        return _dump(draw(mutated_campaigns()), draw)
    if kind == "plausible":
        return _dump(draw(runnable_campaigns()), draw)
    base = _dump(BASE, draw)
    if kind == "truncated":
        return base[:draw(st.integers(0, len(base)))]
    if kind == "spliced":
        at = draw(st.integers(0, len(base)))
        return base[:at] + draw(st.binary(min_size=1, max_size=20)) + base[at + draw(st.integers(0, 5)):]
    if kind == "soup":
        return draw(st.binary(max_size=400))
    if kind == "sample":
        return draw(st.sampled_from(RAW_SAMPLES))
    if kind == "bomb":
        return _alias_bomb(draw(st.integers(2, 9)))
    n = draw(st.integers(40, 3000))
    return base + f"parameters2: {'[' * n}1{']' * n}\n".encode()


def check_campaign_file(blob: bytes, scratch: Path, use_out: bool = True) -> None:
    """Property 1: the campaign is refused in one line (nothing written), or valid (then refused by the budget)."""
    with workdir(scratch) as tmp:
        path = tmp / "in" / "campaign.yaml"
        path.write_bytes(blob)
        before = _entries(tmp)
        res = cli("run", path, "--quick", "--no-report", "--quiet", *(["--out", tmp / "out"] if use_out else []),
                  "--max-simulations", "0.5", cwd=tmp, limit=60)
        assert_contract(res, codes=(2,))
        assert_only_out_changed(before, tmp)
        left = [p for p in (tmp / "out").rglob("*") if not p.is_dir()]
        assert not left, f"refused, yet left {left}"
        line = res.stderr_lines[0]
        valid = bool(BUDGET_LINE.match(line))
        _seen("campaign", "valid" if valid else "refused")
        event("valid campaign (refused by --max-simulations)" if valid else "campaign refused")
        if not valid:   # "one line naming the file, the line and the field" (README)
            assert str(path) in line, f"the error does not name the campaign file {path}: {line}"


@pytest.mark.parametrize("family", CAMPAIGN_KINDS)
@fuzz(ci=10, long=500)
@given(data=st.data(), use_out=st.booleans())
def test_campaign_files_are_refused_in_one_line_or_validated(family, data, use_out, scratch):
    check_campaign_file(data.draw(campaign_files(CAMPAIGN_KINDS[family]), label="campaign file"), scratch, use_out)


# ------------------------------------------------------------------ 1b. campaigns that may run
OPTIMIZERS = ["direct-l", "crs2", "mlsl", "isres", "differential_evolution", "dual_annealing", "monte_carlo",
              "latin_hypercube", "grid"]


def _plausible_numbers(orig):
    o = abs(float(orig)) if isinstance(orig, (int, float)) and not isinstance(orig, bool) else 1.0
    o = o if o < 1e300 else 1.0          # nan, inf or huge (from an earlier edit): plain numbers around 1
    big = [1e300, -1e300] + ([] if {"search-diverged-nlopt", "range-width-overflow"} & KNOWN_BUGS.keys()
                             else [1e308, 1.7e308, -1.7e308])
    return st.one_of(st.floats(-2 * o - 1, 2 * o + 1, allow_nan=False), st.integers(-3, 60),
                     st.sampled_from([0, -0.0, orig, 5e-324, math.inf, -math.inf, math.nan] + big))


@st.composite
def runnable_campaigns(draw):
    """tiny.yaml with values changed within plausible types: many validate, and the few that do are run."""
    doc = copy.deepcopy(BASE)
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["number", "number", "range", "setting", "drop"]))
        paths = _paths(doc)
        if kind == "number":
            leaves = [p for p in paths if isinstance(_get(doc, p), (int, float))
                      and not isinstance(_get(doc, p), bool)]
            if leaves:
                path = draw(st.sampled_from(leaves))
                _get(doc, path[:-1])[path[-1]] = draw(_plausible_numbers(_get(doc, path)))
        elif kind == "range":
            boxes = [p for p in paths if isinstance(_get(doc, p), dict) and "min" in _get(doc, p)]
            if boxes:
                path = draw(st.sampled_from(boxes))
                a, b = draw(_plausible_numbers(_get(doc, path)["min"])), draw(_plausible_numbers(_get(doc, path)["max"]))
                _get(doc, path[:-1])[path[-1]] = draw(st.sampled_from(
                    [{"min": a, "max": b}, {"min": min(a, b), "max": max(a, b)}, [a, b], a]))
        elif kind == "setting":
            key = draw(st.sampled_from(["optimizer", "threshold_policy", "designed_matrix", "noise", "parameters",
                                        "maneuvers", "faults", "detection_window", "evaluation", "operating_points"]))
            if key == "optimizer":
                doc[key] = {"method": draw(st.sampled_from(OPTIMIZERS)), "budget": draw(st.sampled_from([1, 2, 5, 12])),
                            "restarts": 1, "polish": draw(st.booleans())}
            elif key == "threshold_policy":
                doc[key] = draw(st.sampled_from([{"kind": "midpoint"}, {"kind": "safety_factor", "factor": 1.5},
                                                 {"kind": "safety_factor", "factor": 1e6},
                                                 {"kind": "safety_factor", "factor": 1.0000001}]))
            elif key == "designed_matrix":
                doc[key] = draw(st.lists(st.lists(st.sampled_from([-1, 0, 1]), min_size=4, max_size=4),
                                         min_size=7, max_size=7))
            elif key == "noise":
                doc[key] = {"scale": draw(st.sampled_from([0.0, 0.5, 1.0, 3.0])), "seed": draw(st.sampled_from(
                    [0, 1, 2 ** 62 - 1])), "realizations": draw(st.integers(1, 2))}
            elif key == "parameters":
                name = draw(st.sampled_from(["kp", "kf", "a", "ka"]))
                lo, hi = {"kp": (0.1, 20.0), "kf": (0.5, 3.0), "a": (0.1, 100.0), "ka": (3.75, 11.25)}[name]
                doc[key] = {**doc.get(key, {}), name: draw(st.sampled_from(
                    [{"min": lo, "max": hi}, lo, hi, [lo, hi], {"min": lo - 1, "max": hi}]))}
            elif key == "maneuvers":
                doc[key] = draw(st.sampled_from([[], [{"kind": "doublet", "amplitude": {"min": -5.0, "max": 5.0},
                                                       "width_s": {"min": 0.5, "max": 3.0}, "onset_s": 1.0}],
                                                 [{"kind": "step", "amplitude": 0.0}],
                                                 [{"kind": "doublet", "amplitude": 5.0, "width_s": 0.0}]]))
            elif key == "faults":
                doc[key] = doc[key] + [draw(st.sampled_from([
                    {"fault": "fs1", "kind": "drift", "amplitude": {"min": -10.0, "max": 10.0}, "onset_s": 5.0},
                    {"fault": "fs3", "kind": "step", "amplitude": 5.0, "onset_s": {"min": 0.0, "max": 6.0}},
                    {"fault": "fs1", "kind": "bias", "amplitude": 0.0, "signs": [-1]}]))]
            elif key == "detection_window":
                doc[key] = {"delay_s": draw(st.sampled_from([0.0, 1.0, 6.9, 7.0])),
                            "length_s": draw(st.sampled_from([1e-9, 0.01, 5.0, 3600.0]))}
            elif key == "evaluation":
                doc[key] = {"alpha": draw(st.sampled_from([0, 0.2, 1e6])), "beta": draw(st.sampled_from([0, 0.2])),
                            "gamma": draw(st.sampled_from([1e-9, 0.2, 1e6]))}
            else:
                doc[key] = [{"name": "cell", "altitude_m": 300}]
        else:
            optional = [k for k in ("evaluation", "parameters", "maneuvers", "detection_window", "noise",
                                    "optimizer", "description") if k in doc]
            if optional:
                doc.pop(draw(st.sampled_from(optional)))
    d = doc.get("duration_s")
    if isinstance(d, (int, float)) and not isinstance(d, bool) and d > 30:
        doc["duration_s"] = 30.0         # keeps a run of the example to seconds
    return doc


def check_campaign_run(doc: dict, scratch: Path, use_out: bool) -> None:
    """Property 1b: a run ends with exit 0 and a finite, readable thresholds.yaml in the out folder, or in one line."""
    with workdir(scratch) as tmp:
        path = tmp / "in" / "campaign.yaml"
        path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")
        before = _entries(tmp)
        res = cli("run", path, "--quick", "--no-report", "--quiet", *(["--out", tmp / "out"] if use_out else []),
                  "--max-simulations", "600", cwd=tmp, limit=240)
        assert_contract(res, codes=(0, 2))
        assert_only_out_changed(before, tmp)
        _seen("campaign run", res.rc)
        event(f"run exit {res.rc}")
        if res.rc == 0:
            out = tmp / "out" if use_out else tmp / "out" / f"{doc['name']}-quick"
            assert_finite_thresholds(out / "thresholds.yaml")


@fuzz(ci=6, long=300)
@given(doc=runnable_campaigns(), use_out=st.booleans())
def test_campaigns_run_to_finite_thresholds_or_fail_in_one_line(doc, use_out, scratch):
    check_campaign_run(doc, scratch, use_out)


# ------------------------------------------------------------------ 1c. the known campaign bugs, pinned
_DROP = object()


def _tiny_with(**edits) -> dict:
    doc = copy.deepcopy(BASE)
    for dotted, value in edits.items():
        path = [int(k) if k.isdigit() else k for k in dotted.split("__")]
        if value is _DROP:
            del _get(doc, path[:-1])[path[-1]]
        else:
            _get(doc, path[:-1])[path[-1]] = value
    return doc


@pinned()
@given(blob=campaign_files())
@example(blob=yaml.safe_dump(_tiny_with(name=_DROP, duration_s="long")).encode())
def test_a_campaign_with_two_problems_is_refused_in_one_line(blob, scratch):
    check_campaign_file(blob, scratch)


@known("search-diverged-nlopt")
@pinned()
@given(doc=runnable_campaigns(), use_out=st.booleans())
@example(doc=_tiny_with(maneuvers__0__amplitude=1e308), use_out=True)
def test_pinned_a_simulation_that_diverges_inside_an_nlopt_search(doc, use_out, scratch):
    check_campaign_run(doc, scratch, use_out)


@known("range-width-overflow")
@pinned()
@given(doc=runnable_campaigns(), use_out=st.booleans())
@example(doc=_tiny_with(maneuvers__0__amplitude={"min": -1e308, "max": 1e308}, optimizer__method="monte_carlo"),
         use_out=True)
def test_pinned_a_search_range_wider_than_the_floats(doc, use_out, scratch):
    check_campaign_run(doc, scratch, use_out)


# ------------------------------------------------------------------ 1d. wcopt migrate (version-1 campaign files)
V1 = yaml.safe_load((DATA / "v1" / "paper_linear.yaml").read_text())
V1["model"] = str(MODEL)


@st.composite
def v1_files(draw):
    kind = draw(st.sampled_from(["as is", "mutated", "mutated", "mutated", "bytes"]))
    if kind == "as is":
        return _dump(V1, draw)
    if kind == "mutated":
        return _dump(draw(mutated_campaigns(V1)), draw)
    return draw(campaign_files(CAMPAIGN_KINDS["broken bytes"]))


def check_migrate(blob: bytes, exists: bool, force: bool, scratch: Path, folder: bool = True) -> None:
    """``wcopt migrate OLD --out NEW``: exit 0 and a campaign that wcopt reads, or exit 2 in one line."""
    with workdir(scratch) as tmp:
        old, new = tmp / "in" / "v1.yaml", tmp / "out" / "v2.yaml"
        old.write_bytes(blob)
        if folder or exists:
            new.parent.mkdir()
        if exists:
            new.write_text("kept\n")
        before = _entries(tmp)
        res = cli("migrate", old, "--out", new, *(["--force"] if force else []), cwd=tmp, limit=60)
        assert_contract(res, codes=(0, 2))
        assert_only_out_changed(before, tmp)
        assert old.read_bytes() == blob, "migrate changed its input"
        _seen("migrate", res.rc)
        event(f"migrate exit {res.rc}")
        if res.rc == 2:
            assert not exists or new.read_text() == "kept\n", "refused, yet --out was overwritten"
            assert exists or not new.exists(), "refused, yet --out was written"
            return
        assert not (exists and not force), "--out existed and no --force, yet exit 0"
        assert all(ln.startswith("wcopt: note: ") for ln in res.stderr_lines), res.stderr_lines
        check = cli("run", new, "--quick", "--quiet", "--out", tmp / "out" / "run", "--max-simulations", "0.5",
                    cwd=tmp, limit=60)
        assert_contract(check, codes=(2,))
        event("migrated file valid" if BUDGET_LINE.match(check.stderr_lines[0]) else "migrated file refused")


@fuzz(ci=12, long=600)
@given(blob=v1_files(), exists=st.booleans(), force=st.booleans(), folder=st.booleans())
def test_migrate_writes_a_readable_campaign_or_fails_in_one_line(blob, exists, force, folder, scratch):
    if "migrate-notes-before-error" in KNOWN_BUGS:      # only a --out that can be written
        force, folder = force or exists, True
    check_migrate(blob, exists, force, scratch, folder)


@known("migrate-notes-before-error")
@pinned()
@given(blob=v1_files(), exists=st.booleans())
@example(blob=(DATA / "v1" / "paper_linear.yaml").read_text().replace("../../../models/", f"{ROOT}/models/").encode(),
         exists=True)
def test_pinned_migrate_onto_an_existing_file_is_one_line(blob, exists, scratch):
    check_migrate(blob, exists, False, scratch)


@known("migrate-notes-before-error")
@pinned()
@given(blob=v1_files())
@example(blob=(DATA / "v1" / "paper_linear.yaml").read_text().replace("../../../models/", f"{ROOT}/models/").encode())
def test_pinned_migrate_into_a_missing_folder_is_one_line(blob, scratch):
    check_migrate(blob, False, False, scratch, folder=False)


# ================================================================== 2. wcopt gate
def _pick_residual(data, doc):
    names = list(doc.get("residuals") or {})
    return data.draw(st.sampled_from(names), label="residual") if names else None


ODD = st.one_of(st.sampled_from([math.nan, math.inf, -math.inf, None, -1.0, 0.0, 1e308, -1e308, 5e-324] * 2
                                + ["abc", "1.0", True, [], {}]), st.floats(-10, 10))


def _residual_edit(data, doc):
    res = doc.get("residuals")
    name = _pick_residual(data, doc)
    if name is None or not isinstance(res[name], dict):
        return "no residual to edit"
    r = res[name]
    what = data.draw(st.sampled_from(["rescale"] * 4 + ["odd number"] * 2 + ["converged"] * 2 + [
        "drop key", "unit", "feasible", "witness", "unknown key"]), label="residual edit")
    if what == "odd number":
        key = data.draw(st.sampled_from(["margin", "j_false", "j_detect", "threshold"]))
        r[key] = data.draw(ODD)
    elif what == "drop key":
        r.pop(data.draw(st.sampled_from(["margin", "j_false", "j_detect", "threshold", "feasible", "unit", "note",
                                         "witness_false", "witness_detect", "evidence"])), None)
    elif what == "rescale":       # a consistent new margin: better, worse or the same
        jf, m = r.get("j_false"), r.get("margin")
        if isinstance(jf, (int, float)) and isinstance(m, (int, float)) and math.isfinite(jf):
            if math.isinf(m) and data.draw(st.booleans()):
                m2 = data.draw(st.floats(0, 100))
            else:
                m2 = m * data.draw(st.one_of(st.sampled_from([0.0, 0.5, 0.9, 0.99, 0.999, 1.0, 1.001, 1.01, 1.5, 2.0,
                                                              -1.0]), st.floats(0, 3)))
            if not math.isnan(m2):
                r["margin"], r["j_detect"] = m2, jf + m2
                r["feasible"] = jf < jf + m2
                r["threshold"] = (0.5 * (2 * jf + m2) if math.isfinite(m2) else 1.2 * jf) if r["feasible"] else None
    elif what == "unit":
        r["unit"] = data.draw(st.sampled_from(["mm", "m", "", "deg", "mm/s", "MM", "mm\x1b[2J", 5, None, "x" * 200]))
    elif what == "feasible":
        r["feasible"] = data.draw(st.sampled_from(["true", "false", "yes", "no", 1, 0, None, not r.get("feasible")]))
    elif what == "converged":
        ev = r.get("evidence") or {}
        side = data.draw(st.sampled_from(sorted(ev) or ["j_false"]))
        if side in ev:
            ev[side]["convergence"]["converged"] = data.draw(st.sampled_from([True, False, "yes", None]))
    elif what == "witness":
        w = r.get("witness_false") or {}
        sc = w.get("scenario") or {}
        key = data.draw(st.sampled_from(["seed", "duration_s", "window_s", "parameters", "value"]))
        bad = {"seed": [-1, "1", 1.5, 2 ** 80], "duration_s": [0, -1, math.nan, math.inf],
               "window_s": [["a", "b"], [1.0], None], "parameters": [{"ka": math.nan}, {"": 1.0}, [], None],
               "value": [math.nan, "x", None]}[key]
        (w if key == "value" else sc)[key] = data.draw(st.sampled_from(bad))
    else:
        r[data.draw(KEYS)] = data.draw(SCALARS)
    return f"{name}: {what}"


def _file_edit(data, doc):
    what = data.draw(st.sampled_from(["hash"] * 3 + ["drop residual", "designed"] * 2 + [
        "empty residuals", "rename", "add residual", "faults", "schema", "unknown key", "provenance shape"]),
        label="file edit")
    res = doc.get("residuals")
    names = list(res or {})
    if what == "empty residuals":
        doc["residuals"] = {}
    elif what in ("rename", "drop residual", "add residual") and names:
        name = data.draw(st.sampled_from(names))
        new = data.draw(st.sampled_from(["r8", "R1", "r1 ", "r1\x1b[31m", "x" * 300, "r1.", "ř1", "r7"]))
        if what == "drop residual":
            del res[name]
        elif new not in res:
            entry = res[name] if what == "rename" else copy.deepcopy(res[name])
            doc["residuals"] = {(new if k == name and what == "rename" else k): v for k, v in res.items()}
            if what == "add residual":
                doc["residuals"][new] = entry
    elif what == "hash":
        prov = doc.get("provenance")
        part = prov.get(data.draw(st.sampled_from(["campaign", "model"]))) if isinstance(prov, dict) else None
        if isinstance(part, dict):
            part["sha256"] = data.draw(st.sampled_from(["0" * 64, "f" * 64, None, "", 5]))
    elif what == "provenance shape":
        shapes = [None, {}] + ([] if "gate-provenance-shape" in KNOWN_BUGS else ["abc", [1], 5])
        if data.draw(st.booleans()):
            doc["provenance"] = data.draw(st.sampled_from([None, {}, "abc", [1]]))
        elif isinstance(doc.get("provenance"), dict):
            doc["provenance"][data.draw(st.sampled_from(["campaign", "model"]))] = data.draw(st.sampled_from(shapes))
    elif what == "faults":
        f = list(doc.get("faults") or [])
        doc["faults"] = data.draw(st.sampled_from([f[::-1], f[:-1], f + ["fx"], [], "fs1", [1], f]))
    elif what == "designed":
        dm = doc.get("designed_matrix")
        if isinstance(dm, list) and dm and isinstance(dm[0], list) and dm[0]:
            i, j = data.draw(st.integers(0, len(dm) - 1)), data.draw(st.integers(0, len(dm[0]) - 1))
            choice = data.draw(st.sampled_from(["flip", "bad entry", "drop row", "add row", "empty"]))
            if choice == "flip":
                dm[i][j] = {-1: 0, 0: 1, 1: -1}.get(dm[i][j], 0)
            elif choice == "bad entry":
                dm[i][j] = data.draw(st.sampled_from([2, "1", None, 1.5]))
            elif choice == "drop row":
                del dm[i]
            elif choice == "add row":
                dm.append(list(dm[i]))
            else:
                doc["designed_matrix"] = []
    elif what == "schema":
        key = data.draw(st.sampled_from(["schema_version", "kind", "wcopt_version"]))
        vals = {"schema_version": [1, 2, 3, 0, -1, "2", 2.0, None, True], "kind": ["wcopt-threshold", "", None, 2],
                "wcopt_version": ["9.9.9", "", None, 2]}[key]
        if data.draw(st.booleans()):
            doc.pop(key, None)
        else:
            doc[key] = data.draw(st.sampled_from(vals))
    elif what == "unknown key":
        doc[data.draw(KEYS)] = data.draw(SCALARS)
    return what


def _render(data, doc, label: str) -> bytes:
    text = yaml.dump(doc, Dumper=_DUMPER, sort_keys=False, allow_unicode=True).encode("utf-8")
    how = data.draw(st.sampled_from(["as is"] * 16 + ["truncated", "bytes inserted", "random bytes", "empty"]),
                    label=f"{label} bytes")
    if how == "truncated":
        return text[:data.draw(st.integers(0, len(text)))]
    if how == "bytes inserted":
        at = data.draw(st.integers(0, len(text)))
        return text[:at] + data.draw(st.binary(min_size=1, max_size=16)) + text[at:]
    if how == "random bytes":
        return data.draw(st.binary(max_size=300))
    if how == "empty":
        return b""
    return text


def _f(x) -> float:
    return math.nan if x is None else float(x)


def _comparable(r: dict) -> bool:
    """The gate's documented rule: a margin it can compare (README "It fails closed")."""
    m, jf, jd = _f(r["margin"]), _f(r["j_false"]), _f(r["j_detect"])
    if math.isnan(m) or math.isnan(jf) or math.isnan(jd):
        return False
    if math.isinf(m):
        return m > 0 and jd == math.inf and math.isfinite(jf)
    if not math.isclose(m, jd - jf, rel_tol=1e-9, abs_tol=1e-12):
        return False
    return bool(r["feasible"]) == (jf < jd)


def _sha(doc: dict, what: str):
    part = (doc.get("provenance") or {}).get(what)
    return part.get("sha256") if isinstance(part, dict) else None


def _converged(r: dict):
    ev = r.get("evidence") or {}
    flags = [e["convergence"]["converged"] for e in (ev.get("j_false"), ev.get("j_detect")) if e]
    return None if not flags else all(flags)


def gate_oracle(old: dict, new: dict, allow: set, tol: float, relative: bool, require_converged: bool) -> bool:
    """Whether NEW must pass the gate against OLD, from the rules in README "Gating CI" and wcopt/gate.py's doc."""
    ro, rn = old["residuals"], new["residuals"]
    diffs = {w for w in ("campaign", "model") if _sha(new, w) != _sha(old, w)}
    if list(new["faults"]) != list(old["faults"]) or \
            [list(r) for r in new["designed_matrix"]] != [list(r) for r in old["designed_matrix"]]:
        diffs.add("campaign")
    if not rn or not ro or set(rn) != set(ro):
        diffs.add("residuals")
    if any(n in rn and rn[n]["unit"] != o["unit"] for n, o in ro.items()):
        diffs.add("units")
    if diffs - allow:
        return False
    for name, o in ro.items():
        n = rn.get(name)
        if n is None or not _comparable(o) or not _comparable(n):
            return False                       # missing, or a margin that cannot be compared
        om, nm = float(o["margin"]), float(n["margin"])
        change = 0.0 if om == nm else nm - om
        allowed = (tol * abs(om) if math.isfinite(om) else 0.0) if relative else tol
        if (o["feasible"] and not n["feasible"]) or -change > allowed:
            return False
    return not require_converged or all(_converged(r) is True for r in rn.values())


def _readable(path: Path) -> bool:
    from wcopt.errors import SpecError
    from wcopt.export import read_thresholds
    try:
        read_thresholds(path)
        return True
    except SpecError:
        return False
    except Exception:      # noqa: BLE001 - the CLI call below reports it as a crash
        return False


def _tolerance_ok(text: str) -> bool:
    try:
        v = float(text)
    except ValueError:
        return False
    return math.isfinite(v) and v >= 0


def _strict_json(text: str):
    def refuse(token):
        raise AssertionError(f"--json printed {token}, which is not JSON")
    return json.loads(text, parse_constant=refuse)


_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)     # libyaml: the same documents, ten times faster
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
_DOCS: dict = {}


def _doc(path: Path) -> dict:
    """A thresholds file as data (parsed once per path), a fresh copy each time."""
    if path not in _DOCS:
        _DOCS[path] = yaml.load(path.read_text(encoding="utf-8"), Loader=_LOADER)
    return copy.deepcopy(_DOCS[path])


GATE_FOCI = ("margin", "units", "hash", "residuals", "shrink", "any")


def _focus_edit(data, focus: str, old: dict, new: dict) -> str:
    """One edit of the kind the example is about (so that the ci profile covers every rule)."""
    doc = new if focus == "shrink" or data.draw(st.booleans(), label="focus on the new file") else old
    res = doc["residuals"]
    name = data.draw(st.sampled_from(list(res)), label="focus residual")
    r = res[name]
    if focus == "margin":
        key = data.draw(st.sampled_from(["margin", "j_false", "j_detect"]))
        r[key] = data.draw(st.sampled_from([math.nan, None, math.inf, -math.inf]))
        return f"{name}.{key} = {r[key]}"
    if focus == "units":
        r["unit"] = data.draw(st.sampled_from([u for u in ("m", "", "deg", "MM", "mm/s", "in") if u != r["unit"]]))
        return f"{name}.unit = {r['unit']!r}"
    if focus == "hash":
        what = data.draw(st.sampled_from(["campaign", "model"]))
        part = doc["provenance"][what]
        if data.draw(st.booleans()):
            part.pop("sha256", None)
        else:
            part["sha256"] = data.draw(st.sampled_from(["0" * 64, None, "", part.get("sha256", "") + "0"]))
        return f"provenance.{what}.sha256 = {part.get('sha256', '(removed)')!r}"
    if focus == "residuals":
        how = data.draw(st.sampled_from(["rename", "drop", "add", "empty"]))
        if how == "empty":
            doc["residuals"] = {}
        elif how == "drop":
            del res[name]
        else:
            doc["residuals"] = {("r9" if k == name and how == "rename" else k): v for k, v in res.items()}
            if how == "add":
                doc["residuals"]["r9"] = copy.deepcopy(r)
        return f"residuals: {how} {name}"
    if focus == "shrink":
        jf, m = float(r["j_false"]), float(r["margin"])
        m2 = data.draw(st.floats(0, 100)) if math.isinf(m) else m * data.draw(st.floats(0, 1.2))
        r["margin"], r["j_detect"], r["feasible"] = m2, jf + m2, jf < jf + m2
        r["threshold"] = 0.5 * (2 * jf + m2) if r["feasible"] else None
        return f"{name}.margin {m} -> {m2}"
    return "no focus"


def check_gate(data, focus: str, golden: Path, scratch: Path) -> None:
    gold, other = _doc(golden / "thresholds.yaml"), _doc(DATA / "thresholds_schema1.yaml")
    old = other if data.draw(st.sampled_from([False] * 9 + [True]), label="schema-1 baseline") else gold
    new = copy.deepcopy(gold)
    note(f"focus {focus}: {_focus_edit(data, focus, old, new)}")
    for doc, label in ((old, "baseline"), (new, "new")):
        n_edits = st.integers(0, 3) if focus == "any" else st.sampled_from([0, 0, 0, 1, 2])
        for _ in range(data.draw(n_edits, label=f"{label} edits")):
            edit = data.draw(st.sampled_from([_residual_edit, _residual_edit, _file_edit]))
            note(f"{label}: {edit(data, doc)}")
    allow = data.draw(st.lists(st.sampled_from(CHANGES), unique=True, max_size=4), label="allow")
    if data.draw(st.sampled_from([False] * 19 + [True]), label="odd --allow"):
        allow.append(data.draw(st.sampled_from(["bogus", "Model", "", "campaign,"])))
    tolerance = data.draw(st.sampled_from(["0", "0.01", "0.1", "1", "1e-12", "1e308", "-0.0"]) | st.floats(0, 2).map(repr)
                          if data.draw(st.sampled_from([True] * 9 + [False]), label="good --tolerance") else
                          st.sampled_from(["-1", "nan", "inf", "abc", "", "1e400", "-1e-300"]), label="tolerance")
    relative, converged, junit, as_json = (data.draw(st.booleans(), label=k)
                                           for k in ("relative", "require-converged", "junit", "json"))
    with workdir(scratch) as tmp:
        (tmp / "out").mkdir()
        p_old, p_new, p_xml = tmp / "in" / "old.yaml", tmp / "in" / "new.yaml", tmp / "out" / "gate.xml"
        p_old.write_bytes(_render(data, old, "baseline"))
        p_new.write_bytes(_render(data, new, "new"))
        argv = ["gate", p_new, "--baseline", p_old, f"--tolerance={tolerance}"]
        if data.draw(st.booleans(), label="allow comma-separated"):
            argv += [f"--allow={','.join(allow)}"] if allow else []
        else:
            argv += [f"--allow={a}" for a in allow]
        argv += (["--relative"] if relative else []) + (["--require-converged"] if converged else [])
        argv += (["--junit", p_xml] if junit else []) + (["--json"] if as_json else [])
        before = _entries(tmp)
        res = cli(*argv, limit=60)
        assert_contract(res, codes=(0, 1, 2))
        assert_only_out_changed(before, tmp)
        _seen("gate", res.rc)
        allowed = {a.strip() for x in allow for a in x.split(",") if a.strip()}
        flags_ok = (_tolerance_ok(tolerance) and allowed <= set(CHANGES)
                    and not (relative and float(tolerance) >= 1))     # a relative tolerance must be < 1
        if not flags_ok:
            assert res.rc == 2, f"bad flags {allow} / {tolerance!r}, yet exit {res.rc}"
            event("gate: bad flags")
        elif res.rc == 2:     # the gate reads both files with read_thresholds: one of them must be unreadable
            assert not (_readable(p_old) and _readable(p_new)), f"exit 2 on readable files: {res.stderr_lines}"
            event("gate: unreadable file")
        else:
            doc_old = yaml.load(p_old.read_bytes().decode("utf-8"), Loader=_LOADER)
            doc_new = yaml.load(p_new.read_bytes().decode("utf-8"), Loader=_LOADER)
            must_pass = gate_oracle(doc_old, doc_new, allowed, float(tolerance), relative, converged)
            event(f"gate: must {'pass' if must_pass else 'fail'}")
            assert res.rc == (0 if must_pass else 1), \
                f"the gate's rules say {'pass' if must_pass else 'fail'}, wcopt exited {res.rc}:\n{res.out}"
        if res.rc == 2:
            assert not p_xml.exists() and res.out == "", "bad input, yet a result was written"
            return
        if junit:
            root = ET.parse(p_xml).getroot()
            assert root.tag == "testsuites" and len(root.findall("testsuite")) == 1
            suite = root.find("testsuite")
            failures = list(root.iter("failure"))
            assert int(suite.get("failures")) == len(failures) and (res.rc == 0) == (not failures)
            assert int(suite.get("tests")) == len(list(suite.iter("testcase")))
        if as_json:
            doc = _strict_json(res.out)
            assert doc["passed"] == (res.rc == 0) and (doc["regressions"] == 0) == (res.rc == 0)


@pytest.mark.parametrize("focus", GATE_FOCI)
@fuzz(ci=10, long=500)
@given(data=st.data())
def test_gate_passes_exactly_what_its_rules_pass(focus, data, golden, scratch):
    check_gate(data, focus, golden, scratch)


def check_thresholds_readers(data, golden: Path, scratch: Path) -> None:
    """The other readers of thresholds files: ``simulate --witness`` and ``detectability --thresholds``."""
    doc = _doc(golden / "thresholds.yaml")
    for _ in range(data.draw(st.integers(1, 3), label="edits")):
        edit = data.draw(st.sampled_from([_residual_edit, _residual_edit, _file_edit]))
        note(edit(data, doc))
    with workdir(scratch) as tmp:
        path = tmp / "in" / "thresholds.yaml"
        path.write_bytes(_render(data, doc, "thresholds"))
        name = data.draw(st.sampled_from(["r1", "r4", "r7", "r9", ""]), label="witness residual")
        side = data.draw(st.sampled_from(["false", "detect"]), label="witness side")
        before = _entries(tmp)
        res = cli("simulate", MODEL, "--witness", f"{path}:{name}:{side}", "--json", cwd=tmp, limit=120)
        assert_contract(res, codes=(0, 1, 2))      # 1: the replay is not bit-identical
        _seen("simulate --witness", res.rc)
        if res.rc in (0, 1):
            replay = _strict_json(res.out)["witness"]
            assert replay["identical"] == (res.rc == 0), replay
        res = cli("detectability", MODEL, "--thresholds", path, "--json", cwd=tmp, limit=120)
        assert_contract(res, codes=(0, 2))
        _seen("detectability --thresholds", res.rc)
        if res.rc == 0:
            _strict_json(res.out)
        assert_only_out_changed(before, tmp)


@fuzz(ci=8, long=400)
@given(data=st.data())
def test_simulate_and_detectability_read_thresholds_files_safely(data, golden, scratch):
    check_thresholds_readers(data, golden, scratch)


@known("gate-provenance-shape")
@pinned()
@given(shape=st.sampled_from(["abc", [1], 5]))
@example(shape="abc")
def test_pinned_the_gate_and_a_provenance_entry_that_is_not_a_mapping(shape, golden, scratch):
    doc = yaml.safe_load((golden / "thresholds.yaml").read_text(encoding="utf-8"))
    doc["provenance"]["campaign"] = shape
    with workdir(scratch) as tmp:
        p = tmp / "in" / "new.yaml"
        p.write_text(yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")
        res = cli("gate", p, "--baseline", golden / "thresholds.yaml")
        assert_contract(res, codes=(1, 2))


# ================================================================== 3. store rows
FINITE_HEX = st.floats(-1e6, 1e6).map(float.hex)
NONFINITE_HEX = st.sampled_from(["nan", "inf", "-inf", "nan:7ff8000000000001", "nan:fff0000000000001"])
BROKEN_HEX = st.sampled_from(["0x1.8p", "0x", "0x1.", "", "abc", "1.5e3", "nan:zz", "nan:", "0x1.0p+2 ", "--0x1p0",
                              "0x1.8p+1\x00", "١"])
OVERFLOW = st.sampled_from(["0x1p+99999", 10 ** 400, -(10 ** 400), "nan:1ffffffffffffffff", "nan:-1"])
WRONG_TYPE = st.one_of(st.floats(), st.booleans(), st.none(), st.just([]), st.just({}), st.integers(-5, 5))


def _elements(nonfinite: bool):
    """Elements of a stored list; non-finite ones only where wcopt must cope with them today."""
    parts = [FINITE_HEX, BROKEN_HEX, WRONG_TYPE]
    if nonfinite or "store-nonfinite" not in KNOWN_BUGS:
        parts.append(NONFINITE_HEX)
    if "store-overflow" not in KNOWN_BUGS:
        parts.append(OVERFLOW)
    return st.one_of(*parts)


def _seven(elem):
    return st.lists(elem, min_size=7, max_size=7)


def _rows(sup, other):
    """values_json of the engine's shape: per residual sup, sup_t, wmin and wmin_t."""
    return st.fixed_dictionaries({"sup": _seven(sup), "sup_t": _seven(other), "wmin": _seven(other),
                                  "wmin_t": _seven(other)}, optional={"stall": st.integers(0, 3)}).map(json.dumps)


def _misshapen(elem):
    """values_json that decodes but has another shape: keys missing or extra, lists too short or long, no mapping."""
    return st.one_of(st.dictionaries(st.sampled_from(["sup", "sup_t", "wmin", "wmin_t", "x"]),
                                     st.lists(elem, max_size=9) | elem, max_size=5),
                     st.fixed_dictionaries({k: st.lists(elem, min_size=6, max_size=8)
                                            for k in ("sup", "sup_t", "wmin", "wmin_t")}),
                     st.lists(elem, max_size=8), elem).map(json.dumps)


VALUES_JSON = st.one_of(
    _rows(FINITE_HEX, FINITE_HEX | st.just("nan")),                # well formed: a forged result
    _rows(_elements(False), _elements(True)),                      # the right shape, hostile numbers
    _misshapen(FINITE_HEX), _misshapen(FINITE_HEX), _misshapen(_elements(False)),
    st.sampled_from(["", "{", "[" * 3000, "null", '{"sup": [', "NaN", '"0x1p0"', "1", "{}"]),
)
_X_ELEMENT = st.one_of(FINITE_HEX, BROKEN_HEX, WRONG_TYPE, *([] if "store-nonfinite" in KNOWN_BUGS else [NONFINITE_HEX]),
                       *([] if "store-overflow" in KNOWN_BUGS else [OVERFLOW]))
X_KEY = st.one_of(
    st.lists(FINITE_HEX, min_size=2, max_size=2).map(json.dumps),  # the family's two variables
    st.lists(FINITE_HEX, min_size=2, max_size=2).map(json.dumps),
    st.lists(_X_ELEMENT, min_size=2, max_size=2).map(json.dumps),
    st.lists(FINITE_HEX, max_size=5).map(json.dumps),
    st.sampled_from(["", "not json", "{}", "null", "[" * 3000, '"0x1p0"', "[[]]"]),
)
SEEDS = st.one_of(st.integers(0, 2 ** 70).map(str), st.sampled_from(["", "abc", "1.5", " 1", "1e3", "0x10", "٣"]),
                  st.integers(0, 10), *([] if "store-nonfinite" in KNOWN_BUGS else [st.integers(-2 ** 70, -1).map(str)]))
WALL = st.one_of(st.floats(0, 10), st.sampled_from([-1.0, 1e308, "abc", "", "1.5", math.inf]))
EXTRA = st.sampled_from(["{}", "[1]", "null", "not json", '{"a": [1, 2]}', "[" * 3000, "1"])
ODD_IDS = ["nope", "", "m0:step/fault-free/", "\x1b[31m", "m0:step/FAULT-FREE", "m0:step/fault-free/r1:false"]


def _result_json(data, good: dict) -> str:
    """A done row's result: the right shape with odd numbers, or (while not a known bug) the wrong shape."""
    shapes = ["odd number", "x length", "not json"]
    if "store-done-shape" not in KNOWN_BUGS:
        shapes += ["drop key", "wrong type", "not a mapping", "bad runs"]
    how = data.draw(st.sampled_from(shapes), label="done edit")
    r = copy.deepcopy(good)
    if how == "odd number":
        r[data.draw(st.sampled_from(["fun", "tolerance"]))] = data.draw(
            st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -0.0, 0.0]) | st.floats(-10, 10))
    elif how == "x length":
        r["x"] = data.draw(st.lists(st.floats(-10, 10), max_size=4))
    elif how == "not json":
        return data.draw(st.sampled_from(["", "{", "[" * 3000, "nope"]))
    elif how == "drop key":
        r.pop(data.draw(st.sampled_from(sorted(r))))
    elif how == "wrong type":
        r[data.draw(st.sampled_from(sorted(r)))] = data.draw(st.sampled_from(["abc", None, [1], {}, True]))
    elif how == "not a mapping":
        return data.draw(st.sampled_from(["[1, 2]", "null", "1", '"x"', "{}"]))
    else:
        r["runs"] = data.draw(st.sampled_from([[[1]], "abc", [[0, "m", "x", 1, []]], [None]]))
    return json.dumps(r)


STORE_FOCI = {"forged rows": ["forge row"],
              "evaluation rows": ["insert row", "update row", "insert row", "update row", "delete"],
              "done rows": ["done", "done", "insert row", "update row"],
              "header and file": ["header", "raw", "insert row"]}


def _attack(data, conn: sqlite3.Connection, kinds) -> str:
    """One hostile write into a store (through sqlite3, as a person editing the file would)."""
    what = data.draw(st.sampled_from(kinds), label="attack")
    ids = [r[0] for r in conn.execute("SELECT id FROM evaluations")]
    families = sorted({r[0] for r in conn.execute("SELECT family_id FROM evaluations")})
    done = sorted(r[0] for r in conn.execute("SELECT subproblem_id FROM done"))
    sid = data.draw(st.sampled_from(families * 3 + ODD_IDS), label="subproblem id")
    if what == "forge row":      # decodes, so only the engine's own checks stand between it and the results
        fam = data.draw(st.sampled_from(families), label="family")
        points = sorted(r[0] for r in conn.execute("SELECT x_key FROM evaluations WHERE family_id = ?", (fam,)))
        row = (fam, data.draw(st.sampled_from(points), label="x_key"),        # a point of the family, in its box
               data.draw(st.one_of(_rows(FINITE_HEX, FINITE_HEX | st.just("nan")), _misshapen(FINITE_HEX)),
                         label="values_json"), "1", 0.0, "{}")
        conn.execute("INSERT INTO evaluations (family_id, x_key, values_json, seed, wall_time_s, extra_json) "
                     "VALUES (?, ?, ?, ?, ?, ?)", row)
        return f"forge {row!r:.300}"
    if what == "insert row":
        row = (sid, data.draw(X_KEY, label="x_key"), data.draw(VALUES_JSON, label="values_json"),
               data.draw(SEEDS, label="seed"), data.draw(WALL, label="wall"), data.draw(EXTRA, label="extra"))
        conn.execute("INSERT INTO evaluations (family_id, x_key, values_json, seed, wall_time_s, extra_json) "
                     "VALUES (?, ?, ?, ?, ?, ?)", row)
        return f"insert {row!r:.300}"
    if what == "update row":
        col = data.draw(st.sampled_from(["family_id", "x_key", "values_json", "seed", "wall_time_s",
                                         "extra_json"]), label="column")
        value = {"family_id": st.just(sid), "x_key": X_KEY, "values_json": VALUES_JSON, "seed": SEEDS,
                 "wall_time_s": WALL, "extra_json": EXTRA}[col]
        rid, v = data.draw(st.sampled_from(ids), label="row"), data.draw(value, label="value")
        conn.execute(f"UPDATE evaluations SET {col} = ? WHERE id = ?", (v, rid))
        return f"update row {rid} {col} = {v!r:.200}"
    if what == "done":
        how = data.draw(st.sampled_from(["edit", "edit", "unknown id", "delete"]), label="done")
        target = data.draw(st.sampled_from(done), label="done id")
        good = json.loads(conn.execute("SELECT result_json FROM done WHERE subproblem_id = ?", (target,)).fetchone()[0])
        if how == "delete":
            conn.execute("DELETE FROM done WHERE subproblem_id = ?", (target,))
            return f"delete done {target}"
        text = _result_json(data, good)
        if how == "unknown id":
            conn.execute("INSERT OR REPLACE INTO done VALUES (?, ?)", (sid if sid not in done else "nope", text))
        else:
            conn.execute("UPDATE done SET result_json = ? WHERE subproblem_id = ?", (text, target))
        return f"done {how} {target}: {text[:200]}"
    if what == "header":
        key = data.draw(st.sampled_from(["schema_version", "campaign_hash", "campaign_name", "wcopt_version",
                                         "created_utc"]), label="header key")
        if data.draw(st.booleans(), label="delete header key"):
            conn.execute("DELETE FROM header WHERE key = ?", (key,))
            return f"delete header {key}"
        v = data.draw(st.sampled_from(["", "2", "0", "x" * 64, "\x1b[31m", "1 "]) | CONTROL_TEXT, label="header value")
        conn.execute("UPDATE header SET value = ? WHERE key = ?", (v, key))
        return f"header {key} = {v!r}"
    if what == "delete":
        n = data.draw(st.integers(1, 5), label="rows deleted")
        conn.execute("DELETE FROM evaluations WHERE id IN (SELECT id FROM evaluations ORDER BY random() LIMIT ?)",
                     (n,))
        return f"delete {n} rows"
    return "raw"       # applied to the file after the connection is closed


def _damage_file(data, path: Path) -> str:
    blob = bytearray(path.read_bytes())
    if data.draw(st.booleans(), label="truncate"):
        k = data.draw(st.integers(0, len(blob) - 1), label="length")
        path.write_bytes(bytes(blob[:k]))
        return f"truncated to {k} bytes"
    at = data.draw(st.integers(0, len(blob) - 1), label="offset")
    junk = data.draw(st.binary(min_size=1, max_size=64), label="junk")
    blob[at:at + len(junk)] = junk
    path.write_bytes(bytes(blob))
    return f"{len(junk)} bytes overwritten at {at}"


def check_store(data, kinds, golden: Path, scratch: Path) -> None:
    tiny_before = TINY.read_bytes()
    with workdir(scratch) as tmp:
        out = tmp / "out"
        shutil.copytree(golden, out)
        store = out / "store.sqlite"
        conn = sqlite3.connect(store)
        raw = False
        try:
            for _ in range(data.draw(st.integers(1, 3), label="attacks")):
                try:
                    told = _attack(data, conn, kinds)
                except sqlite3.Error as exc:       # a write SQLite itself refuses (NOT NULL...) changes nothing
                    told = f"refused by sqlite: {exc}"
                raw |= told == "raw"
                note(told)
            conn.commit()
        finally:
            conn.close()
        if raw:
            note(_damage_file(data, store))
        for name in ("thresholds.yaml", "subproblems.json", "report.md", "margins.png"):
            (out / name).unlink(missing_ok=True)        # `wcopt report` then rebuilds them from the store
        before = _entries(tmp)
        res = cli("report", out, limit=180)
        assert_contract(res, codes=(0, 2))
        assert_only_out_changed(before, tmp)
        _seen("store report", res.rc)
        event(f"report exit {res.rc}")
        if res.rc == 0:
            assert_finite_thresholds(out / "thresholds.yaml")
            assert (out / "report.html").is_file()
        before = _entries(tmp)
        res = cli("run", TINY, "--quick", "--no-report", "--quiet", "--out", out, limit=180)
        assert_contract(res, codes=(0, 2))
        assert_only_out_changed(before, tmp)
        _seen("store run", res.rc)
        event(f"resume exit {res.rc}")
        if res.rc == 0:
            assert_finite_thresholds(out / "thresholds.yaml")
    assert TINY.read_bytes() == tiny_before


@pytest.mark.parametrize("focus", [f for f in STORE_FOCI if f != "forged rows"])
@fuzz(ci=2, long=200)
@given(data=st.data())
def test_hostile_store_rows_give_finite_results_or_one_line(focus, data, golden, scratch):
    check_store(data, STORE_FOCI[focus], golden, scratch)


@fuzz(ci=3, long=300)
@given(data=st.data())
def test_forged_store_rows_give_finite_results_or_one_line(data, golden, scratch):
    """Rows that decode: only the engine's own checks stand between them and the thresholds."""
    check_store(data, STORE_FOCI["forged rows"], golden, scratch)


def _pinned_store(golden: Path, scratch: Path, sql: str, args: tuple, commands=("run", "report")) -> list:
    """A store with one hostile write; each command must keep the contract. Returns the results."""
    results = []
    with workdir(scratch) as tmp:
        out = tmp / "out"
        shutil.copytree(golden, out)
        with contextlib.closing(sqlite3.connect(out / "store.sqlite")) as conn:
            conn.execute(sql, args)
            conn.commit()
        for command in commands:
            for name in ("thresholds.yaml", "subproblems.json"):
                (out / name).unlink(missing_ok=True)
            argv = ("report", out) if command == "report" else ("run", TINY, "--quick", "--no-report", "--quiet",
                                                                "--out", out)
            res = cli(*argv)
            assert_contract(res, codes=(0, 2))
            if res.rc == 0:
                assert_finite_thresholds(out / "thresholds.yaml")
            results.append(res)
    return results


def _refusals(results) -> list:
    """(exit code, first stderr line) of each command run on a hand-edited store."""
    return [(res.rc, res.stderr_lines[0] if res.stderr_lines else "") for res in results]


_ROW = ("INSERT INTO evaluations (family_id, x_key, values_json, seed, wall_time_s, extra_json) "
        "VALUES (?, ?, ?, ?, 0.0, '{}')")
_ONE = ["0x1.0p+0"] * 7


def _values(sup) -> str:
    return json.dumps({"sup": sup, "sup_t": _ONE, "wmin": _ONE, "wmin_t": _ONE})


@known("store-done-shape")
@pinned()
@given(result=st.sampled_from(["{}", "[1, 2]", '{"fun": null}']))
@example(result="{}")
def test_pinned_a_done_row_of_the_wrong_shape(result, golden, scratch):
    refusals = _refusals(_pinned_store(golden, scratch, "UPDATE done SET result_json = ? WHERE subproblem_id = ?",
                                        (result, "m0:step/fault-free/r1:false")))
    assert refusals and all(rc == 2 for rc, _ in refusals), f"a malformed store row was taken as a result: {refusals}"
    assert all("store.sqlite" in line and "is malformed" in line for _, line in refusals), refusals


@known("store-nonfinite")
@pinned()
@given(sup=st.sampled_from(["inf", "nan"]))
@example(sup="inf")
def test_pinned_an_infinite_sup_in_a_store_row(sup, golden, scratch):
    refusals = _refusals(_pinned_store(golden, scratch, _ROW, ("m0:step/fault-free", json.dumps(
        ["0x1.0p+2", "0x0.0p+0"]), _values([sup] * 7), "1"), commands=("run",)))
    assert refusals and all(rc == 2 for rc, _ in refusals), f"a malformed store row was taken as a result: {refusals}"
    assert all("store.sqlite" in line and "not a finite number" in line for _, line in refusals), refusals


@known("store-nonfinite")
@pinned()
@given(seed=st.integers(-10, -1))
@example(seed=-7)
def test_pinned_a_negative_seed_in_the_row_that_defines_a_bound(seed, golden, scratch):
    refusals = _refusals(_pinned_store(golden, scratch, _ROW, ("m0:step/fault-free", json.dumps(
        ["0x1.0p+2", "0x0.0p+0"]), _values(["0x1.0p+100"] * 7), str(seed)), commands=("run",)))
    assert refusals and all(rc == 2 for rc, _ in refusals), f"a malformed store row was taken as a result: {refusals}"
    assert all("store.sqlite" in line and "negative noise seed" in line for _, line in refusals), refusals


@known("store-overflow")
@pinned()
@given(sup=OVERFLOW)
@example(sup=10 ** 400)
@example(sup="nan:1ffffffffffffffff")
def test_pinned_an_overflowing_number_in_a_store_row(sup, golden, scratch):
    refusals = _refusals(_pinned_store(golden, scratch, _ROW, ("m0:step/fault-free", json.dumps(
        ["0x1.0p+2", "0x0.0p+0"]), _values([sup] * 7), "1"), commands=("run",)))
    assert refusals and all(rc == 2 for rc, _ in refusals), f"a malformed store row was taken as a result: {refusals}"
    assert all("store.sqlite" in line and ("not a stored float" in line or "too large for a float" in line)
               for _, line in refusals), refusals


@known("store-point-shape")
@pinned()
@given(x=st.sampled_from([["0x1.0p+2"], ["0x1.0p+2", "0x0.0p+0", "0x1.0p+0"], ["0x1.0p+40", "0x1.0p+40"]]))
@example(x=["0x1.0p+2"])
@example(x=["0x1.0p+40", "0x1.0p+40"])
def test_pinned_a_store_row_whose_point_is_not_of_its_family(x, golden, scratch):
    needle = "outside its family's box" if len(x) == 2 else "coordinates"
    refusals = _refusals(_pinned_store(golden, scratch, _ROW, ("m0:step/fault-free", json.dumps(x),
                                                                _values(_ONE), "1"), commands=("run",)))
    assert refusals and all(rc == 2 for rc, _ in refusals), f"a malformed store row was taken as a result: {refusals}"
    assert all("store.sqlite" in line and needle in line for _, line in refusals), refusals


@known("report-imports-recorded-model")
@pinned()
@given(rebuild=st.booleans(), command=st.sampled_from(["report", "validate"]))
@example(rebuild=True, command="report")
@example(rebuild=False, command="validate")
def test_pinned_report_runs_no_model_that_only_the_folder_names(rebuild, command, golden, scratch):
    """An edited run.json names another campaign, whose model writes a file: report and validate must not
    run it (only a campaign the user names, or one they ran here, is imported: wcopt.runrecord)."""
    with workdir(scratch) as tmp:
        out = tmp / "out"
        shutil.copytree(golden, out)
        model = tmp / "in" / "model.py"
        model.write_text(f"from pathlib import Path\nPath({str(tmp / 'ran')!r}).write_text('model code ran')\n"
                         f"import importlib.util\n_s = importlib.util.spec_from_file_location('m', {str(MODEL)!r})\n"
                         "_m = importlib.util.module_from_spec(_s)\n_s.loader.exec_module(_m)\nbuild = _m.build\n")
        campaign = tmp / "in" / "campaign.yaml"
        campaign.write_text(yaml.safe_dump({**BASE, "model": str(model)}, sort_keys=False))
        info = json.loads((out / "run.json").read_text())
        (out / "run.json").write_text(json.dumps({**info, "campaign_file": str(campaign)}))
        if rebuild:
            (out / "thresholds.yaml").unlink()
        before = _entries(tmp)
        res = cli("report", out) if command == "report" else cli("validate", out, "--epsilon", "0.5", "--beta", "0.5")
        assert_contract(res, codes=(0, 2))
        assert_only_out_changed(before, tmp)
        assert not (tmp / "ran").exists(), "the model that only run.json names was imported"
        if res.rc == 2:      # refused: the line says how to trust a campaign
            assert "--campaign FILE" in res.err


# ================================================================== the properties are not vacuous
def test_the_properties_saw_both_sides_of_each_contract():
    """Each generator reached both outcomes of its contract (run after the properties, skipped alone)."""
    if not {"campaign", "gate", "store run"} <= SEEN.keys():
        pytest.skip("run with the property tests above")
    assert SEEN["campaign"] == {"valid", "refused"}, SEEN
    assert {0, 1, 2} <= SEEN["gate"], SEEN
    assert {0, 2} <= SEEN["store run"] | SEEN.get("store report", set()), SEEN
