"""Form factor rows in blocks on a Dask cluster (``dask.distributed``).

The heavy part of every matrix method is embarrassingly parallel by rows: row
i of F depends only on sender i and the geometry. So the rows are cut into
blocks, each block is one task, and each task returns its rows in CSR form
(``indptr``, ``indices``, ``data``), which the client appends in row order to
one :class:`.sparse.CSRBuilder`; no dense block ever reaches the client, and a
block that arrives early waits only until the blocks before it are in.

- The patches' geometry goes to the workers once (``client.scatter`` with
  ``broadcast=True``), not pickled into every task. Each worker process builds
  its row engine (the hemicube's packed receivers, the ray-cast's Embree scene,
  the exact method's pair lists) once per job and keeps it in a small cache
  keyed by the scattered data's key and the method's parameters.
- A task computes its rows with exactly the code a single process runs
  (:class:`.hemicube.HemicubeRows`, :class:`.raycast.RaycastRows`,
  :mod:`.exact`), and every row depends on its sender only (the sampled
  methods seed per row or per pair), so the matrix is bit for bit the one of a
  single-process run, whatever the partition, the worker count or a retry.
- A worker that dies costs its tasks a re-run elsewhere (the scheduler
  reschedules them; ``retries`` covers errors raised in a task). A cluster that
  cannot be reached, or is lost mid-run, is one :class:`ClusterError` line.

Nothing here is imported unless a cluster is asked for (``cluster=`` in
:func:`radiosity.formfactors.form_factors`, ``Settings(cluster=...)``, or
``--workers`` / ``--scheduler`` on the command line), and it is the only
module that imports Dask.
"""

from __future__ import annotations

import logging
import numbers
import os
import pickle
from collections import OrderedDict
from contextlib import contextmanager

import numpy as np

from ..errors import RadiosityError
from ..jit import set_threads
from .sparse import CSRBuilder

__all__ = ["ClusterError", "connect", "distributed_form_factors", "DISTRIBUTED_METHODS",
           "CONNECT_TIMEOUT_S"]

#: Methods whose rows run on the cluster.
DISTRIBUTED_METHODS = ("hemicube", "raycast", "exact")
#: Seconds to wait for a scheduler (and for its first worker) before giving up.
CONNECT_TIMEOUT_S = 10
#: Task retries after an error raised in the task (a dead worker is rescheduled anyway).
RETRIES = 3
_HEMICUBE_CHUNK = 256        # rows per dense chunk inside a task, as HemicubeRows.matrix
_RAY_CHUNK = 1 << 20         # rays per chunk inside a task, as raycast_form_factors


class ClusterError(RadiosityError):
    """A Dask cluster that cannot be reached, or was lost during a run (one line)."""


def _dask():
    try:
        import distributed
    except ImportError:
        raise RadiosityError("a cluster (--workers, --scheduler, Settings(cluster=...)) needs "
                             "Dask: pip install 'radiosity[dask]'") from None
    return distributed


def local_threads(n_workers: int) -> int:
    """Numba threads per worker of a local cluster: the cores shared out, at least 1."""
    return max(1, (os.cpu_count() or 1) // max(1, int(n_workers)))


@contextmanager
def connect(cluster):
    """A ``distributed.Client`` for ``cluster``, closed afterwards if made here.

    Parameters
    ----------
    cluster : int or str or distributed.Client or cluster object
        A whole number N: a ``LocalCluster`` of N worker processes on this
        machine, one task thread each, started now and stopped on exit (each
        worker's numba kernels get ``cores / N`` threads; the client carries
        that number as ``radiosity_threads``). A string: the address
        of a running scheduler (``tcp://HOST:PORT``). A Client: used as it is,
        and left open. An object with ``scheduler_address`` (a ``LocalCluster``,
        a ``dask_jobqueue`` cluster ...): a Client to it, closed on exit.

    Raises
    ------
    ClusterError
        The scheduler cannot be reached within :data:`CONNECT_TIMEOUT_S`, or
        has no worker by then.
    """
    distributed = _dask()
    if isinstance(cluster, distributed.Client):
        yield cluster
        return
    local = threads = None
    if isinstance(cluster, numbers.Integral) and not isinstance(cluster, bool):
        where = f"a local cluster of {int(cluster)} workers"
        try:
            local = distributed.LocalCluster(
                n_workers=int(cluster), threads_per_worker=1, processes=True,
                dashboard_address=None, silence_logs=logging.ERROR)
        except Exception as e:   # noqa: BLE001 - ports, processes, memory: one line whatever
            raise ClusterError(f"cannot start {where} ({_reason(e)})") from None
        # each worker's numba kernels get their share of the cores, not all of them
        threads = local_threads(int(cluster))
        target = local
    else:
        target = getattr(cluster, "scheduler_address", cluster)
        where = f"the Dask scheduler at {target}"
    try:
        client = distributed.Client(target, timeout=f"{CONNECT_TIMEOUT_S}s",
                                    set_as_default=False)
        client.radiosity_threads = threads
    except (OSError, TimeoutError) as e:
        if local is not None:
            local.close()
        raise ClusterError(f"cannot reach {where} ({_reason(e)})") from None
    try:
        try:
            client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError):
            raise ClusterError(f"{where} has no workers (none joined within "
                               f"{CONNECT_TIMEOUT_S} s)") from None
        yield client
    finally:
        client.close()
        if local is not None:
            local.close()


