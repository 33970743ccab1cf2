"""Sliding-mode slip observer (paper Eq. 15-19, 25-27) in a discrete-time form that converges.

Four channels, each ``x_hat' = f + L sgn(e) + L2 e`` with ``e = measured - x_hat``:

=========  ==========================  ==================================  =====================
channel    model f                     injection in sliding (u_eq)         gives
=========  ==========================  ==================================  =====================
right yaw  ``-2M/b``                   ``(2r/b) w_R (1 - s_R)``            ``s_R = 1 - b u/(2 r w_R)``
left yaw   ``+2M/b``                   ``-(2r/b) w_L (1 - s_L)``           ``s_L = 1 + b u/(2 r w_L)``
X          ``M cos(theta)``            ``M sigma sin(theta)``              ``sigma = (u_X sin - u_Y cos) / M``
Y          ``M sin(theta)``            ``-M sigma cos(theta)``
=========  ==========================  ==================================  =====================

Discretisation (docs/observer.md gives the measurements behind this choice). Explicit Euler of
``L sgn(e)`` chatters with amplitude ``L dt`` and only the average of the switching term carries
the slip. The default here is the implicit (backward Euler) discretisation of the set-valued
sign (Acary and Brogliato, 2010): with the prediction ``p = x_hat + dt f`` and the innovation
``eps = y - p``, the new error ``e+`` solves ``e+ (1 + dt L2) = eps - dt L Sgn(e+)``, so

* ``|eps| <= dt L``: ``e+ = 0`` and the injection is exactly ``u = eps / dt``: the equivalent
  control, with no chattering and no bias, for any step length;
* otherwise ``e+ = (eps - dt L sgn(eps)) / (1 + dt L2)`` and ``|u| <= L + L2 |e+|``: a jump or
  outlier in the measurement is clipped by the switching gain, as in continuous time.

This is a boundary-layer observer whose layer ``dt L`` is exactly the one that makes it
dead-beat; it is stable for every ``dt > 0``. The switching gains follow the paper's
conditions (Eq. 25-27) with a margin and a floor, evaluated with the current wheel speeds and the
clamp range: ``L_R = k (2r/b) |w_R| (1 - s_min) + L_floor`` and ``L_X = k |M| sigma_max + L_floor``.

The injections are noisy (they are the derivative of the measured pose), so they pass a
first-order low-pass filter; the wheel speeds and M in the slip formulas pass the same filter,
so that for a constant slip ``filt(u) / filt(w)`` is exact even while w changes
(docs/derivations.md §2.5, "Filtering consistency"). Where a denominator's filtered value is
below its threshold (standstill, wheel speed near zero) the estimate holds its last value;
estimates are clamped to ``[slip_min, slip_max]`` and ``|sigma| <= sigma_max``.

Inputs are the measured pose, the forward speed M from the pose source (never from the wheels,
which cannot tell M under slip) and the encoder speeds, each as a mean over the interval since
the previous update. The observer never reads the true slip. A measurement it cannot use (a
value non-finite or beyond :data:`INPUT_BOUND`, a stamp not after the last) raises
:class:`ObserverStepError` and changes nothing, so the run goes on as if it had not come.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

from .arraymath import SCALAR, Math, Real
from .geometry import wrap_angle
from .kinematics import SkidSteerGeometry, Slip

DISCRETISATIONS = ("implicit", "explicit")

INPUT_BOUND = 1.0e250
"""Largest magnitude of every value of an :class:`ObserverInput` (m, rad, m/s, rad/s): the
bound of the arithmetic, not of physics. A step multiplies an input by at most about 1e10/b
(1/dt up to 1e9 for a 1 ns step, or dt up to 1.8e10 s, the int64 range, times the model rate
2M/b), so within this bound no step of the implicit form can overflow (at 1.8e308) for any
track width b above 1e-40 m. Physical plausibility is the callers' to judge: the nodes'
message checks (wmr_slip_control.messages) are far tighter, and the offline simulator reports
a diverging closed loop as such, rather than the observer refusing its plant's values first."""
STAMP_BOUND_NS = 2 ** 63
"""Stamps are int64 nanosecond counts, like every ROS clock's: ``-2**63 <= stamp_ns < 2**63``."""


