"""``wmr_paper`` (tools/paper.py): tables, JSON and figures for one scenario, and its errors."""

import contextlib
import io
import json

import pytest

from wmr_slip_control.core.evaluation import evaluate_run
from wmr_slip_control.core.simulator import simulate
from wmr_slip_control.params.scenario import load_scenario
from wmr_slip_control.tools.paper import main, run_key, variant_of

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
KEY = "paper_circle/consistent/limited"


@pytest.fixture(scope="module")
def invocation(tmp_path_factory):
    """One ``wmr_paper`` run for the module (a 40 s run at 100 Hz plus a figure): its exit
    code, its standard output and its output directory."""
    out = tmp_path_factory.mktemp("paper")
    argv = ["--scenario", "paper_circle", "--preset", "consistent", "--variant", "limited",
            "--json", str(out / "p.json"), "--figures", str(out / "figs"), "--jobs", "1"]
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        code = main(argv)
    return code, stdout.getvalue(), out


@pytest.fixture(scope="module")
def direct():
    """The same scenario simulated and evaluated directly, through a JSON round trip."""
    scenario = variant_of(load_scenario("paper_circle"), "consistent", "limited")
    return json.loads(json.dumps(evaluate_run(simulate(scenario).series(), scenario.windows)))


def test_paper_tool_returns_0_and_prints_the_tables(invocation):
    code, printed, out = invocation
    assert code == 0
    assert "Table 1 (circle), initial transient, preset consistent, limited actuators (100 Hz)" in printed
    assert "Table 4 (circle, adjust time [s]), window transient" in printed
    assert f"json: {out / 'p.json'}" in printed


def test_paper_tool_json_matches_a_direct_evaluation(invocation, direct):
    _code, _printed, out = invocation
    document = json.loads((out / "p.json").read_text())
    assert set(document) == {"runs", "paper"}
    assert list(document["runs"]) == [run_key("paper_circle", "consistent", "limited")]
    info = document["runs"][KEY]
    assert info["diverged"] is None
    assert info["control_rate_hz"] == 100.0 and info["duration_s"] == 40.0
    assert document["paper"]["tables_1_3"]["paper_circle"]["adjust_time"] == [0.66, 0.51, 0.76, 1.37, 1.24]
    # Every number equals the direct evaluation of the same simulated scenario.
    assert {key: info[key] for key in direct} == direct
    assert set(info) - set(direct) == {"scenario", "preset", "variant", "control_rate_hz", "duration_s", "diverged"}


def test_paper_tool_table_shows_the_evaluated_adjust_times(invocation, direct):
    _code, printed, _out = invocation
    tracking = direct["windows"]["transient"]["tracking"]
    row = next(line for line in printed.splitlines() if line.startswith("| | ours |"))
    cells = [c.strip() for c in row.strip().strip("|").split("|")][2:]
    expected = ["n/s" if tracking[n]["adjust_time"] is None else f"{tracking[n]['adjust_time']:.2f}"
                for n in ("x_e", "y_e", "theta_e", "v", "omega")]
    assert cells == expected


def test_paper_tool_writes_a_png_figure(invocation):
    _code, printed, out = invocation
    figure = out / "figs" / "paper_circle_consistent_limited.png"
    assert f"figure: {figure}" in printed
    data = figure.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    assert len(data) > 10_000


def test_unknown_scenario_returns_2_with_a_one_line_message(capsys):
    assert main(["--scenario", "no_such_scenario", "--jobs", "1"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("wmr_paper: unknown scenario 'no_such_scenario'; available: ")
    assert "paper_circle" in lines[0]
    assert "Traceback" not in captured.err
