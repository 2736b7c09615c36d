"""The demo's plant operator: the emulator's console lines built from the sim node's service arguments, its
answers read back as service responses (bounded waits, a clear error when the emulator is gone), the
scenario calls of a graph client routed to the console, the emulator's exit figures, and ``--plant``."""
from __future__ import annotations

import importlib.util
import queue
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "ros2_ws" / "tools"))

import plant_operator as po  # noqa: E402


def test_console_lines_are_the_emulators_grammar():
    from gt_sim.plant_tags import console
    from gt_sim.scenario import config_from_parameters, parse_scenario
    from gt_sim.simulator import Simulator

    assert po.load_line(0.7) == "load 0.7"
    assert po.load_line(0.65, 0.01) == "load 0.65 0.01"
    assert po.fault_line(True, 1.0) == "fault on 1.0" and po.fault_line(False, 3.0) == "fault off"
    assert po.excitation_line(True, fuel=0.05, vigv=0.05, load=0.05) == "excitation 0.0 0.05 0.05 0.05"
    assert po.excitation_line(True, r_e=2.0) == "excitation 2.0 0.0 0.0 0.0"
    assert po.excitation_line(False, r_e=2.0) == "excitation off"
    # every line is one the emulator's console takes, and it does what the line says
    params = parse_scenario("")
    params["rate_hz"] = 10.0
    sim = Simulator(config_from_parameters(params))
    for line in (po.load_line(0.6), po.load_line(0.65, 0.01), po.fault_line(True, 1.0), po.fault_line(False),
                 po.excitation_line(True, 2.0, 0.05, 0.05, 0.05), po.excitation_line(False)):
        text, permissive = console(sim, line)
        assert permissive is None and text, line
    for bad in (float("nan"), float("inf")):
        with pytest.raises(ValueError, match="finite"):
            po.load_line(bad)


def test_replies_and_exit_figures_are_parsed():
    assert po.parse_reply("ok: load set point 0.700 (step)\n") == po.Reply(True, "load set point 0.700 (step)")
    assert po.parse_reply("refused: 'load x': could not convert") == po.Reply(False, "'load x': could not convert")
    assert po.parse_reply("[gt-opcua-plant] INFO permissive on") is None
    lines = ["[gt-opcua-plant] INFO serving ...",
             '[gt-opcua-plant] INFO finished: {"samples": 1234, "samples_per_s": 41.5, "lockstep_timeouts": 2}']
    assert po.summary_of(lines) == {"samples": 1234, "samples_per_s": 41.5, "lockstep_timeouts": 2}
    assert po.summary_of(["finished: not json"]) == {} and po.summary_of([]) == {}


def _operator(answers, alive=lambda: True, timeout_s=2.0):
    sent: list[str] = []
    replies: queue.Queue = queue.Queue()

    def send(line: str) -> None:
        sent.append(line)
        if answers:
            replies.put(answers.pop(0))

    return po.PlantOperator(send, replies, alive, timeout_s), sent


def test_the_operator_answers_as_the_sim_services_do():
    op, sent = _operator([po.Reply(True, "load set point 0.800 (step)"), po.Reply(False, "'fault on 1.0': no"),
                          po.Reply(True, "excitation on: ...")])
    r = op.set_load(0.8)
    assert r.success and r.message == "load set point 0.800 (step)"
    assert not op.set_fault(True, 1.0).success
    assert op.set_excitation(True, r_e=2.0).success
    assert sent == ["load 0.8", "fault on 1.0", "excitation 2.0 0.0 0.0 0.0"]
    assert op.refusals == ["fault on 1.0: 'fault on 1.0': no"]
    # what the console cannot do is refused, never silently ignored (and nothing is sent)
    assert not op.set_scenario("load_fraction: 0.5").success
    assert not op.set_excitation(True, r_e=2.0, seed=7).success
    assert len(sent) == 3


def test_a_silent_or_dead_emulator_is_a_clear_error():
    op, _ = _operator([], timeout_s=0.3)
    with pytest.raises(po.PlantConsoleError, match="did not answer 'load 0.5' within"):
        op.set_load(0.5)
    dead, sent = _operator([], alive=lambda: False)
    with pytest.raises(po.PlantConsoleError, match="not running"):
        dead.set_fault(False)
    assert sent == []
    closed, _ = _operator([None])                    # stdout closed: the emulator is gone
    with pytest.raises(po.PlantConsoleError, match="exited before answering"):
        closed.set_load(0.5)


