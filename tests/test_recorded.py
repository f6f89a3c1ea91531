"""Every public stepping path reproduces, bit for bit, the recorded trajectories
(scripts/record_trajectories.py wrote tests/data/trajectories.json; last re-recorded with the
leaner step's reordered sums, commit f64da7c, and unchanged since)."""

import importlib.util
import json

import pytest
from conftest import ROOT

pytest.importorskip("gymnasium")

_spec = importlib.util.spec_from_file_location("record_trajectories",
                                               ROOT / "scripts" / "record_trajectories.py")
rec = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(rec)

RECORDED = json.loads(rec.OUT.read_text())
NOW = rec.record()


@pytest.mark.parametrize("path", sorted(RECORDED))
def test_path_reproduces_recording(path):
    assert NOW[path] == RECORDED[path]


def test_recording_covers_every_path():
    assert sorted(NOW) == sorted(RECORDED)
    assert {"model_step", "batch_dense_torques", "batch_klu_controller", "simulate_callable",
            "simulate_pattern1", "simulate_linear", "env_ride", "vector_ride_same"} <= set(NOW)
