"""Runners: a dask address that is not a scheduler, and loky workers that end with their driver."""

import contextlib
import glob
import json
import os
import signal
import socket
import subprocess
import sys
import textwrap
import threading
import time

import pytest

from wcopt.errors import SpecError
from wcopt.runner import check_backend, probe_scheduler


@pytest.fixture
def listener():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(4)
    yield s
    s.close()


def test_a_silent_service_is_refused_within_the_timeout(listener):
    port = listener.getsockname()[1]
    t0 = time.monotonic()
    with pytest.raises(SpecError, match=r"no dask handshake within 1\.5 s"):
        probe_scheduler(f"tcp://127.0.0.1:{port}", 1.5)
    assert time.monotonic() - t0 < 30      # bounded (it never waits forever), with room for a loaded machine


def test_a_service_that_speaks_first_but_not_dask_is_refused(listener):
    def banner():
        conn, _ = listener.accept()
        conn.sendall(b"SSH-2.0-OpenSSH_9.6\r\n")
        time.sleep(0.5)
        conn.close()
    threading.Thread(target=banner, daemon=True).start()
    with pytest.raises(SpecError, match="not a dask scheduler"):
        probe_scheduler(f"127.0.0.1:{listener.getsockname()[1]}", 5)


def test_an_http_server_is_refused(tmp_path):
    http = subprocess.Popen([sys.executable, "-u", "-m", "http.server", "0", "--bind", "127.0.0.1"], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        port = int(http.stdout.readline().split("port ")[1].split()[0])
        with pytest.raises(SpecError, match="no dask handshake"):
            probe_scheduler(f"tcp://127.0.0.1:{port}", 1.0)
    finally:
        http.kill()


def test_a_closed_port_and_a_malformed_address(listener):
    port = listener.getsockname()[1]
    listener.close()
    with pytest.raises(SpecError, match="cannot connect"):
        probe_scheduler(f"tcp://127.0.0.1:{port}", 2)
    for bad in ("tcp://host", "tcp://host:99999", "tcp://:80"):
        with pytest.raises(SpecError, match="expected tcp://HOST:PORT"):
            probe_scheduler(bad, 1)
    assert probe_scheduler("inproc://whatever", 1) is None      # other protocols are left to dask


def test_a_real_scheduler_passes_the_probe():
    pytest.importorskip("dask.distributed")
    from distributed import Scheduler
    import asyncio

    async def main():
        async with Scheduler(port=0, dashboard_address=":0") as s:
            return await asyncio.get_running_loop().run_in_executor(None, probe_scheduler, s.address, 5)
    size = asyncio.run(main())
    assert isinstance(size, int) and 8 <= size <= 1 << 20       # a whole handshake message was read


def test_cli_with_a_silent_scheduler_is_one_line(listener, tmp_path):
    port = listener.getsockname()[1]
    env = dict(os.environ, WCOPT_DASK_HANDSHAKE_S="1")
    p = subprocess.run([sys.executable, "-m", "wcopt.cli", "validate", str(tmp_path), "--scheduler",
                        f"tcp://127.0.0.1:{port}"], capture_output=True, text=True, timeout=60, env=env)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "no dask handshake within 1 s" in lines[0], p.stderr


DRIVER = textwrap.dedent('''
    import os, sys, time
    from wcopt.runner import JoblibRunner

    def slow(item):
        open(os.path.join(sys.argv[1], str(os.getpid())), "w").close()
        time.sleep(300)
        return item

    if __name__ == "__main__":
        for _ in JoblibRunner(2)(slow, [1, 2, 3, 4]):
            pass
''')


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/status") as f:
            return not any(line.startswith("State:") and "Z" in line.split()[1] for line in f)
    except FileNotFoundError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_loky_workers_end_when_their_driver_is_killed(tmp_path):
    (tmp_path / "driver.py").write_text(DRIVER)
    pids = tmp_path / "pids"
    pids.mkdir()
    driver = subprocess.Popen([sys.executable, str(tmp_path / "driver.py"), str(pids)],
                              stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 90
        while len(os.listdir(pids)) < 2 and time.monotonic() < deadline:
            time.sleep(0.2)
        workers = [int(p) for p in os.listdir(pids)]
        assert len(workers) == 2 and all(_alive(p) for p in workers)
    finally:
        driver.send_signal(signal.SIGKILL)
        driver.wait()
    deadline = time.monotonic() + 15
    while any(_alive(p) for p in workers) and time.monotonic() < deadline:
        time.sleep(0.2)
    survivors = [p for p in workers if _alive(p)]
    for p in survivors:       # do not leave them behind if the test fails
        os.kill(p, signal.SIGKILL)
    assert not survivors


def test_check_backend_refuses_a_scheduler_without_dask():
    with pytest.raises(SpecError, match="needs --backend dask"):
        check_backend(1, "joblib", "tcp://127.0.0.1:1")


# ---------------------------------------------------------------- workers that stop answering, joblib's noise

TINY = os.path.join(os.path.dirname(__file__), "data", "tiny.yaml")    # linear, 4 families; --quick: seconds
WORKER_TIMEOUT_S = 5


def _run_argv(out) -> list:
    return [sys.executable, "-m", "wcopt.cli", "run", TINY, "--out", str(out), "--workers", "2",
            "--quick", "--quiet", "--no-report"]


def _state(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return "gone"


def _thresholds(out) -> dict:
    import yaml
    return yaml.safe_load((out / "thresholds.yaml").read_text())["residuals"]


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "out"
    p = subprocess.run(_run_argv(out), capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    return _thresholds(out)


def _stop_a_busy_worker(proc, tmp: str, deadline_s: float = 240) -> int:
    """SIGSTOP a worker while it holds a task (its marker is there once it is stopped); its pid."""
    deadline = time.monotonic() + deadline_s
    while proc.poll() is None and time.monotonic() < deadline:
        for marker in glob.glob(os.path.join(tmp, "wcopt-workers-*", "*")):
            pid = int(os.path.basename(marker))
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGSTOP)
                while _state(pid) not in ("T", "t", "Z", "gone"):
                    time.sleep(0.005)
                if os.path.exists(marker):     # stopped inside its task: it holds a family
                    return pid
                os.kill(pid, signal.SIGCONT)   # it had just finished: let it go, try the next one
        time.sleep(0.005)
    pytest.fail("no worker was seen inside a task")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_stopped_worker_is_named_and_the_run_resumes(tmp_path, uninterrupted):
    """SIGSTOP a worker inside its family: one line naming its pid and the timeout, exit 2, the store
    intact, and the same command resumes to the thresholds of an uninterrupted run."""
    from wcopt.store import EvaluationStore
    out, tmp = tmp_path / "out", tmp_path / "tmp"
    tmp.mkdir()
    env = dict(os.environ, WCOPT_WORKER_TIMEOUT=str(WORKER_TIMEOUT_S), TMPDIR=str(tmp))
    proc = subprocess.Popen(_run_argv(out), env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        pid = _stop_a_busy_worker(proc, str(tmp))
        t_stop = time.monotonic()
        err = proc.communicate(timeout=120)[1]     # bounded: the limit is 5 s
        waited = time.monotonic() - t_stop
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    lines = err.strip().splitlines()
    assert proc.returncode == 2, err
    assert len(lines) == 1 and lines[0].startswith("wcopt: error: "), err
    assert f"pid {pid}" in lines[0] and f"WCOPT_WORKER_TIMEOUT={WORKER_TIMEOUT_S}" in lines[0] \
        and "stopped" in lines[0] and "resumes" in lines[0], lines[0]
    assert WORKER_TIMEOUT_S - 1 <= waited < 120, waited
    assert _state(pid) in ("gone", "Z"), "the stopped worker was left behind"
    assert not glob.glob(str(tmp / "wcopt-workers-*")), "the marker folder was left behind"
    with EvaluationStore.open(out / "store.sqlite", None, read_only=True) as st:
        assert len(st.done()) < 28, "the run should not have finished"
    p = subprocess.run(_run_argv(out), capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert _thresholds(out) == uninterrupted


def test_worker_timeout_is_checked():
    from wcopt.runner import WorkerWatch
    for bad in ("0", "-1", "nan", "soon"):
        os.environ["WCOPT_WORKER_TIMEOUT"] = bad
        try:
            with pytest.raises(SpecError, match="WCOPT_WORKER_TIMEOUT"):
                WorkerWatch("joblib")
        finally:
            del os.environ["WCOPT_WORKER_TIMEOUT"]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_killed_resource_tracker_is_one_warning_line(tmp_path, uninterrupted):
    """SIGKILL loky's resource tracker while the workers run: no traceback, at most one warning line,
    the same results."""
    out, tmp = tmp_path / "out", tmp_path / "tmp"
    tmp.mkdir()
    proc = subprocess.Popen(_run_argv(out), env=dict(os.environ, TMPDIR=str(tmp)), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    killed = None
    try:
        deadline = time.monotonic() + 240
        while killed is None and proc.poll() is None and time.monotonic() < deadline:
            if glob.glob(str(tmp / "wcopt-workers-*" / "*")):     # a worker holds a task: the tracker is up
                for pid in os.listdir("/proc"):
                    if pid.isdigit() and _parent(int(pid)) == proc.pid and "loky.backend.resource_tracker" in \
                            _cmdline(int(pid)):
                        os.kill(int(pid), signal.SIGKILL)
                        killed = int(pid)
            time.sleep(0.01)
        err = proc.communicate(timeout=300)[1]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert killed, "loky's resource tracker was not found"
    assert proc.returncode == 0, err
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) <= 1 and all(ln.startswith("wcopt: warning: joblib") for ln in lines), err
    assert _thresholds(out) == uninterrupted


def _parent(pid: int) -> int:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return int(f.read().rsplit(")", 1)[1].split()[1])
    except (OSError, IndexError, ValueError):
        return -1


def _cmdline(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            return f.read().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


# ------------------------------------------------------------------ a model that misbehaves only in workers
#: Model code that runs only in a worker: the first process to import the valve model is the driver.
_IN_WORKER = ("import os as _os\nif 'VALVE_DRIVER_PID' not in _os.environ:\n"
              "    _os.environ['VALVE_DRIVER_PID'] = str(_os.getpid())\n"
              "IN_WORKER = _os.getpid() != int(_os.environ['VALVE_DRIVER_PID'])\n")


def _valve_run(tmp_path, top: str, build: str) -> subprocess.CompletedProcess:
    """``wcopt run`` of the valve campaign with 2 workers, on a valve model whose build() runs ``build`` first."""
    from pathlib import Path
    data = Path(__file__).parent / "data" / "own_model"
    source = (data / "valve.py").read_text().replace("def build() -> LinearModel:", "def _valve() -> LinearModel:")
    body = "".join(f"    {line}\n" for line in build.strip("\n").splitlines())
    (tmp_path / "valve.py").write_text(f"{_IN_WORKER}{top}\n{source}\n\ndef build():\n{body}    return _valve()\n")
    (tmp_path / "valve.yaml").write_text((data / "valve.yaml").read_text())
    env = {**os.environ, "WCOPT_MODEL_TIMEOUT": "3", "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    env.pop("VALVE_DRIVER_PID", None)
    return subprocess.run([sys.executable, "-m", "wcopt.cli", "run", str(tmp_path / "valve.yaml"), "--quick",
                           "--no-report", "--json", "--workers", "2", "--out", str(tmp_path / "out")],
                          capture_output=True, text=True, timeout=240, env=env)


@pytest.mark.parametrize("top,build", [
    ("import threading, time", "if IN_WORKER:\n    threading.Thread(target=time.sleep, args=(600,)).start()"),
    ("import atexit, time", "if IN_WORKER:\n    atexit.register(time.sleep, 600)"),
])
def test_a_worker_the_model_left_a_thread_or_exit_handler_in_does_not_outlive_the_run(tmp_path, top, build):
    """The worker lived on after the run (loky's idle timeout, 5 min) and held the pipe: the caller hung."""
    p = _valve_run(tmp_path, top, build)
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["out"] == str(tmp_path / "out")


def test_a_model_that_catches_the_time_limit_in_a_worker_is_one_line(tmp_path):
    """Each worker's hard deadline printed its own line, then joblib's TerminatedWorkerError a third."""
    p = _valve_run(tmp_path, "import time", "while IN_WORKER:\n    try:\n        time.sleep(0.05)\n"
                                             "    except BaseException:\n        pass")
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and p.stdout == "" and len(lines) == 1, p.stderr
    assert "valve.py:build: failed: TimeoutError: took more than 3 s (WCOPT_MODEL_TIMEOUT) and did not stop" in lines[0]
    assert "(in joblib worker pid " in lines[0]


# ------------------------------------------------------------------ a runner is runner(fn, items)

def _negate(v):
    return -v


def test_a_runner_calls_fn_on_every_item_and_knows_nothing_of_campaigns():
    """``runner(fn, items)`` in item order (or as they come); runner.py imports no model loader,
    scenarios, search, store or orchestrator."""
    import ast
    from pathlib import Path

    from wcopt.runner import JoblibRunner, SerialRunner
    serial, loky = SerialRunner(), JoblibRunner(2)
    assert not serial.parallel and loky.parallel
    assert list(serial(_negate, [1, 2, 3])) == [-1, -2, -3]
    assert list(loky(_negate, range(6))) == [0, -1, -2, -3, -4, -5]
    assert sorted(loky(_negate, range(6), ordered=False)) == [-5, -4, -3, -2, -1, 0]
    tree = ast.parse((Path(__file__).parents[1] / "wcopt" / "runner.py").read_text())
    names = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)} | \
        {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    assert not names & {"wcopt.model.loader", "wcopt.scenarios", "wcopt.search", "wcopt.store", "wcopt.worstcase"}
