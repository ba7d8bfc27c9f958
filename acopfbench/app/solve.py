"""Solve one ACOPF from the command line.

    python -m acopfbench.solve CASE [--start flat|default|random|case] [--seed N] [--json] [--modify YAML]

CASE is a bundled name (22, 39, 118, case22loop, ...) or a path to a MATPOWER ``.m`` file.  With
``--json`` one JSON object is printed (case, source file, sizes, status, success, objective,
iterations, times, the reader's warnings; ``null`` for a number that is NaN or infinite);
otherwise a short human-readable summary.  Unreadable or invalid input (any
:class:`acopfbench.core.errors.InputError`) exits with status 2 and one line ``error: ...`` on stderr;
a failed solve exits with status 1 after printing its status (objective and max_violation NaN
where the returned point holds NaN or inf).
"""

from __future__ import annotations

from acopfbench.app.cli import OneLineParser, non_negative_int
from acopfbench.core.threads import one_thread_per_process


def main(argv: list[str] | None = None) -> int:
    one_thread_per_process()  # before casadi, numpy or torch is loaded (acopfbench.core.threads)
    ap = OneLineParser(prog="acopfbench-solve", description=__doc__.splitlines()[0])
    ap.add_argument("case", help="bundled name (22, 39, 118, ...) or path to a MATPOWER .m file")
    ap.add_argument("--start", choices=["flat", "default", "random", "case"], default="flat",
                    help="flat (MATPOWER), default (IPOPT's own: bounds' midpoints), random or case")
    ap.add_argument("--seed", type=non_negative_int, default=0, help="seed of the random start")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--modify", default=None, metavar="YAML",
                    help="network modifications, e.g. '[{vm: [0.9, 1.1]}]' (acopfbench.grid.modify)")
    args = ap.parse_args(argv)

    from acopfbench.app.cli import with_case
    return with_case(args.case, lambda net: _solve(net, args), modify=args.modify)


def _solve(net, args) -> int:
    """One ACOPF of ``net`` from ``args.start``: the summary printed, exit status 0 on success, else 1."""
    from acopfbench.core.jsonout import to_json
    from acopfbench.opf.acopf import ACOPF
    res = ACOPF(net).solve(start=args.start, seed=args.seed)
    out = {
        **net.summary(),
        "source": str(net.source),
        "status": res.status,
        "success": res.success,
        "objective": res.objective,
        "iterations": res.iterations,
        "solve_time_s": res.solve_time_s,
        "build_time_s": res.build_time_s,
        "start": res.start,
        "seed": args.seed if args.start == "random" else None,
        "max_violation": res.max_violation,
        "warnings": list(net.warnings),
    }
    if args.json:
        print(to_json(out))
    else:
        print(f"{net.name}: {net.n_bus} buses, {net.n_gen} generators, {net.n_branch} branches")
        print(f"  {res.status} (success={res.success}) from a {res.start} start")
        print(f"  objective {res.objective:.6f} $/h after {res.iterations} IPOPT iterations")
        print(f"  solve {1e3 * res.solve_time_s:.1f} ms (IPOPT), build {1e3 * res.build_time_s:.1f} ms")
    return 0 if res.success else 1

if __name__ == "__main__":
    raise SystemExit(main())
