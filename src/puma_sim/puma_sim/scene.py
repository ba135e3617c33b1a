"""The work scene: table, a block with small holes (real cavities), the tapered probe.

No ROS here. Geometry is built in a pybullet client from plain parameters; the insertion
verdict is exact geometry (round holes, the probe's profile), and the pybullet collision
shapes carry the same cavities (a 16-gon around each hole) for contact queries.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from puma_sim import kinematics, lighting, raycast, texture
from puma_sim.kinematics import quaternion_xyzw

if TYPE_CHECKING:
    from types import ModuleType

    from numpy.typing import ArrayLike

    from puma_sim.camera import Intrinsics

RING_SEGMENTS = 16       # boxes around each hole; their inner faces are tangent to the hole
CELL_HALF_M = 0.003      # half side of the square cell each hole ring fills
PLUG_ABOVE_TOP_M = 2e-5  # the hole's dark "shadow" disc sits this far above the top face
TABLE_HALF_M = (0.35, 0.45, 0.01)
MAX_COMPOUND = 16        # shapes per pybullet compound collision shape

BLOCK_GREY = (0.55, 0.55, 0.55, 1.0)
HOLE_DARK = (0.03, 0.03, 0.03, 1.0)
PROBE_GREY = (0.88, 0.88, 0.88, 1.0)
BOARD_WHITE = (0.95, 0.95, 0.95, 1.0)
BOARD_BLACK = (0.05, 0.05, 0.05, 1.0)

# The scene's look (parameter scene_style): 'plain' is the untextured scene with no table drawn;
# the others are textured (texture.py) and lit by LAMP with shadows and gloss (lighting.py).
# LAMP is 35 deg from vertical, as a cell's lamp is placed so that the arm does not shadow its
# own work: the wrist's shadow falls about 50 mm from the point under the tool. At 20 deg (the
# plain scene's light) it reached the target hole at the aligned pose, and the tracker, whose
# occlusion test compares a hole's darkness with its recent past, lost the hole there.
SCENE_STYLES = ('plain', *texture.STYLES)
LAMP = lighting.Light(direction=(0.5, -0.45, 1.0), ambient=0.6, diffuse=0.45, angular_radius_rad=0.05)
# Gloss of each style's faces: (peak, roughness along the grain, across it) with the grain along x.
GLOSS = {'machined': {'top': (0.45, 0.08, 0.30), 'sides': (0.30, 0.10, 0.30), 'table': (0.12, 0.25, 0.25)},
         'wood': {'top': (0.18, 0.20, 0.20), 'sides': (0.15, 0.20, 0.20), 'table': (0.05, 0.40, 0.40)}}
# What of the arm the lamp makes a shadow of, besides the probe: (radius, from, to) m along the
# joint-6 axis above the flange (the wrist), the camera's body behind its optical centre, and
# the forearm (radius, m) from the wrist centre to the elbow.
WRIST_CASTER = (0.04, -0.02, 0.08)
CAMERA_CASTER = (0.014, 0.0, 0.035)
FOREARM_RADIUS_M = 0.045
# TinyRenderer (pybullet 3.2.7) draws a GEOM_CYLINDER this much wider in radius than asked
# (measured for radii 0.5-10 mm, seen from above: 0.5 -> 1.47, 1 -> 1.94, 4 -> 4.90 mm; a
# GEOM_MESH disc or a GEOM_SPHERE comes out at its size). So each hole's dark disc, left as
# drawn (the plain frames are pinned: test_scene_style.PLAIN_SHA256), is about 3.9 mm across for
# a 2 mm hole, and the probe is drawn fatter than it is: the textures' chamfer rings and the
# shadows follow what is drawn.
RENDERED_CYLINDER_GROWTH_M = 0.00095


@dataclass(frozen=True)
class SceneGeometry:
    holes_xy: tuple[tuple[float, float], ...]  # m, base_link, hole centres
    hole_diameter_m: float
    hole_depth_m: float
    table_height_m: float                      # table top Z
    block_height_m: float                      # block top = table top + this
    block_center_xy: tuple[float, float]
    block_size_xy: tuple[float, float]

    @property
    def block_top_z(self) -> float:
        return self.table_height_m + self.block_height_m

    def hole_centres(self) -> np.ndarray:
        """N x 3 centres of the holes' top openings, base_link."""
        return np.array([(x, y, self.block_top_z) for x, y in self.holes_xy], dtype=float)

    def problems(self) -> list[str]:
        """Why this geometry cannot be built (empty when it can)."""
        out = []
        if len(self.holes_xy) < 1:
            out.append('at least one hole is needed')
        if self.hole_depth_m >= self.block_height_m:
            out.append('hole_depth_m must be less than block_height_m')
        r = self.hole_diameter_m / 2
        if r >= CELL_HALF_M * 0.9:
            out.append(f'hole_diameter_m must be below {1.8 * CELL_HALF_M:.4f} m')
        reach = CELL_HALF_M * math.sqrt(2) + 1e-3
        (cx, cy), (sx, sy) = self.block_center_xy, self.block_size_xy
        for i, (x, y) in enumerate(self.holes_xy):
            if abs(x - cx) > sx / 2 - reach or abs(y - cy) > sy / 2 - reach:
                out.append(f'hole {i} at ({x:.3f}, {y:.3f}) is not {reach * 1e3:.1f} mm inside the block')
            for j in range(i):
                if math.dist((x, y), self.holes_xy[j]) < 2 * reach:
                    out.append(f'holes {j} and {i} are closer than {2 * reach * 1e3:.1f} mm')
        return out


