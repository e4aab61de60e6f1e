"""The table of scene kinds with an experiment is built by the run classes registering
themselves (``register_run``, solver/experiments/_registry.py): what the drivers read
(``RUNS``, ``FAULT_KINDS``) follows it, and a kind registered twice is refused."""

from __future__ import annotations

from contextlib import contextmanager

import pytest

from labquake.solver.experiments import (
    FAULT_KINDS,
    RUNS,
    SawcutRun,
    ShearRun,
    TriaxialRun,
    _registry,
    register_run,
)


@contextmanager
def scratch_table():
    """A copy of the table to register into; the real one is put back on leaving."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(_registry, "_TABLE", dict(_registry._TABLE))
        yield _registry._TABLE


def test_the_bundled_kinds_are_registered_by_their_classes():
    assert dict(RUNS) == {"triaxial": TriaxialRun, "sawcut": SawcutRun, "shear": ShearRun}
    assert FAULT_KINDS == ("sawcut", "shear")
    assert "sawcut" in FAULT_KINDS and "triaxial" not in FAULT_KINDS
    assert f"{FAULT_KINDS}" == "('sawcut', 'shear')"  # as the fault runner's error shows it


def test_every_scene_kind_has_a_run():
    from labquake.solver.scenes import SCENE_KINDS

    assert set(RUNS) == set(SCENE_KINDS)


def test_a_registered_kind_is_in_the_tables_the_drivers_read():
    from labquake.solver.drivers import fault, simulate

    with scratch_table() as table:

        @register_run("twoblock", fault=True)
        class TwoBlockRun:
            pass

        @register_run("column")
        class ColumnRun:
            pass

        assert table["twoblock"].run is TwoBlockRun
        # the names the drivers imported are views of the table, not copies
        assert fault.RUNS["twoblock"] is TwoBlockRun and fault.RUNS["column"] is ColumnRun
        assert "twoblock" in fault.FAULT_KINDS and "twoblock" in simulate.FAULT_KINDS
        assert "column" not in FAULT_KINDS
        assert FAULT_KINDS == ("sawcut", "shear", "twoblock")
        assert list(RUNS)[-2:] == ["twoblock", "column"]  # registration order
    assert "twoblock" not in RUNS and "twoblock" not in FAULT_KINDS
    assert len(RUNS) == 3


def test_a_kind_registered_twice_is_refused():
    twice = (r"scene kind 'sawcut' is registered twice: by "
             r"labquake\.solver\.experiments\.sawcut\.SawcutRun and by .*OtherRun")  # fmt: skip
    with scratch_table(), pytest.raises(ValueError, match=twice):

        @register_run("sawcut")
        class OtherRun:
            pass

    assert RUNS["sawcut"] is SawcutRun and "sawcut" in FAULT_KINDS  # unchanged


@pytest.mark.parametrize("kind", ["", None, 3])
def test_a_kind_must_be_a_name(kind):
    with pytest.raises(ValueError, match="expected a non-empty string"):
        register_run(kind)


def test_the_tables_are_read_only():
    with pytest.raises(TypeError):
        RUNS["twoblock"] = object  # register with @register_run instead
    with pytest.raises(TypeError):
        hash(FAULT_KINDS)  # a view: it changes when a kind is registered
