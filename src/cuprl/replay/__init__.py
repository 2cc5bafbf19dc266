"""Frame-once replay memory for N parallel envs: storage, samplers, the ring writer, the buffer (SPEC §8)."""

from cuprl._lazy import lazy_exports

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "ReplayBatch": "cuprl.replay.buffer",
        "ReplayBuffer": "cuprl.replay.buffer",
        "ReplayConfig": "cuprl.replay.buffer",
        "bytes_needed": "cuprl.replay.buffer",
        "bytes_per_transition": "cuprl.replay.buffer",
        "PrioritizedSampler": "cuprl.replay.sampler",
        "SumTree": "cuprl.replay.sampler",
        "UniformSampler": "cuprl.replay.sampler",
        "combine_td_errors": "cuprl.replay.sampler",
        "FrameStorage": "cuprl.replay.storage",
        "available_bytes": "cuprl.replay.storage",
        "RingWriter": "cuprl.replay.writer",
    },
)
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
