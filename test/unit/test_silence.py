"""
plant_node's watch of the commands' arrivals (``logic.silence``) and its WARN (``PlantServer``).

A plant commanded and then not for longer than ``stale_timeout`` says
``no commands`` (WARN): at the status while it lasts, and at the first
command after it (so a silence between two statuses is seen); each silence
counted once, the longest kept; the arrival times, never the stamps.
"""

import pytest
from upspru_dynamics import RobotModel
from upspru_dynamics.core.units import NS_PER_S
from upspru_dynamics.logic.plant_node_parameters import DEFAULTS, STALE_TIMEOUT
from upspru_dynamics.logic.plant_server import Command, CONDITIONS, PlantServer
from upspru_dynamics.logic.silence import CommandSilence
from upspru_dynamics.logic.watchdog import OK, WARN


def test_a_silence_is_seen_while_it_lasts_and_when_it_ends_each_counted_once():
    watch = CommandSilence(0.05)
    assert not watch.check(10.0) and watch.arrived(10.0) is None   # never commanded: nothing
    assert watch.arrived(10.04) is None and not watch.check(10.08)
    assert watch.check(10.1) and watch.stale and watch.silences == 1
    assert watch.check(10.3) and watch.silences == 1 and watch.longest == pytest.approx(0.26)
    assert watch.arrived(10.35) == pytest.approx(0.31) and not watch.stale
    assert watch.silences == 1 and watch.longest == pytest.approx(0.31)
    assert watch.arrived(10.42) == pytest.approx(0.07)            # between two checks: seen
    assert watch.silences == 2
    watch.forget()
    assert not watch.check(20.0) and watch.arrived(20.0) is None and watch.silences == 2


def stamped(k, q):
    stamp = 1_000 * NS_PER_S + k * 1_000_000
    return Command(stamp, divmod(stamp, NS_PER_S), q, [0.0] * 4, [0.0] * 4)


def test_the_plant_warns_no_commands_and_never_says_ok_meanwhile():
    model = RobotModel.default()
    assert DEFAULTS['stale_timeout'] == STALE_TIMEOUT == 0.5
    srv = PlantServer(model, DEFAULTS['initial_pose'], dict(DEFAULTS, stale_timeout=0.1))
    q = list(model.inverse_kinematics((0.0, 0.0, DEFAULTS['initial_pose'][0]),
                                      DEFAULTS['initial_pose'][1:]))
    assert srv.check_stale(0.0) is None and srv.level == OK     # waiting for the first command
    for k in range(3):
        assert srv.arrived(0.001 * k) is None
        srv.command(stamped(k, q))
    assert srv.check_stale(0.05) is None and srv.message != CONDITIONS['stale']
    said = srv.check_stale(0.2)
    assert said.startswith('no commands for 0.198 s (over stale_timeout 0.1 s)')
    assert (srv.level, srv.message) == (WARN, 'no commands')
    assert srv.check_stale(0.3) is None and srv.level == WARN   # said once, still WARN
    values = dict(srv.key_values())
    assert (values['stale'], values['silences']) == ('true', '1')
    said = srv.arrived(0.35)                                    # commands back
    assert said.startswith('no commands for 0.348 s') and 'before this one' in said
    srv.command(stamped(3, q))
    values = dict(srv.key_values())
    assert (values['stale'], values['silences'], values['longest_silence_ms']) == \
        ('false', '1', '348.0')
    assert srv.arrived(0.36) is None
