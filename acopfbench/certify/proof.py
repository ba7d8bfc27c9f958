"""The proof of a conic relaxation's lower bound by weak duality with a box, in exact arithmetic
(the method is described in :mod:`acopfbench.certify.certificate`): a dual point moved exactly into the
dual cone (:func:`dual_in_cone`) and the bound ``min_{l <= x <= u} L(x; z)`` evaluated in Python's
integers and fractions, rounded down once (:func:`prove_bound`).

Every finite double is a dyadic rational ``N / 2^k``; :func:`_dyadic` writes an array of them over
one shared exponent so that sums and products of the data stay exact.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np

_U = 2.0 ** -53  # unit roundoff of IEEE double


# ------------------------------------------------------------------------------------------------
# Exact arithmetic on doubles
# ------------------------------------------------------------------------------------------------

def _dyadic(a) -> tuple[np.ndarray, int]:
    """``(N, k)`` with ``a = N / 2^k`` exactly: ``N`` an object array of Python ints, one shared
    exponent ``k >= 0`` (the smallest that makes every entry an integer)."""
    a = np.asarray(a, dtype=float).ravel()
    if not np.all(np.isfinite(a)):
        raise ValueError("exact arithmetic needs finite doubles")
    m, e = np.frexp(a)
    nz = a != 0
    k = max(0, int(np.max(53 - e[nz]))) if nz.any() else 0
    mant = (m * 2.0 ** 53).astype(np.int64)  # exact: |m| < 1 has 53 significant bits
    shift = (e.astype(np.int64) - 53 + k).tolist()
    n = np.empty(len(a), dtype=object)
    n[:] = [int(q) << s if q else 0 for q, s in zip(mant.tolist(), shift)]
    return n, k


def _scale(n: np.ndarray, k: int, k_to: int) -> np.ndarray:
    """``n / 2^k`` re-expressed over ``2^k_to`` (``k_to >= k``)."""
    return n * (1 << (k_to - k)) if k_to > k else n


def _floor_float(q: Fraction) -> float:
    """The largest double not above the rational ``q``."""
    f = float(q)
    while Fraction(f) > q:
        f = math.nextafter(f, -math.inf)
    return f


def _ceil_float(q: Fraction) -> float:
    f = float(q)
    while Fraction(f) < q:
        f = math.nextafter(f, math.inf)
    return f



# ------------------------------------------------------------------------------------------------
# The dual point in the dual cone
# ------------------------------------------------------------------------------------------------

def dual_in_cone(blocks, offsets, z) -> list[tuple[str, object]]:
    """Clarabel's dual ``z`` (stacked rows, $/h units) moved into the dual cone exactly, per
    block: ``("vec", float array)`` for zero/nonneg/soc blocks, ``("psd", (L, n))`` for a PSD
    block whose multiplier is ``L L'`` (exactly PSD).  The box rows are dropped.

    The second-order cone blocks are taken together, by size (:func:`_socs_into_cone`): the
    floating-point test runs on all of them at once and only the blocks it does not settle are
    decided one by one, so each block gets exactly what :func:`_into_soc` gives it."""
    out: list = [None] * len(blocks)
    by_size: dict[int, list[int]] = {}
    for i, (blk, (off, size)) in enumerate(zip(blocks, offsets)):
        if blk.kind == "soc":
            by_size.setdefault(size, []).append(i)
            continue
        zb = np.array(z[off:off + size], dtype=float)
        if not np.all(np.isfinite(zb)):
            raise ValueError(f"non-finite dual in block {blk.name}")
        if blk.kind == "zero":
            out[i] = ("vec", zb)
        elif blk.kind == "nonneg":
            out[i] = ("vec", np.maximum(zb, 0.0))
        else:
            out[i] = ("psd", (_psd_factor(zb, blk.dim), blk.dim))
    z = np.asarray(z, dtype=float)
    for size, members in by_size.items():
        starts = np.array([offsets[i][0] for i in members], dtype=np.int64)
        zs = z[starts[:, None] + np.arange(size)]
        bad = ~np.all(np.isfinite(zs), axis=1)
        if bad.any():
            raise ValueError(f"non-finite dual in block {blocks[members[int(np.argmax(bad))]].name}")
        for i, row in zip(members, _socs_into_cone(zs)):
            out[i] = ("vec", row)
    return out


#: Relative margin of the floating-point test of :func:`_into_soc`: far above the rounding error of
#: a sum of squares of a few doubles (about 2 n u), so that the test passing proves the inequality.
_SOC_FAST_MARGIN = 1e-12


def _soc_holds_in_floats(t: float, tail: np.ndarray) -> bool:
    """A sufficient floating-point test of ``t^2 >= sum(tail^2)`` (``t >= 0``): True only where it
    holds exactly.  With every magnitude in [1e-150, 1e150] (no overflow, no underflow of the
    largest square) the float sum of squares is within ``2 n u`` of the exact one, ``fl(t t)`` within
    ``u`` of ``t^2``, so ``fl(t t) >= fl(s) (1 + 1e-12)`` implies the exact inequality.  False means
    "not shown": the exact test decides."""
    if not tail.size or not np.any(tail):
        return True
    amax = float(np.max(np.abs(tail)))
    if not (1e-150 <= amax and t < 1e150 and amax < 1e150) or len(tail) > 1000:
        return False
    return t * t >= float(np.dot(tail, tail)) * (1.0 + _SOC_FAST_MARGIN)


def _socs_hold_in_floats(t: np.ndarray, tails: np.ndarray) -> np.ndarray:
    """:func:`_soc_holds_in_floats` for the rows of ``tails`` at once (``t`` one entry per row):
    the same sufficient test (the bound on the rounding of a sum of squares does not depend on the
    order of the summation)."""
    if tails.shape[1] == 0:
        return np.ones(len(t), dtype=bool)
    amax = np.max(np.abs(tails), axis=1)
    with np.errstate(over="ignore", under="ignore", invalid="ignore"):
        ok = (t * t) >= np.einsum("ij,ij->i", tails, tails) * (1.0 + _SOC_FAST_MARGIN)
    in_range = (amax >= 1e-150) & (t < 1e150) & (amax < 1e150) & (tails.shape[1] <= 1000)
    return (amax == 0) | (in_range & ok)


def _soc_holds_exactly(t: float, tail) -> bool:
    """``t^2 >= sum(tail^2)`` decided exactly (``t >= 0`` and every entry a finite double): each
    double is ``n / 2^k``; over the common denominator ``2^(2K)`` both sides are integers."""
    parts = [x.as_integer_ratio() for x in (t, *tail)]
    ks = [d.bit_length() - 1 for _, d in parts]
    big = max(ks)
    sq = [(n * n) << (2 * (big - k)) for (n, _), k in zip(parts, ks)]
    return sq[0] >= sum(sq[1:])


def _socs_into_cone(zs: np.ndarray) -> np.ndarray:
    """:func:`_into_soc` for each row of ``zs`` (a copy is returned)."""
    zs = zs.copy()
    t = np.maximum(zs[:, 0], 0.0)
    fast = _socs_hold_in_floats(t, zs[:, 1:])
    zs[fast, 0] = t[fast]
    for r in np.flatnonzero(~fast).tolist():
        zs[r] = _into_soc_exactly(zs[r])
    return zs


def _into_soc(z: np.ndarray) -> np.ndarray:
    """``z`` with its first entry raised until ``z_0 >= ||z_1:||`` holds exactly (decided in floating
    point where :func:`_soc_holds_in_floats` proves it, else in exact arithmetic)."""
    t = max(float(z[0]), 0.0)
    if _soc_holds_in_floats(t, z[1:]):
        z = z.copy()
        z[0] = t
        return z
    return _into_soc_exactly(z)


def _into_soc_exactly(z: np.ndarray) -> np.ndarray:
    """:func:`_into_soc` decided in exact arithmetic only (a copy is returned)."""
    z = z.copy()
    t = max(float(z[0]), 0.0)
    if _soc_holds_exactly(t, z[1:].tolist()):
        z[0] = t
        return z
    tail = Fraction(0)
    for v in z[1:].tolist():
        tail += Fraction(v) ** 2
    t = _ceil_float(_sqrt_above(tail))
    while Fraction(t) ** 2 < tail:
        t = math.nextafter(t, math.inf)
    z[0] = t
    return z


def _sqrt_above(q: Fraction) -> Fraction:
    """A rational just above ``sqrt(q)`` (``q > 0``; integer square root with at least 64 bits),
    whatever the magnitude (a float square root underflows below 1e-308 and overflows above 1e308)."""
    prod = q.numerator * q.denominator
    k = max(0, 64 - prod.bit_length() // 2)
    return Fraction(math.isqrt(prod << (2 * k)) + 1, q.denominator << k)


def _psd_factor(zsvec: np.ndarray, n: int) -> np.ndarray:
    """A lower-triangular ``L`` (n x n) with ``L L'`` close to the matrix ``Z`` whose scaled upper
    triangle (Clarabel's PSDTriangleCone order: column-major, off-diagonals times sqrt 2) is
    ``zsvec``: the Cholesky factor of ``Z + delta I``, ``delta`` the least of 0, 1e-14 ||Z||, ...
    (doubling) for which the floating-point factorisation succeeds."""
    zm = np.zeros((n, n))
    k = 0
    for c in range(n):
        for r in range(c + 1):
            v = zsvec[k] if r == c else zsvec[k] / np.sqrt(2.0)
            zm[r, c] = zm[c, r] = v
            k += 1
    lam_min = float(np.linalg.eigvalsh(zm)[0])
    norm = float(np.max(np.abs(zm))) or 1.0
    delta = max(0.0, -lam_min) + 1e-14 * norm
    for _ in range(60):
        try:
            return np.linalg.cholesky(zm + delta * np.eye(n))
        except np.linalg.LinAlgError:
            delta *= 2.0
    raise np.linalg.LinAlgError("PSD block dual could not be factorised")


# ------------------------------------------------------------------------------------------------
# The bound
# ------------------------------------------------------------------------------------------------

def _stacked_dual(blocks, offsets, parts, b_all):
    """The dual of every block over one exponent, ``(zn, kz)`` with ``z = zn / 2^kz``, beside the
    stacked rows, columns and values of ``A`` and the stacked ``b`` (0 on PSD rows)."""
    z_scale_parts = []
    row_base = 0
    a_rows, a_cols, a_vals, b_list = [], [], [], []
    # the vector blocks over one exponent at once (the shared exponent is the largest per block anyway)
    vec = [val for what, val in parts if what == "vec"]
    vec_n, vec_k = _dyadic(np.concatenate(vec)) if vec else (np.empty(0, dtype=object), 0)
    at = 0
    for blk, (off, size), (what, val) in zip(blocks, offsets, parts):
        if what == "vec":
            z_scale_parts.append((vec_n[at:at + len(val)], vec_k))
            at += len(val)
            a_rows.append(row_base + blk.rows)
            b_list.append(b_all[off:off + size])
            row_base += size
        else:
            lmat, dim = val
            ln, lk = _dyadic(lmat)
            lo = ln.reshape(dim, dim)
            zm = lo.dot(lo.T)  # exact: object ints; L L' over 2^(2 lk)
            z_scale_parts.append((zm.ravel(), 2 * lk))
            a_rows.append(row_base + blk.rows)
            b_list.append(np.zeros(dim * dim))  # b = 0 on psd rows
            row_base += dim * dim
        a_cols.append(blk.cols)
        a_vals.append(blk.vals)
    kz = max(k for _, k in z_scale_parts)
    zn = np.concatenate([_scale(n, k, kz) for n, k in z_scale_parts])
    return zn, kz, np.concatenate(a_rows), np.concatenate(a_cols), np.concatenate(a_vals), np.concatenate(b_list)


def _exact_residual(zn, kz, rows, cols, vals, c1):
    """``(r, kr)`` with ``r / 2^kr = c1 + A' z`` exactly (object array of ints, one per variable)."""
    nx = len(c1)
    an, ka = _dyadic(vals)
    prod = an * zn[rows]
    kr = max(ka + kz, _dyadic(c1)[1])
    r = np.empty(nx, dtype=object)
    r[:] = [0] * nx
    np.add.at(r, cols, _scale(prod, ka + kz, kr) if kr > ka + kz else prod)
    c1n, k1 = _dyadic(c1)
    return r + _scale(c1n, k1, kr), kr


def _linear_box_minimum(r, kr, c2, lb, ub):
    """``sum_j min(r_j l_j, r_j u_j)`` over the variables without a quadratic cost, exactly;
    ``-inf`` where the residual pushes to an infinite side."""
    lin = np.flatnonzero(c2 == 0)
    lo_n, kl = _dyadic(np.where(np.isfinite(lb), lb, 0.0))
    hi_n, ku = _dyadic(np.where(np.isfinite(ub), ub, 0.0))
    kbox = max(kl, ku)
    lo_n, hi_n = _scale(lo_n, kl, kbox), _scale(hi_n, ku, kbox)
    acc = 0
    for j in lin.tolist():
        rj = r[j]
        if rj == 0:
            continue
        if rj > 0:
            if not np.isfinite(lb[j]):
                return -math.inf
            acc += rj * lo_n[j]
        else:
            if not np.isfinite(ub[j]):
                return -math.inf
            acc += rj * hi_n[j]
    return Fraction(acc, 1 << (kr + kbox))


def _quadratic_box_minimum(r, kr, c2, lb, ub) -> Fraction:
    """``sum_j min_{l_j <= x <= u_j} c2_j x^2 + r_j x`` over the variables with a quadratic cost, exactly."""
    total = Fraction(0)
    for j in np.flatnonzero(c2 != 0).tolist():
        a2 = Fraction(float(c2[j]))
        rj = Fraction(int(r[j]), 1 << kr)
        xs = -rj / (2 * a2)
        lo_j = Fraction(float(lb[j])) if np.isfinite(lb[j]) else None
        hi_j = Fraction(float(ub[j])) if np.isfinite(ub[j]) else None
        if lo_j is not None and xs < lo_j:
            xs = lo_j
        if hi_j is not None and xs > hi_j:
            xs = hi_j
        total += a2 * xs * xs + rj * xs
    return total


def prove_bound(blocks, offsets, z, b_all, c0_terms, c1, c2, lb, ub) -> float:
    """The rigorous lower bound ``min_{l <= x <= u} L(x; z)`` ($/h) for a dual point ``z``
    (Clarabel's stacked row order over ``blocks`` at ``offsets``, in $/h units) of the conic
    program ``s = b_all - A x``, cost ``sum c0_terms + c1' x + c2' x^2`` and box ``[lb, ub]``,
    rounded down; ``-inf`` when the box is unbounded in a direction the residual pushes to."""
    parts = dual_in_cone(blocks, offsets, z)
    zn, kz, rows, cols, vals, b_stack = _stacked_dual(blocks, offsets, parts, b_all)
    r, kr = _exact_residual(zn, kz, rows, cols, vals, c1)
    # constant: c0 - b' z
    bn, kb = _dyadic(b_stack)
    bz = int(np.dot(bn, zn)) if len(bn) else 0
    total = sum((Fraction(float(c)) for c in c0_terms), Fraction(0)) - Fraction(bz, 1 << (kb + kz))
    linear = _linear_box_minimum(r, kr, c2, lb, ub)
    if linear == -math.inf:
        return -math.inf
    total += linear
    total += _quadratic_box_minimum(r, kr, c2, lb, ub)
    return _floor_float(total)
