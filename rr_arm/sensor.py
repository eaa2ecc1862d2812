"""The measurement of the tracked point as a sampled controller sees it: delayed and noisy.

With a control period T (rr_arm.controller.ControllerConfig.control_period),
the controller reads a measurement y_n at each t_n = n·T:

    y_n = x(t_n − d) + w_n,   d = m·T,   w_n ~ N(0, σ² I),

with x(t) = x(0) for t < 0. The Sensor is that chain in Drake's systems: a
DiscreteTimeDelay of the tracked point and a RandomSource of the noise, both
updated every T. It sits between the arm's tip kinematics and the
controller; the controller's own sample at t_n reads it.
"""

import dataclasses
import math

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Adder, DiscreteTimeDelay, Gain, RandomSource

from rr_arm.errors import RrArmError
from rr_arm.limits import MAX_DELAY_SAMPLES, MAX_NOISE_STD, shown


@dataclasses.dataclass
class SensorConfig:
    # The measurement's delay d (s): a whole multiple of
    # controller.control_period, which it needs. 0 means none.
    delay: float = 0.0
    # The standard deviation σ (m) of Gaussian noise on each task coordinate,
    # drawn independently at each control sample; needs
    # controller.control_period. 0 means none.
    noise_std: float = 0.0
    # The noise's seed, a non-negative integer: the same seed gives the same
    # run, bit for bit.
    seed: int = 0


def delay_samples(config, control_period):
    """The delay in control samples, m = d / T (0 without a control period)."""
    if control_period is None:
        return 0
    return round(config.delay / control_period)


def has_effect(config):
    """Whether the sensor delays or disturbs the measurement at all."""
    return config.delay > 0.0 or config.noise_std > 0.0


def check_sensor_config(config, *, control_period):
    """Raises RrArmError naming the sensor field that is out of range."""
    for field_name, value in (("delay", config.delay), ("noise_std", config.noise_std)):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise RrArmError(f"sensor.{field_name}: must be a number, got {shown(value)}")
    if isinstance(config.seed, bool) or not isinstance(config.seed, int) or config.seed < 0:
        raise RrArmError(f"sensor.seed: must be a non-negative integer, got {shown(config.seed)}")
    if config.seed >= 2**32:
        raise RrArmError(f"sensor.seed: must be below 2^32, got {config.seed}")
    if not 0.0 <= config.noise_std <= MAX_NOISE_STD:
        raise RrArmError(
            f"sensor.noise_std: must lie in [0, {MAX_NOISE_STD:g}] m, got {config.noise_std!r}"
        )
    if not (math.isfinite(config.delay) and config.delay >= 0.0):
        raise RrArmError(f"sensor.delay: must be finite and non-negative (s), got {config.delay}")
    if control_period is None:
        for field_name, value in (("delay", config.delay), ("noise_std", config.noise_std)):
            if value > 0.0:
                raise RrArmError(
                    f"sensor.{field_name}: needs controller.control_period (the measurement "
                    f"is sampled at the control rate), got {field_name} {value:g} with "
                    f"control_period null",
                    field=(f"sensor.{field_name}", "controller.control_period"),
                )
        return
    samples = config.delay / control_period
    if abs(samples - round(samples)) > 1e-9 * max(1.0, samples):
        raise RrArmError(
            f"sensor.delay: must be a whole multiple of controller.control_period "
            f"({control_period:g} s), got {float(config.delay)!r} s = {samples:.6g} periods",
            field=("sensor.delay", "controller.control_period"),
        )
    if round(samples) > MAX_DELAY_SAMPLES:
        raise RrArmError(
            f"sensor.delay: {config.delay:g} s is {round(samples)} control periods; at most "
            f"{MAX_DELAY_SAMPLES} are allowed",
            field=("sensor.delay", "controller.control_period"),
        )


