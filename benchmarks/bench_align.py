"""Alignment benchmark (not a test): N randomised trials of the whole product, end to end.

Each trial draws a simulator scene: camera mount (seed: offset 30-80 mm, tilt 0-25 deg, any
roll), vertical field of view 70-90 deg, start 50-150 mm from the target hole in any direction,
target hole, image noise 0-4 grey levels and blur 0-0.6 px. It starts the graph with the
product's launcher (simulator, tracker, fitter, align server as processes over DDS), runs
`align_client --sim-target --sim-truth` (align and insert), and reads the simulator's ground
truth. With `--stop-rule both` every scene is run under the noise-aware rule (the default)
and the paper's rule.

Scenes outside the method's premise (the operator starts where the hole stays in view, as in
the paper) are drawn again and counted, not run: the start can leave the hole out of view
during the first sweep or the first step, the probe (in view: the camera tilts towards it) can
cross the hole's path in the image, and the image of the rotation axis (where the hole must end
up) must be clear of the image border.

Targets (issue 5): 100% success, median error <= 0.2 mm, max <= 0.5 mm, median positions <= 4.

    python benchmarks/bench_align.py [--trials 8] [--seed 1] [--stop-rule both] [--rtf 2]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from peg_align_control.launcher import (
    Graph,
    default_config,
    executable_path,
    interrupt_on_signals,
    load_config,
)
from peg_align_control.report import save_figure
from puma_sim import camera
from puma_sim.params import SimParams
from puma_sim.world import SimWorld

ROOT = Path(__file__).resolve().parents[1]
AXIS_MARGIN_PX = 25.0  # the tracker's window must fit around the aligned hole
VIEW_MARGIN_PX = 10.0
PROBE_MARGIN_PX = 10.0  # more than half the tracker's 15 px window


def machine() -> str:
    cpu = platform.machine()
    try:
        with open('/proc/cpuinfo') as info:
            cpu = next(line.split(':', 1)[1].strip() for line in info if line.startswith('model name'))
    except (OSError, StopIteration):
        pass
    return f'{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}'


def probe_clearance_px(world: SimWorld, hole) -> float:
    """Image distance from the hole to the probe's silhouette (negative: hidden behind it).

    The camera tilts towards the joint-6 axis, so the probe is often in view; an operator would
    not start where it crosses the hole's path, and the tracker's window must stay clear of it.
    """
    probe = world.probe
    heights = np.arange(0.0, world.probe_top_m, 0.001)  # as far up as the simulator models it
    # The tip frame's z is the tool direction (down): the probe rises along -z.
    points = (world.tip_pose() @ np.column_stack([np.zeros((len(heights), 2)), -heights,
                                                   np.ones(len(heights))]).T).T[:, :3]
    T_cam = world.camera_pose()
    u, v, front = camera.project(T_cam, world.intrinsics, points)
    depth = (points - T_cam[:3, 3]) @ T_cam[:3, 2]
    radius_px = world.intrinsics.focal_px * probe.radius_at(heights) / depth
    gaps = np.hypot(u - hole.u, v - hole.v) - radius_px
    return float(np.min(gaps[front])) if front.any() else math.inf


def feasible(params: SimParams) -> str:
    """'' when the scene can be aligned at all, else why not (evaluation-side geometry check)."""
    try:
        world = SimWorld(params)
    except ValueError as err:
        return f'invalid: {err}'
    try:
        x, y, z, theta0 = world.start_tip()
        lo, hi = params.workspace_min, params.workspace_max
        if not (lo[0] <= x <= hi[0] and lo[1] <= y <= hi[1]):
            return 'start outside the workspace'
        w, h = params.image_width, params.image_height
        axis = np.array([[x, y, world.geometry.block_top_z]])
        u, v, front = camera.project(world.camera_pose(), world.intrinsics, axis)
        if not front[0] or min(u[0], w - 1 - u[0], v[0], h - 1 - v[0]) < AXIS_MARGIN_PX:
            return 'axis image outside or at the border of the image'
        # The first sweep, then the ideal first step (straight to the hole, turned as it ends).
        hx, hy = params.holes()[params.target_hole]
        theta1 = theta0 + math.pi / 2
        poses = [(x, y, theta) for theta in theta0 + np.linspace(0, math.pi / 2, 10)]
        poses += [(x + s * (hx - x), y + s * (hy - y), theta1) for s in np.linspace(0, 1, 15)]
        for px, py, theta in poses:
            world.set_joints(world.tool_down_joints(px, py, z, theta))
            hole = world.hole_truth()[params.target_hole]
            if not hole.in_view or min(hole.u, w - 1 - hole.u, hole.v, h - 1 - hole.v) < VIEW_MARGIN_PX:
                return 'the hole leaves the image in the first sweep or step'
            if probe_clearance_px(world, hole) < PROBE_MARGIN_PX:
                return 'the probe hides the hole in the first sweep or step'
        return ''
    except ValueError as err:
        return f'unreachable: {err}'
    finally:
        world.close()


def draw_scene(rng) -> dict:
    distance, direction = rng.uniform(0.05, 0.15), rng.uniform(-math.pi, math.pi)
    return dict(seed=int(rng.integers(0, 10_000)), camera_fov_rad=math.radians(rng.uniform(70, 90)),
                start_offset_xy=[distance * math.cos(direction), distance * math.sin(direction)],
                target_hole=int(rng.integers(0, 5)), noise_sigma=float(rng.uniform(0, 4)),
                blur_sigma_px=float(rng.uniform(0, 0.6)))


def run_trial(scene: dict, rule: str, rtf: float, out: Path) -> dict:
    overrides = [f'puma_sim_node.{k}={json.dumps(v)}' for k, v in {**scene, 'real_time_factor': rtf}.items()]
    config = load_config(default_config(), overrides)
    client = executable_path('peg_align_control', 'align_client')
    wall = time.monotonic()
    with Graph(config, out / 'logs', quiet=True) as graph:
        graph.start()
        proc = subprocess.run([str(client), '--sim-target', '--sim-truth', '--stop-rule', rule,
                               '--figures', str(out / 'figures'), '--json', str(out / 'result.json')],
                              capture_output=True, text=True, timeout=600)
    (out / 'client.log').write_text(proc.stdout + proc.stderr)
    try:
        result = json.loads((out / 'result.json').read_text())
    except (OSError, ValueError):
        result = dict(outcome='CLIENT_FAILED', success=False, positions=0, probe_moves=0, sim_s=math.nan,
                      message=proc.stderr[-300:])
    result['total_wall_s'] = time.monotonic() - wall
    return result


def summary(rows, rule) -> list[str]:
    mine = [r for r in rows if r['rule'] == rule]
    ok = [r for r in mine if r.get('success') and r.get('inserted')]
    err = np.array([r.get('lateral_error_m', math.nan) * 1e3 for r in mine])
    err_ok = err[np.isfinite(err)]
    pos = np.array([r['positions'] for r in mine])
    probes = np.array([r['probe_moves'] for r in mine])
    sim = np.array([r.get('sim_s', math.nan) for r in mine])
    wall = np.array([r.get('wall_s', math.nan) for r in mine])
    rate = 100 * len(ok) / max(len(mine), 1)
    return [f'{rule}: success (aligned and inserted) {len(ok)}/{len(mine)} = {rate:.0f}%',
            f'  final lateral error: median {np.median(err_ok):.3f} mm, max {np.max(err_ok):.3f} mm',
            f'  positions: median {np.median(pos):g}, max {pos.max()}; '
            f'probe moves: median {np.median(probes):g}',
            f'  time per alignment: simulated median {np.nanmedian(sim):.1f} s, '
            f'wall median {np.nanmedian(wall):.1f} s']


def plot(rows, rules, path):
    import matplotlib.pyplot as plt

    fig, (ax, sizes) = plt.subplots(1, 2, figsize=(11, 4.5))
    trials = sorted({r['trial'] for r in rows})
    for k, rule in enumerate(rules):
        err = [next((r.get('lateral_error_m', math.nan) * 1e3 for r in rows
                     if r['trial'] == t and r['rule'] == rule), math.nan) for t in trials]
        x = np.array(trials) + (k - 0.5 * (len(rules) - 1)) * 0.38
        ax.bar(x, err, width=0.38, label=rule)
        for xi, e in zip(x, err):
            if not np.isfinite(e):
                ax.text(xi, 0.01, 'failed', rotation=90, ha='center', va='bottom', fontsize=8, color='C3')
        for r in rows:
            if r['rule'] == rule and r.get('sizes_px2'):
                sizes.semilogy(range(1, len(r['sizes_px2']) + 1), r['sizes_px2'], '.-', color=f'C{k}',
                               alpha=0.6, label=rule if r['trial'] == trials[0] else None)
    ax.axhline(0.5, color='C3', lw=0.8, ls='--', label='0.5 mm')
    ax.set_xlabel('trial')
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.set_ylabel('final lateral error (mm, simulator truth)')
    ax.set_title('Final error per trial')
    ax.legend(fontsize=8)
    sizes.axhline(1.0, color='0.4', lw=0.8, ls='--')
    sizes.xaxis.get_major_locator().set_params(integer=True)
    sizes.set_xlabel('position')
    sizes.set_ylabel('image-ellipse size S (px$^2$)')
    sizes.set_title('Sizes by position (the paper\'s Table I)')
    sizes.legend(fontsize=8)
    return save_figure(fig, path)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--trials', type=int, default=8)
    ap.add_argument('--seed', type=int, default=1)
    ap.add_argument('--stop-rule', choices=('both', 'noise-aware', 'paper'), default='both')
    ap.add_argument('--rtf', type=float, default=2.0, help='simulator real-time factor')
    ap.add_argument('--out', type=Path, default=ROOT / 'out' / 'bench_align')
    args = ap.parse_args(argv)
    interrupt_on_signals()  # Ctrl-C or SIGTERM ends the benchmark with the trial's graph stopped
    os.environ.setdefault('ROS_DOMAIN_ID', '126')
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    rules = ('noise-aware', 'paper') if args.stop_rule == 'both' else (args.stop_rule,)
    rng = np.random.default_rng(args.seed)
    print(f'bench_align: {args.trials} trials, stop rules {", ".join(rules)}, real-time factor {args.rtf:g}, '
          f'rng seed {args.seed}, ROS_DOMAIN_ID {os.environ["ROS_DOMAIN_ID"]}')
    print(f'machine: {machine()}')
    print('defaults: sweep 90 deg at 0.5 rad/s, probe 5 mm, tolerance 1 px^2, 256x242 camera at 30 Hz\n')
    skipped: dict[str, int] = {}
    rows = []
    header = (f'{"trial":>5} {"rule":<11} {"mount":>5} {"fov":>4} {"start":>6} {"hole":>4} {"noise":>5} '
              f'{"outcome":<15} {"pos":>3} {"probes":>6} {"error":>8} {"ins":>3} {"sim s":>6} {"wall s":>6}')
    print(header)
    for trial in range(args.trials):
        while True:
            scene = draw_scene(rng)
            why = feasible(SimParams(**scene))
            if not why:
                break
            skipped[why] = skipped.get(why, 0) + 1
        for rule in rules:
            r = run_trial(scene, rule, args.rtf, args.out / f'trial{trial}-{rule}')
            r.update(trial=trial, rule=rule, scene=scene)
            rows.append(r)
            err = r.get('lateral_error_m', math.nan) * 1e3
            print(f'{trial:5d} {rule:<11} {scene["seed"]:5d} {math.degrees(scene["camera_fov_rad"]):4.0f} '
                  f'{math.hypot(*scene["start_offset_xy"]) * 1e3:5.0f}m {scene["target_hole"]:4d} '
                  f'{scene["noise_sigma"]:5.1f} {r["outcome"]:<15} {r["positions"]:3d} {r["probe_moves"]:6d} '
                  f'{err:7.3f}m {"yes" if r.get("inserted") else "no":>3} {r.get("sim_s", math.nan):6.1f} '
                  f'{r.get("wall_s", math.nan):6.1f}', flush=True)
    print('\n(start: mm from the target hole; error: mm, simulator ground truth; noise: grey levels)')
    print('scenes drawn again (outside the method\'s premise, see the docstring): '
          + (', '.join(f'{n} x {why}' for why, n in skipped.items()) or 'none'))
    print()
    for rule in rules:
        print('\n'.join(summary(rows, rule)))
    (args.out / 'results.json').write_text(json.dumps(rows, indent=1))
    figure = plot(rows, rules, args.out / 'bench_align.png')
    print(f'\nfigure: {figure}; per-trial figures and logs in {args.out}')


if __name__ == '__main__':
    try:
        main()
    except KeyboardInterrupt:
        sys.exit(130)
