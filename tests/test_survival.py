"""Survival tier: `wcopt run` under kills, signals, a full disk and a second writer.

Every fault is injected into a real `python -m wcopt.cli run CAMPAIGN --out OUT` process (the
"victim") at a random point, and the folder is then resumed to completion and compared with an
uninterrupted reference run of the same campaign (a module-scoped fixture, run once):

1. **SIGKILL** after a random number of committed store rows (a chain of one to three kills for
   the later examples), and at random wall-clock moments (a random delay after a randomly drawn
   anchor: process start, folder lock taken, store created, search finished, each output file
   appearing), the first example always inside the output-writing phase.
2. **SIGINT, SIGTERM, SIGHUP** at random moments (same anchors): the victim must exit within a
   few seconds, non-zero, with at most two stderr lines and no traceback.
3. **A full disk**, in a private mount namespace on a small tmpfs (`unshare -m`, skipped when
   that is not allowed): a random tmpfs size that fills while the store is created, or a tmpfs
   filled by a helper process at a random point of the search or of the output phase. The
   victim must exit 2 with exactly one `wcopt: error:` line; the folder is copied out of the
   namespace (`cp -a`), must hold no truncated output and must resume on the real disk. What each
   message says about the store is recorded (``-rA`` shows it): when the store is intact, the
   message must say so, and must never tell the user to delete it.
4. **Two concurrent runs** on one folder (fresh, or left by a kill): exactly one proceeds, the
   other exits 2 with one line saying the folder is "in use".

After every resume: thresholds.yaml equals the reference exactly (every value of every residual:
J^f, J^d, J_th, margin, feasibility, witnesses, evidence; the provenance except the wall time
and the simulated/reused counts), the store holds exactly the reference's rows (same
(subproblem, point, seed) keys, bit-identical values, no duplicate, no lost row, every row
committed before a fault still there), the same finished subproblems with the same results,
and subproblems.json and report.md (but its timing) equal the reference's. While a victim runs
and after it dies, a watcher thread checks that every thresholds.yaml, run.json and
subproblems.json that exists parses and that report.md is non-empty.

Randomness is seeded (``random.Random`` with seeds from the fixed list ``SEEDS``): a run is
reproducible, and a failing example names its seed in its test id. ``WCOPT_FUZZ_EXAMPLES``
(default 1) sets the number of examples of each test; ``WCOPT_FUZZ_SEED=S`` runs only seed S.
The default tier (tiny linear campaign with ``--quick``) takes about a minute on a 2-core
machine; the long version, with the slow tests (the nonlinear campaign with its noise
confirmation, fresh-process resumes, and the report phase), is

    WCOPT_FUZZ_EXAMPLES=200 python -m pytest -p no:cacheprovider tests/test_survival.py -m "slow or not slow"

Each open wcopt bug that this tier found (``KNOWN_BUGS`` says what each is) is shown by a
deterministic ``xfail(strict=True)`` test. The random tests recognise exactly those failure
signatures and report them as a ``KnownBugWarning`` instead of failing, so that they keep
looking for new ones; once a bug is fixed, its xfail test passes (and fails the suite as an
XPASS until its mark is removed) and the matching tolerance should go, as it went for the
bugs listed as fixed under ``KNOWN_BUGS``.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import random
import re
import shutil
import signal
import sqlite3
import subprocess
import sys
import threading
import time
import warnings
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import yaml

from wcopt.cli import main
from wcopt.errors import SpecError
from wcopt.runrecord import read_subproblems
from wcopt.store import EvaluationStore

DATA = Path(__file__).resolve().parent / "data"
TINY = DATA / "tiny.yaml"          # linear, 28 subproblems; with --quick 86 simulations
NL_TINY = DATA / "nl_tiny.yaml"    # nonlinear, noise and confirmation; 970 simulations
QUICK = ("--quiet", "--no-report", "--quick")
FULL = ("--quiet", "--no-report")
WITH_REPORT = ("--quiet", "--quick")

EXIT_WITHIN_S = 30.0       # "within seconds" of a signal: ~1-3 s at load 5, with room for a loaded CI machine
TIMEOUT_S = 300.0          # no victim may ever hang the suite

SEEDS = (7, 1009, 31337, 4242, 65537, 271828, 314159, 8675309, 1234567, 99991, 13, 2718, 577, 1618, 4099,
         20011, 65521, 104729, 7919, 3571)


def _examples() -> list:
    """``(index, seed)`` of each example: WCOPT_FUZZ_EXAMPLES of them from SEEDS (extended past it)."""
    if os.environ.get("WCOPT_FUZZ_SEED"):
        return [pytest.param((1, int(os.environ["WCOPT_FUZZ_SEED"])), id=f"seed{os.environ['WCOPT_FUZZ_SEED']}")]
    n = max(1, int(os.environ.get("WCOPT_FUZZ_EXAMPLES", "1")))
    seeds = list(SEEDS) + [1_000_003 + 7919 * i for i in range(max(0, n - len(SEEDS)))]
    return [pytest.param((i, s), id=f"seed{s}") for i, s in enumerate(seeds[:n])]


EXAMPLES = _examples()

#: Open wcopt bugs that this tier found, each shown by an ``xfail(strict=True)`` test below.
KNOWN_BUGS: dict = {}      # none open
# Found by this tier and fixed in wcopt while it was written (their tests below are now plain regression
# tests, and the random tests no longer tolerate them):
#   KB1  SIGINT while the CLI still imported (before main()'s try) printed a Python traceback;
#   KB6  a full disk as the search ended (subproblems.json, run.json) said nothing of the store;
#   KB2  a full disk while the store is created linked a truncated store.sqlite into place, and every later
#        run refused it and said to delete it;
#   KB3  margins.png (and the report's PNGs) were written in place by savefig: a kill or a full disk left a
#        truncated PNG;
#   KB4  a full disk while margins.png was written was an "internal error OSError ... please report it";
#   KB5  a full disk when an intact store was opened said "not a valid wcopt evaluation store ... delete the
#        store to start the campaign over";
#   KB6  (partly) a full disk while thresholds.yaml, report.md or a PNG was written said nothing of the store;
#   KB7  SIGINT while the kernel loads (the first evaluation, inside nlopt's objective) became nlopt.ForcedStop,
#        which wcopt.optimize accepted as the end of the search: the subproblem was stored as done after one
#        evaluation and the run went on and exited 0 with another result (or ended as "internal error
#        SystemError/KeyError", exit 2).


class KnownBugWarning(UserWarning):
    """A random example hit the signature of a bug listed in KNOWN_BUGS."""


def _known(bug: str, detail: str) -> None:
    if bug not in KNOWN_BUGS:       # fixed: its signature is a failure again
        pytest.fail(f"{bug} (fixed) is back: {detail}")
    warnings.warn(f"{bug}: {KNOWN_BUGS[bug]} [{detail}]", KnownBugWarning, stacklevel=2)


# ============================================================================ running wcopt

def _argv(campaign: Path, out: Path, args) -> list[str]:
    return [sys.executable, "-m", "wcopt.cli", "run", str(campaign), "--out", str(out), *args]


def _wrap_default_signals(argv: list[str]) -> list[str]:
    """Run ``argv`` with SIGINT/SIGTERM/SIGHUP at their defaults, even if this process ignores them
    (pytest started in the background of a non-interactive shell inherits SIGINT ignored, and so
    would the victims)."""
    sigs = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
    if all(signal.getsignal(s) is not signal.SIG_IGN for s in sigs):
        return argv
    code = ("import os, signal, sys\n"
            "for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP): signal.signal(s, signal.SIG_DFL)\n"
            "os.execvp(sys.argv[1], sys.argv[1:])")     # argv[0] may be a bare name (unshare): searched in PATH
    return [sys.executable, "-c", code, *argv]


def _in_process(campaign: Path, out: Path, args) -> tuple[int, str, str]:
    """`wcopt run` through :func:`wcopt.cli.main` in this process (warm imports: about 1.5 s)."""
    o, e = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(o), contextlib.redirect_stderr(e):
        rc = main(["run", str(campaign), "--out", str(out), *args])
    return rc, o.getvalue(), e.getvalue()


def _in_subprocess(campaign: Path, out: Path, args) -> tuple[int, str, str]:
    p = subprocess.run(_wrap_default_signals(_argv(campaign, out, args)), capture_output=True, text=True,
                       timeout=TIMEOUT_S)
    return p.returncode, p.stdout, p.stderr


def _resume(campaign: Path, out: Path, args, fresh_process: bool = False) -> None:
    rc, _, err = (_in_subprocess if fresh_process else _in_process)(campaign, out, args)
    assert rc == 0 and "wcopt: error" not in err, f"resume of {out} failed (exit {rc}): {err.strip()}"


class RowCounter:
    """Committed rows of a store that a victim writes: one light read-only connection, opened once the
    store exists (EvaluationStore.open would run an integrity check at every poll)."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.conn = None

    def __call__(self) -> int:
        try:
            if self.conn is None:
                if not self.path.exists():
                    return 0
                self.conn = sqlite3.connect(f"file:{self.path}?mode=ro", uri=True, timeout=0.05)
            return self.conn.execute("SELECT count(*) FROM evaluations").fetchone()[0]
        except sqlite3.Error:
            self.close()
            return 0

    def close(self) -> None:
        if self.conn is not None:
            self.conn.close()
            self.conn = None


