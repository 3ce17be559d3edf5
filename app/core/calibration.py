"""Biofidelic device calibration: force and deformation as linear functions of Δcounts.

As in the paper (§3.2, Fig. 7), the fits apply to the *change* in FDC2214 raw counts from the
start of a run (Δcounts = raw − raw at the run's first sensor sample), which removes the unloaded
baseline. A calibration is data attached to a device, never a constant in code: the twin's default
device and the paper's published preset are both instances of :class:`DeviceCalibration`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

#: Name of the twin's default device calibration (:func:`app.core.params.twin_device_calibration`).
TWIN_DEFAULT_NAME = "twin-default"

#: Nominal forces of the paper's indentation test (N).
INDENTATION_TEST_FORCES_N = (20.0, 30.0, 40.0, 50.0, 60.0)


@dataclass(frozen=True)
class LinearFit:
    """y = slope · Δcounts + intercept, with the fit's coefficient of determination.

    Units: ``slope`` in [y-unit per count], ``intercept`` in [y-unit]; ``r2`` dimensionless
    (NaN when unknown, e.g. a published preset without raw data). ``covariance``: the OLS
    covariance of (slope, intercept), ``[[var_slope, cov], [cov, var_intercept]]`` in the
    squared units of each (``None`` when unknown: a published preset without its raw data).
    """

    slope: float
    intercept: float
    r2: float = float("nan")
    covariance: tuple[tuple[float, float], tuple[float, float]] | None = None

    def __post_init__(self):
        if self.covariance is not None:
            c = np.asarray(self.covariance, dtype=float)
            if c.shape != (2, 2) or not np.all(np.isfinite(c)):
                raise ValueError(
                    f"covariance must be a finite 2x2 matrix [[var_slope, cov], "
                    f"[cov, var_intercept]], got {self.covariance!r}"
                )
            object.__setattr__(self, "covariance", ((c[0, 0], c[0, 1]), (c[1, 0], c[1, 1])))

    def u_value(self, delta_counts) -> np.ndarray | None:
        """Standard uncertainty of the fitted line's value at ``delta_counts`` (y-units), from
        :attr:`covariance` (``u² = x²·var_s + var_i + 2·x·cov``); ``None`` when unknown."""
        if self.covariance is None:
            return None
        x = np.asarray(delta_counts, dtype=float)
        (vs, cv), (_, vi) = self.covariance
        return np.sqrt(np.maximum(x * x * vs + vi + 2.0 * x * cv, 0.0))

    def __call__(self, delta_counts):
        return self.slope * np.asarray(delta_counts, dtype=float) + self.intercept

    def inverse(self, y):
        """Δcounts that map to ``y``."""
        return (np.asarray(y, dtype=float) - self.intercept) / self.slope

    def as_list(self) -> list[float]:
        """``[slope, intercept]`` as stored in run.json ``sensor.force_fit``."""
        return [float(self.slope), float(self.intercept)]


@dataclass(frozen=True)
class DeviceCalibration:
    """Calibration of one biofidelic device.

    ``force_fit``: force in N vs Δcounts. ``deformation_fit``: deformation in mm vs Δcounts
    (mm, as the paper reports deformation). ``name`` identifies the device/preset; ``date`` is an
    ISO date string of the indentation test; ``source`` says where the numbers come from.
    ``force_range_n``: (lowest, highest) force of the indentation test the fits were made on, N
    (``None``: not recorded; see :meth:`fit_force_range_n`).

    **Deformation from contact** (:meth:`deformation_mm`). A line fitted to a stiffening
    surrogate over 20–60 N has a positive intercept (3.4 mm for the twin's device): it is the
    linearisation of the toe region, not a deformation at zero force. The deformation is
    therefore

    * 0 mm where the calibrated force is ≤ 0 N (no load, no contact);
    * the fit's value inside and above the fitted force range (above it: extrapolated, the
      run's validity flags it);
    * below the range, the chord from (0 N, 0 mm) to the fit's value at the range's lowest
      force — continuous at both ends and zero at zero force (an extrapolation too; for a
      stiffening material it under-reads a little);
    * where the range is unknown (e.g. the paper's published preset): the fit minus its value
      at zero force (Δcounts where the force fit gives 0 N), clamped at 0.

    The raw fit stays available as ``deformation_fit(delta_counts)``.
    """

    name: str
    force_fit: LinearFit
    deformation_fit: LinearFit
    date: str = ""
    source: str = ""
    notes: str = ""
    extra: dict = field(default_factory=dict)
    force_range_n: tuple[float, float] | None = None

    def fit_force_range_n(self) -> tuple[float, float] | None:
        """Force range (N) the fits were made on: :attr:`force_range_n`, else
        ``extra["force_range_n"]``, else — for the twin's default device, whose virtual
        indentation test has fixed forces — that test's range; ``None`` if unknown."""
        rng = self.force_range_n or self.extra.get("force_range_n")
        if rng is None and self.name == TWIN_DEFAULT_NAME:
            rng = (min(INDENTATION_TEST_FORCES_N), max(INDENTATION_TEST_FORCES_N))
        if rng is None:
            return None
        lo, hi = (float(v) for v in rng)
        return (lo, hi)

    def force_n(self, delta_counts):
        """Force in N for Δcounts."""
        return self.force_fit(delta_counts)

    def deformation_mm(self, delta_counts):
        """Deformation from contact in mm for Δcounts (see the class docstring): 0 mm at no
        load, the fit within its range, never the fit's intercept at zero force."""
        delta = np.asarray(delta_counts, dtype=float)
        force = self.force_n(delta)
        fitted = self.deformation_fit(delta)
        rng = self.fit_force_range_n()
        if rng is None or self.force_fit.slope == 0.0:
            zero = float(self.deformation_fit(self.force_fit.inverse(0.0)))
            out = fitted - zero
        else:
            lo = rng[0]
            if lo <= 0.0:
                out = fitted
            else:
                at_lo = float(self.deformation_fit(self.force_fit.inverse(lo)))
                out = np.where(force >= lo, fitted, at_lo * force / lo)
        return np.where(force > 0.0, np.maximum(out, 0.0), 0.0)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> DeviceCalibration:
        return cls(
            name=data["name"],
            force_fit=LinearFit(**_fit_fields(data["force_fit"])),
            deformation_fit=LinearFit(**_fit_fields(data["deformation_fit"])),
            date=data.get("date", ""),
            source=data.get("source", ""),
            notes=data.get("notes", ""),
            extra=dict(data.get("extra", {})),
            force_range_n=(
                None if data.get("force_range_n") is None else tuple(data["force_range_n"])
            ),
        )


def _fit_fields(data: dict) -> dict:
    out = dict(data)
    if out.get("covariance") is not None:
        out["covariance"] = tuple(tuple(float(v) for v in row) for row in out["covariance"])
    return out


#: Force slope of the paper's device (§3.2), N/count; the centre of the plausible band.
PAPER_FORCE_SLOPE_N_PER_COUNT = 0.00052
#: Deformation slope of the paper's device (§3.2), mm/count.
PAPER_DEFORMATION_SLOPE_MM_PER_COUNT = 3.67e-5
#: A calibration's slopes must lie within this factor of the paper's (either way). The
#: FDC2214's output is the ratio f_sensor/f_ref·2²⁸ (independent of RCOUNT), so another build
#: of the surrogate changes the slope by its tank and foam, not by orders of magnitude; a slope
#: of 0 (every force reads 0 N: any run passes) or of the wrong sign is no calibration at all.
PLAUSIBLE_SLOPE_FACTOR = 20.0


class ImplausibleCalibrationError(ValueError):
    """A calibration whose fit cannot describe the biofidelic device; ``field`` names the value
    (``force_slope`` or ``deformation_slope``)."""

    def __init__(self, message: str, *, field: str) -> None:
        super().__init__(message)
        self.field = field


def check_plausible_slopes(
    force_slope_n_per_count: float, deformation_slope_mm_per_count: float
) -> None:
    """Refuse a calibration whose slopes are not finite and positive or lie outside
    :data:`PLAUSIBLE_SLOPE_FACTOR` of the paper's device (a calibration decides every verdict:
    with force slope 0 a run that hit the forearm at 200 N is stored as a pass at 0 N).

    Raises:
        ImplausibleCalibrationError: naming the slope, its value and the accepted band.
    """
    for name, value, paper, unit in (
        ("force_slope", force_slope_n_per_count, PAPER_FORCE_SLOPE_N_PER_COUNT, "N/count"),
        (
            "deformation_slope",
            deformation_slope_mm_per_count,
            PAPER_DEFORMATION_SLOPE_MM_PER_COUNT,
            "mm/count",
        ),
    ):
        lo, hi = paper / PLAUSIBLE_SLOPE_FACTOR, paper * PLAUSIBLE_SLOPE_FACTOR
        v = float(value)
        if not np.isfinite(v) or not lo <= v <= hi:
            raise ImplausibleCalibrationError(
                f"{name}: {v:g} {unit} is not a calibration of the biofidelic device "
                f"(accepted: {lo:.3g}–{hi:.3g} {unit}, within ×{PLAUSIBLE_SLOPE_FACTOR:g} of the "
                f"paper's {paper:g}; a slope ≤ 0 would read every contact as 0 N or less)",
                field=name,
            )


#: The paper's published fits (§3.2): force = 0.00052·counts + 20.56 N, deformation =
#: 3.67e-5·counts + 11.13 mm, R² 0.98 and 0.92. Kept as a named preset; note they are not
#: consistent with the paper's own Fig. 10 (47 N ↔ 12.99 mm by these fits vs 8.47 mm reported).
PAPER_PRESET = DeviceCalibration(
    name="paper-2023-fig7",
    force_fit=LinearFit(0.00052, 20.56, 0.98),
    deformation_fit=LinearFit(3.67e-5, 11.13, 0.92),
    source="paper §3.2 / Fig. 7 (published fits)",
    notes="inconsistent with the paper's Fig. 10: 47 N maps to 12.99 mm, the paper reports 8.47 mm",
)

#: Named calibrations a lab may attach to a sensor instead of fitting its own (by name): the
#: paper's published fits. ``POST /api/v1/devices/{id}/calibrations/presets/{name}`` stores one.
CALIBRATION_PRESETS: dict[str, DeviceCalibration] = {PAPER_PRESET.name: PAPER_PRESET}
