"""Vision benchmark (not a test): tracker cost, and the image-ellipse fit against OpenCV's.

1. Per-frame time at 256x242 of the moving-window tracker (WindowTracker.update) against
   running the whole-frame detector on every frame (tracking by detection). Target: tracker
   median <= 1 ms, >= 10 times faster than the detector.
2. On quarter-turn arcs through a tilted pinhole camera with 0.5 px noise, the centre error of
   image_ellipse.fit (which knows theta) against cv2.fitEllipse, fitEllipseDirect and
   fitEllipseAMS (which do not), as ratios of median errors. Target: >= 5 times smaller.

3. If puma_sim is importable: the tracker on frames rendered by the simulator (default render
   settings) against its projected hole truth, over a quarter turn at 0.5 rad/s and 30 Hz from
   the alignment's start pose, for a few camera-mount seeds, tracked as tracker_node tracks (frame
   times, theta, the self-mask learned from the same frames; each frame blurred over the
   preset's exposure as the arm turns); plus a linear fit of the error
   against the image position (a scale error of the render against the truth shows there).

    python benchmarks/bench_vision.py [--frames 400] [--arcs 400] [--samples 100] [--noise 0.5]
                                      [--preset realistic]
"""

import argparse
import math
import os
import platform
import time

import cv2
import numpy as np

from peg_align_vision import image_ellipse, self_mask, synthetic, tracker


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open('/proc/cpuinfo') as info:
            cpu = next(line.split(':', 1)[1].strip() for line in info if line.startswith('model name'))
    except (OSError, StopIteration):
        pass
    return (f'{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, numpy {np.__version__}, '
            f'OpenCV {cv2.__version__}')


def make_frames(n: int, rng) -> tuple[list[np.ndarray], np.ndarray]:
    """A hole moving along an ellipse (0.3 px/frame) among three others, 1.5 grey levels noise."""
    angles = np.linspace(0.0, 0.3 * n / 40.0, n)
    path = np.column_stack((128 + 40 * np.cos(angles), 121 + 30 * np.sin(angles)))
    others = [(40.0, 40.0), (210.0, 60.0), (60.0, 200.0)]
    frames = [synthetic.render_holes([(u, v, 1.3)] + [(a, b, 1.3) for a, b in others], noise_sigma=1.5,
                                     rng=rng) for u, v in path]
    return frames, path


def timed(function, frames) -> np.ndarray:
    times = []
    for image in frames:
        start = time.perf_counter()
        function(image)
        times.append(time.perf_counter() - start)
    return np.array(times) * 1e3


def bench_tracker(n_frames: int, rng) -> None:
    frames, path = make_frames(n_frames, rng)
    config = tracker.TrackerConfig()
    track = tracker.WindowTracker(config)
    track.start(frames[0], *path[0])
    errors = []

    def update(image):
        result = track.update(image)
        errors.append(result)

    tracker_ms = timed(update, frames[1:])
    detector_ms = timed(lambda image: tracker.detect(image, config), frames[1:])
    lost = sum(r.state is not tracker.TrackState.TRACKING for r in errors)
    err = [math.hypot(r.u - p[0], r.v - p[1]) for r, p in zip(errors, path[1:])
           if r.state is tracker.TrackState.TRACKING]
    print(f'\n[1] per-frame time, {frames[0].shape[1]}x{frames[0].shape[0]} mono8, {len(frames) - 1} frames, '
          f'4 holes r=1.3 px, noise 1.5 grey levels, window {config.window_px} px')
    print(f'    tracker  (WindowTracker.update): median {np.median(tracker_ms):.3f} ms, '
          f'p90 {np.percentile(tracker_ms, 90):.3f} ms, {lost} frames lost, '
          f'median error {np.median(err):.3f} px')
    print(f'    detector (detect, whole frame):  median {np.median(detector_ms):.3f} ms, '
          f'p90 {np.percentile(detector_ms, 90):.3f} ms')
    print(f'    ratio detector/tracker (medians): {np.median(detector_ms) / np.median(tracker_ms):.1f}x')


