"""FlatInfo: the infos as fixed-shape numeric arrays; the code tables; PettingZoo, Gymnasium and TorchRL."""

import functools
import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test, parallel_api_test
from pettingzoo.utils.conversions import parallel_to_aec

import coopfdi_env
from coopfdi_env.fdi import KINDS, PROBE_STATES, STATUSES
from coopfdi_env.fdi.models import HYPOTHESES
from coopfdi_env.sim.faults import FAULTS, FaultDistribution
from coopfdi_env.sim.world import meeting_poses
from coopfdi_env.task.faults import TaskFaults
from coopfdi_env.wrappers import (
    FAULT_CODES,
    KIND_CODES,
    PROBE_CODES,
    STATUS_CODES,
    WITHDRAW_CODES,
    ContinuousFDI,
    CooperativeFDI,
    FlatInfo,
    GymFlatInfo,
    ParallelFlatInfo,
)
from coopfdi_env.wrappers import flat_info as flat_info_module

from helpers.flat_keys import CONTINUOUS, COOPERATIVE, OPTIONS

FlatTruth = functools.partial(FlatInfo, truth=True)  # the full schema, the ground truth included

TRUTH = {"truth_fault", "truth_onset_s", "truth_magnitude", "truth_in_collision"}
TRUTH |= {"truth_onset_s_valid", "truth_magnitude_valid"}
# the numbers that can be missing: 0.0 then, beside <key>_valid False
OPTIONAL = ["truth_onset_s", "truth_magnitude"] + [
    f"cooperative_{s}_{k}" for s in ("sonar", "compass") for k in ("magnitude", "magnitude_max")
]

STACKS = {
    "core": (lambda: coopfdi_env.parallel_env(max_cycles=60), TRUTH),
    "continuous": (lambda: ContinuousFDI(coopfdi_env.parallel_env(max_cycles=60), probe="auto"), TRUTH | CONTINUOUS),
    "cooperative": (lambda: CooperativeFDI(coopfdi_env.parallel_env(max_cycles=60)), TRUTH | COOPERATIVE),
    "coop_of_cont": (
        lambda: CooperativeFDI(ContinuousFDI(coopfdi_env.parallel_env(max_cycles=60), probe="policy")),
        TRUTH | CONTINUOUS | COOPERATIVE,
    ),
    "cont_of_coop": (
        lambda: ContinuousFDI(CooperativeFDI(coopfdi_env.parallel_env(max_cycles=60)), probe="auto"),
        TRUTH | CONTINUOUS | COOPERATIVE,
    ),
    "task": (lambda: coopfdi_env.make_task_parallel_env(max_cycles=60), TRUTH | CONTINUOUS | COOPERATIVE),
}
GYM_STACKS = {
    "single": (lambda: gym.make("coopfdi_env/SingleRobot-v0", max_episode_steps=60), TRUTH, 1),
    "single_continuous": (
        lambda: ContinuousFDI(gym.make("coopfdi_env/SingleRobot-v0", max_episode_steps=60), probe="auto"),
        TRUTH | CONTINUOUS,
        1,
    ),
    "team_both": (
        lambda: ContinuousFDI(CooperativeFDI(gym.make("coopfdi_env/CoopRobots-v0", max_episode_steps=60))),
        TRUTH | CONTINUOUS | COOPERATIVE,
        3,
    ),
    "team_task": (
        lambda: gym.make("coopfdi_env/TeamDiagnosis-v0", max_cycles=60, max_episode_steps=60),
        TRUTH | CONTINUOUS | COOPERATIVE,
        3,
    ),
    "single_task": (
        lambda: gym.make("coopfdi_env/SingleDiagnosis-v0", max_cycles=60, max_episode_steps=60),
        TRUTH | CONTINUOUS,
        1,
    ),
}
SHAPES = {"continuous_probabilities": (8,), "action_mask": (7,)}
DTYPES = {"truth_onset_s": np.float64, "truth_magnitude": np.float64, "continuous_probabilities": np.float64}
DTYPES |= {k: np.float64 for k in COOPERATIVE if k.endswith(("magnitude", "magnitude_max"))}
DTYPES |= {
    k: np.bool_
    for k in ("truth_in_collision", "continuous_detected", "continuous_virtual_bumper", "continuous_rate_dropped")
}
DTYPES |= {f"{k}_valid": np.bool_ for k in OPTIONAL}
DTYPES |= {"action_mask": np.int8}
SCENARIO_FAULTS = [
    {"agent": "robot_0", "fault": "left_wheel_stuck", "onset_s": 0.3},
    {"agent": "robot_2", "fault": "sonar_offset", "onset_s": 0.0, "magnitude": 0.3},
]


