"""
The paper's figures 4-8 for a solved motion, as PNG (matplotlib, Agg backend, imported lazily).

Each figure is 2 x 2 panels over time t [s], one line per actuator 0..3
with a legend; ``FIGSIZE`` [in] at ``DPI`` gives ``PIXELS`` (width, height).
"""

from pathlib import Path

from ..core.dynamics import BODIES, CAUSES

FIGSIZE = (10.0, 8.0)
DPI = 100
PIXELS = (1000, 800)
_BODY_LABEL = {'platform': 'platform', 'platform_strut': 'platform strut',
               'base_strut': 'base strut', 'rotor': 'rotor'}


def pyplot():
    """matplotlib.pyplot on the Agg backend (no display needed)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def plot_panels(path, t, panels, title):
    """Write a 2 x 2 figure: ``panels`` = [(panel title, y label with unit, (N, 4) array)]."""
    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=FIGSIZE, dpi=DPI, sharex=True)
    try:
        for ax, (name, ylabel, values) in zip(axes.flat, panels):
            for i in range(values.shape[1]):
                ax.plot(t, values[:, i], label=f'actuator {i}', linewidth=1.2)
            ax.set_title(name, fontsize=10)
            ax.set_ylabel(ylabel)
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8, loc='best')
        for ax in axes[-1]:
            ax.set_xlabel('t [s]')
        fig.suptitle(title)
        fig.tight_layout()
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
