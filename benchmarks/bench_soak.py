"""Soak (not a test): one graph, many consecutive goals, each from a new start; memory per node.

One camera mount and scene look are drawn (as bench_align draws them); then, goal after goal,
a target hole and a start 50-150 mm from it in any direction are drawn, the robot is moved
there through /puma/move_to (lifted out of the last hole first), and `align_client --pixel`
clicks the hole where the simulator shows it. A start is used only if the hole is clickable
there (bench_align.examine: >= 10 px inside the first frame, clear of the peg's image, start in
the workspace); every other draw is counted and drawn again. Each node's resident memory
(VmRSS) is read before the first goal, after goal 5 and after the last.

Targets: every goal from a clickable start aligns and inserts; memory growth under 5%
per node from goal 5 to the last.

    python benchmarks/bench_soak.py [--goals 30] [--seed 7] [--rtf 2] [--out out/soak]
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from bench_align import CLIENT_TIMEOUT_S, VERSUS_DRAWS, describe, examine, machine, user_scene
from bench_domain import use_own_domain
from bench_versus import RETURN_SPEED, Cell

from peg_align_bringup import launcher
from puma_sim.params import SimParams
from puma_sim.world import SimWorld

ROOT = Path(__file__).resolve().parents[1]
MEMORY_FROM_GOAL = 5  # growth is measured from after this goal (start-up and first-goal caches before)
GROWTH_TARGET = 0.05
DRAWS_PER_GOAL = 200


def rss_kib(pid: int) -> int:
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1])
    raise RuntimeError(f'no VmRSS for pid {pid}')


def memory(graph: launcher.Graph) -> dict[str, int]:
    return {run.spec.name: rss_kib(run.proc.pid) for run in graph.runs}


def draw_start(rng, scene: dict, counts: dict) -> tuple[dict, SimParams]:
    """A target hole and a start a user could align from (clickable), on the scene's mount."""
    for _ in range(DRAWS_PER_GOAL):
        distance, direction = rng.uniform(0.05, 0.15), rng.uniform(-math.pi, math.pi)
        goal = dict(target_hole=int(rng.integers(0, 5)),
                    start_offset_xy=[distance * math.cos(direction), distance * math.sin(direction)])
        params = SimParams(**{**scene, **goal})
        why, _view = examine(params)
        if not why:
            return goal, params
        counts[why] = counts.get(why, 0) + 1
    raise RuntimeError(f'no clickable start in {DRAWS_PER_GOAL} draws: {counts}')


