"""
Benchmark of the visibility geometry: sweep time and visible_mask throughput.

1. ``visibility_polygon`` (angular sweep, O(n log n)) against the number n of
   obstacle vertices, 10..2000, in a 100 x 100 room of random convex polygons.
   Baseline, same run and same viewpoints: a naive shapely construction
   (free space minus the union of every edge's shadow quadrilateral), O(n^2)
   worst case; the table gives the symmetric-difference area between the two.
2. ``visible_mask`` throughput from one point to the nodes of a grid, for the
   numpy blocks, the compiled kernel and a vectorised shapely ``relate_pattern``
   baseline (does each segment meet the obstacle union's interior?); and
   ``segments_visible`` throughput for random pairs (the joint-state DP's use).

Times are CPU seconds of this process (``time.process_time``; all of it is
single-threaded), best of a few repeats.

Run: ``.venv/bin/python -m bench.visibility [--quick]``
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np
import shapely
from shapely.geometry import box, Polygon
from tracker_planner import geometry as vis
from tracker_planner.geometry import kernels
from tracker_planner.scenario import Workspace

SIZE = 100.0


def random_room(n_vertices: int, rng: np.random.Generator) -> Workspace:
    """Return a room with convex obstacles (about 8 vertices each) in grid cells."""
    count = max(1, round(n_vertices / 8))
    cells = math.ceil(math.sqrt(count * 1.3))
    cell = SIZE / cells
    slots = rng.permutation(cells * cells)[:count]
    obstacles, left = [], n_vertices
    for i, slot in enumerate(slots):
        k = left if i == count - 1 else min(left - 3 * (count - 1 - i), 8)
        k = max(3, k)
        left -= k
        cx, cy = (slot % cells + 0.5) * cell, (slot // cells + 0.5) * cell
        ang = np.sort(rng.uniform(0, 2 * np.pi, k))
        r = cell * rng.uniform(0.2, 0.4)
        pts = np.stack([cx + r * np.cos(ang), cy + r * np.sin(ang)], axis=1)
        obstacles.append(tuple(map(tuple, pts)))
    return Workspace(SIZE, SIZE, tuple(obstacles))


def free_viewpoints(ws: Workspace, rng: np.random.Generator, count: int) -> np.ndarray:
    """Return random points of the free space."""
    free = vis.free_space(ws)
    pts = []
    while len(pts) < count:
        p = rng.uniform(0, SIZE, 2)
        if free.contains(shapely.Point(p)):
            pts.append(p)
    return np.array(pts)


def shadow_baseline(ws: Workspace, p: np.ndarray):
    """Return the region seen from p as free space minus all edge shadows (shapely)."""
    far = 4 * SIZE
    shadows = []
    for poly in ws.obstacles:
        pts = np.asarray(poly)
        for a, b in zip(pts, np.roll(pts, -1, axis=0)):
            da, db = a - p, b - p
            fa = a + far * da / np.hypot(*da)
            fb = b + far * db / np.hypot(*db)
            quad = Polygon([a, b, fb, fa])
            if quad.is_valid and quad.area > 0:
                shadows.append(quad)
    room = box(0, 0, ws.width, ws.height)
    return vis.free_space(ws).intersection(room.difference(shapely.union_all(shadows)))


def _time(fn, repeat: int = 1) -> tuple[float, object]:
    # CPU time of this (single-threaded) process: the machine is shared, and
    # wall time under other people's load says little
    best, out = math.inf, None
    for _ in range(repeat):
        t0 = time.process_time()
        out = fn()
        best = min(best, time.process_time() - t0)
    return best, out


def bench_polygon(sizes, viewpoints: int) -> None:
    """Print the sweep-versus-baseline table."""
    rng = np.random.default_rng(1)
    print('| vertices n | sweep CPU ms (median) | shadow baseline CPU ms | speed-up | '
          'max sym. diff. area | region vertices |')
    print('|---:|---:|---:|---:|---:|---:|')
    for n in sizes:
        ws = random_room(n, rng)
        vis.free_space(ws)                      # cached per workspace, like in use
        vis.visibility_polygon(ws, (0.0, 0.0))
        t_sweep, t_base, diff, verts = [], [], 0.0, []
        for p in free_viewpoints(ws, rng, viewpoints):
            t, region = _time(lambda: vis.visibility_polygon(ws, p), repeat=3)
            t_sweep.append(t)
            t, base = _time(lambda: shadow_baseline(ws, p))
            t_base.append(t)
            diff = max(diff, region.symmetric_difference(base).area)
            verts.append(shapely.get_num_coordinates(region))
        n_real = sum(len(o) for o in ws.obstacles)
        s, b = np.median(t_sweep) * 1e3, np.median(t_base) * 1e3
        print(f'| {n_real} | {s:.2f} | {b:.1f} | {b / s:.1f}x | {diff:.1e} | '
              f'{int(np.median(verts))} |')
        sys.stdout.flush()


def bench_mask(n_vertices: int, resolution: float, pairs: int) -> None:
    """Print the visible_mask / segments_visible throughput table."""
    rng = np.random.default_rng(2)
    ws = random_room(n_vertices, rng)
    union = vis.obstacle_union(ws)
    p = free_viewpoints(ws, rng, 1)[0]
    nodes = vis.Grid(SIZE, SIZE, resolution).node_xy().reshape(-1, 2)
    n_edges = sum(len(o) for o in ws.obstacles)
    kernels.require('geometry')                   # compile (or load) outside the timing
    vis.visible_mask(ws, p, nodes[:10])
    rows = []

    def with_kernel(compiled, fn):
        if compiled:
            return _time(fn, repeat=2)
        with kernels.twins_only('geometry'):
            return _time(fn, repeat=2)

    t_np, m_np = with_kernel(False, lambda: vis.visible_mask(ws, p, nodes))
    t_nb, m_nb = with_kernel(True, lambda: vis.visible_mask(ws, p, nodes))
    sub = nodes[rng.choice(len(nodes), size=min(len(nodes), 20000), replace=False)]
    t_sh, m_sh = _time(lambda: ~shapely.relate_pattern(
        shapely.linestrings(np.stack([np.broadcast_to(p, sub.shape), sub], axis=1)),
        union, 'T********'))
    agree = np.array_equal(vis.visible_mask(ws, p, sub), m_sh) and np.array_equal(m_np, m_nb)
    rows.append(('visible_mask, numpy blocks', len(nodes), t_np))
    rows.append(('visible_mask, compiled kernel', len(nodes), t_nb))
    rows.append(('shapely relate_pattern baseline', len(sub), t_sh))
    a = rng.uniform(0, SIZE, (pairs, 2))
    b = rng.uniform(0, SIZE, (pairs, 2))
    t_pairs, _ = with_kernel(True, lambda: vis.segments_visible(ws, a, b))
    rows.append(('segments_visible, random pairs, compiled', pairs, t_pairs))
    t_free, _ = with_kernel(True, lambda: vis.segments_free(ws, 1.0, a, a + rng.normal(
        0, 2.0, a.shape)))
    rows.append(('segments_free r=1, short moves, compiled', pairs, t_free))
    print(f'\n{n_edges} obstacle edges; results agree with the baseline: {agree}\n')
    print('| query | segments | CPU seconds | segments per CPU second |')
    print('|---|---:|---:|---:|')
    for name, count, t in rows:
        print(f'| {name} | {count} | {t:.3f} | {count / t:.3g} |')


def main() -> None:
    """Run both benchmarks and print markdown tables."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--quick', action='store_true', help='fewer sizes and viewpoints')
    args = parser.parse_args()
    sizes = [10, 100, 1000] if args.quick else [10, 30, 100, 300, 1000, 2000]
    bench_polygon(sizes, viewpoints=3 if args.quick else 5)
    bench_mask(200, 0.5 if args.quick else 0.25, 100_000 if args.quick else 1_000_000)


if __name__ == '__main__':
    main()
