"""Form factors on a Dask cluster: the same matrix as one process, bit for bit.

One LocalCluster of two worker processes serves the module (starting one costs
a few seconds); the tests that start processes of their own are marked slow.
Skipped where ``distributed`` is not installed, but for the tests that check
that a run without a cluster never imports it.
"""

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from radiosity.pipeline.options import OptionsError, Settings

SMALL = dict(patches=150, resolution=16, spp=1)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _same_csr(a, b) -> None:
    assert a.shape == b.shape
    assert np.array_equal(a.indptr, b.indptr)
    assert np.array_equal(a.indices, b.indices)
    assert a.data.dtype == b.data.dtype and np.array_equal(a.data, b.data)


# ------------------------------------------------------------------ no cluster, no Dask

@pytest.mark.slow
def test_a_run_without_a_cluster_imports_no_dask():
    code = ("import sys, radiosity\n"
            "from radiosity.pipeline.runner import default_camera\n"
            "sc = radiosity.load('cornell-box')\n"
            "r = radiosity.run(sc, radiosity.Settings(patches=60, resolution=8, spp=1,"
            " camera=default_camera(sc, 16, 16)))\n"
            "assert r.image is not None\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed')))")
    env = {k: v for k, v in os.environ.items() if k != "DASK_SCHEDULER_ADDRESS"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300, env=env)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "[]"


@pytest.mark.parametrize("value", [0, -1, True, 2.5, "foo", "tcp://host", "h:99999", object()])
def test_cluster_values_that_cannot_work_are_refused_before_any_work(value):
    with pytest.raises(OptionsError, match="cluster must be"):
        Settings(cluster=value)


@pytest.mark.parametrize("value", [1, 8, "127.0.0.1:8786", "tcp://sched.example.org:8786",
                                   "tls://[::1]:8786"])
def test_cluster_values_that_can_work_are_kept(value):
    assert Settings(cluster=value).form_factors.cluster == value


def test_a_cluster_is_refused_with_hierarchical_and_matrix_free():
    with pytest.raises(OptionsError, match="hierarchical"):
        Settings(cluster=2, method="hierarchical")
    with pytest.raises(OptionsError, match="matrix_free"):
        Settings(cluster=2, matrix_free=True, solver="progressive")


@pytest.mark.parametrize("args", [["--workers", "2", "--scheduler", "tcp://127.0.0.1:8786"],
                                  ["--scheduler", "nowhere"], ["--scheduler", "8786"]])
def test_cluster_flags_that_cannot_work_are_usage_errors(tmp_path, args):
    from typer.testing import CliRunner

    from radiosity.cli.app import app
    r = CliRunner().invoke(app, ["viewfactors", "cornell-box", "-o", str(tmp_path / "v.json"),
                                 *args])
    assert r.exit_code == 2
    assert list(tmp_path.iterdir()) == []


def test_csr_pieces_appended_in_order_give_the_matrix_of_their_rows():
    import scipy.sparse as sp

    from radiosity.formfactors.sparse import CSRBuilder
    rng = np.random.default_rng(1)
    dense = rng.random((9, 7)) * (rng.random((9, 7)) < 0.4)
    out = CSRBuilder((9, 7), capacity=2)
    for a, b in [(0, 4), (4, 4), (4, 9)]:
        piece = sp.csr_matrix(dense[a:b].astype(np.float32))
        out.append_sparse(piece.indptr, piece.indices, piece.data)
    assert np.array_equal(out.tocsr().toarray(), dense.astype(np.float32))


# ------------------------------------------------------------------ on a cluster

@pytest.fixture(scope="module")
def client():
    pytest.importorskip("distributed")
    from radiosity.formfactors.distributed import connect
    with connect(2) as c:
        yield c


@pytest.fixture(scope="module")
def mesh(cornell_scene):
    from radiosity.meshing import mesh_scene
    return mesh_scene(cornell_scene, patches=150)