def _dtype(key):
    return np.dtype(DTYPES.get(key, np.int64))


def _random_actions(env, rng):
    return {a: rng.uniform(-1, 1, env.action_space(a).shape).astype(np.float32) for a in env.agents}


def _decode(table, code):
    return list(table)[int(code)]


def _optional(row, key):
    """The nested value ``row[key]`` stands for: None where ``<key>_valid`` is False (and the value 0.0)."""
    if bool(row[f"{key}_valid"]):
        return float(row[key])
    assert float(row[key]) == 0.0, key
    return None


def _no_nan(info):
    for key, value in info.items():
        assert np.isfinite(value).all(), key


# ------------------------------------------------------------------------------------------
# The code tables
# ------------------------------------------------------------------------------------------


def _doc_table(heading: str) -> dict[int, str]:
    """The rows "| code | name |" of the docstring table that follows ``heading``."""
    doc = flat_info_module.__doc__
    block = doc[doc.index(heading) :].split("\n\n")[1]
    rows = re.findall(r"^\| (\d+) \| (\w+) \|$", block, flags=re.M)
    return {int(code): name for code, name in rows}


def test_code_tables_come_from_the_name_tuples():
    assert FAULT_CODES == {name: code for code, name in enumerate((None, *FAULTS))}
    assert PROBE_CODES == {name: code for code, name in enumerate(PROBE_STATES)}
    assert STATUS_CODES == {name: code for code, name in enumerate(STATUSES)}
    assert KIND_CODES == {name: code for code, name in enumerate((None, *KINDS))}
    # layer 1's hypotheses H1..H7 carry the codes 1..7 of the faults they stand for
    assert [FAULT_CODES[h] for h in HYPOTHESES[1:]] == list(range(1, 8))
    assert list(FAULT_CODES)[FAULT_CODES["compass_stuck"]] == "compass_stuck"  # decoding by position


@pytest.mark.parametrize(
    "name, table",
    [("FAULT_CODES", FAULT_CODES), ("PROBE_CODES", PROBE_CODES), ("STATUS_CODES", STATUS_CODES)]
    + [("KIND_CODES", KIND_CODES)],
)
def test_the_manual_tables_are_the_constants(name, table):
    assert _doc_table(f"``{name}`` (``") == {code: str(name) for name, code in table.items()}


def test_exports():
    assert coopfdi_env.FlatInfo is FlatInfo
    assert "FlatInfo" in coopfdi_env.__all__
    for name in ("FlatInfo", "FAULT_CODES", "PROBE_CODES", "STATUS_CODES", "KIND_CODES"):
        assert name in coopfdi_env.wrappers.__all__


# ------------------------------------------------------------------------------------------
# The info contract
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", list(STACKS))
def test_same_keys_shapes_dtypes_every_step_fresh_arrays(name):
    make, keys = STACKS[name]
    env = FlatTruth(make())
    assert isinstance(env, ParallelFlatInfo)
    assert set(env.flatten.fields) == keys
    _, infos = env.reset(seed=2)
    rng = np.random.default_rng(2)
    seen, kept = set(), []  # kept alive, so that no id is reused
    for step in range(62):  # through the truncation at 60 and into a new episode
        assert set(infos) == set(env.possible_agents)
        for info in infos.values():
            assert set(info) == keys
            for key, value in info.items():
                assert type(value) is np.ndarray, key
                assert value.shape == SHAPES.get(key, ()) and value.dtype == _dtype(key), key
                assert np.isfinite(value).all(), key  # no NaN, no inf
                assert id(value) not in seen  # a fresh array every call, for every agent
                seen.add(id(value))
                kept.append(value)
        if not env.agents:
            _, infos = env.reset()
            assert step == 60  # after the 60th step
            continue
        *_, infos = env.step(_random_actions(env, rng))