def _progress(out: Path) -> int:
    """Subproblems done according to run.log (its "[done/total]" lines)."""
    try:
        text = (out / "run.log").read_text(encoding="utf-8", errors="replace")
    except OSError:
        return 0
    return max([int(m.group(1)) for m in re.finditer(r"\[(\d+)/\d+\]", text)] or [0])


# ============================================================================ what a folder holds

def _canon(v):
    """A comparable form: floats by their hex (NaN equals NaN), containers recursively."""
    if isinstance(v, float):
        return v.hex()
    if isinstance(v, dict):
        return {str(k): _canon(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_canon(x) for x in v]
    return v


def _load_yaml(text: str):
    return yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))


def _check_thresholds(text: str) -> None:
    doc = _load_yaml(text)
    assert isinstance(doc, dict) and doc.get("kind") == "wcopt-thresholds", "not a thresholds document"
    res = doc["residuals"]
    assert isinstance(res, dict) and res, "no residuals"
    for name, r in res.items():
        for key in ("j_false", "j_detect", "threshold", "margin", "feasible", "witness_false", "witness_detect"):
            assert key in r, f"{name} lacks {key}"


def _check_run_json(text: str) -> None:
    doc = json.loads(text)
    assert isinstance(doc, dict) and doc.get("store_hash") and "campaign_file" in doc, "not a run.json"


def _check_subproblems(text: str) -> None:
    doc = json.loads(text)
    assert isinstance(doc, dict) and doc.get("store_hash"), "not a subproblems.json"
    doc = doc["subproblems"]
    assert isinstance(doc, list) and doc and all("id" in s and "value" in s for s in doc), "not a subproblems.json"


def _check_report_md(text: str) -> None:
    assert text.startswith("# wcopt thresholds") and "| residual |" in text, "empty or partial report.md"


CHECKS = {"thresholds.yaml": _check_thresholds, "run.json": _check_run_json,
          "subproblems.json": _check_subproblems, "report.md": _check_report_md}
PNG_END = b"IEND\xaeB`\x82"


def _text_problems(folder: Path) -> list[str]:
    """Every thresholds.yaml, run.json, subproblems.json and report.md that exists must be whole."""
    problems = []
    for name, check in CHECKS.items():
        try:
            text = (folder / name).read_text(encoding="utf-8")
        except FileNotFoundError:
            continue
        except (OSError, UnicodeDecodeError) as exc:
            problems.append(f"{name}: unreadable ({exc})")
            continue
        try:
            check(text)
        except Exception as exc:  # noqa: BLE001 - any parse failure is a truncated or partial file
            problems.append(f"{name} ({len(text)} chars) is truncated or partial: {type(exc).__name__}: {exc}")
    return problems


def _png_problems(folder: Path) -> list[str]:
    problems = []
    for png in sorted(folder.glob("*.png")):
        data = png.read_bytes()
        if not (data.startswith(b"\x89PNG\r\n\x1a\n") and data.endswith(PNG_END)):
            problems.append(f"{png.name} is truncated ({len(data)} bytes)")
    return problems


def _check_html(folder: Path) -> list[str]:
    p = folder / "report.html"
    if not p.exists():
        return []
    text = p.read_text(encoding="utf-8", errors="replace")
    return [] if text.rstrip().endswith("</html>") else [f"report.html is truncated ({len(text)} chars)"]


def _row_key(r) -> tuple:
    return (r.family_id, tuple(float(x).hex() for x in r.x), r.seed)


@dataclass
class StoreState:
    rows: dict            # (subproblem, point, seed) -> canonical values
    duplicates: list      # keys present more than once
    done: dict            # subproblem -> canonical result


def _store_state(out: Path) -> StoreState:
    with EvaluationStore.open(out / "store.sqlite", None, read_only=True) as st:
        recs = st.evaluations()
        done = st.done()
    keys = [_row_key(r) for r in recs]
    dups = [k for k, n in Counter(keys).items() if n > 1]
    rows = {k: json.dumps(_canon(r.values), sort_keys=True) for k, r in zip(keys, recs)}
    return StoreState(rows, dups, {k: json.dumps(_canon(v.to_dict()), sort_keys=True) for k, v in done.items()})


_VOLATILE = {("wall_time_s",), ("search", "simulated_this_run"), ("search", "reused_from_store"), ("search", "kernel")}


