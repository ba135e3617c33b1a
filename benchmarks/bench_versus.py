"""The product against what users do instead, before and after the camera is knocked (not a test).

Three ways to put the peg in the hole, on the same random scenes (drawn as bench_align.py draws
them: camera mount, field of view, target hole, start 50-150 mm from it; only scenes a user
could not start from are drawn again):

    product     this product's defaults (align_client --sim-target --sim-truth): no calibration
    calibrated  baseline A (calibrated_pipeline.py): chessboard views for cv2.calibrateCamera
                and a hand-eye transform, then one image, the hole back-projected onto the
                work surface, one move and the insertion
    taught      baseline B (taught_servo.py): the hole's image position taught once with the
                peg over the hole, then two probes and a Broyden image servo back to it, and
                the insertion

A is calibrated and B taught once per scene, on the camera as mounted. Then all three run
from the scene's start on that camera and after each knock of a ladder (simulator parameters
camera_bump_rpy_rad and camera_bump_xyz_m: a turn about a random axis combined with a shift
along a random direction). Every move goes through /puma/move_to and every image comes from
the camera topic; the simulator's ground truth chooses only where the engineer puts the board
and the robot for A's calibration, where the peg is held for B's teaching, the pixel the
operator clicks (for all three), and judges the result.

    python benchmarks/bench_versus.py [--scenes 20] [--seed 1] [--presets plain,realistic]
                                      [--rotations-deg 0.5,1,2,5] [--shifts-mm 1,3] [--rtf 2]

Rows are appended to out/bench_versus/rows.jsonl as they are measured; a run with --resume
skips the (preset, scene, method) triples already there, so a long run can be taken up again.
--methods runs only some of the three (A is calibrated only when it runs, B taught only when it
runs); --remeasure with --resume measures again the chosen methods' rows that were measured on
another commit (after a change to the product, its rows again, the baselines' kept).
--scene-indices runs only some scenes, so two processes can share one preset's scenes. The
table and the figure are made from that file (--report-only makes them without running anything).
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import subprocess
import sys
import time
from dataclasses import asdict
from pathlib import Path

import calibrated_pipeline as cal
import numpy as np
import taught_servo
import versus_plan as plan
from bench_align import CLIENT_TIMEOUT_S, VERSUS_DRAWS, describe, machine, redrawn_summary, user_scene
from bench_domain import use_own_domain

from peg_align_bringup import launcher
from puma_sim import presets
from puma_sim.params import SimParams
from puma_sim.world import SimWorld

ROOT = Path(__file__).resolve().parents[1]
METHODS = ('product', 'calibrated', 'taught')
SPEED_M_S = 0.02        # A's and B's moves, as the product's probe, step and insertion moves
INSERTION_DEPTH_M = 0.006  # as the product's goal default
CLICK_RADIUS_PX = 10.0  # the operator's click takes the nearest detected hole this close
FOLLOW_RADIUS_PX = 12.0  # B: the hole after a move, this close to where J put it
RETURN_SPEED = (0.15, 2.0)  # m/s, rad/s: back to the start between goals (not part of any goal)
SETTLE_S = 0.05         # an image at least this long after a move ended shows the arm at rest
NOT_DETECTED = f'no hole detected within {CLICK_RADIUS_PX:g} px of the click'


# --- the benchmark's own ROS client of the running graph ------------------------------------------

class Cell:
    """Camera frames, tool poses, moves, simulator parameters and truth, over DDS."""

    def __init__(self):
        import rclpy
        from geometry_msgs.msg import PoseStamped
        from rcl_interfaces.srv import SetParametersAtomically
        from rclpy.action import ActionClient
        from rclpy.parameter import Parameter
        from rclpy.qos import qos_profile_sensor_data
        from rclpy.signals import SignalHandlerOptions
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import Image, JointState

        from peg_align_common import contract
        from peg_align_interfaces.action import MoveTo
        from peg_align_interfaces.srv import GetSimTruth

        self._rclpy, self._Parameter, self._MoveTo, self._GetSimTruth = rclpy, Parameter, MoveTo, GetSimTruth
        self._SetParameters = SetParametersAtomically
        # No rclpy signal handlers: Ctrl-C is launcher.interrupt_on_signals' KeyboardInterrupt, which
        # stops the graph and this node in order (rclpy's own would shut the context down first).
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node('bench_versus', parameter_overrides=[
            Parameter('use_sim_time', Parameter.Type.BOOL, True)])
        self.image = None  # (stamp s, grey frame)
        self.pose = None   # (stamp s, 4x4 base -> tool)
        self.clock_s = 0.0
        self.theta6 = math.nan
        self._theta_joint = contract.THETA_JOINT
        self.node.create_subscription(JointState, contract.JOINT_STATES_TOPIC, self._on_joints, 10)
        self.node.create_subscription(Image, contract.IMAGE_TOPIC, self._on_image, qos_profile_sensor_data)
        self.node.create_subscription(PoseStamped, contract.TOOL_POSE_TOPIC, self._on_pose, 10)
        self.node.create_subscription(Clock, contract.CLOCK_TOPIC, self._on_clock, 10)
        self.move_client = ActionClient(self.node, MoveTo, contract.MOVE_TO_ACTION)
        self.truth_client = self.node.create_client(GetSimTruth, contract.SIM_TRUTH_SERVICE)
        self.param_client = self.node.create_client(SetParametersAtomically,
                                                    '/puma_sim_node/set_parameters_atomically')

    def close(self):
        self.node.destroy_node()
        self._rclpy.try_shutdown()

    def _on_image(self, msg):
        from peg_align_common.grey_image import from_message

        self.image = (_seconds(msg.header.stamp), from_message(msg).copy())

    def _on_pose(self, msg):
        from scipy.spatial.transform import Rotation

        p, q = msg.pose.position, msg.pose.orientation
        T = np.eye(4)
        T[:3, :3] = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
        T[:3, 3] = (p.x, p.y, p.z)
        self.pose = (_seconds(msg.header.stamp), T)

    def _on_joints(self, msg):
        if self._theta_joint in msg.name:
            self.theta6 = msg.position[list(msg.name).index(self._theta_joint)]

    def _on_clock(self, msg):
        self.clock_s = _seconds(msg.clock)

    def spin_until(self, predicate, timeout_s: float, what: str):
        deadline = time.monotonic() + timeout_s
        while not predicate():
            if time.monotonic() > deadline:
                raise TimeoutError(f'{what}: nothing within {timeout_s:g} s')
            self._rclpy.spin_once(self.node, timeout_sec=0.05)

    def wait_ready(self, timeout_s: float = 60.0):
        self.spin_until(lambda: None not in (self.image, self.pose) and math.isfinite(self.theta6),
                        timeout_s, 'camera, tool pose and joint states')
        if not self.move_client.wait_for_server(timeout_sec=timeout_s):
            raise TimeoutError('/puma/move_to is not available')
        for client in (self.truth_client, self.param_client):
            if not client.wait_for_service(timeout_sec=timeout_s):
                raise TimeoutError(f'{client.srv_name} is not available')

    def _call(self, client, request, timeout_s: float = 20.0):
        future = client.call_async(request)
        self.spin_until(future.done, timeout_s, client.srv_name)
        return future.result()

    def truth(self, hole: int = -1):
        return self._call(self.truth_client, self._GetSimTruth.Request(target_hole=hole))

    def set_params(self, **values) -> None:
        """Set simulator parameters, all or none (the simulator has applied them on return)."""
        params = [self._Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
        result = self._call(self.param_client, self._SetParameters.Request(parameters=params)).result
        if not result.successful:
            raise RuntimeError(f'simulator refused {sorted(values)}: {result.reason}')

    def move(self, x, y, z, theta6, speed: float = 0.0, turn_rate: float = 0.0):
        """Move there and wait for the result (the simulator counts the moves: truth.moves)."""
        goal = self._MoveTo.Goal(x=float(x), y=float(y), z=float(z), theta6=float(theta6),
                                 max_linear_speed=float(speed), max_turn_rate=float(turn_rate))
        sent = self.move_client.send_goal_async(goal)
        self.spin_until(sent.done, 20.0, 'move_to goal')
        result_future = sent.result().get_result_async()
        self.spin_until(result_future.done, 120.0, 'move_to result')
        result = result_future.result().result
        if not result.success:
            raise RuntimeError(f'move_to ({x:.4f}, {y:.4f}, {z:.4f}, {theta6:.3f}) refused: {result.message}')
        return result

    def still_frame(self):
        """(frame, 4x4 tool pose) from the first frame at least SETTLE_S after the simulator's now
        (its truth's stamp: this node's /clock may lag behind it)."""
        after = _seconds(self.truth().stamp) + SETTLE_S
        def fresh(name):
            return lambda: getattr(self, name) is not None and getattr(self, name)[0] >= after

        self.spin_until(fresh('image'), 10.0, 'a frame at rest')
        self.spin_until(fresh('pose'), 10.0, 'the tool pose at rest')
        return self.image[1], self.pose[1]


def _seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


# --- baselines against the running graph ---------------------------------------------------------

def nearest_hole(frame, u, v, radius_px):
    """The product's detector's candidate nearest (u, v), or None beyond radius_px."""
    from peg_align_vision.tracker import detect, nearest

    found, distance = nearest(detect(frame), u, v)
    return (found.u, found.v) if found is not None and distance <= radius_px else None


def calibrate_a(cell: Cell, world: SimWorld, surface_z: float) -> dict:
    """Baseline A's calibration: board views, intrinsics, hand-eye. The calibration's figures."""
    pattern = plan.BOARD.inner_corners
    objp = cal.board_points(pattern, plan.BOARD.square_m)
    before = cell.truth()
    size = (world.params.image_width, world.params.image_height)
    intr_pose, placements = plan.intrinsics_views(world, surface_z)
    if intr_pose is None:
        raise RuntimeError('no tool pose sees the board held up over the block')
    cell.move(intr_pose.x, intr_pose.y, intr_pose.z, intr_pose.theta6)
    views, seen = [], 0
    for xyz, rpy in placements:
        cell.set_params(calibration_target=True, calibration_target_xyz_m=xyz, calibration_target_rpy_rad=rpy)
        frame, _ = cell.still_frame()
        corners = cal.detect_board(frame, pattern)
        if corners is not None:
            views.append(corners)
    board_xyz = [*world.params.block_center_xy, surface_z + plan.BOARD.thickness_m]
    cell.set_params(calibration_target_xyz_m=board_xyz, calibration_target_rpy_rad=[0.0, 0.0, 0.0])
    world.update(world.params.with_updates(calibration_target=True, calibration_target_xyz_m=board_xyz))
    tool_poses, he_views = [], []
    for pose in plan.hand_eye_poses(world, board_xyz):
        cell.move(pose.x, pose.y, pose.z, pose.theta6)
        frame, T_tool = cell.still_frame()
        corners = cal.detect_board(frame, pattern)
        seen += 1
        if corners is not None:
            he_views.append(corners)
            tool_poses.append(T_tool)
    cell.set_params(calibration_target=False)
    intr = cal.calibrate_intrinsics(views + he_views, objp, size)
    boards = [cal.board_pose(c, objp, intr) for c in he_views]
    candidates = cal.calibrate_hand_eye(tool_poses, boards, he_views, objp, intr, board_xyz[2])
    chosen = cal.choose_hand_eye(candidates)
    methods = [dict(method=c.method, spread_mm=c.spread_mm, spread_deg=c.spread_deg,
                    reprojection_px=c.reprojection_px, note=c.note) for c in candidates]
    out = dict(intrinsics=intr, hand_eye=chosen, K=intr.K.tolist(), dist=intr.dist.tolist(),
               reprojection_px=intr.rms_px, views=len(views), held=len(placements),
               hand_eye_views=len(he_views), hand_eye_poses=seen, methods=methods, chosen=chosen.method)
    after = cell.truth()
    out.update(moves=after.moves - before.moves, sim_s=_seconds(after.stamp) - _seconds(before.stamp))
    return out


def run_calibrated(cell: Cell, calib: dict, click, surface_z: float, theta6: float) -> dict:
    """Baseline A's goal, from where the arm is: one image, one move, the insertion."""
    frame, T_tool = cell.still_frame()
    hole = nearest_hole(frame, *click, CLICK_RADIUS_PX)
    if hole is None:
        return dict(outcome='NOT_DETECTED', message=NOT_DETECTED)
    T_cam = T_tool @ calib['hand_eye'].T_tool_cam
    try:
        x, y = cal.back_project(*hole, calib['intrinsics'], T_cam, surface_z)
    except ValueError as err:
        return dict(outcome='NO_TARGET', message=str(err))
    cell.move(x, y, T_tool[2, 3], theta6, SPEED_M_S)
    return insert(cell, x, y, surface_z, theta6)


