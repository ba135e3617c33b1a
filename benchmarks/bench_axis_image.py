"""Axis-image benchmark (not a test): how far the paper's ellipse centre (C, F) and the
projective centre (axis_image.projective_centre) are from the true image of the rotation axis.

For the default camera mount and seeds 0..N-1 (those whose target hole stays in view), the
hole's true image positions over the first quarter-turn sweep at the default start pose (about
100 mm from the hole) are fitted both ways, with 0.1 px Gaussian noise per coordinate, and
compared with the projection of the axis point at the hole's height (simulator ground truth,
evaluation only). It also reports where the true axis image lies relative to the image border.

    python benchmarks/bench_axis_image.py [--seeds 20] [--noise 0.1]
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from peg_align_control.axis_image import projective_centre
from peg_align_vision import image_ellipse
from puma_sim.params import SimParams
from puma_sim.world import SimWorld

SAMPLES = 60  # a quarter turn at 0.5 rad/s and 30 Hz gives about 94 frames; fewer is harder


def measure(params: SimParams, noise_px: float, rng) -> dict | None:
    world = SimWorld(params)
    try:
        x, y, z, theta0 = world.start_tip()
        hole_z = world.geometry.hole_centres()[params.target_hole][2]
        theta = theta0 + np.linspace(0.0, math.pi / 2, SAMPLES)
        u, v = [], []
        for t in theta:
            world.set_joints(world.tool_down_joints(x, y, z, t))
            hole = world.hole_truth()[params.target_hole]
            if not hole.in_view:
                return None
            u.append(hole.u)
            v.append(hole.v)
        au, av, _ = world.project([[x, y, hole_z]])
    finally:
        world.close()
    u = np.array(u) + rng.normal(0.0, noise_px, SAMPLES)
    v = np.array(v) + rng.normal(0.0, noise_px, SAMPLES)
    fit = image_ellipse.fit(theta, u, v)
    pu, pv = projective_centre(theta, u, v)
    w, h = params.image_width, params.image_height
    return {'affine': math.hypot(fit.c - au[0], fit.f - av[0]),
            'projective': math.hypot(pu - au[0], pv - av[0]),
            'radius': math.sqrt(2.0 * fit.size_px2 / math.pi),
            'border': min(au[0], w - 1 - au[0], av[0], h - 1 - av[0])}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', type=int, default=20)
    parser.add_argument('--noise', type=float, default=0.1, help='px per coordinate')
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    rows, skipped = [], 0
    for seed in range(-1, args.seeds):
        row = measure(SimParams(seed=seed), args.noise, rng)
        if row is None:
            skipped += 1
            continue
        rows.append(row)
        print(f'seed {seed:3d}: ellipse radius {row["radius"]:6.1f} px, axis image {row["border"]:5.1f} px '
              f'from the border; centre error affine {row["affine"]:6.2f} px, '
              f'projective {row["projective"]:5.2f} px')
    print(f'\n{len(rows)} mounts (default and seeds 0..{args.seeds - 1}; {skipped} skipped: hole out of view '
          f'during the sweep), {SAMPLES} samples over a quarter turn, noise {args.noise} px')
    for key in ('affine', 'projective'):
        values = np.array([r[key] for r in rows])
        print(f'{key:10s} centre error: median {np.median(values):.2f} px, '
              f'min {values.min():.2f}, max {values.max():.2f}')


if __name__ == '__main__':
    main()
