"""The stability boundary of a sampled controller: how slowly and how late it may act.

Holding knot k, with gain K_k designed at the nominal Jacobian J_k, a
controller that samples every T and reads a measurement m samples old moves
the tip's error by

    e_{n+1} = e_n − T J_k K_k e_{n−m},

whose characteristic polynomial, for each eigenvalue λ of J_k K_k, is

    z^{m+1} − z^m + T λ = 0.

The loop is stable when every root lies inside the unit circle. The LQR
gains of every law here make J K = J M Jᵀ S with M and S symmetric positive
definite, so each λ is real and positive, and the condition is

    T λ < c_m = 2 sin(π / (2 (2m + 1))):

T < 2/λ without delay, and, as T → 0 with d = m T fixed, d < π / (2 λ), the
delay margin of x_dot = −λ x(t − d). Along the path the fastest knot sets
the bound; past it the loop is unstable there for as long as that knot is
held (one knot period), a transient. The goal's knot is held for good, so
beyond the goal's own bound the error grows without end. The analysis
freezes each knot (and the nominal arm); the tests check it by simulation.
"""

import dataclasses
import math

import numpy as np


def critical_product(delay_samples):
    """c_m: the largest T·λ for which z^{m+1} − z^m + T λ is stable (real λ > 0)."""
    return 2.0 * math.sin(math.pi / (2.0 * (2 * delay_samples + 1)))


def growth_per_sample(product, delay_samples):
    """The largest |z| over the roots of z^{m+1} − z^m + product, for product = T·λ.

    The factor by which the frozen loop's error grows (above 1) or shrinks
    (below 1) at each sample, once its slowest mode dominates: without delay
    |1 − T λ|.
    """
    m = delay_samples
    coefficients = np.zeros(m + 2, dtype=complex)
    coefficients[0], coefficients[1] = 1.0, -1.0
    coefficients[-1] += product
    return float(np.abs(np.roots(coefficients)).max())


def is_stable(product, delay_samples):
    """Whether every root of z^{m+1} − z^m + product lies strictly inside the unit circle."""
    return growth_per_sample(product, delay_samples) < 1.0


def largest_stable_delay_samples(product):
    """The largest m with T·λ = ``product`` < c_m, or -1 when even m = 0 is unstable."""
    if product >= 2.0:
        return -1
    if product <= 0.0:
        return math.inf
    # c_m > product ⇔ 2m + 1 < π / (2 arcsin(product / 2)).
    bound = (math.pi / (2.0 * math.asin(0.5 * product)) - 1.0) / 2.0
    m = max(math.ceil(bound) - 1, 0)
    # The closed form to the last bit: step to where c_m > product holds.
    while m > 0 and not critical_product(m) > product:
        m -= 1
    while critical_product(m + 1) > product:
        m += 1
    return m if critical_product(m) > product else -1