@pytest.mark.parametrize("probe", ["off", "auto"])
def test_flat_values_are_the_nested_infos(probe):
    """Side by side with the un-flattened stack: every entry decodes to the nested value it comes from."""

    def make():
        core = coopfdi_env.parallel_env(noise="paper_layer2", max_cycles=200)
        return ContinuousFDI(CooperativeFDI(core), probe=probe)

    nested, flat = make(), FlatTruth(make())
    seen = {key: set() for key in TRUTH | CONTINUOUS | COOPERATIVE}
    outs = [e.reset(seed=1, options={"faults": SCENARIO_FAULTS}) for e in (nested, flat)]
    rng = np.random.default_rng(1)
    for step in range(36):
        if step % 6 == 0:  # the three pairs meet in turn, twice
            pair = [(0, 1), (1, 2), (0, 2)][(step // 6) % 3]
            sim = nested.unwrapped.sim
            poses = meeting_poses(rng, pair, 0.18, sim.arena, sim.robot, layout=sim.layout)
            for e in (nested, flat):
                e.unwrapped.sim.teleport(poses)
        for agent in nested.possible_agents:
            raw, row = outs[0][-1][agent], outs[1][-1][agent]
            truth, cont, coop = raw["truth"], raw["fdi"]["continuous"], raw["fdi"]["cooperative"]
            assert _decode(FAULT_CODES, row["truth_fault"]) == truth["fault"]
            assert _optional(row, "truth_onset_s") == truth["onset_s"]
            assert _optional(row, "truth_magnitude") == truth["magnitude"]
            assert bool(row["truth_in_collision"]) is truth["in_collision"]
            assert row["continuous_probabilities"].tolist() == cont["probabilities"]
            assert bool(row["continuous_detected"]) is cont["detected"]
            assert _decode(FAULT_CODES, row["continuous_isolated"]) == cont["isolated"]
            assert _decode(PROBE_CODES, row["continuous_probe"]) == cont["probe"]
            assert bool(row["continuous_virtual_bumper"]) is cont["virtual_bumper"]
            assert bool(row["continuous_rate_dropped"]) is (cont["rate_channel"] == "dropped")
            assert _decode(FAULT_CODES, row["continuous_withdrawn"]) == cont["withdrawn"]
            assert _decode(WITHDRAW_CODES, row["continuous_withdrawn_reason"]) == cont["withdrawn_reason"]
            for sensor in ("sonar", "compass"):
                rep = coop[sensor]
                assert _decode(STATUS_CODES, row[f"cooperative_{sensor}_status"]) == rep["status"]
                assert _decode(KIND_CODES, row[f"cooperative_{sensor}_kind"]) == rep["kind"]
                assert _optional(row, f"cooperative_{sensor}_magnitude") == rep["magnitude"]
                assert _optional(row, f"cooperative_{sensor}_magnitude_max") == rep["magnitude_max"]
            _no_nan(row)
            for key, value in row.items():
                seen[key].add(None if value.ndim else float(value))
        # robot_0 drives (its stuck wheel shows) while it is not in the pair meeting
        actions = {a: np.zeros(2, np.float32) for a in nested.possible_agents}
        if 0 not in pair:
            actions["robot_0"] = np.array([0.6, 0.6], np.float32)
        outs = [e.step(actions) for e in (nested, flat)]
    # the scenario moved every kind of entry: a detection, then an isolation (probe "off") or a
    # probe (probe "auto"), a faulty sensor with its offset
    assert FAULT_CODES["left_wheel_stuck"] in seen["truth_fault"] and 0.0 in seen["truth_fault"]
    assert 1.0 in seen["continuous_detected"]
    if probe == "off":
        assert FAULT_CODES["left_wheel_stuck"] in seen["continuous_isolated"]
    else:
        assert PROBE_CODES["running"] in seen["continuous_probe"]
    assert STATUS_CODES["faulty"] in seen["cooperative_sonar_status"]
    assert KIND_CODES["offset"] in seen["cooperative_sonar_kind"]
    assert 1.0 in seen["cooperative_sonar_magnitude_valid"]
    assert 0.0 in seen["cooperative_compass_magnitude_valid"]
    assert 0.0 in seen["truth_onset_s_valid"] and 1.0 in seen["truth_onset_s_valid"]


# ------------------------------------------------------------------------------------------
# Conformance: PettingZoo, Gymnasium
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["cont_of_coop", "task"])
def test_parallel_api(name):
    parallel_api_test(FlatTruth(STACKS[name][0]()), num_cycles=100)


@pytest.mark.parametrize("name", ["core", "coop_of_cont", "task"])
def test_aec_api(name):
    api_test(parallel_to_aec(FlatTruth(STACKS[name][0]())), num_cycles=100)


@pytest.mark.parametrize("name", list(GYM_STACKS))
def test_gym_keys_have_a_robot_axis(name):
    make, keys, n = GYM_STACKS[name]
    env = FlatTruth(make())
    assert isinstance(env, GymFlatInfo)
    _, info = env.reset(seed=3)
    nested = make()
    _, raw = nested.reset(seed=3)
    for step in range(60):
        assert set(info) == keys
        for key, value in info.items():
            assert type(value) is np.ndarray and value.shape == (n, *SHAPES.get(key, ())), key
            assert value.dtype == _dtype(key) and np.isfinite(value).all(), key
        for i in range(n):  # row i is robot i's entry, exactly the parallel flattener's
            row = env.flatten(raw[f"robot_{i}"])
            assert all(np.array_equal(info[k][i], row[k]) for k in keys)
        action = env.action_space.sample()
        *_, truncated, info = env.step(action)
        *_, raw_truncated, raw = nested.step(action)
        assert truncated == raw_truncated == (step == 59)


def test_gym_checkers():
    # A stack where every robot has a slip from the start (onset and magnitude known); the missing
    # values (no NaN since v1) are checked in test_gym_checkers_on_missing_values below.
    slips = FaultDistribution(
        p_healthy=0.0, p_actuator=1.0, p_sensor=0.0, onset_range_s=(0.0, 0.0), actuator_faults=("right_wheel_slip",)
    )
    base = gym.make("coopfdi_env/CoopRobots-v0", faults=slips).unwrapped
    env = FlatTruth(ContinuousFDI(base, probe="policy", observe=True))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "the environment is wrapped": it is the point
        check_env(env, skip_render_check=True)
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    sb3_checker.check_env(env, warn=True)


def test_gym_checkers_on_missing_values():
    """No NaN: check_env's step-determinism check (np.allclose on the infos) passes with healthy robots,
    whose onset, magnitude and layer-2 magnitudes are all missing."""
    healthy = FaultDistribution(p_healthy=1.0, p_actuator=0.0, p_sensor=0.0)
    base = gym.make("coopfdi_env/CoopRobots-v0", faults=healthy).unwrapped
    env = FlatTruth(ContinuousFDI(CooperativeFDI(base), probe="policy", observe=True))
    _, info = env.reset(seed=0)
    assert not info["truth_onset_s_valid"].any() and not info["cooperative_sonar_magnitude_valid"].any()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env, skip_render_check=True)


