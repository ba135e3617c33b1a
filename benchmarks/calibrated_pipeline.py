"""Baseline A: the calibrated pipeline users build today (a benchmark tool, not the product).

No ROS here. From views of a chessboard: the camera's intrinsics and lens distortion
(`cv2.calibrateCamera`), then the camera-to-tool ("hand-eye") transform from the robot's
reported tool poses and the board's poses, then for a goal: the hole's pixel back-projected
onto the known work-surface plane, where the peg is sent.

The hand-eye step tries every method of `cv2.calibrateHandEye`. The robot contract moves the
tool pointing straight down only (a turn of joint 6 and a translation), and for such motions
AX = XB is degenerate: every rotation is about the same (vertical) axis, so the rotation-only
first step of Tsai, Park and Horaud cannot fix X's turn about that axis, and no method can fix
X's offset along it. That is the SCARA-type hand-eye problem, and it is solved as it is in
practice: the translations fix the rotation, and the board's known height (it lies on the work
surface) fixes the offset along the axis. `tool_down_hand_eye` does that (closed form, then a
refinement of every corner's reprojection error), and `choose_hand_eye` keeps whichever
candidate the calibration's own consistency favours: the board stands still, so every view
must put it in the same place.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

HAND_EYE_METHODS = {'Tsai': cv2.CALIB_HAND_EYE_TSAI, 'Park': cv2.CALIB_HAND_EYE_PARK,
                    'Horaud': cv2.CALIB_HAND_EYE_HORAUD, 'Andreff': cv2.CALIB_HAND_EYE_ANDREFF,
                    'Daniilidis': cv2.CALIB_HAND_EYE_DANIILIDIS}
TOOL_DOWN = 'tool-down (translations + known board height)'
SAME_ORIENTATION_RAD = math.radians(5.0)


# --- the board in an image --------------------------------------------------------------------

def board_points(pattern: tuple[int, int], square_m: float) -> np.ndarray:
    """N x 3 inner corners in the board's frame (centred, z out of the print), OpenCV's order."""
    nx, ny = pattern
    x = (np.arange(nx) - (nx - 1) / 2) * square_m
    y = (np.arange(ny) - (ny - 1) / 2) * square_m
    return np.array([(xi, yi, 0.0) for yi in y for xi in x], dtype=np.float64)


def _cell_grey(image: np.ndarray, corners: np.ndarray, nx: int, row: int, col: int) -> float:
    quad = corners[[row * nx + col, row * nx + col + 1, (row + 1) * nx + col, (row + 1) * nx + col + 1]]
    u, v = quad.mean(axis=0)
    return float(image[int(round(v)), int(round(u))])


def canonical_corners(image: np.ndarray, corners: np.ndarray, pattern: tuple[int, int]) -> np.ndarray | None:
    """The detected corners in the board's own order, or None when it cannot be told.

    The detector may list a board's corners from any of its ends. Seen from the
    printed side, the board's x, y turn the same way in every image (a negative cross product
    in pixel coordinates); and with an even number of columns the cell at the first corner
    is black, at the opposite end white, so a half turn is told apart.
    """
    nx, ny = pattern
    c = corners.reshape(ny, nx, 2)
    dx, dy = c[0, 1] - c[0, 0], c[1, 0] - c[0, 0]
    if dx[0] * dy[1] - dx[1] * dy[0] > 0:
        c = c[:, ::-1]  # each row listed the other way: mirrored
    c = c.reshape(-1, 2)
    first, last = _cell_grey(image, c, nx, 0, 0), _cell_grey(image, c, nx, ny - 2, nx - 2)
    if abs(first - last) < 20:
        return None  # no contrast between the two cells: not a board we can orient
    return c if first < last else c[::-1].copy()


def detect_board(image: np.ndarray, pattern: tuple[int, int]) -> np.ndarray | None:
    """N x 2 sub-pixel corners in the board's order, or None if the whole board is not found."""
    # The sector-based detector: at 10 px squares it finds boards the classic one misses, and
    # its corners are sub-pixel already.
    # (CALIB_CB_NORMALIZE_IMAGE loses these boards: it is left out.)
    found, corners = cv2.findChessboardCornersSB(image, pattern,
                                                 flags=cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY)
    if not found:
        return None
    return canonical_corners(image, corners.reshape(-1, 2).astype(np.float64), pattern)


# --- intrinsics -------------------------------------------------------------------------------

@dataclass(frozen=True)
class Intrinsics:
    K: np.ndarray           # 3 x 3
    dist: np.ndarray        # OpenCV's (k1, k2, p1, p2, k3)
    rms_px: float           # calibrateCamera's reprojection RMS over every view
    views: int


def calibrate_intrinsics(corner_sets: list[np.ndarray], object_points: np.ndarray,
                         image_size: tuple[int, int]) -> Intrinsics:
    """cv2.calibrateCamera over the views (image_size: width, height)."""
    if len(corner_sets) < 3:
        raise ValueError(f'{len(corner_sets)} board views: calibrateCamera needs at least 3')
    obj = [object_points.astype(np.float32)] * len(corner_sets)
    img = [c.reshape(-1, 1, 2).astype(np.float32) for c in corner_sets]
    rms, K, dist, _, _ = cv2.calibrateCamera(obj, img, image_size, None, None)
    return Intrinsics(K, dist.ravel(), float(rms), len(corner_sets))


