"""The blocks of the conic programs of :mod:`acopfbench.certify.conic`, built from the network's data:
rows of ``s = b - A x`` in one cone each (zero: power balance; non-negative orthant: angle
half-planes and lifted nonlinear cuts, each loosened by its rounding margin; second-order cones:
thermal limits and Jabr's cones; PSD: the clique matrices of the chordal SDP), with ``A`` as
unsummed triplets so that the proof (:mod:`acopfbench.certify.proof`) sees the data exactly.  The
formulas and margins are in :mod:`acopfbench.certify.certificate`'s docstring.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from acopfbench.grid.network import Network
from acopfbench.certify.proof import _U
from acopfbench.certify.wspace import half_plane_pairs, lnc_pairs


def chordal_cliques(n: int, edges) -> tuple[list[list[int]], list[tuple[int, int]]]:
    """Maximal cliques of a chordal extension of the graph on ``n`` vertices with ``edges`` (pairs
    of vertex indices), by minimum-degree elimination; returns ``(cliques, fill_edges)``, each
    clique a sorted list of vertices, the fill edges as ``(i, j)`` with ``i < j``."""
    adj = [set() for _ in range(n)]
    for i, j in edges:
        if i != j:
            adj[i].add(j)
            adj[j].add(i)
    orig = {(min(i, j), max(i, j)) for i, j in edges if i != j}
    alive = set(range(n))
    cand: list[frozenset] = []
    fill: set[tuple[int, int]] = set()
    while alive:
        v = min(alive, key=lambda u: (len(adj[u]), u))
        nb = sorted(adj[v])
        cand.append(frozenset([v, *nb]))
        for a in range(len(nb)):
            for b in range(a + 1, len(nb)):
                p, q = nb[a], nb[b]
                if q not in adj[p]:
                    adj[p].add(q)
                    adj[q].add(p)
                    if (p, q) not in orig:
                        fill.add((p, q))
        for u in nb:
            adj[u].discard(v)
        alive.discard(v)
        adj[v] = set()
    cand.sort(key=len, reverse=True)
    cliques: list[frozenset] = []
    for c in cand:
        if not any(c <= d for d in cliques):
            cliques.append(c)
    return [sorted(c) for c in cliques], sorted(fill)



@dataclass
class _Block:
    """Rows of ``s = b - A x`` in one cone: ``kind`` zero | nonneg | soc | psd (``dim`` the cone's
    dimension; for psd the matrix order).  ``A`` as unsummed triplets (row within the block, column,
    value); for psd the rows are the full ``dim x dim`` matrix entries ``a * dim + b`` (both
    triangles), coefficients exact (+-1)."""

    kind: str
    dim: int
    rows: np.ndarray
    cols: np.ndarray
    vals: np.ndarray
    b: np.ndarray  # (n_rows,) constant part; balance rows get the loads at solve time
    name: str = ""



def flow_triplets(net: Network, col_wr, col_wi, branch_sign) -> dict:
    """The W-space branch flows as unsummed triplets: ``{"pf": (cols (nl, 3), vals (nl, 3)), ...}``,
    columns (own ``w``, ``wr``, ``wi``) and admittance coefficients of each branch."""
    yff, yft, ytf, ytt = net.branch_admittances()
    s = branch_sign.astype(float)
    cols_f = np.c_[net.f_bus, col_wr, col_wi]
    cols_t = np.c_[net.t_bus, col_wr, col_wi]
    return {
        "pf": (cols_f, np.c_[yff.real, yft.real, s * yft.imag]),
        "qf": (cols_f, np.c_[-yff.imag, -yft.imag, s * yft.real]),
        "pt": (cols_t, np.c_[ytt.real, ytf.real, -s * ytf.imag]),
        "qt": (cols_t, np.c_[-ytt.imag, -ytf.imag, -s * ytf.real]),
    }


def balance_blocks(net: Network, flows: dict, i_pg: slice, i_qg: slice) -> list[_Block]:
    """Power balance (zero cone): ``A x = b`` with A = flows + shunt - generation, b = -pd (-qd)
    filled in at solve time."""
    nb, ng = net.n_bus, net.n_gen
    blocks = []
    for which, fl, tl, shunt, gen in (("P", "pf", "pt", net.gs, i_pg), ("Q", "qf", "qt", -net.bs, i_qg)):
        (cf_, vf_), (ct_, vt_) = flows[fl], flows[tl]
        rows = np.r_[np.repeat(net.f_bus, 3), np.repeat(net.t_bus, 3), np.arange(nb), net.gen_bus]
        cols = np.r_[cf_.ravel(), ct_.ravel(), np.arange(nb), gen.start + np.arange(ng)]
        vals = np.r_[vf_.ravel(), vt_.ravel(), shunt, -np.ones(ng)]
        keep = vals != 0
        blocks.append(_Block("zero", nb, rows[keep], cols[keep], vals[keep], np.zeros(nb), f"balance_{which}"))
    return blocks


def cut_block(net: Network, pair_f, pair_t, lo, hi, xmax, ne: int):
    """The linear cuts (non-negative orthant), ``s = coef' x + c0 + margin >= 0``: the angle
    half-planes, then the LNCs, of the pairs with angle limits ``lo``, ``hi`` (rad).  Returns
    ``(block or None, n_ang, n_lnc)``."""
    nb, vmin, vmax = net.n_bus, net.vmin, net.vmax
    cut_rows, cut_cols, cut_vals, cut_b = [], [], [], []

    def add_cut(cols, vals, const, mags, mag_const):
        """One cut ``sum vals x[cols] + const >= 0``, loosened by its rounding margin.  ``mags``
        and ``mag_const`` bound the magnitudes of the factors each coefficient is computed
        from (|sin|, |cos| <= 1), so the margin covers a coefficient that rounds to ~0 too."""
        cols, vals = np.asarray(cols, int), np.asarray(vals, float)
        margin = 64 * _U * (np.sum(np.asarray(mags, float) * xmax[cols]) + abs(mag_const))
        r = len(cut_b)
        cut_rows.extend([r] * len(cols))
        cut_cols.extend(cols.tolist())
        cut_vals.extend((-vals).tolist())  # s = b - A x
        cut_b.append(const + margin)

    ang = half_plane_pairs(lo, hi)
    for p in ang.tolist():
        cr, ci = nb + p, nb + ne + p
        add_cut([cr, ci], [np.sin(hi[p]), -np.cos(hi[p])], 0.0, [1.0, 1.0], 0.0)
        add_cut([cr, ci], [-np.sin(lo[p]), np.cos(lo[p])], 0.0, [1.0, 1.0], 0.0)
    lnc = lnc_pairs(lo, hi)
    for p in lnc.tolist():
        i, j = int(pair_f[p]), int(pair_t[p])
        vf_lb, vf_ub, vt_lb, vt_ub = vmin[i], vmax[i], vmin[j], vmax[j]
        phi, d = 0.5 * (hi[p] + lo[p]), 0.5 * (hi[p] - lo[p])
        sfv, stv = vf_lb + vf_ub, vt_lb + vt_ub
        cr, ci = nb + p, nb + ne + p
        pr, pi_ = sfv * stv * np.cos(phi), sfv * stv * np.sin(phi)
        b1 = vf_ub * vt_ub * np.cos(d) * (vf_lb * vt_lb - vf_ub * vt_ub)
        b2 = -vf_lb * vt_lb * np.cos(d) * (vf_lb * vt_lb - vf_ub * vt_ub)
        spread = vf_lb * vt_lb + vf_ub * vt_ub
        add_cut([cr, ci, i, j], [pr, pi_, -vt_ub * np.cos(d) * stv, -vf_ub * np.cos(d) * sfv], -b1,
                [sfv * stv, sfv * stv, vt_ub * stv, vf_ub * sfv], vf_ub * vt_ub * spread)
        add_cut([cr, ci, i, j], [pr, pi_, -vt_lb * np.cos(d) * stv, -vf_lb * np.cos(d) * sfv], -b2,
                [sfv * stv, sfv * stv, vt_lb * stv, vf_lb * sfv], vf_lb * vt_lb * spread)
    block = None
    if cut_b:
        block = _Block("nonneg", len(cut_b), np.array(cut_rows), np.array(cut_cols),
                       np.array(cut_vals), np.array(cut_b), "cuts")
    return block, len(ang), len(lnc)


def thermal_blocks(net: Network, flows: dict, lim) -> list[_Block]:
    """Thermal limits (SOC) of branches ``lim``, from then to end: ``(rate, pf, qf)`` with A rows
    ``(0, -a_pf, -a_qf)`` and b = ``(rate, 0, 0)``."""
    blocks = []
    for l in lim.tolist():
        for p_, q_ in (("pf", "qf"), ("pt", "qt")):
            (cp, vp), (cq, vq) = flows[p_], flows[q_]
            rows = np.r_[np.ones(3, int), np.full(3, 2)]
            cols = np.r_[cp[l], cq[l]]
            vals = -np.r_[vp[l], vq[l]]
            keep = vals != 0
            blocks.append(_Block("soc", 3, rows[keep], cols[keep], vals[keep],
                                 np.array([net.rate_a[l], 0.0, 0.0]), f"thermal_{p_}{l}"))
    return blocks


def jabr_blocks(pair_f, pair_t, nb: int, ne: int) -> list[_Block]:
    """Jabr's cones ``(w_i + w_j, w_i - w_j, 2 wr, 2 wi)`` in SOC, one per bus pair; A = -coefficients."""
    blocks = []
    for p in range(len(pair_f)):
        i, j = int(pair_f[p]), int(pair_t[p])
        rows = np.array([0, 0, 1, 1, 2, 3])
        cols = np.array([i, j, i, j, nb + p, nb + ne + p])
        vals = -np.array([1.0, 1.0, 1.0, -1.0, 2.0, 2.0])
        blocks.append(_Block("soc", 4, rows, cols, vals, np.zeros(4), f"jabr{p}"))
    return blocks


