"""
Figures a person reads correctly: the axes' ranges and the legends' places, measured on them.

Each figure is drawn by the tools' own functions; the test keeps the
matplotlib figure (instead of closing it) and reads its axes: every panel
of fig4-fig8 spans zero, the torque-speed path and the tracking error stay
inside their log axes, the legends of residuals.png lie beside the axes,
not on the data.
"""

import numpy as np
import pytest
from upspru_dynamics import RobotModel
from upspru_dynamics.analysis import closed_loop, figures, identify, sizing
from upspru_dynamics.analysis.closed_loop import length_text
from upspru_dynamics.core.simulation import simulate
from upspru_dynamics.core.trajectory import PointToPoint, reference_example


@pytest.fixture
def kept(monkeypatch):
    """Keep the figures the next drawing makes open, unsaved (closed at the test's end)."""
    plt = figures.pyplot()
    drawn = []

    class Keeping:
        def __getattr__(self, name):
            return getattr(plt, name)

        def subplots(self, *args, **kwargs):
            fig, axes = plt.subplots(*args, **kwargs)
            fig.savefig = lambda *args, **kwargs: None      # the axes are what is read
            drawn.append(fig)
            return fig, axes

        def close(self, fig):
            pass

    for module in (figures, sizing, identify, closed_loop):
        monkeypatch.setattr(module, 'pyplot', Keeping)
    yield drawn
    for fig in drawn:
        plt.close(fig)


def test_every_panel_of_the_example_figures_spans_zero(tmp_path, kept):
    model = RobotModel.default()
    t = np.linspace(0.0, 4.0, 401)
    sol = model.solve_batch(reference_example()(t))
    figures.example_figures(tmp_path, t, sol)
    assert len(kept) == 5
    for fig in kept:
        for ax in fig.axes:
            (line,) = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == t.shape[0]]
            y = line.get_ydata()
            low, high = ax.get_ylim()
            assert low <= 0.0 <= high and low <= y.min() and y.max() <= high
            assert high - low <= 1.2 * (max(y.max(), 0.0) - min(y.min(), 0.0)) or \
                not np.any(y), 'more than the 5 % margins'
    # fig5, actuator 0: a torque near 0.049 N m that changes by 0.5 % fills at most 1 % of
    # its axis (it filled all of it when the axis was fitted to the data)
    ax = kept[1].axes[0]
    y = ax.get_lines()[0].get_ydata()
    assert 0.004 < (y.max() - y.min()) / y.mean() < 0.006
    low, high = ax.get_ylim()
    assert (y.max() - y.min()) / (high - low) < 0.01


def test_an_all_zero_panel_gets_a_range():
    plt = figures.pyplot()
    fig, ax = plt.subplots()
    try:
        figures.zero_based(ax, np.zeros(5))
        assert ax.get_ylim() == (-1.1, 1.1)
        figures.zero_based(ax, np.array([-3.0, -1.0]))
        assert ax.get_ylim() == (-3.15, 0.0)
    finally:
        plt.close(fig)


def test_the_torque_speed_path_stays_inside_its_log_axis(tmp_path, kept):
    """The reference example's outer torques dip to about 1e-5 N m: inside, not cut off."""
    model = RobotModel.default()
    t, states = reference_example().sample(100)
    sp = tmp_path / 'sp.csv'
    from upspru_dynamics.analysis.csv_io import write_setpoints
    write_setpoints(sp, t, states)
    motion = sizing.read_motion(model, sp)
    needs = sizing.combine([sizing.motion_needs(motion)])
    sizing.torque_speed_figure(tmp_path / 'ts.png', [motion], needs)
    (fig,) = kept
    for i, ax in enumerate(fig.axes):
        least = np.abs(motion.tau[:, i]).min()
        assert ax.get_ylim()[0] < least, i
    # a torque through zero: the axis stops LOG_DECADES under the top, the path on its edge
    through = PointToPoint((0.40, -0.05, 0.05, 0.17), (0.45, 0.05, -0.05, 0.3), 1.0)
    t, states = through.sample(200)
    write_setpoints(sp, t, states)
    motion = sizing.read_motion(model, sp)
    needs = sizing.combine([sizing.motion_needs(motion)])
    sizing.torque_speed_figure(tmp_path / 'ts.png', [motion], needs)
    for i, ax in enumerate(kept[1].axes):
        bottom = ax.get_ylim()[0]
        path = ax.get_lines()[0].get_ydata()
        assert bottom >= needs.peak_torque[i] * 10.0 ** -sizing.LOG_DECADES * 0.999
        assert path.min() >= bottom, 'a point of the path below the axis'


def test_the_residual_legends_are_beside_the_axes(tmp_path, kept):
    t = np.linspace(0.0, 10.0, 500)
    measured = np.column_stack([np.sin(t + k) for k in range(4)])
    models = [('declared payload', measured * 0.0, np.full(4, 1e-3)),
              ('estimated payload', measured, np.full(4, 1.5e-9))]
    identify.residual_figure(tmp_path / 'r.png', t, measured, models, 8.0, 'title')
    (fig,) = kept
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    width = fig.bbox.width
    for ax in fig.axes:
        legend = ax.get_legend().get_window_extent(renderer)
        assert legend.x0 > ax.get_window_extent(renderer).x1, 'the legend is on the data'
        assert legend.x1 <= width, 'the legend is cut off'


def test_the_tracking_error_stays_inside_its_log_axis(tmp_path, kept):
    """An error through zero (at the start, each sign change) is drawn on the bottom edge."""
    model = RobotModel.default()
    t, states = PointToPoint((0.42, 0.0, 0.0, 0.1), (0.44, 0.05, -0.03, 0.15), 0.3).sample(1000)
    runs = [simulate(model, t, states, feedforward=ff) for ff in (True, False)]
    closed_loop.error_figure(tmp_path / 'e.png', *runs)
    (fig,) = kept
    for ax in fig.axes:
        bottom = ax.get_ylim()[0]
        assert all(line.get_ydata().min() >= bottom for line in ax.get_lines())
        assert any(line.get_ydata().min() == bottom for line in ax.get_lines())   # t = 0


def test_lengths_are_written_in_si_prefixes():
    assert length_text(2.5e-9) == '2.5 nm'
    assert length_text(6.59e-5) == '65.9 \u00b5m'
    assert length_text(1.08e-3) == '1.08 mm'
