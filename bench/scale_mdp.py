#!/usr/bin/env python3
"""Writes the scale benchmark's MDP: an open SIZE×SIZE gridworld (default 317,
about 10^5 states), slip 0.1, eight reward cells A..H spread over the grid,
the start in the middle.  Usage: bench/scale_mdp.py [SIZE] > scale.mdp.json"""
import json
import sys

size = int(sys.argv[1]) if len(sys.argv) > 1 else 317
if size < 4:
    sys.exit("SIZE must be at least 4")
rows = [["."] * size for _ in range(size)]
rows[size // 2][size // 2] = "S"
last = size - 1
cells = {
    "A": (0, 0), "B": (0, last), "C": (last, 0), "D": (last, last),
    "E": (size // 4, size // 2), "F": (size // 2, size // 4),
    "G": (3 * size // 4, size // 2), "H": (size // 2, 3 * size // 4),
}
for key, (r, c) in cells.items():
    rows[r][c] = key
rewards = {key: float(i + 1) for i, key in enumerate(sorted(cells))}
doc = {
    "name": f"open{size}",
    "description": f"open {size}x{size} gridworld, slip 0.1, 8 reward cells",
    "gridworld": {"map": ["".join(r) for r in rows], "rewards": rewards, "slip": 0.1, "step_reward": 0.0},
}
json.dump(doc, sys.stdout)
