"""The conventions an exported dataset follows where the field's differ (OPFData and PowerModels, whose
data OPFData holds; OPFDataset's split names): the card's section "Conventions and differences",
one row per topic with what it means for a user.  Counts come from the export's ``dataset.json``
(``graph.conventions``)."""

from __future__ import annotations

from acopfbench.data.graph import PM_ANGLE_PAD


def conventions_section(info: dict) -> str:
    """Where this dataset's conventions and those of OPFData / PowerModels differ, and what to do."""
    d, c = info["dims"], (info.get("graph") or {}).get("conventions", {})
    n_br, pad = d["n_branch"], f"{PM_ANGLE_PAD} rad (60 degrees)"
    rows = [
        ("angle-difference limits",
         f"The features `angmin`, `angmax` are the file's ANGMIN, ANGMAX in radians as given (-2 pi / 2 pi for "
         f"-360 / 360 degrees: no limit). The ACOPF enforces MATPOWER's rule: a side is limited where its value is "
         f"nonzero and inside +-360 degrees (`angmin_opf`, `angmax_opf`; -inf / inf where not): "
         f"{c.get('angle_limited', d['n_ang'])} of {n_br} branches have a limit here.",
         f"PowerModels, and so OPFData, clamps a limit at or beyond +-90 degrees, and both limits 0, to +-{pad}: "
         f"{c.get('clamped_by_powermodels', '?')} of {n_br} branches differ. Those values are in `angmin_pm`, "
         f"`angmax_pm`; `load_graphs(..., angles=\"powermodels\")` puts them in the features. The labels solve the "
         f"problem without the clamp, so a label may exceed it."),
        ("transformers",
         "A branch is a `transformer` where the file gives a tap ratio or a phase shift (TAP nonzero, or SHIFT "
         "nonzero), else an `ac_line`.",
         f"PowerModels and OPFData go by the tap alone (TAP nonzero): a phase shifter with TAP 0 is an ac_line "
         f"there. Here: {c.get('phase_shifters_without_tap', '?')} such branches; `has_tap` marks them."),
        ("zero ratings",
         "RATE_A = 0 means unlimited (MATPOWER): `rate_a` stays 0, `flow_limited` is false and the branch has no "
         f"flow-limit rows in `lam_g`; {c.get('unlimited_rate_a', n_br - d['n_lim'])} of {n_br} branches here. A "
         "negative RATE_A is read as MATPOWER reads it, abs(RATE_A).",
         "PowerModels replaces a rating <= 0 with a thermal limit computed from the impedance and voltage limits, "
         "so OPFData has none unlimited: do not read `rate_a = 0` as a line of no capacity."),
        ("split names",
         "`train`, `validation`, `test`, `no_global`: the `split` column and the files `<table>/<split>-*.parquet` "
         "(Hugging Face's names).",
         "OPFDataset says `val`: `load_graphs(..., \"val\")` reads `validation`, and croissant.json's `splits` "
         "record set gives each split its `alias` (val) and Croissant URL (cr:ValidationSplit). The files and "
         "column keep `validation`, so every reader of earlier exports, and `datasets.load_dataset`, still works."),
        ("objective",
         "`solutions.objective`: one float64 per solution ($/h, the generation cost); a graph's `objective` is a "
         "0-d tensor, `[B]` in a batch, as OPFDataset's.", "The same."),
        ("units", "Per unit on baseMVA, radians; cost coefficients for pg in p.u.; `pg0`, `qg0` (OPFData's "
                  "generator features pg, qg) are the file's set-points, not labels.", "The same as OPFData's."),
        ("loads without a solution", "Kept, in the split `no_global` (no global label).",
         "OPFData keeps solved loads only: leave `no_global` out to compare."),
    ]
    table = ["| topic | this dataset | elsewhere, and what it means for you |", "|---|---|---|"]
    table += [f"| {t} | {here} | {there} |" for t, here, there in rows]
    return "## Conventions and differences\n\n" + "\n".join(table)
