"""Everything laksa-ocp finds by name, registered in one place.

* :data:`MODELS` - model name -> ``(factory, options class)``; :data:`PARAMETER_FORMATS`
  says how a model's parameter files are read when they are not the flat format;
* :data:`LAWS` - ``[control] law = "<name>"`` -> the reader of that table;
* :data:`TERMS` - ``[[ocp.objective]] term = "<name>"`` -> the term factory;
* :data:`POSE_CONVERTERS` - model name -> the converter of a flight path into its states
  (circular-orbit cold starts of the optimal-control problems);
* :data:`REDUCED_CONVERTERS` - (reduced model, model) -> the converter of a reduced
  model's optimum into the model's states (reduced-model cold starts).

The built-in entries are listed below. A user's own package adds to them with the
``register_*`` functions, or without being imported by the user: through an entry point
of the group :data:`ENTRY_POINT_GROUP` whose object is a function of no arguments that
calls them, e.g. in its ``pyproject.toml``::

    [project.entry-points."laksa_ocp.plugins"]
    my_kites = "my_kites.laksa:register"

The tables of terms and pose converters are owned by the optimal-control modules that
look them up (:mod:`laksa_ocp.ocp.terms`, :mod:`laksa_ocp.ocp.orbit_guess`); they are
filled here like the others.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from functools import lru_cache
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

from .checks import structure_limits
from .dynamics import point_mass as point_mass_model
from .dynamics.kite_acrobat import KiteAcrobatOptions, kite_acrobat
from .dynamics.kite_elastic import KiteElasticOptions
from .dynamics.kite_flex import KiteFlexOptions, kite_flex
from .dynamics.kite_flex_pose import states_from_point_mass, states_on_path
from .dynamics.kite_surf import KiteSurfOptions, kite_surf
from .inputs import kite_elastic as kite_elastic_files
from .inputs import kite_flex as kite_flex_files
from .inputs.laws import LawReader, read_constant, read_laksa_kite_flex, read_open_loop, read_rate_pid
from .inputs.parameters import load_parameters
from .model import Model
from .ocp import terms
from .ocp.orbit_guess import POSE_CONVERTERS, PoseConverter
from .ocp.reduced_start import REDUCED_CONVERTERS, ReducedConverter
from .parameters import ParameterSet, ParameterSpec

log = logging.getLogger(__name__)

#: entry-point group of plugins (functions of no arguments calling the ``register_*``)
ENTRY_POINT_GROUP = "laksa_ocp.plugins"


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
    structure_options: Callable[[Path], dict[str, Any]] = field(default_factory=lambda: _no_structure)
    read: Callable[[Path, Iterable[ParameterSpec]], ParameterSet] = field(
        default_factory=lambda: load_parameters
    )


#: factory and option class of every model
MODELS: dict[str, tuple[Callable[..., Model], type]] = {}
#: models whose parameter files are not the flat format of :mod:`laksa_ocp.inputs.parameters`
PARAMETER_FORMATS: dict[str, ParameterFormat] = {}
#: readers of the ``[control]`` table by law name
LAWS: dict[str, LawReader] = {}
#: objective-term factories by name (the table of :mod:`laksa_ocp.ocp.terms`)
TERMS: dict[str, terms.TermKind] = terms.TERMS


def register_model(
    name: str,
    factory: Callable[..., Model],
    options: type,
    parameter_format: ParameterFormat | None = None,
) -> None:
    """Make model ``name`` buildable by name (``build_model``, problem files, the CLI).

    Parameters
    ----------
    name
        Registry name (also the folder of its bundled data, ``models/<name>/``).
    factory
        ``factory(**options) -> Model``.
    options
        The frozen dataclass of its build options.
    parameter_format
        How its parameter files are read (default: the flat format).
    """
    MODELS[name] = (factory, options)
    if parameter_format is not None:
        PARAMETER_FORMATS[name] = parameter_format
    _build.cache_clear()


def register_law(name: str, reader: LawReader) -> None:
    """Let problem files use ``[control] law = "<name>"``, read by ``reader(table, model)``."""
    LAWS[name] = reader


def register_term(name: str, factory: terms.TermFactory, options: type | None = None) -> None:
    """Let objectives use ``term = "<name>"``: ``factory(options, model) -> TermImpl``
    with ``options`` the dataclass of its options (see :mod:`laksa_ocp.ocp.terms`)."""
    terms.register_term(name, factory, options)


def register_pose_converter(model_name: str, converter: PoseConverter) -> None:
    """Let circular-orbit cold starts be used with model ``model_name``."""
    POSE_CONVERTERS[model_name] = converter


def register_reduced_converter(reduced: str, model_name: str, converter: ReducedConverter) -> None:
    """Let ``[ocp.guess] from = "reduced_model"`` start a ``model_name`` problem from the
    optimum of a ``reduced`` model's problem (see :mod:`laksa_ocp.ocp.reduced_start`)."""
    REDUCED_CONVERTERS[(reduced, model_name)] = converter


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


# --- the built-in entries ------------------------------------------------------------

register_model("kite_surf", kite_surf, KiteSurfOptions)
register_model("kite_acrobat", kite_acrobat, KiteAcrobatOptions)
register_model(
    "kite_flex",
    kite_flex,
    KiteFlexOptions,
    # flat tables, plus an optional [aero_polynomial] table that implies aero = "polynomial"
    ParameterFormat(
        structure_options=kite_flex_files.structure_options, read=kite_flex_files.read_parameters
    ),
)
register_model(
    "kite_elastic",
    kite_elastic_files.build_kite_elastic,
    KiteElasticOptions,
    ParameterFormat(
        default_file="train_10",
        structure_options=kite_elastic_files.structure_options,
        read=kite_elastic_files.read_parameters,
    ),
)

register_model("point_mass", point_mass_model.point_mass, point_mass_model.PointMassOptions)

register_law("constant", read_constant)
register_law("open_loop", read_open_loop)
register_law("rate_pid", read_rate_pid)
register_law("laksa_kite_flex", read_laksa_kite_flex)

register_term("mean_output", terms.mean_output, terms.MeanOutputOptions)
register_term("mean_product", terms.mean_product, terms.MeanProductOptions)
register_term("control_regularisation", terms.control_regularisation, terms.RegularisationOptions)
register_term("tracking", terms.tracking, terms.TrackingOptions)
register_term("horizon", terms.horizon, terms.NoOptions)

register_pose_converter("kite_flex", states_on_path)
register_pose_converter("point_mass", point_mass_model.states_on_path)
register_reduced_converter("point_mass", "kite_flex", states_from_point_mass)


def _load_plugins() -> None:
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        try:
            ep.load()()
        except Exception as exc:  # a broken plugin must not break the package
            log.warning("plugin %s (%s) failed to register: %s", ep.name, ep.value, exc)


_load_plugins()
