"""PdInverseDynamicsController: joint PD through inverse dynamics, with no integral state."""

from __future__ import annotations

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import Diagram, DiagramBuilder, InputPort, OutputPort
from pydrake.systems.primitives import Adder, MatrixGain, Multiplexer


class PdInverseDynamicsController(Diagram):
    """tau = InverseDynamics(q, v, vd*), vd* = kp (q_d - q) + kd (v_d - v), C++ systems only.

    Drake's InverseDynamicsController with ki = 0, less its PidController's integral
    state: that one continuous state made the Simulator integrate between the plant's
    discrete steps (an RK3 step and its cache invalidations every plant step). The
    arithmetic is the PidController's: the error x_d - x, the products kp e_q and
    kd e_v, their sum, so the torques are bit for bit those of
    InverseDynamicsController(kp, ki=0, kd).

    Input ports:
      estimated_state (2n): [q (rad), v (rad/s)] of the controlled plant.
      desired_state (2n): [q_d, v_d].
    Output ports:
      generalized_force (n): tau (N m), the joint torques.
    """

    def __init__(self, plant: MultibodyPlant, kp: np.ndarray, kd: np.ndarray) -> None:
        super().__init__()
        n = plant.num_positions()
        kp, kd = np.asarray(kp, dtype=float), np.asarray(kd, dtype=float)
        if plant.num_velocities() != n or kp.shape != (n,) or kd.shape != (n,):
            raise ValueError(f"PdInverseDynamicsController: need v = q_dot and kp, kd of size {n}")
        builder = DiagramBuilder()
        both = builder.AddNamedSystem("states", Multiplexer([2 * n, 2 * n]))
        # [x_d; x] -> x_d - x: each row has one +1 and one -1, so the difference is exact.
        eye = np.eye(2 * n)
        error = builder.AddNamedSystem("state_error", MatrixGain(np.hstack([eye, -eye])))
        zeros = np.zeros((n, n))
        p_term = builder.AddNamedSystem("kp_term", MatrixGain(np.hstack([np.diag(kp), zeros])))
        d_term = builder.AddNamedSystem("kd_term", MatrixGain(np.hstack([zeros, np.diag(kd)])))
        acceleration = builder.AddNamedSystem("desired_acceleration", Adder(2, n))
        dynamics = builder.AddNamedSystem(
            "inverse_dynamics",
            InverseDynamics(plant, InverseDynamics.InverseDynamicsMode.kInverseDynamics),
        )
        builder.Connect(both.get_output_port(0), error.get_input_port())
        builder.Connect(error.get_output_port(), p_term.get_input_port())
        builder.Connect(error.get_output_port(), d_term.get_input_port())
        builder.Connect(p_term.get_output_port(), acceleration.get_input_port(0))
        builder.Connect(d_term.get_output_port(), acceleration.get_input_port(1))
        builder.Connect(
            acceleration.get_output_port(), dynamics.get_input_port_desired_acceleration()
        )
        builder.ExportInput(dynamics.get_input_port_estimated_state(), "estimated_state")
        builder.ConnectInput("estimated_state", both.get_input_port(1))
        builder.ExportInput(both.get_input_port(0), "desired_state")
        builder.ExportOutput(dynamics.get_output_port_generalized_force(), "generalized_force")
        builder.BuildInto(self)
        self._plant = plant  # InverseDynamics keeps only a C++ reference to it

    def get_input_port_estimated_state(self) -> InputPort:
        return self.GetInputPort("estimated_state")

    def get_input_port_desired_state(self) -> InputPort:
        return self.GetInputPort("desired_state")

    def get_output_port_control(self) -> OutputPort:
        return self.GetOutputPort("generalized_force")
