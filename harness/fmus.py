"""Building, listing and validating the plant FMUs (CMake from fmus/ into build/fmus/, or any project using
fmus/cmake/AddFmu.cmake; fmpy's validator)."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import fmpy
from fmpy.validation import validate_fmu

from harness.plant import DEFAULT_FMU_DIR, PROJECT_ROOT, fmu_search_path

FMU_SOURCE_DIR = PROJECT_ROOT / "fmus"
CMAKE_BUILD_DIR = PROJECT_ROOT / "build" / "cmake"


class BuildError(RuntimeError):
    """CMake failed; the message holds the command and the tail of its output."""


def fmi_headers_dir() -> Path:
    """fmpy's c-code folder: the FMI 2.0 and 3.0 headers the FMUs compile against."""
    return Path(fmpy.__file__).parent / "c-code"


def build(output_dir: Path = DEFAULT_FMU_DIR, build_dir: Path = CMAKE_BUILD_DIR, jobs: int | None = None,
          quiet: bool = True) -> list[Path]:
    """Configure and build every FMU with CMake; returns the .fmu paths written."""
    return build_project(FMU_SOURCE_DIR, output_dir, build_dir, jobs, quiet)


def build_project(source_dir: Path, output_dir: Path, build_dir: Path, jobs: int | None = None,
                  quiet: bool = True) -> list[Path]:
    """Configure and build a CMake project whose FMUs use fmus/cmake/AddFmu.cmake (fmus/ itself, or a robot
    defined elsewhere); returns the .fmu paths in `output_dir`."""
    if shutil.which("cmake") is None:
        raise BuildError("cmake is not on PATH; install cmake (and a C compiler) to build the FMUs")
    configure = ["cmake", "-S", str(source_dir), "-B", str(build_dir),
                 f"-DFMI_HEADERS_DIR={fmi_headers_dir()}", f"-DFMU_OUTPUT_DIR={output_dir}"]
    compile_ = ["cmake", "--build", str(build_dir), "--parallel", str(jobs or os.cpu_count() or 1)]
    for command in (configure, compile_):
        result = subprocess.run(command, capture_output=quiet, text=True)
        if result.returncode != 0:
            tail = "\n".join(((result.stdout or "") + (result.stderr or "")).splitlines()[-30:])
            raise BuildError(f"{' '.join(command)} failed:\n{tail}")
    return list_fmus([Path(output_dir)])


def list_fmus(folders: list[Path] | None = None) -> list[Path]:
    """Every .fmu below the search folders, sorted."""
    found: list[Path] = []
    for folder in folders or fmu_search_path():
        if folder.is_dir():
            found.extend(sorted(folder.rglob("*.fmu")))
    return found


def validate(paths: list[Path]) -> dict[Path, list[str]]:
    """fmpy's validator on each FMU: problems per path (empty list = clean)."""
    return {path: list(validate_fmu(str(path))) for path in paths}


def ensure_built() -> list[Path]:
    """The FMUs, building them first when none are found (tests and first runs on a clean clone)."""
    return list_fmus() or build()


def main_build(_args) -> int:
    try:
        for path in build(quiet=not _args.verbose):
            print(path)
    except BuildError as error:
        print(f"harness fmus build: {error}", file=sys.stderr)
        return 3
    return 0


def main_list(_args) -> int:
    for path in list_fmus():
        print(path)
    return 0


def main_validate(_args) -> int:
    paths = list_fmus()
    if not paths:
        print("harness fmus validate: no FMUs found (run `harness fmus build`)", file=sys.stderr)
        return 1
    failed = False
    for path, problems in validate(paths).items():
        print(f"{path}: {'ok' if not problems else f'{len(problems)} problem(s)'}")
        for problem in problems:
            print(f"  {problem}")
        failed |= bool(problems)
    return 1 if failed else 0
