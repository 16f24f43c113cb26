"""Plain-text ``--help`` for the command-line tools, from their reStructuredText docstrings."""

import re
from typing import Optional

# :role:`text` or :domain:role:`text`, e.g. :class:`StereoCalibration`.
_ROLE = re.compile(r':[A-Za-z]+(?::[A-Za-z]+)?:`([^`]+)`')
# ``literal``, then `interpreted text` (what is left once literals are gone).
_LITERAL = re.compile(r'``(.+?)``')
_INTERPRETED = re.compile(r'`([^`]+)`')
# 'Examples::' (a literal block follows) reads 'Examples:'; a lone '::' line goes.
_BLOCK_MARKER = re.compile(r'(?<=\S)::$', re.MULTILINE)
_LONE_MARKER = re.compile(r'^[ \t]*::[ \t]*\n?', re.MULTILINE)


def plain_text(text: str) -> str:
    """
    Return ``text`` without reST inline markup (roles keep their text, ``::`` becomes ``:``).

    Indentation and line breaks are kept, so literal blocks still read as such.
    """
    text = _ROLE.sub(_role_text, text)
    text = _LITERAL.sub(r'\1', text)
    text = _INTERPRETED.sub(r'\1', text)
    text = _LONE_MARKER.sub('', text)
    return _BLOCK_MARKER.sub(':', text)


def _role_text(match: 're.Match[str]') -> str:
    target = match.group(1)
    return target[1:].rsplit('.', 1)[-1] if target.startswith('~') else target


def doc_description(doc: Optional[str]) -> Optional[str]:
    """Return a docstring's first paragraph as one plain-text line, or None (also for None)."""
    if not doc or not doc.strip():
        return None
    summary = doc.strip().split('\n\n', 1)[0]
    return plain_text(' '.join(summary.split()))