def teach_b(cell: Cell, world: SimWorld, target_hole: int, start) -> dict:
    """Baseline B's teaching: the peg held over the hole (truth: a person jogging the robot
    there), the hole's image position recorded, and back to the start."""
    before = cell.truth(target_hole)
    pose = plan.teach_pose(world)
    cell.move(pose.x, pose.y, pose.z, pose.theta6)
    frame, _ = cell.still_frame()
    hole = cell.truth(target_hole).holes[target_hole]
    taught = nearest_hole(frame, hole.u, hole.v, CLICK_RADIUS_PX) if hole.in_view else None
    go_to_start(cell, start)
    after = cell.truth(target_hole)
    return dict(taught_px=taught, moves=after.moves - before.moves,
                sim_s=_seconds(after.stamp) - _seconds(before.stamp))


def run_taught(cell: Cell, taught_px, click, surface_z: float, theta6: float, workspace) -> dict:
    """Baseline B's goal, from where the arm is: probes (the other way where one would leave the
    robot's workspace, as the product's do), Broyden servo, the insertion."""
    if taught_px is None:
        return dict(outcome='NOT_TAUGHT',
                    message='the hole was not seen with the peg over it: nothing to servo to')
    servo = taught_servo.BroydenServo(taught_px)
    frame, T_tool = cell.still_frame()
    now = nearest_hole(frame, *click, CLICK_RADIUS_PX)
    if now is None:
        return dict(outcome='NOT_DETECTED', message=NOT_DETECTED)
    x, y, z = T_tool[:3, 3]
    h = servo.settings.probe_step_m
    (x_lo, y_lo, _), (x_hi, y_hi, _) = workspace
    hx = h if x + h <= x_hi else -h
    hy = h if y + h <= y_hi else -h
    seen = []
    for dx, dy in ((hx, 0.0), (0.0, hy)):
        cell.move(x + dx, y + dy, z, theta6, SPEED_M_S)
        frame, _ = cell.still_frame()
        # where the hole went: nearest to the click, the probe is short
        seen.append(nearest_hole(frame, *now, FOLLOW_RADIUS_PX))
        if seen[-1] is None:
            return dict(outcome='FEATURE_LOST', message='the hole was not found after a probe move')
        cell.move(x, y, z, theta6, SPEED_M_S)
    servo.probe_jacobian(now, *seen, steps_m=(hx, hy))
    steps = 0
    while True:
        try:
            step = servo.step(now)
        except np.linalg.LinAlgError as err:
            return dict(outcome='JACOBIAN_SINGULAR', message=str(err))
        if step is None:
            break
        if steps == servo.settings.max_steps:
            return dict(outcome='NOT_CONVERGED',
                        message=f'{steps} steps, still {servo.error_px(now):.2f} px off')
        predicted = np.asarray(now) + servo.J @ step
        cell.move(x + step[0], y + step[1], z, theta6, SPEED_M_S)
        frame, T_tool = cell.still_frame()
        found = nearest_hole(frame, *predicted, FOLLOW_RADIUS_PX)
        if found is None:
            return dict(outcome='FEATURE_LOST', message=f'the hole was not found after step {steps + 1}')
        moved = T_tool[:2, 3] - (x, y)
        servo.broyden_update(moved, np.asarray(found) - now)
        x, y = T_tool[:2, 3]
        now = found
        steps += 1
    out = insert(cell, x, y, surface_z, theta6)
    out['steps'] = steps
    return out


