"""Alignment benchmark (not a test): N randomised trials of the whole product, end to end.

Each trial draws a simulator scene the way a user would start one (USER_DRAWS): camera mount
(seed: offset 30-80 mm, tilt 0-25 deg, any roll), vertical field of view 60-100 deg, start
40-160 mm from the target hole in any direction, target hole, image noise 0-6 grey levels and
blur 0-1.0 px (on a preset, its own noise and blur are a floor: the realistic camera keeps its
shot noise and is never cleaner than its read noise 1.5 and blur 0.5 px). A
scene is kept when the target hole is visible and clickable in the first frame (at least
10 px inside the image and not under the peg's image) and the start is inside the workspace
and reachable; only scenes that fail one of those are drawn again, and every reason is counted.
Nothing else is screened: the hole may pass behind the peg or over the image border during the
first sweep, a probe move may reach the workspace edge, and the image of the rotation axis (the
point under the peg) may lie outside the image. For each scene the simulator's ground truth
tells which of those a user meets in it; that is printed with the scene, so that failures can
be related to causes.

Each scene runs under two loops, with the product's launcher (simulator, tracker, fitter,
align server as processes over DDS) and `align_client --sim-target --sim-truth`:

    product   the product's method, the default (docs/design.md section 1.7)
    paper     the paper's loop and stop rule: `--method paper --stop-rule paper`

Per loop: success, final error, positions, probe moves, joint-6 turn swept and the goal's
duration on the robot's clock (Align.Result.swept_angle and duration).

Targets, product loop over 50 trials: success (aligned and inserted) >= 98%, final
lateral error median <= 0.05 mm and max <= 0.2 mm, every failure listed with its cause.
Targets (motion economy), product loop, the same 50 scenes: median probe moves <= 2, median swept
angle <= pi rad, median duration <= 12 s simulated, with success and accuracy as above.

    python benchmarks/bench_align.py [--trials 50] [--seed 1] [--loops product,paper]
                                     [--rtf 2] [--only N,M] [--preset realistic] [--load N]
                                     [--rows FILE] [--resume]

Every finished trial is appended to the rows file at once (with the commit, machine, preset,
load and real-time factor it ran under); `--resume` takes the rows already there for the same
scene, loop, preset and load, so a long run stopped part-way goes on where it stopped.

`--load N` runs N busy processes (benchmarks/cpu_load.py) beside the graph for the whole
benchmark, from before the first trial to the end (also when it fails or is interrupted): a
robot's computer is never idle, and the outcomes must not depend on a spare core.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shlex
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from bench_domain import use_own_domain
from cpu_load import CpuLoad

from peg_align_bringup.launcher import (
    Graph,
    default_config,
    executable_path,
    interrupt_on_signals,
    load_config,
)
from peg_align_control.report import save_figure
from puma_sim import presets
from puma_sim.params import SimParams
from puma_sim.world import SimWorld

ROOT = Path(__file__).resolve().parents[1]
CLICK_MARGIN_PX = 10.0  # the operator's click: the target at least this far inside the image
PEG_CLEAR_PX = 3.0      # ... and its centre this far outside the peg's silhouette (the whole 2 mm disc shows)
NEAR_PX = 8.0           # "close to" the border or the peg: within about a tracker window's half-width
# The first sweep a scene's hazards are judged on ("today's first sweep" in the report): the
# default one before any planning cuts or turns it, +theta6 from the start's theta6 = 0, a quarter
# turn, with probes of 5 mm along +X and +Y.
DEFAULT_SWEEP_RAD = math.pi / 2
DEFAULT_DIRECTION = +1
PROBE_STEP_M = 0.005
SWEEP_SAMPLES = 91  # one per degree
CLIENT_TIMEOUT_S = 900
LOAD_LIMIT_S = 7 * 24 * 3600  # cpu_load's own bound; the benchmark stops it when it ends
NO_IMAGE_RETRIES = 5

LOOPS = {  # name: (align_client options, parameter overrides)
    'product': ((), ()),
    'paper': (('--method', 'paper', '--stop-rule', 'paper'), ()),
}


def machine() -> str:
    cpu = platform.machine()
    try:
        with open('/proc/cpuinfo') as info:
            cpu = next(line.split(':', 1)[1].strip() for line in info if line.startswith('model name'))
    except (OSError, StopIteration):
        pass
    return f'{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}'


# --- ground truth of a scene (evaluation only) ----------------------------------------------------

def probe_clearance_px(world: SimWorld, hole) -> float:
    """Image distance from the hole to the probe's silhouette (negative: hidden behind it)."""
    return float(probe_clearance_at(world, np.array([hole.u]), np.array([hole.v]))[0])


