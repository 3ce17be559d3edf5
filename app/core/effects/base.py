"""Switchable physics beyond the baseline twin: the effect base class, its registry, and the
:class:`LibraryEffect` contract of the mismatch analysis's candidate library.

An effect is a parameterised term the twin composes with the baseline through fixed hooks; the
baseline itself never changes to add one. Each hook receives and returns batched arrays
(shape ``(n_runs,)``); the default implementation of every hook is the identity, so an effect
overrides only what it changes. Effects are registered by their interface id (the ids of the
mismatch issue's candidate library) and built with :func:`make_effect`.

Hooks, in the order the twin calls them each physics step:
- ``contact_force_n(force_n, x_m, xd_m_s, dt_s)``: the surrogate's force (relaxation, damping…)
- ``joint_torque_nm(q_rad, qd_rad_s)``: extra joint torque (Stribeck rise, cogging ripple…)
- ``current_offset_a(t_s)``: extra offset on the robot's current reading (thermal drift…)
- ``sensor_force_n(force_n, dt_s)``: force as the biofidelic sensor reads it (creep, latency…)
and once per run: ``stop_delay_s()``: extra reaction delay before braking.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np


class Effect:
    """Base class: every hook is the identity. Subclasses set ``effect_id``."""

    effect_id: ClassVar[str] = ""

    def bind(self, n_runs: int) -> None:
        """Allocate per-run state for a simulation of ``n_runs`` runs."""

    def contact_force_n(self, force_n, x_m, xd_m_s, dt_s):
        return force_n

    def joint_torque_nm(self, q_rad, qd_rad_s):
        return 0.0

    def current_offset_a(self, t_s):
        return 0.0

    def sensor_force_n(self, force_n, dt_s):
        return force_n

    def stop_delay_s(self):
        return 0.0


_REGISTRY: dict[str, type[Effect]] = {}


def register_effect(cls: type[Effect]) -> type[Effect]:
    """Class decorator adding an effect to the registry under its ``effect_id``."""
    if not cls.effect_id:
        raise ValueError(f"{cls.__name__} has no effect_id")
    if cls.effect_id in _REGISTRY:
        raise ValueError(f"effect id {cls.effect_id!r} registered twice")
    _REGISTRY[cls.effect_id] = cls
    return cls


def effect_ids() -> list[str]:
    """Registered effect ids."""
    return sorted(_REGISTRY)


def make_effect(effect_id: str, **params) -> Effect:
    """Build a registered effect by id; unknown ids raise naming the valid ones."""
    try:
        cls = _REGISTRY[effect_id]
    except KeyError:
        raise ValueError(
            f"unknown effect {effect_id!r}; known: {', '.join(effect_ids())}"
        ) from None
    return cls(**params)


@dataclass
class EffectStack:
    """The effects switched on for a simulation, applied in order at each hook."""

    effects: Sequence[Effect] = ()

    def __post_init__(self):
        ids = [e.effect_id for e in self.effects]
        if len(set(ids)) != len(ids):
            raise ValueError(f"an effect is switched on twice: {ids}")

    def __bool__(self) -> bool:
        return bool(self.effects)

    def bind(self, n_runs: int) -> None:
        for e in self.effects:
            e.bind(n_runs)

    def contact_force_n(self, force_n, x_m, xd_m_s, dt_s):
        for e in self.effects:
            force_n = e.contact_force_n(force_n, x_m, xd_m_s, dt_s)
        return force_n

    def joint_torque_nm(self, q_rad, qd_rad_s):
        return sum((e.joint_torque_nm(q_rad, qd_rad_s) for e in self.effects), 0.0)

    def current_offset_a(self, t_s):
        return sum((e.current_offset_a(t_s) for e in self.effects), 0.0)

    def sensor_force_n(self, force_n, dt_s):
        for e in self.effects:
            force_n = e.sensor_force_n(force_n, dt_s)
        return force_n

    def stop_delay_s(self):
        return sum((e.stop_delay_s() for e in self.effects), 0.0)


# --------------------------------------------------------------------------------------------
# the candidate library's contract
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ParameterRange:
    """A parameter of a candidate: name, unit, physical range (low–high) and meaning."""

    name: str
    unit: str
    low: float
    high: float
    description: str


@dataclass(frozen=True)
class CandidateInfo:
    """The library's description of a candidate: what it is, its forms, physical parameter
    ranges (from ``shared/reference/physics_effects.md``), expected signature (channel × phase
    cells) and the definition of its comparable magnitude."""

    effect_id: str
    title: str
    description: str
    fitter_form: str
    alternative_forms: tuple[str, ...]
    parameters: tuple[ParameterRange, ...]
    signature: tuple[tuple[str, str], ...]
    magnitude: str
    magnitude_unit: str


@dataclass(frozen=True)
class ParamSpec:
    """A free parameter of the fitter: bounds, start, log-scaled in the optimiser, per run or
    shared."""

    name: str
    unit: str
    low: float
    high: float
    init: float
    log: bool = False
    per_run: bool = False
    #: Gaussian prior (mean, SD) added to the residuals, or None.
    prior: tuple[float, float] | None = None


@dataclass(frozen=True)
class SampleContext:
    """What the concealed-effect benchmark knows when it draws an effect: a random sign
    (drawn for every effect, used by signed ones), the case's surrogate law (a in N, b in 1/m),
    lever arm (m) and the runs' set speeds (rad/s)."""

    sign: float
    stiffness_a_n: float
    stiffness_b_per_m: float
    lever_arm_m: float
    speeds_rad_s: Sequence[float] = field(default_factory=tuple)


