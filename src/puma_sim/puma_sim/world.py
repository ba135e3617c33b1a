"""SimWorld: the simulated robot, camera and scene in one object, with no ROS.

    from puma_sim.params import SimParams
    from puma_sim.world import SimWorld
    world = SimWorld(SimParams(seed=3))
    world.set_joints(world.start_joints())
    image = world.render()            # uint8, H x W, mono
    for hole in world.hole_truth():   # HoleTruth(x, y, z, u, v, in_view)
        ...

Image positions in the truth go through the lens's distortion (`project`), as the rendered
frames do. Motion blur (exposure_s) needs the arm's motion: `set_joints(q, t_s)` with the
simulated time records it; `set_joints(q)` without a time is a jump (the next frame is sharp).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from puma_sim import camera, kinematics, lens, scene, sensor
from puma_sim.params import SimParams

if TYPE_CHECKING:
    from numpy.typing import ArrayLike


@dataclass(frozen=True)
class HoleTruth:
    x: float
    y: float
    z: float
    u: float        # px, tracker convention (camera.py)
    v: float
    in_view: bool


@dataclass(frozen=True)
class Truth:
    holes: list
    tip_pose: np.ndarray        # 4x4 base_link -> peg tip
    camera_mount: np.ndarray    # 4x4 flange -> optical frame
    focal_length_px: float
    insertion: scene.Insertion
    collided: bool              # the probe entered solid material since it last left the block


# The modelled probe ends this far in front of the camera plane (TinyRenderer does not clip).
PROBE_CLEARANCE_M = 2 * camera.NEAR_M


class SimWorld:
    def __init__(self, params: SimParams | None = None) -> None:
        import pybullet as pb

        self.params = params or SimParams()
        problems = self.params.problems()
        if problems:
            raise ValueError('; '.join(problems))
        p = self.params
        self._pb = pb
        self.client = pb.connect(pb.DIRECT)            # what the camera renders
        self.collision_client = pb.connect(pb.DIRECT)  # what contacts are computed on
        self.geometry = scene.SceneGeometry(
            holes_xy=p.holes(), hole_diameter_m=p.hole_diameter_m, hole_depth_m=p.hole_depth_m,
            table_height_m=p.table_height_m, block_height_m=p.block_height_m,
            block_center_xy=tuple(p.block_center_xy), block_size_xy=tuple(p.block_size_xy))
        self.probe = scene.ProbeGeometry(length_m=p.probe_length_m, tip_diameter_m=p.probe_tip_diameter_m,
                                         tip_length_m=p.probe_tip_length_m)
        if p.seed >= 0:
            self.mount = camera.random_mount(p.seed, p.camera_azimuth_rad, p.camera_drop_m)
        else:
            self.mount = camera.CameraMount(p.camera_offset_m, p.camera_tilt_rad, p.camera_roll_rad,
                                            p.camera_azimuth_rad, p.camera_drop_m)
        self.T_flange_cam = self._bumped_mount(p)
        self.probe_top_m = scene.probe_top_in_front_of(self.probe, self.T_flange_cam, PROBE_CLEARANCE_M)
        self.calibration_target: scene.CalibrationTarget | None = None  # built when first shown
        try:
            self.bodies = scene.build_scene(pb, self.client, self.collision_client, self.geometry, self.probe,
                                            self.probe_top_m, p.scene_style, self.T_flange_cam)
        except Exception:
            self.close()
            raise
        self.intrinsics = camera.Intrinsics.from_fov(p.image_width, p.image_height, p.camera_fov_rad)
        self.render_settings = camera.RenderSettings.from_params(p)
        self._place_calibration_target()
        self._rng = np.random.default_rng(None if p.seed < 0 else p.seed + 1)
        self._collided = False
        self._timed_joints = deque()  # (t_s, q) of the recent timed set_joints calls, oldest first
        self.q = np.zeros(6)
        self.set_joints(self.start_joints())

    def update(self, params: SimParams) -> None:
        """Take the runtime-settable parameters (image, camera bump, calibration target) from
        the next frame on; the read-only ones must be unchanged."""
        self.params = params
        self.render_settings = camera.RenderSettings.from_params(params)
        T = self._bumped_mount(params)
        if not np.array_equal(T, self.T_flange_cam):
            self.T_flange_cam = T
            top = scene.probe_top_in_front_of(self.probe, T, PROBE_CLEARANCE_M)
            if top != self.probe_top_m:  # the camera's plane now cuts the probe elsewhere
                self.probe_top_m = top
                scene.rebuild_probe(self._pb, self.bodies, self.probe, top)
            if self.bodies.look is not None:
                self.bodies.look.T_flange_cam = T  # the camera's shadow moves with it
            scene.place_probe(self._pb, self.bodies, self.tip_pose())
        self._place_calibration_target()

    def _bumped_mount(self, p: SimParams) -> np.ndarray:
        return self.mount.transform() @ camera.bump_transform(p.camera_bump_rpy_rad, p.camera_bump_xyz_m)

    def _place_calibration_target(self) -> None:
        p = self.params
        if not p.calibration_target:
            if self.calibration_target is not None:
                self.calibration_target.place(None)
            return
        if self.calibration_target is None:
            self.calibration_target = scene.CalibrationTarget(self._pb, self.client)
        pose = camera.pose_matrix(p.calibration_target_rpy_rad, p.calibration_target_xyz_m)
        self.calibration_target.place(pose)

    # --- robot ---
    def start_tip(self) -> tuple[float, float, float, float]:
        """Start peg-tip X, Y, Z (m) and theta6 (rad): target hole + start offset."""
        p = self.params
        hx, hy = p.holes()[p.target_hole]
        return (hx + p.start_offset_xy[0], hy + p.start_offset_xy[1],
                self.geometry.block_top_z + p.start_height_m, p.start_theta6)

    def start_joints(self) -> np.ndarray:
        return self.tool_down_joints(*self.start_tip())

    def tool_down_joints(self, x: float, y: float, z: float, theta6: float) -> np.ndarray:
        return kinematics.tool_down_joints(x, y, z, theta6, self.params.probe_length_m)

    def set_joints(self, q: ArrayLike, t_s: float | None = None) -> None:
        """Move the arm to q; t_s (simulated s) records the motion for the exposure's blur."""
        self.q = np.array(q, dtype=float).reshape(6)
        self._record_motion(t_s)
        T_tip = self.tip_pose()
        scene.place_probe(self._pb, self.bodies, T_tip)
        verdict = self._judge(T_tip, self.params.target_hole)
        if verdict.penetrating:
            self._collided = True
        elif T_tip[2, 3] > self.geometry.block_top_z:
            self._collided = False  # out of the block again: a fresh attempt

    def flange_pose(self) -> np.ndarray:
        return kinematics.forward(self.q)

    def tip_pose(self) -> np.ndarray:
        return kinematics.tip_pose(self.q, self.params.probe_length_m)

    def camera_pose(self, q: ArrayLike | None = None) -> np.ndarray:
        """4x4 base_link -> camera optical frame (at joints q, default the current ones)."""
        return kinematics.forward(self.q if q is None else q) @ self.T_flange_cam

    # --- camera ---
    def project(self, points: ArrayLike,
                q: ArrayLike | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Where base_link points (N x 3) appear in the frame: (u, v, in_front), through the lens,
        at joints q (default the current ones).

        The one projection for truth: the rendered frames show the points exactly there.
        """
        u, v, front = camera.project(self.camera_pose(q), self.intrinsics, points)
        u, v = lens.distort_pixels(self.intrinsics, self.render_settings.distortion, u, v)
        return u, v, front & np.isfinite(u)

    def hole_truth(self) -> list[HoleTruth]:
        centres = self.geometry.hole_centres()
        u, v, front = self.project(centres)
        inside = camera.in_image(u, v, self.intrinsics) & front
        return [HoleTruth(float(c[0]), float(c[1]), float(c[2]), float(ui), float(vi), bool(ok))
                for c, ui, vi, ok in zip(centres, u, v, inside)]

    def render(self) -> np.ndarray:
        """The wrist camera's mono8 frame (H x W) at the current joints."""
        T = self.camera_pose()
        # Windows around the holes whose image is in (or near) the frame, placed at their pinhole
        # positions: the supersampled windows are rendered before the lens bends them.
        centres = self.geometry.hole_centres()
        u, v, front = camera.project(T, self.intrinsics, centres)
        ud, vd, _ = self.project(centres)
        keep = front & camera.in_image(ud, vd, self.intrinsics, margin_px=-self.params.window_px / 2)
        return camera.render_frame(self._pb, self.client, T, self.intrinsics, self.render_settings,
                                   (u[keep], v[keep]), self._rng, self._exposure_motion(), self.bodies.look)

    def _record_motion(self, t_s: float | None) -> None:
        history = self._timed_joints
        if t_s is None or (history and t_s <= history[-1][0]):
            history.clear()  # a jump, or time restarted: no motion to blur
        if t_s is None:
            return
        history.append((float(t_s), self.q.copy()))
        horizon = t_s - 1.0 / self.params.camera_rate_hz  # exposure_s is at most the frame period
        while len(history) > 2 and history[1][0] <= horizon:
            history.popleft()

    def _exposure_motion(self) -> sensor.CameraMotion | None:
        """The camera's motion over the exposure ending now (None: no exposure, or no motion)."""
        exposure, history = self.render_settings.exposure_s, self._timed_joints
        if exposure <= 0 or len(history) < 2:
            return None
        times = np.array([t for t, _ in history])
        joints = np.array([q for _, q in history])
        t_end = times[-1]

        def joints_at(fraction: float) -> np.ndarray:
            t = t_end - (1.0 - fraction) * exposure  # held at the oldest record before it
            return np.array([np.interp(t, times, joints[:, j]) for j in range(6)])

        if np.array_equal(joints_at(0.0), joints[-1]):
            return None
        return sensor.CameraMotion(pose_at=lambda fraction: self.camera_pose(joints_at(fraction)),
                                   plane_z=self.geometry.block_top_z, rigid_body=self.bodies.probe_visual)

    # --- ground truth ---
    def _judge(self, T_tip, hole: int) -> scene.Insertion:
        axis_down = bool(T_tip[2, 2] < -math.cos(math.radians(0.5)))
        return scene.judge_insertion(T_tip[:3, 3], axis_down, self.geometry, self.probe, hole)

    def nearest_hole(self) -> int:
        tip = self.tip_pose()[:3, 3]
        d = np.hypot(*(self.geometry.hole_centres()[:, :2] - tip[:2]).T)
        return int(np.argmin(d))

    def truth(self, target_hole: int | None = None) -> Truth:
        """Snapshot; target_hole None = the parameter's, -1 = the nearest hole."""
        if target_hole is None:
            target_hole = self.params.target_hole
        if target_hole < 0:
            target_hole = self.nearest_hole()
        if target_hole >= len(self.geometry.holes_xy):
            raise ValueError(f'there are {len(self.geometry.holes_xy)} holes; no hole {target_hole}')
        T_tip = self.tip_pose()
        return Truth(self.hole_truth(), T_tip, self.T_flange_cam.copy(), self.intrinsics.focal_px,
                     self._judge(T_tip, target_hole), self._collided)

    def probe_touches_block(self) -> bool:
        return scene.probe_touches_block(self._pb, self.bodies)

    def close(self) -> None:
        for name in ('client', 'collision_client'):
            if getattr(self, name, None) is not None:
                self._pb.disconnect(physicsClientId=getattr(self, name))
                setattr(self, name, None)
