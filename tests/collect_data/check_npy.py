"""Checks collect_data's NumPy export with numpy.load (no pickle): shapes, types, that the rows
match manifest.json's counts, and that every comparison's segments lie in one task's rows.

    python3 check_npy.py DIR
"""
import json
import sys

import numpy as np

folder = sys.argv[1]
manifest = json.load(open(folder + "/manifest.json"))
k = manifest["npy"]["segment_length"]


def load(name):
    return np.load(folder + "/npy/" + name + ".npy", allow_pickle=False)


obs, act, rew, nxt = load("observations"), load("actions"), load("rewards"), load("next_observations")
term, trunc, task = load("terminated"), load("truncated"), load("task")
n = sum(t["transitions"] for t in manifest["tasks"])
assert obs.dtype == np.float64 and obs.ndim == 2 and obs.shape[0] == n, obs.shape
assert act.shape[0] == n and rew.shape == (n,) and nxt.shape == obs.shape, (act.shape, rew.shape)
assert term.dtype == np.uint8 and trunc.dtype == np.uint8 and task.dtype == np.int64
assert set(np.unique(term)) <= {0, 1} and set(np.unique(trunc)) <= {0, 1}
for t in manifest["tasks"]:
    rows = task == t["index"]
    assert rows.sum() == t["transitions"], (t["index"], rows.sum())
    assert abs(rew[rows].mean() - t["mean_reward"]) <= 1e-9 * max(1.0, abs(t["mean_reward"]))
ctask, first, second, label = load("comparison_task"), load("first"), load("second"), load("label")
m = sum(t["comparisons"] for t in manifest["tasks"])
assert ctask.shape == (m,) and first.shape == (m,) and second.shape == (m,) and label.dtype == np.int8
assert set(np.unique(label)) <= {0, 1, 2, 3}
for start in (first, second):
    assert start.min() >= 0 and (start + k).max() <= n
    seg = task[start[:, None] + np.arange(k)[None, :]]
    assert (seg == ctask[:, None]).all(), "a segment leaves its task's rows"
    # a segment never crosses an episode end (except at its last step)
    ends = (term | trunc)[start[:, None] + np.arange(k - 1)[None, :]]
    assert not ends.any(), "a segment crosses an episode end"
for t in manifest["tasks"]:
    sel = ctask == t["index"]
    assert sel.sum() == t["comparisons"] and (label[sel] == 1).sum() == t["second_preferred"]
print("numpy.load: %d transitions, %d comparisons of %d steps: ok" % (n, m, k))
