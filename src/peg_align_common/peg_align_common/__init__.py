"""Shared by the peg-alignment nodes: the robot and camera contract (contract.py) and node plumbing."""
