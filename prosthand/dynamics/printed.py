r"""The paper's Appendix A (and eq. 17) as printed, term by term, so that its errata can be measured.

Chen, Naidu and Schoen (2011) print the dynamics of the two-link thumb (eqs. 41-44)
and of the three-link index finger (eqs. 45-50). The functions below transcribe
them term by term, in the paper's symbols and products (``sin(q1) sin(q1+q2) +
cos(q1) cos(q1+q2)`` is kept as printed, not simplified to ``cos(q2)``). The
text's PDF extraction lost the operators; signs are restored by derivation
(docs/model.md, Errata), and where a sign of an erroneous term cannot be read it is taken
as the derivation of the error gives it (dropping one term of d/dt dT/dq2_dot);
the measured magnitude of the error does not depend on that sign.

Paper symbols (:class:`PaperLinks`): m_k mass, l_k distance from joint k to the
centre of mass on the link axis, L_k link length, Izz_k "the" inertia, g. The
printed M adds m_k l_k^2 to Izz_k, i.e. it takes Izz_k about the centre of mass,
while eq. (40) computes 1/4 m R^2 + 1/3 m L^2, a cylinder's inertia about its
end: erratum D2 (m_k l_k^2 counted twice when the two are combined).

Errata (``ERRATA``; explained in docs/model.md, Errata; K1 found while transcribing eq. 17):

* D1 (eq. 49, index G1): ``m1 l2 cos(q1+q2)`` printed, ``m2 l2 cos(q1+q2)`` correct.
* D2 (eq. 40 with eqs. 42, 46-48): Izz about the link's end used where Appendix A
  needs it about the centre of mass.
* D3 (eq. 43, thumb C2): an extra ``m2 L1 l2 sin(q2) q1_dot q2_dot``.
* D4 (eq. 50, index C2): an extra ``(m2 L1 l2 sin q2 + m3 L1 L2 sin q2 + m3 L1 l3
  sin(q2+q3)) q1_dot q2_dot`` group (printed as sin-cos products).
* K1 (eq. 17, finger IK): q1 printed with ``tan^-1(Y/X)`` of the fingertip (X, Y);
  the correct angle is that of the wrist point (X2, Y2) of eq. (16), as the thumb's
  eq. (15) and q2 of eq. (17) use. (The extraction shows the subscript 2 on X2, Y2
  in q2 and not in q1; medium-high confidence that the printed page has it so.)

The printed C3 of eq. (50) is cut off by the page: its legible q1_dot q2_dot group is
transcribed, the next group (legible coefficients, rate lost) is read as the
q1_dot^2 term, and the q2_dot^2 term is completed from the derivation.

:func:`appendix_a` applies the printed forms to any 2- or 3-link chain whose centres
of mass lie on the link axes, through the change of coordinates to the paper's
(relative link angles, gravity along -y), so that errata can be measured on every
digit of matching structure.
"""

from __future__ import annotations

import math
from collections.abc import Collection
from dataclasses import dataclass

import numpy as np

from .._arrays import batch
from ..errors import ChainError, InputError
from .base_parameters import ON_AXIS_TOL
from .chain import PlanarChain

__all__ = ["PaperLinks", "ErratumInfo", "ERRATA", "eq40_inertia", "thumb_mass_matrix_printed",
           "thumb_coriolis_printed", "thumb_gravity_printed", "index_mass_matrix_printed",
           "index_coriolis_printed", "index_gravity_printed", "index_inverse_kinematics_printed",
           "paper_coordinates", "appendix_a", "applicable"]


@dataclass(frozen=True)
class ErratumInfo:
    """One erratum of the printed paper.

    Attributes:
        id: ``"D1"`` ... (dynamics) or ``"K1"`` (kinematics).
        equation: Where it is printed.
        term: The offending term, in words.
        printed: The term as printed (signs restored).
        correct: The correct term.
        links: The chain length the printed equation is for (2: thumb, 3: index finger;
            ``None``: both).
        quantity: What it changes: ``"M"``, ``"c"``, ``"G"`` or ``"ik"``.
        confidence: ``"certain"``, ``"high"`` or ``"medium-high"``.
    """

    id: str
    equation: str
    term: str
    printed: str
    correct: str
    links: int | None
    quantity: str
    confidence: str


