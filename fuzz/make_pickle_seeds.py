"""Writes synthetic pickle seeds into fuzz/corpus/{pickle,fold_pickle}/.

The fold pickles copy the layout of the Brain4Cars folds (a dict with
`actions`, `features`, `labels`, `params`; test layout: lists of [T,1,D] and
[T,1] arrays; train layout: one [T,N,D] and one [T,N] array) but hold made-up
numbers, so they can be committed. Protocol 0 is what the real folds use
(Python 2 era); 2 and 4 cover the binary opcodes.

Run with the project venv (it has numpy): .venv/bin/python fuzz/make_pickle_seeds.py
"""
import os
import pickle
import sys

import numpy as np

out = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "corpus")
rng = np.random.default_rng(1)


def put(target, name, data):
    d = os.path.join(out, target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data)


actions = ["end_action", "lchange", "rchange", "lturn", "rturn"]
test = {
    "actions": actions,
    "features": [rng.standard_normal((t, 1, 4)).astype(np.float32) for t in (3, 2)],
    "labels": [np.array([[0], [1], [2]][:t], dtype=np.int64) for t in (3, 2)],
    "params": None,
}
train = {
    "actions": actions,
    "features": rng.standard_normal((3, 2, 4)).astype(np.float32),
    "labels": np.array([[1, 2], [1, 2], [0, 2]], dtype=np.int64),
    "params": {"window": 20, "step": 20.0, "name": "synthetic"},
}
for proto in (0, 2, 4):
    put("fold_pickle", f"test-layout-p{proto}.pik", pickle.dumps(test, protocol=proto))
    put("fold_pickle", f"train-layout-p{proto}.pik", pickle.dumps(train, protocol=proto))

shared = [1, 2]
misc = {
    "ints": [0, -1, 255, 65535, -(2**31), 2**31, 2**63, -(2**70)],
    "floats": [0.0, -1.5, float("inf"), 1e-300],
    "text": ["", "ascii", "\u00e9\u4e2d"],
    "bytes": [b"", b"\x00\xff"],
    "tuples": [(), (1,), (1, 2), (1, 2, 3), (1, 2, 3, 4)],
    "nested": {"a": shared, "b": shared, "c": [[[]]]},
    "bools": [True, False, None],
}
for proto in (0, 1, 2, 3, 4):
    put("pickle", f"values-p{proto}.pik", pickle.dumps(misc, protocol=proto))
for proto in (0, 2):
    put("pickle", f"arrays-p{proto}.pik", pickle.dumps([np.arange(6, dtype=np.int32).reshape(2, 3),
                                                        np.zeros((2,), dtype=">f8"),
                                                        np.array([True, False])], protocol=proto))
