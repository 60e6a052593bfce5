"""The dissertation's five experiments (SPEC section 8) as :class:`Scenario` data, plus
two on TIAGo (any URDF: the bring-your-own-robot example).

Parameters the dissertation does not give (total x range of the PMM runs, control
period, gains k0, w0, k, the pick-and-place geometry) are our choices, stated here and
in docs/results.md.
"""

from __future__ import annotations

import math

from ..errors import InvalidValueError, choices
from ..trajectories.segments import Arc, Line
from .config import Gains, Scenario, SegmentSpec, SineSpec

__all__ = ["SCENARIOS", "get_scenario", "scenario_names"]

_RAD = math.pi / 180
_UP = (0.0, -1.0, 0.0)  # heading +x, turning about −y lifts the tangent toward +z

#: TIAGo's start: arm_1..arm_7 [deg]
TIAGO_ARM_DEG = (60.0, -12.0, -91.0, 81.0, 35.0, -51.0, -58.0)
#: TIAGo's end-effector path and base track (both scenarios)
TIAGO_EE = SineSpec(4.0, y=(0.2, 2.0), z=(0.08, 2.0))
TIAGO_TRACK = SineSpec(4.0, y=(-0.15, 2.0))

SPHERICAL_VARIANTS = {
    "ee-first-1": {"priority": "ee-first", "terms": 1},
    "ee-first-12": {"priority": "ee-first", "terms": 2},
    "ee-first-all": {"priority": "ee-first", "terms": None},
    "platform-first-all": {"priority": "platform-first", "terms": None},
}
TRACK_VARIANTS = {
    "predefined": {"translation": "predefined"},
    "ln": {"translation": "ln"},
    "mm": {"translation": "mm"},
}

SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario(
            name="pmm-spherical",
            robot="pmm",
            title="PMM dual trajectory with D and alpha (spherical control variables)",
            chapter="§5.6",
            arm_deg=(0.0, 60.0, 100.0),
            ee=SineSpec(9.0, y=(-0.9, 3.0)),
            track=SineSpec(9.0, y=(-2.0, 9.0)),
            control="spherical",
            ee_rows=("x", "y"),
            spherical=("D", "alpha"),
            planar=True,
            d_max=2.0,
            reach=(0.9 * 1.8, 0.4),  # Eq. 5.17 at 90 % of the arm's full stretch
            avoid_limits=False,
            gains=Gains(k0=0.1, w0=0.01, w0_lower=0.1, gpm=10.0, measure="arm"),
            variants={**SPHERICAL_VARIANTS, "platform-first-all": {"priority": "platform-first"}},
            default_variant="ee-first-all",
            claims=(
                "EE first: term 1 tracks the EE while the platform wanders and the "
                "manipulability drops; terms 1+2 follow the platform until infeasible "
                "(x ≈ 3-7 m); all terms have the highest manipulability. Platform first: "
                "platform always tracked, EE as close as possible."
            ),
        ),
        Scenario(
            name="wmra-spherical",
            robot="wmra",
            title="WMRA dual trajectory with D, alpha, beta; orientation held",
            chapter="§8.3.1, §9.6.1",
            arm_deg=(45.0, 90.0, 90.0, 90.0, 0.0, 0.0, 90.0),
            ee=SineSpec(6.0, y=(0.7, 5.0), z=(0.1, 5.0)),
            track=SineSpec(6.0, y=(-0.2, 2.5)),
            control="spherical",
            spherical=("D", "alpha"),
            d_max=1.5,
            # under "sns": the arm kept off its stretched elbow (w down to 6e-7 without)
            manipulability_floor=1e-3,
            gains=Gains(k0=0.1, w0=0.001, w0_lower=0.01, gpm=5.0, measure="arm"),
            variants={
                **SPHERICAL_VARIANTS,
                "platform-first-all": {
                    "priority": "platform-first",
                    "spherical": ("D", "alpha", "beta"),
                },
            },
            default_variant="ee-first-all",
            claims=(
                "EE first: EE exact in position and orientation, wheelchair error where "
                "infeasible (x ≈ 0.5-3.5 m); all terms highest manipulability. Wheelchair "
                "first: wheelchair exact, EE as close as possible."
            ),
        ),
        Scenario(
            name="pmm-track",
            robot="pmm",
            title="PMM end-effector path with the platform free along a track",
            chapter="§6.4",
            arm_deg=(-90.0, 45.0, 30.0),
            ee=SineSpec(7.5, y=(-2.3, 2.5)),
            track=SineSpec(7.5, y=(0.65, 2.4)),
            control="track",
            ee_rows=("x", "y"),
            avoid_limits=False,
            gains=Gains(k0=0.1, w0=0.01, gpm=1.0, measure="stack"),
            variants=TRACK_VARIANTS,
            default_variant="mm",
            claims=(
                "predefined fails to track in four regions; LN tracks except two singular "
                "spots; MM tracks everywhere with the highest manipulability; platform "
                "speed varies and reverses."
            ),
        ),
        Scenario(
            name="wmra-track",
            robot="wmra",
            title="WMRA end-effector path with the wheelchair free along a track",
            chapter="§8.3.2",
            arm_deg=(90.0, 0.0, -90.0, -90.0, 30.0, 90.0, 0.0),
            ee=SineSpec(7.0, y=(-0.2, 3.5), z=(-0.25, 3.5)),
            track=SineSpec(7.0, y=(-0.5, 6.0)),
            control="track",
            gains=Gains(k0=0.1, w0=0.001, gpm=1.0, measure="stack"),
            variants=TRACK_VARIANTS,
            default_variant="mm",
            claims=(
                "predefined fails (EE error, mostly in xy); LN and MM track both without "
                "error; MM highest manipulability and highest wheelchair speed."
            ),
        ),
        Scenario(
            name="wmra-pick-place",
            robot="wmra",
            title="WMRA pick and place around obstacles: lines and arcs, track control",
            chapter="§9.6.2",
            arm_deg=(165.0, 60.0, -45.0, 90.0, 150.0, 80.0, 65.0),
            ee=SegmentSpec(
                (
                    Line(0.6),
                    Arc(0.4, 35 * _RAD),  # detour left to the object
                    Arc(0.4, -35 * _RAD),
                    Line(0.3),  # grasp
                    Arc(0.25, 40 * _RAD, _UP),  # rise over the obstacle
                    Arc(0.25, -40 * _RAD, _UP),
                    Line(0.8),
                    Arc(0.25, -40 * _RAD, _UP),
                    Arc(0.25, 40 * _RAD, _UP),
                    Arc(0.4, 35 * _RAD),  # detour left to the shelf
                    Arc(0.4, -35 * _RAD),
                    Line(0.3),  # place
                    Line(0.9),
                )
            ),
            track=SegmentSpec(
                (
                    Line(1.2),
                    Arc(1.5, 20 * _RAD),  # around the wheelchair's obstacle
                    Arc(1.5, -20 * _RAD),
                    Line(2.5),
                )
            ),
            step=0.002,
            control="track",
            joint_limits="pick-place",
            gains=Gains(k0=0.1, w0=0.001, gpm=1.0, measure="stack"),
            variants=TRACK_VARIANTS,
            default_variant="mm",
            claims=(
                "predefined fails (loses orientation at the grasp, then position); LN and "
                "MM succeed; MM higher manipulability."
            ),
        ),
        # Bring your own robot: TIAGo (example-robot-data), not a dissertation experiment.
        # Torso locked at 0.15 m, PMB2 wheel geometry read from its URDF, a start
        # configuration with the tool 0.69 m ahead at 0.76 m height and every joint at
        # least 30 deg inside its limits.
        Scenario(
            name="tiago-spherical",
            robot="tiago",
            title="TIAGo dual trajectory with D and alpha (bring-your-own-robot example)",
            chapter="-",
            arm_deg=TIAGO_ARM_DEG,
            ee=TIAGO_EE,
            track=TIAGO_TRACK,
            control="spherical",
            spherical=("D", "alpha"),
            d_max=1.0,  # the start is at D = 0.96 m (D from the platform origin)
            gains=Gains(k0=0.1, w0=0.001, w0_lower=0.01, gpm=5.0, measure="arm"),
            variants=SPHERICAL_VARIANTS,
            default_variant="ee-first-all",
            claims=(
                "not in the dissertation: end-effector first keeps the tool on its path "
                "while the base gives way; base first keeps the base on its path."
            ),
        ),
        Scenario(
            name="tiago-track",
            robot="tiago",
            title="TIAGo end-effector path with the base free along a track (example)",
            chapter="-",
            arm_deg=TIAGO_ARM_DEG,
            ee=TIAGO_EE,
            track=TIAGO_TRACK,
            control="track",
            gains=Gains(k0=0.1, w0=0.001, gpm=1.0, measure="stack"),
            variants=TRACK_VARIANTS,
            default_variant="mm",
            claims=(
                "not in the dissertation: the base's speed along the track is solved "
                "(LN / MM) and the tool tracks; a predefined base speed fails."
            ),
        ),
    )
}


def scenario_names() -> list[str]:
    """Names accepted by :func:`get_scenario` and ``wmra run``."""
    return list(SCENARIOS)


def get_scenario(name: str) -> Scenario:
    """The scenario called ``name``.

    Raises:
        InvalidValueError: Unknown name (the message lists the valid ones).
    """
    try:
        return SCENARIOS[name]
    except KeyError:
        raise InvalidValueError(
            f"unknown scenario {name!r}; valid choices: {choices(SCENARIOS)}"
        ) from None
