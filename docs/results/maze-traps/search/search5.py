"""Anneal quadrant trees whose first openings are pockets (straight lines trapped), maximising monotone-route cover."""
import json, random, sys, time
import numpy as np
import gisd.envs.maze as M

sys.path.insert(0, "../../maze-variants/foldback")  # search.py: drawing, mutate, tree_edges, steps
import search as S, search2 as S2, proxy as P

W, H = 9, 10
FIXED = {frozenset({(i, 0), (i + 1, 0)}) for i in range(3)} | {frozenset({(2, 0), (2, 1)}), frozenset({(3, 0), (3, 1)})}
FIXED |= {frozenset({(i, 1), (i + 1, 1)}) for i in range(3, 8)} | {frozenset({(8, j), (8, j + 1)}) for j in range(1, 9)}
LOCKED = {(0, 0), (1, 0), (2, 0), (2, 1), (3, 0)}  # no other edge may touch these


def lattice():
    out = []
    for i in range(W):
        for j in range(H):
            for v in ((i + 1, j), (i, j + 1)):
                if v[0] < W and v[1] < H:
                    out.append(((i, j), v))
    return out


def allowed(e):
    e = frozenset(e)
    return e in FIXED or not (e & LOCKED)


def start(rng, base):
    keep = [e for e in base if allowed(e) and frozenset(e) not in FIXED]
    edges = [tuple(e) for e in FIXED]
    parent = {}
    def find(a):
        while parent.get(a, a) != a:
            a = parent.get(a, a)
        return a
    def union(a, b):
        ra, rb = find(a), find(b)
        if ra == rb:
            return False
        parent[ra] = rb
        return True
    for a, b in edges:
        union(a, b)
    cand = keep + [e for e in rng.sample(lattice(), len(lattice())) if allowed(e)]
    for a, b in cand:
        if union(a, b):
            edges.append((a, b))
    return [tuple(sorted(e)) for e in edges]


def mutate(edges, rng):
    while True:
        c = S.mutate(edges, rng)
        if all(allowed(e) for e in c) and FIXED <= set(map(frozenset, c)):
            return c


def evaluate(edges):
    S2.install(S.drawing(edges))
    sw = M.MazeLayout.from_tree(S.drawing(edges)).scripted_waypoints if False else M.scripted_waypoints(M.CHILDREN)
    longest = max(S.steps(np.vstack([M.ROUTE_START, w])) for w in sw)
    cells, ends, _ = P.proxy()
    reach, far_ok, nz = S2.monotone_stats()
    return dict(straight=S2.straight(M.WALLS), proxy=cells, ends=ends, skills=len(sw), longest=longest, far_ok=far_ok, nz=nz, leaves=len(M.LEAVES), reach=reach)


def score(m):
    pen = 200 * max(0, m["skills"] - 48) / 4 + 10 * max(0, m["longest"] - 195)
    pen += 100 * max(0, m["nz"] - 1 - m["far_ok"])
    return -m["proxy"] + pen


if __name__ == "__main__":
    rng = random.Random(int(sys.argv[1])); budget = float(sys.argv[2])
    edges = start(rng, S.tree_edges(M.parse_tree(M.TREE)))
    m = evaluate(edges); s = score(m); best = (s, edges, m); print("start", s, m, flush=True)
    t0 = time.time(); T = 40.0; it = 0
    while time.time() - t0 < budget:
        it += 1
        cand = mutate(edges, rng)
        try:
            mc = evaluate(cand)
        except Exception:
            continue
        sc = score(mc)
        if sc < s or rng.random() < np.exp((s - sc) / T):
            edges, s, m = cand, sc, mc
            if s < best[0]:
                best = (s, edges, m)
                print(it, round(time.time() - t0), s, m, flush=True)
                open(f"best5_{sys.argv[1]}.txt", "w").write(S.drawing(edges) + json.dumps(m))
        T *= 0.998
    print("best", best[0], best[2], "iterations", it)
    print(S.drawing(best[1]))
