"""The hand model: URDF validation, loading, and the Pinocchio query API (:class:`Hand`)."""

from .hand import Hand, default_urdf_path, load_hand
from .parameters import PARAMETER_NAMES, BodyConsistency, check_consistency, pseudo_inertia
from .urdf import URDFDescription, parse_urdf, read_urdf

__all__ = ["Hand", "load_hand", "default_urdf_path", "PARAMETER_NAMES", "BodyConsistency",
           "check_consistency", "pseudo_inertia", "URDFDescription", "parse_urdf", "read_urdf"]
