"""Reading tracked runs back from MLflow: the one reader that the paper report and the atlas share
(the experiment, the sweeps named by id or name, the latest run per point)."""

from __future__ import annotations

import pandas as pd

from acopfbench.core.errors import ReportError


def open_experiment(uri: str, experiment: str, hint: str):
    """``(client, experiment_id)`` of ``experiment`` at ``uri``; :class:`ReportError` (with ``hint``,
    the command that makes runs) when there is none; a sqlite store that does not exist is
    refused as such, not created."""
    import logging
    from pathlib import Path

    if uri.startswith("sqlite:///") and not Path(uri[len("sqlite:///"):]).exists():
        raise ReportError(f"no MLflow store at {uri} (no such file); {hint}")
    from mlflow.tracking import MlflowClient
    logging.getLogger("alembic").setLevel(logging.WARNING)  # a store's migration messages are no report's news
    logging.getLogger("mlflow.store.db.utils").setLevel(logging.WARNING)
    client = MlflowClient(tracking_uri=uri)
    exp = client.get_experiment_by_name(experiment)
    if exp is None:
        raise ReportError(f"no MLflow experiment {experiment!r} at {uri}; {hint}")
    return client, exp.experiment_id


def sweep_ids(candidates, sweep: str | None, where: str) -> list[str]:
    """The run ids among ``candidates`` (MLflow runs) that ``sweep`` names: run ids, id prefixes or
    run names, comma-separated; :class:`ReportError` for a name that matches none (``where``
    says where they were looked for)."""
    out: list[str] = []
    for want in [w.strip() for w in str(sweep or "").split(",") if w.strip()]:
        ids = [r.info.run_id for r in candidates if r.info.run_id.startswith(want) or r.info.run_name == want]
        if not ids:
            raise ReportError(f"no sweep run {want!r} in {where}")
        out += ids
    return out


def latest(rows: list[dict], keys: list[str]) -> pd.DataFrame:
    """The latest row (by ``start_time``) per ``keys``: a rerun replaces an earlier run."""
    df = pd.DataFrame(rows)
    if not len(df):
        return df
    return df.sort_values("start_time").groupby(keys, as_index=False, dropna=False).last()


#: the params of a run that are its configuration's settings (the flattened run config), and those
#: among them that do not change its results or name the seed
CONFIG_PARAMS = ("case", "local_frac", "method.", "model.", "data.", "solver.", "other_case_defaults.", "grid_point")
NOT_POINT = ("data.cache_dir", "seed", "model.seed")  # model.seed: the run's seed, as the networks take it


def point_key(params: dict) -> str:
    """A digest of a run's settings without its seed (from its logged params): equal for the seeds
    of one point run with one configuration, different where a setting or a default changed."""
    import hashlib
    items = sorted((k, str(v)) for k, v in params.items()
                   if k.startswith(CONFIG_PARAMS) and not k.startswith(NOT_POINT))
    return hashlib.sha1(repr(items).encode()).hexdigest()[:16]
