"""Command line: find the distinct local optima of an ACOPF at nominal load.

    python -m acopfbench.discover CASE [--json] [--seed N] [--pairs N] [--double-winding]
                                       [--escalate RATE | --no-escalate] [--rounds N] [--jobs N] [--cache DIR]

Escalates by default (``--escalate``, :data:`ESCALATE_BELOW`; ``--no-escalate``: the base search
only), with the same settings as a dataset's discovery.  Prints the optima sorted by objective, with their gap to the best, the strategy that first found
each and how many starts reached it, then each strategy's budget (starts, converged, time) and hits
per optimum (``--json``: :meth:`DiscoveryResult.to_dict`: ``{"case", "optima": [...], "starts",
"strategies", "rounds", "time_s", ...}``).  ``--cache DIR`` keeps every start's result in DIR, so
a second run (after an interruption, or with more rounds) resumes from them.
Unreadable or invalid input (any :class:`acopfbench.core.errors.InputError`) exits with status 2 and
one line ``error: ...`` on stderr; no optimum found exits with status 1.
"""

from __future__ import annotations

import sys

from acopfbench.app.cli import OneLineParser, non_negative_int
from acopfbench.core.threads import one_thread_per_process
from acopfbench.discovery.settings import DiscoverySettings

#: The escalation threshold of the command and of a dataset's discovery (``data.discovery``): one default.
ESCALATE_BELOW = DiscoverySettings().escalate_below


def main(argv: list[str] | None = None) -> int:
    one_thread_per_process()  # before casadi, numpy or torch is loaded (acopfbench.core.threads)
    from acopfbench.app.schema import DiscoveryConfig
    d = DiscoveryConfig()  # the same defaults as the runs' data.discovery
    ap = OneLineParser(prog="acopfbench-discover", description=__doc__.splitlines()[0])
    ap.add_argument("case", help="bundled name (22, 39, 118, ...) or path to a MATPOWER .m file")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--seed", type=non_negative_int, default=d.seed)
    ap.add_argument("--gaussian", type=non_negative_int, default=d.n_gaussian, help="number of Gaussian angle restarts")
    ap.add_argument("--uniform", type=non_negative_int, default=d.n_uniform, help="number of uniform angle restarts")
    ap.add_argument("--pairs", type=non_negative_int, default=d.n_pairs, help="number of two-cycle winding starts")
    ap.add_argument("--double-winding", action="store_true", help="also wind +-4 pi round each cycle")
    esc = ap.add_mutually_exclusive_group()
    esc.add_argument("--escalate", nargs="?", type=float, const=ESCALATE_BELOW, default=ESCALATE_BELOW, metavar="RATE",
                     help=f"escalate when fewer than RATE (default {ESCALATE_BELOW}) of the base starts converge "
                          "or an optimum has a single hit (the default; 0: only on a single hit)")
    esc.add_argument("--no-escalate", dest="escalate", action="store_const", const=-1.0,
                     help="the base search only (data.discovery.escalate_below=-1 in a run)")
    ap.add_argument("--rounds", type=non_negative_int, default=d.max_rounds, help="most escalation rounds")
    ap.add_argument("--jobs", type=int, default=None, help="worker processes (default: 1 below 30 buses, else all)")
    ap.add_argument("--cache", default=None, help="folder of per-start results to resume from")
    ap.add_argument("--modify", default=None, metavar="YAML",
                    help="network modifications, e.g. '[{vm: [0.9, 1.1]}]' (acopfbench.grid.modify)")
    args = ap.parse_args(argv)

    from acopfbench.app.cli import with_case
    return with_case(args.case, lambda net: _discover(net, args), modify=args.modify)


def _discover(net, args) -> int:
    """The optima of ``net`` printed; exit status 0 when one was found, else 1."""
    from acopfbench.discovery.search import discover
    res = discover(net, seed=args.seed, n_gaussian=args.gaussian, n_uniform=args.uniform,
                   windings=(1, 2) if args.double_winding else (1,), n_pairs=args.pairs,
                   escalate_below=args.escalate,
                   max_rounds=args.rounds, n_jobs=args.jobs, cache=args.cache,
                   progress=not args.json and sys.stderr.isatty())
    if args.json:
        from acopfbench.core.jsonout import to_json
        print(to_json({"status": "found" if res.optima else "no_optimum", **res.to_dict(),
                       "warnings": list(net.warnings)}))
    else:
        print(f"{net.name}: {len(res.optima)} distinct optima from {res.starts} starts "
              f"({res.converged} converged, {res.rounds} escalation rounds, {res.cached} from the cache) "
              f"in {res.time_s:.1f} s")
        for o in res.optima:
            print(f"  {o.objective:14.4f} $/h  gap {100 * o.gap:7.2f} %  first by {o.found_by:12s} hits {o.hits:4d}"
                  f"  voltage variants {1 + len(o.variants)}")
        print("  strategy       starts  converged  new  time (s)  hits per optimum (index: hits)")
        for name, r in res.strategies.items():
            hits = ", ".join(f"{i}: {n}" for i, n in r["hits"].items()) or "-"
            print(f"  {name:13s} {r['starts']:7d} {r['converged']:10d} {r['new']:4d} {r['time_s']:9.1f}  {hits}")
    return 0 if res.optima else 1

if __name__ == "__main__":
    raise SystemExit(main())
