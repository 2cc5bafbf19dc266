"""The training envs stepping beside the agent's updates (``schedule.overlap_env_step``, issue 12 §1).

Two workers with one interface, :meth:`step_async` then :meth:`step_wait`:

- :class:`ThreadedEnv`: the envs step in a second thread of this process. On a CPU the env step and
  the update are Python-bound, so the two threads take turns on the interpreter lock: each runs slower
  beside the other (docs/benchmarks.md, sessions 9 and 15).
- :class:`EnvProcess` (``schedule.overlap_env_step="process"``): the envs live in a second Python
  process, which steps them on its own core without sharing the lock. Actions go out and observations
  come back as NumPy arrays through a socket (a few hundred kB per vector step at the ``cpu`` preset's
  16 envs of 32 x 32 px). The process builds the env from the same ``gymnasium.make_vec`` arguments
  and seeds, so a run steps the same envs in the same order as with the thread: the results are the
  same.

Both step the envs with ``info=False`` (the training loop reads no info dict, so none is built: no
host copies of the state per step) and return an empty one.

Errors in the process come back as :class:`EnvProcessError` with the process's traceback; a process
that dies is reported with its exit code.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import traceback
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import fields
from multiprocessing.connection import Connection
from typing import Any

import numpy as np
import torch
from torch import Tensor

from cuprl.errors import CuprlError

ENV_ID = "cuprl/HUAUVNav-v0"
STARTUP_TIMEOUT_S = 300.0
"""How long the env process may take to start and build its envs (imports, a world, layouts)."""


class EnvProcessError(CuprlError, RuntimeError):
    """The training env process failed, or exited."""


def make_vector_env(num_envs: int, device: torch.device, kwargs: dict[str, Any]):
    """The vector env of ``num_envs`` envs from ``gymnasium.make_vec`` arguments (the training loop's
    envs, in its process or in :class:`EnvProcess`)."""
    import gymnasium

    import cuprl.envs  # noqa: F401  (registers ENV_ID in the spawned process)

    return gymnasium.make_vec(
        ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point", device=device, **kwargs
    )


class ThreadedEnv:
    """``env`` with :meth:`step_async` / :meth:`step_wait` on a second thread (other attributes pass
    through to ``env``)."""

    def __init__(self, env: Any) -> None:
        self.env = env
        self._executor: ThreadPoolExecutor | None = None
        self._pending: Future | None = None

    def __getattr__(self, name: str) -> Any:
        return getattr(self.env, name)

    def step_async(self, action: Tensor) -> None:
        if self._executor is None:
            self._executor = ThreadPoolExecutor(1, "cuprl-env")
        self._pending = self._executor.submit(self.env.step_tensor, action, info=False)

    def step_wait(self) -> tuple:
        pending, self._pending = self._pending, None
        if pending is None:
            raise RuntimeError("step_wait without step_async")
        return pending.result()

    def close(self) -> None:
        if self._executor is not None:
            self._executor.shutdown()
        self.env.close()


class EnvProcess:
    """The training vector env in a second Python process.

    The process is ``python -m cuprl.train.env_worker`` (a fresh interpreter: nothing of this one is
    forked, and the caller's script is not imported again), connected by a socket pair.

    Args:
        num_envs: K. kwargs: the ``gymnasium.make_vec`` arguments (picklable: configs and a world path).
        threads: torch CPU threads of the process.

    Attributes: ``observation_spec``, ``single_action_space``, ``num_envs`` as the env's. Observations
    come back as :class:`~cuprl.envs.huauv_nav.TensorObs` of CPU tensors; the step's info dict is empty
    (the training loop reads none).
    """

    def __init__(self, num_envs: int, kwargs: dict[str, Any], threads: int = 1) -> None:
        ours, theirs = socket.socketpair()
        environ = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
        with theirs:
            self._process = subprocess.Popen(
                [sys.executable, "-m", "cuprl.train.env_worker", str(theirs.fileno())],
                pass_fds=(theirs.fileno(),),
                env=environ,
            )
        self._conn = Connection(ours.detach())
        self._waiting = False
        self._send((num_envs, kwargs, threads))
        if not self._conn.poll(STARTUP_TIMEOUT_S):
            self.close()
            raise EnvProcessError(f"the training env process did not start within {STARTUP_TIMEOUT_S:.0f} s")
        self.observation_spec, self.single_action_space = self._receive("start")
        self.num_envs = num_envs

    def reset_tensor(self, seed: int | None = None) -> tuple[Any, dict[str, Any]]:
        self._send(("reset", seed))
        return _tensor_obs(self._receive("reset")), {}

    def step_async(self, action: Tensor) -> None:
        self._send(("step", action.detach().cpu().numpy()))
        self._waiting = True

    def step_wait(self) -> tuple:
        if not self._waiting:
            raise RuntimeError("step_wait without step_async")
        self._waiting = False
        obs, reward, terminated, truncated = self._receive("step")
        return _tensor_obs(obs), *map(torch.from_numpy, (reward, terminated, truncated)), {}

    def step_tensor(self, action: Tensor, info: bool = False) -> tuple:
        """As the env's, always with an empty info dict (``info`` is accepted and ignored)."""
        self.step_async(action)
        return self.step_wait()

    def close(self) -> None:
        if self._process.poll() is None:
            try:
                if self._waiting:
                    self._conn.recv()
                self._conn.send(("close", None))
                self._process.wait(10)
            except (OSError, EOFError, subprocess.TimeoutExpired):
                self._process.kill()
                self._process.wait()
        self._conn.close()

    def _send(self, message: tuple) -> None:
        try:
            self._conn.send(message)
        except (OSError, EOFError) as e:
            raise self._died() from e

    def _receive(self, what: str) -> Any:
        try:
            status, payload = self._conn.recv()
        except (OSError, EOFError) as e:
            raise self._died() from e
        if status == "error":
            raise EnvProcessError(f"the training env process failed at {what}:\n{payload}")
        return payload

    def _died(self) -> EnvProcessError:
        try:
            code = self._process.wait(5)
        except subprocess.TimeoutExpired:
            code = None
        return EnvProcessError(
            f"the training env process exited (exit code {code}); its error, if it printed one, is "
            "above. With schedule.overlap_env_step=thread the envs step in a thread instead."
        )


# ---------------------------------------------------------------------- the process's side
def _serve(fd: int) -> None:
    """The env process: build the env, then answer reset / step / close until told to close."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the trainer's to handle; it closes us
    conn = Connection(fd)
    try:
        num_envs, kwargs, threads = conn.recv()
        torch.set_num_threads(threads)
        env = make_vector_env(num_envs, torch.device("cpu"), kwargs)
        conn.send(("ok", (env.observation_spec, env.single_action_space)))
    except BaseException:
        conn.send(("error", traceback.format_exc()))
        return
    while True:
        try:
            command, arg = conn.recv()
        except (EOFError, OSError):  # the trainer is gone
            break
        if command == "close":
            break
        try:
            if command == "reset":
                obs, _ = env.reset_tensor(seed=arg)
                reply = _obs_arrays(obs)
            else:
                obs, reward, terminated, truncated, _ = env.step_tensor(torch.from_numpy(arg), info=False)
                reply = (_obs_arrays(obs), reward.numpy(), terminated.numpy(), truncated.numpy())
            conn.send(("ok", reply))
        except BaseException:
            conn.send(("error", traceback.format_exc()))
    env.close()
    conn.close()


def _obs_arrays(obs: Any) -> dict[str, np.ndarray | None]:
    return {f.name: None if (t := getattr(obs, f.name)) is None else t.numpy() for f in fields(obs)}


def _tensor_obs(arrays: dict[str, np.ndarray | None]) -> Any:
    from cuprl.envs.huauv_nav import TensorObs

    return TensorObs(**{k: None if a is None else torch.from_numpy(a) for k, a in arrays.items()})


if __name__ == "__main__":
    _serve(int(sys.argv[1]))
