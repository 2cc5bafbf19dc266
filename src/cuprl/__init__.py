"""cuprl: image-based mapless navigation of hybrid aerial-underwater vehicles with deep RL.

Importing the package registers the Gymnasium environment ``cuprl/HUAUVNav-v0``.
"""

from cuprl.envs import register_envs as _register_envs

__version__ = "0.1.0"

_register_envs()
