"""Writing one run's outputs: result.json, junit.xml and report.html beside its CAN log and traces, each written
once, all from the same result record."""
from __future__ import annotations

from pathlib import Path

from harness.outputs.junit import write_junit
from harness.outputs.report import report_from_files
from harness.result import Result, write_result_json


def write_outputs(result: Result, out_dir: Path) -> Path:
    """The run's folder `out_dir/<plan>/` with every sink written; the result's artifacts name them."""
    folder = out_dir / result.plan
    result.artifacts.update({"result": str(folder / "result.json"), "junit": str(folder / "junit.xml"),
                             "report": str(folder / "report.html")})
    write_result_json(result, folder / "result.json")
    write_junit([result], folder / "junit.xml")
    (folder / "report.html").write_text(report_from_files(result.as_json(), result.golden, step=result.step))
    return folder
