"""Joint-level outputs: net moments, joint stiffness (Eq. 6) and agonist–antagonist indices.

Sign conventions (OpenSim's): the moment arm of MTU ``i`` about DOF ``j`` is
``r_ij = -dL_i/dθ_j``, so an MTU that shortens when the coordinate increases has a positive
moment arm, and a positive (tensile) force on a positive moment arm gives a positive moment
about the DOF's positive direction. An MTU that does not span a DOF must have ``r = 0`` there
(not NaN). Units: N, m, rad, N·m, N·m/rad.

Shapes: forces/stiffnesses/activations ``(n_frames, n_mtus)``; moment arms and their
derivatives ``(n_frames, n_mtus, n_dofs)``; results ``(n_frames, n_dofs)``. Leading
parameter-set axes broadcast: ``(..., n_frames, n_mtus)`` with ``(..., n_frames, n_mtus,
n_dofs)`` gives ``(..., n_frames, n_dofs)``.
"""
from __future__ import annotations

import numpy as np

__all__ = [
    "joint_moments",
    "joint_stiffness",
    "joint_stiffness_terms",
    "coactivation_index",
    "cocontraction_index",
    "moment_contributions",
]


def _check_shapes(per_mtu: dict, per_dof: dict):
    """Every per-MTU array (..., n, m) must match the (..., n, m) of the per-DOF ones."""
    ref = None
    for name, arr in per_dof.items():
        if arr.ndim < 3:
            raise ValueError(
                f"{name} must have shape (n_frames, n_mtus, n_dofs); got shape {arr.shape}"
            )
        if ref is None:
            ref_name, ref = name, arr.shape
        elif arr.shape[-3:] != ref[-3:]:
            raise ValueError(f"{name} has shape {arr.shape} but {ref_name} has shape {ref}")
    for name, arr in per_mtu.items():
        if arr.ndim < 2 or arr.shape[-2:] != ref[-3:-1]:
            raise ValueError(
                f"{name} has shape {arr.shape}; expected (..., n_frames, n_mtus) = "
                f"(..., {ref[-3]}, {ref[-2]}) to match {ref_name} {ref}"
            )
    try:
        np.broadcast_shapes(*(a.shape[:-2] for a in per_mtu.values()),
                            *(a.shape[:-3] for a in per_dof.values()))
    except ValueError:
        raise ValueError(
            "leading (parameter-set) axes do not broadcast: "
            + ", ".join(f"{k} {v.shape}" for k, v in {**per_mtu, **per_dof}.items())
        ) from None


def moment_contributions(force, moment_arms):
    """Moment of every MTU about every DOF, ``F_i r_ij``.

    Parameters
    ----------
    force : array_like, shape (..., n_frames, n_mtus)
        MTU (tendon) forces in N.
    moment_arms : array_like, shape (..., n_frames, n_mtus, n_dofs)
        Moment arms in m (``r = -dL/dθ``).

    Returns
    -------
    contributions : ndarray, shape (..., n_frames, n_mtus, n_dofs)
        In N·m.
    """
    f = np.asarray(force, dtype=float)
    r = np.asarray(moment_arms, dtype=float)
    _check_shapes({"force": f}, {"moment_arms": r})
    return f[..., None] * r


def joint_moments(force, moment_arms):
    """Net joint moments ``M_j = Σ_i F_i r_ij``.

    Parameters
    ----------
    force : array_like, shape (..., n_frames, n_mtus)
        MTU (tendon) forces in N.
    moment_arms : array_like, shape (..., n_frames, n_mtus, n_dofs)
        Moment arms in m (``r = -dL/dθ``; zero for MTUs not spanning the DOF).

    Returns
    -------
    moments : ndarray, shape (..., n_frames, n_dofs)
        In N·m, positive about the DOF's positive direction.

    Raises
    ------
    ValueError
        If the shapes do not agree.
    """
    f = np.asarray(force, dtype=float)
    r = np.asarray(moment_arms, dtype=float)
    _check_shapes({"force": f}, {"moment_arms": r})
    return np.einsum("...nm,...nmd->...nd", f, r)


def joint_stiffness_terms(k_mtu, moment_arms, dmoment_arms, force):
    """The two terms of Eq. 6, separately.

    Parameters
    ----------
    k_mtu : array_like, shape (..., n_frames, n_mtus)
        MTU stiffness ``K_i = dF_i/dL_i`` in N/m (Eq. 4; positive).
    moment_arms : array_like, shape (..., n_frames, n_mtus, n_dofs)
        ``r_ij = -dL_i/dθ_j`` in m.
    dmoment_arms : array_like, shape (..., n_frames, n_mtus, n_dofs)
        ``∂r_ij/∂θ_j`` in m/rad: derivative of the moment arm about DOF ``j`` with respect to
        the angle of the same DOF.
    force : array_like, shape (..., n_frames, n_mtus)
        MTU forces ``F_i`` in N.

    Returns
    -------
    muscle_term : ndarray, shape (..., n_frames, n_dofs)
        ``Σ_i K_i r_ij²`` (N·m/rad): stiffness of the MTUs themselves, always >= 0.
    geometric_term : ndarray, shape (..., n_frames, n_dofs)
        ``Σ_i (∂r_ij/∂θ_j) F_i`` (N·m/rad): change of the moment arms with the angle.

    Raises
    ------
    ValueError
        If the shapes do not agree.
    """
    k = np.asarray(k_mtu, dtype=float)
    r = np.asarray(moment_arms, dtype=float)
    dr = np.asarray(dmoment_arms, dtype=float)
    f = np.asarray(force, dtype=float)
    _check_shapes({"k_mtu": k, "force": f}, {"moment_arms": r, "dmoment_arms": dr})
    muscle = np.einsum("...nm,...nmd->...nd", k, r * r)
    geometric = np.einsum("...nm,...nmd->...nd", f, dr)
    return muscle, geometric