def _thresholds_view(doc: dict) -> dict:
    """The whole thresholds document but what legitimately changes with a resume."""
    doc = json.loads(json.dumps(_canon(doc)))
    prov = doc.get("provenance", {})
    for path in _VOLATILE:
        d = prov
        for p in path[:-1]:
            d = d.get(p, {})
        d.pop(path[-1], None)
    return doc


def _report_view(text: str) -> str:
    return re.sub(r"(simulations), [0-9.]+ s$", r"\1, <time>", text, flags=re.M)


@dataclass
class Reference:
    campaign: Path
    args: tuple
    out: Path
    thresholds: dict
    store: StoreState
    subproblems: list
    report: str

    @property
    def n_rows(self) -> int:
        return len(self.store.rows)

    @property
    def n_subproblems(self) -> int:
        return len(self.store.done)


def _make_reference(tmp_path_factory, campaign: Path, args) -> Reference:
    out = tmp_path_factory.mktemp("reference") / "out"
    rc, _, err = _in_process(campaign, out, args)
    assert rc == 0, err
    st = _store_state(out)
    assert st.rows and not st.duplicates, "the reference store itself is wrong"
    return Reference(campaign, tuple(args), out, _thresholds_view(_load_yaml((out / "thresholds.yaml").read_text())),
                     st, _canon([e.to_dict() for e in read_subproblems(out / "subproblems.json").entries]),
                     _report_view((out / "report.md").read_text()))


def _assert_matches_reference(out: Path, ref: Reference, committed: dict | None = None) -> None:
    """``out`` is a finished run equal to ``ref``; ``committed``: rows that were in the store before a fault."""
    assert _text_problems(out) == []
    assert _png_problems(out) == [], "a finished resume must leave whole PNGs"
    st = _store_state(out)
    assert st.duplicates == [], \
        f"{len(st.duplicates)} (subproblem, point, seed) rows are duplicated, e.g. {st.duplicates[:2]}"
    lost = set(ref.store.rows) - set(st.rows)
    extra = set(st.rows) - set(ref.store.rows)
    assert not lost and not extra, (f"store rows differ from the reference: {len(lost)} missing "
                                    f"(e.g. {sorted(lost)[:2]}), {len(extra)} extra (e.g. {sorted(extra)[:2]})")
    changed = [k for k in ref.store.rows if st.rows[k] != ref.store.rows[k]]
    assert not changed, f"{len(changed)} rows hold other values than the reference's, e.g. {changed[:2]}"
    if committed is not None:
        gone = [k for k in committed if k not in st.rows or st.rows[k] != committed[k]]
        assert not gone, f"{len(gone)} rows committed before the fault were lost or changed, e.g. {gone[:2]}"
    assert st.done == ref.store.done, "finished subproblems or their results differ from the reference"
    got = _thresholds_view(_load_yaml((out / "thresholds.yaml").read_text()))
    for name, r in ref.thresholds["residuals"].items():
        g = got["residuals"].get(name)
        for key in r:
            assert g is not None and g.get(key) == r[key], (f"thresholds.yaml {name}.{key}: {g and g.get(key)!r} "
                                                            f"!= reference {r[key]!r}")
    assert got == ref.thresholds, "thresholds.yaml differs from the reference outside the residuals"
    assert _canon([e.to_dict() for e in read_subproblems(out / "subproblems.json").entries]) == ref.subproblems
    assert _report_view((out / "report.md").read_text()) == ref.report


# ============================================================================ the victim

class Watcher(threading.Thread):
    """Checks, every few ms, each text output that appeared or changed in ``folder``."""

    def __init__(self, folder: Path):
        super().__init__(daemon=True)
        self.folder = Path(folder)
        self.problems: list[str] = []
        self.checked = 0
        self._seen: dict = {}
        self._halt = threading.Event()

    def run(self) -> None:
        while not self._halt.is_set():
            self.scan()
            self._halt.wait(0.01)

    def scan(self) -> None:
        for name, check in CHECKS.items():
            p = self.folder / name
            try:
                with open(p, "rb") as f:
                    st = os.fstat(f.fileno())
                    sig = (st.st_ino, st.st_size, st.st_mtime_ns)
                    if self._seen.get(name) == sig:
                        continue
                    data = f.read()
            except OSError:
                continue
            self._seen[name] = sig
            self.checked += 1
            try:
                check(data.decode("utf-8"))
            except Exception as exc:  # noqa: BLE001
                self.problems.append(f"{name} seen truncated or partial ({len(data)} bytes): {exc}")

    def stop(self) -> None:
        self._halt.set()
        self.join(5)
        with contextlib.suppress(Exception):
            self.scan()


@dataclass
class Outcome:
    anchor: str = ""
    alive: bool = False           # the victim was running when the fault was injected
    rc: int | None = None
    exit_after_s: float = 0.0     # from the signal to the exit
    stderr: str = ""
    watch_problems: list = field(default_factory=list)


class Victim:
    """A `wcopt run` subprocess, a watcher on its folder, and ways to wait for a moment of its life."""

    def __init__(self, argv: list[str], out: Path, log_dir: Path, watch: Path | None = None):
        self.out = Path(out)
        log_dir.mkdir(parents=True, exist_ok=True)
        self._err_path = log_dir / f"stderr-{time.monotonic_ns()}"
        self._err = open(self._err_path, "wb")
        self.proc = subprocess.Popen(_wrap_default_signals(argv), stdout=subprocess.DEVNULL, stderr=self._err,
                                     start_new_session=True)
        self.t0 = time.monotonic()
        self.watcher = Watcher(watch or out)
        self.watcher.start()
        self.t_signal = None

    def __enter__(self) -> "Victim":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def alive(self) -> bool:
        return self.proc.poll() is None

    def wait_until(self, predicate, timeout: float = TIMEOUT_S) -> bool:
        """Poll ``predicate`` while the victim lives; False if it exited first."""
        deadline = time.monotonic() + timeout
        while self.alive():
            if predicate():
                return True
            if time.monotonic() > deadline:
                self.close()
                pytest.fail(f"the victim did not reach the moment within {timeout} s")
            time.sleep(0.005)
        return False

    def wait_anchor(self, anchor: tuple) -> bool:
        kind, arg = anchor
        if kind == "start":
            return self.alive()
        if kind == "file":
            return self.wait_until(lambda: (self.out / arg).exists())
        if kind == "rows":
            counter = RowCounter(self.out / "store.sqlite")
            try:
                return self.wait_until(lambda: counter() >= arg)
            finally:
                counter.close()
        if kind == "progress":
            return self.wait_until(lambda: _progress(self.out) >= arg)
        if kind == "log":       # a line of run.log
            def logged():
                try:
                    return arg in (self.out / "run.log").read_text(encoding="utf-8", errors="replace")
                except OSError:
                    return False
            return self.wait_until(logged)
        if kind == "imports":   # the interpreter has loaded numpy's extension: the package is importing
            def numpy_mapped():
                try:
                    return "numpy" in Path(f"/proc/{self.proc.pid}/maps").read_text()
                except OSError:
                    return False
            return self.wait_until(numpy_mapped)
        raise ValueError(kind)

    def send(self, sig: int) -> bool:
        alive = self.alive()
        if alive:
            self.proc.send_signal(sig)
        self.t_signal = time.monotonic()
        return alive

    def finish(self, timeout: float = TIMEOUT_S) -> int | None:
        """Exit code, or None if it did not exit within ``timeout`` (then it is killed)."""
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            return None

    def stderr(self) -> str:
        if not self._err.closed:
            self._err.flush()
        return self._err_path.read_text(encoding="utf-8", errors="replace")

    def close(self) -> None:
        if self.alive():
            self.proc.kill()
            self.proc.wait()
        self.watcher.stop()
        self._err.close()

    def inject(self, anchor: tuple, delay: float, sig: int, exit_within: float = TIMEOUT_S) -> Outcome:
        """Wait for ``anchor``, then ``delay`` s, send ``sig``, wait for the exit, stop the watcher."""
        o = Outcome(anchor=f"{anchor[0]}:{anchor[1]}+{delay:.3f}s")
        if self.wait_anchor(anchor) and delay:
            time.sleep(delay)
        o.alive = self.send(sig)
        o.rc = self.finish(exit_within)
        o.exit_after_s = time.monotonic() - self.t_signal
        self.watcher.stop()
        o.stderr = self.stderr()
        o.watch_problems = list(self.watcher.problems)
        return o