def insert(cell: Cell, x, y, surface_z, theta6) -> dict:
    cell.move(x, y, surface_z - INSERTION_DEPTH_M, theta6, SPEED_M_S)
    return dict(outcome='DONE', message='moved over the hole and down')


# --- one scene ------------------------------------------------------------------------------------
def ladder(rotations_deg, shifts_mm) -> list[tuple[float, float]]:
    """(deg, mm): the camera as mounted, then every turn with every shift."""
    return [(0.0, 0.0)] + [(r, s) for r in rotations_deg for s in shifts_mm]


def draw_bump(rng, deg: float, mm: float) -> tuple[list, list]:
    """A turn of `deg` about a random axis and a shift of `mm` along a random direction, as
    camera_bump_rpy_rad and camera_bump_xyz_m."""
    from scipy.spatial.transform import Rotation

    axis, direction = rng.normal(size=3), rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    direction /= np.linalg.norm(direction)
    rpy = Rotation.from_rotvec(axis * math.radians(deg)).as_euler('xyz')  # R = Rz Ry Rx: camera.rpy_matrix
    return [float(a) for a in rpy], [float(d) for d in direction * mm * 1e-3]


def go_to_start(cell: Cell, start) -> None:
    """Back to the scene's start: straight up out of the hole first."""
    x, y, z, theta6 = start
    here = cell.pose[1][:3, 3]
    if here[2] < z - 1e-4:
        cell.move(here[0], here[1], z, cell.theta6, *RETURN_SPEED)
    cell.move(x, y, z, theta6, *RETURN_SPEED)


