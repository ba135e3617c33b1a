"""Unit tests of the whole-frame detector in noise and beside dark structures (no ROS).

Frames are synthetic.render_holes renders (dark holes at level 20 on grey 150, radius 1.0-2.0 px
as the 2 mm holes appear in the wrist camera), with Gaussian read noise and optical blur, and
dark shapes drawn in: a block's corner, a shaft's tip, an edge darker than the surface.
"""

import math

import cv2
import numpy as np
import pytest

from peg_align_vision import synthetic, tracker

HOLES = [(40.3, 50.2), (200.7, 30.1), (128.0, 200.5), (90.6, 120.4), (170.2, 150.8)]


def listed(found, u, v, within=1.0):
    return any(math.hypot(m.u - u, m.v - v) <= within for m in found)


def noisy(holes, noise, blur, rng, radius=1.3, background=150.0):
    image = synthetic.render_holes([(u, v, radius) for u, v in holes], background=background)
    image = image.astype(np.float32)
    if blur > 0:
        image = cv2.GaussianBlur(image, (0, 0), blur)
    image += rng.normal(0.0, noise, image.shape).astype(np.float32)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


@pytest.mark.parametrize('noise', [0.0, 4.0, 6.0, 8.0])
def test_every_hole_is_listed_within_a_pixel_up_to_noise_8(noise):
    rng = np.random.default_rng(int(noise) + 10)
    missed, false = 0, 0
    for _ in range(10):
        image = noisy(HOLES, noise, blur=rng.uniform(0.0, 1.0), rng=rng, radius=rng.uniform(1.1, 1.8))
        found = tracker.detect(image)
        missed += sum(not listed(found, u, v) for u, v in HOLES)
        false += sum(all(math.hypot(m.u - u, m.v - v) > 2.0 for u, v in HOLES) for m in found)
    assert missed == 0, f'{missed} of {10 * len(HOLES)} holes missed at noise {noise}'
    assert false <= 10, f'{false} false candidates in 10 frames at noise {noise}'


def test_the_corner_of_a_dark_block_and_the_tip_of_a_dark_shaft_are_not_holes():
    image = noisy([(100.3, 100.6)], 1.5, 0.5, np.random.default_rng(3)).astype(np.float32)
    corner = np.array([[30, 150], [80, 200], [80, 241], [0, 241], [0, 180]], np.int32)  # a dark block
    cv2.fillPoly(image, [corner], 60.0)
    shaft = np.array([[255, 20], [255, 34], [200, 28]], np.int32)  # a tapered peg from the border
    cv2.fillPoly(image, [shaft], 60.0)
    image = cv2.GaussianBlur(image, (0, 0), 0.7).astype(np.uint8)
    found = tracker.detect(image)
    assert listed(found, 100.3, 100.6)
    strays = [(round(m.u), round(m.v)) for m in found if not listed([m], 100.3, 100.6, 2.0)]
    assert not strays, f'listed besides the hole: {strays}'


def test_a_hole_beside_a_darker_edge_is_still_listed():
    rng = np.random.default_rng(4)
    image = noisy([(100.4, 117.0)], 3.0, 0.5, rng).astype(np.float32)
    image[121:, :] -= 50.0  # a dark region (the peg's silhouette, a block) 3 px beside the hole
    found = tracker.detect(np.clip(image, 0, 255).astype(np.uint8))
    assert listed(found, 100.4, 117.0)


def test_detection_stays_fast_in_strong_noise(monkeypatch):
    """A noisy frame gives a handful of seeds to measure, not thousands (each costs a window)."""
    measured = []
    real = tracker.measure
    monkeypatch.setattr(tracker, 'measure', lambda *a, **k: measured.append(1) or real(*a, **k))
    found = tracker.detect(noisy(HOLES, 8.0, 0.5, np.random.default_rng(6)))
    assert all(listed(found, u, v) for u, v in HOLES)
    assert len(measured) < 100, len(measured)
