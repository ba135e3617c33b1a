"""Every package.xml declares what its package imports, under keys rosdep resolves.

`rosdep install --from-paths src --ignore-src` installs what the manifests name: an import that
no manifest declares is missing on a fresh ROS 2 install, and a key rosdep does not know stops it
outright. ROS packages are keyed by their own name; Python libraries by their rosdep keys (from
ros/rosdistro's rosdep/python.yaml: pybullet and rosbags exist only as pip keys).
"""

import ast
import re
import sys
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / 'src'
PACKAGES = sorted(p.parent for p in SRC.glob('*/package.xml'))

# Python module -> rosdep key
PYTHON_KEYS = {
    'numpy': 'python3-numpy', 'cv2': 'python3-opencv', 'yaml': 'python3-yaml',
    'matplotlib': 'python3-matplotlib', 'scipy': 'python3-scipy', 'pytest': 'python3-pytest',
    'pybullet': 'python3-pybullet-pip', 'pybullet_data': 'python3-pybullet-pip',
    'rosbags': 'python3-rosbags-pip', 'mcap': 'mcap-ros2-support', 'mcap_ros2': 'mcap-ros2-support',
    'aiohttp': 'python3-aiohttp',
}
# ROS packages imported under their own names (messages, services, launch, the client library)
ROS_NAMES = {'rclpy', 'launch', 'launch_ros', 'ament_index_python', 'rosidl_runtime_py'}
NOT_KEYS = {'python3-pybullet', 'python3-rosbags'}  # what rosdep does not know


def manifest(package: Path) -> tuple[set[str], set[str], set[str]]:
    """(runtime, test-only, build) dependency keys of a package.xml."""
    root = ElementTree.parse(package / 'package.xml').getroot()
    keys = {tag: {e.text.strip() for e in root.iter(tag)} for tag in
            ('depend', 'exec_depend', 'test_depend', 'build_depend', 'buildtool_depend')}
    runtime = keys['depend'] | keys['exec_depend']
    return runtime, keys['test_depend'], keys['build_depend'] | keys['buildtool_depend'] | keys['depend']


def imported_keys(files) -> set[str]:
    """The dependency keys the given Python files import (the package's own modules left out)."""
    workspace = {p.name for p in PACKAGES}
    out = set()
    for path in files:
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module] if isinstance(node, ast.ImportFrom) and node.module and not node.level
                     else [])
            for name in names:
                top = name.split('.')[0]
                if top in PYTHON_KEYS:
                    out.add(PYTHON_KEYS[top])
                elif top in workspace | ROS_NAMES or top.endswith(('_msgs', '_srvs', '_interfaces')):
                    out.add(top)
    return out


def python_files(package: Path, tests: bool):
    for path in package.rglob('*.py'):
        if 'build' in path.parts or path.name == 'setup.py':
            continue
        if ('test' in path.relative_to(package).parts) == tests:
            yield path


@pytest.mark.parametrize('package', PACKAGES, ids=lambda p: p.name)
def test_every_import_is_declared(package):
    runtime, test_only, _ = manifest(package)
    used = imported_keys(python_files(package, tests=False)) - {package.name}
    assert used <= runtime, f'{package.name}/package.xml lacks exec_depend {sorted(used - runtime)}'
    used_in_tests = imported_keys(python_files(package, tests=True)) - {package.name}
    missing = used_in_tests - runtime - test_only
    assert not missing, f'{package.name}/package.xml lacks test_depend {sorted(missing)}'


@pytest.mark.parametrize('package', PACKAGES, ids=lambda p: p.name)
def test_every_python_key_is_one_rosdep_knows(package):
    # Python libraries only under the keys above (each looked up in rosdep/python.yaml); every
    # other key is a ROS package's own name (lower case and underscores).
    keys = set().union(*manifest(package))
    assert not keys & NOT_KEYS
    python = {k for k in keys if not re.fullmatch(r'[a-z][a-z0-9_]*', k)}
    assert python <= set(PYTHON_KEYS.values()), sorted(python - set(PYTHON_KEYS.values()))


def test_the_interfaces_declare_what_their_actions_need():
    runtime, _, build = manifest(SRC / 'peg_align_interfaces')
    assert {'action_msgs', 'builtin_interfaces', 'std_msgs', 'geometry_msgs'} <= runtime | build
    assert 'rosidl_default_generators' in build and 'rosidl_default_runtime' in runtime


if __name__ == '__main__':
    sys.exit(pytest.main([__file__, '-q']))