# ------------------------------------------------------------------------------------------
# The option layer
# ------------------------------------------------------------------------------------------

OPTION_FAULTS = [
    {"agent": "robot_1", "fault": "right_wheel_stuck", "onset_s": 1.0},
    {"agent": "robot_2", "fault": "sonar_offset", "onset_s": 0.0, "magnitude": 0.3},
]


def _masked_choice(rng, mask):
    return int(rng.choice(np.flatnonzero(mask)))


def _check_against_nested(row, raw):
    """One robot's flat info against the nested one it comes from (the option layer's infos)."""
    truth, coop = raw["truth"], raw["fdi"]["cooperative"]
    assert _decode(FAULT_CODES, row["truth_fault"]) == truth["fault"]
    for key, value in (("truth_onset_s", truth["onset_s"]), ("truth_magnitude", truth["magnitude"])):
        assert bool(row[f"{key}_valid"]) is (value is not None) and _optional(row, key) == value, key
    for sensor in ("sonar", "compass"):
        for k in ("magnitude", "magnitude_max"):
            key, value = f"cooperative_{sensor}_{k}", coop[sensor][k]
            assert bool(row[f"{key}_valid"]) is (value is not None) and _optional(row, key) == value, key
    assert row["continuous_probabilities"].tolist() == raw["fdi"]["continuous"]["probabilities"]
    assert np.array_equal(row["action_mask"], raw["action_mask"]) and row["action_mask"].dtype == np.int8
    assert int(row["options_steps"]) == (raw["options"]["steps"] if "options" in raw else 0)


