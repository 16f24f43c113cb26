"""
The README's parameter table, rendered from :data:`~.parameters.PARAMETERS`.

``python -m dr_stereo_ros.readme_tables`` writes it into ``README.md`` between its
markers, so the parameter table in the code stays the single source.
"""

from __future__ import annotations

from typing import Iterable, List, Union

from .parameters import PARAMETERS, ParameterSpec

HEADER = ('| parameter | default | range / choices | live | description |\n'
          '| --- | --- | --- | --- | --- |')


def _number(value: Union[int, float]) -> str:
    """Write a bound without an exponent or a needless ``.0`` (1e6 -> 1000000)."""
    if float(value).is_integer():
        return str(int(value))
    return repr(float(value))


def _default(spec: ParameterSpec) -> str:
    """Write a default as it is written in a ROS 2 YAML params file."""
    value = spec.default
    if isinstance(value, bool):
        return '`true`' if value else '`false`'
    if isinstance(value, str):
        return f'`{value}`' if value else "`''`"
    return f'`{value!r}`'


def _range(spec: ParameterSpec) -> str:
    """Write the allowed values: choices, a numeric range, or the type."""
    if spec.choices:
        return ', '.join(f'`{choice}`' for choice in spec.choices)
    if isinstance(spec.default, bool):
        return 'bool'
    if isinstance(spec.default, str):
        return 'string'
    low = '−∞' if spec.minimum is None else _number(spec.minimum)
    high = '∞' if spec.maximum is None else _number(spec.maximum)
    return f'{low} – {high}'


def _cell(text: str) -> str:
    """Escape what would end a Markdown table cell."""
    return text.replace('|', '\\|').replace('\n', ' ')


def parameter_table(specs: Iterable[ParameterSpec] = PARAMETERS) -> str:
    """
    Return the Markdown table of ``specs``, one row per parameter, in table order.

    Columns: name, default, range or choices, live (changeable while the node
    runs) or read-only (a restart), description.
    """
    rows: List[str] = [HEADER]
    for spec in specs:
        live = 'read-only' if spec.read_only else 'live'
        rows.append(f'| `{spec.name}` | {_default(spec)} | {_range(spec)} | {live} | '
                    f'{_cell(spec.description)} |')
    return '\n'.join(rows)
