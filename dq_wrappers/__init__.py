"""Gymnasium wrappers that compose in user scripts.

* :class:`ActionNoise` - Gaussian noise on the executed action (the curation study, eq. 1).
* :class:`RecordEpisodes` - records episodes with the clean action as the label; outermost.
* :class:`SuccessOnly` - a sink filter that keeps successful episodes and counts the rest.

Typical stack::

    env = RecordEpisodes(ActionNoise(gym.make("DQ/Square-v0"), sigma=0.05),
                         sink=SuccessOnly(writer), metadata={"policy_id": "bc_rnn_s0"})
"""

import dq_numerics.auto  # noqa: F401  (pins the kernels before numpy and torch load: see dq_numerics)

from dq_wrappers.action_noise import ActionNoise, noise_dims
from dq_wrappers.recording import RecordEpisodes
from dq_wrappers.success import SuccessOnly

__all__ = ["ActionNoise", "RecordEpisodes", "SuccessOnly", "noise_dims"]
