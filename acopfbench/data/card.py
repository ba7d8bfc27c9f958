"""The data card (``README.md``) of an exported dataset: YAML front matter that the Hugging Face Hub
and ``datasets`` read (licence, pretty name, tags, task categories, size, ``configs`` per table and
split, ``dataset_info`` with the features), and the Markdown body: contents, the summary table
(checked by ``check_labels.py``), the splits and the pandas recipe that rebuilds a training set,
the schema (every column's type, shape, unit and meaning, from :mod:`acopfbench.data.columns`), the
index layout and sign conventions, the graph view (``graph/*.parquet`` and ``load_graphs.py``), the
conventions where this dataset and OPFData / PowerModels differ, provenance, licence, version with
changelog and errata, and a citation.  Everything comes from the export's ``dataset.json``
(``info``), so the card and the machine-readable record cannot differ."""

from __future__ import annotations

import json

import yaml

from acopfbench.data.check_labels import summary_markdown
from acopfbench.data.columns import BRANCH_SPLIT, FORMAT_VERSION, SPLITS, TABLES
from acopfbench.data.conventions import conventions_section
from acopfbench.data.graph import graph_columns, graph_section

#: The export format's versions and what each changed (the card's changelog).
CHANGELOG = {"1.0.0": "First export format: samples, solutions and branches tables per split, fixed-length "
                      "arrays, Arrow field metadata, data card, Croissant, SHA256SUMS, check_labels.py.",
             "1.1.0": "samples.status and samples.n_optima; load_profile.csv for a dataset of the profile sampler.",
             "1.2.0": "The graph view: graph/<type>.parquet (OPFDataset's node, edge and link types; the branches' "
                      "admittances, PowerModels' angle limits and the limits enforced) and load_graphs.py (HeteroData "
                      "without acopfbench), recorded in dataset.json (graph); croissant.json: the splits record set "
                      "(cr:Split, the alias val), a record set per graph table, the responsible-AI (rai:) fields; "
                      "the card's Graph view and Conventions and differences. The three tables' columns unchanged."}

#: Errors found in datasets already published, by format version (none so far).
ERRATA: dict[str, str] = {}

#: The one split of the graph view's configs (the topology every sample shares).
GRAPH_SPLIT = "topology"

TAGS = ["power-systems", "optimal-power-flow", "acopf", "local-optima", "lmp", "certified-optimality", "tabular"]


def _size_category(n: int) -> str:
    for bound, label in ((1_000, "n<1K"), (10_000, "1K<n<10K"), (100_000, "10K<n<100K"), (1_000_000, "100K<n<1M")):
        if n < bound:
            return label
    return "1M<n<10M"


def front_matter(info: dict, features: dict, files: dict) -> dict:
    """The YAML header: ``configs`` (one per table, its splits' file globs; one per graph table
    with rows, ``graph_<type>``, its one split ``topology``) and ``dataset_info`` (features, rows and bytes per
    split) for the splits that have files."""
    configs, infos = [], []
    for table in TABLES:
        splits = [s for s in (SPLITS if table != "branches" else (BRANCH_SPLIT,)) if info["counts"][table].get(s)]
        configs.append({"config_name": table, **({"default": True} if table == "solutions" else {}),
                        "data_files": [{"split": s, "path": f"{table}/{s}-*.parquet"} for s in splits]})
        size = {s: sum(f["bytes"] for p, f in files.items() if p.startswith(f"{table}/{s}-")) for s in splits}
        infos.append({"config_name": table, "features": features[table],
                      "splits": [{"name": s, "num_bytes": info["arrow_bytes"][table][s],
                                  "num_examples": info["counts"][table][s]} for s in splits],
                      "download_size": sum(size.values()),
                      "dataset_size": sum(info["arrow_bytes"][table].values())})
    graph = info.get("graph") or {}
    for t, path in graph.get("files", {}).items():  # the graph view's tables: one split, "topology"
        if not graph["rows"][t]:
            continue  # datasets cannot read a Parquet file of no rows (load_graphs.py and pyarrow can)
        configs.append({"config_name": f"graph_{t}", "data_files": [{"split": GRAPH_SPLIT, "path": path}]})
        infos.append({"config_name": f"graph_{t}", "features": [c.feature({}) for c in graph_columns(t)],
                      "splits": [{"name": GRAPH_SPLIT, "num_bytes": graph["arrow_bytes"][t],
                                  "num_examples": graph["rows"][t]}],
                      "download_size": files[path]["bytes"], "dataset_size": graph["arrow_bytes"][t]})
    return {"license": info["license"]["id"], "pretty_name": info["pretty_name"], "tags": TAGS,
            "task_categories": ["tabular-regression", "graph-ml"],
            "size_categories": [_size_category(info["counts"]["samples_total"])],
            "configs": configs, "dataset_info": infos}


