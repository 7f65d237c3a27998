"""People files: where each person is over a run, and how a tracker reports them.

Format (YAML; positions in the robot's base frame, m; times in s from the start of the motion)::

    tracker: {rate_hz: 30, latency_s: 0.05}   # optional (these defaults); silent_from_s: the
                                              # tracker stops reporting from then on (a fault)
    people:
      - name: visitor
        radius_m: 0.25
        height_m: 1.8
        path:                                 # linear between the timed points, held after the last
          - {t: 0.0, x: 2.5, y: -1.0}
          - {t: 2.0, x: 0.9, y: 0.0}
        leave_s: 9.0                          # optional: gone from then on

A person is there from the first point's ``t`` (absent before: a person who arrives) until
``leave_s``.  A tracker samples every ``1/rate_hz`` s and its sample reaches the monitor
``latency_s`` later.  A bad file raises ``ValueError`` with one line naming the entry.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import List, Optional, Sequence, Tuple, Union

from constrained_smc_ros.core.separation import Person


@dataclass(frozen=True)
class PersonPath:
    """One person: name, capsule size (m), timed points ``(t, x, y)`` and the time they leave."""

    name: str
    radius_m: float
    height_m: float
    path: Tuple[Tuple[float, float, float], ...]
    leave_s: float = math.inf

    def at(self, t_s: float) -> Optional[Person]:
        """The person at ``t_s`` (s), or None when not there."""
        path = self.path
        if t_s < path[0][0] or t_s >= self.leave_s:
            return None
        for (t0, x0, y0), (t1, x1, y1) in zip(path, path[1:]):
            if t_s < t1:
                f = (t_s - t0) / (t1 - t0)
                return Person(x0 + f * (x1 - x0), y0 + f * (y1 - y0), self.radius_m, self.height_m)
        _, x, y = path[-1]
        return Person(x, y, self.radius_m, self.height_m)


@dataclass(frozen=True)
class PeopleTrack:
    """The people of a file and the tracker that reports them."""

    people: Tuple[PersonPath, ...]
    rate_hz: float = 30.0
    latency_s: float = 0.05
    silent_from_s: float = math.inf
    source: str = "<people>"

    def at(self, t_s: float) -> List[Person]:
        """Everyone there at ``t_s`` (s), where they truly are."""
        return [p for p in (q.at(t_s) for q in self.people) if p is not None]

    def sample(self, t_s: float) -> Tuple[float, List[Person]]:
        """What the monitor has at ``t_s``: the newest tracker sample that has arrived (its time,
        s, and the people then), ``(-inf, [])`` before the first."""
        last = min(t_s - self.latency_s, self.silent_from_s)
        if last < 0.0:
            return -math.inf, []
        k = math.floor(last * self.rate_hz + 1e-9)
        t_k = k / self.rate_hz
        return t_k, self.at(t_k)


def _number(entry: str, key: str, value, low: float, strict: bool) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if not math.isfinite(v) or v < low or (strict and v == low):
        raise ValueError(f"{entry}: {key} must be a number {'>' if strict else '>='} {low:g}, got {value!r}")
    return v


def parse_people(doc, source: str = "<people>") -> PeopleTrack:
    """A :class:`PeopleTrack` from a parsed document; ``ValueError`` naming the entry."""
    if not isinstance(doc, dict) or not isinstance(doc.get("people"), list) or not doc["people"]:
        raise ValueError(f"{source}: needs a non-empty list 'people'")
    unknown = sorted(set(doc) - {"people", "tracker"})
    if unknown:
        raise ValueError(f"{source}: unknown keys {unknown}")
    tracker = doc.get("tracker") or {}
    if not isinstance(tracker, dict) or set(tracker) - {"rate_hz", "latency_s", "silent_from_s"}:
        raise ValueError(f"{source}: tracker takes rate_hz, latency_s, silent_from_s")
    rate = _number(f"{source}: tracker", "rate_hz", tracker.get("rate_hz", 30.0), 0.0, True)
    latency = _number(f"{source}: tracker", "latency_s", tracker.get("latency_s", 0.05), 0.0, False)
    silent = _number(f"{source}: tracker", "silent_from_s", tracker.get("silent_from_s", math.inf), 0.0, False) \
        if "silent_from_s" in tracker else math.inf
    people: List[PersonPath] = []
    names = set()
    for i, entry in enumerate(doc["people"]):
        where = f"{source}: people[{i}]"
        if not isinstance(entry, dict):
            raise ValueError(f"{where}: must be a mapping with name, radius_m, height_m, path")
        name = str(entry.get("name", f"person{i + 1}"))
        where = f"{source}: person {name!r}"
        if name in names:
            raise ValueError(f"{where}: named twice")
        names.add(name)
        extra = sorted(set(entry) - {"name", "radius_m", "height_m", "path", "leave_s"})
        if extra:
            raise ValueError(f"{where}: unknown keys {extra}")
        radius = _number(where, "radius_m", entry.get("radius_m", 0.25), 0.0, True)
        height = _number(where, "height_m", entry.get("height_m", 1.8), 0.0, True)
        leave = _number(where, "leave_s", entry["leave_s"], 0.0, False) if "leave_s" in entry else math.inf
        raw = entry.get("path")
        if not isinstance(raw, list) or not raw:
            raise ValueError(f"{where}: path must be a non-empty list of {{t, x, y}}")
        path = []
        for k, point in enumerate(raw):
            if not isinstance(point, dict) or set(point) != {"t", "x", "y"}:
                raise ValueError(f"{where}: path[{k}] must be {{t, x, y}}, got {point!r}")
            t = _number(f"{where}: path[{k}]", "t", point["t"], 0.0, False)
            if path and t <= path[-1][0]:
                raise ValueError(f"{where}: path[{k}] t = {t:g} s must be after {path[-1][0]:g} s")
            x = _number(f"{where}: path[{k}]", "x", point["x"], -math.inf, False)
            y = _number(f"{where}: path[{k}]", "y", point["y"], -math.inf, False)
            path.append((t, x, y))
        people.append(PersonPath(name, radius, height, tuple(path), leave))
    return PeopleTrack(tuple(people), rate, latency, silent, source)


def load_people(path: Union[str, "os.PathLike[str]"]) -> PeopleTrack:
    """Read and check a people file; ``ValueError``/``OSError`` with the reason."""
    import yaml

    with open(path, encoding="utf-8") as f:
        try:
            doc = yaml.safe_load(f)
        except yaml.YAMLError as exc:
            raise ValueError(f"{os.fspath(path)}: not YAML: {exc}".splitlines()[0]) from None
    return parse_people(doc, os.path.basename(os.fspath(path)))


def people_names(track: PeopleTrack) -> Sequence[str]:
    """The people's names, in file order."""
    return [p.name for p in track.people]
