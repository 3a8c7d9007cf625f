"""Step layouts of scenes: full, test split (history only) and long (WOMD's training_20s), per the scene's timeline.

A scene's `timeline` (schema/timeline.py) names its dataset's layout; the WOMD layout is described here, Argoverse 2's
is the same with 110 steps, current index 49 and a 50-step test split (and no long scenes).

- Full: 91 steps, current index 10 (10 history steps, the current one, 80 future steps): inputs and ground truth.
- History only: 11 steps, current index 10, the layout of the test split's Scenario protos (and of a tf.Example
  whose future is all invalid, which the reader cuts to it): inputs, no ground truth. Inputs only ever read the
  history and current steps, so a history-only scene gives exactly the inputs of the full scene it was cut from.
- Long: more than 91 steps (training_20s has about 200, 20 s at 10 Hz). Rasterized only as 91-step windows
  (`windows`): window w starts at step w * stride of the long scene; its steps start .. start + 90 become steps
  0 .. 90 of a full scene, so its history is start .. start + 9, its current step start + 10 and its future
  start + 11 .. start + 90. Its id is `window_id(scenario_id, start)`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..schema.timeline import WOMD, Timeline
from .scenario import Scenario, TrafficLights, Tracks

HISTORY_ONLY_STEPS = WOMD.history_only_steps  # 11: steps 0..10, the WOMD test split's Scenario layout
NUM_STEPS = WOMD.num_steps  # 91: WOMD's full layout, and the length of a window of a long WOMD scene
WINDOW_OPTION = "--window-stride"  # the rasterize option (RasterizeJobConfig.window_stride) that cuts long scenes


def has_future(s: Scenario) -> bool:
    """Whether `s` holds the future steps ground truth needs (its timeline's full layout)."""
    t = s.timeline
    return s.num_steps == t.num_steps and s.current_time_index == t.current_step


def is_history_only(s: Scenario) -> bool:
    """Whether `s` has its timeline's test-split layout: the history steps and the current one, nothing after."""
    t = s.timeline
    return s.num_steps == t.history_only_steps and s.current_time_index == t.current_step


def layout_problem(num_steps: int, current_time_index: int, timeline: Timeline = WOMD) -> str | None:
    """Why a scene of `num_steps` steps with this current index cannot be rasterized as it is (None if it can)."""
    expected = timeline.layout_problem(num_steps, current_time_index)
    if expected is not None and timeline == WOMD and num_steps > NUM_STEPS:
        return (f"{expected}; a longer scene (training_20s has about 200 steps) is rasterized as {NUM_STEPS}-step "
                f"windows with `occflow-data rasterize {WINDOW_OPTION} N`")
    return expected


def is_long(s: Scenario) -> bool:
    """Whether `s` is a long WOMD scene (training_20s) that `windows` cuts into full scenes."""
    return s.timeline == WOMD and s.num_steps > NUM_STEPS


def _steps(s: Scenario, steps: slice) -> tuple[np.ndarray, Tracks, TrafficLights]:
    tr = s.tracks
    tracks = Tracks(**{f.name: getattr(tr, f.name)[:, steps] if getattr(tr, f.name).ndim == 2 else getattr(tr, f.name)
                       for f in dataclasses.fields(tr)})
    tl = s.traffic_lights
    lights = TrafficLights(lane_ids=tl.lane_ids[steps], states=tl.states[steps], stop_points=tl.stop_points[steps],
                           valid=tl.valid[steps])
    return s.timestamps[steps], tracks, lights


def history_only(s: Scenario) -> Scenario:
    """The test-split form of a scene: its steps up to and including the current one (copies, `s` is kept).

    Traffic-light slots stay as they are (their padding is the widest step of the whole scene).
    """
    t = s.timeline
    if s.current_time_index != t.current_step or s.num_steps < t.history_only_steps:
        raise ValueError(f"history_only needs current index {t.current_step} and at least {t.history_only_steps} "
                         f"steps, got {s.num_steps} steps with current index {s.current_time_index}")
    timestamps, tracks, lights = _steps(s, slice(0, t.history_only_steps))
    copy = lambda a: np.array(a, copy=True)  # noqa: E731 - slices would keep the whole scene alive
    tracks = Tracks(**{f.name: copy(getattr(tracks, f.name)) for f in dataclasses.fields(tracks)})
    lights = TrafficLights(**{f.name: copy(getattr(lights, f.name)) for f in dataclasses.fields(lights)})
    return dataclasses.replace(s, timestamps=copy(timestamps), tracks=tracks, traffic_lights=lights)


def window_starts(num_steps: int, stride: int) -> list[int]:
    """First steps of the 91-step windows of a scene of `num_steps` steps: 0, stride, 2 stride, ... while the
    window fits (start + 91 <= num_steps)."""
    if not isinstance(stride, int) or stride < 1:
        raise ValueError(f"window stride must be an integer >= 1, got {stride!r}")
    return list(range(0, num_steps - NUM_STEPS + 1, stride))


def window_id(scenario_id: str, start: int) -> str:
    """The id of a window's sample: the scene id, "-w" and the window's first step (3 digits), e.g. "ab12-w050".

    Distinct windows of a scene get distinct ids, and a WOMD id (16 hex digits) with this suffix is still a safe
    name (schema.ids.SAFE_ID) for files and shard keys.
    """
    return f"{scenario_id}-w{start:03d}"


def windows(s: Scenario, stride: int) -> list[tuple[int, Scenario]]:
    """(start, window) of every 91-step window of a long scene (see the module docstring); [] if none fits.

    Each window is a full scene (current index 10) whose id is `window_id(s.scenario_id, start)`; sdc_index,
    tracks_to_predict, objects_of_interest and the map are the long scene's.
    """
    out = []
    for start in window_starts(s.num_steps, stride):
        timestamps, tracks, lights = _steps(s, slice(start, start + NUM_STEPS))
        out.append((start, dataclasses.replace(
            s, scenario_id=window_id(s.scenario_id, start), timestamps=timestamps, current_time_index=WOMD.current_step,
            tracks=tracks, traffic_lights=lights,
        )))
    return out


def timeline_problem(s: Scenario, timeline: Timeline) -> str | None:
    """Why `s` cannot be rasterized at a grid preset for `timeline` (another dataset's layout); None if it can."""
    if s.timeline == timeline:
        return None
    from ..schema.grids import grids_for_timeline

    return (f"scenario {s.scenario_id!r} comes from {s.timeline.dataset} ({s.num_steps} steps, current index "
            f"{s.current_time_index}), but the grid preset is for {timeline.dataset} scenes; use --grid "
            f"{' or '.join(grids_for_timeline(s.timeline))}")