def _kv_table(rows) -> str:
    return "\n".join(["| | |", "|---|---|"] + [f"| {k} | {v} |" for k, v in rows])


def _json(obj) -> str:
    return "`" + json.dumps(obj, sort_keys=True) + "`"


def sampler_sentence(content: dict) -> str:
    """The card's sentence of a recorded sampler content (:meth:`acopfbench.data.samplers.Sampler.sentence`)."""
    from acopfbench.data.samplers import SAMPLERS
    cls = SAMPLERS.get(content.get("kind"))
    if cls is None:
        return _json(content)
    fields = {k: v for k, v in content.items() if k not in ("kind", "seed", "profile_sha256")}
    if content.get("kind") == "profile":
        fields["file"] = "load_profile.csv"  # the export's copy of the series
    try:
        return cls(**fields).sentence()  # the dataclass's constructor checks nothing: the sentence only
    except (TypeError, ValueError, KeyError):
        return _json(content)


def intro(info: dict) -> str:
    c = info["content"]
    n_opt = len(info["discovery"].get("branches", []))
    smp = c["sampler"]
    loads = (f"per-bus factor U(1 - {smp['variation']}, 1 + {smp['variation']})" if smp["kind"] == "uniform_per_bus"
             else f"sampler `{smp['kind']}`: {sampler_sentence(smp)}")
    starts = c.get("label_starts")
    each = (f"each of the {n_opt} local optima found at nominal load (a *branch*) is\ncontinued to that load by IPOPT"
            if not starts else
            f"IPOPT starts from each of the {n_opt} local optima found at nominal load (continued to that load), from "
            f"the flat start and from {starts['random']} random starts, equal optima merged (a sample's `n_optima`; its "
            f"`status` ok, infeasible where the relaxation proves the load has no solution, or failed)")
    return f"""# {info['pretty_name']}

Labelled AC optimal power flow (ACOPF) solutions of the network `{info['network']['file']}` at
{info['counts']['samples_total']} sampled loads ({loads}),
made by [acopfbench](#citation). For every load, {each}; the cheapest successful solution is the **global** label, the others are **local**
labels, each proved suboptimal, and the global label carries a lower bound from a convex relaxation
(`{c['certificate']}`), so that its optimality gap is certified. Every solve is kept with its status, IPOPT status,
iterations and time (failed and merged ones too), with the full primal point and every multiplier (`lam_p` gives
the LMPs) and the minimiser of the partial Lagrangian at those multipliers (the targets of the Lagrangian method).

Static Parquet with this card (no Hugging Face loading script):

```python
import datasets, pandas as pd
sol = datasets.load_dataset("path/to/this/folder", "solutions")        # train / validation / test / no_global
smp = pd.read_parquet("samples/train-00000-of-{info['files_per_split']['samples'].get('train', 1):05d}.parquet")
```

`python check_labels.py` (pandas only) checks the label semantics and the summary below from the rows.
`python load_graphs.py --split val` builds PyTorch Geometric graphs ([Graph view](#graph-view)). To read the
records through `croissant.json`: `pip install "mlcroissant[parquet]"`, then
`mlcroissant.Dataset(jsonld="croissant.json").records("solutions")`."""


