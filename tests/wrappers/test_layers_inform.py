"""The layers inform each other: a compass layer 2 finds faulty stops feeding layer 1's rate channel.

phi_dot is the compass's difference between steps, so a stuck compass reads no turn, which layer 1
takes for a slip. Once layer 2 marks the compass faulty, layer 1 drops the channel, withdraws the
isolation and starts again; in either order of the wrappers, and in the batch as in the scalar env.
"""

import numpy as np
import pytest

import coopfdi_env
from coopfdi_env.control.meeting import MeetingPolicy
from coopfdi_env.sim.world import meeting_poses
from coopfdi_env.wrappers.batched import batched_env, team_info

STUCK_COMPASS = [{"agent": "robot_0", "fault": "compass_stuck", "onset_s": 0.0, "magnitude": 90.0}]
AGENTS = ("robot_0", "robot_1", "robot_2")


def _stack(order: str, trust: bool = True):
    env = coopfdi_env.parallel_env(plant="kinematic", noise="paper_layer2", max_cycles=400)
    if order == "continuous_outer":
        return coopfdi_env.ContinuousFDI(coopfdi_env.CooperativeFDI(env), probe="off", trust_layer2=trust)
    return coopfdi_env.CooperativeFDI(coopfdi_env.ContinuousFDI(env, probe="off", trust_layer2=trust))


def _turning(env):
    return {a: np.array([0.6, 0.1] if a == "robot_0" else [0.0, 0.0], np.float32) for a in env.agents}


def _still(env):
    return {a: np.zeros(2, np.float32) for a in env.agents}


@pytest.mark.parametrize("order", ["continuous_outer", "cooperative_outer"])
def test_a_stuck_compass_taken_for_a_slip_is_withdrawn_once_layer_2_finds_it(order):
    env = _stack(order)
    _, infos = env.reset(seed=3, options={"faults": STUCK_COMPASS})
    for _ in range(40):  # robot 0 turns: its stuck compass reads no turn, layer 1 isolates a slip
        _, _, _, _, infos = env.step(_turning(env))
    first = infos["robot_0"]["fdi"]["continuous"]
    assert first["isolated"] in ("right_wheel_slip", "left_wheel_slip"), first
    assert first["rate_channel"] == "used" and first["withdrawn"] is None
    sim, rng = env.unwrapped.sim, np.random.default_rng(0)
    for pair in ((0, 1), (0, 2)):  # layer 2: robot 0 disagrees with both peers
        sim.teleport(meeting_poses(rng, pair, 0.18, sim.arena, sim.robot, layout=sim.layout))
        for _ in range(6):
            _, _, _, _, infos = env.step(_still(env))
    assert infos["robot_0"]["fdi"]["cooperative"]["compass"]["status"] == "faulty"
    _, _, _, _, infos = env.step(_turning(env))  # layer 1 reads it before its next step
    rep = infos["robot_0"]["fdi"]["continuous"]
    assert rep["rate_channel"] == "dropped" and rep["isolated"] is None
    assert rep["withdrawn"] == first["isolated"] and rep["withdrawn_reason"] == "compass_faulty"
    for _ in range(60):  # turning on without the rate: nothing to isolate again
        _, _, _, _, infos = env.step(_turning(env))
    rep = infos["robot_0"]["fdi"]["continuous"]
    assert rep["isolated"] is None and rep["probabilities"][0] > 0.5
    assert all(infos[a]["fdi"]["continuous"]["rate_channel"] == "used" for a in ("robot_1", "robot_2"))
    _, infos = env.reset(seed=3, options={"faults": STUCK_COMPASS})  # a new episode: the channel again
    assert infos["robot_0"]["fdi"]["continuous"]["rate_channel"] == "used"


def test_trust_layer2_false_keeps_the_layers_apart():
    env = _stack("continuous_outer", trust=False)
    env.reset(seed=3, options={"faults": STUCK_COMPASS})
    sim, rng = env.unwrapped.sim, np.random.default_rng(0)
    for pair in ((0, 1), (0, 2)):
        sim.teleport(meeting_poses(rng, pair, 0.18, sim.arena, sim.robot, layout=sim.layout))
        for _ in range(6):
            _, _, _, _, infos = env.step(_still(env))
    assert infos["robot_0"]["fdi"]["cooperative"]["compass"]["status"] == "faulty"
    _, _, _, _, infos = env.step(_turning(env))
    assert infos["robot_0"]["fdi"]["continuous"]["rate_channel"] == "used"
    with pytest.raises(TypeError, match="trust_layer2: expected a bool, got 1"):
        coopfdi_env.ContinuousFDI(coopfdi_env.parallel_env(), trust_layer2=1)


def test_the_batch_links_its_layers_as_the_scalar_stack():
    """Exact seed mode, a stuck compass on robot 0 of both teams, the scripted meetings: every step's
    infos equal the scalar stack's, and the rate channel is dropped in the run."""
    E, seed, steps = 2, 11, 399  # the 400th step would start the next episode (auto-reset)
    batch = batched_env(
        E, plant="kinematic", layers="both", seed_mode="exact", probe="off", max_cycles=400, noise="paper_layer2"
    )
    obs_b, infos_b = batch.reset(seed=seed, options={"faults": STUCK_COMPASS})
    teams = []
    for k in range(E):
        env = _stack("cooperative_outer")
        teams.append([env, *env.reset(seed=seed + k, options={"faults": STUCK_COMPASS})])
    policies = [MeetingPolicy(3, seed=k) for k in range(E)]
    dropped = False
    for step in range(steps):
        acts = [policies[k](teams[k][1]) for k in range(E)]
        obs_b, _, _, _, infos_b = batch.step(np.stack([np.stack([a[x] for x in AGENTS]) for a in acts]))
        for k, team in enumerate(teams):
            team[1], _, _, _, team[2] = team[0].step(acts[k])
            assert team_info(infos_b, k) == team[2], f"team {k}, step {step}"
            dropped |= team[2]["robot_0"]["fdi"]["continuous"]["rate_channel"] == "dropped"
    assert dropped
