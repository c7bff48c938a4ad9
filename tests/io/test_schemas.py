"""JSON Schemas: well-formed, complete, and every logged JSON message validates against its own."""

import dataclasses
import math

import jsonschema
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from navsvc import types
from navsvc.io import schemas
from navsvc.io.mcaplog import LIVE_ERROR, McapLogger
from navsvc.io.mcapread import LogReader
from navsvc.types import (EventKind, FilterStatus, FixOutcome, FixReport, GnssFix, ImuSample, NavEvent,
                          NavMode, NavSolution, TruthSample)

Validator = jsonschema.Draft202012Validator
SAMPLES = [types.ImuSample, types.GnssFix, types.TruthSample, types.NavSolution, types.FixReport,
           types.NavEvent, types.FilterStatus]
MAV_CLASSES = sorted((c for c in vars(mavlink2).values()
                      if isinstance(c, type) and issubclass(c, mavlink2.MAVLink_message)
                      and c is not mavlink2.MAVLink_message and getattr(c, "fieldnames", None) is not None
                      and hasattr(c, "msgname")), key=lambda c: c.msgname)


def test_every_common_mavlink_schema_is_a_valid_schema():
    assert len(MAV_CLASSES) > 150
    for cls in MAV_CLASSES:
        s = schemas.mavlink_schema(cls)
        Validator.check_schema(s)
        assert set(cls.fieldnames) <= set(s["properties"])


def test_mavlink_schema_carries_units_enums_and_array_lengths():
    s = schemas.mavlink_schema("GPS_RAW_INT")["properties"]
    assert "unit: degE7" in s["lat"]["description"] and "unit: mm" in s["h_acc"]["description"]
    assert "enum: GPS_FIX_TYPE" in s["fix_type"]["description"]
    assert s["satellites_visible"] == {**s["satellites_visible"], "type": "integer", "maximum": 255}
    controls = schemas.mavlink_schema("HIL_ACTUATOR_CONTROLS")["properties"]["controls"]
    assert controls["type"] == "array" and controls["maxItems"] == 16  # wire order differs from field order
    assert schemas.mavlink_schema("STATUSTEXT")["properties"]["text"] == {
        "type": "string", "maxLength": 50, "description": "MAVLink type: char[50]"}


def test_schemas_reject_what_they_should():
    v = Validator(schemas.mavlink_schema("HEARTBEAT"))
    good = {"type": 2, "autopilot": 3, "base_mode": 0, "custom_mode": 0, "system_status": 4,
            "mavlink_version": 3, "_sysid": 1, "_compid": 1, "_seq": 0}
    assert v.is_valid(good)
    assert not v.is_valid({**good, "type": 300})
    assert not v.is_valid({k: x for k, x in good.items() if k != "autopilot"})
    nav = Validator(schemas.dataclass_schema(types.NavSolution))
    assert not nav.is_valid({"time_us": 1})
    assert not Validator(schemas.LOCATION_FIX).is_valid({"latitude": 1.0})


@pytest.mark.parametrize("cls", SAMPLES, ids=lambda c: c.__name__)
def test_dataclass_schema_covers_every_field(cls):
    s = schemas.dataclass_schema(cls)
    Validator.check_schema(s)
    assert [f.name for f in dataclasses.fields(cls)] == [n for n in s["properties"] if not n.endswith("_name")
                                                         or n[:-5] not in s["properties"]]


def test_foxglove_schemas_are_valid():
    for s in schemas.FOXGLOVE.values():
        Validator.check_schema(s)
    assert set(schemas.FOXGLOVE) == {"foxglove.LocationFix", "foxglove.Log", "foxglove.PoseInFrame",
                                     "foxglove.FrameTransform"}


