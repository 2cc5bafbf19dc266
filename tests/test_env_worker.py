"""The training envs in a second process (``schedule.overlap_env_step="process"``): the same envs as in
this one, and clear errors when the process fails or dies."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from cuprl.envs.huauv_nav import TensorObs
from cuprl.errors import ConfigError
from cuprl.train.config import Schedule, make_config
from cuprl.train.env_worker import EnvProcess, EnvProcessError, make_vector_env

FIELDS = [f.name for f in dataclasses.fields(TensorObs)]


def _kwargs(algo: str) -> dict:
    cfg = make_config("cpu", algo=algo, world="pool4")
    return {**cfg.env_kwargs(False), "world": "pool4"}


@pytest.mark.parametrize("algo", ["cuprl", "sac"])
def test_the_env_process_steps_the_same_envs_as_this_process(algo):
    kwargs = _kwargs(algo)
    here = make_vector_env(4, torch.device("cpu"), kwargs)
    there = EnvProcess(4, kwargs)
    try:
        assert there.observation_spec == here.observation_spec
        assert there.single_action_space == here.single_action_space
        outputs = [(there.reset_tensor(seed=5)[0],), (here.reset_tensor(seed=5)[0],)]
        g = torch.Generator().manual_seed(0)
        for _ in range(30):  # past two episode ends (seed 5): the autoreset rows too
            action = torch.rand(4, 3, generator=g) * 2 - 1
            there.step_async(action)
            outputs[1] += here.step_tensor(action)[:4]
            outputs[0] += there.step_wait()[:4]
        ended = [t for t in outputs[1] if isinstance(t, torch.Tensor) and t.dtype == torch.bool]
        assert torch.stack(ended).any()
        for a, b in zip(*outputs):
            if isinstance(a, torch.Tensor):
                assert torch.equal(a, b)
            else:
                for name in FIELDS:
                    x, y = getattr(a, name), getattr(b, name)
                    assert (x is None) == (y is None), name
                    assert x is None or (x.dtype == y.dtype and torch.equal(x, y)), name
    finally:
        there.close()
        here.close()
    assert there._process.returncode == 0


def test_an_env_that_fails_to_build_reports_the_process_traceback():
    with pytest.raises(EnvProcessError, match=r"failed at start(.|\n)*no_such_world"):
        EnvProcess(2, {**_kwargs("sac"), "world": "no_such_world"})


def test_a_dead_env_process_is_reported_with_its_exit_code():
    env = EnvProcess(2, _kwargs("sac"))
    env.reset_tensor(seed=0)
    env._process.kill()
    env._process.wait()
    with pytest.raises(EnvProcessError, match="exit code -9"):
        env.step_tensor(torch.zeros(2, 3))
    env.close()


def test_overlap_modes():
    assert Schedule(overlap_env_step=True).overlap_env_step == "thread"  # true: the thread, as before
    assert Schedule(overlap_env_step="process").overlap_env_step == "process"
    assert Schedule().overlap_env_step is False
    for bad in ("yes", 1, None):
        with pytest.raises(ConfigError, match="overlap_env_step.*'thread', 'process'"):
            Schedule(overlap_env_step=bad)
    cfg = make_config("cpu", ["schedule.overlap_env_step=process"], algo="sac")
    assert cfg.schedule.overlap_env_step == "process"
