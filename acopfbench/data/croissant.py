"""``croissant.json``: the exported dataset described in MLCommons Croissant 1.0 (JSON-LD).

One ``cr:FileObject`` per Parquet file (with its SHA-256), one ``cr:FileSet`` per table (the glob
of its files, which the table's record set reads), one ``cr:RecordSet`` per table whose fields are
the schema's columns (:mod:`acopfbench.data.columns`: description with the unit, data type; arrays
``repeated``), one per table of the graph view (``graph_<type>``, read from its one file), plus the
licence, version, citation and creation date.

Splits as Croissant's ML vocabulary gives them: the record set ``splits`` (``dataType``
``cr:Split``, one record per split with its ``name``, the folder's, its semantic ``url``
(``cr:TrainingSplit``, ``cr:ValidationSplit``, ``cr:TestSplit``; none for ``no_global``) and
``alias``, OPFDataset's name: ``val`` for ``validation``), which every table's ``split`` field
references.  The responsible-AI fields (``rai:`` namespace, Croissant RAI 1.0): how the data were
made, their biases and limitations, personal information (none), use cases, maintenance.  Written
from the export's ``dataset.json`` record, so it cannot differ from the card.
"""

from __future__ import annotations

#: The Croissant 1.0 JSON-LD context (the specification's own).
CONTEXT = {
    "@language": "en",
    "@vocab": "https://schema.org/",
    "citeAs": "cr:citeAs",
    "column": "cr:column",
    "conformsTo": "dct:conformsTo",
    "cr": "http://mlcommons.org/croissant/",
    "rai": "http://mlcommons.org/croissant/RAI/",
    "data": {"@id": "cr:data", "@type": "@json"},
    "dataType": {"@id": "cr:dataType", "@type": "@vocab"},
    "dct": "http://purl.org/dc/terms/",
    "equivalentProperty": "cr:equivalentProperty",
    "examples": {"@id": "cr:examples", "@type": "@json"},
    "extract": "cr:extract",
    "field": "cr:field",
    "fileProperty": "cr:fileProperty",
    "fileObject": "cr:fileObject",
    "fileSet": "cr:fileSet",
    "format": "cr:format",
    "includes": "cr:includes",
    "isLiveDataset": "cr:isLiveDataset",
    "jsonPath": "cr:jsonPath",
    "key": "cr:key",
    "md5": "cr:md5",
    "parentField": "cr:parentField",
    "path": "cr:path",
    "recordSet": "cr:recordSet",
    "references": "cr:references",
    "regex": "cr:regex",
    "repeated": "cr:repeated",
    "replace": "cr:replace",
    "samplingRate": "cr:samplingRate",
    "sc": "https://schema.org/",
    "separator": "cr:separator",
    "source": "cr:source",
    "subField": "cr:subField",
    "transform": "cr:transform",
    "wd": "https://www.wikidata.org/wiki/",
}

CONFORMS_TO = "http://mlcommons.org/croissant/1.0"
#: The Croissant RAI extension the ``rai:`` fields follow.
CONFORMS_TO_RAI = "http://mlcommons.org/croissant/RAI/1.0"

_DATA_TYPES = {"int64": "sc:Integer", "int8": "sc:Integer", "float64": "sc:Float", "bool": "sc:Boolean",
               "string": "sc:Text"}

PARQUET = "application/x-parquet"

#: The folder's splits: Croissant's semantic URL and OPFDataset's name of each (``None``: none).
SPLIT_URLS = {"train": ("cr:TrainingSplit", "train"), "validation": ("cr:ValidationSplit", "val"),
              "test": ("cr:TestSplit", "test"), "no_global": (None, None)}
#: Wikidata's "training, validation and test data sets": the semantic type of a split field.
SPLIT_TYPE = "wd:Q3985153"


def file_objects(files: dict) -> list[dict]:
    """A ``cr:FileObject`` per Parquet file (``files``: path -> {"sha256", "bytes"})."""
    return [{"@type": "cr:FileObject", "@id": path, "name": path, "contentUrl": path, "encodingFormat": PARQUET,
             "contentSize": f"{f['bytes']} B", "sha256": f["sha256"]}
            for path, f in sorted(files.items()) if path.endswith(".parquet")]


def record_set(table: str, columns, source: dict | None = None, description: str | None = None,
               split_ref: bool = False) -> dict:
    """The record set ``table``: one field per column, read from ``source`` (the table's file set
    by default); with ``split_ref`` its ``split`` field references the ``splits`` record set."""
    source = source or {"fileSet": {"@id": f"{table}-files"}}
    fields = []
    for c in columns:
        unit = "" if c.unit == "-" else f" [{c.unit}]"
        shape = f" Array of {c.length}." if c.length else ""
        field = {"@type": "cr:Field", "@id": f"{table}/{c.name}", "name": c.name,
                 "description": c.description + unit + shape, "dataType": _DATA_TYPES[c.dtype],
                 "source": {**source, "extract": {"column": c.name}}}
        if c.length:
            field["repeated"] = True
        if c.name == "split" and split_ref:
            field["dataType"] = [_DATA_TYPES[c.dtype], SPLIT_TYPE]
            field["references"] = {"field": {"@id": "splits/name"}}
        fields.append(field)
    return {"@type": "cr:RecordSet", "@id": table, "name": table,
            "description": description or f"The {table} table (every split; the split is its column `split`).",
            "field": fields}


