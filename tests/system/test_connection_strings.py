"""pymavlink habits: udpbcast:/mcast: refused in one line, --baudrate, and run --sysid/--compid."""

import pytest

import navsvc.io.links as links
import navsvc.service as service
from navsvc.cli import main
from navsvc.errors import ConfigError, LinkError


@pytest.mark.parametrize("conn, why", [("udpbcast:127.255.255.255:14550", "broadcast"),
                                       ("mcast:239.255.145.50:14550", "multicast")])
def test_pymavlink_only_kinds_are_refused_in_one_line(conn, why, capsys):
    with pytest.raises(LinkError, match=why):
        service.open_link(conn)
    assert main(["run", "--source", conn, "--no-log", "--duration", "1"]) != 0
    err = capsys.readouterr().err
    assert why in err and "udpin:" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("conn, baud, opened", [
    ("/dev/ttyUSB0", 57600, "/dev/ttyUSB0,57600"),
    ("/dev/ttyUSB0,921600", 57600, "/dev/ttyUSB0,921600"),  # the string's own rate wins
    ("udpout:127.0.0.1:14550", 57600, "udpout:127.0.0.1:14550"),
    ("/dev/ttyACM0", None, "/dev/ttyACM0"),
])
def test_baudrate_goes_to_serial_devices_without_one(conn, baud, opened, monkeypatch):
    monkeypatch.setattr(links, "MavlinkLink", lambda c: c)
    assert service.open_link(conn, baud) == opened


def test_a_bad_baudrate_is_a_config_error():
    with pytest.raises(ConfigError, match="--baudrate"):
        service.open_link("/dev/ttyUSB0", 0)


def test_run_sysid_and_compid_set_our_ids(monkeypatch):
    seen = {}

    def fake_run(config, **kw):
        seen["ids"] = (config.codec.own_sysid, config.codec.own_compid)
        seen["baud"] = kw["baud"]
        return {"duration_s": 0, "messages_in": 0, "messages_out": 0, "samples": 0, "received": {},
                "rejected": {}, "fixes": {}, "mode_time_s": {}}

    monkeypatch.setattr(service, "run", fake_run)
    assert main(["run", "--sysid", "7", "--compid", "42", "--baudrate", "57600", "--no-log"]) == 0
    assert seen == {"ids": (7, 42), "baud": 57600}
    assert main(["run", "--sysid", "7", "--set", "codec.own_sysid=9", "--no-log"]) == 0
    assert seen["ids"] == (9, 197)
    assert main(["run", "--sysid", "300", "--no-log"]) == 2  # out of range: the config says which field
