"""Simulator presets: parameter overlays shipped in the package's config/ folder.

A preset (config/<name>.yaml, e.g. realistic.yaml) is a ROS 2 parameters file with a
puma_sim_node section holding only what it changes, so it is also a valid --params-file for
`ros2 run` / `ros2 launch` on a full ROS 2 install, applied after the defaults. config/puma_sim.yaml
(the full defaults, generated from params.py) is not a preset.

No ROS here beyond ament_index (where the installed package's share folder is).
"""

from __future__ import annotations

from pathlib import Path

import yaml

NODE_NAME = 'puma_sim_node'
DEFAULTS_NAME = 'puma_sim.yaml'


class PresetError(ValueError):
    pass


def config_folder() -> Path:
    from ament_index_python.packages import get_package_share_directory

    return Path(get_package_share_directory('puma_sim')) / 'config'


def preset_paths() -> dict[str, Path]:
    """Installed presets by name."""
    return {p.stem: p for p in sorted(config_folder().glob('*.yaml')) if p.name != DEFAULTS_NAME}


def preset_path(name: str) -> Path:
    known = preset_paths()
    if name not in known:
        raise PresetError(f"no simulator preset '{name}' (presets: {', '.join(known) or 'none'})")
    return known[name]


def read_parameters_file(path: Path) -> dict:
    """A ROS 2 parameters file as {node: {'ros__parameters': {...}}}; PresetError if it is not one."""
    try:
        content = yaml.safe_load(Path(path).read_text()) or {}
    except (OSError, yaml.YAMLError) as err:
        raise PresetError(f'cannot read parameters file {path}: {err}') from err
    if not isinstance(content, dict) or not all(
            isinstance(section, dict) and isinstance(section.get('ros__parameters', {}), dict)
            for section in content.values()):
        raise PresetError(f'{path} is not a ROS 2 parameters file (node: ros__parameters: ...)')
    return content


def preset_parameters(name: str) -> dict:
    """The simulator parameters a preset sets (name: value)."""
    content = read_parameters_file(preset_path(name))
    return dict(content.get(NODE_NAME, {}).get('ros__parameters', {}))
