"""Start real node executables as separate processes, each test group on its own DDS domain.

Plain helpers (no pytest here); `conftest.py` turns them into fixtures. A node is found the
way `ros2 run` finds it: `<prefix of package>/lib/<package>/<executable>`.
"""

import contextlib
import fcntl
import os
import signal
import subprocess
import tempfile
import time
from pathlib import Path

import yaml

DOMAIN_LOCK_DIR = Path(tempfile.gettempdir()) / 'peg_align_domains'
# Linux DDS port arithmetic allows domain ids 0..101 (232 with fewer participants); 0 is the
# default that stray nodes use, so tests never take it.
DOMAIN_IDS = range(20, 100)


class DomainLease:
    """Holds an exclusive ROS_DOMAIN_ID (a file lock) so parallel test runs never share one."""

    def __init__(self):
        DOMAIN_LOCK_DIR.mkdir(exist_ok=True)
        for domain_id in DOMAIN_IDS:
            handle = open(DOMAIN_LOCK_DIR / f'{domain_id}.lock', 'w')
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                handle.close()
                continue
            self.domain_id, self._handle = domain_id, handle
            return
        raise RuntimeError(f'no free ROS_DOMAIN_ID in {DOMAIN_IDS}: stale test runs still hold them')

    def env(self, base=None):
        """Environment for a process on this domain, discovery limited to this machine."""
        env = dict(os.environ if base is None else base)
        env['ROS_DOMAIN_ID'] = str(self.domain_id)
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        env.pop('ROS_LOCALHOST_ONLY', None)  # deprecated in Jazzy; conflicts with the range
        env['PYTHONUNBUFFERED'] = '1'
        return env

    def release(self):
        self._handle.close()


def executable_path(package, executable):
    from ament_index_python.packages import get_package_prefix

    path = Path(get_package_prefix(package)) / 'lib' / package / executable
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f'{path} is not an executable: is {package} built (tools/setup.sh)?')
    return path


class NodeProcess:
    """One node executable running in its own process group, output captured to a file."""

    def __init__(self, package, executable, env, parameters=None, args=(), name=None, command=None):
        """Start `<package>/<executable>` (or, for test helpers, an explicit `command` list)."""
        self.label = name or f'{package}/{executable}'
        self._log = tempfile.NamedTemporaryFile('w+', prefix=f'{executable}-', suffix='.log', delete=False)
        cmd = list(command) if command else [str(executable_path(package, executable)), *args]
        if parameters:
            self._params = tempfile.NamedTemporaryFile('w', suffix='.yaml', delete=False)
            yaml.safe_dump({'/**': {'ros__parameters': parameters}}, self._params)
            self._params.close()
            cmd += ['--ros-args', '--params-file', self._params.name]
        else:
            self._params = None
        self.cmd = cmd
        self.proc = subprocess.Popen(cmd, env=env, stdout=self._log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, start_new_session=True)

    @property
    def returncode(self):
        return self.proc.poll()

    def output(self):
        self._log.flush()
        return Path(self._log.name).read_text(errors='replace')

    def wait_for_output(self, text, timeout=30.0):
        """Wait until the process printed `text`; raise with its output if it exits or times out."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.output():
                return
            if self.returncode is not None:
                raise RuntimeError(f'{self.label} exited ({self.returncode}) before printing '
                                   f'{text!r}:\n{self.output()}')
            time.sleep(0.1)
        raise TimeoutError(f'{self.label} did not print {text!r} in {timeout} s:\n{self.output()}')

    def stop(self, sigint_timeout=5.0, sigterm_timeout=3.0):
        """SIGINT, then SIGTERM, then SIGKILL (to the whole process group); returns the exit code."""
        for sig, timeout in ((signal.SIGINT, sigint_timeout), (signal.SIGTERM, sigterm_timeout),
                             (signal.SIGKILL, 5.0)):
            if self.proc.poll() is not None:
                break
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, sig)
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.proc.wait(timeout)
        # Children the node may have left in its group go too.
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.proc.pid, signal.SIGKILL)
        if self._params is not None:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self._params.name)
        return self.proc.returncode

    def cleanup_log(self):
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self._log.name)


def spin_until(node, predicate, timeout=10.0, step=0.05):
    """Spin the test node's executor until predicate() is true; return it (False on timeout)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        node.executor_for_test.spin_once(timeout_sec=step)
    return bool(predicate())