@pytest.mark.parametrize("method", ["hemicube", "raycast", "exact"])
def test_rows_on_two_workers_are_the_single_process_matrix_bit_for_bit(client, mesh, method):
    from radiosity.formfactors import form_factors
    from radiosity.formfactors.distributed import distributed_form_factors
    alone = form_factors(mesh, method, resolution=16)
    done = []
    stats = {}
    F = distributed_form_factors(mesh, method, client, resolution=16, block_rows=13,
                                 progress=done.append, stats=stats)
    _same_csr(F, alone)
    assert sum(done) == mesh.n_patches        # every row counted once, as its task finished
    assert stats["tasks"] >= -(-mesh.n_patches // 13) and stats["workers"] == 2


@pytest.mark.parametrize("method", ["hemicube", "raycast", "exact"])
def test_rows_through_glass_on_two_workers_are_the_single_process_matrix(client, mesh, method):
    from radiosity.formfactors import form_factors
    # the tall block's faces as panes passing half the light
    names = list(mesh.surface_names)
    pane = np.isin(mesh.patch_surface, [k for k, n in enumerate(names) if "tall" in n])
    assert pane.any()
    t = np.where(pane, 0.5, 0.0)
    alone = form_factors(mesh, method, resolution=16, transmission=t)
    _same_csr(form_factors(mesh, method, resolution=16, transmission=t, cluster=client), alone)


def test_the_sampled_method_does_not_depend_on_the_partition(client, mesh):
    from radiosity.formfactors.distributed import distributed_form_factors
    a = distributed_form_factors(mesh, "raycast", client, resolution=16, block_rows=7)
    b = distributed_form_factors(mesh, "raycast", client, resolution=16, block_rows=64)
    _same_csr(a, b)


def test_a_run_with_a_client_gives_the_single_process_radiosity_and_image(client):
    import radiosity
    from radiosity.pipeline.runner import default_camera
    sc = radiosity.load("cornell-box")
    cam = default_camera(sc, 24, 24)
    alone = radiosity.run(sc, Settings(**SMALL, camera=cam))
    there = radiosity.run(sc, Settings(**SMALL, camera=cam, cluster=client))
    _same_csr(there.form_factors, alone.form_factors)
    assert np.array_equal(there.patch_radiosity, alone.patch_radiosity)
    assert np.array_equal(there.image, alone.image)
    assert not client.status == "closed"           # a Client handed in is left open


def test_a_scheduler_address_reaches_the_same_cluster(client, mesh):
    from radiosity.formfactors import form_factors
    F = form_factors(mesh, "hemicube", resolution=16, cluster=client.scheduler.address)
    _same_csr(F, form_factors(mesh, "hemicube", resolution=16))


def test_an_unreachable_scheduler_is_one_cluster_error(monkeypatch):
    pytest.importorskip("distributed")
    from radiosity.formfactors import distributed as dist
    monkeypatch.setattr(dist, "CONNECT_TIMEOUT_S", 1)
    address = f"tcp://127.0.0.1:{_free_port()}"
    with pytest.raises(dist.ClusterError, match="cannot reach the Dask scheduler") as e:
        with dist.connect(address):
            pass
    assert "\n" not in str(e.value)


JOBS = """
[defaults]
patches = 60
resolution = 8
spp = 1
width = 16
height = 16

[[job]]
name = "gs"
scene = "cornell-box"

[[job]]
name = "progressive"
scene = "cornell-box"
solver = "progressive"
"""


@pytest.mark.parametrize("text, match", [
    ("[[job]]\nscene = 'cornell-box'\nspp = 0\n", "job 'job-1': spp"),
    ("[[job]]\nname = 'a/b'\nscene = 'cornell-box'\n", "plain folder name"),
    ("[[job]]\nname = 'a'\nscene = 'cornell-box'\n[[job]]\nname = 'a'\nscene = 'x'\n",
     "used twice"),
    ("[[job]]\npatches = 10\n", "needs scene"),
    ("[defaults]\npatches = 10\n", "no jobs"),
    ("[[job]\n", "not valid TOML"),
])
def test_a_jobs_file_that_cannot_run_is_refused_whole(tmp_path, text, match):
    from radiosity.studies.batch import read_jobs
    (tmp_path / "jobs.toml").write_text(text)
    with pytest.raises(OptionsError, match=match):
        read_jobs(tmp_path / "jobs.toml")


@pytest.mark.slow
def test_a_batch_on_the_cluster_writes_what_it_writes_alone(client, tmp_path):
    from radiosity.studies.batch import read_jobs, run_batch
    (tmp_path / "jobs.toml").write_text(JOBS)
    jobs = read_jobs(tmp_path / "jobs.toml")
    alone = run_batch(jobs, tmp_path / "alone")
    there = run_batch(jobs, tmp_path / "there", cluster=client)
    assert [p.name for p in there] == ["gs", "progressive"]
    for a, b in zip(alone, there):
        assert (a / "image.png").read_bytes() == (b / "image.png").read_bytes()
        sa, sb = (json.loads((p / "stats.json").read_text()) for p in (a, b))
        assert sa["surfaces"] == sb["surfaces"] and sa["iterations"] == sb["iterations"]


@pytest.mark.slow
def test_a_worker_killed_after_the_first_task_leaves_the_matrix_unchanged(client, mesh):
    """Kept last of the module's cluster tests: the nanny restarts the worker it loses."""
    from radiosity.formfactors import form_factors
    from radiosity.formfactors.distributed import distributed_form_factors
    before = client.run(os.getpid)
    victim = sorted(before.values())[-1]
    killed = []

    def kill_after_the_first_task(rows):
        if not killed:
            os.kill(victim, signal.SIGKILL)
            killed.append(victim)

    # enough tasks of enough work that some are queued or running on the victim
    F = distributed_form_factors(mesh, "hemicube", client, resolution=64, block_rows=3,
                                 progress=kill_after_the_first_task)
    assert killed
    _same_csr(F, form_factors(mesh, "hemicube", resolution=64))
    client.wait_for_workers(2, timeout=60)
    assert victim not in client.run(os.getpid).values()


# ------------------------------------------------------------------ separate processes

@pytest.mark.slow
@pytest.mark.cli
def test_viewfactors_on_two_local_workers_writes_the_single_process_matrix(tmp_path):
    pytest.importorskip("distributed")
    base = [sys.executable, "-m", "radiosity", "viewfactors", "cornell-box", "--patches", "150",
            "--resolution", "16", "--quiet", "-o"]
    one = subprocess.run([*base, tmp_path / "one.json"], capture_output=True, text=True,
                         timeout=300)
    two = subprocess.run([*base, tmp_path / "two.json", "--workers", "2"], capture_output=True,
                         text=True, timeout=300)
    assert one.returncode == 0 and two.returncode == 0, two.stderr
    assert json.loads((tmp_path / "one.json").read_text()) == \
        json.loads((tmp_path / "two.json").read_text())


@pytest.mark.slow
def test_a_cluster_started_by_the_dask_command_gives_the_same_matrix(mesh):
    pytest.importorskip("distributed")
    dask = shutil.which("dask", path=os.path.dirname(sys.executable)) or shutil.which("dask")
    if dask is None:
        pytest.skip("the dask command is not installed")
    from radiosity.formfactors import form_factors
    address = f"tcp://127.0.0.1:{_free_port()}"
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port",
                               address.rsplit(":", 1)[1], "--no-dashboard"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        procs.append(subprocess.Popen([dask, "worker", address, "--nthreads", "1",
                                       "--no-dashboard"],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        deadline = time.monotonic() + 60
        while True:
            try:
                F = form_factors(mesh, "raycast", resolution=16, cluster=address)
                break
            except Exception:       # the scheduler may still be starting
                if time.monotonic() > deadline:
                    raise
                time.sleep(1)
        _same_csr(F, form_factors(mesh, "raycast", resolution=16))
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            p.wait(timeout=30)