@dataclass(frozen=True)
class ProbeGeometry:
    """Peg on the joint-6 axis, tip `length_m` below the flange: a straight tip of
    `tip_diameter_m` for `tip_length_m`, then a taper to the shank over `taper_length_m`."""

    length_m: float = 0.11
    tip_diameter_m: float = 0.001
    tip_length_m: float = 0.010
    taper_length_m: float = 0.020
    shank_diameter_m: float = 0.006

    def radius_at(self, height_m: ArrayLike) -> np.ndarray:
        """Probe radius at a height above the tip (m)."""
        h = np.asarray(height_m, dtype=float)
        r0, r1 = self.tip_diameter_m / 2, self.shank_diameter_m / 2
        frac = np.clip((h - self.tip_length_m) / self.taper_length_m, 0.0, 1.0)
        return r0 + (r1 - r0) * frac


# --- building the pybullet bodies -------------------------------------------------------------

def _block_boxes(g: SceneGeometry):
    """(half_extents, centre, yaw) boxes: floor slab, top layer around cells, hole rings."""
    boxes = []
    (cx, cy), (sx, sy) = g.block_center_xy, g.block_size_xy
    top, depth = g.block_top_z, g.hole_depth_m
    floor_h = g.block_height_m - depth
    boxes.append(((sx / 2, sy / 2, floor_h / 2), (cx, cy, g.table_height_m + floor_h / 2), 0.0, 'floor'))
    zc, hz = top - depth / 2, depth / 2
    # Top layer: the block's rectangle minus one square cell per hole, as row-merged rectangles.
    cells = [(x - CELL_HALF_M, y - CELL_HALF_M, x + CELL_HALF_M, y + CELL_HALF_M) for x, y in g.holes_xy]
    xs = sorted({cx - sx / 2, cx + sx / 2, *(c[0] for c in cells), *(c[2] for c in cells)})
    ys = sorted({cy - sy / 2, cy + sy / 2, *(c[1] for c in cells), *(c[3] for c in cells)})
    for y0, y1 in zip(ys, ys[1:]):
        run = None
        for x0, x1 in zip(xs, xs[1:]):
            xm, ym = (x0 + x1) / 2, (y0 + y1) / 2
            free = not any(c[0] < xm < c[2] and c[1] < ym < c[3] for c in cells)
            if free:
                run = (run[0], x1) if run else (x0, x1)
            if run and (not free or x1 == xs[-1]):
                a, b = run
                boxes.append((((b - a) / 2, (y1 - y0) / 2, hz), ((a + b) / 2, ym, zc), 0.0, 'top'))
                run = None
    # Rings: boxes whose inner faces are tangent to the hole, reaching the cell's corners.
    r_in = g.hole_diameter_m / 2
    r_out = CELL_HALF_M * math.sqrt(2) + 1e-4
    half_t = r_out * math.tan(math.pi / RING_SEGMENTS) * 1.02
    for x, y in g.holes_xy:
        for k in range(RING_SEGMENTS):
            a = 2 * math.pi * k / RING_SEGMENTS
            rc = (r_in + r_out) / 2
            boxes.append((((r_out - r_in) / 2, half_t, hz), (x + rc * math.cos(a), y + rc * math.sin(a), zc),
                          a, 'ring'))
    return boxes


