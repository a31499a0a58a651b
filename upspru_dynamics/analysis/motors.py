"""
Motor catalog for ``size --motors``: a YAML file of candidate motors, read and validated.

Format (``config/motors.example.yaml`` is a commented example)::

    motors:
      - name: EXAMPLE-A          # unique, a string
        rated_torque: 0.32       # continuous torque [N m] (compared with the RMS need)
        peak_torque: 0.95        # [N m], >= rated_torque (compared with the peak need)
        max_speed: 3000          # [rpm]
        rotor_inertia: 1.7e-6    # [kg m^2]: replaces the model's actuator.rotor_inertia

A value is a number in the unit above or a string ``'<number> <unit>'`` in
another unit of the same quantity (``UNITS``: e.g. ``'320 mN*m'``,
``'314 rad/s'``, ``'0.17 kg*cm^2'``). Numbers are YAML 1.2 (``1e-6`` is a
float). Every problem raises ``ValueError`` naming the file, the motor (its
name, else its entry number from 0) and the key: unreadable file, missing
or unknown key, a value that is not a number, non-finite, zero or negative
(rotor_inertia may be 0), an unknown unit, a peak torque below the rated
one, duplicated names.
"""

from dataclasses import dataclass
import math

from ..core.checks import MAX_MAGNITUDE
from ..core.yaml12 import read_yaml_file

#: Catalog key -> its quantity (plain numbers and units in ``_QUANTITY_UNITS``).
UNITS = {
    'rated_torque': 'torque',
    'peak_torque': 'torque',
    'max_speed': 'speed',
    'rotor_inertia': 'inertia',
}
#: Quantity -> (unit of a plain number, {unit: factor to that unit}).
_QUANTITY_UNITS = {
    'torque': ('N*m', {'N*m': 1.0, 'Nm': 1.0, 'mN*m': 1e-3, 'mNm': 1e-3, 'N*cm': 1e-2,
                       'Ncm': 1e-2, 'oz*in': 0.0070615518, 'lbf*in': 0.1129848290}),
    'speed': ('rpm', {'rpm': 1.0, 'rev/min': 1.0, '1/min': 1.0, 'rev/s': 60.0,
                      'rps': 60.0, 'rad/s': 60.0 / (2.0 * math.pi)}),
    'inertia': ('kg*m^2', {'kg*m^2': 1.0, 'kg*cm^2': 1e-4, 'kg*mm^2': 1e-6,
                           'g*cm^2': 1e-7, 'g*mm^2': 1e-9}),
}
KEYS = ('name',) + tuple(UNITS)


@dataclass(frozen=True)
class Motor:
    """One candidate motor: torques [N m], max_speed [rpm], rotor_inertia [kg m^2]."""

    name: str
    rated_torque: float
    peak_torque: float
    max_speed: float
    rotor_inertia: float


def _normalise_unit(unit):
    return (unit.replace(' ', '').replace('\u00b7', '*').replace('\u22c5', '*')
            .replace('.', '*').replace('\u00b2', '^2'))


class _Entry:
    """Reads one catalog entry, raising errors that name file, motor and key."""

    def __init__(self, source, index, data):
        self.source, self.index, self.data = source, index, data
        name = data.get('name') if isinstance(data, dict) else None
        self.label = f'motor {name!r}' if isinstance(name, str) and name.strip() \
            else f'motor entry {index}'

    def fail(self, key, problem):
        where = f'{self.label}: {key}' if key else self.label
        raise ValueError(f'{self.source}: {where}: {problem}')

    def name(self):
        value = self.data.get('name')
        if not (isinstance(value, str) and value.strip()):
            self.fail('name', f'expected a non-empty string, got {value!r} (quote it in YAML)')
        return value.strip()

    def value(self, key):
        """Return the value of ``key`` in the catalog's unit of its quantity (see ``UNITS``)."""
        raw = self.data[key]
        base, factors = _QUANTITY_UNITS[UNITS[key]]
        if isinstance(raw, str):
            number, _, unit = raw.strip().partition(' ')
            try:
                value = float(number)
            except ValueError:
                self.fail(key, f"expected a number or '<number> <unit>', got {raw!r}")
            unit = _normalise_unit(unit)
            if unit not in factors:
                self.fail(key, f'unknown unit {unit or "(none)"!r} for a {UNITS[key]} '
                          f'(known: {", ".join(factors)})')
            value *= factors[unit]
        elif isinstance(raw, bool) or not isinstance(raw, (int, float)):
            self.fail(key, f'expected a number [{base}], got {raw!r}')
        else:
            value = float(raw)
        if not math.isfinite(value):
            self.fail(key, f'must be finite, got {raw!r}')
        if value > MAX_MAGNITUDE:
            self.fail(key, f'must be at most {MAX_MAGNITUDE:g} {base}, got {raw!r}')
        if value < 0 or (value == 0 and key != 'rotor_inertia'):
            self.fail(key, f'must be {"non-negative" if key == "rotor_inertia" else "positive"}'
                      f', got {raw!r}')
        return value


def catalog_from_dict(data, source='<catalog>'):
    """Validate a catalog given as nested data (the YAML's structure); returns [Motor]."""
    if not isinstance(data, dict) or set(data) != {'motors'}:
        found = sorted(map(str, data)) if isinstance(data, dict) else type(data).__name__
        raise ValueError(f"{source}: expected one top-level key 'motors' (a list of motors), "
                         f'found {found}')
    entries = data['motors']
    if not isinstance(entries, list) or not entries:
        raise ValueError(f'{source}: motors: expected a non-empty list of motors, got '
                         f'{entries!r}')
    motors, seen = [], {}
    for index, item in enumerate(entries):
        entry = _Entry(source, index, item)
        if not isinstance(item, dict):
            entry.fail(None, f'expected a mapping with keys {", ".join(KEYS)}, got {item!r}')
        unknown = [str(k) for k in item if k not in KEYS]
        if unknown:
            entry.fail(unknown[0], f'unknown key (known: {", ".join(KEYS)})')
        for key in KEYS:
            if key not in item:
                entry.fail(key, 'missing')
        name = entry.name()
        if name in seen:
            entry.fail('name', f'duplicated (also entry {seen[name]})')
        seen[name] = index
        values = {key: entry.value(key) for key in UNITS}
        if values['peak_torque'] < values['rated_torque']:
            entry.fail('peak_torque', f'{values["peak_torque"]:g} N m is below rated_torque '
                       f'{values["rated_torque"]:g} N m')
        motors.append(Motor(name=name, **values))
    return motors


def load_catalog(path):
    """Read and validate a motor catalog YAML file; returns [Motor] (``ValueError`` if bad)."""
    data = read_yaml_file(path, 'motor catalog')
    return catalog_from_dict(data, source=str(path))