def contents(info: dict, files: dict) -> str:
    rows = ["| file | rows | bytes | SHA-256 |", "|---|---|---|---|"]
    for path, f in sorted(files.items()):
        rows.append(f"| `{path}` | {f.get('rows', '')} | {f['bytes']} | `{f['sha256'][:16]}...` |")
    return ("## Contents\n\nEvery file's full SHA-256 is in `SHA256SUMS` (`sha256sum -c SHA256SUMS`); "
            "`dataset.json` holds this card's provenance as JSON.\n\n" + "\n".join(rows))


def splits_section(info: dict) -> str:
    sp = info["splits"]
    counts = ", ".join(f"{s} {info['counts']['samples'].get(s, 0)}" for s in SPLITS)
    return f"""## Splits

Samples: {counts}. The samples with a global label ({sp['n_labelled']}) are permuted by
`numpy.random.default_rng({sp['seed']})`; the first `round({sp['test_frac']} * {sp['n_labelled']})` are `test`,
the rest the training samples, exactly as `acopfbench.data.trainset.training_set(ds, local_frac, seed={sp['seed']},
test_frac={sp['test_frac']})` splits them for every `local_frac`. Of the training samples, in that order, positions
`numpy.random.default_rng({sp['seed']}).permutation(n)[:max(1, round({sp['val_frac']} * n))]` are `validation`: the
rows acopfbench's MLPs hold out for early stopping (`model.val_frac={sp['val_frac']}`) when they train on the whole
training set in its order (where a share of local labels cannot be served by every training sample, training_set
leaves some out and the hold-out moves). Samples without a global label (`global_branch = -1`) form `no_global`.
Solutions follow their sample's split. `draw` gives each sample's position in the permutation."""


RECIPE = '''```python
from pathlib import Path
import numpy as np
import pandas as pd

root, local_frac = ".", 0.5     # this folder; the share of training rows with a strictly local label
seed, n_labelled = {seed}, {n_labelled}    # the split's seed and the samples with a global label (this card's)

def read(table, splits=("train", "validation")):
    return pd.concat([pd.read_parquet(p) for s in splits for p in sorted(Path(root, table).glob(f"{{s}}-*.parquet"))])

smp = read("samples").sort_values("draw")          # the training samples, in training-set order
ok = read("solutions").query("status == 'ok'")
glob = ok[ok.label == "global"].set_index("sample")
worst = ok[ok.label == "local"].sort_values(["sample", "objective"]).groupby("sample").tail(1).set_index("sample")
ids = smp["sample"].to_numpy()
rng = np.random.default_rng(seed)
rng.permutation(n_labelled)                        # replays the split's draw; the local labels are drawn next
n_local = int(round(local_frac * len(ids)))
cand = ids[np.isin(ids, worst.index)]
assert n_local <= len(cand), "too few local solutions for this share (training_set then drops samples)"
local = set(rng.choice(cand, size=n_local, replace=False).tolist()) if n_local else set()
train = pd.DataFrame([(worst if s in local else glob).loc[s] for s in ids]).assign(sample=ids)
train["label_branch"] = train["branch"]            # one row per training sample, its label's solution columns
```'''


def recipe_section(info: dict) -> str:
    sp = info["splits"]
    return ("## Rebuilding a training set\n\nacopfbench trains on one row per training sample: the global label, "
            "or for exactly `round(local_frac * n_train)` samples (drawn with the seed) the worst local one. "
            "This pandas recipe rebuilds that training set row for row "
            "(`training_set(..., local_choice=\"worst\")`):\n\n"
            + RECIPE.format(seed=sp["seed"], n_labelled=sp["n_labelled"]))


