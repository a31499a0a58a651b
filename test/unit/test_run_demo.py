"""
``make run``'s printout (``nodes.run_demo``) without a loop: its legend and the plant's lag.

The first line says what each figure is ("behind stamps" among them); the
plant's time behind the clock is its status's stamp against its ``time``
key, exactly (nanoseconds), and nothing before the plant's first command.
"""

from upspru_dynamics.core.units import NS_PER_S
from upspru_dynamics.nodes.run_demo import LEGEND, plant_lag_ms


def test_the_legend_says_what_behind_stamps_is():
    assert 'behind stamps: how far each command' in LEGEND and 'nan' not in LEGEND


def test_the_plants_lag_is_its_status_stamp_against_its_time():
    published = 1_800_000_000 * NS_PER_S + 5_000_000
    assert plant_lag_ms(published, '1800000000.001500000') == 3.5
    assert plant_lag_ms(published, '1800000000.0015') == 3.5          # digits cut short
    assert plant_lag_ms(published, 'none') is None
    assert plant_lag_ms(published, '') is None
