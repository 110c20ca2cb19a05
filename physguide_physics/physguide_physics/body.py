"""Body files (ROS-free): the ``bodies/<id>.json`` that ``physguide data build`` writes, read and
written in one place, and compared (a recorded run and the body given for its export).

Format: ``{"height": m, "mass": kg, "offsets": {joint: [x, y, z] m, ...}}`` (the rest offset of
each canonical joint from its parent, :class:`~.humanoid.BodyDims`), and ``"ankle": m`` (the ankle
joint's height above the sole) where a fitted body's differs from the standard proportion."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .humanoid import BodyDims, HumanoidError


def body_to_dict(dims: BodyDims) -> dict:
    out = {'height': float(dims.height), 'mass': float(dims.mass),
           'offsets': {k: np.asarray(v, float).tolist() for k, v in dims.offsets.items()}}
    if dims.ankle is not None:
        out['ankle'] = float(dims.ankle)
    return out


def body_from_dict(data: dict, source: str = 'body') -> BodyDims:
    try:
        return BodyDims(float(data['height']), float(data['mass']),
                        {k: np.asarray(v, float) for k, v in data['offsets'].items()},
                        ankle=float(data['ankle']) if data.get('ankle') is not None else None)
    except (KeyError, TypeError, ValueError, AttributeError) as err:
        raise HumanoidError(f'{source}: not a body file (needs height, mass and offsets): {err}') from None


def body_to_json(dims: BodyDims) -> str:
    return json.dumps(body_to_dict(dims), indent=1)


def body_from_json(path: str | Path) -> BodyDims:
    """The body of a ``bodies/<id>.json`` file; HumanoidError naming the file when it is none."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except OSError as err:
        raise HumanoidError(f'{path}: cannot read the body file: {err.strerror or err}') from None
    except json.JSONDecodeError as err:
        raise HumanoidError(f'{path}: not JSON: {err}') from None
    return body_from_dict(data, str(path))


def load_body(path: str | Path | None, height: float = 1.75, mass: float = 0.0) -> BodyDims:
    """The body of ``path`` when given, else the standard body of ``height`` (and ``mass``; 0: BMI 22)."""
    if path:
        return body_from_json(path)
    return BodyDims.standard(float(height), float(mass) if mass and mass > 0 else None)


def body_difference(a: BodyDims, b: BodyDims) -> float:
    """Largest difference (m) between two bodies: height and every joint offset."""
    diff = max(abs(a.height - b.height), abs(a.ankle_height - b.ankle_height))
    for k in set(a.offsets) | set(b.offsets):
        if k not in a.offsets or k not in b.offsets:
            return float('inf')
        diff = max(diff, float(np.abs(np.asarray(a.offsets[k]) - np.asarray(b.offsets[k])).max()))
    return diff


def describe(dims: BodyDims) -> str:
    return f'{dims.height:.2f} m, {dims.mass:.1f} kg'
