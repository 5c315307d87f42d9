"""Compiled vector kernels of the MTU solvers, bit-identical to the scalar ones.

:func:`_equilibrium_kernel_vec` takes a thread's MTUs as vector lanes (used when every thread gets
at least :data:`LANE_MIN_MTUS`) and :func:`_store_kernel_vec` an MTU's frames as lanes, on
branch-free :func:`~nmsctl.mtu.tables.vector_table` lookups, written without data-dependent
branches so that the compiler vectorises them (the comments say what stops it).
"""
from __future__ import annotations

import math

import numba
import numpy as np
from numba import prange

from nmsctl.mtu.kernels import (
    _JIT,
    _NO_BRACKET,
    _OK,
    _THICKNESS_MARGIN,
    BRACKET_HIGH,
    BRACKET_LOW,
    FAST_NEWTON_ITER,
    _bracketed,
    _geometry,
    _mtu_terms_vec,
    _normalised_velocity,
    _predicted,
    _sensitivities,
    _store_frame,
    _store_geometry,
)
from nmsctl.mtu.tables import vector_table_eval

#: Lanes of a group of :func:`_equilibrium_kernel_vec` are padded to a multiple of this many (whole
#: vectors: no scalar remainder loop).
LANE_PAD = 8
#: The vector equilibrium kernel runs when each thread gets at least this many MTUs: with fewer,
#: the padding lanes and the masked steps of the slowest lane cost more than vectors gain
#: (measured here, AVX2 gathers: 10 MTUs 0.85-1.1x, 20 per thread 1.0-1.3x, 40-80 1.3-1.9x of the
#: scalar kernel's speed on one thread).
LANE_MIN_MTUS = 16
#: Extra lanes between two groups' state (8 float64/int64: a cache line, so that two threads
#: never write the same line).
_GROUP_GAP = 8


def lane_layout(m: int, n_groups: int) -> tuple[int, int]:
    """Groups and padded lanes per group of :func:`_equilibrium_kernel_vec` for m MTUs."""
    n_groups = max(1, min(m, n_groups))
    per_group = (m + n_groups - 1) // n_groups
    return n_groups, (per_group + LANE_PAD - 1) // LANE_PAD * LANE_PAD


def to_lanes(arr, n_groups: int, width: int):
    """(m, n) MTU-major -> (n_groups, n, width) lane blocks (zeros in the padding)."""
    m, n = arr.shape
    out = np.zeros((n_groups, n, width), dtype=arr.dtype)
    for g in range(n_groups):
        j0, j1 = g * m // n_groups, (g + 1) * m // n_groups
        out[g, :, :j1 - j0] = arr[j0:j1].T
    return out


def from_lanes(blocks, m: int):
    """(n_groups, n, width) lane blocks -> (m, n) MTU-major (C-contiguous)."""
    n_groups, n, _ = blocks.shape
    out = np.empty((m, n), dtype=blocks.dtype)
    for g in range(n_groups):
        j0, j1 = g * m // n_groups, (g + 1) * m // n_groups
        out[j0:j1] = blocks[g, :, :j1 - j0].T
    return out


