"""A ROS_DOMAIN_ID of the benchmark's own, unless the user chose one.

Two benchmarks on one domain see each other's graphs: two simulators publish on /clock and the
camera topic, two align servers answer /align, and the tracker of one follows frames of the
other scene. A fixed default per benchmark would have two runs of the same benchmark, say one
per preset side by side, share it. The lease is the
system tests' (tests/harness.py: a file lock per domain id), so a benchmark and a test run at the
same time never share one either. It is held until the process exits; the graph's processes
inherit the environment.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'tests'))

from harness import DomainLease  # noqa: E402

_leases: list[DomainLease] = []  # held for the process's life


def use_own_domain() -> str:
    """Set this process's ROS_DOMAIN_ID to a free one (the user's own, if set) and discovery to
    this machine; the id, for the report's header."""
    if not os.environ.get('ROS_DOMAIN_ID'):
        lease = DomainLease()
        _leases.append(lease)
        os.environ['ROS_DOMAIN_ID'] = str(lease.domain_id)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.pop('ROS_LOCALHOST_ONLY', None)
    return os.environ['ROS_DOMAIN_ID']
