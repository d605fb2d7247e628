"""Pictures of the hand for people: a self-contained meshcat HTML scene of a pose or a motion.

``export_scene(hand, "hand.html")`` writes one HTML file that shows the hand's URDF geometry,
objects such as the paper's rod (:data:`PAPER_ROD`), and optionally an animation of a
trajectory. It needs no server, opens no socket, and the page fetches nothing.
"""

from .export import LIMIT_TOLERANCE, MAX_FPS, MAX_FRAMES, export_scene
from .objects import PAPER_ROD, Box, SceneObject, Sphere

__all__ = ["export_scene", "Box", "Sphere", "SceneObject", "PAPER_ROD", "MAX_FRAMES", "MAX_FPS", "LIMIT_TOLERANCE"]
