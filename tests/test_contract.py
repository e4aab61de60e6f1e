"""The public contract (README "File formats" and the API) end to end: names, required
arguments, columns, units.

These are the checks a user or an outside tool relies on; a failure here is a breaking change.
"""

import inspect

import numpy as np
import pytest
import xarray as xr

import labquake
from labquake import catalog, data_schema, solver, stats

CONTRACT_FUNCTIONS = {
    data_schema: {"open_run": ["path"], "validate_run": ["ds"], "write_run": ["ds", "path"]},
    catalog: {
        "detect_events": ["ds", "threshold", "threshold_off"],
        "cluster_events": ["events"],
        "to_obspy": ["events", "attrs"],
        "from_obspy": ["catalog"],
        "write_quakeml": ["events", "path", "attrs"],
    },
    stats: {
        "b_value": ["magnitudes", "mc", "delta_m", "method"],
        "mc_maxc": ["magnitudes", "delta_m", "correction"],
        "mc_ks": ["magnitudes", "delta_m"],
        "mc_b_stability": ["magnitudes", "delta_m"],
        "omori_fit": ["times", "t_start", "t_end"],
        "friction_apparent": ["sigma1", "sigma3", "theta_deg"],
        "friction_fault": ["shear_stress", "normal_stress", "x"],
        "damage_thickness": ["profile", "z", "threshold"],
        "shear_thickness": ["profile", "z", "fraction"],
    },
    solver: {
        "load_scene": ["name_or_path"],
        "simulate": ["scene", "out_path", "progress"],
        "czm_response": ["delta_n", "delta_t", "params"],
    },
}

CATALOG_COLUMNS = (
    "event_id t_start t_end duration t_hypo x_hypo x_min x_max extent slip_mean slip_max "
    "peak_slip_rate moment magnitude stress_drop stress_drop_energy energy_radiated "
    "energy_fracture energy_dissipated rupture_velocity truncated"
).split()


@pytest.mark.parametrize(
    ("module", "name"), [(m, n) for m, names in CONTRACT_FUNCTIONS.items() for n in names]
)
def test_function_names_and_leading_arguments(module, name):
    params = list(inspect.signature(getattr(module, name)).parameters)
    expected = CONTRACT_FUNCTIONS[module][name]
    assert params[: len(expected)] == expected


def test_defaults_of_the_contract():
    sig = inspect.signature
    assert sig(stats.b_value).parameters["method"].default == "classic"
    assert sig(stats.mc_maxc).parameters["correction"].default == 0.2
    assert sig(stats.friction_apparent).parameters["theta_deg"].default == 60.0
    assert sig(stats.damage_thickness).parameters["threshold"].default == 0.4
    assert sig(stats.shear_thickness).parameters["fraction"].default == 0.2
    assert sig(solver.simulate).parameters["progress"].default is True
    p = solver.CZMParams(k=1e14, p_lim=5e7, p_res=1e7, delta_res=4e-6, delta_loss=8e-6)
    assert p.gamma == 0.3
    with pytest.raises(AttributeError):
        p.k = 2.0  # frozen
    assert labquake.SCHEMA_VERSION == data_schema.SCHEMA_VERSION == "1"
    assert issubclass(data_schema.SchemaError, Exception)


def test_pipeline_through_the_contract(tmp_path):
    from obspy import read_events

    ds, _ = catalog.synthetic.gr_sequence(6, seed=2)
    path = tmp_path / "run.nc"
    data_schema.write_run(ds, path)
    plain = xr.open_dataset(path, engine="h5netcdf")
    for name in ("time", "x", "slip_rate", "slip", "shear_stress", "normal_stress"):
        assert {"units", "long_name"} <= set(plain[name].attrs)
    assert plain.attrs["schema_version"] == "1"
    for key in ("source", "shear_modulus", "out_of_plane_width"):
        assert key in plain.attrs
    events = catalog.detect_events(data_schema.open_run(path), 0.05)
    assert list(events.columns[: len(CATALOG_COLUMNS)]) == CATALOG_COLUMNS
    assert np.array_equal(events["event_id"], np.arange(len(events)))
    assert events["t_start"].is_monotonic_increasing
    units = events.attrs["units"]
    assert units["moment"] == "N m" and units["t_hypo"] == "s" and units["x_hypo"] == "m"
    assert units["stress_drop"] == "Pa" and units["energy_radiated"] == "J"
    fam = catalog.cluster_events(events)
    assert fam["parent_id"].dtype.kind == "i" and fam["family_id"].dtype.kind == "i"
    assert set(fam["role"]) <= {"mainshock", "foreshock", "aftershock", "isolated"}
    assert (fam["parent_id"] >= -1).all()
    cat = catalog.to_obspy(fam)
    assert len(cat) == len(fam)
    back = catalog.from_obspy(cat)
    for c in [*CATALOG_COLUMNS, "family_id", "role", "parent_id"]:
        # (exactly, NaN where NaN: an unresolved rupture velocity stays one)
        np.testing.assert_array_equal(back[c].to_numpy(), fam[c].to_numpy(), err_msg=c)
    xml = tmp_path / "events.xml"
    catalog.write_quakeml(fam, xml)
    assert len(read_events(str(xml), format="QUAKEML")) == len(fam)
    b = stats.b_value(stats.bin_magnitudes(fam["magnitude"], 0.1), -8.0, 0.1)
    assert b.n > 0 and np.isfinite(b.b) and np.isfinite(b.std)