def wait_future(node, future, timeout=10.0):
    """Spin until an rclpy future completes; return its result or raise TimeoutError."""
    if not spin_until(node, future.done, timeout):
        raise TimeoutError(f'no answer within {timeout} s')
    return future.result()


def call_service(node, client, request, timeout=10.0, resend=True):
    """A service's response, spinning the test node; TimeoutError if there is none. A lost
    answer is resent (node_support.call_with_resend): resend=False for a request the server
    must not run twice."""
    from peg_align_common.node_support import RESEND_S, call_with_resend

    assert client.wait_for_service(timeout_sec=10.0), f'{client.srv_name} not available'
    return call_with_resend(client, request, timeout, lambda f, t: spin_until(node, f.done, t),
                            RESEND_S if resend else None)


def get_parameters(node, node_name, names):
    """The current values of a running node's parameters (its get_parameters service), as Python
    values (arrays as lists): what a refused set must have left alone and an accepted one changed."""
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python

    client = node.create_client(GetParameters, f'{node_name}/get_parameters')
    values = call_service(node, client, GetParameters.Request(names=list(names))).values
    return [v if isinstance(v, (bool, int, float, str)) else list(v)
            for v in map(parameter_value_to_python, values)]


def start_graph_nodes(launch, overrides=(), presets=(), camera_side_only=False, timeout=90.0):
    """The product's nodes as the launcher starts them (config/align_demo.yaml through its
    loader, with these `node.parameter=value` overrides and presets), each waited for until it
    logged its ready line; with `camera_side_only`, only the simulator and the tracker. `launch`
    is the fixture's. The node processes by node name."""
    from peg_align_bringup.launcher import GRAPH, default_config, load_config

    config = load_config(default_config(), list(overrides), presets)
    specs = GRAPH[:2] if camera_side_only else GRAPH
    if camera_side_only:
        assert [spec.executable for spec in specs] == ['puma_sim_node', 'tracker_node'], specs
    nodes = {}
    for spec in specs:
        nodes[spec.name] = launch(spec.package, spec.executable, config[spec.name]['ros__parameters'],
                                  name=spec.name)
        nodes[spec.name].wait_for_output(spec.ready, timeout=timeout)
    return nodes


def stamp_s(stamp) -> float:
    """A builtin_interfaces/Time (a header's stamp, a Clock's clock, GetSimTruth's stamp) in s."""
    return stamp.sec + stamp.nanosec * 1e-9


def wait_for_camera(node, timeout=30.0):
    """Until the tracker answers detect with a camera image (before its first frame it says it has
    none, and the server rejects every goal); the answer. Fails the test when none comes."""
    from peg_align_common import vision_names
    from peg_align_interfaces.srv import DetectFeatures

    detect = node.create_client(DetectFeatures, vision_names.DETECT_SERVICE)
    answers = []

    def has_images():
        answers.append(call_service(node, detect, DetectFeatures.Request(), 10.0))
        return answers[-1].success

    assert spin_until(node, has_images, timeout), \
        f'no camera images at the tracker: {answers[-1].message if answers else "no answer"}'
    return answers[-1]


def move_to(node, x, y, z, theta6, speed=0.0, rate=0.0, feedback=None, cancel_after_feedback=None,
            timeout=60.0):
    """The robot driver's MoveTo to this tip pose (m, rad; 0 speeds: the driver's defaults), its
    server found and the goal accepted; its result response (.status, .result). `feedback`, a
    list, gets the feedback messages; `cancel_after_feedback`: cancel once that many came. One
    client per test node, kept: a new one would wait for discovery again at every move."""
    from rclpy.action import ActionClient

    from peg_align_common import contract
    from peg_align_interfaces.action import MoveTo

    if getattr(node, 'move_to_client_for_test', None) is None:
        node.move_to_client_for_test = ActionClient(node, MoveTo, contract.MOVE_TO_ACTION)
    client = node.move_to_client_for_test
    feedback = [] if feedback is None else feedback
    assert spin_until(node, client.server_is_ready, 20.0), f'no {contract.MOVE_TO_ACTION} server'
    goal = MoveTo.Goal(x=float(x), y=float(y), z=float(z), theta6=float(theta6),
                       max_linear_speed=float(speed), max_turn_rate=float(rate))
    handle = wait_future(node, client.send_goal_async(goal, lambda m: feedback.append(m.feedback)), 20.0)
    assert handle.accepted
    if cancel_after_feedback:
        assert spin_until(node, lambda: len(feedback) >= cancel_after_feedback, 20.0)
        wait_future(node, handle.cancel_goal_async())
    return goal_result(node, handle, timeout)


