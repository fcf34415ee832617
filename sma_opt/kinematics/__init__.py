"""Joint kinematics: uniform-arc bending of a compliant joint driven by a guided SMA wire."""

from sma_opt.kinematics.joint import (NOZZLE_TABLE_1, JointGeometry, bending_angle, bending_curve, joint_points,
                                      rotation, wire_span, wire_strain)

__all__ = ["NOZZLE_TABLE_1", "JointGeometry", "bending_angle", "bending_curve", "joint_points", "rotation", "wire_span",
           "wire_strain"]