def run_goal(cell: Cell, params: SimParams, out: Path) -> dict:
    world = SimWorld(params)
    try:
        x, y, z, theta = world.start_tip()
    finally:
        world.close()
    here = cell.truth().peg_tip.position
    cell.move(here.x, here.y, z, cell.theta6, *RETURN_SPEED)  # out of the last hole first
    cell.move(x, y, z, theta, *RETURN_SPEED)
    hole = cell.truth(params.target_hole).holes[params.target_hole]
    result_file = out / 'result.json'
    result_file.unlink(missing_ok=True)
    command = [str(launcher.executable_path('peg_align_control', 'align_client')), '--pixel', f'{hole.u:.3f}',
               f'{hole.v:.3f}', '--figures', str(out / 'figures'), '--json', str(result_file)]
    out.mkdir(parents=True, exist_ok=True)
    try:
        proc = subprocess.run(command, capture_output=True, text=True, timeout=CLIENT_TIMEOUT_S)
        (out / 'client.log').write_text(proc.stdout + proc.stderr)
        row = json.loads(result_file.read_text())
    except (subprocess.TimeoutExpired, OSError, ValueError) as err:
        row = dict(outcome='CLIENT_FAILED', success=False, message=f'align_client: {err}', sim_s=math.nan)
    truth = cell.truth(params.target_hole)
    row.update(lateral_error_m=truth.lateral_error, inserted=bool(truth.inserted), verdict=truth.verdict)
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--goals', type=int, default=30)
    ap.add_argument('--seed', type=int, default=7)
    ap.add_argument('--rtf', type=float, default=2.0, help='simulator real-time factor')
    ap.add_argument('--out', type=Path, default=ROOT / 'out' / 'soak')
    args = ap.parse_args(argv)
    if args.goals <= MEMORY_FROM_GOAL:
        ap.error(f'--goals must be more than {MEMORY_FROM_GOAL}')
    rng = np.random.default_rng(args.seed)
    # The mount and look of the one graph: its default start clickable.
    scene, _ = user_scene(rng, {}, {}, VERSUS_DRAWS)
    scene_look = {k: scene[k] for k in ('seed', 'camera_fov_rad', 'noise_sigma', 'blur_sigma_px')}
    print(f'bench_soak: {args.goals} goals on one graph, real-time factor {args.rtf:g}, '
          f'rng seed {args.seed}')
    print(f'machine: {machine()}')
    given = ' '.join(sys.argv[1:] if argv is None else argv)
    print(f'command: python benchmarks/{Path(__file__).name} {given}')
    print(f'scene: {describe(scene)} (mount and look for every goal; hole and start drawn per goal)')
    launcher.interrupt_on_signals()
    print(f'ROS_DOMAIN_ID {use_own_domain()}')
    args.out.mkdir(parents=True, exist_ok=True)
    sim = {**scene, 'real_time_factor': args.rtf}
    overrides = [f'puma_sim_node.{k}={json.dumps(v)}' for k, v in sim.items()]
    config = launcher.load_config(launcher.default_config(), overrides)
    rows, redrawn, mem = [], {}, {}
    began = time.monotonic()
    with launcher.Graph(config, args.out / 'logs', quiet=True) as graph:
        graph.start()
        cell = Cell()
        try:
            cell.wait_ready()
            mem['start'] = memory(graph)
            for k in range(1, args.goals + 1):
                goal, params = draw_start(rng, {**scene_look, 'seed': scene['seed']}, redrawn)
                row = {**goal, **run_goal(cell, params, args.out / f'goal{k}')}
                rows.append(row)
                ok = row.get('success') and row['inserted']
                dx, dy = goal['start_offset_xy']
                start = f'{math.hypot(dx, dy) * 1e3:3.0f} mm at {math.degrees(math.atan2(dy, dx)):4.0f} deg'
                print(f'goal {k:3d}: hole {goal["target_hole"]}, start {start}: {row["outcome"]:<16} '
                      f'error {row["lateral_error_m"] * 1e3:7.3f} mm  '
                      f'ins {"yes" if row["inserted"] else "no "} '
                      f'{row.get("sim_s", math.nan):5.1f} s sim' + ('' if ok else f'  ({row["message"]})'),
                      flush=True)
                (args.out / 'rows.jsonl').open('a').write(json.dumps(row) + '\n')
                graph.check_alive()
                if k == MEMORY_FROM_GOAL:
                    mem[f'goal {k}'] = memory(graph)
            mem['end'] = memory(graph)
            restarted = {run.spec.name: run.restarted for run in graph.runs}
        finally:
            cell.close()
    report(rows, redrawn, mem, restarted, time.monotonic() - began)


def report(rows, redrawn, mem, restarted, wall_s):
    ok = [r for r in rows if r.get('success') and r['inserted']]
    errors = np.array([r['lateral_error_m'] for r in ok]) * 1e3
    print(f'\nsuccess (aligned and inserted): {len(ok)}/{len(rows)} = {100 * len(ok) / len(rows):.0f}%')
    if len(ok):
        print(f'final lateral error over the successes: median {np.median(errors):.3f} mm, '
              f'max {errors.max():.3f} mm')
    sim = [r['sim_s'] for r in rows if math.isfinite(r.get('sim_s', math.nan))]
    if sim:
        print(f'simulated time per goal: median {np.median(sim):.1f} s, max {max(sim):.1f} s')
    again = ', '.join(f'{n} x {why}' for why, n in sorted(redrawn.items())) or 'none'
    print(f'starts drawn again (not clickable): {again}')
    for k, r in enumerate(rows, 1):
        if not (r.get('success') and r['inserted']):
            print(f'  failure: goal {k}: {r["outcome"]}: {r["message"]}; {r["verdict"]}')
    first, last = f'goal {MEMORY_FROM_GOAL}', 'end'
    print(f'\nresident memory (VmRSS, MiB): start, after goal {MEMORY_FROM_GOAL}, end; growth from goal '
          f'{MEMORY_FROM_GOAL} to the end (target < {GROWTH_TARGET:.0%})')
    for name in mem['start']:
        growth = mem[last][name] / mem[first][name] - 1
        verdict = 'met' if growth < GROWTH_TARGET else 'NOT met'
        if restarted[name]:  # the launcher respawned it: another process, not comparable
            verdict = f'restarted {restarted[name]} time(s): not comparable'
        print(f'  {name:<16} {mem["start"][name] / 1024:7.1f} {mem[first][name] / 1024:7.1f} '
              f'{mem[last][name] / 1024:7.1f}   {growth:+.1%} {verdict}')
    print(f'\n{len(rows)} goals in {wall_s / 60:.1f} min')


if __name__ == '__main__':
    main()
