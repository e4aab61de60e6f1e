"""Statistics of labquake catalogues and run files.

Seismology: Gutenberg–Richter b-values (:func:`b_value`), completeness magnitude
(:func:`mc_maxc`, :func:`mc_ks`, :func:`mc_b_stability`, :func:`mc_gft`), Omori–Utsu decay
(:func:`omori_fit`, :func:`inverse_omori_fit`), inter-event times and scaling relations.
Lab fault: apparent and fault friction, the correlation length of the stress ratio, damage
and shear thickness of the interface, their growth rates and the wear rate.  Triaxial
calibration: peak strength, initial modulus, dilatancy, damage localization and the
Mohr–Coulomb envelope (:func:`mohr_coulomb_fit`).  Figures are in
:mod:`labquake.stats.plots` (imported on use, so that the estimators do not load
matplotlib).  Each module states its formulas and references; ``docs/stats.md`` gathers them
with what the tests check and the bias/spread benchmark.
"""

from typing import TYPE_CHECKING

from labquake._lazy import attach

if TYPE_CHECKING:  # the exports, imported on first use (labquake/_lazy.py)
    from .b_more_positive import b_more_positive
    from .completeness import (
        McScan,
        ks_test_gr,
        mc_b_stability,
        mc_b_stability_scan,
        mc_gft,
        mc_gft_scan,
        mc_ks,
        mc_ks_scan,
        mc_maxc,
    )
    from .friction import (
        correlation_length,
        fault_stresses,
        friction_apparent,
        friction_fault,
        friction_summary,
        stress_ratio_autocorrelation,
    )
    from .gutenberg_richter import (
        FMD,
        BValue,
        b_value,
        bin_magnitudes,
        binned_std,
        check_binned,
        fmd,
        shi_bolt_ratio,
        shi_bolt_std,
        simulate_magnitudes,
    )
    from .locking import StickSlip, stick_slip
    from .omori import (
        OmoriFit,
        inverse_omori_fit,
        omori_fit,
        omori_loglik,
        omori_rate,
        sequence_times,
        simulate_omori,
    )
    from .profiles import (
        GrowthFit,
        band_width,
        damage_rate,
        damage_thickness,
        linear_growth,
        mature_stage,
        shear_thickness,
        shear_thickness_rate,
        thickness_series,
        wear_rate,
    )
    from .scaling import (
        SCALING_RELATIONS,
        GammaFit,
        PowerLawFit,
        fit_interevent_gamma,
        fit_power_law,
        interevent_density,
        interevent_times,
        scaling_relations,
    )
    from .strength import (
        Dilatancy,
        MohrCoulomb,
        PeakStrength,
        damage_localization,
        dilatancy,
        initial_modulus,
        mohr_coulomb_fit,
        peak_strength,
    )
    from .summary import DELTA_M, MIN_EVENTS_B, CatalogueBValue, catalogue_b_value
    from .weichert import WeichertFit, b_weichert

__getattr__, __dir__, __all__ = attach(__name__, __file__)
