"""
Described settings: configuration dataclass fields that carry their own description.

A field made with ``setting(default, description)`` is an ordinary dataclass field;
its description (units, meaning, what 0 or NaN stands for) is kept in the field's
metadata, so the node that exposes the dataclass as ROS parameters and anyone who
reads the code see the same words.

>>> from dataclasses import dataclass, fields
>>> @dataclass(frozen=True)
... class Example:
...     period_s: float = setting(0.1, 'Period (s).')
>>> description(fields(Example)[0])
'Period (s).'
"""

from __future__ import annotations

from dataclasses import Field, field
from typing import Any, Optional

#: Metadata key of a field's description.
DESCRIPTION = 'description'


def setting(default: Any, text: str) -> Any:
    """Return a dataclass field with ``default`` whose description is ``text``."""
    return field(default=default, metadata={DESCRIPTION: text})


def description(f: Field) -> Optional[str]:
    """Return the description of a dataclass field, or None when it has none."""
    return f.metadata.get(DESCRIPTION)
