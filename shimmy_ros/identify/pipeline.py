"""From bags to fitted parameters: read, split into responses, measure, fit (``shimmy identify``)."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from shimmy_ros.errors import ShimmyError
from shimmy_ros.identify.bag_input import BagSeries, read_series
from shimmy_ros.identify.fit import Identification, ModePoint, identify
from shimmy_ros.identify.measure import MeasurementError, ModeMeasurement, measure_response
from shimmy_ros.identify.responses import Response, ResponseSettings, find_responses

__all__ = ["BagIdentification", "NoResponseError", "identify_bags", "measure_responses"]


class NoResponseError(ShimmyError):
    """No response in the data could be measured."""


@dataclass
class BagIdentification:
    """The bags read, every response found (measured or skipped, with why) and the fit."""

    series: list[BagSeries]
    responses: list[Response]
    measurements: dict[int, ModeMeasurement]  # by position in ``responses``
    fit: Identification

    def as_dict(self) -> dict:
        """Return a JSON-friendly description: bags, responses with their measurement, the fit."""
        rows = []
        for i, response in enumerate(self.responses):
            row = response.as_dict()
            measured = self.measurements.get(i)
            row["measurement"] = measured.as_dict() if measured else None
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
        measured[i] = m
        label = f"{response.source}#{response.index}" if response.source else str(response.index)
        points.append(
            ModePoint(
                response.speed_m_s, m.sigma_1_s, m.sigma_std_1_s, m.omega_rad_s, m.omega_std_rad_s, label
            )
        )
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
    return BagIdentification(
        series, responses, measured, identify(model, parameter_set, overrides, points, fit_names)
    )
