"""solve_batch across chunks and threads: the same numbers, errors naming the right row."""

import numpy as np
import pytest
from upspru_dynamics import PlatformState, RobotModel
from upspru_dynamics.core import model as model_module
from upspru_dynamics.core.state import Column
from upspru_dynamics.core.trajectory import reference_example


CHUNK = model_module.chunk_rows(int(2.5 * model_module.MAX_CHUNK), 2)   # rows, 2 workers


@pytest.fixture(scope='module')
def robot():
    return RobotModel.default()


@pytest.fixture(scope='module')
def motion_states():
    """2.5 full-size chunks of the reference example (rows differ, so a mix-up would show)."""
    n = int(2.5 * model_module.MAX_CHUNK)
    return reference_example()(np.linspace(0.0, 4.0, n))


def test_threads_and_one_thread_agree_with_solve(robot, motion_states):
    threaded = robot.solve_batch(motion_states, workers=2)
    serial = robot.solve_batch(motion_states, workers=1)
    assert np.array_equal(threaded.flat, serial.flat)
    for row in (0, CHUNK - 1, CHUNK, len(motion_states) - 1):
        one = robot.solve(motion_states[row])
        np.testing.assert_allclose(threaded.tau[row], one.tau, rtol=1e-13, atol=1e-16)
        np.testing.assert_allclose(threaded.q[row], one.q, rtol=1e-15)
        np.testing.assert_allclose(threaded.inverse_condition[row], one.inverse_condition,
                                   rtol=1e-13)


def test_column_major_and_row_major_batches_agree(robot, motion_states):
    row_major = PlatformState.from_array(np.ascontiguousarray(motion_states.data))
    assert np.array_equal(robot.solve_batch(row_major).flat,
                          robot.solve_batch(motion_states).flat)


@pytest.mark.parametrize('workers', [1, 2])
def test_the_first_bad_row_is_named_whatever_the_chunk(robot, motion_states, workers):
    data = motion_states.data.copy(order='F')
    late = 2 * CHUNK + 7
    data[late, Column.X] = 0.01                     # x of A0: infeasible
    data[late + 1, Column.VZ] = np.nan
    with pytest.raises(ValueError, match=rf'position\[x\].*row {late}\)'):
        robot.solve_batch(PlatformState.from_array(data), workers=workers)
    data[CHUNK + 3, Column.ORIENTATION] = (0.0, 0.0, 0.0, 1.0)     # home pose: singular
    with pytest.raises(ValueError, match=rf'singular.*row {CHUNK + 3}\)'):
        robot.solve_batch(PlatformState.from_array(data), workers=workers)


@pytest.mark.parametrize('workers', [0, -1, 1.5, 'two'])
def test_workers_must_be_a_positive_integer(robot, motion_states, workers):
    with pytest.raises(ValueError, match='workers'):
        robot.solve_batch(motion_states, workers=workers)


@pytest.mark.parametrize('workers', [0, 'two'])
def test_workers_are_checked_for_a_one_chunk_batch_too(robot, motion_states, workers):
    with pytest.raises(ValueError, match='workers'):
        robot.solve_batch(motion_states[:10], workers=workers)


@pytest.mark.parametrize('n', [1, 15999, 16000, 16001, 40000, 100000, 1000003])
@pytest.mark.parametrize('workers', [1, 2, 3, 4])
def test_chunks_cover_the_batch_evenly(n, workers):
    rows = model_module.chunk_rows(n, workers)
    chunks = -(-n // rows)
    assert rows <= model_module.MAX_CHUNK
    assert (chunks - 1) * rows < n <= chunks * rows
    if n > model_module.MAX_CHUNK:           # every worker gets as many rows, to a few
        assert chunks % workers == 0
        assert rows - (n - (chunks - 1) * rows) < chunks


def test_a_reused_solution_equals_a_fresh_one(robot, motion_states):
    fresh = robot.solve_batch(motion_states)
    other = robot.solve_batch(motion_states[::-1].copy())
    stale_force = other.force.copy()
    reused = robot.solve_batch(motion_states, out=other)
    assert reused is other
    assert np.array_equal(reused.flat, fresh.flat)
    assert np.array_equal(reused.force, fresh.force)          # derived fields recomputed
    assert not np.array_equal(reused.force, stale_force)
    assert np.array_equal(reused.tau_by_cause, fresh.tau_by_cause)


@pytest.mark.parametrize('make_out, message', [
    (lambda robot, states: robot.solve_batch(states[:10]), '10 states with parts'),
    (lambda robot, states: robot.solve_batch(states, parts=False), 'without parts'),
    (lambda robot, states: robot.solve(states[0]), 'not one from solve'),
    (lambda robot, states: np.zeros(5), 'must be a Solution'),
])
def test_an_unfit_out_is_refused(robot, motion_states, make_out, message):
    with pytest.raises(ValueError, match=message):
        robot.solve_batch(motion_states, out=make_out(robot, motion_states))


@pytest.mark.parametrize('parts', [False, True])
def test_without_jerk_only_the_jerk_is_missing(robot, motion_states, parts):
    """
    Check ``jerk=False``: every field but q-triple-dot bit for bit; those zeros.

    The jerk is checked against the motion's own: the central actuator's
    q-triple-dot is the height's jerk, which the full solve reproduces.
    """
    from upspru_dynamics.core.solution import SLICE
    states = motion_states[:2000]
    full = robot.solve_batch(states, parts=parts)
    lean = robot.solve_batch(states, parts=parts, jerk=False)
    jerky = [name for name in SLICE if name.startswith('qddd')]
    for name, rows in SLICE.items():
        if rows.stop > full.flat.shape[0]:
            continue
        if name in jerky:
            assert not lean.flat[rows].any(), name
        else:
            assert np.array_equal(lean.flat[rows], full.flat[rows]), name
    assert np.array_equal(full.qddd[:, 0], states.data[:, Column.JZ])
    assert np.abs(full.qddd).max() > 0.0
