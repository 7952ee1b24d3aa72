"""Scripted Franka Kitchen demonstrations: a 6-D Cartesian controller and waypoint plans per subtask."""

from sb3_extract.envs.experts.controller import CartesianController, gripper_rotation
from sb3_extract.envs.experts.expert import (
    ARM_PERTURBATION,
    KETTLE_PERTURBATION,
    KitchenExpert,
    perturb_start,
    run_expert,
)
from sb3_extract.envs.experts.plans import PLANNERS, PlanParams, Waypoint

__all__ = [
    "ARM_PERTURBATION",
    "KETTLE_PERTURBATION",
    "PLANNERS",
    "CartesianController",
    "KitchenExpert",
    "PlanParams",
    "Waypoint",
    "gripper_rotation",
    "perturb_start",
    "run_expert",
]