def run_product(out: Path) -> dict:
    client = launcher.executable_path('peg_align_control', 'align_client')
    out.mkdir(parents=True, exist_ok=True)  # a client refused before it made its figures made no folder
    result_file = out / 'result.json'
    result_file.unlink(missing_ok=True)
    command = [str(client), '--sim-target', '--sim-truth', '--figures', str(out / 'figures'),
               '--json', str(result_file)]
    try:
        proc = subprocess.run(command, capture_output=True, text=True, timeout=CLIENT_TIMEOUT_S)
        (out / 'client.log').write_text(proc.stdout + proc.stderr)
        why = proc.stderr.strip()[-300:] or f'exit code {proc.returncode}'
    except subprocess.TimeoutExpired:
        why = f'no result in {CLIENT_TIMEOUT_S} s'
    try:
        r = json.loads(result_file.read_text())
    except (OSError, ValueError):
        return dict(outcome='CLIENT_FAILED', message=f'align_client: {why}', finished=False)
    # The goal's own simulated time (accepted to result), not the client's start-up around it.
    return dict(outcome=r['outcome'], message=r['message'], finished=bool(r['success']),
                positions=r['positions'], probe_moves=r['probe_moves'], goal_sim_s=r['sim_s'])


def run_scene(index: int, scene: dict, preset: str, methods, args, rng, emit) -> None:
    """Calibrate A, teach B (if they run), then each of methods at every rung; each row to emit()."""
    preset_params = _preset_parameters(preset)
    sim = {**scene, 'real_time_factor': args.rtf}
    overrides = [f'puma_sim_node.{k}={json.dumps(v)}' for k, v in sim.items()]
    config = launcher.load_config(launcher.default_config(), overrides, [preset] if preset != 'plain' else [])
    surface_z = float(config['align_server']['ros__parameters']['hole_top_z_m'])  # what the product knows
    out = args.out / preset / f'scene{index}'
    out.mkdir(parents=True, exist_ok=True)
    world = SimWorld(SimParams(**{**preset_params, **scene}))  # the engineer's eyes: ground truth
    try:
        _run_scene(world, config, out, dict(preset=preset, scene_index=index, scene=scene), surface_z,
                   methods, args, rng, emit)
    finally:
        world.close()


def _run_scene(world, config, out, base, surface_z, methods, args, rng, emit) -> None:
    workspace = (world.params.workspace_min, world.params.workspace_max)  # the driver's box, a cell fact
    target = world.params.target_hole
    start = world.start_tip()
    with launcher.Graph(config, out / 'logs', quiet=True) as graph:
        graph.start()
        cell = Cell()
        try:
            cell.wait_ready()
            calib = teach = None
            if 'calibrated' in methods:
                wall = time.monotonic()
                try:
                    calib = calibrate_a(cell, world, surface_z)
                    emit({**base, 'kind': 'calibration', 'wall_s': time.monotonic() - wall,
                          **{k: v for k, v in calib.items() if k not in ('intrinsics', 'hand_eye')}})
                except (RuntimeError, ValueError) as err:
                    emit({**base, 'kind': 'calibration', 'failed': str(err)})
            if 'taught' in methods:
                go_to_start(cell, start)
                wall = time.monotonic()
                teach = teach_b(cell, world, target, start)
                emit({**base, 'kind': 'teaching', 'wall_s': time.monotonic() - wall, **teach})
            for deg, mm in ladder(args.rotations_deg, args.shifts_mm):
                rpy, xyz = draw_bump(rng, deg, mm)  # every rung draws: its bump is the same whatever runs
                cell.set_params(camera_bump_rpy_rad=rpy, camera_bump_xyz_m=xyz)
                for method in methods:
                    rung = {'method': method, 'bump_deg': deg, 'bump_mm': mm, 'bump_rpy_rad': rpy,
                            'bump_xyz_m': xyz}
                    try:
                        go_to_start(cell, start)
                    except (RuntimeError, TimeoutError) as err:
                        emit({**base, 'kind': 'goal', **rung, 'outcome': 'NOT_STARTED', 'finished': False,
                              'success': False, 'inserted': False, 'lateral_error_m': math.nan,
                              'message': f'the benchmark could not return the arm to the start: {err}',
                              'verdict': '', 'sim_s': math.nan, 'moves': 0, 'wall_s': 0.0})
                        continue
                    before = cell.truth(target)
                    click = (before.holes[target].u, before.holes[target].v)
                    wall = time.monotonic()
                    try:
                        if method == 'product':
                            r = run_product(out / f'bump{deg:g}-{mm:g}')
                        elif calib is None and method == 'calibrated':
                            r = dict(outcome='NOT_CALIBRATED', message='the calibration failed',
                                     finished=False)
                        elif method == 'calibrated':
                            r = run_calibrated(cell, calib, click, surface_z, start[3])
                        else:
                            r = run_taught(cell, teach['taught_px'], click, surface_z, start[3], workspace)
                    except RuntimeError as err:  # a move refused (outside the workspace, unreachable)
                        r = dict(outcome='ROBOT_REFUSED', message=str(err), finished=False)
                    except TimeoutError as err:
                        r = dict(outcome='TIMEOUT', message=str(err), finished=False)
                    after = cell.truth(target)
                    r.setdefault('finished', r['outcome'] == 'DONE')
                    sim_s = r.pop('goal_sim_s', _seconds(after.stamp) - _seconds(before.stamp))
                    emit({**base, 'kind': 'goal', **rung, **r,
                          'success': bool(r['finished'] and after.inserted), 'inserted': bool(after.inserted),
                          'lateral_error_m': after.lateral_error, 'verdict': after.verdict, 'sim_s': sim_s,
                          'moves': after.moves - before.moves, 'wall_s': time.monotonic() - wall})
            cell.set_params(camera_bump_rpy_rad=[0.0] * 3, camera_bump_xyz_m=[0.0] * 3)
            emit({**base, 'kind': 'scene_done', 'methods': list(methods)})
        finally:
            cell.close()


