"""SQLite persistence of run-downs, the on-air pointer and the append-only switch log."""
from __future__ import annotations

import os
import sqlite3
import subprocess
import sys
import textwrap

import pytest

from middleware import schemas
from middleware.config import REPO_ROOT
from services.rundown.model import load_rundown_file, parse_rundown
from services.rundown.scheduler import LogRow, Scheduler
from services.rundown.store import RundownStore

SAMPLE = REPO_ROOT / "deploy" / "rundowns" / "sample_show.yaml"


@pytest.fixture
def show():
    return load_rundown_file(SAMPLE)


def test_put_get_list_revision_delete(tmp_path, show):
    with RundownStore(tmp_path / "rd.sqlite3") as st:
        assert st.put(show, 1.0) == (True, 1)
        edited = parse_rundown({**show.model_dump(mode="json"), "name": "Edited"})
        assert st.put(edited, 2.0) == (False, 2)
        with pytest.raises(KeyError):
            st.put(edited, 3.0, create_only=True)
        assert st.get("sample_show") == edited
        assert [(s.id, s.name, s.scenes, s.revision) for s in st.list()] == [
            ("sample_show", "Edited", len(show.scenes), 2)]
        assert st.get("nope") is None
        assert st.delete("sample_show") and not st.delete("sample_show")
        assert st.list() == []


def test_take_survives_reopen_byte_for_byte(tmp_path, show):
    path = tmp_path / "rd.sqlite3"
    sch = Scheduler({"cam1": "rx160l", "cam2": "rx90"})
    sch.load(show, 10.0)
    with RundownStore(path) as st:
        st.put(show, 10.0)
        for t in (11.0, 12.0):
            step = sch.take("next", t, requested_by="test")
            st.commit(step.log, step.active)
        acks = schemas.ControllerState(robot="rx160l", camera="cam1", wall_time=13.0, sim_time=0.0, mode="auto",
                                       estop=False, watchdog="ok", phase="framing", scene_id="left_third",
                                       settle="settled")
        st.commit(sch.on_controller_state(acks, 13.0).log)
    with RundownStore(path) as st:
        on_air = st.on_air()
        assert schemas.encode(on_air) == schemas.encode(sch.on_air)  # same take_id, same taken_wall
        assert st.last_take_id() == 2 and st.loaded() == "sample_show"
        rows = st.log()
        assert [(r.take_id, r.scene_id, r.outcome) for r in rows] == [
            (1, "centre", "taken"), (1, "centre", "superseded"), (1, "centre", "superseded"),
            (2, "left_third", "taken"), (2, "left_third", "settled")]
        assert rows[0].requested_by == "test"
        assert st.outcomes(2)["cam1"].settle_s == pytest.approx(1.0)
        assert [r.outcome for r in st.log(limit=2)] == ["taken", "settled"]


def test_switch_log_is_append_only(tmp_path):
    path = tmp_path / "rd.sqlite3"
    with RundownStore(path) as st:
        st.commit([LogRow(1.0, None, None, None, None, "manual", "refused", "no run-down loaded")])
    db = sqlite3.connect(path)
    with pytest.raises(sqlite3.DatabaseError, match="append-only"):
        db.execute("UPDATE switch_log SET outcome = 'taken'")
    with pytest.raises(sqlite3.DatabaseError, match="append-only"):
        db.execute("DELETE FROM switch_log")
    assert db.execute("SELECT outcome FROM switch_log").fetchall() == [("refused",)]
    db.close()


def test_committed_take_survives_kill_9(tmp_path, show):
    """A process killed with SIGKILL right after committing a take leaves it in the file."""
    path = tmp_path / "rd.sqlite3"
    code = textwrap.dedent(f"""
        import os, signal
        from services.rundown.model import load_rundown_file
        from services.rundown.scheduler import Scheduler
        from services.rundown.store import RundownStore
        show = load_rundown_file({str(SAMPLE)!r})
        st = RundownStore({str(path)!r})
        st.put(show, 1.0)
        sch = Scheduler({{"cam1": "rx160l", "cam2": "rx90"}})
        sch.load(show, 1.0)
        step = sch.take("scene", 2.0, scene_id="right_third")
        st.commit(step.log, step.active)
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    proc = subprocess.run([sys.executable, "-c", code], cwd=REPO_ROOT, env={**os.environ, "PYTHONPATH": str(REPO_ROOT)},
                          capture_output=True, timeout=60)
    assert proc.returncode == -9, proc.stderr.decode()
    with RundownStore(path) as st:
        assert st.on_air().scene_id == "right_third" and st.on_air().take_id == 1
        assert st.get("sample_show") == show
