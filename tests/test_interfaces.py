"""peg_align_interfaces: every type imports, constructs, survives CDR, and is documented."""

import importlib
import math
import re
from pathlib import Path

import pytest
from ament_index_python.packages import get_package_share_directory, get_resource
from rclpy.serialization import deserialize_message, serialize_message

PACKAGE = 'peg_align_interfaces'
SOURCE_DIR = Path(__file__).resolve().parents[1] / 'src' / PACKAGE
EXPECTED = {
    'msg/FeaturePoint', 'msg/ImageEllipse', 'msg/PositionRecord', 'msg/HoleTruth', 'msg/AlignResult',
    'srv/SelectFeature', 'srv/DetectFeatures', 'srv/SweepControl', 'srv/GetSimTruth',
    'action/Align', 'action/MoveTo',
}


def interface_names():
    content, _ = get_resource('rosidl_interfaces', PACKAGE)
    names = {line.rsplit('.', 1)[0] for line in content.splitlines()
             if line.endswith(('.msg', '.srv', '.action'))}
    return sorted(names)


def message_classes(name):
    """The concrete message classes behind one interface (a srv or action has several)."""
    kind, type_name = name.split('/')
    cls = getattr(importlib.import_module(f'{PACKAGE}.{kind}'), type_name)
    if kind == 'msg':
        return [cls]
    if kind == 'srv':
        return [cls.Request, cls.Response]
    return [cls.Goal, cls.Result, cls.Feedback,
            cls.Impl.SendGoalService.Request, cls.Impl.FeedbackMessage]


def type_class(type_str):
    """'pkg/Name' or 'sequence<pkg/Name>' -> the message class."""
    package, name = re.sub(r'^sequence<(.*)>$', r'\1', type_str).split('/')
    if name.endswith(('_Goal', '_Result', '_Feedback')):  # the parts of an action
        action, part = name.rsplit('_', 1)
        return getattr(getattr(importlib.import_module(f'{package}.action'), action), part)
    return getattr(importlib.import_module(f'{package}.msg'), name)


def filled(cls, seed=0):
    """An instance with every field set away from its default (nested ones too), so a lossy
    round trip shows."""
    msg = cls()
    for i, (field, type_str) in enumerate(msg.get_fields_and_field_types().items(), start=seed):
        value = 0.25 + i
        if type_str in ('double', 'float'):
            setattr(msg, field, value)
        elif type_str in ('uint8', 'uint16', 'uint32', 'uint64', 'int8', 'int16', 'int32', 'int64'):
            setattr(msg, field, i + 1)
        elif type_str == 'boolean':
            setattr(msg, field, not getattr(msg, field))
        elif type_str == 'string':
            setattr(msg, field, f'text {i}')
        elif type_str.startswith('sequence<double'):
            setattr(msg, field, [value, -value])
        elif re.match(r'(double|uint8)\[\d+\]$', type_str):
            size = int(re.search(r'\[(\d+)\]', type_str).group(1))
            setattr(msg, field, [(i + k) % 200 for k in range(size)])
        elif type_str.startswith('sequence<') and '/' in type_str:
            setattr(msg, field, [filled(type_class(type_str), i), filled(type_class(type_str), i + 7)])
        elif '/' in type_str:
            setattr(msg, field, filled(type_class(type_str), i))
    return msg


def test_every_designed_interface_is_generated():
    assert set(interface_names()) == EXPECTED


@pytest.mark.parametrize('name', sorted(EXPECTED))
def test_constructs_and_survives_cdr_round_trip(name):
    for cls in message_classes(name):
        default = cls()
        assert deserialize_message(serialize_message(default), cls) == default
        msg = filled(cls)
        assert msg != default or not msg.get_fields_and_field_types()
        assert deserialize_message(serialize_message(msg), cls) == msg


def test_align_goal_defaults_are_the_papers_method():
    from peg_align_interfaces.action import Align

    goal = Align.Goal()
    assert goal.sweep_angle == pytest.approx(math.pi / 2)
    assert goal.size_tolerance_px2 == 1.0
    assert goal.probe_step > 0 and goal.insertion_depth > 0 and goal.max_positions >= 1
    outcomes = [v for k, v in vars(Align.Result).items() if k.startswith('OUTCOME_')]
    assert len(outcomes) == len(set(outcomes)) >= 9


@pytest.mark.parametrize('name', sorted(EXPECTED))
def test_every_field_is_commented(name):
    """Each field line in the installed .msg/.srv/.action carries a comment (unit, frame, meaning)."""
    kind, type_name = name.split('/')
    installed = Path(get_package_share_directory(PACKAGE)) / kind / f'{type_name}.{kind}'
    assert installed.read_text() == (SOURCE_DIR / kind / f'{type_name}.{kind}').read_text()
    undocumented = []
    lines = installed.read_text().splitlines()
    for number, line in enumerate(lines):
        code = line.split('#', 1)[0].strip()
        if not code or code == '---' or '=' in code:
            continue  # blank, separator or a constant
        documented_above = number > 0 and lines[number - 1].lstrip().startswith('#')
        if '#' not in line and not documented_above:
            undocumented.append(line)
    assert not undocumented, f'{installed.name}: fields without a comment: {undocumented}'