# --- resuming a long run ---------------------------------------------------------------------------

KIND_METHOD = {'calibration': 'calibrated', 'teaching': 'taught'}  # the method a scene's other rows belong to


def resume(rows: list[dict], remeasure: set, commit: str) -> tuple[list[dict], dict]:
    """The rows a resumed run keeps, and {(preset, scene): methods done} over them.

    A method is done in a scene when a scene_done row names it (rows from before --methods name
    none: all three ran) and, for the methods in remeasure, when its goals were measured at
    commit. Every row of a (scene, method) not done is dropped, to be measured again; each scene
    keeps one scene_done row naming what it has; error rows go (their scene is run again)."""
    done, marks = {}, {}
    for r in rows:
        if r['kind'] == 'scene_done':
            done.setdefault((r['preset'], r['scene_index']), set()).update(r.get('methods', METHODS))
            marks.setdefault((r['preset'], r['scene_index']), r)
    for r in rows:
        if r['kind'] == 'goal' and r['method'] in remeasure and r.get('commit') != commit:
            done.get((r['preset'], r['scene_index']), set()).discard(r['method'])
    kept = []
    for r in rows:
        key = (r['preset'], r['scene_index'])
        method = r['method'] if r['kind'] == 'goal' else KIND_METHOD.get(r['kind'])
        if r['kind'] in ('scene_done', 'error') or not done.get(key) or (method and method not in done[key]):
            continue
        kept.append(r)
    for key, methods in done.items():
        if methods:
            kept.append({**marks[key], 'methods': [m for m in METHODS if m in methods]})
    return kept, {key: methods for key, methods in done.items() if methods}


# --- report ---------------------------------------------------------------------------------------

def _median_max(values, scale=1.0, fmt='{:.3f}') -> str:
    values = [v * scale for v in values if v is not None and math.isfinite(v)]
    if not values:
        return '-'
    return f'{fmt.format(np.median(values))} / {fmt.format(max(values))}'


def _rung_label(deg: float, mm: float) -> str:
    return 'none' if deg == 0 and mm == 0 else f'{deg:g} deg {mm:g} mm'


def table(rows: list[dict]) -> list[str]:
    """The one table: per preset, bump and method."""
    goals = [r for r in rows if r['kind'] == 'goal']
    lines = [f'{"preset":<10} {"bump":>11} {"method":<11} {"success":>8} {"error mm med / max":>20} '
             f'{"(over)":>6} {"sim s med / max":>16} {"moves med / max":>16}']
    for preset in dict.fromkeys(r['preset'] for r in goals):
        mine = [r for r in goals if r['preset'] == preset]
        for deg, mm in dict.fromkeys((r['bump_deg'], r['bump_mm']) for r in mine):
            for method in METHODS:
                cell = [r for r in mine
                        if r['method'] == method and (r['bump_deg'], r['bump_mm']) == (deg, mm)]
                if not cell:
                    continue
                ok = sum(r['success'] for r in cell)
                ended = [r for r in cell if r['finished']]  # a final position to judge (inserted or not)
                lines.append(f'{preset:<10} {_rung_label(deg, mm):>11} {method:<11} {ok:>3}/{len(cell):<4} '
                             f'{_median_max([r["lateral_error_m"] for r in ended], 1e3):>20} {len(ended):>6} '
                             f'{_median_max([r["sim_s"] for r in cell], 1, "{:.1f}"):>16} '
                             f'{_median_max([r["moves"] for r in cell], 1, "{:.0f}"):>16}')
    return lines


def _median_error(rows, preset, method, deg, mm) -> float:
    errs = [r['lateral_error_m'] for r in rows if r['kind'] == 'goal' and r['preset'] == preset
            and r['method'] == method and r['finished'] and (r['bump_deg'], r['bump_mm']) == (deg, mm)]
    return float(np.median(errs)) if errs else math.nan


