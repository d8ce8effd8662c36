"""MAPPO with TorchRL on coopfdi's task (three robots, one shared policy, a centralised critic).

The structure is that of TorchRL's multi-agent PPO tutorial: the PettingZoo env through
``PettingZooWrapper``, a ``ProbabilisticActor`` over a ``MultiAgentMLP`` (parameters shared by the
robots, each acting on its own observation), a ``MultiAgentMLP`` critic that sees every robot's
observation (``centralised=True``: MAPPO; ``--ippo`` for IPPO), ``ClipPPOLoss`` with GAE, a
``SyncDataCollector`` and a ``ReplayBuffer`` sampled without replacement.

``--env task``: the task's parallel env (``coopfdi_env.make_task_parallel_env``): per robot a Box
observation (its layout: the docstring of ``coopfdi_env/task/env.py``) and a ``Box(-1, 1, (3,))`` action (two wheel
speeds and the probe request), so a ``TanhNormal`` policy.

``--env options``: the option layer (``coopfdi_env.make_options_parallel_env``, docs/options.md):
``Discrete(7)`` per robot, one decision every 10 control steps. TorchRL lifts the robots' masks out
of the infos into ``("robot", "action_mask")``; the policy is a ``MaskedCategorical`` over them, so
it never chooses an option the env forbids (the loss recomputes its log-probabilities under the
same masks).

``FlatInfo`` (its manual: the docstring of ``coopfdi_env/wrappers/flat_info.py``) flattens the nested infos that
TorchRL could not take, and keeps the ground truth out of them: TorchRL puts every info entry in
the tensordict next to the observation. The policy and the critic read ``("robot",
"observation")`` alone, scaled to [-1, 1] from the observation space's bounds (``ObservationNorm``).

Each iteration prints the mean episode reward per robot over the episodes that ended in that
batch (``nan`` with ``episodes 0`` when none did: give ``--frames-per-batch`` at least one
episode, ``--max-cycles`` control steps for ``task``, ``--max-cycles / 10`` decisions for
``options``)::

    PYTHONPATH=. python examples/torchrl_mappo.py --env task --iterations 10
    PYTHONPATH=. python examples/torchrl_mappo.py --env options --iterations 10

See docs/examples.md for the options and quick-run commands.
"""

from __future__ import annotations

import argparse
import math
import time
import warnings

import torch
from tensordict.nn import TensorDictModule
from tensordict.nn.distributions import NormalParamExtractor
from torch import nn
from torchrl.data.replay_buffers import ReplayBuffer
from torchrl.data.replay_buffers.samplers import SamplerWithoutReplacement
from torchrl.data.replay_buffers.storages import LazyTensorStorage
from torchrl.envs import Compose, InitTracker, ObservationNorm, RewardSum, TransformedEnv
from torchrl.envs.libs.pettingzoo import PettingZooWrapper
from torchrl.modules import MaskedCategorical, MultiAgentMLP, ProbabilisticActor, TanhNormal
from torchrl.objectives import ClipPPOLoss, ValueEstimators

import coopfdi_env

try:  # TorchRL 0.15 calls its single-process collector Collector (SyncDataCollector before)
    from torchrl.collectors import Collector as SyncDataCollector
except ImportError:
    from torchrl.collectors import SyncDataCollector

GROUP = "robot"  # TorchRL's group of the three robots (grouped by name; they share their spaces)
DECISION_STEPS = 10  # control steps per decision of the option layer (its default OptionParams)


def make_env(kind: str, max_cycles: int, seed: int) -> TransformedEnv:
    """The coopfdi stack as a TorchRL env, with the observation scaled and the episode reward summed."""
    if kind == "task":
        stack = coopfdi_env.make_task_parallel_env(max_cycles=max_cycles)
    else:
        stack = coopfdi_env.make_options_parallel_env(max_cycles=max_cycles)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # TorchRL notes the PettingZoo version it was tested with
        # one group, no agent mask: the robots live and end together (done_on_any); no global state
        base = PettingZooWrapper(
            env=coopfdi_env.FlatInfo(stack), use_mask=False, done_on_any=True, return_state=False, seed=seed
        )
    # scale every observation entry to [-1, 1] from the Box's bounds (all finite in coopfdi)
    space = base.observation_spec[GROUP, "observation"].space
    low, high = space.low[0], space.high[0]  # the robots share their space
    if not (torch.isfinite(low).all() and torch.isfinite(high).all()):
        raise ValueError("the observation space has unbounded entries; ObservationNorm needs finite bounds here")
    loc, scale = (high + low) / 2, ((high - low) / 2).clamp_min(1e-6)
    return TransformedEnv(
        base,
        Compose(
            ObservationNorm(loc=loc, scale=scale, in_keys=[(GROUP, "observation")], standard_normal=True),
            RewardSum(in_keys=[base.reward_key], out_keys=[(GROUP, "episode_reward")]),
            InitTracker(),  # "is_init", which TorchRL 0.15's collector asks of every env (FutureWarning otherwise)
        ),
    )