def test_option_layer_parallel():
    make = lambda: coopfdi_env.make_options_parallel_env(max_cycles=60)  # noqa: E731
    env, nested = FlatTruth(make()), make()
    assert isinstance(env, ParallelFlatInfo)
    keys = TRUTH | CONTINUOUS | COOPERATIVE | OPTIONS
    assert set(env.flatten.fields) == keys and env.flatten.n_options == 7
    rng = np.random.default_rng(5)
    seen = {key: set() for key in keys}
    for episode in range(2):
        options = {"faults": OPTION_FAULTS} if episode == 0 else None
        (_, infos), (_, raw) = (
            env.reset(seed=5 + episode, options=options),
            nested.reset(seed=5 + episode, options=options),
        )
        for step in range(7):  # 6 decisions of 10 control steps each: through the truncation
            masks = env.unwrapped.action_masks()
            assert set(infos) == set(env.possible_agents)
            for agent, info in infos.items():
                assert set(info) == keys
                for key, value in info.items():
                    assert type(value) is np.ndarray and value.shape == SHAPES.get(key, ()), key
                    assert value.dtype == _dtype(key) and np.isfinite(value).all(), key
                    seen[key].add(None if value.ndim else float(value))
                assert np.array_equal(info["action_mask"], masks[agent])
                _check_against_nested(info, raw[agent])
            if not env.agents:
                assert step == 6
                break
            actions = {a: _masked_choice(rng, masks[a]) for a in env.agents}
            *_, infos = env.step(actions)
            *_, raw = nested.step(actions)
    # missing and present values both came by; the steps of a decision, and none after a reset
    for key in ("truth_onset_s_valid", "truth_magnitude_valid"):
        assert seen[key] == {0.0, 1.0}, key
    assert 0.0 in seen["cooperative_compass_magnitude_valid"]
    assert seen["options_steps"] == {0.0, 10.0}


def test_option_layer_gym():
    env = FlatTruth(gym.make("coopfdi_env/TeamOptions-v1", max_cycles=60))
    assert isinstance(env, GymFlatInfo)
    keys = TRUTH | CONTINUOUS | COOPERATIVE | OPTIONS
    _, info = env.reset(seed=6, options={"faults": OPTION_FAULTS})
    rng = np.random.default_rng(6)
    for step in range(6):
        assert set(info) == keys
        for key, value in info.items():
            assert type(value) is np.ndarray and value.shape == (3, *SHAPES.get(key, ())), key
            assert value.dtype == _dtype(key) and np.isfinite(value).all(), key
        masks = env.unwrapped.action_masks()  # sb3-contrib's flat layout
        assert np.array_equal(info["action_mask"], masks.reshape(3, 7))
        assert info["truth_onset_s_valid"].tolist() == [False, True, True]
        assert info["truth_onset_s"].tolist() == [0.0, 1.0, 0.0]
        action = np.array([_masked_choice(rng, m) for m in masks.reshape(3, 7)])
        *_, truncated, info = env.step(action)
        assert truncated == (step == 5)
        assert info["options_steps"].tolist() == [10, 10, 10]


def test_option_layer_checkers():
    parallel_api_test(FlatTruth(coopfdi_env.make_options_parallel_env(max_cycles=100)), num_cycles=20)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "the environment is wrapped": it is the point
        check_env(FlatTruth(gym.make("coopfdi_env/TeamOptions-v1", max_cycles=100)), skip_render_check=True)
        # healthy robots: every number that can be missing is (0.0, <key>_valid False), and no NaN
        # breaks the step-determinism check
        env = FlatTruth(coopfdi_env.task.options.make_options_gym_env(max_cycles=100, faults=TaskFaults(1.0, 0.0, 0.0)))
        check_env(env, skip_render_check=True)
    _, info = env.reset(seed=0)
    assert not any(info[f"{key}_valid"].any() for key in OPTIONAL)


def test_no_ground_truth_by_default():
    """Without ``truth=True`` no flat info holds a ``truth_*`` key: the parallel env, a gym stack and the
    option layer; ``truth`` must be a bool."""
    envs = [
        FlatInfo(CooperativeFDI(ContinuousFDI(coopfdi_env.parallel_env(max_cycles=20)))),
        FlatInfo(coopfdi_env.make_options_parallel_env(max_cycles=30)),
    ]
    for env in envs:
        _, infos = env.reset(seed=3)
        for _ in range(3):
            assert all(not k.startswith("truth") for info in infos.values() for k in info)
            _, _, _, _, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
    gym_env = FlatInfo(ContinuousFDI(gym.make("coopfdi_env/CoopRobots-v0")))
    _, info = gym_env.reset(seed=3)
    assert info and not [k for k in info if k.startswith("truth")]
    assert set(FlatTruth(coopfdi_env.parallel_env()).reset(seed=3)[1]["robot_0"]) == TRUTH
    with pytest.raises(TypeError, match="truth"):
        FlatInfo(coopfdi_env.parallel_env(), truth="yes")


