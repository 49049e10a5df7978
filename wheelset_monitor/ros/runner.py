"""main() of the node scripts: ``--help``/``--version``, init, spin, shutdown; one-line errors.

As in the ros2/examples nodes: ``rclpy.init(args)``, build the node, ``rclpy.spin(node)`` until
Ctrl-C or an external shutdown, then ``destroy_node`` and ``try_shutdown``. The ROS arguments
are parsed by rcl itself; what it refuses (a missing or malformed ``--params-file``, a bad
``-p`` rule, an unknown ROS flag) and what the node's validation refuses are printed as one
``error: ...`` line on stderr with exit status 1, naming the file or the parameter.
"""

from __future__ import annotations

import contextlib
import gc
import os
import re
import sys
import tempfile
import warnings
from collections.abc import Callable, Iterator, Sequence
from typing import TypeVar

import rclpy
from rclpy.exceptions import NameValidationException, ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from .. import __version__
from ..config.params import check_parameter_file_size, load_parameter_file
from ..config.schema import Schema
from ..errors import ParameterError, WheelsetMonitorError
from .sigmask import signals_held

__all__ = [
    "explain_ros_error",
    "namespace_error",
    "namespace_problem",
    "params_files",
    "run_node",
    "usage",
]

N = TypeVar("N", bound=Node)


def usage(prog: str, summary: str, schema: Schema) -> str:
    """The ``--help`` text: usage, what the node does, its parameters (from the schema)."""
    lines = [
        f"usage: {prog} [--help] [--version] [--ros-args [--params-file FILE] [-p NAME:=VALUE]"
        " [-r __ns:=/NS] ...]",
        "",
        summary.strip(),
        "",
        "parameters (docs/parameters.md):",
    ]
    lines += [f"  {p.name} = {p.default!r}: {p.help}" for p in schema]
    return "\n".join(lines)


def params_files(argv: Sequence[str]) -> list[str]:
    """The ``--params-file`` arguments of ``argv`` (for the startup log line)."""
    return [argv[i + 1] for i, tok in enumerate(argv[:-1]) if tok == "--params-file"]


def _one_line(text: str) -> str:
    """rcl's message on one line, without its C source locations."""
    text = text.removeprefix("failed to initialize rcl: ")
    text = re.sub(r", at \S+\.(?:c|cpp):\d+", "", text)
    text = text.replace(". Error: error not set", "")
    return " ".join(text.split())


_OVERRIDE = r"Couldn't parse parameter override rule: '(-p|--param) (.*?)'(?:\. Error: (.*))?$"


def explain_ros_error(err: BaseException) -> str:
    """What rcl refused in the arguments, as one line naming the file or parameter."""
    text = _one_line(str(err))
    if type(err).__name__ == "UnknownROSArgsError":
        names = " ".join(re.findall(r"'([^']*)'", text)) or text
        return f"unknown ROS arguments: {names}"
    m = re.match(r"Couldn't parse params file: '--params-file (.*)'\. Error: (.*)", text)
    if m:
        path, why = m.groups()
        load_parameter_file(path, node_name="")  # unreadable, not UTF-8, not YAML: named here
        return (
            f"parameter file {path}: {why.rstrip('.')} (expected '<node>: ros__parameters:' "
            f"sections)"
        )
    m = re.match(r"Couldn't parse remap rule: '(-r|--remap) (.*?)'", text)
    if m:
        flag, rule = m.groups()
        name, _, value = rule.partition(":=")
        if name.endswith("__ns") and value and not value.startswith("/"):
            return (
                f"namespace {value!r} in {flag} {rule}: a namespace starts with '/' "
                f"({flag} __ns:=/{value})"
            )
        return f"remap rule {flag} {rule!r}: expected FROM:=TO (e.g. -r __ns:=/axle_1)"
    m = re.match(_OVERRIDE, text)
    if m:
        flag, rule, why = m.groups()
        if ":=" not in rule:
            return f"parameter override {flag} {rule!r}: expected NAME:=VALUE"
        name, value = rule.split(":=", 1)
        if not value.strip():
            return (
                f"parameter {name}: empty value in {flag} {rule!r} (an empty string is written "
                f"{name}:='\"\"')"
            )
        return f"parameter {name}: value {value!r} in {flag} {rule} is not valid ({why})"
    if "trailing --params-file" in text:
        return "--params-file: no file given"
    return f"ROS arguments: {text}"


@contextlib.contextmanager
def _stderr_held() -> Iterator[None]:
    """Hold what rcl writes to file descriptor 2 from C inside the block; drop it on error
    (the caller prints one line instead of rcl's log line plus the exception)."""
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):  # no usable fd 2: nothing to hold
        yield
        return
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        ok = False
        try:
            yield
            ok = True
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            if ok:
                tmp.seek(0)
                data = tmp.read()
                if data:
                    os.write(2, data)


