"""Dynamics backends besides Pinocchio: the closed form of planar chains, its base parameters,
and the paper's Appendix A as printed (to measure its errata).

Modules: :mod:`~prosthand.dynamics.chain` (planar chains read from a Hand),
:mod:`~prosthand.dynamics.closed_form` (M, C, G, the Slotine-Li regressor and
:class:`ClosedFormHand`), :mod:`~prosthand.dynamics.base_parameters` (the base set and
its map from the standard parameters), :mod:`~prosthand.dynamics.printed` (Appendix A
as printed). ``prosthand.dynamics.base_parameters`` is the module; the function of
that name is ``prosthand.dynamics.closed_form.base_parameters``.
"""

from .base_parameters import base_map, base_parameter_names, link_parameters, needs_lateral
from .chain import PlanarChain, planar_chain, planar_chains
from .closed_form import (ClosedFormHand, coriolis_matrix, coriolis_vector, gravity, mass_matrix,
                          slotine_li_regressor)
from .numerical_base import NumericalBase

__all__ = ["PlanarChain", "planar_chain", "planar_chains", "ClosedFormHand", "mass_matrix", "coriolis_matrix",
           "coriolis_vector", "gravity", "slotine_li_regressor", "base_parameter_names", "base_map",
           "link_parameters", "needs_lateral", "NumericalBase"]
