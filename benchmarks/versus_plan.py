"""Where the engineer puts the board and the robot for the baselines (evaluation side, no ROS).

A person calibrating a camera watches its live image while placing the board and jogging the
robot, and keeps the views where the whole board is seen. These functions stand in for that
person with the simulator's ground truth (SimWorld): they choose board placements and tool
poses from which the whole board is in view and clear of the peg's image. The calibration
itself (calibrated_pipeline.py) sees only the images and the robot's reported poses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from bench_align import border_margin_px, probe_clearance_at

from puma_sim import camera, scene
from puma_sim.world import SimWorld

BOARD = scene.CHESSBOARD
VIEW_MARGIN_PX = 6.0     # every corner at least this far inside the image ...
PEG_MARGIN_PX = 4.0      # ... and outside the peg's image
INTRINSICS_TIP_Z = 0.20  # m, tool height while the board is held up to the camera
INTRINSICS_LIFT_M = 0.04  # ... and the board this far above the work surface (a tilted board clears it)
HAND_EYE_TIP_Z = (0.17, 0.20)
AIM_OFFSETS_M = (0.0, 0.025, 0.045)  # where beside the board's centre the optical axis may be aimed
# Board placements for the intrinsics: (roll, pitch) rad and a shift in the view (m).
# As OpenCV's tutorial asks: many views, the board well tilted in them (up to about 30 deg).
TILTS_RAD = (-0.5, -0.25, 0.0, 0.25, 0.5)
BOARD_TILTS = tuple((roll, pitch) for roll in TILTS_RAD for pitch in TILTS_RAD)
BOARD_SHIFTS = ((0.0, 0.0), (0.012, -0.01), (-0.012, 0.01))
HAND_EYE_TURNS = (-0.6, -0.3, 0.0, 0.3, 0.6)             # rad of joint 6 from the start's
HAND_EYE_SHIFTS = ((0.0, 0.0), (0.02, 0.0), (0.0, 0.02), (-0.02, 0.0), (0.0, -0.02))  # m, at the start's turn


@dataclass(frozen=True)
class ToolPose:
    x: float
    y: float
    z: float
    theta6: float


def _in_workspace(world: SimWorld, x, y, z) -> bool:
    lo, hi = world.params.workspace_min, world.params.workspace_max
    return all(a <= c <= b for a, c, b in zip(lo, (x, y, z), hi))


def aim(world: SimWorld, target, z: float, theta6: float) -> ToolPose | None:
    """The tool-down pose at height z and turn theta6 whose optical axis meets `target`."""
    x, y = float(target[0]), float(target[1])
    for _ in range(6):
        try:
            world.set_joints(world.tool_down_joints(x, y, z, theta6))
        except ValueError:
            return None
        T = world.camera_pose()
        eye, axis = T[:3, 3], T[:3, 2]
        if axis[2] > -0.2:
            return None
        hit = eye + axis * (target[2] - eye[2]) / axis[2]
        x, y = x + target[0] - hit[0], y + target[1] - hit[1]
    if not _in_workspace(world, x, y, z):
        return None
    return ToolPose(x, y, z, theta6)


def view_margin(world: SimWorld, pose: ToolPose, T_base_board: np.ndarray) -> float:
    """px by which the whole board is in view and clear of the peg from this tool pose (ground
    truth; negative: it is not)."""
    try:
        world.set_joints(world.tool_down_joints(pose.x, pose.y, pose.z, pose.theta6))
    except ValueError:
        return -math.inf
    corners = (T_base_board[:3, :3] @ BOARD.corner_points().T).T + T_base_board[:3, 3]
    # the outer squares' far corners too: findChessboardCorners needs the board's white border
    half = np.array([(BOARD.columns / 2 + BOARD.margin_squares * 0.5) * BOARD.square_m,
                     (BOARD.rows / 2 + BOARD.margin_squares * 0.5) * BOARD.square_m])
    outline = [(T_base_board[:3, :3] @ np.array([sx * half[0], sy * half[1], 0.0])) + T_base_board[:3, 3]
               for sx in (-1, 1) for sy in (-1, 1)]
    u, v, front = world.project(np.vstack([corners, outline]))
    if not front.all():
        return -math.inf
    border = min(border_margin_px(a, b, world.params) for a, b in zip(u, v)) - VIEW_MARGIN_PX
    return min(border, float(probe_clearance_at(world, u, v).min()) - PEG_MARGIN_PX)


def aim_clear(world: SimWorld, T_base_board: np.ndarray, z: float, theta6: float) -> ToolPose | None:
    """The pose at height z and turn theta6 that sees the whole board with the most room: the
    optical axis aimed at the board's centre or beside it (the peg is often in mid-image)."""
    best, best_margin = None, 0.0
    centre = T_base_board[:3, 3]
    for r in AIM_OFFSETS_M:
        for k in range(8 if r else 1):
            a = k * math.pi / 4
            pose = aim(world, centre + [r * math.cos(a), r * math.sin(a), 0.0], z, theta6)
            if pose is None:
                continue
            margin = view_margin(world, pose, T_base_board)
            if margin > best_margin:
                best, best_margin = pose, margin
    return best


