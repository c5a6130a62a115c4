"""Search spanning trees of the quadrant lattice for a maze whose straight-line reference is low."""
import random, sys, json, time
import numpy as np
import gisd.envs.maze as M
from gisd.evaluation import baselines as B

W, H = 9, 10

def drawing(edges):
    rows = []
    es = set(map(frozenset, edges))
    for j in range(H - 1, -1, -1):
        line = ""
        for i in range(W):
            line += "o"
            if i < W - 1:
                line += "-" if frozenset({(i, j), (i + 1, j)}) in es else " "
        rows.append(line.rstrip())
        if j > 0:
            line = ""
            for i in range(W):
                line += "|" if frozenset({(i, j), (i, j - 1)}) in es else " "
                if i < W - 1:
                    line += " "
            rows.append(line.rstrip())
    return "\n" + "\n".join(rows) + "\n"

def install(tree):
    M.TREE = tree
    M.CHILDREN = M.parse_tree(tree)
    M.PARENT = {m: n for n, ms in M.CHILDREN.items() for m in ms}
    M.WALLS = M._wall_boxes()
    M.LEAVES = [n for n, ms in M.CHILDREN.items() if not ms]
    M.DEAD_ENDS = np.array([b for n in M.LEAVES for b in M.box_orbit(M._box_around(M.node_centre(n), M.node_centre(n)))], dtype=np.float64)
    C = M.BranchingMazeEnv
    C.walls = M.WALLS; C.dead_ends = M.DEAD_ENDS; C.scripted_waypoints = tuple(M.scripted_waypoints())

def steps(w):
    return float(np.abs(np.diff(w, axis=0)).max(axis=1).sum())

def evaluate(edges, draws=2):
    install(drawing(edges))
    sw = M.BranchingMazeEnv.scripted_waypoints
    longest = max(steps(np.vstack([M.ROUTE_START, w])) for w in sw)
    depth = max(len(M._path(l)) for l in M.LEAVES)
    r = B.reference_coverage("maze", draws=draws)
    return dict(straight=r["straight-line"]["mean"], straight_free=r["straight-line"]["free_frac_mean"],
                random_free=r["random"]["free_frac_mean"], skills=len(sw), longest=longest,
                leaves=len(M.LEAVES), depth=depth)

def tree_edges(children):
    return [(n, m) for n, ms in children.items() for m in ms]

def mutate(edges, rng):
    es = [tuple(e) for e in edges]
    present = set(map(frozenset, es))
    while True:
        i, j = rng.randrange(W), rng.randrange(H)
        nb = [(i + 1, j), (i, j + 1)]
        v = rng.choice(nb)
        if v[0] < W and v[1] < H and frozenset({(i, j), v}) not in present:
            break
    u = (i, j)
    adj = {}
    for a, b in es:
        adj.setdefault(a, []).append(b); adj.setdefault(b, []).append(a)
    # path from u to v in the tree
    prev = {u: None}; q = [u]
    while q:
        x = q.pop()
        for y in adj[x]:
            if y not in prev:
                prev[y] = x; q.append(y)
    path = [v]
    while path[-1] != u:
        path.append(prev[path[-1]])
    k = rng.randrange(len(path) - 1)
    drop = frozenset({path[k], path[k + 1]})
    return [e for e in es if frozenset(e) != drop] + [(u, v)]

def score(m):
    pen = 0
    pen += 200 * max(0, m["skills"] - 12 * 4) / 4
    pen += 10 * max(0, m["longest"] - 195)
    pen += 20 * max(0, m["depth"] - 15)
    pen += 5000 * max(0, m["random_free"] - 0.045)
    return m["straight"] + pen

if __name__ == "__main__":
    rng = random.Random(int(sys.argv[1]))
    budget = float(sys.argv[2])
    edges = tree_edges(M.parse_tree(M.TREE))
    m = evaluate(edges); s = score(m); best = (s, edges, m)
    print("start", s, m, flush=True)
    t0 = time.time(); T = 30.0; it = 0
    while time.time() - t0 < budget:
        it += 1
        cand = mutate(edges, rng)
        try:
            mc = evaluate(cand)
        except Exception as exc:
            continue
        sc = score(mc)
        if sc < s or rng.random() < np.exp((s - sc) / T):
            edges, s, m = cand, sc, mc
            if s < best[0]:
                best = (s, edges, m)
                print(it, round(time.time() - t0), s, m, flush=True)
                open(f"/work/scratch/best_{sys.argv[1]}.txt", "w").write(drawing(edges) + json.dumps(m))
        T *= 0.995
    print("best", best[0], best[2])
    print(drawing(best[1]))
