"""Robot models that work offline: the Franka Panda of ``example-robot-data``.

Drake's own ``package://drake_models/...`` Panda downloads at run time, so the
belief stack uses the ``panda_collision.urdf`` of the ``example-robot-data``
package (installed with pip / cmeel), whose collision geometry is spheres and
cylinders. Its visual meshes are COLLADA (.dae) files, which Drake's renderers
ignore, so :func:`AddPanda` replaces every ``<visual>`` by a copy of the link's
collision geometry (the cameras then see the robot the belief stack models)
or strips them.
"""

from __future__ import annotations

import os
import sys
import xml.etree.ElementTree as ElementTree
from pathlib import Path

from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex

from drake_belief.errors import InvalidParameterError

# The Panda's hand frame (its z axis along the fingers' approach), as planners of hand passes take it.
PANDA_HAND_FRAME = "panda_hand"
# The hand of panda_collision.urdf: a capsule along the hand frame's y axis,
# PANDA_HAND_CAPSULE_OFFSET below the frame's origin (towards the fingers), radius
# PANDA_HAND_RADIUS, PANDA_HAND_HALF_LENGTH from its centre to either end; the
# fingertips are PANDA_HAND_FINGERTIP_DEPTH below the origin (for capsule_swept_cells).
PANDA_HAND_CAPSULE_OFFSET = 0.03
PANDA_HAND_RADIUS = 0.05
PANDA_HAND_HALF_LENGTH = 0.125
PANDA_HAND_HALF_SEGMENT = PANDA_HAND_HALF_LENGTH - PANDA_HAND_RADIUS
PANDA_HAND_FINGERTIP_DEPTH = 0.118
_PANDA_RELATIVE = Path("share/example-robot-data/robots/panda_description/urdf/panda_collision.urdf")


def _candidate_prefixes() -> list[Path]:
    prefixes = []
    if os.environ.get("EXAMPLE_ROBOT_DATA_PREFIX"):
        prefixes.append(Path(os.environ["EXAMPLE_ROBOT_DATA_PREFIX"]))
    try:
        import cmeel  # type: ignore[import-not-found]

        prefixes.append(Path(cmeel.__file__).resolve().parent.parent / "cmeel.prefix")
    except ImportError:
        pass
    for entry in sys.path:
        if entry:
            prefixes.append(Path(entry) / "cmeel.prefix")
    prefixes += [Path(sys.prefix), Path(sys.base_prefix), Path("/usr/local"), Path("/opt/openrobots"), Path("/usr")]
    # The cmeel prefix is usually also a sys.path entry's, and sys.prefix often sys.base_prefix: each once.
    return list(dict.fromkeys(prefix.resolve() for prefix in prefixes))


def panda_urdf_path() -> Path:
    """Path of ``panda_collision.urdf`` from the installed ``example-robot-data``.

    Looks in ``$EXAMPLE_ROBOT_DATA_PREFIX``, the ``cmeel.prefix`` folder of each
    ``sys.path`` entry (where pip installs cmeel packages), then ``sys.prefix``
    and the usual system prefixes.

    Raises:
        FileNotFoundError: example-robot-data is not installed (the message
            lists where it looked).
    """
    searched = []
    for prefix in _candidate_prefixes():
        path = prefix / _PANDA_RELATIVE
        if path.is_file():
            return path
        searched.append(str(path))
    raise FileNotFoundError(
        "panda_collision.urdf of example-robot-data not found (pip install example-robot-data); looked in: "
        + ", ".join(searched)
    )


def panda_urdf_text(*, visuals: str = "collision", model_name: str = "panda") -> str:
    """The Panda URDF with its mesh visuals replaced (``"collision"``) or removed (``"none"``).

    Also drops the ``<safety_controller>`` tags that Drake warns about.
    """
    if visuals not in ("collision", "none"):
        raise InvalidParameterError(f"visuals must be 'collision' or 'none', got {visuals!r}")
    root = ElementTree.parse(panda_urdf_path()).getroot()
    root.set("name", model_name)
    for link in root.iter("link"):
        for visual in list(link.findall("visual")):
            link.remove(visual)
        if visuals == "collision":
            for collision in link.findall("collision"):
                visual = ElementTree.SubElement(link, "visual")
                for child in collision:
                    visual.append(child)
                material = ElementTree.SubElement(visual, "material", name="panda_white")
                ElementTree.SubElement(material, "color", rgba="0.9 0.9 0.9 1")
    for joint in root.iter("joint"):
        for tag in joint.findall("safety_controller"):
            joint.remove(tag)
    return ElementTree.tostring(root, encoding="unicode")


def AddPanda(
    plant: MultibodyPlant,
    *,
    model_name: str = "panda",
    visuals: str = "collision",
    weld_to_world: bool = True,
) -> ModelInstanceIndex:
    """Adds the example-robot-data Panda (7 arm joints, 2 finger joints) to a plant.

    Args:
        plant: a MultibodyPlant, not yet finalised (registered with a SceneGraph
            if its geometry is wanted).
        model_name: the model instance's name (must be unique in the plant).
        visuals: ``"collision"`` draws the collision spheres and cylinders as
            the visual geometry (seen by cameras and Meshcat); ``"none"`` adds
            no visual geometry.
        weld_to_world: weld ``panda_link0`` to the world at the origin.

    The collision pair panda_link1 / panda_link3, which overlaps at the home
    pose in ``panda_collision.urdf``, is filtered.

    Returns:
        The new model instance.
    """
    text = panda_urdf_text(visuals=visuals, model_name=model_name)
    # panda_collision.urdf's link1 and link3 collision shapes overlap by 4.4 cm at the home pose, so
    # a SceneGraphCollisionChecker reports the arm in self-collision there: that pair is filtered
    # here, with Drake's URDF collision filter groups.
    drake = "http://drake.mit.edu"
    ElementTree.register_namespace("drake", drake)
    root = ElementTree.fromstring(text)
    group = ElementTree.SubElement(root, f"{{{drake}}}collision_filter_group", name="panda_link1_link3")
    for link in ("panda_link1", "panda_link3"):
        ElementTree.SubElement(group, f"{{{drake}}}member", link=link)
    ElementTree.SubElement(group, f"{{{drake}}}ignored_collision_filter_group", name="panda_link1_link3")
    text = ElementTree.tostring(root, encoding="unicode")
    (instance,) = Parser(plant).AddModelsFromString(text, "urdf")
    if weld_to_world:
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("panda_link0", instance))
    return instance


__all__ = [
    "PANDA_HAND_CAPSULE_OFFSET",
    "PANDA_HAND_FINGERTIP_DEPTH",
    "PANDA_HAND_FRAME",
    "PANDA_HAND_HALF_LENGTH",
    "PANDA_HAND_HALF_SEGMENT",
    "PANDA_HAND_RADIUS",
    "AddPanda",
    "panda_urdf_path",
    "panda_urdf_text",
]