def targets(rows: list[dict]) -> list[str]:
    """The comparison's targets, measured (not tuned to): at 2 deg + 1 mm, each baseline's median
    error at least 10 times the product's; unbumped, the product at least as accurate as A."""
    lines = []

    def success(preset, method, deg, mm):
        cell = [r for r in rows if r['kind'] == 'goal' and r['preset'] == preset and r['method'] == method
                and (r['bump_deg'], r['bump_mm']) == (deg, mm)]
        return f'{sum(r["success"] for r in cell)}/{len(cell)}'

    for preset in dict.fromkeys(r['preset'] for r in rows if r['kind'] == 'goal'):
        err = {(m, b): _median_error(rows, preset, m, *b) for m in METHODS for b in ((0, 0), (2, 1))}
        if any(not math.isfinite(e) for e in err.values()):
            lines.append(f'{preset}: the targets need the unbumped and the 2 deg + 1 mm rungs: not measured')
            continue
        ratios = [(m, err[m, (2, 1)] / max(err['product', (2, 1)], 1e-9)) for m in ('calibrated', 'taught')]
        lines.append(f'{preset}, 2 deg + 1 mm: median error product {err["product", (2, 1)] * 1e3:.3f} mm ('
                     f'{success(preset, "product", 2, 1)} inserted), '
                     + ', '.join(f'{m} {err[m, (2, 1)] * 1e3:.3f} mm ({success(preset, m, 2, 1)} inserted, '
                                 f'{ratio:.0f} x the product\'s)' for m, ratio in ratios)
                     + f': target >= 10 x {"met" if all(r >= 10 for _, r in ratios) else "NOT met"}')
        product, calibrated = err['product', (0, 0)], err['calibrated', (0, 0)]
        lines.append(f'{preset}, unbumped: median error product {product * 1e3:.3f} mm ('
                     f'{success(preset, "product", 0, 0)} inserted), calibrated {calibrated * 1e3:.3f} mm ('
                     f'{success(preset, "calibrated", 0, 0)} inserted): target product at least as accurate '
                     f'{"met" if product <= calibrated else "NOT met"}')
    return lines


def _preset_parameters(preset: str) -> dict:
    """The simulator parameters a preset sets over a scene's draws ('plain' sets none)."""
    return presets.preset_parameters(preset) if preset != 'plain' else {}


@functools.cache
def drawn_scenes(preset: str, count: int, seed: int) -> tuple[tuple[dict, ...], dict]:
    """The first count scenes bench_align draws for preset, each one a user would start from, and
    the draws left out because a user could not start there (redrawn, by reason)."""
    rng, redrawn = np.random.default_rng(seed), {}
    preset_values = _preset_parameters(preset)
    scenes = tuple(user_scene(rng, preset_values, redrawn, VERSUS_DRAWS)[0] for _ in range(count))
    return scenes, redrawn


def draws(rows: list[dict], seed: int) -> list[str]:
    """Per preset, the draws left out of the rows' scenes and why: drawn again as the run drew them."""
    lines = ['']
    for preset in dict.fromkeys(r['preset'] for r in rows):
        seeds = {r['scene_index']: r['scene']['seed'] for r in rows if r['preset'] == preset and 'scene' in r}
        if not seeds:
            continue
        scenes, redrawn = drawn_scenes(preset, max(seeds) + 1, seed)
        lines.append(f'{preset}: {redrawn_summary(len(scenes), redrawn)}')
        if any(scenes[i]['seed'] != mount for i, mount in seeds.items()):
            lines.append(f'  (the rows\' scenes are not the ones rng seed {seed} draws: run with its --seed)')
    return lines


def details(rows: list[dict]) -> list[str]:
    """A's calibrations, B's teachings, and every goal that did not align and insert."""
    lines = []
    for preset in dict.fromkeys(r['preset'] for r in rows):
        mine = [r for r in rows if r['kind'] == 'goal' and r['preset'] == preset]
        calibs = [r for r in rows if r['kind'] == 'calibration' and r['preset'] == preset]
        done = [r for r in calibs if 'failed' not in r]
        lines.append(f'\n{preset}: calibration A ({len(done)} of {len(calibs)} scenes calibrated; '
                     'median / max): '
                     'calibrateCamera reprojection '
                     f'{_median_max([r["reprojection_px"] for r in done])} px over '
                     f'{_median_max([r["views"] + r["hand_eye_views"] for r in done], 1, "{:.0f}")} views; '
                     f'{_median_max([r["moves"] for r in done], 1, "{:.0f}")} robot moves, '
                     f'{_median_max([r["sim_s"] for r in done], 1, "{:.1f}")} s simulated; besides, '
                     f'{_median_max([r["held"] for r in done], 1, "{:.0f}")} board placements held up to the '
                     'camera for the intrinsics, each instant here (a person takes some seconds a placement)')
        for r in calibs:
            if 'failed' in r:
                lines.append(f'  scene {r["scene_index"]}: calibration failed: {r["failed"]}')
        chosen = {}
        for r in done:
            chosen[r['chosen']] = chosen.get(r['chosen'], 0) + 1
        lines.append('  hand-eye, chosen by the least reprojection error with the board at its mean pose: '
                     + ', '.join(f'{m} {n}x' for m, n in chosen.items()))
        for name in dict.fromkeys(m['method'] for r in done for m in r['methods']):
            per = [m for r in done for m in r['methods'] if m['method'] == name]
            failed = sum(not math.isfinite(m['spread_mm']) for m in per)
            lines.append(f'  {name:<46} board spread {_median_max([m["spread_mm"] for m in per])} mm, '
                         f'{_median_max([m["spread_deg"] for m in per])} deg; reprojection '
                         f'{_median_max([m["reprojection_px"] for m in per])} px'
                         + (f' ({failed} failed)' if failed else ''))
        teach = [r for r in rows if r['kind'] == 'teaching' and r['preset'] == preset]
        taught = sum(r['taught_px'] is not None for r in teach)
        lines.append(f'{preset}: teaching B: {taught} of {len(teach)} scenes taught; '
                     f'{_median_max([r["sim_s"] for r in teach], 1, "{:.1f}")} s simulated, '
                     f'{_median_max([r["moves"] for r in teach], 1, "{:.0f}")} moves (there and back)')
        for r in rows:
            if r['kind'] == 'error' and r['preset'] == preset:
                lines.append(f'  benchmark error, scene {r["scene_index"]}: {r["message"]}')
        failed = [r for r in mine if not r['success']]
        lines.append(f'{preset}: goals not aligned and inserted: {len(failed)} of {len(mine)}')
        for r in failed:
            rung = _rung_label(r['bump_deg'], r['bump_mm'])
            lines.append(f'  {r["method"]:<10} scene {r["scene_index"]:2d} {rung:>11}: '
                         f'{r["outcome"]}: {r["message"]} -- {r["verdict"]}')
    return lines


