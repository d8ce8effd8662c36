"""``--backend batched``: the layer-1 and layer-2 runs of the kinematic plant on the batched env give the scalar runner's records."""

import numpy as np
import pytest

from coopfdi_env.runner.batched import batchable, layer1_batch, run_batch
from coopfdi_env.runner.config import ReproduceConfig
from coopfdi_env.runner.execute import execute
from coopfdi_env.runner.tasks import run_task


def test_layer1_batch_records_equal_the_scalar_runner():
    """40 runs (every layer-1 mode appears), the bank and CUSUM on the same rollouts: equal records."""
    config = ReproduceConfig().as_dict()
    tasks = [("layer1", "kinematic", "", k) for k in range(40)]
    scalar = [run_task(config, t) for t in tasks]
    assert layer1_batch(config, tasks) == scalar
    assert len({r["fault"] for r in scalar}) >= 6  # healthy runs and most faults
    assert any(r["steps"] < r["planned_steps"] for r in scalar)  # some stop early (both detectors latched)


def test_the_batched_backend_keeps_every_other_task_on_the_pool():
    config = ReproduceConfig().as_dict()
    tasks = [("layer1", "kinematic", "", 0), ("layer2", "pymunk", "eq14", 0), ("layer1", "pymunk", "", 1)]
    assert [batchable(config, t) for t in tasks] == [True, False, True]
    records = [r for chunk in execute(config, [tasks], workers=1, backend="batched") for r in chunk]
    assert sorted(records, key=lambda r: r["key"]) == sorted(
        (run_task(config, t) for t in tasks), key=lambda r: r["key"]
    )
    with pytest.raises(ValueError, match="one plant"):
        layer1_batch(config, [("layer1", "pymunk", "", 0), ("layer1", "kinematic", "", 0)])


def test_layer1_batch_of_the_pymunk_plant_equals_the_scalar_runner():
    """The pymunk plant's layer-1 runs as the teams of one batch (one physics space each): equal records."""
    config = ReproduceConfig().as_dict()
    tasks = [("layer1", "pymunk", "", k) for k in range(12)]
    scalar = [run_task(config, t) for t in tasks]
    assert layer1_batch(config, tasks) == scalar
    assert len({r["fault"] for r in scalar}) >= 4


@pytest.mark.parametrize("sample_count,runs", [("eq14", 24), ("paper", 12)])
def test_layer2_batch_records_equal_the_scalar_runner(sample_count, runs):
    """The open-loop layer-2 runs (teleported meetings) as the teams of one batch: equal records."""
    config = ReproduceConfig().as_dict()
    tasks = [("layer2", "kinematic", sample_count, k) for k in range(runs)]
    scalar = [run_task(config, t) for t in tasks]
    assert run_batch(config, tasks) == scalar
    assert len({r["fault"] for r in scalar}) == 5  # healthy runs and the four sensor faults


def test_a_teleport_into_a_wall_raises_and_moves_nothing():
    from coopfdi_env import batched_env

    env = batched_env(2, plant="kinematic", layers="cooperative", seed_mode="exact")
    env.reset(seed=3)
    before = env.sim.pose.copy()
    with pytest.raises(ValueError, match="would overlap"):
        env.sim.teleport(1, {"robot_0": (0.0, 0.0, 0.0)})
    with pytest.raises(ValueError, match="team index"):
        env.sim.teleport(2, {})
    assert np.array_equal(env.sim.pose, before)
    env.sim.teleport(1, {"robot_2": (2.0, 2.0, 90.0)})  # a free spot in this seed's layout
    assert env.sim.pose[1, 2, :2].tolist() == [2.0, 2.0] and np.array_equal(env.sim.pose[0], before[0])
