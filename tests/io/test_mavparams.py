"""navsvc's own MAVLink parameters (GIVEN a run's parameter server behind the vehicle client and a
ground station's frames made by pymavlink, WHEN it lists, reads and sets them, THEN the answers
are the protocol's, a value set is checked as --set checks it, saved to the --config file, and a
rate set is in effect at once); the configuration file's one-line edit; attitude on request."""

import math
import tomllib

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from navsvc.configfile import dump_toml, save_setting
from navsvc.io import mavparams
from navsvc.io.links import MemoryLink
from navsvc.io.vehicle import VehicleClient
from navsvc.service import Pipeline, _param_server, load_config

from mavref import mav, parse

KEY = bytes(range(32))


def setup(tmp_path=None, text="", overrides=()):
    path = None
    if tmp_path is not None:
        path = tmp_path / "navsvc.toml"
        path.write_text(text)
    config = load_config(str(path) if path else None, list(overrides))
    everyone = []
    pipe = Pipeline(config, None, everyone.append)
    client = VehicleClient(pipe, None)
    client.param_server = _param_server(config, pipe, str(path) if path else None)
    return pipe, client, MemoryLink(name="gcs"), everyone, path


def gcs(*msgs, key=None):
    m = mav(255, 190, key=key)
    return b"".join(x.pack(m) for x in msgs)


def answers(link, key=None):
    out = parse(b"".join(link.sent), key=key)
    link.sent.clear()
    return out


def set_msg(name, value, ptype=mavlink2.MAV_PARAM_TYPE_REAL32, target=(1, 197)):
    return mavlink2.MAVLink_param_set_message(*target, name.encode(), value, ptype)


def test_names_fit_the_protocol_and_every_one_is_a_configuration_field():
    names = [p.name for p in mavparams.PARAMS]
    assert len(set(names)) == len(names)
    assert all(len(n) <= mavparams.NAME_MAX and n.startswith("NS_") for n in names)
    for p in mavparams.PARAMS:
        assert mavparams.field_of(p).metadata["doc"]  # documented where the field is
    live = {p.live for p in mavparams.PARAMS if p.live}
    assert live <= {"LOCAL_POSITION_NED", "ESTIMATOR_STATUS", "HEARTBEAT", "ATTITUDE", "GPS_INPUT",
                    "GPS_GLOBAL_ORIGIN"}


def test_list_and_read_by_name_and_index():
    pipe, client, link, _, _ = setup(overrides=["filter.gps.latency_s=0.12", "filter.vehicle=plane"])
    client.peer_frames(gcs(mavlink2.MAVLink_param_request_list_message(1, 197)), link)
    values = answers(link)
    n = len(mavparams.PARAMS)
    assert [m.get_type() for m in values] == ["PARAM_VALUE"] * n
    assert [m.param_index for m in values] == list(range(n)) and {m.param_count for m in values} == {n}
    by_name = {m.param_id: m for m in values}
    assert by_name["NS_GPS_LAG"].param_value == pytest.approx(0.12)
    assert by_name["NS_GPS_LAG"].param_type == mavlink2.MAV_PARAM_TYPE_REAL32
    assert by_name["NS_VEHICLE"].param_value == 3 and by_name["NS_VEHICLE"].param_type == mavlink2.MAV_PARAM_TYPE_UINT8
    assert by_name["NS_LANES"].param_type == mavlink2.MAV_PARAM_TYPE_INT32
    assert values[0].get_srcComponent() == 197
    client.peer_frames(gcs(mavlink2.MAVLink_param_request_read_message(1, 197, b"NS_LPOS_HZ", -1)), link)
    (m,) = answers(link)
    assert m.param_id == "NS_LPOS_HZ" and m.param_value == 50.0
    client.peer_frames(gcs(mavlink2.MAVLink_param_request_read_message(1, 197, b"", 2)), link)
    assert answers(link)[0].param_id == "NS_GPS_ARM_X"
    # another component's parameter, asked of every component: not ours to answer
    client.peer_frames(gcs(mavlink2.MAVLink_param_request_read_message(1, 0, b"EK3_GPS_DELAY", -1)), link)
    # addressed to another component of the system: not for us
    client.peer_frames(gcs(mavlink2.MAVLink_param_request_list_message(1, 1)), link)
    assert answers(link) == []


