"""The module's durable files written off the control thread: submit returns before the
disk is done, jobs are written in the order handed in (event line, then snapshot, then the
callback that announces the flag), the objects are copied when handed in, write errors are
reported and the callback still runs."""
import threading

from mrr_ftc_nodes import state_store
from mrr_ftc_nodes.state_store import DurableWriter, read_events, read_state


def held_writes(monkeypatch):
    """write_state patched to wait for the returned event; the second event tells that a
    write is being held."""
    release, entered = threading.Event(), threading.Event()
    real_write = state_store.write_state

    def held(path, text):
        entered.set()
        assert release.wait(5.0)
        real_write(path, text)

    monkeypatch.setattr(state_store, "write_state", held)
    return release, entered


def test_submit_returns_before_the_disk_write_finishes(tmp_path, monkeypatch):
    release, entered = held_writes(monkeypatch)
    writer = DurableWriter(tmp_path / "state.json", None)
    writer.submit(state={"n": 1})
    assert entered.wait(5.0)
    assert read_state(tmp_path / "state.json") is None
    assert not writer.flush(timeout=0.05)
    release.set()
    assert writer.close()
    assert read_state(tmp_path / "state.json") == {"n": 1}


def test_jobs_are_written_in_order_and_the_callback_follows_its_files(tmp_path):
    writer = DurableWriter(tmp_path / "state.json", tmp_path / "events.jsonl")
    seen = []

    def announce(n):
        def then():      # what is on disk when the flag of job n would be announced
            seen.append((n, read_state(tmp_path / "state.json")["n"],
                         [e["n"] for e in read_events(tmp_path / "events.jsonl")]))
        return then

    writer.submit(state={"n": 1})
    writer.submit(state={"n": 2}, event={"n": 2}, then=announce(2))
    writer.submit(state={"n": 3})
    writer.submit(state={"n": 4}, event={"n": 4}, then=announce(4))
    assert writer.close()
    assert seen == [(2, 2, [2]), (4, 4, [2, 4])]
    assert read_state(tmp_path / "state.json") == {"n": 4}


def test_the_state_is_copied_when_handed_in(tmp_path, monkeypatch):
    release, _ = held_writes(monkeypatch)
    writer = DurableWriter(tmp_path / "state.json", None)
    state = {"theta": [1.0, 2.0]}
    writer.submit(state=state)
    state["theta"].append(3.0)
    release.set()
    assert writer.close()
    assert read_state(tmp_path / "state.json") == {"theta": [1.0, 2.0]}


def test_a_failed_write_is_reported_the_callback_still_runs_and_a_good_write_clears_it(
        tmp_path):
    blocked = tmp_path / "blocked"
    blocked.write_text("a file where the folder should be")
    writer = DurableWriter(blocked / "state.json", None)
    called = threading.Event()
    writer.submit(state={"n": 1}, then=called.set)
    assert writer.flush(5.0) and called.is_set()
    assert str(blocked) in writer.error
    writer.state_path = tmp_path / "ok" / "state.json"
    writer.submit(state={"n": 2})
    assert writer.close()
    assert writer.error == ""
    assert read_state(tmp_path / "ok" / "state.json") == {"n": 2}
