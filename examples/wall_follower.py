"""A user's controller for diffdrive-bench: any object with SB3's predict works.

diffdrive-bench --controller examples.wall_follower:WallFollower
"""

import numpy as np


class WallFollower:
    """Keep the wall on the right at about 0.5 m; turn left when the front closes in."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        ranges = obs[:32] * 3.0  # the 32 normalised readings back to metres, ray 0 = right
        right, front = ranges[:4].min(), ranges[14:18].min()
        turn = 0.3 if front < 0.6 else float(np.clip(0.5 * (right - 0.5), -0.2, 0.2))
        speed = 0.15 if front < 0.6 else 0.5
        return np.array([speed + turn, speed - turn], dtype=np.float32), state
