"""The arm's URDF, with its link lengths as parameters, and how to add it to a plant."""

import math
import xml.etree.ElementTree as ET
from importlib import resources

from pydrake.multibody.parsing import Parser

from rr_arm.errors import RrArmError

# Each link's mass in the URDF (kg); the inertia is that of a uniform rod.
LINK_MASS = 1.0
EE_FRAME_NAME = "ee"
JOINT_NAMES = ("joint1", "joint2")


def models_directory():
    """The folder holding ``rr_arm.urdf`` and its ``package.xml``."""
    return resources.files("rr_arm") / "models"


def arm_urdf(*, link_lengths):
    """Returns the URDF text of the arm with the given link lengths (m).

    The shipped URDF is for 0.5 m links; this rewrites joint2's origin, the
    ``ee`` frame and each link's visual and inertial so that one file describes
    every arm.
    """
    lengths = [float(length) for length in link_lengths]
    if len(lengths) != 2 or not all(0 < length < math.inf for length in lengths):
        raise RrArmError(
            f"link_lengths: need two positive lengths in metres, got {list(link_lengths)}"
        )
    robot = ET.fromstring((models_directory() / "rr_arm.urdf").read_text())
    for name, length in zip(("link1", "link2"), lengths, strict=True):
        link = robot.find(f"link[@name='{name}']")
        link.find("inertial/origin").set("xyz", f"{length / 2!r} 0 0")
        inertia = link.find("inertial/inertia")
        rod = LINK_MASS * length**2 / 12.0
        inertia.set("iyy", repr(rod))
        inertia.set("izz", repr(rod))
        for visual in link.findall("visual"):
            cylinder = visual.find("geometry/cylinder")
            origin = visual.find("origin")
            if cylinder is not None:
                cylinder.set("length", repr(length))
                origin.set("xyz", f"{length / 2!r} 0 0")
            elif origin is not None:
                # The sphere that marks the tip of the link.
                origin.set("xyz", f"{length!r} 0 0")
    robot.find("joint[@name='joint2']/origin").set("xyz", f"{lengths[0]!r} 0 0")
    robot.find(f"frame[@name='{EE_FRAME_NAME}']").set("xyz", f"{lengths[1]!r} 0 0")
    return ET.tostring(robot, encoding="unicode")


def AddArm(*, plant, link_lengths, model_name="rr_arm"):
    """Adds the arm to ``plant`` (not yet finalized) and returns its model instance.

    Args:
        plant: a MultibodyPlant that is not finalized.
        link_lengths: [L1, L2] in metres.
        model_name: the model instance's name, to add more than one arm.
    """
    parser = Parser(plant, model_name)
    parser.package_map().AddPackageXml(str(models_directory() / "package.xml"))
    (model,) = parser.AddModelsFromString(arm_urdf(link_lengths=link_lengths), "urdf")
    return model
