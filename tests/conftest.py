"""Shared test data locations, the session's shared folders and the PYPOWER reference solver (a
test-only second ACOPF solver).

The case files live outside the repository: ``$ACOPFBENCH_CASES``, default ``../shared/cases``
relative to the repository root.  This is the only place tests look for them; a test that needs
one is skipped, with the path in the reason, where it is absent (:func:`shared_case`,
:data:`requires_cases`).

What several test files build (the 22-bus dataset, the tracked 4-job sweep) is built once per
session, also under pytest-xdist: :func:`session_dir` is a folder every worker of the session
shares, :func:`shared_cache` the dataset cache in it (content-keyed, each dataset folder locked
while it is built, so workers share it safely) and :func:`once_per_session` runs a build once,
whichever worker asks first, the others waiting for it and reading its result.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import signal
from pathlib import Path
from typing import Callable

from acopfbench.core.threads import one_thread_per_process

# as the entry points do (importing acopfbench sets nothing): one IPOPT thread in this process and
# in the pools it starts, set before numpy, casadi or torch is loaded; `make test` sets it as well
one_thread_per_process()

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import scipy.sparse as sp  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
CASES_DIR = Path(os.environ.get("ACOPFBENCH_CASES", REPO.parent / "shared" / "cases"))
BUKHSH = CASES_DIR / "bukhsh"
BASE_MATPOWER = BUKHSH / "base_matpower"
PGLIB = CASES_DIR / "pglib"
MIPS_S = BUKHSH / "reference_solutions" / "aoustry_mips" / "S"

requires_cases = pytest.mark.skipif(not BUKHSH.is_dir(), reason=f"case files not found under {CASES_DIR}")


def shared_case(rel: str | Path) -> Path:
    """The shared case file ``CASES_DIR / rel``; skips the calling test where it is absent."""
    path = CASES_DIR / rel
    if not path.is_file():
        pytest.skip(f"shared case file {path} not found (set $ACOPFBENCH_CASES)")
    return path


def shared_network(rel: str | Path):
    """The :class:`~acopfbench.grid.network.Network` of the shared case ``rel`` (skips where absent)."""
    from acopfbench.grid.network import read_network
    return read_network(shared_case(rel))


#: PGLib v23.07 BASELINE: case -> (AC objective $/h, SOC gap %), PowerModels + Ipopt.
PGLIB_BASELINE = {
    "pglib_opf_case5_pjm": (1.7552e4, 14.55),
    "pglib_opf_case30_ieee": (8.2085e3, 18.84),
    "pglib_opf_case118_ieee": (9.7214e4, 0.91),
}


def case_files(folder: Path) -> list[Path]:
    return sorted(folder.glob("*.m")) if folder.is_dir() else []


# ------------------------------------------------------------------------------------------------
# the session's shared folders (one per session, shared by the pytest-xdist workers)
# ------------------------------------------------------------------------------------------------

#: ``make test`` runs pytest-xdist with ``--dist loadgroup``: every test goes to whichever worker is
#: free, but those of one ``xdist_group`` to one worker, so that an expensive fixture they share is
#: built once; these fixtures put the tests that use them into a group of that name (test files
#: whose tests share module fixtures carry their own group mark)
FIXTURE_GROUPS = {"four_job_sweep": "four-job-sweep"}


def pytest_collection_modifyitems(config, items):
    for item in items:
        for fixture, group in FIXTURE_GROUPS.items():
            if fixture in item.fixturenames:
                item.add_marker(pytest.mark.xdist_group(group))


def session_dir(tmp_path_factory) -> Path:
    """A folder of this session that every pytest-xdist worker shares: the parent of the workers'
    own base temporary folders (``.../pytest-N/popen-gwK``), or without xdist the base temporary
    folder itself (its parent is shared by every session)."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


def shared_cache(tmp_path_factory) -> Path:
    """The session's dataset cache, one for every test file and worker: a dataset of the same
    content (e.g. the 22-bus loop without certificate, at any size) is labelled once."""
    d = session_dir(tmp_path_factory) / "acopfbench-datasets"
    d.mkdir(exist_ok=True)
    return d


@contextlib.contextmanager
def session_lock(path: Path):
    """An exclusive ``flock`` on ``path`` (created), held for the block."""
    fd = os.open(path, os.O_RDWR | os.O_CREAT)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def once_per_session(tmp_path_factory, name: str, make: Callable[[Path], object]):
    """``make(folder)`` run once per session in the empty folder ``session_dir / name``, whichever
    worker asks first; its result (JSON-serialisable: a tuple comes back as a list) is kept beside
    the folder, and a later call, in this worker or another, waits for the first to finish and
    returns that result.  Where ``make`` failed, later calls fail at once with its error."""
    root = session_dir(tmp_path_factory)
    folder, done, failed = root / name, root / f"{name}.done.json", root / f"{name}.failed.txt"
    with session_lock(root / f"{name}.lock"):
        if done.exists():
            return json.loads(done.read_text())
        if failed.exists():
            pytest.fail(f"{name}, built once per session, failed earlier:\n{failed.read_text()}", pytrace=False)
        folder.mkdir()
        try:
            value = make(folder)
        except BaseException as exc:
            failed.write_text(f"{type(exc).__name__}: {exc}"[-5000:])
            raise
        done.write_text(json.dumps(value, default=_json_scalar))
        return json.loads(done.read_text())  # as the other callers get it