def probe_clearance_at(world: SimWorld, u_px: np.ndarray, v_px: np.ndarray) -> np.ndarray:
    """Image distance from each (u, v) to the probe's silhouette (negative: behind it)."""
    probe = world.probe
    heights = np.arange(0.0, world.probe_top_m, 0.001)  # as far up as the simulator models it
    # The tip frame's z is the tool direction (down): the probe rises along -z.
    points = (world.tip_pose() @ np.column_stack([np.zeros((len(heights), 2)), -heights,
                                                   np.ones(len(heights))]).T).T[:, :3]
    T_cam = world.camera_pose()
    u, v, front = world.project(points)  # through the lens, as hole.u, hole.v are
    depth = (points - T_cam[:3, 3]) @ T_cam[:3, 2]
    radius_px = world.intrinsics.focal_px * probe.radius_at(heights) / depth
    if not front.any():
        return np.full(len(u_px), math.inf)
    du = u[front] - np.asarray(u_px)[:, None]
    dv = v[front] - np.asarray(v_px)[:, None]
    gaps = np.hypot(du, dv) - radius_px[front]
    return gaps.min(axis=1)


def border_margin_px(u: float, v: float, params: SimParams) -> float:
    """How far (u, v) lies inside the image (negative: outside; -inf: behind the camera)."""
    if not (math.isfinite(u) and math.isfinite(v)):
        return -math.inf
    w, h = params.image_width, params.image_height
    return min(u + 0.5, w - 0.5 - u, v + 0.5, h - 0.5 - v)  # camera.in_image's bounds


@dataclass(frozen=True)
class UserView:
    """What a user meets in a scene, from the simulator's ground truth (px)."""

    start_border_px: float   # target hole inside the image's border at the start
    start_peg_px: float      # ... and outside the peg's silhouette
    sweep_border_px: float   # least of those over the first sweep (default direction)
    sweep_peg_px: float
    other_border_px: float   # the same over the first sweep turned the other way
    other_peg_px: float
    axis_border_px: float    # the axis image (block top under the peg) inside the image's border
    probe_leaves_workspace: bool  # a +X or +Y probe move from the start leaves the workspace

    def hazards(self) -> list[str]:
        out = []
        if self.sweep_peg_px < 0:
            out.append('the hole passes behind the peg in the first sweep')
        elif self.sweep_peg_px < NEAR_PX:
            out.append(f'the hole passes within {NEAR_PX:g} px of the peg in the first sweep')
        if self.sweep_border_px < 0:
            out.append('the hole leaves the image in the first sweep'
                       + (' (not the other way)' if self.other_border_px >= 0 else ' (either way)'))
        elif self.sweep_border_px < NEAR_PX:
            out.append(f'the hole comes within {NEAR_PX:g} px of the border in the first sweep')
        if self.axis_border_px < 0:
            out.append('the axis image is outside the image')
        elif self.axis_border_px < CLICK_MARGIN_PX:
            out.append(f'the axis image is within {CLICK_MARGIN_PX:g} px of the border')
        if self.probe_leaves_workspace:
            out.append('a probe move from the start leaves the workspace')
        return out

    def tags(self) -> str:
        """The hazards in a few letters, for the table: P behind the peg (p: near it), B over
        the border (b: near it), A axis image outside (a: near the border), W probe leaves the
        workspace."""
        def mark(value, near, big, small):
            return big if value < 0 else small if value < near else ''
        return (mark(self.sweep_peg_px, NEAR_PX, 'P', 'p') + mark(self.sweep_border_px, NEAR_PX, 'B', 'b')
                + mark(self.axis_border_px, CLICK_MARGIN_PX, 'A', 'a')
                + ('W' if self.probe_leaves_workspace else '')) or '-'