#: Where a library effect enters the vectorised replay (:mod:`app.mismatch.replay`), in the
#: order of the replay's stages: ``stop`` the braking delay, ``elastic`` the surrogate's
#: elastic law as seen through the joint (with optional link dynamics), ``contact`` a
#: transformation of the contact force, ``torque`` extra joint torque, ``current`` the current
#: reading, ``sensor`` the force as the sensor stream reports it.
REPLAY_STAGES: tuple[str, ...] = ("stop", "elastic", "contact", "torque", "current", "sensor")

#: Replay hook each stage requires a library effect to override.
STAGE_HOOKS: Mapping[str, str] = {
    "stop": "replay_stop_delay",
    "elastic": "replay_elastic",
    "contact": "replay_contact",
    "torque": "replay_torque",
    "current": "replay_current",
    "sensor": "replay_sensor",
}


class LibraryEffect(Effect):
    """A candidate of the mismatch library: the twin's **fitter form** (the hooks of
    :class:`Effect`) plus everything the replay, the fitter, the report and the benchmark need
    about it. One subclass per effect id, in one module of this package
    (``app/core/effects/<id>.py``); :mod:`app.core.effects` discovers the modules, so adding an
    effect is adding one file. A conformance test runs every registered one through the
    twin ⇄ replay equality and a fit.

    Class attributes:

    - ``library_rank``: position in the interface's candidate order (``CANDIDATE_IDS``);
    - ``info``: :class:`CandidateInfo`;
    - ``alternatives``: generator-only forms (same ``effect_id``, not registered);
    - ``fit_params``: the fitter's :class:`ParamSpec` (bounds wider than the physical range);
    - ``fit_extension``: a second term the fitter may add to a selected effect (form
      refinement, not a new effect); ``new_in_extended_form``: the extension is another
      mechanism, also screened from the start;
    - ``fit_null``: the nested null (the baseline exactly) where the ``fit_params`` start is not;
    - ``replay_stage`` (one of :data:`REPLAY_STAGES`) and ``contact_rank`` (order within the
      elastic/contact stages: the elastic law first, relaxation last);
    - ``example``: fitter parameters of a typical instance (for the conformance tests);
    - ``min_resolved_delay_s``: a timing effect shorter than this is not named (below the
      streams' resolution), or None.

    The replay hooks are static and vectorised over a run's samples; ``p`` is the fitter's
    parameter mapping (per-run values already chosen for the run). The identity ones are
    defined below; an ``elastic`` effect also defines ``replay_elastic(x_m, a_n, b_per_m,
    lever_arm_m, p)`` (the contact's elastic force, N, at motor-side indentation x_m). Every
    library effect defines (:func:`check_library_effect` refuses one that does not):
    ``describe(cls, p, u)`` (one or two plain-language sentences on the fitted effect, values
    ± uncertainties), ``sample(cls, rng, ctx, alternative)`` (a concealed effect with random
    parameters, in one of :attr:`alternatives` when ``alternative``) and ``magnitude(self)``
    (the number ``info.magnitude`` defines).
    """

    library_rank: ClassVar[int]
    info: ClassVar[CandidateInfo]
    alternatives: ClassVar[tuple[type[Effect], ...]] = ()
    fit_params: ClassVar[tuple[ParamSpec, ...]] = ()
    fit_extension: ClassVar[tuple[ParamSpec, ...]] = ()
    new_in_extended_form: ClassVar[bool] = False
    fit_null: ClassVar[Mapping[str, float] | None] = None
    replay_stage: ClassVar[str] = ""
    contact_rank: ClassVar[int] = 0
    example: ClassVar[Mapping[str, object]] = {}
    min_resolved_delay_s: ClassVar[float | None] = None

    # -- the vectorised replay -----------------------------------------------------------
    @staticmethod
    def replay_stop_delay(p: Mapping, run_index: int) -> float:
        """Extra delay (s) before braking in run ``run_index``."""
        return 0.0

    @staticmethod
    def replay_link(qdd_motor_rad_s2, inertia_kg_m2: float, p: Mapping, dt_s: float):
        """Dynamic link deflection of an ``elastic`` effect: (e rad, ë rad/s², link inertia
        kg·m²) per physics step of ``dt_s``, or None where the form has no link dynamics."""
        return None

    @staticmethod
    def replay_contact(force_n, x_m, p: Mapping, dt_s: float):
        """The contact force (N) after this effect, from the force before it."""
        return force_n

    @staticmethod
    def replay_torque(torque_nm, q_rad, qd_rad_s, p: Mapping):
        """The joint torque (N·m) with this effect's term added."""
        return torque_nm

    @staticmethod
    def replay_current(current_a, t_s, p: Mapping):
        """The current reading (A) with this effect applied."""
        return current_a

    @staticmethod
    def replay_sensor(force_n, sensor_t_s, p: Mapping):
        """The force the sensor reports (N) at its samples (stamps ``sensor_t_s``, s)."""
        return force_n

    # -- the fitter, the report and the benchmark ----------------------------------------
    @classmethod
    def from_fit(cls, params: Mapping, base: Mapping[str, float], lever_arm_m: float) -> Effect:
        """The twin effect with fitted parameters (its fitter form, or the extended form where
        ``params`` has the extension's parameters); ``base``: the baseline parameters."""
        return cls(**params)


