"""Compiled kernels of the genetic training (:mod:`colony.learning.training`): evaluation and trials.

Layout: the chromosome ``c`` is (I+b)*H hidden weights (row i, column h at i*H + h) then
(H+b)*M output weights (row h, column m at n_wh + h*M + m). Per-example arrays are stored
transposed, one contiguous row per input / unit / output: XT (I+b, N) scaled inputs with a
last row of ones when biased, UT (H, N) hidden pre-activations, AT (H+b, N) activations with a
last row of ones when biased, YT and TT (M, N) outputs and targets.
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic
from numpy.typing import NDArray

__all__ = ["Evaluation", "dataset_trials", "example_error", "example_trials", "full_eval", "mutate"]


_FAST = {"reassoc", "contract", "nsz"}
_LOG2E = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10


@intrinsic
def _float_from_bits(typingctx, bits):
    """Reinterpret an int64 bit pattern as a float64 (an LLVM bitcast, free in vector code)."""
    if bits != types.int64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return types.float64(types.int64), codegen


@njit(cache=True, nogil=True, fastmath=_FAST, error_model="numpy")
def _sigmoid_into(u, out):
    """out = 1 / (1 + exp(-u)) over 1-D arrays, with an exp that vectorises (rel. error < 1e-15).

    exp(x) = 2**k * exp(r) with k = round(x / ln 2) and |r| <= ln(2) / 2: exp(r) by its Taylor
    series to degree 12, 2**k from its IEEE bits. The numpy error model keeps the division
    branch-free so the loop vectorises. Its callers must share its fast-math flags: numba
    compiles a callee with its caller's flags.
    """
    for j in range(u.size):
        x = min(max(-u[j], -708.0), 708.0)
        k = math.floor(x * _LOG2E + 0.5)
        r = (x - k * _LN2_HI) - k * _LN2_LO
        p = 1.0 + r * (1.0 + r * (1.0 / 2 + r * (1.0 / 6 + r * (1.0 / 24 + r * (1.0 / 120 + r * (
            1.0 / 720 + r * (1.0 / 5040 + r * (1.0 / 40320 + r * (1.0 / 362880 + r * (
                1.0 / 3628800 + r * (1.0 / 39916800 + r * (1.0 / 479001600))))))))))))
        out[j] = 1.0 / (1.0 + p * _float_from_bits((np.int64(k) + 1023) << 52))


@njit(cache=True, nogil=True, fastmath=_FAST, error_model="numpy")
def full_eval(c, n_hidden, XT, TT, UT, AT, YT, sse_m):
    """Recompute every cache from the chromosome; returns the sum of squared errors."""
    n_in, n = XT.shape
    n_out = TT.shape[0]
    n_wh = n_in * n_hidden
    for h in range(n_hidden):
        u = UT[h]
        for j in range(n):
            u[j] = 0.0
        for i in range(n_in):
            w = c[i * n_hidden + h]
            x = XT[i]
            for j in range(n):
                u[j] += w * x[j]
        _sigmoid_into(u, AT[h])
    total = 0.0
    for m in range(n_out):
        y = YT[m]
        for j in range(n):
            y[j] = 0.0
        for h in range(AT.shape[0]):
            w = c[n_wh + h * n_out + m]
            a = AT[h]
            for j in range(n):
                y[j] += w * a[j]
        t = TT[m]
        s = 0.0
        for j in range(n):
            e = y[j] - t[j]
            s += e * e
        sse_m[m] = s
        total += s
    return total


@njit(cache=True, nogil=True, fastmath=_FAST, error_model="numpy")
def mutate(c, perm, old, p, sigma, rng):
    """Mutate k >= 1 distinct weights of ``c`` in place; their indices go to perm[:k], old values to old[:k]."""
    n_w = c.size
    k = 0
    while k == 0:
        k = rng.binomial(n_w, p)
    for t in range(k):
        j = rng.integers(t, n_w)
        idx = perm[j]
        perm[j] = perm[t]
        perm[t] = idx
        old[t] = c[idx]
        c[idx] = old[t] + rng.normal(0.0, sigma)
    return k


@njit(cache=True, nogil=True, fastmath=_FAST, error_model="numpy")
def dataset_trials(
    c, perm, old, n_hidden, XT, TT, UT, AT, YT, sse_m, UN, AN, YN, sse_new_m, slot, hlist, touched,
    rng, sigma, base_p, hb, sse_base, target_sse, n_trials, pos, sse,
    VXT, VTT, VUT, VAT, VYT, vsse_m, curve, vcurve,
):
    """Up to n_trials trials accepting on the whole set's error; returns (trials, accepted, pos, n_curve, sse, hit)."""
    n_in, n = XT.shape
    n_out = TT.shape[0]
    n_wh = n_in * n_hidden
    n_act = AT.shape[0]
    trials = 0
    accepted = 0
    n_curve = 0
    hit = False
    while trials < n_trials:
        p = min(1.0, base_p + hb * sse / sse_base)
        k = mutate(c, perm, old, p, sigma, rng)
        # New pre-activations of the hidden units whose input weights changed.
        nh = 0
        for m in range(n_out):
            touched[m] = False
        for t in range(k):
            idx = perm[t]
            if idx < n_wh:
                i = idx // n_hidden
                h = idx - i * n_hidden
                s = slot[h]
                d = c[idx] - old[t]
                x = XT[i]
                if s < 0:
                    un = UN[nh]
                    slot[h] = nh
                    hlist[nh] = h
                    nh += 1
                    ut = UT[h]
                    for j in range(n):
                        un[j] = ut[j] + d * x[j]
                else:
                    un = UN[s]
                    for j in range(n):
                        un[j] += d * x[j]
            else:
                touched[(idx - n_wh) % n_out] = True
        for s in range(nh):
            _sigmoid_into(UN[s], AN[s])
        # New outputs: y' = y + sum_changed_h w'_hm (a'_h - a_h) + sum_mutated_hm (w'_hm - w_hm) a_h,
        # or from scratch when most hidden units changed.
        full = 2 * nh > n_hidden
        sse_new = 0.0
        for m in range(n_out):
            if nh == 0 and not touched[m]:
                sse_new += sse_m[m]
                continue
            yn = YN[m]
            if full:
                for j in range(n):
                    yn[j] = 0.0
                for h in range(n_act):
                    w = c[n_wh + h * n_out + m]
                    a = AN[slot[h]] if h < n_hidden and slot[h] >= 0 else AT[h]
                    for j in range(n):
                        yn[j] += w * a[j]
            else:
                yt = YT[m]
                if nh > 0:
                    w = c[n_wh + hlist[0] * n_out + m]
                    an = AN[0]
                    at = AT[hlist[0]]
                    for j in range(n):
                        yn[j] = yt[j] + w * (an[j] - at[j])
                else:
                    for j in range(n):
                        yn[j] = yt[j]
                for s in range(1, nh):
                    h = hlist[s]
                    w = c[n_wh + h * n_out + m]
                    an = AN[s]
                    at = AT[h]
                    for j in range(n):
                        yn[j] += w * (an[j] - at[j])
                if touched[m]:
                    for t in range(k):
                        idx = perm[t]
                        if idx >= n_wh and (idx - n_wh) % n_out == m:
                            d = c[idx] - old[t]
                            at = AT[(idx - n_wh) // n_out]
                            for j in range(n):
                                yn[j] += d * at[j]
            tt = TT[m]
            s2 = 0.0
            for j in range(n):
                e = yn[j] - tt[j]
                s2 += e * e
            sse_new_m[m] = s2
            sse_new += s2
        if sse_new < sse:
            for s in range(nh):
                h = hlist[s]
                UT[h, :] = UN[s]
                AT[h, :] = AN[s]
            for m in range(n_out):
                if nh > 0 or touched[m]:
                    YT[m, :] = YN[m]
                    sse_m[m] = sse_new_m[m]
            sse = sse_new
            accepted += 1
        else:
            for t in range(k):
                c[perm[t]] = old[t]
        for s in range(nh):
            slot[hlist[s]] = -1
        trials += 1
        pos += 1
        hit = sse <= target_sse
        if pos == n:
            pos = 0
            sse = full_eval(c, n_hidden, XT, TT, UT, AT, YT, sse_m)
            curve[n_curve] = sse
            if VXT.shape[1] > 0:
                vcurve[n_curve] = full_eval(c, n_hidden, VXT, VTT, VUT, VAT, VYT, vsse_m)
            n_curve += 1
        if hit:
            break
    return trials, accepted, pos, n_curve, sse, hit


@njit(cache=True, nogil=True, fastmath=_FAST, error_model="numpy")
def example_error(c, n_hidden, x, t, hidden):
    """Squared error summed over outputs of one example x (I+b,) against targets t (M,)."""
    n_in = x.size
    n_out = t.size
    n_wh = n_in * n_hidden
    for h in range(n_hidden):
        u = 0.0
        for i in range(n_in):
            u += x[i] * c[i * n_hidden + h]
        hidden[h] = 1.0 / (1.0 + math.exp(-min(max(u, -708.0), 708.0)))
    for h in range(n_hidden, hidden.size):
        hidden[h] = 1.0
    e = 0.0
    for m in range(n_out):
        y = 0.0
        for h in range(hidden.size):
            y += hidden[h] * c[n_wh + h * n_out + m]
        d = y - t[m]
        e += d * d
    return e


@njit(cache=True, nogil=True, fastmath=_FAST, error_model="numpy")
def example_trials(
    c, perm, old, n_hidden, X, T, hidden, XT, TT, UT, AT, YT, sse_m,
    rng, sigma, base_p, hb, sse_base, target_sse, n_trials, pos, sse,
    VXT, VTT, VUT, VAT, VYT, vsse_m, curve, vcurve,
):
    """Up to n_trials trials accepting on the presented example's error; same returns as dataset_trials."""
    n = X.shape[0]
    trials = 0
    accepted = 0
    n_curve = 0
    hit = False
    while trials < n_trials:
        e_cur = example_error(c, n_hidden, X[pos], T[pos], hidden)
        p = min(1.0, base_p + hb * sse / sse_base)
        k = mutate(c, perm, old, p, sigma, rng)
        if example_error(c, n_hidden, X[pos], T[pos], hidden) < e_cur:
            accepted += 1
        else:
            for t in range(k):
                c[perm[t]] = old[t]
        trials += 1
        pos += 1
        if pos == n:
            pos = 0
            sse = full_eval(c, n_hidden, XT, TT, UT, AT, YT, sse_m)
            curve[n_curve] = sse
            if VXT.shape[1] > 0:
                vcurve[n_curve] = full_eval(c, n_hidden, VXT, VTT, VUT, VAT, VYT, vsse_m)
            n_curve += 1
            if sse <= target_sse:
                hit = True
                break
    return trials, accepted, pos, n_curve, sse, hit




class Evaluation:
    """Scaled inputs and targets of one example set with the caches of its full evaluation."""

    __slots__ = ("X", "T", "XT", "TT", "UT", "AT", "YT", "sse_m", "n")

    def __init__(self, inputs: NDArray[np.float64], targets: NDArray[np.float64], n_hidden: int, bias: bool):
        n = inputs.shape[0]
        ones = np.ones((n, int(bias)))
        self.n = n
        self.X = np.ascontiguousarray(np.hstack([inputs, ones]))
        self.T = np.ascontiguousarray(targets)
        self.XT = np.ascontiguousarray(self.X.T)
        self.TT = np.ascontiguousarray(self.T.T)
        self.UT = np.zeros((n_hidden, n))
        self.AT = np.ones((n_hidden + int(bias), n))
        self.YT = np.zeros((targets.shape[1], n))
        self.sse_m = np.zeros(targets.shape[1])

    def sse(self, c: NDArray[np.float64], n_hidden: int) -> float:
        """Recompute the caches for chromosome c; the sum of squared errors over the set."""
        return full_eval(c, n_hidden, self.XT, self.TT, self.UT, self.AT, self.YT, self.sse_m)


