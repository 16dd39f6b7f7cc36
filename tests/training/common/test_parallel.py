"""Local task runs: results from inline and spawned runs, and no worker outlives its parent."""

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ltima.training.common.parallel import run_tasks


def test_inline_and_spawned_runs_give_every_result():
    tasks = [(n,) for n in range(8)]
    want = sorted(math.factorial(n) for n in range(8))
    assert sorted(run_tasks(math.factorial, tasks, workers=1)) == want
    assert sorted(run_tasks(math.factorial, tasks, workers=2)) == want


def _children(pid: int) -> set[int]:
    out = set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.add(int(entry.name))
    return out


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace")
    except OSError:
        return ""


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads the process table in /proc")
def test_workers_exit_when_their_parent_is_killed():
    script = ("import time\nfrom ltima.training.common.parallel import run_tasks\n"
              "list(run_tasks(time.sleep, [(300,), (300,)], workers=2))\n")
    parent = subprocess.Popen([sys.executable, "-c", script])
    workers: set[int] = set()
    try:
        deadline = time.monotonic() + 120
        while len(workers) < 2 and time.monotonic() < deadline:
            time.sleep(0.5)
            workers = {p for p in _children(parent.pid) if "spawn_main" in _cmdline(p)}
        assert len(workers) == 2, "the two workers never started"
        time.sleep(2.0)  # the workers' initializers have run once they take a task
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait()
        deadline = time.monotonic() + 30
        while any(map(_alive, workers)) and time.monotonic() < deadline:
            time.sleep(0.5)
        assert not any(map(_alive, workers)), "a worker outlived its killed parent"
    finally:
        if parent.poll() is None:
            parent.kill()
        for p in workers | _children(parent.pid):
            if _alive(p):
                os.kill(p, signal.SIGKILL)
