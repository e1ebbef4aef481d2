"""The systems, physics only: each module is a factory returning a :class:`~laksa_ocp.model.Model`.

Models are found by name through :mod:`laksa_ocp.registry`; their files are read by
:mod:`laksa_ocp.inputs`.
"""

from .kite_acrobat import KiteAcrobatOptions, kite_acrobat
from .kite_elastic import KiteElasticOptions, kite_elastic
from .kite_flex import KiteFlexOptions, kite_flex
from .kite_surf import KiteSurfOptions, kite_surf

__all__ = [
    "KiteAcrobatOptions",
    "KiteElasticOptions",
    "KiteFlexOptions",
    "KiteSurfOptions",
    "kite_acrobat",
    "kite_elastic",
    "kite_flex",
    "kite_surf",
]
