"""Scenes: bundled values, overrides, errors, round trip."""

import dataclasses

import numpy as np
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

    from labquake.solver.tools.cli import _parse_set, add_simulate_parser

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


# -- sawcut scenes ------------------------------------------------------------------------
from labquake.solver.scenes import SawcutScene  # noqa: E402

TABLE_2 = {"k": 3.92e15, "p_lim": 50e6, "p_res": 10e6, "delta_res": 0.2e-6,
           "delta_loss": 0.4e-6, "gamma": 0.3, "density": 2700.0, "youngs_modulus": 70e9,
           "poisson_ratio": 0.29, "grain_size": 10e-6, "layer_thickness": 200e-6,
           "fault_angle_deg": 60.0, "t_end": 5e-3, "time_step": 0.2e-9}  # fmt: skip


@pytest.mark.parametrize("size", ["S", "M"])
@pytest.mark.parametrize("sigma3", [45, 90, 180])
def test_bundled_sawcut_scenes_are_table_2(size, sigma3):
    s = load_scene(f"sawcut-{size}{sigma3}")
    assert isinstance(s, SawcutScene) and s.kind == "sawcut" and s.name == f"sawcut-{size}{sigma3}"
    assert {k: getattr(s, k) for k in TABLE_2} == TABLE_2
    assert s.sigma3 == sigma3 * 1e6
    w, h, v = (4e-3, 8e-3, 0.04) if size == "S" else (10e-3, 20e-3, 0.1)
    assert (s.width, s.height, s.plate_velocity) == (w, h, v)
    # Table 2's grain counts: two 200 um layers along the fault
    n = 2 * s.layer_thickness * (s.width / np.cos(np.radians(60))) / s.grain_size**2
    assert n == pytest.approx(31_000 if size == "S" else 83_000, rel=0.35)


def test_sawcut_grain_size_override_rescales_the_law_unless_given():
    s = load_scene("sawcut-S45", grain_size=40e-6)
    assert s.k == pytest.approx(3.92e15 / 4, rel=1e-12)
    assert (s.delta_res, s.delta_loss) == pytest.approx((0.8e-6, 1.6e-6), rel=1e-12)
    assert (s.p_lim, s.p_res) == (50e6, 10e6)
    given = load_scene("sawcut-S45", grain_size=40e-6, k=1e15)
    assert given.k == 1e15 and given.delta_res == pytest.approx(0.8e-6, rel=1e-12)


def test_scene_values_are_type_checked():
    for key, value, expected in (("sigma3", True, "number"), ("corotational", "yes", "true"),
                                 ("name", 123, "string"), ("seed", 2.5, "integer"),
                                 ("block_width", -1.0, "> 0")):  # fmt: skip
        with pytest.raises(ValueError, match=rf"'{key}'.*{expected}"):
            load_scene("demo", **{key: value})
    with pytest.raises(ValueError, match="kind"):
        load_scene("demo", kind="sawcat")
    # another kind over a scene's own: named as such, not as the file's keys being unknown
    with pytest.raises(ValueError, match=r"kind='triaxial': bundled scene 'demo' is a 'sawcut'"):
        load_scene("demo", kind="triaxial")
    assert load_scene("demo", kind="sawcut") == load_scene("demo")
    with pytest.raises(ValueError, match=r"'kind' is 'sawcat' .*did you mean 'sawcut'"):
        load_scene("demo", kind="sawcat")
    with pytest.raises(ValueError, match=r"unknown scene key 'membrane_modulus'"):
        load_scene("demo", membrane_modulus=1e6)  # a triaxial key on a sawcut scene
    with pytest.raises(ValueError, match="sigma3"):
        load_scene("triaxial", sigma3=True)


def test_sawcut_toml_round_trip(tmp_path):
    s = load_scene("demo", seed=4, corotational=True)
    path = tmp_path / "demo.toml"
    path.write_text(scene_to_toml(s))
    assert load_scene(path) == s
    assert s.block_width is None and "block_width" not in path.read_text()


@pytest.mark.parametrize("scene", ["triaxial", "demo"])
@pytest.mark.parametrize(("key", "value", "expected"), [
    ("gamma", 5.0, "0 <= gamma <= 1"),
    ("isotropic_tolerance", -1.0, "0 <= isotropic_tolerance <= 1"),
    ("sigma3", True, "a number"),
    ("lloyd_iterations", -2, ">= 0"),
])  # fmt: skip
def test_physical_keys_are_range_checked(scene, key, value, expected):
    with pytest.raises(ValueError, match=rf"'{key}' is .*; expected {expected}"):
        load_scene(scene, **{key: value})


def test_n_snapshots_must_be_positive():
    with pytest.raises(ValueError, match=r"'n_snapshots' is -3; expected >= 1"):
        load_scene("triaxial", n_snapshots=-3)


