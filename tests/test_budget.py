"""The memory estimate: calibrated on measured form factor matrices, checked before the work."""

import resource

import pytest

from radiosity.pipeline import budget
from radiosity.pipeline.budget import OutOfMemory, check_memory, estimate, form_factor_nonzeros

# measured on the Cornell box (patches, hemicube resolution, nonzeros per row); see budget.py
MEASURED = [(301, 256, 0.454 * 301), (992, 256, 0.436 * 992), (3016, 128, 3592677 / 3016),
            (6018, 128, 13652186 / 6018), (3016, 32, 769), (3016, 16, 362), (11977, 32, 1480),
            (11977, 64, 3132), (49928, 128, 12569), (99995, 128, 18926), (199921, 128, 23471)]


@pytest.mark.parametrize("patches, resolution, per_row", MEASURED)
def test_the_model_follows_the_measured_matrices(patches, resolution, per_row):
    model = form_factor_nonzeros(patches, resolution) / patches
    assert 0.93 * per_row <= model <= 1.25 * per_row


def test_a_row_sees_at_most_every_patch_and_one_patch_per_pixel():
    assert form_factor_nonzeros(10**6, 8) <= 10**6 * 3 * 8 ** 2
    assert form_factor_nonzeros(100, None) == 100 * 50           # exact: FILL * P^2


def test_check_memory_refuses_with_the_estimate_what_is_there_and_what_fits():
    need = estimate(200000, 128).total
    with pytest.raises(OutOfMemory) as e:
        check_memory(200000, 128, available=8 * 2 ** 30)
    msg = str(e.value)
    assert msg.startswith(f"not enough memory: the run needs about {need / 2 ** 30:.1f} GiB (")
    assert "for the form factors of 200000 patches), 8.0 GiB is available" in msg
    fit = int(msg.split("about ")[2].split(" patches")[0])
    assert estimate(fit, 128).total <= 8 * 2 ** 30 < estimate(int(fit * 1.1), 128).total
    assert msg.endswith("or --matrix-free with --solver progressive (no stored matrix)")
    # matrix-free stores no matrix: the same run fits
    assert check_memory(200000, 128, matrix_free=True, available=8 * 2 ** 30).total < 2 ** 30
    assert check_memory(3000, 128, available=None).total > 0      # unknown: refuses nothing


def test_available_memory_is_capped_by_the_address_space_limit(monkeypatch):
    monkeypatch.setattr(resource, "getrlimit", lambda what: (2 ** 33, resource.RLIM_INFINITY))
    monkeypatch.setattr(budget, "_address_space_used", lambda: 2 ** 32)
    assert budget.available_memory() <= 2 ** 32
    monkeypatch.setattr(resource, "getrlimit",
                        lambda what: (resource.RLIM_INFINITY, resource.RLIM_INFINITY))
    free = budget.available_memory()
    assert free is None or free > 0


def test_refinement_and_the_exact_method_are_counted():
    plain = estimate(3000, 128)
    refined = estimate(3000, 128, refine_rows=18000, emitter_patches=4)
    assert refined.total > plain.total and refined["refine"] > 18000 * 16 * 100
    # more emitting patches to gather exactly, more memory
    assert estimate(3000, 128, refine_rows=18000, emitter_patches=40).total > refined.total
    # the exact method's pair list and ray chunk weigh more than a hemicube matrix of as many
    exact = estimate(3000, None)
    assert exact["form_factors"] >= 41 * form_factor_nonzeros(3000, None)
    assert exact["exact_rays"] >= 2 ** 20 * 37
    assert "exact_rays" not in estimate(3000, 128) and "refine" not in plain
    assert "exact_rays" not in estimate(0, None)      # no patches (the lightmap-only check)


def test_check_memory_names_the_refinement_and_its_budget():
    parts = estimate(1000, 128)
    available = parts.total + 2 ** 28                   # fits without refinement
    assert check_memory(1000, 128, available=available).total == parts.total
    with pytest.raises(OutOfMemory) as e:
        check_memory(1000, 128, available=available, refine_rows=10 ** 7, emitter_patches=4)
    msg = str(e.value)
    assert "for the h-refinement of up to 10000000 elements" in msg and "\n" not in msg
    assert "--max-elements" in msg


def test_a_run_whose_refinement_cannot_fit_is_refused_before_the_form_factors(
        monkeypatch, tmp_path):
    import radiosity.formfactors
    from typer.testing import CliRunner

    from radiosity.cli.app import app

    def reached(*a, **k):
        raise AssertionError("form_factors was reached")

    monkeypatch.setattr(radiosity.formfactors, "form_factors", reached)
    monkeypatch.setattr(budget, "available_memory", lambda: 2 * 2 ** 30)
    args = ["render", "cornell-box", "-o", str(tmp_path / "a.png"), "--patches", "150",
            "--quiet"]
    r = CliRunner().invoke(app, args + ["--adaptive", "h", "--max-elements", "20000000"])
    assert r.exit_code == 1, (r.stderr, r.exception)
    line = r.stderr
    assert line.count("\n") == 1 and line.startswith("error: not enough memory: the run needs "
                                                     "about "), line
    assert "h-refinement of up to 20000000 elements" in line and "2.0 GiB is available" in line
    assert list(tmp_path.iterdir()) == []
