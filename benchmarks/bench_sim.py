"""Benchmark (not a test): puma_sim's rendering cost and the real-time factor the node sustains.

    cd /work/main && bash tools/setup.sh && source tools/env.sh
    python benchmarks/bench_sim.py [--seconds 6] [--rtf 1 20]

1. Renders the default scene in-process (SimWorld) over a quarter-turn sweep: ms per frame.
2. Starts puma_sim_node (camera on, default settings) at each requested real_time_factor
   while joint 6 turns, and measures simulated seconds per wall second from /clock.
Prints the machine's conditions with the figures. Uses a free ROS_DOMAIN_ID of its own (the system
tests' lease, tests/harness.py).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'tests'))

from harness import DomainLease, NodeProcess, call_service, spin_until, wait_future  # noqa: E402
from puma_sim import names  # noqa: E402
from puma_sim.params import SimParams  # noqa: E402
from puma_sim.world import SimWorld  # noqa: E402


def machine() -> str:
    cpu = 'unknown CPU'
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                cpu = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    load = ' '.join(f'{x:.2f}' for x in os.getloadavg())
    return (f'{platform.node()}: {cpu}, {os.cpu_count()} cores, load average {load}, '
            f'Python {platform.python_version()}')


def bench_render(frames: int = 60) -> None:
    params = SimParams()
    world = SimWorld(params)
    x, y, z, th = world.start_tip()
    world.render()  # warm-up
    costs = []
    for k in range(frames):
        world.set_joints(world.tool_down_joints(x, y, z, th + math.pi / 2 * k / (frames - 1)))
        t0 = time.perf_counter()
        world.render()
        costs.append((time.perf_counter() - t0) * 1e3)
    world.close()
    costs.sort()
    print(f'render: {params.image_width}x{params.image_height}, full frame ss={params.full_supersampling}, '
          f'{params.window_px} px windows at ss={params.window_supersampling} around visible holes, '
          f'{frames} frames over a quarter turn at the start pose')
    print(f'  ms/frame: median {costs[len(costs) // 2]:.1f}, min {costs[0]:.1f}, max {costs[-1]:.1f}'
          f'  -> camera budget at {params.camera_rate_hz:g} Hz: '
          f'{costs[len(costs) // 2] * params.camera_rate_hz / 10:.0f}% of one core')


def bench_node(rtf: float, seconds: float, domain: DomainLease) -> None:
    import rclpy
    from rclpy.action import ActionClient
    from rosgraph_msgs.msg import Clock

    from peg_align_interfaces.action import MoveTo
    from peg_align_interfaces.srv import GetSimTruth

    env = domain.env()
    sim = NodeProcess('puma_sim', 'puma_sim_node', env, {'real_time_factor': float(rtf)})
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain.domain_id)
    node = rclpy.create_node('bench_sim', context=context)
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    node.executor_for_test = executor
    try:
        sim.wait_for_output(names.SIM_READY, timeout=30)
        samples = []
        def on_clock(msg):
            samples.append((time.monotonic(), msg.clock.sec + msg.clock.nanosec * 1e-9))

        node.create_subscription(Clock, names.CLOCK_TOPIC, on_clock, 10)
        truth_client = node.create_client(GetSimTruth, names.GET_TRUTH_SERVICE)
        tip = call_service(node, truth_client, GetSimTruth.Request(target_hole=-1)).peg_tip.position
        client = ActionClient(node, MoveTo, names.MOVE_TO_ACTION)
        assert spin_until(node, client.server_is_ready, 10)
        # Keep joint 6 turning (slowly, so the move outlasts the measurement) with the camera on.
        goal = MoveTo.Goal(x=tip.x, y=tip.y, z=tip.z, theta6=math.pi / 2, max_turn_rate=0.01)
        wait_future(node, client.send_goal_async(goal))
        spin_until(node, lambda: False, 1.0)  # settle
        samples.clear()
        spin_until(node, lambda: False, seconds)
        (w0, s0), (w1, s1) = samples[0], samples[-1]
        achieved = (s1 - s0) / (w1 - w0)
        print(f'node: real_time_factor requested {rtf:g}, sustained {achieved:.2f} '
              f'({s1 - s0:.2f} s simulated in {w1 - w0:.2f} s wall, camera at 30 Hz sim time, '
              'joint 6 turning)')
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        code = sim.stop()
        sim.cleanup_log()
        if code != 0:
            print(f'  (puma_sim_node exited with {code})')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=6.0, help='wall seconds measured per factor')
    parser.add_argument('--rtf', type=float, nargs='+', default=[1.0, 20.0],
                        help='real_time_factor values to run the node at (20 ~ as fast as it can)')
    args = parser.parse_args()
    print(machine())
    bench_render()
    domain = DomainLease()
    for rtf in args.rtf:
        bench_node(rtf, args.seconds, domain)
    print(machine())


if __name__ == '__main__':
    main()
