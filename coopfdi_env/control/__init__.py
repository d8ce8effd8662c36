"""Closed-loop behaviours that drive robots from their own observations: wander, meet a peer.

Library code, not policies to benchmark: the campaigns of ``coopfdi reproduce`` drive with them,
and the scripted and learned policies of ``agents/`` are built from them.

* :class:`~coopfdi_env.control.wander.WanderPolicy`: ahead, away from what the sonar sees, varying a little;
* :class:`~coopfdi_env.control.meeting.MeetingPolicy`: find a peer, face it at a set gap, hold, move on;
* :class:`~coopfdi_env.control.approach.TeamApproach`: the approach both meeting behaviours share (the team's
  picture of where its robots are, a partner that cannot turn, exploring, sizing a sonar);
* :class:`~coopfdi_env.control.team.TeamPicture`, :class:`~coopfdi_env.control.team.Capability`: what the team knows of itself;
* :class:`~coopfdi_env.control.huddle.HuddlePolicy`: the pairs take turns by the clock, the team stays together, rocking between meetings;
* :func:`~coopfdi_env.control.steering.one_wheel`: a robot with a stuck wheel (by its layer 1) turns with the other;
* :class:`~coopfdi_env.control.policy.Policy`: the interface every policy has (``reset(seed)``, ``__call__``).
"""

from .approach import MeetingParams, TeamApproach
from .huddle import HuddleParams, HuddlePolicy, round_robin
from .meeting import MeetingPolicy
from .policy import Policy
from .steering import one_wheel
from .team import Capability, TeamPicture
from .wander import WanderPolicy

__all__ = [
    "Policy",
    "WanderPolicy",
    "MeetingPolicy",
    "MeetingParams",
    "TeamApproach",
    "TeamPicture",
    "Capability",
    "HuddlePolicy",
    "HuddleParams",
    "round_robin",
    "one_wheel",
]
