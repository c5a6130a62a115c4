"""Quadrant trees on a disc: random spanning trees of the lattice nodes within radius R, and their references.

    python round.py ROWS R SEED [N]     # N random trees; prints each one's references, keeps the best in best_*.txt

A tree is scored by what 48 skills that end at the free cell farthest along z would cover (the monotone-route
proxy of ../../maze-learnability/monotone.py), against the straight-line and random references, under the
maze's targets: random < 5 %, straight < 15 %, scripted skills of <= 200 steps.
"""

import json
import random
import sys

import numpy as np

import gisd.envs.maze as M
from gisd.envs.arena import free_cells, initial_positions, point_mass_move


def lattice(rows, radius):
    nodes = {(i, j) for i in range(rows - 1) for j in range(rows) if np.linalg.norm(M.node_centre((i, j))) <= radius}
    edges = [(a, b) for a in nodes for b in ((a[0] + 1, a[1]), (a[0], a[1] + 1)) if b in nodes]
    return nodes, edges


def random_tree(nodes, edges, rng, fixed=()):
    parent = {n: n for n in nodes}

    def find(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    out = []
    for a, b in list(fixed) + rng.sample(edges, len(edges)):
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[ra] = rb
            out.append((a, b))
    return out


def drawing(edges, rows):
    grid = [[" "] * (2 * (rows - 1) - 1) for _ in range(2 * rows - 1)]
    for a, b in edges:
        for n in (a, b):
            grid[2 * (rows - 1 - n[1])][2 * n[0]] = "o"
        if a[1] == b[1]:
            grid[2 * (rows - 1 - a[1])][2 * min(a[0], b[0]) + 1] = "-"
        else:
            grid[2 * (rows - 1 - max(a[1], b[1])) + 1][2 * a[0]] = "|"
    return "\n" + "\n".join("".join(r).rstrip() for r in grid) + "\n"


def steps(w):
    return float(np.abs(np.diff(w, axis=0)).max(axis=1).sum())


def cells_of(xy):
    return {tuple(c) for c in np.floor(xy.reshape(-1, 2)).astype(int)}


def simulate(walls, actions_fn, n=48, seed=0, T=200):
    rng = np.random.default_rng(seed)
    xy = initial_positions(rng, n)
    out = [xy]
    for t in range(T):
        xy = point_mass_move(xy, actions_fn(xy, t, rng), walls)
        out.append(xy)
    return np.stack(out, 1)


def monotone_proxy(free, hw):
    """Cells of one monotone route per direction z to the monotone-reachable free cell farthest along z."""
    n = len(free)
    H = int(hw)
    cells, ends, cache = set(), set(), {}
    for t in np.linspace(0, 2 * np.pi, 48, endpoint=False) + 1e-3:
        z = np.array([np.cos(t), np.sin(t)])
        sx, sy = int(np.sign(z[0])), int(np.sign(z[1]))
        if (sx, sy) not in cache:
            cache[sx, sy] = _reach(free, H, sx, sy)
        reach = cache[sx, sy]
        idx = np.argwhere(reach)
        c = idx[np.argmax((idx - H + 0.5) @ z)]
        ends.add(tuple(c))
        i, j = c
        while reach[i, j]:
            cells.add((i, j))
            a = 0 <= i - sx < n and reach[i - sx, j]
            b = 0 <= j - sy < n and reach[i, j - sy]
            if not (a or b):
                break
            i, j = (i - sx, j) if a and (not b or abs(z[0]) >= abs(z[1])) else (i, j - sy)
    return len(cells), len(ends)


def _reach(free, H, sx, sy):
    n = len(free)
    f = free[::sx, ::sy]
    s = (H if sx > 0 else n - 1 - (H - 1), H if sy > 0 else n - 1 - (H - 1))
    reach = np.zeros_like(f)
    reach[s] = f[s]
    for i in range(s[0], n):
        for j in range(s[1], n):
            if f[i, j] and not reach[i, j]:
                reach[i, j] = (i > s[0] and reach[i - 1, j]) or (j > s[1] and reach[i, j - 1])
    return reach[::sx, ::sy]


def evaluate(drawn, rows):
    hw = M.PITCH * rows - 3
    children = M.parse_tree(drawn)
    walls = M.wall_boxes(children, hw)
    fc = free_cells(walls, hw)
    nfree = len(fc)
    H = int(hw)
    free = np.zeros((2 * H, 2 * H), bool)
    free[tuple((fc + H).T)] = True
    rnd = np.mean(
        [
            len(cells_of(simulate(walls, lambda xy, t, r: r.uniform(-1, 1, xy.shape), seed=s)) & set(map(tuple, fc)))
            for s in range(3)
        ]
    )
    st = []
    for s in range(3):
        z = np.random.default_rng(100 + s).standard_normal((48, 2))
        z /= np.linalg.norm(z, axis=1, keepdims=True)
        st.append(len(cells_of(simulate(walls, lambda xy, t, r: z, seed=s)) & set(map(tuple, fc))))
    sw = M.scripted_waypoints(children)
    longest = max(steps(np.vstack([M.ROUTE_START, w])) for w in sw)
    proxy, ends = monotone_proxy(free, hw)
    leaves = sum(1 for ms in children.values() if not ms)
    return dict(
        free=nfree,
        random=rnd / nfree,
        straight=float(np.mean(st)),
        straight_frac=float(np.mean(st)) / nfree,
        skills=len(sw),
        longest=longest,
        proxy=proxy,
        ends=ends,
        leaves=leaves,
    )


TRUNK = [((0, 0), (1, 0)), ((1, 0), (2, 0)), ((2, 0), (3, 0)), ((2, 0), (2, 1)), ((3, 0), (3, 1))]
"""The trap maze's trunk: east to (3, 0), its first opening north the dead end (2, 1), then north at (3, 0)."""
LOCKED = {(0, 0), (1, 0), (2, 0), (2, 1), (3, 0)}


def fast(drawn, rows):
    """What the search scores: the proxy, its distinct ends, 48 evenly spaced straight lines, the scripted skills."""
    hw = M.PITCH * rows - 3
    children = M.parse_tree(drawn)
    walls = M.wall_boxes(children, hw)
    fc = free_cells(walls, hw)
    H = int(hw)
    free = np.zeros((2 * H, 2 * H), bool)
    free[tuple((fc + H).T)] = True
    t = np.linspace(0, 2 * np.pi, 48, endpoint=False) + 0.05
    z = np.stack([np.cos(t), np.sin(t)], 1)
    straight = len(cells_of(simulate(walls, lambda xy, k, r: z)) & set(map(tuple, fc)))
    sw = M.scripted_waypoints(children)
    longest = max(steps(np.vstack([M.ROUTE_START, w])) for w in sw)
    proxy, ends = monotone_proxy(free, hw)
    return dict(free=len(fc), straight=straight, skills=len(sw), longest=longest, proxy=proxy, ends=ends)


def score(m, max_skills):
    return -(m["proxy"] - m["straight"]) + 10 * max(0, m["longest"] - 195) + 20 * max(0, m["skills"] - max_skills)


def mutate(tree, edges, rng):
    """Swap one free edge of the tree for a lattice edge that reconnects its two parts."""
    free_edges = [e for e in tree if e not in TRUNK]
    cut = rng.choice(free_edges)
    rest = [e for e in tree if e != cut]
    adj = {}
    for a, b in rest:
        adj.setdefault(a, []).append(b)
        adj.setdefault(b, []).append(a)
    side, stack = {cut[0]}, [cut[0]]
    while stack:
        for m in adj.get(stack.pop(), []):
            if m not in side:
                side.add(m)
                stack.append(m)
    options = [e for e in edges if (e[0] in side) != (e[1] in side) and e != cut]
    return rest + [rng.choice(options)] if options else tree


def anneal(rows, radius, seed, budget, max_skills):
    import time

    rng = random.Random(seed)
    nodes, edges = lattice(rows, radius)
    edges = [e for e in edges if not (set(e) & LOCKED)]
    tree = random_tree(nodes, edges, rng, fixed=TRUNK)
    m = fast(drawing(tree, rows), rows)
    s = score(m, max_skills)
    best = (s, tree, m)
    t0, temp, it = time.time(), 30.0, 0
    while time.time() - t0 < budget:
        it += 1
        cand = mutate(tree, edges, rng)
        mc = fast(drawing(cand, rows), rows)
        sc = score(mc, max_skills)
        if sc < s or rng.random() < np.exp((s - sc) / temp):
            tree, s, m = cand, sc, mc
            if s < best[0]:
                best = (s, tree, m)
                print(it, round(time.time() - t0), s, m, flush=True)
                open(f"anneal_{rows}_{int(radius)}_{seed}.txt", "w").write(drawing(tree, rows) + json.dumps(m) + "\n")
        temp *= 0.997
    print("best", best[0], best[2], "iterations", it)
    print(drawing(best[1], rows))
    print(json.dumps(evaluate(drawing(best[1], rows), rows)))


if __name__ == "__main__" and sys.argv[1] == "anneal":
    # python round.py anneal ROWS R SEED SECONDS MAX_SKILLS
    anneal(int(sys.argv[2]), float(sys.argv[3]), int(sys.argv[4]), float(sys.argv[5]), int(sys.argv[6]))
elif __name__ == "__main__":
    rows, radius, seed = int(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3])
    n = int(sys.argv[4]) if len(sys.argv) > 4 else 5
    rng = random.Random(seed)
    nodes, edges = lattice(rows, radius)
    print("nodes", len(nodes), flush=True)
    best = None
    for k in range(n):
        tree = random_tree(nodes, edges, rng)
        d = drawing(tree, rows)
        m = evaluate(d, rows)
        print(k, json.dumps(m), flush=True)
        score = m["proxy"] / m["straight"]
        if best is None or score > best[0]:
            best = (score, d, m)
    open(f"best_{rows}_{int(radius)}_{seed}.txt", "w").write(best[1] + json.dumps(best[2]) + "\n")
    print(best[1], best[2])