def _draw_moment(rng: random.Random, ref: Reference, phase: str = "any") -> tuple[tuple, float]:
    """A random moment of a run: an anchor and a delay after it."""
    outputs = [(("file", "subproblems.json"), 0.15), (("file", "thresholds.yaml"), 0.15),
               (("file", "report.md"), 0.15), (("file", "margins.png"), 0.1)]
    early = [(("start", None), 1.2), (("file", ".wcopt.lock"), 1.5), (("file", "store.sqlite"), 0.5),
             (("rows", rng.randint(1, ref.n_rows - 1)), 0.0)]
    anchor, span = rng.choice(outputs if phase == "outputs" else early + outputs)
    return anchor, rng.uniform(0.0, span)


def _stderr_lines(text: str) -> list[str]:
    return [ln for ln in text.splitlines() if ln.strip()]


def _startup_traceback(out: Path, err: str) -> bool:
    """KB1's signature: a KeyboardInterrupt traceback from before main() took the folder lock."""
    return ("Traceback" in err and err.rstrip().endswith("KeyboardInterrupt") and ", in main\n" not in err
            and not (out / ".wcopt.lock").exists())


#: KB6's signature: export.write_text_atomic's message, alone, for a file written inside run_worstcase.
_OUTPUT_FILE_FULL = re.compile(r"^wcopt: error: \S*(run\.json|subproblems\.json): cannot write: No space left on "
                               r"device \(the previous file, if any, is intact\)$")


def _says_store_is_safe(line: str) -> bool:
    """The message tells that the store is intact and that running again resumes (any wording)."""
    return (re.search(r"\bstore\b", line) is not None
            and re.search(r"intact|holds|is safe|kept|keeps|resum|again", line) is not None)


# ============================================================================ fixtures

@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Reference:
    """An uninterrupted run of tests/data/tiny.yaml --quick (86 simulations, 28 subproblems)."""
    return _make_reference(tmp_path_factory, TINY, QUICK)


@pytest.fixture(scope="module")
def nl_reference(tmp_path_factory) -> Reference:
    """An uninterrupted run of tests/data/nl_tiny.yaml (970 simulations, with noise confirmation)."""
    return _make_reference(tmp_path_factory, NL_TINY, FULL)


@pytest.fixture(scope="module")
def small_disk(tmp_path_factory):
    """Skip unless this process may make a private mount namespace with a tmpfs in it."""
    if sys.platform != "linux" or not shutil.which("unshare"):
        pytest.skip("needs Linux and unshare(1)")
    probe = tmp_path_factory.mktemp("probe")
    try:
        p = subprocess.run(["unshare", "-m", "sh", "-c", f"mount -t tmpfs -o size=64k tmpfs '{probe}' && "
                            f"echo ok > '{probe}/x' && cat '{probe}/x'"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired) as exc:
        pytest.skip(f"unshare -m failed: {exc}")
    if p.returncode != 0 or p.stdout.strip() != "ok":
        pytest.skip(f"cannot mount a tmpfs in a private mount namespace: {p.stderr.strip()[:200]}")
    assert not (probe / "x").exists(), "the tmpfs leaked out of its mount namespace"
    return True


# ============================================================================ 1. SIGKILL

@pytest.mark.parametrize("example", EXAMPLES)
def test_sigkill_after_random_rows_then_resume(reference, tmp_path, example):
    """SIGKILL once the store holds a random number of rows (later examples: up to three kills in a
    row, each on the resume of the one before); every committed row survives, and the resume is the
    reference."""
    index, seed = example
    rng = random.Random(f"sigkill-rows:{seed}")
    out = tmp_path / "out"
    kills = 1 if index == 0 else rng.randint(1, 3)
    committed: dict = {}
    for n in range(kills):
        low = len(committed) + 1
        if low > reference.n_rows - 1:
            break
        k = rng.randint(low, reference.n_rows - 1)
        with Victim(_argv(TINY, out, QUICK), out, tmp_path) as v:
            o = v.inject(("rows", k), 0.0, signal.SIGKILL)
        print(o)
        assert o.alive, f"kill {n}: the run ended before its store held {k} rows"
        assert o.rc == -signal.SIGKILL, o
        assert o.watch_problems == [] and _text_problems(out) == []
        assert _png_problems(out) == []
        st = _store_state(out)
        assert st.duplicates == [], f"kill {n}: duplicated rows {st.duplicates[:2]}"
        assert k <= len(st.rows) <= reference.n_rows, f"kill {n} at >= {k} rows: the store holds {len(st.rows)}"
        assert all(committed[key] == st.rows.get(key) for key in committed), f"kill {n}: committed rows lost"
        assert set(st.rows) <= set(reference.store.rows), "rows the reference never made"
        committed = st.rows
    _resume(TINY, out, QUICK)
    _assert_matches_reference(out, reference, committed)


@pytest.mark.parametrize("example", EXAMPLES)
def test_sigkill_at_a_random_moment_then_resume(reference, tmp_path, example):
    """SIGKILL at a random wall-clock moment (the first example: while the outputs are written);
    what is on disk is whole at every moment, and the resume is the reference."""
    index, seed = example
    rng = random.Random(f"sigkill-moment:{seed}")
    anchor, delay = _draw_moment(rng, reference, "outputs" if index == 0 else "any")
    out = tmp_path / "out"
    with Victim(_argv(TINY, out, QUICK), out, tmp_path) as v:
        o = v.inject(anchor, delay, signal.SIGKILL)
    print(o)
    if index == 0:
        assert o.alive, f"the run had ended before the kill at {o.anchor}"
    assert o.rc == (-signal.SIGKILL if o.alive else 0), o
    assert o.watch_problems == [], o.watch_problems
    assert _text_problems(out) == []
    assert _png_problems(out) == []
    committed = None
    if (out / "store.sqlite").exists():
        st = _store_state(out)
        assert st.duplicates == []
        committed = st.rows
    _resume(TINY, out, QUICK)
    _assert_matches_reference(out, reference, committed)


# ============================================================================ 2. SIGINT, SIGTERM, SIGHUP

@pytest.mark.parametrize("example", EXAMPLES)
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP], ids=lambda s: s.name)
def test_signal_at_a_random_moment_then_resume(reference, tmp_path, sig, example):
    """The victim exits within a few seconds, non-zero, with at most two stderr lines and no
    traceback; the resume is the reference."""
    index, seed = example
    rng = random.Random(f"{sig.name}:{seed}")
    anchor, delay = _draw_moment(rng, reference)
    out = tmp_path / "out"
    with Victim(_argv(TINY, out, QUICK), out, tmp_path) as v:
        o = v.inject(anchor, delay, sig, exit_within=EXIT_WITHIN_S)
    print(o)
    assert o.rc is not None, f"{sig.name} at {o.anchor}: still running {EXIT_WITHIN_S} s after the signal"
    assert o.watch_problems == [] and _text_problems(out) == []
    assert _png_problems(out) == []
    lines = _stderr_lines(o.stderr)
    if sig == signal.SIGINT and _startup_traceback(out, o.stderr):
        _known("KB1", f"SIGINT at {o.anchor}, exit {o.rc}, {len(lines)} stderr lines")
    else:
        assert "Traceback" not in o.stderr, f"{sig.name} at {o.anchor}:\n{o.stderr}"
        assert len(lines) <= 2, f"{sig.name} at {o.anchor}: {len(lines)} stderr lines:\n{o.stderr}"
    assert "internal error" not in o.stderr, f"{sig.name} at {o.anchor}: {o.stderr.strip()}"
    if o.rc == 0:   # the run ended just as the signal came: then it must have finished everything
        assert o.exit_after_s < 1.0 and lines == [], f"{sig.name} at {o.anchor} was ignored: {o}"
        _assert_matches_reference(out, reference)
    else:
        assert o.alive, f"{sig.name} at {o.anchor}: exit {o.rc} although no signal was delivered"
    committed = _store_state(out).rows if (out / "store.sqlite").exists() else None
    _resume(TINY, out, QUICK)
    _assert_matches_reference(out, reference, committed)