def plot(rows: list[dict], path: Path) -> Path:
    import matplotlib.pyplot as plt

    from peg_align_control.report import save_figure

    goals = [r for r in rows if r['kind'] == 'goal']
    presets_seen = list(dict.fromkeys(r['preset'] for r in goals))
    fig, axes = plt.subplots(1, len(presets_seen), figsize=(6.5 * len(presets_seen), 4.8), squeeze=False)
    for ax, preset in zip(axes[0], presets_seen):
        mine = [r for r in goals if r['preset'] == preset]
        rungs = list(dict.fromkeys((r['bump_deg'], r['bump_mm']) for r in mine))
        x = np.arange(len(rungs))
        for k, method in enumerate(METHODS):
            med, lo, hi = [], [], []
            for rung in rungs:
                errs = [r['lateral_error_m'] * 1e3 for r in mine if r['method'] == method and r['finished']
                        and (r['bump_deg'], r['bump_mm']) == rung]
                med.append(np.median(errs) if errs else np.nan)
                lo.append(min(errs) if errs else np.nan)
                hi.append(max(errs) if errs else np.nan)
            ax.semilogy(x, med, 'o-', color=f'C{k}', label=f'{method} (median; band: min-max)')
            ax.fill_between(x, lo, hi, color=f'C{k}', alpha=0.15, lw=0)
        ax.axhline(0.5, color='0.4', lw=0.8, ls='--', label='0.5 mm: the peg no longer goes in')
        ax.set_xticks(x, ['none' if d == 0 and m == 0 else f'{d:g}°\n{m:g} mm' for d, m in rungs], fontsize=8)
        ax.set_xlabel('camera bump (turn about a random axis, shift along a random direction)')
        ax.set_ylabel('final lateral error, mm (simulator truth)')
        n = len({r['scene_index'] for r in mine})
        ax.set_title(f'{preset} preset, {n} scenes')
        ax.grid(True, which='both', alpha=0.3)
        ax.legend(fontsize=8)
    return save_figure(fig, path)


# --- main -----------------------------------------------------------------------------------------

def _floats(text: str) -> list[float]:
    return [float(t) for t in text.split(',') if t]


def _methods(text: str) -> list[str]:
    chosen = [t for t in text.split(',') if t]
    unknown = [m for m in chosen if m not in METHODS]
    if unknown or not chosen:
        raise argparse.ArgumentTypeError(f'{text!r}: methods are a comma-separated subset of '
                                         f'{",".join(METHODS)}')
    return [m for m in METHODS if m in chosen]