def schema_section(columns: dict, dims: dict) -> str:
    parts = ["## Schema\n\nEvery column's unit and description are also in its Parquet field metadata (`unit`, "
             "`description`, `length`). Arrays have a fixed length (Arrow `fixed_size_list<float64>`), NaN-padded "
             "where a solve returned nothing. Dimensions: " + ", ".join(f"`{k}` = {v}" for k, v in dims.items()) + "."]
    for table in TABLES:
        rows = ["| column | type | shape | unit | description |", "|---|---|---|---|---|"]
        for c in columns[table]:
            shape = f"[{c.length}] = [{dims[c.length]}]" if c.length else "scalar"
            rows.append(f"| `{c.name}` | {c.dtype} | {shape} | {c.unit} | {c.description} |")
        parts.append(f"### `{table}`\n\n" + "\n".join(rows))
    return "\n\n".join(parts)


def layout_section(info: dict) -> str:
    lay, d = info["layout"], info["dims"]
    nb, ng = d["n_bus"], d["n_gen"]
    return f"""## Index layout and sign conventions

- Buses are in internal order: entry `i` of `pd`, `qd`, `vm`, `va`, `lam_p`, `lam_q` is external bus
  `bus_ids[i]` = {lay['bus_ids']} (the bus table's rows, in service). Generators are the gen table's in-service
  rows {lay['gen_rows']} (0-based) in that order, at buses {lay['gen_bus_ids']}.
- `x` = [va (0 .. {nb - 1}), vm ({nb} .. {2 * nb - 1}), pg ({2 * nb} .. {2 * nb + ng - 1}),
  qg ({2 * nb + ng} .. {d['nx'] - 1})]; `lam_x` has the same layout.
- `lam_g` = [P balance (n_bus) = `lam_p`, Q balance (n_bus) = `lam_q`, from-end flow limits |S_f|^2 <= rate_a^2
  ({d['n_lim']} rows: branches {lay['flow_limited']}), to-end flow limits ({d['n_lim']}, the same branches),
  angle-difference limits ({d['n_ang']} rows: branches {lay['angle_limited']})]; branches are the branch table's
  in-service rows {lay['branch_rows']} in that order.
- Multipliers follow CasADi/IPOPT's Lagrangian `f + lam_g' g + lam_x' x` with the balance written
  `P_i(V) + pd_i - sum pg = 0`: `lam_p` > 0 where more load costs more; MATPOWER's LAM_P (the LMP, $/MWh) is
  `lam_p / baseMVA` (baseMVA = {info['network']['base_mva']}). `lam_x` < 0 at an active lower bound, > 0 at an
  active upper bound. Flow-limit multipliers are those of the squared apparent power.
- The reference bus angle is fixed at its file value; per unit on baseMVA, radians, $/h throughout."""


def provenance_section(info: dict) -> str:
    c, net, sw = info["content"], info["network"], info["software"]
    disc = info["discovery"]
    optima = "; ".join(f"{b['objective']:.2f} $/h (first by {b['found_by']})" for b in disc.get("branches", []))
    build = sw.get("build") or {}
    rows = [
        ("network file", f"`{net['file']}`, SHA-256 `{net['sha256']}`"),
        ("network fingerprint",
         f"`{net['fingerprint']}` (SHA-256 of the problem's arrays, acopfbench `Network.fingerprint`)"),
        ("network source", net["source"]), ("modifications", net["modification"]),
        ("statements applied by the reader", "; ".join(f"`{s}`" for s in net["statements_applied"]) or "none"),
        ("dataset key", f"`{info['key']}` (SHA-256 of the content settings below; acopfbench's cache folder "
                        f"`{info['case']}-{info['key']}`)"),
        ("Lagrangian variants", "; ".join(f"`{v}` key `{d['key']}`, settings {_json(d.get('settings', {}))}"
                                          for v, d in info["variants"].items()) or "none"),
        ("created", info["created"] + " (the labels' build)"),
        ("sampler", _json(c["sampler"])),
        ("IPOPT options (every ACOPF solve)", _json(c["acopf_options"])),
        ("warm-start options (continuation)", _json(c["warm_options"])),
        ("certificate", f"`{c['certificate']}`, relaxation {_json(c['relaxation'])}; certified when gap <= "
                        f"{info['certified_gap']}"),
        ("discovery settings", _json(c["discovery"])),
        ("discovery result", f"{disc.get('starts', '?')} starts, {disc.get('converged', '?')} converged, "
                             f"{len(disc.get('branches', []))} optima: {optima}"),
        ("acopfbench", f"{c['package_version']} (labels); export by {sw['export'].get('acopfbench', '?')}, "
                       f"commit `{sw['export'].get('commit', 'unknown')}`"
                       f"{' with uncommitted changes' if sw['export'].get('commit_dirty') else ''}"),
        ("software at the build", ", ".join(f"{k} {v}" for k, v in sorted(build.items())) or
         "not recorded (the dataset was built before acopfbench recorded it)"),
        ("software at the export", ", ".join(f"{k} {v}" for k, v in sorted(sw["export"].items())
                                             if k not in ("commit", "commit_dirty"))),
    ]
    return "## Provenance\n\n" + _kv_table(rows)


