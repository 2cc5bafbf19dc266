"""The batched HUAUV simulator: worlds, geometry, dynamics, camera and optics, and the task on top."""
