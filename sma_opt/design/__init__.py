"""Joint design: moment balance, stresses, adhesive bonds; the NLPs live in problems/."""

from sma_opt.design.adhesive import bond_area, bond_force, bond_length, max_wire_force, preload_force
from sma_opt.design.forces import (GRAVITY, gravity_moment, joint_moment, joint_peak_stress, second_moment_of_area,
                                   wire_force, wire_moment_arm, wire_stress)

__all__ = ["GRAVITY", "bond_area", "bond_force", "bond_length", "gravity_moment", "joint_moment", "joint_peak_stress",
           "max_wire_force", "preload_force", "second_moment_of_area", "wire_force", "wire_moment_arm", "wire_stress"]
