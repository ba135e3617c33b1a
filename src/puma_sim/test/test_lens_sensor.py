"""Lens and sensor without ROS (lens.py, sensor.py, camera.render_frame): distortion against
OpenCV's model and the rendered holes, the refusal of a lens that folds, bit-identity when every
effect is off, vignetting, brightness-dependent noise, and motion blur against the image motion."""

import math
from dataclasses import replace

import cv2
import numpy as np
import pytest

from puma_sim import camera, lens
from puma_sim.params import SimParams
from puma_sim.world import SimWorld

# The realistic preset's lens (config/realistic.yaml).
LENS = dict(distortion_k1=-0.2, distortion_k2=0.03, distortion_p1=0.001, distortion_p2=-0.0008)
DT = 1.0 / 120.0  # the node's simulation step


def dark_blob(image, u, v, half=6):
    """Intensity-weighted centroid (u, v) and 2x2 covariance (px^2) of the dark blob near (u, v)."""
    r0, c0 = int(round(v)) - half, int(round(u)) - half
    win = image[r0:r0 + 2 * half + 1, c0:c0 + 2 * half + 1].astype(float)
    background = np.median(np.concatenate([win[0], win[-1], win[:, 0], win[:, -1]]))
    weight = np.clip(background - win, 0, None)
    assert weight.sum() > 0, f'no dark blob near ({u:.1f}, {v:.1f})'
    rows, cols = np.mgrid[0:2 * half + 1, 0:2 * half + 1]
    cu, cv = (weight * cols).sum() / weight.sum(), (weight * rows).sum() / weight.sum()
    du, dv = cols - cu, rows - cv
    cov = np.array([[(weight * du * du).sum(), (weight * du * dv).sum()],
                    [(weight * du * dv).sum(), (weight * dv * dv).sum()]]) / weight.sum()
    return np.array([c0 + cu, r0 + cv]), cov


def inner_holes(world, margin=10):
    W, H = world.intrinsics.width, world.intrinsics.height
    return [(i, h) for i, h in enumerate(world.hole_truth())
            if h.in_view and margin < h.u < W - 1 - margin and margin < h.v < H - 1 - margin]


@pytest.fixture(scope='module')
def plain():
    w = SimWorld(SimParams())
    yield w
    w.close()


# --- the distortion model -----------------------------------------------------------------

def test_distortion_is_opencvs_model_and_inverts_exactly():
    intr = camera.Intrinsics.from_fov(256, 242, math.radians(84.0))
    d = lens.Distortion(LENS['distortion_k1'], LENS['distortion_k2'], LENS['distortion_p1'],
                        LENS['distortion_p2'])
    rng = np.random.default_rng(0)
    u, v = rng.uniform(-0.5, 255.5, 500), rng.uniform(-0.5, 241.5, 500)
    u[:4], v[:4] = [-0.5, 255.5, -0.5, 255.5], [-0.5, -0.5, 241.5, 241.5]  # the corners
    pu, pv = lens.undistort_pixels(intr, d, u, v)
    assert np.all(np.isfinite(pu)) and np.all(np.isfinite(pv))
    K = camera.camera_matrix(intr, (0, 0, 256, 242))
    rays = np.column_stack([(pu - K[0, 2]) / K[0, 0], (pv - K[1, 2]) / K[1, 1], np.ones_like(pu)])
    uv, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), K, np.array([d.k1, d.k2, d.p1, d.p2]))
    assert np.abs(uv.reshape(-1, 2) - np.column_stack([u, v])).max() < 1e-6
    # Barrel distortion: the corners come from far outside the pinhole image.
    assert pu[0] < -40 and pv[0] < -40 and pu[3] > 295 and pv[3] > 280


def test_a_lens_that_folds_inside_the_image_is_refused_with_the_k2_it_needs():
    problems = SimParams(distortion_k1=-0.2).problems()
    assert len(problems) == 1 and 'turn back before the image corner' in problems[0]
    needed = float(problems[0].split('distortion_k2 >= ')[1].split()[0])
    assert 0.0 < needed < 0.03
    assert SimParams(distortion_k1=-0.2, distortion_k2=needed).problems() == []
    assert SimParams(**LENS).problems() == []
    # Fine at a narrower field of view, where the corner is nearer the axis.
    assert SimParams(distortion_k1=-0.2, camera_fov_rad=math.radians(60.0)).problems() == []


def test_bad_lens_and_sensor_values_are_explained():
    for name, value in (('distortion_p1', 0.2), ('vignetting', 1.0), ('shot_noise_gain', -0.1),
                        ('exposure_s', 0.5), ('distortion_k2', math.nan)):
        problems = SimParams(**{name: value}).problems()
        assert any(name in p for p in problems), (name, problems)
    assert any('frame period' in p for p in SimParams(exposure_s=0.04).problems())


# --- every effect off: the pinhole frames, bit for bit ------------------------------------

