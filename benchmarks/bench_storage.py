"""Form factor storage: a one-bit-per-entry zero mask against CSR, dense and half storage.

    python benchmarks/bench_storage.py [--patches 500 1000 2000 4000] [--resolution 128]

The lecture's idea: keep one bit per form factor saying whether it is zero, and
store only the nonzero float32 values, in row-major order. For an n x n matrix
with nnz nonzeros (density rho = nnz / n^2):

    bitmask      n^2 / 8 + 4 nnz                (+ 4 (n + 1) for row offsets, optional)
    CSR float32  8 nnz + 4 (n + 1)              (int32 column indices + float32 values + indptr)
    dense        4 n^2

so the bitmask beats CSR when n^2/8 + 4 nnz < 8 nnz + 4 (n + 1), i.e. when

    rho > 1/32 - (n + 1) / n^2                  (about 3.1 %; exactly 1/32 with row offsets)

and beats dense while rho < 31/32; CSR beats dense while rho < 1/2 - (n + 1)/n^2.
Reciprocity A_i F_ij = A_j F_ji halves any of them: store i < j only, plus the
n areas, and derive F_ji = F_ij A_i / A_j (exact only for a reciprocal matrix;
the hemicube's is not, see the "recip. err" column).

Scenes: the Cornell box at several patch counts (a closed room: most patches see
most others), once more with the exact method (whose pattern holds every facing,
unoccluded pair, where the hemicube misses small far patches), and two sparse
scenes built here: a grid of closed rooms and a
long corridor with baffles. The bitmask matrix is checked against CSR: the
rebuilt CSR arrays are identical, and the matrix-vector products are equal
bit for bit (same summation order).
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np
import scipy.sparse as sp

from radiosity.formfactors import hemicube_form_factors
from radiosity.formfactors.reciprocity import reciprocity_error
from radiosity.io import load_scene
from radiosity.meshing import mesh_scene
from radiosity.scene import Material, Scene, Surface

try:  # the reference method (optional): its pattern has every facing, visible pair
    from radiosity.formfactors.exact import exact_form_factors
except Exception:  # pragma: no cover - depends on the checkout
    exact_form_factors = None


class BitmaskMatrix:
    """An (n, m) matrix as a packed row-major bit mask of its nonzeros plus their float32 values.

    ``bits`` is ``np.packbits`` of the flattened boolean pattern (ceil(n m / 8)
    bytes); ``values`` holds the nonzero entries in row-major order. Row access
    needs the popcount of the bits before the row; :meth:`row_offsets` computes
    it (4 (n + 1) bytes if kept).
    """

    CHUNK = 1024              # rows unpacked at a time (multiple of 8)

    def __init__(self, bits: np.ndarray, values: np.ndarray, shape):
        self.bits = bits
        self.values = values
        self.shape = tuple(shape)

    @classmethod
    def from_csr(cls, F) -> "BitmaskMatrix":
        F = sp.csr_matrix(F)
        F.sum_duplicates()                 # also sorts the indices
        F.eliminate_zeros()
        n, m = F.shape
        parts = []
        for r0 in range(0, n, cls.CHUNK):
            r1 = min(n, r0 + cls.CHUNK)
            mask = np.zeros((r1 - r0, m), dtype=bool)
            sub = F[r0:r1]
            mask[np.repeat(np.arange(r1 - r0), np.diff(sub.indptr)), sub.indices] = True
            # CHUNK * m bits is a whole number of bytes, so the packed chunks concatenate
            parts.append(np.packbits(mask.ravel()))
        bits = np.concatenate(parts) if parts else np.zeros(0, np.uint8)
        return cls(bits, F.data.astype(np.float32, copy=True), (n, m))

    @property
    def nbytes(self) -> int:
        return self.bits.nbytes + self.values.nbytes

    def _mask_rows(self, r0: int, r1: int) -> np.ndarray:
        m = self.shape[1]
        start, stop = r0 * m, r1 * m
        b0, b1 = start // 8, -(-stop // 8)
        flat = np.unpackbits(self.bits[b0:b1])[start - 8 * b0: stop - 8 * b0]
        return flat.reshape(r1 - r0, m).astype(bool)

    def row_offsets(self) -> np.ndarray:
        n = self.shape[0]
        counts = np.concatenate([self._mask_rows(r0, min(n, r0 + self.CHUNK)).sum(axis=1)
                                 for r0 in range(0, n, self.CHUNK)]) if n else np.zeros(0)
        out = np.zeros(n + 1, np.int64)
        np.cumsum(counts, out=out[1:])
        return out

    def matvec(self, x: np.ndarray) -> np.ndarray:
        """y = M x, summing each row's products in column order (as scipy's CSR does)."""
        n, m = self.shape
        x = np.asarray(x)
        dtype = np.result_type(self.values.dtype, x.dtype)
        y = np.zeros(n, dtype=dtype)
        pos = 0
        for r0 in range(0, n, self.CHUNK):
            r1 = min(n, r0 + self.CHUNK)
            r, c = np.nonzero(self._mask_rows(r0, r1))
            vals = self.values[pos:pos + len(c)].astype(dtype)
            pos += len(c)
            y[r0:r1] = np.bincount(r, weights=vals * x[c], minlength=r1 - r0)
        return y

    def tocsr(self) -> sp.csr_matrix:
        n, m = self.shape
        indices, counts = [], []
        for r0 in range(0, n, self.CHUNK):
            r1 = min(n, r0 + self.CHUNK)
            r, c = np.nonzero(self._mask_rows(r0, r1))
            indices.append(c.astype(np.int32))
            counts.append(np.bincount(r, minlength=r1 - r0))
        indptr = np.zeros(n + 1, np.int32)
        np.cumsum(np.concatenate(counts), out=indptr[1:])
        return sp.csr_matrix((self.values.copy(), np.concatenate(indices), indptr), shape=(n, m))


# --------------------------------------------------------------------------
# sparse test scenes
# --------------------------------------------------------------------------

_CUBE_FACES = [[0, 1, 2, 3], [4, 7, 6, 5], [0, 4, 5, 1], [3, 2, 6, 7], [0, 3, 7, 4], [1, 5, 6, 2]]


def _room(origin):
    """A closed unit cube, faces pointing inwards."""
    c = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                  [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float) + origin
    return [c[f] for f in _CUBE_FACES]


def rooms_scene(k: int) -> Scene:
    """k x k closed rooms on a grid, 0.5 apart: a patch sees only its own room."""
    polys = []
    for a in range(k):
        for b in range(k):
            polys += _room(np.array([1.5 * a, 1.5 * b, 0.0]))
    return Scene([Surface.from_polygons(f"w{i}", "m", [p]) for i, p in enumerate(polys)],
                 {"m": Material("m")})


def corridor_scene(length: float = 24.0, spacing: float = 2.0, cover: float = 0.7) -> Scene:
    """A closed 1 x 1 corridor along x with baffles every ``spacing``.

    Baffles alternately rise from the floor and hang from the ceiling, covering
    ``cover`` of the height; each is a thin plate (two faces 0.02 apart, facing
    away from each other), so a patch sees only a few bays.
    """
    L = length
    polys = [
        np.array([[0, 0, 0], [L, 0, 0], [L, 1, 0], [0, 1, 0]], float),     # floor, +z
        np.array([[0, 0, 1], [0, 1, 1], [L, 1, 1], [L, 0, 1]], float),     # ceiling, -z
        np.array([[0, 0, 0], [0, 0, 1], [L, 0, 1], [L, 0, 0]], float),     # y = 0 wall, +y
        np.array([[0, 1, 0], [L, 1, 0], [L, 1, 1], [0, 1, 1]], float),     # y = 1 wall, -y
        np.array([[0, 0, 0], [0, 1, 0], [0, 1, 1], [0, 0, 1]], float),     # x = 0 end, +x
        np.array([[L, 0, 0], [L, 0, 1], [L, 1, 1], [L, 1, 0]], float),     # x = L end, -x
    ]
    t = 0.01
    for k, x in enumerate(np.arange(spacing, L - 1e-9, spacing)):
        z0, z1 = (0.0, cover) if k % 2 == 0 else (1.0 - cover, 1.0)
        # face toward -x (normal -x) at x - t, face toward +x at x + t
        polys.append(np.array([[x - t, 0, z0], [x - t, 0, z1], [x - t, 1, z1], [x - t, 1, z0]]))
        polys.append(np.array([[x + t, 0, z0], [x + t, 1, z0], [x + t, 1, z1], [x + t, 0, z1]]))
    return Scene([Surface.from_polygons(f"p{i}", "m", [p]) for i, p in enumerate(polys)],
                 {"m": Material("m")})


# --------------------------------------------------------------------------
# measurement
# --------------------------------------------------------------------------

def sizes(F, areas):
    """Bytes of every storage method for the float32 CSR matrix F."""
    n = F.shape[0]
    nnz = F.nnz
    U = sp.triu(F, k=1).tocsr()
    nnz_u = U.nnz
    # entries whose mirror is zero: F_ij > 0 but F_ji = 0 (aliasing); "upper" storage loses
    # the lower ones and invents the upper ones' mirrors
    pattern = (F != 0).astype(np.int8)
    one_sided = int(((pattern - pattern.T) != 0).sum())
    tri_bits = n * (n - 1) // 2
    return dict(
        n=n, nnz=nnz, density=nnz / n ** 2,
        dense=4 * n * n,
        csr=F.data.nbytes + F.indices.nbytes + F.indptr.nbytes,
        csr_formula=8 * nnz + 4 * (n + 1),
        bitmask=-(-n * n // 8) + 4 * nnz,
        half_dense=4 * tri_bits + 4 * n,
        half_csr=8 * nnz_u + 4 * (n + 1) + 4 * n,
        half_bitmask=-(-tri_bits // 8) + 4 * nnz_u + 4 * n,
        nnz_upper=nnz_u, one_sided=one_sided,
        recip=reciprocity_error(F, areas),
        break_even=1 / 32 - (n + 1) / n ** 2,
    )


def _best_of(fn, repeats=5):
    """Fastest of a few runs (the machine may be shared) and the result."""
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def verify(F):
    """Build the bitmask matrix from F and check it against F; returns (BitmaskMatrix, timings)."""
    t = time.perf_counter()
    B = BitmaskMatrix.from_csr(F)
    t_build = time.perf_counter() - t
    assert B.nbytes == -(-F.shape[0] * F.shape[1] // 8) + 4 * F.nnz
    back = B.tocsr()
    assert np.array_equal(back.indptr, F.indptr), "indptr differs"
    assert np.array_equal(back.indices, F.indices), "indices differ"
    assert np.array_equal(back.data, F.data), "values differ"
    assert np.array_equal(B.row_offsets(), F.indptr)
    x = np.random.default_rng(0).random(F.shape[1])
    t_csr, y_csr = _best_of(lambda: F @ x)
    t_bit, y_bit = _best_of(lambda: B.matvec(x))
    exact = bool(np.array_equal(y_csr, y_bit))
    if not exact:
        diff = np.abs(y_csr - y_bit).max() / np.abs(y_csr).max()
        assert diff < 1e-12, f"matvec differs by {diff:.2e}"
    return B, dict(build=t_build, mv_csr=t_csr, mv_bit=t_bit, exact=exact)


def kb(b):
    return f"{b / 1024:,.0f}"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--patches", type=int, nargs="+", default=[500, 1000, 2000, 4000])
    ap.add_argument("--resolution", type=int, default=128)
    ap.add_argument("--sparse-patches", type=int, default=2000)
    ap.add_argument("--exact-patches", type=int, default=500,
                    help="Cornell box size for one exact-method row (0: none)")
    args = ap.parse_args()

    warm = mesh_scene(rooms_scene(1), max_edge=1.0)
    hemicube_form_factors(warm, 16)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, numpy {np.__version__}; hemicube res "
          f"{args.resolution}\n")

    cornell = load_scene("cornell-box")
    cases = [("Cornell box", cornell, n, "hemicube") for n in args.patches]
    if exact_form_factors is not None and args.exact_patches > 0:
        cases.append(("Cornell box", cornell, args.exact_patches, "exact"))
    cases.append(("8 x 8 closed rooms", rooms_scene(8), args.sparse_patches, "hemicube"))
    cases.append(("corridor 24 x 1 x 1, 11 baffles", corridor_scene(), args.sparse_patches,
                  "hemicube"))

    results = []
    for name, scene, n, method in cases:
        # every polygon is at least one patch; asking mesh_scene for fewer patches than
        # polygons never terminates (its search for the edge length cannot reach the target)
        n = max(n, 2 * sum(s.n_faces for s in scene.surfaces))
        mesh = mesh_scene(scene, patches=n)
        t = time.perf_counter()
        if method == "exact":
            F = exact_form_factors(mesh)
        else:
            F = hemicube_form_factors(mesh, args.resolution)
        t_ff = time.perf_counter() - t
        name = f"{name} ({method})"
        F.sort_indices()
        s = sizes(F, mesh.patch_area)
        _, tv = verify(F)
        results.append((name, s, tv, t_ff))

    header = ["scene", "n", "nnz", "density", "dense KiB", "CSR KiB", "bitmask KiB",
              "half dense KiB", "half CSR KiB", "half bitmask KiB", "best", "break-even density"]
    print("### Bytes per storage method (KiB = 1024 B)\n")
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for name, s, tv, t_ff in results:
        full = {"dense": s["dense"], "CSR": s["csr"], "bitmask": s["bitmask"]}
        best = min(full, key=full.get)
        assert s["csr"] == s["csr_formula"], (s["csr"], s["csr_formula"])
        row = [name, s["n"], f"{s['nnz']:,}", f"{100 * s['density']:.1f}%", kb(s["dense"]),
               kb(s["csr"]), kb(s["bitmask"]), kb(s["half_dense"]), kb(s["half_csr"]),
               kb(s["half_bitmask"]), best, f"{100 * s['break_even']:.2f}%"]
        print("| " + " | ".join(str(c) for c in row) + " |")
    print()
    print("### Ratios, reciprocity and checks\n")
    header = ["scene", "n", "CSR / bitmask", "dense / bitmask", "recip. err", "one-sided entries",
              "bitmask == CSR", "form factors s", "matvec CSR ms", "matvec bitmask ms"]
    print("Timings: form factors once; matrix-vector products the best of 5 (numpy unpacking "
          "for the bitmask).\n")
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for name, s, tv, t_ff in results:
        row = [name, s["n"], f"{s['csr'] / s['bitmask']:.2f}", f"{s['dense'] / s['bitmask']:.2f}",
               f"{s['recip']:.1e}", f"{s['one_sided']:,} ({100 * s['one_sided'] / s['nnz']:.2f}%)",
               "bit-exact" if tv["exact"] else "to 1e-12", f"{t_ff:.1f}",
               f"{1e3 * tv['mv_csr']:.2f}", f"{1e3 * tv['mv_bit']:.1f}"]
        print("| " + " | ".join(str(c) for c in row) + " |")
    print()
    print("Break-even (bitmask n^2/8 + 4 nnz = CSR 8 nnz + 4(n+1)): rho* = 1/32 - (n+1)/n^2; "
          "bitmask < dense while rho < 31/32; CSR < dense while rho < 1/2 - (n+1)/n^2. "
          "With int64 indices (scipy's choice above 2^31 nonzeros) CSR costs 12 nnz + 8(n+1) "
          "and rho* = 1/64 - (n+1)/n^2.")


if __name__ == "__main__":
    main()
