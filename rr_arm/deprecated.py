"""Old names of the public API, kept working with a DeprecationWarning.

Each says what replaces it. ``rr_arm/__init__.py`` exports these under the old
names; nothing inside rr_arm calls them.
"""

import warnings

from rr_arm.closed_loop import MakeClosedLoop as _MakeClosedLoop
from rr_arm.design import make_design
from rr_arm.law_systems import TvlqrLaw
from rr_arm.laws import synthesize
from rr_arm.scenario import Scenario

# Law classes that every law became: a TrackingLaw (rr_arm.laws), evaluated
# by TvlqrLaw or the compiled systems (rr_arm.law_systems).
REMOVED = {
    name: "every law is now data, a TrackingLaw (rr_arm.laws.synthesize), evaluated by "
    "rr_arm.TvlqrLaw or inside rr_arm.TvlqrController; see docs/design.md"
    for name in ("HeldKnotLaw", "PathLaw", "FiniteHorizonLaw", "SampledLaw")
}


def _warn(old, new):
    warnings.warn(f"{old} is deprecated: use {new}", DeprecationWarning, stacklevel=3)


def MakeClosedLoop(design):
    """rr_arm.closed_loop.MakeClosedLoop, which also takes a Scenario (deprecated)."""
    if isinstance(design, Scenario):
        _warn("MakeClosedLoop(scenario)", "MakeClosedLoop(make_design(scenario))")
        design = make_design(design)
    return _MakeClosedLoop(design)


def MakeTvlqrLaw(*, config, kinematics, path, joint_path, knot_period):
    """The TvlqrLaw LeafSystem of the law that ``config`` names (deprecated)."""
    _warn("MakeTvlqrLaw", "TvlqrLaw(law=rr_arm.laws.synthesize(config, ...))")
    return TvlqrLaw(
        law=synthesize(
            config, path=path, kinematics=kinematics, joint_path=joint_path, knot_period=knot_period
        )
    )


def removed_name(name):
    """The module ``__getattr__`` of rr_arm: a removed name says what replaced it."""
    if name in REMOVED:
        raise AttributeError(f"rr_arm.{name} was removed: {REMOVED[name]}")
    raise AttributeError(f"module 'rr_arm' has no attribute {name!r}")