def pinhole_reference(world, rng=None, noise_sigma=0.0):
    """The pinhole frame, rendered directly (no lens, no blur): full frame, hole windows, noise."""
    s, intr, T, look = world.render_settings, world.intrinsics, world.camera_pose(), world.bodies.look
    full = (0, 0, intr.width, intr.height)
    image = camera.render_grey(world._pb, world.client, T, intr, full, s.full_ss, look=look)
    u, v, front = camera.project(T, intr, world.geometry.hole_centres())
    for c0, r0, w, h in camera.hole_windows(u[front], v[front], full, s.window_px):
        image[r0:r0 + h, c0:c0 + w] = camera.render_grey(world._pb, world.client, T, intr, (c0, r0, w, h),
                                                         s.window_ss, look=look)
    if noise_sigma:
        image = image + rng.normal(0.0, noise_sigma, image.shape).astype(np.float32)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def test_with_every_effect_off_the_frame_is_the_pinhole_rendering(plain):
    x, y, z, theta = plain.start_tip()
    plain.set_joints(plain.tool_down_joints(x, y, z, theta + 0.4))
    assert np.array_equal(plain.render(), pinhole_reference(plain))
    # Read noise alone draws the same random numbers as the pinhole reference (rng.normal).
    saved, saved_rng = plain.render_settings, plain._rng
    try:
        plain.render_settings = replace(saved, noise_sigma=2.0)
        plain._rng = np.random.default_rng(7)
        noisy = plain.render()
        assert np.array_equal(noisy, pinhole_reference(plain, np.random.default_rng(7), 2.0))
        # An exposure with the arm still (or jumped, with no time) is a sharp frame.
        plain.render_settings = replace(saved, exposure_s=0.01)
        plain.set_joints(plain.q, 1.0)
        plain.set_joints(plain.q, 1.0 + DT)
        assert np.array_equal(plain.render(), pinhole_reference(plain))
        plain.set_joints(plain.tool_down_joints(x, y, z, theta + 0.5))
        assert np.array_equal(plain.render(), pinhole_reference(plain))
    finally:
        plain.render_settings, plain._rng = saved, saved_rng


# --- the truth goes through the lens -----------------------------------------------------

def test_rendered_holes_sit_at_the_distorted_truth(plain):
    bent = SimWorld(SimParams(**LENS))
    try:
        x, y, z, theta = bent.start_tip()
        moved, err, vs_pinhole = [], [], []
        for turn in np.linspace(0.0, 1.5, 4):
            q = bent.tool_down_joints(x, y, z, theta + turn)
            bent.set_joints(q)
            plain.set_joints(q)
            image, flat = bent.render(), plain.render()
            flat_truth = plain.hole_truth()
            for i, hole in inner_holes(bent):
                centroid, _ = dark_blob(image, hole.u, hole.v)
                err.append(centroid - (hole.u, hole.v))
                moved.append(math.hypot(hole.u - flat_truth[i].u, hole.v - flat_truth[i].v))
                if flat_truth[i].in_view and 8 < flat_truth[i].u < 247 and 8 < flat_truth[i].v < 233:
                    # The same pinhole blob, bent by the lens model, against the one the frame shows.
                    flat_centroid, _ = dark_blob(flat, flat_truth[i].u, flat_truth[i].v)
                    expected = lens.distort_pixels(bent.intrinsics, bent.render_settings.distortion,
                                                   *flat_centroid)
                    vs_pinhole.append(centroid - np.array(expected, dtype=float))
        err, vs_pinhole = np.array(err), np.array(vs_pinhole)
        assert len(err) >= 10 and max(moved) > 5.0  # the lens moves the holes by pixels
        assert np.abs(err.mean(axis=0)).max() < 0.1 and np.abs(err).max() < 0.5
        assert len(vs_pinhole) >= 8 and np.abs(vs_pinhole).max() < 0.05
    finally:
        bent.close()


# --- vignetting and noise -----------------------------------------------------------------

