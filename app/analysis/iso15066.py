"""ISO/TS 15066 body model as data, plus the Annex A transient-contact relations.

The numbers come from ``shared/reference/iso_ts_15066.md`` (the standard's text is copyrighted;
only its numbers are used). Values that reference marks "(unconfirmed)" are flagged per region in
:attr:`BodyRegion.unconfirmed` / :attr:`BodyRegion.unconfirmed_fields` so the UI and PDF can show
them as such.

Units are in every name: forces in N, pressures in N/cm², masses in kg, the body-region spring
constant in N/mm (as the table gives it; Annex A formulas convert it to N/m), speeds in m/s,
energies in J.

Transient limits (force and pressure) are 2 × the quasi-static ones, except ``skull_forehead``
and ``face``, where transient contact is not permissible (``force_transient_n is None``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

#: The limit table this module holds, named in every verdict and report (versioned: a new table
#: gets a new ``id``/``version``, old verdicts keep naming the one they were judged against).
LIMIT_TABLE: Mapping[str, str] = MappingProxyType(
    {
        "id": "iso-ts-15066-2016-annex-a",
        "version": "2026-12",
        "name": "ISO/TS 15066:2016 Annex A values, as used by ISO 10218-2:2025",
        "source": "shared/reference/iso_ts_15066.md (status checked 2026-12)",
    }
)

#: Ratio transient / quasi-static limit for regions where transient contact is permissible.
TRANSIENT_FACTOR = 2.0

#: Field names used in :attr:`BodyRegion.unconfirmed_fields`.
FIELD_FORCE_QS = "force_quasi_static_n"
FIELD_FORCE_TR = "force_transient_n"
FIELD_PRESSURES_QS = "pressures_quasi_static_n_cm2"

_N_PER_M_PER_N_PER_MM = 1000.0


@dataclass(frozen=True)
class BodyRegion:
    """One ISO/TS 15066 body region.

    Attributes:
        region_id: stable identifier, e.g. ``"lower_arm_wrist"``.
        name: human-readable region name.
        force_quasi_static_n: permissible quasi-static (clamping) force in N.
        force_transient_n: permissible transient force in N, ``None`` where transient contact is
            not permissible (skull/forehead, face).
        pressures_quasi_static_n_cm2: permissible quasi-static pressure in N/cm² per body
            location (snake_case keys, e.g. ``"forearm_muscle"``); read-only mapping.
        effective_mass_kg: effective mass of the body region m_H in kg.
        spring_constant_n_per_mm: effective spring constant K of the body region in N/mm.
        unconfirmed: True if any of the region's values is marked unconfirmed.
        unconfirmed_fields: names of the fields whose values are unconfirmed.
    """

    region_id: str
    name: str
    force_quasi_static_n: float
    force_transient_n: float | None
    pressures_quasi_static_n_cm2: Mapping[str, float] = field(hash=False)
    effective_mass_kg: float
    spring_constant_n_per_mm: float
    unconfirmed: bool = False
    unconfirmed_fields: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        # Keep the registry immutable: store pressures as a read-only mapping.
        object.__setattr__(
            self,
            "pressures_quasi_static_n_cm2",
            MappingProxyType(dict(self.pressures_quasi_static_n_cm2)),
        )
        if self.unconfirmed != bool(self.unconfirmed_fields):
            raise ValueError(
                f"region {self.region_id!r}: unconfirmed={self.unconfirmed} disagrees with "
                f"unconfirmed_fields={self.unconfirmed_fields!r}"
            )

    @property
    def transient_permissible(self) -> bool:
        """Whether transient contact with this region is permissible at all."""
        return self.force_transient_n is not None

    @property
    def pressures_transient_n_cm2(self) -> Mapping[str, float] | None:
        """Permissible transient pressures in N/cm² (2 × quasi-static), ``None`` if not
        permissible."""
        if not self.transient_permissible:
            return None
        return MappingProxyType(
            {k: TRANSIENT_FACTOR * v for k, v in self.pressures_quasi_static_n_cm2.items()}
        )

    @property
    def spring_constant_n_per_m(self) -> float:
        """Effective spring constant K in N/m (the table's N/mm × 1000)."""
        return self.spring_constant_n_per_mm * _N_PER_M_PER_N_PER_MM

    def to_dict(self) -> dict:
        """Plain JSON-serialisable dict (pressures as a plain dict, fields as a list)."""
        transient_p = self.pressures_transient_n_cm2
        return {
            "region_id": self.region_id,
            "name": self.name,
            "force_quasi_static_n": self.force_quasi_static_n,
            "force_transient_n": self.force_transient_n,
            "pressures_quasi_static_n_cm2": dict(self.pressures_quasi_static_n_cm2),
            "pressures_transient_n_cm2": None if transient_p is None else dict(transient_p),
            "effective_mass_kg": self.effective_mass_kg,
            "spring_constant_n_per_mm": self.spring_constant_n_per_mm,
            "unconfirmed": self.unconfirmed,
            "unconfirmed_fields": list(self.unconfirmed_fields),
        }


def _region(
    region_id: str,
    name: str,
    force_qs_n: float,
    pressures_n_cm2: dict[str, float],
    mass_kg: float,
    k_n_per_mm: float,
    *,
    transient_permissible: bool = True,
    force_unconfirmed: bool = False,
    pressures_unconfirmed: bool = False,
) -> BodyRegion:
    """Build a region; transient force = 2 × quasi-static where permissible.

    An unconfirmed quasi-static force makes the derived transient force unconfirmed too.
    """
    fields: list[str] = []
    if force_unconfirmed:
        fields.append(FIELD_FORCE_QS)
        if transient_permissible:
            fields.append(FIELD_FORCE_TR)
    if pressures_unconfirmed:
        fields.append(FIELD_PRESSURES_QS)
    return BodyRegion(
        region_id=region_id,
        name=name,
        force_quasi_static_n=float(force_qs_n),
        force_transient_n=TRANSIENT_FACTOR * force_qs_n if transient_permissible else None,
        pressures_quasi_static_n_cm2=pressures_n_cm2,
        effective_mass_kg=float(mass_kg),
        spring_constant_n_per_mm=float(k_n_per_mm),
        unconfirmed=bool(fields),
        unconfirmed_fields=tuple(fields),
    )


def _build_registry() -> Mapping[str, BodyRegion]:
    regions = (
        _region(
            "skull_forehead",
            "Skull and forehead",
            130,
            {"forehead": 130, "temple": 110},
            4.4,
            150,
            transient_permissible=False,
        ),
        _region(
            "face",
            "Face",
            65,
            {"masticatory_muscle": 110},
            4.4,
            75,
            transient_permissible=False,
        ),
        _region(
            "neck",
            "Neck",
            150,
            {"neck_muscle": 140, "seventh_neck_muscle": 210},
            1.2,
            50,
        ),
        _region(
            "back_shoulders",
            "Back and shoulders",
            210,
            {"shoulder_joint": 160, "fifth_lumbar_vertebra": 210},
            40,
            35,
            force_unconfirmed=True,
            pressures_unconfirmed=True,
        ),
        _region(
            "chest",
            "Chest",
            140,
            {"sternum": 120, "pectoral_muscle": 170},
            40,
            25,
        ),
        _region(
            "abdomen",
            "Abdomen",
            110,
            {"abdominal_muscle": 140},
            40,
            10,
            force_unconfirmed=True,
            pressures_unconfirmed=True,
        ),
        _region(
            "pelvis",
            "Pelvis",
            180,
            {"pelvic_bone": 210},
            40,
            25,
            force_unconfirmed=True,
            pressures_unconfirmed=True,
        ),
        _region(
            "upper_arm_elbow",
            "Upper arm and elbow joint",
            150,
            {"deltoid_muscle": 190, "humerus": 220},
            3,
            30,
        ),
        _region(
            "lower_arm_wrist",
            "Lower arm and wrist joint (forearm)",
            160,
            {"forearm_muscle": 180, "arm_nerve": 180, "radial_bone": 190},
            2,
            40,
        ),
        _region(
            "hands_fingers",
            "Hands and fingers",
            140,
            {
                "forefinger_pad_dominant": 300,
                "forefinger_pad_non_dominant": 270,
                "forefinger_end_joint_dominant": 280,
                "forefinger_end_joint_non_dominant": 220,
                "thenar_eminence": 200,
                "palm": 260,
                "back_of_hand_dominant": 200,
                "back_of_hand_non_dominant": 190,
            },
            0.6,
            75,
        ),
        _region(
            "thighs_knees",
            "Thighs and knees",
            220,
            {"thigh_muscle": 250, "kneecap": 220},
            75,
            50,
            force_unconfirmed=True,
            pressures_unconfirmed=True,
        ),
        _region(
            "lower_legs",
            "Lower legs",
            130,
            {"middle_of_shin": 220, "calf_muscle": 210},
            75,
            60,
            force_unconfirmed=True,
            pressures_unconfirmed=True,
        ),
    )
    return MappingProxyType({r.region_id: r for r in regions})


#: All 12 ISO/TS 15066 body regions by id (read-only mapping, table order).
BODY_REGIONS: Mapping[str, BodyRegion] = _build_registry()

#: The region the product uses when none is chosen (the paper's forearm).
DEFAULT_REGION = "lower_arm_wrist"


def get_region(region_id: str) -> BodyRegion:
    """Look up a region by id; ``ValueError`` naming the bad id and the valid ones."""
    try:
        return BODY_REGIONS[region_id]
    except (KeyError, TypeError):
        valid = ", ".join(BODY_REGIONS)
        raise ValueError(f"unknown body region {region_id!r}; valid region ids: {valid}") from None


# ---------------------------------------------------------------------------------------------
# Annex A relations (transient contact)
# ---------------------------------------------------------------------------------------------


def _require_positive(value: float, name: str) -> float:
    value = float(value)
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f"{name} must be a finite positive number, got {value!r}")
    return value


