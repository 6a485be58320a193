"""Robot parameters: the Mamba preset (Table 2.3), derived c_p (2.27), overrides and validation."""

from __future__ import annotations

import math
import warnings

import pytest

from uwsnake.params import PRESETS, PropulsionWarning, RobotParameters, robot_from_mapping


def test_mamba_preset_is_table_2_3():
    p = PRESETS["mamba"]
    assert p.n_links == 10
    assert p.link_length == 0.18 and p.l == pytest.approx(0.09)
    assert p.link_mass == 1.56
    assert p.link_inertia == 0.0042
    assert (p.c_t, p.c_n) == (4.45, 17.3)
    assert (p.c_theta_1, p.c_theta_2) == (0.0120, 8.1160e-04)
    assert (p.lambda_1, p.lambda_2) == (6.0, 120.0)
    assert p.total_mass == pytest.approx(15.6)
    assert p.body_length == pytest.approx(1.8)


def test_c_p_is_derived_by_2_27():
    """c_p = (c_n − c_t) / (2L) = 12.85 / 0.36 = 35.69..., printed 35.7 in Table 2.3."""
    p = PRESETS["mamba"]
    assert p.c_p == pytest.approx((17.3 - 4.45) / 0.36, rel=1e-12)
    assert round(p.c_p, 1) == 35.7


def test_overriding_n_links_keeps_the_rest():
    p = PRESETS["mamba"].with_(n_links=5)
    assert p.n_links == 5 and p.total_mass == pytest.approx(7.8)
    assert (p.link_length, p.c_t, p.c_n, p.c_p) == (0.18, 4.45, 17.3, PRESETS["mamba"].c_p)
    q = robot_from_mapping({"preset": "mamba", "n_links": 7})
    assert q.n_links == 7 and q.name == "mamba"
    assert robot_from_mapping({"n_links": 6.0}).n_links == 6   # integral float from a TOML file
    assert PRESETS["mamba"].n_links == 10                      # presets are not mutated


def test_derived_c_p_follows_overrides_but_an_explicit_one_is_kept():
    p = PRESETS["mamba"].with_(c_n=20.0, link_length=0.2)
    assert p.c_p == pytest.approx((20.0 - 4.45) / 0.4)
    q = PRESETS["mamba"].with_(c_p=30.0)
    assert q.c_p == 30.0
    assert q.with_(c_n=25.0).c_p == 30.0
    assert robot_from_mapping({"c_p": 12.5, "c_t": 3.0}).c_p == 12.5


@pytest.mark.parametrize("key, value", [
    ("n_links", 1), ("n_links", 2.5), ("n_links", True), ("n_links", "10"),
    ("link_length", 0.0), ("link_length", -0.18), ("link_mass", math.nan), ("link_inertia", math.inf),
    ("c_t", -1.0), ("c_n", math.nan), ("c_theta_1", -0.1), ("c_theta_2", "big"),
    ("lambda_1", -6.0), ("lambda_2", math.inf), ("c_p", math.nan),
])
def test_invalid_values_raise_naming_the_key(key, value):
    with pytest.raises(ValueError, match=rf"^robot\.{key} = .*: must be"):
        PRESETS["mamba"].with_(**{key: value})
    with pytest.raises(ValueError, match=rf"^robot\.{key} = "):
        robot_from_mapping({key: value})


def test_unknown_key_or_preset_raises():
    with pytest.raises(ValueError, match=r"^robot\.link_lenght: unknown key.*link_length"):
        robot_from_mapping({"link_lenght": 0.2})
    with pytest.raises(ValueError, match=r"^robot\.wheels: unknown key.*preset, n_links"):
        robot_from_mapping({"wheels": 4})
    with pytest.raises(ValueError, match=r"robot\.preset = 'cobra': must be one of \['mamba'\]"):
        robot_from_mapping({"preset": "cobra"})


@pytest.mark.parametrize("c_t, c_n", [(17.3, 17.3), (20.0, 17.3)])
def test_non_anisotropic_drag_warns_but_is_allowed(c_t, c_n):
    """c_n <= c_t breaks (2.12): no propulsion from sinusoidal gaits, which is worth a warning, not an
    error (such robots are legitimate objects of study)."""
    with pytest.warns(PropulsionWarning, match=r"robot\.c_n = .* <= robot\.c_t = .*\(2\.12\)"):
        p = PRESETS["mamba"].with_(c_t=c_t, c_n=c_n)
    assert (p.c_t, p.c_n) == (c_t, c_n)
    assert p.c_p <= 0


def test_anisotropic_drag_does_not_warn():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        RobotParameters(c_t=4.0, c_n=4.5)


def test_parameters_are_frozen():
    with pytest.raises(AttributeError):
        PRESETS["mamba"].n_links = 3  # type: ignore[misc]


def test_numpy_numbers_are_accepted_and_stored_as_python_numbers():
    """What np.arange or a parameter sweep hands out must work (and serialise to JSON)."""
    import numpy as np

    p = PRESETS["mamba"].with_(n_links=np.int64(5), c_n=np.float32(20.0))
    assert p.n_links == 5 and type(p.n_links) is int and p.total_mass == pytest.approx(7.8)
    assert type(p.c_n) is float and p.c_n == 20.0
