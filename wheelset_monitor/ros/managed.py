"""The managed (lifecycle) node both nodes are: parameters, states, gated inputs and outputs.

:class:`ManagedNode` is an ``rclpy.lifecycle.LifecycleNode`` (the standard lifecycle services
``~/change_state``, ``~/get_state``, ... and ``~/transition_event``) whose parameters are declared
from the schema at construction, so ``ros2 param describe`` and ``set`` work in every state.
The transitions:

- configure: the pipeline is built from the current parameters (:meth:`build`); a build that
  fails leaves the node unconfigured (the transition answers false, the reason is logged);
- activate: processing starts, the lifecycle publishers publish, the timers run;
- deactivate: the timers are canceled, the publishers disabled, inputs are taken but not processed
  (counted in :attr:`ManagedNode.inactive_inputs`);
- cleanup: the pipeline is freed; shutdown: all of that, from any state.

The subscriptions and publishers live as long as the node (DDS entities are not re-created at
each transition: a transition is a few milliseconds, and a peer keeps its match). With the
parameter ``autostart`` (default true) the node configures and activates itself when built, so
plain use is unchanged; a configure that fails then raises the reason (the scripts print it as
one ``error:`` line).

:func:`own_qos` gives each subscription its own copy of a profile, with the standard QoS
override parameters (``qos_overrides.<topic>.subscription.reliability|depth|durability|
history``): rclpy applies an override to the profile object it is given, in place, so a shared
profile would carry one topic's override to every subscription created after it.
"""

from __future__ import annotations

import copy
import dataclasses
import threading
import traceback
from collections.abc import Callable, Mapping
from typing import Any, Generic, TypeVar

from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.qos import QoSPolicyKind, QoSProfile
from rclpy.qos_overriding_options import QoSOverridingOptions
from rclpy.timer import Timer

from ..config.schema import Schema
from ..errors import ParameterError, WheelsetMonitorError
from ..status import Status
from .parameters import NodeParameters

__all__ = ["OVERRIDABLE", "ManagedNode", "own_qos", "qos_options"]

S = TypeVar("S")

#: The QoS policies a subscription accepts overrides of (``qos_overrides.<topic>.subscription.*``).
OVERRIDABLE = (
    QoSPolicyKind.RELIABILITY,
    QoSPolicyKind.DEPTH,
    QoSPolicyKind.DURABILITY,
    QoSPolicyKind.HISTORY,
)

SUCCESS = TransitionCallbackReturn.SUCCESS
FAILURE = TransitionCallbackReturn.FAILURE


def qos_options() -> QoSOverridingOptions:
    """The override options of every subscription of the nodes."""
    return QoSOverridingOptions(list(OVERRIDABLE))


def own_qos(profile: QoSProfile) -> QoSProfile:
    """A copy of ``profile`` for one subscription (rclpy overrides the one it gets in place)."""
    return copy.copy(profile)