def reduced_mass_kg(m_h_kg: float, m_r_kg: float) -> float:
    """Two-body reduced mass μ = (1/m_H + 1/m_R)⁻¹ in kg (body-region and robot effective mass
    in kg)."""
    m_h = _require_positive(m_h_kg, "m_h_kg")
    m_r = _require_positive(m_r_kg, "m_r_kg")
    return 1.0 / (1.0 / m_h + 1.0 / m_r)


def effective_robot_mass_kg(moving_mass_kg: float, payload_kg: float) -> float:
    """Effective robot mass m_R = M/2 + m_L in kg (M: total mass of the moving parts in kg,
    m_L: effective payload incl. tool in kg). A TCP-style estimate; for a link hit the effective
    mass depends on the pose."""
    moving = _require_positive(moving_mass_kg, "moving_mass_kg")
    payload = float(payload_kg)
    if not math.isfinite(payload) or payload < 0.0:
        raise ValueError(f"payload_kg must be finite and >= 0, got {payload!r}")
    return moving / 2.0 + payload


def max_relative_speed_m_s(
    region: BodyRegion, robot_effective_mass_kg: float, transient: bool = True
) -> float:
    """Maximum permissible relative speed v_rel,max = F_max / √(μ k) in m/s.

    ``F_max`` is the region's transient limit (``transient=True``) or its quasi-static limit; ``k``
    is the region's spring constant in N/m and μ the reduced mass of the region and the robot
    (``robot_effective_mass_kg`` in kg). Raises ``ValueError`` for ``transient=True`` on a region
    where transient contact is not permissible (the permissible speed there is not a number from
    this formula: contact must be avoided).
    """
    if transient:
        if region.force_transient_n is None:
            raise ValueError(
                f"transient contact with {region.region_id!r} is not permissible; "
                "no maximum relative speed is defined"
            )
        f_max_n = region.force_transient_n
    else:
        f_max_n = region.force_quasi_static_n
    mu_kg = reduced_mass_kg(region.effective_mass_kg, robot_effective_mass_kg)
    return f_max_n / math.sqrt(mu_kg * region.spring_constant_n_per_m)


def transferred_energy_j(force_n: float, spring_constant_n_per_mm: float) -> float:
    """Energy transferred to a body region E = F² / (2k) in J.

    ``force_n`` in N, ``spring_constant_n_per_mm`` in N/mm (the table's unit; converted to N/m).
    """
    force = float(force_n)
    if not math.isfinite(force):
        raise ValueError(f"force_n must be finite, got {force!r}")
    k_n_per_m = _require_positive(spring_constant_n_per_mm, "spring_constant_n_per_mm") * 1000.0
    return force * force / (2.0 * k_n_per_m)
