"""Write the generated pages of the documentation (called by ``conf.py``)."""

from __future__ import annotations

import shutil
from pathlib import Path

from laksa_ocp.docgen.site_pages import write_generated_pages


def generate(target: Path) -> None:
    """(Re)write ``target``: reference pages, model pages and the tutorials."""
    if target.exists():
        shutil.rmtree(target)
    write_generated_pages(target, Path(__file__).resolve().parent.parent)
