"""SpotConfig validation, credentials from the environment or a file (never shown)."""

from __future__ import annotations

import argparse
import logging
import os

import pytest

from remobot_ros import config as config_mod
from remobot_ros.errors import ConfigError
from remobot_ros.spot import CredentialsError, SpotConfig, load_credentials
from remobot_ros.spot.config import PASSWORD_ENV, USERNAME_ENV

SECRET = "s3cr3t-pa55"


def test_defaults_are_valid_and_flags_round_trip():
    parser = argparse.ArgumentParser()
    config_mod.add_arguments(parser, SpotConfig)
    args = parser.parse_args(["--hostname", "10.0.0.3", "--busy-policy", "queue_one"])
    config = config_mod.from_namespace(SpotConfig, args)
    assert config.hostname == "10.0.0.3"
    assert config.busy_policy == "queue_one"
    assert config.arm_root_frame == "body"
    assert config.encoding == "rgb8"
    assert (config.image_width, config.image_height) == (640, 480)


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("busy_policy", "queue", "busy_policy must be one of drop, queue_one"),
        ("encoding", "mono8", "encoding must be one of rgb8, bgr8"),
        ("arm_root_frame", "vision", "arm_root_frame must be one of body, odom"),
        ("image_rotation_deg", 45, "image_rotation_deg must be one of 0, 90, 180, 270"),
        ("body_timeout_s", 0.0, "body_timeout_s must be a number > 0"),
        ("image_rate_hz", 100.0, "image_rate_hz must be within 0..30"),
        ("image_quality", 0, "image_quality must be within 1..100"),
        ("arm_translation_m", float("nan"), "arm_translation_m"),
    ],
)
def test_bad_values_are_rejected_by_name(field, value, match):
    with pytest.raises(ConfigError, match=match):
        SpotConfig(**{field: value})


def test_arm_timeout_must_cover_the_move():
    with pytest.raises(ConfigError, match=r"arm_timeout_s .* must be >= arm_move_s"):
        SpotConfig(arm_move_s=3.0, arm_timeout_s=2.0)


def test_credentials_from_the_environment_hide_the_password():
    creds = load_credentials(SpotConfig(), env={USERNAME_ENV: "admin", PASSWORD_ENV: SECRET})
    assert (creds.username, creds.password) == ("admin", SECRET)
    assert SECRET not in repr(creds)
    assert SECRET not in str(creds)
    assert "admin" in str(creds)


def test_missing_credentials_name_what_to_set():
    with pytest.raises(CredentialsError, match=f"{PASSWORD_ENV} not set.*--credentials-file"):
        load_credentials(SpotConfig(), env={USERNAME_ENV: "admin"})
    with pytest.raises(CredentialsError, match=f"{USERNAME_ENV} and {PASSWORD_ENV} not set"):
        load_credentials(SpotConfig(), env={})


def write(path, text: str, mode: int = 0o600):
    path.write_text(text)
    os.chmod(path, mode)
    return path


def test_credentials_file_wins_and_must_be_private(tmp_path):
    path = write(tmp_path / "spot.cred", f"# robot\nusername: admin\npassword: {SECRET}\n")
    config = SpotConfig(credentials_file=str(path))
    creds = load_credentials(config, env={USERNAME_ENV: "other", PASSWORD_ENV: "x"})
    assert (creds.username, creds.password) == ("admin", SECRET)
    os.chmod(path, 0o644)
    with pytest.raises(CredentialsError, match=r"readable by others.*chmod 600"):
        load_credentials(config, env={})


def test_bad_credentials_files_never_echo_their_content(tmp_path):
    bad = write(tmp_path / "bad.cred", f"username admin\npassword: {SECRET}\n")
    with pytest.raises(CredentialsError, match="line 1") as info:
        load_credentials(SpotConfig(credentials_file=str(bad)), env={})
    assert "admin" not in str(info.value)
    assert SECRET not in str(info.value)
    no_password = write(tmp_path / "half.cred", "username: admin\n")
    with pytest.raises(CredentialsError, match="has no password"):
        load_credentials(SpotConfig(credentials_file=str(no_password)), env={})
    with pytest.raises(CredentialsError, match="cannot be read"):
        load_credentials(SpotConfig(credentials_file=str(tmp_path / "absent")), env={})


def test_importing_the_executor_imports_no_sdk_and_nothing_heavy():
    import subprocess
    import sys

    code = (
        "import sys\n"
        "import remobot_ros.spot, remobot_ros.spot.executor, remobot_ros.spot.commands\n"
        "import remobot_ros.spot.camera, remobot_ros.nodes.spot_executor\n"
        "heavy = [m for m in ('bosdyn', 'grpc', 'torch', 'rclpy', 'cyclonedds', 'pybullet')"
        " if m in sys.modules]\n"
        "print(','.join(heavy))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_the_step_sizes_are_the_steps_group_also_by_their_former_names(caplog, monkeypatch):
    """``--steps.body-translation-m`` / ``-p steps.body_translation_m`` set the group; the
    former flat flag (the emulator rehearsal's ``--body-translation-m 3``) is still taken,
    and a former parameter name too, with a warning that names the new one."""
    from remobot_ros.middleware import open_backend
    from remobot_ros.middleware.inproc import Bus
    from remobot_ros.primitives import StepSizes

    parser = argparse.ArgumentParser()
    config_mod.add_arguments(parser, SpotConfig)
    for argv in (["--steps.body-translation-m", "3"], ["--body-translation-m", "3"]):
        config = config_mod.from_namespace(SpotConfig, parser.parse_args(argv))
        assert config.steps == StepSizes(body_translation_m=3.0)
    args = ["--ros-args", "-p", "body_yaw_deg:=5.0", "-p", "steps.arm_translation_m:=0.02"]
    ctx = open_backend("inproc", node_name="spot_executor", bus=Bus(), ros_args=args)
    for name in ("remobot", "remobot.spot_executor"):  # another test file's logging set-up
        monkeypatch.setattr(logging.getLogger(name), "disabled", False)  # (seen once under
        monkeypatch.setattr(logging.getLogger(name), "propagate", True)  # xdist) drops it
    with caplog.at_level("WARNING"):
        config = ctx.load_config(SpotConfig)
    assert config.steps == StepSizes(body_yaw_deg=5.0, arm_translation_m=0.02)
    assert "parameter 'body_yaw_deg' is now 'steps.body_yaw_deg'" in caplog.text
    assert "arm_translation_m" not in caplog.text
    bad = ["--ros-args", "-p", "body_yaw_deg:=-1.0"]
    ctx = open_backend("inproc", node_name="spot_executor_2", bus=Bus(), ros_args=bad)
    with pytest.raises(ConfigError, match=r"StepSizes.body_yaw_deg must be a finite number > 0"):
        ctx.load_config(SpotConfig)