def _quat_z(yaw: float):
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def _collision_bodies(pb, client, boxes) -> list[int]:
    """Static bodies made of boxes; pybullet takes at most 16 shapes per compound."""
    bodies = []
    for i in range(0, len(boxes), MAX_COMPOUND):
        part = boxes[i:i + MAX_COMPOUND]
        col = pb.createCollisionShapeArray(shapeTypes=[pb.GEOM_BOX] * len(part),
                                           halfExtents=[list(b[0]) for b in part],
                                           collisionFramePositions=[list(b[1]) for b in part],
                                           collisionFrameOrientations=[list(_quat_z(b[2])) for b in part],
                                           physicsClientId=client)
        bodies.append(pb.createMultiBody(0.0, col, -1, [0, 0, 0], physicsClientId=client))
    return bodies


def _visual_box(pb, client, half, centre, rgba) -> int:
    vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=list(half), rgbaColor=list(rgba),
                               physicsClientId=client)
    return pb.createMultiBody(0.0, -1, vis, list(centre), physicsClientId=client)


@dataclass
class SceneBodies:
    """Bodies in two pybullet clients: pybullet draws collision-only bodies with default
    visuals, so what the camera sees and what contacts are computed on live apart."""

    render_client: int
    collision_client: int
    block_parts: list[int]   # collision client: the table, then the block's boxes
    plugs: list[int]         # render client: the holes' dark discs
    probe_visual: int        # render client
    probe_collision: int     # collision client
    look: SceneLook | None = None  # what a textured style adds to each rendering (None: plain)


def build_scene(pb: ModuleType, render_client: int, collision_client: int, g: SceneGeometry,
                probe: ProbeGeometry, probe_top_m: float, style: str = 'plain',
                T_flange_cam: np.ndarray | None = None) -> SceneBodies:
    """Create the bodies; the probe (up to `probe_top_m` above its tip) is placed later with
    `place_probe`. `style` is one of SCENE_STYLES; a textured one needs the camera's mount
    (`T_flange_cam`: the camera's body casts a shadow too)."""
    problems = g.problems()
    if style not in SCENE_STYLES:
        problems.append(f'scene style {style!r} is not one of {", ".join(SCENE_STYLES)}')
    if problems:
        raise ValueError('; '.join(problems))
    (cx, cy), (sx, sy) = g.block_center_xy, g.block_size_xy
    # Collision: the table, and the block with its cavities (16-gon rings in a top layer).
    cc = collision_client
    tcol = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=TABLE_HALF_M, physicsClientId=cc)
    table = pb.createMultiBody(0.0, tcol, -1, [cx, cy, g.table_height_m - TABLE_HALF_M[2]],
                               physicsClientId=cc)
    boxes = _block_boxes(g)
    block_parts = [table, *_collision_bodies(pb, cc, boxes)]
    # Visual: TinyRenderer's cost is in the pixels it fills, so the plain style draws no table
    # (the white background is the uniformly lit table top) and the block as one box; a textured
    # style ray-casts both instead (raycast.py) and the renderer draws only the probe and the
    # holes. Each hole is a thin dark disc just above the top face: the shadow a deep 2 mm hole
    # shows from any angle.
    rc = render_client
    look = None
    if style == 'plain':
        _visual_box(pb, rc, (sx / 2, sy / 2, g.block_height_m / 2),
                    (cx, cy, g.table_height_m + g.block_height_m / 2), BLOCK_GREY)
    else:
        look = _textured_scene(g, style, probe, T_flange_cam)
    plug_vis = pb.createVisualShape(pb.GEOM_CYLINDER, radius=g.hole_diameter_m / 2, length=1e-5,
                                    rgbaColor=list(HOLE_DARK), physicsClientId=rc)
    plugs = [pb.createMultiBody(0.0, -1, plug_vis, [x, y, g.block_top_z + PLUG_ABOVE_TOP_M],
                                physicsClientId=rc) for x, y in g.holes_xy]
    probe_visual, probe_collision = _make_probe(pb, rc, cc, _probe_sections(probe, probe_top_m))
    return SceneBodies(rc, cc, block_parts, plugs, probe_visual, probe_collision, look)