# ============================================================================ 3. a full disk

FILLER = r'''
import json, os, re, signal, sqlite3, sys, time
mnt, out, mode, arg, delay, marker, victim = sys.argv[1:8]
arg, delay, victim = int(arg), float(delay), int(victim)

def ready():
    if mode == "now":
        return True
    if mode == "rows":
        try:
            conn = sqlite3.connect("file:%s?mode=ro" % os.path.join(out, "store.sqlite"), uri=True, timeout=0.05)
            try:
                return conn.execute("SELECT count(*) FROM evaluations").fetchone()[0] >= arg
            finally:
                conn.close()
        except sqlite3.Error:
            return False
    if mode == "progress":
        try:
            with open(os.path.join(out, "run.log"), encoding="utf-8", errors="replace") as f:
                return max([int(m) for m in re.findall(r"\[(\d+)/\d+\]", f.read())] or [0]) >= arg
        except OSError:
            return False
    return os.path.exists(os.path.join(out, mode))

deadline = time.monotonic() + 300
while not ready():
    if time.monotonic() > deadline:
        sys.exit(3)
    time.sleep(0.002)
time.sleep(delay)

def state(pid):
    try:
        with open("/proc/%d/stat" % pid) as f:
            return f.read().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return "gone"

# the fault is one moment: the victim is stopped while the disk fills, so what it wrote before the
# disk was full is exactly what the folder holds now
alive = False
if victim:
    try:
        os.kill(victim, signal.SIGSTOP)
        alive = True
    except ProcessLookupError:
        pass
try:
    stop_by = time.monotonic() + 30
    while alive and state(victim) not in ("T", "t", "Z", "X", "gone") and time.monotonic() < stop_by:
        time.sleep(0.001)
    alive = alive and state(victim) in ("T", "t")
    files = {}
    for name in os.listdir(out) if os.path.isdir(out) else ():
        st = os.stat(os.path.join(out, name))
        files[name] = [st.st_size, st.st_mtime_ns]
    with open(marker, "w") as f:      # on the real disk: the filling starts now
        json.dump({"t": time.time(), "victim_alive": alive, "files": files}, f)
    fd = os.open(os.path.join(mnt, "fill"), os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o600)
    chunk = 1 << 20
    while chunk >= 256:
        try:
            os.write(fd, b"\0" * chunk)
        except OSError:
            chunk //= 2
    os.close(fd)
finally:
    if alive:
        os.kill(victim, signal.SIGCONT)
'''

SMALL_DISK = r'''
mount -t tmpfs -o "size=$SURV_SIZE" tmpfs "$SURV_MNT" || exit 97
if [ -n "$SURV_PRELOAD" ]; then cp -a "$SURV_PRELOAD" "$SURV_MNT/out" || exit 98; fi
if [ "$SURV_MODE" = now ]; then
  "$SURV_PY" "$SURV_FILLER" "$SURV_MNT" "$SURV_MNT/out" now 0 0 "$SURV_REAL/filled" 0 || exit 96
fi
"$SURV_PY" -m wcopt.cli run "$SURV_CAMPAIGN" --out "$SURV_MNT/out" $SURV_ARGS >"$SURV_REAL/stdout" 2>"$SURV_REAL/stderr" &
victim=$!
if [ -n "$SURV_MODE" ] && [ "$SURV_MODE" != now ]; then
  "$SURV_PY" "$SURV_FILLER" "$SURV_MNT" "$SURV_MNT/out" "$SURV_MODE" "$SURV_ARG" "$SURV_DELAY" "$SURV_REAL/filled" \
    "$victim" &
  filler=$!
fi
wait "$victim"
echo $? >"$SURV_REAL/rc"
if [ -n "${filler:-}" ]; then kill "$filler" 2>/dev/null; wait "$filler" 2>/dev/null; fi
rm -f "$SURV_MNT/fill"
if [ -d "$SURV_MNT/out" ]; then cp -a "$SURV_MNT/out" "$SURV_REAL/out" || exit 99; fi
exit 0
'''


@dataclass
class DiskRun:
    rc: int
    stderr: str
    filled: bool          # the helper filled the disk (always true for a small tmpfs)
    out: Path             # the folder, copied out of the namespace (may not exist)
    watch_problems: list
    fault: dict | None = None   # the helper's note: the folder's files (size, mtime) when the disk filled


#: What a run writes as its results (the store's files and run.log are checked otherwise).
_OUTPUTS = ("thresholds.yaml", "run.json", "subproblems.json", "report.md", "report.html")


