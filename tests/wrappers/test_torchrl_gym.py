"""TorchRL's ``GymWrapper`` on every scalar coopfdi gym id, through ``FlatInfo`` (docs/examples.md).

``GymWrapper`` reads no info by default; ``auto_register_info_dict()`` puts every info entry
into the observation spec, which the nested coopfdi infos break and the flat ones pass. Ground
truth must not be there: it is one transform away from a policy's input. On
``coopfdi_env/TeamOptions-v1`` (``MultiDiscrete([7, 7, 7])``) the wrapper is built with
``categorical_action_encoding=True``: one option index per robot, as ``PettingZooWrapper`` gives
by default and as a ``MaskedCategorical`` samples; the masks come from ``info["action_mask"]``.
"""

import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch

import coopfdi_env  # registers the gym ids

pytest.importorskip("torchrl")
from torchrl.envs import ActionMask, Compose, DTypeCastTransform, TransformedEnv  # noqa: E402
from torchrl.envs.libs.gym import GymWrapper  # noqa: E402
from torchrl.envs.utils import check_env_specs  # noqa: E402

from helpers.flat_keys import CONTINUOUS, COOPERATIVE, OPTIONS  # noqa: E402

OPTIONS_ID = "coopfdi_env/TeamOptions-v1"
# id -> (gym.make keywords for a short episode, number of steps in it, robots, the flat info keys)
IDS = {
    "coopfdi_env/SingleRobot-v0": ({"max_episode_steps": 30}, 30, 1, set()),
    "coopfdi_env/CoopRobots-v0": ({"max_episode_steps": 30}, 30, 3, set()),
    "coopfdi_env/TeamDiagnosis-v0": ({"max_episode_steps": 30}, 30, 3, CONTINUOUS | COOPERATIVE),
    "coopfdi_env/SingleDiagnosis-v0": ({"max_episode_steps": 30}, 30, 1, CONTINUOUS),
    OPTIONS_ID: ({"max_cycles": 60}, 6, 3, CONTINUOUS | COOPERATIVE | OPTIONS),  # 10 control steps a decision
}


def _wrapped(env_id, truth=False, infos=True):
    kwargs = IDS[env_id][0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # TorchRL's notes on the gymnasium version it was tested with
        env = GymWrapper(
            coopfdi_env.FlatInfo(gym.make(env_id, **kwargs), truth=truth),
            categorical_action_encoding=env_id == OPTIONS_ID,
        )
        return env.auto_register_info_dict() if infos else env


def _leaf_keys(spec):
    return {"/".join(k) if isinstance(k, tuple) else k for k in spec.keys(include_nested=True, leaves_only=True)}


@pytest.mark.parametrize("env_id", list(IDS))
def test_check_env_specs(env_id):
    """The plain wrapper (no info read) and the one with the infos registered both pass ``check_env_specs``."""
    check_env_specs(_wrapped(env_id, infos=False), seed=0)
    check_env_specs(_wrapped(env_id), seed=0)


@pytest.mark.parametrize("env_id", list(IDS))
def test_specs_hold_the_flat_infos_and_no_truth(env_id):
    """Every FlatInfo key is in the observation spec with a leading robot axis, no ``truth*`` key is in any
    spec, and a rollout across an episode's end (TorchRL's auto-reset) gives finite values."""
    _, n_steps, n_robots, keys = IDS[env_id]
    env = _wrapped(env_id)
    specs = {"obs": env.full_observation_spec, "action": env.full_action_spec}
    specs |= {"reward": env.full_reward_spec, "done": env.full_done_spec, "state": env.full_state_spec}
    for name, spec in specs.items():
        assert not [k for k in _leaf_keys(spec) if k.split("/")[-1].startswith("truth")], name
    assert _leaf_keys(env.full_observation_spec) == keys | {"observation"}
    for key in keys:
        assert env.full_observation_spec[key].shape[0] == n_robots, key
    env.set_seed(0)
    td = env.rollout(n_steps + 3, break_when_any_done=False)
    assert td.batch_size == (n_steps + 3,)
    done = td["next", "done"].squeeze(-1)
    assert done[n_steps - 1] and not done[: n_steps - 1].any()  # the episode's end, then a fresh episode
    for key in keys | {"observation"}:
        assert torch.isfinite(td["next", key].double()).all(), key
    assert torch.isfinite(td["next", "reward"]).all()


def test_truth_only_when_asked():
    """The positive control of the test above: ``FlatInfo(env, truth=True)`` puts the ground truth in the specs."""
    env = _wrapped("coopfdi_env/TeamDiagnosis-v0", truth=True)
    truth = {k for k in _leaf_keys(env.full_observation_spec) if k.startswith("truth")}
    assert truth == {
        "truth_fault",
        "truth_onset_s",
        "truth_onset_s_valid",
        "truth_magnitude",
        "truth_magnitude_valid",
        "truth_in_collision",
    }
    check_env_specs(env, seed=0)


@pytest.mark.parametrize("env_id", ["coopfdi_env/SingleRobot-v0", "coopfdi_env/TeamDiagnosis-v0"])
def test_nested_infos_break_the_info_reader(env_id):
    """Why FlatInfo: without it, registering the infos fails on the nested dicts."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = GymWrapper(gym.make(env_id, **IDS[env_id][0]))
    with pytest.raises((AttributeError, TypeError, ValueError, RuntimeError)):
        env.auto_register_info_dict()


def test_option_masks_through_action_mask():
    """TeamOptions-v1: one categorical option per robot; ``info["action_mask"]`` (int8, (3, 7)) cast to bool
    feeds TorchRL's ``ActionMask``, and its random actions then keep to the env's own masks."""
    base = _wrapped(OPTIONS_ID)
    spec = base.full_action_spec["action"]
    assert spec.shape == (3,) and spec.space.n == 7
    assert base.full_observation_spec["action_mask"].shape == (3, 7)
    env = TransformedEnv(
        base, Compose(DTypeCastTransform(torch.int8, torch.bool, in_keys=["action_mask"]), ActionMask())
    )
    check_env_specs(env, seed=0)
    faults = [{"agent": "robot_0", "fault": "left_wheel_stuck", "onset_s": 0.0}]
    td0 = env.reset(seed=3, options={"faults": faults})
    torch.manual_seed(0)
    td = env.rollout(6, auto_reset=False, tensordict=td0)
    masks, actions = td["action_mask"], td["action"]
    assert masks.dtype == torch.bool and masks.shape == (6, 3, 7)
    assert masks.gather(-1, actions.unsqueeze(-1)).all()
    # the masks are the env's own: replay the episode's actions without TorchRL
    replay = gym.make(OPTIONS_ID, **IDS[OPTIONS_ID][0])
    replay.reset(seed=3, options={"faults": faults})
    for t in range(6):
        assert np.array_equal(masks[t].numpy(), replay.unwrapped.action_masks().reshape(3, 7).astype(bool)), t
        replay.step(actions[t].numpy())
    assert not masks.all()  # some option was masked out somewhere (a probe ran or could not start)
