"""The export's ``croissant.json`` (acopfbench/data/croissant.py): Croissant's split vocabulary (the
``splits`` record set of ``dataType`` ``cr:Split``, referenced by every table's ``split`` field,
with OPFDataset's alias ``val``), the responsible-AI fields, a record set per graph table; and
mlcroissant (where installed) validates it and loads records from it."""

from __future__ import annotations

import json

import pytest

#: The responsible-AI properties the document must state (Croissant RAI 1.0).
RAI = ("rai:dataCollection", "rai:dataCollectionType", "rai:dataBiases", "rai:dataLimitations",
       "rai:personalSensitiveInformation", "rai:dataUseCases", "rai:dataSocialImpact",
       "rai:dataReleaseMaintenancePlan")


def _doc(export22) -> dict:
    return json.loads((export22.folder / "croissant.json").read_text())


def _by_id(items) -> dict:
    return {x["@id"]: x for x in items}


def test_the_splits_follow_croissants_vocabulary_with_opfdatasets_alias(export22):
    doc = _doc(export22)
    sets = _by_id(doc["recordSet"])
    splits = sets["splits"]
    assert splits["dataType"] == "cr:Split" and splits["key"] == {"@id": "splits/name"}
    assert splits["data"] == [
        {"splits/name": "train", "splits/url": "cr:TrainingSplit", "splits/alias": "train"},
        {"splits/name": "validation", "splits/url": "cr:ValidationSplit", "splits/alias": "val"},
        {"splits/name": "test", "splits/url": "cr:TestSplit", "splits/alias": "test"}]  # no no_global here
    for table in ("samples", "solutions"):
        field = _by_id(sets[table]["field"])[f"{table}/split"]
        assert field["references"] == {"field": {"@id": "splits/name"}} and "wd:Q3985153" in field["dataType"]
    assert "references" not in _by_id(sets["branches"]["field"])["branches/split"]  # its split: nominal
    assert doc["@context"]["wd"] == "https://www.wikidata.org/wiki/"


def test_the_responsible_ai_fields_and_the_graph_record_sets_are_stated(export22):
    from acopfbench.data.graph import graph_columns
    doc = _doc(export22)
    assert doc["conformsTo"] == ["http://mlcommons.org/croissant/1.0", "http://mlcommons.org/croissant/RAI/1.0"]
    assert doc["@context"]["rai"] == "http://mlcommons.org/croissant/RAI/"
    for key in RAI:
        assert doc.get(key), key
    assert doc["rai:personalSensitiveInformation"].startswith("None")
    sets = _by_id(doc["recordSet"])
    for t, path in export22.info["graph"]["files"].items():
        fields = sets[f"graph_{t}"]["field"]
        assert [f["name"] for f in fields] == [c.name for c in graph_columns(t)], t
        assert {f["source"]["fileObject"]["@id"] for f in fields} == {path}


def test_mlcroissant_validates_the_document_and_loads_its_records(export22):
    """mlcroissant (``pip install "mlcroissant[parquet]"``, as the card says): no error or warning,
    the RAI fields read, and records of the splits, a table and a graph table."""
    mlc = pytest.importorskip("mlcroissant")
    ds = mlc.Dataset(jsonld=str(export22.folder / "croissant.json"))
    assert not ds.metadata.ctx.issues.errors and not ds.metadata.ctx.issues.warnings
    assert ds.metadata.data_biases and ds.metadata.personal_sensitive_information
    splits = list(ds.records("splits"))
    assert [(r["splits/name"], r["splits/alias"]) for r in splits] == [("train", "train"), ("validation", "val"),
                                                                        ("test", "test")]
    samples = list(ds.records("samples"))
    assert len(samples) == 60 and {r["samples/split"] for r in samples} == {b"train", b"validation", b"test"}
    buses = [r["graph_bus/bus_id"] for r in ds.records("graph_bus")]
    assert buses == export22.net.bus_ids.tolist()
    assert list(ds.records("graph_transformer")) == []