@dataclass(frozen=True)
class ObserverConfig:
    """Observer parameters.

    Attributes:
        geometry: wheel radius and track width used by the slip formulas.
        gain_margin: factor k > 1 on the paper's gain bounds (Eq. 25-27).
        yaw_gain_floor: L_floor of the two yaw channels, rad/s.
        position_gain_floor: L_floor of the X and Y channels, m/s.
        linear_gain: L2, 1/s.
        filter_time_constant: low-pass filter of the injections, s (0 disables it).
        slip_min, slip_max: clamp range of the longitudinal estimates.
        sigma_max: clamp of |sigma|.
        min_wheel_speed: below this filtered |w| (rad/s) a side's slip holds.
        min_forward_speed: below this filtered |M| (m/s) sigma holds.
        discretisation: "implicit" (default) or "explicit" (the paper's literal Euler form,
            kept to measure the difference).
    """

    geometry: SkidSteerGeometry = SkidSteerGeometry()
    gain_margin: float = 1.5
    yaw_gain_floor: float = 0.5
    position_gain_floor: float = 0.2
    linear_gain: float = 5.0
    filter_time_constant: float = 0.05
    slip_min: float = -0.5
    slip_max: float = 0.9
    sigma_max: float = 0.5
    min_wheel_speed: float = 1.0
    min_forward_speed: float = 0.05
    discretisation: str = "implicit"

    def __post_init__(self) -> None:
        def check(name: str, ok: bool, requirement: str) -> None:
            if not ok:
                raise ValueError(f"observer {name} must be {requirement}, got {getattr(self, name)!r}")

        check("gain_margin", math.isfinite(self.gain_margin) and self.gain_margin > 1.0, "> 1")
        for name in ("yaw_gain_floor", "position_gain_floor", "min_wheel_speed", "min_forward_speed"):
            value = getattr(self, name)
            check(name, math.isfinite(value) and value > 0.0, "> 0")
        for name in ("linear_gain", "filter_time_constant"):
            value = getattr(self, name)
            check(name, math.isfinite(value) and value >= 0.0, ">= 0")
        check("slip_min", -1.0 <= self.slip_min <= 0.0, "in [-1, 0]")
        check("slip_max", math.isfinite(self.slip_max) and self.slip_min < self.slip_max < 1.0,
              "above slip_min and below 1")
        check("sigma_max", math.isfinite(self.sigma_max) and 0.0 < self.sigma_max <= 1.0, "in (0, 1]")
        check("discretisation", self.discretisation in DISCRETISATIONS, f"one of {DISCRETISATIONS}")


class ObserverInput(NamedTuple):
    """One measurement: stamp (ns), pose in ``odom`` (m, m, rad), forward speed M (m/s) and
    encoder speeds (rad/s), the speeds as means over the interval since the previous one."""

    stamp_ns: int
    x: float
    y: float
    yaw: float
    forward_speed: float
    wheel_left: float
    wheel_right: float


class SlipEstimate(NamedTuple):
    """Estimated slip at ``stamp_ns``; the flags say which values were updated (observable) at
    this step rather than held."""

    stamp_ns: int
    left: float
    right: float
    sigma: float
    left_observable: bool
    right_observable: bool
    sigma_observable: bool

    @property
    def alpha(self) -> float:
        """Estimated sideslip angle, rad (``atan(sigma)``; the paper's arccos form is unusable)."""
        return math.atan(self.sigma)

    @property
    def slip(self) -> Slip:
        return Slip(self.left, self.right, self.sigma)


class ObserverStepError(ValueError):
    """A measurement the observer cannot use: beyond the bounds of :meth:`SlidingModeSlipObserver.update`
    or not after the previous one. The observer's state is as before the call."""


class ObserverDivergedError(ObserverStepError):
    """The step would have carried the state out of the float range: the explicit form diverges
    when ``dt * linear_gain > 2`` (docs/observer.md §5); the implicit one cannot, within the
    input bounds. The state is the last finite one; :meth:`SlidingModeSlipObserver.reset`
    starts again."""