# --- the /align action and the simulator's ground truth, for the end-to-end tests -------------

def sim_truth(node, hole=-1):
    """The simulator's GetSimTruth answer (evaluation only), verdict judged against `hole`."""
    from peg_align_interfaces.srv import GetSimTruth
    from puma_sim import names as sim_names

    client = node.create_client(GetSimTruth, sim_names.GET_TRUTH_SERVICE)
    return call_service(node, client, GetSimTruth.Request(target_hole=hole), 10.0)


def set_sim_parameters(node, values: dict, node_name: str = '/puma_sim_node'):
    """Set the simulator's parameters in one SetParameters call; its results, in order."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    client = node.create_client(SetParameters, f'{node_name}/set_parameters')
    request = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg()
                                                for k, v in values.items()])
    return call_service(node, client, request).results


def align_action(node):
    """An ActionClient on /align, its server found."""
    from rclpy.action import ActionClient

    from peg_align_control import names
    from peg_align_interfaces.action import Align

    client = ActionClient(node, Align, names.ALIGN_ACTION)
    assert client.wait_for_server(timeout_sec=10.0)
    return client


def send_goal(node, client, feedback_callback=None, **fields):
    """Send an Align goal with these fields; returns the goal handle (accepted or not)."""
    from peg_align_interfaces.action import Align

    sent = client.send_goal_async(Align.Goal(**fields), feedback_callback=feedback_callback)
    return wait_future(node, sent, 30.0)


def goal_result(node, handle, timeout=60.0):
    """The goal's result response (its .status and .result), or TimeoutError. The result request
    is a service call whose answer the rmw can drop ("failed to send response (timeout)") while
    the server's result writer has not matched this client yet, so it is asked again every
    ResultWatch.RESULT_CHECK_S, as align_client does."""
    from peg_align_control.align_client import ResultWatch

    futures = [handle.get_result_async()]
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        step = min(ResultWatch.RESULT_CHECK_S, max(0.0, deadline - time.monotonic()))
        if spin_until(node, lambda: any(f.done() for f in futures), step):
            return next(f for f in futures if f.done()).result()
        futures.append(handle.get_result_async())
    raise TimeoutError(f'no goal result within {timeout} s ({len(futures)} requests sent)')


LAUNCH_FILE = (Path(__file__).resolve().parents[1] / 'src' / 'peg_align_bringup' / 'launch'
               / 'align_demo.launch.py')
LAUNCH_DEFAULTS = {'config': 'c.yaml', 'preset': '', 'enclaves': 'false', 'respawn': 'true',
                   'respawn_delay': '2.0', 'respawn_max_retries': '10', 'console': 'false'}


def launch_file_nodes(monkeypatch, **arguments):
    """The Node actions launch/align_demo.launch.py makes for these launch arguments (as
    strings), with stand-ins for launch and launch_ros, which this workspace does not have."""
    import importlib.util
    import sys
    import types

    made = []

    class Node:
        def __init__(self, **kwargs):
            made.append(kwargs)

    class LaunchConfiguration:
        def __init__(self, name):
            self.name = name

        def perform(self, context):
            return context[self.name]

    stubs = {'launch': {'LaunchDescription': list}, 'launch_ros': {},
             'launch.actions': {'DeclareLaunchArgument': dict, 'OpaqueFunction': dict},
             'launch.substitutions': {'LaunchConfiguration': LaunchConfiguration},
             'launch_ros.actions': {'Node': Node}}
    for name, attrs in stubs.items():
        monkeypatch.setitem(sys.modules, name, types.SimpleNamespace(**attrs))
    spec = importlib.util.spec_from_file_location('align_demo_launch', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module._nodes({**LAUNCH_DEFAULTS, **arguments})
    return made
