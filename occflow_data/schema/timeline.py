"""Step layouts of the datasets: where the current step is, which steps the inputs read, when the waypoints fall.

Defined once here and carried by every grid preset (schema/grids.py), so the rasterizer, the metadata, the metrics,
the model and the pictures all take the waypoint count and the steps from the dataset they work on:

- WOMD: 91 steps at 10 Hz, current index 10 (10 history steps, the current one, 80 future steps); 8 waypoints,
  one a second, at steps 20, 30, ..., 90; the test split holds steps 0..10 only.
- Argoverse 2 (motion forecasting): 110 steps at 10 Hz, current index 49 (50 observed steps, 60 future); 6
  waypoints at steps 59, 69, ..., 109; the test split holds steps 0..49 only.

Both read their inputs from the last 11 steps up to the current one (the 98-channel table of schema/channels.py
has 11 history steps); agents valid at one of those steps are "observed", the others "occluded".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .channels import INPUT_3D_TIME_STEPS


@dataclass(frozen=True)
class Timeline:
    """The step layout of a dataset's scenes.

    Fields:
        name: "womd" or "av2" (the TIMELINES key).
        dataset: the dataset's name, for messages and metadata.
        current_step: index of the current step in a full scene.
        num_waypoints: ground-truth waypoints after the current step.
        steps_per_waypoint: steps from one waypoint to the next (and from the current step to the first).
        steps_per_second: the scenes' sampling rate.
        num_history_steps: steps the inputs read, ending at the current one (the channel table's 11).
        full_layout / test_layout: names of the splits with and without a future, for messages.
    """

    name: str
    dataset: str
    current_step: int
    num_waypoints: int
    steps_per_waypoint: int = 10
    steps_per_second: int = 10
    num_history_steps: int = INPUT_3D_TIME_STEPS
    full_layout: str = "training, validation"
    test_layout: str = "test split"

    def __post_init__(self) -> None:
        if self.num_history_steps != INPUT_3D_TIME_STEPS:
            raise ValueError(f"timeline {self.name!r}: the input channels hold {INPUT_3D_TIME_STEPS} history steps, "
                             f"got num_history_steps={self.num_history_steps}")
        if self.current_step + 1 < self.num_history_steps or min(self.num_waypoints, self.steps_per_waypoint) < 1:
            raise ValueError(f"timeline {self.name!r}: inconsistent steps {self}")

    @property
    def num_steps(self) -> int:
        """Steps of a full scene: the history, the current step and the future up to the last waypoint."""
        return self.current_step + self.num_waypoints * self.steps_per_waypoint + 1

    @property
    def history_only_steps(self) -> int:
        """Steps of a test-split scene: 0 .. current_step."""
        return self.current_step + 1

    @property
    def input_steps(self) -> slice:
        """The steps the inputs read: the last num_history_steps up to and including the current one."""
        return slice(self.current_step - self.num_history_steps + 1, self.current_step + 1)

    @property
    def render_steps(self) -> np.ndarray:
        """int64 [K + 1]: the current step and the step of every waypoint (what ground truth draws)."""
        return self.current_step + self.steps_per_waypoint * np.arange(self.num_waypoints + 1)

    @property
    def waypoint_steps(self) -> list[int]:
        """The step of each waypoint k = 0..K-1."""
        return [int(s) for s in self.render_steps[1:]]

    @property
    def seconds_per_waypoint(self) -> float:
        return self.steps_per_waypoint / self.steps_per_second

    def layout_problem(self, num_steps: int, current_time_index: int) -> str | None:
        """Why a scene of `num_steps` steps with this current index does not have one of this timeline's layouts
        (None if it has)."""
        if current_time_index == self.current_step and num_steps in (self.num_steps, self.history_only_steps):
            return None
        return (f"expected {self.num_steps} steps ({self.full_layout}) or {self.history_only_steps} steps "
                f"({self.test_layout}) with current index {self.current_step}, got {num_steps} steps with current "
                f"index {current_time_index}")

    def to_metadata(self) -> dict:
        """Every number of the timeline, for documents (metadata.json says them through its grid and ground_truth
        sections)."""
        return {"name": self.name, "dataset": self.dataset, "num_steps": self.num_steps,
                "current_step": self.current_step, "num_history_steps": self.num_history_steps,
                "history_only_steps": self.history_only_steps, "num_waypoints": self.num_waypoints,
                "steps_per_waypoint": self.steps_per_waypoint, "steps_per_second": self.steps_per_second,
                "waypoint_steps": self.waypoint_steps}


WOMD = Timeline(name="womd", dataset="Waymo Open Motion Dataset", current_step=10, num_waypoints=8)
AV2 = Timeline(name="av2", dataset="Argoverse 2 motion forecasting", current_step=49, num_waypoints=6,
               full_layout="train, val", test_layout="test split")
TIMELINES: dict[str, Timeline] = {t.name: t for t in (WOMD, AV2)}


def timeline_from_numbers(num_waypoints: int, current_step: int, waypoint_steps: list[int] | None = None,
                          steps_per_second: int = 10) -> Timeline:
    """The known timeline with these numbers (as a dataset's metadata records them); ValueError if none has them."""
    for t in TIMELINES.values():
        if (t.num_waypoints, t.current_step, t.steps_per_second) == (num_waypoints, current_step, steps_per_second) \
                and (waypoint_steps is None or list(waypoint_steps) == t.waypoint_steps):
            return t
    raise ValueError(f"no known timeline has {num_waypoints} waypoints at steps {waypoint_steps} with current step "
                     f"{current_step} at {steps_per_second} Hz; known: "
                     + ", ".join(f"{t.name} ({t.num_waypoints} waypoints, current step {t.current_step})"
                                 for t in TIMELINES.values()))
