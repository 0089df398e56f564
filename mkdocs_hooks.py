"""MkDocs hook: the docstrings' Sphinx roles (:func:`x`, :class:`~a.B`) shown as plain code in the API pages."""

import re

ROLE = re.compile(r":(?:func|class|mod|meth|attr|data|exc|obj):(<code>)~?")


def on_page_content(html, page, config, files):
    return ROLE.sub(r"\1", html)
