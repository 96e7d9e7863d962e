"""Write (``--write``) or check (``--check``) docs/config-reference.md, the configuration reference
generated from the code that validates the YAML (:mod:`cnc_ilc.config.reference`), from the
embedded bc5.yaml and the configs of ``configs/`` (between them they read every key)."""

from __future__ import annotations

import argparse
from pathlib import Path

from cnc_ilc.config import default_config_text
from cnc_ilc.config.reference import reference_markdown

ROOT = Path(__file__).resolve().parent.parent
PAGE = ROOT / "docs" / "config-reference.md"


def page() -> str:
    texts = [(default_config_text(), "<embedded bc5.yaml>")]
    texts += [(p.read_text(encoding="utf-8"), str(p)) for p in sorted((ROOT / "configs").glob("*.yaml"))]
    return reference_markdown(texts)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = ap.add_mutually_exclusive_group(required=True)
    mode.add_argument("--write", action="store_true")
    mode.add_argument("--check", action="store_true")
    opts = ap.parse_args(argv)
    text = page()
    if opts.check:
        if not PAGE.exists() or PAGE.read_text(encoding="utf-8") != text:
            print(f"{PAGE.relative_to(ROOT)} is not what the code says (make docs regenerates it)")
            return 1
        return 0
    if not PAGE.exists() or PAGE.read_text(encoding="utf-8") != text:
        tmp = PAGE.with_suffix(".md.tmp")
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(PAGE)
        print(f"wrote {PAGE.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
