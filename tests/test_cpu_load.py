"""benchmarks/cpu_load.py: N processes really spin, and none is left once it ends (its time up,
SIGINT, SIGTERM, or the CpuLoad block left by an exception). No ROS."""

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / 'benchmarks'
sys.path.insert(0, str(BENCHMARKS))

import cpu_load  # noqa: E402


def cpu_seconds(pid: int) -> float:
    """utime + stime of a live process, s (/proc/<pid>/stat)."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(') ', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def alive(pid: int) -> bool:
    try:
        state = Path(f'/proc/{pid}/stat').read_text().rsplit(') ', 1)[1].split()[0]
    except FileNotFoundError:
        return False
    return state != 'Z'


def wait_gone(pids, timeout_s=20.0) -> list[int]:
    """The pids still alive after waiting (bounded) for all of them to go."""
    deadline = time.monotonic() + timeout_s
    while any(alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    return [p for p in pids if alive(p)]


def wait_busy(pids, cpu_s=0.3, timeout_s=60.0) -> dict[int, float]:
    """Each process's CPU time once every one has used `cpu_s` (bounded): they spin."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        used = {p: cpu_seconds(p) for p in pids}
        if all(s >= cpu_s for s in used.values()):
            return used
        time.sleep(0.05)
    return used


def test_the_block_spins_n_processes_and_leaves_none():
    with cpu_load.CpuLoad(procs=2, seconds=120) as load:
        pids = load.pids
        assert len(pids) == 2 and len(set(pids)) == 2
        used = wait_busy(pids)
        assert all(s >= 0.3 for s in used.values()), used
        assert all(alive(p) for p in pids)
    assert load.proc.returncode is not None
    assert wait_gone(pids) == []


def test_an_exception_in_the_block_still_stops_them():
    failed = pytest.raises(RuntimeError, match='the benchmark failed')
    with failed, cpu_load.CpuLoad(procs=1, seconds=120) as load:
        pids = load.pids
        wait_busy(pids)
        raise RuntimeError('the benchmark failed')
    assert wait_gone(pids) == []


@contextlib.contextmanager
def started(procs, seconds):
    """cpu_load.py as a script: (its process, its children's pids); killed, with any child left,
    when the block ends."""
    proc = subprocess.Popen([sys.executable, str(BENCHMARKS / 'cpu_load.py'), '--procs', str(procs),
                             '--seconds', str(seconds)], stdout=subprocess.PIPE, text=True)
    pids = []
    try:
        pids = cpu_load.ready_pids(proc.stdout.readline())
        yield proc, pids
    finally:
        proc.kill()
        proc.wait()
        proc.stdout.close()
        for pid in pids:  # (a failed check must not leave one spinning)
            if alive(pid):
                os.kill(pid, signal.SIGKILL)


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_a_signal_stops_the_children_and_the_script_exits_cleanly(sig):
    with started(2, 120) as (proc, pids):
        assert all(s >= 0.3 for s in wait_busy(pids).values())
        proc.send_signal(sig)
        assert proc.wait(30) == 0
        assert 'stopped 2 process(es)' in proc.stdout.read()
        assert wait_gone(pids) == []


def test_the_time_limit_ends_it():
    with started(1, 1.0) as (proc, pids):
        assert proc.wait(60) == 0
        assert wait_gone(pids) == []


def test_a_child_whose_parent_was_killed_stops_itself():
    with started(1, 120) as (proc, pids):
        wait_busy(pids)
        proc.kill()  # SIGKILL: no clean-up in the parent
        proc.wait()
        assert wait_gone(pids) == []