def board_pose(corners: np.ndarray, object_points: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """4x4 camera -> board from one view (solvePnP, iterative)."""
    image_points = corners.reshape(-1, 1, 2).astype(np.float64)
    ok, rvec, tvec = cv2.solvePnP(object_points, image_points, intr.K, intr.dist)
    if not ok:
        raise ValueError('solvePnP found no board pose')
    return _pose(rvec.ravel(), tvec.ravel())


def _pose(rotvec, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    T[:3, 3] = t
    return T


# --- hand-eye ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class HandEye:
    method: str
    T_tool_cam: np.ndarray | None   # 4x4 tool -> camera optical frame (None: the method failed)
    spread_mm: float                # RMS distance of the board's centre, per view, from its mean (base)
    spread_deg: float               # RMS angle of the board's orientation, per view, from its mean
    reprojection_px: float          # RMS over every corner of every view, board at its mean pose
    note: str = ''


def board_in_base(T_base_tool: list, T_cam_board: list, X: np.ndarray) -> list[np.ndarray]:
    """Where each view puts the board (base -> board), through X = tool -> camera."""
    return [Tg @ X @ Tc for Tg, Tc in zip(T_base_tool, T_cam_board)]


def _mean_pose(poses: list[np.ndarray]) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_matrix([P[:3, :3] for P in poses]).mean().as_matrix()
    T[:3, 3] = np.mean([P[:3, 3] for P in poses], axis=0)
    return T


def _reprojection(X, T_base_tool, T_base_board, corner_sets, object_points, intr) -> np.ndarray:
    """Residuals (px) of every corner of every view with the board at T_base_board."""
    out = []
    for Tg, corners in zip(T_base_tool, corner_sets):
        T_cam_board = np.linalg.inv(Tg @ X) @ T_base_board
        rvec = Rotation.from_matrix(T_cam_board[:3, :3]).as_rotvec()
        projected, _ = cv2.projectPoints(object_points, rvec, T_cam_board[:3, 3], intr.K, intr.dist)
        out.append((projected.reshape(-1, 2) - corners).ravel())
    return np.concatenate(out)


def assess(method: str, X, T_base_tool, T_cam_board, corner_sets, object_points, intr, note='') -> HandEye:
    """The calibration's own consistency: where each view puts the (still) board."""
    if X is None or not np.all(np.isfinite(X)) or abs(np.linalg.det(X[:3, :3]) - 1.0) > 1e-3:
        return HandEye(method, None, math.inf, math.inf, math.inf, note or 'no valid rotation')
    boards = board_in_base(T_base_tool, T_cam_board, X)
    mean = _mean_pose(boards)
    spread = math.sqrt(np.mean([np.sum((B[:3, 3] - mean[:3, 3]) ** 2) for B in boards]))
    angles = [np.linalg.norm(Rotation.from_matrix(mean[:3, :3].T @ B[:3, :3]).as_rotvec()) for B in boards]
    res = _reprojection(X, T_base_tool, mean, corner_sets, object_points, intr)
    return HandEye(method, X, spread * 1e3, math.degrees(math.sqrt(np.mean(np.square(angles)))),
                   float(np.sqrt(np.mean(res.reshape(-1, 2) ** 2) * 2)), note)


def opencv_hand_eye(T_base_tool, T_cam_board, method: int) -> np.ndarray | None:
    """cv2.calibrateHandEye (gripper = the tool frame, target = the board); None if it fails."""
    try:
        R, t = cv2.calibrateHandEye([T[:3, :3] for T in T_base_tool], [T[:3, 3] for T in T_base_tool],
                                    [T[:3, :3] for T in T_cam_board], [T[:3, 3] for T in T_cam_board],
                                    method=method)
    except cv2.error:
        return None
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = R, np.asarray(t).ravel()
    return X


def _kabsch(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """R minimising sum |R a_i - b_i|^2 (rows are vectors)."""
    U, _, Vt = np.linalg.svd(a.T @ b)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    return Vt.T @ D @ U.T


def _rotation_from_translations(T_base_tool, T_cam_board) -> np.ndarray | None:
    """R_X, roughly, from view pairs whose tool orientations nearly agree: the board's
    displacement in the camera is then the tool's, rotated by (R_tool R_X)^T. (The tool yaws
    a little as the base joint turns, so "nearly" is a few degrees.)"""
    a, b = [], []
    n = len(T_base_tool)
    for i in range(n):
        for j in range(i + 1, n):
            Ri, Rj = T_base_tool[i][:3, :3], T_base_tool[j][:3, :3]
            if np.linalg.norm(Rotation.from_matrix(Ri.T @ Rj).as_rotvec()) > SAME_ORIENTATION_RAD:
                continue
            b.append(Ri.T @ (T_base_tool[j][:3, 3] - T_base_tool[i][:3, 3]))   # in the tool frame
            a.append(T_cam_board[i][:3, 3] - T_cam_board[j][:3, 3])           # in the camera frame
    if len(a) < 2 or np.linalg.matrix_rank(np.array(b), tol=1e-3) < 2:
        return None
    return _kabsch(np.array(a), np.array(b))


def tool_down_hand_eye(T_base_tool, T_cam_board, corner_sets, object_points, intr, board_top_z: float,
                       starts: tuple[np.ndarray, ...] = ()) -> np.ndarray:
    """X = tool -> camera for tool-down poses, the board's printed face at a known base Z.

    1. A rotation to start from: from translations (above), and any in `starts` (another
       method's answer).
    2. X's offset and the board's position, linear in them given the rotation, with the board's
       Z known (along the tool's axis only their difference is seen).
    3. Every corner's reprojection error over X and the board's pose (Z kept), from there; the
       start that ends with the least error wins.
    """
    rotations = [R for R in (_rotation_from_translations(T_base_tool, T_cam_board), *starts) if R is not None]
    if not rotations:
        raise ValueError('tool-down hand-eye needs views that differ by translations in two directions '
                         'at nearly one tool orientation, or a rotation to start from')

    def unpack(params):
        return _pose(params[:3], params[3:6]), _pose(params[6:9], [params[9], params[10], board_top_z])

    def residuals(params):
        X, B = unpack(params)
        return _reprojection(X, T_base_tool, B, corner_sets, object_points, intr)

    best = None
    for R_X in rotations:
        # t_g + R_g t_X + R_g R_X p = t_B with t_B's Z known: unknowns t_X (3), t_B's x, y.
        rows, rhs = [], []
        for Tg, Tc in zip(T_base_tool, T_cam_board):
            Rg = Tg[:3, :3]
            known = Tg[:3, 3] + Rg @ R_X @ Tc[:3, 3]
            for k in range(3):
                rows.append(np.concatenate([Rg[k], [-float(k == 0), -float(k == 1)]]))
                rhs.append((board_top_z if k == 2 else 0.0) - known[k])
        sol = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)[0]
        X = np.eye(4)
        X[:3, :3], X[:3, 3] = R_X, sol[:3]
        B = _mean_pose(board_in_base(T_base_tool, T_cam_board, X))
        start = np.concatenate([Rotation.from_matrix(R_X).as_rotvec(), sol[:3],
                                Rotation.from_matrix(B[:3, :3]).as_rotvec(), sol[3:5]])
        fit = least_squares(residuals, start, x_scale='jac')
        if best is None or fit.cost < best.cost:
            best = fit
    return unpack(best.x)[0]


def calibrate_hand_eye(T_base_tool, T_cam_board, corner_sets, object_points, intr,
                       board_top_z: float) -> list[HandEye]:
    """Every OpenCV method and the tool-down solution, each with its consistency."""
    out = []
    for name, method in HAND_EYE_METHODS.items():
        X = opencv_hand_eye(T_base_tool, T_cam_board, method)
        out.append(assess(name, X, T_base_tool, T_cam_board, corner_sets, object_points, intr,
                          '' if X is not None else 'cv2.calibrateHandEye failed'))
    starts = tuple(c.T_tool_cam[:3, :3] for c in out if c.T_tool_cam is not None)
    try:
        X = tool_down_hand_eye(T_base_tool, T_cam_board, corner_sets, object_points, intr, board_top_z,
                               starts)
        out.append(assess(TOOL_DOWN, X, T_base_tool, T_cam_board, corner_sets, object_points, intr))
    except (ValueError, np.linalg.LinAlgError) as err:
        out.append(HandEye(TOOL_DOWN, None, math.inf, math.inf, math.inf, str(err)))
    return out


def choose_hand_eye(candidates: list[HandEye]) -> HandEye:
    """The candidate whose board stays most in place (the calibration's own residual, no truth)."""
    valid = [c for c in candidates if c.T_tool_cam is not None]
    if not valid:
        raise ValueError('no hand-eye method gave a transform: ' + '; '.join(c.note for c in candidates))
    return min(valid, key=lambda c: c.reprojection_px)


# --- a goal -----------------------------------------------------------------------------------

def back_project(u: float, v: float, intr: Intrinsics, T_base_cam: np.ndarray, plane_z: float) -> np.ndarray:
    """Base X, Y where the pixel's ray meets the plane Z = plane_z (lens undistorted)."""
    xy = cv2.undistortPoints(np.array([[[u, v]]], dtype=np.float64), intr.K, intr.dist).ravel()
    ray = T_base_cam[:3, :3] @ np.array([xy[0], xy[1], 1.0])
    if abs(ray[2]) < 1e-9:
        raise ValueError('the ray is parallel to the work surface')
    s = (plane_z - T_base_cam[2, 3]) / ray[2]
    if s <= 0:
        raise ValueError('the work surface is behind the camera')
    return (T_base_cam[:3, 3] + s * ray)[:2]
