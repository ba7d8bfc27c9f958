"""Reading tracked runs back from MLflow: the one reader that the paper report and the atlas share
(the experiment, the sweeps named by id or name, the latest run per point)."""

from __future__ import annotations

import pandas as pd

from acopfbench.core.errors import ReportError


def open_experiment(uri: str, experiment: str, hint: str):
    """``(client, experiment_id)`` of ``experiment`` at ``uri``; :class:`ReportError` (with ``hint``,
    the command that makes runs) when there is none.  The store is only read: a sqlite store is
    checked before MLflow opens it (:func:`acopfbench.tracking.store_check.check_store`: one that
    does not exist is refused as such, not created; a folder, an empty or foreign file, a damaged
    store or one MLflow would change on opening: a
    :class:`~acopfbench.core.errors.TrackingStoreError`), a tracking server is probed with one
    short request; an error of MLflow's own while opening is one :class:`ReportError`."""
    import logging

    from acopfbench.tracking.store_check import check_store
    if check_store(uri, for_writing=False) == "absent":
        raise ReportError(f"no MLflow store at {uri} (no such file); {hint}")
    from mlflow.tracking import MlflowClient
    logging.getLogger("alembic").setLevel(logging.WARNING)  # a store's migration messages are no report's news
    logging.getLogger("mlflow.store.db.utils").setLevel(logging.WARNING)
    try:
        client = MlflowClient(tracking_uri=uri)
        exp = client.get_experiment_by_name(experiment)
    except Exception as exc:  # noqa: BLE001 - MLflow's and the database's errors: one line, no traceback
        raise ReportError(f"cannot read the MLflow store at {uri}: {_first_line(exc)}") from None
    if exp is None:
        raise ReportError(f"no MLflow experiment {experiment!r} at {uri}; {hint}")
    return client, exp.experiment_id


def _first_line(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {(str(exc).strip().splitlines() or [''])[0][:300]}"


def search_runs(client, uri: str, experiment_id: str, filter_string: str = "", max_results: int = 50000):
    """``client.search_runs`` of one experiment; an error of the store (a page of a damaged
    sqlite file that only this read reaches, a server that went away) is one :class:`ReportError`."""
    try:
        return client.search_runs([experiment_id], filter_string, max_results=max_results)
    except Exception as exc:  # noqa: BLE001
        raise ReportError(f"cannot read the runs of the MLflow store at {uri}: {_first_line(exc)}") from None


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
    of one point run with one configuration, different where a setting or a default changed.  A
    ``method.*`` param logged as None counts as not logged: a run's ``method`` group holds its own
    method's parameters only, where runs before that (issue 28) logged every method's, None where
    the method had no such setting."""
    import hashlib
    items = sorted((k, str(v)) for k, v in params.items()
                   if k.startswith(CONFIG_PARAMS) and not k.startswith(NOT_POINT)
                   and not (k.startswith("method.") and str(v) == "None"))
    return hashlib.sha1(repr(items).encode()).hexdigest()[:16]
