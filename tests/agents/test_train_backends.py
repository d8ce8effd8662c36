"""``coopfdi train`` on the batched envs (the default) is the training on the scalar envs, bit for bit."""

import numpy as np
import pytest

from agents.ppo.policy import OptionPPOPolicy
from coopfdi_env.cli.commands import main as coopfdi_main


def _params(out, section, timesteps, n_envs, *extra):
    argv = ["train", "--algo", "ppo", "--section", section, "--timesteps", str(timesteps), "--seed", "5"]
    argv += ["--out", str(out), "--n-envs", str(n_envs), "--checkpoint-every", "0", "--no-progress-bar", *extra]
    assert coopfdi_main(argv) == 0
    model = OptionPPOPolicy(out).model  # PPO or MaskablePPO, as trained
    return {k: v.detach().numpy().copy() for k, v in model.policy.state_dict().items()}


def _same(a, b):
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


@pytest.mark.parametrize(
    "section,timesteps,n_envs,variants",
    [
        ("coopfdi_options", 720, 2, (["--backend", "scalar"], ["--workers", "2"])),  # 2 rollouts, an episode end
        ("coopfdi_options_central", 360, 2, (["--backend", "scalar"],)),
        ("coopfdi_options_masked", 720, 2, (["--backend", "scalar"], ["--workers", "2"])),  # MaskablePPO, masks
    ],
)
def test_the_batched_backend_trains_the_scalar_model(tmp_path, section, timesteps, n_envs, variants):
    batched = _params(tmp_path / "batched", section, timesteps, n_envs)
    for k, extra in enumerate(variants):
        assert _same(batched, _params(tmp_path / f"v{k}", section, timesteps, n_envs, *extra)), extra


def test_bad_backend_and_workers_are_named_errors(tmp_path, capsys):
    base = ["train", "--algo", "ppo", "--section", "coopfdi_options", "--timesteps", "0", "--out", str(tmp_path)]
    with pytest.raises(SystemExit):
        coopfdi_main([*base, "--backend", "vectorised"])
    assert "--backend" in capsys.readouterr().err
    assert coopfdi_main([*base, "--n-envs", "2", "--workers", "3"]) == 2
    assert "workers" in capsys.readouterr().err
    assert coopfdi_main([*base, "--workers", "2", "--backend", "scalar"]) == 2
    assert "batched" in capsys.readouterr().err
