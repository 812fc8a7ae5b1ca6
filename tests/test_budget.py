"""The memory estimate: calibrated on measured form factor matrices, checked before the work."""

import resource

import pytest

from radiosity import budget
from radiosity.budget import OutOfMemory, check_memory, estimate, form_factor_nonzeros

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