def _target_view(world: SimWorld, params: SimParams, x, y, z, theta6) -> tuple[float, float]:
    world.set_joints(world.tool_down_joints(x, y, z, theta6))
    hole = world.hole_truth()[params.target_hole]
    border = border_margin_px(hole.u, hole.v, params)
    # Out of the image, the peg cannot hide it: only the border counts there.
    return border, (probe_clearance_px(world, hole) if border >= 0 else math.inf)


def examine(params: SimParams) -> tuple[str, UserView | None]:
    """('', what a user meets) for a scene a user would start, else (why it is drawn again, None)."""
    try:
        world = SimWorld(params)
    except ValueError as err:
        return f'invalid: {err}', None
    try:
        x, y, z, theta0 = world.start_tip()
        lo, hi = params.workspace_min, params.workspace_max
        if not all(a <= c <= b for a, c, b in zip(lo, (x, y, z), hi)):
            return 'start outside the workspace', None
        try:
            start_border, start_peg = _target_view(world, params, x, y, z, theta0)
        except ValueError:
            return 'start unreachable', None
        if start_border == -math.inf or start_border < 0:
            return 'target hole not in the first frame', None
        if start_border < CLICK_MARGIN_PX:
            return f'target hole within {CLICK_MARGIN_PX:g} px of the image border', None
        if start_peg < PEG_CLEAR_PX:
            return 'target hole under the peg\'s image', None
        sweeps = []
        for direction in (DEFAULT_DIRECTION, -DEFAULT_DIRECTION):
            views = []
            for theta in theta0 + direction * np.linspace(0.0, DEFAULT_SWEEP_RAD, SWEEP_SAMPLES):
                try:
                    views.append(_target_view(world, params, x, y, z, theta))
                except ValueError:  # joint 6 at its limit: no view there
                    views.append((-math.inf, math.inf))
            sweeps.append(np.min(np.array(views), axis=0))
        world.set_joints(world.tool_down_joints(x, y, z, theta0))
        u, v, front = world.project(np.array([[x, y, world.geometry.block_top_z]]))
        axis = border_margin_px(u[0], v[0], params) if front[0] else -math.inf
        probe_out = any(not a <= c <= b for c, a, b in
                        ((x + PROBE_STEP_M, lo[0], hi[0]), (y + PROBE_STEP_M, lo[1], hi[1])))
        return '', UserView(start_border, start_peg, *map(float, sweeps[0]), *map(float, sweeps[1]),
                            float(axis), probe_out)
    finally:
        world.close()


@dataclass(frozen=True)
class Draws:
    """The ranges a benchmark draws its scenes from (uniform; the hole any of the five)."""

    fov_deg: tuple[float, float] = (60.0, 100.0)  # vertical field of view
    start_m: tuple[float, float] = (0.04, 0.16)  # start's distance from the target hole, any direction
    noise_sigma: tuple[float, float] = (0.0, 6.0)  # read noise, grey levels
    blur_sigma_px: tuple[float, float] = (0.0, 1.0)  # optical blur
    # True: a preset's own noise and blur are a floor under the draws (a camera that noisy at
    # least); False: the preset's values replace the draws.
    preset_is_floor: bool = True


USER_DRAWS = Draws()  # the cameras and starts users have: bench_align's scenes
# bench_versus's and bench_soak's scenes: their committed rows were measured on these.
VERSUS_DRAWS = Draws(fov_deg=(70.0, 90.0), start_m=(0.05, 0.15), noise_sigma=(0.0, 4.0),
                     blur_sigma_px=(0.0, 0.6), preset_is_floor=False)
CAMERA_DRAWS = ('noise_sigma', 'blur_sigma_px')


def draw_scene(rng, draws: Draws = USER_DRAWS) -> dict:
    distance, direction = rng.uniform(*draws.start_m), rng.uniform(-math.pi, math.pi)
    return dict(seed=int(rng.integers(0, 10_000)), camera_fov_rad=math.radians(rng.uniform(*draws.fov_deg)),
                start_offset_xy=[distance * math.cos(direction), distance * math.sin(direction)],
                target_hole=int(rng.integers(0, 5)), noise_sigma=float(rng.uniform(*draws.noise_sigma)),
                blur_sigma_px=float(rng.uniform(*draws.blur_sigma_px)))


