"""A sonar offset too negative for the close meeting: its clipped tests isolate it, but say nothing
of its size, nor whether it is an offset or a stuck sonar. The robot watches its own sonar at every
step, met or not: once the readings change after the isolating tests, a stuck sonar (one value,
no noise) is ruled out and the kind is ``offset``, of unknown size, the bound kept. The infos show
it at that step, in the scalar stack and in the batch alike.
"""

import numpy as np
import pytest

import coopfdi_env
from coopfdi_env.control.meeting import MeetingPolicy
from coopfdi_env.sim.world import meeting_poses
from coopfdi_env.wrappers import find_diagnoser
from coopfdi_env.wrappers.batched import batched_env, team_info

AGENTS = ("robot_0", "robot_1", "robot_2")


def _fault(kind: str) -> list[dict]:
    magnitude = -0.45 if kind == "offset" else 0.0  # a stuck sonar that reads 0 m, as a clipped one
    return [{"agent": "robot_0", "fault": f"sonar_{kind}", "onset_s": 0.0, "magnitude": magnitude}]


def _env():
    return coopfdi_env.CooperativeFDI(coopfdi_env.parallel_env(plant="kinematic", noise="paper_layer2", max_cycles=400))


def _act(env, turn: bool):
    return {a: np.array([0.3, -0.3] if turn and a == "robot_0" else [0.0, 0.0], np.float32) for a in env.agents}


@pytest.mark.parametrize("kind", ["offset", "stuck"])
def test_readings_that_change_after_the_clipped_tests_make_the_sonar_an_offset_of_unknown_size(kind):
    env = _env()
    env.reset(seed=5, options={"faults": _fault(kind)})
    sim, rng, diag = env.unwrapped.sim, np.random.default_rng(0), find_diagnoser(env)
    for pair in ((0, 1), (0, 2)):  # face to face 0.18 m apart: robot 0's sonar reads 0 m, clipped
        sim.teleport(meeting_poses(rng, pair, 0.18, sim.arena, sim.robot, layout=sim.layout))
        for _ in range(diag.n_readings + 1):
            _, _, _, _, infos = env.step(_act(env, turn=False))
    rep = infos["robot_0"]["fdi"]["cooperative"]["sonar"]
    assert (rep["status"], rep["kind"], rep["magnitude"]) == ("faulty", None, None)
    assert rep["magnitude_max"] < -0.1  # the clipped tests bound the offset: at most minus the gap
    meetings, kinds = len(diag.meetings), []
    for _ in range(40):  # robot 0 turns off its peer: its sonar ranges farther, and reads above 0
        _, _, _, _, infos = env.step(_act(env, turn=True))
        now = infos["robot_0"]["fdi"]["cooperative"]["sonar"]
        assert now == diag.report(0)["sonar"]  # the infos show the statuses of this step
        kinds.append(now["kind"])
    assert len(diag.meetings) == meetings  # no meeting decided it
    end = infos["robot_0"]["fdi"]["cooperative"]["sonar"]
    if kind == "offset":
        assert kinds[0] is None and kinds[-1] == "offset"
        assert (end["status"], end["magnitude"], end["magnitude_max"]) == ("faulty", None, rep["magnitude_max"])
    else:  # a stuck sonar repeats its one value: nothing rules it out
        assert set(kinds) == {None} and end["status"] == "faulty"


def test_the_batch_decides_the_kind_at_the_same_step_as_the_scalar_stack():
    """Exact seed mode, robot 0's sonar offset -0.45 m in both teams, the scripted meetings: every
    step's infos equal the scalar stack's, and a sonar turns ``offset`` of unknown size in the run
    without a meeting at that step (the batch gives its diagnosers their idle steps late)."""
    E, seed, steps = 2, 11, 399
    batch = batched_env(
        E, plant="kinematic", layers="cooperative", seed_mode="exact", max_cycles=400, noise="paper_layer2"
    )
    _, infos_b = batch.reset(seed=seed, options={"faults": _fault("offset")})
    teams = []
    for k in range(E):
        env = _env()
        teams.append([env, *env.reset(seed=seed + k, options={"faults": _fault("offset")})])
    policies = [MeetingPolicy(3, seed=k) for k in range(E)]
    unsized = 0
    for step in range(steps):
        acts = [policies[k](teams[k][1]) for k in range(E)]
        _, _, _, _, infos_b = batch.step(np.stack([np.stack([a[x] for x in AGENTS]) for a in acts]))
        for k, team in enumerate(teams):
            before = team[2]["robot_0"]["fdi"]["cooperative"]["sonar"]
            team[1], _, _, _, team[2] = team[0].step(acts[k])
            assert team_info(infos_b, k) == team[2], f"team {k}, step {step}"
            now = team[2]["robot_0"]["fdi"]["cooperative"]["sonar"]
            met = bool(find_diagnoser(team[0]).last_meetings)
            unsized += before["kind"] is None and now["kind"] == "offset" and now["magnitude"] is None and not met
    assert unsized >= 1