def _indices(text: str) -> set[int]:
    """'0,3,7-9' as {0, 3, 7, 8, 9}."""
    try:
        out = set()
        for part in (t for t in text.split(',') if t):
            first, _, last = part.partition('-')
            out.update(range(int(first), int(last or first) + 1))
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r}: scene indices are like 0,3,7-9') from None
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--scenes', type=int, default=20)
    ap.add_argument('--seed', type=int, default=1, help='seed of the scene and bump draws')
    ap.add_argument('--presets', default='plain,realistic',
                    help="comma-separated: 'plain' and simulator presets")
    ap.add_argument('--methods', type=_methods, default=list(METHODS),
                    help=f'comma-separated, of {",".join(METHODS)} (default: all)')
    ap.add_argument('--scene-indices', type=_indices,
                    help='run only these of the scenes, e.g. 7-12 (default: all of --scenes)')
    ap.add_argument('--rotations-deg', type=_floats, default=[0.5, 1.0, 2.0, 5.0])
    ap.add_argument('--shifts-mm', type=_floats, default=[1.0, 3.0])
    ap.add_argument('--rtf', type=float, default=2.0, help='simulator real-time factor')
    ap.add_argument('--out', type=Path, default=ROOT / 'out' / 'bench_versus')
    ap.add_argument('--rows', type=Path, help='the rows file (default: <out>/rows.jsonl); a long run kept in '
                    'the repository (docs/bench_versus_rows.jsonl) goes on from one session to the next')
    ap.add_argument('--resume', action='store_true',
                    help='keep the rows file and skip the scene and method pairs it has')
    ap.add_argument('--remeasure', action='store_true',
                    help="with --resume: the chosen methods' rows measured on another commit are measured "
                    'again')
    ap.add_argument('--max-minutes', type=float, default=math.inf,
                    help='start no new scene after this many minutes (the run is taken up with --resume)')
    ap.add_argument('--report-only', action='store_true', help='the table and figure from rows.jsonl')
    args = ap.parse_args(argv)
    if args.remeasure and not args.resume:
        ap.error('--remeasure goes with --resume (it measures again rows the rows file has)')
    launcher.interrupt_on_signals()
    use_own_domain()  # (not a fixed default: two benchmarks at once must not share one)
    args.out.mkdir(parents=True, exist_ok=True)
    rows_file = args.rows or args.out / 'rows.jsonl'
    commit = _commit()
    presets_run = [p for p in args.presets.split(',') if p]
    import pybullet  # noqa: F401  (it prints its build time when imported: before the table)

    if args.report_only:
        rows = _read(rows_file)
        goals = [r for r in rows if r['kind'] == 'goal']
        print(f'bench_versus: the rows in {rows_file}: '
              + ', '.join(f'{p} {len({r["scene_index"] for r in goals if r["preset"] == p})} scenes'
                          for p in dict.fromkeys(r['preset'] for r in goals))
              + '; bumps ' + ', '.join(_rung_label(*b) for b in dict.fromkeys((r['bump_deg'], r['bump_mm'])
                                                                             for r in goals)))
    else:
        print(f'bench_versus: {args.scenes} scenes x presets {", ".join(presets_run)}; methods '
              f'{", ".join(args.methods)}; bumps '
              + ', '.join(_rung_label(d, m) for d, m in ladder(args.rotations_deg, args.shifts_mm))
              + f'; real-time factor {args.rtf:g}, rng seed {args.seed}, '
                f'ROS_DOMAIN_ID {os.environ["ROS_DOMAIN_ID"]}')
    print(f'machine: {machine()}')
    print('command: python benchmarks/bench_versus.py ' + ' '.join(sys.argv[1:] if argv is None else argv))
    if not args.report_only:
        if not args.resume:
            rows_file.unlink(missing_ok=True)
        # Resuming: a scene's method counts only when the scene ran to its end; other rows are dropped.
        kept, have = resume(_read(rows_file), set(args.methods) if args.remeasure else set(), commit)
        rows_file.write_text(''.join(json.dumps(r) + '\n' for r in kept))

        def emit(row):
            row = {**row, 'commit': commit}
            with rows_file.open('a') as f:
                f.write(json.dumps(row, default=_jsonable) + '\n')
            if row['kind'] == 'goal':
                print(f'  {row["preset"]:<9} scene {row["scene_index"]:2d}  bump {row["bump_deg"]:3g} deg '
                      f'{row["bump_mm"]:g} mm  {row["method"]:<10} {row["outcome"]:<16} '
                      f'error {row["lateral_error_m"] * 1e3:8.3f} mm  '
                      f'ins {"yes" if row["inserted"] else "no ":3} '
                      f'{row["sim_s"]:5.1f} s sim  {row["moves"]:3d} moves', flush=True)
            elif row['kind'] == 'error':
                print(f'  {row["preset"]:<9} scene {row["scene_index"]:2d}  error: {row["message"]}',
                      flush=True)
            elif row['kind'] == 'calibration':
                print(f'  {row["preset"]:<9} scene {row["scene_index"]:2d}  calibration: '
                      + (f'failed: {row["failed"]}' if 'failed' in row else
                         f'{row["views"]} + {row["hand_eye_views"]} views, '
                         f'reprojection {row["reprojection_px"]:.3f} px, hand-eye {row["chosen"]}, '
                         f'{row["moves"]} moves, {row["sim_s"]:.1f} s sim'), flush=True)

        run_started = time.monotonic()
        for preset in presets_run:
            started = time.monotonic()
            for index in range(args.scenes):
                scene = drawn_scenes(preset, args.scenes, args.seed)[0][index]
                bump_rng = np.random.default_rng([args.seed, index])
                methods = [m for m in args.methods if m not in have.get((preset, index), ())]
                if not methods or (args.scene_indices is not None and index not in args.scene_indices):
                    continue
                if (time.monotonic() - run_started) / 60 > args.max_minutes:
                    print(f'{preset} scene {index}: not started (--max-minutes {args.max_minutes:g}); '
                          'take the run up with --resume', flush=True)
                    break
                print(f'{preset} scene {index} ({", ".join(methods)}): {describe(scene)}', flush=True)
                try:
                    run_scene(index, scene, preset, methods, args, bump_rng, emit)
                except (RuntimeError, TimeoutError, OSError) as err:  # the graph itself failed
                    emit(dict(preset=preset, scene_index=index, scene=scene, kind='error',
                              message=f'scene abandoned: {err!r}'))
                print(f'  ({(time.monotonic() - started) / 60:.1f} min for {preset} so far)', flush=True)
    rows = _read(rows_file)
    print('\nmeasured at commit: ' + '; '.join(
        f'{m} {", ".join(sorted({r.get("commit", "not recorded") for r in rows if r.get("method") == m}))}'
        for m in METHODS if any(r.get('method') == m for r in rows)))
    print('\n'.join(table(rows)))
    print('(error: final lateral error, simulator truth, over the goals that reached a final position, '
          '"over"; success: aligned and inserted; moves: /puma/move_to goals in the goal)\n')
    print('\n'.join(targets(rows)))
    print('\n'.join(details(rows)))
    print('\n'.join(draws(rows, args.seed)))
    print(f'\nfigure: {plot(rows, args.out / "bench_versus.png")}; rows: {rows_file}')


def _commit() -> str:
    """The product's commit the rows are measured on ('+' when the tree had changes)."""
    def git(*a):
        return subprocess.run(['git', '-C', str(ROOT), *a], capture_output=True, text=True).stdout.strip()

    return git('rev-parse', '--short', 'HEAD') + ('+' if git('status', '--porcelain', '--', 'src') else '')


def _read(path: Path) -> list[dict]:
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def _jsonable(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    return asdict(value) if hasattr(value, '__dataclass_fields__') else str(value)


if __name__ == '__main__':
    try:
        main()
    except KeyboardInterrupt:
        sys.exit(130)
