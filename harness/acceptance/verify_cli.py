"""`harness acceptance verify PACK.zip`: checks an evidence pack against its MANIFEST.sha256 (exit 0 every file
matches, 1 a file changed, is missing or unlisted or the manifest is broken, 2 not a readable zip)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from harness.acceptance.pack import MANIFEST, open_problem, verify_pack

PROG = "harness acceptance verify"


def add_verify_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("pack", metavar="PACK.zip", type=Path, help="the evidence pack to check")


def main_verify(args: argparse.Namespace) -> int:
    path = Path(args.pack)
    problem = open_problem(path)
    if problem is not None:
        print(f"{PROG}: {path}: {problem}", file=sys.stderr)
        return 2
    report = verify_pack(path)
    if report.ok:
        print(f"OK: {report.matched} files match {MANIFEST}")
        return 0
    for kind, names in (("changed", report.changed), ("missing", report.missing), ("unlisted", report.unlisted),
                        ("problem", report.problems)):
        for name in names:
            print(f"{kind}: {name}")
    return 1