def test_a_value_set_is_checked_saved_echoed_to_everyone_and_used_from_the_next_start(tmp_path):
    text = "# my vehicle\n[filter.gps]\nlatency_s = 0.1  # measured on the bench\nestimate_latency = true\n"
    pipe, client, link, everyone, path = setup(tmp_path, text)
    client.peer_frames(gcs(set_msg("NS_GPS_LAG", 0.2)), link)
    (echo,) = [m for m in parse(b"".join(everyone)) if m.get_type() == "PARAM_VALUE"]
    assert echo.param_id == "NS_GPS_LAG" and echo.param_value == pytest.approx(0.2)
    saved = path.read_text()
    assert "latency_s = 0.2  # measured on the bench" in saved and saved.startswith("# my vehicle\n")
    assert tomllib.loads(saved)["filter"]["gps"] == {"latency_s": 0.2, "estimate_latency": True}
    assert load_config(str(path)).filter.gps.latency_s == 0.2  # what the next start reads
    texts = [m.text for m in parse(b"".join(everyone)) if m.get_type() == "STATUSTEXT"]
    assert texts == ["NS_GPS_LAG = 0.2 saved, used from the next start"]
    # a lever arm's element, a choice by index, a whole number: each into its own field
    client.peer_frames(gcs(set_msg("NS_GPS_ARM_Z", -0.15), set_msg("NS_VEHICLE", 2, mavlink2.MAV_PARAM_TYPE_UINT8),
                           set_msg("NS_LANES", 1, mavlink2.MAV_PARAM_TYPE_INT32)), link)
    cfg = load_config(str(path))
    assert cfg.filter.gps.lever_arm_b == (0.0, 0.0, -0.15) and cfg.filter.vehicle == "multirotor"
    assert cfg.filter.lanes.count == 1 and client.param_server.sets == 4


@pytest.mark.parametrize("name, value, why", [
    ("NS_GPS_LAG", 2.0, "filter.gps.latency_s = 2.0: out of range [0.0, 1.0] s"),
    ("NS_GPS_LAG", math.nan, "must be finite"),
    ("NS_ZUPT", 0.5, "must be 0 or 1"),
    ("NS_VEHICLE", 7, "must be one of 0 auto, 1 car"),
    ("NS_LANES", 1.5, "must be a whole number"),
])
def test_a_value_out_of_its_limits_is_refused_naming_the_field(tmp_path, name, value, why):
    pipe, client, link, everyone, path = setup(tmp_path, "[filter.gps]\nlatency_s = 0.1\n")
    before = path.read_text()
    client.peer_frames(gcs(set_msg(name, value)), link)
    (echo,) = answers(link)  # the value in force, to the sender
    assert echo.param_id == name and echo.param_value == pytest.approx(mavparams.value_of(mavparams.BY_NAME[name], pipe.config))
    texts = "".join(m.text for m in parse(b"".join(everyone)) if m.get_type() == "STATUSTEXT")
    assert why in texts and texts.startswith(f"PARAM_SET {name}")
    assert path.read_text() == before and client.param_server.sets == 0


def test_a_rate_is_in_effect_at_once_and_kept_for_the_run_without_a_file():
    pipe, client, link, everyone, _ = setup()
    client.peer_frames(gcs(set_msg("NS_LPOS_HZ", 10.0), set_msg("NS_ATT_HZ", 5.0)), link)
    assert pipe.encoder._pos_rate.period_us == 100_000 and pipe.encoder._att_rate.period_us == 200_000
    texts = [m.text for m in parse(b"".join(everyone)) if m.get_type() == "STATUSTEXT"]
    assert texts == ["NS_LPOS_HZ = 10 in effect", "NS_ATT_HZ = 5 in effect"]
    # a setting of the next start, with no file to keep it in: refused rather than lost
    client.peer_frames(gcs(set_msg("NS_GPS_LAG", 0.2)), link)
    assert answers(link)[0].param_value == 0.0
    assert any("no --config file" in m.text for m in parse(b"".join(everyone)) if m.get_type() == "STATUSTEXT")


