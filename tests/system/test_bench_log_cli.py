"""`navsvc bench log` end to end: the table prints and the JSON holds every compression's figures.

(The 2 ms chunk-close target is the benchmark's to judge: timings do not belong in tests.)
"""

import json

from navsvc.cli import main


def test_bench_log_json_format(tmp_path, capsys):
    out = tmp_path / "log.json"
    assert main(["bench", "log", "--quick", "--json", str(out)]) == 0
    assert "chunk closes" in capsys.readouterr().out
    result = json.loads(out.read_text())
    assert result["benchmark"] == "log" and result["target_close_ms"] == 2.0
    by = {r["compression"]: r for r in result["results"]}
    assert set(by) == {"lz4", "zstd", "none"}
    for r in by.values():
        # one close a second at least (the flush), and every one timed
        assert r["chunk_closes"] >= r["data_s"] - 1 > 50
        assert 0 < r["close_cpu_ms"]["median"] <= r["close_cpu_ms"]["max"]
        assert 0 < r["close_wall_ms"]["median"] <= r["close_wall_ms"]["max"]
        assert r["feed_us"]["median"] <= r["feed_us"]["max"]
    # the same data each time: compression is what tells the sizes apart
    assert by["zstd"]["mb_per_min"] < by["lz4"]["mb_per_min"] < 0.6 * by["none"]["mb_per_min"]
