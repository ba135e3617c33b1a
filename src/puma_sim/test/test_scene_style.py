"""The scene's look (parameter scene_style) without ROS: plain frames unchanged, textured styles
drawn and lit, dark marks clear of the holes, the tracker still on the holes' truth."""

import hashlib
import math

import numpy as np
import pytest

from peg_align_vision import tracker
from puma_sim import lighting, scene, texture
from puma_sim.params import SimParams
from puma_sim.world import SimWorld

TEXTURED = [s for s in scene.SCENE_STYLES if s != 'plain']

# sha256 of plain frames, pinned bit for bit: the CI replays a bag recorded from them, and the
# textured styles leave them unchanged. pybullet 3.2.7 (the wheel of requirements.txt): another
# build may differ.
PLAIN_SHA256 = {
    (-1, 0): 'c201f288672554471567daf8c22e71a023ae9a68f73fcd5063574999a4f12f76',
    (-1, 1): '93bb7b4259865e12716203d8d2efaada167754370f6d89d8b92e3814e861f656',
    (3, 0): '0320fa081f1b1878bd7e0993c7210e7e6f7af860c56fe2d3063818f2eaf2e46b',
    (3, 1): 'f4c4f684cb03b891a2722376f82e11de3368f44917c4748f31915549345f0e08',
}


def _poses(w):
    x, y, z, th = w.start_tip()
    return [(x, y, z, th), (x + 0.03, y - 0.05, z - 0.01, th + 0.7)]


@pytest.fixture(scope='module', params=TEXTURED)
def textured(request):
    w = SimWorld(SimParams(scene_style=request.param))
    yield w
    w.close()


def test_plain_frames_are_bit_identical_to_before_scene_styles():
    for seed in (-1, 3):
        w = SimWorld(SimParams(seed=seed))
        try:
            assert w.params.scene_style == 'plain' and w.bodies.look is None
            for k, pose in enumerate(_poses(w)):
                w.set_joints(w.tool_down_joints(*pose))
                assert hashlib.sha256(w.render().tobytes()).hexdigest() == PLAIN_SHA256[seed, k], (seed, k)
        finally:
            w.close()


def test_unknown_style_is_refused_with_the_valid_ones():
    problems = SimParams(scene_style='marble').problems()
    assert len(problems) == 1 and all(s in problems[0] for s in scene.SCENE_STYLES)
    with pytest.raises(ValueError, match='scene_style'):
        SimWorld(SimParams(scene_style='marble'))


def test_textured_styles_draw_the_table_where_plain_shows_background(textured):
    plain = SimWorld(SimParams())
    try:
        for pose in _poses(textured):
            plain.set_joints(plain.tool_down_joints(*pose))
            textured.set_joints(textured.tool_down_joints(*pose))
            background = plain.render() == 204  # the plain scene's unlit white, x SENSOR_GAIN
            assert background.mean() > 0.3
            frame = textured.render()
            assert frame.dtype == np.uint8 and frame.shape == (242, 256)
            table = frame[background].astype(float)
            assert np.mean(np.abs(table - 204) < 3) < 0.01  # no white left
            assert table.std() > 2.0  # textured and lit, not a flat fill
            assert np.percentile(frame, 99.9) < 235  # well within 8 bits after the gain
    finally:
        plain.close()


def test_styles_look_different_and_are_the_same_every_run(textured):
    style = textured.params.scene_style
    textured.set_joints(textured.start_joints())
    frame = textured.render()
    again = SimWorld(SimParams(scene_style=style))
    try:
        assert np.array_equal(again.render(), frame)
    finally:
        again.close()
    g = textured.geometry
    (cx, cy), (sx, sy) = g.block_center_xy, g.block_size_xy
    holes = [(x - cx + sx / 2, y - cy + sy / 2) for x, y in g.holes_xy]
    fresh = texture.block_top(style, (sx, sy), holes, 0.002, scene.LAMP)  # not the cached one
    assert np.array_equal(fresh.rgb, texture.block_top(style, (sx, sy), holes, 0.002, scene.LAMP).rgb)
    for other in TEXTURED:
        if other != style:
            other_top = texture.block_top(other, (sx, sy), holes, 0.002, scene.LAMP)
            assert not np.array_equal(other_top.rgb, fresh.rgb)