def channel_step(estimate: Real, measured: Real, model_rate: Real, switching_gain: Real, linear_gain: Real,
                 dt: Real, angular: bool, implicit: bool, xp: Math = SCALAR) -> tuple[Real, Real]:
    """One step of a sliding-mode channel (see the module docstring), on floats or arrays:
    the new estimate and the injection actually applied over the step."""
    predicted = estimate + dt * model_rate
    innovation = measured - predicted
    if angular:
        innovation = wrap_angle(innovation, xp)
    if implicit:
        layer = dt * switching_gain
        sliding = abs(innovation) <= layer
        if xp.all(sliding):
            residual = 0.0
        else:
            residual = xp.where(sliding, 0.0,
                                (innovation - xp.copysign(layer, innovation)) / (1.0 + dt * linear_gain))
        injection = (innovation - residual) / dt
    else:
        injection = xp.copysign(switching_gain, innovation) + linear_gain * innovation
    return predicted + dt * injection, injection


GainConstants = tuple[Real, Real, Real, Real, Real, Real, Real, Real]
"""The observer's parameters in its gain formulas, as :func:`observer_channels` takes them:
``(margin 2r/b, 1 - slip_min, yaw_gain_floor, margin, sigma_max, position_gain_floor, linear_gain, b)``."""


def gain_constants(config: ObserverConfig) -> GainConstants:
    """:data:`GainConstants` of ``config``; the products are the leading factors of the gain
    formulas, so the gains are bit-identical wherever they are computed."""
    b = config.geometry.track_width
    return (config.gain_margin * (2.0 * config.geometry.wheel_radius / b), 1.0 - config.slip_min,
            config.yaw_gain_floor, config.gain_margin, config.sigma_max, config.position_gain_floor,
            config.linear_gain, b)


def observer_channels(estimates: tuple[Real, Real, Real, Real], last_yaw: Real, x: Real, y: Real, yaw: Real,
                      speed: Real, wheel_left: Real, wheel_right: Real, dt: Real, constants: GainConstants,
                      implicit: bool, xp: Math = SCALAR) -> tuple[tuple[Real, Real, Real, Real], Real, Real, Real]:
    """Steps the four channels (right yaw, left yaw, X, Y) with the gains of Eq. 25-27 at this
    measurement; returns their new estimates, ``u_R``, ``u_L`` and the lateral combination
    ``u_X sin - u_Y cos`` (``M sigma``) at the mid-step heading."""
    yaw_slope, traction_bound, yaw_floor, margin, sigma_max, position_floor, l2, b = constants
    yaw_mid = last_yaw + 0.5 * wrap_angle(yaw - last_yaw, xp)
    c = xp.cos(yaw_mid)
    s = xp.sin(yaw_mid)
    gain_right = yaw_slope * abs(wheel_right) * traction_bound + yaw_floor
    gain_left = yaw_slope * abs(wheel_left) * traction_bound + yaw_floor
    gain_position = margin * abs(speed) * sigma_max + position_floor
    two_m_over_b = 2.0 * speed / b
    right, u_right = channel_step(estimates[0], yaw, -two_m_over_b, gain_right, l2, dt, True, implicit, xp)
    left, u_left = channel_step(estimates[1], yaw, two_m_over_b, gain_left, l2, dt, True, implicit, xp)
    x_hat, u_x = channel_step(estimates[2], x, speed * c, gain_position, l2, dt, False, implicit, xp)
    y_hat, u_y = channel_step(estimates[3], y, speed * s, gain_position, l2, dt, False, implicit, xp)
    return (right, left, x_hat, y_hat), u_right, u_left, u_x * s - u_y * c


Filtered = list[Real]
"""The low-pass filter state ``[u_R, w_R, u_L, w_L, M sigma, M]``."""


