"""docs/index.md, the site's front page: the README with its links made relative to docs/
(a test checks that the two agree). Run: .venv/bin/python scripts/docs_index.py"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def index_of(readme: str) -> str:
    return readme.replace("](docs/", "](")


def main() -> None:
    out = ROOT / "docs" / "index.md"
    out.write_text(index_of((ROOT / "README.md").read_text()))
    print(f"wrote {out}", file=sys.stderr)


if __name__ == "__main__":
    main()