_NS_TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def namespace_problem(ns: str) -> str | None:
    """What is wrong with a node namespace as ``-r __ns:=`` gives it (ROS 2 name rules), or
    None: absolute (a leading ``/``), no trailing ``/`` (but ``/`` itself), tokens of letters,
    digits and ``_`` not starting with a digit, no empty token (``//``)."""
    if ns == "/":
        return None
    if not ns.startswith("/"):
        return f"must start with '/' (e.g. -r __ns:=/{ns})"
    if ns.endswith("/"):
        return f"must not end with '/' (e.g. {ns.rstrip('/') or '/'})"
    for token in ns[1:].split("/"):
        if not token:
            return "has an empty part ('//')"
        if token[0].isdigit():
            return f"part {token!r} starts with a digit"
        if not _NS_TOKEN.fullmatch(token):
            bad = next(c for c in token if not (c.isalnum() or c == "_") or not c.isascii())
            return f"part {token!r} has {bad!r} (letters, digits and '_' only)"
    return None


def namespace_error(argv: Sequence[str]) -> str | None:
    """The one-line error for an invalid ``-r [node:]__ns:=NS`` remap in ``argv``, or None."""
    for i, tok in enumerate(argv[:-1]):
        if tok not in ("-r", "--remap"):
            continue
        rule = argv[i + 1]
        name, sep, value = rule.partition("__ns:=")
        if not sep or (name and not name.endswith(":")):
            continue
        why = namespace_problem(value)
        if why is not None:
            return f"namespace {value!r} in -r {rule}: {why}"
    return None


def _user_args(argv: Sequence[str]) -> list[str]:
    """The arguments outside ``--ros-args ... [--]`` (after the program name)."""
    out: list[str] = []
    inside = False
    for tok in argv[1:]:
        if tok == "--ros-args":
            inside = True
        elif tok == "--" and inside:
            inside = False
        elif not inside:
            out.append(tok)
    return out


def freeze_startup_objects() -> None:
    """Keep what startup made (rclpy, numpy, scipy, the models) out of the garbage collector's
    full passes: one took 40-50 ms in a node process, a latency spike of the per-sample output.
    Called by the process that owns the nodes (a console script, ``run``), not by a node."""
    gc.collect()
    gc.freeze()


def run_node(
    factory: Callable[[], N],
    args: Sequence[str] | None,
    prog: str,
    summary: str,
    schema: Schema,
    started: Callable[[N], str],
) -> int:
    """main() of a node script; returns the exit status (see the module docstring).

    Once the node is built, one log line: its namespace, the parameters files, the
    wheelset's id and ``started(node)`` (the model frequencies).
    """
    argv = list(args) if args is not None else list(sys.argv)
    user = _user_args(argv)
    if "-h" in user or "--help" in user:
        print(usage(prog, summary, schema))
        return 0
    if "--version" in user:
        print(f"{prog} (wheelset_monitor) {__version__}")
        return 0
    if user:
        print(f"error: unknown argument {user[0]} (see {prog} --help)", file=sys.stderr)
        return 1
    bad_ns = namespace_error(argv)
    if bad_ns is not None:  # rcl says "node name must not start with a number" for /ax/
        print(f"error: {bad_ns}", file=sys.stderr)
        return 1
    try:  # before rcl parses them, which no signal interrupts (quadratic in the names)
        for path in params_files(argv):
            check_parameter_file_size(path)
    except ParameterError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    with signals_held() as release:
        return _init_build_spin(factory, argv, started, release)


def _init_build_spin(
    factory: Callable[[], N],
    argv: list[str],
    started: Callable[[N], str],
    release: Callable[[], None],
) -> int:
    """rclpy.init, the node, its executor, spin (``release``: deliver SIGINT/SIGTERM now)."""
    try:
        with _stderr_held():
            rclpy.init(args=argv)
    except RuntimeError as err:  # RCLError, UnknownROSArgsError (rclpy's C extension)
        try:
            print(f"error: {explain_ros_error(err)}", file=sys.stderr)
        except ParameterError as why:
            print(f"error: {why}", file=sys.stderr)
        return 1
    node: N | None = None
    try:
        with warnings.catch_warnings():  # rclpy warns of its own cleanup after an RCLError
            warnings.simplefilter("ignore", RuntimeWarning)
            try:
                node = factory()
            except RuntimeError as err:  # RCLError: e.g. an invalid namespace from -r __ns:=
                if type(err).__name__ != "RCLError":
                    raise
                remaps = " ".join(a for a in argv if a.startswith(("__ns:=", "__node:=")))
                given = f" (given: {remaps})" if remaps else ""
                print(
                    f"error: cannot create the node{given}: {_one_line(str(err))}", file=sys.stderr
                )
                return 1
        for path in params_files(argv):  # the rule of every verb: something must apply
            load_parameter_file(path, node.get_name())
        files = ", ".join(params_files(argv)) or "none (defaults = wheelset_060ea.yaml)"
        wheelset = node.get_parameter("wheelset.id").value
        node.get_logger().info(
            f"started: namespace {node.get_namespace()}, parameters file {files}, wheelset "
            f"{wheelset}, {started(node)}"
        )
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        freeze_startup_objects()
        release()  # a SIGINT or SIGTERM that came during start-up stops the process here
        executor.spin()
    except WheelsetMonitorError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    except (NameValidationException, ParameterException) as err:
        print(f"error: {_one_line(str(err))}", file=sys.stderr)
        return 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # SIGTERM shuts the context down under a spinning executor, which then fails to build
        # its wait set (RCLError): a normal shutdown, not an error.
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
