"""The wheelsets of one ``wheelset-monitor run`` process: each namespace's node-local ROS
arguments from ``--namespace``, ``--params NS=FILE`` and ``--wheelset-id NS=ID`` (checked before
any node starts), and the warning when namespaces share a ``wheelset.id``. No ROS: the nodes
are started by :mod:`wheelset_monitor.ros.run`."""

from __future__ import annotations

import os

from .params import load_parameter_file

__all__ = ["shared_ids", "wheelset_plan"]


def _per_ns(items: list[str], option: str, namespaces: list[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in items:
        ns, sep, value = item.partition("=")
        ns = "/" + ns.strip("/")
        if not sep or not value:
            raise ValueError(f"{option} {item!r}: expected NS=VALUE")
        if ns not in namespaces:
            raise ValueError(f"{option} {item!r}: namespace {ns} is not one of --namespace")
        if ns in out:
            raise ValueError(f"{option}: namespace {ns} given twice")
        out[ns] = value
    return out


def wheelset_plan(
    namespace: list[str], params: list[str], wheelset_id: list[str]
) -> list[tuple[str, list[str]]]:
    """(namespace, node-local ROS arguments) per wheelset of ``--namespace NS`` with their
    ``--params NS=FILE`` and ``--wheelset-id NS=ID``; ValueError on bad arguments."""
    namespaces = ["/" + ns.strip("/") for ns in namespace]
    for ns in namespaces:
        if ns == "/":
            raise ValueError("--namespace: the root namespace '/' is not a wheelset's")
    if len(set(namespaces)) != len(namespaces):
        raise ValueError(f"--namespace: given twice in {' '.join(namespace)}")
    files = _per_ns(params, "--params", namespaces)
    ids = _per_ns(wheelset_id, "--wheelset-id", namespaces)
    plan = []
    for ns in namespaces:
        ros: list[str] = ["--ros-args"]
        if ns in files:
            path = files[ns]
            if not os.path.isfile(path):
                raise ValueError(f"--params {ns}={path}: no such file")
            load_parameter_file(path, "deflection", readers=("deflection", "frf_monitor"))
            ros += ["--params-file", path]
        if ns in ids:
            ros += ["-p", f"wheelset.id:={ids[ns]}"]
        plan.append((ns, ros))
    return plan


def shared_ids(ids: dict[str, str]) -> str | None:
    """The warning when namespaces share a ``wheelset.id`` (the default file gives every one
    ``060EA-axle-1``): the id is the diagnostics' hardware_id and what a baseline and a state
    file are checked against, so two wheelsets under one id cannot be told apart."""
    by_id: dict[str, list[str]] = {}
    for ns, wid in sorted(ids.items()):
        by_id.setdefault(wid, []).append(ns)
    shared = {wid: spaces for wid, spaces in by_id.items() if len(spaces) > 1}
    if not shared:
        return None
    parts = "; ".join(f"{', '.join(spaces)} all have {wid!r}" for wid, spaces in shared.items())
    first = next(iter(shared.values()))[1]
    return (
        f"wheelset.id shared: {parts} (the hardware_id of their diagnostics, and what baselines "
        f"and state files are checked against); give each its own: --wheelset-id "
        f"{first}=ID, or wheelset.id in its --params file"
    )
