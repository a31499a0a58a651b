"""The one numbering of the state columns and the one list of the result layout."""

import numpy as np
import pytest
from upspru_dynamics import PlatformState, RobotModel
from upspru_dynamics.core import solution as layout
from upspru_dynamics.core.csv_table import SETPOINT_COLUMNS as SETPOINT, STATE_COLUMN
from upspru_dynamics.core.state import Column, FIELDS, PLANAR_COLUMNS, TASK_COLUMNS, WIDTH


def test_every_state_column_has_one_scalar_name():
    scalars = {name: value for name, value in vars(Column).items()
               if name.isupper() and isinstance(value, int)}
    assert sorted(scalars.values()) == list(range(WIDTH))
    for name, (start, width) in FIELDS.items():
        assert getattr(Column, name.upper()) == slice(start, start + width)
    for span, first, last in (('POSE', 'POSITION', 'ORIENTATION'),
                              ('TWIST', 'LINEAR_VELOCITY', 'ANGULAR_VELOCITY'),
                              ('ACCEL', 'LINEAR_ACCELERATION', 'ANGULAR_ACCELERATION'),
                              ('JERK', 'LINEAR_JERK', 'ANGULAR_JERK'),
                              ('WRENCH', 'EXTERNAL_FORCE', 'EXTERNAL_MOMENT')):
        assert getattr(Column, span) == slice(getattr(Column, first).start,
                                              getattr(Column, last).stop)


def test_named_columns_address_the_named_fields():
    state = PlatformState(position=(1, 2, 3), orientation=(4, 5, 6, 7),
                          linear_velocity=(8, 9, 10), angular_velocity=(11, 12, 13),
                          linear_jerk=(20, 21, 22), external_moment=(29, 30, 31))
    d = state.data
    assert (d[Column.Z], d[Column.QW], d[Column.VZ], d[Column.WX]) == (3, 7, 10, 11)
    assert (d[Column.JZ], d[Column.MZ], d[Column.AZ]) == (22, 31, 0)
    assert d[PLANAR_COLUMNS].tolist() == [1, 2, 8, 9, 0, 0, 20, 21]
    assert d[TASK_COLUMNS['velocity']].tolist() == [10, 11, 12, 13]
    assert PlatformState.zeros().data[Column.QW] == 1.0


def test_csv_columns_are_the_column_names():
    assert set(STATE_COLUMN) == set(SETPOINT) - {'t'}
    for name, column in STATE_COLUMN.items():
        assert column == getattr(Column, name.upper())


def test_layout_slices_tile_the_flat_result():
    stop = 0
    for name, width in layout.LAYOUT:
        assert layout.SLICE[name] == slice(stop, stop + width)
        stop += width
    assert layout.SIZE == {True: stop, False: stop - 64}
    assert layout.LAYOUT[-1][0] == 'tau_cells'


@pytest.mark.parametrize('parts', [True, False])
def test_pack_joins_by_name_in_layout_order(parts):
    values = {name: [f'{name}{k}' for k in range(width)] for name, width in layout.LAYOUT}
    flat = layout.PACK[parts](**dict(reversed(values.items())))
    assert len(flat) == layout.SIZE[parts]
    for name, width in layout.LAYOUT[:None if parts else -1]:
        assert flat[layout.SLICE[name]] == values[name]
    values.pop('qd')
    with pytest.raises(TypeError, match='qd'):
        layout.PACK[parts](**values)


def test_solution_fields_read_their_slices():
    model = RobotModel.default()
    state = PlatformState(position=(0, 0, 0.45), orientation=(0, 0, np.sin(0.1), np.cos(0.1)),
                          angular_velocity=(0.1, 0.2, 0.3), linear_acceleration=(0, 0, 1.0))
    sol = model.solve(state)
    for name in layout.FLAT:
        assert getattr(sol, name).tolist() == sol.flat[layout.SLICE[name]].tolist()
    assert sol.det_jacobian == sol.flat[layout.SLICE['det_jacobian']][0]
    assert sol.inverse_condition == sol.flat[layout.SLICE['inverse_condition']][0]
    assert sol.tau_cells.ravel().tolist() == sol.flat[layout.SLICE['tau_cells']].tolist()
    np.testing.assert_allclose(sol.qdd, sol.qdd_acceleration + sol.qdd_velocity, rtol=1e-15)
