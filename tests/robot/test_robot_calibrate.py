"""`zeno-session calibrate` reads the servos through the emulator and proposes offsets."""

from __future__ import annotations

import pytest
from helpers.servo_emulator import EmulatedServo, ServoEmulator

from zeno_session.cli.main import main as cli_main
from zeno_session.robot.bus import DynamixelBus
from zeno_session.robot.calibrate import propose_offsets, read_servo_degrees, scan
from zeno_session.robot.config import load_robot_config

CFG = load_robot_config()


def main(argv: list[str]) -> int:
    return cli_main(["calibrate", *argv])


@pytest.fixture()
def emu():
    servos = [EmulatedServo(j.id, position=100 + 50 * j.id) for j in CFG.joints.values()]
    servos.append(EmulatedServo(20, model=12))  # a stray AX-12 on the bus
    with ServoEmulator(servos) as e:
        yield e


def test_scan_finds_every_servo_with_its_settings(emu):
    with DynamixelBus(emu.port, 1_000_000, timeout_s=0.01, retries=0) as bus:
        found = scan(bus, range(0, 25))
    assert [s.id for s in found] == [*range(1, 10), 20]
    assert found[0].model == 28 and found[-1].model == 12
    assert found[0].baud_bps == 1_000_000 and found[0].ccw_limit_deg == 300.0


def test_zero_pose_offsets_are_the_present_servo_degrees(emu):
    with DynamixelBus(emu.port, 1_000_000, timeout_s=0.05) as bus:
        deg = read_servo_degrees(bus, CFG)
    assert deg["right_alpha"] == pytest.approx(150 * 300 / 1023)  # id 1 at tick 150
    lines = propose_offsets(deg, CFG)
    assert "[joints.torso]  # id 9\noffset_deg = 161.3" in lines  # tick 550 = 161.29°
    # right_alpha at 44.0° with max_deg 180 would map past 300°? 44 + 180 = 224: fine;
    # left_alpha (id 5, tick 350 = 102.6°, direction -1): 102.6 - 180 < 0 -> flagged
    assert any("max_deg 180 would map to servo -77.4°" in s for s in lines)


def test_cli_scan_and_show(emu, capsys):
    assert main(["scan", "--port", emu.port, "--max-id", "25"]) == 0
    out = capsys.readouterr().out
    assert "id   9 (torso): model 28" in out and "id  20 (not in the config): model 12" in out
    assert "10 servo(s) at 1000000 bps" in out
    assert main(["show", "--once", "--port", emu.port]) == 0
    assert "torso: servo  161.3° joint   11.3°" in capsys.readouterr().out
    assert main(["zero", "--port", "/dev/no-such-port"]) == 2
    assert capsys.readouterr().err.startswith("error: robot: cannot open /dev/no-such-port")


def test_limp_switches_torque_off_before_reading(emu, capsys):
    for s in emu.servos.values():
        s.table[24] = 1
    assert main(["show", "--once", "--limp", "--port", emu.port]) == 0
    assert not any(s.torque_on for s in emu.servos.values())
    kinds = [(sid, inst, prm[:2]) for sid, inst, prm in emu.packets]
    torque_off = kinds.index((0xFE, 0x03, b"\x18\x00"))  # broadcast WRITE torque_enable = 0
    first_read = next(i for i, (_, inst, _) in enumerate(kinds) if inst == 0x02)
    assert torque_off < first_read  # limp before anything is read


def test_cli_refuses_a_baud_the_servos_cannot_run_at(capsys):
    assert main(["scan", "--port", "/dev/not-opened", "--baud", "300000"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: --baud: 300000 is not a rate the RX-28 can run at")
    assert err.count("\n") == 1


@pytest.mark.parametrize(("argv", "message"), [
    (["scan", "--max-id", "254"], "argument --max-id: must be a servo id 0..253, not 254"),
    (["show", "--robot", "sim"], "unrecognized arguments: --robot sim"),  # serial only
    (["wipe"], "argument action: invalid choice: 'wipe'"),
])
def test_cli_usage_errors_are_one_line(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    err = capsys.readouterr().err
    assert exc.value.code == 2 and message in err and err.count("\n") == 1


def test_cli_reads_the_port_and_baud_from_config(emu, tmp_path, capsys):
    from pathlib import Path

    text = Path(CFG.source).read_text(encoding="utf-8")
    cfg = tmp_path / "zeno.toml"
    cfg.write_text(text.replace('port = "/dev/ttyUSB0"', f'port = "{emu.port}"'),
                   encoding="utf-8")
    assert main(["show", "--once", "--config", str(cfg)]) == 0
    assert "torso: servo  161.3° joint   11.3°" in capsys.readouterr().out
