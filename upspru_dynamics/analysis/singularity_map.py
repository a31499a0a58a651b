"""
Singularity map: inverse condition number of J_n over roll x pitch at a fixed z and yaw.

Angles in degrees (R = Rz(yaw) Ry(pitch) Rx(roll)), z [m]. The watchdog's
thresholds (``watchdog.warn_threshold`` / ``error_threshold``) are drawn as
contours; they are read from a node parameter file (``--node-config``,
checked against the node's parameter table as the node would) or the
packaged ``config/dynamics_node.yaml``; without that, the node's defaults
(its table) are used and the source says so.
"""

import difflib
from pathlib import Path

import numpy as np

from .figures import pyplot
from ..core.parameters import packaged_robot_yaml
from ..core.trajectory import euler_to_quaternion
from ..core.yaml12 import read_yaml_file
from ..logic.dynamics_node_parameters import DEFAULTS, TABLE
from ..logic.param_table import dotted

DEFAULT_THRESHOLDS = (DEFAULTS['watchdog.warn_threshold'],      # warn, error
                      DEFAULTS['watchdog.error_threshold'])
_DEFAULTS_TEXT = f'defaults {DEFAULT_THRESHOLDS[0]:g} / {DEFAULT_THRESHOLDS[1]:g}'
FIGSIZE = (8.0, 6.5)
DPI = 100
PIXELS = (800, 650)
#: Most grid points per axis: about the map's width in pixels (more would not show).
MAX_RESOLUTION = 1000


def node_parameters(path):
    """
    Return dynamics_node's parameters (every name, defaults filled in) from a params file.

    The file is a ``--params-file``: node name (``dynamics_node``, a
    namespaced one or ``/**``) -> ``ros__parameters`` -> values, nested or
    dotted. ``ValueError`` naming the file and the parameter: no such
    section, an unknown name (with the nearest known one), a value the
    node would refuse (its table, ``logic.dynamics_node_parameters``).
    """
    data = read_yaml_file(path, 'the node parameters')
    form = "(a --params-file: node name -> 'ros__parameters' -> values)"
    if not isinstance(data, dict) or not data:
        raise ValueError(f'{path}: expected a mapping of node names {form}')
    for name, node in data.items():
        if not (isinstance(node, dict) and set(node) == {'ros__parameters'}):
            raise ValueError(f"{path}: {name}: expected one key 'ros__parameters' {form}")
    ours = [node['ros__parameters'] for name, node in data.items()
            if name == '/**' or str(name).rstrip('/').endswith('dynamics_node')]
    if not ours and len(data) == 1:
        ours = [node['ros__parameters'] for node in data.values()]
    if not ours:
        raise ValueError(f'{path}: no section for dynamics_node (or /**) among '
                         f'{", ".join(map(str, data))}')
    values = dict(DEFAULTS)
    for params in ours:
        if not isinstance(params, dict):
            raise ValueError(f'{path}: ros__parameters: expected a mapping, got '
                             f'{type(params).__name__}')
        for name, value in dotted(params).items():
            if name not in DEFAULTS:
                close = difflib.get_close_matches(str(name), list(DEFAULTS), n=1)
                hint = f"; did you mean '{close[0]}'?" if close else ''
                raise ValueError(f"{path}: unknown parameter '{name}' of dynamics_node{hint}")
            values[name] = value
    problem = TABLE.check_all(values)
    if problem:
        raise ValueError(f'{path}: {problem}')
    return values


def watchdog_thresholds(path=None):
    """
    (warn, error, source): the watchdog's thresholds from a node params file, or the defaults.

    ``path``: a params file (``node_parameters``: it must exist and be
    right); None: the packaged ``config/dynamics_node.yaml``, else the
    node's defaults (the source says which).
    """
    if path is None:
        try:
            path = packaged_robot_yaml().parent / 'dynamics_node.yaml'
        except ValueError:
            path = None
        if path is None or not Path(path).is_file():
            return DEFAULT_THRESHOLDS + (f'{_DEFAULTS_TEXT} (config/dynamics_node.yaml not '
                                         'found)',)
    values = node_parameters(path)
    return values['watchdog.warn_threshold'], values['watchdog.error_threshold'], str(path)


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
    if not 3 <= int(resolution) <= MAX_RESOLUTION:
        raise ValueError(f'resolution must be in 3..{MAX_RESOLUTION}, got {resolution}')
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