def opencv_centre(method, u, v) -> tuple[float, float]:
    (cx, cy), _, _ = method(np.column_stack((u, v)).astype(np.float32))
    return cx, cy


def bench_fit(n_arcs: int, n_samples: int, noise: float, rng) -> None:
    methods = {'fit (knows theta)': None, 'cv2.fitEllipse': cv2.fitEllipse,
               'cv2.fitEllipseDirect': cv2.fitEllipseDirect, 'cv2.fitEllipseAMS': cv2.fitEllipseAMS}
    to_conic = {name: [] for name in methods}
    to_axis = {name: [] for name in methods}
    radii = []
    for _ in range(n_arcs):
        radius_m, angle = rng.uniform(0.005, 0.03), rng.uniform(-math.pi, math.pi)
        camera = synthetic.PinholeSweep(tilt_rad=math.radians(rng.uniform(0, 15)),
                                        roll_rad=rng.uniform(-math.pi, math.pi),
                                        mount_offset_m=tuple(rng.uniform(-0.03, 0.03, 2)),
                                        feature_xy_m=(radius_m * math.cos(angle), radius_m * math.sin(angle)))
        # The true image conic's centre: a perspective image of a circle is an exact ellipse,
        # so OpenCV on the noise-free full turn recovers it.
        _, full_u, full_v = camera.arc(span_rad=2 * math.pi, n=720)
        conic = np.array(opencv_centre(cv2.fitEllipse, full_u, full_v))
        axis = np.array(camera.axis_image())
        theta, u, v = camera.arc(start_rad=rng.uniform(-math.pi, math.pi), n=n_samples, noise_px=noise,
                                 rng=rng)
        radii.append(math.hypot(*(np.array([full_u[0], full_v[0]]) - conic)))
        for name, method in methods.items():
            if method is None:
                centre = np.array(image_ellipse.fit(theta, u, v).center)
            else:
                centre = np.array(opencv_centre(method, u, v))
            to_conic[name].append(np.linalg.norm(centre - conic))
            to_axis[name].append(np.linalg.norm(centre - axis))
    print(f'\n[2] centre error on quarter-turn arcs: {n_arcs} arcs, {n_samples} samples each, '
          f'noise {noise} px per coordinate; random tilt 0-15 deg, roll, mount offset, '
          f'feature 5-30 mm off the axis '
          f'(ellipse radius median {np.median(radii):.0f} px, {np.min(radii):.0f}-{np.max(radii):.0f})')
    print(f'    {"method":24s} {"median err vs conic centre":>27s} {"ratio":>7s}   '
          f'{"median err vs axis image":>25s} {"ratio":>7s}')
    ref_c, ref_a = np.median(to_conic['fit (knows theta)']), np.median(to_axis['fit (knows theta)'])
    for name in methods:
        mc, ma = np.median(to_conic[name]), np.median(to_axis[name])
        print(f'    {name:24s} {mc:24.3f} px {mc / ref_c:6.1f}x   {ma:22.3f} px {ma / ref_a:6.1f}x')