def test_every_logged_json_message_validates_against_its_schema(tmp_path):
    path = tmp_path / "all.mcap"
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    msgs = [mavlink2.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3),
            mavlink2.MAVLink_raw_imu_message(10, 1, 2, 3, 4, 5, 6, 7, 8, 9, 0, 2500),
            mavlink2.MAVLink_gps_raw_int_message(10, 3, 450000000, 150000000, 100000, 120, 200, 500, 9000, 12,
                                                 0, 1500, 2500, 300, 0, 0),
            mavlink2.MAVLink_statustext_message(6, b"EKF ready", 0, 0),
            mavlink2.MAVLink_hil_actuator_controls_message(10, [0.5] * 16, 1, 0),
            mavlink2.MAVLink_attitude_message(10, 0.1, -0.2, 3.0, 0.0, 0.0, float("nan"))]
    with McapLogger(path) as log:
        for k, m in enumerate(msgs):
            frame = bytes(m.pack(mav))
            log.mavlink(1000 + k, frame)
            log.mavlink(1000 + k, frame, direction="out")
        t = 5000
        log.imu(ImuSample(t, (0.0, 0.1, 0.2), (0.0, 0.0, -9.8), mag_b=(0.2, 0.0, 0.4)))
        log.gnss(GnssFix(t, 3, 0.7, 0.2, 10.0, (1.0, 2.0), None, h_acc_m=1.0))
        log.gnss(GnssFix(t, 1, 0.7, 0.2, 10.0, None, None))
        log.truth(TruthSample(t, 0.7, 0.2, 10.0, (1.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)))
        log.truth_biases(t, (1e-5, 0.0, 0.0), (0.01, 0.0, 0.0))
        log.solution(NavSolution(t, NavMode.PREDICTION, 0.7, 0.2, 10.0, (0.0, 0.0, 0.0), (1.0, 0.0, math.nan),
                                 (1.0, 0.0, 0.0, 0.0), (1.0, 1.0, 1.0), (0.1,) * 3, (0.01,) * 3, (0.0,) * 3,
                                 (0.0,) * 3, None))
        log.fix_report(FixReport(t, FixOutcome.REJECTED, "gate", 3.0, 0.5, 1.0, (5.0, 1.0, 0.0, 0.1, 0.1),
                                 (1.0, 1.0, 2.0, 0.01, 0.01)))
        log.status(FilterStatus(t, NavMode.AIDED, True, True, None, 1.0, 0.5, 0.2, 1.0, 2.0, 0.1, 2.0, 5, 1, 0))
        log.event(NavEvent(t, EventKind.GLITCH, "GPS glitch"))
        log.text(t, 4, "an error line")
        log.filter_inside(t, {"x": [1.0, 2.0], "innovation": [0.1]})
    reader = LogReader(path)
    topic_schemas = reader.schemas()
    validators = {topic: Validator(s) for topic, (enc, _, s) in topic_schemas.items() if enc == "json"}
    n = 0
    for topic, _, d in reader.messages():
        validators[topic].validate(d)
        n += 1
    assert n == sum(c for t, c in reader.topics().items() if t in validators) >= 26
    assert topic_schemas["/navsvc/solution/fix"][1] == "foxglove.LocationFix"
    assert topic_schemas["/log"][1] == "foxglove.Log"
    assert topic_schemas["/mavlink/out/ATTITUDE"][1] == "mavlink.ATTITUDE"
    assert {"/navsvc/error", "/truth/biases", "/navsvc/pose", "/tf"} <= set(validators)


def test_foxglove_layout_uses_only_topics_the_logger_writes():
    import json
    import re
    from pathlib import Path

    layout = json.loads((Path(__file__).resolve().parents[2] / "foxglove" / "navsvc-layout.json").read_text())
    logged = {"/navsvc/solution", "/navsvc/solution/fix", "/navsvc/pose", "/tf", "/gnss/fix", "/truth/fix",
              "/navsvc/error", "/navsvc/fix_report", "/log"}
    text = json.dumps(layout["configById"])
    used = set(re.findall(r'"(/[a-z_/]+)[".\[]', text))
    assert used and used <= logged, used - logged
    panels = set(re.findall(r'"([A-Za-z0-9]+![a-z]+)"', json.dumps(layout["layout"])))
    assert panels == set(layout["configById"])  # every panel placed, none missing
    # the fields the plots name exist in the schemas
    err = set(LIVE_ERROR["properties"])
    sol = set(schemas.dataclass_schema(types.NavSolution)["properties"])
    rep = set(schemas.dataclass_schema(types.FixReport)["properties"])
    for panel in layout["configById"].values():
        for p in panel.get("paths", []):
            topic, field = re.match(r"(/[a-z_/]+)\.([a-z_0-9]+)", p["value"]).groups()
            assert field in {"/navsvc/error": err, "/navsvc/solution": sol, "/navsvc/fix_report": rep}[topic], p