def make_policy(env: TransformedEnv, kind: str, num_cells: int) -> ProbabilisticActor:
    """One actor network shared by the robots (``share_params=True``), each reading its own observation."""
    n_agents = env.observation_spec[GROUP, "observation"].shape[0]
    obs_dim = env.observation_spec[GROUP, "observation"].shape[-1]
    action_spec = env.full_action_spec_unbatched[GROUP, "action"]
    common = dict(n_agents=n_agents, centralised=False, share_params=True, depth=2, num_cells=num_cells)
    if kind == "task":
        act_dim = action_spec.shape[-1]
        net = nn.Sequential(
            MultiAgentMLP(n_agent_inputs=obs_dim, n_agent_outputs=2 * act_dim, activation_class=nn.Tanh, **common),
            NormalParamExtractor(),  # (loc, scale) with scale > 0
        )
        module = TensorDictModule(net, in_keys=[(GROUP, "observation")], out_keys=[(GROUP, "loc"), (GROUP, "scale")])
        return ProbabilisticActor(
            module=module,
            spec=env.full_action_spec_unbatched,
            in_keys=[(GROUP, "loc"), (GROUP, "scale")],
            out_keys=[(GROUP, "action")],
            distribution_class=TanhNormal,
            distribution_kwargs={"low": action_spec.space.low, "high": action_spec.space.high},
            return_log_prob=True,
            log_prob_key=(GROUP, "action_log_prob"),
        )
    n_options = action_spec.space.n
    net = MultiAgentMLP(n_agent_inputs=obs_dim, n_agent_outputs=n_options, activation_class=nn.Tanh, **common)
    module = TensorDictModule(net, in_keys=[(GROUP, "observation")], out_keys=[(GROUP, "logits")])
    return ProbabilisticActor(
        module=module,
        spec=env.full_action_spec_unbatched,
        in_keys={"logits": (GROUP, "logits"), "mask": (GROUP, "action_mask")},
        out_keys=[(GROUP, "action")],
        distribution_class=MaskedCategorical,
        return_log_prob=True,
        log_prob_key=(GROUP, "action_log_prob"),
    )


