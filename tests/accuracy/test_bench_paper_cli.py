"""`navsvc bench paper` end to end: the table prints and the JSON has the issue's format."""

import json

import pytest

from navsvc.cli import main

pytest.importorskip("sitl.emitter")


def test_bench_paper_json_format(tmp_path, capsys):
    out = tmp_path / "paper.json"
    assert main(["bench", "paper", "--seeds", "1", "--json", str(out)]) == 0
    assert "gyro_z" in capsys.readouterr().out
    result = json.loads(out.read_text())
    assert result["benchmark"] == "paper" and result["seeds"] == 1
    rows = result["rows"]
    assert {(r["sensor_error"], r["gps_hz"], r["model"]) for r in rows} == {
        (e, hz, m) for e in ("acc_x", "acc_y", "gyro_z") for hz in (1, 5) for m in ("paper", "full")}
    for r in rows:
        assert set(r) == {"sensor_error", "gps_hz", "model", "ins_rms_m", "ins_gps_rms_m", "paper_ins_rms_m",
                          "paper_ins_gps_rms_m"}
        assert all(len(r[k]) == 2 for k in ("ins_rms_m", "ins_gps_rms_m", "paper_ins_rms_m", "paper_ins_gps_rms_m"))
        # the INS-only column is the paper's within 10 %: the reconstructed flight is the right one
        for ours, theirs in zip(r["ins_rms_m"], r["paper_ins_rms_m"]):
            assert abs(ours - theirs) <= 0.10 * theirs
        if r["model"] == "full":
            for ours, theirs in zip(r["ins_gps_rms_m"], r["paper_ins_gps_rms_m"]):
                assert ours < 0.35 * theirs  # one seed; the 20-seed target (0.25) is the benchmark's
