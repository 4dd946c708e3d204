"""JUnit XML of one or more results: one test suite per plan, one test case per judged measurement (and one for
the run itself, so an error is an <error>, not a silent pass); and a summary suite of judged measurements alone
(a campaign's)."""
from __future__ import annotations

import socket
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Iterable

from harness.measurements import Measurement
from harness.result import Result


def _case(suite: ET.Element, classname: str, name: str, time: float) -> ET.Element:
    return ET.SubElement(suite, "testcase", {"classname": classname, "name": name, "time": f"{time:.6f}"})


def junit_tree(results: Iterable[Result]) -> ET.ElementTree:
    root = ET.Element("testsuites")
    totals = {"tests": 0, "failures": 0, "errors": 0}
    for result in results:
        judged = [m for m in result.measurements if m.judged]
        wall = float(result.timing.get("wall_time") or 0.0)
        failures = sum(1 for m in judged if not m.passed) if result.verdict != "error" else 0
        errors = 1 if result.verdict == "error" else 0
        suite = ET.SubElement(root, "testsuite", {
            "name": result.plan, "tests": str(len(judged) + 1), "failures": str(failures), "errors": str(errors),
            "skipped": "0", "time": f"{wall:.6f}", "hostname": socket.gethostname() or "localhost",
        })
        properties = ET.SubElement(suite, "properties")
        for key, value in (("plan_sha256", result.plan_sha256), ("seed", str(result.seed)),
                           ("git", str(result.provenance.get("git"))), ("verdict", result.verdict)):
            ET.SubElement(properties, "property", {"name": key, "value": value})
        run_case = _case(suite, result.plan, "run", wall)
        if result.verdict == "error":
            ET.SubElement(run_case, "error", {"message": result.reason, "type": "RunError"}).text = result.reason
        for measurement in judged:
            case = _case(suite, result.plan, measurement.name + (f" [{measurement.id}]" if measurement.id else ""),
                         0.0)
            if result.verdict != "error" and not measurement.passed:
                text = measurement.describe()
                ET.SubElement(case, "failure", {"message": text, "type": "ExpectationFailed"}).text = text
        totals["tests"] += len(judged) + 1
        totals["failures"] += failures
        totals["errors"] += errors
    root.attrib.update({key: str(value) for key, value in totals.items()})
    return ET.ElementTree(root)


def write_junit(results: Iterable[Result], path: Path) -> None:
    write_tree(junit_tree(results), path)


def summary_tree(name: str, measurements: Iterable[Measurement], properties: dict[str, str],
                 time: float = 0.0) -> ET.ElementTree:
    """One suite of judged measurements (a campaign's summary): a test case each, a failure where one is unmet."""
    judged = [m for m in measurements if m.judged]
    failures = sum(1 for m in judged if not m.passed)
    root = ET.Element("testsuites", {"tests": str(len(judged)), "failures": str(failures), "errors": "0"})
    suite = ET.SubElement(root, "testsuite", {
        "name": name, "tests": str(len(judged)), "failures": str(failures), "errors": "0", "skipped": "0",
        "time": f"{time:.6f}", "hostname": socket.gethostname() or "localhost"})
    listed = ET.SubElement(suite, "properties")
    for key, value in properties.items():
        ET.SubElement(listed, "property", {"name": key, "value": value})
    for measurement in judged:     # a band is two cases of one name: each case says its side
        case = _case(suite, name, f"{measurement.name} {measurement.op} {measurement.limit:g}"
                     + (f" [{measurement.id}]" if measurement.id else ""), 0.0)
        if not measurement.passed:
            text = measurement.describe()
            ET.SubElement(case, "failure", {"message": text, "type": "ExpectationFailed"}).text = text
    return ET.ElementTree(root)


def write_tree(tree: ET.ElementTree, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    ET.indent(tree)
    tree.write(path, encoding="utf-8", xml_declaration=True)
