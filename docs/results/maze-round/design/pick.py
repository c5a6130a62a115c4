"""Draw monotone quadrant trees on the disc of radius 55 (11 rows) and keep the one with the largest proxy.

python pick.py 20      # seeds 0..19 of round.monotone_tree(11, 55, random.Random(seed), 0.8) -> picked.txt
"""

import json
import random
import sys

import round as R

best = None
for seed in range(int(sys.argv[1])):
    d = R.drawing(R.monotone_tree(11, 55, random.Random(seed), 0.8), 11)
    m = R.fast(d, 11)
    print(seed, json.dumps(m), flush=True)
    if best is None or m["proxy"] > best[1]["proxy"]:
        best = (seed, m, d)
m = R.evaluate(best[2], 11)
print("picked seed", best[0], json.dumps(m))
open("picked.txt", "w").write(best[2] + json.dumps(dict(seed=best[0], **m)) + "\n")
print(best[2])