def _written_after_the_fault(d: DiskRun) -> list[str]:
    """Output files of ``d.out`` that are new or changed since the helper filled the disk.

    The victim was stopped while the disk filled, so the helper's list of files is what had been
    written before the fault; a file written after it was written on a full disk.
    """
    if d.fault is None or not d.out.exists():
        return []        # the disk was never filled during the run (its helper came too late, or not at all)
    before = d.fault["files"]
    changed = []
    for p in sorted(d.out.iterdir()):
        if p.name in _OUTPUTS or p.suffix == ".png":
            st = p.stat()
            if before.get(p.name) != [st.st_size, st.st_mtime_ns]:
                changed.append(p.name)
    return changed


def _run_on_small_disk(tmp_path: Path, *, size: str, mode: str = "", arg: int = 0, delay: float = 0.0,
                       preload: Path | None = None, campaign: Path = TINY, args=QUICK) -> DiskRun:
    """`wcopt run` on a tmpfs of ``size`` in a private mount namespace; the helper fills it when
    ``mode`` says ("now"; "rows" once the store holds ``arg`` rows; "progress" once ``arg``
    subproblems are done; or a file name, once it appears in the folder), ``delay`` s later."""
    mnt, real = tmp_path / "mnt", tmp_path / "real"
    mnt.mkdir(parents=True)
    real.mkdir()
    filler = tmp_path / "filler.py"
    filler.write_text(FILLER)
    env = dict(os.environ, SURV_SIZE=size, SURV_MNT=str(mnt), SURV_REAL=str(real), SURV_PY=sys.executable,
               SURV_FILLER=str(filler), SURV_MODE=mode, SURV_ARG=str(arg), SURV_DELAY=f"{delay:.4f}",
               SURV_PRELOAD=str(preload or ""), SURV_CAMPAIGN=str(campaign), SURV_ARGS=" ".join(args))
    proc = subprocess.Popen(_wrap_default_signals(["unshare", "-m", "sh", "-c", SMALL_DISK]), env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # the namespace's view of the folder, from outside, while it lives
    watcher = Watcher(Path(f"/proc/{proc.pid}/root") / str(mnt).lstrip("/") / "out")
    watcher.start()
    try:
        so, se = proc.communicate(timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        pytest.fail("the run on the small disk hung")
    finally:
        watcher.stop()
    if proc.returncode == 97:
        pytest.skip(f"cannot mount a tmpfs of {size}: {se.strip()[:200]}")
    assert proc.returncode == 0, f"the namespace script failed ({proc.returncode}): {se.strip()}"
    assert not any(mnt.iterdir()), "the tmpfs was visible outside its namespace"
    stderr = (real / "stderr").read_text(errors="replace").replace(str(mnt), "<tmpfs>")   # no words from paths
    note = (real / "filled").read_text() if (real / "filled").exists() else ""
    return DiskRun(int((real / "rc").read_text()), stderr, (real / "filled").exists(), real / "out",
                   list(watcher.problems), json.loads(note) if note.strip() else None)


def _intact_store(out: Path) -> int | None:
    """Rows of the store in ``out`` if it opens and reads whole, else None."""
    if not (out / "store.sqlite").exists():
        return None
    try:
        with EvaluationStore.open(out / "store.sqlite", None, read_only=True) as st:
            st.done()
            return len(st.evaluations())
    except SpecError:
        return None


def _truncated_store(out: Path) -> bool:
    """KB2's signature: store.sqlite is shorter than the pages its header counts."""
    p = out / "store.sqlite"
    try:
        head = p.read_bytes()[:100]
    except OSError:
        return False
    if len(head) < 100 or not head.startswith(b"SQLite format 3\x00"):
        return False
    page = int.from_bytes(head[16:18], "big") or 65536
    return p.stat().st_size < page * int.from_bytes(head[28:32], "big")


def _draw_disk_fault(rng: random.Random, phase: str, ref: Reference) -> dict:
    if phase == "create":     # a tmpfs too small for the new store (and its -wal and -shm)
        return {"size": f"{4 * rng.randint(2, 25)}k"}
    if phase == "search":     # filled once the store holds a random number of rows
        return {"size": "32m", "mode": "rows", "arg": rng.randint(1, ref.n_rows - 1), "delay": 0.0}
    return {"size": "32m", "mode": rng.choice(["subproblems.json", "thresholds.yaml", "report.md", "margins.png"]),
            "delay": rng.uniform(0, 0.05)}


@pytest.mark.parametrize("example", EXAMPLES)
@pytest.mark.parametrize("phase", ["create", "search", "outputs"])
def test_full_disk_at_a_random_point_then_resume(reference, small_disk, tmp_path, phase, example, record_property):
    """Exit 2 with one `wcopt: error:` line and no traceback, nothing truncated, a message that does
    not condemn an intact store; the folder resumes on a real disk to the reference."""
    index, seed = example
    rng = random.Random(f"disk-{phase}:{seed}")
    fault = _draw_disk_fault(rng, phase, reference)
    d = _run_on_small_disk(tmp_path, **fault)
    lines = _stderr_lines(d.stderr)
    rows = _intact_store(d.out)
    store = f"intact, {rows} rows" if rows is not None else "absent or unreadable"
    note = f"{phase} {fault}: exit {d.rc}; store {store}; message: {lines[0] if lines else '(none)'}"
    record_property("disk_full", note)
    print(note)
    assert d.watch_problems == [], d.watch_problems
    assert "Traceback" not in d.stderr, d.stderr
    if d.rc == 0:     # only if the disk filled after the run's last write (then the results must be the reference's)
        assert phase != "create", f"the run succeeded on a disk too small for its store: {note}"
        written = _written_after_the_fault(d)
        assert not written, f"the run succeeded on a full disk: {note}; written after the disk was full: {written}"
        assert lines == []
    else:
        assert d.filled or phase == "create", "the run failed before the disk was filled"
        assert d.rc == 2 and len(lines) == 1 and lines[0].startswith("wcopt: error: "), note
        assert "internal error" not in lines[0], note
        assert re.search(r"disk is full|No space left|disk I/O error", lines[0]), \
            f"does not say the disk is full: {note}"
        if rows is not None:
            assert "delete" not in lines[0], f"the message condemns an intact store ({rows} rows): {note}"
            if _OUTPUT_FILE_FULL.match(lines[0]) and not _says_store_is_safe(lines[0]):
                _known("KB6", lines[0])
            else:
                assert _says_store_is_safe(lines[0]), f"the store is intact, the message does not say so: {note}"
    if not d.out.exists():
        assert phase == "create", "the output folder vanished"
        return
    assert _text_problems(d.out) == []
    assert _png_problems(d.out) == []
    if (d.out / "store.sqlite").exists():
        assert rows is not None, (f"the store is unreadable after: {note}"
                                  f"{' (truncated: fewer bytes than its pages)' if _truncated_store(d.out) else ''}")
    committed = _store_state(d.out).rows if rows is not None else None
    _resume(TINY, d.out, QUICK)
    _assert_matches_reference(d.out, reference, committed)


# ============================================================================ 4. two writers

@pytest.mark.parametrize("example", EXAMPLES)
def test_two_concurrent_runs_on_one_folder(reference, tmp_path, example):
    """Two `wcopt run` on one folder (fresh, or left by a kill): one proceeds, the other exits 2
    with one line saying the folder is in use, and the result is the reference."""
    index, seed = example
    rng = random.Random(f"concurrent:{seed}")
    out = tmp_path / "out"
    committed = None
    if index > 0 and rng.random() < 0.5:     # the folder of a killed run
        with Victim(_argv(TINY, out, QUICK), out, tmp_path) as v:
            v.inject(("rows", rng.randint(1, reference.n_rows - 1)), 0.0, signal.SIGKILL)
        committed = _store_state(out).rows
    offset = rng.uniform(0.0, 0.4)
    a = Victim(_argv(TINY, out, QUICK), out, tmp_path)
    time.sleep(offset)
    b = Victim(_argv(TINY, out, QUICK), out, tmp_path)
    try:
        ends = {}
        while len(ends) < 2:
            for name, v in (("a", a), ("b", b)):
                if name not in ends and not v.alive():
                    ends[name] = (time.monotonic(), v.proc.returncode)
            if time.monotonic() - a.t0 > TIMEOUT_S:
                pytest.fail("the concurrent runs hung")
            time.sleep(0.005)
    finally:
        a.close()
        b.close()
    rcs = {n: rc for n, (_, rc) in ends.items()}
    assert sorted(rcs.values()) == [0, 2], f"exit codes {rcs} (offset {offset:.3f} s)"
    loser, winner = (a, b) if rcs["a"] == 2 else (b, a)
    lname, wname = ("a", "b") if loser is a else ("b", "a")
    lines = _stderr_lines(loser.stderr())
    assert len(lines) == 1 and lines[0].startswith("wcopt: error: ") and "in use" in lines[0], lines
    assert "Traceback" not in loser.stderr()
    assert ends[lname][0] < ends[wname][0], "the refused run outlived the one that proceeded"
    assert "wcopt: error" not in winner.stderr(), winner.stderr()
    assert a.watcher.problems == [] and b.watcher.problems == []
    _assert_matches_reference(out, reference, committed)


# ============================================================================ deterministic: open bugs, regressions

def test_sigint_while_the_cli_imports_is_one_line(tmp_path):
    """Regression (KB1)."""
    out = tmp_path / "out"
    with Victim(_argv(TINY, out, QUICK), out, tmp_path) as v:
        o = v.inject(("imports", None), 0.0, signal.SIGINT, exit_within=EXIT_WITHIN_S)
    print(o)
    assert o.alive and o.rc is not None and o.rc != 0
    assert not (out / ".wcopt.lock").exists(), "the signal came too late for this test"
    assert "Traceback" not in o.stderr and len(_stderr_lines(o.stderr)) <= 2, o.stderr


def test_full_disk_as_the_search_ends_says_the_store_is_intact(reference, small_disk, tmp_path):
    """Regression (KB6). A tmpfs where the whole search fits but not subproblems.json or run.json (1200-1300 KiB for
    tiny --quick with the store of this writing); skipped if no size gives that failure any more."""
    for size in (1250, 1200, 1300, 1225, 1275):
        d = _run_on_small_disk(tmp_path / f"{size}k", size=f"{size}k")
        lines = _stderr_lines(d.stderr)
        print(f"{size}k: exit {d.rc}: {lines}")
        if d.rc == 2 and len(lines) == 1 and re.search(r"(run|subproblems)\.json: cannot write", lines[0]):
            assert _intact_store(d.out) == reference.n_rows, "the store should hold the whole search"
            assert _says_store_is_safe(lines[0]), lines[0]
            return
    pytest.skip("no tmpfs size made subproblems.json or run.json the write that fails")


@pytest.mark.slow
@pytest.mark.parametrize("size", [76, 80, 84, 88, 92])
def test_full_disk_while_the_store_is_created_leaves_no_corrupt_store(reference, small_disk, tmp_path, size):
    """Regression (KB2): a tmpfs where the new store's WAL fits but not its checkpoint into the file
    (76-92 KiB with the schema of this writing) once left a truncated store.sqlite in place."""
    d = _run_on_small_disk(tmp_path, size=f"{size}k")
    lines = _stderr_lines(d.stderr)
    print(f"{size}k: exit {d.rc}: {lines}")
    assert d.rc == 2 and len(lines) == 1 and lines[0].startswith("wcopt: error: "), d.stderr
    if (d.out / "store.sqlite").exists():
        assert _intact_store(d.out) is not None, \
            f"a corrupt store was left in place ({(d.out / 'store.sqlite').stat().st_size} bytes): {lines[0]}"
        assert "delete" not in lines[0], lines[0]
    _resume(TINY, d.out, QUICK)
    _assert_matches_reference(d.out, reference)


@pytest.mark.slow
def test_full_disk_while_margins_png_is_written(reference, small_disk, tmp_path):
    """Regression (KB3, KB4, KB6 in part): the disk fills just before margins.png is written: one
    disk-full line that names it and says the store is intact, no truncated PNG; the resume on the
    real disk is the reference."""
    d = _run_on_small_disk(tmp_path, size="32m", mode="report.md")   # margins.png comes right after report.md
    lines = _stderr_lines(d.stderr)
    assert d.filled and d.rc == 2 and len(lines) == 1 and "Traceback" not in d.stderr, d.stderr
    assert "internal error" not in lines[0] and re.search(r"margins\.png.*(No space|disk is full)", lines[0]), lines[0]
    assert _intact_store(d.out) == reference.n_rows and _says_store_is_safe(lines[0]), lines[0]
    assert _text_problems(d.out) == [] and _png_problems(d.out) == []
    _resume(TINY, d.out, QUICK)
    _assert_matches_reference(d.out, reference)


@pytest.mark.slow
def test_sigkill_while_margins_png_is_written_leaves_no_truncated_png(reference, tmp_path):
    """Regression (KB3): SIGKILL the moment margins.png appears (it used to be 0 bytes then)."""
    out = tmp_path / "out"
    with Victim(_argv(TINY, out, QUICK), out, tmp_path) as v:
        o = v.inject(("file", "margins.png"), 0.0, signal.SIGKILL)
    print(o)
    assert o.alive and o.rc == -signal.SIGKILL
    assert _png_problems(out) == [] and _text_problems(out) == []
    _resume(TINY, out, QUICK)
    _assert_matches_reference(out, reference)


def test_full_disk_when_an_intact_store_is_opened(reference, small_disk, tmp_path):
    """Regression (KB5): `wcopt run` again on a finished folder (its store closed cleanly, so SQLite
    must create -shm) on a full disk: the message says the store is intact, never to delete it."""
    folder = tmp_path / "finished"
    shutil.copytree(reference.out, folder)
    store_hash = json.loads((folder / "run.json").read_text())["store_hash"]
    EvaluationStore.open(folder / "store.sqlite", store_hash).close()   # the last close: no -wal, no -shm left
    assert not (folder / "store.sqlite-shm").exists()
    d = _run_on_small_disk(tmp_path, size="4m", mode="now", preload=folder)
    lines = _stderr_lines(d.stderr)
    print(lines)
    assert d.rc == 2 and len(lines) == 1, d.stderr
    assert _intact_store(d.out) == reference.n_rows, "the store was damaged"
    assert "delete" not in lines[0] and _says_store_is_safe(lines[0]), lines[0]


@pytest.mark.parametrize("delay", [0.2] + [pytest.param(t, marks=pytest.mark.slow) for t in (0.05, 0.12, 0.3, 0.45)])
def test_sigint_while_the_kernel_loads_interrupts_the_run(reference, tmp_path, delay):
    """Regression (KB7): Ctrl-C a little after "loading the simulator" is logged, while the first
    evaluation loads the kernel inside nlopt's objective: the run stops as interrupted, never goes on,
    and the resume is the reference."""
    out = tmp_path / "out"
    with Victim(_argv(TINY, out, QUICK), out, tmp_path) as v:
        o = v.inject(("log", "loading the simulator"), delay, signal.SIGINT, exit_within=EXIT_WITHIN_S)
    print(o)
    assert o.alive and o.rc is not None, o
    if o.rc == 0:
        st = _store_state(out)
        short = [sid for sid, res in st.done.items() if res != reference.store.done.get(sid)]
        pytest.fail(f"SIGINT at {o.anchor} was lost: the run went on for {o.exit_after_s:.1f} s and exited 0; "
                    f"subproblems stored as done with another result than the reference's: {short}")
    assert "internal error" not in o.stderr and "Traceback" not in o.stderr, f"SIGINT at {o.anchor}: {o.stderr}"
    assert o.rc in (130, -signal.SIGINT), o
    committed = _store_state(out).rows if (out / "store.sqlite").exists() else None
    _resume(TINY, out, QUICK)
    _assert_matches_reference(out, reference, committed)


# ============================================================================ slow: the long variants

@pytest.mark.slow
@pytest.mark.parametrize("example", EXAMPLES)
def test_nonlinear_faults_in_a_row_then_fresh_process_resume(nl_reference, tmp_path, example):
    """nl_tiny (noise, confirmation batches): one to three faults in a row, each a random signal
    (SIGKILL after random rows, including the confirmation's, or SIGKILL/INT/TERM/HUP at a random
    moment) on the resume of the one before; the last resume runs in a fresh process."""
    index, seed = example
    rng = random.Random(f"nonlinear:{seed}")
    ref = nl_reference
    out = tmp_path / "out"
    committed: dict = {}
    for n in range(rng.randint(1, 3)):
        sig = rng.choice([signal.SIGKILL, signal.SIGKILL, signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
        if rng.random() < 0.6 and len(committed) + 1 < ref.n_rows:
            anchor, delay = ("rows", rng.randint(len(committed) + 1, ref.n_rows - 1)), 0.0
        else:
            anchor, delay = _draw_moment(rng, ref)
        with Victim(_argv(NL_TINY, out, FULL), out, tmp_path) as v:
            o = v.inject(anchor, delay, sig, exit_within=TIMEOUT_S if sig == signal.SIGKILL else EXIT_WITHIN_S)
        print(o)
        assert o.rc is not None, f"fault {n}: {sig.name} at {o.anchor}: no exit within {EXIT_WITHIN_S} s"
        assert o.watch_problems == [] and _text_problems(out) == []
        assert _png_problems(out) == []
        if o.rc == 0:
            assert o.exit_after_s < 1.0, f"{sig.name} at {o.anchor} was ignored: {o}"
        if not (sig == signal.SIGINT and _startup_traceback(out, o.stderr)):
            assert "Traceback" not in o.stderr and len(_stderr_lines(o.stderr)) <= 2, o.stderr
            assert "internal error" not in o.stderr, o.stderr
        if o.rc != 0:
            assert o.alive, o
        if (out / "store.sqlite").exists():
            st = _store_state(out)
            assert st.duplicates == [] and all(st.rows.get(k) == v for k, v in committed.items())
            committed = st.rows
    _resume(NL_TINY, out, FULL, fresh_process=True)
    _assert_matches_reference(out, ref, committed)


@pytest.mark.slow
@pytest.mark.parametrize("example", EXAMPLES)
def test_sigkill_while_the_report_is_written_then_resume(reference, tmp_path, example):
    """With report.html (and its PNGs): SIGKILL at a random moment of the output phase; report.html
    is never partial, and the resume (with the report) gives the reference thresholds."""
    index, seed = example
    rng = random.Random(f"report:{seed}")
    out = tmp_path / "out"
    anchor = ("file", rng.choice(["subproblems.json", "thresholds.yaml", "witness_theta.png", "convergence.png",
                                  "report.html"]))
    with Victim(_argv(TINY, out, WITH_REPORT), out, tmp_path) as v:
        o = v.inject(anchor, rng.uniform(0.0, 0.3), signal.SIGKILL)
    print(o)
    assert o.watch_problems == [] and _text_problems(out) == [] and _check_html(out) == []
    assert _png_problems(out) == []
    committed = _store_state(out).rows if (out / "store.sqlite").exists() else None
    _resume(TINY, out, WITH_REPORT)
    assert _check_html(out) == [] and (out / "report.html").exists()
    _assert_matches_reference(out, reference, committed)


@pytest.mark.slow
@pytest.mark.parametrize("example", EXAMPLES)
@pytest.mark.parametrize("phase", ["create", "search", "outputs"])
def test_nonlinear_full_disk_then_resume(nl_reference, small_disk, tmp_path, phase, example):
    """The full-disk test on nl_tiny: the WAL and the confirmation batches are larger."""
    index, seed = example
    rng = random.Random(f"nl-disk-{phase}:{seed}")
    fault = _draw_disk_fault(rng, phase, nl_reference)
    d = _run_on_small_disk(tmp_path, campaign=NL_TINY, args=FULL, **fault)
    lines = _stderr_lines(d.stderr)
    assert "Traceback" not in d.stderr and d.watch_problems == []
    if d.rc != 0:
        assert d.rc == 2 and len(lines) == 1 and lines[0].startswith("wcopt: error: "), d.stderr
    if not d.out.exists():
        return
    assert _text_problems(d.out) == []
    assert _png_problems(d.out) == []
    rows = _intact_store(d.out)
    if (d.out / "store.sqlite").exists():
        assert rows is not None, f"the store is unreadable after: {d.stderr.strip()}"
    committed = _store_state(d.out).rows if rows is not None else None
    _resume(NL_TINY, d.out, FULL)
    _assert_matches_reference(d.out, nl_reference, committed)
