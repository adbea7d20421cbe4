import pytest

from plant_sim.studies.backflow_limit import REFERENCE_P_MIN_KW
from pvdr.simulator_commands import SimulateOptions, _default_p_min_kw


@pytest.mark.parametrize("model", sorted(REFERENCE_P_MIN_KW))
def test_the_paper_mode_defaults_to_the_derived_backflow_limit(model):
    assert _default_p_min_kw(SimulateOptions(pv_minute_model=model)) == REFERENCE_P_MIN_KW[model]


@pytest.mark.parametrize("mode", ["feeder_heads", "voltage"])
def test_the_feeder_aware_modes_default_to_the_transformer_rating(mode):
    assert _default_p_min_kw(SimulateOptions(controller_mode=mode, p_max_kw=250.0)) == -250.0
