"""``aefmu ramp --resume`` and ``--resume-from`` (master/cli/ramp.py) with checkpoints as a
new user broke them: a truncated master.npz, meta.json or structure.state, and no
checkpoint yet; in both checkpoint formats. Each is refused in one line naming the file
and what is wrong, exit status 2, with what to do instead; nothing is restarted."""

from __future__ import annotations

import json

import pytest

from checkpoint_runs import (assert_same_results, fmus, interrupted_at,  # noqa: F401
                             runs, stopped_run, truncate)
from fmu_fixtures import aero_fmu, shell_fmu  # noqa: F401
from master.cli.main import main


@pytest.fixture()
def cli(fmus, monkeypatch, capsys):
    """``aefmu argv`` -> (exit status, stdout, stderr), the FMUs from the test build."""
    monkeypatch.setattr("master.fmi.cache.cached_fmus", lambda config, root=None: dict(fmus))

    def run(*argv):
        status = main([str(a) for a in argv])
        captured = capsys.readouterr()
        return status, captured.out, captured.err
    return run


def refused(status, err, *expected):
    assert status == 2, err
    assert len(err.strip().splitlines()) == 1, err
    assert err.startswith("aefmu ramp: error: "), err
    for text in expected:
        assert text in err, (text, err)


REPRODUCTIONS = [("master.npz", 50000), ("meta.json", 300), ("structure.state", 100000)]


@pytest.mark.parametrize("part, size", REPRODUCTIONS)
def test_a_truncated_checkpoint_is_refused_and_the_one_before_offered(
        runs, cli, tmp_path, part, size):
    out = stopped_run(runs, tmp_path)
    truncate(out / "checkpoint" / part, size)
    before = (out / "history.npz").read_bytes()
    status, _, err = cli("ramp", "--resume", out)
    refused(status, err, f"--resume {out / 'checkpoint' / part}: ",
            f"an older intact checkpoint is {out / 'checkpoint.prev'}",
            f"to resume from it, use --resume-from {out / 'checkpoint.prev'}")
    assert (out / "history.npz").read_bytes() == before


@pytest.mark.parametrize("part, size, reason", [
    ("master.npz", 50000, "not a readable npz (BadZipFile"),
    ("meta.json", 300, "not valid JSON (Unterminated string"),
    ("structure.state", 100000, "the structure FMU cannot restore it"),
])
def test_a_truncated_checkpoint_of_the_earlier_format_is_refused_naming_the_file(
        runs, cli, tmp_path, part, size, reason):
    out = stopped_run(runs, tmp_path, legacy=True)
    truncate(out / "checkpoint" / part, size)
    status, _, err = cli("ramp", "--resume", out)
    refused(status, err, f"--resume {out / 'checkpoint' / part}: ", reason,
            "no older intact checkpoint; rerun the ramp without --resume")


def test_resume_before_any_checkpoint_says_to_rerun_without_it(fmus, cli, tmp_path):
    out = tmp_path / "early"
    interrupted_at(out, fmus, 18.0)              # Ctrl-C before the first speed ended
    status, _, err = cli("ramp", "--resume", out)
    refused(status, err, f"--resume {out}: no checkpoint yet",
            "rerun the ramp without --resume to start it afresh")
    assert "older intact" not in err


def test_resume_from_the_offered_checkpoint_continues_the_ramp(runs, cli, tmp_path):
    out = stopped_run(runs, tmp_path)
    truncate(out / "checkpoint" / "structure.state", 100000)
    status, stdout, err = cli("ramp", "--resume-from", out / "checkpoint.prev", "--json")
    assert status == 0, err
    assert_same_results(runs["whole"], json.loads(stdout), runs["whole_dir"], out)
    # a checkpoint of another folder, or no run folder at all, is refused
    status, _, err = cli("ramp", "--resume", runs["part"], "--resume-from",
                         out / "checkpoint.prev")
    refused(status, err, "--resume-from", "not a checkpoint folder of --resume")
    status, _, err = cli("ramp", "--resume-from", tmp_path / "nowhere" / "checkpoint")
    refused(status, err, f"--resume-from {tmp_path / 'nowhere' / 'checkpoint'}: not a "
                         f"checkpoint of a ramp output folder")