def test_vignetting_darkens_the_corners_by_the_fraction_asked(plain):
    plain.set_joints(plain.start_joints())
    saved = plain.render_settings
    try:
        bright = plain.render().astype(float)
        plain.render_settings = replace(saved, vignetting=0.3)
        dim = plain.render().astype(float)
    finally:
        plain.render_settings = saved
    ratio = dim / np.maximum(bright, 1.0)
    H, W = ratio.shape
    for r, c in ((0, 0), (0, W - 1), (H - 1, 0), (H - 1, W - 1)):
        assert ratio[r, c] == pytest.approx(0.7, abs=0.01), (r, c, bright[r, c])
    assert ratio[H // 2, W // 2] == pytest.approx(1.0, abs=0.01)
    edge = ratio[H // 2, W - 1]  # falls off with the distance from the centre
    assert 0.7 < edge < 1.0


def test_noise_variance_grows_with_brightness(plain):
    plain.set_joints(plain.start_joints())
    saved, saved_rng = plain.render_settings, plain._rng
    read, gain = 1.5, 0.5
    try:
        clean = plain.render().astype(float)
        plain._rng = np.random.default_rng(3)
        plain.render_settings = replace(saved, noise_sigma=read, shot_noise_gain=gain)
        noise = plain.render().astype(float) - clean
        plain.render_settings = replace(saved, noise_sigma=read)
        read_only = plain.render().astype(float) - clean
    finally:
        plain.render_settings, plain._rng = saved, saved_rng
    levels = np.unique(clean)
    counts = np.array([(clean == g).sum() for g in levels])
    levels = levels[(counts > 1000) & (levels > 20) & (levels < 230)]
    assert levels.max() - levels.min() > 50  # the block and the background at least
    for g in levels:
        expected = read ** 2 + gain * g + 1 / 12  # (+ rounding to whole grey levels)
        assert noise[clean == g].var() == pytest.approx(expected, rel=0.15), g
        assert read_only[clean == g].var() == pytest.approx(read ** 2 + 1 / 12, rel=0.15), g


# --- motion blur --------------------------------------------------------------------------

def turning(world, rate, steps=12):
    """Timed joint-6 turn at `rate` rad/s, as the node steps it: ends at the last step's time."""
    x, y, z, theta = world.start_tip()
    for k in range(steps + 1):
        world.set_joints(world.tool_down_joints(x, y, z, theta + rate * k * DT), k * DT)
    return lambda t: world.tool_down_joints(x, y, z, theta + rate * t), steps * DT


def test_motion_blur_is_the_image_motion_during_the_exposure():
    exposure = 0.01
    world = SimWorld(SimParams(exposure_s=exposure))
    try:
        for rate in (0.5, 2.0):
            joints_at, t_end = turning(world, rate)
            blurred = world.render()
            end = world.hole_truth()
            world.set_joints(joints_at(t_end - exposure))
            start = world.hole_truth()
            world.set_joints(joints_at(t_end))
            sharp = world.render()
            lengths = []
            for i, hole in inner_holes(world):
                motion = np.subtract((end[i].u, end[i].v), (start[i].u, start[i].v))
                length = float(np.hypot(*motion))
                along = motion / length
                across = np.array([-along[1], along[0]])
                c_sharp, cov_sharp = dark_blob(sharp, hole.u, hole.v)
                c_blur, cov_blur = dark_blob(blurred, hole.u, hole.v)
                # A box blur of length L: the centroid lags by L / 2 (it is where the hole was
                # at mid-exposure) and the spread along the motion grows by L^2 / 12.
                assert (c_sharp - c_blur) @ along == pytest.approx(length / 2, abs=0.04), (rate, i)
                assert abs((c_sharp - c_blur) @ across) < 0.04
                if rate == 2.0:
                    assert along @ (cov_blur - cov_sharp) @ along == pytest.approx(length ** 2 / 12, rel=0.3)
                    assert abs(across @ (cov_blur - cov_sharp) @ across) < 0.05
                lengths.append(length)
            assert len(lengths) >= 3
            assert 0.2 < min(lengths) * 0.5 / rate and max(lengths) * 0.5 / rate < 1.0  # px at 0.5 rad/s
    finally:
        world.close()


def test_motion_blur_matches_frames_rendered_through_the_exposure_and_spares_the_peg():
    exposure, rate = 0.01, 1.0
    world = SimWorld(SimParams(exposure_s=exposure, **LENS))
    try:
        joints_at, t_end = turning(world, rate)
        blurred = world.render()
        holes = inner_holes(world)
        n = 16  # the exposure's integral, rendered: mean of sharp frames through it
        mean = np.zeros(blurred.shape)
        for k in range(n):
            world.set_joints(joints_at(t_end - exposure * (1 - (k + 0.5) / n)))
            mean += world.render() / n
        for _, hole in holes:
            c_blur, _ = dark_blob(blurred, hole.u, hole.v)
            c_mean, _ = dark_blob(mean, hole.u, hole.v)
            assert np.abs(c_blur - c_mean).max() < 0.03
        world.set_joints(joints_at(t_end))
        sharp = world.render()
        # The peg moves with the camera: well inside its silhouette the frame is as sharp.
        # (the lens bends the silhouette: the pinhole canvas's coverage through the lens)
        warp = lens.lens_warp(world.intrinsics, world.render_settings.distortion)
        _, probe = camera.render_grey(world._pb, world.client, world.camera_pose(), world.intrinsics,
                                      warp.canvas, 1, coverage_of=world.bodies.probe_visual)
        inside = cv2.erode((warp.apply(probe) > 0.999).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
        assert inside.sum() > 200
        assert np.abs(blurred[inside].astype(int) - sharp[inside]).max() <= 1
        assert np.abs(blurred.astype(int) - sharp).max() > 20  # and the scene is not
    finally:
        world.close()