def user_scene(rng, preset: dict, redrawn: dict, draws: Draws = USER_DRAWS) -> tuple[dict, UserView]:
    """The next drawn scene a user would start from, and what they meet there; every draw a user
    could not start from is counted in redrawn under examine()'s reason."""
    while True:
        scene = draw_scene(rng, draws)
        for key, value in preset.items():  # the preset's camera: a floor under the draws, or the value
            if key in scene:
                floor = draws.preset_is_floor and key in CAMERA_DRAWS
                scene[key] = max(scene[key], value) if floor else value
        why, view = examine(SimParams(**{**preset, **scene}))
        if not why:
            return scene, view
        redrawn[why] = redrawn.get(why, 0) + 1


def redrawn_summary(kept: int, redrawn: dict) -> str:
    """One line: how many scenes were drawn for the kept ones, and why the others were drawn again."""
    again = sum(redrawn.values())
    counts = sorted(redrawn.items(), key=lambda kv: -kv[1])
    return (f'scenes drawn: {kept + again}; drawn again ({again}): '
            + (', '.join(f'{n} x {why}' for why, n in counts) or 'none'))


def describe(scene: dict) -> str:
    dx, dy = scene['start_offset_xy']
    return (f'mount {scene["seed"]}, fov {math.degrees(scene["camera_fov_rad"]):.0f} deg, start '
            f'{math.hypot(dx, dy) * 1e3:.0f} mm at {math.degrees(math.atan2(dy, dx)):.0f} deg, hole '
            f'{scene["target_hole"]}, noise {scene["noise_sigma"]:.1f}, blur {scene["blur_sigma_px"]:.2f} px')


# --- one trial ------------------------------------------------------------------------------------

def run_trial(scene: dict, loop: str, rtf: float, out: Path, preset: str | None = None) -> dict:
    client_options, server_overrides = LOOPS[loop]
    overrides = [f'puma_sim_node.{k}={json.dumps(v)}' for k, v in {**scene, 'real_time_factor': rtf}.items()]
    config = load_config(default_config(), [*overrides, *server_overrides], [preset] if preset else [])
    client = executable_path('peg_align_control', 'align_client')
    (out / 'result.json').unlink(missing_ok=True)  # a result left from an earlier run is not this one's
    out.mkdir(parents=True, exist_ok=True)
    # to reproduce the trial: launcher $(cat launcher_args.txt) -- align_client --sim-target --sim-truth
    launcher_args = ([f'--preset {preset}'] if preset else []) + [f'-p {shlex.quote(o)}' for o in
                                                                  [*overrides, *server_overrides]]
    (out / 'launcher_args.txt').write_text(' '.join(launcher_args) + '\n')
    wall = time.monotonic()
    with Graph(config, out / 'logs', quiet=True) as graph:
        graph.start()
        command = [str(client), '--sim-target', '--sim-truth', *client_options,
                   '--figures', str(out / 'figures'), '--json', str(out / 'result.json')]
        for attempt in range(NO_IMAGE_RETRIES + 1):
            try:
                proc = subprocess.run(command, capture_output=True, text=True, timeout=CLIENT_TIMEOUT_S)
            except subprocess.TimeoutExpired as expired:
                # (its output may be bytes even with text=True)
                log = ''.join(d.decode(errors='replace') if isinstance(d, bytes) else d or ''
                              for d in (expired.stdout, expired.stderr))
                why = f'no result in {CLIENT_TIMEOUT_S} s'
                break
            log, why = proc.stdout + proc.stderr, proc.stderr.strip()[-300:] or f'exit code {proc.returncode}'
            # The graph's ready lines come before the tracker's first image: an operator waits
            # for the picture. align_client stops before sending a goal then; nothing moved.
            if 'no camera image' not in proc.stderr or attempt == NO_IMAGE_RETRIES:
                break
            time.sleep(2.0)
    (out / 'client.log').write_text(log)
    try:
        result = json.loads((out / 'result.json').read_text())
    except (OSError, ValueError):
        result = dict(outcome='CLIENT_FAILED', success=False, positions=0, probe_moves=0, sim_s=math.nan,
                      message=f'align_client: {why}')
    result['total_wall_s'] = time.monotonic() - wall
    return result


def succeeded(row: dict) -> bool:
    return bool(row.get('success') and row.get('inserted'))


# --- report ---------------------------------------------------------------------------------------

def _stats(values, fmt='{:g}') -> str:
    values = np.asarray([v for v in values if np.isfinite(v)], dtype=float)
    if not len(values):
        return 'none'
    return f'median {fmt.format(np.median(values))}, max {fmt.format(values.max())}'


