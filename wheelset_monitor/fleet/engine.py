"""The one place where the fleet calls the replay engine (:mod:`..bag.replay`).

:func:`replay_axle` runs one wheelset namespace of one bag through the same core objects, with
the same parameters and in the same order as ``wheelset-monitor replay`` does, and returns its
report; nothing else of the fleet touches the engine, so that a change of the engine's entry
point is a change here only. The engine's entry point is
:func:`~wheelset_monitor.bag.replay.replay_bag`, called without an output directory: the
derived bag and the plots of ``replay`` are not written (a fleet wants the numbers; ``replay``
on one bag gives the rest).

Also here: what the fleet needs to know of a bag before it is processed (its wheelset
namespaces, its data start), through :mod:`..bag.io`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..bag.io import BagReader
from ..bag.topics import topic_listing, wheelset_namespaces
from ..errors import BagError

__all__ = ["BagInfo", "EngineResult", "bag_namespaces", "check_params", "replay_axle"]


@dataclass(frozen=True)
class EngineResult:
    """A replay's report (report.json's dict) and the data time of its first sample [s]."""

    report: dict[str, Any]
    data_start_s: float | None
    messages: int


def replay_axle(
    bag: str | Path,
    namespace: str,
    params_file: str | None,
    overrides: tuple[str, ...],
    baseline: str | None,
) -> EngineResult:
    """Replay namespace ``namespace`` of ``bag`` (``replay BAG --namespace NS --params FILE
    --set ... --baseline FILE``) and return the report. Raises the engine's errors."""
    from ..bag.replay import replay_bag

    res = replay_bag(
        bag, None, namespace=namespace, params=params_file, overrides=overrides, baseline=baseline
    )
    return EngineResult(res.report, res.data_start_s, res.messages)


@dataclass(frozen=True)
class BagInfo:
    """What the fleet reads of a bag before processing it."""

    namespaces: tuple[str, ...]
    start_ns: int
    topics: Mapping[str, str]


def bag_namespaces(bag: str | Path) -> BagInfo:
    """The wheelset namespaces of ``bag`` (those holding an input topic of the monitor under
    its default name), its log start and its topics. Raises :class:`BagError` naming the bag
    (unreadable, or no namespace at all, listing the topics found)."""
    with BagReader(bag) as reader:
        found = reader.topics
        spaces = wheelset_namespaces(found)
        if not spaces:
            raise BagError(
                f"bag {bag}: no wheelset namespace with the monitor's input topics "
                f"(contact_force/*, acceleration/*); found: {topic_listing(found)}"
            )
        start = reader.start_ns
    return BagInfo(tuple(spaces), start, {t: s.msgtype for t, s in found.items()})


def check_params(params_file: str | None, overrides: tuple[str, ...]) -> None:
    """Validate an axle's parameters as replay does (raises the engine's ParameterError)."""
    from ..bag.replay_params import ReplayOptions, frf_parameter_set, pipeline_params

    frf_parameter_set(pipeline_params(ReplayOptions(params_file=params_file, overrides=overrides)))