def bench_sim(seeds, preset: str | None = None) -> None:
    try:
        from puma_sim import presets
        from puma_sim.params import SimParams
        from puma_sim.world import SimWorld
    except ImportError as err:
        print(f'\n[3] skipped: puma_sim is not importable ({err})')
        return
    settings = presets.preset_parameters(preset) if preset else {}
    print('\n[3] tracker vs puma_sim truth, quarter turn in 94 frames at 30 Hz (0.5 rad/s) from the start '
          'pose, tracked as tracker_node does (frame times, theta, the self-mask learned from the frames), '
          + (f'preset {preset}: {settings}' if preset else 'default render'))
    frame_s = 1.0 / 30.0
    rows = []
    for seed in seeds:
        world = SimWorld(SimParams(**{**settings, 'seed': seed}))
        x, y, z, theta0 = world.start_tip()
        world.set_joints(world.tool_down_joints(x, y, z, theta0), 0.0)
        image = world.render()
        width, height = image.shape[1], image.shape[0]
        mask = self_mask.SelfMask()
        mask.update(image)
        tracks = {}
        for index, hole in enumerate(world.hole_truth()):
            if hole.in_view and min(hole.u, hole.v, width - 1 - hole.u, height - 1 - hole.v) >= 10:
                tracks[index] = tracker.WindowTracker()
                tracks[index].start(image, hole.u, hole.v, 0.0, theta0)
        errors, mid_errors, occluded, lost = [], [], 0, 0
        turn_rate = (math.pi / 2) / (94 * frame_s)
        for k, theta in enumerate(theta0 + np.linspace(0.0, math.pi / 2, 95)[1:], start=1):
            world.set_joints(world.tool_down_joints(x, y, z, theta), k * frame_s)  # the exposure's blur
            image, truth = world.render(), world.hole_truth()
            # Where the holes were half-way through the exposure (the stamp is its end).
            mid_u, mid_v, _ = world.project(world.geometry.hole_centres(), world.tool_down_joints(
                x, y, z, theta - 0.5 * world.render_settings.exposure_s * turn_rate))
            mask.update(image)
            for index, track in tracks.items():
                if track.state is tracker.TrackState.LOST:
                    continue
                result = track.update(image, k * frame_s, theta, mask.mask, mask.scene_moving)
                if result.state is tracker.TrackState.OCCLUDED:
                    occluded += 1
                if result.state is tracker.TrackState.LOST:
                    lost += 1
                if result.state is not tracker.TrackState.TRACKING:
                    continue
                hole = truth[index]
                errors.append(math.hypot(result.u - hole.u, result.v - hole.v))
                mid_errors.append(math.hypot(result.u - mid_u[index], result.v - mid_v[index]))
                rows.append((hole.u - (width - 1) / 2, hole.v - (height - 1) / 2,
                             result.u - hole.u, result.v - hole.v))
        print(f'    seed {seed:2d} ({world.render_settings}): {len(tracks)} holes, {len(errors)} '
              f'measurements, {occluded} occluded frames, {lost} tracks lost (holes leaving the image), '
              f'error median {np.median(errors):.3f} px, max {np.max(errors):.3f} px; against the '
              f'mid-exposure truth median {np.median(mid_errors):.3f} px, max {np.max(mid_errors):.3f} px')
        world.close()
    data = np.array(rows)
    design = np.column_stack((data[:, 0], data[:, 1], np.ones(len(data))))
    for column, name in ((2, 'du'), (3, 'dv')):
        coef = np.linalg.lstsq(design, data[:, column], rcond=None)[0]
        before = np.sqrt(np.mean(data[:, column] ** 2))
        after = np.sqrt(np.mean((data[:, column] - design @ coef) ** 2))
        print(f'    {name} = {coef[0]:+.5f} (u - cx) {coef[1]:+.5f} (v - cy) {coef[2]:+.3f} px; rms '
              f'{before:.3f} px before, {after:.3f} after')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--frames', type=int, default=400)
    parser.add_argument('--arcs', type=int, default=400)
    parser.add_argument('--samples', type=int, default=100)
    parser.add_argument('--noise', type=float, default=0.5)
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--sim-seeds', type=int, nargs='*', default=[-1, 1, 2, 3])
    parser.add_argument('--preset', help="[3] on a simulator preset, e.g. 'realistic'")
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    cv2.setNumThreads(1)
    print(f'bench_vision: {machine()}; OpenCV threads 1; seed {args.seed}')
    bench_tracker(args.frames, rng)
    bench_fit(args.arcs, args.samples, args.noise, rng)
    bench_sim(args.sim_seeds, args.preset)


if __name__ == '__main__':
    main()
