"""Scenes: bundled values, overrides, errors, round trip."""

import dataclasses

import pytest

from labquake.solver import load_scene
from labquake.solver.scenes import Scene, bundled_scenes, scene_to_toml


def test_bundled_triaxial_is_table_1():
    s = load_scene("triaxial")
    assert {"triaxial", "triaxial-small"} <= set(bundled_scenes())
    assert (s.k, s.p_lim, s.p_res, s.delta_res, s.delta_loss, s.gamma) == (
        2.2e14, 50e6, 10e6, 4e-6, 8e-6, 0.3,
    )  # fmt: skip
    # Table 1's 5 ns step is above the damped stability bound (~3.6 ns) of this assembly
    assert (s.density, s.grain_size, s.plate_velocity, s.time_step) == (2700.0, 180e-6, 1.0, 2e-9)
    assert s.width * s.height / s.grain_size**2 == pytest.approx(17_000, rel=0.15)
    assert s.plate_velocity / s.height == pytest.approx(26.2, rel=0.01)  # 1/s, Table 1


def test_small_variant_scales_k_and_gaps_with_the_grain_size():
    big, small = load_scene("triaxial"), load_scene("triaxial-small")
    f = small.grain_size / big.grain_size
    assert small.width * small.height / small.grain_size**2 <= 2000
    assert small.k == pytest.approx(big.k / f, rel=1e-12)
    assert small.delta_res == pytest.approx(big.delta_res * f, rel=1e-12)
    assert small.delta_loss == pytest.approx(big.delta_loss * f, rel=1e-12)
    assert (small.p_lim, small.p_res) == (big.p_lim, big.p_res)
    # the critical step scales as sqrt(m/k) ~ d^1.5 (m ~ d^2, k ~ 1/d): the small scene's
    # step is no bolder against its bound than the paper-scale one
    assert small.time_step <= big.time_step * f**1.5


def test_overrides_and_unknown_keys():
    for s3 in (5e6, 40e6, 120e6, 190e6):
        assert load_scene("triaxial", sigma3=s3).sigma3 == s3
    with pytest.raises(ValueError, match=r"unknown scene key 'sigma_3'.*'sigma3'"):
        load_scene("triaxial", sigma_3=5e6)
    with pytest.raises(ValueError, match=r"'triaxal'.*did you mean 'triaxial"):
        load_scene("triaxal")
    with pytest.raises(ValueError, match="time_step"):
        load_scene("triaxial", time_step=-1.0)
    with pytest.raises(ValueError, match="delta_res"):
        load_scene("triaxial", delta_res=1e-9)
    with pytest.raises(ValueError, match="seed"):
        load_scene("triaxial", seed=1.5)


def test_toml_file_round_trip_and_errors(tmp_path):
    s = load_scene("triaxial-small", sigma3=120e6, seed=3)
    path = tmp_path / "scene.toml"
    path.write_text(scene_to_toml(s))
    assert load_scene(path) == s
    assert load_scene(path, sigma3=5e6) == dataclasses.replace(s, sigma3=5e6)
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\ngrain_sise = 1e-3\n')
    with pytest.raises(ValueError, match=r"'grain_sise'.*'grain_size'"):
        load_scene(bad)
    assert Scene().name == "triaxial"


def test_cli_parser_reads_overrides(tmp_path):
    import argparse

    from labquake.solver._cli import _parse_set, add_simulate_parser

    parser = argparse.ArgumentParser()
    add_simulate_parser(parser.add_subparsers())
    args = parser.parse_args(
        ["simulate", "triaxial-small", "-o", str(tmp_path / "r.nc"), "--set", "sigma3=120e6",
         "--set", "seed=4"]
    )  # fmt: skip
    assert _parse_set(args.set) == {"sigma3": 120e6, "seed": 4}
    assert callable(args.func)
    with pytest.raises(ValueError, match="key=value"):
        _parse_set(["sigma3"])
    with pytest.raises(ValueError, match="'sigma_3'"):
        load_scene(args.scene, **_parse_set(["sigma_3=1e6"]))


def test_confinement_option_and_membrane_keys():
    s = load_scene("triaxial-small")
    assert s.confinement == "pressure"  # shown equivalent; the membrane is opt-in
    assert (s.membrane_modulus, s.membrane_friction) == (1e6, 0.3)  # Section II
    p = load_scene("triaxial-small", confinement="pressure", membrane_thickness=1e-3)
    assert p.confinement == "pressure" and p.membrane_thickness == 1e-3
    with pytest.raises(ValueError, match=r"'confinement' is 'membranes'.*'membrane'"):
        load_scene("triaxial", confinement="membranes")
    with pytest.raises(ValueError, match="membrane_modulus"):
        load_scene("triaxial", membrane_modulus=0.0)
    with pytest.raises(ValueError, match="membrane_friction"):
        load_scene("triaxial", membrane_friction=-0.1)
    with pytest.raises(ValueError, match=r"unknown scene key 'membrane_frction'"):
        load_scene("triaxial", membrane_frction=0.3)
