"""One vocabulary for every human surface: run pages, charts, the PDF report and the mismatch
page name a run's channels with the same words.

The three joint-1 currents are the ones people mix up, so none of them is called "raw":

- **robot current (no drift)** — the robot's own reading (``robot.actual_current_0``), before
  any drift is injected; what the mismatch analysis fits;
- **measured current (drift injected)** — what the controller reads and stops on
  (``controller.current_meas_a``): the robot's reading plus the injected drift;
- **filtered current (running median)** — the causal running median of the measured current
  (``controller.current_filtered_a``), the net's input and the ``filtered`` stop signal.

Units: the labels carry none; each channel states the unit a person sees (degrees for angles,
as the paper) beside its SI unit in the stored series and the API.
"""

from __future__ import annotations

from dataclasses import dataclass

from app.core.units import DEG_PER_RAD


@dataclass(frozen=True)
class Channel:
    """A stored channel's words: ``label`` (legends, tables), ``unit`` shown to people,
    ``unit_si`` of the stored series / API, and ``meaning`` (one sentence)."""

    label: str
    unit: str
    unit_si: str
    meaning: str


CHANNELS: dict[str, Channel] = {
    "robot.actual_q_0": Channel(
        "joint 1 position", "°", "rad", "the robot's joint-1 encoder angle"
    ),
    "robot.actual_qd_0": Channel(
        "measured velocity", "°/s", "rad/s", "the robot's joint-1 velocity"
    ),
    "robot.actual_current_0": Channel(
        "robot current (no drift)",
        "A",
        "A",
        "the robot's own joint-1 current reading, before any drift is injected",
    ),
    "controller.current_meas_a": Channel(
        "measured current (drift injected)",
        "A",
        "A",
        "the current the controller reads and stops on: the robot's reading plus the drift",
    ),
    "controller.current_filtered_a": Channel(
        "filtered current (running median)",
        "A",
        "A",
        "the causal running median of the measured current (the net's input)",
    ),
    "controller.v_pred_deg_s": Channel(
        "predicted velocity (net)", "°/s", "°/s", "the velocity net's prediction"
    ),
    "controller.v_cmd_deg_s": Channel(
        "commanded velocity", "°/s", "°/s", "the speed command sent to the robot"
    ),
    "sensor.raw": Channel(
        "sensor raw counts (FDC2214)", "counts", "counts", "the capacitive sensor's reading"
    ),
    "derived.force_n": Channel(
        "contact force (via calibration)",
        "N",
        "N",
        "the surrogate's contact force from the sensor counts through the device calibration",
    ),
    "derived.deformation_mm": Channel(
        "deformation (via calibration)",
        "mm",
        "mm",
        "the surrogate's deformation from the sensor counts through the device calibration",
    ),
}


def label(channel: str) -> str:
    """The label of a stored channel (KeyError naming it when the vocabulary has none)."""
    try:
        return CHANNELS[channel].label
    except KeyError:
        raise KeyError(f"no vocabulary entry for channel {channel!r}") from None


#: The mismatch analysis's four channels (``app.mismatch``) in the same words.
MISMATCH_CHANNELS: dict[str, str] = {
    "current": label("robot.actual_current_0"),
    "position": label("robot.actual_q_0"),
    "velocity": label("robot.actual_qd_0"),
    "sensor": "sensor Δcounts",
}


#: SI units with an angle in them → (factor, the unit people are shown): degrees on every
#: human surface, as the paper; SI stays in the API, the stored series and the JSON results.
ANGLE_UNITS: dict[str, tuple[float, str]] = {
    "rad": (DEG_PER_RAD, "°"),
    "rad/s": (DEG_PER_RAD, "°/s"),
    "rad/s²": (DEG_PER_RAD, "°/s²"),
    "rad/(N·m)": (DEG_PER_RAD, "°/(N·m)"),
    "1/rad": (1.0 / DEG_PER_RAD, "1/°"),
    "N·m·s/rad": (1.0 / DEG_PER_RAD, "N·m·s/°"),
}


def shown_unit(unit_si: str) -> tuple[float, str]:
    """(factor, unit) to show a value stated in ``unit_si``: degrees for angles, else (1, it)."""
    return ANGLE_UNITS.get(unit_si, (1.0, unit_si))


def shown(value, unit_si: str):
    """``value`` (a number, None or a list of them) and its unit as people are shown them."""
    factor, unit = shown_unit(unit_si)
    if factor == 1.0:
        return value, unit

    def one(v):
        return None if v is None else float(v) * factor

    return ([one(v) for v in value] if isinstance(value, list | tuple) else one(value)), unit