def filter_step(filtered: Filtered, a: Real, u_right: Real, wheel_right: Real, u_left: Real, wheel_left: Real,
                lateral_input: Real, speed: Real) -> Filtered:
    """The next state of the common low-pass filter of the injections and their denominators,
    with ``a = dt / (filter_time_constant + dt)``."""
    u_r, w_r, u_l, w_l, lateral, speed_f = filtered
    return [u_r + a * (u_right - u_r), w_r + a * (wheel_right - w_r), u_l + a * (u_left - u_l),
            w_l + a * (wheel_left - w_l), lateral + a * (lateral_input - lateral), speed_f + a * (speed - speed_f)]


def filtered_slip(filtered: Filtered, held: tuple[Real, ...], b_over_2r: Real, config: ObserverConfig,
                  xp: Math = SCALAR) -> tuple[Real, Real, Real, Real, Real, Real]:
    """Slip ratios of the filtered quantities, clamped; an unobservable one holds its ``held``
    value. Returns (left, right, sigma) and whether each was observable."""
    u_r, w_r, u_l, w_l, lateral, speed_f = filtered
    right_ok = abs(w_r) >= config.min_wheel_speed
    left_ok = abs(w_l) >= config.min_wheel_speed
    sigma_ok = abs(speed_f) >= config.min_forward_speed
    low, high = config.slip_min, config.slip_max
    sigma_max = config.sigma_max
    slip_right = _held_unless(right_ok, 1.0 - b_over_2r * u_r / _safe(right_ok, w_r, xp), held[1], low, high, xp)
    slip_left = _held_unless(left_ok, 1.0 + b_over_2r * u_l / _safe(left_ok, w_l, xp), held[0], low, high, xp)
    sigma = _held_unless(sigma_ok, lateral / _safe(sigma_ok, speed_f, xp), held[2], -sigma_max, sigma_max, xp)
    return slip_left, slip_right, sigma, left_ok, right_ok, sigma_ok


def _safe(observable: Any, denominator: Real, xp: Math) -> Real:
    """The denominator where observable, 1.0 elsewhere (where the ratio is not used)."""
    return denominator if xp.all(observable) else xp.where(observable, denominator, 1.0)


def _held_unless(observable: Any, ratio: Real, held: Real, low: Real, high: Real, xp: Math) -> Real:
    """``ratio`` clamped to [low, high] where observable, ``held`` elsewhere."""
    if not xp.any(observable):
        return held
    clamped = xp.minimum(xp.maximum(ratio, low), high)
    return clamped if xp.all(observable) else xp.where(observable, clamped, held)


