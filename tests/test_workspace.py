"""The workspace sets itself up idempotently, finds executables like `ros2 run`, and lints clean."""

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

from harness import NodeProcess, executable_path

ROOT = Path(__file__).resolve().parents[1]
WS = ROOT / 'ros_ws'


def run_setup(env=None):
    return subprocess.run(['bash', str(ROOT / 'tools' / 'setup.sh')], capture_output=True, text=True,
                          env=env, timeout=900)


def test_setup_is_idempotent():
    """A second run with nothing changed neither reinstalls nor rebuilds anything."""
    install = WS / 'install' / 'setup.bash'
    before = install.stat().st_mtime_ns
    venv_before = (WS / '.venv' / 'pyvenv.cfg').stat().st_mtime_ns
    result = run_setup()
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'virtual environment up to date' in result.stdout
    assert 'workspace build up to date' in result.stdout
    assert 'colcon build' not in result.stdout
    assert install.stat().st_mtime_ns == before
    assert (WS / '.venv' / 'pyvenv.cfg').stat().st_mtime_ns == venv_before


def test_setup_names_a_missing_compiler(tmp_path):
    """With no C compiler on PATH the script stops at once and says what to install."""
    bin_dir = tmp_path / 'bin'
    bin_dir.mkdir()
    for tool in ('python3', 'cmake', 'make', 'bash', 'uname', 'sha256sum', 'cut', 'cat', 'tr', 'grep',
                 'paste', 'dirname'):
        found = subprocess.run(['bash', '-c', f'command -v {tool}'], capture_output=True, text=True).stdout
        if found.strip():
            (bin_dir / tool).symlink_to(found.strip())
    env = {k: v for k, v in os.environ.items() if k not in ('ROS_DISTRO', 'AMENT_PREFIX_PATH')}
    env['PATH'] = str(bin_dir)
    result = run_setup(env)
    assert result.returncode != 0
    assert 'no C compiler found' in result.stderr


def test_setup_refuses_an_unsupported_python(tmp_path):
    fake = tmp_path / 'python3'
    fake.write_text('#!/bin/sh\necho 3.9\n')
    fake.chmod(0o755)
    result = run_setup({**os.environ, 'PYTHON': str(fake)})
    assert result.returncode != 0
    assert 'Python 3.9 is not supported' in result.stderr


def test_setup_refuses_a_python_other_than_the_ros_installs(tmp_path):
    """With a ROS 2 Jazzy install sourced, the venv must be of the Python its rclpy was built for."""
    other = '3.12' if sys.version_info[:2] != (3, 12) else '3.11'
    (tmp_path / 'lib' / f'python{other}' / 'site-packages' / 'rclpy').mkdir(parents=True)
    env = {k: v for k, v in os.environ.items() if not k.startswith('_PA_')}
    env.update(ROS_DISTRO='jazzy', AMENT_PREFIX_PATH=str(tmp_path), PYTHON=sys.executable)
    result = run_setup(env)
    assert result.returncode != 0
    assert f'built for Python {other}' in result.stderr and f'PYTHON=/usr/bin/python{other}' in result.stderr


def test_executables_run_under_the_venvs_interpreter():
    """colcon builds the Python packages with the interpreter it runs under: the venv's."""
    for package, name in (('puma_sim', 'puma_sim_node'), ('peg_align_control', 'align_server')):
        shebang = (WS / 'install' / package / 'lib' / package / name).read_text().splitlines()[0]
        interpreter = Path(shebang[2:].split()[0])
        assert interpreter.parent.resolve() == (WS / '.venv' / 'bin').resolve(), shebang


def test_executables_are_where_ros2_run_looks():
    """Each ament_python package's console scripts are installed in <prefix>/lib/<package>/, as
    executables that start the package's entry point. (test_align_e2e runs `launcher` and
    `align_client` from there end to end; the nodes start from there in every system test.)"""
    from ament_index_python.packages import get_package_prefix

    declared = {}
    for package in ('peg_align_common', 'puma_sim', 'peg_align_vision', 'peg_align_control',
                    'peg_align_bringup', 'peg_align_bag_tools'):
        prefix = Path(get_package_prefix(package))
        setup_cfg = (ROOT / 'src' / package / 'setup.cfg').read_text()
        assert f'install_scripts=$base/lib/{package}' in setup_cfg
        assert prefix == WS / 'install' / package
        setup_py = (ROOT / 'src' / package / 'setup.py').read_text()
        for name in re.findall(r"'(\w+) = [\w.]+:main'", setup_py):
            declared[name] = package
            path = executable_path(package, name)  # where `ros2 run <package> <name>` looks
            assert path == prefix / 'lib' / package / name
            assert f"'console_scripts', '{name}'" in path.read_text(), path  # this entry point's script
    assert {'puma_sim_node', 'tracker_node', 'ellipse_fitter_node', 'align_server', 'align_client',
            'launcher', 'bag_record', 'bag_play'} <= declared.keys(), declared


def test_harness_escalates_to_sigkill(ros_domain):
    """A process that ignores SIGINT and SIGTERM is still stopped, and its output kept."""
    script = ('import signal, time\n'
              'signal.signal(signal.SIGINT, signal.SIG_IGN)\n'
              'signal.signal(signal.SIGTERM, signal.SIG_IGN)\n'
              'print("stubborn", flush=True)\n'
              'time.sleep(60)\n')
    proc = NodeProcess(None, 'stubborn', ros_domain.env(), command=[sys.executable, '-c', script])
    proc.wait_for_output('stubborn', timeout=10)
    start = time.monotonic()
    code = proc.stop(sigint_timeout=0.5, sigterm_timeout=0.5)
    assert code == -signal.SIGKILL
    assert time.monotonic() - start < 30  # a sanity bound on the escalation, not a performance figure
    assert 'stubborn' in proc.output()
    proc.cleanup_log()


def test_each_module_gets_its_own_domain(ros_domain):
    assert os.environ['ROS_DOMAIN_ID'] == str(ros_domain.domain_id) != '0'
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'


def test_lint_is_clean():
    ruff = WS / '.venv' / 'bin' / 'ruff'
    result = subprocess.run([str(ruff), 'check', 'src', 'tests', 'benchmarks', 'tools'],
                            cwd=ROOT, capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
