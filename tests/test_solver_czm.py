"""Single-bond tests of the cohesive-zone law against analytic curves (docs/physics.md)."""

import numpy as np
import pytest

from labquake.solver import CZMParams, czm_response
from labquake.solver.contact.czm import czm_response_reference, czm_work

P = CZMParams(k=2.2e14, p_lim=50e6, p_res=10e6, delta_res=4e-6, delta_loss=8e-6)
D_LIM = P.p_lim / P.k


def envelope(d):
    """Monotonic response |P| of an intact bond loaded to gap d >= 0 (Figure 1D)."""
    d = np.asarray(d, float)
    dmg = np.clip((d - D_LIM) / (P.delta_res - D_LIM), 0, 1)
    soft = (1 - dmg) * P.p_lim + dmg * P.p_res
    return np.where(d <= D_LIM, P.k * d, soft)


def test_pure_opening_matches_the_envelope_then_cohesion_then_loss():
    dn = np.linspace(0, 10e-6, 2001)
    pn, pt, dmg = czm_response(dn, np.zeros_like(dn), P)
    expected = -envelope(dn)
    expected[(dn >= P.delta_res) & (dn <= P.delta_loss)] = -P.p_res
    expected[dn > P.delta_loss] = 0.0
    np.testing.assert_allclose(pn, expected, rtol=1e-12, atol=1e-6)
    np.testing.assert_array_equal(pt, 0.0)
    np.testing.assert_allclose(dmg, np.clip((dn - D_LIM) / (P.delta_res - D_LIM), 0, 1), atol=1e-12)


def test_pure_shear_softens_then_slides_at_the_cohesion_in_both_senses():
    up = np.linspace(0, 12e-6, 1201)
    down = np.linspace(12e-6, -12e-6, 2401)[1:]
    dt = np.concatenate([up, down])
    pn, pt, dmg = czm_response(np.zeros_like(dt), dt, P)
    np.testing.assert_allclose(pt[: up.size], -np.sign(up) * envelope(up), rtol=1e-12, atol=1e-6)
    # the broken bond slides at P_res (no loss in shear); on reversal it unloads with k
    back = pt[up.size :]
    elastic_back = P.p_res - P.k * (12e-6 - down)
    np.testing.assert_allclose(back, -np.maximum(elastic_back, -P.p_res), rtol=1e-12, atol=1e-6)
    np.testing.assert_array_equal(pn, 0.0)
    assert dmg[-1] == 1.0


@pytest.mark.parametrize("level", [0.1, 0.5, 0.9])
def test_unload_reload_follows_the_secant_at_several_damage_levels(level):
    d1 = D_LIM + level * (P.delta_res - D_LIM)
    path = np.concatenate(
        [np.linspace(0, d1, 301), np.linspace(d1, 0, 301)[1:], np.linspace(0, 1.5 * d1, 451)[1:]]
    )
    for name in ("normal", "shear"):
        dn, dt = (path, 0 * path) if name == "normal" else (0 * path, path)
        pn, pt, dmg = czm_response(dn, dt, P)
        p = pn if name == "normal" else pt
        secant = envelope(d1) / d1
        unload = slice(301, 301 + 300 + 300)
        np.testing.assert_allclose(p[unload], -secant * path[unload], rtol=1e-12, atol=1e-6)
        np.testing.assert_allclose(dmg[unload], level, rtol=1e-12)
        tail = path > d1 * (1 + 1e-9)
        tail[:601] = False
        np.testing.assert_allclose(p[tail], -envelope(path[tail]), rtol=1e-12, atol=1e-6)


def test_compression_is_undamaged_at_any_damage():
    dn = np.concatenate([np.linspace(0, 3e-6, 301), np.linspace(3e-6, -2e-6, 501)[1:]])
    pn, _, dmg = czm_response(dn, np.zeros_like(dn), P)
    neg = dn < 0
    assert dmg[-1] == pytest.approx((3e-6 - D_LIM) / (P.delta_res - D_LIM), rel=1e-12)
    np.testing.assert_allclose(pn[neg], -P.k * dn[neg], rtol=1e-12)