def summary(rows: list[dict], loop: str) -> list[str]:
    mine = [r for r in rows if r['loop'] == loop]
    ok = [r for r in mine if succeeded(r)]
    rate = 100 * len(ok) / max(len(mine), 1)
    lines = [f'{loop}: success (aligned and inserted) {len(ok)}/{len(mine)} = {rate:.0f}%',
             f'  final lateral error over the {len(ok)} successes: '
             + _stats([r['lateral_error_m'] * 1e3 for r in ok], '{:.3f} mm'),
             f'  positions: {_stats([r["positions"] for r in mine])}; '
             f'probe moves: {_stats([r["probe_moves"] for r in mine])}',
             f'  joint 6 swept: {_stats([r.get("swept_angle_rad", math.nan) for r in mine], "{:.2f} rad")}; '
             f'goal duration (robot clock, accepted to result): '
             f'{_stats([r.get("duration_s", math.nan) for r in mine], "{:.1f} s")}',
             f'  time per goal at the client: simulated '
             f'{_stats([r.get("sim_s", math.nan) for r in mine], "{:.1f} s")}; '
             f'wall {_stats([r.get("wall_s", math.nan) for r in mine], "{:.1f} s")} (with the graph\'s '
             f'start and stop: {sum(r["total_wall_s"] for r in mine) / 60:.1f} min in all)']
    by_hazard: dict[str, list[bool]] = {}
    for r in mine:
        for hazard in r['hazards'] or ['none of these']:
            by_hazard.setdefault(hazard, []).append(succeeded(r))
    lines.append('  success by what the scene holds (ground truth, today\'s first sweep):')
    lines += [f'    {sum(v)}/{len(v)}  {hazard}' for hazard, v in sorted(by_hazard.items())]
    failed = [r for r in mine if not succeeded(r)]
    lines.append(f'  failures: {len(failed) or "none"}')
    for r in failed:
        cause = f'{r["outcome"]}: {r.get("message", "")}'
        if r.get('success'):  # aligned, but the peg did not go in
            cause += f' -- not inserted: {r.get("verdict", "no verdict")}'
        lines.append(f'    trial {r["trial"]} ({describe(r["scene"])}): {cause}')
        lines.append(f'      the scene: {"; ".join(r["hazards"]) or "none of the known hazards"}')
    return lines


def plot(rows, loops, path):
    import matplotlib.pyplot as plt

    fig, (ax, sizes) = plt.subplots(1, 2, figsize=(13, 4.8), gridspec_kw=dict(width_ratios=(2, 1)))
    trials = sorted({r['trial'] for r in rows})
    width = 0.8 / len(loops)
    for t in trials:
        if next(r for r in rows if r['trial'] == t)['hazards']:
            ax.axvspan(t - 0.5, t + 0.5, color='C1', alpha=0.12, lw=0)
    for k, loop in enumerate(loops):
        mine = {r['trial']: r for r in rows if r['loop'] == loop}
        x = np.array(trials) + (k - 0.5 * (len(loops) - 1)) * width
        # Successes only: a failure's error is where it stopped, often the whole start distance.
        err = [mine[t]['lateral_error_m'] * 1e3 if t in mine and succeeded(mine[t]) else math.nan
               for t in trials]
        ax.bar(x, err, width=width, label=f'{loop} (aligned and inserted)', color=f'C{k}')
        for xi, t in zip(x, trials):
            if t in mine and not succeeded(mine[t]):
                ax.text(xi, 0.003, mine[t]['outcome'], rotation=90, ha='center', va='bottom', fontsize=7,
                        color=f'C{k}', fontweight='bold')
        for r in mine.values():
            if r.get('sizes_px2'):
                sizes.semilogy(range(1, len(r['sizes_px2']) + 1), r['sizes_px2'], '.-', color=f'C{k}',
                               alpha=0.5, label=loop if r['trial'] == trials[0] else None)
    ax.axhline(0.2, color='C3', lw=0.8, ls='--', label='0.2 mm (target max)')
    ax.set_ylim(0, max([0.3] + [1.1e3 * r['lateral_error_m'] for r in rows if succeeded(r)]))
    ax.axvspan(math.nan, math.nan, color='C1', alpha=0.12, label='scene with a hazard (ground truth)')
    ax.set_xlabel('trial')
    ax.set_xlim(min(trials) - 0.6, max(trials) + 0.6)
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.set_ylabel('final lateral error (mm, simulator truth)')
    ax.set_title('Final error per trial (failures: their outcome)')
    ax.legend(fontsize=8)
    sizes.axhline(1.0, color='0.4', lw=0.8, ls='--')
    sizes.xaxis.get_major_locator().set_params(integer=True)
    sizes.set_xlabel('position')
    sizes.set_ylabel('image-ellipse size S (px$^2$)')
    sizes.set_title('Sizes by position (the paper\'s Table I)')
    sizes.legend(fontsize=8)
    return save_figure(fig, path)


