"""What the controller reads from a driver's URDF (the robot_description string): the limits of
the final joint, which bound the sweeps. No ROS here."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET


def joint_limits(urdf: str, joint: str) -> tuple[float, float] | None:
    """(lower, upper) in rad of `joint`'s <limit> in the URDF, or None when the URDF sets none
    (a continuous joint, or a joint the URDF does not name). ValueError for a document that is
    not a URDF, or limits that are not numbers with lower < upper."""
    try:
        root = ET.fromstring(urdf)
    except ET.ParseError as err:
        raise ValueError(f'the robot description is not XML: {err}') from err
    if root.tag != 'robot':
        raise ValueError(f'the robot description is not a URDF (its root is <{root.tag}>, not <robot>)')
    element = next((j for j in root.iter('joint') if j.get('name') == joint), None)
    if element is None or element.get('type') == 'continuous':
        return None
    limit = element.find('limit')
    lower, upper = (None, None) if limit is None else (limit.get('lower'), limit.get('upper'))
    if lower is None or upper is None:
        return None
    try:
        low, high = float(lower), float(upper)
    except ValueError as err:
        raise ValueError(f'joint {joint!r}: its limits are not numbers ({err})') from err
    if not (math.isfinite(low) and math.isfinite(high) and low < high):
        raise ValueError(f'joint {joint!r}: limits [{low:g}, {high:g}] rad are not a range')
    return low, high