@numba.njit(parallel=True, **_JIT)
def _equilibrium_kernel_vec(act, lmt, vel, guess, l0, h, lts, vmax, damping, gamma, tol,
                            max_iter, vt_fa, vt_fp, vt_fv, vt_ft,
                            x_out, status, max_change, iterations):
    """:func:`_equilibrium_kernel` with the MTUs of a group as vector lanes (frame-major arrays).

    Every frame runs in stages, each a loop over the group's lanes without data-dependent
    branches (the compiler vectorises them): inputs, force-velocity and the continuation
    predictor; up to FAST_NEWTON_ITER masked Newton steps (a lane stops when it converges or
    leaves the fast path); the bracketed solve, one lane at a time, for the lanes that did not
    converge; the stores. Each lane does exactly the operations of the scalar kernel: the same
    bits. ``vel`` is (m, n); ``guess, x_out, status, iterations`` are lane blocks
    (n_groups, n, width) of :func:`to_lanes` (:func:`lane_layout`): each thread writes its own
    memory (frame-major rows shared by two threads would be written by both, every frame).
    """
    n, m = act.shape
    n_groups, _, width = guess.shape
    stride = width + _GROUP_GAP
    n_lanes = n_groups * stride
    # Lane state and per-lane constants, allocated here, outside the parallel loop, so that the
    # compiler knows the arrays do not overlap (else it does not vectorise). Group g owns lanes
    # [g stride, g stride + width); the padding lanes hold benign constants and never take part.
    lo = np.full(n_lanes, BRACKET_LOW)
    hi = np.full(n_lanes, BRACKET_HIGH)
    lane_l0 = np.ones(n_lanes)
    lane_h = np.zeros(n_lanes)
    lane_lts = np.ones(n_lanes)
    lane_damping = np.zeros(n_lanes)
    x_prev = np.ones(n_lanes)
    tan = np.zeros((6, n_lanes))
    prev = np.zeros((4, n_lanes))
    n_ok = np.zeros(n_lanes, dtype=np.int64)
    cur = np.zeros((6, n_lanes))  # a, fv, vn, k_act, l_mt, a fv of this frame
    cur[1] = 1.0
    cur[3] = 1.0
    cur[4] = 2.0
    xs = np.ones(n_lanes)
    # lane masks as int64: loads from numba's boolean arrays stop the vectoriser
    active = np.zeros(n_lanes, dtype=np.int64)
    done = np.zeros(n_lanes, dtype=np.int64)
    n_eval = np.zeros(n_lanes, dtype=np.int64)
    state = np.zeros(n_lanes, dtype=np.int64)
    change_max = np.zeros(n_lanes)
    no_hints = np.zeros(9, dtype=np.int64)  # the vector tables need none
    for g in range(n_groups):
        j0 = g * m // n_groups
        for jj in range((g + 1) * m // n_groups - j0):
            q = g * stride + jj
            j = j0 + jj
            lo[q] = max(BRACKET_LOW, _THICKNESS_MARGIN * h[j] / l0[j])
            lane_l0[q] = l0[j]
            lane_h[q] = h[j]
            lane_lts[q] = lts[j]
            lane_damping[q] = damping[j]
            x_prev[q] = guess[g, 0, jj]
    for g in prange(n_groups):
        # unsigned indices: numba then indexes without the negative-index select, which would
        # stop the vectoriser (they are only used as indices)
        j0 = np.uint64(g * m // n_groups)
        k = np.uint64((g + 1) * m // n_groups) - j0
        q0 = np.uint64(g * stride)
        q1 = q0 + np.uint64(width)
        for i in range(n):
            for jj in range(k):
                q = q0 + jj
                j = j0 + jj
                l0j = lane_l0[q]
                a = act[i, j]
                lmt_i = lmt[i, j]
                l0a, vn = _normalised_velocity(vel[j, i], a, l0j, gamma[j], vmax[j])
                fv, _ = vector_table_eval(vt_fv, vn)
                k_act = l0j / l0a
                t1 = tan[1, q]
                predict = (n_ok[q] >= 1) & (t1 > 0.0) & math.isfinite(t1)
                xs[q] = _predicted(x_prev[q], t1, tan[2, q], tan[3, q], tan[4, q], tan[5, q],
                                   a * fv, k_act, vn, lmt_i, prev[0, q], prev[1, q], prev[2, q],
                                   prev[3, q])
                cur[0, q] = a
                cur[1, q] = fv
                cur[2, q] = vn
                cur[3, q] = k_act
                cur[4, q] = lmt_i
                cur[5, q] = a * fv
                active[q] = predict
                done[q] = 0
                n_eval[q] = 0
            for n_it in range(FAST_NEWTON_ITER):
                for q in range(q0, q1):
                    l0j = lane_l0[q]
                    hj = lane_h[q]
                    h2 = hj * hj
                    ltsj = lane_lts[q]
                    inv_lts = 1.0 / ltsj
                    dj = lane_damping[q]
                    a = cur[0, q]
                    fv = cur[1, q]
                    x = xs[q]
                    on = (active[q] != 0) & (x > lo[q]) & (x < hi[q])
                    lm, w, ilm, iw = _geometry(x, l0j, h2)
                    res = _mtu_terms_vec(x, lm, w, ilm, iw, a, fv, cur[2, q], cur[4, q], l0j,
                                         cur[3, q], hj, ltsj, inv_lts, dj, vt_fa, vt_fp, vt_ft)
                    r = res[0]
                    dr = res[1]
                    # Selects between values computed on every lane (a choice between a
                    # computation and a load is compiled as a branch, which stops vectorising).
                    count = n_eval[q]
                    n_eval[q] = n_it + 1 if on else count
                    upd = on & (dr > 0.0) & math.isfinite(dr)
                    t_1, t_2, t_3, t_4, t_5 = tan[1, q], tan[2, q], tan[3, q], tan[4, q], tan[5, q]
                    d_2, d_3, d_4, d_5 = _sensitivities(res, a, fv, x, dj, inv_lts)
                    tan[1, q] = dr if upd else t_1
                    tan[2, q] = d_2 if upd else t_2
                    tan[3, q] = d_3 if upd else t_3
                    tan[4, q] = d_4 if upd else t_4
                    tan[5, q] = d_5 if upd else t_5
                    step = -r / dr
                    conv = upd & (abs(step) < tol) & (abs(r) < tol)
                    x_new = x + step
                    keep = conv & (not ((x_new > lo[q]) & (x_new < hi[q])))
                    moved = x if keep else x_new
                    xs[q] = moved if upd else x
                    done[q] = (done[q] != 0) | conv
                    active[q] = upd & (not conv)
                # (a reduction inside the loop above, or a short-circuit one here, stops the
                # vectoriser)
                n_active = 0
                for q in range(q0, q1):
                    n_active += active[q]
                if n_active == 0:
                    break
            for jj in range(k):
                q = q0 + jj
                if done[q] != 0:
                    state[q] = _OK
                    continue
                j = j0 + jj
                t1 = tan[1, q]
                if n_ok[q] >= 1 and t1 > 0.0 and math.isfinite(t1):
                    x0 = _predicted(x_prev[q], t1, tan[2, q], tan[3, q], tan[4, q], tan[5, q],
                                    cur[5, q], cur[3, q], cur[2, q], cur[4, q], prev[0, q],
                                    prev[1, q], prev[2, q], prev[3, q])
                else:
                    x0 = guess[g, i, jj]
                hj = lane_h[q]
                # tan is written inside the call: a conditional store to it here (after the
                # bracketed solve) stopped the vectoriser of the masked steps above
                x, st, ne = _bracketed(
                    x0, cur[0, q], cur[1, q], cur[2, q], cur[4, q], lane_l0[q], cur[3, q], hj,
                    hj * hj, lane_lts[q], 1.0 / lane_lts[q], lane_damping[q], lo[q], hi[q], tol,
                    max_iter, vt_fa, vt_fp, vt_ft, no_hints, True, tan, q)
                xs[q] = x
                state[q] = st
                if ne >= 0:
                    n_eval[q] = ne
            for jj in range(k):
                q = q0 + jj
                x = xs[q]
                x_out[g, i, jj] = x
                status[g, i, jj] = state[q]
                iterations[g, i, jj] = n_eval[q]
                change = abs(x - guess[g, i, jj])
                largest = change_max[q]
                change_max[q] = change if change > largest else largest
                x_prev[q] = x
                prev[0, q] = cur[5, q]
                prev[1, q] = cur[3, q]
                prev[2, q] = cur[2, q]
                prev[3, q] = cur[4, q]
                run = n_ok[q] + 1
                n_ok[q] = run if state[q] == _OK else 0
        for jj in range(k):
            max_change[j0 + jj] = change_max[q0 + jj]


@numba.njit(parallel=True, **_JIT)
def _store_kernel_vec(act_t, lmt_t, vel, xs, status, stiff_tendon, l0, h, lts, fiso, vmax, damping,
                      gamma, vt_fa, vt_fp, vt_fv, vt_ft, out):
    """:func:`_store_kernel` on vector tables with MTU-major inputs ``act_t, lmt_t`` (m, n).

    The frames of an MTU are independent here, so the frame loop is written without a
    data-dependent branch (both cases of each choice computed, then selected) and the compiler
    runs it on vector registers. Same operations in the same order on every frame: the same bits.
    """
    m, n = act_t.shape
    for j in prange(m):
        l0j = l0[j]
        hj = h[j]
        h2 = hj * hj
        ltsj = lts[j]
        inv_lts = 1.0 / ltsj
        fj = fiso[j]
        gj = gamma[j]
        vmaxj = vmax[j]
        dj = damping[j]
        for i in range(n):
            a = act_t[j, i]
            lmt_i = lmt_t[j, i]
            l0a, vn = _normalised_velocity(vel[j, i], a, l0j, gj, vmaxj)
            fv, _ = vector_table_eval(vt_fv, vn)
            rigid = stiff_tendon | (status[j, i] == _NO_BRACKET)  # no short-circuit branch
            x = xs[j, i]
            lm, w, inv_lm, inv_w, h_eff = _store_geometry(x, lmt_i, rigid, l0j, hj, h2, ltsj)
            terms = _mtu_terms_vec(x, lm, w, inv_lm, inv_w, a, fv, vn, lmt_i, l0j, l0j / l0a, h_eff,
                                   ltsj, inv_lts, dj, vt_fa, vt_fp, vt_ft)
            # unsigned indices: the helper then stores without the negative-index select (which
            # stops the vectoriser)
            _store_frame(out, np.uint64(j), np.uint64(i), terms, rigid, stiff_tendon, lm, w, h_eff,
                         vn, lmt_i, ltsj, l0j, fj)