class Sensor(Diagram):
    """The tool's signal, delayed by m control periods, plus Gaussian noise.

    For a pose task the noise perturbs each component of the signal's
    quaternion (dimensionless, noise_std as it is) as it does each position
    (m); the law's error normalizes the quaternion.

    .. pydrake_system::

        name: Sensor
        input_ports:
        - ee_position
        output_ports:
        - measurement

    Read at t_n = n·T by a controller that samples every T, ``measurement``
    is y_n = x(t_n − m·T) + w_n. Drake's DiscreteTimeDelay (m − 1 steps) and
    RandomSource (standard normal, scaled by σ) are both updated at the
    t_n; a sample at t_n sees their values from before the update, which
    are x(t_{n−m}) and a draw no sample has seen.

    The delay buffer starts at zero, Drake's default: call
    SetInitialMeasurement with x(0) before simulating. The noise is drawn
    from the context's random state: set it with
    ``diagram.SetRandomContext(context, RandomGenerator(seed))``.

    Args:
        config: a SensorConfig; checked here (check_sensor_config).
        control_period: T (s).
        size: the size of the measured signal (the task's signal_size).

    Raises:
        TypeError: ``config`` is not a SensorConfig, or ``control_period`` or
            ``size`` not a number.
        RrArmError: ``control_period`` not positive and finite, ``size``
            below 1, or a field of ``config`` out of range for
            ``control_period``.
    """

    def __init__(self, *, config, control_period, size):
        _check_arguments(config, control_period, size)
        # As a scenario's: a delay of whole periods, a noise and seed in range.
        check_sensor_config(config, control_period=control_period)
        super().__init__()
        builder = DiagramBuilder()
        samples = delay_samples(config, control_period)
        self.delay = None
        self.noise = None
        signal = None
        if samples > 0:
            self.delay = builder.AddNamedSystem(
                "measurement_delay", DiscreteTimeDelay(control_period, samples - 1, size)
            )
            builder.ExportInput(self.delay.get_input_port(), "ee_position")
            signal = self.delay.get_output_port()
        if config.noise_std > 0.0:
            self.noise = builder.AddNamedSystem(
                "measurement_noise",
                RandomSource(RandomDistribution.kGaussian, size, control_period),
            )
            scale = builder.AddNamedSystem("noise_std", Gain(config.noise_std, size))
            adder = builder.AddNamedSystem("noisy_measurement", Adder(2, size))
            builder.Connect(self.noise.get_output_port(), scale.get_input_port())
            builder.Connect(scale.get_output_port(), adder.get_input_port(1))
            if signal is None:
                builder.ExportInput(adder.get_input_port(0), "ee_position")
            else:
                builder.Connect(signal, adder.get_input_port(0))
            signal = adder.get_output_port()
        if signal is None:
            raise RrArmError("sensor: neither delays nor disturbs the measurement; leave it out")
        builder.ExportOutput(signal, "measurement")
        builder.BuildInto(self)
        self._size = size
        self._buffer_length = samples

    def SetInitialMeasurement(self, context, ee_position):
        """Fills the delay buffer with x(0) = ``ee_position``; ``context`` is the root context."""
        if self.delay is None:
            return
        buffer = np.tile(np.asarray(ee_position, dtype=float), self._buffer_length)
        self.delay.GetMyMutableContextFromRoot(context).SetDiscreteState(buffer)

    def get_ee_position_input_port(self):
        return self.GetInputPort("ee_position")

    def get_measurement_output_port(self):
        return self.GetOutputPort("measurement")


def _check_arguments(config, control_period, size):
    """Raises for Sensor arguments that Drake's systems would fail or abort on."""
    if not isinstance(config, SensorConfig):
        raise TypeError(f"Sensor: config must be a SensorConfig, got {type(config).__name__}")
    if isinstance(control_period, bool) or not isinstance(control_period, (int, float)):
        raise TypeError(
            f"Sensor: control_period must be a number of seconds, "
            f"got {type(control_period).__name__}"
        )
    if not (math.isfinite(control_period) and control_period > 0.0):
        raise RrArmError(
            f"Sensor: control_period must be positive and finite (s), got {control_period!r}"
        )
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)):
        raise TypeError(
            f"Sensor: size must be a whole number (the measured signal's size), "
            f"got {type(size).__name__}"
        )
    if size < 1:
        raise RrArmError(
            f"Sensor: size must be at least 1 (the measured signal's size), got {size}"
        )
