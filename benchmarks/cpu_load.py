"""A busy computer on demand (not a test): N processes that spin the CPU for at most S seconds.

A robot's computer is never idle (the arm's driver, the cell's logic, a browser), so the
product must align with a busy process beside it. This makes that busy process: N children,
each a pure Python loop that never sleeps, for S seconds at most. It stops them, and waits for
them, at the end, on SIGINT (Ctrl-C) and on SIGTERM; a child whose parent died stops itself
(it watches its parent), so none is ever left spinning.

    python benchmarks/cpu_load.py --procs 2 --seconds 600

`bench_align --load N` and the loaded system test run it beside the graph (`CpuLoad`).
"""

from __future__ import annotations

import argparse
import contextlib
import multiprocessing
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

READY = 'cpu_load: spinning'  # printed (with the children's pids) once every child runs
PARENT_CHECK_S = 0.5  # how often a child looks whether its parent is still there


def spin(seconds: float, parent_pid: int) -> None:
    """One busy child: a loop with no sleep, until the time is up or its parent is gone."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)  # the parent stops it with SIGTERM; Ctrl-C too
    end = time.monotonic() + seconds
    check = time.monotonic() + PARENT_CHECK_S
    x = 0
    while True:
        for _ in range(10_000):
            x = (x * 1103515245 + 12345) & 0x7FFFFFFF
        now = time.monotonic()
        if now >= end:
            return
        if now >= check:
            if os.getppid() != parent_pid:
                return
            check = now + PARENT_CHECK_S


def ready_pids(line: str) -> list[int]:
    """The children's pids from the line printed once they run (READY), or ValueError."""
    if not line.startswith(READY):
        raise ValueError(f'cpu_load did not start: {line.strip() or "no output"}')
    return [int(p) for p in line.split('pids ', 1)[1].split(', for')[0].split()]


class _Stop(Exception):
    pass


def _raise_stop(_signum, _frame):
    raise _Stop


def run(procs: int, seconds: float) -> int:
    """Spin `procs` children for at most `seconds`; every child is gone when this returns."""
    context = multiprocessing.get_context('spawn')  # a fresh interpreter: no inherited handlers or locks
    children = []
    previous = {sig: signal.signal(sig, _raise_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        for _ in range(procs):
            child = context.Process(target=spin, args=(seconds, os.getpid()), daemon=True)
            child.start()
            children.append(child)
        print(f'{READY} {procs} process(es), pids {" ".join(str(c.pid) for c in children)}, for at most '
              f'{seconds:g} s', flush=True)
        for child in children:
            child.join()
        return 0
    except _Stop:
        return 0
    finally:
        for sig in previous:
            signal.signal(sig, signal.SIG_IGN)  # a second signal must not cut the clean-up short
        for child in children:
            if child.is_alive():
                child.terminate()
        for child in children:
            child.join(5.0)
            if child.is_alive():
                child.kill()
                child.join()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        print(f'cpu_load: stopped {len(children)} process(es)', flush=True)


class CpuLoad:
    """`cpu_load.py` as a child process, for a benchmark or a test: started on entry, stopped
    (SIGTERM, then SIGKILL to its whole group) on exit, whatever ended the block.

        with CpuLoad(procs=2, seconds=3600):
            ...   # the work to measure beside a busy computer
    """

    def __init__(self, procs: int, seconds: float, log=subprocess.DEVNULL):
        self.procs, self.seconds, self._log = procs, seconds, log
        self.proc: subprocess.Popen | None = None
        self.pids: list[int] = []

    def __enter__(self) -> CpuLoad:
        if self.procs <= 0:
            return self
        self.proc = subprocess.Popen(
            [sys.executable, str(Path(__file__).resolve()), '--procs', str(self.procs), '--seconds',
             str(self.seconds)], stdout=subprocess.PIPE, stderr=self._log, text=True, start_new_session=True)
        try:
            self.pids = ready_pids(self.proc.stdout.readline())  # once every child runs
        except ValueError as err:
            self.__exit__(None, None, None)
            raise RuntimeError(str(err)) from None
        return self

    def __exit__(self, *_exc) -> None:
        if self.proc is None:
            return
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10.0)
            except subprocess.TimeoutExpired:
                pass
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.proc.pid, signal.SIGKILL)  # anything left in its group
        self.proc.wait()
        self.proc.stdout.close()

    def describe(self) -> str:
        """The load, for a report's header."""
        if self.procs <= 0:
            return 'load: none (nothing else started beside the graph)'
        return (f'load: {self.procs} busy process(es) beside the graph (benchmarks/cpu_load.py, pure CPU '
                f'spin) on {os.cpu_count()} cores')


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--procs', type=int, default=1, help='busy processes (default 1)')
    ap.add_argument('--seconds', type=float, default=60.0, help='at most this long (default 60 s)')
    args = ap.parse_args(argv)
    if args.procs < 1 or not args.seconds > 0:
        ap.error('--procs must be >= 1 and --seconds > 0')
    return run(args.procs, args.seconds)


if __name__ == '__main__':
    sys.exit(main())
