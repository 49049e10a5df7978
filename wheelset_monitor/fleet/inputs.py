"""Inputs of a fleet run: bags from directories and globs, their content hashes, and each axle's
parameters (``--params``, per-axle files by namespace or ``wheelset.id``, ``--set``).

A bag is a directory holding ``metadata.yaml`` or a bare ``.db3`` / ``.mcap`` file. An INPUT
that is a directory but not a bag is searched (recursively) for bags; a glob is expanded the
same way. The content hash (BLAKE2b over the bag's files, names and bytes) identifies a bag
whatever its path: a renamed or copied bag is the same bag. Hashes are cached by path, size and
modification time, so a rerun reads only new or changed files.
"""

from __future__ import annotations

import glob
import hashlib
import json
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..config.params import (
    apply_overrides,
    default_parameters,
    load_parameter_file,
    parse_override,
)
from ..errors import ParameterError

__all__ = [
    "AxleParams",
    "BagInput",
    "ParameterLayers",
    "content_hash",
    "expand_inputs",
]

BAG_SUFFIXES = (".db3", ".mcap")
#: The nodes whose parameter sections apply (as replay reads them).
NODES = ("deflection", "frf_monitor")


@dataclass(frozen=True)
class BagInput:
    """One bag found (``path`` absolute), or an INPUT that gave none (``error``)."""

    path: Path
    error: str | None = None


def _is_bag(p: Path) -> bool:
    return (p.is_dir() and (p / "metadata.yaml").is_file()) or (
        p.is_file() and p.suffix in BAG_SUFFIXES
    )


def _bags_under(root: Path) -> list[Path]:
    out: list[Path] = []
    for dirpath, dirnames, filenames in os.walk(root):
        d = Path(dirpath)
        if "metadata.yaml" in filenames:
            out.append(d)
            dirnames[:] = []  # the storage files of a bag are not bags of their own
            continue
        dirnames.sort()
        out.extend(d / f for f in filenames if Path(f).suffix in BAG_SUFFIXES)
    return sorted(out)


def expand_inputs(items: Sequence[str]) -> list[BagInput]:
    """Bags of the INPUT arguments, in order, each once (by resolved path)."""
    seen: set[Path] = set()
    out: list[BagInput] = []

    def add(p: Path) -> None:
        r = p.resolve()
        if r not in seen:
            seen.add(r)
            out.append(BagInput(r))

    for item in items:
        matches = sorted(glob.glob(item, recursive=True)) if glob.has_magic(item) else [item]
        if not matches:
            out.append(BagInput(Path(item), f"input {item}: no file or directory matches"))
            continue
        for m in matches:
            p = Path(m)
            if _is_bag(p):
                add(p)
            elif p.is_dir():
                bags = _bags_under(p)
                if not bags:
                    out.append(
                        BagInput(
                            p.resolve(),
                            f"input {m}: no bag in this directory (no "
                            "metadata.yaml, .db3 or .mcap below it)",
                        )
                    )
                for b in bags:
                    add(b)
            elif p.exists():
                out.append(
                    BagInput(
                        p.resolve(),
                        f"input {m}: not a bag (expected a bag directory, a .db3 or a .mcap file)",
                    )
                )
            else:
                out.append(BagInput(p, f"input {m}: no such file or directory"))
    return out


def _bag_files(bag: Path) -> list[Path]:
    if bag.is_file():
        return [bag]
    return sorted(
        (p for p in bag.rglob("*") if p.is_file() and not p.name.endswith(("-shm", "-wal"))),
        key=lambda p: p.relative_to(bag).as_posix(),
    )


class HashCache:
    """Content hashes by (path, size, mtime) in a JSON file, so reruns do not reread bags."""

    def __init__(self, path: Path) -> None:
        self.path = path
        try:
            self.data: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            self.data = {}

    def get(self, bag: Path) -> str:
        files = _bag_files(bag)
        stamp = [
            [
                f.relative_to(bag).as_posix() if bag.is_dir() else f.name,
                f.stat().st_size,
                f.stat().st_mtime_ns,
            ]
            for f in files
        ]
        hit = self.data.get(str(bag))
        if hit and hit.get("files") == stamp:
            return str(hit["hash"])
        h = content_hash(bag, files)
        self.data[str(bag)] = {"files": stamp, "hash": h}
        return h

    def save(self) -> None:
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.data, indent=1) + "\n", encoding="utf-8")
        tmp.replace(self.path)


def content_hash(bag: Path, files: Iterable[Path] | None = None) -> str:
    """BLAKE2b (128 bit, hex) of a bag's files: relative names and bytes, in name order."""
    h = hashlib.blake2b(digest_size=16)
    for f in files if files is not None else _bag_files(bag):
        name = f.relative_to(bag).as_posix() if bag.is_dir() else ""
        h.update(name.encode() + b"\0")
        with f.open("rb") as fh:
            while chunk := fh.read(1 << 20):
                h.update(chunk)
        h.update(b"\0")
    return h.hexdigest()


# --- parameters -------------------------------------------------------------------------------


@dataclass(frozen=True)
class AxleParams:
    """The parameters of one axle as replay takes them: the ``--params`` file (or None: the
    default) and ``KEY=VALUE`` overrides (per-axle files first, then ``--set``, then the axle's
    own ``--axle-set``); ``wheelset_id`` as they give it; ``digest`` identifies the values."""

    params_file: str | None
    overrides: tuple[str, ...]
    wheelset_id: str
    digest: str
    sources: tuple[str, ...] = ()