def probe_top_in_front_of(probe: ProbeGeometry, T_flange_cam: np.ndarray, clearance_m: float) -> float:
    """How far up from the tip (m) the probe stays `clearance_m` in front of the camera plane.

    TinyRenderer does not clip triangles that cross the camera plane, so the probe is modelled
    (and drawn) up to there: a camera tilted towards the axis sees most of it.
    """
    heights = np.arange(probe.tip_length_m + probe.taper_length_m, probe.length_m, 0.001)
    axis_points = np.column_stack([np.zeros((len(heights), 2)), probe.length_m - heights])  # flange frame
    depth = (axis_points - T_flange_cam[:3, 3]) @ T_flange_cam[:3, 2] - probe.shank_diameter_m / 2
    in_front = depth >= clearance_m
    if in_front.all():
        return float(probe.length_m)
    first_behind = int(np.argmin(in_front))
    return float(heights[max(first_behind - 1, 0)])


def _probe_sections(probe: ProbeGeometry, top: float, steps: int = 5):
    """(radius, z0, z1) cylinders, z up from the tip, approximating the probe up to `top`."""
    sections = [(probe.tip_diameter_m / 2, 0.0, probe.tip_length_m)]
    for k in range(steps):
        z0 = probe.tip_length_m + probe.taper_length_m * k / steps
        z1 = probe.tip_length_m + probe.taper_length_m * (k + 1) / steps
        sections.append((float(probe.radius_at((z0 + z1) / 2)), z0, z1))
    z0 = probe.tip_length_m + probe.taper_length_m
    if top > z0:
        sections.append((probe.shank_diameter_m / 2, z0, top))
    return sections


def _probe_shape(pb, client, sections, visual: bool) -> int:
    kw = dict(shapeTypes=[pb.GEOM_CYLINDER] * len(sections), radii=[s[0] for s in sections],
              lengths=[s[2] - s[1] for s in sections], physicsClientId=client)
    frames = [[0.0, 0.0, (s[1] + s[2]) / 2] for s in sections]
    if visual:
        return pb.createVisualShapeArray(visualFramePositions=frames, **kw)
    return pb.createCollisionShapeArray(collisionFramePositions=frames, **kw)


def _make_probe(pb, render_client: int, collision_client: int, sections) -> tuple[int, int]:
    """The probe's (visual, collision) bodies from its sections."""
    visual = pb.createMultiBody(0.0, -1, _probe_shape(pb, render_client, sections, visual=True), [0, 0, -1],
                                physicsClientId=render_client)
    pb.changeVisualShape(visual, -1, rgbaColor=list(PROBE_GREY), physicsClientId=render_client)
    collision = pb.createMultiBody(0.0, _probe_shape(pb, collision_client, sections, visual=False), -1,
                                   [0, 0, -1], physicsClientId=collision_client)
    return visual, collision


def rebuild_probe(pb: ModuleType, bodies: SceneBodies, probe: ProbeGeometry, probe_top_m: float) -> None:
    """The probe's bodies again, up to a new top (a knocked camera's plane cuts it elsewhere)."""
    pb.removeBody(bodies.probe_visual, physicsClientId=bodies.render_client)
    pb.removeBody(bodies.probe_collision, physicsClientId=bodies.collision_client)
    sections = _probe_sections(probe, probe_top_m)
    bodies.probe_visual, bodies.probe_collision = _make_probe(pb, bodies.render_client,
                                                              bodies.collision_client, sections)


