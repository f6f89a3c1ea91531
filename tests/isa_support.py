"""Running a script once per SIMD path this machine has (UNICYCLE_ISA forced in a subprocess):
test_lanes.py and test_task_lanes.py compare the paths' outputs."""

import json
import os
import subprocess
import sys

import unicycle

ISAS = unicycle.build_info()["available"]


def run_per_isa(script):
    """{isa: the JSON the script printed} for every path in ISAS."""
    out = {}
    for isa in ISAS:
        env = dict(os.environ, UNICYCLE_ISA=isa)
        res = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                             text=True, check=True)
        out[isa] = json.loads(res.stdout)
    return out


def run_per_isa_once(tmp_path_factory, worker_id, name, script):
    """run_per_isa(script) once per session, also when pytest-xdist gives a module's tests to
    both workers (worksteal hands a module's tail to the other worker while the first runs
    the module's fixture): conftest.computed_once; the output is JSON already"""
    from conftest import computed_once

    return computed_once(tmp_path_factory, worker_id, name, lambda: run_per_isa(script))
