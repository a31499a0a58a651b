"""
Singularity map: inverse condition number of J_n over roll x pitch at a fixed z and yaw.

Angles in degrees (R = Rz(yaw) Ry(pitch) Rx(roll)), z [m]. The watchdog's
thresholds (``watchdog.warn_threshold`` / ``error_threshold``) are drawn as
contours; they are read from the node's parameter file
``config/dynamics_node.yaml`` when it exists, else the node's defaults
(its parameter table) are used and the source says so.
"""

from pathlib import Path

import numpy as np

from .figures import pyplot
from ..core.parameters import packaged_robot_yaml
from ..core.trajectory import euler_to_quaternion
from ..core.yaml12 import load_yaml
from ..logic.dynamics_node_parameters import DEFAULTS

DEFAULT_THRESHOLDS = (DEFAULTS['watchdog.warn_threshold'],      # warn, error
                      DEFAULTS['watchdog.error_threshold'])
_DEFAULTS_TEXT = f'defaults {DEFAULT_THRESHOLDS[0]:g} / {DEFAULT_THRESHOLDS[1]:g}'
FIGSIZE = (8.0, 6.5)
DPI = 100
PIXELS = (800, 650)


def _find(node, key):
    """Value of a dotted ``key`` anywhere in nested dicts (nested or flat dotted keys)."""
    if isinstance(node, dict):
        if key in node:
            return node[key]
        head, _, rest = key.partition('.')
        if rest and isinstance(node.get(head), dict):
            found = _find(node[head], rest)
            if found is not None:
                return found
        for value in node.values():
            found = _find(value, key)
            if found is not None:
                return found
    return None


def watchdog_thresholds(path=None):
    """
    (warn, error, source): thresholds from the node's YAML, or the defaults.

    ``path``: a parameter file; default the packaged ``config/dynamics_node.yaml``.
    """
    import yaml
    if path is None:
        try:
            path = packaged_robot_yaml().parent / 'dynamics_node.yaml'
        except ValueError:
            path = None
    if path is not None and Path(path).is_file():
        try:
            data = load_yaml(Path(path).read_text())
        except (OSError, yaml.YAMLError) as exc:
            raise ValueError(f'{path}: cannot read the node parameters: {exc}') from None
        warn = _find(data, 'watchdog.warn_threshold')
        error = _find(data, 'watchdog.error_threshold')
        if warn is not None and error is not None:
            return float(warn), float(error), str(path)
        missing = 'watchdog.warn_threshold/error_threshold not found in'
        return DEFAULT_THRESHOLDS + (f'{_DEFAULTS_TEXT} ({missing} {path})',)
    return DEFAULT_THRESHOLDS + (f'{_DEFAULTS_TEXT} (config/dynamics_node.yaml not found)',)


def inverse_condition_grid(model, z, yaw_deg, roll_deg, pitch_deg):
    """Inverse condition over the grid: array (len(pitch), len(roll)), rows = pitch."""
    roll, pitch = np.meshgrid(np.radians(roll_deg), np.radians(pitch_deg))
    quat = euler_to_quaternion(roll.ravel(), pitch.ravel(),
                               np.full(roll.size, np.radians(yaw_deg)))
    position = np.zeros((roll.size, 3))
    position[:, 2] = z
    _, icond = model.singularity(position, quat)
    return np.asarray(icond).reshape(roll.shape)


def plot_singularity_map(path, model, z, yaw_deg, extent_deg=30.0, resolution=121,
                         thresholds=None):
    """Write the map to ``path`` (PNG); returns (path, thresholds (warn, error, source))."""
    if not (np.isfinite(z) and z > 0):
        raise ValueError(f'z must be a positive height [m], got {z}')
    if not (np.isfinite(extent_deg) and 0 < extent_deg < 90):
        raise ValueError(f'extent must be in (0, 90) degrees, got {extent_deg}')
    if int(resolution) < 3:
        raise ValueError(f'resolution must be at least 3, got {resolution}')
    warn, error, source = watchdog_thresholds() if thresholds is None else thresholds
    angles = np.linspace(-extent_deg, extent_deg, int(resolution))
    icond = inverse_condition_grid(model, z, yaw_deg, angles, angles)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=FIGSIZE, dpi=DPI)
    try:
        mesh = ax.pcolormesh(angles, angles, icond, shading='auto', cmap='viridis')
        fig.colorbar(mesh, ax=ax, label='inverse condition number of J_n [-]')
        handles = []
        for level, color, name in ((warn, 'orange', 'warn'), (error, 'red', 'error')):
            if icond.min() < level < icond.max():
                ax.contour(angles, angles, icond, levels=[level], colors=[color],
                           linewidths=1.8)
            handles.append(plt.Line2D([], [], color=color, linewidth=1.8,
                                      label=f'watchdog {name} threshold {level:g}'))
        ax.legend(handles=handles, loc='upper right', fontsize=8)
        ax.set_xlabel('roll [deg]')
        ax.set_ylabel('pitch [deg]')
        ax.set_title(f'Inverse condition number at z = {z:g} m, yaw = {yaw_deg:g} deg')
        ax.set_aspect('equal')
        fig.text(0.01, 0.01, f'thresholds: {source}', fontsize=7)
        fig.tight_layout()
        fig.savefig(path, dpi=DPI)
    finally:
        plt.close(fig)
    return Path(path), (warn, error, source)