@dataclasses.dataclass
class SamplingMargins:
    """The predicted stability of a controller's sampling, from its gains along the path.

    Attributes:
        control_period: T (s), or None for a law applied continuously.
        delay: the measurement delay d (s).
        largest_stable_control_period: the largest T that is stable without
            delay at every held knot (s).
        limiting_time: the knot time t_k whose gain sets that bound (s).
        largest_stable_delay: the largest d = m·T stable at every held knot
            at this control period (s); for a continuous law, the
            continuous-time bound π / (2 λ_max); None when T itself is
            unstable.
        stable: whether (T, d) is predicted stable at every held knot, or
            None for a law applied continuously.
        fastest_rate: the largest eigenvalue λ of J_k K_k over the held
            knots (1/s).
        goal_rate: the largest eigenvalue at the goal's knot (1/s).
        goal_stable: whether (T, d) is predicted stable at the goal, held
            for good after the path; None for a law applied continuously.
        goal_largest_stable_delay: the largest stable d at the goal at this
            control period (s), or None when T itself is unstable there; for
            a continuous law, π / (2 λ_goal).

    The prediction linearizes each knot: it holds for small errors. An
    error that has grown large (near a delay or period bound, where the loop
    is barely damped) may not come back even where it predicts stability.
    """

    control_period: float | None
    delay: float
    largest_stable_control_period: float
    limiting_time: float
    largest_stable_delay: float | None
    stable: bool | None
    fastest_rate: float
    goal_rate: float
    goal_stable: bool | None
    goal_largest_stable_delay: float | None

    def note(self):
        """None when predicted stable (or continuous), else one line saying why not."""
        if self.stable is None or self.stable:
            return None
        T = self.control_period
        if self.goal_stable:
            if T >= self.largest_stable_control_period:
                why = (
                    f"controller.control_period {T:g} s is above the largest stable period "
                    f"{self.largest_stable_control_period:.4g} s (set by the gain at "
                    f"t = {self.limiting_time:g} s)"
                )
            else:
                why = (
                    f"sensor.delay {self.delay:g} s is above the largest stable delay "
                    f"{self.largest_stable_delay:.4g} s at controller.control_period {T:g} s"
                )
            return (
                f"predicted unstable along the path: {why}; the goal's hold is stable for "
                f"small errors, so expect a transient"
            )
        if T >= 2.0 / self.goal_rate:
            why = (
                f"controller.control_period {T:g} s is above the goal's largest stable period "
                f"{2.0 / self.goal_rate:.4g} s"
            )
        else:
            why = (
                f"sensor.delay {self.delay:g} s is above the goal's largest stable delay "
                f"{self.goal_largest_stable_delay:.4g} s at controller.control_period {T:g} s"
            )
        return f"predicted unstable: {why}; the error grows while the goal is held"

    def lines(self):
        """The margins as lines of text, for ``rr-arm margins``."""
        lines = [
            "(linearized at each held knot: for small errors)",
            f"fastest closed-loop rate along the path: {self.fastest_rate:.4g} /s",
            f"largest stable control period (no delay): "
            f"{self.largest_stable_control_period:.4g} s (the gain at t = "
            f"{self.limiting_time:g} s)",
        ]
        if self.control_period is None:
            lines.append(
                f"largest stable delay of a continuous controller: "
                f"{self.largest_stable_delay:.4g} s"
            )
            return lines
        delay = (
            "none (the period itself is unstable)"
            if self.largest_stable_delay is None
            else f"{self.largest_stable_delay:.4g} s"
        )
        lines.append(f"largest stable delay at control period {self.control_period:g} s: {delay}")
        verdict = (
            "stable"
            if self.stable
            else "unstable along the path, stable at the goal"
            if self.goal_stable
            else "UNSTABLE at the goal"
        )
        lines.append(
            f"this scenario (control period {self.control_period:g} s, delay {self.delay:g} s): "
            f"predicted {verdict}"
        )
        return lines


def held_rates(schedule):
    """The largest eigenvalue λ of J_k K_k at each held knot k = 1 … N (1/s)."""
    rates = [
        np.linalg.eigvals(J @ K).real.max()
        for J, K in zip(schedule.jacobians[1:], schedule.gains[1:], strict=True)
    ]
    return np.array(rates)


def sampling_margins(schedule, *, control_period, delay=0.0):
    """The SamplingMargins of a KnotSchedule's gains for a control period and delay (s).

    Knot 0 is never held (over [t_0, t_1) the law holds knot 1), so the
    held knots are 1 … N; after the path the goal's, N, is held for good.
    """
    rates = held_rates(schedule)
    fastest = int(np.argmax(rates))
    fastest_rate, goal_rate = float(rates[fastest]), float(rates[-1])
    common = dict(
        delay=delay,
        largest_stable_control_period=2.0 / fastest_rate,
        limiting_time=float(schedule.times[1 + fastest]),
        fastest_rate=fastest_rate,
        goal_rate=goal_rate,
    )
    if control_period is None:
        return SamplingMargins(
            control_period=None,
            largest_stable_delay=math.pi / (2.0 * fastest_rate),
            stable=None,
            goal_stable=None,
            goal_largest_stable_delay=math.pi / (2.0 * goal_rate),
            **common,
        )
    samples = largest_stable_delay_samples(control_period * fastest_rate)
    goal_samples = largest_stable_delay_samples(control_period * goal_rate)
    delay_samples = round(delay / control_period)
    return SamplingMargins(
        control_period=control_period,
        largest_stable_delay=None if samples < 0 else samples * control_period,
        stable=delay_samples <= samples,
        goal_stable=delay_samples <= goal_samples,
        goal_largest_stable_delay=None if goal_samples < 0 else goal_samples * control_period,
        **common,
    )


def control_periods(knot_period, *, count=6):
    """The first ``count`` of h, h/2, h/4, h/5, h/10, h/20 that a control period may be."""
    from rr_arm.limits import MIN_CONTROL_PERIOD

    periods = [knot_period / divisor for divisor in (1, 2, 4, 5, 10, 20)]
    return [period for period in periods if period >= MIN_CONTROL_PERIOD][:count]