def intrinsics_views(world: SimWorld, surface_z: float) -> tuple[ToolPose | None, list[tuple[list, list]]]:
    """A tool pose over the block and the board placements (xyz, rpy) held up to it."""
    cx, cy = world.params.block_center_xy
    centre = np.array([cx, cy, surface_z + INTRINSICS_LIFT_M])
    theta0 = world.params.start_theta6
    best: tuple[ToolPose | None, list] = (None, [])
    for turn in (0.0, 0.5, -0.5, 1.0, -1.0):
        pose = aim_clear(world, camera.pose_matrix([0.0, 0.0, 0.0], centre), INTRINSICS_TIP_Z, theta0 + turn)
        if pose is None:
            continue
        world.set_joints(world.tool_down_joints(pose.x, pose.y, pose.z, pose.theta6))
        # The board's shifts along the camera's image axes, as a person holds it.
        T = world.camera_pose()
        right, down = T[:3, 0], T[:3, 1]
        yaw = math.atan2(right[1], right[0])
        placements = []
        for (roll, pitch), (a, b) in zip(BOARD_TILTS, BOARD_SHIFTS * len(BOARD_TILTS)):
            xyz = centre + a * right + b * down
            xyz[2] = centre[2]
            if view_margin(world, pose, camera.pose_matrix([roll, pitch, yaw], xyz)) >= 0:
                placements.append((xyz.tolist(), [roll, pitch, yaw]))
        if len(placements) > len(best[1]):
            best = (pose, placements)
    return best


def hand_eye_poses(world: SimWorld, board_xyz) -> list[ToolPose]:
    """Tool-down poses that see the flat board: turns of joint 6, and translations at one turn."""
    T_board = camera.pose_matrix([0.0, 0.0, 0.0], board_xyz)
    theta0 = world.params.start_theta6
    poses = []
    for z in HAND_EYE_TIP_Z:
        for turn in HAND_EYE_TURNS:
            base = aim_clear(world, T_board, z, theta0 + turn)
            if base is None:
                continue
            shifts = HAND_EYE_SHIFTS if turn == 0.0 else HAND_EYE_SHIFTS[:1]
            for dx, dy in shifts:
                pose = ToolPose(base.x + dx, base.y + dy, z, base.theta6)
                if _in_workspace(world, pose.x, pose.y, z) and view_margin(world, pose, T_board) >= 0:
                    poses.append(pose)
    return poses


def teach_pose(world: SimWorld) -> ToolPose:
    """The peg straight over the target hole at the start's height and turn (as if jogged there)."""
    hx, hy = world.params.holes()[world.params.target_hole]
    _, _, z, theta6 = world.start_tip()
    return ToolPose(hx, hy, z, theta6)