def mlflow_store(tmp_path_factory, path: Path) -> str:
    """The URI of an MLflow sqlite store at ``path``: a copy of an empty store whose tables this
    session created once (MLflow's schema migrations take seconds per new file; a test of what a
    run records needs a fresh store, not a fresh migration).  Tests of store creation itself (two
    writers creating one file) and of a missing store do not use it."""
    import shutil

    def make(folder: Path) -> str:
        from mlflow.tracking import MlflowClient
        db = folder / "empty.db"
        MlflowClient(tracking_uri=f"sqlite:///{db}").search_experiments()  # creates and migrates the tables
        return str(db)

    template = once_per_session(tmp_path_factory, "mlflow-empty-store", make)
    path.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(template, path)
    return f"sqlite:///{path}"


def _json_scalar(obj):
    if isinstance(obj, np.generic):  # a numpy scalar in a metrics dict
        return obj.item()
    raise TypeError(f"{type(obj).__name__} is not JSON-serialisable")


# ------------------------------------------------------------------------------------------------
# PYPOWER 5.1 with numpy 2 / scipy >= 1.11: on a case without any flow limit (rate_a all 0, e.g.
# MATPOWER's case14/57/118/300) opf_consfcn returns h with shape (0, 1), which numpy 2's r_ refuses
# to join with 1-D arrays, and opf_hessfcn builds sparse matrices from zero-length index arrays,
# which scipy refuses.  The patches below return the empty arrays with explicit shapes; they are
# applied only while `pypower_runopf` runs, never in the package.
# ------------------------------------------------------------------------------------------------

@contextlib.contextmanager
def _pypower_patched(start_from_case: bool):
    import pypower.opf_execute as oex
    import pypower.opf_hessfcn as ohf
    import pypower.pipsopf_solver as pps
    from pypower.idx_bus import VA, VM
    from pypower.idx_gen import PG, QG

    saved = (pps.opf_consfcn, ohf.dSbr_dV, ohf.d2ASbr_dV2, pps.pips, oex.pipsopf_solver)
    consfcn, dsbr, d2asbr, pips, pipsopf_solver = saved
    om_seen = {}

    def consfcn_1d(*a, **k):
        h, g, dh, dg = consfcn(*a, **k)
        return np.ravel(h), g, dh, dg

    def dsbr_empty(branch, yf, yt, v):
        if branch.shape[0] == 0:
            z, e = sp.csr_matrix((0, len(v)), dtype=complex), np.zeros(0, complex)
            return z, z, z, z, e, e
        return dsbr(branch, yf, yt, v)

    def d2asbr_empty(d_va, d_vm, s, c, y, v, lam):
        if len(lam) == 0:
            z = sp.csr_matrix((len(v), len(v)))
            return z, z, z, z
        return d2asbr(d_va, d_vm, s, c, y, v, lam)

    def solver_keep_om(om, ppopt):
        om_seen["om"] = om
        return pipsopf_solver(om, ppopt)

    def pips_start(f_fcn, x0, *a, **k):
        # PIPS ignores the case's voltages and dispatch and starts mid-bounds; on request start it
        # from the (internally ordered) bus Va, Vm and gen Pg, Qg of the case instead.
        if start_from_case:
            ppc = om_seen["om"].get_ppc()
            bus, gen, base = ppc["bus"], ppc["gen"], ppc["baseMVA"]
            x0 = x0.copy()
            n = 2 * bus.shape[0] + 2 * gen.shape[0]
            x0[:n] = np.r_[np.deg2rad(bus[:, VA]), bus[:, VM], gen[:, PG] / base, gen[:, QG] / base]
        return pips(f_fcn, x0, *a, **k)

    pps.opf_consfcn, ohf.dSbr_dV, ohf.d2ASbr_dV2 = consfcn_1d, dsbr_empty, d2asbr_empty
    pps.pips, oex.pipsopf_solver = pips_start, solver_keep_om
    try:
        yield
    finally:
        pps.opf_consfcn, ohf.dSbr_dV, ohf.d2ASbr_dV2, pps.pips, oex.pipsopf_solver = saved


def pypower_ppc(case, pd_mw=None, qd_mvar=None) -> dict:
    """PYPOWER case dict from the parsed file tables (MW, degrees): independent of our per-unit
    conversion.  ``pd_mw``, ``qd_mvar`` (one entry per row of the bus table) replace the loads."""
    ppc = {"version": "2", "baseMVA": float(case.base_mva),
           **{k: np.array(case.tables[k], dtype=float) for k in ("bus", "gen", "branch", "gencost")}}
    if pd_mw is not None:
        ppc["bus"][:, 2] = pd_mw
    if qd_mvar is not None:
        ppc["bus"][:, 3] = qd_mvar
    return ppc