def psd_blocks(cliques, edge_f, edge_t, nb: int) -> list[_Block]:
    """One PSD block per clique (:func:`psd_block`) over the edges ``(edge_f, edge_t)``."""
    edge_index = {}
    for e, (i, j) in enumerate(zip(edge_f.tolist(), edge_t.tolist())):
        edge_index[(i, j)] = (e, 1.0)
        edge_index.setdefault((j, i), (e, -1.0))
    return [psd_block(c, edge_index, nb, len(edge_f)) for c in cliques]


def psd_block(clique, edge_index, nb: int, ne: int) -> _Block:
    """The real form ``M = [[R, -S], [S, R]]`` (order 2m) of ``W_C`` for the clique ``C``
    (m buses): ``R_aa = w``, ``R_ab = wr_ab``, ``S_ab = wi_ab = -S_ba``; rows are full-matrix
    entries ``row * 2m + col``, with s = M(x), so A = -coefficients and b = 0."""
    m = len(clique)
    n2 = 2 * m
    ent, cols, vals = [], [], []

    def put(r, c, col, v):
        ent.append(r * n2 + c)
        cols.append(col)
        vals.append(-v)

    for a, i in enumerate(clique):
        put(a, a, i, 1.0)
        put(m + a, m + a, i, 1.0)
        for bb in range(a + 1, m):
            j = clique[bb]
            e, sign = edge_index[(i, j)]  # W_ij = wr_e + j sign wi_e
            cr, ci = nb + e, nb + ne + e
            for r, c in ((a, bb), (bb, a), (m + a, m + bb), (m + bb, m + a)):
                put(r, c, cr, 1.0)
            # S_ab = sign wi at (m+a, b) and (b, m+a); -S_ab at (a, m+b) and (m+b, a)
            for r, c in ((m + a, bb), (bb, m + a)):
                put(r, c, ci, sign)
            for r, c in ((a, m + bb), (m + bb, a)):
                put(r, c, ci, -sign)
    return _Block("psd", n2, np.array(ent), np.array(cols), np.array(vals), np.zeros(n2 * n2),
                  f"clique{clique[0]}")