def test_bad_input():
    with pytest.raises(TypeError, match="coopfdi env"):
        FlatTruth(gym.make("CartPole-v1"))
    env = FlatTruth(coopfdi_env.parallel_env())
    with pytest.raises(ValueError, match="already wrapped in FlatInfo"):
        FlatTruth(env)
    with pytest.raises(ValueError, match="already wrapped in FlatInfo"):
        FlatTruth(FlatTruth(gym.make("coopfdi_env/SingleRobot-v0")))
    env.reset(seed=0)  # still usable
    env.step({a: np.zeros(2, np.float32) for a in env.agents})
    with pytest.raises(ValueError, match="already wrapped in FlatInfo"):  # FlatInfo twice on the option layer
        FlatTruth(FlatTruth(coopfdi_env.make_options_parallel_env(max_cycles=30)))
    with pytest.raises(TypeError, match="params: expected an OptionParams"):  # no task env under the option layer
        coopfdi_env.task.options.ParallelTeamOptions(FlatTruth(coopfdi_env.make_task_parallel_env()))


# ------------------------------------------------------------------------------------------
# TorchRL
# ------------------------------------------------------------------------------------------


def _torchrl_env(stack, flat=FlatTruth):
    pytest.importorskip("torchrl")
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # TorchRL warns that it is tested with PettingZoo 1.24.3
        # The robots share their spaces and live and end together: one group ("robot", TorchRL's
        # default grouping by name), no agent mask; Box actions, so categorical_actions is moot.
        return PettingZooWrapper(env=flat(stack), use_mask=False, done_on_any=True, return_state=False)


TORCHRL_STACKS = {
    "layers": lambda: CooperativeFDI(ContinuousFDI(coopfdi_env.parallel_env(max_cycles=80))),
    "task": lambda: coopfdi_env.make_task_parallel_env(max_cycles=80),
}


@pytest.mark.parametrize("name", list(TORCHRL_STACKS))
def test_torchrl_specs_and_rollout(name):
    from torchrl.envs.utils import check_env_specs

    env = _torchrl_env(TORCHRL_STACKS[name]())
    assert env.group_map == {"robot": ["robot_0", "robot_1", "robot_2"]}
    check_env_specs(env, seed=0)
    td = env.rollout(50)
    assert td.batch_size == (50,)
    assert set(td["next", "robot", "info"].keys()) == TRUTH | CONTINUOUS | COOPERATIVE
    assert td["next", "robot", "info", "continuous_probabilities"].shape == (50, 3, 8)
    assert td["next", "robot", "observation"].shape == (50, 3, env.observation_spec["robot", "observation"].shape[-1])


@pytest.mark.parametrize(
    "make, keys",
    [
        (lambda: coopfdi_env.parallel_env(max_cycles=40), set()),
        (lambda: ContinuousFDI(coopfdi_env.parallel_env(max_cycles=40)), CONTINUOUS),
        (lambda: CooperativeFDI(coopfdi_env.parallel_env(max_cycles=40)), COOPERATIVE),
    ],
    ids=["core", "continuous", "cooperative"],
)
def test_torchrl_specs_on_the_other_stacks(make, keys):
    """The core env and each layer alone: specs pass, the infos hold that stack's keys (no truth)."""
    from torchrl.envs.utils import check_env_specs

    env = _torchrl_env(make(), flat=FlatInfo)
    check_env_specs(env, seed=0)
    td = env.rollout(10)
    info = td["next", "robot"].get("info", None)
    assert (set() if info is None else set(info.keys())) == keys


@pytest.mark.parametrize("name", list(TORCHRL_STACKS))
def test_torchrl_specs_hold_no_truth_by_default(name):
    """``FlatInfo(env)``: no ground truth anywhere in TorchRL's specs or rollout (it is one transform
    away from a policy's input there); the FDI layers' entries are all there."""
    env = _torchrl_env(TORCHRL_STACKS[name](), flat=FlatInfo)
    keys = {"/".join(k) for k in env.full_observation_spec.keys(include_nested=True, leaves_only=True)}
    assert not [k for k in keys if "truth" in k]
    td = env.rollout(10)
    assert set(td["next", "robot", "info"].keys()) == CONTINUOUS | COOPERATIVE