def _loops(text: str) -> tuple[str, ...]:
    names = tuple(t.strip() for t in text.split(',') if t.strip())
    unknown = [n for n in names if n not in LOOPS]
    if unknown or not names:
        raise argparse.ArgumentTypeError(f'unknown loop(s) {unknown or text!r}: choose from '
                                         f'{", ".join(LOOPS)}')
    return names


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--trials', type=int, default=50)
    ap.add_argument('--seed', type=int, default=1, help='seed of the scene draws')
    ap.add_argument('--loops', type=_loops, default=tuple(LOOPS), metavar=','.join(LOOPS),
                    help='the loops to run, comma-separated (default: all)')
    ap.add_argument('--rtf', type=float, default=2.0, help='simulator real-time factor')
    ap.add_argument('--out', type=Path, default=ROOT / 'out' / 'bench_align')
    ap.add_argument('--preset', help="a simulator preset over the scenes, e.g. 'realistic'")
    ap.add_argument('--only', type=lambda s: {int(t) for t in s.split(',')}, default=None, metavar='N,M',
                    help='run only these trials (the scenes are drawn as in the full run: to reproduce one)')
    ap.add_argument('--load', type=int, default=0, metavar='N',
                    help='run N busy processes (cpu_load.py) beside the graph for the whole benchmark')
    ap.add_argument('--rows', type=Path, default=None,
                    help='the rows file (JSON lines, one per finished trial; default OUT/rows.jsonl)')
    ap.add_argument('--resume', action='store_true',
                    help='take the trials already in the rows file (same scene, loop, preset and load) '
                         'instead of running them again')
    args = ap.parse_args(argv)
    args.rows = args.rows or args.out / 'rows.jsonl'
    if args.load < 0:
        ap.error('--load must be >= 0')
    interrupt_on_signals()  # Ctrl-C or SIGTERM ends the benchmark with the trial's graph stopped
    use_own_domain()  # (not a fixed default: two benchmarks at once must not share one)
    loops = args.loops
    rng = np.random.default_rng(args.seed)
    preset = presets.preset_parameters(args.preset) if args.preset else {}
    started = time.monotonic()
    import pybullet  # noqa: F401  (it prints its build time when imported: before the table, not in it)

    # The load runs until the benchmark ends, however it ends (the block stops it).
    with CpuLoad(args.load, seconds=LOAD_LIMIT_S) as load:
        run(args, loops, rng, preset, started, load)


def _commit() -> str:
    try:
        return subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], cwd=ROOT, capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return 'unknown'


def _done_rows(path: Path, preset: str | None, load: int) -> dict:
    """The rows already measured under these conditions, by (trial, loop, scene)."""
    done = {}
    if not path.exists():
        return done
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        try:
            row = json.loads(line)
        except ValueError:
            print(f'{path}:{number}: not a JSON row (an interrupted write?): left out', file=sys.stderr)
            continue
        if row.get('preset') == preset and row.get('load', 0) == load:
            done[(row['trial'], row['loop'], json.dumps(row['scene'], sort_keys=True))] = row
    return done


