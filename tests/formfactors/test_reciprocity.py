import numpy as np
import pytest
import scipy.sparse as sp

from radiosity.formfactors import hemicube_form_factors
from radiosity.formfactors.reciprocity import closure_error, make_reciprocal, reciprocity_error
from radiosity.meshing import mesh_scene
from radiosity.scene import Material, Scene, Surface


def _box(w=1.0, d=2.0, h=0.5):
    c = np.array([[0, 0, 0], [w, 0, 0], [w, d, 0], [0, d, 0],
                  [0, 0, h], [w, 0, h], [w, d, h], [0, d, h]], float)
    faces = [[0, 1, 2, 3], [4, 7, 6, 5], [0, 4, 5, 1], [3, 2, 6, 7], [0, 3, 7, 4], [1, 5, 6, 2]]
    return Scene([Surface.from_polygons(f"f{k}", "m", [c[f]]) for k, f in enumerate(faces)],
                 {"m": Material("m")})


@pytest.fixture(scope="module")
def box():
    mesh = mesh_scene(_box(), max_edge=0.3)
    return mesh, hemicube_form_factors(mesh, 64)


def test_measures_detect_asymmetry_and_leaks():
    a = np.array([1.0, 2.0])
    good = np.array([[0.0, 1.0], [0.5, 0.5]])       # 1*1 = 2*0.5, rows sum to 1
    assert reciprocity_error(good, a) == pytest.approx(0.0, abs=1e-15)
    assert closure_error(good) == pytest.approx(0.0, abs=1e-15)
    bad = np.array([[0.0, 0.9], [0.5, 0.5]])
    assert reciprocity_error(bad, a) > 0.04
    assert closure_error(bad) == pytest.approx(0.1)


@pytest.mark.parametrize("mode", ["average", "upper"])
def test_make_reciprocal(box, mode):
    mesh, F = box
    before = reciprocity_error(F, mesh.patch_area)
    assert before > 1e-4                      # the hemicube alone is not reciprocal
    G = make_reciprocal(F, mesh.patch_area, mode)
    assert isinstance(G, sp.csr_matrix) and G.dtype == np.float32
    assert reciprocity_error(G, mesh.patch_area) < 1e-6
    # in a closed box the rows still sum to nearly 1
    assert closure_error(G) < 0.1
    assert closure_error(F) < 1e-5


def test_upper_keeps_the_upper_half(box):
    mesh, F = box
    G = make_reciprocal(F, mesh.patch_area, "upper")
    Fd, Gd = F.toarray(), G.toarray()
    iu = np.triu_indices(mesh.n_patches, 1)
    np.testing.assert_allclose(Gd[iu], Fd[iu], rtol=1e-5, atol=1e-9)
