"""The Gymnasium interface: `import dough_cli.env` registers "dough/Roll-v0".

import gymnasium as gym, dough_cli.env
env = gym.make("dough/Roll-v0", dough="A", goal="6in")   # the simulator; backend= for others
obs, info = env.reset(seed=0)
obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
"""

import gymnasium as gym

from .recorder import SessionRecorder, TruthRecorder, frame_to_keep
from .roll_env import ENDINGS, DoughRollEnv
from .setup import make_env, make_roll_env

ENV_ID = "dough/Roll-v0"

if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="dough_cli.env.setup:make_roll_env")

__all__ = [
    "ENDINGS",
    "ENV_ID",
    "DoughRollEnv",
    "SessionRecorder",
    "TruthRecorder",
    "frame_to_keep",
    "make_env",
    "make_roll_env",
]
