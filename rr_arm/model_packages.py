"""Package maps: where an arm's ``package://NAME/...`` URLs lead.

One Drake ``PackageMap`` per arm (``make_package_map``): Drake's own
``drake`` package, the shipped ``rr_arm`` package, the packages on
``ROS_PACKAGE_PATH`` (searched within bounds), every ``package.xml`` in the
model's folder and the folders above it, and the scenario's own
``arm.packages`` (which win). A package that only Drake's downloader has
(``drake_models``) is in no map: naming one is refused in one line that says
what Drake would download, before Drake is asked (``download_refusal``).
"""

import functools
import json
import os
from importlib import resources
from pathlib import Path

from pydrake.common import FindResourceOrThrow
from pydrake.multibody.parsing import PackageMap

from rr_arm.errors import RrArmError
from rr_arm.limits import (
    MAX_MANIFEST_BYTES,
    MAX_PACKAGE_SEARCH_DEPTH,
    MAX_PACKAGE_SEARCH_ENTRIES,
    shown,
    shown_text,
)
from rr_arm.model_messages import model_error
from rr_arm.model_reading import read_bounded, within


def rr_arm_package_xml():
    """The package.xml of the package ``rr_arm``: the Python package's folder.

    So package://rr_arm/models/... names the shipped models.
    """
    return str(resources.files("rr_arm") / "package.xml")


def check_packages(packages):
    """Raises unless every ``arm.packages`` entry has a name and names an existing folder."""
    for name, folder in packages.items():
        if not name or "/" in name:
            raise RrArmError(
                f"arm.packages: {shown(name)} cannot name a package; a package's name is not "
                f"empty and holds no '/'"
            )
        if not Path(folder).is_dir():
            raise RrArmError(
                f"arm.packages.{name}: must be a folder holding the package, "
                f"got {shown_text(folder)}"
            )


@functools.cache
def remote_packages():
    """The packages only Drake's downloader has, by name: the URL it would fetch first, or "".

    Drake's default PackageMap holds its own package, ``drake``, and these;
    Drake ships each one's download parameters as a JSON file.
    """
    urls = {}
    for name in sorted(set(PackageMap().GetPackageNames()) - {"drake"}):
        try:
            parameters = FindResourceOrThrow(f"drake/multibody/parsing/{name}.json")
            urls[name] = json.loads(Path(parameters).read_text())["urls"][0]
        except (RuntimeError, OSError, ValueError, KeyError, IndexError):
            urls[name] = ""
    return urls


def download_refusal(package, *, name, field_name="arm.model"):
    """The one-line RrArmError for a model that names a package only Drake's downloader has."""
    url = remote_packages()[package]
    return RrArmError(
        f"{field_name}: {shown_text(name)} names the package {package!r}, which Drake would "
        f"download{f' from {url}' if url else ''}; rr_arm downloads nothing: put the package "
        f"on this machine and name its folder in arm.packages"
    )


def make_package_map(packages=(), model_file=None):
    """The PackageMap that resolves an arm's package:// URLs (see the module docstring).

    It holds no package that Drake would download.

    Args:
        packages: (name, folder) pairs, the scenario's arm.packages.
        model_file: the model's file, whose folder and those above it are
            searched for package.xml files; None for none.

    Raises:
        RrArmError: a package.xml found is not a regular file of at most
            MAX_MANIFEST_BYTES, or Drake cannot read it.
    """
    package_map = PackageMap()
    for name in remote_packages():
        package_map.Remove(name)
    package_map.AddPackageXml(rr_arm_package_xml())
    if os.environ.get("ROS_PACKAGE_PATH"):
        package_map.AddMap(_ros_packages())
    if model_file is not None:
        for folder in Path(model_file).resolve().parents:
            manifest = folder / "package.xml"
            if os.path.lexists(manifest):
                _add_package_xml(package_map, manifest, field_name="arm.model")
    for name, folder in packages:
        if package_map.Contains(name):
            package_map.Remove(name)
        package_map.Add(name, str(Path(folder).resolve()))
    return package_map


def use_package_map(target, package_map):
    """Makes the PackageMap ``target`` (a Parser's) hold exactly ``package_map``'s packages.

    A Parser's own map holds the packages Drake would download.
    """
    for name in target.GetPackageNames():
        target.Remove(name)
    target.AddMap(package_map)


def _ros_packages():
    """The packages under ROS_PACKAGE_PATH's folders (those that do not exist are skipped).

    Raises:
        RrArmError: a package.xml there is not a regular file of at most
            MAX_MANIFEST_BYTES, does not parse or names no package.
    """
    package_map = PackageMap.MakeEmpty()
    manifests, _ = _ros_manifests(os.environ["ROS_PACKAGE_PATH"])
    for manifest in manifests:
        _add_package_xml(package_map, manifest, field_name="ROS_PACKAGE_PATH")
    return package_map


