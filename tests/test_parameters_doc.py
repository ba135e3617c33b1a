"""docs/parameters.md is what the nodes declare: regenerated from the declarations, it is unchanged."""

import sys
from pathlib import Path

TOOLS = Path(__file__).resolve().parents[1] / 'tools'
sys.path.insert(0, str(TOOLS))

import parameters_doc  # noqa: E402


def test_the_parameters_document_is_current():
    assert parameters_doc.DOC.read_text() == parameters_doc.document(), \
        'docs/parameters.md is out of date: run python tools/parameters_doc.py'

