"""Unit tests of peg_align_control's plain modules: no ROS running. The synthetic work cell
(`synthetic_cell.py`) sits beside the tests; make it importable under --import-mode=importlib."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
