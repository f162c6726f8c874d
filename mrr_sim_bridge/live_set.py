"""Which module nodes are live, from DDS liveliness events and match counts (see
:class:`LiveSet`); the bridge node feeds it, the stepper acts on its notices."""
from __future__ import annotations

from collections.abc import Iterable, Sequence

STREAMS = ("encoder", "torque")


class LiveSet:
    """Which module nodes are live, from the liveliness events of the command reader and the
    match counts of the command reader and of the encoder/torque writers (polled).

    A module's node is alive while its command topic has a matched writer that is not known
    dead: liveliness says some writer is alive, or nothing yet (FastDDS asserts a remote
    writer's AUTOMATIC liveliness at the match), or the writer lives in the bridge's own DDS
    participant (``local_writers``; FastDDS reports such a writer alive only after its first
    sample and lost 200 ms after its last, so its liveliness says nothing about the node).

    A killed node's writer and readers stay matched for the DDS participant lease (about
    20 s). So a module that comes back with a *new* command writer (more writers than when
    it was lost) is reachable once each stream has more readers than then, and is reported
    live ``settle_s`` later (time for the new reader to discover the bridge's writer, or the
    first sample may be dropped); the counts it was lost with are lowered as stale endpoints
    go. A module whose liveliness comes back with no new writer is the same node (a false
    loss: its writer went silent while the lockstep stalled): live again at once.
    """

    def __init__(self, names: Iterable[str], *, ready_fallback_s: float = 1.0,
                 settle_s: float = 0.1, streams: Sequence[str] = STREAMS):
        self.names = tuple(names)
        self.streams = tuple(streams)
        self.ready_fallback_s = float(ready_fallback_s)
        self.settle_s = float(settle_s)
        self.alive = dict.fromkeys(self.names, False)    # command writer alive
        self.ready = dict.fromkeys(self.names, False)    # reported live
        self._writers = dict.fromkeys(self.names, 0)
        self._writers_lost = dict.fromkeys(self.names, 0)
        self._local = dict.fromkeys(self.names, 0)
        self._liveliness = {n: (0, 0) for n in self.names}
        self._since = dict.fromkeys(self.names, 0.0)
        self._reachable_since: dict[str, float | None] = dict.fromkeys(self.names)
        self._readers = {n: dict.fromkeys(self.streams, 0) for n in self.names}
        self._baseline = {n: dict.fromkeys(self.streams, 0) for n in self.names}
        self._changes: list[tuple[str, bool]] = []

    def writers(self, name: str) -> int:
        """Command writers of ``name`` matched at the last on_counts."""
        return self._writers[name]

    def on_counts(self, name: str, writers: int, local_writers: int,
                  readers: dict[str, int], now: float) -> None:
        """Match counts of ``name``: command writers (``local_writers`` of them in the bridge's
        own participant) and the readers of each of the bridge's streams."""
        self._writers[name], self._local[name] = int(writers), int(local_writers)
        self._writers_lost[name] = min(self._writers_lost[name], int(writers))
        base = self._baseline[name]
        for stream in self.streams:
            self._readers[name][stream] = count = int(readers[stream])
            base[stream] = min(base[stream], count)
        self._update(name, now)

    def on_liveliness(self, name: str, alive_count: int, not_alive_count: int,
                      now: float) -> None:
        """Liveliness of ``name``'s command writers changed."""
        self._liveliness[name] = (int(alive_count), int(not_alive_count))
        self._update(name, now)

    def _update(self, name: str, now: float) -> None:
        alive_count, not_alive_count = self._liveliness[name]
        alive = self._writers[name] > 0 and (
            alive_count > 0 or not_alive_count == 0 or self._local[name] > 0)
        if alive and not self.alive[name]:
            self.alive[name] = True
            self._since[name] = now
            self._reachable_since[name] = None
            if self._writers[name] <= self._writers_lost[name]:   # the same writer is back
                self._baseline[name] = dict.fromkeys(self.streams, -1)
                self._reachable_since[name] = now - self.settle_s
        if alive and self._reachable_since[name] is None and self.reachable(name):
            self._reachable_since[name] = now
        if not alive and self.alive[name]:
            self.alive[name] = False
            self._baseline[name] = dict(self._readers[name])
            self._writers_lost[name] = self._writers[name]
            if self.ready[name]:
                self.ready[name] = False
                self._changes.append((name, False))

    def reachable(self, name: str) -> bool:
        """Each stream has more readers than when the module was last lost."""
        return all(self._readers[name][s] > self._baseline[name][s] for s in self.streams)

    def poll(self, now: float) -> list[tuple[str, bool]]:
        """Changes since the last poll, as (module, live), in the order they happened."""
        for n in self.names:
            if not self.alive[n] or self.ready[n]:
                continue
            since = self._reachable_since[n]
            if (since is not None and now - since >= self.settle_s) \
                    or now - self._since[n] >= self.ready_fallback_s:
                self.ready[n] = True
                self._changes.append((n, True))
        out, self._changes = self._changes, []
        return out

    @property
    def live(self) -> set[str]:
        return {n for n in self.names if self.ready[n]}
