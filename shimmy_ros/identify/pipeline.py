"""From bags to fitted parameters: read, split into responses, measure, fit (``shimmy identify``)."""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from shimmy_ros.errors import ShimmyError
from shimmy_ros.identify.bag_input import BagSeries, read_series
from shimmy_ros.identify.fit import Identification, ModePoint, identify, mode_point
from shimmy_ros.identify.measure import MeasurementError, ModeMeasurement, measure_response
from shimmy_ros.identify.responses import Response, ResponseSettings, find_responses

__all__ = [
    "ANGLE_RESOLUTION_RAD",
    "BagIdentification",
    "NoResponseError",
    "identify_bags",
    "measure_responses",
]

# No recording resolves the caster angle finer than about a microradian (a 22-bit encoder's step is
# 1.5 urad), but a simulation's is exact to roundoff: on the treadmill_test run's bag the responses'
# residuals were 1e-11 to 1e-6 rad and their std devs 1e-8 to 1e-4 1/s, far below what the measurement
# is biased by (the faster modes' remnant after one period, the sim's stepping), so a fit within 1e-7
# of the truth read as poor (reduced chi-square 1400) and its 95 % intervals, 1e-7 wide, missed it. A
# residual below this resolution scales its std devs as if it were this large; a recording's noise
# (20 dB below mrad responses: 1e-4 rad) is never below it.
ANGLE_RESOLUTION_RAD = 1e-6


class NoResponseError(ShimmyError):
    """No response in the data could be measured."""


@dataclass
class BagIdentification:
    """The bags read, every response found (measured or skipped, with why) and the fit."""

    series: list[BagSeries]
    responses: list[Response]
    measurements: dict[int, ModeMeasurement]  # by position in ``responses``
    fit: Identification
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        """Return a JSON-friendly description: bags, responses with their measurement, the fit."""
        rows = []
        for i, response in enumerate(self.responses):
            row = response.as_dict()
            measured = self.measurements.get(i)
            row["measurement"] = measured.as_dict() if measured else None
            if measured and measured.residual_rms_rad < ANGLE_RESOLUTION_RAD:
                row["measurement"]["std_at_resolution_rad"] = ANGLE_RESOLUTION_RAD
            rows.append(row)
        return {
            "bags": [
                {
                    "path": s.directory,
                    "sha256": s.sha256,
                    "state_topic": s.state_topic,
                    "speed_topic": s.speed_topic,
                    "kick_topic": s.kick_topic,
                    "samples": int(s.stamps_ns.size),
                    "stamp_source": s.stamp_source,
                    "dropped": dict(s.dropped),
                }
                for s in self.series
            ],
            "responses": rows,
            "identification": self.fit.as_dict(),
            "notes": list(self.notes),
        }


def measure_responses(
    responses: Sequence[Response], skip_periods: float = 1.0
) -> tuple[dict[int, ModeMeasurement], list[ModePoint]]:
    """Measure every response not skipped; one that holds no mode is marked skipped with the reason."""
    measured: dict[int, ModeMeasurement] = {}
    points = []
    for i, response in enumerate(responses):
        if response.skipped:
            continue
        try:
            m = measure_response(
                response.t_s, response.angle_rad, response.frequency_hz, skip_periods=skip_periods
            )
        except MeasurementError as exc:
            response.skipped = str(exc)
            continue
        if 0 < m.residual_rms_rad < ANGLE_RESOLUTION_RAD:
            k = ANGLE_RESOLUTION_RAD / m.residual_rms_rad
            cycle = m.cycle
            if cycle is not None:
                cycle = dataclasses.replace(
                    cycle,
                    amplitude_std_rad=k * cycle.amplitude_std_rad,
                    frequency_std_hz=k * cycle.frequency_std_hz,
                )
            m = dataclasses.replace(
                m, sigma_std_1_s=k * m.sigma_std_1_s, omega_std_rad_s=k * m.omega_std_rad_s, cycle=cycle
            )
        measured[i] = m
        label = f"{response.source}#{response.index}" if response.source else str(response.index)
        points.append(mode_point(m, response.speed_m_s, label))
    return measured, points


def identify_bags(
    bags: Sequence[str | os.PathLike[str]],
    model: str,
    parameter_set: str | None,
    fit_names: Sequence[str],
    overrides: Mapping[str, float] | None = None,
    *,
    joint: str = "caster",
    state_topic: str | None = None,
    speed_topic: str | None = None,
    settings: ResponseSettings | None = None,
    skip_periods: float = 1.0,
) -> BagIdentification:
    """Identify ``fit_names`` of ``model`` from the kick responses in ``bags``.

    Without a speed topic a bag's responses take its run configuration's towing_speed. No
    measurable response at all raises :class:`NoResponseError` with what was found.
    """
    series, responses = [], []
    names = [os.path.basename(os.path.normpath(str(path))) for path in bags]
    if len(set(names)) < len(names):
        names = [str(path) for path in bags]  # two bags of one name: the paths tell them apart
    for path, name in zip(bags, names, strict=True):
        s = read_series(path, joint=joint, state_topic=state_topic, speed_topic=speed_topic)
        series.append(s)
        speed = (s.speed_stamps_ns, s.speed_m_s) if s.speed_m_s.size else None
        kicks = s.kick_stamps_ns if s.kick_topic else None
        responses += find_responses(
            s.stamps_ns,
            s.angle_rad,
            speed=speed,
            constant_speed=s.run_speed_m_s,
            kick_stamps_ns=kicks,
            settings=settings,
            source=name,
        )
    measured, points = measure_responses(responses, skip_periods)
    if not points:
        reasons = sorted({r.skipped for r in responses if r.skipped})
        found = f"{len(responses)} found, all skipped: {'; '.join(reasons)}" if responses else "no kick found"
        raise NoResponseError(f"no usable kick response in {', '.join(map(str, bags))} ({found})")
    notes = []
    exact = [i for i, m in measured.items() if m.residual_rms_rad < ANGLE_RESOLUTION_RAD]
    if exact:
        notes.append(
            f"{len(exact)} of {len(measured)} responses fit to below {ANGLE_RESOLUTION_RAD:g} rad "
            "(noise-free: a simulation's record); their std devs are taken at that angle resolution"
        )
    skipped = [r for r in responses if r.skipped.startswith("towing speed changed")]
    if skipped:
        notes.append(
            f"{len(skipped)} responses skipped: the towing speed changed during them "
            "(--speed-policy mean takes their mean speed)"
        )
    averaged = [r for r in responses if not r.skipped and r.speed_note.startswith("mean")]
    if averaged:
        notes.append(f"{len(averaged)} responses at their mean towing speed: it changed during them")
    fit = identify(model, parameter_set, overrides, points, fit_names)
    return BagIdentification(series, responses, measured, fit, notes)
