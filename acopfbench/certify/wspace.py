"""The network in W-space, shared by the SOC relaxation (:mod:`acopfbench.certify.relaxation`) and the
conic relaxations of the certificates (:mod:`acopfbench.certify.conic`): the bus pairs of the branches,
their angle limits, PowerModels' bounds on the voltage products, the layout of the lifted
variables ``x = [w (n_bus), wr (n_edge), wi (n_edge), pg (n_gen), qg (n_gen)]`` (p.u.), the lift
of an AC point into it, which pairs get angle half-planes and lifted nonlinear cuts, and the
convexity check of the cost.  The formulas are in :mod:`acopfbench.certify.relaxation`'s docstring.
"""

from __future__ import annotations

import numpy as np

from acopfbench.grid.network import Network


class RelaxationError(ValueError):
    """A network whose SOC relaxation is not a convex program (e.g. a non-convex cost)."""


def bus_pairs(net: Network):
    """The bus pairs of the network's branches.

    Returns ``(pair_f, pair_t, branch_pair, branch_sign)``: the from and to buses of each pair
    (n_pair,), in order of first appearance among the branches, the pair of each branch
    (n_branch,) and +1 where the branch runs along its pair, -1 where it runs the other way."""
    index: dict[tuple[int, int], int] = {}
    pair_f, pair_t = [], []
    branch_pair = np.empty(net.n_branch, dtype=int)
    branch_sign = np.empty(net.n_branch, dtype=int)
    for l, (f, t) in enumerate(zip(net.f_bus.tolist(), net.t_bus.tolist())):
        if (t, f) in index:
            branch_pair[l], branch_sign[l] = index[(t, f)], -1
            continue
        if (f, t) not in index:
            index[(f, t)] = len(pair_f)
            pair_f.append(f)
            pair_t.append(t)
        branch_pair[l], branch_sign[l] = index[(f, t)], 1
    return np.array(pair_f, dtype=int), np.array(pair_t, dtype=int), branch_pair, branch_sign


def pair_angle_limits(net: Network, branch_pair, branch_sign, n_pair):
    """Angle-difference limits (rad) of each pair's ``angle(V_i conj(V_j))``: the intersection of
    its branches' limits, a reversed branch's limits negated and swapped."""
    lo_b = np.where(branch_sign > 0, net.angmin, -net.angmax)
    hi_b = np.where(branch_sign > 0, net.angmax, -net.angmin)
    lo = np.full(n_pair, -np.inf)
    hi = np.full(n_pair, np.inf)
    np.maximum.at(lo, branch_pair, lo_b)
    np.minimum.at(hi, branch_pair, hi_b)
    return lo, hi


def voltage_product_bounds(vmin_f, vmax_f, vmin_t, vmax_t, angmin, angmax):
    """Bounds (wr_min, wr_max, wi_min, wi_max) on ``wr + j wi = V_i conj(V_j)`` (p.u.^2), per pair.

    PowerModels' ``ref_calc_voltage_product_bounds`` where both angle limits lie in
    [-pi/2, pi/2]; elsewhere ``+-vmax_i vmax_j``, which the cone already implies."""
    vv_max = vmax_f * vmax_t
    vv_min = vmin_f * vmin_t
    wr_min, wr_max = -vv_max.copy(), vv_max.copy()
    wi_min, wi_max = -vv_max.copy(), vv_max.copy()
    ok = np.isfinite(angmin) & np.isfinite(angmax) & (angmin >= -np.pi / 2) & (angmax <= np.pi / 2)
    with np.errstate(invalid="ignore"):
        cmin, cmax, smin, smax = np.cos(angmin), np.cos(angmax), np.sin(angmin), np.sin(angmax)
    pos = ok & (angmin >= 0)
    neg = ok & (angmax <= 0) & ~pos
    mid = ok & (angmin < 0) & (angmax > 0)
    wr_max[pos], wr_min[pos] = (vv_max * cmin)[pos], (vv_min * cmax)[pos]
    wi_max[pos], wi_min[pos] = (vv_max * smax)[pos], (vv_min * smin)[pos]
    wr_max[neg], wr_min[neg] = (vv_max * cmax)[neg], (vv_min * cmin)[neg]
    wi_max[neg], wi_min[neg] = (vv_min * smax)[neg], (vv_max * smin)[neg]
    wr_max[mid], wr_min[mid] = vv_max[mid], (vv_min * np.minimum(cmin, cmax))[mid]
    wi_max[mid], wi_min[mid] = (vv_max * smax)[mid], (vv_max * smin)[mid]
    return wr_min, wr_max, wi_min, wi_max


def check_convex_cost(net: Network) -> None:
    """Refuse costs that make the relaxation non-convex: degree above 2 or a negative quadratic
    coefficient (raises :class:`RelaxationError` naming the generator's row in the file)."""
    coef = net.cost
    if coef.shape[1] > 3:
        bad = np.flatnonzero(np.any(coef[:, 3:] != 0, axis=1))
        if len(bad):
            raise RelaxationError(
                f"{net.name}: generator (mpc.gen row {net.gen_rows[bad[0]] + 1}) has a cost of degree "
                f"{coef.shape[1] - 1}; the SOC relaxation needs convex quadratic costs")
    if coef.shape[1] > 2 and np.any(coef[:, 2] < 0):
        bad = np.flatnonzero(coef[:, 2] < 0)[0]
        raise RelaxationError(
            f"{net.name}: generator (mpc.gen row {net.gen_rows[bad] + 1}) has a negative quadratic cost "
            f"coefficient {coef[bad, 2]:g} $/h/p.u.^2; the relaxation would be non-convex")


def w_slices(nb: int, ne: int, ng: int):
    """``(i_w, i_wr, i_wi, i_pg, i_qg, nx)``: the positions of ``w`` (nb), ``wr``, ``wi`` (ne
    each: one per bus pair or edge), ``pg``, ``qg`` (ng each) in ``x``, and its length."""
    return (slice(0, nb), slice(nb, nb + ne), slice(nb + ne, nb + 2 * ne), slice(nb + 2 * ne, nb + 2 * ne + ng),
            slice(nb + 2 * ne + ng, nb + 2 * ne + 2 * ng), nb + 2 * ne + 2 * ng)


def lift(vm, va, pg, qg, edge_f, edge_t) -> np.ndarray:
    """The W-space point ``x`` an AC state maps to (vm p.u., va rad, pg, qg p.u.): ``w = vm^2``,
    ``wr + j wi = V_i conj(V_j)`` on every edge ``(edge_f, edge_t)``."""
    vm, va = np.asarray(vm, float), np.asarray(va, float)
    i, j = edge_f, edge_t
    vv, d = vm[i] * vm[j], va[i] - va[j]
    return np.r_[vm ** 2, vv * np.cos(d), vv * np.sin(d), pg, qg].astype(float)


def half_plane_pairs(lo, hi) -> np.ndarray:
    """Pairs whose angle limits (rad) give half-planes: both finite, the sector at most pi wide."""
    return np.flatnonzero(np.isfinite(lo) & np.isfinite(hi) & (hi - lo <= np.pi))


def lnc_pairs(lo, hi) -> np.ndarray:
    """Pairs that get lifted nonlinear cuts: both angle limits (rad) in [-pi/2, pi/2], ``lo < hi``."""
    return np.flatnonzero(np.isfinite(lo) & np.isfinite(hi) & (lo >= -np.pi / 2) & (hi <= np.pi / 2) & (lo < hi))
