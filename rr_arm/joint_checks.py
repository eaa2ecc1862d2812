"""Where an arm's joints leave their limits and its task Jacobian nears a singularity.

Both checks work on many samples at once: the nominal joint path's grid
(rr_arm.joint_path) and a run's logged joints (rr_arm.results).
"""

import numpy as np

# How far past a joint limit (rad or m) a position may lie and still be within it.
LIMIT_TOLERANCE = 1e-9


def outside_limits(kinematics, joint_positions):
    """Which joint positions (N×n) lie outside ``kinematics``' joint limits: N×n booleans."""
    return (joint_positions < kinematics.lower_limits - LIMIT_TOLERANCE) | (
        joint_positions > kinematics.upper_limits + LIMIT_TOLERANCE
    )


def smallest_singular_values(jacobians):
    """σ_min of each task Jacobian (N×m×n, m ≤ n): N values, 0 or more."""
    # σ_min(J)² is the smallest eigenvalue of the m×m J Jᵀ.
    gram = jacobians @ np.swapaxes(jacobians, 1, 2)
    return np.sqrt(np.maximum(np.linalg.eigvalsh(gram)[:, 0], 0.0))