ERRATA: tuple[ErratumInfo, ...] = (
    ErratumInfo("D1", "(49) index G1", "second link's gravity moment in G1", "g m1 l2 cos(q1+q2)",
                "g m2 l2 cos(q1+q2)", 3, "G", "certain"),
    ErratumInfo("D2", "(40) with (42), (46)-(48)", "Izz_k of eq. (40) in M", "Izz_k = 1/4 m_k R^2 + 1/3 m_k L_k^2 "
                "(about the link's end), plus m_k l_k^2 in M", "Izz_k = 1/4 m_k R^2 + 1/12 m_k L_k^2 (about the "
                "centre of mass), plus m_k l_k^2 in M", None, "M", "certain"),
    ErratumInfo("D3", "(43) thumb C2", "extra Coriolis term in C2", "m2 L1 l2 sin(q2) q1' q1' + m2 L1 l2 sin(q2) "
                "q1' q2'", "m2 L1 l2 sin(q2) q1' q1'", 2, "c", "high"),
    ErratumInfo("D4", "(50) index C2", "extra q1' q2' group in C2", "(m2 L1 l2 sin q2 + m3 L1 L2 sin q2 + m3 L1 l3 "
                "sin(q2+q3)) q1' q2' (as sin-cos products)", "no q1' q2' term in C2", 3, "c", "high"),
    ErratumInfo("K1", "(17) finger IK, q1", "angle of the point reached by links 1-2",
                "q1 = tan^-1(Y/X) - tan^-1(L2 sin q2 / (L1 + L2 cos q2)), (X, Y) the fingertip",
                "q1 = tan^-1(Y2/X2) - tan^-1(L2 sin q2 / (L1 + L2 cos q2)), (X2, Y2) the wrist point of (16)",
                3, "ik", "medium-high"),
)


@dataclass(frozen=True)
class PaperLinks:
    """The paper's symbols for one chain, per link (SI).

    Attributes:
        m: (n,) masses, kg. l: (n,) centre-of-mass distances from the joint, m.
        L: (n,) link lengths, m. Izz: (n,) the inertia the printed M is given, kg m^2.
        g: gravity magnitude in the plane, m/s^2.
    """

    m: np.ndarray
    l: np.ndarray  # noqa: E741 (the paper's symbol)
    L: np.ndarray
    Izz: np.ndarray
    g: float

    @classmethod
    def from_chain(cls, chain: PlanarChain, inertia: str = "com") -> "PaperLinks":
        """The chain's numbers in the paper's symbols.

        Args:
            chain: A chain whose centres of mass lie on the link axes.
            inertia: ``"com"``: Izz about the centre of mass (what Appendix A needs);
                ``"eq40"``: about the joint axis, Izz + m l^2, which is what eq. (40),
                1/4 m R^2 + 1/3 m L^2, gives for the paper's uniform cylinders (erratum D2).

        Raises:
            ChainError: A centre of mass is off its link axis (the printed forms have no such term).
        """
        if inertia not in ("com", "eq40"):
            raise InputError("inertia", f"expected 'com' or 'eq40', got {inertia!r}", inertia)
        _require_on_axis(chain)
        izz = chain.inertia_zz if inertia == "com" else chain.inertia_about_joint
        return cls(m=chain.masses.copy(), l=chain.com_along.copy(), L=chain.link_lengths.copy(), Izz=izz.copy(),
                   g=float(np.hypot(*chain.gravity)))


def eq40_inertia(m, radius, length):
    """Eq. (40) as printed: 1/4 m R^2 + 1/3 m L^2 (a solid cylinder about its end), kg m^2."""
    return 0.25 * m * radius**2 + m * length**2 / 3.0


def _require_on_axis(chain: PlanarChain) -> None:
    if np.any(np.abs(chain.com_across) > ON_AXIS_TOL):
        k = int(np.argmax(np.abs(chain.com_across)))
        raise ChainError(f"digit '{chain.digit}': the printed Appendix A assumes centres of mass on the link axes; "
                         f"link {k + 1} ({chain.joint_names[k]}) is {chain.com_across[k]:.3g} m off")


def _trig(q: np.ndarray):
    t = np.cumsum(q, axis=-1)
    return np.sin(t), np.cos(t)


