"""Semantic checks of a canonical scenario: what the rasterizer needs beyond dtypes and shapes (SPEC §7)."""

from __future__ import annotations

import numpy as np

from ..errors import ScenarioValidationError
from ..schema.ids import check_scenario_id
from .scenario import Scenario
from .steps import layout_problem

_TRACK_VALUES = ("x", "y", "z", "length", "width", "height", "heading", "velocity_x", "velocity_y")

# Plausible ranges of the values of a valid state (far wider than WOMD's, docs/BAD_INPUT.md): outside them a value
# is an error in the data, and the rasterizers' approximations (pixel coordinates, float32 trig) stop agreeing.
MAX_COORD_M = 1e6  # |x|, |y|, |z| of states, map points and traffic-light stop points (WOMD: within ~10 km)
MAX_BOX_M = 100.0  # length, width, height (WOMD: up to ~25 m)
MAX_SPEED_MPS = 1000.0  # |velocity_x|, |velocity_y| (WOMD: below ~50 m/s)
MAX_HEADING_RAD = 64.0  # |heading| (WOMD: within about 2.5 pi)
TRACK_VALUE_RANGES = {
    "x": (-MAX_COORD_M, MAX_COORD_M), "y": (-MAX_COORD_M, MAX_COORD_M), "z": (-MAX_COORD_M, MAX_COORD_M),
    "length": (0.0, MAX_BOX_M), "width": (0.0, MAX_BOX_M), "height": (0.0, MAX_BOX_M),
    "heading": (-MAX_HEADING_RAD, MAX_HEADING_RAD),
    "velocity_x": (-MAX_SPEED_MPS, MAX_SPEED_MPS), "velocity_y": (-MAX_SPEED_MPS, MAX_SPEED_MPS),
}


def scenario_problems(s: Scenario) -> list[str]:
    """Every reason `s` cannot be rasterized, as precise sentences; empty when it is fine."""
    try:
        s.validate()
    except (TypeError, ValueError) as e:
        return [f"malformed arrays: {e}"]
    problems = []
    id_problem = check_scenario_id(s.scenario_id)
    if id_problem is not None:
        problems.append(id_problem)
    tr = s.tracks
    layout = layout_problem(s.num_steps, s.current_time_index, s.timeline)
    if layout is not None:
        problems.append(layout)
    if tr.num_objects == 0:
        problems.append("no agents: the scenario has no tracks")
    if s.sdc_index < 0:
        problems.append("no SDC: sdc_track_index is missing")
    elif s.sdc_index >= tr.num_objects:
        problems.append(f"no SDC: sdc_track_index {s.sdc_index} is out of range for {tr.num_objects} tracks")
    elif not 0 <= s.current_time_index < s.num_steps or not tr.valid[s.sdc_index, s.current_time_index]:
        problems.append(
            f"SDC (track {s.sdc_index}, id {int(tr.ids[s.sdc_index])}) is not valid at the current step "
            f"{s.current_time_index}"
        )
    for name in _TRACK_VALUES:
        values = getattr(tr, name)
        lo, hi = TRACK_VALUE_RANGES[name]
        finite = np.isfinite(values)
        for bad, what in ((tr.valid & ~finite, "non-finite"), (tr.valid & finite & ((values < lo) | (values > hi)),
                                                               f"implausible (outside [{lo:g}, {hi:g}])")):
            if bad.any():
                a, t = np.argwhere(bad)[0]
                more = int(bad.sum()) - 1
                problems.append(
                    f"{what} {name} in a valid state: track {a} (id {int(tr.ids[a])}) step {t}"
                    + ("" if what == "non-finite" else f" is {float(values[a, t]):g}")
                    + (f" and {more} more" if more else "")
                )
    if not np.all(np.isfinite(s.timestamps)):
        problems.append(f"non-finite timestamps at steps {np.flatnonzero(~np.isfinite(s.timestamps)).tolist()[:5]}")
    if s.map.num_points and not np.all(np.isfinite(s.map.points)):
        e = int(s.map.point_element[np.flatnonzero(~np.isfinite(s.map.points).all(axis=1))[0]])
        problems.append(f"non-finite map points in element {e} (id {int(s.map.ids[e])})")
    elif s.map.num_points and np.abs(s.map.points).max() > MAX_COORD_M:
        e = int(s.map.point_element[np.flatnonzero((np.abs(s.map.points) > MAX_COORD_M).any(axis=1))[0]])
        problems.append(f"implausible map points (a coordinate beyond {MAX_COORD_M:g} m) in element {e} "
                        f"(id {int(s.map.ids[e])})")
    lights = s.traffic_lights
    stop = lights.stop_points
    if np.any(lights.valid & ~np.isfinite(stop).all(axis=-1)):
        problems.append("non-finite traffic-light stop points")
    elif np.any(lights.valid & (np.abs(stop) > MAX_COORD_M).any(axis=-1)):
        problems.append(f"implausible traffic-light stop points (a coordinate beyond {MAX_COORD_M:g} m)")
    out_of_range = (s.tracks_to_predict < 0) | (s.tracks_to_predict >= tr.num_objects)
    if out_of_range.any():
        problems.append(
            f"tracks_to_predict rows {s.tracks_to_predict[out_of_range].tolist()} out of range for "
            f"{tr.num_objects} tracks"
        )
    return problems


def validate_scenario(s: Scenario) -> None:
    """Raise if `s` breaks an invariant the rasterizer relies on.

    Raises:
        ScenarioValidationError: naming the source file and record (when known) and every problem found.
    """
    problems = scenario_problems(s)
    if problems:
        src = s.source
        raise ScenarioValidationError(
            f"scenario {s.scenario_id!r}: " + "; ".join(problems),
            *(src.location() if src else ()),
        )