def test_mixed_path_damages_by_the_larger_gap():
    u = np.linspace(0, 3e-6, 601)
    dn, dt = 0.4 * u, -1.0 * u  # shear governs
    pn, pt, dmg = czm_response(dn, dt, P)
    d_eq = np.abs(dt)
    kd = envelope(np.maximum(d_eq, D_LIM)) / np.maximum(d_eq, D_LIM)
    np.testing.assert_allclose(pt, -kd * dt, rtol=1e-12, atol=1e-6)
    np.testing.assert_allclose(pn, -kd * dn, rtol=1e-12, atol=1e-6)
    np.testing.assert_allclose(dmg, np.clip((d_eq - D_LIM) / (P.delta_res - D_LIM), 0, 1))
    # now opening governs: compressive shear-free reloading in tension beyond u
    dn2 = np.linspace(0, 3.5e-6, 351)
    pn2, _, dmg2 = czm_response(dn2, 0.5 * dn2, P)
    np.testing.assert_allclose(pn2, -envelope(dn2), rtol=1e-12, atol=1e-6)
    np.testing.assert_allclose(dmg2[-1], (3.5e-6 - D_LIM) / (P.delta_res - D_LIM), rtol=1e-12)


def test_broken_bond_has_cohesion_in_shear_whatever_the_compression():
    # break in shear, then compress hard and shear on: the shear stress stays at P_res
    n1 = 501
    dt = np.concatenate([np.linspace(0, 5e-6, n1), np.linspace(5e-6, 20e-6, 301)[1:]])
    dn = np.concatenate([np.zeros(n1), np.linspace(0, -5e-6, 301)[1:]])
    pn, pt, dmg = czm_response(dn, dt, P)
    tail = slice(n1, None)
    np.testing.assert_allclose(pt[tail], -P.p_res, rtol=1e-12)
    np.testing.assert_allclose(pn[tail], -P.k * dn[tail], rtol=1e-12)
    assert np.all(dmg[tail] == 1.0)
    # and in tension the broken bond is capped at P_res below the loss gap
    dn3 = np.concatenate([np.zeros(n1), np.linspace(0, 7e-6, 101)[1:]])
    dt3 = np.concatenate([np.linspace(0, 5e-6, n1), np.full(100, 5e-6)])
    pn3, _, _ = czm_response(dn3, dt3, P)
    np.testing.assert_allclose(pn3[n1:], -np.minimum(P.k * dn3[n1:], P.p_res), rtol=1e-12)


def test_lost_contact_carries_nothing_until_it_touches_again_then_is_born_broken():
    dn = np.array([0.0, 5e-6, 9e-6, 1e-6, 0.1e-6, -0.2e-6, -0.2e-6, -0.2e-6, 0.5e-6, 9e-6])
    dt = np.array([0.0, 0.0, 0.0, 30e-6, 31e-6, 32e-6, 32.01e-6, 40e-6, 40e-6, 40e-6])
    pn, pt, dmg = czm_response(dn, dt, P)
    np.testing.assert_array_equal(pn[2:5], 0.0)  # lost beyond delta_loss, stays lost in tension
    np.testing.assert_array_equal(pt[2:5], 0.0)
    assert pn[5] == pytest.approx(P.k * 0.2e-6, rel=1e-12)  # touching again
    assert pt[5] == 0.0  # slip offset starts at the current tangential gap
    assert pt[6] == pytest.approx(-P.k * 0.01e-6, rel=1e-9)
    assert pt[7] == pytest.approx(-P.p_res, rel=1e-12)  # new contact is broken: slides at P_res
    assert pn[8] == pytest.approx(-P.p_res, rel=1e-12)  # cohesive in tension (k dn > P_res)
    assert pn[9] == 0.0 and pt[9] == 0.0  # lost again
    assert np.all(dmg[2:] == 1.0)