# Folders that hold no packages, only the system's view of itself.
_PSEUDO_FOLDERS = ("/proc", "/sys", "/dev")
# The files that keep ROS's tools (and Drake's PopulateFromRosPackagePath) out
# of their folder: a colcon workspace's build/ and install/ hold copies of its
# packages.
_IGNORE_MARKERS = frozenset({"AMENT_IGNORE", "CATKIN_IGNORE", "COLCON_IGNORE"})


@functools.lru_cache(maxsize=4)
def _ros_manifests(ros_package_path):
    """The package.xml files under ROS_PACKAGE_PATH's folders, searched once per value.

    Each entry is searched depth first, in the order of names, at most
    MAX_PACKAGE_SEARCH_DEPTH folders deep; a folder holding a package.xml
    is a package, and holds no other. As ROS's tools and Drake search, a
    folder holding an AMENT_IGNORE, CATKIN_IGNORE or COLCON_IGNORE and a
    hidden folder (.git) are skipped; so are folders seen before (through a
    link), /proc, /sys and /dev, and folders that cannot be read. The search
    stops after MAX_PACKAGE_SEARCH_ENTRIES entries in all.

    Returns:
        (manifests, skipped): the package.xml paths, and what the bounds
        left out ("" for nothing), for a message about a package not found.
    """
    manifests, seen, entries, deeper = [], set(), 0, None
    folders = [(Path(entry), 0) for entry in reversed(ros_package_path.split(os.pathsep)) if entry]
    while folders:
        folder, depth = folders.pop()
        real = os.path.realpath(folder)
        if real in seen or within(real, _PSEUDO_FOLDERS):
            continue
        seen.add(real)
        children = []
        try:
            with os.scandir(folder) as iterator:
                for child in iterator:
                    entries += 1
                    if entries > MAX_PACKAGE_SEARCH_ENTRIES:
                        skipped = (
                            f"the search of ROS_PACKAGE_PATH stopped after "
                            f"{MAX_PACKAGE_SEARCH_ENTRIES:,} entries, in {shown_text(folder)}"
                        )
                        return tuple(manifests), skipped
                    children.append(child)
        except OSError:
            continue
        names = {child.name for child in children}
        if names & _IGNORE_MARKERS:
            continue
        if "package.xml" in names:
            manifests.append(folder / "package.xml")
            continue
        subfolders = sorted(
            (child for child in children if not child.name.startswith(".") and _is_folder(child)),
            key=_name,
        )
        if subfolders and depth == MAX_PACKAGE_SEARCH_DEPTH:
            deeper = deeper or folder
            continue
        folders.extend((Path(child.path), depth + 1) for child in reversed(subfolders))
    skipped = ""
    if deeper is not None:
        skipped = (
            f"the search of ROS_PACKAGE_PATH goes {MAX_PACKAGE_SEARCH_DEPTH} folders deep, "
            f"not below {shown_text(deeper)}"
        )
    return tuple(manifests), skipped


def _is_folder(entry):
    try:
        return entry.is_dir()
    except OSError:
        return False


def _name(entry):
    return entry.name


def search_note():
    """What the bounded search of ROS_PACKAGE_PATH left out, as "; …", or ""."""
    value = os.environ.get("ROS_PACKAGE_PATH")
    skipped = _ros_manifests(value)[1] if value else ""
    return f"; {skipped}" if skipped else ""


def _add_package_xml(package_map, manifest, *, field_name):
    """Adds the package of a package.xml, the first of its name kept; one line if it is bad."""
    read_bounded(
        manifest, bound=MAX_MANIFEST_BYTES, field_name=field_name, what="the package manifest"
    )
    try:
        name = PackageMap.MakeEmpty()
        name.AddPackageXml(str(manifest))
    except RuntimeError as e:
        raise RrArmError(
            f"{field_name}: {shown_text(manifest)} is not a package.xml Drake can read: "
            f"{str(e).strip().splitlines()[0]}"
        ) from None
    (package,) = name.GetPackageNames()
    if not package_map.Contains(package):
        package_map.AddMap(name)


def resolve_url(package_map, url, *, field_name="arm.model"):
    """The file a package:// (or model://) URL names.

    Raises:
        RrArmError: the package is unknown, or only Drake's downloader has it.
    """
    package = url.split("://", 1)[-1].split("/", 1)[0]
    if not package_map.Contains(package) and package in remote_packages():
        raise download_refusal(package, name=url, field_name=field_name)
    try:
        return package_map.ResolveUrl(url)
    except RuntimeError as e:
        error = model_error(e, name=url, field_name=field_name, doing="cannot be found")
        raise RrArmError(f"{error}{search_note()}") from None