def _reason(e: BaseException) -> str:
    text = " ".join(str(e).split())
    return text if text else type(e).__name__


# --------------------------------------------------------------------------- worker side

class _Geometry:
    """The patches as the row engines read them (a Mesh's arrays, nothing else)."""

    def __init__(self, arrays: dict):
        self.vertices = arrays["vertices"]
        self.patches = arrays["patches"]
        self.patch_normal = arrays["patch_normal"]
        self.patch_centroid = arrays["patch_centroid"]
        self.n_patches = len(self.patches)


def _arrays(mesh, transmission=None) -> dict:
    out = {k: np.ascontiguousarray(getattr(mesh, k))
           for k in ("vertices", "patches", "patch_normal", "patch_centroid")}
    # glass rides with the geometry: the engines read it as the single-process methods do
    out["transmission"] = None if transmission is None else np.asarray(transmission)
    return out


# One worker process, one cache: a job's engine is built by its first task there.
_ENGINES: OrderedDict = OrderedDict()
_KEEP = 2


def _engine(key, arrays, method: str, params: tuple):
    ident = (key, method, params)
    eng = _ENGINES.get(ident)
    if eng is None:
        geom, trans = _Geometry(arrays), arrays.get("transmission")
        if method == "hemicube":
            from .hemicube import HemicubeRows
            eng = HemicubeRows(geom, params[0], transmission=trans)
        elif method == "raycast":
            from .raycast import RaycastRows
            eng = RaycastRows(geom, params[0], seed=params[1], transmission=trans)
        else:
            from .exact import ExactRows
            eng = ExactRows(geom, seed=params[0], transmission=trans)
        _ENGINES[ident] = eng
        while len(_ENGINES) > _KEEP:
            _ENGINES.popitem(last=False)
    else:
        _ENGINES.move_to_end(ident)
    return eng


