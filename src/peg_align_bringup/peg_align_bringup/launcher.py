"""launcher: start the whole graph (simulator, tracker, fitter, align server) from one YAML.

    launcher                                  run until Ctrl-C
    launcher -p puma_sim_node.seed=3 -- align_client --sim-target --sim-truth
                                              run a command against the graph, then stop it
    launcher --preset realistic               the simulator's realistic scene and camera
    launcher --write-policy policy.xml        the graph's SROS2 policy (docs/security.md), then exit
    launcher --enclaves -- align_client ...   each node in its enclave, the command in the operator's

Each node is a separate process (its installed executable, as `ros2 run` starts it) in its
own process group, with its output in <log-dir>/<node>.log. The launcher waits for each
node's ready line in turn, and on exit, Ctrl-C or SIGTERM stops them all: SIGINT, then
SIGTERM, then SIGKILL, newest first. `launch/align_demo.launch.py` is the same graph for a
full ROS 2 install.

The YAML is a ROS 2 parameters file keyed by node name (so every node can read its own
section from the same file). A preset is a parameters overlay shipped with the simulator
(puma_sim's config/<name>.yaml), applied over the YAML and under the -p overrides. Some
align_server parameters follow from the simulator's unless given: hole_top_z_m (table + block
height) and workspace_min_m / workspace_max_m (the driver's workspace box).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from peg_align_bringup import security
from peg_align_bringup.console_state import CONSOLE_READY
from peg_align_common import vision_names
from peg_align_control import names as control_names
from puma_sim import names as sim_names
from puma_sim import presets

CONFIG_NAME = 'align_demo.yaml'
SIM_NODE = 'puma_sim_node'


@dataclass(frozen=True)
class NodeSpec:
    name: str  # the node's name: its section in the YAML and its log file
    package: str
    executable: str
    ready: str  # the log line that says it is up


GRAPH = (
    # puma_sim's names module has no constant for its ready line (yet): its log text is used.
    NodeSpec('puma_sim_node', 'puma_sim', 'puma_sim_node', sim_names.SIM_READY),
    NodeSpec('tracker', 'peg_align_vision', 'tracker_node', vision_names.TRACKER_READY),
    NodeSpec('ellipse_fitter', 'peg_align_vision', 'ellipse_fitter_node', vision_names.ELLIPSE_FITTER_READY),
    NodeSpec(control_names.ALIGN_SERVER_NODE, 'peg_align_control', 'align_server',
             control_names.ALIGN_SERVER_READY),
)
# The operator console (--console): a web page on this machine, view only unless the YAML or a -p
# sets console.enable_motion=true.
CONSOLE = NodeSpec('console', 'peg_align_bringup', 'console', CONSOLE_READY)


def default_config() -> Path:
    from ament_index_python.packages import get_package_share_directory

    return Path(get_package_share_directory('peg_align_bringup')) / 'config' / CONFIG_NAME


def _merge(config: dict, overlay: dict) -> None:
    for node, section in overlay.items():
        params = config.setdefault(node, {}).setdefault('ros__parameters', {})
        params.update(section.get('ros__parameters', {}))


def load_config(path: Path, overrides: Iterable[str] = (), preset_names: Iterable[str] = ()) -> dict:
    """The parameters file, each named preset over it, then `node.param=value` overrides (values
    parsed as YAML)."""
    config = presets.read_parameters_file(path)
    for name in preset_names:
        _merge(config, presets.read_parameters_file(presets.preset_path(name)))
    for item in overrides:
        key, sep, text = item.partition('=')
        node, dot, param = key.partition('.')
        if not (sep and dot and node and param):
            raise ValueError(f"override '{item}' is not node.parameter=value")
        if node not in {spec.name for spec in GRAPH + (CONSOLE,)}:
            raise ValueError(f"override '{item}': no node '{node}' "
                             f"(nodes: {[s.name for s in GRAPH + (CONSOLE,)]})")
        config.setdefault(node, {}).setdefault('ros__parameters', {})[param] = yaml.safe_load(text)
    sim = config.get(SIM_NODE, {}).get('ros__parameters', {})
    server = config.setdefault(control_names.ALIGN_SERVER_NODE, {}).setdefault('ros__parameters', {})
    if 'hole_top_z_m' not in server and {'table_height_m', 'block_height_m'} <= sim.keys():
        server['hole_top_z_m'] = float(sim['table_height_m']) + float(sim['block_height_m'])
    for box in ('workspace_min', 'workspace_max'):  # the robot's workspace, which probes respect
        if box + '_m' not in server and box in sim:
            server[box + '_m'] = [float(x) for x in sim[box]]
    return config


def executable_path(package: str, executable: str) -> Path:
    from ament_index_python.packages import get_package_prefix

    path = Path(get_package_prefix(package)) / 'lib' / package / executable
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f'{path} is not an executable: build the workspace (tools/setup.sh)')
    return path


def node_command(spec: NodeSpec, params_file: Path, enclaves: bool = False) -> list[str]:
    """A node's command line, as `ros2 run` would start it; with `enclaves`, its SROS2 enclave
    (security.enclave), which rcl uses when ROS_SECURITY_ENABLE=true (docs/security.md)."""
    cmd = [str(executable_path(spec.package, spec.executable)), '--ros-args',
           '--params-file', str(params_file)]
    return cmd + (['--enclave', security.enclave(spec.name)] if enclaves else [])


def security_environment(enclaves: bool, operator: bool = False) -> dict:
    """The environment of a node (or, with `operator`, of the command run against the graph).
    With `enclaves`, a ROS_SECURITY_ENCLAVE_OVERRIDE from this shell, which rcl would let win
    over every node's own enclave, is dropped for the nodes; the command runs as the operator
    (align_client's enclave) unless the shell's override says otherwise."""
    env = dict(os.environ)
    if enclaves and operator:
        env.setdefault(security.ENCLAVE_OVERRIDE_ENV, security.enclave(security.CLIENT_NODE))
    elif enclaves:
        env.pop(security.ENCLAVE_OVERRIDE_ENV, None)
    return env


@dataclass(frozen=True)
class Respawn:
    """`ros2 launch`'s respawn: a node that exits while the graph runs is started again after
    `delay_s`, at most `max_per_minute` times in any minute (then the graph stops: a node that
    cannot stay up is a fault to fix, not to hide). `max_per_minute` 0: no respawn."""

    delay_s: float = 2.0
    max_per_minute: int = 3


@dataclass
class NodeRun:
    spec: NodeSpec
    proc: subprocess.Popen
    log: Path
    restarts: list[float] = field(default_factory=list)  # monotonic times of its restarts (last minute)
    restarted: int = 0  # restarts in all


class Graph:
    """The running processes; a context manager that always stops them. While it runs, a
    supervisor thread restarts a node that exits (Respawn)."""

    def __init__(self, config: dict, log_dir: Path, quiet: bool = False, enclaves: bool = False,
                 respawn: Respawn = Respawn(), nodes: tuple[NodeSpec, ...] = GRAPH):
        self.config, self.log_dir, self.quiet, self.enclaves = config, log_dir, quiet, enclaves
        self.nodes = nodes
        self.respawn = respawn
        self.runs: list[NodeRun] = []
        self._lock = threading.Lock()
        self._stopping = threading.Event()
        self._supervisor: threading.Thread | None = None
        self.failure: str | None = None  # why the supervisor gave up
        self._ready_timeout_s = 90.0
        log_dir.mkdir(parents=True, exist_ok=True)
        self.params_file = log_dir / 'parameters.yaml'
        self.params_file.write_text(yaml.safe_dump(config, sort_keys=False))

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()

    def _spawn(self, spec: NodeSpec, log: Path, mode: str = 'w') -> subprocess.Popen:
        cmd = node_command(spec, self.params_file, self.enclaves)
        env = {**security_environment(self.enclaves), 'PYTHONUNBUFFERED': '1'}
        with open(log, mode) as out:
            if mode == 'a':
                out.write(f'\n[launcher] --- {spec.name} restarted ---\n')
                out.flush()
            return subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                    start_new_session=True, env=env)

    def start(self, ready_timeout_s: float = 90.0) -> None:
        self._ready_timeout_s = ready_timeout_s
        for spec in self.nodes:
            log = self.log_dir / f'{spec.name}.log'
            run = NodeRun(spec, self._spawn(spec, log), log)
            with self._lock:
                self.runs.append(run)
            self._wait_ready(run, ready_timeout_s)
            if not self.quiet:
                say(f'{spec.name} ready (pid {run.proc.pid}, log {log})')
        self._supervisor = threading.Thread(target=self._supervise, name='launcher-respawn', daemon=True)
        self._supervisor.start()

    def _wait_ready(self, run: NodeRun, timeout_s: float, offset: int = 0):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and not self._stopping.is_set():
            text = run.log.read_text(errors='replace')[offset:]
            if run.spec.ready in text:
                return
            if run.proc.poll() is not None:
                raise RuntimeError(f'{run.spec.name} exited ({run.proc.returncode}) before it was ready:\n'
                                   + text[-3000:])
            time.sleep(0.1)
        if not self._stopping.is_set():
            raise TimeoutError(f"{run.spec.name} did not log '{run.spec.ready}' within {timeout_s:g} s "
                               f'(see {run.log})')

    def _supervise(self):
        while not self._stopping.wait(0.2):
            for run in list(self.runs):
                code = run.proc.poll()
                if code is None or self._stopping.is_set():
                    continue
                try:
                    self._restart(run, code)
                except (RuntimeError, TimeoutError, OSError) as err:
                    if self._stopping.is_set():
                        return  # the graph is being stopped: the restart's failure is moot
                    self.failure = str(err)
                    say(f'error: {err}: stopping the graph')
                    os.kill(os.getpid(), signal.SIGTERM)  # the main thread stops everything
                    return

    def _restart(self, run: NodeRun, code: int):
        now = time.monotonic()
        run.restarts = [t for t in run.restarts if now - t < 60.0]
        if len(run.restarts) >= self.respawn.max_per_minute:
            limit = self.respawn.max_per_minute
            raise RuntimeError(f'{run.spec.name} exited ({code}; see {run.log}) and was restarted {limit} '
                               f'time(s) within a minute already' if limit else
                               f'{run.spec.name} exited ({code}; see {run.log}); respawn is off')
        say(f'{run.spec.name} exited ({code}): restarting it in {self.respawn.delay_s:g} s '
            f'(restart {len(run.restarts) + 1} of at most {self.respawn.max_per_minute} a minute)')
        if self._stopping.wait(self.respawn.delay_s):
            return
        offset = len(run.log.read_text(errors='replace'))
        run.restarts.append(time.monotonic())
        run.restarted += 1
        with self._lock:
            if self._stopping.is_set():
                return
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(run.proc.pid, signal.SIGKILL)  # what the dead node left in its group
            run.proc = self._spawn(run.spec, run.log, mode='a')
        try:
            self._wait_ready(run, self._ready_timeout_s, offset)
        except RuntimeError as err:  # it died again before it was ready: the budget decides
            say(f'{run.spec.name} did not come up: {str(err).splitlines()[0]}')
            return
        except TimeoutError as err:
            say(f'{err}: stopping it to try again')
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(run.proc.pid, signal.SIGKILL)
            return
        if not self._stopping.is_set():
            say(f'{run.spec.name} ready again (pid {run.proc.pid})')

    def check_alive(self) -> None:
        if self.failure is not None:
            raise RuntimeError(self.failure)

    def stop(self) -> None:
        """Stop every node, newest first. A second Ctrl-C or SIGTERM meanwhile does not cut this
        short: a node left running in its own session would outlive the launcher."""
        self._stopping.set()
        try:
            self._stop_all()
        except KeyboardInterrupt:
            self._stop_all()
            raise

    def _stop_all(self):
        if self._supervisor is not None and self._supervisor is not threading.current_thread():
            self._supervisor.join(10.0)
        with self._lock:
            runs = list(self.runs)
        for run in reversed(runs):
            proc = run.proc
            for sig, wait_s in ((signal.SIGINT, 5.0), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
                if proc.poll() is not None:
                    break
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, sig)
                with contextlib.suppress(subprocess.TimeoutExpired):
                    proc.wait(wait_s)
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(proc.pid, signal.SIGKILL)  # anything the node left in its group
        with self._lock:
            self.runs = []


def console_address(graph: Graph) -> str:
    """The console's ready line ('console ready: http://...'), from its log."""
    log = graph.log_dir / f'{CONSOLE.name}.log'
    lines = [line for line in log.read_text(errors='replace').splitlines() if CONSOLE_READY in line]
    return lines[-1][lines[-1].index(CONSOLE_READY):] if lines else f'{CONSOLE_READY} (see {log})'


def say(text: str) -> None:
    print(f'[launcher] {text}', flush=True)


def parse_args(argv: list[str]) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog='launcher', description=__doc__.split('\n\n')[0])
    ap.add_argument('--config', type=Path, help=f'parameters YAML (default: the installed {CONFIG_NAME})')
    ap.add_argument('-p', '--param', action='append', default=[], metavar='NODE.NAME=VALUE',
                    help='override one parameter (repeatable)')
    ap.add_argument('--preset', action='append', default=[], metavar='NAME',
                    help="a simulator preset over the YAML, e.g. 'realistic' (puma_sim's config/NAME.yaml)")
    ap.add_argument('--log-dir', type=Path, help='where the node logs go (default: a new temp folder)')
    ap.add_argument('--ready-timeout', type=float, default=90.0, help='s per node')
    ap.add_argument('--respawn-delay', type=float, default=Respawn.delay_s, metavar='S',
                    help='s before a node that exited is started again (default %(default)s)')
    ap.add_argument('--max-respawns', type=int, default=Respawn.max_per_minute, metavar='N',
                    help='restarts of one node in any minute before the graph stops (default '
                         '%(default)s; 0: no respawn, a node that exits stops the graph)')
    ap.add_argument('--enclaves', action='store_true',
                    help='start each node in its SROS2 enclave /peg_align/<node>, the command in '
                         "align_client's (used when ROS_SECURITY_ENABLE=true; docs/security.md)")
    ap.add_argument('--console', action='store_true',
                    help='also start the operator console (http://127.0.0.1:8080/; view only unless '
                         '-p console.enable_motion=true); without a command the graph runs until Ctrl-C')
    ap.add_argument('--write-policy', type=Path, metavar='FILE',
                    help="write the graph's SROS2 policy (who may move the robot) to FILE and exit")
    ap.add_argument('command', nargs=argparse.REMAINDER, help='-- a command to run against the graph')
    return ap.parse_args(argv)


