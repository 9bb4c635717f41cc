import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from inversion_gym import aircraft
from inversion_gym.aircraft import PARAM_NAMES, UNCERTAIN_DERIVATIVES, AircraftParams, load_condition

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data" / "aircraft_parameters.json"


def _file_params():
    from importlib import resources

    return json.loads(resources.files("inversion_gym").joinpath("data/aircraft_parameters.json").read_text())


def test_field_names_are_the_file_names_with_trim_angles_in_rad():
    names = list(_file_params()["conditions"]["I"]["parameters"])
    expected = [n.replace("alpha0_deg", "alpha0").replace("theta0_deg", "theta0") for n in names]
    assert list(PARAM_NAMES) == expected


@pytest.mark.parametrize("name", ["I", "II"])
def test_load_condition_matches_file_and_converts_trim_to_rad(name):
    raw = _file_params()["conditions"][name]["parameters"]
    p = load_condition(name)
    for key, value in raw.items():
        if key.endswith("_deg"):
            assert getattr(p, key[:-4]) == pytest.approx(math.radians(value), rel=1e-15)
        else:
            assert getattr(p, key) == value
    assert p.alpha0 == pytest.approx(math.radians(1.5))


@pytest.mark.skipif(not SHARED.exists(), reason="shared reference data not beside the checkout")
def test_shipped_copy_equals_the_reference_file():
    assert _file_params() == json.loads(SHARED.read_text())


def test_provenance_ships_with_the_data():
    assert "Schy" in aircraft.provenance("I")
    assert "Approximation" in aircraft.provenance("II")
    assert "Eq. (1)" in aircraft.provenance()


def test_unknown_condition_lists_valid_ones():
    with pytest.raises(ValueError, match=r"unknown flight condition 'III'.*\['I', 'II'\]"):
        load_condition("III")


def test_params_are_frozen(cond_I):
    with pytest.raises(dataclasses.FrozenInstanceError):
        cond_I.l_beta = 0.0


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, "x", None])
def test_non_finite_field_named(cond_I, bad):
    with pytest.raises(ValueError, match=r"AircraftParams\.n_beta"):
        dataclasses.replace(cond_I, n_beta=bad)


def test_d1_singular_at_trim_rejected(cond_I):
    # l_da * n_dr = n_da * l_dr makes the lateral 2x2 block of D1 singular at trim (set M, Eq. 5).
    with pytest.raises(ValueError, match=r"D1 is singular at trim.*set M"):
        cond_I.replace(l_da=cond_I.n_da * cond_I.l_dr / cond_I.n_dr)
    with pytest.raises(ValueError, match=r"mbar_de"):
        cond_I.replace(mbar_de=0.0)


def test_design_model_drops_small_control_forces(cond_I):
    d = cond_I.design_model()
    assert (d.y_da, d.y_dr, d.z_de) == (0.0, 0.0, 0.0)
    assert cond_I.z_de != 0 and cond_I.y_da != 0
    assert d.replace(y_da=cond_I.y_da, z_de=cond_I.z_de) == cond_I


def test_perturbed_is_seeded_bounded_and_selective(cond_I):
    a = cond_I.perturbed(7, 0.3)
    b = cond_I.perturbed(np.random.default_rng(7), 0.3)
    c = cond_I.perturbed(8, 0.3)
    assert a == b and a != c
    for name in PARAM_NAMES:
        base, new = getattr(cond_I, name), getattr(a, name)
        if name in UNCERTAIN_DERIVATIVES and base != 0:
            assert 0.7 <= new / base <= 1.3
            assert new != base
        elif name not in UNCERTAIN_DERIVATIVES:
            assert new == base
    only = cond_I.perturbed(1, 0.5, names=["l_da"])
    assert [n for n in PARAM_NAMES if getattr(only, n) != getattr(cond_I, n)] == ["l_da"]


@pytest.mark.parametrize("spread", [-0.1, 1.0, math.nan])
def test_perturbed_bad_spread(cond_I, spread):
    with pytest.raises(ValueError, match="spread"):
        cond_I.perturbed(0, spread)


def test_perturbed_unknown_name(cond_I):
    with pytest.raises(ValueError, match="l_bogus"):
        cond_I.perturbed(0, 0.1, names=["l_bogus"])


def test_array_roundtrip(cond_II):
    assert AircraftParams.from_array(cond_II.array) == cond_II
    assert not cond_II.array.flags.writeable
