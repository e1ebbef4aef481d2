"""The systems: each module is a factory returning a :class:`~laksa_ocp.model.Model`."""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache
from typing import Any

from ..model import Model
from .kite_acrobat import KiteAcrobatOptions, kite_acrobat
from .kite_flex import KiteFlexOptions, kite_flex
from .kite_surf import KiteSurfOptions, kite_surf

#: factory and option class of every registered model
MODELS: dict[str, tuple[Callable[..., Model], type]] = {
    "kite_surf": (kite_surf, KiteSurfOptions),
    "kite_acrobat": (kite_acrobat, KiteAcrobatOptions),
    "kite_flex": (kite_flex, KiteFlexOptions),
}


@lru_cache(maxsize=32)
def _build(name: str, frozen_options: tuple[tuple[str, Any], ...]) -> Model:
    factory, _ = MODELS[name]
    return factory(**dict(frozen_options))


def build_model(name: str, **options: Any) -> Model:
    """Build (or reuse from a cache) the registered model ``name``.

    Raises
    ------
    KeyError
        If no model of that name is registered.
    """
    if name not in MODELS:
        raise KeyError(f"unknown model '{name}'; registered: {', '.join(sorted(MODELS))}")
    return _build(name, tuple(sorted(options.items())))


__all__ = ["MODELS", "build_model", "kite_surf", "KiteSurfOptions"]
