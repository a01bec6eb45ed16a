"""The whole-body layer: how the joints realise what the pendulum plans.

- :class:`InverseDynamics` (:mod:`.dynamics`): the torque-level QP in the accelerations and the soles' corner forces
  (friction, each sole's centre of pressure, torque and joint limits), for robots whose joints take torques;
- :class:`SoleContacts` (:mod:`.contacts`): the soles' corners, friction pyramid and least load;
- :class:`ExternalWrenchObserver` (:mod:`.observer`): the external force on the body, from the momentum and the
  commanded contact forces;
- :class:`WholeBodyIK` (:mod:`.ik`): differential inverse kinematics with both feet fixed, the sub-CoM, trunk and
  posture tasks and the joint limits; the reference motion, and the feed-forward of position-controlled robots.
"""

from .contacts import SoleContacts
from .dynamics import DynamicsResult, DynamicsState, DynamicsStatus, DynamicsTargets, DynamicsWeights, InverseDynamics
from .ik import FeedForward, FootHold, IKResult, IKStatus, IKWeights, WholeBodyIK
from .observer import ExternalWrenchObserver

__all__ = [
    "DynamicsResult", "DynamicsState", "DynamicsStatus", "DynamicsTargets", "DynamicsWeights", "ExternalWrenchObserver",
    "FeedForward", "FootHold", "IKResult", "IKStatus", "IKWeights", "InverseDynamics", "SoleContacts", "WholeBodyIK",
]  # fmt: skip