class SlidingModeSlipObserver:
    """Estimates s_L, s_R and sigma online; call :meth:`update` once per measurement."""

    def __init__(self, config: ObserverConfig) -> None:
        self.config = config
        r = config.geometry.wheel_radius
        b = config.geometry.track_width
        self._two_r_over_b = 2.0 * r / b
        self._b_over_2r = b / (2.0 * r)
        self._gain_constants = gain_constants(config)
        self._implicit = config.discretisation == "implicit"
        self.reset()

    def reset(self) -> None:
        """Forget everything; the next update re-initialises the channels on its measurement."""
        # The four channels' estimates (right yaw, left yaw, X, Y); None before the first measurement.
        self._channels: tuple[float, float, float, float] | None = None
        self._last_stamp_ns = 0
        self._last_yaw = 0.0
        self._slip_values: tuple[float, float, float, bool, bool, bool] = (0.0, 0.0, 0.0, False, False, False)
        self._estimate: SlipEstimate | None = None
        self._filtered = [0.0] * 6

    @property
    def estimate(self) -> SlipEstimate:
        if self._estimate is None:
            self._estimate = SlipEstimate(self._last_stamp_ns, *self._slip_values)
        return self._estimate

    def update(self, measurement: ObserverInput) -> SlipEstimate:
        """Advance to ``measurement`` and return the estimate at its stamp.

        The first measurement only initialises the channels (estimates start at 0, as in the
        paper). The stamp must be an int64 nanosecond count (:data:`STAMP_BOUND_NS`) and
        every value at most :data:`INPUT_BOUND` in magnitude: within these bounds no step of
        the implicit form can overflow, whatever its length (1 ns to the whole int64 range).

        Raises:
            ObserverStepError: a value non-finite or beyond its bound, or a stamp not after the
                previous one; nothing is changed, so the next good measurement continues as if
                this one had not come.
            ObserverDivergedError: the step would overflow the state (explicit form only);
                nothing is changed.
        """
        self.advance(*measurement)
        return self.estimate

    def advance(self, stamp_ns: int, x: float, y: float, yaw: float, forward_speed: float, wheel_left: float,
                wheel_right: float) -> tuple[float, float, float]:
        """:meth:`update` on the measurement's values (the fields of :class:`ObserverInput`), with
        the same checks and errors, for a caller that reads only the slip: ``(left, right,
        sigma)``; :attr:`estimate` builds the full record when asked."""
        _check_bounds(stamp_ns, x, y, yaw, forward_speed, wheel_left, wheel_right)
        channels = self._channels
        if channels is None:
            self._start(stamp_ns, x, y, yaw, forward_speed, wheel_left, wheel_right)
            return 0.0, 0.0, 0.0
        if stamp_ns <= self._last_stamp_ns:
            raise ObserverStepError(
                f"observer input stamp {stamp_ns} ns is not after the previous {self._last_stamp_ns} ns")
        dt = (stamp_ns - self._last_stamp_ns) * 1e-9
        estimates, u_right, u_left, lateral = observer_channels(
            channels, self._last_yaw, x, y, yaw, forward_speed, wheel_left, wheel_right, dt, self._gain_constants,
            self._implicit)
        filtered = filter_step(self._filtered, dt / (self.config.filter_time_constant + dt), u_right, wheel_right,
                               u_left, wheel_left, lateral, forward_speed)
        # One test instead of ten: the sum is non-finite when a term is, and when the terms come
        # within a factor of ten of overflow, which is divergence too.
        if not math.isfinite(sum(filtered) + sum(estimates)):
            raise ObserverDivergedError(
                f"observer diverged at stamp {stamp_ns} ns (explicit form with dt * linear_gain = "
                f"{dt * self.config.linear_gain:.3g} > 2?); state kept, reset() to start again")
        self._channels = estimates
        self._filtered = filtered
        self._last_stamp_ns = stamp_ns
        self._last_yaw = yaw
        self._slip_values = values = filtered_slip(filtered, self._slip_values, self._b_over_2r, self.config)
        self._estimate = None
        return values[0], values[1], values[2]

    def _start(self, stamp_ns: int, x: float, y: float, yaw: float, forward_speed: float, wheel_left: float,
               wheel_right: float) -> None:
        self._channels = (yaw, yaw, x, y)
        k = self._two_r_over_b
        # Filter states consistent with zero slip, so the first estimates are exactly 0.
        self._filtered = [k * wheel_right, wheel_right, -k * wheel_left, wheel_left, 0.0, forward_speed]
        self._last_stamp_ns = stamp_ns
        self._last_yaw = yaw
        self._slip_values = (0.0, 0.0, 0.0, False, False, False)
        self._estimate = None


_VALUE_FIELDS = ObserverInput._fields[1:]


def _check_bounds(stamp: int, x: float, y: float, yaw: float, speed: float, left: float, right: float) -> None:
    high = INPUT_BOUND
    low = -high
    # Comparisons with NaN are False, so this one expression also refuses NaN and inf; it is the
    # common case, and costs less than the finiteness test it replaces.
    if (-STAMP_BOUND_NS <= stamp < STAMP_BOUND_NS and low <= x <= high and low <= y <= high
            and low <= yaw <= high and low <= speed <= high and low <= left <= high and low <= right <= high):
        return
    if not -STAMP_BOUND_NS <= stamp < STAMP_BOUND_NS:
        raise ObserverStepError(f"observer input stamp_ns = {stamp!r} is not an int64 nanosecond count")
    for name, value in zip(_VALUE_FIELDS, (x, y, yaw, speed, left, right), strict=True):
        if not math.isfinite(value):
            raise ObserverStepError(f"non-finite observer input {name} = {value!r} at stamp {stamp} ns")
        if abs(value) > high:
            raise ObserverStepError(f"observer input {name} = {value:.6g} at stamp {stamp} ns is beyond +-{high:g}")