def run_command(command: Sequence[str], env: dict[str, str] | None = None) -> int:
    """Run a command to its end. Ctrl-C reaches it too (same terminal process group); the graph
    stays up meanwhile so that the command can finish cleanly (align_client cancels its goal)."""
    proc = subprocess.Popen(command, env=env)
    deadline = None
    while True:
        try:
            return proc.wait(timeout=None if deadline is None else max(0.1, deadline - time.monotonic()))
        except KeyboardInterrupt:
            if deadline is None and _TERMINATED.is_set():  # a SIGTERM (or the supervisor giving
                proc.terminate()  # up) reached only this process: pass it on
            deadline = deadline or time.monotonic() + 30.0
        except subprocess.TimeoutExpired:
            proc.kill()
            return proc.wait()


_TERMINATED = threading.Event()


def _raise_interrupt(_signum, _frame):
    _TERMINATED.set()
    raise KeyboardInterrupt


def interrupt_on_signals() -> None:
    """SIGINT and SIGTERM raise KeyboardInterrupt, so `with Graph(...)` stops the nodes.

    Started from a non-interactive shell's background, SIGINT arrives ignored, and the nodes
    would inherit that: handling it makes Ctrl-C work here and SIGINT reach the nodes.
    """
    signal.signal(signal.SIGTERM, _raise_interrupt)
    signal.signal(signal.SIGINT, signal.default_int_handler)