# ------------------------------------------------------------------------------------------------
# Thumb, eqs. (41)-(44). q, v: (N, 2) in the paper's angles.
# ------------------------------------------------------------------------------------------------

def thumb_mass_matrix_printed(p: PaperLinks, q) -> np.ndarray:
    """Eq. (42) as printed, (N, 2, 2), kg m^2."""
    q = batch("q", q, 2)
    (m1, m2), (l1, l2), (L1, _), (I1, I2) = p.m, p.l, p.L, p.Izz
    c2 = np.cos(q[:, 1])
    out = np.empty((q.shape[0], 2, 2))
    out[:, 0, 0] = 2 * m2 * L1 * l2 * c2 + m1 * l1**2 + m2 * L1**2 + m2 * l2**2 + I1 + I2
    out[:, 0, 1] = out[:, 1, 0] = m2 * L1 * l2 * c2 + m2 * l2**2 + I2
    out[:, 1, 1] = m2 * l2**2 + I2
    return out


def thumb_coriolis_printed(p: PaperLinks, q, v, *, fix: bool = False) -> np.ndarray:
    """Eq. (43) as printed, the vector C (N, 2), N m; `fix` drops D3's extra term."""
    q, v = batch("q", q, 2), batch("v", v, 2)
    m2, L1, l2 = p.m[1], p.L[0], p.l[1]
    s2 = np.sin(q[:, 1])
    d1, d2 = v[:, 0], v[:, 1]
    c1 = -2 * m2 * L1 * l2 * s2 * d1 * d2 - m2 * L1 * l2 * s2 * d2 * d2
    c2 = m2 * L1 * l2 * s2 * d1 * d1 + (0.0 if fix else 1.0) * m2 * L1 * l2 * s2 * d1 * d2  # D3
    return np.column_stack([c1, c2])


def thumb_gravity_printed(p: PaperLinks, q) -> np.ndarray:
    """Eq. (44) as printed, (N, 2), N m."""
    q = batch("q", q, 2)
    (m1, m2), (l1, l2), L1, g = p.m, p.l, p.L[0], p.g
    c1, c12 = np.cos(q[:, 0]), np.cos(q[:, 0] + q[:, 1])
    return np.column_stack([g * (m1 * l1 * c1 + m2 * L1 * c1 + m2 * l2 * c12), g * m2 * l2 * c12])


# ------------------------------------------------------------------------------------------------
# Index finger, eqs. (45)-(50). q, v: (N, 3) in the paper's angles.
# ------------------------------------------------------------------------------------------------

def _index_symbols(p: PaperLinks):
    """The printed products' coefficients: A = m2 L1 l2, B = m3 L1 L2, Cc = m3 L1 l3, D = m3 L2 l3."""
    return p.m[1] * p.L[0] * p.l[1], p.m[2] * p.L[0] * p.L[1], p.m[2] * p.L[0] * p.l[2], p.m[2] * p.L[1] * p.l[2]


def index_mass_matrix_printed(p: PaperLinks, q) -> np.ndarray:
    """Eqs. (46)-(48) as printed (sin-sin + cos-cos products), (N, 3, 3), kg m^2."""
    q = batch("q", q, 3)
    (m1, m2, m3), (l1, l2, l3), (L1, L2, _), (I1, I2, I3) = p.m, p.l, p.L, p.Izz
    (s1, s12, s123), (c1, c12, c123) = (x.T for x in _trig(q))
    A, B, Cc, D = _index_symbols(p)
    out = np.empty((q.shape[0], 3, 3))
    out[:, 0, 0] = (2 * A * s1 * s12 + 2 * A * c1 * c12 + 2 * B * s1 * s12 + 2 * B * c1 * c12
                    + 2 * Cc * s1 * s123 + 2 * Cc * c1 * c123 + 2 * D * s12 * s123 + 2 * D * c12 * c123
                    + m1 * l1**2 + m2 * L1**2 + m2 * l2**2 + m3 * L1**2 + m3 * L2**2 + m3 * l3**2 + I1 + I2 + I3)
    out[:, 0, 1] = out[:, 1, 0] = (A * s1 * s12 + A * c1 * c12 + 2 * D * s12 * s123 + 2 * D * c12 * c123
                                   + B * s1 * s12 + B * c1 * c12 + Cc * s1 * s123 + Cc * c1 * c123
                                   + m2 * l2**2 + m3 * L2**2 + m3 * l3**2 + I2 + I3)
    out[:, 0, 2] = out[:, 2, 0] = (Cc * s1 * s123 + Cc * c1 * c123 + D * s12 * s123 + D * c12 * c123
                                   + m3 * l3**2 + I3)
    out[:, 1, 1] = 2 * D * s12 * s123 + 2 * D * c12 * c123 + m2 * l2**2 + m3 * L2**2 + m3 * l3**2 + I2 + I3
    out[:, 1, 2] = out[:, 2, 1] = D * s12 * s123 + D * c12 * c123 + m3 * l3**2 + I3
    out[:, 2, 2] = m3 * l3**2 + I3
    return out


