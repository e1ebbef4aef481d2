"""The systems: each module is a factory returning a :class:`~laksa_ocp.model.Model`."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

from ..checks import structure_limits
from ..model import Model
from ..parameters import ParameterSet, ParameterSpec, load_parameters
from . import kite_elastic_config, kite_flex_params
from .kite_acrobat import KiteAcrobatOptions, kite_acrobat
from .kite_elastic import KiteElasticOptions, kite_elastic
from .kite_flex import KiteFlexOptions, kite_flex
from .kite_surf import KiteSurfOptions, kite_surf

#: factory and option class of every registered model
MODELS: dict[str, tuple[Callable[..., Model], type]] = {
    "kite_surf": (kite_surf, KiteSurfOptions),
    "kite_acrobat": (kite_acrobat, KiteAcrobatOptions),
    "kite_flex": (kite_flex, KiteFlexOptions),
    "kite_elastic": (kite_elastic, KiteElasticOptions),
}


def _no_structure(path: Path) -> dict[str, Any]:
    return {}


@dataclass(frozen=True)
class ParameterFormat:
    """How a model's parameter files are read.

    Attributes
    ----------
    default_file
        Name of the bundled file used when none is given (``models/<model>/<name>.toml``).
    structure_options
        Build options implied by a parameter file (for models whose files also declare
        the structure, e.g. KiteElastic's topology); explicit options take precedence.
    read
        ``(path, specs) -> ParameterSet``.
    """

    default_file: str = "default"
    structure_options: Callable[[Path], dict[str, Any]] = field(default=_no_structure)
    read: Callable[[Path, Iterable[ParameterSpec]], ParameterSet] = field(default=load_parameters)


#: models whose parameter files are not the flat format of :mod:`laksa_ocp.parameters`
PARAMETER_FORMATS: dict[str, ParameterFormat] = {
    "kite_elastic": ParameterFormat(
        default_file="train_10",
        structure_options=kite_elastic_config.structure_options,
        read=kite_elastic_config.read_parameters,
    ),
    # flat tables, plus an optional [aero_polynomial] table that implies aero = "polynomial"
    "kite_flex": ParameterFormat(
        structure_options=kite_flex_params.structure_options,
        read=kite_flex_params.read_parameters,
    ),
}


def parameter_format(name: str) -> ParameterFormat:
    """The parameter-file format of model ``name`` (the flat one unless registered)."""
    return PARAMETER_FORMATS.get(name, ParameterFormat())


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
    ArgumentError
        If a structural option exceeds its documented limit (:mod:`laksa_ocp.checks`).
    """
    if name not in MODELS:
        raise KeyError(f"unknown model '{name}'; registered: {', '.join(sorted(MODELS))}")
    structure_limits(name, options)
    return _build(name, tuple(sorted(options.items())))


__all__ = [
    "MODELS",
    "PARAMETER_FORMATS",
    "ParameterFormat",
    "build_model",
    "parameter_format",
    "kite_surf",
    "KiteSurfOptions",
    "kite_elastic",
    "KiteElasticOptions",
]