def test_dark_marks_keep_clear_of_every_hole(textured):
    look, g = textured.bodies.look, textured.geometry
    marks = look.marks_xy()
    rim = g.hole_diameter_m / 2 + scene.RENDERED_CYLINDER_GROWTH_M
    assert len(marks) >= 8
    round_ones = [m for m in marks if m.length_m <= 3.1e-3 and m.width_m >= 0.9e-3]
    assert len(round_ones) >= 3 and max(m.darkness for m in round_ones) > 0.3  # hole-sized, half a hole's
    assert any(m.length_m > 2.5 * m.width_m for m in marks)  # and elongated ones
    gaps = [m.gap_to(x, y) - rim for m in marks for x, y in g.holes_xy]
    assert min(gaps) >= texture.MARK_CLEARANCE_M
    assert min(gaps) < texture.MARK_CLEARANCE_M + 5e-3  # one is near a hole, as a distractor
    # The marks are drawn where they are listed: darker than the surface around them.
    top = look.flat.faces[(2, 1.0)]
    ring = np.linspace(0, 2 * math.pi, 16, endpoint=False)
    for m in marks:
        inner = np.linspace(-m.width_m / 4, m.width_m / 4, 5)
        cx, cy = np.meshgrid(m.x + inner, m.y + inner)
        far = m.length_m / 2 + 2e-3
        xs = np.concatenate([cx.ravel(), m.x + far * np.cos(ring)]).astype(np.float32)
        ys = np.concatenate([cy.ravel(), m.y + far * np.sin(ring)]).astype(np.float32)
        grey = top.albedo_at([xs, ys, np.zeros_like(xs)], np.full(len(xs), 1e-4, np.float32))
        assert grey[:25].min() < np.median(grey[25:]) * (1 - 0.6 * m.darkness), m


def test_tracker_finds_the_target_hole_at_its_truth_on_every_style():
    config = tracker.TrackerConfig()
    for style in scene.SCENE_STYLES:
        w = SimWorld(SimParams(scene_style=style, seed=3))
        try:
            x, y, z, th = w.start_tip()
            for turn in (0.0, 0.5, 1.0):
                w.set_joints(w.tool_down_joints(x, y, z, th + turn))
                frame = w.render()
                hole = w.hole_truth()[w.params.target_hole]
                assert hole.in_view
                found, distance = tracker.nearest(tracker.detect(frame, config), hole.u, hole.v)
                assert distance < 0.3, (style, turn, distance)
                m = tracker.measure(frame, hole.u + 1.0, hole.v - 1.0, config)
                assert math.hypot(m.u - hole.u, m.v - hole.v) < 0.3, (style, turn)
        finally:
            w.close()


def test_windows_around_holes_blend_into_the_frame(textured):
    """The supersampled windows are lit and textured as the frame around them (no seams)."""
    coarse = SimWorld(SimParams(scene_style=textured.params.scene_style, window_supersampling=1))
    try:
        for pose in _poses(textured):
            frames = []
            for w in (textured, coarse):
                w.set_joints(w.tool_down_joints(*pose))
                frames.append(w.render().astype(float))
            diff = frames[0] - frames[1]
            mask = np.zeros(diff.shape, bool)
            for hole in textured.hole_truth():
                if hole.in_view:
                    r, c = int(round(hole.v)), int(round(hole.u))
                    mask[max(r - 7, 0):r + 8, max(c - 7, 0):c + 8] = True
                    mask[max(r - 4, 0):r + 5, max(c - 4, 0):c + 5] = False  # the hole itself
            assert mask.sum() > 200
            assert abs(diff[mask].mean()) < 1.0 and np.abs(diff[mask]).mean() < 3.0
    finally:
        coarse.close()