def test_the_scenario_calls_of_a_client_go_to_the_console():
    class Client:
        def set_load(self, *a):
            raise AssertionError("the sim's service must not be called")

        def sample_index(self):
            return 41

        def wait(self, pred, timeout, what="condition"):
            waited.append((timeout, what))

        def wait_samples(self, n, timeout):
            waited.append((timeout, n))
            return 41 + n

    waited: list = []
    op, sent = _operator([po.Reply(True, "load set point 0.500 (step)")])
    c = po.OperatedClient(Client(), op, wait_scale=5.0)
    assert c.set_load(0.5).success and sent == ["load 0.5"]
    assert c.sample_index() == 41
    # the stream's waits are the client's, their bounds scaled to the slower plant
    c.wait(lambda: True, 120, "the plant at load 0.9")
    assert c.wait_samples(600, 30) == 641
    assert waited == [(600.0, "the plant at load 0.9"), (150.0, 600)]
    with pytest.raises(AttributeError):
        c.no_such_call()
    for bad in (0.5, float("nan")):
        with pytest.raises(ValueError, match="wait_scale"):
            po.OperatedClient(Client(), op, wait_scale=bad)


def test_emulator_process_console_and_stop(tmp_path):
    """A stand-in emulator (the console protocol, the exit figures on SIGINT): lines in, answers out, stop by
    pid, the figures it printed returned."""
    fake = tmp_path / "fake_plant.py"
    fake.write_text(textwrap.dedent("""
        import signal, sys
        def bye(*_):
            print('[gt-opcua-plant] INFO finished: {"samples": 7, "samples_per_s": 3.5}', file=sys.stderr, flush=True)
            sys.exit(0)
        signal.signal(signal.SIGINT, bye)
        print("[gt-opcua-plant] INFO serving", file=sys.stderr, flush=True)
        for line in sys.stdin:
            word = line.split()[0]
            print(("ok: " if word != "fault" else "refused: ") + line.strip(), flush=True)
    """))
    log = (tmp_path / "plant.log").open("w")
    emu = po.EmulatorProcess([sys.executable, str(fake)], log, reply_timeout_s=20.0)
    try:
        assert emu.operator.set_load(0.7) == po.Reply(True, "load 0.7")
        assert emu.operator.set_fault(True) == po.Reply(False, "fault on 1.0")
    finally:
        figures = emu.stop(grace_s=10.0)
        log.close()
    assert figures == {"samples": 7, "samples_per_s": 3.5}
    assert not emu.alive()
    text = (tmp_path / "plant.log").read_text()
    assert "console 'load 0.7' -> ok" in text and "INFO serving" in text
    with pytest.raises(po.PlantConsoleError, match="not running"):
        emu.operator.set_load(0.5)


def test_start_emulator_says_why_it_cannot(tmp_path):
    class Unit:
        endpoint = "opc.tcp://127.0.0.1:1/gt/gt_sim"
        profile, users = tmp_path / "p.yaml", tmp_path / "u.yaml"

        class pki:
            directory = tmp_path

    with pytest.raises(po.PlantConsoleError, match="not found"):
        po.start_emulator(tmp_path / "no_such_emulator", Unit, (tmp_path / "l.log").open("w"), load=0.9, seed=1,
                          start_timeout_s=5.0)


def test_free_port_is_a_loopback_port():
    import socket

    port = po.free_port()
    assert 0 < port < 65536
    with socket.socket() as s:
        s.bind(("127.0.0.1", port))          # nothing holds it


def _demo_parse_args():
    spec = importlib.util.spec_from_file_location("gt_demo_args", ROOT / "ros2_ws" / "tools" / "demo.py")
    demo = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("gt_demo_args", demo)
    spec.loader.exec_module(demo)
    return demo


def test_demo_plant_argument(capsys):
    demo = _demo_parse_args()
    assert demo.parse_args([]).plant == "sim"
    assert demo.parse_args(["--plant", "opcua", "--stages", "1"]).plant == "opcua"
    with pytest.raises(SystemExit) as exc:
        demo.parse_args(["--plant", "modbus"])
    assert exc.value.code == 2 and "invalid choice: 'modbus'" in capsys.readouterr().err


def test_demo_outcome_lines_say_what_stages_1_to_4_showed():
    demo = _demo_parse_args()
    res = demo.Results()
    assert demo.outcome_lines(res) == []
    res.tables["family"] = [(0.9, 6, True, 0.95, 85.0, 75.0), (0.8, 6, False, 1.01, 80.0, 70.0)]
    res.tables["control_live"] = [(0.4, 0.05, 1.1, float("nan"), 0.5, float("nan"), True),
                                  (0.9, -0.05, 0.9, 6.1, 0.95, 3.2, True)]
    res.figures.update({"live_speed_peak_reduction_mean": 0.2, "valve_detection_delay_s": 819.2,
                        "valve_detection_delay_windows_since_onset": 2, "valve_healthy_windows_false_alarms": 1})
    lines = demo.outcome_lines(res)
    assert lines[0].startswith("COBRA family identified: 2 of 6 loads (0.90, 0.80), 1 stable")
    assert lines[1].startswith("outer loop does not lower the speed peaks of the load steps: at 1 of 2 loads")
    # T5 only at the loads whose step ends above 0.5: 0.9's 6.1 -> 3.2 K
    assert lines[2].startswith("outer loop lowers the T5 peaks: at 1 of 1 loads above 0.5")
    assert lines[3] == "valve fault flagged 819.2 s after the contamination onset (2 window(s))"
    assert lines[4] == "1 false alarm(s) on the healthy valve"