@pytest.mark.parametrize("name", list(TORCHRL_STACKS))
def test_torchrl_info_values_in_a_known_fault_scenario(name):
    """The rollout's info entries are the flat infos of the same episode replayed without TorchRL (float32)."""
    import torch

    faults = [
        {"agent": "robot_1", "fault": "right_wheel_stuck", "onset_s": 1.0},
        {"agent": "robot_2", "fault": "compass_offset", "onset_s": 0.5, "magnitude": 20.0},
    ]
    env = _torchrl_env(TORCHRL_STACKS[name]())
    td0 = env.reset(seed=4, options={"faults": faults})
    info0 = td0["robot", "info"]
    assert info0["truth_fault"].tolist() == [0.0, FAULT_CODES["right_wheel_stuck"], FAULT_CODES["compass_offset"]]
    assert info0["truth_onset_s"].tolist() == [0.0, 1.0, 0.5]
    assert info0["truth_onset_s_valid"].tolist() == [False, True, True]
    assert info0["truth_magnitude"].tolist() == [0.0, 0.0, 20.0]
    assert info0["truth_magnitude_valid"].tolist() == [False, False, True]
    torch.manual_seed(0)
    td = env.rollout(50, auto_reset=False, tensordict=td0)
    assert td.batch_size == (50,)

    replay = FlatTruth(TORCHRL_STACKS[name]())
    _, infos = replay.reset(seed=4, options={"faults": faults})
    agents = replay.possible_agents
    for t in range(50):
        actions = {a: td["robot", "action"][t, i].numpy() for i, a in enumerate(agents)}
        *_, infos = replay.step(actions)
        for key, column in td["next", "robot", "info"].items():
            expected = np.stack([infos[a][key] for a in agents]).astype(np.float32)
            assert np.array_equal(column[t].numpy(), expected), (t, key)
    # the episode did what the faults say: robot_1's wheel is stuck from 1 s on, and layer 1 saw it
    truth = td["next", "robot", "info", "truth_fault"]
    assert (truth[:, 1] == FAULT_CODES["right_wheel_stuck"]).all() and (truth[:, 0] == 0).all()
    assert td["next", "robot", "info", "continuous_detected"][:, 1].any()


def test_torchrl_option_layer():
    """Discrete(7) per robot: TorchRL's categorical actions (its default); it lifts info["action_mask"] out of
    the infos into ("robot", "action_mask") (bool), the masks FlatInfo gives."""
    from torchrl.envs.utils import check_env_specs

    env = _torchrl_env(coopfdi_env.make_options_parallel_env(max_cycles=100))
    assert env.group_map == {"robot": ["robot_0", "robot_1", "robot_2"]}
    assert env.full_action_spec["robot", "action"].space.n == 7
    check_env_specs(env, seed=0)
    td0 = env.reset(seed=3, options={"faults": OPTION_FAULTS})
    td = env.rollout(10, auto_reset=False, tensordict=td0)
    assert td.batch_size == (10,)
    assert set(td["next", "robot", "info"].keys()) == TRUTH | CONTINUOUS | COOPERATIVE | {"options_steps"}
    assert td["next", "robot", "action_mask"].shape == (10, 3, 7)

    replay = FlatTruth(coopfdi_env.make_options_parallel_env(max_cycles=100))
    _, infos = replay.reset(seed=3, options={"faults": OPTION_FAULTS})
    agents = replay.possible_agents
    assert td0["robot", "action_mask"].numpy().tolist() == [
        infos[a]["action_mask"].astype(bool).tolist() for a in agents
    ]
    for t in range(10):
        *_, infos = replay.step({a: int(td["robot", "action"][t, i]) for i, a in enumerate(agents)})
        masks = np.stack([infos[a]["action_mask"] for a in agents]).astype(bool)
        if not replay.agents:  # the episode's end: TorchRL sets every done agent's mask to all True
            assert t == 9 and td["next", "robot", "action_mask"][t].all()
        else:
            assert np.array_equal(td["next", "robot", "action_mask"][t].numpy(), masks), t
        # TorchRL's random actions keep to the masks (it updates its action spec's mask from them)
        chosen = td["robot", "action"][t].numpy()
        assert td["robot", "action_mask"][t].numpy()[np.arange(3), chosen].all(), t
        for key, column in td["next", "robot", "info"].items():
            expected = np.stack([infos[a][key] for a in agents]).astype(np.float32)
            assert np.array_equal(column[t].numpy(), expected), (t, key)
