"""The replay's progress bar: by log time, to the end of navsvc's own logs, with --realtime too."""

import io
import re
from pathlib import Path

import navsvc.replay as replay_mod

GOLDEN = Path(__file__).resolve().parents[1] / "golden" / "survey-30s.mcap"


class _Tty(io.StringIO):
    def isatty(self):
        return True


def _percentages(text: str) -> list[float]:
    return [float(x) for x in re.findall(r"(\d+\.\d)%", text)]


def test_the_bar_reaches_100_percent_on_navsvcs_own_log(tmp_path, monkeypatch):
    err = _Tty()
    monkeypatch.setattr(replay_mod.sys, "stderr", err)
    replay_mod.replay(GOLDEN, output=tmp_path / "o.mcap")
    seen = _percentages(err.getvalue())
    assert seen and seen[-1] == 100.0, err.getvalue()[-200:]
    assert "30.0/30.0 s" in err.getvalue() or "29.9/29.9 s" in err.getvalue()


def test_realtime_shows_progress_and_quiet_shows_none(tmp_path, monkeypatch):
    class NoWait:
        def wait(self, time_us):
            pass

    monkeypatch.setattr(replay_mod, "Pacer", NoWait)
    err = _Tty()
    monkeypatch.setattr(replay_mod.sys, "stderr", err)
    replay_mod.replay(GOLDEN, output=tmp_path / "o.mcap", realtime=True)
    assert _percentages(err.getvalue())[-1] == 100.0
    err2 = _Tty()
    monkeypatch.setattr(replay_mod.sys, "stderr", err2)
    replay_mod.replay(GOLDEN, output=tmp_path / "q.mcap", quiet=True)
    assert err2.getvalue() == ""


def test_the_bar_counts_time_between_its_ends():
    out = _Tty()
    p = replay_mod._Progress(1_000_000, 11_000_000, True, stream=out)
    p.tick(6_000_000)
    p.end()
    assert "50.0% 5.0/10.0 s" in out.getvalue()
    assert not replay_mod._Progress(0, 0, True, stream=_Tty()).enabled  # no span: no bar