def test_gloss_follows_the_camera_and_lambert_does_not():
    light = lighting.Light((0.3, 0.0, 1.0), 0.6, 0.45, 0.05)
    face = lighting.Face(2, 0.0, 1.0, gloss=0.4, roughness_rad=(0.1, 0.1))
    matte = lighting.Face(2, 0.0, 1.0)
    shade = lighting.Lighting(light)
    xs = np.linspace(-0.1, 0.1, 201).astype(np.float32)
    P = [xs, np.zeros_like(xs), np.zeros_like(xs)]
    lx = light.unit[0]
    peaks = []
    for eye_x in (-0.03, 0.03):
        eye = np.array([eye_x, 0.0, 0.1])
        f = shade.factor(P, face, eye)
        peaks.append(xs[np.argmax(f)])
        # The highlight is where the surface mirrors the lamp towards the eye (0.1 m above it).
        assert peaks[-1] == pytest.approx(eye_x + 0.1 * lx / math.sqrt(1 - lx * lx), abs=0.004)
        assert f.max() > f.min() + 0.1
        assert np.allclose(shade.factor(P, matte, eye), light.lambert([0, 0, 1]))  # no gloss: no change
    assert peaks[1] - peaks[0] == pytest.approx(0.06, abs=0.005)  # it moved with the camera


def test_shadows_are_soft_and_widen_with_the_occluders_height():
    light = lighting.Light((0.0, 0.0, 1.0), 0.6, 0.4, 0.05)
    face = lighting.Face(2, 0.0, 1.0)
    shade = lighting.Lighting(light)
    xs = np.linspace(-0.02, 0.02, 801).astype(np.float32)
    P = [xs, np.zeros_like(xs), np.zeros_like(xs)]
    widths, penumbras = [], []
    for height in (0.02, 0.08):
        rod = lighting.Capsule(np.array([0.0, -0.1, height]), np.array([0.0, 0.1, height]), 0.003, 0.003)
        shade.set_casters([rod])
        f = shade.factor(P, face, np.array([0.0, 0.0, 0.3]))
        lit, dark = float(f.max()), float(f.min())
        assert lit == pytest.approx(1.0) and dark < lit - 0.1
        middle = f < (lit + dark) / 2
        partial = (f > dark + 0.1 * (lit - dark)) & (f < lit - 0.1 * (lit - dark))
        assert partial.any()  # a penumbra, not a hard edge
        widths.append(np.ptp(xs[middle]))
        penumbras.append(np.count_nonzero(partial) * float(xs[1] - xs[0]) / 2)  # each side
    # 10-90 % of a lamp disc of radius alpha * height sliding past an edge: 1.32 alpha * height.
    assert penumbras[0] == pytest.approx(1.32 * 0.05 * 0.02, rel=0.2)
    assert penumbras[1] > 2 * penumbras[0]
    assert widths[0] == pytest.approx(0.006, abs=0.001)  # the rod's width at the half-light line
    assert widths[1] == pytest.approx(0.006, abs=0.002)


def test_chamfer_rings_start_where_the_drawn_hole_disc_ends():
    """The textures put each chamfer at the rim of the hole's disc as drawn, which TinyRenderer
    makes RENDERED_CYLINDER_GROWTH_M wider than asked: a close look sees the disc that size."""
    w = SimWorld(SimParams(scene_style='machined', camera_fov_rad=math.radians(22), image_width=400,
                           image_height=300, camera_tilt_rad=math.radians(24)))
    try:
        hx, hy = w.params.holes()[0]
        top = w.geometry.block_top_z
        w.set_joints(w.tool_down_joints(hx, hy, top + 0.015, w.start_tip()[3] + 0.5))
        frame = w.render()
        hole = w.hole_truth()[0]
        u, v, _ = w.project(np.array([[hx - 1e-3, hy, top], [hx + 1e-3, hy, top],
                                      [hx, hy - 1e-3, top], [hx, hy + 1e-3, top]]))
        px_per_m = (math.hypot(u[1] - u[0], v[1] - v[0]) + math.hypot(u[3] - u[2], v[3] - v[2])) / 4e-3
        r, c = int(round(hole.v)), int(round(hole.u))
        dark = np.count_nonzero(frame[r - 25:r + 26, c - 25:c + 26] < 30)
        drawn = w.geometry.hole_diameter_m / 2 + scene.RENDERED_CYLINDER_GROWTH_M
        assert math.sqrt(dark / math.pi) / px_per_m == pytest.approx(drawn, rel=0.06)
    finally:
        w.close()