def _append_row(path: Path, row: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    cut = path.exists() and path.stat().st_size > 0 and not path.read_bytes().endswith(b'\n')
    with path.open('a') as rows:
        rows.write(('\n' if cut else '') + json.dumps(row) + '\n')  # after a line a stop cut short
        rows.flush()
        os.fsync(rows.fileno())


def run(args, loops, rng, preset, started, load):
    print(f'bench_align: {args.trials} trials, loops {", ".join(loops)}, real-time factor {args.rtf:g}, '
          f'rng seed {args.seed}, ROS_DOMAIN_ID {os.environ["ROS_DOMAIN_ID"]}, {load.describe()}')
    print(f'machine: {machine()}')
    print(f'simulator preset: {args.preset}: ' + ', '.join(f'{k} {v}' for k, v in preset.items())
          + ' (over the scene draws)' if args.preset else 'simulator preset: none (the plain scene)')
    print('goal defaults: sweep 90 deg at 0.5 rad/s, probe 5 mm, tolerance 1 px^2, 256x242 camera at 30 Hz')
    print(f'kept: every scene whose target hole is >= {CLICK_MARGIN_PX:g} px inside the first frame and '
          f'>= {PEG_CLEAR_PX:g} px outside the peg\'s image, with the start in the workspace\n')
    redrawn: dict[str, int] = {}
    rows = []
    print(f'{"trial":>5} {"loop":<8} {"mount":>5} {"fov":>4} {"start":>6} {"hole":>4} {"noise":>5} '
          f'{"meets":>5} {"outcome":<18} {"pos":>3} {"probes":>6} {"swept":>6} {"error":>8} {"ins":>3} '
          f'{"goal s":>6} {"wall s":>6}')
    done = _done_rows(args.rows, args.preset, args.load) if args.resume else {}
    conditions = dict(preset=args.preset, load=args.load, rtf=args.rtf, commit=_commit(), machine=machine())
    for trial in range(args.trials):
        scene, view = user_scene(rng, preset, redrawn)
        if args.only is not None and trial not in args.only:
            continue
        for loop in loops:
            r = done.get((trial, loop, json.dumps(scene, sort_keys=True)))
            if r is None:
                r = run_trial(scene, loop, args.rtf, args.out / f'trial{trial}-{loop}', args.preset)
                r.update(trial=trial, loop=loop, scene=scene, hazards=view.hazards(), tags=view.tags(),
                         view=view.__dict__, **conditions)
                _append_row(args.rows, r)
            rows.append(r)
            err = r.get('lateral_error_m', math.nan) * 1e3
            print(f'{trial:5d} {loop:<8} {scene["seed"]:5d} {math.degrees(scene["camera_fov_rad"]):4.0f} '
                  f'{math.hypot(*scene["start_offset_xy"]) * 1e3:5.0f}m {scene["target_hole"]:4d} '
                  f'{scene["noise_sigma"]:5.1f} {r["tags"]:>5} {r["outcome"]:<18} {r["positions"]:3d} '
                  f'{r["probe_moves"]:6d} {r.get("swept_angle_rad", math.nan):6.2f} {err:7.3f}m '
                  f'{"yes" if r.get("inserted") else "no":>3} {r.get("duration_s", math.nan):6.1f} '
                  f'{r.get("wall_s", math.nan):6.1f}  {r.get("commit", "")}', flush=True)
    print('\n(start: mm from the target hole; swept: rad of joint 6; goal s: the goal\'s duration on the '
          'robot\'s clock;')
    print(' error: mm, simulator ground truth; noise: grey levels;')
    print(' meets, from ground truth, with today\'s first sweep (+theta6, 90 deg): P the hole passes behind '
          f'the peg (p: within {NEAR_PX:g} px of it),')
    print(f' B it leaves the image (b: within {NEAR_PX:g} px of the border), A the axis image is outside the '
          f'image (a: within {CLICK_MARGIN_PX:g} px of the border), W a +X/+Y probe leaves the workspace)')
    print(redrawn_summary(args.trials, redrawn))
    print('\nwhat a user meets in each scene (ground truth, today\'s first sweep):')
    for r in rows:
        if r['loop'] == loops[0]:
            print(f'  trial {r["trial"]} ({describe(r["scene"])}): {"; ".join(r["hazards"]) or "-"}')
    print()
    for loop in loops:
        print('\n'.join(summary(rows, loop)) + '\n')
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / 'results.json').write_text(json.dumps(rows, indent=1))
    figure = plot(rows, loops, args.out / 'bench_align.png')
    print(f'figure: {figure}; per-trial figures and logs in {args.out}; '
          f'{(time.monotonic() - started) / 60:.1f} min in all')


if __name__ == '__main__':
    try:
        main()
    except KeyboardInterrupt:
        sys.exit(130)