def plus_minus(
    p: Mapping[str, float], u: Mapping[str, float], name: str, fmt: str = ".3g", scale=1.0
) -> str:
    """``value ± uncertainty`` of parameter ``name`` for report text."""
    return f"{p[name] * scale:{fmt}} ± {u.get(name, float('nan')) * scale:{fmt}}"


def _overrides(cls: type, name: str) -> bool:
    """Whether ``cls`` (or a class between it and :class:`LibraryEffect`) defines ``name``."""
    for klass in cls.__mro__:
        if klass is LibraryEffect:
            return False
        if name in vars(klass):
            return True
    return False


def check_library_effect(cls: type[LibraryEffect]) -> None:
    """Refuse a library effect that misses part of the contract (``TypeError`` naming what)."""
    name = cls.__name__
    problems = []
    if cls.replay_stage not in REPLAY_STAGES:
        problems.append(f"replay_stage {cls.replay_stage!r} is not one of {REPLAY_STAGES}")
    else:
        hook = STAGE_HOOKS[cls.replay_stage]
        if not _overrides(cls, hook):
            problems.append(f"stage {cls.replay_stage!r} needs {hook}()")
    for attr in ("library_rank", "info"):
        if not hasattr(cls, attr):
            problems.append(f"no {attr}")
    if not cls.fit_params:
        problems.append("no fit_params")
    if not cls.alternatives:
        problems.append("no alternative forms")
    for meth in ("describe", "sample", "magnitude"):
        if not _overrides(cls, meth):
            problems.append(f"no {meth}()")
    if hasattr(cls, "info") and cls.info.effect_id != cls.effect_id:
        problems.append(f"info is for {cls.info.effect_id!r}")
    if problems:
        raise TypeError(f"library effect {name} ({cls.effect_id!r}): " + "; ".join(problems))


#: Fitter-form classes of the library by id (filled by :func:`register_library_effect`).
_LIBRARY: dict[str, type[LibraryEffect]] = {}


def register_library_effect(cls: type[LibraryEffect]) -> type[LibraryEffect]:
    """Class decorator: register the twin effect and the candidate (the contract is checked
    by :mod:`app.core.effects` once every module is imported: :func:`check_library_effect`)."""
    register_effect(cls)
    _LIBRARY[cls.effect_id] = cls
    return cls


def box_spectrum(total: float, tau_min_s: float, tau_max_s: float, n_terms: int = 10):
    """Fung's box spectrum (equal weight per ln τ between τ_min and τ_max) as Prony terms:
    (weights, time constants in s)."""
    edges = np.geomspace(tau_min_s, tau_max_s, n_terms + 1)
    taus = np.sqrt(edges[:-1] * edges[1:])
    return np.full(n_terms, total / n_terms), taus


#: Reference times of the magnitudes: relaxation and creep give the fraction reached
#: ``HOLD_REF_S`` after a step.
HOLD_REF_S = 5.0
