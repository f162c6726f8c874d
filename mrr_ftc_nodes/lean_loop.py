"""The per-step data path outside the rclpy executor: one persistent wait set over only the
per-step entities, messages taken as CDR bytes, everything else served by the executor
between steps.

Why: every ``Executor.spin_once`` builds a new wait set over every entity of its nodes (the
parameter services included), creates a timer for its timeout, wraps each callback in a task
and wakes itself again; a message taken as an object is rebuilt field by field through its
Python constructor. At a 1 kHz lockstep that Python layer, not DDS, is what limits the rate.

How:

* the per-step subscriptions, timers and guard conditions are created in a
  :class:`LeanGroup`. While no
  :class:`LeanLoop` runs, the group is an ordinary reentrant callback group: a node spun by
  any executor (in-process tests, composed nodes) works as usual, its per-step callbacks
  receive raw CDR ``bytes`` (subscriptions created with ``raw=True``);
* :meth:`LeanLoop.run` takes them over (the group then tells the executor it cannot execute
  them, so the executor never waits on or takes from them) and waits on one
  ``_rclpy.WaitSet`` (the low-level wait set ``rclpy.wait_for_message`` uses) over them and
  the SIGINT guard condition; each ready subscription is drained with
  ``take_message(type, raw=True)``, each ready timer is called;
* the liveliness-changed events of the group's subscriptions (the bridge's notice of a lost
  module) are in the same wait set and handled as soon as they fire: served by the
  executor, one callback per housekeeping, three modules lost at once were noticed one
  after the other, about 20 ms apart in a realtime run (a housekeeping is deferred until
  the node is in slack). Their other event handlers (rclpy's incompatible-QoS and
  incompatible-type warnings) are handed to the node's default group: adding them to the
  wait set at every wait would cost each step a few µs for a warning;
* every ``housekeeping_s`` the executor is spun with a zero timeout for the rest:
  parameter services (``mrr fault``, ``ros2 param set``), those warnings, diagnostics,
  heartbeats, state snapshots.

When: a housekeeping costs a few hundred µs (the executor builds a wait set over every
entity of the node), as much as a module's whole step, so where it falls decides whether a
realtime step is on time. It runs right after a round of per-step work that left the node
in ``slack`` (the node's predicate: a module has answered its samples, the realtime bridge
has all commands and its next samples ready), where the next deadline is furthest away.
Only when it is overdue by one more period (no per-step traffic, or never in slack) does
the wait time out for it. A stalled housekeeping delays only those entities; the per-step
path never waits for them. Before each housekeeping the per-step messages that arrived
meanwhile are taken: a housekeeping judges time-outs (the bridge's suspects), and after the
process waited for the CPU it must see the answers that came in before it judges them.
"""
from __future__ import annotations

import time
from collections.abc import Callable

from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.event_handler import EventHandler, QoSSubscriptionEventType
from rclpy.executors import Executor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerGuardCondition
from rclpy.subscription import Subscription

HOUSEKEEPING_S = 0.01      # how often the executor serves the non-per-step entities [s]
# spin_once(0) calls per housekeeping, one callback each. The executor keeps the ready
# callbacks of one wait and hands out the next at the next call without waiting again, so
# one call per housekeeping drains them all within a few; a call that waits anew builds a
# wait set over every entity, which is what costs (a late sample in realtime mode).
HOUSEKEEPING_SPINS = 1
# A single piece of work that keeps the loop from waiting again this long (wall time: it
# blocked, or the process waited for a CPU) is logged (a warning naming it, at most once a
# second) and kept in LeanLoop.stalls: half the 200 ms liveliness lease, so a module the
# bridge reported lost says in its own log what held it.
STALL_WARN_S = 0.1
# QoS events of the group's subscriptions that the loop itself handles (the rest: executor)
PER_STEP_EVENTS = (QoSSubscriptionEventType.RCL_SUBSCRIPTION_LIVELINESS_CHANGED,)


class LeanGroup(ReentrantCallbackGroup):
    """Callback group of the per-step entities: served by the executor until a
    :class:`LeanLoop` takes them over."""

    def __init__(self):
        super().__init__()
        self.served_by_executor = True

    def can_execute(self, entity) -> bool:
        return self.served_by_executor