def license_section(info: dict) -> str:
    lic = info["license"]
    return (f"## Licence\n\nThe labels (every table) are released under **{lic['name']}** (`{lic['id']}`). The network "
            f"file is {info['network']['source']}; its terms: {info['network']['terms']}")


def version_section(info: dict) -> str:
    log = "\n".join(f"- {v}: {t}" for v, t in CHANGELOG.items())
    errata = "\n".join(f"- {v}: {t}" for v, t in ERRATA.items()) or "- none known"
    return (f"## Version\n\nDataset version **{info['dataset_version']}**, export format {FORMAT_VERSION} "
            f"(acopfbench `data/columns.py`), labels schema {info['content']['schema']}.\n\n"
            f"### Changelog\n\n{log}\n\n### Errata\n\n{errata}")


def citation(info: dict) -> str:
    """BibTeX of the dataset (also Croissant's ``citeAs``)."""
    year = info["created"][:4]
    return (f"@misc{{acopfbench_{info['case']}_{info['key']},\n"
            f"  title = {{{info['pretty_name']}}},\n"
            f"  author = {{{{The acopfbench authors}}}},\n"
            f"  year = {{{year}}},\n"
            f"  note = {{acopfbench dataset {info['case']}-{info['key']}, version {info['dataset_version']}}}\n}}")


def citation_section(info: dict) -> str:
    return ("## Citation\n\n```bibtex\n" + citation(info) + "\n```\n\nThe method these labels serve: Zhang & Zhang, "
            "*Learning to Solve the AC Optimal Power Flow via a Lagrangian Approach*. Cite the network's source too ("
            + info["network"]["source"] + ").")


def checking_section() -> str:
    return ("## Checking the labels\n\n`python check_labels.py` (in this folder; pandas only) checks `SHA256SUMS`, at "
            "most one global label per sample, that every local label is proved suboptimal (objective above the "
            "global's, `suboptimality_at_least > 0`), that `certified` is `gap <= 1e-4`, and that the summary table "
            "equals the rows; it names the file and row of each problem and exits non-zero.")


def write_card(info: dict, columns: dict, features: dict, files: dict, summary_rows) -> str:
    """The card's text (front matter + body)."""
    head = yaml.safe_dump(front_matter(info, features, files), sort_keys=False, default_flow_style=False, width=1000)
    summary = "## Summary\n\n" + summary_markdown(summary_rows)
    body = [intro(info), contents(info, files), summary, splits_section(info), recipe_section(info),
            schema_section(columns, info["dims"]), layout_section(info),
            *([graph_section(info)] if info.get("graph") else []), conventions_section(info), provenance_section(info),
            license_section(info), version_section(info), checking_section(), citation_section(info)]
    return "---\n" + head + "---\n\n" + "\n\n".join(body) + "\n"