def make_critic(env: TransformedEnv, centralised: bool, num_cells: int) -> TensorDictModule:
    """A value per robot; ``centralised``: each value reads every robot's observation (MAPPO)."""
    n_agents, obs_dim = env.observation_spec[GROUP, "observation"].shape
    net = MultiAgentMLP(
        n_agent_inputs=obs_dim,
        n_agent_outputs=1,
        n_agents=n_agents,
        centralised=centralised,
        share_params=True,
        depth=2,
        num_cells=num_cells,
        activation_class=nn.Tanh,
    )
    return TensorDictModule(net, in_keys=[(GROUP, "observation")], out_keys=[(GROUP, "state_value")])


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", choices=("task", "options"), default="task", help="the task env or the option layer")
    p.add_argument("--iterations", type=int, default=10, help="collection + training iterations")
    p.add_argument(
        "--frames-per-batch",
        type=int,
        default=None,
        help="env steps per iteration (decisions for options); default: two episodes",
    )
    p.add_argument("--max-cycles", type=int, default=300, help="control steps per episode (the task's default)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--epochs", type=int, default=4, help="passes over each batch")
    p.add_argument("--minibatch-size", type=int, default=None, help="default: a quarter of the batch")
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--gamma", type=float, default=0.99)
    p.add_argument("--lmbda", type=float, default=0.95, help="GAE's lambda")
    p.add_argument("--clip-epsilon", type=float, default=0.2)
    p.add_argument("--entropy-coef", type=float, default=None, help="default: 1e-4 (task), 1e-2 (options)")
    p.add_argument("--max-grad-norm", type=float, default=1.0)
    p.add_argument("--num-cells", type=int, default=64, help="hidden width of the actor and critic MLPs")
    p.add_argument("--ippo", action="store_true", help="a decentralised critic (IPPO) instead of MAPPO's")
    p.add_argument(
        "--torch-threads",
        type=int,
        default=1,
        help="torch's CPU threads; 1 by default: with networks this small, more threads only add overhead",
    )
    args = p.parse_args(argv)
    episode = args.max_cycles if args.env == "task" else math.ceil(args.max_cycles / DECISION_STEPS)
    if args.frames_per_batch is None:
        args.frames_per_batch = 2 * episode
    if args.minibatch_size is None:
        args.minibatch_size = max(1, args.frames_per_batch // 4)
    if args.entropy_coef is None:
        args.entropy_coef = 1e-4 if args.env == "task" else 1e-2
    for name in (
        "iterations",
        "frames_per_batch",
        "max_cycles",
        "epochs",
        "minibatch_size",
        "num_cells",
        "torch_threads",
    ):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1")
    if args.minibatch_size > args.frames_per_batch:
        p.error("--minibatch-size must not exceed --frames-per-batch")
    return args


def main(argv=None) -> None:
    args = parse_args(argv)
    torch.set_num_threads(args.torch_threads)
    torch.manual_seed(args.seed)
    env = make_env(args.env, args.max_cycles, args.seed)
    policy = make_policy(env, args.env, args.num_cells)
    critic = make_critic(env, centralised=not args.ippo, num_cells=args.num_cells)

    collector = SyncDataCollector(
        env,
        policy,
        frames_per_batch=args.frames_per_batch,
        total_frames=args.frames_per_batch * args.iterations,
        device="cpu",
    )
    buffer = ReplayBuffer(
        storage=LazyTensorStorage(args.frames_per_batch),
        sampler=SamplerWithoutReplacement(),
        batch_size=args.minibatch_size,
    )
    loss_module = ClipPPOLoss(
        actor_network=policy,
        critic_network=critic,
        clip_epsilon=args.clip_epsilon,
        entropy_coeff=args.entropy_coef,
        normalize_advantage=False,  # as TorchRL's multi-agent tutorial: no normalisation across the robots
    )
    loss_module.set_keys(
        reward=env.reward_key,
        action=(GROUP, "action"),
        sample_log_prob=(GROUP, "action_log_prob"),
        value=(GROUP, "state_value"),
        done=(GROUP, "done"),  # per robot (3, 1), as the reward: GAE runs per robot
        terminated=(GROUP, "terminated"),
    )
    loss_module.make_value_estimator(ValueEstimators.GAE, gamma=args.gamma, lmbda=args.lmbda)
    optim = torch.optim.Adam(loss_module.parameters(), args.lr)

    print(
        f"torchrl_mappo: env {args.env}, critic {'decentralised (IPPO)' if args.ippo else 'centralised (MAPPO)'}, "
        f"{args.iterations} iterations x {args.frames_per_batch} frames, max_cycles {args.max_cycles}, seed {args.seed}",
        flush=True,
    )
    start = time.perf_counter()
    n_minibatches = args.frames_per_batch // args.minibatch_size
    for it, data in enumerate(collector, start=1):
        with torch.no_grad():  # advantages and value targets, with the critic of this iteration
            loss_module.value_estimator(
                data,
                params=loss_module.critic_network_params,
                target_params=loss_module.target_critic_network_params,
            )
        buffer.extend(data.reshape(-1))
        for _ in range(args.epochs):
            for _ in range(n_minibatches):
                losses = loss_module(buffer.sample())
                loss = losses["loss_objective"] + losses["loss_critic"] + losses["loss_entropy"]
                loss.backward()
                torch.nn.utils.clip_grad_norm_(loss_module.parameters(), args.max_grad_norm)
                optim.step()
                optim.zero_grad()
        collector.update_policy_weights_()

        done = data["next", GROUP, "done"]  # (frames, 3, 1)
        returns = data["next", GROUP, "episode_reward"][done]  # one per robot per finished episode
        episodes = int(data["next", "done"].sum())
        mean_return = returns.mean().item() if returns.numel() else float("nan")
        print(
            f"iteration {it}/{args.iterations}  frames {it * args.frames_per_batch}  episodes {episodes}  "
            f"mean_episode_reward {mean_return:.4f}  loss_objective {losses['loss_objective'].item():.4f}  "
            f"loss_critic {losses['loss_critic'].item():.4f}  elapsed_s {time.perf_counter() - start:.1f}",
            flush=True,
        )
    collector.shutdown()
    env.close()


if __name__ == "__main__":
    main()