HUB_TRUNK = [((0, 0), (1, 0)), ((0, 0), (0, 1)), ((1, 0), (1, 1))]
"""A trunk trapped at the hub: its first opening north, at (0, 0), is the dead end (0, 1); at (1, 0) it turns north."""
HUB_LOCKED = {(0, 0), (1, 0), (0, 1)}


JOG_TRUNK = [((0, 0), (1, 0)), ((1, 0), (1, 1)), ((0, 1), (1, 1)), ((0, 1), (0, 2))]
"""A trunk with a jog: east to (1, 0), north to (1, 1), back west to (0, 1), then north to (0, 2), where the tree
begins; a straight line, which never moves against z, stops at (1, 0) or (1, 1)."""
JOG_LOCKED = {(0, 0), (1, 0), (1, 1), (0, 1)}


def monotone_tree(rows, radius, rng, persist=0.5, trunk=TRUNK, locked=LOCKED, corner=(3, 1)):
    """A quadrant tree whose every node beyond the trunk's corner (3, 1) is reached from it by a monotone route
    (east and north moves only) where one exists, each node taking its parent west or south at random; the
    nodes west of column 3 and south of row 1 hang off their east or north neighbour."""
    nodes, _ = lattice(rows, radius)
    tree = list(trunk)
    parent = {}
    inside = sorted((n for n in nodes if n[0] >= corner[0] and n[1] >= corner[1] and n != corner), key=sum)
    for n in inside:
        options = [p for p in ((n[0] - 1, n[1]), (n[0], n[1] - 1)) if p in nodes and (p == corner or p in parent)]
        if len(options) == 2 and n in parent:
            pass
        if len(options) == 2:
            # persistence: keep the direction of the parent's own link with probability `persist`
            west, south = options

            def dir_of(p):
                q = parent.get(p)
                return None if q is None else (p[0] - q[0], p[1] - q[1])

            dw, ds = dir_of(west), dir_of(south)
            wgt_w = persist if dw == (1, 0) else 1 - persist
            wgt_s = persist if ds == (0, 1) else 1 - persist
            p = west if rng.random() < wgt_w / (wgt_w + wgt_s) else south
        else:
            (p,) = options
        parent[n] = p
        tree.append((p, n))
    # the rest: columns 0-2 above the trunk (row >= 1, but for the dead end (2, 1)) hang off their east
    # neighbour, row 0 east of the trunk off its north neighbour, outermost first to innermost
    rest = [n for n in nodes if n not in parent and n not in locked and n != corner]
    done = set(parent) | locked | {corner}
    while rest:
        for n in sorted(rest, key=lambda n: (-n[0], n[1]) if n[1] >= 1 else (n[0], -n[1])):
            cand = [(n[0] + 1, n[1]), (n[0], n[1] + 1), (n[0] - 1, n[1]), (n[0], n[1] - 1)]
            cand = [c for c in cand if c in done and c not in locked]
            if cand:
                parent[n] = cand[0]
                tree.append((cand[0], n))
                done.add(n)
                rest.remove(n)
                break
        else:
            raise ValueError(f"nodes {rest} cannot be attached")
    return tree
