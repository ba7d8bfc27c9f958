"""``croissant.json``: the exported dataset described in MLCommons Croissant 1.0 (JSON-LD).

One ``cr:FileObject`` per Parquet file (with its SHA-256), one ``cr:FileSet`` per table (the glob
of its files, which the table's record set reads), one ``cr:RecordSet`` per table whose fields are
the schema's columns (:mod:`acopfbench.data.columns`: description with the unit, data type; arrays
``repeated``), plus the licence, version, citation and creation date.  Written from the export's
``dataset.json`` record, so it cannot differ from the card.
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
}

CONFORMS_TO = "http://mlcommons.org/croissant/1.0"

_DATA_TYPES = {"int64": "sc:Integer", "int8": "sc:Integer", "float64": "sc:Float", "bool": "sc:Boolean",
               "string": "sc:Text"}

PARQUET = "application/x-parquet"


def file_objects(files: dict) -> list[dict]:
    """A ``cr:FileObject`` per Parquet file (``files``: path -> {"sha256", "bytes"})."""
    return [{"@type": "cr:FileObject", "@id": path, "name": path, "contentUrl": path, "encodingFormat": PARQUET,
             "contentSize": f"{f['bytes']} B", "sha256": f["sha256"]}
            for path, f in sorted(files.items()) if path.endswith(".parquet")]


def record_set(table: str, columns) -> dict:
    """The record set of ``table``: one field per column, read from the table's file set."""
    fields = []
    for c in columns:
        unit = "" if c.unit == "-" else f" [{c.unit}]"
        shape = f" Array of {c.length}." if c.length else ""
        field = {"@type": "cr:Field", "@id": f"{table}/{c.name}", "name": c.name,
                 "description": c.description + unit + shape, "dataType": _DATA_TYPES[c.dtype],
                 "source": {"fileSet": {"@id": f"{table}-files"}, "extract": {"column": c.name}}}
        if c.length:
            field["repeated"] = True
        fields.append(field)
    return {"@type": "cr:RecordSet", "@id": table, "name": table,
            "description": f"The {table} table (every split; the split is its column `split`).", "field": fields}


def croissant(info: dict, columns: dict, files: dict, citation: str, description: str) -> dict:
    """The Croissant JSON-LD document of the export."""
    sets = [{"@type": "cr:FileSet", "@id": f"{t}-files", "name": f"{t}-files", "encodingFormat": PARQUET,
             "includes": f"{t}/*.parquet"} for t in columns]
    return {
        "@context": CONTEXT,
        "@type": "sc:Dataset",
        "conformsTo": CONFORMS_TO,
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
        "recordSet": [record_set(t, cols) for t, cols in columns.items()],
    }
