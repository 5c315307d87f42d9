"""Agreement between predicted and recorded signals (joint moments, mostly).

The plain functions (:func:`r2`, :func:`rmse`, :func:`nrmse`, :func:`pearson_r`) reduce along
``axis`` and let NaN propagate; :func:`moment_metrics` drops the frames where either signal is
NaN, per DOF. Undefined values (constant recorded signal, fewer than two frames) are NaN.
"""
from __future__ import annotations

import numpy as np

__all__ = ["r2", "rmse", "nrmse", "pearson_r", "moment_metrics"]


def _pair(y_true, y_pred):
    t = np.asarray(y_true, dtype=float)
    p = np.asarray(y_pred, dtype=float)
    if t.shape != p.shape:
        raise ValueError(f"y_true has shape {t.shape} but y_pred has shape {p.shape}")
    return t, p


def _safe_div(num, den):
    num, den = np.asarray(num, dtype=float), np.asarray(den, dtype=float)
    out = np.full(np.broadcast_shapes(num.shape, den.shape), np.nan)
    np.divide(num, den, out=out, where=den > 0)
    return out if out.ndim else float(out)


def r2(y_true, y_pred, axis=0):
    """Coefficient of determination ``1 - SSE/SST``.

    ``SSE = Σ (y_true - y_pred)²``, ``SST = Σ (y_true - mean(y_true))²``. It is 1 for a perfect
    prediction, 0 for predicting the mean, and negative when worse than the mean (it is not
    the square of :func:`pearson_r`). NaN where ``SST = 0``.

    Parameters
    ----------
    y_true, y_pred : array_like
        Same shape.
    axis : int, optional
        Axis of the samples (default 0, time).

    Returns
    -------
    float or ndarray
    """
    t, p = _pair(y_true, y_pred)
    sse = np.sum((t - p) ** 2, axis=axis)
    sst = np.sum((t - np.mean(t, axis=axis, keepdims=True)) ** 2, axis=axis)
    return 1.0 - _safe_div(sse, sst)


def rmse(y_true, y_pred, axis=0):
    """Root-mean-square error ``sqrt(mean((y_true - y_pred)²))``, in the units of the data."""
    t, p = _pair(y_true, y_pred)
    out = np.sqrt(np.mean((t - p) ** 2, axis=axis))
    return out if np.ndim(out) else float(out)


def nrmse(y_true, y_pred, axis=0):
    """RMSE divided by the range ``max(y_true) - min(y_true)`` (dimensionless).

    Normalising by the range of the recorded signal (not its mean, which is near zero for
    joint moments) makes DOFs with different moment magnitudes comparable. NaN where the range
    is zero.
    """
    t, p = _pair(y_true, y_pred)
    e = np.sqrt(np.mean((t - p) ** 2, axis=axis))
    return _safe_div(e, np.ptp(t, axis=axis))


def pearson_r(y_true, y_pred, axis=0):
    """Pearson correlation coefficient; NaN when either signal is constant."""
    t, p = _pair(y_true, y_pred)
    dt = t - np.mean(t, axis=axis, keepdims=True)
    dp = p - np.mean(p, axis=axis, keepdims=True)
    num = np.sum(dt * dp, axis=axis)
    den = np.sqrt(np.sum(dt * dt, axis=axis) * np.sum(dp * dp, axis=axis))
    out = _safe_div(num, den)
    return np.clip(out, -1.0, 1.0) if np.ndim(out) else float(np.clip(out, -1.0, 1.0))


def moment_metrics(time, predicted, recorded, dof_names):
    """Per-DOF agreement of predicted and recorded joint moments.

    Parameters
    ----------
    time : array_like, shape (n_frames,)
        Frame times in s (checked for length and finiteness only).
    predicted, recorded : array_like, shape (n_frames, n_dofs)
        Moments in N·m; frames where either is NaN are ignored for that DOF.
    dof_names : sequence of str, length n_dofs

    Returns
    -------
    dict
        ``{dof: {"r2", "rmse", "nrmse", "pearson_r": float, "n_frames": int}}`` with
        ``n_frames`` the number of frames used; metrics are NaN with fewer than two frames.

    Raises
    ------
    ValueError
        If the shapes or the number of names disagree, or ``time`` is not finite.
    """
    t = np.asarray(time, dtype=float)
    p = np.asarray(predicted, dtype=float)
    r = np.asarray(recorded, dtype=float)
    names = [str(n) for n in dof_names]
    if p.ndim != 2 or p.shape != r.shape:
        raise ValueError(
            f"predicted {p.shape} and recorded {r.shape} must both be (n_frames, n_dofs)"
        )
    if t.shape != (p.shape[0],):
        raise ValueError(f"time has shape {t.shape}; expected ({p.shape[0]},)")
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise ValueError(f"time[{bad[0]}] = {float(t[bad[0]]):g} is not finite")
    if len(names) != p.shape[1]:
        raise ValueError(f"{len(names)} dof_names for {p.shape[1]} DOF columns")
    out = {}
    for j, name in enumerate(names):
        ok = ~(np.isnan(p[:, j]) | np.isnan(r[:, j]))
        yt, yp = r[ok, j], p[ok, j]
        n = int(ok.sum())
        if n < 2:
            vals = dict(r2=np.nan, rmse=np.nan, nrmse=np.nan, pearson_r=np.nan)
        else:
            vals = dict(r2=r2(yt, yp), rmse=rmse(yt, yp), nrmse=nrmse(yt, yp),
                        pearson_r=pearson_r(yt, yp))
        out[name] = {k: float(v) for k, v in vals.items()} | {"n_frames": n}
    return out
