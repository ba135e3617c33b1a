"""Shared by the peg-alignment nodes: the robot and camera contract (contract.py), the camera
image as grey (grey_image.py) and node plumbing (node_support.py)."""