def main(argv: list[str] | None = None) -> None:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    command = args.command[1:] if args.command[:1] == ['--'] else args.command
    if args.write_policy:
        say(f'{args.write_policy}: {security.write_policy(args.write_policy)} enclaves under '
            f'{security.ENCLAVE_ROOT} (docs/security.md)')
        sys.exit(0)
    interrupt_on_signals()
    code, graph = 0, None
    try:
        config = load_config(args.config or default_config(), args.param, args.preset)
        log_dir = args.log_dir or Path(tempfile.mkdtemp(prefix='peg_align_'))
        if args.respawn_delay < 0 or args.max_respawns < 0:
            raise ValueError('--respawn-delay and --max-respawns must be >= 0')
        respawn = Respawn(args.respawn_delay, args.max_respawns)
        if args.console and args.enclaves:
            raise ValueError('--console has no SROS2 enclave yet: use it without --enclaves')
        nodes = GRAPH + (CONSOLE,) if args.console else GRAPH
        with Graph(config, log_dir, enclaves=args.enclaves, respawn=respawn, nodes=nodes) as graph:
            graph.start(args.ready_timeout)
            if args.console:
                say(console_address(graph))
            say('graph ready' + (f': running {" ".join(command)}' if command else ' (Ctrl-C stops it)'))
            if command:
                code = run_command(command, security_environment(args.enclaves, operator=True))
            else:
                while True:
                    graph.check_alive()
                    time.sleep(0.5)
            graph.check_alive()
    except KeyboardInterrupt:
        failure = graph.failure if graph is not None else None
        say('stopping' + (' (a node could not be kept running)' if failure else ''))
        code = 1 if failure else 130
    except (RuntimeError, TimeoutError, FileNotFoundError, ValueError) as err:
        say(f'error: {err}')
        code = 1
    say('all nodes stopped')
    sys.exit(code)


if __name__ == '__main__':
    main()