class ManagedNode(LifecycleNode, Generic[S]):
    """A lifecycle node with schema parameters (see the module docstring).

    A subclass builds its subscriptions and lifecycle publishers in ``__init__`` and calls
    :meth:`start` at its end; it implements :meth:`build` (the pipeline of the settings),
    :meth:`free` (drop it), :meth:`make_timers` and :meth:`apply` (a runtime parameter change
    while configured).
    """

    def __init__(
        self, name: str, schema: Schema, settings: Callable[[Mapping[str, Any]], S], **kw: Any
    ) -> None:
        super().__init__(name, **kw)
        self.params: NodeParameters[S] = NodeParameters(self, schema, settings)
        self.params.on_change = self._on_change
        #: Input messages taken while not active (not processed).
        self.inactive_inputs = 0
        #: Serializes the pipeline against input taken on another thread (the deflection
        #: node's sample thread) and against the transitions.
        self._lock = threading.RLock()
        self._active = False
        self._configured = False
        self._timers: list[Timer] = []
        self._timers_of: S | None = None  # the settings the timers were made for
        self._configure_error: str | None = None
        self._configure_bug: Exception | None = None
        self._autostarting = False

    # --- what a node provides ---------------------------------------------------------------
    def build(self, settings: S) -> None:
        """Build the pipeline of ``settings`` (configure); raise WheelsetMonitorError."""
        raise NotImplementedError

    def free(self) -> None:
        """Drop the pipeline (cleanup, shutdown)."""
        raise NotImplementedError

    def make_timers(self, settings: S) -> list[Timer]:
        """The timers of the active state."""
        return []

    def apply(self, settings: S) -> None:
        """A runtime parameter change while configured (may refuse it by raising)."""

    def on_inactive_deactivate(self) -> None:
        """Called at deactivate, after processing stopped (e.g. write a state file)."""

    # --- state ------------------------------------------------------------------------------
    @property
    def active(self) -> bool:
        return self._active

    @property
    def configured(self) -> bool:
        return self._configured

    @property
    def lifecycle_state(self) -> str:
        """``unconfigured``, ``inactive``, ``active`` or ``finalized``."""
        return str(self._state_machine.current_state[1])

    def start(self) -> None:
        """End of the subclass's ``__init__``: with ``autostart``, configure and activate
        (a failed configure raises its reason as a :class:`ParameterError`)."""
        if not self.params.current["autostart"]:  # type: ignore[index]
            self.get_logger().info("autostart false: unconfigured, waiting for configure")
            return
        self._autostarting = True
        try:
            ok = self.trigger_configure() == SUCCESS and self.trigger_activate() == SUCCESS
        finally:
            self._autostarting = False
        if not ok:
            bug, self._configure_bug = self._configure_bug, None
            if bug is not None:
                self.destroy_node()
                raise bug
            why = self._configure_error or f"cannot activate (state {self.lifecycle_state})"
            self.destroy_node()  # its threads and entities: the caller gets no node
            raise ParameterError(why)

    def count_inactive(self, n: int = 1) -> None:
        self.inactive_inputs += n

    def with_inactive(self, statuses: list[Status]) -> list[Status]:
        """``statuses`` with ``inactive_inputs`` (input messages taken while not active, not
        processed) among the KeyValues of ``inputs``."""
        kv = ("inactive_inputs", str(self.inactive_inputs))
        return [
            dataclasses.replace(st, values=(*st.values, kv)) if st.name == "inputs" else st
            for st in statuses
        ]

    # --- transitions ------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._configure_error = None
        try:
            with self._lock:
                self.build(self.params.current)
                self._configured = True
        except WheelsetMonitorError as err:
            self._configure_error = str(err)
            if not self._autostarting:  # else the reason is raised (one error line)
                self.get_logger().error(f"configure failed: {err}")
            return FAILURE
        except Exception as err:  # a defect: rclpy would swallow it without a word
            self._configure_bug = err
            self.get_logger().error(
                f"configure failed: {type(err).__name__}: {err}\n{traceback.format_exc()}"
            )
            return FAILURE
        return super().on_configure(state)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        ret = super().on_activate(state)  # enables the lifecycle publishers
        with self._lock:
            self._start_timers(self.params.current)
            self._active = True
        return ret

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop()
        self.on_inactive_deactivate()
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._release()
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self._active:
            self._stop()
            self.on_inactive_deactivate()
            super().on_deactivate(state)
        self._release()
        return super().on_shutdown(state)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop()
        self._release()
        return SUCCESS  # back to unconfigured

    def _start_timers(self, settings: S) -> None:
        """Run the timers of ``settings``: the existing ones reset, or new ones when the
        settings changed. Timers are kept over cycles (canceled while inactive): rclpy keeps a
        reference to every timer ever made in the node's callback group, so a timer made per
        activation would grow the process a little at each cycle."""
        if self._timers_of is settings:
            for timer in self._timers:
                timer.reset()
            return
        self._destroy_timers()
        self._timers = self.make_timers(settings)
        self._timers_of = settings

    def _destroy_timers(self) -> None:
        for timer in self._timers:
            self.destroy_timer(timer)
        self._timers, self._timers_of = [], None

    def _stop(self) -> None:
        with self._lock:
            self._active = False
            for timer in self._timers:
                timer.cancel()

    def _release(self) -> None:
        with self._lock:
            if self._configured:
                self.free()
            self._configured = False

    def _on_change(self, settings: S) -> None:
        """An accepted runtime change: applied to the pipeline while configured (the timers
        re-made with their periods while active); otherwise the next configure builds it."""
        with self._lock:
            if not self._configured:
                return
            self.apply(settings)
            if self._active:  # the periods may have changed
                self._destroy_timers()
                self._start_timers(settings)

    def destroy_node(self) -> None:
        self._stop()
        self._destroy_timers()
        if self._configured:
            self.on_inactive_deactivate()
        self._release()
        super().destroy_node()
