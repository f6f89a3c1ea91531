"""Before/after rows of a refactor (docs/performance_history.md): one JSON line with the batch rows,
Model.step and the env rows of `benchmarks/`. Run it once per build, alternating, e.g.

    PYTHONPATH=/tmp/old-build UC_BENCHMARKS=$PWD python scripts/bench_before_after.py >> old.jsonl
    UC_BENCHMARKS=$PWD python scripts/bench_before_after.py >> new.jsonl
"""

import importlib
import json
import os
import sys

sys.path.append(os.environ.get("UC_BENCHMARKS", "."))  # the folder holding benchmarks/
unicycle = importlib.import_module("unicycle")
bm = importlib.import_module("benchmarks.__main__")
bench_envs = importlib.import_module("benchmarks.bench_envs")

out = {"unicycle": os.path.dirname(unicycle.__file__)}
for n in (1, 64, 4096):
    out[f"batch_dense_n{n}_1t"] = bm.batch_rate(n, 1, "dense", 5, 0.2)
out["batch_klu_n64_1t"] = bm.batch_rate(64, 1, "klu", 5, 0.2)
out["model_step_us"] = bm.model_step_us(5)
for r in bench_envs.rows(True):
    out["env:" + r["case"]] = r
print(json.dumps(out))