def test_with_signing_on_only_a_signed_sender_may_set(tmp_path):
    pipe, client, link, everyone, path = setup(tmp_path, "", [f"codec.signing_key={KEY.hex()!r}".replace("'", '"'),
                                                               "codec.accept_unsigned=true"])
    client.peer_frames(gcs(set_msg("NS_GPS_LAG", 0.3)), link)  # unsigned: read yes, set no
    assert answers(link, key=KEY)[0].param_value == 0.0 and path.read_text() == ""
    client.peer_frames(gcs(set_msg("NS_GPS_LAG", 0.3), key=KEY), link)
    assert load_config(str(path)).filter.gps.latency_s == pytest.approx(0.3)


def test_the_attitude_answered_on_request_once_there_is_a_solution():
    from test_codec_encoder import solution
    pipe, client, link, _, _ = setup()
    ask = mavlink2.MAVLink_command_long_message(1, 197, mavlink2.MAV_CMD_REQUEST_MESSAGE, 0, 30, 0, 0, 0, 0, 0, 0)
    client.peer_frames(gcs(ask), link)
    assert [m.result for m in answers(link)] == [mavlink2.MAV_RESULT_TEMPORARILY_REJECTED]
    pipe.encoder.solution(solution(1_000_000))
    client.peer_frames(gcs(ask), link)
    ack, att = answers(link)
    assert ack.result == 0 and att.get_type() == "ATTITUDE" and att.pitch == pytest.approx(-0.02, abs=1e-6)


def test_save_setting_edits_one_line_adds_missing_ones_and_rewrites_only_what_it_cannot_edit(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text('# top\n[codec]\nown_sysid = 2\n\n[filter.gps]\n# the antenna\nlever_arm_b = [0.1, 0, 0]\n')
    assert save_setting(p, "filter.gps.lever_arm_b", (0.1, 0.0, -0.2))
    assert save_setting(p, "codec.attitude_hz", 10.0)  # a new key, in its table
    assert save_setting(p, "output.solution_log_hz", 20.0)  # a new table
    text = p.read_text()
    assert "# the antenna\nlever_arm_b = [0.1, 0.0, -0.2]" in text and text.startswith("# top\n")
    assert tomllib.loads(text) == {"codec": {"own_sysid": 2, "attitude_hz": 10.0},
                                   "filter": {"gps": {"lever_arm_b": [0.1, 0.0, -0.2]}},
                                   "output": {"solution_log_hz": 20.0}}
    # dotted keys: the line edit would not read back as wanted, so the file is written whole
    p.write_text("filter.gps.latency_s = 0.1\n")
    assert not save_setting(p, "filter.gps.latency_s", 0.25)
    assert tomllib.loads(p.read_text()) == {"filter": {"gps": {"latency_s": 0.25}}}
    assert tomllib.loads(dump_toml({"a": 1, "b": {"c": "x", "d": {"e": [1.0, 2.0]}}})) == \
        {"a": 1, "b": {"c": "x", "d": {"e": [1.0, 2.0]}}}


def test_ftp_is_refused_at_once_so_a_ground_station_asks_for_the_list():
    pipe, client, link, _, _ = setup()
    payload = [7, 0, 3, 4, 0, 0, 0, 0, 0, 0, 0, 0] + [0] * 239  # seq 7, session 3, OpenFileRO
    client.peer_frames(gcs(mavlink2.MAVLink_file_transfer_protocol_message(0, 1, 197, payload)), link)
    (nak,) = answers(link)
    assert (nak.target_system, nak.target_component) == (255, 190)
    assert nak.payload[:6] == [8, 0, 3, 129, 1, 4] and nak.payload[12] == 7  # seq+1, NAK of OpenFileRO: unknown
    client.peer_frames(gcs(mavlink2.MAVLink_file_transfer_protocol_message(0, 1, 0, payload)), link)
    assert answers(link) == []  # to every component: the autopilot's to answer


def test_the_documentation_lists_every_parameter_as_the_table_says():
    from pathlib import Path
    doc = (Path(__file__).resolve().parents[2] / "docs" / "30.md").read_text()
    assert mavparams.markdown_table() in doc
