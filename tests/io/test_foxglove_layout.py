"""The shipped Foxglove layout draws the +-3 sigma envelope on every position axis."""

import json
from pathlib import Path

LAYOUT = Path(__file__).resolve().parents[2] / "foxglove" / "navsvc-layout.json"


def test_every_axis_has_its_error_and_both_3_sigma_bounds():
    paths = {p["value"] for panel in json.loads(LAYOUT.read_text())["configById"].values()
             for p in panel.get("paths", [])}
    for i in range(3):
        assert f"/navsvc/error.pos_err_ned_m[{i}]" in paths
        assert f"/navsvc/error.pos_3sigma_m[{i}]" in paths
        assert f"/navsvc/error.pos_3sigma_m[{i}].@negative" in paths  # Foxglove's math modifier