def index_coriolis_printed(p: PaperLinks, q, v, *, fix: bool = False) -> np.ndarray:
    """Eq. (50) as printed, the vector C (N, 3), N m; `fix` drops D4's extra group.

    C3 is cut off in the paper: see the module docstring for how it is completed.
    """
    q, v = batch("q", q, 3), batch("v", v, 3)
    (s1, s12, s123), (c1, c12, c123) = (x.T for x in _trig(q))
    d1, d2, d3 = v.T
    A, B, Cc, D = _index_symbols(p)
    c_1 = ((2 * A * s1 * c12 - 2 * A * c1 * s12 + 2 * B * s1 * c12 - 2 * B * c1 * s12
            + 2 * Cc * s1 * c123 - 2 * Cc * c1 * s123) * d1 * d2
           + (2 * Cc * s1 * c123 - 2 * Cc * c1 * s123 + 2 * D * s12 * c123 - 2 * D * c12 * s123) * d1 * d3
           + (2 * Cc * s1 * c123 - 2 * Cc * c1 * s123 + 2 * D * s12 * c123 - 2 * D * c12 * s123) * d2 * d3
           + (A * s1 * c12 - A * c1 * s12 + B * s1 * c12 - B * c1 * s12 + Cc * s1 * c123 - Cc * c1 * s123) * d2 * d2
           + (Cc * s1 * c123 - Cc * c1 * s123 + D * s12 * c123 - D * c12 * s123) * d3 * d3)
    extra = (-A * s1 * c12 + A * c1 * s12 - B * s1 * c12 + B * c1 * s12
             - Cc * s1 * c123 + Cc * c1 * s123) * d1 * d2  # D4: = (A + B) sin q2 + Cc sin(q2 + q3)
    c_2 = ((0.0 if fix else 1.0) * extra
           + (2 * D * s12 * c123 - 2 * D * c12 * s123) * d1 * d3
           + (2 * D * s12 * c123 - 2 * D * c12 * s123) * d3 * d2
           + (-A * s1 * c12 + A * c1 * s12 - B * s1 * c12 + B * c1 * s12 - Cc * s1 * c123 + Cc * c1 * s123) * d1 * d1
           + (D * s12 * c123 - D * c12 * s123) * d3 * d3)
    c_3 = ((2 * D * c12 * s123 - 2 * D * s12 * c123) * d1 * d2  # legible
           - (Cc * s1 * c123 - Cc * c1 * s123 + D * s12 * c123 - D * c12 * s123) * d1 * d1  # legible, rate cut off
           + (D * c12 * s123 - D * s12 * c123) * d2 * d2)  # completed from the derivation
    return np.column_stack([c_1, c_2, c_3])


def index_gravity_printed(p: PaperLinks, q, *, fix: bool = False) -> np.ndarray:
    """Eq. (49) as printed, (N, 3), N m; `fix` corrects D1 (m1 -> m2 in G1's l2 term)."""
    q = batch("q", q, 3)
    (m1, m2, m3), (l1, l2, l3), (L1, L2, _), g = p.m, p.l, p.L, p.g
    c1, c12, c123 = np.cos(np.cumsum(q, axis=-1)).T
    m_d1 = m2 if fix else m1  # D1
    g1 = g * (m1 * l1 * c1 + m2 * L1 * c1 + m3 * L1 * c1 + m_d1 * l2 * c12 + m3 * L2 * c12 + m3 * l3 * c123)
    g2 = g * (m2 * l2 * c12 + m3 * L2 * c12 + m3 * l3 * c123)
    g3 = g * (m3 * l3 * c123)
    return np.column_stack([g1, g2, g3])