class LeanLoop:
    """Serve ``group``'s subscriptions and timers of ``node`` from one wait set, and
    ``executor`` (which spins ``node`` and possibly others) between them.

    ``handlers`` maps each subscription to the function called with each raw message
    (default: the subscription's own callback). ``slack()`` tells whether the node is between
    steps, where a housekeeping delays no deadline (default: the node's own ``in_slack``
    method if it has one, else always)."""

    def __init__(self, node: Node, group: LeanGroup, executor: Executor, *,
                 handlers: dict[Subscription, Callable[[bytes], None]] | None = None,
                 housekeeping_s: float = HOUSEKEEPING_S,
                 slack: Callable[[], bool] | None = None):
        self.node = node
        self.group = group
        self.executor = executor
        self.housekeeping_s = float(housekeeping_s)
        self.slack = slack or getattr(node, "in_slack", None) or (lambda: True)
        handlers = handlers or {}
        self._subs = [(s, handlers.get(s, s.callback)) for s in node.subscriptions
                      if s.callback_group is group]
        for sub, _ in self._subs:
            if not sub.raw:
                raise ValueError(f"{sub.topic_name}: a lean subscription must be raw")
        self._timers = [t for t in node.timers if t.callback_group is group]
        self._guards = [g for g in node.guards if g.callback_group is group]
        self._events = []
        for handler in node.waitables:
            if handler.callback_group is not group or not isinstance(handler, EventHandler):
                continue
            if handler.event_type in PER_STEP_EVENTS:
                self._events.append(handler)
            else:                                   # a warning: logged between steps
                handler.callback_group = node.default_callback_group
                node.default_callback_group.add_entity(handler)
        self.messages = 0           # messages taken by the loop
        self.housekeeping = 0       # executor services
        self.stalls: list[tuple[str, float]] = []    # (what, seconds) above STALL_WARN_S

    def run(self, stop: Callable[[], bool] = lambda: False) -> None:
        """Until ``stop()`` is true or the context is shut down (SIGINT included)."""
        context = self.node.context
        subs, timers, guards, events = self._subs, self._timers, self._guards, self._events
        sigint = SignalHandlerGuardCondition(context=context)
        wait_set = _rclpy.WaitSet(len(subs), 1 + len(guards), len(timers), 0, 0, len(events),
                                  context.handle)
        ready_of = wait_set.get_ready_entities
        self.group.served_by_executor = False
        period, slack = self.housekeeping_s, self.slack
        try:
            due = time.monotonic()
            while not stop() and context.ok():
                now = time.monotonic()
                if now >= due + period or (now >= due and slack()):
                    if subs:
                        self._take()      # what came meanwhile first (see the docstring)
                        now = self._timed("the per-step messages", now)
                    self._serve_executor()
                    now = self._timed("a housekeeping (executor: services, timers)", now)
                    due = now + period
                    if stop() or not context.ok():
                        break
                wait_set.clear_entities()
                for sub, _ in subs:
                    wait_set.add_subscription(sub.handle)
                for tmr in timers:
                    wait_set.add_timer(tmr.handle)
                for guard in guards:
                    wait_set.add_guard_condition(guard.handle)
                wait_set.add_guard_condition(sigint.handle)
                for event in events:
                    event.add_to_wait_set(wait_set)
                wait_set.wait(max(0, int((due + period - now) * 1e9)))
                woke = time.monotonic()
                if subs and ready_of("subscription"):
                    self._take()
                if timers:
                    ready = ready_of("timer")
                    for tmr in timers:
                        # is_timer_ready: a handler of this round may have cancelled it
                        # (the bridge's last command ends the run and its step timer),
                        # and call_timer raises on a cancelled timer (as in the executor)
                        if tmr.handle.pointer in ready and tmr.handle.is_timer_ready():
                            tmr.handle.call_timer()
                            tmr.callback()
                if guards:
                    ready = ready_of("guard_condition")
                    for guard in guards:
                        if guard.handle.pointer in ready:
                            guard.callback()
                for event in events:
                    if event.is_ready(wait_set):
                        info = event.take_data()
                        if info is not None:
                            event.callback(info)
                self._timed("the per-step work", woke)
        finally:
            self.group.served_by_executor = True
            sigint.destroy()

    def _timed(self, what: str, since: float) -> float:
        """Now; a stall (see STALL_WARN_S) if ``what`` took longer than that since ``since``."""
        now = time.monotonic()
        if now - since > STALL_WARN_S:
            self.stalls.append((what, now - since))
            self.node.get_logger().warn(
                f"{what} took {1e3 * (now - since):.0f} ms of wall time (blocked, or waiting "
                "for a CPU); the liveliness lease is 200 ms", throttle_duration_sec=1.0)
        return now

    def drain(self) -> None:
        """Take every per-step message waiting now (after :meth:`run` returned)."""
        self._take()

    def _take(self) -> None:
        """Drain every subscription, not only those the wait saw ready: a step's messages
        arrive in a burst, and those that came meanwhile are taken without another wait."""
        for sub, handler in self._subs:
            take, msg_type = sub.handle.take_message, sub.msg_type
            while True:
                msg = take(msg_type, True)
                if msg is None:
                    break
                self.messages += 1
                handler(msg[0])

    def _serve_executor(self) -> None:
        self.housekeeping += 1
        for _ in range(HOUSEKEEPING_SPINS):
            self.executor.spin_once(timeout_sec=0)

