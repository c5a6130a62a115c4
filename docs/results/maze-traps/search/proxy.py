"""A proxy of what METRA's 48 skills cover: for each z, a monotone path to the monotone-reachable free cell farthest along z."""
import numpy as np
import gisd.envs.maze as M


def free_grid():
    H = int(M.HALF_WIDTH)
    free = np.zeros((2 * H, 2 * H), dtype=bool)
    for x0, x1, y0, y1 in M.free_boxes(M.CHILDREN):
        free[x0 + H : x1 + H, y0 + H : y1 + H] = True
    return free, H


def monotone_reach(free, start, sx, sy):
    n = free.shape[0]
    f = free[::sx, ::sy]
    s = ((start[0] if sx > 0 else n - 1 - start[0]), (start[1] if sy > 0 else n - 1 - start[1]))
    reach = np.zeros_like(f)
    reach[s] = True
    for i in range(s[0], n):
        row = f[i]
        prev = reach[i - 1] if i > s[0] else np.zeros(n, bool)
        r = np.zeros(n, bool)
        for j in range(s[1], n):
            r[j] = row[j] and (prev[j] or (j > s[1] and r[j - 1]) or (i == s[0] and j == s[1]))
        reach[i] = r
    return reach[::sx, ::sy]


def proxy(draw_dirs=48):
    free, H = free_grid()
    start = (H, H)
    reaches = {(sx, sy): monotone_reach(free, start, sx, sy) for sx in (1, -1) for sy in (1, -1)}
    cells = set()
    ends = set()
    for t in np.linspace(0, 2 * np.pi, draw_dirs, endpoint=False) + 1e-3:
        z = np.array([np.cos(t), np.sin(t)])
        sx, sy = int(np.sign(z[0])), int(np.sign(z[1]))
        reach = reaches[(sx, sy)]
        idx = np.argwhere(reach)
        c = idx[np.argmax((idx - H + 0.5) @ z)]
        ends.add(tuple(c))
        # walk back monotonically, preferring the axis z leans on less (a canonical path)
        i, j = c
        while (i, j) != start:
            cells.add((i, j))
            a = (i - sx, j) if 0 <= i - sx < free.shape[0] and reaches[(sx, sy)][i - sx, j] else None
            b = (i, j - sy) if 0 <= j - sy < free.shape[0] and reaches[(sx, sy)][i, j - sy] else None
            i, j = (a if a is not None and (b is None or abs(z[0]) >= abs(z[1])) else b)
    return len(cells), len(ends), int(sum(r.sum() for r in reaches.values()))


if __name__ == "__main__":
    import time
    t = time.time()
    print(proxy(), time.time() - t)
