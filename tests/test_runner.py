"""Runners: a dask address that is not a scheduler, and loky workers that end with their driver."""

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
    assert time.monotonic() - t0 < 5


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
    http = subprocess.Popen([sys.executable, "-m", "http.server", "0", "--bind", "127.0.0.1"], cwd=tmp_path,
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

    def slow(spec, item):
        open(os.path.join(sys.argv[1], str(os.getpid())), "w").close()
        time.sleep(300)
        return item

    if __name__ == "__main__":
        for _ in JoblibRunner(2).map(slow, [1, 2, 3, 4]):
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
