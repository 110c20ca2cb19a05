"""Message classes by type name (``sensor_msgs/msg/Image``); imports the generated modules."""

from __future__ import annotations

import importlib


def message_class(msgtype: str):
    """The rosidl Python class of ``pkg/msg/Name`` (or ``pkg/Name``); ValueError if unknown."""
    parts = msgtype.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or parts[1] != 'msg':
        raise ValueError(f'not a message type name: {msgtype!r} (expected pkg/msg/Name)')
    pkg, _, name = parts
    try:
        module = importlib.import_module(f'{pkg}.msg')
        return getattr(module, name)
    except (ImportError, AttributeError):
        raise ValueError(f'message type {msgtype!r} is not installed') from None