def place_probe(pb: ModuleType, bodies: SceneBodies, T_base_tip: np.ndarray) -> None:
    """Pose the probe bodies: their frame is the tip, z up along the probe (towards the flange)."""
    R = T_base_tip[:3, :3] @ np.diag([1.0, -1.0, -1.0])  # tip frame z points away from the flange
    quat = quaternion_xyzw(R)
    pos = T_base_tip[:3, 3].tolist()
    pb.resetBasePositionAndOrientation(bodies.probe_visual, pos, quat, physicsClientId=bodies.render_client)
    pb.resetBasePositionAndOrientation(bodies.probe_collision, pos, quat,
                                       physicsClientId=bodies.collision_client)
    if bodies.look is not None:
        bodies.look.place_arm(T_base_tip)


def probe_touches_block(pb: ModuleType, bodies: SceneBodies, margin_m: float = 0.0) -> bool:
    """pybullet contact query between the probe and the table or block (its 16-gon cavities)."""
    return any(pb.getClosestPoints(bodies.probe_collision, other, margin_m,
                                   physicsClientId=bodies.collision_client)
               for other in bodies.block_parts)


# --- the textured styles ----------------------------------------------------------------------

@dataclass
class SceneLook:
    """What a textured style adds to a rendering: camera.render_grey lights the renderer's part
    (the probe, the holes' discs) with `renderer_light` and hands its samples to `shade`, which
    composites the ray-cast block and table (raycast.py) and the lamp's shadows and gloss."""

    flat: raycast.FlatScene
    probe: ProbeGeometry
    T_flange_cam: np.ndarray
    top_texture: texture.Texture
    top_origin_xy: tuple[float, float]

    def renderer_light(self) -> dict:
        return self.flat.lighting.light.renderer_kwargs()

    def shade(self, grey: np.ndarray, depth: np.ndarray, T_base_cam: np.ndarray, intr: Intrinsics,
              window: tuple[int, int, int, int], ss: int) -> np.ndarray:
        return self.flat.shade(grey, depth, T_base_cam, intr.focal_px, intr.center, window, ss)

    def marks_xy(self) -> list[texture.Mark]:
        """The block top's dark marks in base_link (m)."""
        x0, y0 = self.top_origin_xy
        return [replace(m, x=m.x + x0, y=m.y + y0) for m in self.top_texture.marks]

    def place_arm(self, T_base_tip: np.ndarray) -> None:
        """Shadow casters where the arm now is: the probe (to the flange), the wrist, the camera's
        body and the forearm (its elbow from the arm's one configuration, kinematics.inverse)."""
        p = self.probe
        up = -T_base_tip[:3, 2]
        tip = T_base_tip[:3, 3]
        flange = tip + p.length_m * up
        grow = RENDERED_CYLINDER_GROWTH_M  # the shadow of the probe that is drawn
        r_tip, r_shank = p.tip_diameter_m / 2 + grow, p.shank_diameter_m / 2 + grow
        z_taper = p.tip_length_m + p.taper_length_m
        radius, a, b = WRIST_CASTER
        casters = [lighting.Capsule(tip, tip + p.tip_length_m * up, r_tip, r_tip),
                   lighting.Capsule(tip + p.tip_length_m * up, tip + z_taper * up, r_tip, r_shank),
                   lighting.Capsule(tip + z_taper * up, flange, r_shank, r_shank),
                   lighting.Capsule(flange + a * up, flange + b * up, radius, radius)]
        T_flange = T_base_tip.copy()
        T_flange[:3, 3] = flange
        T_cam = T_flange @ self.T_flange_cam
        radius, a, b = CAMERA_CASTER
        back = -T_cam[:3, 2]
        casters.append(lighting.Capsule(T_cam[:3, 3] + a * back, T_cam[:3, 3] + b * back, radius, radius))
        try:
            q = kinematics.inverse(T_flange, 0.0)
        except ValueError:  # a pose the arm cannot take: no forearm shadow
            q = None
        if q is not None:
            T_elbow = np.eye(4)
            for theta, link in zip(q[:3], kinematics.DH[:3]):
                T_elbow = T_elbow @ kinematics.dh_transform(theta, link)
            casters.append(lighting.Capsule(flange, T_elbow[:3, 3], FOREARM_RADIUS_M, FOREARM_RADIUS_M))
        self.flat.lighting.set_casters(casters)


