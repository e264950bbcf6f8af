#!/usr/bin/env python3
"""The twelve candidate layouts the shipped `high.txt` was chosen from (campaigns/README.md).

5 x 5, source top-left, goal bottom-right, 6 hell cells sampled among the other 23 with
Python's random.Random(2026), a layout kept (in the order drawn) when its shortest path is 8
moves. Writes high-candidate-K.txt (K = 0..11) into the folder given (default: the current
one). Each was measured with a copy of campaigns/steady-AGENT-high.toml whose `map` names
the file, at `repetitions = 100` and `episodes = 400`; the fifth (K = 4) is maps/high.txt.
"""
import collections
import pathlib
import random
import sys


def shortest_path(grid):
    """Moves from the source to the goal avoiding hells, or None."""
    queue = collections.deque([(0, 0, 0)])
    seen = {(0, 0)}
    while queue:
        row, col, moves = queue.popleft()
        if (row, col) == (4, 4):
            return moves
        for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            r, c = row + dr, col + dc
            if 0 <= r < 5 and 0 <= c < 5 and (r, c) not in seen and grid[r][c] != "H":
                seen.add((r, c))
                queue.append((r, c, moves + 1))
    return None


def candidates(count=12, seed=2026):
    rng = random.Random(seed)
    cells = [(r, c) for r in range(5) for c in range(5) if (r, c) not in ((0, 0), (4, 4))]
    found = []
    while len(found) < count:
        grid = [["."] * 5 for _ in range(5)]
        for r, c in rng.sample(cells, 6):
            grid[r][c] = "H"
        grid[0][0], grid[4][4] = "S", "G"
        if shortest_path(grid) == 8:
            found.append("\n".join("".join(row) for row in grid) + "\n")
    return found


if __name__ == "__main__":
    folder = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else ".")
    folder.mkdir(parents=True, exist_ok=True)
    for k, text in enumerate(candidates()):
        (folder / f"high-candidate-{k}.txt").write_text(text)
        print(f"{k}:\n{text}")