def test_dissipated_energy_equals_the_area_under_the_curve():
    # opening to loss: everything stored is dissipated
    dn = np.union1d(np.linspace(0, P.delta_loss, 4000), [D_LIM, P.delta_res])
    dn = np.append(dn, P.delta_loss * (1 + 1e-9))
    _, elastic, diss = czm_work(dn, np.zeros_like(dn), P)
    area = (
        0.5 * P.p_lim * D_LIM
        + 0.5 * (P.p_lim + P.p_res) * (P.delta_res - D_LIM)
        + P.p_res * (P.delta_loss - P.delta_res)
    )
    assert elastic[-1] == 0.0
    # the last step (loss) closes with a trapezoid of width 1e-9 delta_loss
    assert diss[-1] == pytest.approx(area, rel=1e-8)
    # unloading on the secant at D = 0.5 gives back the secant triangle
    d1 = D_LIM + 0.5 * (P.delta_res - D_LIM)
    load = np.union1d(np.linspace(0, d1, 1000), [D_LIM])  # the kink is on the path
    path = np.concatenate([load, load[::-1][1:]])
    _, elastic, diss = czm_work(0 * path, path, P)
    area1 = 0.5 * P.p_lim * D_LIM + 0.5 * (P.p_lim + envelope(d1)) * (d1 - D_LIM)
    assert elastic[1000] == pytest.approx(0.5 * envelope(d1) * d1, rel=1e-12)
    assert diss[1000] == pytest.approx(area1 - 0.5 * envelope(d1) * d1, rel=1e-9)
    assert diss[-1] == pytest.approx(area1 - 0.5 * envelope(d1) * d1, rel=1e-9)
    assert elastic[-1] == 0.0
    # an intact elastic cycle dissipates nothing
    cyc = 0.9 * D_LIM * np.sin(np.linspace(0, 6 * np.pi, 3001))
    _, _, diss = czm_work(cyc, -0.5 * cyc, P)
    assert np.max(np.abs(diss)) < 1e-12 * P.p_lim * D_LIM


def test_kernel_matches_reference_on_random_paths():
    rng = np.random.default_rng(20240501)
    for _ in range(20):
        n = 400
        dn = np.cumsum(rng.normal(0, 0.6e-6, n)) * rng.choice([0.3, 1.0])
        dt = np.cumsum(rng.normal(0, 0.6e-6, n)) * rng.choice([0.3, 1.0])
        a = czm_response(dn, dt, P)
        b = czm_response_reference(dn, dt, P)
        for x, y in zip(a, b, strict=True):
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12 * P.p_lim)


def test_params_accepts_a_mapping_and_rejects_bad_input():
    m = {"k": P.k, "p_lim": P.p_lim, "p_res": P.p_res, "delta_res": 4e-6, "delta_loss": 8e-6}
    dn = np.linspace(0, 5e-6, 11)
    for x, y in zip(czm_response(dn, dn, m), czm_response(dn, dn, P), strict=True):
        np.testing.assert_array_equal(x, y)
    with pytest.raises(ValueError, match="delta_res"):
        CZMParams(k=1e14, p_lim=50e6, p_res=10e6, delta_res=1e-7, delta_loss=1e-5)
    with pytest.raises(ValueError, match="p_res"):
        CZMParams(k=1e14, p_lim=50e6, p_res=60e6, delta_res=1e-5, delta_loss=2e-5)
    with pytest.raises(ValueError, match=r"delta_loss is 2e-06; expected >= delta_res = 4e-06"):
        CZMParams(k=P.k, p_lim=50e6, p_res=10e6, delta_res=4e-6, delta_loss=2e-6)
    for name, bad in (("k", 0.0), ("p_lim", -1.0), ("delta_loss", 0.0), ("gamma", -0.1)):
        with pytest.raises(ValueError, match=rf"CZMParams\.{name} is"):
            CZMParams(**{**m, name: bad})
    with pytest.raises(ValueError, match=r"CZMParams\.p_res is"):
        CZMParams(**{**m, "p_res": -1.0})
    with pytest.raises(ValueError, match="unknown CZM parameter"):
        czm_response(dn, dn, {**m, "kk": 1.0})
    with pytest.raises(ValueError, match="equal lengths"):
        czm_response(dn, dn[:-1], P)
    with pytest.raises(ValueError, match="1-D"):
        czm_response(dn[None], dn[None], P)
    with pytest.raises(dataclasses_error()):
        P.k = 1.0


def dataclasses_error():
    import dataclasses

    return dataclasses.FrozenInstanceError
