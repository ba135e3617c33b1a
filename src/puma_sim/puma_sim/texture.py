"""Procedural textures for the work scene: machined metal, painted steel, painted and bare wood.

No ROS here: numpy and OpenCV, fixed seeds (every run draws the same surfaces). A texture is
an RGB albedo (0..1 before lighting) on a regular grid of texels, row index along +v and column
index along +u of the surface's own frame (m from its origin), turned into the mono sensor's
grey with camera.LUMA.

What makes the surfaces look like a real cell, and what the tracker has to cope with:

- fine grain: directional streaks (ground or fly-cut metal, brush strokes, wood fibre),
  face-milling arcs, orange-peel paint, wood growth rings, all periodic where the surface tiles;
- scratches: thin, slightly curved lines, brighter or darker than the surface, some passing
  within a few millimetres of a hole;
- dark marks that are not holes (stains, pits, dirt): some hole-sized (1-3 mm) and up to about
  half a hole's contrast, some elongated, a few large faint smudges; none closer than
  MARK_CLEARANCE_M to a hole's rim, so the operator can still click every hole;
- a chamfer (countersink) ring at each hole's rim, `chamfer_m` wide, shaded as its 45-degree
  facets face the fixed lamp (bright on one side, dark on the other).

The surfaces are drawn by ray casting (raycast.py), which reads a texture's grey through a
`Pyramid`: box-filtered levels, each sample reading the level whose texel matches its footprint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np

from puma_sim.camera import LUMA
from puma_sim.lighting import Light

if TYPE_CHECKING:
    from collections.abc import Iterable, Sequence

STYLES = ('machined', 'wood')
MARK_CLEARANCE_M = 0.004   # no dark mark closer than this to a hole's rim
TOP_TEXEL_M = 1e-4         # block top
TABLE_TILE_M = 0.32        # the table's texture repeats every this far
TABLE_TEXEL_M = 4e-4
SIDE_TEXEL_M = 2.5e-4
REMAP_COLUMNS = 256        # samples are looked up as rows of this many (cv2.remap's limit is 32767)


@dataclass(frozen=True)
class Mark:
    """A dark mark that is not a hole, in the surface's frame (m): an ellipse `length_m` x
    `width_m` (its visible extent, soft edge included) turned by `angle_rad`, whose centre is
    `darkness` darker than the surface around it (a share of the surface's level)."""

    x: float
    y: float
    length_m: float
    width_m: float
    angle_rad: float
    darkness: float

    def gap_to(self, x: float, y: float) -> float:
        """Distance (m) from (x, y) to the mark's extent (a capsule around its long axis)."""
        half = max(self.length_m - self.width_m, 0.0) / 2
        ex, ey = math.cos(self.angle_rad), math.sin(self.angle_rad)
        along = max(-half, min(half, (x - self.x) * ex + (y - self.y) * ey))
        return math.hypot(x - self.x - along * ex, y - self.y - along * ey) - self.width_m / 2


@dataclass(frozen=True)
class Texture:
    """One surface's albedo (RGB, 0..1, rows along +y) covering `size_m` from the surface frame's
    origin (repeating if `periodic`), and the dark marks drawn on it."""

    name: str
    rgb: np.ndarray
    size_m: tuple[float, float]
    periodic: bool = False
    marks: tuple[Mark, ...] = ()

    def grey(self) -> np.ndarray:
        """The albedo as the mono sensor sees it (camera.LUMA)."""
        return (self.rgb @ LUMA).astype(np.float32)

    def pyramid(self) -> Pyramid:
        return Pyramid.build(self.grey(), self.size_m, self.periodic)


@dataclass(frozen=True)
class Pyramid:
    """A grey texture and its box-filtered halvings, sampled bilinearly (cv2.remap) at the level
    whose texel best matches each sample's footprint."""

    levels: tuple[np.ndarray, ...]  # float32, rows along +v
    size_m: tuple[float, float]
    periodic: bool

    @classmethod
    def build(cls, grey: np.ndarray, size_m: tuple[float, float], periodic: bool,
              smallest: int = 4) -> Pyramid:
        levels = [np.ascontiguousarray(grey, dtype=np.float32)]
        while min(levels[-1].shape) >= 2 * smallest:
            h, w = levels[-1].shape
            levels.append(cv2.resize(levels[-1], (w // 2, h // 2), interpolation=cv2.INTER_AREA))
        return cls(tuple(levels), tuple(size_m), periodic)

    def sample(self, u_m: np.ndarray, v_m: np.ndarray, footprint_m: np.ndarray) -> np.ndarray:
        """Grey at texture coordinates (m); footprint_m: each sample's size on the surface."""
        texel0 = self.size_m[0] / self.levels[0].shape[1]
        octave = np.log2(np.maximum(footprint_m * np.float32(1.0 / texel0), np.float32(1e-6)))
        level = np.rint(octave).astype(np.int8)
        np.clip(level, 0, len(self.levels) - 1, out=level)
        out = np.empty(len(u_m), np.float32)
        for lv, image in enumerate(self.levels):
            sel = np.nonzero(level == lv)[0]
            if len(sel):
                out[sel] = self._bilinear(image, u_m[sel], v_m[sel])
        return out

    def _bilinear(self, image: np.ndarray, u_m: np.ndarray, v_m: np.ndarray) -> np.ndarray:
        h, w = image.shape
        x = u_m * np.float32(w / self.size_m[0]) - np.float32(0.5)  # texel centres at integers
        y = v_m * np.float32(h / self.size_m[1]) - np.float32(0.5)
        if self.periodic:  # into one period: cv2.remap's maps hold short integer parts
            x -= np.float32(w) * np.floor(x * np.float32(1.0 / w))
            y -= np.float32(h) * np.floor(y * np.float32(1.0 / h))
        n, cols = len(x), REMAP_COLUMNS
        rows = -(-n // cols)
        mx, my = np.zeros(rows * cols, np.float32), np.zeros(rows * cols, np.float32)
        mx[:n], my[:n] = x, y
        border = cv2.BORDER_WRAP if self.periodic else cv2.BORDER_REPLICATE
        out = cv2.remap(image, mx.reshape(rows, cols), my.reshape(rows, cols), cv2.INTER_LINEAR,
                        borderMode=border)
        return out.ravel()[:n]


# --- building blocks ---------------------------------------------------------------------------

def smooth_noise(shape: tuple[int, int], rng: np.random.Generator,
                 sigma_rc: tuple[float, float]) -> np.ndarray:
    """Unit-variance Gaussian noise low-passed with sigma (rows, cols) texels; periodic (it tiles)."""
    white = rng.standard_normal(shape)
    kr = np.fft.fftfreq(shape[0])[:, None]
    kc = np.fft.rfftfreq(shape[1])[None, :]
    gain = np.exp(-2.0 * math.pi ** 2 * ((sigma_rc[0] * kr) ** 2 + (sigma_rc[1] * kc) ** 2))
    out = np.fft.irfft2(np.fft.rfft2(white) * gain, s=shape)
    return (out / max(out.std(), 1e-12)).astype(np.float32)


def _shifts(shape, periodic: bool):
    h, w = shape
    return [(dx, dy) for dx in (-w, 0, w) for dy in (-h, 0, h)] if periodic else [(0, 0)]


def draw_scratches(shape: tuple[int, int], rng: np.random.Generator, count: int, texel_m: float,
                   length_m: tuple[float, float], width_px: int = 1, periodic: bool = False,
                   through: list[tuple[float, float]] | None = None) -> np.ndarray:
    """Coverage (0..1) of `count` thin, slightly curved scratches with uneven depth along them.
    `through`: texel points some scratches pass near (one scratch each)."""
    h, w = shape
    layer = np.zeros(shape, np.uint8)
    through = list(through or [])
    for k in range(count + len(through)):
        L = rng.uniform(*length_m) / texel_m
        heading = rng.uniform(0, math.pi)
        bend = rng.uniform(-1, 1) * 0.6 / max(L, 1.0)  # curvature: up to ~35 deg over the length
        if k < len(through):
            cx, cy = through[k]
            off = rng.uniform(15, 30) * (1e-4 / texel_m) * rng.choice([-1, 1])  # 1.5-3 mm off
            cx, cy = cx - off * math.sin(heading), cy + off * math.cos(heading)
            start = -rng.uniform(0.3, 0.7) * L
        else:
            cx, cy, start = rng.uniform(0, w), rng.uniform(0, h), -L / 2
        steps = max(int(L / 40), 4)
        s = start + L * np.arange(steps + 1) / steps
        ang = heading + bend * s
        pts = np.column_stack([cx + np.cos(ang) * s, cy + np.sin(ang) * s])
        depth = np.clip(rng.uniform(0.3, 1.0, steps) * (rng.random(steps) > 0.12), 0, 1)
        for dx, dy in _shifts(shape, periodic):
            for i in range(steps):
                a = np.round((pts[i] + (dx, dy)) * 16).astype(int)
                b = np.round((pts[i + 1] + (dx, dy)) * 16).astype(int)
                cv2.line(layer, tuple(int(c) for c in a), tuple(int(c) for c in b), int(255 * depth[i]),
                         width_px, cv2.LINE_AA, 4)
    return layer.astype(np.float32) / 255.0


def draw_marks(shape: tuple[int, int], marks: list[Mark], texel_m: float, rng: np.random.Generator,
               periodic: bool = False) -> np.ndarray:
    """Darkness (0..1, a share of the surface level) of soft, slightly irregular dark marks."""
    h, w = shape
    dark = np.zeros(shape, np.float32)
    for m in marks:
        blur = max(0.12 * m.width_m / texel_m, 0.8)  # soft edge, texels
        L, W = m.length_m / texel_m, m.width_m / texel_m
        half = int(L / 2 + 3 * blur) + 2
        size = 2 * half + 1
        patch = np.zeros((size, size), np.float32)
        axes = (max(L / 2 - 2 * blur, 0.5), max(W / 2 - 2 * blur, 0.5))
        cv2.ellipse(patch, ((half, half), (2 * axes[0], 2 * axes[1]), math.degrees(m.angle_rad)), 1.0, -1,
                    cv2.LINE_AA)
        patch = cv2.GaussianBlur(patch, (0, 0), blur)
        patch *= 0.85 + 0.15 * np.clip(smooth_noise((size, size), rng, (max(W / 6, 1),) * 2), -1, 1)
        patch *= m.darkness / max(float(patch.max()), 1e-6)  # its darkest point is `darkness`
        cx, cy = int(round(m.x / texel_m)), int(round(m.y / texel_m))
        for dx, dy in _shifts(shape, periodic):
            r0, c0 = cy + dy - half, cx + dx - half
            rr0, cc0 = max(r0, 0), max(c0, 0)
            rr1, cc1 = min(r0 + size, h), min(c0 + size, w)
            if rr1 > rr0 and cc1 > cc0:
                view = dark[rr0:rr1, cc0:cc1]
                np.maximum(view, patch[rr0 - r0:rr1 - r0, cc0 - c0:cc1 - c0], out=view)
    return dark


def place_marks(rng: np.random.Generator, size_m: tuple[float, float],
                keep_clear: Sequence[tuple[tuple[float, float], float]],
                kinds: Iterable[tuple[int, tuple[float, float], tuple[float, float], tuple[float, float]]],
                periodic: bool = False, edge_m: float = 0.0015) -> list[Mark]:
    """Marks of each kind (count, (min, max) length_m, (min, max) aspect, (min, max) darkness),
    placed uniformly (`edge_m` inside the surface unless it is `periodic`) and at least
    MARK_CLEARANCE_M from the rim of every hole in `keep_clear` ((x, y), radius). The first mark of
    the first kind is put near a hole when there are holes (4.5-7 mm from its rim), as the
    distractor an operator meets."""
    marks: list[Mark] = []
    for kind_index, (count, lengths, aspects, darkness) in enumerate(kinds):
        placed, tries = 0, 0
        while placed < count and tries < 5000:
            tries += 1
            length = rng.uniform(*lengths)
            width = length / rng.uniform(*aspects)
            angle = rng.uniform(0, math.pi)
            if keep_clear and kind_index == 0 and placed == 0:
                (hx, hy), rim = keep_clear[int(rng.integers(len(keep_clear)))]
                a = rng.uniform(0, 2 * math.pi)
                dist = rim + MARK_CLEARANCE_M + rng.uniform(0.5e-3, 3e-3) + length / 2
                x, y = hx + dist * math.cos(a), hy + dist * math.sin(a)
            else:
                x, y = rng.uniform(0, size_m[0]), rng.uniform(0, size_m[1])
            mark = Mark(float(x), float(y), float(length), float(width), float(angle),
                        float(rng.uniform(*darkness)))
            margin = edge_m + length / 2
            inside = periodic or (margin <= x <= size_m[0] - margin and margin <= y <= size_m[1] - margin)
            if inside and all(mark.gap_to(hx, hy) - rim >= MARK_CLEARANCE_M for (hx, hy), rim in keep_clear):
                marks.append(mark)
                placed += 1
    return marks


def chamfer_shading(light: Light, phi: np.ndarray, slope_rad: float = math.radians(45.0)) -> np.ndarray:
    """Brightness of a countersink's facet at azimuth phi (from the hole's centre), relative to
    the flat top face, under the lamp: its normal leans towards the hole's axis."""
    s, c = math.sin(slope_rad), math.cos(slope_rad)
    normals = np.stack([-s * np.cos(phi), -s * np.sin(phi), np.full_like(phi, c)], axis=-1)
    return light.lambert(normals) / light.lambert(np.array([0.0, 0.0, 1.0]))


def draw_chamfers(img: np.ndarray, holes_px: Iterable[tuple[float, float]], radius_px: float,
                  width_px: float, light: Light, albedo_gain: float, bore: float) -> None:
    """Chamfer rings (width_px wide outside radius_px) and the dark bore inside, in place."""
    reach = int(radius_px + width_px + 3)
    for hx, hy in holes_px:
        c0, r0 = int(hx) - reach, int(hy) - reach
        rows, cols = np.mgrid[r0:r0 + 2 * reach + 1, c0:c0 + 2 * reach + 1]
        inside = (rows >= 0) & (rows < img.shape[0]) & (cols >= 0) & (cols < img.shape[1])
        if not inside.all():
            continue
        dx, dy = cols + 0.5 - hx, rows + 0.5 - hy
        r = np.hypot(dx, dy)
        in_bore = np.clip(radius_px - r + 0.5, 0.0, 1.0)
        in_ring = np.clip(radius_px + width_px - r + 0.5, 0.0, 1.0) - in_bore
        # The facet's brightness, and its inner edge (where it meets the bore) a little darker.
        ring = chamfer_shading(light, np.arctan2(dy, dx)) * albedo_gain
        ring *= 1.0 - 0.25 * np.clip(1.0 - (r - radius_px) / max(width_px, 1e-6), 0.0, 1.0)
        patch = img[r0:r0 + 2 * reach + 1, c0:c0 + 2 * reach + 1]
        patch *= (1.0 - in_ring - in_bore + in_ring * ring + in_bore * bore)[:, :, None]


def wood_rings(shape: tuple[int, int], rng: np.random.Generator, texel_m: float,
               spacing_m: tuple[float, float]) -> np.ndarray:
    """Growth rings of flat-sawn wood (0 = earlywood, 1 = the dark latewood line), the grain
    running along columns (x); wavy, with uneven ring widths; periodic along the grain."""
    h, w = shape
    rows = np.arange(h, dtype=np.float32)[:, None] * texel_m
    warp = smooth_noise(shape, rng, (30e-3 / texel_m, 60e-3 / texel_m)) * 2.5e-3 \
        + smooth_noise(shape, rng, (6e-3 / texel_m, 20e-3 / texel_m)) * 0.4e-3
    spacing = rng.uniform(*spacing_m)
    phase = (rows + warp) / spacing
    frac = phase - np.floor(phase)
    # Latewood: a sharp dark band at the end of each ring, its width varying ring to ring.
    late = np.clip((frac - 0.72) / 0.12, 0.0, 1.0) * np.clip((1.0 - frac) / 0.06, 0.0, 1.0)
    return late.astype(np.float32)


def _grain_streaks(shape, rng, along_px: float, across_px: float) -> np.ndarray:
    return smooth_noise(shape, rng, (across_px, along_px))


def _rgb(base, shade: np.ndarray) -> np.ndarray:
    return shade[:, :, None] * np.asarray(base, np.float32)[None, None, :]


# --- the surfaces ------------------------------------------------------------------------------

def block_top(style: str, size_m: tuple[float, float], holes_m: Sequence[tuple[float, float]],
              hole_radius_m: float, light: Light) -> Texture:
    """The block's top face (frame: origin at its corner (min x, min y), m): grain, scratches
    (some near holes), dark marks kept MARK_CLEARANCE_M from every hole's rim, chamfer rings.
    `hole_radius_m` is the radius of the holes' dark discs as drawn (where the chamfer starts)."""
    texel = TOP_TEXEL_M
    shape = (int(round(size_m[1] / texel)), int(round(size_m[0] / texel)))
    rng = np.random.default_rng({'machined': 11, 'wood': 21}[style])
    holes_px = [(x / texel, y / texel) for x, y in holes_m]
    keep_clear = [((x, y), hole_radius_m) for x, y in holes_m]
    near = [holes_px[i] for i in rng.permutation(len(holes_px))[:min(4, len(holes_px))]]
    if style == 'machined':
        # Fly-cut aluminium: feed arcs from a 160 mm cutter travelling along x, ground-in
        # streaks along the cut, a faint blotchy sheen.
        rows, cols = np.mgrid[0:shape[0], 0:shape[1]].astype(np.float32) * texel
        yc, radius, feed = size_m[1] / 2, 0.080, 0.7e-3
        arc = cols - np.sqrt(radius ** 2 - (rows - yc) ** 2)
        jitter = smooth_noise(shape, rng, (40, 40)) * 0.08
        shade = (1.0 + 0.018 * np.cos(2 * math.pi * (arc / feed + jitter))
                 + 0.02 * _grain_streaks(shape, rng, 60, 0.7) + 0.012 * _grain_streaks(shape, rng, 400, 3)
                 + 0.02 * smooth_noise(shape, rng, (120, 160)))
        bright = draw_scratches(shape, rng, 22, texel, (3e-3, 35e-3), 2, through=near[:2])
        dull = draw_scratches(shape, rng, 14, texel, (2e-3, 20e-3), 2, through=near[2:])
        shade *= 1.0 + 0.10 * bright - 0.08 * dull
        base, chamfer_gain, bore, edge_gain = (0.64, 0.655, 0.69), 1.12, 0.2, 0.2  # fresh-cut: brighter
        chamfer_m = 0.30e-3
    else:
        # Painted wood: cream enamel over beech; the grain telegraphs through, brush strokes
        # along it, chips and scuffs show darker wood.
        rings = wood_rings(shape, rng, texel, (1.6e-3, 2.6e-3))
        shade = (1.0 - 0.045 * rings + 0.012 * _grain_streaks(shape, rng, 80, 1.0)
                 + 0.01 * _grain_streaks(shape, rng, 300, 6) + 0.015 * smooth_noise(shape, rng, (4, 4))
                 + 0.02 * smooth_noise(shape, rng, (150, 200)))
        bright = draw_scratches(shape, rng, 8, texel, (2e-3, 15e-3), 2, through=near[:1])
        dull = draw_scratches(shape, rng, 16, texel, (2e-3, 25e-3), 2, through=near[1:3])
        shade *= 1.0 + 0.07 * bright - 0.14 * dull
        base, chamfer_gain, bore, edge_gain = (0.78, 0.75, 0.64), 0.97, 0.25, -0.12
        chamfer_m = 0.40e-3
    kinds = [(3, (1.2e-3, 3.0e-3), (1.0, 1.3), (0.25, 0.45)),   # hole-sized: pits, drops of oil or paint
             (3, (1.2e-3, 2.5e-3), (1.0, 1.3), (0.10, 0.25)),   # fainter small spots
             (4, (3.0e-3, 10e-3), (3.0, 7.0), (0.12, 0.35)),    # elongated: smears, drag marks
             (2, (8e-3, 22e-3), (1.2, 2.5), (0.05, 0.10))]      # large faint smudges
    marks = place_marks(rng, size_m, keep_clear, kinds)
    shade *= 1.0 - draw_marks(shape, marks, texel, rng)
    # The edge break along the top's perimeter: a deburred metal edge catches the light, a
    # painted arris is worn darker.
    rows, cols = np.arange(shape[0])[:, None] + 0.5, np.arange(shape[1])[None, :] + 0.5
    to_edge = np.minimum(np.minimum(rows, shape[0] - rows), np.minimum(cols, shape[1] - cols)) * texel
    shade *= 1.0 + edge_gain * np.clip(1.0 - to_edge / 0.5e-3, 0.0, 1.0)
    albedo = _rgb(base, shade)
    draw_chamfers(albedo, holes_px, hole_radius_m / texel, chamfer_m / texel, light, chamfer_gain, bore)
    return Texture(f'top_{style}', np.clip(albedo, 0.0, 1.0), tuple(size_m), False, tuple(marks))


def table(style: str) -> Texture:
    """One tile (TABLE_TILE_M square, periodic) of the table top, a different material from the
    block: painted steel (machined style) or a bare beech workbench (wood style)."""
    texel = TABLE_TEXEL_M
    n = int(round(TABLE_TILE_M / texel))
    shape = (n, n)
    rng = np.random.default_rng({'machined': 12, 'wood': 22}[style])
    tile = (TABLE_TILE_M, TABLE_TILE_M)
    if style == 'machined':
        # Blue-grey hammer-finish paint on a steel bench: orange peel, worn lighter patches,
        # scratches to the primer, oil stains.
        worn = np.clip(smooth_noise(shape, rng, (60, 60)) - 1.0, 0.0, None)
        shade = (1.0 + 0.035 * smooth_noise(shape, rng, (1.5, 1.5))
                 + 0.04 * smooth_noise(shape, rng, (25, 25)) + 0.10 * worn)
        shade *= 1.0 + 0.35 * draw_scratches(shape, rng, 70, texel, (5e-3, 80e-3), 1, periodic=True) \
            - 0.10 * draw_scratches(shape, rng, 30, texel, (5e-3, 40e-3), 1, periodic=True)
        kinds = [(6, (1.5e-3, 4e-3), (1.0, 1.5), (0.2, 0.4)), (5, (6e-3, 30e-3), (2.0, 6.0), (0.1, 0.25)),
                 (5, (20e-3, 60e-3), (1.0, 2.0), (0.08, 0.2))]
        base = (0.31, 0.35, 0.41)
    else:
        # Beech butcher-block: strips 40-60 mm wide along x, each with its own tone and rings,
        # dark glue lines, pencil lines, stains.
        shade = np.ones(shape, np.float32)
        rings = np.zeros(shape, np.float32)
        edges = np.linspace(0, n, 7).astype(int)  # six strips per tile
        glue = np.abs(np.arange(n)[:, None] - edges[None, :-1]).min(axis=1) * texel  # m to a seam
        for a, b in zip(edges[:-1], edges[1:]):
            rings[a:b] = wood_rings((b - a, n), rng, texel, (2.0e-3, 4.5e-3))
            shade[a:b] *= rng.uniform(0.84, 1.1)  # each strip its own tone
        shade *= (1.0 - 0.14 * rings + 0.035 * _grain_streaks(shape, rng, 60, 0.8)
                  + 0.05 * smooth_noise(shape, rng, (12, 150)) + 0.03 * smooth_noise(shape, rng, (40, 40)))
        shade *= (1.0 - 0.45 * np.clip(1.0 - glue / 0.7e-3, 0.0, 1.0))[:, None]  # dark glue lines
        shade *= 1.0 + 0.12 * draw_scratches(shape, rng, 40, texel, (5e-3, 60e-3), 1, periodic=True) \
            - 0.25 * draw_scratches(shape, rng, 12, texel, (10e-3, 80e-3), 1, periodic=True)
        kinds = [(6, (1.5e-3, 4e-3), (1.0, 1.5), (0.2, 0.45)), (5, (6e-3, 30e-3), (2.0, 6.0), (0.1, 0.3)),
                 (4, (20e-3, 60e-3), (1.0, 1.6), (0.1, 0.25))]
        base = (0.70, 0.53, 0.36)
    marks = place_marks(rng, tile, [], kinds, periodic=True)
    shade *= 1.0 - draw_marks(shape, marks, texel, rng, periodic=True)
    return Texture(f'table_{style}', np.clip(_rgb(base, shade), 0.0, 1.0), tile, True, tuple(marks))


def block_sides(style: str, perimeter_m: float, height_m: float) -> Texture:
    """The block's four sides as one strip (x: along the perimeter, y: up): milled metal with
    tool marks along the face, or the same enamel as the top."""
    texel = SIDE_TEXEL_M
    shape = (max(int(round(height_m / texel)), 2), int(round(perimeter_m / texel)))
    rng = np.random.default_rng({'machined': 13, 'wood': 23}[style])
    if style == 'machined':
        rows = np.arange(shape[0], dtype=np.float32)[:, None] * texel
        shade = (0.94 + 0.025 * np.cos(2 * math.pi * rows / 1.2e-3) + 0.02 * _grain_streaks(shape, rng, 80, 1)
                 + 0.02 * smooth_noise(shape, rng, (40, 200)))
        base = (0.60, 0.615, 0.65)
    else:
        shade = 0.97 + 0.012 * _grain_streaks(shape, rng, 40, 1) + 0.02 * smooth_noise(shape, rng, (30, 150))
        base = (0.78, 0.75, 0.64)
    return Texture(f'sides_{style}', np.clip(_rgb(base, np.broadcast_to(shade, shape)), 0.0, 1.0),
                   (perimeter_m, height_m), True)
