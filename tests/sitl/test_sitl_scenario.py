"""Scenario files: built-ins load, variants extend, bad files give one clear ConfigError."""

import pytest

from navsvc.errors import ConfigError
from sitl.scenario import list_scenarios, load_scenario


def test_every_builtin_scenario_loads_and_has_a_description():
    names = dict(list_scenarios())
    for n in ("paper", "survey", "multirotor", "drive", "paper-accx-1hz", "paper-gyroz-5hz"):
        assert n in names and names[n]
    for n in names:
        assert load_scenario(n).name == n


def test_variants_extend_their_base_and_presets_apply():
    sc = load_scenario("paper-gyroz-1hz")
    assert sc.trajectory.kind == "paper" and sc.trajectory.speed_m_s == 61.2 and sc.trajectory.duration_s == 25.8
    assert sc.imu.gyro_bias_fixed_rad_s == (0.0, 0.0, 0.01) and sc.imu.accel_bias_sigma_mg == 0.0
    assert sc.gnss.rate_hz == 1.0 and sc.gnss.fix_type == 4 and sc.gnss.pos_white_h_m == 0.5
    assert sc.gnss.vel_white_h_m_s == 0.1 and sc.gnss.pos_gm_h_m == 0.0
    s = load_scenario("survey")
    assert s.imu.gyro_arw_deg_sqrt_h == 0.3 and s.gnss.pos_gm_h_m == 1.0 and s.trajectory.altitude_m == 100.0


def test_overrides_nested_or_dotted():
    a = load_scenario("survey", {"gnss.rate_hz": 1, "trajectory": {"duration_s": 60}})
    assert a.gnss.rate_hz == 1.0 and a.duration_s == 60.0
    assert load_scenario("survey", {"duration_s": 90}).trajectory.duration_s == 90.0


def test_a_user_file_extends_a_builtin(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text('name = "mine"\nextends = "survey"\n[gnss]\nlatency_s = 0.1\n'
                 '[[gnss.outages]]\nstart_s = 10.0\nend_s = 20.0\n')
    sc = load_scenario(str(f))
    assert sc.gnss.latency_s == 0.1 and sc.gnss.outages[0].end_s == 20.0 and sc.trajectory.kind == "survey"
    assert sc.source == str(f)


@pytest.mark.parametrize("text,match", [
    ('[imu]\nrate_hz = -5\n', r"mine\.toml: imu\.rate_hz = -5: out of range \[1\.0, 2000\.0\] Hz"),
    ('[gnss]\npos_white_h_m = -0.1\n', r"mine\.toml: gnss\.pos_white_h_m = -0\.1: out of range \[0\.0, 1000\.0\] m"),
    ('[gnss]\nrate_hz = "fast"\n', r"mine\.toml: gnss\.rate_hz = 'fast': must be a number Hz"),
    ('[imu]\narw = 1\n', r"mine\.toml: unknown field 'imu\.arw'"),
    ('colour = "red"\n', r"mine\.toml: unknown field 'colour'"),
    ('[trajectory]\nkind = "boat"\n', r"mine\.toml: trajectory\.kind = 'boat': must be one of paper, survey"),
    ('[[gnss.outages]]\nstart_s = 5.0\nend_s = 2.0\n', r"mine\.toml: gnss\.outages\[0\]\.end_s = 2\.0: must be after"),
    ('[[gnss.glitches]]\nstart_s = 5.0\nkind = "spike"\n',
     r"gnss\.glitches\[0\]\.kind = 'spike': must be one of step, ramp"),
    ('[[gnss.outages]]\nbegin = 1.0\n', r"unknown field 'gnss\.outages\[0\]\.begin'"),
    ('[imu]\nrate_hz = 300.0\n[truth]\nrate_hz = 7.0\n', r"truth\.rate_hz = 7\.0: must divide"),
    ('[imu\nrate_hz = 1\n', r"mine\.toml: malformed TOML"),
    ('extends = "paper"\nduration_s = 120.0\n', r"duration_s = 120\.0: .*reverse the speed after 97\.1 s"),
    ('[trajectory]\nkind = "survey"\nsmooth_s = 0.0\n', r"trajectory\.smooth_s = 0\.0: must be > 0 for kind 'survey'"),
    ('extends = "nope"\n', r"unknown scenario 'nope' \(built-in: .*paper"),
])
def test_bad_files_name_file_field_and_range(tmp_path, text, match):
    f = tmp_path / "mine.toml"
    f.write_text(text)
    with pytest.raises(ConfigError, match=match) as exc:
        load_scenario(str(f))
    assert "\n" not in str(exc.value)


def test_unknown_name_and_missing_file():
    with pytest.raises(ConfigError, match=r"unknown scenario 'servey'.*survey"):
        load_scenario("servey")
    with pytest.raises(ConfigError, match=r"no such configuration file"):
        load_scenario("/nonexistent/x.toml")


def test_cyclic_extends_is_an_error(tmp_path):
    (tmp_path / "a.toml").write_text('extends = "b.toml"\n')
    (tmp_path / "b.toml").write_text('extends = "a.toml"\n')
    with pytest.raises(ConfigError, match="extends itself"):
        load_scenario(str(tmp_path / "a.toml"))


def test_the_readme_example_scenario_loads(tmp_path):
    from pathlib import Path
    text = (Path(__file__).resolve().parents[2] / "sitl" / "README.md").read_text()
    block = text.split("```toml\n", 1)[1].split("```", 1)[0]
    f = tmp_path / "windy.toml"
    f.write_text(block)
    sc = load_scenario(str(f))
    assert sc.duration_s == 300.0 and sc.imu.gyro_arw_deg_sqrt_h == 0.1 and sc.imu.gyro_bias_tau_s == 600.0
    assert sc.gnss.outages[0].start_s == 100.0 and sc.trajectory.kind == "survey"
