"""WristWrenchSensor: the wrist F/T reading from the plant's reaction forces at the sensor weld."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.tree import JointIndex
from pydrake.systems.framework import LeafSystem

from drake_phri.systems import ports


class WristWrenchSensor(LeafSystem):
    """The wrench the distal side (palm, plank, ball, partner) exerts on the F/T sensor.

    MultibodyPlant reports, for the sensor weld joint J, the spatial force F_CJc_Jc
    that the parent (the sensor) applies on the child (the palm) at the joint's child
    frame Jc, expressed in Jc. The sensor reads the opposite: the load applied by the
    palm side on the sensor, -F_CJc_Jc, about the sensor origin, in the sensor frame
    (= Jc, axes of the palm: x along the hand). Hanging a mass m under a level hand
    reads f = [0, 0, -m g].

    Input ports:
      reaction_forces (abstract, list of SpatialForce): the plant's reaction forces.
    Output ports:
      wrist_wrench (6): [tx, ty, tz (N m), fx, fy, fz (N)], sensor frame, the order of
        Drake's SpatialForce.
    """

    def __init__(self, joint_index: JointIndex) -> None:
        super().__init__()
        self._index = int(joint_index)
        self.DeclareAbstractInputPort("reaction_forces", AbstractValue.Make([SpatialForce()]))
        self.DeclareVectorOutputPort(ports.WRIST_WRENCH, 6, self._calc)

    def _calc(self, context, output) -> None:
        forces = self.get_input_port(0).Eval(context)
        output.SetFromVector(-np.asarray(forces[self._index].get_coeffs()))
