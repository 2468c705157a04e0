"""Write docs/configuration.md (from the configuration dataclasses) and docs/cli.md (from --help).

python tools/make_config_reference.py          # rewrite both pages
python tools/make_config_reference.py --check  # exit 1 if a page is not current
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hoapcom.app.reference import cli_markdown, configuration_markdown

DOCS = Path(__file__).resolve().parents[1] / "docs"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="only check that the page is current")
    args = ap.parse_args(argv)
    stale = 0
    for name, text in (("configuration.md", configuration_markdown()), ("cli.md", cli_markdown())):
        page = DOCS / name
        if args.check:
            if not page.is_file() or page.read_text() != text:
                print(f"docs/{name} is stale: run python tools/make_config_reference.py")
                stale = 1
        else:
            page.write_text(text)
            print(f"wrote docs/{name}")
    return stale


if __name__ == "__main__":
    sys.exit(main())
