"""bag_reindex: rebuild the metadata of a bag, recovering one whose recording was cut off.

    bag_reindex run1        # as `ros2 bag reindex run1`

For a bag bag_record never closed (killed with SIGKILL, or a power loss) it first closes the
storage file after its last complete record, then writes metadata.yaml from the storage alone
(bag_recovery). A bag still being recorded is refused. No ROS graph is needed.
"""

from __future__ import annotations

import argparse
import sys

from peg_align_bag_tools import bag_io, bag_recovery


def main(args: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='bag_reindex', description=__doc__.split('\n')[0])
    parser.add_argument('bag', help='rosbag2 bag folder (one .mcap or .db3 file)')
    options = parser.parse_args(sys.argv[1:] if args is None else args)
    try:
        recovery = bag_recovery.recover(options.bag)
        with bag_io.BagReader(options.bag) as reader:
            reader.verify()
            print(f'bag_reindex: {recovery.describe()}\n{bag_io.describe(reader)}')
    except bag_io.BagError as err:
        print(f'bag_reindex: error: {err}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