@pytest.mark.parametrize("name", ["demo", "sawcut-S45", "shear", "shear-faithful"])
def test_a_fault_scenes_spec_carries_every_key_it_shares_with_the_experiment(name):
    """The scene → spec mapping is by name, once (scenes/_base.spec_of): every field the
    spec shares with the scene has the scene's value, the law is the scene's, the rest are
    the spec's defaults."""
    from dataclasses import fields

    scene = load_scene(name, seed=7, mesh_growth=1.3)
    spec = scene.spec()
    shared = {f.name for f in fields(spec)} & {f.name for f in fields(scene)}
    assert {"seed", "mesh_growth", "grain_size", "plate_velocity", "czm_weighting"} <= shared
    for key in shared:
        assert getattr(spec, key) == getattr(scene, key), key
    assert spec.czm == scene.czm and spec.seed == 7 and spec.mesh_growth == 1.3
    defaults = type(spec)()
    for f in fields(spec):
        if f.name not in shared and f.name != "czm":
            assert getattr(spec, f.name) == getattr(defaults, f.name), f.name


@pytest.mark.parametrize(
    "name", ['my "best" run', "C:\\runs\\new", "lab\tests", "two\nlines", "é ☃ 😀", "x\x7fy"]
)
def test_a_scene_s_text_gives_back_its_strings_exactly(name):
    """``scene_to_toml`` wrote strings between quotes unescaped: a name with a quote was
    not TOML (every run of a campaign then failed), and ``C:\\runs\\new`` came back with a
    carriage return and a newline in it, so an unchanged campaign was refused on its
    second run ("its scene text differs")."""
    from labquake.solver.scenes import scene_from_toml

    scene = load_scene("demo", name=name)
    text = scene_to_toml(scene)
    back = scene_from_toml(text, where="test")
    assert back.name == name and back == scene and scene_to_toml(back) == text


def test_a_scene_file_without_a_kind_takes_the_kind_of_an_override(tmp_path):
    """A file of sawcut keys without ``kind`` (it defaults to triaxial) loads with
    ``kind="sawcut"`` given as an override."""
    lines = [line for line in scene_to_toml(load_scene("demo")).splitlines()
             if not line.startswith("kind")]  # fmt: skip
    path = tmp_path / "nokind.toml"
    path.write_text("\n".join(lines) + "\n")
    assert load_scene(str(path), kind="sawcut") == load_scene("demo")


def test_values_the_run_file_cannot_hold_are_refused_before_anything_is_written(tmp_path):
    """A seed past int64 or a name with a NUL passed the scene's checks, then failed in the
    run file's attributes after the file it replaced was truncated and its checkpoint
    deleted."""
    with pytest.raises(ValueError, match=r"'seed' is 18446744073709551616; expected an "
                                         r"integer within int64"):  # fmt: skip
        load_scene("demo", seed=2**64)
    assert load_scene("demo", seed=2**63 - 1).seed == 2**63 - 1
    with pytest.raises(ValueError, match=r"'name' is 'a\\x00b'; expected text without NUL "
                                         r"characters \(one at position 1\)"):  # fmt: skip
        load_scene("demo", name="a\x00b")
    with pytest.raises(ValueError, match=r"'name' is '\\ud800'; expected UTF-8 text"):
        load_scene("demo", name="\ud800")
    # and the writer itself: an attribute it cannot store leaves the old file as it was
    from labquake.solver.output.writer import RunWriter

    old = tmp_path / "run.nc"
    old.write_bytes(b"an earlier run")
    with pytest.raises(ValueError, match=r"run file attribute 'seed' is 18446744073709551616"):
        RunWriter(old, np.zeros(3), {"seed": 2**64}, {})
    assert old.read_bytes() == b"an earlier run"


def test_a_scene_file_s_own_faults_are_named(tmp_path):
    """Not UTF-8: the codec's message without the file; a sawcut file without ``kind``:
    "unknown key" and nothing on why its keys were taken for a triaxial scene's."""
    bad = tmp_path / "latin1.toml"
    bad.write_bytes('name = "d\xe9mo"\n'.encode("latin-1"))
    with pytest.raises(ValueError, match=r"scene file '.*latin1\.toml' is not UTF-8 text "
                                         r"\(byte 0xe9 at offset 9\)"):  # fmt: skip
        load_scene(str(bad))
    lines = [line for line in scene_to_toml(load_scene("demo")).splitlines()
             if not line.startswith("kind")]  # fmt: skip
    path = tmp_path / "nokind.toml"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match=r"unknown scene key '\w+' in scene file "
                                         r"'.*nokind\.toml' \(read as a 'triaxial' scene: it "
                                         r"has no 'kind' key\)"):  # fmt: skip
        load_scene(str(path))