def _row_block(arrays, key, method, params, start, stop, threads=None):
    """Rows ``start:stop`` of F: ``(indptr, indices, data)`` of that block, CSR float32."""
    set_threads(threads)
    eng = _engine(key, arrays, method, params)
    if method == "exact":
        return eng.block(start, stop)
    chunk = _HEMICUBE_CHUNK if method == "hemicube" else max(1, _RAY_CHUNK // len(eng.dff))
    out = CSRBuilder((stop - start, eng.shape[1]))
    for s in range(start, stop, chunk):
        out.append(eng.rows_dense(np.arange(s, min(stop, s + chunk))))
    F = out.tocsr()
    return F.indptr, F.indices, F.data


def _visibility_block(arrays, key, params, start, stop, threads=None):
    """Visibility of the exact method's ray pairs ``start:stop`` (float64)."""
    set_threads(threads)
    return _engine(key, arrays, "exact", params).visibility(start, stop)


# --------------------------------------------------------------------------- client side

def _blocks(n: int, n_workers: int, block_rows: int | None) -> list[tuple[int, int]]:
    if block_rows is None:
        # about eight tasks a worker: a lost or slow task is a small part of the job,
        # and the progress bar moves; never so small that scheduling dominates
        block_rows = max(32, min(2048, -(-n // (8 * max(1, n_workers)))))
    return [(a, min(n, a + block_rows)) for a in range(0, n, block_rows)]


def _gather_in_order(distributed, futures, blocks, on_result, progress):
    """Hand each finished block to ``on_result(i, result)`` in block order."""
    index = {f.key: i for i, f in enumerate(futures)}
    waiting, nxt = {}, 0
    try:
        for fut in distributed.as_completed(futures, loop=futures[0].client.loop if futures else None):
            i = index[fut.key]
            waiting[i] = fut.result()
            fut.release()
            while nxt in waiting:
                on_result(nxt, waiting.pop(nxt))
                nxt += 1
            if progress is not None:
                progress(blocks[i][1] - blocks[i][0])
    except distributed.KilledWorker as e:
        # the scheduler gives up on a task that was running on several workers as they died
        raise ClusterError(f"the workers running one form factor task died too often (out of "
                           f"memory? more workers, or fewer rows per task) ({_reason(e)})"
                           ) from None
    except (distributed.client.FutureCancelledError, OSError, TimeoutError) as e:
        raise ClusterError(f"lost the Dask cluster during the form factors ({_reason(e)})"
                           ) from None
    finally:
        for f in futures:
            f.release()


def distributed_form_factors(mesh, method: str, client, *, resolution: int | None = None,
                             seed: int = 0, progress=None, block_rows: int | None = None,
                             stats: dict | None = None, transmission=None):
    """Patch-to-patch form factors of ``mesh`` computed by the workers of ``client``.

    Parameters
    ----------
    mesh : Mesh
    method : {"hemicube", "raycast", "exact"}
    client : distributed.Client
    resolution : int, optional
        Hemicube resolution (hemicube and raycast), checked as they check it.
    seed : int
        Seed of the sampled methods (raycast's rotation and jitter, exact's
        visibility rays), as in the single-process functions.
    progress : callable, optional
        Called with the rows of each block as its task finishes, anywhere on
        the cluster (exact: the rows of its unoccluded factors; its visibility rays follow).
    block_rows : int, optional
        Rows per task; default about eight tasks per worker (32..2048 rows).
    transmission : (P,) or (P, 3) array_like, optional
        Thin-pane transmission of each patch, as the single-process methods take it.
    stats : dict, optional
        Filled with ``tasks``, ``workers``, ``scattered_bytes`` (the geometry,
        sent once to each worker) and ``returned_bytes`` (all results).

    Returns
    -------
    scipy.sparse.csr_matrix, (P, P) float32
        The matrix the single-process method gives, bit for bit.
    """
    distributed = _dask()
    if method not in DISTRIBUTED_METHODS:
        raise RadiosityError(f"method {method!r} does not run on a cluster "
                             f"(choose from {', '.join(DISTRIBUTED_METHODS)})")
    n = mesh.n_patches
    arrays = _arrays(mesh, transmission)
    if method == "exact":
        params = (int(seed),)
    else:
        from .hemicube import hemicube_resolution
        params = (hemicube_resolution(resolution, n), int(seed))
    n_workers = max(1, len(client.scheduler_info().get("workers", {})))
    try:
        # a fresh key per job: a hashed one can meet its own release from the last job
        [data] = client.scatter([arrays], broadcast=True, hash=False)
    except (OSError, TimeoutError) as e:
        raise ClusterError(f"lost the Dask cluster while sending the mesh ({_reason(e)})"
                           ) from None
    blocks = _blocks(n, n_workers, block_rows)
    threads = getattr(client, "radiosity_threads", None)
    futures = [client.submit(_row_block, data, data.key, method, params, a, b, threads,
                             retries=RETRIES, pure=False) for a, b in blocks]
    returned = [0]

    if method == "exact":
        from .exact import ExactRows
        here = ExactRows(_Geometry(arrays), seed=params[0], visibility=False)
        values = np.zeros(here.nnz)

        def take(i, res):
            lo, hi = here.indptr[blocks[i][0]], here.indptr[blocks[i][1]]
            values[lo:hi] = res
            returned[0] += res.nbytes

        _gather_in_order(distributed, futures, blocks, take, progress)
        # visibility: pairs in chunks, each a task, applied to both entries of a pair
        pairs = here.ray_pairs()
        chunks = [(a, min(pairs, a + here.pairs_per_chunk))
                  for a in range(0, pairs, here.pairs_per_chunk)]
        vfut = [client.submit(_visibility_block, data, data.key, params, a, b, threads,
                              retries=RETRIES, pure=False) for a, b in chunks]

        def apply(i, vis):
            here.apply_visibility(values, chunks[i][0], chunks[i][1], vis)
            returned[0] += vis.nbytes

        _gather_in_order(distributed, vfut, [(0, 0)] * len(chunks), apply, None)
        F = here.finish(values)
        tasks = len(futures) + len(vfut)
    else:
        out = CSRBuilder((n, n))

        def take(i, res):
            out.append_sparse(*res)
            returned[0] += sum(a.nbytes for a in res)

        _gather_in_order(distributed, futures, blocks, take, progress)
        F = out.tocsr()
        tasks = len(futures)
    del data
    if stats is not None:
        stats.update(tasks=tasks, workers=n_workers, returned_bytes=returned[0],
                     scattered_bytes=len(pickle.dumps(arrays, protocol=5)))
    return F