@lru_cache(maxsize=4)
def _surface_textures(style: str, size_xy, height_m: float, holes_xy, hole_radius_m: float):
    """The block top's, the sides' and the table's textures and pyramids (a second SimWorld with the
    same geometry reuses them: generating them takes about a second)."""
    top = texture.block_top(style, size_xy, holes_xy, hole_radius_m, LAMP)
    sides = texture.block_sides(style, 2 * (size_xy[0] + size_xy[1]), height_m)
    table = texture.table(style)
    return top, top.pyramid(), sides.pyramid(), table.pyramid()


def _textured_scene(g: SceneGeometry, style: str, probe: ProbeGeometry, T_flange_cam) -> SceneLook:
    """The block and the table for ray casting, their textures, and the lamp over them."""
    if T_flange_cam is None:
        raise ValueError(f'scene style {style!r} needs the camera mount (T_flange_cam)')
    (cx, cy), (sx, sy) = g.block_center_xy, g.block_size_xy
    x0, y0, x1, y1 = cx - sx / 2, cy - sy / 2, cx + sx / 2, cy + sy / 2
    zt, zb = g.block_top_z, g.table_height_m
    top_tex, top, sides, table = _surface_textures(
        style, (sx, sy), g.block_height_m, tuple((x - x0, y - y0) for x, y in g.holes_xy),
        g.hole_diameter_m / 2 + RENDERED_CYLINDER_GROWTH_M)
    gloss = GLOSS[style]

    def face(axis: int, level: float, outward: float, kind: str, grain_axis: int, albedo: texture.Pyramid,
             *mapping: float) -> raycast.TexturedFace:
        peak, along, across = gloss[kind]
        return raycast.TexturedFace(lighting.Face(axis, level, outward, peak, (along, across), grain_axis),
                                    albedo, *mapping)

    # Texture coordinates (u axis, sign, offset, v axis, origin): the top's from its corner, the
    # sides' strip anticlockwise (seen from above) from (x0, y0) and up from the table.
    faces = {(2, 1.0): face(2, zt, 1.0, 'top', 0, top, 0, 1.0, -x0, 1, y0),
             (1, -1.0): face(1, y0, -1.0, 'sides', 0, sides, 0, 1.0, -x0, 2, zb),
             (0, 1.0): face(0, x1, 1.0, 'sides', 1, sides, 1, 1.0, sx - y0, 2, zb),
             (1, 1.0): face(1, y1, 1.0, 'sides', 0, sides, 0, -1.0, sx + sy + x1, 2, zb),
             (0, -1.0): face(0, x0, -1.0, 'sides', 1, sides, 1, -1.0, 2 * sx + sy + y1, 2, zb)}
    table_face = face(2, zb, 1.0, 'table', 0, table, 0, 1.0, 0.0, 1, 0.0)
    shading = lighting.Lighting(LAMP, [lighting.Box((x0, y0, zb), (x1, y1, zt))])
    flat = raycast.FlatScene(np.array([x0, y0, zb]), np.array([x1, y1, zt]), faces, table_face, shading)
    return SceneLook(flat, probe, np.asarray(T_flange_cam, dtype=float), top_tex, (x0, y0))


# --- the calibration target (for a calibrated baseline only; the product never uses it) --------

@dataclass(frozen=True)
class Chessboard:
    """A printed chessboard, as OpenCV's findChessboardCorners takes it, with a white margin.

    Its frame: origin at the centre of the printed (top) face, x along the columns, z out of
    the print. `inner_corners` is OpenCV's pattern size (columns, rows of inner corners).
    """

    columns: int = 10         # squares along x: even, rows odd, so that a half turn is not the same
    rows: int = 7             # board (the corners' order can be told from the image)
    square_m: float = 0.010
    margin_squares: int = 1   # white squares around the pattern
    thickness_m: float = 0.0015

    @property
    def inner_corners(self) -> tuple[int, int]:
        return self.columns - 1, self.rows - 1

    def corner_points(self) -> np.ndarray:
        """N x 3 inner corners in the board frame, in OpenCV's order (row by row)."""
        nx, ny = self.inner_corners
        x = (np.arange(nx) - (nx - 1) / 2) * self.square_m
        y = (np.arange(ny) - (ny - 1) / 2) * self.square_m
        return np.array([(xi, yi, 0.0) for yi in y for xi in x])

    def squares(self) -> list[tuple[float, float, bool]]:
        """(x, y, black) of every square, margin included, board frame; the corner square of
        the pattern at -x, -y is black."""
        m = self.margin_squares
        out = []
        for r in range(-m, self.rows + m):
            for c in range(-m, self.columns + m):
                inside = 0 <= r < self.rows and 0 <= c < self.columns
                x, y = (c - (self.columns - 1) / 2) * self.square_m, (r - (self.rows - 1) / 2) * self.square_m
                out.append((x, y, inside and (r + c) % 2 == 0))
        return out


