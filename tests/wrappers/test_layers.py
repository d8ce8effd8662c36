"""The scalar wrappers and the batch run one ``FDILayers``: a batch of one is the scalar stack, type for type."""

import numpy as np
import pytest

import coopfdi_env
from coopfdi_env.control.meeting import MeetingPolicy
from coopfdi_env.sim.faults import FaultDistribution
from coopfdi_env.wrappers import find_diagnoser
from coopfdi_env.wrappers.batched import batched_env, team_info

AGENTS = ("robot_0", "robot_1", "robot_2")
FAULTY = FaultDistribution(p_healthy=0.1, p_actuator=0.45, p_sensor=0.45, onset_range_s=(1.0, 15.0))
STACKS = {
    "cooperative_outer": lambda env: coopfdi_env.CooperativeFDI(coopfdi_env.ContinuousFDI(env, probe="auto")),
    "continuous_outer": lambda env: coopfdi_env.ContinuousFDI(coopfdi_env.CooperativeFDI(env), probe="auto"),
}


def typed(x):
    """``x`` with every leaf paired with its type, so that ``==`` tells 1 from 1.0 and True from 1."""
    if isinstance(x, dict):
        return {k: typed(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return type(x), [typed(v) for v in x]
    return type(x), x


def _diagnoser_state(d):
    return d._t, sorted(d._blocked), d.last_meetings, d.meetings, [d.report(i) for i in range(d.n_robots)]


@pytest.mark.parametrize("stack", sorted(STACKS))
@pytest.mark.parametrize("seed", [4, 17])
def test_a_batch_of_one_is_the_scalar_stack_type_for_type(stack, seed):
    """300 steps (an episode end at 250) under the scripted meetings, faults drawn: the scalar stack's
    nested infos are ``team_info`` of the batch's, type for type, and its diagnoser's state is the
    batch's once the batch has given it the idle steps it counted."""
    steps, max_cycles = 300, 250
    batch = batched_env(1, plant="kinematic", faults=FAULTY, max_cycles=max_cycles, probe="auto")
    env = STACKS[stack](coopfdi_env.parallel_env(plant="kinematic", faults=FAULTY, max_cycles=max_cycles))
    obs_b, infos_b = batch.reset(seed=seed)
    obs_s, infos_s = env.reset(seed=seed)
    assert typed(team_info(infos_b, 0)) == typed(infos_s)
    policy, deferred, meetings = MeetingPolicy(3, seed=seed), 0, 0
    for step in range(steps):
        acts = policy(obs_s)
        obs_b, _, _, trunc_b, infos_b = batch.step(np.stack([acts[a] for a in AGENTS])[None])
        obs_s, _, _, trunc_s, infos_s = env.step(acts)
        assert bool(trunc_b[0]) == trunc_s["robot_0"]
        if trunc_s["robot_0"]:
            assert typed(team_info(infos_b["final_info"], 0)) == typed(infos_s), f"step {step}: last infos differ"
            obs_s, infos_s = env.reset(seed=seed + 1)  # the batch's next episode of team 0
            policy.reset(seed=seed)
        assert np.array_equal(obs_b[0], np.stack([obs_s[a] for a in AGENTS])), f"step {step}"
        assert typed(team_info(infos_b, 0)) == typed(infos_s), f"step {step}: infos differ"
        deferred += int(batch.fdi._l2_idle[0] > 0)
        meetings += len(batch.last_meetings)
        batch.idle_layer2(0)
        assert _diagnoser_state(batch.cooperative[0].diagnoser) == _diagnoser_state(find_diagnoser(env)), step
    assert deferred > 50 and meetings >= 2, (deferred, meetings)  # idle stretches and tests both ran
