"""The sdist carries what the tests need, and the wheel the package data.

Builds from a copy of the checkout in a temporary directory, so that setuptools' `build/` and
`rr_arm.egg-info/` never land in the repository. The expected files come from `git ls-files`,
so the test follows new files without being edited.
"""

import shutil
import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
# What the tests read from the sdist: the suite, its data, the notebooks it executes, the
# diagrams and docs it compares; and the package with its data.
SHIPPED_FOLDERS = ["tests", "notebooks", "diagrams", "docs", "rr_arm"]
SHIPPED_FILES = ["README.md", "pyproject.toml", "LICENSE"]
PACKAGE_DATA = ["scenarios.yaml", "package.xml", "models/*.urdf"]
# The warnings the packaging configuration once gave (`project.license` as a table, a data
# folder missing from `packages`).
CONFIGURATION_WARNINGS = ["`project.license`", "is absent from the `packages` configuration"]
# What setuptools writes next to a project it builds in place.
BUILD_LEFTOVERS = ["build", "dist", "rr_arm.egg-info"]


def git(*args):
    return subprocess.run(
        ["git", "-C", str(ROOT), *args], capture_output=True, text=True, timeout=30
    )


def leftovers():
    return {
        name: (ROOT / name).exists() and (ROOT / name).stat().st_mtime_ns
        for name in BUILD_LEFTOVERS
    }


def git_files(*args):
    listed = git("ls-files", "-z", *args)
    assert listed.returncode == 0, listed.stderr
    # Deleted but not yet staged files are listed; the build cannot ship them.
    return sorted(name for name in listed.stdout.split("\0") if (ROOT / name).is_file())


@pytest.fixture(scope="module")
def checkout():
    if shutil.which("git") is None:
        pytest.skip("git is not installed, so the files the sdist must carry are unknown")
    toplevel = git("rev-parse", "--show-toplevel")
    if toplevel.returncode != 0 or Path(toplevel.stdout.strip()).resolve() != ROOT:
        pytest.skip(f"{ROOT} is not a git checkout (an unpacked sdist?), so there is no file list")
    return ROOT


@pytest.fixture(scope="module")
def built(checkout, tmp_path_factory):
    """The sdist and the wheel built from it, as `pip install` from an index would."""
    build = pytest.importorskip("build", reason="`build` (in the test extra) is not installed")
    source = tmp_path_factory.mktemp("source")
    # What a clone would hold: the tracked files and the new ones, not the ignored output.
    for name in git_files("--cached", "--others", "--exclude-standard"):
        (source / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / name, source / name)
    # Offline with the test environment's setuptools when it is new enough, otherwise in an
    # isolated environment that pip fills from the index.
    requires = build.ProjectBuilder(source).build_system_requires
    unmet = [chain for requirement in requires for chain in build.check_dependency(requirement)]
    isolation = ["--no-isolation"] if not unmet else []
    dist = tmp_path_factory.mktemp("dist")
    before = leftovers()
    # Without --sdist or --wheel, build makes the sdist, then the wheel from the unpacked sdist.
    result = subprocess.run(
        [sys.executable, "-m", "build", *isolation, "--outdir", str(dist), str(source)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    output = result.stdout + result.stderr
    assert result.returncode == 0, output[-4000:]
    assert leftovers() == before, "the build wrote into the checkout"
    (sdist,) = dist.glob("rr_arm-*.tar.gz")
    (wheel,) = dist.glob("rr_arm-*.whl")
    return sdist, wheel, output


def test_the_sdist_carries_what_the_tests_need(checkout, built):
    sdist, _, _ = built
    with tarfile.open(sdist) as archive:
        names = archive.getnames()
    # Every member sits under the one folder `rr_arm-<version>/`.
    top = {name.split("/", 1)[0] for name in names}
    assert top == {sdist.name.removesuffix(".tar.gz")}
    shipped = {name.split("/", 1)[1] for name in names if "/" in name}
    expected = git_files("--cached", "--", *SHIPPED_FOLDERS) + SHIPPED_FILES
    # A guard on the file list itself: an empty list would pass vacuously.
    assert "tests/conftest.py" in expected and "rr_arm/scenarios.yaml" in expected
    missing = [name for name in expected if name not in shipped]
    assert not missing, f"not in the sdist (MANIFEST.in, or package-data): {missing}"


def test_the_wheel_carries_the_package_data(checkout, built):
    _, wheel, _ = built
    with zipfile.ZipFile(wheel) as archive:
        names = set(archive.namelist())
    expected = sorted(
        path.relative_to(ROOT).as_posix()
        for pattern in PACKAGE_DATA
        for path in (ROOT / "rr_arm").glob(pattern)
    )
    assert any(name.startswith("rr_arm/models/") for name in expected)
    missing = [name for name in expected if name not in names]
    assert not missing, f"add to [tool.setuptools.package-data]: {missing}"


def test_the_build_gives_no_configuration_warning(checkout, built):
    _, _, output = built
    lines = [
        line for line in output.splitlines() if any(text in line for text in CONFIGURATION_WARNINGS)
    ]
    assert not lines, "\n".join(lines)


def test_the_license_ships_in_the_sdist_and_the_wheel(checkout, built):
    sdist, wheel, _ = built
    text = (ROOT / "LICENSE").read_text()
    assert text.startswith("BSD 3-Clause License")
    with tarfile.open(sdist) as archive:
        (member,) = [name for name in archive.getnames() if name.endswith("/LICENSE")]
        assert archive.extractfile(member).read().decode() == text
    with zipfile.ZipFile(wheel) as archive:
        (member,) = [name for name in archive.namelist() if name.endswith("licenses/LICENSE")]
        assert archive.read(member).decode() == text