CHESSBOARD = Chessboard()
HIDDEN_BELOW_M = -5.0  # where a hidden board waits: under the table, outside every view


class CalibrationTarget:
    """The chessboard's bodies, in the render client only (it has no collision shape).

    Every square is its own box: TinyRenderer's depth is not exact across a large triangle, and
    a board drawn as one plate loses to the block's top face beneath it in places.
    """

    def __init__(self, pb: ModuleType, client: int, board: Chessboard = CHESSBOARD) -> None:
        self._pb, self._client, self.board = pb, client, board
        half = [board.square_m / 2, board.square_m / 2, board.thickness_m / 2]
        shapes = {black: pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=client,
                                              rgbaColor=list(BOARD_BLACK if black else BOARD_WHITE))
                  for black in (False, True)}
        hidden = [0.0, 0.0, HIDDEN_BELOW_M]
        self._parts = [(pb.createMultiBody(0.0, -1, shapes[black], hidden, physicsClientId=client),
                        np.array([x, y, -board.thickness_m / 2])) for x, y, black in board.squares()]

    def place(self, T_base_board: np.ndarray | None) -> None:
        """Show the board at a pose (4x4, its frame above), or hide it (None)."""
        R = np.eye(3) if T_base_board is None else T_base_board[:3, :3]
        quat = quaternion_xyzw(R)
        for body, offset in self._parts:
            pos = ([0.0, 0.0, HIDDEN_BELOW_M] if T_base_board is None
                   else (T_base_board[:3, :3] @ offset + T_base_board[:3, 3]).tolist())
            self._pb.resetBasePositionAndOrientation(body, pos, quat, physicsClientId=self._client)


# --- insertion verdict from exact geometry ----------------------------------------------------

@dataclass(frozen=True)
class Insertion:
    hole: int             # index of the hole judged against
    lateral_error_m: float
    depth_m: float        # tip depth below the hole's top opening, 0 if not in the hole
    in_hole: bool         # tip below the opening and clear of the walls
    penetrating: bool     # probe inside solid material (block or table) right now


def judge_insertion(tip_xyz: ArrayLike, axis_down: bool, g: SceneGeometry, probe: ProbeGeometry,
                    hole: int) -> Insertion:
    """Where the tip is relative to hole `hole` (tool vertical assumed when axis_down)."""
    tip = np.asarray(tip_xyz, dtype=float)
    centres = g.hole_centres()
    lateral = float(np.hypot(*(tip[:2] - centres[hole, :2])))
    below = g.block_top_z - tip[2]           # > 0: tip below the block's top face
    r_hole = g.hole_diameter_m / 2
    (cx, cy), (sx, sy) = g.block_center_xy, g.block_size_xy
    over_block = abs(tip[0] - cx) <= sx / 2 and abs(tip[1] - cy) <= sy / 2
    penetrating = bool(tip[2] < g.table_height_m)
    in_hole = False
    depth = 0.0
    if below > 0 and over_block:
        # The widest part of the probe inside the block is at the top face.
        widest = float(probe.radius_at(below))
        d_all = np.hypot(*(tip[:2] - centres[:, :2]).T)
        inside_some = bool(np.any(d_all + widest <= r_hole)) and below <= g.hole_depth_m
        penetrating = penetrating or not inside_some or not axis_down
        in_hole = (not penetrating) and lateral + widest <= r_hole
        depth = float(below) if in_hole else 0.0
    return Insertion(hole, lateral, depth, in_hole, penetrating)
