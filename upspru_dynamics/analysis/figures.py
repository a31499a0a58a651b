"""
The paper's figures 4-8 for a solved motion, as PNG (matplotlib, Agg backend, imported lazily).

Each figure is a grid over time t [s]: one column per quantity (e.g. the
total torque and its parts by cause), one row per actuator 0..3, every
axis with its own scale (the central actuator's torque is about 100 times
the outer ones': on a shared axis those would lie flat on zero).

Every y axis includes zero (``zero_based``), so a curve's height above or
below the zero line is its size: a nearly constant signal reads as one. An
axis fitted to the data alone (matplotlib's autoscale, with an offset)
spreads any change over the whole panel: actuator 0's torque, 0.04877 to
0.04901 N m over the reference example, looked like a swing of the panel's
full height, for 0.5 %. ``FIGSIZE`` [in] at ``DPI`` gives ``PIXELS``
(width, height).
"""

from pathlib import Path

from ..core.dynamics import BODIES, CAUSES

FIGSIZE = (10.0, 8.0)
DPI = 100
PIXELS = (1000, 800)
_COLOURS = ('tab:blue', 'tab:orange', 'tab:green', 'tab:red')
_BODY_LABEL = {'platform': 'platform', 'platform_strut': 'platform strut',
               'base_strut': 'base strut', 'rotor': 'rotor'}


def pyplot():
    """matplotlib.pyplot on the Agg backend (no display needed)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def zero_based(ax, values):
    """Set ``ax``'s y range to span 0 and ``values`` (5 % margin; +-1 if all are zero)."""
    low, high = min(float(values.min()), 0.0), max(float(values.max()), 0.0)
    if high == low:
        low, high = -1.0, 1.0
    margin = 0.05 * (high - low)
    ax.set_ylim(low - margin if low < 0.0 else 0.0, high + margin if high > 0.0 else 0.0)
    ax.axhline(0.0, color='black', linewidth=0.6, alpha=0.5)


def plot_panels(path, t, panels, title):
    """
    Write a figure: ``panels`` = [(column title, y label with unit, (N, 4) array)].

    One column per panel, one row per actuator (its own y axis, from zero:
    ``zero_based``), x shared.
    """
    plt = pyplot()
    columns = len(panels)
    fig, axes = plt.subplots(4, columns, figsize=FIGSIZE, dpi=DPI, sharex=True, squeeze=False)
    try:
        for c, (name, ylabel, values) in enumerate(panels):
            axes[0, c].set_title(f'{name}\n{ylabel}', fontsize=9)
            for i in range(values.shape[1]):
                ax = axes[i, c]
                ax.plot(t, values[:, i], color=_COLOURS[i % 4], linewidth=1.1)
                zero_based(ax, values[:, i])
                ax.grid(True, alpha=0.3)
                ax.tick_params(labelsize=7)
                ax.yaxis.get_offset_text().set_fontsize(7)
        for i in range(4):
            axes[i, 0].set_ylabel(f'actuator {i}', fontsize=9)
        for ax in axes[-1]:
            ax.set_xlabel('t [s]', fontsize=8)
        fig.suptitle(title)
        fig.subplots_adjust(left=0.08, right=0.99, bottom=0.07, top=0.88, wspace=0.42,
                            hspace=0.22)
        fig.savefig(path, dpi=DPI)
    finally:
        plt.close(fig)
    return Path(path)


def example_figures(directory, t, sol):
    """fig4..fig8 of a solved motion (``Solution`` with parts) in ``directory``; returns paths."""
    d = Path(directory)
    speed = sol.motor_speed
    by_cause = dict(zip(CAUSES, sol.tau_by_cause))     # each (N, 4) [N m]
    by_body = dict(zip(BODIES, sol.tau_by_body))
    specs = {
        'fig4': ('Actuators: position, velocity, acceleration, jerk', [
            ('position q', 'q [m]', sol.q),
            ('velocity', 'dq/dt [m/s]', sol.qd),
            ('acceleration', 'd2q/dt2 [m/s^2]', sol.qdd),
            ('jerk', 'd3q/dt3 [m/s^3]', sol.qddd)]),
        'fig5': ('Motor torque: total and by cause', [
            ('total torque', 'tau [N m]', sol.tau),
            ('acceleration part', 'tau_acc [N m]', by_cause['acceleration']),
            ('velocity part', 'tau_vel [N m]', by_cause['velocity']),
            ('gravity part', 'tau_grav [N m]', by_cause['gravity'])]),
        'fig6': ('Motor torque by body', [
            (f'{_BODY_LABEL[b]} part', f'tau_{b} [N m]', by_body[b])
            for b in ('platform', 'rotor', 'platform_strut', 'base_strut')]),
        'fig7': ('Motor power: total and by cause', [
            ('total power', 'P [W]', sol.power),
            ('acceleration part', 'P_acc [W]', by_cause['acceleration'] * speed),
            ('velocity part', 'P_vel [W]', by_cause['velocity'] * speed),
            ('gravity part', 'P_grav [W]', by_cause['gravity'] * speed)]),
        'fig8': ('Motor power by body', [
            (f'{_BODY_LABEL[b]} part', f'P_{b} [W]', by_body[b] * speed)
            for b in ('platform', 'rotor', 'platform_strut', 'base_strut')]),
    }
    return [plot_panels(d / f'{name}.png', t, panels, title)
            for name, (title, panels) in specs.items()]
