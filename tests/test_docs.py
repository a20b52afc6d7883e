"""The project's docs carry what its code and README cite (docs/NAME.md, and the section numbers given)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CITE = re.compile(r"docs/([A-Za-z0-9_-]+\.md)(?:,? section (\d+))?")


def _citations():
    for folder in ("sldv_core", "plugin", "examples", "benchmarks"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            for m in CITE.finditer(path.read_text(encoding="utf-8")):
                yield path.relative_to(ROOT), m.group(1), m.group(2)
    for m in CITE.finditer((ROOT / "README.md").read_text(encoding="utf-8")):
        yield Path("README.md"), m.group(1), m.group(2)


def test_cited_docs_and_sections_exist():
    cites = list(_citations())
    assert any(doc == "models.md" for _, doc, _ in cites), "the code should cite docs/models.md"
    missing = []
    for where, doc, section in cites:
        path = ROOT / "docs" / doc
        if not path.is_file():
            missing.append(f"{where}: docs/{doc} does not exist")
            continue
        if section is not None:
            headings = re.findall(r"^#+ (\d+)\.", path.read_text(encoding="utf-8"), flags=re.M)
            if section not in headings:
                missing.append(f"{where}: docs/{doc} has no section {section}")
    assert not missing, "\n".join(missing)


def test_docs_do_not_point_outside_the_repository():
    for path in sorted((ROOT / "docs").glob("*.md")):
        text = path.read_text(encoding="utf-8")
        assert "../shared" not in text and "shared/spec" not in text, f"{path.name} points outside the project"