def _yaml_value(v: Any) -> str:
    # JSON is YAML for the values parameters take (numbers, strings, booleans, lists); floats
    # round-trip exactly (repr).
    return json.dumps(v)


def _file_overrides(path: str) -> list[str]:
    """A per-axle parameter file as overrides: its ``/**`` section and the two nodes' sections
    (which must agree where both set a key)."""
    flats = [load_parameter_file(path, node, readers=NODES) for node in NODES]
    merged: dict[str, Any] = {}
    for flat in flats:
        for k, v in flat.items():
            if k in merged and merged[k] != v:
                raise ParameterError(
                    f"parameter file {path}: {k} differs between the sections of "
                    f"{NODES[0]} and {NODES[1]} ({merged[k]!r} vs {v!r}); per-axle files "
                    "give one value per key"
                )
            merged[k] = v
    return [f"{k}={_yaml_value(v)}" for k, v in sorted(merged.items())]


@dataclass
class ParameterLayers:
    """``--params``, ``--set``, ``--axle-params SELECTOR=FILE`` and ``--axle-set
    SELECTOR:KEY=VALUE``; SELECTOR is a namespace (``/axle_1``) or a ``wheelset.id``.

    Precedence (later wins): ``--params`` (or the default 060EA file), the namespace's file,
    the wheelset id's file, ``--set``, the axle's ``--axle-set`` (namespace's, then id's). The
    wheelset id that selects a file is the id given by ``--params``, the namespace's file and
    the ``--set``/``--axle-set`` of the namespace.
    """

    params_file: str | None = None
    overrides: tuple[str, ...] = ()
    axle_files: Mapping[str, str] = field(default_factory=dict)
    axle_sets: Mapping[str, tuple[str, ...]] = field(default_factory=dict)

    @classmethod
    def from_args(
        cls,
        params_file: str | None,
        overrides: Sequence[str],
        axle_params: Sequence[str],
        axle_set: Sequence[str],
    ) -> ParameterLayers:
        files: dict[str, str] = {}
        for item in axle_params:
            sel, sep, path = item.partition("=")
            if not sep or not sel.strip() or not path.strip():
                raise ParameterError(
                    f"--axle-params {item!r}: expected SELECTOR=FILE (SELECTOR a namespace "
                    "such as /axle_1, or a wheelset.id)"
                )
            if not Path(path.strip()).is_file():
                raise ParameterError(f"--axle-params {item!r}: no such file {path.strip()}")
            _file_overrides(path.strip())  # read now: one that gives nothing is refused here
            files[_selector(sel)] = path.strip()
        sets: dict[str, list[str]] = {}
        for item in axle_set:
            sel, sep, kv = item.partition(":")
            if not sep or not sel.strip() or "=" not in kv:
                raise ParameterError(
                    f"--axle-set {item!r}: expected SELECTOR:KEY=VALUE (SELECTOR a namespace "
                    "such as /axle_1, or a wheelset.id)"
                )
            parse_override(kv)
            sets.setdefault(_selector(sel), []).append(kv.strip())
        for text in overrides:
            parse_override(text)
        if params_file is not None and not Path(params_file).is_file():
            raise ParameterError(f"--params {params_file}: no such file")
        return cls(params_file, tuple(overrides), files, {k: tuple(v) for k, v in sets.items()})

    def unmatched(self, axles: Mapping[str, AxleParams]) -> list[str]:
        """The ``--axle-params`` / ``--axle-set`` arguments whose selector is neither one of
        ``axles``' namespaces nor one of their wheelset ids (``axles`` by namespace): they
        would be silently unused (a typo in a namespace, an id no bag has)."""
        names = {_selector(ns or "/") for ns in axles} | {a.wheelset_id for a in axles.values()}
        out = [f"--axle-params {s}={f}" for s, f in self.axle_files.items() if s not in names]
        out += [
            f"--axle-set {sel}:{kv}"
            for sel, kvs in self.axle_sets.items()
            if sel not in names
            for kv in kvs
        ]
        return out

    def _base(self) -> dict[str, Any]:
        if self.params_file is not None:
            return load_parameter_file(self.params_file, NODES[1], readers=NODES)
        return default_parameters(NODES[1])  # says so on stderr if it falls back

    def for_axle(self, namespace: str) -> AxleParams:
        """The parameters of the axle in ``namespace`` (``/axle_1``; ``/`` the root)."""
        ns = _selector(namespace or "/")
        layers: list[str] = []
        sources: list[str] = []
        if ns in self.axle_files:
            layers += _file_overrides(self.axle_files[ns])
            sources.append(self.axle_files[ns])
        ns_sets = list(self.axle_sets.get(ns, ()))
        flat = apply_overrides(self._base(), [*layers, *self.overrides, *ns_sets])
        wid = str(flat.get("wheelset.id", ""))
        id_sets: list[str] = []
        if wid and wid in self.axle_files and wid != ns:
            layers += _file_overrides(self.axle_files[wid])
            sources.append(self.axle_files[wid])
        if wid and wid != ns:
            id_sets = list(self.axle_sets.get(wid, ()))
        overrides = (*layers, *self.overrides, *ns_sets, *id_sets)
        final = apply_overrides(self._base(), list(overrides))
        wid = str(final.get("wheelset.id", wid))
        h = hashlib.blake2b(digest_size=8)
        if self.params_file is not None:
            h.update(Path(self.params_file).read_bytes())
        h.update(json.dumps(overrides).encode())
        return AxleParams(self.params_file, overrides, wid, h.hexdigest(), tuple(sources))


def _selector(text: str) -> str:
    s = text.strip()
    if s.startswith("/"):
        return "/" + s.strip("/")
    return s
