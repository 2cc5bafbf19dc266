"""Frame-once replay memory for N parallel envs: storage, samplers, the ring writer, the buffer (SPEC §8)."""

from cuprl.replay.buffer import ReplayBatch, ReplayBuffer, ReplayConfig, bytes_needed, bytes_per_transition
from cuprl.replay.sampler import PrioritizedSampler, SumTree, UniformSampler, combine_td_errors
from cuprl.replay.storage import FrameStorage, available_bytes
from cuprl.replay.writer import RingWriter

__all__ = [
    "FrameStorage",
    "PrioritizedSampler",
    "ReplayBatch",
    "ReplayBuffer",
    "ReplayConfig",
    "RingWriter",
    "SumTree",
    "UniformSampler",
    "available_bytes",
    "bytes_needed",
    "bytes_per_transition",
    "combine_td_errors",
]
