"""`nonholonomic-envs analyze`: text and JSON output, env IDs and example names, errors."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from nonholonomic_envs.cli import SUBCOMMANDS, main

REQUIRED = {
    "growth_vector",
    "relative_growth_vector",
    "degree_of_nonholonomy",
    "classification",
    "integrable_constraints",
    "chained_form_convertible",
    "generic",
}


def _json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_analyze_is_a_subcommand():
    assert "analyze" in SUBCOMMANDS


def test_analyze_env_json(capsys):
    d = _json(capsys, ["analyze", "Unicycle-v0", "--json"])
    assert REQUIRED <= set(d)
    assert d["growth_vector"] == [2, 3] and d["relative_growth_vector"] == [2, 1]
    assert d["degree_of_nonholonomy"] == 2
    assert d["classification"] == "completely nonholonomic" and d["integrable_constraints"] == 0
    assert d["chained_form_convertible"] is True and d["generic"] is True
    assert d["brockett"]["satisfied"] is False


def test_analyze_plate_ball_json(capsys):
    """The plate-ball rolling distribution: (2, 3, 5) (Bor & Montgomery 2009), not chained."""
    d = _json(capsys, ["analyze", "PlateBall-v0", "--kwarg", "r=0.4", "--json"])
    assert d["growth_vector"] == [2, 3, 5] and d["relative_growth_vector"] == [2, 1, 2]
    assert d["degree_of_nonholonomy"] == 3 and d["classification"] == "completely nonholonomic"
    assert d["chained_form_convertible"] is False and d["generic"] is True


def test_analyze_example_with_kwargs_json(capsys):
    d = _json(capsys, ["analyze", "omni", "--kwarg", "r=0.05", "l=0.2", "--json"])
    assert d["classification"] == "partially nonholonomic" and d["integrable_constraints"] == 1
    assert d["chained_form_convertible"] is False
    assert d["params"] == "OmniRobotParams(r=0.05, l=0.2)"
    assert d["integrals"] == ["q3 + q4/12 + q5/12 + q6/12"]


def test_analyze_env_with_kwargs(capsys):
    d = _json(capsys, ["analyze", "NTrailer-v0", "--kwarg", "n_trailers=1", "--json"])
    assert d["n"] == 5 and d["growth_vector"] == [2, 3, 4, 5] and d["degree_of_nonholonomy"] == 4
    assert d["chained_form_convertible"] is True
    d = _json(capsys, ["analyze", "PPR-v0", "--kwarg", "inverse=holonomic", "--json"])
    assert d["classification"] == "holonomic" and d["integrable_constraints"] == 1 and len(d["integrals"]) == 1


def test_analyze_env_plant(capsys):
    d = _json(capsys, ["analyze", "Unicycle-v0", "--kwarg", "order=2", "--plant", "--json"])
    assert d["system"] == "SecondOrder" and d["has_drift"] is True and d["n"] == 5
    assert d["accessible"] is True and d["brockett"]["satisfied"] is False


def test_analyze_at_a_point(capsys):
    d = _json(capsys, ["analyze", "dynamic-unicycle", "--at", "0,0,pi/4,0,0", "--json"])
    assert d["generic"] is False and d["point"][2] == pytest.approx(0.7853981633974483)
    assert d["growth_vector"] == [2, 4, 4, 5] and d["regular"] is False
    assert d["accessible"] is True


def test_analyze_text_output(capsys):
    assert main(["analyze", "r3-pair"]) == 0
    out = capsys.readouterr().out
    assert "class: holonomic, integrable constraints p = 2" in out
    assert "growth vector r = (1,)" in out and "Brockett" in out


@pytest.mark.parametrize(
    "argv, message",
    [
        (["analyze", "NoSuchThing"], "unknown TARGET"),
        (["analyze", "Unicycle-v0", "--at", "0,1"], "3 comma-separated"),
        (["analyze", "Unicycle-v0", "--at", "0,1,foo"], "not a number"),
        (["analyze", "omni", "--kwarg", "r=-1"], "r must be"),
        (["analyze", "omni", "--kwarg", "rr=1"], "unknown parameter"),
        (["analyze", "CarLike-v0", "--at", "0,0,0,pi/2"], "singular"),
        (["analyze", "NTrailer-v0", "--kwarg", "n_trailers=-1"], "n_trailers"),
    ],
)
def test_analyze_errors(capsys, argv, message):
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_analyze_via_python_m():
    r = subprocess.run([sys.executable, "-m", "nonholonomic_envs.cli", "analyze", "brockett", "--json"], capture_output=True, text=True, check=True)
    d = json.loads(r.stdout)
    assert d["growth_vector"] == [2, 3] and d["kalman"]["uncontrollable_modes"] == 1
