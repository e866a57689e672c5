"""diagnostic_msgs/DiagnosticArray from plain dictionaries (there is no diagnostic_updater)."""

from __future__ import annotations

from typing import Any, Mapping, Sequence, Union

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from std_msgs.msg import Header

#: Level names accepted in a status dictionary, with their DiagnosticStatus values.
LEVELS = {'ok': 0, 'warn': 1, 'error': 2, 'stale': 3}


def _level(value: Union[int, str, bytes]) -> bytes:
    if isinstance(value, bytes):
        number = value[0] if len(value) == 1 else -1
    elif isinstance(value, str):
        number = LEVELS.get(value.lower(), -1)
    else:
        number = int(value)
    if number not in LEVELS.values():
        raise ValueError(f'level must be one of {", ".join(LEVELS)} or 0..3, got {value!r}')
    return bytes([number])


def _text(value: Any) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return f'{value:.6g}'
    return str(value)


def diagnostic_status(status: Mapping[str, Any]) -> DiagnosticStatus:
    """
    Build one DiagnosticStatus from a dictionary.

    Parameters
    ----------
    status : mapping
        ``{'name': str, 'level': 'ok'|'warn'|'error'|'stale' or 0..3, 'message': str,
        'hardware_id': str, 'values': {key: value}}``; only 'name' is required (level
        defaults to 'ok'); values are written as text (floats with 6 significant digits,
        booleans as true/false), in mapping order.

    Raises
    ------
    ValueError
        for an unknown level or a missing name.

    """
    if not status.get('name'):
        raise ValueError('a diagnostic status needs a name')
    return DiagnosticStatus(
        level=_level(status.get('level', 'ok')), name=str(status['name']),
        message=str(status.get('message', '')), hardware_id=str(status.get('hardware_id', '')),
        values=[KeyValue(key=str(key), value=_text(value))
                for key, value in dict(status.get('values', {})).items()])


def diagnostic_array(statuses: Union[Mapping[str, Any], Sequence[Mapping[str, Any]]],
                     header: Header) -> DiagnosticArray:
    """
    Build a DiagnosticArray from one status dictionary or a sequence of them.

    Parameters
    ----------
    statuses : mapping or sequence of mappings
        Status dictionaries, as :func:`diagnostic_status`.
    header : std_msgs/Header
        Message header (the stamp of the report).

    """
    if isinstance(statuses, Mapping):
        statuses = [statuses]
    return DiagnosticArray(header=header, status=[diagnostic_status(s) for s in statuses])
