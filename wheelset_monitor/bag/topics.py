"""Which topics of a bag are the monitor's inputs: their roles, names and selection.

:data:`ROLES` are the input roles (batch and per-sample topics of the forces and the
accelerations) and their names relative to a wheelset's namespace; :func:`select_inputs`
chooses a bag's topics (by namespace, ``--topic ROLE=NAME`` overrides, batch before
per-sample); :func:`~wheelset_monitor.bag.io.iter_signal_blocks` streams them.
:func:`wheelset_namespaces` and :func:`topic_listing` are what the fleet reads of a bag.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import BagError

__all__ = [
    "ARRAY",
    "IMU",
    "ROLES",
    "WRENCH",
    "InputTopics",
    "TopicSummary",
    "join_namespace",
    "parse_topic_overrides",
    "select_inputs",
    "topic_listing",
    "wheelset_namespaces",
]

WRENCH = "geometry_msgs/msg/WrenchStamped"
IMU = "sensor_msgs/msg/Imu"
ARRAY = "std_msgs/msg/Float64MultiArray"


@dataclass(frozen=True)
class TopicSummary:
    """A topic of a bag: message type and number of messages."""

    msgtype: str
    count: int


#: Input roles -> (topic name relative to the wheelset's namespace, message type).
ROLES: dict[str, tuple[str, str]] = {
    "force_batch": ("contact_force/batch", ARRAY),
    "accel_batch": ("acceleration/batch", ARRAY),
    "force_left": ("contact_force/left", WRENCH),
    "force_right": ("contact_force/right", WRENCH),
    "accel_left": ("acceleration/left", IMU),
    "accel_right": ("acceleration/right", IMU),
}

#: For each signal, its batch role and its pair of per-sample roles.
_SIGNALS: dict[str, tuple[str, tuple[str, str]]] = {
    "force": ("force_batch", ("force_left", "force_right")),
    "accel": ("accel_batch", ("accel_left", "accel_right")),
}


@dataclass(frozen=True)
class InputTopics:
    """The topics a replay reads. ``force``/``accel``: "batch" or "per-sample" (``force``
    "none": accelerations only, for the output-only method).

    ``names``: role -> absolute topic name (roles of :data:`ROLES` that are used).
    """

    namespace: str
    force: str
    accel: str
    names: Mapping[str, str] = field(default_factory=dict)

    @property
    def topics(self) -> list[str]:
        return list(self.names.values())

    def role_of(self) -> dict[str, str]:
        return {v: k for k, v in self.names.items()}


def parse_topic_overrides(items: Sequence[str] | None) -> dict[str, str]:
    """``ROLE=NAME`` items (``--topic force_batch=/rig/forces``) -> {role: name}."""
    out: dict[str, str] = {}
    for item in items or []:
        role, sep, name = item.partition("=")
        role, name = role.strip(), name.strip()
        if not sep or not name:
            raise BagError(f"--topic {item!r}: expected ROLE=NAME with ROLE in {sorted(ROLES)}")
        if role not in ROLES:
            raise BagError(f"--topic {item!r}: unknown role {role!r} (known: {sorted(ROLES)})")
        out[role] = name
    return out


def join_namespace(namespace: str, rel: str) -> str:
    """The absolute name of topic ``rel`` in ``namespace`` (``rel`` absolute: itself)."""
    if rel.startswith("/"):
        return rel
    # "ns_a", "/ns_a" and "/ns_a/" name the same namespace (synth and play take it without
    # the leading slash too).
    return f"/{namespace.strip('/')}/{rel}" if namespace.strip("/") else f"/{rel}"


def wheelset_namespaces(found: Mapping[str, TopicSummary]) -> list[str]:
    """Namespaces under which the bag holds at least one input topic by its default name."""
    spaces: set[str] = set()
    for topic in found:
        for rel, _ in ROLES.values():
            if topic == f"/{rel}":
                spaces.add("")
            elif topic.endswith(f"/{rel}"):
                spaces.add(topic[: -len(rel) - 1])
    return sorted(spaces)


def topic_listing(found: Mapping[str, TopicSummary]) -> str:
    if not found:
        return "none (the bag has no topics)"
    return ", ".join(f"{t} ({s.msgtype}, {s.count} msgs)" for t, s in sorted(found.items()))


def select_inputs(
    bag: str | Path,
    found: Mapping[str, TopicSummary],
    namespace: str | None = None,
    overrides: Mapping[str, str] | None = None,
) -> InputTopics:
    """Choose the force and acceleration topics of a bag.

    Each signal is read from its batch topic if present, else from its two per-sample topics.
    ``namespace`` None: the one namespace holding input topics under their default names (""
    for ``/contact_force/batch``...). ``overrides`` {role: name}: absolute, or relative to the
    namespace. Raises :class:`BagError` listing the expected and the found topics (with types),
    or naming a topic of the wrong type.
    """
    overrides = dict(overrides or {})
    if namespace is None:
        spaces = wheelset_namespaces(found)
        absolute = bool(overrides) and all(v.startswith("/") for v in overrides.values())
        if len(spaces) > 1 and not absolute:
            raise BagError(
                f"bag {bag}: input topics under several namespaces {spaces}: choose one with "
                "--namespace"
            )
        namespace = spaces[0] if spaces else ""
    names = {
        role: join_namespace(namespace, overrides.get(role, rel))
        for role, (rel, _) in ROLES.items()
    }
    chosen: dict[str, str] = {}
    modes: dict[str, str] = {}
    for signal, (batch_role, pair) in _SIGNALS.items():
        if names[batch_role] in found:
            roles: tuple[str, ...] = (batch_role,)
            modes[signal] = "batch"
        elif all(names[r] in found for r in pair):
            roles = pair
            modes[signal] = "per-sample"
        else:
            continue
        for role in roles:
            want = ROLES[role][1]
            have = found[names[role]].msgtype
            if have != want:
                raise BagError(
                    f"bag {bag}: topic {names[role]}: wrong message type {have} (expected {want})"
                )
            chosen[role] = names[role]
    # Accelerations alone are enough: the output-only method (issue 11); force "none".
    missing = [s for s in _SIGNALS if s not in modes and not (s == "force" and "accel" in modes)]
    if missing:
        expected = []
        for signal in missing:
            batch_role, pair = _SIGNALS[signal]
            alt = " + ".join(f"{names[r]} ({ROLES[r][1]})" for r in pair)
            expected.append(f"{names[batch_role]} ({ARRAY}) or {alt}")
        raise BagError(
            f"bag {bag}: missing input topics: expected {'; and '.join(expected)}. "
            f"Found: {topic_listing(found)}. "
            "Use --namespace NS or --topic ROLE=NAME for other names."
        )
    return InputTopics(namespace, modes.get("force", "none"), modes["accel"], chosen)
