"""Graph helpers of the discovery's winding starts: bus adjacency, the fundamental cycles of a BFS
spanning tree rooted at the reference bus, and angles that wind round given cycles."""

from __future__ import annotations

from collections import deque

import numpy as np

from acopfbench.grid.network import Network


def adjacency(net: Network) -> list[set[int]]:
    adj: list[set[int]] = [set() for _ in range(net.n_bus)]
    for f, t in zip(net.f_bus.tolist(), net.t_bus.tolist()):
        if f != t:
            adj[f].add(t)
            adj[t].add(f)
    return adj


def fundamental_cycles(net: Network) -> list[list[int]]:
    """Fundamental cycles of the BFS spanning tree rooted at the reference bus, each as the list
    of buses along it (one cycle per distinct bus pair not in the tree; parallel branches add none)."""
    adj = adjacency(net)
    root = int(net.ref[0])
    parent = np.full(net.n_bus, -1)
    depth = np.zeros(net.n_bus, dtype=int)
    seen = {root}
    queue = deque([root])
    while queue:
        u = queue.popleft()
        for v in sorted(adj[u]):
            if v not in seen:
                seen.add(v)
                parent[v], depth[v] = u, depth[u] + 1
                queue.append(v)
    tree = {(min(v, int(parent[v])), max(v, int(parent[v]))) for v in range(net.n_bus) if parent[v] >= 0}
    pairs = sorted({(min(f, t), max(f, t)) for f, t in zip(net.f_bus.tolist(), net.t_bus.tolist()) if f != t})
    cycles = []
    for u, v in pairs:
        if (u, v) in tree:
            continue
        if u not in seen or v not in seen:
            continue
        pu, pv, a, b = [u], [v], u, v
        while a != b:
            if depth[a] >= depth[b]:
                a = int(parent[a])
                pu.append(a)
            else:
                b = int(parent[b])
                pv.append(b)
        cycles.append(pu + pv[::-1][1:])
    return cycles


def winding_angles(net: Network, cycles_signs: list[tuple[list[int], float]], adj=None) -> np.ndarray:
    """Angles (rad) winding ``sign * 2 pi`` along each given cycle in equal steps; buses off a cycle
    take the angle of their nearest cycle bus (BFS); contributions of several cycles add."""
    adj = adjacency(net) if adj is None else adj
    root = int(net.ref[0])
    va = np.zeros(net.n_bus)
    for cyc, turns in cycles_signs:
        w = np.full(net.n_bus, np.nan)
        n = len(cyc)
        for j, bus in enumerate(cyc):
            w[bus] = turns * 2 * np.pi * j / n
        queue = deque(cyc)
        while queue:
            u = queue.popleft()
            for v in adj[u]:
                if np.isnan(w[v]):
                    w[v] = w[u]
                    queue.append(v)
        w = np.nan_to_num(w)
        va += w - w[root]
    return va + net.va0[root]