def splits_record_set(names) -> dict:
    """The record set of the splits ``names`` (Croissant's ``cr:Split`` convention), inline."""
    field = lambda n, t, d: {"@type": "cr:Field", "@id": f"splits/{n}", "name": n, "dataType": t,  # noqa: E731
                             "description": d}
    return {"@type": "cr:RecordSet", "@id": "splits", "name": "splits", "dataType": "cr:Split",
            "key": {"@id": "splits/name"},
            "description": "The splits: their name in the files and the split column; the semantic URL of "
                           "train, validation and test; the name OPFDataset users know (val for validation; "
                           "load_graphs.py takes either). no_global holds the loads without a global label.",
            "field": [field("name", "sc:Text", "The split's name in this folder."),
                      field("url", "sc:URL", "Its Croissant split type (none for no_global)."),
                      field("alias", "sc:Text", "Its name in PyTorch Geometric's OPFDataset (none for no_global).")],
            "data": [{"splits/name": s, "splits/url": SPLIT_URLS[s][0], "splits/alias": SPLIT_URLS[s][1]}
                     for s in names]}


def graph_record_sets(graph: dict, columns: dict) -> list[dict]:
    """A record set per table of the graph view (``graph_<type>``), read from its one file."""
    return [record_set(f"graph_{t}", columns[t], {"fileObject": {"@id": path}},
                       f"The graph view's {t} table ({path}): one row per {t.replace('_', ' ')}, the same in "
                       f"every sample (the card's Graph view).") for t, path in graph["files"].items()]


def rai(info: dict) -> dict:
    """The responsible-AI fields (Croissant RAI 1.0) of the export ``info``."""
    c = info["content"]
    return {
        "rai:dataCollection": f"Synthetic: loads drawn by the seeded sampler `{c['sampler']['kind']}` around the "
                              f"network file's nominal load; every local ACOPF optimum found at nominal load "
                              f"continued to each load by IPOPT; the global label certified by the convex "
                              f"relaxation `{c['certificate']}` (the card's Provenance).",
        "rai:dataCollectionType": ["Software Collection"],
        "rai:dataBiases": "The loads cover only the sampler's range around one nominal point of one network; the "
                          "optima are those the discovery's starts reached (an optimum no start found is "
                          "missing); loads with no global label are kept apart (no_global), so the labelled "
                          "splits lean towards easier loads.",
        "rai:dataLimitations": "One network, its topology fixed unless samples.br_status says otherwise; the AC "
                               "model without unit commitment, contingencies or stochastic renewables; a global "
                               "label is proved only where `certified` holds.",
        "rai:personalSensitiveInformation": "None: synthetic engineering data with no person, place or "
                                            "measurement of a real system's operation.",
        "rai:dataUseCases": "Training and evaluating learned ACOPF solvers and warm starts (tabular or graph "
                            "models), studying local optima of the ACOPF, LMP prediction; not validated for "
                            "operating a real power system.",
        "rai:dataSocialImpact": "Research on faster optimal power flow; a model trained here may be wrong on loads "
                                "or networks outside these data.",
        "rai:dataReleaseMaintenancePlan": "Versioned (version and the card's changelog and errata); the same "
                                          "cache exports the same bytes.",
    }


def croissant(info: dict, columns: dict, files: dict, citation: str, description: str,
              graph_columns: dict | None = None) -> dict:
    """The Croissant JSON-LD document of the export (``graph_columns``: the graph view's tables'
    columns, where ``info`` has a graph view)."""
    sets = [{"@type": "cr:FileSet", "@id": f"{t}-files", "name": f"{t}-files", "encodingFormat": PARQUET,
             "includes": f"{t}/*.parquet"} for t in columns]
    splits = [s for s in SPLIT_URLS if info["counts"]["samples"].get(s)]
    graph = graph_record_sets(info["graph"], graph_columns) if info.get("graph") else []
    return {
        "@context": CONTEXT,
        "@type": "sc:Dataset",
        "conformsTo": [CONFORMS_TO, CONFORMS_TO_RAI],
        "name": info["name"],
        "description": description,
        "url": "README.md",
        "license": info["license"]["url"],
        "version": info["dataset_version"],
        "datePublished": info["created"][:10],
        "citeAs": citation,
        "keywords": ["optimal power flow", "ACOPF", "local optima", "LMP", "power systems"],
        "creator": {"@type": "sc:Organization", "name": "The acopfbench authors"},
        "distribution": file_objects(files) + sets,
        **rai(info),
        "recordSet": [splits_record_set(splits),
                      *(record_set(t, cols, split_ref=t != "branches") for t, cols in columns.items()), *graph],
    }
