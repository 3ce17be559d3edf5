"""Switchable physics beyond the baseline twin, and the mismatch analysis's candidate library.

:mod:`.base` has the :class:`Effect` hooks the twin calls, the registry and the
:class:`LibraryEffect` contract. Every other module of this package is **one candidate effect**
(``<id>.py``): its twin fitter form, its alternative forms, its vectorised replay, its fitter
parameters, its report text and its benchmark draw. The modules are discovered here, so adding
an effect is adding one file; the replay (:mod:`app.mismatch.replay`), the fitter
(:mod:`app.mismatch.fit`), the analysis's report text and the benchmark iterate over
:data:`LIBRARY`.

The derived tables below (``CANDIDATES``, ``CANDIDATE_IDS``, ``ALTERNATIVE_FORMS``) keep the
names the rest of the code and the tests have used.
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Mapping
from types import MappingProxyType

from .base import (
    _LIBRARY,
    HOLD_REF_S,
    REPLAY_STAGES,
    CandidateInfo,
    Effect,
    EffectStack,
    LibraryEffect,
    ParameterRange,
    ParamSpec,
    SampleContext,
    box_spectrum,
    check_library_effect,
    effect_ids,
    make_effect,
    plus_minus,
    register_effect,
    register_library_effect,
)


def _discover() -> None:
    for mod in pkgutil.iter_modules(__path__):
        if mod.name != "base" and not mod.name.startswith("_"):
            importlib.import_module(f"{__name__}.{mod.name}")


_discover()
for _cls in _LIBRARY.values():
    check_library_effect(_cls)

#: The candidate library: fitter-form class by id, in the interface's order (library_rank).
LIBRARY: Mapping[str, type[LibraryEffect]] = MappingProxyType(
    dict(sorted(_LIBRARY.items(), key=lambda kv: kv[1].library_rank))
)
if sorted(c.library_rank for c in LIBRARY.values()) != list(range(len(LIBRARY))):
    raise TypeError(
        "library ranks must be 0…n−1, one per effect: "
        + ", ".join(f"{k}={c.library_rank}" for k, c in LIBRARY.items())
    )

#: The library's descriptions by id.
CANDIDATES: Mapping[str, CandidateInfo] = MappingProxyType({k: c.info for k, c in LIBRARY.items()})
#: The library's ids, in the interface's order.
CANDIDATE_IDS: tuple[str, ...] = tuple(LIBRARY)
#: Alternative (generator-only) forms per id.
ALTERNATIVE_FORMS: Mapping[str, tuple[type[Effect], ...]] = MappingProxyType(
    {k: c.alternatives for k, c in LIBRARY.items()}
)
#: The elastic and contact-force effects in the order the twin and the replay apply them.
CONTACT_ORDER: tuple[str, ...] = tuple(
    k
    for k, c in sorted(LIBRARY.items(), key=lambda kv: kv[1].contact_rank)
    if c.replay_stage in ("elastic", "contact")
)


def library_effect(effect_id: str) -> type[LibraryEffect]:
    """The fitter-form class of a library id; an unknown id raises naming the known ones."""
    try:
        return LIBRARY[effect_id]
    except KeyError:
        raise ValueError(
            f"unknown candidate effect {effect_id!r}; known: {', '.join(CANDIDATE_IDS)}"
        ) from None


def effect_magnitude(effect: Effect) -> float:
    """The library's comparable magnitude of any library effect (either form)."""
    return float(effect.magnitude())  # type: ignore[attr-defined]


def stack_order(effects) -> list[Effect]:
    """Effects ordered as a twin stack needs them: the others first, then the elastic and
    contact effects in :data:`CONTACT_ORDER` (the elastic law must come first)."""
    rank = {eid: i for i, eid in enumerate(CONTACT_ORDER)}
    return sorted(effects, key=lambda e: rank.get(e.effect_id, -1))


__all__ = [
    "ALTERNATIVE_FORMS",
    "CANDIDATES",
    "CANDIDATE_IDS",
    "CONTACT_ORDER",
    "HOLD_REF_S",
    "LIBRARY",
    "REPLAY_STAGES",
    "CandidateInfo",
    "Effect",
    "EffectStack",
    "LibraryEffect",
    "ParamSpec",
    "ParameterRange",
    "SampleContext",
    "box_spectrum",
    "check_library_effect",
    "effect_ids",
    "effect_magnitude",
    "library_effect",
    "make_effect",
    "plus_minus",
    "register_effect",
    "register_library_effect",
    "stack_order",
]
