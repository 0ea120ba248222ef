"""How far is each frame's pose from (a) the previous pose and (b) the constant-velocity prediction
from the two previous poses, on a trajectory file, at frame steps 1..4 (ground truth only).

Usage: .venv/bin/python scripts/studies/prediction_error.py data/rbot_step1/poses_first.txt
"""
import sys

import numpy as np

from rbot.bench.dataset import read_poses
from rbot.bench.metrics import pose_errors
from rbot.motion import ConstantVelocity

P = read_poses(sys.argv[1])
print("| frame step | previous pose: mm / deg | constant-velocity prediction: mm / deg |\n|---|---|---|")
for k in (1, 2, 3, 4):
    Q = P[::k]
    prev, pred = [], []
    m = ConstantVelocity()
    for i in range(2, len(Q)):
        m.reset()
        m.update(Q[i - 2])
        m.update(Q[i - 1])
        prev.append(pose_errors(Q[i - 1], Q[i]))
        pred.append(pose_errors(m.predict(Q[i - 1]), Q[i]))
    a, b = np.mean(prev, axis=0), np.mean(pred, axis=0)
    print(f"| {k} | {1000 * a[0]:.1f} / {a[1]:.1f} | {1000 * b[0]:.1f} / {b[1]:.1f} |")
