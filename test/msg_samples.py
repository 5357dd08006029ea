"""Deterministic sample values for every softfd message type, and converters.

A sample is a plain tree of dicts, lists and Python scalars, generated from
the message definition in the rosbags type store (so it follows the .msg
files). It converts to a rosbags message, to an rclpy message, and back from
either, so a round trip through DDS or a bag can be checked field by field.
Floats include NaN now and then (an occluded marker is NaN on the wire);
`first_difference` treats NaN as equal to NaN.
"""

from __future__ import annotations

import importlib
import math
import zlib

import numpy as np
from rosbags.typesys.base import Nodetype

INT_RANGES = {
    'int8': (-2**7, 2**7 - 1), 'uint8': (0, 2**8 - 1),
    'int16': (-2**15, 2**15 - 1), 'uint16': (0, 2**16 - 1),
    'int32': (-2**31, 2**31 - 1), 'uint32': (0, 2**32 - 1),
    'int64': (-2**63, 2**63 - 1), 'uint64': (0, 2**64 - 1),
}
NUMPY_DTYPES = {name: np.dtype(name) for name in INT_RANGES} | {
    'bool': np.dtype(bool), 'float32': np.dtype(np.float32), 'float64': np.dtype(np.float64)}
ALPHABET = list('abcdefghijklmnopqrstuvwxyz_ABCXYZ0123456789 -./:µé°')


def rng_for(seed: int, typename: str) -> np.random.Generator:
    """One generator per (seed, type): samples do not depend on generation order."""
    return np.random.default_rng([seed, zlib.crc32(typename.encode())])


def sample(store, typename: str, rng: np.random.Generator) -> dict:
    """Random field values for message ``typename`` (a rosbags type name)."""
    _, fields = store.fielddefs[typename]
    return {name: _value(store, desc, rng) for name, desc in fields}


def _value(store, desc, rng):
    kind, detail = desc
    if kind == Nodetype.BASE:
        return _base(detail[0], rng)
    if kind == Nodetype.NAME:
        return sample(store, detail, rng)
    element, length = detail
    count = length if kind == Nodetype.ARRAY else int(rng.integers(0, 4))
    return [_value(store, element, rng) for _ in range(count)]


def _base(name: str, rng: np.random.Generator):
    if name == 'bool':
        return bool(rng.random() < 0.5)
    if name in INT_RANGES:
        lo, hi = INT_RANGES[name]
        return int(rng.integers(lo, hi, endpoint=True, dtype=np.int64 if lo < 0 else np.uint64))
    if name in ('float32', 'float64'):
        if rng.random() < 0.05:
            return math.nan
        value = rng.normal() * 10.0 ** int(rng.integers(-6, 6))
        return float(np.float32(value)) if name == 'float32' else float(value)
    if name == 'string':
        return ''.join(rng.choice(ALPHABET, size=int(rng.integers(0, 16))))
    raise NotImplementedError(f'no sample generator for base type {name!r}')


# --- rosbags -----------------------------------------------------------------------
def to_rosbags(store, typename: str, values: dict):
    _, fields = store.fielddefs[typename]
    kwargs = {name: _to_rosbags(store, desc, values[name]) for name, desc in fields}
    return store.types[typename](**kwargs)


def _to_rosbags(store, desc, value):
    kind, detail = desc
    if kind == Nodetype.BASE:
        return value
    if kind == Nodetype.NAME:
        return to_rosbags(store, detail, value)
    (element_kind, element_detail), _ = detail
    if element_kind == Nodetype.BASE and element_detail[0] in NUMPY_DTYPES:
        return np.array(value, dtype=NUMPY_DTYPES[element_detail[0]])
    return [_to_rosbags(store, (element_kind, element_detail), v) for v in value]


def from_rosbags(store, typename: str, msg) -> dict:
    _, fields = store.fielddefs[typename]
    return {name: _plain(getattr(msg, name)) for name, _ in fields}


# --- rclpy -------------------------------------------------------------------------
def rclpy_class(typename: str):
    package, kind, name = typename.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


def to_rclpy(typename: str, values: dict):
    msg = rclpy_class(typename)()
    for name, slot in zip(msg.get_fields_and_field_types(), msg.SLOT_TYPES):
        setattr(msg, name, _to_rclpy(slot, values[name]))
    return msg


def _to_rclpy(slot, value):
    nested = getattr(slot, 'namespaces', None)
    if nested is not None:
        return to_rclpy('/'.join([*nested, slot.name]), value)
    element = getattr(slot, 'value_type', None)
    if element is not None and getattr(element, 'namespaces', None) is not None:
        return [_to_rclpy(element, v) for v in value]
    return value


def from_rclpy(msg) -> dict:
    return {name: _plain(getattr(msg, name)) for name in msg.get_fields_and_field_types()}


# --- comparison --------------------------------------------------------------------
def _plain(value):
    """Message values (numpy arrays, array.array, nested rclpy messages) as plain Python."""
    if hasattr(value, 'get_fields_and_field_types'):
        return from_rclpy(value)
    if hasattr(value, '__dataclass_fields__'):
        return {name: _plain(getattr(value, name)) for name in value.__dataclass_fields__
                if name != '__msgtype__' and not name.isupper()}
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (list, tuple)) or type(value).__name__ == 'array':
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _same_leaf(a, b) -> bool:
    """Exact equality of two scalars, with NaN equal to NaN."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return type(a) is type(b) and a == b


def first_difference(a, b, path: str = '') -> str | None:
    """Where two sample trees differ first (for assertion messages), or None."""
    if isinstance(a, dict) and isinstance(b, dict):
        if a.keys() != b.keys():
            return f'{path or "."}: fields {sorted(a)} != {sorted(b)}'
        for key in a:
            found = first_difference(a[key], b[key], f'{path}.{key}')
            if found:
                return found
        return None
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return f'{path}: length {len(a)} != {len(b)}'
        for i, (x, y) in enumerate(zip(a, b)):
            found = first_difference(x, y, f'{path}[{i}]')
            if found:
                return found
        return None
    return None if _same_leaf(a, b) else f'{path}: {a!r} != {b!r}'