def joint_stiffness(k_mtu, moment_arms, dmoment_arms, force, *, form="eq6"):
    """Joint stiffness per DOF, Eq. 6 of the seed chapter (Sartori et al. 2015).

    ``K_j = Σ_i K_i r_ij² + (∂r_ij/∂θ_j) F_i``, exactly as printed (``form="eq6"``).

    Parameters
    ----------
    k_mtu, moment_arms, dmoment_arms, force
        As in :func:`joint_stiffness_terms`.
    form : {"eq6", "derivative"}, optional
        ``"eq6"`` (default): the printed equation, ``muscle_term + geometric_term``.
        ``"derivative"``: ``-∂M_j/∂θ_j`` at constant activation, ``muscle_term -
        geometric_term`` (see Notes).

    Returns
    -------
    stiffness : ndarray, shape (..., n_frames, n_dofs)
        In N·m/rad.

    Raises
    ------
    ValueError
        If the shapes do not agree or ``form`` is unknown.

    Notes
    -----
    With ``M_j = Σ_i F_i r_ij``, ``r_ij = -dL_i/dθ_j`` and ``dF_i/dθ_j = K_i dL_i/dθ_j =
    -K_i r_ij``, differentiating gives ``-∂M_j/∂θ_j = Σ_i K_i r_ij² - F_i ∂r_ij/∂θ_j``. The
    printed Eq. 6 has ``+`` on the geometric term, which equals ``-∂M/∂θ`` when moment arms are
    taken as ``+dL/dθ`` (then ``∂r/∂θ = ∂²L/∂θ²``). The muscle term, usually dominant, is the
    same in both; they differ only where moment arms change with the angle. Use
    :func:`joint_stiffness_terms` to see both terms.
    """
    if form not in ("eq6", "derivative"):
        raise ValueError(f"form = {form!r} is not one of 'eq6', 'derivative'")
    muscle, geometric = joint_stiffness_terms(k_mtu, moment_arms, dmoment_arms, force)
    return muscle + geometric if form == "eq6" else muscle - geometric


def _signed_sums(activation, moment_arms, force):
    a = np.asarray(activation, dtype=float)
    r = np.asarray(moment_arms, dtype=float)
    arrays = {"activation": a}
    if force is not None:
        arrays["force"] = np.asarray(force, dtype=float)
    _check_shapes(arrays, {"moment_arms": r})
    drive = arrays.get("force", a)
    c = drive[..., None] * r
    m_pos = np.where(c > 0, c, 0.0).sum(axis=-2)
    m_neg = -np.where(c < 0, c, 0.0).sum(axis=-2)  # |M-|
    return m_pos, m_neg


def coactivation_index(activation, moment_arms, force=None):
    """Signed agonist–antagonist dominance ratio per DOF, in [-1, +1].

    ``CI = (M⁺ - |M⁻|) / (M⁺ + |M⁻|)`` where ``M⁺`` (``M⁻``) is the sum of the positive
    (negative) per-MTU moment contributions ``w_i r_ij``, with ``w = force`` when given and
    ``w = activation`` otherwise (activation-weighted moment arms). ``+1``: all the drive comes
    from MTUs with positive moment arms (e.g. dorsiflexors at the ankle in OpenSim's
    convention), ``-1``: all from negative ones (plantarflexors), ``0``: balanced. This is the
    "co-activation ratio" of Fig. 2b of the seed chapter. Frames with no drive give 0 (no NaN).

    Parameters
    ----------
    activation : array_like, shape (..., n_frames, n_mtus)
        Activations (0–1); also used for the shape check when ``force`` is given.
    moment_arms : array_like, shape (..., n_frames, n_mtus, n_dofs)
        Moment arms (``r = -dL/dθ``).
    force : array_like, shape (..., n_frames, n_mtus), optional
        MTU forces; if given, contributions are moments ``F_i r_ij``.

    Returns
    -------
    ci : ndarray, shape (..., n_frames, n_dofs)

    See Also
    --------
    cocontraction_index : the symmetric (unsigned) counterpart.
    """
    m_pos, m_neg = _signed_sums(activation, moment_arms, force)
    total = m_pos + m_neg
    return np.divide(m_pos - m_neg, total, out=np.zeros_like(total), where=total > 0)


def cocontraction_index(activation, moment_arms, force=None):
    """Symmetric co-contraction index per DOF, in [0, 1].

    ``CCI = 2 min(M⁺, |M⁻|) / (M⁺ + |M⁻|)`` with ``M±`` as in :func:`coactivation_index`:
    1 when agonists and antagonists contribute equally, 0 when one side is silent (or there is
    no drive at all). Equals ``1 - |CI|``.

    Parameters
    ----------
    activation, moment_arms, force
        As in :func:`coactivation_index`.

    Returns
    -------
    cci : ndarray, shape (..., n_frames, n_dofs)
    """
    m_pos, m_neg = _signed_sums(activation, moment_arms, force)
    total = m_pos + m_neg
    return np.divide(2.0 * np.minimum(m_pos, m_neg), total, out=np.zeros_like(total),
                     where=total > 0)