def pypower_runopf(ppc: dict, start_from_case: bool = False, **ppopt) -> dict:
    """PYPOWER's ``runopf`` (PIPS, MATPOWER's default tolerances unless ``ppopt`` overrides them);
    with ``start_from_case`` PIPS starts from the case's Va, Vm, Pg, Qg."""
    from pypower.api import ppoption, runopf

    with _pypower_patched(start_from_case):
        return runopf(ppc, ppoption(VERBOSE=0, OUT_ALL=0, **ppopt))


# ------------------------------------------------------------------------------------------------
# One small exported dataset for the whole session (tests/test_export.py, test_folder_views.py):
# the 22-bus network, 60 loads in one shard of 60, exported once with fixed provenance.
# ------------------------------------------------------------------------------------------------

#: The overrides of the session's dataset, for the command-line tools (the same cache key).
EXPORT22_OVERRIDES = ("case=22", "data.n_samples=60", "data.shard_size=60")

#: The exporting environment the session's library export records (fixed, so the bytes are too).
EXPORT22_SOFTWARE = {"acopfbench": "test", "commit": "test"}


@pytest.fixture(scope="session")
def export22(tmp_path_factory):
    """(dataset, network, cache folder, exported folder, export record) of the session's dataset."""
    from types import SimpleNamespace

    from acopfbench.data.dataset import build_dataset
    from acopfbench.data.export import ExportSettings, export_dataset
    from acopfbench.data.spec import DatasetSpec
    from acopfbench.grid.cases import load_case
    root = tmp_path_factory.mktemp("export22")
    net = load_case("22")
    # labelled once per session in the shared cache (the other xdist worker reads it there)
    ds = build_dataset(DatasetSpec(net=net, n_samples=60, shard_size=60), cache_dir=shared_cache(tmp_path_factory),
                       n_jobs=1, progress=False)
    folder = root / "ds"
    info = export_dataset(ds, net, folder, ExportSettings(), EXPORT22_SOFTWARE)
    return SimpleNamespace(ds=ds, net=net, cache=shared_cache(tmp_path_factory), folder=folder, info=info)


# ------------------------------------------------------------------------------------------------
# method plugins without pip: a package and its distribution metadata (METADATA, entry_points.txt)
# on a folder that goes on sys.path / PYTHONPATH, which importlib.metadata reads as an installed
# distribution (the slow test of tests/test_example_plugin.py installs the example with pip instead)
# ------------------------------------------------------------------------------------------------

EXAMPLE_PLUGIN = REPO / "examples" / "acopfbench-nn"
BROKEN_PLUGIN = REPO / "tests" / "plugins" / "acopfbench_broken"


def fake_install(root: Path, dist: str, version: str, package: Path, entry_points: dict[str, str]) -> Path:
    """Make ``root`` hold ``package`` (a copy) and the metadata of distribution ``dist`` ``version``
    registering ``entry_points`` (method name -> ``module:Class``) in ``acopfbench.methods``."""
    import shutil
    root.mkdir(parents=True, exist_ok=True)
    dest = root / package.name
    if not dest.exists():
        shutil.copytree(package, dest, ignore=shutil.ignore_patterns("__pycache__"))
    info = root / f"{dist.replace('-', '_')}-{version}.dist-info"
    info.mkdir(exist_ok=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: {version}\n")
    lines = "".join(f"{k} = {v}\n" for k, v in entry_points.items())
    (info / "entry_points.txt").write_text(f"[acopfbench.methods]\n{lines}")
    return root


@pytest.fixture(scope="session")
def broken_plugin(tmp_path_factory) -> Path:
    """A folder holding the test plugin ``acopfbench-broken`` 0.3.0 (tests/plugins/acopfbench_broken)."""
    import ast
    src = (BROKEN_PLUGIN / "__init__.py").read_text()
    eps = ast.literal_eval(src.split("ENTRY_POINTS = ", 1)[1].strip())  # read, not imported
    return fake_install(tmp_path_factory.getbasetemp() / "plugin-broken", "acopfbench-broken", "0.3.0", BROKEN_PLUGIN,
                        {k: f"acopfbench_broken:{v}" for k, v in eps.items()})


@pytest.fixture(scope="session")
def nn_plugin(tmp_path_factory) -> Path:
    """A folder holding the example plugin ``acopfbench-nn`` 0.1.0 (examples/acopfbench-nn)."""
    return fake_install(tmp_path_factory.getbasetemp() / "plugin-nn", "acopfbench-nn", "0.1.0",
                        EXAMPLE_PLUGIN / "acopfbench_nn", {"knn": "acopfbench_nn.method:NearestNeighbour"})


@pytest.fixture
def fresh_signals(monkeypatch):
    """acopfbench's signal state as in a new process, and the test process's handlers restored."""
    from acopfbench.core import progress
    monkeypatch.setattr(progress, "_SIGNAL_RECEIVED", [])
    monkeypatch.setattr(progress, "_DEFER", {"depth": 0, "raised": False})
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    yield
    for s, h in saved.items():
        signal.signal(s, h)
