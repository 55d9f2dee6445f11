"""berryrl: the viewpoint-optimisation environment, DDPG, the paper's baselines and evaluation.

Importing berryrl registers the gymnasium environment ``berryrl/Viewpoint-v0``.
"""

from gymnasium.envs.registration import register, registry

__version__ = "0.1.0"

if "berryrl/Viewpoint-v0" not in registry:
    register(id="berryrl/Viewpoint-v0", entry_point="berryrl.env:ViewpointEnv", max_episode_steps=None)