def index_inverse_kinematics_printed(L, target, *, fix: bool = False) -> np.ndarray:
    """Eqs. (16)-(18) as printed, elbow down: (N, 3) joint angles for (N, 3) targets (X, Y, phi).

    tan^-1 of a quotient is read as the four-quadrant angle. `fix` corrects K1 (q1 from
    the wrist point). No reach check: targets must be reachable.
    """
    target = batch("target", target, 3)
    L1, L2, L3 = L
    x, y, phi = target.T
    x2, y2 = x - L3 * np.cos(phi), y - L3 * np.sin(phi)  # (16)
    q2 = np.arccos(np.clip((x2**2 + y2**2 - L1**2 - L2**2) / (2 * L1 * L2), -1.0, 1.0))  # (17)
    ax, ay = (x2, y2) if fix else (x, y)  # K1
    q1 = np.arctan2(ay, ax) - np.arctan2(L2 * np.sin(q2), L1 + L2 * np.cos(q2))  # (17)
    return np.column_stack([q1, q2, phi - q1 - q2])  # (18)


# ------------------------------------------------------------------------------------------------
# Any matching chain: the change of coordinates to the paper's
# ------------------------------------------------------------------------------------------------

def applicable(chain: PlanarChain, erratum: ErratumInfo) -> bool:
    """Whether `erratum`'s printed equation describes `chain` (its length, centres of mass on the axes)."""
    if chain.n not in (2, 3) or np.any(np.abs(chain.com_across) > ON_AXIS_TOL):
        return False
    return erratum.links is None or erratum.links == chain.n


def paper_coordinates(chain: PlanarChain) -> tuple[np.ndarray, np.ndarray]:
    """(signs, shift): the paper's angles are ``q_paper = signs * q + shift`` (rad).

    The paper's angles are the relative angles of the link vectors in a plane frame
    turned so that gravity points along its -y axis; velocities map by the signs alone.
    """
    g = chain.gravity
    rho = math.atan2(g[1], g[0]) + math.pi / 2 if np.hypot(*g) > 0 else 0.0
    absolute = chain.link_offsets - rho
    return chain.joint_signs.copy(), np.concatenate([[absolute[0]], np.diff(absolute)])


def appendix_a(chain: PlanarChain, q, v, *, inertia: str = "com",
               fix: Collection[str] = ()) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The printed Appendix A for a 2-link (thumb form) or 3-link (index form) chain.

    Args:
        chain: A 2- or 3-link chain with its centres of mass on the link axes.
        q, v: (N, n) joint angles (rad) and velocities (rad/s) in the chain's coordinates.
        inertia: ``"com"`` or ``"eq40"`` (see :meth:`PaperLinks.from_chain`; ``"eq40"`` is D2).
        fix: Errata to correct: ``"D1"``, ``"D3"``, ``"D4"``.

    Returns:
        M (N, n, n) kg m^2, the vector C (N, n) N m and G (N, n) N m, in the chain's coordinates.

    Raises:
        ChainError: The chain has another length or a centre of mass off its axis.
    """
    if chain.n not in (2, 3):
        raise ChainError(f"digit '{chain.digit}': the printed Appendix A is for 2- and 3-link chains, "
                         f"not {chain.n} links")
    q, v = batch("q", q, chain.n), batch("v", v, chain.n)
    p = PaperLinks.from_chain(chain, inertia)
    signs, shift = paper_coordinates(chain)
    qp, vp = signs * q + shift, signs * v
    if chain.n == 2:
        m, c, g = (thumb_mass_matrix_printed(p, qp), thumb_coriolis_printed(p, qp, vp, fix="D3" in fix),
                   thumb_gravity_printed(p, qp))
    else:
        m, c, g = (index_mass_matrix_printed(p, qp), index_coriolis_printed(p, qp, vp, fix="D4" in fix),
                   index_gravity_printed(p, qp, fix="D1" in fix))
    return m * signs[:, None] * signs[None, :], c * signs, g * signs
