"""The report's closed loop written again in plain numpy and scipy, sharing no rr_arm code.

Closed-form 2R kinematics, the quintic in closed form, scipy's Riccati solvers
and ``solve_ivp`` (RK45), one knot interval at a time. At a tight tolerance it
is the expectation that the tests check the Drake diagram against; at
rtol 1e-6 it is the baseline ``rr-arm bench`` times rr_arm against, written as a
scipy user would. It imports nothing of rr_arm, and needs scipy (the test and
bench extras).
"""

import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg import solve_continuous_are, solve_discrete_are


def fk(theta, lengths):
    l1, l2 = lengths
    t1, t12 = theta[0], theta[0] + theta[1]
    return np.array([l1 * np.cos(t1) + l2 * np.cos(t12), l1 * np.sin(t1) + l2 * np.sin(t12)])


def jacobian(theta, lengths):
    l1, l2 = lengths
    t1, t12 = theta[0], theta[0] + theta[1]
    return np.array(
        [
            [-l1 * np.sin(t1) - l2 * np.sin(t12), -l2 * np.sin(t12)],
            [l1 * np.cos(t1) + l2 * np.cos(t12), l2 * np.cos(t12)],
        ]
    )


def ik(p, lengths):
    l1, l2 = lengths
    c2 = (p @ p - l1**2 - l2**2) / (2 * l1 * l2)
    t2 = np.arccos(np.clip(c2, -1.0, 1.0))
    t1 = np.arctan2(p[1], p[0]) - np.arctan2(l2 * np.sin(t2), l1 + l2 * np.cos(t2))
    return np.array([t1, t2])


def straight_quintic(t, start, goal, duration):
    tau = np.clip(t / duration, 0.0, 1.0)
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    return start + (goal - start) * s


def straight_quintic_velocity(t, start, goal, duration):
    tau = np.clip(t / duration, 0.0, 1.0)
    s_dot = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / duration
    return (goal - start) * s_dot


def gain(J, Q, R, design_model, h):
    if design_model == "report":
        A, B = np.eye(2), J
    elif design_model == "kinematic":
        A, B = np.zeros((2, 2)), J
    else:
        A, B = np.eye(2), h * J
        P = solve_discrete_are(A, B, Q, R)
        return np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    P = solve_continuous_are(A, B, Q, R)
    return np.linalg.solve(R, B.T @ P)


def run(
    *,
    lengths=(0.5, 0.5),
    plant_lengths=None,
    bend=0.1,
    goal=(-0.5, 0.6),
    duration=5.0,
    h=0.1,
    Q=None,
    R=None,
    design_model="report",
    sim_duration=6.0,
    log_period=0.01,
    continuous=False,
    feedforward=False,
    joint_offset=(0.0, 0.0),
    rtol=1e-10,
    atol=1e-12,
):
    """Returns (times, ee positions, references) sampled every log_period, right-continuous.

    The reference is the held knot, or with ``continuous`` the path p(t); the
    gain is always the held knot's. ``feedforward`` adds J(IK(p))⁻¹ ṗ.
    ``rtol`` and ``atol`` are solve_ivp's.
    """
    Q = np.eye(2) if Q is None else np.asarray(Q, dtype=float)
    R = np.eye(2) if R is None else np.asarray(R, dtype=float)
    plant_lengths = lengths if plant_lengths is None else plant_lengths
    goal = np.asarray(goal, dtype=float)
    start = fk(np.array([bend, bend]), lengths)
    n = int(round(duration / h))
    knots = [straight_quintic(k * h, start, goal, duration) for k in range(n + 1)]
    gains = [gain(jacobian(ik(x, lengths), lengths), Q, R, design_model, h) for x in knots]

    def reference(t, k):
        return straight_quintic(t, start, goal, duration) if continuous else knots[k]

    def rhs(t, theta, k):
        x = fk(theta, plant_lengths)
        u = -gains[k] @ (x - reference(t, k))
        if feedforward:
            p = straight_quintic(t, start, goal, duration)
            p_dot = straight_quintic_velocity(t, start, goal, duration)
            u = u + np.linalg.solve(jacobian(ik(p, lengths), lengths), p_dot)
        return u

    times = np.round(np.arange(int(round(sim_duration / log_period)) + 1) * log_period, 12)
    boundaries = [k * h for k in range(n)] + [sim_duration]
    theta = np.array([bend, bend]) + np.asarray(joint_offset)
    ee, held = [], []
    for i in range(len(boundaries) - 1):
        k_held = min(i + 1, n)
        t0, t1 = boundaries[i], boundaries[i + 1]
        last = i == len(boundaries) - 2
        inside = (times >= t0 - 1e-12) & ((times <= t1 + 1e-12) if last else (times < t1 - 1e-12))
        samples = np.clip(times[inside], t0, t1)
        ends_on_sample = len(samples) and samples[-1] == t1
        solution = solve_ivp(
            rhs,
            (t0, t1),
            theta,
            args=(k_held,),
            rtol=rtol,
            atol=atol,
            t_eval=samples if ends_on_sample else np.append(samples, t1),
        )
        for j, t in enumerate(samples):
            ee.append(fk(solution.y[:, j], plant_lengths))
            held.append(reference(t, k_held))
        theta = solution.y[:, -1]
    return times, np.array(ee), np.array(held)
